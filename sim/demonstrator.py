"""The demonstrator: a seated human-like puppet across the table that performs scripted demonstrations.

Body (proportions in :class:`sim.world.DemonstratorBody`, defaults: shoulders 1.12 m above the floor,
upper arm 0.31 m, forearm 0.28 m, palm 0.10 m): stool and legs (fixed), torso on a waist pitch joint,
neck/head on pan and tilt, and two arms. Each arm has a 3-DOF shoulder (flexion, abduction, humeral
rotation), an elbow, a 2-DOF wrist (roll = pronation/supination, then flexion: the two that orient the
palm) and a skin-coloured hand with the robot's finger structure: thumb rotation + 2 flexion joints, index
3 joints, middle, ring and little 2 joints each (12 hand joints). Shirt and sleeves are dark blue, hands,
wrists, neck and face are skin-coloured, so vision can segment the hands by colour (thesis section 3.2.4).

Frames: the demonstrator frame D has its origin on the floor under the torso centre, x forward (the way
it faces), y to its left, z up. At azimuth 180 deg it sits across the table facing the robot (-x world),
so its right hand is on the world +y side. Joint zero: arms hanging down, palms facing the thighs, thumbs
forward; positive shoulder flexion raises the arm forward, positive abduction raises it sideways, positive
humeral rotation is internal, positive elbow flexes, positive wrist roll pronates, positive wrist flexion
and finger flexion curl toward the palm, positive thumb rotation opposes the thumb.

It is a puppet: a fixed-root SAPIEN articulation built with the articulation builder, visual shapes only
(no collision: it never pushes anything), gravity off, and :meth:`Demonstrator.step` writes its joint
positions (``set_qpos``) when they changed. Truth: one :class:`~schemas.truth.BodyGeometry` (group
``demonstrator``) per link that has shapes; link frames are posed by :meth:`Demonstrator.poses`.

Scripts are data: ``sim/demos/<name>.toml`` (see :class:`DemoScript`, :class:`Keyframe`), named arm and
hand poses in ``sim/demos/poses.toml``. A keyframe sets targets for some joints (the others keep their
previous value) and the player interpolates between keyframes (minimum jerk, zero velocity at each
keyframe, or a C1 cubic through them). Reach keyframes (``reach = "small_sphere"``) are solved by the
puppet's own inverse kinematics (damped least squares on the numpy forward kinematics below, over the
arm's six joints and the waist, which leans only when the arm falls short; grasp point: the palm surface,
or for a small sphere the pinch point between thumb and index tips) when the player enters the segment
that leads to them, so they aim where the object is at that moment. ``event = "grasp NAME"`` attaches
an object to the hand: the object is made kinematic and from then on follows the palm with the relative
pose it had at the grasp; ``release`` makes it dynamic again, at rest, so it drops onto the table.
"""

from __future__ import annotations

import difflib
import logging
import math
import re
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from schemas.truth import BodyGeometry, Shape
from sim.params import HAND_JOINTS  # the same finger structure as the robot's hand
from sim.world import DemonstratorBody, DemonstratorConfig, SceneConfig, World, matrix_from_quat, one_line_error

if TYPE_CHECKING:
    import sapien

log = logging.getLogger(__name__)

DEMOS_DIR = Path(__file__).resolve().parent / "demos"
POSES_FILE = DEMOS_DIR / "poses.toml"
LINK_PREFIX = "demo_"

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


class DemoScriptError(ValueError):
    """An invalid demonstration script; the message is one line."""


# ---------------------------------------------------------------------------------------------------------
# small rigid-body maths (numpy)


