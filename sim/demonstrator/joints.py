"""The demonstrator's joints: names in qpos order (body, then right and left arm and hand), limits [rad]."""

from __future__ import annotations

from sim.params import HAND_JOINTS  # the same finger structure as the robot's hand

LINK_PREFIX = "demo_"
"""SAPIEN link and joint names are this plus the script name (``demo_r_elbow``)."""

SIDES = ("r", "l")
SIDE_SIGN = {"r": -1.0, "l": 1.0}  # +1: the body's left (+y of D)
ARM_JOINTS = ("shoulder_flex", "shoulder_abd", "shoulder_rot", "elbow", "wrist_roll", "wrist_flex")
BODY_JOINTS = ("waist_pitch", "head_pan", "head_tilt")

#: joint limits (radians), side-agnostic names
LIMITS: dict[str, tuple[float, float]] = {
    "waist_pitch": (-0.2, 0.6),
    "head_pan": (-1.2, 1.2),
    "head_tilt": (-0.6, 0.8),
    "shoulder_flex": (-1.0, 3.1),
    "shoulder_abd": (-0.5, 2.9),
    "shoulder_rot": (-1.8, 1.6),
    "elbow": (0.0, 2.6),
    "wrist_roll": (-1.6, 1.8),
    "wrist_flex": (-1.2, 1.2),
    "thumb_rot": (0.0, 2.0),
    "thumb_1": (0.0, 1.2),
    "thumb_2": (0.0, 1.2),
    "index_1": (-0.2, 1.7),
    "index_2": (0.0, 1.8),
    "index_3": (0.0, 1.5),
    "middle_1": (-0.2, 1.7),
    "middle_2": (0.0, 1.8),
    "ring_1": (-0.2, 1.7),
    "ring_2": (0.0, 1.8),
    "little_1": (-0.2, 1.7),
    "little_2": (0.0, 1.8),
}


def joint_names() -> list[str]:
    """All joint names scripts may use, in qpos order: body joints, then right and left arm and hand."""
    return list(BODY_JOINTS) + [f"{s}_{j}" for s in SIDES for j in (*ARM_JOINTS, *HAND_JOINTS)]


JOINT_NAMES: tuple[str, ...] = tuple(joint_names())
JOINT_INDEX: dict[str, int] = {n: i for i, n in enumerate(JOINT_NAMES)}


def joint_limits(name: str) -> tuple[float, float]:
    base = name[2:] if name[:2] in ("r_", "l_") else name
    return LIMITS[base]

