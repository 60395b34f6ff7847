"""Imitation domain: gesture demonstrations and the robot's action-level imitation (thesis chapter 4, issue 12).

* ``world/gesture`` (:class:`GestureRequest`): the caregiver (the ``gesture_teacher`` actor) asks the demonstrator
  to perform a scripted gesture (``sim/demos/<script>.toml``) at an azimuth, or to step out of view (``script``
  None). The world's message: the body applies it (:meth:`sim.body_sim.BodySim.gesture`); no learning actor reads it.
* ``teacher/gesture`` (:class:`GestureCue`): what the robot is told: the demonstrator is away (the scene is empty:
  the time to learn the background, section 4.3.1), a gesture starts, it ends.
* ``imitator/state`` (:class:`ImitationState`): every frame of the imitator: its phase, what it saw (the
  demonstrator's image points) or why it saw nothing, the view-point-transformed arm and the command it gave.
* ``evaluator/imitation`` (:class:`ImitationScore`): per gesture, the evaluator's comparison of the robot's arm
  with the demonstrator's, from the simulator's truth (evaluation only).
* ``imitator/choice`` (:class:`ImitationChoice`): after each demonstration, what the robot chose to imitate: the
  level (program or action, or nothing) and, at the action level, the metric (full arm or free elbow), with the
  evidence (:mod:`skills.imitation_choice`; issue 12 section 5).
* ``evaluator/choice`` (:class:`ChoiceScore`): that choice against the demonstration's intent (evaluation only).
"""

from __future__ import annotations

from enum import StrEnum

from pydantic import Field

from schemas.base import Message, NDArray
from schemas.registry import KEYS


class GestureEvent(StrEnum):
    AWAY = "away"
    """The demonstrator has left the robot's view: the scene is empty."""
    START = "start"
    END = "end"


class ImitationPhase(StrEnum):
    WAITING = "waiting"
    """No background model yet, and the scene is not known to be empty."""
    BACKGROUND = "background"
    """Learning the empty scene, one frame at a time."""
    READY = "ready"
    """The background is learned; no gesture is being shown."""
    IMITATING = "imitating"


class VptKind(StrEnum):
    """Which view-point transformation (and so which metric and sensory-motor map) the imitator uses."""

    THREE_D = "3d"
    """The 3D VPT (4.1.1) and the full-arm SMM: the metric ``im_3D``."""
    TWO_D = "2d"
    """The 2D VPT (4.1.2, eq. 4.3) and the free-elbow SMM: the metric ``im_2D``."""


class ImitationLevel(StrEnum):
    PROGRAM = "program"
    """The world's state changed: reproduce the task (the chain of world states, section 4.2)."""
    ACTION = "action"
    """The arm moved, no object did: reproduce the movement."""
    NONE = "none"
    """Nothing to imitate."""


class ArmMetric(StrEnum):
    FULL_ARM = "full_arm"
    """The arm's posture matters: the 3D VPT and the full-arm SMM (im_3D)."""
    FREE_ELBOW = "free_elbow"
    """Only the hand's path matters: the 2D VPT and the free-elbow SMM (im_2D)."""


class GestureRequest(Message):
    """The demonstrator plays ``script`` (a ``sim/demos`` name) from now at ``azimuth_deg`` about the table centre,
    ``distance`` metres from it (None: the scene's); ``script`` None: it steps out of the robot's view."""

    sequence: int = Field(ge=0)
    script: str | None
    azimuth_deg: float = Field(180.0, allow_inf_nan=False)
    distance: float | None = Field(None, gt=0, allow_inf_nan=False)


class GestureCue(Message):
    """The caregiver's word: ``away`` (nothing to see: the background), ``start`` or ``end`` of gesture
    ``sequence`` (``gesture`` names the script, ``azimuth_deg`` the demonstrator's place, for the evaluation;
    the imitator uses neither). ``last``: no gesture follows."""

    sequence: int = Field(ge=0)
    event: GestureEvent
    gesture: str | None = None
    azimuth_deg: float | None = Field(None, allow_inf_nan=False)
    last: bool = False


