"""Delivery order across keys through the real router: lockstep depends on it (a tick must never overtake the
images and joints it follows). zenoh-python runs each subscription's callbacks on its own thread by default,
which loses this order; the transport asks for Zenoh's receiving thread instead."""

from __future__ import annotations

import socket
import time

import pytest
import zenoh

from runtime.zenoh_config import client_config, router_config
from runtime.zenoh_transport import ZenohTransport

pytestmark = pytest.mark.integration


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("size", [200, 230_400])  # small messages and 320x240 RGB images
def test_a_later_key_never_overtakes_an_earlier_one(size):
    ep = f"tcp/127.0.0.1:{_port()}"
    router = zenoh.open(router_config([ep]))
    pub, sub = ZenohTransport(client_config([ep])), ZenohTransport(client_config([ep]))
    try:
        events: list[tuple[str, int]] = []
        sub.subscribe("body/eyes/*", lambda key, p: events.append((key, int.from_bytes(p[:4], "little"))))
        sub.subscribe("clock/tick", lambda key, p: events.append((key, int.from_bytes(p[:4], "little"))))
        time.sleep(0.5)
        big = bytearray(size)
        n = 150
        for k in range(n):
            big[:4] = k.to_bytes(4, "little")
            pub.publish("body/eyes/left", bytes(big))
            pub.publish("body/eyes/right", bytes(big))
            pub.publish("clock/tick", k.to_bytes(4, "little"))
            if k % 10 == 0:
                time.sleep(0.005)
        deadline = time.monotonic() + 10
        while len(events) < 3 * n and time.monotonic() < deadline:
            time.sleep(0.05)
        assert len(events) == 3 * n
        # Exactly the publishing order: left k, right k, tick k, left k+1, ...
        expected = [(key, k) for k in range(n) for key in ("body/eyes/left", "body/eyes/right", "clock/tick")]
        assert events == expected
    finally:
        pub.close()
        sub.close()
        router.close()
