"""In-memory transport for unit tests: synchronous, deterministic, no threads and no sleeps.

Publishing calls every matching subscriber at once, in the caller's thread (dora's MockNode idea).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from runtime.transport import OnAlive, OnQuery, OnSample, Payload
from schemas.registry import key_matches


@dataclass
class _Handle:
    table: list
    entry: object

    def undeclare(self) -> None:
        if self.entry in self.table:
            self.table.remove(self.entry)


@dataclass
class MemoryBus:
    """Shared by every :class:`MemoryTransport` of one test: the "router"."""

    subs: list[tuple[str, OnSample]] = field(default_factory=list)
    queryables: list[tuple[str, OnQuery]] = field(default_factory=list)
    tokens: list[str] = field(default_factory=list)
    watchers: list[tuple[str, OnAlive]] = field(default_factory=list)
    published: list[tuple[str, bytes]] = field(default_factory=list)

    def transport(self) -> MemoryTransport:
        return MemoryTransport(self)


class _Token:
    def __init__(self, bus: MemoryBus, key: str) -> None:
        self.bus, self.key = bus, key
        bus.tokens.append(key)
        self._notify(True)

    def _notify(self, alive: bool) -> None:
        for pattern, cb in list(self.bus.watchers):
            if key_matches(pattern, self.key):
                cb(self.key, alive)

    def undeclare(self) -> None:
        if self.key in self.bus.tokens:
            self.bus.tokens.remove(self.key)
            self._notify(False)


class MemoryTransport:
    def __init__(self, bus: MemoryBus) -> None:
        self.bus = bus
        self._handles: list = []

    def publish(self, key: str, payload: bytes) -> None:
        self.bus.published.append((key, bytes(payload)))
        for pattern, cb in list(self.bus.subs):
            if key_matches(pattern, key):
                cb(key, payload)

    def subscribe(self, key: str, on_sample: OnSample) -> _Handle:
        entry = (key, on_sample)
        self.bus.subs.append(entry)
        return self._keep(_Handle(self.bus.subs, entry))

    def serve(self, key: str, on_query: OnQuery) -> _Handle:
        entry = (key, on_query)
        self.bus.queryables.append(entry)
        return self._keep(_Handle(self.bus.queryables, entry))

    def query(self, key: str, payload: Payload | None = None, timeout_s: float = 2.0) -> list[tuple[str, bytes]]:
        hits = [(q, cb) for q, cb in list(self.bus.queryables) if key_matches(key, q) or key_matches(q, key)]
        out: list[tuple[str, bytes]] = []
        for q, cb in hits:
            cb(q, payload, lambda data, q=q: out.append((q, data)))  # synchronous: replies arrive at once
        return out

    def declare_token(self, key: str) -> _Token:
        return self._keep(_Token(self.bus, key))

    def alive(self, pattern: str) -> list[str]:
        return [k for k in self.bus.tokens if key_matches(pattern, k)]

    def watch_alive(self, pattern: str, on_alive: OnAlive) -> _Handle:
        entry = (pattern, on_alive)
        self.bus.watchers.append(entry)
        return self._keep(_Handle(self.bus.watchers, entry))

    def _keep(self, h):
        self._handles.append(h)
        return h

    def close(self) -> None:
        for h in reversed(self._handles):
            h.undeclare()
        self._handles.clear()
