"""Wire format: round trips of every message, and every way a payload can be refused (always a WireError)."""

from __future__ import annotations

import json
import math
import struct
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from pydantic import BaseModel, ValidationError

import schemas.all  # noqa: F401 - declares every key
from schemas.base import Header, Message, NDArray
from schemas.body import CommandRejected, EyeImage, JointState, MotorCommand, MotorState, Touch
from schemas.demo import Count, Image, Ping, Processed
from schemas.grasp import (
    Affordances,
    GraspCount,
    GraspEvaluation,
    GraspTrial,
    HandViews,
    ObjectAffordance,
    ReachToObject,
)
from schemas.imitation import (
    ArmMetric,
    ChoiceScore,
    GestureCue,
    GestureEvent,
    GestureRequest,
    ImitationChoice,
    ImitationLevel,
    ImitationPhase,
    ImitationScore,
    ImitationState,
    VptKind,
)
from schemas.learning import (
    BabblingState,
    ExperimentReport,
    GazeGoal,
    HandPrediction,
    LearnerProgress,
    ModelMessage,
    ReachTrial,
)
from schemas.metrics import Metric
from schemas.program import (
    BlockXY,
    MoveDone,
    MoveOutcome,
    MoveRequest,
    ObjectPosition,
    ObservedEvent,
    ObservedMove,
    ObservedState,
    ProgramScore,
    ReplayedMove,
    ReplayScore,
    ScriptedMove,
    ScriptedTask,
    TaskCue,
    TaskCueEvent,
    TaskEventKind,
    TaskObserved,
    TaskReplayed,
    TaskRequest,
)
from schemas.recognition import (
    CueEvent,
    DemonstrationCue,
    DemonstrationRequest,
    DemoPhase,
    GraspLikelihoodModel,
    GraspPosterior,
    GraspRecognised,
    MixtureKernel,
)
from schemas.registry import KEYS
from schemas.runtime import Ack, ActorStatus, Counters, HandlerFailed, Handover, Rejected, Tick, TickAck
from schemas.servo import Outcome, ServoEpisode, ServoLaw, ServoPhase, ServoStatus
from schemas.supervisor import (
    ActorSummary,
    GateCondition,
    LifecycleEvent,
    RunStatus,
    StageInfo,
    StageTransition,
    SwapRequest,
    SwapResult,
)
from schemas.truth import BodyGeometry, Poses, SceneGeometry, Shape
from schemas.vision import BlobFeatures, BlobObservation, FixationPoint, GazeState, StereoFeatures
from schemas.wire import MAGIC, WireError, decode, encode, peek_schema
from schemas.world import (
    AttendGoal,
    NearSpaceEvaluation,
    NearSpaceMap,
    NearSpaceObject,
    ObjectError,
    PlaceObjects,
    RemapRequest,
)

HEADER = Header(sim_time=1.25, seq=7, source="test")


def stamp(msg: Message, seq: int = 7, source: str = "test") -> Message:
    return msg.stamped(Header(sim_time=1.25, seq=seq, source=source))


def concrete(pattern: str) -> str:
    """A key inside ``pattern``: every wildcard chunk becomes a plain chunk."""
    return "/".join("x" if "*" in chunk else chunk for chunk in pattern.split("/"))


def key_of(cls: type[Message]) -> str:
    keys = KEYS.keys_for(cls)
    assert keys, f"{cls.schema_name()} is declared on no key"
    return concrete(keys[0])


def envelope(meta: dict[str, Any] | bytes, *bufs: bytes, allow_nan: bool = False) -> bytes:
    raw = meta if isinstance(meta, bytes) else json.dumps(meta, allow_nan=allow_nan).encode()
    return b"".join((MAGIC, struct.pack("<I", len(raw)), raw, *bufs))


def meta_of(payload: bytes) -> dict[str, Any]:
    (n,) = struct.unpack_from("<I", payload, 3)
    return json.loads(payload[7 : 7 + n])


def count_meta(**body: Any) -> dict[str, Any]:
    full = {"header": {"sim_time": 0.0, "seq": 1, "source": "test"}, "value": 3, **body}
    return {"schema": Count.schema_name(), "v": Count.schema_version, "body": full, "bufs": []}


_rgb = NDArray.from_numpy(np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3))

