"""The recorder's body and ground-truth conversions: 3D scene, eye images, joint/motor/touch series."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from rerun.chunk import RrdReader

import schemas.all  # noqa: F401
from actors.recorder import (
    Recorder,
    RecorderConfig,
    body_groups,
    eye_entries,
    frustum_entry,
    geometry_entries,
    joint_entries,
    motor_entries,
    moved,
    pose_array,
    pose_entries,
    shape_archetype,
    to_entries,
    touch_entries,
)
from runtime.host import ActorHost
from runtime.memory import MemoryBus
from schemas.base import Header, NDArray
from schemas.body import (
    COMMAND_REJECTED_KEY,
    EYE_KEYS,
    JOINTS_KEY,
    MOTORS_KEY,
    TOUCH_KEY,
    CommandRejected,
    EyeImage,
    JointState,
    MotorState,
    Touch,
)
from schemas.supervisor import CURRENT_KEY, StageInfo
from schemas.truth import GEOMETRY_KEY, POSES_KEY, BodyGeometry, Poses, SceneGeometry, Shape
from schemas.wire import encode

RERUN = Path(sys.executable).parent / "rerun"


def arr(a, dtype=np.float64) -> NDArray:
    return NDArray.from_numpy(np.asarray(a, dtype=dtype))


def column(archetype, component: str):
    return getattr(archetype, component).as_arrow_array().to_pylist()


def scalar_of(archetype) -> float:
    return archetype.scalars.as_arrow_array()[0].as_py()


F32 = 1e-6  # rerun stores float32


def quat_rotate(xyzw, v) -> np.ndarray:
    x, y, z, w = xyzw
    q = np.array([x, y, z])
    v = np.asarray(v, dtype=float)
    return v + 2 * w * np.cross(q, v) + 2 * np.cross(q, np.cross(q, v))


GEOMETRY = SceneGeometry(bodies=[
    BodyGeometry(name="palm", group="robot", shapes=[
        Shape(kind="box", size=(0.04, 0.05, 0.01), rgba=(0.9, 0.9, 0.85, 1.0)),
        Shape(kind="sphere", size=(0.008,), position=(0.0, 0.0, 0.012), rgba=(0.0, 1.0, 0.0, 1.0)),
    ]),
    BodyGeometry(name="arm_3", group="robot", shapes=[
        Shape(kind="capsule", size=(0.03, 0.12), position=(0.12, 0.0, 0.0), rgba=(0.4, 0.45, 0.55, 1.0)),
    ]),
    BodyGeometry(name="table", group="world", shapes=[Shape(kind="box", size=(0.4, 0.6, 0.02))]),
    BodyGeometry(name="can", group="world", shapes=[
        Shape(kind="cylinder", size=(0.03, 0.06), quaternion=(np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0)),
    ]),
    BodyGeometry(name="torso", group="demonstrator", shapes=[Shape(kind="box", size=(0.15, 0.1, 0.3))]),
])

NAMES = ["palm", "arm_3", "table", "can", "torso", "ghost"]


def poses(tick: int) -> Poses:
    n = len(NAMES)
    position = np.arange(n * 3, dtype=np.float64).reshape(n, 3) * 0.01 + tick
    quaternion = np.tile([np.cos(0.1 * tick), 0.0, 0.0, np.sin(0.1 * tick)], (n, 1))  # w, x, y, z
    return Poses(tick=tick, names=NAMES, position=arr(position), quaternion=arr(quaternion))


def joint_state(tick: int) -> JointState:
    return JointState(tick=tick, names=["head_pan", "arm_1", "index_2"], q=arr([0.1, -0.2, 0.3 * tick]),
                      dq=arr([0.0, 1.0, 2.0]))


def eye(which: str = "left", h: int = 12, w: int = 16, fx: float = 20.0) -> EyeImage:
    rgb = np.random.default_rng(0).integers(0, 255, (h, w, 3), dtype=np.uint8)
    return EyeImage(tick=1, eye=which, rgb=arr(rgb, np.uint8), fx=fx, fy=fx, cx=w / 2, cy=h / 2)


# ------------------------------------------------------------------------------------------ pure parts


def test_geometry_is_static_shapes_under_world_group_body():
    entries = geometry_entries(GEOMETRY)
    assert entries[0][0] == "/world" and entries[0][1] is rr.ViewCoordinates.RIGHT_HAND_Z_UP
    kinds = {}
    for path, archetype in entries[1:]:
        kinds.setdefault(path, []).append(type(archetype))
    assert kinds == {
        "/world/robot/palm/box_0": [rr.Transform3D, rr.Boxes3D],
        "/world/robot/palm/sphere_1": [rr.Transform3D, rr.Ellipsoids3D],
        "/world/robot/arm_3/capsule_0": [rr.Transform3D, rr.Capsules3D],
        "/world/world/table/box_0": [rr.Transform3D, rr.Boxes3D],
        "/world/world/can/cylinder_0": [rr.Transform3D, rr.Cylinders3D],
        "/world/demonstrator/torso/box_0": [rr.Transform3D, rr.Boxes3D],
    }
    transform = dict((p, a) for p, a in entries[1:] if isinstance(a, rr.Transform3D))
    assert column(transform["/world/robot/palm/sphere_1"], "translation")[0] == pytest.approx([0.0, 0.0, 0.012])
    # (w, x, y, z) in the schema, (x, y, z, w) for rerun
    [q] = column(transform["/world/world/can/cylinder_0"], "quaternion")
    assert q == pytest.approx([0.0, np.sqrt(0.5), 0.0, np.sqrt(0.5)], abs=F32)
    assert body_groups(GEOMETRY) == {"palm": "robot", "arm_3": "robot", "table": "world", "can": "world",
                                     "torso": "demonstrator"}


def test_shape_sizes_and_colours():
    box = shape_archetype(Shape(kind="box", size=(0.1, 0.2, 0.3), rgba=(1.0, 0.0, 0.0, 1.0)))
    assert column(box, "half_sizes") == [pytest.approx([0.1, 0.2, 0.3])]
    assert column(box, "colors") == [0xFF0000FF]  # rgba8 packed
    sphere = shape_archetype(Shape(kind="sphere", size=(0.05,)))
    assert column(sphere, "half_sizes") == [pytest.approx([0.05] * 3)]
    for kind in ("capsule", "cylinder"):
        a = shape_archetype(Shape(kind=kind, size=(0.02, 0.1)))
        assert column(a, "radii") == [pytest.approx(0.02)] and column(a, "lengths") == [pytest.approx(0.2)]


def test_capsules_and_cylinders_lie_along_the_body_x_axis():
    """Rerun draws them along +z: the instance rotation takes z to x, and the capsule is centred."""
    capsule = shape_archetype(Shape(kind="capsule", size=(0.02, 0.1)))
    [q] = column(capsule, "quaternions")
    assert quat_rotate(q, [0, 0, 1]) == pytest.approx([1, 0, 0], abs=F32)
    [t] = column(capsule, "translations")
    ends = [np.asarray(t) + quat_rotate(q, [0, 0, z]) for z in (0.0, 0.2)]  # the two cap centres
    assert ends[0] == pytest.approx([-0.1, 0, 0], abs=F32) and ends[1] == pytest.approx([0.1, 0, 0], abs=F32)
    cylinder = shape_archetype(Shape(kind="cylinder", size=(0.02, 0.1)))
    assert quat_rotate(column(cylinder, "quaternions")[0], [0, 0, 1]) == pytest.approx([1, 0, 0], abs=F32)


def test_poses_are_transforms_at_the_body_path_with_xyzw_quaternions():
    entries = pose_entries(poses(2), body_groups(GEOMETRY))
    assert [p for p, _ in entries] == ["/world/robot/palm", "/world/robot/arm_3", "/world/world/table",
                                       "/world/world/can", "/world/demonstrator/torso", "/world/unknown/ghost"]
    assert all(isinstance(a, rr.Transform3D) for _, a in entries)
    table = entries[2][1]
    assert column(table, "translation") == [pytest.approx([2.06, 2.07, 2.08])]
    assert column(table, "quaternion") == [pytest.approx([0.0, 0.0, np.sin(0.2), np.cos(0.2)])]
    assert to_entries(POSES_KEY, poses(2), body_groups(GEOMETRY))[0][0] == "/world/robot/palm"
    assert pose_entries(poses(2), {})[0][0] == "/world/unknown/palm"
    bad = Poses(tick=0, names=["a"], position=arr(np.zeros((2, 3))), quaternion=arr(np.zeros((2, 4))))
    assert pose_entries(bad, {}) == []


def test_only_moved_bodies_are_logged_again():
    first = pose_array(poses(2))
    assert first.shape == (6, 7) and moved(first, None).all()
    still = first.copy()
    still[1, 0] += 1e-8
    assert not moved(still, first).any()
    still[4, 5] += 1e-3  # a quaternion component of the torso
    assert moved(still, first).tolist() == [False, False, False, False, True, False]
    assert moved(first[:3], first).all()  # another body list: log everything
    mask = np.array([False, True, False, False, False, True])
    assert [p for p, _ in pose_entries(poses(2), body_groups(GEOMETRY), only=mask)] == [
        "/world/robot/arm_3", "/world/unknown/ghost"]


def test_joint_motor_and_touch_series_are_named_per_entry():
    entries = joint_entries(JOINTS_KEY, joint_state(1))
    assert [p for p, _ in entries] == ["/body/joints/head_pan/q", "/body/joints/head_pan/dq",
                                       "/body/joints/arm_1/q", "/body/joints/arm_1/dq",
                                       "/body/joints/index_2/q", "/body/joints/index_2/dq"]
    assert all(isinstance(a, rr.Scalars) for _, a in entries)
    assert scalar_of(dict(entries)["/body/joints/arm_1/q"]) == pytest.approx(-0.2)
    assert to_entries(JOINTS_KEY, joint_state(1)) == entries  # no tensor, no tick series
    motors = MotorState(tick=1, names=["m_index", "head_pan"], position=arr([0.5, 0.1]),
                        target=arr([0.6, 0.1]), effort=arr([0.01, -0.2]))
    paths = dict(motor_entries(MOTORS_KEY, motors))
    assert set(paths) == {f"/body/motors/{m}/{f}" for m in ("m_index", "head_pan")
                          for f in ("position", "target", "effort")}
    assert scalar_of(paths["/body/motors/m_index/target"]) == pytest.approx(0.6)
    touch = Touch(tick=1, sensors=["thumb", "index", "palm"], force=arr([0.0, 1.5, 0.2]),
                  contact=[False, True, False], threshold_n=0.5)
    forces = {p: scalar_of(a) for p, a in touch_entries(TOUCH_KEY, touch)}
    assert forces == {"/body/touch/thumb": 0.0, "/body/touch/index": 1.5, "/body/touch/palm": pytest.approx(0.2)}


def test_eye_image_is_an_image_under_a_pinhole():
    msg = eye(h=12, w=16, fx=20.0)
    entries = eye_entries(EYE_KEYS["left"], msg)
    assert [(p, type(a)) for p, a in entries] == [("/body/eyes/left", rr.Pinhole), ("/body/eyes/left/rgb", rr.Image)]
    pinhole = entries[0][1]
    assert column(pinhole, "resolution") == [[16.0, 12.0]]
    assert np.asarray(column(pinhole, "image_from_camera")[0]).reshape(3, 3, order="F") == pytest.approx(
        np.array([[20.0, 0, 8.0], [0, 20.0, 6.0], [0, 0, 1]]))
    assert [type(a) for _, a in to_entries(EYE_KEYS["right"], eye("right"))] == [rr.Pinhole, rr.Image]
    [(_, jpeg)] = eye_entries(EYE_KEYS["left"], msg, pinhole=False, jpeg_quality=80)
    assert isinstance(jpeg, rr.EncodedImage)


def test_eye_frustum_in_the_3d_scene_uses_the_camera_link_axes():
    path, pinhole = frustum_entry("robot", eye("right", h=12, w=16))
    assert path == "/world/robot/eye_right_cam/frustum" and isinstance(pinhole, rr.Pinhole)
    assert column(pinhole, "resolution") == [[16.0, 12.0]]
    assert column(pinhole, "camera_xyz") == rr.components.ViewCoordinatesBatch(
        rr.ViewCoordinates.FLU).as_arrow_array().to_pylist()  # x forward, y left, z up


def test_command_rejected_is_a_warning():
    msg = CommandRejected(reason="NaN in values", command_source="babbler").stamped(
        Header(seq=1, source="body"))
    [(path, log)] = to_entries(COMMAND_REJECTED_KEY, msg)
    assert path == "/body/command_rejected" and log.level.as_arrow_array()[0].as_py() == "WARN"
    assert "babbler" in log.text.as_arrow_array()[0].as_py()


# ------------------------------------------------------------------------------------- a real recording


def test_a_body_recording_is_valid_and_has_the_3d_scene(tmp_path):
    bus = MemoryBus()
    recorder = Recorder(RecorderConfig(run_id="body", out_dir=str(tmp_path)))
    host = ActorHost(recorder, bus.transport())
    host.start()
    t = bus.transport()
    messages = [(GEOMETRY_KEY, GEOMETRY)]
    for tick in range(1, 4):
        # each pose twice: the repeat moved nothing, so it logs nothing
        messages += [(POSES_KEY, poses(tick)), (POSES_KEY, poses(tick)), (JOINTS_KEY, joint_state(tick)),
                     (EYE_KEYS["left"], eye("left")), (EYE_KEYS["right"], eye("right"))]
    messages.append((MOTORS_KEY, MotorState(tick=3, names=["arm_1"], position=arr([0.0]), target=arr([2.0]),
                                            effort=arr([1.0]), clamped=["arm_1"])))
    messages.append((TOUCH_KEY, Touch(tick=3, sensors=["index"], force=arr([1.0]), contact=[True],
                                      threshold_n=0.5)))
    for seq, (key, msg) in enumerate(messages, start=1):
        t.publish(key, encode(msg.stamped(Header(seq=seq, source="body", sim_time=0.01 * seq))))
    host.drain()
    assert host.counters["handler_errors"] == 0
    host.stop()

    result = subprocess.run([str(RERUN), "rrd", "verify", str(recorder.path)], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    chunks = RrdReader(recorder.path).stream().to_chunks()
    components: dict[str, set[str]] = {}
    rows: dict[str, int] = {}
    for c in chunks:
        names = set(c.to_record_batch().schema.names)
        components.setdefault(c.entity_path, set()).update(names)
        if not c.is_static:
            rows[c.entity_path] = rows.get(c.entity_path, 0) + c.num_rows
    assert "ViewCoordinates:xyz" in components["/world"]
    assert "Boxes3D:half_sizes" in components["/world/robot/palm/box_0"]
    assert "Capsules3D:lengths" in components["/world/robot/arm_3/capsule_0"]
    assert "Cylinders3D:radii" in components["/world/world/can/cylinder_0"]
    assert "Ellipsoids3D:half_sizes" in components["/world/robot/palm/sphere_1"]
    for path in ("/world/robot/palm", "/world/world/table", "/world/demonstrator/torso",
                 "/world/unknown/ghost"):
        assert "Transform3D:translation" in components[path] and rows[path] == 3
    assert rows["/body/joints/index_2/q"] == 3 and rows["/body/joints/head_pan/dq"] == 3
    assert "Image:buffer" in components["/body/eyes/left/rgb"] and rows["/body/eyes/right/rgb"] == 3
    assert "Pinhole:image_from_camera" in components["/body/eyes/left"]
    assert rows["/body/eyes/left"] == 1  # the intrinsics did not change
    assert rows["/body/motors/arm_1/target"] == 1 and rows["/body/touch/index"] == 1
    assert "TextLog:text" in components["/body/motors"]  # arm_1 clamped
    assert not any(p.startswith("/body/joints/") and p.endswith(("/names", "/tick")) for p in components)


def test_eye_every_and_jpeg(tmp_path):
    bus = MemoryBus()
    recorder = Recorder(RecorderConfig(run_id="eyes", out_dir=str(tmp_path), eye_every=2, eye_jpeg_quality=70))
    host = ActorHost(recorder, bus.transport())
    host.start()
    for seq in range(1, 6):
        bus.transport().publish(EYE_KEYS["left"], encode(eye("left").stamped(Header(seq=seq, source="body"))))
    host.drain()
    host.stop()
    chunks = RrdReader(recorder.path).stream().to_chunks()
    rows = sum(c.num_rows for c in chunks if c.entity_path == "/body/eyes/left/rgb" and not c.is_static)
    names = {n for c in chunks if c.entity_path == "/body/eyes/left/rgb" for n in c.to_record_batch().schema.names}
    assert rows == 3 and "EncodedImage:blob" in names


@pytest.mark.sim
def test_the_real_body_records_every_body_in_its_group(tmp_path):
    """The body's truth: every posed body is in the geometry (nothing under /world/unknown)."""
    from actors.body import Body, BodyConfig

    bus = MemoryBus()
    recorder = Recorder(RecorderConfig(run_id="real-body", out_dir=str(tmp_path)))
    host = ActorHost(recorder, bus.transport())
    host.start()
    body = ActorHost(Body(BodyConfig(width=32, height=24, demo_motion=True)), bus.transport())
    body.start()
    try:
        # The stage has no lockstep participants: the body's host runs the clock freely, a tick per pass.
        bus.transport().publish(CURRENT_KEY, encode(StageInfo(stage="body", participants=[]).stamped(
            Header(seq=1, source="supervisor"))))
        for _ in range(3):
            body.drain()
            host.drain()
        assert body.last_tick >= 2 and body.counters["handler_errors"] == 0
    finally:
        body.stop()
        host.stop()
    assert host.counters["handler_errors"] == 0 and host.counters["rejected"] == 0
    result = subprocess.run([str(RERUN), "rrd", "verify", str(recorder.path)], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    chunks = RrdReader(recorder.path).stream().to_chunks()
    paths = {c.entity_path for c in chunks}
    assert not [p for p in paths if p.startswith("/world/unknown")]
    groups = {p.split("/")[2] for p in paths if p.count("/") == 3 and p.startswith("/world/")}
    assert groups == {"robot", "world", "demonstrator"}
    assert {"/world/robot/palm", "/world/robot/hand_marker", "/world/world/table", "/body/eyes/left/rgb",
            "/body/eyes/right/rgb", "/body/touch/thumb", "/body/joints/index_1/q", "/body/motors/m_fingers/target",
            "/world/robot/eye_left_cam/frustum", "/world/robot/eye_right_cam/frustum"} <= paths
