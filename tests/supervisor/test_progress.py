"""The progress line for output that is no terminal: its content, and the supervisor saying it every period."""

from __future__ import annotations

from pathlib import Path

from schemas.base import Header
from schemas.learning import LearnerProgress
from schemas.wire import encode
from supervisor.config import Condition, load_config
from supervisor.progress import progress_line
from supervisor.supervisor import Options, Supervisor

GATE = [Condition(metric="metrics/learner/smm_within_0_05", op=">=", threshold=0.9),
        Condition(metric="metrics/reacher/reach_in_view", op=">=", threshold=0.99),
        Condition(metric="metrics/evaluator/reach_within_8cm", op=">=", threshold=0.99)]


def test_line_gives_elapsed_stage_samples_and_each_gate_metric_against_its_threshold():
    progress = LearnerProgress(tick=900, samples=812, held_out=200, budget=2000, phase="babbling")
    metrics = {"metrics/learner/smm_within_0_05": 0.953, "metrics/reacher/reach_in_view": 0.5}
    line = progress_line(125.4, "stage-1", progress, metrics, GATE)
    assert line == ("progress 2:05 stage stage-1, samples 812/2000 (babbling), gate learner/smm_within_0_05 0.953"
                    " >= 0.9 met, reacher/reach_in_view 0.5 (needs >= 0.99),"
                    " evaluator/reach_within_8cm none (needs >= 0.99)")


def test_line_without_learner_progress_or_gate():
    assert progress_line(3.0, "s", None, {"metrics/learner/samples": 40.0}, []) == \
        "progress 0:03 stage s, samples 40, no gate"
    assert "samples none yet" in progress_line(0.0, "s", None, {}, GATE)


def test_supervisor_says_a_progress_line_every_period_and_none_without_one():
    said: list[tuple[str, str]] = []
    cfg = load_config(Path("stage1"))
    sup = Supervisor(cfg, Options(progress_every_s=10.0), lambda level, text: said.append((level, text)))
    t0 = sup.started_at
    sup.learner_progress = encode(LearnerProgress(tick=5, samples=4, held_out=1, budget=2000, phase="babbling")
                                  .stamped(Header(seq=1, source="learner")))
    for t in (1.0, 9.9, 10.0, 12.0, 19.9, 20.5, 25.0):
        sup._say_progress(t0 + t)
    assert [level for level, _ in said] == ["progress", "progress"]
    assert said[0][1].startswith("progress 0:10 stage stage-1, samples 4/2000 (babbling), gate learner/smm")
    assert said[1][1].startswith("progress 0:20 ")
    quiet = Supervisor(cfg, Options(), lambda level, text: said.append((level, text)))
    quiet._say_progress(quiet.started_at + 100.0)
    assert len(said) == 2
