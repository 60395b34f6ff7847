"""Registry of actor implementations by (name, impl): a new implementation is one class and one
``@register``. Built-in actors live in :mod:`actors`; others may use the ``baltazar.actors`` entry
point group, whose modules are imported on first lookup."""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points
from typing import TypeVar

from runtime.actor import Actor

A = TypeVar("A", bound=type[Actor])

_IMPLS: dict[str, dict[str, type[Actor]]] = {}
_loaded = False


class UnknownActor(LookupError):
    pass


def register(cls: A) -> A:
    impls = _IMPLS.setdefault(cls.name, {})
    if cls.impl in impls and impls[cls.impl] is not cls:
        raise ValueError(f"actor {cls.name!r} already has an implementation {cls.impl!r}")
    impls[cls.impl] = cls
    return cls


def _load() -> None:
    global _loaded
    if _loaded:
        return
    _loaded = True
    importlib.import_module("actors")
    for ep in entry_points(group="baltazar.actors"):
        ep.load()


def lookup(name: str, impl: str | None = None) -> type[Actor]:
    _load()
    impls = _IMPLS.get(name)
    if not impls:
        raise UnknownActor(f"unknown actor {name!r}; known: {', '.join(sorted(_IMPLS)) or 'none'}")
    impl = impl or ("default" if "default" in impls else sorted(impls)[0])
    if impl not in impls:
        raise UnknownActor(f"actor {name!r} has no implementation {impl!r}; known: {', '.join(sorted(impls))}")
    return impls[impl]


def catalogue() -> dict[str, list[str]]:
    _load()
    return {name: sorted(impls) for name, impls in sorted(_IMPLS.items())}
