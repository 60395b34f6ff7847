"""Declarative lockstep: typed tick frames for the actors, and the barrier for the clock (thesis-independent).

**Tick frames.** A lockstep actor declares what it needs per tick as a :class:`TickFrame` subclass whose fields
are :func:`port` s (a key expression, optionally ``lag=1``: the previous tick's message, for outputs of a peer
that runs in the same tick, and ``many=True``: every message on a wildcard key). The host joins the messages of
tick k (``header.tick == k - lag``) into one frame and calls ``actor.on_clock(k, frame)``, once all ports have
their message, or when the actor's ``frame_timeout_s`` has passed: then :attr:`TickFrame.missing` names the
ports that did not come, and those fields are None. A lag-1 port at tick 0 is None without being missing
(there is no tick -1). ``many`` ports are never missing: they hold what arrived (the clock's frame of commands).

**Barrier.** The clock actor (the body) publishes tick k and waits until every participant of the current stage
has acknowledged it (:class:`Barrier`): a participant silent for ``ack_timeout_s`` is reported once, marked
lagging and no longer waited for until it acknowledges a current tick. Before tick 0 the clock waits for the
first stage announcement (``stage_timeout_s``) and then ``start_timeout_s`` for the first acks.

**Stage gate** (:class:`StageGate`): the clock enters the next stage at the tick its gate passed, the same in
every run.

All are pure: no transport, no threads, time passed in. :mod:`runtime.host` drives them.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, ClassVar

from pydantic import BaseModel, ConfigDict, Field

from schemas.base import Message
from schemas.registry import key_matches
from schemas.supervisor import gate_holds

log = logging.getLogger("baltazar.lockstep")


def port(key: str, *, lag: int = 0, many: bool = False) -> Any:
    """A frame field fed by messages on ``key`` of tick ``k - lag`` (``many``: all of them, as a tuple)."""
    if lag not in (0, 1):
        raise ValueError("a port's lag is 0 (this tick) or 1 (the previous tick)")
    extra = {"port": key, "lag": lag, "many": many}
    if many:
        return Field(default=(), json_schema_extra=extra)
    return Field(default=None, json_schema_extra=extra)


class TickFrame(BaseModel):
    """Base of every actor's frame: the tick, the ports that did not arrive, and one field per port."""

    model_config = ConfigDict(frozen=True, extra="forbid", arbitrary_types_allowed=True)
    tick: int = Field(ge=0)
    missing: tuple[str, ...] = ()

    ports: ClassVar[dict[str, Port]]

    @classmethod
    def __pydantic_init_subclass__(cls, **kwargs: Any) -> None:
        super().__pydantic_init_subclass__(**kwargs)
        cls.ports = {}
        for name, info in cls.model_fields.items():
            extra = info.json_schema_extra
            if isinstance(extra, dict) and "port" in extra:
                cls.ports[name] = Port(name, str(extra["port"]), int(extra["lag"]), bool(extra["many"]))  # type: ignore[arg-type]


TickFrame.ports = {}


@dataclass(frozen=True)
class Port:
    field: str
    key: str
    lag: int
    many: bool


@dataclass
class _Slot:
    """What has arrived for one tick's frame so far."""

    values: dict[str, Any] = field(default_factory=dict)
    many: dict[str, list[Message]] = field(default_factory=dict)


