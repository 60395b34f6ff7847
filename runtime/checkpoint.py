"""Atomic JSON checkpoints: what an actor learned survives a crash and a restart.

A state may hold numpy arrays anywhere in its tree: they are stored as base64 of their raw bytes with dtype and
shape (``{"__ndarray__": ..., "dtype": ..., "shape": ...}``), which is several times smaller and faster than
JSON lists, and come back as arrays on load.
"""

from __future__ import annotations

import base64
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

_ND = "__ndarray__"


def _default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        return {_ND: base64.b64encode(a.tobytes()).decode("ascii"), "dtype": a.dtype.str, "shape": list(a.shape)}
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"cannot checkpoint {type(obj).__name__}")


def _hook(d: dict[str, Any]) -> Any:
    if _ND in d:
        return np.frombuffer(base64.b64decode(d[_ND]), dtype=np.dtype(d["dtype"])).reshape(d["shape"]).copy()
    return d


def dumps(state: dict[str, Any]) -> str:
    return json.dumps(state, separators=(",", ":"), allow_nan=False, default=_default)


def loads(text: str) -> dict[str, Any]:
    return json.loads(text, object_hook=_hook)


def save(path: Path, state: dict[str, Any]) -> None:
    """Write then rename, so a crash mid-write leaves the previous checkpoint intact."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w") as f:
        f.write(dumps(state))
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def load(path: Path) -> dict[str, Any] | None:
    try:
        with open(path) as f:
            return loads(f.read())
    except FileNotFoundError:
        return None
