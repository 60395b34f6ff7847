"""The recorder: pure conversion of messages to Rerun entries, and a real .rrd written over the memory bus."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from rerun.chunk import RrdReader
from rerun.error_utils import RerunWarning

import schemas.all  # noqa: F401
from actors.recorder import (
    Recorder,
    RecorderConfig,
    array_archetype,
    entity_path,
    recording_path,
    scalar_entries,
    scalars_and_arrays,
    series_style,
    summary_text,
    text_entries,
    to_entries,
)
from actors.recorder_columns import RowBatcher
from runtime import registry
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
from schemas.demo import IMAGE_KEY, Count, Image, Ping, Processed
from schemas.metrics import Metric
from schemas.recognition import GraspLikelihoodModel, MixtureKernel
from schemas.runtime import HandlerFailed, Rejected
from schemas.supervisor import LifecycleEvent, StageTransition, SwapRequest
from schemas.truth import GEOMETRY_KEY, POSES_KEY, BodyGeometry, Poses, SceneGeometry, Shape
from schemas.vision import FIXATION_KEY, FixationPoint
from schemas.wire import encode
from supervisor import view

RERUN = Path(sys.executable).parent / "rerun"


def text_of(archetype) -> tuple[str, str]:
    """(text, level) of a TextLog."""
    return archetype.text.as_arrow_array()[0].as_py(), archetype.level.as_arrow_array()[0].as_py()


def scalar_of(archetype) -> float:
    return archetype.scalars.as_arrow_array()[0].as_py()


def stamp(msg, seq: int = 1, source: str = "test", sim_time: float = 0.0):
    return msg.stamped(Header(seq=seq, source=source, sim_time=sim_time))


# ------------------------------------------------------------------------------------------ pure parts


def test_entity_paths_mirror_the_key_tree():
    assert entity_path("metrics/worker/handled") == "/metrics/worker/handled"
    assert entity_path("demo/processed", "value") == "/demo/processed/value"
    assert entity_path("/a//b/") == "/a/b"
    assert entity_path("odd key/x:y") == r"/odd\ key/x\:y"


def test_metric_value_is_logged_at_the_key_path_itself():
    entries = scalar_entries("metrics/worker/handled", Metric(name="handled", value=42, unit="messages"))
    assert [(p, type(a)) for p, a in entries] == [("/metrics/worker/handled", rr.Scalars)]
    assert scalar_of(entries[0][1]) == 42.0
    path, style = series_style("metrics/worker/handled", Metric(name="handled", value=1, unit="messages"))
    assert path == "/metrics/worker/handled" and isinstance(style, rr.SeriesLines)
    assert style.names.as_arrow_array()[0].as_py() == "handled [messages]"
    assert series_style("demo/count", Count(value=1)) is None


def test_numeric_fields_become_series_under_the_key():
    msg = Processed(input_seq=3, input_source="counter", value=6.0, impl="double")
    entries = dict(scalar_entries("demo/processed", msg))
    assert set(entries) == {"/demo/processed/input_seq", "/demo/processed/value"}
    assert scalar_of(entries["/demo/processed/value"]) == 6.0
    rejected = Rejected(key="demo/count", reason="bad", offending_source="evil", total_rejected=7)
    series = dict(scalar_entries("rt/rejected/worker", rejected))
    assert scalar_of(series["/rt/rejected/worker/total_rejected"]) == 7
    ping = Ping(t_ns=5, payload=NDArray.from_numpy(np.zeros(3)))
    for m in (msg, rejected, ping, FixationPoint(tick=3, x=None, valid=True)):  # the batching recorder's one pass
        scalars, arrays = scalars_and_arrays(m)
        assert scalars == m.scalars() and list(arrays) == (["payload"] if m is ping else [])


def test_stage_transition_text():
    [(path, log)] = text_entries("supervisor/stage", StageTransition(previous="warm-up", stage="practice",
                                                                      reason="handled >= 100"))
    assert path == "/supervisor/stage"
    assert text_of(log) == ("stage warm-up -> practice: handled >= 100", "INFO")
    start = StageTransition(previous=None, stage="warm-up", reason="start")
    [(_, first)] = text_entries("supervisor/stage", start)
    assert text_of(first)[0] == "stage (none) -> warm-up: start"


@pytest.mark.parametrize(("kind", "level"), [("started", "INFO"), ("crashed", "WARN"), ("gave_up", "ERROR"),
                                             ("timeout", "WARN"), ("swapped", "INFO")])
def test_lifecycle_event_levels(kind, level):
    event = LifecycleEvent(actor="worker", kind=kind, detail="exit 3")
    [(path, log)] = text_entries("supervisor/events", event)
    assert path == "/supervisor/events"
    assert text_of(log) == (f"worker {kind}: exit 3", level)


def test_rejected_and_failed_are_warn_and_error():
    rejected = Rejected(key="demo/count", reason="wrong schema", offending_source="evil", total_rejected=1)
    rejected = stamp(rejected, source="worker")
    [(path, log)] = text_entries("rt/rejected/worker", rejected)
    text, level = text_of(log)
    assert path == "/rt/rejected/worker" and level == "WARN"
    assert "demo/count" in text and "wrong schema" in text and "evil" in text and "worker" in text
    [(path, log)] = text_entries("rt/failed/worker", HandlerFailed(key="demo/count", error="ValueError(2)",
                                                                   total_errors=1))
    assert path == "/rt/failed/worker"
    assert text_of(log)[1] == "ERROR" and "ValueError(2)" in text_of(log)[0]
    assert text_entries("demo/count", Count(value=1)) == []


@pytest.mark.parametrize("shape", [(4, 5, 3), (4, 5), (4, 5, 4), (4, 5, 1)])
def test_uint8_pictures_are_images(shape):
    assert isinstance(array_archetype(NDArray.from_numpy(np.zeros(shape, np.uint8))), rr.Image)


@pytest.mark.parametrize("a", [np.zeros((4, 5, 3), np.float32), np.zeros((4, 5, 7), np.uint8),
                               np.arange(6, dtype=np.int64), np.zeros((2, 3), bool),
                               np.zeros((0, 3), np.uint8)])
def test_other_arrays_are_tensors(a):
    with warnings.catch_warnings():
        warnings.simplefilter("error", RerunWarning)  # rerun warns, not raises, on data it cannot take
        assert isinstance(array_archetype(NDArray.from_numpy(a)), rr.Tensor)


def test_image_message_gives_an_image_at_the_field_path():
    msg = Image(frame=NDArray.from_numpy(np.zeros((8, 6, 3), np.uint8)))
    [(path, archetype)] = to_entries(IMAGE_KEY, msg)
    assert path == "/bench/image/frame" and isinstance(archetype, rr.Image)
    ping = Ping(t_ns=5, payload=NDArray.from_numpy(np.zeros(16, np.float64)))
    assert {p: type(a) for p, a in to_entries("bench/ping", ping)} == {
        "/bench/ping/t_ns": rr.Scalars, "/bench/ping/payload": rr.Tensor}


def test_message_with_nothing_numeric_is_a_debug_line():
    [(path, log)] = to_entries("supervisor/swap", SwapRequest(actor="worker", impl="square"))
    assert path == "/supervisor/swap"
    assert text_of(log) == ("SwapRequest: actor='worker', impl='square'", "DEBUG")
    assert len(summary_text(SwapRequest(actor="x" * 1000, impl="y"))) == 300


def test_recording_path_never_overwrites(tmp_path):
    assert recording_path(tmp_path, "run1") == tmp_path / "run1.rrd"
    (tmp_path / "run1.rrd").write_bytes(b"")
    assert recording_path(tmp_path, "run1") == tmp_path / "run1.part2.rrd"
    (tmp_path / "run1.part2.rrd").write_bytes(b"")
    assert recording_path(tmp_path, "run1") == tmp_path / "run1.part3.rrd"


def test_config_requires_a_safe_run_id():
    with pytest.raises(ValueError):
        RecorderConfig()
    with pytest.raises(ValueError):
        RecorderConfig(run_id="../evil")
    assert RecorderConfig(run_id="20260101-120000-ab12").out_dir == "recordings"


def test_recorder_is_registered():
    assert registry.lookup("recorder") is Recorder
    assert Recorder.inputs == {"**": "on_any"} and Recorder.outputs == ()


# ------------------------------------------------------------------------------------- a real recording


def verify(*paths: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(RERUN), "rrd", "verify", *map(str, paths)], capture_output=True, text=True,
                          timeout=60)


def record(tmp_path: Path, run_id: str = "run-test", **config) -> tuple[Recorder, Path]:
    bus = MemoryBus()
    recorder = Recorder(RecorderConfig(run_id=run_id, out_dir=str(tmp_path), **config))
    host = ActorHost(recorder, bus.transport())
    host.start()
    t = bus.transport()
    frame = np.random.default_rng(0).integers(0, 255, (12, 16, 3), dtype=np.uint8)
    messages = [
        ("supervisor/stage", StageTransition(previous=None, stage="warm-up", reason="run started")),
        ("supervisor/events", LifecycleEvent(actor="worker", kind="started", detail="impl double")),
        ("metrics/worker/handled", Metric(name="handled", value=1, unit="messages")),
        ("metrics/worker/handled", Metric(name="handled", value=2, unit="messages")),
        ("rt/rejected/worker", Rejected(key="demo/count", reason="wrong schema", offending_source="evil",
                                        total_rejected=1)),
        ("supervisor/events", LifecycleEvent(actor="worker", kind="crashed", detail="exit 3")),
        (IMAGE_KEY, Image(frame=NDArray.from_numpy(frame))),
    ]
    for seq, (key, msg) in enumerate(messages, start=1):
        t.publish(key, encode(msg.stamped(Header(seq=seq, source="test", sim_time=0.5 * seq))))
    t.publish("demo/count", b"garbage")  # rejected by the recorder's own host: recorded as well
    host.drain()  # handles the garbage's Rejected too (the memory bus delivers it at once)
    assert host.counters["handler_errors"] == 0
    host.stop()
    return recorder, recorder.path


def test_recording_is_a_valid_rrd_with_the_expected_entities(tmp_path):
    recorder, path = record(tmp_path)
    assert path == tmp_path / "run-test.rrd" and recorder.stream is None
    result = verify(path)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "1 file verified" in result.stdout + result.stderr

    reader = RrdReader(path)
    [store] = reader.recordings()
    assert (store.application_id, store.recording_id) == ("baltazar", "run-test")
    chunks = reader.stream().to_chunks()
    paths = {c.entity_path for c in chunks}
    assert {"/supervisor/stage", "/supervisor/events", "/metrics/worker/handled", "/rt/rejected/worker",
            "/rt/rejected/worker/total_rejected", "/bench/image/frame", "/rt/rejected/recorder"} <= paths
    timelines = {name for c in chunks if c.entity_path == "/metrics/worker/handled" and not c.is_static
                 for name in c.timeline_names}
    assert {"sim_time", "wall_time"} <= timelines
    image_rows = sum(c.num_rows for c in chunks if c.entity_path == "/bench/image/frame")
    metric_rows = sum(c.num_rows for c in chunks
                      if c.entity_path == "/metrics/worker/handled" and not c.is_static)
    assert (image_rows, metric_rows) == (1, 2)


def test_restart_in_the_same_run_writes_a_second_part(tmp_path):
    _, first = record(tmp_path, run_id="run-x")
    _, second = record(tmp_path, run_id="run-x")
    assert (first.name, second.name) == ("run-x.rrd", "run-x.part2.rrd")
    result = verify(first, second)
    assert result.returncode == 0 and "2 files verified" in result.stdout + result.stderr
    assert view.run_files(second) == [first, second] == view.run_files(first)


def test_an_empty_run_still_leaves_a_valid_file(tmp_path):
    recorder = Recorder(RecorderConfig(run_id="empty", out_dir=str(tmp_path / "new" / "dir")))
    host = ActorHost(recorder, MemoryBus().transport())
    host.start()
    host.stop()
    result = verify(recorder.path)
    assert result.returncode == 0, result.stdout + result.stderr


# ----------------------------------------------------------------------------------------------- view


def test_newest_recording(tmp_path):
    assert view.newest_recording(tmp_path / "missing") is None
    assert view.newest_recording(tmp_path) is None
    (tmp_path / "notes.txt").write_text("x")
    old, new = tmp_path / "a.rrd", tmp_path / "b.rrd"
    old.write_bytes(b"")
    new.write_bytes(b"")
    os.utime(old, (2_000_000_000, 2_000_000_000))
    os.utime(new, (1_000_000_000, 1_000_000_000))
    assert view.newest_recording(tmp_path) == old


def test_open_viewer_errors_are_one_readable_line(tmp_path):
    with pytest.raises(ValueError, match="no recordings in") as e:
        view.open_viewer(None, tmp_path)
    assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="recording not found: .*nope.rrd"):
        view.open_viewer(tmp_path / "nope.rrd", tmp_path)
    with pytest.raises(ValueError, match="not a recording file"):
        view.open_viewer(tmp_path, tmp_path)


def test_viewer_command_uses_the_rerun_beside_python(tmp_path):
    path = tmp_path / "r.rrd"
    assert view.viewer_command(path) == [str(RERUN), str(path)]
    part = tmp_path / "r.part2.rrd"
    assert view.viewer_command([path, part])[1:] == [str(path), str(part)]


def test_open_viewer_runs_the_viewer_on_the_whole_run(tmp_path, monkeypatch):
    for name in ("r1.rrd", "r1.part2.rrd", "other.rrd"):
        (tmp_path / name).write_bytes(b"")
    calls = []
    monkeypatch.setattr(view.subprocess, "call", lambda cmd: calls.append(cmd) or 0)
    assert view.open_viewer(tmp_path / "r1.part2.rrd", tmp_path) == 0
    assert calls == [[str(RERUN), str(tmp_path / "r1.rrd"), str(tmp_path / "r1.part2.rrd")]]


KILLED_CHILD = """
import sys
import schemas.all
from actors.recorder import Recorder, RecorderConfig
from runtime.host import ActorHost
from runtime.memory import MemoryBus
from schemas.base import Header
from schemas.metrics import Metric
from schemas.wire import encode

