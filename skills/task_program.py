"""Program-level imitation: segment a demonstration of moving objects into grasps, releases and world states
(Lopes 2006, section 4.2 "Program-level imitation", Figs. 4.5 and 4.6; the experiment of section 4.3.3).

The thesis: "We assume that every object can have two movement models: 'rest' and 'moving'. When an object is being
moved, it has the same velocity as the hand. Object grasping is detected in two situations: i) when it starts to
move, ii) when it is occluded by the hand. Detecting object releasing is done by detecting a previously grasped
object becoming static while the hand moves away." and "The task is then codified in a sequence of world states, the
transitions between states are done by grasp or release a given object. Each state describes the objects spatial
relations (A between B and C; A right of B or A left of B) and metric positions." Here:

1. **Input**, one :class:`Frame` per video frame: its time ``time`` [s, the caller's clock, strictly increasing],
   the hand's position (``None`` when the hand is not found) and each object's observed position (``None``, or
   absent, when it is not seen, e.g. occluded). Positions are ``(D,)`` vectors (``D`` = 2 or 3, the same for all) in
   one common frame, image pixels or metres: the functions are frame-agnostic and every distance is in **the
   caller's units**. The defaults of :class:`TrackerConfig` are in metres (table-top objects about 5 cm across, a
   hand about 10 cm, positions known within a few mm); in pixels, pass thresholds in pixels.
2. **Tracking, one tracker per object with the two motion models** (:class:`ObjectTrack`, state
   :class:`ObjectState`, the finite-state machine of Fig. 4.5):

   * ``REST``: the object is static; its position is the running mean of its observations within
     ``move_threshold / 2`` of it (the "rest band"). The last such observation, with the hand's position at that
     time, is the **anchor** of a possible grasp.
   * ``REST -> GRASPED`` by **motion** (cue :attr:`Cue.MOTION`): an observation farther than ``move_threshold``
     from the rest position while the object follows the hand: its displacement since the anchor ``d_o`` and the
     hand's over the same time ``d_h`` agree, ``|d_o - d_h| <= follow_tolerance * max(|d_o|, |d_h|)`` (the mean
     velocities over that interval agree within that fraction). When the hand was not seen at the anchor or now the
     test cannot be made and the grasp is accepted ("the hand is the only active element in the scene"). A
     displaced object that does not follow the hand is not grasped; if it stays so for ``rest_frames`` observations
     (pushed, or the tracker jumped) it is re-anchored at its new place, with no event. The grasp is marked at the
     anchor's time and the rest position: the point of the object's trajectory where it left its rest.
   * ``REST -> GRASPED`` by **occlusion** (cue :attr:`Cue.OCCLUSION`): the object is not seen while the hand is seen
     within ``occlusion_radius`` of its rest position; marked at that frame. (Unseen with the hand away or unseen:
     it stays at rest where it was, occluded by something else.)
   * ``GRASPED``: the "moving" model, the object has the hand's velocity: its position is its observation, or,
     while unseen, the hand's position plus the object-hand offset last observed while it moved.
   * ``GRASPED -> REST``, **release** (cue :attr:`Cue.STILL`): the object is static, its mean velocity over its last
     ``rest_frames`` observations ``|p_last - p_first| / (t_last - t_first)`` at most ``rest_velocity``, while the
     hand is seen farther from it than the in-hand offset plus ``hand_away`` (the hand has let go and moved away;
     an unseen hand is not known to be away, so it defers the decision). The release is marked at the start of the
     still run (the first frame of the first static window), at the mean of the run's observations (noise
     averages out: the new rest position).

3. **World states** (:class:`WorldState`, Fig. 4.6): every object's metric position and the spatial relations
   between objects (:func:`spatial_relations`) along one axis chosen by the caller (:class:`RelationAxis`; in the
   robot's frame ``y`` is left, the default; in an image ``u`` grows to the right, so pass
   ``RelationAxis(axis=0, left_positive=False)``): "A left of B" and, equivalently, "B right of A" when A's
   coordinate is more to the left by more than ``margin``; "A between B and C" when A's coordinate is strictly
   between B's and C's, by more than ``margin`` from each. A state is recorded **at the start** (the world as seen
   up to the first grasp, so the rest positions average every frame before it) and **after each release**. Two
   consecutive states may have the same relations and different positions (the thesis' last step: "the task
   sub-goal consists in changing the absolute position of one object, since the demonstrator did not affect the
   objects' relative spatial relations").
4. **Task description** (:class:`TaskDescription`, :func:`describe_task`): the chain of states and one
   :class:`Move` per grasp/release pair of an object (where it was grasped, where it was released), in the order of
   the grasps, plus the final relations; :func:`replay_actions` spells it as the robot's program of section 4.3.3
   ("Foveate on object A, Grasp Object A, Foveate on position 0, Release Object A", ...). A grasp not yet released
   gives no move.
5. **Evaluation**: :func:`relations_equal`, :func:`task_success` (same relations and every object's final position
   within ``tol`` of the demonstration's: the two metrics of Fig. 4.13, "object ordering and metric position"), and
   :func:`score_events` (precision, recall and timing of detected events against a script).

House style: pure functions on explicit immutable state, ``update(state, frame) -> (state, events)``
(:func:`new_state`, :func:`update`), frozen dataclasses with JSON-compatible ``to_dict()`` / ``from_dict()``, and a
thin :class:`TaskSegmenter` holding the state. Events come out online, at the frame where they are decided
(``detected_time``), and carry the point they mark (``time``), which may be a few frames earlier.

Known limits: a hand passing over a resting object, hiding it, is taken for a grasp; the object is then released
where it was, a move of (nearly) zero length. Objects are tracked by name: the caller's observer does the data
association. An object never seen has no position and takes no part in the relations.
"""

