"""The generated URDF: up to date, loads in SAPIEN with the thesis' limits, agrees with sim.kinematics, drives
hold and move, the eyes see the hand marker. Tests that load SAPIEN are marked ``sim``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from schemas.truth import BodyGeometry
from sim import kinematics as k
from sim import robot as R
from sim import urdf_gen
from sim.params import ALL_JOINTS, ARM_JOINTS, DEFAULT, HAND_JOINTS, HEAD_JOINTS, with_baseline

EXPECTED_LINKS = {
    "torso", "arm_base", "head_base", "neck", "head", "eye_left", "eye_right", "eye_left_cam",
    "eye_right_cam", "arm_1", "arm_2", "arm_3", "arm_4", "arm_5", "palm", "hand_marker", *HAND_JOINTS,
}
TABLE_A2_LIMITS_DEG = [(-45, 135), (-110, 10), (-90, 0), (-90, 0), (-90, 90), (-45, 45)]
A_T_1_CM = np.array([[0, 0, 1, -27], [-1, 0, 0, 0], [0, -1, 0, 29.6], [0, 0, 0, 1]], dtype=float)


# ----------------------------------------------------------------------------------- no SAPIEN needed


def test_committed_urdf_is_up_to_date() -> None:
    """Regenerating reproduces the committed file byte for byte: run `python -m sim.urdf_gen` if not."""
    assert urdf_gen.DEFAULT_URDF.read_bytes() == urdf_gen.to_urdf(DEFAULT).encode("utf-8")


def test_generation_is_deterministic_and_baseline_option(tmp_path) -> None:
    out = tmp_path / "b.urdf"
    assert urdf_gen.main(["--out", str(out), "--baseline", "0.1"]) == 0
    text = out.read_text()
    assert text == urdf_gen.to_urdf(with_baseline(0.1))
    assert "Eye baseline b = 0.1 m" in text
    assert 'xyz="0 0 -0.05"' in text and 'xyz="0 0 0.05"' in text  # eye origins on the tilt axis at -+b/2
    assert text != urdf_gen.DEFAULT_URDF.read_text()


def test_rpy_round_trip() -> None:
    rng = np.random.default_rng(3)
    mats = [k.rot_z(a) @ k.rot_y(b) @ k.rot_x(c) for a, b, c in rng.uniform(-3, 3, size=(30, 3))]
    mats += [k.rot_y(math.pi / 2), k.rot_y(-math.pi / 2) @ k.rot_x(0.3), k.rot_y(math.pi / 2) @ k.rot_z(0.4),
             k.rot_x(math.pi), k.rot_z(math.pi / 2)]
    for m in mats:
        r, p, y = urdf_gen.rpy(m)
        assert np.allclose(k.rot_z(y) @ k.rot_y(p) @ k.rot_x(r), m, atol=1e-12)


def test_motor_tables() -> None:
    assert R.MOTORS == HEAD_JOINTS + ARM_JOINTS + ("m_index", "m_thumb_rot", "m_thumb_close", "m_fingers")
    assert R.TENDONS == {
        "m_index": ["index_1", "index_2", "index_3"],
        "m_thumb_close": ["thumb_1", "thumb_2"],
        "m_fingers": ["middle_1", "middle_2", "ring_1", "ring_2", "little_1", "little_2"],
        "m_thumb_rot": ["thumb_rot"],
    }
    driven = [j for m in R.MOTORS for j in R.MOTOR_JOINTS[m]]
    assert sorted(driven) == sorted(ALL_JOINTS)  # every joint on exactly one motor
    assert set(R.GEAR_RATIOS) == set(R.TENDONS)
    assert set(R.MOTOR_LIMITS) == set(R.MOTORS)
    for name, (lo, hi) in zip(ARM_JOINTS, TABLE_A2_LIMITS_DEG, strict=True):
        assert R.MOTOR_LIMITS[name] == pytest.approx((math.radians(lo), math.radians(hi)), abs=1e-12)
    # tendon mapping clamps to the motor range, then to the joint range
    t = R.motor_joint_targets({"m_fingers": 5.0, "arm_1": -3.0})
    assert t["arm_1"] == pytest.approx(math.radians(-45))
    assert all(t[j] == pytest.approx(math.pi / 2) for j in R.TENDONS["m_fingers"])
    with pytest.raises(KeyError):
        R.motor_joint_targets({"m_toe": 1.0})
    assert set(R.HOME) == set(ALL_JOINTS)
    for j, v in R.HOME.items():
        lo, hi = R.JOINT_LIMITS[j]
        assert lo <= v <= hi, j


def test_robot_geometry() -> None:
    bodies = R.robot_geometry()
    assert all(isinstance(b, BodyGeometry) and b.group == "robot" for b in bodies)
    assert {b.name for b in bodies} == EXPECTED_LINKS == set(R.LINKS)
    by_name = {b.name: b for b in bodies}
    (marker,) = by_name["hand_marker"].shapes
    assert marker.kind == "sphere" and marker.rgba == (0.0, 1.0, 0.0, 1.0)
    assert all(s.rgba == DEFAULT.colours.arm for n in ("arm_1", "arm_3", "arm_5") for s in by_name[n].shapes)
    assert all(s.rgba == DEFAULT.colours.hand for n in HAND_JOINTS for s in by_name[n].shapes)
    for b in bodies:
        for s in b.shapes:
            assert len(s.size) == {"box": 3, "sphere": 1, "capsule": 2, "cylinder": 2}[s.kind]
            assert math.isclose(float(np.linalg.norm(s.quaternion)), 1.0, rel_tol=1e-9)


# ------------------------------------------------------------------------------------------- SAPIEN


@pytest.fixture(scope="module")
def sapien_robot():
    sapien = pytest.importorskip("sapien")
    scene = sapien.Scene()
    scene.set_timestep(1 / 240)
    robot = R.load_robot(scene)
    return scene, robot


def _mat(pose) -> np.ndarray:
    return pose.to_transformation_matrix()


@pytest.mark.sim
def test_names_and_limits(sapien_robot) -> None:
    _, robot = sapien_robot
    assert set(R.link_names(robot)) == EXPECTED_LINKS
    assert sorted(R.joint_names(robot)) == sorted(ALL_JOINTS)
    assert robot.dof == 22
    fixed = {j.name for j in robot.get_joints() if j.type == "fixed"}
    assert {"torso_to_arm_base", "arm_base_to_head_base", "eye_left_cam_mount", "eye_right_cam_mount",
            "hand_marker_mount"} <= fixed
    limits = dict(zip(R.joint_names(robot), robot.get_qlimits(), strict=True))
    for name, (lo, hi) in zip(ARM_JOINTS, TABLE_A2_LIMITS_DEG, strict=True):
        assert limits[name][0] == pytest.approx(math.radians(lo), abs=1e-6)
        assert limits[name][1] == pytest.approx(math.radians(hi), abs=1e-6)
    for name in ALL_JOINTS:
        assert tuple(limits[name]) == pytest.approx(R.JOINT_LIMITS[name], abs=1e-6)
    for link in robot.get_links():
        assert link.mass > 0, link.name


@pytest.mark.sim
def test_load_with_another_baseline() -> None:
    sapien = pytest.importorskip("sapien")
    params = with_baseline(0.11)
    assert R.urdf_for(DEFAULT) == urdf_gen.DEFAULT_URDF
    assert R.urdf_for(params).read_text() == urdf_gen.to_urdf(params)
    scene = sapien.Scene()  # keep a reference: an articulation outliving its scene crashes SAPIEN
    robot = R.load_robot(scene, params=params)
    poses = R.link_pose_matrices(robot)
    baseline = np.linalg.norm(poses["eye_left"][:3, 3] - poses["eye_right"][:3, 3])
    assert baseline == pytest.approx(0.11, abs=1e-5)


@pytest.mark.sim
def test_head_arm_transform_in_sapien(sapien_robot) -> None:
    _, robot = sapien_robot
    arm0 = _mat(R.link_by_name(robot, "arm_base").entity_pose)
    head0 = _mat(R.link_by_name(robot, "head_base").entity_pose)
    a_t_1 = A_T_1_CM.copy()
    a_t_1[:3, 3] /= 100.0
    assert np.allclose(k.invert(arm0) @ head0, a_t_1, atol=1e-5)


@pytest.mark.sim
def test_kinematics_matches_sapien(sapien_robot) -> None:
    _, robot = sapien_robot
    names = R.joint_names(robot)
    lim = robot.get_qlimits()
    rng = np.random.default_rng(7)
    try:
        for _ in range(20):
            q = rng.uniform(lim[:, 0], lim[:, 1])
            robot.set_qpos(q.astype(np.float32))
            qd = dict(zip(names, q, strict=True))
            sapien_poses = R.link_pose_matrices(robot)
            expected = dict(k.link_poses(qd))
            arm = k.arm_fk([qd[j] for j in ARM_JOINTS])
            head = k.head_fk([qd[j] for j in HEAD_JOINTS])
            checks = [(n, expected[n]) for n in sapien_poses]
            arm_links = ["arm_1", "arm_2", "arm_3", "arm_4", "arm_5", "palm", "palm", "hand_marker"]
            checks += list(zip(arm_links, arm, strict=True))
            checks += list(head.items())
            for name, t in checks:
                got = sapien_poses[name]
                assert np.abs(got[:3, 3] - t[:3, 3]).max() < 1e-3, name
                assert np.abs(got[:3, :3] - t[:3, :3]).max() < 1e-3, name
    finally:
        R.set_qpos(robot, R.HOME)


@pytest.mark.sim
def test_touch_shapes_and_self_collision(sapien_robot) -> None:
    sapien = pytest.importorskip("sapien")
    _, robot = sapien_robot
    pads = R.touch_shapes(robot)
    assert set(pads) == {"thumb", "index", "middle", "ring", "little", "palm"}
    for sensor, shapes in pads.items():
        link = R.TOUCH_SENSORS[sensor]
        boxes = [s for s in shapes if isinstance(s, sapien.physx.PhysxCollisionShapeBox)]
        if sensor == "palm":  # the palm senses on its pad only, on the palm side (-x)
            assert len(shapes) == 1 and boxes and boxes[0].local_pose.p[0] < 0
        else:  # a fingertip over its whole distal segment, the pulp box (palm side, +y) among them
            assert len(shapes) == len(R.link_by_name(robot, link).get_collision_shapes()) >= 2, sensor
            assert any(b.local_pose.p[1] > 0 for b in boxes), sensor
    for link in robot.get_links():
        for s in link.get_collision_shapes():
            g = s.get_collision_groups()
            assert g[2] & R.ROBOT_IGNORE_GROUP_BIT and g[3] == R.ROBOT_COLLISION_ID


@pytest.mark.sim
def test_holds_home_pose_under_gravity() -> None:
    sapien = pytest.importorskip("sapien")
    scene = sapien.Scene()
    scene.set_timestep(1 / 240)
    robot = R.load_robot(scene)
    for _ in range(240):
        scene.step()
    q = R.qpos_dict(robot)
    for name, v in R.HOME.items():
        assert abs(q[name] - v) < math.radians(1.0), name
    # No drift or oscillation. (Not qvel: PhysX's TGS solver reports a residual joint velocity of a few
    # 0.01 rad/s for a joint held against gravity while its position stays put.)
    q0 = robot.get_qpos().copy()
    for _ in range(60):
        scene.step()
    assert np.abs(robot.get_qpos() - q0).max() < 1e-4


@pytest.mark.sim
def test_each_motor_moves_its_joints() -> None:
    sapien = pytest.importorskip("sapien")
    scene = sapien.Scene()
    scene.set_timestep(1 / 240)
    robot = R.load_robot(scene)
    for motor in R.MOTORS:
        R.set_qpos(robot, R.HOME)
        robot.set_qvel(np.zeros(robot.dof, dtype=np.float32))
        R.set_drive_targets(robot, R.HOME)
        lo, hi = R.MOTOR_LIMITS[motor]
        start = R.HOME[R.MOTOR_JOINTS[motor][0]]
        target = start + 0.4 if start + 0.4 <= hi else start - 0.4
        targets = R.motor_joint_targets({motor: target})
        R.set_drive_targets(robot, targets)
        for _ in range(120):  # 0.5 s
            scene.step()
        q = R.qpos_dict(robot)
        for j, tj in targets.items():
            moved = (q[j] - R.HOME[j]) / (tj - R.HOME[j])
            assert 0.8 < moved < 1.1, (motor, j, moved)
        others = [j for j in ALL_JOINTS if j not in targets]
        assert max(abs(q[j] - R.HOME[j]) for j in others) < math.radians(2.0), motor


@pytest.mark.sim
def test_eyes_see_the_hand_marker_at_home() -> None:
    """The camera mounts follow SAPIEN's convention: at HOME both eyes fixate the green marker, so it is
    at the centre of both images (160 x 120), and the arm, coming from the right shoulder, is in the lower
    right (a camera rolled by 180 deg would see it upper left)."""
    sapien = pytest.importorskip("sapien")
    scene = sapien.Scene()
    scene.set_ambient_light([0.5, 0.5, 0.5])
    scene.add_directional_light([0.3, 0.2, -1.0], [0.7, 0.7, 0.7])
    robot = R.load_robot(scene)
    cams = {}
    for eye in ("left", "right"):
        mount = R.link_by_name(robot, f"eye_{eye}_cam").entity
        cams[eye] = scene.add_mounted_camera(f"eye_{eye}", mount, sapien.Pose(), 160, 120, math.radians(60),
                                             0.01, 10)
    scene.update_render()
    for eye, cam in cams.items():
        cam.take_picture()
        rgb = np.clip(cam.get_picture("Color")[..., :3] * 255, 0, 255).astype(np.uint8)
        green = (rgb[..., 1] > 150) & (rgb[..., 0] < 90) & (rgb[..., 2] < 90)
        assert green.sum() > 5, eye
        ys, xs = np.nonzero(green)
        assert abs(xs.mean() - 80) < 6 and abs(ys.mean() - 60) < 6, (eye, xs.mean(), ys.mean())
        rgb = rgb.astype(np.int32)
        arm = (rgb[..., 2] > rgb[..., 0] + 30) & (rgb[..., 2] > rgb[..., 1] + 10)  # blue-grey
        ys, xs = np.nonzero(arm)
        assert arm.sum() > 100 and xs.mean() > 100 and ys.mean() > 65, (eye, xs.mean(), ys.mean())
