"""The analytic servo's coarse model (sim/coarse_model.py): exact without errors, wrong in the named ways with them."""

from __future__ import annotations

import numpy as np
import pytest

from actors.servo import HEAD, START
from sim import kinematics as kin
from sim.coarse_model import CoarseModel, feature_jacobian
from sim.hand_plate import POINTS_PALM
from sim.robot import HOME
from skills import moments

F = 120 / np.tan(np.radians(20))  # the servo config's 40 deg lens, 320 x 240
INTRINSICS = (F, F, 160.0, 120.0)
ARM = list(START)
EXACT = CoarseModel(upper_arm_scale=1.0, forearm_scale=1.0, camera_yaw_deg=0.0, depth_factor=1.0,
                    joint_offset_deg=[0.0] * 6)


def _q() -> dict[str, float]:
    return {**HOME, **HEAD, **START}


def project(q: dict[str, float]) -> np.ndarray:
    """(4, 2) image points [px] of the plate's discs in the right eye, by the true kinematics."""
    poses = kin.link_poses(q)
    T_cam_world = np.linalg.inv(poses["eye_right_cam"])
    palm = poses["palm"]
    world = (palm[:3, :3] @ POINTS_PALM.T).T + palm[:3, 3]
    p = (T_cam_world[:3, :3] @ world.T).T + T_cam_world[:3, 3]
    fx, fy, cx, cy = INTRINSICS
    return np.column_stack([cx - fx * p[:, 1] / p[:, 0], cy - fy * p[:, 2] / p[:, 0]])


def numeric_jacobian(name: str, q: dict[str, float], eps: float = 1e-5) -> np.ndarray:
    fn, m = moments.FEATURES[name]
    J = np.zeros((m, len(ARM)))
    for j, a in enumerate(ARM):
        qp, qm = dict(q), dict(q)
        qp[a] += eps
        qm[a] -= eps
        J[:, j] = (fn(project(qp)) - fn(project(qm))) / (2 * eps)
    return J


@pytest.mark.parametrize("name", ["centering", "zoom", "orientation", "perspective"])
def test_without_errors_the_model_gives_the_true_jacobian(name: str) -> None:
    q = _q()
    J = feature_jacobian(moments.FEATURES[name][0], project(q), INTRINSICS, q, ARM, EXACT, "right")
    truth = numeric_jacobian(name, q)
    np.testing.assert_allclose(J, truth, rtol=1e-3, atol=1e-3 * np.abs(truth).max())


def test_depth_error_scales_the_jacobian_and_link_and_camera_errors_distort_it() -> None:
    q = _q()
    fn = moments.FEATURES["centering"][0]
    pts = project(q)
    exact = feature_jacobian(fn, pts, INTRINSICS, q, ARM, EXACT, "right")
    deep = feature_jacobian(fn, pts, INTRINSICS, q, ARM, EXACT.model_copy(update={"depth_factor": 2.0}), "right")
    np.testing.assert_allclose(deep, exact / 2.0, rtol=1e-9)
    coarse = feature_jacobian(fn, pts, INTRINSICS, q, ARM, CoarseModel(), "right")
    rel = np.linalg.norm(coarse * 2.0 - exact) / np.linalg.norm(exact)  # depth error taken out
    assert 0.02 < rel < 0.5  # wrong, but a model of the same robot


@pytest.mark.parametrize("name", ["centering", "zoom", "orientation", "perspective"])
def test_the_coarse_jacobian_points_the_right_way(name: str) -> None:
    # Coarse, not wrong: each row's direction stays close to the truth (the camera error shifts the whole
    # pattern in the image, which must not mix up the points).
    q = _q()
    J = feature_jacobian(moments.FEATURES[name][0], project(q), INTRINSICS, q, ARM, CoarseModel(), "right")
    truth = numeric_jacobian(name, q)
    for row, true_row in zip(J, truth, strict=True):
        cos = row @ true_row / (np.linalg.norm(row) * np.linalg.norm(true_row))
        assert cos > 0.85, (name, cos)
