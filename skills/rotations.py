"""Rotations and rigid transforms: the project's one copy (numpy, :class:`scipy.spatial.transform.Rotation`).

Conventions: a rotation is a 3 x 3 matrix acting on column vectors (``R @ v``), a pose a 4 x 4 homogeneous
matrix ``[[R, p], [0, 1]]`` (p in metres), angles in radians, right-handed frames. **Quaternions are
(w, x, y, z)**, SAPIEN's order; scipy's is (x, y, z, w): the conversion happens here and nowhere else.
Quaternions returned here are unit and have w >= 0.

The elementary rotations (:func:`rot_x`, :func:`rot_y`, :func:`rot_z`) are written out (cos and sin in the
matrix, exact zeros and ones) and take a scalar or an array of angles; the rest goes through scipy.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["axis_angle", "compose", "invert", "matrix_to_quat", "pose", "quat_about", "quat_to_matrix",
           "rot_x", "rot_y", "rot_z", "rotation_from_x_to"]


def _elementary(a: Any, i: int) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros((*a.shape, 3, 3))
    j, k = (i + 1) % 3, (i + 2) % 3
    out[..., i, i] = 1.0
    out[..., j, j] = c
    out[..., k, k] = c
    out[..., j, k] = -s
    out[..., k, j] = s
    return out


def rot_x(a: Any) -> np.ndarray:
    """Rotation about x by ``a`` [rad]: shape ``a.shape + (3, 3)``."""
    return _elementary(a, 0)


def rot_y(a: Any) -> np.ndarray:
    """Rotation about y by ``a`` [rad]: shape ``a.shape + (3, 3)``."""
    return _elementary(a, 1)


def rot_z(a: Any) -> np.ndarray:
    """Rotation about z by ``a`` [rad]: shape ``a.shape + (3, 3)``."""
    return _elementary(a, 2)


def axis_angle(axis: Any, angle: float) -> np.ndarray:
    """3 x 3 rotation by ``angle`` [rad] about ``axis`` (3-vector, normalised here; right-hand rule)."""
    # Rodrigues' formula, closed form: the demonstrator's kinematics calls this ~60 times a tick, where scipy's
    # Rotation object costs ten times more.
    x, y, z = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    c, s = math.cos(angle), math.sin(angle)
    t = 1.0 - c
    return np.array([[c + t * x * x, t * x * y - s * z, t * x * z + s * y],
                     [t * x * y + s * z, c + t * y * y, t * y * z - s * x],
                     [t * x * z - s * y, t * y * z + s * x, c + t * z * z]])


def quat_about(axis: Any, angle: float) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of the rotation by ``angle`` [rad] about ``axis``, w >= 0."""
    a = np.asarray(axis, dtype=np.float64)
    return _wxyz(Rotation.from_rotvec(a / np.linalg.norm(a) * float(angle)))


def quat_to_matrix(q: Any) -> np.ndarray:
    """3 x 3 rotation of a quaternion (w, x, y, z), normalised first."""
    w, x, y, z = np.asarray(q, dtype=np.float64)
    return Rotation.from_quat([x, y, z, w]).as_matrix()


def matrix_to_quat(m: Any) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w >= 0, of the rotation part of ``m`` (3 x 3 or 4 x 4; orthonormal).

    Shepperd's method (closed form, the largest of the four squares first): per link and tick in the demonstrator.
    """
    r = np.asarray(m, dtype=np.float64)[:3, :3]
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = r.ravel().tolist()
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    out = np.array(q) / math.sqrt(sum(v * v for v in q))
    return -out if out[0] < 0.0 else out


def _wxyz(r: Rotation) -> np.ndarray:
    x, y, z, w = r.as_quat(canonical=True)
    return np.array([w, x, y, z])


def rotation_from_x_to(axis: Any) -> np.ndarray:
    """A 3 x 3 rotation that maps +x onto the direction ``axis`` (the shortest one; a half turn about z for
    -x)."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    x = np.array([1.0, 0.0, 0.0])
    v = np.cross(x, a)
    s, c = float(np.linalg.norm(v)), float(x @ a)
    if s < 1e-9:
        return np.eye(3) if c > 0 else rot_z(np.pi)
    return axis_angle(v / s, float(np.arctan2(s, c)))


def pose(position: Any = (0.0, 0.0, 0.0), rotation: Any = None) -> np.ndarray:
    """4 x 4 pose from a position [m] and a rotation: None (identity), a 3 x 3 matrix or a quaternion
    (w, x, y, z)."""
    t = np.eye(4)
    if rotation is not None:
        r = np.asarray(rotation, dtype=np.float64)
        t[:3, :3] = quat_to_matrix(r) if r.shape == (4,) else r
    t[:3, 3] = position
    return t


def compose(*poses: np.ndarray) -> np.ndarray:
    """The product of 4 x 4 poses, left to right (``compose(a_T_b, b_T_c) = a_T_c``)."""
    out = np.eye(4)
    for p in poses:
        out = out @ p
    return out


def invert(t: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4 x 4 transform (``R^T``, ``-R^T p``)."""
    r = np.asarray(t, dtype=np.float64)[:3, :3]
    out = np.eye(4)
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ np.asarray(t, dtype=np.float64)[:3, 3]
    return out
