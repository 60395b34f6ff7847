"""``baltazar bench learner``: the cost of LWR per sample, and babbling samples per second through stage 1.

Two parts, each against a baseline measured in the same run; figures are reported, never asserted.

1. **LWR per sample** (:mod:`skills.lwr`, the shape of the learner's minimum-order SMM: 4 inputs
   ``x = [az, el, arm_3, arm_4]``, 2 outputs ``[arm_1, arm_2]``, widths ``[0.12, 0.12, 0.15, 0.15]``,
   threshold 1, no forgetting, ridge 1e-6). For each kernel count ``M`` a state is filled with random samples
   spread over a box wide enough for about every sample to open a kernel, until it holds exactly ``M``
   (``max_kernels = M``, so none is added while timing). Then ``update()`` (carrying the state on, as the
   learner does) and ``predict()`` are timed on ``samples`` fresh samples from the same box: microseconds per
   sample, the median over ``repeat`` repeats. Baseline: one recursive least squares step of the same size as
   one kernel's model (5 regressors, 2 outputs: gain, parameter and 5x5 covariance update) in plain numpy.
   Reported: us/sample, the ratio to the baseline step and the growth per kernel (least-squares slope of
   us/sample against ``M``).
2. **Babbling pipeline** (the shipped ``stage1`` config, in this process's supervisor, lockstep clock): body,
   eyes, babbler and learner, with the learner's budget so large that it babbles throughout, no reacher or
   evaluator, no recording, no stage gate. After the first ``learner/progress`` and a warm-up, a window of
   ``seconds``: ``samples_per_s`` is the least-squares slope of the learner's sample count over time (from
   ``learner/progress``, every tick; ``metric_samples_per_s`` the same from ``metrics/learner/samples``, every
   50 samples), ``ticks_per_s`` that of ``clock/tick``. Baseline: the same config with only the body and the
   eyes (participant: eyes), its ``ticks_per_s``. ``tick_ratio = pipeline ticks/s / body+eyes ticks/s``.
   With ``repeat`` > 1 every figure is the median over the repeats (pipeline and baseline alternate).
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
from pathlib import Path
from typing import Any

import numpy as np

KERNELS: tuple[int, ...] = (10, 30, 100, 300, 1000)
N_IN, N_OUT = 4, 2
WIDTH = (0.12, 0.12, 0.15, 0.15)
THRESHOLD, FORGETTING, RIDGE = 1.0, 1.0, 1e-6
PIPELINE_ACTORS = ["body", "eyes", "babbler", "learner"]
PIPELINE_PARTICIPANTS = ["eyes", "babbler", "learner"]
BASELINE_ACTORS = ["body", "eyes"]
BASELINE_PARTICIPANTS = ["eyes"]
HUGE_BUDGET = 1_000_000_000
STARTUP_TIMEOUT_S = 90.0


# ------------------------------------------------------------------------------------------ part 1: LWR


def _target(x: np.ndarray) -> np.ndarray:
    """A smooth 4 -> 2 map for the samples (its values do not change the cost)."""
    x = np.atleast_2d(x)
    return np.stack([np.sin(x[:, 0]) + 0.3 * x[:, 2], np.cos(x[:, 1]) - 0.2 * x[:, 3]], axis=1)


def _half_width(m: int) -> np.ndarray:
    """Half-width of the sample box: about 4 M kernel volumes, so that nearly every sample opens a kernel."""
    return np.asarray(WIDTH) * max(1.0, (4.0 * m) ** 0.25)


def filled_state(m: int, seed: int = 0) -> Any:
    """An LWR state with exactly ``m`` kernels (``max_kernels = m``), filled from random samples."""
    from skills import lwr

    rng = np.random.default_rng(seed)
    state = lwr.init(N_IN, N_OUT, width=np.asarray(WIDTH), threshold=THRESHOLD, forgetting=FORGETTING,
                     ridge=RIDGE, max_kernels=m)
    half = _half_width(m)
    tries = 0
    while state.n_kernels < m:
        tries += 1
        if tries > 50 * m + 100:  # cannot happen with the box above; widen rather than loop forever
            half = half * 1.5
            tries = 0
        x = rng.uniform(-half, half)
        state = lwr.update(state, x, _target(x)[0])
    return state


def _time_per_sample(fn: Any, xs: np.ndarray, ys: np.ndarray) -> float:
    """Microseconds per call of fn(x, y) over the samples."""
    t0 = time.perf_counter()
    for x, y in zip(xs, ys, strict=True):
        fn(x, y)
    return (time.perf_counter() - t0) / len(xs) * 1e6


def _rls_step_us(samples: int, rng: np.random.Generator) -> float:
    """us per recursive least squares step: 5 regressors (4 inputs and a bias), 2 outputs, plain numpy."""
    d = N_IN + 1
    xs = np.hstack([rng.normal(size=(samples, N_IN)), np.ones((samples, 1))])
    ys = _target(xs[:, :N_IN])
    lam = FORGETTING
    P = np.eye(d) * 1e3
    theta = np.zeros((d, N_OUT))

    def step(x: np.ndarray, y: np.ndarray) -> None:
        nonlocal P, theta
        px = P @ x
        k = px / (lam + x @ px)
        theta = theta + np.outer(k, y - x @ theta)
        P = (P - np.outer(k, px)) / lam

    return _time_per_sample(step, xs, ys)


def bench_lwr(kernels: list[int] | tuple[int, ...] = KERNELS, samples: int = 200, repeat: int = 5,
              seed: int = 0) -> dict[str, Any]:
    """Part 1: us per ``update``/``predict`` at each kernel count, against one RLS step of the same size.

    The baseline is timed in every repeat next to the LWR calls (a slow spell of the machine hits both);
    each row's ratios use that row's median baseline, ``baseline_us`` is the median over all of them."""
    from skills import lwr

    if repeat < 1 or samples < 1 or not kernels or min(kernels) < 1:
        raise ValueError("repeat >= 1, samples >= 1 and at least one kernel count >= 1 are needed")
    rng = np.random.default_rng(seed)
    rows, all_base = [], []
    for m in kernels:
        state = filled_state(int(m), seed)
        half = _half_width(int(m))
        upd, pred, base = [], [], []
        for _ in range(repeat):
            xs = rng.uniform(-half, half, size=(samples, N_IN))
            ys = _target(xs)
            holder = [state]

            def do_update(x: np.ndarray, y: np.ndarray, holder: list = holder) -> None:
                holder[0] = lwr.update(holder[0], x, y)

            base.append(_rls_step_us(samples, rng))
            upd.append(_time_per_sample(do_update, xs, ys))
            pred.append(_time_per_sample(lambda x, y, s=holder[0]: lwr.predict(s, x), xs, ys))
            state = holder[0]
        if state.n_kernels != m:
            raise RuntimeError(f"the state holds {state.n_kernels} kernels, not {m}")
        u, p, b = statistics.median(upd), statistics.median(pred), statistics.median(base)
        all_base += base
        rows.append({"kernels": int(m), "update_us": round(u, 2), "predict_us": round(p, 2),
                     "baseline_us": round(b, 3), "update_ratio": round(u / b, 2),
                     "predict_ratio": round(p / b, 2), "update_per_s": round(1e6 / u, 1)})
    baseline = statistics.median(all_base)
    ms = np.array([r["kernels"] for r in rows], dtype=float)

    def slope(key: str) -> float | None:
        if len(ms) < 2 or np.ptp(ms) == 0:
            return None
        return round(float(np.polyfit(ms, [r[key] for r in rows], 1)[0]), 4)

    return {"baseline": "rls_step_5x2", "baseline_us": round(baseline, 3), "samples": samples,
            "repeat": repeat, "rows": rows, "update_us_per_kernel": slope("update_us"),
            "predict_us_per_kernel": slope("predict_us")}


# ------------------------------------------------------------------------------------- part 2: pipeline


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def pipeline_config(port: int, out_dir: Path, body_only: bool = False, config: str = "stage1") -> Any:
    """The shipped stage-1 config, babbling for ever: learner budget huge, no reacher or evaluator, no
    recording, no stop conditions and a single stage without a gate (``body_only``: body and eyes only)."""
    from supervisor.config import StageSpec, load_config

    cfg = load_config(Path(config))
    run = cfg.run.model_copy(update={"record": False, "port": port, "stop_on": [], "stop_at_stage": None,
                                     "duration_s": 0.0, "out_dir": out_dir})
    actors = dict(cfg.actors)
    learner = actors["learner"]
    # A fixed budget it never reaches (the shipped config stops when the maps are learned, after ~400 samples).
    config = {**learner.config, "stop": "budget", "budget": HUGE_BUDGET}
    actors["learner"] = learner.model_copy(update={"config": config})
    for name in ("reacher", "evaluator"):
        actors.pop(name, None)
    names, participants = ((BASELINE_ACTORS, BASELINE_PARTICIPANTS) if body_only
                           else (PIPELINE_ACTORS, PIPELINE_PARTICIPANTS))
    stage = StageSpec(name="bench-" + ("body-eyes" if body_only else "babbling"), actors=list(names),
                      participants=list(participants), advance=[])
    return cfg.model_copy(update={"run": run, "actors": actors, "stages": [stage]})


class _Series:
    """(arrival time, value) pairs from the router session's subscriber callbacks."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.points: list[tuple[float, float]] = []
        self.first = threading.Event()

    def add(self, value: float) -> None:
        now = time.perf_counter()
        with self.lock:
            self.points.append((now, float(value)))
        self.first.set()

    def slope(self, t0: float, t1: float) -> float | None:
        """Least-squares slope of value over time in [t0, t1] (per second); None below two points."""
        with self.lock:
            pts = [(t, v) for t, v in self.points if t0 <= t <= t1]
        if len(pts) < 2 or pts[-1][0] == pts[0][0]:
            return None
        t, v = np.array(pts).T
        return float(np.polyfit(t - t[0], v, 1)[0])

    def count(self, t0: float, t1: float) -> int:
        with self.lock:
            return sum(1 for t, _ in self.points if t0 <= t <= t1)


