"""``baltazar bench body``: the body actor over Zenoh against bare SAPIEN on the same scene.

What a user gets, at each eye resolution (160x120, 320x240, 640x480):

* **body actor**: the ``body`` actor (:mod:`actors.body`, defaults: lockstep clock, 8 physics steps of
  1/240 s per control tick, truth published) runs in its own process, hosted by
  :func:`runtime.process.run_actor_process` exactly as ``baltazar run`` starts it, a client of this
  process's Zenoh router. No supervisor and no participants: the lockstep clock steps as fast as it can
  (``stage_timeout_s = 0``). This process subscribes to ``body/eyes/*`` and ``clock/tick`` and counts what
  arrives in a timed window after a warm-up: ``stereo_fps`` is the number of complete stereo pairs
  received per second (each frame rendered, read back, encoded into an :class:`~schemas.body.EyeImage`,
  published and delivered through the router, along with the tick's joints, motors, touch and poses);
  ``steps_per_s`` is the physics steps behind them (received ticks per second x substeps).
* **bare SAPIEN**: a child process builds the *same* scene (the body's own
  :class:`~sim.body_sim.BodySim` from the same config: robot, world, demonstrator, both eye cameras,
  shader, picture format), lets the body's control loop settle it for the warm-up (so both render the
  same state; the demonstrator then stays where it is), then runs the step/render loop written
  directly against SAPIEN:
  ``substeps`` x ``scene.step()``, ``scene.update_render()``, ``take_picture()`` and ``get_picture`` to
  an RGB array for both cameras. No controller, touch, demonstrator animation, messages or transport.

Also measured, in the bare child at 320x240, to show where the time goes: ``bare_physics_steps_per_s``
(``scene.step()`` alone) and ``sim_stereo_fps`` / ``sim_steps_per_s``: the body's simulation layer
without the actor (``BodySim.step_control()`` + ``render_eyes()``: hand controller, touch, demonstrator).

Ratios: ``overhead_ratio = bare_stereo_fps / stereo_fps`` (target <= :data:`OVERHEAD_TARGET`), and the
stereo rate target :data:`STEREO_FPS_TARGET` at 320x240. Both are reported, never asserted. With
``repeat`` > 1 every figure is the median over the repeats.
"""

from __future__ import annotations

import json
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


def _bare(width: int, height: int, warmup_s: float, window_s: float, extras: bool,
          overrides: dict[str, Any]) -> dict[str, Any]:
    """The same scene as the body actor's, driven by a plain SAPIEN loop."""
    import numpy as np

    from actors.body import Body, BodyConfig

    cfg = BodyConfig.model_validate(body_config(width, height, **overrides))
    sim = Body(cfg).make_sim()  # the body's own scene builder: the scene is the same by construction
    scene, cameras, substeps = sim.scene, list(sim.cameras), cfg.substeps
    if len(cameras) != 2:
        raise RuntimeError(f"expected two eye cameras, found {len(cameras)}")

    def tick() -> list[Any]:
        for _ in range(substeps):
            scene.step()
        scene.update_render()
        for cam in cameras:
            cam.take_picture()
        return [np.ascontiguousarray(cam.get_picture("Color")[..., :3]) for cam in cameras]

    # Settle with the body's own control loop (robot at its home targets, demonstrator where its script
    # is after the warm-up), so that the bare loop starts from the state the actor renders.
    for _ in range(max(1, round(warmup_s / cfg.control_dt))):
        sim.step_control()
    for _ in range(3):
        images = tick()
    n, t0 = 0, time.perf_counter()
    while True:
        images = tick()
        n += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= window_s and n >= 2:
            break
    if images[0].shape != (height, width, 3) or images[0].dtype != np.uint8:
        raise RuntimeError(f"bare images are {images[0].shape} {images[0].dtype}, not {height}x{width}x3 uint8")
    out: dict[str, Any] = {"stereo_fps": n / elapsed, "steps_per_s": n * substeps / elapsed, "ticks": n,
                           "substeps": substeps, "shader": cfg.shader}
    if extras:
        # physics alone, then the simulation layer (controller, touch, demonstrator) without the actor
        k, t0 = 0, time.perf_counter()
        while (elapsed := time.perf_counter() - t0) < min(1.0, window_s) or k < substeps:
            scene.step()
            k += 1
        out["physics_steps_per_s"] = k / elapsed
        for _ in range(2):
            sim.step_control()
            sim.render_eyes()
        k, t0 = 0, time.perf_counter()
        while (elapsed := time.perf_counter() - t0) < window_s or k < 2:
            sim.step_control()
            sim.render_eyes()
            k += 1
        out["sim_stereo_fps"] = k / elapsed
        out["sim_steps_per_s"] = k * substeps / elapsed
    sim.close()
    return out


def _bench_bare(width: int, height: int, warmup_s: float, window_s: float, extras: bool,
                overrides: dict[str, Any]) -> dict[str, Any]:
    args = dict(width=width, height=height, warmup_s=warmup_s, window_s=window_s, extras=extras,
                overrides=overrides)
    child = _Child(_ROLE, ["bare", json.dumps(args)])
    try:
        return child.result(STARTUP_TIMEOUT_S + 4 * window_s + 30)
    finally:
        child.close()


def _child_main() -> None:
    role, args = sys.argv[1], json.loads(sys.argv[2])
    if role != "bare":
        raise SystemExit(f"unknown role {role}")
    print(json.dumps(_bare(**args)), flush=True)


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


