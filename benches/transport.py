"""``baltazar bench transport``: the actor runtime over Zenoh against a raw TCP socket pair.

One run measures, between two actor processes that talk through this process's embedded router with
the runtime's schema validation on both sides:

* the one-way latency of a small :class:`~schemas.demo.Ping` (half the round trip ping -> ``echo``
  -> pong, ``time.perf_counter_ns``, after a warm-up), p50 and p99;
* the sustained rate of 320x240x3 uint8 :class:`~schemas.demo.Image` messages: the driver publishes
  ``n_images`` as fast as its host allows, the ``echo`` actor acknowledges each one, and the clock
  stops at the last acknowledgement (publishers are reliable and blocking, so none should be lost;
  losses are reported);

and the same two figures for a Python TCP socket pair between two processes (``TCP_NODELAY``,
length-prefixed frames of the same sizes, the same acknowledgement scheme), then the ratios.

Child processes report back as one JSON line on stdout. Zenoh's shared memory transport is left at
its default (on, with implicit SHM for payloads over 3 KiB); the driver reports whether its link to
the router negotiated SHM and whether an image-sized probe actually crossed the router in SHM.
"""

from __future__ import annotations

import json
import math
import os
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
IMAGE_SHAPE = (240, 320, 3)
IMAGE_BYTES = IMAGE_SHAPE[0] * IMAGE_SHAPE[1] * IMAGE_SHAPE[2]
PROBE_KEY = "bench/probe/shm"
KEYS_OUT = (
    "latency_p50_us", "latency_p99_us", "raw_latency_p50_us", "image_msgs_per_s", "raw_image_msgs_per_s",
)
LATENCY_TARGET_RATIO = 2.0
IMAGE_RATE_TARGET = 1000.0


# ------------------------------------------------------------------------------------------ helpers


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _percentile(values: list[float], q: float) -> float:
    """Nearest-rank percentile (``q`` in 0..100) of a non-empty list."""
    ordered = sorted(values)
    rank = max(1, math.ceil(q / 100.0 * len(ordered)))
    return ordered[min(rank, len(ordered)) - 1]


def _latency_summary(rtts_ns: list[int]) -> dict[str, float]:
    one_way_us = [r / 2000.0 for r in rtts_ns]
    return {
        "p50_us": _percentile(one_way_us, 50),
        "p99_us": _percentile(one_way_us, 99),
        "mean_us": sum(one_way_us) / len(one_way_us),
        "min_us": min(one_way_us),
        "samples": len(one_way_us),
    }


def _ping_wire_size() -> int:
    """Length of an encoded, stamped small Ping: the raw baseline sends payloads of this size."""
    from schemas.base import Header
    from schemas.demo import Ping
    from schemas.wire import encode

    return len(encode(Ping(t_ns=time.perf_counter_ns()).stamped(Header(seq=1, source="bench_driver"))))


class _Child:
    """A Python child process running one role of this module; stderr goes to a temporary file."""

    def __init__(self, code: str, args: list[str], stdout: int | None = subprocess.PIPE,
                 stdin: int | None = subprocess.DEVNULL) -> None:
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
        env.setdefault("PYTHONUNBUFFERED", "1")
        self.err = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(
            [sys.executable, "-c", code, *args], stdout=stdout, stderr=self.err, stdin=stdin,
            env=env, cwd=str(ROOT), text=True,
        )

    def result(self, timeout: float) -> dict[str, Any]:
        """The JSON object the child printed last, once it exits."""
        try:
            out, _ = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            msg = f"benchmark child timed out after {timeout:.0f} s; stderr: {self.stderr()}"
            raise RuntimeError(msg) from None
        lines = [ln for ln in (out or "").splitlines() if ln.startswith("{")]
        if self.proc.returncode != 0 or not lines:
            msg = f"benchmark child failed (exit {self.proc.returncode}); stderr: {self.stderr()}"
            raise RuntimeError(msg)
        return json.loads(lines[-1])

    def stderr(self, tail: int = 2000) -> str:
        self.err.seek(0)
        return self.err.read().decode(errors="replace")[-tail:].strip() or "(empty)"

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=3)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=3)
        for pipe in (self.proc.stdout, self.proc.stdin):
            if pipe:
                pipe.close()
        self.err.close()


