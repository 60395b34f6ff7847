"""The recogniser on drawn eye images: a skin-coloured hand at a blue object, pinching (precision) or wrapping it
(power). It learns from the labelled demonstrations, then recognises unlabelled ones frame by frame."""

from __future__ import annotations

import json

import cv2
import numpy as np

from actors.recogniser import (
    FeatureSpace,
    FrameRule,
    HandMapSource,
    Recogniser,
    RecogniserConfig,
    RecogniserFrame,
    RecogniserState,
)
from schemas.base import NDArray
from schemas.body import EyeImage, JointState, MotorCommand, MotorState, command_key
from schemas.grasp import Affordances, GraspCount, ObjectAffordance
from schemas.learning import ExperimentReport
from schemas.recognition import (
    LIKELIHOOD_KEY,
    POSTERIOR_KEY,
    RECOGNISED_KEY,
    CueEvent,
    DemonstrationCue,
    DemoPhase,
    GraspRecognised,
)
from schemas.vision import BlobFeatures, BlobObservation
from schemas.world import ATTEND_KEY

SKIN = np.array([0.87, 0.66, 0.53])
OBJ_UV = (170.0, 150.0)


def image(grasp: str | None, rng: np.random.Generator, light: float = 1.0,
          uv: tuple[float, float] = OBJ_UV, fingers: float = 1.57) -> np.ndarray:
    """320 x 240: floor, table, the blue object (at ``uv``), and (unless None) the hand at it: precision = two thin
    fingers meeting on the object's top; power = a broad palm with fingers wrapped round it, as long as the
    ``fingers`` closure [rad] makes them (1.57: round the object)."""
    img = np.zeros((240, 320, 3), np.uint8)
    img[:] = (89, 89, 94)
    img[110:] = (200, 200, 195)
    u, v = int(uv[0]), int(uv[1])
    cv2.circle(img, (u, v), 16, (25, 75, 225), -1)
    skin = tuple(int(min(255, c * 255 * light)) for c in SKIN)
    du, dv = rng.integers(-3, 4, size=2)
    if grasp == "precision":
        cv2.rectangle(img, (u - 40 + du, v - 60 + dv), (u - 10 + du, v - 30 + dv), skin, -1)  # the back of the hand
        cv2.line(img, (u - 12 + du, v - 32 + dv), (u - 2, v - 16), skin, 3)  # index
        cv2.line(img, (u - 30 + du, v - 32 + dv), (u - 2, v - 14), skin, 3)  # thumb
    elif grasp == "power":
        cv2.ellipse(img, (u + du, v - 24 + dv), (30, 16), 0, 0, 360, skin, -1)  # the palm over the object
        length = int(26 * fingers / 1.57)
        for k in range(4):
            cv2.rectangle(img, (u - 24 + 12 * k + du, v - 16), (u - 18 + 12 * k + du, v - 16 + length), skin, -1)
    return img


def frame(tick: int, rgb: np.ndarray) -> RecogniserFrame:
    eye = EyeImage(tick=tick, eye="left", rgb=NDArray.from_numpy(rgb), fx=207.8, fy=207.8, cx=160, cy=120)
    blob = BlobObservation(name="blue", u=OBJ_UV[0], v=OBJ_UV[1], area=float(np.pi * 16**2), theta=0.0,
                           at_border=False)
    return RecogniserFrame(tick=tick, left=eye, blobs=BlobFeatures(tick=tick, left=[blob], right=[]))


def demonstrate(actor: Recogniser, seq: int, grasp: str, phase: DemoPhase, rng: np.random.Generator, tick0: int,
                frames: int = 12, last: bool = False) -> list:
    label = grasp if phase == DemoPhase.TRAIN else None
    out = list(actor.on_cue(DemonstrationCue(sequence=seq, event=CueEvent.START, phase=phase, view=2,
                                             grasp=label)) or [])
    for k in range(frames):
        out += actor.on_clock(tick0 + k, frame(tick0 + k, image(grasp, rng, light=0.8 + 0.02 * k))) or []
    out += actor.on_cue(DemonstrationCue(sequence=seq, event=CueEvent.END, phase=phase, view=2, grasp=label,
                                         last=last)) or []
    return out


