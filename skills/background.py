"""Background model and motion (foreground) segmentation of an eye image (Lopes 2006, section 4.3.1, "Vision
system").

The thesis: "During initialization, the background is estimated by modeling the intensity of each pixel as a
Gaussian random variable. We need about 100 frames to obtain a good model. After this process, we can estimate
the probability of each pixel belonging to the background. In order to increase the robustness of segmentation to
illumination variations, we use RGB color representation normalized by the blue channel." and "Having a model of
the background, we can determine the areas in the image where motion has been observed." Here:

1. **Feature** (:func:`normalise_by_blue`): every pixel becomes ``(R / B, G / B)`` (dimensionless ratios, ``B``
   clamped to at least 1 level). A change of illumination that scales a pixel's three channels by the same
   factor (a white light brighter or dimmer, the camera's exposure) leaves both ratios unchanged. The third
   component of "RGB normalised by B", ``B / B = 1``, carries nothing and is dropped; no brightness channel is
   kept, because keeping one would bring back exactly the illumination sensitivity the normalisation removes.
   The cost: a foreground whose channel ratios equal the background's (a grey shirt over a grey wall, a shadow)
   is invisible, and a dark pixel's ratios are noisy (the sensor's noise is divided by a small ``B``; the
   per-pixel variance learns it, at the price of a wider tolerance there).
2. **Model** (:class:`BackgroundState`, :func:`new_state`, :func:`update`): each pixel's feature is a Gaussian
   with a diagonal covariance, its per-channel mean and variance estimated online with Welford's algorithm
   (``count``, ``mean``, ``m2`` = sum of squared deviations from the running mean; variance ``m2 / count``, the
   maximum-likelihood estimate, numpy's ``var`` with ``ddof=0``), one :func:`update` per initialisation frame
   (the thesis' "about 100", :data:`FRAMES_NEEDED`). Welford's recurrence is numerically stable (no
   cancellation of a large sum of squares) and needs no stored frames. Each update returns a new state.
3. **Probability of background** (:func:`background_probability`): ``p = exp(-d^2 / 2)`` with ``d^2 = sum_c
   (x_c - mean_c)^2 / max(var_c, min_std^2)``, the squared Mahalanobis distance: the Gaussian's likelihood
   relative to its peak, in [0, 1], 1 at the mean (the normalising constant would make pixels of different
   variances incomparable). With two channels ``d^2`` of a true background pixel is chi-square with 2 degrees
   of freedom, whose survival function is ``exp(-d^2 / 2)``: ``p`` is then uniform on [0, 1], so a threshold
   ``t`` on ``p`` flags a fraction ``t`` of the background's pixels (before the variance floor and the opening,
   which both lower it). The variance floor ``min_std`` (:data:`MIN_STD`, feature units) is needed because a
   rendered static scene has no noise: its learned variance is zero and any change would be infinitely
   improbable; see :data:`MIN_STD` for its value.
4. **Foreground** (:func:`foreground_mask`): ``p < threshold`` (:data:`THRESHOLD`), opened with an
   ``open_size`` x ``open_size`` square (``cv2.morphologyEx``, ``MORPH_OPEN``) so isolated false alarms go and
   the person, tens of pixels across, stays (parts thinner than ``open_size`` pixels go too: the hand's fingers
   are found by :mod:`skills.skin`, not here).

:class:`BackgroundModel` holds a state and chains these on RGB images: :meth:`BackgroundModel.learn` per
initialisation frame, :attr:`BackgroundModel.ready` after ``frames_needed`` of them,
:meth:`BackgroundModel.probability` and :meth:`BackgroundModel.foreground`.

Shapes: images ``(H, W, 3)`` uint8 RGB (the simulator's eye images); features ``(H, W, C)`` float64 (``C = 2``
for :func:`normalise_by_blue`; the pure functions accept any ``C``, e.g. raw RGB as float, so the normalisation
can be compared with no normalisation); probabilities ``(H, W)`` float64 in [0, 1]; masks ``(H, W)`` bool.
Pure functions: numpy and OpenCV only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

FRAMES_NEEDED = 100
"""Initialisation frames before the model is used: "We need about 100 frames to obtain a good model" (4.3.1).
With 100 samples a variance is estimated within about 14 % (one standard error, ``sqrt(2 / 100)``)."""

MIN_STD = 0.02
"""Floor of each channel's standard deviation [ratio units of :func:`normalise_by_blue`]. A rendered static scene
has zero variance, and even a real one may have none in saturated pixels; without a floor the next frame's 8-bit
rounding alone would make the background improbable. Rounding ``R`` and ``B`` by half a level moves ``R / B`` by
up to ``0.5 (1 + R / B) / B``: 0.02 for a grey pixel at ``B = 50`` levels. So pixels brighter than about 50 levels
in blue tolerate the rounding after any brightness change; with :data:`THRESHOLD` a noise-free pixel stays
background while its ratios move by less than about 0.06 (``d < 3``), far below the ratio differences between the
scenes' colours (tenths and more). For other features (e.g. raw RGB levels) pass a floor in their units."""

