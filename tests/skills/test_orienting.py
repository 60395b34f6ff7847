"""Approaching and orienting as prioritised image tasks (thesis section 3.1.3): the approach is met exactly, the
orientation as well as the joints left over allow; the step is clipped; blocked joints stay still."""

from __future__ import annotations

import numpy as np
import pytest

from skills.orienting import orienting_step, probe_column


def _problem(seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    J = rng.normal(0.0, 50.0, size=(6, 4))  # [px/rad]
    y = rng.normal(160.0, 5.0, size=6)
    y_star = y + rng.normal(0.0, 3.0, size=6)
    return J, y, y_star


def test_the_approach_is_met_exactly_and_the_orientation_in_what_is_left() -> None:
    J, y, y_star = _problem()
    dq = orienting_step(J, y, y_star, 3, K=10.0, rel=1e-6)
    np.testing.assert_allclose(J[:3] @ dq, (y_star - y)[:3], atol=1e-9)  # the approach: exact (3 of 4 joints)
    # the orientation: the best that the approach's null space (one joint direction n) allows: what is left of
    # its error is orthogonal to what a move along n would do to it
    n = np.linalg.svd(J[:3])[2][-1]
    left = J[3:] @ dq - (y_star - y)[3:]
    assert abs(float((J[3:] @ n) @ left)) < 1e-6 * np.linalg.norm(J[3:] @ n) * np.linalg.norm(left)
    only_approach = np.linalg.pinv(J[:3]) @ (y_star - y)[:3]
    assert np.linalg.norm(J[3:] @ dq - (y_star - y)[3:]) < np.linalg.norm(J[3:] @ only_approach - (y_star - y)[3:])


def test_the_step_is_clipped_and_blocked_joints_stay_still() -> None:
    J, y, y_star = _problem(1)
    full = orienting_step(J, y, y_star, 3, K=10.0)
    short = orienting_step(J, y, y_star, 3, K=0.2 * np.linalg.norm(full))
    assert np.linalg.norm(short) == pytest.approx(0.2 * np.linalg.norm(full))
    np.testing.assert_allclose(short / np.linalg.norm(short), full / np.linalg.norm(full))
    free = np.array([True, False, True, True])
    dq = orienting_step(J, y, y_star, 3, K=10.0, free=free, rel=1e-6)
    assert dq[1] == 0.0
    np.testing.assert_allclose(J[:3] @ dq, (y_star - y)[:3], atol=1e-9)  # three free joints still do the approach


def test_a_probe_column_is_the_feature_change_per_radian() -> None:
    np.testing.assert_allclose(probe_column(np.array([1.0, 2.0]), np.array([1.5, 1.0]), 0.02), [25.0, -50.0])
    with pytest.raises(ValueError):
        probe_column(np.zeros(2), np.ones(2), 0.0)
    with pytest.raises(ValueError):
        orienting_step(np.zeros((6, 4)), np.zeros(6), np.zeros(5), 3, K=1.0)


def test_weights_keep_a_weak_disparity_row_from_being_truncated() -> None:
    """A disparity row 20 times weaker than the others falls under the 10 % truncation: unweighted, the step leaves
    the depth error as it is; weighted (as Table 3.1's [1, 1, 3] scaled to this row), it is met."""
    rng = np.random.default_rng(2)
    J = rng.normal(0.0, 50.0, size=(6, 6))
    J[[2, 5]] *= 0.05  # both points' disparity rows, weak
    y = np.zeros(6)
    y_star = np.array([0.0, 0.0, 1.5, 0.0, 0.0, 1.5])  # only the depth is off
    plain = orienting_step(J, y, y_star, 3, K=10.0)
    assert np.linalg.norm(J @ plain - (y_star - y)) > 1.0
    w = np.array([1.0, 1.0, 20.0, 1.0, 1.0, 20.0])
    weighted = orienting_step(J, y, y_star, 3, K=10.0, weights=w)
    np.testing.assert_allclose(J @ weighted, y_star - y, atol=1e-6)
    with pytest.raises(ValueError):
        orienting_step(J, y, y_star, 3, K=1.0, weights=np.ones(5))


def test_the_rest_posture_moves_only_in_what_both_points_leave_unseen() -> None:
    """Two points of a rigid body: the 6 x 6 Jacobian has rank 5 (the turn about the line through them moves
    neither). The posture task pulls the joints towards rest only along that direction: the features do not move,
    and the posture error shrinks; measured (the direction only the weakest), the same; with five free joints
    nothing is left to it."""
    rng = np.random.default_rng(3)
    U, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    V, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    J = U @ np.diag([200.0, 150.0, 90.0, 60.0, 40.0, 0.0]) @ V.T  # [px/rad]; V[:, 5] unseen
    y = rng.normal(150.0, 5.0, size=6)
    q_err = np.array([np.nan, np.nan, np.nan, np.nan, 0.4, -0.3])  # the wrist 0.4 and -0.3 rad from rest
    dq = orienting_step(J, y, y, 3, 0.5, posture_error=q_err)
    assert np.linalg.norm(J @ dq) < 1e-9  # the points stay where they are
    assert np.linalg.norm(dq) > 1e-3 and abs(np.dot(dq, V[:, 5])) == pytest.approx(np.linalg.norm(dq))
    err = np.nan_to_num(q_err)
    assert np.linalg.norm(np.where(np.isnan(q_err), 0.0, err + dq)) < np.linalg.norm(err)
    noisy = U @ np.diag([200.0, 150.0, 90.0, 60.0, 40.0, 5.0]) @ V.T  # measured: the unseen turn is the weakest
    dq_noisy = orienting_step(noisy, y, y, 3, 0.5, posture_error=q_err)
    assert abs(np.dot(dq_noisy, V[:, 5])) == pytest.approx(np.linalg.norm(dq_noisy)) and np.linalg.norm(dq_noisy) > 1e-3
    five = np.ones(6, dtype=bool)
    five[0] = False  # one joint blocked: five left for five degrees of freedom, none for the posture
    assert np.allclose(orienting_step(J, y, y, 3, 0.5, free=five, posture_error=q_err), 0.0)
