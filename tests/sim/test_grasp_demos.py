"""Grasp demonstrations (thesis section 3.2.4, Fig. 3.6): specs and scripts as data, the data set of at least 60
sequences over 4 (object, grasp) pairs and 6 azimuths, and, in SAPIEN, the demonstrator reaching, lifting and
putting back the object at every azimuth, seen by the robot's eyes, replayed bit for bit by a restore."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from pydantic import ValidationError

from sim.demonstrator import pose_library
from sim.demonstrator.grasp_demos import (
    ALLOWED,
    AZIMUTHS,
    DEMO_REGION,
    FINGER_YAW_DEG,
    GRIP,
    HOVER_HEIGHT,
    PAIRS,
    PALM_TILT_DEG,
    PINCH_BELOW_TOP,
    TIMING,
    GraspDemoSpec,
    closed_phase,
    decode_spec,
    demo_placement,
    demonstration_set,
    encode_spec,
    grasp_demo_script,
    robot_hand_motors,
    variation,
)
from sim.world import load_scene

SCENE = load_scene("grasp")


def _spec(obj: str = "box", grasp: str = "power", az: float = 180.0, place: int = 1, var: int = 2) -> GraspDemoSpec:
    return GraspDemoSpec(object=obj, grasp=grasp, azimuth_deg=az, place_seed=place, variation_seed=var)


# ---------------------------------------------------------------------------------------------------------
# pure


def test_spec_is_checked_deterministic_and_travels_as_five_numbers() -> None:
    s = _spec()
    assert grasp_demo_script(s, SCENE) == grasp_demo_script(_spec(), SCENE) == grasp_demo_script(s)
    assert grasp_demo_script(_spec(var=3), SCENE) != grasp_demo_script(s, SCENE)
    assert grasp_demo_script(_spec(az=90.0), SCENE) != grasp_demo_script(s, SCENE)
    for bad in ({"obj": "small_sphere", "grasp": "power"}, {"obj": "large_sphere", "grasp": "precision"},
                {"obj": "teapot"}, {"place": -1}, {"var": 2**31}, {"az": math.inf}):
        with pytest.raises(ValidationError):
            _spec(**bad)
    with pytest.raises(ValueError):  # pydantic's error is a ValueError, as the body actor expects
        _spec("small_sphere", "power")
    for spec in demonstration_set(per_cell=1):
        v = encode_spec(spec)
        assert v.dtype == np.float64 and v.shape == (5,) and decode_spec(v) == spec
    with pytest.raises(KeyError):  # a scene without the object
        grasp_demo_script(s, load_scene("blocks"))


def test_demonstration_set_covers_every_pair_at_every_azimuth() -> None:
    specs = demonstration_set()
    assert len(specs) >= 60 and len(AZIMUTHS) == 6 and len(set(AZIMUTHS)) == 6
    cells = Counter((s.object, s.grasp, s.azimuth_deg) for s in specs)
    assert set(cells) == {(o, g, float(a)) for o, g in PAIRS for a in AZIMUTHS}  # 4 pairs x 6 azimuths
    assert set(cells.values()) == {3}
    assert all(s.grasp in ALLOWED[s.object] for s in specs)  # no forbidden pair
    assert {(o, g) for o, g in PAIRS} == {("small_sphere", "precision"), ("large_sphere", "power"),
                                          ("box", "precision"), ("box", "power")}
    assert len({(s.place_seed, s.variation_seed) for s in specs}) == len(specs)
    assert demonstration_set() == specs and demonstration_set(seed=1) != specs
    assert demonstration_set(per_cell=5)[: len(specs)] == specs  # more per cell: the same ones first
    assert len(demonstration_set(per_cell=2, azimuths=[180.0])) == 8


def test_scripts_fit_the_scene_and_vary_approach_placement_and_hand() -> None:
    t0, t1 = closed_phase()
    assert t1 - t0 >= 2.0 and (t0, t1) == (TIMING.t_start_closed, TIMING.t_end_closed)
    tilts, yaws, hovers, places = [], [], [], []
    lib = pose_library()
    for spec in demonstration_set():
        script = grasp_demo_script(spec, SCENE)
        script.check_scene(SCENE)
        assert 5.0 <= script.duration == script.length == TIMING.duration <= 7.0
        kfs = script.keyframes
        events = [(k.t, k.event) for k in kfs if k.event]
        assert events == [(t0, f"grasp {spec.object}"), (TIMING.released, "release")]
        closed = next(k for k in kfs if k.t == t0)
        assert closed.hand == spec.grasp and closed.grip == GRIP[spec.grasp] and closed.reach == spec.object
        assert lib.hand[closed.hand] and {k.hand for k in kfs if t0 < k.t < t1} <= {None}  # closed throughout
        assert kfs[0].t == 0.0 and kfs[0].pose == kfs[-1].pose == "rest" and kfs[-1].t == script.duration
        hover = next(k for k in kfs if k.t == TIMING.hover)
        assert hover.hand == "open" and hover.arm == spec.arm == "right"
        hovers.append(np.subtract(hover.offset, closed.offset))  # from the grip's point
        n = np.array(closed.palm_local)
        tilts.append(math.degrees(math.acos(-n[2] / np.linalg.norm(n))))
        f = closed.fingers_local
        yaws.append(math.degrees(math.atan2(f[1], f[0])))
        if spec.object == "box" and spec.grasp == "precision":  # the pinch takes the top of the box
            assert closed.offset[2] == pytest.approx(0.04 - PINCH_BELOW_TOP)
        places.append(demo_placement(spec, SCENE).position)
        var = variation(spec)
        assert var.lift_m >= 0.08
    hovers, places = np.array(hovers), np.array(places)
    assert PALM_TILT_DEG[0] <= min(tilts) and max(tilts) <= PALM_TILT_DEG[1] + 1e-6 and np.std(tilts) > 2.0
    assert FINGER_YAW_DEG[0] - 1e-6 <= min(yaws) and max(yaws) <= FINGER_YAW_DEG[1] + 1e-6 and np.std(yaws) > 2.0
    assert HOVER_HEIGHT[0] - 1e-6 <= hovers[:, 2].min() and hovers[:, 2].max() <= HOVER_HEIGHT[1] + 1e-6
    assert np.std(hovers[:, 0]) > 0.01 and np.std(hovers[:, 1]) > 0.01  # the approach direction varies
    # the object alone in the demo region, placed differently each time
    region = next(r for r in SCENE.regions if r.name == DEMO_REGION)
    local = np.array([SCENE.table.to_local(p) for p in places])
    assert np.all(np.abs(local[:, :2] - region.center) <= np.array(region.size) / 2 + 1e-9)
    assert np.std(local[:, 0]) > 0.01 and np.std(local[:, 1]) > 0.01


def test_the_grasp_scene_keeps_its_regions_and_adds_the_demo_one() -> None:
    regions = {r.name: r for r in SCENE.regions}
    assert regions["grasp"].center == (0.0275, -0.32) and regions["grasp_large"].center == (0.0175, -0.32)
    assert regions["grasp_small"].center == (0.035, -0.26)
    demo = regions[DEMO_REGION]
    assert abs(demo.center[1]) + demo.size[1] / 2 < 0.26 - 0.12  # clear of the robot's hand at HOME (y -0.26)


def test_keyframe_hand_orientation_is_checked() -> None:
    from sim.demonstrator import DemoScriptError, demo_from_dict

    def kf(**k) -> dict:
        return {"name": "t", "keyframes": [{"t": 0.0, "reach_local": [0.4, 0.0, 0.8], **k}]}

    ok = demo_from_dict(kf(palm_local=[0.1, 0.0, -1.0], fingers_local=[1.0, 0.5, 0.0]))
    assert ok.keyframes[0].palm_local == (0.1, 0.0, -1.0)
    demo_from_dict(kf(fingers_local=[1.0, 0.0, 0.0]))  # with the default palm = "down"
    for bad, needle in (({"palm_local": [0.0, 0.0, 0.0]}, "non-zero"),
                        ({"fingers_local": [1.0, 0.0, 0.0], "palm": "any"}, "needs a palm normal"),
                        ({"palm_local": [0.0, 0.0, -1.0], "fingers_local": [0.0, 0.0, 2.0]}, "parallel")):
        with pytest.raises(DemoScriptError, match=needle):
            demo_from_dict(kf(**bad))


def test_robot_hand_motors_from_the_demonstrators_hand_joints() -> None:
    lib = pose_library()
    power = robot_hand_motors(lib.hand["power"])  # bare hand joint names
    assert power["m_index"] == pytest.approx((1.0 + 1.1 + 0.8) / 3)
    assert power["m_thumb_close"] == pytest.approx(0.5)
    assert power["m_fingers"] == pytest.approx((1.1 + 1.2 + 1.15 + 1.2 + 1.2 + 1.2) / 6)
    assert power["m_thumb_rot"] == pytest.approx(math.pi / 2)  # 1.8 rad, clipped to the robot's 90 deg
    assert robot_hand_motors(lib.hand["power"], clip=False)["m_thumb_rot"] == pytest.approx(1.8)
    full = {f"l_{j}": v for j, v in lib.hand["precision"].items()}  # full names, the left hand
    precision = robot_hand_motors(full, "left")
    assert precision == robot_hand_motors(lib.hand["precision"], "l")
    assert precision["m_thumb_close"] == pytest.approx(0.45)
    # a precision grip: the index less flexed than in a power grasp, the other fingers nearly straight (as the
    # robot's own precision grip keeps them), so the two grasps differ most there in the robot's motor terms
    assert precision["m_index"] < power["m_index"] - 0.3 and precision["m_fingers"] < power["m_fingers"] - 0.8
    assert set(robot_hand_motors(lib.hand["open"])) == {"m_index", "m_thumb_rot", "m_thumb_close", "m_fingers"}
    with pytest.raises(KeyError):
        robot_hand_motors(full, "right")


# ---------------------------------------------------------------------------------------------------------
# SAPIEN


def _sim(**kw):
    from sim.body_sim import BodySim, BodySimConfig

    return BodySim(BodySimConfig(scene="grasp", **{"render": False, **kw}))


def _run_to(sim, tau: float) -> None:
    """Step until the demonstration has run ``tau`` seconds."""
    while sim.demo_time() < tau - 1e-9:
        sim.step_control()


def _grip_target(sim, spec: GraspDemoSpec) -> tuple[np.ndarray, np.ndarray]:
    """The demonstrator's grip point (pinch or palm surface) and where it should be (world)."""
    d = sim.demonstrator
    side = spec.arm[0]
    palm = d.palm_transform(side)
    obj = sim.world.object_position(spec.object)
    if GRIP[spec.grasp] == "pinch":
        g = palm[:3, :3] @ d._pinch[side] + palm[:3, 3]
        top = sim.world.config.object(spec.object).half_height - PINCH_BELOW_TOP
        return g, obj + np.array([0.0, 0.0, 0.0 if spec.object == "small_sphere" else top])
    g = palm[:3, :3] @ d.kin.hand.grasp_point + palm[:3, 3]
    n = palm[:3, 2]  # the palm surface on the object's near side along the palm normal
    return g, obj - n * sim.world.half_extent(spec.object, n)


