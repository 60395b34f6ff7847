"""The evaluator's stage-2 experiment reports (issue 10), built from what it has measured: pure functions.

* ``fig-3.2`` (thesis Fig. 3.2, sections 3.1.2-3.1.3): per reach for an object, the open-loop error [cm] (how far
  the servo then moved the hand), the servo iterations and the image-error curve, and the grasp as the evaluator
  confirmed it from the simulator's poses (lifted >= 5 cm and held 1 s). ``grasp_success`` is over the trials
  whose grasp the object affords, each judged by its last attempt (a grasp the robot sensed had failed may be tried
  again: ``GrasperConfig.attempts``); ``first_try_success`` by its first.
* ``affordances`` (sections 3.1.4, 3.2.1): the robot's own ``p(G | O)`` (the affordance learner's table, objects named
  by the scene, not by colour) with the tries behind it, the confirmed successes, and the thesis' expectation.

The JSON keys are the experiments' (:mod:`experiments.fig_3_2`, :mod:`experiments.affordances`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from schemas.grasp import Affordances, GraspEvaluation, ReachToObject
from skills.affordances import GRASPS


def final_attempts(grasps: list[GraspEvaluation]) -> dict[int, GraspEvaluation]:
    """Per trial, the evaluation of its last attempt so far (``grasps`` in the order they came)."""
    out: dict[int, GraspEvaluation] = {}
    for g in grasps:
        if g.trial not in out or g.attempt >= out[g.trial].attempt:
            out[g.trial] = g
    return out


def fig_3_2(reaches: dict[int, dict[str, Any]], grasps: list[GraspEvaluation], affords: dict[str, list[str]],
            names: dict[str, str], within_cm: float = 8.0) -> dict[str, Any]:
    """``reaches``: trial -> its first attempt's reach fields and ``open_loop_error_cm`` (None when it did not
    converge); ``grasps``: every attempt's evaluation; ``affords``: the expected grasps per scene object; ``names``:
    colour -> scene object."""
    final = final_attempts(grasps)
    first = {g.trial: g for g in grasps if g.attempt == 0}
    per_trial = []
    for trial in sorted(reaches):
        r, g, g0 = reaches[trial], final.get(trial), first.get(trial)
        per_trial.append({"trial": trial, "object": names.get(r["object"], r["object"]),
                          "grasp": None if g is None else g.grasp, "outcome": r["outcome"],
                          "attempts": 0 if g is None else g.attempt + 1,
                          "first_confirmed": None if g0 is None else g0.confirmed,
                          "open_loop_error_cm": r.get("open_loop_error_cm"),
                          "open_loop_error_px": r["open_loop_error_px"], "servo_iterations": r["servo_iterations"],
                          "error_px": r["error_px"], "sensed": None if g is None else g.sensed,
                          "confirmed": None if g is None else g.confirmed, "lift_m": None if g is None else g.lift_m})
    errors = [t["open_loop_error_cm"] for t in per_trial if t["open_loop_error_cm"] is not None]
    iterations = [t["servo_iterations"] for t in per_trial if t["outcome"] == "converged"]
    scored = [t for t in per_trial if t["grasp"] is not None and t["grasp"] in affords.get(t["object"], [])]
    judged = [t for t in per_trial if t["grasp"] is not None]
    return {
        "trials": len(per_trial), "open_loop_error_cm": errors, "servo_iterations": iterations,
        "grasp_success": float(np.mean([bool(t["confirmed"]) for t in scored])) if scored else None,
        "first_try_success": float(np.mean([bool(t["first_confirmed"]) for t in scored])) if scored else None,
        "sensed_success": float(np.mean([bool(t["sensed"]) for t in scored])) if scored else None,
        "agreement": float(np.mean([t["sensed"] == t["confirmed"] for t in judged])) if judged else None,
        "grasp_trials": len(scored), "converged": len(iterations),
        "within_8cm": float(np.mean(np.asarray(errors) <= within_cm)) if errors else None,
        "median_iterations": float(np.median(iterations)) if iterations else None, "per_trial": per_trial,
    }


def reach_fields(msg: ReachToObject, open_loop_error_cm: float | None) -> dict[str, Any]:
    return {"object": msg.object, "outcome": msg.outcome, "open_loop_error_px": msg.open_loop_error_px,
            "servo_iterations": msg.servo_iterations, "error_px": list(msg.error_px),
            "open_loop_error_cm": open_loop_error_cm}


def affordances(table: Affordances, grasps: list[GraspEvaluation], affords: dict[str, list[str]],
                names: dict[str, str]) -> dict[str, Any]:
    """The affordance table by scene object, with the confirmed successes and the expectation."""
    p: dict[str, dict[str, float]] = {}
    tries: dict[str, dict[str, int]] = {}
    successes: dict[str, dict[str, int]] = {}
    for obj in table.objects:
        name = names.get(obj.object, obj.object)
        p[name] = {g: float(obj.p_grasp.get(g, 0.0)) for g in GRASPS}  # type: ignore[call-overload]
        tries[name] = {g: obj.counts[g].tries if g in obj.counts else 0 for g in GRASPS}  # type: ignore[index]
        successes[name] = {g: obj.counts[g].successes if g in obj.counts else 0 for g in GRASPS}  # type: ignore[index]
    confirmed = {n: {g: sum(1 for e in grasps if e.object == n and e.grasp == g and e.confirmed) for g in GRASPS}
                 for n in tries}
    afforded = {names.get(o.object, o.object): list(o.afforded) for o in table.objects}
    expected = {n: list(affords.get(n, [])) for n in tries}
    return {"trials": table.trials, "p_grasp_given_object": p, "tries": tries, "successes": successes,
            "confirmed": confirmed, "afforded": afforded, "expected": expected,
            "matches_thesis": bool(tries) and all(sorted(afforded[n]) == sorted(expected[n]) for n in tries)}
