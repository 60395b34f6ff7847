"""``affordances``: the robot learns what each object affords by trying (thesis sections 3.1.4, 3.2.1).

One run of the ``grasping`` config: after learning its arm maps, the robot tries both grasp types on each object of
the ``grasp`` scene in turn (the caregiver placing them anew before each trial) until every object and type has
``--trials`` tries (default 10). ``p(G | O)`` is the relative frequency of its own successful grasps, judged from its
senses (touch held, the object rising with the hand in both eyes). Expected (the thesis): the small sphere affords
precision only, the large sphere power only, the box both. The table is the recogniser's prior (issue 11).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from experiments.base import Experiment, Report, register

OBJECTS = ("small_sphere", "large_sphere", "box")
GRASPS = ("precision", "power")


class AffordancesReport(Report):
    trials: int
    p_grasp_given_object: dict[str, dict[str, float]]  #: object -> grasp -> p(G | O)
    tries: dict[str, dict[str, int]]
    successes: dict[str, dict[str, int]]  #: the robot's own verdicts
    confirmed: dict[str, dict[str, int]]  #: ground truth's (lifted >= 5 cm, held 1 s)
    afforded: dict[str, list[str]]  #: the types above the learner's threshold, with enough tries
    expected: dict[str, list[str]]  #: the thesis'
    matches_thesis: bool


@register
class AffordancesExperiment(Experiment[AffordancesReport]):
    name = "affordances"
    description = "p(G | O) from the robot's own grasps: precision, power or both per object (3.1.4, 3.2.1)"
    reporter = "evaluator"
    report = AffordancesReport
    config = "grasping"
    all_stages = True
    default_trials = 10
    seconds_per_trial = 6 * 50.0  # a "trial" is one try of each object and grasp (about 40 s each alone)

    def overrides(self, trials: int) -> dict[str, dict[str, Any]]:
        return {"learner": {"stop": "learned"}, "affordances": {"min_tries": trials},
                "grasper": {"trials": 6 * trials, "place_each_trial": True, "present": list(OBJECTS)}}

    def finished(self, report: AffordancesReport, trials: int) -> bool:
        """Every try made (the grasper's ``6 * trials``; a reach that never got to its object is no try)."""
        return report.trials >= 6 * trials

    def plot(self, fig: Any, report: AffordancesReport) -> None:
        ax = fig.subplots()
        objects = [o for o in OBJECTS if o in report.p_grasp_given_object]
        x = np.arange(len(objects))
        for k, g in enumerate(GRASPS):
            p = [report.p_grasp_given_object[o][g] for o in objects]
            bars = ax.bar(x + (k - 0.5) * 0.38, p, 0.36, label=g)
            for b, o in zip(bars, objects, strict=True):
                ax.annotate(f"{report.successes[o][g]}/{report.tries[o][g]}", (b.get_x() + b.get_width() / 2,
                                                                               b.get_height()),
                            ha="center", va="bottom", fontsize="small")
        ax.set_xticks(x, [f"{o}\n(thesis: {'+'.join(report.expected.get(o, [])) or '-'})" for o in objects])
        ax.set(ylabel="p(G | O)", ylim=(0, 1.15), title=f"Affordances from {report.trials} grasp trials "
                                                         f"({'as' if report.matches_thesis else 'not as'} the thesis)")
        ax.legend()

    def summary(self, report: AffordancesReport) -> list[str]:
        lines = [f"Affordances: {report.trials} trials; {'matches' if report.matches_thesis else 'differs from'} "
                 "the thesis' table"]
        for o in OBJECTS:
            if o in report.p_grasp_given_object:
                cells = ", ".join(f"{g} {report.p_grasp_given_object[o][g]:.2f} ({report.successes[o][g]}/"
                                  f"{report.tries[o][g]})" for g in GRASPS)
                lines.append(f"  {o}: {cells}; afforded {'+'.join(report.afforded.get(o, [])) or 'none'} "
                             f"(thesis {'+'.join(report.expected.get(o, []))})")
        return lines
