"""Declarative lockstep: frames joined on the tick, missing ports stated, the barrier, replays and restarts."""

from __future__ import annotations

import numpy as np
from pydantic import Field

import schemas.all  # noqa: F401
from runtime.actor import Actor
from runtime.host import ActorHost
from runtime.lockstep import Barrier, ClockSettings, FrameAssembler, TickFrame, port
from runtime.memory import MemoryBus
from runtime.state import ActorState
from schemas.base import Header, Message
from schemas.registry import KEYS
from schemas.runtime import TICK_KEY, Tick, TickAck, ack_key
from schemas.wire import decode, encode


class Reading(Message):
    per_tick = True
    value: float = Field(allow_inf_nan=False)


class Note(Message):
    text: str


A_KEY = KEYS.declare("test/lockstep/a", Reading)
B_KEY = KEYS.declare("test/lockstep/b", Reading)
MANY_KEY = KEYS.declare("test/lockstep/many/*", Note)
OUT_KEY = KEYS.declare("test/lockstep/out", Reading)
CUE_KEY = KEYS.declare("test/lockstep/cue", Note)


class Frame(TickFrame):
    a: Reading | None = port(A_KEY)
    b_prev: Reading | None = port(B_KEY, lag=1)
    notes: tuple[Note, ...] = port(MANY_KEY, many=True)


def msg(m: Message, tick: int | None, source: str = "src", seq: int = 1) -> Message:
    return m.stamped(Header(seq=seq, source=source, tick=tick))


# ------------------------------------------------------------------------------------------- frames


def test_a_frame_is_ready_when_every_port_of_its_tick_is_in():
    f = FrameAssembler(Frame)
    assert f.ready(0) is False  # port a of tick 0 missing; b_prev has no tick -1 and is not waited for
    f.offer(A_KEY, msg(Reading(value=1.0), 0))
    assert f.ready(0)
    f.offer(B_KEY, msg(Reading(value=10.0), 0))  # goes to frame 1 (lag 1)
    frame = f.take(0)
    assert frame.a.value == 1.0 and frame.b_prev is None and frame.missing == ()
    assert not f.ready(1) and f.missing(1) == ["a"]
    f.offer(A_KEY, msg(Reading(value=2.0), 1))
    frame = f.take(1)
    assert frame.a.value == 2.0 and frame.b_prev.value == 10.0


def test_missing_ports_are_stated_never_guessed():
    f = FrameAssembler(Frame)
    f.offer(A_KEY, msg(Reading(value=1.0), 3))
    frame = f.take(3)
    assert frame.missing == ("b_prev",) and frame.b_prev is None


def test_many_ports_are_in_source_order_and_late_messages_are_dropped():
    f = FrameAssembler(Frame)
    f.offer(MANY_KEY.replace("*", "z"), msg(Note(text="z"), 0, source="zed"))
    f.offer(MANY_KEY.replace("*", "a"), msg(Note(text="a"), 0, source="alf"))
    f.offer(A_KEY, msg(Reading(value=1.0), 0))
    frame = f.take(0)
    assert [n.text for n in frame.notes] == ["a", "z"]
    assert f.offer(A_KEY, msg(Reading(value=9.0), 0)) is False and f.late == 1


def test_only_a_few_ticks_are_held():
    f = FrameAssembler(Frame, max_ticks=3)
    for k in range(10):
        f.offer(B_KEY, msg(Reading(value=k), k))
    assert len(f.slots) == 3 and min(f.slots) == 8


# ------------------------------------------------------------------------------------------- the barrier


def test_the_barrier_waits_for_participants_then_times_out_and_marks_them_lagging():
    b = Barrier(ClockSettings(ack_timeout_s=2.0, start_timeout_s=5.0, stage_timeout_s=1.0))
    assert not b.may_start(0.0)
    b.set_participants(["eyes", "learner"])
    assert b.may_start(0.5)
    b.published(0, 0.0)
    b.ack("eyes", 0)
    assert b.missing() == ["learner"] and not b.may_advance(4.9)
    assert b.may_advance(5.0) and b.lagging == {"learner"} and b.timeouts == 1
    b.published(1, 5.0)
    assert b.missing() == [] and b.may_advance(5.0) is False or b.acks["eyes"] < 1
    b.ack("eyes", 1)
    assert b.may_advance(5.1)  # the lagging learner is not waited for
    b.published(2, 5.2)
    b.ack("learner", 2)  # caught up: waited for again
    assert "learner" not in b.lagging


