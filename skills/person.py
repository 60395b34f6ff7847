"""Locating the demonstrator in a foreground map by template matching (Lopes 2006, section 4.3.1).

The thesis: "Having a model of the background, we can determine the areas in the image where motion has been
observed. After detection, the position of the person is estimated by template matching and correlation. The
template consists of a rectangle for the body, on top of which, a second rectangle represents the head. [...]
By scaling the template, we can estimate the size of the person and the scale parameter, s, of the camera model.
In addition, if we need to detect if the person is rotated with respect to the camera, we can scale the template
independently in each direction, and estimate this rotation by the ratio between the head height and shoulder
width." The shoulders and the hip, the fixed points of the 3D view-point transformation (section 4.1.1), are read
off the matched template. Here:

1. **Template** (:class:`PersonTemplate`, :func:`template_layout`, :func:`render_template`). A body (torso)
   rectangle ``shoulder_width`` x ``torso_height`` (shoulder line to hip) with a head rectangle ``head_width`` x
   ``head_height`` centred on top of it (touching: the neck is part of the head rectangle), the proportions of a
   fronto-parallel adult. Defaults [m]: shoulders 0.40 wide (an adult's biacromial breadth, and the simulated
   demonstrator's ``DemonstratorBody.shoulder_width``), shoulder to hip 0.55, head 0.20 wide x 0.24 high (chin to
   crown plus neck). It is drawn at ``sx`` pixels per metre horizontally and ``sy`` vertically inside a window
   that adds a background band ``margin`` (0.10 m, at ``sy``, so that it does not vanish when ``sx`` is small) left,
   right and above the silhouette, and ``margin_below`` (also 0.10 m) under the hip. The template is +1 inside the
   silhouette and ``-a`` in the band and beside the head above the shoulders, ``a`` = silhouette area / band area,
   so it has zero mean; edge pixels are anti-aliased (value by fractional coverage), so the score varies smoothly
   with the scales. Why the band: the silhouette alone would score as well in any window inside a larger blob;
   the band penalises foreground where the silhouette ends, so a template too small (band on the body) and one
   too large (silhouette on background) both score less than the right one, and the background beside the head
   places the shoulder line. The band under the hip is needed too: without it the bottom of the torso can leave
   a too-short window at no cost (measured: ``s`` 8 % low for a person turned by 65 degrees). Set
   ``margin_below=0`` where the legs below the hip are foreground (a standing person); ``s`` then rests on the
   head and the shoulder line.
2. **Correlation** (:func:`match_person`): ``cv2.matchTemplate(..., cv2.TM_CCOEFF_NORMED)``, the Pearson
   correlation of template and window, in [-1, 1]. Chosen over ``TM_CCORR_NORMED`` because it subtracts the
   window's mean: the score does not change with an offset or gain of the foreground map (a background model's
   probabilities rarely reach 0 and 1), a uniform window (all background, or inside a large blob) scores 0, and
   scores of templates of different sizes are comparable, so the best scale is the best score. (The mean
   subtraction also makes the two levels +1 / ``-a`` arbitrary: any two give the same score.) The map is rounded
   to multiples of 1/255 first, so that nearly uniform windows (a blurred map's 1e-8 tails) are exactly uniform
   instead of scoring a ratio of round-off errors, and a window holding less foreground mass than
   :data:`MIN_FILL` of the silhouette's area is no match.
3. **Search**: a person turned by a yaw angle ``a`` about the vertical axis keeps its heights (scale ``s``) and
   has an apparent shoulder width ``s W |cos a|``, so the template is searched over uniform scales ``s`` [px/m]
   (``scales``) and horizontal squeezes ``r`` (``aspect_ratios``, ``sx = r s``, ``sy = s``; the default grid goes
   to ``r = 1.2``, see :data:`DEFAULT_ASPECT_RATIOS`). Coarse to fine: the whole grid at half resolution
   (``coarse_factor``); then, at full resolution within a few pixels of the coarse match, a hill climb on a grid
   4 times finer in ``log s`` and ``r``, a quadratic fit of the score over the 3 x 3 cells around the best (2-D:
   the score has an oblique ridge, a template a little too tall and too narrow scoring like one a little too
   short and too wide) and a parabolic fit of the correlation peak for a sub-pixel position. A 320 x 240 map:
   about 130 ``matchTemplate`` calls, 85 ms on one core (measured in this repository's container). No guessing:
   None when the map holds less than ``min_area`` pixels' worth of foreground or the best score is below
   ``min_score`` (default 0.8: on the drawn scenes of tests/skills/test_person.py a person with arms and clutter
   scores 0.85-0.92, a clean one 0.99, random discs of a person's size up to 0.80, salt noise 0.2).
4. **Result** (:class:`PersonMatch`): the scale ``s = sy`` [px/m] (the scale parameter of the orthographic camera
   model, Annex A, ``u = s x``; ``relative_scale = s / nominal_scale`` is the nominal distance over the person's
   distance), the ratio (shoulder width / head height) measured over nominal, which is ``aspect = sx / sy``, and
   ``yaw_rad = arccos(clip(aspect, 0, 1))``. One view gives the magnitude of the yaw only (turning left or right
   narrows the silhouette alike). Near 0 the yaw is poorly determined (``arccos`` is steep at 1: one pixel of a
   48-pixel shoulder width, 2 % of ``aspect``, is 11 degrees), better at larger angles (2 % is 1.8 degrees at 50).
   A body with depth ``D`` really looks ``W |cos a| + D |sin a|`` wide, so a thick torso reads as less turned
   than it is; the template assumes a thin body, as the thesis does. By default (``head_turns=False``) the head's
   width scales with ``sy``, not ``sx``: a head is about round seen from above, so turning does not narrow it;
   ``head_turns=True`` squeezes the whole template, the thesis' literal independent scaling.

Image frame: pixel coordinates ``(u, v)``, ``u`` to the right (column), ``v`` down (row), origin at the centre
of the top-left pixel (as in :mod:`skills.blobs`), so pixel ``(i, j)`` covers ``[j - 0.5, j + 0.5) x [i - 0.5,
i + 0.5)``; rectangle edges and points are real-valued in that frame. Template-window coordinates (of
:class:`TemplateLayout`) instead put the window's top-left corner at ``(0, 0)``: pixel ``j`` covers ``[j, j + 1)``.
**Sides**: the demonstrator faces the camera, so the person's *right* shoulder is on the image *left*:
:attr:`PersonMatch.shoulder_left` is the top-left corner of the body rectangle, the image-left shoulder (the
demonstrator's right shoulder), :attr:`PersonMatch.shoulder_right` its top-right corner (the demonstrator's left
shoulder), :attr:`PersonMatch.hip` the bottom centre of the body rectangle. Units: pixels, metres, pixels per
metre, radians. Input: a foreground map ``(H, W)``, float in [0, 1] (probability of *not* being background) or
bool. Pure functions: numpy and OpenCV only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

DEFAULT_ASPECT_RATIOS: tuple[float, ...] = (1.2, 1.1, 1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3)
"""Coarse horizontal squeezes ``r = sx / sy``: yaw 0 to 72.5 degrees (``arccos 0.3``), and silhouettes up to 20 %
wider than nominal (arms down beside the body, a broad person), which a grid capped at 1 would fit with a larger
``s`` (measured: +19 % with the arms hanging, r capped at 1.1)."""

SCALE_STEP = 2.0 ** 0.25
"""Ratio of consecutive coarse scales of :func:`default_scales` (4 per octave)."""

MIN_FILL = 0.3
"""A window whose foreground mass is less than this fraction of the template's silhouette area is no match."""

