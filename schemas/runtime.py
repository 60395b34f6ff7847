"""Runtime domain: actor status, liveliness keys, control requests, rejected-message events."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.base import Frozen, Message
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
    out_seq: the last sequence number it published per output key; state: its checkpoint.
    """

    actor: str
    last_in: dict[str, dict[str, int]]
    out_seq: dict[str, int]
    state_json: str | None = None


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
