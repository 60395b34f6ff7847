"""Block-moving task demonstrations (thesis section 4.3.3, program-level imitation) in the ``blocks`` scene: the
demonstrator across the table picks up coloured blocks one at a time and puts each on a target place or on a free
spot of the table, a random task per seed, so that the robot can segment the demonstration into grasp and release
events and learn the sequence (the program) of block moves.

Data, no SAPIEN: a :class:`BlockTask` (its seed, its :class:`TaskMove` list and where the blocks lie before and
after) drawn by :func:`random_task`, and its script (:func:`task_script`, a
:class:`~sim.demonstrator.script.DemoScript`), played by :meth:`sim.body_sim.BodySim.demonstrate_task`. Positions
are in the **table frame** (origin at the centre of the table top, x away from the robot, y to the robot's left, as
in the scene toml).

Destinations (:func:`destinations`): the scene's target places (``target_0`` .. ``target_2`` of
sim/scenes/blocks.toml, table x 0.02, y -0.05 / -0.20 / -0.35) and the fixed free spots :data:`SPOTS`
(``spot_0`` .. ``spot_4``: a row along the middle of the ``blocks`` region, table x -0.095, y -0.04 to -0.40, 9 cm
apart), those of them that lie on the scene's table. All lie in front of the robot's right arm and within the
demonstrator's reach with its left hand (a dev sweep of the puppet's IK, pinch point on the block at the heights
used here, reached them all to 0.1 mm, the waist leaning at most 0.2 rad).

The draw (:func:`random_task`, numpy PCG64 seeded by ``seed``): 2-4 moves (or ``n_moves``); a move takes a block
that is not the one the previous move took (two moves of one block in a row would be one move, or none) -- a block
may be moved twice -- and puts it on a destination that is *free*: no other object within :data:`FREE_RADIUS`
(8 cm, centre to centre) at that moment, so the blocks stay at least 8 cm apart (the scene's placement keeps them
8.4 cm apart or more), and at least :data:`MIN_SHIFT` (8 cm) from where the block lies (no move is a no-op). A free
target is taken with probability :data:`TARGET_PROBABILITY` (the blocks-on-targets task of the thesis), a free spot
otherwise (or when no target is free).

The script (:func:`task_script`, times in :data:`TIMING`: :data:`MOVE_S` = 5.9 s per move plus 1 s back to rest,
e.g. 12.8 s or 384 control ticks at 30 Hz for two moves): from rest, the idle arm drops to hang beside the body (out
of the robot's view); per move the hand opens and hovers 10 cm above the block, comes down to it (the pinch point of
the ``precision`` hand pose 1.2 cm below the block's top), closes (``precision``) and fires ``grasp BLOCK`` (the
block follows the palm), lifts it :data:`LIFT_M` (12 cm), carries it over the destination, lowers it to 2 mm above
the table, opens and fires ``release`` (the block drops onto the table), lifts the empty hand 10 cm and draws it
back 10 cm toward the demonstrator's shoulder, 15 cm above the table: the block stays still while the hand moves
away (how the robot's segmenter sees a release; a grasp is where the block starts to move with the hand); then the
next move; at the end both arms go back to rest (the scene's ``demonstrator.rest_pose``: the forearms on the
table, or hanging beside the body where the robot replays on that table). The head looks at the block, then at its
destination. The hand: whichever reaches (:func:`task_arm`): the one on the side of the task's blocks and
destinations as the demonstrator sees them, its left at azimuth 180 deg (the blocks lie on the robot's right).
``TaskMove.t_grasp`` / ``t_release`` are the times of the script's ``grasp`` / ``release`` keyframes.

The robot's arm must be out of the way while the demonstrator works: at HOME its hand (world x 0.33-0.49, y -0.26 to
-0.14) and forearm (from the wrist to x 0.16, y -0.41) lie 10 cm above the table, over target_1 and near spots 1-3,
where a carried block (kinematic: it pushes what it sweeps through) hits them: with seeds 0-7, blocks of 6 of the 8
tasks ended 5 cm to 5 m from their places; with the arm hanging (arm_1..4 = 0) every block of those seeds ends
within 0.1 mm of ``BlockTask.final``. At azimuths other than 180 deg some reaches fall short by 1-4 cm (logged
warnings; at 150 deg the put-down on target_2 and the hand's draw-back): the blocks still land where the task says,
the hand drawn back less far.

This module is not re-exported by :mod:`sim.demonstrator` (like :mod:`.grasp_demos`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from sim.demonstrator.grasp_demos import IDLE_ARM_POSE, PINCH_BELOW_TOP, PUT_DOWN_GAP, _gaze
from sim.demonstrator.joints import JOINT_NAMES, LINK_PREFIX
from sim.demonstrator.kinematics import Kinematics, demonstrator_root
from sim.demonstrator.script import DemoScript, DemoScriptError, demo_from_dict, pose_library
from sim.scene_config import SceneConfig

XY = tuple[float, float]

SPOTS: dict[str, XY] = {f"spot_{k}": (-0.095, round(-0.04 - 0.09 * k, 3)) for k in range(5)}
"""The free spots a block may be put on besides the target places [table frame, m]: a row along the middle of the
blocks scene's ``blocks`` region (x -0.15 .. -0.04, y -0.46 .. 0.0), 9 cm apart, 11.5 cm in front of the targets'
row."""

FREE_RADIUS = 0.08
"""A destination is free when no other object's centre is within this [m] of it."""
MIN_SHIFT = 0.08
"""A move carries its block at least this far [m]."""
TARGET_PROBABILITY = 0.6
"""The chance that a move goes to a free target place rather than a free spot."""
MOVES_RANGE = (2, 4)
"""Moves drawn when ``n_moves`` is None (inclusive)."""
MAX_MOVES = 8
"""The most moves ``n_moves`` may ask for."""
LIFT_M = 0.12
"""How high [m] the block is carried (its centre above where it rests): clear of the other blocks (4.5 cm)."""
HOVER_M = 0.10
"""The open hand's pinch point above the grasp point before it comes down, and the empty hand above the block
after the release."""
AWAY_BACK_M = 0.10
"""After the release the hand draws back this far [m] toward the demonstrator's shoulder (horizontally) ..."""
AWAY_UP_M = 0.15
"""... and this high above the table top [m]."""


