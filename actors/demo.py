"""Demo actors that prove the runtime before the robot exists.

``counter`` ticks; ``worker`` answers each tick and publishes a cumulative metric that the demo
stage machine uses to advance; ``echo`` serves the transport benchmark.
"""

from __future__ import annotations

import os

from pydantic import Field

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.registry import register
from runtime.state import ActorState
from schemas.demo import (
    COUNT_KEY,
    IMAGE_ACK_KEY,
    IMAGE_KEY,
    PING_KEY,
    PONG_KEY,
    PROCESSED_KEY,
    Count,
    Image,
    Ping,
    Processed,
)
from schemas.metrics import Metric, metric_key


class CounterConfig(ActorConfig):
    period_s: float = Field(0.05, gt=0.0, description="seconds between ticks (wall clock)")
    sim_dt: float = Field(0.05, gt=0.0, description="simulated seconds per tick")


class CounterState(ActorState):
    value: int = 0


class WorkerState(ActorState):
    handled: int = 0


@register
class Counter(Actor):
    """Source: one :class:`Count` per tick; its count is checkpointed so a restart continues it."""

    name = "counter"
    outputs = (COUNT_KEY,)
    Config = CounterConfig
    State = CounterState
    state: CounterState

    def __init__(self, config: CounterConfig | None = None) -> None:
        super().__init__(config)
        self.period_s = self.config.period_s  # instance attribute read by the host

    @property
    def value(self) -> int:
        return self.state.value

    def on_tick(self, sim_time: float) -> Outputs:
        self.state.value += 1
        return [(COUNT_KEY, Count(value=self.state.value))]


class WorkerConfig(ActorConfig):
    crash_on: int | None = Field(None, description="exit the process on the input with this value (tests)")
    crash_after: int | None = Field(None, description="exit on every input once this many are handled (tests)")
    fail_on: int | None = Field(None, description="raise in the handler for this input value (tests)")


class _Worker(Actor):
    """Handles each :class:`Count`; ``handled`` is learned state that must survive crash and swap."""

    name = "worker"
    inputs = {COUNT_KEY: "on_count"}
    outputs = (PROCESSED_KEY, metric_key("worker", "handled"))
    Config = WorkerConfig
    State = WorkerState
    state: WorkerState

    @property
    def handled(self) -> int:
        return self.state.handled

    def transform(self, value: int) -> float:
        raise TypeError(f"{type(self).__name__} must define transform")

    def on_count(self, msg: Count) -> Outputs:
        if self.config.fail_on is not None and msg.value == self.config.fail_on:
            raise ValueError(f"configured to fail on {msg.value}")
        if msg.value == self.config.crash_on or (
            self.config.crash_after is not None and self.handled >= self.config.crash_after
        ):
            os._exit(3)  # a hard crash, as a segfault in a learner would be: nothing is flushed
        self.state.handled += 1
        return [
            (PROCESSED_KEY, Processed(input_seq=msg.header.seq, input_source=msg.header.source,
                                      value=self.transform(msg.value), impl=self.impl)),
            (metric_key("worker", "handled"), Metric(name="handled", value=self.handled, unit="messages")),
        ]


@register
class DoubleWorker(_Worker):
    impl = "double"

    def transform(self, value: int) -> float:
        return 2.0 * value


@register
class SquareWorker(_Worker):
    impl = "square"

    def transform(self, value: int) -> float:
        return float(value) ** 2


@register
class Echo(Actor):
    """Benchmark peer: returns every ping and acknowledges every image with its sequence number."""

    name = "echo"
    inputs = {PING_KEY: "on_ping", IMAGE_KEY: "on_image"}
    outputs = (PONG_KEY, IMAGE_ACK_KEY)

    def on_ping(self, msg: Ping) -> Outputs:
        return [(PONG_KEY, Ping(t_ns=msg.t_ns, payload=msg.payload))]

    def on_image(self, msg: Image) -> Outputs:
        return [(IMAGE_ACK_KEY, Count(value=msg.header.seq))]