_ROLE = "from benches.transport import _child_main; _child_main()"
_ECHO = (
    "import sys; from runtime.process import run_actor_process; "
    "sys.exit(run_actor_process('echo', None, [sys.argv[1]], instance='bench'))"
)


def _child_main() -> None:
    """Entry point of the child processes: ``argv[1]`` is the role, ``argv[2]`` its JSON arguments."""
    role, args = sys.argv[1], json.loads(sys.argv[2])
    if role == "driver":
        result = _zenoh_driver(**args)
    elif role == "zenoh_echo":
        result = _zenoh_echo(**args)
    elif role == "raw_echo":
        result = _raw_echo(**args)
    elif role == "raw_driver":
        result = _raw_driver(**args)
    else:
        raise SystemExit(f"unknown role {role}")
    print(json.dumps(result), flush=True)


# ------------------------------------------------------------------------------- zenoh + runtime side


def _driver_actor_class():
    """The driver, an ordinary actor run by an :class:`~runtime.host.ActorHost`: every ping and image
    it sends is stamped and encoded by its host, every pong and ack decoded and validated."""
    import numpy as np

    from runtime.actor import Actor
    from schemas.base import NDArray
    from schemas.demo import IMAGE_ACK_KEY, IMAGE_KEY, PING_KEY, PONG_KEY, Count, Image, Ping

    class BenchDriver(Actor):
        name = "bench_driver"
        inputs = {PONG_KEY: "on_pong", IMAGE_ACK_KEY: "on_ack"}
        outputs = (PING_KEY, IMAGE_KEY)

        def __init__(self, n_ping: int, n_images: int, warmup_pings: int, warmup_images: int) -> None:
            super().__init__()
            self.n_ping, self.n_images = n_ping, n_images
            self.warmup_pings, self.warmup_images = warmup_pings, warmup_images
            self.period_s = 0.25  # the tick resends a ping lost before the echo's route existed
            frame = np.random.default_rng(0).integers(0, 256, IMAGE_SHAPE, dtype=np.uint8)
            self.image = Image(frame=NDArray.from_numpy(frame))
            self.phase = "ping"
            self.sent_ns = 0
            self.pongs = 0
            self.resent = 0
            self.rtts: list[int] = []
            self.acks = 0
            self.image_t0 = self.image_t1 = 0
            self.before_images: Any = None  # called once in the dispatch loop before the image blast
            self.done = threading.Event()

        def _ping(self):
            self.sent_ns = time.perf_counter_ns()
            return [(PING_KEY, Ping(t_ns=self.sent_ns))]

        def on_start(self):
            return self._ping()

        def on_tick(self, sim_time: float):
            if self.phase == "ping" and time.perf_counter_ns() - self.sent_ns > 500_000_000:
                self.resent += 1
                return self._ping()
            return None

        def on_pong(self, msg: Ping):
            now = time.perf_counter_ns()
            if self.phase != "ping" or msg.t_ns != self.sent_ns:
                return None  # the answer to a resent ping
            self.pongs += 1
            if self.pongs > self.warmup_pings:
                self.rtts.append(now - msg.t_ns)
            if len(self.rtts) < self.n_ping:
                return self._ping()
            if self.before_images is not None:
                self.before_images()
            self.phase = "image_warmup"
            return self._images(self.warmup_images)

        def _images(self, n: int):
            if n == 0:  # no warm-up: go straight on
                return self._start_images()
            return ((IMAGE_KEY, self.image) for _ in range(n))

        def _start_images(self):
            self.phase = "images"
            self.acks = 0
            self.image_t0 = time.perf_counter_ns()
            return self._images(self.n_images)

        def on_ack(self, msg: Count):
            now = time.perf_counter_ns()
            self.acks += 1
            if self.phase == "image_warmup" and self.acks == self.warmup_images:
                return self._start_images()
            if self.phase == "images":
                self.image_t1 = now
                if self.acks >= self.n_images:
                    self.phase = "done"
                    self.done.set()
            return None

    return BenchDriver