from __future__ import annotations

import enum
import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from types import MappingProxyType
from typing import Any

import numpy as np

__all__ = [
    "ObjectState",
    "EventKind",
    "Cue",
    "RelationKind",
    "Verb",
    "TrackerConfig",
    "RelationAxis",
    "Frame",
    "TaskEvent",
    "Relation",
    "WorldState",
    "ObjectTrack",
    "SegmenterState",
    "Move",
    "Action",
    "TaskDescription",
    "EventScore",
    "spatial_relations",
    "world_state",
    "new_state",
    "update",
    "current_world_state",
    "world_states",
    "confirmed_events",
    "describe_task",
    "replay_actions",
    "relations_equal",
    "task_success",
    "score_events",
    "TaskSegmenter",
]

Vec = tuple[float, ...]


class ObjectState(enum.Enum):
    """An object's motion model (Fig. 4.5): at rest, or moved by the hand (it has the hand's velocity)."""

    REST = "rest"
    GRASPED = "grasped"


class EventKind(enum.Enum):
    GRASP = "grasp"
    RELEASE = "release"


class Cue(enum.Enum):
    """What decided an event: the object started moving with the hand, vanished under the hand, or became static
    while the hand moved away."""

    MOTION = "motion"
    OCCLUSION = "occlusion"
    STILL = "still"


class RelationKind(enum.Enum):
    LEFT_OF = "left of"
    RIGHT_OF = "right of"
    BETWEEN = "between"


class Verb(enum.Enum):
    """The robot's replay primitives of section 4.3.3."""

    FOVEATE_OBJECT = "foveate on object"
    GRASP = "grasp object"
    FOVEATE_POSITION = "foveate on position"
    RELEASE = "release object"


# --------------------------------------------------------------------------------------------------- small helpers


def _vec(p: object, what: str, dim: int | None = None) -> Vec | None:
    """A position as a tuple of floats; ``None`` or any non-finite coordinate: not seen."""
    if p is None:
        return None
    arr = np.asarray(p, dtype=float).reshape(-1)
    if arr.size < 1 or (dim is not None and arr.size != dim):
        want = f"{dim} coordinates" if dim is not None else "at least one coordinate"
        raise ValueError(f"{what}: expected {want}, got {p!r}")
    if not np.all(np.isfinite(arr)):
        return None
    return tuple(float(v) for v in arr)


def _dist(a: Vec, b: Vec) -> float:
    return float(np.linalg.norm(np.subtract(a, b)))


def _norm(a: Vec) -> float:
    return float(np.linalg.norm(a))


def _sub(a: Vec, b: Vec) -> Vec:
    return tuple(float(v) for v in np.subtract(a, b))


def _add(a: Vec, b: Vec) -> Vec:
    return tuple(float(v) for v in np.add(a, b))


def _opt_list(v: Vec | None) -> list[float] | None:
    return None if v is None else list(v)


def _opt_vec(v: Any) -> Vec | None:
    return None if v is None else tuple(float(x) for x in v)


def _opt_float(v: Any) -> float | None:
    return None if v is None else float(v)


# ------------------------------------------------------------------------------------------------ configuration


@dataclass(frozen=True)
class TrackerConfig:
    """Thresholds of the trackers, in the caller's units (defaults in metres and seconds for table-top objects).

    Attributes:
        move_threshold: displacement from the rest position that means the object moves (0.02 m: above the
            position noise, a few mm, by several standard deviations, and below any deliberate move, tens of cm).
            Observations within half of it refine the rest position.
        follow_tolerance: largest relative difference ``|d_o - d_h| / max(|d_o|, |d_h|)`` between the object's and
            the hand's displacements for the object to follow the hand (0.5: noise of a few mm on displacements of
            2-3 cm passes, a hand standing still or moving elsewhere does not).
        rest_velocity: mean speed over ``rest_frames`` observations below which a grasped object is static
            (0.1 m/s: a carried object moves at some 0.2-0.5 m/s; 2 mm noise over 5 frames at 30 Hz gives a speed
            noise of about 20 mm/s per axis).
        rest_frames: observations in the static window (5: 0.17 s at 30 Hz), also the frames a displaced object
            that does not follow the hand waits before it is re-anchored. At least 2.
        occlusion_radius: a resting object that vanishes while the hand is within this distance of it is grasped
            by occlusion (0.08 m: a hand about 10 cm across covers an object whose centre is within some 5-8 cm of
            the hand's).
        hand_away: how much farther than the in-hand offset the hand must be from a static grasped object for its
            release (0.05 m: an object's width; the hand opens and withdraws).
        max_hold_offset: the farthest a held object is from the hand (0.10 m: a hand's size). An object seen
            farther is not in the hand: its offset is not taken as the in-hand offset (it reappears from under the
            hand that has let go and withdrawn).
    """

    move_threshold: float = 0.02
    follow_tolerance: float = 0.5
    rest_velocity: float = 0.1
    rest_frames: int = 5
    occlusion_radius: float = 0.08
    hand_away: float = 0.05
    max_hold_offset: float = 0.10

    def __post_init__(self) -> None:
        for name in ("move_threshold", "follow_tolerance", "rest_velocity", "occlusion_radius", "hand_away",
                     "max_hold_offset"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"TrackerConfig: {name} must be positive and finite, got {v!r}")
        if int(self.rest_frames) != self.rest_frames or self.rest_frames < 2:
            raise ValueError(f"TrackerConfig: rest_frames must be an integer >= 2, got {self.rest_frames!r}")
        object.__setattr__(self, "rest_frames", int(self.rest_frames))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> TrackerConfig:
        return cls(**dict(d))


