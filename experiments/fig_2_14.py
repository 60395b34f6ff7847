"""``fig-2.14``: Experiment 3 of section 2.4.4, better learning through task sequencing.

Broyden learns the four tasks' Jacobians (centering, zoom, rotation, perspective) online under three control laws:
sequencing (a task joins when those above converged), all tasks at once (the same stack, every task from the first
iteration) and one full-rank task of all the features (classical visual servoing). Each iteration the condition
number of the stacked learned Jacobian (6 x 6) is recorded. The estimator starts from a shorter exploration than
in the other experiments (:data:`BOOTSTRAP_MOTIONS` small motions), so that what it learns from the servo's own
trajectory weighs more. Thesis (Fig. 2.14): the
sequencing keeps the matrix well conditioned; the full task's condition number grows until the servo fails.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from experiments.base import Experiment, Report, Series, fmt, register
from schemas.servo import EPISODE_KEY, Outcome

TASKS = ["centering", "zoom", "orientation", "perspective"]
LAWS = ("sequencing", "all_at_once", "full_task")
BOOTSTRAP_MOTIONS = 100


class ConditionNumbers(Report):
    sequencing: list[float]
    all_at_once: list[float]
    full_task: list[float]


class LawResult(Report):
    converged: bool
    iterations: int
    condition_median: float
    condition_max: float
    equilibrated_median: float
    equilibrated_max: float


class Fig214Report(Report):
    tasks: list[str]
    bootstrap_motions: int
    condition_number: ConditionNumbers  #: per law, per iteration: cond of the stacked Broyden Jacobian
    condition_number_equilibrated: ConditionNumbers  #: the same, every row scaled to unit norm (unit-free)
    laws: dict[str, LawResult]


@register
class Fig214(Experiment[Fig214Report]):
    name = "fig-2.14"
    description = "condition number of the Broyden-learned Jacobian: sequencing, all at once, full task"
    reporter = "servo"
    report = Fig214Report
    config = "servo"
    result_key = EPISODE_KEY
    figsize = (12.0, 4.5)

    def variants(self, trials: int, seed: int = 0) -> list[tuple[str, dict[str, dict[str, Any]]]]:
        return [(law, {"servo": {"impl": "broyden", "tasks": TASKS, "law": law,
                                 "explore_motions": BOOTSTRAP_MOTIONS}}) for law in LAWS]

    def combine(self, results: dict[str, Any]) -> Fig214Report:
        conds = {law: [float(x) for x in results[law].condition_all] for law in LAWS}
        eq = {law: [float(x) for x in results[law].condition_all_equilibrated] for law in LAWS}

        def stat(f: Any, xs: list[float]) -> float:
            return float(f(xs)) if xs else float("nan")

        laws = {law: LawResult(converged=results[law].outcome == Outcome.CONVERGED,
                               iterations=results[law].iterations,
                               condition_median=stat(np.median, conds[law]), condition_max=stat(np.max, conds[law]),
                               equilibrated_median=stat(np.median, eq[law]), equilibrated_max=stat(np.max, eq[law]))
                for law in LAWS}
        return Fig214Report(tasks=TASKS, bootstrap_motions=BOOTSTRAP_MOTIONS,
                            condition_number=ConditionNumbers(**conds),
                            condition_number_equilibrated=ConditionNumbers(**eq), laws=laws)

    def plot(self, fig: Any, report: Fig214Report) -> None:
        raw_ax, eq_ax = fig.subplots(1, 2)
        for law in LAWS:
            r = report.laws[law]
            label = f"{law} ({'converged' if r.converged else 'not converged'})"
            raw_ax.plot(getattr(report.condition_number, law), label=label)
            eq_ax.plot(getattr(report.condition_number_equilibrated, law), label=label)
        raw_ax.set(yscale="log", xlabel="iteration", ylabel="condition number", title="as learned (mixed units)")
        eq_ax.set(yscale="log", xlabel="iteration", ylabel="condition number", title="rows scaled to unit norm")
        raw_ax.legend(fontsize="small")
        fig.suptitle("Condition number of the Broyden-learned stacked Jacobian (thesis fig. 2.14)", fontsize="medium")

    def summary(self, report: Fig214Report) -> list[str]:
        lines = ["Condition number of the Broyden-learned stacked Jacobian, median / max over the servo "
                 "(as learned; rows at unit norm)"]
        for law in LAWS:
            r = report.laws[law]
            lines.append(f"  {law:12s} {fmt(r.condition_median)} / {fmt(r.condition_max)}; "
                         f"{fmt(r.equilibrated_median)} / {fmt(r.equilibrated_max)}; "
                         f"{'converged' if r.converged else 'NOT converged'} in {r.iterations}")
        return lines

    def series(self, report: Fig214Report) -> Series:
        values = {f"condition/{law}": getattr(report.condition_number, law) for law in LAWS}
        values |= {f"condition_equilibrated/{law}": getattr(report.condition_number_equilibrated, law)
                   for law in LAWS}
        return Series("iteration", list(range(max(len(v) for v in values.values()))), values)
