"""metric-choice: the stored result scores every demonstration of the mixed set against its intent, and it plots
(issue 12 section 5)."""

from __future__ import annotations

import json

from experiments.base import lookup
from experiments.outputs import write_outputs
from sim.demonstrator.script import load_demo
from tests.experiments.conftest import RESULTS, assert_png, stored


def test_the_stored_result_scores_every_demonstration() -> None:
    report = stored("metric-choice")
    data = json.loads((RESULTS / "metric-choice.json").read_text())
    assert "accuracy" in data
    assert report.n == len(report.demonstrations) > 0
    shown = {d.shown for d in report.demonstrations}
    assert "task" in shown and len(shown) >= 3  # tasks and at least two gestures: a mixed set
    for d in report.demonstrations:
        if d.shown == "task":
            assert (d.intended_level, d.intended_metric) == ("program", None)
        else:
            assert (d.intended_level, d.intended_metric) == ("action", load_demo(d.shown).intent)
        right = d.level == d.intended_level and (d.level != "action" or d.metric == d.intended_metric)
        assert d.correct == right
        assert (d.metric is None) == (d.level != "action")
    assert report.accuracy == sum(d.correct for d in report.demonstrations) / report.n


def test_the_report_plots(tmp_path) -> None:
    assert_png(write_outputs(lookup("metric-choice"), stored("metric-choice"), tmp_path)[1])
