"""Tests of the hand visuo-motor map (Lopes 2006, section 2.2) on a synthetic drawn hand."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skills.hand_map import (
    FilterState,
    HandMap,
    HandPCA,
    filter_update,
    mask_bbox,
    normalise_hand,
)

SIZE = (32, 32)


def draw_hand(
    angles: np.ndarray, scale: float = 1.0, offset: tuple[float, float] = (20.0, 20.0), canvas: int = 200
) -> np.ndarray:
    """Grey ``(canvas, canvas)`` uint8 image of a palm with one two-segment finger per joint angle (radians).

    Each finger flexes both its segments by the joint angle (the second by the same angle again, as coupled
    finger joints), bending towards the palm; all geometry is multiplied by ``scale``.
    """
    img = np.zeros((canvas, canvas), np.uint8)
    shift = 4
    k = float(1 << shift)

    def p(x: float, y: float) -> tuple[int, int]:
        return (int(round((offset[0] + scale * x) * k)), int(round((offset[1] + scale * y) * k)))

    palm_top, palm_w, palm_h = 40.0, 40.0, 35.0
    cv2.rectangle(img, p(0, palm_top), p(palm_w, palm_top + palm_h), 255, -1, cv2.LINE_AA, shift)
    n = len(angles)
    seg = 18.0
    for i, a in enumerate(angles):
        bx, by = palm_w * (i + 0.5) / n, palm_top
        mx, my = bx + seg * np.sin(a), by - seg * np.cos(a)
        tx, ty = mx + seg * np.sin(2 * a), my - seg * np.cos(2 * a)
        th = max(1, int(round(7 * scale)))
        cv2.line(img, p(bx, by), p(mx, my), 255, th, cv2.LINE_AA, shift)
        cv2.line(img, p(mx, my), p(tx, ty), 255, th, cv2.LINE_AA, shift)
    return img


def dataset(n: int, n_joints: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = rng.uniform(0.0, 1.2, (n, n_joints))
    return np.stack([normalise_hand(draw_hand(a), None, SIZE) for a in q]), q


def test_normalise_hand_shape_mean_norm() -> None:
    v = normalise_hand(draw_hand(np.array([0.3, 0.8])), None, SIZE)
    assert v.shape == (32 * 32,) and v.dtype == np.float32
    assert abs(float(v.mean())) < 1e-6
    assert np.linalg.norm(v) == pytest.approx(1.0, abs=1e-5)


def test_normalise_hand_rgb_equals_grey_mask() -> None:
    grey = draw_hand(np.array([0.5, 0.1]))
    rgb = np.repeat(grey[..., None], 3, axis=2)
    np.testing.assert_allclose(normalise_hand(rgb, None, SIZE), normalise_hand(grey, None, SIZE), atol=1e-5)


def test_normalise_hand_bbox_outside_image_and_empty() -> None:
    img = draw_hand(np.array([0.2]))
    x, y, w, h = mask_bbox(img)
    v = normalise_hand(img, (x - 50, y - 50, w + 100, h + 100), SIZE)  # box larger than the image: zero padded
    assert np.all(np.isfinite(v))
    with pytest.raises(ValueError):
        mask_bbox(np.zeros((10, 10), np.uint8))


@pytest.mark.parametrize("angles", [[0.1, 0.9], [0.7, 0.3], [1.1, 1.1]])
def test_scale_normalisation(angles: list[float]) -> None:
    a = np.array(angles)
    v1 = normalise_hand(draw_hand(a, scale=1.0, offset=(10, 5)), None, SIZE)
    v2 = normalise_hand(draw_hand(a, scale=2.0, offset=(30, 2), canvas=260), None, SIZE)
    # Unit vectors: |v1 - v2| < 0.25 means cosine similarity > 0.97 (the residue is edge aliasing at 32x32).
    assert np.linalg.norm(v1 - v2) < 0.25
    # ... while a different posture at the same scale is much further away.
    v3 = normalise_hand(draw_hand(a + np.array([0.6, -0.6]) * np.sign(0.6 - a), scale=1.0), None, SIZE)
    assert np.linalg.norm(v1 - v3) > 3 * np.linalg.norm(v1 - v2)


def test_pca_round_trip_and_orthonormal() -> None:
    v, _ = dataset(300, 2, seed=1)
    pca = HandPCA.fit(v[:200])
    assert pca.components.shape == (15, 32 * 32) and pca.mean.shape == (32 * 32,)
    np.testing.assert_allclose(pca.components @ pca.components.T, np.eye(15), atol=1e-6)
    assert np.all(np.diff(pca.eigenvalues) <= 1e-12)  # sorted, largest first
    held = v[200:]
    rec = pca.back_project(pca.project(held))
    # 15 components explain > 90 % of the training variance (measured 0.92).
    assert pca.eigenvalues.sum() / np.var(v[:200], axis=0).sum() > 0.9
    # Held-out residual of unit-norm images (measured mean 0.20, max 0.30) ...
    res = np.linalg.norm(rec - held, axis=1)
    assert float(res.mean()) < 0.25 and float(res.max()) < 0.35
    # ... well below the error of reconstructing by the mean alone (measured 0.65).
    assert float(res.mean()) < 0.4 * float(np.mean(np.linalg.norm(held - pca.mean, axis=1)))


@pytest.fixture(scope="module")
def trained() -> tuple[HandMap, np.ndarray, np.ndarray]:
    v, q = dataset(400, 2, seed=2)
    hm = HandMap(size=SIZE).fit(v[:300], q[:300])
    return hm, v[300:], q[300:]


def test_pca_mlp_held_out_angle_error(trained: tuple[HandMap, np.ndarray, np.ndarray]) -> None:
    hm, v, q = trained
    pred = hm.predict(v)
    assert pred.shape == q.shape
    rms = np.sqrt(np.mean((pred - q) ** 2, axis=0))
    assert np.all(rms < 0.1), rms  # radians, per joint; the angles span 1.2 rad
    one = hm.predict(v[0])
    assert one.shape == (2,)
    np.testing.assert_allclose(one, pred[0])


def test_a_fit_in_steps_is_the_same_map(trained: tuple[HandMap, np.ndarray, np.ndarray]) -> None:
    v, q = dataset(400, 2, seed=2)
    hm = HandMap(size=SIZE)
    left = list(hm.fit_steps(v[:300], q[:300]))
    assert left == [2, 1, 0]  # the PCA, then one MLP per joint
    np.testing.assert_array_equal(hm.predict(v[300:]), trained[0].predict(v[300:]))


def test_fit_from_images_and_predict_image() -> None:
    rng = np.random.default_rng(5)
    q = rng.uniform(0.0, 1.2, (120, 1))
    imgs = [draw_hand(a) for a in q]
    hm = HandMap(size=SIZE, epochs=400).fit(imgs, q[:, 0])
    test_q = np.array([0.4])
    assert hm.predict_image(draw_hand(test_q, scale=1.5, canvas=260)).shape == (1,)
    assert abs(float(hm.predict_image(draw_hand(test_q))[0]) - 0.4) < 0.15


def test_state_json_round_trip(trained: tuple[HandMap, np.ndarray, np.ndarray]) -> None:
    hm, v, _ = trained
    d = json.loads(json.dumps(hm.to_dict()))
    hm2 = HandMap.from_dict(d)
    np.testing.assert_array_equal(hm2.predict(v), hm.predict(v))


def test_weight_decay_is_part_of_the_map(trained: tuple[HandMap, np.ndarray, np.ndarray]) -> None:
    hm, v, q = trained
    decayed = HandMap(size=hm.size, n_components=hm.n_components, epochs=hm.epochs, decay=0.5).fit(v, q)
    assert HandMap.from_dict(json.loads(json.dumps(decayed.to_dict()))).decay == 0.5
    assert not np.allclose(decayed.predict(v), hm.predict(v))


def test_predict_before_fit_raises() -> None:
    with pytest.raises(RuntimeError):
        HandMap().predict(np.zeros(32 * 32))


def test_filter_converges_to_constant_input() -> None:
    s = FilterState(None, 0.2)
    s = filter_update(s, np.zeros(3))
    target = np.array([1.0, -2.0, 0.5])
    for _ in range(100):
        s = filter_update(s, target)
    np.testing.assert_allclose(s.y, target, atol=1e-8)  # error shrinks as 0.8^t


def test_filter_is_pure_and_validates_alpha() -> None:
    s0 = FilterState(np.array([0.0]), 0.5)
    s1 = filter_update(s0, np.array([2.0]))
    assert s0.y[0] == 0.0 and s1.y[0] == 1.0
    with pytest.raises(ValueError):
        filter_update(FilterState(None, 0.0), np.zeros(1))


@settings(max_examples=50, deadline=None)
@given(
    alpha=st.floats(0.01, 1.0),
    xs=st.lists(st.floats(-10, 10), min_size=2, max_size=40),
)
def test_filter_bounded_step(alpha: float, xs: list[float]) -> None:
    s = filter_update(FilterState(None, alpha), np.array([xs[0]]))
    for x in xs[1:]:
        prev = s.y.copy()
        s = filter_update(s, np.array([x]))
        step = abs(float(s.y[0] - prev[0]))
        assert step <= alpha * abs(x - float(prev[0])) + 1e-12
        # The output stays inside the range of the inputs (a convex combination).
        assert min(xs) - 1e-9 <= float(s.y[0]) <= max(xs) + 1e-9


def test_filter_suppresses_outlier_frame() -> None:
    s = FilterState(np.array([0.5]), 0.1)
    s = filter_update(s, np.array([3.0]))  # one wrong frame from the map
    assert abs(float(s.y[0]) - 0.5) <= 0.25 + 1e-12
