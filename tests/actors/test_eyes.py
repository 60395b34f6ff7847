"""The eyes actor over the in-memory bus, as a lockstep participant: synthetic image pairs (green discs) and
joint states of tick k, then the clock's Tick(k); no simulator."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

import schemas.all  # noqa: F401 - declares every key
from actors.eyes import COMMAND_KEY, Eyes, EyesConfig, EyesFrame, Gains
from runtime import registry
from runtime.host import ActorHost
from runtime.memory import MemoryBus
from schemas.base import Header, Message, NDArray
from schemas.body import EYE_KEYS, JOINTS_KEY, EyeImage, JointState, MotorCommand
from schemas.learning import GAZE_GOAL_KEY, GazeGoal
from schemas.runtime import TICK_KEY, Tick, ack_key
from schemas.vision import (
    BLOBS_KEY,
    FEATURES_KEY,
    FIXATION_KEY,
    GAZE_KEY,
    BlobFeatures,
    FixationPoint,
    GazeState,
    StereoFeatures,
)
from schemas.wire import decode, encode
from skills.stereo import vergence_distance
from tests.actors.fakes import FakeClock

W, H, F, CX, CY = 320, 240, 200.0, 160.0, 120.0
B = 0.07
DT = 1.0 / 30.0


def image(eye: str, tick: int, at: tuple[int, int] | None, radius: int = 10) -> EyeImage:
    rgb = np.full((H, W, 3), 40, dtype=np.uint8)
    if at is not None:
        cv2.circle(rgb, at, radius, (0, 255, 0), thickness=-1)
    return EyeImage(tick=tick, eye=eye, rgb=NDArray.from_numpy(rgb), fx=F, fy=F, cx=CX, cy=CY)


def joints(tick: int = 0, pan: float = 0.1, tilt: float = -0.8, verge: float = 0.1) -> JointState:
    names = ["arm_1", "head_pan", "head_tilt", "eye_left_verge", "eye_right_verge"]
    q = np.array([0.3, pan, tilt, verge, verge])
    return JointState(tick=tick, names=names, q=NDArray.from_numpy(q), dq=NDArray.from_numpy(np.zeros(5)))


class Rig:
    """The eyes' host on a bus, with a hand-moved wall clock; the test plays the body (sensors, then the tick)."""

    def __init__(self, config: EyesConfig | None = None) -> None:
        self.bus = MemoryBus()
        self.t = self.bus.transport()
        self.clock = FakeClock()
        self.host = ActorHost(Eyes(config), self.bus.transport(), clock=self.clock)
        self.host.start()
        self.seq: dict[str, int] = {}

    def send(self, key: str, msg: Message, tick: int | None = None, source: str = "body") -> None:
        """As the body's host publishes: per key sequence numbers, ``header.tick`` of the tick (None: an event)."""
        seq = self.seq[key] = self.seq.get(key, 0) + 1
        sim_time = 0.0 if tick is None else tick * DT
        self.t.publish(key, encode(msg.stamped(Header(seq=seq, source=source, sim_time=sim_time, tick=tick))))

    def tick(self, k: int, participants: tuple[str, ...] = ("eyes",), replay: bool = False) -> None:
        self.send(TICK_KEY, Tick(tick=k, participants=list(participants), replay=replay), tick=k)
        self.host.drain()

    def frame(self, tick: int, left: tuple[int, int] | None, right: tuple[int, int] | None, **q: float) -> None:
        self.send(JOINTS_KEY, joints(tick, **q), tick)
        self.send(EYE_KEYS["left"], image("left", tick, left), tick)
        self.send(EYE_KEYS["right"], image("right", tick, right), tick)
        self.tick(tick)

    def time_out(self) -> None:
        """The wall clock passes the eyes' frame timeout: the tick runs with what arrived."""
        self.clock.t += self.host.actor.frame_timeout_s + 0.1
        self.host.drain()

    def out(self, key: str) -> list[Message]:
        return [decode(k, p) for k, p in self.bus.published if k == key]

    def acks(self) -> list[int]:
        return [a.tick for a in self.out(ack_key("eyes"))]


def test_registered():
    assert registry.lookup("eyes", "default") is Eyes


