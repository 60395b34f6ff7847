"""The servo: eye-to-hand visual servoing by task sequencing with learned Jacobians (thesis section 2.4).

One eye (``eye``) watches the four-point plate on the back of the hand (:mod:`sim.hand_plate`); the head is held
at ``head``. Per control tick the servo detects the points (:func:`skills.moments.detect_points`), computes the
features of its tasks (:mod:`skills.moments`: ``centering`` eq. 2.29, ``zoom``, ``orientation``,
``perspective``), each task's error ``e_i = s_i - s_i*`` (eq. 2.26), and the joint velocity of the stack of tasks
(:func:`skills.servo.stack_law`, eqs. 2.21-2.23, with :class:`skills.servo.Continuity`, eqs. 2.24-2.25, when
the stack changes), which it sends to the body as a velocity command for the next control period.

**An episode** (:class:`~schemas.servo.ServoPhase`): the arm is shown the goal posture ``goal`` and the servo
records the features it sees there as ``s*`` (the robot learns its goal by seeing it, not from a model); the arm
goes to ``start``; the estimator learns from ``explore_motions`` small random motions around it; the arm goes back
to ``start``; then the servo runs until every task has converged (``||e_i|| <= tol_i`` for ``hold_iterations``),
or reports the target out of reach after ``reach_iterations`` (or lost, when it has not been seen for
``lost_ticks_max``). The laws (:class:`~schemas.servo.ServoLaw`):
``sequencing`` adds a task when those in the stack have converged; ``all_at_once`` stacks every task from the
start; ``full_task`` servoes all the features as one task (no priorities).

**Estimators.** Each task's Jacobian ``J_i = de_i/dq`` comes from the implementation's estimator
(:mod:`skills.jacobian`), each its own registered implementation of this actor: ``broyden`` (eq. 2.15),
``correlation`` (RLS with forgetting), ``direct-inverse`` (learns ``H_i = J_i^+``; the projectors use
``pinv(H_i)``), ``offline`` (correlation over the exploration, then frozen) and ``analytic``
(:mod:`actors.servo_analytic`, a coarse kinematic model: the one baseline that may use one). They share one
:class:`ServoState`: on a swap (``baltazar swap servo --impl correlation``) the successor adopts the learned
``J_i`` (and its own covariances when it wrote them last) and goes on from the same tick.

**Faults.** Features lost (a point out of the image or hidden, the plate not found): the servo sends nothing
(velocity commands hold the arm where it is), reports the reason in ``servo/status`` and resumes when the
features return (after ``lost_ticks_max`` the episode ends as ``lost``: never a hang); the estimators skip the
gap. A singular or ill-conditioned Jacobian: the pseudo-inverse drops
singular values under 10 % of the largest (:func:`skills.servo.pinv`) and the status reports the condition
number. Not converged within ``reach_iterations``: the episode ends as ``unreachable``.

Outputs: ``body/command/servo``, ``servo/status`` (every tick), ``servo/episode`` (once),
``metrics/servo/error_<task>`` and ``metrics/servo/condition`` (every servo iteration: the recording's curves),
``metrics/servo/{converged,iterations}`` (at the end).
"""

from __future__ import annotations

import logging
import math
from abc import ABC, abstractmethod
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.lockstep import TickFrame, port
from runtime.registry import register
from runtime.state import ActorState, Array, RngScope, new_rng_state
from schemas.base import Message, NDArray
from schemas.body import EYE_KEYS, JOINTS_KEY, MOTORS_KEY, EyeImage, JointState, MotorCommand, MotorState, command_key
from schemas.metrics import METRIC_KEY, Metric, metric_key
from schemas.servo import EPISODE_KEY, STATUS_KEY, Outcome, ServoEpisode, ServoLaw, ServoPhase, ServoStatus
from skills import jacobian as jac
from skills import moments
from skills.servo import (
    Continuity,
    Gain,
    Task,
    condition_number,
    converged,
    equilibrated,
    merge_tasks,
    pinv,
    release,
    stack_law,
    without_joints,
)

log = logging.getLogger("baltazar.servo")

COMMAND_KEY = command_key("servo")
TaskName = Literal["centering", "zoom", "orientation", "perspective"]
UNITS = {"centering": "px", "zoom": "px", "orientation": "rad", "perspective": ""}
ARM = ["arm_1", "arm_2", "arm_3", "arm_4", "arm_5", "arm_6"]