def affordances() -> Affordances:
    return Affordances(trials=20, objects=[ObjectAffordance(
        object="blue", p_grasp={"precision": 0.45, "power": 0.55},
        counts={"precision": GraspCount(tries=10, successes=7), "power": GraspCount(tries=10, successes=9)},
        afforded=["precision", "power"])])


def test_learns_from_labelled_demonstrations_and_recognises_new_ones_frame_by_frame() -> None:
    rng = np.random.default_rng(0)
    actor = Recogniser(RecogniserConfig(features=FeatureSpace.VISUAL, components=4, window=6, keep_every=1))
    actor.on_affordances(affordances())
    out = []
    for seq, g in enumerate(["precision", "power"] * 3):
        out += demonstrate(actor, seq, g, DemoPhase.TRAIN, rng, 100 * seq)
    attends = [m for k, m in out if k == ATTEND_KEY]
    assert attends and all(m.colour == "blue" for m in attends)
    assert not [m for k, m in out if k in (POSTERIOR_KEY, RECOGNISED_KEY)]  # training: nothing to recognise
    # after every labelled demonstration the fitted kernels (for the recording), in the 4 PCA components
    models = [m for k, m in out if k == LIKELIHOOD_KEY]
    assert [m.trained_on for m in models] == [1, 2, 3, 4, 5, 6]
    last = models[-1]
    assert last.features == "visual" and last.feature_names == ["pc1", "pc2", "pc3", "pc4"]
    pairs = {(k.grasp, k.object) for k in last.kernels}
    assert pairs == {("precision", "blue"), ("power", "blue"), ("precision", None), ("power", None)}
    for grasp in ("precision", "power"):
        w = [k.weight for k in last.kernels if k.grasp == grasp and k.object == "blue"]
        assert abs(sum(w) - 1) < 1e-6
    assert all(k.mean.to_numpy().shape == (4,) and k.covariance.to_numpy().shape == (4, 4) for k in last.kernels)
    results = {}
    for seq, g in enumerate(["power", "precision", "precision", "power"], start=10):
        got = demonstrate(actor, seq, g, DemoPhase.TEST, rng, 100 * seq)
        posts = [m for k, m in got if k == POSTERIOR_KEY]
        assert len(posts) == 12 and posts[-1].frames_fused == 6  # one per frame, the last 6 fused
        assert all(abs(sum(p.posterior.values()) - 1) < 1e-9 for p in posts)
        assert all(p.feature is not None and p.feature.to_numpy().shape == (4,) for p in posts)
        (rec,) = [m for k, m in got if k == RECOGNISED_KEY]
        assert isinstance(rec, GraspRecognised) and rec.object == "blue" and rec.frames == 12
        results[seq] = (rec.grasp, g)
    assert all(got == want for got, want in results.values())


def test_no_hand_no_posterior_and_the_end_says_none_was_seen() -> None:
    rng = np.random.default_rng(1)
    actor = Recogniser(RecogniserConfig(features=FeatureSpace.VISUAL, components=3, keep_every=1))
    for seq, g in enumerate(["precision", "power"] * 2):
        demonstrate(actor, seq, g, DemoPhase.TRAIN, rng, 100 * seq)
    out = list(actor.on_cue(DemonstrationCue(sequence=9, event=CueEvent.START, phase=DemoPhase.TEST, view=1)) or [])
    for k in range(5):
        out += actor.on_clock(900 + k, frame(900 + k, image(None, rng))) or []
    out += actor.on_cue(DemonstrationCue(sequence=9, event=CueEvent.END, phase=DemoPhase.TEST, view=1)) or []
    assert not [m for k, m in out if k == POSTERIOR_KEY]
    (rec,) = [m for k, m in out if k == RECOGNISED_KEY]
    assert rec.grasp is None and rec.frames == 0 and rec.posterior == {}


def test_what_it_learned_survives_a_restart() -> None:
    rng = np.random.default_rng(2)
    actor = Recogniser(RecogniserConfig(features=FeatureSpace.VISUAL, components=3, keep_every=1))
    for seq, g in enumerate(["precision", "power"] * 2):
        demonstrate(actor, seq, g, DemoPhase.TRAIN, rng, 100 * seq)
    restored = Recogniser(RecogniserConfig(features=FeatureSpace.VISUAL, components=3, keep_every=1))
    restored.state = RecogniserState.from_tree(actor.state.tree())
    assert len(restored.state.sequences) == 4 and len(restored.state.crops) == 48
    a = demonstrate(actor, 7, "power", DemoPhase.TEST, np.random.default_rng(5), 700)
    b = demonstrate(restored, 7, "power", DemoPhase.TEST, np.random.default_rng(5), 700)
    pa = [m.posterior for k, m in a if k == POSTERIOR_KEY]
    pb = [m.posterior for k, m in b if k == POSTERIOR_KEY]
    assert pa == pb and len(pa) == 12


