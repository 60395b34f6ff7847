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
``metrics/task_evaluator/{event_precision,event_recall,segmented}`` (totals so far); after the task flagged
``last`` by the caregiver, the ``program`` report (:func:`program_report`).
"""

from __future__ import annotations

import json
import logging
import math
from typing import Any

import numpy as np
from pydantic import Field

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.registry import register
from runtime.state import ActorState
from schemas.base import Message
from schemas.learning import REPORT_KEY, ExperimentReport, report_key
from schemas.metrics import METRIC_KEY, Metric, metric_key
from schemas.program import (
    PROGRAM_SCORE_KEY,
    TASK_CUE_KEY,
    TASK_OBSERVED_KEY,
    TASK_TRUTH_KEY,
    ProgramScore,
    ScriptedTask,
    TaskCue,
    TaskObserved,
)
from skills import task_program as tp

log = logging.getLogger(__name__)


class TaskEvaluatorConfig(ActorConfig):
    max_lag_s: float = Field(1.0, gt=0, description="a detected event matches a scripted one within this [s]")
    margin_m: float = Field(0.02, ge=0, description="the relations' margin (the task imitator's)")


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


@register
class TaskEvaluator(Actor):
    name = "task_evaluator"
    inputs = {TASK_TRUTH_KEY: "on_script", TASK_OBSERVED_KEY: "on_observed", TASK_CUE_KEY: "on_cue"}
    State = TaskEvaluatorState
    state: TaskEvaluatorState
    outputs = (PROGRAM_SCORE_KEY, METRIC_KEY, REPORT_KEY)
    Config = TaskEvaluatorConfig

    def __init__(self, config: TaskEvaluatorConfig | None = None) -> None:
        super().__init__(config)
        self.config: TaskEvaluatorConfig

    def on_script(self, msg: ScriptedTask) -> Outputs:
        self.state.scripts = {**self.state.scripts, msg.sequence: msg.model_dump(exclude={"header"})}
        obs = self.state.observed.pop(msg.sequence, None)
        return None if obs is None else self._score(msg, TaskObserved.model_validate(obs))

    def on_observed(self, msg: TaskObserved) -> Outputs:
        script = self.state.scripts.get(msg.sequence)
        if script is None:
            self.state.observed = {**self.state.observed, msg.sequence: msg.model_dump(exclude={"header"})}
            return None
        return self._score(ScriptedTask.model_validate(script), msg)

    def on_cue(self, msg: TaskCue) -> Outputs:
        if msg.last:
            self.state.last = msg.sequence
        return self._maybe_report()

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
        if st.reported or st.last is None or not any(s["sequence"] == st.last for s in st.scores):
            return None
        st.reported = True
        return [(report_key("program"), ExperimentReport(name="program",
                                                         data_json=json.dumps(program_report(st.scores))))]