@dataclass(frozen=True)
class RelationAxis:
    """The axis of the spatial relations.

    Attributes:
        axis: index of the coordinate compared (1: ``y``, left in the robot's frame).
        left_positive: whether a larger coordinate is more to the left (True for the robot's ``y``; False for an
            image's ``u``).
        margin: coordinates closer than this are in no order (0.01 m: above the noise of a rest position, below an
            object's width), so noise cannot flip a relation between two objects side by side.
    """

    axis: int = 1
    left_positive: bool = True
    margin: float = 0.01

    def __post_init__(self) -> None:
        if int(self.axis) != self.axis or self.axis < 0:
            raise ValueError(f"RelationAxis: axis must be a non-negative integer, got {self.axis!r}")
        if not (math.isfinite(self.margin) and self.margin >= 0):
            raise ValueError(f"RelationAxis: margin must be >= 0, got {self.margin!r}")
        object.__setattr__(self, "axis", int(self.axis))
        object.__setattr__(self, "left_positive", bool(self.left_positive))

    def leftness(self, p: Vec) -> float:
        """The coordinate along the axis, signed so that larger is more to the left."""
        if self.axis >= len(p):
            raise ValueError(f"RelationAxis: axis {self.axis} but position {p!r} has {len(p)} coordinates")
        return p[self.axis] if self.left_positive else -p[self.axis]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> RelationAxis:
        return cls(**dict(d))


# ------------------------------------------------------------------------------------------------- observations


@dataclass(frozen=True, eq=False)
class Frame:
    """One frame of the demonstration.

    Attributes:
        time: [s] of the caller's clock.
        hand: the hand's ``(D,)`` position, or ``None`` when not found.
        objects: name -> ``(D,)`` position or ``None`` (not seen); a name left out is not seen.
    """

    time: float
    hand: Vec | None = None
    objects: Mapping[str, Vec | None] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not math.isfinite(self.time):
            raise ValueError(f"Frame: time must be finite, got {self.time!r}")
        object.__setattr__(self, "time", float(self.time))
        object.__setattr__(self, "hand", _vec(self.hand, "Frame.hand"))
        objs = {str(k): _vec(v, f"Frame.objects[{k!r}]") for k, v in dict(self.objects).items()}
        object.__setattr__(self, "objects", MappingProxyType(objs))


# -------------------------------------------------------------------------------------------------------- events


@dataclass(frozen=True)
class TaskEvent:
    """A grasp or a release of one object.

    Attributes:
        kind: :class:`EventKind`.
        obj: the object's name.
        time: [s] the point marked in the object's trajectory (where it left its rest; where it became static).
        position: the object's position at that point (caller's units), or ``None`` (e.g. in a script).
        detected_time: [s] the frame at which it was decided (``time`` when not given).
        cue: the :class:`Cue` that decided it, or ``None`` (e.g. in a script).
    """

    kind: EventKind
    obj: str
    time: float
    position: Vec | None = None
    detected_time: float | None = None
    cue: Cue | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", EventKind(self.kind))
        object.__setattr__(self, "time", float(self.time))
        object.__setattr__(self, "position", _vec(self.position, "TaskEvent.position"))
        object.__setattr__(self, "detected_time", float(self.time if self.detected_time is None
                                                         else self.detected_time))
        if self.cue is not None:
            object.__setattr__(self, "cue", Cue(self.cue))

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind.value, "obj": self.obj, "time": self.time, "position": _opt_list(self.position),
                "detected_time": self.detected_time, "cue": None if self.cue is None else self.cue.value}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> TaskEvent:
        return cls(EventKind(d["kind"]), str(d["obj"]), float(d["time"]), _opt_vec(d.get("position")),
                   _opt_float(d.get("detected_time")), None if d.get("cue") is None else Cue(d["cue"]))


# ----------------------------------------------------------------------------------------- relations and states


@dataclass(frozen=True)
class Relation:
    """A spatial relation: ``subject`` left of / right of ``objects[0]``, or between ``objects[0]`` and
    ``objects[1]`` (the two sorted by name, so "A between B and C" is "A between C and B")."""

    kind: RelationKind
    subject: str
    objects: tuple[str, ...]

    def __post_init__(self) -> None:
        kind = RelationKind(self.kind)
        objs = tuple(str(o) for o in self.objects)
        want = 2 if kind is RelationKind.BETWEEN else 1
        if len(objs) != want or self.subject in objs or len(set(objs)) != len(objs):
            raise ValueError(f"Relation: {kind.value} needs {want} other distinct object(s), got {self.objects!r}")
        object.__setattr__(self, "kind", kind)
        object.__setattr__(self, "objects", tuple(sorted(objs)))

    def __str__(self) -> str:
        return f"{self.subject} {self.kind.value} {' and '.join(self.objects)}"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind.value, "subject": self.subject, "objects": list(self.objects)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Relation:
        return cls(RelationKind(d["kind"]), str(d["subject"]), tuple(d["objects"]))


