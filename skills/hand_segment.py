"""Segmenting the robot's own hand in an eye image: the data path of the hand visuo-motor map (section 2.2).

The hand map (:mod:`skills.hand_map`) needs the image of the hand alone. The robot finds its hand by the green
marker on the back of the hand (:func:`skills.blobs.find_blobs`, colour ``GREEN``) and segments the hand around
it by colour:

1. **Colour test** (:func:`hand_colour_mask`). The simulator renders every surface with a Lambert shader and white
   light, ``pixel = 255 * min(albedo * L, 1)`` per channel, with one scalar ``L`` per pixel between the ambient
   (0.45) and ambient + directional (0.45 + 0.75 = 1.2) intensity. A white light keeps the albedo's channel
   ratios, so the test uses them, not the brightness (``L`` is unknown for every pixel). Albedos
   (sim/params.py ``Colours``, sim/world.py ``TableConfig``/``FloorConfig``):

   ==========  ========================  ======================================================
   surface     albedo (R, G, B)          rendered (default scene, measured)
   ==========  ========================  ======================================================
   hand        0.90, 0.90, 0.86          R 103..255, G = R, B = 0.956 R; clipped (255, 255, 244+)
   table       0.82, 0.82, 0.80          top (237, 237, 231) everywhere; never clips
   background  floor 0.35, 0.35, 0.37    (101, 101, 107): B > R
   arm         0.35, 0.45, 0.60          blue: G - R and B - R large
   head/torso  0.12-0.25, same, +0.02    dark, B > R
   ==========  ========================  ======================================================

   The hand and the table are both light, neutral (R = G) and yellowish (B < R); they differ only in their
   chroma ``(R - B) / R``: 0.044 for the hand, 0.024 for the table. A pixel is hand-coloured when
   ``|R - G| <= rg_tol`` and either its chroma is in ``[chroma_min, chroma_max]`` (defaults 0.034 and 0.075:
   midway to the table's, and above the hand's plus the 8-bit rounding at the darkest hand pixel, R = 103,
   which is +-0.01), or R and G are clipped (``>= clip_level``, 253): the hand clips where ``L > 1.11``, the
   table never does (at most 0.82 * 1.2 * 255 = 251). Everything else in the scenes has B >= R, R != G or
   chroma far above 0.075 (yellow, red, skin), so it fails the test. The darkest hand pixels (only ambient
   light) have a rounding margin of about one grey level, so a few of them may be lost.
2. **Marker**: the green marker's pixels within ``1.6`` marker radii of ``marker_uv``, dilated by one pixel
   (their rim is blended with the hand), are added: the marker stands on the back of the hand and hides part
   of it.
3. **Window**: only a square of half-side ``window_radii`` marker radii about the marker is searched; the marker
   radius is ``sqrt(marker_area / pi)`` pixels, so the window scales with the hand's apparent size (the hand
   reaches about 12 marker radii from the marker: 0.14 m to the fingertips, marker radius 12 mm).
4. **Component**: the 8-connected component containing the marker centre (else the one nearest to it) is the
   hand. On the simulator's renders the colour test is clean (no table or background pixel passes, measured),
   so no morphological clean-up is needed, and none is done by default: a closing would fill the one-pixel
   gaps between the fingers that the appearance vector should keep (``close_kernel`` enables one).
5. **Rejection** (``None``): the component is smaller than ``min_area_ratio`` times the marker's area, or touches
   the image border (the hand is cut, its normalised appearance would be wrong), or touches the window border
   (the hand does not fit the window: too close, or a leak into a same-coloured surface).

:func:`hand_vector` feeds :func:`skills.hand_map.normalise_hand` with the masked image (grey appearance of the
hand, zero elsewhere): the scale-normalised vector that :class:`skills.hand_map.HandMap` takes.

Pixel coordinates as in :mod:`skills.blobs`: ``(u, v)`` = (column, row), origin at the centre of the top-left
pixel. Pure functions: numpy and OpenCV only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from skills.blobs import GREEN, color_mask
from skills.hand_map import normalise_hand


@dataclass(frozen=True)
class HandColour:
    """Thresholds of the hand's colour test (8-bit RGB; see the module docstring for how they are derived).

    ``rg_tol``: largest ``|R - G|`` [grey levels]. ``chroma_min``, ``chroma_max``: bounds of ``(R - B) / R``
    (dimensionless). ``clip_level``: R and G at or above it count as a clipped (over-exposed) hand pixel when
    ``B < R`` or all three are clipped. ``min_level``: darkest R accepted [grey levels]."""

    rg_tol: int = 2
    chroma_min: float = 0.034
    chroma_max: float = 0.075
    clip_level: int = 253
    min_level: int = 60


HAND = HandColour()
"""Thresholds for the simulator's hand (albedo 0.90, 0.90, 0.86) against its table (0.82, 0.82, 0.80)."""