EXAMPLES: list[Message] = [
    ReachToObject(trial=0, object="red", tick_open_loop=120, tick_servoed=150, open_loop_error_px=8.0,
                  servo_iterations=10, outcome="converged", error_px=[8.0, 5.0, 2.5], regions=1),
    GraspTrial(trial=3, object="red", grasp="precision", success=False, touch_fraction=0.4, rise_px=(2.0, None),
               reason="touch not held", tick_closed=400, tick_end=460),
    HandViews(trial=2, object="blue", grasp="power", success=True, size=(32, 32),
              motors=["m_index", "m_thumb_rot", "m_thumb_close", "m_fingers"],
              views=NDArray.from_numpy(np.zeros((2, 1024), dtype=np.float16)),
              q=NDArray.from_numpy(np.ones((2, 4), dtype=np.float32))),
    GraspEvaluation(trial=3, object="small_sphere", grasp="precision", sensed=True, lift_m=0.07, held_s=1.0,
                    confirmed=True),
    Affordances(trials=2, objects=[ObjectAffordance(object="red", p_grasp={"precision": 1.0, "power": 0.0},
                                                    counts={"precision": GraspCount(tries=1, successes=1),
                                                            "power": GraspCount(tries=1, successes=0)},
                                                    afforded=[])]),
    DemonstrationRequest(sequence=4, object="box", grasp="power", azimuth_deg=150.0, place_seed=7, variation_seed=9),
    DemonstrationCue(sequence=4, event=CueEvent.START, phase=DemoPhase.TRAIN, view=1, grasp="power"),
    DemonstrationCue(sequence=5, event=CueEvent.END, phase=DemoPhase.TEST, view=2, last=True),
    GraspPosterior(sequence=5, tick=900, object="blue", features="motor",
                   posterior={"precision": 0.2, "power": 0.8}, frames_fused=5,
                   crop=NDArray.from_numpy(np.zeros((16, 16), dtype=np.uint8))),
    GraspPosterior(sequence=6, tick=901, object=None, features="visual", posterior={"precision": 0.5, "power": 0.5},
                   frames_fused=1, feature=NDArray.from_numpy(np.arange(5, dtype=np.float64))),
    GraspLikelihoodModel(features="motor", feature_names=["m_index", "m_fingers"], trained_on=4, kernels=[
        MixtureKernel(object="blue", grasp="power", weight=1.0, mean=NDArray.from_numpy(np.ones(2)),
                      covariance=NDArray.from_numpy(np.eye(2))),
        MixtureKernel(object=None, grasp="precision", weight=0.5, mean=NDArray.from_numpy(np.zeros(2)),
                      covariance=NDArray.from_numpy(0.1 * np.eye(2)))]),
    GraspRecognised(sequence=5, object="blue", grasp="power", posterior={"precision": 0.1, "power": 0.9}, frames=30),
    GraspRecognised(sequence=6, object=None, grasp=None, posterior={}, frames=0),
    GestureRequest(sequence=2, script="wave", azimuth_deg=150.0, distance=1.6),
    GestureRequest(sequence=0, script=None),
    GestureCue(sequence=0, event=GestureEvent.AWAY),
    GestureCue(sequence=2, event=GestureEvent.END, gesture="wave", azimuth_deg=150.0, last=True),
    ImitationState(tick=40, phase=ImitationPhase.IMITATING, vpt=VptKind.THREE_D, sequence=2,
                   image_points=NDArray.from_numpy(np.zeros((5, 2))), scale=104.0,
                   points_robot=NDArray.from_numpy(np.zeros((3, 3))), command={"arm_1": -0.5, "arm_2": -0.3}),
    ImitationState(tick=41, phase=ImitationPhase.IMITATING, vpt=VptKind.TWO_D, sequence=2, missing="no hand"),
    ImitationScore(sequence=2, gesture="wave", azimuth_deg=150.0, vpt=VptKind.THREE_D, hand_rms_cm=4.1,
                   elbow_rms_cm=3.2, hand_rms_2d_cm=2.0, elbow_rms_2d_cm=1.5, im=0.9, lag_s=0.3, frames=120,
                   missing=3),
    ImitationScore(sequence=3, gesture="circle", azimuth_deg=180.0, vpt=VptKind.TWO_D, hand_rms_cm=4.1,
                   elbow_rms_cm=3.2, hand_rms_2d_cm=2.0, elbow_rms_2d_cm=1.5, im=0.9, lag_s=0.3, frames=120,
                   missing=3, overlay=NDArray.from_numpy(np.zeros((6, 4, 3)))),
    TaskRequest(sequence=1, seed=100, n_moves=3),
    TaskRequest(sequence=2, seed=101, azimuth_deg=150.0, distance=1.2),
    ScriptedTask(sequence=1, seed=100, start_s=2.5, length_s=18.7,
                 moves=[ScriptedMove(block="block_red", dest="target_0", dest_xy=(0.02, -0.05), t_grasp=2.2,
                                     t_release=4.8)],
                 initial=[BlockXY(name="block_red", xy=(-0.1, -0.2))],
                 final=[BlockXY(name="block_red", xy=(0.02, -0.05))]),
    TaskCue(sequence=1, event=TaskCueEvent.START),
    TaskCue(sequence=20, event=TaskCueEvent.END, last=True, shown="hover_left"),
    ImitationChoice(sequence=3, level=ImitationLevel.ACTION, metric=ArmMetric.FREE_ELBOW,
                    reason="no object moved; the hand moved 0.31 m; the elbow stayed low (0.04 m)", moves=0,
                    hand_displacement_m=0.31, elbow_lift_m=0.04, elbow_frames=120),
    ImitationChoice(sequence=4, level=ImitationLevel.NONE, reason="no object moved and the hand never seen", moves=0),
    ChoiceScore(sequence=3, shown="hover_left", level=ImitationLevel.ACTION, metric=ArmMetric.FREE_ELBOW,
                intended_level=ImitationLevel.ACTION, intended_metric=ArmMetric.FREE_ELBOW, correct=True),
    TaskObserved(sequence=1, start_s=2.5, frames=560, hand_frames=530, hand_displacement_m=0.4, elbow_lift_m=0.05,
                 elbow_frames=300,
                 events=[ObservedEvent(kind=TaskEventKind.GRASP, object="block_red", time=2.1, detected_time=2.3,
                                       position=(0.5, -0.3, -0.4), cue="motion")],
                 states=[ObservedState(time=2.1, relations=[],
                                       positions=[ObjectPosition(name="block_red", position=(0.5, -0.3, -0.4))])],
                 moves=[ObservedMove(object="block_red", grasp_time=2.1, release_time=4.9, start=(0.5, -0.3, -0.4),
                                     end=(0.6, -0.1, -0.4))], unknown=["magenta"]),
    ProgramScore(sequence=1, scripted=6, detected=7, matched=6, timing_error_s=0.12, moves_correct=True,
                 relations_correct=False, relations=["block_red left of block_blue"]),
    TaskCue(sequence=3, event=TaskCueEvent.REPLAY),
    MoveRequest(sequence=3, move=0, object="red", place=(0.47, -0.28, -0.4), place_gaze=(0.55, -1.0, 0.07)),
    MoveDone(sequence=3, move=0, object="red", outcome=MoveOutcome.NOT_PUT, reason="servo stalled"),
    TaskReplayed(sequence=3, moves=[ReplayedMove(object="block_red", place=(0.47, -0.28, -0.4),
                                                 outcome=MoveOutcome.PLACED)], unknown=["magenta"], skipped=1),
    ReplayScore(sequence=3, success=False, relations_correct=True, max_error_m=0.061, tolerance_m=0.05,
                errors_m=[BlockXY(name="block_red", xy=(0.01, 0.061))], relations=["block_red left of block_blue"],
                placed=2, moves=3),
    AttendGoal(colour="red"),
    PlaceObjects(seed=12),
    RemapRequest(reason="red not where it was mapped"),
    AttendGoal(),
    NearSpaceMap(tick=40, objects=[NearSpaceObject(id="red", colour="red", pan=0.3, tilt=-0.9, vergence=0.08,
                                                   distance_m=0.45, head_xyz=(0.4, 0.1, 0.3), last_seen_tick=38,
                                                   within_reach=True)], reach_m=0.5, passes=1, complete=True),
    NearSpaceEvaluation(tick=40, objects=[ObjectError(id="red", object="small_sphere", error_m=0.012,
                                                      true_head_xyz=(0.41, 0.1, 0.3))], missing=["box"]),
    ServoStatus(tick=12, impl="broyden", law=ServoLaw.SEQUENCING, phase=ServoPhase.SERVO, iteration=3,
                active=["centering"], errors=[12.5, 0.2], condition=41.0,
                jacobian=NDArray.from_numpy(np.arange(18, dtype=np.float64).reshape(3, 6))),
    ServoStatus(tick=13, impl="analytic", law=ServoLaw.FULL_TASK, phase=ServoPhase.LOST, iteration=3, active=[],
                lost_reason="3 points of 4"),
    ServoEpisode(impl="correlation", law=ServoLaw.ALL_AT_ONCE, tasks=["centering", "orientation"],
                 outcome=Outcome.CONVERGED, explore_motions=250, iterations=2, task_start=[0, 0],
                 errors=[[3.0, 0.1], [1.0, 0.01]], centering_px=[[2.0, -2.2], [0.5, 0.8]],
                 condition_active=[10.0, 11.0], condition_all=[10.0, 11.0], lost_ticks=0, swaps=[1]),
    Count(value=3),
    Count(value=-(2**70)),
    Processed(input_seq=4, input_source="counter", value=8.0, impl="double"),
    Image(frame=_rgb),
    Ping(t_ns=123456789),
    Ping(t_ns=1, payload=NDArray.from_numpy(np.linspace(0, 1, 7))),
    Metric(name="handled", value=40, unit="messages"),
    ActorStatus(name="worker", instance="double-1", impl="double", version="1", state="active", uptime_s=2.5,
                pid=1234, counters=Counters(messages_in=3, messages_out=6, rejected=1, handler_errors=0)),
    Rejected(key="demo/count", reason="bad magic", offending_source=None, total_rejected=1),
    Rejected(key="demo/count", reason="wrong schema", offending_source="mallory", total_rejected=2),
    HandlerFailed(key="demo/count", error="ValueError('x')", total_errors=1),
    Handover(actor="worker", last_in={"demo/count": {"counter": 41}}, out_seq={"demo/processed": 41}, last_tick=7,
             state=NDArray.from_numpy(np.frombuffer(b"BZCK\x01state", dtype=np.uint8))),
    Ack(ok=True, detail="replayed 2, skipped 1"),
    StageTransition(previous=None, stage="warm-up", reason="start"),
    StageTransition(previous="warm-up", stage="practice", reason="handled >= 100",
                    metrics={"metrics/worker/handled": 100.0}),
    LifecycleEvent(actor="worker", kind="crashed", detail="exit 3"),
    SwapRequest(actor="worker", impl="square"),
    RunStatus(run_id="r1", stage="warm-up", uptime_s=3.0, actors=[
        ActorSummary(name="worker", impl="double", instance="double-1", pid=99, alive=True, restarts=0,
                     state="running"),
        ActorSummary(name="counter", impl="default", instance="default-1", pid=None, alive=False, restarts=3,
                     state="gave_up"),
    ]),
    SwapResult(ok=False, detail="no such impl"),
    StageInfo(stage="babbling", participants=["eyes", "learner"],
              advance=[GateCondition(metric="metrics/learner/samples", op=">=", threshold=450.0)]),
    JointState(tick=3, names=["head_pan", "arm_1"], q=NDArray.from_numpy(np.array([0.1, -0.2])),
               dq=NDArray.from_numpy(np.zeros(2))),
    MotorState(tick=3, names=["m_index"], position=NDArray.from_numpy(np.array([0.5])),
               target=NDArray.from_numpy(np.array([1.0])), effort=NDArray.from_numpy(np.array([0.2])),
               clamped=["m_index"]),
    EyeImage(tick=3, eye="left", rgb=_rgb, fx=200.0, fy=200.0, cx=160.0, cy=120.0),
    Touch(tick=3, sensors=["palm", "index"], force=NDArray.from_numpy(np.array([0.0, 1.5])),
          contact=[False, True], threshold_n=0.5),
    MotorCommand(mode="velocity", names=["arm_1", "arm_2"], values=[0.1, -0.1]),
    CommandRejected(reason="NaN in values", command_source="servo"),
    Tick(tick=4, participants=["eyes"]),
    TickAck(tick=4),
    SceneGeometry(bodies=[BodyGeometry(name="table", group="world", shapes=[
        Shape(kind="box", size=(0.4, 0.6, 0.02), rgba=(0.5, 0.3, 0.1, 1.0))])]),
    Poses(tick=4, names=["table"], position=NDArray.from_numpy(np.zeros((1, 3))),
          quaternion=NDArray.from_numpy(np.array([[1.0, 0, 0, 0]]))),
    BlobFeatures(tick=4, left=[BlobObservation(name="green", u=170.2, v=118.9, area=314.0, theta=0.1, at_border=False)],
                 right=[], lost=["red"]),
    StereoFeatures(tick=4, target="green", y=(165.1, 119.0, 10.2), lost=False),
    StereoFeatures(tick=5, target="green", y=None, lost=True),
    GazeState(tick=4, pan=0.5, tilt=-0.95, vergence=0.063, mode="pursuit"),
    FixationPoint(tick=4, x=0.55, y=0.0, z=0.0, distance=0.55, valid=True),
    FixationPoint(tick=5, valid=False),
    StereoFeatures(tick=6, target="green", y=(160.0, 120.0, 3.0), lost=False, target_gaze=(0.5, -0.9, 0.07)),
    ModelMessage(map="min_order_smm", version=2, kind="lwr", samples=500, inputs=["az", "el", "arm_3", "arm_4"],
                 outputs=["arm_1", "arm_2"], params_json='{"n_in": 4}'),
    LearnerProgress(tick=10, samples=8, held_out=2, budget=2000, phase="babbling"),
    BabblingState(tick=3, target=[-0.6, -0.4, -0.3, -1.3], joints=["arm_1", "arm_2", "arm_3", "arm_4"],
                  exploring=True, retreats=0),
    GazeGoal(hold=True, pan=0.4, tilt=-0.9, vergence=0.07),
    GazeGoal(hold=False),
    ReachTrial(trial=0, tick_target=10, tick_reached=70, target_gaze=(0.4, -0.9, 0.07), joints=["arm_1"],
               predicted=[-0.6], in_left=True, in_right=False, in_fovea=False, image_error_rad=0.2),
    ExperimentReport(name="fig-2.7", data_json='{"samples": 2000}'),
    HandPrediction(tick=3, az=0.5, el=-0.9, vergence=0.07, az_pred=0.51, el_pred=-0.9, vergence_pred=0.07,
                   error_rad=0.01),
]