clock = [1000.0]
bus = MemoryBus()
recorder = Recorder(RecorderConfig(run_id="killed", out_dir=sys.argv[1], flush_s=2.0), wall_clock=lambda: clock[0])
host = ActorHost(recorder, bus.transport())
host.start()
for seq in range(1, 31):
    clock[0] += 0.125  # message 16 comes 2 s after the start: it and those before are written, the rest held
    msg = Metric(name="handled", value=seq).stamped(Header(seq=seq, source="test", sim_time=0.1 * seq))
    bus.transport().publish("metrics/worker/handled", encode(msg))
    host.drain()
recorder.stream.flush()  # wait for the write started at message 16 to reach the file
print("ready", flush=True)
sys.stdin.read()
"""


def test_a_hard_kill_loses_only_the_rows_held_since_the_last_write(tmp_path):
    with subprocess.Popen([sys.executable, "-c", KILLED_CHILD, str(tmp_path)], stdin=subprocess.PIPE,
                          stdout=subprocess.PIPE, text=True, cwd=Path(__file__).parents[2]) as child:
        try:
            assert child.stdout.readline().strip() == "ready"
        finally:
            child.kill()
            child.wait(timeout=30)
    path = tmp_path / "killed.rrd"
    assert verify(path).returncode != 0  # no footer: SIGKILL gave on_stop no chance
    lenient = subprocess.run([str(RERUN), "rrd", "verify", "--check-footers", "false", str(path)],
                             capture_output=True, text=True, timeout=60)
    assert lenient.returncode == 0, lenient.stdout + lenient.stderr
    with pytest.warns(RerunWarning, match="no footer"):
        reader = RrdReader(path)
    chunks = [c for c in reader.stream().to_chunks() if c.entity_path == "/metrics/worker/handled"
              and not c.is_static]
    assert [c.num_rows for c in chunks] == [16]  # one write of the first 2 s; the last 1.75 s held, lost


def metric_chunks(path: Path) -> list[int]:
    chunks = RrdReader(path).stream().to_chunks()
    return [c.num_rows for c in chunks if c.entity_path == "/metrics/worker/handled" and not c.is_static]


def feed_metrics(tmp_path: Path, n: int, dt: float, **config) -> Path:
    """``n`` metrics, ``dt`` seconds of the recorder's wall clock apart; the recording's path. The SDK batcher
    never flushes on its own (its real-time tick would split chunks at random): the recorder's clock decides."""
    clock = [1000.0]
    bus = MemoryBus()
    recorder = Recorder(RecorderConfig(run_id="batch", out_dir=str(tmp_path), **config), wall_clock=lambda: clock[0],
                        batcher_config=rr.ChunkBatcherConfig.NEVER())
    host = ActorHost(recorder, bus.transport())
    host.start()
    for seq in range(1, n + 1):
        clock[0] += dt
        msg = Metric(name="handled", value=seq).stamped(Header(seq=seq, source="test", sim_time=0.01 * seq))
        bus.transport().publish("metrics/worker/handled", encode(msg))
        host.drain()
    host.stop()
    assert verify(recorder.path).returncode == 0
    return recorder.path


