"""The reach evaluator by direct calls and over the in-memory bus: hand-made poses and trials.

Lockstep: ``on_clock(k, frame)`` keeps tick ``k``'s hand position (``truth/poses``); trials are events, evaluated
at once when both their ticks' positions are kept, else when those arrive (the waiting list).
"""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest

from actors.evaluator import EvaluatorConfig, EvaluatorFrame, EvaluatorState, ReachEvaluator
from runtime import checkpoint
from schemas.base import Message, NDArray
from schemas.learning import TRIAL_KEY, ExperimentReport, ReachTrial
from schemas.metrics import Metric
from schemas.truth import POSES_KEY, Poses
from tests.actors.lockstep_rig import BusRig, stamped

NAMES = ["torso", "hand_marker", "head"]


def poses(tick: int, hand: tuple[float, float, float], names: list[str] = NAMES) -> Message:
    pos = np.zeros((len(names), 3))
    pos[0] = (9.0, 9.0, 9.0)  # other links far away: the evaluator must pick the hand marker
    if "hand_marker" in names:
        pos[names.index("hand_marker")] = hand
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (len(names), 1))
    return stamped(Poses(tick=tick, names=names, position=NDArray.from_numpy(pos),
                         quaternion=NDArray.from_numpy(quat)), tick, tick + 1, "body")


def trial(i: int, t0: int, t1: int, in_view: bool = True, err: float | None = 0.01,
          sent: int | None = None) -> ReachTrial:
    """Trial ``i``: target recorded at tick t0, reached at tick t1; the reacher publishes it in tick ``sent``
    (default t1)."""
    return stamped(ReachTrial(trial=i, tick_target=t0, tick_reached=t1, target_gaze=(0.5, -0.9, 0.06),
                              joints=["arm_1", "arm_2", "arm_3", "arm_4"], predicted=[0.0] * 4, in_left=in_view,
                              in_right=True, in_fovea=err is not None and err < 0.05, image_error_rad=err),
                   t1 if sent is None else sent, i + 1, "reacher")


def clock(ev: ReachEvaluator, k: int, hand=None, names: list[str] = NAMES):
    """on_clock(k) with tick k's poses (None: the poses did not come)."""
    frame = EvaluatorFrame(tick=k, poses=poses(k, hand, names) if hand is not None else None,
                           missing=() if hand is not None else ("poses",))
    return ev.on_clock(k, frame)


def metrics(out) -> dict[str, float]:
    return {m.name: m.value for _, m in out or () if isinstance(m, Metric)}


def report(out) -> dict:
    (rep,) = [m for _, m in out if isinstance(m, ExperimentReport)]
    assert rep.name == "reach"
    return json.loads(rep.data_json)


# Hand-made reaches: (target position, reached position) -> distances 0.03, 0.05, 0.10, 0.079, 0.2 m.
CASES = [((0.3, 0.1, 0.9), (0.33, 0.1, 0.9)),
         ((0.3, 0.1, 0.9), (0.3, 0.14, 0.93)),
         ((0.2, -0.1, 0.8), (0.2, -0.1, 0.7)),
         ((0.25, 0.0, 0.85), (0.25, 0.079, 0.85)),
         ((0.4, 0.2, 1.0), (0.4, 0.2, 0.8))]
DIST = [0.03, 0.05, 0.10, 0.079, 0.2]


def feed_cases(ev: ReachEvaluator) -> list:
    outs = []
    for i, (p0, p1) in enumerate(CASES):
        assert clock(ev, 10 * i, p0) == []
        assert clock(ev, 10 * i + 5, p1) == []
        outs.append(ev.on_trial(trial(i, 10 * i, 10 * i + 5, in_view=i != 2)))
    return outs


