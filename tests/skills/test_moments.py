"""Four-point target detection and image-moment features (thesis section 2.4.4, eqs. 2.26, 2.28-2.29)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from skills.moments import (
    FEATURES,
    PointTarget,
    centering,
    central_moments,
    detect_points,
    feature_error,
    feature_vector,
    orientation,
    perspective,
    raw_moments,
    why_lost,
    wrap_half_pi,
    zoom,
)

H, W = 240, 320
F = 277.0  # focal length, px
CX, CY = (W - 1) / 2, (H - 1) / 2
# The plate's points (mm, plate frame, z = 0): a 50 x 30 mm rectangle, long side along x.
PLATE = np.array([[-25.0, -15.0], [25.0, -15.0], [25.0, 15.0], [-25.0, 15.0]])


def rot(axis: str, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return {
        "x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


def project(r: np.ndarray | None = None, t: tuple[float, float, float] = (0.0, 0.0, 200.0)) -> np.ndarray:
    """Pinhole image (px) of the plate's points posed by ``r`` (3 x 3) and ``t`` (mm) in the camera frame
    (x right, y down, z along the optical axis)."""
    r = np.eye(3) if r is None else r
    cam = np.c_[PLATE, np.zeros(len(PLATE))] @ r.T + np.asarray(t)
    return np.stack([F * cam[:, 0] / cam[:, 2] + CX, F * cam[:, 1] / cam[:, 2] + CY], axis=1)


# ------------------------------------------------------------------------------------------------- moments


def test_raw_and_central_moments_follow_their_definitions() -> None:
    rng = np.random.default_rng(0)
    p = rng.uniform(0, 300, (4, 2))
    m = raw_moments(p, order=3)
    assert set(m) == {(i, j) for i in range(4) for j in range(4 - i)}
    for (i, j), value in m.items():
        assert value == pytest.approx(sum(x**i * y**j for x, y in p))
    mu = central_moments(p)
    assert mu[0, 0] == 4 and abs(mu[1, 0]) < 1e-9 and abs(mu[0, 1]) < 1e-9
    assert mu[1, 1] == pytest.approx(m[1, 1] - m[1, 0] * m[0, 1] / m[0, 0])
    shifted = central_moments(p + [17.0, -40.0])
    assert all(shifted[k] == pytest.approx(mu[k], abs=1e-6) for k in mu)


def test_features_have_the_dimensions_of_FEATURES_and_concatenate_in_order() -> None:
    p = project(rot("y", 0.2), (10.0, -5.0, 250.0))
    for fn, dim in FEATURES.values():
        out = fn(p)
        assert out.dtype == np.float64 and out.shape == (dim,)
    names = ["perspective", "centering", "orientation", "zoom"]
    s = feature_vector(p, names)
    assert s.shape == (6,)
    np.testing.assert_array_equal(s, np.concatenate([perspective(p), centering(p), orientation(p), zoom(p)]))
    np.testing.assert_array_equal(centering(p), [raw_moments(p)[1, 0] / 4, raw_moments(p)[0, 1] / 4])
    with pytest.raises(ValueError, match="unknown"):
        feature_vector(p, ["area"])


def test_translation_parallel_to_the_image_plane_moves_only_the_centre() -> None:
    base = project(t=(0.0, 0.0, 200.0))
    moved = project(t=(30.0, -20.0, 200.0))
    np.testing.assert_allclose(centering(moved) - centering(base), [F * 30 / 200, -F * 20 / 200], atol=1e-9)
    np.testing.assert_allclose(zoom(moved), zoom(base), rtol=1e-12)
    np.testing.assert_allclose(orientation(moved), orientation(base), atol=1e-12)
    np.testing.assert_allclose(perspective(moved), perspective(base), atol=1e-12)
    # A tilted plate shifted sideways is seen a little obliquely: the others change, but only a little.
    tilted, shifted = project(rot("y", 0.3)), project(rot("y", 0.3), (30.0, -20.0, 200.0))
    assert abs(zoom(shifted)[0] / zoom(tilted)[0] - 1) < 0.05
    assert abs(orientation(shifted)[0] - orientation(tilted)[0]) < 0.05
    assert np.all(np.abs(perspective(shifted) - perspective(tilted)) < 0.2 * np.abs(perspective(tilted)).max())


def test_moving_closer_increases_zoom_as_one_over_depth() -> None:
    far, near = zoom(project(t=(0, 0, 300.0)))[0], zoom(project(t=(0, 0, 200.0)))[0]
    assert near > far
    assert near / far == pytest.approx(1.5)
    assert far == pytest.approx(F / 300 * math.sqrt(4 * (25**2 + 15**2)))
    tilted = [zoom(project(rot("x", 0.3), (0, 0, z)))[0] for z in (400.0, 300.0, 200.0, 150.0)]
    assert all(b > a for a, b in zip(tilted, tilted[1:], strict=False))


@pytest.mark.parametrize("theta", [-1.2, -0.4, 0.3, 1.0])
def test_rotation_about_the_optical_axis_turns_orientation_by_that_angle(theta: float) -> None:
    for tilt in (np.eye(3), rot("y", 0.25) @ rot("x", -0.15)):
        base, turned = project(tilt), project(rot("z", theta) @ tilt)
        assert feature_error(orientation(turned), orientation(base), "orientation")[0] == pytest.approx(theta)
        np.testing.assert_allclose(zoom(turned), zoom(base), rtol=1e-12)
        np.testing.assert_allclose(perspective(turned), perspective(base), atol=1e-12)
    assert orientation(project())[0] == 0.0  # the long side along x


def test_orientation_sense_and_range() -> None:
    # +x towards +y (down): a rectangle turned by +0.5 rad in the image reads alpha = +0.5.
    c, s = math.cos(0.5), math.sin(0.5)
    assert orientation(PLATE @ np.array([[c, s], [-s, c]]))[0] == pytest.approx(0.5)
    for angle in np.linspace(-3.0, 3.0, 25):
        alpha = orientation(project(rot("z", angle)))[0]
        assert -math.pi / 2 < alpha <= math.pi / 2
        assert wrap_half_pi(alpha - angle) == pytest.approx(0.0, abs=1e-9)


def test_perspective_is_zero_frontally_and_signs_the_tilt_about_each_axis() -> None:
    np.testing.assert_allclose(perspective(project()), [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(perspective(project(t=(0, 0, 400.0))), [0.0, 0.0], atol=1e-12)
    for tilt in (0.1, 0.35):
        yp, ym = perspective(project(rot("y", tilt))), perspective(project(rot("y", -tilt)))  # about vertical axis
        xp, xm = perspective(project(rot("x", tilt))), perspective(project(rot("x", -tilt)))  # about horizontal
        assert yp[0] * ym[0] < 0 and abs(yp[0]) > 10 * abs(yp[1])
        assert xp[1] * xm[1] < 0 and abs(xp[1]) > 10 * abs(xp[0])
        # About 0.057 per radian of tilt for this 50 x 30 mm plate at 200 mm (proportional to size / depth).
        assert abs(yp[0]) > 0.04 * tilt and abs(xp[1]) > 0.04 * tilt
    # Sense: +tilt about +y brings the +x side nearer (z decreases there): it looks taller, p_x > 0; +tilt
    # about +x takes the +y (lower) side farther: it looks narrower, p_y < 0.
    assert perspective(project(rot("y", 0.3)))[0] > 0 and perspective(project(rot("x", 0.3)))[1] < 0
    # Invariant to scale (depth of a frontal-parallel move changes a, not the normalised moments).
    np.testing.assert_allclose(perspective(project(rot("y", 0.3), (0, 0, 200.0))),
                               perspective(project(rot("y", 0.3), (0, 0, 200.0)) * 1.7), atol=1e-12)
    with pytest.raises(ValueError, match="coincide"):
        perspective(np.ones((4, 2)))


def test_feature_error_wraps_orientation_only() -> None:
    e = feature_error(np.array([1.5]), np.array([-1.5]), "orientation")
    assert e[0] == pytest.approx(3.0 - math.pi)
    assert feature_error(np.array([math.pi / 2]), np.array([-math.pi / 2]), "orientation")[0] == pytest.approx(0.0)
    np.testing.assert_array_equal(feature_error(np.array([1.5, 2.0]), np.array([-1.5, 0.0]), "centering"), [3.0, 2.0])
    names = ["zoom", "orientation", "perspective"]
    e = feature_error(np.array([10.0, 1.5, 0.2, 0.0]), np.array([4.0, -1.5, -0.1, 0.1]), names)
    np.testing.assert_allclose(e, [6.0, 3.0 - math.pi, 0.3, -0.1])
    with pytest.raises(ValueError, match="expected"):
        feature_error(np.zeros(2), np.zeros(2), "zoom")


# ----------------------------------------------------------------------------------------------- detection

SHIFT = 4  # cv2 fixed-point fraction bits
CENTRES = np.array([[131.3, 100.6], [188.7, 101.2], [189.15, 139.8], [130.9, 140.35]])


def target_image(centres: np.ndarray = CENTRES, plate: tuple[int, int, int, int] = (110, 80, 100, 82),
                 background: int = 128) -> np.ndarray:
    """Grey background, black plate (x, y, w, h), white anti-aliased discs of radius 4 px at sub-pixel centres."""
    img = np.full((H, W, 3), background, np.uint8)
    x, y, w, h = plate
    cv2.rectangle(img, (x, y), (x + w - 1, y + h - 1), (15, 15, 15), thickness=-1)
    for cx, cy in centres:
        centre = (round(cx * (1 << SHIFT)), round(cy * (1 << SHIFT)))
        cv2.circle(img, centre, 4 << SHIFT, (255, 255, 255), thickness=-1, lineType=cv2.LINE_AA, shift=SHIFT)
    return img


def matched_error(found: np.ndarray, true: np.ndarray) -> float:
    """Largest distance (px) from each true point to its nearest found point (each found point used once)."""
    d = np.linalg.norm(found[:, None, :] - true[None, :, :], axis=2)
    assert sorted(np.argmin(d, axis=0)) == list(range(len(true)))
    return float(d.min(axis=0).max())


def test_detection_recovers_the_centroids_sub_pixel() -> None:
    target = detect_points(target_image())
    assert isinstance(target, PointTarget)
    assert target.points.shape == (4, 2) and target.points.dtype == np.float64
    assert matched_error(target.points, CENTRES) < 0.2
    assert target.plate_bbox == (110, 80, 100, 82)
    assert 100 * 82 - 4 * math.pi * 5.5**2 < target.plate_area_px < 100 * 82 - 4 * math.pi * 3**2
    assert why_lost(target_image()) is None
    rng = np.random.default_rng(3)
    for _ in range(10):
        centres = CENTRES + rng.uniform(-1, 1, CENTRES.shape)
        found = detect_points(target_image(centres))
        assert found is not None and matched_error(found.points, centres) < 0.2


def test_detection_feeds_the_features() -> None:
    found = detect_points(target_image())
    assert found is not None
    np.testing.assert_allclose(feature_vector(found.points, list(FEATURES)),
                               feature_vector(CENTRES, list(FEATURES)), atol=0.05)


def test_specks_and_bright_spots_off_the_plate_are_not_points() -> None:
    img = target_image()
    cv2.circle(img, (40, 40), 5, (255, 255, 255), -1)  # white disc on the background
    img[120, 160] = 255  # a one-pixel glint on the plate
    found = detect_points(img)
    assert found is not None and matched_error(found.points, CENTRES) < 0.2


def test_lost_when_a_point_is_hidden_or_added() -> None:
    img = target_image()
    cv2.circle(img, (189, 140), 7, (15, 15, 15), -1)
    assert detect_points(img) is None
    assert why_lost(img) == "3 points of 4"
    img = target_image(np.vstack([CENTRES, [[160.0, 120.0]]]))
    assert detect_points(img) is None and why_lost(img) == "5 points of 4"
    assert detect_points(img, n=5) is not None


def test_lost_when_the_plate_is_cut_by_the_border() -> None:
    centres = CENTRES - [105.0, 0.0]
    img = target_image(centres, plate=(0, 80, 100, 82))
    assert detect_points(img) is None and why_lost(img) == "plate touches the border"
    assert detect_points(img, border_px=0) is not None  # the check can be turned off
    img = target_image(CENTRES + [0.0, 95.0], plate=(110, 175, 100, 82))  # cut at the bottom
    assert why_lost(img) == "plate touches the border"


def test_lost_when_there_is_no_plate() -> None:
    img = np.full((H, W, 3), 128, np.uint8)
    assert detect_points(img) is None and why_lost(img) == "no plate"
    cv2.circle(img, (160, 120), 4, (255, 255, 255), -1)
    assert why_lost(img) == "no plate"


def test_bad_inputs_are_rejected() -> None:
    with pytest.raises(ValueError, match="uint8"):
        detect_points(np.zeros((H, W), np.uint8))
    with pytest.raises(ValueError, match="parameters"):
        detect_points(target_image(), dark_max=200, bright_min=170)
    with pytest.raises(ValueError, match="finite"):
        centering(np.zeros((4, 3)))
