"""The files of ``baltazar experiment NAME``: JSON with today's keys, a PNG plot and a Rerun file."""

from __future__ import annotations

import json

import numpy as np
import pytest

from experiments.base import RunInfo, lookup, names
from experiments.outputs import report_json, split_run, write_outputs
from tests.experiments.conftest import RESULTS, assert_png, stored


@pytest.mark.parametrize("path", sorted(RESULTS.glob("*.json")), ids=lambda p: p.name)
def test_stored_results_validate_and_are_written_back_byte_for_byte(path, tmp_path):
    text = path.read_text()
    data, run = split_run(json.loads(text))
    assert run is not None
    exp = lookup(run.experiment)
    paths = write_outputs(exp, exp.validate(data), tmp_path, run)
    assert [p.name for p in paths] == [f"{exp.name}.json", f"{exp.name}.png", f"{exp.name}.rrd"]
    assert paths[0].read_text() == report_json(json.loads(text))
    assert_png(paths[1])
    assert paths[2].stat().st_size > 1000


@pytest.mark.parametrize("name", names())
def test_every_experiment_writes_its_files(name, tmp_path):
    exp = lookup(name)
    run = RunInfo(experiment=name, seed=3, run_id="r", recording="r.rrd")
    paths = write_outputs(exp, stored(name), tmp_path / "out", run)
    back = json.loads(paths[0].read_text())
    assert back == {**stored(name).model_dump(exclude_unset=True), **run.model_dump()}
    assert exp.validate(split_run(back)[0]) == stored(name)
    assert_png(paths[1])
    lines = exp.summary(stored(name))
    assert 1 <= len(lines) <= 6 and all(isinstance(s, str) and s for s in lines)
    series = exp.series(stored(name))
    if series is not None:
        assert series.index and all(len(v) <= len(series.index) for v in series.values.values())


def test_json_is_pretty_sorted_and_keeps_floats():
    data = {"b": 0.1 + 0.2, "a": {"z": 1, "y": np.float64(1e-17)}, "trials": np.int64(3),
            "distance_m": np.array([0.5, 0.25])}
    text = report_json(data)
    assert text.index('"a"') < text.index('"b"') < text.index('"distance_m"') < text.index('"trials"')
    assert "\n  " in text
    back = json.loads(text)
    assert back["b"] == 0.1 + 0.2 and back["a"]["y"] == 1e-17
    assert back["trials"] == 3 and back["distance_m"] == [0.5, 0.25]


def test_an_optional_key_the_actor_left_out_stays_out(tmp_path):
    exp = lookup("table-2.1")
    data = stored("table-2.1").model_dump(exclude_unset=True)
    without = exp.validate({k: v for k, v in data.items() if k != "hand_map"})
    written = json.loads(write_outputs(exp, without, tmp_path)[0].read_text())
    assert "hand_map" not in written and "hand_map" in data