def test_distance_and_within_8cm():
    ev = ReachEvaluator()
    outs = feed_cases(ev)
    for n, out in enumerate(outs, start=1):
        m = metrics(out)
        within = np.mean([d <= 0.08 for d in DIST[:n]])
        assert m["reach_trials"] == n
        assert m["reach_within_8cm"] == pytest.approx(within)
        assert m["reach_distance_median"] == pytest.approx(np.median(DIST[:n]))
        rep = report(out)
        assert rep["trials"] == n and rep["distance_m"] == pytest.approx(DIST[:n])
    final = metrics(outs[-1])
    assert final["reach_within_8cm"] == pytest.approx(3 / 5)  # 0.03, 0.05, 0.079 within; 0.10, 0.2 not
    rep = report(outs[-1])
    assert rep["within_fraction"] == pytest.approx(0.6) and rep["within_m"] == 0.08
    assert rep["in_view_fraction"] == pytest.approx(4 / 5)
    assert rep["in_fovea_fraction"] == pytest.approx(1.0)
    assert rep["per_trial"][0]["target_m"] == pytest.approx(list(CASES[0][0]))
    assert rep["per_trial"][0]["reached_m"] == pytest.approx(list(CASES[0][1]))
    assert {"trials", "in_view_fraction", "in_fovea_fraction", "distance_m"} <= set(rep)
    assert ev.state.waiting == []


def test_within_bound_is_configurable():
    ev = ReachEvaluator(EvaluatorConfig(within_m=0.06))
    m = metrics(feed_cases(ev)[-1])
    assert m["reach_within_8cm"] == pytest.approx(2 / 5)


def test_a_trial_waits_for_its_ticks_poses():
    ev = ReachEvaluator()
    assert clock(ev, 3, (0.3, 0.1, 0.9)) == []
    assert ev.on_trial(trial(0, 3, 8)) is None  # reached tick 8 not in yet: it waits
    assert ev.on_trial(trial(1, 3, 9)) is None
    assert len(ev.state.waiting) == 2 and ev.trials == []
    for k in range(4, 8):
        assert clock(ev, k, (0.0, 0.0, 0.0)) == []
    out = clock(ev, 8, (0.3, 0.1, 0.95))
    assert metrics(out) == {"reach_trials": 1, "reach_within_8cm": 1.0, "reach_distance_median": pytest.approx(0.05)}
    assert [t.trial for t in ev.state.waiting] == [1]
    # A tick whose poses did not come keeps nothing; the trial goes on waiting for them.
    assert clock(ev, 9) == [] and len(ev.state.waiting) == 1
    assert 9 not in ev.state.ticks


def test_trials_evaluated_in_one_tick_give_one_message_per_key():
    ev = ReachEvaluator()
    clock(ev, 0, (0.3, 0.1, 0.9))
    ev.on_trial(trial(0, 0, 2))
    ev.on_trial(trial(1, 0, 2))
    clock(ev, 1, (0.0, 0.0, 0.0))
    out = clock(ev, 2, (0.3, 0.1, 1.0))
    keys = [key for key, _ in out]
    assert len(keys) == len(set(keys)) == 4  # the three metrics and the report: the newest figures only
    assert metrics(out)["reach_trials"] == 2 and report(out)["trials"] == 2
    assert ev.state.waiting == [] and [t["trial"] for t in ev.trials] == [0, 1]


def test_missing_hand_positions_warn_and_give_no_metric(caplog):
    ev = ReachEvaluator(EvaluatorConfig(keep_ticks=10))
    clock(ev, 3, (0.3, 0.1, 0.9))
    clock(ev, 4, (0.3, 0.1, 0.9), names=["torso", "head"])  # no hand marker: nothing kept
    assert list(ev.state.ticks) == [3]
    with caplog.at_level(logging.WARNING, logger="actors.evaluator"):
        assert ev.on_trial(trial(0, 1, 2)) is None  # both ticks before the oldest kept position: never
        assert ev.state.waiting == []
        assert ev.on_trial(trial(1, 3, 4)) is None  # no hand marker at tick 4: it waits...
        assert ev.on_trial(trial(2, 1, 3)) is None  # target tick 1 was never kept: it waits...
        for k in range(5, 15):
            assert clock(ev, k, (0.0, 0.0, 0.0)) == []
        # ...until its ticks have left the kept window (ticks 5..14): then it is dropped, with a warning.
        assert ev.state.waiting == []
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 3 and "no hand position for trial 0" in warnings[0]
    assert {w.split("trial ")[1].split(" ")[0] for w in warnings} == {"0", "1", "2"}
    assert ev.trials == []
    clock(ev, 15, (0.0, 0.0, 0.05))
    out = ev.on_trial(trial(3, 14, 15))
    assert metrics(out)["reach_distance_median"] == pytest.approx(0.05)


