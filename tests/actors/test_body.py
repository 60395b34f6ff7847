"""The body actor and its host's lockstep clock over the in-memory transport: command validation, clamping and
order, the barrier (acks, lagging participants, timeouts), replays, sim-time stamps, restarts from a checkpoint;
and ground-truth isolation of every registered actor.

Most tests run the real :class:`~actors.body.Body` on :class:`~tests.actors.fakes.FakeSim` (no SAPIEN); the
``sim`` ones run it on the real simulator."""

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
    EYE_KEYS,
    JOINTS_KEY,
    MOTORS_KEY,
    TOUCH_KEY,
    CommandRejected,
    MotorCommand,
    MotorState,
    command_key,
)
from schemas.registry import KEYS, key_matches
from schemas.runtime import ACK_KEY, TICK_KEY, Tick, TickAck, ack_key
from schemas.supervisor import CURRENT_KEY, StageInfo
from schemas.truth import GEOMETRY_KEY, POSES_KEY, TRUTH_PREFIX
from schemas.wire import _LEN, MAGIC, decode
from tests.actors.fakes import (
    Commander,
    FakeBody,
    FakeClock,
    FakeSim,
    fake_body_host,
    payloads,
    published,
    pump,
    send,
    ticks,
)

SENSOR_KEYS = (JOINTS_KEY, MOTORS_KEY, EYE_KEYS["left"], EYE_KEYS["right"], TOUCH_KEY, POSES_KEY)

# ------------------------------------------------------------------------------- ground-truth isolation

TRUTH_READERS = {"recorder", "body"}


def truth_offenders(classes: dict[str, type]) -> list[str]:
    """The event inputs and per-tick frame ports of ``classes`` (label -> actor class) that see ground truth."""
    truth_keys = [k for k in KEYS.by_key if k.split("/")[0] == TRUTH_PREFIX] + ["truth/anything/below"]
    assert GEOMETRY_KEY in truth_keys and POSES_KEY in truth_keys
    offenders = []
    for label, cls in classes.items():
        ports = [p.key for p in cls.Frame.ports.values()] if cls.Frame is not None else []
        for pattern in [*cls.inputs, *ports]:
            # both directions: the input matches a truth key, or lies inside truth/**
            inside = key_matches(f"{TRUTH_PREFIX}/**", pattern)
            if inside or any(key_matches(pattern, k) for k in truth_keys):
                offenders.append(f"{label}: {pattern}")
    return offenders


def test_only_recorder_body_and_evaluation_actors_subscribe_to_truth() -> None:
    classes = {f"{name}/{impl}": registry.lookup(name, impl) for name, impls in registry.catalogue().items()
               if name not in TRUTH_READERS and "eval" not in name for impl in impls}
    assert truth_offenders(classes) == [], "actors subscribing to ground truth"
    assert "body" in registry.catalogue() and any(c.Frame is not None for c in classes.values())


def test_the_isolation_check_sees_truth_in_a_frame_port_and_in_an_event_input() -> None:
    from runtime.actor import Actor
    from runtime.lockstep import TickFrame, port
    from schemas.truth import Poses

    class Peeking(TickFrame):
        poses: Poses | None = port(POSES_KEY)

    class FramePeeker(Actor):
        name = "peeker"
        Frame = Peeking

    class EventPeeker(Actor):
        name = "peeker"
        inputs = {"truth/**": "on_truth"}

    assert truth_offenders({"a": FramePeeker, "b": EventPeeker}) == [f"a: {POSES_KEY}", "b: truth/**"]


# ------------------------------------------------------------------------------------------ the rig


def raw_command(names: list[str], values: list[str], *, source: str, tick: int, seq: int | None = None) -> bytes:
    """A MotorCommand envelope with literal JSON values (NaN, Infinity), as a faulty peer could send."""
    good = MotorCommand(names=names, values=[0.0] * len(names)).stamped(
        Header(seq=seq if seq is not None else tick + 1, source=source, tick=tick))
    zeros = '"values":[' + ",".join(["0.0"] * len(names)) + "]"
    assert good.model_dump_json().count(zeros) == 1
    body = good.model_dump_json().replace(zeros, '"values":[' + ",".join(values) + "]")
    meta = b'{"schema":"%s","v":1,"bufs":[],"body":%s}' % (MotorCommand.schema_name().encode(), body.encode())
    return MAGIC + _LEN.pack(len(meta)) + meta