@pytest.mark.sim
def test_the_hand_reaches_the_object_from_every_azimuth() -> None:
    sim = _sim()
    for i, az in enumerate(AZIMUTHS):
        for obj, grasp in PAIRS:
            spec = GraspDemoSpec(object=obj, grasp=grasp, azimuth_deg=az, place_seed=i, variation_seed=7 * i + 1)
            sim.demonstrate(spec)
            _run_to(sim, TIMING.closed + 0.05)
            g, want = _grip_target(sim, spec)
            assert np.linalg.norm(g - want) < 0.01, (spec, np.linalg.norm(g - want))
            assert [(e.kind, e.obj, e.ok) for e in sim.demonstrator.events] == [("grasp", obj, True)], spec
            var = variation(spec)
            R = sim.demonstrator.root[:3, :3]
            palm = sim.demonstrator.palm_transform(spec.arm[0])
            assert palm[:3, 2] @ (R @ np.array(var.palm_local(spec.arm))) > math.cos(math.radians(3)), spec
            hand = sim.demo_hand_joints()
            assert hand == pytest.approx(pose_library().hand[grasp], abs=1e-9)  # the grasp pose, closed


@pytest.mark.sim
@pytest.mark.parametrize(("obj", "grasp", "az"), [("large_sphere", "power", 90.0), ("box", "precision", 234.0)])
def test_demonstrate_lifts_the_object_with_the_hand_and_puts_it_back(obj: str, grasp: str, az: float) -> None:
    sim = _sim()
    for _ in range(3):
        sim.step_control()
    spec = GraspDemoSpec(object=obj, grasp=grasp, azimuth_deg=az, place_seed=4, variation_seed=5)
    assert not sim.demo_playing and sim.demo_time() is None
    script = sim.demonstrate(spec)
    assert sim.demo_playing and sim.demo_time() == 0.0 and sim.demo_spec == spec
    assert sim.demonstrator.azimuth_deg == az

    def z_of(name: str) -> np.ndarray:
        names, pos, _ = sim.truth_poses()
        return pos[names.index(name)].copy()

    others = [n for n in ALLOWED if n != obj]
    _run_to(sim, 0.5)
    start = z_of(obj)
    assert all(z_of(n)[0] < -1.0 for n in others)  # put away: alone on the table
    assert start[2] == pytest.approx(SCENE.table.height + SCENE.object(obj).half_height, abs=2e-3)
    _run_to(sim, TIMING.lifted)
    lifted = []
    while sim.demo_time() < TIMING.hold_end - 1e-9:
        sim.step_control()
        lifted.append(z_of(obj)[2] - start[2])
        g, _ = _grip_target(sim, spec)
        assert np.linalg.norm(g - z_of(obj)) < 0.08  # the hand on it
    assert min(lifted) >= 0.05 and max(lifted) - min(lifted) < 2e-3  # lifted and held still
    motors = robot_hand_motors(sim.demo_hand_joints())
    assert motors == robot_hand_motors(pose_library().hand[grasp])
    _run_to(sim, script.duration + 0.5)
    assert not sim.demo_playing
    assert [(e.kind, e.ok) for e in sim.demonstrator.events] == [("grasp", True), ("release", True)]
    end = z_of(obj)
    assert np.linalg.norm((end - start)[:2]) < 0.01 and abs(end[2] - start[2]) < 2e-3  # back where it was
    assert not sim.world.is_held(obj)