def test_stereo_features_match_the_drawn_discs():
    rig = Rig()
    rig.frame(0, (180, 100), (150, 104))
    (f,) = rig.out(FEATURES_KEY)
    assert isinstance(f, StereoFeatures) and not f.lost and f.target == "green" and f.tick == 0
    assert f.y == pytest.approx(((180 + 150) / 2, (100 + 104) / 2, 30.0), abs=1.0)
    (blobs,) = rig.out(BLOBS_KEY)
    assert isinstance(blobs, BlobFeatures)
    assert [b.name for b in blobs.left] == ["green"] and [b.name for b in blobs.right] == ["green"]
    assert blobs.left[0].u == pytest.approx(180, abs=1) and blobs.left[0].area == pytest.approx(math.pi * 100, rel=0.1)
    assert "green" not in blobs.lost and "red" in blobs.lost


def test_target_right_of_centre_pans_right_and_saccades_when_far():
    rig = Rig()
    u = int(CX + 100)  # far right of the centre, same row, no disparity
    rig.frame(0, (u, int(CY)), (u, int(CY)), pan=0.1, tilt=-0.8, verge=0.1)
    (cmd,) = rig.out(COMMAND_KEY)
    assert isinstance(cmd, MotorCommand) and cmd.mode == "position"
    assert cmd.names == ["head_pan", "head_tilt", "eye_left_verge", "eye_right_verge"]
    pan, tilt, vl, vr = cmd.values
    # Positive pan looks to the robot's right = +u in the image; a saccade jumps the whole angle.
    assert pan == pytest.approx(0.1 + math.atan(100 / F), abs=0.01)
    assert tilt == pytest.approx(-0.8, abs=1e-3) and vl == pytest.approx(0.1, abs=1e-3) and vr == vl
    (gaze,) = rig.out(GAZE_KEY)
    assert isinstance(gaze, GazeState) and gaze.mode == "saccade"
    assert (gaze.pan, gaze.tilt, gaze.vergence) == pytest.approx((0.1, -0.8, 0.1))


def test_small_offset_is_pursued_with_the_pursuit_gain_and_below_centre_tilts_down():
    rig = Rig(EyesConfig(gains=Gains(pursuit_gain=0.25)))
    rig.frame(0, (int(CX + 10), int(CY + 20)), (int(CX + 10), int(CY + 20)), pan=0.0, tilt=0.0, verge=0.1)
    pan, tilt, _, _ = rig.out(COMMAND_KEY)[0].values
    assert pan == pytest.approx(0.25 * math.atan(10 / F), abs=2e-3) and pan > 0
    assert tilt == pytest.approx(-0.25 * math.atan(20 / F), abs=2e-3) and tilt < 0  # +tilt looks up, v is down
    assert rig.out(GAZE_KEY)[0].mode == "pursuit"


@pytest.mark.parametrize("disparity", [20, -20])
def test_disparity_changes_both_vergences_equally_with_its_sign(disparity):
    rig = Rig()
    rig.frame(0, (int(CX + disparity / 2), int(CY)), (int(CX - disparity / 2), int(CY)), verge=0.1)
    pan, _, vl, vr = rig.out(COMMAND_KEY)[0].values
    assert vl == pytest.approx(vr)
    # u_l > u_r: the target is nearer than the fixation point, so both eyes turn inward (vergence grows).
    assert math.copysign(1, vl - 0.1) == math.copysign(1, disparity) and abs(vl - 0.1) > 0.01
    assert pan == pytest.approx(0.1, abs=1e-3)
    assert rig.out(GAZE_KEY)[0].mode == "verging"


def test_centred_without_disparity_is_fixating():
    rig = Rig()
    rig.frame(0, (int(CX), int(CY)), (int(CX), int(CY)))
    assert rig.out(GAZE_KEY)[0].mode == "fixating"
    assert rig.out(COMMAND_KEY)[0].values == pytest.approx([0.1, -0.8, 0.1, 0.1], abs=1e-3)


@pytest.mark.parametrize("left, right", [(None, None), ((160, 120), None), (None, (160, 120))])
def test_target_missing_from_an_eye_is_lost_searching_and_commands_nothing(left, right):
    rig = Rig()
    rig.frame(0, left, right)
    (f,) = rig.out(FEATURES_KEY)
    assert f.lost and f.y is None
    assert rig.out(GAZE_KEY)[0].mode == "searching"
    assert rig.out(COMMAND_KEY) == []
    assert ("green" in rig.out(BLOBS_KEY)[0].lost) == (left is None and right is None)


def test_a_target_that_leaves_is_reported_lost_not_held():
    rig = Rig()
    rig.frame(0, (170, 120), (160, 120))
    rig.frame(1, None, None)
    assert [f.lost for f in rig.out(FEATURES_KEY)] == [False, True]
    assert len(rig.out(COMMAND_KEY)) == 1


