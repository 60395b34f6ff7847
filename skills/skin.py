"""Segmenting a demonstrator's skin-coloured hand in an eye image (Lopes 2006, section 3.2.4, Fig. 3.7).

The thesis: "a color-based clustering method, in the Y-Cr-Cb space, was applied to extract hand-colored pixels.
The bounding box is determined based on the vertical/horizontal projections of the detected skin region.
Finally, the hand is resized for a constant scale before applying the PCA." Here:

1. **Colour space** (:func:`chroma`). RGB is converted with ``cv2.cvtColor(rgb, cv2.COLOR_RGB2YCrCb)`` (8-bit:
   ``Y = 0.299 R + 0.587 G + 0.114 B``, ``Cr = 128 + 0.713 (R - Y)``, ``Cb = 128 + 0.564 (B - Y)``). The
   simulator renders with a Lambert shader and white light, ``pixel = 255 * min(albedo * L, 1)`` with one scalar
   ``L`` per pixel in ``[0.45, 1.2]`` (see :mod:`skills.hand_segment`). A white light keeps the chromaticity but
   *not* Cr and Cb themselves: ``Cr - 128`` and ``Cb - 128`` are linear in ``R, G, B`` and so scale with ``L``,
   like ``Y`` (the skin's Cr runs from 142 at ``L = 0.45`` to 158 at ``L = 1.2``, and every colour's line of
   ``(Cr, Cb)`` over ``L`` passes through the grey point (128, 128)). The feature is therefore, by default
   (``luma_normalised``), the chroma the pixel would have at mid luma: ``c = 128 + (Cr - 128, Cb - 128) * 128 / Y``
   [8-bit chroma levels at ``Y = 128``], which is independent of ``L`` (up to rounding and to clipping, which
   moves the skin's feature by about 3 levels at ``L = 1.2``). ``luma_normalised=False`` keeps raw ``(Cr, Cb)``:
   on two rendered eye images of the grasp scene (the view of tests/skills/test_skin.py, measured) its fitted
   Gaussian covers mostly the lit skin: recall 0.90-0.98 of the hands' pixels and 0-78 % of the shaded neck,
   against 0.99 and 100 % normalised.
   Pixels darker than ``min_luma`` are never skin: their chroma is noise, and the demonstrator's dark-brown hair
   (albedo 0.15, 0.10, 0.07) has the skin's hue (its ``Y`` is at most 34, the skin's at least 81).
2. **Colour clustering** (:func:`fit_skin_model`): k-means (``cv2.kmeans``, k-means++ seeding, fixed attempts,
   ``cv2.setRNGSeed``) of the features of the pixels brighter than ``min_luma``; the cluster whose centre is
   nearest a skin prior is the skin (None when no centre is within ``max_prior_distance``); a Gaussian in
   feature space (:class:`SkinModel`: mean ``(2,)``, covariance ``(2, 2)``) is fitted to its members and refined
   on the pixels within the Mahalanobis threshold. A pixel is skin when its Mahalanobis distance to the
   Gaussian is at most ``threshold`` and its ``Y`` at least ``min_luma`` (:func:`skin_distance`,
   :func:`skin_mask`, which also opens the mask with a 2 x 2 square: specks go, the 2-pixel-wide fingers of a
   hand at table distance in a 320 x 240 eye stay; a 3 x 3 opening would remove them).
3. **Which skin** (:func:`skin_blobs`, :func:`select_hand`). The demonstrator's face, neck and other hand are
   skin too: the 8-connected component nearest to ``near_uv`` (e.g. the attended object's image position;
   distance to the component's nearest pixel) is taken, else the largest; None when no component has
   ``min_area`` pixels (or none is within ``max_distance`` of ``near_uv``). No guessing.
4. **Bounding box** (:func:`projection_bbox`) from the horizontal and vertical projections (column and row sums)
   of the selected region: the span where each projection exceeds ``frac`` of its maximum, so a few stray pixels
   do not stretch the box. The default 5 % keeps a hand's thumb, which sticks out sideways (its columns hold a
   tenth of the palm's pixels, so a 10 % threshold cuts it; measured on the drawn hands of the tests).
5. **Scale normalisation** (:func:`hand_crop`) by :func:`skills.hand_map.normalise_hand`: grey appearance with
   the background at zero, padded to a square about the box centre, resized to ``size``, zero mean and unit
   norm, the vector :class:`skills.hand_map.HandPCA` and :class:`skills.hand_map.HandMap` take;
   ``silhouette=True`` normalises the binary mask instead (comparable with the robot's own white hand, whose
   grey appearance differs from a skin hand's).

:func:`find_hand` chains 2-5 for a given model into a :class:`HandDetection`.

Colours of the simulator's scenes in the default feature (``c`` of the albedo by the formulas above; Cr, Cb):
skin (0.87, 0.66, 0.53) (149, 110); robot hand (0.90, 0.90, 0.86) (128.5, 125); table (128, 126); floor (127,
132); shirt (105, 198); robot arm (110, 155); yellow sphere (148, 65); red sphere (279, 77); blue box (66, 266);
green marker (37, 56); hair (160, 101), but below ``min_luma``. Nothing in the scenes is close to skin: the
nearest, the robot's hand and the table, are 22 levels away, where the skin spreads by 1-1.5 levels (standard
deviation; Mahalanobis distance 22 and more, measured in tests/skills/test_skin.py).

Images are ``(H, W, 3)`` uint8 RGB (the simulator's eye images); masks ``(H, W)`` uint8 0/255. Pixel coordinates
as in :mod:`skills.blobs`: ``(u, v)`` = (column, row), origin at the centre of the top-left pixel; boxes
``(x, y, w, h)`` in pixels (OpenCV ``boundingRect`` convention). Pure functions: numpy and OpenCV only;
:func:`fit_skin_model` sets OpenCV's global random-number seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from skills.hand_map import normalise_hand

SKIN_PRIOR: tuple[float, float] = (153.0, 102.0)
"""Typical skin ``(Cr, Cb)``: the centre of the skin box Cr 133-173, Cb 77-127 of Chai & Ngan (1999), read here
as the feature at ``Y = 128``. The simulator's skin is at (149, 110) (normalised) or from (142, 117) to (158, 99)
(raw, ``L`` = 0.45 to 1.2)."""

REF_LUMA = 128.0
"""Luma [8-bit] at which the luma-normalised chroma equals raw Cr, Cb."""


@dataclass(frozen=True)
class SkinModel:
    """Skin colour as a Gaussian in the chroma feature of :func:`chroma` (8-bit chroma levels).

    ``mean``: ``(Cr, Cb)`` centre. ``cov``: 2 x 2 covariance [levels^2], row-major. ``threshold``: largest
    Mahalanobis distance of a skin pixel (dimensionless). ``min_luma``: darkest skin ``Y`` [8-bit].
    ``luma_normalised``: the feature is chroma scaled to ``Y = 128`` (else raw ``Cr, Cb``)."""

    mean: tuple[float, float]
    cov: tuple[tuple[float, float], tuple[float, float]]
    threshold: float = 3.0
    min_luma: float = 50.0
    luma_normalised: bool = True

    def __post_init__(self) -> None:
        c = np.asarray(self.cov, np.float64)
        if np.asarray(self.mean).shape != (2,) or c.shape != (2, 2):
            raise ValueError(f"SkinModel: mean (2,) and cov (2, 2), got {np.shape(self.mean)}, {c.shape}")
        if not (np.allclose(c, c.T) and np.all(np.linalg.eigvalsh(c) > 0)):
            raise ValueError(f"SkinModel: cov must be symmetric positive definite, got {c.tolist()}")
        if self.threshold <= 0:
            raise ValueError(f"SkinModel: threshold must be positive, got {self.threshold}")

    @property
    def mean_array(self) -> np.ndarray:
        return np.asarray(self.mean, np.float64)

    @property
    def cov_array(self) -> np.ndarray:
        return np.asarray(self.cov, np.float64)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe state."""
        return {
            "mean": [float(v) for v in self.mean],
            "cov": [[float(v) for v in row] for row in self.cov],
            "threshold": float(self.threshold),
            "min_luma": float(self.min_luma),
            "luma_normalised": bool(self.luma_normalised),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SkinModel:
        return cls(
            mean=(float(d["mean"][0]), float(d["mean"][1])),
            cov=tuple(tuple(float(v) for v in row) for row in d["cov"]),  # type: ignore[arg-type]
            threshold=float(d["threshold"]),
            min_luma=float(d["min_luma"]),
            luma_normalised=bool(d["luma_normalised"]),
        )


@dataclass(frozen=True)
class SkinBlob:
    """One 8-connected skin component: ``label`` in :func:`skin_blobs`' label image, ``area`` [pixels],
    ``bbox`` ``(x, y, w, h)``, ``centre_uv`` centroid [pixels], ``at_border`` (touches the image border)."""

    label: int
    area: int
    bbox: tuple[int, int, int, int]
    centre_uv: tuple[float, float]
    at_border: bool


@dataclass(frozen=True, eq=False)
class HandDetection:
    """A segmented hand: ``bbox`` ``(x, y, w, h)`` from the projections, ``area`` of its component [pixels],
    ``centre_uv`` the component's centroid [pixels], ``vector`` the scale-normalised appearance
    (``(size[0] * size[1],)`` float32, zero mean, unit norm; :func:`hand_crop`)."""

    bbox: tuple[int, int, int, int]
    area: int
    centre_uv: tuple[float, float]
    vector: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        return {"bbox": list(self.bbox), "area": self.area, "centre_uv": list(self.centre_uv),
                "vector": self.vector.astype(float).tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> HandDetection:
        return cls(tuple(int(v) for v in d["bbox"]), int(d["area"]),  # type: ignore[arg-type]
                   (float(d["centre_uv"][0]), float(d["centre_uv"][1])), np.asarray(d["vector"], np.float32))


def _check_rgb(rgb: np.ndarray) -> None:
    if not isinstance(rgb, np.ndarray) or rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"expected an H x W x 3 uint8 RGB image, got {getattr(rgb, 'shape', None)}")


def chroma(ycrcb: np.ndarray, luma_normalised: bool = True) -> np.ndarray:
    """Chroma feature ``(..., 2)`` float32 of YCrCb pixels ``(..., 3)`` (channels Y, Cr, Cb, OpenCV order).

    ``luma_normalised``: ``128 + (Cr - 128, Cb - 128) * 128 / max(Y, 1)`` (independent of the light level
    under white light); else raw ``(Cr, Cb)``."""
    p = np.asarray(ycrcb, np.float32)
    c = p[..., 1:3]
    if not luma_normalised:
        return c.copy()
    scale = REF_LUMA / np.maximum(p[..., :1], 1.0)
    return (128.0 + (c - 128.0) * scale).astype(np.float32)


def _gaussian(x: np.ndarray, min_var: float) -> tuple[np.ndarray, np.ndarray]:
    mean = x.mean(axis=0)
    cov = np.cov(x, rowvar=False) if len(x) > 1 else np.zeros((2, 2))
    return mean, cov + min_var * np.eye(2)


def _mahalanobis2(x: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
    d = x - mean
    return np.einsum("...i,ij,...j->...", d, np.linalg.inv(cov), d)


def _model(start: np.ndarray, pool: np.ndarray, threshold: float, min_luma: float, luma_normalised: bool,
           min_var: float, refine: int) -> SkinModel:
    """Gaussian of the feature rows ``start`` ``(N >= 1, 2)``, refitted up to ``refine`` times on the rows of
    ``pool`` ``(M, 2)`` within ``threshold`` of the previous fit."""
    mean, cov = _gaussian(start, min_var)
    for _ in range(refine):
        inside = pool[_mahalanobis2(pool, mean, cov) <= threshold**2]
        if len(inside) < 2:
            break
        new_mean, new_cov = _gaussian(inside, min_var)
        if np.allclose(new_mean, mean, atol=1e-6) and np.allclose(new_cov, cov, atol=1e-6):
            break
        mean, cov = new_mean, new_cov
    return SkinModel(mean=(float(mean[0]), float(mean[1])),
                     cov=((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1]))),
                     threshold=float(threshold), min_luma=float(min_luma), luma_normalised=bool(luma_normalised))