MIN_TEMPLATE_PX = 8
"""Smallest template window side [px] searched (at the coarse resolution too)."""

_REFINE = 4  # the fine grid is this many times finer than the coarse one (in log s and in r)


@dataclass(frozen=True)
class PersonTemplate:
    """Body-and-head template of a fronto-parallel person. Lengths in metres: ``shoulder_width`` (body rectangle
    width), ``torso_height`` (shoulder line to hip), ``head_width`` and ``head_height`` (head rectangle, centred on
    top of the body), ``margin`` (background band left, right and above the silhouette) and ``margin_below``
    (under the hip); both bands are drawn at the vertical scale. ``nominal_scale``: pixels per metre at the
    nominal distance (default 100: a 320 x 240 eye with a 60 degree vertical field of view, focal length 208 px,
    at 2.08 m). ``head_turns``: the head's width scales with ``sx`` like the shoulders (the thesis' literal
    independent scaling) instead of with ``sy`` (a round head is as wide from any yaw)."""

    shoulder_width: float = 0.40
    torso_height: float = 0.55
    head_width: float = 0.20
    head_height: float = 0.24
    margin: float = 0.10
    margin_below: float = 0.10
    nominal_scale: float = 100.0
    head_turns: bool = False

    def __post_init__(self) -> None:
        for name in ("shoulder_width", "torso_height", "head_width", "head_height", "nominal_scale"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"PersonTemplate: {name} must be positive, got {v}")
        for name in ("margin", "margin_below"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"PersonTemplate: {name} must be non-negative, got {v}")
        if self.margin == 0 and self.margin_below == 0:
            raise ValueError("PersonTemplate: a template needs a background band (margin > 0)")

    @property
    def height(self) -> float:
        """Silhouette height head top to hip [m]."""
        return self.head_height + self.torso_height