def test_rows_are_written_in_chunks_of_one_flush_period(tmp_path):
    # 96 rows 1/16 s apart with a 1 s flush period: writes after rows 16, 32, ..., 96; on_stop: none left
    assert metric_chunks(feed_metrics(tmp_path / "a", 96, 0.0625, flush_s=1.0)) == [16] * 6
    # before batching: one chunk per 0.2 s (the first write after 0.25 s)
    assert metric_chunks(feed_metrics(tmp_path / "b", 96, 0.0625, batch=False)) == [4] * 24
    # the batched rows keep their times and values
    chunk = [c for c in RrdReader(tmp_path / "a" / "batch.rrd").stream().to_chunks()
             if c.entity_path == "/metrics/worker/handled" and not c.is_static][0]
    assert {"sim_time", "wall_time"} <= set(chunk.timeline_names)


def test_a_tick_writes_the_held_rows_when_no_message_comes(tmp_path):
    clock = [1000.0]
    recorder = Recorder(RecorderConfig(run_id="idle", out_dir=str(tmp_path), flush_s=2.0),
                        wall_clock=lambda: clock[0])
    recorder.on_start()
    try:
        recorder.on_any("metrics/worker/handled", stamp(Metric(name="handled", value=1.0)))
        assert recorder.held.rows >= 1
        clock[0] += 1.0
        recorder.on_tick(0.0)
        assert recorder.held.rows >= 1  # not yet due
        clock[0] += 1.0
        recorder.on_tick(0.0)
        assert recorder.held.rows == 0
    finally:
        recorder.on_stop()
    assert Recorder.period_s is not None and Recorder.period_s < recorder.cfg.flush_s