def _ids(msg: Message) -> str:
    return type(msg).__name__


# ------------------------------------------------------------------------------------------- round trips


def test_every_declared_message_class_has_an_example() -> None:
    declared = {cls for cls in KEYS.by_name.values() if cls.__module__.startswith("schemas.")}
    assert declared - {type(m) for m in EXAMPLES} == set()


@pytest.mark.parametrize("msg", EXAMPLES, ids=_ids)
def test_round_trip_on_every_declared_key(msg: Message) -> None:
    sent = stamp(msg)
    payload = encode(sent)
    for pattern in KEYS.keys_for(type(msg)):
        got = decode(concrete(pattern), payload)
        assert type(got) is type(msg)
        assert got == sent
        assert got.header == HEADER


@pytest.mark.parametrize("msg", EXAMPLES, ids=_ids)
def test_decode_accepts_memoryview(msg: Message) -> None:
    payload = encode(stamp(msg))
    assert decode(key_of(type(msg)), memoryview(payload)) == stamp(msg)


_DTYPES = ["u1", "i1", "u2", "i2", "u4", "i4", "u8", "i8", "f2", "f4", "f8", "?"]
_ARRAYS = hnp.arrays(dtype=st.sampled_from(_DTYPES).map(np.dtype),
                     shape=hnp.array_shapes(min_dims=1, max_dims=4, min_side=0, max_side=6))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_ARRAYS)