@pytest.mark.parametrize("verge", [0.05, 0.1, 0.3])
def test_fixation_distance_is_half_baseline_tan_psi(verge):
    rig = Rig()
    rig.frame(0, None, None, verge=verge)
    (fp,) = rig.out(FIXATION_KEY)
    assert isinstance(fp, FixationPoint) and fp.valid
    d = 0.5 * B * math.tan(math.pi / 2 - verge)
    assert fp.distance == pytest.approx(d) and fp.distance == pytest.approx(vergence_distance(B, math.pi / 2 - verge))
    assert (fp.x, fp.y, fp.z) == pytest.approx((d, 0.0, 0.0), abs=1e-9)


def test_parallel_eyes_have_no_fixation_point():
    rig = Rig()
    rig.frame(0, None, None, verge=0.0)
    (fp,) = rig.out(FIXATION_KEY)
    assert not fp.valid and fp.distance is None and fp.x is None


def test_one_eye_only_publishes_nothing_for_that_tick_and_the_next_pair_works():
    rig = Rig()
    rig.send(JOINTS_KEY, joints(0), 0)
    rig.send(EYE_KEYS["left"], image("left", 0, (170, 120)), 0)
    rig.tick(0)
    assert rig.acks() == []  # the frame waits for the right image
    rig.time_out()
    assert rig.out(FEATURES_KEY) == [] and rig.out(BLOBS_KEY) == [] and rig.out(COMMAND_KEY) == []
    assert rig.acks() == [0]  # a lockstep participant: acknowledged all the same
    assert rig.host.actor.state.pairs_dropped == 1
    rig.send(EYE_KEYS["right"], image("right", 0, (160, 120)), 0)  # late: tick 0 is over, kept apart from tick 1
    rig.host.drain()
    assert rig.host.frames.late == 1
    rig.frame(1, (170, 120), (160, 120))
    assert [f.tick for f in rig.out(FEATURES_KEY)] == [1] and rig.acks() == [0, 1]
    assert rig.host.counters["handler_errors"] == 0


def test_malformed_inputs_do_not_crash():
    rig = Rig()
    rig.send(JOINTS_KEY, joints(0), 0)
    rig.send(EYE_KEYS["right"], image("left", 0, (160, 120)), 0)  # left image on the right key
    rig.send(EYE_KEYS["left"], image("left", 0, (160, 120)), 0)
    rig.tick(0)
    bad = EyeImage(tick=1, eye="right", rgb=NDArray.from_numpy(np.zeros((4, 4), np.uint8)), fx=F, fy=F, cx=CX, cy=CY)
    rig.send(EYE_KEYS["right"], bad, 1)  # a grey 2-D "image"
    rig.send(EYE_KEYS["left"], image("left", 1, (160, 120)), 1)
    rig.send(JOINTS_KEY, JointState(tick=1, names=["head_pan"], q=NDArray.from_numpy(np.zeros(1)),
                                    dq=NDArray.from_numpy(np.zeros(1))), 1)  # head joints missing
    rig.t.publish(EYE_KEYS["left"], b"garbage")
    rig.tick(1)
    assert rig.out(FEATURES_KEY) == [] and rig.out(COMMAND_KEY) == [] and rig.acks() == [0, 1]
    assert rig.host.counters["handler_errors"] == 0 and rig.host.counters["rejected"] == 1
    assert rig.host.actor.state.pairs_dropped == 2
    rig.send(JOINTS_KEY, JointState(tick=2, names=["head_pan"], q=NDArray.from_numpy(np.zeros(1)),
                                    dq=NDArray.from_numpy(np.zeros(1))), 2)
    rig.send(EYE_KEYS["left"], image("left", 2, (160, 120)), 2)
    rig.send(EYE_KEYS["right"], image("right", 2, (160, 120)), 2)
    rig.tick(2)  # a good pair with joints lacking the head: features, but no gaze and no command
    assert [f.tick for f in rig.out(FEATURES_KEY)] == [2] and rig.out(COMMAND_KEY) == [] and rig.out(GAZE_KEY) == []
    rig.frame(3, (160, 120), (160, 120))
    assert [f.tick for f in rig.out(FEATURES_KEY)] == [2, 3] and len(rig.out(COMMAND_KEY)) == 1
    assert rig.host.counters["handler_errors"] == 0