def test_without_a_stage_the_clock_starts_alone_after_the_stage_timeout():
    b = Barrier(ClockSettings(stage_timeout_s=1.0))
    assert not b.may_start(0.0) and b.may_start(1.0) and b.participants == []


# ------------------------------------------------------------------------------------------- the host


class SumState(ActorState):
    total: float = 0.0
    ticks: list[int] = []


class Summer(Actor):
    name = "summer"
    Frame = Frame
    State = SumState
    outputs = (OUT_KEY,)
    frame_timeout_s = 1.0

    def on_clock(self, tick, frame):
        prev = frame.b_prev.value if frame.b_prev is not None else 0.0
        self.state.total += (frame.a.value if frame.a is not None else 0.0) + prev
        self.state.ticks.append(tick)
        return [(OUT_KEY, Reading(value=self.state.total))]


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def send(bus: MemoryBus, key: str, m: Message, tick: int, source: str = "body", seq: int | None = None) -> None:
    bus.transport().publish(key, encode(m.stamped(Header(seq=seq or tick + 1, source=source, tick=tick))))


def tick(bus: MemoryBus, k: int, participants=("summer",), replay: bool = False) -> None:
    send(bus, TICK_KEY, Tick(tick=k, participants=list(participants), replay=replay), k, seq=k + 100 * replay + 1)


def outs(bus: MemoryBus, key: str = OUT_KEY) -> list[Message]:
    return [decode(k, p) for k, p in bus.published if k == key]


def test_the_host_joins_tick_frames_and_acknowledges_after_the_outputs():
    bus = MemoryBus()
    host = ActorHost(Summer(), bus.transport(), clock=Clock())
    host.start()
    tick(bus, 0)
    host.drain()
    assert outs(bus) == []  # the tick is in, its frame is not: wait
    send(bus, A_KEY, Reading(value=1.0), 0)
    send(bus, B_KEY, Reading(value=5.0), 0, source="peer")
    host.drain()
    send(bus, A_KEY, Reading(value=2.0), 1)
    tick(bus, 1)
    host.drain()
    assert [m.value for m in outs(bus)] == [1.0, 8.0]  # tick 1 = 1 + (2 + 5 from b of tick 0)
    assert [m.header.tick for m in outs(bus)] == [0, 1]
    order = [k for k, _ in bus.published if k in (OUT_KEY, ack_key("summer"))]
    assert order == [OUT_KEY, ack_key("summer")] * 2
    assert [decode(k, p).tick for k, p in bus.published if k == ack_key("summer")] == [0, 1]


class Listener(Summer):
    """The summer with an event input: it notes the order of its ticks and its cues."""

    inputs = {CUE_KEY: "on_cue"}

    def __init__(self) -> None:
        super().__init__()
        self.calls: list[str] = []

    def on_clock(self, tick, frame):
        self.calls.append(f"tick {tick}")
        return super().on_clock(tick, frame)

    def on_cue(self, m: Note) -> None:
        self.calls.append(m.text)


def test_the_events_of_tick_t_are_handled_just_before_the_actors_tick_t_plus_1_in_an_order_not_of_arrival():
    """Lockstep determinism: cues other actors published in their tick 0 may arrive before this actor's tick 0
    or after it, in either order; they are held, and handled just before ``on_clock(1)``, by source (the caregiver
    before the teacher) and in their sender's order. A cue of an older tick, or with no tick, is handled at once."""
    bus = MemoryBus()
    host = ActorHost(Listener(), bus.transport(), clock=Clock())
    host.start()
    tick(bus, 0)
    send(bus, CUE_KEY, Note(text="teacher's, early"), 0, source="teacher", seq=1)
    host.drain()
    assert host.actor.calls == []  # its frame is not complete: the cue waits
    send(bus, A_KEY, Reading(value=1.0), 0)
    send(bus, B_KEY, Reading(value=0.0), 0, source="peer")
    host.drain()
    assert host.actor.calls == ["tick 0"]
    send(bus, CUE_KEY, Note(text="teacher's, late"), 0, source="teacher", seq=2)
    send(bus, CUE_KEY, Note(text="caregiver's"), 0, source="caregiver")
    bus.transport().publish(CUE_KEY, encode(Note(text="untimed").stamped(Header(seq=9, source="supervisor"))))
    host.drain()
    assert host.actor.calls == ["tick 0", "untimed"]
    assert len(host._deferred) == 3
    send(bus, A_KEY, Reading(value=1.0), 1)
    send(bus, B_KEY, Reading(value=0.0), 1, source="peer")
    tick(bus, 1)
    host.drain()
    assert host.actor.calls == ["tick 0", "untimed", "caregiver's", "teacher's, early", "teacher's, late", "tick 1"]
    send(bus, CUE_KEY, Note(text="stale"), 0, source="observer")
    host.drain()
    assert host.actor.calls[-1] == "stale" and not host._deferred


