"""The task evaluator (thesis 4.3.3): a task's description against its script (events matched by object, kind and
time; the moves in order; the final relations), whichever arrives first; the ``program`` report once, after the
last task."""

from __future__ import annotations

import json

import pytest

from actors.task_evaluator import (
    TaskEvaluator,
    TaskEvaluatorConfig,
    TaskEvaluatorState,
    program_report,
    score_task,
    scripted_events,
)
from runtime import registry
from schemas.base import Header
from schemas.learning import ExperimentReport
from schemas.program import (
    PROGRAM_SCORE_KEY,
    BlockXY,
    ObjectPosition,
    ObservedEvent,
    ObservedMove,
    ObservedState,
    ProgramScore,
    ScriptedMove,
    ScriptedTask,
    TaskCue,
    TaskCueEvent,
    TaskEventKind,
    TaskObserved,
)
from skills import task_program as tp

REPORT = "experiment/report/program"
LAG = 1.0
MARGIN = 0.02
HEAD_FROM_TABLE = (0.55, -0.02, -0.53)  # a head-base point of the table's centre: the relations do not see it


def header(t: float, seq: int = 1, source: str = "body") -> Header:
    return Header(sim_time=t, seq=seq, source=source)


def script(sequence: int = 1, start_s: float = 20.0, n_moves: int = 2) -> ScriptedTask:
    """Two moves: red onto target_0 (left of everything), then blue onto spot_4 (right of everything); or the
    first only."""
    moves = [ScriptedMove(block="block_red", dest="target_0", dest_xy=(0.02, -0.05), t_grasp=2.2, t_release=4.8),
             ScriptedMove(block="block_blue", dest="spot_4", dest_xy=(-0.095, -0.40), t_grasp=8.1,
                          t_release=10.7)][:n_moves]
    initial = [BlockXY(name="block_red", xy=(-0.10, -0.30)), BlockXY(name="block_yellow", xy=(-0.10, -0.20)),
               BlockXY(name="block_blue", xy=(-0.12, -0.10))]
    where = {b.name: b.xy for b in initial} | {m.block: m.dest_xy for m in moves}
    final = [BlockXY(name=n, xy=xy) for n, xy in where.items()]
    return ScriptedTask(sequence=sequence, seed=100 + sequence, start_s=start_s, length_s=n_moves * 5.9 + 1.0,
                        moves=moves, initial=initial, final=final).stamped(header(start_s))  # type: ignore[return-value]


def head(xy: tuple[float, float]) -> tuple[float, float, float]:
    return xy[0] + HEAD_FROM_TABLE[0], xy[1] + HEAD_FROM_TABLE[1], HEAD_FROM_TABLE[2]


def state(time: float, blocks: dict[str, tuple[float, float]]) -> ObservedState:
    positions = {n: head(xy) for n, xy in blocks.items()}
    rels = tp.spatial_relations(positions, tp.RelationAxis(axis=1, left_positive=True, margin=MARGIN))
    return ObservedState(time=time, positions=[ObjectPosition(name=n, position=p) for n, p in positions.items()],
                         relations=sorted(str(r) for r in rels))


def perfect(task: ScriptedTask, watch_from: float = 0.3, lag: float = 0.0) -> TaskObserved:
    """What a perfect observer, watching from ``watch_from`` s after the script's start, would say (its events
    ``lag`` s late)."""
    start = task.start_s + watch_from
    t0 = task.start_s - start + lag  # the script's time 0 in the observer's
    init = {b.name: b.xy for b in task.initial}
    events, moves, states = [], [], [state(t0 + task.moves[0].t_grasp, init)]
    where = dict(init)
    for m in task.moves:
        a, b = head(where[m.block]), head(m.dest_xy)
        events += [ObservedEvent(kind=TaskEventKind.GRASP, object=m.block, time=t0 + m.t_grasp,
                                 detected_time=t0 + m.t_grasp + 0.1, position=a, cue="motion"),
                   ObservedEvent(kind=TaskEventKind.RELEASE, object=m.block, time=t0 + m.t_release,
                                 detected_time=t0 + m.t_release + 0.3, position=b, cue="still")]
        moves.append(ObservedMove(object=m.block, grasp_time=t0 + m.t_grasp, release_time=t0 + m.t_release,
                                  start=a, end=b))
        where[m.block] = m.dest_xy
        states.append(state(t0 + m.t_release, where))
    assert where == {b.name: b.xy for b in task.final}
    return TaskObserved(sequence=task.sequence, start_s=start, frames=380, hand_frames=300, events=events,
                        states=states, moves=moves).stamped(header(task.start_s + 13.0, source="task_imitator"))  # type: ignore[return-value]


