"""The teacher: the caregiver who shows the robot grasps (thesis section 3.2.4's demonstrations, issue 11).

The teacher is part of the robot's world, not of the robot: it asks the demonstrator across the table to perform
scripted grasps (``world/demonstrate``, applied by the body: :meth:`sim.body_sim.BodySim.demonstrate`) one after
another, and tells the robot when each starts and ends (``teacher/cue``). A ``train`` demonstration comes with its
label, as the thesis' labelled training sequences; a ``test`` one does not: the robot's recogniser must say which
grasp it saw (``recogniser/recognised``), and the teacher scores it against what it asked for. The score is the
stage gate's metric (``metrics/teacher/recognition_rate`` over ``metrics/teacher/tested``).

The schedule (:func:`schedule`): the demonstrator's places are the views of
:data:`sim.demonstrator.grasp_demos.AZIMUTHS`; for every (object, grasp) pair the demonstrations allow
(:data:`~sim.demonstrator.grasp_demos.ALLOWED`, optionally only some objects), ``train_per_view`` demonstrations at
each of ``train_views`` and ``test_per_view`` at each of ``test_views``, in a seeded random order within each phase,
the training ones first. Before them come the mirror game's (``mirror_per_view`` at each of ``mirror_views``, phase
``mirror``): the demonstrator reaches for, lifts and puts down the object while its hand copies the robot's hand
shape (the caregiver imitating the robot, :meth:`sim.body_sim.BodySim.demonstrate` with ``mirror``), so that the
robot's recogniser can learn its hand map from the other's hand. Each lasts the script's duration plus ``gap_s`` of
rest; the teacher counts simulated time from the body's proprioception (a lockstep participant: the same seed gives
the same lessons).
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np
from pydantic import Field

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.lockstep import TickFrame, port
from runtime.registry import register
from runtime.state import ActorState
from schemas.base import Frozen
from schemas.body import JOINTS_KEY, JointState
from schemas.grasp import GraspType
from schemas.metrics import METRIC_KEY, Metric, metric_key
from schemas.recognition import (
    CUE_KEY,
    DEMONSTRATE_KEY,
    RECOGNISED_KEY,
    CueEvent,
    DemonstrationCue,
    DemonstrationRequest,
    DemoPhase,
    GraspRecognised,
)
from sim.demonstrator.grasp_demos import ALLOWED, AZIMUTHS, TIMING, GraspDemoSpec


class Lesson(Frozen):
    """One scheduled demonstration."""

    sequence: int
    spec: GraspDemoSpec
    phase: DemoPhase
    view: int


class TeacherConfig(ActorConfig):
    objects: list[str] = Field(default_factory=lambda: list(ALLOWED), description="the scene objects demonstrated")
    train_views: list[int] = Field(default_factory=lambda: [2], description="indices into AZIMUTHS (2: 162 deg)")
    test_views: list[int] = Field(default_factory=lambda: [1, 2, 3, 4], description="126, 162, 198, 234 deg")
    train_per_view: int = Field(4, ge=0, description="training demonstrations per (object, grasp) pair and view")
    test_per_view: int = Field(2, ge=0, description="test demonstrations per (object, grasp) pair and view")
    per_object: dict[str, int] = Field(default_factory=dict, description="training demonstrations per pair and "
                                       "view for these objects instead of train_per_view (table-3.2: more of the box)")
    mirror_views: list[int] = Field(default_factory=lambda: list(range(len(AZIMUTHS))),
                                    description="the mirror game's places (indices into AZIMUTHS): all six")
    mirror_per_view: int = Field(0, ge=0, description="mirror-game demonstrations per (object, grasp) pair and view, "
                                                      "before the labelled ones (0: none)")
    all_labelled: bool = Field(False, description="every demonstration is a labelled one (a data set for the "
                                                  "table-3.2 experiment, which splits it by view itself)")
    seed: int = Field(0, ge=0)
    gap_s: float = Field(0.5, ge=0, description="rest between two demonstrations [s]")
    start_s: float = Field(0.5, ge=0, description="the first demonstration this long after the teacher starts")


class Step(IntEnum):
    WAIT = 0  #: for the next lesson's start time
    SHOWING = 1  #: a demonstration is playing
    DONE = 2


class TeacherState(ActorState):
    step: Step = Step.WAIT
    lesson: int = 0
    t_next: float | None = None
    """Simulated time [s] of the next event (start or end of a lesson); None: not yet known (no tick seen)."""
    tested: int = 0
    correct: int = 0
    scored: list[int] = []


def schedule(c: TeacherConfig) -> list[Lesson]:
    """The lessons in order (see the module docstring); sequence numbers from 0."""
    rng = np.random.default_rng(c.seed)
    pairs = [(o, g) for o in c.objects for g in ALLOWED[o]]
    phases = [(DemoPhase.TRAIN, c.train_views, c.train_per_view), (DemoPhase.TEST, c.test_views, c.test_per_view)]
    if c.mirror_per_view:  # drawn after the others: adding the mirror game leaves their seeds as they were
        phases.append((DemoPhase.MIRROR, c.mirror_views, c.mirror_per_view))
    drawn: dict[DemoPhase, list[Lesson]] = {}
    for phase, views, per in phases:
        todo = [(o, g, v) for o, g in pairs for v in views
                for _ in range(c.per_object.get(o, per) if phase == DemoPhase.TRAIN else per)]
        drawn[phase] = []
        for k in rng.permutation(len(todo)):
            o, g, v = todo[int(k)]
            spec = GraspDemoSpec(object=o, grasp=g, azimuth_deg=AZIMUTHS[v],
                                 place_seed=int(rng.integers(0, 2**31)), variation_seed=int(rng.integers(0, 2**31)))
            label = DemoPhase.TRAIN if c.all_labelled and phase != DemoPhase.MIRROR else phase
            drawn[phase].append(Lesson(sequence=0, spec=spec, phase=label, view=v))
    ordered = drawn.get(DemoPhase.MIRROR, []) + drawn[DemoPhase.TRAIN] + drawn[DemoPhase.TEST]
    return [lesson.model_copy(update={"sequence": i}) for i, lesson in enumerate(ordered)]


class TeacherFrame(TickFrame):
    joints: JointState | None = port(JOINTS_KEY)


@register
class Teacher(Actor):
    name = "teacher"
    inputs = {RECOGNISED_KEY: "on_recognised"}
    Frame = TeacherFrame
    State = TeacherState
    state: TeacherState
    outputs = (DEMONSTRATE_KEY, CUE_KEY, METRIC_KEY)
    Config = TeacherConfig

    def __init__(self, config: TeacherConfig | None = None) -> None:
        super().__init__(config)
        self.config: TeacherConfig
        for v in self.config.train_views + self.config.test_views + self.config.mirror_views:
            if not 0 <= v < len(AZIMUTHS):
                raise ValueError(f"teacher: view {v} is not one of the {len(AZIMUTHS)} places (0..{len(AZIMUTHS) - 1})")
        unknown = sorted(set(self.config.objects) - set(ALLOWED))
        if unknown:
            raise ValueError(f"teacher: no demonstration of {', '.join(unknown)} (known: {', '.join(ALLOWED)})")
        self.lessons = schedule(self.config)

    def _cue(self, lesson: Lesson, event: CueEvent) -> DemonstrationCue:
        label: GraspType | None = lesson.spec.grasp if lesson.phase == DemoPhase.TRAIN else None
        return DemonstrationCue(sequence=lesson.sequence, event=event, phase=lesson.phase, view=lesson.view,
                                grasp=label, last=lesson.sequence == len(self.lessons) - 1)

    def on_clock(self, tick: int, frame: TickFrame) -> Outputs:
        assert isinstance(frame, TeacherFrame)
        st, c = self.state, self.config
        if st.step == Step.DONE or frame.joints is None or frame.joints.header is None:
            return None
        now = frame.joints.header.sim_time
        if st.t_next is None:
            st.t_next = now + c.start_s
        if now < st.t_next:
            return None
        if st.lesson >= len(self.lessons):
            st.step = Step.DONE
            return [(metric_key(self.name, "done"), Metric(name="done", value=1))]
        lesson = self.lessons[st.lesson]
        if st.step == Step.WAIT:
            s = lesson.spec
            st.step, st.t_next = Step.SHOWING, now + TIMING.duration
            return [(DEMONSTRATE_KEY, DemonstrationRequest(
                        sequence=lesson.sequence, object=s.object, grasp=s.grasp, azimuth_deg=s.azimuth_deg,
                        place_seed=s.place_seed, variation_seed=s.variation_seed,
                        mirror=lesson.phase == DemoPhase.MIRROR)),
                    (CUE_KEY, self._cue(lesson, CueEvent.START))]
        st.step, st.t_next, st.lesson = Step.WAIT, now + c.gap_s, st.lesson + 1
        out: list = [(CUE_KEY, self._cue(lesson, CueEvent.END)),
                     (metric_key(self.name, "lessons"), Metric(name="lessons", value=st.lesson))]
        return out

    def on_recognised(self, msg: GraspRecognised) -> Outputs:
        """Score a test demonstration's recognition against the grasp the teacher asked for (once per sequence)."""
        st = self.state
        if not 0 <= msg.sequence < len(self.lessons) or msg.sequence in st.scored:
            return None
        lesson = self.lessons[msg.sequence]
        if lesson.phase != DemoPhase.TEST:
            return None
        st.scored.append(msg.sequence)
        st.tested += 1
        st.correct += int(msg.grasp == lesson.spec.grasp)
        rate = st.correct / st.tested
        return [(metric_key(self.name, "tested"), Metric(name="tested", value=st.tested)),
                (metric_key(self.name, "recognition_rate"), Metric(name="recognition_rate", value=rate))]
