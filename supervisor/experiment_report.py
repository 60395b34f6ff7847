"""Output writer of ``baltazar experiment NAME``: the report as JSON, PNG plots and terminal lines.

The CLI command and the actors produce a *report* (a plain dict, one format per experiment, below);
:func:`write_outputs` writes ``out_dir/NAME.json`` (the report, pretty printed with sorted keys, floats
as they are) and ``out_dir/NAME.png`` (matplotlib, Agg backend: headless) laid out like the thesis
figure it reproduces, and :func:`summary_lines` gives a few human lines, ours against the thesis
(:data:`THESIS`), for the terminal.

Report formats (keys of the dict) by experiment:

* ``table-2.1`` (full-arm SMM learning error, thesis Table 2.1): ``samples``, ``train``, ``test`` (int),
  ``joints`` (``["arm_1", ..., "arm_4"]``), ``mse_deg2`` ({joint: float}). Plot: grouped bars ours vs
  thesis, log y.
* ``fig-2.7`` (SMM quality, thesis figure 2.7): ``samples``, ``held_out`` (int), ``joints``
  (``["arm_1", "arm_2"]``), ``true_rad`` and ``predicted_rad`` ({joint: [float per held-out sample]}),
  ``fraction_within_0_05_rad`` ({joint: float}). Plot: top row, per joint, true and predicted angle
  against the held-out sample index; bottom, the histogram of |error| for every joint and its cumulative
  distribution with a line at 0.05 rad and the thesis' ~0.9 level.
* ``fig-2.8`` (redundancy optimisation, thesis figure 2.8): ``joint_names`` (list), ``cost`` (float per
  iteration), ``joints_rad`` ([float per joint] per iteration), ``cost_reduction`` (float),
  ``joint_travel_rad`` ({joint: float}), ``final_image_error_rad`` (float). Plot: cost vs iteration
  (left), every joint vs iteration (right).
* ``learning-curve``: ``samples`` ([int]), ``fraction_within_0_05_rad`` and ``median_error_rad``
  ({joint: [float per sample count]}). Plot: fraction within 0.05 rad vs samples per joint, the 0.9
  level, the thesis' 2000 samples and our aim of 500 (and the median error, when given).
* ``reach``: ``trials`` (int), ``in_view_fraction``, ``in_fovea_fraction`` (float), ``distance_m``
  ([float per trial]). Plot: histogram of the hand-target distances with the 8 cm line.

A missing key never crashes the writer: the panel that needs it is left out (its axes say what is
missing). An unknown NAME raises :class:`ValueError`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

#: The thesis' reference numbers (Lopes 2006, chapter 2), by experiment. The thesis' joints
#: theta_1..theta_4 are our arm_1..arm_4.
THESIS: dict[str, dict[str, Any]] = {
    "table-2.1": {
        # Table 2.1: mean squared error (deg^2) per joint of the full-arm SMM.
        "mse_deg2": {"arm_1": 3.6e-2, "arm_2": 3.6e-2, "arm_3": 3.6, "arm_4": 3.6},
    },
    "fig-2.7": {
        # Figure 2.7: "almost 90% of the samples have an error below 0.05 rad", over 2000 data points.
        "samples": 2000,
        "error_threshold_rad": 0.05,
        "fraction_within_0_05_rad": 0.9,
    },
    "fig-2.8": {
        # Figure 2.8: "one joint moved 0.5 rad and the final error in the image corresponds to 0.03 rad".
        "max_joint_travel_rad": 0.5,
        "final_image_error_rad": 0.03,
    },
    "learning-curve": {
        # The thesis learns the SMM from 2000 samples (figure 2.7); we aim for the same quality from 500.
        "samples": 2000,
        "our_aim_samples": 500,
        "error_threshold_rad": 0.05,
        "fraction_within_0_05_rad": 0.9,
    },
    "reach": {
        # The thesis gives no reaching distance; 8 cm is our aim for a static head-arm map reach.
        "aim_distance_m": 0.08,
    },
}

EXPERIMENTS: tuple[str, ...] = tuple(THESIS)


def _check_name(name: str) -> None:
    if name not in THESIS:
        raise ValueError(f"unknown experiment {name!r}; known: {', '.join(EXPERIMENTS)}")


# ---------------------------------------------------------------------------------------------------------
# JSON


def _json_default(obj: Any) -> Any:
    """numpy scalars and arrays (and paths) as plain JSON values."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def report_json(report: dict) -> str:
    """The report as pretty JSON with sorted keys (floats written as they are, at full precision)."""
    return json.dumps(report, indent=2, sort_keys=True, default=_json_default) + "\n"


