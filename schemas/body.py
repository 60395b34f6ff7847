"""Body domain: what the robot senses (proprioception, images, touch) and the motor commands it takes.

Learning and control actors may subscribe to these keys only (plus their own); ground truth is in
:mod:`schemas.truth`. Angles in radians, velocities in rad/s, forces in newtons, times in seconds.
Joint order in every vector is the order of ``names`` in the message.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from schemas.base import Message, NDArray
from schemas.registry import KEYS


class JointState(Message):
    """Measured joint positions q [rad] and velocities dq [rad/s] of every joint (passive ones too)."""

    per_tick = True

    tick: int = Field(ge=0)
    names: list[str]
    q: NDArray
    dq: NDArray


class MotorState(Message):
    """Per motor: position [rad], the target being tracked, and the drive effort [N m or N]."""

    per_tick = True

    tick: int = Field(ge=0)
    names: list[str]
    position: NDArray
    target: NDArray
    effort: NDArray
    clamped: list[str] = Field(default_factory=list, description="motors whose last command was clamped")


class EyeImage(Message):
    """One rendered eye: H x W x 3 uint8 RGB, from the camera mounted on that eye's vergence link."""

    per_tick = True

    tick: int = Field(ge=0)
    eye: Literal["left", "right"]
    rgb: NDArray
    fx: float = Field(gt=0)
    fy: float = Field(gt=0)
    cx: float
    cy: float


class Touch(Message):
    """Contact force magnitude [N] per sensor (finger pulps, palm); ``contact`` is force > threshold."""

    per_tick = True

    tick: int = Field(ge=0)
    sensors: list[str]
    force: NDArray
    contact: list[bool]
    threshold_n: float = Field(ge=0)


class MotorCommand(Message):
    """Targets for named motors: ``mode`` position [rad] or velocity [rad/s] (for servoing).

    Motors not named keep their last target. The body clamps to the joint limits and reports it.
    """

    mode: Literal["position", "velocity"] = "position"
    names: list[str] = Field(min_length=1)
    values: list[float]

    @model_validator(mode="after")
    def _same_length(self) -> MotorCommand:
        if len(self.names) != len(self.values):
            raise ValueError(f"{len(self.names)} motor names but {len(self.values)} values")
        return self


class CommandRejected(Message):
    """A command the body refused (NaN or infinite values, unknown motors): nothing of it was applied."""

    reason: str
    command_source: str


JOINTS_KEY = KEYS.declare("body/joints", JointState)
MOTORS_KEY = KEYS.declare("body/motors", MotorState)
EYE_KEYS = {eye: KEYS.declare(f"body/eyes/{eye}", EyeImage) for eye in ("left", "right")}
TOUCH_KEY = KEYS.declare("body/touch", Touch)
COMMAND_KEY = KEYS.declare("body/command/*", MotorCommand)
COMMAND_REJECTED_KEY = KEYS.declare("body/command_rejected", CommandRejected)


def command_key(actor: str) -> str:
    """Each commanding actor publishes on its own key, so the body knows who sent what."""
    return f"body/command/{actor}"
