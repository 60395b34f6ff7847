"""Stage-1 trials with the learned maps: open-loop reaches (section 3.1.3) and redundancy optimisation (2.3.3).

It starts when the learner is ``ready`` and both maps it needs have arrived as model messages (it rebuilds
them with :mod:`skills.lwr`; it never sees kinematics or the simulator's poses).

The redundancy optimisation trials run first, then the reaches (whose metrics open the stage gate).

**Open-loop reach.** Targets are places the hand has been: the arm moves to a random posture ``q*`` of the
babbling box and, once settled, the gaze that fixates the hand, ``g*``, is the target. The arm then moves
to the next target posture (so every reach starts far from its target), and from there the arm-head map gives
the posture for ``g*`` with the free redundant joint kept where it is, ``q = [arm_head(g*, r), r]``. The eyes
hold ``g*`` (:class:`~schemas.learning.GazeGoal`) while the arm moves there in one open-loop command; after
``settle_ticks`` the trial records whether the hand is in view of each eye, and its angular distance from
the held gaze direction (``image_error_rad``; ``in_fovea`` below ``fovea_rad``). The evaluator adds the
3-D distance, measured in the simulator.

**Redundancy optimisation (figure 2.8).** The hand's direction at a random posture is the target ``I*``; from
another start posture the redundant joints descend the secondary criterion chosen in the config (``criterion``):
comfort ``||theta - mu||^2`` (``mu``: the centres of the babbling box, where the map is valid; section 2.3.3)
or minimum norm ``||theta||^2`` (eq. 2.6) along ``n = g(I*, r)`` (eq. 2.5, :func:`skills.redundancy.
optimise_redundant`); the arm moves to the result and the eyes measure the final image error, the angle
between the hand's direction and ``I*``.

Metrics (``metrics/reacher/*``): ``reach_in_view`` (hand seen by both eyes), ``reach_in_fovea``,
``reach_image_error_median`` [rad], ``reach_trials``, ``optimise_cost_reduction``,
``optimise_image_error`` [rad] (medians over the optimisation trials), and ``done`` (1) at the end.
Reports: ``fig-2.8``.
Lockstep: the protocol (:class:`Step`) advances on ticks, each with its tick frame.
"""

from __future__ import annotations

import json
import logging
import math
from enum import StrEnum
from typing import Any, Literal

import numpy as np
from pydantic import Field

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.lockstep import TickFrame, port
from runtime.registry import register
from runtime.state import ActorState, RngScope, new_rng_state
from schemas.base import Message
from schemas.body import JOINTS_KEY, JointState, MotorCommand, command_key
from schemas.learning import (
    GAZE_GOAL_KEY,
    MODEL_KEY,
    PROGRESS_KEY,
    REPORT_KEY,
    TRIAL_KEY,
    ExperimentReport,
    GazeGoal,
    LearnerProgress,
    ModelMessage,
    ReachTrial,
    report_key,
)
from schemas.metrics import METRIC_KEY, Metric, metric_key
from schemas.vision import BLOBS_KEY, FEATURES_KEY, BlobFeatures, StereoFeatures
from skills import lwr
from skills.redundancy import ComfortCost, Cost, MinNormCost, Partition, lwr_map, optimise_redundant

log = logging.getLogger(__name__)

COMMAND_KEY = command_key("reacher")


class ReacherConfig(ActorConfig):
    joints: list[str] = Field(default_factory=lambda: ["arm_1", "arm_2", "arm_3", "arm_4"])
    box_lower: list[float] = Field(default_factory=lambda: [-0.785, -0.74, -0.535, -1.57])
    box_upper: list[float] = Field(default_factory=lambda: [-0.495, -0.19, 0.0, -1.22])
    target_margin: float = Field(0.05, ge=0, description="targets are drawn this far inside the box [rad]")
    trials: int = Field(20, ge=0)
    optimise_trials: int = Field(3, ge=0)
    settle_ticks: int = Field(30, ge=1)
    fovea_rad: float = Field(0.05, gt=0, description="radius of the fovea around the image centre [rad]")
    colour: str = "green"
    criterion: Literal["comfort", "min_norm"] = Field(
        "comfort", description="secondary criterion of eq. 2.5: comfort (box centres) or minimum norm (eq. 2.6)")
    step: float = Field(0.1, gt=0, description="gradient step of eq. 2.5 [rad per unit gradient]")
    iters: int = Field(60, ge=1)
    seed: int = 1


