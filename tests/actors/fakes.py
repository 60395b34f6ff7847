"""Shared fakes for the body's and the eyes' tests: a wall clock, a simulator without SAPIEN, the body on it, a
lockstep participant that closes the loop, and bus helpers (in-memory transport, no threads, no sleeps)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

import schemas.all  # noqa: F401 - declares every key
from actors.body import Body, BodyConfig
from runtime.actor import Actor, Outputs
from runtime.host import ActorHost
from runtime.lockstep import TickFrame, port
from runtime.memory import MemoryBus
from schemas.base import Header, Message
from schemas.body import JOINTS_KEY, JointState, MotorCommand, command_key
from schemas.runtime import TICK_KEY
from schemas.truth import BodyGeometry, Shape
from schemas.wire import decode, encode


class FakeClock:
    """The host's wall clock [s], moved by hand."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


# ------------------------------------------------------------------------------------------- the bus


def published(bus: MemoryBus, key: str) -> list[Message]:
    return [decode(k, p) for k, p in bus.published if k == key]


def payloads(bus: MemoryBus, key: str) -> list[bytes]:
    return [p for k, p in bus.published if k == key]


def ticks(bus: MemoryBus) -> list[int]:
    return [m.tick for m in published(bus, TICK_KEY)]


def send(bus: MemoryBus, key: str, msg: Message, *, seq: int = 1, source: str = "tester",
         tick: int | None = None, sim_time: float = 0.0) -> None:
    """Publish ``msg`` as ``source`` would (``tick``: the lockstep tick it belongs to, None: an event)."""
    bus.transport().publish(key, encode(msg.stamped(Header(seq=seq, source=source, tick=tick, sim_time=sim_time))))


# ------------------------------------------------------------------------------------------- the simulator


@dataclass(frozen=True)
class FakeSimConfig:
    touch_threshold_n: float
    control_dt: float


