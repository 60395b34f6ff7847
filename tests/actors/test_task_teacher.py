"""The task teacher (thesis 4.3.3): task after task asked for and cued in simulated time, each the script's length
then a gap; deterministic, and resumed from its state as if it had never stopped."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from actors.task_teacher import (
    TaskTeacher,
    TaskTeacherConfig,
    TaskTeacherFrame,
    TaskTeacherState,
    schedule,
)
from runtime import registry
from schemas.base import Header, NDArray
from schemas.body import JointState
from schemas.program import TASK_CUE_KEY, TASK_KEY, TaskCue, TaskCueEvent, TaskRequest
from sim.demonstrator.task_demos import TIMING

DT = 1 / 30
SHORT = {"tasks": 3, "seed": 1, "moves_range": (1, 2), "gap_s": 0.5}
DONE_KEY = "metrics/task_teacher/done"


def frame(tick: int) -> TaskTeacherFrame:
    js = JointState(tick=tick, names=["head_pan"], q=NDArray.from_numpy(np.zeros(1)),
                    dq=NDArray.from_numpy(np.zeros(1))).stamped(Header(sim_time=tick * DT, seq=tick + 1, source="body"))
    return TaskTeacherFrame(tick=tick, joints=js)


def run(actor: TaskTeacher, start: int, end: int) -> list[tuple[int, str, object]]:
    out = []
    for k in range(start, end):
        for key, msg in actor.on_clock(k, frame(k)) or []:
            out.append((k, key, msg))
    return out


def total_ticks(c: TaskTeacherConfig) -> int:
    return int(sum(s.duration + c.gap_s for s in schedule(c)) / DT) + 10


def dumped(out: list[tuple[int, str, object]]) -> list[tuple[int, str, dict]]:
    return [(k, key, m.model_dump()) for k, key, m in out]  # type: ignore[attr-defined]


def test_schedule_sequences_from_one_seeds_in_turn_moves_in_range_and_the_scripts_lengths() -> None:
    c = TaskTeacherConfig(tasks=12, seed=40, moves_range=(2, 4))
    shown = schedule(c)
    assert [s.sequence for s in shown] == list(range(1, 13))
    assert [s.seed for s in shown] == list(range(40, 52))
    assert all(2 <= s.n_moves <= 4 for s in shown)
    assert len({s.n_moves for s in shown}) > 1  # drawn, not fixed
    assert all(s.duration == TIMING.duration(s.n_moves) for s in shown)
    assert all(s.azimuth_deg == 180.0 for s in shown)
    assert schedule(c) == shown  # deterministic per config
    assert [s.n_moves for s in schedule(TaskTeacherConfig(tasks=5, moves_range=(3, 3)))] == [3] * 5
    assert TaskTeacherConfig().tasks >= 20
    assert registry.lookup("task_teacher") is TaskTeacher


@pytest.mark.parametrize("bad", [(0, 2), (3, 2), (1, 9), (-1, 1)])
def test_a_bad_moves_range_is_rejected(bad: tuple[int, int]) -> None:
    with pytest.raises(ValidationError, match="moves_range"):
        TaskTeacherConfig(moves_range=bad)


def test_each_task_requested_and_started_in_one_tick_ended_after_its_length_then_the_gap_and_done_once() -> None:
    c = TaskTeacherConfig(**SHORT, distance=1.6, azimuth_deg=150.0)
    out = run(TaskTeacher(c), 0, total_ticks(c))
    shown = schedule(c)
    requests = [(k, m) for k, key, m in out if key == TASK_KEY]
    cues = [(k, m) for k, key, m in out if key == TASK_CUE_KEY]
    assert all(isinstance(m, TaskRequest) for _, m in requests) and all(isinstance(m, TaskCue) for _, m in cues)
    assert [(m.sequence, m.seed, m.n_moves, m.azimuth_deg, m.distance) for _, m in requests] == [
        (s.sequence, s.seed, s.n_moves, 150.0, 1.6) for s in shown]
    assert [m.event for _, m in cues] == [TaskCueEvent.START, TaskCueEvent.END] * len(shown)  # in pairs
    starts, ends = cues[0::2], cues[1::2]
    assert [k for k, _ in starts] == [k for k, _ in requests]  # each request cued in its tick
    assert starts[0][0] == 0  # the first at once
    for s, (k0, a), (k1, b) in zip(shown, starts, ends, strict=True):
        assert a.sequence == b.sequence == s.sequence
        assert (k1 - k0) * DT == pytest.approx(s.duration, abs=1.5 * DT)  # the script's length
    for (k1, _), (k0, _) in zip(ends, starts[1:], strict=False):
        # the gap and one tick more (the gap's end is a tick of its own, with no output), or two by rounding
        assert (k0 - k1) * DT == pytest.approx(c.gap_s + DT, abs=1.5 * DT)
    assert starts[-1][1].last and ends[-1][1].last
    assert not any(m.last for _, m in cues[:-2])
    done = [(k, m) for k, key, m in out if key == DONE_KEY]
    assert len(done) == 1 and done[0][1].value == 1 and done[0][0] > ends[-1][0]
    assert (done[0][0] - ends[-1][0]) * DT == pytest.approx(c.gap_s + DT, abs=1.5 * DT)
    tasks = [m.value for _, key, m in out if key == "metrics/task_teacher/tasks"]
    assert tasks == [s.sequence for s in shown]
    # nothing more once done
    actor = TaskTeacher(c)
    run(actor, 0, total_ticks(c))
    assert run(actor, total_ticks(c), total_ticks(c) + 60) == []


def test_the_same_config_gives_the_same_tasks_tick_for_tick_and_another_seed_others() -> None:
    c = TaskTeacherConfig(**SHORT)
    a, b = (run(TaskTeacher(c), 0, total_ticks(c)) for _ in range(2))
    assert dumped(a) == dumped(b)
    assert [s.n_moves for s in schedule(c)] == [1, 2, 2]  # SHORT's draw: tasks of both lengths
    other = schedule(TaskTeacherConfig(**{**SHORT, "seed": 2}))
    assert [(s.seed, s.n_moves) for s in other] != [(s.seed, s.n_moves) for s in schedule(c)]


def test_a_teacher_restarted_from_its_state_goes_on_where_it_stopped() -> None:
    c = TaskTeacherConfig(**SHORT)
    end = total_ticks(c)
    whole = run(TaskTeacher(c), 0, end)
    cue_ticks = [k for k, key, _ in whole if key == TASK_CUE_KEY]
    k_end, k_next = cue_ticks[1], cue_ticks[2]  # the first task's end, the second's start
    # at the start, mid-task, at and after a task's end, in the gap, at the next start, in the last task
    for stop in (1, 100, k_end, k_end + 1, k_next - 1, k_next, k_next + 1, end - 200):
        first = TaskTeacher(c)
        before = run(first, 0, stop)
        again = TaskTeacher(c)
        again.state = TaskTeacherState.model_validate(first.state.model_dump())  # as a checkpoint restores it
        assert dumped(before + run(again, stop, end)) == dumped(whole), stop
    again = TaskTeacher(c)
    first = TaskTeacher(c)
    before = run(first, 0, 100)
    again.state = TaskTeacherState.from_tree(first.state.tree())  # type: ignore[assignment]
    assert dumped(before + run(again, 100, end)) == dumped(whole)


def test_silent_until_the_body_speaks() -> None:
    actor = TaskTeacher(TaskTeacherConfig(**SHORT))
    assert actor.on_clock(0, TaskTeacherFrame(tick=0, joints=None)) is None
    assert actor.state.t_next is None and actor.state.lesson == 0
    out = actor.on_clock(1, frame(1))
    assert out is not None and [key for key, _ in out] == [TASK_KEY, TASK_CUE_KEY]


def test_a_mixed_set_shows_the_gestures_among_the_tasks_cued_with_what_was_shown() -> None:
    from schemas.imitation import GESTURE_KEY, GestureRequest
    from sim.demonstrator.script import load_demo

    c = TaskTeacherConfig(**SHORT, gestures=["hover_left", "lift_left"], gesture_azimuths_deg=[170.0, 190.0])
    lessons = schedule(c)
    assert len(lessons) == 3 + 4 and [x.sequence for x in lessons] == list(range(1, 8))
    gestures = [x for x in lessons if x.gesture is not None]
    assert sorted((x.gesture, x.azimuth_deg) for x in gestures) == [
        ("hover_left", 170.0), ("hover_left", 190.0), ("lift_left", 170.0), ("lift_left", 190.0)]
    assert all(x.duration == load_demo(x.gesture).length for x in gestures)
    assert [x.gesture for x in lessons] != [None] * 3 + [x.gesture for x in gestures]  # shuffled, not appended
    assert schedule(c) == lessons
    out = run(TaskTeacher(c), 0, total_ticks(c) + 400)
    requests = [m for _, key, m in out if key in (TASK_KEY, GESTURE_KEY)]
    assert [type(m) for m in requests] == [GestureRequest if x.gesture else TaskRequest for x in lessons]
    starts = [m for _, key, m in out if key == TASK_CUE_KEY and m.event is TaskCueEvent.START]
    assert [m.shown for m in starts] == [x.gesture or "task" for x in lessons]
    with pytest.raises(ValidationError, match="no gesture script"):
        TaskTeacherConfig(gestures=["juggle"])


def test_with_replay_the_blocks_go_back_the_robot_is_cued_and_the_next_task_waits_for_its_report(caplog) -> None:
    from schemas.program import TaskReplayed
    from schemas.world import PLACE_KEY, PlaceObjects

    c = TaskTeacherConfig(tasks=2, seed=7, moves_range=(1, 1), gap_s=0.5, replay=True, settle_s=1.0,
                          replay_timeout_s=20.0)
    actor = TaskTeacher(c)
    first, second = schedule(c)
    end_tick = int(first.duration / DT) + 2
    out = run(actor, 0, end_tick + 1)
    places = [(k, m) for k, key, m in out if key == PLACE_KEY]
    ((k_place, place),) = places
    assert isinstance(place, PlaceObjects) and place.seed == first.seed and place.only is None  # the task's start
    cues = [(k, m.event) for k, key, m in out if key == TASK_CUE_KEY]
    assert cues[-1] == (k_place, TaskCueEvent.END)
    out = run(actor, end_tick + 1, end_tick + 200)  # settle, cue the replay, then wait for the robot
    cues = [(k, m.event, m.sequence) for k, key, m in out if key == TASK_CUE_KEY]
    ((k_replay, event, seq),) = cues
    assert event == TaskCueEvent.REPLAY and seq == 1 and (k_replay - k_place) * DT == pytest.approx(1.0, abs=0.05)
    assert not [m for _, key, m in out if key == TASK_KEY]  # the next task waits
    assert actor.on_replayed(TaskReplayed(sequence=1, moves=[])) is None
    out = run(actor, end_tick + 200, end_tick + 260)  # the last block settles (1 s), then the gap
    cues = [(m.event, m.sequence) for _, key, m in out if key == TASK_CUE_KEY]
    assert cues[0] == (TaskCueEvent.REPLAYED, 1) and (TaskCueEvent.START, 2) in cues  # after the gap
    # the second replay is never reported: the caregiver's patience runs out, with one warning
    out = run(actor, end_tick + 260, end_tick + 260 + int((second.duration + 1.0 + 20.0 + 1.0) / DT) + 5)
    cues = [(m.event, m.sequence) for _, key, m in out if key == TASK_CUE_KEY]
    assert (TaskCueEvent.REPLAY, 2) in cues and (TaskCueEvent.REPLAYED, 2) in cues
    assert any("no replay within" in r.message for r in caplog.records)
    assert actor.state.step.name == "DONE" or any(key == DONE_KEY for _, key, _ in out)
