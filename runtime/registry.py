"""Registry of actor implementations by (name, impl): a new implementation is one class and one
``@register``. Every actor module, the built-in ones of :mod:`actors` included, is named in the
``baltazar.actors`` entry-point group (pyproject.toml ``[project.entry-points."baltazar.actors"]``) and
imported on first lookup, so this module imports no actor: a new built-in actor module needs its line
there and a reinstall (``scripts/setup.sh`` does it when pyproject.toml changes)."""

from __future__ import annotations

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
    for ep in sorted(entry_points(group="baltazar.actors"), key=lambda e: e.name):
        ep.load()


def lookup(name: str, impl: str | None = None) -> type[Actor]:
    _load()
    impls = _IMPLS.get(name)
    if not impls:
        hint = "" if _IMPLS else " (no baltazar.actors entry points: install the package, pip install -e .)"
        raise UnknownActor(f"unknown actor {name!r}; known: {', '.join(sorted(_IMPLS)) or 'none'}{hint}")
    impl = impl or ("default" if "default" in impls else sorted(impls)[0])
    if impl not in impls:
        raise UnknownActor(f"actor {name!r} has no implementation {impl!r}; known: {', '.join(sorted(impls))}")
    return impls[impl]


def catalogue() -> dict[str, list[str]]:
    _load()
    return {name: sorted(impls) for name, impls in sorted(_IMPLS.items())}
