"""The gesture teacher: the caregiver who shows the robot gestures to imitate (thesis section 4.3.2, action-level
imitation; issue 12).

Like the grasp :mod:`actors.teacher` it is part of the robot's world, not of the robot: it asks the demonstrator
across the table (``world/gesture``, applied by the body: :meth:`sim.body_sim.BodySim.gesture`) first to step out
of view, so that the robot sees the empty scene it learns its background from (section 4.3.1), then to perform
scripted gestures (``sim/demos/<name>.toml``) one after another from several places, and it tells the robot what
is going on (``teacher/gesture``): ``away``, then ``start`` and ``end`` of each gesture, the last gesture's
flagged ``last``.
``metrics/gesture_teacher/done`` is 1 once the schedule is over.

The schedule (:func:`schedule`): the away step (sequence 0, ``away_s`` long), then for each azimuth, each gesture
and each repeat one showing (sequences 1, 2, ...): the script's length, then ``gap_s`` of rest. A cue carries the
sequence of the request it goes with. The teacher counts simulated time from the body's proprioception (a lockstep
participant: the same config gives the same lessons, tick for tick).
"""

from __future__ import annotations

from enum import IntEnum

from pydantic import Field, model_validator

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.lockstep import TickFrame, port
from runtime.registry import register
from runtime.state import ActorState
from schemas.base import Frozen
from schemas.body import JOINTS_KEY, JointState
from schemas.imitation import GESTURE_CUE_KEY, GESTURE_KEY, GestureCue, GestureEvent, GestureRequest
from schemas.metrics import METRIC_KEY, Metric, metric_key
from sim.demonstrator.script import demo_names, load_demo


class Showing(Frozen):
    """One scheduled gesture: ``script`` at ``azimuth_deg``, ``duration`` [s] (the script's length)."""

    sequence: int
    script: str
    azimuth_deg: float
    duration: float


class GestureTeacherConfig(ActorConfig):
    gestures: list[str] = Field(default_factory=lambda: ["wave", "point", "arm_trajectory"], min_length=1,
                                description="sim/demos scripts shown, in this order at each azimuth")
    azimuths_deg: list[float] = Field(default_factory=lambda: [180.0, 150.0, 210.0], min_length=1,
                                      description="the demonstrator's places about the table centre [deg] "
                                                  "(180: facing the robot), the outer loop")
    distance: float | None = Field(None, gt=0, allow_inf_nan=False,
                                   description="from the table centre [m] (None: the scene's)")
    away_s: float = Field(4.0, gt=0, description="the empty scene shown first [s], for the robot's background model "
                                                 "(section 4.3.1: about 100 frames at 30 Hz, plus a margin)")
    gap_s: float = Field(1.5, ge=0, description="rest between two gestures [s]")
    repeats: int = Field(1, ge=1, description="showings of each gesture at each azimuth, one after the other")

    @model_validator(mode="after")
    def _gestures_are_shipped(self) -> GestureTeacherConfig:
        """Fail at `baltazar run` (config validation), not when the body refuses the first request."""
        unknown = [g for g in self.gestures if g not in demo_names()]
        if unknown:
            raise ValueError(f"no gesture script {', '.join(unknown)} (scripts: {', '.join(demo_names())})")
        return self


class Step(IntEnum):
    AWAY = 0  #: the demonstrator is (to be sent) out of view
    WAIT = 1  #: resting until the next gesture's start time
    SHOWING = 2  #: a gesture is playing
    DONE = 3


class GestureTeacherState(ActorState):
    step: Step = Step.AWAY
    showing: int = 0
    """Index into the schedule of the next (or current) gesture."""
    t_next: float | None = None
    """Simulated time [s] of the next event; None: the away step not yet started (no tick seen)."""


def schedule(c: GestureTeacherConfig) -> list[Showing]:
    """The gestures in order (see the module docstring); sequence numbers from 1 (0 is the away step)."""
    length = {g: load_demo(g).length for g in set(c.gestures)}
    out: list[Showing] = []
    for azimuth in c.azimuths_deg:
        for g in c.gestures:
            for _ in range(c.repeats):
                out.append(Showing(sequence=len(out) + 1, script=g, azimuth_deg=azimuth, duration=length[g]))
    return out


class GestureTeacherFrame(TickFrame):
    joints: JointState | None = port(JOINTS_KEY)


@register
class GestureTeacher(Actor):
    name = "gesture_teacher"
    Frame = GestureTeacherFrame
    State = GestureTeacherState
    state: GestureTeacherState
    outputs = (GESTURE_KEY, GESTURE_CUE_KEY, METRIC_KEY)
    Config = GestureTeacherConfig

    def __init__(self, config: GestureTeacherConfig | None = None) -> None:
        super().__init__(config)
        self.config: GestureTeacherConfig
        self.showings = schedule(self.config)

    def on_clock(self, tick: int, frame: TickFrame) -> Outputs:
        assert isinstance(frame, GestureTeacherFrame)
        st = self.state
        if st.step == Step.DONE or frame.joints is None or frame.joints.header is None:
            return None
        now = frame.joints.header.sim_time
        if st.step == Step.AWAY and st.t_next is None:
            return self._away(now)
        assert st.t_next is not None
        if now < st.t_next:
            return None
        if st.showing >= len(self.showings):
            st.step = Step.DONE
            return [(metric_key(self.name, "done"), Metric(name="done", value=1))]
        if st.step == Step.SHOWING:
            return self._end(now)
        return self._start(now)

    def _away(self, now: float) -> Outputs:
        """The empty scene first: the robot learns its background before anyone stands in it."""
        c, st = self.config, self.state
        st.t_next = now + c.away_s
        return [(GESTURE_KEY, GestureRequest(sequence=0, script=None)),
                (GESTURE_CUE_KEY, GestureCue(sequence=0, event=GestureEvent.AWAY))]

    def _start(self, now: float) -> Outputs:
        st, s = self.state, self.showings[self.state.showing]
        st.step, st.t_next = Step.SHOWING, now + s.duration
        return [(GESTURE_KEY, GestureRequest(sequence=s.sequence, script=s.script, azimuth_deg=s.azimuth_deg,
                                             distance=self.config.distance)),
                (GESTURE_CUE_KEY, self._cue(s, GestureEvent.START))]

    def _end(self, now: float) -> Outputs:
        st, s = self.state, self.showings[self.state.showing]
        st.step, st.t_next, st.showing = Step.WAIT, now + self.config.gap_s, st.showing + 1
        return [(GESTURE_CUE_KEY, self._cue(s, GestureEvent.END)),
                (metric_key(self.name, "gestures"), Metric(name="gestures", value=st.showing))]

    def _cue(self, s: Showing, event: GestureEvent) -> GestureCue:
        # the script and the place are for the evaluation: the imitator must find the demonstrator by itself;
        # ``last`` on the final gesture's start and end, as the grasp teacher's cues
        return GestureCue(sequence=s.sequence, event=event, gesture=s.script, azimuth_deg=s.azimuth_deg,
                          last=s.sequence == self.showings[-1].sequence)
