"""table-3.2: the stored result has the issue's keys, and the report plots (thesis Table 3.2)."""

from __future__ import annotations

import json

from experiments.base import lookup
from experiments.outputs import write_outputs
from tests.experiments.conftest import RESULTS, assert_png, stored


def test_the_stored_result_has_every_column_and_the_maps_error() -> None:
    report = stored("table-3.2")  # validates docs/results/table-3.2.json against the report's model
    data = json.loads((RESULTS / "table-3.2.json").read_text())
    assert set(data["experiments"]) == {"I", "II", "III", "IV"}
    for column in data["experiments"].values():
        assert {"train_rate", "test_rate", "features", "modes"} <= set(column)
        assert 0 <= column["test_rate"] <= 1 and column["test_sequences"] > 0
    assert data["experiments"]["IV"]["features"] == "motor"
    assert {data["experiments"][c]["features"] for c in ("I", "II", "III")} == {"visual"}
    # the mirror game's map, scored on its held-out reaches: every hand motor
    assert set(data["vmm_rmse_rad"]) == {"m_index", "m_thumb_rot", "m_thumb_close", "m_fingers"}
    assert all(0 < v < 1.57 for v in data["vmm_rmse_rad"].values())
    assert data["empty_sequences"] < data["sequences"]
    assert {"prior_on", "prior_off"} <= set(data["full_set"])
    assert report.sequences >= 60  # the thesis had 60 sequences


def test_the_report_plots_against_the_thesis(tmp_path) -> None:
    exp = lookup("table-3.2")
    assert_png(write_outputs(exp, stored("table-3.2"), tmp_path)[1])