def _measure_run(port: int, seconds: float, warmup_s: float, body_only: bool) -> dict[str, Any]:
    """One supervisor run of the pipeline (or of body and eyes alone): rates over the timed window."""
    from schemas.learning import PROGRESS_KEY
    from schemas.runtime import TICK_KEY
    from schemas.wire import decode
    from supervisor.supervisor import Options, Supervisor

    out_dir = Path(tempfile.mkdtemp(prefix="baltazar-bench-learner-"))
    cfg = pipeline_config(port, out_dir, body_only)
    events: list[str] = []
    sup = Supervisor(cfg, Options(duration_s=0.0), lambda level, text: events.append(f"{level}: {text}"))
    ticks, progress, metric = _Series(), _Series(), _Series()

    def on_tick(key: str, payload: bytes) -> None:
        ticks.add(decode(key, payload).tick)

    def on_progress(key: str, payload: bytes) -> None:
        progress.add(decode(key, payload).samples)

    def on_metric(key: str, payload: bytes) -> None:
        metric.add(decode(key, payload).value)

    thread: threading.Thread | None = None
    ok = False
    try:
        sup.start()
        sup.bus.subscribe(TICK_KEY, on_tick)
        if not body_only:
            sup.bus.subscribe(PROGRESS_KEY, on_progress)
            sup.bus.subscribe("metrics/learner/samples", on_metric)
        thread = threading.Thread(target=sup.run, name="bench-supervisor", daemon=True)
        thread.start()
        started = ticks if body_only else progress
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while not started.first.wait(0.2):
            gave_up = [n for n, m in list(sup.actors.items()) if m.state == "gave_up"]
            if gave_up or time.monotonic() > deadline or not thread.is_alive():
                why = (f"gave up on {', '.join(gave_up)}" if gave_up
                       else f"nothing in {STARTUP_TIMEOUT_S:.0f} s")
                what = "body+eyes" if body_only else "pipeline"
                raise RuntimeError(f"the {what} run did not start ({why}); "
                                   f"logs in {sup.run_dir / 'logs'}; events: {events[-5:]}")
        time.sleep(warmup_s)
        t0 = time.perf_counter()
        time.sleep(seconds)
        t1 = time.perf_counter()
        crashed = [n for n, m in list(sup.actors.items()) if m.state != "running"]
        if crashed:
            raise RuntimeError(f"actors not running at the end of the window: {crashed}; "
                               f"logs in {sup.run_dir}")
        ok = True
    finally:
        sup.stop_requested.set()
        if thread is not None:
            thread.join(timeout=30.0)
        sup.shutdown()
        if ok:
            shutil.rmtree(out_dir, ignore_errors=True)
    result = {"ticks_per_s": ticks.slope(t0, t1), "ticks": ticks.count(t0, t1), "window_s": t1 - t0}
    if not body_only:
        result["samples_per_s"] = progress.slope(t0, t1)
        result["metric_samples_per_s"] = metric.slope(t0, t1)
    return result


