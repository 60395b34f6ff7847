"""The recorder: every message on the bus goes into one Rerun recording per run.

Layout of the recording (rerun-sdk 0.41):

* **Entity paths mirror the key-expression tree**: key ``metrics/worker/handled`` is entity
  ``/metrics/worker/handled`` (each chunk escaped with :func:`rerun.escape_entity_path_part`).
* **Two timelines** on every row: ``sim_time`` (a duration, seconds, from ``msg.header.sim_time``) and
  ``wall_time`` (a timestamp, the recorder's wall clock when it logged the message). Rerun adds its own
  ``log_time`` as well.
* **Scalars**: every field of :meth:`~schemas.base.Message.scalars` is an :class:`rerun.Scalars` time
  series at ``<key>/<field>``. A :class:`~schemas.metrics.Metric` is the exception: it is one number, so
  its ``value`` is logged at the key path itself (``/metrics/worker/handled``, nothing below it), with a
  static :class:`rerun.SeriesLines` naming the series ``"<name> [<unit>]"``.
* **Arrays**: an :class:`~schemas.base.NDArray` field of dtype uint8 and shape HxW, HxWx1, HxWx3 or HxWx4
  is an :class:`rerun.Image` at ``<key>/<field>``; any other array is an :class:`rerun.Tensor` there.
* **Text events** (:class:`rerun.TextLog` with a level) at the key path: stage transitions
  (``supervisor/stage``), lifecycle events (``supervisor/events``; crashed/timeout WARN, gave_up ERROR),
  rejected payloads (``rt/rejected/*``, WARN) and handler failures (``rt/failed/*``, ERROR). A message
  that yields nothing else is logged as a DEBUG text line summarising its fields, so nothing is silent.

The conversion is pure (:func:`to_entries`), testable without a file; :class:`Recorder` only sets the
timelines and logs the entries.

Files: ``{out_dir}/{run_id}.rrd``. If that file exists already (the recorder was restarted or swapped
within the run) the next free ``{run_id}.part<N>.rrd`` is used instead, never overwriting; all parts
share the recording id ``run_id`` so the viewer merges them when opened together
(:func:`supervisor.view.run_files`).

Durability: the SDK's batcher flushes every :data:`FLUSH_TICK_S` and the file sink writes each chunk as
it comes, so a hard kill loses at most the last fraction of a second. :meth:`Recorder.on_stop` (run by the
host on SIGTERM/SIGINT too) flushes and disconnects, which writes the RRD footer. A file cut short by
SIGKILL has all its chunks but no footer: the viewer opens it, ``rerun rrd verify --check-footers false``
accepts it, and ``rerun rrd merge cut.rrd -o fixed.rrd`` rewrites it with a footer.
"""

from __future__ import annotations

import logging
import os
import socket
import time
from collections.abc import Callable
from datetime import timedelta
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
from pydantic import Field

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.registry import register
from schemas.base import Message, NDArray
from schemas.metrics import Metric
from schemas.registry import key_matches
from schemas.runtime import HandlerFailed, Rejected
from schemas.supervisor import LifecycleEvent, StageTransition

log = logging.getLogger("baltazar.recorder")

Entry = tuple[str, Any]
"""One thing to log: ``(entity_path, rerun archetype)``."""

FLUSH_TICK_S = 0.2
"""The batcher's flush period: the most data a hard kill of the recorder can lose, in seconds."""

START_EVENT_PATH = "/supervisor/events"

_LIFECYCLE_LEVELS = {
    "crashed": rr.TextLogLevel.WARN,
    "timeout": rr.TextLogLevel.WARN,
    "gave_up": rr.TextLogLevel.ERROR,
}


# ------------------------------------------------------------------------------------- pure conversion


def entity_path(key: str, *fields: str) -> str:
    """The entity path of a key (plus optional field chunks): ``a/b`` -> ``/a/b``."""
    parts = [p for p in key.split("/") if p] + list(fields)
    return "/" + "/".join(rr.escape_entity_path_part(p) for p in parts)


def scalar_entries(key: str, msg: Message) -> list[Entry]:
    """Numeric fields as time series: ``<key>/<field>``; a Metric's value at ``<key>`` itself."""
    if isinstance(msg, Metric):
        return [(entity_path(key), rr.Scalars(msg.value))]
    return [(entity_path(key, name), rr.Scalars(value)) for name, value in msg.scalars().items()]


