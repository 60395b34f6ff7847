"""``baltazar experiment NAME``: one of the thesis' chapter-2 experiments, through the real actors in lockstep.

Each experiment is the stage-1 run (``supervisor/configs/stage1.toml``: body, eyes, babbler, learner, reacher,
evaluator, over the embedded Zenoh router) with a single stage, the seed and the sample budget given, and
only the trials it needs. It ends when the actor that produces the experiment's report publishes it on
``experiment/report/NAME``; the report is written as ``OUT/NAME.json`` and ``OUT/NAME.png``
(:mod:`supervisor.experiment_report`), and logged to Rerun twice: the whole run is recorded as usual
(``OUT/<run-id>.rrd``), and ``OUT/NAME.rrd`` holds the plot and the report's numbers.

=================  =====================  ===========================================================
experiment         reported by            what runs after the babbling budget
=================  =====================  ===========================================================
``table-2.1``      learner (body maps)    nothing: the full-arm SMM is fitted at the budget
``fig-2.7``        learner                nothing: held-out errors of the minimum-order SMM
``learning-curve`` learner                nothing: held-out accuracy every 50 samples
``fig-2.8``        reacher                ``--trials`` redundancy optimisations (default 3)
``reach``          evaluator              ``--trials`` open-loop reaches (default 100)
=================  =====================  ===========================================================
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from schemas.learning import ExperimentReport, report_key
from schemas.wire import WireError, decode
from supervisor.config import SupervisorConfig, load_config
from supervisor.experiment_report import EXPERIMENTS, summary_lines, write_outputs

DEFAULT_TRIALS = {"fig-2.8": 3, "reach": 100}


class ExperimentError(RuntimeError):
    pass


def experiment_config(base: SupervisorConfig, name: str, *, seed: int, samples: int, trials: int | None,
                      out: Path, port: int | None = None) -> SupervisorConfig:
    """The stage-1 config turned into experiment ``name``: one stage without gate, seeds and budget set."""
    if name not in EXPERIMENTS:
        raise ExperimentError(f"unknown experiment {name!r}; known: {', '.join(EXPERIMENTS)}")
    n_trials = DEFAULT_TRIALS.get(name, 0) if trials is None else trials
    actors = {k: v.model_copy(deep=True) for k, v in base.actors.items()}

    def set_config(actor: str, **values: Any) -> None:
        actors[actor] = actors[actor].model_copy(update={"config": {**actors[actor].config, **values}})

    set_config("body", seed=seed)
    set_config("babbler", seed=seed)
    set_config("learner", budget=samples, seed=seed, body_maps=name == "table-2.1")
    set_config("reacher", seed=seed + 1, trials=n_trials if name == "reach" else 0,
               optimise_trials=n_trials if name == "fig-2.8" else 0)
    first = base.stages[0].model_copy(update={"advance": []})
    run = base.run.model_copy(update={
        "duration_s": 0.0, "stop_at_stage": None, "stop_on": [], "out_dir": out,
        "recorder": {**base.run.recorder, "eye_every": 6, "eye_jpeg_quality": 80},
        **({"port": port} if port is not None else {}),
    })
    return base.model_copy(update={"actors": actors, "stages": [first], "run": run})


def _finished(name: str, report: dict[str, Any], trials: int) -> bool:
    return name != "reach" or int(report.get("trials", 0)) >= trials


def run_experiment(name: str, *, seed: int = 0, samples: int = 2000, trials: int | None = None,
                   out: Path = Path("results"), port: int | None = None, config: Path = Path("stage1"),
                   timeout_s: float | None = None,
                   on_event: Callable[[str, str], None] = lambda level, text: None) -> tuple[dict, list[Path]]:
    """Run experiment ``name``; returns the report and the files written (JSON, PNG, the plot's .rrd)."""
    from supervisor.supervisor import Options, Supervisor

    out = Path(out)
    cfg = experiment_config(load_config(config), name, seed=seed, samples=samples, trials=trials, out=out,
                            port=port)
    n_trials = DEFAULT_TRIALS.get(name, 0) if trials is None else trials
    # A generous ceiling (the 2-core VM runs ~10-15 lockstep ticks/s): a stuck run ends with an error.
    limit = timeout_s if timeout_s is not None else 300.0 + 0.5 * samples + 8.0 * n_trials
    sup = Supervisor(cfg, Options(duration_s=limit), on_event)
    got: dict[str, Any] = {}
    lock = threading.Lock()

    def on_report(key: str, payload: bytes) -> None:
        try:
            msg = decode(key, payload)
        except WireError:
            return
        if isinstance(msg, ExperimentReport):
            report = json.loads(msg.data_json)
            with lock:
                got["report"] = report
                if _finished(name, report, n_trials) and sup.stop_at is None:
                    sup.stop_at = time.monotonic() + cfg.run.linger_s

    sup.install_signal_handlers()
    try:
        sup.start()
        assert sup.bus is not None
        sup.bus.subscribe(report_key(name), on_report)
        on_event("info", f"experiment {name}: run {sup.run_id}, seed {seed}, {samples} samples"
                 + (f", {n_trials} trials" if n_trials else ""))
        sup.run()
    finally:
        sup.shutdown()
    report = got.get("report")
    if report is None or not _finished(name, report, n_trials):
        raise ExperimentError(f"experiment {name} produced no {'complete ' if report else ''}report within "
                              f"{limit:.0f} s; actor logs in {sup.run_dir / 'logs'}")
    report = {**report, "experiment": name, "seed": seed, "run_id": sup.run_id,
              "recording": str(out / f"{sup.run_id}.rrd")}
    paths = write_outputs(name, report, out)
    paths.append(log_to_rerun(name, report, out, next((p for p in paths if p.suffix == ".png"), None)))
    return report, paths


def log_to_rerun(name: str, report: dict[str, Any], out: Path, png: Path | None) -> Path:
    """``out/NAME.rrd``: the plot as an image, the report as text, and its curves as series."""
    import rerun as rr

    path = out / f"{name}.rrd"
    rec = rr.RecordingStream(f"baltazar-experiment-{name.replace('.', '_')}")  # no dots in app ids
    rec.save(str(path))
    rec.log("report", rr.TextDocument(json.dumps({k: v for k, v in report.items() if not isinstance(v, list)},
                                                  indent=2, default=str), media_type="text/markdown"), static=True)
    if png is not None:
        rec.log("plot", rr.EncodedImage(path=png), static=True)
    for line in summary_lines(name, report):
        rec.log("summary", rr.TextLog(line), static=False)
    if name == "learning-curve":
        for i, n in enumerate(report.get("samples", [])):
            rec.set_time("samples", sequence=int(n))
            for j, values in report.get("fraction_within_0_05_rad", {}).items():
                rec.log(f"fraction_within_0_05_rad/{j}", rr.Scalars(values[i]))
    elif name == "fig-2.8":
        for i, c in enumerate(report.get("cost", [])):
            rec.set_time("iteration", sequence=i)
            rec.log("cost", rr.Scalars(c))
            for j, q in zip(report.get("joint_names", []), report.get("joints_rad", [[]])[i], strict=False):
                rec.log(f"joints/{j}", rr.Scalars(q))
    elif name == "fig-2.7":
        for j in report.get("joints", []):
            true, pred = report["true_rad"][j], report["predicted_rad"][j]
            for i, (t, p) in enumerate(zip(true, pred, strict=False)):
                rec.set_time("held_out_sample", sequence=i)
                rec.log(f"{j}/true", rr.Scalars(t))
                rec.log(f"{j}/predicted", rr.Scalars(p))
    elif name == "reach":
        for i, d in enumerate(report.get("distance_m", [])):
            rec.set_time("trial", sequence=i)
            rec.log("distance_m", rr.Scalars(d))
    rec.flush()
    return path
