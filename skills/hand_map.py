"""Hand (appearance) visuo-motor map of Lopes 2006, section 2.2.

The map relates an image of the hand, normalised for scale (as in section 3.2.4), directly to the finger joint
angles (motor data ``F^M``):

1. :func:`normalise_hand` crops the segmented hand to its bounding box, pads the box to a square about its centre
   (so the aspect ratio of the hand is kept), rescales it to a constant size, converts it to grey and returns the
   flattened image with zero mean and unit Euclidean norm, shape ``(width * height,)``, float32, dimensionless.
2. :class:`HandPCA` estimates the appearance subspace with OpenCV's ``cv2.PCACompute2``; the thesis keeps 15
   components, so ``F^V`` has shape ``(15,)``.
3. :class:`skills.mlp.MLP` is one multi-layer perceptron per joint angle ``i``: input ``F^V`` (15), 5 hidden units
   (symmetric sigmoid, ``tanh``), one linear output unit coding ``F^M_i``. As in the thesis, inputs and output are
   pre-processed to zero mean and unit variance, and the network is trained with adaptive back-propagation
   (full-batch iRprop-, the resilient back-propagation that OpenCV's ``ANN_MLP_RPROP`` also implements).
   OpenCV 5.x no longer ships the ``ml`` module (``cv2.ml.ANN_MLP`` is absent from opencv-python-headless 5.1),
   so the perceptron is written in numpy; it is deterministic given ``seed``.
4. :func:`filter_update` is the first-order dynamic filter that imposes continuity on the motor output:
   ``y_t = y_{t-1} + a (x_t - y_{t-1})``, with ``0 < a <= 1``. Each step moves ``y`` by ``a |x_t - y_{t-1}|``,
   so a single wrong frame moves the output by at most ``a`` times its error.

:class:`HandMap` chains 1-3; its state is JSON-safe (:meth:`HandMap.to_dict`, :meth:`HandMap.from_dict`).
Angles are in the caller's units (radians in the tests); images are pixel arrays of any dtype.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from skills.mlp import MLP

N_COMPONENTS = 15  # section 2.2: 15 PCA components of the imaged hand appearance
N_HIDDEN = 5  # section 2.2: 5 neurons in the hidden layer


def mask_bbox(mask_or_rgb: np.ndarray) -> tuple[int, int, int, int]:
    """Bounding box ``(x, y, w, h)`` in pixels of the non-zero pixels of an ``(H, W)`` or ``(H, W, C)`` image.

    Raises ``ValueError`` for an empty image (no hand segmented).
    """
    img = np.asarray(mask_or_rgb)
    grey = img if img.ndim == 2 else np.abs(img).max(axis=2)
    pts = cv2.findNonZero((grey != 0).astype(np.uint8))
    if pts is None:
        raise ValueError("empty hand mask: no non-zero pixel")
    x, y, w, h = cv2.boundingRect(pts)
    return int(x), int(y), int(w), int(h)


def normalise_hand(
    mask_or_rgb: np.ndarray,
    bbox: tuple[int, int, int, int] | None = None,
    size: tuple[int, int] = (32, 32),
) -> np.ndarray:
    """Scale-normalised appearance vector of a segmented hand (section 2.2, scale normalisation as in 3.2.4).

    Args:
        mask_or_rgb: ``(H, W)`` mask/grey image or ``(H, W, 3)`` RGB image with the background at zero.
        bbox: ``(x, y, w, h)`` in pixels (OpenCV ``boundingRect`` convention); ``None`` computes it from the
            non-zero pixels with :func:`mask_bbox`.
        size: ``(width, height)`` of the normalised image in pixels (OpenCV convention).

    Returns:
        float32 vector of shape ``(width * height,)``: the box, padded with zeros to a square about its centre,
        resized with area interpolation, grey, flattened row-major, then made zero-mean and unit-norm (a constant
        patch gives the zero vector).
    """
    img = np.asarray(mask_or_rgb)
    if img.ndim == 3:
        img = cv2.cvtColor(img.astype(np.float32), cv2.COLOR_RGB2GRAY) if img.shape[2] == 3 else img[..., 0]
    img = img.astype(np.float32)
    if bbox is None:
        bbox = mask_bbox(img)
    x, y, w, h = (int(v) for v in bbox)
    if w <= 0 or h <= 0:
        raise ValueError(f"empty bounding box {bbox}")
    side = max(w, h)
    cx2, cy2 = 2 * x + w, 2 * y + h  # twice the centre, to stay in integers
    x0, y0 = (cx2 - side) // 2, (cy2 - side) // 2
    # Square crop about the box centre, zero outside the box (and outside the image).
    crop = np.zeros((side, side), np.float32)
    sx0, sy0 = max(x, 0), max(y, 0)
    sx1, sy1 = min(x + w, img.shape[1]), min(y + h, img.shape[0])
    if sx1 > sx0 and sy1 > sy0:
        crop[sy0 - y0 : sy1 - y0, sx0 - x0 : sx1 - x0] = img[sy0:sy1, sx0:sx1]
    interp = cv2.INTER_AREA if side >= max(size) else cv2.INTER_LINEAR
    small = cv2.resize(crop, (int(size[0]), int(size[1])), interpolation=interp)
    v = small.reshape(-1).astype(np.float64)
    v -= v.mean()
    n = np.linalg.norm(v)
    if n > 0:
        v /= n
    return v.astype(np.float32)


@dataclass
class HandPCA:
    """Appearance subspace of section 2.2 (``F^V`` = PCA coefficients).

    ``mean`` has shape ``(D,)``, ``components`` shape ``(k, D)`` with orthonormal rows (OpenCV eigenvectors),
    ``eigenvalues`` shape ``(k,)``, all float64.
    """

    mean: np.ndarray
    components: np.ndarray
    eigenvalues: np.ndarray

    @classmethod
    def fit(cls, vectors: np.ndarray, n_components: int = N_COMPONENTS) -> HandPCA:
        """PCA of ``vectors`` ``(N, D)`` with ``cv2.PCACompute2`` keeping ``min(n_components, N, D)`` components."""
        data = np.ascontiguousarray(vectors, dtype=np.float64)
        if data.ndim != 2 or data.shape[0] < 2:
            raise ValueError(f"need (N >= 2, D) vectors, got shape {data.shape}")
        k = int(min(n_components, data.shape[0], data.shape[1]))
        mean, eig, val = cv2.PCACompute2(data, mean=None, maxComponents=k)
        return cls(mean.reshape(-1).astype(np.float64), eig.astype(np.float64), val.reshape(-1).astype(np.float64))

    def project(self, vectors: np.ndarray) -> np.ndarray:
        """Coefficients ``(N, k)`` (or ``(k,)`` for a single ``(D,)`` vector)."""
        return (np.asarray(vectors, np.float64) - self.mean) @ self.components.T

    def back_project(self, coeffs: np.ndarray) -> np.ndarray:
        """Reconstruction ``(N, D)`` (or ``(D,)``) from coefficients."""
        return np.asarray(coeffs, np.float64) @ self.components + self.mean

    def to_dict(self) -> dict[str, Any]:
        return {
            "mean": self.mean.tolist(),
            "components": self.components.tolist(),
            "eigenvalues": self.eigenvalues.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> HandPCA:
        return cls(
            np.asarray(d["mean"], np.float64),
            np.asarray(d["components"], np.float64),
            np.asarray(d["eigenvalues"], np.float64),
        )


@dataclass(frozen=True)
class FilterState:
    """State of the first-order filter of section 2.2: output ``y`` ``(J,)`` (``None`` before the first sample)
    and gain ``alpha`` in ``(0, 1]`` (dimensionless; ``alpha = dt / (tau + dt)`` for time constant ``tau``)."""

    y: np.ndarray | None
    alpha: float


def filter_update(state: FilterState, x: np.ndarray) -> FilterState:
    """One step ``y_t = y_{t-1} + alpha (x_t - y_{t-1})``; the first sample initialises ``y`` to ``x``. Pure."""
    x = np.asarray(x, np.float64)
    if not 0.0 < state.alpha <= 1.0:
        raise ValueError(f"alpha must be in (0, 1], got {state.alpha}")
    if state.y is None:
        return FilterState(x.copy(), state.alpha)
    return FilterState(state.y + state.alpha * (x - state.y), state.alpha)


class HandMap:
    """Hand visuo-motor map of section 2.2: normalised hand image -> PCA (15) -> one MLP (5 hidden) per joint."""

    def __init__(
        self,
        size: tuple[int, int] = (32, 32),
        n_components: int = N_COMPONENTS,
        n_hidden: int = N_HIDDEN,
        epochs: int = 1000,
        seed: int = 0,
        decay: float = 0.0,
    ):
        self.size = (int(size[0]), int(size[1]))
        self.n_components = int(n_components)
        self.n_hidden = int(n_hidden)
        self.epochs = int(epochs)
        self.seed = int(seed)
        self.decay = float(decay)  # the MLPs' weight decay (skills.mlp.MLP.fit)
        self.pca: HandPCA | None = None
        self.mlps: list[MLP] = []

    def vectorise(self, images_or_vectors: Any) -> np.ndarray:
        """``(N, D)`` normalised vectors; ``(N, D)`` input is taken as already normalised, ``(N, H, W[, C])``
        images (or a list of them) are normalised with :func:`normalise_hand` and their non-zero bounding box."""
        if isinstance(images_or_vectors, np.ndarray) and images_or_vectors.ndim == 2:
            return images_or_vectors.astype(np.float64)
        return np.stack([normalise_hand(im, None, self.size) for im in images_or_vectors]).astype(np.float64)

    def fit(self, images_or_vectors: Any, joint_angles: np.ndarray) -> HandMap:
        """Fit the PCA and one MLP per joint; ``joint_angles`` ``(N, J)`` (or ``(N,)`` for one joint)."""
        for _ in self.fit_steps(images_or_vectors, joint_angles):
            pass
        return self

    def fit_steps(self, images_or_vectors: Any, joint_angles: np.ndarray) -> Iterator[int]:
        """:meth:`fit` a part at a time: the PCA, then one MLP per joint, yielding after each how many parts remain
        (0: fitted), so that a caller can spread the fit over several calls (an actor over ticks). The same map as
        :meth:`fit`; the map is usable only once the last part is fitted."""
        v = self.vectorise(images_or_vectors)
        q = np.asarray(joint_angles, np.float64)
        q = q.reshape(len(q), -1)
        if len(q) != len(v):
            raise ValueError(f"{len(v)} images but {len(q)} joint-angle rows")
        self.mlps = []
        self.pca = HandPCA.fit(v, self.n_components)
        f = self.pca.project(v)
        yield q.shape[1]
        for j in range(q.shape[1]):
            self.mlps.append(MLP(f.shape[1], self.n_hidden).fit(f, q[:, j], max_iter=self.epochs,
                                                               seed=self.seed + 10 * j, restarts=3,
                                                               decay=self.decay))
            yield q.shape[1] - j - 1

    def predict(self, vector: np.ndarray) -> np.ndarray:
        """Joint angles ``(J,)`` for a normalised ``(D,)`` vector, or ``(N, J)`` for ``(N, D)``."""
        if self.pca is None:
            raise RuntimeError("HandMap.predict before fit")
        f = self.pca.project(np.atleast_2d(vector))
        out = np.stack([m.predict(f)[:, 0] for m in self.mlps], axis=1)
        return out if np.ndim(vector) == 2 else out[0]

    def predict_image(self, mask_or_rgb: np.ndarray, bbox: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """Joint angles ``(J,)`` from one segmented hand image."""
        return self.predict(normalise_hand(mask_or_rgb, bbox, self.size))

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe state (lists and numbers only)."""
        return {
            "size": list(self.size),
            "n_components": self.n_components,
            "n_hidden": self.n_hidden,
            "epochs": self.epochs,
            "seed": self.seed,
            "decay": self.decay,
            "pca": None if self.pca is None else self.pca.to_dict(),
            "mlps": [m.to_dict() for m in self.mlps],
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> HandMap:
        hm = cls(tuple(d["size"]), d["n_components"], d["n_hidden"], d["epochs"], d["seed"], d.get("decay", 0.0))
        hm.pca = None if d["pca"] is None else HandPCA.from_dict(d["pca"])
        hm.mlps = [MLP.from_dict(m) for m in d["mlps"]]
        return hm