@dataclass(frozen=True)
class TaskTiming:
    """Keyframe times of one move [s from the move's start]; move k starts at ``k * move`` s (move 0 at the
    script's rest keyframe, t = 0) and the script ends ``rest`` s after the last move."""

    hover: float = 1.2  #: open hand above the block
    contact: float = 1.8  #: open hand at the block
    grasp: float = 2.2  #: hand closed, ``grasp BLOCK``
    lift: float = 2.8  #: block lifted
    carry: float = 3.9  #: block over the destination
    lower: float = 4.5  #: block 2 mm above the table there
    release: float = 4.8  #: hand open, ``release``
    clear: float = 5.3  #: empty hand lifted above the block
    away: float = 5.9  #: hand drawn back toward the demonstrator: the move's end
    rest: float = 1.0  #: after the last move: both arms at rest

    @property
    def move(self) -> float:
        return self.away

    def duration(self, n_moves: int) -> float:
        return round(n_moves * self.move + self.rest, 9)


TIMING = TaskTiming()
MOVE_S = TIMING.move
"""Script seconds per move."""


@dataclass(frozen=True)
class TaskMove:
    """One move: ``block`` put on ``dest`` (a target name, ``target_1``, or a spot of :data:`SPOTS`, ``spot_2``) at
    ``dest_xy`` (table frame [m]); ``t_grasp`` / ``t_release``: the times [s from the script's start] of its grasp
    and release keyframes."""

    block: str
    dest: str
    dest_xy: XY
    t_grasp: float
    t_release: float

    def to_dict(self) -> dict[str, Any]:
        return {"block": self.block, "dest": self.dest, "dest_xy": list(self.dest_xy), "t_grasp": self.t_grasp,
                "t_release": self.t_release}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TaskMove:
        x, y = data["dest_xy"]
        return cls(str(data["block"]), str(data["dest"]), (float(x), float(y)), float(data["t_grasp"]),
                   float(data["t_release"]))