def score(task: ScriptedTask, obs: TaskObserved) -> ProgramScore:
    return score_task(task, obs, LAG, MARGIN)


def test_scripted_events_are_the_moves_grasps_and_releases_in_sim_time() -> None:
    evs = scripted_events(script(start_s=20.0))
    assert [(e.kind, e.obj, e.time) for e in evs] == [
        (tp.EventKind.GRASP, "block_red", pytest.approx(22.2)),
        (tp.EventKind.RELEASE, "block_red", pytest.approx(24.8)),
        (tp.EventKind.GRASP, "block_blue", pytest.approx(28.1)),
        (tp.EventKind.RELEASE, "block_blue", pytest.approx(30.7))]
    assert registry.lookup("task_evaluator") is TaskEvaluator


def test_a_perfect_description_scores_every_event_the_moves_and_the_relations() -> None:
    task = script()
    s = score(task, perfect(task))
    assert s.sequence == 1 and s.scripted == s.detected == s.matched == 4
    assert s.timing_error_s == pytest.approx(0.0, abs=1e-9)
    assert s.moves_correct and s.relations_correct
    assert "block_red left of block_blue" in s.relations and "block_yellow between block_blue and block_red" in \
        s.relations
    late = score(task, perfect(task, lag=0.4))
    assert late.matched == 4 and late.timing_error_s == pytest.approx(0.4)


def test_a_missing_release_a_spurious_grasp_each_count_in_the_events_only() -> None:
    task = script()
    obs = perfect(task)
    missing = obs.model_copy(update={"events": [e for i, e in enumerate(obs.events) if i != 3]})  # blue's release
    s = score(task, missing)
    assert (s.scripted, s.detected, s.matched) == (4, 3, 3)
    assert s.moves_correct and s.relations_correct
    extra = ObservedEvent(kind=TaskEventKind.GRASP, object="block_yellow", time=5.0, detected_time=5.0,
                          position=head((-0.1, -0.2)), cue="occlusion")
    s = score(task, obs.model_copy(update={"events": [*obs.events, extra]}))
    assert (s.scripted, s.detected, s.matched) == (4, 5, 4)
    assert s.moves_correct and s.relations_correct
    # a grasp of the wrong block at the right time matches nothing
    wrong = obs.events[0].model_copy(update={"object": "block_yellow"})
    s = score(task, obs.model_copy(update={"events": [wrong, *obs.events[1:]]}))
    assert (s.detected, s.matched) == (4, 3)


def test_the_moves_in_another_order_or_one_short_are_wrong() -> None:
    task = script()
    obs = perfect(task)
    s = score(task, obs.model_copy(update={"moves": obs.moves[::-1]}))
    assert not s.moves_correct and s.matched == 4 and s.relations_correct
    s = score(task, obs.model_copy(update={"moves": obs.moves[:1]}))
    assert not s.moves_correct and s.relations_correct


