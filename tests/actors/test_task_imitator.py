"""The task imitator (thesis 4.2 / 4.3.3) on drawn stereo images: coloured squares for the blocks and a skin patch
for the demonstrator's hand, at the pixels the innate head model gives their head-base positions; a demonstration
of one move (the hand comes to the red block, carries it 15 cm along y, lets go and withdraws) is described as one
grasp, one release, one move and a new order of the blocks."""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np
import pytest

from actors.task_imitator import HEAD, TaskImitator, TaskImitatorConfig, TaskImitatorFrame
from schemas.base import Header, NDArray
from schemas.body import EyeImage, JointState, MotorCommand
from schemas.imitation import CHOICE_KEY, ImitationLevel
from schemas.program import TASK_OBSERVED_KEY, TaskCue, TaskCueEvent, TaskEventKind, TaskObserved
from skills import blobs
from skills import task_program as tp
from skills.task_view import HeadGeometry
from tests import head_model

CAMERA = (277.0, 277.0, 160.0, 120.0)
ANGLES = (0.45, -1.0, 0.05, 0.05)
GEOMETRY = HeadGeometry()
TABLE = (200, 200, 195)
COLOURS = {"red": (230, 25, 25), "yellow": (242, 209, 25), "blue": (25, 76, 230), "magenta": (230, 25, 200)}
SKIN = (224, 172, 140)
HALF = 6  # squares of 13-14 px: a block at table distance
DT = 1 / 30
T0 = 50.0  # the sim time of the first frame watched

# the demonstration, in head-base metres (x forward, y left, z up); the table 55 cm below the head base
RED_0 = np.array([0.60, -0.30, -0.55])
RED_1 = RED_0 + np.array([0.0, 0.15, 0.0])  # 15 cm to the robot's left
YELLOW = np.array([0.60, -0.05, -0.55])
BLUE = np.array([0.55, -0.22, -0.55])
MAGENTA = np.array([0.50, -0.40, -0.55])
IN_HAND = np.array([0.04, 0.0, 0.03])  # the hand's patch beside the block it holds, not over it in the images
HAND_0 = RED_0 + IN_HAND + np.array([0.0, -0.15, 0.0])
HAND_AWAY = RED_1 + IN_HAND + np.array([-0.12, 0.0, 0.16])  # 20 cm back and up
RESTART = 62  # a frame of the demonstration: the red block just put down, its release not yet decided
T_REACH, T_GRASP, T_RELEASE, T_LET_GO, T_AWAY, T_END = 0.4, 1.0, 2.0, 2.2, 2.7, 3.2


def project(p: np.ndarray, eye: str, angles=ANGLES, camera=CAMERA, head=GEOMETRY) -> tuple[float, float]:
    """The innate head model's pixel of head-base point ``p`` in one eye (:func:`tests.head_model.project`)."""
    return head_model.project(p, eye, angles, camera, head)


def _span(c: float, half: int) -> tuple[int, int]:
    """Pixel rows (or columns) ``[lo, hi)`` of a square side whose centre is ``c`` to half a pixel (odd or even
    width), so that the blob's centroid is not off by up to half a pixel (the disparity is 1-2 px here)."""
    c2 = round(2 * c)
    m = c2 // 2
    return (m - half, m + half + 1) if c2 % 2 == 0 else (m - half, m + half + 2)


def draw(points: dict[str, np.ndarray], eye: str) -> np.ndarray:
    """The eye's image of the table with a square per thing (``points``: colour name or ``skin`` -> head-base
    point), the skin drawn first (the blocks over it)."""
    img = np.empty((240, 320, 3), np.uint8)
    img[:] = TABLE
    for name in sorted(points, key=lambda n: n != "skin"):
        u, v = project(points[name], eye)
        (u0, u1), (v0, v1) = _span(u, HALF), _span(v, HALF)
        assert 0 < u0 and u1 < 319 and 0 < v0 and v1 < 239, (name, u, v)  # in view, off the border
        img[v0:v1, u0:u1] = SKIN if name == "skin" else COLOURS[name]
    return img


def _lerp(a: np.ndarray, b: np.ndarray, t: float, t0: float, t1: float) -> np.ndarray:
    s = min(max((t - t0) / (t1 - t0), 0.0), 1.0)
    return a + s * (b - a)


