"""Stage 1 end to end, as `baltazar run` runs it: body (SAPIEN), eyes, babbler, learner, reacher and evaluator
over the real router, in lockstep, with few samples (the learner's ``learned`` stopping rule, as shipped). The
learner is killed mid-babbling and resumes from its checkpoint; the run passes the stage-1 gate and ends on
entering stage 2."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest
import zenoh

import schemas.all  # noqa: F401
from runtime.zenoh_config import client_config
from schemas.wire import decode
from supervisor.config import CONFIG_DIR
from tests.supervisor.conftest import REPO, free_port

pytestmark = [pytest.mark.integration, pytest.mark.sim]

BUDGET = 240
MIN_SAMPLES = 200


def small_stage1(path: Path, port: int, out: Path) -> Path:
    """The shipped stage-1 config with few samples and few trials: the learner's stopping rule as shipped
    (``learned``) between MIN_SAMPLES and BUDGET samples, the SMM thresholds (its criterion and the gate's) lowered
    to what 240 samples give (the thesis' 0.9 needs ~2000, RESULTS.md); the reach thresholds are the thesis'."""
    text = (CONFIG_DIR / "stage1.toml").read_text()
    # stage 1 alone: the run ends on entering stage 2 (the grasping of stage 2 is fig-3.2's)
    text, n = re.subn(r"^stop_on = .*$", 'stop_at_stage = "stage-2"', text, count=1, flags=re.M)
    assert n == 1, "no run.stop_on line in stage1.toml"
    text = text.replace('port = 7447', f'port = {port}').replace('out_dir = "recordings"', f'out_dir = "{out}"')
    text, n = re.subn(r"(\[actors\.learner\]\n(?:#.*\n)*)config = \{[^}]*\}",
                      rf'\1config = {{ stop = "learned", min_samples = {MIN_SAMPLES}, max_samples = {BUDGET}, '
                      rf'smm_within = 0.6, publish_every = 60 }}', text)
    assert n == 1, "no [actors.learner] config line in stage1.toml"
    text = text.replace("trials = 100, optimise_trials = 3", "trials = 3, optimise_trials = 1")
    text = text.replace('"metrics/learner/smm_within_0_05", op = ">=", threshold = 0.9',
                        '"metrics/learner/smm_within_0_05", op = ">=", threshold = 0.6')
    text = text.replace('"metrics/evaluator/reach_trials", op = ">=", threshold = 100',
                        '"metrics/evaluator/reach_trials", op = ">=", threshold = 3')
    assert f"max_samples = {BUDGET}" in text and "trials = 3" in text and "threshold = 0.6" in text
    assert "threshold = 100" not in text and 'stop_at_stage = "stage-2"' in text
    tomllib.loads(text)
    path.write_text(text)
    return path


def test_stage1_runs_from_nothing_to_a_passed_gate_and_survives_a_learner_crash(tmp_path):
    port = free_port()
    cfg = small_stage1(tmp_path / "stage1.toml", port, tmp_path / "rec")
    proc = subprocess.Popen([sys.executable, "-m", "supervisor.cli", "run", "--config", str(cfg)], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    samples: list[float] = []
    reports: dict[str, dict] = {}
    session = None
    try:
        deadline = time.monotonic() + 30
        while session is None and time.monotonic() < deadline:
            try:
                session = zenoh.open(client_config([f"tcp/127.0.0.1:{port}"]))
            except zenoh.ZError:
                time.sleep(0.3)
        assert session is not None
        session.declare_subscriber("metrics/learner/samples",
                                   lambda s: samples.append(decode(str(s.key_expr), s.payload.to_bytes()).value))
        session.declare_subscriber("experiment/report/*", lambda s: reports.__setitem__(
            str(s.key_expr).rsplit("/", 1)[-1], json.loads(decode(str(s.key_expr), s.payload.to_bytes()).data_json)))
        # Kill the learner once it has learned from 100 samples (its checkpoint is written every tick).
        deadline = time.monotonic() + 240
        while (not samples or max(samples) < 100) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert samples and max(samples) >= 100, f"the learner never reached 100 samples: {samples}"
        before = max(samples)
        status = subprocess.run([sys.executable, "-m", "supervisor.cli", "status", "--connect",
                                 f"tcp/127.0.0.1:{port}", "--json"], cwd=REPO, capture_output=True, text=True,
                                timeout=30)
        pid = next(a["pid"] for a in json.loads(status.stdout)["actors"] if a["name"] == "learner")
        os.kill(pid, signal.SIGKILL)
        out, _ = proc.communicate(timeout=400)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        if session is not None:
            session.close()
    assert proc.returncode == 0, out
    assert "learner: restarting" in out, out
    assert "stage stage-1 -> stage-2" in out, out
    assert "stage stage-2 reached: the run is complete" in out, out
    # Nothing learned was lost: the sample count never went back after the restart, and the learner stopped
    # where its rule allows (between min_samples and max_samples).
    after = samples[samples.index(before) + 1:]
    final = max(samples)
    assert after and min(after) >= before and MIN_SAMPLES <= final <= BUDGET, samples
    # The learning curve keeps the points from before the crash.
    curve = reports["learning-curve"]["samples"]
    assert [n for n in curve if n <= before] and curve == sorted(curve) and curve[-1] == final
    assert reports["fig-2.7"]["samples"] == final
    # The reaches landed: hand in both eyes, within 8 cm (ground truth, from the evaluator).
    reach = reports["reach"]
    assert reach["trials"] == 3 and reach["in_view_fraction"] == 1.0 and max(reach["distance_m"]) < 0.08
    fig28 = reports["fig-2.8"]
    assert fig28["cost"][-1] < fig28["cost"][0] and fig28["final_image_error_rad"] < 0.05
    # The full-arm SMM was fitted from the two markers (Table 2.1) and the hand map from the hand images.
    assert set(reports["table-2.1"]["mse_deg2"]) == {"arm_1", "arm_2", "arm_3", "arm_4"}
    assert "hand-map" in reports
    # A real recording, which the rerun CLI accepts.
    rrd = next((tmp_path / "rec").glob("*.rrd"))
    verify = subprocess.run([str(Path(sys.executable).parent / "rerun"), "rrd", "verify", str(rrd)],
                            capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stdout + verify.stderr
