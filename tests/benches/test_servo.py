"""``baltazar bench servo``: the pure part at a tiny size, and the closed-loop part end to end (integration).

No speed is asserted; only that every figure is there, positive and finite, and that the configs are the ones the
bench promises.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from benches import servo as bench_servo
from skills import moments

ROW_FIGURES = ("law_us", "features_us", "broyden_us", "iteration_us", "pinv_us", "law_ratio", "iteration_ratio",
               "iterations_per_s")


def _positive(value) -> bool:
    return isinstance(value, float) and math.isfinite(value) and value > 0


def test_the_drawn_target_is_detected_and_the_jacobian_well_conditioned():
    found = moments.detect_points(bench_servo.target_image())
    assert found is not None and found.points.shape == (4, 2)
    J = bench_servo.stacked_jacobian(np.random.default_rng(1))
    s = np.linalg.svd(J, compute_uv=False)
    assert J.shape == (6, 6) and s[0] <= 3.0 + 1e-9 and s[-1] >= 1.0 - 1e-9
    assert [b.shape for b in bench_servo._split(J)] == [(2, 6), (1, 6), (1, 6), (2, 6)]


def test_law_part_reports_every_figure_for_one_to_four_tasks():
    result = bench_servo.bench_law(iterations=10, repeat=1)
    assert result["baseline"] == "numpy_pinv_6x6" and _positive(result["pinv_us"]) and _positive(result["detect_us"])
    assert [r["tasks"] for r in result["rows"]] == [1, 2, 3, 4]
    assert [r["rows"] for r in result["rows"]] == [2, 3, 4, 6]
    assert result["rows"][-1]["task_names"] == ["centering", "zoom", "orientation", "perspective"]
    for row in result["rows"]:
        for key in ROW_FIGURES:
            assert _positive(row[key]), (key, row)
    with pytest.raises(ValueError):
        bench_servo.bench_law(repeat=0)
    with pytest.raises(ValueError):
        bench_servo.bench_loop(seconds=0)


def test_run_bench_law_only_prints_table_or_json(capsys):
    result = bench_servo.run(True, iterations=10, repeat=1, loop=False)
    assert json.loads(capsys.readouterr().out.strip()) == result  # exactly one JSON object on stdout
    assert set(result) == {"law"}
    bench_servo.run(False, iterations=10, repeat=1, loop=False)
    out = capsys.readouterr().out
    for header in ("tasks", "law us", "law ÷ pinv", "Broyden us", "iteration us", "detect_points"):
        assert header in out, header


def test_table_shows_the_loop_part():
    law = bench_servo.bench_law(iterations=10, repeat=1)
    loop = {"servo_ticks_per_s": 40.5, "body_eyes_ticks_per_s": 45.0, "ratio": 0.9, "phases": {"explore": 600},
            "explore_motions": 100000, "settle_ticks": 5, "seconds": 15.0, "warmup_s": 3.0, "repeat": 3}
    out = bench_servo.format_table({"law": law, "loop": loop})
    for text in ("ticks/s", "÷ body+eyes", "servo", "body+eyes", "0.900", "45.00", "explore 600"):
        assert text in out, text


def test_loop_config_explores_without_gate(tmp_path):
    cfg = bench_servo.loop_config(7001, tmp_path)
    assert cfg.run.port == 7001 and not cfg.run.record
    assert cfg.run.stop_on == [] and cfg.run.stop_at_stage is None
    servo = cfg.actors["servo"]
    assert servo.impl == "broyden"
    assert servo.config["explore_motions"] == bench_servo.EXPLORE_MOTIONS
    assert servo.config["settle_ticks"] == bench_servo.SETTLE_TICKS
    assert cfg.actors["body"].config["hand_plate"] is True
    (stage,) = cfg.stages
    assert stage.actors == ["body", "servo"] and stage.participants == ["servo"] and stage.advance == []
    base = bench_servo.loop_config(7001, tmp_path, baseline=True)
    assert set(base.actors) == {"body", "eyes"} and base.actors["body"] == cfg.actors["body"]
    assert base.stages[0].actors == ["body", "eyes"] and base.stages[0].participants == ["eyes"]


@pytest.mark.integration
@pytest.mark.sim
@pytest.mark.timeout(240)
def test_loop_part_servoes_in_lockstep(port):
    result = bench_servo.bench_loop(seconds=4.0, repeat=1, port=port, warmup_s=1.0)
    assert result["servo_ticks_per_s"] > 0 and result["body_eyes_ticks_per_s"] > 0 and result["ratio"] > 0
    assert set(result["phases"]) == {"explore"}  # the window is all per-tick estimator updates and commands
