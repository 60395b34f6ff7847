"""Four-point target and image-moment features for visual servoing (thesis section 2.4.4, eqs. 2.26, 2.28-2.29).

The target of the thesis' servoing experiments is a black plate with ``N = 4`` white points, fixed on the back of
the robot's hand and seen by one eye. Two layers:

* detection: ``detect_points`` finds the plate (the largest dark 8-connected component, its holes filled) and
  the white points inside it, sub-pixel; ``None`` means "features lost", and ``why_lost`` says why;
* features of the point set, from its moments ``m_ij = sum_k x_k^i y_k^j`` (eq. 2.28), after [Chaumette, 2004]
  ("Image moments: a general and useful set of features for visual servoing", IEEE T-RO 20(4)): centering
  (eq. 2.29), zoom, orientation and perspective, each a float64 array, and the task error ``e = s - s*``
  (eq. 2.26) with the orientation's period pi taken into account.

Image frame: pixel coordinates ``(x, y)``, ``x`` to the right (column), ``y`` down (row), origin at the centre of
the top-left pixel. Angles in radians from ``+x`` towards ``+y`` (clockwise on screen, as in ``skills.blobs``).
Every feature is a symmetric function of the points, so their order does not matter.

Pure functions only: numpy and OpenCV, no transport, viewer or simulator.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import cv2
import numpy as np

# --------------------------------------------------------------------------------------------------- detection


@dataclass(frozen=True)
class PointTarget:
    """The detected target: ``points`` (n, 2) float64, pixels (image frame), the sub-pixel centroids of the white
    points in raster order of their first pixel (the features do not depend on the order); ``plate_area_px``: the
    plate's dark pixels (holes not counted); ``plate_bbox``: the plate's ``(x, y, w, h)``, pixels."""

    points: np.ndarray
    plate_area_px: int
    plate_bbox: tuple[int, int, int, int]


_DISC = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))


def _check_rgb(rgb: np.ndarray) -> None:
    if not isinstance(rgb, np.ndarray) or rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(
            f"expected an H x W x 3 uint8 RGB image, got {getattr(rgb, 'shape', None)} "
            f"{getattr(rgb, 'dtype', type(rgb))}"
        )


def _touches(x: int, y: int, w: int, h: int, shape: tuple[int, ...], border_px: int) -> bool:
    rows, cols = shape[:2]
    return x < border_px or y < border_px or x + w > cols - border_px or y + h > rows - border_px


def _detect(
    rgb: np.ndarray, n: int, dark_max: int, bright_min: int, min_area_px: int, border_px: int
) -> tuple[PointTarget | None, str | None]:
    """(target, None) when found, else (None, reason). See ``detect_points``."""
    _check_rgb(rgb)
    if n < 1 or not 0 <= dark_max < bright_min <= 255 or min_area_px < 1 or border_px < 0:
        raise ValueError(f"bad detection parameters: n={n} dark_max={dark_max} bright_min={bright_min} "
                         f"min_area_px={min_area_px} border_px={border_px}")
    # 1. The plate: the largest 8-connected component of pixels dark in every channel (whole image, once).
    dark = cv2.inRange(rgb, (0, 0, 0), (dark_max, dark_max, dark_max))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(dark, connectivity=8)
    if count <= 1:
        return None, "no plate"
    label = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    x, y, w, h, area = (int(v) for v in stats[label])
    if _touches(x, y, w, h, rgb.shape, border_px):
        return None, "plate touches the border"
    # 2. Everything below works in the plate's box, padded by one pixel so that its outside is connected.
    x0, y0 = max(x - 1, 0), max(y - 1, 0)
    x1, y1 = min(x + w + 1, rgb.shape[1]), min(y + h + 1, rgb.shape[0])
    plate = np.zeros((y1 - y0 + 2, x1 - x0 + 2), np.uint8)
    plate[1:-1, 1:-1] = (labels[y0:y1, x0:x1] == label).view(np.uint8)
    # Holes: background not 4-connected to the outside (4-connected background is the dual of the 8-connected
    # plate). Flood the outside from the padded corner; what stays 0 is a hole.
    flooded = plate.copy()
    cv2.floodFill(flooded, None, (0, 0), 1)
    filled = (plate | (flooded == 0))[1:-1, 1:-1]
    plate = plate[1:-1, 1:-1]
    # 3. The points: bright (every channel >= bright_min) 8-connected components inside the filled plate.
    crop = rgb[y0:y1, x0:x1]
    bright = cv2.inRange(crop, (bright_min,) * 3, (255, 255, 255)) & (filled * 255)
    count, blobs, bstats, _ = cv2.connectedComponentsWithStats(bright, connectivity=8)
    keep = np.flatnonzero(bstats[1:, cv2.CC_STAT_AREA] >= min_area_px) + 1
    if len(keep) != n:
        return None, f"{len(keep)} points of {n}"
    for k in keep:
        bx, by, bw, bh = (int(v) for v in bstats[k, :4])
        if _touches(bx + x0, by + y0, bw, bh, rgb.shape, border_px):
            return None, "point touches the border"
    # 4. Sub-pixel centroids: intensity-weighted over each point's pixels grown by 2 px (the anti-aliased rim),
    # weights = grey level above the plate's mean level, so the plate around contributes ~0.
    remap = np.zeros(count, np.uint16)
    remap[keep] = np.arange(1, n + 1, dtype=np.uint16)
    grown = cv2.dilate(remap[blobs], _DISC)
    grown[filled == 0] = 0
    grey = cv2.cvtColor(crop, cv2.COLOR_RGB2GRAY).astype(np.float64)
    weight = np.clip(grey - cv2.mean(grey, plate)[0], 0.0, None)
    weight[grown == 0] = 0.0
    rows, cols = np.indices(grown.shape, dtype=np.float64)
    flat = grown.ravel()
    wsum = np.bincount(flat, weight.ravel(), n + 1)[1:]
    xs = np.bincount(flat, (weight * cols).ravel(), n + 1)[1:] / wsum + x0
    ys = np.bincount(flat, (weight * rows).ravel(), n + 1)[1:] / wsum + y0
    return PointTarget(points=np.stack([xs, ys], axis=1), plate_area_px=area, plate_bbox=(x, y, w, h)), None


def detect_points(
    rgb: np.ndarray, *, n: int = 4, dark_max: int = 60, bright_min: int = 170, min_area_px: int = 3,
    border_px: int = 1,
) -> PointTarget | None:
    """The white points of the black-plate target (section 2.4.4, Fig. 2.10), or None when the features are lost.

    ``rgb``: H x W x 3 uint8, RGB. The plate is the largest 8-connected component of dark pixels (every channel
    <= ``dark_max``) with its holes filled; the points are the 8-connected components of bright pixels (every
    channel >= ``bright_min``) inside it, those under ``min_area_px`` pixels ignored (specks). Each point is the
    intensity-weighted centroid (pixels, image frame) of its bright pixels grown by 2 px, with the grey level above
    the plate's mean as weight, so anti-aliased edges count by their coverage. Returns None unless exactly ``n``
    points are found and neither the plate nor a point comes within ``border_px`` pixels of the image border (0:
    no border check); ``why_lost`` gives the reason.

    Cost: one ``inRange`` and one labelling of the whole image; the rest runs in the plate's bounding box.
    """
    return _detect(rgb, n, dark_max, bright_min, min_area_px, border_px)[0]


def why_lost(
    rgb: np.ndarray, *, n: int = 4, dark_max: int = 60, bright_min: int = 170, min_area_px: int = 3,
    border_px: int = 1,
) -> str | None:
    """Why ``detect_points`` with the same arguments returns None, or None if it finds the target.

    Reasons: ``"no plate"`` (no dark pixel), ``"plate touches the border"``, ``"<k> points of <n>"``,
    ``"point touches the border"``. It repeats the detection: call it only after ``detect_points`` failed
    (for reporting), not on every frame.
    """
    return _detect(rgb, n, dark_max, bright_min, min_area_px, border_px)[1]


# ----------------------------------------------------------------------------------------------------- moments


def _check_points(points: np.ndarray, min_n: int = 1) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < min_n or not np.all(np.isfinite(p)):
        raise ValueError(f"expected (N >= {min_n}, 2) finite image points, got shape {p.shape}")
    return p


def raw_moments(points: np.ndarray, order: int = 3) -> dict[tuple[int, int], float]:
    """``{(i, j): m_ij}`` for ``i + j <= order``, ``m_ij = sum_k x_k^i y_k^j`` (eq. 2.28).

    ``points``: (N, 2) pixels, image frame. ``m_ij`` in px^(i+j); ``m00 = N``.
    """
    p = _check_points(points)
    x, y = p[:, 0], p[:, 1]
    return {(i, j): float(np.sum(x**i * y**j)) for i in range(order + 1) for j in range(order + 1 - i)}


def central_moments(points: np.ndarray, order: int = 3) -> dict[tuple[int, int], float]:
    """``{(i, j): mu_ij}`` for ``i + j <= order``: the moments (eq. 2.28) of the points about their centroid
    (eq. 2.29), ``mu_ij = sum_k (x_k - x_g)^i (y_k - y_g)^j``, px^(i+j); invariant to image translation."""
    p = _check_points(points)
    return raw_moments(p - p.mean(axis=0), order)


# ---------------------------------------------------------------------------------------------------- features


def centering(points: np.ndarray) -> np.ndarray:
    """``(x_g, y_g) = (m10 / m00, m01 / m00)`` (eq. 2.29), pixels, image frame: the task e_g."""
    return _check_points(points).mean(axis=0)


def zoom(points: np.ndarray) -> np.ndarray:
    """``(a,)`` with ``a = sqrt(mu20 + mu02)``, pixels: the task e_z.

    For points ``m00 = N`` carries no size, so the "area" of [Chaumette, 2004] is the second-order spread: the
    root of the summed squared distances to the centroid. It scales as 1/Z for a target at depth Z (mm): it grows
    as the target comes closer; invariant to image translation and to rotation about the optical axis.
    """
    mu = central_moments(points, 2)
    return np.array([math.sqrt(mu[2, 0] + mu[0, 2])])


def _alpha(mu: Mapping[tuple[int, int], float]) -> float:
    return 0.5 * math.atan2(2.0 * mu[1, 1], mu[2, 0] - mu[0, 2])


def orientation(points: np.ndarray) -> np.ndarray:
    """``(alpha,)`` with ``alpha = 0.5 atan2(2 mu11, mu20 - mu02)``, radians in (-pi/2, pi/2]: the direction of
    the point set's major principal axis from ``+x`` towards ``+y`` (task e_alpha, [Chaumette, 2004]).

    It has period pi (an axis, not a vector) and is undefined when ``mu20 = mu02`` and ``mu11 = 0`` (e.g. a
    square of points, or N < 2): it then reads 0. Use an elongated target (e.g. 50 x 30 mm).
    """
    return np.array([_alpha(central_moments(_check_points(points, 2), 2))])


def perspective(points: np.ndarray) -> np.ndarray:
    """``(p_x, p_y) = (mu'12, mu'21) / (N (a / sqrt(N))^3)``, dimensionless: the task e_R (section 2.4.4).

    ``mu'_ij``: central moments of the points in their principal-axes frame (the centred points rotated by
    ``-alpha``, ``orientation``), ``a``: ``zoom``. So (with ``N (a / sqrt(N))^3 = a^3 / sqrt(N)``) they are
    invariant to image translation, scale and rotation about the optical axis, and zero for any point set
    symmetric about both its principal axes (a frontal rectangle). ``p_x = sum x' y'^2`` responds to a tilt of
    the plate about the image's vertical axis (omega_y: the +x' side, nearer, looks taller) and ``p_y =
    sum x'^2 y'`` to a tilt about the horizontal axis (omega_x); each changes sign with the sense of the tilt.

    Caveat: alpha is an axis (period pi); where it wraps at +-pi/2, or where the principal axes swap (a tilt
    that makes the image of the long side shorter than the short side), ``(x', y')`` flip and both components
    change sign. Keep the target's major axis away from vertical.
    """
    p = _check_points(points, 2)
    centred = p - p.mean(axis=0)
    mu = raw_moments(centred, 2)
    a2 = mu[2, 0] + mu[0, 2]
    if a2 <= 0.0:
        raise ValueError("perspective: the points coincide (zoom is 0)")
    alpha = _alpha(mu)
    c, s = math.cos(alpha), math.sin(alpha)
    xr = c * centred[:, 0] + s * centred[:, 1]
    yr = -s * centred[:, 0] + c * centred[:, 1]
    scale = a2**1.5 / math.sqrt(len(p))
    return np.array([np.sum(xr * yr**2), np.sum(xr**2 * yr)]) / scale


FeatureFn = Callable[[np.ndarray], np.ndarray]

#: name -> (function of (N, 2) points, dimension of its output), the tasks of section 2.4.4.
FEATURES: Mapping[str, tuple[FeatureFn, int]] = MappingProxyType({
    "centering": (centering, 2),
    "zoom": (zoom, 1),
    "orientation": (orientation, 1),
    "perspective": (perspective, 2),
})


def _names(name: str | Sequence[str]) -> tuple[str, ...]:
    names = (name,) if isinstance(name, str) else tuple(name)
    unknown = [k for k in names if k not in FEATURES]
    if unknown:
        raise ValueError(f"unknown features {unknown}; known: {sorted(FEATURES)}")
    return names


def feature_vector(points: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """The features ``names`` (keys of ``FEATURES``) of the points, concatenated in that order, float64
    (dimension the sum of theirs)."""
    parts = [FEATURES[k][0](points) for k in _names(names)]
    return np.concatenate(parts) if parts else np.zeros(0)


def wrap_half_pi(angle: np.ndarray | float) -> np.ndarray:
    """Angles (radians) wrapped into (-pi/2, pi/2] (period pi, as for the orientation alpha)."""
    return np.pi / 2 - np.mod(np.pi / 2 - np.asarray(angle, dtype=np.float64), np.pi)


def feature_error(s: np.ndarray, s_star: np.ndarray, name: str | Sequence[str]) -> np.ndarray:
    """The task error ``e = s - s*`` (eq. 2.26), float64, with orientation differences wrapped into (-pi/2, pi/2].

    ``name``: the feature of ``s`` and ``s_star`` (a key of ``FEATURES``), or the names of a vector made by
    ``feature_vector``; the dimensions must match.
    """
    names = _names(name)
    s, s_star = np.asarray(s, dtype=np.float64), np.asarray(s_star, dtype=np.float64)
    dim = sum(FEATURES[k][1] for k in names)
    if s.shape != (dim,) or s_star.shape != (dim,):
        raise ValueError(f"feature_error: expected two ({dim},) vectors for {list(names)}, got {s.shape}, "
                         f"{s_star.shape}")
    e = s - s_star
    start = 0
    for k in names:
        if k == "orientation":
            e[start] = wrap_half_pi(e[start])
        start += FEATURES[k][1]
    return e
