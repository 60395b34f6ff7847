"""The babbler by direct calls (lockstep: on_clock(k) uses tick k - 1's messages); no simulator, no Zenoh.

A fake body: the arm is where the babbler last commanded it (instantly); the eyes say whether the hand is
lost.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from pydantic import ValidationError

import schemas.all  # noqa: F401 - declares every key
from actors.babbler import ARM, COMMAND_KEY, HAND, Babbler, BabblerConfig, min_jerk
from runtime import checkpoint
from schemas.base import NDArray
from schemas.body import JointState, MotorCommand
from schemas.learning import BABBLING_KEY, BabblingState, LearnerProgress
from schemas.vision import StereoFeatures
from sim.robot import HOME

CFG = BabblerConfig()
LOWER, UPPER = np.array(CFG.box_lower), np.array(CFG.box_upper)
CENTRE = 0.5 * (LOWER + UPPER)
HEAD = ("head_pan", "head_tilt", "eye_left_verge", "eye_right_verge")


def joints(tick: int, q4) -> JointState:
    names = [*ARM, *HEAD]
    q = np.array([*q4, *(HOME[j] for j in HEAD)], dtype=float)
    return JointState(tick=tick, names=names, q=NDArray.from_numpy(q),
                      dq=NDArray.from_numpy(np.zeros(len(q))))


def features(tick: int, lost: bool) -> StereoFeatures:
    if lost:
        return StereoFeatures(tick=tick, target="green", lost=True)
    return StereoFeatures(tick=tick, target="green", y=(160.0, 120.0, 0.0), lost=False,
                          target_gaze=(0.5, -0.9, 0.06))


class Run:
    """Drives a babbler: per tick k, the joints and features of tick k, then on_clock(k)."""

    def __init__(self, babbler: Babbler, q0=CENTRE) -> None:
        self.b = babbler
        self.q = np.array(q0, dtype=float)
        self.log: dict[int, np.ndarray] = {}  # the arm posture reported at each tick
        self.commands: list[tuple[int, MotorCommand]] = []
        self.states: list[tuple[int, BabblingState]] = []

    def tick(self, k: int, lost: bool = False, messages: bool = True) -> None:
        if messages:
            self.log[k] = self.q.copy()
            self.b.on_joints(joints(k, self.q))
            self.b.on_features(features(k, lost))
        for key, m in self.b.on_clock(k) or ():
            if key == COMMAND_KEY:
                assert isinstance(m, MotorCommand) and m.mode == "position"
                self.commands.append((k, m))
                by_name = dict(zip(m.names, m.values, strict=True))
                self.q = np.array([by_name[j] for j in ARM])
            else:
                assert key == BABBLING_KEY and isinstance(m, BabblingState)
                self.states.append((k, m))

    def run(self, ticks: range, lost: Callable[[int], bool] = lambda k: False) -> Run:
        for k in ticks:
            self.tick(k, lost(k))
        return self

    def arm(self) -> np.ndarray:
        rows = [dict(zip(m.names, m.values, strict=True)) for _, m in self.commands]
        return np.array([[row[j] for j in ARM] for row in rows])


def test_min_jerk_profile():
    assert min_jerk(0.0) == 0.0 and min_jerk(1.0) == 1.0 and min_jerk(0.5) == pytest.approx(0.5)
    assert min_jerk(-1.0) == 0.0 and min_jerk(2.0) == 1.0
    s = [min_jerk(x) for x in np.linspace(0, 1, 101)]
    assert all(b >= a for a, b in zip(s, s[1:], strict=False))


def test_commands_stay_in_the_box_and_move_smoothly():
    r = Run(Babbler()).run(range(200))
    assert len(r.commands) == 199  # none at tick 0: no joints of tick -1
    q = r.arm()
    assert np.all(q >= LOWER - 1e-12) and np.all(q <= UPPER + 1e-12)
    # Min-jerk peak speed is 1.875 x distance / duration: no step is larger, none is a jump.
    bound = 1.875 * (UPPER - LOWER) / CFG.move_ticks + 1e-9
    steps = np.abs(np.diff(q, axis=0))
    assert np.all(steps <= bound), steps.max(axis=0)
    assert steps.max() > 0.2 * bound.min()  # it does move
    # The whole box is explored, not a corner of it.
    assert np.all(q.max(axis=0) - q.min(axis=0) > 0.5 * (UPPER - LOWER))
    # Each move reaches its target exactly at its last tick, then the next move starts.
    assert len(r.states) == 1 + (199 - 1) // CFG.move_ticks
    assert all(s.exploring and s.joints == list(ARM) and s.retreats == 0 for _, s in r.states)
    cmd_at = dict(r.commands)
    for k, s in r.states[:-1]:
        last = cmd_at[k + CFG.move_ticks - 1]
        np.testing.assert_allclose(last.values[:4], s.target, atol=1e-12)
        assert np.all(np.asarray(s.target) >= LOWER) and np.all(np.asarray(s.target) <= UPPER)
    # The hand babbles along, within its range, one closure per move.
    hands = np.array([m.values[4:] for _, m in r.commands])
    assert r.commands[0][1].names == [*ARM, *HAND]
    lo, hi = CFG.hand_range
    assert np.all(hands >= lo) and np.all(hands <= hi)
    assert len({tuple(h) for h in hands}) == len(r.states)


def test_first_move_from_home_is_smooth():
    home = np.array([HOME[j] for j in ARM])
    r = Run(Babbler(), q0=home).run(range(1 + 3 * CFG.move_ticks))  # three whole moves, HOME -> box first
    q = np.vstack([home, r.arm()])
    bound = 1.875 * np.abs(q.max(axis=0) - q.min(axis=0)) / CFG.move_ticks + 1e-9
    assert np.all(np.abs(np.diff(q, axis=0)) <= bound)


def test_same_seed_same_motions_other_seed_other_motions():
    a = Run(Babbler(BabblerConfig(seed=3))).run(range(80)).arm()
    b = Run(Babbler(BabblerConfig(seed=3))).run(range(80)).arm()
    c = Run(Babbler(BabblerConfig(seed=4))).run(range(80)).arm()
    np.testing.assert_array_equal(a, b)
    assert a.shape == c.shape and np.abs(a - c).max() > 0.05


def test_retreats_when_the_hand_is_lost():
    lost_from = 40
    r = Run(Babbler()).run(range(lost_from + CFG.lost_ticks + 3), lost=lambda k: k >= lost_from)
    retreat = [(k, s) for k, s in r.states if not s.exploring]
    assert len(retreat) == 1
    k, s = retreat[0]
    # Lost at ticks 40..45: on_clock(46) has seen lost_ticks lost ticks in a row.
    assert k == lost_from + CFG.lost_ticks
    assert s.retreats == 1 and r.b.retreats == 1
    last_seen, now = r.log[lost_from - 1], r.log[k - 1]
    assert np.linalg.norm(now - last_seen) > 1e-3
    np.testing.assert_allclose(s.target, 0.5 * (last_seen + now), atol=1e-12)
    # The abandoned target is remembered, to be avoided.
    abandoned = [st for kk, st in r.states if kk < k][-1]
    assert r.b.avoid == [abandoned.target]


def test_missing_features_count_as_lost():
    b = Babbler()
    r = Run(b)
    for k in range(40):
        r.log[k] = r.q.copy()
        b.on_joints(joints(k, r.q))
        if k < 20:
            b.on_features(features(k, False))
        r.tick(k, messages=False)
    assert b.retreats >= 1


def test_hand_seen_again_resets_the_lost_count():
    # Lost for lost_ticks - 1 ticks at a time, seen in between: never a retreat.
    period = CFG.lost_ticks
    r = Run(Babbler()).run(range(150), lost=lambda k: k % period != 0)
    assert r.b.retreats == 0 and all(s.exploring for _, s in r.states)


def test_stops_commanding_once_the_learner_is_ready():
    r = Run(Babbler()).run(range(30))
    n = len(r.commands)
    r.b.on_progress(LearnerProgress(tick=30, samples=10, held_out=0, budget=100, phase="babbling"))
    r.run(range(30, 35))
    assert len(r.commands) == n + 5
    r.b.on_progress(LearnerProgress(tick=35, samples=100, held_out=0, budget=100, phase="ready"))
    r.run(range(35, 60))
    assert len(r.commands) == n + 5 and r.b.ready
    # It goes on when told not to stop.
    r2 = Run(Babbler(BabblerConfig(stop_when_ready=False))).run(range(10))
    r2.b.on_progress(LearnerProgress(tick=10, samples=100, held_out=0, budget=100, phase="ready"))
    r2.run(range(10, 20))
    assert len(r2.commands) == 19


def test_state_round_trip_continues_identically():
    lost = lambda k: 50 <= k < 60  # noqa: E731 - a retreat in the first part, so its state is exercised
    a = Run(Babbler()).run(range(70), lost)
    state = checkpoint.loads(checkpoint.dumps(a.b.state_dict()))
    assert a.b.retreats == 1
    # Another seed: the continuation is the same only if the random generator's state came along.
    b = Run(Babbler(BabblerConfig(seed=9)), q0=a.q)
    b.b.load_state_dict(state)
    # The inputs of tick 69 (on_clock(70) uses them) are not part of the state: the new one hears them too.
    b.b.on_joints(joints(69, a.log[69]))
    b.b.on_features(features(69, lost(69)))
    n = len(a.commands)
    a.run(range(70, 150), lost)
    b.run(range(70, 150), lost)
    assert [m.values for _, m in a.commands[n:]] == [m.values for _, m in b.commands]
    assert [(k, s.target, s.exploring) for k, s in a.states if k >= 70] == \
        [(k, s.target, s.exploring) for k, s in b.states]
    assert (b.b.retreats, b.b.moves, b.b.avoid) == (a.b.retreats, a.b.moves, a.b.avoid)


def test_restored_between_ticks_continues_identically():
    a = Run(Babbler()).run(range(40))
    state = checkpoint.loads(checkpoint.dumps(a.b.state_dict()))  # checkpointed after tick 39's messages
    b = Run(Babbler(), q0=a.q)
    b.b.load_state_dict(state)
    n = len(a.commands)
    a.run(range(40, 80))
    b.run(range(40, 80))
    assert [m.values for _, m in a.commands[n:]] == [m.values for _, m in b.commands]


@pytest.mark.parametrize("bad", [
    dict(box_lower=[-0.5, -0.74, -0.535, -1.57], box_upper=[-0.6, -0.19, 0.0, -1.22]),
    dict(box_lower=[0.0, 0.0, 0.0, 0.0], box_upper=[0.0, 1.0, 1.0, 1.0]),
    dict(box_lower=[-1.0, -1.0, -1.0], box_upper=[1.0, 1.0, 1.0]),
    dict(joints=[]),
    dict(move_ticks=1),
])
def test_bad_config_is_refused(bad):
    with pytest.raises(ValidationError):
        BabblerConfig(**bad)
