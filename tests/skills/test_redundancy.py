"""Tests for skills.redundancy (Lopes 2006, eqs. 2.4-2.6) on a synthetic planar 3-link arm.

The 'image' I is the end point (x, y); the redundant joint r is the base joint theta1 and the non-redundant
joints n = (theta2, theta3) are solved analytically from (I, r) (elbow-positive branch), or learned by LWR.
"""

import numpy as np
import pytest

from skills import lwr
from skills.redundancy import ComfortCost, MinNormCost, Partition, lwr_map, optimise_redundant

LINKS = np.array([1.0, 0.8, 0.6])
LOWER, UPPER = np.array([-0.6, -0.9, 0.4]), np.array([0.6, 1.3, 2.0])
PART = Partition(n_idx=(1, 2), r_idx=(0,))  # theta = (theta1 = r, theta2, theta3)
I_STAR_THETA = np.array([0.1, 0.3, 1.4])
R0 = np.array([0.55])
R_BOUNDS = (np.array([-0.15]), np.array([0.6]))  # where I* is reachable on the elbow-positive branch


def fk(theta):
    a = np.cumsum(np.asarray(theta, dtype=float), axis=-1)
    return np.stack([(LINKS * np.cos(a)).sum(-1), (LINKS * np.sin(a)).sum(-1)], axis=-1)


def g_true(image, r):
    t1 = float(np.ravel(r)[0])
    d = np.asarray(image, dtype=float) - LINKS[0] * np.array([np.cos(t1), np.sin(t1)])
    c3 = (d @ d - LINKS[1] ** 2 - LINKS[2] ** 2) / (2 * LINKS[1] * LINKS[2])
    t3 = np.arccos(np.clip(c3, -1.0, 1.0))
    t2 = np.arctan2(d[1], d[0]) - np.arctan2(LINKS[2] * np.sin(t3), LINKS[1] + LINKS[2] * np.cos(t3)) - t1
    return np.array([t2, t3])


def dg_true(image, r, h=1e-6):
    r = np.asarray(r, dtype=float)
    return ((g_true(image, r + h) - g_true(image, r - h)) / (2 * h))[:, None]


def test_partition_assemble_split():
    th = PART.assemble(np.array([2.0, 3.0]), np.array([1.0]))
    np.testing.assert_array_equal(th, [1.0, 2.0, 3.0])
    n, r = PART.split(th)
    np.testing.assert_array_equal(n, [2.0, 3.0])
    np.testing.assert_array_equal(r, [1.0])


@pytest.mark.parametrize("cost", [ComfortCost(np.array([0.3, -1.0, 2.0]), np.array([1.0, 2.0, 0.5])), MinNormCost()])
def test_cost_gradients(cost):
    th, h = np.array([0.2, 0.4, -0.7]), 1e-6
    fd = [(cost.value(th + h * e) - cost.value(th - h * e)) / (2 * h) for e in np.eye(3)]
    np.testing.assert_allclose(cost.grad(th), fd, rtol=1e-6)


def _check(res, g_image_err_tol, fraction):
    I_star = fk(I_STAR_THETA)
    assert res.costs[-1] < (1 - fraction) * res.costs[0], res.costs[[0, -1]]
    err = np.linalg.norm(fk(res.theta) - I_star, axis=1)
    assert err.max() < g_image_err_tol, err.max()
    assert np.all(res.r >= R_BOUNDS[0] - 1e-12) and np.all(res.r <= R_BOUNDS[1] + 1e-12)
    return err


def test_comfort_with_analytic_map():
    cost = ComfortCost.from_limits(LOWER, UPPER)
    res = optimise_redundant(
        g_true, dg_true, fk(I_STAR_THETA), R0, cost, step=0.1, iters=100, r_bounds=R_BOUNDS, partition=PART
    )
    assert res.costs.shape == (101,) and res.r.shape == (101, 1) and res.n.shape == (101, 2)
    err = _check(res, 1e-9, 0.9)  # exact g: every iterate reaches I* exactly
    assert err.max() < 1e-9
    assert np.all(np.diff(res.costs) <= 1e-12)  # small step: monotone descent


def test_min_norm_and_tol_stop():
    res = optimise_redundant(
        g_true,
        dg_true,
        fk(I_STAR_THETA),
        R0,
        MinNormCost(),
        step=0.1,
        iters=500,
        r_bounds=R_BOUNDS,
        partition=PART,
        tol=1e-6,
    )
    assert res.converged and res.costs[-1] < res.costs[0]
    assert res.grad_norm[-1] <= 1e-6


def test_clipping_to_bounds():
    # mu far below the lower bound on r: the optimum is on the bound
    cost = ComfortCost(np.array([-3.0, 0.2, 1.2]), np.array([10.0, 0.0, 0.0]))
    res = optimise_redundant(
        g_true, dg_true, fk(I_STAR_THETA), R0, cost, step=0.01, iters=200, r_bounds=R_BOUNDS, partition=PART
    )
    np.testing.assert_allclose(res.r[-1], R_BOUNDS[0])


def test_comfort_with_lwr_learned_map():
    rng = np.random.default_rng(0)
    theta = rng.uniform(LOWER, UPPER, (4000, 3))
    X = np.column_stack([fk(theta), theta[:, :1]])  # inputs (I, r)
    s = lwr.init(3, 2, width=0.15, threshold=1.0)
    for x, y in zip(X, theta[:, 1:], strict=True):
        s = lwr.update(s, x, y)
    g, dg_dr = lwr_map(s, n_image=2)
    cost = ComfortCost.from_limits(LOWER, UPPER)
    res = optimise_redundant(
        g, dg_dr, fk(I_STAR_THETA), R0, cost, step=0.1, iters=100, r_bounds=R_BOUNDS, partition=PART
    )
    _check(res, 0.06, 0.9)  # arm reach 2.4: image error < 2.5 % of reach along the whole path
    ref = optimise_redundant(
        g_true, dg_true, fk(I_STAR_THETA), R0, cost, step=0.1, iters=100, r_bounds=R_BOUNDS, partition=PART
    )
    assert abs(res.r[-1, 0] - ref.r[-1, 0]) < 0.05
