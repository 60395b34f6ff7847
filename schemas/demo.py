"""Demo domain: the small pair of actors that proves the runtime before the robot exists."""

from __future__ import annotations

from pydantic import Field

from schemas.base import Message, NDArray
from schemas.registry import KEYS


class Count(Message):
    """A counter tick from the demo source; ``value`` increases by one per tick."""

    value: int


class Processed(Message):
    """The demo worker's answer to one :class:`Count`: which input it handled and how."""

    input_seq: int = Field(ge=1)
    input_source: str
    value: float
    impl: str


class Image(Message):
    """An image, H x W x C uint8, used by the transport benchmark."""

    frame: NDArray


class Ping(Message):
    """Latency probe: ``t_ns`` is the sender's monotonic clock; the echo sends it back unchanged."""

    t_ns: int
    payload: NDArray | None = None


COUNT_KEY = KEYS.declare("demo/count", Count)
PROCESSED_KEY = KEYS.declare("demo/processed", Processed)
PING_KEY = KEYS.declare("bench/ping", Ping)
PONG_KEY = KEYS.declare("bench/pong", Ping)
IMAGE_KEY = KEYS.declare("bench/image", Image)
IMAGE_ACK_KEY = KEYS.declare("bench/image_ack", Count)
