"""How well the robot imitated a gesture, measured from the simulator's truth (thesis 4.2, 4.3.2; issue 12).

Figures 4.9 and 4.10 judge action-level imitation by overlaying the robot's arm on the demonstrator's; this is the
number behind such an overlay. Both arms are taken in their own **body frame B** (as :mod:`skills.vpt` defines it:
origin at the right shoulder, ``x`` forward out of the chest, ``y`` towards the left shoulder, ``z`` up; metres),
the demonstrator's scaled by the ratio of the arms' lengths ("after scale normalisation"), and compared point by
point over the gesture: the hand (the wrist) and the elbow. Right arm against right arm, each in its own B: the
correspondence the 3D VPT builds (a gesture to the demonstrator's right is one to the robot's right).

* :func:`body_frame_points`: world points into a person's B, from the shoulders and the torso's up.
* :func:`normalise`: the demonstrator's B points onto the robot's arm length.
* :func:`score_gesture`: the lag at which the robot follows best, the RMS distances there (3D, and 2D in the
  frontal plane ``y, z``) and the imitation metric ``im`` of 4.2: ``im_3D = int (VPT_3D(I_a) - I_e^self) dt`` with
  the VPT'd allo-image replaced by the demonstrator's true, normalised arm and the ego-image by the robot's true
  arm (the Euclidean distance per point, summed over hand and elbow, as :func:`skills.vpt.imitation_metric`), so
  [m s]; ``im_2D`` the same on the frontal plane.

Evaluation only: what the imitator saw plays no part (it is judged by what its arm did).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skills.vpt import to_body

__all__ = ["GestureFit", "body_frame_points", "normalise", "overlay_samples", "score_gesture"]

_EPS = 1e-9
_LAG_STEPS_PER_SAMPLE = 4
"""Lags tried per sample period: the lag is found to a quarter sample (interpolation in between)."""


def body_frame_points(shoulder_r: np.ndarray, shoulder_l: np.ndarray, up: np.ndarray,
                      points: np.ndarray) -> np.ndarray:
    """World points (K, 3) (or (3,)) [m] in a person's body frame B: (K, 3) [m].

    ``shoulder_r``, ``shoulder_l`` (3,): the right and left shoulder joints in the world [m]; ``up`` (3,): the
    torso's up (any length; the demonstrator's ``demo_torso`` z axis, the world's z for the robot). B: origin the
    right shoulder, ``z = up / |up|``, ``y`` = the shoulder line (right to left) made orthogonal to ``z`` (a leaning
    torso keeps its z, the shoulders give the heading), ``x = y cross z`` (forward). Raises ValueError for a
    shoulder line along ``up`` (no heading) or a zero ``up``.
    """
    rs = np.asarray(shoulder_r, dtype=np.float64).reshape(3)
    ls = np.asarray(shoulder_l, dtype=np.float64).reshape(3)
    z = np.asarray(up, dtype=np.float64).reshape(3)
    nz = np.linalg.norm(z)
    if nz < _EPS:
        raise ValueError("up has no direction")
    z = z / nz
    d = ls - rs
    y = d - (d @ z) * z
    ny = np.linalg.norm(y)
    if ny < _EPS * max(1.0, float(np.linalg.norm(d))):
        raise ValueError("the shoulder line is along up (or the shoulders coincide)")
    y = y / ny
    R = np.column_stack([np.cross(y, z), y, z])
    P = np.asarray(points, dtype=np.float64)
    if P.shape[-1] != 3:
        raise ValueError(f"points must have 3 coordinates, got shape {P.shape}")
    return to_body(P.reshape(-1, 3), R, rs)


def normalise(points_B: np.ndarray, L_demo_total: float, L_robot_total: float) -> np.ndarray:
    """The demonstrator's B points (..., 3) [m] scaled by ``L_robot_total / L_demo_total`` (the arms' lengths,
    upper arm + forearm [m]): its arm on the robot's size, "after scale normalisation". B's origin (the right
    shoulder) stays put, so a hand at full stretch lands at the robot's full stretch. Raises ValueError for a
    length that is not positive."""
    if not (L_demo_total > 0.0 and L_robot_total > 0.0):
        raise ValueError(f"the arms' lengths must be positive, got {L_demo_total} and {L_robot_total}")
    return np.asarray(points_B, dtype=np.float64) * (float(L_robot_total) / float(L_demo_total))


@dataclass(frozen=True)
class GestureFit:
    """The robot's arm against the demonstrator's over one gesture (:func:`score_gesture`).

    ``lag_s`` [s]: how much later the robot follows (>= 0); the figures below are at that lag, over the overlap
    (``samples`` of the demonstrator's times, ``duration_s`` [s] from the first to the last). RMS distances [m]
    in 3D (B) and in 2D (B's frontal plane, ``y`` and ``z``); ``im_3d``, ``im_2d`` [m s] the metrics of 4.2: the
    trapezoidal time integral of the hand's plus the elbow's distance (3D, resp. 2D)."""

    lag_s: float
    hand_rms: float
    elbow_rms: float
    hand_rms_2d: float
    elbow_rms_2d: float
    im_3d: float
    im_2d: float
    samples: int
    duration_s: float


def _shifted(t: np.ndarray, x: np.ndarray, lag: float) -> tuple[np.ndarray, np.ndarray]:
    """The demonstrator's sample indices whose time shifted by ``lag`` lies in the robot's span, and the robot's
    (T', 3) points at those shifted times (linear interpolation on ``t``)."""
    keep = np.flatnonzero(t + lag <= t[-1] + _EPS)
    tq = np.minimum(t[keep] + lag, t[-1])
    return keep, np.column_stack([np.interp(tq, t, x[:, k]) for k in range(3)])


def score_gesture(t: np.ndarray, robot_hand: np.ndarray, robot_elbow: np.ndarray, demo_hand: np.ndarray,
                  demo_elbow: np.ndarray, max_lag_s: float = 1.0) -> GestureFit:
    """Compare the robot's hand and elbow with the demonstrator's over a gesture.

    ``t`` (T,) [s], strictly ascending (sim time; the spacing need not be even); the four trajectories (T, 3) [m],
    sampled at ``t``, each in its own body frame B (:func:`body_frame_points`), the demonstrator's already
    :func:`normalise`\\ d. The robot imitates what it has seen, so it follows late: the lag ``L`` in ``[0,
    max_lag_s]`` (and at most half the gesture, so that the overlap stays the larger part of it) minimises the
    hand's 3D RMS of ``|robot(t + L) - demo(t)|`` over the demonstrator's samples with ``t + L`` within the gesture
    (the robot's trajectory shifted back by ``L``, interpolated linearly). Lags are tried on a grid of a quarter
    of the median sample period; of equal fits the smallest lag wins. RMS: over the samples (the sim ticks are
    even). Raises ValueError for fewer than 2 samples, times not ascending, or shapes that disagree.
    """
    t = np.asarray(t, dtype=np.float64).ravel()
    arms = [np.asarray(a, dtype=np.float64) for a in (robot_hand, robot_elbow, demo_hand, demo_elbow)]
    if t.size < 2:
        raise ValueError(f"need at least 2 samples, got {t.size}")
    if any(a.shape != (t.size, 3) for a in arms):
        raise ValueError(f"need (T, 3) trajectories for T = {t.size}, got {[a.shape for a in arms]}")
    dt = np.diff(t)
    if np.any(dt <= 0.0):
        raise ValueError("the times must be strictly ascending")
    if max_lag_s < 0.0:
        raise ValueError(f"max_lag_s must be >= 0, got {max_lag_s}")
    rh, re, dh, de = arms
    step = float(np.median(dt)) / _LAG_STEPS_PER_SAMPLE
    top = min(float(max_lag_s), 0.5 * float(t[-1] - t[0]))
    lags = step * np.arange(int(np.floor(top / step + 1e-9)) + 1)
    best, best_rms = 0.0, np.inf
    for lag in lags:
        keep, hand = _shifted(t, rh, float(lag))
        if keep.size < 2:
            break
        rms = float(np.sqrt(np.mean(np.sum((hand - dh[keep]) ** 2, axis=1))))
        if rms < best_rms - 1e-12:  # strictly better: ties keep the smaller lag
            best, best_rms = float(lag), rms
    keep, hand = _shifted(t, rh, best)
    _, elbow = _shifted(t, re, best)
    dh_k, de_k, tk = dh[keep], de[keep], t[keep]
    d_h, d_e = np.linalg.norm(hand - dh_k, axis=1), np.linalg.norm(elbow - de_k, axis=1)
    d_h2 = np.linalg.norm(hand[:, 1:] - dh_k[:, 1:], axis=1)  # the frontal plane: y, z
    d_e2 = np.linalg.norm(elbow[:, 1:] - de_k[:, 1:], axis=1)

    def rms(d: np.ndarray) -> float:
        return float(np.sqrt(np.mean(d**2)))

    return GestureFit(lag_s=best, hand_rms=rms(d_h), elbow_rms=rms(d_e), hand_rms_2d=rms(d_h2),
                      elbow_rms_2d=rms(d_e2), im_3d=float(np.trapezoid(d_h + d_e, tk)),
                      im_2d=float(np.trapezoid(d_h2 + d_e2, tk)), samples=int(keep.size),
                      duration_s=float(tk[-1] - tk[0]))


def overlay_samples(t: np.ndarray, robot_hand: np.ndarray, robot_elbow: np.ndarray, demo_hand: np.ndarray,
                    demo_elbow: np.ndarray, lag_s: float, k: int = 6) -> np.ndarray:
    """The thesis' Fig. 4.9 check, as numbers: at ``k`` instants evenly spread over the gesture, the robot's elbow
    and hand (at ``t + lag_s``, interpolated as in :func:`score_gesture`) and the demonstrator's (at ``t``), in B:
    ``(k, 4, 3)`` [m], rows robot elbow, robot hand, demonstrator elbow, demonstrator hand (the shoulder is B's
    origin). Inputs as :func:`score_gesture`'s."""
    t = np.asarray(t, dtype=np.float64).ravel()
    keep, hand = _shifted(t, np.asarray(robot_hand, float), float(lag_s))
    _, elbow = _shifted(t, np.asarray(robot_elbow, float), float(lag_s))
    if keep.size == 0:
        return np.zeros((0, 4, 3))
    idx = np.unique(np.linspace(0, keep.size - 1, min(k, keep.size)).round().astype(int))
    dh, de = np.asarray(demo_hand, float)[keep], np.asarray(demo_elbow, float)[keep]
    return np.stack([elbow[idx], hand[idx], de[idx], dh[idx]], axis=1)