# ---------------------------------------------------------------------------------------------------------
# small helpers


def _floats(values: Any) -> np.ndarray:
    """A 1-D float array from a list (None -> nan); empty when the value is not a sequence."""
    if values is None:
        return np.zeros(0)
    try:
        arr = np.asarray([np.nan if v is None else v for v in values], dtype=float)
    except (TypeError, ValueError):
        return np.zeros(0)
    return arr.ravel()


def _num(value: Any) -> float | None:
    """A finite float, or None."""
    try:
        out = float(value)
    except (TypeError, ValueError):
        return None
    return out if math.isfinite(out) else None


def _fmt(value: Any, spec: str = ".3g") -> str:
    num = _num(value)
    return "n/a" if num is None else format(num, spec)


def _pct(value: Any) -> str:
    num = _num(value)
    return "n/a" if num is None else f"{100 * num:.1f}%"


def _missing(ax, what: str) -> None:
    """Leave a panel out: no axes, just a note saying what the report lacks."""
    ax.set_axis_off()
    ax.text(0.5, 0.5, f"no data: {what}", ha="center", va="center", transform=ax.transAxes, color="grey")


def _joints(report: dict, *keys: str) -> list[str]:
    """The report's joint list, else the keys of the first per-joint dict found."""
    joints = report.get("joints")
    if isinstance(joints, list | tuple) and joints:
        return [str(j) for j in joints]
    for key in keys:
        value = report.get(key)
        if isinstance(value, dict) and value:
            return [str(j) for j in value]
    return []


def _per_joint(report: dict, key: str) -> dict:
    value = report.get(key)
    return value if isinstance(value, dict) else {}


# ---------------------------------------------------------------------------------------------------------
# plots


def _plot_table_2_1(fig, report: dict) -> None:
    ax = fig.add_subplot(1, 1, 1)
    thesis = THESIS["table-2.1"]["mse_deg2"]
    ours = _per_joint(report, "mse_deg2")
    joints = _joints(report, "mse_deg2") or list(thesis)
    x = np.arange(len(joints))
    width = 0.38
    ours_v = [_num(ours.get(j)) for j in joints]
    thesis_v = [_num(thesis.get(j)) for j in joints]
    ax.bar(x - width / 2, [np.nan if v is None else v for v in ours_v], width, label="ours", color="tab:blue")
    ax.bar(x + width / 2, [np.nan if v is None else v for v in thesis_v], width, label="thesis (Table 2.1)",
           color="tab:grey")
    positive = [v for v in ours_v + thesis_v if v is not None and v > 0]
    if positive:
        ax.set_yscale("log")
    ax.set_xticks(x, joints)
    ax.set_ylabel("mean squared error [deg$^2$]")
    counts = ", ".join(f"{k} {report[k]}" for k in ("samples", "train", "test") if k in report)
    ax.set_title("Full-arm SMM learning error" + (f" ({counts})" if counts else ""))
    ax.legend()
    if not ours:
        ax.text(0.5, 0.95, "no data: mse_deg2", ha="center", va="top", transform=ax.transAxes, color="grey")


