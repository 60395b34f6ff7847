"""The grasper's reach for an object on a synthetic world: the open-loop posture comes from the learned arm-head
map at the object's gaze, the first Jacobian from the learned head-arm map, and Table 3.1's servo then drives the
hand marker's stereo features to the object's plus the approach offset."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from actors.grasper import COMMAND_KEY, Grasper, GrasperConfig, GrasperFrame, Step
from schemas.base import NDArray
from schemas.body import JointState
from schemas.grasp import REACH_KEY
from schemas.learning import GAZE_GOAL_KEY, ModelMessage
from schemas.vision import BlobFeatures, BlobObservation
from schemas.world import NearSpaceMap, NearSpaceObject
from skills import local_jacobians as lj
from skills import lwr

JOINTS = ["arm_1", "arm_2", "arm_3", "arm_4"]
F = 207.8
# A linear world: the gaze (pan, tilt, vergence) that fixates the hand is G @ q + g0; the image features of the
# hand, with the eyes holding the object's gaze, are the gaze offset in pixels.
G = np.array([[0.8, 0.2, 0.1, -0.3], [0.3, -0.7, 0.05, 0.4], [0.02, 0.05, 0.0, -0.06]])
G0 = np.array([0.1, -0.9, 0.1])


def gaze_of(q: np.ndarray) -> np.ndarray:
    return G @ q + G0


def features(gaze: np.ndarray, held: np.ndarray) -> np.ndarray:
    d = gaze - held
    return np.array([160.0 + F * d[0], 120.0 - F * d[1], 2.0 * F * d[2]])


def model(name: str, inputs: list[str], outputs: list[str], fn, xs: np.ndarray) -> ModelMessage:
    s = lwr.init(len(inputs), len(outputs), width=1.0, threshold=10.0)
    for x in xs:
        s = lwr.update(s, x, fn(x))
    return ModelMessage(map=name, version=1, kind="lwr", samples=len(xs), inputs=inputs, outputs=outputs,
                        params_json=json.dumps(lwr.to_dict(s)))


def learned_maps() -> tuple[ModelMessage, ModelMessage]:
    rng = np.random.default_rng(0)
    qs = rng.uniform(-1.2, 0.2, size=(300, 4))
    head_arm = model("head_arm", JOINTS, ["pan", "tilt", "vergence"], gaze_of, qs)
    # arm_head: (gaze, arm_3) -> (arm_1, arm_2, arm_4), the inverse with arm_3 free
    def inverse(x: np.ndarray) -> np.ndarray:
        g, q3 = x[:3], x[3]
        A = G[:, [0, 1, 3]]
        return np.linalg.solve(A, g - G0 - G[:, 2] * q3)
    xs = np.column_stack([np.array([gaze_of(q) for q in qs]), qs[:, 2]])
    arm_head = model("arm_head", ["pan", "tilt", "vergence", "arm_3"], ["arm_1", "arm_2", "arm_4"], inverse, xs)
    return arm_head, head_arm


def blobs(tick: int, hand: np.ndarray | None, obj: np.ndarray) -> BlobFeatures:
    def pair(y: np.ndarray, name: str) -> tuple[BlobObservation, BlobObservation]:
        u, v, disp = y
        return (BlobObservation(name=name, u=u + disp / 2, v=v, area=50.0, theta=0.0, at_border=False),
                BlobObservation(name=name, u=u - disp / 2, v=v, area=50.0, theta=0.0, at_border=False))
    lo, ro = pair(obj, "red")
    left, right = [lo], [ro]
    if hand is not None:
        lh, rh = pair(hand, "green")
        left.append(lh)
        right.append(rh)
    return BlobFeatures(tick=tick, left=left, right=right, lost=[])


def toy_frame(tick: int, q: np.ndarray, hand: np.ndarray, obj_y: np.ndarray, contact: dict[str, bool]) -> GrasperFrame:
    """The toy world's tick: the arm at ``q``, the hand and the object at these stereo features, these touches."""
    from schemas.body import Touch

    touch = Touch(tick=tick, sensors=list(contact), force=NDArray.from_numpy(np.array(list(contact.values()), float)),
                  contact=list(contact.values()), threshold_n=0.05)
    js = JointState(tick=tick, names=JOINTS, q=NDArray.from_numpy(q), dq=NDArray.from_numpy(np.zeros(4)))
    return GrasperFrame(tick=tick, joints=js, blobs=blobs(tick, hand, obj_y), touch=touch)


def obey(cmd, q: np.ndarray) -> tuple[np.ndarray, bool | None]:
    """A perfect arm and hand: the arm joints to the command's, and whether the fingers closed (None: the command
    does not move them)."""
    named = dict(zip(cmd.names, cmd.values, strict=True))
    closed = named["m_fingers"] > 0.5 if "m_fingers" in named else None
    return np.array([named.get(j, q[i]) for i, j in enumerate(JOINTS)]), closed


def ready(actor: Grasper) -> tuple[NearSpaceObject, np.ndarray]:
    """Give ``actor`` the learned maps and a map with one red object; returns the object and its gaze."""
    for m in learned_maps():
        actor.on_model(m)
    obj_gaze = gaze_of(np.array([-0.5, -0.4, -0.6, -1.0]))
    obj = NearSpaceObject(id="red", colour="red", pan=float(obj_gaze[0]), tilt=float(obj_gaze[1]),
                          vergence=float(obj_gaze[2]), distance_m=0.45, head_xyz=(0.4, 0.1, 0.3),
                          last_seen_tick=0, within_reach=True)
    actor.on_near_space(NearSpaceMap(tick=0, objects=[obj], complete=True))
    return obj, obj_gaze


def test_reaches_open_loop_then_servoes_the_hand_to_the_object() -> None:
    actor = Grasper(GrasperConfig(trials=1, settle_ticks=2, servo_ticks=1, max_iterations=60))
    obj, obj_gaze = ready(actor)
    q = np.array([-0.617, -0.488, -0.84, -1.523])
    commands, reaches, gaze_goals = [], [], []
    for tick in range(200):
        js = JointState(tick=tick, names=JOINTS, q=NDArray.from_numpy(q), dq=NDArray.from_numpy(np.zeros(4)))
        hand = features(gaze_of(q), obj_gaze)
        frame = GrasperFrame(tick=tick, joints=js, blobs=blobs(tick, hand, features(obj_gaze, obj_gaze)))
        for key, msg in actor.on_clock(tick, frame) or []:
            if key == COMMAND_KEY:
                commands.append(msg)
                q = np.array([dict(zip(msg.names, msg.values, strict=True)).get(j, q[i])
                              for i, j in enumerate(JOINTS)])  # a perfect arm
            elif key == REACH_KEY:
                reaches.append(msg)
                q_servoed = q.copy()
            elif key == GAZE_GOAL_KEY:
                gaze_goals.append(msg)
        if actor.state.step == Step.DONE:
            break
    assert gaze_goals[0].hold and gaze_goals[0].pan == obj.pan  # the eyes hold the object while the arm reaches
    (reach,) = reaches
    assert reach.object == "red" and reach.outcome == "converged"
    assert reach.open_loop_error_px is not None and reach.open_loop_error_px < 15  # the learned map is good
    assert reach.error_px[-1] < 3.0 and reach.servo_iterations <= 30
    # the hand ends approach_px above the object in the image
    final = features(gaze_of(q_servoed), obj_gaze)
    np.testing.assert_allclose(final[1], features(obj_gaze, obj_gaze)[1] - 30.0, atol=3.0)
    assert actor.state.step == Step.DONE and not gaze_goals[-1].hold
    # then it retreated upwards (the lift primitive: the elbow flexed from where the servo ended) and went to rest
    arm = [c for c in commands if "arm_1" in c.names]
    np.testing.assert_allclose(arm[-1].values, list(GrasperConfig().rest.values()))
    np.testing.assert_allclose(arm[-2].values, q_servoed + [0.0, 0.0, 0.0, -0.4], atol=1e-9)
    # and it came to the object from the open-loop posture raised the same way
    np.testing.assert_allclose(np.array(arm[2].values) - arm[3].values, [0.0, 0.0, 0.0, -0.4], atol=1e-6)


