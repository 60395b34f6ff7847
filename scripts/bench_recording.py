"""Recording size: the recorder before batching (``batch = false``) against batching, on the same input.

Feeds :class:`actors.recorder.Recorder` a synthetic but realistic stage-1 stream, per tick: JointState (15
joints), MotorState (14 motors), the two EyeImages (320 x 240 RGB: smooth gradients, a table edge and a few
coloured blobs that move, so JPEG compresses as it does on rendered frames), Touch (6 sensors), Poses (25
bodies, the 11 of the arm and hand and the head moving), the eyes' BlobFeatures, StereoFeatures and
GazeState, the lockstep clock's Tick and the four participants' TickAcks, the babbler's MotorCommand and
BabblingState, the learner's LearnerProgress and HandPrediction; and 10 metrics every 50 ticks. The recorder
records as ``baltazar run`` does (every 3rd image of each eye, JPEG quality 80). Its wall clock is simulated
at ``--rate`` ticks per second (14.5: the rate of the stage-1 run whose 566 MB file had 338k chunks of 2.9
rows, one chunk per entity per 0.2 s flush), so the chunking is what a run at that rate writes, however fast
this machine feeds it; the SDK batcher never flushes on its own here (``ChunkBatcherConfig.NEVER``), the
recorder's clock decides.

Prints, for each variant, the file size, the chunk count and rows per chunk (``rerun rrd stats``), whether
``rerun rrd verify`` passes and the recorder's CPU time per tick: its handler (``on_any`` and the writes; the
median of ``--repeat`` recordings) and, apart, decoding the wire payloads (what its host does first); then the
ratios to the unbatched recorder measured in the same run.

    .venv/bin/python scripts/bench_recording.py [--ticks 2500] [--rate 14.5] [--repeat 3] [--out DIR]
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import rerun as rr

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import schemas.all  # noqa: E402, F401
from actors.recorder import FLUSH_S, Recorder, RecorderConfig  # noqa: E402
from schemas.base import Header, Message, NDArray  # noqa: E402
from schemas.body import (  # noqa: E402
    COMMAND_KEY,
    EYE_KEYS,
    JOINTS_KEY,
    MOTORS_KEY,
    TOUCH_KEY,
    EyeImage,
    JointState,
    MotorCommand,
    MotorState,
    Touch,
)
from schemas.learning import (  # noqa: E402
    BABBLING_KEY,
    PREDICTION_KEY,
    PROGRESS_KEY,
    BabblingState,
    HandPrediction,
    LearnerProgress,
)
from schemas.metrics import Metric  # noqa: E402
from schemas.runtime import ACK_KEY, TICK_KEY, Tick, TickAck  # noqa: E402
from schemas.truth import GEOMETRY_KEY, POSES_KEY, BodyGeometry, Poses, SceneGeometry, Shape  # noqa: E402
from schemas.vision import (  # noqa: E402
    BLOBS_KEY,
    FEATURES_KEY,
    GAZE_KEY,
    BlobFeatures,
    BlobObservation,
    GazeState,
    StereoFeatures,
)
from schemas.wire import decode, encode  # noqa: E402

RERUN = Path(sys.executable).parent / "rerun"
DT = 0.02  # sim seconds per tick
H, W = 240, 320
JOINTS = [f"j{i}" for i in range(15)]
MOTORS = [f"m{i}" for i in range(14)]
SENSORS = ["thumb", "index", "middle", "ring", "little", "palm"]
MOVING = [f"arm_{i}" for i in range(6)] + ["palm", "hand_marker", "elbow_marker", "head", "eye_left_cam"]
STILL = ["table", "can", "cube", "ball", "torso", "demo_head", "demo_arm_l", "demo_arm_r", "demo_hand_l",
         "demo_hand_r", "floor", "eye_right_cam", "base", "neck"]
BODIES = MOVING + STILL  # 25
METRICS = [f"metrics/learner/m{i}" for i in range(6)] + [f"metrics/reacher/m{i}" for i in range(2)] + [
    f"metrics/evaluator/m{i}" for i in range(2)]
BLOBS = {"green": (40, 200, 60), "cyan": (40, 200, 220), "red": (220, 50, 40)}
PARTICIPANTS = ["eyes", "babbler", "learner", "reacher"]


def arr(a, dtype=np.float64) -> NDArray:
    return NDArray.from_numpy(np.asarray(a, dtype=dtype))


def geometry() -> SceneGeometry:
    def group(name: str) -> str:
        return "demonstrator" if name.startswith("demo") else (
            "world" if name in ("table", "can", "cube", "ball", "floor") else "robot")
    return SceneGeometry(bodies=[BodyGeometry(name=b, group=group(b), shapes=[Shape(kind="box", size=(0.05,) * 3)])
                                 for b in BODIES])


_V, _U = np.mgrid[0:H, 0:W].astype(np.float32)
_BACKGROUND = np.stack([90 + 60 * _V / H, 110 + 40 * _U / W, 140 - 50 * _V / H], axis=-1)
_BACKGROUND[_V > 0.6 * H] = (150, 120, 90)  # the table


def eye_image(tick: int, eye: int) -> np.ndarray:
    """A smooth scene with three moving blobs (the hand marker, the elbow marker, an object)."""
    img = _BACKGROUND.copy()
    for k, rgb in enumerate(BLOBS.values()):
        cu = W / 2 + 60 * np.sin(0.03 * tick + 2 * k) - 8 * eye
        cv = H / 2 + 40 * np.cos(0.02 * tick + k)
        img[(_U - cu) ** 2 + (_V - cv) ** 2 < (10 + 3 * k) ** 2] = rgb
    return img.astype(np.uint8)


def stream(ticks: int) -> Iterator[tuple[str, Message]]:
    """The messages of ``ticks`` ticks, in the order the recorder receives them."""
    rng = np.random.default_rng(0)
    still = rng.normal(size=(len(STILL), 3))
    yield GEOMETRY_KEY, geometry()
    for t in range(ticks):
        phase = 0.05 * t + np.arange(15)
        yield JOINTS_KEY, JointState(tick=t, names=JOINTS, q=arr(0.5 * np.sin(phase)), dq=arr(0.025 * np.cos(phase)))
        motor = 0.5 * np.sin(0.05 * t + np.arange(14))
        yield MOTORS_KEY, MotorState(tick=t, names=MOTORS, position=arr(motor), target=arr(motor + 0.01),
                                     effort=arr(rng.normal(0, 0.1, 14)))
        for i, eye in enumerate(("left", "right")):
            yield EYE_KEYS[eye], EyeImage(tick=t, eye=eye, rgb=arr(eye_image(t, i), np.uint8), fx=277.0, fy=277.0,
                                          cx=W / 2, cy=H / 2)
        yield TOUCH_KEY, Touch(tick=t, sensors=SENSORS, force=arr(np.maximum(0, rng.normal(0, 0.3, 6))),
                               contact=[False] * 6, threshold_n=0.5)
        moving = np.stack([np.sin(0.05 * t + np.arange(len(MOVING))), np.cos(0.05 * t + np.arange(len(MOVING))),
                           np.full(len(MOVING), 0.8)], axis=1)
        angle = 0.025 * t + np.arange(len(BODIES))
        quaternion = np.stack([np.cos(angle), np.zeros_like(angle), np.zeros_like(angle), np.sin(angle)], axis=1)
        quaternion[len(MOVING):] = (1.0, 0.0, 0.0, 0.0)
        yield POSES_KEY, Poses(tick=t, names=BODIES, position=arr(np.concatenate([moving, still])),
                               quaternion=arr(quaternion))
        blobs = [BlobObservation(name=n, u=160 + k, v=120 - k, area=300.0, theta=0.1, at_border=False)
                 for k, n in enumerate(BLOBS)]
        yield BLOBS_KEY, BlobFeatures(tick=t, left=blobs, right=blobs, camera=(277.0, 277.0, W / 2, H / 2))
        yield FEATURES_KEY, StereoFeatures(tick=t, target="green", y=(160.0, 120.0, 8.0), lost=False,
                                           target_gaze=(0.1, -0.2, 0.05))
        yield GAZE_KEY, GazeState(tick=t, pan=0.1 * np.sin(0.05 * t), tilt=-0.2, vergence=0.05, mode="pursuit")
        yield COMMAND_KEY.replace("*", "babbler"), MotorCommand(names=MOTORS[:7], values=motor[:7].tolist())
        yield BABBLING_KEY, BabblingState(tick=t, target=motor[:7].tolist(), joints=MOTORS[:7], exploring=True,
                                          retreats=t // 100)
        yield PROGRESS_KEY, LearnerProgress(tick=t, samples=t, held_out=t // 10, budget=2000, phase="babbling")
        yield PREDICTION_KEY, HandPrediction(tick=t, az=0.1, el=-0.1, vergence=0.05, az_pred=0.11, el_pred=-0.09,
                                             vergence_pred=0.05, error_rad=0.01)
        for name in PARTICIPANTS:
            yield ACK_KEY.replace("*", name), TickAck(tick=t)
        yield TICK_KEY, Tick(tick=t + 1, participants=PARTICIPANTS)
        if t % 50 == 0:
            for key in METRICS:
                yield key, Metric(name=key.rsplit("/", 1)[-1], value=float(rng.random()), unit="")


def payloads(ticks: int) -> Iterator[tuple[int, str, bytes]]:
    """The stream as the recorder's host receives it: ``(tick, key, wire payload)``, stamped (made as needed:
    2500 ticks are 1.2 GB on the wire)."""
    tick = 0
    for seq, (key, msg) in enumerate(stream(ticks), start=1):
        tick = getattr(msg, "tick", tick)  # metrics and the geometry have none: the tick they came in
        yield tick, key, encode(msg.stamped(Header(seq=seq, source="bench", sim_time=tick * DT)))


def record(out_dir: Path, run_id: str, ticks: int, rate: float, flush_s: float | None
           ) -> tuple[Path, float, float]:
    """Record the stream (``flush_s`` None: unbatched); the file and the CPU seconds per tick of the recorder's
    handler and of decoding the payloads."""
    clock = [1.7e9]
    batching = {"batch": False} if flush_s is None else {"batch": True, "flush_s": flush_s}
    recorder = Recorder(RecorderConfig(run_id=run_id, out_dir=str(out_dir), eye_every=3, eye_jpeg_quality=80,
                                       **batching), wall_clock=lambda: clock[0],
                        batcher_config=rr.ChunkBatcherConfig.NEVER())
    recorder.on_start()
    cpu = decoding = 0.0
    for tick, key, payload in payloads(ticks):
        clock[0] = 1.7e9 + tick / rate
        start = time.process_time()
        msg = decode(key, payload)
        decoded = time.process_time()
        recorder.on_any(key, msg)
        cpu += time.process_time() - decoded
        decoding += decoded - start
    start = time.process_time()
    recorder.on_stop()
    cpu += time.process_time() - start
    assert recorder.path is not None
    return recorder.path, cpu / ticks, decoding / ticks


def stats(path: Path) -> dict[str, float]:
    out = subprocess.run([str(RERUN), "rrd", "stats", str(path)], capture_output=True, text=True, timeout=600)
    text = out.stdout + out.stderr
    found = {k: float(m.group(1).replace(" ", "")) for k in ("num_chunks", "num_rows", "num_rows_avg")
             if (m := re.search(rf"^{k} = ([0-9][0-9 ]*(?:\.[0-9]+)?)$", text.replace("\u2009", " "), re.MULTILINE))}
    verify = subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=600)
    found["verified"] = float(verify.returncode == 0)
    return found


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--ticks", type=int, default=2500)
    parser.add_argument("--rate", type=float, default=14.5, help="simulated ticks per wall-clock second")
    parser.add_argument("--flush-s", type=float, nargs="+", default=[FLUSH_S],
                        help=f"flush periods of the batched recordings [s] (default: the recorder's, {FLUSH_S})")
    parser.add_argument("--repeat", type=int, default=3, help="recordings per variant (CPU: their median)")
    parser.add_argument("--out", type=Path, default=None, help="keep the files here (default: a temp dir)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        print(f"{args.ticks} ticks at {args.rate} ticks/s ({args.ticks / args.rate:.0f} s of wall clock), "
              f"CPU: median of {args.repeat}")
        baseline_size = baseline_cpu = 0.0
        for flush_s in (None, *args.flush_s):
            name = "unbatched" if flush_s is None else f"batched, flush_s={flush_s:g}"
            run_id = "bench-unbatched" if flush_s is None else f"bench-batched-{flush_s:g}s"
            runs = [record(out / str(i), run_id, args.ticks, args.rate, flush_s) for i in range(args.repeat)]
            path = runs[-1][0]
            cpu = statistics.median(r[1] for r in runs)
            decoding = statistics.median(r[2] for r in runs)
            s, size = stats(path), path.stat().st_size
            baseline_size, baseline_cpu = baseline_size or size, baseline_cpu or cpu
            print(f"{name:>22}: {size / 1e6:7.2f} MB, {s.get('num_chunks', 0):7.0f} chunks, "
                  f"{s.get('num_rows_avg', 0):6.1f} rows/chunk, verify {'ok' if s['verified'] else 'FAILED'}, "
                  f"recorder CPU {1e3 * cpu:.2f} ms/tick (runs {', '.join(f'{1e3 * r[1]:.2f}' for r in runs)}; "
                  f"+ {1e3 * decoding:.2f} decoding); size ratio {size / baseline_size:.3f}, "
                  f"CPU ratio {cpu / baseline_cpu:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
