"""The body: the simulated robot (SAPIEN, :class:`sim.body_sim.BodySim`) as an actor, and the lockstep clock.

Its host runs the clock (:mod:`runtime.lockstep`, :class:`~runtime.lockstep.Barrier`); the body itself only
steps the world and says what it senses. ``on_clock(k, frame)`` applies the commands the participants sent
for tick ``k - 1`` (the frame), steps one control period and returns tick ``k``'s messages, in this order:
``body/joints``, ``body/motors``, ``body/eyes/left``, ``body/eyes/right``, ``body/touch``, ``truth/poses``
(when ``publish_truth``); the host then publishes ``clock/tick`` with ``Tick(tick=k, participants)`` and waits
for their acknowledgements. ``truth/geometry`` is published before tick 0 and again on every
:class:`~schemas.supervisor.StageInfo` (a newcomer, e.g. a restarted recorder, gets it). Tick ``k`` is stamped
``k * substeps / physics_hz`` seconds of sim time.

Commands (``body/command/<sender>``, :class:`~schemas.body.MotorCommand`): position targets [rad] are held
until the next command (PD drives hold them, no drift); a velocity command [rad/s] moves the target for one
control period (servoing sends one per tick; silence holds). A command with a NaN or infinite value, or naming
an unknown motor, is refused whole: one warning and a :class:`~schemas.body.CommandRejected` on
``body/command_rejected``. Values beyond a joint's limits are clamped; the clamped motors are listed in the
next ``MotorState.clamped``. Commands of one tick are applied in the order of their senders' names.

State: after every step the body keeps the simulator's snapshot (:meth:`sim.body_sim.BodySim.snapshot`: joint
positions and velocities, drive targets, objects, demonstrator, RNG, tick), which the host checkpoints; killed
and restarted, it restores it and the host replays the tick it stopped at, so the run goes on exactly.

Clocks (``clock``): *lockstep* (default; the same seed and the same commands per tick give the same run,
whatever the wall clock) or *realtime* (one control period per period of wall time, acknowledgements ignored).

The world's requests (the caregivers'), applied after the commands of the same tick: ``world/place`` puts the
objects back on the table, ``world/demonstrate`` starts a grasp demonstration (:meth:`sim.body_sim.BodySim.demonstrate`,
section 3.2.4), ``world/gesture`` a gesture or the demonstrator's leaving (:meth:`sim.body_sim.BodySim.gesture`,
section 4.3.2), ``world/task`` a block-moving task (:meth:`sim.body_sim.BodySim.demonstrate_task`, section 4.3.3;
its script, with the times of its grasps and releases, goes to ``truth/task`` for the evaluation); one that cannot be
done is one warning, and the body goes on.

``demo_motion`` (for ``baltazar run`` without learners) plays ``motion``: keyframes of motor targets,
linearly interpolated and looped, as data in the config.
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.lockstep import ClockMode, ClockSettings, TickFrame, port
from runtime.registry import register
from runtime.state import ActorState
from schemas.base import NDArray
from schemas.body import (
    COMMAND_KEY,
    COMMAND_REJECTED_KEY,
    EYE_KEYS,
    JOINTS_KEY,
    MOTORS_KEY,
    TOUCH_KEY,
    CommandRejected,
    EyeImage,
    JointState,
    MotorCommand,
    MotorState,
    Touch,
)
from schemas.imitation import GESTURE_KEY, GestureRequest
from schemas.program import TASK_KEY, TASK_TRUTH_KEY, BlockXY, ScriptedMove, ScriptedTask, TaskRequest
from schemas.recognition import DEMONSTRATE_KEY, DemonstrationRequest
from schemas.supervisor import CURRENT_KEY, StageInfo
from schemas.truth import GEOMETRY_KEY, POSES_KEY, Poses, SceneGeometry
from schemas.world import PLACE_KEY, PlaceObjects

if TYPE_CHECKING:
    from sim.body_sim import BodySim, BodySimConfig

log = logging.getLogger("baltazar.body")


class Keyframe(BaseModel):
    """Motor targets [rad] reached at time ``t`` [s] of the motion (motors not named keep theirs)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    t: float = Field(ge=0, allow_inf_nan=False)
    targets: dict[str, float]


