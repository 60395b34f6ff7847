"""The recording's blueprint: built, sent into a real .rrd, and read back from the file's blueprint store."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import rerun as rr
from rerun.chunk import RrdReader

import schemas.all  # noqa: F401
from actors.blueprint import StageLayout, metric_path, recording_blueprint
from actors.recorder import Recorder, RecorderConfig
from supervisor import view

RERUN = Path(sys.executable).parent / "rerun"

STAGES = (
    StageLayout(name="stage-1", metrics=("metrics/learner/smm_within_0_05", "metrics/reacher/reach_in_view")),
    StageLayout(name="stage-2"),
)


def _flatten(value) -> list:
    if isinstance(value, list):
        return [x for v in value for x in _flatten(v)]
    return [value]


def blueprint_fields(path: Path) -> dict[str, list]:
    """Every component of the file's one blueprint store: ``ViewBlueprint:space_origin`` -> its values."""
    reader = RrdReader(path)
    [store] = reader.blueprints()
    assert store.application_id == "baltazar"
    fields: dict[str, list] = {}
    for chunk in reader.stream(store=store).to_chunks():
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if ":" in name:
                fields.setdefault(name, []).extend(_flatten(batch.column(name).to_pylist()))
    return fields


def send(tmp_path: Path, blueprint) -> Path:
    path = tmp_path / "bp.rrd"
    stream = rr.RecordingStream("baltazar", recording_id="bp-test")
    stream.set_sinks(rr.FileSink(str(path)))
    stream.send_blueprint(blueprint)
    stream.flush(timeout_sec=10.0)
    stream.disconnect()
    return path


def test_metric_paths_are_the_recorder_entity_paths():
    assert metric_path("metrics/learner/smm_within_0_05") == "/metrics/learner/smm_within_0_05"
    assert metric_path("metrics/odd name/x") == r"/metrics/odd\ name/x"


def test_the_blueprint_in_a_file_has_a_tab_per_stage_with_the_scene_eyes_gate_and_curves(tmp_path):
    path = send(tmp_path, recording_blueprint(STAGES))
    result = subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    fields = blueprint_fields(path)
    assert {"stage-1", "stage-2"} <= set(fields["ContainerBlueprint:display_name"])
    origins = fields["ViewBlueprint:space_origin"]
    for origin in ("/world", "/body/eyes/left", "/body/eyes/right", "/metrics/learner", "/metrics"):
        assert origins.count(origin) >= 2, origin  # in both tabs
    queries = fields["ViewContents:query"]
    assert "+ /metrics/learner/smm_within_0_05" in queries and "+ /metrics/reacher/reach_in_view" in queries
    names = fields["ViewBlueprint:display_name"]
    assert "stage-1: gate" in names and "stage-2: metrics" in names  # stage 2 has no gate: every metric
    assert fields["TimePanelBlueprint:timeline"] == ["sim_time"]
    assert len(fields["ContainerBlueprint:active_tab"]) == 1


def test_without_stages_there_is_one_run_tab(tmp_path):
    fields = blueprint_fields(send(tmp_path, recording_blueprint()))
    assert "run" in fields["ContainerBlueprint:display_name"]
    assert "stage-1" not in fields["ContainerBlueprint:display_name"]
    assert "/world" in fields["ViewBlueprint:space_origin"]


def test_the_recorder_ships_the_blueprint_of_the_run_stages(tmp_path):
    config = RecorderConfig(run_id="bp", out_dir=str(tmp_path),
                            stages=[{"name": "warm-up", "metrics": ["metrics/worker/handled"]}, {"name": "done"}])
    recorder = Recorder(config)
    recorder.on_start()
    recorder.on_stop()
    result = subprocess.run([str(RERUN), "rrd", "verify", str(recorder.path)], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    fields = blueprint_fields(recorder.path)
    assert {"warm-up", "done"} <= set(fields["ContainerBlueprint:display_name"])
    assert "+ /metrics/worker/handled" in fields["ViewContents:query"]
    [store] = RrdReader(recorder.path).recordings()  # the data's store is still the run's
    assert store.recording_id == "bp"


def test_stage_layouts_are_strict():
    with pytest.raises(ValueError):
        RecorderConfig(run_id="x", stages=[{"name": "s", "gate": ["metrics/a/b"]}])


def bare_recording(path: Path, application_id: str = "baltazar") -> Path:
    stream = rr.RecordingStream(application_id, recording_id="old")
    stream.set_sinks(rr.FileSink(str(path)))
    stream.set_time("sim_time", duration=1.0)
    stream.log("/metrics/worker/handled", rr.Scalars(1.0))
    stream.flush(timeout_sec=10.0)
    stream.disconnect()
    return path


def test_view_adds_the_default_blueprint_only_to_recordings_without_one(tmp_path, monkeypatch):
    old = bare_recording(tmp_path / "old.rrd")
    other = bare_recording(tmp_path / "other.rrd", application_id="someone-else")
    recorder = Recorder(RecorderConfig(run_id="new", out_dir=str(tmp_path)))
    recorder.on_start()
    recorder.on_stop()
    assert view.needs_blueprint([old]) and not view.needs_blueprint([recorder.path])
    assert not view.needs_blueprint([other]) and not view.needs_blueprint([tmp_path])  # unreadable: no
    rbl = view.write_default_blueprint(tmp_path / "b.rbl")
    [store] = RrdReader(rbl).blueprints()
    assert store.application_id == "baltazar"
    calls = []
    monkeypatch.setattr(view.subprocess, "call", lambda cmd: calls.append(cmd) or 0)
    assert view.open_viewer(old, tmp_path) == 0 and view.open_viewer(recorder.path, tmp_path) == 0
    assert calls[0][1] == str(old) and calls[0][2].endswith("baltazar.rbl") and len(calls[0]) == 3
    assert calls[1][1:] == [str(recorder.path)]


def test_a_stage_with_the_recogniser_shows_its_feature_space_and_posterior(tmp_path):
    stages = (*STAGES, StageLayout(name="stage-2-recognition", actors=("body", "teacher", "recogniser")))
    fields = blueprint_fields(send(tmp_path, recording_blueprint(stages)))
    origins = fields["ViewBlueprint:space_origin"]
    assert origins.count("/recogniser/likelihood") == 1  # only in the stage the recogniser is in
    assert "/recogniser/posterior/posterior" in origins and "/recogniser/posterior/crop" in origins
    assert "grasp likelihood (feature space)" in fields["ViewBlueprint:display_name"]