# The servo postures (found once offline with sim.kinematics, as an experimenter places a robot; the robot itself
# only ever sees them through its eye). The head turned to the right eye's view of the hand; at the goal the plate
# faces the right eye 55 cm away, parallel to the image plane within 3 deg, every joint at least 0.25 rad inside
# its limits (the arm cannot hold the plate facing the eye much nearer: its shoulder flexes forward 45 deg at most);
# at the start it is 8 cm aside and turned 25 deg about the optical axis (the arm 0.1-0.4 rad away on 5 joints).
HEAD = {"head_pan": 0.507, "head_tilt": -1.2, "eye_left_verge": 0.2, "eye_right_verge": 0.2}
GOAL = {"arm_1": -0.535, "arm_2": -0.2, "arm_3": -1.035, "arm_4": -1.321, "arm_5": -1.321, "arm_6": -0.397}
START = {"arm_1": -0.665, "arm_2": 0.055, "arm_3": -1.273, "arm_4": -0.936, "arm_5": -1.355, "arm_6": -0.457}


class ServoConfig(ActorConfig):
    eye: Literal["left", "right"] = "right"
    joints: list[str] = Field(default_factory=lambda: list(ARM))
    head: dict[str, float] = Field(default_factory=lambda: dict(HEAD))
    goal: dict[str, float] = Field(default_factory=lambda: dict(GOAL))
    start: dict[str, float] = Field(default_factory=lambda: dict(START))
    tasks: list[TaskName] = Field(default_factory=lambda: ["centering", "orientation"], min_length=1)
    law: ServoLaw = ServoLaw.SEQUENCING
    gain: dict[str, float] = Field(default_factory=lambda: {"centering": 1.5, "zoom": 1.5, "orientation": 1.5,
                                                              "perspective": 1.0},
                                   description="lambda per task [1/s] (eq. 2.23)")
    tol: dict[str, float] = Field(default_factory=lambda: {"centering": 1.0, "zoom": 0.3, "orientation": 0.01,
                                                             "perspective": 0.01},
                                  description="||e_i|| under which a task has converged (px, px, rad, 1: the "
                                  "perspective of a 6 cm plate at 55 cm is weak; moving, it jitters by ~0.005)")
    mu: float = Field(5.0, gt=0, description="decay of the continuity term [1/s] (eq. 2.25)")
    hold_iterations: int = Field(5, ge=1, description="iterations a stack stays converged before the next task")
    settle_ticks: int = Field(40, ge=1, description="ticks to settle after a position move")
    explore_motions: int = Field(250, ge=0, description="small random motions the estimator learns from first")
    explore_speed: float = Field(0.15, gt=0, description="std of the exploring joint velocity [rad/s]")
    explore_spring: float = Field(1.0, ge=0, description="pull back to the start posture [1/s]")
    max_speed: float = Field(0.6, gt=0, description="norm limit of the commanded joint velocity [rad/s]")
    reach_iterations: int = Field(600, ge=1, description="iterations after which the target is out of reach")
    lost_ticks_max: int = Field(150, ge=1, description="ticks the target may stay lost before the episode ends")
    alpha: float = Field(0.1, gt=0, le=2, description="Broyden gain (eq. 2.15; 0.1 as in Table 3.1)")
    forgetting: float = Field(0.99, gt=0, le=1, description="RLS forgetting factor of correlation")
    inverse_forgetting: float = Field(0.995, gt=0, le=1, description="RLS forgetting factor of direct-inverse")
    p0: float = Field(1e4, gt=0, description="RLS prior variance of a fresh estimator [1/rad^2]")
    adopt_p0: float = Field(400.0, gt=0, description="correlation's prior variance on a J it adopts [1/rad^2]: "
                            "the matrix counts as the evidence of ~100 motions of 5 mrad, not as nothing")
    adopt_p0_inverse: float = Field(0.05, gt=0, description="direct-inverse's prior variance on an H it adopts "
                                    "[1/feature unit^2]")
    min_motion: float = Field(1e-4, ge=0, description="no update for ||dq|| below this [rad]")
    seed: int = 0