def spatial_relations(positions: Mapping[str, Sequence[float]],
                      axis: RelationAxis | None = None) -> frozenset[Relation]:
    """The relations between the objects at ``positions`` (name -> ``(D,)``) along ``axis`` (default
    :class:`RelationAxis`): for every ordered pair, "A left of B" and "B right of A" when A is more to the left by
    more than ``axis.margin``; for every object and pair of others, "A between B and C" when A's coordinate is
    strictly between theirs, more than ``margin`` from each."""
    axis = RelationAxis() if axis is None else axis
    left = {name: axis.leftness(tuple(float(v) for v in p)) for name, p in positions.items()}
    rels: set[Relation] = set()
    for a, b in itertools.permutations(sorted(left), 2):
        if left[a] - left[b] > axis.margin:
            rels.add(Relation(RelationKind.LEFT_OF, a, (b,)))
            rels.add(Relation(RelationKind.RIGHT_OF, b, (a,)))
    for a in sorted(left):
        for b, c in itertools.combinations(sorted(set(left) - {a}), 2):
            lo, hi = sorted((left[b], left[c]))
            if lo + axis.margin < left[a] < hi - axis.margin:
                rels.add(Relation(RelationKind.BETWEEN, a, (b, c)))
    return frozenset(rels)


@dataclass(frozen=True)
class WorldState:
    """One state of the task's chain (Fig. 4.6).

    Attributes:
        index: its place in the chain (0: the start).
        time: [s] when it holds (the first grasp's marked time for the start, the release's for the others).
        positions: name -> ``(D,)`` metric position (caller's units) of every object seen so far.
        relations: :func:`spatial_relations` of ``positions``.
        held: the objects grasped at that time (their positions are then in the hand's).
        after: the release that led to it (``None`` for the start).
    """

    index: int
    time: float
    positions: Mapping[str, Vec]
    relations: frozenset[Relation]
    held: frozenset[str] = frozenset()
    after: TaskEvent | None = None

    def __post_init__(self) -> None:
        pos = {str(k): _vec(v, f"WorldState.positions[{k!r}]") for k, v in dict(self.positions).items()}
        if any(v is None for v in pos.values()):
            raise ValueError("WorldState: positions must be finite")
        object.__setattr__(self, "index", int(self.index))
        object.__setattr__(self, "time", float(self.time))
        object.__setattr__(self, "positions", MappingProxyType(pos))
        object.__setattr__(self, "relations", frozenset(self.relations))
        object.__setattr__(self, "held", frozenset(self.held))

    def relation_strings(self) -> list[str]:
        """The relations as sorted sentences ("A left of B", "A between B and C")."""
        return sorted(str(r) for r in self.relations)

    def to_dict(self) -> dict[str, Any]:
        return {"index": self.index, "time": self.time, "positions": {k: list(v) for k, v in self.positions.items()},
                "relations": [r.to_dict() for r in sorted(self.relations, key=str)], "held": sorted(self.held),
                "after": None if self.after is None else self.after.to_dict()}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> WorldState:
        return cls(int(d["index"]), float(d["time"]), {k: tuple(v) for k, v in d["positions"].items()},
                   frozenset(Relation.from_dict(r) for r in d["relations"]), frozenset(d.get("held", ())),
                   None if d.get("after") is None else TaskEvent.from_dict(d["after"]))


def world_state(positions: Mapping[str, Sequence[float]], axis: RelationAxis | None = None, *, time: float = 0.0,
                index: int = 0, held: Iterable[str] = (), after: TaskEvent | None = None) -> WorldState:
    """A :class:`WorldState` of ``positions`` with its relations along ``axis`` (e.g. the robot's replay result,
    for :func:`task_success`)."""
    pos = {k: tuple(float(v) for v in p) for k, p in positions.items()}
    return WorldState(index, time, pos, spatial_relations(pos, axis), frozenset(held), after)


# ---------------------------------------------------------------------------------------------------- trackers


