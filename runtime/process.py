"""One OS process per actor: open a Zenoh client session, host the actor, stop cleanly on SIGTERM."""

from __future__ import annotations

import json
import logging
import signal
import threading
from pathlib import Path

from runtime import registry
from runtime.host import ActorHost
from runtime.zenoh_config import client_config
from runtime.zenoh_transport import ZenohTransport

log = logging.getLogger("baltazar.actor")


def build_actor(name: str, impl: str | None, config: dict | None = None):
    """Look the implementation up by name and validate its config (pydantic errors name the field)."""
    cls = registry.lookup(name, impl)
    return cls(cls.Config.model_validate(config or {}))


def run_actor_process(
    name: str,
    impl: str | None,
    connect: list[str],
    *,
    instance: str,
    standby: bool = False,
    config_json: str | None = None,
    checkpoint_dir: Path | None = None,
    zenoh_file: Path | None = None,
) -> int:
    actor = build_actor(name, impl, json.loads(config_json) if config_json else None)
    transport = ZenohTransport(client_config(connect, zenoh_file))
    ckpt = checkpoint_dir / f"{name}.ckpt" if checkpoint_dir else None
    host = ActorHost(actor, transport, instance=instance, standby=standby, checkpoint_path=ckpt)
    stop = threading.Event()

    def on_signal(signum, frame):  # noqa: ARG001
        host.request_stop()
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        host.start()
        log.info("actor %s (%s) instance %s %s", name, actor.impl, instance, host.state)
        host.run(stop)
    finally:
        host.stop()
        transport.close()
    return 0
