"""Stereo features (thesis 3.1.3) and vergence distance (3.1.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skills.blobs import Blob
from skills.stereo import (
    fixation_point_head,
    psi_from_vergence,
    stereo_features,
    triangulate_gaze,
    vergence_distance,
    vergence_for_distance,
)


def blob(u: float, v: float) -> Blob:
    return Blob("b", 100.0, u, v, 0.0, 5.0, 5.0, (0, 0, 10, 10), False)


@pytest.mark.parametrize(
    ("left", "right", "expected"),
    [
        ((100.0, 50.0), (80.0, 52.0), [90.0, 51.0, 20.0]),
        ((160.0, 120.0), (160.0, 120.0), [160.0, 120.0, 0.0]),
        ((10.5, 0.0), (30.5, 4.0), [20.5, 2.0, -20.0]),
    ],
)
def test_stereo_features_of_known_pairs(left, right, expected) -> None:
    y = stereo_features(blob(*left), blob(*right))
    assert y is not None and y.shape == (3,) and y.dtype == float
    np.testing.assert_allclose(y, expected)


def test_stereo_features_lost() -> None:
    assert stereo_features(None, blob(1, 2)) is None
    assert stereo_features(blob(1, 2), None) is None
    assert stereo_features(None, None) is None


@pytest.mark.parametrize("baseline", [0.06, 0.07, 0.2])
@pytest.mark.parametrize("distance", [0.1, 0.3, 0.5, 1.0, 3.0])
def test_vergence_distance_matches_geometry(baseline: float, distance: float) -> None:
    # eyes at y = +-b/2 fixating (D, 0): each turns inward by atan((b/2)/D) from straight ahead
    phi = math.atan((baseline / 2) / distance)
    assert vergence_for_distance(baseline, distance) == pytest.approx(phi)
    psi = psi_from_vergence(phi)  # angle between optical axis and baseline
    assert vergence_distance(baseline, psi) == pytest.approx(distance, rel=1e-12)
    assert fixation_point_head(baseline, phi) == pytest.approx((distance, 0.0, 0.0), abs=1e-12)
    assert triangulate_gaze(baseline, -phi, phi) == pytest.approx((distance, 0.0, 0.0), abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(
    baseline=st.floats(0.02, 0.5),
    x=st.floats(0.05, 5.0),
    y=st.floats(-1.0, 1.0),
)
def test_triangulate_gaze_recovers_asymmetric_targets(baseline: float, x: float, y: float) -> None:
    pan_left = math.atan2(y - baseline / 2, x)
    pan_right = math.atan2(y + baseline / 2, x)
    px, py, pz = triangulate_gaze(baseline, pan_left, pan_right)
    assert px == pytest.approx(x, rel=1e-7, abs=1e-9)
    assert py == pytest.approx(y, rel=1e-7, abs=1e-9)
    assert pz == 0.0


def test_vergence_edge_cases() -> None:
    assert vergence_distance(0.07, math.pi / 2) == math.inf  # parallel eyes
    assert vergence_distance(0.07, math.pi / 4) == pytest.approx(0.035)  # psi = 45 deg: d = b/2
    with pytest.raises(ValueError):
        vergence_distance(0.07, 0.0)
    with pytest.raises(ValueError):
        vergence_distance(0.07, 2.0)
    with pytest.raises(ValueError):
        vergence_distance(-0.07, 1.0)
    with pytest.raises(ValueError):
        fixation_point_head(0.07, 0.0)
    with pytest.raises(ValueError):
        triangulate_gaze(0.07, 0.1, -0.1)  # diverging


def test_hand_direction_is_the_gaze_plus_the_image_offset() -> None:
    import math

    from skills.stereo import hand_direction

    assert hand_direction(0.4, -0.8, 160.0, 120.0, 200.0, 200.0, 160.0, 120.0) == (0.4, -0.8)  # foveated
    az, el = hand_direction(0.4, -0.8, 360.0, 320.0, 200.0, 200.0, 160.0, 120.0)  # right of and below centre
    assert az == pytest.approx(0.4 + math.pi / 4) and el == pytest.approx(-0.8 - math.pi / 4)


def test_head_base_point_follows_the_head_rows_of_table_a1() -> None:
    from sim import kinematics as kin
    from skills.stereo import head_base_point

    rng = np.random.default_rng(0)
    for _ in range(10):
        pan, tilt = rng.uniform(-0.8, 0.8), rng.uniform(-1.2, 0.6)
        poses = kin.head_fk([pan, tilt, 0.1, 0.1])
        p = rng.normal(size=3)
        want = (np.linalg.inv(poses["head_base"]) @ poses["head"] @ np.r_[p, 1.0])[:3]
        np.testing.assert_allclose(head_base_point(pan, tilt, p), want, atol=1e-12)