def test_table_mode_keeps_every_demonstration_and_reports_after_the_last() -> None:
    rng = np.random.default_rng(3)
    actor = Recogniser(RecogniserConfig(features=FeatureSpace.VISUAL, components=3, keep_every=1, table=True))
    out = []
    grasps = ["precision", "power"] * 4
    for seq, g in enumerate(grasps):
        actor.state.current = None
        got = demonstrate(actor, seq, g, DemoPhase.TRAIN, rng, 100 * seq, frames=6, last=seq == len(grasps) - 1)
        out += got
    reports = [m for k, m in out if k == "experiment/report/table-3.2"]
    assert len(reports) == 1
    data = json.loads(reports[0].data_json)
    assert data["sequences"] == 8 and data["frames"] == 48 and data["ambiguous_object"] == "blue"
    assert set(data["experiments"]) == {"I", "II", "III"}  # no visuo-motor map: no Exp. IV
    assert data["experiments"]["I"]["train_sequences"] + data["experiments"]["I"]["test_sequences"] == 8
    # each column's fitted mixture goes to the recording, labelled with the column
    models = {m.label: m for k, m in out if k == LIKELIHOOD_KEY}
    assert set(models) == {"I", "II", "III"}
    assert models["III"].trained_on == data["experiments"]["III"]["train_sequences"]
    assert all(m.features == "visual" and m.feature_names == ["pc1", "pc2", "pc3"] for m in models.values())
    want = data["experiments"]["I"]["modes"]
    assert {g: sum(1 for k in models["I"].kernels if k.grasp == g and k.object == "blue") for g in want} == want


def test_frames_from_before_the_demonstration_are_not_watched() -> None:
    """The body applies a demonstration in the tick after the teacher's cue: that tick's image still shows the last
    demonstration's object, which must not be taken for this one's."""
    from schemas.base import Header

    actor = Recogniser(RecogniserConfig(features=FeatureSpace.VISUAL, keep_every=1))
    cue = DemonstrationCue(sequence=0, event=CueEvent.START, phase=DemoPhase.TRAIN, view=2, grasp="power")
    out = actor.on_cue(cue.stamped(Header(sim_time=1.0, seq=1, source="teacher", tick=50)))
    assert [k for k, _ in out] == ["eyes/goal"]  # look at the table until the object is in view
    stale = frame(50, image("power", np.random.default_rng(0)))
    red = BlobObservation(name="red", u=60.0, v=150.0, area=300.0, theta=0.0, at_border=False)
    stale = stale.model_copy(update={"blobs": BlobFeatures(tick=50, left=[red], right=[])})
    assert not actor.on_clock(50, stale)
    got = actor.on_clock(51, frame(51, image("power", np.random.default_rng(0))))
    assert ("eyes/attend", "blue") in [(k, getattr(m, "colour", None)) for k, m in got]
    assert actor.state.current is not None and actor.state.current.object == "blue"
    assert len(actor.state.crops) == 1


HAND = ["m_index", "m_thumb_rot", "m_thumb_close", "m_fingers"]


def motor_state(tick: int, hand: list[float]) -> MotorState:
    v = NDArray.from_numpy(np.asarray(hand, np.float64))
    return MotorState(tick=tick, names=HAND, position=v, target=v, effort=NDArray.from_numpy(np.zeros(4)))


