"""``program``: program-level imitation of block-moving tasks (thesis sections 4.2 and 4.3.3, Figs. 4.5-4.6).

One run of the ``program`` config: the robot babbles (its arm-head maps), then the caregiver has the demonstrator
move the three blocks of the ``blocks_reach`` scene in ``--trials`` random tasks (default 20) of 2-4 moves each,
from place to place on a row of four within the robot's grasp; the robot watches with its own eyes and segments
each task into grasp and release events and a chain of world states (the blocks' metric positions and their spatial
relations); then the blocks are put back and the robot replays the task with its stage-2 grasp (step 5 of section
4.2's algorithm). The task evaluator scores the segmentation against the script: event precision and recall
(matched by object and kind within 1 s), the timing error, whether the moves (which block, in which order) and the
final relations are the script's; and the replay against the demonstration, from the blocks' true places: the final
relations the demonstration's and every block within 5 cm of where the demonstration left it (``success_rate``;
issue 12's target: >= 90 %).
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


class ReplayResult(Report):
    sequence: int
    success: bool
    relations_correct: bool
    max_error_m: float
    tolerance_m: float
    errors_m: list[dict[str, Any]] = []
    relations: list[str] = []
    placed: int
    moves: int


class ProgramReport(Report):
    tasks: list[TaskResult]
    n_tasks: int
    event_precision: float | None = None
    event_recall: float | None = None
    timing_error_median_s: float | None = None
    segmentation_rate: float | None = None
    success_rate: float | None = None  #: the replay's (None: not replayed)
    replays: list[ReplayResult] = []
    success_rate_segmented_right: float | None = None
    moves_placed: int | None = None
    moves: int | None = None
    max_error_median_m: float | None = None


@register
class Program(Experiment[ProgramReport]):
    name = "program"
    description = "program-level imitation: segment block-moving tasks into events and states, replay them (4.3.3)"
    reporter = "task_evaluator"
    report = ProgramReport
    config = "program"
    all_stages = True  # babble, then watch and replay
    default_trials = 20
    seconds_per_trial = 300.0  # a task of 4 moves is 24.6 s of sim time, and its replay about a minute per move

    # the learner as the config has it (stop "learned": done once its maps meet the stage's gate), not the runner's
    # fixed budget (the watch-only config has no learner)
    learner_budget = False

    def overrides(self, trials: int) -> dict[str, dict[str, Any]]:
        return {"task_teacher": {"tasks": max(1, trials)}}

    def plot(self, fig: Any, report: ProgramReport) -> None:
        if report.replays:
            ax, bx = fig.subplots(2, 1, sharex=True)
        else:
            ax, bx = fig.subplots(), None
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
        if bx is None:
            return
        by_seq = {r.sequence: r for r in report.replays}
        rs = [by_seq.get(t.sequence) for t in report.tasks]
        bx.bar(x - 0.2, [t.n_moves for t in report.tasks], 0.4, label="moves shown", color="0.6")
        bx.bar(x + 0.2, [0 if r is None else r.placed for r in rs], 0.4, label="moves placed by the robot",
               color="tab:blue")
        for i, r in enumerate(rs):
            if r is not None:
                bx.annotate("ok" if r.success else f"{100 * r.max_error_m:.0f}", (i, max(r.moves, r.placed) + 0.2),
                            ha="center", fontsize="x-small", color="tab:green" if r.success else "tab:red")
        bx.set_ylim(0, max(t.n_moves for t in report.tasks) + 1.0)  # room for the labels
        bx.set_xticks(x, [str(t.sequence) for t in report.tasks], fontsize="small")
        bx.set(xlabel="task (ok: replayed; else the worst block's error [cm])", ylabel="moves",
               title=f"Replay: success {pct(report.success_rate)} (relations and every block within 5 cm)")
        bx.legend(loc="upper left", fontsize="small")

    def summary(self, report: ProgramReport) -> list[str]:
        moves = sum(t.moves_correct for t in report.tasks)
        rel = sum(t.relations_correct for t in report.tasks)
        return [f"{report.n_tasks} tasks, {sum(t.n_moves for t in report.tasks)} moves watched",
                f"  events: precision {pct(report.event_precision)}, recall {pct(report.event_recall)}, "
                f"median timing error {fmt(report.timing_error_median_s)} s",
                f"  moves segmented right in {moves}/{report.n_tasks} tasks, final relations in {rel}/{report.n_tasks}",
                f"  segmentation rate {pct(report.segmentation_rate)}; replay success "
                f"{pct(report.success_rate) if report.success_rate is not None else 'not measured (no replay)'}"
                + ("" if report.moves is None else f", {report.moves_placed}/{report.moves} moves placed, median worst "
                   f"block {fmt(None if report.max_error_median_m is None else 100 * report.max_error_median_m)} cm")]
