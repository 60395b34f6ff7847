"""``baltazar bench body``: the body actor over Zenoh against bare SAPIEN on the same scene.

What a user gets, at each eye resolution (160x120, 320x240, 640x480):

* **body actor**: the ``body`` actor (:mod:`actors.body`, defaults: lockstep clock, 8 physics steps of
  1/240 s per control tick, truth published) runs in its own process, hosted by
  :func:`runtime.process.run_actor_process` exactly as ``baltazar run`` starts it, a client of this
  process's Zenoh router. No supervisor and no participants: the lockstep clock steps as fast as it can
  (``stage_timeout_s = 0``). This process subscribes to ``body/eyes/*`` and ``clock/tick`` and counts what
  arrives: ``stereo_fps`` is the number of complete stereo pairs received per second (each frame rendered,
  read back, encoded into an :class:`~schemas.body.EyeImage`, published and delivered through the router,
  along with the tick's joints, motors, touch and poses); ``steps_per_s`` is the physics steps behind them
  (received ticks per second x substeps).
* **bare SAPIEN**: a child process builds the *same* scene (the body's own
  :class:`~sim.body_sim.BodySim` from the same config: robot, world, demonstrator, both eye cameras,
  shader, picture format), lets the body's control loop settle it for the warm-up, then runs, on command,
  the step/render loop written directly against SAPIEN:
  ``substeps`` x ``scene.step()``, ``scene.update_render()``, ``take_picture()`` and ``get_picture`` to
  an RGB array for both cameras. No controller, touch, demonstrator animation, messages or transport.

Both processes live side by side and are measured in **alternating windows** (at most :data:`ROUND_S` each,
order reversed every round): while one side runs, the other is held (the actor process stopped by SIGSTOP,
the bare loop idle), so both meet the same spells of a shared, busy machine, and each ratio compares adjacent
windows. Also measured at 320x240, in the bare child, to show where the time goes: ``sim_stereo_fps`` /
``sim_steps_per_s``, the body's simulation layer without the actor (``BodySim.step_control()`` +
``render_eyes()``: hand controller, touch, demonstrator), in windows of its own alternating with the other
two, and ``bare_physics_steps_per_s`` (``scene.step()`` alone, once at the end).

Ratios: ``overhead_ratio = bare_stereo_fps / stereo_fps`` (target <= :data:`OVERHEAD_TARGET`) and
``sim_overhead_ratio = sim_stereo_fps / stereo_fps`` (the actor path alone: messages, encoding, host,
Zenoh), and the stereo rate target :data:`STEREO_FPS_TARGET` at 320x240. Reported, never asserted. Every
figure is the median over the windows of all ``repeat`` runs, every ratio the median of adjacent windows'.
"""

from __future__ import annotations

import json
import math
import os
import signal
import statistics
import subprocess
import sys
import threading
import time
from typing import Any

from benches.transport import _Child, _free_port, _peak_rss_mb

RESOLUTIONS: tuple[tuple[int, int], ...] = ((160, 120), (320, 240), (640, 480))
HEADLINE = (320, 240)
OVERHEAD_TARGET = 1.2
STEREO_FPS_TARGET = 20.0
STARTUP_TIMEOUT_S = 60.0
ROUND_S = 1.0
"""Longest window of one side in one round [s]: the actor is held (SIGSTOP) for about two of them, well inside
Zenoh's 10 s lease."""
SETTLE_S = 0.25
"""Skipped at the start of each window [s]: frames in flight from before a hold, and the first one after."""

_ROLE = "from benches.body import _child_main; _child_main()"
_BODY = (
    "import sys, actors.body; from runtime.process import run_actor_process; "
    "sys.exit(run_actor_process('body', None, [sys.argv[1]], instance='bench', config_json=sys.argv[2]))"
)


def res_name(width: int, height: int) -> str:
    return f"{width}x{height}"


