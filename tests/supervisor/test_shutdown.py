"""A stop always ends the supervisor: the signal handler only sets flags, and a watchdog that outlives the
shutdown budget says where every thread was, kills the actors and exits (tests/supervisor/conftest.py's hang in
CI, where a stuck shutdown printed nothing)."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

from supervisor.config import load_config
from supervisor.supervisor import Options, Supervisor

REPO = Path(__file__).resolve().parents[2]


def test_the_signal_handler_only_sets_flags_and_the_main_loop_says_it() -> None:
    said: list[tuple[str, str]] = []
    sup = Supervisor(load_config(Path("stage1")), Options(duration_s=60.0), lambda lv, text: said.append((lv, text)))
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        sup.install_signal_handlers()
        signal.getsignal(signal.SIGTERM)(signal.SIGTERM, None)
        assert said == []  # nothing printed inside the handler
        assert sup.stop_requested.is_set() and sup.stopping.is_set() and sup.stop_signal == "SIGTERM"
        sup.stopped.set()  # the watchdog thread ends: the shutdown "finished"
        assert sup.run() == 0
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    assert said == [("info", "SIGTERM: shutting down")]


def test_a_shutdown_that_outlives_its_budget_ends_the_process_saying_where_it_hung() -> None:
    script = textwrap.dedent("""
        import threading, time
        from pathlib import Path
        from supervisor.config import load_config
        from supervisor.supervisor import Options, Supervisor

        sup = Supervisor(load_config(Path("stage1")), Options(), lambda level, text: None)
        sup.shutdown_budget_s = lambda: 0.5
        sup.install_signal_handlers()
        sup.stopping.set()  # as shutdown() does first; its end (stopped) never comes
        def stuck_in_shutdown():
            time.sleep(60)
        stuck_in_shutdown()
    """)
    r = subprocess.run([sys.executable, "-c", script], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 3, r.stderr[-2000:]
    assert "shutdown did not finish within 0.5 s; killing the actors" in r.stderr
    assert "stuck_in_shutdown" in r.stderr  # the main thread's stack, from faulthandler