def _check_rgb(rgb: np.ndarray) -> None:
    if not isinstance(rgb, np.ndarray) or rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"expected an H x W x 3 uint8 RGB image, got {getattr(rgb, 'shape', None)}")


def hand_colour_mask(rgb: np.ndarray, colour: HandColour = HAND) -> np.ndarray:
    """0/255 uint8 ``(H, W)`` mask of the hand-coloured pixels of an RGB ``(H, W, 3)`` uint8 image."""
    _check_rgb(rgb)
    r, g, b = (rgb[..., i].astype(np.int16) for i in range(3))
    neutral = np.abs(r - g) <= colour.rg_tol
    d = r - b
    rf = r.astype(np.float32)
    chroma = (d >= colour.chroma_min * rf) & (d <= colour.chroma_max * rf) & (r >= colour.min_level)
    clipped = (r >= colour.clip_level) & (g >= colour.clip_level) & (b <= r)
    return np.where(neutral & (chroma | clipped), 255, 0).astype(np.uint8)


def marker_radius(marker_area: float) -> float:
    """Apparent marker radius [pixels] of a disc of ``marker_area`` pixels."""
    return math.sqrt(max(float(marker_area), 0.0) / math.pi)


def segment_hand(
    rgb: np.ndarray,
    marker_uv: tuple[float, float] | np.ndarray,
    marker_area: float,
    *,
    colour: HandColour = HAND,
    window_radii: float = 15.0,
    min_area_ratio: float = 3.0,
    close_kernel: int = 0,
) -> np.ndarray | None:
    """Mask of the robot's hand around its marker, or None.

    Args:
        rgb: ``(H, W, 3)`` uint8 RGB eye image.
        marker_uv: ``(u, v)`` marker centroid [pixels] (e.g. ``find_blobs(rgb)["green"].centroid``).
        marker_area: marker blob area [pixels]; sets the apparent scale (marker radius ``sqrt(area / pi)``).
        colour: colour-test thresholds (:class:`HandColour`).
        window_radii: half-side of the search window about the marker, in marker radii.
        min_area_ratio: smallest accepted hand area, in marker areas.
        close_kernel: side [pixels] of the elliptic closing kernel (0 or 1: none).

    Returns:
        ``(H, W)`` uint8 mask (255 on the hand, marker included, 0 elsewhere), or None when the marker is
        outside the image, the hand is smaller than ``min_area_ratio * marker_area``, or it touches the image
        border or the window border (see the module docstring).
    """
    _check_rgb(rgb)
    rows, cols = rgb.shape[:2]
    u, v = float(marker_uv[0]), float(marker_uv[1])
    if not (0.0 <= u < cols and 0.0 <= v < rows) or marker_area <= 0:
        return None
    rad = max(marker_radius(marker_area), 1.0)
    half = max(int(math.ceil(window_radii * rad)), 2)
    x0, y0 = max(int(u) - half, 0), max(int(v) - half, 0)
    x1, y1 = min(int(u) + half + 1, cols), min(int(v) + half + 1, rows)
    win = rgb[y0:y1, x0:x1]

    mask = hand_colour_mask(win, colour)
    # The marker's own pixels (green, near the given centre) belong to the hand.
    green = color_mask(cv2.cvtColor(win, cv2.COLOR_RGB2HSV), GREEN)
    yy, xx = np.mgrid[y0:y1, x0:x1]
    near = (xx - u) ** 2 + (yy - v) ** 2 <= (1.6 * rad + 1.0) ** 2
    marker = np.where((green > 0) & near, 255, 0).astype(np.uint8)
    # one pixel more, so that the marker's blended rim joins the hand around it
    mask |= cv2.dilate(marker, np.ones((3, 3), np.uint8))
    if close_kernel > 1:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (close_kernel, close_kernel))
        # pad so that the closing does not glue the mask to the window border
        padded = cv2.copyMakeBorder(mask, close_kernel, close_kernel, close_kernel, close_kernel,
                                    cv2.BORDER_CONSTANT, value=0)
        closed = cv2.morphologyEx(padded, cv2.MORPH_CLOSE, kernel)
        mask = closed[close_kernel:-close_kernel, close_kernel:-close_kernel]

    n, labels, stats, _ = cv2.connectedComponentsWithStats((mask > 0).astype(np.uint8), connectivity=8)
    if n <= 1:
        return None
    iu, iv = min(max(int(u) - x0, 0), x1 - x0 - 1), min(max(int(v) - y0, 0), y1 - y0 - 1)
    label = int(labels[iv, iu])
    if label == 0:  # the nearest component to the marker centre
        ys, xs = np.nonzero(labels)
        k = int(np.argmin((xs - iu) ** 2 + (ys - iv) ** 2))
        label = int(labels[ys[k], xs[k]])
    x, y, w, h, area = (int(s) for s in stats[label])
    if area < min_area_ratio * marker_area:
        return None
    # cut by the image border (window edges that are image edges) or by the window itself: either way,
    # a window-edge contact means the hand may continue outside what was searched
    if x == 0 or y == 0 or x + w >= x1 - x0 or y + h >= y1 - y0:
        return None
    out = np.zeros((rows, cols), np.uint8)
    out[y0:y1, x0:x1][labels == label] = 255
    return out


