"""Tests for skills.jacobian: Broyden (eq. 2.15), Correlation (RLS), Direct-inverse, small-motion guard, projector."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skills.jacobian import (
    Broyden,
    BroydenState,
    Correlation,
    DirectInverse,
    JacobianEstimator,
    RlsState,
    estimate,
    init_broyden,
    init_correlation,
    init_direct_inverse,
    inverse,
    null_space_projector,
    state_from_dict,
    update,
    update_broyden,
    update_correlation,
    update_direct_inverse,
)

N_FEATURES, N_JOINTS = 3, 4


def _data(rng: np.random.Generator, n: int, J: np.ndarray, noise: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    dqs = rng.normal(size=(n, J.shape[1]))
    des = dqs @ J.T + noise * rng.normal(size=(n, J.shape[0]))
    return dqs, des


def _weighted_ridge(X: np.ndarray, Y: np.ndarray, lam: float, p0: float, W0: np.ndarray) -> np.ndarray:
    """Batch minimiser of sum_i lam^(t-i) ||y_i - W x_i||^2 + (lam^t / p0) ||W - W0||^2 (rows of X, Y are samples)."""
    t = X.shape[0]
    w = lam ** np.arange(t - 1, -1, -1)
    c = lam**t / p0
    R = (X * w[:, None]).T @ X + c * np.eye(X.shape[1])
    Q = (Y * w[:, None]).T @ X + c * W0
    return np.linalg.solve(R.T, Q.T).T  # Q R^-1 (R symmetric)


def _run(update_fn, state, dqs, des):
    for dq, de in zip(dqs, des, strict=True):
        state = update_fn(state, dq, de)
    return state


# --------------------------------------------------------------------------------------------------------------------
# Broyden
# --------------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("zero_init", [True, False])
def test_broyden_alpha_one_recovers_linear_map_in_n_orthogonal_moves(zero_init: bool) -> None:
    rng = np.random.default_rng(0)
    J_true = rng.normal(size=(N_FEATURES, N_JOINTS))
    J0 = None if zero_init else rng.normal(size=(N_FEATURES, N_JOINTS))
    basis, _ = np.linalg.qr(rng.normal(size=(N_JOINTS, N_JOINTS)))  # columns: orthonormal independent moves
    state = init_broyden(N_FEATURES, N_JOINTS, J0, alpha=1.0)
    for k in range(N_JOINTS):
        dq = 0.05 * (k + 1) * basis[:, k]
        state = update_broyden(state, dq, J_true @ dq)
        assert np.allclose(state.J @ dq, J_true @ dq)  # secant condition after every step
    assert state.n_updates == N_JOINTS
    np.testing.assert_allclose(estimate(state), J_true, atol=1e-12)


def test_broyden_alpha_one_recovers_linear_map_along_joint_axes() -> None:
    J_true = np.arange(12.0).reshape(N_FEATURES, N_JOINTS)
    state = init_broyden(N_FEATURES, N_JOINTS)
    for k in range(N_JOINTS):
        dq = np.zeros(N_JOINTS)
        dq[k] = 0.1
        state = update_broyden(state, dq, J_true @ dq)
    np.testing.assert_allclose(state.J, J_true, atol=1e-12)


def test_broyden_partial_gain_moves_part_way() -> None:
    J_true = np.ones((2, 2))
    state = init_broyden(2, 2, alpha=0.5)
    dq = np.array([1.0, 0.0])
    state = update_broyden(state, dq, J_true @ dq)
    np.testing.assert_allclose(state.J, [[0.5, 0.0], [0.5, 0.0]])


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_features=st.integers(1, 5),
    n_joints=st.integers(1, 6),
    alpha=st.floats(0.05, 1.0),
    n_moves=st.integers(1, 30),
)
def test_broyden_error_never_increases_noise_free(seed, n_features, n_joints, alpha, n_moves) -> None:
    rng = np.random.default_rng(seed)
    J_true = rng.normal(size=(n_features, n_joints))
    state = init_broyden(n_features, n_joints, rng.normal(size=(n_features, n_joints)), alpha=alpha)
    err = np.linalg.norm(state.J - J_true)
    for _ in range(n_moves):
        dq = rng.normal(size=n_joints) * rng.uniform(0.01, 1.0)
        state = update_broyden(state, dq, J_true @ dq)
        new_err = np.linalg.norm(state.J - J_true)
        assert new_err <= err * (1 + 1e-12) + 1e-12
        err = new_err


# --------------------------------------------------------------------------------------------------------------------
# Correlation (RLS on de ≈ J dq)
# --------------------------------------------------------------------------------------------------------------------


def test_correlation_lambda_one_matches_batch_least_squares() -> None:
    rng = np.random.default_rng(1)
    J_true = rng.normal(size=(N_FEATURES, N_JOINTS))
    dqs, des = _data(rng, 40, J_true)
    state = _run(update_correlation, init_correlation(N_FEATURES, N_JOINTS, forgetting=1.0, p0=1e8), dqs, des)
    J_batch = np.linalg.lstsq(dqs, des, rcond=None)[0].T
    np.testing.assert_allclose(estimate(state), J_batch, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("lam", [1.0, 0.95, 0.8])
@pytest.mark.parametrize("p0", [1.0, 1e3])
def test_correlation_matches_exponentially_weighted_batch(lam: float, p0: float) -> None:
    rng = np.random.default_rng(2)
    J_true = rng.normal(size=(N_FEATURES, N_JOINTS))
    J0 = rng.normal(size=(N_FEATURES, N_JOINTS))
    dqs, des = _data(rng, 25, J_true, noise=0.3)
    state = _run(update_correlation, init_correlation(N_FEATURES, N_JOINTS, J0, forgetting=lam, p0=p0), dqs, des)
    np.testing.assert_allclose(state.W, _weighted_ridge(dqs, des, lam, p0, J0), rtol=1e-7, atol=1e-8)
    # P is the inverse of the (weighted, regularised) information matrix R
    w = lam ** np.arange(len(dqs) - 1, -1, -1)
    R = (dqs * w[:, None]).T @ dqs + lam ** len(dqs) / p0 * np.eye(N_JOINTS)
    np.testing.assert_allclose(state.P @ R, np.eye(N_JOINTS), atol=1e-6)


def test_correlation_forgetting_tracks_a_changed_map() -> None:
    rng = np.random.default_rng(3)
    J_a, J_b = rng.normal(size=(2, N_FEATURES, N_JOINTS))
    s_forget = init_correlation(N_FEATURES, N_JOINTS, forgetting=0.8)
    s_keep = init_correlation(N_FEATURES, N_JOINTS, forgetting=1.0)
    for J in (J_a, J_b):
        dqs, des = _data(rng, 60, J, noise=0.0)
        s_forget = _run(update_correlation, s_forget, dqs, des)
        s_keep = _run(update_correlation, s_keep, dqs, des)
    assert np.linalg.norm(s_forget.W - J_b) < 1e-3
    assert np.linalg.norm(s_keep.W - J_b) > 10 * np.linalg.norm(s_forget.W - J_b)


# --------------------------------------------------------------------------------------------------------------------
# Direct-inverse (RLS on dq ≈ H de)
# --------------------------------------------------------------------------------------------------------------------


def test_direct_inverse_lambda_one_matches_batch_least_squares() -> None:
    rng = np.random.default_rng(4)
    J_true = rng.normal(size=(N_FEATURES, N_JOINTS))
    dqs, des = _data(rng, 50, J_true, noise=0.2)
    state = _run(update_direct_inverse, init_direct_inverse(N_FEATURES, N_JOINTS, p0=1e8), dqs, des)
    H_batch = np.linalg.lstsq(des, dqs, rcond=None)[0].T  # (n_joints, n_features)
    assert inverse(state).shape == (N_JOINTS, N_FEATURES)
    assert state.P.shape == (N_FEATURES, N_FEATURES)  # the smaller information matrix
    np.testing.assert_allclose(inverse(state), H_batch, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(estimate(state), np.linalg.pinv(H_batch), rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("lam", [0.9, 1.0])
def test_direct_inverse_matches_exponentially_weighted_batch(lam: float) -> None:
    rng = np.random.default_rng(5)
    J_true = rng.normal(size=(N_FEATURES, N_JOINTS))
    H0 = rng.normal(size=(N_JOINTS, N_FEATURES))
    dqs, des = _data(rng, 30, J_true, noise=0.2)
    state = _run(
        update_direct_inverse, init_direct_inverse(N_FEATURES, N_JOINTS, H0, forgetting=lam, p0=10.0), dqs, des
    )
    np.testing.assert_allclose(state.W, _weighted_ridge(des, dqs, lam, 10.0, H0), rtol=1e-7, atol=1e-8)


def test_direct_inverse_square_map_recovers_inverse() -> None:
    rng = np.random.default_rng(6)
    J_true = rng.normal(size=(3, 3)) + 3 * np.eye(3)
    dqs, des = _data(rng, 20, J_true, noise=0.0)
    state = _run(update_direct_inverse, init_direct_inverse(3, 3, p0=1e10), dqs, des)
    np.testing.assert_allclose(inverse(state), np.linalg.inv(J_true), atol=1e-6)
    np.testing.assert_allclose(estimate(state), J_true, atol=1e-5)


# --------------------------------------------------------------------------------------------------------------------
# Shared behaviour: guard, JSON, protocol, immutability
# --------------------------------------------------------------------------------------------------------------------


def _all_states(min_motion: float = 1e-3):
    rng = np.random.default_rng(7)
    return [
        init_broyden(N_FEATURES, N_JOINTS, rng.normal(size=(N_FEATURES, N_JOINTS)), alpha=0.7, min_motion=min_motion),
        init_correlation(N_FEATURES, N_JOINTS, forgetting=0.9, min_motion=min_motion),
        init_direct_inverse(N_FEATURES, N_JOINTS, forgetting=0.9, min_motion=min_motion),
    ]


@pytest.mark.parametrize("state", _all_states(), ids=["broyden", "correlation", "direct_inverse"])
def test_small_motion_guard_returns_same_state(state) -> None:
    de = np.array([5.0, -3.0, 2.0])  # large feature change (noise) with a tiny motor move
    for dq in (np.zeros(N_JOINTS), np.full(N_JOINTS, 1e-4)):  # ||dq|| = 0 and 2e-4 < 1e-3
        assert update(state, dq, de) is state
    before = state.to_dict()
    moved = update(state, np.full(N_JOINTS, 1e-3), de)  # ||dq|| = 2e-3 >= 1e-3: accepted
    assert moved is not state and moved.n_updates == state.n_updates + 1
    assert state.to_dict() == before  # the old state was not mutated


def test_guard_threshold_is_configurable() -> None:
    dq, de = np.full(N_JOINTS, 0.01), np.ones(N_FEATURES)  # ||dq|| = 0.02
    assert update_broyden(init_broyden(N_FEATURES, N_JOINTS, min_motion=0.05), dq, de).n_updates == 0
    assert update_broyden(init_broyden(N_FEATURES, N_JOINTS, min_motion=0.01), dq, de).n_updates == 1


@pytest.mark.parametrize("state", _all_states(), ids=["broyden", "correlation", "direct_inverse"])
def test_json_round_trip(state) -> None:
    rng = np.random.default_rng(8)
    dqs, des = _data(rng, 5, rng.normal(size=(N_FEATURES, N_JOINTS)))
    state = _run(update, state, dqs, des)
    restored = state_from_dict(json.loads(json.dumps(state.to_dict())))
    assert type(restored) is type(state)
    assert restored.to_dict() == state.to_dict()
    np.testing.assert_array_equal(estimate(restored), estimate(state))
    dq, de = rng.normal(size=N_JOINTS), rng.normal(size=N_FEATURES)
    np.testing.assert_array_equal(estimate(update(restored, dq, de)), estimate(update(state, dq, de)))
    assert type(state).from_dict(state.to_dict()).to_dict() == state.to_dict()


def test_states_are_immutable() -> None:
    J0 = np.zeros((N_FEATURES, N_JOINTS))
    state = init_broyden(N_FEATURES, N_JOINTS, J0)
    J0[0, 0] = 99.0  # caller's array is copied
    assert state.J[0, 0] == 0.0
    with pytest.raises(ValueError):
        state.J[0, 0] = 1.0
    with pytest.raises(AttributeError):
        state.alpha = 0.3  # type: ignore[misc]
    rls = init_correlation(N_FEATURES, N_JOINTS)
    assert not rls.W.flags.writeable and not rls.P.flags.writeable


def test_shape_and_parameter_validation() -> None:
    state = init_broyden(N_FEATURES, N_JOINTS)
    with pytest.raises(ValueError):
        update_broyden(state, np.ones(N_JOINTS + 1), np.ones(N_FEATURES))
    with pytest.raises(ValueError):
        update_broyden(state, np.ones(N_JOINTS), np.ones(N_FEATURES + 1))
    with pytest.raises(ValueError):
        init_correlation(N_FEATURES, N_JOINTS, forgetting=0.0)
    with pytest.raises(ValueError):
        init_broyden(N_FEATURES, N_JOINTS, np.zeros((N_JOINTS, N_FEATURES)))
    with pytest.raises(ValueError):
        update_correlation(init_direct_inverse(N_FEATURES, N_JOINTS), np.ones(N_JOINTS), np.ones(N_FEATURES))
    with pytest.raises(ValueError):
        state_from_dict({"kind": "nope"})


def test_estimator_classes_follow_protocol_and_match_functions() -> None:
    rng = np.random.default_rng(9)
    J_true = rng.normal(size=(N_FEATURES, N_JOINTS))
    dqs, des = _data(rng, 30, J_true, noise=0.0)
    for est in (Broyden(alpha=1.0), Correlation(forgetting=0.99), DirectInverse(forgetting=0.99)):
        assert isinstance(est, JacobianEstimator)
        state = _run(est.update, est.init(N_FEATURES, N_JOINTS), dqs, des)
        assert isinstance(state, BroydenState | RlsState)
        J, H = est.estimate(state), est.inverse(state)
        assert J.shape == (N_FEATURES, N_JOINTS) and H.shape == (N_JOINTS, N_FEATURES)
        assert est.from_dict(state.to_dict()).to_dict() == state.to_dict()
    c = Correlation(forgetting=1.0, p0=1e8)
    state = _run(c.update, c.init(N_FEATURES, N_JOINTS), dqs, des)
    np.testing.assert_allclose(c.estimate(state), J_true, atol=1e-6)
    np.testing.assert_allclose(c.inverse(state), np.linalg.pinv(J_true), atol=1e-5)


# --------------------------------------------------------------------------------------------------------------------
# Null-space projector
# --------------------------------------------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), m=st.integers(1, 5), n=st.integers(1, 7), rank_drop=st.integers(0, 2))
def test_null_space_projector_properties(seed, m, n, rank_drop) -> None:
    rng = np.random.default_rng(seed)
    r = max(min(m, n) - rank_drop, 0)
    J = rng.normal(size=(m, r)) @ rng.normal(size=(r, n)) if r > 0 else np.zeros((m, n))
    P = null_space_projector(J)
    assert P.shape == (n, n)
    scale = max(1.0, np.linalg.norm(J))
    np.testing.assert_allclose(J @ P, 0.0, atol=1e-9 * scale)
    np.testing.assert_allclose(P @ P, P, atol=1e-9)
    np.testing.assert_allclose(P, P.T, atol=1e-12)
    assert round(float(np.trace(P))) == n - np.linalg.matrix_rank(J)
    z = rng.normal(size=n)
    np.testing.assert_allclose(J @ (P @ z), 0.0, atol=1e-9 * scale * max(1.0, np.linalg.norm(z)))