def test_the_mirror_game_teaches_the_hand_map_from_the_others_hand_labelled_with_its_own_motors() -> None:
    """The demonstrator's hand copies the robot's: the robot changes its hand shape, sees the other's fingers
    follow, and learns the map from those crops and its own motor positions (hand_map mirror)."""
    rng = np.random.default_rng(6)
    c = RecogniserConfig(hand_map=HandMapSource.MIRROR, keep_every=1, mirror_hold_ticks=4, mirror_components=6,
                         mirror_hidden=3, mirror_heldout=0.25, mirror_keep_every=2)
    actor = Recogniser(c)
    commands: list[MotorCommand] = []
    for seq in range(4):  # four reaches of 40 frames
        cue = DemonstrationCue(sequence=seq, event=CueEvent.START, phase=DemoPhase.MIRROR, view=seq)
        assert [k for k, _ in actor.on_cue(cue)] == ["eyes/goal"]  # the hand's shapes come from ticks
        for tick in range(40 * seq, 40 * seq + 40):
            # the body: the robot's hand has the last shape commanded (open before the first)
            hand = dict.fromkeys(HAND, 0.0)
            if commands:
                hand = dict(zip(commands[-1].names, commands[-1].values, strict=True))
            f = frame(tick, image("power", rng, fingers=hand["m_fingers"]))  # ... and the other's copying it
            f = f.model_copy(update={"motors": motor_state(tick, [hand[m] for m in HAND])})
            got = actor.on_clock(tick, f) or []
            commands += [m for k, m in got if k == command_key("recogniser")]
            assert not [k for k, _ in got if k in (POSTERIOR_KEY, RECOGNISED_KEY)]  # nothing to recognise
        actor.on_cue(DemonstrationCue(sequence=seq, event=CueEvent.END, phase=DemoPhase.MIRROR, view=seq))
    # a new shape every 4 ticks, the arm held out of view
    assert len(commands) == 40
    assert all(cmd.names == list(c.mirror_rest) + HAND for cmd in commands)
    assert all(cmd.values[:6] == list(c.mirror_rest.values()) for cmd in commands)
    assert len({tuple(cmd.values) for cmd in commands}) == len(commands)
    st = actor.state
    assert len(st.mirror_crops) == 80 and st.mirror_motors.shape == (80, 4)  # every 2nd frame
    assert sorted(set(st.mirror_seq.tolist())) == [0, 1, 2, 3]
    assert len(st.crops) == 0 and st.vmm is None  # not a demonstration's frames; no map yet
    # the learner's map does not replace the mirror game's
    actor.on_hand_map_report(ExperimentReport(name="hand-map", data_json=json.dumps({"rmse_rad": {"m_index": 9.0}})))
    assert st.vmm_rmse_rad == {}
    # the next labelled demonstration's start begins the map's fit (one reach of four held out for its RMSE), a
    # part per tick: the PCA now, then one MLP per motor
    actor.on_cue(DemonstrationCue(sequence=4, event=CueEvent.START, phase=DemoPhase.TRAIN, view=2, grasp="power"))
    assert st.mirror_fit_pending == 80 and st.vmm is None
    for tick in range(160, 164):
        assert st.vmm is None
        actor.on_clock(tick, frame(tick, image(None, rng)))
    # it reads the fingers' closure off the other's hand
    assert st.vmm is not None and st.vmm_motors == HAND and st.mirror_fitted_on == 80 and st.mirror_fit_pending == 0
    assert set(st.vmm_rmse_rad) == set(HAND)
    spread = float(np.std(st.mirror_motors[:, 3]))
    assert st.vmm_rmse_rad["m_fingers"] < 0.5 * spread  # better than the mean by far
    vmm = actor._vmm_map()
    assert vmm is not None
    open_hand, closed = (skin_crop(image("power", rng, fingers=x)) for x in (0.1, 1.5))
    assert vmm.predict(closed[None])[0][3] - vmm.predict(open_hand[None])[0][3] > 0.6
    # a restart in the middle of a fit starts it over and ends with the same map
    again = Recogniser(c)
    again.state = RecogniserState.from_tree(st.tree())
    again.state.vmm, again.state.mirror_fitted_on = None, 0
    again.on_cue(DemonstrationCue(sequence=5, event=CueEvent.START, phase=DemoPhase.TRAIN, view=2, grasp="power"))
    restarted = Recogniser(c)
    restarted.state = RecogniserState.from_tree(again.state.tree())  # pending, without the fit in memory
    for tick in range(200, 205):
        restarted.on_clock(tick, frame(tick, image(None, rng)))
    assert restarted.state.vmm == st.vmm and restarted.state.vmm_rmse_rad == st.vmm_rmse_rad


