"""The arm-map learner on synthetic babbling: no simulator, no Zenoh.

What the eyes would report is made with :mod:`sim.kinematics` (allowed in tests): for arm joints ``q``
(arm_5, arm_6 and the head at ``sim.robot.HOME``) the marker's world position, the gaze fixating it and the
mean vergence. The helpers here are shared with ``test_reacher.py``.
"""

from __future__ import annotations

import json
from functools import cache

import numpy as np
import pytest
from pydantic import ValidationError

import schemas.all  # noqa: F401 - declares every key
from actors.arm_learner import ArmLearner, LearnerConfig
from actors.babbler import BabblerConfig
from runtime.host import ActorHost
from runtime.memory import MemoryBus
from schemas.base import Header, Message, NDArray
from schemas.body import JOINTS_KEY, TICK_KEY, JointState, Tick
from schemas.learning import ExperimentReport, LearnerProgress, ModelMessage
from schemas.metrics import Metric
from schemas.vision import FEATURES_KEY, StereoFeatures
from schemas.wire import encode
from sim import kinematics as kin
from sim.robot import HOME
from skills import lwr

ARM = ("arm_1", "arm_2", "arm_3", "arm_4")
_BOX = BabblerConfig()
LOWER, UPPER = np.array(_BOX.box_lower), np.array(_BOX.box_upper)
MOVE_TICKS = 24
BUDGET = 400

# ------------------------------------------------------------------------------------------ synthetic senses


@cache
def _sense(q4: tuple[float, ...]) -> tuple[float, float, float]:
    q = dict(HOME)
    q.update(zip(ARM, q4, strict=True))
    marker = kin.link_poses(q)["hand_marker"][:3, 3]
    pan, tilt = kin.gaze_angles(marker)
    return float(pan), float(tilt), float(np.mean(kin.vergence_angles(marker, (pan, tilt))))


def sense(q4) -> tuple[float, float, float]:
    """The gaze (pan*, tilt*, vergence*) fixating the hand marker at arm posture ``q4`` (arm_1..arm_4)."""
    return _sense(tuple(float(x) for x in q4))


def babble(n: int, seed: int, lower: np.ndarray = LOWER, upper: np.ndarray = UPPER) -> np.ndarray:
    """(n, 4) postures: minimum-jerk moves of MOVE_TICKS ticks between uniform random targets in the box."""
    rng = np.random.default_rng(seed)
    out = [rng.uniform(lower, upper)]
    s = np.arange(1, MOVE_TICKS + 1) / MOVE_TICKS
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    while len(out) < n + 1:
        a, b = out[-1], rng.uniform(lower, upper)
        out.extend(a + s[:, None] * (b - a))
    return np.array(out[1 : n + 1])


def joint_state(tick: int, q4, names: tuple[str, ...] = ARM) -> JointState:
    q = np.asarray(q4, dtype=float)
    return JointState(tick=tick, names=list(names), q=NDArray.from_numpy(q),
                      dq=NDArray.from_numpy(np.zeros_like(q)))


def features(tick: int, gaze: tuple[float, float, float] | None, lost: bool = False) -> StereoFeatures:
    if lost or gaze is None:
        return StereoFeatures(tick=tick, target="green", y=None, lost=True, target_gaze=None)
    return StereoFeatures(tick=tick, target="green", y=(160.0, 120.0, 0.0), lost=False,
                          target_gaze=tuple(gaze))


def feed(learner: ArmLearner, q: np.ndarray, start: int = 0) -> list[tuple[int, str, Message]]:
    """Lockstep by direct calls: tick k's joints and features, then on_clock(k) (which learns tick k - 1)."""
    out = []
    for i, q4 in enumerate(q):
        k = start + i
        learner.on_joints(joint_state(k, q4))
        learner.on_features(features(k, sense(q4)))
        out += [(k, key, m) for key, m in learner.on_clock(k) or ()]
    return out


def config(**kw) -> LearnerConfig:
    base = dict(body_maps=False, budget=BUDGET, block_ticks=8, metric_every=10)
    return LearnerConfig(**{**base, **kw})


def train(budget: int = BUDGET, seed: int = 0) -> tuple[ArmLearner, list[tuple[int, str, Message]]]:
    """A learner babbled until ready (phase ready)."""
    learner = ArmLearner(config(budget=budget))
    q = babble(int(budget * 1.35) + 40, seed)
    out = feed(learner, q)
    assert learner.phase == "ready"
    return learner, out


@pytest.fixture(scope="module")
def trained() -> tuple[ArmLearner, list[tuple[int, str, Message]]]:
    return train()


def of_type(out, cls) -> list[tuple[int, str, Message]]:
    return [(k, key, m) for k, key, m in out if isinstance(m, cls)]


# ------------------------------------------------------------------------------------------ tests


def test_heldout_accuracy_rises(trained):
    _, out = trained
    smm = [m.value for _, key, m in of_type(out, Metric) if key == "metrics/learner/smm_within_0_05"]
    assert len(smm) >= 5
    assert smm[-1] > 0.6
    assert smm[-1] > smm[0]
    samples = [m.value for _, key, m in of_type(out, Metric) if key == "metrics/learner/samples"]
    assert samples == sorted(samples) and samples[-1] == BUDGET


