"""The imitator on drawn eye images (the drawn demonstrator of tests/skills/test_demonstrator_view.py): the empty
scene learned as background, then the demonstrator seen, view-point transformed and mapped to arm targets by a
learned map; no command when it is not seen."""

from __future__ import annotations

import json

import numpy as np
import pytest

from actors.imitator import HEAD, Imitator, ImitatorConfig, ImitatorFrame
from schemas.base import NDArray
from schemas.body import EyeImage, JointState, MotorCommand
from schemas.imitation import GestureCue, GestureEvent, ImitationPhase, ImitationState, VptKind
from schemas.learning import ModelMessage
from skills import gesture_imitation
from skills.arm_smm import FreeElbowSMM, SequentialSMM
from skills.demonstrator_view import Missing
from tests.skills.test_demonstrator_view import _person

JOINTS = ["arm_1", "arm_2", "arm_3", "arm_4"]


def _frame(tick: int, rgb: np.ndarray) -> ImitatorFrame:
    eye = EyeImage(tick=tick, eye="left", rgb=NDArray.from_numpy(rgb), fx=207.8, fy=207.8, cx=159.5, cy=119.5)
    names = [*HEAD, *JOINTS]
    joints = JointState(tick=tick, names=names, q=NDArray.from_numpy(np.zeros(len(names))),
                        dq=NDArray.from_numpy(np.zeros(len(names))))
    return ImitatorFrame(tick=tick, left=eye, joints=joints)


