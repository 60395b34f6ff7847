"""Adaptive Gaussian mixture of section 3.2.3: EM with kurtosis splits and closeness merges."""

from __future__ import annotations

import json

import numpy as np
import pytest

from skills.gmm import (
    AdaptiveGMM,
    GMMState,
    bic,
    closeness,
    component_log_pdf,
    fit_adaptive,
    hard_assign,
    kurtosis,
    kurtosis_axes,
    kurtosis_se,
    log_likelihood,
    merge_kernels,
    n_parameters,
    responsibilities,
    split_kernel,
)


def blobs(centres: list[list[float]], n: int, seed: int = 0, sd: float = 1.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.normal(size=(n, len(c))) * sd + np.asarray(c, dtype=float) for c in centres])


def one_kernel(X: np.ndarray) -> GMMState:
    return fit_adaptive(X, k_max=1)


@pytest.mark.parametrize("dim", [1, 3, 8])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_one_gaussian_stays_one_kernel(dim: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(dim, dim)) + 2 * np.eye(dim)  # correlated, not unit
    X = rng.normal(size=(400, dim)) @ A.T + 5.0
    assert fit_adaptive(X, seed=seed).n_kernels == 1


@pytest.mark.parametrize("dim", [1, 2, 5])
@pytest.mark.parametrize("seed", [0, 1])
def test_three_separated_gaussians_split_from_one_kernel(dim: int, seed: int) -> None:
    centres = np.zeros((3, dim))
    centres[1, 0] = 10.0
    centres[2, -1] = 10.0 if dim > 1 else 20.0
    X = blobs(centres.tolist(), 150, seed)
    state = fit_adaptive(X, k_init=1, seed=seed)
    assert state.n_kernels == 3
    found = sorted(state.means.round().tolist())
    assert np.allclose(found, sorted(centres.tolist()), atol=0.5)


@pytest.mark.parametrize("dim", [2, 4])
@pytest.mark.parametrize("seed", [0, 3, 9])
def test_six_kernels_on_two_gaussians_merge_to_two(dim: int, seed: int) -> None:
    centre = np.zeros(dim)
    centre[0] = 8.0
    X = blobs([np.zeros(dim).tolist(), centre.tolist()], 200, seed)
    state = fit_adaptive(X, k_init=6, seed=seed)
    assert state.n_kernels == 2
    assert np.allclose(np.sort(state.weights), [0.5, 0.5], atol=0.02)


def test_kurtosis_of_gaussian_samples_is_near_zero() -> None:
    for dim in (1, 2, 6):
        for seed in range(3):
            X = np.random.default_rng(seed).normal(size=(1000, dim)) * 3.0 - 1.0
            state = one_kernel(X)
            k, se = kurtosis(state, X), kurtosis_se(state, X)
            assert k.shape == se.shape == (1,)
            assert abs(k[0]) < 3.5 * se[0] < 0.6


def test_kurtosis_of_uniform_bimodal_and_heavy_tailed_samples_is_not() -> None:
    rng = np.random.default_rng(0)
    uniform = rng.uniform(-1, 1, size=(1000, 1))
    bimodal = blobs([[-3.0, 0.0], [3.0, 0.0]], 500)
    laplace = rng.laplace(size=(1000, 3))
    assert kurtosis(one_kernel(uniform), uniform)[0] == pytest.approx(-1.2, abs=0.15)
    assert kurtosis(one_kernel(bimodal), bimodal)[0] < -1.3  # ~ -1.38 for means +-3 sd
    assert kurtosis(one_kernel(laplace), laplace)[0] > 1.5  # 3 for a Laplace, on one axis
    for X in (uniform, bimodal, laplace):
        state = one_kernel(X)
        assert abs(kurtosis(state, X)[0]) > 5 * kurtosis_se(state, X)[0]


def test_kurtosis_is_measured_along_the_non_gaussian_axis() -> None:
    rng = np.random.default_rng(1)
    X = rng.normal(size=(2000, 3))
    X[:, 1] = np.where(rng.random(2000) < 0.5, -2.0, 2.0) + 0.3 * rng.normal(size=2000)  # bimodal along y
    state = one_kernel(X)
    axis = kurtosis_axes(state, X)[0]
    assert abs(axis[1]) > 0.99
    assert kurtosis(state, X)[0] < -1.5


def test_kurtosis_in_one_dimension_is_the_thesis_formula() -> None:
    x = np.random.default_rng(2).exponential(size=(500, 1))
    state = one_kernel(x)
    n = x.shape[0]
    z = (x[:, 0] - x.mean()) / x.std()
    assert kurtosis(state, x)[0] == pytest.approx(np.mean(z**4) - 3 * (n - 1) / (n + 1), rel=1e-6)


