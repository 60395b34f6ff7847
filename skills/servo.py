"""Task-sequencing visual servoing: tasks with priorities and the recursive control law (thesis section 2.4.3).

Pure functions on numpy arrays (no transport, viewer or simulator), in the spirit of ViSP's ``vpServo`` without
its setters: a :class:`Task` is an error ``e_i = s_i - s_i*`` (eq. 2.26, shape ``(m_i,)``, feature units) with
its Jacobian ``J_i`` (``(m_i, n)``, feature units per joint unit; learned by an estimator of
:mod:`skills.jacobian`) and a :class:`Gain`; a stack is a list of tasks, the first with the highest priority.

* :func:`pinv` -- the pseudo-inverse by SVD that treats every singular value below ``rel`` (10 %) of the largest
  as zero (a learned Jacobian is never exactly rank deficient; its small singular values are noise).
* :func:`stack_law` -- the recursive law of eq. 2.21 with the recursive projectors of eq. 2.22::

      theta_dot_0 = 0,  P_0 = I
      J~_i = J_i P_{i-1}
      theta_dot_i = theta_dot_{i-1} + J~_i^+ (-lambda_i e_i - J_i theta_dot_{i-1})      (2.21, with 2.23)
      P_i = P_{i-1} - J~_i^+ J~_i                                                          (2.22)

  returning ``theta_dot_n`` (``(n,)``, joint units per second) and the projectors.
* :class:`Continuity` -- the transient of eqs. 2.24-2.25 when the stack changes at time ``tau``: the joint
  velocity ``theta_dot(t) = theta_dot_n(t) + exp(-mu (t - tau)) (theta_dot'(tau) - theta_dot_n(tau))``, where
  ``theta_dot'`` is the velocity the previous stack commanded. This is eq. 2.25's second line written in joint
  space: the thesis adds ``e^{-mu(t - tau)} (e_dot'(tau) + Lambda e(tau))``, the task-space jump of eq. 2.24, to a
  joint velocity; mapped through the stack's law at ``tau`` that jump is ``theta_dot'(tau) - theta_dot_n(tau)``, so
  the velocity is continuous at ``tau`` and the transient dies out at rate ``mu``.
* :func:`converged` -- the sequencing rule: a task joins the stack once every task already in it has converged
  (``||e_i|| <= tol_i``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

PINV_REL = 0.1
"""Singular values below this fraction of the largest are treated as zero (issue 9: 10 %)."""


def pinv(J: np.ndarray, rel: float = PINV_REL) -> np.ndarray:
    """Moore-Penrose pseudo-inverse of ``J`` (``(m, n)`` -> ``(n, m)``) by SVD, singular values
    ``< rel * max`` dropped. A zero matrix gives a zero inverse."""
    J = np.atleast_2d(np.asarray(J, dtype=np.float64))
    if J.size == 0:
        return np.zeros(J.shape[::-1])
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    if s.size == 0 or s[0] <= 0.0:
        return np.zeros(J.shape[::-1])
    keep = s >= rel * s[0]
    return (Vt[keep].T / s[keep]) @ U[:, keep].T


@dataclass(frozen=True)
class Gain:
    """A constant gain ``lambda`` [1/s], or ViSP's adaptive one: ``lambda(||e||) = (l0 - linf) exp(-slope ||e||
    / (l0 - linf)) + linf``, large near convergence (``l0``) and small far away (``linf``), when ``linf`` is set."""

    l0: float = 1.0
    linf: float | None = None
    slope: float = 1.0

    def __call__(self, error_norm: float) -> float:
        if self.linf is None or self.l0 == self.linf:
            return self.l0
        d = self.l0 - self.linf
        return d * math.exp(-self.slope * error_norm / d) + self.linf


@dataclass(frozen=True)
class Task:
    """One task of the stack: error ``e = s - s*`` (eq. 2.26), its Jacobian ``J`` (``de/dtheta``), its gain and
    the error norm under which it counts as converged."""

    name: str
    e: np.ndarray
    J: np.ndarray
    gain: Gain = field(default_factory=Gain)
    tol: float = 0.0

    def __post_init__(self) -> None:
        e = np.atleast_1d(np.asarray(self.e, dtype=np.float64))
        J = np.atleast_2d(np.asarray(self.J, dtype=np.float64))
        if J.shape[0] != e.shape[0]:
            raise ValueError(f"task {self.name}: J has {J.shape[0]} rows for {e.shape[0]} errors")
        object.__setattr__(self, "e", e)
        object.__setattr__(self, "J", J)

    @property
    def norm(self) -> float:
        return float(np.linalg.norm(self.e))


@dataclass(frozen=True)
class LawOutput:
    theta_dot: np.ndarray
    """(n,) the stack's joint velocity."""
    projectors: list[np.ndarray]
    """``P_1 .. P_n`` (n x n each): what is left to the tasks below."""