class Rig:
    """A started host of the body on a fake sim, its bus and its wall clock; ``tester`` plays the participants."""

    def __init__(self, **cfg) -> None:
        self.bus, self.clock = MemoryBus(), FakeClock()
        self.host = fake_body_host(self.bus, self.clock, **cfg)
        self.actor = self.host.actor
        self.seq: dict[tuple[str, str], int] = {}
        self.stages = 0

    @property
    def sim(self):
        return self.actor.sim

    def target(self, motor: str) -> float:
        return float(self.sim.target[self.sim.motor_index[motor]])

    def send(self, key: str, msg: Message, source: str = "tester", tick: int | None = None) -> None:
        seq = self.seq[(key, source)] = self.seq.get((key, source), 0) + 1
        send(self.bus, key, msg, seq=seq, source=source, tick=tick)

    def stage(self, participants: list[str], name: str = "s") -> None:
        """The supervisor announces the stage (again, when an actor came alive)."""
        self.send(CURRENT_KEY, StageInfo(stage=name, participants=participants), source="supervisor")
        self.host.drain()

    def command(self, tick: int | None, source: str = "tester", **targets: float) -> None:
        self.send(f"body/command/{source}", MotorCommand(names=list(targets), values=list(targets.values())),
                  source=source, tick=tick)

    def ack(self, tick: int, who: str = "tester") -> None:
        self.send(ack_key(who), TickAck(tick=tick), source=who, tick=tick)

    def answer(self, tick: int, who: str = "tester") -> None:
        """Acknowledge ``tick`` and let the host go on."""
        self.ack(tick, who)
        self.host.drain()

    def out(self, key: str) -> list[Message]:
        return published(self.bus, key)


@pytest.fixture
def rig():
    rigs: list[Rig] = []

    def make(**cfg) -> Rig:
        rigs.append(Rig(**cfg))
        return rigs[-1]

    yield make
    for r in rigs:
        r.host.stop()


def warnings_of(caplog, logger: str) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.levelname == "WARNING" and r.name == logger]


# ------------------------------------------------------------------------------------------ one tick


def body_keys(bus: MemoryBus) -> list[str]:
    """The keys the body published, in order (not the tester's acks, not the runtime's status keys)."""
    return [k for k, _ in bus.published if not k.startswith(("rt/", CURRENT_KEY, "clock/ack/"))]


def test_each_tick_publishes_every_sensor_then_the_tick_all_stamped_with_it(rig) -> None:
    r = rig()
    r.stage(["tester"])
    assert body_keys(r.bus) == [GEOMETRY_KEY, *SENSOR_KEYS, TICK_KEY]
    r.answer(0)
    keys = body_keys(r.bus)
    assert keys[len(SENSOR_KEYS) + 2:] == [*SENSOR_KEYS, TICK_KEY]  # the geometry only before tick 0
    dt = r.actor.cfg.control_dt
    for k in (0, 1):
        msgs = [m for key in (*SENSOR_KEYS, TICK_KEY) for m in r.out(key) if m.header.tick == k]
        assert len(msgs) == len(SENSOR_KEYS) + 1
        assert all(m.header.sim_time == pytest.approx(k * dt) and m.tick == k for m in msgs)
    left = r.out(EYE_KEYS["left"])[1]
    assert left.rgb.to_numpy().shape == (12, 16, 3) and left.rgb.dtype == "|u1" and left.rgb.to_numpy()[0, 0, 0] == 1
    held, now = r.actor.state.sim, r.sim.snapshot()  # the State holds the sim's snapshot of tick 1
    assert held["tick"] == now["tick"] == 1 and set(held) == set(now)
    np.testing.assert_array_equal(held["q"], now["q"])


# ------------------------------------------------------------------------------------------ commands


def test_bad_commands_are_refused_whole_one_warning_each_and_one_rejection_per_tick(rig, caplog) -> None:
    r = rig()
    r.stage(["tester"])
    before = r.sim.target.copy()
    caplog.set_level(logging.WARNING)
    t = r.bus.transport()
    t.publish("body/command/a", raw_command(["head_pan", "arm_1"], ["0.1", "NaN"], source="a", tick=0))
    t.publish("body/command/b", raw_command(["head_pan", "arm_1"], ["0.1", "Infinity"], source="b", tick=0))
    r.command(0, source="c", head_pan=0.2, nose=0.2)
    r.command(0, source="d", arm_2=0.1)  # a good one in the same tick
    r.answer(0)
    assert ticks(r.bus) == [0, 1] and r.host.counters["rejected"] == 0
    (rejected,) = r.out(COMMAND_REJECTED_KEY)
    assert isinstance(rejected, CommandRejected) and rejected.header.tick == 1
    assert rejected.command_source == "a,b,c"  # sender order
    assert rejected.reason.count("non-finite values for arm_1") == 2 and "unknown motors nose" in rejected.reason
    warnings = warnings_of(caplog, "baltazar.body")
    assert len(warnings) == 3 and [w.split(" from ")[1][0] for w in warnings] == ["a", "b", "c"]
    expected = before.copy()
    expected[r.sim.motor_index["arm_2"]] = 0.1
    np.testing.assert_array_equal(r.sim.target, expected)  # nothing of a, b, c applied, not even head_pan
    assert r.actor.state.rejected == 3
    t.publish("body/command/a", raw_command(["arm_1"], ["-Infinity"], source="a", tick=1))
    r.answer(1)
    assert [x.command_source for x in r.out(COMMAND_REJECTED_KEY)] == ["a,b,c", "a"]
    r.answer(2)  # a tick without a bad command: no rejection
    assert ticks(r.bus) == [0, 1, 2, 3] and len(r.out(COMMAND_REJECTED_KEY)) == 2
    assert r.host.counters["handler_errors"] == 0


