"""Bayesian grasp recognition of section 3.2.3 (eq. 3.1): affordance prior, GMM likelihood, temporal fusion."""

from __future__ import annotations

import json

import numpy as np
import pytest

from schemas.grasp import Affordances, GraspCount, ObjectAffordance
from skills import gmm
from skills.affordances import AffordanceState
from skills.affordances import update as try_grasp
from skills.grasp_bayes import (
    EPSILON,
    FusionState,
    GraspLikelihood,
    GraspRecogniser,
    affordance_table,
    fit_likelihood,
    fuse,
    fused_posterior,
    log_likelihoods,
    log_likelihoods_batch,
    map_grasp,
    modes,
    posterior,
    prior,
    update_prior,
    with_feature_noise,
)

UNIFORM = {"precision": 0.5, "power": 0.5}


def labelled(means: dict[tuple[str, str], list[float]], n: int, seed: int = 0, sd: float = 1.0
             ) -> tuple[np.ndarray, list[str], list[str]]:
    """``n`` Gaussian feature vectors per (grasp, object) pair, around its mean."""
    rng = np.random.default_rng(seed)
    F, G, objs = [], [], []
    for (g, o), mu in means.items():
        F.append(rng.normal(size=(n, len(mu))) * sd + np.asarray(mu, dtype=float))
        G += [g] * n
        objs += [o] * n
    return np.concatenate(F), G, objs


def sequences(mu: list[float], count: int, length: int, seed: int, sd: float = 1.0) -> np.ndarray:
    """``count`` sequences of ``length`` independent frames around ``mu``: (count, length, D)."""
    rng = np.random.default_rng(seed)
    return rng.normal(size=(count, length, len(mu))) * sd + np.asarray(mu, dtype=float)


def accuracy(rec: GraspRecogniser, means: dict[str, list[float]], obj: str, count: int = 60, length: int = 10,
             seed: int = 100) -> float:
    right = 0
    for k, (g, mu) in enumerate(means.items()):
        for seq in sequences(mu, count, length, seed + k):
            right += rec.classify(seq, obj) == g
    return right / (count * len(means))


# --- prior ----------------------------------------------------------------------------------------------------------


def test_prior_from_an_affordance_table_with_a_floor() -> None:
    table = {"small_sphere": {"precision": 1.0, "power": 0.0}, "box": {"precision": 0.5, "power": 0.5}}
    p = prior(table, "small_sphere")
    assert p["power"] == pytest.approx(EPSILON / (1 + 2 * EPSILON)) and sum(p.values()) == pytest.approx(1.0)
    assert prior(table, "small_sphere", epsilon=0.0) == {"precision": 1.0, "power": 0.0}
    assert prior(table, "box") == pytest.approx(UNIFORM)
    assert prior({"x": {"precision": 3, "power": 1}}, "x", epsilon=0.0) == {"precision": 0.75, "power": 0.25}
    with pytest.raises(ValueError):
        prior({"x": {"precision": -1.0}}, "x")
    with pytest.raises(ValueError):
        prior({"x": {"pinch": 1.0}}, "x")


def test_unknown_object_none_or_prior_off_gives_the_uniform_prior() -> None:
    table = {"small_sphere": {"precision": 1.0, "power": 0.0}}
    assert prior(table, "mug") == UNIFORM
    assert prior(table, None) == UNIFORM
    assert prior(None, "small_sphere") == UNIFORM
    assert prior({"empty": {"precision": 0.0, "power": 0.0}}, "empty") == UNIFORM
    assert prior(table, "small_sphere", enabled=False) == UNIFORM
    assert GraspRecogniser(table=table).prior("mug") == UNIFORM


def test_update_prior_counts_relative_frequencies() -> None:
    counts: dict[str, dict[str, float]] = {}
    for g in ["precision", "precision", "precision", "power"]:
        counts = update_prior(counts, "box", g)
    new = update_prior(counts, "box", "power")
    assert counts == {"box": {"precision": 3, "power": 1}}  # not changed by the update
    assert new == {"box": {"precision": 3, "power": 2}}
    assert prior(counts, "box", epsilon=0.0) == {"precision": 0.75, "power": 0.25}
    with pytest.raises(ValueError):
        update_prior(counts, "box", "pinch")