@dataclass(frozen=True)
class ObjectTrack:
    """The tracker of one object (serialisable; see the module docstring for the rules).

    Attributes:
        name: the object's name.
        mode: :class:`ObjectState`.
        position: current estimate (rest mean at rest; observation or hand + offset when grasped), ``None`` before
            it is first seen.
        rest_count: observations averaged in the rest position.
        anchor_time, anchor_obs, anchor_hand: the last observation in the rest band, and the hand then (or None).
        unfollowed: consecutive displaced observations that did not follow the hand.
        offset: object minus hand while grasped (last observed while moving), or None.
        history: the last ``rest_frames`` ``(time, position)`` observations while grasped.
        still_since: start of the current still run while grasped, or None.
        still_sum, still_count: sum and number of the still run's observations.
    """

    name: str
    mode: ObjectState = ObjectState.REST
    position: Vec | None = None
    rest_count: int = 0
    anchor_time: float | None = None
    anchor_obs: Vec | None = None
    anchor_hand: Vec | None = None
    unfollowed: int = 0
    offset: Vec | None = None
    history: tuple[tuple[float, Vec], ...] = ()
    still_since: float | None = None
    still_sum: Vec | None = None
    still_count: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "mode": self.mode.value, "position": _opt_list(self.position),
                "rest_count": self.rest_count, "anchor_time": self.anchor_time,
                "anchor_obs": _opt_list(self.anchor_obs), "anchor_hand": _opt_list(self.anchor_hand),
                "unfollowed": self.unfollowed, "offset": _opt_list(self.offset),
                "history": [[t, list(p)] for t, p in self.history], "still_since": self.still_since,
                "still_sum": _opt_list(self.still_sum), "still_count": self.still_count}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ObjectTrack:
        return cls(str(d["name"]), ObjectState(d["mode"]), _opt_vec(d["position"]), int(d["rest_count"]),
                   _opt_float(d["anchor_time"]), _opt_vec(d["anchor_obs"]), _opt_vec(d["anchor_hand"]),
                   int(d["unfollowed"]), _opt_vec(d["offset"]),
                   tuple((float(t), tuple(float(v) for v in p)) for t, p in d["history"]),
                   _opt_float(d["still_since"]), _opt_vec(d["still_sum"]), int(d["still_count"]))


def _anchor(tr: ObjectTrack, t: float, p: Vec, h: Vec | None, position: Vec, count: int) -> ObjectTrack:
    return replace(tr, mode=ObjectState.REST, position=position, rest_count=count, anchor_time=t, anchor_obs=p,
                   anchor_hand=h, unfollowed=0, offset=None, history=(), still_since=None, still_sum=None,
                   still_count=0)


def _follows(tr: ObjectTrack, p: Vec, h: Vec | None, cfg: TrackerConfig) -> bool:
    if h is None or tr.anchor_hand is None or tr.anchor_obs is None:
        return True  # cannot check: the hand is the only active element in the scene
    d_o = np.subtract(p, tr.anchor_obs)
    d_h = np.subtract(h, tr.anchor_hand)
    scale = max(float(np.linalg.norm(d_o)), float(np.linalg.norm(d_h)))
    return float(np.linalg.norm(d_o - d_h)) <= cfg.follow_tolerance * scale


def _grasped(tr: ObjectTrack, t: float, p: Vec, offset: Vec | None) -> ObjectTrack:
    return replace(tr, mode=ObjectState.GRASPED, position=p, unfollowed=0, offset=offset, history=((t, p),),
                   still_since=None, still_sum=None, still_count=0)


def _step_rest(tr: ObjectTrack, t: float, p: Vec | None, h: Vec | None,
               cfg: TrackerConfig) -> tuple[ObjectTrack, TaskEvent | None]:
    rest = tr.position
    if p is None:
        if rest is not None and h is not None and _dist(h, rest) <= cfg.occlusion_radius:
            ev = TaskEvent(EventKind.GRASP, tr.name, t, rest, t, Cue.OCCLUSION)
            tr = replace(tr, mode=ObjectState.GRASPED, unfollowed=0, offset=_sub(rest, h), history=(),
                         still_since=None, still_sum=None, still_count=0)
            return tr, ev
        return tr, None
    if rest is None:
        return _anchor(tr, t, p, h, p, 1), None
    d = _dist(p, rest)
    if d <= cfg.move_threshold / 2:
        n = tr.rest_count + 1
        mean = tuple(r + (q - r) / n for r, q in zip(rest, p, strict=True))
        return _anchor(tr, t, p, h, mean, n), None
    if d <= cfg.move_threshold:
        return replace(tr, unfollowed=0), None
    if _follows(tr, p, h, cfg):
        ev = TaskEvent(EventKind.GRASP, tr.name, tr.anchor_time if tr.anchor_time is not None else t, rest, t,
                       Cue.MOTION)
        return _grasped(tr, t, p, None if h is None else _sub(p, h)), ev
    if tr.unfollowed + 1 >= cfg.rest_frames:
        return _anchor(tr, t, p, h, p, 1), None  # pushed, or the tracker jumped: a new rest, no event
    return replace(tr, unfollowed=tr.unfollowed + 1), None


