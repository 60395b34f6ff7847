"""The transport interface a host needs; Zenoh in the product, in-memory in unit tests."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

Payload = bytes | memoryview
OnSample = Callable[[str, Payload], None]
Reply = Callable[[bytes], None]
OnQuery = Callable[[str, Payload | None, Reply], None]
OnAlive = Callable[[str, bool], None]


class Handle(Protocol):
    def undeclare(self) -> None: ...


class Transport(Protocol):
    def publish(self, key: str, payload: bytes) -> None: ...

    def subscribe(self, key: str, on_sample: OnSample) -> Handle: ...

    def serve(self, key: str, on_query: OnQuery) -> Handle:
        """Answer queries on ``key``. ``on_query(key, payload, reply)`` runs on a transport thread and must not
        block (a blocked receive thread stalls the session); it calls ``reply(bytes)`` once, at once or
        later from another thread."""
        ...

    def query(self, key: str, payload: bytes | None = None, timeout_s: float = 2.0) -> list[tuple[str, bytes]]: ...

    def declare_token(self, key: str) -> Handle: ...

    def alive(self, pattern: str) -> list[str]: ...

    def watch_alive(self, pattern: str, on_alive: OnAlive) -> Handle: ...

    def close(self) -> None: ...
