"""The actor host: runs one actor over an injected transport.

It validates every payload against the key registry, dispatches to the actor's handlers one message at a
time (handlers never run concurrently), stamps and publishes outputs, counts, answers status and control
queries, checkpoints the actor's :class:`~runtime.state.ActorState`, and implements lockstep and the swap
hand-over.

**Lockstep** (:mod:`runtime.lockstep`). Per-tick inputs go into the actor's tick frame; when the clock's
``Tick(k)`` has arrived and frame k is complete (or ``frame_timeout_s`` passed), the host calls
``on_clock(k, frame)``, stamps its outputs with ``header.tick = k``, checkpoints, and acknowledges the tick
if the actor is a participant. The outputs of the last two ticks are kept (and checkpointed): on a replayed
tick (the clock restarted, or a participant came alive) the host publishes them again and re-acknowledges,
so the newcomer gets its frame and a restarted clock its commands. Events an actor's handlers send are stamped
with its next tick (:meth:`ActorHost._event_tick`), and a receiver holds the events of tick t and handles them,
in an order that does not depend on their arrival, just before its ``on_clock(t + 1)``
(:meth:`ActorHost._defers`). A tick-stamped event is a duplicate, and dropped, when one with the
same or a later (tick, seq) from the same source on the same key was already received. A restarted actor
resumes from the checkpoint of the last tick it answered and re-runs the interrupted one: same inputs, same
state, same outputs, same sequence numbers (what its ``on_start`` sends waits until after that tick).

For the clock actor (the body) the host runs the :class:`~runtime.lockstep.Barrier`: publish tick k, wait for
the participants' acknowledgements (their commands come before them), call ``on_clock(k + 1, frame of k)``.

**Swap.** A host started in *standby* subscribes at once but only buffers its inputs; ``handover`` on the old
host stops it at a message boundary and returns the cut (last sequence number handled per input key and
publisher, its output sequence numbers, last tick and state); ``activate`` on the new host loads that state,
drops buffered inputs at or before the cut and handles the rest: across the swap no input is lost or handled
twice.
"""

from __future__ import annotations

import inspect
import logging
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from runtime import checkpoint
from runtime.actor import Actor, Outputs
from runtime.inbox import Inbox
from runtime.lockstep import Barrier, ClockMode, FrameAssembler, GateStep, StageGate, TickFrame
from runtime.transport import Payload, Reply, Transport
from schemas.base import Header, Message, NDArray
from schemas.metrics import METRIC_KEY, Metric
from schemas.registry import KEYS, KeyRegistry, key_matches
from schemas.runtime import (
    ACK_KEY,
    FAILED_KEY,
    REJECTED_KEY,
    TICK_KEY,
    Ack,
    ActorStatus,
    Counters,
    HandlerFailed,
    Handover,
    Rejected,
    Tick,
    TickAck,
    ack_key,
    alive_key,
    control_key,
)
from schemas.supervisor import CURRENT_KEY, StageInfo
from schemas.wire import WireError, decode, encode

log = logging.getLogger("baltazar.host")

_STOP = object()
_KEEP_TICKS = 2
"""Ticks whose outputs are kept for replays: a lag-1 port needs the tick before the replayed one."""


def _deferred_entry(saved: list[Any]) -> tuple[int, str, str, bytes]:
    """A checkpoint's held event; one from before the source was kept sorts first among its tick's."""
    if len(saved) == 3:
        return int(saved[0]), "", str(saved[1]), bytes(saved[2])
    return int(saved[0]), str(saved[1]), str(saved[2]), bytes(saved[3])


def _seen_pair(saved: Any) -> tuple[int, int]:
    """A checkpoint's newest (tick, seq) of one key and source; a checkpoint from before seq was kept has the
    tick only, and then every message of that tick counts as seen."""
    if isinstance(saved, list | tuple):
        return int(saved[0]), int(saved[1])
    return int(saved), 2**62


