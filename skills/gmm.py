"""Adaptive Gaussian mixture: the likelihood model of Lopes 2006, section 3.2.3 ("Estimating the likelihood function").

The density of ``D``-dimensional feature vectors is a mixture ``p(x) = sum_j pi_j N(x; mu_j, C_j)`` of ``K``
full-covariance Gaussian kernels, fitted to data by EM. As in the thesis (after Vlassis and Likas 1999 and
Baggenstoss 2002) the number of kernels adapts: a kernel whose data are not Gaussian (total *kurtosis* away from 0)
is split, two kernels that explain each other's data almost as well as their own (*closeness*) are merged.

State: :class:`GMMState`, frozen, JSON-safe through :meth:`GMMState.to_dict` / :meth:`GMMState.from_dict`:
``weights`` (K,), ``means`` (K, D), ``covariances`` (K, D, D), in the units of the caller's ``x`` (squared for the
covariances). Functions over it (``X`` of shape (N, D)):

* :func:`component_log_pdf` (N, K): ``log N(x_n; mu_j, C_j)``; :func:`log_likelihood` (N,): ``log p(x_n)``;
  :func:`responsibilities` (N, K): ``p(j | x_n)``; :func:`hard_assign` (N,): ``argmax_j p(j | x_n)``.
* :func:`kurtosis` (K,): the total kurtosis of each kernel (below), :func:`kurtosis_se` (K,) its standard error
  for Gaussian data, :func:`kurtosis_axes` (K, D) the axis it is measured along.
* :func:`closeness` (K, K): the log closeness of each pair of kernels per point (below).
* :func:`split_kernel`, :func:`merge_kernels`: one split or merge (K + 1 or K - 1 kernels); :func:`bic`.
* :func:`convolve`: the mixture of a noisy measurement of a point drawn from it (each covariance plus the noise's).
* :func:`fit_adaptive`: the split/merge EM loop; :class:`AdaptiveGMM` is a thin class over it.

**EM** is scikit-learn's ``GaussianMixture`` (full covariances, fixed ``random_state``): the first fit is
initialised by k-means, every refit after a split, merge or drop from the current kernels. Its ``reg_covar`` (added
to every covariance's diagonal, so that a kernel on degenerate data, e.g. points on a line or duplicated points,
keeps a finite density) is ``reg`` times the mean per-dimension variance of ``X`` (``reg`` itself when ``X`` does not
vary): ``reg`` is relative, so it does not depend on the units of the features. The split axes (principal axes of
the kernels' covariances) do depend on the features' relative scales, as in PCA, and the per-axis kurtosis below
finds a bimodal direction when it is a principal axis of the kernel. Standardising each feature can hide it: two
unit Gaussians 4 standard deviations apart in 2-D, standardised, have an isotropic covariance whose principal axes
are arbitrary (measured: fitted with one kernel, against two without standardising).

**Kurtosis** (the thesis' ``K = int ((x - mu_j) / sigma_j)^4 p(j|x) / pi_j p(x) dx - 3``). The integral over
``p(x) dx`` is the sample mean, and ``p(j|x) / pi_j`` becomes the weights ``w_n = r_nj / sum_n r_nj`` (the
responsibilities, normalised; equal to ``r_nj / (N pi_j)`` at an EM fixed point). For multivariate data the kernel
is whitened along its principal axes: with the kernel's weighted mean ``m`` and covariance ``S = V diag(lambda)
V^T``, ``z_ni = v_i^T (x_n - m) / sqrt(lambda_i)``, the per-axis kurtosis is ``k_i = sum_n w_n z_ni^4 - 3`` and
**the kernel's kurtosis is the** ``k_i`` **of largest magnitude** (signed), measured along the axis ``v_i``
(:func:`kurtosis_axes`) along which a split then cuts the kernel. In 1-D this *is* the thesis' formula. Why not the
two other usual choices, measured on three clusters 10 standard deviations apart fitted from one kernel in 5-D:
Mardia's multivariate kurtosis ``sum_n w_n |z_n|^4 - d (d + 2)`` keeps the 1-D excess ``k`` of a kernel bimodal
along one direction undiluted, but its sampling noise ``sqrt(8 d (d + 2) / n)`` grows with ``d`` (about 1 for
``d = 5, n = 300``), so that it could not tell a kernel spanning two of the clusters (``k = -1.85``) from a
Gaussian and the fit stopped at 2 kernels; the mean of the ``k_i`` over the axes dilutes ``k`` to ``k / d``. Along
one axis the noise is ``sqrt(24 / n)`` whatever ``d`` (0.28 for ``n = 300``). Three details make it usable as a
split test on finite, possibly degenerate data:

* ``m`` and ``S`` are the weighted sample moments of the data (the kernel's own ``mu_j`` and ``C_j`` at an EM fixed
  point, less the regularisation), and only the ``d <= D`` principal axes of ``S`` whose variance exceeds ``floor``
  (in :func:`fit_adaptive`: ``reg_covar``), ``1e-9`` times the largest and rounding errors count: points on a line
  in 3-D are a 1-D Gaussian, not a "non-Gaussian" 3-D one; a kernel on a single point has ``d = 0`` and kurtosis 0.
* the finite-sample bias is removed: ``k_i = sum_n w_n z_ni^4 - 3 (n - 1) / (n + 1)`` (the expectation for ``n``
  Gaussian samples), ``n = (sum_n r_nj)^2 / sum_n r_nj^2`` the effective number of points of the kernel; for large
  ``n`` this is the thesis' ``- 3``.
* its standard error for Gaussian data, ``sqrt(24 n (n - 2) (n - 3) / ((n + 1)^2 (n + 3) (n + 5)))`` (about
  ``sqrt(24 / n)``), is :func:`kurtosis_se`.

**Closeness** (the thesis' ``d(p1, p2)``). ``X_i`` are the points hard-assigned to kernel ``i`` and ``p_i`` its
Gaussian density (without the weight ``pi_i``); in log form and divided by ``|X_1| + |X_2|``, so that a threshold
does not depend on how many points there are::

    c(1, 2) = [ sum_{X_1} (log p_2 - log p_1) + sum_{X_2} (log p_1 - log p_2) ] / (|X_1| + |X_2|)   [nats / point]

``c <= 0`` in practice (each kernel explains its own points best), ``0`` for identical kernels (the diagonal),
``-inf`` for a pair without any point. Its expectation is minus a symmetrised Kullback-Leibler divergence (between
the kernels restricted to their own points): two unit Gaussians ``s`` standard deviations apart, one kernel each,
give about ``-s^2 / 2`` (measured in 1-4 D with 200 points each: about -2.2 to -3.4 at ``s = 2``, -4.3 to -5.6 at
3, -8 to -9 at 4, -12 to -15 at 5). Kernels that EM fits to pieces of *one* Gaussian look more distinct than one
might expect, because hard assignment cuts the Gaussian into pieces each kernel fits best: measured about -1 to -3
for 2-6 kernels in 1-2 D, down to about -5 in 2-D merge sequences, and, overfitted, -3 to -8 in 4-8 D with 400
points.

**The loop** (:func:`fit_adaptive`): EM with ``k_init`` kernels, then repeatedly (at most ``max_iter`` times)

1. *drop* (after every EM fit): kernels with fewer than ``min_points`` hard-assigned points are removed (never the
   last) and EM refits;
2. *merge*: if ``K > k_min`` and the closest pair has ``c > merge_threshold`` (the thesis' criterion), it is
   replaced by its moment-matched merge (``pi = pi_1 + pi_2``, ``mu = (pi_1 mu_1 + pi_2 mu_2) / pi``,
   ``C = sum_i pi_i (C_i + (mu_i - mu)(mu_i - mu)^T) / pi``) and EM refits. Failing that, the ``K`` closest pairs
   are tried in order and the first whose merge (refitted) lowers :func:`bic` is made. This second route is not in
   the thesis; without it the loop often stopped above 2 kernels when started from 6 on two unit Gaussians 8 or 12
   standard deviations apart (it reached 2 in 4 and 6 runs of 10 in 2-D, in 2 and 0 of 10 in 4-D; with it, in all
   40): the closeness of a narrow kernel lying inside a broad one, both on the same Gaussian, is very
   low (-11 and lower, measured), because the narrow kernel explains the broad one's points badly;
3. else *split*: among the kernels with at least ``2 min_points`` effective points whose kurtosis is both large
   (``|K_j| > split_threshold``) and significant (``|K_j| > split_z * kurtosis_se``), if ``K < k_max``, the one with
   the largest ``|K_j|`` is split (:func:`split_kernel`) along the principal axis ``v`` of its kurtosis, with
   ``lambda = v^T C_j v`` (the eigenvalue of ``C_j`` on that axis): two kernels of weight ``pi_j / 2`` at
   ``mu_j +- sqrt(lambda) v`` with covariance ``C_j - 3/4 lambda v v^T`` (the standard deviation along ``v``
   halved), and EM refits;
4. else stop. The two criteria may disagree (a kernel non-Gaussian enough to split into two kernels close enough
   to merge): an operation that would bring the model back to a number of kernels already visited is made only if
   it lowers :func:`bic`; a merge refused so is followed by the split test, a split refused so ends the loop.

Default thresholds (the thesis gives none):

* ``split_threshold = 0.5``: between the excess kurtosis of two unit Gaussians 2 standard deviations apart (-0.5,
  a unimodal mixture) and that of two 3 apart (-0.96), of a uniform (-1.2) or of a Laplace (+3).
* ``split_z = 3``: on one axis a Gaussian kernel passes by chance about 0.3 % of the time (measured: no split on
  Gaussian samples in 4-15 D with 60-400 points, 20 seeds each).
* ``merge_threshold = -6`` nats per point: merges pieces of one Gaussian in low dimensions (-1 to -5, above) and
  2- to 3-sigma mixtures (where BIC then arbitrates against the kurtosis), keeps clusters 4 or more standard
  deviations apart (-8 and lower). Measured on two unit Gaussians in 2-D (200 points each, from 1 kernel): 1
  kernel at 2 standard deviations apart, 2 from 3 apart.
* ``reg = 1e-3`` (relative to the data's mean per-dimension variance), ``min_points = 5``, ``k_max = 10``.

Everything is deterministic given ``seed``.
"""

