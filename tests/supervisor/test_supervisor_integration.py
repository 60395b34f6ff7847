"""The supervisor over a real router with real actor processes."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh

import schemas.all  # noqa: F401
from runtime.zenoh_config import client_config
from runtime.zenoh_transport import ZenohTransport
from schemas.base import Header
from schemas.demo import COUNT_KEY, PROCESSED_KEY, Processed
from schemas.metrics import Metric
from schemas.wire import decode, encode
from tests.supervisor.conftest import Run, cli, free_port, pid_alive, write_config

pytestmark = pytest.mark.integration


def actor_state(status: dict, name: str) -> dict:
    return next(a for a in status["run"]["actors"] if a["name"] == name)


def counters(status: dict, name: str) -> dict | None:
    live = [a for a in status["actors"] if a["name"] == name and a["state"] == "active"]
    return live[0]["counters"] if live else None


def watch_handled(run: Run, timeout_s: float = 30.0) -> tuple[ZenohTransport, list[tuple[int, float]]]:
    """A session (close it) collecting every value of the worker's ``handled`` metric, in arrival order, with the
    input it was for (the ``input_seq`` of the :class:`Processed` published just before it). It subscribes as soon
    as the run's router takes a connection, before the actors (started after the router, a second or more to come
    up) can publish: waiting for the first status answer could leave it seconds late on a loaded machine."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            bus = ZenohTransport(client_config([run.endpoint]))
            break
        except zenoh.ZError:
            if run.proc.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(f"the run's router took no connection: {run.stop()}") from None
            time.sleep(0.05)
    handled: list[tuple[int, float]] = []
    last_input = 0

    def on_processed(key: str, payload: bytes) -> None:
        nonlocal last_input
        last_input = decode(key, payload).input_seq

    # ZenohTransport keeps the arrival order across its subscriptions: a metric comes right after its Processed.
    bus.subscribe(PROCESSED_KEY, on_processed)
    bus.subscribe("metrics/worker/handled",
                  lambda key, payload: handled.append((last_input, decode(key, payload).value)))
    return bus, handled


def test_stage_advances_and_shutdown_leaves_no_orphans(tmp_path, port):
    run = Run(write_config(tmp_path / "c.toml", port, tmp_path / "rec", threshold=20), port)
    status = run.wait_for_status(lambda s: s["run"]["stage"] == "second")
    pids = [a["pid"] for a in status["run"]["actors"]]
    assert len(pids) == 2 and all(pid_alive(p) for p in pids)
    out = run.stop(signal.SIGTERM)
    assert run.proc.returncode == 0, out
    assert "stage first -> second: metrics/worker/handled" in out
    assert not [p for p in pids if pid_alive(p)], "actor processes outlived the supervisor"


def test_a_stage_whose_protocol_ends_before_its_gate_ends_the_run_saying_why(tmp_path, port):
    config = write_config(tmp_path / "c.toml", port, tmp_path / "rec", threshold=100000)
    text = config.read_text()
    config.write_text(text.replace('threshold = 100000 }]', 'threshold = 100000 }]\n'
                                   'done_when = [{ metric = "metrics/worker/handled", threshold = 15 }]', 1))
    assert config.read_text() != text
    run = Run(config, port)
    out, _ = run.proc.communicate(timeout=60)  # no signal: it ends by itself
    assert run.proc.returncode == 0, out
    assert "stage first gate not passed: metrics/worker/handled" in out and "(needs >= 100000)" in out, out
    assert "stage first: its protocol is over and its gate did not pass: the run ends" in out, out
    assert "-> second" not in out, out


