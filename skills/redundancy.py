"""Redundancy resolution with a Minimum Order SMM (Lopes 2006, end of section 2.3.1, eqs. 2.4-2.6).

The Minimum Order SMM ``n = g(I, r)`` (eq. 2.4) gives the non-redundant joints ``n`` (shape ``(n_n,)``, rad) from
the image features ``I`` (shape ``(n_I,)``, image units) and the redundant joints ``r`` (shape ``(n_r,)``, rad).
For a desired image ``I*`` the redundant joints solve ``r = argmin_r L(g(I*, r), r)`` (eq. 2.5) by projected
gradient descent on ``r`` only,

    r_{t+1} = clip(r_t - step * grad_r, r_bounds),   grad_r = dL/dr + (dg/dr)^T dL/dn,

where ``dg/dr`` has shape ``(n_n, n_r)`` (e.g. the ``r`` columns of ``skills.lwr.jacobian``). Because ``n`` is
always recomputed from ``g(I*, r)``, every iterate reaches ``I*`` as exactly as ``g`` does.

Costs act on the full joint vector ``theta`` (shape ``(n_joints,)``); a ``Partition`` of index lists places ``n``
and ``r`` inside ``theta`` (default: ``theta = [n, r]``). Provided costs: ``ComfortCost``
(``||theta - mu||^2``, joint-range centres ``mu``, section 2.3.3) and ``MinNormCost`` (``||theta||^2``, eq. 2.6).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from skills import lwr

__all__ = [
    "ComfortCost",
    "Cost",
    "MinNormCost",
    "Partition",
    "Result",
    "lwr_map",
    "optimise_redundant",
]


class Cost(Protocol):
    """Secondary cost on the full joint vector: value -> float, grad -> (n_joints,)."""

    def value(self, theta: np.ndarray) -> float: ...

    def grad(self, theta: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class ComfortCost:
    """Comfort criterion ``sum_i w_i (theta_i - mu_i)^2``; ``mu``: joint-range centres (rad), ``weights``
    optional per-joint weights (default 1)."""

    mu: np.ndarray
    weights: np.ndarray | None = None

    def _w(self, theta: np.ndarray) -> np.ndarray:
        return np.ones_like(theta) if self.weights is None else np.asarray(self.weights, dtype=float)

    def value(self, theta: np.ndarray) -> float:
        e = np.asarray(theta, dtype=float) - np.asarray(self.mu, dtype=float)
        return float(np.sum(self._w(e) * e**2))

    def grad(self, theta: np.ndarray) -> np.ndarray:
        e = np.asarray(theta, dtype=float) - np.asarray(self.mu, dtype=float)
        return 2.0 * self._w(e) * e

    @staticmethod
    def from_limits(lower: np.ndarray, upper: np.ndarray) -> ComfortCost:
        """Centres of the joint ranges ``[lower, upper]`` (rad)."""
        return ComfortCost(mu=0.5 * (np.asarray(lower, dtype=float) + np.asarray(upper, dtype=float)))


@dataclass(frozen=True)
class MinNormCost:
    """Minimum-norm criterion ``||theta||^2 = ||n||^2 + ||r||^2`` (eq. 2.6)."""

    def value(self, theta: np.ndarray) -> float:
        return float(np.sum(np.asarray(theta, dtype=float) ** 2))

    def grad(self, theta: np.ndarray) -> np.ndarray:
        return 2.0 * np.asarray(theta, dtype=float)


@dataclass(frozen=True)
class Partition:
    """Where the non-redundant (``n_idx``) and redundant (``r_idx``) joints sit in ``theta``."""

    n_idx: tuple[int, ...]
    r_idx: tuple[int, ...]

    @property
    def n_joints(self) -> int:
        return len(self.n_idx) + len(self.r_idx)

    def assemble(self, n: np.ndarray, r: np.ndarray) -> np.ndarray:
        theta = np.empty(self.n_joints)
        theta[list(self.n_idx)] = n
        theta[list(self.r_idx)] = r
        return theta

    def split(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        theta = np.asarray(theta, dtype=float)
        return theta[list(self.n_idx)], theta[list(self.r_idx)]

    @staticmethod
    def default(n_n: int, n_r: int) -> Partition:
        return Partition(tuple(range(n_n)), tuple(range(n_n, n_n + n_r)))


class Result(NamedTuple):
    """Trajectory of the optimisation, one row per iterate (the start included, so ``T = iterations + 1``).

    costs: (T,); r: (T, n_r); n: (T, n_n); theta: (T, n_joints); grad_norm: (T,) norm of the total gradient at
    each iterate, projected on the bounds (``||r - clip(r - step grad)|| / step``); converged: it fell to ``tol``.
    """

    costs: np.ndarray
    r: np.ndarray
    n: np.ndarray
    theta: np.ndarray
    grad_norm: np.ndarray
    converged: bool

    @property
    def r_final(self) -> np.ndarray:
        return self.r[-1]

    @property
    def n_final(self) -> np.ndarray:
        return self.n[-1]


def optimise_redundant(
    g: Callable[[np.ndarray, np.ndarray], np.ndarray],
    dg_dr: Callable[[np.ndarray, np.ndarray], np.ndarray],
    I_star: np.ndarray,
    r0: np.ndarray,
    cost: Cost,
    *,
    step: float,
    iters: int,
    r_bounds: tuple[np.ndarray, np.ndarray] | None = None,
    partition: Partition | None = None,
    tol: float = 0.0,
) -> Result:
    """Gradient descent of eq. 2.5 on the redundant joints only.

    g(I, r) -> n (n_n,); dg_dr(I, r) -> (n_n, n_r); I_star (n_I,); r0 (n_r,) rad; cost on theta;
    step: gradient step (rad per unit gradient); iters: maximum iterations; r_bounds: (lower, upper) each
    broadcastable to (n_r,) rad, iterates are clipped into them; tol: stop when the projected gradient norm <= tol.
    """
    I_star = np.asarray(I_star, dtype=float)
    r = np.asarray(r0, dtype=float).reshape(-1).copy()
    lo, hi = (None, None) if r_bounds is None else (np.asarray(r_bounds[0], float), np.asarray(r_bounds[1], float))
    if lo is not None:
        r = np.clip(r, lo, hi)
    n = np.asarray(g(I_star, r), dtype=float).reshape(-1)
    part = partition if partition is not None else Partition.default(n.size, r.size)
    costs, rs, ns, thetas, gnorms = [], [], [], [], []
    converged = False
    for it in range(iters + 1):
        theta = part.assemble(n, r)
        dtheta = cost.grad(theta)
        dl_dn, dl_dr = part.split(dtheta)
        J = np.asarray(dg_dr(I_star, r), dtype=float).reshape(n.size, r.size)
        grad = dl_dr + J.T @ dl_dn
        r_next = r - step * grad
        if lo is not None:
            r_next = np.clip(r_next, lo, hi)
        costs.append(cost.value(theta))
        rs.append(r.copy())
        ns.append(n.copy())
        thetas.append(theta)
        gnorms.append(float(np.linalg.norm(r - r_next)) / step)  # projected gradient norm
        if gnorms[-1] <= tol:
            converged = True
            break
        if it == iters:
            break
        r = r_next
        n = np.asarray(g(I_star, r), dtype=float).reshape(-1)
    return Result(np.array(costs), np.array(rs), np.array(ns), np.array(thetas), np.array(gnorms), converged)


def lwr_map(
    state: lwr.LwrState, n_image: int, r_inputs: Sequence[int] | None = None
) -> tuple[Callable[[np.ndarray, np.ndarray], np.ndarray], Callable[[np.ndarray, np.ndarray], np.ndarray]]:
    """``(g, dg_dr)`` from an LWR trained on inputs ``x = [I, r]`` (``n_image`` image features first) and
    outputs ``n``. ``dg_dr`` is the ``r`` columns of the eq. 2.14 derivative, shape (n_n, n_r)."""
    cols = np.arange(n_image, state.n_in) if r_inputs is None else np.asarray(r_inputs)

    def g(image: np.ndarray, r: np.ndarray) -> np.ndarray:
        return lwr.predict(state, np.concatenate([np.asarray(image, float).ravel(), np.asarray(r, float).ravel()]))

    def dg_dr(image: np.ndarray, r: np.ndarray) -> np.ndarray:
        x = np.concatenate([np.asarray(image, float).ravel(), np.asarray(r, float).ravel()])
        return lwr.jacobian(state, x)[:, cols]

    return g, dg_dr