THRESHOLD = 0.01
"""Foreground when the background probability is below this: ``d^2 > 9.2`` (``d > 3``); for a two-channel
Gaussian background pixel, a false-alarm rate of 1 % before the opening (see the module docstring)."""

OPEN_SIZE = 3
"""Side [pixels] of the square structuring element of the opening of the foreground mask; 0 or 1: no opening. A
3 x 3 opening keeps a pixel only inside a fully flagged 3 x 3 block, which independent 1 % false alarms form with
probability about ``9 * 0.01^9``."""


@dataclass(frozen=True, eq=False)
class BackgroundState:
    """Welford accumulator of the per-pixel Gaussian background model.

    ``count``: frames seen. ``mean``: ``(H, W, C)`` running mean of the feature. ``m2``: ``(H, W, C)`` sum of
    squared deviations from the running mean (feature units squared). Arrays are float64 copies, read-only, so a
    state never changes once made (:func:`update` returns a new one)."""

    count: int
    mean: np.ndarray
    m2: np.ndarray

    def __post_init__(self) -> None:
        mean = np.array(self.mean, np.float64)
        m2 = np.array(self.m2, np.float64)
        if mean.ndim != 3 or mean.shape != m2.shape:
            raise ValueError(f"BackgroundState: mean and m2 must both be (H, W, C), got {mean.shape}, {m2.shape}")
        if int(self.count) != self.count or self.count < 0:
            raise ValueError(f"BackgroundState: count must be a non-negative integer, got {self.count}")
        mean.setflags(write=False)
        m2.setflags(write=False)
        object.__setattr__(self, "count", int(self.count))
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "m2", m2)

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(H, W, C)`` of the features the model takes."""
        h, w, c = self.mean.shape
        return h, w, c

    @property
    def variance(self) -> np.ndarray:
        """``(H, W, C)`` per-channel variance ``m2 / count`` (maximum likelihood, ``ddof=0``); zeros before the
        first frame."""
        return self.m2 / max(self.count, 1)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe state: ``count``, ``shape`` and ``mean``, ``m2`` as nested lists ``H x W x C``."""
        return {"count": self.count, "shape": list(self.shape), "mean": self.mean.tolist(), "m2": self.m2.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> BackgroundState:
        """Inverse of :meth:`to_dict` (``mean``, ``m2`` as nested lists or arrays)."""
        state = cls(int(d["count"]), np.asarray(d["mean"], np.float64), np.asarray(d["m2"], np.float64))
        if "shape" in d and list(state.shape) != [int(v) for v in d["shape"]]:
            raise ValueError(f"BackgroundState.from_dict: shape {d['shape']} but arrays {state.shape}")
        return state


def _check_rgb(rgb: np.ndarray) -> None:
    if not isinstance(rgb, np.ndarray) or rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"expected an H x W x 3 uint8 RGB image, got {getattr(rgb, 'shape', None)}")


def _check_feature(state: BackgroundState, feat: np.ndarray) -> np.ndarray:
    x = np.asarray(feat, np.float64)
    if x.shape != state.mean.shape:
        raise ValueError(f"feature of shape {x.shape} for a background model of shape {state.shape}")
    return x


def normalise_by_blue(rgb: np.ndarray) -> np.ndarray:
    """``(H, W, 2)`` float64 feature ``(R / B, G / B)`` [dimensionless] of an ``(H, W, 3)`` uint8 RGB image.

    ``B`` is clamped to at least 1 level: a black pixel, or a saturated red or green with no blue, would divide
    by zero; 1 is the smallest non-zero 8-bit level, so every ratio with ``B >= 1`` is exact and a ``B = 0``
    pixel gets the finite feature ``(R, G)`` (in levels), as if it had the least measurable blue."""
    _check_rgb(rgb)
    p = rgb.astype(np.float64)
    return p[..., :2] / np.maximum(p[..., 2:3], 1.0)


def new_state(shape: tuple[int, ...]) -> BackgroundState:
    """Empty model (no frame seen) for features of ``shape`` ``(H, W, C)``."""
    if len(shape) != 3 or min(shape) < 1:
        raise ValueError(f"new_state: shape must be (H, W, C) with positive sizes, got {shape}")
    zeros = np.zeros(tuple(int(s) for s in shape), np.float64)
    return BackgroundState(0, zeros, zeros)


