"""Supervisor domain: stage transitions, lifecycle events, swap requests and the run status."""

from __future__ import annotations

import operator
from collections.abc import Mapping
from typing import Any, Literal

from schemas.base import Frozen, Message
from schemas.registry import KEYS


class StageTransition(Message):
    """The developmental stage changed from ``previous`` (None at start) to ``stage``."""

    previous: str | None
    stage: str
    reason: str
    metrics: dict[str, float] = {}


class GateCondition(Frozen):
    """One condition of a stage's gate: the latest value of the metric ``metric`` (a key such as
    ``metrics/learner/samples``) compared with ``threshold``."""

    metric: str
    op: Literal[">=", ">", "<=", "<"] = ">="
    threshold: float


_GATE_OPS = {">=": operator.ge, ">": operator.gt, "<=": operator.le, "<": operator.lt}


def gate_holds(condition: Any, latest: Mapping[str, float]) -> bool:
    """Whether a gate condition (``metric``, ``op``, ``threshold``: a :class:`GateCondition` or the config's
    ``supervisor.config.Condition``) holds on the latest value of its metric; False while it has none. The one
    comparison the supervisor and the lockstep clock both make."""
    value = latest.get(condition.metric)
    return value is not None and bool(_GATE_OPS[condition.op](float(value), float(condition.threshold)))


class StageInfo(Message):
    """The current stage and its lockstep participants: published on every transition and whenever an
    actor comes alive, so a late starter (the body) learns whom to wait for. ``advance``: the stage's gate
    (empty for the last stage), with which the lockstep clock enters the next stage at the tick the gate passed
    (:class:`runtime.lockstep.StageGate`)."""

    stage: str
    participants: list[str] = []
    advance: list[GateCondition] = []


class LifecycleEvent(Message):
    """An actor process was started, crashed, restarted, given up on, swapped or stopped."""

    actor: str
    kind: Literal["started", "exited", "crashed", "restarting", "gave_up", "swapped", "stopped", "timeout",
                  "reconfigured"]
    detail: str = ""


class SwapRequest(Message):
    actor: str
    impl: str


class ActorSummary(Frozen):
    name: str
    impl: str
    instance: str
    pid: int | None
    alive: bool
    restarts: int
    state: str


class RunStatus(Message):
    """Reply to ``supervisor/status``: the run, its stage and its actors."""

    run_id: str
    stage: str
    uptime_s: float
    actors: list[ActorSummary]


class SwapResult(Message):
    ok: bool
    detail: str


STAGE_KEY = KEYS.declare("supervisor/stage", StageTransition)
EVENT_KEY = KEYS.declare("supervisor/events", LifecycleEvent)
CURRENT_KEY = KEYS.declare("supervisor/current", StageInfo)
SWAP_KEY = KEYS.declare("supervisor/swap", SwapRequest)
KEYS.declare("supervisor/swap/result", SwapResult)
STATUS_QUERY_KEY = KEYS.declare("supervisor/status", RunStatus)
