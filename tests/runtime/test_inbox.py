"""The host's bounded input queue: keep-latest keys drop the oldest payload; block keys wait for room."""

from __future__ import annotations

import threading
import tracemalloc

import numpy as np

import schemas.all  # noqa: F401
from actors.eyes import Eyes
from runtime.host import ActorHost
from runtime.inbox import Block, Inbox, KeepLatest
from runtime.memory import MemoryBus
from schemas.base import Header, NDArray
from schemas.body import EYE_KEYS, EyeImage
from schemas.wire import encode


def test_keep_latest_drops_the_oldest_and_keeps_arrival_order():
    box = Inbox({"img/*": KeepLatest(2)})
    for i in range(5):
        box.put_sample("img/a", ("img/a", i))
        box.put_sample("other", ("other", i))
    got = []
    while (item := box.get(timeout=0.0)) is not None:
        got.append(item)
    assert [v for k, v in got if k == "img/a"] == [3, 4]
    assert [v for k, v in got if k == "other"] == [0, 1, 2, 3, 4]
    assert box.dropped == {"img/*": 3}
    # order across keys: the kept images come after the others that arrived before them
    assert got.index(("img/a", 3)) > got.index(("other", 2))


def test_block_waits_for_room_instead_of_dropping():
    box = Inbox(default=Block(max=2))
    box.put_sample("k", ("k", 0))
    box.put_sample("k", ("k", 1))
    done = threading.Event()

    def third() -> None:
        box.put_sample("k", ("k", 2))
        done.set()

    t = threading.Thread(target=third)
    t.start()
    assert not done.wait(0.3)  # full: the producer waits
    assert box.get(timeout=0.0) == ("k", 0)
    assert done.wait(5.0)
    t.join()
    assert [box.get(timeout=0.0), box.get(timeout=0.0), box.get(timeout=0.0)] == [("k", 1), ("k", 2), None]


def _image(k: int, eye: str) -> bytes:
    rgb = np.full((240, 320, 3), k % 255, dtype=np.uint8)
    return encode(EyeImage(tick=k, eye=eye, rgb=NDArray.from_numpy(rgb), fx=277.0, fy=277.0, cx=160.0, cy=120.0)
                  .stamped(Header(seq=k + 1, source="body", tick=k)))


def test_memory_stays_bounded_under_a_3000_image_burst():
    """The eyes out of lockstep: a burst of 3000 images per eye (690 MB if all were kept) leaves at most the
    declared four per eye waiting."""
    bus = MemoryBus()
    bus.published = _NoLog()  # the bus's own log of everything would be the unbounded part
    host = ActorHost(Eyes(), bus.transport())
    host.start()
    t = bus.transport()
    one = len(_image(0, "left"))
    tracemalloc.start()
    base, _ = tracemalloc.get_traced_memory()
    for k in range(3000):
        for eye in ("left", "right"):
            t.publish(EYE_KEYS[eye], _image(k, eye))
    now, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert len(host.inbox) == 8
    assert host.inbox.dropped[EYE_KEYS["left"]] == 2996 and host.inbox.dropped[EYE_KEYS["right"]] == 2996
    assert now - base < 12 * one  # eight waiting images and a little bookkeeping, not 6000 images
    assert peak - base < 14 * one


class _NoLog(list):
    def append(self, item) -> None:  # noqa: D102 - keeps memory flat in this test
        return None