class ServoState(ActorState):
    rng: dict[str, Any]
    phase: ServoPhase = ServoPhase.GOAL
    moved: bool = False  #: the current phase's position command was sent
    wait: int = 0
    s_star: list[Array] = []
    J: list[Array] = []  #: per task, the forward Jacobian every implementation keeps current (m_i x n)
    P: list[Array] = []  #: per task, the correlation's covariance (n x n)
    H: list[Array] = []  #: per task, the direct-inverse's H (n x m_i)
    PH: list[Array] = []  #: per task, the direct-inverse's covariance (m_i x m_i)
    estimator: str = ""  #: the implementation that last wrote the matrices
    prev_q: Array | None = None
    prev_s: list[Array] | None = None
    explored: int = 0
    iteration: int = 0
    k: int = 1  #: tasks in the stack (sequencing)
    converged_for: int = 0
    stack_changed: bool = True
    tau: float = 0.0
    jump: Array | None = None
    last_qdot: Array | None = None
    task_start: list[int] = []
    errors: list[list[float]] = []
    centering: list[list[float]] = []
    cond_active: list[float] = []
    cond_all: list[float] = []
    cond_all_eq: list[float] = []
    lost_ticks: int = 0
    lost_for: int = 0
    blocked: dict[int, float] = {}  #: joint index -> sign of the velocity that took it to its limit
    swaps: list[int] = []
    outcome: Outcome = Outcome.RUNNING


class ServoFrame(TickFrame):
    joints: JointState | None = port(JOINTS_KEY)
    motors: MotorState | None = port(MOTORS_KEY)
    left: EyeImage | None = port(EYE_KEYS["left"])
    right: EyeImage | None = port(EYE_KEYS["right"])


