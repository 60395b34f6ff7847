"""``baltazar bench servo``: the control law's cost per iteration, and closed-loop servo iterations per second.

Two parts, each against a baseline measured in the same run; figures are reported, never asserted.

1. **One servo iteration, pure** (no sim). Stacks of ``k = 1..4`` tasks of the servo's shapes, in the order
   centering (2 rows, eq. 2.29), zoom (1), orientation (1), perspective (2) over ``n = 6`` joints; the stacked
   ``6 x 6`` Jacobian is random and well conditioned (singular values in [1, 3]), split into the tasks' rows, and
   the errors are random. Timed, in microseconds per iteration, the median over ``repeat`` repeats of
   ``iterations`` calls each:

   * ``law_us`` -- :func:`skills.servo.stack_law` on the ``k`` tasks (eqs. 2.21-2.23, SVD pseudo-inverse with
     singular values under 10 % dropped), the :class:`~skills.servo.Task` objects built in the loop as the
     actor builds them every tick;
   * ``features_us`` -- :func:`skills.moments.feature_vector` of the first ``k`` features on 4 points;
   * ``broyden_us`` -- one :func:`skills.jacobian.update_broyden` (eq. 2.15, alpha 0.1) per task;
   * ``detect_us`` (one figure, it does not depend on ``k``) -- :func:`skills.moments.detect_points` on a
     rendered-like 320 x 240 RGB image: grey background, a black plate, 4 white anti-aliased discs (as
     ``tests/skills/test_moments.py`` draws them);
   * ``iteration_us`` -- all of it in one loop: detection, features, ``k`` Broyden updates, tasks and law.

   Baseline: one plain ``numpy.linalg.pinv`` of the 6 x 6 stacked Jacobian (``pinv_us``), timed in every repeat
   next to the rest; ``law_ratio`` and ``iteration_ratio`` are per row against it.
2. **Closed loop in lockstep** (the shipped ``servo`` config in this process's supervisor: body with the hand
   plate, scene ``servo``, and the servo, impl ``broyden``, participant servo; no recording, no stop condition).
   The servo's ``explore_motions`` is set so large (:data:`EXPLORE_MOTIONS`) and its ``settle_ticks`` so small
   (:data:`SETTLE_TICKS`) that after showing the goal and moving to the start it explores for the whole window:
   every tick it detects the points, computes the features of its tasks, updates one Broyden estimator per task
   and sends a velocity command -- a full closed-loop iteration except the law itself, which part 1 shows costs
   microseconds against a tick's milliseconds. The window starts ``warmup_s`` after the first ``servo/status``
   in phase ``explore``; ``servo_ticks_per_s`` is the least-squares slope of ``clock/tick`` over it (one tick =
   one servo iteration), ``phases`` the servo phases seen in it. Baseline: the same body config with the
   ``eyes`` actor (config from the shipped ``eyes`` config) as the only other actor and participant,
   ``body_eyes_ticks_per_s``. ``ratio = servo / body+eyes``. With ``repeat`` > 1 the runs alternate and every
   figure is the median.
"""

from __future__ import annotations

import io
import json
import shutil
import statistics
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from benches.learner import _free_port, _Series

TASKS: tuple[tuple[str, int], ...] = (("centering", 2), ("zoom", 1), ("orientation", 1), ("perspective", 2))
N_JOINTS = 6
WIDTH, HEIGHT = 320, 240
BROYDEN_ALPHA = 0.1
EXPLORE_MOTIONS = 100_000
SETTLE_TICKS = 5
STARTUP_TIMEOUT_S = 90.0
_SHIFT = 4  # cv2 fixed-point fraction bits for sub-pixel discs


# ------------------------------------------------------------------------------------- part 1: one iteration


def target_image() -> np.ndarray:
    """A rendered-like 320 x 240 RGB view of the target: grey background, black plate, 4 white anti-aliased
    discs of radius 4 px at sub-pixel centres (pixels, image frame)."""
    import cv2

    img = np.full((HEIGHT, WIDTH, 3), 128, np.uint8)
    cv2.rectangle(img, (110, 80), (209, 161), (15, 15, 15), thickness=-1)
    for cx, cy in ((131.3, 100.6), (188.7, 101.2), (189.15, 139.8), (130.9, 140.35)):
        centre = (round(cx * (1 << _SHIFT)), round(cy * (1 << _SHIFT)))
        cv2.circle(img, centre, 4 << _SHIFT, (255, 255, 255), thickness=-1, lineType=cv2.LINE_AA, shift=_SHIFT)
    return img


