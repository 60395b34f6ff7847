"""Colour-blob segmentation and image moments (thesis section 2.4.4, eqs. 2.28-2.29).

Salient objects (and the robot's green hand marker) are found by thresholding an RGB camera image in HSV,
cleaning the mask with a small morphological open/close, keeping the largest connected component per colour
and describing it by its image moments: area ``m00``, centroid ``(m10/m00, m01/m00)`` (eq. 2.29) and the
orientation and axis lengths from the second-order central moments [Chaumette, 2004].

Image frame: pixel coordinates ``(u, v)`` with ``u`` to the right (column) and ``v`` down (row), origin at the
centre of the top-left pixel. Angles are in radians, measured from the ``+u`` axis towards ``+v`` (i.e. clockwise
as seen on screen, the same sense as ``cv2.ellipse``'s ``angle``), wrapped to ``(-pi/2, pi/2]``.

Hue follows OpenCV's 8-bit convention: ``H`` in ``[0, 180)`` (degrees / 2), ``S`` and ``V`` in ``[0, 255]``.
Pure functions only: numpy and OpenCV, no transport, viewer or simulator.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class ColorRange:
    """An inclusive HSV box ``lo_hsv <= hsv <= hi_hsv`` (OpenCV 8-bit units, H in [0, 180)).

    Hue wrap-around (red) is handled by giving ``lo_hsv[0] > hi_hsv[0]``: the hue test then becomes
    ``H >= lo_h or H <= hi_h``. Several ranges with the same ``name`` are OR-ed together by ``find_blobs``.
    """

    name: str
    lo_hsv: tuple[int, int, int]
    hi_hsv: tuple[int, int, int]

    def __post_init__(self) -> None:
        for lo, hi, top in zip(self.lo_hsv, self.hi_hsv, (179, 255, 255), strict=True):
            if not (0 <= lo <= top and 0 <= hi <= top):
                raise ValueError(f"ColorRange {self.name!r}: HSV bounds out of range: {self.lo_hsv}, {self.hi_hsv}")
        if self.lo_hsv[1] > self.hi_hsv[1] or self.lo_hsv[2] > self.hi_hsv[2]:
            raise ValueError(f"ColorRange {self.name!r}: S/V lower bound above upper bound")

    @property
    def wraps(self) -> bool:
        """True when the hue interval wraps around 180 -> 0 (e.g. red)."""
        return self.lo_hsv[0] > self.hi_hsv[0]


@dataclass(frozen=True)
class Blob:
    """One segmented blob described by its image moments (section 2.4.4).

    ``area``: m00, pixels. ``u``, ``v``: centroid m10/m00, m01/m00, pixels (image frame, see module docstring).
    ``theta``: orientation of the major axis, 0.5 * atan2(2 mu11, mu20 - mu02), radians in (-pi/2, pi/2].
    ``semi_major``, ``semi_minor``: semi-axis lengths (pixels) of the ellipse with the same second moments,
    ``2 sqrt(lambda)`` for the eigenvalues ``lambda`` of the normalised central second-moment matrix
    ``[[mu20, mu11], [mu11, mu02]] / m00`` (exact for a filled ellipse).
    ``bbox``: ``(x, y, w, h)`` pixels. ``at_border``: the blob touches the image border (it may be truncated,
    so its centroid and area are biased).
    """

    name: str
    area: float
    u: float
    v: float
    theta: float
    semi_major: float
    semi_minor: float
    bbox: tuple[int, int, int, int]
    at_border: bool

    @property
    def centroid(self) -> np.ndarray:
        """``(u, v)`` as a (2,) float array, pixels."""
        return np.array([self.u, self.v], dtype=float)

    @property
    def eccentricity(self) -> float:
        """sqrt(1 - (minor/major)^2): 0 for a disc, -> 1 for a line."""
        if self.semi_major <= 0.0:
            return 0.0
        return math.sqrt(max(0.0, 1.0 - (self.semi_minor / self.semi_major) ** 2))


# Defaults for saturated, well-lit synthetic colours (the simulator's markers). S, V >= 100 rejects greys/shadows.
GREEN = ColorRange("green", (45, 100, 60), (75, 255, 255))  # the robot's hand marker
RED = ColorRange("red", (170, 100, 60), (10, 255, 255))  # hue wraps around 0
YELLOW = ColorRange("yellow", (22, 100, 60), (38, 255, 255))
# Blue needs more saturation than the others: the robot's blue-grey arm (0.35, 0.45, 0.60) is S ~ 106 when lit.
BLUE = ColorRange("blue", (105, 160, 60), (130, 255, 255))
MAGENTA = ColorRange("magenta", (140, 100, 60), (165, 255, 255))
CYAN = ColorRange("cyan", (80, 100, 60), (100, 255, 255))  # the robot's elbow marker (between green and blue)
DEFAULT_RANGES: tuple[ColorRange, ...] = (GREEN, CYAN, RED, YELLOW, BLUE, MAGENTA)


def _check_rgb(rgb: np.ndarray) -> None:
    if not isinstance(rgb, np.ndarray) or rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(
            f"expected an H x W x 3 uint8 RGB image, got {getattr(rgb, 'shape', None)} "
            f"{getattr(rgb, 'dtype', type(rgb))}"
        )


def rgb_to_hsv(rgb: np.ndarray) -> np.ndarray:
    """RGB (H x W x 3 uint8) -> HSV (H x W x 3 uint8, OpenCV units: H in [0, 180))."""
    _check_rgb(rgb)
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)


def color_mask(hsv: np.ndarray, color: ColorRange) -> np.ndarray:
    """Binary mask (H x W uint8, 0/255) of the pixels of an HSV image inside ``color``'s range (wrap-aware)."""
    lo = np.array(color.lo_hsv, dtype=np.uint8)
    hi = np.array(color.hi_hsv, dtype=np.uint8)
    if not color.wraps:
        return cv2.inRange(hsv, lo, hi)
    upper = cv2.inRange(hsv, lo, np.array([179, hi[1], hi[2]], dtype=np.uint8))
    lower = cv2.inRange(hsv, np.array([0, lo[1], lo[2]], dtype=np.uint8), hi)
    return cv2.bitwise_or(upper, lower)


