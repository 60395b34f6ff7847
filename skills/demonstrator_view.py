"""Seeing the demonstrator: the image points the view-point transformation needs (Lopes 2006, section 4.3.1).

"In order to model the arm position of the demonstrator, we have three steps of segmentation for the background,
person and hand." This module chains them on one eye image and returns the demonstrator's right shoulder, left
shoulder, hip, right elbow and right hand in pixels, with the orthographic scale ``s``, or says why it cannot:

1. **Background** (:mod:`skills.background`): the probability that each pixel is background; its complement is the
   foreground map.
2. **Person** (:mod:`skills.person`): the body-and-head template matched on the foreground map gives the position,
   ``s`` [px/m], the magnitude of the turn, the shoulders (the body rectangle's top corners) and the hip (its
   bottom centre). The demonstrator faces the robot, so its *right* shoulder is on the image *left*.
3. **Elbow**: the thesis does not say how it found the elbow; our demonstrator wears a cyan marker round each elbow
   (:class:`sim.scene_config.DemonstratorBody`, ``elbow_marker``), segmented with the eyes' own cyan range
   (:data:`skills.blobs.CYAN`). The right elbow is the marker blob nearest the right shoulder among those within
   ``reach`` upper-arm lengths of it (``s * upper_arm``): the left elbow is a shoulder width further.
4. **Hand** (:mod:`skills.skin_net`): the skin network's mask, the majority filter, then the largest skin blob
   within ``reach`` forearm lengths of the right elbow, the head's box excluded (the face is skin too, and the
   largest blob of the whole image is often the face or the other hand; near the elbow it is this arm's hand).
   A :class:`skills.skin_net.HandTracker` (a Kalman filter) smooths the position over time and bridges a few
   frames without a hand.

No guessing: :func:`observe` returns a :class:`Missing` reason (no person, no elbow, no hand) instead of points.

Image frame: ``u`` right, ``v`` down, pixels. Shapes: RGB ``(H, W, 3)`` uint8, foreground ``(H, W)`` float in
[0, 1]. Pure: numpy and OpenCV.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from skills.blobs import CYAN, color_mask
from skills.person import PersonMatch, PersonTemplate, match_person
from skills.skin_net import HandTracker, SkinNet, majority_filter


class Missing(enum.Enum):
    """Why a frame gives no demonstrator points."""

    NO_PERSON = "no person matched on the foreground"
    NO_ELBOW = "no elbow marker near the right shoulder"
    NO_HAND = "no skin blob near the right elbow"


@dataclass(frozen=True)
class ViewConfig:
    """Link lengths the search radii scale with [m] (the demonstrator's, as the robot expects a person's: the
    template's proportions), the reach factor, the smallest blobs [px] and the skin threshold."""

    upper_arm: float = 0.31
    forearm: float = 0.28
    reach: float = 1.4
    """A blob counts when it is within ``reach`` link lengths (times ``s``) of the joint before it: 1.4 allows for
    the template's shoulder corner lying off the joint and for a hand's centroid beyond the wrist."""
    wrist_band: float = 0.02
    """The wrist is the mean of the hand's pixels within this [m] (times ``s``) of its pixel nearest the elbow."""
    min_marker_area: int = 4
    min_hand_area: int = 6
    skin_threshold: float = 0.5
    majority_size: int = 3
    template: PersonTemplate = field(default_factory=lambda: PersonTemplate(
        shoulder_width=0.51, torso_height=0.70, head_width=0.22, head_height=0.30, margin_below=0.0))
    """The seated demonstrator's silhouette (sim.scene_config.DemonstratorBody): the shirt's width over the
    shoulder spheres, shoulder top to seat, the head with its neck. No band below the hip: the legs are
    foreground there."""
    scale_range: tuple[float, float] = (70.0, 200.0)
    """The scales searched [px/m]: a demonstrator 1.0-3.0 m from a 320 x 240 eye (f = 208 px). Smaller templates
    match a pair of legs as well as a person (measured on the gestures scene: 0.80 against 0.77)."""
    aspect_ratios: tuple[float, ...] = (1.2, 1.1, 1.0, 0.9, 0.8, 0.7, 0.6)
    """Width over height scalings: turns up to 53 deg; narrower ones fit a single leg."""
    min_score: float = 0.7
    """The waving arm crosses the template's background band, which costs about 0.05 of correlation."""
    shoulder_inset: tuple[float, float] = (0.055, 0.055)
    """From the body rectangle's top corners to the shoulder joints [m]: the shoulder spheres (radius 0.055)
    stand above and beside the joints (0.40 m apart in a 0.51 m silhouette)."""


@dataclass(frozen=True)
class DemonstratorPoints:
    """The demonstrator in one image: pixels ``(u, v)``; ``s`` [px/m] and ``yaw_rad`` (magnitude) from the
    template; ``hand_predicted``: the hand's position is the tracker's prediction (no blob this frame)."""

    shoulder_right: tuple[float, float]
    shoulder_left: tuple[float, float]
    hip: tuple[float, float]
    elbow: tuple[float, float]
    hand: tuple[float, float]
    wrist: tuple[float, float] | None
    """None when the hand's position is the tracker's prediction (no blob, so no wrist)."""
    s: float
    yaw_rad: float
    score: float
    hand_predicted: bool = False

    def arm(self, to_wrist: bool = False) -> np.ndarray:
        """``(3, 2)``: right shoulder, elbow, hand (or wrist), the chain :func:`skills.vpt.vpt_3d` reconstructs.
        Raises ValueError for the wrist of a predicted hand."""
        end = self.wrist if to_wrist else self.hand
        if end is None:
            raise ValueError("no wrist: the hand's position is a prediction")
        return np.array([self.shoulder_right, self.elbow, end], np.float64)


def _blobs(mask: np.ndarray, min_area: int) -> tuple[list[tuple[float, float, int, int]], np.ndarray]:
    """``(u, v, area, label)`` of the 8-connected components of at least ``min_area`` pixels, and the labels."""
    n, labels, stats, cen = cv2.connectedComponentsWithStats((mask > 0).astype(np.uint8), connectivity=8)
    return [(float(cen[i, 0]), float(cen[i, 1]), int(stats[i, cv2.CC_STAT_AREA]), i)
            for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] >= min_area], labels


