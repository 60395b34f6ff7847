"""program: the stored result has the issue's keys, every task scored against its script and its replay against
the demonstration, the pooled figures consistent with the per-task ones, and it plots (thesis section 4.3.3, issue
12 section 4)."""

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
    # the replay: one score per task, the success rate theirs, each from the blocks' true places
    assert [r.sequence for r in report.replays] == [t.sequence for t in report.tasks]
    assert report.success_rate == sum(r.success for r in report.replays) / len(report.replays)
    for r in report.replays:
        assert r.success == (r.relations_correct and r.max_error_m <= r.tolerance_m) and r.tolerance_m == 0.05
        assert 0 <= r.placed <= r.moves == next(t.n_moves for t in report.tasks if t.sequence == r.sequence)
    assert report.moves_placed == sum(r.placed for r in report.replays)
    right = {t.sequence for t in report.tasks if t.moves_correct and t.relations_correct}
    given = [r.success for r in report.replays if r.sequence in right]
    assert report.success_rate_segmented_right == (sum(given) / len(given) if given else None)


def test_the_report_plots(tmp_path) -> None:
    assert_png(write_outputs(lookup("program"), stored("program"), tmp_path)[1])