@pytest.mark.sim
def test_restore_after_a_demonstration_is_bit_identical() -> None:
    from sim.body_sim import BodySim, SnapshotMismatch

    sim = _sim()
    spec = _spec("box", "power", 126.0, place=9, var=10)
    for k in range(80):
        if k == 4:
            sim.demonstrate(spec)
        if k % 10 == 0:
            sim.apply_command("position", ["head_pan", "arm_1"], [0.1 - 0.01 * k / 10, -0.5])
        sim.step_control()
    snap = sim.snapshot()
    assert int(snap["cmd_mode"][1]) == 3 and {"demo_root", "demo_play"} <= set(snap["state"])
    assert sim.world.is_held("box")  # snapshot while it is lifted
    again = BodySim.from_snapshot(snap)
    for k, v in sim.state_arrays().items():
        assert np.array_equal(again.state_arrays()[k], v, equal_nan=True), k
    assert again.demo_spec == spec and again.demo_playing
    for _ in range(20):
        sim.step_control()
        again.step_control()
    for k, v in sim.state_arrays().items():
        assert np.array_equal(again.state_arrays()[k], v, equal_nan=True), k
    # without the demonstration in the log, the restore cannot reach the state
    keep = snap["cmd_mode"] != 3
    tampered = {**snap, "cmd_tick": snap["cmd_tick"][keep], "cmd_mode": snap["cmd_mode"][keep],
                "cmd_values": snap["cmd_values"][keep]}
    with pytest.raises(SnapshotMismatch, match="demo"):
        BodySim.from_snapshot(tampered)


