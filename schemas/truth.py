"""Ground truth: poses of links, objects and the demonstrator, from the simulator.

Published under ``truth/`` only. The recorder and evaluation code may subscribe; learning and control
actors may not (a test enforces it, and the secure Zenoh config denies it). Positions in metres,
quaternions (w, x, y, z), in the world frame.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.base import Frozen, Message, NDArray
from schemas.registry import KEYS

TRUTH_PREFIX = "truth"


class Shape(Frozen):
    """One visual primitive of a body, in that body's frame: box half-sizes, sphere/capsule radius,
    capsule half-length along x; rgba in 0..1."""

    kind: Literal["box", "sphere", "capsule", "cylinder"]
    size: tuple[float, ...]
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quaternion: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)


class BodyGeometry(Frozen):
    name: str
    group: Literal["robot", "world", "demonstrator"]
    shapes: list[Shape]


class SceneGeometry(Message):
    """Published once at start (and on request): what every posed body looks like."""

    bodies: list[BodyGeometry]


class Poses(Message):
    """World poses of bodies at ``tick``: ``position`` N x 3, ``quaternion`` N x 4 (w, x, y, z)."""

    per_tick = True

    tick: int = Field(ge=0)
    names: list[str]
    position: NDArray
    quaternion: NDArray


GEOMETRY_KEY = KEYS.declare("truth/geometry", SceneGeometry)
POSES_KEY = KEYS.declare("truth/poses", Poses)
