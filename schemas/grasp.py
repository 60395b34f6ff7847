"""Grasp domain: the robot's grasp trials and the affordances it learns from them (thesis sections 3.1.3-3.2.1).

* ``grasp/trial`` (:class:`GraspTrial`): one attempt on one object with one grasp type, judged from the robot's
  own senses (touch held, the object rising with the hand in both eyes: :mod:`skills.grasp_outcome`).
* ``grasp/affordances`` (:class:`Affordances`): ``p(G | O)``, the relative frequency of the robot's successful
  grasps of each type per object (canonical neurons), with the tries behind it; the recogniser's prior.

Objects are named by what the robot can tell them apart by (here the near-space map's id, a colour), grasps are
``precision`` or ``power``.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.base import Frozen, Message, NDArray
from schemas.registry import KEYS

GraspType = Literal["precision", "power"]


class GraspTrial(Message):
    """One grasp attempt and its outcome as the robot sensed it."""

    trial: int = Field(ge=0)
    object: str
    grasp: GraspType
    success: bool
    touch_fraction: float = Field(ge=0, le=1, description="ticks of the lift window with the grip's touch rule")
    rise_px: tuple[float | None, float | None] = Field(description="the object's rise in the left, right eye [px]")
    reason: str = Field("", description="why it failed (empty when it succeeded)")
    reached: bool = Field(True, description="the servo brought the hand to the object (False: the trial ended "
                                            "before any grasp; the affordance learner does not count it)")
    tick_closed: int | None = Field(None, ge=0, description="when the hand had closed (the lift starts)")
    tick_end: int | None = Field(None, ge=0, description="the end of the lift and hold window")
    attempt: int = Field(0, ge=0, description="the attempt at this trial (0: the first; a failed one may be tried "
                                              "again)")


class GraspEvaluation(Message):
    """The evaluator's check of one :class:`GraspTrial` from ground truth (issue 10: the object lifted >= 5 cm and
    held 1 s): ``lift_m`` the object's rise from ``tick_closed`` to ``tick_end``, ``held_s`` how long, up to
    ``tick_end``, it has stayed lifted by at least the threshold."""

    trial: int = Field(ge=0)
    object: str = Field(description="the scene object (ground truth's name)")
    grasp: GraspType
    sensed: bool = Field(description="the robot's own verdict (GraspTrial.success)")
    lift_m: float
    held_s: float = Field(ge=0)
    confirmed: bool = Field(description="lifted and held by ground truth")
    attempt: int = Field(0, ge=0, description="GraspTrial.attempt")


class HandViews(Message):
    """The robot's own hand, seen by its left eye while it held an object (self-observation, thesis section 2.2):
    ``views`` (N x D, float16), each the scale-normalised grey crop of the segmented hand
    (:func:`skills.hand_segment.hand_vector`, ``size`` px), labelled ``q`` (N x 4) with the hand motor positions
    [rad] (``motors`` order) at that tick. The recogniser's visuo-motor map learns from these (issue 11)."""

    trial: int = Field(ge=0)
    object: str
    grasp: GraspType
    success: bool
    size: tuple[int, int]
    motors: list[str]
    views: NDArray
    q: NDArray


class ReachToObject(Message):
    """One reach for an object (sections 3.1.2-3.1.3): open loop with the arm-head map to the object's gaze, then
    the closed-loop servo of Table 3.1 on the hand marker's stereo features ``y`` to ``y*`` (the object's, with the
    approach offset). ``tick_open_loop``/``tick_servoed``: when the hand had settled after each phase."""

    trial: int = Field(ge=0)
    object: str
    tick_open_loop: int = Field(ge=0)
    tick_servoed: int = Field(ge=0)
    open_loop_error_px: float | None = Field(None, ge=0, description="|y* - y| after the open-loop reach")
    servo_iterations: int = Field(ge=0)
    outcome: Literal["converged", "unreachable", "lost", "singular"]
    error_px: list[float] = Field(description="|y* - y| per servo iteration (the thesis' linear convergence)")
    regions: int = Field(ge=0, description="local Jacobian regions so far")
    attempt: int = Field(0, ge=0, description="the attempt at this trial (GraspTrial.attempt)")


class GraspCount(Frozen):
    tries: int = Field(ge=0)
    successes: int = Field(ge=0)


class ObjectAffordance(Frozen):
    object: str
    p_grasp: dict[GraspType, float] = Field(description="p(G | O) over the grasp types (sums to 1)")
    counts: dict[GraspType, GraspCount]
    afforded: list[GraspType] = Field(description="the types whose success rate is above the threshold")


class Affordances(Message):
    """The robot's affordance table, after ``trials`` grasp trials."""

    trials: int = Field(ge=0)
    objects: list[ObjectAffordance]


TRIAL_KEY = KEYS.declare("grasp/trial", GraspTrial)
REACH_KEY = KEYS.declare("grasp/reach", ReachToObject)
AFFORDANCES_KEY = KEYS.declare("grasp/affordances", Affordances)
GRASP_EVAL_KEY = KEYS.declare("evaluator/grasp", GraspEvaluation)
HAND_VIEWS_KEY = KEYS.declare("grasp/hand_views", HandViews)