def test_ndarray_round_trip(a: np.ndarray) -> None:
    sent = stamp(Image(frame=NDArray.from_numpy(a)))
    got = decode("bench/image", encode(sent))
    assert got == sent
    out = got.frame.to_numpy()
    assert out.dtype == a.dtype
    assert out.shape == a.shape
    assert out.tobytes() == a.tobytes()  # bytes, not ==, so NaNs compare equal


@settings(max_examples=60, deadline=None)
@given(_ARRAYS, st.integers())
def test_optional_array_round_trip(a: np.ndarray, t_ns: int) -> None:
    sent = stamp(Ping(t_ns=t_ns, payload=NDArray.from_numpy(a)))
    got = decode("bench/ping", encode(sent))
    assert got == sent
    assert got.payload.to_numpy().tobytes() == a.tobytes()
    assert got.payload.shape == a.shape


@pytest.mark.parametrize("dtype", _DTYPES)
def test_zero_dimensional_ndarray_round_trips_on_the_wire(dtype: str) -> None:
    one = np.zeros((), dtype=dtype)
    frame = NDArray(dtype=one.dtype.str, shape=(), data=one.tobytes())
    got = decode("bench/image", encode(stamp(Image(frame=frame))))
    assert got.frame == frame
    assert got.frame.to_numpy().shape == ()


