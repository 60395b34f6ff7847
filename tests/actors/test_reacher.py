"""The reacher with maps learned on synthetic babbling, by direct calls and over the in-memory bus; no simulator,
no Zenoh.

A fake world: the arm is at tick ``k + 1`` at the posture commanded in tick ``k``, the eyes report the gaze that
fixates the hand marker there (:func:`tests.actors.lockstep_rig.sense`), and the hand is in view of both eyes
while it is within the field of view of the gaze they hold (or always, when they follow it). Lockstep: the frame
of tick ``k`` holds the joints, features and blobs of ``k`` and the learner's progress of ``k - 1``; the maps
come as events (``on_model``).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from actors.reacher import COMMAND_KEY, Reacher, ReacherConfig, ReacherFrame, ReacherState, Step
from runtime import checkpoint
from schemas.base import Message
from schemas.body import JOINTS_KEY, MotorCommand
from schemas.learning import (
    GAZE_GOAL_KEY,
    MODEL_KEY,
    PROGRESS_KEY,
    ExperimentReport,
    GazeGoal,
    LearnerProgress,
    ModelMessage,
    ReachTrial,
    model_key,
)
from schemas.metrics import Metric
from schemas.vision import BLOBS_KEY, FEATURES_KEY, BlobFeatures, BlobObservation
from tests.actors.lockstep_rig import ARM, BusRig, features, joint_state, sense, stamped, train

HALF_FOV = math.radians(30.0)  # about the eye cameras' half field of view (vertical, 60 deg fovy)
CFG = ReacherConfig(trials=3, optimise_trials=1, settle_ticks=2)


@pytest.fixture(scope="module")
def models() -> list[ModelMessage]:
    _, out = train(budget=400, seed=0)
    return [m for _, _, m in out if isinstance(m, ModelMessage)]


def latest(models: list[ModelMessage]) -> list[ModelMessage]:
    by_map: dict[str, ModelMessage] = {}
    for m in models:
        if m.map not in by_map or m.version > by_map[m.map].version:
            by_map[m.map] = m
    return list(by_map.values())


def blobs(tick: int, seen: bool) -> Message:
    green = BlobObservation(name="green", u=160.0, v=120.0, area=300.0, theta=0.0, at_border=False)
    obs = [green] if seen else []
    return stamped(BlobFeatures(tick=tick, left=obs, right=list(obs), lost=[] if seen else ["green"],
                                camera=(207.8, 207.8, 160.0, 120.0)), tick, tick + 1, "eyes")


def progress(tick: int, phase: str = "ready") -> Message:
    return stamped(LearnerProgress(tick=tick, samples=400, held_out=80, budget=400, phase=phase), tick, tick + 1,
                   "learner")


class World:
    """Feeds a reacher tick by tick: by direct calls, or (``bus``) through an ActorHost."""

    def __init__(self, reacher: Reacher, bus: BusRig | None = None) -> None:
        self.r = reacher
        self.bus = bus
        self.q = np.array([-0.64, -0.465, -0.2675, -1.395])  # the babbling box's centre
        self.hold: GazeGoal | None = None
        self.gaze_at: dict[int, tuple[float, float, float]] = {}
        self.out: list[tuple[int, str, Message]] = []
        self.phase: str | None = "ready"  # what the learner said in the previous tick (None: nothing)

    def inputs(self, k: int) -> dict[str, Message]:
        g = sense(self.q)
        self.gaze_at[k] = g
        seen = self.hold is None or math.hypot(g[0] - self.hold.pan, g[1] - self.hold.tilt) < HALF_FOV
        sent = {JOINTS_KEY: joint_state(k, self.q), FEATURES_KEY: features(k, g if seen else None, lost=not seen),
                BLOBS_KEY: blobs(k, seen)}
        if k > 0 and self.phase is not None:
            sent[PROGRESS_KEY] = progress(k - 1, self.phase)
        return sent

    def tick(self, k: int) -> None:
        sent = self.inputs(k)
        if self.bus is None:
            frame = ReacherFrame(tick=k, joints=sent[JOINTS_KEY], features=sent[FEATURES_KEY],
                                 blobs=sent[BLOBS_KEY], progress=sent.get(PROGRESS_KEY))
            outputs = list(self.r.on_clock(k, frame) or ())
        else:
            mark = self.bus.mark()
            self.bus.tick(k, sent.items())
            outputs = [(key, m) for key, m in self.bus.outputs(mark) if not key.startswith("clock/")]
            assert all(m.header.tick == k for _, m in outputs)
        for key, m in outputs:
            self.out.append((k, key, m))
            if key == COMMAND_KEY:
                assert isinstance(m, MotorCommand) and m.names == list(ARM)
                self.q = np.array(m.values)
            elif key == GAZE_GOAL_KEY:
                self.hold = m if m.hold else None

    def run(self, ticks: range) -> World:
        for k in ticks:
            self.tick(k)
        return self

    def of(self, cls) -> list[tuple[int, Message]]:
        return [(k, m) for k, _, m in self.out if isinstance(m, cls)]

    def metrics(self) -> dict[str, float]:
        return {m.name: m.value for _, m in self.of(Metric)}


def given(models: list[ModelMessage], config: ReacherConfig = CFG) -> Reacher:
    r = Reacher(config)
    for m in models:
        r.on_model(m)
    return r


@pytest.fixture(scope="module")
def world(models) -> World:
    w = World(given(models))
    for k in range(200):
        w.tick(k)
        if w.r.state.step == Step.DONE:
            break
    return w


def test_waits_for_ready_and_both_maps(models):
    r = Reacher(CFG)
    w = World(r)
    w.phase = None
    w.run(range(3))
    w.phase = "babbling"
    w.run(range(3, 5))
    assert not r.state.ready
    w.phase = "ready"  # the learner is ready from tick 5: the frame of tick 6 says so
    w.run(range(5, 10))
    assert r.state.ready and w.out == [] and r.state.step == "wait"
    w.phase = None  # ready is kept
    for m in models:
        if m.map == "min_order_smm":
            r.on_model(m)
    w.tick(10)
    assert w.out == []
    for m in models:
        if m.map == "arm_head":
            r.on_model(m)
    w.tick(11)
    assert [key for _, key, _ in w.out] == [COMMAND_KEY] and r.state.step == "opt_target"


def test_keeps_the_newest_model_version(models):
    r = Reacher(CFG)
    smm = sorted((m for m in models if m.map == "min_order_smm"), key=lambda m: m.version)
    assert len(smm) >= 2
    r.on_model(smm[-1])
    r.on_model(smm[0])
    assert r.state.models["min_order_smm"].version == smm[-1].version
    # Only LWR maps: the learner's batch-fitted maps are not the reacher's.
    r.on_model(smm[-1].model_copy(update={"map": "hand_map", "kind": "hand_map"}))
    assert "hand_map" not in r.state.models


def test_optimisation_trials_then_reaches(world):
    assert world.r.state.step == "done"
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
        # Lockstep with tick-k frames: the trial is recorded from what the eyes saw in its own tick.
        assert t.trial == i and t.joints == list(ARM) and t.tick_reached == k
        # The target gaze is what the eyes reported at tick_target (the hand was there then).
        assert t.target_gaze == pytest.approx(world.gaze_at[t.tick_target])
        assert t.tick_target < k_hold
        cmd = [m for kk, key, m in world.out if kk == k_hold and key == COMMAND_KEY]
        assert len(cmd) == 1 and cmd[0].values == pytest.approx(t.predicted)
    # One message per key and tick (the host would drop a second one).
    keys = [(k, key) for k, key, _ in world.out]
    assert len(keys) == len(set(keys))


def test_reaches_land_near_the_target(world):
    for _, t in world.of(ReachTrial):
        assert t.in_left and t.in_right
        assert t.image_error_rad is not None and t.image_error_rad < CFG.fovea_rad
        # The image error is the angle between the held gaze and where the eyes see the hand.
        g = world.gaze_at[t.tick_reached]
        err = math.hypot(g[0] - t.target_gaze[0], g[1] - t.target_gaze[1])
        assert t.image_error_rad == pytest.approx(err)
        assert t.in_fovea == (t.image_error_rad <= CFG.fovea_rad)


def test_reach_metrics_after_every_trial(world):
    trial_ticks = [k for k, _ in world.of(ReachTrial)]
    running = [(k, m.value) for k, m in world.of(Metric) if m.name == "reach_trials"]
    assert running == [(k, float(i)) for i, k in enumerate(trial_ticks, start=1)]
    for name in ("reach_in_view", "reach_in_fovea", "reach_image_error_median"):
        assert [k for k, m in world.of(Metric) if m.name == name] == trial_ticks
    view = [m.value for _, m in world.of(Metric) if m.name == "reach_in_view"]
    assert view == [1.0] * CFG.trials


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
    world.run(range(last_k + 1, last_k + 10))
    assert len(world.out) == n


def test_no_trials_is_done_at_once(models):
    r = given(models, ReacherConfig(trials=0, optimise_trials=0, settle_ticks=2))
    w = World(r).run(range(5))
    assert r.state.step == "done" and w.out == []


def test_state_round_trip_continues_identically(models):
    r = given(models)
    w = World(r).run(range(12))  # into the first reach: the gaze is held
    assert r.state.step == "reach" and w.hold is not None and r.state.optimised
    tree = checkpoint.unpack(checkpoint.pack({"state": r.state.tree()}))["state"]
    r2 = Reacher(ReacherConfig(trials=3, optimise_trials=1, settle_ticks=2, seed=77))  # another seed, no maps
    r2.state = ReacherState.from_tree(tree)
    assert set(r2.state.models) == {m.map for m in models}
    w2 = World(r2)
    w2.q, w2.hold = w.q.copy(), w.hold
    n = len(w.out)
    w.run(range(12, 40))
    w2.run(range(12, 40))
    assert r.state.step == r2.state.step == "done"

    def plain(out):
        return [(k, key, m.model_dump(exclude={"header"})) for k, key, m in out]

    assert len(w.out) > n and plain(w.out[n:]) == plain(w2.out)


# ------------------------------------------------------------------------------------------ over the bus


def bus_world(models, path=None, config: ReacherConfig = CFG) -> World:
    rig = BusRig(Reacher(config), checkpoint_path=path)
    for m in latest(models):  # the learner's maps: events
        rig.event(model_key(m.map), m, "learner")
    rig.host.drain()
    return World(rig.actor, rig)  # type: ignore[arg-type]


def test_over_the_bus_same_trials_as_by_direct_calls(models, world):
    w = bus_world(models).run(range(max(k for k, _, _ in world.out) + 10))
    assert w.r.state.step == "done"
    h = w.bus.host
    assert h.counters["handler_errors"] == 0 and h.counters["rejected"] == 0
    assert MODEL_KEY not in [key for _, key, _ in w.out]

    def plain(out):
        return [(k, key, m.model_dump(exclude={"header"})) for k, key, m in out]

    assert plain(w.out) == plain(world.out)


def test_restarted_from_its_checkpoint_it_continues_like_an_undisturbed_one(models, tmp_path):
    path = tmp_path / "reacher.npz"
    ref = bus_world(models).run(range(12))
    a = bus_world(models, path).run(range(12))
    assert a.r.state.step == "reach"
    # Killed between ticks 11 and 12 (mid-reach): a new host, no maps sent, another seed in its config.
    rig = BusRig(Reacher(ReacherConfig(trials=3, optimise_trials=1, settle_ticks=2, seed=77)), checkpoint_path=path)
    b = World(rig.actor, rig)  # type: ignore[arg-type]
    b.q, b.hold = a.q.copy(), a.hold
    assert rig.host.last_tick == 11 and set(b.r.state.models) == {m.map for m in models}
    n = len(ref.out)
    ref.run(range(12, 40))
    b.run(range(12, 40))
    assert ref.r.state.step == b.r.state.step == "done"

    def plain(out):
        return [(k, key, m.model_dump(exclude={"header": {"seq"}})) for k, key, m in out]

    assert len(b.out) > 5 and plain(b.out) == plain(ref.out[n:])
