"""The demonstrator's body as pure data: links in build order, their joints (origin, axis, limits) and visual
shapes, from the proportions of :class:`sim.scene_config.DemonstratorBody` (frames: see :mod:`sim.demonstrator`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from schemas.truth import Shape
from sim.demonstrator.hand import hand_dims
from sim.demonstrator.joints import JOINT_NAMES, LINK_PREFIX, SIDE_SIGN, SIDES, joint_limits
from sim.scene_config import DemonstratorBody
from skills.rotations import axis_angle, pose

_Q_X_TO_MINUS_Z = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)  # capsule axis x -> -z
_Q_X_TO_Z = (math.cos(math.pi / 4), 0.0, -math.sin(math.pi / 4), 0.0)  # cylinder axis x -> +z


@dataclass(frozen=True)
class JointSpec:
    name: str  # script name, e.g. "r_elbow"
    origin: np.ndarray  # 4x4, child frame at q = 0 in the parent link frame
    axis: np.ndarray  # unit 3-vector in the child frame
    lower: float
    upper: float


@dataclass(frozen=True)
class LinkSpec:
    name: str  # e.g. "demo_r_forearm"
    parent: int | None
    joint: JointSpec | None  # None only for the root
    shapes: tuple[Shape, ...] = ()



def _rgba(c: tuple[float, ...]) -> tuple[float, float, float, float]:
    return (c[0], c[1], c[2], c[3] if len(c) > 3 else 1.0)


def _capsule_down(length: float, radius: float, rgba: tuple[float, ...], start: float = 0.0) -> Shape:
    """A capsule along the link's -z from ``start`` down by ``length``."""
    half = max(length / 2 - radius / 2, 0.005)
    return Shape(
        kind="capsule",
        size=(radius, half),
        position=(0.0, 0.0, -(start + length / 2)),
        quaternion=_Q_X_TO_MINUS_Z,
        rgba=_rgba(rgba),
    )


def _capsule_x(length: float, radius: float, rgba: tuple[float, ...]) -> Shape:
    half = max(length / 2 - radius / 2, 0.002)
    return Shape(kind="capsule", size=(radius, half), position=(length / 2, 0.0, 0.0), rgba=_rgba(rgba))


def _box(center: Any, half: Any, rgba: tuple[float, ...]) -> Shape:
    return Shape(
        kind="box",
        size=tuple(float(h) for h in half),
        position=tuple(float(c) for c in center),
        rgba=_rgba(rgba),
    )


def _joint(name: str, origin: np.ndarray, axis: Any) -> JointSpec:
    lo, hi = joint_limits(name)
    a = np.asarray(axis, dtype=float)
    return JointSpec(name, origin, a / np.linalg.norm(a), lo, hi)


