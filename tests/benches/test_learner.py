"""``baltazar bench learner``: the LWR part at tiny sizes, and the pipeline part end to end (integration).

No speed is asserted; only that every figure is there, positive and finite.
"""

from __future__ import annotations

import json
import math

import pytest

from benches import learner as bench_learner

ROW_FIGURES = ("update_us", "predict_us", "baseline_us", "update_ratio", "predict_ratio", "update_per_s")


def _positive(value) -> bool:
    return isinstance(value, float) and math.isfinite(value) and value > 0


def test_filled_state_has_exactly_m_kernels():
    for m in (1, 5, 20):
        state = bench_learner.filled_state(m, seed=3)
        assert state.n_kernels == m and state.max_kernels == m
        assert state.n_in == 4 and state.n_out == 2


def test_lwr_part_reports_every_figure():
    result = bench_learner.bench_lwr([5, 20], samples=10, repeat=2)
    assert result["baseline_us"] > 0 and result["baseline"] == "rls_step_5x2"
    assert [r["kernels"] for r in result["rows"]] == [5, 20]
    for row in result["rows"]:
        for key in ROW_FIGURES:
            assert _positive(row[key]), (key, row)
    for key in ("update_us_per_kernel", "predict_us_per_kernel"):
        assert isinstance(result[key], float) and math.isfinite(result[key])  # a slope: noisy, any sign
    assert bench_learner.bench_lwr([7], samples=3, repeat=1)["update_us_per_kernel"] is None
    with pytest.raises(ValueError):
        bench_learner.bench_lwr([5], repeat=0)
    with pytest.raises(ValueError):
        bench_learner.bench_pipeline(seconds=0)


def test_run_bench_lwr_only_prints_table_or_json(capsys):
    result = bench_learner.run(True, samples=5, kernels=[5, 20], repeat=1, pipeline=False)
    assert json.loads(capsys.readouterr().out.strip()) == result  # exactly one JSON object on stdout
    assert set(result) == {"lwr"}
    bench_learner.run(False, samples=5, kernels=[5, 20], repeat=1, pipeline=False)
    out = capsys.readouterr().out
    headers = ("kernels", "update us", "update ÷ RLS", "predict us", "predict ÷ RLS", "growth per kernel")
    for header in headers:
        assert header in out, header


def test_table_shows_the_pipeline_part():
    lwr = bench_learner.bench_lwr([5], samples=3, repeat=1)
    pipeline = {"samples_per_s": 9.5, "metric_samples_per_s": 9.4, "ticks_per_s": 10.0,
                "samples_per_tick": 0.95, "baseline_ticks_per_s": 12.5, "tick_ratio": 0.8, "seconds": 40.0,
                "warmup_s": 5.0, "repeat": 3}
    out = bench_learner.format_table({"lwr": lwr, "pipeline": pipeline})
    for text in ("samples/s", "ticks/s", "ticks ÷ body+eyes", "pipeline", "body+eyes", "0.800", "12.50"):
        assert text in out, text


def test_pipeline_config_babbles_without_gate(tmp_path):
    cfg = bench_learner.pipeline_config(7001, tmp_path)
    assert cfg.run.port == 7001 and not cfg.run.record
    assert cfg.run.stop_on == [] and cfg.run.stop_at_stage is None
    assert cfg.actors["learner"].config["budget"] == bench_learner.HUGE_BUDGET
    assert "reacher" not in cfg.actors and "evaluator" not in cfg.actors
    (stage,) = cfg.stages
    assert stage.actors == ["body", "eyes", "babbler", "learner"] and stage.advance == []
    base = bench_learner.pipeline_config(7001, tmp_path, body_only=True)
    assert base.stages[0].actors == ["body", "eyes"] and base.stages[0].participants == ["eyes"]


@pytest.mark.integration
@pytest.mark.sim
@pytest.mark.timeout(240)
def test_pipeline_part_babbles(port):
    result = bench_learner.bench_pipeline(seconds=10.0, repeat=1, port=port, warmup_s=2.0)
    assert result["samples_per_s"] > 0 and result["ticks_per_s"] > 0
    assert result["baseline_ticks_per_s"] > 0 and result["tick_ratio"] > 0