from __future__ import annotations

import inspect
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import logsumexp
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture

__all__ = [
    "AdaptiveGMM",
    "GMMState",
    "bic",
    "closeness",
    "component_log_pdf",
    "fit_adaptive",
    "hard_assign",
    "kurtosis",
    "kurtosis_axes",
    "kurtosis_se",
    "log_likelihood",
    "merge_kernels",
    "n_parameters",
    "responsibilities",
    "split_kernel",
]

SPLIT_THRESHOLD = 0.5
"""Default ``|K_j|`` above which a kernel is non-Gaussian enough to split (excess kurtosis, dimensionless)."""
SPLIT_Z = 3.0
"""Default significance of a split: ``|K_j|`` must also exceed this many standard errors (:func:`kurtosis_se`)."""
MERGE_THRESHOLD = -6.0
"""Default log closeness (nats per point) above which two kernels merge."""
REG = 1e-3
"""Default covariance regularisation, relative to the mean per-dimension variance of the data."""
MIN_POINTS = 5
"""Default least number of hard-assigned points a kernel keeps (fewer: dropped)."""

_EPS = float(np.finfo(float).eps)
_EIG_RTOL = 1e-9  # principal directions below this fraction of the largest variance are not data


@dataclass(frozen=True, eq=False)
class GMMState:
    """A Gaussian mixture: ``weights`` (K,) summing to 1, ``means`` (K, D), ``covariances`` (K, D, D) symmetric
    positive definite. The arrays are copied and read-only."""

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray

    def __post_init__(self) -> None:
        w = np.array(self.weights, dtype=float).reshape(-1)
        k = w.shape[0]
        m = np.array(self.means, dtype=float)
        if m.ndim != 2 or m.shape[0] != k:
            raise ValueError(f"means must be (K, D) with K = {k}, got shape {m.shape}")
        d = m.shape[1]
        c = np.array(self.covariances, dtype=float)
        if c.shape != (k, d, d):
            raise ValueError(f"covariances must be {(k, d, d)}, got shape {c.shape}")
        if k == 0:
            raise ValueError("a mixture needs at least one kernel")
        if np.any(~np.isfinite(w)) or np.any(w < 0) or not np.isclose(w.sum(), 1.0, atol=1e-6):
            raise ValueError(f"weights must be non-negative and sum to 1, got {w.tolist()}")
        for name, a in (("weights", w), ("means", m), ("covariances", c)):
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GMMState):
            return NotImplemented
        return all(np.array_equal(getattr(self, f), getattr(other, f)) for f in ("weights", "means", "covariances"))

    __hash__ = None  # type: ignore[assignment]

    @property
    def n_kernels(self) -> int:
        return int(self.weights.shape[0])

    @property
    def dim(self) -> int:
        return int(self.means.shape[1])

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe: ``{"weights": [...], "means": [[...]], "covariances": [[[...]]]}``; floats round-trip exactly
        through ``json``."""
        return {"weights": self.weights.tolist(), "means": self.means.tolist(),
                "covariances": self.covariances.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GMMState:
        means = np.array(d["means"], dtype=float)
        dim = means.shape[1] if means.ndim == 2 else 0
        return cls(weights=np.array(d["weights"], dtype=float),
                   means=means.reshape(-1, dim),
                   covariances=np.array(d["covariances"], dtype=float).reshape(-1, dim, dim))


def _as_data(X: np.ndarray, dim: int | None = None) -> np.ndarray:
    X = np.asarray(X, dtype=float)
    if X.ndim == 1:
        X = X.reshape(-1, 1) if dim in (None, 1) else X.reshape(1, -1)
    if X.ndim != 2 or (dim is not None and X.shape[1] != dim):
        raise ValueError(f"X must be (N, {dim if dim is not None else 'D'}), got shape {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ValueError("X must be finite")
    return X


def component_log_pdf(state: GMMState, X: np.ndarray) -> np.ndarray:
    """``log N(x_n; mu_j, C_j)`` for X (N, D): shape (N, K)."""
    X = _as_data(X, state.dim)
    out = np.empty((X.shape[0], state.n_kernels))
    d = state.dim
    for j in range(state.n_kernels):
        L = np.linalg.cholesky(state.covariances[j])
        z = np.linalg.solve(L, (X - state.means[j]).T)  # (D, N)
        logdet = 2.0 * np.sum(np.log(np.diag(L)))
        out[:, j] = -0.5 * (np.sum(z * z, axis=0) + logdet + d * np.log(2.0 * np.pi))
    return out


def _weighted_log_pdf(state: GMMState, X: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return component_log_pdf(state, X) + np.log(state.weights)[None, :]


def log_likelihood(state: GMMState, X: np.ndarray) -> np.ndarray:
    """``log p(x_n) = log sum_j pi_j N(x_n; mu_j, C_j)`` for X (N, D): shape (N,)."""
    return logsumexp(_weighted_log_pdf(state, X), axis=1)


def responsibilities(state: GMMState, X: np.ndarray) -> np.ndarray:
    """``p(j | x_n)`` for X (N, D): shape (N, K), rows summing to 1."""
    lw = _weighted_log_pdf(state, X)
    return np.exp(lw - logsumexp(lw, axis=1, keepdims=True))


def hard_assign(state: GMMState, X: np.ndarray) -> np.ndarray:
    """The kernel that explains each point best, ``argmax_j p(j | x_n)``: shape (N,), ints."""
    return np.argmax(_weighted_log_pdf(state, X), axis=1)


def _gaussian_b2(n: float) -> tuple[float, float]:
    """Mean and standard deviation of the sample kurtosis ``b2 = m4 / m2^2`` of ``n`` Gaussian samples (exact)."""
    mean = 3.0 * (n - 1.0) / (n + 1.0)
    if n <= 3.0:
        return mean, np.inf
    var = 24.0 * n * (n - 2.0) * (n - 3.0) / ((n + 1.0) ** 2 * (n + 3.0) * (n + 5.0))
    return mean, float(np.sqrt(var))


def _kurtosis_stats(X: np.ndarray, resp: np.ndarray, floor: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per kernel: kurtosis (K,), its Gaussian standard error (K,), effective points (K,), axis (K, D)."""
    k, dim = resp.shape[1], X.shape[1]
    kurt, se, n_eff = np.zeros(k), np.full(k, np.inf), np.zeros(k)
    axes = np.zeros((k, dim))
    for j in range(k):
        r = resp[:, j]
        total = r.sum()
        if total <= 0.0:
            continue
        n = total**2 / np.sum(r * r)
        n_eff[j] = n
        w = r / total
        m = w @ X
        diff = X - m
        S = (diff * w[:, None]).T @ diff
        lam, V = np.linalg.eigh((S + S.T) / 2.0)
        axes[j] = V[:, -1]
        rounding = (1e3 * _EPS * max(1.0, float(np.max(np.abs(m))))) ** 2  # variance of rounding errors only
        keep = np.flatnonzero(lam > max(floor, _EIG_RTOL * max(lam.max(), 0.0), rounding))
        if keep.size == 0:
            continue
        z = diff @ V[:, keep] / np.sqrt(lam[keep])  # (N, d): whitened coordinates along the principal axes
        mean, sd = _gaussian_b2(n)
        per_axis = w @ z**4 - mean  # (d,)
        best = int(np.argmax(np.abs(per_axis)))
        kurt[j], se[j], axes[j] = per_axis[best], sd, V[:, keep[best]]
    return kurt, se, n_eff, axes


