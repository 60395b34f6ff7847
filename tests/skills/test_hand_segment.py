"""Hand segmentation around the green marker (data path of the section 2.2 hand map) on drawn images.

The images are drawn with cv2 in the colours the simulator's Lambert shader renders (measured on the eye
images; see skills/hand_segment.py): background (101, 101, 107), table top (237, 237, 231), arm blue, hand
albedo (0.90, 0.90, 0.86) times a light level, marker pure green.
"""

from __future__ import annotations

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from skills.blobs import GREEN, find_blobs  # noqa: E402
from skills.hand_segment import HAND, hand_colour_mask, hand_vector, segment_hand  # noqa: E402

BACKGROUND = (101, 101, 107)
TABLE = (237, 237, 231)
ARM = (103, 132, 176)
HAND_ALBEDO = np.array([0.90, 0.90, 0.86])
TABLE_ALBEDO = np.array([0.82, 0.82, 0.80])
LIGHT = np.linspace(0.45, 1.2, 151)  # ambient .. ambient + directional (sim/world.py LightingConfig)


def shade(albedo: np.ndarray, light: float) -> tuple[int, int, int]:
    """8-bit colour of a Lambert surface of ``albedo`` under white light of intensity ``light``."""
    return tuple(int(v) for v in np.round(255 * np.minimum(albedo * light, 1.0)))