def test_phase_turns_ready_exactly_at_the_budget(trained):
    learner, out = trained
    progress = [m for _, _, m in of_type(out, LearnerProgress)]
    assert progress and all(p.budget == BUDGET for p in progress)
    assert all(p.phase == "babbling" for p in progress if p.samples < BUDGET)
    assert all(p.phase == "ready" for p in progress if p.samples >= BUDGET)
    assert max(p.samples for p in progress) == BUDGET  # no learning after ready (learn_after_ready False)
    assert progress[-1].phase == "ready" and progress[-1].held_out > 10
    assert learner.samples == BUDGET


def test_models_are_versioned_and_rebuild_to_predict_heldout_joints(trained):
    _, out = trained
    models = [m for _, _, m in of_type(out, ModelMessage)]
    by_map: dict[str, list[ModelMessage]] = {}
    for m in models:
        by_map.setdefault(m.map, []).append(m)
    assert set(by_map) == {"min_order_smm", "arm_head", "head_arm"}
    for msgs in by_map.values():
        assert [m.version for m in msgs] == list(range(1, len(msgs) + 1))
        assert msgs[-1].samples == BUDGET and msgs[-1].kind == "lwr"
    # Fresh held-out babbling (another seed): what the rebuilt maps predict.
    q = babble(300, seed=99)
    g = np.array([sense(x) for x in q])
    col = {**{j: q[:, i] for i, j in enumerate(ARM)}, "az": g[:, 0], "el": g[:, 1],
           "pan*": g[:, 0], "tilt*": g[:, 1], "vergence*": g[:, 2]}
    for name, bound, frac in (("min_order_smm", 0.05, 0.8), ("arm_head", 0.05, 0.8), ("head_arm", 0.02, 0.8)):
        m = by_map[name][-1]
        state = lwr.from_dict(json.loads(m.params_json))
        x = np.column_stack([col[c] for c in m.inputs])
        y = np.column_stack([col[c] for c in m.outputs])
        within = np.mean(np.abs(lwr.predict(state, x) - y) <= bound, axis=0)
        assert within.min() >= frac, (name, within)
    assert by_map["min_order_smm"][-1].inputs == ["az", "el", "arm_3", "arm_4"]
    assert by_map["min_order_smm"][-1].outputs == ["arm_1", "arm_2"]
    # An untrained model of the same shape does not pass: the check can fail.
    blank = ArmLearner(config()).maps["min_order_smm"].state
    x = np.column_stack([col[c] for c in ("az", "el", "arm_3", "arm_4")])
    assert np.mean(np.abs(lwr.predict(blank, x) - q[:, :2]) <= 0.05) < 0.5


def test_reports_have_the_experiment_report_keys(trained):
    learner, out = trained
    reports = {m.name: json.loads(m.data_json) for _, _, m in of_type(out, ExperimentReport)}
    assert set(reports) == {"fig-2.7", "learning-curve"}
    fig = reports["fig-2.7"]
    keys = {"samples", "held_out", "joints", "true_rad", "predicted_rad", "fraction_within_0_05_rad"}
    assert keys <= set(fig)
    assert fig["samples"] == BUDGET and fig["joints"] == ["arm_1", "arm_2"]
    for j in fig["joints"]:
        assert len(fig["true_rad"][j]) == len(fig["predicted_rad"][j]) == fig["held_out"] > 10
        assert 0.6 < fig["fraction_within_0_05_rad"][j] <= 1.0
    curve = reports["learning-curve"]
    assert {"samples", "fraction_within_0_05_rad", "median_error_rad"} <= set(curve)
    n = len(curve["samples"])
    assert n >= 5 and curve["samples"] == sorted(curve["samples"]) and curve["samples"][-1] == BUDGET
    for j in ("arm_1", "arm_2"):
        assert len(curve["fraction_within_0_05_rad"][j]) == len(curve["median_error_rad"][j]) == n
        # The replay scores every stage on the final held-out set: the last stage is the final model, which
        # fig-2.7 scores on the same set; more samples give a better model than the first few.
        assert curve["fraction_within_0_05_rad"][j][-1] == pytest.approx(fig["fraction_within_0_05_rad"][j])
        assert curve["median_error_rad"][j][-1] < curve["median_error_rad"][j][0]
    assert curve["held_out"] == fig["held_out"]
    assert curve["online"]["samples"] and curve["online"]["samples"][-1] == BUDGET
    assert learner.report("fig-2.7")["samples"] == BUDGET
    with pytest.raises(KeyError):
        learner.report("no-such-report")


