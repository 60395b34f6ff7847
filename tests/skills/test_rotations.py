"""skills.rotations: the wxyz <-> matrix conversions (SAPIEN order), axis-angle, poses, against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skills import rotations as r

RNG = np.random.default_rng(7)


def random_rotations(n: int) -> list[np.ndarray]:
    return [r.rot_z(a) @ r.rot_y(b) @ r.rot_x(c) for a, b, c in RNG.uniform(-3.1, 3.1, size=(n, 3))]


def test_elementary_rotations_are_the_textbook_matrices() -> None:
    c, s = math.cos(0.3), math.sin(0.3)
    assert np.array_equal(r.rot_x(0.3), [[1, 0, 0], [0, c, -s], [0, s, c]])
    assert np.array_equal(r.rot_y(0.3), [[c, 0, s], [0, 1, 0], [-s, 0, c]])
    assert np.array_equal(r.rot_z(0.3), [[c, -s, 0], [s, c, 0], [0, 0, 1]])
    batch = r.rot_z(np.array([0.1, 0.3]))
    assert batch.shape == (2, 3, 3) and np.array_equal(batch[1], r.rot_z(0.3))


def test_quaternions_are_wxyz_with_w_non_negative() -> None:
    # a quarter turn about z: (cos 45, 0, 0, sin 45) in SAPIEN's order, not scipy's (x, y, z, w)
    q = r.matrix_to_quat(r.rot_z(math.pi / 2))
    assert np.allclose(q, [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])
    assert np.allclose(r.quat_about((0, 0, 1), math.pi / 2), q)
    assert np.allclose(r.matrix_to_quat(r.rot_x(math.pi)), [0, 1, 0, 0])
    for m in random_rotations(40):
        q = r.matrix_to_quat(m)
        assert q[0] >= 0 and np.isclose(np.linalg.norm(q), 1.0)
        assert np.allclose(r.quat_to_matrix(q), m, atol=1e-12)
        assert np.allclose(r.quat_to_matrix(-3.0 * q), m, atol=1e-12)  # sign and scale do not matter
    pose4 = r.pose((1.0, 2.0, 3.0), r.rot_y(0.4))
    assert np.allclose(r.matrix_to_quat(pose4), r.matrix_to_quat(r.rot_y(0.4)))  # a 4 x 4 works too


def test_axis_angle_matches_rodrigues() -> None:
    for _ in range(20):
        axis = RNG.normal(size=3)
        angle = float(RNG.uniform(-3.0, 3.0))
        k = axis / np.linalg.norm(axis)
        kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        rodrigues = np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx
        assert np.allclose(r.axis_angle(axis * 5.0, angle), rodrigues, atol=1e-12)
    assert np.allclose(r.axis_angle((1, 0, 0), 0.7), r.rot_x(0.7), atol=1e-15)


@pytest.mark.parametrize("axis", [(1, 0, 0), (-1, 0, 0), (0, -1, 0), (0.3, -0.5, 0.8), (-1, 1e-12, 0)])
def test_rotation_from_x_to_maps_x_onto_the_axis(axis: tuple[float, ...]) -> None:
    m = r.rotation_from_x_to(axis)
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    assert np.allclose(m @ [1.0, 0.0, 0.0], a, atol=1e-9)
    assert np.allclose(m.T @ m, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(m), 1.0)


def test_poses_compose_and_invert() -> None:
    a = r.pose((0.1, -0.2, 0.3), r.rot_z(0.5))
    b = r.pose((0.0, 0.4, 0.0), r.quat_about((1, 1, 0), 0.9))
    assert np.allclose(b[:3, :3], r.axis_angle((1, 1, 0), 0.9))
    ab = r.compose(a, b)
    p = np.array([0.2, 0.1, -0.3, 1.0])
    assert np.allclose(ab @ p, a @ (b @ p))
    assert np.allclose(r.compose(r.invert(ab), ab), np.eye(4), atol=1e-12)
    assert np.allclose(r.invert(a), np.linalg.inv(a), atol=1e-12)
    assert np.array_equal(r.pose(), np.eye(4)) and np.array_equal(r.compose(), np.eye(4))


def test_closed_forms_agree_with_scipy():
    from scipy.spatial.transform import Rotation

    from skills.rotations import axis_angle, matrix_to_quat

    rng = np.random.default_rng(7)
    for _ in range(200):
        axis, angle = rng.normal(size=3), rng.uniform(-np.pi, np.pi)
        ref = Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle)
        np.testing.assert_allclose(axis_angle(axis, angle), ref.as_matrix(), atol=1e-12)
        x, y, z, w = ref.as_quat(canonical=True)
        q = matrix_to_quat(ref.as_matrix())
        assert q[0] >= 0
        np.testing.assert_allclose(q if abs(w) > 1e-9 else q * np.sign(q[np.flatnonzero(q)[0]]),
                                   [w, x, y, z] if abs(w) > 1e-9 else np.array([w, x, y, z]), atol=1e-12)
    for m in (np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])):
        q = matrix_to_quat(m)
        np.testing.assert_allclose(Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix(), m, atol=1e-12)
