"""Evaluation of program-level imitation's segmentation (thesis section 4.3.3; issue 12 section 4) against the
script. Evaluation only: it reads ``truth/task`` (the script the body played: its grasps and releases and the
blocks' true places); what it computes goes to metrics and reports, never back to the robot.

Per task, when the task imitator's description arrives (``imitator/task``), against the script of the same
sequence:

* **Events**: the detected grasps and releases matched one-to-one with the script's by object and kind within
  ``max_lag_s`` (:func:`skills.task_program.score_events`), both in sim time; the timing error of each match.
* **Moves**: the detected moves (grasp-release pairs) are the script's, the same blocks in the same order.
* **The final world state**: the last observed state's spatial relations against those of the blocks' true final
  places (:func:`skills.task_program.spatial_relations` along the robot's y, which the table frame's y is
  parallel to, with the imitator's margin).

Published per task as :class:`~schemas.program.ProgramScore` on ``evaluator/program``; metrics
``metrics/task_evaluator/{event_precision,event_recall,segmentation_rate}`` (totals so far); after the task flagged
``last`` by the caregiver, the ``program`` report (:func:`program_report`).

**The replay** (``replay``; step 5 of section 4.2's algorithm): at the caregiver's ``replay`` cue the blocks' true
places (``truth/poses``) are where the task started (the caregiver put them back); at its ``replayed`` cue they are
where the robot left them. The replay succeeds (:func:`score_replay`) when the blocks' final spatial relations
are the demonstration's final ones and each block moved as in the demonstration to within ``tolerance_m`` (5 cm,
issue 12): the robot's displacement of it against the script's, so the comparison needs no table frame (the table
is not turned: its axes are the world's). :class:`~schemas.program.ReplayScore` on ``evaluator/replay``, metric
``replay_success_rate``; the report then waits for the last task's replay and gives ``success_rate``.

**The choice of what to imitate** (issue 12 section 5): each :class:`~schemas.imitation.ImitationChoice` against
the demonstration's intent (:func:`intent`: a task is the program level; a gesture the action level with its
script's ``intent``, full arm or free elbow), as :class:`~schemas.imitation.ChoiceScore` on ``evaluator/choice``;
after the last demonstration, the ``metric-choice`` report (:func:`choice_report`) when there were choices.
"""

from __future__ import annotations

import json
import logging
import math
from typing import Any

import numpy as np
from pydantic import Field

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.lockstep import TickFrame, port
from runtime.registry import register
from runtime.state import ActorState
from schemas.base import Message
from schemas.imitation import CHOICE_KEY, CHOICE_SCORE_KEY, ArmMetric, ChoiceScore, ImitationChoice, ImitationLevel
from schemas.learning import REPORT_KEY, ExperimentReport, report_key
from schemas.metrics import METRIC_KEY, Metric, metric_key
from schemas.program import (
    MOVE_DONE_KEY,
    PROGRAM_SCORE_KEY,
    REPLAY_SCORE_KEY,
    TASK_CUE_KEY,
    TASK_OBSERVED_KEY,
    TASK_REPLAYED_KEY,
    TASK_TRUTH_KEY,
    BlockXY,
    MoveDone,
    MoveOutcome,
    ProgramScore,
    ReplayScore,
    ScriptedTask,
    TaskCue,
    TaskCueEvent,
    TaskObserved,
    TaskReplayed,
)
from schemas.truth import POSES_KEY, Poses
from skills import task_program as tp

log = logging.getLogger(__name__)


class TaskEvaluatorConfig(ActorConfig):
    max_lag_s: float = Field(1.0, gt=0, description="a detected event matches a scripted one within this [s]")
    margin_m: float = Field(0.02, ge=0, description="the relations' margin (the task imitator's)")
    replay: bool = Field(False, description="the robot replays each task: score it, and report after the last's")
    tolerance_m: float = Field(0.05, gt=0, description="a replayed block within this of the demonstration's [m]")


