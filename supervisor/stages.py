"""The developmental stage machine as pure functions: ``observe(stages, state, key, value)``.

A stage advances to the next one in the config when every one of its conditions holds on the
latest value of its metric. The last stage never advances. A stage whose protocol is over
(:func:`protocol_over`: its ``done_when`` conditions hold) without its gate passing ends the run.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from schemas.supervisor import gate_holds
from supervisor.config import Condition, StageSpec


@dataclass(frozen=True)
class StageState:
    index: int = 0
    latest: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Transition:
    previous: str
    stage: str
    reason: str
    metrics: Mapping[str, float]


def holds(condition: Condition, latest: Mapping[str, float]) -> bool:
    return gate_holds(condition, latest)


def observe(
    stages: Sequence[StageSpec], state: StageState, key: str, value: float
) -> tuple[StageState, Transition | None]:
    latest = {**state.latest, key: value}
    current = stages[state.index]
    if state.index + 1 < len(stages) and current.advance and all(holds(c, latest) for c in current.advance):
        reason = " and ".join(f"{c.metric} = {latest[c.metric]:g} {c.op} {c.threshold:g}"
                              for c in current.advance)
        shown = {c.metric: latest[c.metric] for c in current.advance}
        transition = Transition(current.name, stages[state.index + 1].name, reason, shown)
        return StageState(state.index + 1, latest), transition
    return StageState(state.index, latest), None


def protocol_over(stage: StageSpec, latest: Mapping[str, float]) -> bool:
    """The stage's ``done_when`` conditions all hold (False when it has none: its protocol never ends)."""
    return bool(stage.done_when) and all(holds(c, latest) for c in stage.done_when)
