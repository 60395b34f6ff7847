"""Drive a servo actor against a real :class:`sim.body_sim.BodySim` in this process, without a transport: per tick
the sim's joints and right-eye image go into the actor's frame, the actor's commands into the sim (as the body
actor does: commands of tick k are applied before the step to tick k + 1)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from actors.servo import COMMAND_KEY, Servo, ServoFrame
from schemas.base import Header, Message, NDArray
from schemas.body import EyeImage, JointState, MotorCommand, MotorState
from schemas.servo import EPISODE_KEY, STATUS_KEY, ServoEpisode, ServoStatus
from sim.body_sim import BodySim, BodySimConfig
from sim.robot import HOME

FOVY_DEG = 40.0
"""The servo config's eyes: a narrower lens, as the thesis' 4.5 mm one (the plate fills more pixels)."""


def servo_sim(initial: dict[str, float] | None = None) -> BodySim:
    return BodySim(BodySimConfig(scene="servo", hand_plate=True, demonstrator=False, fovy_deg=FOVY_DEG,
                                 initial=initial or dict(HOME)))


def _header(tick: int) -> Header:
    return Header(sim_time=tick / 30.0, seq=tick + 1, source="body", tick=tick)


def frame_of(sim: BodySim, tick: int, occlude: Callable[[np.ndarray], np.ndarray] | None = None,
             clamped: list[str] | None = None) -> ServoFrame:
    names, q, dq = sim.read_joints()
    pos, target, effort = sim.read_motors()
    motors = MotorState(tick=tick, names=list(sim.motor_names), position=NDArray.from_numpy(pos),
                        target=NDArray.from_numpy(target), effort=NDArray.from_numpy(effort),
                        clamped=list(clamped or []))
    left, right = sim.render_eyes()
    if occlude is not None:
        right = occlude(right.copy())
    fx, fy, cx, cy = sim.intrinsics
    joints = JointState(tick=tick, names=list(names), q=NDArray.from_numpy(q), dq=NDArray.from_numpy(dq))
    eyes = {e: EyeImage(tick=tick, eye=e, rgb=NDArray.from_numpy(img), fx=fx, fy=fy, cx=cx, cy=cy)
            for e, img in (("left", left), ("right", right))}
    return ServoFrame(tick=tick, joints=joints.stamped(_header(tick)), motors=motors.stamped(_header(tick)),
                      left=eyes["left"].stamped(_header(tick)),
                      right=eyes["right"].stamped(_header(tick)))


@dataclass
class Run:
    statuses: list[ServoStatus] = field(default_factory=list)
    episode: ServoEpisode | None = None
    ticks: int = 0
    commands: list[tuple[int, MotorCommand]] = field(default_factory=list)
    clamped: list[str] = field(default_factory=list)  #: what the body would report in the next MotorState
    metrics: dict[str, list[float]] = field(default_factory=dict)  #: key -> values, in order


def drive(actor: Servo, sim: BodySim, ticks: int, *, run: Run | None = None, start_tick: int = 0,
          occlude: Callable[[int, np.ndarray], np.ndarray] | None = None) -> Run:
    """Run ``ticks`` ticks (or until the episode ends); ``occlude(tick, rgb)`` may paint over the right eye."""
    run = run or Run()
    for tick in range(start_tick, start_tick + ticks):
        occ = (lambda img, t=tick: occlude(t, img)) if occlude is not None else None
        out = actor.on_clock(tick, frame_of(sim, tick, occ, run.clamped)) or []
        run.clamped = []
        for key, msg in out:
            if key == COMMAND_KEY:
                assert isinstance(msg, MotorCommand)
                run.clamped = sim.apply_command(msg.mode, msg.names, msg.values)
                run.commands.append((tick, msg))
            elif key == STATUS_KEY:
                run.statuses.append(msg)  # type: ignore[arg-type]
            elif key == EPISODE_KEY:
                run.episode = msg  # type: ignore[assignment]
            elif key.startswith("metrics/"):
                run.metrics.setdefault(key, []).append(msg.value)  # type: ignore[attr-defined]
        sim.step_control()
        run.ticks = tick + 1
        if run.episode is not None:
            break
    return run


def messages(out: list[tuple[str, Message]] | None, key: str) -> list[Message]:
    return [m for k, m in out or [] if k == key]
