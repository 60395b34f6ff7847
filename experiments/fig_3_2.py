"""``fig-3.2``: reaching for and grasping objects (thesis Fig. 3.2, sections 3.1.2-3.1.3, Table 3.1).

One run of the ``grasping`` config: the robot learns its arm maps (stage "learn"), then makes ``--trials`` (default
50) grasps in the ``grasp`` scene, the caregiver presenting one object at a time at a random (seeded) place. Per trial:
the open-loop reach with the arm-head map to the object's memorised gaze, then the closed-loop servo of Table 3.1
(local Jacobians, model-quality-switched Broyden rates) to a point above the object, the approach until touch, the
grasp (the one the object affords: precision for the small sphere, power for the large sphere and the box), the
lift and a 1 s hold; a grasp the robot senses has failed is tried once more (``ATTEMPTS``), from rest and a fresh
map of the object. The evaluator reports the open-loop error [cm] (how far the servo then moved the hand; thesis
"about 8 cm"), the servo iterations, the image-error curves (the thesis shows linear convergence) and the grasps
confirmed from ground truth (lifted >= 5 cm and held 1 s): ``grasp_success`` by each trial's last attempt,
``first_try_success`` by its first.

Targets (issue 10): 99 % of open-loop errors within 8 cm, median servo iterations <= 30, grasp success >= 90 %.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from experiments.base import Experiment, Report, Series, fmt, pct, register

TARGETS = {"within_8cm": 0.99, "median_iterations": 30, "grasp_success": 0.9}
PRESENT = ("small_sphere", "large_sphere", "box")
"""The caregiver presents one object per trial, these in turn (no neighbour in the arm's way)."""
ATTEMPTS = 2
"""Attempts per trial: the robot judges each grasp from touch and its eyes, and tries a failed one again (the
object left where the failed attempt put it)."""


class GraspTrialResult(Report):
    trial: int
    object: str  #: scene object
    grasp: str | None  #: precision / power; None when the reach did not get to the object
    attempts: int = 1  #: attempts made (a grasp the robot sensed had failed is tried again, up to ``attempts``)
    first_confirmed: bool | None = None  #: ground truth's verdict on the first attempt
    outcome: str  #: the servo's: converged, unreachable, lost, singular
    open_loop_error_cm: float | None  #: None unless converged
    open_loop_error_px: float | None
    servo_iterations: int
    error_px: list[float]  #: |y* - y| per servo iteration [px]
    sensed: bool | None  #: the robot's own verdict
    confirmed: bool | None  #: ground truth: lifted >= 5 cm and held 1 s
    lift_m: float | None


class Fig32Report(Report):
    trials: int
    open_loop_error_cm: list[float]  #: per converged reach [cm]
    servo_iterations: list[int]  #: per converged reach
    grasp_success: float | None  #: confirmed fraction over the trials whose grasp the object affords (last attempt)
    first_try_success: float | None = None  #: ... judged by each trial's first attempt
    sensed_success: float | None  #: the robot's own verdicts over the same trials
    agreement: float | None  #: sensed == confirmed over every grasp judged
    grasp_trials: int  #: trials scored for grasp_success
    converged: int
    within_8cm: float | None
    median_iterations: float | None
    per_trial: list[GraspTrialResult]


@register
class Fig32(Experiment[Fig32Report]):
    name = "fig-3.2"
    description = "reach open loop, servo (Table 3.1), grasp and lift objects at random places (Fig. 3.2)"
    reporter = "evaluator"
    report = Fig32Report
    config = "grasping"
    all_stages = True
    default_trials = 50
    seconds_per_trial = 55.0  # (about 40 s a trial alone, and the second attempts)

    def overrides(self, trials: int) -> dict[str, dict[str, Any]]:
        return {"learner": {"stop": "learned"},
                "grasper": {"trials": trials, "place_each_trial": True, "present": list(PRESENT), "attempts": ATTEMPTS,
                            "grasp_for": {"red": "precision", "yellow": "power", "blue": "power"}}}

    def finished(self, report: Fig32Report, trials: int) -> bool:
        """Every trial reached for and its grasp judged (a trial ends with a grasp trial, reached or not)."""
        judged = [t for t in report.per_trial if t.grasp is not None and t.confirmed is not None]
        return report.trials >= trials and len(judged) >= trials

    def plot(self, fig: Any, report: Fig32Report) -> None:
        ax1, ax2, ax3 = fig.subplots(1, 3)
        for t in report.per_trial:
            if t.error_px:
                ax1.semilogy(t.error_px, lw=0.8, alpha=0.6, color="tab:green" if t.confirmed else "tab:red")
        ax1.set(xlabel="servo iteration", ylabel="|y* - y| [px]", title="image error (log)")
        errors = np.asarray(report.open_loop_error_cm, dtype=float)
        ax2.hist(errors, bins=max(5, min(20, errors.size // 2 or 1)), color="tab:blue")
        ax2.axvline(8.0, color="k", ls="--", lw=0.8, label="8 cm (thesis)")
        ax2.set(xlabel="open-loop error [cm]", ylabel="trials", title=f"within 8 cm: {pct(report.within_8cm)}")
        ax2.legend(fontsize="small")
        ax3.hist(report.servo_iterations, bins=15, color="tab:orange")
        ax3.set(xlabel="servo iterations", title=f"median {fmt(report.median_iterations)}; "
                                                 f"grasps {pct(report.grasp_success)}")
        fig.suptitle(f"Fig. 3.2: {report.trials} trials, {report.converged} servoed, "
                     f"{report.grasp_trials} grasps scored")
        fig.tight_layout()

    def summary(self, report: Fig32Report) -> list[str]:
        errors = report.open_loop_error_cm
        median = float(np.median(errors)) if errors else None
        return [f"Fig. 3.2: {report.trials} trials at random placements, {report.converged} reaches servoed",
                f"  open-loop error median {fmt(median)} cm, within 8 cm {pct(report.within_8cm)} "
                "(thesis ~8 cm; target 99 %)",
                f"  servo iterations median {fmt(report.median_iterations)} (target <= 30)",
                f"  grasp success {pct(report.grasp_success)} of {report.grasp_trials} (target >= 90 %; the robot's "
                f"own verdict {pct(report.sensed_success)}, agreeing with ground truth on {pct(report.agreement)}); "
                f"at the first attempt {pct(report.first_try_success)}"]

    def series(self, report: Fig32Report) -> Series:
        """Per trial: the servo iterations, the image error at the end [px] and the open-loop error [cm] (NaN
        where there is none)."""
        nan = float("nan")
        trials = report.per_trial
        return Series("trial", [t.trial for t in trials],
                      {"servo_iterations": [float(t.servo_iterations) for t in trials],
                       "final_error_px": [t.error_px[-1] if t.error_px else nan for t in trials],
                       "open_loop_error_cm": [nan if t.open_loop_error_cm is None else t.open_loop_error_cm
                                              for t in trials]})