def stacked_jacobian(rng: np.random.Generator) -> np.ndarray:
    """A random well-conditioned 6 x 6 Jacobian (``U diag(s) V^T``, ``s`` in [1, 3]): the four tasks' rows."""
    u, _ = np.linalg.qr(rng.normal(size=(N_JOINTS, N_JOINTS)))
    v, _ = np.linalg.qr(rng.normal(size=(N_JOINTS, N_JOINTS)))
    return (u * rng.uniform(1.0, 3.0, N_JOINTS)) @ v.T


def _split(J: np.ndarray) -> list[np.ndarray]:
    """The stacked Jacobian's row blocks, one per task of :data:`TASKS`."""
    bounds = np.cumsum([0] + [m for _, m in TASKS])
    return [J[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def _us_per_call(fn: Any, iterations: int) -> float:
    t0 = time.perf_counter()
    for _ in range(iterations):
        fn()
    return (time.perf_counter() - t0) / iterations * 1e6


def bench_law(iterations: int = 300, repeat: int = 5, seed: int = 0) -> dict[str, Any]:
    """Part 1: us per iteration of the law, the features, the Broyden updates and all of it, for 1..4 tasks,
    against one ``numpy.linalg.pinv`` of the 6 x 6 stacked Jacobian."""
    from skills import jacobian, moments
    from skills.servo import Gain, Task, stack_law

    if repeat < 1 or iterations < 1:
        raise ValueError("repeat >= 1 and iterations >= 1 are needed")
    rng = np.random.default_rng(seed)
    J = stacked_jacobian(rng)
    blocks = _split(J)
    img = target_image()
    found = moments.detect_points(img)
    if found is None:
        raise RuntimeError(f"the drawn target is not detected: {moments.why_lost(img)}")
    points = found.points
    errors = [rng.normal(size=m) for _, m in TASKS]
    gain = Gain(1.5)
    dqs = rng.normal(0.0, 0.01, size=(iterations, N_JOINTS))

    pinv_all = [_us_per_call(lambda: np.linalg.pinv(J), iterations) for _ in range(repeat)]
    detect_all = [_us_per_call(lambda: moments.detect_points(img), iterations) for _ in range(repeat)]
    rows = []
    for k in range(1, len(TASKS) + 1):
        names = [name for name, _ in TASKS[:k]]
        states = [jacobian.init_broyden(m, N_JOINTS, blocks[i], alpha=BROYDEN_ALPHA)
                  for i, (_, m) in enumerate(TASKS[:k])]
        count = [0]

        def law(names: list[str] = names, k: int = k) -> None:
            stack_law([Task(names[i], errors[i], blocks[i], gain) for i in range(k)], N_JOINTS)

        def features(names: list[str] = names) -> None:
            moments.feature_vector(points, names)

        def broyden(states: list = states, k: int = k, count: list = count) -> None:
            dq = dqs[count[0] % iterations]
            count[0] += 1
            for i in range(k):
                states[i] = jacobian.update_broyden(states[i], dq, blocks[i] @ dq)

        def iteration(names: list[str] = names, k: int = k) -> None:
            target = moments.detect_points(img)
            moments.feature_vector(target.points, names)
            broyden()
            law()

        base, lw, ft, by, it = [], [], [], [], []
        for _ in range(repeat):
            base.append(_us_per_call(lambda: np.linalg.pinv(J), iterations))
            lw.append(_us_per_call(law, iterations))
            ft.append(_us_per_call(features, iterations))
            by.append(_us_per_call(broyden, iterations))
            it.append(_us_per_call(iteration, iterations))
        if any(s.n_updates == 0 for s in states):
            raise RuntimeError("a Broyden update was skipped by its small-motion guard")
        b, law_us, it_us = statistics.median(base), statistics.median(lw), statistics.median(it)
        pinv_all += base
        rows.append({"tasks": k, "task_names": names, "rows": int(sum(m for _, m in TASKS[:k])),
                     "law_us": round(law_us, 2), "features_us": round(statistics.median(ft), 2),
                     "broyden_us": round(statistics.median(by), 2), "iteration_us": round(it_us, 2),
                     "pinv_us": round(b, 3), "law_ratio": round(law_us / b, 2),
                     "iteration_ratio": round(it_us / b, 2), "iterations_per_s": round(1e6 / it_us, 1)})
    return {"baseline": "numpy_pinv_6x6", "pinv_us": round(statistics.median(pinv_all), 3),
            "detect_us": round(statistics.median(detect_all), 2), "image": [WIDTH, HEIGHT], "n_joints": N_JOINTS,
            "iterations": iterations, "repeat": repeat, "rows": rows}


# ----------------------------------------------------------------------------------- part 2: closed loop


def loop_config(port: int, out_dir: Path, baseline: bool = False, config: str = "servo") -> Any:
    """The shipped servo config, exploring for ever: ``explore_motions`` huge, ``settle_ticks`` small, no
    recording, no stop conditions, one stage without a gate (``baseline``: the same body with the eyes actor of
    the shipped ``eyes`` config instead of the servo)."""
    from supervisor.config import StageSpec, load_config

    cfg = load_config(Path(config))
    run = cfg.run.model_copy(update={"record": False, "port": port, "stop_on": [], "stop_at_stage": None,
                                     "duration_s": 0.0, "out_dir": out_dir})
    body = cfg.actors["body"]
    if baseline:
        actors = {"body": body, "eyes": load_config(Path("eyes")).actors["eyes"]}
        stage = StageSpec(name="bench-body-eyes", actors=["body", "eyes"], participants=["eyes"], advance=[])
    else:
        servo = cfg.actors["servo"]
        servo = servo.model_copy(update={"config": {**servo.config, "explore_motions": EXPLORE_MOTIONS,
                                                    "settle_ticks": SETTLE_TICKS}})
        actors = {"body": body, "servo": servo}
        stage = StageSpec(name="bench-servo", actors=["body", "servo"], participants=["servo"], advance=[])
    return cfg.model_copy(update={"run": run, "actors": actors, "stages": [stage]})


def _measure_run(port: int, seconds: float, warmup_s: float, baseline: bool) -> dict[str, Any]:
    """One supervisor run of body + servo (or body + eyes): ticks/s over the timed window."""
    from schemas.runtime import TICK_KEY
    from schemas.servo import STATUS_KEY
    from schemas.wire import decode
    from supervisor.supervisor import Options, Supervisor

    out_dir = Path(tempfile.mkdtemp(prefix="baltazar-bench-servo-"))
    cfg = loop_config(port, out_dir, baseline)
    events: list[str] = []
    sup = Supervisor(cfg, Options(duration_s=0.0), lambda level, text: events.append(f"{level}: {text}"))
    ticks = _Series()
    exploring = threading.Event()
    lock = threading.Lock()
    phases: list[tuple[float, str]] = []

    def on_tick(key: str, payload: bytes) -> None:
        ticks.add(decode(key, payload).tick)

    def on_status(key: str, payload: bytes) -> None:
        phase = str(decode(key, payload).phase)
        with lock:
            phases.append((time.perf_counter(), phase))
        if phase == "explore":
            exploring.set()

    started = ticks.first if baseline else exploring
    what = "body+eyes" if baseline else "servo"
    thread: threading.Thread | None = None
    ok = False
    try:
        sup.start()
        sup.bus.subscribe(TICK_KEY, on_tick)
        if not baseline:
            sup.bus.subscribe(STATUS_KEY, on_status)
        thread = threading.Thread(target=sup.run, name="bench-supervisor", daemon=True)
        thread.start()
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while not started.wait(0.2):
            gave_up = [n for n, m in list(sup.actors.items()) if m.state == "gave_up"]
            if gave_up or time.monotonic() > deadline or not thread.is_alive():
                why = f"gave up on {', '.join(gave_up)}" if gave_up else f"not started in {STARTUP_TIMEOUT_S:.0f} s"
                raise RuntimeError(f"the {what} run did not start ({why}); logs in {sup.run_dir / 'logs'}; "
                                   f"events: {events[-5:]}")
        time.sleep(warmup_s)
        t0 = time.perf_counter()
        time.sleep(seconds)
        t1 = time.perf_counter()
        crashed = [n for n, m in list(sup.actors.items()) if m.state != "running"]
        if crashed:
            raise RuntimeError(f"actors not running at the end of the window: {crashed}; logs in {sup.run_dir}")
        ok = True
    finally:
        sup.stop_requested.set()
        if thread is not None:
            thread.join(timeout=30.0)
        sup.shutdown()
        if ok:
            shutil.rmtree(out_dir, ignore_errors=True)
    with lock:
        seen = Counter(p for t, p in phases if t0 <= t <= t1)
    return {"ticks_per_s": ticks.slope(t0, t1), "ticks": ticks.count(t0, t1), "window_s": t1 - t0,
            "phases": dict(seen)}


def bench_loop(seconds: float = 15.0, repeat: int = 3, port: int | None = None, warmup_s: float = 3.0,
               baseline: bool = True) -> dict[str, Any]:
    """Part 2: closed-loop servo ticks/s in lockstep, against body and eyes alone."""
    if repeat < 1 or seconds <= 0 or warmup_s < 0:
        raise ValueError("repeat >= 1, seconds > 0 and warmup_s >= 0 are needed")
    runs: list[dict[str, Any]] = []
    bases: list[dict[str, Any]] = []
    for _ in range(repeat):  # alternate, so that a slow spell of the machine hits both alike
        runs.append(_measure_run(port or _free_port(), seconds, warmup_s, baseline=False))
        if baseline:
            bases.append(_measure_run(port or _free_port(), seconds, warmup_s, baseline=True))

    def med(rs: list[dict[str, Any]]) -> float | None:
        values = [r["ticks_per_s"] for r in rs if r["ticks_per_s"] is not None]
        return round(statistics.median(values), 2) if values else None

    phases: Counter[str] = Counter()
    for r in runs:
        phases.update(r["phases"])
    servo = med(runs)
    out: dict[str, Any] = {"servo_ticks_per_s": servo, "phases": dict(phases), "explore_motions": EXPLORE_MOTIONS,
                           "settle_ticks": SETTLE_TICKS, "seconds": seconds, "warmup_s": warmup_s, "repeat": repeat}
    if bases:
        base = med(bases)
        out["body_eyes_ticks_per_s"] = base
        out["ratio"] = round(servo / base, 3) if servo is not None and base else None
    return out


# ------------------------------------------------------------------------------------------------ run


def run_bench(iterations: int = 300, repeat: int = 3, seconds: float = 15.0, port: int | None = None, *,
              warmup_s: float = 3.0, loop: bool = True) -> dict[str, Any]:
    """Both parts (``loop=False``: the pure part only): ``{"law": bench_law(...), "loop": bench_loop(...)}``;
    ``repeat`` is the pure part's repeats and the closed loop's runs of each kind."""
    result: dict[str, Any] = {"law": bench_law(iterations, repeat)}
    if loop:
        result["loop"] = bench_loop(seconds, repeat, port, warmup_s)
    return result


def format_table(result: dict[str, Any]) -> str:
    """The result as plain-text tables (what ``baltazar bench servo`` prints without ``--json``)."""
    from rich.console import Console
    from rich.table import Table

    buf = io.StringIO()
    console = Console(file=buf, width=120, force_terminal=False, color_system=None)
    lw = result.get("law")
    if lw:
        table = Table(title=f"One servo iteration (n = {lw['n_joints']} joints), us, vs numpy pinv of the 6x6 "
                            f"stacked Jacobian ({lw['pinv_us']:.2f} us)")
        for name in ("tasks", "rows", "law us", "law ÷ pinv", "features us", "Broyden us", "iteration us",
                     "iteration ÷ pinv", "iterations/s"):
            table.add_column(name, justify="right")
        for r in lw["rows"]:
            table.add_row(str(r["tasks"]), str(r["rows"]), f"{r['law_us']:.1f}", f"{r['law_ratio']:.1f}x",
                          f"{r['features_us']:.1f}", f"{r['broyden_us']:.1f}", f"{r['iteration_us']:.1f}",
                          f"{r['iteration_ratio']:.1f}x", f"{r['iterations_per_s']:.0f}")
        console.print(table)
        console.print(f"tasks in order: {', '.join(lw['rows'][-1]['task_names'])}; detect_points on "
                      f"{lw['image'][0]}x{lw['image'][1]}: {lw['detect_us']:.1f} us (in every iteration); medians "
                      f"of {lw['repeat']} repeat(s) of {lw['iterations']} iterations")
    lp = result.get("loop")
    if lp:
        table = Table(title="Closed loop in lockstep (body + servo, exploring) vs body and eyes")
        for name in ("run", "ticks/s", "÷ body+eyes"):
            table.add_column(name, justify="left" if name == "run" else "right")

        def num(v: float | None, fmt: str = ".2f") -> str:
            return "-" if v is None else format(v, fmt)

        table.add_row("servo", num(lp["servo_ticks_per_s"]), num(lp.get("ratio"), ".3f"))
        if lp.get("body_eyes_ticks_per_s") is not None:
            table.add_row("body+eyes", num(lp["body_eyes_ticks_per_s"]), "1.000")
        console.print(table)
        phases = ", ".join(f"{k} {v}" for k, v in sorted(lp["phases"].items())) or "none"
        console.print(f"servo phases in the windows (status messages): {phases}; windows of {lp['seconds']:g} s "
                      f"after {lp['warmup_s']:g} s warm-up; medians of {lp['repeat']} run(s)")
    return buf.getvalue()


def run(json_out: bool, **kwargs: Any) -> dict[str, Any]:
    """``baltazar bench servo``: measure (``run_bench``'s arguments), then print a table or one JSON object."""
    result = run_bench(**kwargs)
    if json_out:
        print(json.dumps(result), flush=True)
    else:
        print(format_table(result), end="", flush=True)
    return result


if __name__ == "__main__":
    run("--json" in sys.argv[1:], loop="--law-only" not in sys.argv[1:])
