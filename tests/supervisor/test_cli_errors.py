"""CLI errors, in process: each returns 2 and prints exactly one line, ``baltazar: error: ...``, on stderr.

None of these reaches a router or starts a process: every error is found before that.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from pathlib import Path

import pytest

from supervisor.cli import main


@pytest.fixture(autouse=True)
def _isolated(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """Run in an empty folder (so ``demo`` means the shipped config) and undo the ``actor`` command's
    ``logging.basicConfig``."""
    monkeypatch.chdir(tmp_path)
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    yield
    root.handlers[:] = handlers
    root.setLevel(level)


def one_error_line(capsys: pytest.CaptureFixture[str], argv: list[str], *words: str, quiet: bool = False) -> str:
    """Exit 2 and one ``baltazar: error:`` line naming ``words``; ``quiet``: no traceback and nothing on stdout."""
    code = main(argv)
    captured = capsys.readouterr()
    assert code == 2, (code, captured)
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("baltazar: error: "), lines[0]
    if quiet:
        assert "Traceback" not in captured.err and captured.out == ""
    for word in words:
        assert word in lines[0], f"{word!r} not in {lines[0]!r}"
    return lines[0]


def test_unknown_command(capsys: pytest.CaptureFixture[str]) -> None:
    one_error_line(capsys, ["frobnicate"], "frobnicate", "--help")


def test_unknown_bench(capsys: pytest.CaptureFixture[str]) -> None:
    one_error_line(capsys, ["bench", "warp"], "warp")


def test_unknown_option(capsys: pytest.CaptureFixture[str]) -> None:
    one_error_line(capsys, ["run", "--speed", "3"], "--speed")


@pytest.mark.parametrize("argv,word", [
    (["run", "--duration", "abc"], "--duration"),
    (["run", "--port", "abc"], "--port"),
    (["status", "--json=maybe"], "--json"),
])
def test_bad_option_value(capsys: pytest.CaptureFixture[str], argv: list[str], word: str) -> None:
    one_error_line(capsys, argv, word)


def test_missing_option(capsys: pytest.CaptureFixture[str]) -> None:
    one_error_line(capsys, ["swap", "worker"], "--impl")


def test_missing_argument(capsys: pytest.CaptureFixture[str]) -> None:
    one_error_line(capsys, ["actor"], "Missing argument", "name")


def test_missing_config_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    one_error_line(capsys, ["run", "--config", str(tmp_path / "nope.toml")], "nope.toml", "does not exist")


def test_bad_config_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    (tmp_path / "bad.toml").write_text("[run]\nport = \"x\"\n")
    one_error_line(capsys, ["run", "--config", str(tmp_path / "bad.toml")], "run.port")


def test_port_out_of_range(capsys: pytest.CaptureFixture[str]) -> None:
    one_error_line(capsys, ["run", "--port", "0"], "--port", "0")


def test_missing_zenoh_config_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    one_error_line(capsys, ["run", "--zenoh-config", str(tmp_path / "z.json5")], "z.json5", "does not exist")


def test_unknown_actor(capsys: pytest.CaptureFixture[str]) -> None:
    one_error_line(capsys, ["actor", "ghost"], "unknown actor 'ghost'", "worker")


def test_unknown_impl(capsys: pytest.CaptureFixture[str]) -> None:
    one_error_line(capsys, ["actor", "worker", "--impl", "cube"], "'cube'", "double")


def test_actor_config_not_json(capsys: pytest.CaptureFixture[str]) -> None:
    one_error_line(capsys, ["actor", "counter", "--config-json", "{bad"], "--config-json", "not JSON")


def test_actor_config_bad_field(capsys: pytest.CaptureFixture[str]) -> None:
    one_error_line(capsys, ["actor", "counter", "--config-json", '{"period_s": -1}'], "counter", "period_s")


def test_view_without_recordings(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    pytest.importorskip("supervisor.view")
    (tmp_path / "empty").mkdir()
    one_error_line(capsys, ["view", "--out-dir", str(tmp_path / "empty")], "no recordings")


def test_view_without_recordings_folder(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    pytest.importorskip("supervisor.view")
    one_error_line(capsys, ["view", "--out-dir", str(tmp_path / "missing")], "no recordings")


def test_view_missing_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    pytest.importorskip("supervisor.view")
    one_error_line(capsys, ["view", str(tmp_path / "gone.rrd")], "gone.rrd")


@pytest.mark.parametrize("command", [[], ["run"], ["status"], ["swap"], ["view"], ["actor"], ["bench"],
                                     ["bench", "transport"], ["bench", "body"], ["bench", "learner"],
                                     ["bench", "servo"], ["experiment"]], ids=lambda c: " ".join(c) or "baltazar")
def test_help(capsys: pytest.CaptureFixture[str], command: list[str]) -> None:
    code = main([*command, "--help"])
    captured = capsys.readouterr()
    assert code == 0, captured
    assert captured.out.startswith(f"Usage: baltazar {' '.join(command)}".rstrip()), captured.out
    assert captured.err == ""


def test_top_level_help_lists_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for command in ("run", "status", "swap", "view", "actor", "bench", "experiment"):
        assert command in out


def test_unknown_experiment(capsys: pytest.CaptureFixture[str]) -> None:
    one_error_line(capsys, ["experiment", "fig-9.9"], "fig-9.9", "table-2.1", "fig-2.7", "reach")


def test_experiment_needs_a_sample_budget(capsys: pytest.CaptureFixture[str]) -> None:
    one_error_line(capsys, ["experiment", "fig-2.7", "--samples", "5"], "--samples")
