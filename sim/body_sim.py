"""The simulated body, transport-free: SAPIEN scene + robot + world + demonstrator + eyes + touch + hand.

:class:`BodySim` assembles one SAPIEN scene from a :class:`BodySimConfig`:

* physics: CPU PhysX at ``physics_hz`` (default 240 Hz, timestep 1/240 s), gravity ``gravity``; one control
  tick (:meth:`BodySim.step_control`) is ``substeps`` physics steps (default 8: 30 Hz);
* the robot (:func:`sim.robot.load_robot`, at :data:`sim.robot.HOME`, PD drives, no self-collision), the
  world of the scene config (:func:`sim.world.build_world`, placement by ``seed``), the demonstrator
  (:func:`sim.demonstrator.build_demonstrator`, optionally playing ``demo_script``), advanced in sim time
  before every physics step;
* two eyes: one :class:`sapien.render.RenderCameraComponent` per eye on the links ``eye_left_cam`` /
  ``eye_right_cam`` (SAPIEN's camera axes: looks along +x, +y left, +z up in the image), ``width`` x
  ``height`` pixels, vertical field of view ``fovy_deg``, square pixels, principal point at the centre.
  Shader ``lambert`` (sim/shaders/lambert: SAPIEN's one-pass ``trivial`` shader plus Lambert diffuse
  lighting; on lavapipe, 2 cores, 320 x 240, this scene: ~39 stereo fps against ~29 for SAPIEN's
  ``minimal`` and ~17 for ``default``; ``trivial`` alone, ~43, has no shading at all). Colour is read back
  as 8-bit RGBA (``r8g8b8a8unorm``, no float conversion). Lighting: ambient plus one directional light,
  no shadows (the scene config's ``[lighting]``). ``shader`` may also name a SAPIEN shader directory;
* touch: per sensor (:data:`sim.robot.TOUCH_SENSORS`: five finger pulps and the palm pad) the contact force
  magnitude [N] on the sensor's pad shapes, from ``scene.get_contacts()``: the sum of the contact points'
  impulse norms over the control period divided by the period (the mean force over the tick);
* the hand's tendon controller, run before every physics step: a hand motor's target times each coupled
  joint's gear ratio is that joint's drive target, except that a finger segment whose link or a link
  distal to it (same finger) touches something (force above ``touch_threshold_n`` in the last step)
  stops: its target is held at the position where the contact began (plus ``grip_squeeze_rad`` so the
  finger presses); the other segments and fingers keep closing (the adaptive grasp). Opening always works.

Motors (:data:`sim.robot.MOTORS`): head and arm motors are their joints; the 4 hand motors drive tendons.
:meth:`BodySim.apply_command` clamps to :data:`sim.robot.MOTOR_LIMITS` and returns the clamped motors.
Position mode sets the target (held until the next command: no drift); velocity mode moves the target by
``v * dt`` at every physics step of the next control period only.

Deterministic: the same config (seed) and the same commands before the same ticks give the same states
(PhysX on the CPU with one thread is deterministic for one sequence of calls; nothing reads a wall clock),
in this process or another one.

Exact snapshot and restore (:meth:`BodySim.snapshot`, :meth:`BodySim.restore`, :meth:`BodySim.from_snapshot`):
a snapshot is the config, the tick and the log of every motor command since tick 0
(:mod:`sim.command_log`), plus the state reached, for checking; a restore builds nothing itself, it takes
a freshly built BodySim of the same config and re-simulates the logged commands without rendering, then
requires every recorded state array to be bit-identical (else :class:`SnapshotMismatch`). Writing the
state back into PhysX instead is not exact (its contact and articulation caches cannot be set; see
:mod:`sim.command_log`), and replay is cheap: 1.0-1.3 s per 1000 ticks here (physics only, grasp
scene with the demonstrator, 2 shared cores). Only :meth:`BodySim.apply_command`, :meth:`BodySim.place_objects`,
:meth:`BodySim.demonstrate`, :meth:`BodySim.gesture`, :meth:`BodySim.demonstrate_task` and :meth:`BodySim.step_control`
are logged: changing the scene any other way
(``world.reset``, ``demonstrator.play`` ...) makes a later restore fail its check. There is no random number
generator after the build (placement draws from ``seed`` once, a placement anew or a demonstration from its own
seeds).

Grasp demonstrations (thesis section 3.2.4, :mod:`sim.demonstrator.grasp_demos`): :meth:`BodySim.demonstrate`
puts the demonstrated object alone on the table, moves the demonstrator to the spec's azimuth and plays the
spec's script from the current sim time; :attr:`BodySim.demo_playing`, :meth:`BodySim.demo_time` and
:meth:`BodySim.demo_hand_joints` follow it (the latter two ground truth, for evaluation).

Gestures (thesis section 4.3.2, action-level imitation; the empty scene of section 4.3.1): :meth:`BodySim.gesture`
moves the demonstrator to an azimuth and plays a shipped script (``sim/demos/<name>.toml``) once from the current
sim time, or sends it out of the robot's view so that the scene is empty; :attr:`BodySim.demo_playing` says whether
the gesture is still playing, :attr:`BodySim.last_gesture` what was asked and when.

Block-moving tasks (thesis section 4.3.3, program-level imitation; :mod:`sim.demonstrator.task_demos`):
:meth:`BodySim.demonstrate_task` puts the blocks at the placement of a seed, moves the demonstrator to an azimuth and
plays the seed's random task (2-4 block moves onto target places or free spots) once from the current sim time;
:attr:`BodySim.last_task` is the task (its moves with their grasp and release times, the blocks before and after),
:attr:`BodySim.task_start` when it started, :meth:`BodySim.task_time` the seconds since.
"""

from __future__ import annotations

import hashlib
import math
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from schemas.truth import BodyGeometry
from sim import robot as rb
from sim.command_log import MODES, CommandLog
from sim.params import DEFAULT, RobotParams