def hand_vector(
    rgb: np.ndarray,
    marker_uv: tuple[float, float] | np.ndarray,
    marker_area: float,
    size: tuple[int, int] = (32, 32),
    **kwargs: float,
) -> np.ndarray | None:
    """Scale-normalised appearance vector of the segmented hand, ``(size[0] * size[1],)`` float32, or None.

    :func:`segment_hand` (``kwargs`` go to it), then :func:`skills.hand_map.normalise_hand` of the hand's
    pixels (RGB, zero outside the mask; normalise_hand turns it grey) with the mask's bounding box: the
    input :class:`skills.hand_map.HandMap` fits and predicts from (a row of ``HandMap.fit``'s ``(N, D)``)."""
    mask = segment_hand(rgb, marker_uv, marker_area, **kwargs)
    if mask is None:
        return None
    pts = cv2.findNonZero(mask)
    bbox = cv2.boundingRect(pts)
    hand = np.where(mask[..., None] > 0, rgb, 0).astype(np.uint8)
    return normalise_hand(hand, tuple(int(b) for b in bbox), size)


def lowest_point(mask: np.ndarray | None, band_px: float = 2.0) -> tuple[float, float] | None:
    """The hand's lowest point in the image: the centroid ``(u, v)`` [pixels] of the mask's pixels within
    ``band_px`` rows of its lowest one (largest ``v``), or None for no mask or an empty one.

    Seen from the head (above and behind the hand), a hand pre-shaped for a precision grip, palm down, has the
    thumb tip lowest: it hangs below the palm, opposed to the index, about 2 cm from the grip's centre, where the
    marker on the back of the hand is about 10 cm from it. A point that close to the grip moves far less with the
    hand's orientation than the marker does (:mod:`actors.grasper` servos it for the precision grip's approach).
    The band averages over a few rows, for a sub-pixel estimate that does not jump with one pixel."""
    if mask is None:
        return None
    vs, us = np.nonzero(mask)
    if vs.size == 0:
        return None
    sel = vs >= vs.max() - band_px
    return float(us[sel].mean()), float(vs[sel].mean())