class FrameAssembler:
    """Joins per-tick messages into frames of one :class:`TickFrame` class.

    ``offer(key, msg)`` files a message under the tick(s) whose frame takes it; ``ready(k)`` says whether frame
    k is complete; ``take(k)`` builds it (missing ports named) and forgets every tick up to k. A message for a
    tick already taken is late, and a second one for a filled port (or the same source and sequence number on a
    ``many`` port) a duplicate: both are dropped (``offer`` says False). At most ``max_ticks`` ticks are held.
    """

    def __init__(self, frame_cls: type[TickFrame], *, max_ticks: int = 8) -> None:
        self.frame_cls = frame_cls
        self.ports = list(frame_cls.ports.values())
        self.max_ticks = max_ticks
        self.slots: dict[int, _Slot] = {}
        self.taken = -1
        """The last tick whose frame was built."""
        self.late = 0

    def keys(self) -> list[str]:
        return [p.key for p in self.ports]

    def takes(self, key: str) -> bool:
        return any(key_matches(p.key, key) for p in self.ports)

    def offer(self, key: str, msg: Message) -> bool:
        """File ``msg`` (its ``header.tick`` must be set). False if no frame wants it any more."""
        t = msg.header.tick
        if t is None:
            return False
        filed = False
        for p in self.ports:
            if not key_matches(p.key, key):
                continue
            k = t + p.lag
            if k <= self.taken:
                continue
            slot = self.slots.setdefault(k, _Slot())
            if p.many:
                msgs = slot.many.setdefault(p.field, [])
                if any(m.header.source == msg.header.source and m.header.seq == msg.header.seq for m in msgs):
                    continue  # a replayed copy
                msgs.append(msg)
            elif p.field in slot.values:
                continue  # the first message of a port and tick wins; a replayed copy is dropped
            else:
                slot.values[p.field] = msg
            filed = True
        if not filed:
            self.late += 1  # late or a duplicate
        while len(self.slots) > self.max_ticks:
            oldest = min(self.slots)
            del self.slots[oldest]
            log.warning("frame of tick %d dropped unbuilt: %d newer ticks are waiting", oldest, self.max_ticks)
        return filed

    def expected(self, tick: int) -> list[Port]:
        """The single-message ports frame ``tick`` waits for."""
        return [p for p in self.ports if not p.many and tick - p.lag >= 0]

    def missing(self, tick: int, slot: _Slot | None = None) -> list[str]:
        """The single-message ports of frame ``tick`` (or of ``slot``, taken out already) that have no message."""
        have = (slot or self.slots.get(tick) or _Slot()).values
        return [p.field for p in self.expected(tick) if p.field not in have]

    def ready(self, tick: int) -> bool:
        return tick > self.taken and not self.missing(tick)

    def take(self, tick: int) -> TickFrame:
        slot = self.slots.pop(tick, _Slot())
        missing = self.missing(tick, slot)
        for t in [t for t in self.slots if t <= tick]:
            del self.slots[t]
        self.taken = max(self.taken, tick)
        values: dict[str, Any] = dict(slot.values)
        for p in self.ports:
            if p.many:
                # Deterministic order whatever the arrival order: by source, then sequence number.
                msgs = sorted(slot.many.get(p.field, []), key=lambda m: (m.header.source, m.header.seq))
                values[p.field] = tuple(msgs)
        return self.frame_cls(tick=tick, missing=tuple(missing), **values)

    def newest_ready(self) -> int | None:
        """The newest tick whose frame is complete (realtime use: older incomplete ones are skipped)."""
        done = [t for t in self.slots if self.ready(t)]
        return max(done) if done else None

    def restore(self, taken: int) -> None:
        self.taken = taken
        self.slots = {t: s for t, s in self.slots.items() if t > taken}


class ClockMode(StrEnum):
    LOCKSTEP = "lockstep"
    """Tick k+1 once every participant acknowledged tick k (or timed out): the same seed gives the same run."""
    REALTIME = "realtime"
    """One tick per period of wall time; acknowledgements ignored."""


@dataclass(frozen=True)
class ClockSettings:
    """How the clock actor's host runs the barrier. Times in seconds of wall clock."""

    mode: ClockMode = ClockMode.LOCKSTEP
    period_s: float = 1.0 / 30.0
    """Realtime: one tick per period. Lockstep: unused (as fast as the participants allow)."""
    ack_timeout_s: float = 2.0
    stage_timeout_s: float = 5.0
    start_timeout_s: float = 30.0
    poll_s: float = 0.002


class Barrier:
    """Who must acknowledge the published tick, who did, and whether the clock may advance."""

    def __init__(self, settings: ClockSettings) -> None:
        self.settings = settings
        self.participants: list[str] | None = None
        """Of the current stage (None until the first stage announcement)."""
        self.tick = -1
        """The tick published last (-1: none yet)."""
        self.tick_participants: list[str] = []
        self.acks: dict[str, int] = {}
        self.lagging: set[str] = set()
        self.timeouts = 0
        self.published_at = 0.0
        self.started_at: float | None = None

    def set_participants(self, names: list[str]) -> None:
        self.participants = list(names)
        self.lagging &= set(names)

    def published(self, tick: int, now: float) -> None:
        self.tick = tick
        self.tick_participants = list(self.participants or [])
        self.published_at = now

    def ack(self, who: str, tick: int) -> None:
        self.acks[who] = max(self.acks.get(who, -1), tick)
        if who in self.lagging and tick >= self.tick:
            self.lagging.discard(who)
            log.info("clock: %s caught up at tick %d; waiting for it again", who, tick)

    def missing(self) -> list[str]:
        """Participants of the published tick (still in the stage, not lagging) that have not acknowledged it."""
        current = set(self.participants or ()) - self.lagging
        return [p for p in self.tick_participants if p in current and self.acks.get(p, -1) < self.tick]

    def may_start(self, now: float) -> bool:
        """Before tick 0: the stage is known, or ``stage_timeout_s`` has passed (then: no participants)."""
        if self.started_at is None:
            self.started_at = now
        if self.participants is not None:
            return True
        if now - self.started_at < self.settings.stage_timeout_s:
            return False
        log.warning("clock: no stage announced within %.1f s; starting without participants",
                    self.settings.stage_timeout_s)
        self.participants = []
        return True

    def may_advance(self, now: float) -> bool:
        """Every participant has acknowledged the published tick, or the deadline passed (then they lag)."""
        missing = self.missing()
        if not missing:
            return True
        timeout = self.settings.start_timeout_s if self.tick == 0 else self.settings.ack_timeout_s
        if now - self.published_at < timeout:
            return False
        self.timeouts += 1
        self.lagging |= set(missing)
        log.warning("clock: tick %d not acknowledged within %.1f s by %s; going on without waiting for them "
                    "until they catch up", self.tick, timeout, ", ".join(missing))
        return True


