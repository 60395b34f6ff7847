"""Stereo features and vergence geometry (thesis sections 3.1.1 and 3.1.3).

Visual features for closed-loop grasping (3.1.3) are built from the same blob seen by both eyes:
``y = [(u_l + u_r)/2, (v_l + v_r)/2, u_l - u_r]`` in pixels (mean image position plus horizontal disparity).

Vergence distance (3.1.1, symmetric vergence): ``d = (b/2) tan(psi)``, where ``b`` is the interocular distance
and ``psi`` is the angle between each eye's optical axis and the **baseline** (figure 3.1). Eyes looking
straight ahead (parallel) have ``psi = pi/2`` (d = inf); with the usual inward vergence angle ``phi`` measured
from straight ahead, ``psi = pi/2 - phi`` and ``d = (b/2) / tan(phi)``.

Head frame used here: origin midway between the eyes, ``x`` forward, ``y`` to the left, ``z`` up; left eye at
``(0, +b/2, 0)``, right eye at ``(0, -b/2, 0)``; pan angles are positive to the left (about ``+z``). The thesis'
``x = d cos psi, y = d sin psi`` refers to its figure's own frame and is not used. Metres and radians.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np


class _HasCentroid(Protocol):
    u: float
    v: float


def stereo_features(blob_left: _HasCentroid | None, blob_right: _HasCentroid | None) -> np.ndarray | None:
    """``[(u_l+u_r)/2, (v_l+v_r)/2, u_l-u_r]`` (3,) float, pixels (section 3.1.3); None if either blob is lost.

    ``blob_left``/``blob_right``: anything with centroid ``u``, ``v`` in pixels (e.g. ``skills.blobs.Blob``).
    """
    if blob_left is None or blob_right is None:
        return None
    ul, vl, ur, vr = float(blob_left.u), float(blob_left.v), float(blob_right.u), float(blob_right.v)
    return np.array([(ul + ur) / 2.0, (vl + vr) / 2.0, ul - ur], dtype=float)


def psi_from_vergence(vergence_from_forward_rad: float) -> float:
    """Thesis angle psi (optical axis to baseline) from the inward vergence angle phi from straight ahead."""
    return math.pi / 2.0 - vergence_from_forward_rad


def vergence_distance(baseline_m: float, psi_rad: float) -> float:
    """Distance ``d = (b/2) tan(psi)`` to the fixated point (section 3.1.1), metres.

    ``baseline_m``: interocular distance b > 0, metres. ``psi_rad``: angle between the optical axis and the
    baseline, radians, in (0, pi/2]; pi/2 (parallel eyes) gives ``inf``.
    """
    if baseline_m <= 0.0:
        raise ValueError(f"baseline must be positive, got {baseline_m}")
    if not 0.0 < psi_rad <= math.pi / 2.0:
        raise ValueError(f"psi must be in (0, pi/2], got {psi_rad}")
    if math.pi / 2.0 - psi_rad < 1e-12:
        return math.inf
    return 0.5 * baseline_m * math.tan(psi_rad)


def vergence_for_distance(baseline_m: float, distance_m: float) -> float:
    """Inverse geometry: inward vergence angle from straight ahead, ``atan((b/2)/D)``, radians (each eye)."""
    if baseline_m <= 0.0 or distance_m <= 0.0:
        raise ValueError("baseline and distance must be positive")
    return math.atan2(0.5 * baseline_m, distance_m)


def triangulate_gaze(baseline_m: float, pan_left_rad: float, pan_right_rad: float) -> tuple[float, float, float]:
    """Intersection ``(x, y, z)`` (head frame, metres, z = 0) of the two eyes' optical axes in the horizontal plane.

    ``pan_left_rad``/``pan_right_rad``: each eye's pan from straight ahead, positive to the left. Converging eyes
    have ``pan_left < pan_right``. Raises ValueError when the axes do not meet in front of the eyes.
    """
    if baseline_m <= 0.0:
        raise ValueError(f"baseline must be positive, got {baseline_m}")
    # Left eye ray (0, b/2) + t (cos a_l, sin a_l); right (0, -b/2) + s (cos a_r, sin a_r). By the law of sines
    # the left range is t = b cos(a_r) / sin(a_r - a_l).
    denom = math.sin(pan_right_rad - pan_left_rad)
    if denom <= 1e-12:
        raise ValueError("optical axes are parallel or diverging: no fixation point in front")
    t = baseline_m * math.cos(pan_right_rad) / denom
    x = t * math.cos(pan_left_rad)
    y = 0.5 * baseline_m + t * math.sin(pan_left_rad)
    if x <= 0.0:
        raise ValueError("optical axes meet behind the eyes")
    return (x, y, 0.0)


def fixation_point_head(baseline_m: float, vergence_from_forward_rad: float) -> tuple[float, float, float]:
    """Fixation point ``(x, y, z)`` in the head frame (metres) for symmetric vergence.

    ``vergence_from_forward_rad``: each eye's inward rotation phi from straight ahead, in (0, pi/2). The point
    lies on the midline at ``x = vergence_distance(b, pi/2 - phi)``, i.e. ``(d, 0, 0)``.
    """
    if not 0.0 < vergence_from_forward_rad < math.pi / 2.0:
        raise ValueError(f"symmetric vergence must be in (0, pi/2), got {vergence_from_forward_rad}")
    d = vergence_distance(baseline_m, psi_from_vergence(vergence_from_forward_rad))
    return (d, 0.0, 0.0)


def hand_direction(pan: float, tilt: float, u_mean: float, v_mean: float,
                   fx: float, fy: float, cx: float, cy: float) -> tuple[float, float]:
    """The direction of an imaged point from the head base, ``I = (az, el)`` [rad]: the gaze plus the point's
    angular offset in the image, ``az = pan + atan((u - cx)/fx)``, ``el = tilt - atan((v - cy)/fy)``.

    ``u_mean, v_mean`` [px]: the point's mean position over both eyes (the first two stereo features); pan
    positive to the robot's right, tilt positive up, ``v`` down. It is the thesis' "image position of the
    wrist" (section 2.3.3) made independent of where the eyes look: while they foveate the hand it is the gaze,
    and a fixed head would give the image coordinates times ``1/f``. The additive form ignores the small
    coupling of pan and tilt away from the image centre; the learned maps absorb it."""
    return (pan + math.atan2(u_mean - cx, fx), tilt - math.atan2(v_mean - cy, fy))


def head_base_point(pan: float, tilt: float, p_head: tuple[float, float, float] | np.ndarray,
                    tilt_offset_m: float = 0.15) -> np.ndarray:
    """A point of the cyclopean eye frame (``head``: Table A.1 frame 2, gaze +x) in the head base (frame 0, fixed
    to the torso: x forward, y right, z down) [m], through the head's two rows of Table A.1 (MDH):
    ``T_0_2 = Rz(pan) Rx(-90 deg) Tx(a_1) Rz(tilt)``, ``a_1`` = ``tilt_offset_m`` (the tilt axis 15 cm in front
    of the pan axis). The head's own geometry, as the baseline ``b`` is for the vergence distance: what the
    thesis' ego-centric coordinates ``x = d cos psi, y = d sin psi`` (section 3.1.1) need."""
    cp, sp, ct, st = math.cos(pan), math.sin(pan), math.cos(tilt), math.sin(tilt)
    x, y, z = (float(c) for c in p_head)
    # Rz(tilt) then Tx(a1): in frame 1' (before Rx(-90)): (a1 + ct x - st y, st x + ct y, z)
    x1, y1, z1 = tilt_offset_m + ct * x - st * y, st * x + ct * y, z
    # Rx(-90 deg): (x, y, z) -> (x, z, -y)
    x0, y0, z0 = x1, z1, -y1
    return np.array([cp * x0 - sp * y0, sp * x0 + cp * y0, z0])
