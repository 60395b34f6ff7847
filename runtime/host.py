"""The actor host: runs one actor over an injected transport.

It validates every payload against the key registry, dispatches to the actor's handlers one message
at a time (handlers never run concurrently), stamps and publishes outputs, counts, answers status
and control queries, checkpoints, and implements the swap hand-over:

* a host started in *standby* subscribes at once but only buffers its inputs;
* ``handover`` on the old host stops it at a message boundary and returns the cut: the last sequence
  number it handled per (input key, publisher), its output sequence numbers and its state;
* ``activate`` on the new host loads that state, drops buffered inputs at or before the cut and
  handles the rest, so across the swap no input is lost or handled twice.
"""

from __future__ import annotations

import inspect
import logging
import os
import queue
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from runtime import checkpoint
from runtime.actor import Actor, Outputs
from runtime.transport import Payload, Reply, Transport
from schemas.base import Header, Message
from schemas.body import TICK_KEY, Tick, TickAck, ack_key
from schemas.registry import KEYS, KeyRegistry, key_matches
from schemas.runtime import (
    FAILED_KEY,
    REJECTED_KEY,
    Ack,
    ActorStatus,
    Counters,
    HandlerFailed,
    Handover,
    Rejected,
    alive_key,
    control_key,
)
from schemas.wire import WireError, decode, encode

log = logging.getLogger("baltazar.host")

