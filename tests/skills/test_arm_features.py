"""skills.arm_features: stereo triangulation with the innate head model, the shoulder as a sphere centre, and the
full-arm SMM (section 2.1.1, Table 2.1) learnt offline from the elbow and hand markers of the simulated arm.

sim.kinematics is the ground truth here (tests only; the robot itself never uses it).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim import kinematics as kin
from sim import robot as rb
from sim.params import DEFAULT
from skills.arm_features import CYAN, fit_sphere_centre, full_arm_features, triangulate
from skills.arm_smm import SequentialSMM
from skills.blobs import DEFAULT_RANGES, rgb_to_hsv

FX = FY = 120.0 / math.tan(math.radians(30.0))  # 320 x 240, 60 deg vertical field of view (BodySim's default)
CX, CY = 160.0, 120.0
B = DEFAULT.head.baseline
ARM = ["arm_1", "arm_2", "arm_3", "arm_4"]
HEAD_T = kin.world_T_head0() @ np.diag([1.0, -1.0, -1.0, 1.0])  # head-base frame: x forward, y left, z up
HEAD_INV = np.linalg.inv(HEAD_T)
ELBOW_T = kin.trans(*DEFAULT.arm.elbow_marker_position)  # the elbow marker in the arm_4 frame


def rz(a: float) -> np.ndarray:
    return kin.rot_z(a)[:3, :3]


def ry(a: float) -> np.ndarray:
    return kin.rot_y(a)[:3, :3]


def model_pixels(p, pan, tilt, vl, vr, offset=0.0) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of head-base point ``p`` in each eye of the innate head model, written out independently."""
    rh = rz(-pan) @ ry(-tilt)
    out = []
    for side, rot in ((1.0, rz(-vl)), (-1.0, rz(vr))):
        c = rz(-pan) @ [offset, 0.0, 0.0] + rh @ [0.0, side * B / 2.0, 0.0]
        x, y, z = (rh @ rot).T @ (np.asarray(p) - c)
        out.append(np.array([CX - FX * y / x, CY - FY * z / x]))
    return out[0], out[1]


def head_point(world: np.ndarray) -> np.ndarray:
    return (HEAD_INV @ np.array([*world, 1.0]))[:3]


def project(cam: np.ndarray, world: np.ndarray) -> np.ndarray:
    x, y, z = (np.linalg.inv(cam) @ np.array([*world, 1.0]))[:3]
    return np.array([CX - FX * y / x, CY - FY * z / x])


# ------------------------------------------------------------------------------------------- triangulate


def test_triangulate_synthetic_rays_exactly() -> None:
    rng = np.random.default_rng(0)
    for offset in (0.0, 0.15):
        for _ in range(50):
            p = np.array([rng.uniform(0.3, 1.0), rng.uniform(-0.4, 0.4), rng.uniform(-0.5, 0.2)])
            pan, tilt = rng.uniform(-0.5, 0.5, 2)
            vl, vr = rng.uniform(0.0, 0.3, 2)
            ul, ur = model_pixels(p, pan, tilt, vl, vr, offset)
            got = triangulate(pan, tilt, vl, vr, ul, ur, FX, FY, CX, CY, B, eye_offset=offset)
            assert got.shape == (3,)
            np.testing.assert_allclose(got, p, atol=1e-9)


def test_triangulate_conventions_and_batches() -> None:
    # Gaze right (pan > 0) and up (tilt > 0), eyes verged symmetrically on a point 0.5 m away, seen at the centre.
    d, pan, tilt = 0.5, 0.3, 0.2
    v = math.atan2(B / 2.0, d)
    p = triangulate(pan, tilt, v, v, (CX, CY), (CX, CY), FX, FY, CX, CY, B)
    np.testing.assert_allclose(p, d * (rz(-pan) @ ry(-tilt) @ [1.0, 0.0, 0.0]), atol=1e-12)
    assert p[0] > 0 and p[1] < 0 and p[2] > 0  # forward, to the right, up
    # A pixel right of / below the centre in both eyes is further right / lower.
    q = triangulate(0.0, 0.0, v, v, (CX + 10, CY + 10), (CX + 10, CY + 10), FX, FY, CX, CY, B)
    assert q[1] < 0 and q[2] < 0
    # Batched input gives the per-row answers.
    pans = np.array([0.0, 0.3, -0.2])
    batch = triangulate(pans, tilt, v, v, np.full((3, 2), (CX, CY)), (CX, CY), FX, FY, CX, CY, B)
    assert batch.shape == (3, 3)
    for row, pn in zip(batch, pans, strict=True):
        np.testing.assert_allclose(row, triangulate(pn, tilt, v, v, (CX, CY), (CX, CY), FX, FY, CX, CY, B))


