"""Local Jacobians per workspace region: the closed-loop grasp servo of thesis section 3.1.3, Table 3.1.

The map from the arm joints ``theta`` (``(n,)``, rad) to the stereo features of the hand marker
``y = [(u_l+u_r)/2, (v_l+v_r)/2, u_l-u_r]`` (``(m,)`` with ``m = 3``, px; computed by
:func:`skills.stereo.stereo_features`, which returns ``None`` when either eye loses the marker) is nonlinear over a
large working volume, so it is approximated by a set of *regions* ``R_i``, each a local linear model:

* centre ``x_i`` (``(k,)``): the selection state. By default ``x = theta`` (motor features, ``k = n``); visual
  features ``x = y`` or a combination ``x = [theta, y]`` may be passed instead (the thesis allows all three; with
  visual features several arm postures share one ``x`` but need different linearisations);
* metric ``D_i`` (``(k, k)``, symmetric positive definite, units ``1/x-unit^2``): ``c_i = (x - x_i)^T D_i (x - x_i)``;
* Jacobian ``J_i`` (``(m, n)``, px/rad): ``dy ≈ J_i dtheta``;
* model quality ``mq_i`` (see below).

Table 3.1, one :func:`step` per iteration:

1. choose ``R_i = argmin_i c_i``; **a new region** ``l`` is created when *every* ``c_i`` exceeds ``C`` (the table
   prints ``max c_i < C``, a misprint: issue 10 reads it as ``min c_i > C``), with ``x_l = x``, ``D_l = D`` and
   ``J_l = J_i`` of the nearest region (:func:`select_region`);
2. the control law (:func:`control_step`): the thesis' *normalised* step of constant length ``K`` (rad)
   ``dtheta = K J_i^+ (y* - y) / ||J_i^+ (y* - y)||``, or the *clipped* step (the default here) which takes the
   full Gauss-Newton step ``J_i^+ (y* - y)`` when it is shorter than ``K``: identical far from the goal (so the
   error still falls linearly, thesis Fig. 3.2), but it converges instead of chattering with amplitude ``K`` around
   ``y*``. ``J^+`` is :func:`skills.servo.pinv`: SVD, singular values under 10 % of the largest dropped;
3. observe ``dy`` (the next call's ``y`` minus this one's; ``dtheta`` is also the *measured* joint change, so joint
   limits or a lagging controller do not corrupt the model);
4. Broyden on the region used (:func:`update_region`, thesis eq. 2.15):
   ``J_i += alpha_i (dy - J_i dtheta) dtheta^T / (dtheta^T dtheta)`` with ``alpha = 0.1`` while ``mq <= 0`` and
   ``0.01`` while ``mq > 0``; skipped when ``||dtheta|| < min_motion`` (the small-motion guard of
   :mod:`skills.jacobian`);
5. stop when ``||y* - y|| < E`` (px).

Model quality. The thesis' ``mq(t) = mq(t-1) + gamma <dy, J_k dtheta>`` with "gamma a decaying factor" is
implemented as a leaky integrator ``mq <- gamma_decay mq + gamma s`` where, by default (``mq_mode="cosine"``),
``s = <dy, J dtheta> / (||dy|| ||J dtheta||)`` is the cosine of the angle between the observed and the predicted
image motion (so with ``gamma = 1 - gamma_decay`` mq is an exponential average of that cosine, in ``[-1, 1]``,
independent of pixel scale and step length); ``mq_mode="raw"`` uses the plain inner product (px^2). Either way a
single observation from ``mq = 0`` makes ``mq > 0`` exactly when the prediction is within 90 degrees of the
observation. ``J`` here is the model *before* this sample's Broyden update (the one that made the prediction), and
``alpha`` is chosen from the mq that includes this sample. A new region starts at ``mq = 0`` (its copied Jacobian
is untested there), hence with the fast rate.

Outcomes (:data:`OUTCOMES`) of a step: ``running`` (a command was issued), ``converged`` (``||y* - y|| < E``),
``unreachable`` (``max_iterations`` commands issued without converging), ``lost`` (``y is None``: features lost;
the pending sample is dropped and no command is issued, never a step on stale data) and ``singular`` (the truncated
pseudo-inverse maps the error to a step shorter than ``min_motion``, e.g. a zero Jacobian: a finite zero command,
never NaN). Every outcome but ``running`` comes with a zero command; the caller stops on it.

Caveat (measured on the synthetic arm of the tests, 7 cm baseline): the disparity row has several times fewer
px/rad than the image position, so the 10 % truncation often drops the depth direction; Broyden learns only along
the motions made, so that direction is never learned and the servo stalls (``unreachable``). ``params.weights``
(e.g. ``[1, 1, 3]``, not in the thesis) scales the rows before the inversion and avoids it.

Regions persist across servo episodes (the point of the method); :func:`start` begins a new episode.

Region spacing: the thesis put region centres 10 degrees apart. :func:`metric_for_spacing` gives
``D = I / spacing^2`` and ``C = radius^2`` (default ``radius = 1``): ``sqrt(c)`` is then the distance in units of
the spacing, and a point farther than one spacing from every centre founds a region, so centres laid along a path
are one spacing apart (``radius = 0.5`` would make them half a spacing apart).

Everything is pure functions over frozen, JSON-serialisable dataclasses (``to_dict`` / ``from_dict``), in the style
of :mod:`skills.jacobian`; :class:`LocalJacobianServo` is a thin wrapper.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from skills.jacobian import DEFAULT_MIN_MOTION
from skills.joint_limits import LimitAvoidance
from skills.servo import PINV_REL, pinv

__all__ = [
    "OUTCOMES",
    "STEP_MODES",
    "MQ_MODES",
    "GraspServoParams",
    "Region",
    "LocalJacobiansState",
    "LocalJacobianServo",
    "metric_for_spacing",
    "mahalanobis",
    "select_region",
    "control_step",
    "model_quality",
    "update_region",
    "init_state",
    "start",
    "step",
]

OUTCOMES = ("running", "converged", "unreachable", "lost", "singular")
STEP_MODES = ("normalised", "clipped")
MQ_MODES = ("cosine", "raw")


def _array(a: Any, shape: tuple[int, ...] | None = None, name: str = "array", ndim: int | None = None) -> np.ndarray:
    arr = np.array(a, dtype=float)  # a private copy
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    arr.setflags(write=False)
    return arr


def _opt_list(a: np.ndarray | None) -> list[float] | None:
    return None if a is None else a.tolist()


def _opt_array(a: Any) -> np.ndarray | None:
    return None if a is None else np.array(a, dtype=float)


# ---------------------------------------------------------------------------------------------------------------------
# Parameters, regions, state
# ---------------------------------------------------------------------------------------------------------------------


def metric_for_spacing(spacing: float, k: int, radius: float = 1.0) -> tuple[np.ndarray, float]:
    """``(D, C)`` for regions whose centres are ``spacing`` apart (thesis: 10 degrees = 0.1745 rad).

    ``D = I_k / spacing^2`` (``(k, k)``, 1/rad^2 for ``x = theta``) and ``C = radius^2`` (dimensionless): a point
    founds a new region when it is more than ``radius`` spacings from every centre.
    """
    if not spacing > 0.0 or not radius > 0.0:
        raise ValueError("spacing and radius must be > 0")
    return np.eye(k) / spacing**2, float(radius**2)


@dataclass(frozen=True, eq=False)
class GraspServoParams:
    """Hyper-parameters of Table 3.1.

    Attributes:
        D: metric given to new regions, ``(k, k)`` symmetric positive definite (``k`` = size of ``x``).
        C: new-region threshold on ``c = (x - x_i)^T D (x - x_i)`` (dimensionless, > 0).
        K: step length [rad] (``||dtheta||`` of a normalised step).
        E: stop tolerance on ``||y* - y||`` [px].
        step_mode: ``"clipped"`` (default, converges) or ``"normalised"`` (the thesis' constant-length step).
        alpha_bad: Broyden rate while ``mq <= 0`` (thesis: 0.1).
        alpha_good: Broyden rate while ``mq > 0`` (thesis: 0.01).
        mq_mode: ``"cosine"`` (default; the direction cosine) or ``"raw"`` (the thesis' inner product, px^2).
        gamma: weight of the new sample in mq.
        gamma_decay: leak of mq per accepted sample, in ``[0, 1]``.
        max_iterations: commands per episode before the outcome ``unreachable``.
        min_motion: small-motion guard on ``||dtheta||`` [rad].
        rel: pseudo-inverse truncation, fraction of the largest singular value (thesis: 10 %).
        weights: ``(m,)`` positive feature weights for the inversion (:func:`control_step`), or None (ones, the
            thesis).
    """

    D: np.ndarray
    C: float
    K: float = 0.02
    E: float = 2.0
    step_mode: str = "clipped"
    alpha_bad: float = 0.1
    alpha_good: float = 0.01
    mq_mode: str = "cosine"
    gamma: float = 0.2
    gamma_decay: float = 0.8
    max_iterations: int = 100
    min_motion: float = DEFAULT_MIN_MOTION
    rel: float = PINV_REL
    weights: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.weights is not None:
            w = _array(self.weights, name="weights", ndim=1)
            if not np.all(w > 0.0):
                raise ValueError("weights must be > 0")
            object.__setattr__(self, "weights", w)
        D = _array(self.D, name="D", ndim=2)
        if D.shape[0] != D.shape[1] or not np.allclose(D, D.T):
            raise ValueError(f"D must be square and symmetric, got shape {D.shape}")
        object.__setattr__(self, "D", D)
        if not self.C > 0.0 or not self.K > 0.0 or not self.E >= 0.0:
            raise ValueError("C and K must be > 0 and E >= 0")
        if self.step_mode not in STEP_MODES:
            raise ValueError(f"step_mode must be one of {STEP_MODES}, got {self.step_mode!r}")
        if self.mq_mode not in MQ_MODES:
            raise ValueError(f"mq_mode must be one of {MQ_MODES}, got {self.mq_mode!r}")
        if not (0.0 < self.alpha_bad <= 2.0 and 0.0 < self.alpha_good <= 2.0):
            raise ValueError("alpha_bad and alpha_good must be in (0, 2]")
        if not 0.0 <= self.gamma_decay <= 1.0 or self.gamma < 0.0:
            raise ValueError("gamma_decay must be in [0, 1] and gamma >= 0")
        if self.max_iterations < 1 or self.min_motion < 0.0 or not 0.0 <= self.rel < 1.0:
            raise ValueError("max_iterations must be >= 1, min_motion >= 0, rel in [0, 1)")

    @property
    def k(self) -> int:
        return int(self.D.shape[0])

    @classmethod
    def for_spacing(cls, spacing: float, k: int, radius: float = 1.0, **kwargs: Any) -> GraspServoParams:
        """Parameters with ``D, C = metric_for_spacing(spacing, k, radius)``."""
        D, C = metric_for_spacing(spacing, k, radius)
        return cls(D=D, C=C, **kwargs)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict (lists, floats, ints and strings only)."""
        return {
            "D": self.D.tolist(), "C": float(self.C), "K": float(self.K), "E": float(self.E),
            "step_mode": self.step_mode, "alpha_bad": float(self.alpha_bad), "alpha_good": float(self.alpha_good),
            "mq_mode": self.mq_mode, "gamma": float(self.gamma), "gamma_decay": float(self.gamma_decay),
            "max_iterations": int(self.max_iterations), "min_motion": float(self.min_motion), "rel": float(self.rel),
            "weights": _opt_list(self.weights),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GraspServoParams:
        return cls(**{**d, "D": np.array(d["D"], dtype=float), "weights": _opt_array(d.get("weights"))})


@dataclass(frozen=True, eq=False)
class Region:
    """One local linear model ``R_i``: centre ``x`` (``(k,)``), metric ``D`` (``(k, k)``), Jacobian ``J``
    (``(m, n)``, px/rad), model quality ``mq`` and the number of accepted Broyden updates."""

    x: np.ndarray
    D: np.ndarray
    J: np.ndarray
    mq: float = 0.0
    n_updates: int = 0

    def __post_init__(self) -> None:
        x = _array(self.x, name="x", ndim=1)
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "D", _array(self.D, (x.size, x.size), "D"))
        object.__setattr__(self, "J", _array(self.J, name="J", ndim=2))
        if not np.isfinite(self.mq):
            raise ValueError("mq must be finite")

    def to_dict(self) -> dict[str, Any]:
        return {"x": self.x.tolist(), "D": self.D.tolist(), "J": self.J.tolist(), "mq": float(self.mq),
                "n_updates": int(self.n_updates)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Region:
        return cls(x=np.array(d["x"], dtype=float), D=np.array(d["D"], dtype=float),
                   J=np.array(d["J"], dtype=float), mq=float(d["mq"]), n_updates=int(d["n_updates"]))


@dataclass(frozen=True, eq=False)
class LocalJacobiansState:
    """Everything Table 3.1 carries from one iteration to the next.

    Attributes:
        params: the hyper-parameters.
        J0: ``(m, n)`` Jacobian of the first region when none exists yet (e.g. from the stage-1 learning).
        regions: the local models, in creation order.
        active: index of the region used for the last command (the one the next observation updates), or None.
        last_theta: ``(n,)`` joints [rad] when the last command was issued, or None (no pending sample).
        last_y: ``(m,)`` features [px] then, or None.
        command: ``(n,)`` the joint displacement [rad] this step commands (zeros unless ``outcome == "running"``).
        error: ``||y* - y||`` [px] at this step (NaN when the features were lost).
        outcome: one of :data:`OUTCOMES`.
        iteration: commands issued in this episode.
        n_created: regions created in this episode.
    """

    params: GraspServoParams
    J0: np.ndarray
    regions: tuple[Region, ...] = ()
    active: int | None = None
    last_theta: np.ndarray | None = None
    last_y: np.ndarray | None = None
    command: np.ndarray | None = None
    error: float = float("nan")
    outcome: str = "running"
    iteration: int = 0
    n_created: int = 0

    def __post_init__(self) -> None:
        J0 = _array(self.J0, name="J0", ndim=2)
        object.__setattr__(self, "J0", J0)
        object.__setattr__(self, "regions", tuple(self.regions))
        for name in ("last_theta", "last_y"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, _array(v, name=name, ndim=1))
        cmd = np.zeros(J0.shape[1]) if self.command is None else self.command
        object.__setattr__(self, "command", _array(cmd, (J0.shape[1],), "command"))
        if self.outcome not in OUTCOMES:
            raise ValueError(f"outcome must be one of {OUTCOMES}, got {self.outcome!r}")
        if self.active is not None and not 0 <= self.active < len(self.regions):
            raise ValueError(f"active region {self.active} out of range")
        for r in self.regions:
            if r.J.shape != J0.shape or r.x.size != self.params.k:
                raise ValueError("every region needs J of shape J0.shape and x of size params.k")

    @property
    def n_features(self) -> int:
        return int(self.J0.shape[0])

    @property
    def n_joints(self) -> int:
        return int(self.J0.shape[1])

    @property
    def done(self) -> bool:
        return self.outcome != "running"

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict (NaN error written as None)."""
        return {
            "params": self.params.to_dict(),
            "J0": self.J0.tolist(),
            "regions": [r.to_dict() for r in self.regions],
            "active": self.active,
            "last_theta": _opt_list(self.last_theta),
            "last_y": _opt_list(self.last_y),
            "command": _opt_list(self.command),
            "error": None if not np.isfinite(self.error) else float(self.error),
            "outcome": self.outcome,
            "iteration": int(self.iteration),
            "n_created": int(self.n_created),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LocalJacobiansState:
        return cls(
            params=GraspServoParams.from_dict(d["params"]),
            J0=np.array(d["J0"], dtype=float),
            regions=tuple(Region.from_dict(r) for r in d["regions"]),
            active=None if d["active"] is None else int(d["active"]),
            last_theta=_opt_array(d["last_theta"]),
            last_y=_opt_array(d["last_y"]),
            command=_opt_array(d["command"]),
            error=float("nan") if d["error"] is None else float(d["error"]),
            outcome=str(d["outcome"]),
            iteration=int(d["iteration"]),
            n_created=int(d["n_created"]),
        )


# ---------------------------------------------------------------------------------------------------------------------
# Table 3.1, step by step
# ---------------------------------------------------------------------------------------------------------------------


def mahalanobis(x: Any, region: Region) -> float:
    """``c_i = (x - x_i)^T D_i (x - x_i)`` (Table 3.1 step 1), dimensionless."""
    d = np.asarray(x, dtype=float).reshape(-1) - region.x
    return float(d @ region.D @ d)


def select_region(
    regions: tuple[Region, ...], x: Any, params: GraspServoParams, J0: Any = None
) -> tuple[tuple[Region, ...], int, bool]:
    """Table 3.1 step 1: the index of the region nearest to ``x`` (``(k,)``) by Mahalanobis distance.

    When every ``c_i > C`` (or there is no region) a new region is appended at ``x_l = x`` with ``D_l = params.D``,
    ``J_l`` = the nearest region's ``J`` (``J0`` when there is none) and ``mq_l = 0``.

    Returns:
        ``(regions, index, created)``: the (possibly extended) regions, the chosen index, whether it is new.
    """
    x = np.asarray(x, dtype=float).reshape(-1)
    if x.size != params.k:
        raise ValueError(f"x must have {params.k} elements, got {x.size}")
    if regions:
        c = np.array([mahalanobis(x, r) for r in regions])
        i = int(np.argmin(c))
        if c[i] <= params.C:
            return regions, i, False
        J_new = regions[i].J
    else:
        if J0 is None:
            raise ValueError("no region yet and no J0 to found one")
        J_new = np.asarray(J0, dtype=float)
    new = Region(x=x, D=params.D, J=J_new)
    return regions + (new,), len(regions), True


def control_step(
    J: Any, error: Any, K: float, mode: str = "clipped", rel: float = PINV_REL, weights: Any = None
) -> np.ndarray:
    """Table 3.1 step 2: ``dtheta`` (``(n,)``, rad) towards ``error = y* - y`` (``(m,)``, px) with ``J`` (``(m, n)``).

    ``"normalised"`` (the thesis): ``K J^+ e / ||J^+ e||``, always of length ``K``. ``"clipped"``: ``J^+ e`` when
    ``||J^+ e|| <= K``, else the normalised step. ``J^+`` drops singular values under ``rel`` of the largest; when
    ``J^+ e = 0`` (zero Jacobian, or ``e`` only in dropped directions) the step is a finite zero.

    ``weights`` (``(m,)``, > 0, default ones) scale the feature rows before the inversion, ``J^+ e`` becoming
    ``(W J)^+ W e`` with ``W = diag(weights)``: the same step when the truncation drops nothing, but a weak row (the
    disparity, whose px/rad is several times smaller than the image position's with a 7 cm baseline) is then not
    dropped by the 10 % rule. Not in the thesis; ones reproduce it.
    """
    if mode not in STEP_MODES:
        raise ValueError(f"mode must be one of {STEP_MODES}, got {mode!r}")
    J = np.asarray(J, dtype=float)
    w = np.ones(J.shape[0]) if weights is None else np.asarray(weights, dtype=float).reshape(-1)
    full = pinv(w[:, None] * J, rel) @ (w * np.asarray(error, dtype=float).reshape(-1))
    norm = float(np.linalg.norm(full))
    if not norm > 0.0 or not np.isfinite(norm):
        return np.zeros(full.shape)
    if mode == "clipped" and norm <= K:
        return full
    return K * full / norm


def model_quality(mq: float, dy: Any, predicted: Any, params: GraspServoParams) -> float:
    """The thesis' ``mq(t) = mq(t-1) + gamma <dy, J dtheta>`` as ``gamma_decay mq + gamma s``.

    ``s`` is the cosine between the observed ``dy`` and the predicted ``J dtheta`` (``mq_mode="cosine"``; 0 when
    either is zero) or their inner product in px^2 (``"raw"``). From ``mq = 0`` the result is positive exactly when
    the angle between them is under 90 degrees.
    """
    dy = np.asarray(dy, dtype=float).reshape(-1)
    predicted = np.asarray(predicted, dtype=float).reshape(-1)
    s = float(dy @ predicted)
    if params.mq_mode == "cosine":
        nn = float(np.linalg.norm(dy) * np.linalg.norm(predicted))
        s = s / nn if nn > 0.0 else 0.0
    return params.gamma_decay * float(mq) + params.gamma * s


def update_region(region: Region, dtheta: Any, dy: Any, params: GraspServoParams) -> Region:
    """Table 3.1 step 4: mq, then Broyden (eq. 2.15) with ``alpha = alpha_good if mq > 0 else alpha_bad``::

        J <- J + alpha (dy - J dtheta) dtheta^T / (dtheta^T dtheta)

    ``dtheta`` (``(n,)``, rad) is the joint change, ``dy`` (``(m,)``, px) the feature change it caused. Returns
    ``region`` itself when ``||dtheta|| < min_motion`` (small-motion guard).
    """
    dtheta = np.asarray(dtheta, dtype=float).reshape(-1)
    dy = np.asarray(dy, dtype=float).reshape(-1)
    m, n = region.J.shape
    if dtheta.size != n or dy.size != m:
        raise ValueError(f"dtheta must have {n} and dy {m} elements, got {dtheta.size} and {dy.size}")
    denom = float(dtheta @ dtheta)
    if not np.linalg.norm(dtheta) >= params.min_motion or denom == 0.0:
        return region
    predicted = region.J @ dtheta
    mq = model_quality(region.mq, dy, predicted, params)
    alpha = params.alpha_good if mq > 0.0 else params.alpha_bad
    J = region.J + alpha * np.outer(dy - predicted, dtheta) / denom
    return replace(region, J=J, mq=mq, n_updates=region.n_updates + 1)


# ---------------------------------------------------------------------------------------------------------------------
# The loop
# ---------------------------------------------------------------------------------------------------------------------


def init_state(params: GraspServoParams, J0: Any, x0: Any = None) -> LocalJacobiansState:
    """A state with no region (the first :func:`step` founds one at its ``x`` with ``J0``), or one at ``x0``.

    ``J0``: ``(m, n)`` initial Jacobian [px/rad], e.g. learned in stage 1 or a rough guess.
    """
    J0 = _array(J0, name="J0", ndim=2)
    regions: tuple[Region, ...] = ()
    if x0 is not None:
        regions = (Region(x=np.asarray(x0, dtype=float).reshape(-1), D=params.D, J=J0),)
    return LocalJacobiansState(params=params, J0=J0, regions=regions)


def start(state: LocalJacobiansState) -> LocalJacobiansState:
    """A new servo episode: the regions (and what they learned) kept, the counters and pending sample cleared."""
    return LocalJacobiansState(params=state.params, J0=state.J0, regions=state.regions)


def step(
    state: LocalJacobiansState, theta: Any, y: Any, y_star: Any, x: Any = None, blocked: Any = None,
    avoid: LimitAvoidance | None = None,
) -> LocalJacobiansState:
    """One iteration of Table 3.1 on the observation ``(theta, y)``; the new state's ``command`` is the joint
    displacement to apply next (zeros unless ``outcome == "running"``).

    Args:
        state: the previous state.
        theta: ``(n,)`` measured joints [rad].
        y: ``(m,)`` measured hand features [px] (:func:`skills.stereo.stereo_features`), or None when lost.
        y_star: ``(m,)`` desired features [px].
        x: ``(k,)`` selection state; default ``theta``.
        blocked: ``(n,)`` bool, joints that cannot move now (at a joint limit: the body clamped their command);
            their columns are left out of the inversion, so the other joints do the step (not in the thesis; as
            :func:`skills.servo.without_joints` for the section 2.4 servo). Default: none.
        avoid: joint-limit avoidance (:mod:`skills.joint_limits`), added to the step in the null space of the
            region's Jacobian (all joints: a blocked joint may move back inside its range). Default: none (the
            thesis).

    Order: the region used for the previous command is updated with the measured ``(theta - last_theta,
    y - last_y)`` (steps 3-4); then the stop test (step 5), the iteration limit, region choice (step 1) and the
    control law (step 2).
    """
    p = state.params
    n = state.n_joints
    theta = np.asarray(theta, dtype=float).reshape(-1)
    if theta.size != n or not np.all(np.isfinite(theta)):
        raise ValueError(f"theta must be {n} finite values")
    free = None if blocked is None else ~np.asarray(blocked, dtype=bool).reshape(-1)
    if free is not None and free.size != n:
        raise ValueError(f"blocked must have {n} elements")
    zero = np.zeros(n)
    base = replace(state, command=zero, last_theta=None, last_y=None, active=None)
    if y is None:
        return replace(base, outcome="lost", error=float("nan"))
    y = np.asarray(y, dtype=float).reshape(-1)
    y_star = np.asarray(y_star, dtype=float).reshape(-1)
    if y.size != state.n_features or y_star.size != state.n_features:
        raise ValueError(f"y and y_star must have {state.n_features} elements")
    if not np.all(np.isfinite(y)):
        return replace(base, outcome="lost", error=float("nan"))

    regions = state.regions
    if state.active is not None and state.last_theta is not None and state.last_y is not None:
        i = state.active
        updated = update_region(regions[i], theta - state.last_theta, y - state.last_y, p)
        regions = regions[:i] + (updated,) + regions[i + 1:]

    e = y_star - y
    err = float(np.linalg.norm(e))
    base = replace(base, regions=regions, error=err)
    if err < p.E:
        return replace(base, outcome="converged")
    if state.iteration >= p.max_iterations:
        return replace(base, outcome="unreachable")

    regions, i, created = select_region(regions, theta if x is None else x, p, state.J0)
    J = regions[i].J
    if free is not None:
        J = J * free[None, :]
    dtheta = control_step(J, e, p.K, p.step_mode, p.rel, p.weights)
    if free is not None:
        dtheta = np.where(free, dtheta, 0.0)  # exactly still (the pseudo-inverse leaves ~1e-17)
    base = replace(base, regions=regions, n_created=state.n_created + int(created))
    if not np.linalg.norm(dtheta) >= p.min_motion:
        return replace(base, outcome="singular")
    if avoid is not None:
        dtheta = dtheta + avoid.step(regions[i].J, theta, p.K, p.rel, p.weights)
    return replace(base, command=dtheta, outcome="running", active=i, last_theta=theta, last_y=y,
                   iteration=state.iteration + 1)


class LocalJacobianServo:
    """Thin wrapper: the parameters in the object, everything that changes in the returned state."""

    def __init__(self, params: GraspServoParams) -> None:
        self.params = params

    def init(self, J0: Any, x0: Any = None) -> LocalJacobiansState:
        return init_state(self.params, J0, x0)

    def start(self, state: LocalJacobiansState) -> LocalJacobiansState:
        return start(state)

    def step(self, state: LocalJacobiansState, theta: Any, y: Any, y_star: Any, x: Any = None,
             blocked: Any = None, avoid: LimitAvoidance | None = None) -> LocalJacobiansState:
        return step(state, theta, y, y_star, x, blocked, avoid)

    @staticmethod
    def from_dict(d: dict[str, Any]) -> LocalJacobiansState:
        return LocalJacobiansState.from_dict(d)