def headline_resolution(resolutions: tuple[tuple[int, int], ...]) -> tuple[int, int]:
    """320x240 if measured, else the middle one: the resolution of the unsuffixed keys."""
    return HEADLINE if HEADLINE in resolutions else resolutions[len(resolutions) // 2]


def body_config(width: int, height: int, **overrides: Any) -> dict[str, Any]:
    """The body actor's config for the benchmark: its defaults, the eye size, no wait for a supervisor."""
    return {"width": width, "height": height, "stage_timeout_s": 0.0, **overrides}


# ------------------------------------------------------------------------------------------- bare side


def _bare_server(width: int, height: int, warmup_s: float, overrides: dict[str, Any]) -> dict[str, Any]:
    """The same scene as the body actor's, driven on command (stdin lines ``bare``, ``sim``, ``idle``, ``quit``)
    by a plain SAPIEN loop (``bare``) or by the body's simulation layer (``sim``); returns every frame's end time
    (``time.perf_counter``, the system's monotonic clock, comparable across processes) per mode."""
    import numpy as np

    from actors.body import Body, BodyConfig

    cfg = BodyConfig.model_validate(body_config(width, height, **overrides))
    sim = Body(cfg).make_sim()  # the body's own scene builder: the scene is the same by construction
    scene, cameras, substeps = sim.scene, list(sim.cameras), cfg.substeps
    if len(cameras) != 2:
        raise RuntimeError(f"expected two eye cameras, found {len(cameras)}")

    def bare_tick() -> list[Any]:
        for _ in range(substeps):
            scene.step()
        scene.update_render()
        for cam in cameras:
            cam.take_picture()
        return [np.ascontiguousarray(cam.get_picture("Color")[..., :3]) for cam in cameras]

    def sim_tick() -> list[Any]:
        sim.step_control()
        return list(sim.render_eyes())

    # Settle with the body's own control loop (robot at its home targets, demonstrator where its script
    # is after the warm-up), so that the bare loop starts from the state the actor renders.
    for _ in range(max(1, round(warmup_s / cfg.control_dt))):
        sim.step_control()
    for _ in range(3):
        images = bare_tick()
    if images[0].shape != (height, width, 3) or images[0].dtype != np.uint8:
        raise RuntimeError(f"bare images are {images[0].shape} {images[0].dtype}, not {height}x{width}x3 uint8")
    frames: dict[str, list[float]] = {"bare": [], "sim": []}
    ticks = {"bare": bare_tick, "sim": sim_tick}
    mode = ["idle"]
    changed = threading.Event()

    def read_commands() -> None:
        for line in sys.stdin:
            mode[0] = line.strip()
            changed.set()
            if mode[0] == "quit":
                return
        mode[0] = "quit"
        changed.set()

    threading.Thread(target=read_commands, daemon=True).start()
    print(json.dumps({"ready": True}), flush=True)
    while (m := mode[0]) != "quit":
        if m not in ticks:
            changed.wait(0.5)
            changed.clear()
            continue
        ticks[m]()
        frames[m].append(time.perf_counter())
    # physics alone, once, to show where the time goes
    k, t0 = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - t0) < 0.5 or k < substeps:
        scene.step()
        k += 1
    sim.close()
    return {"frames": frames, "substeps": substeps, "shader": cfg.shader, "physics_steps_per_s": k / elapsed}


def _child_main() -> None:
    role, args = sys.argv[1], json.loads(sys.argv[2])
    if role != "bare":
        raise SystemExit(f"unknown role {role}")
    print(json.dumps(_bare_server(**args)), flush=True)


# ------------------------------------------------------------------------------------------ actor side


