"""``fig-4.9`` and ``fig-4.10``: action-level imitation of arm gestures (thesis sections 4.1-4.3.2, Figs. 4.9-4.10).

One run of the ``gestures`` config: the robot learns its arm maps by babbling (stage "learn"), then the caregiver
sends the demonstrator out of view (the robot learns the empty scene) and has it play ``wave``, ``point``,
``arm_trajectory`` and the two new ``circle`` and ``reach_up`` at 180, 150 and 210 deg about the table; the robot
imitates each live with its own arm:

* ``fig-4.9``: the 3D VPT and the full-arm SMM (the metric ``im_3D``): hand and elbow should both match;
* ``fig-4.10``: the 2D VPT (eq. 4.3) and the free-elbow SMM (``im_2D``): the hand matches in the image plane, the
  elbow is free (the thesis: "there are differences in the configuration of the elbow").

The evaluator compares the robot's hand and elbow with the demonstrator's from the truth, both relative to their
right shoulders in their own body frames, the demonstrator's scaled by the ratio of the arms' lengths, at the lag
that best aligns them. Targets (issue 12): hand <= 3 cm and elbow <= 5 cm RMS over the gesture (3D); for the 2D
VPT the hand <= 3 cm in the image plane. The thesis' own check is visual (the overlay of Fig. 4.9): the plot draws
it, the robot's arm on the demonstrator's at six instants of each gesture.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from experiments.base import Experiment, Report, fmt, register


class GestureResult(Report):
    sequence: int
    name: str
    azimuth_deg: float
    im_3d: float | None = None  #: [m s] the integral of the summed hand and elbow distances (3D VPT)
    im_2d: float | None = None  #: [m s] the same with the 2D VPT
    hand_rms_cm: float
    elbow_rms_cm: float
    hand_rms_2d_cm: float
    elbow_rms_2d_cm: float
    lag_s: float
    frames: int
    missing: int
    overlay: list[list[list[float]]] | None = None  #: (K, 4, 3) [m] in B: robot elbow, hand; demonstrator's


class ImitationReport(Report):
    vpt: str  #: 3d | 2d
    gestures: list[GestureResult]


def _summary(report: ImitationReport) -> list[str]:
    """At most 6 lines: one per gesture (its places together), then the medians."""
    lines = [f"{len(report.gestures)} gestures imitated with the {report.vpt.upper()} VPT (RMS, scale-normalised):"]
    for name in dict.fromkeys(g.name for g in report.gestures):
        gs = [g for g in report.gestures if g.name == name]

        def span(values: list[float]) -> str:
            return f"{fmt(min(values))}-{fmt(max(values))}" if len(values) > 1 else fmt(values[0])

        seen = sum(g.frames for g in gs)
        lines.append(f"  {name} at {', '.join(f'{g.azimuth_deg:.0f}' for g in gs)} deg: hand "
                     f"{span([g.hand_rms_cm for g in gs])} cm (frontal plane {span([g.hand_rms_2d_cm for g in gs])}), "
                     f"elbow {span([g.elbow_rms_cm for g in gs])} cm, lag {span([g.lag_s for g in gs])} s, "
                     f"{seen} of {seen + sum(g.missing for g in gs)} frames seen")
    if report.gestures:
        lines.append(f"  median: hand {fmt(float(np.median([g.hand_rms_cm for g in report.gestures])))} cm, elbow "
                     f"{fmt(float(np.median([g.elbow_rms_cm for g in report.gestures])))} cm "
                     "(targets: hand <= 3, elbow <= 5)")
    return lines[:6]


def _plot(fig: Any, report: ImitationReport, two_d: bool) -> None:
    at = [g for g in report.gestures if g.overlay and g.azimuth_deg == 180.0] or \
        [g for g in report.gestures if g.overlay]
    if at:
        grid = fig.add_gridspec(2, max(len(at), 1), height_ratios=(1.2, 1.0))
        ax = fig.add_subplot(grid[0, :])
        _overlay(fig, grid, at, two_d)
    else:
        ax = fig.subplots()
    labels = [f"{g.name}\n{g.azimuth_deg:.0f}" for g in report.gestures]
    x = np.arange(len(labels))
    hand = [g.hand_rms_2d_cm if two_d else g.hand_rms_cm for g in report.gestures]
    elbow = [g.elbow_rms_2d_cm if two_d else g.elbow_rms_cm for g in report.gestures]
    ax.bar(x - 0.2, hand, 0.38, label="hand RMS" + (" (image plane)" if two_d else ""))
    ax.bar(x + 0.2, elbow, 0.38, color="tab:orange", label="elbow RMS" + (" (image plane)" if two_d else ""))
    ax.axhline(3.0, color="tab:blue", ls="--", lw=0.8, label="target, hand")
    if not two_d:
        ax.axhline(5.0, color="tab:orange", ls="--", lw=0.8, label="target, elbow")
    ax.set_xticks(x, labels, fontsize="small")
    ax.set(ylabel="cm", title=f"Gesture imitation, {report.vpt.upper()} VPT (scale-normalised, best lag)")
    ax.legend(loc="upper right", fontsize="small")


def _overlay(fig: Any, grid: Any, gestures: list[GestureResult], two_d: bool) -> None:
    """The thesis' Fig. 4.9 check: the robot's arm (blue) on the demonstrator's (orange, scaled to the robot's arm)
    at a few instants of each gesture, in the frontal plane of B (y left, z up; the shoulder at the origin)."""
    for i, g in enumerate(gestures):
        ax = fig.add_subplot(grid[1, i])
        for k, (re, rh, de, dh) in enumerate(np.asarray(g.overlay)):
            a = 0.35 + 0.65 * k / max(1, len(g.overlay) - 1)
            ax.plot([0, de[1], dh[1]], [0, de[2], dh[2]], color="tab:orange", alpha=a, lw=2.5)
            ax.plot([0, re[1], rh[1]], [0, re[2], rh[2]], color="tab:blue", alpha=a, lw=1.2, marker=".")
        ax.set_aspect("equal")
        ax.set_title(f"{g.name} {g.azimuth_deg:.0f}", fontsize="small")
        ax.tick_params(labelsize="x-small")
        if i == 0:
            ax.set_ylabel("z [m] (demonstrator: orange)", fontsize="x-small")


@register
class Fig49(Experiment[ImitationReport]):
    name = "fig-4.9"
    description = "action-level imitation with the 3D VPT and the full-arm SMM (Fig. 4.9, 4.1.1, 4.3.2)"
    reporter = "evaluator"
    report = ImitationReport
    config = "gestures"
    all_stages = True
    default_trials = 1
    seconds_per_trial = 1200.0  # the learning stage and fifteen gestures
    figsize = (11.0, 7.0)

    def overrides(self, trials: int) -> dict[str, dict[str, Any]]:
        return {"learner": {"stop": "learned", "body_maps": True}, "imitator": {"vpt": "3d"},
                "gesture_teacher": {"repeats": max(1, trials)}}

    def plot(self, fig: Any, report: ImitationReport) -> None:
        _plot(fig, report, two_d=False)

    def summary(self, report: ImitationReport) -> list[str]:
        return _summary(report)


@register
class Fig410(Fig49):
    name = "fig-4.10"
    description = "action-level imitation with the 2D VPT and the free-elbow SMM (Fig. 4.10, 4.1.2, 4.3.2)"

    def overrides(self, trials: int) -> dict[str, dict[str, Any]]:
        return {"learner": {"stop": "learned", "body_maps": True}, "imitator": {"vpt": "2d"},
                "gesture_teacher": {"repeats": max(1, trials)}}

    def plot(self, fig: Any, report: ImitationReport) -> None:
        _plot(fig, report, two_d=True)