def test_clamped_commands_are_reported_once_and_applied_at_the_limit(rig) -> None:
    from sim.robot import MOTOR_LIMITS

    r = rig()
    r.stage(["tester"])
    r.command(0, head_pan=5.0, m_index=-1.0, head_tilt=0.1)
    r.answer(0)
    r.answer(1)
    states = r.out(MOTORS_KEY)
    assert [type(s) for s in states] == [MotorState] * 3
    assert [s.clamped for s in states] == [[], ["head_pan", "m_index"], []]
    target = dict(zip(states[1].names, states[1].target.to_numpy(), strict=True))
    assert target["head_pan"] == pytest.approx(MOTOR_LIMITS["head_pan"][1])
    assert target["m_index"] == pytest.approx(MOTOR_LIMITS["m_index"][0])
    assert target["head_tilt"] == pytest.approx(0.1)
    assert r.out(COMMAND_REJECTED_KEY) == []  # clamped is applied, not refused


@pytest.mark.parametrize("arrival", [("alpha", "zeta"), ("zeta", "alpha")])
def test_commands_of_one_tick_are_applied_in_sender_order_whatever_the_arrival_order(rig, arrival) -> None:
    r = rig()
    r.stage(["tester"])
    values = {"alpha": {"head_pan": -0.2, "arm_1": 0.1}, "zeta": {"head_pan": 0.3}}
    for source in arrival:
        r.command(0, source=source, **values[source])
    r.answer(0)
    assert [(t, names) for t, _, names, _ in r.sim.applied] == [(0, ["head_pan", "arm_1"]), (0, ["head_pan"])]
    assert r.target("head_pan") == pytest.approx(0.3) and r.target("arm_1") == pytest.approx(0.1)  # zeta's last


def test_a_command_of_tick_k_acts_on_the_step_to_k_plus_1(rig) -> None:
    r = rig()
    r.stage(["tester"])
    r.answer(0)
    assert ticks(r.bus) == [0, 1]
    r.command(1, head_pan=0.4)
    r.command(2, source="early", arm_1=0.3)  # stamped with a tick not yet published: waits for it
    r.host.drain()
    assert r.target("head_pan") == 0.0 and r.sim.applied == []  # nothing before the ack releases the step
    r.answer(1)
    assert r.sim.applied == [(1, "position", ["head_pan"], [0.4])]  # applied at tick 1, before the step to 2
    joints = {m.tick: dict(zip(m.names, m.q.to_numpy(), strict=True)) for m in r.out(JOINTS_KEY)}
    assert joints[1]["head_pan"] == 0.0 and joints[2]["head_pan"] == pytest.approx(0.2)  # half-way in one step
    assert r.out(MOTORS_KEY)[-1].target.to_numpy()[r.sim.motor_index["head_pan"]] == pytest.approx(0.4)
    r.command(0, source="stale", head_tilt=0.1)  # of a tick already stepped from: acts on the next step
    r.command(None, source="event", arm_2=0.2)  # an event sender's command: on the next step too
    r.answer(2)
    assert [(t, names) for t, _, names, _ in r.sim.applied[1:]] == [(2, ["arm_1"]), (2, ["arm_2"]), (2, ["head_tilt"])]


# ------------------------------------------------------------------------------------------ the barrier


