"""Evaluation of the open-loop reaches against ground truth (section 3.1.3): how far the hand landed from its
target, in metres. Evaluation only: it reads ``truth/poses`` (the hand marker's world position per tick), which
no learning or control actor may; what it computes goes to metrics and reports, never back to the robot.

For each :class:`~schemas.learning.ReachTrial` the distance is ``|p(tick_reached) - p(tick_target)|`` of the
``hand_marker`` link (the target gaze was recorded while the hand was at ``p(tick_target)``). Metrics
(``metrics/evaluator/*``): ``reach_trials``, ``reach_within_8cm`` (fraction within ``within_m``),
``reach_distance_median`` [m], and the ``reach`` report after every trial.

Stage 2 (issue 10): the near-space map against the objects' true centres (:meth:`ReachEvaluator.on_near_space`),
the open-loop error of each reach for an object (:meth:`ReachEvaluator.on_object_reach`), and each grasp trial
confirmed from ground truth (:meth:`ReachEvaluator.on_grasp`): the object lifted at least ``lift_m`` (5 cm) and
held so for ``hold_s`` (1 s), published as :class:`~schemas.grasp.GraspEvaluation`; ``grasp_success`` is the
confirmed fraction over the trials whose grasp the object affords (``affords``, the thesis' expectation: a power
grasp of the small sphere is expected to fail and is not a failure of grasping).
"""

from __future__ import annotations

import json
import logging
from typing import Any

import numpy as np
from pydantic import Field

from actors import grasp_reports
from runtime.actor import Actor, ActorConfig, Outputs
from runtime.lockstep import TickFrame, port
from runtime.registry import register
from runtime.state import ActorState, Array
from schemas.base import Message
from schemas.grasp import (
    AFFORDANCES_KEY,
    GRASP_EVAL_KEY,
    REACH_KEY,
    Affordances,
    GraspEvaluation,
    GraspTrial,
    ReachToObject,
)
from schemas.grasp import TRIAL_KEY as GRASP_TRIAL_KEY
from schemas.learning import REPORT_KEY, TRIAL_KEY, ExperimentReport, ReachTrial, report_key
from schemas.metrics import METRIC_KEY, Metric, metric_key
from schemas.truth import POSES_KEY, Poses
from schemas.world import NEAR_SPACE_EVAL_KEY, NEAR_SPACE_KEY, NearSpaceEvaluation, NearSpaceMap, ObjectError

log = logging.getLogger(__name__)


class EvaluatorConfig(ActorConfig):
    link: str = "hand_marker"
    object_colours: dict[str, str] = Field(
        default_factory=lambda: {"red": "small_sphere", "yellow": "large_sphere", "blue": "box",
                                 "magenta": "block"},
        description="the near-space map's object ids (colours) -> the scene's object names (sim/scenes/*.toml)")
    within_m: float = Field(0.08, gt=0, description="section 3.1.3: the reach lands within 8 cm")
    keep_ticks: int = Field(600, ge=10, description="hand positions kept (a trial spans < 100 ticks)")
    lift_m: float = Field(0.05, gt=0, description="a confirmed grasp lifts the object at least this [m]")
    hold_s: float = Field(1.0, ge=0, description="... and holds it lifted this long [s]")
    tick_s: float = Field(1.0 / 30.0, gt=0, description="the body's control tick [s]")
    affords: dict[str, list[str]] = Field(
        default_factory=lambda: {"small_sphere": ["precision"], "large_sphere": ["power"],
                                 "box": ["precision", "power"]},
        description="per scene object, the grasps expected to succeed (thesis section 3.2.4): the trials of "
                    "grasp_success")