def _shm_probe(transport, endpoint: str) -> bool | None:
    """Send image-sized payloads through the router to a second client session of this process: True
    if they arrive in shared memory once it is set up (the first one may not: the pool is made lazily),
    None if none arrived."""
    import zenoh

    from runtime.zenoh_config import client_config

    got: list[bool] = []
    enough = threading.Event()
    other = zenoh.open(client_config([endpoint]))
    try:
        def cb(sample: zenoh.Sample) -> None:
            got.append(sample.payload.as_shm() is not None)
            if len(got) >= 3:
                enough.set()

        sub = other.declare_subscriber(PROBE_KEY, cb)
        for _ in range(40):  # the subscription takes a moment to reach the router
            transport.session.put(PROBE_KEY, bytes(IMAGE_BYTES))
            if enough.wait(0.05):
                break
        sub.undeclare()
    finally:
        other.close()
    return got[-1] if got else None


def _shm_link(session) -> bool | None:
    """Whether this session's transport to the router negotiated shared memory; None if unknown."""
    try:
        return any(t.is_shm for t in session.info.transports())
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException:  # noqa: BLE001 - zenoh 1.10 panics here (PanicException) in lowlatency mode
        return None


def _zenoh_driver(endpoint: str, ping_size: int, n_ping: int, n_images: int, warmup_pings: int,
                  warmup_images: int, timeout_s: float) -> dict[str, Any]:
    import schemas.all  # noqa: F401 - declare every key
    from runtime.host import ActorHost
    from runtime.zenoh_config import client_config
    from runtime.zenoh_transport import ZenohTransport
    from schemas.runtime import alive_key

    transport = ZenohTransport(client_config([endpoint]))
    try:
        deadline = time.monotonic() + 20
        while not transport.alive(alive_key("echo", "*")):
            if time.monotonic() > deadline:
                raise RuntimeError("the echo actor did not come up")
            time.sleep(0.05)
        shm_link = _shm_link(transport.session)
        probe: dict[str, Any] = {}
        actor = _driver_actor_class()(n_ping, n_images, warmup_pings, warmup_images)
        actor.before_images = lambda: probe.setdefault("shm", _shm_probe(transport, endpoint))
        host = ActorHost(actor, transport, instance="bench")
        host.start()
        loop = threading.Thread(target=host.run, name="bench-driver", daemon=True)
        loop.start()
        finished = actor.done.wait(timeout_s)
        host.request_stop()
        loop.join(5)
        floor = _zenoh_raw(transport.session, ping_size, n_ping, n_images, warmup_pings, warmup_images,
                           timeout_s)
    finally:
        transport.close()
    if not actor.rtts:
        raise RuntimeError("no pong came back from the echo actor")
    elapsed = (actor.image_t1 - actor.image_t0) / 1e9 if actor.image_t1 else float("nan")
    return {
        "latency": _latency_summary(actor.rtts),
        "ping_resent": actor.resent,
        "images_sent": n_images,
        "image_acks": actor.acks if actor.phase in ("images", "done") else 0,
        "image_seconds": elapsed,
        "image_msgs_per_s": actor.acks / elapsed if actor.acks and elapsed > 0 else 0.0,
        "completed": finished,
        "shm_link": shm_link,
        "shm_payload": probe.get("shm"),
        "counters": dict(host.counters),
        "zenoh_raw": floor,
    }


RAW_PREFIX = "bench/raw"


