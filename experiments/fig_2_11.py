"""``fig-2.11``: Experiment 1 of section 2.4.4, online against offline and analytic Jacobians (Figs. 2.11-2.12).

The stack is centering, then rotation (the orientation from second-order moments). One servo episode per
estimator (``broyden``, ``correlation``, ``direct-inverse``, ``offline``, ``analytic``), each its own run of the
``servo`` config from the same start. Per estimator: the perturbation of task 1 [px] when task 2 joins, the
iterations until it is back under 2 px, and whether both tasks converged. Thesis: perturbations of 20-30 px,
removed within 30 iterations by Broyden and Correlation; analytic and offline worse. Target: at most 30 px and 30
iterations; our aim, 5 px and 15.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from experiments.base import Experiment, Report, Series, fmt, register
from experiments.servo_episodes import converged, perturbations
from schemas.servo import EPISODE_KEY, ServoEpisode

ESTIMATORS = ("broyden", "correlation", "direct-inverse", "offline", "analytic")


class EstimatorResult(Report):
    perturbation_px: float | None  #: max ||e_centering|| after the rotation joined [px]; None: it never joined
    recovery_iterations: int | None  #: from the rotation's start until back under 2 px; None: never
    converged: bool  #: both tasks converged
    iterations: int
    task2_start: int  #: the iteration the rotation joined (-1: never)
    centering_px: list[float]  #: ||e_centering|| per iteration [px]
    rotation_rad: list[float]  #: ||e_rotation|| per iteration [rad]
    explore_motions: int


class Fig211Report(Report):
    tasks: list[str]
    estimators: dict[str, EstimatorResult]


@dataclass(frozen=True)
class Thesis:
    perturbation_px: tuple[float, float] = (20.0, 30.0)
    recovery_iterations: int = 30
    target_px: float = 30.0
    target_iterations: int = 30
    aim_px: float = 5.0
    aim_iterations: int = 15


THESIS = Thesis()


def estimator_result(ep: ServoEpisode) -> EstimatorResult:
    p = perturbations(ep)
    e = np.array(ep.errors, dtype=np.float64).reshape(len(ep.errors), -1)
    return EstimatorResult(
        perturbation_px=p[0].max_px if p else None, recovery_iterations=p[0].recovery_iterations if p else None,
        converged=converged(ep), iterations=ep.iterations, task2_start=ep.task_start[1] if len(ep.tasks) > 1 else -1,
        centering_px=e[:, 0].tolist(), rotation_rad=e[:, 1].tolist() if e.shape[1] > 1 else [],
        explore_motions=ep.explore_motions)


@register
class Fig211(Experiment[Fig211Report]):
    name = "fig-2.11"
    description = "task sequencing with online, offline and analytic Jacobians: centering then rotation (fig. 2.11)"
    reporter = "servo"
    report = Fig211Report
    config = "servo"
    result_key = EPISODE_KEY
    thesis = THESIS
    figsize = (12.0, 4.5)

    def variants(self, trials: int, seed: int = 0) -> list[tuple[str, dict[str, dict[str, Any]]]]:
        return [(name, {"servo": {"impl": name, "tasks": ["centering", "orientation"], "law": "sequencing"}})
                for name in ESTIMATORS]

    def combine(self, results: dict[str, Any]) -> Fig211Report:
        return Fig211Report(tasks=["centering", "orientation"],
                            estimators={k: estimator_result(v) for k, v in results.items()})

    def plot(self, fig: Any, report: Fig211Report) -> None:
        offline_ax, online_ax, rot_ax = fig.subplots(1, 3)
        for name, r in report.estimators.items():
            ax = offline_ax if name in ("offline", "analytic") else online_ax
            it = np.arange(len(r.centering_px)) - max(r.task2_start, 0)
            ax.plot(it, r.centering_px, label=f"{name} ({fmt(r.perturbation_px, '.2g')} px)")
            rot_ax.plot(it, r.rotation_rad, label=name)
        for ax, title in ((offline_ax, "analytic / offline"), (online_ax, "online")):
            ax.axvline(0, color="k", lw=0.8)
            ax.set(xlabel="iteration (0: rotation starts)", ylabel="||e_g|| [px]", title=title, yscale="log")
            ax.legend(fontsize="small")
        rot_ax.axvline(0, color="k", lw=0.8)
        rot_ax.set(xlabel="iteration (0: rotation starts)", ylabel="||e_alpha|| [rad]", title="rotation (fig. 2.12)",
                   yscale="log")
        rot_ax.legend(fontsize="small")
        fig.suptitle(f"Centering error when the rotation task joins (thesis: {THESIS.perturbation_px[0]:g}-"
                     f"{THESIS.perturbation_px[1]:g} px, gone in {THESIS.recovery_iterations} iterations)",
                     fontsize="medium")

    def summary(self, report: Fig211Report) -> list[str]:
        lines = [f"Task 1 perturbation when task 2 joins (thesis {THESIS.perturbation_px[0]:g}-"
                 f"{THESIS.perturbation_px[1]:g} px, {THESIS.recovery_iterations} iterations; target <= "
                 f"{THESIS.target_px:g} px and {THESIS.target_iterations})"]
        for name, r in report.estimators.items():
            lines.append(f"  {name:15s} {fmt(r.perturbation_px, '.3g'):>6s} px, back under 2 px after "
                         f"{fmt(r.recovery_iterations, 'd') if r.recovery_iterations is not None else 'never'}"
                         f" iterations, {'converged' if r.converged else 'NOT converged'} in {r.iterations}")
        return lines

    def series(self, report: Fig211Report) -> Series:
        n = max(len(r.centering_px) for r in report.estimators.values())
        values: dict[str, list[float]] = {}
        for name, r in report.estimators.items():
            values[f"centering_px/{name}"] = r.centering_px
            values[f"rotation_rad/{name}"] = r.rotation_rad
        return Series("iteration", list(range(n)), values)