def test_lockstep_waits_for_the_stage_then_for_each_ack_and_times_out_with_a_warning(rig, caplog) -> None:
    r = rig(ack_timeout_s=2.0, stage_timeout_s=5.0)
    r.host.drain()
    assert ticks(r.bus) == []  # no tick before the stage (and its participants) is known
    r.stage(["learner"])
    assert ticks(r.bus) == [0]
    assert r.out(TICK_KEY)[0].participants == ["learner"] and not r.out(TICK_KEY)[0].replay
    assert len(r.out(GEOMETRY_KEY)) == 1  # truth geometry before tick 0
    for _ in range(5):
        r.clock.t += 0.1
        r.host.drain()
    assert ticks(r.bus) == [0]  # waiting for learner's ack of 0
    r.answer(0, who="other")  # not a participant: ignored
    assert ticks(r.bus) == [0]
    r.command(0, source="learner", head_pan=0.3)
    r.answer(0, who="learner")
    assert ticks(r.bus) == [0, 1]  # the ack released tick 1; the command was in before it
    assert r.target("head_pan") == pytest.approx(0.3)
    caplog.set_level(logging.WARNING)
    r.clock.t += 1.9
    r.host.drain()
    assert ticks(r.bus) == [0, 1]
    r.clock.t += 0.2  # past ack_timeout_s: go on without learner, with one warning naming it
    r.host.drain()
    assert ticks(r.bus) == [0, 1, 2]
    warnings = warnings_of(caplog, "baltazar.lockstep")
    assert len(warnings) == 1 and "learner" in warnings[0] and "tick 1" in warnings[0]
    assert r.host.barrier.timeouts == 1 and r.host.barrier.lagging == {"learner"}
    r.host.drain()  # learner lags: not waited for until it acknowledges a current tick
    assert ticks(r.bus) == [0, 1, 2, 3]
    r.answer(1, who="learner")  # a late ack of 1: still behind, still not waited for
    assert ticks(r.bus)[-1] > 3 and r.host.barrier.lagging == {"learner"}
    k = ticks(r.bus)[-1]
    r.answer(k, who="learner")  # caught up: released k + 1, and is waited for again
    assert ticks(r.bus)[-1] == k + 1 and r.host.barrier.lagging == set()
    r.clock.t += 1.0
    r.host.drain()
    assert ticks(r.bus)[-1] == k + 1
    r.answer(k + 1, who="learner")
    assert ticks(r.bus)[-1] == k + 2
    assert len(warnings_of(caplog, "baltazar.lockstep")) == 1
    # sim-time stamps: tick k at k * control period, header.tick = k
    dt = r.actor.cfg.control_dt
    assert ticks(r.bus) == list(range(k + 3))
    assert all(isinstance(t, Tick) for t in r.out(TICK_KEY))
    assert [t.header.sim_time for t in r.out(TICK_KEY)] == pytest.approx([j * dt for j in range(k + 3)])
    assert [t.header.tick for t in r.out(TICK_KEY)] == list(range(k + 3))
    assert [m.header.tick for m in r.out(JOINTS_KEY)] == list(range(k + 3))
    # a new StageInfo (say, a restarted recorder came alive) republishes the geometry
    r.stage([], name="s2")
    assert len(r.out(GEOMETRY_KEY)) == 2
    n = len(ticks(r.bus))
    r.host.drain()  # no participants: free running, a tick per pass of the loop
    r.host.drain()
    assert len(ticks(r.bus)) >= n + 2 and ticks(r.bus) == list(range(len(ticks(r.bus))))


def test_a_participant_that_starts_late_gets_the_pending_tick_replayed_and_tick_0_waits_for_it(rig) -> None:
    r = rig(ack_timeout_s=2.0, start_timeout_s=30.0)
    r.stage(["early", "late"])
    r.answer(0, who="early")
    r.clock.t += 10.0  # beyond ack_timeout_s, within start_timeout_s: actors may still be starting
    r.host.drain()
    assert ticks(r.bus) == [0]
    first = {key: payloads(r.bus, key) for key in SENSOR_KEYS}
    # "late" comes alive; the supervisor announces the stage again: the pending tick is repeated for it alone,
    # after the body's outputs of that tick, byte for byte (receivers that have them drop them by header.tick)
    r.stage(["early", "late"])
    assert [(t.tick, t.participants, t.replay) for t in r.out(TICK_KEY)] == [
        (0, ["early", "late"], False), (0, ["late"], True)]
    for key in SENSOR_KEYS:
        assert payloads(r.bus, key) == first[key] * 2, key
    last_sensor = max(i for i, (k, _) in enumerate(r.bus.published) if k in SENSOR_KEYS)
    assert r.bus.published[last_sensor + 1][0] == TICK_KEY  # the replayed outputs precede the replayed tick
    r.answer(0, who="late")
    assert ticks(r.bus) == [0, 0, 1]
    assert r.host.barrier.timeouts == 0


def test_tick_0_gives_up_on_a_silent_participant_after_the_start_timeout(rig, caplog) -> None:
    r = rig(ack_timeout_s=2.0, start_timeout_s=30.0)
    r.stage(["early", "never"])
    r.answer(0, who="early")
    caplog.set_level(logging.WARNING)
    r.clock.t += 30.5
    r.host.drain()
    assert ticks(r.bus) == [0, 1] and r.host.barrier.lagging == {"never"}
    assert "never" in warnings_of(caplog, "baltazar.lockstep")[0]
    r.answer(1, who="early")
    assert ticks(r.bus) == [0, 1, 2]  # only early is waited for now


def test_lockstep_without_a_stage_starts_after_the_stage_timeout(rig, caplog) -> None:
    r = rig(stage_timeout_s=1.0)
    caplog.set_level(logging.WARNING)
    r.host.drain()
    assert ticks(r.bus) == []
    r.clock.t += 1.5
    r.host.drain()
    assert ticks(r.bus) == [0]
    assert r.out(TICK_KEY)[0].participants == []
    r.host.drain()
    assert ticks(r.bus) == [0, 1]
    assert any("no stage announced" in w for w in warnings_of(caplog, "baltazar.lockstep"))


def test_the_realtime_clock_steps_once_per_period_and_ignores_acks(rig) -> None:
    r = rig(clock="realtime")
    r.stage(["tester"])
    assert ticks(r.bus) == [0]
    r.host.drain()
    assert ticks(r.bus) == [0]  # no wall time passed
    r.command(None, head_pan=0.2)  # realtime: whatever arrives acts on the next step
    r.clock.t += r.actor.cfg.control_dt
    r.host.drain()
    assert ticks(r.bus) == [0, 1] and r.target("head_pan") == pytest.approx(0.2)  # without an ack