def _peak_rss_mb(pid: int) -> float | None:
    """Peak resident memory of a live process (Linux ``VmHWM``); None where it cannot be read."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return round(int(line.split()[1]) / 1024, 1)
    except (OSError, ValueError, IndexError):
        pass
    return None


def _zenoh_echo(endpoint: str) -> dict[str, Any]:
    """Plain Zenoh peer of the same router, no runtime: answers in its subscriber callbacks."""
    import signal

    import zenoh

    from runtime.zenoh_config import client_config

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    session = zenoh.open(client_config([endpoint]))
    block = zenoh.CongestionControl.BLOCK
    try:
        pong = session.declare_publisher(f"{RAW_PREFIX}/pong", congestion_control=block)
        ack = session.declare_publisher(f"{RAW_PREFIX}/ack", congestion_control=block)
        frames = [0]

        def on_image(sample: zenoh.Sample) -> None:
            frames[0] += 1
            ack.put(_ACK.pack(frames[0]))

        def on_ping(sample: zenoh.Sample) -> None:
            pong.put(sample.payload.to_bytes())

        subs = [
            session.declare_subscriber(f"{RAW_PREFIX}/ping", on_ping),
            session.declare_subscriber(f"{RAW_PREFIX}/image", on_image),
        ]
        token = session.liveliness().declare_token(f"{RAW_PREFIX}/alive")
        stop.wait()
        token.undeclare()
        for sub in subs:
            sub.undeclare()
    finally:
        session.close()
    return {"frames": frames[0]}


def _zenoh_raw(session, ping_size: int, n_ping: int, n_images: int, warmup_pings: int,
               warmup_images: int, timeout_s: float) -> dict[str, Any]:
    """The Zenoh floor: the same exchanges as the actors', as plain bytes, answered in callbacks."""
    import zenoh

    deadline = time.monotonic() + 20
    while not [r for r in session.liveliness().get(f"{RAW_PREFIX}/alive", timeout=1.0) if r.ok]:
        if time.monotonic() > deadline:
            raise RuntimeError("the plain Zenoh echo did not come up")
        time.sleep(0.05)
    block = zenoh.CongestionControl.BLOCK
    ping_pub = session.declare_publisher(f"{RAW_PREFIX}/ping", congestion_control=block)
    image_pub = session.declare_publisher(f"{RAW_PREFIX}/image", congestion_control=block)
    payload = bytes(ping_size)
    rtts: list[int] = []
    state = {"t0": 0, "n": 0, "acks": 0, "t1": 0}
    pinged, acked = threading.Event(), threading.Event()

    def on_pong(sample: zenoh.Sample) -> None:
        now = time.perf_counter_ns()
        state["n"] += 1
        if state["n"] > warmup_pings:
            rtts.append(now - state["t0"])
        if state["n"] >= warmup_pings + n_ping:
            pinged.set()
            return
        state["t0"] = time.perf_counter_ns()
        ping_pub.put(payload)

    def on_ack(sample: zenoh.Sample) -> None:
        state["acks"] += 1
        if state["acks"] == state["want"]:
            state["t1"] = time.perf_counter_ns()
            acked.set()

    subs = [session.declare_subscriber(f"{RAW_PREFIX}/pong", on_pong),
            session.declare_subscriber(f"{RAW_PREFIX}/ack", on_ack)]
    try:
        for _ in range(50):  # the first ping may beat the routes: resend until one comes back
            state["t0"] = time.perf_counter_ns()
            ping_pub.put(payload)
            if pinged.wait(0.2) or state["n"]:
                break
        pinged.wait(timeout_s)
        frame = os.urandom(IMAGE_BYTES)
        state.update(acks=0, want=warmup_images)
        acked.clear()
        for _ in range(warmup_images):
            image_pub.put(frame)
        acked.wait(timeout_s)
        state.update(acks=0, want=n_images, t1=0)
        acked.clear()
        t0 = time.perf_counter_ns()
        for _ in range(n_images):
            image_pub.put(frame)
        acked.wait(timeout_s)
    finally:
        for sub in subs:
            sub.undeclare()
        ping_pub.undeclare()
        image_pub.undeclare()
    if not rtts:
        raise RuntimeError("no pong came back from the plain Zenoh echo")
    elapsed = (state["t1"] - t0) / 1e9 if state["t1"] else float("nan")
    return {
        "latency": _latency_summary(rtts),
        "image_acks": state["acks"],
        "image_msgs_per_s": state["acks"] / elapsed if state["t1"] else 0.0,
    }


