"""The evaluator's action-level imitation score (4.3.2, issue 12): hand-made truth poses of both arms, the
caregiver's cues and the imitator's frames in; one ImitationScore per gesture and, after the last, the report.

The arms: straight, swinging in the sagittal plane of their own body frames, the robot's 0.2 s behind the
demonstrator's. The demonstrator's arm (0.31 + 0.28 m) scaled to the robot's (0.2811 + 0.2612 m) puts the hands
together and the elbows a constant 0.31 * L_robot / 0.59 - 0.2811 apart, along the arm.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from actors.evaluator import EvaluatorFrame, EvaluatorState, ReachEvaluator
from runtime import checkpoint
from schemas.base import Message, NDArray
from schemas.imitation import (
    GESTURE_CUE_KEY,
    IMITATION_KEY,
    IMITATION_SCORE_KEY,
    GestureCue,
    GestureEvent,
    ImitationPhase,
    ImitationScore,
    ImitationState,
    VptKind,
)
from schemas.learning import ExperimentReport
from schemas.truth import POSES_KEY, Poses
from skills.rotations import quat_about
from tests.actors.lockstep_rig import BusRig, stamped

DT = 1.0 / 30.0
LAG_TICKS = 6  # 0.2 s
ROBOT_LINKS = (0.2811, 0.2612)
DEMO_LINKS = (0.31, 0.28)
L_ROBOT, L_DEMO = sum(ROBOT_LINKS), sum(DEMO_LINKS)
ELBOW_CM = 100.0 * abs(DEMO_LINKS[0] * L_ROBOT / L_DEMO - ROBOT_LINKS[0])
ARM_BASE = np.array([0.0, -0.296, 1.05])
DEMO_YAW_DEG = 150.0  # across the table, turned a little: the score is in its own body frame


def swing(tick: int) -> np.ndarray:
    """The arm's unit direction in its body frame at ``tick``: hanging, raised forward and back."""
    a = 0.8 * np.sin(2 * np.pi * 0.5 * tick * DT) ** 2
    return np.array([np.sin(a), 0.1 * np.sin(a), -np.cos(a)]) / np.sqrt(1 + (0.1 * np.sin(a)) ** 2)


def poses(tick: int, with_demo: bool = True, stamp: bool = False) -> Message:
    """Tick ``tick``'s truth: the robot's arm, 0.2 s behind, and the demonstrator's (``with_demo``)."""
    u_r = swing(max(tick - LAG_TICKS, 0))
    elbow = ARM_BASE + ROBOT_LINKS[0] * u_r  # the robot's body frame: the world's axes at arm_base
    names = ["torso", "arm_base", "arm_4", "palm", "hand_marker"]
    pos = [np.zeros(3), ARM_BASE, elbow, elbow + ROBOT_LINKS[1] * u_r, np.full(3, 9.0)]
    quat = [np.array([1.0, 0, 0, 0])] * 5
    if with_demo:
        q = quat_about([0.0, 0.0, 1.0], np.radians(DEMO_YAW_DEG))
        a = np.radians(DEMO_YAW_DEG)
        R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        rs = np.array([1.6, 0.2, 1.12])
        u = R @ swing(tick)
        d_elbow = rs + DEMO_LINKS[0] * u
        names += ["demo_torso", "demo_r_shoulder_a", "demo_l_shoulder_a", "demo_r_forearm", "demo_r_palm"]
        pos += [rs + R @ [0.0, 0.2, -0.5], rs, rs + R @ [0.0, 0.4, 0.0], d_elbow, d_elbow + DEMO_LINKS[1] * u]
        quat += [q, q, q, q, np.array([0.0, 1.0, 0, 0])]  # the palm's orientation plays no part
    msg = Poses(tick=tick, names=names, position=NDArray.from_numpy(np.array(pos)),
                quaternion=NDArray.from_numpy(np.array(quat)))
    return stamped(msg, tick, tick + 1, "body") if stamp else msg


def cue(seq: int, event: GestureEvent, last: bool = False, name: str = "wave", az: float = 180.0) -> GestureCue:
    return GestureCue(sequence=seq, event=event, gesture=name if event != GestureEvent.AWAY else None,
                      azimuth_deg=az if event != GestureEvent.AWAY else None, last=last)