def find_elbow(rgb: np.ndarray, person: PersonMatch, config: ViewConfig = ViewConfig()) -> tuple[float, float] | None:
    """The right elbow's marker: of the cyan blobs within ``reach * s * upper_arm`` of the right shoulder, the one
    nearest it; its centre is that of the smallest circle enclosing the blob (``cv2.minEnclosingCircle``), not its
    centroid: the sleeves hide the sphere's middle, and the visible part is its outline, lopsided when the arm bends
    (measured on the wave: the centroid lies 3.6 px, 3.5 cm, off the joint)."""
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb[..., :3]), cv2.COLOR_RGB2HSV)
    rs = np.array(person.shoulder_left)  # the image-left corner: the demonstrator's right shoulder
    radius = config.reach * person.s * config.upper_arm
    blobs, labels = _blobs(color_mask(hsv, CYAN), config.min_marker_area)
    best = None
    for u, v, _, label in blobs:
        d = math.hypot(u - rs[0], v - rs[1])
        if d <= radius and (best is None or d < best[0]):
            best = (d, label)
    if best is None:
        return None
    vs, us = np.nonzero(labels == best[1])
    (cu, cv), _ = cv2.minEnclosingCircle(np.column_stack([us, vs]).astype(np.float32))
    return float(cu), float(cv)


def find_hand_near(skin: np.ndarray, person: PersonMatch, elbow: tuple[float, float],
                   config: ViewConfig = ViewConfig()) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """The largest skin blob (``skin`` a bool mask, majority-filtered) whose nearest pixel is within
    ``reach * s * forearm`` of the elbow (the skin begins at the wrist, a forearm from the elbow; the centroid of a
    raised open hand lies a hand's length further), outside the head's box: its centroid, and the wrist, the mean of
    its pixels within ``wrist_band`` [m] of that nearest pixel (the sleeve ends at the wrist)."""
    mask = np.asarray(skin, bool).copy()
    u0, v0, u1, v1 = person.head_box
    mask[max(int(v0), 0):max(int(math.ceil(v1)) + 1, 0), max(int(u0), 0):max(int(math.ceil(u1)) + 1, 0)] = False
    radius = config.reach * person.s * config.forearm
    blobs, labels = _blobs(mask, config.min_hand_area)
    best = None
    for u, v, area, label in blobs:
        vs, us = np.nonzero(labels == label)
        d = np.hypot(us - elbow[0], vs - elbow[1])
        if d.min() <= radius and (best is None or area > best[0]):
            best = (area, (u, v), us, vs, d)
    if best is None:
        return None
    _, centroid, us, vs, d = best
    near = d <= d.min() + config.wrist_band * person.s
    return centroid, (float(us[near].mean()), float(vs[near].mean()))


def observe(rgb: np.ndarray, foreground: np.ndarray, net: SkinNet, tracker: HandTracker | None = None,
            config: ViewConfig = ViewConfig()) -> DemonstratorPoints | Missing:
    """The demonstrator's points in one eye image (steps 2-4 of the module docstring), or why not.

    ``foreground``: ``(H, W)`` probability of not being background (``1 - background_probability``). With a
    ``tracker`` the hand's position is its Kalman estimate, and a frame without a hand blob gives the prediction
    while the tracker is not lost."""
    lo, hi = config.scale_range
    person = match_person(foreground, config.template, scales=np.geomspace(lo, hi, 12),
                          aspect_ratios=config.aspect_ratios, min_score=config.min_score)
    if person is None:
        return Missing.NO_PERSON
    dx, dy = config.shoulder_inset[0] * person.sx, config.shoulder_inset[1] * person.s
    right = (person.shoulder_left[0] + dx, person.shoulder_left[1] + dy)  # image left: the right shoulder
    left = (person.shoulder_right[0] - dx, person.shoulder_right[1] + dy)
    elbow = find_elbow(rgb, person, config)
    if elbow is None:
        return Missing.NO_ELBOW
    skin = majority_filter(net.probability(rgb) >= config.skin_threshold, config.majority_size)
    found = find_hand_near(skin, person, elbow, config)
    hand, wrist = (None, None) if found is None else found
    predicted = False
    if tracker is not None:
        est = tracker.step(None if hand is None else np.asarray(hand, np.float64))
        if est is None:
            return Missing.NO_HAND
        predicted = hand is None
        hand = (float(est[0]), float(est[1]))
    if hand is None:
        return Missing.NO_HAND
    return DemonstratorPoints(wrist=wrist, shoulder_right=right, shoulder_left=left,
                              hip=person.hip, elbow=elbow, hand=hand, s=person.s, yaw_rad=person.yaw_rad,
                              score=person.score, hand_predicted=predicted)
