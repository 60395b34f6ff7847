"""Task segmentation of program-level imitation (skills/task_program.py, thesis sections 4.2 and 4.3.3).

The demonstrations are synthesised in the robot's table-top frame ``(x, y)`` [m], ``y`` to the left, at 30 frames
per second: objects A, B, C on a line at ``x = 0.4``; the hand (its marker 3 cm nearer the robot than the object it
holds) reaches an object at 0.25 m/s, pauses 0.2 s, carries it (the object moves with the hand) to its new place,
pauses 0.2 s and moves on; at the end it goes back home. Scripted grasps are when the object starts moving,
scripted releases when it stops.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest

from skills.task_program import (
    Cue,
    EventKind,
    Frame,
    ObjectState,
    Relation,
    RelationAxis,
    RelationKind,
    SegmenterState,
    TaskEvent,
    TaskSegmenter,
    TrackerConfig,
    confirmed_events,
    describe_task,
    new_state,
    relations_equal,
    replay_actions,
    score_events,
    spatial_relations,
    task_success,
    update,
    world_state,
)

DT = 1.0 / 30.0
OFF = np.array([-0.03, 0.0])  # the hand's marker relative to the object it holds [m]
HOME = (0.2, 0.0)
START = {"A": (0.4, 0.15), "B": (0.4, 0.0), "C": (0.4, -0.15)}
TWO_MOVES = [("A", (0.4, -0.075)), ("B", (0.4, -0.25))]
THREE_MOVES = [*TWO_MOVES, ("A", (0.5, -0.075))]  # the last one changes no relation, only A's position


@dataclass
class Demo:
    segments: list[tuple[float, float, np.ndarray, np.ndarray]]  # hand: (t0, t1, h0, h1)
    carries: list[tuple[str, float, float, np.ndarray, np.ndarray]]  # (obj, t_grasp, t_release, from, to)
    duration: float

    def hand(self, t: float) -> np.ndarray:
        for t0, t1, h0, h1 in self.segments:
            if t <= t1:
                return h0 + (h1 - h0) * (0.0 if t1 == t0 else (t - t0) / (t1 - t0))
        return self.segments[-1][3]

    def objects(self, t: float) -> dict[str, np.ndarray]:
        out = {}
        for name, p in START.items():
            pos = np.array(p)
            for obj, tg, tr, _, to in self.carries:
                if obj != name or t <= tg:
                    continue
                pos = to if t >= tr else self.hand(t) - OFF
            out[name] = pos
        return out

    def scripted(self) -> list[TaskEvent]:
        evs = []
        for obj, tg, tr, fr, to in self.carries:
            evs += [TaskEvent(EventKind.GRASP, obj, tg, fr), TaskEvent(EventKind.RELEASE, obj, tr, to)]
        return evs


def make_demo(moves, speed: float = 0.25, pause: float = 0.2) -> Demo:
    segments: list[tuple[float, float, np.ndarray, np.ndarray]] = []
    carries = []
    t, h = 0.0, np.array(HOME)

    def go(to: np.ndarray, duration: float | None = None) -> None:
        nonlocal t, h
        d = float(np.linalg.norm(to - h)) / speed if duration is None else duration
        segments.append((t, t + d, h, to))
        t, h = t + d, to

    place = {k: np.array(v) for k, v in START.items()}
    go(h, 0.5)  # the hand waits at home: the objects are seen at rest
    for obj, target in moves:
        go(place[obj] + OFF)
        go(h, pause)
        tg = t
        go(np.array(target) + OFF)
        carries.append((obj, tg, t, place[obj], np.array(target)))
        place[obj] = np.array(target)
        go(h, pause)
    go(np.array(HOME))
    go(h, 0.6)
    return Demo(segments, carries, t)


Hide = Callable[[float, str, np.ndarray, np.ndarray], bool]


def frames(demo: Demo, noise: float = 0.0, seed: int = 0, hide: Hide | None = None,
           hand_dropout: float = 0.0) -> list[Frame]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(int(demo.duration / DT) + 1):
        t = i * DT
        h = demo.hand(t)
        objs: dict[str, tuple[float, ...] | None] = {}
        for name, p in demo.objects(t).items():
            seen = hide is None or not hide(t, name, p, h)
            q = p + rng.normal(0.0, noise, 2)
            objs[name] = tuple(q) if seen else None
        hand = h + rng.normal(0.0, noise, 2)
        out.append(Frame(t, None if rng.random() < hand_dropout else tuple(hand), objs))
    return out


def run(fr: list[Frame], state: SegmenterState | None = None) -> SegmenterState:
    state = new_state(["A", "B", "C"]) if state is None else state
    for f in fr:
        state, _ = update(state, f)
    return state


def rel(kind: RelationKind, a: str, *others: str) -> Relation:
    return Relation(kind, a, others)


L, R, BETWEEN = RelationKind.LEFT_OF, RelationKind.RIGHT_OF, RelationKind.BETWEEN


def assert_events_match(detected, scripted, lag=2 * DT):
    assert [(e.kind, e.obj) for e in detected] == [(e.kind, e.obj) for e in scripted]
    score = score_events(detected, scripted, lag + 1e-9)
    assert score.precision == 1.0 and score.recall == 1.0, (detected, scripted)


# ----------------------------------------------------------------------------------------------------- demos


def test_two_moves_events_states_and_moves():
    demo = make_demo(TWO_MOVES)
    state = run(frames(demo))
    assert_events_match(state.events, demo.scripted())
    assert [e.cue for e in state.events] == [Cue.MOTION, Cue.STILL] * 2
    assert all(e.detected_time >= e.time for e in state.events)
    assert all(tr.mode is ObjectState.REST for tr in state.tracks)

    task = describe_task(state)
    s0, s1, s2 = task.states
    assert [s.after for s in task.states] == [None, state.events[1], state.events[3]]
    assert {rel(L, "A", "B"), rel(L, "B", "C"), rel(L, "A", "C"), rel(R, "C", "A"), rel(BETWEEN, "B", "A", "C")} \
        <= s0.relations
    assert rel(BETWEEN, "A", "B", "C") not in s0.relations
    assert {rel(L, "B", "A"), rel(R, "A", "B"), rel(L, "A", "C"), rel(BETWEEN, "A", "B", "C")} <= s1.relations
    assert rel(BETWEEN, "B", "A", "C") not in s1.relations and rel(L, "A", "B") not in s1.relations
    assert s2.relation_strings() == sorted([
        "A left of B", "A left of C", "C left of B", "B right of A", "B right of C", "C right of A",
        "C between A and B"])
    truth = [dict(START), {**START, "A": TWO_MOVES[0][1]}, {**START, "A": TWO_MOVES[0][1], "B": TWO_MOVES[1][1]}]
    for s, want in zip(task.states, truth, strict=True):
        assert set(s.positions) == {"A", "B", "C"} and not s.held
        for name, p in want.items():
            assert np.linalg.norm(np.subtract(s.positions[name], p)) < 0.01, (s.index, name)
    assert task.final_relations == s2.relations

    assert [m.obj for m in task.moves] == ["A", "B"]
    for m, (obj, target) in zip(task.moves, TWO_MOVES, strict=True):
        assert np.linalg.norm(np.subtract(m.to_position, target)) < 0.01
        assert np.linalg.norm(np.subtract(m.from_position, START[obj])) < 0.01


def test_last_step_changes_only_an_absolute_position_and_replay_program():
    demo = make_demo(THREE_MOVES)
    seg = TaskSegmenter(["A", "B", "C"])
    for f in frames(demo):
        seg.step(f)
    assert_events_match(seg.events, demo.scripted())
    task = seg.describe()
    assert len(task.states) == 4 and len(task.moves) == 3
    s2, s3 = task.states[2], task.states[3]
    assert relations_equal(s2, s3)
    assert np.linalg.norm(np.subtract(s3.positions["A"], s2.positions["A"])) == pytest.approx(0.1, abs=0.01)
    assert not task_success(s2, s3, tol=0.05)  # same ordering, but the sub-goal is A's absolute position
    assert task_success(s3, s3, tol=0.05)
    assert np.linalg.norm(np.subtract(task.moves[2].to_position, THREE_MOVES[2][1])) < 0.01
    assert [str(a) for a in replay_actions(task)] == [
        "foveate on object A", "grasp object A", "foveate on position 0", "release object A",
        "foveate on object B", "grasp object B", "foveate on position 1", "release object B",
        "foveate on object A", "grasp object A", "foveate on position 2", "release object A"]
    look = replay_actions(task)[2]
    assert look.place == 0 and np.linalg.norm(np.subtract(look.position, THREE_MOVES[0][1])) < 0.01


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_position_noise_gives_no_spurious_events(seed):
    demo = make_demo(TWO_MOVES)
    state = run(frames(demo, noise=0.002, seed=seed, hand_dropout=0.05))
    assert_events_match(state.events, demo.scripted())
    for m, (_, target) in zip(describe_task(state).moves, TWO_MOVES, strict=True):
        # The release position is the mean of the still run's observations: much better than one 2 mm observation.
        assert np.linalg.norm(np.subtract(m.to_position, target)) < 0.003


def test_no_release_while_the_hand_holds_the_object_still():
    demo = make_demo(TWO_MOVES[:1], pause=1.0)  # the hand holds A still 1 s at its new place before leaving
    state = run(frames(demo, noise=0.002, seed=8))
    assert_events_match(state.events, demo.scripted())
    _, _, tr, _, _ = demo.carries[0]
    release = state.events[1]
    assert release.detected_time > tr + 1.0  # decided only once the hand has left (at tr + 1 s) ...
    assert abs(release.time - tr) <= 2 * DT  # ... but marked where A became static


def test_occluded_under_the_hand_while_grasped():
    demo = make_demo(TWO_MOVES[:1])

    def under_hand(t, name, p, h):  # A vanishes when the hand covers it, from the grasp until the hand leaves
        return name == "A" and np.linalg.norm(h - p) < 0.04

    state = run(frames(demo, noise=0.002, seed=4, hide=under_hand))
    assert [(e.kind, e.obj, e.cue) for e in state.events] == [
        (EventKind.GRASP, "A", Cue.OCCLUSION), (EventKind.RELEASE, "A", Cue.STILL)]
    (move,) = describe_task(state).moves
    assert np.linalg.norm(np.subtract(move.to_position, TWO_MOVES[0][1])) < 0.01
    assert np.linalg.norm(np.subtract(move.from_position, START["A"])) < 0.01
    g, r = state.events
    _, tg, tr, _, _ = demo.carries[0]
    assert g.time <= tg and r.time >= tr  # grasped when covered (before it moves), released when seen again


def test_vanishes_mid_carry_and_reappears_after_release():
    demo = make_demo(TWO_MOVES[:1])
    _, tg, tr, _, _ = demo.carries[0]

    def hidden(t, name, p, h):
        return name == "A" and tg + 0.3 < t < tr + 0.45

    state = run(frames(demo, hide=hidden))
    assert [(e.kind, e.obj, e.cue) for e in state.events] == [
        (EventKind.GRASP, "A", Cue.MOTION), (EventKind.RELEASE, "A", Cue.STILL)]
    assert abs(state.events[0].time - tg) <= 2 * DT
    (move,) = describe_task(state).moves
    assert np.linalg.norm(np.subtract(move.to_position, TWO_MOVES[0][1])) < 0.01


def test_predicted_position_follows_the_hand_while_unseen():
    demo = make_demo(TWO_MOVES[:1])
    _, tg, tr, _, _ = demo.carries[0]
    state = new_state(["A", "B", "C"])
    for f in frames(demo, hide=lambda t, name, p, h: name == "A" and tg + 0.3 < t < tr + 0.45):
        state, _ = update(state, f)
        if tg + 0.35 < f.time < tr - 0.05:
            a = state.track("A")
            assert a.mode is ObjectState.GRASPED and f.objects["A"] is None
            assert np.linalg.norm(np.subtract(a.position, demo.objects(f.time)["A"])) < 1e-6


def test_hand_never_found_grasp_by_motion_release_deferred():
    demo = make_demo(TWO_MOVES[:1])
    state = run([Frame(f.time, None, f.objects) for f in frames(demo)])
    # Moving objects are moved by the hand (the only active element); an unseen hand is not known to be away.
    assert [(e.kind, e.obj, e.cue) for e in state.events] == [(EventKind.GRASP, "A", Cue.MOTION)]
    assert abs(state.events[0].time - demo.carries[0][1]) <= 2 * DT
    assert state.track("A").mode is ObjectState.GRASPED and describe_task(state).moves == ()


def test_object_that_never_moves_gives_no_event():
    # The hand wanders: near C (6 cm, C stays visible), away, while C is out of view twice (hand far, hand unseen).
    state = new_state(["C"])
    rng = np.random.default_rng(5)
    c = np.array(START["C"])
    path = [np.array(HOME), c + (-0.06, 0.0), np.array((0.3, 0.2)), np.array(HOME)]
    t = 0.0
    for h0, h1 in zip(path[:-1], path[1:], strict=False):
        for s in np.linspace(0.0, 1.0, 30, endpoint=False):
            t += DT
            h = h0 + s * (h1 - h0)
            obs = tuple(c + rng.normal(0, 0.002, 2))
            if 1.5 < t < 1.8:
                obs = None  # out of view with the hand far away
            hand = None if 2.2 < t < 2.5 else tuple(h + rng.normal(0, 0.002, 2))
            if 2.3 < t < 2.4:
                obs = None  # out of view with the hand unseen
            state, evs = update(state, Frame(t, hand, {"C": obs}))
            assert evs == ()
    assert state.events == () and state.track("C").mode is ObjectState.REST
    (only,) = describe_task(state).states
    assert np.linalg.norm(np.subtract(only.positions["C"], c)) < 0.002
    assert describe_task(state).moves == ()


def test_pushed_object_is_reanchored_without_a_grasp():
    state = new_state(["A"])
    t = 0.0
    for i in range(40):
        t += DT
        a = (0.4, 0.15) if i < 10 else (0.4, 0.10)  # jumps 5 cm while the hand stands still 30 cm away
        state, evs = update(state, Frame(t, (0.2, -0.1), {"A": a}))
        assert evs == ()
    assert state.track("A").mode is ObjectState.REST
    assert np.allclose(state.track("A").position, (0.4, 0.10))


# --------------------------------------------------------------------------------------------- relations


def test_spatial_relations_between_and_axes():
    pos = {"A": (0.0, 0.10), "B": (0.0, -0.10), "C": (0.0, 0.0), "D": (0.0, 0.005)}
    rels = spatial_relations(pos, RelationAxis(axis=1, margin=0.01))
    assert rel(BETWEEN, "C", "A", "B") in rels and rel(BETWEEN, "C", "B", "A") in rels
    assert rel(BETWEEN, "D", "A", "B") in rels
    assert rel(L, "C", "D") not in rels and rel(L, "D", "C") not in rels  # 5 mm apart: within the margin
    assert rel(BETWEEN, "D", "A", "C") not in rels  # D is 5 mm from C: not between C and A by the margin
    assert rel(L, "A", "B") in rels and rel(R, "B", "A") in rels and rel(L, "B", "A") not in rels
    # In an image u grows to the right: the object with the smaller u is on the left.
    img = spatial_relations({"A": (100.0, 50.0), "B": (200.0, 50.0), "C": (150.0, 10.0)},
                            RelationAxis(axis=0, left_positive=False, margin=2.0))
    assert {rel(L, "A", "B"), rel(L, "A", "C"), rel(L, "C", "B"), rel(BETWEEN, "C", "A", "B")} <= img
    assert rel(L, "B", "A") not in img
    assert str(rel(BETWEEN, "C", "B", "A")) == "C between A and B"


def test_task_success():
    demo = world_state({"A": (0.4, 0.01), "B": (0.4, -0.01), "C": (0.4, -0.2)})
    close = world_state({"A": (0.43, 0.01), "B": (0.38, -0.015), "C": (0.41, -0.22)})
    assert relations_equal(demo, close) and task_success(demo, close, tol=0.05)
    far = world_state({"A": (0.46, 0.01), "B": (0.4, -0.01), "C": (0.4, -0.2)})  # A 6 cm off, same relations
    assert relations_equal(demo, far) and not task_success(demo, far, tol=0.05)
    swapped = world_state({"A": (0.4, -0.01), "B": (0.4, 0.01), "C": (0.4, -0.2)})  # within tol, B now left of A
    assert not relations_equal(demo, swapped) and not task_success(demo, swapped, tol=0.05)
    missing = world_state({"A": (0.4, 0.01), "B": (0.4, -0.01)})
    assert not task_success(demo, missing, tol=0.05)


# ------------------------------------------------------------------------------------------------- scoring


def test_score_events_missed_and_spurious():
    G, Rl = EventKind.GRASP, EventKind.RELEASE
    scripted = [TaskEvent(G, "A", 1.0), TaskEvent(Rl, "A", 2.0), TaskEvent(G, "B", 3.0), TaskEvent(Rl, "B", 4.0)]
    detected = [TaskEvent(G, "A", 1.05), TaskEvent(Rl, "A", 1.9), TaskEvent(G, "C", 3.0),  # wrong object: spurious
                TaskEvent(Rl, "B", 4.0)]  # and B's grasp is missed
    score = score_events(detected, scripted, max_lag=0.2)
    assert score.precision == pytest.approx(0.75) and score.recall == pytest.approx(0.75)
    assert score.mean_abs_lag == pytest.approx((0.05 + 0.1 + 0.0) / 3)
    assert score.missed == (scripted[2],) and score.spurious == (detected[2],)
    assert [s for _, s in score.matches] == [scripted[0], scripted[1], scripted[3]]
    # Too late, the wrong kind, one-to-one: two detections of one event match once, the closer one.
    late = score_events([TaskEvent(G, "A", 1.5), TaskEvent(Rl, "A", 1.0)], scripted[:1], max_lag=0.2)
    assert late.precision == 0.0 and late.recall == 0.0 and math.isnan(late.mean_abs_lag)
    twice = score_events([TaskEvent(G, "A", 0.9), TaskEvent(G, "A", 1.02)], scripted[:1], max_lag=0.2)
    assert twice.precision == 0.5 and twice.recall == 1.0 and twice.matches[0][0].time == 1.02
    assert score_events([], [], 0.1).precision == 1.0


# ------------------------------------------------------------------------------------------- serialisation


def test_state_round_trip_continues_identically():
    demo = make_demo(THREE_MOVES)
    fr = frames(demo, noise=0.002, seed=7)
    full = run(fr)
    half, seen_modes = new_state(["A", "B", "C"]), set()
    for i, f in enumerate(fr):
        if i % 7 == 5:  # cuts at rest, mid-carry, in still runs, between moves
            back = SegmenterState.from_dict(json.loads(json.dumps(half.to_dict(), allow_nan=False)))
            assert back == half and back.to_dict() == half.to_dict()
            resumed = run(fr[i:], back)
            assert resumed.events == full.events and resumed.states == full.states
            assert describe_task(resumed) == describe_task(full)
            seen_modes |= {(tr.mode, tr.still_since is not None) for tr in half.tracks}
        half, _ = update(half, f)
    assert seen_modes == {(ObjectState.REST, False), (ObjectState.GRASPED, False), (ObjectState.GRASPED, True)}
    seg = TaskSegmenter.from_dict(json.loads(json.dumps(run(fr[:100]).to_dict())))
    for f in fr[100:]:
        seg.step(f)
    assert seg.events == full.events and len(full.events) == 6


def test_rejects_bad_input():
    state, _ = update(new_state(["A"]), Frame(0.0, None, {"A": (0.0, 0.0)}))
    with pytest.raises(ValueError):
        update(state, Frame(0.0, None, {"A": (0.0, 0.0)}))  # time must increase
    with pytest.raises(ValueError):
        update(state, Frame(1.0, None, {"Z": (0.0, 0.0)}))  # unknown object
    with pytest.raises(ValueError):
        update(state, Frame(1.0, (0.0, 0.0, 0.0), {"A": (0.0, 0.0)}))  # mixed dimensions
    with pytest.raises(ValueError):
        new_state(["A", "A"])
    with pytest.raises(ValueError):
        TrackerConfig(rest_frames=1)


def test_a_hand_passing_over_a_resting_object_is_not_a_move():
    # The hand passes over C, hiding it (a grasp by occlusion), and goes on; C reappears where it was, and is
    # released there: the pair is dropped from the confirmed events, the moves and the chain of states.
    state = new_state(["C"])
    c = np.array(START["C"])
    t = 0.0
    for k in range(90):
        t += DT
        h = np.array(HOME) + (c - np.array(HOME)) * min(1.0, k / 30) + (0.0, 0.3 * max(0.0, (k - 45) / 45))
        hidden = 30 <= k < 40
        state, _ = update(state, Frame(t, tuple(h), {"C": None if hidden else tuple(c)}))
    kinds = [e.kind for e in state.events]
    assert kinds == [EventKind.GRASP, EventKind.RELEASE]  # the known limit, as segmented online
    assert confirmed_events(state) == ()
    task = describe_task(state)
    assert task.moves == () and len(task.states) == 1


def test_a_grasp_never_released_of_an_object_that_did_not_move_is_dropped():
    state = new_state(["C"])
    c = np.array(START["C"])
    t = 0.0
    for k in range(40):
        t += DT
        h = np.array(HOME) + (c - np.array(HOME)) * min(1.0, k / 30)
        state, _ = update(state, Frame(t, tuple(h), {"C": None if k >= 30 else tuple(c)}))
    assert [e.kind for e in state.events] == [EventKind.GRASP]
    assert confirmed_events(state) == ()


def test_the_in_hand_offset_is_the_carrys_not_the_withdrawals():
    # Carried 3 cm from the hand, set down, then the hand withdraws upwards: until the still window is full the
    # object is static and the hand moving; the offset kept is the one while it moved with the hand.
    state = new_state(["A"])
    a, t = np.array((0.4, 0.0, 0.0)), 0.0
    off = np.array((0.0, 0.0, -0.03))
    for k in range(60):  # at rest, the hand comes down onto it
        t += DT
        state, _ = update(state, Frame(t, tuple(a - off + (0, 0, 0.2 * (1 - k / 59))), {"A": tuple(a)}))
    for k in range(30):  # carried 15 cm along y
        t += DT
        p = a + (0.0, 0.005 * (k + 1), 0.0)
        state, _ = update(state, Frame(t, tuple(p - off), {"A": tuple(p)}))
    assert state.track("A").mode is ObjectState.GRASPED
    p = tuple(p)
    for k in range(3):  # set down; the hand rises 1 cm per frame
        t += DT
        state, _ = update(state, Frame(t, tuple(np.array(p) - off + (0, 0, 0.01 * (k + 1))), {"A": p}))
    assert np.allclose(state.track("A").offset, off, atol=1e-9)
    for k in range(3, 30):
        t += DT
        state, evs = update(state, Frame(t, tuple(np.array(p) - off + (0, 0, 0.01 * (k + 1))), {"A": p}))
        if evs:
            break
    (ev,) = evs
    assert ev.kind is EventKind.RELEASE and k + 1 <= 9  # the hand 8 cm up: |offset| 3 cm + hand_away 5 cm


def test_carried_hidden_and_seen_again_only_after_the_hand_let_go_is_released():
    # Hidden under the hand from the grasp to after the release (as a block carried in a closed hand): when it is
    # seen again the hand is already 17 cm away; that is not its in-hand offset, and the release is found.
    state = new_state(["A"])
    a, t = np.array((0.4, 0.0, 0.0)), 0.0
    above = np.array((0.0, 0.0, 0.07))
    for k in range(30):  # at rest; the hand comes over it and hides it
        t += DT
        state, _ = update(state, Frame(t, tuple(a + above + (0.3 * (1 - k / 29), 0, 0)), {"A": tuple(a)}))
    b = a + (0.0, 0.2, 0.0)
    for k in range(30):  # carried, unseen
        t += DT
        state, _ = update(state, Frame(t, tuple(a + above + (b - a) * (k + 1) / 30), {"A": None}))
    assert state.track("A").mode is ObjectState.GRASPED
    for k in range(6):  # set down, the hand rises, still hiding it
        t += DT
        state, _ = update(state, Frame(t, tuple(b + above + (0, 0, 0.02 * (k + 1))), {"A": None}))
    events = []
    for k in range(20):  # seen again, the hand 17 cm away and drawing back to 19 cm; the first sights creep 2 cm
        t += DT      # as the hand's shadow leaves it (its centroid is of the part not yet in view)
        p = b + (0.0, -0.005 * max(0, 4 - k), 0.0)
        state, evs = update(state, Frame(t, tuple(b + (0.0, 0.0, 0.17 + 0.005 * min(k, 4))), {"A": tuple(p)}))
        events += evs
    assert [e.kind for e in events] == [EventKind.RELEASE]
    assert np.linalg.norm(np.subtract(events[0].position, b)) < 0.005


def test_a_pause_at_the_top_of_the_lift_and_the_first_sight_after_a_hidden_carry_are_no_still_window():
    # Seen only while the hand pauses at the top of its lift (static, the hand holding it), then hidden for the 2 s
    # carry, then seen where it was set down, 13 cm away and lower, with the hand withdrawn: over the gap the two
    # sights move at 0.07 m/s, under rest_velocity. The release is where it was set down (the offline probe of a
    # program run's task found it in the air where the hand had paused: the replay let the block go there).
    state = new_state(["A"])
    a, t = np.array((0.47, -0.27, -0.52)), 0.0
    hand_off = np.array((0.02, -0.03, 0.04))  # within occlusion_radius: hidden under it, it is grasped
    for _k in range(20):  # at rest, the hand away
        t += DT
        state, _ = update(state, Frame(t, tuple(a + (0.0, -0.3, 0.1)), {"A": tuple(a)}))
    lift = a + (0.0, 0.0, 0.12)
    for k in range(10):  # the hand comes, takes it and lifts it: hidden under the hand
        t += DT
        state, _ = update(state, Frame(t, tuple(a + hand_off + (lift - a) * (k + 1) / 10), {"A": None}))
    assert state.track("A").mode is ObjectState.GRASPED
    for _k in range(8):  # the pause at the top of the lift: seen, static, the hand holding it
        t += DT
        state, evs = update(state, Frame(t, tuple(lift + hand_off), {"A": tuple(lift)}))
        assert not evs
    b = np.array((0.47, -0.19, -0.52))  # where it is set down
    for k in range(60):  # carried hidden for 2 s
        t += DT
        h = lift + (b + (0, 0, 0.12) - lift) * (k + 1) / 60 + hand_off
        state, evs = update(state, Frame(t, tuple(h), {"A": None}))
        assert not evs
    events = []
    for _k in range(10):  # seen again at b, the hand withdrawn 17 cm above it
        t += DT
        state, evs = update(state, Frame(t, tuple(b + (0.0, -0.03, 0.17)), {"A": tuple(b)}))
        events += evs
    assert [e.kind for e in events] == [EventKind.RELEASE]
    assert np.linalg.norm(np.subtract(events[0].position, b)) < 0.005
    assert events[0].time > t - 10 * DT  # marked at its first sight there, not at the pause
