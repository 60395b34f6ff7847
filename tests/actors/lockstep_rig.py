"""Shared test rig for the lockstep learning actors: a synthetic arm world and two ways to drive an actor.

**Synthetic senses** (no simulator): for arm joints ``q4 = (arm_1..arm_4)`` [rad] (arm_5, arm_6 and the head at
``sim.robot.HOME``), :mod:`sim.kinematics` (allowed in tests) gives the hand marker's world position, the gaze
``(pan*, tilt*, vergence*)`` [rad] that fixates it (what the eyes report as ``target_gaze``), and
:func:`babble` the minimum-jerk postures of a babbling run.

**Driving.** Either by direct calls, ``actor.on_clock(k, Frame(tick=k, ...))`` with messages stamped
:func:`stamped` ``Header(tick=k, ...)``, or through :class:`BusRig`: an :class:`~runtime.host.ActorHost` on a
:class:`~runtime.memory.MemoryBus`; per tick ``k`` the rig publishes the sensor messages stamped tick ``k`` (or
``k - 1`` for lag-1 inputs, as their publisher would), then ``Tick(k, participants=[actor])``, then drains.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from functools import cache
from pathlib import Path

import numpy as np

import schemas.all  # noqa: F401 - declares every key
from actors.arm_learner import ArmLearner, LearnerConfig, LearnerFrame
from actors.babbler import BabblerConfig
from runtime.actor import Actor
from runtime.host import ActorHost
from runtime.memory import MemoryBus
from schemas.base import Header, Message, NDArray
from schemas.body import EYE_KEYS, JOINTS_KEY, MOTORS_KEY, EyeImage, JointState, MotorState
from schemas.runtime import TICK_KEY, Tick
from schemas.vision import BLOBS_KEY, FEATURES_KEY, GAZE_KEY, BlobFeatures, GazeMode, GazeState, StereoFeatures
from schemas.wire import decode, encode
from sim import kinematics as kin
from sim.robot import HOME

ARM = ("arm_1", "arm_2", "arm_3", "arm_4")
HAND = ("m_index", "m_thumb_rot", "m_thumb_close", "m_fingers")
_BOX = BabblerConfig()
LOWER, UPPER = np.array(_BOX.box_lower), np.array(_BOX.box_upper)
MOVE_TICKS = 24
BUDGET = 400

# ------------------------------------------------------------------------------------------ synthetic senses


@cache
def _sense(q4: tuple[float, ...]) -> tuple[float, float, float]:
    q = dict(HOME)
    q.update(zip(ARM, q4, strict=True))
    marker = kin.link_poses(q)["hand_marker"][:3, 3]
    pan, tilt = kin.gaze_angles(marker)
    return float(pan), float(tilt), float(np.mean(kin.vergence_angles(marker, (pan, tilt))))


def sense(q4: Sequence[float]) -> tuple[float, float, float]:
    """The gaze (pan*, tilt*, vergence*) [rad] fixating the hand marker at arm posture ``q4`` (arm_1..arm_4)."""
    return _sense(tuple(float(x) for x in q4))


def babble(n: int, seed: int, lower: np.ndarray = LOWER, upper: np.ndarray = UPPER) -> np.ndarray:
    """(n, 4) postures [rad]: minimum-jerk moves of MOVE_TICKS ticks between uniform random targets in the box."""
    rng = np.random.default_rng(seed)
    out = [rng.uniform(lower, upper)]
    s = np.arange(1, MOVE_TICKS + 1) / MOVE_TICKS
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    while len(out) < n + 1:
        a, b = out[-1], rng.uniform(lower, upper)
        out.extend(a + s[:, None] * (b - a))
    return np.array(out[1 : n + 1])


def stamped(msg: Message, tick: int | None, seq: int = 1, source: str = "body") -> Message:
    """``msg`` with the header its publisher's host would give it (sim time: 30 ticks per second)."""
    sim_time = 0.0 if tick is None else tick / 30.0
    return msg.stamped(Header(sim_time=sim_time, seq=seq, source=source, tick=tick))


def joint_state(tick: int, q4: Sequence[float], names: tuple[str, ...] = ARM) -> Message:
    q = np.asarray(q4, dtype=float)
    return stamped(JointState(tick=tick, names=list(names), q=NDArray.from_numpy(q),
                              dq=NDArray.from_numpy(np.zeros_like(q))), tick, tick + 1, "body")


def features(tick: int, gaze: tuple[float, float, float] | None, lost: bool = False) -> Message:
    if lost or gaze is None:
        msg = StereoFeatures(tick=tick, target="green", y=None, lost=True, target_gaze=None)
    else:
        msg = StereoFeatures(tick=tick, target="green", y=(160.0, 120.0, 0.0), lost=False, target_gaze=tuple(gaze))
    return stamped(msg, tick, tick + 1, "eyes")


def gaze_state(tick: int, mode: GazeMode = "fixating") -> Message:
    """The eyes' gaze of tick ``tick`` (the head at home), in reflex ``mode``."""
    return stamped(GazeState(tick=tick, pan=HOME["head_pan"], tilt=HOME["head_tilt"], vergence=0.1, mode=mode),
                   tick, tick + 1, "eyes")


