"""``metric-choice``: choosing what to imitate from the context (thesis chapter 5's future work; issue 12 section 5).

One run of the ``metric_choice`` config: the caregiver shows a mixed set in a shuffled order, block-moving tasks
(``--trials`` of them, default 8) and the gestures ``hover_left`` (the hand sweeps over the table: the free elbow)
and ``lift_left`` (the arm raised to the side: the full arm) at three places; after each the robot chooses the
level (program, action, or nothing) and, at the action level, the metric (full arm or free elbow) from what it saw
(:mod:`skills.imitation_choice`: objects moved; the hand moved; the elbow lifted). The task evaluator compares each
choice with the demonstration's intent. Target (issue 12): ``accuracy`` >= 0.95.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from experiments.base import Experiment, Report, fmt, pct, register


class ChoiceResult(Report):
    sequence: int
    shown: str
    level: str
    metric: str | None = None
    intended_level: str
    intended_metric: str | None = None
    correct: bool
    reason: str
    moves: int
    displaced: int = 0
    hand_displacement_m: float | None = None
    elbow_lift_m: float | None = None
    elbow_frames: int = 0


class ChoiceReport(Report):
    demonstrations: list[ChoiceResult]
    n: int
    accuracy: float | None = None
    level_accuracy: float | None = None
    metric_accuracy: float | None = None


@register
class MetricChoice(Experiment[ChoiceReport]):
    name = "metric-choice"
    description = "choose the imitation level and metric from the demonstration's context (chapter 5, issue 12)"
    reporter = "task_evaluator"
    report = ChoiceReport
    config = "metric_choice"
    default_trials = 8
    seconds_per_trial = 90.0  # a task of up to 3 moves, and the gestures spread among them

    def overrides(self, trials: int) -> dict[str, dict[str, Any]]:
        return {"task_teacher": {"tasks": max(1, trials)}}

    def plot(self, fig: Any, report: ChoiceReport) -> None:
        ax1, ax2 = fig.subplots(1, 2)
        palette = iter(["tab:orange", "tab:purple", "tab:red", "tab:brown", "tab:pink", "tab:olive"])
        colours = {"task": "tab:green"}
        for d in report.demonstrations:
            if d.shown not in colours:
                colours[d.shown] = next(palette, "tab:gray")
            c = colours[d.shown]
            marker = "o" if d.correct else "x"
            ax1.scatter(d.moves + d.displaced + np.random.default_rng(d.sequence).uniform(-0.15, 0.15),
                        d.hand_displacement_m or 0.0, color=c, marker=marker)
            if d.elbow_lift_m is not None:
                ax2.scatter(d.hand_displacement_m or 0.0, d.elbow_lift_m, color=c, marker=marker)
        for name, c in colours.items():
            ax1.scatter([], [], color=c, label=name)
        ax1.set(xlabel="object moves segmented + objects displaced", ylabel="hand displacement [m]", title="level")
        ax2.set(xlabel="hand displacement [m]", ylabel="elbow lift [m]", title="metric (action level)")
        ax1.legend(fontsize="small")
        fig.suptitle(f"Choosing what to imitate: {pct(report.accuracy)} as intended (x: wrong)")

    def summary(self, report: ChoiceReport) -> list[str]:
        lines = [f"{report.n} demonstrations: chosen as intended {pct(report.accuracy)} (target >= 95 %); level "
                 f"{pct(report.level_accuracy)}, metric at the action level {pct(report.metric_accuracy)}"]
        for shown in dict.fromkeys(d.shown for d in report.demonstrations):
            ds = [d for d in report.demonstrations if d.shown == shown]
            chosen = ", ".join(sorted({d.level + (f"/{d.metric}" if d.metric else "") for d in ds}))
            lines.append(f"  {shown}: {sum(d.correct for d in ds)}/{len(ds)} right (chose {chosen}; elbow lift "
                         f"{fmt(min((d.elbow_lift_m for d in ds if d.elbow_lift_m is not None), default=None))}-"
                         f"{fmt(max((d.elbow_lift_m for d in ds if d.elbow_lift_m is not None), default=None))} m)")
        return lines[:6]
