"""program: the stored result has the issue's keys, every task scored against its script, the pooled figures
consistent with the per-task ones, and it plots, with the replay too (thesis section 4.3.3, issue 12 section 4)."""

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
    # the stored run is the segmentation alone (`--config program_watch`): no replay, nothing claimed for it
    assert report.success_rate is None and report.replays == []


def test_the_report_plots(tmp_path) -> None:
    assert_png(write_outputs(lookup("program"), stored("program"), tmp_path)[1])


def test_a_report_with_the_replay_plots_and_summarises_it(tmp_path) -> None:
    from experiments.program import ProgramReport, ReplayResult

    base = stored("program")
    replays = [ReplayResult(sequence=t.sequence, success=t.sequence % 3 == 0, relations_correct=t.sequence % 3 == 0,
                            max_error_m=0.02 if t.sequence % 3 == 0 else 0.2, tolerance_m=0.05, placed=1,
                            moves=t.n_moves) for t in base.tasks]
    report = ProgramReport(**{**base.model_dump(), "replays": [r.model_dump() for r in replays],
                              "success_rate": sum(r.success for r in replays) / len(replays),
                              "moves_placed": len(replays), "moves": sum(t.n_moves for t in base.tasks),
                              "max_error_median_m": 0.2})
    exp = lookup("program")
    assert_png(write_outputs(exp, report, tmp_path)[1])
    line = exp.summary(report)[-1]
    assert f"{len(replays)}/{report.moves} moves placed" in line and "replay success 30" in line
