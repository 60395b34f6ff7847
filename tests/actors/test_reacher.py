"""The reacher with maps learned on synthetic babbling, by direct calls; no simulator, no Zenoh.

A fake world: the arm is instantly at the posture last commanded, the eyes report the gaze that fixates the
hand marker there (``sim.kinematics``, via the helpers of ``test_arm_learner``), and the hand is in view of
both eyes while it is within the field of view of the gaze they hold (or always, when they follow it).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import schemas.all  # noqa: F401 - declares every key
from actors.reacher import COMMAND_KEY, Reacher, ReacherConfig
from schemas.base import Message
from schemas.body import MotorCommand
from schemas.learning import (
    GAZE_GOAL_KEY,
    ExperimentReport,
    GazeGoal,
    LearnerProgress,
    ModelMessage,
    ReachTrial,
)
from schemas.metrics import Metric
from schemas.vision import BlobFeatures, BlobObservation
from tests.actors.test_arm_learner import ARM, features, joint_state, sense, train

HALF_FOV = math.radians(30.0)  # about the eye cameras' half field of view (vertical, 60 deg fovy)
CFG = ReacherConfig(trials=3, optimise_trials=1, settle_ticks=2)


@pytest.fixture(scope="module")
def models() -> list[ModelMessage]:
    _, out = train(budget=400, seed=0)
    return [m for _, _, m in out if isinstance(m, ModelMessage)]


def blobs(tick: int, seen: bool) -> BlobFeatures:
    green = BlobObservation(name="green", u=160.0, v=120.0, area=300.0, theta=0.0, at_border=False)
    obs = [green] if seen else []
    return BlobFeatures(tick=tick, left=obs, right=list(obs), lost=[] if seen else ["green"],
                        camera=(207.8, 207.8, 160.0, 120.0))


class World:
    def __init__(self, reacher: Reacher) -> None:
        self.r = reacher
        self.q = np.array([-0.64, -0.465, -0.2675, -1.395])  # the babbling box's centre
        self.hold: GazeGoal | None = None
        self.gaze_at: dict[int, tuple[float, float, float]] = {}
        self.out: list[tuple[int, str, Message]] = []

    def tick(self, k: int) -> None:
        g = sense(self.q)
        self.gaze_at[k] = g
        seen = self.hold is None or math.hypot(g[0] - self.hold.pan, g[1] - self.hold.tilt) < HALF_FOV
        self.sent = [joint_state(k, self.q), features(k, g if seen else None, lost=not seen), blobs(k, seen)]
        self.r.on_joints(self.sent[0])
        self.r.on_features(self.sent[1])
        self.r.on_blobs(self.sent[2])
        for key, m in self.r.on_clock(k) or ():
            self.out.append((k, key, m))
            if key == COMMAND_KEY:
                assert isinstance(m, MotorCommand) and m.names == list(ARM)
                self.q = np.array(m.values)
            elif key == GAZE_GOAL_KEY:
                self.hold = m if m.hold else None

    def of(self, cls) -> list[tuple[int, Message]]:
        return [(k, m) for k, _, m in self.out if isinstance(m, cls)]

    def metrics(self) -> dict[str, float]:
        return {m.name: m.value for _, m in self.of(Metric)}


def ready() -> LearnerProgress:
    return LearnerProgress(tick=0, samples=400, held_out=80, budget=400, phase="ready")


@pytest.fixture(scope="module")
def world(models) -> World:
    w = World(Reacher(CFG))
    for m in models:
        w.r.on_model(m)
    w.r.on_progress(ready())
    for k in range(200):
        w.tick(k)
        if w.r.step == "done":
            break
    return w


def test_waits_for_ready_and_both_maps(models):
    r = Reacher(CFG)
    w = World(r)
    for k in range(5):
        w.tick(k)
    r.on_progress(ready())
    for k in range(5, 10):
        w.tick(k)
    assert w.out == [] and r.step == "wait"
    for m in models:
        if m.map == "min_order_smm":
            r.on_model(m)
    w.tick(10)
    assert w.out == []
    for m in models:
        if m.map == "arm_head":
            r.on_model(m)
    w.tick(11)
    assert [key for _, key, _ in w.out] == [COMMAND_KEY] and r.step == "opt_target"


def test_keeps_the_newest_model_version(models):
    r = Reacher(CFG)
    smm = sorted((m for m in models if m.map == "min_order_smm"), key=lambda m: m.version)
    assert len(smm) >= 2
    r.on_model(smm[-1])
    r.on_model(smm[0])
    assert r.models["min_order_smm"].version == smm[-1].version


def test_optimisation_trials_then_reaches(world):
    assert world.r.step == "done"
    fig = [(k, m) for k, m in world.of(ExperimentReport) if m.name == "fig-2.8"]
    goals = world.of(GazeGoal)
    trials = world.of(ReachTrial)
    assert len(fig) == 1 and len(trials) == CFG.trials
    assert fig[0][0] < goals[0][0] and fig[0][0] < trials[0][0]  # optimisation first
    # Every reach: hold the target gaze, command the predicted posture, then the trial and the release.
    assert [g.hold for _, g in goals] == [True, False] * CFG.trials
    for i, (k, t) in enumerate(trials):
        (k_hold, hold), (k_release, _) = goals[2 * i], goals[2 * i + 1]
        assert k_hold < k == k_release
        assert k - k_hold == CFG.settle_ticks
        assert (hold.pan, hold.tilt, hold.vergence) == pytest.approx(t.target_gaze)
        assert t.trial == i and t.joints == list(ARM) and t.tick_reached == k - 1
        # The target gaze is what the eyes reported at tick_target (the hand was there then).
        assert t.target_gaze == pytest.approx(world.gaze_at[t.tick_target])
        assert t.tick_target < k_hold
        cmd = [m for kk, key, m in world.out if kk == k_hold and key == COMMAND_KEY]
        assert len(cmd) == 1 and cmd[0].values == pytest.approx(t.predicted)


def test_reaches_land_near_the_target(world):
    for _, t in world.of(ReachTrial):
        assert t.in_left and t.in_right
        assert t.image_error_rad is not None and t.image_error_rad < CFG.fovea_rad
        # The image error is the angle between the held gaze and where the eyes see the hand.
        g = world.gaze_at[t.tick_reached]
        err = math.hypot(g[0] - t.target_gaze[0], g[1] - t.target_gaze[1])
        assert t.image_error_rad == pytest.approx(err)
        assert t.in_fovea == (t.image_error_rad <= CFG.fovea_rad)


def test_fig_2_8_report_and_metrics(world):
    (_, rep), = [(k, m) for k, m in world.of(ExperimentReport) if m.name == "fig-2.8"]
    data = json.loads(rep.data_json)
    assert {"joint_names", "cost", "joints_rad", "cost_reduction", "joint_travel_rad",
            "final_image_error_rad"} <= set(data)
    assert data["joint_names"] == list(ARM)
    cost = data["cost"]
    assert len(cost) >= 2 and cost[-1] < cost[0]
    assert len(data["joints_rad"]) == len(cost) and all(len(q) == 4 for q in data["joints_rad"])
    assert 0 < data["cost_reduction"] <= 1
    assert data["final_image_error_rad"] is not None and data["final_image_error_rad"] < 0.1
    assert set(data["joint_travel_rad"]) == set(ARM)
    m = world.metrics()
    assert m["optimise_cost_reduction"] == pytest.approx(data["cost_reduction"])
    assert m["reach_trials"] == CFG.trials
    assert m["reach_in_view"] == 1.0
    assert 0.0 <= m["reach_in_fovea"] <= 1.0
    assert m["reach_image_error_median"] < 0.1
    assert m["done"] == 1.0
    # "done" comes last, with the reach metrics, and nothing is sent after it.
    last_k = max(k for k, _, _ in world.out)
    done = [k for k, _, mm in world.out if isinstance(mm, Metric) and mm.name == "done"]
    assert done == [last_k]
    n = len(world.out)
    for k in range(last_k + 1, last_k + 10):
        world.tick(k)
    assert len(world.out) == n


def test_no_trials_is_done_at_once(models):
    r = Reacher(ReacherConfig(trials=0, optimise_trials=0, settle_ticks=2))
    for m in models:
        r.on_model(m)
    r.on_progress(ready())
    w = World(r)
    for k in range(5):
        w.tick(k)
    assert r.step == "done" and w.out == []


def test_state_round_trip_continues_identically(models):
    from runtime import checkpoint

    r = Reacher(CFG)
    for m in models:
        r.on_model(m)
    r.on_progress(ready())
    w = World(r)
    for k in range(11):  # into the first reach: the gaze is held
        w.tick(k)
    assert r.step == "reach" and w.hold is not None and r.optimised
    state = checkpoint.loads(checkpoint.dumps(r.state_dict()))
    r2 = Reacher(ReacherConfig(trials=3, optimise_trials=1, settle_ticks=2, seed=77))  # another seed
    r2.load_state_dict(state)
    w2 = World(r2)
    w2.q, w2.hold = w.q.copy(), w.hold
    # The inputs of the last tick are not part of the state: the new one hears them too.
    r2.on_joints(w.sent[0])
    r2.on_features(w.sent[1])
    r2.on_blobs(w.sent[2])
    n = len(w.out)
    for k in range(11, 40):
        w.tick(k)
        w2.tick(k)
    assert r.step == r2.step == "done"

    def plain(out):
        return [(k, key, m.model_dump(exclude={"header"})) for k, key, m in out]

    assert len(w.out) > n and plain(w.out[n:]) == plain(w2.out)
