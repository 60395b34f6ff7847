"""The demonstrator: scripts as data (validation), body geometry, and (SAPIEN) placement around the table,
gestures following their keyframes, a grasp that really carries an object, visibility from the robot."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.demonstrator import (
    HAND_JOINTS,
    JOINT_NAMES,
    DemoScriptError,
    Kinematics,
    demo_from_dict,
    demo_names,
    demonstrator_geometry,
    demonstrator_root,
    load_demo,
    pose_library,
)
from sim.world import DemonstratorBody, DemonstratorConfig, load_scene

DT = 1 / 240


def _script(*keyframes: dict, **top) -> dict:
    return {"name": "t", **top, "keyframes": list(keyframes)}


# ---------------------------------------------------------------------------------------------------------
# scripts (no SAPIEN)


def test_shipped_demos_load_and_fit_their_scenes() -> None:
    assert {"wave", "point", "arm_trajectory", "grasp_carry_release"} <= set(demo_names())
    assert "poses" not in demo_names()
    for name in demo_names():
        s = load_demo(name)
        assert s.length > 0 and s.keyframes[0].t == 0.0
    lib = pose_library()
    assert {"rest", "reach_seed", "wave_up", "wave_in", "wave_out"} <= set(lib.arm)
    assert {"open", "power", "precision", "point"} <= set(lib.hand)
    for scene in ("grasp", "default"):
        load_demo("grasp_carry_release", scene=load_scene(scene))
    with pytest.raises(DemoScriptError, match="no object 'small_sphere' in scene 'blocks'") as e:
        load_demo("grasp_carry_release", scene=load_scene("blocks"))
    assert "\n" not in str(e.value)


@pytest.mark.parametrize(
    ("keyframes", "top", "needle"),
    [
        ([{"t": 0, "joints": {"r_elbw": 1.0}}], {}, "unknown joint 'r_elbw' (did you mean 'r_elbow'?)"),
        ([{"t": 0, "joints": {"r_elbow": 3.5}}], {}, "outside its limits"),
        ([{"t": 0, "pose": "wave_upp"}], {}, "unknown arm pose 'wave_upp' (did you mean 'wave_up'?)"),
        ([{"t": 0, "hand": "pinch"}], {}, "unknown hand pose 'pinch'"),
        ([{"t": 1}, {"t": 1}], {}, "times must increase strictly"),
        ([{"t": 0, "event": "grab ball"}], {}, "event must be"),
        ([{"t": 0, "event": "grasp"}], {}, "event must be"),
        ([{"t": 0, "arm": "both", "reach": "ball"}], {}, "needs arm = 'right' or 'left'"),
        ([{"t": 0, "reach": "ball", "reach_point": [0, 0, 1]}], {}, "at most one of"),
        ([{"t": 0, "event": "release"}], {"loop": True}, "looping script cannot"),
        ([{"t": 0, "event": "release"}], {"interpolation": "cubic"}, "minimum_jerk"),
        ([{"t": 0, "pose": "rest", "speed": 2}], {}, "speed"),
        ([{"t": 2}], {"duration": 1.0}, "duration"),
        ([{"t": 0, "pose": "mine"}], {"arm_poses": {"mine": {"elbow": 9.0}}}, "outside its limits"),
        ([{"t": 0, "pose": "mine"}], {"arm_poses": {"mine": {"index_1": 0.1}}}, "unknown joint 'index_1'"),
        ([], {}, "keyframes"),
    ],
)
def test_bad_scripts_give_one_line_errors(keyframes: list, top: dict, needle: str) -> None:
    with pytest.raises(DemoScriptError) as e:
        demo_from_dict(_script(*keyframes, **top), source="bad.toml")
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("demo bad.toml: ")
    assert needle in msg


def test_script_objects_checked_against_scene(tmp_path) -> None:
    grasp = load_scene("grasp")
    s = demo_from_dict(_script({"t": 0, "reach": "smal_sphere"}))
    with pytest.raises(DemoScriptError, match="did you mean 'small_sphere'") as e:
        s.check_scene(grasp)
    assert "\n" not in str(e.value)
    # targets may be reached but not grasped
    blocks = load_scene("blocks")
    demo_from_dict(_script({"t": 0, "reach": "target_1"})).check_scene(blocks)
    with pytest.raises(DemoScriptError, match="no object 'target_1'"):
        demo_from_dict(_script({"t": 0, "event": "grasp target_1"})).check_scene(blocks)
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\n[[keyframes]\n")
    with pytest.raises(DemoScriptError, match="TOML error"):
        load_demo(bad)
    with pytest.raises(DemoScriptError, match="no such file"):
        load_demo("no_such_demo")


def test_script_default_arm_and_local_poses() -> None:
    s = demo_from_dict(
        _script(
            {"t": 0}, {"t": 1, "arm": "right", "pose": "up"}, arm="left", arm_poses={"up": {"elbow": 1.0}}
        )
    )
    assert [k.arm for k in s.keyframes] == ["left", "right"]
    assert s.arm_pose("up") == {"elbow": 1.0}
    assert s.arm_pose("rest") == pose_library().arm["rest"]


def test_body_geometry_and_proportions() -> None:
    bodies = demonstrator_geometry()
    names = [b.name for b in bodies]
    assert len(names) == len(set(names)) and all(n.startswith("demo_") for n in names)
    assert all(b.group == "demonstrator" and b.shapes for b in bodies)
    for side in ("r", "l"):
        for part in ("upper_arm", "forearm", "palm", "thumb_2", "index_3", "middle_2", "ring_2", "little_2"):
            assert f"demo_{side}_{part}" in names
    skin = DemonstratorBody().skin
    by = {b.name: b for b in bodies}
    assert all(s.rgba[:3] == skin for s in by["demo_r_palm"].shapes + by["demo_l_index_3"].shapes)
    assert any(s.rgba[:3] == skin for s in by["demo_head"].shapes)
    # same finger structure as the robot's hand: thumb rotation + 2, index 3, middle/ring/little 2 each
    assert HAND_JOINTS == (
        "thumb_rot",
        "thumb_1",
        "thumb_2",
        "index_1",
        "index_2",
        "index_3",
        "middle_1",
        "middle_2",
        "ring_1",
        "ring_2",
        "little_1",
        "little_2",
    )
    assert len(JOINT_NAMES) == 3 + 2 * (6 + 12)
    # proportions differ from the robot's (sim/params.py: upper arm 0.28 m, forearm 0.26 m, palm 0.09 m)
    body = DemonstratorBody()
    assert body.forearm > 0.26 and body.upper_arm > 0.28 and Kinematics().hand.palm_length > 0.09
    bigger = demonstrator_geometry(DemonstratorBody(hand_scale=1.2))
    palm = next(b for b in bigger if b.name == "demo_r_palm").shapes[0]
    assert palm.size[0] == pytest.approx(1.2 * by["demo_r_palm"].shapes[0].size[0])


def test_elbow_marker_only_when_configured_and_wider_than_the_sleeves() -> None:
    cyan = (0.0, 1.0, 1.0)
    plain = {b.name: b for b in demonstrator_geometry()}
    marked = {b.name: b for b in demonstrator_geometry(DemonstratorBody(elbow_marker=cyan))}
    for side in ("r", "l"):
        assert not any(s.rgba[:3] == cyan for s in plain[f"demo_{side}_forearm"].shapes)
        spheres = [s for s in marked[f"demo_{side}_forearm"].shapes if s.rgba[:3] == cyan]
        assert len(spheres) == 1 and spheres[0].kind == "sphere"
        # centred on the elbow (the forearm link's origin) and wider than the arm's capsules: seen from any side
        assert np.allclose(spheres[0].position, 0.0)
        sleeves = [s.size[0] for s in marked[f"demo_{side}_forearm"].shapes + marked[f"demo_{side}_upper_arm"].shapes
                   if s.kind == "capsule"]
        assert sleeves and spheres[0].size[0] > max(sleeves)
    assert sum(len(b.shapes) for b in marked.values()) == sum(len(b.shapes) for b in plain.values()) + 2


def test_root_placement_around_the_table() -> None:
    scene = load_scene("grasp")
    t = scene.table
    across = demonstrator_root(scene, DemonstratorConfig(azimuth_deg=180))
    # across the table, beyond its far edge, facing -x (the robot at the origin)
    assert across[0, 3] > t.center[0] + t.size[0] / 2 and across[1, 3] == pytest.approx(t.center[1])
    assert np.allclose(across[:3, 0], [-1.0, 0.0, 0.0], atol=1e-9)
    side = demonstrator_root(scene, DemonstratorConfig(azimuth_deg=90, distance=0.8))
    assert np.allclose(side[:3, 3], [t.center[0], t.center[1] - 0.8, 0.0])
    assert np.allclose(side[:3, 0], [0.0, 1.0, 0.0], atol=1e-9)  # faces the table centre
    for az in (120, 150, 210, 240):
        r = demonstrator_root(scene, DemonstratorConfig(azimuth_deg=az))
        to_centre = np.array([t.center[0], t.center[1], 0.0]) - r[:3, 3]
        assert np.allclose(r[:3, 0], to_centre / np.linalg.norm(to_centre), atol=1e-9)
        local = t.to_local(r[:3, 3])
        assert abs(local[0]) > t.size[0] / 2 or abs(local[1]) > t.size[1] / 2  # outside the table top


# ---------------------------------------------------------------------------------------------------------
# SAPIEN


def _setup(scene_name: str = "grasp", seed: int = 0, **demo):
    import sapien

    from sim.demonstrator import Demonstrator
    from sim.world import build_world

    scene = sapien.Scene()
    scene.set_timestep(DT)
    cfg = load_scene(scene_name)
    world = build_world(scene, cfg, seed)
    d = Demonstrator(scene, world, cfg.demonstrator.model_copy(update={"script": None, **demo}))
    return scene, world, d


def _run(scene, d, t0: float, t1: float, every: int = 4) -> float:
    """Step physics from t0 to t1, the demonstrator every ``every`` physics steps."""
    n = int(round((t1 - t0) / DT))
    for i in range(n):
        if i % every == 0:
            d.step(t0 + i * DT)
        scene.step()
    d.step(t1)
    return t1


@pytest.mark.sim
def test_numpy_kinematics_match_sapien_links() -> None:
    scene, world, d = _setup()
    rng = np.random.default_rng(0)
    from sim.demonstrator import joint_limits
    from skills.rotations import quat_to_matrix as matrix_from_quat

    lo = np.array([joint_limits(n)[0] for n in JOINT_NAMES])
    hi = np.array([joint_limits(n)[1] for n in JOINT_NAMES])
    links = {lk.name: lk for lk in d.articulation.links}
    for az in (180.0, 75.0):
        d.set_azimuth(az)
        d.set_joint_positions(dict(zip(JOINT_NAMES, rng.uniform(lo, hi), strict=True)))
        T = d.kin.fk(d.root, d.q)
        for i, name in enumerate(d.kin.link_names):
            pose = links[name].entity_pose
            assert np.allclose(T[i, :3, 3], pose.p, atol=1e-4), name
            assert np.allclose(T[i, :3, :3], matrix_from_quat(pose.q), atol=1e-4), name
    names, pos, quat = d.poses()
    assert (
        names == [b.name for b in d.geometry()]
        and pos.shape == (len(names), 3)
        and quat.shape == (len(names), 4)
    )


@pytest.mark.sim
def test_faces_the_robot_at_180_and_moves_to_other_azimuths() -> None:
    scene, world, d = _setup()
    head = d.link_transform("head")
    to_robot = np.array([0.0, 0.0, head[2, 3]]) - head[:3, 3]
    to_robot /= np.linalg.norm(to_robot)
    assert head[:3, 0] @ to_robot > math.cos(math.radians(5))
    names, pos, _ = d.poses()
    torso = pos[names.index("demo_torso")]
    assert torso[0] > 0.7 and abs(torso[1]) < 1e-6  # across the table (far edge at x = 0.70)
    assert 1.0 < pos[names.index("demo_head")][2] < 1.6
    d.set_azimuth(240.0)
    names, pos, _ = d.poses()
    torso = pos[names.index("demo_torso")]
    c = world.config.table.center
    ang = math.degrees(math.atan2(c[1] - torso[1], c[0] - torso[0])) % 360
    assert ang == pytest.approx(240.0, abs=1e-3)  # the azimuth is also the way it faces
    assert np.allclose(
        d.link_transform("torso")[:3, 0],
        [math.cos(math.radians(240)), math.sin(math.radians(240)), 0],
        atol=1e-6,
    )


@pytest.mark.sim
def test_gesture_follows_its_keyframes() -> None:
    scene, world, d = _setup(azimuth_deg=200.0)
    script = d.play("arm_trajectory", start_time=0.0)
    inv_root = np.linalg.inv(d.root)
    prev = None
    max_jump = 0.0
    checked = 0
    for t in np.arange(0.0, script.length + 0.5, 1 / 60):
        d.step(float(t))
        g = (inv_root @ np.append(d.grasp_point("r"), 1.0))[:3]
        if prev is not None:
            max_jump = max(max_jump, float(np.linalg.norm(g - prev)))
        prev = g
    assert max_jump < 0.03  # smooth: under 1.8 m/s at 60 Hz
    for kf in script.keyframes:
        if kf.reach_local is not None:
            d.step(kf.t)
            g = (inv_root @ np.append(d.grasp_point("r"), 1.0))[:3]
            assert np.allclose(g, kf.reach_local, atol=5e-3), kf.t
            assert d.palm_transform("r")[2, 2] < -0.95  # palm down
            checked += 1
    assert checked >= 24
    # the wave raises the right wrist above the shoulder at the scripted keyframes and returns to rest
    wave = d.play("wave")
    t0 = d.t
    lib = pose_library()
    for kf in wave.keyframes:
        d.step(t0 + kf.t)
        q = d.joint_positions()
        for j, v in lib.arm[kf.pose].items():
            assert q[f"r_{j}"] == pytest.approx(v, abs=1e-9)
        if kf.pose.startswith("wave"):
            assert d.wrist_position("r")[2] > d.link_transform("r_shoulder_a")[2, 3]
    assert not d.finished
    d.step(t0 + wave.length + 0.01)
    assert d.finished


@pytest.mark.sim
@pytest.mark.parametrize("seed", [0, 5])
def test_grasp_carries_the_object_and_release_leaves_it_there(seed: int) -> None:
    scene, world, d = _setup("grasp", seed)
    world.settle(0.2)
    cfg = world.config
    others = {n: world.object_position(n) for n in ("large_sphere", "box")}
    start = world.object_position("small_sphere")
    script = d.play("grasp_carry_release", start_time=0.0)
    grasp_t = next(k.t for k in script.keyframes if k.event and k.event.startswith("grasp"))
    t = _run(scene, d, 0.0, grasp_t + 0.05)
    assert [(e.kind, e.obj, e.ok) for e in d.events] == [("grasp", "small_sphere", True)]
    assert world.is_held("small_sphere")
    t = _run(scene, d, t, 3.8)  # lifted 15 cm
    assert world.object_position("small_sphere")[2] == pytest.approx(start[2] + 0.15, abs=0.01)
    t = _run(scene, d, t, script.length)
    assert [(e.kind, e.ok) for e in d.events] == [("grasp", True), ("release", True)]
    assert not world.is_held("small_sphere")
    world.settle(0.5)
    end = world.object_position("small_sphere")
    dest = cfg.table.to_world((-0.03, 0.0, 0.018))  # the script's place, resting on the table
    assert np.allclose(end, dest, atol=0.01)
    assert np.linalg.norm((end - start)[:2]) == pytest.approx(np.linalg.norm((dest - start)[:2]), abs=0.01)
    assert np.linalg.norm(world.bodies["small_sphere"].get_linear_velocity()) < 0.01
    for n, p in others.items():  # nothing else was knocked over
        assert np.allclose(world.object_position(n), p, atol=0.005), n


@pytest.mark.sim
def test_grasp_fails_when_the_hand_is_far() -> None:
    scene, world, d = _setup("grasp", 0)
    world.settle(0.1)
    start = world.object_position("box")
    script = demo_from_dict(
        _script({"t": 0.0, "arm": "both", "pose": "rest"}, {"t": 0.5, "event": "grasp box"})
    )
    d.play(script, start_time=0.0)
    _run(scene, d, 0.0, 1.0)
    assert [(e.kind, e.ok) for e in d.events] == [("grasp", False)]
    assert "cm from 'box'" in d.events[0].detail
    assert not world.is_held("box")
    assert np.allclose(world.object_position("box"), start, atol=2e-3)


@pytest.mark.sim
def test_looping_script_and_play_from_current_posture() -> None:
    scene, world, d = _setup()
    script = demo_from_dict(
        _script({"t": 0.0, "joints": {"r_elbow": 0.5}}, {"t": 1.0, "joints": {"r_elbow": 1.5}}, loop=True)
    )
    d.play(script, start_time=10.0)
    before = d.joint_positions()["r_elbow"]
    d.step(5.0)  # before the start: untouched
    assert d.joint_positions()["r_elbow"] == pytest.approx(before)
    for t, want in (
        (10.5, 1.0),
        (11.0, 0.5),
        (11.5, 1.0),
        (12.0 - 1e-9, 1.5),
        (13.25, 0.5 + 1.0 * 0.103515625),
    ):
        d.step(t)
        assert d.joint_positions()["r_elbow"] == pytest.approx(want, abs=1e-3), t
    assert not d.finished


def _skin(rgb: np.ndarray) -> np.ndarray:
    """Skin-coloured pixels (rgb in 0..1), with or without the display gamma: red over green over blue,
    warm but not saturated (not the grey table and floor, the yellow, red and blue objects, the shirt)."""
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    span = np.maximum(r - b, 1e-6)
    warm = (r - b) / np.maximum(r, 1e-6)
    return (
        (r > 0.25)
        & (r > g)
        & (g > b)
        & (warm > 0.1)
        & (warm < 0.5)
        & ((g - b) / span > 0.2)
        & ((g - b) / span < 0.7)
    )


@pytest.mark.sim
def test_demonstrator_is_visible_from_the_robot() -> None:
    import sapien

    scene, world, d = _setup()
    cam = scene.add_camera("probe", 160, 120, math.radians(60), 0.01, 10.0)
    eye = np.array([0.0, 0.0, 1.32])
    look = d.link_transform("torso")[:3, 3] + np.array([0.0, 0.0, 0.45])
    f = (look - eye) / np.linalg.norm(look - eye)
    left = np.cross([0.0, 0.0, 1.0], f)
    left /= np.linalg.norm(left)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = f, left, np.cross(f, left), eye
    cam.entity.set_pose(sapien.Pose(pose))

    def skin_pixels() -> int:
        scene.update_render()
        cam.take_picture()
        rgb = np.asarray(cam.get_picture("Color"))[..., :3].astype(np.float64)
        if rgb.max() > 1.5:
            rgb /= 255.0
        return int(np.sum(_skin(rgb)))

    seen = skin_pixels()
    assert seen > 150  # face, neck, hands
    d.set_azimuth(180.0, distance=40.0)  # far away: no skin left in view
    assert skin_pixels() < 5


@pytest.mark.sim
def test_reset_drops_what_it_holds() -> None:
    scene, world, d = _setup("grasp", 0)
    world.settle(0.1)
    d.play("grasp_carry_release", start_time=0.0)
    _run(scene, d, 0.0, 4.0)
    assert world.is_held("small_sphere") and d.held
    d.reset()
    assert not world.is_held("small_sphere") and not d.held and not d.events and d.playback is None
    world.settle(0.6)
    assert world.object_position("small_sphere")[2] == pytest.approx(
        world.config.table.height + 0.018, abs=3e-3
    )
    # a world reset while an object is held: the demonstrator lets go of it too
    d.play("grasp_carry_release", start_time=d.t)
    _run(scene, d, d.t, d.t + 3.5)
    assert d.held
    world.reset()
    d.step(d.t + 0.1)
    assert not d.held