def build_links(body: DemonstratorBody | None = None) -> list[LinkSpec]:
    """The demonstrator's links in build order (parents first)."""
    b = body or DemonstratorBody()
    skin, shirt, trousers, hair, seat = b.skin, b.shirt, b.trousers, b.hair, b.seat
    sh, sa, hr = b.seat_height, b.shoulder_above_seat, b.head_radius
    links: list[LinkSpec] = []

    def add(name: str, parent: str | None, joint: JointSpec | None, shapes: list[Shape]) -> None:
        pidx = (
            None
            if parent is None
            else next(i for i, lk in enumerate(links) if lk.name == LINK_PREFIX + parent)
        )
        links.append(LinkSpec(LINK_PREFIX + name, pidx, joint, tuple(shapes)))

    # root: stool and legs (fixed), origin on the floor under the torso centre
    shin_x, thigh_len = 0.40, 0.44
    add(
        "base",
        None,
        None,
        [
            _box((-0.02, 0.0, sh - 0.03), (0.20, 0.20, 0.03), seat),
            _box((-0.02, 0.0, (sh - 0.06) / 2), (0.03, 0.03, (sh - 0.06) / 2), seat),
            *[
                _box((thigh_len / 2 - 0.02, y, sh + 0.075), (thigh_len / 2, 0.075, 0.075), trousers)
                for y in (-0.1, 0.1)
            ],
            *[
                _box((shin_x, y, (sh + 0.02) / 2), (0.055, 0.055, (sh + 0.02) / 2), trousers)
                for y in (-0.1, 0.1)
            ],
            *[_box((shin_x + 0.05, y, 0.03), (0.11, 0.05, 0.03), hair) for y in (-0.1, 0.1)],
        ],
    )
    add(
        "torso",
        "base",
        _joint("waist_pitch", pose((0.0, 0.0, sh)), (0, 1, 0)),
        [
            _box(
                (0.0, 0.0, sa / 2 + 0.01),
                (b.torso_depth / 2, b.shoulder_width / 2 - 0.03, sa / 2 + 0.01),
                shirt,
            ),
        ],
    )
    add(
        "neck",
        "torso",
        _joint("head_pan", pose((0.0, 0.0, sa + 0.02)), (0, 0, 1)),
        [
            Shape(
                kind="cylinder",
                size=(0.05, 0.05),
                position=(0.0, 0.0, 0.04),
                quaternion=_Q_X_TO_Z,
                rgba=_rgba(skin),
            ),
        ],
    )
    add(
        "head",
        "neck",
        _joint("head_tilt", pose((0.0, 0.0, 0.09)), (0, 1, 0)),
        [
            Shape(kind="sphere", size=(hr,), position=(0.01, 0.0, 0.95 * hr), rgba=_rgba(skin)),
            Shape(kind="sphere", size=(1.02 * hr,), position=(-0.03, 0.0, 1.12 * hr), rgba=_rgba(hair)),
            _box((1.0 * hr + 0.01, 0.0, 0.85 * hr), (0.012, 0.010, 0.018), skin),
            *[
                Shape(
                    kind="sphere",
                    size=(0.012,),
                    position=(0.92 * hr, y, 1.05 * hr),
                    rgba=(0.1, 0.1, 0.1, 1.0),
                )
                for y in (-0.035, 0.035)
            ],
        ],
    )

    hd = hand_dims(b.hand_scale)
    for side in SIDES:
        s = SIDE_SIGN[side]

        def j(n: str) -> str:
            return f"{side}_{n}"  # noqa: B023

        def ln(n: str) -> str:
            return f"{side}_{n}"  # noqa: B023

        add(
            ln("shoulder_a"),
            "torso",
            _joint(j("shoulder_flex"), pose((0.0, s * b.shoulder_width / 2, sa)), (0, -1, 0)),
            [Shape(kind="sphere", size=(0.055,), rgba=_rgba(shirt))],
        )
        add(ln("shoulder_b"), ln("shoulder_a"), _joint(j("shoulder_abd"), pose(), (s, 0, 0)), [])
        add(
            ln("upper_arm"),
            ln("shoulder_b"),
            _joint(j("shoulder_rot"), pose(), (0, 0, -s)),
            [_capsule_down(b.upper_arm, 0.045, shirt)],
        )
        add(
            ln("forearm"),
            ln("upper_arm"),
            _joint(j("elbow"), pose((0.0, 0.0, -b.upper_arm)), (0, -1, 0)),
            [
                _capsule_down(0.85 * b.forearm, 0.038, shirt),
                # the sleeve's cuff to the wrist: the only skin at the object is the hand, as the robot's own hand
                # is the only hand-coloured part of its arm (the hand map is learned on the hand alone)
                _capsule_down(0.2 * b.forearm, 0.028, shirt, 0.8 * b.forearm),
                # the elbow marker: a sphere round the joint, wider than both sleeves, so every view sees it
                *([Shape(kind="sphere", size=(b.elbow_marker_radius,), rgba=_rgba(b.elbow_marker))]
                  if b.elbow_marker is not None else []),
            ],
        )
        add(
            ln("wrist"),
            ln("forearm"),
            _joint(j("wrist_roll"), pose((0.0, 0.0, -b.forearm)), (0, 0, -s)),
            [],
        )
        # palm frame: x down the arm (toward the fingers), y = s * forward, z = palm normal (medial)
        r0 = np.column_stack([(0.0, 0.0, -1.0), (s, 0.0, 0.0), (0.0, -s, 0.0)])
        add(
            ln("palm"),
            ln("wrist"),
            _joint(j("wrist_flex"), pose((0.0, 0.0, 0.0), r0), (0, -1, 0)),
            [
                _box(
                    (hd.palm_length / 2, 0.0, 0.0),
                    (hd.palm_length / 2, hd.palm_width / 2, hd.palm_thickness / 2),
                    skin,
                ),
            ],
        )
        for finger in ("index", "middle", "ring", "little"):
            segs = hd.fingers[finger]
            rad = hd.finger_radius * (0.9 if finger == "little" else 1.0)
            parent = ln("palm")
            origin = pose((hd.palm_length, s * hd.finger_y[finger], 0.0))
            for k, length in enumerate(segs, start=1):
                name = f"{finger}_{k}"
                add(ln(name), parent, _joint(j(name), origin, (0, -1, 0)), [_capsule_x(length, rad, skin)])
                parent, origin = ln(name), pose((length, 0.0, 0.0))
        # thumb: base rotated in the palm plane toward the thumb side; thumb_rot turns it about the palm's
        # long axis toward the palm side (opposition); thumb_1/2 curl it across the palm
        rz = axis_angle((0, 0, 1), s * hd.thumb_angle)
        tb = hd.thumb_base
        add(
            ln("thumb_rot"),
            ln("palm"),
            _joint(j("thumb_rot"), pose((tb[0], s * tb[1], tb[2]), rz), rz.T @ np.array([s, 0.0, 0.0])),
            [_capsule_x(hd.fingers["thumb"][0], 1.15 * hd.finger_radius, skin)],
        )
        add(
            ln("thumb_1"),
            ln("thumb_rot"),
            _joint(j("thumb_1"), pose((hd.fingers["thumb"][0], 0.0, 0.0)), (0, 0, -s)),
            [_capsule_x(hd.fingers["thumb"][1], 1.1 * hd.finger_radius, skin)],
        )
        add(
            ln("thumb_2"),
            ln("thumb_1"),
            _joint(j("thumb_2"), pose((hd.fingers["thumb"][1], 0.0, 0.0)), (0, 0, -s)),
            [_capsule_x(hd.fingers["thumb"][2], 1.05 * hd.finger_radius, skin)],
        )

    names = [lk.joint.name for lk in links if lk.joint is not None]
    assert sorted(names) == sorted(JOINT_NAMES), "demonstrator joints and JOINT_NAMES disagree"
    return links

