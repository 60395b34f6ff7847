"""Grasp success from the robot's own senses: the grip formed, touch held and the object moving with the hand in
both eyes (thesis section 3.1.3, issue 10)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from skills.grasp_outcome import (
    EYES,
    TOUCH_SENSORS,
    GraspOutcomeParams,
    LiftTick,
    eye_lift,
    grip_holds,
    judge_grasp,
)

T = 20  # ticks in the lift window
RISE = 30.0  # px the hand rises in each image over the window (about 4 cm at 40 cm with f = 277 px)
PRECISION = frozenset({"thumb", "index"})
POWER = frozenset({"palm", "thumb", "index", "middle", "ring", "little"})
HAND0 = {"left": (170.0, 140.0), "right": (150.0, 141.0)}  # hand marker's start, px
OFFSET = np.array([4.0, 18.0])  # the object's blob relative to the marker, px (below it)


def lift(touch=PRECISION, rise: float = RISE, object_rise: dict[str, float] | None = None,
         object_du: float = 0.0, unseen: dict[str, set[int]] | None = None, touch_lost_from: int | None = None,
         noise: float = 0.3, seed: int = 0) -> list[LiftTick]:
    """A synthetic lift: the hand marker rises ``rise`` px in both eyes; the object rises ``object_rise[eye]`` px
    (default: with the hand) and slides ``object_du`` px sideways; ``unseen[eye]`` ticks see neither blob; touch is
    ``touch`` until ``touch_lost_from``, then nothing."""
    rng = np.random.default_rng(seed)
    object_rise = object_rise or {}
    unseen = unseen or {}
    ticks = []
    for t in range(T):
        s = t / (T - 1)
        obj, hand = {}, {}
        for eye in EYES:
            h = np.array(HAND0[eye]) + [0.0, -rise * s]
            o = np.array(HAND0[eye]) + OFFSET + [object_du * s, -object_rise.get(eye, rise) * s]
            seen = t not in unseen.get(eye, set())
            hand[eye] = tuple(h + rng.normal(0, noise, 2)) if seen else None
            obj[eye] = tuple(o + rng.normal(0, noise, 2)) if seen else None
        contact = touch if touch_lost_from is None or t < touch_lost_from else frozenset()
        ticks.append(LiftTick(touch=contact, object_px=obj, hand_px=hand))
    return ticks


def test_sensor_names_are_the_bodys() -> None:
    from sim.robot import TOUCH_SENSORS as BODY_SENSORS

    assert set(TOUCH_SENSORS) == set(BODY_SENSORS)


def test_clean_lift_succeeds() -> None:
    out = judge_grasp(lift(), "precision")
    assert out.success, out.reasons
    assert out.reasons == ()
    assert out.touch_fraction == 1.0 and out.touch_held and out.n_ticks == T
    for eye in EYES:
        e = out.eye(eye)
        assert e.ok and e.seen_ticks == T
        assert e.rise_px == pytest.approx(RISE, abs=2.0)
        assert e.hand_rise_px == pytest.approx(RISE, abs=2.0)
        assert e.tracking_error_px < 3.0
    # A power grasp with the power touch pattern succeeds as well.
    assert judge_grasp(lift(touch=POWER), "power").success


def test_touch_lost_half_way_fails() -> None:
    out = judge_grasp(lift(touch_lost_from=T // 2), "precision")
    assert not out.success
    assert not out.touch_held and out.touch_fraction == pytest.approx(0.5)
    assert any("touch held on 50%" in r for r in out.reasons)
    assert all(e.ok for e in out.eyes)  # the eyes alone would have said yes
    # One tick without touch in 20 (95 %) is still held at the default 90 %.
    assert judge_grasp(lift(touch_lost_from=T - 1), "precision").success


def test_object_not_rising_fails() -> None:
    # The hand rises, the object stays on the table in both eyes (the grasp slipped at once).
    out = judge_grasp(lift(object_rise={"left": 0.0, "right": 0.0}), "precision")
    assert not out.success and out.touch_held
    for eye in EYES:
        e = out.eye(eye)
        assert not e.ok and abs(e.rise_px) < 2.0 and e.move_px < 2.0
        assert e.tracking_error_px > 25.0
    assert any("left eye: the object moved" in r for r in out.reasons)


def test_hand_and_object_not_rising_fails() -> None:
    # Nothing moves: the object follows the hand perfectly, but nothing was lifted.
    out = judge_grasp(lift(rise=0.0), "precision")
    assert not out.success
    assert all(e.tracking_error_px < 3.0 and "moved" in e.reason for e in out.eyes)


def test_object_rising_in_one_eye_only_fails() -> None:
    out = judge_grasp(lift(object_rise={"right": 0.0}), "precision")
    assert not out.success
    assert out.eye("left").ok
    assert not out.eye("right").ok
    assert all(r.startswith("right eye") for r in out.reasons)


def test_object_moving_differently_from_the_hand_fails() -> None:
    # Pushed sideways while lifted: it rises, but drifts 25 px from the hand.
    out = judge_grasp(lift(object_du=25.0), "precision")
    assert out.eye("left").tracking_error_px > GraspOutcomeParams().max_tracking_error_px
    assert not out.success
    for eye in EYES:
        e = out.eye(eye)
        assert e.rise_px >= 10.0 and e.tracking_error_px > 20.0
        assert "drifted" in e.reason
    # Lifted only a quarter as far as the hand (slipping down in the grip): rises 7.5 px, drifts 22.5 px.
    slipping = judge_grasp(lift(object_rise={"left": RISE / 4, "right": RISE / 4}), "precision")
    assert not slipping.success and all("drifted" in e.reason for e in slipping.eyes)
    # A hand that turns as it lifts shifts the object's offset from the marker a little: 10 px is within.
    assert judge_grasp(lift(object_du=10.0), "precision").success
    # The tolerance is a parameter.
    loose = dataclasses.replace(GraspOutcomeParams(), max_tracking_error_px=30.0)
    assert judge_grasp(lift(object_du=25.0), "precision", loose).success


def test_dropped_at_the_end_fails() -> None:
    ticks = lift()
    dropped = []
    for t, tick in enumerate(ticks):
        if t >= T - 3:  # the last 3 ticks: the object falls back 25 px while the hand stays up
            obj = {eye: (p[0], p[1] + 25.0) for eye, p in tick.object_px.items()}
            tick = LiftTick(touch=tick.touch, object_px=obj, hand_px=tick.hand_px)
        dropped.append(tick)
    out = judge_grasp(dropped, "precision")
    assert not out.success and all(e.tracking_error_px > 20.0 for e in out.eyes)


def test_a_grip_formed_then_held_by_the_fingers_alone_succeeds() -> None:
    # A power grasp: palm and every pulp at closing; once lifted the object hangs in three fingers, off the palm.
    ticks = lift(touch=POWER)
    hanging = [t if i < 3 else LiftTick(touch={"index", "middle", "ring"}, object_px=t.object_px, hand_px=t.hand_px)
               for i, t in enumerate(ticks)]
    assert judge_grasp(hanging, "power").success
    # Formed too late (only after the first formed_within ticks): no grip of that type was made.
    late = [t if i >= 12 else LiftTick(touch={"index", "middle"}, object_px=t.object_px, hand_px=t.hand_px)
            for i, t in enumerate(ticks)]
    assert not judge_grasp(late, "power").success
    # One finger left touching is no hold.
    one = [t if i < 3 else LiftTick(touch={"index"}, object_px=t.object_px, hand_px=t.hand_px)
           for i, t in enumerate(ticks)]
    assert not judge_grasp(one, "power").touch_held


def test_precision_and_power_touch_rules() -> None:
    assert grip_holds({"thumb", "index"}, "precision")
    assert grip_holds({"thumb", "middle", "palm"}, "precision")  # palm allowed, not required
    assert not grip_holds({"index", "middle"}, "precision")  # no thumb
    assert not grip_holds({"thumb", "palm"}, "precision")  # no opposing finger
    strict = GraspOutcomeParams(precision_allows_palm=False, precision_min_fingers=2)
    assert not grip_holds({"thumb", "index", "middle", "palm"}, "precision", strict)
    assert grip_holds({"thumb", "index", "middle"}, "precision", strict)
    assert not grip_holds({"thumb", "index"}, "precision", strict)

    assert grip_holds({"palm", "index", "middle", "ring"}, "power")
    assert grip_holds(POWER, "power")
    assert grip_holds({"palm", "thumb", "index"}, "power")  # the box's grasp: palm, thumb and index
    assert not grip_holds({"palm", "index"}, "power")  # 1 pulp < 2
    assert not grip_holds({"thumb", "index", "middle", "ring", "little"}, "power")  # no palm
    assert not grip_holds({"palm", "index", "middle", "ring", "little"}, "power", GraspOutcomeParams(power_min_pulps=5))
    assert grip_holds(POWER, "power", GraspOutcomeParams(power_min_pulps=5))

    # Judged as the other type, the same lift fails on touch: fingertips alone are no power grasp.
    out = judge_grasp(lift(touch=PRECISION), "power")
    assert not out.success and not out.grip_formed and out.touch_held
    assert any("no power grip formed" in r for r in out.reasons)
    assert judge_grasp(lift(touch=POWER), "precision").success  # a power grasp also has thumb + finger
    assert not judge_grasp(lift(touch=POWER), "precision", GraspOutcomeParams(precision_allows_palm=False)).success


def test_missing_observations_never_raise() -> None:
    # Right eye loses both blobs on 15 of 20 ticks: too few paired ticks, a failure with its reason.
    out = judge_grasp(lift(unseen={"right": set(range(15))}), "precision")
    assert not out.success and out.eye("left").ok
    right = out.eye("right")
    assert right.seen_ticks == 5 and right.rise_px is None and right.tracking_error_px is None
    assert "right eye saw the object with the hand on 5 of 20 ticks" in right.reason
    # A few unseen ticks are fine: the rise is measured on the paired ticks.
    assert judge_grasp(lift(unseen={"left": {0, 7, 8}, "right": {19}}), "precision").success
    # Only the hand marker missing in an eye (occluded by the object) also counts as unpaired.
    ticks = [LiftTick(touch=t.touch, object_px=t.object_px, hand_px={"left": t.hand_px["left"]}) for t in lift()]
    out = judge_grasp(ticks, "precision")
    assert not out.success and out.eye("right").seen_ticks == 0
    # NaN positions, missing eyes and an empty window are unseen, not errors.
    nan_tick = LiftTick(touch=PRECISION, object_px={"left": (np.nan, np.nan)}, hand_px=None)
    assert nan_tick.object_px == {"left": None, "right": None}
    empty = judge_grasp([], "power")
    assert not empty.success and empty.touch_fraction == 0.0 and "no ticks in the lift window" in empty.reasons
    assert eye_lift("left", [None] * 3, [None] * 3).reason.startswith("left eye saw the object with the hand on 0")


def test_bad_inputs_are_rejected_clearly() -> None:
    with pytest.raises(ValueError, match="unknown grasp type"):
        judge_grasp(lift(), "pinch")
    with pytest.raises(ValueError, match="unknown touch sensor"):
        LiftTick(touch={"wrist"})
    with pytest.raises(ValueError, match="unknown eye"):
        LiftTick(object_px={"centre": (1.0, 2.0)})
    with pytest.raises(ValueError, match="min_touch_fraction"):
        GraspOutcomeParams(min_touch_fraction=0.0)
    with pytest.raises(ValueError, match="held_min_contacts"):
        GraspOutcomeParams(held_min_contacts=0)
    # Touch as a mapping of flags: only the True ones are in contact.
    assert LiftTick(touch={"thumb": True, "index": True, "palm": False}).touch == PRECISION
