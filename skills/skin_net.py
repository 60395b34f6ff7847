"""Finding the demonstrator's hand by a neural skin-colour classifier and tracking it (Lopes 2006, section 4.3.1,
Fig. 4.8).

The thesis: "To find the hand in the image we use a color segmentation scheme, implemented by a feed-forward
neural network with three neurons in the hidden layer. As inputs we use the hue and saturation channels of HSV
color representation. The training data are obtained by selecting the hand and the background in a sample image.
After color classification a *majority* morphological operator is used. The hand is identified as the largest blob
found and its position is estimated over time with a Kalman filter." (Chapter 3's Y-Cr-Cb clustering of the hand
is a different method, :mod:`skills.skin`.) Here:

1. **Colour space** (:func:`hue_saturation`). RGB is converted with ``cv2.cvtColor(rgb / 255, COLOR_RGB2HSV)`` on
   float32, which does not quantise the hue: ``H`` in degrees ``[0, 360)`` (0 for grey pixels), ``S`` in ``[0, 1]``;
   ``V = max(R, G, B) / 255`` in ``[0, 1]``. The simulator renders with a Lambert shader and white light,
   ``pixel = 255 * min(albedo * L, 1)`` with ``L`` in ``[0.45, 1.2]``: a white light scales R, G and B together,
   which leaves H and S unchanged (up to 8-bit rounding and the clipped highlights: the skin's H runs from 22.9 to
   25.7 degrees, S from 0.39 to 0.36 over ``L``) and moves only V. That is why H and S are the inputs.
2. **Network input** (:func:`chroma_features`): the point ``(S cos H, S sin H)`` of the HSV colour disc, i.e. H and
   S in Cartesian rather than polar form (invertible where ``S > 0``, so the same information as the thesis'
   inputs). Chosen over raw ``(H, S)`` and over ``(cos H, sin H, S)`` because the hue is circular *and* undefined
   at ``S = 0``: the near-grey pixels that fill the scenes (table S 0.02, floor 0.05, the robot's white hand 0.04)
   have a hue set by rounding and noise, which moves them anywhere in ``(cos H, sin H)`` but keeps them near the
   origin of the disc. The feature is continuous in RGB, and a 3-unit network (whose decision region is bounded by
   at most three lines) separates skin (near ``(0.36, 0.15)``) from grey (the origin), the shirt (S 0.3 at 230
   degrees) and the saturated objects, and the grey background teaches it the disc's centre. The features are
   standardised (training mean and standard deviation) before the network.
3. **Never skin** (``min_value``, ``min_saturation`` of :class:`SkinNet`). Pixels darker than ``min_value``
   (default 0.25 of full scale, V 64 in 8 bits) get probability 0 and are left out of the training set: their
   chroma is noise. The demonstrator's dark-brown hair (albedo 0.15, 0.10, 0.07) has the skin's hue (22.5
   degrees, 18-27 after 8-bit rounding) and more saturation (0.53): the network alone calls it skin (p > 0.99,
   measured); its V is at most 0.18, the skin's at least 0.39 (``L`` = 0.45). ``min_saturation`` (default 0: off)
   would also rule out pixels less saturated than it (the grey surfaces are below 0.06, the skin above 0.36); it
   is off because the Cartesian input puts the grey surfaces at the disc's centre, where the network learns them
   as background from the samples (on the test scenes 0.1 gave the same precision and recall, measured).
4. **Network** (:func:`train_skin_net`): ``sklearn.neural_network.MLPClassifier(hidden_layer_sizes=(3,))``,
   logistic hidden units (the classic sigmoid network; tanh and relu are options), a logistic output (the
   probability of skin), trained by L-BFGS on the pixels of ONE labelled sample image: the hand's (``hand_mask``)
   against the background's (the rest, or ``background_mask``). Each class is subsampled to equal numbers (at
   most ``max_samples`` in all) with a seeded generator, stratified by colour (:func:`training_samples`: a pixel
   is drawn with a probability inversely proportional to how many pixels share its 0.02 x 0.02 cell of the
   colour disc), so that the small red and yellow objects weigh as much as the table: drawn uniformly, the red
   sphere (250 of 63 000 usable background pixels) gets about 4 of 1000 background samples, and L-BFGS often
   settles in a local minimum that calls it skin (precision 0.89 on a test image) or the yellow one (0.56). The
   skin region is a bounded patch between the grey centre, red and yellow, which three units can just enclose,
   so the landscape has such local minima anyway: ``restarts`` fits (default 5, initial weights from
   ``random_state`` values drawn from ``np.random.default_rng([seed, 1])``) and the lowest training loss is kept
   (measured on the test scenes, stratified samples, about 1000 a class: a single fit failed for 8 of 30
   seeds, the best of three for 1 of 100, of five for none of 40). The same image and seed give the same
   network. The fitted weights are copied into the frozen :class:`SkinNet` and evaluated with numpy
   (:meth:`SkinNet.probability`): it serialises to JSON (:meth:`SkinNet.to_dict`) and needs no pickled sklearn
   object.
5. **Majority operator** (:func:`majority_filter`): each pixel takes the value of the majority of its
   ``size x size`` neighbourhood (odd ``size``, so no ties), ``cv2.medianBlur`` of the 0/255 mask (for a binary
   image the median is the majority; image border replicated). A 3 x 3 majority removes specks and lines one pixel
   wide and fills pinholes, and keeps lines two pixels wide or more (their rims have 6 of 9 neighbours on); it
   rounds off convex corners (4 of 9).
6. **Largest blob** (:func:`largest_blob`): the 8-connected component with the most pixels
   (``cv2.connectedComponentsWithStats``; ties to the lower label, i.e. the first in raster order), or None when it
   has fewer than ``min_area`` pixels. No guessing.
7. **Kalman filter** (:class:`HandTracker`, ``cv2.KalmanFilter``, float64): constant-velocity model of the hand's
   image position, state ``(u, v, du, dv)`` [pixels, pixels per ``dt``], measurement ``(u, v)`` (the blob's
   centroid) with noise ``measurement_std`` [pixels] per axis, and a white-noise acceleration of standard
   deviation ``acceleration_std`` [pixels / dt^2] as process noise (:class:`KalmanConfig`). A frame without a hand
   is bridged by prediction alone for up to ``max_missing`` consecutive frames; the next miss drops the track (the
   tracker reports lost and gives None, never a guess beyond that), and the next measurement starts a new one.
   :attr:`HandTracker.state` holds ``statePost`` and ``errorCovPost`` (which OpenCV's ``predict`` also sets, so
   they are the whole filter state between calls) and the miss count, JSON-compatible;
   :meth:`HandTracker.from_state` restores a tracker that gives identical subsequent outputs.

:func:`find_hand` chains 1-7: probability, threshold, majority, largest blob, tracker, into a
:class:`HandObservation`.

Images are ``(H, W, 3)`` uint8 RGB; masks ``(H, W)`` bool (inputs: any array, non-zero = on). Pixel coordinates
as in :mod:`skills.blobs`: ``(u, v)`` = (column, row) [pixels], origin at the centre of the top-left pixel; boxes
``(x, y, w, h)`` [pixels] (OpenCV ``boundingRect`` convention). numpy, OpenCV and scikit-learn only.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.neural_network import MLPClassifier

ACTIVATIONS = ("tanh", "logistic", "relu", "identity")
"""Hidden-unit activations of :class:`SkinNet` (sklearn's names)."""


def _check_rgb(rgb: np.ndarray) -> None:
    if not isinstance(rgb, np.ndarray) or rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"expected an H x W x 3 uint8 RGB image, got {getattr(rgb, 'shape', None)}")


