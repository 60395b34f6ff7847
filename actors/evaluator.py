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

Chapter 4 (issue 12): action-level imitation (4.3.2, Figs. 4.9-4.10). Between the caregiver's ``start`` and ``end``
of a gesture (``teacher/gesture``) it keeps, per ``truth/poses``, the robot's and the demonstrator's right hand
(the wrist) and elbow in their own body frames (:func:`skills.imitation_score.body_frame_points`; the robot's: its
torso's axes, the world's, at ``arm_base``, the centre of its right shoulder; the demonstrator's: from
``demo_r_shoulder_a``, ``demo_l_shoulder_a`` and ``demo_torso``'s z) with the sim time, and counts the imitator's
frames (``imitator/state``) with and without a demonstrator. At the ``end`` it scores the gesture
(:func:`skills.imitation_score.score_gesture`, the demonstrator's arm scaled to the robot's, both lengths measured
on the truth) and publishes an :class:`~schemas.imitation.ImitationScore`; after the ``end`` flagged ``last``, the
``fig-4.9`` report (``fig-4.10`` for the 2D VPT) of the gestures since the previous one.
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
from schemas.base import Message, NDArray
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
from schemas.imitation import (
    GESTURE_CUE_KEY,
    IMITATION_KEY,
    IMITATION_SCORE_KEY,
    GestureCue,
    GestureEvent,
    GestureRequest,
    ImitationScore,
    ImitationState,
    VptKind,
)
from schemas.learning import REPORT_KEY, TRIAL_KEY, ExperimentReport, ReachTrial, report_key
from schemas.metrics import METRIC_KEY, Metric, metric_key
from schemas.truth import POSES_KEY, Poses
from schemas.world import NEAR_SPACE_EVAL_KEY, NEAR_SPACE_KEY, NearSpaceEvaluation, NearSpaceMap, ObjectError
from skills import imitation_score

log = logging.getLogger(__name__)

ROBOT_ARM = ("arm_base", "arm_4", "palm")
"""The robot's right shoulder (frame 0, the shoulder's centre), elbow (MDH frame 4, on the elbow axis) and wrist
(frame 6, on the wrist axis): link origins (sim/README.md, "Frames and placement")."""
ROBOT_TORSO = "torso"
"""The robot's root link: its axes are the robot's body axes (the world's at ``base_yaw`` 0)."""
DEMO_ARM = ("demo_r_shoulder_a", "demo_r_forearm", "demo_r_palm")
"""The demonstrator's right shoulder joint, elbow (the forearm's origin) and wrist (the palm's origin)."""
DEMO_BODY = ("demo_l_shoulder_a", "demo_torso")
"""Its left shoulder joint (the shoulder line) and torso (whose z is the torso's up)."""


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
    imitation_max_lag_s: float = Field(1.0, ge=0, description="the longest lag of the robot's imitation behind "
                                       "the demonstrator that the score searches [s]")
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
    gesture: GestureCue | None = None
    """The ``start`` of the gesture being shown, None between gestures."""
    gesture_t: Array = np.zeros(0)
    """(N,) sim time [s] of each kept arm sample of the gesture, ascending."""
    gesture_arms: Array = np.zeros((0, 4, 3))
    """(N, 4, 3) [m] per sample: the robot's hand and elbow, the demonstrator's hand and elbow, each in its own body
    frame (the demonstrator's not yet scaled)."""
    gesture_lengths: Array = np.zeros((0, 2))
    """(N, 2) [m] per sample: the robot's and the demonstrator's upper arm + forearm, from the truth."""
    gesture_frames: list[int] = [0, 0]
    """The imitator's frames during the gesture with a demonstrator seen, and without."""
    vpt: VptKind | None = None
    """The imitator's VPT, from its latest frame."""
    imitation_scores: list[ImitationScore] = []
    """The gestures scored since the last report."""


class EvaluatorFrame(TickFrame):
    poses: Poses | None = port(POSES_KEY)


@register
class ReachEvaluator(Actor):
    name = "evaluator"
    inputs = {TRIAL_KEY: "on_trial", NEAR_SPACE_KEY: "on_near_space", REACH_KEY: "on_object_reach",
              GRASP_TRIAL_KEY: "on_grasp", AFFORDANCES_KEY: "on_affordances", GESTURE_CUE_KEY: "on_gesture",
              IMITATION_KEY: "on_imitation"}
    Frame = EvaluatorFrame
    State = EvaluatorState
    state: EvaluatorState
    outputs = (METRIC_KEY, REPORT_KEY, NEAR_SPACE_EVAL_KEY, GRASP_EVAL_KEY, IMITATION_SCORE_KEY)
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
            if st.gesture is not None:
                self._keep_arms(msg)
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

    # ------------------------------------------------------------------------------------ action-level imitation

    def _keep_arms(self, msg: Poses) -> None:
        """Keep this tick's hands and elbows in their body frames (a tick without both arms keeps nothing)."""
        st = self.state
        index = {n: i for i, n in enumerate(msg.names)}
        if any(n not in index for n in (*ROBOT_ARM, *DEMO_ARM, *DEMO_BODY)):
            return
        # The host stamps the sim time; a message built by hand (header.tick None) falls back on the tick.
        t = msg.header.sim_time if msg.header.tick is not None else msg.tick * self.config.tick_s
        if st.gesture_t.size and t <= st.gesture_t[-1]:
            return  # a tick seen already (the score needs ascending times)
        pos = msg.position.to_numpy().reshape(-1, 3).astype(float)
        quat = msg.quaternion.to_numpy().reshape(-1, 4)
        from skills.rotations import quat_to_matrix

        shoulder, elbow, wrist = (pos[index[n]] for n in ROBOT_ARM)
        # The robot has no left-shoulder link: its body axes are its torso's (the world's, at base_yaw 0).
        R = quat_to_matrix(quat[index[ROBOT_TORSO]]) if ROBOT_TORSO in index else np.eye(3)
        robot = imitation_score.body_frame_points(shoulder, shoulder + R[:, 1], R[:, 2], np.stack([wrist, elbow]))
        d_shoulder, d_elbow, d_wrist = (pos[index[n]] for n in DEMO_ARM)
        up = quat_to_matrix(quat[index["demo_torso"]])[:, 2]
        demo = imitation_score.body_frame_points(d_shoulder, pos[index["demo_l_shoulder_a"]], up,
                                                 np.stack([d_wrist, d_elbow]))
        lengths = [float(np.linalg.norm(elbow - shoulder) + np.linalg.norm(wrist - elbow)),
                   float(np.linalg.norm(d_elbow - d_shoulder) + np.linalg.norm(d_wrist - d_elbow))]
        st.gesture_t = np.append(st.gesture_t, float(t))
        st.gesture_arms = np.concatenate([st.gesture_arms, np.concatenate([robot, demo])[None]])
        st.gesture_lengths = np.vstack([st.gesture_lengths, np.asarray(lengths)[None]])

    def on_imitation(self, msg: ImitationState) -> Outputs:
        """Count the imitator's frames of the gesture being shown (with a demonstrator seen, and without)."""
        st = self.state
        st.vpt = msg.vpt
        if st.gesture is not None and msg.sequence in (None, st.gesture.sequence):
            seen, missing = st.gesture_frames
            st.gesture_frames = [seen + (msg.missing is None), missing + (msg.missing is not None)]
        return None

    def _start_gesture(self, cue: GestureCue | None) -> None:
        st = self.state
        st.gesture, st.gesture_frames = cue, [0, 0]
        st.gesture_t, st.gesture_arms, st.gesture_lengths = np.zeros(0), np.zeros((0, 4, 3)), np.zeros((0, 2))

    def on_gesture(self, msg: GestureCue) -> Outputs:
        """The caregiver's cue: a ``start`` begins keeping the arms, its ``end`` scores them (and the ``last``
        one reports the gestures since the previous report)."""
        st = self.state
        if msg.event == GestureEvent.START:
            if st.gesture is not None:
                log.warning("evaluator: gesture %d started before gesture %d ended: that one is not scored",
                            msg.sequence, st.gesture.sequence)
            self._start_gesture(msg)
            return None
        if msg.event != GestureEvent.END:
            return None
        out: list[tuple[str, Message]] = []
        if st.gesture is None or st.gesture.sequence != msg.sequence:
            log.warning("evaluator: end of gesture %d without its start: not scored", msg.sequence)
        else:
            score = self._score(st.gesture, msg)
            if score is not None:
                st.imitation_scores = [*st.imitation_scores, score]
                out.append((IMITATION_SCORE_KEY, score))
        self._start_gesture(None)
        if msg.last:
            out.append(self._imitation_report())
            st.imitation_scores = []
        return out or None

    def _score(self, start: GestureCue, end: GestureCue) -> ImitationScore | None:
        """The gesture's :class:`ImitationScore` from the kept arms, None with fewer than 2 samples."""
        st = self.state
        if st.gesture_t.size < 2:
            log.warning("evaluator: gesture %d has %d arm samples from the truth: not scored", start.sequence,
                        st.gesture_t.size)
            return None
        # The lengths are rigid; the median only guards against a glitched pose.
        L_robot, L_demo = np.median(st.gesture_lengths, axis=0)
        A = st.gesture_arms
        demo = imitation_score.normalise(A[:, 2:], float(L_demo), float(L_robot))
        fit = imitation_score.score_gesture(st.gesture_t, A[:, 0], A[:, 1], demo[:, 0], demo[:, 1],
                                            max_lag_s=self.config.imitation_max_lag_s)
        overlay = imitation_score.overlay_samples(st.gesture_t, A[:, 0], A[:, 1], demo[:, 0], demo[:, 1], fit.lag_s)
        vpt = st.vpt or VptKind.THREE_D
        azimuth = next((c.azimuth_deg for c in (start, end) if c.azimuth_deg is not None),
                       GestureRequest.model_fields["azimuth_deg"].default)
        return ImitationScore(
            sequence=start.sequence, gesture=start.gesture or end.gesture or f"#{start.sequence}",
            azimuth_deg=float(azimuth), vpt=vpt, hand_rms_cm=100.0 * fit.hand_rms, elbow_rms_cm=100.0 * fit.elbow_rms,
            hand_rms_2d_cm=100.0 * fit.hand_rms_2d, elbow_rms_2d_cm=100.0 * fit.elbow_rms_2d,
            im=fit.im_2d if vpt == VptKind.TWO_D else fit.im_3d, lag_s=fit.lag_s, frames=st.gesture_frames[0],
            missing=st.gesture_frames[1], overlay=NDArray.from_numpy(overlay))

    def _imitation_report(self) -> tuple[str, Message]:
        """Fig. 4.9 (3D VPT, full-arm SMM) or Fig. 4.10 (2D VPT, free-elbow SMM): the gestures' scores."""
        st = self.state
        vpt = st.imitation_scores[-1].vpt if st.imitation_scores else (st.vpt or VptKind.THREE_D)
        name, im = ("fig-4.10", "im_2d") if vpt == VptKind.TWO_D else ("fig-4.9", "im_3d")
        gestures = [{"sequence": s.sequence, "name": s.gesture, "azimuth_deg": s.azimuth_deg, im: s.im,
                     "hand_rms_cm": s.hand_rms_cm, "elbow_rms_cm": s.elbow_rms_cm,
                     "hand_rms_2d_cm": s.hand_rms_2d_cm, "elbow_rms_2d_cm": s.elbow_rms_2d_cm, "lag_s": s.lag_s,
                     "frames": s.frames, "missing": s.missing,
                     "overlay": None if s.overlay is None else np.round(s.overlay.to_numpy(), 4).tolist()}
                    for s in st.imitation_scores]
        data = {"gestures": gestures, "vpt": str(vpt)}
        return (report_key(name), ExperimentReport(name=name, data_json=json.dumps(data)))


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
