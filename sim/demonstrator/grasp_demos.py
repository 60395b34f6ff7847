"""Grasp demonstrations (thesis section 3.2.4, Fig. 3.6): the demonstrator across the table takes an object with
a power grasp or a precision grip, lifts it, holds it, puts it back and lets go, from six places around the
table, each sequence with its own approach, object placement and hand orientation.

The thesis' data set: "three objects, two grasps with six different azimuths", sixty sequences; the small sphere
allows only a precision grip, the large sphere only a power grasp, the box both (:data:`ALLOWED`). Here a
sequence is a :class:`GraspDemoSpec` (object, grasp, azimuth, placement seed, variation seed) and its script, a
:class:`~sim.demonstrator.script.DemoScript` made by :func:`grasp_demo_script` (data: the same spec gives the
same script), played by :meth:`sim.body_sim.BodySim.demonstrate`; :func:`demonstration_set` lists a data set
(by default 3 per (object, grasp) pair and azimuth: 72).

Where (measured with the puppet's kinematics, tests/sim/test_grasp_demos.py):

* The object lies alone on the table (the others put away) in the scene's ``demo`` region when it has one
  (sim/scenes/grasp.toml: the middle of the table, world x 0.39-0.55, y -0.08 to 0.08), else in its own region
  (:func:`demo_placement`): straight ahead of the robot, clear of its hand at HOME (y -0.26), and within the
  demonstrator's reach from each of its places.
* :data:`AZIMUTHS`: 90, 126, 162, 198, 234, 270 deg, 36 deg apart (180: across the table facing the robot; 90 and
  270: at the table's right and left ends, seen side-on). Every one is on the far half of the circle, so the
  demonstrator's body is never between the robot's eyes and the object: the hand around the object is in front
  of it (the robot looking at the object sees it against the table or the demonstrator's shirt). At the ends
  (torso 0.66 m from the table centre) the demonstrator leans (waist pitch about 0.35 rad) to reach; across
  (0.41 m) it does not.
* The hand (:func:`demo_arm`): the right one at every azimuth. The object is straight ahead of the demonstrator
  (it faces the table centre), so the right hand reaches it naturally everywhere; at 90-162 deg it is the hand
  away from the robot, whose arm (y -0.26 at HOME) the left arm would cross; and the robot's own hand is a
  right hand, so its visuo-motor map sees the same chirality in the demonstrator's.

The script (:func:`grasp_demo_script`, times in :data:`TIMING`, 5.9 s: 177 control ticks at the body's 30 Hz):
from rest (hands on the table edge, hand relaxed), the other arm drops to hang beside the body (out of the robot's
view: the only hand near the object is the grasping one), the hand opens and goes to a hover point above the object
(``offset`` drawn from ``variation_seed``: 6-12 cm up and up to 6 cm toward the demonstrator's side, so the
approach comes from a different direction each time), descends to it (grip ``palm``: the palm surface on the
object's near side, a power grasp; ``pinch``: the point between the thumb and index tips on the object's centre,
for the box its top 1.2 cm, a precision grip), closes to the ``power`` or ``precision`` hand pose and fires
``grasp OBJECT``, lifts it 8-12 cm, holds it 1 s, puts it down (2 mm above where it lay), opens and fires
``release``, withdraws upward and goes back to rest. The hand's orientation is drawn too: the palm normal tilted
by up to 15 deg from straight down (in any direction) and the fingers turned 35-50 deg inward from straight
ahead (``palm_local``/``fingers_local`` of the keyframes: the whole hand orientation, where the arm can take it
at that point). The demonstrator looks at the object. The hand is closed (the grasp pose, on the object) from
``TIMING.closed`` to ``TIMING.down`` (2.0-4.3 s: 2.3 s): :func:`closed_phase`, the ground truth of which frames
show the grasp (for evaluation only).

:func:`robot_hand_motors` expresses the demonstrator's hand joints as the robot's 4 hand motors (the tendon
coupling of :data:`sim.robot.TENDONS`): ground-truth motor labels for evaluating a visuo-motor map on the
demonstrator's hand (evaluation only; the robot's learning never sees them).

This module is not re-exported by :mod:`sim.demonstrator` (it needs :mod:`sim.world`, which imports that package).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from sim.demonstrator.joints import joint_limits
from sim.demonstrator.kinematics import demonstrator_root
from sim.demonstrator.script import DemoScript, demo_from_dict, pose_library
from skills.rotations import axis_angle

if TYPE_CHECKING:
    from sim.scene_config import SceneConfig
    from sim.world import ObjectPose

GraspKind = Literal["precision", "power"]

ALLOWED: dict[str, tuple[GraspKind, ...]] = {
    "small_sphere": ("precision",),
    "large_sphere": ("power",),
    "box": ("precision", "power"),
}
"""Object -> the grasps it allows (thesis 3.2.4: the small sphere only a precision grip, the large one only a power
grasp, the box both)."""

OBJECTS: tuple[str, ...] = tuple(ALLOWED)
GRASPS: tuple[GraspKind, ...] = ("precision", "power")
PAIRS: tuple[tuple[str, GraspKind], ...] = tuple((o, g) for o, gs in ALLOWED.items() for g in gs)
"""The 4 (object, grasp) pairs demonstrated."""

AZIMUTHS: tuple[float, ...] = (90.0, 126.0, 162.0, 198.0, 234.0, 270.0)
"""The demonstrator's six places [deg about the table centre, 180: across the table facing the robot]."""

