"""Full-arm SMM features from what the eyes see (Lopes 2006, section 2.1.1, Table 2.1). Pure numpy.

The full-arm SMM (``skills.arm_smm.SequentialSMM``) maps the shoulder-centred elbow and wrist positions to the arm
joints. The robot gets those positions from its eyes:

* the elbow: a cyan marker sphere on the elbow (link ``arm_4``, on the elbow axis; segmented with :data:`CYAN`,
  a hue no scene object uses); the wrist: the green hand marker (``skills.blobs.GREEN``);
* 3-D positions by :func:`triangulate` from the two eyes' pixels and the head's own joint angles, with an innate
  head model (below);
* the shoulder, which carries no marker: it does not move relative to the head, and every point fixed to the
  upper arm moves on a sphere around it, so :func:`fit_sphere_centre` of the elbow positions seen while babbling
  gives the shoulder (and the radius, about the upper-arm length ``l1``);
* :func:`full_arm_features` assembles ``[elbow - shoulder, wrist - shoulder]`` (``skills.arm_smm.arm_features``).

Innate head model (:func:`triangulate`). Head-base frame: origin on the pan axis at the height of the tilt axis,
``x`` forward (the gaze at pan = tilt = 0), ``y`` to the robot's left, ``z`` up; metres, radians.

* Head rotation ``R_h = Rz(-pan) Ry(-tilt)``: positive pan turns the gaze to the robot's right, positive tilt up.
* The tilt axis is ``eye_offset`` in front of the pan axis (the Medusa head: 0.15 m, Table A.1's ``a_1``; the
  default 0 puts both eyes on a baseline through the pan/tilt centre); the eye centres lie on the tilt axis
  (horizontal), at ``+b/2`` (left eye) and ``-b/2`` (right eye) along the head's ``y``:
  ``c_e = Rz(-pan) [eye_offset, 0, 0] + R_h [0, +-b/2, 0]``.
* Each eye turns about the head's ``z`` by its vergence, positive inward: ``R_left = R_h Rz(-v_left)``,
  ``R_right = R_h Rz(+v_right)``.
* Camera: ``x`` the optical axis, image ``u`` to the right (``-y``), ``v`` down (``-z``); pixel ``(u, v)`` is the
  ray ``R_e [1, -(u - cx) / fx, -(v - cy) / fy]`` from ``c_e``.
* The point is the midpoint of the shortest segment between the two rays.

With ``eye_offset`` = the real tilt-axis offset (0.15 m) this is the simulated head exactly (its optical centres
are on the tilt and vergence axes). Ignoring it (``eye_offset = 0``) shifts every point by about
``Rz(-pan) [0.15, 0, 0]``, i.e. by ~15 cm: the pan/tilt centre is NOT a good approximation of the eye centres.
"""

from __future__ import annotations

import numpy as np

from skills.arm_smm import arm_features
from skills.blobs import CYAN
from skills.rotations import rot_y as _ry
from skills.rotations import rot_z as _rz

__all__ = ["CYAN", "fit_sphere_centre", "fixating_gaze", "full_arm_features", "project", "triangulate"]
"""The elbow marker's colour (pure cyan, OpenCV hue 90): between ``skills.blobs.GREEN`` (45-75) and ``BLUE``
(105-130), so neither the hand marker, the blue-grey arm nor any scene object (red, yellow, blue, magenta) falls
in it."""




