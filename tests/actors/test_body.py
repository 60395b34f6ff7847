"""The body actor over the in-memory transport: command validation, clamping, the lockstep clock, sim-time
stamps; and ground-truth isolation of every registered actor (no SAPIEN needed for that one)."""

from __future__ import annotations

import logging

import numpy as np
import pytest

import schemas.all  # noqa: F401 - declares every key
from runtime import registry
from runtime.host import ActorHost
from runtime.memory import MemoryBus
from schemas.base import Header, Message
from schemas.body import (
    COMMAND_REJECTED_KEY,
    MOTORS_KEY,
    TICK_KEY,
    CommandRejected,
    MotorCommand,
    MotorState,
    Tick,
    TickAck,
    ack_key,
    command_key,
)
from schemas.registry import KEYS, key_matches
from schemas.supervisor import CURRENT_KEY, StageInfo
from schemas.truth import GEOMETRY_KEY, POSES_KEY, TRUTH_PREFIX
from schemas.wire import _LEN, MAGIC, decode, encode

# ------------------------------------------------------------------------------- ground-truth isolation

TRUTH_READERS = {"recorder", "body"}


def test_only_recorder_body_and_evaluation_actors_subscribe_to_truth() -> None:
    truth_keys = [k for k in KEYS.by_key if k.split("/")[0] == TRUTH_PREFIX] + ["truth/anything/below"]
    assert GEOMETRY_KEY in truth_keys and POSES_KEY in truth_keys
    offenders = []
    for name, impls in registry.catalogue().items():
        if name in TRUTH_READERS or "eval" in name:
            continue
        for impl in impls:
            cls = registry.lookup(name, impl)
            for pattern in cls.inputs:
                # both directions: the input matches a truth key, or lies inside truth/**
                inside = key_matches(f"{TRUTH_PREFIX}/**", pattern)
                if inside or any(key_matches(pattern, k) for k in truth_keys):
                    offenders.append(f"{name}/{impl}: {pattern}")
    assert not offenders, f"actors subscribing to ground truth: {offenders}"
    assert "body" in registry.catalogue()


# ------------------------------------------------------------------------------------------ the actor


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def published(bus: MemoryBus, key: str) -> list[Message]:
    return [decode(k, p) for k, p in bus.published if k == key]


def ticks(bus: MemoryBus) -> list[int]:
    return [m.tick for m in published(bus, TICK_KEY)]


def send(bus: MemoryBus, key: str, msg: Message, seq: int = 1, source: str = "tester") -> None:
    bus.transport().publish(key, encode(msg.stamped(Header(seq=seq, source=source))))


def raw_command(names: list[str], values: list[str], seq: int = 1) -> bytes:
    """A MotorCommand envelope with literal JSON values (NaN, Infinity), as a faulty peer could send."""
    good = MotorCommand(names=names, values=[0.0] * len(names)).stamped(Header(seq=seq, source="tester"))
    body = good.model_dump_json().replace(", ".join(["0.0"] * len(names)).replace(" ", ""), ",".join(values))
    meta = b'{"schema":"%s","v":1,"bufs":[],"body":%s}' % (MotorCommand.schema_name().encode(), body.encode())
    return MAGIC + _LEN.pack(len(meta)) + meta


@pytest.fixture
def rig():
    from actors.body import Body, BodyConfig

    def make(**kw):
        bus = MemoryBus()
        clock = FakeClock()
        cfg = BodyConfig(**{"scene": "grasp", "demonstrator": False, "width": 32, "height": 24, **kw})
        actor = Body(cfg, now=clock)
        host = ActorHost(actor, bus.transport())
        host.start()
        return bus, host, actor, clock

    return make