def _plot_fig_2_7(fig, report: dict) -> None:
    thr = THESIS["fig-2.7"]["error_threshold_rad"]
    level = THESIS["fig-2.7"]["fraction_within_0_05_rad"]
    true = _per_joint(report, "true_rad")
    pred = _per_joint(report, "predicted_rad")
    joints = _joints(report, "true_rad", "predicted_rad", "fraction_within_0_05_rad")
    top, bottom = fig.subfigures(2, 1)
    top_axes = np.atleast_1d(top.subplots(1, max(1, len(joints))))
    errors: dict[str, np.ndarray] = {}
    for ax, joint in zip(top_axes, joints or ["joint"], strict=False):
        t, p = _floats(true.get(joint)), _floats(pred.get(joint))
        if t.size == 0 and p.size == 0:
            _missing(ax, f"true_rad/predicted_rad {joint}")
            continue
        if t.size:
            ax.plot(np.arange(t.size), t, ".", ms=3, label="true", color="tab:blue")
        if p.size:
            ax.plot(np.arange(p.size), p, ".", ms=3, label="predicted", color="tab:orange")
        n = min(t.size, p.size)
        if n:
            err = np.abs(p[:n] - t[:n])
            errors[joint] = err[np.isfinite(err)]
        ax.set_xlabel("held-out sample")
        ax.set_ylabel(f"{joint} [rad]")
        ax.set_title(joint)
        ax.legend(loc="best", fontsize="small")
    held = report.get("held_out")
    held_text = f" ({held} held out)" if held is not None else ""
    top.suptitle("True and predicted non-redundant joints" + held_text)

    hist_ax, cdf_ax = bottom.subplots(1, 2)
    if not any(e.size for e in errors.values()):
        _missing(hist_ax, "|error| (true_rad and predicted_rad)")
        _missing(cdf_ax, "|error| (true_rad and predicted_rad)")
        return
    top_err = max(float(e.max()) for e in errors.values() if e.size)
    bins = np.linspace(0.0, max(top_err, 2 * thr), 31)
    fractions = _per_joint(report, "fraction_within_0_05_rad")
    for joint, err in errors.items():
        if not err.size:
            continue
        hist_ax.hist(err, bins=bins, alpha=0.5, label=joint)
        xs = np.sort(err)
        ys = np.arange(1, xs.size + 1) / xs.size
        frac = fractions.get(joint)
        label = joint + (f" ({_pct(frac)} < {thr} rad)" if _num(frac) is not None else "")
        cdf_ax.step(np.concatenate([[0.0], xs]), np.concatenate([[0.0], ys]), where="post", label=label)
    hist_ax.axvline(thr, color="k", ls=":", lw=1)
    hist_ax.set_xlabel("|error| [rad]")
    hist_ax.set_ylabel("samples")
    hist_ax.set_title("Absolute error histogram")
    hist_ax.legend(fontsize="small")
    cdf_ax.axvline(thr, color="k", ls=":", lw=1, label=f"{thr} rad")
    cdf_ax.axhline(level, color="tab:red", ls="--", lw=1, label=f"thesis ~{level:g}")
    cdf_ax.set_ylim(0.0, 1.02)
    cdf_ax.set_xlabel("|error| [rad]")
    cdf_ax.set_ylabel("cumulative fraction")
    cdf_ax.set_title("Cumulative distribution")
    cdf_ax.legend(fontsize="small", loc="lower right")


def _plot_fig_2_8(fig, report: dict) -> None:
    from matplotlib.ticker import MaxNLocator

    cost_ax, joint_ax = fig.subplots(1, 2)
    for ax in (cost_ax, joint_ax):
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    cost = _floats(report.get("cost"))
    if cost.size:
        cost_ax.plot(np.arange(cost.size), cost, "o-", ms=3)
        cost_ax.set_xlabel("iteration")
        cost_ax.set_ylabel("cost")
        red = _num(report.get("cost_reduction"))
        cost_ax.set_title("Convergence" + (f" (cost reduction {red:.3g})" if red is not None else ""))
    else:
        _missing(cost_ax, "cost")
    try:
        q = np.asarray(report.get("joints_rad") or [], dtype=float)
    except (TypeError, ValueError):
        q = np.zeros((0, 0))
    if q.ndim == 1 and q.size:
        q = q[:, None]
    if q.ndim == 2 and q.size:
        names = [str(n) for n in report.get("joint_names") or []]
        travel = _per_joint(report, "joint_travel_rad")
        for i in range(q.shape[1]):
            name = names[i] if i < len(names) else f"joint {i + 1}"
            t = _num(travel.get(name))
            joint_ax.plot(np.arange(q.shape[0]), q[:, i], "o-", ms=3,
                          label=name + (f" (moved {t:.2g} rad)" if t is not None else ""))
        joint_ax.set_xlabel("iteration")
        joint_ax.set_ylabel("joint angle [rad]")
        err = _num(report.get("final_image_error_rad"))
        joint_ax.set_title("Joints" + (f" (final image error {err:.3g} rad)" if err is not None else ""))
        joint_ax.legend(fontsize="small")
    else:
        _missing(joint_ax, "joints_rad")
    ref = THESIS["fig-2.8"]
    travel, err = ref["max_joint_travel_rad"], ref["final_image_error_rad"]
    fig.suptitle(f"Redundancy optimisation (thesis figure 2.8: one joint moved {travel:g} rad,"
                 f" final image error {err:g} rad)", fontsize="medium")