def test_triangulate_the_real_head() -> None:
    """Markers projected by sim.kinematics into the simulated eyes (head fixating the hand, then looking a bit
    away): exact with the real tilt-axis offset (0.15 m); ignoring it shifts the point by exactly 15 cm."""
    rng = np.random.default_rng(1)
    errors0, errors = [], []
    for _ in range(20):
        q = {**rb.HOME}
        for j in ARM:
            lo, hi = rb.JOINT_LIMITS[j]
            q[j] = float(np.clip(rb.HOME[j] + rng.uniform(-0.3, 0.3), lo, hi))
        poses = kin.link_poses(q)
        hand = poses["hand_marker"][:3, 3]
        pan, tilt = kin.gaze_angles(hand)
        vl, vr = kin.vergence_angles(hand, (pan, tilt))
        pan, tilt = pan + rng.uniform(-0.05, 0.05), tilt + rng.uniform(-0.05, 0.05)
        eyes = kin.head_fk([pan, tilt, vl, vr])
        for world in (hand, (poses["arm_4"] @ ELBOW_T)[:3, 3]):
            ul, ur = project(eyes["eye_left_cam"], world), project(eyes["eye_right_cam"], world)
            true = head_point(world)
            args = (pan, tilt, vl, vr, ul, ur, FX, FY, CX, CY, B)
            errors.append(np.linalg.norm(triangulate(*args, eye_offset=DEFAULT.head.tilt_offset) - true))
            errors0.append(np.linalg.norm(triangulate(*args) - true))
    assert max(errors) < 1e-9
    np.testing.assert_allclose(errors0, DEFAULT.head.tilt_offset, atol=1e-9)


# ---------------------------------------------------------------------------------------------- shoulder


def test_fit_sphere_centre() -> None:
    rng = np.random.default_rng(2)
    centre, radius = np.array([0.1, -0.3, -0.2]), 0.28
    dirs = rng.normal(size=(200, 3)) * [1.0, 1.0, 0.3] + [0.0, 0.0, -1.0]  # a cap of the sphere, as babbling gives
    pts = centre + radius * dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    c, r = fit_sphere_centre(pts)
    np.testing.assert_allclose(c, centre, atol=1e-10)
    assert r == pytest.approx(radius, abs=1e-10)
    c, r = fit_sphere_centre(pts + rng.normal(scale=0.002, size=pts.shape))  # 2 mm noise
    assert np.linalg.norm(c - centre) < 0.01 and abs(r - radius) < 0.01
    with pytest.raises(ValueError):
        fit_sphere_centre(pts[:3])


def test_cyan_is_no_other_colour() -> None:
    rgb = np.array([[[0, 255, 255], [0, 200, 200], [0, 255, 0], [int(0.35 * 255), int(0.45 * 255), 153]]],
                   np.uint8)  # cyan (lit, shaded), the hand marker, the blue-grey arm
    h, s, v = (rgb_to_hsv(rgb)[0, :, i].astype(int) for i in range(3))
    inside = (CYAN.lo_hsv[0] <= h) & (h <= CYAN.hi_hsv[0]) & (s >= CYAN.lo_hsv[1]) & (v >= CYAN.lo_hsv[2])
    assert inside.tolist() == [True, True, False, False]
    assert CYAN in DEFAULT_RANGES  # the eyes report the elbow marker
    for other in DEFAULT_RANGES:
        if other is not CYAN:
            assert not other.lo_hsv[0] <= 90 <= other.hi_hsv[0], other.name


# -------------------------------------------------------------------------------------------- full-arm SMM


