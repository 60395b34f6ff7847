"""Local Jacobians per region, the closed-loop grasp servo of thesis Table 3.1 (section 3.1.3).

The plant is a 4-joint arm (yaw, pitch, upper-arm roll, elbow) whose fingertip is seen by two parallel pinhole
cameras 7 cm apart (the robot's baseline), giving the stereo features of :func:`skills.stereo.stereo_features`:
a smooth nonlinear map R^4 -> R^3 (px). Image bounds are not modelled.
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from skills.local_jacobians import (
    GraspServoParams,
    LocalJacobianServo,
    LocalJacobiansState,
    Region,
    control_step,
    init_state,
    mahalanobis,
    metric_for_spacing,
    model_quality,
    select_region,
    start,
    step,
    update_region,
)
from skills.stereo import stereo_features

FOCAL, CX, CY, BASELINE = 500.0, 320.0, 240.0, 0.07  # px, px, px, m
SHOULDER = np.array([0.0, -0.15, -0.25])  # head frame: x forward, y left, z up [m]
L1, L2 = 0.25, 0.25  # upper arm, forearm [m]
SPACING = np.deg2rad(10.0)  # the thesis' distance between region centres
Q0 = np.array([0.4, -0.3, 0.2, -1.4])  # the start, after the open-loop reach [rad]
Q_GOAL = Q0 + np.array([0.2, -0.15, 0.1, 0.25])
W3 = [1.0, 1.0, 3.0]  # disparity row weighted x3 for the inversion (see test_weights_keep_the_weak_disparity_row)


def _rot(axis: int, a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def fingertip(q: np.ndarray) -> np.ndarray:
    """Head-frame fingertip [m]: yaw about z, pitch about y, roll about the upper arm, elbow about y."""
    R = _rot(2, q[0]) @ _rot(1, q[1]) @ _rot(0, q[2])
    return SHOULDER + R @ (np.array([L1, 0.0, 0.0]) + _rot(1, q[3]) @ np.array([L2, 0.0, 0.0]))


def _project(p: np.ndarray, eye_y: float) -> SimpleNamespace:
    return SimpleNamespace(u=CX - FOCAL * (p[1] - eye_y) / p[0], v=CY - FOCAL * p[2] / p[0])


def features(q: np.ndarray) -> np.ndarray:
    """``y = [(u_l+u_r)/2, (v_l+v_r)/2, u_l-u_r]`` [px] of the fingertip."""
    p = fingertip(q)
    y = stereo_features(_project(p, BASELINE / 2), _project(p, -BASELINE / 2))
    assert y is not None
    return y


def true_jacobian(q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    return np.stack([(features(q + h * e) - features(q - h * e)) / (2 * h) for e in np.eye(q.size)], axis=1)


def rough(J: np.ndarray, seed: int, spread: float = 0.3) -> np.ndarray:
    """``J`` with every entry off by a random factor ``1 + spread N(0, 1)``."""
    return J * (1.0 + spread * np.random.default_rng(seed).normal(size=J.shape))


def params(**kw) -> GraspServoParams:
    kw = {"K": 0.02, "E": 1.0, "max_iterations": 200, **kw}
    return GraspServoParams.for_spacing(SPACING, 4, **kw)


def run(state: LocalJacobiansState, q: np.ndarray, q_goal: np.ndarray = Q_GOAL, x_of=None):
    """Close the loop on the synthetic plant; returns the final state, joints and the error per iteration."""
    y_star = features(q_goal)
    errors = []
    while True:
        y = features(q)
        state = step(state, q, y, y_star, None if x_of is None else x_of(q, y))
        errors.append(state.error)
        if state.done:
            return state, q, np.array(errors)
        q = q + state.command


# ---------------------------------------------------------------------------------------------------------------------
# The loop
# ---------------------------------------------------------------------------------------------------------------------


def test_the_plant_is_nonlinear_and_the_start_is_far():
    J0, J1 = true_jacobian(Q0), true_jacobian(Q_GOAL)
    assert np.linalg.norm(J1 - J0) > 0.1 * np.linalg.norm(J0)  # the Jacobian changes by over 10 %
    assert np.linalg.norm(features(Q_GOAL) - features(Q0)) > 100.0  # px
    assert np.linalg.norm(Q_GOAL - Q0) > 2 * SPACING  # crosses regions


@pytest.mark.parametrize("seed", range(5))
def test_converges_from_a_rough_jacobian(seed):
    """Every entry of J0 off by 20 % (1 sigma); about 110 px and 0.37 rad to go, K = 0.02 rad."""
    state, q, errors = run(init_state(params(weights=W3), rough(true_jacobian(Q0), seed, 0.2)), Q0.copy())
    assert state.outcome == "converged", (state.outcome, errors[-5:])
    assert errors[-1] < 1.0
    assert state.iteration <= 30
    assert np.all(np.isfinite(q))
    assert len(state.regions) >= 2 and state.n_created == len(state.regions)


def test_error_falls_linearly_far_from_the_goal():
    """The constant step length K gives a constant image-error decrease per iteration (thesis Fig. 3.2)."""
    state, _, errors = run(init_state(params(step_mode="normalised", E=5.0), true_jacobian(Q0)), Q0.copy())
    assert state.outcome == "converged"
    far = errors[errors > 0.3 * errors[0]]
    t = np.arange(far.size)
    slope, intercept = np.polyfit(t, far, 1)
    residual = far - (slope * t + intercept)
    assert slope < 0.0
    assert 1.0 - residual.var() / far.var() > 0.98  # R^2 of the straight line
    drops = -np.diff(far)
    assert np.all(drops > 0.0) and drops.max() < 2.0 * drops.min()


def test_normalised_step_chatters_at_the_goal_where_the_clipped_one_converges():
    J = true_jacobian(Q0)
    chatter, _, errors = run(init_state(params(step_mode="normalised", E=0.5, max_iterations=150), J), Q0.copy())
    assert chatter.outcome == "unreachable" and chatter.iteration == 150
    tail = errors[-20:]
    assert tail.min() > 0.5 and tail.max() < 0.02 * np.linalg.norm(J, 2)  # stuck within about one step
    clipped, _, _ = run(init_state(params(step_mode="clipped", E=0.5, max_iterations=150), J), Q0.copy())
    assert clipped.outcome == "converged"


def test_visual_selection_state_also_converges():
    """``x = y`` (visual features): regions 20 px apart."""
    p = GraspServoParams(D=np.eye(3) / 20.0**2, C=1.0, K=0.02, E=1.0, weights=W3)
    state, _, _ = run(init_state(p, rough(true_jacobian(Q0), 1, 0.2)), Q0.copy(), x_of=lambda q, y: y)
    assert state.outcome == "converged"
    assert len(state.regions) >= 3 and all(r.x.size == 3 for r in state.regions)


def test_regions_persist_across_episodes_and_the_second_is_not_slower():
    servo = LocalJacobianServo(params(weights=W3))
    first, q, _ = run(servo.init(rough(true_jacobian(Q0), 2, 0.2)), Q0.copy())
    again = servo.start(first)
    assert again.regions is first.regions and again.iteration == 0 and again.outcome == "running"
    assert again.last_theta is None and again.active is None
    second, _, _ = run(again, Q0.copy())
    assert second.outcome == "converged" and second.iteration <= first.iteration
    assert len(second.regions) == len(first.regions)  # the same path: no new region


# ---------------------------------------------------------------------------------------------------------------------
# Regions (step 1)
# ---------------------------------------------------------------------------------------------------------------------


def test_metric_for_spacing():
    D, C = metric_for_spacing(SPACING, 4)
    np.testing.assert_allclose(D, np.eye(4) / SPACING**2)
    assert C == 1.0
    r = Region(x=np.zeros(4), D=D, J=np.zeros((3, 4)))
    assert mahalanobis(np.array([SPACING, 0, 0, 0]), r) == pytest.approx(C)  # one spacing away: the border
    assert metric_for_spacing(SPACING, 4, radius=0.5)[1] == 0.25
    with pytest.raises(ValueError):
        metric_for_spacing(0.0, 4)


def test_new_region_only_beyond_C_and_initialised_from_the_nearest():
    p = params()
    a = Region(x=np.zeros(4), D=p.D, J=np.full((3, 4), 1.0), mq=0.7)
    b = Region(x=np.array([2 * SPACING, 0, 0, 0]), D=p.D, J=np.full((3, 4), 2.0), mq=-0.3)
    inside = np.array([0.9 * SPACING, 0, 0, 0])
    regions, i, created = select_region((a, b), inside, p)
    assert (i, created) == (0, False) and regions == (a, b)

    beyond = np.array([2 * SPACING, 1.1 * SPACING, 0, 0])  # 1.1 spacings from b, more from a
    regions, i, created = select_region((a, b), beyond, p)
    assert created and i == 2 and len(regions) == 3
    new = regions[2]
    np.testing.assert_array_equal(new.x, beyond)
    np.testing.assert_array_equal(new.D, p.D)
    np.testing.assert_array_equal(new.J, b.J)  # from the nearest
    assert new.mq == 0.0 and new.n_updates == 0

    regions, i, created = select_region((), inside, p, J0=np.full((3, 4), 5.0))  # the first region
    assert created and i == 0 and np.all(regions[0].J == 5.0)
    with pytest.raises(ValueError):
        select_region((), inside, p)


def test_region_centres_along_a_path_are_one_spacing_apart():
    p = params()
    regions, _, _ = select_region((), np.zeros(4), p, J0=np.zeros((3, 4)))
    direction = np.array([1.0, 1.0, -1.0, 1.0]) / 2.0
    for s in np.linspace(0.0, 5.0 * SPACING, 501):
        regions, _, _ = select_region(regions, s * direction, p)
    gaps = np.linalg.norm(np.diff([r.x for r in regions], axis=0), axis=1)
    assert len(regions) == 5
    np.testing.assert_allclose(gaps, SPACING, atol=0.011 * SPACING)  # up to one path increment


def test_region_choice_is_by_mahalanobis_not_euclidean_distance():
    J = np.zeros((3, 2))
    wide = Region(x=np.array([1.0, 0.0]), D=np.diag([0.01, 1.0]), J=J)  # long along the first axis
    narrow = Region(x=np.array([-0.5, 0.0]), D=np.diag([4.0, 4.0]), J=J)
    x = np.array([0.0, 0.0])  # Euclidean: 1 to wide, 0.5 to narrow
    assert mahalanobis(x, wide) == pytest.approx(0.01) and mahalanobis(x, narrow) == pytest.approx(1.0)
    p = GraspServoParams(D=np.eye(2), C=10.0)
    _, i, created = select_region((narrow, wide), x, p)
    assert (i, created) == (1, False)


# ---------------------------------------------------------------------------------------------------------------------
# Control law (step 2)
# ---------------------------------------------------------------------------------------------------------------------


def test_control_steps():
    J = true_jacobian(Q0)
    e = np.array([30.0, -20.0, 5.0])
    full = np.linalg.pinv(J) @ e  # all singular values above 10 % here
    n = control_step(J, e, 0.02, "normalised")
    np.testing.assert_allclose(n, 0.02 * full / np.linalg.norm(full))
    np.testing.assert_allclose(control_step(J, e, 0.02, "clipped"), n)  # far: the same
    small = e * 1e-3
    assert np.linalg.norm(control_step(J, small, 0.02, "normalised")) == pytest.approx(0.02)
    np.testing.assert_allclose(control_step(J, small, 0.02, "clipped"), np.linalg.pinv(J) @ small)  # near: full
    with pytest.raises(ValueError):
        control_step(J, e, 0.02, "other")


def test_zero_jacobian_gives_a_zero_finite_step_and_the_singular_outcome():
    dq = control_step(np.zeros((3, 4)), np.array([10.0, 0.0, 0.0]), 0.02, "normalised")
    assert dq.shape == (4,) and np.all(dq == 0.0)
    state = step(init_state(params(), np.zeros((3, 4))), Q0, features(Q0), features(Q_GOAL))
    assert state.outcome == "singular" and state.done
    assert np.all(state.command == 0.0) and np.isfinite(state.error)


def test_rank_deficient_jacobian_is_truncated_not_nan():
    J = np.outer([1.0, 2.0, 0.5], [1.0, 0.0, -1.0, 0.5]) * 100.0 + 1e-9  # rank one plus dust
    dq = control_step(J, np.array([5.0, -3.0, 1.0]), 0.02, "clipped")
    assert np.all(np.isfinite(dq)) and 0.0 < np.linalg.norm(dq) <= 0.02 + 1e-12


def test_weights_keep_the_weak_disparity_row():
    """At this pose the disparity's singular value is under 10 % of the largest: the thesis' truncation drops the
    depth direction and the servo stalls; weighting the disparity row keeps it and the servo converges."""
    q0 = np.array([0.2, -0.2, 0.2, -1.0])
    s = np.linalg.svd(true_jacobian(q0), compute_uv=False)
    assert s[-1] < 0.1 * s[0]
    goal = q0 + np.array([0.2, -0.15, 0.1, 0.25])
    plain, _, errors = run(init_state(params(), true_jacobian(q0)), q0.copy(), goal)
    assert plain.outcome in ("singular", "unreachable") and errors[-1] > 1.0
    weighted, _, _ = run(init_state(params(weights=[1.0, 1.0, 5.0]), true_jacobian(q0)), q0.copy(), goal)
    assert weighted.outcome == "converged"


# ---------------------------------------------------------------------------------------------------------------------
# Model quality and update (step 4)
# ---------------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("mode", ["cosine", "raw"])
def test_mq_is_positive_exactly_when_the_direction_error_is_under_90_degrees(mode):
    p = params(mq_mode=mode)
    predicted = np.array([3.0, 0.0, 0.0])
    for deg in (0, 30, 89, 91, 150, 180):
        a = np.deg2rad(deg)
        observed = 7.0 * np.array([np.cos(a), np.sin(a), 0.0])
        mq = model_quality(0.0, observed, predicted, p)
        assert (mq > 0.0) == (deg < 90), (deg, mq)
    assert model_quality(0.0, np.zeros(3), predicted, p) == 0.0


def test_mq_cosine_is_a_leaky_average_and_raw_is_the_inner_product():
    cos = params(gamma=0.2, gamma_decay=0.8)
    assert model_quality(0.5, [1.0, 0, 0], [2.0, 0, 0], cos) == pytest.approx(0.8 * 0.5 + 0.2 * 1.0)
    raw = params(mq_mode="raw", gamma=0.1, gamma_decay=1.0)  # the thesis' running sum
    assert model_quality(0.5, [1.0, 2.0, 0], [2.0, 1.0, 0], raw) == pytest.approx(0.5 + 0.1 * 4.0)


def test_alpha_is_fast_while_mq_is_negative_and_slow_once_positive():
    p = params()
    J = np.eye(3, 4) * 100.0
    dtheta = np.array([0.01, 0.0, 0.0, 0.0])
    for dy, alpha in ((np.array([-1.0, 0.5, 0.0]), 0.1), (np.array([2.0, 0.5, 0.0]), 0.01)):
        r = update_region(Region(x=np.zeros(4), D=p.D, J=J), dtheta, dy, p)
        assert (r.mq > 0.0) == (alpha == 0.01)
        expected = J + alpha * np.outer(dy - J @ dtheta, dtheta) / (dtheta @ dtheta)
        np.testing.assert_allclose(r.J, expected)
        assert r.n_updates == 1


def test_mq_turns_positive_as_the_servo_learns():
    state, _, _ = run(init_state(params(weights=W3), rough(true_jacobian(Q0), 3, 0.2)), Q0.copy())
    assert state.outcome == "converged"
    assert all(r.mq > 0.0 for r in state.regions if r.n_updates >= 3)


def test_small_motion_guard_returns_the_same_region():
    p = params()
    r = Region(x=np.zeros(4), D=p.D, J=np.ones((3, 4)))
    assert update_region(r, np.full(4, 1e-9), np.ones(3), p) is r


def test_step_updates_the_region_used_with_the_measured_motion():
    p = params()
    J = true_jacobian(Q0)
    s1 = step(init_state(p, J), Q0, features(Q0), features(Q_GOAL))
    assert s1.outcome == "running" and s1.active == 0 and s1.iteration == 1
    moved = Q0 + 0.5 * s1.command  # the arm only did half of it (a joint limit, a lagging drive)
    s2 = step(s1, moved, features(moved), features(Q_GOAL))
    expected = update_region(s1.regions[0], moved - Q0, features(moved) - features(Q0), p)
    np.testing.assert_allclose(s2.regions[0].J, expected.J)
    assert s2.regions[0].n_updates == 1


# ---------------------------------------------------------------------------------------------------------------------
# Outcomes and state
# ---------------------------------------------------------------------------------------------------------------------


def test_lost_features_stop_without_a_command_or_a_stale_update():
    p = params()
    s1 = step(init_state(p, true_jacobian(Q0)), Q0, features(Q0), features(Q_GOAL))
    lost = step(s1, Q0 + s1.command, None, features(Q_GOAL))
    assert lost.outcome == "lost" and np.all(lost.command == 0.0) and np.isnan(lost.error)
    assert lost.regions == s1.regions and lost.last_theta is None
    q = Q0 + 3 * s1.command
    back = step(lost, q, features(q), features(Q_GOAL))  # re-found: no update from the pre-loss sample
    assert back.regions[0] is s1.regions[0] and back.outcome == "running"
    assert step(s1, Q0, np.array([np.nan, 0.0, 0.0]), features(Q_GOAL)).outcome == "lost"


def test_unreachable_after_max_iterations():
    far_away = features(Q0) + np.array([0.0, 0.0, 500.0])  # a disparity of 5 cm from the eyes: out of reach
    state = init_state(params(max_iterations=40), true_jacobian(Q0))
    q = Q0.copy()
    while not state.done:
        state = step(state, q, features(q), far_away)
        q = q + state.command
    assert state.outcome == "unreachable" and state.iteration == 40
    assert np.all(state.command == 0.0) and np.all(np.isfinite(q))


def test_state_round_trips_through_json_and_continues_identically():
    servo = LocalJacobianServo(params(weights=[1.0, 1.0, 2.0], step_mode="normalised"))
    state = servo.init(rough(true_jacobian(Q0), 4))
    q = Q0.copy()
    for _ in range(15):
        state = servo.step(state, q, features(q), features(Q_GOAL))
        q = q + state.command
    d = state.to_dict()
    back = servo.from_dict(json.loads(json.dumps(d)))
    assert back.to_dict() == d
    assert len(back.regions) == len(state.regions) >= 2
    a = servo.step(state, q, features(q), features(Q_GOAL))
    b = servo.step(back, q, features(q), features(Q_GOAL))
    np.testing.assert_array_equal(a.command, b.command)
    np.testing.assert_array_equal(a.regions[a.active].J, b.regions[b.active].J)
    lost = step(state, q, None, features(Q_GOAL))
    assert LocalJacobiansState.from_dict(json.loads(json.dumps(lost.to_dict()))).outcome == "lost"


def test_state_is_frozen_and_validated():
    state = init_state(params(), np.zeros((3, 4)), x0=Q0)
    with pytest.raises(AttributeError):
        state.outcome = "converged"  # type: ignore[misc]
    with pytest.raises(ValueError):
        state.regions[0].J[0, 0] = 1.0
    with pytest.raises(ValueError):
        params(step_mode="fast")
    with pytest.raises(ValueError):
        params(weights=[1.0, -1.0, 1.0])
    with pytest.raises(ValueError):
        init_state(params(), np.zeros((3, 4)), x0=np.zeros(3))  # x of the wrong size for D
    assert start(state).regions is state.regions


def test_a_blocked_joint_is_left_out_and_the_others_reach_the_goal():
    """A joint held at a limit (blocked) gets no command; the redundant others still converge."""
    q, y_star = Q0.copy(), features(Q_GOAL)
    state = init_state(params(weights=W3), true_jacobian(Q0))
    blocked = np.zeros(Q0.size, dtype=bool)
    blocked[0] = True
    moved_0 = 0.0
    for _ in range(200):
        state = step(state, q, features(q), y_star, blocked=blocked)
        if state.done:
            break
        moved_0 += abs(state.command[0])
        q = q + state.command
    assert moved_0 == 0.0
    assert state.outcome == "converged", state.outcome
    with pytest.raises(ValueError, match="blocked"):
        step(state, q, features(q), y_star, blocked=[True])