def skin_model_from_samples(
    ycrcb_pixels: np.ndarray,
    *,
    threshold: float = 3.0,
    min_luma: float = 50.0,
    luma_normalised: bool = True,
    min_var: float = 1.0,
) -> SkinModel:
    """Gaussian skin model of labelled skin pixels ``(N, 3)`` (Y, Cr, Cb; any shape ending in 3).

    Pixels darker than ``min_luma`` are dropped; ``min_var`` [levels^2] is added to the covariance's diagonal
    (8-bit rounding, and a flat-coloured sample would give a singular one). Raises ValueError when no pixel is
    left."""
    p = np.asarray(ycrcb_pixels, np.float32).reshape(-1, 3)
    p = p[p[:, 0] >= min_luma]
    if len(p) == 0:
        raise ValueError(f"no skin sample at or above luma {min_luma}")
    x = chroma(p, luma_normalised).astype(np.float64)
    return _model(x, x, threshold, min_luma, luma_normalised, min_var, refine=0)


def fit_skin_model(
    rgb: np.ndarray,
    prior: tuple[float, float] = SKIN_PRIOR,
    k: int = 8,
    *,
    threshold: float = 3.0,
    min_luma: float = 50.0,
    luma_normalised: bool = True,
    max_prior_distance: float = 25.0,
    max_samples: int = 20000,
    attempts: int = 3,
    seed: int = 0,
    min_var: float = 1.0,
    refine: int = 3,
) -> SkinModel | None:
    """Skin model of an image by colour clustering in Y-Cr-Cb (section 3.2.4), or None.

    Args:
        rgb: ``(H, W, 3)`` uint8 RGB image with some skin in it.
        prior: ``(Cr, Cb)`` of typical skin in the feature's units (:data:`SKIN_PRIOR`).
        k: number of k-means clusters (the simulator's scenes have about 8 distinct colours).
        threshold, min_luma, luma_normalised: of the returned :class:`SkinModel`.
        max_prior_distance: the skin cluster's centre must be within this many chroma levels of ``prior``.
        max_samples: the pixels brighter than ``min_luma`` are subsampled with a fixed stride to at most this.
        attempts, seed: ``cv2.kmeans`` attempts (k-means++ seeding) and ``cv2.setRNGSeed`` seed: the same
            image gives the same model.
        min_var: added to the covariance's diagonal [levels^2].
        refine: refits of the Gaussian on the sampled pixels within ``threshold`` of the previous fit (the
            k-means cluster's boundary is a straight line, not the skin's).

    Returns:
        The model, or None when fewer than ``k`` pixels are bright enough or no cluster centre is within
        ``max_prior_distance`` of ``prior`` (no skin in the image).
    """
    _check_rgb(rgb)
    ycrcb = cv2.cvtColor(rgb, cv2.COLOR_RGB2YCrCb).reshape(-1, 3)
    ycrcb = ycrcb[ycrcb[:, 0] >= min_luma]
    if len(ycrcb) > max_samples:
        ycrcb = ycrcb[:: int(math.ceil(len(ycrcb) / max_samples))]
    if len(ycrcb) < max(k, 2):
        return None
    x = np.ascontiguousarray(chroma(ycrcb, luma_normalised), np.float32)
    cv2.setRNGSeed(int(seed))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 0.01)
    _, labels, centres = cv2.kmeans(x, int(k), None, criteria, int(attempts), cv2.KMEANS_PP_CENTERS)
    dist = np.linalg.norm(centres - np.asarray(prior, np.float32), axis=1)
    best = int(np.argmin(dist))
    if dist[best] > max_prior_distance:
        return None
    xs = x.astype(np.float64)
    # the refinement runs on all the samples: the k-means cluster's boundary is a straight line, not the skin's
    return _model(xs[labels.reshape(-1) == best], xs, threshold, min_luma, luma_normalised, min_var, refine)


