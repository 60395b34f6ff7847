"""``reach``: the evaluator's trials; the run waits for all of them; our 8 cm aim."""

from __future__ import annotations

import numpy as np

from experiments.base import lookup
from experiments.reach import THESIS

EXP = lookup("reach")


def synthetic(n: int = 30):
    dist = np.random.default_rng(0).uniform(0.01, 0.15, n).tolist()
    trials = [{"trial": i, "distance_m": d, "in_view": True, "in_fovea": i % 3 > 0, "image_error_rad": 0.01,
               "target_m": [0.0, 0.0, 0.0], "reached_m": [d, 0.0, 0.0]} for i, d in enumerate(dist)]
    return EXP.validate({"trials": n, "distance_m": dist, "in_view_fraction": 0.9, "in_fovea_fraction": 0.7,
                         "within_m": 0.08, "within_fraction": float(np.mean(np.asarray(dist) <= 0.08)),
                         "image_error_rad": [0.01] * n, "per_trial": trials})


def test_thesis_aim_and_trials():
    assert THESIS.aim_distance_m == 0.08
    assert EXP.default_trials == 100 and EXP.overrides(7) == {"reacher": {"trials": 7}}


def test_finished_only_with_every_trial():
    assert EXP.finished(synthetic(30), 30) and not EXP.finished(synthetic(29), 30)


def test_summary_against_our_aim():
    text = "\n".join(EXP.summary(synthetic()))
    for piece in ("8 cm", "30 trials", "90.0%", "70.0%", "thesis gives no number"):
        assert piece in text, (piece, text)