def demo(t: float) -> dict[str, np.ndarray]:
    """Where everything is at ``t`` s into the demonstration: the hand comes to the red block (0.4-0.7 s), holds
    it, carries it (1-2 s, 15 cm/s), holds it there, withdraws 20 cm (2.2-2.7 s); the other blocks stay."""
    if t < T_GRASP:
        hand = _lerp(HAND_0, RED_0 + IN_HAND, t, T_REACH, T_REACH + 0.3)
    elif t < T_LET_GO:
        hand = _lerp(RED_0, RED_1, t, T_GRASP, T_RELEASE) + IN_HAND
    else:
        hand = _lerp(RED_1 + IN_HAND, HAND_AWAY, t, T_LET_GO, T_AWAY)
    red = _lerp(RED_0, RED_1, t, T_GRASP, T_RELEASE)
    return {"red": red, "yellow": YELLOW, "blue": BLUE, "skin": hand}


def joints(tick: int, angles=ANGLES) -> JointState:
    names = [*HEAD, "arm_1", "arm_2"]
    q = np.array([*angles, -0.785, -1.3])
    return JointState(tick=tick, names=names, q=NDArray.from_numpy(q), dq=NDArray.from_numpy(np.zeros(len(q))))


def frame(tick: int, t: float, points: dict[str, np.ndarray]) -> TaskImitatorFrame:
    h = Header(sim_time=T0 + t, seq=tick + 1, source="body")
    fx, fy, cx, cy = CAMERA
    eyes = {eye: EyeImage(tick=tick, eye=eye, rgb=NDArray.from_numpy(draw(points, eye)), fx=fx, fy=fy, cx=cx,
                          cy=cy).stamped(h) for eye in ("left", "right")}
    return TaskImitatorFrame(tick=tick, left=eyes["left"], right=eyes["right"], joints=joints(tick).stamped(h))


def watch(actor: TaskImitator, scene: Callable[[float], dict[str, np.ndarray]], seconds: float,
          sequence: int = 1, start: bool = True, first: int = 0, snapshot: int | None = None,
          ) -> tuple[list, TaskObserved | None]:
    """START (unless not ``start``), a frame every 1/30 s for ``seconds`` (from frame ``first``), END; what
    on_clock said and the description. ``snapshot``: the actor's state before that frame is kept in
    ``actor.snapshot``."""
    if start:
        assert actor.on_cue(TaskCue(sequence=sequence, event=TaskCueEvent.START)) is None
    said = []
    n = int(round(seconds / DT))
    for k in range(first, n + 1):
        if k == snapshot:
            actor.snapshot = actor.state.model_dump()  # type: ignore[attr-defined]
        said += actor.on_clock(k, frame(k, k * DT, scene(k * DT))) or []
    out = actor.on_cue(TaskCue(sequence=sequence, event=TaskCueEvent.END, last=True)) or []
    obs = [m for key, m in out if key == TASK_OBSERVED_KEY]
    choices = [m for key, m in out if key == CHOICE_KEY]
    assert len(obs) == len(choices) <= 1 and len(out) == 2 * len(obs)  # the description and the choice
    actor.choice = choices[0] if choices else None  # type: ignore[attr-defined]
    return said, obs[0] if obs else None


def relations(points: dict[str, np.ndarray]) -> list[str]:
    names = {"red": "block_red", "yellow": "block_yellow", "blue": "block_blue"}
    rels = tp.spatial_relations({names[k]: p for k, p in points.items() if k in names},
                                tp.RelationAxis(axis=1, left_positive=True, margin=TaskImitatorConfig().margin_m))
    return sorted(str(r) for r in rels)


def test_the_drawn_colours_are_the_blobs_they_stand_for() -> None:
    img = draw({"red": RED_0, "yellow": YELLOW, "blue": BLUE, "magenta": MAGENTA, "skin": HAND_0}, "left")
    found = blobs.find_blobs(img)
    for name in ("red", "yellow", "blue", "magenta"):
        b = found[name]
        assert b is not None and b.area >= 150 and not b.at_border
        assert (b.u, b.v) == pytest.approx(project({"red": RED_0, "yellow": YELLOW, "blue": BLUE,
                                                    "magenta": MAGENTA}[name], "left"), abs=0.3)
    assert found["green"] is None and found["cyan"] is None  # neither the skin nor the table is a colour


