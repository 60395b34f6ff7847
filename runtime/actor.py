"""The actor model (Pykka's discipline): declared inputs and outputs, lifecycle hooks, one handler
per input that returns its outputs. An actor imports no transport; a host runs it."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any, ClassVar

from pydantic import BaseModel, ConfigDict

from schemas.base import Message

Outputs = Iterable[tuple[str, Message]] | None
"""What a handler returns: ``(key, message)`` pairs; the host stamps headers and publishes."""


class ActorConfig(BaseModel):
    """Base of every actor's config; subclasses declare their own fields next to the actor."""

    model_config = ConfigDict(frozen=True, extra="forbid")


class Actor:
    """Base class. Subclasses set the class attributes and write handlers.

    name: the role (``worker``); impl: the implementation (``double``); inputs: key expression ->
    handler method name; outputs: key expressions it may publish; period_s: if set, the host calls
    :meth:`on_tick` at that period (wall clock) for sources; Config: its pydantic config model.
    """

    name: ClassVar[str]
    impl: ClassVar[str] = "default"
    version: ClassVar[str] = "1"
    inputs: ClassVar[Mapping[str, str]] = {}
    outputs: ClassVar[tuple[str, ...]] = ()
    period_s: ClassVar[float | None] = None
    is_clock: ClassVar[bool] = False
    """True for the one actor that drives the lockstep clock (the body): it does not answer ticks."""
    Config: ClassVar[type[ActorConfig]] = ActorConfig
    checkpoint_on: ClassVar[str] = "message"
    """When the host checkpoints: after every handled ``"message"``, or after every answered ``"clock"`` tick
    (for learners with large state that only learn in :meth:`on_clock`: one write per tick, and a crash
    mid-tick loses only inputs not yet learned from)."""

    def __init__(self, config: ActorConfig | None = None) -> None:
        self.config = config if config is not None else self.Config()

    def on_start(self) -> Outputs:
        return None

    def on_stop(self) -> Outputs:
        return None

    def on_failure(self, error: BaseException, key: str, msg: Message | None) -> Outputs:
        """Called after a handler raised; the message is dropped and the actor keeps running."""
        return None

    def on_tick(self, sim_time: float) -> Outputs:
        return None

    def on_clock(self, tick: int) -> Outputs:
        """Lockstep: called once per clock tick, after every input of that tick, when this actor is a
        participant of the current stage; the host acknowledges the tick after these outputs."""
        return None

    def state_dict(self) -> dict[str, Any] | None:
        """JSON-serialisable learned state for checkpoints and swaps; None if stateless."""
        return None

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict` (a checkpoint, or the predecessor during a swap)."""
