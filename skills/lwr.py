"""Locally weighted regression (LWR) of Lopes 2006, section 2.3.2, eqs. 2.7-2.14.

The map ``y = f(x)`` (eq. 2.7), ``x`` of shape ``(n_in,)`` and ``y`` of shape ``(n_out,)``, is approximated by
``M`` local affine models blended by Gaussian kernels.

* Kernel (eq. 2.8, with the conventional 1/2 and without the ``1/det W`` factor, which cancels in the normalised
  prediction because ``W`` is shared): ``K_j(x) = exp(-1/2 (x - mu_j)^T W (x - mu_j))``.
* Local model ``j``: ``y_j(x) = B_j^T xt_j`` with ``xt_j = [x - mu_j, 1]`` of shape ``(n_in + 1,)`` and
  ``B_j`` of shape ``(n_in + 1, n_out)``. Centring the input on the kernel centre is only a reparameterisation of
  the thesis' affine model ``B^T [x, 1]`` (same function class) and keeps ``R_j`` well conditioned.
* Recursive weighted least squares with forgetting factor ``lambda`` (eqs. 2.9, 2.11, 2.12), in the shapes used
  here: ``R_t = lambda R_{t-1} + K xt xt^T`` of shape ``(n_in + 1, n_in + 1)`` and
  ``Q_t = lambda Q_{t-1} + K xt y^T`` of shape ``(n_in + 1, n_out)``. The thesis writes ``B = Q R^+`` (eq. 2.10)
  with transposed ``Q``; with these shapes the same normal equations read ``B = R^+ Q``, solved here as
  ``B = (R + ridge * (tr R / (n_in + 1)) I)^{-1} Q``. The ridge is *relative* to the trace of ``R``, so ``B``
  does not change when forgetting scales ``R`` and ``Q`` by the same factor (kernels far from the data keep their
  model) and ``B`` of an exactly linear map is exact up to ``~ridge``.
* Prediction (eq. 2.13): ``y = sum_j K_j y_j(x) / sum_j K_j``.
* Derivative (eq. 2.14, re-derived): with ``p_j = K_j / sum_l K_l``, ``A_j = B_j[:n_in]^T`` (``n_out x n_in``)
  and ``dK_j/dx = -K_j W (x - mu_j)``,
  ``dy/dx = sum_j p_j [A_j - (y_j(x) - y(x)) (x - mu_j)^T W]``, shape ``(n_out, n_in)``.
* Kernel creation: a new kernel is centred at ``x`` when the Mahalanobis distance in the kernel metric,
  ``sqrt((x - mu_j)^T W (x - mu_j))``, exceeds ``threshold`` for every existing centre (equivalently every
  ``K_j(x) < exp(-threshold^2 / 2)``). Using the metric ``W`` makes the threshold a number of kernel widths,
  independent of the units of each input. No kernel is created once ``max_kernels`` is reached.

Kernel weights are evaluated in log space and shifted by their maximum before normalising, so predictions far
from every centre (where all ``K_j`` underflow) fall back smoothly to the nearest kernels instead of dividing
0 by 0. With no kernel at all, ``predict`` returns zeros and ``jacobian`` a zero matrix.

Units are those of the caller's ``x`` and ``y``; ``width`` is in units of ``x`` (``W = diag(1 / width^2)``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["LWR", "LwrState", "from_dict", "init", "jacobian", "predict", "to_dict", "update"]

_TINY = np.finfo(float).tiny


@dataclass(frozen=True)
class LwrState:
    """Explicit, serialisable LWR state. ``M`` is the current number of kernels, ``d = n_in + 1``.

    centres: (M, n_in) kernel centres ``mu_j``.
    R: (M, d, d) forgetting-weighted input moments per kernel (eq. 2.11/2.12).
    Q: (M, d, n_out) forgetting-weighted input/output moments per kernel (eq. 2.11/2.12).
    B: (M, d, n_out) local regression matrices, a cache of eq. 2.10 recomputed by ``update``.
    W: (n_in, n_in) shared kernel metric (symmetric positive definite).
    forgetting: lambda in (0, 1]; threshold: kernel-creation distance in the metric W (kernel widths);
    ridge: relative Tikhonov term for solving eq. 2.10; max_kernels: cap on M; n_samples: samples seen.
    """

    centres: np.ndarray
    R: np.ndarray
    Q: np.ndarray
    B: np.ndarray
    W: np.ndarray
    forgetting: float
    threshold: float
    ridge: float
    max_kernels: int
    n_samples: int

    @property
    def n_in(self) -> int:
        return int(self.W.shape[0])

    @property
    def n_out(self) -> int:
        return int(self.Q.shape[2])

    @property
    def n_kernels(self) -> int:
        return int(self.centres.shape[0])

    def to_dict(self) -> dict[str, Any]:
        return to_dict(self)

    @staticmethod
    def from_dict(d: dict[str, Any]) -> LwrState:
        return from_dict(d)


def _metric(width: float | np.ndarray, n_in: int) -> np.ndarray:
    w = np.broadcast_to(np.asarray(width, dtype=float), (n_in,))
    if np.any(w <= 0):
        raise ValueError("width must be positive")
    return np.diag(1.0 / w**2)


def init(
    n_in: int,
    n_out: int,
    *,
    width: float | np.ndarray,
    threshold: float,
    forgetting: float = 0.999,
    ridge: float = 1e-10,
    max_kernels: int = 1000,
    W: np.ndarray | None = None,
) -> LwrState:
    """Empty model. ``width``: kernel standard deviation per input (scalar or ``(n_in,)``, units of x), giving
    ``W = diag(1/width^2)``; pass ``W`` (``(n_in, n_in)``) to override. ``threshold``: creation distance in W."""
    if not 0.0 < forgetting <= 1.0:
        raise ValueError("forgetting must be in (0, 1]")
    metric = _metric(width, n_in) if W is None else np.array(W, dtype=float).reshape(n_in, n_in)
    d = n_in + 1
    return LwrState(
        centres=np.zeros((0, n_in)),
        R=np.zeros((0, d, d)),
        Q=np.zeros((0, d, n_out)),
        B=np.zeros((0, d, n_out)),
        W=metric,
        forgetting=float(forgetting),
        threshold=float(threshold),
        ridge=float(ridge),
        max_kernels=int(max_kernels),
        n_samples=0,
    )


def _solve(R: np.ndarray, Q: np.ndarray, ridge: float) -> np.ndarray:
    """Eq. 2.10 for a stack of kernels: (M, d, d), (M, d, n_out) -> B (M, d, n_out)."""
    d = R.shape[-1]
    lam = ridge * np.trace(R, axis1=1, axis2=2) / d + _TINY
    return np.linalg.solve(R + lam[:, None, None] * np.eye(d), Q)


def _sq_dist(state: LwrState, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x (N, n_in) -> diff (N, M, n_in), squared Mahalanobis distance (N, M)."""
    diff = x[:, None, :] - state.centres[None, :, :]
    return diff, np.einsum("nmi,ij,nmj->nm", diff, state.W, diff)


