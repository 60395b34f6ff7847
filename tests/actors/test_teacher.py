"""The teacher: the demonstrations it schedules, asks for and cues, and how it scores the robot's recognitions."""

from __future__ import annotations

import numpy as np
import pytest

from actors.teacher import Teacher, TeacherConfig, TeacherFrame, schedule
from schemas.base import Header, NDArray
from schemas.body import JointState
from schemas.recognition import (
    CUE_KEY,
    DEMONSTRATE_KEY,
    DemonstrationCue,
    DemonstrationRequest,
    DemoPhase,
    GraspRecognised,
)
from sim.demonstrator.grasp_demos import ALLOWED, AZIMUTHS, TIMING

DT = 1 / 30


def frame(tick: int) -> TeacherFrame:
    js = JointState(tick=tick, names=["head_pan"], q=NDArray.from_numpy(np.zeros(1)),
                    dq=NDArray.from_numpy(np.zeros(1))).stamped(Header(sim_time=tick * DT, seq=tick + 1, source="body"))
    return TeacherFrame(tick=tick, joints=js)


def run(actor: Teacher, ticks: int) -> list[tuple[int, str, object]]:
    out = []
    for k in range(ticks):
        for key, msg in actor.on_clock(k, frame(k)) or []:
            out.append((k, key, msg))
    return out


def test_schedule_trains_on_its_views_first_then_tests_without_labels() -> None:
    c = TeacherConfig(train_views=[2], test_views=[1, 3], train_per_view=2, test_per_view=1, seed=3)
    lessons = schedule(c)
    pairs = sum(len(g) for g in ALLOWED.values())
    assert len(lessons) == pairs * 2 + pairs * 2
    train = [x for x in lessons if x.phase == DemoPhase.TRAIN]
    assert [x.sequence for x in lessons] == list(range(len(lessons)))
    assert lessons[: len(train)] == train and {x.view for x in train} == {2}
    assert {x.spec.azimuth_deg for x in lessons[len(train):]} == {AZIMUTHS[1], AZIMUTHS[3]}
    assert all(x.spec.grasp in ALLOWED[x.spec.object] for x in lessons)
    assert schedule(c) == lessons  # seeded
    assert schedule(c.model_copy(update={"seed": 4})) != lessons


def test_asks_for_each_demonstration_cues_its_start_and_end_and_says_when_done() -> None:
    actor = Teacher(TeacherConfig(objects=["box"], train_views=[2], test_views=[3], train_per_view=1,
                                  test_per_view=1, gap_s=0.2, start_s=0.1))
    total = TIMING.duration + 0.2
    out = run(actor, int((0.1 + 4 * total) / DT) + 10)
    requests = [(k, m) for k, key, m in out if key == DEMONSTRATE_KEY]
    cues = [(k, m) for k, key, m in out if key == CUE_KEY]
    assert [m.sequence for _, m in requests] == [0, 1, 2, 3]
    assert all(isinstance(m, DemonstrationRequest) and m.object == "box" for _, m in requests)
    starts = [(k, m) for k, m in cues if m.event == "start"]
    ends = [(k, m) for k, m in cues if m.event == "end"]
    assert [k for k, _ in starts] == [k for k, _ in requests]
    for (k0, s), (k1, e) in zip(starts, ends, strict=True):
        assert s.sequence == e.sequence
        assert (k1 - k0) * DT == pytest.approx(TIMING.duration, abs=2 * DT)
    train = [m for _, m in starts if m.phase == DemoPhase.TRAIN]
    test = [m for _, m in starts if m.phase == DemoPhase.TEST]
    assert len(train) == 2 and all(m.grasp is not None for m in train)
    assert len(test) == 2 and all(m.grasp is None for m in test)
    assert ends[-1][1].last and not any(m.last for _, m in ends[:-1])
    done = [m for _, key, m in out if key == "metrics/teacher/done"]
    assert len(done) == 1 and done[0].value == 1


