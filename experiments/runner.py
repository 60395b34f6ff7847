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
                      out: Path, port: int | None = None,
                      extra: dict[str, dict[str, Any]] | None = None) -> SupervisorConfig:
    """``base`` turned into experiment ``exp``: one stage without gate, seeds, budget and overrides set (the
    runner's own values only for the actors ``base`` has; ``exp``'s overrides and ``extra`` must name actors it
    has)."""
    actors = {k: v.model_copy(deep=True) for k, v in base.actors.items()}
    # The thesis' experiments learn a fixed budget of samples (the developmental run learns until it has learned).
    runner: dict[str, dict[str, Any]] = {"body": {"seed": seed}, "babbler": {"seed": seed},
                                         "learner": ({"stop": "budget", "budget": samples} if exp.learner_budget
                                                     else {}) | {"seed": seed},
                                         "reacher": {"seed": seed + 1}, "servo": {"seed": seed}}
    values: dict[str, dict[str, Any]] = {}
    for actor, update in [*runner.items(), *BASE_OVERRIDES.items()]:
        if actor in actors:
            values[actor] = {**values.get(actor, {}), **update}
    impls: dict[str, str] = {}
    for layer in (exp.overrides(trials_of(exp, trials)), extra or {}):
        for actor, update in layer.items():
            update = dict(update)
            if "impl" in update:
                impls[actor] = str(update.pop("impl"))
            values[actor] = {**values.get(actor, {}), **update}
    for actor in {**values, **impls}:
        if actor not in actors:
            raise ExperimentError(f"experiment {exp.name} sets actor {actor!r}, which the config does not have")
    for actor, update in values.items():
        spec_update: dict[str, Any] = {"config": {**actors[actor].config, **update}}
        if actor in impls:
            spec_update["impl"] = impls[actor]
        actors[actor] = actors[actor].model_copy(update=spec_update)
    for actor, impl in impls.items():
        if actor not in values:
            actors[actor] = actors[actor].model_copy(update={"impl": impl})
    # the experiment decides when it is finished (Experiment.finished), not the stages' protocols
    if exp.all_stages:  # e.g. learn, then grasp: the stages and their gates as the config has them
        stages = [s.model_copy(update={"done_when": []}) for s in base.stages]
    else:
        stages = [base.stages[0].model_copy(update={"advance": [], "done_when": []})]
    if exp.reporter not in stages[-1].actors:
        raise ExperimentError(f"experiment {exp.name} is reported by {exp.reporter!r}, which the config's "
                              f"{'last' if exp.all_stages else 'first'} stage does not run "
                              f"({', '.join(stages[-1].actors)})")
    run = base.run.model_copy(update={
        "duration_s": 0.0, "stop_at_stage": None, "stop_on": [], "out_dir": out,
        "recorder": {**base.run.recorder, "eye_every": 6, "eye_jpeg_quality": 80},
        **({"port": port} if port is not None else {}),
    })
    return base.model_copy(update={"actors": actors, "stages": stages, "run": run})


def run_experiment(name: str, *, seed: int = 0, samples: int = 2000, trials: int | None = None,
                   out: Path = Path("results"), port: int | None = None, config: Path | None = None,
                   timeout_s: float | None = None, progress_every_s: float | None = None,
                   on_event: Callable[[str, str], None] = lambda level, text: None) -> Result:
    """Run experiment ``name`` and write its files; raises :class:`UnknownExperiment` or :class:`ExperimentError`."""
    from schemas.learning import ExperimentReport, report_key
    from schemas.wire import WireError, decode
    from supervisor.supervisor import Options, Supervisor

    exp = lookup(name)
    out = Path(out)
    config = Path(exp.config) if config is None else config
    if exp.variants(trials_of(exp, trials), seed):
        return _run_variants(exp, seed=seed, samples=samples, trials=trials, out=out, port=port, config=config,
                             timeout_s=timeout_s, progress_every_s=progress_every_s, on_event=on_event)
    n_trials = trials_of(exp, trials)
    cfg = experiment_config(load_config(config), exp, seed=seed, samples=samples, trials=trials, out=out,
                            port=port)
    # A generous ceiling (the 2-core VM runs ~10-15 lockstep ticks/s): a stuck run ends with an error.
    limit = timeout_s if timeout_s is not None else 300.0 + 0.5 * samples + exp.seconds_per_trial * n_trials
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