def test_affordance_table_from_the_learned_affordances() -> None:
    state = AffordanceState()
    for ok in (True, True, False):
        state = try_grasp(state, "red", "precision", ok)
    state = try_grasp(state, "red", "power", False)
    assert affordance_table(state) == {"red": {"precision": 1.0, "power": 0.0}}
    msg = Affordances(trials=4, objects=[ObjectAffordance(
        object="red", p_grasp={"precision": 1.0, "power": 0.0},
        counts={"precision": GraspCount(tries=3, successes=2), "power": GraspCount(tries=1, successes=0)},
        afforded=["precision"])])
    assert affordance_table(msg) == {"red": {"precision": 1.0, "power": 0.0}}
    assert GraspRecogniser(table=msg).prior("red")["precision"] > 0.99
    with pytest.raises(TypeError):
        affordance_table(3)


# --- likelihood -----------------------------------------------------------------------------------------------------


def test_missing_pair_uses_the_model_pooled_over_objects() -> None:
    means = {("precision", "A"): [0.0, 0.0], ("precision", "B"): [0.0, 6.0], ("power", "A"): [6.0, 0.0],
             ("power", "C"): [6.0, 6.0]}
    F, G, objs = labelled(means, 120)
    keep = [i for i, (g, o) in enumerate(zip(G, objs, strict=True)) if (g, o) != ("power", "C") or i % 40 == 0]
    lik = fit_likelihood(F[keep], [G[i] for i in keep], [objs[i] for i in keep], min_samples=10)
    assert set(lik.pairs) == {("precision", "A"), ("precision", "B"), ("power", "A")}  # (power, C): 3 < 10
    f = np.array([3.0, 3.0])
    for obj in ("B", "C", "unknown", None):
        assert log_likelihoods(lik, f, obj)["power"] == pytest.approx(gmm.log_likelihood(lik.pooled["power"], f)[0])
        assert lik.model("power", obj) is lik.pooled["power"]
        assert modes(lik, obj, "power") == lik.pooled["power"].n_kernels
    assert lik.model("precision", "B") is lik.pairs[("precision", "B")]
    assert modes(lik, "A", "precision") == 1 and modes(lik, None, "precision") == 2  # the pooled one is bimodal
    assert lik.objects == ("A", "B")


def test_a_grasp_without_training_data_cannot_be_recognised() -> None:
    F, G, objs = labelled({("precision", "box"): [0.0, 0.0]}, 50)
    lik = fit_likelihood(F, G, objs)
    ll = log_likelihoods(lik, np.zeros(2), "box")
    assert ll["power"] == -np.inf and np.isfinite(ll["precision"])
    assert modes(lik, "box", "power") == 0
    assert posterior(ll, UNIFORM) == {"precision": 1.0, "power": 0.0}
    batch = log_likelihoods_batch(lik, np.zeros((4, 2)), "box")
    assert batch["precision"].shape == (4,) and np.all(batch["power"] == -np.inf)
    with pytest.raises(ValueError):
        log_likelihoods(lik, np.zeros(3), "box")


def test_fit_rejects_mismatched_labels() -> None:
    with pytest.raises(ValueError):
        fit_likelihood(np.zeros((3, 2)), ["precision"] * 2, ["box"] * 3)
    with pytest.raises(ValueError):
        fit_likelihood(np.zeros((2, 2)), ["precision", "pinch"], ["box"] * 2)


# --- posterior and fusion -------------------------------------------------------------------------------------------


def test_posterior_is_bayes_rule_normalised() -> None:
    ll = {"precision": -2.0, "power": -3.0}
    p = {"precision": 0.2, "power": 0.8}
    post = posterior(ll, p)
    num = {g: np.exp(ll[g]) * p[g] for g in p}
    assert post == pytest.approx({g: v / sum(num.values()) for g, v in num.items()})
    assert posterior({"precision": -1e4, "power": -1e4 - 1}, UNIFORM)["precision"] == pytest.approx(1 / (1 + np.e**-1))
    assert posterior({"precision": -np.inf, "power": -np.inf}, p) == p  # nothing explains F: the prior
    assert map_grasp(post) == "power" and map_grasp(UNIFORM) == "precision"


def test_epsilon_keeps_a_zero_prior_grasp_possible() -> None:
    table = {"small_sphere": {"precision": 1.0, "power": 0.0}}
    strong = {"precision": -50.0, "power": -5.0}  # the frame is clearly a power grasp
    assert map_grasp(posterior(strong, prior(table, "small_sphere"))) == "power"
    assert map_grasp(posterior(strong, prior(table, "small_sphere", epsilon=0.0))) == "precision"