def update(state: BackgroundState, frame_feat: np.ndarray) -> BackgroundState:
    """New state with one more frame's feature ``(H, W, C)`` (Welford's recurrence; ``state`` is unchanged)."""
    x = _check_feature(state, frame_feat)
    n = state.count + 1
    delta = x - state.mean
    mean = state.mean + delta / n
    # delta against the old mean times the deviation from the new mean: Welford's stable increment of m2
    m2 = state.m2 + delta * (x - mean)
    return BackgroundState(n, mean, m2)


def background_probability(state: BackgroundState, frame_feat: np.ndarray, min_std: float = MIN_STD) -> np.ndarray:
    """``(H, W)`` probability-like score in [0, 1] that each pixel of the feature ``(H, W, C)`` is background.

    ``exp(-d^2 / 2)``, ``d^2`` the squared Mahalanobis distance to the pixel's Gaussian with a diagonal
    covariance whose variances are floored at ``min_std^2`` (feature units; :data:`MIN_STD`): the likelihood
    relative to the Gaussian's peak."""
    if state.count < 1:
        raise ValueError("background_probability: the model has seen no frame")
    if min_std <= 0:
        raise ValueError(f"background_probability: min_std must be positive, got {min_std}")
    x = _check_feature(state, frame_feat)
    var = np.maximum(state.variance, float(min_std) ** 2)
    d2 = np.sum((x - state.mean) ** 2 / var, axis=-1)
    return np.exp(-0.5 * d2)


def foreground_mask(
    state: BackgroundState,
    frame_feat: np.ndarray,
    threshold: float = THRESHOLD,
    min_std: float = MIN_STD,
    open_size: int = OPEN_SIZE,
) -> np.ndarray:
    """``(H, W)`` bool: pixels whose background probability is below ``threshold`` ("where motion has been
    observed"), opened with an ``open_size`` x ``open_size`` square (0 or 1: not opened)."""
    if not 0.0 < threshold < 1.0:
        raise ValueError(f"foreground_mask: threshold must be in (0, 1), got {threshold}")
    mask = background_probability(state, frame_feat, min_std) < threshold
    if open_size > 1:
        kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (int(open_size), int(open_size)))
        mask = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, kernel) > 0
    return mask


class BackgroundModel:
    """The per-pixel Gaussian background of blue-normalised RGB (:func:`normalise_by_blue`) for one camera.

    Call :meth:`learn` with each initialisation frame ``(H, W, 3)`` uint8; once :attr:`ready` (``frames_needed``
    frames), :meth:`probability` and :meth:`foreground` segment new frames. ``min_std``, ``threshold`` and
    ``open_size`` are those of :func:`background_probability` and :func:`foreground_mask`. The state (None before
    the first frame) is a :class:`BackgroundState`; :meth:`from_state` resumes one."""

    def __init__(
        self,
        frames_needed: int = FRAMES_NEEDED,
        min_std: float = MIN_STD,
        threshold: float = THRESHOLD,
        open_size: int = OPEN_SIZE,
    ) -> None:
        if frames_needed < 1:
            raise ValueError(f"BackgroundModel: frames_needed must be at least 1, got {frames_needed}")
        self.frames_needed = int(frames_needed)
        self.min_std = float(min_std)
        self.threshold = float(threshold)
        self.open_size = int(open_size)
        self._state: BackgroundState | None = None

    @classmethod
    def from_state(cls, state: BackgroundState, **kwargs: Any) -> BackgroundModel:
        """A model holding ``state``; ``kwargs`` as for the constructor."""
        model = cls(**kwargs)
        model._state = state
        return model

    @property
    def state(self) -> BackgroundState | None:
        return self._state

    @property
    def count(self) -> int:
        """Frames learnt."""
        return 0 if self._state is None else self._state.count

    @property
    def ready(self) -> bool:
        """At least ``frames_needed`` frames learnt."""
        return self.count >= self.frames_needed

    def learn(self, rgb: np.ndarray) -> bool:
        """Add one background frame ``(H, W, 3)`` uint8 to the model; returns :attr:`ready`."""
        feat = normalise_by_blue(rgb)
        if self._state is None:
            self._state = new_state(feat.shape)
        self._state = update(self._state, feat)
        return self.ready

    def _ready_state(self) -> BackgroundState:
        if self._state is None or not self.ready:
            raise RuntimeError(f"BackgroundModel: {self.count} of {self.frames_needed} initialisation frames learnt")
        return self._state

    def probability(self, rgb: np.ndarray) -> np.ndarray:
        """``(H, W)`` background probability in [0, 1] of an RGB frame (:func:`background_probability`)."""
        return background_probability(self._ready_state(), normalise_by_blue(rgb), self.min_std)

    def foreground(self, rgb: np.ndarray) -> np.ndarray:
        """``(H, W)`` bool foreground (moving) pixels of an RGB frame (:func:`foreground_mask`)."""
        return foreground_mask(self._ready_state(), normalise_by_blue(rgb), self.threshold, self.min_std,
                               self.open_size)