@dataclass(frozen=True)
class TemplateLayout:
    """Geometry of a rendered template. ``shape``: ``(h, w)`` [px] of the window. ``body`` and ``head``:
    rectangles ``(x0, y0, x1, y1)`` (left, top, right, bottom edges) in window coordinates, where pixel ``j``
    covers ``[j, j + 1)``; ``sx``, ``sy``: the scales [px/m] they were drawn at."""

    shape: tuple[int, int]
    body: tuple[float, float, float, float]
    head: tuple[float, float, float, float]
    sx: float
    sy: float

    @property
    def body_centre(self) -> tuple[float, float]:
        x0, y0, x1, y1 = self.body
        return (0.5 * (x0 + x1), 0.5 * (y0 + y1))


@dataclass(frozen=True)
class PersonMatch:
    """A located person; image points ``(u, v)`` [px], scales [px/m], angles [rad].

    ``top_left``: the image position of the template window's top-left pixel (sub-pixel), ``size`` ``(w, h)`` of
    the window [px]; ``centre``: centre of the body (torso) rectangle. ``s``: vertical scale [px/m], the camera
    model's scale parameter; ``sx``: horizontal scale [px/m]; ``aspect`` = ``sx / s``, the measured (shoulder
    width / head height) over the nominal one; ``yaw_rad`` = ``arccos(clip(aspect, 0, 1))`` in ``[0, pi/2]``, the
    magnitude of the rotation about the vertical axis (its sign is not observable in one view);
    ``relative_scale`` = ``s / nominal_scale``. ``score``: the correlation (``TM_CCOEFF_NORMED``) in [-1, 1].
    ``body_box``, ``head_box``: ``(u_left, v_top, u_right, v_bottom)`` edges. ``shoulder_left``: the body's
    top-left corner, on the image left (the demonstrator's *right* shoulder when facing the camera);
    ``shoulder_right``: top-right corner (the demonstrator's left shoulder); ``hip``: bottom centre of the body."""

    top_left: tuple[float, float]
    size: tuple[int, int]
    centre: tuple[float, float]
    s: float
    sx: float
    aspect: float
    yaw_rad: float
    relative_scale: float
    score: float
    body_box: tuple[float, float, float, float]
    head_box: tuple[float, float, float, float]
    shoulder_left: tuple[float, float]
    shoulder_right: tuple[float, float]
    hip: tuple[float, float]

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe state."""
        out: dict[str, Any] = {}
        for k, v in self.__dict__.items():
            out[k] = [float(x) if k != "size" else int(x) for x in v] if isinstance(v, tuple) else float(v)
        return out


# ------------------------------------------------------------------------------------------------ template


def template_layout(template: PersonTemplate, sx: float, sy: float) -> TemplateLayout:
    """Window size and rectangles of ``template`` drawn at ``sx`` [px/m] horizontally and ``sy`` vertically.

    The window is ``ceil(margin_x + max(body, head width) + margin_x)`` wide and ``ceil(margin + head + torso +
    margin_below)`` high (margins at ``sy``); body and head are centred horizontally."""
    if not (math.isfinite(sx) and math.isfinite(sy) and sx > 0 and sy > 0):
        raise ValueError(f"template_layout: scales must be positive, got sx={sx}, sy={sy}")
    t = template
    body_w, body_h = t.shoulder_width * sx, t.torso_height * sy
    head_w, head_h = t.head_width * (sx if t.head_turns else sy), t.head_height * sy
    m, mb = t.margin * sy, t.margin_below * sy
    w = max(1, math.ceil(2.0 * m + max(body_w, head_w) - 1e-9))
    h = max(1, math.ceil(m + head_h + body_h + mb - 1e-9))
    cx = 0.5 * w
    head = (cx - 0.5 * head_w, m, cx + 0.5 * head_w, m + head_h)
    body = (cx - 0.5 * body_w, m + head_h, cx + 0.5 * body_w, m + head_h + body_h)
    return TemplateLayout((h, w), body, head, float(sx), float(sy))


def _coverage(n: int, lo: float, hi: float) -> np.ndarray:
    """Fraction of each of ``n`` unit cells ``[j, j + 1)`` inside ``[lo, hi)``."""
    j = np.arange(n, dtype=np.float64)
    return np.clip(np.minimum(hi, j + 1.0) - np.maximum(lo, j), 0.0, 1.0)


def _silhouette(layout: TemplateLayout) -> np.ndarray:
    h, w = layout.shape
    out = np.zeros((h, w), np.float64)
    for x0, y0, x1, y1 in (layout.body, layout.head):
        out += np.outer(_coverage(h, y0, y1), _coverage(w, x0, x1))
    return np.clip(out, 0.0, 1.0)


def render_template(template: PersonTemplate, sx: float, sy: float) -> np.ndarray:
    """The template ``(h, w)`` float32 at ``sx`` [px/m] horizontally and ``sy`` vertically (window of
    :func:`template_layout`): +1 inside the body and head rectangles, ``-a`` in the background band around them
    (``a`` = silhouette area / band area, so the sum is 0), edge pixels by their fractional coverage."""
    c = _silhouette(template_layout(template, sx, sy))
    inside = float(c.sum())
    outside = float(c.size) - inside
    a = inside / outside if outside > 0 else 0.0
    return (c * (1.0 + a) - a).astype(np.float32)


# ------------------------------------------------------------------------------------------------ search


def default_scales(shape: tuple[int, int], template: PersonTemplate | None = None, min_height_px: float = 48.0,
                   step: float = SCALE_STEP) -> np.ndarray:
    """Geometric grid of scales [px/m] for an image of ``shape`` ``(H, W)``: from the one that makes the template
    window ``min_height_px`` high to the largest whose frontal (``r = 1``) window fits the image."""
    t = template or PersonTemplate()
    height_m = t.margin + t.height + t.margin_below
    width_m = 2.0 * t.margin + max(t.shoulder_width, t.head_width)
    s_max = min(shape[0] / height_m, shape[1] / width_m)
    s_min = min_height_px / height_m
    if s_max <= s_min:
        return np.array([s_max])
    n = int(math.floor(math.log(s_max / s_min) / math.log(step))) + 1
    return s_min * step ** np.arange(n)


def _as_foreground(foreground: np.ndarray) -> np.ndarray:
    f = np.asarray(foreground)
    if f.ndim != 2 or min(f.shape) < 1:
        raise ValueError(f"match_person: expected an (H, W) foreground map, got shape {f.shape}")
    if f.dtype == bool:
        return f.astype(np.float32)
    f = f.astype(np.float32)
    if not np.all(np.isfinite(f)):
        raise ValueError("match_person: the foreground map has non-finite values")
    return _quantise(np.clip(f, 0.0, 1.0))


def _quantise(f: np.ndarray) -> np.ndarray:
    """``f`` rounded to multiples of 1/255: windows of (nearly) constant value become exactly constant, whose
    correlation OpenCV sets to 0, instead of a ratio of two round-off errors."""
    return (np.round(f * 255.0) / 255.0).astype(np.float32)


def _correlate(img: np.ndarray, ii: np.ndarray, x0: int, y0: int, x1: int, y1: int, layout: TemplateLayout,
               tmpl: np.ndarray) -> np.ndarray:
    """``TM_CCOEFF_NORMED`` of ``tmpl`` over ``img[y0:y1, x0:x1]``, -1 where the window holds less foreground mass
    than :data:`MIN_FILL` of the silhouette's area (``ii``: integral image of ``img``, ``(H + 1, W + 1)``)."""
    res = cv2.matchTemplate(img[y0:y1, x0:x1], tmpl, cv2.TM_CCOEFF_NORMED)
    h, w = layout.shape
    mass = ii[y0 + h:y1 + 1, x0 + w:x1 + 1] - ii[y0:y1 - h + 1, x0 + w:x1 + 1] - ii[y0 + h:y1 + 1, x0:x1 - w + 1] \
        + ii[y0:y1 - h + 1, x0:x1 - w + 1]
    bx0, by0, bx1, by1 = layout.body
    hx0, hy0, hx1, hy1 = layout.head
    area = (bx1 - bx0) * (by1 - by0) + (hx1 - hx0) * (hy1 - hy0)
    res[mass < MIN_FILL * area] = -1.0
    return res


