"""Joint-limit avoidance as a secondary task in a servo's null space (not in the thesis).

The grasp servo of Table 3.1 and the two-point approach of section 3.1.3 invert a learned Jacobian and leave the
arm's redundancy (four joints for the hand marker's three features) to the pseudo-inverse. In the `program` runs
the reach to the blocks' places ended with the shoulder (``arm_1``) on its lower limit, the edge of the babbling
box, and the approach that followed lost that joint (the body clamps it and the servo leaves it out), then the
elbow or the wrist too, and stalled 6-15 px from its target.

The classic remedy (Liegeois 1977; ViSP's ``vpServo::secondaryTaskJointLimitAvoidance``, Chaumette and Marchand
2001) moves the joints in the null space of the primary task away from the limits they are near. This is its
simplest form: a joint within ``margin`` [rad] of a limit is asked to go back to the margin's edge, the others are
asked nothing, and the request is projected with ``I - J^+ J`` (the learned Jacobian's, so the hand's features
stay, to first order, where the primary task puts them).

Pure functions on numpy arrays: joints ``(n,)`` [rad], Jacobians ``(m, n)`` [px/rad].
"""

from __future__ import annotations

import numpy as np

from skills.servo import PINV_REL, pinv


def limit_request(q: np.ndarray, lower: np.ndarray, upper: np.ndarray, margin: float) -> np.ndarray:
    """The displacement ``(n,)`` [rad] that takes each joint within ``margin`` of its limit back to the margin's
    edge (``lower + margin - q`` > 0 near the lower limit, ``upper - margin - q`` < 0 near the upper), 0 for the
    others. A range narrower than two margins asks for its middle."""
    q, lo, hi = (np.asarray(a, dtype=float).reshape(-1) for a in (q, lower, upper))
    if not q.size == lo.size == hi.size or np.any(lo > hi) or margin < 0.0:
        raise ValueError("q, lower and upper must agree, lower <= upper and margin >= 0")
    inner_lo, inner_hi = np.minimum(lo + margin, 0.5 * (lo + hi)), np.maximum(hi - margin, 0.5 * (lo + hi))
    return np.where(q < inner_lo, inner_lo - q, np.where(q > inner_hi, inner_hi - q, 0.0))


def null_space_projector(J: np.ndarray, rel: float = PINV_REL, weights: np.ndarray | None = None) -> np.ndarray:
    """``P = I - (W J)^+ (W J)`` ``(n, n)``: joint motions that leave the features ``J`` sees where they are (the
    truncated pseudo-inverse of :func:`skills.servo.pinv`; ``weights`` ``(m,)`` as the primary's inversion)."""
    J = np.atleast_2d(np.asarray(J, dtype=float))
    w = np.ones(J.shape[0]) if weights is None else np.asarray(weights, dtype=float).reshape(-1)
    WJ = w[:, None] * J
    return np.eye(J.shape[1]) - pinv(WJ, rel) @ WJ


def avoidance_step(J: np.ndarray, q: np.ndarray, lower: np.ndarray, upper: np.ndarray, margin: float,
                   gain: float, K: float, rel: float = PINV_REL, weights: np.ndarray | None = None) -> np.ndarray:
    """The secondary step ``(n,)`` [rad]: ``gain`` of :func:`limit_request` projected into ``J``'s null space,
    shortened to ``K`` [rad] (as the primary's clipped step). Zero when no joint is within ``margin``."""
    request = gain * limit_request(q, lower, upper, margin)
    if not np.any(request):
        return np.zeros_like(request)
    step = null_space_projector(J, rel, weights) @ request
    norm = float(np.linalg.norm(step))
    return step * (K / norm) if norm > K else step


def with_limits(posture_error: np.ndarray | None, request: np.ndarray) -> np.ndarray:
    """A posture task's error ``q - q_rest`` ``(n,)`` [rad] (NaN: a joint with no rest; None: no posture task) with
    the joints the avoidance asks to move (:func:`limit_request`, non-zero) taken out of the rest and asked back to
    the margin's edge instead (their error ``-request``): for the two-point approach's third task
    (:func:`skills.orienting.orienting_step`'s ``posture_error``)."""
    request = np.asarray(request, dtype=float).reshape(-1)
    rest = np.full(request.size, np.nan) if posture_error is None else np.asarray(posture_error, dtype=float)
    if rest.shape != request.shape:
        raise ValueError("posture_error and request must agree")
    return np.where(request != 0.0, -request, rest)


class LimitAvoidance:
    """The avoidance's settings, a small gain object (as :class:`skills.servo.Gain`): per joint ``lower`` and
    ``upper`` [rad] (the body's ranges), the band ``margin`` [rad] and the ``gain`` (a fraction of the request per
    step)."""

    __slots__ = ("gain", "lower", "margin", "upper")

    def __init__(self, lower: np.ndarray, upper: np.ndarray, margin: float, gain: float = 0.5) -> None:
        self.lower, self.upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        if self.lower.shape != self.upper.shape or np.any(self.lower > self.upper):
            raise ValueError("lower and upper must agree and lower <= upper")
        if not margin >= 0.0 or not gain >= 0.0:
            raise ValueError("margin and gain must be >= 0")
        self.margin, self.gain = float(margin), float(gain)

    def step(self, J: np.ndarray, q: np.ndarray, K: float, rel: float = PINV_REL,
             weights: np.ndarray | None = None) -> np.ndarray:
        """:func:`avoidance_step` with these settings."""
        return avoidance_step(J, q, self.lower, self.upper, self.margin, self.gain, K, rel, weights)

    def request(self, q: np.ndarray) -> np.ndarray:
        """:func:`limit_request` with these settings (without the gain)."""
        return limit_request(q, self.lower, self.upper, self.margin)
