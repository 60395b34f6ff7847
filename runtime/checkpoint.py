"""Atomic checkpoints as one ``.npz`` archive: arrays as raw buffers, everything else as one JSON entry.

A checkpoint is a *tree* of dicts, lists, strings, numbers, booleans, None, numpy arrays and ``bytes``. Every
array (and every ``bytes`` value, kept as a uint8 array) goes into the archive as its own entry, uncompressed
(``np.savez``: raw bytes, no base64, no pickle); the rest of the tree is the ``__tree__`` entry, JSON, where
each array is a reference ``{"__array__": "a12"}``. :func:`pack` and :func:`unpack` are the in-memory form (a
swap hands the packed bytes to the successor); :func:`save` writes to a temporary file and renames it, so a
crash mid-write leaves the previous checkpoint intact. The write is not fsynced: a checkpoint survives the
process (``kill -9``), which is what actor restarts need, not a power cut.
"""

from __future__ import annotations

import io
import json
import os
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


def save(path: Path, tree: dict[str, Any]) -> None:
    """Write then rename, so a crash mid-write leaves the previous checkpoint intact."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(pack(tree))
    os.replace(tmp, path)


def load(path: Path) -> dict[str, Any] | None:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    return unpack(data)
