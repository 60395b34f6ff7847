"""``fig-2.8``: the reacher's optimisation trials; the thesis' 0.5 rad travel and 0.03 rad image error."""

from __future__ import annotations

from experiments.base import lookup
from experiments.fig_2_8 import THESIS
from experiments.outputs import write_png
from tests.experiments.conftest import assert_png

EXP = lookup("fig-2.8")


def synthetic(error: float | None = 0.0125):
    q = [[0.1 * i, -0.05 * i, 0.2, 0.3 - 0.02 * i] for i in range(8)]
    travel = {"arm_1": 0.7, "arm_2": -0.35, "arm_3": 0.0, "arm_4": -0.14}
    cost = [1.0 / (i + 1) for i in range(8)]
    trial = {"cost": cost, "joints_rad": q, "final_image_error_rad": error, "cost_reduction": 0.875,
             "joint_travel_rad": travel}
    return EXP.validate({"criterion": "comfort", "joint_names": ["arm_1", "arm_2", "arm_3", "arm_4"], "cost": cost,
                         "joints_rad": q, "cost_reduction": 0.875, "joint_travel_rad": travel,
                         "final_image_error_rad": error, "trials": [trial]})


def test_thesis_numbers_and_trials():
    assert THESIS.max_joint_travel_rad == 0.5 and THESIS.final_image_error_rad == 0.03
    assert EXP.default_trials == 3 and EXP.overrides(5) == {"reacher": {"optimise_trials": 5}}


def test_summary_against_the_thesis():
    text = "\n".join(EXP.summary(synthetic()))
    for piece in ("thesis", "0.5 rad", "0.03 rad", "arm_1 0.7", "0.0125", "8 iterations"):
        assert piece in text, (piece, text)


def test_hand_not_seen_at_the_end_reads_n_a(tmp_path):
    report = synthetic(None)
    assert "final image error: n/a rad" in "\n".join(EXP.summary(report))
    assert_png(write_png(EXP, report, tmp_path))
    series = EXP.series(report)
    assert series.timeline == "iteration" and series.values["joints/arm_1"][2] == 0.2