def test_scores_test_recognitions_once_and_ignores_training_ones() -> None:
    actor = Teacher(TeacherConfig(objects=["box"], train_views=[2], test_views=[3], train_per_view=1,
                                  test_per_view=1))
    lessons = actor.lessons
    test = [x for x in lessons if x.phase == DemoPhase.TEST]
    train = [x for x in lessons if x.phase == DemoPhase.TRAIN]
    assert actor.on_recognised(GraspRecognised(sequence=train[0].sequence, object="blue", grasp="power",
                                               posterior={}, frames=3)) is None
    right, wrong = test[0], test[1]
    out = dict(actor.on_recognised(GraspRecognised(sequence=right.sequence, object="blue", grasp=right.spec.grasp,
                                                   posterior={}, frames=9)))
    assert out["metrics/teacher/recognition_rate"].value == 1.0
    other = "power" if wrong.spec.grasp == "precision" else "precision"
    out = dict(actor.on_recognised(GraspRecognised(sequence=wrong.sequence, object="blue", grasp=other,
                                                   posterior={}, frames=9)))
    assert out["metrics/teacher/recognition_rate"].value == 0.5 and out["metrics/teacher/tested"].value == 2
    assert actor.on_recognised(GraspRecognised(sequence=wrong.sequence, object="blue", grasp=wrong.spec.grasp,
                                               posterior={}, frames=9)) is None  # scored once


def test_more_demonstrations_of_one_object_on_request() -> None:
    lessons = schedule(TeacherConfig(train_views=[1, 2], test_views=[3], train_per_view=1, test_per_view=1,
                                     per_object={"box": 3}))
    train = [x for x in lessons if x.phase == DemoPhase.TRAIN]
    assert sum(x.spec.object == "box" for x in train) == 2 * 2 * 3  # two grasps, two views, three each
    assert sum(x.spec.object == "small_sphere" for x in train) == 2
    assert sum(x.spec.object == "box" for x in lessons if x.phase == DemoPhase.TEST) == 2


def test_a_data_set_has_every_demonstration_labelled() -> None:
    lessons = schedule(TeacherConfig(all_labelled=True, train_views=[1, 2], test_views=[], train_per_view=1))
    assert lessons and all(x.phase == DemoPhase.TRAIN for x in lessons)
    assert {x.view for x in lessons} == {1, 2}


def test_a_bad_view_or_object_is_one_readable_error() -> None:
    with pytest.raises(ValueError, match="view 9"):
        Teacher(TeacherConfig(train_views=[9]))
    with pytest.raises(ValueError, match="no demonstration of cup"):
        Teacher(TeacherConfig(objects=["cup"]))


def test_cue_is_a_schema_with_a_phase() -> None:
    with pytest.raises(ValueError):
        DemonstrationCue(sequence=0, event="start", phase="exam", view=0)


def test_the_mirror_game_comes_first_at_every_place_and_leaves_the_other_lessons_as_they_were() -> None:
    base = TeacherConfig(train_views=[2], test_views=[1, 3], train_per_view=1, test_per_view=1, seed=4)
    with_mirror = base.model_copy(update={"mirror_per_view": 1})
    plain, lessons = schedule(base), schedule(with_mirror)
    n_pairs = sum(len(g) for g in ALLOWED.values())
    mirror = lessons[: n_pairs * len(AZIMUTHS)]
    assert [m.phase for m in mirror] == [DemoPhase.MIRROR] * len(mirror)
    assert sorted({m.view for m in mirror}) == list(range(len(AZIMUTHS)))  # every place
    assert {(m.spec.object, m.spec.grasp) for m in mirror} == {(o, g) for o in ALLOWED for g in ALLOWED[o]}
    rest = lessons[len(mirror):]
    assert [(r.spec, r.phase, r.view) for r in rest] == [(p.spec, p.phase, p.view) for p in plain]
    assert [x.sequence for x in lessons] == list(range(len(lessons)))
    # all_labelled labels the data set, not the mirror game
    labelled = schedule(with_mirror.model_copy(update={"all_labelled": True}))
    assert {x.phase for x in labelled[: len(mirror)]} == {DemoPhase.MIRROR}
    assert {x.phase for x in labelled[len(mirror):]} == {DemoPhase.TRAIN}
    # the request says so, and the cue carries no label
    teacher = Teacher(with_mirror)
    out = run(teacher, 20)  # the first lesson 0.5 s after the start
    (req,) = [m for _, k, m in out if k == DEMONSTRATE_KEY]
    (cue,) = [m for _, k, m in out if k == CUE_KEY]
    assert isinstance(req, DemonstrationRequest) and req.mirror
    assert cue.phase == DemoPhase.MIRROR and cue.grasp is None