def _skin(rgb: np.ndarray) -> np.ndarray:
    """Skin-coloured pixels (uint8 RGB): red over green over blue, warm but not saturated (not the grey table,
    the red, yellow and blue objects, the dark blue shirt, the robot's white and blue)."""
    x = rgb.astype(np.float64) / 255.0
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    span = np.maximum(r - b, 1e-6)
    warm = (r - b) / np.maximum(r, 1e-6)
    return (r > 0.25) & (r > g) & (g > b) & (warm > 0.1) & (warm < 0.5) & ((g - b) / span > 0.2) & (
        (g - b) / span < 0.7)


@pytest.mark.sim
def test_the_robot_sees_the_hand_around_the_object_from_every_azimuth() -> None:
    """The robot looks at the object (head and eyes turned by its kinematics: the test's, not the robot's
    knowledge); while the demonstrator holds it, skin-coloured pixels surround the object's image in both eyes:
    the hand, not hidden by the demonstrator's body."""
    from sim import kinematics

    sim = _sim(render=True, width=160, height=120)
    fx, fy, cx, cy = sim.intrinsics
    for i, az in enumerate(AZIMUTHS):
        obj, grasp = PAIRS[i % len(PAIRS)]
        spec = GraspDemoSpec(object=obj, grasp=grasp, azimuth_deg=az, place_seed=20 + i, variation_seed=30 + i)
        sim.demonstrate(spec)
        target = sim.world.object_position(obj)
        pan, tilt = kinematics.gaze_angles(target)
        verge = kinematics.vergence_angles(target, (pan, tilt))
        sim.apply_command("position", ["head_pan", "head_tilt", "eye_left_verge", "eye_right_verge"],
                          [pan, tilt, *verge])
        _run_to(sim, 0.5 * (TIMING.lifted + TIMING.hold_end))
        images = sim.render_eyes()
        p = sim.world.object_position(obj)
        for eye, img in zip(("left", "right"), images, strict=True):
            cam = sim.link_pose(f"eye_{eye}_cam")
            x, y, z = (np.linalg.inv(cam) @ np.append(p, 1.0))[:3]
            u, v = cx - fx * y / x, cy - fy * z / x
            assert 10 < u < 150 and 10 < v < 110, (az, eye, u, v)  # the object in view
            win = _skin(img)[max(int(v) - 25, 0): int(v) + 25, max(int(u) - 25, 0): int(u) + 25]
            assert win.sum() > 200, (az, eye, int(win.sum()))  # 450-630 of 2500 measured
        _run_to(sim, TIMING.duration)


