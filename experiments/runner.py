"""The generic runner of ``baltazar experiment NAME``: the stage-1 run turned into one experiment.

The stage-1 config (``supervisor/configs/stage1.toml``: body, eyes, babbler, learner, reacher, evaluator over the
embedded Zenoh router, in lockstep) with one stage and no gate, the seed and the sample budget set, no trials
unless the experiment asks for them (:meth:`Experiment.overrides`). The run ends when the experiment's reporter
publishes a report on ``experiment/report/NAME`` that :meth:`Experiment.finished` accepts; every report is
validated against the experiment's model when it arrives, and a wrong one ends the run with an error. The last
one is written by :func:`experiments.outputs.write_outputs`; the whole run is recorded as usual
(``OUT/<run-id>.rrd``). Same seed, same report.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from experiments.base import Experiment, Report, ReportError, RunInfo, lookup
from experiments.outputs import write_outputs
from supervisor.config import SupervisorConfig, load_config

#: What every experiment starts from, before its own overrides: no body maps, no trials.
BASE_OVERRIDES: dict[str, dict[str, Any]] = {"learner": {"body_maps": False},
                                             "reacher": {"trials": 0, "optimise_trials": 0}}


class ExperimentError(RuntimeError):
    """An experiment that could not run or produced no (valid, complete) report; one line."""


@dataclass(frozen=True)
class Result:
    experiment: Experiment
    report: Report
    run: RunInfo
    paths: list[Path]  #: NAME.json, NAME.png, NAME.rrd


def trials_of(exp: Experiment, trials: int | None) -> int:
    return exp.default_trials if trials is None else trials


def experiment_config(base: SupervisorConfig, exp: Experiment, *, seed: int, samples: int, trials: int | None,
                      out: Path, port: int | None = None) -> SupervisorConfig:
    """``base`` turned into experiment ``exp``: one stage without gate, seeds, budget and overrides set."""
    actors = {k: v.model_copy(deep=True) for k, v in base.actors.items()}
    # The thesis' experiments learn a fixed budget of samples (the developmental run learns until it has learned).
    values: dict[str, dict[str, Any]] = {"body": {"seed": seed}, "babbler": {"seed": seed},
                                         "learner": {"stop": "budget", "budget": samples, "seed": seed},
                                         "reacher": {"seed": seed + 1}}
    for layer in (BASE_OVERRIDES, exp.overrides(trials_of(exp, trials))):
        for actor, update in layer.items():
            values[actor] = {**values.get(actor, {}), **update}
    for actor, update in values.items():
        if actor not in actors:
            raise ExperimentError(f"experiment {exp.name} sets actor {actor!r}, which the config does not have")
        actors[actor] = actors[actor].model_copy(update={"config": {**actors[actor].config, **update}})
    first = base.stages[0].model_copy(update={"advance": []})
    if exp.reporter not in first.actors:
        raise ExperimentError(f"experiment {exp.name} is reported by {exp.reporter!r}, which the config's first stage "
                              f"does not run ({', '.join(first.actors)})")
    run = base.run.model_copy(update={
        "duration_s": 0.0, "stop_at_stage": None, "stop_on": [], "out_dir": out,
        "recorder": {**base.run.recorder, "eye_every": 6, "eye_jpeg_quality": 80},
        **({"port": port} if port is not None else {}),
    })
    return base.model_copy(update={"actors": actors, "stages": [first], "run": run})


def run_experiment(name: str, *, seed: int = 0, samples: int = 2000, trials: int | None = None,
                   out: Path = Path("results"), port: int | None = None, config: Path = Path("stage1"),
                   timeout_s: float | None = None, progress_every_s: float | None = None,
                   on_event: Callable[[str, str], None] = lambda level, text: None) -> Result:
    """Run experiment ``name`` and write its files; raises :class:`UnknownExperiment` or :class:`ExperimentError`."""
    from schemas.learning import ExperimentReport, report_key
    from schemas.wire import WireError, decode
    from supervisor.supervisor import Options, Supervisor

    exp = lookup(name)
    out = Path(out)
    n_trials = trials_of(exp, trials)
    cfg = experiment_config(load_config(config), exp, seed=seed, samples=samples, trials=trials, out=out,
                            port=port)
    # A generous ceiling (the 2-core VM runs ~10-15 lockstep ticks/s): a stuck run ends with an error.
    limit = timeout_s if timeout_s is not None else 300.0 + 0.5 * samples + 8.0 * n_trials
    sup = Supervisor(cfg, Options(duration_s=limit, progress_every_s=progress_every_s), on_event)
    got: dict[str, Any] = {}
    lock = threading.Lock()

    def on_report(key: str, payload: bytes) -> None:
        try:
            msg = decode(key, payload)
        except WireError:
            return
        if not isinstance(msg, ExperimentReport):
            return
        try:
            report = exp.validate(json.loads(msg.data_json))
        except (ReportError, ValueError) as e:
            with lock:
                got["error"] = str(e)
            sup.stop_requested.set()
            return
        with lock:
            got["report"] = report
            if exp.finished(report, n_trials) and sup.stop_at is None:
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
    if "error" in got:
        raise ExperimentError(f"experiment {name}: {got['error']}")
    report = got.get("report")
    if report is None or not exp.finished(report, n_trials):
        raise ExperimentError(f"experiment {name} produced no {'complete ' if report else ''}report within "
                              f"{limit:.0f} s; actor logs in {sup.run_dir / 'logs'}")
    run = RunInfo(experiment=name, seed=seed, run_id=sup.run_id, recording=str(out / f"{sup.run_id}.rrd"))
    return Result(exp, report, run, write_outputs(exp, report, out, run))