def _parabola(ym: float, y0: float, yp: float) -> float:
    """Offset in ``[-0.5, 0.5]`` steps of the vertex of the parabola through (-1, ym), (0, y0), (1, yp)."""
    den = ym - 2.0 * y0 + yp
    if not (math.isfinite(den) and den < 0):
        return 0.0
    return float(np.clip(0.5 * (ym - yp) / den, -0.5, 0.5))


def _vertex(z: np.ndarray) -> tuple[float, float]:
    """Offsets (rows, columns) in ``[-1, 1]`` steps of the maximum of a quadratic fitted to a 3 x 3 grid of scores
    ``z`` centred on its best cell: the 2-D fit follows a ridge oblique to the axes (a template a little too tall
    and too narrow scores like one a little too short and too wide); separable parabolas where the fit is not a
    maximum or a neighbour is missing (outside the search range: ``-inf``)."""
    if np.all(np.isfinite(z)):
        a, b = np.meshgrid([-1.0, 0.0, 1.0], [-1.0, 0.0, 1.0], indexing="ij")
        basis = np.column_stack([np.ones(9), a.ravel(), b.ravel(), a.ravel() ** 2, a.ravel() * b.ravel(),
                                 b.ravel() ** 2])
        c = np.linalg.lstsq(basis, z.ravel(), rcond=None)[0]
        hess = np.array([[2.0 * c[3], c[4]], [c[4], 2.0 * c[5]]])
        if np.all(np.linalg.eigvalsh(hess) < 0):
            x = np.linalg.solve(hess, -c[1:3])
            if np.all(np.abs(x) <= 1.0):
                return float(x[0]), float(x[1])
    return _parabola(z[0, 1], z[1, 1], z[2, 1]), _parabola(z[1, 0], z[1, 1], z[1, 2])


