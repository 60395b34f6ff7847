"""``learning-curve``: the minimum-order SMM's accuracy against the number of training samples.

Reported by the learner at its sample budget: the training samples replayed in their order into a fresh model,
every ``metric_every`` samples scored on the final held-out set; ``online`` is the learner's own curve, scored on
the held-out samples seen so far (it flatters the first samples).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from experiments.base import Experiment, Report, Series, pct, register


class OnlineCurve(Report):
    samples: list[int]
    fraction_within_0_05_rad: dict[str, list[float]]
    median_error_rad: dict[str, list[float]]


class LearningCurveReport(Report):
    samples: list[int]  #: training sample counts
    held_out: int
    fraction_within_0_05_rad: dict[str, list[float]]  #: per joint, per sample count
    median_error_rad: dict[str, list[float]]  #: per joint, per sample count [rad] (NaN without held-out data)
    online: OnlineCurve


@dataclass(frozen=True)
class Thesis:
    """The thesis learns the SMM from 2000 samples (figure 2.7, ~90 % within 0.05 rad); we aim for 500."""

    samples: int = 2000
    our_aim_samples: int = 500
    error_threshold_rad: float = 0.05
    fraction_within: float = 0.9


THESIS = Thesis()


@register
class LearningCurve(Experiment[LearningCurveReport]):
    name = "learning-curve"
    description = "minimum-order SMM accuracy against training samples (thesis: 2000, our aim: 500)"
    reporter = "learner"
    report = LearningCurveReport
    thesis = THESIS
    figsize = (11.0, 4.5)

    def plot(self, fig: Any, report: LearningCurveReport) -> None:
        thr = THESIS.error_threshold_rad
        samples = np.asarray(report.samples, dtype=float)
        panels = [(report.fraction_within_0_05_rad, f"fraction with |error| < {thr} rad", True),
                  (report.median_error_rad, "median |error| [rad]", False)]
        logx = samples.size > 0 and samples.min() > 0 and samples.max() / samples.min() >= 10
        for ax, (data, ylabel, is_fraction) in zip(np.atleast_1d(fig.subplots(1, 2)), panels, strict=True):
            for joint, values in data.items():
                n = min(len(values), samples.size)
                ax.plot(samples[:n], np.asarray(values[:n], dtype=float), "o-", ms=4, label=joint)
            if is_fraction:
                ax.axhline(THESIS.fraction_within, color="tab:red", ls="--", lw=1,
                           label=f"{THESIS.fraction_within:g} (thesis)")
                ax.set_ylim(0.0, 1.02)
            else:
                ax.axhline(thr, color="k", ls=":", lw=1, label=f"{thr} rad")
            ax.axvline(THESIS.samples, color="tab:grey", ls="-.", lw=1, label=f"{THESIS.samples} samples (thesis)")
            ax.axvline(THESIS.our_aim_samples, color="tab:green", ls="-.", lw=1,
                       label=f"{THESIS.our_aim_samples} samples (our aim)")
            if logx:
                ax.set_xscale("log")
            ax.set(xlabel="training samples", ylabel=ylabel)
            ax.legend(fontsize="small")
        fig.suptitle("SMM learning curve", fontsize="medium")

    def summary(self, report: LearningCurveReport) -> list[str]:
        level = THESIS.fraction_within
        lines = [f"Learning curve: samples needed for {level * 100:.0f}% within {THESIS.error_threshold_rad} rad"
                 f" (thesis {THESIS.samples}, our aim {THESIS.our_aim_samples})"]
        for joint, values in list(report.fraction_within_0_05_rad.items())[:5]:
            n = min(len(values), len(report.samples))
            reached = [s for s, y in zip(report.samples[:n], values[:n], strict=True) if y >= level]
            last = f"{pct(values[n - 1])} at {report.samples[n - 1]}" if n else "no data"
            lines.append(f"  {joint}: {f'{min(reached)} samples' if reached else 'not reached'} ({last})")
        return lines

    def series(self, report: LearningCurveReport) -> Series:
        return Series("samples", report.samples,
                      {f"fraction_within_0_05_rad/{j}": v for j, v in report.fraction_within_0_05_rad.items()})