def skin_crop(rgb: np.ndarray) -> np.ndarray:
    from skills import skin

    model = skin.fit_skin_model(rgb, seed=0)
    assert model is not None
    det = skin.find_hand(rgb, model, near_uv=OBJ_UV, size=(16, 16), min_area=30, max_distance=16 + 12)
    assert det is not None
    return det.vector.astype(np.float64)


def test_frames_held_count_only_while_the_object_is_lifted() -> None:
    """frames 'held': the object's height from both eyes' blobs against where it lay at the start, or the hand
    hiding it (section 4.2's two signs of a grasp); the reach and the put-down are not the grasp."""
    import math

    from tests.head_model import project

    camera, angles = (207.8, 207.8, 160.0, 120.0), (math.atan2(-0.1, 0.5), -0.8, 0.06, 0.06)
    rest = np.array([0.5, -0.1, -0.55])
    heights = [0.0] * 8 + [0.02] * 3 + [0.08] * 10 + [None] * 3 + [0.0] * 6  # rest, nudged, lifted, hidden, down
    joints = JointState(tick=0, names=["head_pan", "head_tilt", "eye_left_verge", "eye_right_verge"],
                        q=NDArray.from_numpy(np.array(angles)), dq=NDArray.from_numpy(np.zeros(4)))
    rng = np.random.default_rng(7)
    actor = Recogniser(RecogniserConfig(features=FeatureSpace.VISUAL, keep_every=1, frames=FrameRule.HELD))
    actor.on_cue(DemonstrationCue(sequence=0, event=CueEvent.START, phase=DemoPhase.TRAIN, view=2, grasp="power"))
    kept = []
    for tick, h in enumerate(heights):
        p = rest + [0.0, 0.0, 0.08 if h is None else h]
        (ul, vl), (ur, vr) = project(p, "left", angles, camera), project(p, "right", angles, camera)
        area = float(np.pi * 16**2)
        left = [BlobObservation(name="blue", u=ul, v=vl, area=area, theta=0.0, at_border=False)]
        blobs = BlobFeatures(tick=tick, left=[] if h is None else left,  # None: the hand hides it
                             right=[BlobObservation(name="blue", u=ur, v=vr, area=area, theta=0.0, at_border=False)])
        eye = EyeImage(tick=tick, eye="left", rgb=NDArray.from_numpy(image("power", rng, uv=(ul, vl))),
                       fx=camera[0], fy=camera[1], cx=camera[2], cy=camera[3])
        before = len(actor.state.crops)
        actor.on_clock(tick, RecogniserFrame(tick=tick, left=eye, blobs=blobs, joints=joints))
        kept.append(len(actor.state.crops) - before)
    assert kept == [0] * 11 + [1] * 13 + [0] * 6
    # the default rule keeps every frame with the hand at the object
    near = Recogniser(RecogniserConfig(features=FeatureSpace.VISUAL, keep_every=1))
    near.on_cue(DemonstrationCue(sequence=0, event=CueEvent.START, phase=DemoPhase.TRAIN, view=2, grasp="power"))
    for tick in range(5):
        near.on_clock(tick, frame(tick, image("power", rng)))
    assert len(near.state.crops) == 5