class _Counter:
    """Arrival times of eye images and ticks, from the router session's subscriber callbacks."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.times: dict[str, list[float]] = {"left": [], "right": [], "tick": []}
        self.first = threading.Event()
        self.last_left: Any = None

    def eye(self, sample: Any) -> None:
        now = time.perf_counter()
        which = "left" if str(sample.key_expr).endswith("left") else "right"
        with self.lock:
            self.times[which].append(now)
            if which == "left":
                self.last_left = sample.payload
        self.first.set()

    def tick(self, sample: Any) -> None:  # noqa: ARG002
        now = time.perf_counter()
        with self.lock:
            self.times["tick"].append(now)

    def count(self, t0: float, t1: float) -> dict[str, int]:
        with self.lock:
            return {k: sum(1 for t in v if t0 <= t < t1) for k, v in self.times.items()}


def _wait_ready(child: _Child, what: str) -> None:
    assert child.proc.stdout is not None
    line = child.proc.stdout.readline()
    if not line.startswith("{"):
        raise RuntimeError(f"{what} did not start: {child.stderr()}")


def _bench_pair(router: Any, endpoint: str, width: int, height: int, warmup_s: float, window_s: float,
                extras: bool, overrides: dict[str, Any]) -> dict[str, Any]:
    """The body actor and the bare loop alive side by side, measured in alternating windows: while one runs
    the other is held (the actor process stopped with SIGSTOP, the bare loop idle), so that both see the same
    spells of a busy machine. ``window_s`` per side is split into rounds of at most :data:`ROUND_S`; the order
    within a round alternates (actor, bare[, sim] then [sim,] bare, actor)."""
    from schemas.body import EYE_KEYS
    from schemas.runtime import TICK_KEY
    from schemas.wire import decode

    counter = _Counter()
    subs = [router.declare_subscriber("body/eyes/*", counter.eye), router.declare_subscriber(TICK_KEY, counter.tick)]
    config = body_config(width, height, **overrides)
    substeps = int(config.get("substeps", 8))
    rounds = max(2, math.ceil(window_s / ROUND_S))
    win = window_s / rounds
    bare: _Child | None = None
    actor: _Child | None = None
    windows: dict[str, list[tuple[float, float]]] = {"actor": [], "bare": [], "sim": []}
    try:
        # The bare side first: it builds its scene, settles and idles; then the actor starts.
        args = dict(width=width, height=height, warmup_s=warmup_s, overrides=overrides)
        bare = _Child(_ROLE, ["bare", json.dumps(args)], stdin=subprocess.PIPE)
        _wait_ready(bare, "the bare SAPIEN loop")
        assert bare.proc.stdin is not None
        command = bare.proc.stdin
        actor = _Child(_BODY, [endpoint, json.dumps(config)], stdout=subprocess.DEVNULL)
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while not counter.first.wait(0.1):
            if actor.proc.poll() is not None:
                raise RuntimeError(f"the body actor exited ({actor.proc.returncode}): {actor.stderr()}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"no eye image from the body actor in {STARTUP_TIMEOUT_S:.0f} s: {actor.stderr()}")
        time.sleep(warmup_s)
        os.kill(actor.proc.pid, signal.SIGSTOP)

        def window(side: str) -> None:
            if side == "actor":
                os.kill(actor.proc.pid, signal.SIGCONT)
            else:
                command.write(side + "\n")
                command.flush()
            time.sleep(SETTLE_S)  # frames in flight from before the hold, and the first one after it
            t0 = time.perf_counter()
            time.sleep(win)
            windows[side].append((t0, time.perf_counter()))
            if side == "actor":
                os.kill(actor.proc.pid, signal.SIGSTOP)
            else:
                command.write("idle\n")
                command.flush()

        sides = ["actor", "bare", *(["sim"] if extras else [])]
        for r in range(rounds):
            for side in sides if r % 2 == 0 else sides[::-1]:
                window(side)
        os.kill(actor.proc.pid, signal.SIGCONT)
        rss = _peak_rss_mb(actor.proc.pid)
        if actor.proc.poll() is not None:
            raise RuntimeError(f"the body actor exited ({actor.proc.returncode}): {actor.stderr()}")
        command.write("quit\n")
        command.flush()
        bare_out = bare.result(STARTUP_TIMEOUT_S)
    finally:
        for sub in subs:
            sub.undeclare()
        if actor is not None:
            if actor.proc.poll() is None:
                os.kill(actor.proc.pid, signal.SIGCONT)  # a stopped process would not act on SIGTERM
            actor.close()
        if bare is not None:
            bare.close()
    if counter.last_left is None:
        raise RuntimeError("no stereo pair from the body actor")
    last = decode(EYE_KEYS["left"], counter.last_left.to_bytes())
    if tuple(last.rgb.shape) != (height, width, 3):
        raise RuntimeError(f"the body published {last.rgb.shape} images, not {height}x{width}x3")

    def rate(times: list[float], t0: float, t1: float) -> float:
        return sum(1 for t in times if t0 <= t < t1) / (t1 - t0)

    out: dict[str, Any] = {"stereo_fps": [], "steps_per_s": [], "bare_stereo_fps": [], "sim_stereo_fps": [],
                           "peak_rss_mb": rss, "substeps": bare_out["substeps"], "shader": bare_out["shader"],
                           "physics_steps_per_s": bare_out["physics_steps_per_s"], "rounds": rounds}
    for t0, t1 in windows["actor"]:
        n = counter.count(t0, t1)
        out["stereo_fps"].append(min(n["left"], n["right"]) / (t1 - t0))
        out["steps_per_s"].append(n["tick"] * substeps / (t1 - t0))
    for side in ("bare", "sim"):
        out[f"{side}_stereo_fps"] = [rate(bare_out["frames"][side], t0, t1) for t0, t1 in windows[side]]
    if min(out["stereo_fps"]) <= 0 or min(out["bare_stereo_fps"]) <= 0:
        raise RuntimeError(f"a window without frames: actor {out['stereo_fps']}, bare {out['bare_stereo_fps']}")
    out["ratios"] = [b / a for a, b in zip(out["stereo_fps"], out["bare_stereo_fps"], strict=True)]
    out["sim_ratios"] = [s / a for a, s in zip(out["stereo_fps"], out["sim_stereo_fps"], strict=False)]
    return out


# --------------------------------------------------------------------------------------------- run


def _once(resolutions: tuple[tuple[int, int], ...], warmup_s: float, window_s: float, headline_window_s: float,
          port: int | None, overrides: dict[str, Any]) -> dict[tuple[int, int], dict[str, Any]]:
    import zenoh

    from runtime.zenoh_config import router_config

    out: dict[tuple[int, int], dict[str, Any]] = {}
    head = headline_resolution(resolutions)
    endpoint = f"tcp/127.0.0.1:{port or _free_port()}"
    router = zenoh.open(router_config([endpoint]))
    try:
        for w, h in resolutions:
            window = headline_window_s if (w, h) == head else window_s
            out[(w, h)] = _bench_pair(router, endpoint, w, h, warmup_s, window, (w, h) == head, overrides)
    finally:
        router.close()
    return out


def measure(*, resolutions: tuple[tuple[int, int], ...] = RESOLUTIONS, warmup_s: float = 1.0,
            window_s: float = 2.0, headline_window_s: float = 3.0, repeat: int = 1, port: int | None = None,
            overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run the benchmark (``repeat`` times) and return the flat result (module docstring): every figure is the
    median over the windows of all runs, every ratio the median of the ratios of adjacent windows."""
    if repeat < 1 or not resolutions or window_s <= 0 or headline_window_s <= 0:
        raise ValueError("repeat >= 1, at least one resolution and positive windows are needed")
    resolutions = tuple((int(w), int(h)) for w, h in resolutions)
    overrides = dict(overrides or {})
    runs = [_once(resolutions, warmup_s, window_s, headline_window_s, port, overrides) for _ in range(repeat)]

    def med(res: tuple[int, int], field: str) -> float:
        return statistics.median(v for r in runs for v in r[res][field])

    result: dict[str, Any] = {}
    for res in resolutions:
        r = res_name(*res)
        substeps = runs[0][res]["substeps"]
        result[f"stereo_fps_{r}"] = round(med(res, "stereo_fps"), 2)
        result[f"bare_stereo_fps_{r}"] = round(med(res, "bare_stereo_fps"), 2)
        result[f"steps_per_s_{r}"] = round(med(res, "steps_per_s"), 1)
        result[f"bare_steps_per_s_{r}"] = round(med(res, "bare_stereo_fps") * substeps, 1)
        result[f"overhead_ratio_{r}"] = round(med(res, "ratios"), 3)
    head = headline_resolution(resolutions)
    hr = res_name(*head)
    headline = {
        "resolution": hr,
        "stereo_fps": result[f"stereo_fps_{hr}"],
        "bare_stereo_fps": result[f"bare_stereo_fps_{hr}"],
        "steps_per_s": result[f"steps_per_s_{hr}"],
        "bare_steps_per_s": result[f"bare_steps_per_s_{hr}"],
        "overhead_ratio": result[f"overhead_ratio_{hr}"],
    }
    first = runs[0][head]
    extras = {
        "bare_physics_steps_per_s": round(statistics.median(r[head]["physics_steps_per_s"] for r in runs), 1),
        "sim_stereo_fps": round(med(head, "sim_stereo_fps"), 2),
        "sim_steps_per_s": round(med(head, "sim_stereo_fps") * first["substeps"], 1),
        "sim_overhead_ratio": round(med(head, "sim_ratios"), 3),
        "substeps": first["substeps"],
        "shader": first["shader"],
        "repeat": repeat,
        "rounds": first["rounds"],
        "window_s": headline_window_s,
        "actor_peak_rss_mb": max((r[head]["peak_rss_mb"] or 0.0) for r in runs) or None,
        "overhead_target_met": headline["overhead_ratio"] <= OVERHEAD_TARGET,
        "stereo_fps_target_met": headline["stereo_fps"] >= STEREO_FPS_TARGET,
    }
    return {**headline, **result, **extras}