def test_ring_drops_frames_older_than_the_window() -> None:
    state = FusionState(window=3)
    frames = [{"precision": -float(t), "power": -2.0 * t} for t in range(1, 6)]
    for f in frames:
        state = fuse(state, f)
    assert state.n_frames == 3
    assert state.frames.tolist() == [[-3.0, -6.0], [-4.0, -8.0], [-5.0, -10.0]]
    assert state.loglik_sum() == {"precision": -12.0, "power": -24.0}
    p = {"precision": 0.3, "power": 0.7}
    expected = posterior({"precision": -12.0 + 3 * np.log(0.3), "power": -24.0 + 3 * np.log(0.7)}, UNIFORM)
    assert fused_posterior(state, p) == pytest.approx(expected)  # the thesis' product: prior once per frame
    once = posterior(state.loglik_sum(), p)
    assert fused_posterior(state, p, prior_per_frame=False) == pytest.approx(once)
    assert fused_posterior(state.reset(), p) == pytest.approx(p)
    with pytest.raises(ValueError):
        FusionState(window=0)
    with pytest.raises(ValueError):
        fuse(state, {"precision": np.nan})


def test_fusion_state_round_trip_with_impossible_grasps() -> None:
    state = fuse(fuse(FusionState(window=4), {"precision": -1.5, "power": -np.inf}), {"precision": -2.0})
    back = FusionState.from_dict(json.loads(json.dumps(state.to_dict(), allow_nan=False)))
    assert back == state and back != fuse(state, {"precision": -1.0})
    assert back.window == 4 and back.grasps == state.grasps
    assert fused_posterior(back, UNIFORM) == fused_posterior(state, UNIFORM) == {"precision": 1.0, "power": 0.0}


# --- the recogniser -------------------------------------------------------------------------------------------------


def test_separable_classes_are_recognised_with_fusion() -> None:
    means = {"precision": [0.0, 0.0, 0.0, 0.0], "power": [4.0, 1.0, 0.0, -1.0]}
    F, G, objs = labelled({(g, "box"): mu for g, mu in means.items()}, 200)
    rec = GraspRecogniser(window=10).fit(F, G, objs)
    assert rec.table == {"box": {"precision": 200, "power": 200}}  # the training set's relative frequencies
    assert accuracy(rec, means, "box") == 1.0
    assert rec.modes("box", "precision") == rec.modes("box", "power") == 1  # Table 3.2: 1-2 modes on motor data


def test_fusion_over_frames_beats_one_frame_on_overlapping_classes() -> None:
    means = {"precision": [0.0, 0.0, 0.0], "power": [1.0, 0.0, 0.0]}  # 1 standard deviation apart
    F, G, objs = labelled({(g, "box"): mu for g, mu in means.items()}, 300, seed=1)
    one = GraspRecogniser(window=1).fit(F, G, objs)
    ten = GraspRecogniser(window=10).fit(F, G, objs)
    single, fused = accuracy(one, means, "box", count=100), accuracy(ten, means, "box", count=100)
    assert 0.6 < single < 0.78  # ~ Phi(0.5) = 0.69
    assert fused > 0.88  # ~ Phi(0.5 sqrt(10)) = 0.94
    assert fused - single > 0.15


def test_the_prior_decides_an_ambiguous_feature() -> None:
    means = {("precision", "box"): [0.0, 0.0], ("power", "box"): [2.0, 0.0]}
    F, G, objs = labelled(means, 300, seed=2)
    table = {"small_sphere": {"precision": 1.0, "power": 0.0}, "large_sphere": {"precision": 0.0, "power": 1.0},
             "box": {"precision": 0.5, "power": 0.5}}
    on = GraspRecogniser(table=table).fit(F, G, objs)
    off = GraspRecogniser(table=table, use_prior=False).fit(F, G, objs)
    f = np.array([1.1, 0.0])  # between the two classes, a little nearer power
    ll = on.log_likelihoods(f, "box")
    assert 0.0 < ll["power"] - ll["precision"] < 1.0  # ambiguous
    assert map_grasp(on.posterior(f, "box")) == "power"
    assert map_grasp(off.posterior(f, "small_sphere")) == "power"
    assert map_grasp(on.posterior(f, "small_sphere")) == "precision"  # a precision-only object: precision
    assert on.classify(np.tile(f, (5, 1)), "small_sphere") == "precision"
    g = np.array([0.9, 0.0])  # a little nearer precision
    assert map_grasp(on.posterior(g, "large_sphere")) == "power"


def test_observe_fuses_frames_and_a_new_object_starts_a_new_sequence() -> None:
    means = {("precision", "box"): [0.0], ("power", "box"): [1.0]}
    F, G, objs = labelled(means, 200, seed=3)
    rec = GraspRecogniser(window=3).fit(F, G, objs)
    frames = [np.array([x]) for x in (0.9, 1.0, 1.2, 0.8)]
    for f in frames:
        post = rec.observe(f, "box")
    assert rec.fusion.n_frames == 3
    state = FusionState(window=3)
    for f in frames[1:]:
        state = fuse(state, rec.log_likelihoods(f, "box"))
    assert post == pytest.approx(fused_posterior(state, rec.prior("box")))
    assert rec.decisions(np.stack(frames), "box")[-1] == map_grasp(post)
    rec.observe(frames[0], "mug")
    assert rec.fusion.n_frames == 1 and rec.object == "mug"


