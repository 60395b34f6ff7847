"""Bayesian grasp recognition with canonical-neuron priors: Lopes 2006, section 3.2.3, eq. 3.1 and its temporal
fusion.

The grasp ``G_i`` (:data:`skills.affordances.GRASPS`: ``"precision"``, ``"power"``) seen on object ``O_k`` is
recognised from features ``F`` (a vector of shape (D,): motor features, e.g. hand joint angles in rad, or visual
ones, e.g. PCA coefficients; the caller's units) by the MAP rule of eq. 3.1::

    p(G_i | F, O_k) = p(F | G_i, O_k) p(G_i | O_k) / p(F | O_k),      G_MAP = argmax_i p(G_i | F, O_k)

* **Prior** ``p(G | O)`` (the canonical neurons: the object's affordances), :func:`prior`: from a table
  ``{object: {grasp: weight}}``, the weights normalised per object, so that a table of probabilities (the robot's
  learned affordances: :func:`skills.affordances.p_table`, or a ``schemas.grasp.Affordances`` message through
  :func:`affordance_table`) and a table of counts (the thesis' "relative frequency of gestures in the training
  set", kept with :func:`update_prior`) both work. An object missing from the table, ``None``, or one whose weights
  are all 0, gets the uniform prior: no knowledge, no preference. Then a floor ``epsilon``,
  ``p_eps(g) = (p(g) + epsilon) / (1 + |G| epsilon)``, keeps a grasp never seen on an object possible (about
  ``epsilon`` instead of 0: strong enough evidence can still win); default ``1e-3``, ``0`` gives the plain relative
  frequency of the thesis. ``enabled=False`` gives the uniform prior whatever the object (the "prior off"
  comparison).
* **Likelihood** ``p(F | G, O)``, :class:`GraspLikelihood`: one adaptive Gaussian mixture (:mod:`skills.gmm`,
  section 3.2.3) per (grasp, object) pair, fitted to the labelled feature vectors of that pair, plus one per grasp
  *pooled* over all objects. A pair with fewer than ``min_samples`` training vectors (none, typically: the grasp was
  never seen on that object), an unknown object and ``None`` fall back to the pooled model of the grasp: the best
  guess of how a grasp looks when nothing is known of how it looks on that object. A grasp with no training data at
  all has log-likelihood ``-inf`` (it cannot be recognised).
* **Posterior** of one frame, :func:`posterior`: ``log p(F | g, O) + log p(g | O)``, normalised with
  ``logsumexp`` (so that ``p(F | O)`` never has to be computed); :func:`map_grasp` is the argmax.
* **Measurement noise** (ours; the thesis is silent): features measured with a known error, the motor features a
  visuo-motor map reads off an image with its held-out RMSE, have the likelihood of the noisy measurement,
  :func:`with_feature_noise`: every kernel's covariance plus the error's (:func:`skills.gmm.convolve`). Without it the
  mixtures, fitted on one view's tight clusters, rank a frame by how far the map's view-dependent bias took it in
  the dimensions that do not tell the grasps apart (``feature_noise`` of :class:`GraspRecogniser`).
* **Temporal fusion** (the thesis' naive product over the frames ``t, ..., t - N``, assuming independent
  observations): :class:`FusionState` keeps the per-grasp log-likelihoods of the last ``window`` frames (the
  thesis' ``N + 1``) as a ring, the oldest frame dropped first; :func:`fuse` adds one frame, :func:`fused_posterior`
  evaluates, in log space, ::

      p(G_i | F_t, ..., F_{t-N}, O_k)  proportional to  prod_j p(F_{t-j} | G_i, O_k) p(G_i | O_k) / p(F_{t-j} | O_k)

  i.e. ``sum_j log p(F_j | g, O) + M log p(g | O)`` for the ``M <= window`` frames kept, normalised with
  ``logsumexp`` (the thesis' product is not normalised; the ``p(F_j | O)`` cancel). The prior thus enters once per
  frame, as in the thesis' formula; ``prior_per_frame=False`` enters it once, the exact posterior under the same
  independence assumption. With no frame yet the fused posterior is the prior. Per frame, the floor ``epsilon`` is
  raised to the power ``M`` too (``1e-30`` for 10 frames): with the thesis' product an object's affordances all but
  veto a grasp it never afforded; use ``prior_per_frame=False`` to keep such a grasp recognisable.

:class:`GraspRecogniser` chains them, with JSON-safe :meth:`GraspRecogniser.to_dict` /
:meth:`GraspRecogniser.from_dict`. Deterministic given ``seed`` (the mixtures' EM).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
from scipy.special import logsumexp

from skills import gmm
from skills.affordances import GRASPS, AffordanceState, check_grasp, p_table
from skills.gmm import GMMState

__all__ = [
    "EPSILON",
    "MIN_SAMPLES",
    "WINDOW",
    "FusionState",
    "GraspLikelihood",
    "GraspRecogniser",
    "affordance_table",
    "fit_likelihood",
    "fuse",
    "fused_posterior",
    "log_likelihoods",
    "log_likelihoods_batch",
    "map_grasp",
    "modes",
    "posterior",
    "prior",
    "update_prior",
]

EPSILON = 1e-3
"""Default prior floor: a grasp never seen on an object keeps a prior of about this much."""
MIN_SAMPLES = 10
"""Default least training vectors of a (grasp, object) pair for its own mixture (fewer: the pooled one)."""
WINDOW = 10
"""Default number of frames fused (the thesis' ``N + 1``)."""

Table = Mapping[str, Mapping[str, float]]


# --- prior p(G | O) -------------------------------------------------------------------------------------------------


def _uniform(grasps: Sequence[str]) -> dict[str, float]:
    return {g: 1.0 / len(grasps) for g in grasps}


def prior(table: Table | None, obj: str | None, *, epsilon: float = EPSILON, enabled: bool = True,
          grasps: Sequence[str] = GRASPS) -> dict[str, float]:
    """``p(G | O = obj)``: {grasp: probability} over ``grasps``, summing to 1 (see the module docstring).

    Args:
        table: {object: {grasp: non-negative weight}} (probabilities or counts; missing grasps weigh 0), or None.
        obj: the object, or None (unknown).
        epsilon: the floor, ``>= 0``: ``(p + epsilon) / (1 + |G| epsilon)``.
        enabled: False gives the uniform prior (prior off).
    """
    if not epsilon >= 0.0:
        raise ValueError(f"epsilon must be >= 0, got {epsilon!r}")
    grasps = tuple(check_grasp(g) for g in grasps)
    row = table.get(obj) if (enabled and table is not None and obj is not None) else None
    if row is None:
        return _uniform(grasps)
    for g in row:
        check_grasp(g)
    w = {g: float(row.get(g, 0.0)) for g in grasps}
    if any(not (v >= 0.0 and np.isfinite(v)) for v in w.values()):
        raise ValueError(f"prior weights of {obj!r} must be finite and non-negative, got {dict(row)!r}")
    total = sum(w.values())
    if total <= 0.0:
        return _uniform(grasps)
    scale = 1.0 + len(grasps) * epsilon
    return {g: (v / total + epsilon) / scale for g, v in w.items()}


def update_prior(counts: Table, obj: str, grasp: str, n: float = 1) -> dict[str, dict[str, float]]:
    """A new table of counts with ``n`` more observations of ``grasp`` on ``obj`` (the input is not changed); with
    :func:`prior` it gives the relative frequencies of the thesis."""
    check_grasp(grasp)
    if not isinstance(obj, str) or not obj:
        raise ValueError(f"object must be a non-empty string, got {obj!r}")
    out = {o: dict(row) for o, row in counts.items()}
    row = out.setdefault(obj, {})
    row[grasp] = row.get(grasp, 0) + n
    return out


def affordance_table(affordances: Any) -> dict[str, dict[str, float]]:
    """{object: {grasp: p(grasp | object)}} from the robot's learned affordances: a
    :class:`skills.affordances.AffordanceState` (its relative frequencies of successful grasps) or a
    ``schemas.grasp.Affordances`` message (its ``ObjectAffordance.p_grasp``), or a mapping (copied)."""
    if isinstance(affordances, AffordanceState):
        return p_table(affordances)
    if isinstance(affordances, Mapping):
        return {str(o): {str(g): float(p) for g, p in row.items()} for o, row in affordances.items()}
    objects = getattr(affordances, "objects", None)
    if objects is None:
        raise TypeError(f"not an affordance table: {type(affordances).__name__}")
    return {o.object: {str(g): float(p) for g, p in o.p_grasp.items()} for o in objects}


# --- likelihood p(F | G, O) -----------------------------------------------------------------------------------------


def _pair_key(grasp: str, obj: str) -> str:
    return f"{grasp}|{obj}"


@dataclass(frozen=True)
class GraspLikelihood:
    """``p(F | G, O)``: a mixture per (grasp, object) pair (``pairs``) and per grasp pooled over objects
    (``pooled``), over features of dimension ``dim``. Read-only mappings."""

    dim: int
    pairs: Mapping[tuple[str, str], GMMState] = field(default_factory=dict)
    pooled: Mapping[str, GMMState] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for (g, _), m in self.pairs.items():
            check_grasp(g)
            if m.dim != self.dim:
                raise ValueError(f"model of {g!r} has dimension {m.dim}, expected {self.dim}")
        for g, m in self.pooled.items():
            check_grasp(g)
            if m.dim != self.dim:
                raise ValueError(f"pooled model of {g!r} has dimension {m.dim}, expected {self.dim}")
        object.__setattr__(self, "pairs", MappingProxyType(dict(sorted(self.pairs.items()))))
        object.__setattr__(self, "pooled", MappingProxyType(dict(sorted(self.pooled.items()))))

    @property
    def objects(self) -> tuple[str, ...]:
        """The objects with at least one pair model, sorted."""
        return tuple(sorted({o for _, o in self.pairs}))

    @classmethod
    def fit(cls, features: np.ndarray, grasps: Sequence[str], objects: Sequence[str], **kwargs: Any
            ) -> GraspLikelihood:
        """:func:`fit_likelihood`."""
        return fit_likelihood(features, grasps, objects, **kwargs)

    def model(self, grasp: str, obj: str | None) -> GMMState | None:
        """The mixture used for ``p(F | grasp, obj)``: the pair's, else the grasp's pooled one, else None."""
        check_grasp(grasp)
        if obj is not None and (grasp, obj) in self.pairs:
            return self.pairs[(grasp, obj)]
        return self.pooled.get(grasp)

    def log_likelihoods(self, f: np.ndarray, obj: str | None) -> dict[str, float]:
        return log_likelihoods(self, f, obj)

    def modes(self, obj: str | None, grasp: str) -> int:
        return modes(self, obj, grasp)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe: ``{"dim": D, "pairs": [{"grasp", "object", "gmm"}], "pooled": {grasp: gmm}}``."""
        return {
            "dim": self.dim,
            "pairs": [{"grasp": g, "object": o, "gmm": m.to_dict()} for (g, o), m in self.pairs.items()],
            "pooled": {g: m.to_dict() for g, m in self.pooled.items()},
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> GraspLikelihood:
        return cls(
            dim=int(d["dim"]),
            pairs={(p["grasp"], p["object"]): GMMState.from_dict(p["gmm"]) for p in d["pairs"]},
            pooled={g: GMMState.from_dict(m) for g, m in d["pooled"].items()},
        )


def with_feature_noise(lik: GraspLikelihood, variance: Sequence[float] | np.ndarray) -> GraspLikelihood:
    """``lik`` for features measured with independent errors of ``variance`` (D,) per dimension (features' units
    squared): every pair and pooled mixture convolved with them (:func:`skills.gmm.convolve`)."""
    var = np.asarray(variance, dtype=float).reshape(-1)
    if var.shape != (lik.dim,) or np.any(~np.isfinite(var)) or np.any(var < 0):
        raise ValueError(f"feature noise must be {lik.dim} finite variances >= 0, got {var.tolist()}")
    return GraspLikelihood(lik.dim, {k: gmm.convolve(m, var) for k, m in lik.pairs.items()},
                           {g: gmm.convolve(m, var) for g, m in lik.pooled.items()})


def fit_likelihood(features: np.ndarray, grasps: Sequence[str], objects: Sequence[str], *,
                   min_samples: int = MIN_SAMPLES, seed: int = 0, **gmm_params: Any) -> GraspLikelihood:
    """Fit ``p(F | G, O)`` to labelled feature vectors.

    Args:
        features: (N, D) feature vectors (one frame each).
        grasps, objects: N labels each (grasp type, object name).
        min_samples: least vectors of a (grasp, object) pair for its own mixture; the pooled mixture of a grasp is
            fitted to all its vectors (at least 1).
        seed, gmm_params: of :func:`skills.gmm.fit_adaptive` (e.g. ``k_max``, ``split_threshold``).
    """
    F = np.asarray(features, dtype=float)
    if F.ndim != 2:
        raise ValueError(f"features must be (N, D), got shape {F.shape}")
    g_lab, o_lab = list(grasps), list(objects)
    if not len(g_lab) == len(o_lab) == F.shape[0]:
        raise ValueError(f"need one grasp and one object per feature vector: {F.shape[0]}, {len(g_lab)}, "
                         f"{len(o_lab)}")
    for g in set(g_lab):
        check_grasp(g)
    g_arr, o_arr = np.array(g_lab, dtype=object), np.array(o_lab, dtype=object)
    pairs: dict[tuple[str, str], GMMState] = {}
    pooled: dict[str, GMMState] = {}
    for g in GRASPS:
        mask_g = g_arr == g
        if not mask_g.any():
            continue
        pooled[g] = gmm.fit_adaptive(F[mask_g], seed=seed, **gmm_params)
        for o in sorted(set(o_arr[mask_g])):
            mask = mask_g & (o_arr == o)
            if mask.sum() >= min_samples:
                pairs[(g, str(o))] = gmm.fit_adaptive(F[mask], seed=seed, **gmm_params)
    return GraspLikelihood(dim=F.shape[1], pairs=pairs, pooled=pooled)


def log_likelihoods_batch(lik: GraspLikelihood, F: np.ndarray, obj: str | None) -> dict[str, np.ndarray]:
    """``log p(F_t | g, obj)`` for T frames F (T, D): {grasp: (T,)}, for every grasp of :data:`GRASPS` (``-inf``
    for a grasp without a model)."""
    F = np.asarray(F, dtype=float).reshape(-1, lik.dim)
    out = {}
    for g in GRASPS:
        m = lik.model(g, obj)
        out[g] = gmm.log_likelihood(m, F) if m is not None else np.full(F.shape[0], -np.inf)
    return out


def log_likelihoods(lik: GraspLikelihood, f: np.ndarray, obj: str | None) -> dict[str, float]:
    """``log p(f | g, obj)`` for one frame f (D,): {grasp: float}."""
    f = np.asarray(f, dtype=float).reshape(-1)
    if f.shape[0] != lik.dim:
        raise ValueError(f"feature vector must have {lik.dim} entries, got {f.shape[0]}")
    return {g: float(v[0]) for g, v in log_likelihoods_batch(lik, f[None], obj).items()}


def modes(lik: GraspLikelihood, obj: str | None, grasp: str) -> int:
    """The number of Gaussian kernels of the mixture used for ``p(F | grasp, obj)`` (Table 3.2's "# Modes"); 0 when
    the grasp has no model."""
    m = lik.model(grasp, obj)
    return 0 if m is None else m.n_kernels


# --- posterior, MAP, temporal fusion --------------------------------------------------------------------------------


def _normalise(logp: np.ndarray, grasps: Sequence[str], fallback: Mapping[str, float]) -> dict[str, float]:
    if not np.any(np.isfinite(logp)) or np.isnan(logp).any():
        return {g: float(fallback[g]) for g in grasps}
    return dict(zip(grasps, np.exp(logp - logsumexp(logp)).tolist(), strict=True))


def _log(p: Mapping[str, float], grasps: Sequence[str]) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return np.log(np.array([float(p.get(g, 0.0)) for g in grasps]))


def posterior(loglik: Mapping[str, float], prior: Mapping[str, float]) -> dict[str, float]:
    """Eq. 3.1 for one frame: {grasp: p(grasp | F, O)} over the grasps of ``prior`` (in its order), from
    ``loglik`` {grasp: log p(F | grasp, O)} (missing: ``-inf``). When no grasp explains ``F`` (all ``-inf``) the
    result is the prior (normalised)."""
    grasps = tuple(prior)
    lp = _log(prior, grasps)
    total = float(np.sum(np.exp(lp)))
    base = {g: float(prior[g]) / total for g in grasps} if total > 0 else _uniform(grasps)
    ll = np.array([float(loglik.get(g, -np.inf)) for g in grasps])
    return _normalise(ll + lp, grasps, base)


def map_grasp(post: Mapping[str, float]) -> str:
    """The MAP grasp: the one of highest posterior (ties: the first in ``post``'s order)."""
    if not post:
        raise ValueError("empty posterior")
    keys = list(post)
    return keys[int(np.argmax([post[k] for k in keys]))]


@dataclass(frozen=True, eq=False)
class FusionState:
    """The per-grasp log-likelihoods ``log p(F_j | g, O)`` of the last frames, (M, G) with ``M <= window``, oldest
    first (a ring: :func:`fuse` drops the oldest frame once ``window`` are kept), over ``grasps``."""

    window: int = WINDOW
    grasps: tuple[str, ...] = GRASPS
    frames: np.ndarray = field(default_factory=lambda: np.zeros((0, len(GRASPS))))

    def __post_init__(self) -> None:
        if isinstance(self.window, bool) or not isinstance(self.window, int) or self.window < 1:
            raise ValueError(f"window must be an int >= 1, got {self.window!r}")
        grasps = tuple(check_grasp(g) for g in self.grasps)
        frames = np.array(self.frames, dtype=float).reshape(-1, len(grasps))
        if frames.shape[0] > self.window:
            frames = frames[-self.window:]
        frames.setflags(write=False)
        object.__setattr__(self, "grasps", grasps)
        object.__setattr__(self, "frames", frames)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, FusionState):
            return NotImplemented
        return (self.window, self.grasps) == (other.window, other.grasps) and np.array_equal(self.frames,
                                                                                           other.frames)

    __hash__ = None  # type: ignore[assignment]

    @property
    def n_frames(self) -> int:
        return int(self.frames.shape[0])

    def loglik_sum(self) -> dict[str, float]:
        """``sum_j log p(F_j | g, O)`` over the frames kept: {grasp: float} (0 with no frame)."""
        return dict(zip(self.grasps, self.frames.sum(axis=0).tolist(), strict=True))

    def fuse(self, loglik: Mapping[str, float]) -> FusionState:
        return fuse(self, loglik)

    def posterior(self, prior: Mapping[str, float], prior_per_frame: bool = True) -> dict[str, float]:
        return fused_posterior(self, prior, prior_per_frame)

    def reset(self) -> FusionState:
        """No frame, same window and grasps."""
        return FusionState(self.window, self.grasps)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe; a ``-inf`` log-likelihood is written ``None``."""
        rows = [[float(v) if np.isfinite(v) else None for v in row] for row in self.frames]
        return {"window": self.window, "grasps": list(self.grasps), "frames": rows}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> FusionState:
        grasps = tuple(d["grasps"])
        rows = [[-np.inf if v is None else float(v) for v in row] for row in d["frames"]]
        return cls(window=int(d["window"]), grasps=grasps,
                   frames=np.array(rows, dtype=float).reshape(-1, len(grasps)))


def fuse(state: FusionState, loglik: Mapping[str, float]) -> FusionState:
    """A new state with one more frame's {grasp: log p(F_t | grasp, O)} (missing grasps: ``-inf``); the oldest
    frame is dropped when ``window`` are kept."""
    row = np.array([[float(loglik.get(g, -np.inf)) for g in state.grasps]])
    if np.isnan(row).any() or np.isposinf(row).any():
        raise ValueError(f"log-likelihoods must be finite or -inf, got {dict(loglik)!r}")
    frames = np.concatenate([state.frames, row])[-state.window:]
    return FusionState(state.window, state.grasps, frames)


def fused_posterior(state: FusionState, prior: Mapping[str, float], prior_per_frame: bool = True
                    ) -> dict[str, float]:
    """The thesis' temporal fusion over the frames kept: {grasp: p(grasp | F_t, ..., F_{t-M+1}, O)}, normalised
    (see the module docstring). ``prior_per_frame``: the prior once per frame (the thesis' product, default) or once
    (the exact posterior under independence). With no frame: the prior."""
    grasps = state.grasps
    lp = _log(prior, grasps)
    total = float(np.sum(np.exp(lp)))
    base = {g: float(prior.get(g, 0.0)) / total for g in grasps} if total > 0 else _uniform(grasps)
    m = state.n_frames
    if m == 0:
        return base
    ll = state.frames.sum(axis=0)
    times = m if prior_per_frame else 1
    return _normalise(ll + times * lp, grasps, base)


# --- the recogniser -------------------------------------------------------------------------------------------------


class GraspRecogniser:
    """Eq. 3.1 with canonical-neuron prior and temporal fusion: a :class:`GraspLikelihood`, a prior table and a
    :class:`FusionState`.

    Args:
        likelihood: the fitted ``p(F | G, O)`` (or None until :meth:`fit`).
        table: {object: {grasp: weight}} for :func:`prior` (probabilities or counts); None: uniform for every
            object until :meth:`fit` sets it to the training set's counts (the thesis' relative frequencies).
        epsilon, use_prior: of :func:`prior` (``use_prior=False``: prior off).
        window: frames fused (the thesis' ``N + 1``); prior_per_frame: of :func:`fused_posterior`.
        min_samples, seed, gmm_params: of :func:`fit_likelihood`.
        feature_noise: (D,) variances of the features' measurement error, added to the fitted mixtures
            (:func:`with_feature_noise`); None: the features are taken as exact.
    """

    def __init__(self, likelihood: GraspLikelihood | None = None, table: Table | None = None, *,
                 epsilon: float = EPSILON, use_prior: bool = True, window: int = WINDOW,
                 prior_per_frame: bool = True, min_samples: int = MIN_SAMPLES, seed: int = 0,
                 gmm_params: Mapping[str, Any] | None = None,
                 feature_noise: Sequence[float] | np.ndarray | None = None) -> None:
        self.likelihood = likelihood
        self.table: dict[str, dict[str, float]] | None = None if table is None else affordance_table(table)
        self.epsilon = float(epsilon)
        self.use_prior = bool(use_prior)
        self.prior_per_frame = bool(prior_per_frame)
        self.min_samples = int(min_samples)
        self.seed = int(seed)
        self.gmm_params = dict(gmm_params or {})
        self.feature_noise = None if feature_noise is None else [float(v) for v in np.ravel(feature_noise)]
        self.fusion = FusionState(window=int(window))
        self.object: str | None = None  # the object of the frames in ``fusion``

    @property
    def window(self) -> int:
        return self.fusion.window

    def fit(self, features: np.ndarray, grasps: Sequence[str], objects: Sequence[str]) -> GraspRecogniser:
        """Fit the likelihood; without a prior table, also count the training set's grasps per object."""
        self.likelihood = fit_likelihood(features, grasps, objects, min_samples=self.min_samples, seed=self.seed,
                                         **self.gmm_params)
        if self.feature_noise is not None:
            self.likelihood = with_feature_noise(self.likelihood, self.feature_noise)
        if self.table is None:
            counts: dict[str, dict[str, float]] = {}
            for g, o in zip(grasps, objects, strict=True):
                counts = update_prior(counts, str(o), g)
            self.table = counts
        self.reset()
        return self

    def _lik(self) -> GraspLikelihood:
        if self.likelihood is None:
            raise RuntimeError("GraspRecogniser is not fitted")
        return self.likelihood

    def prior(self, obj: str | None) -> dict[str, float]:
        return prior(self.table, obj, epsilon=self.epsilon, enabled=self.use_prior)

    def update_prior(self, obj: str, grasp: str, n: float = 1) -> None:
        """One more observation of ``grasp`` on ``obj`` in the table (meant for a table of counts)."""
        self.table = update_prior(self.table or {}, obj, grasp, n)

    def log_likelihoods(self, f: np.ndarray, obj: str | None) -> dict[str, float]:
        return log_likelihoods(self._lik(), f, obj)

    def posterior(self, f: np.ndarray, obj: str | None) -> dict[str, float]:
        """Eq. 3.1 for the single frame ``f`` (D,) (the fusion state is not touched)."""
        return posterior(self.log_likelihoods(f, obj), self.prior(obj))

    def observe(self, f: np.ndarray, obj: str | None) -> dict[str, float]:
        """Fuse frame ``f`` (D,) of a grasp on ``obj`` and return the fused posterior; a frame of another object than
        the previous one starts a new sequence."""
        if obj != self.object:
            self.reset()
            self.object = obj
        self.fusion = fuse(self.fusion, self.log_likelihoods(f, obj))
        return fused_posterior(self.fusion, self.prior(obj), self.prior_per_frame)

    def reset(self) -> None:
        """Forget the fused frames (a new sequence)."""
        self.fusion = self.fusion.reset()
        self.object = None

    def decisions(self, F: np.ndarray, obj: str | None) -> list[str]:
        """The running MAP decision after each frame of the sequence F (T, D), each fusing the last ``window``
        frames up to it (a fresh fusion; the recogniser's own is not touched)."""
        lls = log_likelihoods_batch(self._lik(), F, obj)
        p = self.prior(obj)
        state = self.fusion.reset()
        out = []
        for t in range(np.asarray(F).reshape(-1, self._lik().dim).shape[0]):
            state = fuse(state, {g: float(v[t]) for g, v in lls.items()})
            out.append(map_grasp(fused_posterior(state, p, self.prior_per_frame)))
        return out

    def classify(self, F: np.ndarray, obj: str | None) -> str:
        """The MAP grasp of the sequence F (T, D) (or one frame (D,)), fusing its last ``window`` frames."""
        return self.decisions(F, obj)[-1]

    def modes(self, obj: str | None, grasp: str) -> int:
        return modes(self._lik(), obj, grasp)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe: the likelihood, the table, the hyper-parameters and the fusion state."""
        return {
            "likelihood": None if self.likelihood is None else self.likelihood.to_dict(),
            "table": self.table,
            "epsilon": self.epsilon,
            "use_prior": self.use_prior,
            "prior_per_frame": self.prior_per_frame,
            "min_samples": self.min_samples,
            "seed": self.seed,
            "gmm_params": dict(self.gmm_params),
            "feature_noise": self.feature_noise,
            "fusion": self.fusion.to_dict(),
            "object": self.object,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> GraspRecogniser:
        lik = None if d.get("likelihood") is None else GraspLikelihood.from_dict(d["likelihood"])
        fusion = FusionState.from_dict(d["fusion"])
        rec = cls(lik, d.get("table"), epsilon=d["epsilon"], use_prior=d["use_prior"], window=fusion.window,
                  prior_per_frame=d["prior_per_frame"], min_samples=d["min_samples"], seed=d["seed"],
                  gmm_params=d.get("gmm_params"), feature_noise=d.get("feature_noise"))
        rec.fusion = fusion
        rec.object = d.get("object")
        return rec
