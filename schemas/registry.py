"""Key-expression registry: which schema travels on which Zenoh key.

Domain modules declare their keys next to their schemas (``KEYS.declare("demo/count", Count)``).
Patterns follow Zenoh's key-expression syntax: ``*`` is one chunk, ``**`` any number of chunks.
Pure Python, so schemas never import the transport.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

from schemas.base import Message


@lru_cache(maxsize=4096)
def key_matches(pattern: str, key: str) -> bool:
    """True when concrete ``key`` is in the set denoted by ``pattern``."""
    return _match(tuple(pattern.split("/")), tuple(key.split("/")))


def _match(p: tuple[str, ...], k: tuple[str, ...]) -> bool:
    if not p:
        return not k
    head, rest = p[0], p[1:]
    if head == "**":
        return any(_match(rest, k[i:]) for i in range(len(k) + 1))
    if not k:
        return False
    if head == "*" or head == k[0]:
        return _match(rest, k[1:])
    if "*" in head:  # chunk-internal wildcard such as "cam*"
        prefix, _, suffix = head.partition("*")
        fits = len(k[0]) >= len(prefix) + len(suffix)  # "ab*ba" must not match "aba"
        return fits and k[0].startswith(prefix) and k[0].endswith(suffix) and _match(rest, k[1:])
    return False


@dataclass
class KeyRegistry:
    """Maps key expressions to message classes and schema names to classes."""

    by_key: dict[str, type[Message]] = field(default_factory=dict)
    by_name: dict[str, type[Message]] = field(default_factory=dict)

    def declare(self, key: str, schema: type[Message]) -> str:
        known = self.by_key.get(key)
        if known is not None and known is not schema:
            raise ValueError(f"key {key!r} already declared for {known.schema_name()}")
        self.by_key[key] = schema
        self.by_name[schema.schema_name()] = schema
        _lookup.cache_clear()
        return key

    def schema_for(self, key: str) -> type[Message] | None:
        """The schema declared for a concrete key (exact declarations win over patterns)."""
        return _lookup(self, key)

    def keys_for(self, schema: type[Message]) -> list[str]:
        return [k for k, s in self.by_key.items() if s is schema]

    def __hash__(self) -> int:  # identity hash so lru_cache can key on the registry
        return id(self)


@lru_cache(maxsize=4096)
def _lookup(registry: KeyRegistry, key: str) -> type[Message] | None:
    exact = registry.by_key.get(key)
    if exact is not None:
        return exact
    # The most specific pattern wins: fewest wildcards.
    hits = [(p.count("*"), p) for p in registry.by_key if "*" in p and key_matches(p, key)]
    return registry.by_key[min(hits)[1]] if hits else None


KEYS = KeyRegistry()
"""The process-wide registry that every domain module declares into."""