# ------------------------------------------------------------------------- batched = row by row, in content


def _arr(a, dtype=np.float64) -> NDArray:
    return NDArray.from_numpy(np.asarray(a, dtype=dtype))


def every_kind_of_message(ticks: int) -> list[tuple[str, object]]:
    """A bit of everything the recorder converts, over ``ticks`` ticks, stamped."""
    geometry = SceneGeometry(bodies=[BodyGeometry(name=n, group="robot", shapes=[Shape(kind="box", size=(0.1,))])
                                     for n in ("palm", "arm_1", "table")])
    bodies = ["palm", "arm_1", "table", "ghost"]  # ghost: not in the geometry
    rgb = np.random.default_rng(1).integers(0, 255, (12, 16, 3), dtype=np.uint8)
    start = StageTransition(previous=None, stage="s1", reason="start")
    messages: list[tuple[str, object]] = [(GEOMETRY_KEY, geometry), ("supervisor/stage", start)]
    for t in range(ticks):
        position = np.zeros((4, 3))
        position[:2] = 0.01 * t  # palm and arm_1 move, table and ghost stay
        quaternion = np.tile([np.cos(0.1 * t), 0.0, np.sin(0.1 * t), 0.0], (4, 1))
        quaternion[2:] = (1.0, 0.0, 0.0, 0.0)
        messages += [
            (POSES_KEY, Poses(tick=t, names=bodies, position=_arr(position), quaternion=_arr(quaternion))),
            (JOINTS_KEY, JointState(tick=t, names=["a", "b"], q=_arr([0.1 * t, -0.2]), dq=_arr([1.0, 2.0 * t]))),
            (MOTORS_KEY, MotorState(tick=t, names=["m"], position=_arr([0.1 * t]), target=_arr([0.2]),
                                    effort=_arr([0.3]), clamped=["m"] if t == 2 else [])),
            (TOUCH_KEY, Touch(tick=t, sensors=["index", "palm"], force=_arr([0.5 * t, 0.0] if t != 3 else [1.0]),
                              contact=[t > 1, False], threshold_n=0.5)),  # tick 3: a force short, skipped
            (EYE_KEYS["left"], EyeImage(tick=t, eye="left", rgb=_arr(np.roll(rgb, t, axis=1), np.uint8),
                                        fx=20.0, fy=20.0, cx=8.0, cy=6.0)),
            (FIXATION_KEY, FixationPoint(tick=t, x=0.1 * t if t % 2 else None, valid=bool(t % 2))),
            ("demo/processed", Processed(input_seq=t + 1, input_source="counter", value=2.0 * t, impl="double")),
            ("bench/ping", Ping(t_ns=t, payload=_arr(np.arange(3) * t))),
            ("supervisor/swap", SwapRequest(actor="worker", impl=f"v{t}")),
            ("metrics/worker/handled", Metric(name="handled", value=t, unit="messages")),
        ]
    messages += [("supervisor/events", LifecycleEvent(actor="worker", kind="crashed", detail="exit 3")),
                 ("rt/rejected/worker", Rejected(key="demo/count", reason="bad", total_rejected=1)),
                 ("rt/failed/worker", HandlerFailed(key="demo/count", error="ValueError()", total_errors=1)),
                 (COMMAND_REJECTED_KEY, CommandRejected(reason="NaN", command_source="babbler")),
                 ("recogniser/likelihood", GraspLikelihoodModel(
                     features="motor", feature_names=["a", "b"], trained_on=2, label="IV", kernels=[MixtureKernel(
                         object="blue", grasp="power", weight=1.0, mean=_arr([0.5, 1.0]),
                         covariance=_arr(np.diag([0.01, 0.04])))]))]
    return [(key, msg.stamped(Header(seq=seq, source="test", sim_time=0.02 * seq)))
            for seq, (key, msg) in enumerate(messages, start=1)]