@pytest.mark.sim
def test_nan_and_inf_commands_are_rejected_whole_with_one_warning(rig, caplog) -> None:
    bus, host, actor, _ = rig(clock="realtime")
    host._tick()
    before = actor.sim.target.copy()
    caplog.set_level(logging.WARNING)
    t = bus.transport()
    for seq, value in enumerate(["NaN", "Infinity", "-Infinity"], start=1):
        caplog.clear()
        t.publish(command_key("tester"), raw_command(["head_pan", "arm_1"], ["0.1", value], seq=seq))
        assert host.drain() == 1
        warnings = [r for r in caplog.records if r.levelname == "WARNING"]
        assert len(warnings) == 1 and "arm_1" in warnings[0].getMessage()
    rejected = published(bus, COMMAND_REJECTED_KEY)
    assert [type(r) for r in rejected] == [CommandRejected] * 3
    assert all("non-finite" in r.reason and r.command_source == "tester" for r in rejected)
    np.testing.assert_array_equal(actor.sim.target, before)  # nothing applied, not even head_pan
    send(bus, command_key("tester"), MotorCommand(names=["head_pan", "nose"], values=[0.1, 0.2]), seq=9)
    host.drain()
    assert "unknown motors nose" in published(bus, COMMAND_REJECTED_KEY)[-1].reason
    np.testing.assert_array_equal(actor.sim.target, before)
    host._tick()  # still alive and ticking
    assert ticks(bus) == [0, 1] and host.counters["handler_errors"] == 0


@pytest.mark.sim
def test_clamped_commands_are_reported_once_and_applied_at_the_limit(rig) -> None:
    bus, host, actor, _ = rig(clock="realtime")
    host._tick()
    command = MotorCommand(names=["head_pan", "m_index", "head_tilt"], values=[5.0, -1.0, 0.1])
    send(bus, command_key("tester"), command)
    host.drain()
    host._tick()
    host._tick()
    states = published(bus, MOTORS_KEY)
    assert [type(s) for s in states] == [MotorState] * 3
    assert [s.clamped for s in states] == [[], ["head_pan", "m_index"], []]
    i = states[1].names.index("head_pan")
    from sim.robot import MOTOR_LIMITS

    assert states[1].target.to_numpy()[i] == pytest.approx(MOTOR_LIMITS["head_pan"][1])
    assert states[1].target.to_numpy()[states[1].names.index("head_tilt")] == pytest.approx(0.1)