class Servo(Actor, ABC):
    """The shared servo; subclasses are the estimators (:meth:`_learn`, :meth:`_jacobian`)."""

    name = "servo"
    Frame = ServoFrame
    State = ServoState
    state: ServoState
    outputs = (COMMAND_KEY, STATUS_KEY, EPISODE_KEY, METRIC_KEY)
    Config = ServoConfig
    checkpoint_on = "clock"
    learns_online: ClassVar[bool] = True
    """Whether the estimator keeps learning while it servoes (``offline`` does not)."""
    learns_from_exploring: ClassVar[bool] = True
    """Whether it explores first (``analytic`` has nothing to learn)."""

    def __init__(self, config: ServoConfig | None = None) -> None:
        super().__init__(config)
        self.config: ServoConfig
        c = self.config
        self.state = ServoState(rng=new_rng_state(c.seed))
        self.dims = [moments.FEATURES[t][1] for t in c.tasks]
        self.n = len(c.joints)

    # ------------------------------------------------------------------------------------- estimators

    def _fresh(self) -> None:
        """Empty matrices: J_i = 0 (nothing learned), the RLS covariances at their prior."""
        st, p0 = self.state, self.config.p0
        st.J = [np.zeros((m, self.n)) for m in self.dims]
        st.P = [p0 * np.eye(self.n) for _ in self.dims]
        st.H = [np.zeros((self.n, m)) for m in self.dims]
        st.PH = [p0 * np.eye(m) for m in self.dims]

    def _adopt(self, previous: str) -> None:
        """Take over the matrices another implementation learned (a swap): J_i always; the others as written."""

    @abstractmethod
    def _learn(self, i: int, dq: np.ndarray, de: np.ndarray) -> None:
        """Update task ``i``'s matrices from a motion ``dq`` [rad] and its feature change ``de``."""

    def _jacobian(self, i: int, q: np.ndarray, points: np.ndarray, image: EyeImage) -> np.ndarray:
        return self.state.J[i]

    def _learns(self, phase: ServoPhase) -> bool:
        return phase == ServoPhase.EXPLORE or (phase == ServoPhase.SERVO and self.learns_online)

    # ------------------------------------------------------------------------------------- the tick

    def on_clock(self, tick: int, frame: TickFrame) -> Outputs:
        assert isinstance(frame, ServoFrame)
        st, c = self.state, self.config
        if not st.J:
            self._fresh()
            st.estimator = self.impl
        if st.estimator != self.impl:
            log.info("servo: %s takes over the matrices %s learned", self.impl, st.estimator)
            self._adopt(st.estimator)
            st.estimator = self.impl
            if st.phase in (ServoPhase.SERVO, ServoPhase.LOST):
                st.swaps.append(st.iteration)
        image = frame.right if c.eye == "right" else frame.left
        if frame.joints is None or image is None:
            return None
        by_name = dict(zip(frame.joints.names, frame.joints.q.to_numpy().tolist(), strict=False))
        q = np.array([by_name[j] for j in c.joints])
        rgb = image.rgb.to_numpy()
        target = moments.detect_points(rgb)
        s = None if target is None else [moments.FEATURES[t][0](target.points) for t in c.tasks]
        self._update_estimators(q, s)
        out: list[tuple[str, Message]] = []
        if st.phase == ServoPhase.DONE:
            return None
        if st.phase in (ServoPhase.GOAL, ServoPhase.START):
            out += self._posture(q, s)
        elif st.phase == ServoPhase.EXPLORE:
            out += self._explore(q, s)
        else:
            out += self._servo(frame.joints.header.sim_time, q, s, target, image, rgb, frame.motors)
        out.append((STATUS_KEY, self._status(tick, s, rgb if s is None else None)))
        return out

    def _update_estimators(self, q: np.ndarray, s: list[np.ndarray] | None) -> None:
        st = self.state
        if s is not None and st.prev_q is not None and st.prev_s is not None and self._learns(st.phase):
            dq = q - st.prev_q
            if np.linalg.norm(dq) >= self.config.min_motion:
                for i, name in enumerate(self.config.tasks):
                    self._learn(i, dq, moments.feature_error(s[i], st.prev_s[i], name))
                if st.phase == ServoPhase.EXPLORE:
                    st.explored += 1
        st.prev_q = q if s is not None else None
        st.prev_s = s

    # ------------------------------------------------------------------------------------- phases

    def _move(self, targets: dict[str, float]) -> tuple[str, Message]:
        return (COMMAND_KEY, MotorCommand(mode="position", names=list(targets), values=list(targets.values())))

    def _posture(self, q: np.ndarray, s: list[np.ndarray] | None) -> list[tuple[str, Message]]:
        st, c = self.state, self.config
        if not st.moved:
            st.moved, st.wait = True, c.settle_ticks
            pose = c.goal if st.phase == ServoPhase.GOAL else c.start
            return [self._move({**c.head, **pose})]
        st.wait -= 1
        if st.wait > 0:
            return []
        if s is None:
            log.warning("servo: the target is not in view at the %s posture; waiting", st.phase.value)
            st.wait = c.settle_ticks
            return []
        st.moved = False
        if st.phase == ServoPhase.GOAL:
            st.s_star = [np.asarray(x, dtype=np.float64) for x in s]
            st.phase = ServoPhase.START
            return []
        if st.explored < c.explore_motions and self.learns_from_exploring:
            st.phase = ServoPhase.EXPLORE
            return []
        st.phase, st.iteration, st.k = ServoPhase.SERVO, 0, 1
        st.task_start = [0] + [-1] * (len(c.tasks) - 1) if c.law == ServoLaw.SEQUENCING else [0] * len(c.tasks)
        st.stack_changed = True
        return []

    def _explore(self, q: np.ndarray, s: list[np.ndarray] | None) -> list[tuple[str, Message]]:
        st, c = self.state, self.config
        if st.explored >= c.explore_motions:
            st.phase, st.moved = ServoPhase.START, False  # back to the start posture, then servo
            return []
        q0 = np.array([c.start[j] for j in c.joints])
        with RngScope(st) as rng:
            v = rng.normal(0.0, c.explore_speed, self.n)
        v = v - c.explore_spring * (q - q0)
        return [(COMMAND_KEY, MotorCommand(mode="velocity", names=list(c.joints), values=v.tolist()))]

    def _tasks(self, q: np.ndarray, s: list[np.ndarray], points: np.ndarray, image: EyeImage) -> list[Task]:
        c, st = self.config, self.state
        return [Task(name, moments.feature_error(s[i], st.s_star[i], name), self._jacobian(i, q, points, image),
                     Gain(c.gain[name]), c.tol[name]) for i, name in enumerate(c.tasks)]

    def _servo(self, t: float, q: np.ndarray, s: list[np.ndarray] | None, target: Any, image: EyeImage,
               rgb: np.ndarray, motors: MotorState | None = None) -> list[tuple[str, Message]]:
        """One iteration at sim time ``t`` [s] (the continuity term's clock)."""
        st, c = self.state, self.config
        if s is None:
            if st.phase != ServoPhase.LOST:
                log.warning("servo: features lost (%s); holding the arm", moments.why_lost(rgb))
            st.phase = ServoPhase.LOST
            st.lost_ticks += 1
            st.lost_for += 1
            if st.lost_for >= c.lost_ticks_max:
                log.warning("servo: the target has been lost for %d ticks; episode ended", st.lost_for)
                return self._finish(Outcome.LOST, q)
            return []  # silence: velocity commands last one period, so the arm holds
        if st.phase == ServoPhase.LOST:
            log.info("servo: features back; resuming")
            st.phase = ServoPhase.SERVO
        st.lost_for = 0
        tasks = self._tasks(q, s, target.points, image)
        if c.law == ServoLaw.SEQUENCING:
            active = tasks[:st.k]
        else:
            active = tasks
        stack = [merge_tasks(active)] if c.law == ServoLaw.FULL_TASK else active
        # Joint limits (the body reports the motors it held at one): a held joint leaves the law until the law
        # without it would move it back.
        qdot_n = stack_law(stack, self.n).theta_dot
        if motors is not None and st.last_qdot is not None:
            for name in motors.clamped:
                if name in c.joints:
                    j = c.joints.index(name)
                    st.blocked.setdefault(j, float(np.sign(st.last_qdot[j])))
        st.blocked = release(st.blocked, qdot_n)
        if st.blocked:
            mask = np.zeros(self.n, dtype=bool)
            mask[list(st.blocked)] = True
            qdot_n = stack_law(without_joints(stack, mask), self.n).theta_dot
        if st.stack_changed:
            previous = st.last_qdot if st.last_qdot is not None else np.zeros(self.n)
            cont = Continuity.at_change(t, previous, qdot_n, c.mu)
            st.tau, st.jump, st.stack_changed = t, cont.jump, False
        qdot = qdot_n if st.jump is None else Continuity(st.tau, st.jump, c.mu).apply(qdot_n, t)
        speed = float(np.linalg.norm(qdot))
        if speed > c.max_speed:
            qdot = qdot * (c.max_speed / speed)
        st.last_qdot = qdot
        st.errors.append([t_.norm for t_ in tasks])
        st.centering.append(tasks[0].e.tolist() if c.tasks[0] == "centering" else [math.nan, math.nan])
        st.cond_active.append(condition_number(np.vstack([t_.J for t_ in active])))
        J_all = np.vstack([t_.J for t_ in tasks])
        st.cond_all.append(condition_number(J_all))
        st.cond_all_eq.append(condition_number(equilibrated(J_all)))
        st.iteration += 1
        out: list[tuple[str, Message]] = [
            (COMMAND_KEY, MotorCommand(mode="velocity", names=list(c.joints), values=qdot.tolist()))]
        # The curves a viewer plots (the recording's metrics view): each task's error and the conditioning.
        out += [(metric_key(self.name, f"error_{t_.name}"), Metric(name=f"error_{t_.name}", value=t_.norm,
                                                                   unit=UNITS[t_.name])) for t_ in tasks]
        out.append((metric_key(self.name, "condition"), Metric(name="condition", value=st.cond_active[-1])))
        st.converged_for = st.converged_for + 1 if converged(active) else 0
        if st.converged_for >= c.hold_iterations:
            if c.law == ServoLaw.SEQUENCING and st.k < len(tasks):
                st.task_start[st.k] = st.iteration
                st.k += 1
                st.converged_for, st.stack_changed = 0, True
            else:
                return out + self._finish(Outcome.CONVERGED, q)
        elif st.iteration >= c.reach_iterations:
            log.warning("servo: the target is out of reach: not converged after %d iterations", st.iteration)
            return out + self._finish(Outcome.UNREACHABLE, q)
        return out

    def _finish(self, outcome: Outcome, q: np.ndarray) -> list[tuple[str, Message]]:
        st, c = self.state, self.config
        st.phase, st.outcome = ServoPhase.DONE, outcome
        episode = ServoEpisode(
            impl=self.impl, law=c.law, tasks=list(c.tasks), outcome=outcome, explore_motions=st.explored,
            iterations=st.iteration, task_start=list(st.task_start), errors=st.errors, centering_px=st.centering,
            condition_active=st.cond_active, condition_all=st.cond_all, condition_all_equilibrated=st.cond_all_eq,
            lost_ticks=st.lost_ticks,
            swaps=list(st.swaps))
        return [self._move(dict(zip(c.joints, q.tolist(), strict=True))),
                (EPISODE_KEY, episode),
                (metric_key(self.name, "converged"), Metric(name="converged",
                                                            value=float(outcome == Outcome.CONVERGED))),
                (metric_key(self.name, "iterations"), Metric(name="iterations", value=float(st.iteration)))]

    def _status(self, tick: int, s: list[np.ndarray] | None, rgb: np.ndarray | None) -> ServoStatus:
        st, c = self.state, self.config
        errors = None
        if s is not None and st.s_star:
            errors = [float(np.linalg.norm(moments.feature_error(s[i], st.s_star[i], n)))
                      for i, n in enumerate(c.tasks)]
        if c.law == ServoLaw.SEQUENCING:
            active = list(c.tasks[:st.k])
        else:
            active = list(c.tasks)
        in_servo = st.phase in (ServoPhase.SERVO, ServoPhase.LOST, ServoPhase.DONE)
        return ServoStatus(tick=tick, impl=self.impl, law=c.law, phase=st.phase, iteration=st.iteration,
                           active=active if in_servo else [], errors=errors,
                           condition=st.cond_active[-1] if st.cond_active else None,
                           lost_reason=moments.why_lost(rgb) if rgb is not None else None,
                           jacobian=NDArray.from_numpy(np.vstack(st.J)) if st.J else None)