DEMO_REGION = "demo"
"""The scene region where the demonstrated object is put (the object's own region when the scene has none)."""

HAND_POSE: dict[GraspKind, str] = {"precision": "precision", "power": "power"}
GRIP: dict[GraspKind, Literal["pinch", "palm"]] = {"precision": "pinch", "power": "palm"}

PINCH_BELOW_TOP = 0.012
"""A precision grip on the box takes its top this deep [m] (the pinch point below the top face)."""
IDLE_ARM_POSE = "hang"
"""The other arm leaves the table edge while the hand demonstrates (back at the end): hanging beside the body, out
of the robot's view, so that the only hand near the object is the one that grasps it."""
PUT_DOWN_GAP = 0.002
"""The object is let go this far [m] above where it was taken (it drops onto the table)."""


@dataclass(frozen=True)
class GraspDemoTiming:
    """Keyframe times [s from the script start]. The hand is in the grasp pose, on the object, from ``closed`` to
    ``down`` (it closes from ``contact`` to ``closed`` and opens from ``down`` to ``released``)."""

    hover: float = 1.0  #: open hand above the object
    contact: float = 1.6  #: open hand at the object
    closed: float = 2.0  #: hand closed, ``grasp OBJECT``
    lifted: float = 2.7  #: lifted
    hold_end: float = 3.7  #: held still 1 s
    down: float = 4.3  #: put down
    released: float = 4.6  #: hand open, ``release``
    retreat: float = 5.1  #: hand withdrawn above the object
    rest: float = 5.9  #: back at rest: the script's duration

    @property
    def duration(self) -> float:
        return self.rest

    @property
    def t_start_closed(self) -> float:
        return self.closed

    @property
    def t_end_closed(self) -> float:
        return self.down


TIMING = GraspDemoTiming()


def closed_phase(spec: GraspDemoSpec | None = None) -> tuple[float, float]:
    """(t_start_closed, t_end_closed) [s from the script start]: the frames where the hand holds the grasp pose
    on the object (the same for every spec). Ground truth for evaluation only."""
    return TIMING.t_start_closed, TIMING.t_end_closed