def record_directly(tmp_path: Path, messages, **config) -> Path:
    """Feed ``messages`` to a recorder (no host), its wall clock a function of the message's position."""
    clock = [1000.0]
    recorder = Recorder(RecorderConfig(run_id="same", out_dir=str(tmp_path), **config), wall_clock=lambda: clock[0],
                        batcher_config=rr.ChunkBatcherConfig.NEVER())
    recorder.on_start()
    for i, (key, msg) in enumerate(messages):
        clock[0] = 1000.0 + 0.25 * i
        recorder.on_any(key, msg)
    recorder.on_stop()
    return recorder.path


def content(path: Path) -> list[tuple]:
    """Every row of the recording but the properties (start time, pid): entity, static or its two times, and
    the component values, in a canonical order; log_time (rr.log's alone) and row ids left out."""
    rows = []
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.entity_path.startswith("/__properties"):
            continue
        batch = chunk.to_record_batch()
        columns = {name: (col.cast(pa.int64()) if pa.types.is_temporal(col.type) else col).to_pylist()
                   for name, col in zip(batch.schema.names, batch.columns, strict=True)
                   if name not in ("rerun.controls.RowId", "log_time")}
        for i in range(batch.num_rows):
            rows.append((chunk.entity_path, chunk.is_static, *sorted((k, repr(v[i])) for k, v in columns.items())))
    return sorted(rows)