ECHO_KEY = KEYS.declare("test/lockstep/echo", Note)


class Relay(Listener):
    """Answers each cue with an echo: an event sent by an event handler, the next link of a chain."""

    outputs = (OUT_KEY, ECHO_KEY)

    def on_cue(self, m: Note):
        super().on_cue(m)
        return [(ECHO_KEY, Note(text=f"echo of {m.text}"))]


class EchoListener(Listener):
    inputs = {ECHO_KEY: "on_cue"}


def feed_tick(bus: MemoryBus, k: int, participants=("summer",)) -> None:
    send(bus, A_KEY, Reading(value=1.0), k)
    send(bus, B_KEY, Reading(value=0.0), k, source="peer")
    tick(bus, k, participants)


def test_what_an_event_handler_sends_is_stamped_with_the_next_tick_and_handled_before_the_receivers_tick_after():
    """Lockstep determinism along a chain of events: the relay handles a cue of tick 0 just before its
    ``on_clock(1)``; its echo is stamped tick 1, so the listener handles it just before its own ``on_clock(2)``,
    whether the echo reaches it before its tick 1 or after. Unstamped, it was handled at once: in a different
    place among the listener's ticks in each case."""
    relay_bus = MemoryBus()
    relay = ActorHost(Relay(), relay_bus.transport(), clock=Clock())
    relay.start()
    feed_tick(relay_bus, 0)
    send(relay_bus, CUE_KEY, Note(text="cue"), 0, source="teacher")
    relay.drain()
    assert relay.actor.calls == ["tick 0"]
    feed_tick(relay_bus, 1)
    relay.drain()
    assert relay.actor.calls == ["tick 0", "cue", "tick 1"]
    (echo_key, echo), = [(k, p) for k, p in relay_bus.published if k == ECHO_KEY]
    assert decode(echo_key, echo).header.tick == 1

    calls = []
    for echo_first in (True, False):
        bus = MemoryBus()
        host = ActorHost(EchoListener(), bus.transport(), clock=Clock())
        host.start()
        feed_tick(bus, 0)
        host.drain()
        if echo_first:
            bus.transport().publish(ECHO_KEY, echo)
            feed_tick(bus, 1)
        else:
            feed_tick(bus, 1)
            host.drain()
            bus.transport().publish(ECHO_KEY, echo)
        host.drain()
        feed_tick(bus, 2)
        host.drain()
        calls.append(host.actor.calls)
    assert calls[0] == calls[1] == ["tick 0", "tick 1", "echo of cue", "tick 2"]


def test_two_events_of_one_tick_on_one_key_are_both_handled_and_a_replayed_copy_once():
    """The duplicate rule for events compares (tick, seq): a sender may send twice on a key in one tick (its
    ``on_clock`` and an event handler); a copy with the same tick and sequence number is a replay."""
    bus = MemoryBus()
    host = ActorHost(Listener(), bus.transport(), clock=Clock())
    host.start()
    feed_tick(bus, 0)
    host.drain()
    send(bus, CUE_KEY, Note(text="first"), 0, source="teacher", seq=1)
    send(bus, CUE_KEY, Note(text="second"), 0, source="teacher", seq=2)
    send(bus, CUE_KEY, Note(text="first"), 0, source="teacher", seq=1)  # replayed
    feed_tick(bus, 1)
    host.drain()
    assert host.actor.calls == ["tick 0", "first", "second", "tick 1"] and host.duplicates == 1


