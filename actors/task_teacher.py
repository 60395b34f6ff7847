"""The task teacher: the caregiver who shows the robot block-moving tasks (thesis section 4.3.3, program-level
imitation; issue 12 section 4).

Like the :mod:`actors.gesture_teacher` it is part of the robot's world: it asks for task after task
(``world/task``, applied by the body: :meth:`sim.body_sim.BodySim.demonstrate_task`: the blocks put at the
placement of the task's seed, and the demonstrator moving them in a random chain of moves onto the target places
and free spots, :func:`sim.demonstrator.task_demos.random_task`), and tells the robot when each starts and ends
(``teacher/task``), the last one's flagged ``last``. ``metrics/task_teacher/done`` is 1 once all are shown.
With ``gestures`` it also shows gestures (``world/gesture``) among the tasks, cued the same way: the mixed set of
issue 12 section 5, where the robot must find out what to imitate (the cue's ``shown`` is for the evaluation).

The schedule (:func:`schedule`): ``tasks`` tasks, task ``i`` with seed ``seed + i`` and ``n_moves`` drawn in
``moves_range`` by the teacher's own generator (its plan: the body draws the moves themselves from the seed), each
the script's length (:meth:`sim.demonstrator.task_demos.TaskTiming.duration`; its first second is the demonstrator
at rest, while the blocks placed anew settle) plus ``gap_s``. Simulated time from the body's proprioception (a
lockstep participant).

With ``replay`` the robot takes its turn after each task (step 5 of section 4.2's algorithm): the caregiver puts
the blocks back where the task started (``world/place`` with the task's seed: the same placement), cues
``replay``, and waits for the robot's report (``imitator/replayed``) or ``replay_timeout_s``, then cues
``replayed`` (the evaluator scores the blocks' places then) and goes on after the gap.
"""

from __future__ import annotations

import logging
from enum import IntEnum

import numpy as np
from pydantic import Field, model_validator

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.lockstep import TickFrame, port
from runtime.registry import register
from runtime.state import ActorState
from schemas.base import Frozen, Message
from schemas.body import JOINTS_KEY, JointState
from schemas.imitation import GESTURE_KEY, GestureRequest
from schemas.metrics import METRIC_KEY, Metric, metric_key
from schemas.program import TASK_CUE_KEY, TASK_KEY, TASK_REPLAYED_KEY, TaskCue, TaskCueEvent, TaskReplayed, TaskRequest
from schemas.world import PLACE_KEY, PlaceObjects
from sim.demonstrator.script import demo_names, load_demo
from sim.demonstrator.task_demos import TIMING

log = logging.getLogger(__name__)


class Lesson(Frozen):
    """One scheduled demonstration: a task (``seed``, ``n_moves``) or, with ``gesture``, that gesture script, at
    ``azimuth_deg``, ``duration`` [s] (the script's length)."""

    sequence: int
    seed: int
    n_moves: int
    azimuth_deg: float
    duration: float
    gesture: str | None = None


class TaskTeacherConfig(ActorConfig):
    tasks: int = Field(20, ge=1, description="tasks shown (issue 12: at least 20)")
    seed: int = Field(100, ge=0, lt=2**31, description="task i's seed: seed + i (placement and moves)")
    moves_range: tuple[int, int] = Field((2, 4), description="moves per task, inclusive")
    azimuth_deg: float = Field(180.0, allow_inf_nan=False, description="the demonstrator's place (180: across)")
    distance: float | None = Field(None, gt=0, allow_inf_nan=False, description="from the table centre [m]")
    gap_s: float = Field(1.0, ge=0, description="after each task's script [s]")
    gestures: list[str] = Field(default_factory=list, description="gesture scripts (sim/demos) shown too, each at "
                                                                  "each of gesture_azimuths_deg, mixed among the "
                                                                  "tasks (issue 12 section 5: a mixed set)")
    gesture_azimuths_deg: list[float] = Field(default_factory=lambda: [180.0])
    replay: bool = Field(False, description="after each task the blocks go back to its start and the robot replays it")
    replay_timeout_s: float = Field(900.0, gt=0, description="the longest the caregiver waits for a replay [sim s]")
    settle_s: float = Field(1.0, ge=0, description="after putting the blocks back, before the replay cue [s]")

    @model_validator(mode="after")
    def _range(self) -> TaskTeacherConfig:
        lo, hi = self.moves_range
        if not 1 <= lo <= hi <= 8:
            raise ValueError(f"moves_range must be 1 <= lo <= hi <= 8, not {self.moves_range}")
        unknown = [g for g in self.gestures if g not in demo_names()]
        if unknown:
            raise ValueError(f"no gesture script {', '.join(unknown)} (scripts: {', '.join(demo_names())})")
        if self.seed + self.tasks > 2**31:
            raise ValueError(f"seed + tasks must stay below 2**31 (placement seeds), not {self.seed} + {self.tasks}")
        return self


class Step(IntEnum):
    PLACE = 0  #: the next task's blocks to be placed (its request sent)
    SHOWING = 1  #: the demonstrator is moving the blocks
    GAP = 2
    DONE = 3
    RESET = 4  #: the blocks put back where the task started, settling
    REPLAYING = 5  #: the robot's turn


class TaskTeacherState(ActorState):
    step: Step = Step.PLACE
    lesson: int = 0
    t_next: float | None = None
    replayed: list[int] = []
    """Tasks whose replay the robot has reported."""


