"""``hand-map``: the hand's visual-motor map (thesis section 2.2, figure 2.4): hand motors from hand images.

Reported by the learner (with ``body_maps``) at its sample budget, from the segmented hand images of the left
eye: PCA, then one MLP per hand motor; scored on held-out images by the RMSE per motor [rad], against
predicting the training mean.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from experiments.base import Experiment, Report, fmt, register


class HandMapReport(Report):
    samples: int  #: hand images gathered
    train: int
    test: int
    motors: list[str]  #: hand motor names
    rmse_rad: dict[str, float]  #: held-out RMSE per motor [rad]
    mean_predictor_rmse_rad: dict[str, float]  #: RMSE of predicting the training mean, per motor [rad]


@dataclass(frozen=True)
class Thesis:
    """Section 2.2: 15 PCA components; each network "converges to an error of 0.01" (normalised data); figure
    2.4's reconstructed and true finger angles are "almost undistinguishable" (no number in rad)."""

    pca_components: int = 15
    training_error_normalised: float = 0.01


THESIS = Thesis()


@register
class HandMap(Experiment[HandMapReport]):
    name = "hand-map"
    description = "hand visual-motor map (section 2.2, fig. 2.4): held-out RMSE per hand motor"
    reporter = "learner"
    report = HandMapReport
    thesis = THESIS

    def overrides(self, trials: int) -> dict[str, dict[str, Any]]:
        return {"learner": {"body_maps": True}}

    def plot(self, fig: Any, report: HandMapReport) -> None:
        ax = fig.add_subplot(1, 1, 1)
        x = np.arange(len(report.motors))
        ax.bar(x - 0.2, [report.rmse_rad[m] for m in report.motors], 0.4, label="ours (held out)")
        ax.bar(x + 0.2, [report.mean_predictor_rmse_rad[m] for m in report.motors], 0.4, color="tab:grey",
               label="predicting the mean")
        ax.set_xticks(x, report.motors)
        ax.set_ylabel("RMSE [rad]")
        ax.set_title(f"Hand map ({report.samples} images: {report.train} train, {report.test} test)")
        ax.legend()

    def summary(self, report: HandMapReport) -> list[str]:
        lines = [f"Hand map: held-out RMSE per motor [rad] ({report.test} of {report.samples} images held out;"
                 f" thesis: curves almost undistinguishable, fig. 2.4)"]
        lines += [f"  {m}: {fmt(report.rmse_rad[m])} vs {fmt(report.mean_predictor_rmse_rad[m])} for the mean"
                  for m in report.motors[:5]]
        return lines