class FakeSim:
    """Stands in for :class:`sim.body_sim.BodySim` where the body uses it: the real motors and their limits
    (:data:`sim.robot.MOTOR_LIMITS`), one joint per motor that moves half-way to its target per control tick,
    eye images whose first pixel is the tick (left) and the tick + 1 (right), mod 256.

    ``applied`` lists every ``apply_command`` as (tick, mode, names, values); ``snapshot``/``restore`` carry the
    arrays and the log (a restore needs a fresh sim, like the real one)."""

    def __init__(self, cfg: BodyConfig) -> None:
        from sim.robot import MOTOR_LIMITS, MOTORS, TOUCH_SENSORS

        self.config = FakeSimConfig(touch_threshold_n=cfg.touch_threshold_n, control_dt=cfg.control_dt)
        self.width, self.height = cfg.width, cfg.height
        self.motor_names = list(MOTORS)
        self.motor_index = {m: i for i, m in enumerate(self.motor_names)}
        self.joint_names = list(MOTORS)
        self.sensor_names = list(TOUCH_SENSORS)
        lim = np.array([MOTOR_LIMITS[m] for m in self.motor_names])
        self.lo, self.hi = lim[:, 0], lim[:, 1]
        self.q = np.clip(np.zeros(len(self.motor_names)), self.lo, self.hi)
        self.dq = np.zeros_like(self.q)
        self.target = self.q.copy()
        self.velocity = np.zeros_like(self.q)
        self.tick = 0
        self.sim_time = 0.0
        self.applied: list[tuple[int, str, list[str], list[float]]] = []
        self.restored_from: int | None = None
        self.closed = False
        fy = (self.height / 2.0) / np.tan(np.radians(cfg.fovy_deg) / 2.0)
        self.intrinsics = (float(fy), float(fy), self.width / 2.0, self.height / 2.0)

    def apply_command(self, mode: str, names: list[str], values: list[float]) -> list[str]:
        idx = [self.motor_index[n] for n in names]  # KeyError: nothing applied
        vals = np.asarray(values, dtype=np.float64)
        if not np.all(np.isfinite(vals)):
            raise ValueError("non-finite motor values")
        self.applied.append((self.tick, mode, list(names), [float(v) for v in vals]))
        clamped = []
        for i, v in zip(idx, vals, strict=True):
            if mode == "position":
                self.target[i], self.velocity[i] = min(max(v, self.lo[i]), self.hi[i]), 0.0
                end = v
            else:
                self.velocity[i] = v
                end = self.target[i] + v * self.config.control_dt
            if not self.lo[i] <= end <= self.hi[i]:
                clamped.append(self.motor_names[i])
        return clamped

    def step_control(self) -> None:
        dt = self.config.control_dt
        self.target = np.clip(self.target + self.velocity * dt, self.lo, self.hi)
        self.velocity[:] = 0.0
        q = self.q + 0.5 * (self.target - self.q)
        self.dq, self.q = (q - self.q) / dt, q
        self.tick += 1
        self.sim_time = self.tick * dt

    def read_joints(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        return list(self.joint_names), self.q.copy(), self.dq.copy()

    def read_motors(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.q.copy(), self.target.copy(), 10.0 * (self.target - self.q)

    def read_touch(self) -> np.ndarray:
        return np.zeros(len(self.sensor_names))

    def render_eyes(self) -> tuple[np.ndarray, np.ndarray]:
        left = np.zeros((self.height, self.width, 3), np.uint8)
        right = left.copy()
        left[0, 0, 0], right[0, 0, 0] = self.tick % 256, (self.tick + 1) % 256
        return left, right

    def truth_geometry(self) -> list[BodyGeometry]:
        return [BodyGeometry(name="palm", group="robot", shapes=[Shape(kind="box", size=(0.02, 0.03, 0.01))]),
                BodyGeometry(name="table", group="world", shapes=[Shape(kind="box", size=(0.4, 0.6, 0.02))])]

    def truth_poses(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        pos = np.array([[0.3, 0.0, 0.1 + 0.01 * self.q[self.motor_index["arm_1"]]], [0.4, 0.0, 0.0]])
        return ["palm", "table"], pos, np.tile([1.0, 0.0, 0.0, 0.0], (2, 1))

    def snapshot(self) -> dict[str, Any]:
        return {"format": "fake", "tick": self.tick, "q": self.q.copy(), "dq": self.dq.copy(),
                "target": self.target.copy(), "velocity": self.velocity.copy(),
                "applied": [[t, m, list(n), list(v)] for t, m, n, v in self.applied]}

    def restore(self, snapshot: dict[str, Any]) -> None:
        if snapshot.get("format") != "fake":
            raise ValueError("not a FakeSim snapshot")
        if self.tick != 0 or self.applied:
            raise ValueError("restore needs a fresh sim")
        self.tick = int(snapshot["tick"])
        self.sim_time = self.tick * self.config.control_dt
        for name in ("q", "dq", "target", "velocity"):
            setattr(self, name, np.array(snapshot[name], dtype=np.float64))
        self.applied = [(int(t), str(m), list(n), [float(x) for x in v]) for t, m, n, v in snapshot["applied"]]
        self.restored_from = self.tick

    def close(self) -> None:
        self.closed = True


class FakeBody(Body):
    """The body actor on a :class:`FakeSim` (everything else is the real body)."""

    def make_sim(self, start_tick: int = 0) -> FakeSim:  # type: ignore[override]
        return FakeSim(self.cfg)


def fake_body_host(bus: MemoryBus, wall: FakeClock, **cfg: Any) -> ActorHost:
    """A started host of a :class:`FakeBody` (``checkpoint_path`` goes to the host, the rest to the config)."""
    path = cfg.pop("checkpoint_path", None)
    config = BodyConfig(**{"width": 16, "height": 12, **cfg})
    host = ActorHost(FakeBody(config), bus.transport(), clock=wall, checkpoint_path=path)
    host.start()
    return host


# ------------------------------------------------------------------------------------------- a participant


class CommanderFrame(TickFrame):
    joints: JointState | None = port(JOINTS_KEY)


class Commander(Actor):
    """A lockstep participant closing the loop: at tick k it commands ``arm_1`` to a target that depends on the
    measured ``arm_1`` of tick k and on k (so a body that lost or reordered a command diverges)."""

    name = "commander"
    Frame = CommanderFrame
    outputs = (command_key("commander"),)

    def on_clock(self, tick: int, frame: TickFrame) -> Outputs:
        assert isinstance(frame, CommanderFrame) and frame.joints is not None
        q = frame.joints.q.to_numpy()[frame.joints.names.index("arm_1")]
        return [(command_key(self.name), MotorCommand(names=["arm_1"], values=[0.5 * q + 0.1 * ((-1) ** tick)]))]


def pump(hosts: list[ActorHost], rounds: int) -> None:
    """Drain every host in turn, ``rounds`` times (with one participant: one tick per round)."""
    for _ in range(rounds):
        for h in hosts:
            h.drain()
