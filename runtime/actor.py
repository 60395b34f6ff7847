"""The actor model (Pykka's discipline): declared inputs and outputs, lifecycle hooks, one handler
per input that returns its outputs. An actor imports no transport; a host runs it."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import ClassVar

from pydantic import BaseModel, ConfigDict

from runtime.inbox import Policy
from runtime.lockstep import ClockSettings, TickFrame
from runtime.state import ActorState
from schemas.base import Message

Outputs = Iterable[tuple[str, Message]] | None
"""What a handler returns: ``(key, message)`` pairs; the host stamps headers and publishes."""


class ActorConfig(BaseModel):
    """Base of every actor's config; subclasses declare their own fields next to the actor."""

    model_config = ConfigDict(frozen=True, extra="forbid")


class Actor:
    """Base class. Subclasses set the class attributes and write handlers.

    name: the role (``worker``); impl: the implementation (``double``); inputs: key expression -> handler
    method name, for *event* inputs (models, goals, stage announcements); Frame: the :class:`TickFrame` of
    per-tick inputs the host joins for :meth:`on_clock`; State: the :class:`ActorState` model of what it learns
    (kept in ``self.state``, checkpointed and handed over by the host); outputs: key expressions it may
    publish; queue: per-input-key queue policies (:mod:`runtime.inbox`; default: block at 1024 waiting);
    period_s: if set, the host calls :meth:`on_tick` at that period (wall clock) for sources; Config: its
    pydantic config model.
    """

    name: ClassVar[str]
    impl: ClassVar[str] = "default"
    version: ClassVar[str] = "1"
    inputs: ClassVar[Mapping[str, str]] = {}
    outputs: ClassVar[tuple[str, ...]] = ()
    Frame: ClassVar[type[TickFrame] | None] = None
    State: ClassVar[type[ActorState] | None] = None
    queue: ClassVar[Mapping[str, Policy]] = {}
    period_s: ClassVar[float | None] = None
    frame_timeout_s: float = 30.0
    """Lockstep: how long the host waits for a frame's missing ports after the tick arrived."""
    is_clock: ClassVar[bool] = False
    """True for the one actor that drives the lockstep clock (the body): its host runs the barrier."""
    observer: ClassVar[bool] = False
    """True for actors that watch every key (the recorder): exempt from the tick-frame rule."""
    Config: ClassVar[type[ActorConfig]] = ActorConfig
    checkpoint_on: ClassVar[str] = "message"
    """When the host checkpoints ``state`` besides after every tick: after every handled event ``"message"``, or
    only after ticks (``"clock"``: learners with large state that learn in :meth:`on_clock`)."""

    def __init__(self, config: ActorConfig | None = None) -> None:
        self.config = config if config is not None else self.Config()
        if self.State is not None and not any(f.is_required() for f in self.State.model_fields.values()):
            self.state = self.State()  # an actor whose state needs its config builds it itself

    def on_start(self) -> Outputs:
        return None

    def on_stop(self) -> Outputs:
        return None

    def on_failure(self, error: BaseException, key: str, msg: Message | None) -> Outputs:
        """Called after a handler raised; the message is dropped and the actor keeps running."""
        return None

    def on_tick(self, sim_time: float) -> Outputs:
        return None

    def on_clock(self, tick: int, frame: TickFrame) -> Outputs:
        """Lockstep: called once per clock tick with that tick's frame (every port arrived, or the timeout passed
        and ``frame.missing`` names what did not). A participant's host acknowledges the tick after these
        outputs. The clock actor gets the frame of the tick it published last and returns the next tick's
        outputs."""
        return None

    # ---------------------------------------------------------------- the clock actor only

    def clock_settings(self) -> ClockSettings:
        return ClockSettings()

    def tick_time(self, tick: int) -> float:
        """Sim time [s] of ``tick`` (the clock actor stamps its outputs with it)."""
        return 0.0
