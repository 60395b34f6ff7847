"""BodySim: motors, the adaptive grasp and touch, determinism, the eyes against the kinematics, holding.

Physics-only sims (``render=False``) wherever images are not the point; images are 160 x 120.
"""

from __future__ import annotations

import numpy as np
import pytest

from sim import kinematics as kin
from sim import robot as rb
from sim.body_sim import BodySim, BodySimConfig
from sim.world import load_scene

pytestmark = pytest.mark.sim

# The arm raised sideways (arm_2 abducted): the hand hangs beside the table, clear of everything, so the
# motor and grasp tests see no contact with the table.
RAISED = {**rb.HOME, "arm_2": -1.3}
HAND = list(rb.HAND_JOINTS)


@pytest.fixture(scope="module")
def clear_scene():
    """The grasp scene with its table moved to the robot's left, out of the raised hand's way."""
    grasp = load_scene("grasp")
    table = grasp.table.model_copy(update={"center": (0.45, 0.95)})
    return grasp.model_copy(update={"table": table, "demonstrator": grasp.demonstrator.model_copy(
        update={"enabled": False})})


@pytest.fixture
def physics_sim(clear_scene):
    def make(**kw) -> BodySim:
        base = {"scene": "grasp", "demonstrator": False, "render": False, "initial": RAISED}
        return BodySim(BodySimConfig(**{**base, **kw}), scene_config=clear_scene)

    return make


def run(sim: BodySim, ticks: int) -> None:
    for _ in range(ticks):
        sim.step_control()


# ------------------------------------------------------------------------------------------------ motors


def test_every_motor_moves_its_joints_and_only_those(physics_sim) -> None:
    sim = physics_sim()
    run(sim, 15)
    for motor in sim.motor_names:
        i = sim.motor_index[motor]
        lo, hi = rb.MOTOR_LIMITS[motor]
        start = float(sim.target[i])
        goal = start + 0.3 if start + 0.3 <= hi - 0.05 else start - 0.3
        assert lo <= goal <= hi
        q0 = sim.qpos()
        assert sim.apply_command("position", [motor], [goal]) == []
        run(sim, 30)  # 1 s
        q1 = sim.qpos()
        driven = rb.MOTOR_JOINTS[motor]
        for j in driven:
            expected = goal * rb.GEAR_RATIOS.get(motor, {}).get(j, 1.0)
            assert q1[j] == pytest.approx(expected, abs=0.03), f"{motor} moves {j}"
        others = [j for j in q0 if j not in driven]
        moved = {j: round(q1[j] - q0[j], 4) for j in others if abs(q1[j] - q0[j]) > 0.02}
        assert not moved, f"{motor} also moved {moved}"
        pos, target, _ = sim.read_motors()
        assert target[i] == pytest.approx(goal)
        assert pos[i] == pytest.approx(goal, abs=0.03)
        sim.apply_command("position", [motor], [start])  # back, so that every motor starts from RAISED
        run(sim, 30)


def test_clamping_and_velocity_mode(physics_sim) -> None:
    sim = physics_sim()
    hi = rb.MOTOR_LIMITS["head_pan"][1]
    assert sim.apply_command("position", ["head_pan", "m_index"], [hi + 1.0, -0.5]) == ["head_pan", "m_index"]
    assert sim.target[sim.motor_index["head_pan"]] == pytest.approx(hi)
    assert sim.target[sim.motor_index["m_index"]] == 0.0
    with pytest.raises(KeyError):
        sim.apply_command("position", ["no_such_motor"], [0.0])
    with pytest.raises(ValueError):
        sim.apply_command("position", ["head_tilt"], [float("nan")])
    tilt = sim.motor_index["head_tilt"]
    t0 = float(sim.target[tilt])
    sim.apply_command("velocity", ["head_tilt"], [0.6])
    sim.step_control()
    assert sim.target[tilt] == pytest.approx(t0 + 0.6 * sim.config.control_dt)
    sim.step_control()  # a velocity command lasts one control period
    assert sim.target[tilt] == pytest.approx(t0 + 0.6 * sim.config.control_dt)


# ------------------------------------------------------------------------------------- grasp and touch

