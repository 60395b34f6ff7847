"""Whether a grasp succeeded, judged from the robot's own senses only (thesis section 3.1.3; issue 10, "Success").

After the hand closes on the object it lifts; the grasp succeeded when **touch is held** and **the object rises with
the hand in both eyes**. No ground truth is used (the evaluator confirms the verdict separately from the simulator).

Inputs, one :class:`LiftTick` per tick of the lift window:

* ``touch``: the touch sensors in contact (names of :data:`TOUCH_SENSORS`: the fingertip pulps ``thumb``, ``index``,
  ``middle``, ``ring``, ``little`` and the ``palm`` pad, the keys of ``sim.robot.TOUCH_SENSORS``);
* ``object_px`` / ``hand_px``: per eye (``"left"``, ``"right"``), the image position ``(u, v)`` [px] of the object's
  colour blob and of the hand marker's blob, ``u`` to the right and ``v`` down (image rows), or ``None`` when the eye
  did not see it that tick.

The judgement (:func:`judge_grasp`; thresholds in :class:`GraspOutcomeParams`):

1. **Touch rule, per grasp type** (thesis section 3.2.4: a power grasp has "all the hand fingers and palm in contact",
   a precision grip "only the fingertips"): a *precision* grip holds when the thumb pulp and at least
   ``precision_min_fingers`` (1) other finger pulps touch; the palm is not required (nor, by default, forbidden:
   ``precision_allows_palm``). A *power* grasp holds when the palm and at least ``power_min_pulps`` (2) of the five
   pulps touch (not all five: the 5 cm box is narrower than the four fingers, which close beside it; measured in
   the simulator, a palm-down power grasp of it touches with the palm, the thumb and the index).
   The grip is **formed** when the rule holds on one of the window's first ``formed_within`` ticks.
2. **Held**: at least ``held_min_contacts`` (2) sensors touch on at least ``min_touch_fraction`` (90 %) of the
   window's ticks. (Not the type's rule throughout: once lifted, the object hangs in the fingers and leaves the palm.)
3. **Moving with the hand, in each eye**, over the ticks where that eye saw both blobs ("paired" ticks; at least
   ``min_seen_fraction`` of the window and at least 2): the object's image displacement ``||o_last - o_first||``
   [px] is at least ``min_move_px``, and the object follows the hand: the tracking error, the largest drift over the
   paired ticks of the object's image offset from the hand marker, ``max_t ||(o_t - h_t) - (o_0 - h_0)||`` [px], is
   at most ``max_tracking_error_px``. An object left on the table, pushed along, or dropped while the hand rises,
   drifts from the hand or stays put, and fails; so does one lifted in one eye's view only. (The displacement, not
   the rise ``v_first - v_last``, which is reported too: the eyes look down on the table at about 55 deg, so a
   lift by the elbow brings the hand mostly towards them and it rises only some 10 px in the image.)

Missing observations never raise: an unseen blob is a tick not paired for that eye; too few paired ticks in an eye
is a failure with its reason. The verdict is a frozen :class:`GraspOutcome` with every measure and the reasons.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from skills.affordances import check_grasp

__all__ = [
    "TOUCH_SENSORS",
    "FINGER_PULPS",
    "PULPS",
    "EYES",
    "LiftTick",
    "GraspOutcomeParams",
    "EyeLift",
    "GraspOutcome",
    "grip_holds",
    "eye_lift",
    "judge_grasp",
]

PULPS: tuple[str, ...] = ("thumb", "index", "middle", "ring", "little")
"""The five fingertip pulps (App. A.4: "pressure sensors in the fingers pulp and palm")."""
FINGER_PULPS: tuple[str, ...] = PULPS[1:]
"""The pulps that oppose the thumb in a precision grip."""
TOUCH_SENSORS: tuple[str, ...] = (*PULPS, "palm")
"""Every touch sensor, named as the keys of ``sim.robot.TOUCH_SENSORS``."""
EYES: tuple[str, ...] = ("left", "right")

Pixel = tuple[float, float]


def _pixel(p: object, what: str) -> Pixel | None:
    if p is None:
        return None
    arr = np.asarray(p, dtype=float).reshape(-1)
    if arr.size != 2:
        raise ValueError(f"{what} must be (u, v) or None, got {p!r}")
    if not np.all(np.isfinite(arr)):
        return None  # a NaN position is an unseen blob
    return (float(arr[0]), float(arr[1]))


def _per_eye(d: Mapping[str, object] | None, what: str) -> Mapping[str, Pixel | None]:
    d = {} if d is None else d
    unknown = set(d) - set(EYES)
    if unknown:
        raise ValueError(f"{what}: unknown eye(s) {sorted(unknown)}, must be {EYES}")
    return MappingProxyType({eye: _pixel(d.get(eye), f"{what}[{eye!r}]") for eye in EYES})


@dataclass(frozen=True, eq=False)
class LiftTick:
    """What the robot senses in one tick of the lift.

    Attributes:
        touch: the sensors in contact, an iterable of :data:`TOUCH_SENSORS` names or a mapping name -> bool
            (stored as a frozenset; a sensor not named is not in contact).
        object_px: eye -> ``(u, v)`` [px] of the object's blob, or ``None`` (missing eyes are ``None``).
        hand_px: eye -> ``(u, v)`` [px] of the hand marker's blob, or ``None``.
    """

    touch: frozenset[str] = frozenset()
    object_px: Mapping[str, Pixel | None] = field(default_factory=dict)
    hand_px: Mapping[str, Pixel | None] = field(default_factory=dict)

    def __post_init__(self) -> None:
        raw = self.touch
        names = frozenset(k for k, v in raw.items() if v) if isinstance(raw, Mapping) else frozenset(raw)
        unknown = names - set(TOUCH_SENSORS)
        if unknown:
            raise ValueError(f"unknown touch sensor(s) {sorted(unknown)}, must be among {TOUCH_SENSORS}")
        object.__setattr__(self, "touch", names)
        object.__setattr__(self, "object_px", _per_eye(self.object_px, "object_px"))
        object.__setattr__(self, "hand_px", _per_eye(self.hand_px, "hand_px"))


@dataclass(frozen=True)
class GraspOutcomeParams:
    """Thresholds of :func:`judge_grasp` (see the module docstring).

    Attributes:
        precision_min_fingers: finger pulps (besides the thumb's) a precision grip needs, 1..4.
        precision_allows_palm: whether palm contact is allowed in a precision grip (True: the palm is just not
            required; False: the thesis' "only the fingertips", strictly).
        power_min_pulps: pulps (of five, thumb included) a power grasp needs besides the palm, 0..5.
        formed_within: the grasp type's touch rule must hold on one of the window's first this many ticks, >= 1.
        held_min_contacts: the sensors that must touch on a tick for the grip to count as held there, >= 1.
        min_touch_fraction: fraction of the window's ticks on which the grip must be held, in (0, 1].
        min_move_px: the object's least image displacement in each eye [px].
        max_tracking_error_px: the largest allowed drift of the object's image offset from the hand marker [px].
        min_seen_fraction: fraction of the window's ticks on which an eye must see both blobs, in [0, 1].
    """

    precision_min_fingers: int = 1
    precision_allows_palm: bool = True
    power_min_pulps: int = 2
    formed_within: int = 10
    held_min_contacts: int = 2
    min_touch_fraction: float = 0.9
    min_move_px: float = 10.0
    max_tracking_error_px: float = 20.0
    min_seen_fraction: float = 0.3

    def __post_init__(self) -> None:
        if not 1 <= self.precision_min_fingers <= len(FINGER_PULPS):
            raise ValueError(f"precision_min_fingers must be in 1..{len(FINGER_PULPS)}")
        if not 0 <= self.power_min_pulps <= len(PULPS):
            raise ValueError(f"power_min_pulps must be in 0..{len(PULPS)}")
        if not 0.0 < self.min_touch_fraction <= 1.0:
            raise ValueError("min_touch_fraction must be in (0, 1]")
        if self.formed_within < 1 or self.held_min_contacts < 1:
            raise ValueError("formed_within and held_min_contacts must be >= 1")
        if not 0.0 <= self.min_seen_fraction <= 1.0:
            raise ValueError("min_seen_fraction must be in [0, 1]")
        if not self.min_move_px >= 0.0 or not self.max_tracking_error_px >= 0.0:
            raise ValueError("min_move_px and max_tracking_error_px must be >= 0")


@dataclass(frozen=True)
class EyeLift:
    """The lift as one eye saw it.

    Attributes:
        eye: ``"left"`` or ``"right"``.
        seen_ticks: ticks on which the eye saw both the object and the hand marker (paired ticks).
        rise_px: the object's upward displacement ``v_first - v_last`` [px] over the paired ticks (None: < 2 seen).
        move_px: the object's displacement ``||o_last - o_first||`` [px] (None: < 2 seen).
        hand_rise_px: the same for the hand marker [px].
        tracking_error_px: ``max_t ||(o_t - h_t) - (o_0 - h_0)||`` over the paired ticks [px] (None: < 2 seen).
        ok: the object rose with the hand in this eye.
        reason: why not (None when ``ok``).
    """

    eye: str
    seen_ticks: int
    rise_px: float | None
    move_px: float | None
    hand_rise_px: float | None
    tracking_error_px: float | None
    ok: bool
    reason: str | None


@dataclass(frozen=True)
class GraspOutcome:
    """The verdict of :func:`judge_grasp`.

    Attributes:
        success: the grip formed, touch held and the object moved with the hand in both eyes.
        grasp: the grasp type judged (``"precision"`` or ``"power"``).
        n_ticks: ticks in the window.
        grip_formed: the grasp type's touch rule held on one of the first ``formed_within`` ticks.
        touch_fraction: fraction of the ticks on which the grip was held (0 for an empty window).
        touch_held: ``touch_fraction >= min_touch_fraction`` (and the window not empty).
        eyes: one :class:`EyeLift` per eye, in the order of :data:`EYES`.
        reasons: why it failed, one line per failed condition (empty on success).
    """

    success: bool
    grasp: str
    n_ticks: int
    grip_formed: bool
    touch_fraction: float
    touch_held: bool
    eyes: tuple[EyeLift, ...]
    reasons: tuple[str, ...]

    def eye(self, name: str) -> EyeLift:
        """The :class:`EyeLift` of eye ``name``."""
        for e in self.eyes:
            if e.eye == name:
                return e
        raise KeyError(name)


def grip_holds(touch: Iterable[str], grasp: str, params: GraspOutcomeParams = GraspOutcomeParams()) -> bool:
    """The touch rule of ``grasp`` on one tick's contacts (names of :data:`TOUCH_SENSORS`)."""
    check_grasp(grasp)
    contacts = frozenset(touch)
    if grasp == "precision":
        fingers = sum(1 for f in FINGER_PULPS if f in contacts)
        palm_ok = params.precision_allows_palm or "palm" not in contacts
        return "thumb" in contacts and fingers >= params.precision_min_fingers and palm_ok
    pulps = sum(1 for p in PULPS if p in contacts)
    return "palm" in contacts and pulps >= params.power_min_pulps


def _track(points: Sequence[Pixel | None]) -> np.ndarray:
    """(T, 2) positions [px], NaN rows where unseen."""
    out = np.full((len(points), 2), np.nan)
    for i, p in enumerate(points):
        if p is not None:
            out[i] = p
    return out


def eye_lift(eye: str, object_px: Sequence[Pixel | None], hand_px: Sequence[Pixel | None],
             params: GraspOutcomeParams = GraspOutcomeParams()) -> EyeLift:
    """Whether the object rose with the hand in one eye's view, from the per-tick blob positions [px] (None:
    unseen), ``len(object_px) == len(hand_px)`` ticks."""
    if len(object_px) != len(hand_px):
        raise ValueError(f"object_px and hand_px must have the same length, got {len(object_px)}, {len(hand_px)}")
    o, h = _track(object_px), _track(hand_px)
    paired = np.all(np.isfinite(o), axis=1) & np.all(np.isfinite(h), axis=1)
    n, seen = len(o), int(paired.sum())
    need = max(2, int(np.ceil(params.min_seen_fraction * n - 1e-9)))
    if seen < need:
        return EyeLift(eye, seen, None, None, None, None, False,
                       f"{eye} eye saw the object with the hand on {seen} of {n} ticks, fewer than {need}")
    o, h = o[paired], h[paired]
    rise = float(o[0, 1] - o[-1, 1])
    move = float(np.linalg.norm(o[-1] - o[0]))
    hand_rise = float(h[0, 1] - h[-1, 1])
    drift = (o - h) - (o[0] - h[0])
    tracking = float(np.max(np.linalg.norm(drift, axis=1)))
    reasons = []
    if move < params.min_move_px:
        reasons.append(f"{eye} eye: the object moved {move:.1f} px, less than {params.min_move_px:g} px")
    if tracking > params.max_tracking_error_px:
        reasons.append(f"{eye} eye: the object drifted {tracking:.1f} px from the hand, more than "
                       f"{params.max_tracking_error_px:g} px")
    return EyeLift(eye, seen, rise, move, hand_rise, tracking, not reasons, "; ".join(reasons) or None)


def judge_grasp(ticks: Sequence[LiftTick], grasp: str, params: GraspOutcomeParams = GraspOutcomeParams()
                ) -> GraspOutcome:
    """Judge the grasp ``grasp`` over the lift window ``ticks`` (oldest first) from touch and both eyes alone.

    Raises ``ValueError`` only for an unknown grasp type; missing observations are failures with reasons.
    """
    check_grasp(grasp)
    n = len(ticks)
    formed = any(grip_holds(t.touch, grasp, params) for t in ticks[:params.formed_within])
    holds = [len(t.touch) >= params.held_min_contacts for t in ticks]
    touch_fraction = float(np.mean(holds)) if n else 0.0
    touch_held = n > 0 and touch_fraction >= params.min_touch_fraction
    reasons: list[str] = []
    if n == 0:
        reasons.append("no ticks in the lift window")
    else:
        if not formed:
            reasons.append(f"no {grasp} grip formed: its touch rule held on none of the first "
                           f"{params.formed_within} ticks")
        if not touch_held:
            reasons.append(f"touch held on {touch_fraction:.0%} of {n} ticks, "
                           f"less than {params.min_touch_fraction:.0%}")
    eyes = tuple(eye_lift(eye, [t.object_px[eye] for t in ticks], [t.hand_px[eye] for t in ticks], params)
                 for eye in EYES)
    reasons.extend(e.reason for e in eyes if e.reason is not None)
    success = formed and touch_held and all(e.ok for e in eyes)
    return GraspOutcome(success, grasp, n, formed, touch_fraction, touch_held, eyes, tuple(reasons))
