"""``hand-map``: the hand map's held-out RMSE against predicting the mean."""

from __future__ import annotations

from experiments.base import lookup
from experiments.hand_map import THESIS
from tests.experiments.conftest import stored

EXP = lookup("hand-map")


def test_thesis_numbers_and_overrides():
    assert THESIS.pca_components == 15 and THESIS.training_error_normalised == 0.01
    assert EXP.overrides(0) == {"learner": {"body_maps": True}}


def test_summary_gives_each_motor_against_the_mean():
    report = stored("hand-map")
    lines = EXP.summary(report)
    assert len(lines) == 1 + len(report.motors)
    assert f"{report.test} of {report.samples}" in lines[0] and "thesis" in lines[0]
    for m in report.motors:
        assert f"  {m}: {report.rmse_rad[m]:.3g} vs {report.mean_predictor_rmse_rad[m]:.3g} for the mean" in lines