def test_batched_rows_are_the_rows_logged_one_by_one(tmp_path):
    """The batching recorder holds plain numbers and builds columns; ``batch = false`` logs the pure conversions'
    archetypes (:func:`to_entries`) with ``rr.log``: the same recording, chunked differently."""
    messages = every_kind_of_message(6)
    config = {"eye_every": 2, "eye_jpeg_quality": 75}
    batched = record_directly(tmp_path / "batched", messages, flush_s=0.6, **config)  # several writes
    one_by_one = record_directly(tmp_path / "unbatched", messages, batch=False, **config)
    assert verify(batched).returncode == 0 and verify(one_by_one).returncode == 0
    rows = content(batched)
    assert rows == content(one_by_one)
    paths = {r[0] for r in rows}
    assert {"/world/robot/palm", "/world/unknown/ghost", "/body/joints/b/dq", "/body/motors/m/effort",
            "/body/touch/index", "/body/eyes/left/rgb", "/eyes/fixation/x", "/eyes/fixation/valid",
            "/demo/processed/value", "/bench/ping/payload", "/supervisor/swap", "/metrics/worker/handled",
            "/body/motors", "/body/command_rejected", "/rt/failed/worker", "/recogniser/likelihood/IV/kernels"} <= paths
    count = {p: sum(1 for r in rows if r[0] == p and not r[1]) for p in paths}
    assert count["/world/robot/palm"] == 6 and count["/world/robot/table"] == 1  # the table did not move
    assert count["/body/touch/index"] == 5 and count["/body/eyes/left/rgb"] == 3 and count["/eyes/fixation/x"] == 3
    assert count["/body/motors"] == 2  # clamped at tick 2, free again at tick 3