def test_a_wrong_final_relation_or_no_state_is_wrong() -> None:
    task = script()
    obs = perfect(task)
    # blue put down left of yellow instead of right of everything
    wrong = state(obs.states[-1].time, {"block_red": (0.02, -0.05), "block_yellow": (-0.10, -0.20),
                                        "block_blue": (-0.095, -0.12)})
    s = score(task, obs.model_copy(update={"states": [*obs.states[:-1], wrong]}))
    assert not s.relations_correct and s.moves_correct and s.matched == 4
    assert "block_blue between block_red and block_yellow" in s.relations
    # only the last state counts: a right state before the wrong one does not save it
    s = score(task, obs.model_copy(update={"states": [*obs.states, wrong]}))
    assert not s.relations_correct
    # a block seen missing from the last state
    short = state(obs.states[-1].time, {"block_red": (0.02, -0.05), "block_blue": (-0.095, -0.40)})
    assert not score(task, obs.model_copy(update={"states": [*obs.states[:-1], short]})).relations_correct
    s = score(task, obs.model_copy(update={"states": []}))
    assert not s.relations_correct and s.relations == []


def test_two_blocks_within_the_margin_are_in_no_order_in_the_truth_and_in_the_view() -> None:
    task = script()
    final = [BlockXY(name="block_red", xy=(0.02, -0.05)), BlockXY(name="block_yellow", xy=(-0.10, -0.20)),
             BlockXY(name="block_blue", xy=(-0.095, -0.21))]  # blue 1 cm right of yellow: no order
    task = task.model_copy(update={"final": final})
    obs = perfect(script())
    near = state(20.0, {"block_red": (0.02, -0.05), "block_yellow": (-0.10, -0.195), "block_blue": (-0.09, -0.21)})
    s = score(task, obs.model_copy(update={"states": [near]}))
    assert s.relations_correct  # 1.5 cm apart in the view: no order either
    far = state(20.0, {"block_red": (0.02, -0.05), "block_yellow": (-0.10, -0.18), "block_blue": (-0.09, -0.21)})
    s = score(task, obs.model_copy(update={"states": [far]}))
    assert not s.relations_correct and "block_blue right of block_yellow" in s.relations
    # a wider margin puts them in no order again
    assert score_task(task, obs.model_copy(update={"states": [far]}), LAG, 0.04).relations_correct


def test_events_later_than_max_lag_are_not_matched() -> None:
    task = script()
    s = score(task, perfect(task, lag=LAG + 0.05))
    assert (s.scripted, s.detected, s.matched) == (4, 4, 0) and s.timing_error_s is None
    assert s.moves_correct and s.relations_correct  # the moves and states are no matter of time
    s = score(task, perfect(task, lag=-(LAG - 0.05)))  # early, within the lag
    assert s.matched == 4 and s.timing_error_s == pytest.approx(LAG - 0.05)
    assert score_task(task, perfect(task, lag=0.6), 0.5, MARGIN).matched == 0


def test_the_description_before_or_after_its_script_is_scored_the_same() -> None:
    task, obs = script(), perfect(script(), lag=0.2)
    a = TaskEvaluator(TaskEvaluatorConfig(max_lag_s=LAG, margin_m=MARGIN))
    assert a.on_observed(obs) is None  # the script not yet there
    assert 1 in a.state.observed
    out_a = a.on_script(task)
    b = TaskEvaluator(TaskEvaluatorConfig(max_lag_s=LAG, margin_m=MARGIN))
    assert b.on_script(task) is None
    out_b = b.on_observed(obs)
    assert out_a is not None and out_b is not None
    assert [(k, m.model_dump()) for k, m in out_a] == [(k, m.model_dump()) for k, m in out_b]
    (score_a,) = [m for k, m in out_a if k == PROGRAM_SCORE_KEY]
    assert score_a.model_dump(exclude={"header"}) == score(task, obs).model_dump(exclude={"header"})
    metrics = {k: m.value for k, m in out_a if k.startswith("metrics/")}
    assert metrics == {"metrics/task_evaluator/event_precision": 1.0, "metrics/task_evaluator/event_recall": 1.0,
                       "metrics/task_evaluator/segmentation_rate": 1.0}
    assert not any(k == REPORT for k, _ in out_a)  # no task flagged last yet
    for ev in (a, b):
        assert ev.state.scripts == {} and ev.state.observed == {} and len(ev.state.scores) == 1
    # and the state round-trips (a checkpoint)
    again = TaskEvaluatorState.model_validate(a.state.model_dump())
    assert again.scores == a.state.scores


