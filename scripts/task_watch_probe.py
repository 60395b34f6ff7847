"""Offline: the task imitator watching one block task in BodySim, as in `baltazar experiment program` (scene
`blocks_reach`, the imitator holding its own gaze), with the events it finds and, per frame, one block's track.

    python scripts/task_watch_probe.py SEED [BLOCK]     # e.g. 101 block_yellow (about 1.5 min)

Prints the scripted moves (grasp and release times from the script's start), every event as it is decided (the
time it marks, the time it was decided, the position), and with BLOCK the hand's and that block's observed
positions (head-base frame, the places' axes: x forward, y left, z up [m]) with the block's tracker mode. The truth
is the script's; the imitator sees only the rendered images.
"""

from __future__ import annotations

import sys

import numpy as np

from actors.task_imitator import TaskImitator, TaskImitatorConfig, TaskImitatorFrame
from schemas.base import Header, NDArray
from schemas.body import EyeImage, JointState
from schemas.program import TaskCue, TaskCueEvent
from sim.body_sim import BodySim, BodySimConfig
from skills import task_program


def main(seed: int, block: str | None) -> None:
    sim = BodySim(BodySimConfig(scene="blocks_reach"))
    actor = TaskImitator(TaskImitatorConfig(settle_s=1.2))

    def apply(outputs) -> None:
        for _key, msg in outputs or []:
            if hasattr(msg, "names") and hasattr(msg, "values"):  # the imitator's head and arm commands
                sim.apply_command("position", msg.names, msg.values)

    def frame(k: int) -> TaskImitatorFrame:
        left, right = sim.render_eyes()
        fx, fy, cx, cy = sim.intrinsics
        names, q, dq = sim.read_joints()
        header = Header(sim_time=sim.sim_time, seq=k + 1, source="body", tick=k)
        eye = {e: EyeImage(tick=k, eye=e, rgb=NDArray.from_numpy(img), fx=fx, fy=fy, cx=cx, cy=cy).model_copy(
            update={"header": header}) for e, img in (("left", left), ("right", right))}
        return TaskImitatorFrame(tick=k, left=eye["left"], right=eye["right"],
                                 joints=JointState(tick=k, names=names, q=NDArray.from_numpy(q),
                                                   dq=NDArray.from_numpy(dq)))

    apply(actor.on_start())
    for _ in range(60):  # the gaze and the arm's rest reached
        sim.step_control()
    task = sim.demonstrate_task(seed)
    print("script:", ", ".join(f"{m.block} -> {m.dest} (grasp {m.t_grasp:.2f} s, release {m.t_release:.2f} s)"
                               for m in task.moves))
    apply(actor.on_cue(TaskCue(sequence=1, event=TaskCueEvent.START)))
    seen = 0
    for k in range(60, 60 + int((task.duration + 3.0) * 30)):
        sim.step_control()
        apply(actor.on_clock(k, frame(k)))
        if not actor.state.segmenter:
            continue
        seg = task_program.SegmenterState.from_dict(actor.state.segmenter)
        for ev in seg.events[seen:]:
            print(f"EVENT {ev.kind.value} {ev.obj} at {ev.time:.2f} s (decided {ev.detected_time:.2f} s) at "
                  f"{np.round(ev.position, 3).tolist()}")
        seen = len(seg.events)
        if block is not None and seg.time is not None:
            tr = seg.track(block)
            last = actor.state.last_seen.get(block) or [None]
            hand = actor.state.hand_path[-1] if actor.state.hand_path else None
            print(f"t={seg.time:6.2f} hand={None if hand is None else np.round(hand, 3).tolist()} "
                  f"{block}={None if last[-1] is None else np.round(last[-1], 3).tolist()} {tr.mode.value}")


if __name__ == "__main__":
    if len(sys.argv) not in (2, 3):
        sys.exit("usage: python scripts/task_watch_probe.py SEED [BLOCK]")
    main(int(sys.argv[1]), sys.argv[2] if len(sys.argv) == 3 else None)
