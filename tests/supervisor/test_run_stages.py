"""``baltazar run --stop-at-stage NAME`` and ``--start-at-stage NAME``: a name that is not one of the config's
stages is one line, exit status 2, listing them; a good one reaches the config and the options the supervisor is
built with, and the supervisor enters that stage first (resuming: with the old run's checkpoints).

Only the last test starts a router and processes; the others reach neither.
"""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest

from supervisor import supervisor as supervisor_module
from supervisor.cli import UserError, main, run_config
from supervisor.config import CONFIG_DIR, ConfigError, load_config, stage_index, with_run
from supervisor.supervisor import Options, Supervisor, SupervisorError
from tests.supervisor.conftest import Run, write_config
from tests.supervisor.test_cli_errors import _isolated  # noqa: F401 - the autouse fixture: an empty folder
from tests.supervisor.test_cli_errors import one_error_line as cli_one_error_line

STAGE1 = ["stage-1", "stage-2", "stage-2-recognition", "stage-3", "stage-3-imitation"]


def one_error_line(capsys: pytest.CaptureFixture[str], argv: list[str], *words: str) -> str:
    """The CLI tests' check (one ``baltazar: error:`` line, exit 2, naming ``words``), with no traceback or output."""
    return cli_one_error_line(capsys, argv, *words, quiet=True)


# ---------------------------------------------------------------- the command line


@pytest.mark.parametrize("option", ["--stop-at-stage", "--start-at-stage"])
def test_an_unknown_stage_is_one_line_naming_the_valid_ones(capsys: pytest.CaptureFixture[str], option: str) -> None:
    line = one_error_line(capsys, ["run", option, "stage-9"], option, "'stage-9'", *STAGE1)
    assert line.endswith("its stages: " + ", ".join(STAGE1)), line


@pytest.mark.parametrize("option", ["--stop-at-stage", "--start-at-stage"])
def test_an_unknown_stage_of_a_given_config_names_its_stages(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                                             option: str) -> None:
    config = write_config(tmp_path / "c.toml", 7447, tmp_path / "rec")
    one_error_line(capsys, ["run", "--config", str(config), option, "third"], option, "'third'", "first, second")


def test_an_unknown_stage_with_resume_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    one_error_line(capsys, ["run", "--resume", "some-run", "--start-at-stage", "stage-9"], "--start-at-stage",
                   *STAGE1)


def test_starting_after_the_stop_stage_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    one_error_line(capsys, ["run", "--start-at-stage", "stage-3", "--stop-at-stage", "stage-2"],
                   "--start-at-stage", "'stage-3'", "'stage-2'", "--stop-at-stage")


def test_a_stage_option_without_a_name_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    one_error_line(capsys, ["run", "--stop-at-stage"], "--stop-at-stage")


