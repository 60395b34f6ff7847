"""A deliberately coarse calibration of the robot, for the ``analytic`` servo baseline only (thesis section 2.4.4).

The thesis' robot was "coarsely calibrated" and its camera too; its analytic Jacobian ``J_i = L_si J_q``
(eq. 2.27) came from that model, and its interaction matrices needed the target's depth, which "has to be fixed a
priori". This module is that model: our own kinematics (:mod:`sim.kinematics`) with the errors named in
:class:`CoarseModel` (link lengths scaled, the camera turned about its vertical image axis, the depth scaled), and
the plate's point model (:mod:`sim.hand_plate`). **No learning or control actor may use it**; only the
``analytic`` servo does, as the baseline the learned estimators are compared with (tests/test_layering.py lists
it as the one exception).

The Jacobian of a feature ``s`` of the image points (``(m,)`` over ``q``, ``(m, n)``): each point's velocity in the
(coarse) camera frame, ``P_dot_k = v + w x (P_k - c)`` for the plate's twist ``(v, w)`` about its centre ``c`` per
joint (the coarse kinematics), projects as ``u_dot = -fx (y_dot - y_n x_dot) / Z^`` and
``v_dot = -fy (z_dot - z_n x_dot) / Z^`` with the *measured* normalised image coordinates (as a visual servo
uses the current features) over the *estimated* depth ``Z^ = depth_factor X_k`` (the depth "fixed a priori");
``ds/d(points)`` by central differences.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from sim import kinematics as kin
from sim.hand_plate import PLATE_CENTRE, POINTS_PALM
from sim.params import DEFAULT, RobotParams


class CoarseModel(BaseModel):
    """The errors of the coarse calibration (defaults: the thesis-like "coarsely calibrated" robot)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    upper_arm_scale: float = Field(1.1, gt=0, description="l1 of the model / the true l1 (+10 %)")
    forearm_scale: float = Field(0.9, gt=0, description="l2 of the model / the true l2 (-10 %)")
    camera_yaw_deg: float = Field(5.0, description="the model's camera turned about its vertical image axis")
    depth_factor: float = Field(2.0, gt=0, description="estimated depth / the model's depth")
    joint_offset_deg: list[float] = Field(default_factory=lambda: [3.0, -3.0, 3.0, -3.0, 3.0, -3.0],
                                          description="per arm joint, the model's zero minus the true one (no home "
                                                      "sensor: the thesis' Baltazar lacked one) [deg]")

    def model_q(self, q: Mapping[str, float], joints: Sequence[str]) -> dict[str, float]:
        """The joint values as the model reads them: each arm joint off by its home error."""
        out = dict(q)
        for name, off in zip(joints, self.joint_offset_deg, strict=False):
            out[name] = q[name] + np.radians(off)
        return out

    def params(self, true: RobotParams = DEFAULT) -> RobotParams:
        arm = dataclasses.replace(true.arm, l1=true.arm.l1 * self.upper_arm_scale,
                                  l2=true.arm.l2 * self.forearm_scale)
        return dataclasses.replace(true, arm=arm)


def _cam_pose(poses: Mapping[str, np.ndarray], eye: str, yaw_deg: float) -> np.ndarray:
    # SAPIEN's camera frame: x forward (optical axis), y left, z up: a yaw error turns it about z.
    return poses[f"eye_{eye}_cam"] @ kin.rot_z(np.radians(yaw_deg))


def plate_twists(q: Mapping[str, float], joints: Sequence[str], model: CoarseModel, eye: str,
                 eps: float = 1e-5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """By the coarse model, in its camera frame (x forward, y left, z up) [m]: the plate's centre (3,), its points
    (N, 3), and its twist about the centre per joint (6, n): rows (v, w) per unit joint velocity."""
    params = model.params()
    q = model.model_q(q, joints)

    def plate(qq: Mapping[str, float]) -> np.ndarray:
        poses = kin.link_poses(qq, params)
        return np.linalg.inv(_cam_pose(poses, eye, model.camera_yaw_deg)) @ poses["palm"]

    def centre(T: np.ndarray) -> np.ndarray:
        return T[:3, :3] @ np.asarray(PLATE_CENTRE) + T[:3, 3]

    T0 = plate(q)
    twist = np.zeros((6, len(joints)))
    for j, name in enumerate(joints):
        qp, qm = dict(q), dict(q)
        qp[name] = q[name] + eps
        qm[name] = q[name] - eps
        Tp, Tm = plate(qp), plate(qm)
        dR = (Tp[:3, :3] - Tm[:3, :3]) / (2 * eps) @ T0[:3, :3].T
        twist[:3, j] = (centre(Tp) - centre(Tm)) / (2 * eps)
        twist[3:, j] = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]]) / 2.0
    points = (T0[:3, :3] @ POINTS_PALM.T).T + T0[:3, 3]
    return centre(T0), points, twist


def feature_jacobian(feature: Callable[[np.ndarray], np.ndarray], points_px: np.ndarray,
                     intrinsics: tuple[float, float, float, float], q: Mapping[str, float],
                     joints: Sequence[str], model: CoarseModel, eye: str, h: float = 1e-3) -> np.ndarray:
    """``ds/dq`` (m, n) of ``feature`` (of the (N, 2) image points [px], in the plate model's point order) by the
    coarse model, see the module docstring. ``intrinsics``: (fx, fy, cx, cy) [px] with ``u = cx - fx y / x``,
    ``v = cy - fy z / x``."""
    fx, fy, cx, cy = intrinsics
    c, model_points, twist = plate_twists(q, joints, model, eye)
    pts = np.asarray(points_px, dtype=np.float64)
    # The measured points are matched to the model's by the nearest projection about their centroids (the
    # features do not depend on the order, but each point's velocity does; the coarse camera puts the whole
    # pattern tens of pixels off).
    proj = np.column_stack([cx - fx * model_points[:, 1] / model_points[:, 0],
                            cy - fy * model_points[:, 2] / model_points[:, 0]])
    proj, rel = proj - proj.mean(axis=0), pts - pts.mean(axis=0)
    order = [int(np.argmin(np.linalg.norm(proj - p, axis=1))) for p in rel]
    d_points = np.zeros((2 * len(pts), len(joints)))
    for k, p in enumerate(pts):
        P = model_points[order[k]]
        P_dot = twist[:3] + np.cross(twist[3:].T, P - c).T  # (3, n)
        y_n, z_n = -(p[0] - cx) / fx, -(p[1] - cy) / fy  # measured: P / x = (1, y_n, z_n)
        Z_hat = model.depth_factor * P[0]
        # u = cx - fx y/x: u_dot = -fx (y_dot - y_n x_dot) / x ; v likewise with z
        d_points[2 * k] = -fx * (P_dot[1] - y_n * P_dot[0]) / Z_hat
        d_points[2 * k + 1] = -fy * (P_dot[2] - z_n * P_dot[0]) / Z_hat
    s0 = np.atleast_1d(feature(pts))
    ds_dp = np.zeros((s0.size, 2 * len(pts)))
    for i in range(2 * len(pts)):
        dp = np.zeros(2 * len(pts))
        dp[i] = h
        plus = np.atleast_1d(feature(pts + dp.reshape(-1, 2)))
        minus = np.atleast_1d(feature(pts - dp.reshape(-1, 2)))
        ds_dp[:, i] = (plus - minus) / (2 * h)
    return ds_dp @ d_points