def test_keeps_only_recent_hand_positions():
    ev = ReachEvaluator(EvaluatorConfig(keep_ticks=10))
    for k in range(25):
        clock(ev, k, (0.0, 0.0, 0.01 * k))
    assert list(ev.state.ticks) == list(range(15, 25)) and ev.state.hand.shape == (10, 3)
    np.testing.assert_allclose(ev.state.hand[:, 2], 0.01 * np.arange(15, 25))
    assert ev.on_trial(trial(0, 14, 20)) is None
    assert metrics(ev.on_trial(trial(1, 15, 20)))["reach_distance_median"] == pytest.approx(0.05)


def roundtrip(state: EvaluatorState) -> EvaluatorState:
    return EvaluatorState.from_tree(checkpoint.unpack(checkpoint.pack({"state": state.tree()}))["state"])


def test_state_round_trip():
    ev = ReachEvaluator()
    feed_cases(ev)
    clock(ev, 100, (0.1, 0.1, 0.1))
    ev.on_trial(trial(5, 100, 101))  # waiting: its state travels too
    again = ReachEvaluator()
    again.state = roundtrip(ev.state)
    np.testing.assert_array_equal(again.state.ticks, ev.state.ticks)
    np.testing.assert_array_equal(again.state.hand, ev.state.hand)
    assert again.state.ticks.dtype == ev.state.ticks.dtype
    assert again.trials == ev.trials and again.state.waiting == ev.state.waiting
    a, b = clock(ev, 101, (0.1, 0.1, 0.2)), clock(again, 101, (0.1, 0.1, 0.2))
    assert metrics(a) == metrics(b) and metrics(b)["reach_trials"] == 6
    assert report(a) == report(b)
    # An empty evaluator round-trips too.
    empty = ReachEvaluator()
    empty.state = roundtrip(ReachEvaluator().state)
    assert empty.state.ticks.size == 0 and empty.trials == [] and empty.state.waiting == []


# ------------------------------------------------------------------------------------------ over the bus


def got(rig: BusRig, since: int = 0) -> dict[str, Message]:
    return {k: m for k, m in rig.outputs(since) if k.startswith(("metrics/evaluator/", "experiment/report/"))}


def test_over_the_bus():
    rig = BusRig(ReachEvaluator(), participant=False)  # it watches; the clock does not wait for it
    rig.tick(0, [(POSES_KEY, poses(0, (0.3, 0.1, 0.9)))])
    # The reacher's trial of tick 5 comes before the evaluator has run tick 5: the host holds it until just before
    # its tick 6 (lockstep: the events of tick t are handled then, whenever they arrive).
    rig.publish(TRIAL_KEY, trial(0, 0, 5))
    rig.host.drain()
    assert got(rig) == {} and len(rig.host._deferred) == 1 and not rig.actor.state.trials
    for k in range(1, 6):
        rig.tick(k, [(POSES_KEY, poses(k, (0.3, 0.1, 0.9 + 0.012 * k)))])
    assert got(rig) == {} and len(rig.host._deferred) == 1
    rig.tick(6, [(POSES_KEY, poses(6, (0.3, 0.1, 0.9)))])
    h = rig.host
    assert h.counters["handler_errors"] == 0 and h.counters["rejected"] == 0 and h.last_tick == 6
    assert not h._deferred
    out = got(rig)
    assert out["metrics/evaluator/reach_within_8cm"].value == 1.0
    assert out["metrics/evaluator/reach_distance_median"].value == pytest.approx(0.06)
    assert out["metrics/evaluator/reach_distance_median"].unit == "m"
    assert "experiment/report/reach" in out
    assert all(m.header.tick == 6 for m in out.values())  # the held trial's outputs, before tick 6's: events
    assert not any(k.startswith("clock/ack/") for k, _ in rig.outputs())  # not a participant: no acks
    # A trial whose poses are in is evaluated once the evaluator has run the tick it was sent in, before the next
    # (event outputs, stamped with that one).
    mark = rig.mark()
    rig.publish(TRIAL_KEY, trial(1, 1, 4, sent=6))
    rig.host.drain()
    assert got(rig, mark) == {}
    rig.tick(7, [(POSES_KEY, poses(7, (0.3, 0.1, 0.9)))])
    out = got(rig, mark)
    n = out["metrics/evaluator/reach_trials"]
    assert n.value == 2 and n.header.tick == 7