def test_features_without_joint_state_yet():
    rig = Rig()
    rig.send(EYE_KEYS["left"], image("left", 0, (170, 120)), 0)
    rig.send(EYE_KEYS["right"], image("right", 0, (160, 120)), 0)
    rig.tick(0)
    assert rig.out(FEATURES_KEY) == []  # waits for the joints of tick 0
    rig.time_out()
    assert len(rig.out(FEATURES_KEY)) == 1 and rig.out(COMMAND_KEY) == [] and rig.out(GAZE_KEY) == []
    assert rig.out(FEATURES_KEY)[0].target_gaze is None and not rig.out(FEATURES_KEY)[0].lost
    assert rig.acks() == [0]


def test_unknown_target_colour_is_refused():
    with pytest.raises(ValueError):
        EyesConfig(target="purple")


def test_vision_messages_round_trip():
    keys = {BlobFeatures: BLOBS_KEY, StereoFeatures: FEATURES_KEY, GazeState: GAZE_KEY, FixationPoint: FIXATION_KEY}
    for msg in (
        BlobFeatures(tick=1, left=[], right=[], lost=["red"]),
        StereoFeatures(tick=1, target="green", y=(1.0, 2.0, 3.0), lost=False),
        GazeState(tick=1, pan=0.1, tilt=-0.2, vergence=0.05, mode="pursuit"),
        FixationPoint(tick=1, x=0.3, y=0.0, z=0.0, distance=0.3, valid=True),
        FixationPoint(tick=1, valid=False),
    ):
        stamped = msg.stamped(Header(seq=1, source="eyes"))
        assert decode(keys[type(msg)], encode(stamped)) == stamped


def test_non_finite_values_are_refused():
    with pytest.raises(ValueError):
        FixationPoint(tick=1, x=math.inf, valid=True)
    with pytest.raises(ValueError):
        GazeState(tick=1, pan=math.nan, tilt=0.0, vergence=0.0, mode="fixating")


def test_a_held_gaze_goal_overrides_the_reflexes_until_released():
    rig = Rig()
    rig.send(GAZE_GOAL_KEY, GazeGoal(hold=True, pan=0.4, tilt=-0.7, vergence=0.09))
    rig.frame(0, (250, 120), (240, 120))  # far off centre: the reflex would saccade
    assert rig.out(GAZE_KEY)[-1].mode == "holding"
    assert rig.out(COMMAND_KEY)[-1].values == pytest.approx([0.4, -0.7, 0.09, 0.09])
    (f,) = rig.out(FEATURES_KEY)
    # The target's own gaze is still reported: the measured gaze plus its image offset.
    assert f.target_gaze is not None and f.target_gaze[0] > 0.1
    rig.send(GAZE_GOAL_KEY, GazeGoal(hold=False))
    rig.frame(1, (250, 120), (240, 120))
    assert rig.out(GAZE_KEY)[-1].mode == "saccade"


def test_attending_to_another_colour_fixates_it_and_none_goes_back_to_the_target():
    from schemas.world import ATTEND_KEY, AttendGoal

    rig = Rig()
    rig.send(ATTEND_KEY, AttendGoal(colour="red"))
    rig.frame(0, (250, 120), (240, 120))  # only the green disc is drawn: red is not in view
    (f,) = rig.out(FEATURES_KEY)
    assert f.target == "red" and f.lost
    rig.send(ATTEND_KEY, AttendGoal(colour="purple"))  # unknown: ignored, still red
    rig.frame(1, (250, 120), (240, 120))
    assert rig.out(FEATURES_KEY)[-1].target == "red"
    rig.send(ATTEND_KEY, AttendGoal(colour=None))
    rig.frame(2, (250, 120), (240, 120))
    f = rig.out(FEATURES_KEY)[-1]
    assert f.target == "green" and not f.lost and rig.out(GAZE_KEY)[-1].mode == "saccade"


def test_lost_and_fixating_fractions_are_published_as_metrics():
    rig = Rig(EyesConfig(metric_every=4))
    for k in range(4):
        rig.frame(k, (int(CX), int(CY)) if k % 2 else None, (int(CX), int(CY)))
    metrics = {m.name: m.value for m in rig.out("metrics/eyes/target_lost_fraction")
               + rig.out("metrics/eyes/fixating_fraction")}
    assert metrics == {"target_lost_fraction": 0.5, "fixating_fraction": 0.5}


# ------------------------------------------------------------------------------------------ lockstep


