"""Wire format: one binary envelope per message.

Layout: ``b"BZ\x01"`` | u32 little-endian length of the JSON meta | JSON meta | raw array buffers.
The meta is ``{"schema": name, "v": version, "bufs": [n0, n1, ...], "body": {...}}``; every
:class:`~schemas.base.NDArray` in the body is ``{"dtype", "shape", "data": i}``, ``i`` indexing the
buffers that follow the meta in order. Arrays thus never become JSON lists and cost one copy to send.
"""

from __future__ import annotations

import json
import math
import re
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


# The canonical meta that encode() writes, body last, so decode() can hand the body's JSON text
# straight to pydantic's (Rust) validator. Any other spelling of the meta takes the general path.
_CANONICAL = re.compile(rb'\{"schema":"([A-Za-z0-9_.]+)","v":(\d{1,9}),"bufs":\[([0-9,]*)\],"body":')


def encode(msg: Message) -> bytes:
    bufs: list[bytes] = []
    body = msg.__pydantic_serializer__.to_json(msg, context={"bufs": bufs})
    if b'"NaN"' in body or b'"Infinity"' in body or b'"-Infinity"' in body:
        _check_finite(msg)
    sizes = ",".join(str(len(b)) for b in bufs)
    meta = b'{"schema":"%s","v":%d,"bufs":[%s],"body":%s}' % (
        msg.schema_name().encode(), msg.schema_version, sizes.encode(), body)
    return b"".join((MAGIC, _LEN.pack(len(meta)), meta, *bufs))


def _check_finite(msg: Message) -> None:
    """NaN and infinity have no JSON spelling; refuse them rather than send a string in their place."""

    def walk(obj: Any) -> None:
        if isinstance(obj, float) and not math.isfinite(obj):
            raise ValueError(f"{type(msg).__name__} holds {obj}, which the wire format does not carry")
        if isinstance(obj, dict):
            for v in obj.values():
                walk(v)
        elif isinstance(obj, list | tuple):
            for v in obj:
                walk(v)

    walk(msg.model_dump(mode="python"))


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
    fast = _decode_canonical(key, payload, registry)
    if fast is not None:
        return fast
    return _decode_general(key, payload, registry)


def _decode_canonical(key: str, payload: bytes | memoryview, registry: KeyRegistry) -> Message | None:
    """The fast path for envelopes in encode()'s own spelling; None sends the payload down the general path,
    which also explains any error."""
    view = memoryview(payload)
    if len(view) < 7 or bytes(view[:3]) != MAGIC:
        return None
    (n,) = _LEN.unpack_from(view, 3)
    if 7 + n > len(view):
        return None
    meta = bytes(view[7 : 7 + n])
    m = _CANONICAL.match(meta)
    expected = registry.schema_for(key)
    if m is None or expected is None or not meta.endswith(b"}"):
        return None
    if m.group(1).decode() != expected.schema_name() or int(m.group(2)) != expected.schema_version:
        return None
    sizes = [int(x) for x in m.group(3).split(b",")] if m.group(3) else []
    bufs, off = [], 7 + n
    for size in sizes:
        bufs.append(view[off : off + size])
        off += size
    if off != len(view):
        return None
    try:
        msg = expected.model_validate_json(meta[m.end() : -1], context={"bufs": bufs})
    except (ValueError, RecursionError, OverflowError):
        return None  # ValidationError is a ValueError
    if msg.header.seq < 1 or not msg.header.source:
        return None
    return msg


def _decode_general(key: str, payload: bytes | memoryview, registry: KeyRegistry) -> Message:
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
        return expected.model_validate(body, context={"bufs": bufs})
    except ValidationError as e:
        first = e.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "body"
        raise WireError(f"invalid {name}: {where}: {first['msg']} ({e.error_count()} error(s))", source) from None
    except (RecursionError, OverflowError) as e:  # nesting too deep for the stack, or a shape beyond int64
        raise WireError(f"invalid {name}: {type(e).__name__}: {e}", source) from None
