"""The arm-map learner on synthetic babbling (:mod:`tests.actors.lockstep_rig`): no simulator, no Zenoh.

Lockstep: ``on_clock(k, frame)`` learns tick ``k``'s sample (the joints and the eyes' features of tick k).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from pydantic import ValidationError

from actors.arm_learner import ArmLearner, LearnerConfig, LearnerFrame, LearnerState, Phase, StopRule
from runtime import checkpoint
from schemas.body import JOINTS_KEY
from schemas.learning import (
    MODEL_KEY,
    PROGRESS_KEY,
    ExperimentReport,
    HandPrediction,
    LearnerProgress,
    ModelMessage,
)
from schemas.metrics import Metric
from schemas.supervisor import CURRENT_KEY, StageInfo
from schemas.vision import StereoFeatures
from skills import lwr
from tests.actors.lockstep_rig import (
    ARM,
    BUDGET,
    BusRig,
    babble,
    features,
    feed,
    gaze_state,
    joint_state,
    learner_config,
    learner_frame,
    learner_inputs,
    of_type,
    sense,
    stamped,
    train,
)


@pytest.fixture(scope="module")
def trained():
    return train()


def progress(out) -> list[tuple[int, LearnerProgress]]:
    return [(k, m) for k, _, m in of_type(out, LearnerProgress)]


def ready_at(out) -> LearnerProgress:
    """The first progress message that says ready."""
    return next(p for _, p in progress(out) if p.phase == "ready")


def heldout_ticks(n: int, block: int = 8, every: int = 5) -> list[int]:
    return [t for t in range(n) if (t // block) % every == every - 1]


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
    prog = [p for _, p in progress(out)]
    assert len(prog) == len({k for k, _, _ in out})  # one progress message per tick
    assert prog and all(p.budget == BUDGET for p in prog)
    assert all(p.phase == "babbling" for p in prog if p.samples < BUDGET)
    assert all(p.phase == "ready" for p in prog if p.samples >= BUDGET)
    assert max(p.samples for p in prog) == BUDGET  # no learning after ready (learn_after_ready False)
    assert prog[-1].phase == "ready" and prog[-1].held_out > 10
    assert learner.samples == BUDGET and learner.phase == Phase.READY and learner.state.phase == Phase.READY


def test_learns_the_sample_of_its_own_tick():
    learner = ArmLearner(learner_config(budget=10_000))
    q = babble(3, seed=1)
    out = learner.on_clock(0, learner_frame(0, q[0]))
    # Tick 0 is a training tick: its sample is learned in on_clock(0), not one tick later.
    assert learner.samples == 1 and learner.state.seen == 1
    (pred,) = [m for _, m in out if isinstance(m, HandPrediction)]
    (prog,) = [m for _, m in out if isinstance(m, LearnerProgress)]
    assert pred.tick == 0 and prog.tick == 0 and prog.samples == 1
    az, el, verg = sense(q[0])
    assert (pred.az, pred.el, pred.vergence) == pytest.approx((az, el, verg))
    # The min-order SMM's training row: inputs [az, el, arm_3, arm_4], outputs [arm_1, arm_2] of tick 0.
    np.testing.assert_allclose(learner.state.train[-1], [az, el, q[0][2], q[0][3], q[0][0], q[0][1]])
    learner.on_clock(1, learner_frame(1, q[1]))
    np.testing.assert_allclose(learner.state.train[-1][:2], sense(q[1])[:2])
    assert learner.samples == 2


def test_hand_prediction_before_every_training_sample(trained):
    _, out = trained
    preds = of_type(out, HandPrediction)
    assert len(preds) == BUDGET
    held = set(heldout_ticks(max(k for k, _, _ in out) + 1))
    assert all(k == m.tick and k not in held for k, _, m in preds)
    for _, _, m in preds:
        assert m.error_rad == pytest.approx(np.hypot(m.az_pred - m.az, m.el_pred - m.el))
    # Each prediction comes before the update: the first is the empty map's (zeros), the later ones close.
    first = preds[0][2]
    assert (first.az_pred, first.el_pred, first.vergence_pred) == (0.0, 0.0, 0.0) and first.error_rad > 0.5
    assert np.median([m.error_rad for _, _, m in preds[-50:]]) < 0.02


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
    blank = ArmLearner(learner_config()).maps["min_order_smm"].lwr
    x = np.column_stack([col[c] for c in ("az", "el", "arm_3", "arm_4")])
    assert np.mean(np.abs(lwr.predict(blank, x) - q[:, :2]) <= 0.05) < 0.5


def test_stage_announcement_resends_the_latest_models(trained):
    learner, out = trained
    latest = {m.map: m for _, _, m in of_type(out, ModelMessage)}
    again = learner.on_stage(StageInfo(stage="stage-1", participants=["learner"]))
    got = {m.map: m for _, m in again}
    assert set(got) == set(latest) and all(key == f"learner/model/{m.map}" for key, m in again)
    for name, m in got.items():
        assert m.version == latest[name].version and m.params_json == latest[name].params_json
    assert ArmLearner(learner_config()).on_start() == []  # nothing learned, nothing to send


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
    learner = ArmLearner(learner_config())
    q = babble(40, seed=3)
    feed(learner, q, lost=lambda k: 10 <= k < 20)
    # Ticks 0..39 learned; ticks 10..19 lost; ticks 32..39 held out (blocks of 8, every 5th).
    assert learner.state.lost == 10
    assert learner.state.seen == 40 - 10
    held = [t for t in heldout_ticks(40) if not 10 <= t < 20]
    assert len(held) == 8 and len(learner.heldout) == len(held)
    assert learner.samples == 40 - 10 - len(held)
    # Features that say "not lost" but have no gaze give no sample either, and count as lost.
    before = learner.samples
    no_gaze = stamped(StereoFeatures(tick=40, target="green", y=(1.0, 2.0, 3.0), lost=False, target_gaze=None), 40)
    learner.on_clock(40, learner_frame(40, q[0]).model_copy(update={"features": no_gaze}))
    assert learner.samples == before and learner.state.lost == 11
    # A frame whose features did not arrive (the host's timeout) gives no sample and is not "lost".
    frame = LearnerFrame(tick=41, joints=joint_state(41, q[0]), missing=("features", "gaze", "blobs", "motors", "left"))
    out = learner.on_clock(41, frame)
    assert learner.samples == before and learner.state.lost == 11 and learner.state.seen == 30
    assert [type(m) for _, m in out] == [LearnerProgress]


def test_no_sample_while_the_eyes_attend_to_another_target_or_are_held():
    """A sample is the gaze that fixates the hand: the features of a block the eyes were sent to, or the hand's
    while another actor holds the gaze (its image off-centre, the linearised target_gaze wrong), are not learned."""
    learner = ArmLearner(learner_config(budget=10_000))
    q = babble(3, seed=4)
    learner.on_clock(0, learner_frame(0, q[0]))
    assert learner.samples == 1 and learner.state.not_tracking == 0
    block = features(1, sense(q[1])).model_copy(update={"target": "red"})
    learner.on_clock(1, learner_frame(1, q[1]).model_copy(update={"features": block}))
    held = learner_frame(2, q[2]).model_copy(update={"gaze": gaze_state(2, "holding")})
    learner.on_clock(2, held)
    assert learner.samples == 1 and learner.state.seen == 1 and learner.state.not_tracking == 2
    # The same hand sample while the reflexes track it (any mode but holding) is learned.
    learner.on_clock(3, learner_frame(3, q[2]).model_copy(update={"gaze": gaze_state(3, "pursuit")}))
    assert learner.samples == 2


# ------------------------------------------------------------------------------------------ when it is done


def evaluations(out) -> list[tuple[int, dict[str, float]]]:
    """(samples, {metric: value}) of every metric evaluation with held-out figures, in order."""
    by_tick: dict[int, dict[str, float]] = {}
    for k, _, m in of_type(out, Metric):
        by_tick.setdefault(k, {})[m.name] = m.value
    return [(int(v["samples"]), v) for _, v in sorted(by_tick.items()) if "smm_within_0_05" in v]


def test_stop_learned_waits_for_the_criteria_to_hold_window_evaluations_in_a_row():
    cfg = learner_config(stop="learned", min_samples=1, max_samples=1000, window=3, smm_within=0.6,
                         armhead_within=0.7, min_heldout=10)
    learner = ArmLearner(cfg)
    out = feed(learner, babble(1500, seed=0))
    assert learner.phase == "ready"
    # The rule, replayed on the published evaluations: consecutive ones where both maps meet their criterion.
    streak, expected, reset = 0, None, False
    for samples, v in evaluations(out):
        ok = v["smm_within_0_05"] >= cfg.smm_within and v["armhead_within_0_05"] >= cfg.armhead_within
        reset |= streak > 0 and not ok
        streak = streak + 1 if ok else 0
        if streak >= cfg.window:
            expected = samples
            break
    assert expected is not None and reset  # the streak was broken once before it reached the window
    first = ready_at(out)
    assert first.samples == expected < cfg.max_samples
    assert learner.samples == expected and learner.state.streak == cfg.window
    assert all(p.phase == "babbling" for _, p in progress(out) if p.samples < expected)
    assert all(p.budget == cfg.max_samples for _, p in progress(out))
    # Ready: the final models, the reports, and no more learning.
    reports = {m.name for _, _, m in of_type(out, ExperimentReport)}
    assert reports == {"fig-2.7", "learning-curve"}
    assert max(m.samples for _, _, m in of_type(out, ModelMessage)) == expected


def test_stop_learned_never_before_min_samples():
    # Criteria that hold at every evaluation (once 10 samples are held out): min_samples decides.
    cfg = learner_config(stop="learned", min_samples=155, max_samples=1000, window=2, smm_within=0.0,
                         armhead_within=0.0, min_heldout=10)
    learner = ArmLearner(cfg)
    out = feed(learner, babble(400, seed=2))
    first = ready_at(out)
    assert first.samples == 155 and learner.samples == 155  # not an evaluation point: ready there all the same
    assert all(p.phase == "babbling" for _, p in progress(out) if p.samples < 155)
    ev = evaluations(out)
    assert len([s for s, _ in ev if s < 155]) >= cfg.window  # the criteria held long before
    # Done between two evaluations: the final metrics come with the reports.
    k_ready = next(k for k, p in progress(out) if p.phase == "ready")
    names = {m.name for k, _, m in of_type(out, Metric) if k == k_ready}
    assert {"samples", "smm_within_0_05"} <= names
    assert {m.name for k, _, m in of_type(out, ExperimentReport) if k == k_ready} == {"fig-2.7", "learning-curve"}


@pytest.mark.parametrize("why", ["held-out set too small", "no body-map data"])
def test_stop_learned_is_ready_at_max_samples_whatever_the_metrics(why):
    kw = dict(min_heldout=10_000) if why == "held-out set too small" else dict(body_maps=True)
    cfg = learner_config(stop="learned", min_samples=1, max_samples=130, window=1, smm_within=0.0,
                         armhead_within=0.0, **kw)
    learner = ArmLearner(cfg)
    out = feed(learner, babble(300, seed=4))
    assert ready_at(out).samples == 130 and learner.samples == 130
    assert learner.state.streak == 0
    assert all(p.phase == "babbling" for _, p in progress(out) if p.samples < 130)
    if cfg.body_maps:  # no markers, no images: the body maps had nothing to fit
        assert len(learner.body.arm) == 0 and len(learner.body.hand) == 0
        assert {m.name for _, _, m in of_type(out, ExperimentReport)} == {"fig-2.7", "learning-curve"}


def test_stop_budget_is_exactly_the_budget_whatever_the_criteria():
    # Criteria that would hold at once, and a min/max range around: stop=budget ignores them all.
    cfg = learner_config(stop=StopRule.BUDGET, budget=173, min_samples=1, max_samples=50, window=1,
                         smm_within=0.0, armhead_within=0.0, min_heldout=10)
    learner = ArmLearner(cfg)
    out = feed(learner, babble(400, seed=5))
    assert ready_at(out).samples == 173 and learner.samples == 173
    assert all(p.budget == 173 for _, p in progress(out))
    assert learner.state.streak == 0


# ------------------------------------------------------------------------------------------ over the bus


def test_over_the_bus_outputs_are_stamped_with_their_tick():
    rig = BusRig(ArmLearner(learner_config(budget=10_000)))
    q = babble(12, seed=8)
    for k in range(12):
        rig.tick(k, learner_inputs(k, q[k]))
    h = rig.host
    assert h.counters["handler_errors"] == 0 and h.counters["rejected"] == 0 and h.last_tick == 11
    prog = [(m.header.tick, m) for key, m in rig.outputs() if key == PROGRESS_KEY]
    assert [t for t, _ in prog] == list(range(12)) and [m.tick for _, m in prog] == list(range(12))
    assert prog[-1][1].samples == 12 == rig.actor.samples
    acks = [m.tick for key, m in rig.outputs() if key == "clock/ack/learner"]
    assert acks == list(range(12))
    # A replayed tick's messages (same headers) are dropped: nothing is learned twice.
    rig.tick(11, learner_inputs(11, q[11]), replay=True)
    assert rig.actor.samples == 12 and h.duplicates >= 5
    # The tick waits for its whole frame: without the joints of tick 12 nothing runs.
    rig.tick(12, [(k, m) for k, m in learner_inputs(12, q[0]) if k != JOINTS_KEY])
    assert h.last_tick == 11
    rig.publish(JOINTS_KEY, joint_state(12, q[0]))
    h.drain()
    assert h.last_tick == 12 and rig.actor.samples == 13


def test_over_the_bus_stage_announcement_resends_models():
    rig = BusRig(ArmLearner(learner_config(budget=10_000, publish_every=5)))
    q = babble(8, seed=8)
    for k in range(8):
        rig.tick(k, learner_inputs(k, q[k]))
    mark = rig.mark()
    rig.event(CURRENT_KEY, StageInfo(stage="stage-1", participants=["learner"]), "supervisor")
    rig.host.drain()
    sent = [(key, m) for key, m in rig.outputs(mark) if key.startswith(MODEL_KEY[:-1])]
    assert sorted(m.map for _, m in sent) == ["arm_head", "head_arm", "min_order_smm"]
    # events, not tick 7's outputs: stamped with the next tick, which receivers handle them after
    assert all(m.version == 1 and m.header.tick == 8 for _, m in sent)


# ------------------------------------------------------------------------------------------ checkpoints


def counts(a: ArmLearner) -> tuple:
    st = a.state
    return st.samples, st.seen, st.lost, len(st.heldout), len(st.curve), st.train.shape, st.phase, st.streak


def assert_same_maps(a: ArmLearner, b: ArmLearner, q: np.ndarray) -> None:
    """Bit-identical predictions of every map on postures ``q`` and on the held-out set."""
    g = np.array([sense(v) for v in q])
    col = {**{j: q[:, i] for i, j in enumerate(ARM)}, "az": g[:, 0], "el": g[:, 1],
           "pan*": g[:, 0], "tilt*": g[:, 1], "vergence*": g[:, 2]}
    for name, m in a.maps.items():
        x = np.column_stack([col[c] for c in m.inputs])
        assert b.maps[name].lwr.n_kernels == m.lwr.n_kernels > 0
        assert b.maps[name].version == m.version
        np.testing.assert_array_equal(lwr.predict(b.maps[name].lwr, x), lwr.predict(m.lwr, x))
        np.testing.assert_array_equal(b.heldout_errors(name)[1], a.heldout_errors(name)[1])


def plain(outputs) -> list:
    """Messages as dicts, headers without the sequence number (a restarted host re-sends its maps on start)."""
    return [(key, m.model_dump(exclude={"header": {"seq"}})) for key, m in outputs]


def not_acks(outputs) -> list:
    return [(key, m) for key, m in outputs if not key.startswith("clock/ack/")]


def test_restarted_from_its_checkpoint_it_continues_like_an_undisturbed_one(tmp_path):
    path = tmp_path / "learner.npz"
    cfg = learner_config(budget=150, metric_every=10, publish_every=40)
    q = babble(260, seed=5)
    ref = BusRig(ArmLearner(cfg))
    rig = BusRig(ArmLearner(cfg), checkpoint_path=path)
    for k in range(120):
        ref.tick(k, learner_inputs(k, q[k]))
        rig.tick(k, learner_inputs(k, q[k]))
    old = rig.actor
    assert 50 < old.samples < 150 and path.exists()
    # Killed between ticks (no clean stop): a new host and actor on the same checkpoint.
    again = BusRig(ArmLearner(cfg), checkpoint_path=path)
    new = again.actor
    assert new is not old and again.host.last_tick == 119
    assert counts(new) == counts(old)
    assert_same_maps(old, new, q[120:])
    # On start it re-sends the maps it had published (events, for late subscribers), after the tick it re-runs:
    # that tick's outputs keep the sequence numbers a receiver may have seen already, and are dropped as copies.
    assert not [m for key, m in again.outputs() if key.startswith("learner/model/")]
    mark_ref, mark_new = ref.mark(), again.mark()
    ref.tick(120, learner_inputs(120, q[120]))
    again.tick(120, learner_inputs(120, q[120]))
    first_new = again.outputs(mark_new)
    resent = [(key, m) for key, m in first_new if key.startswith("learner/model/") and m.header.tick == 121]
    assert sorted(m.map for _, m in resent) == ["arm_head", "head_arm", "min_order_smm"]
    assert all(m.version == old.maps[m.map].version for _, m in resent)
    original = {key: m.header.seq for key, m in rig.outputs() if m.header.tick == 120}
    assert all(m.header.seq == original.get(key, m.header.seq) for key, m in first_new if m.header.tick == 120)
    assert plain([o for o in first_new if o not in resent]) == plain(ref.outputs(mark_ref))
    mark_ref, mark_new = ref.mark(), again.mark()
    for k in range(121, 260):
        ref.tick(k, learner_inputs(k, q[k]))
        again.tick(k, learner_inputs(k, q[k]))
    assert new.phase == ref.actor.phase == "ready" and new.samples == ref.actor.samples == 150
    assert counts(new) == counts(ref.actor)
    assert_same_maps(ref.actor, new, q[:120])
    # Every output after the restart is the undisturbed one's; sequence numbers go on from the checkpoint's.
    after_ref, after_new = ref.outputs(mark_ref), again.outputs(mark_new)
    assert len(after_new) > 140
    assert plain(after_new) == plain(after_ref)
    last_before = {key: m.header.seq for key, m in rig.outputs()}
    assert all(m.header.seq > last_before.get(key, 0) for key, m in not_acks(after_new))
    assert [m.tick for key, m in first_new + after_new if key == "clock/ack/learner"] == list(range(120, 260))
    assert new.report("learning-curve") == ref.actor.report("learning-curve")


def test_restart_reuses_no_sequence_number(tmp_path):
    path = tmp_path / "learner.npz"
    cfg = learner_config(budget=10_000)
    q = babble(8, seed=3)
    rig = BusRig(ArmLearner(cfg), checkpoint_path=path)
    for k in range(4):
        rig.tick(k, learner_inputs(k, q[k]))
    again = BusRig(ArmLearner(cfg), checkpoint_path=path)  # killed between ticks 3 and 4
    for k in range(4, 8):
        again.tick(k, learner_inputs(k, q[k]))
    for key in (PROGRESS_KEY, "clock/ack/learner"):
        seqs = [m.header.seq for k, m in rig.outputs() if k == key] + \
            [m.header.seq for k, m in again.outputs() if k == key]
        assert seqs == list(range(1, 9)), (key, seqs)


def test_restart_between_ticks_loses_no_sample(tmp_path):
    q = babble(60, seed=6)
    cfg = learner_config(budget=10_000, block_ticks=4)  # ticks 16..19 held out; tick 29 is a training sample
    ref = ArmLearner(cfg)
    feed(ref, q)
    rig = BusRig(ArmLearner(cfg), checkpoint_path=tmp_path / "learner.npz")
    for k in range(30):
        rig.tick(k, learner_inputs(k, q[k]))
    # Killed after answering tick 29 (its checkpoint is written then); the body goes on with tick 30.
    again = BusRig(ArmLearner(cfg), checkpoint_path=tmp_path / "learner.npz")
    for k in range(30, 60):
        again.tick(k, learner_inputs(k, q[k]))
    assert len(again.actor.heldout) == len(ref.heldout) > 0
    assert counts(again.actor) == counts(ref)
    np.testing.assert_array_equal(again.actor.state.train, ref.state.train)


def test_killed_mid_tick_it_reruns_the_interrupted_tick(tmp_path):
    path = tmp_path / "learner.npz"
    cfg = learner_config(budget=10_000)
    q = babble(20, seed=9)
    ref = ArmLearner(cfg)
    feed(ref, q)
    rig = BusRig(ArmLearner(cfg), checkpoint_path=path)
    for k in range(10):
        rig.tick(k, learner_inputs(k, q[k]))
    for key, m in learner_inputs(10, q[10]):  # tick 10's inputs arrive, the tick itself does not: killed
        rig.publish(key, m)
    rig.host.drain()
    assert rig.host.last_tick == 9
    again = BusRig(ArmLearner(cfg), checkpoint_path=path)
    # The clock, restarted too, replays tick 10 with the same messages (same headers).
    again.tick(10, learner_inputs(10, q[10]), replay=True)
    assert again.host.last_tick == 10
    for k in range(11, 20):
        again.tick(k, learner_inputs(k, q[k]))
    assert counts(again.actor) == counts(ref)
    np.testing.assert_array_equal(again.actor.state.train, ref.state.train)


def test_state_round_trip_before_the_first_heldout_block():
    learner = ArmLearner(learner_config(budget=10_000))
    feed(learner, babble(20, seed=7))  # the first held-out block (ticks 32..39) is not reached yet
    assert learner.samples == 20 and learner.heldout == [] and learner.state.heldout.size == 0
    tree = checkpoint.unpack(checkpoint.pack({"state": learner.state.tree()}))["state"]
    again = ArmLearner(learner_config(budget=10_000))
    again.state = LearnerState.from_tree(tree)
    assert counts(again) == counts(learner)
    q = babble(60, seed=7)[20:]
    a, b = feed(learner, q, start=20), feed(again, q, start=20)
    assert [(k, key, m.model_dump()) for k, key, m in a] == [(k, key, m.model_dump()) for k, key, m in b]
    assert len(again.heldout) == len(learner.heldout) > 0


def test_partition_validation():
    with pytest.raises(ValidationError, match="without overlap"):
        LearnerConfig(non_redundant=["arm_1", "arm_2"], redundant=["arm_2", "arm_3", "arm_4"])
    with pytest.raises(ValidationError, match="without overlap"):
        LearnerConfig(non_redundant=["arm_1", "arm_2"], redundant=["arm_3"])  # arm_4 in neither
    with pytest.raises(ValidationError, match="arm_head_free"):
        LearnerConfig(arm_head_free=["arm_1"])
    with pytest.raises(ValidationError, match="width"):
        LearnerConfig(min_order={"width": [0.1, 0.1], "threshold": 1.0})
    with pytest.raises(ValidationError):
        LearnerConfig(stop="whenever")
    LearnerConfig(non_redundant=["arm_1", "arm_2", "arm_3"], redundant=["arm_4"], arm_head_free=["arm_4"],
                  min_order={"width": [0.1], "threshold": 1.0})


def test_stage_announcement_resends_the_hand_map_report() -> None:
    """A newcomer (the recogniser, whose table-3.2 reports the map's held-out error) gets the hand map's report."""
    from schemas.learning import ExperimentReport

    learner = ArmLearner(learner_config())
    report = {"samples": 40, "rmse_rad": {"m_index": 0.12, "m_fingers": 0.2}}
    learner.state.body.results = {"hand-map": report}
    out = learner.on_stage(StageInfo(stage="stage-2", participants=["recogniser"]))
    sent = [(k, m) for k, m in out if isinstance(m, ExperimentReport)]
    assert [k for k, _ in sent] == ["experiment/report/hand-map"]
    assert json.loads(sent[0][1].data_json) == report
