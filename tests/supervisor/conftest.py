"""Helpers for integration tests over a real router and real actor processes."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_config(path: Path, port: int, out_dir: Path, *, worker: str = "double", worker_config: str = "{}",
                 threshold: int = 30, record: bool = False, duration: float = 0, period: float = 0.02,
                 grpc_port: int = 9876) -> Path:
    path.write_text(f"""
[run]
duration_s = {duration}
port = {port}
out_dir = "{out_dir}"
record = {str(record).lower()}
grpc_port = {grpc_port}
[restart]
max_failures = 3
window_s = 30
backoff_initial_s = 0.2
backoff_max_s = 1
[actors.counter]
config = {{ period_s = {period} }}
[actors.worker]
impl = "{worker}"
config = {worker_config}
[[stages]]
name = "first"
actors = ["counter", "worker"]
advance = [{{ metric = "metrics/worker/handled", op = ">=", threshold = {threshold} }}]
[[stages]]
name = "second"
actors = ["counter", "worker"]
""")
    return path


def cli(*args: str, timeout: float = 60, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "supervisor.cli", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=timeout, **kw)


class Run:
    """A `baltazar run` in the background."""

    def __init__(self, config: Path, port: int, *extra: str) -> None:
        self.port = port
        self.config = config
        self.endpoint = f"tcp/127.0.0.1:{port}"
        self.proc = subprocess.Popen([sys.executable, "-m", "supervisor.cli", "run", "--config", str(config), *extra],
                                     cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.output = ""

    def wait_for_status(self, predicate, timeout_s: float = 30.0) -> dict:
        import json

        deadline = time.monotonic() + timeout_s
        last = None
        while time.monotonic() < deadline:
            r = cli("status", "--connect", self.endpoint, "--json", timeout=20)
            if r.returncode == 0:
                last = json.loads(r.stdout)
                if predicate(last):
                    return last
            time.sleep(0.3)
        raise AssertionError(f"status never satisfied the condition; last: {last}")

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = 40.0) -> str:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            out, _ = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            # Say where it hung: the supervisor's last lines and each actor log's, not a truncated repr.
            self.proc.kill()
            out, _ = self.proc.communicate(timeout=10)
            self.output += out or ""
            raise AssertionError(f"the supervisor did not stop within {timeout_s:g} s of {signal.Signals(sig).name}"
                                 f"\n--- its output:\n{self.output[-3000:]}\n{self.log_tails()}") from None
        self.output += out
        if "shutdown did not finish within" in out:
            # the supervisor's watchdog ended a stuck shutdown (supervisor.Supervisor._watch_shutdown): not this
            # test's subject, but said with the stacks it dumped, so that the hang can be found
            dump = out[out.index("shutdown did not finish"):][-4000:]
            warnings.warn(f"the supervisor's shutdown watchdog fired:\n{dump}", stacklevel=2)
        return self.output

    def log_tails(self, lines: int = 8) -> str:
        """The last lines of every actor log of this run's out_dir (``<out_dir>/<run-id>/logs/*.log``)."""
        import tomllib

        try:
            out_dir = Path(tomllib.loads(self.config.read_text())["run"]["out_dir"])
        except (OSError, KeyError, tomllib.TOMLDecodeError):
            return ""
        if not out_dir.is_absolute():
            out_dir = REPO / out_dir
        parts = []
        for log in sorted(out_dir.glob("*/logs/*.log")):
            tail = log.read_text(errors="replace").splitlines()[-lines:]
            parts.append(f"--- {log.name}:\n" + "\n".join(tail))
        return "\n".join(parts)


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie is dead for our purpose (reaped by init later).
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


@pytest.fixture
def port() -> int:
    return free_port()
