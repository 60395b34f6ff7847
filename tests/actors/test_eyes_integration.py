"""The eyes foveate the hand marker on the rendered body, through the real router, in lockstep."""

from __future__ import annotations

import time

import pytest
import zenoh

import schemas.all  # noqa: F401
from runtime.zenoh_config import client_config
from schemas.wire import decode
from supervisor.config import CONFIG_DIR
from tests.supervisor.conftest import Run, free_port

pytestmark = [pytest.mark.integration, pytest.mark.sim]


def test_eyes_fixate_the_hand_marker(tmp_path):
    port = free_port()
    text = (CONFIG_DIR / "eyes.toml").read_text()
    config = tmp_path / "eyes.toml"
    config.write_text(text.replace("duration_s = 60", f'duration_s = 0\nport = {port}\nrecord = false\n'
                                   f'out_dir = "{tmp_path}"'))
    run = Run(config, port)
    run.wait_for_status(lambda s: all(a["alive"] for a in s["run"]["actors"]) and len(s["run"]["actors"]) == 2,
                        timeout_s=60)
    session = zenoh.open(client_config([run.endpoint]))
    features, gaze = [], []
    session.declare_subscriber("eyes/features", lambda s: features.append(decode(str(s.key_expr),
                                                                                    s.payload.to_bytes())))
    session.declare_subscriber("eyes/gaze", lambda s: gaze.append(decode(str(s.key_expr), s.payload.to_bytes())))
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (gaze and gaze[-1].mode == "fixating" and len(gaze) > 30):
            time.sleep(0.2)
    finally:
        session.close()
        run.stop()
    assert gaze and gaze[-1].mode == "fixating", [g.mode for g in gaze[-5:]]
    last = features[-1]
    assert not last.lost
    u, v, disparity = last.y
    # 320x240 eyes: the marker ends at the image centre with no disparity.
    assert abs(u - 160) < 4 and abs(v - 120) < 4 and abs(disparity) < 2
    # A replayed tick (the clock's answer to a stage change that finds a participant behind) publishes the
    # same messages again, headers and all; receivers drop them by (source, seq). A raw subscriber sees both.
    by_seq = {}
    for f in features:
        assert by_seq.setdefault(f.header.seq, f) == f, "a replayed copy is the same message"
    distinct = [by_seq[s] for s in sorted(by_seq)]
    ticks = [f.tick for f in distinct]
    assert ticks == sorted(ticks) and len(set(ticks)) == len(ticks), "lockstep: one feature set per tick"
    assert all(f.header.tick == f.tick and f.header.source == "eyes" for f in features)  # stamped by the host