def stack_law(tasks: Sequence[Task], n: int | None = None, rel: float = PINV_REL) -> LawOutput:
    """Eqs. 2.21-2.23: the joint velocity that drives each task as ``e_dot_i = -lambda_i e_i`` within what the
    tasks above it leave (their null space)."""
    if not tasks and n is None:
        raise ValueError("an empty stack needs the number of joints")
    n = tasks[0].J.shape[1] if tasks else int(n)  # type: ignore[arg-type]
    theta_dot = np.zeros(n)
    P = np.eye(n)
    projectors: list[np.ndarray] = []
    for t in tasks:
        if t.J.shape[1] != n:
            raise ValueError(f"task {t.name}: J has {t.J.shape[1]} columns, the stack {n}")
        J_lim = t.J @ P  # the limited Jacobian J~_i
        J_lim_pinv = pinv(J_lim, rel)
        e_dot = -t.gain(t.norm) * t.e  # eq. 2.23
        theta_dot = theta_dot + J_lim_pinv @ (e_dot - t.J @ theta_dot)  # eq. 2.21
        P = P - J_lim_pinv @ J_lim  # eq. 2.22
        projectors.append(P)
    return LawOutput(theta_dot=theta_dot, projectors=projectors)


@dataclass(frozen=True)
class Continuity:
    """The transient after the stack changed at ``tau`` [s] (eqs. 2.24-2.25, in joint space, see the module
    docstring): ``jump`` = what the old stack commanded minus what the new one commands at ``tau``."""

    tau: float
    jump: np.ndarray
    mu: float

    @classmethod
    def at_change(cls, tau: float, previous: np.ndarray, new: np.ndarray, mu: float) -> Continuity:
        return cls(tau=tau, jump=np.asarray(previous, dtype=np.float64) - np.asarray(new, dtype=np.float64), mu=mu)

    def apply(self, theta_dot_n: np.ndarray, t: float) -> np.ndarray:
        """``theta_dot_n(t) + exp(-mu (t - tau)) jump``."""
        return np.asarray(theta_dot_n, dtype=np.float64) + math.exp(-self.mu * max(0.0, t - self.tau)) * self.jump


def converged(tasks: Sequence[Task]) -> bool:
    """Every task's error norm is within its tolerance: the next task may join the stack."""
    return all(t.norm <= t.tol for t in tasks)


def merge_tasks(tasks: Sequence[Task], name: str = "full") -> Task:
    """All ``tasks`` as one task without priorities (classical visual servoing, Fig. 2.14's "full task"): the
    errors and Jacobians stacked, each block's error pre-multiplied by its own gain so that the one-task law
    still drives block ``i`` as ``e_dot_i = -lambda_i e_i``."""
    if not tasks:
        raise ValueError("nothing to merge")
    e = np.concatenate([t.gain(t.norm) * t.e for t in tasks])
    J = np.vstack([t.J for t in tasks])
    return Task(name, e, J, Gain(1.0), tol=float(np.linalg.norm([t.tol for t in tasks])))


def condition_number(J: np.ndarray, cap: float = 1e12) -> float:
    """``sigma_max / sigma_min`` of ``J`` (``(m, n)``, over its ``min(m, n)`` singular values), capped at ``cap``
    (a rank-deficient matrix gives ``cap``, not infinity)."""
    J = np.atleast_2d(np.asarray(J, dtype=np.float64))
    if J.size == 0:
        return cap
    s = np.linalg.svd(J, compute_uv=False)
    if s[0] <= 0.0 or s[-1] <= s[0] / cap:
        return cap
    return float(s[0] / s[-1])


def without_joints(tasks: Sequence[Task], blocked: np.ndarray) -> list[Task]:
    """The tasks with the columns of the ``blocked`` joints (a boolean mask, ``(n,)``) zeroed: the law then
    solves them with the other joints only (a joint held at its limit cannot move; left in, its column would
    take the motion the task needs and nothing would happen)."""
    keep = ~np.asarray(blocked, dtype=bool)
    return [Task(t.name, t.e, t.J * keep, t.gain, t.tol) for t in tasks]


def release(blocked: dict[int, float], theta_dot_free: np.ndarray) -> dict[int, float]:
    """Joints blocked at a limit (index -> the sign of the velocity that hit it) that the unconstrained law now
    moves away from it are released."""
    return {j: s for j, s in blocked.items() if np.sign(theta_dot_free[j]) == s}


def equilibrated(J: np.ndarray) -> np.ndarray:
    """``J`` with every row scaled to unit norm (zero rows kept): its condition number then measures how
    independent the rows' directions are, whatever the units of the features (pixels, radians, none)."""
    J = np.atleast_2d(np.asarray(J, dtype=np.float64))
    norms = np.linalg.norm(J, axis=1, keepdims=True)
    return np.divide(J, norms, out=np.zeros_like(J), where=norms > 0)