def test_a_participant_runs_without_the_missing_port_after_its_timeout(caplog):
    bus, clock = MemoryBus(), Clock()
    host = ActorHost(Summer(), bus.transport(), clock=clock)
    host.start()
    send(bus, A_KEY, Reading(value=1.0), 0)
    tick(bus, 0)
    host.drain()
    send(bus, B_KEY, Reading(value=1.0), 0, source="peer")
    tick(bus, 1)
    host.drain()
    assert len(outs(bus)) == 1  # tick 1 waits for a
    clock.t = 1.5
    host.drain()
    assert len(outs(bus)) == 2 and host.actor.state.ticks == [0, 1]
    assert any("did not arrive" in r.getMessage() and "a" in r.getMessage() for r in caplog.records)


def test_duplicates_of_a_tick_are_dropped_and_a_replay_republishes_and_reacks():
    bus = MemoryBus()
    host = ActorHost(Summer(), bus.transport(), clock=Clock())
    host.start()
    for k in range(2):
        send(bus, A_KEY, Reading(value=1.0), k)
        send(bus, A_KEY, Reading(value=99.0), k)  # same source, same key, same tick: a duplicate
        send(bus, B_KEY, Reading(value=0.0), k, source="peer")
        tick(bus, k)
    host.drain()
    assert [m.value for m in outs(bus)] == [1.0, 2.0] and host.duplicates == 2
    n = len(bus.published)
    tick(bus, 1, replay=True)
    host.drain()
    again = bus.published[n:]
    keys = [k for k, _ in again]
    assert keys.count(OUT_KEY) == 2 and keys[-1] == ack_key("summer")  # ticks 0 and 1 again, then the ack
    assert [p for k, p in again if k == OUT_KEY] == [p for k, p in bus.published[:n] if k == OUT_KEY]
    assert host.actor.state.ticks == [0, 1]  # not run again


def test_a_restarted_actor_reruns_the_interrupted_tick_exactly(tmp_path):
    path = tmp_path / "summer.npz"

    def feed(bus, ks):
        for k in ks:
            send(bus, A_KEY, Reading(value=float(k + 1)), k)
            send(bus, B_KEY, Reading(value=10.0 * k), k, source="peer")
            tick(bus, k)

    calm_bus = MemoryBus()
    calm = ActorHost(Summer(), calm_bus.transport(), clock=Clock())
    calm.start()
    feed(calm_bus, range(4))
    calm.drain()

    bus = MemoryBus()
    first = ActorHost(Summer(), bus.transport(), clock=Clock(), checkpoint_path=path)
    first.start()
    feed(bus, range(2))
    first.drain()
    # killed in tick 2: its inputs arrived, the tick did not run (no clean stop, nothing saved after tick 1)
    send(bus, A_KEY, Reading(value=3.0), 2)
    first.transport.close()
    bus2 = MemoryBus()
    second = ActorHost(Summer(), bus2.transport(), clock=Clock(), checkpoint_path=path)
    second.start()
    assert second.last_tick == 1 and second.actor.state.ticks == [0, 1]
    # the clock replays tick 2; the peers publish their outputs of ticks 1 and 2 again
    send(bus2, B_KEY, Reading(value=10.0), 1, source="peer")
    send(bus2, A_KEY, Reading(value=3.0), 2)
    send(bus2, B_KEY, Reading(value=20.0), 2, source="peer")
    tick(bus2, 2, replay=True)
    feed(bus2, [3])
    second.drain()
    assert second.actor.state.ticks == [0, 1, 2, 3]
    assert second.actor.state.total == calm.actor.state.total
    assert [m.value for m in outs(bus2)][-2:] == [m.value for m in outs(calm_bus)][-2:]
    assert [m.header.seq for m in outs(bus2)][-1] == 4  # output numbering continues


