"""Grasp affordances learned by trying: ``p(G | O)`` from the robot's own grasps (thesis sections 3.1.4, 3.2.1, 3.2.3).

Section 3.1.4: once the robot can reach and grasp, it explores the objects and learns their affordances. Section
3.2.1: the *canonical neurons* of area F5 fire for an object by the grasp types it affords; section 3.2.3 models them
as the prior ``p(G_i | O_k)`` of the grasp recogniser (eq. 3.1), "estimated by the relative frequency" of the grasps.
Here the grasps are the robot's own, and only the *successful* ones count (issue 10): an object affords the grasp
types with which the robot managed to hold it.

State: per object (any string, e.g. ``"small_sphere"``) and grasp type (:data:`GRASPS`: ``"precision"``, ``"power"``),
the number of tries and of successes. Everything is a pure function over an immutable, JSON-serialisable
:class:`AffordanceState`::

    state = AffordanceState()
    state = update(state, "small_sphere", "precision", success=True)     # a new state
    p_grasp_given_object(state, "small_sphere")   # {"precision": 1.0, "power": 0.0}
    success_rate(state, "small_sphere", "power")  # successes / tries, None before the first try

The two numbers answer different questions. ``p(G | O)`` (normalised over grasp types) says *which* grasp the object
affords, relative to the others: with ``s_g`` the successes of grasp ``g`` on the object, ``S = sum_g s_g``, the
prior ``pi_g`` (uniform by default) and the additive (Laplace) smoothing ``a >= 0`` (pseudo-successes per grasp type)::

    p(g | O) = (s_g + a |G| pi_g) / (S + a |G|)

With ``a = 0`` (the default) this is the plain relative frequency of successful grasps the issue asks for; with a
uniform prior and ``a = 1`` it is Laplace's rule of succession. With no success yet on the object (also an object never
tried) and ``a = 0`` the frequency is undefined and the function returns the prior (uniform by default): no evidence,
no preference. The success rate ``s_g / n_g`` (``n_g`` tries) says how *reliably* a grasp holds the object;
:func:`affords` thresholds it, with a minimum number of tries (the stage-2 gate asks for 10 per object and grasp type).

:class:`Affordances` is a thin mutable holder of a state and the hyper-parameters, for actors.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

__all__ = [
    "GRASPS",
    "GraspCounts",
    "AffordanceState",
    "Affordances",
    "update",
    "counts",
    "p_grasp_given_object",
    "success_rate",
    "affords",
    "afforded_grasps",
    "p_table",
    "tries_table",
    "check_grasp",
]

GRASPS: tuple[str, ...] = ("precision", "power")
"""The grasp types (thesis section 3.2.4, Fig. 3.4): precision grip (fingertips only) and power grasp (palm and all
fingers)."""


def check_grasp(grasp: str) -> str:
    """``grasp`` if it is one of :data:`GRASPS`, else a ``ValueError`` naming the valid ones."""
    if grasp not in GRASPS:
        raise ValueError(f"unknown grasp type {grasp!r}: must be one of {', '.join(map(repr, GRASPS))}")
    return grasp


def _check_object(obj: str) -> str:
    if not isinstance(obj, str) or not obj:
        raise ValueError(f"object must be a non-empty string, got {obj!r}")
    return obj


@dataclass(frozen=True)
class GraspCounts:
    """Tries and successes of one grasp type on one object (``0 <= successes <= tries``)."""

    tries: int = 0
    successes: int = 0

    def __post_init__(self) -> None:
        for name in ("tries", "successes"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"{name} must be an int, got {value!r}")
        if not 0 <= self.successes <= self.tries:
            raise ValueError(f"need 0 <= successes <= tries, got successes={self.successes}, tries={self.tries}")


_NONE = GraspCounts()


def _freeze(table: Mapping[str, Mapping[str, GraspCounts]]) -> Mapping[str, Mapping[str, GraspCounts]]:
    frozen: dict[str, Mapping[str, GraspCounts]] = {}
    for obj in sorted(table):
        per_grasp = table[obj]
        for grasp in per_grasp:
            check_grasp(grasp)
        row = {}
        for g in GRASPS:
            c = per_grasp.get(g, _NONE)
            if not isinstance(c, GraspCounts):
                raise ValueError(f"counts of {obj!r}/{g!r} must be GraspCounts, got {type(c).__name__}")
            row[g] = c
        frozen[_check_object(obj)] = MappingProxyType(row)
    return MappingProxyType(frozen)


@dataclass(frozen=True)
class AffordanceState:
    """The counts: object -> grasp type -> :class:`GraspCounts`, every grasp type of :data:`GRASPS` present for
    every object listed (missing ones are zero). Read-only; :func:`update` returns a new state."""

    table: Mapping[str, Mapping[str, GraspCounts]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "table", _freeze(self.table))

    @property
    def objects(self) -> tuple[str, ...]:
        """The objects tried at least once, sorted."""
        return tuple(self.table)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe: ``{"grasps": [...], "counts": {object: {grasp: {"tries": n, "successes": s}}}}``."""
        return {
            "grasps": list(GRASPS),
            "counts": {obj: {g: {"tries": c.tries, "successes": c.successes} for g, c in row.items()}
                       for obj, row in self.table.items()},
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> AffordanceState:
        """Inverse of :meth:`to_dict` (a ``ValueError`` on unknown grasp types or inconsistent counts)."""
        grasps = tuple(d.get("grasps", GRASPS))
        for g in grasps:
            check_grasp(g)
        table = {obj: {g: GraspCounts(tries=int(c["tries"]), successes=int(c["successes"])) for g, c in row.items()}
                 for obj, row in d["counts"].items()}
        return cls(table)


def counts(state: AffordanceState, obj: str, grasp: str) -> GraspCounts:
    """Tries and successes of ``grasp`` on ``obj`` (zeros for an object or grasp never tried)."""
    check_grasp(grasp)
    row = state.table.get(obj)
    return row[grasp] if row is not None else _NONE


def update(state: AffordanceState, obj: str, grasp: str, success: bool) -> AffordanceState:
    """A new state with one more try of ``grasp`` on ``obj``, successful or not."""
    check_grasp(grasp)
    _check_object(obj)
    old = counts(state, obj, grasp)
    new = GraspCounts(tries=old.tries + 1, successes=old.successes + (1 if success else 0))
    table = {o: dict(row) for o, row in state.table.items()}
    table.setdefault(obj, {})[grasp] = new
    return AffordanceState(table)


def _prior(prior: Mapping[str, float] | None) -> dict[str, float]:
    if prior is None:
        return {g: 1.0 / len(GRASPS) for g in GRASPS}
    for g in prior:
        check_grasp(g)
    values = {g: float(prior.get(g, 0.0)) for g in GRASPS}
    total = sum(values.values())
    if any(not v >= 0.0 for v in values.values()) or not total > 0.0:
        raise ValueError(f"prior must be non-negative with a positive sum, got {dict(prior)!r}")
    return {g: v / total for g, v in values.items()}


def p_grasp_given_object(state: AffordanceState, obj: str, smoothing: float = 0.0,
                         prior: Mapping[str, float] | None = None) -> dict[str, float]:
    """``p(G | O = obj)``: {grasp type: probability}, summing to 1 (thesis eq. 3.1's prior, section 3.2.3).

    The relative frequency of the *successful* grasps of each type on ``obj``, normalised over the grasp types, with
    ``smoothing`` pseudo-successes per grasp type spread by ``prior`` (see the module docstring). ``prior``: {grasp:
    weight}, normalised here, missing grasps 0; ``None`` = uniform. With no success on ``obj`` yet (or ``obj``
    unknown) and ``smoothing == 0`` the result is the prior, uniform by default.
    """
    if not smoothing >= 0.0:
        raise ValueError(f"smoothing must be >= 0, got {smoothing!r}")
    pi = _prior(prior)
    s = {g: counts(state, obj, g).successes for g in GRASPS}
    total = sum(s.values()) + smoothing * len(GRASPS)
    if total <= 0.0:
        return pi
    return {g: (s[g] + smoothing * len(GRASPS) * pi[g]) / total for g in GRASPS}


def success_rate(state: AffordanceState, obj: str, grasp: str) -> float | None:
    """Successes / tries of ``grasp`` on ``obj`` in ``[0, 1]``; ``None`` when it was never tried."""
    c = counts(state, obj, grasp)
    return c.successes / c.tries if c.tries else None


def affords(state: AffordanceState, obj: str, grasp: str, threshold: float = 0.5, min_tries: int = 10) -> bool:
    """Whether ``obj`` affords ``grasp``: tried at least ``min_tries`` times with a success rate above ``threshold``.

    ``False`` with fewer tries (not enough evidence yet, whatever the rate).
    """
    c = counts(state, obj, grasp)
    return c.tries >= min_tries and c.tries > 0 and c.successes / c.tries > threshold


def afforded_grasps(state: AffordanceState, obj: str, threshold: float = 0.5, min_tries: int = 10) -> tuple[str, ...]:
    """The grasp types ``obj`` affords (:func:`affords`), in the order of :data:`GRASPS`."""
    return tuple(g for g in GRASPS if affords(state, obj, g, threshold, min_tries))


def p_table(state: AffordanceState, objects: Iterable[str] | None = None, smoothing: float = 0.0,
            prior: Mapping[str, float] | None = None) -> dict[str, dict[str, float]]:
    """{object: {grasp: p(grasp | object)}} for ``objects`` (default: those tried)."""
    objs = state.objects if objects is None else tuple(objects)
    return {o: p_grasp_given_object(state, o, smoothing, prior) for o in objs}


def tries_table(state: AffordanceState, objects: Iterable[str] | None = None) -> dict[str, dict[str, int]]:
    """{object: {grasp: tries}} for ``objects`` (default: those tried)."""
    objs = state.objects if objects is None else tuple(objects)
    return {o: {g: counts(state, o, g).tries for g in GRASPS} for o in objs}


class Affordances:
    """Mutable holder of an :class:`AffordanceState` and the hyper-parameters of the functions above.

    Args:
        smoothing: additive pseudo-successes per grasp type in :meth:`p` (0 = plain relative frequency).
        threshold, min_tries: of :meth:`affords`.
        state: the initial counts (default: none).
    """

    def __init__(self, smoothing: float = 0.0, threshold: float = 0.5, min_tries: int = 10,
                 state: AffordanceState | None = None) -> None:
        if not smoothing >= 0.0:
            raise ValueError(f"smoothing must be >= 0, got {smoothing!r}")
        self.smoothing = float(smoothing)
        self.threshold = float(threshold)
        self.min_tries = int(min_tries)
        self.state = state if state is not None else AffordanceState()

    def update(self, obj: str, grasp: str, success: bool) -> None:
        self.state = update(self.state, obj, grasp, success)

    def p(self, obj: str) -> dict[str, float]:
        return p_grasp_given_object(self.state, obj, self.smoothing)

    def success_rate(self, obj: str, grasp: str) -> float | None:
        return success_rate(self.state, obj, grasp)

    def affords(self, obj: str, grasp: str) -> bool:
        return affords(self.state, obj, grasp, self.threshold, self.min_tries)
