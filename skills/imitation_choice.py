"""Choosing what to imitate: the level and the metric from the demonstration's context (thesis chapter 5, future
work: "the choice of the metric [...] should depend on the context"; issue 12 section 5). Pure numpy.

Section 4.2: "Imitation (and thus the metric) can be defined at very different levels": program level when the
world's state is what the demonstration changed ("the key issue here does not reside on pure gesture imitation [...]
the most important part is the final state"), action level when the demonstration is the movement itself; and
within the action level, the full-arm SMM with the 3D VPT (``im_3D``) when the arm's posture is part of the gesture,
or the free-elbow SMM with the 2D VPT (``im_2D``, Fig. 4.10-4.11) when only the hand's path is. The rules, on the
evidence of one demonstration (:class:`Evidence`):

1. **Objects changed state** (at least one move segmented, :func:`skills.task_program.confirmed_events`, or an
   object seen at the end away from where it was seen at the start, ``displaced``: a move whose release was
   missed still changed the world): the program level.
2. Else **the arm moved** (the hand's displacement from where it started, :func:`displacement`, at least
   ``hand_moved_m``): the action level, with
   * the full arm when **the elbow's pose carries information**: the elbow is lifted (its height over the
     demonstration, :func:`lift`, ranges over at least ``elbow_lift_m``: a raised elbow, which a free-elbow map,
     choosing its own most comfortable elbow, would leave hanging);
   * the free elbow otherwise, and when the elbow was not seen (the 3D VPT needs it).
3. Else **nothing to imitate**.

A caller may override the level or the metric (``level``, ``metric`` of :func:`choose`).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["Level", "ArmMetric", "ChoiceConfig", "Evidence", "Choice", "choose", "displacement", "lift"]


class Level(enum.Enum):
    PROGRAM = "program"
    ACTION = "action"
    NONE = "none"


class ArmMetric(enum.Enum):
    FULL_ARM = "full_arm"  #: the 3D VPT and the full-arm SMM (im_3D)
    FREE_ELBOW = "free_elbow"  #: the 2D VPT and the free-elbow SMM (im_2D)


@dataclass(frozen=True)
class ChoiceConfig:
    """Thresholds [m]: ``hand_moved_m`` the hand's displacement for a movement to imitate (above the hand's position
    noise, a few cm, and below any gesture, tens of cm); ``elbow_lift_m`` the elbow's height range for a lifted
    elbow (a third of the upper arm, ~0.3 m: an elevation of about 50 deg from hanging); ``min_elbow_frames`` frames
    with the elbow seen for its lift to count."""

    hand_moved_m: float = 0.10
    elbow_lift_m: float = 0.10
    min_elbow_frames: int = 10

    def __post_init__(self) -> None:
        for name in ("hand_moved_m", "elbow_lift_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"ChoiceConfig: {name} must be positive and finite, got {v!r}")
        if self.min_elbow_frames < 1:
            raise ValueError(f"ChoiceConfig: min_elbow_frames must be >= 1, got {self.min_elbow_frames!r}")


@dataclass(frozen=True)
class Evidence:
    """What one demonstration showed: ``moves`` objects moved (segmented), ``hand_displacement_m`` (None: the hand
    never seen), ``elbow_lift_m`` (None: the elbow not seen), ``elbow_frames`` the frames it was seen in,
    ``displaced`` objects seen at the end away from where they were at the start."""

    moves: int
    hand_displacement_m: float | None
    elbow_lift_m: float | None
    elbow_frames: int = 0
    displaced: int = 0


@dataclass(frozen=True)
class Choice:
    level: Level
    metric: ArmMetric | None
    reason: str


def displacement(points: Sequence[Sequence[float]] | np.ndarray, start_frames: int = 10,
                 percentile: float = 90.0) -> float | None:
    """How far the points ``(N, D)`` went from where they started: the ``percentile`` of their distances from the
    median of the first ``start_frames`` (robust to a few wrong frames); None for no points. Rows with NaN are
    skipped."""
    p = np.asarray(points, float).reshape(-1, np.shape(points)[-1] if len(points) else 1)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) == 0:
        return None
    start = np.median(p[: max(1, start_frames)], axis=0)
    return float(np.percentile(np.linalg.norm(p - start, axis=1), percentile))


def lift(heights: Sequence[float] | np.ndarray, low: float = 5.0, high: float = 95.0) -> float | None:
    """The range of ``heights`` [m] between the ``low`` and ``high`` percentiles (a few wrong frames do not make a
    lift); None for none. NaN skipped."""
    z = np.asarray(heights, float).ravel()
    z = z[np.isfinite(z)]
    if len(z) == 0:
        return None
    return float(np.percentile(z, high) - np.percentile(z, low))


def choose(e: Evidence, config: ChoiceConfig = ChoiceConfig(), *, level: Level | None = None,
           metric: ArmMetric | None = None) -> Choice:
    """The level and metric for one demonstration (module docstring); ``level``/``metric`` override the rules."""
    c = config
    if level is None:
        if e.moves > 0 or e.displaced > 0:
            level, why = Level.PROGRAM, f"{e.moves} object move(s) segmented, {e.displaced} object(s) displaced"
        elif e.hand_displacement_m is not None and e.hand_displacement_m >= c.hand_moved_m:
            level, why = Level.ACTION, f"no object moved; the hand moved {e.hand_displacement_m:.2f} m"
        else:
            moved = "never seen" if e.hand_displacement_m is None else f"moved {e.hand_displacement_m:.2f} m"
            level, why = Level.NONE, f"no object moved and the hand {moved}"
    else:
        why = "level set by config"
    if level is not Level.ACTION:
        return Choice(level, None, why)
    if metric is not None:
        return Choice(level, metric, f"{why}; metric set by config")
    if e.elbow_lift_m is None or e.elbow_frames < c.min_elbow_frames:
        return Choice(level, ArmMetric.FREE_ELBOW, f"{why}; the elbow not seen (the 3D VPT needs it)")
    if e.elbow_lift_m >= c.elbow_lift_m:
        return Choice(level, ArmMetric.FULL_ARM, f"{why}; the elbow lifted {e.elbow_lift_m:.2f} m")
    return Choice(level, ArmMetric.FREE_ELBOW, f"{why}; the elbow stayed low ({e.elbow_lift_m:.2f} m)")
