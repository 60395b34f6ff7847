"""The output writer of ``baltazar experiment NAME``: JSON, PNG plots and terminal lines."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from supervisor.experiment_report import EXPERIMENTS, THESIS, summary_lines, write_outputs

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _synthetic(name: str) -> dict:
    rng = np.random.default_rng(0)
    if name == "table-2.1":
        return {"samples": 120, "train": 100, "test": 20, "joints": ["arm_1", "arm_2", "arm_3", "arm_4"],
                "mse_deg2": {"arm_1": 0.0123456789, "arm_2": 0.05, "arm_3": 2.5, "arm_4": 4.75}}
    if name == "fig-2.7":
        true = {j: rng.uniform(-1.0, 0.5, 40).tolist() for j in ("arm_1", "arm_2")}
        pred = {j: (np.asarray(v) + rng.normal(0, 0.03, 40)).tolist() for j, v in true.items()}
        return {"samples": 200, "held_out": 40, "joints": ["arm_1", "arm_2"], "true_rad": true,
                "predicted_rad": pred, "fraction_within_0_05_rad": {"arm_1": 0.925, "arm_2": 0.875}}
    if name == "fig-2.8":
        q = [[0.1 * i, -0.05 * i, 0.2, 0.3 - 0.02 * i] for i in range(8)]
        travel = {"arm_1": 0.7, "arm_2": -0.35, "arm_3": 0.0, "arm_4": -0.14}
        cost = [1.0 / (i + 1) for i in range(8)]
        return {"joint_names": ["arm_1", "arm_2", "arm_3", "arm_4"], "cost": cost, "joints_rad": q,
                "cost_reduction": 0.875, "joint_travel_rad": travel, "final_image_error_rad": 0.0125}
    if name == "learning-curve":
        return {"samples": [50, 100, 250, 500, 1000, 2000],
                "fraction_within_0_05_rad": {"arm_1": [0.2, 0.4, 0.7, 0.91, 0.95, 0.97],
                                             "arm_2": [0.1, 0.3, 0.6, 0.8, 0.88, 0.93]},
                "median_error_rad": {"arm_1": [0.2, 0.1, 0.06, 0.03, 0.02, 0.015],
                                     "arm_2": [0.3, 0.15, 0.08, 0.05, 0.03, 0.02]}}
    if name == "reach":
        return {"trials": 30, "in_view_fraction": 0.9, "in_fovea_fraction": 0.7,
                "distance_m": rng.uniform(0.01, 0.15, 30).tolist()}
    raise AssertionError(name)


def _assert_png(path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    assert width >= 200 and height >= 150
    assert len(data) > 2000


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_write_outputs_png_and_json(name, tmp_path):
    report = _synthetic(name)
    paths = write_outputs(name, report, tmp_path / "out")
    assert paths == [tmp_path / "out" / f"{name}.json", tmp_path / "out" / f"{name}.png"]
    assert all(p.exists() for p in paths)
    assert json.loads(paths[0].read_text()) == report
    _assert_png(paths[1])


def test_json_is_pretty_sorted_and_keeps_floats(tmp_path):
    report = {"b": 0.1 + 0.2, "a": {"z": 1, "y": np.float64(1e-17)}, "trials": np.int64(3),
              "distance_m": np.array([0.5, 0.25])}
    path = write_outputs("reach", report, tmp_path)[0]
    text = path.read_text()
    assert text.index('"a"') < text.index('"b"') < text.index('"distance_m"') < text.index('"trials"')
    assert "\n  " in text
    back = json.loads(text)
    assert back["b"] == 0.1 + 0.2
    assert back["a"]["y"] == 1e-17
    assert back["trials"] == 3 and back["distance_m"] == [0.5, 0.25]


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_missing_keys_do_not_crash(name, tmp_path):
    for report in ({}, {k: v for i, (k, v) in enumerate(_synthetic(name).items()) if i % 2}):
        paths = write_outputs(name, report, tmp_path)
        _assert_png(paths[1])
        lines = summary_lines(name, report)
        assert 1 <= len(lines) <= 6 and all(isinstance(s, str) for s in lines)


def test_fig_2_7_with_unequal_lengths_and_one_joint(tmp_path):
    report = {"joints": ["arm_1"], "true_rad": {"arm_1": [0.1, 0.2, 0.3]},
              "predicted_rad": {"arm_1": [0.1, 0.25]}}
    _assert_png(write_outputs("fig-2.7", report, tmp_path)[1])


def test_unknown_name_raises(tmp_path):
    with pytest.raises(ValueError, match="unknown experiment"):
        write_outputs("fig-9.9", {}, tmp_path)
    with pytest.raises(ValueError, match="unknown experiment"):
        summary_lines("fig-9.9", {})
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_summary_lines_mention_thesis(name):
    lines = summary_lines(name, _synthetic(name))
    assert 1 <= len(lines) <= 6
    text = "\n".join(lines)
    expected = {
        "table-2.1": ["thesis", "0.036", "3.6", "0.0123"],
        "fig-2.7": ["thesis", "90%", "92.5%", "87.5%"],
        "fig-2.8": ["thesis", "0.5 rad", "0.03 rad", "arm_1 0.7", "0.0125"],
        "learning-curve": ["thesis 2000", "our aim 500", "arm_1: 500 samples", "arm_2: 2000 samples"],
        "reach": ["8 cm", "30 trials", "90.0%", "70.0%"],
    }[name]
    for piece in expected:
        assert piece in text, (piece, text)


def test_thesis_reference_numbers():
    assert THESIS["table-2.1"]["mse_deg2"] == {"arm_1": 3.6e-2, "arm_2": 3.6e-2, "arm_3": 3.6, "arm_4": 3.6}
    assert THESIS["fig-2.7"]["fraction_within_0_05_rad"] == pytest.approx(0.9)
    assert THESIS["fig-2.8"]["max_joint_travel_rad"] == 0.5
    assert THESIS["fig-2.8"]["final_image_error_rad"] == 0.03
    assert THESIS["learning-curve"]["samples"] == 2000 and THESIS["learning-curve"]["our_aim_samples"] == 500
    assert THESIS["reach"]["aim_distance_m"] == 0.08