class _Fine:
    """Full-resolution scores around a predicted body centre, cached per (log-scale index, ratio index)."""

    def __init__(self, fg: np.ndarray, template: PersonTemplate, s0: float, r0: float, ds: float, dr: float,
                 r_lo: float, r_hi: float, centre: tuple[float, float], radius: int) -> None:
        self.fg, self.t = fg, template
        self.ii = cv2.integral(fg, sdepth=cv2.CV_64F)
        self.s0, self.r0, self.ds, self.dr, self.r_lo, self.r_hi = s0, r0, ds, dr, r_lo, r_hi
        self.centre, self.radius = centre, radius
        self.cache: dict[tuple[int, int], tuple[float, tuple[float, float]] | None] = {}

    def scales(self, i: float, j: float) -> tuple[float, float] | None:
        s = self.s0 * math.exp(i * self.ds)
        r = self.r0 + j * self.dr
        if r < self.r_lo - 1e-9 or r > self.r_hi + 1e-9:
            return None
        return s, r

    def match(self, s: float, r: float, subpixel: bool = False) -> tuple[float, tuple[float, float]] | None:
        """Best score and the image position (u, v) of the window's top-left pixel for scales (s, r)."""
        layout = template_layout(self.t, r * s, s)
        h, w = layout.shape
        H, W = self.fg.shape
        if h > H or w > W:
            return None
        bx, by = layout.body_centre
        # the window's top-left pixel index when the body centre is at the predicted image centre
        x = int(round(self.centre[0] + 0.5 - bx))
        y = int(round(self.centre[1] + 0.5 - by))
        x0, y0 = max(0, x - self.radius), max(0, y - self.radius)
        x1, y1 = min(W, x + self.radius + w), min(H, y + self.radius + h)
        if x1 - x0 < w or y1 - y0 < h:  # the prediction is off the image: clamp the window inside it
            x0, x1 = max(0, min(x0, W - w)), min(W, max(x1, w))
            y0, y1 = max(0, min(y0, H - h)), min(H, max(y1, h))
        res = _correlate(self.fg, self.ii, x0, y0, x1, y1, layout, render_template(self.t, r * s, s))
        _, best, _, (lx, ly) = cv2.minMaxLoc(res)
        du = dv = 0.0
        if subpixel:
            if 0 < lx < res.shape[1] - 1:
                du = _parabola(float(res[ly, lx - 1]), float(best), float(res[ly, lx + 1]))
            if 0 < ly < res.shape[0] - 1:
                dv = _parabola(float(res[ly - 1, lx]), float(best), float(res[ly + 1, lx]))
        return float(best), (x0 + lx + du, y0 + ly + dv)

    def score(self, i: int, j: int) -> float:
        key = (i, j)
        if key not in self.cache:
            sr = self.scales(i, j)
            self.cache[key] = None if sr is None else self.match(*sr)
        hit = self.cache[key]
        return -math.inf if hit is None else hit[0]


