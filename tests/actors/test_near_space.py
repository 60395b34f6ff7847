"""The near-space map actor on synthetic eye outputs: it attends to each object in view in turn (nearest to the
centre first), memorises the gaze once the eyes have fixated it, skips what it cannot fixate, learns its reach from
the hand's fixations, and hands the eyes back to the hand when the map is complete."""

from __future__ import annotations

import numpy as np
import pytest

from actors.near_space import NearSpace, NearSpaceConfig, NearSpaceFrame, Step
from schemas.vision import BlobFeatures, BlobObservation, FixationPoint, GazeState, StereoFeatures
from schemas.world import ATTEND_KEY, NEAR_SPACE_KEY, NearSpaceMap
from skills.stereo import head_base_point


def blob(name: str, u: float, v: float) -> BlobObservation:
    return BlobObservation(name=name, u=u, v=v, area=80.0, theta=0.0, at_border=False)


def frame(tick: int, target: str, mode: str = "fixating", seen: tuple[str, ...] = ("red", "blue", "green"),
          distance: float = 0.45) -> NearSpaceFrame:
    where = {"red": (170.0, 125.0), "blue": (60.0, 40.0), "green": (160.0, 120.0), "yellow": (300.0, 200.0)}
    blobs = [blob(n, *where[n]) for n in seen]
    return NearSpaceFrame(
        tick=tick,
        blobs=BlobFeatures(tick=tick, left=blobs, right=blobs, lost=[], camera=(207.8, 207.8, 160.0, 120.0)),
        features=StereoFeatures(tick=tick, target=target, y=(160.0, 120.0, 0.0), lost=False),
        gaze=GazeState(tick=tick, pan=0.3, tilt=-0.9, vergence=0.08, mode=mode),
        fixation=FixationPoint(tick=tick, x=distance, y=0.0, z=0.0, distance=distance, valid=True))


def messages(out, key):
    return [m for k, m in out or [] if k == key]


def run(actor: NearSpace, ticks: int, target_of, start: int = 0, **kw) -> list:
    outs = []
    for t in range(start, start + ticks):
        outs.append(actor.on_clock(t, frame(t, target_of(actor), **kw)) or [])
    return outs


def test_attends_to_each_object_in_turn_and_memorises_its_gaze() -> None:
    actor = NearSpace(NearSpaceConfig(search_gaze=None, settle_ticks=3))
    outs = run(actor, 20, lambda a: a.state.attending or "green")
    attends = [m.colour for o in outs for m in messages(o, ATTEND_KEY)]
    assert attends == ["red", "blue", None]  # nearest to the centre first; the hand's green never; then back
    maps: list[NearSpaceMap] = [m for o in outs for m in messages(o, NEAR_SPACE_KEY)]
    final = maps[-1]
    assert final.complete and [o.id for o in final.objects] == ["blue", "red"]
    red = final.objects[1]
    assert (red.pan, red.tilt, red.vergence, red.distance_m) == (0.3, -0.9, 0.08, 0.45)
    np.testing.assert_allclose(red.head_xyz, head_base_point(0.3, -0.9, (0.45, 0.0, 0.0)))
    assert actor.state.step == Step.DONE
    assert run(actor, 3, lambda a: "green", start=20) == [[], [], []]  # done: nothing more


def test_the_reach_is_the_farthest_hand_fixation_seen() -> None:
    actor = NearSpace(NearSpaceConfig(search_gaze=None, settle_ticks=2))
    actor.on_clock(0, frame(0, "green", seen=(), distance=0.52))  # the eyes fixate the hand at 52 cm
    actor.on_clock(1, frame(1, "green", seen=(), distance=0.40))
    assert actor.state.reach_m == pytest.approx(0.52)
    outs = run(actor, 12, lambda a: "red", start=2, seen=("red",), distance=0.65)
    final = [m for o in outs for m in messages(o, NEAR_SPACE_KEY)][-1]
    assert final.reach_m == pytest.approx(0.52)  # fixating an object does not change the reach
    assert final.objects[0].within_reach is False  # 65 cm: beyond the hand's 52 cm and the fingers' 10 cm
    near = NearSpace(NearSpaceConfig(search_gaze=None, settle_ticks=2))
    near.on_clock(0, frame(0, "green", seen=(), distance=0.52))
    outs = run(near, 12, lambda a: "red", start=1, seen=("red",), distance=0.6)
    assert [m for o in outs for m in messages(o, NEAR_SPACE_KEY)][-1].objects[0].within_reach  # the fingers reach


def test_an_object_never_fixated_is_skipped() -> None:
    actor = NearSpace(NearSpaceConfig(search_gaze=None, settle_ticks=3, timeout_ticks=5))
    outs = run(actor, 30, lambda a: a.state.attending or "green", mode="saccade", seen=("red",))
    assert actor.state.objects == {}
    assert actor.state.step == Step.DONE
    final = [m for o in outs for m in messages(o, NEAR_SPACE_KEY)][-1]
    assert final.complete and final.objects == []


def test_nothing_in_view_waits_then_completes_an_empty_map() -> None:
    """Nothing in view (an object knocked off the table): the map waits ``empty_after_ticks``, then is complete
    with no object, so that its readers go on; an object in view in time is mapped as usual."""
    actor = NearSpace(NearSpaceConfig(search_gaze=None, empty_after_ticks=10))
    outs = run(actor, 11, lambda a: "green", seen=("green",))
    assert all(o == [] for o in outs) and actor.state.step == Step.FIND
    outs = run(actor, 1, lambda a: "green", start=11, seen=("green",))
    (final,) = messages(outs[0], NEAR_SPACE_KEY)
    assert final.complete and final.objects == [] and actor.state.step == Step.DONE
    late = NearSpace(NearSpaceConfig(search_gaze=None, settle_ticks=3, empty_after_ticks=10))
    run(late, 8, lambda a: "green", seen=("green",))
    run(late, 20, lambda a: a.state.attending or "green", start=8, seen=("red", "green"))
    assert late.state.step == Step.DONE and list(late.state.objects) == ["red"]