def _empty(rng: np.random.Generator) -> np.ndarray:
    rgb, _, _ = _person()
    base = np.full_like(rgb, 90)
    return np.clip(base + rng.integers(-1, 2, base.shape), 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def maps() -> tuple[ModelMessage, ModelMessage, SequentialSMM]:
    """Maps fitted on a made-up linear body (joints from the elbow and wrist positions): what matters is that the
    imitator feeds them and sends what they say."""
    rng = np.random.default_rng(0)
    f = rng.uniform(-0.4, 0.4, (300, 6))
    q = f[:, :4] @ np.array([[1.0, 0.2, 0.0, 0.1], [0.0, 1.0, 0.3, 0.0], [0.2, 0.0, 1.0, 0.0],
                             [0.0, 0.1, 0.0, 1.0]]) + 0.1 * f[:, 4:5]
    smm = SequentialSMM(4, 5, seed=0).fit(f, q)
    free = FreeElbowSMM(4, 5, seed=0).fit(f[:, 3:6], q)
    full = ModelMessage(map="full_arm_smm", version=1, kind="sequential_mlp", samples=300,
                        inputs=["elbow-shoulder", "wrist-shoulder"], outputs=JOINTS,
                        params_json=json.dumps({"smm": smm.to_dict(), "shoulder_head_m": [0, 0, 0]}))
    elbow = ModelMessage(map="free_elbow_smm", version=1, kind="free_elbow_mlp", samples=300,
                         inputs=["wrist-shoulder", "arm_3"], outputs=JOINTS,
                         params_json=json.dumps({"smm": free.to_dict(), "shoulder_head_m": [0, 0, 0]}))
    return full, elbow, smm


def _learn_background(actor: Imitator, frames: int = 6) -> list:
    rng = np.random.default_rng(1)
    out = list(actor.on_cue(GestureCue(sequence=0, event=GestureEvent.AWAY)) or [])
    for k in range(frames):
        out += actor.on_clock(k, _frame(k, _empty(rng))) or []
    return out


def _states(out: list) -> list[ImitationState]:
    return [m for _, m in out if isinstance(m, ImitationState)]


def _commands(out: list) -> list[MotorCommand]:
    return [m for k, m in out if isinstance(m, MotorCommand) and k == "body/command/imitator"]


def test_holds_its_gaze_and_does_nothing_before_the_background(maps) -> None:
    actor = Imitator(ImitatorConfig(settle_frames=0, background_frames=5))
    (key, cmd), = actor.on_start()
    assert key == "body/command/imitator" and cmd.names == list(HEAD) and cmd.values[1] < 0  # looks down a little
    actor.on_model(maps[0])
    actor.on_cue(GestureCue(sequence=1, event=GestureEvent.START, gesture="wave", azimuth_deg=180.0))
    rgb, _, _ = _person()
    assert not actor.on_clock(0, _frame(0, rgb))  # no background yet: it does not imitate
    assert actor.state.phase == ImitationPhase.WAITING


def test_learns_the_empty_scene_then_imitates_with_the_learned_map(maps) -> None:
    full, _, smm = maps
    actor = Imitator(ImitatorConfig(settle_frames=1, background_frames=5, smoothing=1.0))
    actor.on_model(full)
    out = _learn_background(actor, frames=6)
    assert actor.state.phase == ImitationPhase.READY and actor.state.bg_count == 5  # the first frame skipped
    assert all(s.phase in (ImitationPhase.BACKGROUND, ImitationPhase.READY) for s in _states(out))
    actor.on_cue(GestureCue(sequence=1, event=GestureEvent.START, gesture="wave", azimuth_deg=180.0))
    rgb, _, pts = _person()
    out = actor.on_clock(10, _frame(10, rgb))
    (state,), (cmd,) = _states(out), _commands(out)
    assert state.phase == ImitationPhase.IMITATING and state.missing is None and state.sequence == 1
    image = state.image_points.to_numpy()
    assert np.linalg.norm(image[3] - pts["elbow"]) < 4.0  # the elbow marker, drawn
    arm = state.points_robot.to_numpy()
    # on the robot's links, in its body frame: the arm hangs below the shoulder
    assert np.allclose(np.linalg.norm(np.diff(arm, axis=0), axis=1), ImitatorConfig().robot_links_m)
    assert arm[1, 2] < -0.2 and arm[2, 2] < arm[1, 2]
    want = gesture_imitation.targets_3d(smm, arm)
    assert cmd.names == JOINTS and np.allclose(cmd.values, want)
    assert state.command == dict(zip(JOINTS, cmd.values, strict=True))
    assert actor.state.skin is not None  # trained once, on that first frame
    # the end of the gesture: back to waiting for the next
    actor.on_cue(GestureCue(sequence=1, event=GestureEvent.END, gesture="wave", azimuth_deg=180.0))
    assert actor.state.phase == ImitationPhase.READY and not actor.on_clock(11, _frame(11, rgb))


def test_says_what_it_did_not_see_and_commands_nothing(maps) -> None:
    actor = Imitator(ImitatorConfig(settle_frames=0, background_frames=5))
    actor.on_model(maps[0])
    _learn_background(actor)
    actor.on_cue(GestureCue(sequence=1, event=GestureEvent.START, gesture="wave", azimuth_deg=180.0))
    rgb, _, _ = _person()
    assert _commands(actor.on_clock(10, _frame(10, rgb)))
    rgb, _, _ = _person(elbow=False)
    out = actor.on_clock(11, _frame(11, rgb))
    (state,) = _states(out)
    assert state.missing == Missing.NO_ELBOW.value and not _commands(out) and state.points_robot is None
    out = actor.on_clock(12, _frame(12, _empty(np.random.default_rng(3))))
    assert _states(out)[0].missing == Missing.NO_PERSON.value and not _commands(out)


def test_without_a_learned_map_it_watches_but_does_not_move(maps) -> None:
    actor = Imitator(ImitatorConfig(settle_frames=0, background_frames=5))
    _learn_background(actor)
    actor.on_cue(GestureCue(sequence=1, event=GestureEvent.START))
    rgb, _, _ = _person()
    out = actor.on_clock(10, _frame(10, rgb))
    (state,) = _states(out)
    assert state.missing is None and state.points_robot is not None and state.command is None
    assert not _commands(out)


def test_the_2d_vpt_and_the_free_elbow_map(maps) -> None:
    _, elbow, _ = maps
    c = ImitatorConfig(vpt=VptKind.TWO_D, settle_frames=0, background_frames=5, smoothing=1.0)
    actor = Imitator(c)
    actor.on_model(elbow)
    _learn_background(actor)
    actor.on_cue(GestureCue(sequence=1, event=GestureEvent.START))
    rgb, _, pts = _person()
    out = actor.on_clock(10, _frame(10, rgb))
    (state,), (cmd,) = _states(out), _commands(out)
    wrist = state.points_robot.to_numpy()[2]
    assert wrist[0] == pytest.approx(c.plane_x_m)
    # the hand hangs to the demonstrator's right of its shoulder: the robot's wrist to its own right (-y), below
    assert wrist[1] < 0 and wrist[2] < -0.3
    assert np.isnan(state.points_robot.to_numpy()[1]).all()  # the elbow is left free
    assert len(cmd.values) == 4 and np.all(np.isfinite(cmd.values))
    mirrored = Imitator(c.model_copy(update={"mirror": False}))
    mirrored.on_model(elbow)
    _learn_background(mirrored)
    mirrored.on_cue(GestureCue(sequence=1, event=GestureEvent.START))
    other = _states(mirrored.on_clock(10, _frame(10, rgb)))[0].points_robot.to_numpy()[2]
    assert other[1] == pytest.approx(-wrist[1]) and other[2] == pytest.approx(wrist[2])
