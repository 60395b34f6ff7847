"""Incremental image-Jacobian estimators (thesis section 2.4.2: Broyden, Correlation, Direct-inverse).

The sensory-motor map is linearised locally as ``de ≈ J dq`` (thesis eq. 2.16 with finite displacements), where

* ``dq``: motor / joint displacement, shape ``(n_joints,)``, in the motor's units (rad for revolute joints),
* ``de``: feature displacement, shape ``(n_features,)``, in the feature's units (pixels for image features),
* ``J``: the image Jacobian (interaction matrix), shape ``(n_features, n_joints)``, units feature-unit / motor-unit.

Every estimator is a set of pure functions over an immutable, JSON-serialisable state::

    state = init_broyden(n_features, n_joints)
    state = update_broyden(state, dq, de)      # returns a *new* state (or the same object, see below)
    J = estimate(state)                          # (n_features, n_joints)
    H = inverse(state)                           # (n_joints, n_features), H ≈ J^+

Small-motion guard (thesis, discussion after eq. 2.15): when ``||dq|| < min_motion`` the observation is too small to be
informative (it is dominated by noise and makes the Broyden denominator ill-conditioned), so the update is switched off
and the *same state object* is returned unchanged. ``min_motion`` is stored in the state; skipped samples do not age
the forgetting-factor estimators either.

The thin classes :class:`Broyden`, :class:`Correlation` and :class:`DirectInverse` bundle the hyper-parameters of
``init_*`` and satisfy the :class:`JacobianEstimator` protocol, so a servo can swap estimators without branching.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = [
    "BroydenState",
    "RlsState",
    "JacobianState",
    "JacobianEstimator",
    "Broyden",
    "Correlation",
    "DirectInverse",
    "init_broyden",
    "update_broyden",
    "init_correlation",
    "update_correlation",
    "init_direct_inverse",
    "update_direct_inverse",
    "estimate",
    "inverse",
    "update",
    "state_from_dict",
    "null_space_projector",
    "DEFAULT_MIN_MOTION",
]

DEFAULT_MIN_MOTION = 1e-6
"""Default small-motion threshold on ``||dq||`` (motor units, e.g. rad)."""


def _frozen_array(a: Any, shape: tuple[int, ...] | None = None, name: str = "array") -> np.ndarray:
    arr = np.array(a, dtype=float)  # always a private copy
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    arr.setflags(write=False)
    return arr


def _vector(v: Any, n: int, name: str) -> np.ndarray:
    arr = np.asarray(v, dtype=float).reshape(-1)
    if arr.size != n:
        raise ValueError(f"{name} must have {n} elements, got {arr.size}")
    return arr


# ---------------------------------------------------------------------------------------------------------------------
# States
# ---------------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class BroydenState:
    """State of the Broyden estimator (thesis eq. 2.15).

    Attributes:
        J: current estimate, shape ``(n_features, n_joints)``.
        alpha: update gain in ``(0, 2]``, usually ``(0, 1]`` (1 = secant update: fits the last move exactly).
        min_motion: small-motion guard on ``||dq||``.
        reg: regulariser added to the denominator ``dq^T dq`` (thesis' alternative to the guard), >= 0.
        n_updates: number of accepted updates.
    """

    J: np.ndarray
    alpha: float = 1.0
    min_motion: float = DEFAULT_MIN_MOTION
    reg: float = 0.0
    n_updates: int = 0

    def __post_init__(self) -> None:
        J = _frozen_array(self.J, name="J")
        if J.ndim != 2:
            raise ValueError(f"J must be 2-D (n_features, n_joints), got shape {J.shape}")
        object.__setattr__(self, "J", J)
        if not 0.0 < self.alpha <= 2.0:
            raise ValueError("alpha must be in (0, 2]")
        if self.min_motion < 0.0 or self.reg < 0.0:
            raise ValueError("min_motion and reg must be >= 0")

    kind = "broyden"

    @property
    def n_features(self) -> int:
        return int(self.J.shape[0])

    @property
    def n_joints(self) -> int:
        return int(self.J.shape[1])

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict (lists and floats only)."""
        return {
            "kind": self.kind,
            "J": self.J.tolist(),
            "alpha": float(self.alpha),
            "min_motion": float(self.min_motion),
            "reg": float(self.reg),
            "n_updates": int(self.n_updates),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> BroydenState:
        if d.get("kind", cls.kind) != cls.kind:
            raise ValueError(f"not a {cls.kind} state: kind={d.get('kind')!r}")
        return cls(
            J=np.array(d["J"], dtype=float),
            alpha=float(d["alpha"]),
            min_motion=float(d["min_motion"]),
            reg=float(d.get("reg", 0.0)),
            n_updates=int(d.get("n_updates", 0)),
        )


@dataclass(frozen=True, eq=False)
class RlsState:
    """State of a recursive-least-squares map ``y ≈ W x`` with forgetting (Correlation and Direct-inverse).

    For ``kind == "correlation"``: ``W = J`` (``n_features x n_joints``), regressor ``x = dq``, target ``y = de``.
    For ``kind == "direct_inverse"``: ``W = H ≈ J^+`` (``n_joints x n_features``), regressor ``x = de``, target
    ``y = dq``.

    Attributes:
        W: current estimate, shape ``(n_out, n_in)``.
        P: shared covariance ``R^{-1}``, shape ``(n_in, n_in)``, symmetric positive definite; one matrix for all
            output rows because every row sees the same regressor.
        forgetting: forgetting factor ``lambda`` (thesis' ``gamma``) in ``(0, 1]``; 1 = no forgetting.
        min_motion: small-motion guard on ``||dq||``.
        kind: ``"correlation"`` or ``"direct_inverse"``.
        n_updates: number of accepted updates.
    """

    W: np.ndarray
    P: np.ndarray
    forgetting: float = 1.0
    min_motion: float = DEFAULT_MIN_MOTION
    kind: str = "correlation"
    n_updates: int = 0

    def __post_init__(self) -> None:
        W = _frozen_array(self.W, name="W")
        if W.ndim != 2:
            raise ValueError(f"W must be 2-D, got shape {W.shape}")
        P = _frozen_array(self.P, shape=(W.shape[1], W.shape[1]), name="P")
        object.__setattr__(self, "W", W)
        object.__setattr__(self, "P", P)
        if not 0.0 < self.forgetting <= 1.0:
            raise ValueError("forgetting must be in (0, 1]")
        if self.min_motion < 0.0:
            raise ValueError("min_motion must be >= 0")
        if self.kind not in ("correlation", "direct_inverse"):
            raise ValueError(f"unknown RLS kind {self.kind!r}")

    @property
    def n_features(self) -> int:
        return int(self.W.shape[0] if self.kind == "correlation" else self.W.shape[1])

    @property
    def n_joints(self) -> int:
        return int(self.W.shape[1] if self.kind == "correlation" else self.W.shape[0])

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict (lists and floats only)."""
        return {
            "kind": self.kind,
            "W": self.W.tolist(),
            "P": self.P.tolist(),
            "forgetting": float(self.forgetting),
            "min_motion": float(self.min_motion),
            "n_updates": int(self.n_updates),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RlsState:
        return cls(
            W=np.array(d["W"], dtype=float),
            P=np.array(d["P"], dtype=float),
            forgetting=float(d["forgetting"]),
            min_motion=float(d["min_motion"]),
            kind=str(d["kind"]),
            n_updates=int(d.get("n_updates", 0)),
        )


JacobianState = BroydenState | RlsState


def state_from_dict(d: dict[str, Any]) -> JacobianState:
    """Rebuild any estimator state from :meth:`to_dict` output, dispatching on ``d["kind"]``."""
    kind = d.get("kind")
    if kind == "broyden":
        return BroydenState.from_dict(d)
    if kind in ("correlation", "direct_inverse"):
        return RlsState.from_dict(d)
    raise ValueError(f"unknown Jacobian estimator kind {kind!r}")


# ---------------------------------------------------------------------------------------------------------------------
# Broyden (eq. 2.15)
# ---------------------------------------------------------------------------------------------------------------------


def init_broyden(
    n_features: int,
    n_joints: int,
    J0: Any = None,
    *,
    alpha: float = 1.0,
    min_motion: float = DEFAULT_MIN_MOTION,
    reg: float = 0.0,
) -> BroydenState:
    """Initial Broyden state; ``J0`` (``n_features x n_joints``) defaults to zeros (thesis: or the analytic J)."""
    J = np.zeros((n_features, n_joints)) if J0 is None else _frozen_array(J0, (n_features, n_joints), "J0")
    return BroydenState(J=J, alpha=alpha, min_motion=min_motion, reg=reg)


def update_broyden(state: BroydenState, dq: Any, de: Any) -> BroydenState:
    """Broyden rank-one update, thesis eq. 2.15::

        J <- J + alpha (de - J dq) dq^T / (dq^T dq + reg)

    Args:
        state: current state.
        dq: motor displacement, shape ``(n_joints,)``.
        de: observed feature displacement, shape ``(n_features,)``.

    Returns:
        The new state, or ``state`` itself when ``||dq|| < state.min_motion`` (small-motion guard).
    """
    dq = _vector(dq, state.n_joints, "dq")
    de = _vector(de, state.n_features, "de")
    denom = dq @ dq + state.reg
    if not np.linalg.norm(dq) >= state.min_motion or denom == 0.0:
        return state
    residual = de - state.J @ dq
    J = state.J + state.alpha * np.outer(residual, dq) / denom
    return BroydenState(
        J=J, alpha=state.alpha, min_motion=state.min_motion, reg=state.reg, n_updates=state.n_updates + 1
    )


# ---------------------------------------------------------------------------------------------------------------------
# Recursive least squares with forgetting (Correlation, Direct-inverse)
# ---------------------------------------------------------------------------------------------------------------------


def _init_rls(n_out: int, n_in: int, W0: Any, p0: float, forgetting: float, min_motion: float, kind: str) -> RlsState:
    if p0 <= 0.0:
        raise ValueError("p0 must be > 0")
    W = np.zeros((n_out, n_in)) if W0 is None else _frozen_array(W0, (n_out, n_in), "initial estimate")
    return RlsState(W=W, P=p0 * np.eye(n_in), forgetting=forgetting, min_motion=min_motion, kind=kind)


def _rls_step(state: RlsState, x: np.ndarray, y: np.ndarray) -> RlsState:
    """One exponentially-weighted RLS step on ``y ≈ W x`` (covariance form, Sherman-Morrison on R).

    Gain ``k = P x / (lambda + x^T P x)``; estimate ``W <- W + (y - W x) k^T``; covariance
    ``P <- (P - k x^T P) / lambda``.
    """
    lam = state.forgetting
    Px = state.P @ x
    k = Px / (lam + x @ Px)
    W = state.W + np.outer(y - state.W @ x, k)
    P = (state.P - np.outer(k, Px)) / lam
    P = 0.5 * (P + P.T)  # keep symmetric against round-off
    return RlsState(
        W=W, P=P, forgetting=lam, min_motion=state.min_motion, kind=state.kind, n_updates=state.n_updates + 1
    )


def init_correlation(
    n_features: int,
    n_joints: int,
    J0: Any = None,
    *,
    forgetting: float = 1.0,
    p0: float = 1e6,
    min_motion: float = DEFAULT_MIN_MOTION,
) -> RlsState:
    """Initial Correlation state: ``J = J0`` (default zeros), ``P = p0 I`` (``n_joints x n_joints``).

    ``p0`` is the prior variance: a large ``p0`` means a weak prior, so the estimate quickly becomes the batch LS fit.
    """
    return _init_rls(n_features, n_joints, J0, p0, forgetting, min_motion, "correlation")


def update_correlation(state: RlsState, dq: Any, de: Any) -> RlsState:
    """Correlation estimator (thesis section 2.4.2), implemented as recursive least squares with forgetting.

    The thesis minimises the exponentially weighted prediction error
    ``l = sum_i gamma^(t-i) ||de_i - J dq_i||^2`` with the solution ``J = Q R^+`` where
    ``Q <- gamma Q + de dq^T`` and ``R <- gamma R + dq dq^T``. Here the equivalent *covariance form* is implemented:
    ``P = R^{-1}`` is propagated with the Sherman-Morrison identity (no matrix inverse per step), shared by all
    feature rows of ``J``. With the initial ``P0 = p0 I`` and ``J0`` the recursion is exactly the minimiser of
    ``sum_i lambda^(t-i) ||de_i - J dq_i||^2 + (lambda^t / p0) ||J - J0||_F^2``, i.e. ``Q R^+`` plus a fading ridge
    prior that also keeps ``R`` invertible before the motion is exciting in all joint directions.

    Args:
        state: current state (``kind == "correlation"``).
        dq: motor displacement, shape ``(n_joints,)``.
        de: observed feature displacement, shape ``(n_features,)``.

    Returns:
        The new state, or ``state`` itself when ``||dq|| < state.min_motion``.
    """
    if state.kind != "correlation":
        raise ValueError(f"expected a correlation state, got {state.kind!r}")
    dq = _vector(dq, state.n_joints, "dq")
    de = _vector(de, state.n_features, "de")
    if not np.linalg.norm(dq) >= state.min_motion:
        return state
    return _rls_step(state, dq, de)


def init_direct_inverse(
    n_features: int,
    n_joints: int,
    H0: Any = None,
    *,
    forgetting: float = 1.0,
    p0: float = 1e6,
    min_motion: float = DEFAULT_MIN_MOTION,
) -> RlsState:
    """Initial Direct-inverse state: ``H = H0`` (``n_joints x n_features``, default zeros), ``P = p0 I``
    (``n_features x n_features``: the smaller information matrix the thesis mentions when features < joints)."""
    return _init_rls(n_joints, n_features, H0, p0, forgetting, min_motion, "direct_inverse")


def update_direct_inverse(state: RlsState, dq: Any, de: Any) -> RlsState:
    """Direct-inverse estimator (thesis section 2.4.2, after [Lapresté et al., 2004]; online form as in the thesis).

    Learns ``H ≈ J^+`` directly by minimising the *reconstruction* error
    ``l = sum_i gamma^(t-i) ||dq_i - H de_i||^2`` with the same RLS recursion as :func:`update_correlation`, the roles
    of ``dq`` and ``de`` swapped. The servo then needs no inversion (``dq = H de*``); but the null-space projectors of
    task sequencing need the direct map, which :func:`estimate` gets as ``pinv(H)`` (the thesis found this worse).

    The small-motion guard is on ``||dq||`` as for the other estimators (same signature, same meaning).
    """
    if state.kind != "direct_inverse":
        raise ValueError(f"expected a direct_inverse state, got {state.kind!r}")
    dq = _vector(dq, state.n_joints, "dq")
    de = _vector(de, state.n_features, "de")
    if not np.linalg.norm(dq) >= state.min_motion:
        return state
    return _rls_step(state, de, dq)


# ---------------------------------------------------------------------------------------------------------------------
# Common read-out
# ---------------------------------------------------------------------------------------------------------------------


def update(state: JacobianState, dq: Any, de: Any) -> JacobianState:
    """Dispatch to the ``update_*`` function matching ``state``."""
    if isinstance(state, BroydenState):
        return update_broyden(state, dq, de)
    if state.kind == "correlation":
        return update_correlation(state, dq, de)
    return update_direct_inverse(state, dq, de)


def estimate(state: JacobianState, rcond: float = 1e-10) -> np.ndarray:
    """Forward Jacobian ``J`` (``n_features x n_joints``): ``de ≈ J dq``. Direct-inverse returns ``pinv(H)``."""
    if isinstance(state, BroydenState):
        return state.J
    if state.kind == "correlation":
        return state.W
    return np.linalg.pinv(state.W, rcond=rcond)


def inverse(state: JacobianState, rcond: float = 1e-10) -> np.ndarray:
    """Inverse map ``H ≈ J^+`` (``n_joints x n_features``): ``dq ≈ H de``.

    Broyden and Correlation return the Moore-Penrose ``pinv(J)`` (eq. 2.17's ``J^+``); Direct-inverse returns its
    learned ``H`` without any inversion, which is the point of that estimator.
    """
    if isinstance(state, RlsState) and state.kind == "direct_inverse":
        return state.W
    return np.linalg.pinv(estimate(state), rcond=rcond)


def null_space_projector(J: Any, rcond: float = 1e-10) -> np.ndarray:
    """Orthogonal projector onto the null space of ``J``: ``P = I - J^+ J`` (thesis eq. 2.17).

    Args:
        J: Jacobian, shape ``(n_features, n_joints)``.
        rcond: relative cut-off for small singular values in ``pinv``.

    Returns:
        ``P``, shape ``(n_joints, n_joints)``, symmetric and idempotent, with ``J P = 0``.
    """
    J = np.asarray(J, dtype=float)
    if J.ndim != 2:
        raise ValueError(f"J must be 2-D, got shape {J.shape}")
    P = np.eye(J.shape[1]) - np.linalg.pinv(J, rcond=rcond) @ J
    return 0.5 * (P + P.T)


# ---------------------------------------------------------------------------------------------------------------------
# Thin classes
# ---------------------------------------------------------------------------------------------------------------------


@runtime_checkable
class JacobianEstimator(Protocol):
    """Common API: hyper-parameters live in the object, everything that changes lives in the returned state."""

    def init(self, n_features: int, n_joints: int, initial: Any = None) -> JacobianState: ...

    def update(self, state: JacobianState, dq: Any, de: Any) -> JacobianState: ...

    def estimate(self, state: JacobianState) -> np.ndarray: ...

    def inverse(self, state: JacobianState) -> np.ndarray: ...


class _Base:
    def update(self, state: JacobianState, dq: Any, de: Any) -> JacobianState:
        return update(state, dq, de)

    def estimate(self, state: JacobianState) -> np.ndarray:
        return estimate(state)

    def inverse(self, state: JacobianState) -> np.ndarray:
        return inverse(state)

    @staticmethod
    def from_dict(d: dict[str, Any]) -> JacobianState:
        return state_from_dict(d)


class Broyden(_Base):
    """Broyden estimator (eq. 2.15); ``initial`` is ``J0`` (``n_features x n_joints``)."""

    def __init__(self, alpha: float = 1.0, min_motion: float = DEFAULT_MIN_MOTION, reg: float = 0.0) -> None:
        self.alpha, self.min_motion, self.reg = alpha, min_motion, reg

    def init(self, n_features: int, n_joints: int, initial: Any = None) -> BroydenState:
        return init_broyden(n_features, n_joints, initial, alpha=self.alpha, min_motion=self.min_motion, reg=self.reg)


class Correlation(_Base):
    """Correlation estimator (RLS with forgetting on ``de ≈ J dq``); ``initial`` is ``J0``."""

    def __init__(self, forgetting: float = 1.0, p0: float = 1e6, min_motion: float = DEFAULT_MIN_MOTION) -> None:
        self.forgetting, self.p0, self.min_motion = forgetting, p0, min_motion

    def init(self, n_features: int, n_joints: int, initial: Any = None) -> RlsState:
        return init_correlation(
            n_features, n_joints, initial, forgetting=self.forgetting, p0=self.p0, min_motion=self.min_motion
        )


class DirectInverse(_Base):
    """Direct-inverse estimator (RLS with forgetting, ``dq ≈ H de``); ``initial`` is ``H0`` (n_joints x n_features)."""

    def __init__(self, forgetting: float = 1.0, p0: float = 1e6, min_motion: float = DEFAULT_MIN_MOTION) -> None:
        self.forgetting, self.p0, self.min_motion = forgetting, p0, min_motion

    def init(self, n_features: int, n_joints: int, initial: Any = None) -> RlsState:
        return init_direct_inverse(
            n_features, n_joints, initial, forgetting=self.forgetting, p0=self.p0, min_motion=self.min_motion
        )