@pytest.fixture(scope="module")
def demonstration() -> tuple[TaskImitator, list, TaskObserved]:
    actor = TaskImitator(TaskImitatorConfig())
    said, obs = watch(actor, demo, T_END, snapshot=RESTART)
    assert obs is not None
    return actor, said, obs


def test_holds_its_gaze_over_the_table_and_its_arm_at_rest() -> None:
    c = TaskImitatorConfig()
    (key, cmd), = TaskImitator(c).on_start()
    assert key == "body/command/task_imitator" and isinstance(cmd, MotorCommand)
    got = dict(zip(cmd.names, cmd.values, strict=True))
    pan, tilt, verge = c.look_at
    assert got == {"head_pan": pan, "head_tilt": tilt, "eye_left_verge": verge, "eye_right_verge": verge, **c.rest}
    assert (pan, tilt, verge) == (0.45, -1.0, 0.05)


def test_one_move_of_the_red_block_one_grasp_one_release_at_their_times(demonstration) -> None:
    actor, said, obs = demonstration
    # nothing published while watching but the gaze and arm held on the first tick (on_start's may be lost)
    ((key, cmd),) = said
    assert key == "body/command/task_imitator" and cmd.names[:2] == ["head_pan", "head_tilt"]
    assert obs.sequence == 1 and obs.start_s == pytest.approx(T0)
    assert obs.frames == int(round(T_END / DT)) + 1 and obs.hand_frames == obs.frames  # the hand always in view
    assert obs.unknown == []
    kinds = [(e.kind, e.object) for e in obs.events]
    assert kinds == [(TaskEventKind.GRASP, "block_red"), (TaskEventKind.RELEASE, "block_red")]
    grasp, release = obs.events
    assert grasp.time == pytest.approx(T_GRASP, abs=0.5) and release.time == pytest.approx(T_RELEASE, abs=0.5)
    assert grasp.detected_time >= grasp.time and release.detected_time >= release.time
    assert grasp.cue == "motion" and release.cue == "still"
    assert np.linalg.norm(np.subtract(grasp.position, RED_0)) < 0.02
    (move,) = obs.moves
    assert move.object == "block_red"
    assert move.grasp_time == grasp.time and move.release_time == release.time
    assert np.linalg.norm(np.subtract(move.start, RED_0)) < 0.02
    assert np.linalg.norm(np.subtract(move.end, RED_1)) < 0.02  # where it was put
    assert actor.state.sequence is None and actor.state.skin is not None
    # a block moved: the program level (issue 12 section 5); the evidence is the description's
    assert actor.choice.level is ImitationLevel.PROGRAM and actor.choice.metric is None
    assert actor.choice.moves == 1 and obs.hand_displacement_m is not None and obs.hand_displacement_m > 0.1


def test_the_chain_of_states_has_the_blocks_new_order(demonstration) -> None:
    _, _, obs = demonstration
    assert len(obs.states) == 2  # the start and after the release
    first, last = obs.states
    before = relations({"red": RED_0, "yellow": YELLOW, "blue": BLUE})
    after = relations({"red": RED_1, "yellow": YELLOW, "blue": BLUE})
    assert "block_blue between block_red and block_yellow" in before
    assert "block_red between block_blue and block_yellow" in after and before != after
    assert first.relations == before and last.relations == after
    assert first.time <= obs.events[0].time + 1e-9 and last.time == pytest.approx(obs.events[1].time)
    where = {p.name: np.asarray(p.position) for p in last.positions}
    assert set(where) == {"block_red", "block_yellow", "block_blue"}
    for name, truth in (("block_red", RED_1), ("block_yellow", YELLOW), ("block_blue", BLUE)):
        assert np.linalg.norm(where[name] - truth) < 0.02, name


def test_restarted_from_its_state_it_goes_on_as_if_it_had_never_stopped(demonstration) -> None:
    actor, _, obs = demonstration
    again = TaskImitator(TaskImitatorConfig())
    again.state = TaskImitator.State.model_validate(actor.snapshot)  # as the host restores a checkpoint
    assert again.state.sequence == 1 and again.state.skin is not None and again.state.frames == RESTART
    assert len(tp.SegmenterState.from_dict(again.state.segmenter).events) == 1  # the grasp, not yet the release
    _, resumed = watch(again, demo, T_END, start=False, first=RESTART)
    assert resumed is not None and resumed.model_dump() == obs.model_dump()


