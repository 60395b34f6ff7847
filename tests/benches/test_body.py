"""``baltazar bench body`` end to end, tiny: the body actor over a real router and bare SAPIEN, one small size.

No speed is asserted; only that every figure is there, positive and finite.
"""

from __future__ import annotations

import json
import math

import pytest

from benches import body as bench_body

FIGURES = ("stereo_fps", "bare_stereo_fps", "steps_per_s", "bare_steps_per_s", "overhead_ratio")


def test_headline_resolution_and_names():
    assert bench_body.headline_resolution(bench_body.RESOLUTIONS) == (320, 240)
    assert bench_body.headline_resolution(((80, 60), (96, 72), (128, 96))) == (96, 72)
    assert bench_body.res_name(640, 480) == "640x480"
    assert bench_body.body_config(160, 120, seed=3) == {"width": 160, "height": 120, "stage_timeout_s": 0.0,
                                                        "seed": 3}
    with pytest.raises(ValueError):
        bench_body.measure(repeat=0)


def test_table_prints_every_resolution(capsys):
    result = {"resolution": "320x240", "shader": "lambert", "substeps": 8, "repeat": 3,
              "bare_physics_steps_per_s": 9000.0, "sim_stereo_fps": 30.0, "overhead_target_met": True,
              "stereo_fps_target_met": False, "stereo_fps": 25.0}
    for res in ("160x120", "320x240"):
        result.update({f"stereo_fps_{res}": 25.0, f"bare_stereo_fps_{res}": 28.0, f"overhead_ratio_{res}": 1.12,
                       f"steps_per_s_{res}": 200.0, f"bare_steps_per_s_{res}": 224.0})
    bench_body._print_table(result)
    out = capsys.readouterr().out
    assert "160x120" in out and "320x240" in out and "1.12x" in out and "missed" in out


@pytest.mark.integration
@pytest.mark.sim
@pytest.mark.timeout(120)
def test_bench_reports_every_figure(capsys):
    result = bench_body.run(True, resolutions=((80, 60),), warmup_s=0.3, window_s=0.6, headline_window_s=0.6)
    printed = json.loads(capsys.readouterr().out.strip())  # exactly one JSON object on stdout
    assert printed == result
    assert result["resolution"] == "80x60"
    for key in (*FIGURES, *(f"{k}_80x60" for k in FIGURES), "bare_physics_steps_per_s", "sim_stereo_fps",
                "sim_steps_per_s"):
        assert isinstance(result[key], float), key
        assert math.isfinite(result[key]) and result[key] > 0, (key, result[key])
    assert result["steps_per_s"] == pytest.approx(result["stereo_fps"] * result["substeps"], rel=0.25)
    assert result["overhead_target_met"] in (True, False) and result["stereo_fps_target_met"] in (True, False)
