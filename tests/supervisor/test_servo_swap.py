"""``baltazar swap servo --impl correlation`` mid-servo, over the real router with real processes: no tick is lost
or repeated, and the successor goes on from the Jacobians its predecessor learned."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

import schemas.all  # noqa: F401
from runtime.zenoh_config import client_config
from schemas.servo import EPISODE_KEY, STATUS_KEY, Outcome, ServoEpisode, ServoPhase, ServoStatus
from schemas.wire import decode
from tests.supervisor.conftest import REPO, Run, cli

pytestmark = [pytest.mark.integration, pytest.mark.sim]


def servo_config(path: Path, port: int, out_dir: Path) -> Path:
    text = (REPO / "supervisor" / "configs" / "servo.toml").read_text()
    text = text.replace("port = 7447", f"port = {port}").replace('out_dir = "recordings"',
                                                                 f'out_dir = "{out_dir}"\nrecord = false')
    text = text.replace('config = { tasks = ["centering", "orientation"], law = "sequencing" }',
                        'config = { tasks = ["centering", "orientation"], law = "sequencing", '
                        'explore_motions = 60, settle_ticks = 25, reach_iterations = 3000, '
                        'gain = { centering = 0.4, zoom = 0.4, orientation = 0.4, perspective = 0.4 } }')
    # Slow gains: the servo takes several hundred iterations, so that the swap (a process start, seconds on a
    # loaded machine) lands mid-servo.
    assert "explore_motions = 60" in text and f"port = {port}" in text
    path.write_text(text)
    return path


def test_swap_mid_servo_keeps_every_tick_and_the_learned_matrices(tmp_path: Path, port: int) -> None:
    run = Run(servo_config(tmp_path / "servo.toml", port, tmp_path / "rec"), port)
    statuses: list[ServoStatus] = []
    episodes: list[ServoEpisode] = []
    lock = threading.Lock()

    def on(sample: zenoh.Sample) -> None:
        msg = decode(str(sample.key_expr), sample.payload.to_bytes())
        with lock:
            (statuses if isinstance(msg, ServoStatus) else episodes).append(msg)

    run.wait_for_status(lambda s: any(a["name"] == "servo" for a in s["run"]["actors"]), timeout_s=60)
    session = zenoh.open(client_config([run.endpoint]))
    try:
        session.declare_subscriber(STATUS_KEY, on)
        session.declare_subscriber(EPISODE_KEY, on)
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            with lock:
                ready = any(s.phase == ServoPhase.SERVO and s.iteration >= 15 for s in statuses)
            if ready:
                break
            assert run.proc.poll() is None, run.stop()
            time.sleep(0.1)
        else:
            raise AssertionError(f"the servo never reached iteration 15: {statuses[-1:] or 'no status'}")
        r = cli("swap", "servo", "--impl", "correlation", "--connect", run.endpoint)
        assert r.returncode == 0, r.stdout + r.stderr
        while time.monotonic() < deadline and not episodes:
            time.sleep(0.2)
    finally:
        session.close()
        out = run.stop()
    assert episodes, out[-2000:]
    ep = episodes[0]
    # A replayed tick (the clock re-sends a tick it got no answer to; the host re-publishes its cached outputs)
    # comes with the same sequence number: receivers drop it, as every host does. It must be the same message.
    seen: dict[int, ServoStatus] = {}
    unique = []
    for s in statuses:
        if s.header.seq in seen:
            assert seen[s.header.seq].tick == s.tick and seen[s.header.seq].errors == s.errors
            continue
        seen[s.header.seq] = s
        unique.append(s)
    statuses = unique
    ticks = [s.tick for s in statuses]
    assert ticks == list(range(ticks[0], ticks[0] + len(ticks))), "a tick lost or repeated"
    impls = [s.impl for s in statuses]
    changes = [impls[i] for i in range(len(impls)) if i == 0 or impls[i] != impls[i - 1]]
    assert changes == ["broyden", "correlation"]
    first = impls.index("correlation")
    before, after = statuses[first - 1].jacobian.to_numpy(), statuses[first].jacobian.to_numpy()
    assert np.linalg.norm(before) > 0
    assert np.linalg.norm(after - before) <= 0.2 * np.linalg.norm(before), "the successor did not adopt J"
    assert ep.impl == "correlation" and len(ep.swaps) == 1 and ep.swaps[0] >= 15
    assert ep.outcome == Outcome.CONVERGED