def state(tick: int, seq: int | None, missing: str | None = None, vpt: VptKind = VptKind.THREE_D) -> ImitationState:
    return ImitationState(tick=tick, phase=ImitationPhase.IMITATING, vpt=vpt, sequence=seq, missing=missing)


def show(ev: ReachEvaluator, seq: int, ticks: range, last: bool = False, vpt: VptKind = VptKind.THREE_D,
         missing_every: int = 10, name: str = "wave") -> list:
    """Gesture ``seq`` over ``ticks`` by direct calls; returns the END's outputs."""
    assert ev.on_gesture(cue(seq, GestureEvent.START, name=name)) is None
    for k in ticks:
        assert ev.on_clock(k, EvaluatorFrame(tick=k, poses=poses(k))) == []
        ev.on_imitation(state(k, seq, "no hand" if k % missing_every == 0 else None, vpt))
    return ev.on_gesture(cue(seq, GestureEvent.END, last=last, name=name)) or []


def scores(out) -> list[ImitationScore]:
    return [m for k, m in out if k == IMITATION_SCORE_KEY]


def reports(out) -> dict[str, dict]:
    return {m.name: json.loads(m.data_json) for _, m in out if isinstance(m, ExperimentReport)}


def check_score(s: ImitationScore, seq: int, frames: int, missing: int) -> None:
    assert s.sequence == seq and s.gesture == "wave" and s.azimuth_deg == 180.0
    assert s.lag_s == pytest.approx(LAG_TICKS * DT, abs=DT)
    assert s.hand_rms_cm == pytest.approx(0.0, abs=0.05)  # the normalised hands coincide
    assert s.elbow_rms_cm == pytest.approx(ELBOW_CM, abs=0.05)
    assert s.hand_rms_2d_cm <= s.hand_rms_cm + 1e-9 and s.elbow_rms_2d_cm <= s.elbow_rms_cm + 1e-9
    assert s.frames == frames and s.missing == missing


def test_one_score_per_gesture_and_the_fig_4_9_report_after_the_last():
    ev = ReachEvaluator()
    ev.on_gesture(cue(0, GestureEvent.AWAY))
    for k in range(5):  # the empty scene: nothing is kept
        ev.on_clock(k, EvaluatorFrame(tick=k, poses=poses(k, with_demo=False)))
        ev.on_imitation(ImitationState(tick=k, phase=ImitationPhase.BACKGROUND, vpt=VptKind.THREE_D))
    assert ev.state.gesture_t.size == 0
    out = show(ev, 0, range(10, 100))  # 90 frames, 9 of them without a hand
    (s,) = scores(out)
    check_score(s, 0, 81, 9)
    assert s.vpt == VptKind.THREE_D
    duration = (99 - 10 - LAG_TICKS) * DT  # the overlap at the lag
    assert s.im == pytest.approx(duration * ELBOW_CM / 100.0, rel=0.05)  # im_3D [m s]: hands ~0, elbows const
    assert reports(out) == {}  # not the last: no report yet
    assert ev.state.gesture is None and ev.state.gesture_t.size == 0
    for k in range(100, 110):  # between gestures: nothing is kept, nothing counted
        ev.on_clock(k, EvaluatorFrame(tick=k, poses=poses(k)))
        ev.on_imitation(state(k, None))
    assert ev.state.gesture_t.size == 0 and ev.state.gesture_frames == [0, 0]
    out = show(ev, 1, range(110, 200), last=True, name="wave")
    (s1,) = scores(out)
    check_score(s1, 1, 81, 9)
    rep = reports(out)["fig-4.9"]
    assert rep["vpt"] == "3d" and [g["sequence"] for g in rep["gestures"]] == [0, 1]
    g = rep["gestures"][0]
    assert {"name", "azimuth_deg", "im_3d", "hand_rms_cm", "elbow_rms_cm", "hand_rms_2d_cm", "elbow_rms_2d_cm",
            "lag_s", "frames", "missing"} <= set(g)
    assert g["name"] == "wave" and g["azimuth_deg"] == 180.0 and g["im_3d"] == pytest.approx(s.im)
    assert g["elbow_rms_cm"] == pytest.approx(ELBOW_CM, abs=0.05) and g["frames"] == 81 and g["missing"] == 9
    assert ev.state.imitation_scores == []  # reported: the next run reports its own gestures


