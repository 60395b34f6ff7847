"""The host's input queue, bounded per input key by a declared policy.

* :class:`Block` (the default; lockstep inputs): at most ``max`` payloads of that key wait; the transport thread
  that delivers one more waits for room, which back-pressures the publisher (Zenoh's BLOCK congestion control)
  instead of dropping anything.
* :class:`KeepLatest` (images when not in lockstep): at most ``n`` payloads of that key wait; a new one drops
  the oldest waiting one (its bytes are released at once; the count of dropped payloads is kept).

Across keys, items come out in arrival order. Control items (callables) are never bounded.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from schemas.registry import key_matches


@dataclass(frozen=True)
class Block:
    max: int = 1024


@dataclass(frozen=True)
class KeepLatest:
    n: int = 2


Policy = Block | KeepLatest


class _Item:
    __slots__ = ("pattern", "value")

    def __init__(self, pattern: str | None, value: Any) -> None:
        self.pattern, self.value = pattern, value


class Inbox:
    """Thread-safe FIFO of host items with per-pattern bounds. ``get`` returns None on timeout."""

    def __init__(self, policies: Mapping[str, Policy] | None = None, default: Policy = Block()) -> None:
        self.policies = dict(policies or {})
        self.default = default
        self._items: deque[_Item] = deque()
        self._waiting: dict[str, deque[_Item]] = {}
        self._cond = threading.Condition()
        self.dropped: dict[str, int] = {}
        self.closed = False

    def policy(self, key: str) -> tuple[str, Policy]:
        for pattern, p in self.policies.items():
            if key_matches(pattern, key):
                return pattern, p
        return "*default*", self.default

    def put_sample(self, key: str, value: Any) -> None:
        pattern, p = self.policy(key)
        with self._cond:
            waiting = self._waiting.setdefault(pattern, deque())
            if isinstance(p, KeepLatest):
                while len(waiting) >= p.n:
                    old = waiting.popleft()
                    old.value = None  # a tombstone: the bytes go now, the slot is skipped by get()
                    self.dropped[pattern] = self.dropped.get(pattern, 0) + 1
            else:
                while len(waiting) >= p.max and not self.closed:
                    self._cond.wait(0.1)
            item = _Item(pattern, value)
            waiting.append(item)
            self._items.append(item)
            self._cond.notify_all()

    def put_control(self, value: Any) -> None:
        with self._cond:
            self._items.append(_Item(None, value))
            self._cond.notify_all()

    def get(self, timeout: float | None = 0.0) -> Any:
        with self._cond:
            while True:
                while self._items:
                    item = self._items.popleft()
                    if item.pattern is None:
                        return item.value
                    w = self._waiting.get(item.pattern)
                    if w and w[0] is item:
                        w.popleft()
                        self._cond.notify_all()
                    if item.value is not None:
                        return item.value
                if not timeout:
                    return None
                if not self._cond.wait(timeout):
                    timeout = 0.0

    def __len__(self) -> int:
        with self._cond:
            return sum(1 for i in self._items if i.value is not None)

    def close(self) -> None:
        with self._cond:
            self.closed = True
            self._cond.notify_all()
