"""``fig-2.8``: redundancy optimisation with the learned SMM (thesis figure 2.8, eq. 2.5).

Reported by the reacher after ``--trials`` optimisations (default 3): from a start posture far from the
comfortable one, the redundant joints descend the comfort cost ``||theta - mu||^2`` along ``n = g(I*, r)``; the
arm then moves to the result and the eyes measure the angle between the hand's direction and ``I*`` [rad]. The
top-level curves are those of the trial with the median cost reduction; the medians are over all trials.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from experiments.base import Experiment, Report, Series, fmt, register


class OptimisationTrial(Report):
    cost: list[float]  #: per iteration
    joints_rad: list[list[float]]  #: per iteration, per joint [rad]
    final_image_error_rad: float | None  #: None when the eyes did not see the hand at the end
    cost_reduction: float  #: 1 - final cost / first cost
    joint_travel_rad: dict[str, float]  #: |end - start| per joint, measured [rad]


class Fig28Report(Report):
    criterion: str  #: the redundancy criterion (comfort)
    joint_names: list[str]
    cost: list[float]  #: the median trial's cost per iteration
    joints_rad: list[list[float]]  #: the median trial's joints per iteration [rad]
    joint_travel_rad: dict[str, float]  #: the median trial's travel per joint [rad]
    cost_reduction: float  #: median over the trials
    final_image_error_rad: float | None  #: median over the trials with the hand seen [rad]
    trials: list[OptimisationTrial]


@dataclass(frozen=True)
class Thesis:
    """Figure 2.8: "one joint moved 0.5 rad and the final error in the image corresponds to 0.03 rad"."""

    max_joint_travel_rad: float = 0.5
    final_image_error_rad: float = 0.03


THESIS = Thesis()


@register
class Fig28(Experiment[Fig28Report]):
    name = "fig-2.8"
    description = "redundancy optimisation along the learned SMM (fig. 2.8, eq. 2.5)"
    reporter = "reacher"
    report = Fig28Report
    thesis = THESIS
    figsize = (11.0, 4.5)
    default_trials = 3

    def overrides(self, trials: int) -> dict[str, dict[str, Any]]:
        return {"reacher": {"optimise_trials": trials}}

    def plot(self, fig: Any, report: Fig28Report) -> None:
        from matplotlib.ticker import MaxNLocator

        cost_ax, joint_ax = fig.subplots(1, 2)
        for ax in (cost_ax, joint_ax):
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        cost_ax.plot(np.arange(len(report.cost)), report.cost, "o-", ms=3)
        cost_ax.set(xlabel="iteration", ylabel="cost",
                    title=f"Convergence (cost reduction {report.cost_reduction:.3g})")
        q = np.asarray(report.joints_rad, dtype=float).reshape(len(report.joints_rad), -1)
        for i in range(q.shape[1]):
            name = report.joint_names[i] if i < len(report.joint_names) else f"joint {i + 1}"
            travel = report.joint_travel_rad.get(name)
            joint_ax.plot(np.arange(q.shape[0]), q[:, i], "o-", ms=3,
                          label=name + (f" (moved {travel:.2g} rad)" if travel is not None else ""))
        joint_ax.set(xlabel="iteration", ylabel="joint angle [rad]",
                     title=f"Joints (final image error {fmt(report.final_image_error_rad)} rad)")
        joint_ax.legend(fontsize="small")
        fig.suptitle(f"Redundancy optimisation (thesis figure 2.8: one joint moved {THESIS.max_joint_travel_rad:g}"
                     f" rad, final image error {THESIS.final_image_error_rad:g} rad)", fontsize="medium")

    def summary(self, report: Fig28Report) -> list[str]:
        travel = report.joint_travel_rad
        lines = [f"Redundancy optimisation: {len(report.cost)} iterations,"
                 f" cost reduction {fmt(report.cost_reduction)}"]
        joint = max(travel, key=lambda j: abs(travel[j])) if travel else None
        moved = f"{joint} {travel[joint]:.3g} rad" if joint is not None else "n/a"
        lines.append(f"  largest joint travel: {moved} vs thesis {THESIS.max_joint_travel_rad:g} rad")
        lines.append(f"  final image error: {fmt(report.final_image_error_rad)} rad"
                     f" vs thesis {THESIS.final_image_error_rad:g} rad")
        return lines

    def series(self, report: Fig28Report) -> Series:
        values = {"cost": report.cost}
        for i, j in enumerate(report.joint_names):
            values[f"joints/{j}"] = [row[i] for row in report.joints_rad if i < len(row)]
        return Series("iteration", list(range(len(report.cost))), values)