def still(t: float, with_hand: bool = True, extra: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    pts = {"red": RED_0, "yellow": YELLOW, "blue": BLUE, **(extra or {})}
    if with_hand:
        pts["skin"] = HAND_0
    return pts


def test_a_thing_of_an_unknown_colour_is_reported_and_logged_once(caplog) -> None:
    actor = TaskImitator(TaskImitatorConfig())
    with caplog.at_level(logging.WARNING, logger="actors.task_imitator"):
        _, obs = watch(actor, lambda t: still(t, extra={"magenta": MAGENTA}), 0.2)
    assert obs is not None and obs.unknown == ["magenta"]
    warned = [r for r in caplog.records if r.levelno == logging.WARNING and "magenta" in r.getMessage()]
    assert len(warned) == 1
    assert obs.events == [] and obs.moves == []
    assert all("magenta" not in p.name for s in obs.states for p in s.positions)
    # the next demonstration starts with nothing unknown
    _, obs = watch(actor, still, DT, sequence=2)
    assert obs is not None and obs.unknown == []


def test_without_skin_in_view_no_hand_and_no_crash() -> None:
    actor = TaskImitator(TaskImitatorConfig())
    _, obs = watch(actor, lambda t: still(t, with_hand=False), DT)  # 2 frames (a skin fit tried on each: slow)
    assert obs is not None and obs.frames == 2 and obs.hand_frames == 0
    assert obs.events == [] and obs.moves == [] and actor.state.skin is None


def test_frames_before_start_an_end_of_another_task_and_a_replayed_tick() -> None:
    actor = TaskImitator(TaskImitatorConfig())
    ((key, _),) = actor.on_clock(0, frame(0, 0.0, still(0)))  # the first tick holds the gaze and the arm, once
    assert key == "body/command/task_imitator" and actor.state.held
    for k in range(1, 3):  # before any START: not watched
        assert actor.on_clock(k, frame(k, k * DT, still(0))) is None
    assert actor.state.frames == 0 and actor.state.skin is None and actor.state.start_s is None
    assert actor.on_cue(TaskCue(sequence=4, event=TaskCueEvent.END)) is None  # nothing being watched
    actor.on_cue(TaskCue(sequence=5, event=TaskCueEvent.START))
    for k in range(3, 6):
        assert actor.on_clock(k, frame(k, k * DT, still(0))) is None
    assert actor.on_clock(5, frame(5, 5 * DT, still(0))) is None  # the same tick again: not counted twice
    assert actor.state.frames == 3 and actor.state.start_s == pytest.approx(T0 + 3 * DT)
    assert actor.on_cue(TaskCue(sequence=6, event=TaskCueEvent.END)) is None  # another task's end: ignored
    assert actor.state.sequence == 5
    actor.on_clock(6, frame(6, 6 * DT, still(0)))
    out = actor.on_cue(TaskCue(sequence=5, event=TaskCueEvent.END))
    assert out is not None
    ((key, obs), (ckey, choice)) = out
    assert key == TASK_OBSERVED_KEY and obs.sequence == 5 and obs.frames == 4 and obs.hand_frames == 4
    # nothing moved, the hand stood still: nothing to imitate
    assert ckey == CHOICE_KEY and choice.sequence == 5 and choice.level is ImitationLevel.NONE
    assert obs.start_s == pytest.approx(T0 + 3 * DT)
    assert actor.on_clock(7, frame(7, 7 * DT, still(0))) is None and actor.state.sequence is None  # after its end
    # a frame without the head's angles is skipped
    actor.on_cue(TaskCue(sequence=7, event=TaskCueEvent.START))
    f = frame(8, 8 * DT, still(0))
    js = JointState(tick=8, names=["arm_1"], q=NDArray.from_numpy(np.zeros(1)), dq=NDArray.from_numpy(np.zeros(1)))
    assert actor.on_clock(8, f.model_copy(update={"joints": js.stamped(f.left.header)})) is None
    assert actor.state.frames == 0


def _watch_for_replay(actor: TaskImitator, angles=ANGLES) -> list:
    """START, the one-move demonstration seen with the head at ``angles``, END: what was said."""
    said = list(actor.on_cue(TaskCue(sequence=4, event=TaskCueEvent.START)) or [])
    for k in range(int(round(T_END / DT)) + 1):
        f = frame(k, k * DT, demo(k * DT))
        f = f.model_copy(update={"joints": joints(k, angles).stamped(f.joints.header)})
        said += actor.on_clock(k, f) or []
    return said + list(actor.on_cue(TaskCue(sequence=4, event=TaskCueEvent.END, last=True)) or [])


def test_with_replay_it_asks_the_grasper_for_the_moves_in_turn_and_reports_the_replay() -> None:
    from schemas.learning import GAZE_GOAL_KEY, GazeGoal
    from schemas.program import (
        MOVE_REQUEST_KEY,
        TASK_REPLAYED_KEY,
        MoveDone,
        MoveOutcome,
        MoveRequest,
        TaskReplayed,
    )
    from skills.arm_features import project

    actor = TaskImitator(TaskImitatorConfig(replay=True))
    said = _watch_for_replay(actor)
    # the gaze asked of the eyes (they command the head), held at the start and let go at the end; no arm command
    goals = [m for k, m in said if k == GAZE_GOAL_KEY]
    assert [g.hold for g in goals] == [True, True, False] and isinstance(goals[0], GazeGoal)
    assert (goals[0].pan, goals[0].tilt, goals[0].vergence) == TaskImitatorConfig().look_at
    assert not [k for k, _ in said if k.startswith("body/command")]
    (obs,) = [m for k, m in said if k == TASK_OBSERVED_KEY]
    assert [m.object for m in obs.moves] == ["block_red"]
    ((key, req),) = actor.on_cue(TaskCue(sequence=4, event=TaskCueEvent.REPLAY))
    assert key == MOVE_REQUEST_KEY and isinstance(req, MoveRequest)
    assert (req.sequence, req.move, req.object) == (4, 0, "red")  # the grasper knows the block by its colour
    assert np.linalg.norm(np.subtract(req.place, RED_1)) < 0.02  # where the demonstrator put it
    pan, tilt, verge = req.place_gaze  # a gaze that fixates that place: at both image centres
    fx, fy, cx, cy = CAMERA
    uv_l, uv_r = project(np.asarray(req.place), pan, tilt, verge, verge, fx, fy, cx, cy, GEOMETRY.baseline,
                         eye_offset=GEOMETRY.eye_offset)
    np.testing.assert_allclose([*uv_l, *uv_r], [cx, cy, cx, cy], atol=1e-3)
    assert actor.on_move_done(MoveDone(sequence=3, move=0, object="red", outcome=MoveOutcome.PLACED)) is None
    ((key, done),) = actor.on_move_done(MoveDone(sequence=4, move=0, object="red", outcome=MoveOutcome.PLACED))
    assert key == TASK_REPLAYED_KEY and isinstance(done, TaskReplayed)
    assert [(m.object, m.outcome) for m in done.moves] == [("block_red", MoveOutcome.PLACED)] and done.skipped == 0
    assert actor.state.replaying is None


def test_a_replay_not_watched_is_reported_empty_and_frames_of_a_turning_head_do_not_count() -> None:
    from schemas.program import TASK_REPLAYED_KEY

    actor = TaskImitator(TaskImitatorConfig(replay=True))
    said = _watch_for_replay(actor, angles=(0.3, -1.0, 0.05, 0.05))  # the head not yet at the watching gaze
    (obs,) = [m for k, m in said if k == TASK_OBSERVED_KEY]
    assert obs.frames == 0 and obs.moves == []
    # the watching gaze asked of the eyes again on every such frame (another actor may have taken them)
    assert sum(k == "eyes/goal" and m.hold for k, m in said) >= int(round(T_END / DT))
    ((key, done),) = actor.on_cue(TaskCue(sequence=9, event=TaskCueEvent.REPLAY))  # task 9 was never watched
    assert key == TASK_REPLAYED_KEY and done.sequence == 9 and done.moves == []


def test_the_first_settle_s_of_a_demonstration_is_not_watched() -> None:
    """The blocks were just put at the task's start (they jumped there): those frames feed no tracker."""
    _, obs = watch(TaskImitator(TaskImitatorConfig(settle_s=0.3)), demo, T_END)
    full = watch(TaskImitator(TaskImitatorConfig()), demo, T_END)[1]
    assert full is not None and full.frames - obs.frames in (9, 10)  # 0.3 s of frames at 30 Hz (t = 0.3 s rounds)
    assert [m.object for m in obs.moves] == ["block_red"]  # the move (from 0.4 s) still seen