def test_kurtosis_of_degenerate_kernels_is_zero_or_that_of_their_span() -> None:
    point = np.ones((30, 3))
    assert kurtosis(one_kernel(point), point)[0] == 0.0
    t = np.random.default_rng(3).normal(size=(800, 1))
    line = np.hstack([t, 2 * t, -t])  # a 1-D Gaussian in 3-D
    state = one_kernel(line)
    assert abs(kurtosis(state, line)[0]) < 3 * kurtosis_se(state, line)[0]


def test_closeness_is_the_thesis_ratio_per_point() -> None:
    X = blobs([[0.0, 0.0], [1.5, 0.0], [12.0, 0.0]], 150, seed=4)
    state = fit_adaptive(X, k_init=3, k_min=3, k_max=3)
    c = closeness(state, X)
    assert c.shape == (3, 3)
    assert np.allclose(c, c.T) and np.all(np.diag(c) == 0.0)
    logp, lab = component_log_pdf(state, X), hard_assign(state, X)
    i, j = 0, 1
    X1, X2 = lab == i, lab == j
    log_d = logp[X1, j].sum() + logp[X2, i].sum() - logp[X1, i].sum() - logp[X2, j].sum()
    assert c[i, j] == pytest.approx(log_d / (X1.sum() + X2.sum()))
    near = np.argsort(state.means[:, 0])
    assert c[near[0], near[1]] > c[near[0], near[2]]  # the two close blobs are closer than the far ones
    assert c[near[0], near[2]] < -20.0


def test_split_halves_the_spread_along_the_axis_and_merge_matches_moments() -> None:
    state = GMMState(weights=np.array([1.0]), means=np.array([[1.0, 2.0]]),
                     covariances=np.array([[[4.0, 0.0], [0.0, 1.0]]]))
    two = split_kernel(state, 0)
    assert two.n_kernels == 2
    assert np.allclose(two.weights, [0.5, 0.5])
    assert np.allclose(sorted(two.means[:, 0]), [-1.0, 3.0]) and np.allclose(two.means[:, 1], 2.0)
    assert np.allclose(two.covariances, [[[1.0, 0.0], [0.0, 1.0]]] * 2)
    other = split_kernel(state, 0, axis=np.array([0.0, 3.0]))
    assert np.allclose(sorted(other.means[:, 1]), [1.0, 3.0]) and np.allclose(other.covariances[0], np.diag([4, .25]))
    merged = merge_kernels(two, 0, 1)
    mean = two.weights @ two.means
    second = sum(w * (C + np.outer(m, m)) for w, m, C in zip(two.weights, two.means, two.covariances, strict=True))
    assert np.allclose(merged.means[0], mean)
    assert np.allclose(merged.covariances[0], second - np.outer(mean, mean))
    with pytest.raises(ValueError):
        merge_kernels(two, 1, 1)


def test_degenerate_data_fit_with_finite_log_likelihoods() -> None:
    rng = np.random.default_rng(5)
    t = rng.normal(size=(300, 1))
    line = np.hstack([t, 2 * t + 1, -t])  # points on a line in 3-D
    dup = np.repeat(rng.normal(size=(4, 3)), 40, axis=0)  # four points, each 40 times
    same = np.full((25, 2), 3.0)  # one point
    pair = np.array([[0.0, 0.0], [1.0, 1.0]])  # fewer points than min_points
    for X, k_init in ((line, 1), (line, 4), (dup, 1), (dup, 6), (same, 3), (pair, 2)):
        state = fit_adaptive(X, k_init=k_init)
        ll = log_likelihood(state, X)
        assert ll.shape == (X.shape[0],) and np.all(np.isfinite(ll))
        assert np.all(np.isfinite(log_likelihood(state, X + 1.0)))
        assert np.all(np.isfinite(state.covariances)) and np.all(np.linalg.eigvalsh(state.covariances) > 0)
    assert fit_adaptive(dup, k_init=6).n_kernels <= 4
    single = fit_adaptive(np.array([[1.0, 2.0]]))
    assert single.n_kernels == 1 and np.isfinite(log_likelihood(single, np.array([1.0, 2.0])))[0]
    with pytest.raises(ValueError):
        fit_adaptive(np.zeros((0, 2)))


def test_kernels_with_too_few_points_are_dropped() -> None:
    X = np.concatenate([blobs([[0.0, 0.0]], 300, seed=6), [[50.0, 50.0], [50.5, 50.0]]])
    state = fit_adaptive(X, k_init=2, min_points=5)
    assert state.n_kernels == 1
    assert np.all(np.bincount(hard_assign(fit_adaptive(X, k_init=2, min_points=1), X)) >= 1)