def _run_variants(exp: Experiment, *, seed: int, samples: int, trials: int | None, out: Path, port: int | None,
                  config: Path, timeout_s: float | None, progress_every_s: float | None,
                  on_event: Callable[[str, str], None]) -> Result:
    """One supervised run per :meth:`Experiment.variants` entry, each ending on its first message on
    :attr:`Experiment.result_key`; :meth:`Experiment.combine` makes the report of them. The runs' recordings are
    merged into ``OUT/NAME-runs.rrd`` (``rerun rrd merge``), the report's ``recording``."""
    from schemas.wire import WireError, decode
    from supervisor.supervisor import Options, Supervisor

    base = load_config(config)
    n_trials = trials_of(exp, trials)
    results: dict[str, Any] = {}
    run_ids: list[str] = []
    recordings: list[Path] = []
    for label, overrides in exp.variants(n_trials, seed):
        cfg = experiment_config(base, exp, seed=seed, samples=samples, trials=trials, out=out, port=port,
                                extra=overrides)
        limit = timeout_s if timeout_s is not None else exp.variant_timeout_s
        sup = Supervisor(cfg, Options(duration_s=limit, progress_every_s=progress_every_s), on_event)
        got: dict[str, Any] = {}

        def on_result(key: str, payload: bytes, sup: Supervisor = sup, got: dict[str, Any] = got,
                      linger: float = cfg.run.linger_s) -> None:
            try:
                msg = decode(key, payload)
            except WireError as e:
                got.setdefault("error", f"bad {key}: {e.reason}")
                sup.stop_requested.set()
                return
            if "result" not in got:
                got["result"] = msg
                sup.stop_at = time.monotonic() + linger

        sup.install_signal_handlers()
        try:
            sup.start()
            assert sup.bus is not None
            sup.bus.subscribe(exp.result_key, on_result)
            on_event("info", f"experiment {exp.name} [{label}]: run {sup.run_id}, seed {seed}")
            sup.run()
        finally:
            sup.shutdown()
        if "error" in got or "result" not in got:
            raise ExperimentError(f"experiment {exp.name} [{label}]: {got.get('error', 'no result')} within "
                                  f"{limit:.0f} s; actor logs in {sup.run_dir / 'logs'}")
        results[label] = got["result"]
        run_ids.append(sup.run_id)
        recordings.append(out / f"{sup.run_id}.rrd")
    report = exp.combine(results)
    merged = merge_recordings(recordings, out / f"{exp.name}-runs.rrd")
    run = RunInfo(experiment=exp.name, seed=seed, run_id=",".join(run_ids), recording=str(merged))
    return Result(exp, report, run, write_outputs(exp, report, out, run))


def merge_recordings(paths: list[Path], target: Path) -> Path:
    """``rerun rrd merge`` of ``paths`` into ``target`` (one file to open in the viewer); the parts are removed."""
    import shutil
    import subprocess
    import sys

    existing = [p for p in paths if p.is_file()]
    if not existing:
        raise ExperimentError(f"no recording among {', '.join(map(str, paths))}")
    rerun = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    with open(target, "wb") as f:
        done = subprocess.run([rerun, "rrd", "merge", *map(str, existing)], stdout=f, stderr=subprocess.PIPE,
                              check=False)
    if done.returncode != 0:
        raise ExperimentError(f"rerun rrd merge failed: {done.stderr.decode(errors='replace').strip()[-300:]}")
    for p in existing:
        p.unlink()
    return target
