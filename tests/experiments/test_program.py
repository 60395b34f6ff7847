"""program: the stored result has the issue's keys, every task scored against its script, the pooled figures
consistent with the per-task ones, and it plots (thesis section 4.3.3, issue 12 section 4)."""

from __future__ import annotations

import json

from experiments.base import lookup
from experiments.outputs import write_outputs
from tests.experiments.conftest import RESULTS, assert_png, stored


def test_the_stored_result_has_every_task_and_the_pooled_figures() -> None:
    report = stored("program")  # validates docs/results/program.json against the report's model
    data = json.loads((RESULTS / "program.json").read_text())
    assert {"tasks", "success_rate", "event_precision", "event_recall"} <= set(data)
    assert report.n_tasks == len(report.tasks) >= 20
    assert [t.sequence for t in report.tasks] == list(range(1, report.n_tasks + 1))
    for t in report.tasks:
        assert 2 <= t.n_moves <= 4 and t.scripted == 2 * t.n_moves and len(t.scripted_moves) == t.n_moves
        assert 0 <= t.matched <= min(t.scripted, t.detected)
        assert t.frames > 0 and 0 <= t.hand_frames <= t.frames
        assert t.states and all("relations" in s for s in t.states)
    matched = sum(t.matched for t in report.tasks)
    assert report.event_precision == matched / sum(t.detected for t in report.tasks)
    assert report.event_recall == matched / sum(t.scripted for t in report.tasks)
    ok = sum(t.moves_correct and t.relations_correct for t in report.tasks)
    assert report.segmentation_rate == ok / report.n_tasks
    assert report.success_rate is None  # the replay is not built: nothing claimed


def test_the_report_plots(tmp_path) -> None:
    assert_png(write_outputs(lookup("program"), stored("program"), tmp_path)[1])