# ------------------------------------------------------------------------------------------ restarts


def closed_loop(bus: MemoryBus, clock: FakeClock, **cfg) -> tuple[ActorHost, ActorHost]:
    body = fake_body_host(bus, clock, **cfg)
    commander = ActorHost(Commander(), bus.transport(), clock=clock)
    commander.start()
    return body, commander


def joints_by_tick(bus: MemoryBus) -> dict[int, bytes]:
    """Tick -> the joint vector's bytes (the first message of each tick: replays repeat it)."""
    out: dict[int, bytes] = {}
    for m in published(bus, JOINTS_KEY):
        out.setdefault(m.tick, m.q.data)
    return out


def test_the_closed_loop_runs_one_tick_per_round(rig) -> None:
    bus, clock = MemoryBus(), FakeClock()
    body, commander = closed_loop(bus, clock)
    send(bus, CURRENT_KEY, StageInfo(stage="s", participants=["commander"]), source="supervisor")
    pump([body, commander], 6)
    assert ticks(bus) == list(range(6))
    assert [c.header.tick for c in published(bus, "body/command/commander")] == list(range(6))
    assert [a.tick for a in published(bus, ack_key("commander"))] == list(range(6))
    assert len(body.actor.sim.applied) == 5  # the commands of ticks 0..4, each on its next step


def test_a_restarted_body_replays_its_last_tick_once_the_stage_is_announced_and_goes_on_exactly(tmp_path) -> None:
    clock = FakeClock()
    stage = StageInfo(stage="s", participants=["commander"])
    # the reference: the same loop, uninterrupted
    ref = MemoryBus()
    body, commander = closed_loop(ref, clock)
    send(ref, CURRENT_KEY, stage, source="supervisor")
    pump([body, commander], 9)
    expected = joints_by_tick(ref)
    assert len(expected) == 9 and len(set(expected.values())) == 9  # every tick moved the arm

    bus, path = MemoryBus(), tmp_path / "body.npz"
    body, commander = closed_loop(bus, clock, checkpoint_path=path)
    send(bus, CURRENT_KEY, stage, source="supervisor")
    pump([body, commander], 4)
    assert ticks(bus) == [0, 1, 2, 3]  # tick 3 published, the commander's answer queued at the dead body
    body.transport.close()  # killed: no clean stop, the checkpoint of tick 3 is what survives
    n = len(bus.published)

    again = fake_body_host(bus, clock, checkpoint_path=path)
    assert again.actor.sim.restored_from == 3 and again.actor.tick == 3 and again.last_tick == 3
    assert again.actor.state.sim["tick"] == 3
    pump([again, commander], 2)
    assert [k for k, _ in bus.published[n:] if k == TICK_KEY] == []  # no tick before the stage is known
    send(bus, CURRENT_KEY, stage, seq=2, source="supervisor")
    again.drain()
    replayed = published(bus, TICK_KEY)[4]
    assert (replayed.tick, replayed.participants, replayed.replay) == (3, ["commander"], True)
    pump([again, commander], 6)
    got = joints_by_tick(bus)
    assert ticks(bus) == [0, 1, 2, 3, 3, *range(4, 9)]
    assert got == expected  # same joints at every tick: no command lost, none applied twice
    # numbering went on from the checkpoint; the replayed ticks 2 and 3 are the same messages again
    assert {(m.tick, m.header.seq) for m in published(bus, JOINTS_KEY)} == {(k, k + 1) for k in range(9)}


def test_a_body_restarted_cleanly_while_waiting_goes_on_when_the_participants_answer_the_replay(tmp_path) -> None:
    """Stopped cleanly (the supervisor restarts it) while waiting for a slow participant, after the commander's
    command and ack of the pending tick 3 came in: on the replay of tick 3 the commander acknowledges again and
    republishes its command, and the restarted body must take both (it has not seen them) and step to tick 4
    with that command, without waiting for a timeout."""
    clock = FakeClock()
    ref = MemoryBus()
    body, commander = closed_loop(ref, clock)
    send(ref, CURRENT_KEY, StageInfo(stage="s", participants=["commander"]), source="supervisor")
    pump([body, commander], 6)
    expected = joints_by_tick(ref)

    bus, path = MemoryBus(), tmp_path / "body.npz"
    stage = StageInfo(stage="s", participants=["commander", "slow"])
    body, commander = closed_loop(bus, clock, checkpoint_path=path)
    send(bus, CURRENT_KEY, stage, source="supervisor")
    for k in range(4):
        pump([body, commander], 1)
        if k < 3:
            send(bus, ack_key("slow"), TickAck(tick=k), seq=k + 1, source="slow", tick=k)
    body.drain()  # the commander's command and ack of tick 3 are in; "slow" has not answered tick 3
    assert ticks(bus) == [0, 1, 2, 3] and body.barrier.missing() == ["slow"]
    body.stop()
    again = fake_body_host(bus, clock, checkpoint_path=path)
    send(bus, CURRENT_KEY, stage, seq=2, source="supervisor")
    again.drain()
    assert published(bus, TICK_KEY)[-1].replay
    commander.drain()  # the replayed tick 3: the commander republishes its command of tick 3 and acks again
    send(bus, ack_key("slow"), TickAck(tick=3), seq=4, source="slow", tick=3)
    again.drain()
    assert again.barrier.acks.get("commander") == 3, "the commander's ack of the replayed tick was dropped"
    assert ticks(bus)[-1] == 4
    assert joints_by_tick(bus)[4] == expected[4], "the command of tick 3 was lost across the restart"