class GraspDemoSpec(BaseModel):
    """One demonstration: ``object`` taken with ``grasp`` (a pair of :data:`ALLOWED`) by the demonstrator at
    ``azimuth_deg``, the object placed by ``place_seed``, the approach and hand orientation drawn from
    ``variation_seed``. Seeds below 2**31 (they travel as float64 in the body's command log)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    object: str
    grasp: GraspKind
    azimuth_deg: float = Field(allow_inf_nan=False)
    place_seed: int = Field(ge=0, lt=2**31)
    variation_seed: int = Field(ge=0, lt=2**31)

    @model_validator(mode="after")
    def _allowed(self) -> GraspDemoSpec:
        if self.object not in ALLOWED:
            raise ValueError(f"no grasp demonstration of '{self.object}' (objects: {', '.join(ALLOWED)})")
        if self.grasp not in ALLOWED[self.object]:
            raise ValueError(f"'{self.object}' allows only {' or '.join(ALLOWED[self.object])} grasps, not "
                             f"{self.grasp}")
        return self

    @property
    def arm(self) -> Literal["right", "left"]:
        return demo_arm(self.azimuth_deg)

    @property
    def name(self) -> str:
        return (f"grasp_{self.object}_{self.grasp}_az{self.azimuth_deg:g}_p{self.place_seed}"
                f"_v{self.variation_seed}")


SPEC_VALUES = 5
"""Numbers per spec in the command log: azimuth, object index (:data:`OBJECTS`), grasp index (:data:`GRASPS`),
place seed, variation seed."""


def encode_spec(spec: GraspDemoSpec) -> np.ndarray:
    """The spec as :data:`SPEC_VALUES` float64 numbers (exact: the seeds are below 2**31)."""
    return np.array([spec.azimuth_deg, OBJECTS.index(spec.object), GRASPS.index(spec.grasp), spec.place_seed,
                     spec.variation_seed], dtype=np.float64)


def decode_spec(values: Sequence[float] | np.ndarray) -> GraspDemoSpec:
    v = [float(x) for x in values]
    if len(v) != SPEC_VALUES:
        raise ValueError(f"a grasp demonstration is {SPEC_VALUES} numbers, not {len(v)}")
    return GraspDemoSpec(object=OBJECTS[int(v[1])], grasp=GRASPS[int(v[2])], azimuth_deg=v[0],
                         place_seed=int(v[3]), variation_seed=int(v[4]))


def demo_arm(azimuth_deg: float) -> Literal["right", "left"]:
    """The hand the demonstrator uses at an azimuth: the right one everywhere (see the module docstring)."""
    return "right"


def demonstration_set(per_cell: int = 3, azimuths: Sequence[float] = AZIMUTHS, seed: int = 0) -> list[GraspDemoSpec]:
    """``per_cell`` demonstrations of every (object, grasp) pair (:data:`PAIRS`) at every azimuth, seeds drawn from
    ``seed``: repetition by repetition (each a sweep of azimuths x pairs), so that a data set with more per cell
    begins with the one with fewer. The default: 3 x 6 x 4 = 72 sequences (the thesis had 60)."""
    if per_cell < 0:
        raise ValueError(f"per_cell must be >= 0, not {per_cell}")
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(per_cell):
        for az in azimuths:
            for obj, grasp in PAIRS:
                p, v = (int(x) for x in rng.integers(0, 2**31, size=2))
                out.append(GraspDemoSpec(object=obj, grasp=grasp, azimuth_deg=float(az), place_seed=p,
                                         variation_seed=v))
    return out


# ---------------------------------------------------------------------------------------------------------
# the variation drawn from the seed


@dataclass(frozen=True)
class GraspVariation:
    """What ``variation_seed`` draws (demonstrator frame D: x forward, y left, z up)."""

    hover_local: tuple[float, float, float]  #: hover point from the grasp point [m]
    palm_tilt_deg: float  #: palm normal away from straight down
    palm_tilt_dir_deg: float  #: the direction it tilts to (about z of D; 0: forward)
    finger_yaw_deg: float  #: the fingers from straight ahead, inward (toward the body's midline)
    lift_m: float

    def palm_local(self, arm: str) -> tuple[float, float, float]:
        d = math.radians(self.palm_tilt_dir_deg)
        sign = 1.0 if arm == "right" else -1.0  # the left hand mirrors the right one (y -> -y)
        n = axis_angle((math.cos(d), sign * math.sin(d), 0.0), math.radians(self.palm_tilt_deg)) @ np.array(
            [0.0, 0.0, -1.0])
        return (float(n[0]), float(n[1]), float(n[2]))

    def fingers_local(self, arm: str) -> tuple[float, float, float]:
        y = math.radians(self.finger_yaw_deg) * (1.0 if arm == "right" else -1.0)  # inward: left for the right hand
        return (math.cos(y), math.sin(y), 0.0)


HOVER_HEIGHT = (0.06, 0.12)
HOVER_BACK = (0.0, 0.06)  #: horizontal distance of the hover point, toward the demonstrator's side
HOVER_SPREAD_DEG = 60.0  #: its direction, within this of straight back toward the demonstrator
PALM_TILT_DEG = (0.0, 15.0)
FINGER_YAW_DEG = (35.0, 50.0)
LIFT_M = (0.08, 0.12)


def variation(spec: GraspDemoSpec) -> GraspVariation:
    """The approach and hand orientation of ``spec`` (numpy PCG64 seeded by ``variation_seed``)."""
    rng = np.random.default_rng(spec.variation_seed)
    h = rng.uniform(*HOVER_HEIGHT)
    r = rng.uniform(*HOVER_BACK)
    phi = math.radians(180.0 + rng.uniform(-HOVER_SPREAD_DEG, HOVER_SPREAD_DEG))
    tilt = rng.uniform(*PALM_TILT_DEG)
    tilt_dir = rng.uniform(0.0, 360.0)
    yaw = rng.uniform(*FINGER_YAW_DEG)
    lift = rng.uniform(*LIFT_M)
    return GraspVariation((r * math.cos(phi), r * math.sin(phi), h), float(tilt), float(tilt_dir), float(yaw),
                          float(lift))


# ---------------------------------------------------------------------------------------------------------
# placement and script


@lru_cache(maxsize=1)
def _grasp_scene() -> SceneConfig:
    from sim.world import load_scene

    return load_scene("grasp")


def demo_scene(scene_config: SceneConfig) -> SceneConfig:
    """The scene with every object's region set to :data:`DEMO_REGION` (unchanged without one): what
    :func:`demo_placement` lays out."""
    if DEMO_REGION not in {r.name for r in scene_config.regions}:
        return scene_config
    objects = [o.model_copy(update={"region": DEMO_REGION, "position": None}) for o in scene_config.objects]
    return scene_config.model_copy(update={"objects": objects})


def demo_placement(spec: GraspDemoSpec, scene_config: SceneConfig | None = None) -> ObjectPose:
    """Where the demonstrated object starts (world pose, resting 1 mm above the table): drawn by ``place_seed``
    alone in the ``demo`` region (:func:`sim.world.place_objects` with ``only``)."""
    from sim.world import place_objects

    cfg = scene_config if scene_config is not None else _grasp_scene()
    cfg.object(spec.object)  # KeyError for an object the scene lacks
    return place_objects(demo_scene(cfg), spec.place_seed, [spec.object])[spec.object]


def _gaze(root: np.ndarray, point: np.ndarray) -> dict[str, float]:
    """Head pan and tilt that turn the demonstrator's face toward a world point (upright torso)."""
    head = root[:3, :3] @ np.array([0.0, 0.0, 1.23]) + root[:3, 3]
    d = root[:3, :3].T @ (np.asarray(point, dtype=float) - head)
    pan = math.atan2(d[1], d[0])
    tilt = math.atan2(-d[2], math.hypot(d[0], d[1]))
    out = {}
    for name, v in (("head_pan", pan), ("head_tilt", tilt)):
        lo, hi = joint_limits(name)
        out[name] = round(min(max(v, lo), hi), 4)
    return out