def test_jpeg_images_are_the_bytes_rerun_compresses():
    a = np.random.default_rng(2).integers(0, 255, (12, 16, 3), dtype=np.uint8)
    for picture in (a, a[:, :, :1], a[:, :, 0]):
        ours = array_archetype(NDArray.from_numpy(np.ascontiguousarray(picture)), jpeg_quality=60)
        theirs = rr.Image(picture).compress(jpeg_quality=60)
        assert isinstance(ours, rr.EncodedImage)
        assert ours.blob.as_arrow_array().to_pylist() == theirs.blob.as_arrow_array().to_pylist()
        assert ours.media_type.as_arrow_array().to_pylist() == ["image/jpeg"]
    rgba = NDArray.from_numpy(np.zeros((4, 5, 4), np.uint8))
    assert isinstance(array_archetype(rgba, jpeg_quality=60), rr.Image)  # JPEG has no alpha: kept raw


def test_held_rows_are_plain_numbers_until_written(tmp_path):
    held = RowBatcher(max_rows=3)
    paths = ["/s/a", "/s/b"]
    assert not held.series("k", lambda: paths, [1.0, 2.0], 0.0, 1000.0)
    assert not held.series("k", lambda: paths, [3.0, 4.0], 0.1, 1000.1)
    assert held.rows == 4
    assert held.series("k", lambda: paths, [5.0, 6.0], 0.2, 1000.2)  # 3 rows: time to write
    poses = np.array([[0, 0, 0, 1, 0, 0, 0], [1, 2, 3, 0, 0, 0, 1]], dtype=float)
    assert not held.poses("p", lambda: ["/w/a", "/w/b"], poses, np.array([False, True]), 0.2, 1000.2)
    assert not held.text("/t", "hello", "WARN", 0.2, 1000.2)
    assert held.rows == 8
    stream = rr.RecordingStream("baltazar", recording_id="held", batcher_config=rr.ChunkBatcherConfig.NEVER())
    stream.set_sinks(rr.FileSink(str(tmp_path / "held.rrd")))
    assert held.flush(stream) == 8 and held.rows == 0 and held.chunks_sent == 4  # /s/a, /s/b, /w/b, /t
    stream.flush()
    stream.disconnect()
    chunks = {c.entity_path: c for c in RrdReader(tmp_path / "held.rrd").stream().to_chunks()}
    assert "/w/a" not in chunks  # never moved
    assert chunks["/s/b"].to_record_batch().column("Scalars:scalars").to_pylist() == [[2.0], [4.0], [6.0]]
    assert chunks["/w/b"].to_record_batch().column("Transform3D:quaternion").to_pylist() == [[[0.0, 0.0, 1.0, 0.0]]]
    assert chunks["/t"].to_record_batch().column("TextLog:level").to_pylist() == [["WARN"]]