def test_restarted_from_its_checkpoint_it_continues_like_an_undisturbed_one(tmp_path):
    path = tmp_path / "evaluator.npz"
    ref, a = BusRig(ReachEvaluator(), participant=False), BusRig(ReachEvaluator(), path, participant=False)
    for rig in (ref, a):
        for k in range(4):
            rig.tick(k, [(POSES_KEY, poses(k, (0.3, 0.1, 0.9 + 0.01 * k)))])
        rig.publish(TRIAL_KEY, trial(0, 1, 6))  # of tick 6: held until the evaluator has run tick 6
        rig.host.drain()
    assert len(a.host._deferred) == 1
    b = BusRig(ReachEvaluator(), path, participant=False)  # killed between ticks 3 and 4
    # the held trial came through the checkpoint
    assert b.host.last_tick == 3 and len(b.host._deferred) == 1 and list(b.actor.state.ticks) == [0, 1, 2, 3]
    mark = ref.mark()
    for rig in (ref, b):
        for k in range(4, 8):
            rig.tick(k, [(POSES_KEY, poses(k, (0.3, 0.1, 0.9 + 0.01 * k)))])
    after_ref, after_b = got(ref, mark), got(b)
    assert after_b["metrics/evaluator/reach_distance_median"].value == pytest.approx(0.05)
    assert {k: m.model_dump(exclude={"header": {"seq"}}) for k, m in after_b.items()} == \
        {k: m.model_dump(exclude={"header": {"seq"}}) for k, m in after_ref.items()}


def test_killed_mid_tick_after_an_event_it_reruns_the_tick_with_its_inputs(tmp_path):
    path = tmp_path / "evaluator.npz"
    a = BusRig(ReachEvaluator(), path, participant=False)
    for k in range(5):
        a.tick(k, [(POSES_KEY, poses(k, (0.3, 0.1, 0.9)))])
    a.publish(POSES_KEY, poses(5, (0.3, 0.1, 0.95)))  # tick 5's poses arrive...
    a.publish(TRIAL_KEY, trial(0, 0, 5))  # ...then a trial of tick 5 (held for it, and checkpointed)...
    a.host.drain()
    assert a.host.last_tick == 4  # ...and it is killed before the clock's Tick(5)
    b = BusRig(ReachEvaluator(), path, participant=False)
    assert len(b.host._deferred) == 1  # the trial came through the checkpoint
    # The restarted clock replays tick 5: the same poses (same header), then Tick(5, replay).
    b.tick(5, [(POSES_KEY, poses(5, (0.3, 0.1, 0.95)))], replay=True)
    b.tick(6, [(POSES_KEY, poses(6, (0.3, 0.1, 0.9)))])
    assert b.host.last_tick == 6
    assert got(b)["metrics/evaluator/reach_distance_median"].value == pytest.approx(0.05)