def test_crashed_actor_restarts_from_its_checkpoint(tmp_path, port):
    config = write_config(tmp_path / "c.toml", port, tmp_path / "rec", worker_config="{ crash_on = 60 }",
                          threshold=1000)
    # The counter comes in stage second, on the test's word once the worker listens: started together, the worker
    # could come up after the counter had sent input 60 (seen on a loaded machine), and never crash.
    first = 'name = "first"\nactors = ["{}"]\nadvance = [{{ metric = "metrics/{}"'  # (its threshold stays 1000)
    text = config.read_text()
    config.write_text(text.replace(first.format('counter", "worker', "worker/handled"),
                                   first.format("worker", "test/go")))
    assert config.read_text() != text
    run = Run(config, port)
    session, handled = watch_handled(run)
    try:
        run.wait_for_status(lambda s: counters(s, "worker") is not None, timeout_s=90)  # (it subscribed, then answered)
        session.publish("metrics/test/go", encode(Metric(name="go", value=1000).stamped(Header(seq=1, source="test"))))
        status = run.wait_for_status(lambda s: actor_state(s, "worker")["restarts"] >= 1
                                     and (counters(s, "worker") or {}).get("messages_in", 0) > 5, timeout_s=90)
    finally:
        session.close()
        out = run.stop()
    assert "worker: crashed - exit code 3" in out and "worker: restarting" in out
    assert actor_state(status, "worker")["state"] == "running"
    values = [v for _, v in handled]
    assert values == sorted(set(values)), handled  # the metric never goes back or repeats
    before = [(i, v) for i, v in handled if i < 60]
    after = [(i, v) for i, v in handled if i > 60]  # (input 60 crashed it)
    assert before and after, handled
    # The worker counts every input it handles, from the first that reached it (the first one, as it listened before
    # the counter started; this does not rely on it): before the crash, handled = input - missed.
    missed = {i - v for i, v in before}
    assert len(missed) == 1, handled
    # What it learned before the crash survives: its checkpoint after input 59 (59 - missed handled) is where it
    # resumes, the first input handled after the restart being its (60 - missed)th. (Its last metrics before
    # os._exit may die unsent in the Zenoh session's queue: a hard crash flushes nothing. They are not needed.)
    assert after[0][1] == 60 - missed.pop(), handled


def test_actor_that_keeps_crashing_is_given_up(tmp_path, port):
    run = Run(write_config(tmp_path / "c.toml", port, tmp_path / "rec", worker_config="{ crash_after = 3 }",
                           threshold=1000), port)
    status = run.wait_for_status(lambda s: actor_state(s, "worker")["state"] == "gave_up")
    out = run.stop()
    assert actor_state(status, "worker")["restarts"] == 2
    assert "worker: gave_up - exit code 3; 3 crashes within 30 s; not restarting" in out
    assert actor_state(status, "counter")["state"] == "running"


def test_swap_loses_and_repeats_no_input(tmp_path, port):
    run = Run(write_config(tmp_path / "c.toml", port, tmp_path / "rec", threshold=1000, period=0.005), port)
    run.wait_for_status(lambda s: (counters(s, "worker") or {}).get("messages_in", 0) > 20)
    session = zenoh.open(client_config([run.endpoint]))
    got: list[Processed] = []
    session.declare_subscriber(PROCESSED_KEY, lambda s: got.append(decode(str(s.key_expr), s.payload.to_bytes())))
    try:
        time.sleep(0.5)
        for impl in ("square", "double", "square"):
            r = cli("swap", "worker", "--impl", impl, "--connect", run.endpoint)
            assert r.returncode == 0, r.stderr
            time.sleep(0.3)
        time.sleep(0.5)
    finally:
        session.close()
        run.stop()
    inputs = [m.input_seq for m in got]
    assert inputs == list(range(inputs[0], inputs[0] + len(inputs))), "gap or duplicate in handled inputs"
    outputs = [m.header.seq for m in got]
    assert outputs == list(range(outputs[0], outputs[0] + len(outputs))), "gap or duplicate in output numbering"
    impls = [m.impl for m in got]
    changes = [impls[i] for i in range(len(impls)) if i == 0 or impls[i] != impls[i - 1]]
    assert changes == ["double", "square", "double", "square"]
    assert len(got) > 100