def babbling(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` postures: arm_1..arm_4 uniform in HOME +/- 0.3 rad within the joint limits, the rest at HOME.
    Returns joints ``(n, 4)`` rad, elbow and hand markers ``(n, 3)`` m in the head-base frame."""
    lo = np.array([max(rb.HOME[j] - 0.3, rb.JOINT_LIMITS[j][0]) for j in ARM])
    hi = np.array([min(rb.HOME[j] + 0.3, rb.JOINT_LIMITS[j][1]) for j in ARM])
    q = np.random.default_rng(seed).uniform(lo, hi, (n, 4))
    elbow, hand = np.empty((n, 3)), np.empty((n, 3))
    for i, qi in enumerate(q):
        poses = kin.link_poses({**rb.HOME, **dict(zip(ARM, qi, strict=True))})
        elbow[i] = (HEAD_INV @ poses["arm_4"] @ ELBOW_T)[:3, 3]
        hand[i] = (HEAD_INV @ poses["hand_marker"])[:3, 3]
    return q, elbow, hand


def test_full_arm_smm_from_the_markers() -> None:
    """Section 2.1.1: the shoulder found from the elbow's motion, then one 5-unit MLP per joint, sequentially.
    Held-out MSE [deg^2] measured: 3.3e-3, 4.5e-3, 2.8e-2, 2.3e-2 (Table 2.1: 3.6e-2, 3.6e-2, 3.6, 3.6)."""
    q, elbow, hand = babbling(2000, seed=0)
    train, test = slice(0, 1500), slice(1500, None)
    shoulder, radius = fit_sphere_centre(elbow[train])
    np.testing.assert_allclose(shoulder, head_point(kin.world_T_arm0()[:3, 3]), atol=1e-9)
    x, y, z = DEFAULT.arm.elbow_marker_position
    # the marker in frame 3: (a1 + x, -z, y) (x4 = x3, y4 = z3, z4 = -y3); the shoulder: (0, 0, -l1)
    assert radius == pytest.approx(math.hypot(DEFAULT.arm.a1 + x, z, DEFAULT.arm.l1 + y), abs=1e-9)
    feats = full_arm_features(elbow, hand, shoulder)
    assert feats.shape == (2000, 6)
    np.testing.assert_allclose(feats[:, 3:], hand - shoulder)
    smm = SequentialSMM(4, hidden=5).fit(feats[train], q[train])
    mse = smm.mse_per_joint(feats[test], q[test])
    assert np.all(mse < [0.02, 0.02, 0.2, 0.2]), mse


def test_project_inverts_triangulate_through_the_head_model() -> None:
    from skills.arm_features import project
    fx, fy, cx, cy, b = 207.8, 207.8, 160.0, 120.0, 0.07
    p = np.array([0.42, -0.18, -0.31])
    for pan, tilt, vl, vr in ((0.4, -0.9, 0.06, 0.05), (-0.2, 0.1, 0.02, 0.09)):
        uv_l, uv_r = project(p, pan, tilt, vl, vr, fx, fy, cx, cy, b, eye_offset=0.15)
        assert np.all(np.isfinite(uv_l)) and np.all(np.isfinite(uv_r))
        back = triangulate(pan, tilt, vl, vr, uv_l, uv_r, fx, fy, cx, cy, b, eye_offset=0.15)
        np.testing.assert_allclose(back, p, atol=1e-9)
    uv_l, _ = project(-p, 0.0, 0.0, 0.05, 0.05, fx, fy, cx, cy, b)  # behind the eyes
    assert np.all(np.isnan(uv_l))


def test_fixating_gaze_puts_the_point_at_both_image_centres() -> None:
    from skills.arm_features import fixating_gaze, project
    fx, fy, cx, cy, b = 207.8, 207.8, 160.0, 120.0, 0.07
    for p in ([0.45, -0.25, -0.35], [0.5, 0.1, -0.2], [0.3, -0.05, 0.05]):
        pan, tilt, verge = fixating_gaze(p, b, eye_offset=0.15)
        assert 0.0 < verge < math.pi / 2
        uv_l, uv_r = project(np.asarray(p), pan, tilt, verge, verge, fx, fy, cx, cy, b, eye_offset=0.15)
        np.testing.assert_allclose(np.concatenate([uv_l, uv_r]), [cx, cy, cx, cy], atol=1e-4)
    with pytest.raises(ValueError, match="behind the eyes"):
        fixating_gaze([-0.4, 0.0, 0.0], b, eye_offset=0.15)
