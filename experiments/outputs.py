"""The files of ``baltazar experiment NAME``: ``NAME.json`` (the report and the run's keys, pretty, sorted keys,
floats at full precision), ``NAME.png`` (the experiment's plot, matplotlib Agg: headless) and ``NAME.rrd`` (the
plot as an image, the report as text, the summary lines and the experiment's curves)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from experiments.base import Experiment, Report, RunInfo


def _json_default(obj: Any) -> Any:
    """numpy scalars and arrays (and paths) as plain JSON values."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def report_data(report: Report, run: RunInfo | None = None) -> dict[str, Any]:
    """The report's keys as the actor published them (optional keys it left out stay out), plus the run's."""
    return {**report.model_dump(exclude_unset=True), **(run.model_dump() if run is not None else {})}


def report_json(data: dict[str, Any]) -> str:
    """Pretty JSON with sorted keys (floats written as they are, at full precision; NaN as ``NaN``)."""
    return json.dumps(data, indent=2, sort_keys=True, default=_json_default) + "\n"


def split_run(data: dict[str, Any]) -> tuple[dict[str, Any], RunInfo | None]:
    """A ``NAME.json``'s content as (the report's keys, the run's keys or None when there are none)."""
    keys = set(RunInfo.model_fields)
    report = {k: v for k, v in data.items() if k not in keys}
    run = {k: v for k, v in data.items() if k in keys}
    return report, RunInfo.model_validate(run) if run else None


def write_json(exp: Experiment, report: Report, out_dir: Path, run: RunInfo | None = None) -> Path:
    path = Path(out_dir) / f"{exp.name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(report_json(report_data(report, run)))
    return path


def write_png(exp: Experiment, report: Report, out_dir: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(out_dir) / f"{exp.name}.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = plt.figure(figsize=exp.figsize, layout="constrained")
    try:
        exp.plot(fig, report)
        fig.savefig(path, dpi=100)
    finally:
        plt.close(fig)
    return path


def write_rrd(exp: Experiment, report: Report, out_dir: Path, png: Path | None = None,
              run: RunInfo | None = None) -> Path:
    """``out_dir/NAME.rrd``: the plot as an image, the report's scalars as text, the summary, the curves."""
    import rerun as rr

    path = Path(out_dir) / f"{exp.name}.rrd"
    rec = rr.RecordingStream(f"baltazar-experiment-{exp.name.replace('.', '_')}")  # no dots in app ids
    rec.save(str(path))
    scalars = {k: v for k, v in report_data(report, run).items() if not isinstance(v, list)}
    rec.log("report", rr.TextDocument(json.dumps(scalars, indent=2, default=str), media_type="text/markdown"),
            static=True)
    if png is not None:
        rec.log("plot", rr.EncodedImage(path=png), static=True)
    for line in exp.summary(report):
        rec.log("summary", rr.TextLog(line), static=False)
    series = exp.series(report)
    if series is not None:
        for i, at in enumerate(series.index):
            rec.set_time(series.timeline, sequence=int(at))
            for entity, values in series.values.items():
                if i < len(values) and values[i] is not None:
                    rec.log(entity, rr.Scalars(float(values[i])))
    rec.flush()
    return path


def write_outputs(exp: Experiment, report: Report, out_dir: Path, run: RunInfo | None = None) -> list[Path]:
    """``NAME.json``, ``NAME.png`` and ``NAME.rrd`` in ``out_dir``; returns their paths."""
    json_path = write_json(exp, report, out_dir, run)
    png = write_png(exp, report, out_dir)
    return [json_path, png, write_rrd(exp, report, out_dir, png, run)]