def _step_grasped(tr: ObjectTrack, t: float, p: Vec | None, h: Vec | None,
                  cfg: TrackerConfig) -> tuple[ObjectTrack, TaskEvent | None]:
    if p is None:
        # unseen, it may move: the static window starts again at its next sight (a window over the gap took the
        # hand's pause at the top of its lift and the block's first sight where it was set down, 13 cm apart over 2 s,
        # for "static", and put the release in the air where the hand had paused)
        tr = replace(tr, history=(), still_since=None, still_sum=None, still_count=0)
        if h is not None and tr.offset is not None:
            return replace(tr, position=_add(h, tr.offset)), None  # the moving model: it has the hand's velocity
        return tr, None
    hist = (*tr.history, (t, p))[-cfg.rest_frames:]
    (t0, p0), (t1, p1) = hist[0], hist[-1]
    static = len(hist) == cfg.rest_frames and _dist(p1, p0) <= cfg.rest_velocity * (t1 - t0)
    if static and tr.still_since is None:
        since, total, count = t0, tuple(float(v) for v in np.sum([q for _, q in hist], axis=0)), len(hist)
    elif static:
        since, total, count = tr.still_since, _add(tr.still_sum, p), tr.still_count + 1
    else:
        since, total, count = None, None, 0
    offset = tr.offset
    # the in-hand offset while the object moves with the hand: not once it is set down and the hand withdraws, nor
    # at its first sight after it was hidden under the hand (it may have been set down meanwhile): else the offset
    # grows with the hand's withdrawal and the hand is never "away"
    if tr.history:
        tp_, pp_ = tr.history[-1]
        moving = t > tp_ and _dist(p, pp_) > cfg.rest_velocity * (t - tp_)
    else:
        moving = offset is None
    if h is not None and since is None and moving and _dist(p, h) <= cfg.max_hold_offset:
        offset = _sub(p, h)
    if since is not None and h is not None:
        reach = 0.0 if offset is None else _norm(offset)
        if _dist(h, p) >= reach + cfg.hand_away:
            pos = tuple(v / count for v in total)
            ev = TaskEvent(EventKind.RELEASE, tr.name, since, pos, t, Cue.STILL)
            return _anchor(tr, t, p, h, pos, count), ev
    return replace(tr, position=p, offset=offset, history=hist, still_since=since, still_sum=total,
                   still_count=count), None


# ------------------------------------------------------------------------------------------------ the segmenter


@dataclass(frozen=True)
class SegmenterState:
    """Everything the segmentation carries from frame to frame (JSON-compatible through :meth:`to_dict`).

    Attributes:
        config, axis: the thresholds and the relations' axis.
        tracks: one :class:`ObjectTrack` per object, in the order of the names given to :func:`new_state`.
        time: [s] of the last frame, or None before the first.
        dim: ``D``, fixed by the first position seen, or None.
        hand: the hand's last seen position, or None.
        events: every event so far, in the order decided.
        states: the world states recorded so far (start, then one per release).
    """

    config: TrackerConfig
    axis: RelationAxis
    tracks: tuple[ObjectTrack, ...]
    time: float | None = None
    dim: int | None = None
    hand: Vec | None = None
    events: tuple[TaskEvent, ...] = ()
    states: tuple[WorldState, ...] = ()

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(tr.name for tr in self.tracks)

    def track(self, name: str) -> ObjectTrack:
        for tr in self.tracks:
            if tr.name == name:
                return tr
        raise KeyError(name)

    def to_dict(self) -> dict[str, Any]:
        return {"config": self.config.to_dict(), "axis": self.axis.to_dict(),
                "tracks": [tr.to_dict() for tr in self.tracks], "time": self.time, "dim": self.dim,
                "hand": _opt_list(self.hand), "events": [e.to_dict() for e in self.events],
                "states": [s.to_dict() for s in self.states]}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SegmenterState:
        return cls(TrackerConfig.from_dict(d["config"]), RelationAxis.from_dict(d["axis"]),
                   tuple(ObjectTrack.from_dict(t) for t in d["tracks"]), _opt_float(d.get("time")),
                   None if d.get("dim") is None else int(d["dim"]), _opt_vec(d.get("hand")),
                   tuple(TaskEvent.from_dict(e) for e in d.get("events", ())),
                   tuple(WorldState.from_dict(s) for s in d.get("states", ())))


def new_state(names: Iterable[str], config: TrackerConfig | None = None,
              axis: RelationAxis | None = None) -> SegmenterState:
    """The state before the first frame, tracking the objects ``names`` (distinct)."""
    names = tuple(str(n) for n in names)
    if len(set(names)) != len(names):
        raise ValueError(f"new_state: object names must be distinct, got {names!r}")
    return SegmenterState(TrackerConfig() if config is None else config, RelationAxis() if axis is None else axis,
                          tuple(ObjectTrack(n) for n in names))


def _snapshot(state: SegmenterState, tracks: Sequence[ObjectTrack], time: float, after: TaskEvent | None,
              index: int) -> WorldState:
    pos = {tr.name: tr.position for tr in tracks if tr.position is not None}
    held = frozenset(tr.name for tr in tracks if tr.mode is ObjectState.GRASPED)
    return WorldState(index, time, pos, spatial_relations(pos, state.axis), held, after)


def update(state: SegmenterState, frame: Frame) -> tuple[SegmenterState, tuple[TaskEvent, ...]]:
    """Track one frame; returns the new state and the events decided at this frame (in the objects' order)."""
    if state.time is not None and not frame.time > state.time:
        raise ValueError(f"update: frame time {frame.time} is not after the last one {state.time}")
    unknown = set(frame.objects) - set(state.names)
    if unknown:
        raise ValueError(f"update: unknown object(s) {sorted(unknown)}, tracking {list(state.names)}")
    dim = state.dim
    seen = [frame.hand, *frame.objects.values()]
    for p in seen:
        if p is not None:
            dim = len(p) if dim is None else dim
            if len(p) != dim:
                raise ValueError(f"update: positions must all have {dim} coordinates, got {p!r}")
    t, h, cfg = frame.time, frame.hand, state.config
    tracks, events = [], []
    for tr in state.tracks:
        p = frame.objects.get(tr.name)
        step = _step_rest if tr.mode is ObjectState.REST else _step_grasped
        tr, ev = step(tr, t, p, h, cfg)
        tracks.append(tr)
        if ev is not None:
            events.append(ev)
    states = list(state.states)
    for ev in events:
        if ev.kind is EventKind.GRASP and not states:
            states.append(_snapshot(state, state.tracks, ev.time, None, 0))
        elif ev.kind is EventKind.RELEASE:  # a grasp, hence the start state, came first
            states.append(_snapshot(state, tracks, ev.time, ev, len(states)))
    new = replace(state, tracks=tuple(tracks), time=t, dim=dim, hand=h if h is not None else state.hand,
                  events=state.events + tuple(events), states=tuple(states))
    return new, tuple(events)