def test_lost_features_give_no_sample():
    learner = ArmLearner(config())
    q = babble(40, seed=3)
    for k, q4 in enumerate(q):
        learner.on_joints(joint_state(k, q4))
        learner.on_features(features(k, sense(q4), lost=10 <= k < 20))
        learner.on_clock(k)
    # ticks 0..38 learned (on_clock(39) takes tick 38); ticks 10..19 lost; none of 0..38 is held out (block 8,
    # every 5th: ticks 32..39 are held out).
    assert learner.lost == 10
    assert learner.seen == 39 - 10
    held = [t for t in range(39) if not 10 <= t < 20 and (t // 8) % 5 == 4]
    assert len(learner.heldout) == len(held)
    assert learner.samples == 39 - 10 - len(held)
    # Features that say "not lost" but have no gaze give no sample either.
    before = learner.samples
    learner.on_joints(joint_state(40, q[0]))
    learner.on_features(StereoFeatures(tick=40, target="green", y=(1.0, 2.0, 3.0), lost=False,
                                       target_gaze=None))
    learner.on_clock(41)
    assert learner.samples == before and learner.lost == 11


# ------------------------------------------------------------------------------------------ checkpoints


class Rig:
    """The learner in an ActorHost on a MemoryBus, fed by a fake body, lockstep."""

    def __init__(self, path, cfg: LearnerConfig) -> None:
        self.bus = MemoryBus()
        self.t = self.bus.transport()
        self.host = ActorHost(ArmLearner(cfg), self.bus.transport(), checkpoint_path=path)
        self.host.start()
        self.seq = 0

    def send(self, key: str, msg: Message) -> None:
        self.seq += 1
        self.t.publish(key, encode(msg.stamped(Header(seq=self.seq, source="body", sim_time=self.seq / 30))))

    def tick(self, k: int, q4, sensors: bool = True) -> None:
        if sensors:
            self.send(JOINTS_KEY, joint_state(k, q4))
            self.send(FEATURES_KEY, features(k, sense(q4)))
        self.send(TICK_KEY, Tick(tick=k, participants=["learner"]))
        self.host.drain()


def test_checkpoint_restores_every_sample_and_prediction(tmp_path):
    path = tmp_path / "learner.json"
    cfg = config(budget=10_000)
    q = babble(150, seed=5)
    rig = Rig(path, cfg)
    for k in range(120):
        rig.tick(k, q[k])
    old = rig.host.actor
    assert old.samples > 50 and path.exists()
    # Crash (no clean stop): a new host and actor, restored from the per-tick checkpoint.
    again = Rig(path, cfg)
    new = again.host.actor
    assert new is not old
    def counts(a: ArmLearner) -> tuple[int, ...]:
        return a.samples, a.seen, a.lost, len(a.heldout), a.last_tick, len(a.curve)

    assert counts(new) == counts(old)
    x = np.column_stack([np.array([sense(v) for v in q[120:]])[:, :2], q[120:, 2:]])
    for name in ("min_order_smm", "arm_head", "head_arm"):
        assert new.maps[name].state.n_kernels == old.maps[name].state.n_kernels > 0
    np.testing.assert_allclose(lwr.predict(new.maps["min_order_smm"].state, x),
                               lwr.predict(old.maps["min_order_smm"].state, x), rtol=0, atol=1e-12)
    np.testing.assert_allclose(new.heldout_errors("arm_head")[1], old.heldout_errors("arm_head")[1],
                               atol=1e-12)


def test_restart_between_ticks_loses_no_sample(tmp_path):
    q = babble(60, seed=6)
    cfg = config(budget=10_000, block_ticks=4)  # ticks 16..19 held out; tick 29 is a training sample
    ref = ArmLearner(cfg)
    feed(ref, q)
    rig = Rig(tmp_path / "learner.json", cfg)
    for k in range(30):
        rig.tick(k, q[k])
    # Killed after answering tick 29 (its checkpoint is written then); the body goes on with tick 30.
    again = Rig(tmp_path / "learner.json", cfg)
    for k in range(30, 60):
        again.tick(k, q[k])
    assert len(again.host.actor.heldout) == len(ref.heldout) > 0
    assert again.host.actor.samples == ref.samples


def test_state_round_trip_before_the_first_heldout_block():
    from runtime import checkpoint

    learner = ArmLearner(config(budget=10_000))
    feed(learner, babble(20, seed=7))  # the first held-out block (ticks 32..39) is not reached yet
    assert learner.samples == 19 and learner.heldout == []
    again = ArmLearner(config(budget=10_000))
    again.load_state_dict(checkpoint.loads(checkpoint.dumps(learner.state_dict())))
    assert again.samples == learner.samples


def test_partition_validation():
    with pytest.raises(ValidationError, match="without overlap"):
        LearnerConfig(non_redundant=["arm_1", "arm_2"], redundant=["arm_2", "arm_3", "arm_4"])
    with pytest.raises(ValidationError, match="without overlap"):
        LearnerConfig(non_redundant=["arm_1", "arm_2"], redundant=["arm_3"])  # arm_4 in neither
    with pytest.raises(ValidationError, match="arm_head_free"):
        LearnerConfig(arm_head_free=["arm_1"])
    with pytest.raises(ValidationError, match="width"):
        LearnerConfig(min_order={"width": [0.1, 0.1], "threshold": 1.0})
    LearnerConfig(non_redundant=["arm_1", "arm_2", "arm_3"], redundant=["arm_4"], arm_head_free=["arm_4"],
                  min_order={"width": [0.1], "threshold": 1.0})