@dataclass(frozen=True)
class BlockTask:
    """A task: its ``seed``, its ``moves`` in order, and the blocks' table-frame (x, y) [m] before (``initial``) and
    after (``final``) them."""

    seed: int
    moves: tuple[TaskMove, ...]
    initial: dict[str, XY]
    final: dict[str, XY]

    @property
    def duration(self) -> float:
        """The script's length [s]."""
        return TIMING.duration(len(self.moves))

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly (lists for the tuples)."""
        return {"seed": self.seed, "moves": [m.to_dict() for m in self.moves],
                "initial": {k: list(v) for k, v in self.initial.items()},
                "final": {k: list(v) for k, v in self.final.items()}}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> BlockTask:
        def xy(d: Mapping[str, Sequence[float]]) -> dict[str, XY]:
            return {str(k): (float(v[0]), float(v[1])) for k, v in d.items()}

        return cls(int(data["seed"]), tuple(TaskMove.from_dict(m) for m in data["moves"]), xy(data["initial"]),
                   xy(data["final"]))


def block_names(scene: SceneConfig) -> list[str]:
    """The scene's blocks (objects of kind ``block``), in scene order."""
    return [o.name for o in scene.objects if o.kind == "block"]


def destinations(scene: SceneConfig) -> dict[str, XY]:
    """Where a block may be put (table frame): the scene's target places, then, in a scene with a ``blocks`` region
    (the row of :data:`SPOTS` runs along its middle), the spots on its table (a block wholly on the top). The
    ``blocks_reach`` scene has no such region: its blocks go from place to place."""
    out: dict[str, XY] = {t.name: (float(t.position[0]), float(t.position[1])) for t in scene.targets}
    blocks = [scene.object(n) for n in block_names(scene)]
    inset = max((o.footprint_radius for o in blocks), default=0.0)
    if any(r.name == "blocks" for r in scene.regions):
        out.update({k: v for k, v in SPOTS.items() if scene.table.contains(v, inset=inset)})
    return out


def _check_seed(seed: int) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= int(seed) < 2**31:
        raise ValueError(f"task seed must be an integer in [0, 2**31), not {seed!r}")
    return int(seed)


def random_task(seed: int, initial: Mapping[str, Sequence[float]], scene: SceneConfig,
                n_moves: int | None = None) -> BlockTask:
    """The task of ``seed`` (see the module docstring) for blocks lying at ``initial`` (table-frame (x, y) per
    object; every block of ``scene`` must be there; other objects in it are obstacles, not moved), in ``scene``
    (its targets and table). ``n_moves``: 1 .. :data:`MAX_MOVES` (None: drawn in :data:`MOVES_RANGE`).
    Deterministic. Raises ValueError for a bad seed or move count, a scene without blocks, blocks missing from
    ``initial``, or no free destination."""
    seed = _check_seed(seed)
    blocks = block_names(scene)
    if not blocks:
        raise ValueError(f"scene '{scene.name}' has no blocks to move")
    if n_moves is not None and (isinstance(n_moves, bool) or not isinstance(n_moves, int | np.integer)
                                or not 1 <= int(n_moves) <= MAX_MOVES):
        raise ValueError(f"n_moves must be an integer in 1..{MAX_MOVES} or None, not {n_moves!r}")
    missing = [b for b in blocks if b not in initial]
    if missing:
        raise ValueError(f"initial positions lack block(s) {missing}")
    pos = {str(k): np.array([float(v[0]), float(v[1])]) for k, v in initial.items()}
    if not all(np.all(np.isfinite(p)) for p in pos.values()):
        raise ValueError("initial positions must be finite")
    rng = np.random.default_rng(seed)
    n = int(rng.integers(MOVES_RANGE[0], MOVES_RANGE[1] + 1)) if n_moves is None else int(n_moves)
    dests = destinations(scene)
    targets = set(scene.target_names)
    moves: list[TaskMove] = []
    previous: str | None = None
    for k in range(n):
        candidates = [b for b in blocks if b != previous] or blocks
        chosen: tuple[str, str] | None = None
        for i in rng.permutation(len(candidates)):
            b = candidates[int(i)]
            free = [d for d, xy in dests.items()
                    if np.linalg.norm(np.asarray(xy) - pos[b]) >= MIN_SHIFT
                    and all(np.linalg.norm(np.asarray(xy) - p) >= FREE_RADIUS for o, p in pos.items() if o != b)]
            if not free:
                continue
            free_targets = [d for d in free if d in targets]
            free_spots = [d for d in free if d not in targets]
            pool = free_targets if free_targets and (not free_spots or rng.random() < TARGET_PROBABILITY) \
                else free_spots
            chosen = (b, pool[int(rng.integers(len(pool)))])
            break
        if chosen is None:
            raise ValueError(f"task seed {seed}, move {k}: no block has a free destination")
        b, d = chosen
        start = k * TIMING.move
        moves.append(TaskMove(b, d, dests[d], round(start + TIMING.grasp, 9), round(start + TIMING.release, 9)))
        pos[b] = np.asarray(dests[d], dtype=float)
        previous = b
    init = {b: (float(initial[b][0]), float(initial[b][1])) for b in blocks}
    final = {b: (float(pos[b][0]), float(pos[b][1])) for b in blocks}
    return BlockTask(seed, tuple(moves), init, final)


