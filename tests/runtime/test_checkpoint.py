"""Checkpoints: numpy arrays anywhere in a state round-trip exactly; learners can checkpoint once per tick."""

from __future__ import annotations

import json

import numpy as np
import pytest

import schemas.all  # noqa: F401
from actors.demo import DoubleWorker
from runtime import checkpoint
from runtime.host import ActorHost
from runtime.memory import MemoryBus
from schemas.base import Header
from schemas.body import TICK_KEY, Tick
from schemas.demo import COUNT_KEY, Count
from schemas.wire import encode


def test_arrays_round_trip_exactly_with_dtype_and_shape(tmp_path):
    state = {"a": np.arange(12, dtype=np.float32).reshape(3, 4) / 7, "nested": [{"b": np.array([1, -2], np.int64)}],
             "h": np.ones((2, 0)), "half": np.array([0.1, 2.5], np.float16), "x": 3, "s": "text"}
    path = tmp_path / "c.json"
    checkpoint.save(path, state)
    back = checkpoint.load(path)
    assert back is not None
    for key in ("a", "h", "half"):
        assert back[key].dtype == state[key].dtype and back[key].shape == state[key].shape
        np.testing.assert_array_equal(back[key], state[key])
    np.testing.assert_array_equal(back["nested"][0]["b"], [1, -2])
    assert back["x"] == 3 and back["s"] == "text"
    # Arrays are stored as base64 of their bytes, not as JSON lists.
    assert "__ndarray__" in path.read_text() and json.loads(path.read_text())["a"]["shape"] == [3, 4]


def test_unsupported_objects_are_refused():
    with pytest.raises(TypeError, match="cannot checkpoint"):
        checkpoint.dumps({"x": object()})


class ClockLearner(DoubleWorker):
    """Learns only on ticks, so it checkpoints once per tick, not per message."""

    checkpoint_on = "clock"

    def on_clock(self, tick):
        self.learned = getattr(self, "learned", 0) + 1

    def state_dict(self):
        return {"learned": getattr(self, "learned", 0), "w": np.full(3, float(getattr(self, "learned", 0)))}

    def load_state_dict(self, state):
        self.learned = state["learned"]
        assert isinstance(state["w"], np.ndarray)


def _tick(k: int) -> bytes:
    return encode(Tick(tick=k, participants=["worker"]).stamped(Header(seq=k + 1, source="body")))


def test_clock_checkpoints_are_written_after_ticks_only(tmp_path):
    bus, path = MemoryBus(), tmp_path / "worker.json"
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
    assert saved is not None and saved["state"]["learned"] == 3
    again = ActorHost(ClockLearner(), MemoryBus().transport(), checkpoint_path=path)
    again.start()
    assert again.actor.learned == 3