def test_the_2d_vpt_reports_fig_4_10_with_im_2d():
    ev = ReachEvaluator()
    out = show(ev, 0, range(0, 90), last=True, vpt=VptKind.TWO_D)
    (s,) = scores(out)
    assert s.vpt == VptKind.TWO_D
    rep = reports(out)
    assert set(rep) == {"fig-4.10"} and rep["fig-4.10"]["vpt"] == "2d"
    (g,) = rep["fig-4.10"]["gestures"]
    assert "im_2d" in g and "im_3d" not in g and g["im_2d"] == pytest.approx(s.im)


def test_an_end_without_its_start_or_without_poses_scores_nothing_but_the_last_still_reports():
    ev = ReachEvaluator()
    assert ev.on_gesture(cue(3, GestureEvent.END)) is None
    ev.on_gesture(cue(4, GestureEvent.START))
    for k in range(10):  # the demonstrator is not in the truth: no samples
        ev.on_clock(k, EvaluatorFrame(tick=k, poses=poses(k, with_demo=False)))
    out = ev.on_gesture(cue(4, GestureEvent.END, last=True))
    assert scores(out) == [] and reports(out)["fig-4.9"]["gestures"] == []


def roundtrip(st: EvaluatorState) -> EvaluatorState:
    return EvaluatorState.from_tree(checkpoint.unpack(checkpoint.pack({"state": st.tree()}))["state"])


def test_the_gesture_in_progress_survives_a_checkpoint():
    ref, ev = ReachEvaluator(), ReachEvaluator()
    for e in (ref, ev):
        show(e, 0, range(0, 60))
        e.on_gesture(cue(1, GestureEvent.START))
        for k in range(60, 100):
            e.on_clock(k, EvaluatorFrame(tick=k, poses=poses(k)))
            e.on_imitation(state(k, 1))
    again = ReachEvaluator()
    again.state = roundtrip(ev.state)
    assert again.state.gesture == ev.state.gesture and again.state.vpt == VptKind.THREE_D
    np.testing.assert_array_equal(again.state.gesture_arms, ev.state.gesture_arms)
    assert again.state.gesture_arms.shape == (40, 4, 3) and again.state.imitation_scores == ev.state.imitation_scores
    for e in (ref, again):
        for k in range(100, 150):
            e.on_clock(k, EvaluatorFrame(tick=k, poses=poses(k)))
            e.on_imitation(state(k, 1))
    a, b = ref.on_gesture(cue(1, GestureEvent.END, last=True)), again.on_gesture(cue(1, GestureEvent.END, last=True))
    assert scores(a) == scores(b) and reports(a) == reports(b) and len(reports(b)["fig-4.9"]["gestures"]) == 2
    empty = ReachEvaluator()
    empty.state = roundtrip(ReachEvaluator().state)
    assert empty.state.gesture is None and empty.state.gesture_arms.shape == (0, 4, 3)


def test_over_the_bus():
    rig = BusRig(ReachEvaluator(), participant=False)
    rig.event(GESTURE_CUE_KEY, cue(0, GestureEvent.START), "teacher")
    for k in range(0, 90):
        rig.tick(k, [(POSES_KEY, poses(k, stamp=True))])
        rig.publish(IMITATION_KEY, stamped(state(k, 0, "no person" if k < 3 else None), k, k + 1, "imitator"))
    rig.tick(90, [(POSES_KEY, poses(90, stamp=True))])  # the imitator's state of tick 89 is handled before it
    mark = rig.mark()
    rig.event(GESTURE_CUE_KEY, cue(0, GestureEvent.END, last=True), "teacher")
    rig.host.drain()
    h = rig.host
    assert h.counters["handler_errors"] == 0 and h.counters["rejected"] == 0
    out = dict(rig.outputs(mark))
    s = out[IMITATION_SCORE_KEY]
    check_score(s, 0, 87, 3)
    rep = out["experiment/report/fig-4.9"]
    assert json.loads(rep.data_json)["gestures"][0]["lag_s"] == pytest.approx(s.lag_s)