class Step(StrEnum):
    """Where the trial protocol is (the ``_after_<step>`` method runs when the wait is over)."""

    WAIT = "wait"
    OPT_TARGET = "opt_target"
    OPT_START = "opt_start"
    OPT_FINAL = "opt_final"
    TARGET = "target"
    REACH = "reach"
    DONE = "done"


class ReacherState(ActorState):
    rng: dict[str, Any]
    ready: bool = False
    step: Step = Step.WAIT
    wait: int = 0
    pending: dict[str, Any] | None = None
    """The recorded target waiting to be reached."""
    next_pending: dict[str, Any] | None = None
    trials: list[dict[str, Any]] = []
    optimised: list[dict[str, Any]] = []
    current: dict[str, Any] = {}
    models: dict[str, ModelMessage] = {}


class ReacherFrame(TickFrame):
    joints: JointState | None = port(JOINTS_KEY)
    features: StereoFeatures | None = port(FEATURES_KEY)
    blobs: BlobFeatures | None = port(BLOBS_KEY)
    progress: LearnerProgress | None = port(PROGRESS_KEY, lag=1)


@register
class Reacher(Actor):
    """Open-loop reaches with the arm-head map, and redundancy optimisation with the minimum-order SMM."""

    name = "reacher"
    inputs = {MODEL_KEY: "on_model"}
    Frame = ReacherFrame
    State = ReacherState
    state: ReacherState
    outputs = (COMMAND_KEY, GAZE_GOAL_KEY, TRIAL_KEY, METRIC_KEY, REPORT_KEY)
    Config = ReacherConfig
    checkpoint_on = "clock"  # its state holds the maps: once per tick, not per message

    def __init__(self, config: ReacherConfig | None = None) -> None:
        super().__init__(config)
        self.config: ReacherConfig
        c = self.config
        self.lower, self.upper = np.array(c.box_lower), np.array(c.box_upper)
        self.state = ReacherState(rng=new_rng_state(c.seed))
        self._states: dict[str, lwr.LwrState] = {}
        self._frame: ReacherFrame | None = None

    @property
    def trials(self) -> list[dict[str, Any]]:
        return self.state.trials

    @property
    def optimised(self) -> list[dict[str, Any]]:
        return self.state.optimised

    # ------------------------------------------------------------------------------------------ inputs

    def on_model(self, msg: ModelMessage) -> Outputs:
        old = self.state.models.get(msg.map)
        if msg.kind == "lwr" and (old is None or msg.version >= old.version):
            self.state.models[msg.map] = msg
            self._states.pop(msg.map, None)
        return None

    def _q(self) -> dict[str, float]:
        j = self._frame.joints if self._frame is not None else None
        return {} if j is None else dict(zip(j.names, j.q.to_numpy().tolist(), strict=False))

    def _f(self) -> StereoFeatures | None:
        return self._frame.features if self._frame is not None else None

    def _b(self) -> BlobFeatures | None:
        return self._frame.blobs if self._frame is not None else None

    def _lwr(self, name: str) -> lwr.LwrState:
        if name not in self._states:
            self._states[name] = lwr.from_dict(json.loads(self.state.models[name].params_json))
        return self._states[name]

    # ------------------------------------------------------------------------------------------ helpers

    def _draw(self) -> np.ndarray:
        m = self.config.target_margin
        lo, hi = self.lower + m, self.upper - m
        with RngScope(self.state) as rng:
            return lo + rng.random(len(lo)) * (hi - lo)

    def _move(self, q: np.ndarray, clip: bool = True) -> tuple[str, Message]:
        # Reaches are not clipped to the box: where no in-box solution exists the map's extrapolation is
        # better than the box's edge (the body clamps to the joint limits).
        q = np.clip(q, self.lower, self.upper) if clip else q
        return (COMMAND_KEY, MotorCommand(mode="position", names=list(self.config.joints),
                                          values=[float(x) for x in q]))

    def _metric(self, name: str, value: float, unit: str = "") -> tuple[str, Message]:
        return (metric_key(self.name, name), Metric(name=name, value=float(value), unit=unit))

    def _seen(self, blobs: BlobFeatures | None) -> tuple[bool, bool]:
        if blobs is None:
            return False, False
        c = self.config.colour
        return any(b.name == c for b in blobs.left), any(b.name == c for b in blobs.right)

    # ------------------------------------------------------------------------------------------ the trials

    def on_clock(self, tick: int, frame: TickFrame) -> Outputs:
        """Tick k: the joints and what the eyes saw in tick k (and the learner's progress of k - 1)."""
        assert isinstance(frame, ReacherFrame)
        st = self.state
        self._frame = frame
        if frame.progress is not None and frame.progress.phase == "ready":
            st.ready = True
        if st.step == Step.DONE:
            return None
        if st.step == Step.WAIT:
            if not (st.ready and {"arm_head", "min_order_smm"} <= set(st.models)):
                return None
            # Optimisation trials first: the reaches end the stage-1 protocol (their metrics open the gate).
            st.step = Step.OPT_TARGET if self.config.optimise_trials else Step.TARGET
            if st.step == Step.TARGET and not self.config.trials:
                st.step = Step.DONE
                return None
            return self._start_target(tick)
        st.wait -= 1
        if st.wait > 0:
            return None
        return getattr(self, f"_after_{st.step.value}")(tick, tick)

    def _start_target(self, tick: int) -> Outputs:
        q = self._draw()
        self.state.current = {"q_target": q.tolist()}
        self.state.wait = self.config.settle_ticks
        return [self._move(q)]

    def _after_target(self, tick: int, prev: int) -> Outputs:
        f = self._f()
        recorded = None
        if f is not None and not f.lost and f.target_gaze is not None:
            recorded = {"gaze": list(f.target_gaze), "tick": prev, "q": self.state.current["q_target"]}
        else:
            log.info("reacher: the hand is not in view at the target posture; target skipped")
        out: list[tuple[str, Message]] = []
        if self.state.pending is not None:
            out += self._start_reach(prev)
            self.state.step = Step.REACH
            self.state.next_pending = recorded
            return out
        self.state.pending = recorded
        return self._start_target(tick)

    def _start_reach(self, prev: int) -> list[tuple[str, Message]]:
        assert self.state.pending is not None
        q_now = self._q()
        names = self.config.joints
        m = self.state.models["arm_head"]
        free = [j for j in m.inputs if j in names]
        r = np.array([q_now.get(j, 0.5 * (self.lower[names.index(j)] + self.upper[names.index(j)])) for j in free])
        x = np.concatenate([np.asarray(self.state.pending["gaze"], dtype=float), r])
        y = lwr.predict(self._lwr("arm_head"), x)
        by_name = {**dict(zip(m.outputs, y.tolist(), strict=True)), **dict(zip(free, r.tolist(), strict=True))}
        q = np.array([by_name[j] for j in names])
        self.state.current["predicted"] = q.tolist()
        self.state.wait = self.config.settle_ticks
        g = self.state.pending["gaze"]
        return [(GAZE_GOAL_KEY, GazeGoal(hold=True, pan=g[0], tilt=g[1], vergence=g[2])), self._move(q, clip=False)]

    def _after_reach(self, tick: int, prev: int) -> Outputs:
        assert self.state.pending is not None
        in_l, in_r = self._seen(self._b())
        f = self._f()
        g = self.state.pending["gaze"]
        err = None
        if f is not None and f.target_gaze is not None:
            err = math.hypot(f.target_gaze[0] - g[0], f.target_gaze[1] - g[1])
        trial = ReachTrial(trial=len(self.trials), tick_target=self.state.pending["tick"], tick_reached=prev,
                           target_gaze=tuple(g), joints=list(self.config.joints),
                           predicted=self.state.current["predicted"], in_left=in_l, in_right=in_r,
                           in_fovea=err is not None and err <= self.config.fovea_rad, image_error_rad=err)
        self.state.trials.append(trial.model_dump(exclude={"header"}))
        out: list[tuple[str, Message]] = [(TRIAL_KEY, trial), (GAZE_GOAL_KEY, GazeGoal(hold=False))]
        self.state.pending = self.state.next_pending
        if len(self.trials) < self.config.trials:
            out += self._reach_metrics()  # running: the gate opens as soon as every condition holds
        if len(self.trials) >= self.config.trials:
            self.state.pending = None
            self.state.step = Step.DONE
            return out + self._reach_metrics() + [self._metric("done", 1.0)]
        self.state.step = Step.TARGET
        return out + self._start_target(tick)

    def _reach_metrics(self) -> list[tuple[str, Message]]:
        t = self.trials
        errs = [x["image_error_rad"] for x in t if x["image_error_rad"] is not None]
        return [self._metric("reach_trials", len(t)),
                self._metric("reach_in_view", np.mean([x["in_left"] and x["in_right"] for x in t])),
                self._metric("reach_in_fovea", np.mean([x["in_fovea"] for x in t])),
                self._metric("reach_image_error_median", float(np.median(errs)) if errs else math.pi, "rad")]

    # -------------------------------------------------------------------------- redundancy optimisation

    def _after_opt_target(self, tick: int, prev: int) -> Outputs:
        f = self._f()
        if f is None or f.lost or f.target_gaze is None:
            return self._start_target(tick)  # not in view: draw another target
        self.state.current["I_star"] = list(f.target_gaze[:2])
        # Start far from comfort (the farthest of a few draws from the box centre), as in figure 2.8: an
        # already comfortable posture has little cost to lose.
        mu = 0.5 * (self.lower + self.upper)
        start = max((self._draw() for _ in range(8)), key=lambda q: float(np.sum((q - mu) ** 2)))
        self.state.current["q_start"] = start.tolist()
        self.state.step = Step.OPT_START
        self.state.wait = self.config.settle_ticks
        return [self._move(start)]

    def _after_opt_start(self, tick: int, prev: int) -> Outputs:
        m = self.state.models["min_order_smm"]
        names = self.config.joints
        n_idx = tuple(names.index(j) for j in m.outputs)
        r_names = [j for j in m.inputs if j in names]
        r_idx = tuple(names.index(j) for j in r_names)
        q_now = self._q()
        r0 = np.array([q_now.get(j, self.state.current["q_start"][names.index(j)]) for j in r_names])
        g, dg_dr = lwr_map(self._lwr("min_order_smm"), 2)
        cost: Cost = ComfortCost(mu=0.5 * (self.lower + self.upper)) if self.config.criterion == "comfort" \
            else MinNormCost()
        res = optimise_redundant(g, dg_dr, np.asarray(self.state.current["I_star"]), r0, cost,
                                 step=self.config.step, iters=self.config.iters,
                                 r_bounds=(self.lower[list(r_idx)], self.upper[list(r_idx)]),
                                 partition=Partition(n_idx, r_idx), tol=1e-4)
        theta = res.theta[-1]
        self.state.current.update(cost=res.costs.tolist(), thetas=res.theta.tolist(),
                            q_measured_start=[q_now.get(j, 0.0) for j in names], final=theta.tolist())
        self.state.step = Step.OPT_FINAL
        self.state.wait = self.config.settle_ticks
        return [self._move(theta)]

    def _after_opt_final(self, tick: int, prev: int) -> Outputs:
        f = self._f()
        I_star = self.state.current["I_star"]
        err = None if f is None or f.target_gaze is None else \
            math.hypot(f.target_gaze[0] - I_star[0], f.target_gaze[1] - I_star[1])
        cost = self.state.current["cost"]
        q_end = self._q()
        start = self.state.current["q_measured_start"]
        travel = {j: abs(q_end.get(j, 0.0) - start[i]) for i, j in enumerate(self.config.joints)}
        self.state.optimised.append({"cost": cost, "joints_rad": self.state.current["thetas"],
                                     "final_image_error_rad": err,
                                     "cost_reduction": 1.0 - cost[-1] / cost[0] if cost[0] > 0 else 0.0,
                                     "joint_travel_rad": travel})
        if len(self.optimised) < self.config.optimise_trials:
            self.state.step = Step.OPT_TARGET
            return self._start_target(tick)
        self.state.step = Step.TARGET if self.config.trials else Step.DONE
        errs = [o["final_image_error_rad"] for o in self.optimised]
        ok = [e for e in errs if e is not None]
        # The figure shows the trial with the median cost reduction, so its curve and the reported medians agree.
        first = sorted(self.optimised, key=lambda o: o["cost_reduction"])[len(self.optimised) // 2]
        report = {"criterion": self.config.criterion, "joint_names": list(self.config.joints),
                  "cost": first["cost"], "joints_rad": first["joints_rad"],
                  "joint_travel_rad": first["joint_travel_rad"],
                  "cost_reduction": float(np.median([o["cost_reduction"] for o in self.optimised])),
                  "final_image_error_rad": float(np.median(ok)) if ok else None,
                  "trials": self.optimised}
        out = [self._metric("optimise_cost_reduction", report["cost_reduction"]),
               self._metric("optimise_image_error", report["final_image_error_rad"] if ok else math.pi, "rad"),
               (report_key("fig-2.8"), ExperimentReport(name="fig-2.8", data_json=json.dumps(report)))]
        return out + (self._start_target(tick) if self.state.step == Step.TARGET else [self._metric("done", 1.0)])