def _bench_actor(router: Any, endpoint: str, width: int, height: int, warmup_s: float, window_s: float,
                 overrides: dict[str, Any]) -> dict[str, Any]:
    from schemas.body import EYE_KEYS, TICK_KEY
    from schemas.wire import decode

    counter = _Counter()
    subs = [router.declare_subscriber("body/eyes/*", counter.eye), router.declare_subscriber(TICK_KEY, counter.tick)]
    config = body_config(width, height, **overrides)
    child = _Child(_BODY, [endpoint, json.dumps(config)], stdout=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while not counter.first.wait(0.1):
            if child.proc.poll() is not None:
                raise RuntimeError(f"the body actor exited ({child.proc.returncode}): {child.stderr()}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"no eye image from the body actor in {STARTUP_TIMEOUT_S:.0f} s: {child.stderr()}")
        time.sleep(warmup_s)
        t0 = time.perf_counter()
        time.sleep(window_s)
        t1 = time.perf_counter()
        rss = _peak_rss_mb(child.proc.pid)
        if child.proc.poll() is not None:
            raise RuntimeError(f"the body actor exited ({child.proc.returncode}): {child.stderr()}")
    finally:
        for sub in subs:
            sub.undeclare()
        child.close()
    n = counter.count(t0, t1)
    elapsed = t1 - t0
    stereo = min(n["left"], n["right"])
    if stereo == 0 or counter.last_left is None:
        raise RuntimeError(f"no stereo pair from the body actor in a {window_s:.1f} s window")
    last = decode(EYE_KEYS["left"], counter.last_left.to_bytes())
    if tuple(last.rgb.shape) != (height, width, 3):
        raise RuntimeError(f"the body published {last.rgb.shape} images, not {height}x{width}x3")
    substeps = int(config.get("substeps", 8))
    return {
        "stereo_fps": stereo / elapsed,
        "steps_per_s": n["tick"] * substeps / elapsed,
        "ticks": n["tick"],
        "left": n["left"],
        "right": n["right"],
        "peak_rss_mb": rss,
    }


# --------------------------------------------------------------------------------------------- run


def _once(resolutions: tuple[tuple[int, int], ...], warmup_s: float, window_s: float, headline_window_s: float,
          port: int | None, overrides: dict[str, Any]) -> dict[str, Any]:
    import zenoh

    from runtime.zenoh_config import router_config

    out: dict[Any, Any] = {}
    head = headline_resolution(resolutions)
    endpoint = f"tcp/127.0.0.1:{port or _free_port()}"
    router = zenoh.open(router_config([endpoint]))
    try:
        # Interleaved per resolution, so that a slow spell of the machine hits both sides alike.
        for w, h in resolutions:
            window = headline_window_s if (w, h) == head else window_s
            out[("actor", w, h)] = _bench_actor(router, endpoint, w, h, warmup_s, window, overrides)
            out[("bare", w, h)] = _bench_bare(w, h, warmup_s, window, (w, h) == head, overrides)
    finally:
        router.close()
    return out


def _median(values: list[float]) -> float:
    return statistics.median(values)


def measure(*, resolutions: tuple[tuple[int, int], ...] = RESOLUTIONS, warmup_s: float = 1.0,
            window_s: float = 2.0, headline_window_s: float = 3.0, repeat: int = 1, port: int | None = None,
            overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run the benchmark (``repeat`` times; medians) and return the flat result (module docstring)."""
    if repeat < 1 or not resolutions or window_s <= 0 or headline_window_s <= 0:
        raise ValueError("repeat >= 1, at least one resolution and positive windows are needed")
    resolutions = tuple((int(w), int(h)) for w, h in resolutions)
    overrides = dict(overrides or {})
    runs = [_once(resolutions, warmup_s, window_s, headline_window_s, port, overrides) for _ in range(repeat)]

    def med(side: str, w: int, h: int, field: str) -> float:
        return _median([r[(side, w, h)][field] for r in runs])

    result: dict[str, Any] = {}
    for w, h in resolutions:
        r = res_name(w, h)
        fps, bare_fps = med("actor", w, h, "stereo_fps"), med("bare", w, h, "stereo_fps")
        result[f"stereo_fps_{r}"] = round(fps, 2)
        result[f"bare_stereo_fps_{r}"] = round(bare_fps, 2)
        result[f"steps_per_s_{r}"] = round(med("actor", w, h, "steps_per_s"), 1)
        result[f"bare_steps_per_s_{r}"] = round(med("bare", w, h, "steps_per_s"), 1)
        result[f"overhead_ratio_{r}"] = round(bare_fps / fps, 3)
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
    first_bare = runs[0][("bare", *head)]
    extras = {
        "bare_physics_steps_per_s": round(med("bare", *head, "physics_steps_per_s"), 1),
        "sim_stereo_fps": round(med("bare", *head, "sim_stereo_fps"), 2),
        "sim_steps_per_s": round(med("bare", *head, "sim_steps_per_s"), 1),
        "substeps": first_bare["substeps"],
        "shader": first_bare["shader"],
        "repeat": repeat,
        "window_s": headline_window_s,
        "actor_peak_rss_mb": max((r[("actor", *head)]["peak_rss_mb"] or 0.0) for r in runs) or None,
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
        f"the sim layer without the actor {r['sim_stereo_fps']:.1f} stereo fps; "
        f"medians of {r['repeat']} run(s)"
    )


if __name__ == "__main__":
    run("--json" in sys.argv[1:])