def bench_pipeline(seconds: float = 40.0, repeat: int = 1, port: int | None = None,
                   warmup_s: float = 5.0, baseline: bool = True) -> dict[str, Any]:
    """Part 2: babbling samples/s and ticks/s of the stage-1 pipeline, against body and eyes alone."""
    if repeat < 1 or seconds <= 0 or warmup_s < 0:
        raise ValueError("repeat >= 1, seconds > 0 and warmup_s >= 0 are needed")
    runs: list[dict[str, Any]] = []
    bases: list[dict[str, Any]] = []
    for _ in range(repeat):  # alternate, so that a slow spell of the machine hits both alike
        runs.append(_measure_run(port or _free_port(), seconds, warmup_s, body_only=False))
        if baseline:
            bases.append(_measure_run(port or _free_port(), seconds, warmup_s, body_only=True))

    def med(rs: list[dict[str, Any]], key: str, digits: int = 2) -> float | None:
        values = [r[key] for r in rs if r[key] is not None]  # None: fewer than two points in the window
        return round(statistics.median(values), digits) if values else None

    out: dict[str, Any] = {
        "samples_per_s": med(runs, "samples_per_s"),
        "metric_samples_per_s": med(runs, "metric_samples_per_s"),
        "ticks_per_s": med(runs, "ticks_per_s"),
        "seconds": seconds, "warmup_s": warmup_s, "repeat": repeat,
    }
    sps, tps = out["samples_per_s"], out["ticks_per_s"]
    out["samples_per_tick"] = round(sps / tps, 3) if sps is not None and tps else None
    if bases:
        base = med(bases, "ticks_per_s")
        out["baseline_ticks_per_s"] = base
        out["tick_ratio"] = round(tps / base, 3) if tps is not None and base else None
    return out