class TaskEvaluatorState(ActorState):
    scripts: dict[int, dict[str, Any]] = {}
    """Scripted tasks by sequence (ScriptedTask.model_dump), until scored."""
    observed: dict[int, dict[str, Any]] = {}
    """Descriptions that came before their script."""
    scores: list[dict[str, Any]] = []
    """Every task scored (ProgramScore.model_dump plus the move count and the observed states)."""
    last: int | None = None
    """The sequence flagged ``last`` by the caregiver."""
    reported: bool = False
    shown: dict[int, str] = {}
    """What each demonstration was ("task" or the gesture script), from the caregiver's cues."""
    choices: list[dict[str, Any]] = []
    """Every choice scored (ChoiceScore.model_dump plus its reason and evidence)."""
    choice_reported: bool = False
    replay_scripts: dict[int, dict[str, Any]] = {}
    """Scripted tasks by sequence, until their replay is scored."""
    replay_start: dict[int, dict[str, list[float]]] = {}
    """The blocks' true table-plane places at the replay cue [m, world]."""
    replayed: dict[int, dict[str, Any]] = {}
    """The robot's reports of its replays (TaskReplayed.model_dump)."""
    replays: list[dict[str, Any]] = []
    """Every replay scored (ReplayScore.model_dump)."""


def scripted_events(task: ScriptedTask) -> list[tp.TaskEvent]:
    """The script's grasps and releases in sim time [s]."""
    out = []
    for m in task.moves:
        out.append(tp.TaskEvent(tp.EventKind.GRASP, m.block, task.start_s + m.t_grasp))
        out.append(tp.TaskEvent(tp.EventKind.RELEASE, m.block, task.start_s + m.t_release))
    return out


def observed_events(obs: TaskObserved) -> list[tp.TaskEvent]:
    return [tp.TaskEvent(tp.EventKind(e.kind.value), e.object, obs.start_s + e.time, e.position) for e in obs.events]


def score_task(task: ScriptedTask, obs: TaskObserved, max_lag_s: float, margin_m: float) -> ProgramScore:
    """One task's :class:`ProgramScore` (module docstring)."""
    scripted, detected = scripted_events(task), observed_events(obs)
    s = tp.score_events(detected, scripted, max_lag_s)
    lags = [abs(d.time - sc.time) for d, sc in s.matches]
    axis = tp.RelationAxis(axis=1, left_positive=True, margin=margin_m)
    true_final = tp.spatial_relations({b.name: b.xy for b in task.final}, axis)
    seen_final = frozenset()
    relations: list[str] = []
    if obs.states:
        last = obs.states[-1]
        seen_final = tp.spatial_relations({p.name: p.position for p in last.positions}, axis)
        relations = sorted(str(r) for r in seen_final)
    return ProgramScore(sequence=task.sequence, scripted=len(scripted), detected=len(detected), matched=len(s.matches),
                        timing_error_s=float(np.median(lags)) if lags else None,
                        moves_correct=[m.object for m in obs.moves] == [m.block for m in task.moves],
                        relations_correct=bool(obs.states) and seen_final == true_final, relations=relations)


def score_replay(task: ScriptedTask, start: dict[str, list[float]], final: dict[str, list[float]],
                 replayed: TaskReplayed | None, tolerance_m: float, margin_m: float) -> ReplayScore:
    """One replay's :class:`ReplayScore` (module docstring): ``start`` and ``final`` the blocks' true places
    (world x, y [m]) at the replay's start and end; a block the poses lack counts as off by infinity."""
    axis = tp.RelationAxis(axis=1, left_positive=True, margin=margin_m)
    initial = {b.name: np.asarray(b.xy) for b in task.initial}
    errors: list[BlockXY] = []
    worst = 0.0
    for b in task.final:
        if b.name not in start or b.name not in final or b.name not in initial:
            worst = math.inf
            continue
        moved = np.asarray(final[b.name]) - np.asarray(start[b.name])
        err = moved - (np.asarray(b.xy) - initial[b.name])
        errors.append(BlockXY(name=b.name, xy=(float(err[0]), float(err[1]))))
        worst = max(worst, float(np.linalg.norm(err)))
    true_final = tp.spatial_relations({b.name: b.xy for b in task.final}, axis)
    got = tp.spatial_relations({k: tuple(v) for k, v in final.items() if k in initial}, axis)
    placed = 0 if replayed is None else sum(m.outcome == MoveOutcome.PLACED for m in replayed.moves)
    relations_ok = got == true_final
    return ReplayScore(sequence=task.sequence, success=relations_ok and worst <= tolerance_m,
                       relations_correct=relations_ok, max_error_m=min(worst, 1e3), tolerance_m=tolerance_m,
                       errors_m=errors, relations=sorted(str(r) for r in got), placed=placed, moves=len(task.moves))


