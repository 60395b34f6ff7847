"""Action-level imitation: from the demonstrator's view-point-transformed arm to the robot's arm targets (Lopes
2006, sections 4.2 and 4.3.2, Fig. 4.1).

"After choosing the metric the robot applies the correct VPT and then the previously learned sensory-motor map that
give directly the necessary motor commands." The body correspondence is solved by the choice of the map:

* **3D** (``im_3D``): the 3D VPT (:func:`skills.vpt.vpt_3d`) gives the arm in the robot's own body frame on its own
  link lengths; its elbow and wrist relative to the shoulder are exactly the inputs of the full-arm SMM
  (:class:`skills.arm_smm.SequentialSMM`, ``[elbow - shoulder, wrist - shoulder]`` in the head base's axes, which
  are the body frame's when the robot sits upright): :func:`features_3d`.
* **2D** (``im_2D``): the 2D VPT (:func:`skills.vpt.vpt_2d`, eq. 4.3) of the hand's image position about the right
  shoulder, scaled to metres by ``1 / s`` and by the ratio of the arms' lengths, put in a frontal plane ``plane_x``
  in front of the robot's shoulder ("a fronto-parallel movement"): the wrist input of the free-elbow SMM
  (:class:`skills.arm_smm.FreeElbowSMM`), whose redundant angle is chosen for comfort
  (:func:`skills.arm_smm.choose_free_angle`): the hand matches, the elbow is left free (:func:`wrist_2d`).

With ``mirror`` (eq. 4.3's ``diag(-1, 1)``, the default) the robot moves the arm on the same side of its body as the
demonstrator: the demonstrator faces the robot, so its right hand moving to its right moves to the robot's image
left, and the ego image (the robot's view of its own arm, from behind) has it on the right; ``mirror=False``
(the identity) gives the mirror-image movement.

Frames: the body frame B of :mod:`skills.vpt` (origin at the right shoulder, x forward, y left, z up), metres.
Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skills.arm_smm import FreeElbowSMM, SequentialSMM, choose_free_angle
from skills.vpt import vpt_2d


def features_3d(points_robot: np.ndarray) -> np.ndarray:
    """``(6,)`` ``[elbow - shoulder, wrist - shoulder]`` [m] of a VPT'd arm ``points_robot`` (3, 3) (shoulder,
    elbow, wrist in B): the full-arm SMM's input."""
    p = np.asarray(points_robot, dtype=np.float64)
    if p.shape != (3, 3):
        raise ValueError(f"need (3, 3) shoulder, elbow, wrist, got {p.shape}")
    return np.concatenate([p[1] - p[0], p[2] - p[0]])


def wrist_2d(m_hand: np.ndarray, m_shoulder: np.ndarray, s: float, ratio: float, plane_x: float,
             mirror: bool = True) -> np.ndarray:
    """``(3,)`` the wrist in B [m] by the 2D VPT: eq. 4.3 on the hand's image point ``m_hand`` about the right
    shoulder's ``m_shoulder`` [px], metres by ``1 / s`` [px/m] and the arms' ``ratio`` (robot / demonstrator),
    the ego image's ``(u, v)`` read as B's ``(-y, -z)`` (the robot sees its own arm from behind: its left, B's +y,
    is the image's -u, and up the image's -v), at depth ``plane_x``."""
    e = vpt_2d(np.asarray(m_hand, np.float64), np.asarray(m_shoulder, np.float64), mirror=mirror,
               scale=ratio / float(s))
    return np.array([plane_x, -e[0], -e[1]])


@dataclass(frozen=True)
class Smoothing:
    """A first-order filter on the joint targets, ``q <- q + alpha (q_new - q)`` (the thesis imposes continuity on
    the maps' outputs with a first-order filter, section 2.2): ``alpha`` in (0, 1], 1 = none."""

    alpha: float = 0.5

    def __post_init__(self) -> None:
        if not 0.0 < self.alpha <= 1.0:
            raise ValueError(f"alpha must be in (0, 1], got {self.alpha}")

    def step(self, previous: np.ndarray | None, target: np.ndarray) -> np.ndarray:
        t = np.asarray(target, np.float64)
        return t if previous is None else np.asarray(previous, np.float64) + self.alpha * (t - previous)


def targets_3d(smm: SequentialSMM, points_robot: np.ndarray) -> np.ndarray:
    """Joint targets ``(n_joints,)`` [rad] from the full-arm SMM for a VPT'd arm (3, 3)."""
    return smm.predict(features_3d(points_robot)[None])[0]


def targets_2d(smm: FreeElbowSMM, wrist: np.ndarray, lower: np.ndarray, upper: np.ndarray,
               candidates: np.ndarray | None = None) -> np.ndarray:
    """Joint targets ``(n_joints,)`` [rad] from the free-elbow SMM for a wrist (3,) in B, the free angle the most
    comfortable (farthest from the joint limits ``lower``, ``upper`` [rad]) of ``candidates`` (default: 9 over its
    range)."""
    j = smm.free_joint
    cand = np.linspace(lower[j], upper[j], 9) if candidates is None else np.asarray(candidates, np.float64)
    _, q = choose_free_angle(smm, np.asarray(wrist, np.float64)[None], cand, np.asarray(lower), np.asarray(upper))
    return q[0]
