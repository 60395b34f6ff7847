"""Zenoh implementation of :class:`runtime.transport.Transport`."""

from __future__ import annotations

import threading
from typing import Any

import zenoh

from runtime.transport import OnAlive, OnQuery, OnSample, Payload


class ZenohTransport:
    def __init__(self, config: zenoh.Config | None = None, *, session: zenoh.Session | None = None) -> None:
        """Open a session from ``config``, or wrap an open one (the supervisor's router session)."""
        self.session = session if session is not None else zenoh.open(config)
        self._owns_session = session is None
        self._pubs: dict[str, zenoh.Publisher] = {}
        self._handles: list[Any] = []
        self._lock = threading.Lock()

    def publish(self, key: str, payload: bytes) -> None:
        pub = self._pubs.get(key)
        if pub is None:
            with self._lock:
                pub = self._pubs.get(key)
                if pub is None:
                    # Reliable and blocking: a slow subscriber back-pressures instead of losing data.
                    pub = self.session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
                    self._pubs[key] = pub
        pub.put(payload)

    def subscribe(self, key: str, on_sample: OnSample) -> Any:
        """``on_sample`` runs on Zenoh's receiving thread, in arrival order across ALL of this session's
        subscriptions. (zenoh-python's default runs each subscription's callbacks on its own Python thread,
        which loses the order between keys: the lockstep clock's tick could overtake the images it follows.)
        It must stay cheap and never block: the actor host only queues the payload."""

        def cb(sample: zenoh.Sample) -> None:
            on_sample(str(sample.key_expr), sample.payload.to_bytes())

        return self._keep(self.session.declare_subscriber(key, zenoh.handlers.Callback(cb, indirect=False)))

    def serve(self, key: str, on_query: OnQuery) -> Any:
        def cb(query: zenoh.Query) -> None:
            payload = query.payload.to_bytes() if query.payload is not None else None

            def reply(data: bytes) -> None:
                # May run later on another thread: the query stays open until answered and dropped.
                try:
                    query.reply(query.key_expr, data)
                finally:
                    query.drop()

            try:
                on_query(str(query.key_expr), payload, reply)
            except Exception as e:  # noqa: BLE001 - the querier gets the reason
                query.reply_err(repr(e).encode())
                query.drop()

        return self._keep(self.session.declare_queryable(key, cb))

    def query(self, key: str, payload: Payload | None = None, timeout_s: float = 2.0) -> list[tuple[str, bytes]]:
        replies = self.session.get(
            key, payload=bytes(payload) if payload is not None else None, timeout=timeout_s,
            target=zenoh.QueryTarget.ALL, consolidation=zenoh.ConsolidationMode.NONE,
        )
        out = []
        for reply in replies:
            if reply.ok is not None:
                out.append((str(reply.ok.key_expr), reply.ok.payload.to_bytes()))
        return out

    def declare_token(self, key: str) -> Any:
        return self._keep(self.session.liveliness().declare_token(key))

    def alive(self, pattern: str) -> list[str]:
        return [str(r.ok.key_expr) for r in self.session.liveliness().get(pattern, timeout=2.0) if r.ok]

    def watch_alive(self, pattern: str, on_alive: OnAlive) -> Any:
        def cb(sample: zenoh.Sample) -> None:
            on_alive(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        return self._keep(self.session.liveliness().declare_subscriber(pattern, cb, history=True))

    def _keep(self, h: Any) -> Any:
        self._handles.append(h)
        return h

    def close(self) -> None:
        for h in reversed(self._handles):
            try:
                h.undeclare()
            except Exception:  # noqa: BLE001, S110 - already gone is fine when closing
                pass
        self._handles.clear()
        for p in self._pubs.values():
            try:
                p.undeclare()
            except Exception:  # noqa: BLE001, S110
                pass
        self._pubs.clear()
        if self._owns_session:
            self.session.close()