def task_arm(task: BlockTask, scene: SceneConfig, azimuth_deg: float = 180.0,
             distance: float | None = None) -> Literal["right", "left"]:
    """The demonstrator's hand for ``task``: the one on the side (its own y) where the blocks and destinations of
    the task lie on average; the left one at azimuth 180 deg in the blocks scene."""
    root = demonstrator_root(scene, scene.demonstrator.model_copy(
        update={"azimuth_deg": float(azimuth_deg), "distance": distance}))
    pts = [task.initial[m.block] for m in task.moves] + [m.dest_xy for m in task.moves]
    mean = np.mean([scene.table.to_world((x, y, 0.0)) for x, y in pts], axis=0)
    y_local = float(root[:3, 1] @ (mean - root[:3, 3]))
    return "left" if y_local >= 0.0 else "right"


def _vec(v: np.ndarray | Sequence[float]) -> list[float]:
    return [round(float(x), 6) for x in v]


def task_script(task: BlockTask, scene: SceneConfig, azimuth_deg: float = 180.0, distance: float | None = None,
                arm: Literal["right", "left"] | None = None) -> DemoScript:
    """The demonstration of ``task`` as a script (see the module docstring) for the demonstrator at ``azimuth_deg``
    ``distance`` m from the table centre (None: the scene's), played from the time it is started, with hand ``arm``
    (None: :func:`task_arm`). Deterministic; checked against the scene (DemoScriptError, a ValueError, for a block
    or target it lacks; ValueError for a bad place). The grasp and release keyframes are at each move's ``t_grasp`` /
    ``t_release``."""
    if not math.isfinite(azimuth_deg) or (distance is not None and not (math.isfinite(distance) and distance > 0)):
        raise ValueError(f"demonstrator place must be a finite azimuth and a positive distance, not {azimuth_deg} "
                         f"deg at {distance} m")
    if not task.moves:
        raise ValueError("a task needs at least one move")
    missing = sorted({m.block for m in task.moves} - set(scene.object_names))
    if missing:
        raise DemoScriptError(f"block task {task.seed}: no block(s) {', '.join(missing)} in scene '{scene.name}' "
                              f"(objects: {', '.join(scene.object_names) or 'none'})")
    side = arm or task_arm(task, scene, azimuth_deg, distance)
    root = demonstrator_root(scene, scene.demonstrator.model_copy(
        update={"azimuth_deg": float(azimuth_deg), "distance": distance}))
    table = scene.table
    idle = "r" if side == "left" else "l"
    lib = pose_library()
    idle_down = {f"{idle}_{j}": v for j, v in lib.arm[IDLE_ARM_POSE].items()}
    rest = {"arm": "both", "pose": scene.demonstrator.rest_pose, "hand": "relaxed",
            "joints": {"waist_pitch": 0.0, "head_pan": 0.0, "head_tilt": 0.0}}
    kin = Kinematics(scene.demonstrator.body)
    shoulder = kin.fk(root, np.zeros(len(JOINT_NAMES)))[kin.link_index[f"{LINK_PREFIX}{side[0]}_shoulder_a"]][:3, 3]
    pos = dict(task.initial)
    t = TIMING
    keyframes: list[dict[str, Any]] = [{"t": 0.0, **rest}]
    for k, m in enumerate(task.moves):
        t0 = k * t.move
        b = m.block
        half = scene.object(b).half_height
        at = [0.0, 0.0, round(half - PINCH_BELOW_TOP, 6)]  # the pinch point 1.2 cm below the top
        grip = {"reach": b, "grip": "pinch"}
        dest: str | list[float] = m.dest if m.dest in scene.target_names else [m.dest_xy[0], m.dest_xy[1]]
        look_block = _gaze(root, table.to_world((*pos[b], 0.0)))
        look_dest = _gaze(root, table.to_world((*m.dest_xy, 0.0)))
        empty = {"reach": dest, "grip": "pinch"}
        back = shoulder - table.to_world((*m.dest_xy, 0.0))
        back[2] = 0.0
        back *= AWAY_BACK_M / max(float(np.linalg.norm(back)), 1e-9)
        keyframes += [
            {"t": t0 + t.hover, **grip, "offset": [0.0, 0.0, at[2] + HOVER_M], "hand": "open",
             "joints": {**look_block, **(idle_down if k == 0 else {})}},
            {"t": t0 + t.contact, **grip, "offset": at},
            {"t": t0 + t.grasp, **grip, "offset": at, "hand": "precision", "event": f"grasp {b}"},
            # with the block in the hand, a reach moves its centre: up from where it is, then over the destination
            # (resting there plus the lift), down to PUT_DOWN_GAP above the table
            {"t": t0 + t.lift, "reach": b, "offset": [0.0, 0.0, LIFT_M]},
            {"t": t0 + t.carry, "reach": dest, "offset": [0.0, 0.0, LIFT_M], "joints": look_dest},
            {"t": t0 + t.lower, "reach": dest, "offset": [0.0, 0.0, PUT_DOWN_GAP]},
            {"t": t0 + t.release, "reach": dest, "offset": [0.0, 0.0, PUT_DOWN_GAP], "hand": "open",
             "event": "release"},
            # the empty hand's pinch point above the block (2 half heights up: its top), then back and up
            {"t": t0 + t.clear, **empty, "offset": [0.0, 0.0, round(2 * half + HOVER_M, 6)]},
            {"t": t0 + t.away, **empty, "offset": _vec(back + np.array([0.0, 0.0, AWAY_UP_M]))},
        ]
        pos[b] = m.dest_xy
    keyframes.append({"t": t.duration(len(task.moves)), **rest})
    for kf in keyframes:
        kf["t"] = round(kf["t"], 9)
    data = {
        "name": f"block_task_{task.seed}",
        "description": f"{len(task.moves)} block moves ({side} hand): "
                       + ", ".join(f"{m.block} -> {m.dest}" for m in task.moves),
        "arm": side,
        "interpolation": "minimum_jerk",
        "duration": t.duration(len(task.moves)),
        "keyframes": keyframes,
    }
    script = demo_from_dict(data, source=data["name"])
    script.check_scene(scene)
    return script


__all__ = [
    "AWAY_BACK_M", "AWAY_UP_M", "FREE_RADIUS", "HOVER_M", "LIFT_M", "MAX_MOVES", "MIN_SHIFT", "MOVES_RANGE",
    "MOVE_S", "SPOTS", "TARGET_PROBABILITY", "TIMING", "BlockTask", "TaskMove", "TaskTiming", "block_names",
    "destinations", "random_task", "task_arm", "task_script",
]