def schedule(c: TaskTeacherConfig) -> list[Lesson]:
    """The demonstrations in order; sequence numbers from 1. Without gestures, the tasks; with them, the tasks
    and the gestures (each at each azimuth) in an order shuffled by the teacher's generator."""
    rng = np.random.default_rng(c.seed)
    lo, hi = c.moves_range
    out = []
    for i in range(c.tasks):
        n = int(rng.integers(lo, hi + 1))
        out.append(Lesson(sequence=0, seed=c.seed + i, n_moves=n, azimuth_deg=c.azimuth_deg,
                          duration=TIMING.duration(n)))
    for g in c.gestures:
        for az in c.gesture_azimuths_deg:
            out.append(Lesson(sequence=0, seed=c.seed, n_moves=0, azimuth_deg=az, duration=load_demo(g).length,
                              gesture=g))
    if c.gestures:
        out = [out[i] for i in rng.permutation(len(out))]
    return [lesson.model_copy(update={"sequence": i + 1}) for i, lesson in enumerate(out)]


class TaskTeacherFrame(TickFrame):
    joints: JointState | None = port(JOINTS_KEY)


@register
class TaskTeacher(Actor):
    name = "task_teacher"
    Frame = TaskTeacherFrame
    State = TaskTeacherState
    state: TaskTeacherState
    inputs = {TASK_REPLAYED_KEY: "on_replayed"}
    outputs = (TASK_KEY, GESTURE_KEY, TASK_CUE_KEY, METRIC_KEY, PLACE_KEY)
    Config = TaskTeacherConfig

    def __init__(self, config: TaskTeacherConfig | None = None) -> None:
        super().__init__(config)
        self.config: TaskTeacherConfig
        self.lessons = schedule(self.config)

    def on_replayed(self, msg: TaskReplayed) -> Outputs:
        self.state.replayed = [*self.state.replayed, msg.sequence]
        return None

    def on_clock(self, tick: int, frame: TickFrame) -> Outputs:
        assert isinstance(frame, TaskTeacherFrame)
        st, c = self.state, self.config
        if st.step == Step.DONE or frame.joints is None or frame.joints.header is None:
            return None
        now = frame.joints.header.sim_time
        lesson = self.lessons[min(st.lesson, len(self.lessons) - 1)]
        if st.step == Step.REPLAYING and lesson.sequence in st.replayed and st.t_next is not None:
            # the robot is done: the last block let go settles, then the replay is over (no need to wait out the
            # timeout)
            st.t_next = min(st.t_next, now + c.settle_s)
        if st.t_next is not None and now < st.t_next:
            return None
        if st.step == Step.RESET:
            st.step, st.t_next = Step.REPLAYING, now + c.replay_timeout_s
            return [(TASK_CUE_KEY, TaskCue(sequence=lesson.sequence, event=TaskCueEvent.REPLAY,
                                           last=lesson.sequence == self.lessons[-1].sequence))]
        if st.step == Step.REPLAYING:
            if lesson.sequence not in st.replayed:
                log.warning("task_teacher: task %d: no replay within %.0f s", lesson.sequence, c.replay_timeout_s)
            st.step, st.t_next = Step.GAP, now + c.gap_s
            return [(TASK_CUE_KEY, TaskCue(sequence=lesson.sequence, event=TaskCueEvent.REPLAYED,
                                           last=lesson.sequence == self.lessons[-1].sequence))]
        if st.lesson >= len(self.lessons):
            st.step = Step.DONE
            return [(metric_key(self.name, "done"), Metric(name="done", value=1))]
        lesson = self.lessons[st.lesson]
        last = lesson.sequence == self.lessons[-1].sequence
        if st.step == Step.PLACE:
            # the request places the blocks and starts the script at once (the script's first second is at rest)
            st.step, st.t_next = Step.SHOWING, now + lesson.duration
            shown = lesson.gesture or "task"
            if lesson.gesture is not None:
                request: tuple[str, Message] = (GESTURE_KEY, GestureRequest(
                    sequence=lesson.sequence, script=lesson.gesture, azimuth_deg=lesson.azimuth_deg,
                    distance=c.distance))
            else:
                request = (TASK_KEY, TaskRequest(sequence=lesson.sequence, seed=lesson.seed,
                                                 azimuth_deg=lesson.azimuth_deg, distance=c.distance,
                                                 n_moves=lesson.n_moves))
            return [request, (TASK_CUE_KEY, TaskCue(sequence=lesson.sequence, event=TaskCueEvent.START, last=last,
                                                    shown=shown))]
        if st.step == Step.SHOWING:
            end = [(TASK_CUE_KEY, TaskCue(sequence=lesson.sequence, event=TaskCueEvent.END, last=last,
                                          shown=lesson.gesture or "task")),
                   (metric_key(self.name, "tasks"), Metric(name="tasks", value=lesson.sequence))]
            if c.replay and lesson.gesture is None:
                st.step, st.t_next = Step.RESET, now + c.settle_s
                return [*end, (PLACE_KEY, PlaceObjects(seed=lesson.seed))]
            st.step, st.t_next = Step.GAP, now + c.gap_s
            return end
        st.step, st.lesson, st.t_next = Step.PLACE, st.lesson + 1, None
        return self.on_clock(tick, frame)  # the next task (or done) at the end of the gap, not a tick later