def _bench_zenoh(port: int, ping_size: int, n_ping: int, n_images: int, warmup_pings: int, warmup_images: int,
                 timeout_s: float) -> dict[str, Any]:
    import zenoh

    from runtime.zenoh_config import router_config

    endpoint = f"tcp/127.0.0.1:{port}"
    router = zenoh.open(router_config([endpoint]))
    children: list[_Child] = []
    try:
        children.append(_Child(_ECHO, [endpoint], stdout=subprocess.DEVNULL))
        plain = json.dumps({"endpoint": endpoint})
        children.append(_Child(_ROLE, ["zenoh_echo", plain], stdout=subprocess.DEVNULL))
        args = dict(endpoint=endpoint, ping_size=ping_size, n_ping=n_ping, n_images=n_images,
                    warmup_pings=warmup_pings, warmup_images=warmup_images, timeout_s=timeout_s)
        driver = _Child(_ROLE, ["driver", json.dumps(args)])
        children.append(driver)
        try:
            result = driver.result(timeout_s + 60)
            result["echo_peak_rss_mb"] = _peak_rss_mb(children[0].proc.pid)
            return result
        except RuntimeError as e:
            echo = children[0]
            if echo.proc.poll() is not None:
                msg = f"{e}; the echo actor exited ({echo.proc.returncode}): {echo.stderr()}"
                raise RuntimeError(msg) from None
            raise
    finally:
        for child in reversed(children):
            child.close()
        router.close()


# ----------------------------------------------------------------------------------- raw TCP side

_HDR = struct.Struct("<IB")  # payload length, kind (0 = ping, echoed back; 1 = image, acknowledged)
_ACK = struct.Struct("<I")


def _recv_exact(sock: socket.socket, view: memoryview, n: int) -> None:
    got = 0
    while got < n:
        k = sock.recv_into(view[got:n], n - got)
        if k == 0:
            raise ConnectionError("peer closed")
        got += k


def _raw_echo(max_payload: int) -> dict[str, Any]:
    """Echo pings back unchanged and acknowledge each image frame with its 4-byte sequence number."""
    srv = socket.create_server(("127.0.0.1", 0))
    print(json.dumps({"port": srv.getsockname()[1]}), flush=True)
    srv.settimeout(30)
    conn, _ = srv.accept()
    srv.close()
    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    buf = bytearray(_HDR.size + max_payload)
    view = memoryview(buf)
    frames = 0
    with conn:
        while True:
            try:
                _recv_exact(conn, view, _HDR.size)
            except ConnectionError:
                break
            n, kind = _HDR.unpack_from(buf)
            _recv_exact(conn, view[_HDR.size:], n)
            if kind == 0:
                conn.sendall(view[: _HDR.size + n])
            else:
                frames += 1
                conn.sendall(_ACK.pack(frames))
    return {"frames": frames}