def _vec(v: np.ndarray | Sequence[float]) -> list[float]:
    return [round(float(x), 6) for x in v]


def grasp_demo_script(spec: GraspDemoSpec, scene_config: SceneConfig | None = None) -> DemoScript:
    """The demonstration of ``spec`` as a script (see the module docstring), for the scene ``scene_config``
    (default: the ``grasp`` scene), played from the time it is started. Deterministic. Raises KeyError for an
    object the scene lacks."""
    cfg = scene_config if scene_config is not None else _grasp_scene()
    obj = cfg.object(spec.object)
    var = variation(spec)
    arm = spec.arm
    root = demonstrator_root(cfg, cfg.demonstrator.model_copy(update={"azimuth_deg": spec.azimuth_deg,
                                                                      "distance": None}))
    R = root[:3, :3]
    place = demo_placement(spec, cfg)
    grip = GRIP[spec.grasp]
    # where the grip point goes, from the reach target (the object): a precision grip on the box takes its top
    at = np.zeros(3)
    if grip == "pinch" and not obj.is_sphere:
        at[2] = obj.half_height - PINCH_BELOW_TOP
    hover = at + R @ np.asarray(var.hover_local)
    orient = {"palm_local": _vec(var.palm_local(arm)), "fingers_local": _vec(var.fingers_local(arm))}
    o = spec.object
    grasp_at = {"reach": o, "grip": grip, **orient}
    idle = "l" if arm == "right" else "r"
    idle_down = {f"{idle}_{j}": v for j, v in pose_library().arm[IDLE_ARM_POSE].items()}
    t = TIMING
    keyframes = [
        {"t": 0.0, "arm": "both", "pose": "rest", "hand": "relaxed",
         "joints": {"waist_pitch": 0.0, "head_pan": 0.0, "head_tilt": 0.0}},
        {"t": t.hover, **grasp_at, "offset": _vec(hover), "hand": "open",
         "joints": {**_gaze(root, place.position), **idle_down}},
        {"t": t.contact, **grasp_at, "offset": _vec(at)},
        {"t": t.closed, **grasp_at, "offset": _vec(at), "hand": HAND_POSE[spec.grasp], "event": f"grasp {o}"},
        # with the object in the hand, a reach moves its centre (from where it is when the segment starts)
        {"t": t.lifted, "reach": o, **orient, "offset": [0.0, 0.0, round(var.lift_m, 6)]},
        {"t": t.hold_end},
        {"t": t.down, "reach": o, **orient, "offset": [0.0, 0.0, round(PUT_DOWN_GAP - var.lift_m, 6)]},
        {"t": t.released, "hand": "open", "event": "release"},
        {"t": t.retreat, **grasp_at, "offset": _vec(at + np.array([0.0, 0.0, var.hover_local[2]]))},
        {"t": t.rest, "arm": "both", "pose": "rest", "hand": "relaxed",
         "joints": {"waist_pitch": 0.0, "head_pan": 0.0, "head_tilt": 0.0}},
    ]
    data = {
        "name": spec.name,
        "description": f"{spec.grasp} grasp of the {o} at azimuth {spec.azimuth_deg:g} deg ({arm} hand)",
        "arm": arm,
        "interpolation": "minimum_jerk",
        "duration": t.duration,
        "keyframes": keyframes,
    }
    script = demo_from_dict(data, source=spec.name)
    script.check_scene(cfg)
    return script


