"""Vision domain: what the eyes actor extracts from the two eye images (thesis sections 2.4.4, 3.1.1, 3.1.3).

Image frame (as :mod:`skills.blobs`): pixels, ``u`` to the right (column), ``v`` down (row). Joint angles as in
:mod:`schemas.body` (positive pan looks to the robot's right, positive tilt looks up, positive vergence turns
each eye inward). Head frame of :class:`FixationPoint`: the cyclopean eye frame of :mod:`skills.stereo`
(origin midway between the optical centres, ``x`` forward along the gaze at zero vergence, ``y`` left, ``z`` up;
it turns with pan and tilt). Angles in radians, lengths in metres.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.base import Frozen, Message
from schemas.registry import KEYS

GazeMode = Literal["saccade", "pursuit", "verging", "fixating", "searching", "holding"]


class BlobObservation(Frozen):
    """One colour blob in one eye image, by its image moments (section 2.4.4): centroid, area, orientation."""

    name: str
    u: float = Field(allow_inf_nan=False, description="centroid column [px]")
    v: float = Field(allow_inf_nan=False, description="centroid row [px]")
    area: float = Field(ge=0, allow_inf_nan=False, description="m00 [px]")
    theta: float = Field(allow_inf_nan=False, description="major-axis angle from +u towards +v [rad]")
    at_border: bool = Field(description="touches the image border: possibly truncated, centroid biased")


class BlobFeatures(Message):
    """Every colour blob found in tick ``tick``'s image pair. ``lost``: colours found in neither eye."""

    per_tick = True

    tick: int = Field(ge=0)
    left: list[BlobObservation] = Field(default_factory=list)
    right: list[BlobObservation] = Field(default_factory=list)
    lost: list[str] = Field(default_factory=list)
    camera: tuple[float, float, float, float] | None = Field(
        None, description="intrinsics (fx, fy, cx, cy) [px] of the images, as the body sent them")


class StereoFeatures(Message):
    """The target's stereo features ``y = [(u_l+u_r)/2, (v_l+v_r)/2, u_l-u_r]`` [px] (section 3.1.3).

    ``y`` is None and ``lost`` True when the target is missing from either eye (never a held old value).
    ``target_gaze``: the gaze ``(pan, tilt, vergence)`` [rad] that would fixate the target, from the measured
    gaze and ``y``: ``(pan + atan(du/fx), tilt - atan(dv/fy), vergence + atan(disparity / 2 fx))``; its first
    two entries are the target's direction ``I`` of :func:`skills.stereo.hand_direction`. None before the first
    joint state or when lost.
    """

    per_tick = True

    tick: int = Field(ge=0)
    target: str
    y: tuple[float, float, float] | None = None
    lost: bool
    target_gaze: tuple[float, float, float] | None = None


class GazeState(Message):
    """The measured gaze (from :class:`schemas.body.JointState`) and the reflex the eyes are in.

    ``vergence``: mean of ``eye_left_verge`` and ``eye_right_verge`` (each inward from straight ahead).
    """

    per_tick = True

    tick: int = Field(ge=0)
    pan: float = Field(allow_inf_nan=False)
    tilt: float = Field(allow_inf_nan=False)
    vergence: float = Field(allow_inf_nan=False)
    mode: GazeMode


class FixationPoint(Message):
    """Where the optical axes meet, in the head (cyclopean eye) frame [m], and the vergence distance
    ``d = (b/2) tan(psi)``, ``psi = pi/2 - vergence`` (section 3.1.1). ``valid`` is False (and the point
    None) when the axes are parallel or diverge."""

    per_tick = True

    tick: int = Field(ge=0)
    x: float | None = Field(None, allow_inf_nan=False)
    y: float | None = Field(None, allow_inf_nan=False)
    z: float | None = Field(None, allow_inf_nan=False)
    distance: float | None = Field(None, ge=0, allow_inf_nan=False)
    valid: bool


BLOBS_KEY = KEYS.declare("eyes/blobs", BlobFeatures)
FEATURES_KEY = KEYS.declare("eyes/features", StereoFeatures)
GAZE_KEY = KEYS.declare("eyes/gaze", GazeState)
FIXATION_KEY = KEYS.declare("eyes/fixation", FixationPoint)