if TYPE_CHECKING:
    import sapien

    from sim.demonstrator.grasp_demos import GraspDemoSpec
    from sim.demonstrator.script import DemoScript
    from sim.demonstrator.task_demos import BlockTask
    from sim.scene_config import SceneConfig

SHADERS_DIR = Path(__file__).resolve().parent / "shaders"

SENSORS: tuple[str, ...] = tuple(rb.TOUCH_SENSORS)
"""Touch sensor names in the order of :meth:`BodySim.read_touch`."""

ADAPTIVE_MOTORS: tuple[str, ...] = ("m_index", "m_thumb_close", "m_fingers")
"""Tendon motors whose joints stop at contact (``m_thumb_rot`` turns the thumb; it is not a tendon)."""


SNAPSHOT_FORMAT = "baltazar.body_sim.replay/1"
"""``format`` of :meth:`BodySim.snapshot`: the command log replayed from tick 0."""


AWAY_DISTANCE = 40.0
"""[m] from the table centre where :meth:`BodySim.gesture` sends the demonstrator out of view: beyond the eyes'
far plane (``BodySimConfig.far``, 10 m), so not one of its pixels is rendered."""


class GesturePlay(NamedTuple):
    """A gesture started by :meth:`BodySim.gesture`: the script (None: the demonstrator stepped away), where the
    demonstrator stood (``distance`` None: the scene's) and the sim time [s] it started at."""

    script: str | None
    azimuth_deg: float
    distance: float | None
    start: float

    def encode(self) -> np.ndarray:
        """The command log's three values (:data:`sim.command_log.MODES`) and the start time."""
        code = -1.0 if self.script is None else float(script_code(self.script))
        return np.array([code, self.azimuth_deg, math.nan if self.distance is None else self.distance, self.start])


def script_code(name: str) -> int:
    """A shipped script's code in the command log: the CRC-32 of its name (exact in a float64; stable when scripts
    are added, unlike an index into :func:`sim.demonstrator.script.demo_names`)."""
    return zlib.crc32(name.encode())


class TaskPlay(NamedTuple):
    """A block-moving task started by :meth:`BodySim.demonstrate_task`: as asked (``distance`` None: the scene's,
    ``n_moves`` None: drawn by the seed) and the sim time [s] it started at."""

    seed: int
    azimuth_deg: float
    distance: float | None
    n_moves: int | None
    start: float

    def encode(self) -> np.ndarray:
        """The command log's four values (:data:`sim.command_log.MODES`; NaN for None) and the start time."""
        return np.array([float(self.seed), self.azimuth_deg, math.nan if self.distance is None else self.distance,
                         math.nan if self.n_moves is None else float(self.n_moves), self.start])


class SnapshotMismatch(RuntimeError):
    """A restore that did not reach the snapshot's state bit for bit (or a snapshot of another config)."""


