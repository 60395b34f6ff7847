"""Approaching and orienting the hand as two prioritised image tasks (thesis section 3.1.3).

"To have a successful grasp, defining the final position is not enough. The hand must be pre-shaped and oriented
[...]. We can define two tasks [...]: orienting and approaching." Here both are image tasks on two points of the
hand seen in both eyes: the *approaching* task drives the grip point's stereo features ``y[:k]`` (for the
precision grip, the thumb tip: :func:`skills.hand_segment.lowest_point`) to their target; the *orienting* task
drives the marker's ``y[k:]`` (10 cm from the grip) to theirs, which fixes how the hand is turned. With four arm
joints, the approach takes three and the orientation gets what is left: it runs in the approach's null space
(:func:`skills.servo.stack_law`, eqs. 2.21-2.23), so the grip point goes where it must even when the orientation
cannot be met.

Two points of a rigid hand fix five of its six degrees of freedom: the turn about the line through them moves
neither. A third task, lowest, keeps chosen joints (the wrist) near a rest posture along that direction only.

The Jacobian ``J`` (``(m, n)`` [px/rad], both points' features stacked) is measured by one small exploratory move
per joint (:func:`probe_column`) and kept up to date by Table 3.1's Broyden rule
(:func:`skills.local_jacobians.update_region`). Pure numpy.
"""

from __future__ import annotations

import numpy as np

from skills.servo import PINV_REL, Task, stack_law

__all__ = ["orienting_step", "probe_column"]


def probe_column(y_before: np.ndarray, y_after: np.ndarray, step_rad: float) -> np.ndarray:
    """One Jacobian column from an exploratory move of one joint by ``step_rad`` [rad]: ``(m,)`` [px/rad]."""
    if not step_rad != 0.0:
        raise ValueError("the exploratory move must not be zero")
    return (np.asarray(y_after, dtype=float) - np.asarray(y_before, dtype=float)) / float(step_rad)


def orienting_step(
    J: np.ndarray,
    y: np.ndarray,
    y_star: np.ndarray,
    n_primary: int,
    K: float,
    free: np.ndarray | None = None,
    rel: float = PINV_REL,
    weights: np.ndarray | None = None,
    posture_error: np.ndarray | None = None,
    posture_gain: float = 0.2,
    seen_dof: int = 5,
) -> np.ndarray:
    """The joint step ``(n,)`` [rad] of the two tasks: rows ``:n_primary`` of ``J`` (``(m, n)``), ``y``,
    ``y_star`` (``(m,)`` [px]) are the approach, the rest the orientation, in the approach's null space; the full
    Gauss-Newton step, shortened to ``K`` [rad] when longer (as Table 3.1's clipped step). ``free``: ``(n,)``
    bool, the joints that may move (a joint at its limit sits out); ``rel``: the pseudo-inverse truncation;
    ``weights``: ``(m,)`` per feature row, scaling ``J`` and the error alike (as Table 3.1's weighted inversion: a
    weak disparity row is otherwise truncated away, and the depth never converges); ``posture_error``: ``(n,)``
    [rad] ``q - q_rest`` per joint (NaN: no rest), a third task, ``posture_gain`` of it per step (shortened to
    ``K`` on its own), along the directions the features leave unseen: the ``n_free - seen_dof`` weakest of ``J``
    (two points of a rigid hand fix five of its six degrees of freedom, ``seen_dof`` = 5: the turn about the line
    through them is left to drift, and with it where the fingers are; this keeps it near the rest posture's. The
    measured Jacobian, Broyden-updated, shows that direction only as its weakest, not as a zero)."""
    J = np.asarray(J, dtype=float)
    y, y_star = np.asarray(y, dtype=float), np.asarray(y_star, dtype=float)
    if J.shape[0] != y.size or y.size != y_star.size or not 0 < n_primary <= y.size:
        raise ValueError("J, y and y_star must agree, and 0 < n_primary <= m")
    # in the free joints only (a blocked joint's direction would be in every null space)
    free_ = np.ones(J.shape[1], dtype=bool) if free is None else np.asarray(free, dtype=bool)
    dtheta = np.zeros(J.shape[1])
    if not free_.any():
        return dtheta
    w = np.ones(y.size) if weights is None else np.asarray(weights, dtype=float).reshape(-1)
    if w.size != y.size or not np.all(w > 0.0):
        raise ValueError("weights must be (m,) and positive")
    Jf = w[:, None] * J[:, free_]
    e = w * (y - y_star)
    tasks = [Task("approach", e=e[:n_primary], J=Jf[:n_primary])]
    sv = np.linalg.svd(Jf[:n_primary], compute_uv=False)
    rank = int(np.sum(sv >= rel * sv[0])) if sv.size and sv[0] > 0.0 else 0
    if n_primary < y.size and rank < Jf.shape[1]:  # something left for the orientation (else P_1 is 0 + noise)
        tasks.append(Task("orient", e=e[n_primary:], J=Jf[n_primary:]))
    dtheta[free_] = stack_law(tasks, rel=rel).theta_dot  # e_dot = -e: one full step
    norm = float(np.linalg.norm(dtheta))
    dtheta = dtheta * (K / norm) if norm > K else dtheta
    if posture_error is not None:
        pe = np.asarray(posture_error, dtype=float).reshape(-1)
        if pe.size != J.shape[1]:
            raise ValueError("posture_error must be (n,)")
        _, _, Vt = np.linalg.svd(Jf)
        N = Vt[seen_dof:].T @ Vt[seen_dof:]  # (no rows when the free joints are no more than seen_dof)
        d_rest = -posture_gain * N @ np.nan_to_num(pe[free_], nan=0.0)
        norm = float(np.linalg.norm(d_rest))  # (shortened on its own: it must not slow the points)
        dtheta[free_] += d_rest * (K / norm) if norm > K else d_rest
    return dtheta
