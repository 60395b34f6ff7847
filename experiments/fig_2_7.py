"""``fig-2.7``: the minimum-order SMM on held-out samples (thesis figure 2.7).

Reported by the learner at its sample budget: ``n = g(I, r)`` (eq. 2.4; ``n`` the shoulder joints arm_1, arm_2,
``I`` the hand direction (az, el) in the head frame, ``r`` the redundant joints arm_3, arm_4) scored on whole
held-out blocks of ticks never trained on: true and predicted angles [rad] per held-out sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from experiments.base import Experiment, Report, Series, pct, register


class Fig27Report(Report):
    samples: int  #: training samples
    held_out: int
    joints: list[str]  #: the non-redundant joints n
    true_rad: dict[str, list[float]]  #: per joint, per held-out sample [rad]
    predicted_rad: dict[str, list[float]]  #: the same, predicted by the SMM [rad]
    fraction_within_0_05_rad: dict[str, float]  #: per joint, of |predicted - true| < 0.05 rad
    kernels: int  #: LWR kernels of the model


@dataclass(frozen=True)
class Thesis:
    """Figure 2.7: "almost 90% of the samples have an error below 0.05 rad", over 2000 data points."""

    samples: int = 2000
    error_threshold_rad: float = 0.05
    fraction_within: float = 0.9


THESIS = Thesis()


@register
class Fig27(Experiment[Fig27Report]):
    name = "fig-2.7"
    description = "minimum-order SMM on held-out samples: true vs predicted shoulder joints (fig. 2.7)"
    reporter = "learner"
    report = Fig27Report
    thesis = THESIS
    figsize = (10.0, 8.0)

    def plot(self, fig: Any, report: Fig27Report) -> None:
        thr, level = THESIS.error_threshold_rad, THESIS.fraction_within
        top, bottom = fig.subfigures(2, 1)
        top_axes = np.atleast_1d(top.subplots(1, max(1, len(report.joints))))
        errors = {}
        for ax, joint in zip(top_axes, report.joints, strict=False):
            t, p = np.asarray(report.true_rad[joint]), np.asarray(report.predicted_rad[joint])
            ax.plot(np.arange(t.size), t, ".", ms=3, label="true", color="tab:blue")
            ax.plot(np.arange(p.size), p, ".", ms=3, label="predicted", color="tab:orange")
            n = min(t.size, p.size)
            errors[joint] = np.abs(p[:n] - t[:n])
            ax.set(xlabel="held-out sample", ylabel=f"{joint} [rad]", title=joint)
            ax.legend(loc="best", fontsize="small")
        top.suptitle(f"True and predicted non-redundant joints ({report.held_out} held out)")
        hist_ax, cdf_ax = bottom.subplots(1, 2)
        top_err = max([float(e.max()) for e in errors.values() if e.size] + [2 * thr])
        bins = np.linspace(0.0, top_err, 31)
        for joint, err in errors.items():
            if not err.size:
                continue
            hist_ax.hist(err, bins=bins, alpha=0.5, label=joint)
            xs = np.sort(err)
            ys = np.arange(1, xs.size + 1) / xs.size
            label = f"{joint} ({pct(report.fraction_within_0_05_rad.get(joint))} < {thr} rad)"
            cdf_ax.step(np.concatenate([[0.0], xs]), np.concatenate([[0.0], ys]), where="post", label=label)
        hist_ax.axvline(thr, color="k", ls=":", lw=1)
        hist_ax.set(xlabel="|error| [rad]", ylabel="samples", title="Absolute error histogram")
        hist_ax.legend(fontsize="small")
        cdf_ax.axvline(thr, color="k", ls=":", lw=1, label=f"{thr} rad")
        cdf_ax.axhline(level, color="tab:red", ls="--", lw=1, label=f"thesis ~{level:g}")
        cdf_ax.set(ylim=(0.0, 1.02), xlabel="|error| [rad]", ylabel="cumulative fraction",
                   title="Cumulative distribution")
        cdf_ax.legend(fontsize="small", loc="lower right")

    def summary(self, report: Fig27Report) -> list[str]:
        lines = [f"SMM quality: fraction with |error| < {THESIS.error_threshold_rad} rad"
                 f" (samples {report.samples}, held out {report.held_out})"]
        lines += [f"  {j}: {pct(report.fraction_within_0_05_rad.get(j))} vs thesis"
                  f" ~{THESIS.fraction_within * 100:.0f}% ({THESIS.samples} samples)" for j in report.joints[:5]]
        return lines

    def series(self, report: Fig27Report) -> Series:
        values = {}
        for j in report.joints:
            values[f"{j}/true"], values[f"{j}/predicted"] = report.true_rad[j], report.predicted_rad[j]
        n = max((len(v) for v in values.values()), default=0)
        return Series("held_out_sample", list(range(n)), values)
