"""Actor child processes: spawning, restart bookkeeping with backoff, and orderly termination."""

from __future__ import annotations

import ctypes
import json
import signal
import subprocess
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

from supervisor.config import RestartPolicy

_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    # If the supervisor is killed outright, the kernel sends the child SIGTERM: no orphans.
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


@dataclass
class LaunchSpec:
    name: str
    impl: str
    connect: str
    run_dir: Path
    config: dict
    zenoh_file: Path | None = None

    def command(self, instance: str, standby: bool) -> list[str]:
        cmd = [
            sys.executable, "-m", "supervisor.cli", "actor", self.name, "--impl", self.impl,
            "--connect", self.connect, "--instance", instance,
            "--checkpoint-dir", str(self.run_dir / "checkpoints"),
            "--config-json", json.dumps(self.config),
        ]
        if self.zenoh_file:
            cmd += ["--zenoh-config", str(self.zenoh_file)]
        return cmd + (["--standby"] if standby else [])


def spawn(spec: LaunchSpec, instance: str, standby: bool = False) -> subprocess.Popen:
    logs = spec.run_dir / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    log = open(logs / f"{spec.name}.{instance}.log", "ab")  # noqa: SIM115 - handed to the child
    try:
        return subprocess.Popen(
            spec.command(instance, standby), stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            # Own session: a Ctrl-C in the terminal reaches only the supervisor, which stops
            # the children in order instead of all at once.
            start_new_session=True, preexec_fn=_die_with_parent,
        )
    finally:
        log.close()


def terminate(proc: subprocess.Popen, timeout_s: float = 5.0) -> int | None:
    """SIGTERM, wait, then SIGKILL. Returns the exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(2.0)
    return proc.returncode


@dataclass
class RestartTracker:
    """Crash times within the policy window: backoff doubles per recent crash; too many = give up."""

    policy: RestartPolicy
    crashes: deque = field(default_factory=deque)

    def record_crash(self, now: float) -> float | None:
        """Register a crash; return the delay before restarting, or None to give up."""
        self.crashes.append(now)
        while self.crashes and now - self.crashes[0] > self.policy.window_s:
            self.crashes.popleft()
        if len(self.crashes) >= self.policy.max_failures:
            return None
        return min(self.policy.backoff_max_s, self.policy.backoff_initial_s * 2 ** (len(self.crashes) - 1))


@dataclass
class ManagedActor:
    spec: LaunchSpec
    tracker: RestartTracker
    proc: subprocess.Popen | None = None
    instance: str = ""
    generation: int = 0
    restarts: int = 0
    state: str = "stopped"  # running | backoff | gave_up | stopped | swapping
    restart_at: float = 0.0
    started_at: float = field(default_factory=time.monotonic)

    def next_instance(self) -> str:
        self.generation += 1
        return f"{self.spec.impl}-{self.generation}"
