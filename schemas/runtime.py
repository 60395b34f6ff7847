"""Runtime domain: actor status, liveliness keys, control requests, rejected-message events."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.base import Frozen, Message, NDArray
from schemas.registry import KEYS

ALIVE_PREFIX = "rt/alive"
"""Liveliness tokens: ``rt/alive/<actor>/<instance>``."""


def alive_key(actor: str, instance: str) -> str:
    return f"{ALIVE_PREFIX}/{actor}/{instance}"


def control_key(actor: str, instance: str, op: str) -> str:
    """Queryable of one actor instance: ``op`` is ``status``, ``handover``, ``activate`` or ``stop``."""
    return f"rt/control/{actor}/{instance}/{op}"


class Counters(Frozen):
    messages_in: int = 0
    messages_out: int = 0
    rejected: int = 0
    handler_errors: int = 0


class ActorStatus(Message):
    """Reply to a status query, also published at start and on state changes."""

    name: str
    instance: str
    impl: str
    version: str
    state: Literal["starting", "standby", "active", "stopping"]
    uptime_s: float = Field(ge=0.0)
    pid: int
    counters: Counters


class Rejected(Message):
    """One payload that failed validation: published by the host that dropped it."""

    key: str
    reason: str
    offending_source: str | None = None
    total_rejected: int


class HandlerFailed(Message):
    """A handler raised: the message is dropped, the actor keeps running."""

    key: str
    error: str
    total_errors: int


class Handover(Message):
    """The cut between an old and a new implementation of one actor during a swap.

    last_in: for every input key and publisher, the last sequence number the old instance handled;
    out_seq: the last sequence number it published per output key; last_tick: the last lockstep tick it
    answered (-1: none); state: its checkpoint (:func:`runtime.checkpoint.pack`: an npz archive, uint8).
    """

    actor: str
    last_in: dict[str, dict[str, int]]
    out_seq: dict[str, int]
    last_tick: int = -1
    state: NDArray | None = None


class Tick(Message):
    """The lockstep clock, published by the clock actor (the body) after all of tick ``tick``'s outputs.

    participants: who must acknowledge it before the clock advances. replay: a repeat of a tick already
    published (the clock restarted, or a participant came alive): every host that has already handled this
    tick (or the one before) publishes its outputs of those ticks again, so a newcomer gets its frame;
    receivers drop what they already have (:attr:`~schemas.base.Header.tick`).
    """

    tick: int = Field(ge=0)
    participants: list[str] = Field(default_factory=list)
    replay: bool = False


class TickAck(Message):
    """A participant has handled tick ``tick`` and published its outputs for it (they precede the ack)."""

    tick: int = Field(ge=0)


class Ack(Message):
    ok: bool
    detail: str = ""


STATUS_KEY = KEYS.declare("rt/status/*/*", ActorStatus)
REJECTED_KEY = KEYS.declare("rt/rejected/*", Rejected)
FAILED_KEY = KEYS.declare("rt/failed/*", HandlerFailed)
KEYS.declare("rt/control/*/*/status", ActorStatus)
KEYS.declare("rt/control/*/*/handover", Handover)
KEYS.declare("rt/control/*/*/activate", Ack)
KEYS.declare("rt/control/*/*/stop", Ack)
TICK_KEY = KEYS.declare("clock/tick", Tick)
ACK_KEY = KEYS.declare("clock/ack/*", TickAck)


def ack_key(actor: str) -> str:
    return f"clock/ack/{actor}"