def update(state: LwrState, x: np.ndarray, y: np.ndarray) -> LwrState:
    """One sample (eqs. 2.11-2.12, then 2.10): x (n_in,), y (n_out,) -> new state; may add a kernel at x."""
    x = np.asarray(x, dtype=float).reshape(state.n_in)
    y = np.asarray(y, dtype=float).reshape(state.n_out)
    centres, R, Q = state.centres, state.R, state.Q
    _, d2 = _sq_dist(state, x[None])
    d2 = d2[0]
    if state.n_kernels < state.max_kernels and (d2.size == 0 or np.min(d2) > state.threshold**2):
        dim = state.n_in + 1
        centres = np.vstack([centres, x[None]])
        R = np.concatenate([R, np.zeros((1, dim, dim))])
        Q = np.concatenate([Q, np.zeros((1, dim, state.n_out))])
        d2 = np.append(d2, 0.0)
    K = np.exp(-0.5 * d2)  # (M,)
    xt = np.concatenate([x[None, :] - centres, np.ones((centres.shape[0], 1))], axis=1)  # (M, d)
    lam = state.forgetting
    R = lam * R + K[:, None, None] * xt[:, :, None] * xt[:, None, :]
    Q = lam * Q + K[:, None, None] * xt[:, :, None] * y[None, None, :]
    return dataclasses.replace(
        state, centres=centres, R=R, Q=Q, B=_solve(R, Q, state.ridge), n_samples=state.n_samples + 1
    )


