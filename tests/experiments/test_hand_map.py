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
    lines = EXP.summary(stored("hand-map"))
    assert len(lines) == 5 and "238 of 1200" in lines[0] and "thesis" in lines[0]
    assert "  m_thumb_rot: 0.329 vs 0.346 for the mean" in lines
