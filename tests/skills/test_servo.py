"""The task-sequencing control law (thesis 2.4.3, eqs. 2.21-2.25) on known linear systems."""

from __future__ import annotations

import numpy as np
import pytest

from skills.servo import Continuity, Gain, Task, converged, pinv, stack_law


def test_pinv_drops_singular_values_below_ten_percent():
    U, _ = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))
    V, _ = np.linalg.qr(np.random.default_rng(1).normal(size=(4, 4)))
    J = U @ np.diag([2.0, 1.0, 0.3]) @ V[:3]  # 0.3 >= 10 % of 2: all kept, the plain pseudo-inverse
    np.testing.assert_allclose(pinv(J), np.linalg.pinv(J), atol=1e-12)
    J_noisy = U @ np.diag([2.0, 1.0, 0.15]) @ V[:3]  # 0.15 < 10 % of 2: treated as zero
    P = pinv(J_noisy)
    np.testing.assert_allclose(P, np.linalg.pinv(U @ np.diag([2.0, 1.0, 0.0]) @ V[:3]), atol=1e-12)
    assert np.linalg.matrix_rank(P) == 2
    assert np.all(pinv(np.zeros((2, 3))) == 0) and pinv(np.zeros((2, 3))).shape == (3, 2)


def test_one_task_decreases_exponentially():
    rng = np.random.default_rng(2)
    J = rng.normal(size=(2, 4))
    e = np.array([3.0, -1.0])
    out = stack_law([Task("t", e, J, Gain(0.5))])
    np.testing.assert_allclose(J @ out.theta_dot, -0.5 * e, atol=1e-12)  # e_dot = -lambda e
    np.testing.assert_allclose(J @ out.projectors[0], 0.0, atol=1e-12)  # its null space only for the rest


def test_a_lower_task_never_disturbs_a_higher_one_and_uses_what_is_left():
    rng = np.random.default_rng(3)
    J1, J2 = rng.normal(size=(2, 5)), rng.normal(size=(2, 5))
    e1, e2 = np.array([1.0, 2.0]), np.array([-4.0, 0.5])
    alone = stack_law([Task("t1", e1, J1)])
    both = stack_law([Task("t1", e1, J1), Task("t2", e2, J2)])
    np.testing.assert_allclose(J1 @ both.theta_dot, J1 @ alone.theta_dot, atol=1e-10)  # task 1 unchanged
    np.testing.assert_allclose(J2 @ both.theta_dot, -e2, atol=1e-10)  # 5 joints: room for both
    P2 = both.projectors[1]
    np.testing.assert_allclose(P2 @ P2, P2, atol=1e-10)  # a projector
    np.testing.assert_allclose(np.vstack([J1, J2]) @ P2, 0.0, atol=1e-10)  # onto the augmented null space


def test_conflicting_tasks_keep_the_priority_order():
    J1 = np.array([[1.0, 0.0]])
    J2 = np.array([[1.0, 1.0], [1.0, -1.0]])  # wants both joints: only the second direction is left
    out = stack_law([Task("t1", [1.0], J1), Task("t2", [2.0, 2.0], J2)])
    assert J1 @ out.theta_dot == pytest.approx([-1.0])
    assert abs((J2 @ out.theta_dot + [2.0, 2.0]).sum()) > 0.1  # task 2 only at best


def test_the_closed_loop_converges_task_by_task_with_sequencing():
    rng = np.random.default_rng(4)
    J = [rng.normal(size=(2, 6)), rng.normal(size=(1, 6))]
    theta = np.zeros(6)
    target = [np.array([0.3, -0.2]), np.array([0.5])]
    dt, stack, added = 0.05, [0], []
    for step in range(400):
        tasks = [Task(f"t{i}", J[i] @ theta - target[i], J[i], Gain(2.0), tol=1e-3) for i in stack]
        if len(stack) < len(J) and converged(tasks):
            stack.append(len(stack))
            added.append(step)
            continue
        theta = theta + dt * stack_law(tasks).theta_dot
    assert added and added[0] > 10  # task 2 joined only after task 1 converged
    assert all(np.linalg.norm(J[i] @ theta - target[i]) < 1e-3 for i in range(2))