_STOP = object()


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
        self._buffer: list[tuple[str, Payload]] = []
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._handles: list[Any] = []
        self._loop_thread: int | None = None
        self._started_at = clock()
        self._since_checkpoint = 0
        self._last_tick_answered = -1
        self.counters = {"messages_in": 0, "messages_out": 0, "rejected": 0, "handler_errors": 0}
        self.last_in: dict[str, dict[str, int]] = {}
        self.out_seq: dict[str, int] = {}
        self.sim_time = 0.0
        self.stopped = threading.Event()
        self._validate_declarations()

    # ---------------------------------------------------------------- lifecycle

    @property
    def name(self) -> str:
        return self.actor.name

    def start(self) -> None:
        """Subscribe, declare liveliness and control queryables; activate unless in standby."""
        for key in self.actor.inputs:
            self._handles.append(self.transport.subscribe(key, self._on_sample))
        if not self.actor.is_clock:
            # Lockstep: every host hears the clock; those named participants answer each tick.
            self._handles.append(self.transport.subscribe(TICK_KEY, self._on_clock_sample))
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
        self._emit(self.actor.on_start())

    def run(self, stop: threading.Event | None = None) -> None:
        """The dispatch loop: handle queued messages (and ticks) until stopped."""
        self._loop_thread = threading.get_ident()
        period = self.actor.period_s
        next_tick = self.clock() + period if period else None
        while not self.stopped.is_set() and not (stop and stop.is_set()):
            timeout = 0.1 if next_tick is None else max(0.0, min(0.1, next_tick - self.clock()))
            try:
                item = self._queue.get(timeout=timeout)
            except queue.Empty:
                item = None
            if item is _STOP:
                break
            if item is not None:
                self._process(item)
            if next_tick is not None and self.state == "active" and self.clock() >= next_tick:
                next_tick += period
                self._tick()
        self.stop()

    def drain(self) -> int:
        """Handle everything queued, in the caller's thread (for tests and lockstep drivers)."""
        n = 0
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return n
            if item is _STOP:
                self.stop()
                return n
            self._process(item)
            n += 1

    def stop(self, *, run_on_stop: bool = True) -> None:
        if self.stopped.is_set():
            return
        if self.state == "active":
            self.state = "stopping"
            if run_on_stop:
                self._emit(self.actor.on_stop())
            self._save_checkpoint()
        self.state = "stopping"
        for h in reversed(self._handles):
            try:
                h.undeclare()
            except Exception as e:  # noqa: BLE001 - closing must go on whatever a handle says
                log.debug("undeclare failed: %s", e)
        self._handles.clear()
        self.stopped.set()

    def request_stop(self) -> None:
        """Thread-safe: ask the dispatch loop to stop after the current message."""
        self._queue.put(_STOP)

    # ---------------------------------------------------------------- receiving

    def _on_sample(self, key: str, payload: Payload) -> None:
        # Transport thread: keep it cheap; validation happens in the dispatch loop.
        self._queue.put((key, bytes(payload) if isinstance(payload, memoryview) else payload))

    def _on_clock_sample(self, key: str, payload: Payload) -> None:
        self._queue.put(("__clock__", bytes(payload)))

    def _process(self, item: tuple) -> None:
        if item[0] == "__control__":
            item[1]()
            return
        if item[0] == "__clock__":
            if self.state == "active":
                self._on_clock(item[1])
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
        self._handle(key, msg)

    def _handle(self, key: str, msg: Message) -> None:
        self.counters["messages_in"] += 1
        self.last_in.setdefault(key, {})[msg.header.source] = msg.header.seq
        self.sim_time = max(self.sim_time, msg.header.sim_time)
        handler, wants_key = self._handler_for(key)
        try:
            outputs = handler(key, msg) if wants_key else handler(msg)
        except Exception as e:  # noqa: BLE001 - a handler error must not kill the actor
            self.counters["handler_errors"] += 1
            log.warning("handler error actor=%s key=%s error=%r", self.name, key, e)
            self._publish(
                FAILED_KEY.replace("*", self.name),
                HandlerFailed(key=key, error=repr(e)[:500], total_errors=self.counters["handler_errors"]),
            )
            outputs = self._guard(self.actor.on_failure, e, key, msg)
        self._emit(outputs)
        if self.actor.checkpoint_on == "message":
            self._count_towards_checkpoint()

    def _count_towards_checkpoint(self) -> None:
        self._since_checkpoint += 1
        if self._since_checkpoint >= self.checkpoint_every:
            self._save_checkpoint()

    def _on_clock(self, payload: bytes) -> None:
        """Everything queued before tick k has been handled (the queue is FIFO and Zenoh keeps one
        publisher's order): let the actor act once for tick k, then acknowledge it."""
        try:
            tick = decode(TICK_KEY, payload, self.registry)
        except WireError as e:
            self._reject(TICK_KEY, e.reason, e.source)
            return
        assert isinstance(tick, Tick)
        if self.name not in tick.participants or tick.tick == self._last_tick_answered:
            return  # not ours, or a repeat of a tick already answered (the body re-sends to latecomers)
        self._last_tick_answered = tick.tick
        self.sim_time = max(self.sim_time, tick.header.sim_time)
        try:
            outputs = self.actor.on_clock(tick.tick)
        except Exception as e:  # noqa: BLE001
            self.counters["handler_errors"] += 1
            log.warning("on_clock error actor=%s tick=%d error=%r", self.name, tick.tick, e)
            outputs = self._guard(self.actor.on_failure, e, TICK_KEY, tick)
        self._emit(outputs)
        if self.actor.checkpoint_on == "clock":
            self._count_towards_checkpoint()
        self._publish(ack_key(self.name), TickAck(tick=tick.tick))

    def _tick(self) -> None:
        try:
            outputs = self.actor.on_tick(self.sim_time)
        except Exception as e:  # noqa: BLE001
            self.counters["handler_errors"] += 1
            log.warning("tick error actor=%s error=%r", self.name, e)
            outputs = self._guard(self.actor.on_failure, e, "tick", None)
        self._emit(outputs)

    def _guard(self, fn: Callable, *args: Any) -> Outputs:
        try:
            return fn(*args)
        except Exception as e:  # noqa: BLE001
            log.warning("on_failure raised actor=%s error=%r", self.name, e)
            return None

    def _reject(self, key: str, reason: str, source: str | None) -> None:
        self.counters["rejected"] += 1
        # One structured warning per rejected payload: topic, reason, source if known.
        log.warning("rejected key=%s source=%s reason=%s", key, source or "?", reason)
        self._publish(
            REJECTED_KEY.replace("*", self.name),
            Rejected(key=key, reason=reason, offending_source=source, total_rejected=self.counters["rejected"]),
        )

    def _handler_for(self, key: str) -> tuple[Callable, bool]:
        """The handler of the first input pattern matching ``key``; ``wants_key`` if it takes (key, msg)."""
        for pattern, (handler, wants_key) in self._handlers.items():
            if key_matches(pattern, key):
                return handler, wants_key
        raise LookupError(key)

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
            self._publish(key, msg)
            self.counters["messages_out"] += 1

    def _publish(self, key: str, msg: Message) -> None:
        seq = self.out_seq.get(key, 0) + 1
        self.out_seq[key] = seq
        # A clock source (the body) keeps its own ``sim_time``; the stamp never goes back in time.
        sim_time = max(self.sim_time, float(getattr(self.actor, "sim_time", 0.0)))
        self.transport.publish(key, encode(msg.stamped(Header(sim_time=sim_time, seq=seq, source=self.name))))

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
        self._queue.put(("__control__", fn))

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

    def _handover(self) -> Handover:
        state = self.actor.state_dict()
        cut = Handover(
            actor=self.name,
            last_in={k: dict(v) for k, v in self.last_in.items()},
            out_seq=dict(self.out_seq),
            state_json=checkpoint.dumps(state) if state is not None else None,
        )
        self._save_checkpoint()
        # Outputs of on_stop would come after the cut and be duplicated by the successor: drop them.
        self.state = "stopping"
        self.request_stop()
        return cut

    def _activate(self, cut: Handover) -> Ack:
        if self.state != "standby":
            return Ack(ok=False, detail=f"not in standby but {self.state}")
        if cut.state_json is not None:
            try:
                self.actor.load_state_dict(checkpoint.loads(cut.state_json))
            except Exception as e:  # noqa: BLE001 - an incompatible state starts fresh, loudly
                log.warning("actor=%s could not load predecessor state: %r", self.name, e)
        self.out_seq = dict(cut.out_seq)
        self.last_in = {k: dict(v) for k, v in cut.last_in.items()}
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
            self._handle(key, msg)
            replayed += 1
        return Ack(ok=True, detail=f"replayed {replayed}, skipped {skipped}")

    def _absorb_queue(self) -> None:
        """Move queued inputs into the standby buffer (they predate activation); keep control items."""
        keep = []
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                break
            if isinstance(item, tuple) and item[0] != "__control__":
                self._buffer.append(item)
            else:
                keep.append(item)
        for item in keep:
            self._queue.put(item)

    # ---------------------------------------------------------------- checkpoints

    def _save_checkpoint(self) -> None:
        self._since_checkpoint = 0
        if self.checkpoint_path is None:
            return
        checkpoint.save(
            self.checkpoint_path,
            {"impl": self.actor.impl, "out_seq": self.out_seq, "state": self.actor.state_dict()},
        )

    def _restore_checkpoint(self) -> None:
        if self.checkpoint_path is None:
            return
        saved = checkpoint.load(self.checkpoint_path)
        if not saved:
            return
        # Sequence numbers continue, so a restart looks to subscribers like a pause, not a new source.
        self.out_seq = {k: int(v) for k, v in saved.get("out_seq", {}).items()}
        if saved.get("state") is not None:
            try:
                self.actor.load_state_dict(saved["state"])
                log.info("actor=%s resumed from checkpoint %s", self.name, self.checkpoint_path)
            except Exception as e:  # noqa: BLE001
                log.warning("actor=%s ignored an incompatible checkpoint: %r", self.name, e)

    def _validate_declarations(self) -> None:
        self._handlers: dict[str, tuple[Callable, bool]] = {}
        for key, name in self.actor.inputs.items():
            handler = getattr(self.actor, name, None)
            if not callable(handler):
                raise TypeError(f"{type(self.actor).__name__} declares input {key} but has no method {name}")
            self._handlers[key] = (handler, len(inspect.signature(handler).parameters) == 2)
