"""The actor host over the in-memory transport: synchronous, no sleeps."""

from __future__ import annotations

import pytest

import schemas.all  # noqa: F401
from actors.demo import Counter, DoubleWorker, SquareWorker, WorkerConfig
from runtime.host import ActorHost
from runtime.memory import MemoryBus
from schemas.base import Header
from schemas.demo import COUNT_KEY, PROCESSED_KEY, Count, Processed
from schemas.runtime import Handover, Rejected
from schemas.wire import decode, encode


def published(bus: MemoryBus, key: str):
    return [decode(k, p) for k, p in bus.published if k == key]


def count(value: int, seq: int | None = None) -> bytes:
    return encode(Count(value=value).stamped(Header(seq=seq or value, source="counter", sim_time=0.1 * value)))


@pytest.fixture
def bus() -> MemoryBus:
    return MemoryBus()


def test_handler_outputs_are_stamped_and_published(bus):
    host = ActorHost(DoubleWorker(), bus.transport())
    host.start()
    for v in (1, 2, 3):
        bus.transport().publish(COUNT_KEY, count(v))
    assert host.drain() == 3
    out = published(bus, PROCESSED_KEY)
    assert [m.value for m in out] == [2.0, 4.0, 6.0]
    assert [m.header.seq for m in out] == [1, 2, 3]
    assert {m.header.source for m in out} == {"worker"}
    assert out[-1].header.sim_time == pytest.approx(0.3)
    assert host.counters["messages_in"] == 3 and host.counters["messages_out"] == 6


def test_malformed_payload_is_rejected_and_actor_keeps_running(bus, caplog):
    host = ActorHost(DoubleWorker(), bus.transport())
    host.start()
    t = bus.transport()
    t.publish(COUNT_KEY, b"garbage")
    t.publish(COUNT_KEY, encode(Processed(input_seq=1, input_source="x", value=1, impl="x").stamped(
        Header(seq=1, source="evil"))))
    t.publish(COUNT_KEY, count(5))
    host.drain()
    assert host.counters["rejected"] == 2
    rejected = published(bus, "rt/rejected/worker")
    assert [type(r) for r in rejected] == [Rejected, Rejected]
    assert rejected[1].offending_source == "evil" and "wrong schema" in rejected[1].reason
    warnings = [r for r in caplog.records if r.levelname == "WARNING" and "rejected" in r.getMessage()]
    assert len(warnings) == 2 and "key=demo/count" in warnings[0].getMessage()
    assert [m.value for m in published(bus, PROCESSED_KEY)] == [10.0]


def test_handler_error_is_counted_and_on_failure_called(bus):
    calls = []

    class Failing(DoubleWorker):
        def on_failure(self, error, key, msg):
            calls.append((type(error), key, msg.value))

    host = ActorHost(Failing(WorkerConfig(fail_on=2)), bus.transport())
    host.start()
    for v in (1, 2, 3):
        bus.transport().publish(COUNT_KEY, count(v))
    host.drain()
    assert calls == [(ValueError, COUNT_KEY, 2)]
    assert host.counters["handler_errors"] == 1
    assert [m.value for m in published(bus, PROCESSED_KEY)] == [2.0, 6.0]


def test_checkpoint_restores_learned_state(bus, tmp_path):
    path = tmp_path / "worker.json"
    host = ActorHost(DoubleWorker(), bus.transport(), checkpoint_path=path)
    host.start()
    for v in (1, 2, 3):
        bus.transport().publish(COUNT_KEY, count(v))
    host.drain()
    # No clean stop: the checkpoint written after each message is what survives a crash.
    bus2 = MemoryBus()
    again = ActorHost(DoubleWorker(), bus2.transport(), checkpoint_path=path)
    again.start()
    assert again.actor.handled == 3
    bus2.transport().publish(COUNT_KEY, count(4))
    again.drain()
    assert published(bus2, PROCESSED_KEY)[0].header.seq == 4  # output numbering continues


