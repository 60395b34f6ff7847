"""``fig-2.7``: held-out true against predicted shoulder joints; the thesis' ~90 % within 0.05 rad."""

from __future__ import annotations

import numpy as np

from experiments.base import lookup
from experiments.fig_2_7 import THESIS
from experiments.outputs import write_png
from tests.experiments.conftest import assert_png

EXP = lookup("fig-2.7")


def synthetic(n: int = 40):
    rng = np.random.default_rng(0)
    true = {j: rng.uniform(-1.0, 0.5, n).tolist() for j in ("arm_1", "arm_2")}
    pred = {j: (np.asarray(v) + rng.normal(0, 0.03, n)).tolist() for j, v in true.items()}
    return EXP.validate({"samples": 200, "held_out": n, "joints": ["arm_1", "arm_2"], "true_rad": true,
                         "predicted_rad": pred, "fraction_within_0_05_rad": {"arm_1": 0.925, "arm_2": 0.875},
                         "kernels": 12})


def test_thesis_numbers_and_no_trials():
    assert (THESIS.samples, THESIS.error_threshold_rad, THESIS.fraction_within) == (2000, 0.05, 0.9)
    assert EXP.overrides(0) == {} and EXP.default_trials == 0


def test_summary_against_the_thesis():
    text = "\n".join(EXP.summary(synthetic()))
    for piece in ("thesis", "90%", "92.5%", "87.5%", "held out 40"):
        assert piece in text, (piece, text)


def test_series_and_a_plot_with_one_joint_and_unequal_lengths(tmp_path):
    series = EXP.series(synthetic(7))
    assert series.timeline == "held_out_sample" and series.index == list(range(7))
    assert set(series.values) == {"arm_1/true", "arm_1/predicted", "arm_2/true", "arm_2/predicted"}
    odd = EXP.validate({"samples": 3, "held_out": 3, "joints": ["arm_1"], "true_rad": {"arm_1": [0.1, 0.2, 0.3]},
                        "predicted_rad": {"arm_1": [0.1, 0.25]}, "fraction_within_0_05_rad": {"arm_1": 1.0},
                        "kernels": 1})
    assert_png(write_png(EXP, odd, tmp_path))