def test_a_complete_near_space_map_is_compared_with_the_true_centres_in_the_head_base() -> None:
    from schemas.truth import Poses
    from schemas.world import NEAR_SPACE_EVAL_KEY, NearSpaceMap, NearSpaceObject
    from skills.rotations import quat_about

    ev = ReachEvaluator()
    q_base = quat_about([0.0, 1.0, 0.0], 0.3)  # a turned head base: the comparison is in its frame
    names = ["head_base", "small_sphere", "box"]
    pos = np.array([[0.0, 0.0, 1.32], [0.4, -0.2, 0.77], [0.45, -0.1, 0.79]])
    quat = np.array([q_base, [1.0, 0, 0, 0], [1.0, 0, 0, 0]])
    from actors.evaluator import EvaluatorFrame
    from schemas.base import NDArray

    ev.on_clock(5, EvaluatorFrame(tick=5, poses=Poses(tick=5, names=names, position=NDArray.from_numpy(pos),
                                                      quaternion=NDArray.from_numpy(quat))))
    from skills.rotations import quat_to_matrix

    R = quat_to_matrix(q_base)
    true_red = R.T @ (pos[1] - pos[0])
    obj = NearSpaceObject(id="red", colour="red", pan=0.0, tilt=0.0, vergence=0.1, distance_m=0.5,
                          head_xyz=tuple(true_red + [0.01, 0.0, 0.0]), last_seen_tick=5, within_reach=True)
    assert ev.on_near_space(NearSpaceMap(tick=6, objects=[obj], complete=False)) is None  # not complete: wait
    out = ev.on_near_space(NearSpaceMap(tick=6, objects=[obj], complete=True))
    (evaluation,) = [m for k, m in out if k == NEAR_SPACE_EVAL_KEY]
    assert evaluation.objects[0].object == "small_sphere"
    assert evaluation.objects[0].error_m == pytest.approx(0.01)
    assert evaluation.missing == ["box"]


def test_the_open_loop_error_of_an_object_reach_is_how_far_the_servo_moved_the_hand() -> None:
    from schemas.grasp import ReachToObject

    ev = ReachEvaluator()
    for tick, x in ((10, 0.40), (20, 0.43)):
        pos, quat = np.array([[x, -0.2, 0.85]]), np.array([[1.0, 0, 0, 0]])
        poses = Poses(tick=tick, names=["hand_marker"], position=NDArray.from_numpy(pos),
                      quaternion=NDArray.from_numpy(quat))
        ev.on_clock(tick, EvaluatorFrame(tick=tick, poses=poses))
    reach = ReachToObject(trial=0, object="red", tick_open_loop=10, tick_servoed=20, open_loop_error_px=9.0,
                          servo_iterations=5, outcome="converged", error_px=[9.0, 2.0], regions=1)
    out, (key, rep) = ev.on_object_reach(reach)
    assert out[0] == "metrics/evaluator/open_loop_error_cm" and out[1].value == pytest.approx(3.0)
    assert key == "experiment/report/fig-3.2"
    data = json.loads(rep.data_json)
    assert data["open_loop_error_cm"] == [pytest.approx(3.0)] and data["servo_iterations"] == [5]
    assert data["per_trial"][0]["object"] == "small_sphere" and data["grasp_success"] is None
    late = reach.model_copy(update={"tick_servoed": 30, "trial": 1})
    assert ev.on_object_reach(late) is None and ev.state.object_reaches == [late]  # waits for tick 30's poses
    ((_, rep),) = ev.on_object_reach(reach.model_copy(update={"outcome": "unreachable", "trial": 2}))
    data = json.loads(rep.data_json)
    assert data["trials"] == 2 and data["converged"] == 1 and data["per_trial"][1]["open_loop_error_cm"] is None