class ImitationState(Message):
    """One frame of the imitator. ``missing``: why no demonstrator was seen (no person, no elbow, no hand), None
    when it was. With a demonstrator: ``image_points`` (5, 2) [px] right shoulder, left shoulder, hip, elbow,
    hand (or wrist) in the left eye; ``scale`` [px/m]; ``points_robot`` (3, 3) [m] the VPT'd arm (shoulder, elbow,
    wrist) on the robot's lengths in its own body frame (origin at the right shoulder, x forward, y left, z up;
    for the 2D VPT the arm's image-plane points mapped onto that frame); ``command`` the arm joint targets [rad]
    (None: none sent, e.g. no learned map yet)."""

    tick: int = Field(ge=0)
    phase: ImitationPhase
    vpt: VptKind
    sequence: int | None = None
    missing: str | None = None
    image_points: NDArray | None = None
    scale: float | None = None
    points_robot: NDArray | None = None
    command: dict[str, float] | None = None


class ImitationScore(Message):
    """Gesture ``sequence`` (``gesture`` at ``azimuth_deg``) as imitated, from the truth (evaluation only): the RMS
    over the gesture of the distance between the robot's hand (elbow) and the demonstrator's, both relative to
    their right shoulders in their own body frames, the demonstrator's scaled by the ratio of the arms' lengths
    ("after scale normalisation"), at the lag ``lag_s`` that minimises the hand's; the 2D figures are the same in
    the demonstrator's frontal plane (y, z). ``im`` is the imitation metric of the VPT used (``im_3D`` or
    ``im_2D``, 4.2: the integral over the gesture of the summed hand and elbow distances [m s]); ``frames`` the
    imitator's frames with a demonstrator seen, ``missing`` those without."""

    sequence: int = Field(ge=0)
    gesture: str
    azimuth_deg: float
    vpt: VptKind
    hand_rms_cm: float = Field(ge=0)
    elbow_rms_cm: float = Field(ge=0)
    hand_rms_2d_cm: float = Field(ge=0)
    elbow_rms_2d_cm: float = Field(ge=0)
    im: float = Field(ge=0)
    lag_s: float = Field(ge=0)
    frames: int = Field(ge=0)
    missing: int = Field(ge=0)
    overlay: NDArray | None = None
    """The Fig. 4.9 check (:func:`skills.imitation_score.overlay_samples`): (K, 4, 3) [m] in B at K instants, the
    robot's elbow and hand (at the lag) and the demonstrator's, scale-normalised."""


class ImitationChoice(Message):
    """What the robot chose to imitate of demonstration ``sequence``: ``level``, ``metric`` (at the action level),
    ``reason`` in words; the evidence: ``moves`` objects moved, ``displaced`` objects seen at the end away from
    where they were at the start, ``hand_displacement_m`` (None: the hand never seen),
    ``elbow_lift_m`` (None: the elbow not seen) in ``elbow_frames`` frames."""

    sequence: int = Field(ge=0)
    level: ImitationLevel
    metric: ArmMetric | None = None
    reason: str
    moves: int = Field(ge=0)
    displaced: int = Field(0, ge=0)
    hand_displacement_m: float | None = Field(None, ge=0)
    elbow_lift_m: float | None = Field(None, ge=0)
    elbow_frames: int = Field(0, ge=0)


class ChoiceScore(Message):
    """Demonstration ``sequence`` (``shown``: "task" or the gesture script) chosen as ``level``/``metric``, against
    its intent (``intended_level``, ``intended_metric``: a task's is the program level, a gesture's the action level
    with its script's ``intent``); ``correct``: both agree (the metric only at the action level)."""

    sequence: int = Field(ge=0)
    shown: str
    level: ImitationLevel
    metric: ArmMetric | None = None
    intended_level: ImitationLevel
    intended_metric: ArmMetric | None = None
    correct: bool


GESTURE_KEY = KEYS.declare("world/gesture", GestureRequest)
GESTURE_CUE_KEY = KEYS.declare("teacher/gesture", GestureCue)
IMITATION_KEY = KEYS.declare("imitator/state", ImitationState)
IMITATION_SCORE_KEY = KEYS.declare("evaluator/imitation", ImitationScore)
CHOICE_KEY = KEYS.declare("imitator/choice", ImitationChoice)
CHOICE_SCORE_KEY = KEYS.declare("evaluator/choice", ChoiceScore)
