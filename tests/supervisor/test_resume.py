"""``baltazar run --resume RUN-ID``: a new run starts in the stage the old one ended in, its actors from the old
run's checkpoints (what they learned), over a real router with real processes."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest

from runtime import checkpoint
from tests.supervisor.conftest import Run, cli, write_config

pytestmark = pytest.mark.integration


def handled(run_dir: Path) -> int:
    return int(checkpoint.load(run_dir / "checkpoints" / "worker.ckpt")["state"]["handled"])


def test_a_resumed_run_starts_in_the_last_stage_with_what_its_actors_learned(tmp_path: Path, port: int) -> None:
    out = tmp_path / "rec"
    config = write_config(tmp_path / "c.toml", port, out, threshold=20, period=0.01)
    first = Run(config, port, "--run-id", "first")
    first.wait_for_status(lambda s: s["run"]["stage"] == "second", timeout_s=60)
    first.stop(signal.SIGINT)
    assert json.loads((out / "first" / "run.json").read_text())["stage"] == "second"
    learned = handled(out / "first")
    assert learned >= 20

    second = Run(config, port, "--run-id", "second", "--resume", "first")
    try:
        status = second.wait_for_status(lambda s: s["run"]["stage"] == "second", timeout_s=60)
        assert status["run"]["stage"] == "second"  # no replay of the first stage
        second.wait_for_status(lambda s: any(a["name"] == "worker" and a["state"] == "active"
                                             and a["counters"]["messages_in"] > 10 for a in s["actors"]))
    finally:
        output = second.stop(signal.SIGINT)
    assert "resumed from run first" in output
    assert handled(out / "second") > learned  # the worker went on counting from its checkpoint
    assert json.loads((out / "second" / "run.json").read_text())["resumed_from"] == "first"


def test_resuming_a_run_that_does_not_exist_is_one_line(tmp_path: Path, port: int) -> None:
    config = write_config(tmp_path / "c.toml", port, tmp_path / "rec")
    r = cli("run", "--config", str(config), "--resume", "nope", "--duration", "5")
    assert r.returncode == 2
    lines = [x for x in r.stderr.strip().splitlines() if x]
    assert len(lines) == 1 and "cannot resume 'nope'" in lines[0], r.stderr