def kurtosis(state: GMMState, X: np.ndarray, floor: float = 0.0) -> np.ndarray:
    """Total kurtosis of each kernel on X (N, D): shape (K,), dimensionless, about 0 for Gaussian data (see the
    module docstring: the responsibility-weighted, bias-corrected excess kurtosis along the kernel's principal
    axis where it is largest in magnitude, among the axes whose variance exceeds ``floor``, in units of x squared).
    A kernel with no point, or no spread, has kurtosis 0."""
    X = _as_data(X, state.dim)
    return _kurtosis_stats(X, responsibilities(state, X), floor)[0]


def kurtosis_se(state: GMMState, X: np.ndarray, floor: float = 0.0) -> np.ndarray:
    """Standard error of :func:`kurtosis` on one axis for Gaussian data, ``~ sqrt(24 / n)`` (exact for ``n``
    effective points): shape (K,) (``inf`` for a kernel with no spread or at most 3 points)."""
    X = _as_data(X, state.dim)
    return _kurtosis_stats(X, responsibilities(state, X), floor)[1]


def kurtosis_axes(state: GMMState, X: np.ndarray, floor: float = 0.0) -> np.ndarray:
    """The unit principal axis of each kernel along which :func:`kurtosis` was measured: shape (K, D) (the
    largest-variance axis for a kernel with kurtosis 0 by lack of data)."""
    X = _as_data(X, state.dim)
    return _kurtosis_stats(X, responsibilities(state, X), floor)[3]