class BodySimConfig(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    scene: str = Field("default", description="sim/scenes/<name>.toml or a path")
    seed: int = Field(0, ge=0)
    demonstrator: bool = Field(True, description="build the demonstrator when the scene enables it")
    demo_script: str | None = Field(None, description="script the demonstrator plays (None: the scene's)")
    width: int = Field(320, ge=8, le=4096)
    height: int = Field(240, ge=8, le=4096)
    fovy_deg: float = Field(60.0, gt=1, lt=170)
    near: float = Field(0.02, gt=0, description="near plane [m]: beyond the eye's own shell")
    far: float = Field(10.0, gt=0)
    render: bool = Field(True, description="False: no cameras (physics only)")
    shader: str = Field("lambert", description="sim/shaders/<name>, else a SAPIEN shader (minimal, ...)")
    physics_hz: float = Field(240.0, gt=0)
    substeps: int = Field(8, ge=1, le=1000)
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    touch_threshold_n: float = Field(0.05, ge=0)
    grip_squeeze_rad: float = Field(0.3, ge=0, description="a stopped segment's target past its contact (0.3: "
                                                           "about 10 N at the fingertips, the palm kept in contact "
                                                           "while a power grasp lifts)")
    initial: dict[str, float] | None = Field(None, description="start joint positions (None: sim.robot.HOME)")
    hand_plate: bool = Field(False, description="the servo target on the back of the hand (sim.hand_plate)")
    start_tick: int = Field(0, ge=0, description="the tick the clock starts at (a new world whose clock goes on "
                                                 "from an earlier one's: actors.body, a new scene in a later stage)")

    @property
    def dt(self) -> float:
        return 1.0 / self.physics_hz

    @property
    def control_dt(self) -> float:
        return self.substeps / self.physics_hz


def shader_dir(name: str) -> str:
    """Ours (sim/shaders/<name>) if there is one, else SAPIEN's own (``minimal``, ``default``, ...) or a path
    to a shader directory. Raises ValueError for none of these."""
    ours = SHADERS_DIR / name
    if (ours / "gbuffer.frag").is_file():
        return str(ours)
    import sapien

    builtin = Path(sapien.__file__).parent / "vulkan_shader" / name
    if builtin.is_dir() or Path(name).is_dir():
        return name
    known = ", ".join(sorted(p.name for p in builtin.parent.iterdir() if p.is_dir()))
    raise ValueError(f"no shader {name!r}: not in {SHADERS_DIR}, not one of SAPIEN's ({known}), not a folder")


def _mount_eyes(scene: sapien.Scene, mounts: list[Any], c: BodySimConfig) -> list[Any]:
    """One camera per mount entity. SAPIEN binds the shader and the picture formats (both global settings)
    at a camera's first picture: set ours, take that picture, then put SAPIEN's defaults back so that other
    cameras in the process (tests, benchmarks) are not affected."""
    import sapien

    previous_shader = sapien.render.get_camera_shader_dir()
    sapien.render.set_camera_shader_dir(shader_dir(c.shader))
    sapien.render.set_picture_format("Color", "r8g8b8a8unorm")
    try:
        cams = []
        for eye, mount in zip(("left", "right"), mounts, strict=True):
            cam = sapien.render.RenderCameraComponent(c.width, c.height)
            cam.set_fovy(math.radians(c.fovy_deg), compute_x=True)
            cam.near, cam.far = c.near, c.far
            cam.name = f"eye_{eye}"
            mount.add_component(cam)
            cams.append(cam)
        scene.update_render()
        for cam in cams:
            cam.take_picture()
    finally:
        sapien.render.set_camera_shader_dir(previous_shader)
        sapien.render.set_picture_format("Color", "r32g32b32a32sfloat")  # SAPIEN's default
    return cams


def _finger_chains() -> dict[str, list[str]]:
    """Hand joint -> the links it moves that can stop it: its own link and those distal to it in its finger
    (joints and their child links share names)."""
    out: dict[str, list[str]] = {}
    for motor in ADAPTIVE_MOTORS:
        joints = rb.TENDONS[motor]
        fingers: dict[str, list[str]] = {}
        for j in joints:
            fingers.setdefault(j.rsplit("_", 1)[0], []).append(j)
        for chain in fingers.values():
            for i, j in enumerate(chain):
                out[j] = chain[i:]
    return out


class BodySim:
    """See the module docstring. Attributes: ``scene``, ``robot`` (articulation), ``world``
    (:class:`sim.world.World`), ``demonstrator`` (or None), ``cameras`` (left, right), ``tick``,
    ``sim_time``."""

    def __init__(self, config: BodySimConfig | None = None, params: RobotParams = DEFAULT, *,
                 scene_config: SceneConfig | None = None) -> None:
        """``scene_config`` (optional) replaces the scene that ``config.scene`` names."""
        import sapien

        from sim.demonstrator import build_demonstrator
        from sim.world import build_world, load_scene

        self.config = c = config or BodySimConfig()
        self.params = params
        sapien.physx.set_scene_config(gravity=np.asarray(c.gravity, dtype=np.float32))
        self.scene = scene = sapien.Scene()
        scene.set_timestep(c.dt)

        scene_cfg = scene_config if scene_config is not None else load_scene(c.scene)
        demo_cfg = scene_cfg.demonstrator
        if not c.demonstrator:
            demo_cfg = demo_cfg.model_copy(update={"enabled": False})
        elif c.demo_script is not None:
            demo_cfg = demo_cfg.model_copy(update={"script": c.demo_script})
        self.scene_config = scene_cfg.model_copy(update={"demonstrator": demo_cfg})
        self.world = build_world(scene, self.scene_config, c.seed)
        self.robot = rb.load_robot(scene, params=params, initial=c.initial)
        self.demonstrator = build_demonstrator(scene, self.world, demo_cfg)

        # ---- joints and motors
        self.joint_names: list[str] = rb.joint_names(self.robot)
        self._joints = list(self.robot.get_active_joints())
        jidx = {n: i for i, n in enumerate(self.joint_names)}
        self.motor_names: list[str] = list(rb.MOTORS)
        self.motor_index = {m: i for i, m in enumerate(self.motor_names)}
        self._motor_joints = [np.array([jidx[j] for j in rb.MOTOR_JOINTS[m]]) for m in self.motor_names]
        self._motor_gears = [np.array([rb.GEAR_RATIOS.get(m, {}).get(j, 1.0) for j in rb.MOTOR_JOINTS[m]])
                             for m in self.motor_names]
        lim = np.array([rb.MOTOR_LIMITS[m] for m in self.motor_names], dtype=np.float64)
        self._motor_lo, self._motor_hi = lim[:, 0], lim[:, 1]
        jl = np.array([rb.JOINT_LIMITS[n] for n in self.joint_names], dtype=np.float64)
        self._joint_lo, self._joint_hi = jl[:, 0], jl[:, 1]
        gains = [params.drive_gains(n) for n in self.joint_names]
        self._kp = np.array([g.stiffness for g in gains])
        self._kd = np.array([g.damping for g in gains])
        self._fmax = np.array([g.force_limit for g in gains])
        q = self.robot.get_qpos().astype(np.float64)
        self.target = np.array([float(np.mean(q[ji] / gr)) for ji, gr in
                                zip(self._motor_joints, self._motor_gears, strict=True)])
        self.target = np.clip(self.target, self._motor_lo, self._motor_hi)
        self._velocity = np.zeros(len(self.motor_names))
        self.joint_target = q.copy()
        self._sent_target = np.full(len(q), np.nan)  # what PhysX has; NaN: send everything first
        self._mj_index: np.ndarray | None = None

        # ---- hand controller: which links stop which joint
        links = {ln.name: ln for ln in self.robot.get_links()}
        self._links = links
        self.hand_links: list[str] = list(rb.HAND_JOINTS)
        self._hand_link_index = {id(links[n]): i for i, n in enumerate(self.hand_links)}
        chains = _finger_chains()
        self._adaptive = np.array([jidx[j] for j in chains])
        self._adaptive_stop = [np.array([self.hand_links.index(ln) for ln in chains[j]]) for j in chains]
        self._held = np.full(len(self.joint_names), np.nan)
        self._link_force = np.zeros(len(self.hand_links))

        # ---- touch
        self.sensor_names: list[str] = list(SENSORS)
        pads = rb.touch_shapes(self.robot, params)
        self._pad_shape_index = {id(s): i for i, name in enumerate(self.sensor_names) for s in pads[name]}
        self._pad_shapes = [s for name in self.sensor_names for s in pads[name]]  # keeps the wrappers alive
        self._touch_impulse = np.zeros(len(self.sensor_names))
        self._touch = np.zeros(len(self.sensor_names))

        # ---- the servo target (visual only; it follows the palm before every picture)
        self.plate = None
        if c.hand_plate:
            from sim.hand_plate import HandPlate

            self.plate = HandPlate(scene)

        # ---- eyes
        self.cameras: list[Any] = []
        if c.render:
            mounts = [links["eye_left_cam"].entity, links["eye_right_cam"].entity]
            self.cameras = _mount_eyes(scene, mounts, c)
        fy = (c.height / 2.0) / math.tan(math.radians(c.fovy_deg) / 2.0)
        self.intrinsics: tuple[float, float, float, float] = (fy, fy, c.width / 2.0, c.height / 2.0)
        """(fx, fy, cx, cy) in pixels: u = cx - fx * y / x, v = cy - fy * z / x for a point (x, y, z) in the
        camera link's frame (x forward, y left, z up); pixel (i, j) covers u in [j, j + 1)."""

        # ---- truth
        from sim.world import world_geometry

        geometry = rb.robot_geometry(params)
        self._robot_truth_links = [links[g.name] for g in geometry]
        self._geometry = geometry + world_geometry(self.scene_config)
        if self.demonstrator is not None:
            self._geometry += self.demonstrator.geometry()

        self.tick = c.start_tick
        self._steps = c.start_tick * c.substeps
        self.sim_time = self._steps * c.dt
        self._log = CommandLog(len(self.motor_names))
        self.demo_spec: GraspDemoSpec | None = None
        """The last grasp demonstration started (:meth:`demonstrate`), None before any."""
        self.demo_start: float | None = None
        """Sim time [s] it started at."""
        self.demo_mirror = False
        """The grasp demonstration playing is the mirror game: the demonstrator's hand copies the robot's."""
        self.last_gesture: GesturePlay | None = None
        """The last :meth:`gesture` (None before any)."""
        self.last_task: BlockTask | None = None
        """The last block-moving task demonstrated (:meth:`demonstrate_task`), None before any."""
        self.task_start: float | None = None
        """Sim time [s] it started at."""
        self.task_play: TaskPlay | None = None
        """What the last :meth:`demonstrate_task` asked for, and when."""
        if self.demonstrator is not None:
            self.demonstrator.step(0.0)

    # ------------------------------------------------------------------ commands

    def apply_command(self, mode: Literal["position", "velocity"], names: Sequence[str],
                      values: Sequence[float]) -> list[str]:
        """Set targets (position, rad) or target velocities for the next control period (velocity, rad/s).

        Raises KeyError for an unknown motor and ValueError for a non-finite value (nothing applied).
        Returns the motors whose value was clamped to :data:`sim.robot.MOTOR_LIMITS` (velocity: whose target
        will be held at a limit)."""
        idx = [self.motor_index[n] for n in names]  # KeyError first: nothing applied
        vals = np.asarray(values, dtype=np.float64)
        if vals.shape != (len(idx),):
            raise ValueError(f"{len(idx)} motors but {vals.size} values")
        if not np.all(np.isfinite(vals)):
            raise ValueError("non-finite motor values")
        if mode not in MODES[:2]:
            raise ValueError(f"unknown mode {mode!r}")
        self._log.append(self.tick, mode, idx, vals)
        clamped: list[str] = []
        for i, v in zip(idx, vals, strict=True):
            lo, hi = self._motor_lo[i], self._motor_hi[i]
            if mode == "position":
                self.target[i] = min(max(v, lo), hi)
                self._velocity[i] = 0.0
                if v < lo or v > hi:
                    clamped.append(self.motor_names[i])
            else:
                self._velocity[i] = v
                end = self.target[i] + v * self.config.control_dt
                if end < lo or end > hi:
                    clamped.append(self.motor_names[i])
        return clamped

    def place_objects(self, seed: int, only: Sequence[str] | None = None) -> None:
        """Put the scene's objects back on the table at the random placement of ``seed`` (the caregiver's act
        between trials of an experiment, :meth:`sim.world.World.reset`), ``only`` those if given (the others put
        away); logged (the seed and a bit mask of ``only`` over the world's objects), so a restore replays it."""
        if not 0 <= seed < 2**31:
            raise ValueError(f"placement seed must be in [0, 2**31), not {seed}")
        names = list(self.world.objects)
        if only is not None and (unknown := set(only) - set(names)):
            raise KeyError(f"no object(s) {sorted(unknown)} in the scene (objects: {', '.join(names)})")
        mask = -1.0 if only is None else float(sum(1 << names.index(n) for n in only))
        self._log.append(self.tick, "place", [0, 1], np.array([float(seed), mask]))
        self.world.reset(int(seed), None if only is None else [n for n in names if n in only])

    def demonstrate(self, spec: GraspDemoSpec, mirror: bool = False) -> DemoScript:
        """Start a grasp demonstration (:mod:`sim.demonstrator.grasp_demos`): the demonstrator lets go of what it
        holds and takes its rest posture, the spec's object is put alone on the table (the others put away) where
        ``spec.place_seed`` puts it (:func:`~sim.demonstrator.grasp_demos.demo_placement`), the demonstrator moves
        to ``spec.azimuth_deg`` and plays :func:`~sim.demonstrator.grasp_demos.grasp_demo_script` from the current
        sim time (its first motion in the physics steps of the next tick). ``mirror``: the caregiver's mirror game
        (issue 11): while the script plays, the demonstrator's working hand copies the robot's hand joints at the
        end of every control tick (:meth:`step_control`), whatever the script's grasp; the arm reaches, lifts and
        puts down as scripted. Logged (the spec as five numbers, the mirror flag a sixth), so a restore replays it.
        Returns the script. Raises ValueError without a demonstrator, KeyError for an object
        the scene lacks (nothing done, nothing logged)."""
        from sim.demonstrator.grasp_demos import encode_spec, grasp_demo_script

        if self.demonstrator is None:
            raise ValueError("no demonstrator in this BodySim (config demonstrator=False or the scene disables it)")
        if spec.object not in self.world.objects:
            raise KeyError(f"no object '{spec.object}' in the scene (objects: {', '.join(self.world.objects)})")
        script = grasp_demo_script(spec, self.scene_config)
        values = np.append(encode_spec(spec), 1.0) if mirror else encode_spec(spec)
        self._log.append(self.tick, "demo", range(len(values)), values)
        self._start_demo(spec, script)
        self.demo_mirror = bool(mirror)
        return script

    def _start_demo(self, spec: GraspDemoSpec, script: DemoScript) -> None:
        from sim.demonstrator.grasp_demos import demo_placement

        demo = self.demonstrator
        assert demo is not None
        demo.reset()
        pose = demo_placement(spec, self.scene_config)
        self.world.reset(spec.place_seed, only=[spec.object])  # the others put away
        self.world.release(spec.object, pose.position, pose.quaternion)  # dynamic, at rest, at the demo place
        self.world.placement[spec.object] = pose
        demo.set_azimuth(spec.azimuth_deg)
        demo.play(script, start_time=self.sim_time)
        self.demo_spec, self.demo_start = spec, self.sim_time

    def gesture(self, script: str | None, azimuth_deg: float = 180.0,
                distance: float | None = None) -> DemoScript | None:
        """The caregiver's gesture (thesis section 4.3.2): the demonstrator lets go of what it holds and takes its
        rest posture, then moves to ``azimuth_deg`` ``distance`` metres from the table centre (None: the scene's
        demonstrator distance) and plays the shipped script ``script`` (``sim/demos/<script>.toml``) once from the
        current sim time (its first motion in the physics steps of the next tick); ``script`` None: it steps out of
        the robot's view (:data:`AWAY_DISTANCE`) and plays nothing, leaving the scene empty (the background of
        section 4.3.1). Logged, so a restore replays it. Returns the script (None: away). Raises ValueError without
        a demonstrator or for a bad place, KeyError for a script that is not shipped, DemoScriptError (a
        ValueError) for one naming objects the scene lacks: nothing done, nothing logged."""
        from sim.demonstrator.script import demo_names, load_demo

        if self.demonstrator is None:
            raise ValueError("no demonstrator in this BodySim (config demonstrator=False or the scene disables it)")
        if not math.isfinite(azimuth_deg) or (distance is not None and not (math.isfinite(distance) and distance > 0)):
            raise ValueError(f"gesture place must be a finite azimuth and a positive distance, not "
                             f"{azimuth_deg} deg at {distance} m")
        loaded = None
        if script is not None:
            if script not in (names := demo_names()):
                # shipped names only: the log keeps the script as its index in demo_names()
                raise KeyError(f"no gesture script '{script}' (scripts: {', '.join(names)})")
            loaded = load_demo(script, self.world)  # checks the objects it names before anything is done
        play = GesturePlay(script, float(azimuth_deg), None if distance is None else float(distance), self.sim_time)
        values = play.encode()[:3]
        self._log.append(self.tick, "gesture", range(len(values)), values)
        self._start_gesture(play, loaded)
        return loaded

    def _start_gesture(self, play: GesturePlay, script: DemoScript | None) -> None:
        demo = self.demonstrator
        assert demo is not None
        demo.reset()
        self.demo_mirror = False
        if script is None:
            demo.set_azimuth(play.azimuth_deg, distance=AWAY_DISTANCE)
        else:
            distance = play.distance if play.distance is not None else self.scene_config.demonstrator.distance
            demo.set_azimuth(play.azimuth_deg, distance=distance)
            # once: the caregiver's schedule ends the gesture after the script's length
            demo.play(script, start_time=play.start, loop=False)
        self.last_gesture = play

    def _replay_gesture(self, idx: np.ndarray, vals: np.ndarray) -> None:
        """A logged :meth:`gesture` again (its row: NaN, so absent, where the distance was None)."""
        from sim.demonstrator.script import demo_names

        row = np.full(3, math.nan)
        row[idx] = vals
        k = int(row[0])
        by_code = {script_code(n): n for n in demo_names()}
        if k >= 0 and k not in by_code:
            raise SnapshotMismatch(f"logged gesture script code {k} is none of the {len(by_code)} shipped scripts'")
        self.gesture(None if k < 0 else by_code[k], float(row[1]), None if math.isnan(row[2]) else float(row[2]))

    def demonstrate_task(self, seed: int, azimuth_deg: float = 180.0, distance: float | None = None,
                         n_moves: int | None = None) -> BlockTask:
        """Demonstrate a block-moving task (thesis section 4.3.3, :mod:`sim.demonstrator.task_demos`): the
        demonstrator lets go of what it holds and takes its rest posture, the caregiver puts the objects at the
        placement of ``seed`` (:meth:`sim.world.World.reset`, as :meth:`place_objects` does), the demonstrator moves
        to ``azimuth_deg`` ``distance`` metres from the table centre (None: the scene's) and plays the script of
        :func:`~sim.demonstrator.task_demos.random_task` (``seed``, ``n_moves`` moves; None: 2-4 drawn by the seed)
        once from the current sim time (its first motion in the physics steps of the next tick). Logged (seed,
        azimuth, distance, moves), so a restore replays it. Returns the task (table-frame positions; grasp and
        release times from the script's start, :attr:`task_start`). Raises ValueError (one line) without a
        demonstrator, for a scene without blocks, a bad seed, place or move count: nothing done, nothing logged."""
        from sim.demonstrator.task_demos import block_names, random_task, task_script
        from sim.world import place_objects

        if self.demonstrator is None:
            raise ValueError("no demonstrator in this BodySim (config demonstrator=False or the scene disables it)")
        if not block_names(self.scene_config):
            raise ValueError(f"scene '{self.scene_config.name}' has no blocks to move")
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= int(seed) < 2**31:
            raise ValueError(f"task seed must be an integer in [0, 2**31), not {seed!r}")
        if not math.isfinite(azimuth_deg) or (distance is not None and not (math.isfinite(distance) and distance > 0)):
            raise ValueError(f"task place must be a finite azimuth and a positive distance, not {azimuth_deg} deg at "
                             f"{distance} m")
        table = self.scene_config.table
        initial = {n: tuple(table.to_local(p.position)[:2]) for n, p in
                   place_objects(self.scene_config, int(seed)).items()}
        task = random_task(int(seed), initial, self.scene_config, n_moves)
        play = TaskPlay(int(seed), float(azimuth_deg), None if distance is None else float(distance),
                        None if n_moves is None else int(n_moves), self.sim_time)
        script = task_script(task, self.scene_config, play.azimuth_deg, play.distance)
        values = play.encode()[:4]
        self._log.append(self.tick, "task", range(len(values)), values)
        demo = self.demonstrator
        demo.reset()
        self.demo_mirror = False
        self.world.reset(play.seed)
        distance = play.distance if play.distance is not None else self.scene_config.demonstrator.distance
        demo.set_azimuth(play.azimuth_deg, distance=distance)
        demo.play(script, start_time=play.start, loop=False)
        self.last_task, self.task_start, self.task_play = task, play.start, play
        return task

    def _replay_task(self, idx: np.ndarray, vals: np.ndarray) -> None:
        """A logged :meth:`demonstrate_task` again (its row: NaN, so absent, for a None distance or move count)."""
        row = np.full(4, math.nan)
        row[idx] = vals
        self.demonstrate_task(int(row[0]), float(row[1]), None if math.isnan(row[2]) else float(row[2]),
                              None if math.isnan(row[3]) else int(row[3]))

    def task_time(self) -> float | None:
        """Seconds since the last block-moving task started (None before any): compare with its moves'
        ``t_grasp`` / ``t_release``."""
        return None if self.task_start is None else self.sim_time - self.task_start

    @property
    def demo_playing(self) -> bool:
        """The demonstrator is playing a script (a grasp demonstration, a gesture, a block-moving task) that has not
        finished."""
        d = self.demonstrator
        return d is not None and d.playback is not None and not d.finished

    def demo_time(self) -> float | None:
        """Seconds since the last grasp demonstration started (None before any): compare with
        :func:`sim.demonstrator.grasp_demos.closed_phase`."""
        return None if self.demo_start is None else self.sim_time - self.demo_start

    def demo_hand_joints(self, side: str | None = None) -> dict[str, float]:
        """The demonstrator's hand joints [rad] by hand joint name (``thumb_rot``, ``index_1``, ...; the robot's
        finger structure) of ``side`` (right/left; default: the hand of the last demonstration, else the right).
        Ground truth for evaluation (:func:`sim.demonstrator.grasp_demos.robot_hand_motors`). Raises ValueError
        without a demonstrator."""
        d = self.demonstrator
        if d is None:
            raise ValueError("no demonstrator in this BodySim")
        s = (side or (self.demo_spec.arm if self.demo_spec is not None else "right"))[0]
        q = d.joint_positions()
        return {j: q[f"{s}_{j}"] for j in rb.HAND_JOINTS}

    # ------------------------------------------------------------------ stepping

    def step_control(self) -> None:
        """One control tick: ``substeps`` physics steps, the hand controller and the demonstrator before
        each; then ``tick`` += 1. Touch is the mean over the period."""
        c = self.config
        dt = c.dt
        self._touch_impulse[:] = 0.0
        for _ in range(c.substeps):
            if np.any(self._velocity):
                self.target = np.clip(self.target + self._velocity * dt, self._motor_lo, self._motor_hi)
            self._apply_drive_targets()
            t_next = (self._steps + 1) * dt
            if self.demonstrator is not None:
                self.demonstrator.step(t_next)
            self.scene.step()
            self._steps += 1
            self._read_contacts(dt)
        self._velocity[:] = 0.0
        self._touch = self._touch_impulse / c.control_dt
        self.tick += 1
        self.sim_time = self._steps * dt
        if self.demo_mirror and self.demo_playing:
            self._mirror_hand()

    def _mirror_hand(self) -> None:
        """The mirror game: the demonstrator's working hand takes the robot's hand joints (the same finger
        structure and joint names), so the rendered images of this tick show the other's hand in the shape the
        robot's proprioception reports."""
        demo = self.demonstrator
        assert demo is not None
        side = (self.demo_spec.arm if self.demo_spec is not None else "right")[0]
        q = self.qpos()
        demo.set_joint_positions({f"{side}_{j}": q[j] for j in rb.HAND_JOINTS})

    def _apply_drive_targets(self) -> None:
        jt = self.joint_target
        if self._mj_index is None:
            # Flattened motor -> joint coupling, built once: joint index, its motor, its gear ratio.
            self._mj_index = np.concatenate([np.asarray(ji) for ji in self._motor_joints])
            self._mj_motor = np.concatenate([np.full(len(ji), m) for m, ji in enumerate(self._motor_joints)])
            self._mj_gear = np.concatenate([np.broadcast_to(np.asarray(gr, dtype=np.float64), (len(ji),))
                                            for ji, gr in zip(self._motor_joints, self._motor_gears, strict=True)])
            self._stop_matrix = np.zeros((len(self._adaptive), len(self.hand_links)))
            for row, stops in enumerate(self._adaptive_stop):
                self._stop_matrix[row, stops] = 1.0
        jt[self._mj_index] = self.target[self._mj_motor] * self._mj_gear
        np.clip(jt, self._joint_lo, self._joint_hi, out=jt)
        # A segment whose link, or a link further out on its finger, is pressed holds (plus a squeeze).
        touching = self._stop_matrix @ (self._link_force > self.config.touch_threshold_n) > 0
        adaptive, held = self._adaptive, self._held
        held[adaptive[~touching]] = np.nan
        if touching.any():
            q = self.robot.get_qpos().astype(np.float64)
            j = adaptive[touching]
            held[j] = np.where(np.isnan(held[j]), q[j], held[j])
            jt[j] = np.minimum(jt[j], held[j] + self.config.grip_squeeze_rad)
        # Only changed targets go to PhysX: most joints hold still most of the time.
        sent = self._sent_target
        for i in np.flatnonzero(jt != sent):
            self._joints[i].set_drive_target(float(jt[i]))
        sent[:] = jt

    def _read_contacts(self, dt: float) -> None:
        """Per hand link: contact force in this step [N] (controller); per sensor pad: impulse (touch)."""
        link_force = self._link_force
        link_force[:] = 0.0
        hand = self._hand_link_index
        pads = self._pad_shape_index
        for contact in self.scene.get_contacts():
            b0, b1 = contact.bodies
            i0, i1 = hand.get(id(b0)), hand.get(id(b1))
            s0, s1 = contact.shapes
            p0, p1 = pads.get(id(s0)), pads.get(id(s1))
            if i0 is None and i1 is None and p0 is None and p1 is None:
                continue
            impulse = float(sum(np.linalg.norm(p.impulse) for p in contact.points))
            if impulse == 0.0:
                continue
            for i in (i0, i1):
                if i is not None:
                    link_force[i] += impulse / dt
            for p in (p0, p1):
                if p is not None:
                    self._touch_impulse[p] += impulse

    # ------------------------------------------------------------------ sensing

    def read_joints(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Joint names (SAPIEN order), positions [rad] and velocities [rad/s] (float64)."""
        return (list(self.joint_names), self.robot.get_qpos().astype(np.float64),
                self.robot.get_qvel().astype(np.float64))

    def read_motors(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per motor (``motor_names`` order): position [rad] (a tendon motor: the mean of its joints'
        angles over their gear ratios), target [rad], effort (PD torque, clipped to the force limit [N m];
        a tendon motor: the gear-weighted sum over its joints)."""
        q = self.robot.get_qpos().astype(np.float64)
        dq = self.robot.get_qvel().astype(np.float64)
        tau = np.clip(self._kp * (self.joint_target - q) - self._kd * dq, -self._fmax, self._fmax)
        coupling = list(zip(self._motor_joints, self._motor_gears, strict=True))
        pos = np.array([float(np.mean(q[ji] / gr)) for ji, gr in coupling])
        eff = np.array([float(np.sum(tau[ji] * gr)) for ji, gr in coupling])
        return pos, self.target.copy(), eff

    def read_touch(self) -> np.ndarray:
        """Contact force magnitude [N] per sensor (``sensor_names`` order), mean over the last tick."""
        return self._touch.copy()

    def render_eyes(self) -> tuple[np.ndarray, np.ndarray]:
        """(left, right) RGB images, ``height`` x ``width`` x 3 uint8, of the current state."""
        if not self.cameras:
            raise RuntimeError("BodySim was built with render=False")
        if self.plate is not None:
            self.plate.follow(self._links["palm"].entity_pose)
        self.scene.update_render()
        out = []
        for cam in self.cameras:
            cam.take_picture()
            # OpenCV drops the alpha channel in one pass (numpy's strided copy took 40 times longer).
            out.append(cv2.cvtColor(cam.get_picture("Color"), cv2.COLOR_RGBA2RGB))
        return out[0], out[1]

    # ------------------------------------------------------------------ snapshot and restore

    def snapshot(self) -> dict[str, Any]:
        """Everything a fresh BodySim of the same config needs to continue exactly from here (see the module
        docstring). Keys: ``format`` (:data:`SNAPSHOT_FORMAT`), ``config`` and ``scene_config`` (JSON dicts),
        ``params_digest`` (sha256 of the robot parameters), ``tick``, ``steps`` (physics steps), ``sim_time``
        [s], ``cmd_tick``/``cmd_mode``/``cmd_values`` (:meth:`sim.command_log.CommandLog.arrays`), and
        ``state``: a flat dict of arrays (:meth:`state_arrays`) that :meth:`restore` checks. Values are numpy
        arrays, str, int, float, bool, None, lists and dicts; the arrays are copies."""
        return {"format": SNAPSHOT_FORMAT, "config": self.config.model_dump(mode="json"),
                "scene_config": self.scene_config.model_dump(mode="json"), "params_digest": self._params_digest(),
                "tick": self.tick, "steps": self._steps, "sim_time": self.sim_time, **self._log.arrays(),
                "state": self.state_arrays()}

    @classmethod
    def from_snapshot(cls, snapshot: dict[str, Any], params: RobotParams = DEFAULT) -> BodySim:
        """A new BodySim of the snapshot's config and scene, restored to it (:meth:`restore`)."""
        from sim.scene_config import SceneConfig

        sim = cls(BodySimConfig.model_validate(snapshot["config"]), params,
                  scene_config=SceneConfig.model_validate(snapshot["scene_config"]))
        sim.restore(snapshot)
        return sim

    def restore(self, snapshot: dict[str, Any]) -> None:
        """Put this freshly built BodySim (tick 0, no command yet; same config, scene and robot parameters as
        the snapshot's, in any process) in the snapshot's state: replay the logged commands tick by tick
        without rendering, then check :meth:`state_arrays` against the snapshot's bit for bit. Raises
        ValueError for a BodySim that is not fresh or a snapshot of another format, :class:`SnapshotMismatch`
        for another config or a state that differs."""
        if snapshot.get("format") != SNAPSHOT_FORMAT:
            raise ValueError(f"not a BodySim snapshot: format {snapshot.get('format')!r}, want {SNAPSHOT_FORMAT!r}")
        start = self.config.start_tick
        if self.tick != start or len(self._log):
            raise ValueError(f"restore needs a freshly built BodySim (this one is at tick {self.tick} with "
                             f"{len(self._log)} commands)")
        ours = {"config": self.config.model_dump(mode="json"),
                "scene_config": self.scene_config.model_dump(mode="json"), "params_digest": self._params_digest()}
        other = [k for k, v in ours.items() if snapshot[k] != v]
        if other:
            raise SnapshotMismatch(f"snapshot of another BodySim: {', '.join(other)} differ")
        log = CommandLog.from_arrays(snapshot["cmd_tick"], snapshot["cmd_mode"], snapshot["cmd_values"])
        ticks = int(snapshot["tick"])
        pending = list(log.by_tick())
        i = 0
        for k in range(start, ticks + 1):
            while i < len(pending) and pending[i][0] == k:
                _, mode, idx, vals = pending[i]
                if mode == "place":
                    names = list(self.world.objects)
                    mask = int(vals[1]) if len(vals) > 1 else -1
                    self.place_objects(int(vals[0]), None if mask < 0 else
                                       [n for i, n in enumerate(names) if mask >> i & 1])
                elif mode == "demo":
                    from sim.demonstrator.grasp_demos import SPEC_VALUES, decode_spec

                    self.demonstrate(decode_spec(vals[:SPEC_VALUES]), mirror=len(vals) > SPEC_VALUES and vals[-1] > 0)
                elif mode == "gesture":
                    self._replay_gesture(idx, vals)
                elif mode == "task":
                    self._replay_task(idx, vals)
                else:
                    self.apply_command(mode, [self.motor_names[j] for j in idx], vals)  # type: ignore[arg-type]
                i += 1
            if k < ticks:
                self.step_control()
        if i != len(pending):
            raise SnapshotMismatch(f"{len(pending) - i} logged commands lie after tick {ticks}")
        reached = self.state_arrays()
        want = snapshot["state"]
        bad = sorted(set(want) ^ set(reached)) + [
            k for k in want if k in reached and not np.array_equal(
                np.asarray(want[k]), reached[k], equal_nan=reached[k].dtype.kind == "f")]
        if bad or self._steps != int(snapshot["steps"]) or self.sim_time != float(snapshot["sim_time"]):
            raise SnapshotMismatch(f"restore at tick {ticks} did not reach the snapshot's state: "
                                   f"{', '.join(bad) or 'time'} differ (was the scene changed other than by "
                                   "apply_command?)")

    def state_arrays(self) -> dict[str, np.ndarray]:
        """The state a restore must reproduce: robot ``qpos``/``qvel`` (float32 as PhysX has them, SAPIEN order),
        motor ``target``/``velocity`` and ``joint_target`` [rad, rad/s], the hand controller's ``held`` angles
        (NaN: free) and ``link_force`` [N], ``touch`` [N], ``object_pose`` (N x 7: position, quaternion w x y z,
        world) and ``object_velocity`` (N x 6: linear [m/s], angular [rad/s]) of the world's objects, the
        demonstrator's ``demo_q`` (its joint vector [rad]) and ``demo_held`` (per object: 1 held, 0 not) and, once
        a grasp demonstration, a gesture or a task was started (:meth:`demonstrate`, :meth:`gesture`,
        :meth:`demonstrate_task`; absent before, so that snapshots without one keep their keys), ``demo_root`` (the
        demonstrator's 4 x 4 world pose), and ``demo_play`` (the last demonstration's spec, five numbers, and its
        start time [s]), ``gesture_play`` (the last gesture: :meth:`GesturePlay.encode`) and ``task_play`` (the last
        task: :meth:`TaskPlay.encode`) once there was one."""
        objects = list(self.world.objects)
        pose = np.zeros((len(objects), 7))
        vel = np.zeros((len(objects), 6))
        for r, name in enumerate(objects):
            p = self.world.objects[name].get_pose()
            body = self.world.bodies[name]
            pose[r, :3], pose[r, 3:] = p.p, p.q
            vel[r, :3], vel[r, 3:] = body.get_linear_velocity(), body.get_angular_velocity()
        demo = self.demonstrator
        held = set() if demo is None else {h.name for h in demo.held.values()}
        out = {"qpos": self.robot.get_qpos().copy(), "qvel": self.robot.get_qvel().copy(),
               "target": self.target.copy(), "velocity": self._velocity.copy(),
               "joint_target": self.joint_target.copy(), "held": self._held.copy(),
               "link_force": self._link_force.copy(), "touch": self._touch.copy(),
               "object_pose": pose, "object_velocity": vel,
               "demo_q": np.zeros(0) if demo is None else demo.q.copy(),
               "demo_held": np.array([name in held for name in objects], dtype=np.int8)}
        if demo is not None and (self.demo_spec is not None or self.last_gesture is not None
                                 or self.task_play is not None):
            out["demo_root"] = demo.root.copy()
        if demo is not None and self.demo_spec is not None:
            from sim.demonstrator.grasp_demos import encode_spec

            out["demo_play"] = np.append(encode_spec(self.demo_spec), float(self.demo_start or 0.0))
        if demo is not None and self.last_gesture is not None:
            out["gesture_play"] = self.last_gesture.encode()
        if demo is not None and self.task_play is not None:
            out["task_play"] = self.task_play.encode()
        return out

    def _params_digest(self) -> str:
        return hashlib.sha256(repr(self.params).encode()).hexdigest()

    # ------------------------------------------------------------------ truth

    def truth_geometry(self) -> list[BodyGeometry]:
        """Every posed body: robot links, world (table, targets, objects), demonstrator links."""
        return list(self._geometry)

    def truth_poses(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Names (as in :meth:`truth_geometry`), world positions N x 3 and quaternions N x 4 (w x y z)."""
        from sim.world import world_poses

        names = [ln.name for ln in self._robot_truth_links]
        link_poses = [ln.entity_pose for ln in self._robot_truth_links]
        pos = [np.array([p.p for p in link_poses], dtype=np.float64).reshape(-1, 3)]
        quat = [np.array([p.q for p in link_poses], dtype=np.float64).reshape(-1, 4)]
        wn, wp, wq = world_poses(self.world)
        names += wn
        pos.append(wp)
        quat.append(wq)
        if self.demonstrator is not None:
            dn, dp, dq = self.demonstrator.poses()
            names += dn
            pos.append(dp)
            quat.append(dq)
        return names, np.concatenate(pos), np.concatenate(quat)

    def link_pose(self, name: str) -> np.ndarray:
        """World pose (4 x 4) of a robot link."""
        return self._links[name].entity_pose.to_transformation_matrix()

    def qpos(self) -> dict[str, float]:
        return rb.qpos_dict(self.robot)

    def close(self) -> None:
        """Drop the scene (cameras, physics) so that its memory is freed now."""
        self.cameras = []
        self.scene = None  # type: ignore[assignment]