def test_from_numpy_keeps_a_zero_dimensional_shape() -> None:
    assert NDArray.from_numpy(np.float64(2.5) * np.ones(())).shape == ()


def test_non_contiguous_array_is_sent_in_c_order() -> None:
    a = np.arange(24, dtype=np.int32).reshape(4, 6)[:, ::2].T
    got = decode("bench/ping", encode(stamp(Ping(t_ns=0, payload=NDArray.from_numpy(a)))))
    np.testing.assert_array_equal(got.payload.to_numpy(), a)


_headers = st.builds(
    Header,
    sim_time=st.floats(min_value=0.0, allow_nan=False, allow_infinity=False),
    seq=st.integers(min_value=1, max_value=2**63),
    source=st.text(min_size=1, max_size=20),
)


@settings(max_examples=150, deadline=None)
@given(st.integers(), _headers)
def test_count_round_trip(value: int, header: Header) -> None:
    sent = Count(value=value).stamped(header)
    assert decode("demo/count", encode(sent)) == sent


@settings(max_examples=150, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False), st.text(max_size=30), st.text(max_size=10),
       st.text(alphabet="abcxyz_-", min_size=1, max_size=8), _headers)
def test_metric_round_trip(value: float, name: str, unit: str, actor: str, header: Header) -> None:
    sent = Metric(name=name, value=value, unit=unit).stamped(header)
    got = decode(f"metrics/{actor}/{name.replace('/', '_') or 'm'}", encode(sent))
    assert got == sent
    assert math.copysign(1.0, got.value) == math.copysign(1.0, value)


# --------------------------------------------------------------------------------------------- envelope


def test_arrays_travel_as_raw_bytes_not_json() -> None:
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 256, size=(480, 640, 3), dtype=np.uint8)
    payload = encode(stamp(Image(frame=NDArray.from_numpy(frame))))
    (n,) = struct.unpack_from("<I", payload, 3)
    meta = meta_of(payload)
    assert payload[:3] == MAGIC
    assert len(payload) == 7 + n + frame.nbytes  # the envelope is meta plus the raw bytes, nothing else
    assert n < 1000
    assert meta["bufs"] == [frame.nbytes]
    assert meta["body"]["frame"] == {"dtype": "|u1", "shape": [480, 640, 3], "data": 0}
    assert payload[7 + n :] == frame.tobytes()