def test_swap_handover_has_no_gap_and_no_duplicate(bus):
    old = ActorHost(DoubleWorker(), bus.transport(), instance="a")
    old.start()
    new = ActorHost(SquareWorker(), bus.transport(), instance="b", standby=True)
    new.start()
    t = bus.transport()
    for v in range(1, 6):
        t.publish(COUNT_KEY, count(v))
    old.drain()  # old handles 1..5; new only buffers them
    for v in range(6, 8):
        t.publish(COUNT_KEY, count(v))
    cut = decode("rt/control/worker/a/handover", t.query("rt/control/worker/a/handover")[0][1])
    assert isinstance(cut, Handover) and cut.last_in[COUNT_KEY]["counter"] == 7 - 2
    old.drain()
    assert old.stopped.is_set()
    reply = decode("rt/control/worker/b/activate", t.query("rt/control/worker/b/activate", encode(cut))[0][1])
    assert reply.ok, reply.detail
    for v in range(8, 10):
        t.publish(COUNT_KEY, count(v))
    new.drain()
    out = published(bus, PROCESSED_KEY)
    assert [m.input_seq for m in out] == list(range(1, 10))
    assert [m.header.seq for m in out] == list(range(1, 10))
    assert [m.impl for m in out] == ["double"] * 5 + ["square"] * 4
    assert new.actor.handled == 9


def test_counter_ticks_are_sources(bus):
    host = ActorHost(Counter(), bus.transport())
    host.start()
    host._tick()
    host._tick()
    assert [m.value for m in published(bus, COUNT_KEY)] == [1, 2]


def tick(k: int, participants: list[str], replay: bool = False) -> bytes:
    from schemas.runtime import Tick

    return encode(Tick(tick=k, participants=participants, replay=replay).stamped(
        Header(seq=k + 1, source="body", sim_time=k / 30, tick=k)))


def test_participant_acknowledges_each_tick_after_its_inputs(bus):
    from schemas.runtime import TICK_KEY, TickAck

    calls = []

    class Clocked(DoubleWorker):
        def on_clock(self, k, frame):
            calls.append((k, self.handled))

    host = ActorHost(Clocked(), bus.transport())
    host.start()
    t = bus.transport()
    t.publish(COUNT_KEY, count(1))
    t.publish(TICK_KEY, tick(0, ["worker"]))
    t.publish(COUNT_KEY, count(2))
    t.publish(TICK_KEY, tick(1, ["eyes"]))  # not a participant of this tick: no answer
    t.publish(TICK_KEY, tick(2, ["worker"]))
    host.drain()
    assert calls == [(0, 1), (2, 2)]
    acks = published(bus, "clock/ack/worker")
    assert [type(a) for a in acks] == [TickAck, TickAck] and [a.tick for a in acks] == [0, 2]
    # The ack of tick 0 comes after the output for input 1 and before that for input 2.
    order = [k for k, _ in bus.published if k in ("clock/ack/worker", PROCESSED_KEY)]
    assert order == [PROCESSED_KEY, "clock/ack/worker", PROCESSED_KEY, "clock/ack/worker"]


def test_the_clock_source_does_not_answer_ticks(bus):
    from schemas.runtime import TICK_KEY

    class Clock(DoubleWorker):
        is_clock = True

    host = ActorHost(Clock(), bus.transport())
    host.start()
    bus.transport().publish(TICK_KEY, tick(0, ["worker"]))
    host.drain()
    assert published(bus, "clock/ack/worker") == []


def test_a_repeated_tick_is_answered_once(bus):
    from schemas.runtime import TICK_KEY

    host = ActorHost(DoubleWorker(), bus.transport())
    host.start()
    for _ in range(2):
        bus.transport().publish(TICK_KEY, tick(0, ["worker"]))
    host.drain()
    assert [a.tick for a in published(bus, "clock/ack/worker")] == [0]
