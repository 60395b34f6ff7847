"""The affordance learner (thesis sections 3.1.4, 3.2.1): ``p(G | O)`` from the robot's own grasp trials.

Each :class:`~schemas.grasp.GraspTrial` on ``grasp/trial`` (one attempt, judged from touch and the eyes) adds to
the counts of its object and grasp type (:mod:`skills.affordances`); the table is published as
:class:`~schemas.grasp.Affordances` on ``grasp/affordances`` after every trial (the recogniser's prior, and the
recording's), and the tries per object and grasp type as metrics, for the stage gate (at least ``min_tries``
each). ``p(G | O)`` is the plain relative frequency of the successful grasps (``smoothing`` 0): the small sphere
should afford precision only, the large sphere power only, the box both. The counts are the actor's learned
state (checkpointed, handed over on a swap).
"""

from __future__ import annotations

from typing import Any

from pydantic import Field

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.registry import register
from runtime.state import ActorState
from schemas.base import Message
from schemas.grasp import AFFORDANCES_KEY, TRIAL_KEY, Affordances, GraspCount, GraspTrial, ObjectAffordance
from schemas.metrics import METRIC_KEY, Metric, metric_key
from schemas.supervisor import CURRENT_KEY, StageInfo
from skills import affordances as aff


class AffordanceConfig(ActorConfig):
    smoothing: float = Field(0.0, ge=0, description="additive pseudo-successes per grasp type (0: frequencies)")
    threshold: float = Field(0.5, ge=0, le=1, description="an object affords a type above this success rate")
    min_tries: int = Field(10, ge=1, description="tries before a type can be called afforded")


class AffordanceLearnerState(ActorState):
    counts: dict[str, Any] = Field(default_factory=lambda: aff.AffordanceState().to_dict())
    trials: int = 0


@register
class AffordanceLearner(Actor):
    name = "affordances"
    inputs = {TRIAL_KEY: "on_trial", CURRENT_KEY: "on_stage"}
    State = AffordanceLearnerState
    state: AffordanceLearnerState
    outputs = (AFFORDANCES_KEY, METRIC_KEY)
    Config = AffordanceConfig

    def __init__(self, config: AffordanceConfig | None = None) -> None:
        super().__init__(config)
        self.config: AffordanceConfig

    def on_trial(self, msg: GraspTrial) -> Outputs:
        st = self.state
        counts = aff.AffordanceState.from_dict(st.counts)
        if msg.reached:  # else the hand never got to the object: nothing learned about grasping it
            counts = aff.update(counts, msg.object, msg.grasp, msg.success)
        st.counts, st.trials = counts.to_dict(), st.trials + 1
        out: list[tuple[str, Message]] = [(AFFORDANCES_KEY, self._table(counts))]
        if not counts.objects:
            return out
        n = aff.counts(counts, msg.object, msg.grasp).tries
        name = f"tries_{msg.object}_{msg.grasp}"
        out.append((metric_key(self.name, name), Metric(name=name, value=n)))
        least = min(aff.counts(counts, o, g).tries for o in counts.objects for g in aff.GRASPS)
        out.append((metric_key(self.name, "tries_min"), Metric(name="tries_min", value=least)))
        return out

    def on_stage(self, msg: StageInfo) -> Outputs:
        """The supervisor announces the stage whenever an actor comes alive: a newcomer (the recogniser, whose prior
        this is) gets the table."""
        counts = aff.AffordanceState.from_dict(self.state.counts)
        return [(AFFORDANCES_KEY, self._table(counts))] if counts.objects else None

    def _table(self, counts: aff.AffordanceState) -> Affordances:
        c = self.config
        objects = []
        for obj in counts.objects:
            p = aff.p_grasp_given_object(counts, obj, c.smoothing)
            per = {g: aff.counts(counts, obj, g) for g in aff.GRASPS}
            objects.append(ObjectAffordance(
                object=obj, p_grasp=p, counts={g: GraspCount(tries=n.tries, successes=n.successes)
                                               for g, n in per.items()},
                afforded=list(aff.afforded_grasps(counts, obj, c.threshold, c.min_tries))))
        return Affordances(trials=self.state.trials, objects=objects)