def test_two_arrays_get_two_buffers_in_order() -> None:
    class Pair(Message):
        a: NDArray
        b: NDArray

    x, y = np.arange(3, dtype=np.float32), np.arange(5, dtype=np.int64)
    payload = encode(stamp(Pair(a=NDArray.from_numpy(x), b=NDArray.from_numpy(y))))
    meta = meta_of(payload)
    assert meta["bufs"] == [x.nbytes, y.nbytes]
    assert meta["body"]["a"]["data"] == 0 and meta["body"]["b"]["data"] == 1
    _, _, _, bufs = peek_schema(payload)
    assert [bytes(b) for b in bufs] == [x.tobytes(), y.tobytes()]


# ------------------------------------------------------------------------------------------- rejections


def refused(key: str, payload: bytes, *words: str) -> WireError:
    with pytest.raises(WireError) as info:
        decode(key, payload)
    reason = info.value.reason
    assert reason == str(info.value)
    assert "\n" not in reason
    for word in words:
        assert word in reason, f"{word!r} not in {reason!r}"
    return info.value


def good_count() -> bytes:
    return encode(stamp(Count(value=3)))


@pytest.mark.parametrize("payload", [b"", b"BZ", b"BZ\x01\x00\x00\x00", b"XX\x01" + b"\x00" * 10, b"\x00" * 40],
                         ids=["empty", "two-bytes", "short-len", "wrong-magic", "zeros"])
def test_bad_magic(payload: bytes) -> None:
    e = refused("demo/count", payload, "magic")
    assert e.source is None


def test_bad_magic_version_byte() -> None:
    refused("demo/count", b"BZ\x02" + good_count()[3:], "magic")


def test_truncated_meta() -> None:
    payload = good_count()
    e = refused("demo/count", payload[: len(payload) - 5], "truncated")
    assert e.source is None


def test_length_beyond_payload() -> None:
    refused("demo/count", MAGIC + struct.pack("<I", 2**32 - 1) + b"{}", "truncated")


@pytest.mark.parametrize("raw", [b"{not json", b"\xff\xfe", b"[1, 2]", b"42", b'"schema"', b"{}", b'{"schema": "x"}',
                                 b"null"])
def test_unreadable_meta(raw: bytes) -> None:
    e = refused("demo/count", envelope(raw), "meta")
    assert e.source is None


@pytest.mark.parametrize("field,value", [("body", [1]), ("body", "x"), ("bufs", {"a": 1}), ("bufs", 3)])
def test_meta_of_the_wrong_shape(field: str, value: Any) -> None:
    meta = count_meta()
    meta[field] = value
    refused("demo/count", envelope(meta), "meta")


def test_trailing_bytes() -> None:
    refused("demo/count", good_count() + b"xyz", "3 trailing bytes")


def test_image_trailing_bytes() -> None:
    refused("bench/image", encode(stamp(Image(frame=_rgb))) + b"\x00", "trailing")


def test_buffers_shorter_than_declared() -> None:
    payload = encode(stamp(Image(frame=_rgb)))
    refused("bench/image", payload[:-1], "buffers do not match")


@pytest.mark.parametrize("sizes", [[-1], ["4"], [1.5], [None]])
def test_buffer_sizes_not_non_negative_ints(sizes: list[Any]) -> None:
    meta = count_meta()
    meta["bufs"] = sizes
    refused("demo/count", envelope(meta, b"\x00\x00\x00\x00"), "buffers do not match")


def test_array_refers_to_a_missing_buffer() -> None:
    meta = {"schema": Image.schema_name(), "v": 1, "bufs": [],
            "body": {"header": {"sim_time": 0, "seq": 1, "source": "test"},
                     "frame": {"dtype": "|u1", "shape": [2], "data": 0}}}
    e = refused("bench/image", envelope(meta), "missing buffer")
    assert e.source == "test"


@pytest.mark.parametrize("bad", ["0", None, 1.0, -1])
def test_array_buffer_index_not_an_index(bad: Any) -> None:
    meta = {"schema": Image.schema_name(), "v": 1, "bufs": [2],
            "body": {"header": {"sim_time": 0, "seq": 1, "source": "test"},
                     "frame": {"dtype": "|u1", "shape": [2], "data": bad}}}
    refused("bench/image", envelope(meta, b"ab"), "frame")


@pytest.mark.parametrize("shape,data", [([3, 3], b"\x00" * 4), ([2], b"\x00" * 3), ([0], b"\x00"), ([], b"")],
                         ids=["3x3-4", "2-3", "empty-1", "scalar-0"])
def test_array_bytes_not_matching_shape(shape: list[int], data: bytes) -> None:
    meta = {"schema": Image.schema_name(), "v": 1, "bufs": [len(data)],
            "body": {"header": {"sim_time": 0, "seq": 1, "source": "cam"},
                     "frame": {"dtype": "|u1", "shape": shape, "data": 0}}}
    e = refused("bench/image", envelope(meta, data), "frame", "do not fit")
    assert e.source == "cam"