def test_bounds_on_the_number_of_kernels() -> None:
    X = np.random.default_rng(7).uniform(0, 10, size=(2000, 1))  # a uniform splits into many kernels
    assert fit_adaptive(X).n_kernels >= 2
    assert fit_adaptive(X, k_max=2).n_kernels <= 2
    two = blobs([[0.0], [0.2]], 200)
    assert fit_adaptive(two, k_init=4, k_min=3).n_kernels >= 3
    with pytest.raises(ValueError):
        fit_adaptive(X, k_min=3, k_max=2)


def test_responsibilities_and_log_likelihood_agree() -> None:
    X = blobs([[0.0, 0.0], [6.0, 0.0]], 100, seed=8)
    state = fit_adaptive(X)
    r = responsibilities(state, X)
    assert r.shape == (200, state.n_kernels) and np.allclose(r.sum(axis=1), 1.0)
    manual = np.log(np.exp(component_log_pdf(state, X)) @ state.weights)
    assert np.allclose(log_likelihood(state, X), manual)
    assert bic(state, X) == pytest.approx(-2 * log_likelihood(state, X).sum() + n_parameters(state) * np.log(200))
    assert n_parameters(state) == (state.n_kernels - 1) + state.n_kernels * (2 + 3)


def test_to_dict_round_trip_gives_identical_log_likelihoods() -> None:
    X = blobs([[0.0, 0.0, 0.0], [8.0, 0.0, 0.0]], 150, seed=9)
    state = fit_adaptive(X)
    back = GMMState.from_dict(json.loads(json.dumps(state.to_dict())))
    assert back == state and back != split_kernel(state, 0)
    assert np.array_equal(log_likelihood(back, X), log_likelihood(state, X))
    model = AdaptiveGMM(k_max=4, seed=3).fit(X)
    again = AdaptiveGMM.from_dict(json.loads(json.dumps(model.to_dict())))
    assert again.params == {"k_max": 4, "seed": 3}
    assert np.array_equal(again.log_likelihood(X), model.log_likelihood(X))


def test_fit_is_deterministic() -> None:
    X = blobs([[0.0, 0.0], [5.0, 1.0], [0.0, 9.0]], 120, seed=10, sd=1.5)
    a, b = fit_adaptive(X, seed=4), fit_adaptive(X, seed=4)
    assert a.to_dict() == b.to_dict()


def test_adaptive_gmm_class() -> None:
    X = blobs([[0.0], [10.0]], 200, seed=11)
    model = AdaptiveGMM(split_threshold=0.5)
    with pytest.raises(RuntimeError):
        model.log_likelihood(X)
    model.fit(X)
    assert model.n_kernels == 2
    assert model.kurtosis(X).shape == (2,) and model.closeness(X).shape == (2, 2)
    with pytest.raises(TypeError):
        AdaptiveGMM(k_maximum=3)


def test_state_validation_and_read_only_arrays() -> None:
    with pytest.raises(ValueError):
        GMMState(weights=np.array([0.5, 0.2]), means=np.zeros((2, 1)), covariances=np.ones((2, 1, 1)))
    with pytest.raises(ValueError):
        GMMState(weights=np.array([1.0]), means=np.zeros((1, 2)), covariances=np.ones((1, 1, 1)))
    state = GMMState(weights=[1.0], means=[[0.0]], covariances=[[[1.0]]])
    with pytest.raises(ValueError):
        state.means[0, 0] = 1.0
    with pytest.raises(ValueError):
        log_likelihood(state, np.zeros((3, 2)))


def test_convolve_is_the_density_of_a_noisy_measurement() -> None:
    """x from a tight 2-D Gaussian, measured with N(0, 0.5^2 I) noise: the convolved mixture explains the
    measurements far better than the mixture of x, and only its covariances change."""
    from skills.gmm import convolve, log_likelihood

    rng = np.random.default_rng(3)
    state = GMMState(weights=np.array([0.3, 0.7]), means=np.array([[0.0, 0.0], [4.0, 0.0]]),
                     covariances=np.stack([0.01 * np.eye(2)] * 2))
    noisy = convolve(state, np.array([0.25, 0.25]))
    np.testing.assert_array_equal(noisy.means, state.means)
    np.testing.assert_array_equal(noisy.weights, state.weights)
    np.testing.assert_allclose(noisy.covariances, 0.26 * np.eye(2)[None].repeat(2, 0))
    x = np.concatenate([rng.normal(0, 0.1, (300, 2)), rng.normal(0, 0.1, (700, 2)) + [4.0, 0.0]])
    z = x + rng.normal(0, 0.5, x.shape)
    assert log_likelihood(noisy, z).mean() > log_likelihood(state, z).mean() + 3.0
    with pytest.raises(ValueError):
        convolve(state, np.array([0.1, 0.1, 0.1]))
    with pytest.raises(ValueError):
        convolve(state, -np.eye(2))