def _reports(out) -> list[dict]:
    return [json.loads(m.data_json) for k, m in out or [] if k == REPORT and isinstance(m, ExperimentReport)
            and m.name == "program"]


def _two_tasks(ev: TaskEvaluator, cue_first: bool) -> list:
    """Task 1 (one move) perfect; task 2 (two moves, flagged last) with a missed release and two spurious grasps."""
    out: list = []
    t1, t2 = script(1, 20.0, n_moves=1), script(2, 40.0)
    o2 = perfect(t2)
    extra = ObservedEvent(kind=TaskEventKind.GRASP, object="block_yellow", time=5.0, detected_time=5.0,
                          position=head((-0.1, -0.2)), cue="occlusion")
    extra2 = extra.model_copy(update={"time": 6.0})
    o2 = o2.model_copy(update={"events": [*o2.events[:3], extra, extra2], "moves": o2.moves[:1]})
    out += ev.on_cue(TaskCue(sequence=1, event=TaskCueEvent.START)) or []
    out += ev.on_script(t1) or []
    out += ev.on_cue(TaskCue(sequence=1, event=TaskCueEvent.END)) or []
    out += ev.on_observed(perfect(t1)) or []
    assert not _reports(out)
    out += ev.on_cue(TaskCue(sequence=2, event=TaskCueEvent.START, last=True)) or []
    out += ev.on_script(t2) or []
    assert not _reports(out)
    if cue_first:
        out += ev.on_cue(TaskCue(sequence=2, event=TaskCueEvent.END, last=True)) or []
        assert not _reports(out)  # flagged last but not scored yet
        out += ev.on_observed(o2) or []
    else:
        out += ev.on_observed(o2) or []
        out += ev.on_cue(TaskCue(sequence=2, event=TaskCueEvent.END, last=True)) or []
    return out


@pytest.mark.parametrize("cue_first", [True, False])
def test_the_program_report_once_after_the_last_task_is_scored_with_pooled_precision_and_recall(cue_first) -> None:
    ev = TaskEvaluator(TaskEvaluatorConfig(max_lag_s=LAG, margin_m=MARGIN))
    out = _two_tasks(ev, cue_first)
    (rep,) = _reports(out)
    assert rep["n_tasks"] == 2 and [t["sequence"] for t in rep["tasks"]] == [1, 2]
    # pooled: (2 + 3) matched of (2 + 5) detected and of (2 + 4) scripted, not the mean of the tasks' ratios
    # (which would be 0.8 and 0.875)
    assert rep["event_precision"] == pytest.approx(5 / 7)
    assert rep["event_recall"] == pytest.approx(5 / 6)
    assert rep["timing_error_median_s"] == pytest.approx(0.0, abs=1e-9)
    assert rep["segmentation_rate"] == pytest.approx(0.5)  # task 2's moves are one short
    assert rep["success_rate"] is None
    t2 = rep["tasks"][1]
    assert (t2["scripted"], t2["detected"], t2["matched"]) == (4, 5, 3) and not t2["moves_correct"]
    assert t2["scripted_moves"] == ["block_red -> target_0", "block_blue -> spot_4"]
    assert t2["observed_moves"] == ["block_red"] and t2["n_moves"] == 2
    scores = [m for k, m in out if k == PROGRAM_SCORE_KEY]
    assert [s.sequence for s in scores] == [1, 2]
    precision = [m.value for k, m in out if k == "metrics/task_evaluator/event_precision"]
    recall = [m.value for k, m in out if k == "metrics/task_evaluator/event_recall"]
    assert precision == pytest.approx([1.0, 5 / 7]) and recall == pytest.approx([1.0, 5 / 6])  # totals so far
    # never again: another cue flagged last, another task
    assert not _reports(ev.on_cue(TaskCue(sequence=2, event=TaskCueEvent.END, last=True)))
    t3 = script(3, 60.0)
    assert not _reports((ev.on_script(t3) or []) + (ev.on_observed(perfect(t3)) or []))
    assert not _reports(ev.on_cue(TaskCue(sequence=3, event=TaskCueEvent.END, last=True)))


