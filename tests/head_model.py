"""Test helper: the innate head model's projection, the inverse of :func:`skills.arm_features.eye_rays` (for
drawing synthetic stereo images of head-base points)."""

from __future__ import annotations

import numpy as np

from skills.rotations import rot_y, rot_z
from skills.task_view import HeadGeometry

INNATE = HeadGeometry()


def project(p: np.ndarray, eye: str, angles: tuple[float, float, float, float],
            camera: tuple[float, float, float, float], head: HeadGeometry = INNATE) -> tuple[float, float]:
    """The pixel ``(u, v)`` of head-base point ``p`` [m] in the ``left`` or ``right`` eye, the head at ``angles``
    (pan, tilt, vergence left, vergence right) [rad], intrinsics ``camera`` (fx, fy, cx, cy) [px]."""
    pan, tilt, vl, vr = angles
    fx, fy, cx, cy = camera
    r_pan = rot_z(np.array([-pan]))[0]
    r_h = r_pan @ rot_y(np.array([-tilt]))[0]
    sign, v = (1.0, -vl) if eye == "left" else (-1.0, vr)
    c = r_pan @ np.array([head.eye_offset, 0, 0]) + r_h @ np.array([0, sign * head.baseline / 2, 0])
    r_e = r_h @ rot_z(np.array([v]))[0]
    d = r_e.T @ (np.asarray(p, float) - c)
    return cx - fx * d[1] / d[0], cy - fy * d[2] / d[0]