@pytest.mark.parametrize("dtype", ["object", "|O", "<c16", "<U4", ">f8" if np.little_endian else "<f8", "V8", ""])
def test_array_with_unsupported_dtype(dtype: str) -> None:
    meta = {"schema": Image.schema_name(), "v": 1, "bufs": [8],
            "body": {"header": {"sim_time": 0, "seq": 1, "source": "cam"},
                     "frame": {"dtype": dtype, "shape": [1], "data": 0}}}
    refused("bench/image", envelope(meta, b"\x00" * 8), "frame", "dtype")


def test_array_with_negative_dimension() -> None:
    meta = {"schema": Image.schema_name(), "v": 1, "bufs": [0],
            "body": {"header": {"sim_time": 0, "seq": 1, "source": "cam"},
                     "frame": {"dtype": "|u1", "shape": [-1, 0], "data": 0}}}
    refused("bench/image", envelope(meta, b""), "frame", "negative")


def test_array_shape_beyond_int64_is_a_wire_error() -> None:
    meta = {"schema": Image.schema_name(), "v": 1, "bufs": [0],
            "body": {"header": {"sim_time": 0, "seq": 1, "source": "cam"},
                     "frame": {"dtype": "|u1", "shape": [2**70], "data": 0}}}
    refused("bench/image", envelope(meta, b""), "Image")


def test_array_shape_whose_size_overflows_int64_is_refused() -> None:
    meta = {"schema": Image.schema_name(), "v": 1, "bufs": [0],
            "body": {"header": {"sim_time": 0, "seq": 1, "source": "cam"},
                     "frame": {"dtype": "|u1", "shape": [2**32, 2**32], "data": 0}}}
    refused("bench/image", envelope(meta, b""), "frame")


def test_unknown_key() -> None:
    e = refused("no/such/key", good_count(), "no schema is declared", "no/such/key")
    assert e.source == "test"


def test_wrong_schema_for_key() -> None:
    e = refused("demo/processed", good_count(), "wrong schema", Count.schema_name(), Processed.schema_name())
    assert e.source == "test"


def test_metric_on_a_count_key_is_refused() -> None:
    refused("demo/count", encode(stamp(Metric(name="m", value=1.0))), "wrong schema")


def test_wrong_version_of_the_receiver(monkeypatch: pytest.MonkeyPatch) -> None:
    payload = good_count()  # v1
    monkeypatch.setattr(Count, "schema_version", 2)
    e = refused("demo/count", payload, "wrong schema version 1", "expected 2")
    assert e.source == "test"


@pytest.mark.parametrize("v", [0, 2, 99, "1", None])
def test_wrong_version_in_the_meta(v: Any) -> None:
    meta = count_meta()
    meta["v"] = v
    e = refused("demo/count", envelope(meta), "wrong schema version")
    assert e.source == "test"


@pytest.mark.parametrize("msg", [Count(value=1), stamp(Count(value=1), seq=0), stamp(Count(value=1), source="")],
                         ids=["unstamped", "seq-0", "no-source"])
def test_missing_header_stamp(msg: Message) -> None:
    refused("demo/count", encode(msg), "not stamped")


@pytest.mark.parametrize("header", [None, "h", [], {}, {"seq": 1}, {"source": "a"}, {"seq": 0, "source": "a"}])
def test_missing_or_unreadable_header(header: Any) -> None:
    meta = count_meta()
    if header is None:
        del meta["body"]["header"]
    else:
        meta["body"]["header"] = header
    refused("demo/count", envelope(meta), "not stamped")


def test_invalid_header_fields_are_reported() -> None:
    meta = count_meta(header={"sim_time": -1.0, "seq": 2, "source": "neg"})
    e = refused("demo/count", envelope(meta), "header.sim_time")
    assert e.source == "neg"


def test_non_string_source_is_not_reported() -> None:
    meta = count_meta(header={"sim_time": 0.0, "seq": 2, "source": 5})
    e = refused("demo/count", envelope(meta), "header.source")
    assert e.source is None


def test_extra_field() -> None:
    e = refused("demo/count", envelope(count_meta(bogus=1)), "bogus", "Extra inputs")
    assert e.source == "test"


def test_extra_field_in_the_header() -> None:
    meta = count_meta(header={"sim_time": 0.0, "seq": 2, "source": "test", "secret": 1})
    refused("demo/count", envelope(meta), "header.secret")


def test_missing_field() -> None:
    meta = count_meta()
    del meta["body"]["value"]
    refused("demo/count", envelope(meta), "value", "Field required")


def test_wrong_field_type() -> None:
    refused("demo/count", envelope(count_meta(value="three")), "value", "integer")


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), float("-inf")])
def test_non_finite_metric_value(bad: float) -> None:
    with pytest.raises(ValidationError):
        Metric(name="m", value=bad)  # no sender can build one...
    meta = {"schema": Metric.schema_name(), "v": 1, "bufs": [],
            "body": {"header": {"sim_time": 0.0, "seq": 1, "source": "liar"}, "name": "m", "value": bad, "unit": ""}}
    payload = envelope(meta, allow_nan=True)  # ...but a hand-made payload can carry NaN, which JSON parsers accept
    e = refused("metrics/liar/m", payload, "value")
    assert e.source == "liar"


