"""``reach``: open-loop reaches with the learned arm-head map (thesis section 3.1.3).

Reported by the evaluator after every trial (the run waits for ``--trials``, default 100): a target is a place
the hand has been; the arm moves there in one open-loop command from the gaze that fixated it while the eyes
hold that gaze. The evaluator, the only actor that reads ground truth, measures hand-target distances [m].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from experiments.base import Experiment, Report, Series, pct, register


class ReachTrialResult(Report):
    trial: int
    distance_m: float  #: hand to target, world frame [m]
    in_view: bool  #: the hand in both eyes' images at the end
    in_fovea: bool
    image_error_rad: float | None  #: angle of the hand from the held gaze [rad]; None when not seen
    target_m: list[float]  #: hand position at the target tick, world frame [m], (3,)
    reached_m: list[float]  #: hand position at the end of the reach [m], (3,)


class ReachReport(Report):
    trials: int
    distance_m: list[float]  #: per trial [m]
    in_view_fraction: float
    in_fovea_fraction: float
    within_m: float  #: the evaluator's distance threshold [m]
    within_fraction: float  #: of trials within ``within_m``
    image_error_rad: list[float | None]  #: per trial [rad]
    per_trial: list[ReachTrialResult]


@dataclass(frozen=True)
class Thesis:
    """The thesis gives no reaching distance; 8 cm is our aim for a static head-arm map reach."""

    aim_distance_m: float = 0.08


THESIS = Thesis()


@register
class Reach(Experiment[ReachReport]):
    name = "reach"
    description = "open-loop reaches with the arm-head map: hand-target distance (section 3.1.3)"
    reporter = "evaluator"
    report = ReachReport
    thesis = THESIS
    default_trials = 100

    def overrides(self, trials: int) -> dict[str, dict[str, Any]]:
        return {"reacher": {"trials": trials}}

    def finished(self, report: ReachReport, trials: int) -> bool:
        return report.trials >= trials

    def plot(self, fig: Any, report: ReachReport) -> None:
        ax = fig.add_subplot(1, 1, 1)
        aim = THESIS.aim_distance_m
        dist = np.asarray(report.distance_m, dtype=float)
        ax.hist(dist * 100.0, bins=min(30, max(5, dist.size // 2)), color="tab:blue", alpha=0.8)
        ax.axvline(aim * 100.0, color="tab:red", ls="--", lw=1.5,
                   label=f"{aim * 100:g} cm ({pct(float(np.mean(dist <= aim)) if dist.size else None)} within)")
        ax.set(xlabel="hand-target distance [cm]", ylabel="trials",
               title=f"Reach ({report.trials} trials, in view {pct(report.in_view_fraction)},"
                     f" in fovea {pct(report.in_fovea_fraction)})")
        ax.legend()

    def summary(self, report: ReachReport) -> list[str]:
        aim = THESIS.aim_distance_m
        dist = np.asarray(report.distance_m, dtype=float)
        lines = [f"Reach: {report.trials} trials, in view {pct(report.in_view_fraction)},"
                 f" in fovea {pct(report.in_fovea_fraction)}"]
        if dist.size:
            lines.append(f"  distance median {np.median(dist) * 100:.1f} cm, {pct(float(np.mean(dist <= aim)))}"
                         f" within {aim * 100:g} cm (our aim; the thesis gives no number)")
        return lines

    def series(self, report: ReachReport) -> Series:
        return Series("trial", list(range(len(report.distance_m))), {"distance_m": report.distance_m})
