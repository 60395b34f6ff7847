"""The gesture teacher (thesis 4.3.2): the empty scene first, then the gestures it asks for and cues, in simulated
time; deterministic, and resumed from its state as if it had never stopped."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from actors.gesture_teacher import (
    GestureTeacher,
    GestureTeacherConfig,
    GestureTeacherFrame,
    GestureTeacherState,
    schedule,
)
from runtime import registry
from schemas.base import Header, NDArray
from schemas.body import JointState
from schemas.imitation import GESTURE_CUE_KEY, GESTURE_KEY, GestureEvent, GestureRequest
from sim.demonstrator.script import load_demo

DT = 1 / 30
SHORT = {"gestures": ["wave", "point"], "azimuths_deg": [180.0, 150.0], "away_s": 1.0, "gap_s": 0.5}


def frame(tick: int) -> GestureTeacherFrame:
    js = JointState(tick=tick, names=["head_pan"], q=NDArray.from_numpy(np.zeros(1)),
                    dq=NDArray.from_numpy(np.zeros(1))).stamped(Header(sim_time=tick * DT, seq=tick + 1, source="body"))
    return GestureTeacherFrame(tick=tick, joints=js)


def run(actor: GestureTeacher, start: int, end: int) -> list[tuple[int, str, object]]:
    out = []
    for k in range(start, end):
        for key, msg in actor.on_clock(k, frame(k)) or []:
            out.append((k, key, msg))
    return out


def total_ticks(c: GestureTeacherConfig) -> int:
    return int((c.away_s + sum(s.duration + c.gap_s for s in schedule(c))) / DT) + 10


def test_schedule_is_azimuths_outside_gestures_inside_with_the_scripts_lengths() -> None:
    c = GestureTeacherConfig(**SHORT, repeats=2)
    shown = schedule(c)
    assert [(s.azimuth_deg, s.script) for s in shown] == [
        (180.0, "wave"), (180.0, "wave"), (180.0, "point"), (180.0, "point"),
        (150.0, "wave"), (150.0, "wave"), (150.0, "point"), (150.0, "point")]
    assert [s.sequence for s in shown] == list(range(1, 9))  # 0 is the away step
    assert all(s.duration == load_demo(s.script).length for s in shown)
    assert GestureTeacherConfig().gestures == ["wave", "point", "arm_trajectory"]
    assert registry.lookup("gesture_teacher") is GestureTeacher


def test_the_empty_scene_first_then_each_gesture_started_and_ended_on_time_and_done_once() -> None:
    c = GestureTeacherConfig(**SHORT, distance=1.7)
    out = run(GestureTeacher(c), 0, total_ticks(c))
    requests = [(k, m) for k, key, m in out if key == GESTURE_KEY]
    cues = [(k, m) for k, key, m in out if key == GESTURE_CUE_KEY]
    assert requests[0] == (0, GestureRequest(sequence=0, script=None)) and requests[0][1].distance is None
    assert cues[0][0] == 0 and cues[0][1].event == GestureEvent.AWAY and cues[0][1].sequence == 0
    shown = schedule(c)
    starts = [(k, m) for k, m in cues if m.event == GestureEvent.START]
    ends = [(k, m) for k, m in cues if m.event == GestureEvent.END]
    assert len(cues) == 1 + 2 * len(shown) and len(starts) == len(ends) == len(shown)
    assert [m.event for _, m in cues[1:]] == [GestureEvent.START, GestureEvent.END] * len(shown)  # in pairs
    assert [(m.sequence, m.script, m.azimuth_deg, m.distance) for _, m in requests[1:]] == [
        (s.sequence, s.script, s.azimuth_deg, 1.7) for s in shown]
    assert [k for k, _ in starts] == [k for k, _ in requests[1:]]  # each request cued in its tick
    assert starts[0][0] * DT == pytest.approx(c.away_s, abs=1.5 * DT)
    for s, (k0, a), (k1, b) in zip(shown, starts, ends, strict=True):
        assert a.sequence == b.sequence == s.sequence and a.gesture == b.gesture == s.script
        assert a.azimuth_deg == b.azimuth_deg == s.azimuth_deg
        assert (k1 - k0) * DT == pytest.approx(s.duration, abs=1.5 * DT)  # the script's length
    for (k1, _), (k0, _) in zip(ends, starts[1:], strict=False):
        assert (k0 - k1) * DT == pytest.approx(c.gap_s, abs=1.5 * DT)
    assert ends[-1][1].last and starts[-1][1].last and not any(m.last for _, m in cues[:-2])
    done = [(k, m) for k, key, m in out if key == "metrics/gesture_teacher/done"]
    assert len(done) == 1 and done[0][1].value == 1 and done[0][0] > ends[-1][0]


def test_the_same_config_gives_the_same_lessons_tick_for_tick() -> None:
    c = GestureTeacherConfig(**SHORT)
    a, b = (run(GestureTeacher(c), 0, total_ticks(c)) for _ in range(2))
    assert [(k, key, m.model_dump()) for k, key, m in a] == [(k, key, m.model_dump()) for k, key, m in b]


@pytest.mark.parametrize("stop", [10, 80, 180])  # away, mid-gesture, resting between gestures
def test_a_teacher_restarted_from_its_state_goes_on_where_it_stopped(stop: int) -> None:
    c = GestureTeacherConfig(**SHORT)
    end = total_ticks(c)
    whole = run(GestureTeacher(c), 0, end)
    first = GestureTeacher(c)
    before = run(first, 0, stop)
    again = GestureTeacher(c)
    again.state = GestureTeacherState.from_tree(first.state.tree())  # as the host restores a checkpoint
    after = run(again, stop, end)
    assert [(k, key, m.model_dump()) for k, key, m in before + after] == [
        (k, key, m.model_dump()) for k, key, m in whole]


def test_silent_until_the_body_speaks_and_an_unknown_gesture_is_one_readable_error() -> None:
    actor = GestureTeacher(GestureTeacherConfig(**SHORT))
    assert actor.on_clock(0, GestureTeacherFrame(tick=0, joints=None)) is None
    assert actor.state.t_next is None
    with pytest.raises(ValidationError, match="no gesture script juggle .*wave"):
        GestureTeacherConfig(gestures=["wave", "juggle"])
