"""``table-2.1``: the full-arm SMM's learning error per joint (thesis Table 2.1).

Reported by the learner (with ``body_maps``) at its sample budget: joint angles from the elbow and hand markers
triangulated from both eyes, relative to the shoulder it finds; mean squared error per joint [deg^2] on held-out
samples. The free-elbow SMM's errors and, when enough hand images were seen, the hand map's figures
(:mod:`experiments.hand_map`) travel in the same report.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from experiments.base import Experiment, Report, fmt, register
from experiments.hand_map import HandMapReport


class Table21Report(Report):
    samples: int  #: arm samples gathered
    train: int
    test: int
    joints: list[str]  #: arm_1..arm_4, the thesis' theta_1..theta_4
    mse_deg2: dict[str, float]  #: held-out MSE per joint of the full-arm SMM [deg^2]
    free_elbow_mse_deg2: dict[str, float]  #: the same for the free-elbow SMM (the free joint: 0)
    shoulder_head_m: list[float]  #: the fitted shoulder centre, head frame [m], (3,)
    upper_arm_radius_m: float  #: the fitted radius of the elbow's sphere [m]
    hand_map: HandMapReport | None = None  #: when the hand map was fitted too


@dataclass(frozen=True)
class Thesis:
    """Table 2.1: mean squared error [deg^2] per joint of the full-arm SMM (3.6 is its training threshold)."""

    mse_deg2: dict[str, float] = field(default_factory=lambda: {"arm_1": 3.6e-2, "arm_2": 3.6e-2,
                                                                "arm_3": 3.6, "arm_4": 3.6})


THESIS = Thesis()


@register
class Table21(Experiment[Table21Report]):
    name = "table-2.1"
    description = "full-arm SMM learning error per joint [deg^2] (Table 2.1)"
    reporter = "learner"
    report = Table21Report
    thesis = THESIS

    def overrides(self, trials: int) -> dict[str, dict[str, Any]]:
        return {"learner": {"body_maps": True}}

    def plot(self, fig: Any, report: Table21Report) -> None:
        ax = fig.add_subplot(1, 1, 1)
        x = np.arange(len(report.joints))
        ax.bar(x - 0.19, [report.mse_deg2[j] for j in report.joints], 0.38, label="ours", color="tab:blue")
        ax.bar(x + 0.19, [THESIS.mse_deg2.get(j, np.nan) for j in report.joints], 0.38, label="thesis (Table 2.1)",
               color="tab:grey")
        if all(v > 0 for v in report.mse_deg2.values()):
            ax.set_yscale("log")
        ax.set_xticks(x, report.joints)
        ax.set_ylabel("mean squared error [deg$^2$]")
        ax.set_title(f"Full-arm SMM learning error (samples {report.samples}, train {report.train},"
                     f" test {report.test})")
        ax.legend()

    def summary(self, report: Table21Report) -> list[str]:
        lines = [f"Full-arm SMM MSE [deg^2], ours vs thesis Table 2.1 (samples {report.samples},"
                 f" train {report.train}, test {report.test})"]
        lines += [f"  {j}: {fmt(report.mse_deg2[j])} vs thesis {fmt(THESIS.mse_deg2.get(j), 'g')}"
                  for j in report.joints[:5]]
        return lines