class ClockActor(Actor):
    name = "clock"
    is_clock = True
    outputs = (A_KEY,)

    class Frame(TickFrame):
        notes: tuple[Note, ...] = port(MANY_KEY, many=True)

    def __init__(self) -> None:
        super().__init__()
        self.seen: list[tuple[int, list[str]]] = []

    def clock_settings(self) -> ClockSettings:
        return ClockSettings(ack_timeout_s=2.0, stage_timeout_s=1.0, start_timeout_s=2.0)

    def tick_time(self, tick: int) -> float:
        return tick / 10

    def on_clock(self, tick, frame):
        self.seen.append((tick, [n.text for n in frame.notes]))
        return [(A_KEY, Reading(value=float(tick)))]


def test_the_clock_steps_when_participants_ack_and_hands_each_step_the_previous_ticks_notes():
    from schemas.supervisor import CURRENT_KEY, StageInfo

    bus, clock = MemoryBus(), Clock()
    host = ActorHost(ClockActor(), bus.transport(), clock=clock)
    host.start()
    host.drain()
    assert host.last_tick == -1  # waits for the stage
    send(bus, CURRENT_KEY, StageInfo(stage="s", participants=["p"]), 0, source="supervisor")
    host.drain()
    assert host.last_tick == 0
    ticks = [decode(k, p) for k, p in bus.published if k == TICK_KEY]
    assert [(t.tick, t.participants, t.header.sim_time) for t in ticks] == [(0, ["p"], 0.0)]
    send(bus, MANY_KEY.replace("*", "p"), Note(text="for-0"), 0, source="p")
    host.drain()
    assert host.last_tick == 0  # no ack yet
    send(bus, ack_key("p"), TickAck(tick=0), 0, source="p")
    host.drain()
    assert host.last_tick == 1 and host.actor.seen == [(0, []), (1, ["for-0"])]
    out = [decode(k, p) for k, p in bus.published if k == A_KEY]
    assert [(m.value, m.header.tick) for m in out] == [(0.0, 0), (1.0, 1)]
    assert np.isclose(out[1].header.sim_time, 0.1)
    clock.t = 2.5  # p silent past the ack timeout: the clock goes on and stops waiting for it
    host.drain()
    assert host.last_tick == 2 and "p" in host.barrier.lagging


def test_the_clock_hears_a_participant_started_afresh_but_not_a_replay_of_what_it_stepped_with():
    from schemas.supervisor import CURRENT_KEY, StageInfo

    bus = MemoryBus()
    host = ActorHost(ClockActor(), bus.transport(), clock=Clock())
    host.start()
    send(bus, CURRENT_KEY, StageInfo(stage="s", participants=["p"]), 0, source="supervisor")
    note_key = MANY_KEY.replace("*", "p")
    for k in range(3):  # p's first life: seq 50-52
        host.drain()
        send(bus, note_key, Note(text=f"old-{k}"), k, source="p", seq=50 + k)
        send(bus, ack_key("p"), TickAck(tick=k), k, source="p")
    host.drain()
    assert host.last_tick == 3 and host.actor.seen[-1] == (3, ["old-2"])
    send(bus, note_key, Note(text="old-2"), 2, source="p", seq=52)  # a replayed copy: stepped with already
    send(bus, note_key, Note(text="new-3"), 3, source="p", seq=1)  # p afresh, numbering from 1 again
    send(bus, ack_key("p"), TickAck(tick=3), 3, source="p")
    host.drain()
    assert host.last_tick == 4 and host.actor.seen[-1] == (4, ["new-3"])
    assert host.duplicates == 1


# ------------------------------------------------------------------------------------------- stage gate


def _gated_clock():
    from schemas.supervisor import CURRENT_KEY, GateCondition, StageInfo

    bus, clock = MemoryBus(), Clock()
    host = ActorHost(ClockActor(), bus.transport(), clock=clock)
    host.start()
    gate = [GateCondition(metric="metrics/p/m", op=">=", threshold=1.0)]
    send(bus, CURRENT_KEY, StageInfo(stage="a", participants=["p"], advance=gate), 0, source="supervisor")
    host.drain()
    return bus, clock, host


def _announce_b(bus):
    from schemas.supervisor import CURRENT_KEY, StageInfo

    bus.transport().publish(CURRENT_KEY, encode(StageInfo(stage="b", participants=["p", "q"]).stamped(
        Header(seq=5, source="supervisor"))))


def _ticks(bus):
    return [(t.tick, t.participants, t.replay) for t in (decode(k, p) for k, p in bus.published if k == TICK_KEY)]