def intent(shown: str) -> tuple[ImitationLevel, ArmMetric | None]:
    """The level and metric a demonstration asks for: a task the program level; a gesture the action level with
    its script's ``intent`` (:class:`sim.demonstrator.script.DemoScript`)."""
    if shown == "task":
        return ImitationLevel.PROGRAM, None
    from sim.demonstrator.script import load_demo

    script_intent = load_demo(shown).intent
    return ImitationLevel.ACTION, None if script_intent is None else ArmMetric(script_intent)


def score_choice(msg: ImitationChoice, shown: str) -> ChoiceScore:
    level, metric = intent(shown)
    correct = msg.level == level and (level != ImitationLevel.ACTION or msg.metric == metric)
    return ChoiceScore(sequence=msg.sequence, shown=shown, level=msg.level, metric=msg.metric, intended_level=level,
                       intended_metric=metric, correct=correct)


def choice_report(choices: list[dict[str, Any]]) -> dict[str, Any]:
    """The ``metric-choice`` report: per demonstration its choice; ``accuracy`` the fraction chosen as intended
    (level, and the metric at the action level); ``level_accuracy``; ``metric_accuracy`` over the demonstrations
    chosen and intended at the action level."""
    ok = [c["correct"] for c in choices]
    lv = [c["level"] == c["intended_level"] for c in choices]
    act = [c["metric"] == c["intended_metric"] for c in choices
           if c["level"] == ImitationLevel.ACTION.value and c["intended_level"] == ImitationLevel.ACTION.value]
    return {"demonstrations": choices, "n": len(choices), "accuracy": float(np.mean(ok)) if ok else None,
            "level_accuracy": float(np.mean(lv)) if lv else None,
            "metric_accuracy": float(np.mean(act)) if act else None}


def program_report(scores: list[dict[str, Any]]) -> dict[str, Any]:
    """The ``program`` report: per task its score; over all the event precision and recall (matched over detected
    and over scripted, pooled), the median timing error, the fraction of tasks whose moves and final relations
    were both segmented right (``segmentation_rate``). ``success_rate`` is the replay's: None while the robot does
    not replay the tasks."""
    detected = sum(s["detected"] for s in scores)
    scripted = sum(s["scripted"] for s in scores)
    matched = sum(s["matched"] for s in scores)
    lags = [s["timing_error_s"] for s in scores if s["timing_error_s"] is not None]
    ok = [s["moves_correct"] and s["relations_correct"] for s in scores]
    return {"tasks": scores, "n_tasks": len(scores),
            "event_precision": matched / detected if detected else None,
            "event_recall": matched / scripted if scripted else None,
            "timing_error_median_s": float(np.median(lags)) if lags else None,
            "segmentation_rate": float(np.mean(ok)) if ok else None,
            "success_rate": None}