def test_a_posterior_per_grasp_is_one_series_per_grasp_and_its_crop_an_image() -> None:
    from actors.recorder import scalars_and_arrays
    from schemas.recognition import GraspPosterior

    msg = GraspPosterior(sequence=3, tick=90, object="blue", features="motor", posterior={"precision": 0.25,
                         "power": 0.75}, frames_fused=4, crop=NDArray.from_numpy(np.zeros((16, 16), np.uint8)))
    scalars, arrays = scalars_and_arrays(msg)
    assert scalars["posterior/precision"] == 0.25 and scalars["posterior/power"] == 0.75
    assert scalars["frames_fused"] == 4 and list(arrays) == ["crop"]
    assert scalars == msg.scalars()


def test_likelihood_kernels_are_ellipsoids_in_feature_space():
    from schemas.recognition import GraspLikelihoodModel, MixtureKernel

    def kernel(obj, grasp, w, mu, sd):
        cov = np.diag(np.square(sd)).astype(np.float64)
        return MixtureKernel(object=obj, grasp=grasp, weight=w, mean=NDArray.from_numpy(np.array(mu, float)),
                             covariance=NDArray.from_numpy(cov))

    # four motor features; the means differ along motors 1, 3 and 4 only: those three are drawn
    msg = GraspLikelihoodModel(features="motor", feature_names=["m_index", "m_thumb_rot", "m_thumb_close",
                                                                "m_fingers"], trained_on=3, kernels=[
        kernel("blue", "power", 0.6, [1.0, 1.5, 0.5, 1.2], [0.1, 0.2, 0.3, 0.4]),
        kernel("blue", "power", 0.4, [0.9, 1.5, 0.6, 1.1], [0.1, 0.1, 0.1, 0.1]),
        kernel("blue", "precision", 1.0, [0.6, 1.5, 0.4, 0.2], [0.2, 0.2, 0.2, 0.2]),
        kernel(None, "power", 1.0, [0.95, 1.5, 0.55, 1.15], [0.1, 0.1, 0.1, 0.1])])
    entries = dict(to_entries("recogniser/likelihood", msg))
    assert set(entries) == {"/recogniser/likelihood", "/recogniser/likelihood/kernels",
                            "/recogniser/likelihood/pooled"}
    text = entries["/recogniser/likelihood"]
    assert isinstance(text, rr.TextLog)
    assert text.text.as_arrow_array().to_pylist()[0].endswith("drawn in m_index, m_thumb_close, m_fingers")
    ell = entries["/recogniser/likelihood/kernels"]
    assert isinstance(ell, rr.Ellipsoids3D)
    centres = ell.centers.as_arrow_array().to_numpy(zero_copy_only=False)
    np.testing.assert_allclose(np.stack(centres), [[1.0, 0.5, 1.2], [0.9, 0.6, 1.1], [0.6, 0.4, 0.2]])
    halves = np.stack(ell.half_sizes.as_arrow_array().to_numpy(zero_copy_only=False))
    np.testing.assert_allclose(np.sort(halves[0]), [0.1, 0.3, 0.4])  # one sigma along each axis
    assert len(entries["/recogniser/likelihood/pooled"].centers.as_arrow_array()) == 1
