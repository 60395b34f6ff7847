"""Neural skin-colour segmentation, majority operator, largest blob and Kalman tracking of the hand
(skills/skin_net.py, thesis section 4.3.1) on drawn images.

The drawn scenes use the simulator's albedos (sim/scene_config.py) under its Lambert shader with white light,
``pixel = round(255 * min(albedo * L, 1))``, with a light level ``L`` that varies over the image between 0.45
(ambient only) and 1.2 (ambient + directional), so that every surface, the hand included, is seen at every
brightness; the test images also get 8-bit Gaussian noise.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")
pytest.importorskip("sklearn")

from skills.skin_net import (  # noqa: E402
    Blob,
    HandObservation,
    HandTracker,
    KalmanConfig,
    SkinNet,
    chroma_features,
    find_hand,
    hue_saturation,
    largest_blob,
    majority_filter,
    skin_mask,
    train_skin_net,
    training_samples,
)

LIGHT = np.linspace(0.45, 1.2, 151)

ALBEDO: dict[str, tuple[float, float, float]] = {
    "floor": (0.35, 0.35, 0.37),
    "table": (0.82, 0.82, 0.80),
    "shirt": (0.28, 0.30, 0.40),
    "skin": (0.87, 0.66, 0.53),
    "hair": (0.15, 0.10, 0.07),
    "robot_hand": (0.90, 0.90, 0.86),
    "robot_arm": (0.35, 0.45, 0.60),
    "small_sphere": (0.90, 0.10, 0.10),
    "large_sphere": (0.95, 0.82, 0.10),
    "box": (0.10, 0.30, 0.90),
    "sky": (0.0, 0.0, 0.0),
}
NAMES = list(ALBEDO)
IDX = {n: i for i, n in enumerate(NAMES)}


def light_field(shape: tuple[int, int], period: float = 90.0, phase: float = 0.7) -> np.ndarray:
    """Light level per pixel in [0.45, 1.2], spanning the whole range over every ``period`` pixels."""
    v, u = np.mgrid[: shape[0], : shape[1]].astype(np.float64)
    s = 0.5 + 0.5 * np.sin(2 * np.pi * u / period + phase) * np.cos(2 * np.pi * v / (1.3 * period))
    return 0.45 + 0.75 * s


def render(labels: np.ndarray, light: np.ndarray, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    albedo = np.array([ALBEDO[n] for n in NAMES])[labels]
    img = 255 * np.minimum(albedo * light[..., None], 1.0)
    if noise:
        img = img + np.random.default_rng(seed).normal(0.0, noise, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def draw_hand(labels: np.ndarray, centre: tuple[int, int], scale: float = 1.0, label: int | None = None) -> None:
    """A hand seen from above, palm down, fingers towards -v (palm, four fingers, a thumb, the wrist)."""
    lab = IDX["skin"] if label is None else label
    cu, cv_ = centre
    s = scale
    palm = np.array([[cu - 11 * s, cv_ - 10 * s], [cu + 11 * s, cv_ - 10 * s], [cu + 9 * s, cv_ + 12 * s],
                     [cu - 9 * s, cv_ + 12 * s]], np.int32)
    cv2.fillPoly(labels, [palm], lab)
    for k, length in enumerate((18, 22, 20, 15)):
        x = int(round(cu - 8 * s + k * 5.5 * s))
        cv2.line(labels, (x, int(cv_ - 10 * s)), (x, int(cv_ - (10 + length) * s)), lab, max(2, int(round(3 * s))))
    cv2.line(labels, (int(cu - 10 * s), int(cv_ + 2 * s)), (int(cu - 24 * s), int(cv_ - 8 * s)), lab,
             max(2, int(round(4 * s))))
    cv2.rectangle(labels, (int(cu - 6 * s), int(cv_ + 12 * s)), (int(cu + 6 * s), int(cv_ + 18 * s)), lab, -1)


def draw_scene(
    hand_centre: tuple[int, int] = (200, 160),
    *,
    hand_scale: float = 1.0,
    face_radius: int = 0,
    face_centre: tuple[int, int] = (65, 30),
    period: float = 90.0,
    phase: float = 0.7,
    noise: float = 0.0,
    seed: int = 0,
    canvas: tuple[int, int] = (240, 320),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """RGB image, the true hand mask and the true all-skin mask (bool) of a drawn scene: floor, the demonstrator's
    torso (shirt), hair, optionally a face of ``face_radius``, an arm in its sleeve ending in the hand, the table
    with the three grasp objects, the robot's arm and white hand."""
    lab = np.full(canvas, IDX["floor"], np.int32)
    cv2.rectangle(lab, (0, 0), (canvas[1] - 1, 8), IDX["sky"], -1)
    cv2.fillPoly(lab, [np.array([[0, 150], [319, 120], [319, 239], [0, 239]], np.int32)], IDX["table"])
    cv2.rectangle(lab, (20, 60), (110, 150), IDX["shirt"], -1)
    cv2.ellipse(lab, (face_centre[0], face_centre[1] - 10), (24, 12), 0, 0, 360, IDX["hair"], -1)
    if face_radius:
        cv2.circle(lab, face_centre, face_radius, IDX["skin"], -1)
    cv2.circle(lab, (250, 200), 9, IDX["small_sphere"], -1)
    cv2.circle(lab, (150, 195), 22, IDX["large_sphere"], -1)
    cv2.rectangle(lab, (280, 140), (305, 175), IDX["box"], -1)
    cv2.line(lab, (319, 235), (275, 225), IDX["robot_arm"], 14)
    cv2.rectangle(lab, (245, 215), (272, 236), IDX["robot_hand"], -1)
    cv2.line(lab, (100, 75), (hand_centre[0], hand_centre[1] + int(22 * hand_scale)), IDX["shirt"], 12)
    hand = np.zeros(canvas, np.uint8)
    draw_hand(lab, hand_centre, hand_scale)
    draw_hand(hand, hand_centre, hand_scale, label=255)
    rgb = render(lab, light_field(canvas, period, phase), noise, seed)
    return rgb, hand > 0, lab == IDX["skin"]