def _object_poses(ev: ReachEvaluator, heights: list[float], t0: int = 100, name: str = "small_sphere") -> None:
    for k, z in enumerate(heights):
        tick = t0 + k
        pos, quat = np.array([[0.4, -0.2, 0.9], [0.35, -0.1, z]]), np.tile([1.0, 0, 0, 0], (2, 1))
        poses = Poses(tick=tick, names=["hand_marker", name], position=NDArray.from_numpy(pos),
                      quaternion=NDArray.from_numpy(quat))
        ev.on_clock(tick, EvaluatorFrame(tick=tick, poses=poses))


def _grasp(success: bool, t0: int = 100, t1: int = 150, grasp: str = "precision", obj: str = "red"):
    from schemas.grasp import GraspTrial

    return GraspTrial(trial=0, object=obj, grasp=grasp, success=success, touch_fraction=1.0, rise_px=(20.0, 20.0),
                      tick_closed=t0, tick_end=t1)


def test_a_grasp_is_confirmed_when_the_object_rose_5_cm_and_stayed_up_1_s() -> None:
    from schemas.grasp import GraspEvaluation

    ev = ReachEvaluator()
    rise = [0.77 + 0.004 * k for k in range(15)]  # 6 cm in 15 ticks, then held 36 ticks (1.2 s)
    _object_poses(ev, rise + [rise[-1]] * 36)
    out = ev.on_grasp(_grasp(True))
    (g,) = [m for _, m in out if isinstance(m, GraspEvaluation)]
    assert g.confirmed and g.sensed and g.object == "small_sphere"
    assert g.lift_m == pytest.approx(0.056) and g.held_s > 1.0
    assert metrics(out)["grasp_success"] == 1.0 and metrics(out)["grasp_agreement"] == 1.0


def test_a_dropped_object_or_a_short_hold_is_not_confirmed_and_disagrees_with_a_sensed_success() -> None:
    from schemas.grasp import GraspEvaluation

    ev = ReachEvaluator()
    rise = [0.77 + 0.004 * k for k in range(15)]
    _object_poses(ev, rise + [rise[-1]] * 20 + [0.77] * 16)  # lifted 0.7 s, then dropped
    out = ev.on_grasp(_grasp(True))
    (g,) = [m for _, m in out if isinstance(m, GraspEvaluation)]
    assert not g.confirmed and g.lift_m == pytest.approx(0.0)
    assert metrics(out)["grasp_success"] == 0.0 and metrics(out)["grasp_agreement"] == 0.0
    ev2 = ReachEvaluator()
    _object_poses(ev2, rise + [rise[-1]] * 20)  # still up at the end, but only 0.67 s
    (g2,) = [m for _, m in ev2.on_grasp(_grasp(True, t1=134)) if isinstance(m, GraspEvaluation)]
    assert not g2.confirmed and 0.5 < g2.held_s < 1.0


def test_grasp_success_counts_only_the_afforded_grasps_and_a_trial_waits_for_its_poses() -> None:
    ev = ReachEvaluator()
    _object_poses(ev, [0.77] * 60)
    out = ev.on_grasp(_grasp(False, grasp="power"))  # power on the small sphere: expected to fail
    assert "grasp_success" not in metrics(out) and metrics(out)["grasp_agreement"] == 1.0
    late = _grasp(False, t1=200).model_copy(update={"trial": 1})
    assert ev.on_grasp(late) is None and ev.state.grasp_waiting == [late]
    out = None
    for k in range(160, 201):
        out = ev.on_clock(k, EvaluatorFrame(tick=k, poses=Poses(
            tick=k, names=["hand_marker", "small_sphere"], position=NDArray.from_numpy(np.array([[0.4, -.2, .9],
                                                                                                 [.35, -.1, .77]])),
            quaternion=NDArray.from_numpy(np.tile([1.0, 0, 0, 0], (2, 1))))))
        if metrics(out).get("grasp_trials") == 2:
            break
    assert metrics(out)["grasp_success"] == 0.0 and ev.state.grasp_waiting == []