def test_continuity_removes_the_jump_when_a_task_joins():
    rng = np.random.default_rng(5)
    J1, J2 = rng.normal(size=(2, 5)), rng.normal(size=(2, 5))
    e1, e2 = np.array([0.1, 0.1]), np.array([5.0, -5.0])
    before = stack_law([Task("t1", e1, J1)]).theta_dot
    after = stack_law([Task("t1", e1, J1), Task("t2", e2, J2)]).theta_dot
    c = Continuity.at_change(2.0, before, after, mu=4.0)
    np.testing.assert_allclose(c.apply(after, 2.0), before)  # continuous at tau
    assert np.linalg.norm(c.apply(after, 3.5) - after) < np.exp(-4.0 * 1.5) * np.linalg.norm(before - after) + 1e-12
    assert np.linalg.norm(before - after) > 1.0  # there was a jump to smooth


def test_adaptive_gain_is_large_near_convergence():
    g = Gain(l0=4.0, linf=0.4, slope=30.0)
    assert g(0.0) == pytest.approx(4.0) and g(10.0) == pytest.approx(0.4, abs=1e-6) and g(0.05) < 4.0
    assert Gain(1.5)(123.0) == 1.5


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match="rows"):
        Task("t", [1.0, 2.0], np.zeros((3, 4)))
    with pytest.raises(ValueError, match="columns"):
        stack_law([Task("a", [1.0], np.zeros((1, 3))), Task("b", [1.0], np.zeros((1, 4)))])


def test_merge_tasks_drives_each_block_at_its_own_rate() -> None:
    from skills.servo import merge_tasks

    rng = np.random.default_rng(3)
    J1, J2 = rng.normal(size=(2, 6)), rng.normal(size=(1, 6))
    t1 = Task("a", np.array([1.0, -2.0]), J1, Gain(2.0), tol=0.1)
    t2 = Task("b", np.array([0.5]), J2, Gain(0.5), tol=0.2)
    full = merge_tasks([t1, t2])
    assert full.J.shape == (3, 6) and full.e.shape == (3,)
    qdot = stack_law([full]).theta_dot
    # One full-rank-in-task-space task: every block decreases exactly at its own gain.
    np.testing.assert_allclose(J1 @ qdot, -2.0 * t1.e, atol=1e-9)
    np.testing.assert_allclose(J2 @ qdot, -0.5 * t2.e, atol=1e-9)


def test_condition_number_is_the_singular_value_ratio_and_capped() -> None:
    from skills.servo import condition_number

    assert condition_number(np.diag([10.0, 2.0, 1.0])) == pytest.approx(10.0)
    assert condition_number(np.array([[1.0, 0.0], [0.0, 0.0]])) == 1e12
    assert condition_number(np.zeros((2, 3))) == 1e12


def test_a_blocked_joint_leaves_the_law_and_is_released_when_the_law_turns_back() -> None:
    from skills.servo import release, without_joints

    rng = np.random.default_rng(5)
    task = Task("a", np.array([1.0, -0.5]), rng.normal(size=(2, 4)), Gain(1.0))
    blocked = np.array([False, True, False, False])
    qdot = stack_law(without_joints([task], blocked)).theta_dot
    assert qdot[1] == 0.0
    np.testing.assert_allclose(task.J @ qdot, -task.e, atol=1e-9)  # the other three joints still do the task
    free = np.array([0.2, -0.3, 0.1, 0.0])
    assert release({1: -1.0}, free) == {1: -1.0}  # still pushing into the limit: stays blocked
    assert release({1: 1.0}, free) == {}  # the law now moves it away: released


def test_equilibrated_rows_make_the_condition_number_unit_free() -> None:
    from skills.servo import condition_number, equilibrated

    J = np.array([[100.0, 0.0, 1.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.0]])
    E = equilibrated(J)
    np.testing.assert_allclose(np.linalg.norm(E[:2], axis=1), 1.0)
    assert np.all(E[2] == 0.0)
    # Rescaling a feature (px -> mm) changes the raw condition number, not the equilibrated one.
    scaled = J[:2] * np.array([[1000.0], [1.0]])
    assert condition_number(scaled) != pytest.approx(condition_number(J[:2]))
    assert condition_number(equilibrated(scaled)) == pytest.approx(condition_number(equilibrated(J[:2])))