def current_world_state(state: SegmenterState) -> WorldState:
    """The world as tracked now (not recorded in the chain)."""
    return _snapshot(state, state.tracks, state.time if state.time is not None else 0.0, None, len(state.states))


def world_states(state: SegmenterState) -> tuple[WorldState, ...]:
    """The chain of world states: the recorded ones, or, before any event, the current world as the start."""
    return state.states if state.states else (current_world_state(state),)


# ------------------------------------------------------------------------------------------- task description


@dataclass(frozen=True)
class Move:
    """One step of the task: the object grasped and the position where it was released.

    Attributes:
        obj: the object's name.
        to_position: where it was released (caller's units).
        from_position: where it was grasped.
        grasp_time, release_time: [s] the marked times of the two events.
    """

    obj: str
    to_position: Vec
    from_position: Vec | None = None
    grasp_time: float | None = None
    release_time: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"obj": self.obj, "to_position": list(self.to_position), "from_position": _opt_list(self.from_position),
                "grasp_time": self.grasp_time, "release_time": self.release_time}


@dataclass(frozen=True)
class Action:
    """One replay primitive: foveate on an object or a place, grasp or release an object.

    Attributes:
        verb: :class:`Verb`.
        obj: the object (for ``FOVEATE_OBJECT``, ``GRASP``, ``RELEASE``), or None.
        place: the place's number (for ``FOVEATE_POSITION``: the step's index), or None.
        position: where to look (the object's grasp position or the place), or None when unknown.
    """

    verb: Verb
    obj: str | None = None
    place: int | None = None
    position: Vec | None = None

    def __str__(self) -> str:
        return f"{self.verb.value} {self.place if self.verb is Verb.FOVEATE_POSITION else self.obj}"


@dataclass(frozen=True)
class TaskDescription:
    """The task for replay: the chain of world states and the moves between them.

    Attributes:
        states: the chain (start first; at least one).
        moves: one :class:`Move` per grasp/release pair, in the order of the grasps.
    """

    states: tuple[WorldState, ...]
    moves: tuple[Move, ...]

    @property
    def initial(self) -> WorldState:
        return self.states[0]

    @property
    def final(self) -> WorldState:
        return self.states[-1]

    @property
    def final_relations(self) -> frozenset[Relation]:
        return self.final.relations

    def to_dict(self) -> dict[str, Any]:
        return {"states": [s.to_dict() for s in self.states], "moves": [m.to_dict() for m in self.moves]}


def _pair_moves(events: Iterable[TaskEvent]) -> tuple[Move, ...]:
    open_grasps: dict[str, TaskEvent] = {}
    moves: list[tuple[float, Move]] = []
    for ev in events:
        if ev.kind is EventKind.GRASP:
            open_grasps[ev.obj] = ev
        elif ev.obj in open_grasps and ev.position is not None:
            g = open_grasps.pop(ev.obj)
            moves.append((g.time, Move(ev.obj, ev.position, g.position, g.time, ev.time)))
    return tuple(m for _, m in sorted(moves, key=lambda x: x[0]))


def confirmed_events(state: SegmenterState) -> tuple[TaskEvent, ...]:
    """The events of real moves, in the order decided: a grasp and its release less than ``move_threshold`` apart
    (the known limit: a hand passing over a resting object, hiding it, is taken for a grasp, and the object is
    released where it was) are dropped, and so is a grasp never released whose object is still within
    ``move_threshold`` of where it was grasped (the hand passed over it at the end)."""
    thr = state.config.move_threshold
    drop: set[int] = set()
    open_grasps: dict[str, int] = {}
    for i, ev in enumerate(state.events):
        if ev.kind is EventKind.GRASP:
            open_grasps[ev.obj] = i
        elif ev.obj in open_grasps:
            g = open_grasps.pop(ev.obj)
            a, b = state.events[g].position, ev.position
            if a is not None and b is not None and _dist(a, b) < thr:
                drop |= {g, i}
    for name, g in open_grasps.items():
        a, p = state.events[g].position, state.track(name).position
        if a is not None and p is not None and _dist(a, p) < thr:
            drop.add(g)
    return tuple(ev for i, ev in enumerate(state.events) if i not in drop)


def describe_task(state: SegmenterState) -> TaskDescription:
    """The task observed so far: :func:`world_states` and the moves of the grasp/release pairs, both of the
    :func:`confirmed_events` only (a state recorded after a dropped release is dropped)."""
    events = confirmed_events(state)
    kept = set(events)
    states = [s for s in world_states(state) if s.after is None or s.after in kept]
    states = [replace(s, index=i) for i, s in enumerate(states)]
    return TaskDescription(tuple(states), _pair_moves(events))