def eye_rays(
    pan, tilt, vergence_left, vergence_right, uv_left, uv_right, fx: float, fy: float, cx: float, cy: float,
    baseline: float, *, eye_offset: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rays of the innate head model (module docstring): ``(c_left, d_left, c_right, d_right)``, eye centres and
    unit directions in the head-base frame, each ``(N, 3)``. Angles scalars or ``(N,)`` rad; ``uv_*`` ``(2,)`` or
    ``(N, 2)`` pixels; ``fx, fy, cx, cy`` pixels; ``baseline``, ``eye_offset`` m."""
    uv_l, uv_r = np.atleast_2d(np.asarray(uv_left, float)), np.atleast_2d(np.asarray(uv_right, float))
    n = max(len(uv_l), len(uv_r), *(np.size(a) for a in (pan, tilt, vergence_left, vergence_right)))
    pan, tilt, vl, vr = (np.broadcast_to(np.asarray(a, float).ravel(), (n,))
                         for a in (pan, tilt, vergence_left, vergence_right))
    uv_l, uv_r = np.broadcast_to(uv_l, (n, 2)), np.broadcast_to(uv_r, (n, 2))
    r_pan = _rz(-pan)
    r_h = r_pan @ _ry(-tilt)
    centre = r_pan @ np.array([eye_offset, 0.0, 0.0])
    out = []
    for sign, v, uv in ((1.0, -vl, uv_l), (-1.0, vr, uv_r)):
        c = centre + r_h @ np.array([0.0, sign * baseline / 2.0, 0.0])
        ray = np.stack([np.ones(n), -(uv[:, 0] - cx) / fx, -(uv[:, 1] - cy) / fy], -1)
        d = np.einsum("nij,nj->ni", r_h @ _rz(v), ray)
        out += [c, d / np.linalg.norm(d, axis=1, keepdims=True)]
    return out[0], out[1], out[2], out[3]


def up_in_eye(pan: float, tilt: float, vergence: float, eye: str = "left") -> np.ndarray:
    """The world's vertical (the head base's z) in an eye's image coordinates, ``(3,)`` unit: x along ``u``
    (right), y along ``v`` (down), z along the optical axis, :mod:`skills.vpt`'s camera frame. From the head's own
    angles [rad] by the innate head model (module docstring; the head base is upright): what the robot knows of
    gravity in its eye without seeing anything."""
    if eye not in ("left", "right"):
        raise ValueError(f"eye is 'left' or 'right', not {eye!r}")
    r_e = _rz(-float(pan)) @ _ry(-float(tilt)) @ _rz(-float(vergence) if eye == "left" else float(vergence))
    x, y, z = r_e.T @ np.array([0.0, 0.0, 1.0])
    return np.array([-y, -z, x])


def closest_point(c1: np.ndarray, d1: np.ndarray, c2: np.ndarray, d2: np.ndarray) -> np.ndarray:
    """Midpoint of the shortest segment between the lines ``c1 + s d1`` and ``c2 + t d2`` (all ``(N, 3)``) ->
    ``(N, 3)``. Parallel lines (no unique answer) give NaN."""
    w = c1 - c2
    a, b, c = (d1 * d1).sum(1), (d1 * d2).sum(1), (d2 * d2).sum(1)
    d, e = (d1 * w).sum(1), (d2 * w).sum(1)
    den = a * c - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(den > 1e-15 * a * c, (b * e - c * d) / den, np.nan)
        t = np.where(den > 1e-15 * a * c, (a * e - b * d) / den, np.nan)
    return 0.5 * ((c1 + s[:, None] * d1) + (c2 + t[:, None] * d2))


def triangulate(
    pan, tilt, vergence_left, vergence_right, uv_left, uv_right, fx: float, fy: float, cx: float, cy: float,
    baseline: float, *, eye_offset: float = 0.0,
) -> np.ndarray:
    """3-D point [m] in the head-base frame (x forward, y left, z up) seen at pixel ``uv_left`` by the left eye and
    ``uv_right`` by the right eye, with the head at ``pan``, ``tilt`` and the eyes at ``vergence_left``,
    ``vergence_right`` (rad; positive pan right, tilt up, vergence inward), intrinsics ``fx, fy, cx, cy`` (pixels;
    ``u`` right, ``v`` down) and eye ``baseline`` [m]; ``eye_offset`` [m]: the tilt axis in front of the pan axis
    (module docstring). Scalars / ``(2,)`` pixels give ``(3,)``; ``(N,)`` angles or ``(N, 2)`` pixels ``(N, 3)``."""
    single = all(np.ndim(a) == 0 for a in (pan, tilt, vergence_left, vergence_right)) and \
        np.ndim(uv_left) == 1 and np.ndim(uv_right) == 1
    p = closest_point(*eye_rays(pan, tilt, vergence_left, vergence_right, uv_left, uv_right, fx, fy, cx, cy,
                                baseline, eye_offset=eye_offset))
    return p[0] if single else p


def project(
    point, pan: float, tilt: float, vergence_left: float, vergence_right: float, fx: float, fy: float, cx: float,
    cy: float, baseline: float, *, eye_offset: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Where a head-base point ``(3,)`` [m] is imaged, ``(uv_left, uv_right)`` ``(2,)`` each [px]: the inverse of
    :func:`triangulate` through the same innate head model (:func:`eye_rays`), for the head's own angles [rad].
    A point behind an eye gives NaN for that eye."""
    p = np.asarray(point, float).reshape(3)
    r_pan = _rz(-pan)
    r_h = r_pan @ _ry(-tilt)
    centre = r_pan @ np.array([eye_offset, 0.0, 0.0])
    out = []
    for sign, v in ((1.0, -vergence_left), (-1.0, vergence_right)):
        c = centre + r_h @ np.array([0.0, sign * baseline / 2.0, 0.0])
        d = (r_h @ _rz(v)).T @ (p - c)  # the ray in the eye's frame: (1, -(u - cx)/fx, -(v - cy)/fy) scaled
        if d[0] <= 1e-9:
            out.append(np.full(2, np.nan))
            continue
        out.append(np.array([cx - fx * d[1] / d[0], cy - fy * d[2] / d[0]]))
    return out[0], out[1]