def _raw_driver(port: int, ping_size: int, n_ping: int, n_images: int, warmup_pings: int,
                warmup_images: int) -> dict[str, Any]:
    sock = socket.create_connection(("127.0.0.1", port), timeout=30)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    reply = bytearray(_HDR.size + ping_size)
    view = memoryview(reply)
    ping = _HDR.pack(ping_size, 0) + bytes(ping_size)
    rtts = []
    with sock:
        for i in range(warmup_pings + n_ping):
            t0 = time.perf_counter_ns()
            sock.sendall(ping)
            _recv_exact(sock, view, len(ping))
            if i >= warmup_pings:
                rtts.append(time.perf_counter_ns() - t0)
        frame = _HDR.pack(IMAGE_BYTES, 1) + os.urandom(IMAGE_BYTES)
        ack = memoryview(bytearray(_ACK.size))
        for _ in range(warmup_images):
            sock.sendall(frame)
            _recv_exact(sock, ack, _ACK.size)

        def blast() -> None:
            for _ in range(n_images):
                sock.sendall(frame)

        t0 = time.perf_counter_ns()
        sender = threading.Thread(target=blast, daemon=True)
        sender.start()
        acks = 0
        for _ in range(n_images):
            _recv_exact(sock, ack, _ACK.size)
            acks += 1
        t1 = time.perf_counter_ns()
        sender.join()
    elapsed = (t1 - t0) / 1e9
    return {
        "latency": _latency_summary(rtts),
        "image_acks": acks,
        "image_seconds": elapsed,
        "image_msgs_per_s": acks / elapsed,
    }


def _bench_raw(ping_size: int, n_ping: int, n_images: int, warmup_pings: int, warmup_images: int,
               timeout_s: float) -> dict[str, Any]:
    children: list[_Child] = []
    try:
        echo = _Child(_ROLE, ["raw_echo", json.dumps({"max_payload": max(ping_size, IMAGE_BYTES)})])
        children.append(echo)
        assert echo.proc.stdout is not None
        line = echo.proc.stdout.readline()
        if not line.startswith("{"):
            raise RuntimeError(f"raw echo did not start: {echo.stderr()}")
        args = dict(port=json.loads(line)["port"], ping_size=ping_size, n_ping=n_ping, n_images=n_images,
                    warmup_pings=warmup_pings, warmup_images=warmup_images)
        driver = _Child(_ROLE, ["raw_driver", json.dumps(args)])
        children.append(driver)
        return driver.result(timeout_s + 60)
    finally:
        for child in reversed(children):
            child.close()


# --------------------------------------------------------------------------------------------- run