def replay_actions(task: TaskDescription) -> tuple[Action, ...]:
    """The robot's program (section 4.3.3): per move, foveate on the object, grasp it, foveate on the place (the
    move's index), release it."""
    out: list[Action] = []
    for i, m in enumerate(task.moves):
        out += [Action(Verb.FOVEATE_OBJECT, m.obj, None, m.from_position), Action(Verb.GRASP, m.obj),
                Action(Verb.FOVEATE_POSITION, None, i, m.to_position), Action(Verb.RELEASE, m.obj)]
    return tuple(out)


# -------------------------------------------------------------------------------------------------- evaluation


def relations_equal(state_a: WorldState, state_b: WorldState) -> bool:
    """Whether two world states have the same spatial relations (the "object ordering" metric)."""
    return state_a.relations == state_b.relations


def task_success(demo_final: WorldState, replay_final: WorldState, tol: float = 0.05) -> bool:
    """The replay reproduced the demonstration: the relations are equal and every object of the demonstration's
    final state is, in the replay's, within ``tol`` (caller's units; 0.05 m by default) of its demonstrated
    position (an object missing from the replay fails)."""
    if not relations_equal(demo_final, replay_final):
        return False
    for name, p in demo_final.positions.items():
        q = replay_final.positions.get(name)
        if q is None or len(q) != len(p) or _dist(p, q) > tol:
            return False
    return True


@dataclass(frozen=True)
class EventScore:
    """Detected events against a script.

    Attributes:
        precision: matched / detected (1.0 when nothing was detected).
        recall: matched / scripted (1.0 when nothing was scripted).
        mean_abs_lag: [s] mean ``|detected.time - scripted.time|`` of the matches (NaN when none).
        matches: ``(detected, scripted)`` pairs.
        missed: scripted events not matched.
        spurious: detected events not matched.
    """

    precision: float
    recall: float
    mean_abs_lag: float
    matches: tuple[tuple[TaskEvent, TaskEvent], ...]
    missed: tuple[TaskEvent, ...]
    spurious: tuple[TaskEvent, ...]


def score_events(detected: Sequence[TaskEvent], scripted: Sequence[TaskEvent], max_lag: float) -> EventScore:
    """Match ``detected`` to ``scripted`` one-to-one: a pair matches when kind and object agree and their marked
    times differ by at most ``max_lag`` [s]; pairs are taken greedily by time, the closest in time first (ties: the
    earlier scripted, then the earlier detected event)."""
    if not max_lag >= 0:
        raise ValueError(f"score_events: max_lag must be >= 0, got {max_lag!r}")
    cands = sorted((abs(d.time - s.time), s.time, d.time, j, i)
                   for i, d in enumerate(detected) for j, s in enumerate(scripted)
                   if d.kind is s.kind and d.obj == s.obj and abs(d.time - s.time) <= max_lag)
    used_d: set[int] = set()
    used_s: set[int] = set()
    pairs: list[tuple[int, int]] = []
    for _, _, _, j, i in cands:
        if i not in used_d and j not in used_s:
            used_d.add(i)
            used_s.add(j)
            pairs.append((i, j))
    pairs.sort(key=lambda ij: (scripted[ij[1]].time, ij[1]))
    matches = tuple((detected[i], scripted[j]) for i, j in pairs)
    lags = [abs(d.time - s.time) for d, s in matches]
    return EventScore(
        precision=len(matches) / len(detected) if detected else 1.0,
        recall=len(matches) / len(scripted) if scripted else 1.0,
        mean_abs_lag=float(np.mean(lags)) if lags else math.nan,
        matches=matches,
        missed=tuple(s for j, s in enumerate(scripted) if j not in used_s),
        spurious=tuple(d for i, d in enumerate(detected) if i not in used_d),
    )


# ---------------------------------------------------------------------------------------------------- the class


class TaskSegmenter:
    """Holds a :class:`SegmenterState` and feeds it frames.

    ``TaskSegmenter(["A", "B", "C"])``, then per frame ``update(time, hand, {"A": pa, "B": None, ...})`` (returns
    the events decided at that frame); :attr:`events`, :attr:`states` and :meth:`describe` give the results;
    :meth:`to_dict` / :meth:`from_dict` save and resume."""

    def __init__(self, names: Iterable[str], config: TrackerConfig | None = None,
                 axis: RelationAxis | None = None) -> None:
        self._state = new_state(names, config, axis)

    @classmethod
    def from_state(cls, state: SegmenterState) -> TaskSegmenter:
        seg = cls.__new__(cls)
        seg._state = state
        return seg

    @property
    def state(self) -> SegmenterState:
        return self._state

    def update(self, time: float, hand: Sequence[float] | None,
               objects: Mapping[str, Sequence[float] | None]) -> tuple[TaskEvent, ...]:
        self._state, events = update(self._state, Frame(time, hand, objects))
        return events

    def step(self, frame: Frame) -> tuple[TaskEvent, ...]:
        self._state, events = update(self._state, frame)
        return events

    @property
    def events(self) -> tuple[TaskEvent, ...]:
        return self._state.events

    @property
    def states(self) -> tuple[WorldState, ...]:
        return world_states(self._state)

    def describe(self) -> TaskDescription:
        return describe_task(self._state)

    def to_dict(self) -> dict[str, Any]:
        return self._state.to_dict()

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> TaskSegmenter:
        return cls.from_state(SegmenterState.from_dict(d))
