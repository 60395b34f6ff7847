"""The babbler by direct calls and over the in-memory bus; no simulator, no Zenoh.

Lockstep: ``on_clock(k, frame)`` sees the joints and eye features of tick ``k`` and the learner's progress of
tick ``k - 1``. A fake body: the arm is at tick ``k + 1`` where the babbler commanded it in tick ``k``
(instantly); the eyes say whether the hand is lost.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from pydantic import ValidationError

from actors.babbler import ARM, COMMAND_KEY, HAND, Babbler, BabblerConfig, BabblerFrame, BabblerState, min_jerk
from runtime import checkpoint
from schemas.base import Message, NDArray
from schemas.body import JOINTS_KEY, JointState, MotorCommand
from schemas.learning import BABBLING_KEY, PROGRESS_KEY, BabblingState, LearnerProgress
from schemas.vision import FEATURES_KEY, StereoFeatures
from sim.robot import HOME
from tests.actors.lockstep_rig import BusRig, stamped

CFG = BabblerConfig()
LOWER, UPPER = np.array(CFG.box_lower), np.array(CFG.box_upper)
CENTRE = 0.5 * (LOWER + UPPER)
HEAD = ("head_pan", "head_tilt", "eye_left_verge", "eye_right_verge")


def joints(tick: int, q4) -> Message:
    names = [*ARM, *HEAD]
    q = np.array([*q4, *(HOME[j] for j in HEAD)], dtype=float)
    return stamped(JointState(tick=tick, names=names, q=NDArray.from_numpy(q),
                              dq=NDArray.from_numpy(np.zeros(len(q)))), tick, tick + 1, "body")


def features(tick: int, lost: bool) -> Message:
    if lost:
        return stamped(StereoFeatures(tick=tick, target="green", lost=True), tick, tick + 1, "eyes")
    return stamped(StereoFeatures(tick=tick, target="green", y=(160.0, 120.0, 0.0), lost=False,
                                  target_gaze=(0.5, -0.9, 0.06)), tick, tick + 1, "eyes")


def progress(tick: int, phase: str = "babbling", samples: int = 10) -> Message:
    """The learner's progress of tick ``tick`` (the babbler's frame of ``tick + 1`` takes it)."""
    return stamped(LearnerProgress(tick=tick, samples=samples, held_out=0, budget=100, phase=phase), tick,
                   tick + 1, "learner")


class Run:
    """Drives a babbler by direct calls: per tick k, on_clock(k, frame of tick k)."""

    def __init__(self, babbler: Babbler, q0=CENTRE) -> None:
        self.b = babbler
        self.q = np.array(q0, dtype=float)
        self.log: dict[int, np.ndarray] = {}  # the arm posture reported at each tick
        self.commands: list[tuple[int, MotorCommand]] = []
        self.states: list[tuple[int, BabblingState]] = []
        self.phase: Callable[[int], str | None] = lambda k: None  # the learner's phase at tick k (None: silent)

    def frame(self, k: int, lost: bool = False, with_features: bool = True) -> BabblerFrame:
        phase = self.phase(k - 1) if k > 0 else None
        return BabblerFrame(tick=k, joints=joints(k, self.q), features=features(k, lost) if with_features else None,
                            progress=progress(k - 1, phase) if phase else None)

    def tick(self, k: int, lost: bool = False, with_features: bool = True) -> None:
        self.log[k] = self.q.copy()
        self.take(k, self.b.on_clock(k, self.frame(k, lost, with_features)))

    def take(self, k: int, outputs) -> None:
        for key, m in outputs or ():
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
    assert len(r.commands) == 200  # one per tick from tick 0 on: the frame holds tick k's joints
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
    assert [k for k, _ in r.states] == list(range(0, 200, CFG.move_ticks))
    assert all(s.exploring and s.joints == list(ARM) and s.retreats == 0 and s.tick == k for k, s in r.states)
    cmd_at = dict(r.commands)
    for k, s in r.states[:-1]:
        last = cmd_at[k + CFG.move_ticks - 1]
        np.testing.assert_allclose(last.values[:4], s.target, atol=1e-12)
        assert np.all(np.asarray(s.target) >= LOWER) and np.all(np.asarray(s.target) <= UPPER)
    # The first move starts where the joints of tick 0 said the arm was.
    np.testing.assert_allclose(r.commands[0][1].values[:4], CENTRE + min_jerk(1 / CFG.move_ticks) *
                               (np.asarray(r.states[0][1].target) - CENTRE), atol=1e-12)
    # The hand babbles along, within its range, one closure per move.
    hands = np.array([m.values[4:] for _, m in r.commands])
    assert r.commands[0][1].names == [*ARM, *HAND]
    lo, hi = CFG.hand_range
    assert np.all(hands >= lo) and np.all(hands <= hi)
    assert len({tuple(h) for h in hands}) == len(r.states)


def test_first_move_from_home_is_smooth():
    home = np.array([HOME[j] for j in ARM])
    r = Run(Babbler(), q0=home).run(range(3 * CFG.move_ticks))  # three whole moves, HOME -> box first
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
    # Lost at ticks 40..45: on_clock(45) has seen lost_ticks lost ticks in a row (its own included).
    assert k == lost_from + CFG.lost_ticks - 1
    assert s.retreats == 1 and r.b.state.retreats == 1
    last_seen, now = r.log[lost_from - 1], r.log[k]
    assert np.linalg.norm(now - last_seen) > 1e-3
    np.testing.assert_allclose(s.target, 0.5 * (last_seen + now), atol=1e-12)
    # The abandoned target is remembered, to be avoided.
    abandoned = [st for kk, st in r.states if kk < k][-1]
    assert r.b.state.avoid == [abandoned.target]


def test_missing_features_count_as_lost():
    r = Run(Babbler())
    for k in range(40):
        r.tick(k, with_features=k < 20)
    assert r.b.state.retreats >= 1
    assert [k for k, s in r.states if not s.exploring][0] == 20 + CFG.lost_ticks - 1


def test_hand_seen_again_resets_the_lost_count():
    # Lost for lost_ticks - 1 ticks at a time, seen in between: never a retreat.
    period = CFG.lost_ticks
    r = Run(Babbler()).run(range(150), lost=lambda k: k % period != 0)
    assert r.b.state.retreats == 0 and all(s.exploring for _, s in r.states)


def test_no_joints_no_command():
    b = Babbler()
    assert b.on_clock(0, BabblerFrame(tick=0, features=features(0, False), missing=("joints",))) is None
    assert b.state.target is None and b.state.moves == 0


def test_stops_commanding_once_the_learner_is_ready():
    r = Run(Babbler())
    r.run(range(30))
    n = len(r.commands)
    r.phase = lambda k: "babbling" if k < 34 else "ready"  # ready from tick 34: the frame of 35 says so
    r.run(range(30, 60))
    assert len(r.commands) == n + 5 and r.commands[-1][0] == 34 and r.b.state.ready
    # Ready is kept: a frame without progress (the learner silent) does not restart it.
    r.phase = lambda k: None
    r.run(range(60, 65))
    assert len(r.commands) == n + 5
    # It goes on when told not to stop.
    r2 = Run(Babbler(BabblerConfig(stop_when_ready=False)))
    r2.phase = lambda k: "ready"
    r2.run(range(20))
    assert len(r2.commands) == 20 and r2.b.state.ready


def roundtrip(state: BabblerState) -> BabblerState:
    """The state as the host checkpoints and restores it."""
    return BabblerState.from_tree(checkpoint.unpack(checkpoint.pack({"state": state.tree()}))["state"])


def test_state_round_trip_continues_identically():
    lost = lambda k: 50 <= k < 60  # noqa: E731 - a retreat in the first part, so its state is exercised
    a = Run(Babbler()).run(range(70), lost)
    assert a.b.state.retreats == 1 and a.b.state.avoid
    # Another seed: the continuation is the same only if the random generator's state came along.
    b = Run(Babbler(BabblerConfig(seed=9)), q0=a.q)
    b.b.state = roundtrip(a.b.state)
    n = len(a.commands)
    a.run(range(70, 150), lost)
    b.run(range(70, 150), lost)
    assert len(b.commands) == 80
    assert [m.values for _, m in a.commands[n:]] == [m.values for _, m in b.commands]
    assert [(k, s.target, s.exploring) for k, s in a.states if k >= 70] == \
        [(k, s.target, s.exploring) for k, s in b.states]
    sa, sb = a.b.state, b.b.state
    assert (sb.retreats, sb.moves, sb.avoid) == (sa.retreats, sa.moves, sa.avoid)
    # Without the state the other seed babbles elsewhere: the check can fail.
    c = Run(Babbler(BabblerConfig(seed=9)), q0=a.q).run(range(70, 150), lost)
    assert [m.values for _, m in c.commands] != [m.values for _, m in b.commands]


# ------------------------------------------------------------------------------------------ over the bus


class BusRun:
    """The babbler in an ActorHost: per tick k, the body's joints and the eyes' features of k, the learner's
    progress of k - 1, then Tick(k)."""

    def __init__(self, babbler: Babbler, path=None, q0=CENTRE) -> None:
        self.rig = BusRig(babbler, checkpoint_path=path)
        self.q = np.array(q0, dtype=float)
        self.commands: list[tuple[int, MotorCommand]] = []

    def inputs(self, k: int, lost: bool) -> list[tuple[str, Message]]:
        out = [(JOINTS_KEY, joints(k, self.q)), (FEATURES_KEY, features(k, lost))]
        return out + ([(PROGRESS_KEY, progress(k - 1))] if k > 0 else [])

    def tick(self, k: int, lost: bool = False) -> None:
        mark = self.rig.mark()
        self.rig.tick(k, self.inputs(k, lost))
        self.take(mark)

    def take(self, mark: int) -> None:
        for key, m in self.rig.outputs(mark):
            if key == COMMAND_KEY:
                self.commands.append((m.header.tick, m))
                self.q = np.array(m.values[:4])

    def run(self, ticks: range, lost=lambda k: False) -> BusRun:
        for k in ticks:
            self.tick(k, lost(k))
        return self


def test_over_the_bus_same_commands_as_by_direct_calls():
    direct = Run(Babbler()).run(range(60))
    bus = BusRun(Babbler()).run(range(60))
    assert [k for k, _ in bus.commands] == list(range(60))  # stamped with the tick that made them
    assert [m.values for _, m in bus.commands] == [m.values for _, m in direct.commands]
    h = bus.rig.host
    assert h.counters["handler_errors"] == 0 and h.counters["rejected"] == 0


def test_over_the_bus_the_tick_waits_for_the_learners_previous_progress():
    bus = BusRun(Babbler()).run(range(1))  # tick 0: no progress expected (there is no tick -1)
    assert len(bus.commands) == 1
    mark = bus.rig.mark()
    bus.rig.tick(1, [(JOINTS_KEY, joints(1, bus.q)), (FEATURES_KEY, features(1, False))])
    bus.take(mark)
    assert len(bus.commands) == 1 and bus.rig.host.last_tick == 0
    bus.rig.publish(PROGRESS_KEY, progress(0, "ready"))  # the learner of tick 0: ready
    bus.rig.host.drain()
    assert bus.rig.host.last_tick == 1 and bus.rig.actor.state.ready
    bus.take(mark)
    assert len(bus.commands) == 1  # ready: no command in tick 1


def test_restarted_from_its_checkpoint_it_continues_like_an_undisturbed_one(tmp_path):
    lost = lambda k: 50 <= k < 60  # noqa: E731
    ref = BusRun(Babbler()).run(range(70), lost)
    a = BusRun(Babbler(), tmp_path / "babbler.npz").run(range(70), lost)
    assert a.rig.actor.state.retreats == 1
    # Killed between ticks 69 and 70: a new host on the same checkpoint (its config: another seed).
    b = BusRun(Babbler(BabblerConfig(seed=9)), tmp_path / "babbler.npz", q0=a.q)
    assert b.rig.host.last_tick == 69
    ref.run(range(70, 150), lost)
    b.run(range(70, 150), lost)
    n = len(a.commands)
    assert [k for k, _ in b.commands] == list(range(70, 150))
    assert [m.values for _, m in b.commands] == [m.values for _, m in ref.commands[n:]]
    sa, sb = ref.rig.actor.state, b.rig.actor.state
    assert (sb.retreats, sb.moves, sb.avoid, sb.rng) == (sa.retreats, sa.moves, sa.avoid, sa.rng)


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


def test_hand_shapes_draw_each_closure_in_one_of_the_shapes():
    """With a repertoire of hand shapes (the robot's grasps, for the hand map) every closure lies in one of the
    boxes, both are used, and the arm babbles as before."""
    from actors.babbler import HandShapeBox

    power = HandShapeBox(lower=[0.8, 1.57, 0.4, 0.9], upper=[1.57, 1.57, 1.57, 1.57])
    precision = HandShapeBox(lower=[0.4, 1.57, 0.2, 0.0], upper=[1.1, 1.57, 1.0, 0.35])
    cfg = BabblerConfig(hand_shapes=[power, precision])
    r = Run(Babbler(cfg)).run(range(40 * CFG.move_ticks))
    hands = {tuple(m.values[4:]) for _, m in r.commands}
    assert len(hands) == 40

    def inside(h, box):
        return all(lo <= x <= hi for x, lo, hi in zip(h, box.lower, box.upper, strict=True))

    kinds = [inside(h, power) and not inside(h, precision) for h in hands]
    assert all(inside(h, power) or inside(h, precision) for h in hands)
    assert 5 < sum(kinds) < 35  # both shapes drawn
    with pytest.raises(ValueError, match="one value per hand motor"):
        BabblerConfig(hand_shapes=[HandShapeBox(lower=[0.0], upper=[1.0])])
