"""Checkpoints: numpy arrays anywhere in a state round-trip exactly as raw .npz entries; learners checkpoint
once per tick; typed State models round-trip through the host."""

from __future__ import annotations

import numpy as np
import pytest

import schemas.all  # noqa: F401
from actors.demo import DoubleWorker
from runtime import checkpoint
from runtime.host import ActorHost
from runtime.lockstep import TickFrame
from runtime.memory import MemoryBus
from runtime.state import ActorState, Array
from schemas.base import Header
from schemas.demo import COUNT_KEY, Count
from schemas.runtime import TICK_KEY, Tick
from schemas.wire import encode


def test_arrays_round_trip_exactly_with_dtype_and_shape(tmp_path):
    state = {"a": np.arange(12, dtype=np.float32).reshape(3, 4) / 7, "nested": [{"b": np.array([1, -2], np.int64)}],
             "h": np.ones((2, 0)), "half": np.array([0.1, 2.5], np.float16), "x": 3, "s": "text", "raw": b"\x00\x01",
             "big": 2**70, "nan": float("nan")}
    path = tmp_path / "c.npz"
    checkpoint.save(path, state)
    back = checkpoint.load(path)
    assert back is not None
    for key in ("a", "h", "half"):
        assert back[key].dtype == state[key].dtype and back[key].shape == state[key].shape
        np.testing.assert_array_equal(back[key], state[key])
    np.testing.assert_array_equal(back["nested"][0]["b"], [1, -2])
    assert back["x"] == 3 and back["s"] == "text" and back["raw"] == b"\x00\x01" and back["big"] == 2**70
    assert np.isnan(back["nan"])
    # Arrays are raw buffers (no base64, no JSON lists): the array's bytes are in the file verbatim.
    assert state["a"].tobytes() in path.read_bytes()


def test_a_damaged_checkpoint_is_refused():
    data = bytearray(checkpoint.pack({"a": np.arange(10.0)}))
    data[40] ^= 0xFF
    with pytest.raises(checkpoint.CheckpointError, match="CRC"):
        checkpoint.unpack(bytes(data))


def test_unsupported_objects_are_refused():
    with pytest.raises(TypeError, match="cannot checkpoint"):
        checkpoint.pack({"x": object()})


class LearnedState(ActorState):
    learned: int = 0
    w: Array = np.zeros(3)


class ClockLearner(DoubleWorker):
    """Learns only on ticks, so it checkpoints once per tick, not per message."""

    checkpoint_on = "clock"
    State = LearnedState  # type: ignore[assignment]

    def on_clock(self, tick: int, frame: TickFrame):
        self.state.learned += 1
        self.state.w = np.full(3, float(self.state.learned))


def _tick(k: int) -> bytes:
    return encode(Tick(tick=k, participants=["worker"]).stamped(Header(seq=k + 1, source="body", tick=k)))


def test_clock_checkpoints_are_written_after_ticks_only(tmp_path):
    bus, path = MemoryBus(), tmp_path / "worker.npz"
    host = ActorHost(ClockLearner(), bus.transport(), checkpoint_path=path)
    host.start()
    t = bus.transport()
    t.publish(COUNT_KEY, encode(Count(value=1).stamped(Header(seq=1, source="counter"))))
    host.drain()
    assert not path.exists()  # a message alone does not checkpoint a clock learner
    for k in range(3):
        t.publish(TICK_KEY, _tick(k))
    host.drain()
    saved = checkpoint.load(path)
    assert saved is not None and saved["state"]["learned"] == 3 and saved["last_tick"] == 2
    again = ActorHost(ClockLearner(), MemoryBus().transport(), checkpoint_path=path)
    again.start()
    assert again.actor.state.learned == 3 and again.last_tick == 2
    np.testing.assert_array_equal(again.actor.state.w, [3.0, 3.0, 3.0])


def test_a_torn_write_falls_back_to_the_previous_checkpoint(tmp_path):
    path = tmp_path / "w.npz"
    for i in range(3):
        checkpoint.save(path, {"i": i, "a": np.arange(50 + i)})
    newest = max(checkpoint._slots(path), key=lambda p: p.stat().st_mtime_ns)
    data = newest.read_bytes()
    newest.write_bytes(data[: len(data) // 2])  # killed mid-write
    back = checkpoint.load(path)
    assert back is not None and back["i"] == 1
    checkpoint.save(path, {"i": 3, "a": np.arange(3)})  # the torn slot is written next
    assert checkpoint.load(path)["i"] == 3