def run(json_out: bool, *, repeat: int = 1, **kwargs: Any) -> dict[str, Any]:
    """``baltazar bench body``: measure, then print a table or, with ``json_out``, one JSON object."""
    result = measure(repeat=repeat, **kwargs)
    if json_out:
        print(json.dumps(result), flush=True)
    else:
        _print_table(result)
    return result


def _print_table(r: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"Body: actor over Zenoh vs bare SAPIEN, same scene ({r['shader']} shader, "
                        f"{r['substeps']} physics steps per stereo frame)")
    for name in ("eyes", "stereo fps", "bare fps", "bare ÷ actor", "steps/s", "bare steps/s"):
        table.add_column(name, justify="left" if name == "eyes" else "right")
    for key in r:
        if key.startswith("stereo_fps_") and key != "stereo_fps_target_met":
            res = key.removeprefix("stereo_fps_")
            table.add_row(res, f"{r[key]:.1f}", f"{r['bare_stereo_fps_' + res]:.1f}",
                          f"{r['overhead_ratio_' + res]:.2f}x", f"{r['steps_per_s_' + res]:.0f}",
                          f"{r['bare_steps_per_s_' + res]:.0f}")
    console = Console()
    console.print(table)

    def ok(flag: bool) -> str:
        return "[green]met[/green]" if flag else "[red]missed[/red]"

    console.print(
        f"targets at {r['resolution']}: overhead <= {OVERHEAD_TARGET:g}x bare {ok(r['overhead_target_met'])}; "
        f">= {STEREO_FPS_TARGET:g} stereo fps {ok(r['stereo_fps_target_met'])}\n"
        f"where the time goes at {r['resolution']}: physics alone {r['bare_physics_steps_per_s']:.0f} steps/s; "
        f"the sim layer without the actor {r['sim_stereo_fps']:.1f} stereo fps "
        f"({r.get('sim_overhead_ratio', float('nan')):.2f}x the actor); "
        f"medians of {r['repeat']} run(s) x {r.get('rounds', 1)} alternating windows"
    )


if __name__ == "__main__":
    run("--json" in sys.argv[1:])