class PulsingCommander(Commander):
    """Servoing: a velocity command for ``arm_1`` on even ticks, silence (the target holds) on odd ones."""

    def on_clock(self, tick: int, frame) -> list | None:
        if tick % 2:
            return None
        return [(command_key(self.name), MotorCommand(mode="velocity", names=["arm_1"], values=[0.6]))]


def test_a_replayed_tick_applies_no_command_twice() -> None:
    """The body repeats the pending tick 3 for a participant that came alive; every host that handled it
    republishes its outputs of ticks 2 and 3 (the commander: its velocity command of tick 2). The body has
    applied that command already (on the step to tick 3): it must not apply it again on the step to tick 4."""

    def run(reannounce: bool) -> tuple[MemoryBus, ActorHost]:
        bus, clock = MemoryBus(), FakeClock()
        body = fake_body_host(bus, clock)
        commander = ActorHost(PulsingCommander(), bus.transport(), clock=clock)
        commander.start()
        stage = StageInfo(stage="s", participants=["commander", "newcomer"])
        send(bus, CURRENT_KEY, stage, source="supervisor")
        for k in range(4):
            pump([body, commander], 1)
            if k < 3:
                send(bus, ack_key("newcomer"), TickAck(tick=k), seq=k + 1, source="newcomer", tick=k)
        body.drain()
        assert ticks(bus) == [0, 1, 2, 3] and body.barrier.missing() == ["newcomer"]
        if reannounce:  # the newcomer (re)started and missed tick 3: the supervisor announces the stage again
            send(bus, CURRENT_KEY, stage, seq=2, source="supervisor")
            body.drain()
            assert published(bus, TICK_KEY)[-1].replay
            commander.drain()
            assert len(published(bus, "body/command/commander")) == 3  # ticks 0 and 2, and 2 republished
        send(bus, ack_key("newcomer"), TickAck(tick=3), seq=4, source="newcomer", tick=3)
        body.drain()
        assert ticks(bus)[-1] == 4
        return bus, body

    ref_bus, ref = run(reannounce=False)
    bus, body = run(reannounce=True)
    assert [t for t, *_ in ref.actor.sim.applied] == [0, 2]
    arm_1 = body.actor.sim.joint_names.index("arm_1")
    got, want = (np.frombuffer(joints_by_tick(b)[4])[arm_1] for b in (bus, ref_bus))  # [rad] at tick 4
    assert [t for t, *_ in body.actor.sim.applied] == [0, 2], f"a replayed command was applied again: {got} != {want}"
    assert got == want


# ------------------------------------------------------------------------------------------ config


def test_demo_motion_interpolates_and_loops() -> None:
    from actors.body import Keyframe, _interpolate

    motion = (Keyframe(t=0.0, targets={"a": 0.0, "b": 1.0}), Keyframe(t=2.0, targets={"a": 1.0}),
              Keyframe(t=4.0, targets={"a": 0.0, "b": 1.0}))
    assert _interpolate(motion, 1.0) == pytest.approx({"a": 0.5, "b": 1.0})
    assert _interpolate(motion, 5.0) == pytest.approx({"a": 0.5, "b": 1.0})  # looped
    from actors.body import DEFAULT_MOTION
    from sim.robot import MOTORS

    assert {m for k in DEFAULT_MOTION for m in k.targets} <= set(MOTORS)


def test_demo_motion_drives_the_motors_each_step(rig) -> None:
    r = rig(demo_motion=True)
    r.stage([])
    r.host.drain()
    assert ticks(r.bus)[:2] == [0, 1] and r.sim.applied and r.sim.applied[0][0] == 0
    assert set(r.sim.applied[0][2]) == {m for k in r.actor.cfg.motion for m in k.targets}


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


def test_the_body_is_the_clock_and_its_settings_come_from_the_config() -> None:
    from actors.body import Body, BodyConfig

    body = Body(BodyConfig(substeps=4, physics_hz=200.0, ack_timeout_s=1.5, clock="realtime"))
    s = body.clock_settings()
    assert Body.is_clock and (s.mode, s.period_s, s.ack_timeout_s) == ("realtime", 0.02, 1.5)
    assert body.tick_time(10) == pytest.approx(0.2)
    assert ACK_KEY == "clock/ack/*" and key_matches(ACK_KEY, ack_key("eyes"))


# ----------------------------------------------------------------------------- the real simulator