# Object centre in the palm frame, thumb rotation, and the digits that must touch (sensor names).
GRASPS = {
    "large_sphere": ((-0.073, 0.12, 0.0), 1.5, ("index", "middle", "ring", "little")),
    "box": ((-0.05, 0.115, 0.0), 1.57, ("index", "middle", "ring", "little")),
    "small_sphere": ((-0.036, 0.075, 0.045), 0.6, ("thumb", "index")),
}
DIGIT_JOINTS = {
    "thumb": ["thumb_1", "thumb_2"], "index": ["index_1", "index_2", "index_3"],
    "middle": ["middle_1", "middle_2"], "ring": ["ring_1", "ring_2"], "little": ["little_1", "little_2"],
}


@pytest.mark.parametrize("name", list(GRASPS))
def test_hand_closes_around_each_object_and_fingers_stop_at_contact(physics_sim, name: str) -> None:
    import sapien

    offset, thumb_rot, touching = GRASPS[name]
    sim = physics_sim()
    palm = sim.link_pose("palm")
    centre = (palm @ np.array([*offset, 1.0]))[:3]
    for obj in sim.world.objects:  # the others out of the way; the object held still in the hand
        sim.world.hold(obj)
        if obj != name:
            sim.world.objects[obj].set_pose(sapien.Pose([0.6, 0.3, 0.9]))
    sim.world.objects[name].set_pose(sapien.Pose(centre, kin.quat_wxyz(palm)))
    sim.apply_command("position", ["m_thumb_rot"], [thumb_rot])
    run(sim, 20)
    sim.apply_command("position", ["m_index", "m_thumb_close", "m_fingers"], [np.pi / 2] * 3)
    run(sim, 60)  # 2 s

    touch = dict(zip(sim.sensor_names, sim.read_touch(), strict=True))
    q = sim.qpos()
    for digit in touching:
        assert touch[digit] > sim.config.touch_threshold_n, f"{name}: {digit} does not touch ({touch})"
        # stopped at the object, well short of full flexion although its motor is at pi/2
        assert min(q[j] for j in DIGIT_JOINTS[digit]) < np.pi / 2 - 0.2, f"{name}: {digit} closed through"
    # no digit passes through the object: every joint and fingertip stays outside it
    tips = kin.fingertip_positions(q)
    links = kin.link_poses(q)
    inside = [f"{j} {sim.world.distance_to_surface(name, links[j][:3, 3]):.4f}" for j in HAND
              if sim.world.distance_to_surface(name, links[j][:3, 3]) <= 0.0]
    inside += [f"{d} tip" for d, p in tips.items() if sim.world.distance_to_surface(name, p) <= 0.0]
    assert not inside, f"{name}: inside the object: {inside}"
    # touch is a force, consistent with the controller's view of the distal links
    assert set(touching) <= {s for s, f in touch.items() if f > sim.config.touch_threshold_n}


def test_a_finger_without_contact_closes_fully(physics_sim) -> None:
    sim = physics_sim()
    sim.apply_command("position", ["m_index", "m_fingers"], [np.pi / 2, np.pi / 2])
    run(sim, 45)
    q = sim.qpos()
    for j in DIGIT_JOINTS["index"] + DIGIT_JOINTS["middle"] + DIGIT_JOINTS["little"]:
        assert q[j] == pytest.approx(np.pi / 2, abs=0.05)
    assert np.all(sim.read_touch() == 0.0)


# ------------------------------------------------------------------------------------------ determinism


def _trajectory(seed: int) -> tuple[np.ndarray, np.ndarray]:
    # the default scene's demonstrator plays grasp_carry_release: it moves and carries an object
    sim = BodySim(BodySimConfig(scene="default", seed=seed, render=False, demonstrator=True))
    qs = []
    for k in range(24):
        if k == 3:
            sim.apply_command("position", ["arm_1", "head_pan", "m_fingers"], [-0.4, 0.2, 1.0])
        if k == 10:
            sim.apply_command("velocity", ["arm_4", "head_tilt"], [0.5, -0.3])
        sim.step_control()
        qs.append(sim.read_joints()[1])
    return np.array(qs), sim.truth_poses()[1]