# The demo motion, around sim.robot.HOME (open hand above the table, both eyes on the hand marker): the hand
# moves over the table and turns while the head follows the marker (pan/tilt/vergence from
# sim.kinematics.gaze_angles and vergence_angles), the hand closes and opens, the head looks up at the
# demonstrator and back. Loops every 14 s.
_HOME_ARM = {"arm_1": -0.617, "arm_2": -0.488, "arm_3": -0.84, "arm_4": -1.523, "arm_5": -0.813,
             "arm_6": 0.067}
_HOME_HEAD = {"head_pan": 0.502, "head_tilt": -0.953, "eye_left_verge": 0.063, "eye_right_verge": 0.063}
_OPEN = {"m_index": 0.0, "m_thumb_rot": 0.0, "m_thumb_close": 0.0, "m_fingers": 0.0}
_CLOSED = {"m_index": 1.2, "m_thumb_rot": 1.2, "m_thumb_close": 0.9, "m_fingers": 1.3}
DEFAULT_MOTION: tuple[Keyframe, ...] = (
    Keyframe(t=0.0, targets={**_HOME_HEAD, **_HOME_ARM, **_OPEN}),
    Keyframe(t=2.0, targets={"head_pan": 0.408, "head_tilt": -0.937, "arm_2": -0.25, "arm_3": -0.7,
                             "arm_4": -1.35}),
    Keyframe(t=3.5, targets=_CLOSED),
    Keyframe(t=5.0, targets={"head_pan": 0.39, "head_tilt": -0.965, "arm_5": -0.2, "arm_6": 0.5}),
    Keyframe(t=6.5, targets=_OPEN),
    Keyframe(t=8.0, targets={"head_pan": 0.57, "head_tilt": -0.843, "eye_left_verge": 0.054,
                             "eye_right_verge": 0.054, "arm_1": -0.785, "arm_2": -0.45, "arm_3": -0.84,
                             "arm_4": -1.0, "arm_5": -0.813, "arm_6": 0.067}),
    Keyframe(t=9.0, targets={"head_pan": 0.57, "head_tilt": -0.843}),
    Keyframe(t=10.5, targets={"head_pan": 0.0, "head_tilt": -0.087, "eye_left_verge": 0.044,
                              "eye_right_verge": 0.044}),
    Keyframe(t=11.5, targets={"head_pan": 0.0, "head_tilt": -0.087}),
    Keyframe(t=14.0, targets={**_HOME_HEAD, **_HOME_ARM, **_OPEN}),
)