class EvaluatorState(ActorState):
    ticks: Array = np.zeros(0, dtype=np.int64)
    """Ticks of the kept hand positions, ascending."""
    hand: Array = np.zeros((0, 3))
    """(N, 3) world position of the hand marker [m] at those ticks."""
    trials: list[dict[str, Any]] = []
    waiting: list[ReachTrial] = []
    """Trials whose ticks' poses have not arrived yet."""
    object_reaches: list[ReachToObject] = []
    """Reaches for objects whose ticks' poses have not all arrived yet."""
    open_loop_cm: list[float] = []
    """Per converged reach for an object: how far the servo moved the hand after the open loop [cm]."""
    world: dict[str, list[float]] = {}
    object_z: dict[str, list[float]] = {}
    """Per scene object, its height [m] at each of ``ticks`` (NaN where it was not in the poses)."""
    grasp_waiting: list[GraspTrial] = []
    grasps: list[GraspEvaluation] = []
    reaches: dict[int, dict[str, Any]] = {}
    """Per trial, the reach for an object (:func:`actors.grasp_reports.reach_fields`), for the fig-3.2 report."""
    """The latest world pose (x, y, z, qw, qx, qy, qz) of the head base and of each scene object."""


class EvaluatorFrame(TickFrame):
    poses: Poses | None = port(POSES_KEY)