# ------------------------------------------------------------------------------------------------ run


def run_bench(samples: int = 200, kernels: list[int] | tuple[int, ...] = KERNELS, repeat: int = 3,
              seconds: float = 40.0, port: int | None = None, *, warmup_s: float = 5.0,
              pipeline: bool = True) -> dict[str, Any]:
    """Both parts (``pipeline=False``: LWR only):
    ``{"lwr": bench_lwr(...), "pipeline": bench_pipeline(...)}``."""
    result: dict[str, Any] = {"lwr": bench_lwr(kernels, samples, repeat)}
    if pipeline:
        result["pipeline"] = bench_pipeline(seconds, repeat, port, warmup_s)
    return result


def format_table(result: dict[str, Any]) -> str:
    """The result as plain-text tables (what ``baltazar bench learner`` prints without ``--json``)."""
    from rich.console import Console
    from rich.table import Table

    buf = io.StringIO()
    console = Console(file=buf, width=110, force_terminal=False, color_system=None)
    lw = result.get("lwr")
    if lw:
        table = Table(title=f"LWR per sample (4 in, 2 out), vs one RLS step of the same size "
                            f"({lw['baseline_us']:.2f} us)")
        for name in ("kernels", "update us", "update ÷ RLS", "predict us", "predict ÷ RLS", "updates/s"):
            table.add_column(name, justify="right")
        for r in lw["rows"]:
            table.add_row(str(r["kernels"]), f"{r['update_us']:.1f}", f"{r['update_ratio']:.1f}x",
                          f"{r['predict_us']:.1f}", f"{r['predict_ratio']:.1f}x", f"{r['update_per_s']:.0f}")
        console.print(table)

        def per_kernel(v: float | None) -> str:
            return "n/a" if v is None else f"{v:.3f} us/kernel"

        console.print(f"growth per kernel: update {per_kernel(lw['update_us_per_kernel'])}, predict "
                      f"{per_kernel(lw['predict_us_per_kernel'])}; medians of {lw['repeat']} repeat(s) of "
                      f"{lw['samples']} samples")
    pl = result.get("pipeline")
    if pl:
        table = Table(title="Stage-1 babbling in lockstep (body, eyes, babbler, learner) vs body and eyes")
        for name in ("run", "samples/s", "ticks/s", "samples/tick", "ticks ÷ body+eyes"):
            table.add_column(name, justify="left" if name == "run" else "right")

        def num(v: float | None, fmt: str = ".2f") -> str:
            return "-" if v is None else format(v, fmt)

        table.add_row("pipeline", num(pl["samples_per_s"]), num(pl["ticks_per_s"]),
                      num(pl.get("samples_per_tick"), ".3f"), num(pl.get("tick_ratio"), ".3f"))
        if pl.get("baseline_ticks_per_s") is not None:
            table.add_row("body+eyes", "-", num(pl["baseline_ticks_per_s"]), "-", "1.000")
        console.print(table)
        console.print(f"samples/s from metrics/learner/samples: {num(pl.get('metric_samples_per_s'))}; "
                      f"windows of {pl['seconds']:g} s after {pl['warmup_s']:g} s warm-up; medians of "
                      f"{pl['repeat']} run(s)")
    return buf.getvalue()


def run(json_out: bool, **kwargs: Any) -> dict[str, Any]:
    """``baltazar bench learner``: measure (``run_bench``'s arguments), then print a table or one JSON
    object."""
    result = run_bench(**kwargs)
    if json_out:
        print(json.dumps(result), flush=True)
    else:
        print(format_table(result), end="", flush=True)
    return result


if __name__ == "__main__":
    run("--json" in sys.argv[1:], pipeline="--lwr-only" not in sys.argv[1:])