@pytest.mark.sim
def test_lockstep_waits_for_stage_then_for_each_ack_and_times_out_with_a_warning(rig, caplog) -> None:
    bus, host, actor, clock = rig(ack_timeout_s=2.0, stage_timeout_s=5.0)
    host._tick()
    assert ticks(bus) == []  # no tick before the stage (and its participants) is known
    send(bus, CURRENT_KEY, StageInfo(stage="s", participants=["learner"]))
    host.drain()
    host._tick()
    assert ticks(bus) == [0]
    assert published(bus, TICK_KEY)[0].participants == ["learner"]
    assert len(published(bus, GEOMETRY_KEY)) == 1  # truth geometry before tick 0
    for _ in range(5):
        clock.t += 0.1
        host._tick()
    assert ticks(bus) == [0]  # waiting for learner's ack of 0
    send(bus, ack_key("other"), TickAck(tick=0), source="other")  # not a participant: ignored
    host.drain()
    host._tick()
    assert ticks(bus) == [0]
    send(bus, command_key("learner"), MotorCommand(names=["head_pan"], values=[0.3]), source="learner")
    send(bus, ack_key("learner"), TickAck(tick=0), source="learner")
    host.drain()
    assert ticks(bus) == [0, 1]  # the ack released tick 1; the command was in before it
    assert actor.sim.target[actor.sim.motor_index["head_pan"]] == pytest.approx(0.3)
    caplog.set_level(logging.WARNING)
    clock.t += 1.9
    host._tick()
    assert ticks(bus) == [0, 1]
    clock.t += 0.2  # past ack_timeout_s: go on without learner, with one warning naming it
    host._tick()
    assert ticks(bus) == [0, 1, 2]
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1 and "learner" in warnings[0] and "tick 1" in warnings[0]
    host._tick()  # learner lags: not waited for until it acknowledges a current tick
    assert ticks(bus) == [0, 1, 2, 3]
    send(bus, ack_key("learner"), TickAck(tick=1), seq=2, source="learner")  # a late ack of 1: still behind
    host.drain()
    host._tick()
    assert ticks(bus) == [0, 1, 2, 3, 4]
    send(bus, ack_key("learner"), TickAck(tick=4), seq=3, source="learner")  # caught up
    host.drain()
    host._tick()
    assert ticks(bus) == [0, 1, 2, 3, 4, 5]
    clock.t += 1.0
    host._tick()
    assert ticks(bus) == [0, 1, 2, 3, 4, 5]  # waited for again
    send(bus, ack_key("learner"), TickAck(tick=5), seq=4, source="learner")
    host.drain()
    assert ticks(bus)[-1] == 6
    # sim time stamps: tick k at k * control period
    dt = actor.cfg.control_dt
    assert [t.header.sim_time for t in published(bus, TICK_KEY)] == pytest.approx([k * dt for k in range(7)])
    assert all(isinstance(t, Tick) for t in published(bus, TICK_KEY))
    # a new StageInfo (say, a restarted recorder came alive) republishes the geometry
    send(bus, CURRENT_KEY, StageInfo(stage="s2", participants=[]), seq=2)
    host.drain()
    assert len(published(bus, GEOMETRY_KEY)) == 2
    host._tick()  # no participants: free running
    host._tick()
    assert ticks(bus)[-2:] == [7, 8]


@pytest.mark.sim
def test_a_participant_that_starts_late_gets_the_pending_tick_and_tick_0_waits_for_it(rig, caplog) -> None:
    bus, host, actor, clock = rig(ack_timeout_s=2.0, start_timeout_s=30.0)
    send(bus, CURRENT_KEY, StageInfo(stage="s", participants=["early", "late"]))
    host.drain()
    host._tick()
    send(bus, ack_key("early"), TickAck(tick=0), source="early")
    host.drain()
    clock.t += 10.0  # beyond ack_timeout_s, within start_timeout_s: actors may still be starting
    host._tick()
    assert ticks(bus) == [0]
    # "late" comes alive; the supervisor announces the stage again: the pending tick is repeated for it alone
    send(bus, CURRENT_KEY, StageInfo(stage="s", participants=["early", "late"]), seq=2)
    host.drain()
    repeated = published(bus, TICK_KEY)
    assert [(t.tick, t.participants) for t in repeated] == [(0, ["early", "late"]), (0, ["late"])]
    send(bus, ack_key("late"), TickAck(tick=0), source="late")
    host.drain()
    assert ticks(bus) == [0, 0, 1]


@pytest.mark.sim
def test_lockstep_without_a_stage_starts_after_the_stage_timeout(rig, caplog) -> None:
    bus, host, actor, clock = rig(stage_timeout_s=1.0)
    caplog.set_level(logging.WARNING)
    host._tick()
    assert ticks(bus) == []
    clock.t += 1.5
    host._tick()
    host._tick()
    assert ticks(bus) == [0, 1]
    assert any("supervisor/current" in r.getMessage() for r in caplog.records if r.levelname == "WARNING")


@pytest.mark.sim
def test_each_tick_publishes_every_sensor_then_the_tick(rig) -> None:
    bus, host, actor, clock = rig(clock="realtime")
    host._tick()
    keys = [k for k, _ in bus.published if not k.startswith("rt/")]
    assert keys == ["truth/geometry", "body/joints", "body/motors", "body/eyes/left", "body/eyes/right",
                    "body/touch", "truth/poses", "clock/tick"]
    left = decode("body/eyes/left", dict(bus.published)["body/eyes/left"])
    assert left.rgb.to_numpy().shape == (24, 32, 3) and left.rgb.dtype == "|u1"