def array_archetype(array: NDArray) -> Any:
    """uint8 HxW / HxWx{1,3,4} -> :class:`rerun.Image`; anything else -> :class:`rerun.Tensor`."""
    a = array.to_numpy()
    if a.dtype == np.uint8 and (a.ndim == 2 or (a.ndim == 3 and a.shape[2] in (1, 3, 4))) and a.size:
        return rr.Image(a)
    if a.dtype == np.bool_:
        a = a.astype(np.uint8)  # Rerun tensors have no boolean type
    return rr.Tensor(a)


def array_entries(key: str, msg: Message) -> list[Entry]:
    return [
        (entity_path(key, name), array_archetype(value))
        for name, value in msg
        if isinstance(value, NDArray)
    ]


def text_entries(key: str, msg: Message) -> list[Entry]:
    """Text events for stage transitions, lifecycle events, rejections and handler failures."""
    path = entity_path(key)
    if isinstance(msg, StageTransition):
        text = f"stage {msg.previous or '(none)'} -> {msg.stage}: {msg.reason}"
        return [(path, rr.TextLog(text, level=rr.TextLogLevel.INFO))]
    if isinstance(msg, LifecycleEvent):
        text = f"{msg.actor} {msg.kind}" + (f": {msg.detail}" if msg.detail else "")
        return [(path, rr.TextLog(text, level=_LIFECYCLE_LEVELS.get(msg.kind, rr.TextLogLevel.INFO)))]
    if isinstance(msg, Rejected):
        text = (f"{msg.header.source or '?'} rejected a payload on {msg.key} "
                f"from {msg.offending_source or 'unknown source'}: {msg.reason}")
        return [(path, rr.TextLog(text, level=rr.TextLogLevel.WARN))]
    if isinstance(msg, HandlerFailed):
        text = f"{msg.header.source or '?'} handler failed on {msg.key}: {msg.error}"
        return [(path, rr.TextLog(text, level=rr.TextLogLevel.ERROR))]
    return []


def summary_text(msg: Message, limit: int = 300) -> str:
    """``Schema: field=value, ...`` without the header and arrays, cut at ``limit`` characters."""
    fields = ", ".join(
        f"{name}={value!r}" for name, value in msg if name != "header" and not isinstance(value, NDArray)
    )
    text = f"{type(msg).__name__}: {fields}" if fields else type(msg).__name__
    return text if len(text) <= limit else text[: limit - 1] + "…"


def to_entries(key: str, msg: Message) -> list[Entry]:
    """Everything the recorder logs for one message received on ``key``."""
    entries = text_entries(key, msg) + scalar_entries(key, msg) + array_entries(key, msg)
    if not entries:
        entries = [(entity_path(key), rr.TextLog(summary_text(msg), level=rr.TextLogLevel.DEBUG))]
    return entries


def series_style(key: str, msg: Message) -> Entry | None:
    """The static series styling logged once per Metric path: its name and unit."""
    if not isinstance(msg, Metric):
        return None
    label = f"{msg.name} [{msg.unit}]" if msg.unit else msg.name
    return entity_path(key), rr.SeriesLines(names=label)


def recording_path(out_dir: Path, run_id: str) -> Path:
    """``{out_dir}/{run_id}.rrd``, or the first free ``{run_id}.part<N>.rrd`` (N >= 2) if it exists."""
    path = out_dir / f"{run_id}.rrd"
    n = 2
    while path.exists():
        path = out_dir / f"{run_id}.part{n}.rrd"
        n += 1
    return path