class BodyConfig(ActorConfig):
    scene: str = Field("default", description="sim/scenes/<scene>.toml or a path")
    seed: int = Field(0, ge=0, description="object placement")
    demonstrator: bool = Field(True, description="build the demonstrator if the scene has one")
    demo_script: str | None = Field(None, description="sim/demos/<name>.toml to play (None: the scene's)")
    width: int = Field(320, ge=8, le=4096)
    height: int = Field(240, ge=8, le=4096)
    fovy_deg: float = Field(60.0, gt=1, lt=170)
    substeps: int = Field(8, ge=1, le=1000, description="physics steps per control tick")
    physics_hz: float = Field(240.0, gt=0)
    shader: str = Field("lambert", description="eye shader: sim/shaders/<name> or SAPIEN's (minimal, ...)")
    touch_threshold_n: float = Field(0.05, ge=0, description="a sensor is in contact above this force [N]")
    clock: Literal["lockstep", "realtime"] = "lockstep"
    ack_timeout_s: float = Field(2.0, gt=0, description="lockstep: go on without a silent participant then")
    stage_timeout_s: float = Field(5.0, ge=0, description="lockstep: wait this long for supervisor/current")
    start_timeout_s: float = Field(30.0, gt=0, description="lockstep: tick 0 waits this long (starting)")
    poll_s: float = Field(0.002, gt=0, description="lockstep: how often the host lets the body check acks")
    publish_truth: bool = True
    hand_plate: bool = Field(False, description="the servo's four-point target on the back of the hand")
    initial: dict[str, float] | None = Field(None, description="start joint positions [rad] (None: sim.robot.HOME; "
                                             "joints not named keep HOME's)")
    demo_motion: bool = Field(False, description="play `motion` (a run without learners)")
    motion: tuple[Keyframe, ...] = DEFAULT_MOTION

    @property
    def control_dt(self) -> float:
        return self.substeps / self.physics_hz

    @model_validator(mode="after")
    def _initial_names_joints(self) -> BodyConfig:
        from sim.robot import ALL_JOINTS  # light: tables only, no SAPIEN

        unknown = sorted(set(self.initial or {}) - set(ALL_JOINTS))
        if unknown:
            raise ValueError(f"initial names unknown joints {unknown}")
        return self

    @model_validator(mode="after")
    def _motion_names_motors(self) -> BodyConfig:
        from sim.robot import MOTORS  # light: tables only, no SAPIEN

        unknown = sorted({m for k in self.motion for m in k.targets} - set(MOTORS))
        if unknown:
            raise ValueError(f"motion names unknown motors {unknown}; motors: {', '.join(MOTORS)}")
        times = [k.t for k in self.motion]
        if times != sorted(times):
            raise ValueError("motion keyframes must be in time order")
        return self

    @model_validator(mode="after")
    def _scene_and_script_exist(self) -> BodyConfig:
        """Fail at `baltazar run` (config validation), not when the body process starts."""
        from sim.demonstrator import load_demo
        from sim.world import load_scene

        scene = load_scene(self.scene)  # SceneConfigError / DemoScriptError are ValueErrors: one line each
        script = self.demo_script if self.demo_script is not None else scene.demonstrator.script
        if self.demonstrator and scene.demonstrator.enabled and script:
            load_demo(script, scene)
        return self


def _interpolate(motion: tuple[Keyframe, ...], t: float) -> dict[str, float]:
    """Targets at time ``t`` of a looped keyframe motion (linear between keyframes, per motor)."""
    if not motion:
        return {}
    period = motion[-1].t
    if period > 0:
        t = math.fmod(t, period)
    out: dict[str, float] = {}
    motors = {m for k in motion for m in k.targets}
    for m in sorted(motors):
        keys = [(k.t, k.targets[m]) for k in motion if m in k.targets]
        ts = np.array([k[0] for k in keys])
        vs = np.array([k[1] for k in keys])
        out[m] = float(np.interp(t, ts, vs))
    return out


class BodyState(ActorState):
    sim: dict[str, Any] | None = None
    """The simulator's snapshot after the last step (None before the first)."""
    clamped: list[str] = []
    rejected: int = 0


class BodyFrame(TickFrame):
    commands: tuple[MotorCommand, ...] = port(COMMAND_KEY, many=True)
    places: tuple[PlaceObjects, ...] = port(PLACE_KEY, many=True)
    demos: tuple[DemonstrationRequest, ...] = port(DEMONSTRATE_KEY, many=True)
    gestures: tuple[GestureRequest, ...] = port(GESTURE_KEY, many=True)
    tasks: tuple[TaskRequest, ...] = port(TASK_KEY, many=True)


