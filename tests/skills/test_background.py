"""Background model and foreground segmentation (skills/background.py, thesis section 4.3.1) on drawn images.

The drawn scenes use albedos like the simulator's (sim/scenes/grasp.toml) under a Lambert shader with white light,
``pixel = round(255 * albedo * L)``, with a light level ``L`` that varies smoothly over the image between 0.6 and
1.0 (nothing clips), plus Gaussian sensor noise of 2 levels per channel, fresh in every frame. The person is the
thesis' template (Fig. 4.7): a body rectangle with a head rectangle on top, in shirt and skin colours.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from skills.background import (  # noqa: E402
    FRAMES_NEEDED,
    BackgroundModel,
    BackgroundState,
    background_probability,
    foreground_mask,
    new_state,
    normalise_by_blue,
    update,
)

SHAPE = (96, 128)
NOISE = 2.0  # sensor noise [8-bit levels, standard deviation per channel]

ALBEDO: dict[str, tuple[float, float, float]] = {
    "wall": (0.70, 0.68, 0.62),
    "floor": (0.35, 0.35, 0.37),
    "table": (0.82, 0.82, 0.80),
    "box": (0.30, 0.40, 0.85),
    "sphere": (0.90, 0.82, 0.30),
    "shirt": (0.16, 0.20, 0.42),
    "skin": (0.87, 0.66, 0.53),
}
NAMES = list(ALBEDO)


def light_field(shape: tuple[int, int]) -> np.ndarray:
    """Light level per pixel in [0.6, 1.0], varying smoothly over the image."""
    v, u = np.mgrid[: shape[0], : shape[1]].astype(np.float64)
    s = 0.5 + 0.5 * np.sin(2 * np.pi * u / 70.0 + 0.7) * np.cos(2 * np.pi * v / 90.0)
    return 0.6 + 0.4 * s


def background_labels() -> np.ndarray:
    idx = NAMES.index
    lab = np.full(SHAPE, idx("wall"), np.int32)
    cv2.rectangle(lab, (0, 60), (SHAPE[1] - 1, SHAPE[0] - 1), idx("floor"), -1)
    cv2.fillPoly(lab, [np.array([[10, 70], [120, 62], [127, 95], [0, 95]], np.int32)], idx("table"))
    cv2.rectangle(lab, (95, 50), (115, 72), idx("box"), -1)
    cv2.circle(lab, (30, 75), 8, idx("sphere"), -1)
    return lab


def with_person(lab: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The labels with the thesis' person template drawn in (body rectangle, head rectangle on top) and the
    person's true mask."""
    out = lab.copy()
    cv2.rectangle(out, (40, 35), (75, 90), NAMES.index("shirt"), -1)  # body
    cv2.rectangle(out, (50, 15), (65, 34), NAMES.index("skin"), -1)  # head
    return out, out != lab


def render(lab: np.ndarray, rng: np.random.Generator, gain: float = 1.0, noise: float = NOISE) -> np.ndarray:
    """8-bit RGB frame of ``lab`` under ``gain`` times the light field, with fresh sensor noise."""
    albedo = np.array([ALBEDO[n] for n in NAMES])[lab]
    clean = 255.0 * albedo * (gain * light_field(lab.shape))[..., None]
    return np.clip(np.round(clean + rng.normal(0.0, noise, clean.shape)), 0, 255).astype(np.uint8)


