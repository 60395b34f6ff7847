"""Where the put-downs land: the robot's own correction of its put-down, learned from seeing where its blocks came
to rest (the program-level replay, thesis section 4.3.3: "foveate on position k, release").

The put-down (``actors.grasper``: the marker servoed over the place at the place's gaze, lowered, let go) leaves the
block a few centimetres from the place, the same way each time (measured in the 20-task program run: a median
+2.7 cm in x, -1.8 cm in y, head-base frame): the block sits in the fingers off the marker's point, and opening the
hand pushes it. The next move's near-space map (section 3.1.1, median error 0.8 cm) sees where the block lies; the
miss is that position less the place asked for. Later put-downs aim at the place less the median miss.

Pure functions on numpy arrays (head-base frame, metres); no transport."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def task_frame(head_base_xyz: Sequence[float]) -> tuple[float, float, float]:
    """A near-space map point (:func:`skills.stereo.head_base_point`: Table A.1's head base, x forward, y right,
    z down) in the frame of the task's places (:mod:`skills.task_view`: the same origin, x forward, y left, z up)
    [m]: a half turn about x."""
    x, y, z = (float(c) for c in head_base_xyz)
    return x, -y, -z


def put_miss(seen_xyz: Sequence[float], place: Sequence[float], max_miss_m: float) -> tuple[float, float] | None:
    """The put-down's miss ``(dx, dy)`` [m]: where the block was seen (3,) less the place asked for (3,), both in
    the task's frame (:func:`task_frame`), in the table's plane (x, y; the height is the table's either way). None
    when it is farther than ``max_miss_m``: the block was pushed or knocked after it was let go, which says
    nothing of the put-down."""
    d = np.asarray(seen_xyz, float)[:2] - np.asarray(place, float)[:2]
    if not np.all(np.isfinite(d)) or float(np.linalg.norm(d)) > max_miss_m:
        return None
    return float(d[0]), float(d[1])


def aim(place: Sequence[float], misses: Sequence[Sequence[float]]) -> tuple[float, float, float]:
    """Where to put a block down for it to land at ``place`` (3,) [m]: the place less the median of the misses
    ``(N, 2)`` so far, per axis (the median: one block nudged by the retreat does not move the aim). No miss yet:
    the place itself."""
    p = np.asarray(place, float).reshape(3)
    if len(misses) == 0:
        return float(p[0]), float(p[1]), float(p[2])
    bias = np.median(np.asarray(misses, float).reshape(-1, 2), axis=0)
    return float(p[0] - bias[0]), float(p[1] - bias[1]), float(p[2])