def test_non_finite_sim_time() -> None:
    meta = count_meta(header={"sim_time": float("nan"), "seq": 1, "source": "test"})
    refused("demo/count", envelope(meta, allow_nan=True), "header.sim_time")


def test_encode_refuses_non_finite_values() -> None:
    bad = Metric(name="m", value=1.0).model_copy(update={"value": float("nan")})  # model_copy skips validation
    with pytest.raises(ValueError):
        encode(stamp(bad))


def test_deeply_nested_payload_is_a_wire_error() -> None:
    for depth in (300, 900, 5000, 100_000):
        nested = ("[" * depth + "]" * depth).encode()
        raw = (b'{"schema":"schemas.demo.Count","v":1,"bufs":[],"body":{"header":{"seq":1,"source":"deep"},'
               b'"value":' + nested + b"}}")
        e = refused("demo/count", envelope(raw))
        assert e.source in (None, "deep")


def test_reason_names_the_schema_and_counts_errors() -> None:
    meta = count_meta(value="x", bogus=1)
    refused("demo/count", envelope(meta), Count.schema_name(), "2 error(s)")


# ------------------------------------------------------------------------------------------------- fuzz


_ALL_KEYS = sorted(concrete(k) for k in KEYS.by_key) + ["unknown/key"]


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=200), st.sampled_from(_ALL_KEYS))
def test_fuzz_random_bytes(payload: bytes, key: str) -> None:
    try:
        decode(key, payload)
    except WireError:
        pass


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=200), st.binary(max_size=64), st.sampled_from(_ALL_KEYS))
def test_fuzz_random_bytes_behind_magic(meta: bytes, tail: bytes, key: str) -> None:
    try:
        decode(key, envelope(meta, tail))
    except WireError:
        pass


_json = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=4),
    max_leaves=20,
)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(EXAMPLES), st.data())
def test_fuzz_mutated_bodies(msg: Message, data: st.DataObject) -> None:
    """Valid envelopes whose body fields are replaced by arbitrary JSON: accepted only if valid."""
    payload = encode(stamp(msg))
    name, version, body, bufs = peek_schema(payload)
    field = data.draw(st.sampled_from(sorted(body) + ["extra"]))
    body = {**body, field: data.draw(_json)}
    meta = {"schema": name, "v": version, "body": body, "bufs": [len(b) for b in bufs]}
    mutated = envelope(meta, *(bytes(b) for b in bufs), allow_nan=True)
    try:
        got = decode(key_of(type(msg)), mutated)
    except WireError:
        return
    assert isinstance(got, type(msg))


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(EXAMPLES), st.data())
def test_fuzz_flipped_and_cut_bytes(msg: Message, data: st.DataObject) -> None:
    payload = bytearray(encode(stamp(msg)))
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(payload) - 1))
        payload[i] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(0, len(payload)))
    try:
        decode(key_of(type(msg)), bytes(payload[:cut]))
    except WireError:
        pass


# ------------------------------------------------------------------------------ frozen and strict models


def _fields(msg: BaseModel) -> dict[str, Any]:
    return {name: getattr(msg, name) for name in type(msg).model_fields}


@pytest.mark.parametrize("msg", EXAMPLES, ids=_ids)
def test_messages_are_frozen(msg: Message) -> None:
    for name in type(msg).model_fields:
        with pytest.raises(ValidationError, match="frozen"):
            setattr(msg, name, getattr(msg, name))
    with pytest.raises(ValidationError, match="frozen"):
        msg.header.seq = 5  # type: ignore[misc]


@pytest.mark.parametrize("msg", EXAMPLES, ids=_ids)
def test_messages_forbid_extra_fields(msg: Message) -> None:
    with pytest.raises(ValidationError, match="Extra inputs"):
        type(msg)(**_fields(msg), surplus=1)
    with pytest.raises(ValidationError, match="Extra inputs"):
        type(msg).model_validate({**msg.model_dump(), "surplus": 1})


def test_nested_models_are_frozen_and_strict() -> None:
    run_status = next(m for m in EXAMPLES if isinstance(m, RunStatus))
    geometry = next(m for m in EXAMPLES if isinstance(m, SceneGeometry))
    for model in (HEADER, _rgb, Counters(), run_status.actors[0], geometry.bodies[0], geometry.bodies[0].shapes[0]):
        with pytest.raises(ValidationError):
            setattr(model, next(iter(type(model).model_fields)), None)
        with pytest.raises(ValidationError, match="Extra inputs"):
            type(model)(**_fields(model), surplus=1)


def test_stamped_returns_a_new_message() -> None:
    msg = Count(value=1)
    sent = msg.stamped(HEADER)
    assert msg.header == Header() and sent.header == HEADER and sent.value == 1


def test_ndarray_to_numpy_is_read_only() -> None:
    a = _rgb.to_numpy()
    assert not a.flags.writeable
    with pytest.raises(ValueError):
        a[0, 0, 0] = 1