def rot_axis(axis: np.ndarray, angle: float) -> np.ndarray:
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    x, y, z = a
    c, s = math.cos(angle), math.sin(angle)
    C = 1.0 - c
    return np.array(
        [
            [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
            [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
            [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
        ]
    )


def transform(p: Any = (0.0, 0.0, 0.0), R: np.ndarray | None = None) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = p
    return T


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Rotation matrix to a unit quaternion (w, x, y, z), w >= 0."""
    m = np.asarray(R, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    qa = np.array(q)
    qa /= np.linalg.norm(qa)
    return qa if qa[0] >= 0 else -qa


def pose_matrix(position: Any, quaternion: Any) -> np.ndarray:
    return transform(position, matrix_from_quat(quaternion))


def _rot_x_to(axis: np.ndarray) -> np.ndarray:
    """A rotation that maps +x onto ``axis`` (SAPIEN revolute joints turn about their frame's x)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    x = np.array([1.0, 0.0, 0.0])
    v = np.cross(x, a)
    s, c = float(np.linalg.norm(v)), float(x @ a)
    if s < 1e-9:
        return np.eye(3) if c > 0 else rot_axis([0.0, 0.0, 1.0], math.pi)
    return rot_axis(v / s, math.atan2(s, c))


_Q_X_TO_MINUS_Z = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)  # capsule axis x -> -z
_Q_X_TO_Z = (math.cos(math.pi / 4), 0.0, -math.sin(math.pi / 4), 0.0)  # cylinder axis x -> +z


# ---------------------------------------------------------------------------------------------------------
# the body: links, joints, shapes (pure data)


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


@dataclass(frozen=True)
class HandDims:
    """Hand geometry in the palm frame (x from the wrist toward the fingers, z out of the palm, y = z x x;
    the thumb is on +y for the left hand, -y for the right)."""

    palm_length: float
    palm_width: float
    palm_thickness: float
    finger_radius: float
    fingers: dict[str, tuple[float, ...]]  # segment lengths per finger, proximal first
    finger_y: dict[str, float]  # base offset toward the thumb side (times the side sign)
    thumb_base: tuple[float, float, float]
    thumb_angle: float  # in-palm angle of the thumb from the palm x axis

    @property
    def grasp_point(self) -> np.ndarray:
        """The point of the palm surface that reaches for things (palm frame)."""
        return np.array([0.55 * self.palm_length, 0.0, self.palm_thickness / 2])


def hand_dims(scale: float = 1.0) -> HandDims:
    k = scale
    return HandDims(
        palm_length=0.100 * k,
        palm_width=0.085 * k,
        palm_thickness=0.030 * k,
        finger_radius=0.0090 * k,
        fingers={
            "index": (0.045 * k, 0.027 * k, 0.022 * k),
            "middle": (0.050 * k, 0.050 * k),
            "ring": (0.046 * k, 0.046 * k),
            "little": (0.036 * k, 0.036 * k),
            "thumb": (0.045 * k, 0.034 * k, 0.030 * k),
        },
        finger_y={"index": 0.031 * k, "middle": 0.010 * k, "ring": -0.011 * k, "little": -0.030 * k},
        thumb_base=(0.022 * k, 0.032 * k, 0.004 * k),
        thumb_angle=0.9,
    )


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
        _joint("waist_pitch", transform((0.0, 0.0, sh)), (0, 1, 0)),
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
        _joint("head_pan", transform((0.0, 0.0, sa + 0.02)), (0, 0, 1)),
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
        _joint("head_tilt", transform((0.0, 0.0, 0.09)), (0, 1, 0)),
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
            _joint(j("shoulder_flex"), transform((0.0, s * b.shoulder_width / 2, sa)), (0, -1, 0)),
            [Shape(kind="sphere", size=(0.055,), rgba=_rgba(shirt))],
        )
        add(ln("shoulder_b"), ln("shoulder_a"), _joint(j("shoulder_abd"), transform(), (s, 0, 0)), [])
        add(
            ln("upper_arm"),
            ln("shoulder_b"),
            _joint(j("shoulder_rot"), transform(), (0, 0, -s)),
            [_capsule_down(b.upper_arm, 0.045, shirt)],
        )
        add(
            ln("forearm"),
            ln("upper_arm"),
            _joint(j("elbow"), transform((0.0, 0.0, -b.upper_arm)), (0, -1, 0)),
            [
                _capsule_down(0.85 * b.forearm, 0.038, shirt),
                _capsule_down(0.2 * b.forearm, 0.028, skin, 0.8 * b.forearm),
            ],
        )
        add(
            ln("wrist"),
            ln("forearm"),
            _joint(j("wrist_roll"), transform((0.0, 0.0, -b.forearm)), (0, 0, -s)),
            [],
        )
        # palm frame: x down the arm (toward the fingers), y = s * forward, z = palm normal (medial)
        r0 = np.column_stack([(0.0, 0.0, -1.0), (s, 0.0, 0.0), (0.0, -s, 0.0)])
        add(
            ln("palm"),
            ln("wrist"),
            _joint(j("wrist_flex"), transform((0.0, 0.0, 0.0), r0), (0, -1, 0)),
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
            origin = transform((hd.palm_length, s * hd.finger_y[finger], 0.0))
            for k, length in enumerate(segs, start=1):
                name = f"{finger}_{k}"
                add(ln(name), parent, _joint(j(name), origin, (0, -1, 0)), [_capsule_x(length, rad, skin)])
                parent, origin = ln(name), transform((length, 0.0, 0.0))
        # thumb: base rotated in the palm plane toward the thumb side; thumb_rot turns it about the palm's
        # long axis toward the palm side (opposition); thumb_1/2 curl it across the palm
        rz = rot_axis((0, 0, 1), s * hd.thumb_angle)
        tb = hd.thumb_base
        add(
            ln("thumb_rot"),
            ln("palm"),
            _joint(j("thumb_rot"), transform((tb[0], s * tb[1], tb[2]), rz), rz.T @ np.array([s, 0.0, 0.0])),
            [_capsule_x(hd.fingers["thumb"][0], 1.15 * hd.finger_radius, skin)],
        )
        add(
            ln("thumb_1"),
            ln("thumb_rot"),
            _joint(j("thumb_1"), transform((hd.fingers["thumb"][0], 0.0, 0.0)), (0, 0, -s)),
            [_capsule_x(hd.fingers["thumb"][1], 1.1 * hd.finger_radius, skin)],
        )
        add(
            ln("thumb_2"),
            ln("thumb_1"),
            _joint(j("thumb_2"), transform((hd.fingers["thumb"][1], 0.0, 0.0)), (0, 0, -s)),
            [_capsule_x(hd.fingers["thumb"][2], 1.05 * hd.finger_radius, skin)],
        )

    names = [lk.joint.name for lk in links if lk.joint is not None]
    assert sorted(names) == sorted(JOINT_NAMES), "demonstrator joints and JOINT_NAMES disagree"
    return links


# ---------------------------------------------------------------------------------------------------------
# forward kinematics (numpy)


class Kinematics:
    """Forward kinematics of the demonstrator's tree for a root pose and a full joint vector (qpos order
    of :data:`JOINT_NAMES`)."""

    def __init__(self, body: DemonstratorBody | None = None) -> None:
        self.body = body or DemonstratorBody()
        self.links = build_links(self.body)
        self.link_names = [lk.name for lk in self.links]
        self.link_index = {n: i for i, n in enumerate(self.link_names)}
        self.hand = hand_dims(self.body.hand_scale)
        self._qidx = [JOINT_INDEX[lk.joint.name] if lk.joint else -1 for lk in self.links]
        self._chains: list[list[int]] = []
        for lk in self.links:
            chain = [] if lk.parent is None else list(self._chains[lk.parent])
            self._chains.append(chain + [len(self._chains)])

    def fk(self, root: np.ndarray, q: np.ndarray) -> np.ndarray:
        """World 4x4 transforms of every link (N x 4 x 4)."""
        out = np.empty((len(self.links), 4, 4))
        for i, lk in enumerate(self.links):
            if lk.joint is None:
                out[i] = root
                continue
            T = out[lk.parent] @ lk.joint.origin
            T[:3, :3] = T[:3, :3] @ rot_axis(lk.joint.axis, float(q[self._qidx[i]]))
            out[i] = T
        return out

    def joint_frames(
        self, root: np.ndarray, q: np.ndarray
    ) -> tuple[np.ndarray, dict[str, tuple[np.ndarray, np.ndarray]]]:
        """Link transforms and, per joint name, its world axis and origin."""
        T = self.fk(root, q)
        axes = {}
        for i, lk in enumerate(self.links):
            if lk.joint is not None:
                axes[lk.joint.name] = (T[i, :3, :3] @ lk.joint.axis, T[i, :3, 3].copy())
        return T, axes

    def pinch_point(self, side: str) -> np.ndarray:
        """Palm-frame point midway between the thumb and index fingertips of the ``precision`` hand pose."""
        q = np.zeros(len(JOINT_NAMES))
        for jn, v in pose_library().hand["precision"].items():
            q[JOINT_INDEX[f"{side}_{jn}"]] = v
        T = self.fk(np.eye(4), q)
        inv = np.linalg.inv(T[self.link_index[f"{LINK_PREFIX}{side}_palm"]])
        tips = []
        for link, length in (
            (f"{side}_thumb_2", self.hand.fingers["thumb"][2]),
            (f"{side}_index_3", self.hand.fingers["index"][2]),
        ):
            tips.append(
                (inv @ T[self.link_index[LINK_PREFIX + link]] @ np.array([length, 0.0, 0.0, 1.0]))[:3]
            )
        return 0.5 * (tips[0] + tips[1])

    def link(self, root: np.ndarray, q: np.ndarray, index: int) -> np.ndarray:
        """World 4x4 of one link (only its chain from the root is computed)."""
        chain = self._chains[index]
        T = root.copy()
        for i in chain[1:]:
            lk = self.links[i]
            assert lk.joint is not None
            T = T @ lk.joint.origin
            T[:3, :3] = T[:3, :3] @ rot_axis(lk.joint.axis, float(q[self._qidx[i]]))
        return T

    def palm(self, root: np.ndarray, q: np.ndarray, side: str) -> np.ndarray:
        return self.link(root, q, self.link_index[f"{LINK_PREFIX}{side}_palm"])

    def geometry(self) -> list[BodyGeometry]:
        return [
            BodyGeometry(name=lk.name, group="demonstrator", shapes=list(lk.shapes))
            for lk in self.links
            if lk.shapes
        ]


def demonstrator_geometry(body: DemonstratorBody | None = None) -> list[BodyGeometry]:
    """Truth geometry: one body per demonstrator link that has shapes (the same order as
    :meth:`Demonstrator.poses`)."""
    return Kinematics(body).geometry()


# ---------------------------------------------------------------------------------------------------------
# scripts (data)


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


NonNeg = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Vec3 = tuple[float, float, float]
_EVENT_RE = re.compile(r"^\s*(grasp|release)(?:\s+(\S+))?\s*$")


class Keyframe(_Model):
    """One keyframe. ``arm`` picks the side that ``pose``, ``hand``, reaches and events apply to.

    * ``pose``: a named arm pose (``poses.toml`` [arm.*] or the script's ``arm_poses``).
    * ``hand``: a named hand pose ([hand.*]: open, relaxed, power, precision, point, fist).
    * ``joints``: explicit targets by full joint name (``r_elbow``, ``head_pan``, ``waist_pitch``...).
    * ``reach``: an object or target name, or a table-frame ``[x, y]`` point on the table top; the palm goes
      there palm ``palm`` (default down). For an object the palm surface touches its near side; with an
      object in the hand, the held object's centre goes to the target (on the table: resting on it).
    * ``reach_point`` (world) / ``reach_local`` (demonstrator frame): a point for the palm surface (or the
      held object's centre).
    * ``point``: an object/target name or table ``[x, y]``: the arm aims at it, hand pose unchanged (use
      ``hand = "point"``).
    * ``offset``: world-frame vector added to any reach target (e.g. hover above).
    * ``grip``: which point of the empty hand goes to the target: ``palm`` (the palm surface touches the
      object's near side: power grasp) or ``pinch`` (the point between thumb and index tips of the
      ``precision`` hand pose goes to the object's centre). ``auto``: pinch for a small sphere (it allows
      only a precision grip), palm otherwise.
    * ``event``: ``"grasp NAME"``, ``"release"`` or ``"release NAME"``, fired when the keyframe time is
      reached.
    """

    t: NonNeg
    arm: Literal["right", "left", "both"] = "right"
    pose: str | None = None
    hand: str | None = None
    joints: dict[str, float] = {}
    reach: str | tuple[float, float] | None = None
    reach_point: Vec3 | None = None
    reach_local: Vec3 | None = None
    point: str | tuple[float, float] | None = None
    offset: Vec3 = (0.0, 0.0, 0.0)
    palm: Literal["down", "forward", "up", "any"] = "down"
    grip: Literal["auto", "palm", "pinch"] = "auto"
    event: str | None = None

    @model_validator(mode="after")
    def _check(self) -> Keyframe:
        kinds = [k for k in ("reach", "reach_point", "reach_local", "point") if getattr(self, k) is not None]
        if len(kinds) > 1:
            raise ValueError(f"at most one of reach, reach_point, reach_local, point (got {kinds})")
        if (kinds or self.event) and self.arm == "both":
            raise ValueError("a reach, point or event needs arm = 'right' or 'left'")
        if self.event is not None:
            m = _EVENT_RE.match(self.event)
            if not m or (m.group(1) == "grasp" and not m.group(2)):
                raise ValueError(
                    f"event must be 'grasp NAME', 'release' or 'release NAME' (got {self.event!r})"
                )
        return self

    @property
    def side(self) -> str:
        return self.arm[0]

    @property
    def sides(self) -> tuple[str, ...]:
        return SIDES if self.arm == "both" else (self.arm[0],)

    @property
    def event_kind(self) -> tuple[str, str | None] | None:
        if self.event is None:
            return None
        m = _EVENT_RE.match(self.event)
        assert m
        return m.group(1), m.group(2)

    def names_used(self) -> list[str]:
        """Object/target names this keyframe refers to."""
        out = [v for v in (self.reach, self.point) if isinstance(v, str)]
        ev = self.event_kind
        if ev and ev[1]:
            out.append(ev[1])
        return out


class DemoScript(_Model):
    """A demonstration: keyframes in time order, played from the time it is started. ``arm`` is the
    default of the keyframes' ``arm``. ``arm_poses``/``hand_poses`` add named poses to the library's."""

    name: str = "demo"
    description: str = ""
    arm: Literal["right", "left", "both"] = "right"
    interpolation: Literal["minimum_jerk", "cubic"] = "minimum_jerk"
    loop: bool = False
    duration: NonNeg | None = None
    grasp_tolerance: Annotated[float, Field(gt=0.0)] = 0.03
    arm_poses: dict[str, dict[str, float]] = {}
    hand_poses: dict[str, dict[str, float]] = {}
    keyframes: list[Keyframe] = Field(min_length=1)

    @model_validator(mode="before")
    @classmethod
    def _default_arm(cls, data: Any) -> Any:
        if isinstance(data, dict) and "arm" in data and isinstance(data.get("keyframes"), list):
            arm = data["arm"]
            kfs = [dict(k, arm=k.get("arm", arm)) if isinstance(k, dict) else k for k in data["keyframes"]]
            data = {**data, "keyframes": kfs}
        return data

    @model_validator(mode="after")
    def _check(self) -> DemoScript:
        lib = pose_library()
        for kind, table, allowed in (
            ("arm pose", self.arm_poses, ARM_JOINTS),
            ("hand pose", self.hand_poses, HAND_JOINTS),
        ):
            for pname, values in table.items():
                for jn, v in values.items():
                    _check_joint_value(jn, v, allowed, f"{kind} '{pname}'")
        arm_names = set(lib.arm) | set(self.arm_poses)
        hand_names = set(lib.hand) | set(self.hand_poses)
        times = [k.t for k in self.keyframes]
        for i, k in enumerate(self.keyframes):
            where = f"keyframe {i} (t={k.t:g})"
            if i and times[i] <= times[i - 1]:
                raise ValueError(f"{where}: times must increase strictly")
            if k.pose is not None and k.pose not in arm_names:
                raise ValueError(f"{where}: unknown arm pose '{k.pose}'{_suggest(k.pose, arm_names)}")
            if k.hand is not None and k.hand not in hand_names:
                raise ValueError(f"{where}: unknown hand pose '{k.hand}'{_suggest(k.hand, hand_names)}")
            for jn, v in k.joints.items():
                _check_joint_value(jn, v, JOINT_NAMES, where)
        if self.duration is not None and self.duration < times[-1]:
            raise ValueError(f"duration {self.duration} is before the last keyframe (t={times[-1]})")
        has_events = any(k.event for k in self.keyframes)
        if has_events and self.loop:
            raise ValueError("a looping script cannot have grasp/release events")
        if has_events and self.interpolation != "minimum_jerk":
            raise ValueError("scripts with grasp/release events must use interpolation = 'minimum_jerk'")
        return self

    @property
    def length(self) -> float:
        return self.duration if self.duration is not None else self.keyframes[-1].t

    def names_used(self) -> set[str]:
        return {n for k in self.keyframes for n in k.names_used()}

    def arm_pose(self, name: str) -> dict[str, float]:
        return self.arm_poses.get(name) or pose_library().arm[name]

    def hand_pose(self, name: str) -> dict[str, float]:
        return self.hand_poses.get(name) or pose_library().hand[name]

    def check_scene(self, scene: SceneConfig | World) -> None:
        """Raise :class:`DemoScriptError` if the script names objects or targets the scene lacks."""
        cfg = scene.config if isinstance(scene, World) else scene
        objects, targets = set(cfg.object_names), set(cfg.target_names)
        for i, k in enumerate(self.keyframes):
            for n in k.names_used():
                ev = k.event_kind
                if ev and ev[1] == n and ev[0] == "grasp":
                    ok, known = n in objects, objects
                else:
                    ok, known = n in objects or n in targets, objects | targets
                if not ok:
                    raise DemoScriptError(
                        f"demo '{self.name}': keyframe {i} (t={k.t:g}): no object '{n}' in scene "
                        f"'{cfg.name}'{_suggest(n, known)} (has: {', '.join(sorted(known)) or 'none'})"
                    )


def _suggest(name: str, known: Any) -> str:
    close = difflib.get_close_matches(name, list(known), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _check_joint_value(name: str, value: float, allowed: Any, where: str) -> None:
    if name not in allowed:
        raise ValueError(f"{where}: unknown joint '{name}'{_suggest(name, allowed)}")
    lo, hi = joint_limits(name)
    if not math.isfinite(value) or not lo - 1e-9 <= value <= hi + 1e-9:
        raise ValueError(f"{where}: joint '{name}' = {value} outside its limits [{lo}, {hi}]")


@dataclass(frozen=True)
class PoseLibrary:
    arm: dict[str, dict[str, float]]
    hand: dict[str, dict[str, float]]


@lru_cache(maxsize=1)
def pose_library() -> PoseLibrary:
    """Named arm and hand poses from ``sim/demos/poses.toml`` (side-agnostic joint names)."""
    data = tomllib.loads(POSES_FILE.read_text())
    extra = set(data) - {"arm", "hand"}
    if extra:
        raise DemoScriptError(f"{POSES_FILE.name}: unknown sections {sorted(extra)}")
    arm = {k: dict(v) for k, v in data.get("arm", {}).items()}
    hand = {k: dict(v) for k, v in data.get("hand", {}).items()}
    try:
        for pname, values in arm.items():
            for jn, v in values.items():
                _check_joint_value(jn, v, ARM_JOINTS, f"arm pose '{pname}'")
        for pname, values in hand.items():
            for jn, v in values.items():
                _check_joint_value(jn, v, HAND_JOINTS, f"hand pose '{pname}'")
    except ValueError as e:
        raise DemoScriptError(f"{POSES_FILE.name}: {e}") from None
    for need in ("rest", "reach_seed"):
        if need not in arm:
            raise DemoScriptError(f"{POSES_FILE.name}: missing arm pose '{need}'")
    return PoseLibrary(arm, hand)


def demo_names() -> list[str]:
    """The shipped demonstration scripts (``sim/demos/*.toml`` except the pose library)."""
    return sorted(p.stem for p in DEMOS_DIR.glob("*.toml") if p != POSES_FILE)


def demo_from_dict(data: dict[str, Any], source: str = "<dict>") -> DemoScript:
    try:
        return DemoScript.model_validate(data)
    except ValidationError as e:
        raise DemoScriptError(f"demo {source}: {one_line_error(e)}") from None


def load_demo(name_or_path: str | Path, scene: SceneConfig | World | None = None) -> DemoScript:
    """Load a script: a bare name picks ``sim/demos/<name>.toml``. With ``scene``, also check that the
    objects and targets it names exist. Errors raise :class:`DemoScriptError` (one line)."""
    s = str(name_or_path)
    path = (
        Path(s)
        if (s.endswith(".toml") or "/" in s or isinstance(name_or_path, Path))
        else DEMOS_DIR / f"{s}.toml"
    )
    if not path.is_file():
        raise DemoScriptError(f"demo '{s}': no such file {path} (shipped demos: {', '.join(demo_names())})")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise DemoScriptError(f"demo {path.name}: TOML error: {e}".replace("\n", " ")) from None
    data.setdefault("name", path.stem)
    script = demo_from_dict(data, source=path.name)
    if scene is not None:
        script.check_scene(scene)
    return script


# ---------------------------------------------------------------------------------------------------------
# the puppet in SAPIEN


def demonstrator_root(scene_cfg: SceneConfig, cfg: DemonstratorConfig) -> np.ndarray:
    """World 4x4 of the demonstrator frame for an azimuth about the table centre (0 deg: the robot's side,
    180 deg: across the table, counter-clockwise seen from above), facing the table centre."""
    a = math.radians(cfg.azimuth_deg)
    out = np.array([-math.cos(a), -math.sin(a), 0.0])  # from the table centre toward the demonstrator
    if cfg.distance is not None:
        d = cfg.distance
    else:
        d = scene_cfg.table.edge_distance(out) + cfg.clearance + cfg.body.torso_depth / 2
    c = scene_cfg.table.center
    return transform((c[0] + d * out[0], c[1] + d * out[1], 0.0), rot_axis((0, 0, 1), a))


@dataclass
class DemoEvent:
    t: float
    kind: str  # "grasp" | "release"
    side: str
    obj: str | None
    ok: bool
    detail: str = ""


@dataclass
class _Held:
    name: str
    rel: np.ndarray  # object pose in the palm frame (4x4)


@dataclass
class _Playback:
    script: DemoScript
    start: float
    loop: bool
    q_start: np.ndarray
    resolved: dict[int, np.ndarray] = field(default_factory=dict)
    next_kf: int = 0
    cycle: int = 0


class Demonstrator:
    """The puppet in a SAPIEN scene. ``world`` (optional) gives it objects to reach for and grasp.

    ``step(t)`` (t: simulation seconds) advances the playing script and writes the joint positions; call it
    before stepping physics. Held objects are driven as kinematic bodies to follow the palm.
    """

    def __init__(
        self,
        scene: sapien.Scene,
        world: World | None = None,
        config: DemonstratorConfig | None = None,
        scene_config: SceneConfig | None = None,
    ) -> None:
        import sapien

        self.scene = scene
        self.world = world
        self.scene_config = scene_config or (world.config if world is not None else SceneConfig())
        self.config = config or self.scene_config.demonstrator
        self.kin = Kinematics(self.config.body)
        self.root = demonstrator_root(self.scene_config, self.config)
        self.q = np.zeros(len(JOINT_NAMES))
        self._apply_named(self.q, "rest", SIDES, "relaxed")
        self._pinch = {side: self.kin.pinch_point(side) for side in SIDES}
        self.held: dict[str, _Held] = {}
        self.events: list[DemoEvent] = []
        self.playback: _Playback | None = None
        self.t = 0.0

        ab = scene.create_articulation_builder()
        builders: list[Any] = []
        for lk in self.kin.links:
            lb = ab.create_link_builder(None if lk.parent is None else builders[lk.parent])
            lb.set_name(lk.name)
            if lk.joint is not None:
                rj = _rot_x_to(lk.joint.axis)
                lb.set_joint_name(LINK_PREFIX + lk.joint.name)
                lb.set_joint_properties(
                    "revolute",
                    [[lk.joint.lower, lk.joint.upper]],
                    sapien.Pose(lk.joint.origin @ transform(R=rj)),
                    sapien.Pose(transform(R=rj)),
                )
            for s in lk.shapes:
                _add_visual(lb, s)
            lb.set_mass_and_inertia(0.2, sapien.Pose(), [1e-3, 1e-3, 1e-3])
            builders.append(lb)
        ab.set_initial_pose(sapien.Pose(self.root))
        self.articulation = ab.build(fix_root_link=True)
        self.articulation.set_name("demonstrator")
        for link in self.articulation.links:
            link.disable_gravity = True
        names = [j.name.removeprefix(LINK_PREFIX) for j in self.articulation.active_joints]
        self._to_sapien = np.array([JOINT_INDEX[n] for n in names])  # sapien qpos[i] = q[_to_sapien[i]]
        by_name = {lk.name: lk for lk in self.articulation.links}
        self._truth_links = [by_name[g.name] for g in self.kin.geometry()]
        self._zero_qvel = np.zeros(self.articulation.dof, dtype=np.float32)
        self._written: np.ndarray | None = None
        self._write()
        if self.config.script:
            self.play(self.config.script, start_time=self.config.start_s, loop=self.config.loop)

    # ---- placement ----
    def set_azimuth(self, azimuth_deg: float, distance: float | None = None) -> None:
        """Move the demonstrator around the table (``distance`` None: at the table edge plus clearance)."""
        import sapien

        self.config = self.config.model_copy(update={"azimuth_deg": float(azimuth_deg), "distance": distance})
        self.root = demonstrator_root(self.scene_config, self.config)
        self.articulation.set_root_pose(sapien.Pose(self.root))
        self._write(force=True)

    @property
    def azimuth_deg(self) -> float:
        return self.config.azimuth_deg

    @property
    def joint_names(self) -> list[str]:
        return list(JOINT_NAMES)

    @property
    def link_names(self) -> list[str]:
        return [g.name for g in self.kin.geometry()]

    # ---- queries (from the numpy kinematics; they match SAPIEN's link poses) ----
    def link_transform(self, link: str) -> np.ndarray:
        name = link if link.startswith(LINK_PREFIX) else LINK_PREFIX + link
        return self.kin.fk(self.root, self.q)[self.kin.link_index[name]]

    def palm_transform(self, side: str = "r") -> np.ndarray:
        return self.kin.palm(self.root, self.q, side[0])

    def grasp_point(self, side: str = "r") -> np.ndarray:
        """World position of the palm-surface point that reaches for objects."""
        T = self.palm_transform(side)
        return T[:3, :3] @ self.kin.hand.grasp_point + T[:3, 3]

    def wrist_position(self, side: str = "r") -> np.ndarray:
        return self.link_transform(f"{side[0]}_palm")[:3, 3].copy()

    def joint_positions(self) -> dict[str, float]:
        return {n: float(v) for n, v in zip(JOINT_NAMES, self.q, strict=True)}

    def set_joint_positions(self, values: dict[str, float]) -> None:
        """Set joints directly (outside any script; the next ``step`` of a playing script overrides them)."""
        for n, v in values.items():
            lo, hi = joint_limits(n)
            self.q[JOINT_INDEX[n]] = min(max(float(v), lo), hi)
        self._write()

    # ---- playback ----
    def play(
        self, script: DemoScript | str | Path, start_time: float | None = None, loop: bool | None = None
    ) -> DemoScript:
        """Start a script at ``start_time`` (default: the last stepped time). Before its first keyframe the
        puppet moves from its current posture. Objects the script names must exist in the world."""
        s = script if isinstance(script, DemoScript) else load_demo(script)
        if any(n for n in s.names_used()):
            if self.world is None:
                raise DemoScriptError(f"demo '{s.name}' names objects but the demonstrator has no world")
            s.check_scene(self.world)
        self.playback = _Playback(
            s,
            self.t if start_time is None else float(start_time),
            s.loop if loop is None else loop,
            self.q.copy(),
        )
        return s

    def stop(self) -> None:
        """Stop the script; the puppet holds its posture (and whatever it holds)."""
        self.playback = None

    def reset(self) -> None:
        """Stop, let go of held objects (they drop), back to the rest posture, forget the events."""
        self.playback = None
        for side in list(self.held):
            self._release(side, self.kin.palm(self.root, self.q, side))
        self._apply_named(self.q, "rest", SIDES, "relaxed")
        self.q[[JOINT_INDEX[n] for n in BODY_JOINTS]] = 0.0
        self.events.clear()
        self._write()

    @property
    def finished(self) -> bool:
        pb = self.playback
        return pb is None or (not pb.loop and self.t - pb.start >= pb.script.length)

    def step(self, t: float) -> None:
        """Advance to simulation time ``t``: fire the events passed, interpolate, write joints, move held
        objects."""
        self.t = float(t)
        pb = self.playback
        if pb is not None and self.t >= pb.start:
            tau = self.t - pb.start
            n = len(pb.script.keyframes)
            period = pb.script.length
            if pb.loop and period > 0:
                cycle = int(tau // period)
                if cycle != pb.cycle:
                    pb.q_start = self._q_kf(pb, n - 1).copy()
                    pb.resolved.clear()
                    pb.next_kf, pb.cycle = 0, cycle
                tau -= cycle * period
            while pb.next_kf < n and pb.script.keyframes[pb.next_kf].t <= tau:
                k = pb.next_kf
                qk = self._q_kf(pb, k)
                if pb.script.keyframes[k].event:
                    self._fire(pb.script, pb.script.keyframes[k], qk)
                pb.next_kf += 1
            self.q = self._interpolate(pb, tau)
        self._write()

    def _fire(self, script: DemoScript, kf: Keyframe, qk: np.ndarray) -> None:
        kind, obj = kf.event_kind  # type: ignore[misc]
        side = kf.side
        palm = self.kin.palm(self.root, qk, side)
        assert self.world is not None
        if kind == "grasp":
            assert obj is not None
            for other, h in list(self.held.items()):
                if h.name == obj:
                    del self.held[other]
            d = min(
                self.world.distance_to_surface(obj, palm[:3, :3] @ g + palm[:3, 3])
                for g in (self.kin.hand.grasp_point, self._pinch[side])
            )
            if d > script.grasp_tolerance:
                msg = f"hand {d * 100:.1f} cm from '{obj}' (tolerance {script.grasp_tolerance * 100:.1f} cm)"
                log.warning("demonstrator grasp at t=%.2f failed: %s", self.t, msg)
                self.events.append(DemoEvent(self.t, kind, side, obj, False, msg))
                return
            if side in self.held:
                self._release(side, palm)
            op = self.world.object_pose(obj)
            self.world.hold(obj)
            self.held[side] = _Held(obj, np.linalg.inv(palm) @ pose_matrix(op.position, op.quaternion))
            self.events.append(DemoEvent(self.t, kind, side, obj, True))
        else:
            h = self.held.get(side)
            if h is None or (obj is not None and h.name != obj):
                self.events.append(DemoEvent(self.t, kind, side, obj, False, "nothing held"))
                return
            self._release(side, palm)
            self.events.append(DemoEvent(self.t, kind, side, h.name, True))

    def _release(self, side: str, palm: np.ndarray) -> None:
        h = self.held.pop(side)
        T = palm @ h.rel
        assert self.world is not None
        self.world.release(h.name, T[:3, 3], quat_from_matrix(T[:3, :3]))

    def _q_kf(self, pb: _Playback, k: int) -> np.ndarray:
        if k < 0:
            return pb.q_start
        if k not in pb.resolved:
            prev = self._q_kf(pb, k - 1)
            pb.resolved[k] = self._resolve(pb.script, pb.script.keyframes[k], prev)
        return pb.resolved[k]

    def _interpolate(self, pb: _Playback, tau: float) -> np.ndarray:
        kfs = pb.script.keyframes
        times = [kf.t for kf in kfs]
        n = len(kfs)
        if tau >= times[-1]:
            return self._q_kf(pb, n - 1).copy()
        if tau < times[0]:
            k0, t0, t1 = -1, 0.0, times[0]
        else:
            k0 = max(i for i in range(n) if times[i] <= tau)
            t0, t1 = times[k0], times[k0 + 1]
        qa, qb = self._q_kf(pb, k0), self._q_kf(pb, k0 + 1)
        u = (tau - t0) / (t1 - t0) if t1 > t0 else 1.0
        if pb.script.interpolation == "minimum_jerk" or k0 < 0:
            s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
            return qa + (qb - qa) * s
        # cubic Hermite with Catmull-Rom tangents (zero at the ends unless the loop closes on itself)
        closed = pb.loop and np.allclose(self._q_kf(pb, 0), self._q_kf(pb, n - 1), atol=1e-6)

        def tangent(i: int) -> np.ndarray:
            if 0 < i < n - 1:
                return (self._q_kf(pb, i + 1) - self._q_kf(pb, i - 1)) / (times[i + 1] - times[i - 1])
            if closed and n > 2:
                return (self._q_kf(pb, 1) - self._q_kf(pb, n - 2)) / (
                    (times[1] - times[0]) + (times[-1] - times[-2])
                )
            return np.zeros_like(qa)

        h = t1 - t0
        m0, m1 = tangent(k0) * h, tangent(k0 + 1) * h
        u2, u3 = u * u, u * u * u
        q = (2 * u3 - 3 * u2 + 1) * qa + (u3 - 2 * u2 + u) * m0 + (-2 * u3 + 3 * u2) * qb + (u3 - u2) * m1
        lo = np.array([joint_limits(jn)[0] for jn in JOINT_NAMES])
        hi = np.array([joint_limits(jn)[1] for jn in JOINT_NAMES])
        return np.clip(q, lo, hi)

    # ---- keyframe resolution ----
    def _apply_named(
        self,
        q: np.ndarray,
        arm_pose: str | None,
        sides: tuple[str, ...],
        hand_pose: str | None,
        script: DemoScript | None = None,
    ) -> None:
        lib = pose_library()
        for side in sides:
            if arm_pose is not None:
                values = script.arm_pose(arm_pose) if script else lib.arm[arm_pose]
                for jn, v in values.items():
                    q[JOINT_INDEX[f"{side}_{jn}"]] = v
            if hand_pose is not None:
                values = script.hand_pose(hand_pose) if script else lib.hand[hand_pose]
                for jn, v in values.items():
                    q[JOINT_INDEX[f"{side}_{jn}"]] = v

    def _resolve(self, script: DemoScript, kf: Keyframe, prev: np.ndarray) -> np.ndarray:
        q = prev.copy()
        self._apply_named(q, kf.pose, kf.sides, kf.hand, script)
        for jn, v in kf.joints.items():
            q[JOINT_INDEX[jn]] = v
        if (
            kf.reach is not None
            or kf.reach_point is not None
            or kf.reach_local is not None
            or kf.point is not None
        ):
            q = self._solve_keyframe(kf, q)
        return q

    def _named_target(self, name: str, held: str | None) -> tuple[np.ndarray, bool]:
        """World point for a reach target name and whether it is an object to grasp (not a table place)."""
        assert self.world is not None
        if name in self.world.objects:
            return self.world.object_position(name), True
        return np.asarray(self.world.targets[name], dtype=float), False

    def _table_point(self, xy: tuple[float, float]) -> np.ndarray:
        return self.scene_config.table.to_world((xy[0], xy[1], 0.0))

    def _palm_normal(self, palm: str) -> np.ndarray | None:
        if palm == "down":
            return np.array([0.0, 0.0, -1.0])
        if palm == "up":
            return np.array([0.0, 0.0, 1.0])
        if palm == "forward":
            return self.root[:3, 0].copy()
        return None

    def _solve_keyframe(self, kf: Keyframe, q: np.ndarray) -> np.ndarray:
        side = kf.side
        n_des = self._palm_normal(kf.palm)
        held = self.held.get(side)
        held_name = held.name if held is not None else None
        pinch = kf.grip == "pinch" or (
            kf.grip == "auto"
            and isinstance(kf.reach, str)
            and self.world is not None
            and kf.reach in self.world.objects
            and self.world.config.object(kf.reach).kind == "small_sphere"
        )
        if held is not None:
            g_local = held.rel[:3, 3].copy()
        else:
            g_local = self._pinch[side] if pinch else self.kin.hand.grasp_point
        offset = np.asarray(kf.offset, dtype=float)
        if kf.point is not None:
            target = (
                self._named_target(kf.point, held_name)[0]
                if isinstance(kf.point, str)
                else self._table_point(kf.point)
            ) + offset
            shoulder = self.kin.fk(self.root, q)[self.kin.link_index[f"{LINK_PREFIX}{side}_shoulder_a"]][
                :3, 3
            ]
            u = target - shoulder
            dist = float(np.linalg.norm(u))
            reach = (
                self.config.body.upper_arm + self.config.body.forearm + float(self.kin.hand.grasp_point[0])
            )
            u = u / max(dist, 1e-9)
            goal = shoulder + u * max(min(0.9 * reach, dist - 0.08), 0.1)  # arm nearly straight
            # the fingers (palm x axis) along the line of sight from the shoulder to the target
            return self._ik(q, side, goal, u, self.kin.hand.grasp_point, what=f"point at {kf.point}", axis=0)
        if kf.reach is not None:
            if isinstance(kf.reach, str):
                p, is_object = self._named_target(kf.reach, held_name)
                if is_object and kf.reach != held_name and not pinch:
                    # touch the object's near side: its support point toward the palm
                    assert self.world is not None
                    d = n_des if n_des is not None else np.array([0.0, 0.0, -1.0])
                    p = p - d * self.world.half_extent(kf.reach, d)
                elif held_name is not None and not is_object:
                    p = p + np.array([0.0, 0.0, self._held_support(held_name)])
            else:
                p = self._table_point(kf.reach)
                if held_name is not None:
                    p = p + np.array([0.0, 0.0, self._held_support(held_name)])
            what = f"reach {kf.reach}"
        elif kf.reach_point is not None:
            p, what = np.asarray(kf.reach_point, dtype=float), f"reach_point {kf.reach_point}"
        else:
            assert kf.reach_local is not None
            p = self.root[:3, :3] @ np.asarray(kf.reach_local, dtype=float) + self.root[:3, 3]
            what = f"reach_local {kf.reach_local}"
        return self._ik(q, side, p + offset, n_des, g_local, what=what)

    def _held_support(self, name: str) -> float:
        assert self.world is not None
        return self.world.half_extent(name, np.array([0.0, 0.0, -1.0]))

    def _ik(
        self,
        q0: np.ndarray,
        side: str,
        goal: np.ndarray,
        n_des: np.ndarray | None,
        g_local: np.ndarray,
        what: str = "",
        axis: int = 2,
    ) -> np.ndarray:
        """Inverse kinematics of the arm of ``side`` plus the waist: put the palm point ``g_local`` (palm
        frame) at ``goal`` with the palm's ``axis`` (2: the palm normal, 0: the finger direction) along
        ``n_des`` (None: free). Seeds: the current posture (kept if it gets there, for smooth motion), then
        the library's ``reach_seed``; the better result wins. Deterministic."""
        seeds = [q0.copy()]
        alt = q0.copy()
        self._apply_named(alt, "reach_seed", (side,), None)
        seeds.append(alt)
        best, best_cost, best_pos = q0, math.inf, math.inf
        for i, seed in enumerate(seeds):
            q, pos_err, n_err = self._dls(seed, side, goal, n_des, g_local, axis)
            cost = pos_err + 0.02 * n_err
            if cost < best_cost - 1e-9:
                best, best_cost, best_pos = q, cost, pos_err
            if i == 0 and pos_err < 2e-3 and n_err < 0.1:
                break  # the current posture leads there: keep that branch (smooth motion between keyframes)
        if best_pos > 0.01:
            log.warning("demonstrator (%s arm) cannot %s: off by %.1f cm", side, what, best_pos * 100)
        return best

    def _dls(
        self,
        q: np.ndarray,
        side: str,
        goal: np.ndarray,
        n_des: np.ndarray | None,
        g_local: np.ndarray,
        axis: int = 2,
        iters: int = 150,
    ) -> tuple[np.ndarray, float, float]:
        """Damped least squares for the palm point and one palm axis; in the null space of that task the
        joints drift toward mid-range and the waist toward upright (it leans only when the arm needs it)."""
        q = q.copy()
        names = ["waist_pitch"] + [f"{side}_{j}" for j in ARM_JOINTS]
        idx = [JOINT_INDEX[n] for n in names]
        lo = np.array([joint_limits(n)[0] for n in names])
        hi = np.array([joint_limits(n)[1] for n in names])
        pref = np.where(np.arange(len(names)) == 0, 0.0, 0.5 * (lo + hi))
        k_null = np.array([0.3] + [0.05] * len(ARM_JOINTS))
        palm_i = self.kin.link_index[f"{LINK_PREFIX}{side}_palm"]
        w_n, lam = 0.3, 0.02
        pos_err = n_err = math.inf
        for _ in range(iters):
            T, axes = self.kin.joint_frames(self.root, q)
            palm = T[palm_i]
            g = palm[:3, :3] @ g_local + palm[:3, 3]
            n = palm[:3, axis]
            e_pos = goal - g
            pos_err = float(np.linalg.norm(e_pos))
            if n_des is not None:
                e_n = n_des - n
                n_err = float(np.linalg.norm(e_n))
                e = np.concatenate([e_pos, w_n * e_n])
            else:
                n_err = 0.0
                e = e_pos
            if pos_err < 2e-4 and n_err < 2e-3:
                break
            J = np.zeros((e.shape[0], len(idx)))
            for c, jn in enumerate(names):
                a, o = axes[jn]
                J[:3, c] = np.cross(a, g - o)
                if n_des is not None:
                    J[3:6, c] = w_n * np.cross(a, n)
            J_pinv = J.T @ np.linalg.inv(J @ J.T + lam * lam * np.eye(J.shape[0]))
            dq = J_pinv @ e + (np.eye(len(idx)) - J_pinv @ J) @ (-k_null * (q[idx] - pref))
            norm = float(np.linalg.norm(dq))
            if norm > 0.3:
                dq *= 0.3 / norm
            q[idx] = np.clip(q[idx] + dq, lo, hi)
        return q, pos_err, n_err

    # ---- writing to SAPIEN ----
    def _write(self, force: bool = False) -> None:
        """Write the joints to SAPIEN and drive held objects; nothing to do when nothing moved (the puppet
        has no gravity and no contacts, and a kinematic body stays where it was driven)."""
        if not force and self._written is not None and np.array_equal(self._written, self.q):
            return
        if self.held and self.world is not None:  # e.g. world.reset() made an object dynamic again
            self.held = {side: h for side, h in self.held.items() if self.world.is_held(h.name)}
        art = self.articulation
        art.set_qpos(self.q[self._to_sapien].astype(np.float32))
        art.set_qvel(self._zero_qvel)
        self._written = self.q.copy()
        if self.held and self.world is not None:
            for side, h in self.held.items():
                P = self.kin.palm(self.root, self.q, side) @ h.rel
                self.world.move_held(h.name, P[:3, 3], quat_from_matrix(P[:3, :3]))

    # ---- truth ----
    def geometry(self) -> list[BodyGeometry]:
        return self.kin.geometry()

    def poses(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Names, world positions (N x 3) and quaternions (N x 4, w x y z) of the links with shapes."""
        names = [lk.name for lk in self._truth_links]
        pos = np.empty((len(names), 3))
        quat = np.empty((len(names), 4))
        for i, lk in enumerate(self._truth_links):
            p = lk.entity_pose
            pos[i] = p.p
            quat[i] = p.q
        return names, pos, quat


def demonstrator_poses(demo: Demonstrator) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Truth poses of the demonstrator's links (same order as :func:`demonstrator_geometry`)."""
    return demo.poses()


def build_demonstrator(
    scene: sapien.Scene, world: World | None = None, config: DemonstratorConfig | None = None
) -> Demonstrator | None:
    """The demonstrator of ``world``'s scene config (or ``config``), or None when it is disabled."""
    cfg = config or (world.config.demonstrator if world is not None else DemonstratorConfig())
    if not cfg.enabled:
        return None
    return Demonstrator(scene, world, cfg)


def _add_visual(builder: Any, s: Shape) -> None:
    import sapien

    pose = sapien.Pose(np.asarray(s.position, dtype=np.float32), np.asarray(s.quaternion, dtype=np.float32))
    mat = sapien.render.RenderMaterial(base_color=list(s.rgba))
    mat.roughness = 0.7
    if s.kind == "box":
        builder.add_box_visual(pose=pose, half_size=list(s.size), material=mat)
    elif s.kind == "sphere":
        builder.add_sphere_visual(pose=pose, radius=s.size[0], material=mat)
    elif s.kind == "capsule":
        builder.add_capsule_visual(pose=pose, radius=s.size[0], half_length=s.size[1], material=mat)
    else:
        builder.add_cylinder_visual(pose=pose, radius=s.size[0], half_length=s.size[1], material=mat)