def test_recogniser_round_trip() -> None:
    means = {("precision", "box"): [0.0, 1.0], ("power", "box"): [2.0, 0.0], ("precision", "small_sphere"): [-1.0, 1.0]}
    F, G, objs = labelled(means, 80, seed=4)
    rec = GraspRecogniser(window=4, epsilon=1e-2, gmm_params={"k_max": 3}).fit(F, G, objs)
    rec.update_prior("box", "power")
    for x in ([0.5, 0.5], [1.5, 0.2]):
        rec.observe(np.array(x), "box")
    back = GraspRecogniser.from_dict(json.loads(json.dumps(rec.to_dict(), allow_nan=False)))
    assert back.to_dict() == rec.to_dict()
    f = np.array([1.0, 0.4])
    assert back.posterior(f, "small_sphere") == rec.posterior(f, "small_sphere")
    assert back.observe(f, "box") == rec.observe(f, "box")
    lik = GraspLikelihood.from_dict(json.loads(json.dumps(rec.likelihood.to_dict())))
    assert log_likelihoods(lik, f, "box") == log_likelihoods(rec.likelihood, f, "box")


def test_feature_noise_keeps_a_biased_irrelevant_dimension_from_deciding() -> None:
    """Motor features read by a map with a view-dependent bias: dimension 0 tells the grasps apart, dimension 1
    does not, and at a new view the map shifts dimension 1 by 10 of precision's tight training spreads. Taken as
    exact, the features then look like the broader power grasp; with the map's error variance in the likelihood,
    dimension 0 decides."""
    rng = np.random.default_rng(7)
    n = 300
    prec = np.column_stack([rng.normal(0.0, 0.3, n), rng.normal(0.0, 0.05, n)])
    power = np.column_stack([rng.normal(1.5, 0.3, n), rng.normal(0.0, 0.3, n)])
    F, G, objs = np.concatenate([prec, power]), ["precision"] * n + ["power"] * n, ["box"] * (2 * n)
    test = {"precision": [0.3, 0.5], "power": [1.2, 0.5]}
    exact = GraspRecogniser(window=10, gmm_params={"k_max": 1}).fit(F, G, objs)
    noisy = GraspRecogniser(window=10, gmm_params={"k_max": 1}, feature_noise=[0.09, 0.09]).fit(F, G, objs)
    seqs = {g: np.asarray(mu) + rng.normal(0.0, 0.1, (20, 10, 2)) for g, mu in test.items()}
    rate = {name: np.mean([rec.classify(s, "box") == g for g, ss in seqs.items() for s in ss])
            for name, rec in (("exact", exact), ("noisy", noisy))}
    assert rate["exact"] <= 0.55  # precision is taken for power
    assert rate["noisy"] == 1.0
    # the noise is in every kernel, and it survives a round trip
    m0, m1 = exact.likelihood.model("precision", "box"), noisy.likelihood.model("precision", "box")
    np.testing.assert_allclose(m1.covariances - m0.covariances, np.diag([0.09, 0.09])[None])
    back = GraspRecogniser.from_dict(json.loads(json.dumps(noisy.to_dict())))
    assert back.feature_noise == [0.09, 0.09] and back.to_dict() == noisy.to_dict()


def test_feature_noise_must_match_the_features() -> None:
    F, G, objs = labelled({("precision", "box"): [0.0, 0.0], ("power", "box"): [3.0, 0.0]}, 50, seed=6)
    lik = fit_likelihood(F, G, objs)
    with pytest.raises(ValueError):
        with_feature_noise(lik, [0.1, 0.1, 0.1])
    with pytest.raises(ValueError):
        with_feature_noise(lik, [0.1, -0.1])


def test_fit_is_deterministic_and_requires_fitting() -> None:
    F, G, objs = labelled({("precision", "box"): [0.0, 0.0], ("power", "box"): [3.0, 0.0]}, 100, seed=5)
    a = GraspRecogniser(seed=2).fit(F, G, objs).to_dict()
    b = GraspRecogniser(seed=2).fit(F, G, objs).to_dict()
    assert a == b
    with pytest.raises(RuntimeError):
        GraspRecogniser().posterior(np.zeros(2), "box")