def rates(mask: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """Precision and recall of a bool mask against a bool truth."""
    tp = float((mask & truth).sum())
    return tp / max(float(mask.sum()), 1.0), tp / max(float(truth.sum()), 1.0)


@pytest.fixture(scope="module")
def net() -> SkinNet:
    rgb, hand, _ = draw_scene(noise=2.0, seed=100)  # no face: the only skin is the hand
    return train_skin_net(rgb, hand, seed=0)


# -------------------------------------------------------------------------------------------- colour features


def test_hue_and_saturation_do_not_depend_on_the_light_level() -> None:
    row = np.round(255 * np.minimum(np.asarray(ALBEDO["skin"]) * LIGHT[:, None], 1.0)).astype(np.uint8)[None]
    hs = hue_saturation(row)[0]
    assert hs.shape == (len(LIGHT), 2) and hs.dtype == np.float32
    # 22.9 degrees and 0.39 unclipped; the clipped highlights (L > 1.15) move them to 25.7 and 0.36
    assert 22.0 < hs[:, 0].min() and hs[:, 0].max() < 26.5
    assert 0.35 < hs[:, 1].min() and hs[:, 1].max() < 0.40
    f = chroma_features(hs)
    np.testing.assert_allclose(np.hypot(f[:, 0], f[:, 1]), hs[:, 1], rtol=1e-6)
    # a grey pixel sits at the origin of the colour disc whatever its (undefined) hue
    grey = hue_saturation(np.full((1, 1, 3), 128, np.uint8))
    np.testing.assert_allclose(chroma_features(grey), 0.0, atol=1e-9)


# -------------------------------------------------------------------------------------------- the network


def test_every_skin_shade_is_skin_and_no_other_scene_colour_is(net: SkinNet) -> None:
    rows = np.stack([np.round(255 * np.minimum(np.asarray(ALBEDO[n]) * LIGHT[:, None], 1.0)) for n in NAMES])
    p = net.probability(rows.astype(np.uint8))  # (colours, lights)
    assert p.shape == (len(NAMES), len(LIGHT))
    assert p[IDX["skin"]].min() > 0.9
    for n in NAMES:
        if n != "skin":
            assert p[IDX[n]].max() < 0.1, f"{n}: p {p[IDX[n]].max():.2f}"
    assert net.n_hidden == 3


def test_skin_is_found_in_another_image_with_precision_and_recall_above_90_percent(net: SkinNet) -> None:
    # another layout (a face, the hand elsewhere, bigger), another light field, noise
    rgb, _, skin = draw_scene((120, 185), hand_scale=1.3, face_radius=14, period=70.0, phase=2.1, noise=2.0,
                              seed=3)
    raw = net.probability(rgb) >= 0.5
    mask = skin_mask(rgb, net)
    p_raw, r_raw = rates(raw, skin)
    p, r = rates(mask, skin)
    assert p > 0.9 and r > 0.9, (p, r)
    assert p_raw > 0.9 and r_raw > 0.9, (p_raw, r_raw)


def test_dark_hair_has_the_skin_hue_but_is_never_skin(net: SkinNet) -> None:
    hair = np.round(255 * np.minimum(np.asarray(ALBEDO["hair"]) * LIGHT[:, None], 1.0)).astype(np.uint8)[None]
    hs = hue_saturation(hair)[0]
    assert np.all(np.abs(hs[:, 0] - 23.0) < 6.0)  # the skin's hue, up to 8-bit rounding of dark pixels
    # the network alone calls it skin; the gate on V rules it out
    assert net.feature_probability(chroma_features(hs)).min() > 0.5
    assert np.all(net.probability(hair) == 0.0)


def test_training_is_deterministic_with_a_seed() -> None:
    rgb, hand, _ = draw_scene(noise=2.0, seed=100)
    kw = {"max_samples": 600, "restarts": 2}  # small: determinism does not depend on the size
    a, b = train_skin_net(rgb, hand, seed=5, **kw), train_skin_net(rgb, hand, seed=5, **kw)
    c = train_skin_net(rgb, hand, seed=6, **kw)
    assert a.to_dict() == b.to_dict()
    assert not np.array_equal(a.w_hidden, c.w_hidden)


def test_training_set_is_balanced_colour_stratified_and_gated() -> None:
    rgb, hand, _ = draw_scene(noise=2.0, seed=100)
    x, y = training_samples(rgb, hand, seed=0, max_samples=1000)
    assert x.shape == (1000, 2) and y.tolist() == [1] * 500 + [0] * 500
    # the small red sphere (hue 0, saturation 0.89) is rare among the pixels but not among the samples
    red = np.hypot(x[:, 0] - 0.89, x[:, 1]) < 0.1
    xu, _ = training_samples(rgb, hand, seed=0, max_samples=1000, colour_cell=None)
    red_uniform = np.hypot(xu[:, 0] - 0.89, xu[:, 1]) < 0.1
    assert red_uniform.sum() < 10 and red.sum() > 3 * max(red_uniform.sum(), 1)
    # the saturation gate: no sample below it (the grey table, floor and robot hand are in the default set)
    xs, _ = training_samples(rgb, hand, seed=0, max_samples=1000, min_saturation=0.1)
    assert np.hypot(xs[:, 0], xs[:, 1]).min() >= 0.1 - 1e-6
    assert np.hypot(x[:, 0], x[:, 1]).min() < 0.05
    with pytest.raises(ValueError):
        training_samples(rgb, np.zeros_like(hand))
    with pytest.raises(ValueError):  # no hand pixel is that bright
        training_samples(rgb, hand, min_value=1.01)


def test_numpy_evaluation_matches_sklearn() -> None:
    from sklearn.neural_network import MLPClassifier

    rgb, hand, _ = draw_scene(noise=2.0, seed=100)
    x, y = training_samples(rgb, hand, seed=2)
    m, s = x.mean(axis=0), x.std(axis=0)
    for activation in ("logistic", "tanh"):
        clf = MLPClassifier(hidden_layer_sizes=(3,), activation=activation, solver="lbfgs", max_iter=200,
                            random_state=2).fit((x - m) / s, y)
        net = SkinNet.from_classifier(clf, m, s)
        assert net.activation == activation and net.n_hidden == 3
        grid = np.stack(np.meshgrid(np.linspace(-1, 1, 41), np.linspace(-1, 1, 41)), axis=-1).reshape(-1, 2)
        probe = np.concatenate([x, grid])
        np.testing.assert_allclose(net.feature_probability(probe), clf.predict_proba((probe - m) / s)[:, 1],
                                   rtol=1e-9, atol=1e-12)


def test_skin_net_dict_round_trip_gives_identical_probabilities(net: SkinNet) -> None:
    rgb, _, _ = draw_scene((150, 170), face_radius=12, noise=2.0, seed=1)
    back = SkinNet.from_dict(json.loads(json.dumps(net.to_dict())))
    np.testing.assert_array_equal(back.probability(rgb), net.probability(rgb))
    with pytest.raises(ValueError):
        SkinNet.from_dict({**net.to_dict(), "w_out": [1.0, 2.0]})


# -------------------------------------------------------------------------------------------- majority, blob


def test_majority_filter_removes_specks_and_keeps_a_5_pixel_bar() -> None:
    mask = np.zeros((60, 80), bool)
    mask[20:25, 10:70] = True  # a bar 5 pixels wide
    specks = [(5, 5), (50, 40), (40, 75), (10, 40)]
    for v, u in specks:
        mask[v, u] = True
    mask[45, 10:12] = True  # a 2-pixel speck
    mask[22, 40] = False  # a pinhole in the bar
    out = majority_filter(mask)
    assert out.dtype == bool and out.shape == mask.shape
    for v, u in specks:
        assert not out[v, u]
    assert not out[45, 10:12].any()
    assert out[20:25, 11:69].all()  # the bar, pinhole filled; only its four corner pixels go
    assert out.sum() == 5 * 60 - 4
    assert not out[:20].any() and not out[25:].any()
    with pytest.raises(ValueError):
        majority_filter(mask, 4)


def test_largest_blob_is_the_hand_not_the_smaller_face(net: SkinNet) -> None:
    rgb, hand, skin = draw_scene((210, 170), hand_scale=1.5, face_radius=14, noise=2.0, seed=4)
    assert (skin & ~hand).sum() < hand.sum()  # the face is skin too, and smaller
    blob = largest_blob(skin_mask(rgb, net), min_area=30)
    assert blob is not None
    vs, us = np.nonzero(hand)
    assert abs(blob.centroid_uv[0] - us.mean()) < 1.5 and abs(blob.centroid_uv[1] - vs.mean()) < 1.5
    assert abs(blob.area - hand.sum()) < 0.1 * hand.sum()
    x, y, w, h = blob.bbox
    assert x <= us.min() + 1 and y <= vs.min() + 1 and x + w >= us.max() and y + h >= vs.max()


def test_largest_blob_none_below_min_area_and_ties_to_first() -> None:
    mask = np.zeros((30, 30), bool)
    assert largest_blob(mask) is None
    mask[2:6, 2:6] = True  # 16 px
    mask[20:24, 20:24] = True  # 16 px
    assert largest_blob(mask, min_area=17) is None
    b = largest_blob(mask, min_area=16)
    assert b is not None and b.area == 16 and b.bbox == (2, 2, 4, 4) and b.centroid_uv == (3.5, 3.5)
    assert Blob.from_dict(json.loads(json.dumps(b.to_dict()))) == b


# -------------------------------------------------------------------------------------------- Kalman tracking


def track(n: int = 60, sigma: float = 3.0, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n, dtype=np.float64)
    truth = np.stack([40.0 + 2.0 * t, 180.0 - 1.5 * t], axis=1)
    return truth, truth + np.random.default_rng(seed).normal(0.0, sigma, truth.shape)


def test_tracker_follows_a_constant_velocity_track_better_than_the_measurements() -> None:
    truth, meas = track()
    tracker = HandTracker(KalmanConfig(measurement_std=3.0, acceleration_std=0.05))
    est = np.array([tracker.step(z) for z in meas])
    burn = 10
    rms_est = np.sqrt(np.mean(np.sum((est[burn:] - truth[burn:]) ** 2, axis=1)))
    rms_meas = np.sqrt(np.mean(np.sum((meas[burn:] - truth[burn:]) ** 2, axis=1)))
    assert rms_est < 0.6 * rms_meas, (rms_est, rms_meas)
    v = tracker.velocity
    assert v is not None and np.allclose(v, (2.0, -1.5), atol=0.3)


def test_tracker_predicts_through_a_3_frame_gap_and_is_lost_after_max_missing() -> None:
    truth, meas = track()
    tracker = HandTracker(KalmanConfig(measurement_std=3.0, acceleration_std=0.05, max_missing=3))
    for z in meas[:30]:
        tracker.step(z)
    for k in range(30, 33):  # three frames without a hand: predictions on the track
        est = tracker.step(None)
        assert est is not None and np.linalg.norm(est - truth[k]) < 3.0, (k, est, truth[k])
        assert not tracker.lost and tracker.missing == k - 29
    est = tracker.step(meas[33])
    assert est is not None and np.linalg.norm(est - truth[33]) < 3.0 and tracker.missing == 0
    for _ in range(3):
        assert tracker.step(None) is not None
    assert tracker.step(None) is None  # miss max_missing + 1: lost, no guess
    assert tracker.lost and not tracker.active and tracker.position is None
    assert tracker.step(None) is None
    est = tracker.step((5.0, 6.0))  # a measurement starts a new track there
    assert est is not None and np.array_equal(est, (5.0, 6.0)) and not tracker.lost


def test_tracker_state_round_trip_gives_identical_outputs() -> None:
    _, meas = track(seed=1)
    a = HandTracker(KalmanConfig(measurement_std=3.0, acceleration_std=0.1, max_missing=2))
    for z in meas[:20]:
        a.step(z)
    a.step(None)
    b = HandTracker.from_state(json.loads(json.dumps(a.state)))
    assert b.state == a.state
    seq: list[np.ndarray | None] = [*meas[20:30], None, None, None, *meas[30:40]]
    out_a = [a.step(z) for z in seq]
    out_b = [b.step(z) for z in seq]
    for x, y in zip(out_a, out_b, strict=True):
        assert (x is None) == (y is None)
        if x is not None:
            np.testing.assert_array_equal(x, y)
    assert out_a[12] is None  # the third miss with max_missing 2 drops the track
    assert a.state == b.state
    # the thin predict / correct calls, from a restored state as well
    c = HandTracker.from_state(json.loads(json.dumps(a.state)))
    for t in (a, c):
        t.predict()
    np.testing.assert_array_equal(a.correct(meas[40]), c.correct(meas[40]))
    np.testing.assert_array_equal(a.covariance, c.covariance)
    with pytest.raises(ValueError):
        KalmanConfig(measurement_std=0.0)


# -------------------------------------------------------------------------------------------- the chain


def test_find_hand_tracks_a_moving_hand_and_predicts_when_it_is_hidden(net: SkinNet) -> None:
    tracker = HandTracker(KalmanConfig(measurement_std=1.0, acceleration_std=0.5, max_missing=2))
    centres = [(140 + 6 * k, 170 - 2 * k) for k in range(5)]
    for k, c in enumerate(centres):
        rgb, hand, _ = draw_scene(c, face_radius=10, noise=2.0, seed=10 + k)
        obs = find_hand(rgb, net, tracker)
        assert isinstance(obs, HandObservation) and obs.blob is not None and not obs.predicted
        vs, us = np.nonzero(hand)
        assert abs(obs.blob.centroid_uv[0] - us.mean()) < 1.5 and abs(obs.blob.centroid_uv[1] - vs.mean()) < 1.5
    # the hand leaves: a scene of the same layout with no skin at all
    rgb, hand, _ = draw_scene(centres[-1], noise=2.0, seed=20)
    empty = np.where(hand[..., None], np.uint8(60), rgb)  # the hand's pixels painted a dark grey
    assert find_hand(empty, net) is None
    obs = find_hand(empty, net, tracker)
    assert obs is not None and obs.blob is None and obs.predicted
    assert obs.velocity is not None and obs.velocity[0] > 3.0
    assert find_hand(empty, net, tracker) is not None
    assert find_hand(empty, net, tracker) is None and tracker.lost
    assert HandObservation.from_dict(json.loads(json.dumps(obs.to_dict()))) == obs