def closeness(state: GMMState, X: np.ndarray) -> np.ndarray:
    """The thesis' closeness ``log d(p_i, p_j)`` of every pair of kernels, per point of ``X_i`` and ``X_j`` (nats
    per point; see the module docstring): shape (K, K), symmetric, 0 on the diagonal, ``-inf`` for a pair with no
    hard-assigned point."""
    X = _as_data(X, state.dim)
    logp = component_log_pdf(state, X)
    labels = hard_assign(state, X)
    k = state.n_kernels
    onehot = labels[:, None] == np.arange(k)[None, :]  # (N, K)
    # own[i] = sum_{X_i} log p_i; cross[i, j] = sum_{X_i} log p_j
    cross = onehot.T.astype(float) @ logp  # (K, K)
    own = np.diag(cross)
    counts = onehot.sum(axis=0).astype(float)
    num = cross + cross.T - own[:, None] - own[None, :]
    den = counts[:, None] + counts[None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(den > 0, num / np.where(den > 0, den, 1.0), -np.inf)
    np.fill_diagonal(out, 0.0)
    return out


def split_kernel(state: GMMState, j: int, axis: np.ndarray | None = None) -> GMMState:
    """Kernel ``j`` split along ``axis`` (default: its principal axis, the largest-variance eigenvector of ``C_j``),
    a vector ``v`` of shape (D,) normalised here, with ``lambda = v^T C_j v``: two kernels of weight ``pi_j / 2`` at
    ``mu_j +- sqrt(lambda) v`` with covariance ``P C_j P``, ``P = I - v v^T / 2`` (the standard deviation along
    ``v`` halved; ``C_j - 3/4 lambda v v^T`` when ``v`` is an eigenvector). The others are unchanged; K + 1
    kernels, the children last."""
    C = state.covariances[j]
    if axis is None:
        v = np.linalg.eigh(C)[1][:, -1]
    else:
        v = np.asarray(axis, dtype=float).reshape(state.dim)
        if not np.linalg.norm(v) > 0.0:
            raise ValueError("the split axis must be non-zero")
        v = v / np.linalg.norm(v)
    lam = float(v @ C @ v)
    offset = np.sqrt(max(lam, 0.0)) * v
    P = np.eye(state.dim) - 0.5 * np.outer(v, v)
    cov = P @ C @ P
    cov = (cov + cov.T) / 2.0
    keep = [i for i in range(state.n_kernels) if i != j]
    w = state.weights[j] / 2.0
    return GMMState(
        weights=np.concatenate([state.weights[keep], [w, w]]),
        means=np.concatenate([state.means[keep], [state.means[j] + offset, state.means[j] - offset]]),
        covariances=np.concatenate([state.covariances[keep], [cov, cov]]),
    )


def convolve(state: GMMState, noise_cov: np.ndarray) -> GMMState:
    """The density of ``x + e`` for ``x`` from ``state`` and ``e ~ N(0, noise_cov)`` independent of it: the same
    kernels, each covariance plus ``noise_cov`` ((D, D), or (D,) for a diagonal of variances, in the features'
    units squared). The likelihood of a feature measured with a known error (the motor features read off an image
    by a map with a known held-out error)."""
    n = np.asarray(noise_cov, dtype=float)
    n = np.diag(n) if n.ndim == 1 else n
    if n.shape != (state.dim, state.dim) or not np.allclose(n, n.T) or np.any(np.linalg.eigvalsh(n) < 0):
        raise ValueError(f"noise covariance must be symmetric positive semi-definite {(state.dim,) * 2}, "
                         f"got shape {n.shape}")
    return GMMState(weights=state.weights, means=state.means, covariances=state.covariances + n[None])


def merge_kernels(state: GMMState, i: int, j: int) -> GMMState:
    """Kernels ``i`` and ``j`` replaced by their moment-matched merge (last); K - 1 kernels."""
    if i == j:
        raise ValueError("cannot merge a kernel with itself")
    wi, wj = state.weights[i], state.weights[j]
    w = wi + wj
    a, b = (wi / w, wj / w) if w > 0 else (0.5, 0.5)
    mu = a * state.means[i] + b * state.means[j]
    di, dj = state.means[i] - mu, state.means[j] - mu
    cov = a * (state.covariances[i] + np.outer(di, di)) + b * (state.covariances[j] + np.outer(dj, dj))
    keep = [k for k in range(state.n_kernels) if k not in (i, j)]
    return GMMState(
        weights=np.concatenate([state.weights[keep], [w]]),
        means=np.concatenate([state.means[keep], [mu]]),
        covariances=np.concatenate([state.covariances[keep], [(cov + cov.T) / 2.0]]),
    )


def _drop(state: GMMState, keep: np.ndarray) -> GMMState:
    w = state.weights[keep]
    w = w / w.sum() if w.sum() > 0 else np.full(w.shape, 1.0 / w.shape[0])
    return GMMState(weights=w, means=state.means[keep], covariances=state.covariances[keep])


def _reg_covar(X: np.ndarray, reg: float) -> float:
    """``reg`` times the mean per-dimension variance of X (``reg`` itself when X does not vary)."""
    var = float(np.mean(np.var(X, axis=0)))
    return reg * var if var > 1e3 * _EPS * max(1.0, float(np.max(np.abs(X)))) ** 2 else reg


def _em(X: np.ndarray, k: int, reg_covar: float, seed: int, init: GMMState | None, em_iter: int) -> GMMState:
    """One EM fit with scikit-learn: k-means initialisation when ``init`` is None, else from ``init``'s kernels."""
    kwargs: dict[str, Any] = {}
    if init is not None:
        k = init.n_kernels
        cov = init.covariances + reg_covar * np.eye(init.dim)[None]
        kwargs = {"weights_init": init.weights, "means_init": init.means,
                  "precisions_init": np.linalg.inv(cov)}
    gm = GaussianMixture(n_components=k, covariance_type="full", reg_covar=reg_covar, random_state=seed,
                         max_iter=em_iter, tol=1e-6, n_init=1, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gm.fit(X)
    w = np.clip(gm.weights_, 0.0, None)
    return GMMState(weights=w / w.sum(), means=gm.means_, covariances=gm.covariances_)


def _prune(state: GMMState, X: np.ndarray, min_points: int, refit: Any) -> GMMState:
    """Drop kernels with fewer than ``min_points`` hard-assigned points (never the last), refit, until none."""
    for _ in range(state.n_kernels):
        counts = np.bincount(hard_assign(state, X), minlength=state.n_kernels)
        small = counts < min_points
        if not small.any() or state.n_kernels == 1:
            return state
        keep = np.flatnonzero(~small) if (~small).any() else np.array([int(np.argmax(counts))])
        state = refit(_drop(state, keep))
    return state


def n_parameters(state: GMMState) -> int:
    """Free parameters of a full-covariance mixture: ``(K - 1) + K D + K D (D + 1) / 2``."""
    k, d = state.n_kernels, state.dim
    return (k - 1) + k * d + k * d * (d + 1) // 2


def bic(state: GMMState, X: np.ndarray) -> float:
    """Bayesian information criterion ``-2 sum_n log p(x_n) + n_parameters log N`` (lower is better)."""
    X = _as_data(X, state.dim)
    return float(-2.0 * np.sum(log_likelihood(state, X)) + n_parameters(state) * np.log(X.shape[0]))


def fit_adaptive(
    X: np.ndarray,
    k_init: int = 1,
    k_min: int = 1,
    k_max: int = 10,
    split_threshold: float = SPLIT_THRESHOLD,
    split_z: float = SPLIT_Z,
    merge_threshold: float = MERGE_THRESHOLD,
    reg: float = REG,
    min_points: int = MIN_POINTS,
    max_iter: int = 30,
    em_iter: int = 200,
    seed: int = 0,
) -> GMMState:
    """Fit a mixture to X (N, D) by EM with kernel splits and merges (section 3.2.3; the loop of the module
    docstring).

    Args:
        X: data, (N, D) (or (N,) for 1-D data), N >= 1 (one point: one kernel on it, of covariance ``reg I``).
        k_init: kernels of the first EM fit (k-means initialised), capped by the number of distinct points.
        k_min, k_max: bounds on the number of kernels for merges and splits (``1 <= k_min <= k_max``).
        split_threshold: ``|K_j|`` (excess kurtosis) above which a kernel splits ...
        split_z: ... if it also exceeds ``split_z`` standard errors.
        merge_threshold: log closeness (nats per point) above which the closest pair merges.
        reg: covariance regularisation, relative to the mean per-dimension variance of X.
        min_points: least hard-assigned points of a kernel (fewer: dropped); a kernel needs ``2 min_points``
            effective points to split.
        max_iter: most split/merge/drop steps.
        em_iter: most EM iterations per fit.
        seed: scikit-learn's ``random_state``.
    """
    X = _as_data(X)
    if not 1 <= k_min <= k_max:
        raise ValueError(f"need 1 <= k_min <= k_max, got k_min={k_min}, k_max={k_max}")
    if X.shape[0] == 0:
        raise ValueError("cannot fit a mixture to no data")
    if X.shape[0] == 1:  # scikit-learn needs 2 points: one kernel on the point, of covariance reg I
        return GMMState(weights=np.ones(1), means=X.copy(), covariances=float(reg) * np.eye(X.shape[1])[None])
    n_distinct = np.unique(X, axis=0).shape[0]
    k0 = int(np.clip(k_init, 1, max(1, min(k_max, n_distinct))))
    reg_covar = _reg_covar(X, reg)

    def refit(init: GMMState) -> GMMState:
        return _em(X, init.n_kernels, reg_covar, seed, init, em_iter)

    def step(proposal: GMMState) -> GMMState:
        return _prune(refit(proposal), X, min_points, refit)

    state = _prune(_em(X, k0, reg_covar, seed, None, em_iter), X, min_points, refit)
    visited = {state.n_kernels}

    def allowed(candidate: GMMState | None, current: float) -> GMMState | None:
        # Back to a number of kernels already visited: the criteria disagree, BIC must improve.
        if candidate is not None and candidate.n_kernels in visited and not bic(candidate, X) < current:
            return None
        return candidate

    for _ in range(max_iter):
        k = state.n_kernels
        current = bic(state, X)
        candidate: GMMState | None = None
        if k > k_min:
            c = closeness(state, X)
            iu, ju = np.triu_indices(k, 1)
            order = np.argsort(-c[iu, ju], kind="stable")[:k]  # the k closest pairs, closest first
            if c[iu[order[0]], ju[order[0]]] > merge_threshold:
                candidate = step(merge_kernels(state, int(iu[order[0]]), int(ju[order[0]])))
            else:
                for p in order:
                    merged = step(merge_kernels(state, int(iu[p]), int(ju[p])))
                    if bic(merged, X) < current:
                        candidate = merged
                        break
            candidate = allowed(candidate, current)
        if candidate is None and k < k_max:
            kurt, se, n_eff, axes = _kurtosis_stats(X, responsibilities(state, X), reg_covar)
            ok = (np.abs(kurt) > split_threshold) & (np.abs(kurt) > split_z * se) & (n_eff >= 2 * min_points)
            if ok.any():
                j = int(np.argmax(np.where(ok, np.abs(kurt), -np.inf)))
                candidate = allowed(step(split_kernel(state, j, axes[j])), current)
        if candidate is None:
            break
        state = candidate
        visited.add(state.n_kernels)
    return state


_FIT_PARAMS = frozenset(inspect.signature(fit_adaptive).parameters) - {"X"}


class AdaptiveGMM:
    """Thin holder of a :class:`GMMState` and the hyper-parameters of :func:`fit_adaptive` (same names)."""

    def __init__(self, state: GMMState | None = None, **params: Any) -> None:
        unknown = set(params) - _FIT_PARAMS
        if unknown:
            raise TypeError(f"unknown fit_adaptive parameter(s): {', '.join(sorted(unknown))}")
        self.params = dict(params)
        self.state = state

    def fit(self, X: np.ndarray) -> AdaptiveGMM:
        self.state = fit_adaptive(X, **self.params)
        return self

    def _fitted(self) -> GMMState:
        if self.state is None:
            raise RuntimeError("AdaptiveGMM is not fitted")
        return self.state

    @property
    def n_kernels(self) -> int:
        return self._fitted().n_kernels

    def log_likelihood(self, X: np.ndarray) -> np.ndarray:
        return log_likelihood(self._fitted(), X)

    def kurtosis(self, X: np.ndarray) -> np.ndarray:
        return kurtosis(self._fitted(), X)

    def closeness(self, X: np.ndarray) -> np.ndarray:
        return closeness(self._fitted(), X)

    def to_dict(self) -> dict[str, Any]:
        return {"params": dict(self.params), "state": None if self.state is None else self.state.to_dict()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> AdaptiveGMM:
        state = None if d.get("state") is None else GMMState.from_dict(d["state"])
        return cls(state, **d.get("params", {}))