def fixating_gaze(point, baseline: float, *, eye_offset: float = 0.0, iterations: int = 20,
                  ) -> tuple[float, float, float]:
    """The gaze ``(pan, tilt, vergence)`` [rad] that fixates a head-base point ``(3,)`` [m] with symmetric
    vergence (both eyes turned in by ``vergence``): the point on both optical axes, at both image centres. What
    the eyes need to "foveate on position k" of a task (thesis section 4.3.3) that no object marks: the innate
    head model's inverse (:func:`project`), by Newton steps from the point's direction. Raises ValueError for a
    point the eyes cannot fixate (behind them, or no convergence)."""
    p = np.asarray(point, float).reshape(3)

    def residual(g: np.ndarray) -> np.ndarray:
        uv_l, uv_r = project(p, g[0], g[1], g[2], g[2], 1.0, 1.0, 0.0, 0.0, baseline, eye_offset=eye_offset)
        return np.concatenate([uv_l, uv_r])  # tangents of the point's angles off each optical axis

    if p[0] <= eye_offset:
        raise ValueError(f"point {p.tolist()} is behind the eyes: no gaze fixates it")
    g = np.array([float(np.arctan2(-p[1], p[0])), float(np.arctan2(p[2], np.linalg.norm(p[:2]))),
                  float(np.arctan2(baseline / 2.0, max(np.linalg.norm(p) - eye_offset, 1e-3)))])
    for _ in range(iterations):
        r = residual(g)
        if not np.all(np.isfinite(r)):
            raise ValueError(f"point {p.tolist()} is behind the eyes: no gaze fixates it")
        if np.max(np.abs(r)) < 1e-10:
            break
        J = np.empty((4, 3))
        for k in range(3):
            dg = np.zeros(3)
            dg[k] = 1e-6
            J[:, k] = (residual(g + dg) - r) / 1e-6
        g = g - np.linalg.lstsq(J, r, rcond=None)[0]
    if not np.max(np.abs(residual(g))) < 1e-6:
        raise ValueError(f"no gaze fixates point {p.tolist()} (Newton did not converge)")
    return float(g[0]), float(g[1]), float(g[2])


def fit_sphere_centre(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares sphere through ``points (N, 3)`` (N >= 4, not coplanar): ``(centre (3,), radius)``.

    Algebraic fit ``|p|^2 = 2 c.p + k`` (linear in ``c`` and ``k = r^2 - |c|^2``), refined by Gauss-Newton on the
    geometric residuals ``|p - c| - r``. Used to find the shoulder as the centre of the sphere on which the elbow
    marker moves (radius ~ the upper arm)."""
    p = np.atleast_2d(np.asarray(points, float))
    if p.shape[0] < 4 or p.shape[1] != 3:
        raise ValueError(f"need (N >= 4, 3) points, got {p.shape}")
    a = np.concatenate([2.0 * p, np.ones((len(p), 1))], axis=1)
    sol, *_ = np.linalg.lstsq(a, (p * p).sum(1), rcond=None)
    c = sol[:3]
    r = float(np.sqrt(max(sol[3] + c @ c, 0.0)))
    for _ in range(10):  # geometric refinement (converges in a few steps from the algebraic start)
        diff = p - c
        dist = np.linalg.norm(diff, axis=1)
        jac = np.concatenate([-diff / dist[:, None], -np.ones((len(p), 1))], axis=1)
        step, *_ = np.linalg.lstsq(jac, -(dist - r), rcond=None)
        c, r = c + step[:3], r + float(step[3])
        if np.linalg.norm(step) < 1e-12:
            break
    return c, abs(r)


def full_arm_features(elbow_head: np.ndarray, wrist_head: np.ndarray, shoulder_head: np.ndarray) -> np.ndarray:
    """Features of the full-arm SMM (section 2.1.1) from head-base positions [m]: ``[elbow - shoulder,
    wrist - shoulder]`` ``(N, 6)`` (``skills.arm_smm.arm_features``), for ``SequentialSMM`` with its default
    ``concat_transform``. ``elbow_head``, ``wrist_head``: ``(N, 3)`` or ``(3,)``; ``shoulder_head``: ``(3,)`` (e.g.
    from :func:`fit_sphere_centre`) or ``(N, 3)``.

    (``skills.arm_smm.shoulder_compensated_transform`` assumes a shoulder rotation ``Rz(theta1) Ry(theta2)`` in the
    feature frame, which is not Baltazar's in the head frame; with it the theta_3/theta_4 errors are ~100 times
    larger, so use the default transform.)"""
    return arm_features(np.asarray(shoulder_head, float), np.asarray(elbow_head, float),
                        np.asarray(wrist_head, float))