def _blend(state: LwrState, x: np.ndarray):
    """x (N, n_in) -> normalised weights p (N, M), diff (N, M, n_in), local predictions yj (N, M, n_out)."""
    diff, d2 = _sq_dist(state, x)
    logk = -0.5 * d2
    w = np.exp(logk - logk.max(axis=1, keepdims=True))
    p = w / w.sum(axis=1, keepdims=True)
    yj = np.einsum("nmi,mio->nmo", diff, state.B[:, :-1, :]) + state.B[None, :, -1, :]
    return p, diff, yj


def predict(state: LwrState, x: np.ndarray) -> np.ndarray:
    """Eq. 2.13. x (n_in,) -> y (n_out,), or a batch x (N, n_in) -> y (N, n_out)."""
    x = np.asarray(x, dtype=float)
    xb = np.atleast_2d(x).reshape(-1, state.n_in)
    if state.n_kernels == 0:
        out = np.zeros((xb.shape[0], state.n_out))
    else:
        p, _, yj = _blend(state, xb)
        out = np.einsum("nm,nmo->no", p, yj)
    return out[0] if x.ndim == 1 else out


def jacobian(state: LwrState, x: np.ndarray) -> np.ndarray:
    """Eq. 2.14 (re-derived, see module docstring). x (n_in,) -> dy/dx (n_out, n_in); batch (N, n_in) ->
    (N, n_out, n_in)."""
    x = np.asarray(x, dtype=float)
    xb = np.atleast_2d(x).reshape(-1, state.n_in)
    if state.n_kernels == 0:
        out = np.zeros((xb.shape[0], state.n_out, state.n_in))
    else:
        p, diff, yj = _blend(state, xb)
        yhat = np.einsum("nm,nmo->no", p, yj)
        A = np.transpose(state.B[:, :-1, :], (0, 2, 1))  # (M, n_out, n_in)
        lin = np.einsum("nm,moi->noi", p, A)
        dlogk = -diff @ state.W  # (N, M, n_in), d log K_j / dx (W symmetric)
        corr = np.einsum("nm,nmo,nmi->noi", p, yj - yhat[:, None, :], dlogk)
        out = lin + corr
    return out[0] if x.ndim == 1 else out


def to_dict(state: LwrState) -> dict[str, Any]:
    """JSON-ready dict (lists and scalars); floats round-trip exactly through ``json``."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(state):
        v = getattr(state, f.name)
        out[f.name] = v.tolist() if isinstance(v, np.ndarray) else v
    out["n_in"], out["n_out"] = state.n_in, state.n_out
    return out


def from_dict(d: dict[str, Any]) -> LwrState:
    n_in, n_out = int(d["n_in"]), int(d["n_out"])
    dim = n_in + 1
    return LwrState(
        centres=np.array(d["centres"], dtype=float).reshape(-1, n_in),
        R=np.array(d["R"], dtype=float).reshape(-1, dim, dim),
        Q=np.array(d["Q"], dtype=float).reshape(-1, dim, n_out),
        B=np.array(d["B"], dtype=float).reshape(-1, dim, n_out),
        W=np.array(d["W"], dtype=float).reshape(n_in, n_in),
        forgetting=float(d["forgetting"]),
        threshold=float(d["threshold"]),
        ridge=float(d["ridge"]),
        max_kernels=int(d["max_kernels"]),
        n_samples=int(d["n_samples"]),
    )


class LWR:
    """Thin stateful wrapper over the pure functions; ``self.state`` is the whole model."""

    def __init__(self, n_in: int, n_out: int, **kwargs: Any) -> None:
        self.state = init(n_in, n_out, **kwargs)

    @classmethod
    def from_state(cls, state: LwrState) -> LWR:
        obj = cls.__new__(cls)
        obj.state = state
        return obj

    def update(self, x: np.ndarray, y: np.ndarray) -> LWR:
        self.state = update(self.state, x, y)
        return self

    def fit(self, X: np.ndarray, Y: np.ndarray) -> LWR:
        """Sequential updates over rows of X (N, n_in) and Y (N, n_out)."""
        for x, y in zip(np.asarray(X), np.asarray(Y), strict=True):
            self.state = update(self.state, x, y)
        return self

    def predict(self, x: np.ndarray) -> np.ndarray:
        return predict(self.state, x)

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        return jacobian(self.state, x)

    @property
    def n_kernels(self) -> int:
        return self.state.n_kernels

    def to_dict(self) -> dict[str, Any]:
        return to_dict(self.state)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LWR:
        return cls.from_state(from_dict(d))