def match_person(foreground: np.ndarray, template: PersonTemplate | None = None, scales: Any = None,
                 aspect_ratios: Any = DEFAULT_ASPECT_RATIOS, *, min_score: float = 0.8, min_area: float = 50.0,
                 coarse_factor: int = 2) -> PersonMatch | None:
    """Locate the person in ``foreground`` ``(H, W)`` (float in [0, 1] or bool) with ``template``.

    ``scales``: coarse vertical scales ``s`` [px/m] (default :func:`default_scales` of the image); ``aspect_ratios``:
    coarse horizontal squeezes ``r = sx / s`` (> 0; ``r`` up to 1 spans yaw 90 to 0 degrees), default
    :data:`DEFAULT_ASPECT_RATIOS`. The grid is searched at ``1 / coarse_factor`` resolution (1: full resolution),
    then refined at full resolution between the neighbouring grid values (module docstring, step 3); the refined
    ``r`` may leave ``[min(aspect_ratios), max(aspect_ratios)]`` by one grid step (not below half the smallest), so
    that a person at the end of the grid is not fitted against the range's edge. Returns None when the map holds
    less than ``min_area`` [px] of foreground, when no template fits in the image, or when the best correlation
    is below ``min_score``. Raises ValueError for a map that is not ``(H, W)`` or not finite, or for empty,
    non-positive or non-finite grids."""
    t = template or PersonTemplate()
    fg = _as_foreground(foreground)
    if float(fg.sum(dtype=np.float64)) < min_area or float(fg.max()) - float(fg.min()) <= 0:
        return None
    s_grid = np.unique(np.asarray(default_scales(fg.shape, t) if scales is None else scales, np.float64))
    r_grid = np.unique(np.asarray(aspect_ratios, np.float64))[::-1]
    if s_grid.size == 0 or r_grid.size == 0 or not (np.all(s_grid > 0) and np.all(r_grid > 0)):
        raise ValueError("match_person: scales and aspect_ratios must be non-empty and positive")
    if not (np.all(np.isfinite(s_grid)) and np.all(np.isfinite(r_grid))):
        raise ValueError("match_person: scales and aspect_ratios must be finite")
    f = max(1, int(coarse_factor))
    H, W = fg.shape
    if f > 1 and min(H, W) // f >= MIN_TEMPLATE_PX:
        coarse = _quantise(cv2.resize(fg, (W // f, H // f), interpolation=cv2.INTER_AREA))
        kx, ky = W / (W // f), H / (H // f)  # full-resolution pixels per coarse pixel
    else:
        coarse, kx, ky, f = fg, 1.0, 1.0, 1

    # --- coarse: the whole grid
    coarse_ii = cv2.integral(coarse, sdepth=cv2.CV_64F)
    best: tuple[float, float, float, tuple[float, float]] | None = None  # score, s, r, body centre (u, v) full res
    for s in s_grid:
        for r in r_grid:
            layout = template_layout(t, r * s / kx, s / ky)
            h, w = layout.shape
            if h > coarse.shape[0] or w > coarse.shape[1] or min(h, w) < MIN_TEMPLATE_PX:
                continue
            res = _correlate(coarse, coarse_ii, 0, 0, coarse.shape[1], coarse.shape[0], layout,
                             render_template(t, r * s / kx, s / ky))
            _, val, _, (lx, ly) = cv2.minMaxLoc(res)
            if best is None or val > best[0]:
                bx, by = layout.body_centre
                best = (float(val), float(s), float(r), ((lx + bx) * kx - 0.5, (ly + by) * ky - 0.5))
    if best is None or best[0] < min_score - 0.25:  # refining gains a few hundredths, not a quarter
        return None

    # --- fine: hill climb on a grid _REFINE times finer, at full resolution around the coarse match
    ds = (float(np.median(np.diff(np.log(s_grid)))) if s_grid.size > 1 else math.log(SCALE_STEP)) / _REFINE
    dr = (float(np.median(-np.diff(r_grid))) if r_grid.size > 1 else 0.1) / _REFINE
    r_lo, r_hi = max(float(r_grid[-1]) - _REFINE * dr, 0.5 * float(r_grid[-1])), float(r_grid[0]) + _REFINE * dr
    fine = _Fine(fg, t, best[1], best[2], ds, dr, r_lo, r_hi, best[3], radius=3 * f + 4)
    i = j = 0
    for _ in range(4 * _REFINE):
        here = fine.score(i, j)
        moves = [(i + a, j + b) for a in (-1, 0, 1) for b in (-1, 0, 1) if (a, b) != (0, 0)]
        scores = [fine.score(*m) for m in moves]
        k = int(np.argmax(scores))
        if scores[k] <= here:
            break
        i, j = moves[k]
    s_here, r_here = fine.scales(i, j)  # type: ignore[misc]
    here = fine.score(i, j)
    if not math.isfinite(here):
        return None
    di, dj = _vertex(np.array([[fine.score(i + a, j + b) for b in (-1, 0, 1)] for a in (-1, 0, 1)]))
    s_ref, r_ref = fine.s0 * math.exp((i + di) * ds), float(np.clip(r_here + dj * dr, fine.r_lo, fine.r_hi))
    hit = fine.match(s_ref, r_ref, subpixel=True)
    if hit is None or hit[0] < here:
        s_ref, r_ref = s_here, r_here
        hit = fine.match(s_ref, r_ref, subpixel=True)
    if hit is None or hit[0] < min_score:
        return None
    return _result(t, s_ref, r_ref, hit[0], hit[1])


def _result(t: PersonTemplate, s: float, r: float, score: float, top_left: tuple[float, float]) -> PersonMatch:
    layout = template_layout(t, r * s, s)
    ou, ov = top_left[0] - 0.5, top_left[1] - 0.5  # image position of window coordinate (0, 0)
    bx0, by0, bx1, by1 = layout.body
    hx0, hy0, hx1, hy1 = layout.head
    body = (ou + bx0, ov + by0, ou + bx1, ov + by1)
    head = (ou + hx0, ov + hy0, ou + hx1, ov + hy1)
    return PersonMatch(
        top_left=(float(top_left[0]), float(top_left[1])),
        size=(layout.shape[1], layout.shape[0]),
        centre=(0.5 * (body[0] + body[2]), 0.5 * (body[1] + body[3])),
        s=float(s),
        sx=float(r * s),
        aspect=float(r),
        yaw_rad=float(math.acos(min(1.0, max(0.0, r)))),
        relative_scale=float(s / t.nominal_scale),
        score=float(score),
        body_box=body,
        head_box=head,
        shoulder_left=(body[0], body[1]),
        shoulder_right=(body[2], body[1]),
        hip=(0.5 * (body[0] + body[2]), body[3]),
    )


__all__ = [
    "DEFAULT_ASPECT_RATIOS",
    "MIN_TEMPLATE_PX",
    "SCALE_STEP",
    "PersonMatch",
    "PersonTemplate",
    "TemplateLayout",
    "default_scales",
    "match_person",
    "render_template",
    "template_layout",
]