def measure(*, n_ping: int = 2000, n_images: int = 3000, port: int | None = None) -> dict[str, Any]:
    """Run both benchmarks and return the flat result (see the module docstring)."""
    if n_ping < 1 or n_images < 1:
        raise ValueError("n_ping and n_images must be at least 1")
    warmup_pings = min(200, max(10, n_ping // 10))
    warmup_images = min(50, max(5, n_images // 10))
    timeout_s = 60.0 + n_ping * 0.01 + n_images * 0.02
    ping_size = _ping_wire_size()
    z = _bench_zenoh(port or _free_port(), ping_size, n_ping, n_images, warmup_pings, warmup_images,
                     timeout_s)
    raw = _bench_raw(ping_size, n_ping, n_images, warmup_pings, warmup_images, timeout_s)
    lat, raw_lat, floor = z["latency"], raw["latency"], z["zenoh_raw"]
    result: dict[str, Any] = {
        "latency_p50_us": round(lat["p50_us"], 2),
        "latency_p99_us": round(lat["p99_us"], 2),
        "raw_latency_p50_us": round(raw_lat["p50_us"], 2),
        "raw_latency_p99_us": round(raw_lat["p99_us"], 2),
        "image_msgs_per_s": round(z["image_msgs_per_s"], 1),
        "raw_image_msgs_per_s": round(raw["image_msgs_per_s"], 1),
    }
    result["latency_ratio"] = round(lat["p50_us"] / raw_lat["p50_us"], 3)
    result["image_rate_ratio"] = round(z["image_msgs_per_s"] / raw["image_msgs_per_s"], 4)
    # The Zenoh floor: the same exchanges as plain bytes through the same router, without the runtime.
    result["zenoh_latency_p50_us"] = round(floor["latency"]["p50_us"], 2)
    result["zenoh_latency_p99_us"] = round(floor["latency"]["p99_us"], 2)
    result["zenoh_image_msgs_per_s"] = round(floor["image_msgs_per_s"], 1)
    result["runtime_latency_ratio"] = round(lat["p50_us"] / floor["latency"]["p50_us"], 3)
    result["runtime_image_rate_ratio"] = (
        round(z["image_msgs_per_s"] / floor["image_msgs_per_s"], 4) if floor["image_msgs_per_s"] else 0.0)
    result.update(
        n_ping=n_ping,
        n_images=n_images,
        image_acks=z["image_acks"],
        images_lost=n_images - z["image_acks"],
        raw_image_acks=raw["image_acks"],
        zenoh_image_acks=floor["image_acks"],
        ping_bytes=ping_size,
        image_bytes=IMAGE_BYTES,
        echo_peak_rss_mb=z["echo_peak_rss_mb"],
        shared_memory_link=z["shm_link"],
        shared_memory_payload=z["shm_payload"],
        latency_target_met=result["latency_ratio"] <= LATENCY_TARGET_RATIO,
        image_rate_target_met=z["image_msgs_per_s"] >= IMAGE_RATE_TARGET,
    )
    return result


def run(json_out: bool, *, n_ping: int = 2000, n_images: int = 3000, port: int | None = None) -> dict:
    """``baltazar bench transport``: measure, then print a table or, with ``json_out``, one JSON object."""
    result = measure(n_ping=n_ping, n_images=n_images, port=port)
    if json_out:
        print(json.dumps(result), flush=True)
    else:
        _print_table(result)
    return result


def _print_table(r: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    def us(v: float) -> str:
        return f"{v:.1f} µs"

    table = Table(title="Transport: actor runtime over Zenoh, raw TCP socket pair, plain Zenoh")
    for name in ("one-way / rate", "runtime", "raw TCP", "÷ raw", "plain Zenoh", "÷ Zenoh"):
        table.add_column(name, justify="left" if name == "one-way / rate" else "right")
    table.add_row(
        f"latency p50 ({r['ping_bytes']} B)", us(r["latency_p50_us"]), us(r["raw_latency_p50_us"]),
        f"{r['latency_ratio']:.2f}x", us(r["zenoh_latency_p50_us"]), f"{r['runtime_latency_ratio']:.2f}x",
    )
    table.add_row(
        "latency p99", us(r["latency_p99_us"]), us(r["raw_latency_p99_us"]),
        f"{r['latency_p99_us'] / r['raw_latency_p99_us']:.2f}x", us(r["zenoh_latency_p99_us"]),
        f"{r['latency_p99_us'] / r['zenoh_latency_p99_us']:.2f}x",
    )
    table.add_row(
        "320x240x3 images/s", f"{r['image_msgs_per_s']:.0f}", f"{r['raw_image_msgs_per_s']:.0f}",
        f"{r['image_rate_ratio']:.2f}x", f"{r['zenoh_image_msgs_per_s']:.0f}",
        f"{r['runtime_image_rate_ratio']:.2f}x",
    )
    console = Console()
    console.print(table)

    def ok(flag: bool) -> str:
        return "[green]met[/green]" if flag else "[red]missed[/red]"

    shm = {True: "yes", False: "no", None: "unknown"}
    console.print(
        f"targets: latency p50 <= {LATENCY_TARGET_RATIO:g}x raw TCP {ok(r['latency_target_met'])}; "
        f">= {IMAGE_RATE_TARGET:g} images/s {ok(r['image_rate_target_met'])}\n"
        f"{r['n_ping']} pings, {r['n_images']} images "
        f"({r['image_acks']} acknowledged, {r['images_lost']} lost); "
        f"shared memory: link {shm[r['shared_memory_link']]}, image payload {shm[r['shared_memory_payload']]}"
    )


if __name__ == "__main__":
    run("--json" in sys.argv[1:])