def clean_mask(mask: np.ndarray, kernel_size: int = 3) -> np.ndarray:
    """Morphological opening (removes specks) then closing (fills pin-holes) with an elliptic kernel.

    ``mask``: H x W uint8 (0/255). ``kernel_size`` in pixels; 0 or 1 returns the mask unchanged.
    """
    if kernel_size <= 1:
        return mask
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (kernel_size, kernel_size))
    opened = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
    return cv2.morphologyEx(opened, cv2.MORPH_CLOSE, kernel)


def _largest_label(binary: np.ndarray, min_area: int) -> tuple[np.ndarray, int, tuple[int, int, int, int]] | None:
    """(labels, label, bounding box x, y, w, h) of the largest 8-connected component of a 0/non-zero uint8 image,
    or None if none has ``min_area`` px."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(binary, connectivity=8)
    if n <= 1:
        return None
    areas = stats[1:, cv2.CC_STAT_AREA]
    best = int(np.argmax(areas))
    if areas[best] < max(1, min_area):
        return None
    x, y, w, h = (int(v) for v in stats[best + 1, :4])
    return labels, best + 1, (x, y, w, h)


def largest_component(mask: np.ndarray, min_area: int = 1) -> np.ndarray | None:
    """The largest 8-connected component of ``mask`` as a 0/255 uint8 mask, or None if none has ``min_area`` px."""
    found = _largest_label((mask > 0).astype(np.uint8), min_area)
    if found is None:
        return None
    labels, label, _ = found
    return np.where(labels == label, 255, 0).astype(np.uint8)


def _blob(name: str, m: dict[str, float], offset: tuple[int, int], bbox: tuple[int, int, int, int],
          shape: tuple[int, ...]) -> Blob:
    """The blob of ``cv2.moments`` ``m`` of a region whose pixel (0, 0) is image pixel ``offset`` (raw moments
    shift with it, central ones do not)."""
    m00 = m["m00"]
    u, v = m["m10"] / m00 + offset[0], m["m01"] / m00 + offset[1]
    mu20, mu02, mu11 = m["mu20"] / m00, m["mu02"] / m00, m["mu11"] / m00
    theta = 0.5 * math.atan2(2.0 * mu11, mu20 - mu02)
    half_trace = 0.5 * (mu20 + mu02)
    root = math.sqrt(max(0.0, (0.5 * (mu20 - mu02)) ** 2 + mu11**2))
    lam_major, lam_minor = half_trace + root, max(0.0, half_trace - root)
    x, y, w, h = bbox
    rows, cols = shape[:2]
    return Blob(name=name, area=float(m00), u=float(u), v=float(v), theta=float(theta),
                semi_major=2.0 * math.sqrt(lam_major), semi_minor=2.0 * math.sqrt(lam_minor),
                bbox=(int(x), int(y), int(w), int(h)),
                at_border=bool(x == 0 or y == 0 or x + w >= cols or y + h >= rows))


def blob_from_mask(mask: np.ndarray, name: str = "") -> Blob | None:
    """Image moments (section 2.4.4) of all non-zero pixels of ``mask`` (H x W), or None if it is empty.

    m_ij = sum_k u_k^i v_k^j (eq. 2.28) over the pixel centres; centroid (m10/m00, m01/m00) (eq. 2.29);
    theta = 0.5 atan2(2 mu11, mu20 - mu02); semi-axes 2 sqrt(eig([[mu20, mu11], [mu11, mu02]] / m00)).
    """
    binary = (np.asarray(mask) > 0).astype(np.uint8)
    m = cv2.moments(binary, binaryImage=True)
    if m["m00"] <= 0:
        return None
    return _blob(name, m, (0, 0), cv2.boundingRect(binary), binary.shape)


def find_blobs(
    rgb: np.ndarray,
    ranges: Iterable[ColorRange] = DEFAULT_RANGES,
    min_area: int = 20,
    kernel_size: int = 3,
) -> dict[str, Blob | None]:
    """Largest blob per colour in an RGB image.

    ``rgb``: H x W x 3 uint8 (RGB order, as the simulator's cameras deliver). ``ranges``: colour ranges; ranges
    sharing a name are OR-ed. ``min_area``: pixels, after the clean-up. Returns ``{name: Blob}``, with None for a
    colour that is lost (nothing, or nothing large enough). Blobs touching the border have ``at_border`` set.
    """
    hsv = rgb_to_hsv(rgb)
    masks: dict[str, np.ndarray] = {}
    for color in ranges:
        mask = color_mask(hsv, color)
        masks[color.name] = cv2.bitwise_or(masks[color.name], mask) if color.name in masks else mask
    return {name: largest_blob(clean_mask(mask, kernel_size), min_area, name) for name, mask in masks.items()}


def largest_blob(mask: np.ndarray, min_area: int = 1, name: str = "") -> Blob | None:
    """``blob_from_mask(largest_component(mask))``, computed inside the component's bounding box only (the whole
    image is labelled once; moments and the component mask cover just the box, then shift back: raw moments by
    the box offset, central moments are translation invariant)."""
    # Label only the box around every set pixel (a colour is a few small blobs in a mostly empty image).
    rx, ry, rw, rh = cv2.boundingRect(mask)
    if rw == 0 or rh == 0:
        return None
    found = _largest_label(mask[ry : ry + rh, rx : rx + rw], min_area)
    if found is None:
        return None
    labels, label, (x, y, w, h) = found
    sub = (labels[y : y + h, x : x + w] == label).astype(np.uint8)
    return _blob(name, cv2.moments(sub, binaryImage=True), (x + rx, y + ry), (x + rx, y + ry, w, h), mask.shape)