def test_a_stage_announced_early_is_entered_at_the_tick_the_gate_holds_on_the_metrics_up_to():
    """Lockstep determinism at a transition: the supervisor announces stage b as soon as it sees the metric,
    here before the clock has the acks of tick 1; the clock enters b at tick 2, the tick of the metric, once
    every participant acknowledged it, and publishes tick 2 again for b's participants (q starts there)."""
    from schemas.metrics import Metric

    bus, clock, host = _gated_clock()
    send(bus, ack_key("p"), TickAck(tick=0), 0, source="p")
    host.drain()
    assert host.last_tick == 1
    _announce_b(bus)
    send(bus, "metrics/p/m", Metric(name="m", value=1.0), 2, source="p")  # measured in p's tick 2
    send(bus, ack_key("p"), TickAck(tick=1), 1, source="p")
    host.drain()
    assert host.last_tick == 2 and _ticks(bus)[-1] == (2, ["p"], False)  # the gate does not hold on tick 1
    send(bus, ack_key("p"), TickAck(tick=2), 2, source="p")
    host.drain()
    assert host.last_tick == 2 and _ticks(bus)[-1] == (2, ["p", "q"], True)  # b from tick 2: q gets it
    clock.t = 1.0
    host.drain()
    assert host.last_tick == 2  # waits for q
    send(bus, ack_key("q"), TickAck(tick=2), 2, source="q")
    host.drain()
    assert host.last_tick == 3 and _ticks(bus)[-1] == (3, ["p", "q"], False)


def test_the_clock_holds_at_the_tick_the_gate_passed_until_the_next_stage_is_announced():
    from schemas.metrics import Metric

    bus, clock, host = _gated_clock()
    send(bus, "metrics/p/m", Metric(name="m", value=1.0), 0, source="p")
    send(bus, ack_key("p"), TickAck(tick=0), 0, source="p")
    host.drain()
    clock.t = 5.0
    host.drain()
    assert host.last_tick == 0 and host.gate.passed == (0, 0.0)  # held: every ack is in, the gate passed
    _announce_b(bus)
    host.drain()
    assert _ticks(bus)[-1] == (0, ["p", "q"], True)
    send(bus, ack_key("q"), TickAck(tick=0), 0, source="q")
    host.drain()
    assert host.last_tick == 1 and host.gate.stage == "b" and host.gate.passed is None


def test_a_gate_that_passed_with_no_next_stage_holds_the_clock_only_until_its_timeout(caplog):
    from schemas.metrics import Metric

    bus, clock, host = _gated_clock()
    send(bus, "metrics/p/m", Metric(name="m", value=2.0), 0, source="p")
    send(bus, ack_key("p"), TickAck(tick=0), 0, source="p")
    host.drain()
    assert host.last_tick == 0
    clock.t = host.gate.timeout_s + 0.1
    host.drain()
    assert host.last_tick == 1 and any("no next stage came" in r.getMessage() for r in caplog.records)


def test_a_restarted_clock_judges_the_gate_on_the_metrics_it_had_seen(tmp_path):
    from schemas.metrics import Metric
    from schemas.supervisor import CURRENT_KEY, GateCondition, StageInfo

    class StatefulClock(ClockActor):
        State = SumState

    path = tmp_path / "clock.ckpt"
    bus = MemoryBus()
    host = ActorHost(StatefulClock(), bus.transport(), clock=Clock(), checkpoint_path=path)
    host.start()
    gate = [GateCondition(metric="metrics/p/m", op=">=", threshold=1.0)]
    send(bus, CURRENT_KEY, StageInfo(stage="a", participants=["p"], advance=gate), 0, source="supervisor")
    send(bus, "metrics/p/m", Metric(name="m", value=0.5), 0, source="p")
    send(bus, ack_key("p"), TickAck(tick=0), 0, source="p")
    host.drain()
    assert host.last_tick == 1 and host.gate.latest == {"metrics/p/m": 0.5}
    again = ActorHost(StatefulClock(), MemoryBus().transport(), clock=Clock(), checkpoint_path=path)
    again.start()
    assert again.last_tick == 1 and again.gate.latest == {"metrics/p/m": 0.5}