def test_the_frame_takes_both_eyes_and_the_joints_of_one_tick():
    assert {p.key: p.lag for p in EyesFrame.ports.values()} == {EYE_KEYS["left"]: 0, EYE_KEYS["right"]: 0,
                                                               JOINTS_KEY: 0}
    assert GAZE_GOAL_KEY in Eyes.inputs and not any(p.many for p in EyesFrame.ports.values())


def test_nothing_runs_before_the_tick_and_the_outputs_of_tick_k_precede_its_ack():
    rig = Rig()
    u = int(CX + 100)
    rig.send(JOINTS_KEY, joints(4), 4)
    rig.send(EYE_KEYS["left"], image("left", 4, (u, int(CY))), 4)
    rig.send(EYE_KEYS["right"], image("right", 4, (u, int(CY))), 4)
    rig.host.drain()
    assert rig.out(FEATURES_KEY) == [] and rig.acks() == []  # a complete frame, but no Tick(4) yet
    rig.tick(4)
    out = [(k, decode(k, p)) for k, p in rig.bus.published if k.startswith(("eyes/", "body/command/", "clock/ack/"))]
    assert [k for k, _ in out] == [BLOBS_KEY, FEATURES_KEY, GAZE_KEY, FIXATION_KEY, COMMAND_KEY, ack_key("eyes")]
    assert all(m.header.tick == 4 and m.header.source == "eyes" for _, m in out)


def test_the_tick_may_come_before_the_images_and_ticks_do_not_mix():
    rig = Rig()
    rig.tick(0)
    rig.send(EYE_KEYS["left"], image("left", 1, (200, 120)), 1)  # tick 1's image before tick 0's
    rig.send(EYE_KEYS["left"], image("left", 0, (170, 120)), 0)
    rig.send(JOINTS_KEY, joints(0), 0)
    rig.send(EYE_KEYS["right"], image("right", 0, (160, 120)), 0)
    rig.host.drain()
    assert [f.tick for f in rig.out(FEATURES_KEY)] == [0] and rig.acks() == [0]
    assert rig.out(FEATURES_KEY)[0].y[2] == pytest.approx(10.0, abs=1.0)  # tick 0's pair, not tick 1's left
    rig.send(JOINTS_KEY, joints(1), 1)
    rig.send(EYE_KEYS["right"], image("right", 1, (160, 120)), 1)
    rig.tick(1)
    assert rig.out(FEATURES_KEY)[1].y[2] == pytest.approx(40.0, abs=1.0)


def test_a_replayed_tick_republishes_the_same_outputs_and_acknowledges_again():
    rig = Rig()
    rig.frame(0, (170, 120), (160, 120))
    first = [(k, p) for k, p in rig.bus.published if k.startswith(("eyes/", "body/command/"))]
    assert len(first) == 5
    rig.tick(0, participants=("newcomer", "eyes"), replay=True)
    again = [(k, p) for k, p in rig.bus.published if k.startswith(("eyes/", "body/command/"))]
    assert again == first * 2  # byte for byte: receivers that have them drop them by header.tick
    assert rig.acks() == [0, 0] and rig.host.actor.state.pairs_handled == 1  # not processed twice
    rig.tick(0)  # a plain repeat of a tick already answered: ignored
    assert rig.acks() == [0, 0]


def test_a_held_gaze_survives_a_restart_of_the_eyes(tmp_path):
    path = tmp_path / "eyes.npz"
    rig = Rig()
    rig.host.stop()
    rig.host = ActorHost(Eyes(), rig.bus.transport(), clock=rig.clock, checkpoint_path=path)
    rig.host.start()
    rig.send(GAZE_GOAL_KEY, GazeGoal(hold=True, pan=0.4, tilt=-0.7, vergence=0.09))
    rig.frame(0, (250, 120), (240, 120))
    rig.host.transport.close()  # killed
    again = ActorHost(Eyes(), rig.bus.transport(), clock=rig.clock, checkpoint_path=path)
    again.start()
    rig.host = again
    assert again.actor.state.hold is not None and again.actor.state.pairs_handled == 1 and again.last_tick == 0
    rig.frame(1, (250, 120), (240, 120))
    assert rig.out(GAZE_KEY)[-1].mode == "holding" and rig.out(GAZE_KEY)[-1].tick == 1
    assert rig.out(COMMAND_KEY)[-1].values == pytest.approx([0.4, -0.7, 0.09, 0.09])