def test_no_report_without_a_task_flagged_last() -> None:
    ev = TaskEvaluator(TaskEvaluatorConfig())
    t = script()
    out = (ev.on_script(t) or []) + (ev.on_observed(perfect(t)) or [])
    out += ev.on_cue(TaskCue(sequence=1, event=TaskCueEvent.END)) or []
    assert not _reports(out) and not ev.state.reported


def test_program_report_of_nothing_and_of_nothing_detected() -> None:
    rep = program_report([])
    assert rep["n_tasks"] == 0 and rep["event_precision"] is None and rep["event_recall"] is None
    assert rep["segmentation_rate"] is None and rep["success_rate"] is None
    task = script()
    blind = perfect(task).model_copy(update={"events": [], "moves": [], "states": []})
    row = score(task, blind).model_dump(exclude={"header"})
    rep = program_report([row])
    assert rep["event_precision"] is None and rep["event_recall"] == 0.0 and rep["timing_error_median_s"] is None
    assert rep["segmentation_rate"] == 0.0


# ------------------------------------------------------------------------------------ the choice (section 5)


def _choice(sequence: int, level: str, metric: str | None = None):
    from schemas.imitation import ArmMetric, ImitationChoice, ImitationLevel

    return ImitationChoice(sequence=sequence, level=ImitationLevel(level),
                           metric=None if metric is None else ArmMetric(metric), reason="test", moves=0)


def test_each_choice_is_scored_against_the_demonstrations_intent_and_reported_after_the_last() -> None:
    from schemas.imitation import CHOICE_SCORE_KEY
    from schemas.program import TaskCue as Cue
    from schemas.program import TaskCueEvent as Ev

    ev = TaskEvaluator()
    shown = {1: "task", 2: "hover_left", 3: "lift_left", 4: "lift_left"}
    for seq, what in shown.items():
        ev.on_cue(Cue(sequence=seq, event=Ev.START, shown=what, last=seq == 4))
    out = dict(ev.on_choice(_choice(1, "program")) or [])
    assert out[CHOICE_SCORE_KEY].correct and out[CHOICE_SCORE_KEY].intended_level.value == "program"
    out = dict(ev.on_choice(_choice(2, "action", "free_elbow")) or [])
    assert out[CHOICE_SCORE_KEY].correct and out[CHOICE_SCORE_KEY].intended_metric.value == "free_elbow"
    out = dict(ev.on_choice(_choice(3, "action", "free_elbow")) or [])
    assert not out[CHOICE_SCORE_KEY].correct  # lift_left's intent is the full arm
    assert "experiment/report/metric-choice" not in out
    out = dict(ev.on_choice(_choice(4, "program")) or [])  # a gesture taken for a task
    assert not out[CHOICE_SCORE_KEY].correct
    rep = json.loads(out["experiment/report/metric-choice"].data_json)
    assert rep["n"] == 4 and rep["accuracy"] == 0.5 and rep["level_accuracy"] == 0.75
    assert rep["metric_accuracy"] == 0.5  # of the two chosen and intended at the action level
    assert ev.on_cue(Cue(sequence=4, event=Ev.END, shown="lift_left", last=True)) is None  # reported once


def test_a_choice_no_cue_named_is_not_scored(caplog) -> None:
    ev = TaskEvaluator()
    assert ev.on_choice(_choice(9, "none")) is None
    assert "no cue named" in caplog.text


WORLD = (0.45, 0.0)  # the table centre in the world (the table not turned)


