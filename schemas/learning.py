"""Learning domain: the sensory-motor maps the arm-map learner publishes, its progress, and the stage-1 trials
(motor babbling, open-loop reaches, redundancy optimisation) with their results (thesis chapter 2, section 3.1).

A map travels as a :class:`ModelMessage`: a name, a version that grows with every publication, the kind of model
(the ``skills`` module that evaluates it) and its parameters as the JSON of that module's ``to_dict``. Any actor
(a servo, a replacement learner) rebuilds the model with the module's ``from_dict``; publications are retained by
the learner and re-sent when it starts, so a late subscriber gets the latest one.

Angles in radians, lengths in metres, the hand direction ``I = (az, el)`` of :func:`skills.stereo.hand_direction`.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.base import Message
from schemas.registry import KEYS

ModelKind = Literal["lwr", "sequential_mlp", "free_elbow_mlp", "hand_map"]
Phase = Literal["babbling", "ready"]


class ModelMessage(Message):
    """One learned map. ``inputs``/``outputs`` name the columns of ``x`` and ``y`` (joint names, ``az``, ...)."""

    map: str
    version: int = Field(ge=1)
    kind: ModelKind
    samples: int = Field(ge=0, description="training samples the model has seen")
    inputs: list[str]
    outputs: list[str]
    params_json: str = Field(description="the model's to_dict(), as JSON")


class LearnerProgress(Message):
    """Published every tick by the learner: ``phase`` turns ``ready`` when ``samples`` reaches ``budget``."""

    per_tick = True

    tick: int = Field(ge=0)
    samples: int = Field(ge=0)
    held_out: int = Field(ge=0)
    budget: int = Field(ge=0)
    phase: Phase


class BabblingState(Message):
    """The babbler's current posture target and whether it is exploring (published when a target is drawn)."""

    tick: int = Field(ge=0)
    target: list[float]
    joints: list[str]
    exploring: bool
    retreats: int = Field(ge=0, description="targets abandoned because the hand was lost from view")


class GazeGoal(Message):
    """Ask the eyes to hold a gaze (``hold``) instead of their reflexes, or to resume them."""

    hold: bool
    pan: float = Field(0.0, allow_inf_nan=False)
    tilt: float = Field(0.0, allow_inf_nan=False)
    vergence: float = Field(0.0, allow_inf_nan=False)


class ReachTrial(Message):
    """One open-loop reach (section 3.1.3): the target gaze the eyes held, the posture the arm-head map gave,
    and what the eyes then saw. ``tick_target``: the tick the target was recorded (the hand was there),
    ``tick_reached``: the tick the arm had settled at the predicted posture."""

    trial: int = Field(ge=0)
    tick_target: int = Field(ge=0)
    tick_reached: int = Field(ge=0)
    target_gaze: tuple[float, float, float]
    joints: list[str]
    predicted: list[float]
    in_left: bool
    in_right: bool
    in_fovea: bool
    image_error_rad: float | None = Field(None, ge=0, allow_inf_nan=False)


class HandPrediction(Message):
    """Each training sample, before the learner updates on it: where the eyes saw the hand (the fixating gaze,
    ``az, el, vergence``) and where the arm-to-gaze map predicted it from the joints (``*_pred``) [rad]."""

    tick: int = Field(ge=0)
    az: float = Field(allow_inf_nan=False)
    el: float = Field(allow_inf_nan=False)
    vergence: float = Field(allow_inf_nan=False)
    az_pred: float = Field(allow_inf_nan=False)
    el_pred: float = Field(allow_inf_nan=False)
    vergence_pred: float = Field(allow_inf_nan=False)
    error_rad: float = Field(ge=0, allow_inf_nan=False, description="angle between seen and predicted direction")


class ExperimentReport(Message):
    """The result of a stage-1 experiment (``name`` as in ``baltazar experiment NAME``), as JSON."""

    name: str
    data_json: str


PROGRESS_KEY = KEYS.declare("learner/progress", LearnerProgress)
MODEL_KEY = KEYS.declare("learner/model/*", ModelMessage)
BABBLING_KEY = KEYS.declare("babbler/state", BabblingState)
GAZE_GOAL_KEY = KEYS.declare("eyes/goal", GazeGoal)
TRIAL_KEY = KEYS.declare("reacher/trial", ReachTrial)
REPORT_KEY = KEYS.declare("experiment/report/*", ExperimentReport)
PREDICTION_KEY = KEYS.declare("learner/prediction", HandPrediction)


def model_key(name: str) -> str:
    return f"learner/model/{name}"


def report_key(name: str) -> str:
    return f"experiment/report/{name}"