def draw_scene(
    canvas: tuple[int, int] = (240, 320),
    centre: tuple[int, int] = (160, 120),
    scale: float = 1.0,
    fingers: float = 1.0,
    table: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """RGB image and the true hand mask (marker included): a palm with four fingers and a thumb, the marker
    at ``centre`` (u, v), the arm to the right, a table top under it and a table patch just left of the
    fingertips. ``fingers`` scales the finger length (1 open, ~0.3 closed)."""
    img = np.zeros((*canvas, 3), np.uint8)
    img[:] = BACKGROUND
    cu, cv = centre
    s = scale
    if table:
        pts = np.array([[cu - 120 * s, cv - 60 * s], [cu + 60 * s, cv - 90 * s], [cu + 100 * s, cv + 80 * s],
                        [cu - 140 * s, cv + 70 * s]], np.int32)
        cv2.fillPoly(img, [pts], TABLE)
    hand = np.zeros(canvas, np.uint8)
    # arm from the wrist to the right
    cv2.line(img, (int(cu + 14 * s), cv), (int(cu + 110 * s), int(cv + 40 * s)), ARM, max(1, int(14 * s)))
    # palm, brightest (clipped) on top
    palm = (int(cu - 14 * s), int(cv - 12 * s)), (int(cu + 12 * s), int(cv + 12 * s))
    cv2.rectangle(img, *palm, shade(HAND_ALBEDO, 1.14), -1)
    cv2.rectangle(hand, *palm, 255, -1)
    # fingers to the left, in darker and darker shades, one background pixel apart
    for k in range(4):
        y = int(cv - 10 * s + k * 6 * s)
        x0, x1 = int(cu - 14 * s), int(cu - 14 * s - fingers * 30 * s)
        colour = shade(HAND_ALBEDO, (0.5, 0.7, 0.9, 1.05)[k])
        cv2.line(img, (x0, y), (x1, y), colour, max(1, int(4 * s)))
        cv2.line(hand, (x0, y), (x1, y), 255, max(1, int(4 * s)))
    # thumb downwards, in the darkest (ambient only) shade
    cv2.line(img, (int(cu - 4 * s), int(cv + 12 * s)), (int(cu - 8 * s), int(cv + 12 * s + fingers * 24 * s)),
             shade(HAND_ALBEDO, 0.45), max(1, int(5 * s)))
    cv2.line(hand, (int(cu - 4 * s), int(cv + 12 * s)), (int(cu - 8 * s), int(cv + 12 * s + fingers * 24 * s)),
             255, max(1, int(5 * s)))
    # the green marker on the back of the hand
    cv2.circle(img, (cu, cv), max(1, int(round(4.5 * s))), (0, 255, 0), -1)
    return img, hand


def marker(img: np.ndarray) -> tuple[np.ndarray, float]:
    blob = find_blobs(img, [GREEN], min_area=4, kernel_size=0)["green"]
    assert blob is not None
    return blob.centroid, blob.area


# -------------------------------------------------------------------------------------------- colour test


def test_colour_test_accepts_every_hand_shade_and_rejects_every_table_shade() -> None:
    hand = np.array([[shade(HAND_ALBEDO, light) for light in LIGHT]], np.uint8)
    table = np.array([[shade(TABLE_ALBEDO, light) for light in LIGHT]], np.uint8)
    assert hand_colour_mask(hand).all(), hand[0][hand_colour_mask(hand)[0] == 0]
    assert not hand_colour_mask(table).any(), table[0][hand_colour_mask(table)[0] > 0]


@pytest.mark.parametrize("albedo", [
    (0.35, 0.45, 0.60),  # arm
    (0.35, 0.35, 0.37),  # floor / background
    (0.12, 0.12, 0.14),  # head
    (0.25, 0.25, 0.27),  # torso
    (0.75, 0.75, 0.75),  # grey table leg (grasp scene)
    (0.95, 0.82, 0.10),  # yellow sphere
    (0.87, 0.66, 0.53),  # demonstrator's skin
    (0.15, 0.10, 0.07),  # demonstrator's hair
    (0.0, 1.0, 0.0),  # hand marker
    (0.0, 1.0, 1.0),  # elbow marker
])
def test_colour_test_rejects_the_other_scene_colours(albedo: tuple[float, float, float]) -> None:
    row = np.array([[shade(np.array(albedo), light) for light in LIGHT]], np.uint8)
    assert not hand_colour_mask(row).any()


def test_thresholds_lie_between_hand_and_table_chroma() -> None:
    hand_chroma = 1 - HAND_ALBEDO[2] / HAND_ALBEDO[0]
    table_chroma = 1 - TABLE_ALBEDO[2] / TABLE_ALBEDO[0]
    assert table_chroma < HAND.chroma_min < hand_chroma < HAND.chroma_max
    assert 255 * TABLE_ALBEDO[0] * LIGHT[-1] < HAND.clip_level  # the table never clips


# --------------------------------------------------------------------------------------------- segmentation


def test_mask_covers_the_drawn_hand_and_nothing_else() -> None:
    img, truth = draw_scene()
    uv, area = marker(img)
    mask = segment_hand(img, uv, area)
    assert mask is not None and mask.dtype == np.uint8 and mask.shape == truth.shape
    m, t = mask > 0, truth > 0
    iou = (m & t).sum() / (m | t).sum()
    assert iou > 0.95, iou
    assert m[int(uv[1]), int(uv[0])]  # the marker centre is in
    # no table, background or arm pixel outside the drawn hand (but for the marker's 1-pixel rim)
    assert (m & ~cv2.dilate(truth, np.ones((3, 3), np.uint8)).astype(bool)).sum() == 0
    # the gaps between the fingers stay open
    assert (m & ~t).sum() <= 4


def test_open_and_closed_hand_differ_in_area() -> None:
    img_open, _ = draw_scene(fingers=1.0)
    img_closed, _ = draw_scene(fingers=0.3)
    a_open = (segment_hand(img_open, *marker(img_open)) > 0).sum()
    a_closed = (segment_hand(img_closed, *marker(img_closed)) > 0).sum()
    assert a_closed < 0.85 * a_open


def test_a_separate_hand_coloured_patch_is_not_the_hand() -> None:
    img, truth = draw_scene()
    cv2.circle(img, (40, 40), 8, shade(HAND_ALBEDO, 0.8), -1)  # another hand-coloured thing, far away
    cv2.rectangle(img, (85, 95), (95, 140), shade(HAND_ALBEDO, 0.8), -1)  # and one near the fingertips
    uv, area = marker(img)
    mask = segment_hand(img, uv, area)
    assert mask is not None
    assert not mask[40, 40] and not mask[120, 90]


def test_none_when_the_hand_is_cut_by_the_border() -> None:
    img, _ = draw_scene(centre=(40, 120))  # fingertips beyond the left border
    uv, area = marker(img)
    assert segment_hand(img, uv, area) is None
    img, _ = draw_scene(centre=(160, 8))  # fingers cut by the top border
    assert segment_hand(img, *marker(img)) is None


def test_none_when_too_small_or_window_too_small_or_marker_outside() -> None:
    img, _ = draw_scene()
    uv, area = marker(img)
    assert segment_hand(img, uv, area, min_area_ratio=1000.0) is None
    assert segment_hand(img, uv, area, window_radii=4.0) is None  # the hand does not fit: reject, not cut
    assert segment_hand(img, (-5.0, 10.0), area) is None
    blank = np.full_like(img, BACKGROUND)
    assert segment_hand(blank, uv, area) is None


def test_segmentation_scales_with_the_marker() -> None:
    img, truth = draw_scene(canvas=(480, 640), centre=(320, 240), scale=2.0)
    uv, area = marker(img)
    mask = segment_hand(img, uv, area)
    assert mask is not None
    m, t = mask > 0, truth > 0
    assert (m & t).sum() / (m | t).sum() > 0.95


# ------------------------------------------------------------------------------------------------ vector


def test_hand_vector_is_normalised_and_scale_invariant() -> None:
    img1, _ = draw_scene()
    img2, _ = draw_scene(canvas=(480, 640), centre=(300, 260), scale=2.0)
    v1 = hand_vector(img1, *marker(img1))
    v2 = hand_vector(img2, *marker(img2))
    assert v1 is not None and v2 is not None
    assert v1.shape == v2.shape == (32 * 32,) and v1.dtype == np.float32
    assert np.linalg.norm(v1) == pytest.approx(1.0, abs=1e-5) and abs(float(v1.mean())) < 1e-5
    assert float(v1 @ v2) > 0.9
    closed, _ = draw_scene(fingers=0.3)
    vc = hand_vector(closed, *marker(closed))
    assert vc is not None and float(v1 @ vc) < float(v1 @ v2)
    assert hand_vector(img1, *marker(img1), size=(16, 8)).shape == (128,)
    assert hand_vector(img1, marker(img1)[0], marker(img1)[1], min_area_ratio=1e6) is None


def test_lowest_point_is_the_centroid_of_the_masks_bottom_rows() -> None:
    from skills.hand_segment import lowest_point

    mask = np.zeros((60, 80), np.uint8)
    mask[10:30, 20:50] = 255  # the palm
    mask[30:41, 44:47] = 255  # a finger hanging below it, bottom row 40
    u, v = lowest_point(mask, band_px=2.0)
    assert u == pytest.approx(45.0) and v == pytest.approx(39.0)  # rows 38-40 of the finger only
    u, v = lowest_point(mask, band_px=12.0)  # the band reaches the palm's bottom rows: pulled towards its centre
    assert 34.0 < u < 45.0 and v < 39.0
    assert lowest_point(np.zeros((5, 5), np.uint8)) is None and lowest_point(None) is None