def test_same_seed_and_commands_give_identical_runs_other_seed_other_placement() -> None:
    q_a, poses_a = _trajectory(3)
    q_b, poses_b = _trajectory(3)
    assert np.array_equal(q_a, q_b)
    assert np.array_equal(poses_a, poses_b)
    a = BodySim(BodySimConfig(scene="grasp", seed=3, render=False, demonstrator=False))
    b = BodySim(BodySimConfig(scene="grasp", seed=4, render=False, demonstrator=False))
    moved = [n for n in a.world.objects
             if np.linalg.norm(a.world.object_position(n) - b.world.object_position(n)) > 0.01]
    assert moved, "another seed should place the objects elsewhere"


# -------------------------------------------------------------------------------------------------- eyes


def _project(sim: BodySim, eye: str, point: np.ndarray) -> np.ndarray:
    q = sim.qpos()
    cam = kin.head_fk([q[j] for j in rb.HEAD_JOINTS])[f"eye_{eye}_cam"]
    x, y, z = (np.linalg.inv(cam) @ np.array([*point, 1.0]))[:3]
    fx, fy, cx, cy = sim.intrinsics
    return np.array([cx - fx * y / x, cy - fy * z / x])


def test_eyes_see_the_hand_marker_where_the_kinematics_projects_it() -> None:
    sim = BodySim(BodySimConfig(scene="default", width=160, height=120))
    # HOME verges both eyes on the marker; look a little away so that it is off the image centre
    sim.apply_command("position", ["head_pan", "head_tilt"],
                      [rb.HOME["head_pan"] + 0.1, rb.HOME["head_tilt"] + 0.07])
    run(sim, 20)
    left, right = sim.render_eyes()
    assert left.shape == right.shape == (120, 160, 3) and left.dtype == np.uint8
    assert not np.array_equal(left, right)  # two viewpoints
    q = sim.qpos()
    marker = kin.arm_fk([q[j] for j in rb.ARM_JOINTS])[7][:3, 3]
    np.testing.assert_allclose(marker, sim.link_pose("hand_marker")[:3, 3], atol=2e-3)
    for eye, img in (("left", left), ("right", right)):
        r, g, b = (img[..., i].astype(int) for i in range(3))
        rows, cols = np.nonzero((g > 120) & (r < 80) & (b < 80))
        assert rows.size >= 4, f"{eye}: no green marker pixels"
        seen = np.array([cols.mean() + 0.5, rows.mean() + 0.5])
        expected = _project(sim, eye, marker)
        assert np.linalg.norm(expected - [80, 60]) > 5  # really off-centre
        assert np.linalg.norm(seen - expected) < 3.0, f"{eye}: marker at {seen}, kinematics says {expected}"


def test_truth_geometry_and_poses_cover_robot_world_and_demonstrator() -> None:
    sim = BodySim(BodySimConfig(scene="default", render=False))
    names, pos, quat = sim.truth_poses()
    geometry = sim.truth_geometry()
    assert names == [g.name for g in geometry]
    assert pos.shape == (len(names), 3) and quat.shape == (len(names), 4)
    assert {g.group for g in geometry} == {"robot", "world", "demonstrator"}
    assert {"palm", "table", "small_sphere", "large_sphere", "box"} <= set(names)
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-5)


# -------------------------------------------------------------------------------------------------- hold


def test_holds_without_command_no_drift() -> None:
    sim = BodySim(BodySimConfig(scene="default", render=False, demonstrator=False))
    run(sim, 15)  # settle 0.5 s
    q0 = sim.read_joints()[1]
    run(sim, 60)  # 2 s without a command
    q1 = sim.read_joints()[1]
    assert np.max(np.abs(q1 - q0)) < 2e-3
    _, target, _ = sim.read_motors()
    n = len(rb.HEAD_JOINTS) + len(rb.ARM_JOINTS)
    assert np.allclose(target[:n], [rb.HOME[m] for m in sim.motor_names[:n]], atol=1e-6)


# ---------------------------------------------------------------------------------------------- gestures
# Thesis section 4.3.2: the caregiver's gestures for action-level imitation, and the empty scene (4.3.1).


def _gesture_sim() -> BodySim:
    return BodySim(BodySimConfig(scene="gestures", render=False))


def _azimuth_and_distance(sim: BodySim) -> tuple[float, float]:
    """Where the demonstrator's root stands about the table centre (0 deg on the robot's side, world -x)."""
    d = sim.demonstrator.root[:2, 3] - np.asarray(sim.scene_config.table.center)
    return float(np.degrees(np.arctan2(-d[1], -d[0])) % 360.0), float(np.hypot(*d))


