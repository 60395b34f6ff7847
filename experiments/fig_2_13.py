"""``fig-2.13``: Experiment 2 of section 2.4.4, all four tasks in sequence, analytic against correlation.

The stack: centering, zoom, rotation (orientation), perspective (third-order moments); each joins when the tasks
above it have converged. The analytic Jacobian comes from the coarse model (link lengths +-10 %, camera turned 5
deg, depth x 2, joint zeros +-3 deg); the correlation learns it online; a third run uses a coarser model
(:data:`COARSER`). Per estimator and per added task: the perturbation of task 1 (centering) while that task
converges, mean and max [px]; and whether every task converged. Thesis (Fig. 2.13): "the analytical solution is not
able to ensure the stack priorities"; the correlation's perturbations are lower on average and in amplitude.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from experiments.base import Experiment, Report, Series, fmt, register
from experiments.servo_episodes import converged, perturbations
from schemas.servo import EPISODE_KEY

TASKS = ["centering", "zoom", "orientation", "perspective"]
ESTIMATORS = ("analytic", "correlation")
#: A third, coarser model (three times the default errors, the depth still x 2): where the default one still holds
#: the priorities on this (rigid, simulated) arm, this one shows what the thesis' coarsely calibrated robot did.
COARSER = {"upper_arm_scale": 1.3, "forearm_scale": 0.7, "camera_yaw_deg": 15.0,
           "joint_offset_deg": [9.0, -9.0, 9.0, -9.0, 9.0, -9.0]}


class SequenceResult(Report):
    added: list[str]  #: the tasks that joined after the first, in order
    task_start: list[int]  #: per task, the iteration it joined (-1: never)
    perturbation_mean_px: list[float]  #: per added task, mean ||e_centering|| while it converged [px]
    perturbation_max_px: list[float]  #: per added task, max ||e_centering|| [px]
    converged: bool
    iterations: int
    errors: list[list[float]]  #: per iteration, ||e_i|| per task


class Fig213Report(Report):
    tasks: list[str]
    estimators: dict[str, SequenceResult]


@register
class Fig213(Experiment[Fig213Report]):
    name = "fig-2.13"
    description = "four tasks in sequence (centering, zoom, rotation, perspective): analytic vs correlation"
    reporter = "servo"
    report = Fig213Report
    config = "servo"
    result_key = EPISODE_KEY
    figsize = (15.0, 6.5)

    def variants(self, trials: int, seed: int = 0) -> list[tuple[str, dict[str, dict[str, Any]]]]:
        runs = [(name, {"servo": {"impl": name, "tasks": TASKS, "law": "sequencing"}}) for name in ESTIMATORS]
        return runs + [("analytic-coarser", {"servo": {"impl": "analytic", "tasks": TASKS, "law": "sequencing",
                                                       "model": COARSER}})]

    def combine(self, results: dict[str, Any]) -> Fig213Report:
        out = {}
        for name, ep in results.items():
            p = perturbations(ep)
            out[name] = SequenceResult(added=[x.task for x in p], task_start=list(ep.task_start),
                                       perturbation_mean_px=[x.mean_px for x in p],
                                       perturbation_max_px=[x.max_px for x in p], converged=converged(ep),
                                       iterations=ep.iterations, errors=ep.errors)
        return Fig213Report(tasks=TASKS, estimators=out)

    def plot(self, fig: Any, report: Fig213Report) -> None:
        axes = fig.subplots(2, len(report.estimators), squeeze=False)
        for col, (name, r) in enumerate(report.estimators.items()):
            e = np.array(r.errors, dtype=np.float64).reshape(len(r.errors), -1)
            mean = float(np.mean(r.perturbation_mean_px)) if r.perturbation_mean_px else None
            for row, (cols, unit) in enumerate(((slice(0, 2), "px"), (slice(2, 4), "rad / 1"))):
                ax = axes[row][col]
                for i in range(e.shape[1])[cols]:
                    ax.plot(e[:, i], label=report.tasks[i])
                for s in r.task_start[1:]:
                    if s > 0:
                        ax.axvline(s, color="k", lw=0.8)
                ax.set(yscale="log", xlabel="iteration", ylabel=f"||e_i|| [{unit}]",
                       title=f"{name}: perturbation mean {fmt(mean, '.2g')} px")
                ax.legend(fontsize="small")
        fig.suptitle("Four tasks in sequence (thesis fig. 2.13: the correlation keeps the priorities; the coarse "
                     "analytic model does not)", fontsize="medium")

    def summary(self, report: Fig213Report) -> list[str]:
        lines = ["Centering perturbation per added task (zoom, rotation, perspective), mean / max [px]"]
        for name, r in report.estimators.items():
            pairs = ", ".join(f"{t} {m:.2g}/{x:.2g}" for t, m, x in
                              zip(r.added, r.perturbation_mean_px, r.perturbation_max_px, strict=True))
            lines.append(f"  {name:16s} {pairs or 'no task added'}; "
                         f"{'every task converged' if r.converged else 'NOT converged'} in {r.iterations}")
        return lines

    def series(self, report: Fig213Report) -> Series:
        n = max(len(r.errors) for r in report.estimators.values())
        values = {f"{name}/{task}": [row[i] for row in r.errors]
                  for name, r in report.estimators.items() for i, task in enumerate(report.tasks)}
        return Series("iteration", list(range(n)), values)
