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
Lockstep: the state machine advances on ticks and uses only messages of earlier ticks.
"""

from __future__ import annotations

import json
import logging
import math
from typing import Any, Literal

import numpy as np
from pydantic import Field

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.registry import register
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


@register
class Reacher(Actor):
    """Open-loop reaches with the arm-head map, and redundancy optimisation with the minimum-order SMM."""

    name = "reacher"
    inputs = {JOINTS_KEY: "on_joints", FEATURES_KEY: "on_features", BLOBS_KEY: "on_blobs",
              PROGRESS_KEY: "on_progress", MODEL_KEY: "on_model"}
    outputs = (COMMAND_KEY, GAZE_GOAL_KEY, TRIAL_KEY, METRIC_KEY, REPORT_KEY)
    Config = ReacherConfig
    checkpoint_on = "clock"  # its state holds the maps: once per tick, not per message

    def __init__(self, config: ReacherConfig | None = None) -> None:
        super().__init__(config)
        self.config: ReacherConfig
        c = self.config
        self.lower, self.upper = np.array(c.box_lower), np.array(c.box_upper)
        self.rng = np.random.default_rng(c.seed)
        self.models: dict[str, ModelMessage] = {}
        self._states: dict[str, lwr.LwrState] = {}
        self.q_at: dict[int, dict[str, float]] = {}
        self.f_at: dict[int, StereoFeatures] = {}
        self.b_at: dict[int, BlobFeatures] = {}
        self.ready = False
        self.step = "wait"
        self.wait = 0
        self.pending: dict[str, Any] | None = None  # the recorded target waiting to be reached
        self.next_pending: dict[str, Any] | None = None
        self.trials: list[dict[str, Any]] = []
        self.optimised: list[dict[str, Any]] = []
        self.current: dict[str, Any] = {}

    # ------------------------------------------------------------------------------------------ inputs

    def on_joints(self, msg: JointState) -> Outputs:
        self.q_at[msg.tick] = dict(zip(msg.names, msg.q.to_numpy().tolist(), strict=False))
        return None

    def on_features(self, msg: StereoFeatures) -> Outputs:
        self.f_at[msg.tick] = msg
        return None

    def on_blobs(self, msg: BlobFeatures) -> Outputs:
        self.b_at[msg.tick] = msg
        return None

    def on_progress(self, msg: LearnerProgress) -> Outputs:
        self.ready = self.ready or msg.phase == "ready"
        return None

    def on_model(self, msg: ModelMessage) -> Outputs:
        old = self.models.get(msg.map)
        if msg.kind == "lwr" and (old is None or msg.version >= old.version):
            self.models[msg.map] = msg
            self._states.pop(msg.map, None)
        return None

    def _lwr(self, name: str) -> lwr.LwrState:
        if name not in self._states:
            self._states[name] = lwr.from_dict(json.loads(self.models[name].params_json))
        return self._states[name]

    # ------------------------------------------------------------------------------------------ helpers

    def _draw(self) -> np.ndarray:
        m = self.config.target_margin
        lo, hi = self.lower + m, self.upper - m
        return lo + self.rng.random(len(lo)) * (hi - lo)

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

    def on_clock(self, tick: int) -> Outputs:
        prev = tick - 1
        for d in (self.q_at, self.f_at, self.b_at):
            for t in [t for t in d if t < prev - 1]:
                del d[t]
        if self.step == "done":
            return None
        if self.step == "wait":
            if not (self.ready and {"arm_head", "min_order_smm"} <= set(self.models)):
                return None
            # Optimisation trials first: the reaches end the stage-1 protocol (their metrics open the gate).
            self.step = "opt_target" if self.config.optimise_trials else "target"
            if self.step == "target" and not self.config.trials:
                self.step = "done"
                return None
            return self._start_target(tick)
        self.wait -= 1
        if self.wait > 0:
            return None
        return getattr(self, f"_after_{self.step}")(tick, prev)

    def _start_target(self, tick: int) -> Outputs:
        q = self._draw()
        self.current = {"q_target": q.tolist()}
        self.wait = self.config.settle_ticks
        return [self._move(q)]

    def _after_target(self, tick: int, prev: int) -> Outputs:
        f = self.f_at.get(prev)
        recorded = None
        if f is not None and not f.lost and f.target_gaze is not None:
            recorded = {"gaze": list(f.target_gaze), "tick": prev, "q": self.current["q_target"]}
        else:
            log.info("reacher: the hand is not in view at the target posture; target skipped")
        out: list[tuple[str, Message]] = []
        if self.pending is not None:
            out += self._start_reach(prev)
            self.step = "reach"
            self.next_pending = recorded
            return out
        self.pending = recorded
        return self._start_target(tick)

    def _start_reach(self, prev: int) -> list[tuple[str, Message]]:
        assert self.pending is not None
        q_now = self.q_at.get(prev, {})
        names = self.config.joints
        m = self.models["arm_head"]
        free = [j for j in m.inputs if j in names]
        r = np.array([q_now.get(j, 0.5 * (self.lower[names.index(j)] + self.upper[names.index(j)])) for j in free])
        x = np.concatenate([np.asarray(self.pending["gaze"], dtype=float), r])
        y = lwr.predict(self._lwr("arm_head"), x)
        by_name = {**dict(zip(m.outputs, y.tolist(), strict=True)), **dict(zip(free, r.tolist(), strict=True))}
        q = np.array([by_name[j] for j in names])
        self.current["predicted"] = q.tolist()
        self.wait = self.config.settle_ticks
        g = self.pending["gaze"]
        return [(GAZE_GOAL_KEY, GazeGoal(hold=True, pan=g[0], tilt=g[1], vergence=g[2])), self._move(q, clip=False)]

    def _after_reach(self, tick: int, prev: int) -> Outputs:
        assert self.pending is not None
        in_l, in_r = self._seen(self.b_at.get(prev))
        f = self.f_at.get(prev)
        g = self.pending["gaze"]
        err = None
        if f is not None and f.target_gaze is not None:
            err = math.hypot(f.target_gaze[0] - g[0], f.target_gaze[1] - g[1])
        trial = ReachTrial(trial=len(self.trials), tick_target=self.pending["tick"], tick_reached=prev,
                           target_gaze=tuple(g), joints=list(self.config.joints),
                           predicted=self.current["predicted"], in_left=in_l, in_right=in_r,
                           in_fovea=err is not None and err <= self.config.fovea_rad, image_error_rad=err)
        self.trials.append(trial.model_dump(exclude={"header"}))
        out: list[tuple[str, Message]] = [(TRIAL_KEY, trial), (GAZE_GOAL_KEY, GazeGoal(hold=False))]
        self.pending = self.next_pending
        if len(self.trials) >= self.config.trials:
            self.pending = None
            self.step = "done"
            return out + self._reach_metrics() + [self._metric("done", 1.0)]
        self.step = "target"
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
        f = self.f_at.get(prev)
        if f is None or f.lost or f.target_gaze is None:
            return self._start_target(tick)  # not in view: draw another target
        self.current["I_star"] = list(f.target_gaze[:2])
        # Start far from comfort (the farthest of a few draws from the box centre), as in figure 2.8: an
        # already comfortable posture has little cost to lose.
        mu = 0.5 * (self.lower + self.upper)
        start = max((self._draw() for _ in range(8)), key=lambda q: float(np.sum((q - mu) ** 2)))
        self.current["q_start"] = start.tolist()
        self.step = "opt_start"
        self.wait = self.config.settle_ticks
        return [self._move(start)]

    def _after_opt_start(self, tick: int, prev: int) -> Outputs:
        m = self.models["min_order_smm"]
        names = self.config.joints
        n_idx = tuple(names.index(j) for j in m.outputs)
        r_names = [j for j in m.inputs if j in names]
        r_idx = tuple(names.index(j) for j in r_names)
        q_now = self.q_at.get(prev, {})
        r0 = np.array([q_now.get(j, self.current["q_start"][names.index(j)]) for j in r_names])
        g, dg_dr = lwr_map(self._lwr("min_order_smm"), 2)
        cost: Cost = ComfortCost(mu=0.5 * (self.lower + self.upper)) if self.config.criterion == "comfort" \
            else MinNormCost()
        res = optimise_redundant(g, dg_dr, np.asarray(self.current["I_star"]), r0, cost,
                                 step=self.config.step, iters=self.config.iters,
                                 r_bounds=(self.lower[list(r_idx)], self.upper[list(r_idx)]),
                                 partition=Partition(n_idx, r_idx), tol=1e-4)
        theta = res.theta[-1]
        self.current.update(cost=res.costs.tolist(), thetas=res.theta.tolist(),
                            q_measured_start=[q_now.get(j, 0.0) for j in names], final=theta.tolist())
        self.step = "opt_final"
        self.wait = self.config.settle_ticks
        return [self._move(theta)]

    def _after_opt_final(self, tick: int, prev: int) -> Outputs:
        f = self.f_at.get(prev)
        I_star = self.current["I_star"]
        err = None if f is None or f.target_gaze is None else \
            math.hypot(f.target_gaze[0] - I_star[0], f.target_gaze[1] - I_star[1])
        cost = self.current["cost"]
        q_end = self.q_at.get(prev, {})
        start = self.current["q_measured_start"]
        travel = {j: abs(q_end.get(j, 0.0) - start[i]) for i, j in enumerate(self.config.joints)}
        self.optimised.append({"cost": cost, "joints_rad": self.current["thetas"], "final_image_error_rad": err,
                               "cost_reduction": 1.0 - cost[-1] / cost[0] if cost[0] > 0 else 0.0,
                               "joint_travel_rad": travel})
        if len(self.optimised) < self.config.optimise_trials:
            self.step = "opt_target"
            return self._start_target(tick)
        self.step = "target" if self.config.trials else "done"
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
        return out + (self._start_target(tick) if self.step == "target" else [self._metric("done", 1.0)])

    # ------------------------------------------------------------------------------------------ state

    def state_dict(self) -> dict[str, Any]:
        return {"rng": self.rng.bit_generator.state, "ready": self.ready, "step": self.step, "wait": self.wait,
                "pending": self.pending, "next_pending": self.next_pending,
                "trials": self.trials, "optimised": self.optimised, "current": self.current,
                "models": {k: m.model_dump_json() for k, m in self.models.items()},
                "inputs": {"q": {str(t): q for t, q in self.q_at.items()},
                            "f": {str(t): f.model_dump_json() for t, f in self.f_at.items()},
                            "b": {str(t): b.model_dump_json() for t, b in self.b_at.items()}}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state["rng"]
        self.ready, self.step, self.wait = bool(state["ready"]), state["step"], int(state["wait"])
        self.pending, self.next_pending = state["pending"], state["next_pending"]
        self.trials, self.optimised, self.current = state["trials"], state["optimised"], state["current"]
        self.models = {k: ModelMessage.model_validate_json(v) for k, v in state["models"].items()}
        self._states = {}
        p = state.get("inputs", {})
        self.q_at = {int(t): dict(q) for t, q in p.get("q", {}).items()}
        self.f_at = {int(t): StereoFeatures.model_validate_json(f) for t, f in p.get("f", {}).items()}
        self.b_at = {int(t): BlobFeatures.model_validate_json(b) for t, b in p.get("b", {}).items()}
