"""Colour blobs and image moments (thesis section 2.4.4)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skills.blobs import (
    BLUE,
    DEFAULT_RANGES,
    GREEN,
    MAGENTA,
    RED,
    YELLOW,
    Blob,
    ColorRange,
    blob_from_mask,
    find_blobs,
)

H, W = 240, 320
SHIFT = 4  # cv2 fixed-point fraction bits


def ellipse_mask(cu: float, cv: float, a: float, b: float, angle_deg: float) -> np.ndarray:
    """Filled ellipse with sub-pixel centre. cv2.ellipse fills every pixel its outline passes through, i.e. about
    half a pixel beyond the axes, so the axes drawn are shrunk by 0.5 px to make the filled region's true
    semi-axes ``a`` and ``b`` (area pi a b)."""
    mask = np.zeros((H, W), np.uint8)
    f = 1 << SHIFT
    center = (round(cu * f), round(cv * f))
    axes = (round((a - 0.5) * f), round((b - 0.5) * f))
    cv2.ellipse(mask, center, axes, angle_deg, 0, 360, 255, thickness=-1, lineType=cv2.LINE_8, shift=SHIFT)
    return mask


def angle_diff_mod_pi(a: float, b: float) -> float:
    d = (a - b) % math.pi
    return min(d, math.pi - d)


@settings(max_examples=60, deadline=None)
@given(
    cu=st.floats(80.0, 240.0),
    cv=st.floats(70.0, 170.0),
    a=st.integers(25, 60),
    ratio=st.floats(0.25, 0.6),
    angle=st.floats(-180.0, 180.0),
)
def test_moments_match_analytic_ellipse(cu: float, cv: float, a: int, ratio: float, angle: float) -> None:
    b = max(8, round(a * ratio))
    blob = blob_from_mask(ellipse_mask(cu, cv, a, b, angle), "e")
    assert blob is not None
    assert abs(blob.u - cu) < 0.5 and abs(blob.v - cv) < 0.5
    assert blob.area == pytest.approx(math.pi * a * b, rel=0.02)
    assert math.degrees(angle_diff_mod_pi(blob.theta, math.radians(angle))) < 1.0
    assert -math.pi / 2 < blob.theta <= math.pi / 2
    assert blob.semi_major == pytest.approx(a, rel=0.03)
    assert blob.semi_minor == pytest.approx(b, rel=0.06)
    assert not blob.at_border


@pytest.mark.parametrize("angle", [0.0, 30.0, 45.0, 90.0, 135.0, -60.0])
def test_orientation_sense_follows_cv2_ellipse(angle: float) -> None:
    blob = blob_from_mask(ellipse_mask(160, 120, 60, 20, angle))
    assert blob is not None
    assert math.degrees(angle_diff_mod_pi(blob.theta, math.radians(angle))) < 1.0


def test_disc_axes_equal_and_empty_mask_is_none() -> None:
    mask = np.zeros((H, W), np.uint8)
    assert blob_from_mask(mask) is None
    cv2.circle(mask, (100, 100), 30, 255, -1)
    blob = blob_from_mask(mask)
    assert blob is not None
    assert blob.semi_major == pytest.approx(30, rel=0.03) and blob.semi_minor == pytest.approx(30, rel=0.03)
    assert blob.eccentricity < 0.2


def cluttered_background(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    img = cv2.GaussianBlur(img, (0, 0), 3)  # low-saturation, textured clutter
    # distractors: other colours, plus a small green speck that must lose to the real disc
    cv2.rectangle(img, (10, 10), (60, 50), (255, 0, 0), -1)
    cv2.circle(img, (280, 200), 20, (0, 0, 255), -1)
    cv2.circle(img, (40, 200), 3, (0, 255, 0), -1)
    return img


def test_finds_green_disc_on_cluttered_background() -> None:
    img = cluttered_background()
    cv2.circle(img, (200, 110), 25, (0, 255, 0), -1)
    blobs = find_blobs(img, DEFAULT_RANGES, min_area=50)
    assert set(blobs) == {r.name for r in DEFAULT_RANGES}  # every colour reported, found or None
    g = blobs["green"]
    assert g is not None and g.name == "green"
    assert abs(g.u - 200) < 0.5 and abs(g.v - 110) < 0.5
    assert g.area == pytest.approx(math.pi * 25**2, rel=0.03)
    assert not g.at_border
    r, b = blobs["red"], blobs["blue"]
    assert r is not None and abs(r.u - 35) < 1 and abs(r.v - 30) < 1
    assert b is not None and abs(b.u - 280) < 1 and abs(b.v - 200) < 1


def test_green_lost_when_absent_or_too_small() -> None:
    img = cluttered_background()
    assert find_blobs(img, [GREEN], min_area=50) == {"green": None}
    assert find_blobs(np.zeros((H, W, 3), np.uint8), [GREEN]) == {"green": None}


def test_border_flag() -> None:
    img = np.zeros((H, W, 3), np.uint8)
    cv2.circle(img, (5, 120), 20, (0, 255, 0), -1)  # cut by the left edge
    cv2.circle(img, (160, 120), 20, (255, 255, 0), -1)
    blobs = find_blobs(img, [GREEN, YELLOW])
    assert blobs["green"] is not None and blobs["green"].at_border
    assert blobs["yellow"] is not None and not blobs["yellow"].at_border


@pytest.mark.parametrize(
    ("rgb", "name"),
    [
        ((0, 255, 0), "green"),
        ((255, 0, 0), "red"),
        ((255, 10, 30), "red"),  # hue just below 180: wrap-around
        ((255, 40, 0), "red"),  # hue just above 0
        ((255, 255, 0), "yellow"),
        ((0, 0, 255), "blue"),
        ((255, 0, 255), "magenta"),
    ],
)
def test_default_ranges_pick_exactly_their_colour(rgb: tuple[int, int, int], name: str) -> None:
    img = np.full((H, W, 3), 128, np.uint8)  # grey: no saturation
    cv2.circle(img, (160, 120), 20, rgb, -1)
    found = {k for k, v in find_blobs(img).items() if v is not None}
    assert found == {name}


def test_morphology_removes_specks_and_fills_holes() -> None:
    img = np.zeros((H, W, 3), np.uint8)
    cv2.circle(img, (160, 120), 30, (0, 0, 255), -1)
    img[120, 160] = 0  # pin-hole
    img[::7, ::7] = (0, 0, 255)  # isolated specks
    blob = find_blobs(img, [BLUE], min_area=20)["blue"]
    assert blob is not None
    assert abs(blob.u - 160) < 0.5 and abs(blob.v - 120) < 0.5
    assert blob.area == pytest.approx(math.pi * 30**2, rel=0.03)


def test_same_name_ranges_are_ored_and_validation() -> None:
    img = np.zeros((H, W, 3), np.uint8)
    cv2.rectangle(img, (100, 100), (119, 139), (255, 0, 255), -1)
    cv2.rectangle(img, (120, 100), (139, 139), (0, 0, 255), -1)
    both = [ColorRange("target", MAGENTA.lo_hsv, MAGENTA.hi_hsv), ColorRange("target", BLUE.lo_hsv, BLUE.hi_hsv)]
    blob = find_blobs(img, both)["target"]
    assert blob is not None and blob.area == pytest.approx(40 * 40, rel=0.02)
    assert RED.wraps and not GREEN.wraps
    with pytest.raises(ValueError):
        ColorRange("bad", (0, 0, 0), (200, 255, 255))
    with pytest.raises(ValueError):
        find_blobs(np.zeros((H, W), np.uint8), [GREEN])


def test_blob_is_frozen() -> None:
    blob = Blob("x", 1.0, 2.0, 3.0, 0.0, 1.0, 1.0, (0, 0, 1, 1), False)
    with pytest.raises(AttributeError):
        blob.u = 5.0  # type: ignore[misc]
    assert np.allclose(blob.centroid, [2.0, 3.0])


def test_largest_blob_equals_the_whole_image_computation():
    import cv2

    from skills.blobs import blob_from_mask, largest_blob, largest_component

    rng = np.random.default_rng(4)
    for _ in range(20):
        mask = np.zeros((240, 320), np.uint8)
        for _ in range(3):
            c = (int(rng.integers(0, 320)), int(rng.integers(0, 240)))
            cv2.ellipse(mask, c, (int(rng.integers(3, 40)), int(rng.integers(3, 30))), float(rng.uniform(0, 180)),
                        0, 360, 255, -1)
        fast, slow = largest_blob(mask, 20, "x"), blob_from_mask(largest_component(mask, 20), "x") \
            if largest_component(mask, 20) is not None else None
        if slow is None:
            assert fast is None
            continue
        assert fast.bbox == slow.bbox and fast.area == slow.area and fast.at_border == slow.at_border
        assert np.allclose([fast.u, fast.v, fast.theta, fast.semi_major, fast.semi_minor],
                           [slow.u, slow.v, slow.theta, slow.semi_major, slow.semi_minor], atol=1e-9)
