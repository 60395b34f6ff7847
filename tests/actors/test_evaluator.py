"""The reach evaluator by direct calls and over the in-memory bus: hand-made poses and trials."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest

import schemas.all  # noqa: F401 - declares every key
from actors.evaluator import EvaluatorConfig, ReachEvaluator
from runtime import checkpoint
from runtime.host import ActorHost
from runtime.memory import MemoryBus
from schemas.base import Header, NDArray
from schemas.learning import TRIAL_KEY, ExperimentReport, ReachTrial
from schemas.metrics import Metric
from schemas.truth import POSES_KEY, Poses
from schemas.wire import decode, encode

NAMES = ["torso", "hand_marker", "head"]


def poses(tick: int, hand: tuple[float, float, float], names: list[str] = NAMES) -> Poses:
    pos = np.zeros((len(names), 3))
    pos[0] = (9.0, 9.0, 9.0)  # other links far away: the evaluator must pick the hand marker
    if "hand_marker" in names:
        pos[names.index("hand_marker")] = hand
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (len(names), 1))
    return Poses(tick=tick, names=names, position=NDArray.from_numpy(pos),
                 quaternion=NDArray.from_numpy(quat))


def trial(i: int, t0: int, t1: int, in_view: bool = True, err: float | None = 0.01) -> ReachTrial:
    return ReachTrial(trial=i, tick_target=t0, tick_reached=t1, target_gaze=(0.5, -0.9, 0.06),
                      joints=["arm_1", "arm_2", "arm_3", "arm_4"], predicted=[0.0] * 4, in_left=in_view,
                      in_right=True, in_fovea=err is not None and err < 0.05, image_error_rad=err)


def metrics(out) -> dict[str, float]:
    return {m.name: m.value for _, m in out if isinstance(m, Metric)}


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
        ev.on_poses(poses(10 * i, p0))
        ev.on_poses(poses(10 * i + 5, p1))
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


def test_within_bound_is_configurable():
    ev = ReachEvaluator(EvaluatorConfig(within_m=0.06))
    m = metrics(feed_cases(ev)[-1])
    assert m["reach_within_8cm"] == pytest.approx(2 / 5)


def test_missing_ticks_warn_and_give_no_metric(caplog):
    ev = ReachEvaluator()
    ev.on_poses(poses(3, (0.3, 0.1, 0.9)))
    ev.on_poses(poses(4, (0.3, 0.1, 0.9), names=["torso", "head"]))  # no hand marker: nothing kept
    with caplog.at_level(logging.WARNING, logger="actors.evaluator"):
        assert ev.on_trial(trial(0, 3, 8)) is None  # reached tick missing
        assert ev.on_trial(trial(1, 1, 3)) is None  # target tick missing
        assert ev.on_trial(trial(2, 3, 4)) is None  # no hand marker at tick 4
    warnings = [r for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 3 and "no hand position for trial 0" in warnings[0].getMessage()
    assert ev.trials == []
    ev.on_poses(poses(8, (0.3, 0.1, 0.95)))
    out = ev.on_trial(trial(3, 3, 8))
    assert metrics(out)["reach_distance_median"] == pytest.approx(0.05)


def test_keeps_only_recent_hand_positions():
    ev = ReachEvaluator(EvaluatorConfig(keep_ticks=10))
    for k in range(25):
        ev.on_poses(poses(k, (0.0, 0.0, 0.01 * k)))
    assert sorted(ev.hand_at) == list(range(15, 25))
    assert ev.on_trial(trial(0, 14, 20)) is None
    assert metrics(ev.on_trial(trial(1, 15, 20)))["reach_distance_median"] == pytest.approx(0.05)


def test_state_round_trip():
    ev = ReachEvaluator()
    feed_cases(ev)
    ev.on_poses(poses(100, (0.1, 0.1, 0.1)))
    state = checkpoint.loads(checkpoint.dumps(ev.state_dict()))
    again = ReachEvaluator()
    again.load_state_dict(state)
    assert again.hand_at == ev.hand_at and again.trials == ev.trials
    ev.on_poses(poses(101, (0.1, 0.1, 0.2)))
    again.on_poses(poses(101, (0.1, 0.1, 0.2)))
    a, b = ev.on_trial(trial(5, 100, 101)), again.on_trial(trial(5, 100, 101))
    assert metrics(a) == metrics(b) and metrics(b)["reach_trials"] == 6
    assert report(a) == report(b)
    # An empty evaluator round-trips too.
    empty = ReachEvaluator()
    empty.load_state_dict(checkpoint.loads(checkpoint.dumps(ReachEvaluator().state_dict())))
    assert empty.hand_at == {} and empty.trials == []


def test_over_the_bus():
    bus = MemoryBus()
    t = bus.transport()
    host = ActorHost(ReachEvaluator(), bus.transport())
    host.start()
    sent = ((1, poses(0, (0.3, 0.1, 0.9)), POSES_KEY), (2, poses(5, (0.3, 0.1, 0.96)), POSES_KEY),
            (1, trial(0, 0, 5), TRIAL_KEY))
    for seq, msg, key in sent:
        t.publish(key, encode(msg.stamped(Header(seq=seq, source="body" if key == POSES_KEY else "reacher"))))
    host.drain()
    assert host.counters["handler_errors"] == 0 and host.counters["rejected"] == 0
    got = {k: decode(k, p) for k, p in bus.published if k.startswith("metrics/evaluator/")}
    assert got["metrics/evaluator/reach_within_8cm"].value == 1.0
    assert got["metrics/evaluator/reach_distance_median"].value == pytest.approx(0.06)
    assert got["metrics/evaluator/reach_distance_median"].unit == "m"
    assert any(k == "experiment/report/reach" for k, _ in bus.published)