def replay_report(replays: list[dict[str, Any]], scores: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """The replay's part of the ``program`` report: per task its score, the success rate, the moves placed; with the
    segmentation's ``scores``, the success rate over the tasks whose moves and final relations were segmented right
    (the replay's own share of the failures)."""
    right = {s["sequence"] for s in scores or [] if s["moves_correct"] and s["relations_correct"]}
    given = [r["success"] for r in replays if r["sequence"] in right]
    return {"replays": replays, "success_rate": float(np.mean([r["success"] for r in replays])) if replays else None,
            "success_rate_segmented_right": float(np.mean(given)) if given else None,
            "moves_placed": sum(r["placed"] for r in replays), "moves": sum(r["moves"] for r in replays),
            "max_error_median_m": float(np.median([r["max_error_m"] for r in replays])) if replays else None}


class TaskEvaluatorFrame(TickFrame):
    poses: Poses | None = port(POSES_KEY)


@register
class TaskEvaluator(Actor):
    name = "task_evaluator"
    inputs = {TASK_TRUTH_KEY: "on_script", TASK_OBSERVED_KEY: "on_observed", TASK_CUE_KEY: "on_cue",
              CHOICE_KEY: "on_choice", TASK_REPLAYED_KEY: "on_replayed", MOVE_DONE_KEY: "on_move_done"}
    Frame = TaskEvaluatorFrame
    State = TaskEvaluatorState
    state: TaskEvaluatorState
    outputs = (PROGRAM_SCORE_KEY, CHOICE_SCORE_KEY, REPLAY_SCORE_KEY, METRIC_KEY, REPORT_KEY)
    Config = TaskEvaluatorConfig

    def __init__(self, config: TaskEvaluatorConfig | None = None) -> None:
        super().__init__(config)
        self.config: TaskEvaluatorConfig
        self._blocks: dict[str, list[float]] = {}  # the blocks' latest true world (x, y) (not kept: per tick)

    def on_clock(self, tick: int, frame: TickFrame) -> Outputs:
        assert isinstance(frame, TaskEvaluatorFrame)
        return None if frame.poses is None else self.on_poses(frame.poses)

    def on_poses(self, msg: Poses) -> Outputs:
        if not self.config.replay:
            return None
        pos = msg.position.to_numpy()
        self._blocks = {n: [float(pos[i, 0]), float(pos[i, 1])] for i, n in enumerate(msg.names)
                        if n.startswith("block_")}
        return None

    def on_move_done(self, msg: MoveDone) -> Outputs:
        """Logged with where the blocks truly are then (world x, y [cm]): what each move of a replay did."""
        if self.config.replay:
            log.info("task_evaluator: replay of task %d, move %d (%s): %s; the blocks at %s", msg.sequence, msg.move,
                     msg.object, msg.outcome.value,
                     self._where())
        return None

    def _where(self) -> str:
        """The blocks' true places for the log: ``red (47.0, -19.0), ...`` (world x, y [cm])."""
        return ", ".join(f"{n[6:]} ({100 * xy[0]:.1f}, {100 * xy[1]:.1f})" for n, xy in self._blocks.items())

    def on_replayed(self, msg: TaskReplayed) -> Outputs:
        self.state.replayed = {**self.state.replayed, msg.sequence: msg.model_dump(mode="json", exclude={"header"})}
        return None

    def on_script(self, msg: ScriptedTask) -> Outputs:
        self.state.scripts = {**self.state.scripts, msg.sequence: msg.model_dump(exclude={"header"})}
        if self.config.replay:
            self.state.replay_scripts = {**self.state.replay_scripts,
                                         msg.sequence: msg.model_dump(exclude={"header"})}
        obs = self.state.observed.pop(msg.sequence, None)
        return None if obs is None else self._score(msg, TaskObserved.model_validate(obs))

    def on_observed(self, msg: TaskObserved) -> Outputs:
        script = self.state.scripts.get(msg.sequence)
        if script is None:
            self.state.observed = {**self.state.observed, msg.sequence: msg.model_dump(exclude={"header"})}
            return None
        return self._score(ScriptedTask.model_validate(script), msg)

    def on_cue(self, msg: TaskCue) -> Outputs:
        if msg.shown is not None:
            self.state.shown = {**self.state.shown, msg.sequence: msg.shown}
        if msg.last:
            self.state.last = msg.sequence
        if self.config.replay and msg.event == TaskCueEvent.REPLAY:
            self.state.replay_start = {**self.state.replay_start, msg.sequence: dict(self._blocks)}
            log.info("task_evaluator: replay of task %d starts; the blocks at %s", msg.sequence, self._where())
        if self.config.replay and msg.event == TaskCueEvent.REPLAYED:
            return (self._score_replay(msg.sequence) or []) + (self._maybe_report() or [])
        return self._maybe_report()

    def _score_replay(self, sequence: int) -> list[tuple[str, Message]] | None:
        st, c = self.state, self.config
        script, start = st.replay_scripts.get(sequence), st.replay_start.get(sequence)
        if script is None or start is None:
            log.warning("task_evaluator: replay of task %d without its script or start; not scored", sequence)
            return None
        raw = st.replayed.get(sequence)
        score = score_replay(ScriptedTask.model_validate(script), start, dict(self._blocks),
                             None if raw is None else TaskReplayed.model_validate(raw), c.tolerance_m, c.margin_m)
        st.replay_scripts = {k: v for k, v in st.replay_scripts.items() if k != sequence}
        st.replays = [*st.replays, score.model_dump(mode="json", exclude={"header"})]
        log.info("task_evaluator: replay of task %d: %s (relations %s, worst block %.1f cm, %d of %d moves placed; "
                 "off by %s cm)", sequence, "success" if score.success else "failure",
                 "right" if score.relations_correct else "wrong", 100 * score.max_error_m, score.placed, score.moves,
                 ", ".join(f"{e.name[6:]} {100 * math.hypot(*e.xy):.1f}" for e in score.errors_m))
        rate = replay_report(st.replays)["success_rate"]
        return [(REPLAY_SCORE_KEY, score),
                (metric_key(self.name, "replay_success_rate"), Metric(name="replay_success_rate", value=float(rate)))]

    def on_choice(self, msg: ImitationChoice) -> Outputs:
        st = self.state
        shown = st.shown.get(msg.sequence)
        if shown is None:
            log.warning("task_evaluator: a choice for demonstration %d, which no cue named; not scored", msg.sequence)
            return None
        score = score_choice(msg, shown)
        st.choices = [*st.choices, {**score.model_dump(mode="json", exclude={"header"}), "reason": msg.reason,
                                    "moves": msg.moves, "displaced": msg.displaced,
                                    "hand_displacement_m": msg.hand_displacement_m,
                                    "elbow_lift_m": msg.elbow_lift_m, "elbow_frames": msg.elbow_frames}]
        log.info("task_evaluator: demonstration %d (%s): chose %s%s, %s", msg.sequence, shown, msg.level.value,
                 "" if msg.metric is None else f" ({msg.metric.value})", "right" if score.correct else "wrong")
        acc = choice_report(st.choices)["accuracy"]
        return [(CHOICE_SCORE_KEY, score), (metric_key(self.name, "choice_accuracy"),
                                            Metric(name="choice_accuracy", value=float(acc)))] + \
            (self._maybe_report() or [])

    def _score(self, task: ScriptedTask, obs: TaskObserved) -> Outputs:
        c, st = self.config, self.state
        score = score_task(task, obs, c.max_lag_s, c.margin_m)
        st.scripts = {k: v for k, v in st.scripts.items() if k != task.sequence}
        row = {**score.model_dump(exclude={"header"}), "n_moves": len(task.moves),
               "scripted_moves": [f"{m.block} -> {m.dest}" for m in task.moves],
               "observed_moves": [m.object for m in obs.moves], "hand_frames": obs.hand_frames,
               "frames": obs.frames, "unknown": list(obs.unknown),
               "states": [{"time": s.time, "relations": s.relations} for s in obs.states]}
        st.scores = [*st.scores, row]
        log.info("task_evaluator: task %d: %d/%d events matched (%d detected), moves %s, relations %s",
                 task.sequence, score.matched, score.scripted, score.detected,
                 "right" if score.moves_correct else "wrong", "right" if score.relations_correct else "wrong")
        rep = program_report(st.scores)
        out: list[tuple[str, Message]] = [(PROGRAM_SCORE_KEY, score)]
        for name in ("event_precision", "event_recall", "segmentation_rate"):
            v = rep[name]
            if v is not None and math.isfinite(v):
                out.append((metric_key(self.name, name), Metric(name=name, value=float(v))))
        return out + (self._maybe_report() or [])

    def _maybe_report(self) -> list[tuple[str, Message]] | None:
        st = self.state
        out: list[tuple[str, Message]] = []
        if st.last is None:
            return None
        replayed = not self.config.replay or any(r["sequence"] == st.last for r in st.replays)
        if not st.reported and replayed and any(s["sequence"] == st.last for s in st.scores):
            st.reported = True
            report = program_report(st.scores)
            if self.config.replay:
                report = {**report, **replay_report(st.replays, st.scores)}
            out.append((report_key("program"), ExperimentReport(name="program", data_json=json.dumps(report))))
        if not st.choice_reported and any(c["sequence"] == st.last for c in st.choices):
            st.choice_reported = True
            out.append((report_key("metric-choice"), ExperimentReport(
                name="metric-choice", data_json=json.dumps(choice_report(st.choices)))))
        return out or None
