"""Base message model, header and the raw-bytes array type."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    SerializationInfo,
    ValidationInfo,
    ValidatorFunctionWrapHandler,
    field_serializer,
    field_validator,
    model_validator,
)


class Frozen(BaseModel):
    """Immutable, strict model: unknown fields are an error, not silently dropped."""

    # ser_json_inf_nan: NaN and infinity serialise as strings, which the wire encoder looks for and refuses.
    model_config = ConfigDict(frozen=True, extra="forbid", arbitrary_types_allowed=False, ser_json_inf_nan="strings")


class Header(Frozen):
    """Stamped by the actor host on publish; actors leave the default.

    sim_time: simulation time in seconds (lockstep clock); seq: per (source, key) counter from 1;
    source: actor id of the publisher; tick: the lockstep tick the message belongs to (the clock's outputs of
    tick k, and whatever an actor returns from ``on_clock(k, frame)``), None for event outputs. Tick frames are
    joined on it, and a message of a tick already received from the same source on the same key is a
    duplicate (a replayed tick) and is dropped.
    """

    sim_time: float = Field(0.0, ge=0.0, allow_inf_nan=False)
    seq: int = Field(0, ge=0)
    source: str = ""
    tick: int | None = Field(None, ge=0)


_ALLOWED_DTYPES = frozenset(
    np.dtype(t).str
    for t in ("u1", "i1", "u2", "i2", "u4", "i4", "u8", "i8", "f2", "f4", "f8", "?")
)


class NDArray(Frozen):
    """A numpy array as raw bytes: ``dtype`` is numpy's type string (e.g. ``'<f8'``), C order.

    On the wire ``data`` is carried out of band, in the binary tail of the envelope, never as JSON:
    serialised with a ``bufs`` list in the context, ``data`` becomes an index into that list.
    ``data`` is ``bytes``, or a read-only ``memoryview``: on an array's memory after ``from_numpy(a, copy=False)``,
    on the received payload after decoding (no copy either way).
    """

    dtype: str
    shape: tuple[int, ...]
    data: bytes

    @field_serializer("data", when_used="json")
    def _data_out(self, data: bytes, info: SerializationInfo) -> int | str:
        bufs = info.context.get("bufs") if isinstance(info.context, dict) else None
        if bufs is None:  # plain JSON (status output, debugging): a placeholder, not the bytes
            return f"<{len(data)} bytes>"
        bufs.append(data)
        return len(bufs) - 1

    @field_validator("data", mode="wrap")
    @classmethod
    def _data_in(cls, v: Any, handler: ValidatorFunctionWrapHandler, info: ValidationInfo) -> Any:
        """An int is an index into the envelope's buffers (decoding). A read-only byte view, such as a decoded
        envelope's slice, is kept as it is (no copy; it keeps the payload alive); a writable one is copied."""
        if isinstance(v, int) and not isinstance(v, bool):
            bufs = info.context.get("bufs") if isinstance(info.context, dict) else None
            if bufs is None or not 0 <= v < len(bufs):
                raise ValueError(f"array refers to missing buffer {v}")
            v = bufs[v]
        if isinstance(v, memoryview):
            return v if v.readonly and v.format == "B" and v.ndim == 1 else v.tobytes()
        return handler(v)

    @field_validator("dtype")
    @classmethod
    def _known_dtype(cls, v: str) -> str:
        if v not in _ALLOWED_DTYPES:
            raise ValueError(f"unsupported dtype {v!r}")
        return v

    @field_validator("shape")
    @classmethod
    def _non_negative(cls, v: tuple[int, ...]) -> tuple[int, ...]:
        if any(d < 0 for d in v):
            raise ValueError(f"negative dimension in shape {v}")
        return v

    @model_validator(mode="after")
    def _size_matches(self) -> NDArray:
        expected = math.prod(self.shape) * np.dtype(self.dtype).itemsize  # exact: np.prod would wrap
        if expected != len(self.data):
            raise ValueError(f"{len(self.data)} bytes do not fit dtype {self.dtype} shape {self.shape}")
        return self

    @classmethod
    def from_numpy(cls, a: np.ndarray, *, copy: bool = True) -> NDArray:
        """``a``'s dtype, shape and C-order bytes. ``copy=False`` shares ``a``'s memory instead (a read-only view,
        no copy; the encoder then copies it once, into the envelope): for an array handed over and never written
        again, such as a freshly rendered image. Equal to the copying one, but not hashable."""
        a = np.asarray(a, order="C")  # keeps 0-d shapes, unlike ascontiguousarray
        if copy:
            return cls(dtype=a.dtype.str, shape=a.shape, data=a.tobytes())
        if a.dtype.str not in _ALLOWED_DTYPES:
            raise ValueError(f"unsupported dtype {a.dtype.str!r}")
        view = memoryview(a.reshape(-1).view(np.uint8)).toreadonly()  # size matches dtype and shape by construction
        return cls.model_construct(dtype=a.dtype.str, shape=tuple(int(d) for d in a.shape), data=view)

    def to_numpy(self) -> np.ndarray:
        """A read-only view on the bytes (no copy)."""
        return np.frombuffer(self.data, dtype=np.dtype(self.dtype)).reshape(self.shape)


class Message(Frozen):
    """Base of every message. Subclasses set ``schema_version`` and may not drop the header.

    ``per_tick``: the message is published once per lockstep tick (sensors, per-image features). A lockstep
    actor takes such inputs through its tick frame (:mod:`runtime.lockstep`), never as loose events.
    """

    schema_version: ClassVar[int] = 1
    per_tick: ClassVar[bool] = False
    header: Header = Header()

    @classmethod
    def schema_name(cls) -> str:
        return f"{cls.__module__}.{cls.__qualname__}"

    def stamped(self, header: Header) -> Message:
        # model_copy skips validation: the header is already a valid Header.
        return self.model_copy(update={"header": header})

    def scalars(self) -> dict[str, float]:
        """Numeric fields for time-series logging (the recorder plots these); a dict of numbers (a posterior per
        grasp) gives one series per key, ``name/key``."""
        out: dict[str, Any] = {}
        for name, value in self:
            if isinstance(value, bool):
                out[name] = float(value)
            elif isinstance(value, int | float) and name != "header":
                out[name] = float(value)
            elif isinstance(value, dict) and value and all(
                    isinstance(v, int | float) and not isinstance(v, bool) for v in value.values()):
                out.update({f"{name}/{k}": float(v) for k, v in value.items()})
        return out
