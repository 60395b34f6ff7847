"""sim.kinematics: MDH basics, known poses, the thesis' IK relation, head-arm transform, gaze (pure numpy)."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from sim import kinematics as k
from sim.params import ARM_JOINTS, DEFAULT, HEAD_JOINTS, with_baseline

REPO = Path(__file__).resolve().parents[2]
RNG = np.random.default_rng(1234)


def arm_limits():
    rows = DEFAULT.arm.joints()
    return np.array([r.lower for r in rows]), np.array([r.upper for r in rows])


def random_arm_q(n: int) -> np.ndarray:
    lo, hi = arm_limits()
    return RNG.uniform(lo, hi, size=(n, 6))


# --------------------------------------------------------------------------------------------- mdh


def test_mdh_zero_is_identity() -> None:
    assert np.allclose(k.mdh(0.0, 0.0, 0.0, 0.0), np.eye(4))


def test_mdh_is_rx_tx_rz_tz() -> None:
    for a, alpha, d, theta in RNG.uniform(-2, 2, size=(20, 4)):
        expected = k.rot_x(alpha) @ k.trans(a, 0, 0) @ k.rot_z(theta) @ k.trans(0, 0, d)
        assert np.allclose(k.mdh(a, alpha, d, theta), expected, atol=1e-12)


def test_mdh_known_transforms() -> None:
    assert np.allclose(k.mdh(0.3, 0, 0, 0), k.trans(0.3, 0, 0))
    # alpha = 90 deg: the new z is the old -y; d moves along it.
    t = k.mdh(0.0, math.pi / 2, 0.5, 0.0)
    assert np.allclose(t[:3, 2], [0, -1, 0])
    assert np.allclose(t[:3, 3], [0, -0.5, 0])
    # theta rotates about the new z
    t = k.mdh(0.0, 0.0, 0.0, math.pi / 2)
    assert np.allclose(t[:3, 0], [0, 1, 0])


def test_quaternion_round_trip() -> None:
    for _ in range(50):
        t = k.rot_z(RNG.uniform(-3, 3)) @ k.rot_y(RNG.uniform(-3, 3)) @ k.rot_x(RNG.uniform(-3, 3))
        q = k.quat_wxyz(t)
        assert q[0] >= 0 and math.isclose(np.linalg.norm(q), 1.0)
        assert np.allclose(k.quat_to_matrix(q)[:3, :3], t[:3, :3], atol=1e-12)
    assert np.allclose(k.quat_wxyz(k.rot_x(math.pi)), [0, 1, 0, 0])


def test_invert() -> None:
    t = k.trans(0.1, -0.2, 0.3) @ k.rot_y(0.7) @ k.rot_x(-0.4)
    assert np.allclose(k.invert(t) @ t, np.eye(4))


# ------------------------------------------------------------------------------------ table values


def test_arm_rows_are_table_a2() -> None:
    rows = DEFAULT.arm.joints()
    a, l1, a1, a2, l2 = 0.0, DEFAULT.arm.l1, DEFAULT.arm.a1, DEFAULT.arm.a2, DEFAULT.arm.l2
    table = [  # a_{i-1}, alpha_{i-1} (deg), d_i, offset (deg), limits (deg)
        (a, 0, 0, 0, -45, 135), (a, 90, 0, 90, -110, 10), (a, 90, l1, 90, -90, 0),
        (a1, 90, 0, 0, -90, 0), (-a2, -90, l2, 90, -90, 90), (a, 90, 0, 0, -45, 45),
    ]
    assert [r.name for r in rows] == list(ARM_JOINTS)
    for r, (ta, talpha, td, toff, lo, hi) in zip(rows, table, strict=True):
        assert (r.a, r.d) == (ta, td)
        assert math.isclose(r.alpha, math.radians(talpha), abs_tol=1e-15)
        assert math.isclose(r.offset, math.radians(toff), abs_tol=1e-15)
        assert math.isclose(r.lower, math.radians(lo), abs_tol=1e-15)
        assert math.isclose(r.upper, math.radians(hi), abs_tol=1e-15)


def test_head_arm_transform_is_app_a2() -> None:
    a_t_1 = np.array([[0, 0, 1, -0.27], [-1, 0, 0, 0], [0, -1, 0, 0.296], [0, 0, 0, 1]], dtype=float)
    assert np.allclose(k.arm0_T_head0(), a_t_1)
    assert np.allclose(k.invert(k.world_T_arm0()) @ k.world_T_head0(), a_t_1)
    # In the world: the head base is 27 cm above the shoulder and 29.6 cm to its left, on the midline.
    shoulder, head = k.world_T_arm0()[:3, 3], k.world_T_head0()[:3, 3]
    assert np.allclose(head - shoulder, [0.0, 0.296, 0.27])
    assert np.allclose(head[:2], DEFAULT.placement.base_position[:2])
    # Pan axis vertical; gaze (x) forward at pan = tilt = 0.
    assert np.allclose(np.abs(k.world_T_head0()[:3, 2]), [0, 0, 1])
    assert np.allclose(k.head_fk([0, 0, 0, 0])["head"][:3, 0], [1, 0, 0])


# -------------------------------------------------------------------------------------- arm poses


def test_arm_zero_hangs_down_with_palm_inward() -> None:
    frames = k.arm_fk(np.zeros(6))
    shoulder = k.world_T_arm0()[:3, 3]
    wrist = frames[5][:3, 3]
    p = DEFAULT.arm
    assert np.allclose(wrist, shoulder + [0, 0, -(p.l1 + p.l2)], atol=1e-12)  # a1 = a2: straight arm
    palm = frames[6]
    assert np.allclose(palm[:3, 1], [0, 0, -1])  # fingers down
    assert np.allclose(-palm[:3, 0], [0, 1, 0])  # palm towards the body (the robot's left: a right arm)
    assert np.allclose(palm[:3, 2], [1, 0, 0])  # thumb forward
    assert np.allclose(frames[7][:3, 3], palm[:3, 3] + palm[:3, :3] @ np.array(DEFAULT.hand.marker_position))


def test_arm_joint_directions() -> None:
    shoulder = k.world_T_arm0()[:3, 3]

    def elbow(q):
        return k.arm_fk(q)[2][:3, 3] - shoulder

    # q1 < 0 swings the arm forward, q2 < 0 lifts it sideways (to the right).
    assert elbow([-0.5, 0, 0, 0, 0, 0])[0] > 0.1
    assert elbow([0, -1.2, 0, 0, 0, 0])[1] < -0.2
    # Elbow flexion (q4 = -90 deg) makes the forearm perpendicular to the upper arm.
    f = k.arm_fk([0, 0, 0, -math.pi / 2, 0, 0])
    upper = f[2][:3, 3] - shoulder
    fore = f[4][:3, 3] - f[3][:3, 3]
    assert abs(np.dot(upper / np.linalg.norm(upper), f[4][:3, 2])) < 1e-9
    assert np.linalg.norm(fore) > 0.25


def test_thesis_wrist_distance_relation() -> None:
    """App. A.3 (B.2): rho^2 = a2^2 + l2^2 + l1^2 + a1^2 + a cos q4 + b sin q4, independent of q1..q3."""
    p = DEFAULT.arm
    a = 2 * (-p.a2 * p.a1 + p.l2 * p.l1)
    b = -2 * (p.l2 * p.a1 + p.a2 * p.l1)
    for q in random_arm_q(50):
        rho = np.linalg.norm(k.arm0_fk(q)[:3, 3])
        expected = p.a2**2 + p.l2**2 + p.l1**2 + p.a1**2 + a * math.cos(q[3]) + b * math.sin(q[3])
        assert math.isclose(rho**2, expected, rel_tol=1e-12)


def test_arm_fk_equals_arm0_fk_in_world() -> None:
    for q in random_arm_q(10):
        assert np.allclose(k.arm_fk(q)[5], k.world_T_arm0() @ k.arm0_fk(q))


def test_arm_fk_shape_errors() -> None:
    with pytest.raises(ValueError):
        k.arm_fk([0.0] * 5)
    with pytest.raises(ValueError):
        k.head_fk([0.0] * 3)


# ------------------------------------------------------------------------------------------- head


def test_head_zero_pose() -> None:
    h = k.head_fk([0, 0, 0, 0])
    head0 = k.world_T_head0()[:3, 3]
    b = DEFAULT.head.baseline
    assert np.allclose(h["eye_left"][:3, 3], head0 + [DEFAULT.head.tilt_offset, b / 2, 0])
    assert np.allclose(h["eye_right"][:3, 3], head0 + [DEFAULT.head.tilt_offset, -b / 2, 0])
    for eye in ("left", "right"):
        cam = h[f"eye_{eye}_cam"]
        # SAPIEN camera convention: looks along +x, +y left, +z up.
        assert np.allclose(cam[:3, :3], np.eye(3), atol=1e-12)
        assert np.allclose(h[f"eye_{eye}"][:3, 0], [1, 0, 0])


def test_head_joint_directions() -> None:
    pan = k.head_fk([0.3, 0, 0, 0])["head"][:3, 0]
    assert pan[1] < 0  # positive pan: look to the robot's right
    tilt = k.head_fk([0, 0.3, 0, 0])["head"][:3, 0]
    assert tilt[2] > 0  # positive tilt: look up
    v = k.head_fk([0, 0, 0.2, 0.2])
    assert v["eye_left"][1, 0] < 0 < v["eye_right"][1, 0]  # positive vergence: both eyes turn inward
    # camera mounts keep "up" up when verging
    assert v["eye_left_cam"][2, 2] > 0.99 and v["eye_right_cam"][2, 2] > 0.99


def test_baseline_is_configurable() -> None:
    h = k.head_fk([0.2, -0.3, 0.1, 0.05], with_baseline(0.12))
    assert math.isclose(np.linalg.norm(h["eye_left"][:3, 3] - h["eye_right"][:3, 3]), 0.12)
    with pytest.raises(ValueError):
        with_baseline(-0.01)


def test_gaze_and_vergence_fixate_a_point() -> None:
    for target in ([0.42, -0.22, 0.80], [1.2, 0.1, 1.3], [0.6, 0.3, 0.9]):
        pan, tilt = k.gaze_angles(target)
        h = k.head_fk([pan, tilt, 0, 0])
        d = np.asarray(target) - h["head"][:3, 3]
        assert np.allclose(h["head"][:3, 0], d / np.linalg.norm(d), atol=1e-9)
        vl, vr = k.vergence_angles(target, [pan, tilt])
        assert vl > 0 and vr > 0
        h = k.head_fk([pan, tilt, vl, vr])
        for eye in ("left", "right"):
            t = h[f"eye_{eye}"]
            d = np.asarray(target) - t[:3, 3]
            assert np.allclose(t[:3, 0], d / np.linalg.norm(d), atol=1e-9)


# -------------------------------------------------------------------------------------- whole robot


def test_link_poses_agree_with_arm_and_head_fk() -> None:
    lo, hi = arm_limits()
    for _ in range(10):
        qa = RNG.uniform(lo, hi)
        qh = [RNG.uniform(-1, 1), RNG.uniform(-1, 0.7), RNG.uniform(0, 0.7), RNG.uniform(0, 0.7)]
        q = {**dict(zip(ARM_JOINTS, qa, strict=True)), **dict(zip(HEAD_JOINTS, qh, strict=True))}
        poses = k.link_poses(q)
        arm = k.arm_fk(qa)
        for i, name in enumerate(["arm_1", "arm_2", "arm_3", "arm_4", "arm_5", "palm"]):
            assert np.allclose(poses[name], arm[i], atol=1e-12)
        assert np.allclose(poses["hand_marker"], arm[7], atol=1e-12)
        for name, t in k.head_fk(qh).items():
            assert np.allclose(poses[name], t, atol=1e-12)


def test_link_poses_unknown_joint() -> None:
    with pytest.raises(KeyError):
        k.link_poses({"elbow": 0.1})


def test_fingers_close_towards_the_palm_and_thumb_opposes_index() -> None:
    palm_inv = k.invert(k.link_poses()["palm"])

    def tips(q):
        return {n: (palm_inv @ np.r_[p, 1])[:3] for n, p in k.fingertip_positions(q).items()}

    open_, closed = tips({}), tips({"index_1": 1.0, "index_2": 1.0, "middle_1": 1.0, "ring_1": 1.0})
    for f in ("index", "middle", "ring"):
        assert closed[f][0] < open_[f][0] - 0.03  # towards the palm side (-x of the palm frame)
    assert open_["thumb"][2] > 0.08  # thumb at rest sticks out on the radial (+z) side
    opposed = tips({"thumb_rot": math.pi / 2, "thumb_1": 0.73, "thumb_2": 0.73,
                    "index_1": 1.05, "index_2": 1.05, "index_3": 1.05})
    assert np.linalg.norm(opposed["thumb"] - opposed["index"]) < 0.015  # a precision grip is possible


def test_kinematics_imports_only_numpy_params_and_rotations() -> None:
    tree = ast.parse((REPO / "sim" / "kinematics.py").read_text())
    mods = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            mods.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            mods.add(node.module or "")
    assert mods <= {"__future__", "collections.abc", "dataclasses", "numpy", "sim.params", "skills"}, mods
    assert "from skills import rotations" in (REPO / "sim" / "kinematics.py").read_text()
