"""Checkpoints: a tree of values whose arrays are stored as raw buffers, written to one of two slots in place.

A checkpoint is a *tree* of dicts, lists, strings, numbers, booleans, None, numpy arrays and ``bytes``. :func:`pack`
lays it out like the wire envelope: ``b"BZCK\x01"`` | u32 length of the meta | the meta (JSON: the tree, where each
array is a reference ``{"__array__": i}``, and per array its dtype, shape and size) | the arrays' raw bytes, C
order | u32 CRC-32 of everything before. No base64, no pickle, no zip: packing costs one copy of each array.
:func:`unpack` checks the CRC, so a torn file is refused. :func:`save` alternates between two files, ``PATH`` and
``PATH.alt``, each stamped with a generation number, and :func:`load` takes the newest one that reads back whole:
a crash mid-write leaves the other, previous checkpoint intact. Each save overwrites its file in place: no rename
and no truncation to zero, whose journaled metadata writes made up most of an actor's per-tick checkpoint time
on ext4 (0.3 ms against 0.003 ms). The writes are not fsynced: a checkpoint survives the process (``kill -9``),
which is what actor restarts need, not a power cut. A swap hands the packed bytes to the successor.
"""

from __future__ import annotations

import json
import os
import struct
import time
import zlib
from pathlib import Path
from typing import Any

import numpy as np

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
            return archive[obj[_ARRAY]]
        if len(obj) == 1 and _BYTES in obj:
            return archive[obj[_BYTES]].tobytes()
        return {k: _restore(v, archive) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_restore(v, archive) for v in obj]
    return obj


MAGIC = b"BZCK\x01"
_U32 = struct.Struct("<I")


class CheckpointError(ValueError):
    """Bytes that are not a whole checkpoint (torn, truncated or foreign)."""


def pack(tree: dict[str, Any]) -> bytes:
    """The tree as one buffer (see the module docstring)."""
    arrays: dict[str, np.ndarray] = {}
    flat = _flatten(tree, arrays)
    specs = [{"dtype": a.dtype.str, "shape": list(a.shape), "n": a.nbytes} for a in arrays.values()]
    # NaN/inf as JSON's NaN/Infinity tokens, which json reads back.
    meta = json.dumps({"tree": flat, "arrays": specs}, separators=(",", ":")).encode()
    parts = [MAGIC, _U32.pack(len(meta)), meta, *(a.reshape(-1).view(np.uint8) for a in arrays.values())]
    body = b"".join(parts)
    return body + _U32.pack(zlib.crc32(body))


def unpack(data: bytes) -> dict[str, Any]:
    view = memoryview(data)
    if len(view) < 13 or bytes(view[:5]) != MAGIC:
        raise CheckpointError("not a checkpoint (bad magic)")
    if _U32.unpack_from(view, len(view) - 4)[0] != zlib.crc32(view[:-4]):
        raise CheckpointError("checkpoint CRC mismatch (a torn write?)")
    (n,) = _U32.unpack_from(view, 5)
    meta = json.loads(bytes(view[9 : 9 + n]))
    arrays, off = {}, 9 + n
    for i, spec in enumerate(meta["arrays"]):
        raw = view[off : off + spec["n"]]
        arrays[f"a{i}"] = np.frombuffer(raw, dtype=np.dtype(spec["dtype"])).reshape(spec["shape"]).copy()
        off += spec["n"]
    if off != len(view) - 4:
        raise CheckpointError("checkpoint length does not match its arrays")
    return _restore(meta["tree"], arrays)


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
        except (CheckpointError, ValueError, KeyError):  # a torn write (killed mid-save): the other slot has one
            continue
        if isinstance(saved, dict) and "__gen__" in saved and (best is None or saved["__gen__"] > best[1]):
            best = (i, int(saved["__gen__"]), saved["tree"])
    return best


def load(path: Path) -> dict[str, Any] | None:
    """The newest complete checkpoint at ``path`` (None if there is none)."""
    newest = _newest(path)
    return None if newest is None else newest[2]