# ---------------------------------------------------------------------------------------------------------
# ground truth for evaluation


def robot_hand_motors(demo_q: Mapping[str, float], side: str = "right", clip: bool = True) -> dict[str, float]:
    """The demonstrator's hand joints as the robot's 4 hand motors (:data:`sim.robot.HAND_MOTORS`): each motor the
    mean of its tendon's joints over their gear ratios (:data:`sim.robot.TENDONS`: ``m_index`` index_1..3,
    ``m_thumb_rot`` thumb_rot, ``m_thumb_close`` thumb_1, thumb_2, ``m_fingers`` middle, ring and little), clipped
    to :data:`sim.robot.MOTOR_LIMITS` unless ``clip`` is False (the power pose turns the thumb past the robot's
    90 deg). ``demo_q``: joint values by full name (``r_index_1``, as
    :meth:`~sim.demonstrator.Demonstrator.joint_positions`) or by hand joint name (``index_1``); ``side``: right
    or left (r, l). Ground truth for evaluation only."""
    from sim import robot as rb

    s = side[0]
    if s not in ("r", "l"):
        raise ValueError(f"side must be right or left, not {side!r}")
    out = {}
    for m in rb.HAND_MOTORS:
        vals = []
        for j in rb.TENDONS[m]:
            v = demo_q.get(f"{s}_{j}", demo_q.get(j))
            if v is None:
                raise KeyError(f"no demonstrator joint {s}_{j} (or {j}) in the joint values")
            vals.append(float(v) / rb.GEAR_RATIOS[m][j])
        x = float(np.mean(vals))
        if clip:
            lo, hi = rb.MOTOR_LIMITS[m]
            x = min(max(x, lo), hi)
        out[m] = x
    return out


__all__ = [
    "ALLOWED", "AZIMUTHS", "DEMO_REGION", "GRASPS", "GRIP", "HAND_POSE", "OBJECTS", "PAIRS",
    "SPEC_VALUES", "TIMING", "GraspDemoSpec", "GraspDemoTiming", "GraspVariation", "closed_phase", "decode_spec",
    "demo_arm", "demo_placement", "demo_scene", "demonstration_set", "encode_spec", "grasp_demo_script",
    "robot_hand_motors", "variation",
]