# ----------------------------------------------------------------------------------------- the estimators


@register
class BroydenServo(Servo):
    """Broyden's rank-one update (eq. 2.15) of each task's Jacobian, at every frame."""

    impl = "broyden"

    def _learn(self, i: int, dq: np.ndarray, de: np.ndarray) -> None:
        st, c = self.state, self.config
        state = jac.BroydenState(J=st.J[i], alpha=c.alpha, min_motion=c.min_motion)
        st.J[i] = np.array(jac.update_broyden(state, dq, de).J)


@register
class CorrelationServo(Servo):
    """Correlation: recursive least squares with forgetting on ``de = J dq`` (section 2.4.2)."""

    impl = "correlation"
    own = ("correlation", "offline")
    forgetting_of: ClassVar[str] = "forgetting"

    def _adopt(self, previous: str) -> None:
        if previous not in self.own:  # its covariances are not ours: keep J, trusted as a prior
            self.state.P = [self.config.adopt_p0 * np.eye(self.n) for _ in self.dims]

    def _forgetting(self) -> float:
        return self.config.forgetting

    def _learn(self, i: int, dq: np.ndarray, de: np.ndarray) -> None:
        st, c = self.state, self.config
        state = jac.RlsState(W=st.J[i], P=st.P[i], forgetting=self._forgetting(), min_motion=c.min_motion,
                             kind="correlation")
        new = jac.update_correlation(state, dq, de)
        st.J[i], st.P[i] = np.array(new.W), np.array(new.P)


@register
class OfflineServo(CorrelationServo):
    """Offline learning: least squares over the exploring motions (no forgetting), then a fixed Jacobian."""

    impl = "offline"
    learns_online = False

    def _forgetting(self) -> float:
        return 1.0


@register
class DirectInverseServo(Servo):
    """Direct-inverse: RLS with forgetting on ``dq = H de``; the projectors need ``J_i = pinv(H_i)``."""

    impl = "direct-inverse"

    def _adopt(self, previous: str) -> None:
        st = self.state
        st.H = [pinv(J, rel=1e-6) for J in st.J]
        st.PH = [self.config.adopt_p0_inverse * np.eye(m) for m in self.dims]

    def _learn(self, i: int, dq: np.ndarray, de: np.ndarray) -> None:
        st, c = self.state, self.config
        state = jac.RlsState(W=st.H[i], P=st.PH[i], forgetting=c.inverse_forgetting, min_motion=c.min_motion,
                             kind="direct_inverse")
        new = jac.update_direct_inverse(state, dq, de)
        st.H[i], st.PH[i] = np.array(new.W), np.array(new.P)
        st.J[i] = pinv(st.H[i], rel=1e-6)  # kept current for the projectors and for a successor
