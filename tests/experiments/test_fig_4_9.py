"""fig-4.9 and fig-4.10: the stored results have the issue's keys, every gesture at every place, and they plot
(thesis Figs. 4.9-4.10, issue 12)."""

from __future__ import annotations

import json

import pytest

from experiments.base import lookup
from experiments.outputs import write_outputs
from tests.experiments.conftest import RESULTS, assert_png, stored


@pytest.mark.parametrize(("name", "vpt", "metric"), [("fig-4.9", "3d", "im_3d"), ("fig-4.10", "2d", "im_2d")])
def test_the_stored_result_has_every_gesture_at_every_place(name: str, vpt: str, metric: str) -> None:
    report = stored(name)  # validates docs/results/NAME.json against the report's model
    data = json.loads((RESULTS / f"{name}.json").read_text())
    assert data["vpt"] == vpt
    cells = {(g["name"], g["azimuth_deg"]) for g in data["gestures"]}
    names = ("wave", "point", "arm_trajectory", "circle", "reach_up")  # the thesis' three and two new ones
    assert cells == {(n, a) for n in names for a in (180.0, 150.0, 210.0)}
    for g in data["gestures"]:
        assert {"name", "azimuth_deg", metric, "hand_rms_cm", "elbow_rms_cm"} <= set(g)
        assert g[metric] > 0 and g["hand_rms_cm"] > 0 and g["elbow_rms_cm"] > 0
        assert g["hand_rms_2d_cm"] <= g["hand_rms_cm"] + 1e-9  # the frontal plane drops one coordinate
        assert 0 <= g["lag_s"] <= 1.0 and g["frames"] > 0
        overlay = g["overlay"]  # Fig. 4.9's check: the two arms at a few instants, in B
        assert 2 <= len(overlay) <= 6 and all(len(k) == 4 and all(len(p) == 3 for p in k) for k in overlay)
    assert len(report.gestures) == 15


@pytest.mark.parametrize("name", ["fig-4.9", "fig-4.10"])
def test_the_report_plots(name: str, tmp_path) -> None:
    assert_png(write_outputs(lookup(name), stored(name), tmp_path)[1])