def test_malformed_payload_from_raw_client_is_rejected_and_actor_survives(tmp_path, port):
    run = Run(write_config(tmp_path / "c.toml", port, tmp_path / "rec", threshold=1000), port)
    run.wait_for_status(lambda s: counters(s, "worker") is not None)
    session = zenoh.open(client_config([run.endpoint]))
    try:
        time.sleep(0.3)
        session.put(COUNT_KEY, b"\x00not an envelope")
        wrong = Processed(input_seq=1, input_source="x", value=1.0, impl="x").stamped(Header(seq=1, source="intruder"))
        session.put(COUNT_KEY, encode(wrong))
        before = run.wait_for_status(lambda s: (counters(s, "worker") or {}).get("rejected") == 2)
        after = run.wait_for_status(lambda s: counters(s, "worker")["messages_in"]
                                    > counters(before, "worker")["messages_in"] + 10)
    finally:
        session.close()
        out = run.stop()
    assert counters(after, "worker")["rejected"] == 2
    assert "worker rejected a message on demo/count: wrong schema schemas.demo.Processed" in out
    assert "not a Baltazar envelope" in out


def test_taken_port_gives_one_clear_line(tmp_path, port):
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))
        s.listen()
        r = cli("run", "--config", str(write_config(tmp_path / "c.toml", port, tmp_path / "rec")), "--duration", "5")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "port is taken" in lines[0], r.stderr


def rerun_verify(path) -> subprocess.CompletedProcess:
    rerun = Path(sys.executable).parent / "rerun"
    return subprocess.run([str(rerun), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_recording_of_an_interrupted_run_passes_rrd_verify(tmp_path, port, sig):
    grpc_port = free_port()
    config = write_config(tmp_path / "c.toml", port, tmp_path / "rec", threshold=20, record=True, grpc_port=grpc_port)
    run = Run(config, port, "--run-id", "interrupted", "--serve")
    run.wait_for_status(lambda s: s["run"]["stage"] == "second")
    with socket.create_connection(("127.0.0.1", grpc_port), timeout=5):
        pass  # a viewer could attach to the live gRPC stream
    out = run.stop(sig)
    assert run.proc.returncode == 0, out
    rrd = tmp_path / "rec" / "interrupted.rrd"
    result = rerun_verify(rrd)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "1 file verified" in (result.stdout + result.stderr)
    from rerun.chunk import RrdReader

    entities = {str(c.entity_path) for c in RrdReader(str(rrd)).stream().to_chunks()}
    assert {"/metrics/worker/handled", "/supervisor/stage", "/supervisor/events", "/demo/count/value"} <= entities


@pytest.mark.parametrize("fresh", [False, True])
def test_a_stage_that_configures_an_actor_restarts_it_fresh_or_from_its_checkpoint(tmp_path, port, fresh):
    config = write_config(tmp_path / "c.toml", port, tmp_path / "rec", threshold=20)
    second = 'name = "second"\nactors = ["counter", "worker"]'
    config.write_text(config.read_text().replace(second, second + "\nconfigure = { worker = { config = "
                                                 f"{{ crash_on = 100000 }}, fresh = {str(fresh).lower()} }} }}"))
    assert "configure" in config.read_text()
    run = Run(config, port)
    session, inputs_handled = watch_handled(run)
    try:
        status = run.wait_for_status(lambda s: s["run"]["stage"] == "second"
                                     and actor_state(s, "worker")["instance"] != "double-1"
                                     and (counters(s, "worker") or {}).get("messages_in", 0) > 10, timeout_s=90)
    finally:
        session.close()
        out = run.stop()
    handled = [v for _, v in inputs_handled]
    assert "worker: reconfigured" in out, out
    assert actor_state(status, "worker")["state"] == "running"
    kept = sorted(p.name for p in (tmp_path / "rec").glob("*/checkpoints/worker.before-second.ckpt*"))
    after = handled[next(i for i, v in enumerate(handled) if v >= 20) + 1:]  # the metrics after the gate's
    assert after, handled
    if fresh:  # started anew: it counts from 1 again, its checkpoint kept beside
        assert kept and min(after) < 10 and "a fresh start for stage second" in out
    else:  # from its checkpoint: what it learned goes on (no value repeats or goes back)
        assert not kept and min(after) >= 20 and handled == sorted(set(handled))
