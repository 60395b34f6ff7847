"""Locating the demonstrator by body-and-head template matching (skills/person.py, thesis section 4.3.1) on drawn
foreground masks.

A drawn person is a torso rectangle ``0.40 s r`` x ``0.55 s`` pixels (shoulder width at yaw ``arccos r``, shoulder
line to hip) with a head rectangle ``0.20 s`` x ``0.24 s`` centred on top, optionally with arms sticking out
(one horizontal at the shoulders, one down and out), noise discs and salt noise. Drawn rectangles cover whole
pixels, so their edges are at half-integer image coordinates (pixel centres are integers, skills.blobs'
convention), and the expected points below are those edges.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from skills.person import (  # noqa: E402
    DEFAULT_ASPECT_RATIOS,
    PersonMatch,
    PersonTemplate,
    default_scales,
    match_person,
    render_template,
    template_layout,
)

SHAPE = (240, 320)  # a 320 x 240 eye image


def _px(x: float) -> int:
    return int(math.floor(x + 0.5))


def draw_person(cu: float = 160.0, v_shoulder: float = 90.0, s: float = 120.0, r: float = 1.0,
                head_r: float = 1.0, arms: bool = True, discs: int = 0, salt: float = 0.0, seed: int = 0,
                shape: tuple[int, int] = SHAPE) -> tuple[np.ndarray, dict[str, tuple[float, float]]]:
    """Bool mask of a person (torso centred at column ``cu``, shoulder line at row ``v_shoulder``, ``s`` px/m,
    shoulders narrowed by ``r``, head narrowed by ``head_r``) and its expected image points (u, v)."""
    m = np.zeros(shape, np.uint8)
    u0, u1 = _px(cu - 0.20 * s * r), _px(cu + 0.20 * s * r)
    v0, v1 = _px(v_shoulder), _px(v_shoulder + 0.55 * s)
    m[v0:v1, u0:u1] = 1
    hu0, hu1 = _px(cu - 0.10 * s * head_r), _px(cu + 0.10 * s * head_r)
    m[_px(v_shoulder - 0.24 * s):v0, hu0:hu1] = 1
    if arms:
        t = max(2, _px(0.08 * s))
        cv2.line(m, (u0, v0 + t // 2 + 1), (_px(u0 - 0.45 * s), v0 + t // 2 + 1), 1, t)  # image-left, horizontal
        cv2.line(m, (u1 - 1, v0 + t // 2 + 1), (_px(u1 + 0.25 * s), _px(v0 + 0.35 * s)), 1, t)  # down and out
    rng = np.random.default_rng(seed)
    for _ in range(discs):
        centre = (int(rng.integers(0, shape[1])), int(rng.integers(0, shape[0])))
        cv2.circle(m, centre, int(rng.integers(2, 7)), 1, -1)
    mask = m.astype(bool)
    if salt:
        mask ^= rng.random(shape) < salt
    expected = {
        "centre": (0.5 * (u0 + u1) - 0.5, 0.5 * (v0 + v1) - 0.5),
        "shoulder_left": (u0 - 0.5, v0 - 0.5),
        "shoulder_right": (u1 - 0.5, v0 - 0.5),
        "hip": (0.5 * (u0 + u1) - 0.5, v1 - 0.5),
    }
    return mask, expected


def _close(p: PersonMatch, expected: dict[str, tuple[float, float]], tol: float) -> None:
    for name, want in expected.items():
        got = getattr(p, name)
        assert math.dist(got, want) <= tol, (name, got, want)


# ------------------------------------------------------------------------------------------------ template


def test_template_layout_geometry() -> None:
    lay = template_layout(PersonTemplate(), 100.0, 100.0)
    # 0.10 band + 0.24 head + 0.55 torso + 0.10 band high; 0.10 + 0.40 + 0.10 wide
    assert lay.shape == (99, 60)
    np.testing.assert_allclose(lay.body, (10.0, 34.0, 50.0, 89.0), atol=1e-9)
    np.testing.assert_allclose(lay.head, (20.0, 10.0, 40.0, 34.0), atol=1e-9)  # centred, on top of the body
    assert lay.body_centre == pytest.approx((30.0, 61.5))


def test_render_template_levels_zero_mean_and_antialiasing() -> None:
    t = PersonTemplate()
    img = render_template(t, 100.0, 100.0)
    assert img.dtype == np.float32 and img.shape == (99, 60)
    assert abs(float(img.sum(dtype=np.float64))) < 1e-2  # zero mean
    assert img[60, 30] == pytest.approx(1.0) and img[20, 30] == pytest.approx(1.0)  # body, head
    band = float(img[5, 5])
    assert band < 0
    assert img[20, 12] == pytest.approx(band) and img[95, 30] == pytest.approx(band)  # beside the head, below hip
    # a scale that puts edges mid-pixel gives intermediate values there
    frac = render_template(t, 101.0, 101.0)
    assert np.any((frac > band + 0.05) & (frac < 0.95))


def test_render_template_scales_each_direction() -> None:
    t = PersonTemplate()
    full, narrow = render_template(t, 100.0, 100.0), render_template(t, 50.0, 100.0)
    assert narrow.shape[0] == full.shape[0]  # heights follow sy only
    body_row, head_row = 60, 20
    assert np.sum(full[body_row] > 0) == 40 and np.sum(narrow[body_row] > 0) == 20  # shoulders follow sx
    assert np.sum(narrow[head_row] > 0) == 20  # a round head keeps its width when the person turns
    literal = render_template(PersonTemplate(head_turns=True), 50.0, 100.0)
    assert np.sum(literal[head_row] > 0) == 10  # the thesis' literal scaling squeezes the head too
    tall = render_template(t, 100.0, 200.0)
    assert tall.shape == (198, 80)  # the band is drawn at sy: 0.1 * 200 on each side of the 0.40 * 100 body


def test_default_scales_span_the_image() -> None:
    s = default_scales(SHAPE)
    t = PersonTemplate()
    assert s[0] * (t.height + t.margin + t.margin_below) == pytest.approx(48.0)
    assert template_layout(t, s[-1], s[-1]).shape[0] <= SHAPE[0]
    np.testing.assert_allclose(s[1:] / s[:-1], 2.0**0.25)


def test_person_template_rejects_bad_values() -> None:
    with pytest.raises(ValueError):
        PersonTemplate(shoulder_width=0.0)
    with pytest.raises(ValueError):
        PersonTemplate(margin=-0.1)
    with pytest.raises(ValueError):
        PersonTemplate(margin=0.0, margin_below=0.0)


# ------------------------------------------------------------------------------------------------ matching


def test_frontal_person_position_scale_and_points() -> None:
    mask, want = draw_person(discs=15, salt=0.02)
    p = match_person(mask)
    assert p is not None
    assert p.score >= 0.8
    assert math.dist(p.centre, want["centre"]) <= 3.0
    assert p.s == pytest.approx(120.0, rel=0.10)
    assert p.relative_scale == pytest.approx(p.s / PersonTemplate().nominal_scale)
    _close(p, want, 3.0)
    # facing the camera: the person's right shoulder is the image-left one
    assert p.shoulder_left[0] < p.hip[0] < p.shoulder_right[0]
    assert p.shoulder_left[1] == p.shoulder_right[1] < p.hip[1]
    assert p.body_box[1] == pytest.approx(p.head_box[3])  # head on top of the body
    assert p.yaw_rad < math.radians(20)


@pytest.mark.parametrize("yaw_deg", [30.0, 50.0, 65.0])
def test_turned_person_yaw_from_shoulder_width(yaw_deg: float) -> None:
    mask, want = draw_person(r=math.cos(math.radians(yaw_deg)), discs=10, salt=0.02, seed=1)
    p = match_person(mask)
    assert p is not None
    assert abs(math.degrees(p.yaw_rad) - yaw_deg) <= 4.0  # measured: within 1.5 degrees
    assert p.aspect == pytest.approx(p.sx / p.s)
    assert p.s == pytest.approx(120.0, rel=0.10)  # rotation about the vertical axis keeps the heights
    _close(p, want, 3.0)


def test_thesis_literal_template_with_a_narrowed_head() -> None:
    r = math.cos(math.radians(50))
    mask, want = draw_person(r=r, head_r=r, seed=2)
    p = match_person(mask, PersonTemplate(head_turns=True))
    assert p is not None
    assert abs(math.degrees(p.yaw_rad) - 50.0) <= 4.0
    _close(p, want, 3.0)


def test_larger_person_larger_scale() -> None:
    small, want_small = draw_person(cu=100.0, v_shoulder=70.0, s=80.0, seed=3)
    large, want_large = draw_person(cu=170.0, v_shoulder=50.0, s=160.0, seed=3)
    ps, pl = match_person(small), match_person(large)
    assert ps is not None and pl is not None
    assert pl.s / ps.s == pytest.approx(2.0, rel=0.08)
    assert math.dist(ps.centre, want_small["centre"]) <= 3.0
    assert math.dist(pl.centre, want_large["centre"]) <= 3.0


def test_probability_map_offset_gain_and_noise() -> None:
    mask, want = draw_person(discs=10, seed=4)
    crisp = match_person(mask)
    scaled = match_person(0.2 + 0.6 * mask.astype(np.float32))  # a background model's never-0, never-1 output
    rng = np.random.default_rng(4)
    noisy = match_person(np.clip(0.15 + 0.7 * mask + rng.normal(0.0, 0.15, SHAPE), 0.0, 1.0))
    blurred = match_person(cv2.GaussianBlur(mask.astype(np.float32), (0, 0), 2.0))
    assert crisp is not None and scaled is not None and noisy is not None and blurred is not None
    assert scaled.s == pytest.approx(crisp.s, rel=0.01) and math.dist(scaled.centre, crisp.centre) < 0.5
    for p in (noisy, blurred):
        assert math.dist(p.centre, want["centre"]) <= 3.0
        assert p.s == pytest.approx(120.0, rel=0.10)


def test_full_resolution_search_agrees_with_coarse_to_fine() -> None:
    mask, _ = draw_person(r=math.cos(math.radians(40)), seed=5)
    a, b = match_person(mask), match_person(mask, coarse_factor=1)
    assert a is not None and b is not None
    assert a.s == pytest.approx(b.s, rel=0.05) and math.dist(a.centre, b.centre) <= 1.5
    assert abs(a.yaw_rad - b.yaw_rad) <= math.radians(5)


def test_refinement_between_sparse_grid_values() -> None:
    mask, want = draw_person(arms=False, s=130.0, seed=6)
    p = match_person(mask, scales=[100.0, 160.0], aspect_ratios=[1.0, 0.5])
    assert p is not None
    assert p.s == pytest.approx(130.0, rel=0.06)
    _close(p, want, 3.0)


@pytest.mark.parametrize(
    "foreground",
    [
        np.zeros(SHAPE, bool),
        np.zeros(SHAPE, np.float32),
        np.full(SHAPE, 0.7, np.float32),  # uniform: nothing moved, or all of it did
        np.random.default_rng(7).random(SHAPE) < 0.1,
        np.random.default_rng(8).random(SHAPE) < 0.3,
        np.random.default_rng(9).random(SHAPE).astype(np.float32),
    ],
    ids=["empty_bool", "empty_float", "uniform", "salt_10", "salt_30", "uniform_noise"],
)
def test_no_person_gives_none(foreground: np.ndarray) -> None:
    assert match_person(foreground) is None


def test_noise_discs_give_none() -> None:
    mask, _ = draw_person(discs=60, seed=10)
    mask[:] = False
    rng = np.random.default_rng(10)
    m = mask.astype(np.uint8)
    for _ in range(40):
        cv2.circle(m, (int(rng.integers(0, SHAPE[1])), int(rng.integers(0, SHAPE[0]))), int(rng.integers(2, 10)),
                   1, -1)
    assert match_person(m.astype(bool)) is None
    person, _ = draw_person(seed=10)
    assert match_person(person | m.astype(bool)) is not None  # the same clutter does not hide a person


def test_match_to_dict_is_json() -> None:
    mask, _ = draw_person(arms=False, seed=11)
    p = match_person(mask)
    assert p is not None
    d = json.loads(json.dumps(p.to_dict()))
    assert d["s"] == pytest.approx(p.s) and d["size"] == list(p.size) and d["hip"] == pytest.approx(list(p.hip))


def test_bad_inputs_raise() -> None:
    with pytest.raises(ValueError):
        match_person(np.zeros((10, 10, 3), np.float32))
    bad = np.zeros(SHAPE, np.float32)
    bad[0, 0] = np.nan
    with pytest.raises(ValueError):
        match_person(bad)
    mask, _ = draw_person()
    with pytest.raises(ValueError):
        match_person(mask, scales=[-1.0, 100.0])
    with pytest.raises(ValueError):
        match_person(mask, aspect_ratios=[])
    with pytest.raises(ValueError):
        template_layout(PersonTemplate(), 0.0, 100.0)
    assert min(DEFAULT_ASPECT_RATIOS) > 0
