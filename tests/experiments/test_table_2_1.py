"""``table-2.1``: the learner's body maps on, Table 2.1's numbers in the summary."""

from __future__ import annotations

from experiments.base import lookup
from experiments.table_2_1 import THESIS
from tests.experiments.conftest import stored

EXP = lookup("table-2.1")


def test_thesis_numbers_and_overrides():
    assert THESIS.mse_deg2 == {"arm_1": 3.6e-2, "arm_2": 3.6e-2, "arm_3": 3.6, "arm_4": 3.6}
    assert EXP.overrides(0) == {"learner": {"body_maps": True}}


def test_summary_against_the_thesis():
    report = EXP.report.model_validate({**stored("table-2.1").model_dump(exclude_unset=True),
                                        "mse_deg2": {"arm_1": 0.0123456789, "arm_2": 0.05, "arm_3": 2.5,
                                                     "arm_4": 4.75}})
    text = "\n".join(EXP.summary(report))
    for piece in ("thesis", "0.036", "3.6", "0.0123", "4.75", "train 2000"):
        assert piece in text, (piece, text)
    assert report.hand_map is not None and report.hand_map.motors[0] == "m_index"
