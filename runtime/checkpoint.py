"""Atomic checkpoints as one ``.npz`` archive: arrays as raw buffers, everything else as one JSON entry.

A checkpoint is a *tree* of dicts, lists, strings, numbers, booleans, None, numpy arrays and ``bytes``. Every
array (and every ``bytes`` value, kept as a uint8 array) goes into the archive as its own entry, uncompressed
(``np.savez``: raw bytes, no base64, no pickle); the rest of the tree is the ``__tree__`` entry, JSON, where
each array is a reference ``{"__array__": "a12"}``. :func:`pack` and :func:`unpack` are the in-memory form (a
swap hands the packed bytes to the successor). :func:`save` alternates between two files, ``PATH`` and
``PATH.alt``, each stamped with a generation number, and :func:`load` takes the newest one that reads back whole:
a crash mid-write leaves the other, previous checkpoint intact. Each save overwrites its file in place: no rename
and no truncation to zero, whose journaled metadata writes made up most of an actor's per-tick checkpoint time
on ext4 (0.3 ms against 0.003 ms). The writes are not fsynced:
a checkpoint survives the process (``kill -9``), which is what actor restarts need, not a power cut.
"""

from __future__ import annotations

import io
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

_TREE = "__tree__"
_ARRAY, _BYTES = "__array__", "__bytes__"


def _flatten(obj: Any, arrays: dict[str, np.ndarray]) -> Any:
    if isinstance(obj, np.ndarray):
        name = f"a{len(arrays)}"
        arrays[name] = np.ascontiguousarray(obj)
        return {_ARRAY: name}
    if isinstance(obj, bytes | bytearray | memoryview):
        name = f"a{len(arrays)}"
        arrays[name] = np.frombuffer(bytes(obj), dtype=np.uint8)
        return {_BYTES: name}
    if isinstance(obj, dict):
        return {str(k): _flatten(v, arrays) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_flatten(v, arrays) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if obj is None or isinstance(obj, str | int | float | bool):
        return obj
    raise TypeError(f"cannot checkpoint {type(obj).__name__}")


def _restore(obj: Any, archive: Any) -> Any:
    if isinstance(obj, dict):
        if len(obj) == 1 and _ARRAY in obj:
            return np.array(archive[obj[_ARRAY]])
        if len(obj) == 1 and _BYTES in obj:
            return archive[obj[_BYTES]].tobytes()
        return {k: _restore(v, archive) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_restore(v, archive) for v in obj]
    return obj


def pack(tree: dict[str, Any]) -> bytes:
    """The tree as the bytes of an ``.npz`` archive."""
    arrays: dict[str, np.ndarray] = {}
    flat = _flatten(tree, arrays)
    text = json.dumps(flat, separators=(",", ":"))  # NaN/inf as JSON's NaN/Infinity tokens: json reads them back
    buf = io.BytesIO()
    np.savez(buf, **{_TREE: np.frombuffer(text.encode(), dtype=np.uint8)}, **arrays)
    return buf.getvalue()


def unpack(data: bytes) -> dict[str, Any]:
    with np.load(io.BytesIO(data), allow_pickle=False) as archive:
        flat = json.loads(archive[_TREE].tobytes())
        return _restore(flat, archive)


_next: dict[Path, tuple[int, int]] = {}
"""Per checkpoint path: (slot to write next, generation of the last write)."""


def _slots(path: Path) -> tuple[Path, Path]:
    return path, path.with_name(path.name + ".alt")


def save(path: Path, tree: dict[str, Any]) -> None:
    """Write ``tree`` into the older of the two slots (the other keeps the previous checkpoint)."""
    if path not in _next:
        path.parent.mkdir(parents=True, exist_ok=True)
        newest = _newest(path)
        _next[path] = (0, 0) if newest is None else (1 - newest[0], newest[1])
    slot, gen = _next[path]
    gen = max(gen + 1, time.time_ns())  # later than any earlier process's checkpoint of this path
    data = pack({"__gen__": gen, "tree": tree})
    # Overwrite in place, then cut to length: no truncation to zero first (freeing and reallocating the blocks
    # costs a hundred times the write). A write torn by a kill fails the archive's CRCs and is skipped on load.
    fd = os.open(_slots(path)[slot], os.O_WRONLY | os.O_CREAT, 0o644)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        os.ftruncate(fd, len(data))
    finally:
        os.close(fd)
    _next[path] = (1 - slot, gen)


def _newest(path: Path) -> tuple[int, int, dict[str, Any]] | None:
    best = None
    for i, p in enumerate(_slots(path)):
        try:
            saved = unpack(p.read_bytes())
        except FileNotFoundError:
            continue
        except Exception:  # noqa: BLE001 - a torn write (killed mid-save): the other slot holds the previous one
            continue
        if isinstance(saved, dict) and "__gen__" in saved and (best is None or saved["__gen__"] > best[1]):
            best = (i, int(saved["__gen__"]), saved["tree"])
    return best


def load(path: Path) -> dict[str, Any] | None:
    """The newest complete checkpoint at ``path`` (None if there is none)."""
    newest = _newest(path)
    return None if newest is None else newest[2]