def test_demo_motion_interpolates_and_loops() -> None:
    from actors.body import Keyframe, _interpolate

    motion = (Keyframe(t=0.0, targets={"a": 0.0, "b": 1.0}), Keyframe(t=2.0, targets={"a": 1.0}),
              Keyframe(t=4.0, targets={"a": 0.0, "b": 1.0}))
    assert _interpolate(motion, 1.0) == pytest.approx({"a": 0.5, "b": 1.0})
    assert _interpolate(motion, 5.0) == pytest.approx({"a": 0.5, "b": 1.0})  # looped
    from actors.body import DEFAULT_MOTION
    from sim.robot import MOTORS

    assert {m for k in DEFAULT_MOTION for m in k.targets} <= set(MOTORS)


def test_config_refuses_a_motion_naming_unknown_motors() -> None:
    from pydantic import ValidationError

    from actors.body import BodyConfig

    with pytest.raises(ValidationError, match="unknown motors"):
        BodyConfig(motion=[{"t": 0.0, "targets": {"elbow": 1.0}}])
    with pytest.raises(ValidationError, match="time order"):
        BodyConfig(motion=[{"t": 1.0, "targets": {"arm_1": 0.0}}, {"t": 0.5, "targets": {"arm_1": 0.1}}])
    with pytest.raises(ValidationError, match="no such file"):
        BodyConfig(scene="no_such_scene")
    with pytest.raises(ValidationError, match="no such file"):
        BodyConfig(demo_script="no_such_demo")


# ----------------------------------------------------------------------------- end to end (real processes)


@pytest.mark.integration
@pytest.mark.sim
def test_baltazar_run_body_config_records_both_eyes(tmp_path) -> None:
    """`baltazar run` with the shipped body config (smaller images, a few seconds): the body moves, the
    recording verifies and holds both eyes' images and the 3D scene."""
    import re
    import subprocess
    import sys
    import tomllib
    from pathlib import Path

    from tests.supervisor.conftest import free_port

    repo = Path(__file__).resolve().parents[2]
    rerun_cli = Path(sys.executable).with_name("rerun")
    shipped = (repo / "supervisor" / "configs" / "body.toml").read_text()
    cfg = tomllib.loads(shipped)
    assert cfg["actors"]["body"]["config"]["demo_motion"] is True
    assert cfg["actors"]["body"]["config"]["clock"] == "lockstep"
    text = (shipped.replace('out_dir = "recordings"', f'out_dir = "{tmp_path}"')
            .replace("port = 7447", f"port = {free_port()}")
            .replace("width = 320", "width = 80").replace("height = 240", "height = 60"))
    config = tmp_path / "body.toml"
    config.write_text(text)
    cmd = [sys.executable, "-m", "supervisor.cli", "run", "--config", str(config), "--duration", "8",
           "--run-id", "bodyrun"]
    r = subprocess.run(cmd, cwd=repo, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    rrd = tmp_path / "bodyrun.rrd"
    verify = subprocess.run([str(rerun_cli), "rrd", "verify", str(rrd)], capture_output=True, text=True,
                            timeout=60)
    assert verify.returncode == 0, verify.stderr
    printed = subprocess.run([str(rerun_cli), "rrd", "print", str(rrd)], capture_output=True, text=True,
                             timeout=60).stdout
    for entity in ("/body/eyes/left/rgb", "/body/eyes/right/rgb", "/body/joints/arm_1/q",
                   "/body/touch/index"):
        assert f" - {entity} - " in printed, entity
    assert " - /world/robot/" in printed and " - /world/demonstrator/" in printed
    log_text = next((tmp_path / "bodyrun" / "logs").glob("body*.log")).read_text()
    ticks = int(re.search(r"stopped at tick (\d+)", log_text).group(1))
    assert ticks > 10