def world(xy: tuple[float, float], dx: float = 0.0, dy: float = 0.0) -> list[float]:
    return [xy[0] + WORLD[0] + dx, xy[1] + WORLD[1] + dy]


def test_a_replay_succeeds_when_every_block_moved_as_shown_within_5_cm_and_the_relations_match() -> None:
    from actors.task_evaluator import score_replay
    from schemas.program import MoveOutcome, ReplayedMove, TaskReplayed

    task = script()
    start = {b.name: world(b.xy) for b in task.initial}
    final = {b.name: world(b.xy) for b in task.final}
    replayed = TaskReplayed(sequence=1, moves=[ReplayedMove(object="block_red", place=(0.5, 0.0, -0.5),
                                                            outcome=MoveOutcome.PLACED)])
    ok = score_replay(task, start, final, replayed, 0.05, MARGIN)
    assert ok.success and ok.relations_correct and ok.max_error_m == pytest.approx(0.0, abs=1e-12)
    assert (ok.placed, ok.moves) == (1, 2)
    # 4 cm off: still within; 6 cm off along x (the order along y unchanged): not
    near = dict(final, block_red=world(task.final[0].xy, dx=0.04))
    assert score_replay(task, start, near, replayed, 0.05, MARGIN).success
    far = dict(final, block_red=world(dict((b.name, b.xy) for b in task.final)["block_red"], dx=0.06))
    s = score_replay(task, start, far, replayed, 0.05, MARGIN)
    assert not s.success and s.relations_correct and s.max_error_m == pytest.approx(0.06)
    # nothing moved: the blocks' relations are the start's, not the demonstration's end
    s = score_replay(task, start, start, None, 0.05, MARGIN)
    assert not s.success and not s.relations_correct and s.placed == 0
    # a block lost from the poses (knocked off the world) fails
    assert not score_replay(task, start, {k: v for k, v in final.items() if k != "block_blue"}, None, 0.05,
                            MARGIN).success


def test_with_replay_the_report_waits_for_the_last_replay_and_gives_the_success_rate() -> None:
    import numpy as np

    from schemas.base import NDArray
    from schemas.program import REPLAY_SCORE_KEY, TaskReplayed
    from schemas.truth import Poses

    def poses(where: dict[str, tuple[float, float]]) -> Poses:
        names = list(where)
        pos = np.array([[*world(where[n]), 0.79] for n in names])
        quat = np.tile([1.0, 0.0, 0.0, 0.0], (len(names), 1))
        return Poses(tick=1, names=[*names, "arm_1"], position=NDArray.from_numpy(np.vstack([pos, np.zeros(3)])),
                     quaternion=NDArray.from_numpy(np.vstack([quat, [1.0, 0.0, 0.0, 0.0]])))

    ev = TaskEvaluator(TaskEvaluatorConfig(replay=True))
    task = script()
    ev.on_script(task)
    out = ev.on_cue(TaskCue(sequence=1, event=TaskCueEvent.END, last=True)) or []
    out += ev.on_observed(perfect(task)) or []
    assert not [m for k, m in out if k == REPORT]  # the replay is still to come
    ev.on_poses(poses({b.name: b.xy for b in task.initial}))
    ev.on_cue(TaskCue(sequence=1, event=TaskCueEvent.REPLAY, last=True))
    ev.on_replayed(TaskReplayed(sequence=1, moves=[]))
    ev.on_poses(poses({b.name: b.xy for b in task.final}))
    out = ev.on_cue(TaskCue(sequence=1, event=TaskCueEvent.REPLAYED, last=True)) or []
    (s,) = [m for k, m in out if k == REPLAY_SCORE_KEY]
    assert s.success
    (rep,) = [m for k, m in out if k == REPORT]
    data = json.loads(rep.data_json)
    assert data["success_rate"] == 1.0 and len(data["replays"]) == 1 and data["segmentation_rate"] == 1.0