def _plot_learning_curve(fig, report: dict) -> None:
    ref = THESIS["learning-curve"]
    samples = _floats(report.get("samples"))
    fractions = _per_joint(report, "fraction_within_0_05_rad")
    medians = _per_joint(report, "median_error_rad")
    thr = ref["error_threshold_rad"]
    panels = [("fraction_within_0_05_rad", fractions, f"fraction with |error| < {thr} rad")]
    if medians:
        panels.append(("median_error_rad", medians, "median |error| [rad]"))
    axes = np.atleast_1d(fig.subplots(1, len(panels)))
    positive = samples.size > 0 and bool(np.all(samples > 0))
    logx = positive and samples.max() / samples.min() >= 10
    for ax, (key, data, ylabel) in zip(axes, panels, strict=True):
        if not samples.size or not data:
            _missing(ax, key if samples.size else "samples")
            continue
        for joint, values in data.items():
            ys = _floats(values)
            n = min(ys.size, samples.size)
            if n:
                ax.plot(samples[:n], ys[:n], "o-", ms=4, label=str(joint))
        if key == "fraction_within_0_05_rad":
            ax.axhline(ref["fraction_within_0_05_rad"], color="tab:red", ls="--", lw=1,
                       label=f"{ref['fraction_within_0_05_rad']:g} (thesis)")
            ax.set_ylim(0.0, 1.02)
        else:
            ax.axhline(thr, color="k", ls=":", lw=1, label=f"{thr} rad")
        ax.axvline(ref["samples"], color="tab:grey", ls="-.", lw=1,
                   label=f"{ref['samples']} samples (thesis)")
        ax.axvline(ref["our_aim_samples"], color="tab:green", ls="-.", lw=1,
                   label=f"{ref['our_aim_samples']} samples (our aim)")
        if logx:
            ax.set_xscale("log")
        ax.set_xlabel("training samples")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize="small")
    fig.suptitle("SMM learning curve", fontsize="medium")