def no_blobs(tick: int) -> Message:
    return stamped(BlobFeatures(tick=tick, camera=(207.8, 207.8, 160.0, 120.0)), tick, tick + 1, "eyes")


def motors(tick: int) -> Message:
    z = NDArray.from_numpy(np.zeros(len(HAND)))
    return stamped(MotorState(tick=tick, names=list(HAND), position=z, target=z, effort=z), tick, tick + 1, "body")


def left_image(tick: int) -> Message:
    rgb = NDArray.from_numpy(np.zeros((4, 4, 3), dtype=np.uint8))
    return stamped(EyeImage(tick=tick, eye="left", rgb=rgb, fx=207.8, fy=207.8, cx=2.0, cy=2.0), tick, tick + 1)


def learner_inputs(tick: int, q4: Sequence[float], lost: bool = False) -> list[tuple[str, Message]]:
    """Everything the learner's frame takes in tick ``tick``, as the body and the eyes publish it (no blobs:
    the body maps get no data)."""
    return [(JOINTS_KEY, joint_state(tick, q4)), (FEATURES_KEY, features(tick, sense(q4), lost)),
            (GAZE_KEY, gaze_state(tick)), (BLOBS_KEY, no_blobs(tick)), (MOTORS_KEY, motors(tick)),
            (EYE_KEYS["left"], left_image(tick))]


def learner_frame(tick: int, q4: Sequence[float], lost: bool = False) -> LearnerFrame:
    """The learner's frame of tick ``tick`` as its host would join it."""
    by_key = dict(learner_inputs(tick, q4, lost))
    return LearnerFrame(tick=tick, **{p.field: by_key[p.key] for p in LearnerFrame.ports.values()})


# ------------------------------------------------------------------------------------------ the learner


def learner_config(**kw) -> LearnerConfig:
    """Small and fast: no body maps, held-out blocks of 8 ticks (every 5th), metrics every 10 samples."""
    base = dict(body_maps=False, budget=BUDGET, block_ticks=8, metric_every=10)
    return LearnerConfig(**{**base, **kw})


Out = list[tuple[int, str, Message]]


def feed(learner: ArmLearner, q: np.ndarray, start: int = 0, lost=lambda k: False) -> Out:
    """Lockstep by direct calls: on_clock(k, frame of tick k) for each posture; (tick, key, message) out."""
    out: Out = []
    for i, q4 in enumerate(q):
        k = start + i
        out += [(k, key, m) for key, m in learner.on_clock(k, learner_frame(k, q4, lost(k))) or ()]
    return out


def train(budget: int = BUDGET, seed: int = 0, **kw) -> tuple[ArmLearner, Out]:
    """A learner babbled until ready (phase ready), and everything it returned."""
    learner = ArmLearner(learner_config(budget=budget, **kw))
    q = babble(int(budget * 1.35) + 40, seed)
    out = feed(learner, q)
    assert learner.phase == "ready"
    return learner, out


def of_type(out: Out, cls: type) -> Out:
    return [(k, key, m) for k, key, m in out if isinstance(m, cls)]


# ------------------------------------------------------------------------------------------ over the bus


class BusRig:
    """One actor in an :class:`ActorHost` on a :class:`MemoryBus`, fed tick by tick by the test."""

    def __init__(self, actor: Actor, checkpoint_path: Path | None = None, participant: bool = True) -> None:
        self.bus = MemoryBus()
        self.t = self.bus.transport()
        self.host = ActorHost(actor, self.bus.transport(), checkpoint_path=checkpoint_path)
        self.participant = participant
        self.host.start()
        self._seq: dict[tuple[str, str], int] = {}

    @property
    def actor(self) -> Actor:
        return self.host.actor

    def publish(self, key: str, msg: Message) -> None:
        """``msg`` as stamped (its header kept: the test chose it)."""
        self.t.publish(key, encode(msg))

    def event(self, key: str, msg: Message, source: str) -> None:
        """An event message (no tick), with its publisher's next sequence number."""
        seq = self._seq[(source, key)] = self._seq.get((source, key), 0) + 1
        self.publish(key, stamped(msg, None, seq, source))

    def tick(self, k: int, inputs: Iterable[tuple[str, Message]] = (), *, replay: bool = False) -> None:
        """Publish ``inputs`` (already stamped), then the clock's ``Tick(k)``, then drain the host."""
        for key, msg in inputs:
            self.publish(key, msg)
        who = [self.host.name] if self.participant else []
        self.publish(TICK_KEY, stamped(Tick(tick=k, participants=who, replay=replay), k, k + 1, "body"))
        self.host.drain()

    def outputs(self, since: int = 0) -> list[tuple[str, Message]]:
        """What the actor published (decoded), from the ``since``-th bus message on."""
        out = []
        for key, payload in self.bus.published[since:]:
            msg = decode(key, payload)
            if msg.header.source == self.host.name:
                out.append((key, msg))
        return out

    def mark(self) -> int:
        return len(self.bus.published)