class GateStep(StrEnum):
    """What the lockstep clock does once every participant has acknowledged tick k (:meth:`StageGate.step`)."""

    STEP = "step"
    """Publish tick k + 1."""
    HOLD = "hold"
    """The stage's gate passed on what was measured up to tick k: wait at k for the next stage's announcement."""
    ENTER = "enter"
    """Enter the announced next stage at tick k (:meth:`StageGate.enter_next`): its participants answer tick k."""


class StageGate:
    """Lockstep determinism at a stage transition: the clock's own copy of the current stage's gate.

    The supervisor judges the gate on metrics as they reach it and announces the next stage whenever that is;
    the clock would take the announcement at whatever tick it had reached, and the next stage's actors would
    start at that tick: a different one in every run. So the clock judges the same gate (the announcement's
    ``advance``) on the metrics stamped up to tick k, once every participant has acknowledged k (their tick-k
    metrics came before their acks), and enters the next stage at the first such k at which it holds: an
    announcement that came earlier waits for that tick, and at that tick the clock waits for the announcement
    (:class:`GateStep`). Either wait ends after ``timeout_s`` with a warning (a gate on metrics the clock never
    sees). Metrics without a tick count at once. Pure: time passed in."""

    def __init__(self, timeout_s: float = 30.0) -> None:
        self.timeout_s = timeout_s
        self.stage: str | None = None
        self.advance: tuple[Any, ...] = ()
        """The current stage's gate conditions (``metric``, ``op``, ``threshold``)."""
        self.latest: dict[str, float] = {}
        self._pending: list[tuple[int, str, float]] = []
        self.next_stage: Any = None
        """The next stage's announcement, waiting for this stage's gate."""
        self._announced_at = 0.0
        self.passed: tuple[int, float] | None = None
        """(tick, wall time) at which the gate passed, while waiting for the next stage."""

    def offer(self, key: str, tick: int | None, value: float) -> None:
        """A metric's value, published in ``tick`` (None: counts at once)."""
        if tick is None:
            self.latest[key] = value
        else:
            self._pending.append((tick, key, value))

    def _fold(self, k: int) -> None:
        # by tick; within one, in arrival order (a stable sort)
        due = sorted((p for p in self._pending if p[0] <= k), key=lambda p: p[0])
        for _, key, value in due:
            self.latest[key] = value
        if due:
            self._pending = [p for p in self._pending if p[0] > k]

    def holds(self) -> bool:
        return bool(self.advance) and all(gate_holds(c, self.latest) for c in self.advance)

    def announce(self, info: Any, now: float) -> bool:
        """A stage announcement (a :class:`~schemas.supervisor.StageInfo`). True: it applies now (the first one,
        the current stage's again, or a stage without a gate before it); False: it waits for the gate."""
        if self.stage is None or info.stage == self.stage or not self.advance:
            self.reset(info)
            return True
        self.next_stage, self._announced_at = info, now
        return False

    def step(self, k: int, now: float) -> GateStep:
        """Every participant has acknowledged tick ``k``: step, hold at ``k``, or enter the next stage at ``k``."""
        self._fold(k)
        if self.passed is None and self.holds():
            self.passed = (k, now)
            log.info("clock: stage %s's gate holds on the metrics up to tick %d", self.stage, k)
        if self.passed is not None:
            if self.next_stage is not None:
                return GateStep.ENTER
            if now - self.passed[1] < self.timeout_s:
                return GateStep.HOLD
            log.warning("clock: stage %s's gate passed at tick %d and no next stage came within %.0f s; going on",
                        self.stage, self.passed[0], self.timeout_s)
            self.advance, self.passed = (), None
            return GateStep.STEP
        if self.next_stage is not None and now - self._announced_at >= self.timeout_s:
            log.warning("clock: stage %s announced; stage %s's gate has not held on the metrics the clock has "
                        "within %.0f s: entering it at tick %d", self.next_stage.stage, self.stage, self.timeout_s, k)
            return GateStep.ENTER
        return GateStep.STEP

    def enter_next(self) -> Any:
        """The announced next stage, now current."""
        info = self.next_stage
        self.reset(info)
        return info

    def reset(self, info: Any) -> None:
        """The stage as announced, with no wait (before tick 0, a restored clock, realtime; and once entered)."""
        if info.stage != self.stage:
            self.passed, self.next_stage = None, None
        self.stage, self.advance = info.stage, tuple(info.advance)