@pytest.fixture
def real():
    from actors.body import Body, BodyConfig

    hosts: list[ActorHost] = []

    def make(bus: MemoryBus, clock: FakeClock, **kw) -> ActorHost:
        path = kw.pop("checkpoint_path", None)
        cfg = BodyConfig(**{"scene": "grasp", "demonstrator": False, "width": 32, "height": 24, **kw})
        host = ActorHost(Body(cfg), bus.transport(), clock=clock, checkpoint_path=path)
        host.start()
        hosts.append(host)
        return host

    yield make
    for h in hosts:
        h.stop()


@pytest.mark.sim
def test_the_real_body_publishes_every_sensor_then_the_tick_and_clamps(real) -> None:
    from sim.robot import MOTOR_LIMITS

    bus, clock = MemoryBus(), FakeClock()
    host = real(bus, clock)
    send(bus, CURRENT_KEY, StageInfo(stage="s", participants=["tester"]), source="supervisor")
    host.drain()
    assert body_keys(bus) == [GEOMETRY_KEY, *SENSOR_KEYS, TICK_KEY]
    left = decode(EYE_KEYS["left"], dict(bus.published)[EYE_KEYS["left"]])
    assert left.rgb.to_numpy().shape == (24, 32, 3) and left.rgb.dtype == "|u1" and left.tick == 0
    send(bus, "body/command/tester", MotorCommand(names=["head_pan"], values=[5.0]), tick=0)
    send(bus, ack_key("tester"), TickAck(tick=0), tick=0)
    host.drain()
    state = published(bus, MOTORS_KEY)[-1]
    assert state.tick == 1 and state.clamped == ["head_pan"]
    assert state.target.to_numpy()[state.names.index("head_pan")] == pytest.approx(MOTOR_LIMITS["head_pan"][1])
    assert state.header.sim_time == pytest.approx(host.actor.cfg.control_dt)


@pytest.mark.sim
def test_the_real_body_restarted_from_its_checkpoint_goes_on_exactly(real, tmp_path) -> None:
    clock = FakeClock()
    stage = StageInfo(stage="s", participants=["commander"])

    def loop(bus: MemoryBus, **kw) -> tuple[ActorHost, ActorHost]:
        body = real(bus, clock, **kw)
        commander = ActorHost(Commander(), bus.transport(), clock=clock)
        commander.start()
        return body, commander

    ref = MemoryBus()
    body, commander = loop(ref)
    send(ref, CURRENT_KEY, stage, source="supervisor")
    pump([body, commander], 7)
    expected = joints_by_tick(ref)
    bus = MemoryBus()
    body, commander = loop(bus, checkpoint_path=tmp_path / "body.npz")
    send(bus, CURRENT_KEY, stage, source="supervisor")
    pump([body, commander], 4)
    body.transport.close()  # killed
    again = real(bus, clock, checkpoint_path=tmp_path / "body.npz")
    assert again.actor.sim.tick == 3
    send(bus, CURRENT_KEY, stage, seq=2, source="supervisor")
    pump([again, commander], 4)
    assert joints_by_tick(bus) == expected  # bit for bit, through the npz checkpoint and BodySim.restore


@pytest.mark.sim
def test_a_body_configured_for_another_scene_builds_it_and_its_clock_goes_on(real, tmp_path) -> None:
    """A later stage that takes the robot elsewhere (supervisor stages' ``configure``): restarted with another
    scene, the body does not restore the old world from its checkpoint; it builds the new one at the old tick, so
    every actor's ticks and the recording's timeline go on; restarted again in that scene, it restores it."""
    clock = FakeClock()
    stage = StageInfo(stage="s", participants=["commander"])
    bus = MemoryBus()
    body = real(bus, clock, checkpoint_path=tmp_path / "body.npz")
    commander = ActorHost(Commander(), bus.transport(), clock=clock)
    commander.start()
    send(bus, CURRENT_KEY, stage, source="supervisor")
    pump([body, commander], 4)
    body.transport.close()
    assert body.actor.sim.tick == 3 and body.actor.sim.config.scene == "grasp"
    moved = real(bus, clock, checkpoint_path=tmp_path / "body.npz", scene="gestures")
    sim = moved.actor.sim
    assert sim.config.scene == "gestures" and sim.tick == 3 and sim.sim_time == pytest.approx(
        3 * moved.actor.cfg.control_dt)
    assert "box" not in sim.world.objects  # the gestures scene's table is empty: not the old world restored
    send(bus, CURRENT_KEY, stage, seq=2, source="supervisor")
    pump([moved, commander], 3)
    assert moved.actor.sim.tick > 3 and published(bus, JOINTS_KEY)[-1].tick == moved.actor.sim.tick
    moved.transport.close()
    again = real(bus, clock, checkpoint_path=tmp_path / "body.npz", scene="gestures")
    assert again.actor.sim.tick == moved.actor.sim.tick and again.actor.sim.config.start_tick == 3  # restored


# ----------------------------------------------------------------------------- end to end (real processes)


