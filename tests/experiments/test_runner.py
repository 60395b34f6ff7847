"""The generic runner: the stage-1 config turned into one experiment by its overrides; runs through the real
actors are deterministic in lockstep (same seed, same report) and write JSON, PNG and Rerun files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from experiments.base import lookup
from experiments.runner import ExperimentError, experiment_config, run_experiment
from supervisor.config import load_config
from tests.supervisor.conftest import free_port


@pytest.fixture(scope="module")
def base():
    return load_config(Path("stage1"))


def test_config_sets_seed_budget_trials_and_drops_the_gate(base, tmp_path):
    cfg = experiment_config(base, lookup("reach"), seed=7, samples=300, trials=5, out=tmp_path, port=7999)
    assert cfg.actors["learner"].config["budget"] == 300 and cfg.actors["learner"].config["body_maps"] is False
    assert cfg.actors["babbler"].config["seed"] == 7 and cfg.actors["body"].config["seed"] == 7
    assert cfg.actors["reacher"].config["seed"] == 8
    assert cfg.actors["reacher"].config["trials"] == 5 and cfg.actors["reacher"].config["optimise_trials"] == 0
    assert len(cfg.stages) == 1 and cfg.stages[0].advance == [] and cfg.run.stop_at_stage is None
    assert cfg.stages[0].done_when == [] and base.stages[0].done_when, "the experiment ends itself, not the stage"
    assert cfg.run.stop_on == [] and cfg.run.port == 7999 and cfg.run.out_dir == tmp_path
    assert base.stages[0].advance, "the base config is not changed"


@pytest.mark.parametrize(("name", "trials", "body_maps", "reaches", "optimisations"), [
    ("table-2.1", None, True, 0, 0), ("hand-map", None, True, 0, 0), ("fig-2.7", None, False, 0, 0),
    ("learning-curve", None, False, 0, 0), ("fig-2.8", None, False, 0, 3), ("fig-2.8", 2, False, 0, 2),
    ("reach", None, False, 100, 0)])
def test_each_experiment_sets_only_what_it_needs(base, tmp_path, name, trials, body_maps, reaches, optimisations):
    cfg = experiment_config(base, lookup(name), seed=0, samples=100, trials=trials, out=tmp_path)
    assert cfg.actors["learner"].config["body_maps"] is body_maps
    assert cfg.actors["reacher"].config["trials"] == reaches
    assert cfg.actors["reacher"].config["optimise_trials"] == optimisations


@pytest.mark.parametrize(("name", "trials", "grasps"), [("fig-3.2", 50, 50), ("affordances", 10, 60)])
def test_the_grasping_experiments_keep_both_stages_and_the_learning_gate(tmp_path, name, trials, grasps):
    grasping = load_config(Path("grasping"))
    cfg = experiment_config(grasping, lookup(name), seed=3, samples=100, trials=trials, out=tmp_path)
    assert [s.name for s in cfg.stages] == ["learn", "grasp"] and cfg.stages[0].advance == grasping.stages[0].advance
    assert cfg.actors["grasper"].config["trials"] == grasps and cfg.actors["grasper"].config["place_each_trial"]
    assert cfg.actors["learner"].config["stop"] == "learned" and cfg.actors["body"].config["seed"] == 3
    assert bool(cfg.actors["grasper"].config.get("grasp_for")) is (name == "fig-3.2")


def test_table_3_2_learns_then_watches_every_demonstration_labelled(tmp_path):
    recognition = load_config(Path("recognition"))
    cfg = experiment_config(recognition, lookup("table-3.2"), seed=2, samples=100, trials=4, out=tmp_path)
    assert [s.name for s in cfg.stages] == ["learn", "watch"] and cfg.stages[0].advance == recognition.stages[0].advance
    assert cfg.actors["learner"].config["body_maps"] is True  # the visuo-motor map, for Exp. IV
    teacher = cfg.actors["teacher"].config
    assert teacher["all_labelled"] and teacher["train_views"] == [1, 2, 3, 4] and teacher["train_per_view"] == 1
    assert teacher["per_object"] == {"box": 4}
    assert cfg.actors["recogniser"].config["table"] is True
    assert {"teacher", "recogniser"} <= set(cfg.stages[1].participants)


def test_an_override_of_an_actor_the_config_lacks_is_an_error(base, tmp_path):
    exp = lookup("reach")
    no_reacher = base.model_copy(update={"actors": {k: v for k, v in base.actors.items() if k != "reacher"}})
    with pytest.raises(ExperimentError, match="'reacher'"):
        experiment_config(no_reacher, exp, seed=0, samples=100, trials=None, out=tmp_path)
    first = base.stages[0]
    no_evaluator = base.model_copy(update={"stages": [first.model_copy(update={
        "actors": [a for a in first.actors if a != "evaluator"]})]})
    with pytest.raises(ExperimentError, match="reported by 'evaluator'"):
        experiment_config(no_evaluator, exp, seed=0, samples=100, trials=None, out=tmp_path)


@pytest.mark.integration
@pytest.mark.sim
def test_same_seed_same_report_other_seed_other_report(tmp_path):
    def run(seed: int, out: str):
        result = run_experiment("fig-2.7", seed=seed, samples=100, out=tmp_path / out, port=free_port())
        assert {p.suffix for p in result.paths} == {".json", ".png", ".rrd"}
        assert all(p.stat().st_size > 0 for p in result.paths)
        written = json.loads((tmp_path / out / "fig-2.7.json").read_text())
        assert written["samples"] == 100 and written["seed"] == seed and written["run_id"] == result.run.run_id
        return result.report

    a, b, c = run(0, "a"), run(0, "b"), run(1, "c")
    keys = ("true_rad", "predicted_rad", "fraction_within_0_05_rad", "held_out")
    assert all(getattr(a, k) == getattr(b, k) for k in keys), "lockstep runs with the same seed differ"
    assert a.true_rad != c.true_rad


@pytest.mark.parametrize("config", ["program", "program_watch"])
def test_the_program_experiment_keeps_the_configs_learner_and_builds_on_the_watch_only_config(tmp_path, config):
    base = load_config(Path(config))
    cfg = experiment_config(base, lookup("program"), seed=0, samples=2000, trials=3, out=tmp_path)
    assert cfg.actors["task_teacher"].config["tasks"] == 3
    if "learner" in base.actors:  # its stop rule and samples as the config has them, not the runner's budget
        assert cfg.actors["learner"].config["stop"] == base.actors["learner"].config["stop"] == "learned"
        assert "budget" not in cfg.actors["learner"].config
    else:
        assert "learner" not in cfg.actors