class ActorHost:
    def __init__(
        self,
        actor: Actor,
        transport: Transport,
        *,
        instance: str = "0",
        standby: bool = False,
        checkpoint_path: Path | None = None,
        checkpoint_every: int = 1,
        registry: KeyRegistry = KEYS,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.actor, self.transport, self.instance = actor, transport, instance
        self.registry, self.clock = registry, clock
        self.checkpoint_path, self.checkpoint_every = checkpoint_path, max(1, checkpoint_every)
        self.state = "starting"
        self._standby = standby
        self._buffer: list[tuple[str, bytes]] = []
        self.inbox = Inbox(actor.queue)
        self._handles: list[Any] = []
        self._loop_thread: int | None = None
        self._started_at = clock()
        self._since_checkpoint = 0
        self.counters = {"messages_in": 0, "messages_out": 0, "rejected": 0, "handler_errors": 0}
        self.duplicates = 0
        self.last_in: dict[str, dict[str, int]] = {}
        self.out_seq: dict[str, int] = {}
        self.seen_tick: dict[str, dict[str, tuple[int, int]]] = {}
        """Per input key and source, the newest (tick, seq) received (tick-stamped events only)."""
        self.clock_cut: dict[str, dict[str, int]] = {}
        """The clock: per input key and source, the last sequence number of a message it has stepped with."""
        self.sim_time = 0.0
        self.stopped = threading.Event()
        self.frames = FrameAssembler(actor.Frame) if actor.Frame is not None else None
        self.last_tick = -1
        """Non-clock: the last tick answered (on_clock ran). Clock: the last tick published."""
        self._ticks: dict[int, tuple[Tick, float]] = {}
        self._deferred: list[tuple[int, str, str, bytes]] = []
        """Tick-stamped events (tick, source, key, payload), in arrival order, waiting for this actor's next
        on_clock (:meth:`_defers`)."""
        self._out_tick: int | None = None
        self._cache: dict[int, list[tuple[str, bytes]]] = {}
        self._emitted_keys: set[str] = set()
        self._held_start: list[tuple[str, Message]] = []
        """A restored actor's on_start outputs, sent after the tick it re-runs (:meth:`_go_active`)."""
        self.barrier: Barrier | None = None
        self._replay_due = False
        self._next_realtime = 0.0
        if actor.is_clock:
            self.settings = actor.clock_settings()
            self.barrier = Barrier(self.settings)
            self.gate = StageGate(timeout_s=max(self.settings.ack_timeout_s, 10.0))
        self._validate_declarations()

    # ---------------------------------------------------------------- lifecycle

    @property
    def name(self) -> str:
        return self.actor.name

    def _subscriptions(self) -> list[str]:
        keys = list(self.actor.inputs)
        if self.frames is not None:
            keys += [k for k in self.frames.keys() if k not in keys]
        extra = (ACK_KEY, CURRENT_KEY, METRIC_KEY) if self.actor.is_clock else (TICK_KEY,)
        # A pattern already covering the key (the recorder's ``**``) must not bring it twice.
        return keys + [k for k in extra if not any(key_matches(p, k) for p in keys)]

    def start(self) -> None:
        """Subscribe, declare liveliness and control queryables; activate unless in standby."""
        for key in self._subscriptions():
            self._handles.append(self.transport.subscribe(key, self._on_sample))
        for op in ("status", "handover", "activate", "stop"):
            self._handles.append(self.transport.serve(control_key(self.name, self.instance, op), self._on_control))
        if not self._standby:
            self._restore_checkpoint()
            self._go_active()
        else:
            self.state = "standby"
        self._handles.append(self.transport.declare_token(alive_key(self.name, self.instance)))

    def _go_active(self) -> None:
        self.state = "active"
        outputs = self._guard(self.actor.on_start)
        if self.frames is not None and self.barrier is None and self.last_tick >= 0:
            # Restored: the interrupted tick runs again first, so its outputs get the sequence numbers they had
            # (receivers drop them as copies by (tick, seq)); what on_start sends follows it, stamped as an event.
            self._held_start = list(outputs or ())
        else:
            self._emit(outputs)
        if self.actor.is_clock and self.last_tick >= 0:
            self._replay_due = True  # restored: repeat the last tick once the stage (participants) is known

    def run(self, stop: threading.Event | None = None) -> None:
        """The dispatch loop: handle queued messages, ticks and clock steps until stopped."""
        self._loop_thread = threading.get_ident()
        period = self.actor.period_s
        next_tick = self.clock() + period if period else None
        while not self.stopped.is_set() and not (stop and stop.is_set()):
            timeout = self._wait_s()
            if next_tick is not None:
                timeout = max(0.0, min(timeout, next_tick - self.clock()))
            item = self.inbox.get(timeout=timeout)
            if item is _STOP:
                break
            if item is not None:
                self._process(item)
            if next_tick is not None and self.state == "active" and self.clock() >= next_tick:
                next_tick += period
                self._tick()
            self._advance()
        self.stop()

    def _wait_s(self) -> float:
        if self.barrier is not None and self.state == "active":
            if self.settings.mode == ClockMode.REALTIME:
                return max(0.0, min(0.1, self._next_realtime - self.clock()))
            if self.last_tick >= 0 and not self._replay_due and not self.barrier.missing():
                if self.gate.passed is not None:
                    return 0.05  # held at a stage's gate: the next stage's announcement comes in the inbox
                return 0.0  # nobody to wait for: step at once (a 2 ms poll per tick was most of the body's overhead)
            return self.settings.poll_s
        return 0.1 if not self._ticks else 0.02

    def drain(self) -> int:
        """Handle everything queued, in the caller's thread (for tests and lockstep drivers)."""
        n = 0
        while True:
            item = self.inbox.get(timeout=0.0)
            if item is None:
                self._advance()
                if len(self.inbox) == 0:
                    return n
                continue
            if item is _STOP:
                self.stop()
                return n
            self._process(item)
            self._advance()
            n += 1

    def stop(self, *, run_on_stop: bool = True) -> None:
        if self.stopped.is_set():
            return
        if self.state == "active":
            self.state = "stopping"
            if run_on_stop:
                self._emit(self._guard(self.actor.on_stop))
            self._save_checkpoint(final=True)
        self.state = "stopping"
        for h in reversed(self._handles):
            try:
                h.undeclare()
            except Exception as e:  # noqa: BLE001 - closing must go on whatever a handle says
                log.debug("undeclare failed: %s", e)
        self._handles.clear()
        self.inbox.close()
        self.stopped.set()

    def request_stop(self) -> None:
        """Thread-safe: ask the dispatch loop to stop after the current message."""
        self.inbox.put_control(_STOP)

    # ---------------------------------------------------------------- receiving

    def _on_sample(self, key: str, payload: Payload) -> None:
        # Transport thread: keep it cheap; validation happens in the dispatch loop.
        self.inbox.put_sample(key, (key, bytes(payload) if isinstance(payload, memoryview) else payload))

    def _process(self, item: Any) -> None:
        if callable(item):
            item()
            return
        key, payload = item
        if self.state == "standby":
            self._buffer.append((key, payload))
            return
        if self.state != "active":
            return
        try:
            msg = decode(key, payload, self.registry)
        except WireError as e:
            self._reject(key, e.reason, e.source)
            return
        self._dispatch(key, msg)

    def _dispatch(self, key: str, msg: Message, defer: bool = True) -> None:
        h = msg.header
        framed = self.frames is not None and self.frames.takes(key)
        if defer and not framed and self._defers(msg):
            self._deferred.append((h.tick or 0, h.source, key, encode(msg)))
            if self.actor.checkpoint_on == "message":
                self._save_checkpoint()  # held, not yet handled: in the checkpoint, so a restart loses nothing
            return
        if self.barrier is not None and framed:
            # The clock: a replayed copy of a command it already stepped with has a sequence number at or below
            # the cut, and a tick it has stepped; a late command from a lagging participant has a new one and acts
            # on the next step. A participant started afresh (no checkpoint: its numbering starts again at 1)
            # sends for the tick not yet stepped, and is heard.
            if h.seq <= self.clock_cut.get(key, {}).get(h.source, 0) and (h.tick is None
                                                                          or h.tick < max(self.last_tick, 0)):
                self.duplicates += 1
                return
        elif h.tick is not None and not isinstance(msg, Tick | TickAck) and not framed:
            # Frames drop their own duplicates (one message per port and tick, the first); events need this. A
            # sender's tick and its sequence number on the key both grow: one at or below the newest pair seen is
            # a replayed copy (a restarted sender re-running a tick sends the same pairs again).
            seen = self.seen_tick.setdefault(key, {})
            if (h.tick, h.seq) <= seen.get(h.source, (-1, 0)):
                self.duplicates += 1  # a replayed tick's output we already have
                return
            seen[h.source] = (h.tick, h.seq)
        self.last_in.setdefault(key, {})[h.source] = h.seq
        self.sim_time = max(self.sim_time, h.sim_time)
        if isinstance(msg, Tick) and key == TICK_KEY:
            self._on_tick_msg(msg)
            if self._handler_for(key) is None:
                return
        if self.barrier is not None and isinstance(msg, TickAck) and key_matches(ACK_KEY, key):
            self.barrier.ack(key.rsplit("/", 1)[-1], msg.tick)
            return
        if self.barrier is not None and isinstance(msg, StageInfo) and key == CURRENT_KEY:
            self._on_stage(msg)
        if self.barrier is not None and isinstance(msg, Metric) and key_matches(METRIC_KEY, key):
            self.gate.offer(key, h.tick, msg.value)  # the clock's copy of the stage's gate
            if self._handler_for(key) is None:
                return
        if framed:
            assert self.frames is not None
            self.counters["messages_in"] += 1
            if self.barrier is not None and (h.tick is None or h.tick < max(self.last_tick, 0)
                                             or self.settings.mode == ClockMode.REALTIME):
                # The clock files commands under the tick it published last: they act on the next step.
                msg = msg.stamped(h.model_copy(update={"tick": max(self.last_tick, 0)}))
            if not self.frames.offer(key, msg):
                self.duplicates += 1
            return
        handler = self._handler_for(key)
        if handler is None:
            return
        self.counters["messages_in"] += 1
        fn, wants_key = handler
        try:
            outputs = fn(key, msg) if wants_key else fn(msg)
        except Exception as e:  # noqa: BLE001 - a handler error must not kill the actor
            outputs = self._failed(e, key, msg)
        self._emit(outputs)
        if self.actor.checkpoint_on == "message":
            self._count_towards_checkpoint()

    def _failed(self, e: Exception, key: str, msg: Message | None) -> Outputs:
        self.counters["handler_errors"] += 1
        log.warning("handler error actor=%s key=%s error=%r", self.name, key, e)
        self._publish(FAILED_KEY.replace("*", self.name),
                      HandlerFailed(key=key, error=repr(e)[:500], total_errors=self.counters["handler_errors"]))
        return self._guard(self.actor.on_failure, e, key, msg)

    def _count_towards_checkpoint(self) -> None:
        self._since_checkpoint += 1
        if self._since_checkpoint >= self.checkpoint_every:
            self._save_checkpoint()

    # ---------------------------------------------------------------- lockstep: participants and observers

    def _defers(self, msg: Message) -> bool:
        """Lockstep determinism: an event another actor published in its tick ``t`` (stamped ``t``) reaches an actor
        that runs ticks before or after its own ``on_clock(t)``, and after or before other actors' events of the
        same tick, as the processes happen to run. Every event of tick ``t`` or later is held, and handled just
        before this actor's next ``on_clock`` after ``t`` (:meth:`_flush_deferred`): by then all have arrived (a
        participant's events of ``t`` precede its ack of ``t``, and so tick ``t + 1``'s frame)."""
        t = msg.header.tick
        return (self.frames is not None and self.barrier is None and t is not None and t >= self.last_tick
                and not isinstance(msg, Tick | TickAck))

    def _flush_deferred(self, k: int) -> None:
        """Before ``on_clock(k)``: handle the held events of ticks before ``k``, by tick, then source, then in
        the order their source sent them (arrival order within one source): the same order in every run."""
        due = sorted((d for d in self._deferred if d[0] < k), key=lambda d: (d[0], d[1]))
        if due:
            self._deferred = [d for d in self._deferred if d[0] >= k]
            for _, _, key, payload in due:
                self._dispatch(key, decode(key, payload, self.registry), defer=False)

    def _on_tick_msg(self, tick: Tick) -> None:
        if self.barrier is not None:
            return  # the clock does not answer ticks
        k = tick.tick
        if tick.replay:
            self._replay(k)
            if k <= self.last_tick:
                if self.name in tick.participants:
                    self._publish(ack_key(self.name), TickAck(tick=k), tick=k)
                return
        if k <= self.last_tick:
            return  # a tick already answered
        old = self._ticks.get(k)
        if old is None or (self.name in tick.participants and self.name not in old[0].participants):
            self._ticks[k] = (tick, self.clock() if old is None else old[1])

    def _replay(self, k: int) -> None:
        """Publish again what this host published in ticks ``k - 1`` and ``k`` (same headers: receivers that
        have it drop it)."""
        for t in (k - 1, k):
            for key, payload in self._cache.get(t, ()):
                self.transport.publish(key, payload)

    def _advance(self) -> None:
        if self.state != "active":
            return
        if self.barrier is not None:
            self._advance_clock()
            return
        while self._ticks:
            k = min(self._ticks)
            tick, arrived = self._ticks[k]
            if k <= self.last_tick:
                del self._ticks[k]
                continue
            participant = self.name in tick.participants
            if self.frames is None and not participant:
                del self._ticks[k]  # not ours, and no frame to keep up with
                continue
            if self.frames is None or self.frames.ready(k):
                self._run_tick(tick)
                continue
            newer_ready = any(t > k and self.frames.ready(t) for t in self._ticks)
            if not participant and newer_ready:
                # An observer that fell behind: the newest complete frame wins, the stale one is skipped.
                log.debug("actor=%s skips tick %d (incomplete; a newer frame is complete)", self.name, k)
                del self._ticks[k]
                self.frames.restore(k)
                continue
            if self.clock() - arrived >= self.actor.frame_timeout_s:
                log.warning("actor=%s tick %d: %s did not arrive within %.1f s; running without them", self.name, k,
                            ", ".join(self.frames.missing(k)), self.actor.frame_timeout_s)
                self._run_tick(tick)
                continue
            return

    def _run_tick(self, tick: Tick) -> None:
        k = tick.tick
        del self._ticks[k]
        self.sim_time = max(self.sim_time, tick.header.sim_time)
        frame = self.frames.take(k) if self.frames is not None else TickFrame(tick=k)
        self._flush_deferred(k)  # (what they send is stamped k: last_tick + 1)
        self._call_on_clock(k, frame)
        self.last_tick = k
        if self._held_start:
            held, self._held_start = self._held_start, []
            self._emit(held)
        participant = self.name in tick.participants
        if participant:  # the ack's number goes into the checkpoint, which is written before the ack goes out
            key = ack_key(self.name)
            self.out_seq[key] = seq = self.out_seq.get(key, 0) + 1
        self._save_checkpoint()
        if participant:
            self._publish(key, TickAck(tick=k), tick=k, seq=seq)

    def _call_on_clock(self, k: int, frame: TickFrame) -> None:
        self._out_tick, self._emitted_keys = k, set()
        self._cache[k] = []
        for t in [t for t in self._cache if t <= k - _KEEP_TICKS]:
            del self._cache[t]
        try:
            outputs = self.actor.on_clock(k, frame)
            outputs = list(outputs) if outputs is not None else None
        except Exception as e:  # noqa: BLE001
            outputs = self._failed(e, TICK_KEY, frame)  # type: ignore[arg-type]
        try:
            self._emit(outputs)
        finally:
            self._out_tick = None

    # ---------------------------------------------------------------- lockstep: the clock

    def _on_stage(self, msg: StageInfo) -> None:
        """A stage transition, or an actor came alive: note the participants; a participant that has not
        acknowledged the published tick (one that just started missed it) gets it again, as a replay. Running
        in lockstep, the next stage waits for the tick at which the current stage's gate passes
        (:class:`~runtime.lockstep.StageGate`, :meth:`_enter_stage`)."""
        assert self.barrier is not None
        running = self.state == "active" and self.last_tick >= 0 and not self._replay_due
        if running and self.settings.mode == ClockMode.LOCKSTEP:
            if not self.gate.announce(msg, self.clock()):
                log.info("clock: stage %s announced at tick %d; entered at the tick stage %s's gate holds",
                         msg.stage, self.last_tick, self.gate.stage)
                return
        else:
            self.gate.reset(msg)
        new = list(msg.participants)
        if new != self.barrier.participants:
            log.info("clock: stage %s, lockstep participants %s", msg.stage, new or "none")
        self.barrier.set_participants(new)
        if self.state != "active" or self.last_tick < 0 or self.settings.mode != ClockMode.LOCKSTEP:
            return
        if self._replay_due:
            # Restored from a checkpoint: the tick it stopped at is published again, waited for by everyone.
            self._replay_due = False
            self.barrier.published(self.last_tick, self.clock())
            self._publish_replay(list(self.barrier.tick_participants))
            return
        missing = self.barrier.missing()
        if missing:
            self._publish_replay(missing)

    def _publish_replay(self, participants: list[str]) -> None:
        k = self.last_tick
        self._replay(k)
        self._publish(TICK_KEY, Tick(tick=k, participants=participants, replay=True), tick=k)

    def _advance_clock(self) -> None:
        b = self.barrier
        assert b is not None
        now = self.clock()
        if self.settings.mode == ClockMode.REALTIME:
            if now < self._next_realtime:
                return
            if self.last_tick < 0:
                self._next_realtime = now
            self._next_realtime += self.settings.period_s
            if now - self._next_realtime > 1.0:
                self._next_realtime = now  # far behind real time: run as fast as it can, without a burst
            self._clock_step()
            return
        if self.last_tick < 0:
            if b.may_start(now):
                self._clock_step()
            return
        if self._replay_due:
            return  # restored: waits for the stage, then replays the tick it stopped at
        if b.may_advance(now):
            step = self.gate.step(self.last_tick, now)
            if step == GateStep.ENTER:
                self._enter_stage(self.gate.enter_next())
            elif step == GateStep.STEP:
                self._clock_step()

    def _enter_stage(self, msg: StageInfo) -> None:
        """The next stage, at the tick its predecessor's gate passed: that tick is published again for the new
        participants (an actor of the new stage starts at it, whenever its process comes up) and waited for."""
        assert self.barrier is not None
        log.info("clock: stage %s from tick %d, lockstep participants %s", msg.stage, self.last_tick,
                 msg.participants or "none")
        self.barrier.set_participants(list(msg.participants))
        self.barrier.published(self.last_tick, self.clock())
        self._publish_replay(list(self.barrier.tick_participants))

    def _clock_step(self) -> None:
        """``on_clock(k + 1, frame of tick k)``: apply what the participants sent for k, step, publish tick k+1."""
        assert self.barrier is not None
        prev = self.last_tick
        k = prev + 1
        frame = self.frames.take(max(prev, 0)) if (self.frames is not None and prev >= 0) else \
            (self.actor.Frame(tick=0) if self.actor.Frame is not None else TickFrame(tick=0))
        for port in (self.frames.ports if self.frames is not None else ()):
            for m in (getattr(frame, port.field) or ()) if port.many else ():
                cut = self.clock_cut.setdefault(self._key_of(port.key, m), {})
                cut[m.header.source] = max(cut.get(m.header.source, 0), m.header.seq)
        self.sim_time = self.actor.tick_time(k)
        self._call_on_clock(k, frame)
        self.last_tick = k
        self._save_checkpoint()
        self.barrier.published(k, self.clock())
        self._publish(TICK_KEY, Tick(tick=k, participants=self.barrier.tick_participants), tick=k)

    @staticmethod
    def _key_of(pattern: str, msg: Message) -> str:
        """The key a ``many`` port's message came on: commands are published on ``<prefix>/<sender>``."""
        return pattern.replace("*", msg.header.source) if pattern.count("*") == 1 else pattern

    def _tick(self) -> None:
        try:
            outputs = self.actor.on_tick(self.sim_time)
        except Exception as e:  # noqa: BLE001
            outputs = self._failed(e, "tick", None)
        self._emit(outputs)

    def _guard(self, fn: Callable, *args: Any) -> Outputs:
        try:
            return fn(*args)
        except Exception as e:  # noqa: BLE001
            log.warning("%s raised actor=%s error=%r", getattr(fn, "__name__", "hook"), self.name, e)
            return None

    def _reject(self, key: str, reason: str, source: str | None) -> None:
        self.counters["rejected"] += 1
        # One structured warning per rejected payload: topic, reason, source if known.
        log.warning("rejected key=%s source=%s reason=%s", key, source or "?", reason)
        self._publish(
            REJECTED_KEY.replace("*", self.name),
            Rejected(key=key, reason=reason, offending_source=source, total_rejected=self.counters["rejected"]),
        )

    def _handler_for(self, key: str) -> tuple[Callable, bool] | None:
        """The handler of the first input pattern matching ``key``; ``wants_key`` if it takes (key, msg)."""
        for pattern, handler in self._handlers.items():
            if key_matches(pattern, key):
                return handler
        return None

    # ---------------------------------------------------------------- sending

    def _emit(self, outputs: Outputs) -> None:
        for key, msg in outputs or ():
            if not any(key_matches(p, key) for p in self.actor.outputs):
                self.counters["handler_errors"] += 1
                log.warning("actor=%s emitted on undeclared output %s: dropped", self.name, key)
                continue
            if self.registry.schema_for(key) is not type(msg):
                self.counters["handler_errors"] += 1
                log.warning("actor=%s emitted %s on %s: wrong schema, dropped", self.name, type(msg).__name__, key)
                continue
            if self._out_tick is not None:
                if key in self._emitted_keys:
                    # Receivers keep one message per key, source and tick: a second would be taken for a duplicate.
                    self.counters["handler_errors"] += 1
                    log.warning("actor=%s emitted twice on %s in tick %d: the second dropped", self.name, key,
                                self._out_tick)
                    continue
                self._emitted_keys.add(key)
            self._publish(key, msg, tick=self._out_tick if self._out_tick is not None else self._event_tick())
            self.counters["messages_out"] += 1

    def _event_tick(self) -> int | None:
        """The tick stamped on what a lockstep actor's event handlers send: the next one, ``last_tick + 1``.

        The held events of tick ``t`` are handled just before this actor's ``on_clock(t + 1)`` (:meth:`_defers`),
        whose own outputs are stamped ``t + 1``: what they send is stamped so too, published before this actor's
        ack of ``t + 1``, and handled by a receiver just before its ``on_clock(t + 2)``, whenever it arrives. Each
        hop of a chain of events takes one tick, the same in every run; unstamped, the receiver handled it before
        or after one of its ticks as the processes happened to run. The clock and actors without ticks send
        unstamped.
        """
        if self.frames is None or self.barrier is not None or self.last_tick < 0:
            return None
        return self.last_tick + 1

    def _publish(self, key: str, msg: Message, tick: int | None = None, seq: int | None = None) -> None:
        if seq is None:
            seq = self.out_seq.get(key, 0) + 1
            self.out_seq[key] = seq
        payload = encode(msg.stamped(Header(sim_time=self.sim_time, seq=seq, source=self.name, tick=tick)))
        if tick is not None and tick == self._out_tick:
            self._cache.setdefault(tick, []).append((key, payload))
        self.transport.publish(key, payload)

    # ---------------------------------------------------------------- control

    def _on_control(self, key: str, payload: Payload | None, reply: Reply) -> None:
        """Control queries. Status is answered at once; hand-over and activation run between two messages
        of the dispatch loop and answer from there, so the transport thread is never blocked."""
        op = key.rsplit("/", 1)[-1]
        if op == "status":
            reply(encode(self._stamp(self.status())))
        elif op == "stop":
            self.request_stop()
            reply(encode(self._stamp(Ack(ok=True, detail="stopping"))))
        elif op == "handover":
            self._in_loop(lambda: reply(encode(self._stamp(self._handover()))))
        elif op == "activate":
            try:
                handover = decode(key.replace("/activate", "/handover"), payload or b"", self.registry)
            except WireError as e:
                reply(encode(self._stamp(Ack(ok=False, detail=f"bad handover: {e.reason}"))))
                return
            self._in_loop(lambda: reply(encode(self._stamp(self._activate(handover)))))
        else:
            reply(encode(self._stamp(Ack(ok=False, detail=f"unknown operation {op}"))))

    def _stamp(self, msg: Message) -> Message:
        return msg.stamped(Header(sim_time=self.sim_time, seq=1, source=self.name))

    def _in_loop(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` between two messages of the dispatch loop, so it sees a consistent cut."""
        if self._loop_thread is None or self._loop_thread == threading.get_ident():
            fn()
            return
        self.inbox.put_control(fn)

    def status(self) -> ActorStatus:
        return ActorStatus(
            name=self.name,
            instance=self.instance,
            impl=self.actor.impl,
            version=self.actor.version,
            state=self.state,  # type: ignore[arg-type]
            uptime_s=max(0.0, self.clock() - self._started_at),
            pid=os.getpid(),
            counters=Counters(**self.counters),
        )

    def _state_tree(self) -> dict[str, Any] | None:
        state = getattr(self.actor, "state", None) if self.actor.State is not None else None
        return state.tree() if state is not None else None

    def _load_state(self, tree: dict[str, Any] | None) -> None:
        if tree is not None and self.actor.State is not None:
            self.actor.state = self.actor.State.from_tree(tree)

    def _handover(self) -> Handover:
        tree = self._state_tree()
        cut = Handover(
            actor=self.name,
            last_in={k: dict(v) for k, v in self.last_in.items()},
            out_seq=dict(self.out_seq),
            last_tick=self.last_tick,
            state=NDArray.from_numpy(np.frombuffer(checkpoint.pack({"state": tree}), dtype=np.uint8))
            if tree is not None else None,
        )
        self._save_checkpoint()
        # Outputs of on_stop would come after the cut and be duplicated by the successor: drop them.
        self.state = "stopping"
        self.request_stop()
        return cut

    def _activate(self, cut: Handover) -> Ack:
        if self.state != "standby":
            return Ack(ok=False, detail=f"not in standby but {self.state}")
        if cut.state is not None:
            try:
                self._load_state(checkpoint.unpack(cut.state.to_numpy().tobytes())["state"])
            except Exception as e:  # noqa: BLE001 - an incompatible state starts fresh, loudly
                log.warning("actor=%s could not load predecessor state: %r", self.name, e)
        self.out_seq = dict(cut.out_seq)
        self.last_in = {k: dict(v) for k, v in cut.last_in.items()}
        self.last_tick = cut.last_tick
        if self.frames is not None:
            self.frames.restore(cut.last_tick)
        self._absorb_queue()
        self._go_active()
        replayed = skipped = 0
        buffered, self._buffer = self._buffer, []
        for key, payload in buffered:
            try:
                msg = decode(key, payload, self.registry)
            except WireError as e:
                self._reject(key, e.reason, e.source)
                continue
            if msg.header.seq <= cut.last_in.get(key, {}).get(msg.header.source, 0):
                skipped += 1  # the predecessor handled it
                continue
            self._dispatch(key, msg)
            replayed += 1
        self._advance()
        return Ack(ok=True, detail=f"replayed {replayed}, skipped {skipped}")

    def _absorb_queue(self) -> None:
        """Move queued inputs into the standby buffer (they predate activation); keep control items."""
        keep = []
        while True:
            item = self.inbox.get(timeout=0.0)
            if item is None:
                break
            if isinstance(item, tuple):
                self._buffer.append(item)
            else:
                keep.append(item)
        for item in keep:
            self.inbox.put_control(item)

    # ---------------------------------------------------------------- checkpoints

    def _save_checkpoint(self, *, final: bool = False) -> None:
        self._since_checkpoint = 0
        if self.checkpoint_path is None or (self.actor.State is None and not final):
            return  # a stateless actor (the recorder) has nothing to lose between messages
        checkpoint.save(self.checkpoint_path, {
            "impl": self.actor.impl, "out_seq": self.out_seq, "last_tick": self.last_tick,
            "seen_tick": self.seen_tick, "clock_cut": self.clock_cut,
            "cache": {str(t): [[k, p] for k, p in items] for t, items in self._cache.items()},
            "deferred": [[t, src, k, p] for t, src, k, p in self._deferred],
            "gate": dict(self.gate.latest) if self.barrier is not None else {},
            "state": self._state_tree(),
        })

    def _restore_checkpoint(self) -> None:
        if self.checkpoint_path is None:
            return
        try:
            saved = checkpoint.load(self.checkpoint_path)
        except Exception as e:  # noqa: BLE001 - a torn or foreign file: start fresh, loudly
            log.warning("actor=%s ignored an unreadable checkpoint %s: %r", self.name, self.checkpoint_path, e)
            return
        if not saved:
            return
        try:
            self._load_state(saved.get("state"))
        except Exception as e:  # noqa: BLE001
            log.warning("actor=%s ignored an incompatible checkpoint: %r", self.name, e)
            return
        # Sequence numbers continue, so a restart looks to subscribers like a pause, not a new source.
        self.out_seq = {k: int(v) for k, v in saved.get("out_seq", {}).items()}
        self.last_tick = int(saved.get("last_tick", -1))
        self.seen_tick = {k: {s: _seen_pair(t) for s, t in v.items()} for k, v in saved.get("seen_tick", {}).items()}
        self.clock_cut = {k: {s: int(q) for s, q in v.items()} for k, v in saved.get("clock_cut", {}).items()}
        self._cache = {int(t): [(k, bytes(p)) for k, p in items] for t, items in saved.get("cache", {}).items()}
        self._deferred = [_deferred_entry(d) for d in saved.get("deferred", [])]
        if self.barrier is not None:  # a restarted clock judges the stage's gate on what it had seen
            self.gate.latest = {k: float(v) for k, v in saved.get("gate", {}).items()}
        if self.frames is not None:
            self.frames.restore(self.last_tick if not self.actor.is_clock else self.last_tick - 1)
        log.info("actor=%s resumed from checkpoint %s at tick %d", self.name, self.checkpoint_path, self.last_tick)

    def _validate_declarations(self) -> None:
        self._handlers: dict[str, tuple[Callable, bool]] = {}
        for key, name in self.actor.inputs.items():
            handler = getattr(self.actor, name, None)
            if not callable(handler):
                raise TypeError(f"{type(self.actor).__name__} declares input {key} but has no method {name}")
            self._handlers[key] = (handler, len(inspect.signature(handler).parameters) == 2)