def test_a_trial_tried_again_is_scored_by_its_last_attempt_and_keeps_its_first_reach() -> None:
    """Attempt 0 of trial 0 leaves the ball on the table, attempt 1 lifts it: the trial counts as a success
    (``grasp_success``), its first attempt as a failure (``first_try_success``); the report keeps the first
    attempt's reach."""
    from schemas.grasp import ReachToObject

    ev = ReachEvaluator()
    for tick, x in ((10, 0.40), (20, 0.43), (30, 0.43), (40, 0.47)):
        pos, quat = np.array([[x, -0.2, 0.85]]), np.array([[1.0, 0, 0, 0]])
        ev.on_clock(tick, EvaluatorFrame(tick=tick, poses=Poses(tick=tick, names=["hand_marker"],
                                                                position=NDArray.from_numpy(pos),
                                                                quaternion=NDArray.from_numpy(quat))))
    reach = ReachToObject(trial=0, object="red", tick_open_loop=10, tick_servoed=20, open_loop_error_px=9.0,
                          servo_iterations=5, outcome="converged", error_px=[9.0, 2.0], regions=1)
    ev.on_object_reach(reach)
    again = reach.model_copy(update={"attempt": 1, "tick_open_loop": 30, "tick_servoed": 40, "servo_iterations": 7})
    assert ev.on_object_reach(again) is None
    rise = [0.77 + 0.004 * k for k in range(15)]
    _object_poses(ev, [0.77] * 51 + rise + [rise[-1]] * 36)
    out = ev.on_grasp(_grasp(False, t0=100, t1=150))
    assert metrics(out)["grasp_success"] == 0.0
    out = ev.on_grasp(_grasp(True, t0=151, t1=201).model_copy(update={"attempt": 1}))
    assert metrics(out)["grasp_success"] == 1.0 and metrics(out)["grasp_trials"] == 1
    (rep,) = [m for _, m in out if isinstance(m, ExperimentReport)]
    data = json.loads(rep.data_json)
    assert rep.name == "fig-3.2" and data["grasp_success"] == 1.0 and data["first_try_success"] == 0.0
    (t,) = data["per_trial"]
    assert t["attempts"] == 2 and t["first_confirmed"] is False and t["confirmed"] is True
    assert data["servo_iterations"] == [5] and data["open_loop_error_cm"] == [pytest.approx(3.0)]


def test_the_affordances_report_names_the_scene_objects_and_compares_with_the_thesis() -> None:
    from schemas.grasp import Affordances, GraspCount, GraspEvaluation, ObjectAffordance

    ev = ReachEvaluator()
    ev.state.grasps = [GraspEvaluation(trial=0, object="small_sphere", grasp="precision", sensed=True, lift_m=0.07,
                                       held_s=1.0, confirmed=True)]

    def aff(obj: str, ok: tuple[int, int], afforded: list[str]) -> ObjectAffordance:
        n = 10
        total = max(1, sum(ok))
        return ObjectAffordance(object=obj, p_grasp={"precision": ok[0] / total, "power": ok[1] / total},
                                counts={"precision": GraspCount(tries=n, successes=ok[0]),
                                        "power": GraspCount(tries=n, successes=ok[1])}, afforded=afforded)
    table = Affordances(trials=60, objects=[aff("red", (9, 0), ["precision"]), aff("yellow", (0, 10), ["power"]),
                                            aff("blue", (10, 9), ["precision", "power"])])
    ((key, rep),) = ev.on_affordances(table)
    data = json.loads(rep.data_json)
    assert key == "experiment/report/affordances" and data["matches_thesis"]
    assert data["p_grasp_given_object"]["small_sphere"] == {"precision": 1.0, "power": 0.0}
    assert data["tries"]["box"] == {"precision": 10, "power": 10}
    assert data["confirmed"]["small_sphere"]["precision"] == 1
    wrong = table.model_copy(update={"objects": [aff("red", (9, 9), ["precision", "power"])]})
    assert not json.loads(ev.on_affordances(wrong)[0][1].data_json)["matches_thesis"]