def test_run_help_explains_the_stage_options(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "--stop-at-stage <stage>" in out and "--start-at-stage <stage>" in out
    assert "run.stop_at_stage" in out and "instead of the one the run ended in" in out


class FakeSupervisor:
    """Keeps what ``baltazar run`` built it with and fails to start, so that nothing is reached."""

    built: list[tuple] = []

    def __init__(self, config, options, on_event) -> None:  # noqa: ARG002
        FakeSupervisor.built.append((config, options))

    def install_signal_handlers(self) -> None:
        pass

    def start(self) -> None:
        raise SupervisorError("fake supervisor: not started")

    def shutdown(self) -> None:
        pass


@pytest.fixture
def built(monkeypatch: pytest.MonkeyPatch) -> list[tuple]:
    FakeSupervisor.built = []
    monkeypatch.setattr(supervisor_module, "Supervisor", FakeSupervisor)
    return FakeSupervisor.built


def test_good_names_reach_the_supervisor(capsys: pytest.CaptureFixture[str], built: list[tuple]) -> None:
    one_error_line(capsys, ["run", "--stop-at-stage", "stage-2", "--start-at-stage", "stage-2", "--resume", "r1",
                            "--port", "7600"], "fake supervisor")
    [(config, options)] = built
    assert config.run.stop_at_stage == "stage-2" and config.run.port == 7600
    assert options.start_at_stage == "stage-2" and options.resume == "r1"
    assert [s.name for s in config.stages] == STAGE1 and config.actors == load_config(Path("stage1")).actors


def test_without_the_options_the_config_decides(capsys: pytest.CaptureFixture[str], built: list[tuple]) -> None:
    one_error_line(capsys, ["run"], "fake supervisor")
    [(config, options)] = built
    assert config.run.stop_at_stage is None and options.start_at_stage is None  # it ends on run.stop_on
    assert [c.metric for c in config.run.stop_on] == ["metrics/gesture_teacher/done"]


# ---------------------------------------------------------------- the overrides


def test_run_config_overrides_stop_at_stage_and_keeps_the_rest() -> None:
    cfg = load_config(CONFIG_DIR / "stage1.toml")
    stopped = run_config(cfg, stop_at_stage="stage-2")
    assert stopped.run.stop_at_stage == "stage-2"
    assert stopped.model_dump() == {**cfg.model_dump(), "run": {**cfg.run.model_dump(), "stop_at_stage": "stage-2"}}
    assert run_config(cfg) == cfg
    assert run_config(cfg, start_at_stage="stage-3") == cfg
    assert run_config(cfg, stop_at_stage="stage-3", start_at_stage="stage-3").run.stop_at_stage == "stage-3"
    assert run_config(cfg, port=7601).run.port == 7601


def test_run_config_refuses_unknown_stages_and_a_start_past_the_stop() -> None:
    cfg = load_config(CONFIG_DIR / "stage1.toml")
    with pytest.raises(ConfigError, match="--stop-at-stage 'x' is not a stage of this config; its stages: "
                                          "stage-1, stage-2, stage-2-recognition, stage-3, "
                                          "stage-3-imitation"):
        run_config(cfg, stop_at_stage="x")
    with pytest.raises(ConfigError, match="--start-at-stage 'y'"):
        run_config(cfg, start_at_stage="y")
    with pytest.raises(UserError, match="comes after the stage the run stops at"):
        run_config(cfg, stop_at_stage="stage-2", start_at_stage="stage-2-recognition")
    assert run_config(cfg, stop_at_stage="stage-3", start_at_stage="stage-2-recognition").run.stop_at_stage == \
        "stage-3"


def test_stage_index_and_with_run() -> None:
    cfg = load_config(CONFIG_DIR / "stage1.toml")
    assert [stage_index(cfg, n) for n in STAGE1] == [0, 1, 2, 3, 4]
    with pytest.raises(ConfigError, match="^stage 'z' is not a stage of this config"):
        stage_index(cfg, "z")
    assert with_run(cfg, stop_at_stage="stage-3").run.stop_at_stage == "stage-3"
    with pytest.raises(ConfigError, match="stop_at_stage 'z' is not a stage"):
        with_run(cfg, stop_at_stage="z")  # the model checks it too
    with pytest.raises(ConfigError, match="run.port"):
        with_run(cfg, port=0)
    assert cfg.run.stop_at_stage is None  # frozen: the original is untouched


# ---------------------------------------------------------------- the supervisor's first stage (no router)


def supervisor(tmp_path: Path, **options) -> Supervisor:
    cfg = load_config(write_config(tmp_path / "c.toml", 7447, tmp_path / "rec"))
    return Supervisor(cfg, Options(run_id="new", **options), lambda level, text: None)


def old_run(tmp_path: Path, stage: str) -> None:
    old = tmp_path / "rec" / "old"
    (old / "checkpoints").mkdir(parents=True)
    (old / "run.json").write_text(json.dumps({"run_id": "old", "stage": stage}))
    (old / "checkpoints" / "worker.ckpt").write_bytes(b"learned")
    (old / "checkpoints" / "recorder.ckpt").write_bytes(b"not copied")


def test_a_fresh_run_starts_in_the_first_stage_or_the_one_named(tmp_path: Path) -> None:
    sup = supervisor(tmp_path)
    assert sup._pick_stage() == "run started" and sup.stage_name == "first"
    sup = supervisor(tmp_path, start_at_stage="second")
    assert sup._pick_stage() == "run started in stage second, not first" and sup.stage_name == "second"
    sup = supervisor(tmp_path, start_at_stage="first")
    assert sup._pick_stage() == "run started" and sup.stage_name == "first"


def test_the_stage_announcement_carries_its_gate_for_the_lockstep_clock_but_the_last_stages_has_none(
        tmp_path: Path) -> None:
    from schemas.supervisor import CURRENT_KEY, StageInfo

    sup = supervisor(tmp_path)
    sup._pick_stage()
    sent: list[tuple[str, object]] = []
    sup.publish = lambda key, msg: sent.append((key, msg))  # type: ignore[method-assign]
    sup._announce_stage()
    sup.stage = type(sup.stage)(1)
    sup._announce_stage()
    first, second = [m for k, m in sent if k == CURRENT_KEY]
    assert isinstance(first, StageInfo) and first.stage == "first"
    assert [(c.metric, c.op) for c in first.advance] == [("metrics/worker/handled", ">=")]
    assert second.stage == "second" and second.advance == []


def test_resuming_enters_the_named_stage_with_the_old_checkpoints(tmp_path: Path) -> None:
    old_run(tmp_path, "first")
    sup = supervisor(tmp_path, resume="old")
    assert sup._pick_stage() == "resumed from run old" and sup.stage_name == "first"  # as before
    sup = supervisor(tmp_path, resume="old", start_at_stage="second")
    assert sup._pick_stage() == "resumed from run old, which ended in stage first" and sup.stage_name == "second"
    copied = tmp_path / "rec" / "new" / "checkpoints"
    assert sorted(p.name for p in copied.iterdir()) == ["worker.ckpt"]
    assert (copied / "worker.ckpt").read_bytes() == b"learned"


def test_resuming_a_run_from_a_stage_this_config_lacks_needs_a_start_stage(tmp_path: Path) -> None:
    old_run(tmp_path, "stage-1")
    with pytest.raises(SupervisorError, match="which this config does not have.*--start-at-stage"):
        supervisor(tmp_path, resume="old")._pick_stage()
    sup = supervisor(tmp_path, resume="old", start_at_stage="second")
    assert sup._pick_stage() == "resumed from run old, which ended in stage stage-1" and sup.stage_name == "second"


def test_an_unknown_start_stage_fails_before_copying_anything(tmp_path: Path) -> None:
    old_run(tmp_path, "first")
    with pytest.raises(SupervisorError, match="start_at_stage 'third' is not a stage of this config; its stages: "
                                              "first, second"):
        supervisor(tmp_path, resume="old", start_at_stage="third")._pick_stage()
    assert not (tmp_path / "rec" / "new").exists()


# ---------------------------------------------------------------- a real run


@pytest.mark.integration
def test_a_run_started_at_its_stop_stage_enters_it_and_ends(tmp_path: Path, port: int) -> None:
    out = tmp_path / "rec"
    config = write_config(tmp_path / "c.toml", port, out, threshold=10 ** 9)  # the first stage would never end
    run = Run(config, port, "--run-id", "late", "--start-at-stage", "second", "--stop-at-stage", "second")
    try:
        run.proc.wait(timeout=60)
    finally:
        output = run.stop(signal.SIGINT)
    assert run.proc.returncode == 0, output
    assert "stage second: run started in stage second, not first" in output
    assert "ended in stage second" in output
    assert json.loads((out / "late" / "run.json").read_text())["stage"] == "second"
