"""``near-space``: the near-space map against ground truth (thesis section 3.1.1; issue 10's target: <= 2 cm).

One run of the ``near_space`` config per trial (``--trials``, default 5), the objects of the ``grasp`` scene
placed by seed ``SEED + trial``: the eyes foveate each object in view in turn and the map memorises its gaze,
vergence distance and head-frame position; the evaluator compares each with the object's true centre in the
head base. Reported: ``position_error_cm``, one entry per object and trial, and what was missed.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from experiments.base import Experiment, Report, Series, fmt, register
from schemas.world import NEAR_SPACE_EVAL_KEY, NearSpaceEvaluation

TARGET_CM = 2.0


class NearSpaceTrial(Report):
    seed: int
    error_cm: dict[str, float]  #: per object (scene name) [cm]
    missing: list[str]  #: scene objects the map did not get


class NearSpaceReport(Report):
    trials: int
    position_error_cm: list[float]  #: one entry per object and trial [cm]
    median_cm: float | None
    max_cm: float | None
    within_target: float | None  #: fraction of entries <= 2 cm
    missed: int  #: objects not in the map, over all trials
    per_trial: list[NearSpaceTrial]


@register
class NearSpaceExperiment(Experiment[NearSpaceReport]):
    name = "near-space"
    description = "the near-space map's object positions against ground truth (section 3.1.1)"
    reporter = "evaluator"
    report = NearSpaceReport
    config = "near_space"
    result_key = NEAR_SPACE_EVAL_KEY
    default_trials = 5
    variant_timeout_s = 240.0

    def variants(self, trials: int, seed: int = 0) -> list[tuple[str, dict[str, dict[str, Any]]]]:
        return [(str(seed + i), {"body": {"seed": seed + i}}) for i in range(max(1, trials))]

    def combine(self, results: dict[str, Any]) -> NearSpaceReport:
        per_trial = []
        for label, ev in results.items():
            assert isinstance(ev, NearSpaceEvaluation)
            per_trial.append(NearSpaceTrial(seed=int(label), error_cm={e.object: 100.0 * e.error_m for e in ev.objects},
                                            missing=list(ev.missing)))
        errors = [v for t in per_trial for v in t.error_cm.values()]
        return NearSpaceReport(
            trials=len(per_trial), position_error_cm=errors,
            median_cm=float(np.median(errors)) if errors else None, max_cm=float(np.max(errors)) if errors else None,
            within_target=float(np.mean([e <= TARGET_CM for e in errors])) if errors else None,
            missed=sum(len(t.missing) for t in per_trial), per_trial=per_trial)

    def plot(self, fig: Any, report: NearSpaceReport) -> None:
        ax = fig.subplots()
        names = sorted({n for t in report.per_trial for n in t.error_cm})
        for i, name in enumerate(names):
            values = [t.error_cm[name] for t in report.per_trial if name in t.error_cm]
            ax.plot(np.full(len(values), i) + np.linspace(-0.15, 0.15, len(values)), values, "o", label=name)
        ax.axhline(TARGET_CM, color="k", lw=0.8, ls="--", label=f"target {TARGET_CM:g} cm")
        ax.set_xticks(range(len(names)), names)
        ax.set(ylabel="position error [cm]", title=f"Near-space map against ground truth ({report.trials} placements,"
                                                    f" {report.missed} objects missed)")
        ax.legend(fontsize="small")

    def summary(self, report: NearSpaceReport) -> list[str]:
        return [f"Near-space map: {len(report.position_error_cm)} objects over {report.trials} placements, "
                f"{report.missed} missed",
                f"  position error median {fmt(report.median_cm)} cm, max {fmt(report.max_cm)} cm "
                f"(target <= {TARGET_CM:g} cm; within: {fmt(report.within_target)})"]

    def series(self, report: NearSpaceReport) -> Series:
        return Series("entry", list(range(len(report.position_error_cm))), {"error_cm": report.position_error_cm})