def _check_mask(mask: np.ndarray, shape: tuple[int, ...], name: str) -> np.ndarray:
    m = np.asarray(mask)
    if m.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {m.shape}")
    return m != 0


# -------------------------------------------------------------------------------------------- colour features


def hue_saturation(rgb: np.ndarray) -> np.ndarray:
    """Hue and saturation ``(H, W, 2)`` float32 of an ``(H, W, 3)`` uint8 RGB image: channel 0 the hue in degrees
    ``[0, 360)`` (0 where the pixel is grey), channel 1 the saturation ``(max - min) / max`` in ``[0, 1]`` (0 for
    black). Float conversion (``cv2.cvtColor`` of ``rgb / 255`` in float32), so the hue is not quantised."""
    _check_rgb(rgb)
    hsv = cv2.cvtColor(rgb.astype(np.float32) / np.float32(255.0), cv2.COLOR_RGB2HSV)
    return np.ascontiguousarray(hsv[..., :2])


def value(rgb: np.ndarray) -> np.ndarray:
    """HSV value ``max(R, G, B) / 255`` ``(H, W)`` float32 in ``[0, 1]`` of an ``(H, W, 3)`` uint8 RGB image."""
    _check_rgb(rgb)
    return rgb.max(axis=2).astype(np.float32) / np.float32(255.0)


