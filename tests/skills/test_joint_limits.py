"""Joint-limit avoidance in a servo's null space (skills.joint_limits), alone and in Table 3.1's servo."""

from __future__ import annotations

import numpy as np
import pytest

from skills.joint_limits import LimitAvoidance, avoidance_step, limit_request, null_space_projector, with_limits
from skills.local_jacobians import init_state, step
from tests.skills.test_local_jacobians import Q0, Q_GOAL, W3, features, params, rough, true_jacobian

LOWER, UPPER = np.array([-1.0, -1.0, 0.0]), np.array([1.0, 1.0, 0.1])


def test_the_request_is_zero_inside_and_back_to_the_margin_near_either_end():
    q = np.array([-0.95, 0.0, 0.05])
    assert limit_request(q, LOWER, UPPER, 0.1) == pytest.approx([0.05, 0.0, 0.0])
    assert limit_request(np.array([0.0, 0.97, 0.05]), LOWER, UPPER, 0.1) == pytest.approx([0.0, -0.07, 0.0])
    # a range narrower than two margins asks for its middle
    assert limit_request(np.array([0.0, 0.0, 0.09]), LOWER, UPPER, 0.1)[2] == pytest.approx(-0.04)
    assert not np.any(limit_request(np.zeros(3), LOWER, UPPER, 0.0))
    with pytest.raises(ValueError):
        limit_request(np.zeros(2), LOWER, UPPER, 0.1)


def test_the_projector_leaves_the_features_still():
    J = np.random.default_rng(0).normal(size=(3, 4))
    P = null_space_projector(J)
    assert np.abs(J @ P).max() < 1e-9
    assert P @ P == pytest.approx(P, abs=1e-9)
    assert np.trace(P) == pytest.approx(1.0)  # one redundant joint


def test_the_step_is_in_the_null_space_moves_the_joint_inward_and_is_short():
    J = true_jacobian(Q0)
    lower = np.array([Q0[0] - 0.05, -3.0, -3.0, -3.0])
    upper = np.full(4, 3.0)
    d = avoidance_step(J, Q0, lower, upper, margin=0.15, gain=0.5, K=0.02)
    assert np.linalg.norm(J @ d) < 1e-6 * np.linalg.norm(J) * np.linalg.norm(d) + 1e-9
    assert d[0] > 0.0
    assert np.linalg.norm(d) <= 0.02 + 1e-12
    assert not np.any(avoidance_step(J, Q0, lower - 1.0, upper, 0.15, 0.5, 0.02))  # far from any limit


def _servo(avoid: LimitAvoidance | None) -> tuple[str, np.ndarray, int]:
    state = init_state(params(weights=np.array(W3)), rough(true_jacobian(Q0), 0))
    q, y_star = Q0.copy(), features(Q_GOAL)
    while True:
        state = step(state, q, features(q), y_star, avoid=avoid)
        if state.done:
            return state.outcome, q, state.iteration
        q = q + state.command


def test_the_servo_converges_as_fast_and_ends_farther_from_the_limit():
    """The synthetic 4-joint arm of Table 3.1's tests, its yaw 5 cm-rad above a lower limit: without the
    avoidance the redundancy leaves it in the band; with it the servo reaches the same features in as many
    iterations (+2) with the yaw further in."""
    lower = np.array([Q0[0] - 0.05, -3.0, -3.0, -3.0])
    upper = np.array([3.0, 3.0, 3.0, 0.0])
    plain, q_plain, n_plain = _servo(None)
    avoided, q_avoided, n_avoided = _servo(LimitAvoidance(lower, upper, margin=0.15, gain=0.5))
    assert plain == avoided == "converged"
    assert n_avoided <= n_plain + 2
    assert q_plain[0] < lower[0] + 0.15  # the case the avoidance is for
    assert q_avoided[0] > q_plain[0] + 0.03
    assert np.linalg.norm(features(q_avoided) - features(Q_GOAL)) < 1.0  # E: the same target reached


def test_a_joint_near_its_limit_leaves_the_rest_posture_for_the_margin():
    rest = np.array([np.nan, 0.2, -0.1])  # joint 0 has no rest
    request = np.array([0.05, 0.0, -0.03])  # joints 0 and 2 near a limit
    np.testing.assert_allclose(with_limits(rest, request), [-0.05, 0.2, 0.03])
    np.testing.assert_allclose(with_limits(None, request), [-0.05, np.nan, 0.03])
    with pytest.raises(ValueError):
        with_limits(rest[:2], request)


def test_bad_settings_are_refused():
    with pytest.raises(ValueError):
        LimitAvoidance(np.zeros(2), np.zeros(3), 0.1)
    with pytest.raises(ValueError):
        LimitAvoidance(np.ones(2), np.zeros(2), 0.1)
    with pytest.raises(ValueError):
        LimitAvoidance(np.zeros(2), np.ones(2), -0.1)