@pytest.mark.sim
def test_in_the_mirror_game_the_demonstrators_hand_copies_the_robots_and_a_restore_replays_it() -> None:
    from sim import robot as rb
    from sim.body_sim import BodySim

    sim = _sim()
    spec = _spec("box", "power", 198.0, place=3, var=4)
    sim.demonstrate(spec, mirror=True)
    shape = {"m_index": 0.9, "m_thumb_rot": 1.3, "m_thumb_close": 0.6, "m_fingers": 0.2}
    sim.apply_command("position", list(shape), list(shape.values()))
    for _ in range(40):
        sim.step_control()
    q, d = sim.qpos(), sim.demo_hand_joints()
    assert max(abs(d[j] - q[j]) for j in rb.HAND_JOINTS) < 1e-6  # the other's hand is the robot's
    motors = robot_hand_motors(d)
    assert abs(motors["m_index"] - 0.9) < 0.05 and abs(motors["m_fingers"] - 0.2) < 0.05
    snap = sim.snapshot()
    (row,) = snap["cmd_values"][snap["cmd_mode"] == 3]
    assert row[5] == 1.0  # the mirror flag, a sixth number in the demonstration's log row
    again = BodySim.from_snapshot(snap)
    assert again.demo_mirror and again.demo_hand_joints() == d
    # a demonstration without the flag plays the script's grasp: closed, not the robot's shape
    plain = _sim()
    plain.demonstrate(spec)
    plain.apply_command("position", list(shape), list(shape.values()))
    _run_to(plain, TIMING.closed + 0.2)
    assert not plain.demo_mirror
    assert robot_hand_motors(plain.demo_hand_joints())["m_fingers"] > 0.8