def chroma_features(hs: np.ndarray) -> np.ndarray:
    """Network input ``(..., 2)`` float64 of hue-saturation pixels ``(..., 2)`` (degrees, [0, 1]): the point
    ``(S cos H, S sin H)`` of the colour disc (module doc, item 2)."""
    hs = np.asarray(hs, np.float64)
    h = np.deg2rad(hs[..., 0])
    s = hs[..., 1]
    return np.stack([s * np.cos(h), s * np.sin(h)], axis=-1)


def _activate(z: np.ndarray, activation: str) -> np.ndarray:
    if activation == "tanh":
        return np.tanh(z)
    if activation == "logistic":
        return _sigmoid(z)
    if activation == "relu":
        return np.maximum(z, 0.0)
    return z


def _sigmoid(z: np.ndarray) -> np.ndarray:
    # clipped so that exp stays finite (sklearn's expit agrees to 1e-200 beyond the clip)
    return 1.0 / (1.0 + np.exp(-np.clip(z, -500.0, 500.0)))


# -------------------------------------------------------------------------------------------- the network


def _frozen_array(a: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    arr = np.array(a, np.float64)
    if arr.shape != shape:
        raise ValueError(f"SkinNet: {name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"SkinNet: {name} must be finite")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class SkinNet:
    """A fitted skin-colour network: ``p(skin) = sigmoid(w_out . act(W_hidden^T x + b_hidden) + b_out)`` with
    ``x = (chroma_features - x_mean) / x_scale``.

    ``w_hidden`` ``(2, n_hidden)``, ``b_hidden`` ``(n_hidden,)``, ``w_out`` ``(n_hidden,)``, ``b_out`` ``()``
    (sklearn's ``coefs_`` and ``intercepts_``); ``x_mean``, ``x_scale`` ``(2,)`` the input standardisation;
    ``activation`` of the hidden units (:data:`ACTIVATIONS`); ``min_value``, ``min_saturation``: pixels darker or
    less saturated (fractions of full scale) are never skin (probability 0; module doc, item 3). Arrays are
    float64, read-only."""

    w_hidden: np.ndarray
    b_hidden: np.ndarray
    w_out: np.ndarray
    b_out: np.ndarray
    x_mean: np.ndarray
    x_scale: np.ndarray
    activation: str = "logistic"
    min_value: float = 0.25
    min_saturation: float = 0.0

    def __post_init__(self) -> None:
        w = np.asarray(self.w_hidden)
        if w.ndim != 2 or w.shape[0] != 2 or w.shape[1] < 1:
            raise ValueError(f"SkinNet: w_hidden must have shape (2, n_hidden), got {w.shape}")
        n = w.shape[1]
        object.__setattr__(self, "w_hidden", _frozen_array(self.w_hidden, (2, n), "w_hidden"))
        object.__setattr__(self, "b_hidden", _frozen_array(self.b_hidden, (n,), "b_hidden"))
        object.__setattr__(self, "w_out", _frozen_array(self.w_out, (n,), "w_out"))
        object.__setattr__(self, "b_out", _frozen_array(self.b_out, (), "b_out"))
        object.__setattr__(self, "x_mean", _frozen_array(self.x_mean, (2,), "x_mean"))
        object.__setattr__(self, "x_scale", _frozen_array(self.x_scale, (2,), "x_scale"))
        if not np.all(self.x_scale > 0):
            raise ValueError(f"SkinNet: x_scale must be positive, got {self.x_scale.tolist()}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"SkinNet: activation must be one of {ACTIVATIONS}, got {self.activation!r}")
        if not (0.0 <= self.min_value <= 1.0 and 0.0 <= self.min_saturation <= 1.0):
            raise ValueError(f"SkinNet: min_value and min_saturation must be in [0, 1], got {self.min_value}, "
                             f"{self.min_saturation}")

    @property
    def n_hidden(self) -> int:
        return int(self.w_hidden.shape[1])

    def feature_probability(self, features: np.ndarray) -> np.ndarray:
        """Network output ``(...)`` float64 in ``[0, 1]`` for features ``(..., 2)`` of :func:`chroma_features`
        (no never-skin gate)."""
        x = (np.asarray(features, np.float64) - self.x_mean) / self.x_scale
        hidden = _activate(x @ self.w_hidden + self.b_hidden, self.activation)
        return _sigmoid(hidden @ self.w_out + self.b_out)

    def probability(self, rgb: np.ndarray) -> np.ndarray:
        """Probability of skin ``(H, W)`` float64 in ``[0, 1]`` of every pixel of an ``(H, W, 3)`` uint8 RGB image;
        0 where the pixel is darker than ``min_value`` or less saturated than ``min_saturation``."""
        hs = hue_saturation(rgb)
        p = self.feature_probability(chroma_features(hs))
        p[~_usable(hs, value(rgb), self.min_value, self.min_saturation)] = 0.0
        return p

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe state (floats round-trip exactly through ``json``)."""
        return {
            "w_hidden": self.w_hidden.tolist(),
            "b_hidden": self.b_hidden.tolist(),
            "w_out": self.w_out.tolist(),
            "b_out": float(self.b_out),
            "x_mean": self.x_mean.tolist(),
            "x_scale": self.x_scale.tolist(),
            "activation": str(self.activation),
            "min_value": float(self.min_value),
            "min_saturation": float(self.min_saturation),
        }

    @classmethod
    def from_classifier(cls, clf: MLPClassifier, x_mean: Any, x_scale: Any, *, min_value: float = 0.25,
                        min_saturation: float = 0.0) -> SkinNet:
        """The net of a fitted binary ``MLPClassifier`` with one hidden layer (classes 0, 1; trained on the
        standardised features ``(chroma_features - x_mean) / x_scale``): its ``coefs_`` and ``intercepts_``."""
        if len(clf.coefs_) != 2 or clf.coefs_[1].shape[1] != 1 or list(clf.classes_) != [0, 1]:
            raise ValueError("SkinNet.from_classifier: expected a binary (0, 1) MLPClassifier with one hidden layer")
        if clf.out_activation_ != "logistic":
            raise ValueError(f"SkinNet.from_classifier: expected a logistic output, got {clf.out_activation_!r}")
        return cls(w_hidden=clf.coefs_[0], b_hidden=clf.intercepts_[0], w_out=clf.coefs_[1][:, 0],
                   b_out=clf.intercepts_[1][0], x_mean=x_mean, x_scale=x_scale, activation=str(clf.activation),
                   min_value=float(min_value), min_saturation=float(min_saturation))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SkinNet:
        return cls(w_hidden=d["w_hidden"], b_hidden=d["b_hidden"], w_out=d["w_out"], b_out=d["b_out"],
                   x_mean=d["x_mean"], x_scale=d["x_scale"], activation=str(d["activation"]),
                   min_value=float(d["min_value"]), min_saturation=float(d["min_saturation"]))


def _usable(hs: np.ndarray, v: np.ndarray, min_value: float, min_saturation: float) -> np.ndarray:
    return (v >= min_value) & (hs[..., 1] >= min_saturation)


def _stratified(idx: np.ndarray, features: np.ndarray, n: int, rng: np.random.Generator,
                cell: float | None) -> np.ndarray:
    """``n`` of the pixel indices ``idx`` without replacement, each drawn with a probability inversely
    proportional to the number of pixels in its ``cell`` x ``cell`` square of the colour disc (uniform when
    ``cell`` is None), sorted."""
    p = None
    if cell is not None:
        keys = np.floor(features / cell).astype(np.int64)
        _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
        w = 1.0 / counts[inverse.reshape(-1)]
        p = w / w.sum()
    return np.sort(rng.choice(idx, n, replace=False, p=p))


def training_samples(
    rgb: np.ndarray,
    hand_mask: np.ndarray,
    background_mask: np.ndarray | None = None,
    *,
    seed: int = 0,
    max_samples: int = 2000,
    min_value: float = 0.25,
    min_saturation: float = 0.0,
    colour_cell: float | None = 0.02,
) -> tuple[np.ndarray, np.ndarray]:
    """Balanced training set of one labelled image: features ``(N, 2)`` float64 (:func:`chroma_features`) and
    labels ``(N,)`` int (1 hand, 0 background).

    ``hand_mask`` ``(H, W)`` selects the hand; ``background_mask`` the background (None: every pixel not in
    ``hand_mask``; pixels in both count as hand). Pixels darker than ``min_value`` or less saturated than
    ``min_saturation`` are left out (never skin). Each class is subsampled without replacement, by
    ``np.random.default_rng(seed)``, to ``min(n_hand, n_background, max_samples // 2)`` pixels, hand rows
    first, stratified by colour: a pixel is drawn with a probability inversely proportional to the number of the
    class's pixels in its ``colour_cell`` x ``colour_cell`` square of the colour disc (None: uniformly), so
    that a small object's colour is as present as the table's (module doc, item 4). Raises ValueError when
    either class has fewer than 2 usable pixels."""
    _check_rgb(rgb)
    shape = rgb.shape[:2]
    hand = _check_mask(hand_mask, shape, "hand_mask")
    background = ~hand if background_mask is None else _check_mask(background_mask, shape, "background_mask") & ~hand
    if max_samples < 4:
        raise ValueError(f"max_samples must be at least 4, got {max_samples}")
    if colour_cell is not None and not colour_cell > 0:
        raise ValueError(f"colour_cell must be positive or None, got {colour_cell}")
    hs = hue_saturation(rgb)
    usable = _usable(hs, value(rgb), min_value, min_saturation)
    features = chroma_features(hs.reshape(-1, 2))
    hand_idx = np.flatnonzero(hand & usable)
    bg_idx = np.flatnonzero(background & usable)
    if len(hand_idx) < 2 or len(bg_idx) < 2:
        raise ValueError(f"too few usable pixels to train on: {len(hand_idx)} hand, {len(bg_idx)} background "
                         f"(min_value {min_value}, min_saturation {min_saturation})")
    n = min(len(hand_idx), len(bg_idx), max_samples // 2)
    rng = np.random.default_rng(seed)
    pick = np.concatenate([_stratified(hand_idx, features[hand_idx], n, rng, colour_cell),
                           _stratified(bg_idx, features[bg_idx], n, rng, colour_cell)])
    y = np.concatenate([np.ones(n, np.int64), np.zeros(n, np.int64)])
    return features[pick], y


def train_skin_net(
    rgb: np.ndarray,
    hand_mask: np.ndarray,
    background_mask: np.ndarray | None = None,
    *,
    seed: int = 0,
    max_samples: int = 2000,
    hidden: int = 3,
    activation: str = "logistic",
    restarts: int = 5,
    min_value: float = 0.25,
    min_saturation: float = 0.0,
    colour_cell: float | None = 0.02,
    alpha: float = 1e-4,
    max_iter: int = 2000,
    tol: float = 1e-6,
) -> SkinNet:
    """The skin network of section 4.3.1, trained on ONE sample image with the hand selected.

    Args:
        rgb: ``(H, W, 3)`` uint8 RGB sample image.
        hand_mask: ``(H, W)``, non-zero on the hand.
        background_mask: ``(H, W)``, non-zero on the background; None: everything outside ``hand_mask`` (then the
            image should show no other skin, or it is taught as background).
        seed: seeds the subsampling and, through ``np.random.default_rng(seed)``, the ``random_state`` of every
            restart (initial weights): the same image and seed give the same network.
        max_samples: at most this many training pixels, half hand, half background (:func:`training_samples`).
        colour_cell: colour stratification of the samples (:func:`training_samples`).
        hidden: hidden units (the thesis: 3).
        activation: of the hidden units (:data:`ACTIVATIONS`).
        restarts: fits from different initial weights; the lowest training loss is kept (module doc, item 4).
        min_value, min_saturation: the never-skin gate, stored in the net (module doc, item 3).
        alpha: L2 penalty of ``MLPClassifier``. max_iter, tol: L-BFGS iterations and gradient tolerance.

    Raises:
        ValueError: too few usable pixels in either class, or a bad ``activation`` or ``restarts``.
    """
    if activation not in ACTIVATIONS:
        raise ValueError(f"activation must be one of {ACTIVATIONS}, got {activation!r}")
    if restarts < 1:
        raise ValueError(f"restarts must be at least 1, got {restarts}")
    x, y = training_samples(rgb, hand_mask, background_mask, seed=seed, max_samples=max_samples,
                            min_value=min_value, min_saturation=min_saturation, colour_cell=colour_cell)
    x_mean = x.mean(axis=0)
    x_scale = np.maximum(x.std(axis=0), 1e-6)
    xs = (x - x_mean) / x_scale
    states = np.random.default_rng([int(seed), 1]).integers(0, 2**31 - 1, int(restarts))
    best: MLPClassifier | None = None
    for state in states:
        clf = MLPClassifier(hidden_layer_sizes=(int(hidden),), activation=activation, solver="lbfgs",
                            alpha=alpha, max_iter=int(max_iter), tol=tol, random_state=int(state))
        with warnings.catch_warnings():  # an L-BFGS fit that stops at max_iter is still a fit
            warnings.simplefilter("ignore", ConvergenceWarning)
            clf.fit(xs, y)
        if best is None or clf.loss_ < best.loss_:
            best = clf
    assert best is not None
    return SkinNet.from_classifier(best, x_mean, x_scale, min_value=min_value, min_saturation=min_saturation)


# -------------------------------------------------------------------------------------------- mask and blob


def majority_filter(mask: np.ndarray, size: int = 3) -> np.ndarray:
    """Majority operator: ``(H, W)`` bool, each pixel on when most of the ``size x size`` neighbourhood of
    ``mask`` (non-zero = on) is on. ``size`` odd (no ties); 1 returns the mask. ``cv2.medianBlur`` of the 0/255
    image (median of binary values = majority; the border is replicated)."""
    size = int(size)
    if size < 1 or size % 2 == 0:
        raise ValueError(f"majority_filter: size must be odd and positive, got {size}")
    m = np.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"majority_filter: expected an (H, W) mask, got shape {m.shape}")
    binary = np.where(m != 0, 255, 0).astype(np.uint8)
    if size == 1:
        return binary > 0
    return cv2.medianBlur(binary, size) > 0


@dataclass(frozen=True)
class Blob:
    """One 8-connected component: ``area`` [pixels], ``centroid_uv`` ``(u, v)`` [pixels], ``bbox``
    ``(x, y, w, h)`` [pixels], ``label`` in the label image of ``cv2.connectedComponentsWithStats``."""

    area: int
    centroid_uv: tuple[float, float]
    bbox: tuple[int, int, int, int]
    label: int

    def to_dict(self) -> dict[str, Any]:
        return {"area": self.area, "centroid_uv": list(self.centroid_uv), "bbox": list(self.bbox),
                "label": self.label}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Blob:
        x, y, w, h = (int(v) for v in d["bbox"])
        return cls(int(d["area"]), (float(d["centroid_uv"][0]), float(d["centroid_uv"][1])), (x, y, w, h),
                   int(d["label"]))


def largest_blob(mask: np.ndarray, min_area: int = 1, connectivity: int = 8) -> Blob | None:
    """The largest connected component of ``mask`` (``(H, W)``, non-zero = on), or None when there is none with
    at least ``min_area`` pixels. Equal areas: the lower label (first in raster order)."""
    m = np.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"largest_blob: expected an (H, W) mask, got shape {m.shape}")
    if connectivity not in (4, 8):
        raise ValueError(f"largest_blob: connectivity must be 4 or 8, got {connectivity}")
    n, _, stats, centroids = cv2.connectedComponentsWithStats((m != 0).astype(np.uint8), connectivity=connectivity)
    if n <= 1:
        return None
    areas = stats[1:, cv2.CC_STAT_AREA]
    i = int(np.argmax(areas)) + 1  # argmax: first of the maxima
    area = int(stats[i, cv2.CC_STAT_AREA])
    if area < max(int(min_area), 1):
        return None
    x, y, w, h = (int(v) for v in stats[i, :4])
    return Blob(area, (float(centroids[i, 0]), float(centroids[i, 1])), (x, y, w, h), i)


# -------------------------------------------------------------------------------------------- Kalman tracking


@dataclass(frozen=True)
class KalmanConfig:
    """Constant-velocity Kalman filter of the hand's image position.

    ``dt``: time step (1: per frame; velocities are in pixels per ``dt``). ``measurement_std``: noise of a
    measured centroid [pixels, per axis]. ``acceleration_std``: white-noise acceleration [pixels / dt^2], the
    process noise ``Q = a^2 [[dt^4/4, dt^3/2], [dt^3/2, dt^2]]`` per axis. ``initial_velocity_std``: prior on the
    velocity at a new track [pixels / dt] (its position prior is ``measurement_std``). ``max_missing``: consecutive
    frames without a measurement bridged by prediction; the next one drops the track."""

    dt: float = 1.0
    measurement_std: float = 2.0
    acceleration_std: float = 0.5
    initial_velocity_std: float = 10.0
    max_missing: int = 5

    def __post_init__(self) -> None:
        for name in ("dt", "measurement_std", "acceleration_std", "initial_velocity_std"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"KalmanConfig: {name} must be positive and finite, got {v}")
        if self.max_missing < 0:
            raise ValueError(f"KalmanConfig: max_missing must be >= 0, got {self.max_missing}")

    def to_dict(self) -> dict[str, Any]:
        return {"dt": float(self.dt), "measurement_std": float(self.measurement_std),
                "acceleration_std": float(self.acceleration_std),
                "initial_velocity_std": float(self.initial_velocity_std), "max_missing": int(self.max_missing)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> KalmanConfig:
        return cls(float(d["dt"]), float(d["measurement_std"]), float(d["acceleration_std"]),
                   float(d["initial_velocity_std"]), int(d["max_missing"]))


def _kalman(config: KalmanConfig) -> cv2.KalmanFilter:
    dt, a, r = config.dt, config.acceleration_std, config.measurement_std
    kf = cv2.KalmanFilter(4, 2, 0, cv2.CV_64F)
    f = np.eye(4)
    f[0, 2] = f[1, 3] = dt
    kf.transitionMatrix = f
    h = np.zeros((2, 4))
    h[0, 0] = h[1, 1] = 1.0
    kf.measurementMatrix = h
    q = np.zeros((4, 4))
    for p, vel in ((0, 2), (1, 3)):
        q[p, p] = dt**4 / 4
        q[p, vel] = q[vel, p] = dt**3 / 2
        q[vel, vel] = dt**2
    kf.processNoiseCov = a * a * q
    kf.measurementNoiseCov = r * r * np.eye(2)
    return kf


class HandTracker:
    """Kalman tracking of the hand's image position (section 4.3.1) with ``cv2.KalmanFilter``.

    :meth:`step` per frame with the measured centroid ``(u, v)`` [pixels] or None (no hand found). A new track
    starts at the first measurement (velocity 0, covariance ``diag(r^2, r^2, s_v^2, s_v^2)``); up to
    ``config.max_missing`` consecutive misses give the prediction; the next drops the track (:attr:`lost` true,
    None returned) until a measurement starts a new one. Estimates are ``(2,)`` float64 positions."""

    def __init__(self, config: KalmanConfig | None = None) -> None:
        self.config = KalmanConfig() if config is None else config
        self._kf = _kalman(self.config)
        self._active = False
        self._missing = 0
        self._lost = False

    # --- state

    @property
    def active(self) -> bool:
        """A track is held (the state is meaningful)."""
        return self._active

    @property
    def lost(self) -> bool:
        """The last track was dropped after too many misses and no measurement has come since."""
        return self._lost

    @property
    def missing(self) -> int:
        """Consecutive frames without a measurement on the current track."""
        return self._missing

    @property
    def position(self) -> np.ndarray | None:
        """Current estimate ``(u, v)`` [pixels] (``statePost``), None without a track."""
        return self._kf.statePost[:2, 0].copy() if self._active else None

    @property
    def velocity(self) -> np.ndarray | None:
        """Current velocity ``(du, dv)`` [pixels / dt], None without a track."""
        return self._kf.statePost[2:, 0].copy() if self._active else None

    @property
    def covariance(self) -> np.ndarray | None:
        """``errorCovPost`` ``(4, 4)``, None without a track."""
        return self._kf.errorCovPost.copy() if self._active else None

    @property
    def state(self) -> dict[str, Any]:
        """JSON-compatible state: config, ``active``, ``lost``, ``missing``, ``x`` (statePost, 4) and ``P``
        (errorCovPost, 4 x 4)."""
        return {"config": self.config.to_dict(), "active": self._active, "lost": self._lost,
                "missing": self._missing, "x": self._kf.statePost[:, 0].tolist(),
                "P": self._kf.errorCovPost.tolist()}

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> HandTracker:
        """The tracker of :attr:`state`: its subsequent outputs are identical to the saved one's."""
        x = np.asarray(state["x"], np.float64)
        p = np.asarray(state["P"], np.float64)
        if x.shape != (4,) or p.shape != (4, 4):
            raise ValueError(f"HandTracker state: x (4,) and P (4, 4), got {x.shape}, {p.shape}")
        t = cls(KalmanConfig.from_dict(state["config"]))
        t._active, t._lost, t._missing = bool(state["active"]), bool(state["lost"]), int(state["missing"])
        t._set(x, p)
        return t

    def _set(self, x: np.ndarray, p: np.ndarray) -> None:
        # pre = post as after OpenCV's predict, so that a correct() straight after this corrects this state
        x = np.ascontiguousarray(x, np.float64).reshape(4, 1)
        p = np.ascontiguousarray(p, np.float64).reshape(4, 4)
        self._kf.statePost, self._kf.errorCovPost = x, p
        self._kf.statePre, self._kf.errorCovPre = x.copy(), p.copy()

    def reset(self) -> None:
        """Drop the track (not counted as lost)."""
        self._active, self._missing, self._lost = False, 0, False

    # --- filter

    def start(self, uv: tuple[float, float] | np.ndarray) -> np.ndarray:
        """Start a new track at ``uv`` (velocity 0); returns the position."""
        u, v = _uv(uv)
        r2, s2 = self.config.measurement_std**2, self.config.initial_velocity_std**2
        self._set(np.array([u, v, 0.0, 0.0]), np.diag([r2, r2, s2, s2]))
        self._active, self._missing, self._lost = True, 0, False
        return np.array([u, v])

    def predict(self) -> np.ndarray | None:
        """Time update (one ``dt``); returns the predicted position, None without a track. Counts no miss."""
        if not self._active:
            return None
        return self._kf.predict()[:2, 0].copy()

    def correct(self, uv: tuple[float, float] | np.ndarray) -> np.ndarray:
        """Measurement update with ``uv`` [pixels] (after :meth:`predict`); starts a track if there is none.
        Returns the corrected position."""
        if not self._active:
            return self.start(uv)
        self._missing, self._lost = 0, False
        return self._kf.correct(np.array(_uv(uv), np.float64).reshape(2, 1))[:2, 0].copy()

    def step(self, uv: tuple[float, float] | np.ndarray | None) -> np.ndarray | None:
        """One frame: predict, then correct with ``uv`` if given. ``uv`` None: the prediction, or None when there
        is no track or this is miss ``max_missing + 1`` (the track is dropped and :attr:`lost` set)."""
        if uv is None:
            if not self._active:
                return None
            if self._missing >= self.config.max_missing:
                self._active, self._missing, self._lost = False, 0, True
                return None
            self._missing += 1
            return self.predict()
        if not self._active:
            return self.start(uv)
        self.predict()
        return self.correct(uv)


def _uv(uv: tuple[float, float] | np.ndarray) -> tuple[float, float]:
    a = np.asarray(uv, np.float64).reshape(-1)
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise ValueError(f"expected a finite (u, v), got {uv!r}")
    return float(a[0]), float(a[1])


# -------------------------------------------------------------------------------------------- the chain


@dataclass(frozen=True)
class HandObservation:
    """The hand in one frame: ``uv`` the position [pixels] (the tracker's estimate, or the blob's centroid without
    a tracker), ``blob`` the largest skin blob (None when the frame had none and ``uv`` is a prediction),
    ``velocity`` ``(du, dv)`` [pixels / dt] (None without a tracker), ``predicted``: no measurement this frame."""

    uv: tuple[float, float]
    blob: Blob | None
    velocity: tuple[float, float] | None = None
    predicted: bool = False

    def to_dict(self) -> dict[str, Any]:
        return {"uv": list(self.uv), "blob": None if self.blob is None else self.blob.to_dict(),
                "velocity": None if self.velocity is None else list(self.velocity), "predicted": self.predicted}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> HandObservation:
        vel = d.get("velocity")
        return cls((float(d["uv"][0]), float(d["uv"][1])),
                   None if d.get("blob") is None else Blob.from_dict(d["blob"]),
                   None if vel is None else (float(vel[0]), float(vel[1])), bool(d.get("predicted", False)))


def skin_mask(rgb: np.ndarray, net: SkinNet, threshold: float = 0.5, majority_size: int = 3) -> np.ndarray:
    """``(H, W)`` bool: the pixels with skin probability at least ``threshold``, after the majority operator."""
    return majority_filter(net.probability(rgb) >= threshold, majority_size)


def find_hand(
    rgb: np.ndarray,
    net: SkinNet,
    tracker: HandTracker | None = None,
    *,
    threshold: float = 0.5,
    majority_size: int = 3,
    min_area: int = 30,
) -> HandObservation | None:
    """The hand in an RGB image (section 4.3.1): :meth:`SkinNet.probability`, threshold, :func:`majority_filter`,
    :func:`largest_blob` (at least ``min_area`` pixels) and, with a ``tracker``, :meth:`HandTracker.step` on its
    centroid (which updates the tracker). None when there is no blob and no tracker prediction (no tracker, no
    track, or the track just lost)."""
    blob = largest_blob(skin_mask(rgb, net, threshold, majority_size), min_area)
    if tracker is None:
        return None if blob is None else HandObservation(blob.centroid_uv, blob)
    est = tracker.step(None if blob is None else blob.centroid_uv)
    if est is None:
        return None
    vel = tracker.velocity
    assert vel is not None  # a track is held when step gives an estimate
    return HandObservation((float(est[0]), float(est[1])), blob, (float(vel[0]), float(vel[1])), blob is None)
