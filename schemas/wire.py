"""Wire format: one binary envelope per message.

Layout: ``b"BZ\\x01"`` | u32 little-endian length of the JSON meta | JSON meta | raw array buffers.
The meta is ``{"schema": name, "v": version, "body": {...}, "bufs": [n0, n1, ...]}``; every
:class:`~schemas.base.NDArray` in the body is ``{"dtype", "shape", "$buf": i}`` and its bytes follow
the meta in order. Arrays thus never become JSON lists and cost one copy to send.
"""

from __future__ import annotations

import json
import struct
from typing import Any

from pydantic import ValidationError

from schemas.base import Message
from schemas.registry import KEYS, KeyRegistry

MAGIC = b"BZ\x01"
_LEN = struct.Struct("<I")


class WireError(ValueError):
    """A payload that cannot be accepted. ``source`` is the publisher if the header could be read."""

    def __init__(self, reason: str, source: str | None = None) -> None:
        super().__init__(reason)
        self.reason = reason
        self.source = source


def encode(msg: Message) -> bytes:
    bufs: list[bytes] = []
    body = _lift_buffers(msg.model_dump(mode="python"), bufs)
    meta = json.dumps(
        {"schema": msg.schema_name(), "v": msg.schema_version, "body": body, "bufs": [len(b) for b in bufs]},
        separators=(",", ":"),
        allow_nan=False,
    ).encode()
    return b"".join((MAGIC, _LEN.pack(len(meta)), meta, *bufs))


def _lift_buffers(obj: Any, bufs: list[bytes]) -> Any:
    if isinstance(obj, dict):
        if isinstance(obj.get("data"), bytes) and "dtype" in obj and "shape" in obj:
            bufs.append(obj["data"])
            return {"dtype": obj["dtype"], "shape": list(obj["shape"]), "$buf": len(bufs) - 1}
        return {k: _lift_buffers(v, bufs) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_lift_buffers(v, bufs) for v in obj]
    if isinstance(obj, bytes):
        raise TypeError("bare bytes fields are not allowed; use NDArray")
    return obj


def _lower_buffers(obj: Any, bufs: list[memoryview]) -> Any:
    if isinstance(obj, dict):
        if "$buf" in obj:
            i = obj["$buf"]
            if not isinstance(i, int) or not 0 <= i < len(bufs):
                raise WireError(f"array refers to missing buffer {i!r}")
            return {"dtype": obj.get("dtype"), "shape": obj.get("shape"), "data": bytes(bufs[i])}
        return {k: _lower_buffers(v, bufs) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_lower_buffers(v, bufs) for v in obj]
    return obj


def peek_schema(payload: bytes | memoryview) -> tuple[str, int, dict[str, Any], list[memoryview]]:
    """Parse the envelope without validating the body. Raises :class:`WireError`."""
    view = memoryview(payload)
    if len(view) < 7 or bytes(view[:3]) != MAGIC:
        raise WireError("not a Baltazar envelope (bad magic)")
    (n,) = _LEN.unpack_from(view, 3)
    if 7 + n > len(view):
        raise WireError("truncated envelope meta")
    try:
        meta = json.loads(bytes(view[7 : 7 + n]))
        name, version, body, sizes = meta["schema"], meta["v"], meta["body"], meta["bufs"]
    except (ValueError, KeyError, TypeError, RecursionError) as e:
        raise WireError(f"unreadable envelope meta: {e}") from None
    if not isinstance(body, dict) or not isinstance(sizes, list):
        raise WireError("envelope meta has the wrong shape")
    bufs, off = [], 7 + n
    for size in sizes:
        if not isinstance(size, int) or size < 0 or off + size > len(view):
            raise WireError("array buffers do not match the envelope length")
        bufs.append(view[off : off + size])
        off += size
    if off != len(view):
        raise WireError(f"{len(view) - off} trailing bytes after the envelope")
    return name, version, body, bufs


def decode(key: str, payload: bytes | memoryview, registry: KeyRegistry = KEYS) -> Message:
    """Validate ``payload`` received on ``key`` against the schema declared for that key."""
    name, version, body, bufs = peek_schema(payload)
    header = body.get("header")
    source = header.get("source") if isinstance(header, dict) else None
    source = source if isinstance(source, str) else None
    expected = registry.schema_for(key)
    if expected is None:
        raise WireError(f"no schema is declared for key {key}", source)
    if name != expected.schema_name():
        raise WireError(f"wrong schema {name}, expected {expected.schema_name()}", source)
    if version != expected.schema_version:
        raise WireError(f"wrong schema version {version} of {name}, expected {expected.schema_version}", source)
    if not isinstance(header, dict) or not header.get("source") or not header.get("seq"):
        raise WireError("message is not stamped (header needs source and seq >= 1)", source)
    try:
        return expected.model_validate(_lower_buffers(body, bufs))
    except ValidationError as e:
        first = e.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "body"
        raise WireError(f"invalid {name}: {where}: {first['msg']} ({e.error_count()} error(s))", source) from None
    except WireError as e:  # from _lower_buffers, which does not know the source
        raise WireError(e.reason, source) from None
    except (RecursionError, OverflowError) as e:  # nesting too deep for the stack, or a shape beyond int64
        raise WireError(f"invalid {name}: {type(e).__name__}: {e}", source) from None
