"""Exact recovery after ``kill -9`` (issue 8, item 2): one fig-2.7 run undisturbed, one where each stage-1 actor
is killed in turn mid-run; the JSON reports must be equal in every field but the run id and the recording.

Real processes over the embedded Zenoh router, SAPIEN rendering: slow (about 2 minutes on 2 cores)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = [pytest.mark.integration, pytest.mark.sim]

KILL_ORDER = ("learner", "babbler", "eyes", "body", "reacher", "evaluator")
SAMPLES, SEED = 600, 3


def _children(pid: int) -> dict[str, int]:
    """Actor name -> pid of the experiment's live actor processes (``supervisor.cli actor NAME``)."""
    out: dict[str, int] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text().rsplit(")", 1)[1].split()
            cmd = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if int(stat[1]) != pid or b"actor" not in cmd:
            continue
        i = cmd.index(b"actor")
        if i + 1 < len(cmd) and stat[0] not in ("Z", "X"):
            out[cmd[i + 1].decode()] = int(d.name)
    return out


def run_fig_2_7(out: Path, port: int, kill: tuple[str, ...] = (), every_s: float = 5.0) -> tuple[dict, list[str]]:
    cmd = [sys.executable, "-m", "supervisor.cli", "experiment", "fig-2.7", "--samples", str(SAMPLES),
           "--seed", str(SEED), "--out", str(out), "--port", str(port)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    killed: list[str] = []
    try:
        start = time.monotonic()
        pending = list(kill)
        while pending and proc.poll() is None:
            time.sleep(0.2)
            if time.monotonic() - start < every_s * (len(killed) + 1):
                continue
            pids = _children(proc.pid)
            if pending[0] in pids and len(pids) >= 6:  # every actor up (a restarted one included)
                os.kill(pids[pending[0]], signal.SIGKILL)
                killed.append(pending.pop(0))
        output, _ = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, output[-3000:]
    return json.loads((out / "fig-2.7.json").read_text()), killed


def test_kill_9_of_every_stage1_actor_changes_nothing(tmp_path):
    calm, _ = run_fig_2_7(tmp_path / "calm", 7611)
    hurt, killed = run_fig_2_7(tmp_path / "hurt", 7612, KILL_ORDER)
    assert killed == list(KILL_ORDER), f"the run ended before every kill: killed {killed}"
    strip = {"run_id", "recording"}
    a = {k: v for k, v in calm.items() if k not in strip}
    b = {k: v for k, v in hurt.items() if k not in strip}
    assert a.keys() == b.keys()
    different = [k for k in a if a[k] != b[k]]
    assert not different, f"fields that differ after kill -9 of {killed}: {different}"
    assert calm["held_out"] > 0 and calm["samples"] == SAMPLES
