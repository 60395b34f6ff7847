"""`baltazar experiment`: the stage-1 config turned into one experiment; runs through the real actors are
deterministic in lockstep (same seed, same report), and write JSON, PNG and Rerun files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from supervisor.config import load_config
from supervisor.experiment import ExperimentError, experiment_config, run_experiment
from tests.supervisor.conftest import free_port


def test_experiment_config_sets_seed_budget_trials_and_drops_the_gate(tmp_path):
    base = load_config(Path("stage1"))
    cfg = experiment_config(base, "reach", seed=7, samples=300, trials=5, out=tmp_path, port=7999)
    assert cfg.actors["learner"].config["budget"] == 300 and cfg.actors["learner"].config["body_maps"] is False
    assert cfg.actors["babbler"].config["seed"] == 7 and cfg.actors["body"].config["seed"] == 7
    assert cfg.actors["reacher"].config["trials"] == 5 and cfg.actors["reacher"].config["optimise_trials"] == 0
    assert len(cfg.stages) == 1 and cfg.stages[0].advance == [] and cfg.run.stop_at_stage is None
    assert cfg.run.port == 7999 and cfg.run.out_dir == tmp_path
    t21 = experiment_config(base, "table-2.1", seed=0, samples=100, trials=None, out=tmp_path)
    assert t21.actors["learner"].config["body_maps"] is True and t21.actors["reacher"].config["trials"] == 0
    f28 = experiment_config(base, "fig-2.8", seed=0, samples=100, trials=None, out=tmp_path)
    assert f28.actors["reacher"].config["optimise_trials"] == 3
    with pytest.raises(ExperimentError, match="unknown experiment"):
        experiment_config(base, "fig-9.9", seed=0, samples=100, trials=None, out=tmp_path)


@pytest.mark.integration
@pytest.mark.sim
def test_same_seed_same_report_other_seed_other_report(tmp_path):
    def run(seed: int, out: str) -> dict:
        report, paths = run_experiment("fig-2.7", seed=seed, samples=100, out=tmp_path / out, port=free_port())
        assert {p.suffix for p in paths} == {".json", ".png", ".rrd"} and all(p.stat().st_size > 0 for p in paths)
        assert json.loads((tmp_path / out / "fig-2.7.json").read_text())["samples"] == 100
        return report

    a, b, c = run(0, "a"), run(0, "b"), run(1, "c")
    keys = ("true_rad", "predicted_rad", "fraction_within_0_05_rad", "held_out")
    assert all(a[k] == b[k] for k in keys), "lockstep runs with the same seed differ"
    assert a["true_rad"] != c["true_rad"]