@register
class ReachEvaluator(Actor):
    name = "evaluator"
    inputs = {TRIAL_KEY: "on_trial", NEAR_SPACE_KEY: "on_near_space", REACH_KEY: "on_object_reach",
              GRASP_TRIAL_KEY: "on_grasp", AFFORDANCES_KEY: "on_affordances"}
    Frame = EvaluatorFrame
    State = EvaluatorState
    state: EvaluatorState
    outputs = (METRIC_KEY, REPORT_KEY, NEAR_SPACE_EVAL_KEY, GRASP_EVAL_KEY)
    Config = EvaluatorConfig

    def __init__(self, config: EvaluatorConfig | None = None) -> None:
        super().__init__(config)
        self.config: EvaluatorConfig

    @property
    def trials(self) -> list[dict[str, Any]]:
        return self.state.trials

    def _hand_at(self, tick: int) -> list[float] | None:
        i = np.searchsorted(self.state.ticks, tick)
        if i < len(self.state.ticks) and self.state.ticks[i] == tick:
            return [float(x) for x in self.state.hand[i]]
        return None

    def on_clock(self, tick: int, frame: TickFrame) -> Outputs:
        assert isinstance(frame, EvaluatorFrame)
        msg, st = frame.poses, self.state
        if msg is not None and self.config.link in msg.names:
            p = msg.position.to_numpy().reshape(-1, 3)[msg.names.index(self.config.link)]
            keep = self.config.keep_ticks - 1
            st.ticks = np.append(st.ticks[-keep:], np.int64(tick))
            st.hand = np.vstack([st.hand[-keep:], p[None].astype(float)])
            pos = msg.position.to_numpy().reshape(-1, 3)
            for name in self.config.object_colours.values():
                z = float(pos[msg.names.index(name), 2]) if name in msg.names else float("nan")
                st.object_z[name] = [*st.object_z.get(name, [])[-keep:], z]
        if msg is not None:
            wanted = {"head_base", *self.config.object_colours.values()}
            pos, quat = msg.position.to_numpy().reshape(-1, 3), msg.quaternion.to_numpy().reshape(-1, 4)
            for i, name in enumerate(msg.names):
                if name in wanted:
                    st.world[name] = [*map(float, pos[i]), *map(float, quat[i])]
        out: list[tuple[str, Message]] = []
        waiting, st.waiting = st.waiting, []
        for trial in waiting:
            out += self.on_trial(trial) or []
        reaches, st.object_reaches = st.object_reaches, []
        for reach in reaches:
            out += self.on_object_reach(reach) or []
        grasps, st.grasp_waiting = st.grasp_waiting, []
        for grasp in grasps:
            out += self.on_grasp(grasp) or []
        return self._last_per_key(out)

    @staticmethod
    def _last_per_key(out: list[tuple[str, Message]]) -> list[tuple[str, Message]]:
        """One message per key and tick (the newest figures)."""
        return list({k: (k, m) for k, m in out}.values())

    def on_trial(self, msg: ReachTrial) -> Outputs:
        target, reached = self._hand_at(msg.tick_target), self._hand_at(msg.tick_reached)
        if target is None or reached is None:
            if self.state.ticks.size and msg.tick_reached < self.state.ticks[0]:
                log.warning("evaluator: no hand position for trial %d (ticks %d, %d)", msg.trial, msg.tick_target,
                            msg.tick_reached)
                return None
            self.state.waiting.append(msg)  # its poses are still to come
            return None
        d = float(np.linalg.norm(np.subtract(reached, target)))
        self.state.trials.append({"trial": msg.trial, "distance_m": d, "in_view": msg.in_left and msg.in_right,
                                  "in_fovea": msg.in_fovea, "image_error_rad": msg.image_error_rad,
                                  "target_m": target, "reached_m": reached})
        trials = self.state.trials
        dist = [t["distance_m"] for t in trials]
        within = float(np.mean([x <= self.config.within_m for x in dist]))
        report = {"trials": len(trials), "distance_m": dist,
                  "in_view_fraction": float(np.mean([t["in_view"] for t in trials])),
                  "in_fovea_fraction": float(np.mean([t["in_fovea"] for t in trials])),
                  "within_m": self.config.within_m, "within_fraction": within,
                  "image_error_rad": [t["image_error_rad"] for t in trials], "per_trial": trials}
        out: list[tuple[str, Message]] = [
            (metric_key(self.name, "reach_trials"), Metric(name="reach_trials", value=len(dist))),
            (metric_key(self.name, "reach_within_8cm"), Metric(name="reach_within_8cm", value=within)),
            (metric_key(self.name, "reach_distance_median"),
             Metric(name="reach_distance_median", value=float(np.median(dist)), unit="m")),
            (report_key("reach"), ExperimentReport(name="reach", data_json=json.dumps(report))),
        ]
        return out

    # ------------------------------------------------------------------------------------ reaching for objects

    def on_object_reach(self, msg: ReachToObject) -> Outputs:
        """The open-loop error of a reach for an object (section 3.1.2, "about 8 cm"): how far the hand marker
        moved between the end of the open-loop reach and the converged servo [cm]. A trial's report keeps its first
        attempt's reach (a trial tried again reaches from rest once more)."""
        if msg.attempt > 0 and msg.trial in self.state.reaches:
            return None
        if msg.outcome != "converged":
            self.state.reaches = {**self.state.reaches, msg.trial: grasp_reports.reach_fields(msg, None)}
            return [self._fig_3_2()]
        before, after = self._hand_at(msg.tick_open_loop), self._hand_at(msg.tick_servoed)
        if before is None or after is None:
            if not self.state.ticks.size or msg.tick_servoed >= self.state.ticks[0]:
                self.state.object_reaches.append(msg)  # its poses are still to come
            return None
        d = 100.0 * float(np.linalg.norm(np.subtract(after, before)))
        self.state.open_loop_cm.append(d)
        self.state.reaches = {**self.state.reaches, msg.trial: grasp_reports.reach_fields(msg, d)}
        return [(metric_key(self.name, "open_loop_error_cm"), Metric(name="open_loop_error_cm", value=d, unit="cm")),
                self._fig_3_2()]

    def _fig_3_2(self) -> tuple[str, Message]:
        st, c = self.state, self.config
        data = grasp_reports.fig_3_2(st.reaches, st.grasps, c.affords, c.object_colours)
        return (report_key("fig-3.2"), ExperimentReport(name="fig-3.2", data_json=json.dumps(data)))

    def on_affordances(self, msg: Affordances) -> Outputs:
        """The robot's affordance table, by scene object, with the confirmed successes (the affordances report)."""
        c = self.config
        data = grasp_reports.affordances(msg, self.state.grasps, c.affords, c.object_colours)
        return [(report_key("affordances"), ExperimentReport(name="affordances", data_json=json.dumps(data)))]

    # ------------------------------------------------------------------------------------ grasps

    def on_grasp(self, msg: GraspTrial) -> Outputs:
        """Confirm a grasp trial from ground truth: the object's rise over the lift and how long it stayed up."""
        st, c = self.state, self.config
        name = c.object_colours.get(msg.object, msg.object)
        lift, held = 0.0, 0.0
        if msg.tick_closed is not None and msg.tick_end is not None:
            if not st.ticks.size or st.ticks[-1] < msg.tick_end:
                st.grasp_waiting.append(msg)  # its poses are still to come
                return None
            z = np.asarray(st.object_z.get(name, []), dtype=float)[-len(st.ticks):]
            ticks = st.ticks[-len(z):] if len(z) else st.ticks[:0]
            lift, held = _lift_and_hold(ticks, z, msg.tick_closed, msg.tick_end, c.lift_m, c.tick_s)
        ev = GraspEvaluation(trial=msg.trial, object=name, grasp=msg.grasp, sensed=msg.success, lift_m=lift,
                             held_s=held, confirmed=bool(lift >= c.lift_m and held >= c.hold_s - 1e-9),
                             attempt=msg.attempt)
        st.grasps = [*st.grasps, ev]
        final = grasp_reports.final_attempts(st.grasps)
        scored = [g for g in final.values() if g.grasp in c.affords.get(g.object, [])]
        out: list[tuple[str, Message]] = [
            (GRASP_EVAL_KEY, ev),
            (metric_key(self.name, "grasp_trials"), Metric(name="grasp_trials", value=len(final))),
            (metric_key(self.name, "grasp_agreement"), Metric(
                name="grasp_agreement", value=float(np.mean([g.sensed == g.confirmed for g in st.grasps])))),
        ]
        if scored:
            out.append((metric_key(self.name, "grasp_success"), Metric(
                name="grasp_success", value=float(np.mean([g.confirmed for g in scored])))))
        return [*out, self._fig_3_2()]

    # ------------------------------------------------------------------------------------ the near-space map

    def on_near_space(self, msg: NearSpaceMap) -> Outputs:
        """A complete map against the objects' true centres, in the head base frame (section 3.1.1)."""
        if not msg.complete or "head_base" not in self.state.world:
            return None
        from skills.rotations import quat_to_matrix

        base = self.state.world["head_base"]
        R, t = quat_to_matrix(base[3:]), np.asarray(base[:3])
        errors, seen = [], set()
        for obj in msg.objects:
            name = self.config.object_colours.get(obj.id)
            if name is None or name not in self.state.world:
                continue
            true = R.T @ (np.asarray(self.state.world[name][:3]) - t)
            errors.append(ObjectError(id=obj.id, object=name, error_m=float(np.linalg.norm(true - obj.head_xyz)),
                                      true_head_xyz=(float(true[0]), float(true[1]), float(true[2]))))
            seen.add(name)
        missing = sorted(n for n in self.config.object_colours.values() if n in self.state.world and n not in seen)
        out: list[tuple[str, Message]] = [(NEAR_SPACE_EVAL_KEY, NearSpaceEvaluation(
            tick=msg.tick, objects=errors, missing=missing))]
        if errors:
            worst = max(e.error_m for e in errors)
            out.append((metric_key(self.name, "near_space_error_max"),
                        Metric(name="near_space_error_max", value=worst, unit="m")))
        return out


def _lift_and_hold(ticks: np.ndarray, z: np.ndarray, tick_closed: int, tick_end: int, lift_m: float,
                   tick_s: float) -> tuple[float, float]:
    """The object's rise ``z(tick_end) - z(tick_closed)`` [m] and how long before ``tick_end`` it has been at least
    ``lift_m`` above ``z(tick_closed)`` without a break [s] (``ticks`` ascending, ``z`` [m] per tick; NaN: unseen).
    """
    window = (ticks >= tick_closed) & (ticks <= tick_end)
    zw = z[window]
    if zw.size < 2 or not np.isfinite(zw[0]) or not np.isfinite(zw[-1]):
        return 0.0, 0.0
    up = np.nan_to_num(zw - zw[0], nan=-np.inf) >= lift_m
    run = 0
    for flag in up[::-1]:  # the unbroken run of lifted ticks that ends at tick_end
        if not flag:
            break
        run += 1
    return float(zw[-1] - zw[0]), max(0.0, (run - 1) * tick_s)