def skin_distance(rgb: np.ndarray, model: SkinModel) -> np.ndarray:
    """Mahalanobis distance ``(H, W)`` float32 of every pixel's chroma to the skin Gaussian; ``inf`` where the
    luma is below ``model.min_luma``."""
    _check_rgb(rgb)
    ycrcb = cv2.cvtColor(rgb, cv2.COLOR_RGB2YCrCb)
    x = chroma(ycrcb, model.luma_normalised).astype(np.float64)
    d = np.sqrt(_mahalanobis2(x, model.mean_array, model.cov_array))
    d[ycrcb[..., 0] < model.min_luma] = np.inf
    return d.astype(np.float32)


def open_mask(mask: np.ndarray, size: int = 2) -> np.ndarray:
    """Morphological opening of a 0/255 mask by a ``size`` x ``size`` square (0 or 1: unchanged).

    An even square has no centre: the erosion and the dilation take opposite anchors so that the result is the
    union of the squares that fit in the mask, unshifted (``cv2.morphologyEx`` uses one anchor for both)."""
    if size <= 1:
        return mask
    kernel = np.ones((size, size), np.uint8)
    if size % 2:
        return cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
    eroded = cv2.erode(mask, kernel, anchor=(0, 0), borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return cv2.dilate(eroded, kernel, anchor=(size - 1, size - 1), borderType=cv2.BORDER_CONSTANT, borderValue=0)


def skin_mask(rgb: np.ndarray, model: SkinModel, open_size: int = 2) -> np.ndarray:
    """0/255 uint8 ``(H, W)`` mask of the skin pixels (distance at most ``model.threshold``, luma at least
    ``model.min_luma``), opened by an ``open_size`` square (:func:`open_mask`) to remove specks."""
    mask = np.where(skin_distance(rgb, model) <= model.threshold, 255, 0).astype(np.uint8)
    return open_mask(mask, open_size)


def skin_blobs(mask: np.ndarray, min_area: int = 1) -> tuple[np.ndarray, list[SkinBlob]]:
    """8-connected components of a mask: the ``(H, W)`` int32 label image (0 background) and the components
    with at least ``min_area`` pixels, largest first."""
    binary = (np.asarray(mask) > 0).astype(np.uint8)
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(binary, connectivity=8)
    rows, cols = binary.shape
    blobs = []
    for i in range(1, n):
        x, y, w, h, area = (int(s) for s in stats[i])
        if area < min_area:
            continue
        blobs.append(SkinBlob(i, area, (x, y, w, h), (float(centroids[i, 0]), float(centroids[i, 1])),
                              x == 0 or y == 0 or x + w >= cols or y + h >= rows))
    blobs.sort(key=lambda b: (-b.area, b.label))
    return labels, blobs


def select_hand(
    mask: np.ndarray,
    near_uv: tuple[float, float] | np.ndarray | None = None,
    min_area: int = 30,
    max_distance: float | None = None,
) -> np.ndarray | None:
    """The hand's component of a skin mask, as a 0/255 uint8 mask, or None.

    With ``near_uv`` ``(u, v)`` [pixels], the component (of at least ``min_area`` pixels) whose nearest pixel is
    nearest to it, and None if that pixel is farther than ``max_distance`` (None: no limit); without it, the
    largest component. None when no component has ``min_area`` pixels."""
    labels, blobs = skin_blobs(mask, min_area)
    if not blobs:
        return None
    if near_uv is None:
        label = blobs[0].label
    else:
        u, v = float(near_uv[0]), float(near_uv[1])
        best, label = math.inf, 0
        for b in blobs:
            x, y, w, h = b.bbox
            sub = labels[y : y + h, x : x + w] == b.label
            vs, us = np.nonzero(sub)
            d = float(np.min((us + x - u) ** 2 + (vs + y - v) ** 2))
            if d < best:
                best, label = d, b.label
        if max_distance is not None and math.sqrt(best) > max_distance:
            return None
    return np.where(labels == label, 255, 0).astype(np.uint8)


def _span(profile: np.ndarray, frac: float) -> tuple[int, int]:
    idx = np.flatnonzero(profile > frac * profile.max())
    return int(idx[0]), int(idx[-1]) + 1


def projection_bbox(mask: np.ndarray, frac: float = 0.05) -> tuple[int, int, int, int] | None:
    """Bounding box ``(x, y, w, h)`` [pixels] of a mask from its projections, or None for an empty mask.

    The horizontal extent is the span of the columns whose pixel count (vertical projection) exceeds ``frac``
    of the largest column's, the vertical extent likewise from the row counts; ``frac = 0`` gives the tight
    bounding box of all non-zero pixels."""
    if not 0.0 <= frac < 1.0:
        raise ValueError(f"frac must be in [0, 1), got {frac}")
    binary = np.asarray(mask) > 0
    if not binary.any():
        return None
    x0, x1 = _span(binary.sum(axis=0), frac)
    y0, y1 = _span(binary.sum(axis=1), frac)
    return x0, y0, x1 - x0, y1 - y0


def hand_crop(
    rgb: np.ndarray,
    mask: np.ndarray,
    bbox: tuple[int, int, int, int],
    size: tuple[int, int] = (32, 32),
    silhouette: bool = False,
) -> np.ndarray:
    """Scale-normalised hand vector ``(size[0] * size[1],)`` float32 (:func:`skills.hand_map.normalise_hand`)
    of the masked image in ``bbox``: grey appearance with the background at zero, or (``silhouette``) the
    binary mask itself."""
    _check_rgb(rgb)
    on = np.asarray(mask) > 0
    if silhouette:
        return normalise_hand(on.astype(np.uint8) * 255, bbox, size)
    return normalise_hand(np.where(on[..., None], rgb, 0).astype(np.uint8), bbox, size)


def find_hand(
    rgb: np.ndarray,
    model: SkinModel,
    near_uv: tuple[float, float] | np.ndarray | None = None,
    size: tuple[int, int] = (32, 32),
    *,
    min_area: int = 30,
    max_distance: float | None = None,
    frac: float = 0.05,
    open_size: int = 2,
    silhouette: bool = False,
) -> HandDetection | None:
    """The demonstrator's hand in an RGB image (section 3.2.4): :func:`skin_mask`, :func:`select_hand`,
    :func:`projection_bbox`, :func:`hand_crop`. None when no skin component qualifies."""
    hand = select_hand(skin_mask(rgb, model, open_size), near_uv, min_area, max_distance)
    if hand is None:
        return None
    bbox = projection_bbox(hand, frac)
    if bbox is None:  # not reached: select_hand gives a non-empty mask
        return None
    vs, us = np.nonzero(hand)
    return HandDetection(bbox=bbox, area=int(vs.size), centre_uv=(float(us.mean()), float(vs.mean())),
                         vector=hand_crop(rgb, hand, bbox, size, silhouette))
