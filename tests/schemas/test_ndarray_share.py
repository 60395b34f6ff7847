"""``NDArray.from_numpy(a, copy=False)``: a read-only view on the array's memory, equal to the copying one and
the same on the wire; decoding keeps a view on the payload; a writable view is copied."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.base import Header, NDArray
from schemas.demo import IMAGE_KEY, Image
from schemas.wire import decode, encode

ARRAYS = [
    np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3),
    np.float64(2.5) * np.ones(()),
    np.zeros((0, 3)),
    np.array([True, False, True]),
    np.arange(12).reshape(3, 4)[:, ::2],  # not contiguous: made so, once
    np.linspace(0, 1, 7, dtype=np.float32),
]


@pytest.mark.parametrize("a", ARRAYS, ids=lambda a: f"{a.dtype}{a.shape}")
def test_shared_equals_copied(a: np.ndarray) -> None:
    copied, shared = NDArray.from_numpy(a), NDArray.from_numpy(a, copy=False)
    assert shared == copied
    assert (shared.dtype, shared.shape) == (copied.dtype, copied.shape)
    back = shared.to_numpy()
    assert np.array_equal(back, a) and back.shape == a.shape and not back.flags.writeable


def test_shared_shares_memory_and_encodes_the_same() -> None:
    a = np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3)
    shared = NDArray.from_numpy(a, copy=False)
    assert np.shares_memory(shared.to_numpy(), a)
    header = Header(seq=1, source="t")
    payload = encode(Image(frame=shared).stamped(header))
    assert payload == encode(Image(frame=NDArray.from_numpy(a)).stamped(header))
    got = decode(IMAGE_KEY, payload)
    assert np.array_equal(got.frame.to_numpy(), a) and not got.frame.to_numpy().flags.writeable
    # decoding copies nothing either: the array is a view on the payload
    assert np.shares_memory(got.frame.to_numpy(), np.frombuffer(payload, dtype=np.uint8))


def test_a_writable_view_is_copied() -> None:
    buf = bytearray(b"abc")
    arr = NDArray(dtype="|u1", shape=(3,), data=memoryview(buf))
    buf[0] = ord("z")
    assert bytes(arr.to_numpy()) == b"abc"


@pytest.mark.parametrize("bad", [np.array(["a"]), np.arange(3, dtype=">f8")], ids=["str", "big-endian"])
def test_shared_refuses_what_validation_refuses(bad: np.ndarray) -> None:
    with pytest.raises(ValueError, match="unsupported dtype"):
        NDArray.from_numpy(bad, copy=False)
    with pytest.raises(ValueError, match="unsupported dtype"):
        NDArray.from_numpy(bad)
