"""Seeing a block-moving task (thesis section 4.2, "Program-level imitation", step 1 of its algorithm: "Detect and
localize objects around the demonstrator"; the experiment of section 4.3.3). Pure numpy and OpenCV.

Per frame of the robot's held gaze over the table:

* **The objects**: each known object is a colour blob (:mod:`skills.blobs`, the eyes' own blob features) seen by
  both eyes, triangulated by the innate head model (:func:`skills.arm_features.triangulate`, with the head's
  own joint angles) into the robot's head-base frame (x forward, y to the robot's left, z up) [m]. A blob at the
  image border, smaller than ``min_area``, seen by one eye only or partly hidden (smaller than most of its
  unoccluded area, :func:`full_areas`) is not seen (the tracker bridges it, section
  4.2: "our hand will occlude objects very frequently"). A blob of a colour that is not a known object is reported
  as unknown (:func:`unknown_colours`): it takes no part in the task.
* **The hand**: skin (:mod:`skills.skin`, chapter 3's colour clustering) in each eye, the connected component that
  is the demonstrator's working hand: the one nearest its position in the last frame, or, at the start, the one
  nearest the objects (the hand that will act on them; the other may lie idle on the table). Its centroids in the
  two eyes, triangulated like the objects. ``None`` when either eye has no such component.

* **The elbow** (for choosing the metric, :mod:`skills.imitation_choice`): the demonstrator's elbow marker
  nearest the working hand, the pair of the two eyes whose rays meet (:func:`marker_point`), triangulated.

The positions feed :mod:`skills.task_program`'s trackers (metres, its defaults).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from skills import blobs, skin
from skills.arm_features import closest_point, eye_rays, triangulate

__all__ = ["HeadGeometry", "TaskViewConfig", "HandTrack", "head_angles", "full_areas", "object_positions",
           "unknown_colours", "hand_component_uv", "hand_position", "mean_uv", "markers_near", "marker_point"]

HEAD_JOINTS = ("head_pan", "head_tilt", "eye_left_verge", "eye_right_verge")


class BlobLike(Protocol):
    name: str
    u: float
    v: float
    area: float
    at_border: bool


@dataclass(frozen=True)
class HeadGeometry:
    """The innate head model (:mod:`skills.arm_features`): eye ``baseline`` [m], tilt axis ``eye_offset`` in front
    of the pan axis [m]."""

    baseline: float = 0.07
    eye_offset: float = 0.15


@dataclass(frozen=True)
class TaskViewConfig:
    """``objects``: blob colour -> object name (the task's objects); ``ignore``: colours that are the robot's own
    markers (never objects, never unknown); ``min_area`` [px] of an object's blob in each eye; ``hand_min_area``
    [px] of a skin component; ``visible_fraction``: of an object's full area, in each eye and between the eyes,
    for it to count as seen (:func:`object_positions`); ``hand_max_jump`` [px] farthest the hand's centroid moves
    between frames; ``hand_reacquire_frames`` frames lost before it is taken anew (1: at once)."""

    objects: Mapping[str, str] = field(default_factory=lambda: {"red": "block_red", "yellow": "block_yellow",
                                                                 "blue": "block_blue"})
    ignore: tuple[str, ...] = ("green", "cyan")
    min_area: float = 15.0
    visible_fraction: float = 0.7
    hand_min_area: int = 40
    hand_max_jump: float = 60.0
    hand_reacquire_frames: int = 1
    head: HeadGeometry = HeadGeometry()


def head_angles(q: Mapping[str, float]) -> tuple[float, float, float, float] | None:
    """``(pan, tilt, vergence_left, vergence_right)`` [rad] from the joint state, None if one is missing."""
    if any(j not in q or not math.isfinite(q[j]) for j in HEAD_JOINTS):
        return None
    return tuple(float(q[j]) for j in HEAD_JOINTS)  # type: ignore[return-value]


def _stereo(angles: tuple[float, float, float, float], uv_l: Sequence[float], uv_r: Sequence[float],
            camera: tuple[float, float, float, float], head: HeadGeometry) -> tuple[float, float, float] | None:
    fx, fy, cx, cy = camera
    p = triangulate(*angles, np.asarray(uv_l, float), np.asarray(uv_r, float), fx, fy, cx, cy, head.baseline,
                    eye_offset=head.eye_offset)
    if not np.all(np.isfinite(p)):
        return None
    return float(p[0]), float(p[1]), float(p[2])


def _best(blobs: Sequence[BlobLike], colour: str, min_area: float) -> BlobLike | None:
    cands = [b for b in blobs if b.name == colour and not b.at_border and b.area >= min_area]
    return max(cands, key=lambda b: b.area) if cands else None


def _distance_scale(bl: BlobLike, br: BlobLike, angles: tuple[float, float, float, float],
                    camera: tuple[float, float, float, float], head: HeadGeometry) -> float | None:
    """``d^2`` [m^2], ``d`` the object's distance from the head base (triangulated from both blobs), so that
    ``area * d^2`` is its size at 1 m whatever its distance; None where the rays do not meet."""
    p = _stereo(angles, (bl.u, bl.v), (br.u, br.v), camera, head)
    return None if p is None else float(np.dot(p, p))


def full_areas(full: Mapping[str, tuple[float, float]], left: Sequence[BlobLike], right: Sequence[BlobLike],
               config: TaskViewConfig = TaskViewConfig(), angles: tuple[float, float, float, float] | None = None,
               camera: tuple[float, float, float, float] | None = None,
               only: Collection[str] | None = None) -> dict[str, tuple[float, float]]:
    """The largest blob area each known object has had in each eye, ``(left, right)``, updated with this frame's
    blobs: what the object looks like unoccluded. With the head's ``angles`` and the ``camera``, areas at 1 m
    (``area * d^2`` [px m^2], :func:`_distance_scale`): a block lifted toward the eyes looks larger (a quarter
    larger, 12 cm up at 0.7 m), and its raw area would have put it at rest again under ``visible_fraction``,
    never seen, its release never found. Without: raw areas [px]. ``only``: the objects to update (the others
    kept), e.g. those at rest: a lifted block shows its sides too, a third larger even at 1 m."""
    out = dict(full)
    for colour, name in config.objects.items():
        if only is not None and name not in only:
            continue
        bl, br = _best(left, colour, config.min_area), _best(right, colour, config.min_area)
        scale = 1.0
        if angles is not None and camera is not None:
            if bl is None or br is None or min(bl.area, br.area) < config.visible_fraction * max(bl.area, br.area):
                # in one eye only it has no distance; where the eyes see different parts of it, a wrong one
                continue
            d2 = _distance_scale(bl, br, angles, camera, config.head)
            if d2 is None:
                continue
            scale = d2
        a_l, a_r = out.get(name, (0.0, 0.0))
        out[name] = (max(a_l, scale * bl.area if bl is not None else 0.0),
                     max(a_r, scale * br.area if br is not None else 0.0))
    return out


def object_positions(left: Sequence[BlobLike], right: Sequence[BlobLike], angles: tuple[float, float, float, float],
                     camera: tuple[float, float, float, float], config: TaskViewConfig = TaskViewConfig(),
                     full: Mapping[str, tuple[float, float]] | None = None, scaled: bool = False,
                     ) -> dict[str, tuple[float, float, float] | None]:
    """Every known object's head-base position [m] (None: not seen by both eyes), by name.

    With ``full`` (:func:`full_areas`, made with the same ``scaled``), a partly hidden object is not seen either:
    its blob in an eye smaller than ``visible_fraction`` of its full area there, or the two eyes' areas differing
    by more than that ratio. The hand hides a block from one eye before the other; the two centroids are then of
    different parts of it and their disparity is wrong by centimetres in depth (measured: 2-11 cm while the hand
    hovers over a block). ``scaled``: the areas compared at 1 m (``full_areas`` given the angles and camera)."""
    out: dict[str, tuple[float, float, float] | None] = {}
    k = config.visible_fraction
    for colour, name in config.objects.items():
        bl, br = _best(left, colour, config.min_area), _best(right, colour, config.min_area)
        if bl is None or br is None:
            out[name] = None
            continue
        p = _stereo(angles, (bl.u, bl.v), (br.u, br.v), camera, config.head)
        if full is not None and name in full:
            f_l, f_r = full[name]
            scale = float(np.dot(p, p)) if scaled and p is not None else 1.0
            a_l, a_r = scale * bl.area, scale * br.area
            if a_l < k * f_l or a_r < k * f_r or min(a_l, a_r) < k * max(a_l, a_r):
                out[name] = None
                continue
        out[name] = p
    return out


def unknown_colours(left: Sequence[BlobLike], right: Sequence[BlobLike],
                    config: TaskViewConfig = TaskViewConfig()) -> list[str]:
    """Colours of blobs seen by both eyes (``min_area`` or more) that are neither a known object nor the robot's."""
    def seen(blobs: Sequence[BlobLike]) -> set[str]:
        return {b.name for b in blobs if b.area >= config.min_area}

    known = set(config.objects) | set(config.ignore)
    return sorted((seen(left) & seen(right)) - known)


@dataclass(frozen=True)
class HandTrack:
    """The hand's centroid in each eye at the last frame it was found [px] (None: not yet), and the frames since
    (``lost_left``, ``lost_right``)."""

    left: tuple[float, float] | None = None
    right: tuple[float, float] | None = None
    lost_left: int = 0
    lost_right: int = 0


def hand_component_uv(rgb: np.ndarray, model: skin.SkinModel, near_uv: tuple[float, float] | None,
                      min_area: int = 40, max_jump: float | None = None) -> tuple[float, float] | None:
    """The centroid ``(u, v)`` [px] of the skin component nearest ``near_uv`` (its nearest pixel; None: the
    largest), or None when no component of ``min_area`` pixels is within ``max_jump`` of it."""
    mask = skin.skin_mask(rgb, model)
    hand = skin.select_hand(mask, near_uv, min_area, max_jump if near_uv is not None else None)
    if hand is None:
        return None
    vs, us = np.nonzero(hand)
    return float(us.mean()), float(vs.mean())


def hand_position(rgb_left: np.ndarray, rgb_right: np.ndarray, model: skin.SkinModel, track: HandTrack,
                  angles: tuple[float, float, float, float], camera: tuple[float, float, float, float],
                  objects_uv: tuple[tuple[float, float] | None, tuple[float, float] | None] = (None, None),
                  config: TaskViewConfig = TaskViewConfig(),
                  ) -> tuple[tuple[float, float, float] | None, HandTrack]:
    """The working hand's head-base position [m] (None: not found in both eyes) and the updated track.

    The component nearest the track's last centroid per eye (within ``hand_max_jump``), else, with no track in that
    eye or the track lost for ``hand_reacquire_frames``, the one nearest ``objects_uv`` (the objects' mean centroid
    in that eye; None: the largest). A hand lost for fewer frames (out of view, hidden) keeps its track rather than
    jump to the other hand lying idle."""
    uvs, lost = [], []
    for rgb, last, n_lost, start in ((rgb_left, track.left, track.lost_left, objects_uv[0]),
                                     (rgb_right, track.right, track.lost_right, objects_uv[1])):
        uv = None
        if last is not None:
            uv = hand_component_uv(rgb, model, last, config.hand_min_area, config.hand_max_jump)
        if uv is None and (last is None or n_lost + 1 >= config.hand_reacquire_frames):
            uv = hand_component_uv(rgb, model, start, config.hand_min_area, None)
        uvs.append(uv)
        lost.append(0 if uv is not None else n_lost + 1)
    new = HandTrack(left=uvs[0] or track.left, right=uvs[1] or track.right, lost_left=lost[0], lost_right=lost[1])
    if uvs[0] is None or uvs[1] is None:
        return None, new
    return _stereo(angles, uvs[0], uvs[1], camera, config.head), new


def mean_uv(blobs: Sequence[BlobLike], colours: Sequence[str]) -> tuple[float, float] | None:
    """The mean centroid [px] of the blobs of ``colours`` (None: none seen)."""
    pts = [(b.u, b.v) for b in blobs if b.name in colours]
    if not pts:
        return None
    a = np.asarray(pts, float).mean(axis=0)
    return float(a[0]), float(a[1])


def markers_near(rgb: np.ndarray, colour: blobs.ColorRange, near_uv: tuple[float, float] | None, max_px: float,
                 min_area: int = 8) -> list[tuple[float, float]]:
    """The centroids ``(u, v)`` [px] of the ``colour`` components (of ``min_area`` pixels or more, not at the
    border) within ``max_px`` of ``near_uv``, nearest first (none without ``near_uv``)."""
    if near_uv is None:
        return []
    mask = blobs.clean_mask(blobs.color_mask(blobs.rgb_to_hsv(rgb), colour))
    _, comps = skin.skin_blobs(mask, min_area)
    near = []
    for c in comps:
        d = math.hypot(c.centre_uv[0] - near_uv[0], c.centre_uv[1] - near_uv[1])
        if d <= max_px and not c.at_border:
            near.append((d, c.centre_uv))
    return [uv for _, uv in sorted(near)]


def marker_point(rgb_left: np.ndarray, rgb_right: np.ndarray, colour: blobs.ColorRange, track: HandTrack,
                 angles: tuple[float, float, float, float], camera: tuple[float, float, float, float],
                 max_px: float, max_miss_m: float = 0.02,
                 config: TaskViewConfig = TaskViewConfig()) -> tuple[float, float, float] | None:
    """The demonstrator's elbow marker next to its working hand, triangulated [m], or None.

    Both elbows wear a marker (and so does the robot's own): of the components within ``max_px`` of the hand in
    each eye, the left-right pair whose two rays pass nearest each other (at most ``max_miss_m`` apart), nearest
    the hand on ties; a pair of two different markers has rays that miss by centimetres."""
    left = markers_near(rgb_left, colour, track.left, max_px)
    right = markers_near(rgb_right, colour, track.right, max_px)
    best: tuple[float, tuple[float, float, float]] | None = None
    fx, fy, cx, cy = camera
    for ul in left:
        for ur in right:
            c_l, d_l, c_r, d_r = eye_rays(*angles, np.asarray(ul), np.asarray(ur), fx, fy, cx, cy,
                                          config.head.baseline, eye_offset=config.head.eye_offset)
            p = closest_point(c_l, d_l, c_r, d_r)[0]
            if not np.all(np.isfinite(p)):
                continue
            miss = float(np.linalg.norm(np.cross(p - c_l[0], d_l[0])) + np.linalg.norm(np.cross(p - c_r[0], d_r[0])))
            if miss <= max_miss_m and (best is None or miss < best[0] - 1e-9):
                best = (miss, (float(p[0]), float(p[1]), float(p[2])))
    return None if best is None else best[1]