def precision_recall(mask: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    hit = float((mask & truth).sum())
    return hit / max(float(mask.sum()), 1.0), hit / max(float(truth.sum()), 1.0)


@pytest.fixture(scope="module")
def frames() -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    lab = background_labels()
    return [render(lab, rng) for _ in range(FRAMES_NEEDED)]


@pytest.fixture(scope="module")
def model(frames: list[np.ndarray]) -> BackgroundModel:
    m = BackgroundModel()
    for f in frames:
        m.learn(f)
    assert m.ready
    return m


# -------------------------------------------------------------------------------------------- feature


def test_blue_normalisation_is_the_ratios_and_ignores_a_uniform_brightness_change() -> None:
    rgb = np.array([[[200, 100, 50], [90, 60, 30], [10, 20, 0]]], np.uint8)
    f = normalise_by_blue(rgb)
    assert f.shape == (1, 3, 2) and f.dtype == np.float64
    np.testing.assert_allclose(f[0, 0], [4.0, 2.0])
    np.testing.assert_allclose(f[0, 1], [3.0, 2.0])
    # the same surfaces at 0.7 of the light (exact in 8 bits here): the same ratios
    dim = np.array([[[140, 70, 35], [63, 42, 21]]], np.uint8)
    np.testing.assert_allclose(normalise_by_blue(dim), f[:, :2])
    # no blue: B clamped to 1 level, a finite feature (R, G)
    np.testing.assert_allclose(f[0, 2], [10.0, 20.0])
    with pytest.raises(ValueError):
        normalise_by_blue(rgb.astype(np.float32))


# -------------------------------------------------------------------------------------------- model


def test_welford_state_equals_numpy_mean_and_variance_of_the_frames(frames: list[np.ndarray]) -> None:
    feats = np.stack([normalise_by_blue(f) for f in frames])
    state = new_state(feats.shape[1:])
    for x in feats:
        state = update(state, x)
    assert state.count == len(frames) and state.shape == (*SHAPE, 2)
    np.testing.assert_allclose(state.mean, feats.mean(axis=0), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(state.variance, feats.var(axis=0), rtol=1e-9, atol=1e-15)
    # the noise is real: ratio variances well above zero everywhere
    assert state.variance.min() > 1e-5


def test_update_returns_a_new_state_and_leaves_the_old_one_unchanged(frames: list[np.ndarray]) -> None:
    s0 = update(new_state((*SHAPE, 2)), normalise_by_blue(frames[0]))
    mean0, m20 = s0.mean.copy(), s0.m2.copy()
    s1 = update(s0, normalise_by_blue(frames[1]))
    assert s0.count == 1 and s1.count == 2
    np.testing.assert_array_equal(s0.mean, mean0)
    np.testing.assert_array_equal(s0.m2, m20)
    assert not np.array_equal(s1.mean, mean0)
    with pytest.raises(ValueError):  # the arrays are read-only
        s1.mean[0, 0, 0] = 1.0
    with pytest.raises(ValueError):
        update(s1, np.zeros((SHAPE[0], SHAPE[1] + 1, 2)))


def test_background_probability_is_the_relative_gaussian_likelihood_with_a_variance_floor() -> None:
    # one pixel, two channels: samples (1, 10), (3, 10) -> mean (2, 10), variance (1, 0)
    state = new_state((1, 1, 2))
    for x in ((1.0, 10.0), (3.0, 10.0)):
        state = update(state, np.array([[x]]))
    np.testing.assert_allclose(state.variance, [[[1.0, 0.0]]])
    np.testing.assert_allclose(background_probability(state, np.array([[[2.0, 10.0]]]), min_std=0.5), [[1.0]])
    # d^2 = (4 - 2)^2 / 1 + (10.2 - 10)^2 / 0.5^2: the zero variance is floored at min_std^2
    p = background_probability(state, np.array([[[4.0, 10.2]]]), min_std=0.5)
    np.testing.assert_allclose(p, [[np.exp(-0.5 * (4.0 + 0.16))]])
    with pytest.raises(ValueError):
        background_probability(new_state((1, 1, 2)), np.zeros((1, 1, 2)))


def test_the_threshold_is_the_false_alarm_rate_of_a_two_channel_gaussian_background() -> None:
    # exp(-d^2 / 2) is the chi-square (2 dof) survival function: uniform on [0, 1] for background pixels
    rng = np.random.default_rng(1)
    mu = rng.uniform(0.5, 2.0, (64, 64, 2))
    sd = rng.uniform(0.05, 0.3, (64, 64, 2))
    state = new_state(mu.shape)
    for _ in range(400):
        state = update(state, mu + sd * rng.normal(size=mu.shape))
    p = background_probability(state, mu + sd * rng.normal(size=mu.shape), min_std=1e-6)
    for t in (0.05, 0.2, 0.5):
        assert abs(float((p < t).mean()) - t) < 0.02, t
    # unopened, the mask flags about a fraction `threshold`; opened, none of these isolated pixels survive
    frame = mu + sd * rng.normal(size=mu.shape)
    assert 0.05 < foreground_mask(state, frame, 0.1, 1e-6, open_size=0).mean() < 0.15
    assert foreground_mask(state, frame, 0.1, 1e-6).mean() < 0.002


# -------------------------------------------------------------------------------------------- segmentation


def test_ready_only_after_the_initialisation_frames(frames: list[np.ndarray]) -> None:
    m = BackgroundModel()
    assert not m.ready and m.state is None and m.count == 0
    for f in frames[:-1]:
        assert not m.learn(f)
    assert not m.ready and m.count == FRAMES_NEEDED - 1 == 99
    with pytest.raises(RuntimeError):
        m.foreground(frames[0])
    with pytest.raises(RuntimeError):
        m.probability(frames[0])
    assert m.learn(frames[-1]) and m.ready


def test_a_person_is_foreground_and_the_rest_background(model: BackgroundModel) -> None:
    rng = np.random.default_rng(2)
    lab, person = with_person(background_labels())
    rgb = render(lab, rng)
    fg = model.foreground(rgb)
    assert fg.shape == SHAPE and fg.dtype == bool
    precision, recall = precision_recall(fg, person)
    assert precision > 0.95 and recall > 0.95, (precision, recall)
    # an empty scene: (almost) nothing moves
    assert model.foreground(render(background_labels(), rng)).mean() < 0.005
    p = model.probability(rgb)
    assert p.min() >= 0.0 and p.max() <= 1.0
    assert np.median(p[person]) < 1e-6 and np.median(p[~person]) > 0.3


def test_under_a_global_dimming_the_background_stays_background_but_not_in_raw_rgb(
    model: BackgroundModel, frames: list[np.ndarray]
) -> None:
    rng = np.random.default_rng(3)
    lab, person = with_person(background_labels())
    dim = render(lab, rng, gain=0.7)  # the whole scene at 0.7 of the light
    fg = model.foreground(dim)
    precision, recall = precision_recall(fg, person)
    assert precision > 0.95 and recall > 0.95, (precision, recall)
    assert fg[~person].mean() < 0.01
    # the same Gaussian model on raw RGB levels (floor: 1 level) calls nearly all the dimmed background motion
    raw = new_state((*SHAPE, 3))
    for f in frames:
        raw = update(raw, f.astype(np.float64))
    raw_fg = foreground_mask(raw, dim.astype(np.float64), min_std=1.0)
    assert raw_fg[~person].mean() > 0.9
    # while with the light unchanged the raw model is fine: the failure is the brightness, not the model
    same = render(background_labels(), rng)
    assert foreground_mask(raw, same.astype(np.float64), min_std=1.0).mean() < 0.005


def test_a_noise_free_render_needs_the_variance_floor() -> None:
    lab, person = with_person(background_labels())
    clean = render(background_labels(), np.random.default_rng(0), noise=0.0)
    state = new_state((*SHAPE, 2))
    for _ in range(3):
        state = update(state, normalise_by_blue(clean))
    assert np.all(state.variance == 0.0)
    # the same static scene dimmed: rounding moves the ratios slightly, the default floor (MIN_STD) absorbs it ...
    dim = normalise_by_blue(render(background_labels(), np.random.default_rng(0), gain=0.7, noise=0.0))
    assert foreground_mask(state, dim).mean() < 0.005
    # ... which a floor far below the rounding does not
    assert foreground_mask(state, dim, min_std=1e-4, open_size=0).mean() > 0.3
    # and the person is still found against the zero-variance model
    rgb = render(lab, np.random.default_rng(0), noise=0.0)
    precision, recall = precision_recall(foreground_mask(state, normalise_by_blue(rgb)), person)
    assert precision > 0.99 and recall > 0.99, (precision, recall)


# -------------------------------------------------------------------------------------------- state


def test_state_round_trips_through_a_json_dict(model: BackgroundModel, frames: list[np.ndarray]) -> None:
    state = model.state
    assert state is not None
    d = json.loads(json.dumps(state.to_dict()))
    back = BackgroundState.from_dict(d)
    assert back.count == state.count == FRAMES_NEEDED and back.shape == state.shape
    np.testing.assert_array_equal(back.mean, state.mean)
    np.testing.assert_array_equal(back.m2, state.m2)
    resumed = BackgroundModel.from_state(back)
    assert resumed.ready
    rgb = render(with_person(background_labels())[0], np.random.default_rng(4))
    np.testing.assert_array_equal(resumed.probability(rgb), model.probability(rgb))
    np.testing.assert_array_equal(resumed.foreground(rgb), model.foreground(rgb))
    # a model needing more frames than the state holds is not ready
    assert not BackgroundModel.from_state(back, frames_needed=FRAMES_NEEDED + 1).ready
    with pytest.raises(ValueError):
        BackgroundState.from_dict({**d, "shape": [1, 2, 3]})
