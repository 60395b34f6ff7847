"""The recogniser on drawn eye images: a skin-coloured hand at a blue object, pinching (precision) or wrapping it
(power). It learns from the labelled demonstrations, then recognises unlabelled ones frame by frame."""

from __future__ import annotations

import json

import cv2
import numpy as np

from actors.recogniser import FeatureSpace, Recogniser, RecogniserConfig, RecogniserFrame, RecogniserState
from schemas.base import NDArray
from schemas.body import EyeImage
from schemas.grasp import Affordances, GraspCount, ObjectAffordance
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


def image(grasp: str | None, rng: np.random.Generator, light: float = 1.0) -> np.ndarray:
    """320 x 240: floor, table, the blue object, and (unless None) the hand at it: precision = two thin fingers
    meeting on the object's top; power = a broad palm with fingers wrapped round it."""
    img = np.zeros((240, 320, 3), np.uint8)
    img[:] = (89, 89, 94)
    img[110:] = (200, 200, 195)
    u, v = int(OBJ_UV[0]), int(OBJ_UV[1])
    cv2.circle(img, (u, v), 16, (25, 75, 225), -1)
    skin = tuple(int(min(255, c * 255 * light)) for c in SKIN)
    du, dv = rng.integers(-3, 4, size=2)
    if grasp == "precision":
        cv2.rectangle(img, (u - 40 + du, v - 60 + dv), (u - 10 + du, v - 30 + dv), skin, -1)  # the back of the hand
        cv2.line(img, (u - 12 + du, v - 32 + dv), (u - 2, v - 16), skin, 3)  # index
        cv2.line(img, (u - 30 + du, v - 32 + dv), (u - 2, v - 14), skin, 3)  # thumb
    elif grasp == "power":
        cv2.ellipse(img, (u + du, v - 24 + dv), (30, 16), 0, 0, 360, skin, -1)  # the palm over the object
        for k in range(4):
            cv2.rectangle(img, (u - 24 + 12 * k + du, v - 16), (u - 18 + 12 * k + du, v + 10), skin, -1)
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