def port_is_free(host: str, port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


# ------------------------------------------------------------------------------------------ the actor


class RecorderConfig(ActorConfig):
    run_id: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$", description="names the file and recording")
    out_dir: str = Field("recordings", description="folder of the .rrd files (created if missing)")
    serve: bool = Field(False, description="also serve the recording over gRPC for a live viewer")
    grpc_port: int = Field(9876, ge=1, le=65535)
    grpc_bind: str = Field("127.0.0.1", description="gRPC server interface; 0.0.0.0 for remote viewers")
    application_id: str = "baltazar"
    exclude: tuple[str, ...] = Field((), description="key expressions not to record (e.g. bench/**)")


@register
class Recorder(Actor):
    """Logs every message on the bus to ``{out_dir}/{run_id}.rrd`` (and to a gRPC server if ``serve``)."""

    name = "recorder"
    impl = "default"
    inputs = {"**": "on_any"}
    outputs = ()
    Config = RecorderConfig

    def __init__(
        self, config: RecorderConfig | None = None, *, wall_clock: Callable[[], float] = time.time
    ) -> None:
        super().__init__(config)
        self.cfg: RecorderConfig = self.config  # type: ignore[assignment]
        self.wall_clock = wall_clock
        self.sim_time = 0.0
        self.stream: rr.RecordingStream | None = None
        self.path: Path | None = None
        self.uri: str | None = None
        self.logged = 0
        self._styled: set[str] = set()

    def on_start(self) -> Outputs:
        cfg = self.cfg
        out_dir = Path(cfg.out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        self.path = recording_path(out_dir, cfg.run_id)
        if self.path.name != f"{cfg.run_id}.rrd":
            log.warning("recording %s.rrd exists; this instance writes %s", cfg.run_id, self.path.name)
        stream = rr.RecordingStream(
            cfg.application_id,
            recording_id=cfg.run_id,
            batcher_config=rr.ChunkBatcherConfig(flush_tick=timedelta(seconds=FLUSH_TICK_S)),
        )
        sinks: list[Any] = [rr.FileSink(str(self.path))]
        if cfg.serve:
            if port_is_free(cfg.grpc_bind, cfg.grpc_port):
                server = rr.GrpcServerSink(cfg.grpc_bind, cfg.grpc_port)
                sinks.append(server)
                self.uri = server.uri
            else:
                log.warning("port %s:%d is in use: not serving, recording to %s only",
                            cfg.grpc_bind, cfg.grpc_port, self.path)
        stream.set_sinks(*sinks)
        self.stream = stream
        stream.send_recording_name(cfg.run_id)
        stream.send_property(
            "baltazar",
            rr.AnyValues(run_id=cfg.run_id, file=self.path.name, pid=os.getpid(), host=socket.gethostname()),
        )
        where = f"; live at {self.uri}" if self.uri else ""
        self._log(0.0, [(START_EVENT_PATH, rr.TextLog(f"recording started, run {cfg.run_id}{where}",
                                                      level=rr.TextLogLevel.INFO))])
        log.info("recording run %s to %s%s", cfg.run_id, self.path, where)
        return None

    def on_any(self, key: str, msg: Message) -> Outputs:
        if self.stream is None or any(key_matches(p, key) for p in self.cfg.exclude):
            return None
        style = series_style(key, msg)
        if style is not None and style[0] not in self._styled:
            self._styled.add(style[0])
            self.stream.log(style[0], style[1], static=True)
        self._log(msg.header.sim_time, to_entries(key, msg))
        return None

    def _log(self, sim_time: float, entries: list[Entry]) -> None:
        stream = self.stream
        assert stream is not None
        self.sim_time = max(self.sim_time, sim_time)
        # Timeline state is per thread: set both before every message, whichever thread logs it.
        stream.set_time("sim_time", duration=sim_time)
        stream.set_time("wall_time", timestamp=self.wall_clock())
        for path, archetype in entries:
            stream.log(path, archetype)
        self.logged += 1

    def on_stop(self) -> Outputs:
        stream, self.stream = self.stream, None
        if stream is None:
            return None
        try:
            stream.set_time("sim_time", duration=self.sim_time)
            stream.set_time("wall_time", timestamp=self.wall_clock())
            stream.log(START_EVENT_PATH, rr.TextLog(f"recording stopped, run {self.cfg.run_id}",
                                                    level=rr.TextLogLevel.INFO))
            stream.flush(timeout_sec=10.0)
        except Exception as e:  # noqa: BLE001 - closing must go on; disconnect still writes what it has
            log.warning("recorder flush failed: %r", e)
        finally:
            stream.disconnect()  # closes the file (writes the RRD footer) and stops the gRPC server
        log.info("recording %s closed after %d messages", self.path, self.logged)
        return None