@pytest.mark.integration
@pytest.mark.sim
def test_baltazar_run_body_config_records_both_eyes(tmp_path) -> None:
    """`baltazar run` with the shipped body config (smaller images): the body moves, the recording verifies and
    holds both eyes' images and the 3D scene. Stopped once both eyes have published 15 images (seen over the
    router), not after a wall-clock time: on a loaded machine the actors' start-up and the first renders took more
    than 20 s, and the recording then held no eye image."""
    import re
    import subprocess
    import sys
    import threading
    import time
    import tomllib
    from pathlib import Path

    import zenoh

    from runtime.zenoh_config import client_config
    from schemas.body import EYE_KEYS
    from tests.supervisor.conftest import Run, free_port

    repo = Path(__file__).resolve().parents[2]
    rerun_cli = Path(sys.executable).with_name("rerun")
    shipped = (repo / "supervisor" / "configs" / "body.toml").read_text()
    cfg = tomllib.loads(shipped)
    assert cfg["actors"]["body"]["config"]["demo_motion"] is True
    assert cfg["actors"]["body"]["config"]["clock"] == "lockstep"
    port = free_port()
    text = (shipped.replace('out_dir = "recordings"', f'out_dir = "{tmp_path}"')
            .replace("port = 7447", f"port = {port}")
            .replace("width = 320", "width = 80").replace("height = 240", "height = 60"))
    config = tmp_path / "body.toml"
    config.write_text(text)
    run = Run(config, port, "--duration", "600", "--run-id", "bodyrun")
    seen = {eye: 0 for eye in EYE_KEYS}
    lock = threading.Lock()

    def counter(eye: str):
        def on(sample: zenoh.Sample) -> None:
            with lock:
                seen[eye] += 1
        return on

    session = None
    try:
        deadline = time.monotonic() + 300
        while session is None and time.monotonic() < deadline:  # the router is the supervisor's: up once it runs
            try:
                session = zenoh.open(client_config([run.endpoint]))
            except zenoh.ZError:
                time.sleep(0.5)
        assert session is not None, "no router"
        for eye, key in EYE_KEYS.items():
            session.declare_subscriber(key, counter(eye))
        while time.monotonic() < deadline:
            with lock:
                if min(seen.values()) >= 15:
                    break
            assert run.proc.poll() is None, run.stop()
            time.sleep(0.2)
        else:
            raise AssertionError(f"the eyes published {seen} images in 300 s")
    finally:
        if session is not None:
            session.close()
        out = run.stop()
    assert run.proc.returncode == 0, out[-3000:]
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


# ------------------------------------------------------------------------------------------ gestures


class GestureSim(FakeSim):
    """A :class:`FakeSim` that takes gestures as :meth:`sim.body_sim.BodySim.gesture` does (only ``wave`` is
    shipped here): ``gestures`` lists them as (tick, script, azimuth, distance)."""

    def __init__(self, cfg) -> None:
        super().__init__(cfg)
        self.gestures: list[tuple[int, str | None, float, float | None]] = []

    def gesture(self, script: str | None, azimuth_deg: float = 180.0, distance: float | None = None) -> None:
        if script not in (None, "wave"):
            raise KeyError(f"no gesture script '{script}' (scripts: wave)")
        self.gestures.append((self.tick, script, azimuth_deg, distance))


def test_the_body_applies_each_gesture_request_of_its_tick_and_warns_once_for_a_bad_one(caplog) -> None:
    from actors.body import BodyConfig
    from schemas.imitation import GESTURE_KEY, GestureRequest

    class GestureBody(FakeBody):
        def make_sim(self, start_tick: int = 0) -> GestureSim:  # type: ignore[override]
            return GestureSim(self.cfg)

    bus, clock = MemoryBus(), FakeClock()
    host = ActorHost(GestureBody(BodyConfig(width=16, height=12)), bus.transport(), clock=clock)
    host.start()
    try:
        caplog.set_level(logging.WARNING)
        send(bus, CURRENT_KEY, StageInfo(stage="s", participants=["tester"]), source="supervisor")
        host.drain()
        send(bus, GESTURE_KEY, GestureRequest(sequence=0, script=None), seq=1, tick=0)
        send(bus, GESTURE_KEY, GestureRequest(sequence=1, script="juggle"), seq=2, tick=0)
        send(bus, ack_key("tester"), TickAck(tick=0), tick=0)
        host.drain()
        wave = GestureRequest(sequence=2, script="wave", azimuth_deg=150.0, distance=1.6)
        send(bus, GESTURE_KEY, wave, seq=3, tick=1)
        send(bus, ack_key("tester"), TickAck(tick=1), seq=2, tick=1)
        host.drain()
        assert ticks(bus) == [0, 1, 2] and host.counters["handler_errors"] == 0
        # each applied before the step of its tick (the fake's tick is the one it was sent for)
        assert host.actor.sim.gestures == [(0, None, 180.0, None), (1, "wave", 150.0, 1.6)]
        (warning,) = warnings_of(caplog, "baltazar.body")
        assert "gesture 1 from tester" in warning and "juggle" in warning
    finally:
        host.stop()