def test_a_gesture_moves_the_demonstrator_there_and_plays_the_script_once() -> None:
    sim = _gesture_sim()
    run(sim, 3)
    script = sim.gesture("wave", 150.0, 1.6)
    assert script is not None and script.name == "wave"
    assert _azimuth_and_distance(sim) == pytest.approx((150.0, 1.6))
    assert sim.last_gesture == ("wave", 150.0, 1.6, sim.sim_time)
    palm0 = sim.demonstrator.palm_transform("r")[:3, 3].copy()
    moved, ticks = [], int(round(script.length / sim.config.control_dt))
    for _ in range(ticks - 3):
        sim.step_control()
        moved.append(np.linalg.norm(sim.demonstrator.palm_transform("r")[:3, 3] - palm0))
    assert sim.demo_playing and max(moved) > 0.3  # the right hand raised and waved
    run(sim, 6)
    assert not sim.demo_playing  # played once, over the script's length
    assert np.linalg.norm(sim.demonstrator.palm_transform("r")[:3, 3] - palm0) < 0.02  # back at rest
    sim.gesture("point", 210.0)  # distance None: the scene's
    assert _azimuth_and_distance(sim) == pytest.approx((210.0, sim.scene_config.demonstrator.distance))


def test_a_gesture_of_no_script_sends_the_demonstrator_out_of_view() -> None:
    sim = _gesture_sim()
    assert sim.gesture(None) is None
    sim.step_control()
    names, pos, _ = sim.truth_poses()
    table = np.array([*sim.scene_config.table.center, sim.scene_config.table.height])
    assert np.linalg.norm(pos[names.index("demo_torso")] - table) > 10.0  # beyond the eyes' far plane
    assert not sim.demo_playing and sim.last_gesture.script is None


def test_an_unknown_or_impossible_gesture_raises_with_nothing_done_or_logged() -> None:
    sim = _gesture_sim()
    run(sim, 2)
    before = sim.snapshot()
    with pytest.raises(KeyError, match="no gesture script 'juggle'.*wave"):
        sim.gesture("juggle")
    with pytest.raises(ValueError, match="small_sphere"):  # the gestures scene's table is empty
        sim.gesture("grasp_carry_release")
    with pytest.raises(ValueError, match="positive distance"):
        sim.gesture("wave", 180.0, -1.0)
    after = sim.snapshot()
    assert len(after["cmd_mode"]) == len(before["cmd_mode"]) == 0 and sim.last_gesture is None
    for k, v in before["state"].items():
        assert np.array_equal(after["state"][k], v, equal_nan=True), k
    with pytest.raises(ValueError, match="no demonstrator"):
        BodySim(BodySimConfig(scene="gestures", render=False, demonstrator=False)).gesture("wave")


def test_restore_after_gestures_is_bit_identical() -> None:
    from sim.body_sim import SnapshotMismatch
    from sim.command_log import MODES

    sim = _gesture_sim()
    for k in range(70):
        if k == 2:
            sim.gesture(None)
        if k == 10:
            sim.gesture("wave", 150.0, 1.6)
        if k == 40:
            sim.gesture("arm_trajectory", 210.0)  # interrupts the wave; the scene's distance
        if k % 10 == 0:
            sim.apply_command("position", ["head_pan", "arm_1"], [0.1 - 0.01 * k / 10, -0.5])
        sim.step_control()
    snap = sim.snapshot()
    gestures = snap["cmd_mode"] == MODES.index("gesture")
    assert gestures.sum() == 3 and {"demo_root", "gesture_play"} <= set(snap["state"])
    assert sim.demo_playing  # snapshot mid-gesture
    again = BodySim.from_snapshot(snap)
    assert again.last_gesture == sim.last_gesture and again.demo_playing
    for _ in range(20):
        sim.step_control()
        again.step_control()
    for k, v in sim.state_arrays().items():
        assert np.array_equal(again.state_arrays()[k], v, equal_nan=True), k
    # without the gestures in the log, the restore cannot reach the state
    keep = ~gestures
    tampered = {**snap, "cmd_tick": snap["cmd_tick"][keep], "cmd_mode": snap["cmd_mode"][keep],
                "cmd_values": snap["cmd_values"][keep]}
    with pytest.raises(SnapshotMismatch, match="demo"):
        BodySim.from_snapshot(tampered)