def _plot_reach(fig, report: dict) -> None:
    ax = fig.add_subplot(1, 1, 1)
    aim = THESIS["reach"]["aim_distance_m"]
    dist = _floats(report.get("distance_m"))
    dist = dist[np.isfinite(dist)]
    if dist.size:
        ax.hist(dist * 100.0, bins=min(30, max(5, dist.size // 2)), color="tab:blue", alpha=0.8)
        ax.axvline(aim * 100.0, color="tab:red", ls="--", lw=1.5,
                   label=f"{aim * 100:g} cm ({_pct(np.mean(dist <= aim))} within)")
        ax.set_xlabel("hand-target distance [cm]")
        ax.set_ylabel("trials")
        ax.legend()
    else:
        _missing(ax, "distance_m")
    parts = [f"{report['trials']} trials" if "trials" in report else "",
             f"in view {_pct(report['in_view_fraction'])}" if "in_view_fraction" in report else "",
             f"in fovea {_pct(report['in_fovea_fraction'])}" if "in_fovea_fraction" in report else ""]
    parts = [p for p in parts if p]
    ax.set_title("Reach" + (f" ({', '.join(parts)})" if parts else ""))


_PLOTTERS: dict[str, tuple[Callable[[Any, dict], None], tuple[float, float]]] = {
    "table-2.1": (_plot_table_2_1, (7.0, 4.5)),
    "fig-2.7": (_plot_fig_2_7, (10.0, 8.0)),
    "fig-2.8": (_plot_fig_2_8, (11.0, 4.5)),
    "learning-curve": (_plot_learning_curve, (11.0, 4.5)),
    "reach": (_plot_reach, (7.0, 4.5)),
}


def write_outputs(name: str, report: dict, out_dir: Path) -> list[Path]:
    """Write ``out_dir/NAME.json`` and ``out_dir/NAME.png``; return the paths written."""
    _check_name(name)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    json_path = out_dir / f"{name}.json"
    json_path.write_text(report_json(report))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plotter, size = _PLOTTERS[name]
    fig = plt.figure(figsize=size, layout="constrained")
    try:
        plotter(fig, report)
        png_path = out_dir / f"{name}.png"
        fig.savefig(png_path, dpi=100)
    finally:
        plt.close(fig)
    return [json_path, png_path]


# ---------------------------------------------------------------------------------------------------------
# terminal lines


def _summary_table_2_1(report: dict) -> list[str]:
    thesis = THESIS["table-2.1"]["mse_deg2"]
    ours = _per_joint(report, "mse_deg2")
    joints = (_joints(report, "mse_deg2") or list(thesis))[:5]
    counts = ", ".join(f"{k} {report[k]}" for k in ("samples", "train", "test") if k in report)
    lines = ["Full-arm SMM MSE [deg^2], ours vs thesis Table 2.1" + (f" ({counts})" if counts else "")]
    for j in joints:
        lines.append(f"  {j}: {_fmt(ours.get(j))} vs thesis {_fmt(thesis.get(j), 'g')}")
    return lines


def _summary_fig_2_7(report: dict) -> list[str]:
    ref = THESIS["fig-2.7"]
    fractions = _per_joint(report, "fraction_within_0_05_rad")
    joints = _joints(report, "fraction_within_0_05_rad", "true_rad")[:5]
    counts = ", ".join(f"{k.replace('_', ' ')} {report[k]}" for k in ("samples", "held_out") if k in report)
    lines = [f"SMM quality: fraction with |error| < {ref['error_threshold_rad']} rad"
             + (f" ({counts})" if counts else "")]
    for j in joints:
        lines.append(f"  {j}: {_pct(fractions.get(j))} vs thesis"
                     f" ~{ref['fraction_within_0_05_rad'] * 100:.0f}% ({ref['samples']} samples)")
    return lines


def _summary_fig_2_8(report: dict) -> list[str]:
    ref = THESIS["fig-2.8"]
    travel = _per_joint(report, "joint_travel_rad")
    vals = {j: _num(v) for j, v in travel.items()}
    vals = {j: v for j, v in vals.items() if v is not None}
    cost = _floats(report.get("cost"))
    lines = [f"Redundancy optimisation: {cost.size} iterations,"
             f" cost reduction {_fmt(report.get('cost_reduction'))}"]
    if vals:
        joint = max(vals, key=lambda j: abs(vals[j]))
        lines.append(f"  largest joint travel: {joint} {vals[joint]:.3g} rad"
                     f" vs thesis {ref['max_joint_travel_rad']:g} rad")
    else:
        lines.append(f"  largest joint travel: n/a vs thesis {ref['max_joint_travel_rad']:g} rad")
    lines.append(f"  final image error: {_fmt(report.get('final_image_error_rad'))} rad"
                 f" vs thesis {ref['final_image_error_rad']:g} rad")
    return lines


def _summary_learning_curve(report: dict) -> list[str]:
    ref = THESIS["learning-curve"]
    level = ref["fraction_within_0_05_rad"]
    samples = _floats(report.get("samples"))
    fractions = _per_joint(report, "fraction_within_0_05_rad")
    lines = [f"Learning curve: samples needed for {level * 100:.0f}% within {ref['error_threshold_rad']} rad"
             f" (thesis {ref['samples']}, our aim {ref['our_aim_samples']})"]
    for joint, values in list(fractions.items())[:5]:
        ys = _floats(values)
        n = min(ys.size, samples.size)
        reached = [int(s) for s, y in zip(samples[:n], ys[:n], strict=True) if y >= level]
        last = f"{_pct(ys[n - 1])} at {int(samples[n - 1])}" if n else "no data"
        needed = f"{min(reached)} samples" if reached else "not reached"
        lines.append(f"  {joint}: {needed} ({last})")
    return lines


def _summary_reach(report: dict) -> list[str]:
    aim = THESIS["reach"]["aim_distance_m"]
    dist = _floats(report.get("distance_m"))
    dist = dist[np.isfinite(dist)]
    lines = [f"Reach: {report.get('trials', dist.size)} trials,"
             f" in view {_pct(report.get('in_view_fraction'))},"
             f" in fovea {_pct(report.get('in_fovea_fraction'))}"]
    if dist.size:
        lines.append(f"  distance median {np.median(dist) * 100:.1f} cm, {_pct(np.mean(dist <= aim))} within"
                     f" {aim * 100:g} cm (our aim; the thesis gives no number)")
    else:
        lines.append(f"  distance: n/a (aim {aim * 100:g} cm; the thesis gives no number)")
    return lines


_SUMMARIES: dict[str, Callable[[dict], list[str]]] = {
    "table-2.1": _summary_table_2_1,
    "fig-2.7": _summary_fig_2_7,
    "fig-2.8": _summary_fig_2_8,
    "learning-curve": _summary_learning_curve,
    "reach": _summary_reach,
}


def summary_lines(name: str, report: dict) -> list[str]:
    """1-6 human lines for the terminal: our numbers against the thesis'."""
    _check_name(name)
    return _SUMMARIES[name](report)[:6]


__all__ = ["EXPERIMENTS", "THESIS", "report_json", "summary_lines", "write_outputs"]