@register
class Body(Actor):
    name = "body"
    impl = "default"
    version = "1"
    is_clock = True
    inputs = {CURRENT_KEY: "on_stage"}
    Frame = BodyFrame
    State = BodyState
    state: BodyState
    outputs = (
        JOINTS_KEY, MOTORS_KEY, EYE_KEYS["left"], EYE_KEYS["right"], TOUCH_KEY, COMMAND_REJECTED_KEY,
        POSES_KEY, GEOMETRY_KEY, TASK_TRUTH_KEY,
    )
    Config = BodyConfig

    def __init__(self, config: BodyConfig | None = None) -> None:
        super().__init__(config)
        self.cfg: BodyConfig = self.config  # type: ignore[assignment]
        self.sim: BodySim | None = None
        self.tick = -1
        """The last tick stepped to (-1: none yet)."""
        self._geometry_due = True

    def clock_settings(self) -> ClockSettings:
        c = self.cfg
        return ClockSettings(mode=ClockMode(c.clock), period_s=c.control_dt, ack_timeout_s=c.ack_timeout_s,
                             stage_timeout_s=c.stage_timeout_s, start_timeout_s=c.start_timeout_s, poll_s=c.poll_s)

    def tick_time(self, tick: int) -> float:
        return tick * self.cfg.control_dt

    # ------------------------------------------------------------------ lifecycle

    def sim_config(self, start_tick: int = 0) -> BodySimConfig:
        """The simulator's config this body's config makes, its clock starting at ``start_tick``."""
        from sim.body_sim import BodySimConfig

        c = self.cfg
        return BodySimConfig(
            scene=c.scene, seed=c.seed, demonstrator=c.demonstrator, demo_script=c.demo_script,
            width=c.width, height=c.height, fovy_deg=c.fovy_deg, substeps=c.substeps,
            physics_hz=c.physics_hz, shader=c.shader, touch_threshold_n=c.touch_threshold_n,
            hand_plate=c.hand_plate, initial=self._initial(), start_tick=start_tick,
        )

    def make_sim(self, start_tick: int = 0) -> BodySim:
        from sim.body_sim import BodySim

        return BodySim(self.sim_config(start_tick))

    def _initial(self) -> dict[str, float] | None:
        if self.cfg.initial is None:
            return None
        from sim.robot import HOME

        return {**HOME, **self.cfg.initial}

    def on_start(self) -> Outputs:
        snap = self.state.sim
        made = None if snap is None else snap.get("config")  # the simulator config the checkpoint's world had
        start = 0 if made is None else int(made.get("start_tick", 0))
        if made is not None and self._another_world(made):
            # A stage that takes the robot elsewhere (another scene, say: supervisor stages' configure): a new
            # world, but the robot's clock goes on, so that every actor's ticks and the recording's timeline do.
            # (the new world at tick T is the old one's tick T: the host repeats that tick, then steps to T + 1)
            start = int(snap["tick"])
            log.info("body: a new world (scene %s; the checkpoint's was %s): its clock goes on from tick %d",
                     self.cfg.scene, made.get("scene"), start)
            self.state.sim = None
        if self.sim is None:
            self.sim = self.make_sim(start)
        if self.state.sim is not None:
            self.sim.restore(self.state.sim)  # restarted: exactly where the checkpoint left it
            self.tick = self.sim.tick
            log.info("body: resumed at tick %d", self.tick)
        elif start:  # the new world, at the tick its clock goes on from
            self.tick = self.sim.tick
        c = self.cfg
        log.info("body: scene %s seed %d, %dx%d eyes, control period %.4f s, clock %s",
                 c.scene, c.seed, c.width, c.height, c.control_dt, c.clock)
        return None

    def _another_world(self, made: dict[str, Any]) -> bool:
        """The checkpoint's simulator was made from another config (``made``, as JSON) than this body's would be,
        its start tick aside."""
        return {**made, "start_tick": 0} != self.sim_config().model_dump(mode="json")

    def on_stop(self) -> Outputs:
        if self.sim is not None:
            log.info("body: stopped at tick %d (sim time %.2f s), %d commands rejected", self.tick,
                     self.sim.sim_time, self.state.rejected)
            self.sim.close()
            self.sim = None
        return None

    # ------------------------------------------------------------------ inputs

    def _apply(self, msg: MotorCommand) -> str | None:
        """Apply one command; the reason it was refused, if it was."""
        sim = self.sim
        assert sim is not None
        bad = [n for n, v in zip(msg.names, msg.values, strict=True) if not math.isfinite(v)]
        unknown = [n for n in msg.names if n not in sim.motor_index]
        if bad or unknown:
            return (f"non-finite values for {', '.join(bad)}" if bad else
                    f"unknown motors {', '.join(unknown)} (motors: {', '.join(sim.motor_names)})")
        for n in sim.apply_command(msg.mode, msg.names, msg.values):
            if n not in self.state.clamped:
                self.state.clamped.append(n)
        return None

    def on_stage(self, msg: StageInfo) -> Outputs:
        """A stage transition or an actor came alive: republish the geometry (the host repeats the tick)."""
        if self.tick >= 0 and self.cfg.publish_truth and self.sim is not None:
            return [(GEOMETRY_KEY, SceneGeometry(bodies=self.sim.truth_geometry()))]
        return None

    # ------------------------------------------------------------------ the clock

    def on_clock(self, tick: int, frame: TickFrame) -> Outputs:
        assert isinstance(frame, BodyFrame)
        sim = self.sim
        assert sim is not None
        out: list = []
        rejected = []
        for msg in frame.commands:
            reason = self._apply(msg)
            if reason is not None:
                self.state.rejected += 1
                log.warning("body rejected a command from %s: %s", msg.header.source, reason)
                rejected.append((msg.header.source, reason))
        for place in frame.places:  # the caregiver's, between trials (after the commands of the same tick)
            log.info("body: objects placed anew (seed %d%s) at tick %d", place.seed,
                     "" if place.only is None else f", only {', '.join(place.only)}", tick)
            try:
                sim.place_objects(place.seed, place.only)
            except KeyError as e:
                log.warning("body rejected a placement from %s: %s", place.header.source if place.header else "?", e)
        for demo in frame.demos:  # the teacher's: the demonstrator across the table grasps (issue 11)
            self._demonstrate(demo, tick)
        for gesture in frame.gestures:  # the gesture teacher's: the demonstrator gestures or leaves (issue 12)
            self._gesture(gesture, tick)
        for task in frame.tasks:  # the task teacher's: the demonstrator moves the blocks (issue 12)
            out += self._task(task, tick)
        if rejected:
            out.append((COMMAND_REJECTED_KEY, CommandRejected(reason="; ".join(r for _, r in rejected),
                                                              command_source=",".join(s for s, _ in rejected))))
        if tick > 0:
            if self.cfg.demo_motion:
                targets = _interpolate(self.cfg.motion, sim.sim_time)
                names = [n for n in targets if n in sim.motor_index]
                if names:
                    sim.apply_command("position", names, [targets[n] for n in names])
            sim.step_control()
        self.tick = sim.tick
        out += self._sense()
        self.state.sim = sim.snapshot()
        return out

    def _demonstrate(self, demo: DemonstrationRequest, tick: int) -> None:
        from sim.demonstrator.grasp_demos import GraspDemoSpec

        sim = self.sim
        assert sim is not None
        src = demo.header.source if demo.header else "?"
        try:
            spec = GraspDemoSpec(object=demo.object, grasp=demo.grasp, azimuth_deg=demo.azimuth_deg,
                                 place_seed=demo.place_seed, variation_seed=demo.variation_seed)
            sim.demonstrate(spec, mirror=demo.mirror)
        except (KeyError, ValueError) as e:  # no demonstrator, an object the scene lacks, a reach out of range
            log.warning("body rejected demonstration %d from %s: %s", demo.sequence, src, e)
            return
        log.info("body: demonstration %d (%s %s at %.0f deg%s) from tick %d", demo.sequence, demo.grasp, demo.object,
                 demo.azimuth_deg, ", the hand mirroring the robot's" if demo.mirror else "", tick)

    def _gesture(self, req: GestureRequest, tick: int) -> None:
        sim = self.sim
        assert sim is not None
        src = req.header.source if req.header else "?"
        try:
            sim.gesture(req.script, req.azimuth_deg, req.distance)
        except (KeyError, ValueError) as e:  # no demonstrator, a script not shipped or naming what the scene lacks
            log.warning("body rejected gesture %d from %s: %s", req.sequence, src, e)
            return
        if req.script is None:
            log.info("body: gesture %d: the demonstrator steps out of view at tick %d", req.sequence, tick)
        else:
            log.info("body: gesture %d (%s at %.0f deg) from tick %d", req.sequence, req.script, req.azimuth_deg,
                     tick)

    def _task(self, req: TaskRequest, tick: int) -> list:
        sim = self.sim
        assert sim is not None
        src = req.header.source if req.header else "?"
        try:
            task = sim.demonstrate_task(req.seed, req.azimuth_deg, req.distance, req.n_moves)
        except ValueError as e:  # no demonstrator, no blocks, a bad place
            log.warning("body rejected task %d from %s: %s", req.sequence, src, e)
            return []
        log.info("body: task %d (seed %d: %s) from tick %d", req.sequence, req.seed,
                 ", ".join(f"{m.block} -> {m.dest}" for m in task.moves), tick)
        if not self.cfg.publish_truth:
            return []
        return [(TASK_TRUTH_KEY, ScriptedTask(
            sequence=req.sequence, seed=req.seed, start_s=float(sim.task_start or 0.0), length_s=task.duration,
            moves=[ScriptedMove(block=m.block, dest=m.dest, dest_xy=m.dest_xy, t_grasp=m.t_grasp,
                                t_release=m.t_release) for m in task.moves],
            initial=[BlockXY(name=n, xy=xy) for n, xy in task.initial.items()],
            final=[BlockXY(name=n, xy=xy) for n, xy in task.final.items()]))]

    def _sense(self) -> Outputs:
        sim = self.sim
        assert sim is not None
        k = sim.tick
        out: list = []
        if self._geometry_due and self.cfg.publish_truth:
            out.append((GEOMETRY_KEY, SceneGeometry(bodies=sim.truth_geometry())))
            self._geometry_due = False
        names, q, dq = sim.read_joints()
        out.append((JOINTS_KEY, JointState(tick=k, names=names, q=NDArray.from_numpy(q),
                                           dq=NDArray.from_numpy(dq))))
        pos, target, effort = sim.read_motors()
        out.append((MOTORS_KEY, MotorState(
            tick=k, names=list(sim.motor_names), position=NDArray.from_numpy(pos),
            target=NDArray.from_numpy(target), effort=NDArray.from_numpy(effort), clamped=self.state.clamped,
        )))
        self.state.clamped = []
        left, right = sim.render_eyes()
        fx, fy, cx, cy = sim.intrinsics
        for eye, img in (("left", left), ("right", right)):
            # A view, not a copy: the image is fresh each tick and nothing writes to it.
            out.append((EYE_KEYS[eye], EyeImage(tick=k, eye=eye, rgb=NDArray.from_numpy(img, copy=False),
                                                fx=fx, fy=fy, cx=cx, cy=cy)))
        force = sim.read_touch()
        thr = sim.config.touch_threshold_n
        out.append((TOUCH_KEY, Touch(tick=k, sensors=list(sim.sensor_names), force=NDArray.from_numpy(force),
                                     contact=[bool(f > thr) for f in force], threshold_n=thr)))
        if self.cfg.publish_truth:
            pnames, ppos, pquat = sim.truth_poses()
            out.append((POSES_KEY, Poses(tick=k, names=pnames, position=NDArray.from_numpy(ppos),
                                         quaternion=NDArray.from_numpy(pquat))))
        return out
