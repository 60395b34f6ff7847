"""``learning-curve``: samples needed for 90 % within 0.05 rad, against the thesis' 2000 and our aim of 500."""

from __future__ import annotations

from experiments.base import lookup
from experiments.learning_curve import THESIS

EXP = lookup("learning-curve")


def synthetic():
    curve = {"samples": [50, 100, 250, 500, 1000, 2000],
             "fraction_within_0_05_rad": {"arm_1": [0.2, 0.4, 0.7, 0.91, 0.95, 0.97],
                                          "arm_2": [0.1, 0.3, 0.6, 0.8, 0.88, 0.93]},
             "median_error_rad": {"arm_1": [0.2, 0.1, 0.06, 0.03, 0.02, 0.015],
                                  "arm_2": [0.3, 0.15, 0.08, 0.05, 0.03, 0.02]}}
    return EXP.validate({**curve, "held_out": 40, "online": curve})


def test_thesis_numbers():
    assert THESIS.samples == 2000 and THESIS.our_aim_samples == 500 and THESIS.fraction_within == 0.9


def test_summary_gives_the_samples_needed():
    text = "\n".join(EXP.summary(synthetic()))
    for piece in ("thesis 2000", "our aim 500", "arm_1: 500 samples", "arm_2: 2000 samples (93.0% at 2000)"):
        assert piece in text, (piece, text)


def test_series_on_the_samples_timeline():
    series = EXP.series(synthetic())
    assert series.timeline == "samples" and series.index[-1] == 2000
    assert series.values["fraction_within_0_05_rad/arm_2"][3] == 0.8
