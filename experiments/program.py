"""``program``: program-level imitation of block-moving tasks (thesis sections 4.2 and 4.3.3, Figs. 4.5-4.6).

One run of the ``program`` config: the caregiver has the demonstrator move the three blocks of the ``blocks`` scene
in ``--trials`` random tasks (default 20) of 2-4 moves each, onto the target places and free spots; the robot
watches with its own eyes and segments each task into grasp and release events and a chain of world states (the
blocks' metric positions and their spatial relations). The task evaluator scores it against the script: event
precision and recall (matched by object and kind within 1 s), the timing error, whether the moves (which block, in
which order) and the final relations are the script's. Issue 12's target is replay success >= 90 %: the replay is
not built yet, so ``success_rate`` is None.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from experiments.base import Experiment, Report, fmt, pct, register


class TaskResult(Report):
    sequence: int
    n_moves: int
    scripted: int
    detected: int
    matched: int
    timing_error_s: float | None = None
    moves_correct: bool
    relations_correct: bool
    relations: list[str]
    scripted_moves: list[str]
    observed_moves: list[str]
    frames: int
    hand_frames: int
    unknown: list[str] = []
    states: list[dict[str, Any]] = []


class ProgramReport(Report):
    tasks: list[TaskResult]
    n_tasks: int
    event_precision: float | None = None
    event_recall: float | None = None
    timing_error_median_s: float | None = None
    segmentation_rate: float | None = None
    success_rate: float | None = None  #: the replay's (None: not replayed)


@register
class Program(Experiment[ProgramReport]):
    name = "program"
    description = "program-level imitation: segment block-moving tasks into events and world states (4.3.3)"
    reporter = "task_evaluator"
    report = ProgramReport
    config = "program"
    default_trials = 20
    seconds_per_trial = 60.0  # a task of 4 moves is 24.6 s of sim time

    def overrides(self, trials: int) -> dict[str, dict[str, Any]]:
        return {"task_teacher": {"tasks": max(1, trials)}}

    def plot(self, fig: Any, report: ProgramReport) -> None:
        ax = fig.subplots()
        x = np.arange(len(report.tasks))
        ax.bar(x - 0.27, [t.scripted for t in report.tasks], 0.27, label="scripted events", color="0.6")
        ax.bar(x, [t.detected for t in report.tasks], 0.27, label="detected", color="tab:blue")
        ax.bar(x + 0.27, [t.matched for t in report.tasks], 0.27, label="matched (1 s)", color="tab:green")
        for i, t in enumerate(report.tasks):
            if not (t.moves_correct and t.relations_correct):
                ax.annotate("x", (i, t.scripted + 0.3), ha="center", color="tab:red")
        ax.set_xticks(x, [str(t.sequence) for t in report.tasks], fontsize="small")
        ax.set(xlabel="task (x: moves or final relations segmented wrong)", ylabel="events",
               title=f"Task segmentation: precision {pct(report.event_precision)}, recall {pct(report.event_recall)}")
        ax.legend(loc="upper left", fontsize="small")

    def summary(self, report: ProgramReport) -> list[str]:
        moves = sum(t.moves_correct for t in report.tasks)
        rel = sum(t.relations_correct for t in report.tasks)
        return [f"{report.n_tasks} tasks, {sum(t.n_moves for t in report.tasks)} moves watched",
                f"  events: precision {pct(report.event_precision)}, recall {pct(report.event_recall)}, "
                f"median timing error {fmt(report.timing_error_median_s)} s",
                f"  moves segmented right in {moves}/{report.n_tasks} tasks, final relations in {rel}/{report.n_tasks}",
                f"  segmentation rate {pct(report.segmentation_rate)}; replay success "
                f"{pct(report.success_rate) if report.success_rate is not None else 'not measured (no replay yet)'}"]