def test_objects_placed_anew_or_a_remap_request_forget_the_map_and_make_it_again() -> None:
    from schemas.world import PlaceObjects, RemapRequest

    actor = NearSpace(NearSpaceConfig(search_gaze=None, settle_ticks=3))
    run(actor, 20, lambda a: a.state.attending or "green")
    assert actor.state.step == Step.DONE and len(actor.state.objects) == 2
    actor.on_place(PlaceObjects(seed=3))
    assert actor.state.step == Step.FIND and actor.state.objects == {}
    outs = run(actor, 20, lambda a: a.state.attending or "green", start=20, seen=("yellow", "green"))
    maps: list[NearSpaceMap] = [m for o in outs for m in messages(o, NEAR_SPACE_KEY)]
    assert maps[-1].complete and [o.id for o in maps[-1].objects] == ["yellow"] and maps[-1].generation == 1
    assert all(m.generation == 1 for m in maps)
    actor.on_remap(RemapRequest(reason="yellow not where it was mapped"))
    outs = run(actor, 20, lambda a: a.state.attending or "green", start=40, seen=("yellow", "green"))
    assert [m for o in outs for m in messages(o, NEAR_SPACE_KEY)][-1].generation == 2


def test_each_pass_starts_by_holding_the_search_gaze_then_releases_it() -> None:
    from schemas.learning import GAZE_GOAL_KEY

    actor = NearSpace(NearSpaceConfig(settle_ticks=3, search_gaze=(0.5, -0.95, 0.06), search_ticks=4))
    outs = run(actor, 30, lambda a: a.state.attending or "green")
    goals = [(t, m) for t, o in enumerate(outs) for m in messages(o, GAZE_GOAL_KEY)]
    assert [m.hold for _, m in goals] == [True, False] and goals[0][0] == 0 and goals[1][0] == 4
    assert (goals[0][1].pan, goals[0][1].tilt) == (0.5, -0.95)
    attends = [(t, m.colour) for t, o in enumerate(outs) for m in messages(o, ATTEND_KEY)]
    assert attends[0][0] > goals[1][0]  # objects are looked for only after the search gaze
    assert actor.state.step == Step.DONE


def test_an_object_seen_but_out_of_view_after_a_saccade_is_looked_for_again_from_the_search_gaze() -> None:
    from schemas.learning import GAZE_GOAL_KEY

    actor = NearSpace(NearSpaceConfig(settle_ticks=3, search_gaze=(0.5, -0.95, 0.06), search_ticks=2))
    outs, t = [], 0
    while not actor.state.objects and t < 30:  # red and blue in view until red is memorised
        outs.append(actor.on_clock(t, frame(t, actor.state.attending or "green")) or [])
        t += 1
    assert list(actor.state.objects) == ["red"]
    for _ in range(4):  # now blue is out of view: back to the search gaze (held 2 ticks, then released)
        outs.append(actor.on_clock(t, frame(t, "green", seen=("green",))) or [])
        t += 1
    holds = [m.hold for o in outs for m in messages(o, GAZE_GOAL_KEY)]
    assert holds == [True, False, True, False] and actor.state.step == Step.FIND
    for _ in range(10):  # from there blue is in view again
        outs.append(actor.on_clock(t, frame(t, actor.state.attending or "green", seen=("blue", "green"))) or [])
        t += 1
    assert sorted(actor.state.objects) == ["blue", "red"] and actor.state.step == Step.DONE


def test_an_object_not_found_again_after_one_search_ends_the_pass_without_it() -> None:
    actor = NearSpace(NearSpaceConfig(settle_ticks=3, search_gaze=(0.5, -0.95, 0.06), search_ticks=2))
    t = 0
    while not actor.state.objects and t < 30:
        actor.on_clock(t, frame(t, actor.state.attending or "green"))
        t += 1
    for k in range(12):
        actor.on_clock(t + k, frame(t + k, "green", seen=("green",)))
    assert actor.state.step == Step.DONE and list(actor.state.objects) == ["red"]


def test_the_reach_covers_the_hand_fixations_the_arm_head_map_was_learned_from() -> None:
    import json

    from schemas.learning import ModelMessage
    from skills import lwr
    from skills.stereo import psi_from_vergence, vergence_distance

    rng = np.random.default_rng(0)
    x = np.column_stack([rng.uniform(0.3, 0.7, 200), rng.uniform(-1.1, -0.8, 200), rng.uniform(0.06, 0.12, 200),
                         rng.uniform(-1.0, 0.0, 200)])
    state = lwr.init(4, 3, width=np.array([0.1, 0.1, 0.01, 0.3]), threshold=1.0)
    for xi in x:
        state = lwr.update(state, xi, np.zeros(3))
    msg = ModelMessage(map="arm_head", version=1, kind="lwr", samples=200,
                       inputs=["pan*", "tilt*", "vergence*", "arm_3"], outputs=["arm_1", "arm_2", "arm_4"],
                       params_json=json.dumps(lwr.to_dict(state)))
    actor = NearSpace(NearSpaceConfig(search_gaze=None))
    actor.on_model(msg)
    far = vergence_distance(0.07, psi_from_vergence(float(state.centres[:, 2].min())))
    assert actor.state.reach_m == far and 0.07 / 2 / np.tan(0.12) < far <= 0.07 / 2 / np.tan(0.06)
    actor.on_model(msg.model_copy(update={"map": "head_arm"}))  # another map: no change
    assert actor.state.reach_m == far
