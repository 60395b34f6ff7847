"""Zenoh configurations: the supervisor's embedded router and the actors' client sessions.

Loopback only and multicast scouting off by default. A JSON5 file (see ``configs/zenoh/``) may be
layered on top for TLS, user/password authentication and access control across machines.
"""

from __future__ import annotations

import json
from pathlib import Path

import zenoh

DEFAULT_PORT = 7447


def default_endpoint(port: int = DEFAULT_PORT) -> str:
    return f"tcp/127.0.0.1:{port}"


def _base(mode: str, file: Path | None) -> zenoh.Config:
    config = zenoh.Config.from_file(str(file)) if file else zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("scouting/gossip/enabled", "false" if mode == "client" else "true")
    return config


def router_config(listen: list[str], file: Path | None = None) -> zenoh.Config:
    config = _base("router", file)
    # Never fall back on Zenoh's own default, which listens on every interface.
    config.insert_json5("listen/endpoints", json.dumps(listen or [default_endpoint()]))
    # The router's admin space and storage plugins are not needed here.
    config.insert_json5("adminspace/enabled", "false")
    return config


def client_config(connect: list[str], file: Path | None = None) -> zenoh.Config:
    """Actors are clients of the supervisor's router: every message takes one route, through it,
    which is what makes the swap hand-over's cut well defined."""
    config = _base("client", file)
    if connect:
        config.insert_json5("connect/endpoints", json.dumps(connect))
    config.insert_json5("listen/endpoints", "[]")
    return config