def test_an_object_hidden_under_an_open_hand_is_not_held() -> None:
    """frames 'held': the open hand hides a small object as it comes down to it, lets go of it and withdraws; a
    lifted or hidden object counts only under a hand the visuo-motor map reads as closed."""
    import math

    from skills.hand_map import HandMap
    from tests.head_model import project

    rng = np.random.default_rng(8)
    closures = np.linspace(0.0, 1.57, 40)
    crops = np.array([skin_crop(image("power", rng, fingers=x)) for x in closures])
    labels = np.stack([0.5 * closures, np.full_like(closures, 1.0), 0.4 * closures, closures], axis=1)
    vmm = HandMap(size=(16, 16), n_components=6, n_hidden=3, seed=0).fit(crops, labels)
    camera, angles = (207.8, 207.8, 160.0, 120.0), (math.atan2(-0.1, 0.5), -0.8, 0.06, 0.06)
    p = np.array([0.5, -0.1, -0.55])
    (ul, vl), (ur, vr) = project(p, "left", angles, camera), project(p, "right", angles, camera)
    joints = JointState(tick=0, names=["head_pan", "head_tilt", "eye_left_verge", "eye_right_verge"],
                        q=NDArray.from_numpy(np.array(angles)), dq=NDArray.from_numpy(np.zeros(4)))
    actor = Recogniser(RecogniserConfig(keep_every=1, frames=FrameRule.HELD))
    actor.state.vmm, actor.state.vmm_motors = vmm.to_dict(), HAND
    actor.on_cue(DemonstrationCue(sequence=0, event=CueEvent.START, phase=DemoPhase.TRAIN, view=2, grasp="power"))
    kept = []
    for tick, (hidden, fingers) in enumerate([(False, 0.0)] * 6 + [(True, 0.05)] * 4 + [(True, 1.5)] * 4):
        blob = BlobObservation(name="blue", u=ul, v=vl, area=float(np.pi * 16**2), theta=0.0, at_border=False)
        right = BlobObservation(name="blue", u=ur, v=vr, area=float(np.pi * 16**2), theta=0.0, at_border=False)
        eye = EyeImage(tick=tick, eye="left", rgb=NDArray.from_numpy(image("power", rng, uv=(ul, vl),
                                                                             fingers=fingers)),
                       fx=camera[0], fy=camera[1], cx=camera[2], cy=camera[3])
        blobs = BlobFeatures(tick=tick, left=[] if hidden else [blob], right=[right])
        before = len(actor.state.crops)
        actor.on_clock(tick, RecogniserFrame(tick=tick, left=eye, blobs=blobs, joints=joints))
        kept.append(len(actor.state.crops) - before)
    assert kept == [0] * 6 + [0] * 4 + [1] * 4  # at rest: no; hidden under the open hand: no; the closed one: yes
    # seen lifted, then hidden: the hand letting go of it after the put-down is open, and does not count either
    actor = Recogniser(RecogniserConfig(keep_every=1, frames=FrameRule.HELD))
    actor.state.vmm, actor.state.vmm_motors = vmm.to_dict(), HAND
    actor.on_cue(DemonstrationCue(sequence=0, event=CueEvent.START, phase=DemoPhase.TRAIN, view=2, grasp="power"))
    kept = []
    script = [(0.0, 1.5)] * 6 + [(0.08, 1.5)] * 3 + [(0.08, 0.0)] * 2 + [(None, 0.05)] * 3 + [(None, 1.5)] * 2
    for tick, (h, fingers) in enumerate(script):
        q = p + [0.0, 0.0, 0.0 if h is None else h]
        (ul, vl), (ur, vr) = project(q, "left", angles, camera), project(q, "right", angles, camera)
        area = float(np.pi * 16**2)
        left = [BlobObservation(name="blue", u=ul, v=vl, area=area, theta=0.0, at_border=False)]
        blobs = BlobFeatures(tick=tick, left=[] if h is None else left,
                             right=[BlobObservation(name="blue", u=ur, v=vr, area=area, theta=0.0, at_border=False)])
        eye = EyeImage(tick=tick, eye="left", rgb=NDArray.from_numpy(image("power", rng, uv=(ul, vl),
                                                                             fingers=fingers)),
                       fx=camera[0], fy=camera[1], cx=camera[2], cy=camera[3])
        before = len(actor.state.crops)
        actor.on_clock(tick, RecogniserFrame(tick=tick, left=eye, blobs=blobs, joints=joints))
        kept.append(len(actor.state.crops) - before)
    # rest (the first 5 sightings are where it lies); lifted and closed: yes; lifted under an open hand: no; hidden
    # under the open hand letting go: no, though it was last seen lifted; hidden under the closed hand: yes
    assert kept == [0] * 6 + [1] * 3 + [0] * 2 + [0] * 3 + [1] * 2


def test_the_motor_likelihood_carries_the_maps_held_out_error() -> None:
    """Motor features are measured by the map: their likelihood adds its held-out error, motor by motor."""
    from actors.recogniser import map_noise

    rmse = {"m_index": 0.2, "m_thumb_rot": 0.3, "m_thumb_close": 0.1, "m_fingers": 0.4}
    c = RecogniserConfig()
    noise = map_noise(c, rmse)
    assert noise is not None
    assert np.allclose(noise, [rmse[m] ** 2 for m in c.hand_motors])
    assert map_noise(c.model_copy(update={"map_noise": False}), rmse) is None
    assert map_noise(c, {"m_index": 0.2}) is None  # a map that does not report every motor: taken as exact