def test_the_open_loop_reach_can_go_down_a_ramp_to_the_same_posture() -> None:
    """``reach_ramp_ticks``: the reach from the via posture goes to the open-loop posture along a straight line in
    joint space, one step a tick, instead of one command the drives follow as fast as they can (which threw a
    block in a program replay); it ends where the single command goes, and the servo starts from there."""
    def run(ramp: int):
        actor = Grasper(GrasperConfig(trials=1, settle_ticks=2, servo_ticks=1, max_iterations=60,
                                      reach_ramp_ticks=ramp))
        obj, obj_gaze = ready(actor)
        q = np.array([-0.617, -0.488, -0.84, -1.523])
        arm, reaches = [], []
        for tick in range(200):
            js = JointState(tick=tick, names=JOINTS, q=NDArray.from_numpy(q), dq=NDArray.from_numpy(np.zeros(4)))
            frame = GrasperFrame(tick=tick, joints=js,
                                 blobs=blobs(tick, features(gaze_of(q), obj_gaze), features(obj_gaze, obj_gaze)))
            for key, msg in actor.on_clock(tick, frame) or []:
                if key == COMMAND_KEY and "arm_1" in msg.names:
                    q = np.array([dict(zip(msg.names, msg.values, strict=True))[j] for j in JOINTS])
                    arm.append(q)
                elif key == REACH_KEY:
                    reaches.append(msg)
            if reaches:
                break
        return arm, reaches[0]

    one, reach_one = run(0)
    ramped, reach_ramped = run(5)
    via, posture = one[2], one[3]  # (after the rest posture, sent twice)
    np.testing.assert_allclose(ramped[2], via)
    assert not np.allclose(via, posture)
    np.testing.assert_allclose(ramped[3:8], [via + k / 5 * (posture - via) for k in range(1, 6)], atol=1e-9)
    assert reach_ramped.open_loop_error_px == pytest.approx(reach_one.open_loop_error_px)
    assert reach_ramped.tick_open_loop > reach_one.tick_open_loop  # four ticks more on the way down


@pytest.mark.parametrize("first", ["palm", "index"])
def test_after_the_servo_it_approaches_until_touch_closes_lifts_and_judges(first: str) -> None:
    """A power grasp closes when the palm touches; a finger touching first lets the approach go on
    ``touch_patience`` iterations, then it closes anyway."""
    from schemas.grasp import TRIAL_KEY

    sensors = ["thumb", "index", "middle", "ring", "little", "palm"]
    from actors.grasper import SHAPES

    toy_power = SHAPES["power"].model_copy(update={"offset_px": (0.0, 0.0, 0.0)})  # the toy hand grasps at its marker
    actor = Grasper(GrasperConfig(trials=1, settle_ticks=2, servo_ticks=1, max_iterations=60, grasp=True,
                                  grasp_types=["power"], close_ticks=3, lift_iterations=12,
                                  lift_rad={"arm_4": 0.25}, grasp_lift_rad=None,  # what raises the toy hand
                                  shapes={"power": toy_power, "precision": SHAPES["precision"]}))
    obj, obj_gaze = ready(actor)
    q = np.array([-0.617, -0.488, -0.84, -1.523])
    obj_y = features(obj_gaze, obj_gaze)
    closed, grasped_offset, hand_cmds, trials, touching_approach = False, None, [], [], 0
    for tick in range(400):
        hand = features(gaze_of(q), obj_gaze)
        # A toy world: the hand touches the object once it is within 12 px above it; a closed hand holds it.
        if grasped_offset is not None:
            obj_y = hand + grasped_offset  # held: it moves with the hand
        touching = hand[1] >= obj_y[1] - 12.0
        if closed and touching and grasped_offset is None:
            grasped_offset = obj_y - hand
        contact = [touching and closed or (touching and s == first) for s in sensors]
        touching_approach += touching and actor.state.step == Step.APPROACH
        frame = toy_frame(tick, q, hand, obj_y, dict(zip(sensors, contact, strict=True)))
        for key, msg in actor.on_clock(tick, frame) or []:
            if key == COMMAND_KEY:
                named = dict(zip(msg.names, msg.values, strict=True))
                if "m_fingers" in named:
                    hand_cmds.append(named)
                    closed = named["m_fingers"] > 0.5
                q = np.array([named.get(j, q[i]) for i, j in enumerate(JOINTS)])
            elif key == TRIAL_KEY:
                trials.append(msg)
        if actor.state.step == Step.DONE:
            break
    (trial,) = trials
    assert trial.grasp == "power" and trial.success, trial.reason
    assert trial.rise_px[0] is not None and trial.rise_px[0] >= 10.0
    # open (pre-shaped) while reaching, closed on touch, opened after
    assert [c["m_fingers"] > 1.0 for c in hand_cmds] == [False, True, False]
    assert trial.tick_closed is not None and trial.tick_end is not None
    assert trial.tick_end - trial.tick_closed >= 12 + 30  # the lift, then 1 s held
    assert touching_approach == (1 if first == "palm" else GrasperConfig().touch_patience + 1)


def test_a_joint_the_body_clamped_sits_out_the_servo_for_a_while() -> None:
    from schemas.body import MotorState

    actor = Grasper(GrasperConfig(trials=1, settle_ticks=2, servo_ticks=1, max_iterations=60, block_ticks=4,
                                  tolerance_px=0.5))
    obj, obj_gaze = ready(actor)
    q = np.array([-0.617, -0.488, -0.84, -1.523])
    arm_1_moves = []
    for tick in range(120):
        js = JointState(tick=tick, names=JOINTS, q=NDArray.from_numpy(q), dq=NDArray.from_numpy(np.zeros(4)))
        clamped = ["arm_1"] if actor.state.step == Step.SERVO else []  # arm_1 at its limit while servoing
        motors = MotorState(tick=tick, names=JOINTS, position=NDArray.from_numpy(q), target=NDArray.from_numpy(q),
                            effort=NDArray.from_numpy(np.zeros(4)), clamped=clamped)
        frame = GrasperFrame(tick=tick, joints=js, motors=motors,
                             blobs=blobs(tick, features(gaze_of(q), obj_gaze), features(obj_gaze, obj_gaze)))
        servoing = actor.state.step == Step.SERVO
        reaching = actor.state.step in (Step.VIA, Step.REST)
        for key, msg in actor.on_clock(tick, frame) or []:
            if key == COMMAND_KEY and "arm_1" in msg.names:
                new = np.array([dict(zip(msg.names, msg.values, strict=True))[j] for j in JOINTS])
                if reaching:  # an open loop that misses: the servo has work to do
                    new = new + np.array([0.0, 0.25, 0.0, 0.3])
                if servoing and actor.state.step == Step.SERVO and actor.state.blocked:  # a servo step
                    arm_1_moves.append(abs(new[0] - q[0]))
                q = new
        if actor.state.step == Step.DONE:
            break
    assert len(arm_1_moves) >= 3 and max(arm_1_moves) == 0.0  # never moved while blocked
    assert actor.state.trial == 1


def _toy_reach(actor: Grasper):
    """The reach in the linear toy world, its open loop missing by (0, 0.25, 0, 0.3) rad: yields ``(tick, key,
    msg, q)`` for each of the actor's outputs (``q``: the joints it was given), then obeys the arm's commands."""
    _, obj_gaze = ready(actor)
    q = np.array([-0.617, -0.488, -0.84, -1.523])
    for tick in range(200):
        js = JointState(tick=tick, names=JOINTS, q=NDArray.from_numpy(q), dq=NDArray.from_numpy(np.zeros(4)))
        frame = GrasperFrame(tick=tick, joints=js,
                             blobs=blobs(tick, features(gaze_of(q), obj_gaze), features(obj_gaze, obj_gaze)))
        reaching = actor.state.step in (Step.VIA, Step.REST)
        for key, msg in actor.on_clock(tick, frame) or []:
            yield tick, key, msg, q
            if key == COMMAND_KEY and "arm_1" in msg.names:
                q = np.array([dict(zip(msg.names, msg.values, strict=True))[j] for j in JOINTS])
                q = q + (np.array([0.0, 0.25, 0.0, 0.3]) if reaching else 0.0)


def _first_servo_step(actor: Grasper) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_toy_reach` to the servo's first command: the joints then, the command's displacement and the
    Jacobian the servo inverted."""
    for _, key, msg, q in _toy_reach(actor):
        if key == COMMAND_KEY and "arm_1" in msg.names and actor.state.step == Step.SERVO:
            servo = lj.LocalJacobiansState.from_dict(actor.state.servo)
            assert servo.active is not None
            new = np.array([dict(zip(msg.names, msg.values, strict=True))[j] for j in JOINTS])
            return q, new - q, servo.regions[servo.active].J
    raise AssertionError("no servo step")


def test_the_reach_moves_a_joint_near_its_range_end_back_in_the_servos_null_space() -> None:
    """arm_1's lower limit put at -0.5 rad, the reach's arm_1 just above it: with a margin of 0.15 the servo's
    step is the plain one plus a move that raises arm_1 and leaves the hand's features where they were (to first
    order, with the servo's own Jacobian); off the band it is the plain step."""
    ranges = {**GrasperConfig().joint_ranges, "arm_1": (-0.5, 2.356)}
    common = dict(trials=1, settle_ticks=2, servo_ticks=1, joint_ranges=ranges)
    q, plain, J = _first_servo_step(Grasper(GrasperConfig(**common)))
    q_a, avoid, J_a = _first_servo_step(Grasper(GrasperConfig(**common, limit_margin_rad=0.15)))
    np.testing.assert_allclose(q_a, q)
    np.testing.assert_allclose(J_a, J)
    assert -0.5 < q[0] < -0.35  # in the band: the case the avoidance is for
    extra = avoid - plain
    assert extra[0] > 0.002
    # (the inversion's truncation leaves the weakest direction in the null space too: not exactly zero) a tenth of
    # what arm_1 alone moved as far would do
    assert np.linalg.norm(J @ extra) < 0.1 * np.linalg.norm(J[:, 0]) * np.linalg.norm(extra)
    # the robot's own range (arm_1 from -0.785): no joint within the margin, the plain step
    _, far, _ = _first_servo_step(Grasper(GrasperConfig(trials=1, settle_ticks=2, servo_ticks=1,
                                                        limit_margin_rad=0.15)))
    np.testing.assert_allclose(far, plain)


@pytest.mark.parametrize("accept", [None, 60.0])
def test_a_reach_that_stalls_near_its_target_goes_on_to_the_approach_with_reach_accept_px(accept: float | None) -> None:
    """Two servo iterations, a tolerance of 0.5 px: the reach ends unreachable a few px off. Without
    ``reach_accept_px`` that is a failed trial (no grasp without the hand at the object); within it the approach
    starts from there."""
    from schemas.grasp import TRIAL_KEY

    actor = Grasper(GrasperConfig(trials=1, settle_ticks=2, servo_ticks=1, max_iterations=2, tolerance_px=0.5,
                                  grasp=True, grasp_types=["power"], reach_accept_px=accept))
    reach, trials, reach_tick = None, [], None
    for tick, key, msg, _ in _toy_reach(actor):
        if reach_tick is not None and tick > reach_tick:
            break  # (the trial's verdict comes in the reach's tick)
        if key == REACH_KEY:
            reach, reach_tick = msg, tick
        elif key == TRIAL_KEY:
            trials.append(msg)
    assert reach is not None and reach.outcome == "unreachable"
    assert 0.5 < reach.error_px[-1] < 60.0
    if accept is None:
        assert [t.reason for t in trials] == ["reach unreachable"] and actor.state.step != Step.APPROACH
    else:
        assert trials == [] and actor.state.step == Step.APPROACH


@pytest.mark.parametrize("oriented", [False, True])
def test_a_precision_grip_backs_off_ramps_and_holds_once_thumb_and_index_touch(oriented: bool) -> None:
    from actors.grasper import ORIENTED_PRECISION, SHAPES

    actor = Grasper(GrasperConfig(grasp=True, grasp_types=["precision"], oriented_precision=oriented))
    shape = actor._shape()
    assert shape is (ORIENTED_PRECISION if oriented else SHAPES["precision"])
    squeeze = shape.hold_squeeze.get("m_index", 0.0)
    assert (squeeze > 0.0) is oriented
    assert shape.back_off and shape.close_ramp_ticks == 20 and shape.hold_on == ("thumb", "index")
    back = np.array([-0.6, -0.4, -0.8, -1.1])
    (key, first), = actor._close_step(["thumb"], back)  # the touch: back up to the previous posture, start closing
    named = dict(zip(first.names, first.values, strict=True))
    np.testing.assert_allclose([named[j] for j in JOINTS], back)
    index = [named["m_index"]]
    for k in range(1, 6):  # ramping on while only the thumb touches
        actor.state.close_k = k
        (_, msg), = actor._close_step(["thumb"], None)
        assert msg.names == list(shape.close)  # the hand only
        index.append(dict(zip(msg.names, msg.values, strict=True))["m_index"])
    assert np.all(np.diff(index) > 0) and index[-1] < shape.close["m_index"]
    np.testing.assert_allclose(index[0], 0.4 + (1.57 - 0.4) / 20)
    actor.state.close_k = 6  # thumb and index on the object: the targets stay where they were
    assert actor._close_step(["thumb", "index"], None) is None
    # (held where they were, plus the shape's squeeze)
    assert actor.state.hand_hold is not None
    assert actor.state.hand_hold["m_index"] == pytest.approx(index[-1] + squeeze)
    actor.state.close_k = 15
    assert actor._close_step(["index"], None) is None
    assert actor.state.hand_hold["m_index"] == pytest.approx(index[-1] + squeeze)


def test_a_point_offset_is_linear_in_the_gaze() -> None:
    from actors.grasper import PointOffset

    p = PointOffset(at_ref=(1.0, 2.0, 3.0), gaze_ref=(0.5, -0.9), slope=((10.0, 0.0), (0.0, -20.0), (1.0, 1.0)))
    np.testing.assert_allclose(p.at(0.5, -0.9), [1.0, 2.0, 3.0])
    np.testing.assert_allclose(p.at(0.6, -0.8), [2.0, 0.0, 3.2], atol=1e-12)


def test_the_oriented_precision_approach_probes_its_jacobian_then_descends_only_when_aligned(monkeypatch) -> None:
    """The orienting task (ORIENTED_PRECISION): one exploratory move per joint measures the Jacobian of the thumb
    tip's and the marker's stereo features; then the target goes from above the object towards the touch, one
    ``1 / descend_steps`` per iteration with both points within ``align_px`` of it, and not while they are not."""
    from actors.grasper import ORIENTED_PRECISION

    actor = Grasper(GrasperConfig(grasp=True, grasp_types=["precision"], oriented_precision=True, servo_ticks=1,
                                  orient_joints=[]))
    obj, obj_gaze = ready(actor)
    assert actor._shape() is ORIENTED_PRECISION
    actor.state.object = obj.id
    q = np.array([-0.6, -0.4, -0.8, -1.1])
    actor.state.servo = lj.init_state(actor._params(), actor._first_jacobian(q)).to_dict()
    actor._finish(0, lj.replace(lj.LocalJacobiansState.from_dict(actor.state.servo), outcome="converged"))
    start = actor.config.descend_from
    assert actor.state.step == Step.APPROACH and actor.state.descent == start < 0.0
    y_obj = np.array([160.0, 120.0, 0.0])
    actor.state.object_y = y_obj.tolist()
    # a toy hand: both points' features linear in the joints
    A = np.random.default_rng(3).normal(0.0, 60.0, size=(6, 4))  # [px/rad]
    y0 = actor._point_target(y_obj) - A @ np.array([0.1, -0.05, 0.08, 0.02])  # above it at q + that: 10 px off
    seen: dict[str, np.ndarray] = {"q": q}
    monkeypatch.setattr(Grasper, "_hand_point", lambda self, frame: (y0 + A @ (seen["q"] - q))[:3])

    def tick(t: int) -> None:
        marker = (y0 + A @ (seen["q"] - q))[3:]
        js = JointState(tick=t, names=JOINTS, q=NDArray.from_numpy(seen["q"]), dq=NDArray.from_numpy(np.zeros(4)))
        frame = GrasperFrame(tick=t, joints=js, blobs=blobs(t, marker, y_obj))
        for key, msg in actor.on_clock(t, frame) or []:
            if key == COMMAND_KEY:
                named = dict(zip(msg.names, msg.values, strict=True))
                seen["q"] = np.array([named.get(j, seen["q"][i]) for i, j in enumerate(JOINTS)])

    for t in range(1, 6):  # the first observation, then one move per joint
        tick(t)
    assert actor.state.probe_k == 4 and actor.state.point_region is not None
    J0 = lj.Region.from_dict(actor.state.point_region).J
    np.testing.assert_allclose(J0, A, atol=1e-6)  # the exploratory moves measured it
    q_probed = seen["q"].copy()
    tick(6)  # misaligned: the servo moves, the target stays above the object
    assert actor.state.descent == start and not np.allclose(seen["q"], q_probed)
    for t in range(7, 60):
        tick(t)
        if actor.state.descent > start:
            break
    assert start < actor.state.descent <= start + 1.0 / actor.config.descend_steps + 1e-9
    actor.state.descent = 0.0
    above = actor._point_target(y_obj)
    actor.state.descent = 1.0
    touch = actor._point_target(y_obj)
    shape = ORIENTED_PRECISION
    np.testing.assert_allclose(touch[:3] - y_obj, shape.point_touch.at(obj.pan, obj.tilt))
    np.testing.assert_allclose(touch[3:] - y_obj, shape.marker_touch.at(obj.pan, obj.tilt))
    assert touch[1] > above[1] + 3.0  # the way down is down in the image


def _held_beside_its_target(actor: Grasper) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``actor`` (a precision grip's two-point approach) at the start of its approach over an object at the image
    centre: the arm joints, the object's features, and both hand points' features with the grip point 25 px beside
    its target (the tests keep the hand there)."""
    obj, _ = ready(actor)
    actor.state.object = obj.id
    q = np.array([-0.6, -0.4, -0.8, -1.1])
    actor.state.servo = lj.init_state(actor._params(), actor._first_jacobian(q)).to_dict()
    actor._finish(0, lj.replace(lj.LocalJacobiansState.from_dict(actor.state.servo), outcome="converged"))
    y_obj = np.array([160.0, 120.0, 0.0])
    actor.state.object_y = y_obj.tolist()
    far = actor._point_target(y_obj).copy()
    far[:3] += [25.0, 0.0, 0.0]
    return q, y_obj, far


def test_an_oriented_approach_that_finds_no_touch_says_why_in_its_verdict(monkeypatch) -> None:
    """The two-point approach's verdict "no touch" names how far down it got, the grip point's last distance
    from its target, and its iterations with a hand point unseen, with no step and aligned: what a replay's
    failed grasp is diagnosed from (the recording's images are JPEG, in which the hand's colour test fails)."""
    from schemas.grasp import TRIAL_KEY

    actor = Grasper(GrasperConfig(grasp=True, grasp_types=["precision"], oriented_precision=True, servo_ticks=1,
                                  orient_joints=[], oriented_iterations=12))
    q, y_obj, far = _held_beside_its_target(actor)
    views = iter([None] * 3 + [far[:3]] * 100)  # a hand point unseen in the first three iterations
    monkeypatch.setattr(Grasper, "_hand_point", lambda self, frame: next(views))
    verdicts = []
    for t in range(1, 40):
        js = JointState(tick=t, names=JOINTS, q=NDArray.from_numpy(q), dq=NDArray.from_numpy(np.zeros(4)))
        out = actor.on_clock(t, GrasperFrame(tick=t, joints=js, blobs=blobs(t, far[3:], y_obj))) or []
        verdicts += [m for k, m in out if k == TRIAL_KEY]
        if verdicts:
            break
    (trial,) = verdicts
    assert not trial.success and trial.reason.startswith("no touch while approaching: ")
    assert f"{actor.config.descend_from:.2f} of the way down" in trial.reason  # never aligned: never descended
    assert "the grip point 25.0 px from its target" in trial.reason
    unseen, still, aligned = actor.state.approach_counts
    assert unseen >= 1 and aligned == 0 and unseen + still <= 12
    assert f"{unseen} with a hand point unseen, {still} with no step, 0 aligned" in trial.reason


def test_a_stalled_oriented_approach_is_raised_and_probed_anew_once(monkeypatch) -> None:
    """``stall_iterations``: the grip point held 25 px from its target (a finger against the block holds the
    hand) for that many iterations: the hand is raised by the lift primitive, the descent starts again and the two
    points' Jacobian is probed anew, ``max_stalls`` times; the verdict says so."""
    from schemas.grasp import TRIAL_KEY

    actor = Grasper(GrasperConfig(grasp=True, grasp_types=["precision"], oriented_precision=True, servo_ticks=1,
                                  settle_ticks=1, orient_joints=[], oriented_iterations=40, stall_iterations=6,
                                  max_stalls=1))
    q, y_obj, far = _held_beside_its_target(actor)
    monkeypatch.setattr(Grasper, "_hand_point", lambda self, frame: far[:3])
    verdicts, arm, probes = [], [], []
    for t in range(1, 120):
        js = JointState(tick=t, names=JOINTS, q=NDArray.from_numpy(q), dq=NDArray.from_numpy(np.zeros(4)))
        out = actor.on_clock(t, GrasperFrame(tick=t, joints=js, blobs=blobs(t, far[3:], y_obj))) or []
        probes.append(actor.state.probe_k)
        arm += [np.array([dict(zip(m.names, m.values, strict=True))[j] for j in JOINTS])
                for k, m in out if k == COMMAND_KEY and "arm_1" in m.names]
        verdicts += [m for k, m in out if k == TRIAL_KEY]
        if verdicts:
            break
    (trial,) = verdicts
    assert actor.state.stalls == 1
    raised = q + np.array([actor.config.lift_rad.get(j, 0.0) for j in JOINTS])
    assert any(np.allclose(a, raised) for a in arm)  # the lift primitive from where the hand was held
    n = len(actor._approach_joints())
    restarts = [i for i in range(1, len(probes)) if probes[i] < probes[i - 1]]
    assert len(restarts) == 1 and max(probes) == n  # probed at the start and once more after the stall
    assert trial.reason.endswith("; raised and probed anew 1 time after stalling")


def test_the_oriented_approach_keeps_the_most_complete_view_and_ignores_touches_far_above(monkeypatch) -> None:
    """The hand coming over a small object hides part of it: the object's features are taken from its largest
    blob since the gaze hold; a finger touching the table long before the planned touch does not close the hand."""
    from schemas.body import Touch
    from schemas.vision import BlobObservation

    actor = Grasper(GrasperConfig(grasp=True, grasp_types=["precision"], oriented_precision=True, orient_joints=[]))
    obj, _ = ready(actor)
    actor.state.object = obj.id

    def seen(area: float, u: float) -> BlobFeatures:
        left = [BlobObservation(name="red", u=u + 1.0, v=120.0, area=area, theta=0.0, at_border=False)]
        right = [BlobObservation(name="red", u=u - 1.0, v=120.0, area=area, theta=0.0, at_border=False)]
        return BlobFeatures(tick=0, left=left, right=right, lost=[])

    actor._see_object(seen(40.0, 160.0))
    actor._see_object(seen(25.0, 150.0))  # half hidden: its centre shifted, not kept
    assert actor.state.object_seen == pytest.approx([160.0, 120.0, 2.0]) and actor.state.object_area == 40.0
    actor._see_object(seen(41.0, 159.0))
    assert actor.state.object_seen == pytest.approx([159.0, 120.0, 2.0])

    q = np.array([-0.6, -0.4, -0.8, -1.1])
    actor.state.servo = lj.init_state(actor._params(), actor._first_jacobian(q)).to_dict()
    actor._finish(0, lj.replace(lj.LocalJacobiansState.from_dict(actor.state.servo), outcome="converged"))
    actor.state.object_y = [160.0, 120.0, 0.0]
    monkeypatch.setattr(Grasper, "_hand_point", lambda self, frame: None)
    sensors = ["thumb", "index", "middle", "ring", "little", "palm"]
    contact = [s == "thumb" for s in sensors]
    touch = Touch(tick=1, sensors=sensors, force=NDArray.from_numpy(np.array(contact, dtype=float)),
                  contact=contact, threshold_n=0.05)
    js = JointState(tick=1, names=JOINTS, q=NDArray.from_numpy(q), dq=NDArray.from_numpy(np.zeros(4)))
    frame = GrasperFrame(tick=1, joints=js, blobs=blobs(1, np.array([170.0, 100.0, 2.0]), np.array([160., 120, 0])),
                         touch=touch)
    actor._grasp_step(1, q, frame)
    assert actor.state.step == Step.APPROACH  # far above the planned touch: not a grasp's touch
    actor.state.descent = actor.config.touch_from
    actor._grasp_step(2, q, frame)
    assert actor.state.step == Step.CLOSE


def test_the_oriented_approach_with_the_wrist_meets_both_points_where_the_arm_alone_cannot(monkeypatch) -> None:
    """``orient_joints``: the wrist joins the two-point approach; the probe measures all six columns, the commands
    name arm_5 and arm_6, and with six joints for six features both the thumb tip and the marker reach a target
    the four arm joints alone leave the marker short of."""
    rng = np.random.default_rng(5)
    A = rng.normal(0.0, 60.0, size=(6, 6))  # [px/rad] both points' features, linear in the six joints
    names = [*JOINTS, "arm_5", "arm_6"]

    def run(orient_joints: list[str]) -> tuple[Grasper, np.ndarray, np.ndarray, set[str]]:
        actor = Grasper(GrasperConfig(grasp=True, grasp_types=["precision"], oriented_precision=True, servo_ticks=1,
                                      orient_joints=orient_joints, descend_steps=1000))
        obj, _ = ready(actor)
        actor.state.object = obj.id
        q = np.array([-0.6, -0.4, -0.8, -1.1, -0.8, 0.1])
        actor.state.servo = lj.init_state(actor._params(), actor._first_jacobian(q[:4])).to_dict()
        actor._finish(0, lj.replace(lj.LocalJacobiansState.from_dict(actor.state.servo), outcome="converged"))
        y_obj = np.array([160.0, 120.0, 0.0])
        actor.state.object_y = y_obj.tolist()
        target = actor._point_target(y_obj)
        y0 = target - A @ np.array([0.1, -0.05, 0.08, 0.02, 0.1, -0.1])  # reachable with the wrist only
        seen = {"q": q.copy()}
        named_seen: set[str] = set()
        monkeypatch.setattr(Grasper, "_hand_point", lambda self, frame: (y0 + A @ (seen["q"] - q))[:3])
        for t in range(1, 80):
            marker = (y0 + A @ (seen["q"] - q))[3:]
            js = JointState(tick=t, names=names, q=NDArray.from_numpy(seen["q"]), dq=NDArray.from_numpy(np.zeros(6)))
            for key, msg in actor.on_clock(t, GrasperFrame(tick=t, joints=js, blobs=blobs(t, marker, y_obj))) or []:
                if key == COMMAND_KEY:
                    named = dict(zip(msg.names, msg.values, strict=True))
                    named_seen |= set(named)
                    seen["q"] = np.array([named.get(j, seen["q"][i]) for i, j in enumerate(names)])
            actor.state.descent = actor.config.descend_from  # hold the target above the object
        y = y0 + A @ (seen["q"] - q)
        return actor, y, actor._point_target(y_obj), named_seen

    actor, y, target, named = run(["arm_5", "arm_6"])
    assert {"arm_5", "arm_6"} <= named
    np.testing.assert_allclose(lj.Region.from_dict(actor.state.point_region).J.shape, (6, 6))
    assert np.linalg.norm(y[:3] - target[:3]) < 0.5 and np.linalg.norm(y[3:] - target[3:]) < 0.5
    _, y4, target4, named4 = run([])
    assert not {"arm_5", "arm_6"} & named4
    assert np.linalg.norm(y4[:3] - target4[:3]) < 0.5  # the approach first
    assert np.linalg.norm(y4[3:] - target4[3:]) > 2.0  # the orientation short without the wrist


@pytest.mark.parametrize("oriented", [True, False])
def test_the_two_point_approach_waits_longer_for_an_object_the_hand_hides(oriented: bool, monkeypatch) -> None:
    """The object unseen for ``occluded_iterations`` + 5 approach iterations: the marker's approach judges it lost
    (knocked away: the trial fails and the map is made anew); the two-point approach goes on with the object's
    most complete view, up to ``oriented_occluded_iterations``."""
    actor = Grasper(GrasperConfig(grasp=True, grasp_types=["precision"], oriented_precision=oriented,
                                  orient_joints=[]))
    obj, _ = ready(actor)
    actor.state.object = obj.id
    q = np.array([-0.6, -0.4, -0.8, -1.1])
    actor.state.servo = lj.init_state(actor._params(), actor._first_jacobian(q)).to_dict()
    actor._finish(0, lj.replace(lj.LocalJacobiansState.from_dict(actor.state.servo), outcome="converged"))
    actor.state.object_y = actor.state.object_seen = [160.0, 120.0, 0.0]
    actor.state.probe_k = len(actor.config.joints)  # probed
    monkeypatch.setattr(Grasper, "_hand_point", lambda self, frame: None)
    js = JointState(tick=1, names=JOINTS, q=NDArray.from_numpy(q), dq=NDArray.from_numpy(np.zeros(4)))
    hand_only = BlobFeatures(tick=1, left=[BlobObservation(name="green", u=171.0, v=100.0, area=50.0, theta=0.0,
                                                           at_border=False)],
                             right=[BlobObservation(name="green", u=169.0, v=100.0, area=50.0, theta=0.0,
                                                    at_border=False)], lost=[])
    out: list = []
    for t in range(actor.config.occluded_iterations + 5):
        out = actor._grasp_step(t, q, GrasperFrame(tick=t, joints=js, blobs=hand_only)) or []
        if actor.state.step != Step.APPROACH:
            break
    lost = any(getattr(m, "reason", None) == "object lost while approaching" for _, m in out)
    assert lost is not oriented and (actor.state.step == Step.APPROACH) is oriented
    assert actor.config.oriented_occluded_iterations > actor.config.occluded_iterations + 5


def test_the_two_point_lift_takes_both_points_back_up_the_way_down(monkeypatch) -> None:
    """After a two-point approach closed the hand at ``descent``, the lift servoes both points by the way
    down's feature-space line, back up to ``lift_to``, relative to where they were at the close (the closed thumb
    tip is not the open one's); the primitive (the elbow flexing) is not used."""
    error, way_up, commanded = _two_point_lift(monkeypatch, sag=0.0, lead=0.1)
    assert {"arm_5", "arm_6"} <= commanded  # the wrist keeps the hand's turn
    assert way_up[1] < -3.0 and way_up[4] < -3.0  # up in the image, both points
    assert error < 0.5

def _two_point_lift(monkeypatch, sag: float, lead: float) -> tuple[float, np.ndarray, set[str]]:
    """The two-point lift in a linear world whose arm stops ``sag`` [rad] short of each command (on every joint,
    as a held load pulls it down): the distance [px] of both points from their lift targets at the end, the way
    up in feature space (6,) [px] and the joints commanded."""
    rng = np.random.default_rng(7)
    A = rng.normal(0.0, 60.0, size=(6, 6))  # [px/rad]
    names = [*JOINTS, "arm_5", "arm_6"]
    actor = Grasper(GrasperConfig(grasp=True, grasp_types=["precision"], lift_lead_rad=lead))
    obj, _ = ready(actor)
    st = actor.state
    st.object, st.step, st.iterations, st.lift = obj.id, Step.LIFT, 0, []
    st.object_y = st.object_seen = [160.0, 120.0, 0.0]
    q = np.array([-0.6, -0.4, -0.8, -1.1, -0.8, 0.1])
    st.lift_from = q[:4].tolist()
    D, _ = lj.metric_for_spacing(actor.config.region_spacing_rad, 6)
    st.point_region = lj.Region(x=q, D=D, J=A).to_dict()
    st.descent = 1.0
    y_start = rng.normal(150.0, 10.0, size=6)
    seen = {"q": q.copy()}
    commanded: set[str] = set()
    monkeypatch.setattr(Grasper, "_hand_point", lambda self, frame: (y_start + A @ (seen["q"] - q))[:3])
    for t in range(1, actor.config.lift_iterations + 2):
        marker = (y_start + A @ (seen["q"] - q))[3:]
        js = JointState(tick=t, names=names, q=NDArray.from_numpy(seen["q"]), dq=NDArray.from_numpy(np.zeros(6)))
        frame = GrasperFrame(tick=t, joints=js, blobs=blobs(t, marker, np.array(st.object_y)))
        for key, msg in actor._grasp_step(t, seen["q"][:4], frame) or []:
            if key == COMMAND_KEY:
                named = dict(zip(msg.names, msg.values, strict=True))
                commanded |= set(named)
                cmd = np.array([named.get(j, seen["q"][i]) for i, j in enumerate(names)])
                seen["q"] = cmd - sag * np.sign(cmd - seen["q"])  # short of where it was sent
    y_obj = np.array(st.object_y)
    way_up = actor._point_target(y_obj, actor.config.lift_to) - actor._point_target(y_obj, 1.0)
    return float(np.linalg.norm(A @ (seen["q"] - q) - way_up)), way_up, commanded


def test_the_two_point_lift_steps_from_its_last_command_so_a_lagging_arm_still_gets_there(monkeypatch) -> None:
    """Holding the object, the arm stops short of each position command: steps from the measured joints then
    stall short of the lift's targets; steps from the last command (at most ``lift_lead_rad`` ahead) reach them."""
    assert _two_point_lift(monkeypatch, sag=0.008, lead=0.1)[0] < 0.5
    assert _two_point_lift(monkeypatch, sag=0.008, lead=0.0)[0] > 3.0


@pytest.mark.parametrize(("attempts", "attempt_types"), [(1, []), (2, []), (2, ["precision", "power"])])
def test_a_grasp_sensed_as_failed_is_tried_again_from_a_fresh_map_without_a_new_placement(
        attempts: int, attempt_types: list[str]) -> None:
    """The toy hand's first grasp slips (the object stays on the table: touch lost, no rise in the eyes). With
    ``attempts`` 2 the grasper asks for the map anew, waits for it, reaches again and grasps the same object in the
    same trial (the caregiver does not place it anew); with 1, the trial fails and the run is done. With
    ``attempt_types`` each attempt takes its own grasp (here the toy's one shape under both names)."""
    from actors.grasper import SHAPES
    from schemas.grasp import TRIAL_KEY
    from schemas.world import PLACE_KEY, REMAP_KEY

    sensors = ["thumb", "index", "middle", "ring", "little", "palm"]
    toy_power = SHAPES["power"].model_copy(update={"offset_px": (0.0, 0.0, 0.0)})
    actor = Grasper(GrasperConfig(trials=1, settle_ticks=2, servo_ticks=1, max_iterations=60, grasp=True,
                                  grasp_types=["power"], close_ticks=3, lift_iterations=12, attempts=attempts,
                                  place_each_trial=True, lift_rad={"arm_4": 0.25}, grasp_lift_rad=None,
                                  attempt_types=attempt_types, oriented_precision=False,
                                  shapes={"power": toy_power, "precision": toy_power}))
    obj, obj_gaze = ready(actor)
    q = np.array([-0.617, -0.488, -0.84, -1.523])
    obj_y = features(obj_gaze, obj_gaze)
    closed, grasped_offset, trials, remaps, placed, reaches = False, None, [], [], [], []
    for tick in range(1200):
        hand = features(gaze_of(q), obj_gaze)
        if grasped_offset is not None:
            obj_y = hand + grasped_offset
        near = hand[1] >= obj_y[1] - 12.0
        touching = near and (not closed or actor.state.attempt == 1 or actor.state.step != Step.LIFT)
        if closed and near and grasped_offset is None and actor.state.attempt == 1:
            grasped_offset = obj_y - hand  # the second attempt holds; the first slips
        if not closed:
            grasped_offset = None
        contact = [touching and (closed or s == "palm") for s in sensors]
        frame = toy_frame(tick, q, hand, obj_y, dict(zip(sensors, contact, strict=True)))
        for key, msg in actor.on_clock(tick, frame) or []:
            if key == COMMAND_KEY:
                q, shut = obey(msg, q)
                closed = closed if shut is None else shut
            elif key == TRIAL_KEY:
                trials.append(msg)
            elif key == REACH_KEY:
                reaches.append(msg)
            elif key == REMAP_KEY:
                remaps.append(msg)
                actor.on_near_space(NearSpaceMap(tick=tick, objects=[obj], complete=True,
                                                 generation=actor.state.map_generation))
            elif key == PLACE_KEY:
                placed.append(msg)
        if actor.state.step == Step.DONE:
            break
    assert actor.state.step == Step.DONE
    assert [(t.trial, t.attempt, t.success) for t in trials] == [(0, 0, False), (0, 1, True)][:attempts]
    assert [(r.trial, r.attempt) for r in reaches] == [(0, 0), (0, 1)][:attempts]
    assert len(remaps) == attempts - 1 and not placed  # the retry kept the object where it was
    assert "risen" in trials[0].reason or "moved" in trials[0].reason
    assert [t.grasp for t in trials] == (attempt_types or ["power", "power"])[:attempts]


def test_the_lift_after_a_grasp_flexes_the_shoulder_too_while_the_via_and_retreat_use_the_elbow_alone() -> None:
    actor = Grasper(GrasperConfig(grasp=True))
    q0 = np.array([-0.6, -0.6, -0.7, -1.45])
    actor.state.lift_from = q0.tolist()
    np.testing.assert_allclose(actor._raised(q0) - q0, [0.0, 0.0, 0.0, -0.4])
    np.testing.assert_allclose(actor._lift_posture(0.5) - q0, [-0.075, 0.0, 0.0, -0.2])
    np.testing.assert_allclose(actor._lift_posture(1.0) - q0, [-0.15, 0.0, 0.0, -0.4])
    alone = Grasper(GrasperConfig(grasp=True, grasp_lift_rad=None))
    alone.state.lift_from = q0.tolist()
    np.testing.assert_allclose(alone._lift_posture(1.0) - q0, [0.0, 0.0, 0.0, -0.4])


def test_a_map_with_no_object_in_reach_is_asked_for_anew_before_the_grasper_stops() -> None:
    """An object the eyes did not fixate is left out of the map: with trials left, the grasper asks for the map
    anew (``empty_map_retries`` times), and an object found then is reached for; only then does an empty map
    end the trials (rather than waiting for ever, or stopping at once)."""
    from schemas.world import REMAP_KEY

    def run(found_on: int | None) -> tuple[int, Step]:
        actor = Grasper(GrasperConfig(trials=3, settle_ticks=2, grasp=True))
        obj, _ = ready(actor)
        actor.on_near_space(NearSpaceMap(tick=0, objects=[], complete=True))
        remaps = 0
        q = np.array([-0.6, -0.4, -0.8, -1.1])
        js = JointState(tick=0, names=JOINTS, q=NDArray.from_numpy(q), dq=NDArray.from_numpy(np.zeros(4)))
        for tick in range(40):
            for key, _msg in actor.on_clock(tick, GrasperFrame(tick=tick, joints=js)) or []:
                if key == REMAP_KEY:
                    remaps += 1
                    objects = [obj] if remaps == found_on else []
                    actor.on_near_space(NearSpaceMap(tick=tick, objects=objects, complete=True,
                                                     generation=actor.state.map_generation))
            if actor.state.step in (Step.DONE, Step.REST):
                break
        return remaps, actor.state.step

    assert run(None) == (GrasperConfig().empty_map_retries, Step.DONE)
    assert run(2) == (2, Step.REST)


def test_an_object_gone_after_a_failed_attempt_ends_the_trial_and_the_caregiver_places_it_anew() -> None:
    from schemas.world import PLACE_KEY, REMAP_KEY

    actor = Grasper(GrasperConfig(trials=3, settle_ticks=2, grasp=True, attempts=2, place_each_trial=True))
    ready(actor)
    actor.state.attempt = 1  # the first attempt failed and knocked the ball off the table: the new map is empty
    actor.on_near_space(NearSpaceMap(tick=0, objects=[], complete=True))
    q = np.array([-0.6, -0.4, -0.8, -1.1])
    js = JointState(tick=0, names=JOINTS, q=NDArray.from_numpy(q), dq=NDArray.from_numpy(np.zeros(4)))
    keys, placed = [], []
    for tick in range(10):
        for key, msg in actor.on_clock(tick, GrasperFrame(tick=tick, joints=js)) or []:
            keys.append(key)
            if key == PLACE_KEY:
                placed.append(msg)
        if placed:
            break
    assert [p.seed for p in placed] == [actor.config.place_seed + 1] and REMAP_KEY not in keys
    assert (actor.state.trial, actor.state.attempt, actor.state.step) == (1, 0, Step.WAIT)


def _toy_replayer(**update) -> Grasper:
    """A replaying grasper for the toy world (a power grip with no offset, short waits)."""
    from actors.grasper import SHAPES

    toy_power = SHAPES["power"].model_copy(update={"offset_px": (0.0, 0.0, 0.0)})
    return Grasper(GrasperConfig(**{**dict(on_request=True, settle_ticks=2, servo_ticks=1, max_iterations=60,
                                           grasp=True, grasp_types=["power"], close_ticks=3, lift_iterations=12,
                                           carry_ticks=3, release_ticks=3, lift_rad={"arm_4": 0.25},
                                           grasp_lift_rad=None,
                                           shapes={"power": toy_power, "precision": SHAPES["precision"]}),
                                    **update}))


def _replay_in_the_toy_world(actor: Grasper, moves: int = 2, put_gain: float = 1.0,
                             slip: np.ndarray | None = None) -> SimpleNamespace:
    """Replay ``moves`` moves (red to a place 5-10 cm away; then blue, which no map holds) in the toy world: the
    block touched within 12 px above it, held by a closed hand, left where the hand opens. ``put_gain``: the
    fraction of each commanded step the arm makes once the eyes hold the place (a sluggish arm, as at the table's
    far right). ``slip``: where the held block shifts in the hand once the carry starts (a gaze offset [rad]).
    Returns the arm's commands (before, after), which was the carry's first, the answers, the block's
    features at the place's gaze at the end, and the hand's when the hand opened and at the first answer."""
    from schemas.program import MOVE_DONE_KEY, MoveRequest
    from schemas.world import REMAP_KEY

    sensors = ["thumb", "index", "middle", "ring", "little", "palm"]
    obj, obj_gaze = ready(actor)
    place_gaze = gaze_of(np.array([-0.45, -0.35, -0.6, -1.05]))  # within the toy arm's reach, 5-10 cm away
    request = MoveRequest(sequence=2, move=0, object="red", place=(0.47, -0.3, -0.5),
                          place_gaze=tuple(float(x) for x in place_gaze))
    (key, remap), = actor.on_move(request)
    assert key == REMAP_KEY  # the blocks were put back: a fresh map for the replay's first move
    if moves > 1:
        assert actor.on_move(request.model_copy(update={"move": 1, "object": "blue"})) is None  # queued
    actor.on_near_space(NearSpaceMap(tick=0, objects=[obj], complete=True, generation=actor.state.map_generation))
    q = np.array([-0.617, -0.488, -0.84, -1.523])
    held_gaze = obj_gaze
    obj_world = obj_gaze.copy()  # where the block is, as a gaze that fixates it
    grasped, closed, answers, remaps = None, False, [], 0
    arm, carry_from = [], None  # the arm's commands; which of them was the carry's first
    out = SimpleNamespace(hand_at_open=None, hand_at_answer=None, slipped=False)
    for tick in range(1200):
        hand = features(gaze_of(q), held_gaze)
        hand_gaze = gaze_of(q)
        if grasped is not None:
            if slip is not None and carry_from is not None and not out.slipped:
                grasped, out.slipped = grasped + slip, True
            obj_world = hand_gaze + grasped  # held: it moves with the hand
        if not closed and grasped is not None:
            grasped = None  # let go: it stays where it is
        obj_y = features(obj_world, held_gaze)
        # the hand touches the block once within 12 px above it (the toy world's touch); a closed hand holds it
        touching = hand[1] >= obj_y[1] - 12.0
        if closed and touching and grasped is None:
            grasped = obj_world - hand_gaze
        contact = [touching and (closed or s == "palm") for s in sensors]
        frame = toy_frame(tick, q, hand, obj_y, dict(zip(sensors, contact, strict=True)))
        frame = frame.model_copy(update={"blobs": frame.blobs.model_copy(update={"camera": (F, F, 160.0, 120.0)})})
        for key, msg in actor.on_clock(tick, frame) or []:
            if key == COMMAND_KEY:
                q_before = q
                q, shut = obey(msg, q)
                if carry_from is not None and out.hand_at_open is None and actor.state.step != Step.CARRY:
                    q = q_before + put_gain * (q - q_before)
                if shut is False and closed and out.hand_at_open is None:
                    out.hand_at_open = features(gaze_of(q), place_gaze)
                closed = closed if shut is None else shut
                if "arm_1" in msg.names:
                    arm.append((q_before, q))
            elif key == GAZE_GOAL_KEY and msg.hold:
                held_gaze = np.array([msg.pan, msg.tilt, msg.vergence])
                if carry_from is None and np.allclose(held_gaze, place_gaze):
                    carry_from = len(arm)
            elif key == MOVE_DONE_KEY:
                answers.append(msg)
                if len(answers) == 1:
                    out.hand_at_answer = features(gaze_of(q), place_gaze)
            elif key == REMAP_KEY:
                remaps += 1
                actor.on_near_space(NearSpaceMap(tick=tick, objects=[], complete=True,
                                                 generation=actor.state.map_generation))
        if len(answers) == moves:
            break
    out.arm, out.carry_from, out.answers, out.remaps = arm, carry_from, answers, remaps
    out.at = features(obj_world, place_gaze)
    return out


@pytest.mark.parametrize("put_offset", ["touch", "held"])
def test_the_held_offset_puts_down_a_block_that_slipped_in_the_hand_where_the_touch_offset_misses(
        put_offset: str) -> None:
    """The block shifts in the hand once the carry starts (12.5 px in the image). With the touch's offset the
    put-down lets it go that far from the place; with the held block's (``put_offset = "held"``, refreshed over the
    place) at the place, as without a slip."""
    from schemas.program import MoveOutcome

    slip = np.array([0.06, 0.0, 0.0])  # a gaze offset [rad]: F * 0.06 = 12.5 px in the image's u
    actor = _toy_replayer(raise_after_put=True, carry_keep_lift=True, put_approach_px=40.0, put_offset=put_offset)
    run = _replay_in_the_toy_world(actor, moves=1, slip=slip)
    assert run.slipped and run.answers[0].outcome == MoveOutcome.PLACED
    miss = abs(run.at[0] - 160.0)
    if put_offset == "held":
        assert miss < 6.0  # the servo's tolerance and the lowering's last steps
        assert actor.state.held_offset is None  # forgotten once the move is answered
    else:
        assert abs(miss - F * slip[0]) < 6.0 and miss > 6.0


@pytest.mark.parametrize(("carry_ramp", "raise_after", "arch", "put_ramp", "block_over", "put_approach"),
                         [(0, False, 0.0, 0, False, None), (6, True, 0.0, 0, False, None),
                          (6, True, 0.2, 4, True, None), (6, True, 0.2, 0, False, 40.0)])
def test_a_replay_move_takes_the_block_carries_it_to_the_place_puts_it_down_and_answers(
        carry_ramp: int, raise_after: bool, arch: float, put_ramp: int, block_over: bool,
        put_approach: float | None) -> None:
    """``on_request`` (the program-level replay): a move request makes the map anew, the block is taken as in a
    trial, then carried with the eyes on the place's gaze (in one command, or along a ramp: ``carry_ramp_ticks``,
    arched by ``carry_arch_rad``), servoed above it (from the posture above it, in one command or along a ramp:
    ``put_ramp_ticks``), lowered to the touch's height and let go there (and with ``raise_after_put`` the open hand
    servoed back up the way down); the answer is ``placed`` and the block rests at the place (the image centre of
    the place's gaze)."""
    from schemas.program import MoveOutcome

    actor = _toy_replayer(carry_ramp_ticks=carry_ramp, raise_after_put=raise_after, carry_keep_lift=raise_after,
                          carry_arch_rad={"arm_3": arch} if arch else {}, put_ramp_ticks=put_ramp,
                          carry_block_over=block_over, put_approach_px=put_approach)
    run = _replay_in_the_toy_world(actor)
    arm, carry_from = run.arm, run.carry_from
    first, second = run.answers
    assert (first.move, first.object, first.outcome) == (0, "red", MoveOutcome.PLACED), first.reason
    # the carry: one command from where the lift left the arm, or the same way in carry_ramp steps, equal ones
    # plus the arch in sin(pi k / carry_ramp) (none at either end)
    start = arm[carry_from][0]
    if carry_ramp:
        end = arm[carry_from + carry_ramp - 1][1]
        steps = [arm[carry_from + k][1] for k in range(carry_ramp)]
        bump = np.array([0.0, 0.0, arch, 0.0])
        np.testing.assert_allclose(steps, [start + (k + 1) / carry_ramp * (end - start)
                                           + np.sin(np.pi * (k + 1) / carry_ramp) * bump
                                           for k in range(carry_ramp)], atol=1e-9)
        assert np.linalg.norm(end - start) > 0.1
    else:
        end = arm[carry_from][1]
        assert np.linalg.norm(end - start) > 0.1
    # then down to the put-down servo's start: one command, or put_ramp equal steps from the carry's end; with
    # put_approach_px none: the servo's first step starts from the carry's end, short (K) and not down onto the place
    after = carry_from + max(carry_ramp, 1)
    if put_approach is not None:
        assert np.allclose(arm[after][0], end) and np.linalg.norm(arm[after][1] - end) <= actor.config.step_rad + 1e-9
    if put_ramp:
        down = [arm[after + k][1] for k in range(put_ramp)]
        np.testing.assert_allclose(down, [end + (k + 1) / put_ramp * (down[-1] - end) for k in range(put_ramp)],
                                   atol=1e-9)
        assert np.linalg.norm(down[-1] - end) > 0.01
    # the block let go over the place: at the place gaze's image centre, to within the servo's tolerance and the
    # lowering's last steps
    at = run.at
    assert abs(at[0] - 160.0) < 6.0 and abs(at[2]) < 6.0
    assert abs(at[1] - (120.0 + GrasperConfig().lower_beyond_px)) < 8.0
    # answered with the hand down at the block, or risen back to approach_px above it
    approach = GrasperConfig().approach_px
    if raise_after:
        assert run.hand_at_answer[1] < at[1] - 0.7 * approach, run.hand_at_answer
    else:
        assert run.hand_at_answer[1] > at[1] - 0.5 * approach  # (the toy hand touches 12 px above the block)
    # the second block is not in the map made after the first move: answered at once, nothing taken
    assert (second.move, second.object, second.outcome) == (1, "blue", MoveOutcome.NOT_FOUND)
    assert run.remaps >= 1 and actor.state.requests == []


def test_with_carry_block_over_the_carry_aims_the_marker_at_the_place_plus_the_touchs_offset() -> None:
    """``carry_block_over``: the carry's posture is the arm-head map's at the gaze of where the marker is when the
    block is over the place: the place's gaze shifted by the touch's offset (u by fx per rad of pan, v by -fx per
    rad of tilt, disparity by 2 fx per rad of vergence); in the toy world (features linear in the gaze) the
    marker then sits at the place's image centre plus that offset. Without the option, or with no touch yet, the
    place's own gaze."""
    from schemas.program import MoveRequest

    place_gaze = gaze_of(np.array([-0.45, -0.35, -0.6, -1.05]))
    request = MoveRequest(sequence=1, move=0, object="red", place=(0.47, -0.3, -0.5),
                          place_gaze=tuple(float(x) for x in place_gaze))
    offset = np.array([18.0, -14.0, 4.0])

    def carried(block_over: bool, touch: np.ndarray | None) -> np.ndarray:
        actor = Grasper(GrasperConfig(on_request=True, grasp=True, carry_block_over=block_over,
                                      lift_rad={"arm_4": 0.0}, put_correction=False))
        ready(actor)
        actor.state.requests = [request]
        actor.state.touch_offset = None if touch is None else touch.tolist()
        (_, cmd), = [(k, m) for k, m in actor._carry(np.array([-0.6, -0.45, -0.7, -1.2])) if k == COMMAND_KEY]
        q, _ = obey(cmd, np.zeros(4))
        approach = np.array([0.0, actor.config.approach_px, 0.0])
        return features(gaze_of(q), place_gaze) + approach  # the marker's, less the approach above the point

    np.testing.assert_allclose(carried(False, offset), [160.0, 120.0, 0.0], atol=3.0)
    np.testing.assert_allclose(carried(True, None), [160.0, 120.0, 0.0], atol=3.0)
    np.testing.assert_allclose(carried(True, offset), np.array([160.0, 120.0, 0.0]) + offset, atol=3.0)


def test_from_put_approach_px_an_unreachable_servo_over_the_place_lowers_from_there_not_letting_go(caplog) -> None:
    """With ``put_approach_px``, a servo that does not get that far above the place in ``max_iterations`` (here an
    arm that makes a twentieth of each step once over the place) goes on to the lowering from where the hand is,
    and the move is placed; without it the hand lets go where it is (``not_put``)."""
    import logging

    from schemas.program import MoveOutcome

    outcomes = {}
    for put_approach in (None, 40.0):
        caplog.clear()
        actor = _toy_replayer(put_approach_px=put_approach, lower_settle_iterations=10, max_iterations=20)
        with caplog.at_level(logging.INFO):
            run = _replay_in_the_toy_world(actor, moves=1, put_gain=0.05)
        outcomes[put_approach] = run.answers[0].outcome
        assert ("lowering from where the hand is" in caplog.text) == (put_approach is not None)
    assert outcomes == {None: MoveOutcome.NOT_PUT, 40.0: MoveOutcome.PLACED}


def test_with_lower_settle_iterations_a_sluggish_arm_lets_go_only_once_the_hand_is_down(caplog) -> None:
    """An arm that makes a quarter of each commanded step once over the place: lowered ``descend_px`` per iteration
    and let go when the target is at its lowest, the hand is still well above it; with ``lower_settle_iterations``
    the servo goes on at the lowest target, and the hand opens within the servo's tolerance of it."""
    import logging

    from schemas.program import MoveOutcome

    heights = {}
    for settle in (0, 40):
        caplog.clear()
        actor = _toy_replayer(lower_settle_iterations=settle)
        with caplog.at_level(logging.INFO):
            run = _replay_in_the_toy_world(actor, moves=1, put_gain=0.25)
        assert run.answers[0].outcome == MoveOutcome.PLACED, run.answers[0].reason
        # the lowest target's v: the place's centre, the touch's offset, lower_beyond_px down
        bottom = 120.0 + actor.state.touch_offset[1] + actor.config.lower_beyond_px
        heights[settle] = bottom - run.hand_at_open[1]  # [px] above the lowest target (v grows downwards)
        assert ("letting go after" in caplog.text) == (settle > 0)
    assert heights[0] > 2 * GrasperConfig().tolerance_px, heights
    assert abs(heights[40]) < GrasperConfig().tolerance_px + 1.0, heights


def test_a_move_request_without_on_request_is_ignored_with_a_warning(caplog) -> None:
    from schemas.program import MoveRequest

    actor = Grasper(GrasperConfig(trials=1))
    assert actor.on_move(MoveRequest(sequence=1, move=0, object="red", place=(0.4, -0.3, -0.5),
                                     place_gaze=(0.5, -1.0, 0.07))) is None
    assert actor.state.requests == [] and "not configured on_request" in caplog.text


def test_a_put_down_seen_off_its_place_in_the_next_map_moves_the_aim_of_the_next_put_downs() -> None:
    """``put_correction`` (skills.put_down): the first map made after a put-down sees the block; its miss (the
    block's position less the place) goes into the state, and the next carry's gaze fixates the place less the
    median miss. A block seen far off was pushed (no miss); a new replay forgets the block put down."""
    from schemas.program import MoveRequest
    from skills.arm_features import fixating_gaze
    from skills.put_down import aim

    actor = Grasper(GrasperConfig(on_request=True))
    for m in learned_maps():
        actor.on_model(m)
    st = actor.state
    place = (0.47, -0.36, -0.25)
    head = GrasperConfig().head
    gaze = fixating_gaze(place, head.baseline, eye_offset=head.eye_offset)
    request = MoveRequest(sequence=3, move=1, object="yellow", place=place, place_gaze=gaze)

    def carry_gaze() -> tuple[float, float, float]:
        st.requests = [request]
        goal = next(msg for key, msg in actor._carry(np.zeros(4)) if key == GAZE_GOAL_KEY)
        return goal.pan, goal.tilt, goal.vergence

    assert carry_gaze() == pytest.approx(gaze)  # no miss seen yet: the request's own gaze

    def seen_at(xyz, generation: int) -> NearSpaceMap:
        # the near-space map's head base: y right, z down (skills.put_down.task_frame)
        obj = NearSpaceObject(id="yellow", colour="yellow", pan=0.0, tilt=0.0, vergence=0.1, distance_m=0.5,
                              head_xyz=(xyz[0], -xyz[1], -xyz[2]), last_seen_tick=0, within_reach=True)
        return NearSpaceMap(tick=0, objects=[obj], complete=True, generation=generation)

    st.last_put = ["yellow", list(place), 0]
    actor.on_near_space(seen_at((0.497, -0.378, -0.25), 0))  # the map the put-down was made in: not after it
    assert st.put_misses == [] and st.last_put is not None
    actor.on_near_space(seen_at((0.497, -0.378, -0.25), 1))
    assert st.put_misses == [pytest.approx([0.027, -0.018])] and st.last_put is None
    actor.on_near_space(seen_at((0.52, -0.40, -0.25), 2))  # nothing put down since: no second miss
    assert len(st.put_misses) == 1
    aimed = aim(place, st.put_misses)
    assert carry_gaze() == pytest.approx(fixating_gaze(aimed, head.baseline, eye_offset=head.eye_offset))
    assert carry_gaze() != pytest.approx(gaze)

    st.last_put = ["yellow", list(place), 2]
    actor.on_near_space(seen_at((0.60, -0.36, -0.25), 3))  # 13 cm off: pushed after it was let go
    assert len(st.put_misses) == 1 and st.last_put is None
    st.last_put = ["yellow", list(place), 3]
    actor.on_move(request.model_copy(update={"sequence": 4, "move": 0}))  # the next task: the blocks put back
    assert st.last_put is None
    assert Grasper(GrasperConfig(on_request=True, put_correction=False)).config.put_correction is False


def test_with_put_height_grasped_the_put_down_aims_at_the_height_the_block_rested_at_before_its_grasp() -> None:
    """``put_height = "grasped"``: the demonstration's rest height of the place (here 9 cm above the table, as seen
    for one move in five of a 20-task run) is replaced by the height the near-space map saw the grasped block resting
    at (the places' frame: z up); the place's x and y stay. With ``place`` the request's own gaze is kept."""
    from actors.grasper import PutHeight
    from schemas.program import MoveRequest
    from skills.arm_features import fixating_gaze

    head = GrasperConfig().head
    place = (0.454, -0.28, -0.436)  # the demonstration's place, seen 9 cm too high
    request = MoveRequest(sequence=2, move=2, object="yellow", place=place,
                          place_gaze=fixating_gaze(place, head.baseline, eye_offset=head.eye_offset))
    # the block where the map saw it before the grasp: head base (y right, z down), 0.526 m below the head base
    obj = NearSpaceObject(id="yellow", colour="yellow", pan=0.6, tilt=-0.8, vergence=0.1, distance_m=0.6,
                          head_xyz=(0.466, 0.446, 0.526), last_seen_tick=0, within_reach=True)

    def carry_gaze(put_height: PutHeight) -> tuple[float, float, float]:
        actor = Grasper(GrasperConfig(on_request=True, put_height=put_height))
        for m in learned_maps():
            actor.on_model(m)
        actor.state.requests, actor.state.object = [request], "yellow"
        actor.state.near_space = NearSpaceMap(tick=0, objects=[obj], complete=True)
        goal = next(msg for key, msg in actor._carry(np.zeros(4)) if key == GAZE_GOAL_KEY)
        return goal.pan, goal.tilt, goal.vergence

    assert carry_gaze(PutHeight.PLACE) == pytest.approx(request.place_gaze)
    on_table = fixating_gaze((0.454, -0.28, -0.526), head.baseline, eye_offset=head.eye_offset)
    assert carry_gaze(PutHeight.GRASPED) == pytest.approx(on_table)
    assert carry_gaze(PutHeight.GRASPED)[1] < request.place_gaze[1] - 0.05  # looks lower: the table, not the air


def test_a_block_mapped_beyond_reach_is_not_found_and_the_answer_says_so() -> None:
    from schemas.program import MOVE_DONE_KEY, MoveOutcome, MoveRequest

    actor = Grasper(GrasperConfig(on_request=True))
    far = NearSpaceObject(id="blue", colour="blue", pan=0.6, tilt=-0.8, vergence=0.05, distance_m=0.83,
                          head_xyz=(0.52, 0.46, 0.52), last_seen_tick=0, within_reach=False)
    request = MoveRequest(sequence=1, move=1, object="blue", place=(0.47, -0.36, -0.5), place_gaze=(0.6, -0.8, 0.05))
    actor.state.requests = [request]
    actor.state.near_space = NearSpaceMap(tick=0, objects=[far], complete=True)
    (key, done), = actor._next_move()
    assert key == MOVE_DONE_KEY and done.outcome == MoveOutcome.NOT_FOUND
    assert done.reason == "in the near-space map 0.83 m away, beyond reach"
    actor.state.requests = [request.model_copy(update={"object": "red"})]
    actor.state.attempt, actor.state.trial = 1, 4  # its first attempt failed and the fresh map lacks the block
    (_, done), = actor._next_move()
    assert done.reason == "not in the near-space map"
    assert (actor.state.attempt, actor.state.trial) == (0, 5)  # the next move's grasp starts at its first attempt


def test_the_carry_keeps_the_lift_joints_as_far_lifted_as_the_grasps_lift_left_them() -> None:
    """``carry_keep_lift``: the carry's target keeps each lift joint at least as far in its lift's direction as
    where the arm is (the elbow, flexed to its limit by the lift, stays there; the shoulder, flexed further at the
    target, goes there); the other joints are the target's."""
    actor = Grasper(GrasperConfig(grasp_lift_rad={"arm_4": -0.4, "arm_1": -0.15}))
    q = np.array([-0.675, -0.696, -0.752, -1.57])  # (arm_1..arm_4: a replay's lifted block, from its recording)
    target = np.array([-0.683, -0.718, -0.746, -1.323])
    np.testing.assert_allclose(actor._kept_lift(q, target), [-0.683, -0.718, -0.746, -1.57])
    lower = np.array([-0.60, -0.718, -0.746, -1.60])
    np.testing.assert_allclose(actor._kept_lift(q, lower), [-0.675, -0.718, -0.746, -1.60])
