"""Where does the imitation error come from? An offline decomposition (issue 12, fig-4.9).

Not part of the product: the imitator actor (actors/imitator.py) is driven on frames of a BodySim of the gestures
scene, with the full-arm map from a fig-4.9 run's learner checkpoint; per frame it compares, from the truth
(evaluation only), the VPT'd arm with the demonstrator's (scale-normalised) and the robot's own arm with the VPT'd
target it was given.

Usage: ``.venv/bin/python scripts/imitation_probe.py RUN_OUT_DIR [GESTURE] [AZIMUTH]`` (RUN_OUT_DIR: the ``--out`` of
``baltazar experiment fig-4.9``; about 1 min).
"""

from __future__ import annotations

import argparse
import glob
import json
import pathlib

import numpy as np

from actors.imitator import Imitator, ImitatorConfig, ImitatorFrame
from runtime import checkpoint
from schemas.base import NDArray
from schemas.body import EyeImage, JointState
from schemas.imitation import GestureCue, GestureEvent, ImitationState
from schemas.learning import ModelMessage

RATIO = (0.281 + 0.261) / (0.31 + 0.28)  # the robot's arm over a person's (upper arm + forearm): scale-normalising
COLUMNS = ("vpt_e", "vpt_w", "demo_e", "demo_w", "rob_e", "rob_w")


def load_full_arm_map(run: str) -> dict:
    """The full-arm SMM from the first learner checkpoint under the run's output directory."""
    path = pathlib.Path(glob.glob(f"{run}/*/checkpoints/learner*.ckpt")[0])
    return checkpoint.load(path)["state"]["body"]["models"]["full_arm_smm"]


def make_imitator(m: dict) -> tuple[Imitator, ImitatorConfig]:
    cfg = ImitatorConfig(joint_lower=[-0.785, -1.0, -0.8, -1.57], joint_upper=[0.2, -0.1, 0.0, -0.7])
    actor = Imitator(cfg)
    actor.on_model(ModelMessage(map="full_arm_smm", version=1, kind=m["kind"], samples=1, inputs=m["inputs"],
                                outputs=cfg.arm_joints, params_json=json.dumps(m["params"])))
    return actor, cfg


def frame(sim, tick: int) -> ImitatorFrame:
    """The left eye's image and the joints, as the imitator gets them."""
    left, _ = sim.render_eyes()
    q = sim.qpos()
    names = list(q)
    eye = EyeImage(tick=tick, eye="left", rgb=NDArray.from_numpy(np.ascontiguousarray(left[..., :3])),
                   fx=207.846, fy=207.846, cx=159.5, cy=119.5)
    js = JointState(tick=tick, names=names, q=NDArray.from_numpy(np.array([q[n] for n in names])),
                    dq=NDArray.from_numpy(np.zeros(len(names))))
    return ImitatorFrame(tick=tick, left=eye, joints=js)


def step(sim, out, tick: int) -> int:
    """Apply the imitator's arm command (if any), step the simulator; the next tick."""
    for k, msg in out or []:
        if k == "body/command/imitator":
            sim.apply_command("position", msg.names, msg.values)
    sim.step_control()
    return tick + 1


def learn_background(sim, actor: Imitator, tick: int) -> int:
    """The demonstrator away until the imitator has its background model; the next tick."""
    sim.gesture(None)
    for _ in range(15):
        tick = step(sim, None, tick)
    actor.on_cue(GestureCue(sequence=0, event=GestureEvent.AWAY))
    while actor.state.phase.value != "ready":
        tick = step(sim, actor.on_clock(tick, frame(sim, tick)), tick)
    return tick


def shoulder_frame(rs: np.ndarray, ls: np.ndarray, up: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``p`` in the demonstrator's right-shoulder frame (z up, y to the left shoulder)."""
    y = ls - rs
    y -= (y @ up) * up
    y /= np.linalg.norm(y)
    x = np.cross(y, up)
    R = np.column_stack([x, y, up])
    return R.T @ (p - rs)


def sample(sim, st: ImitationState) -> dict:
    """One frame's elbow and wrist: the VPT'd arm, the demonstrator's (truth) and the robot's own (truth)."""
    d = sim.demonstrator
    arm = st.points_robot.to_numpy()
    rs, ls = d.link_transform("r_shoulder_a")[:3, 3], d.link_transform("l_shoulder_a")[:3, 3]
    up = d.link_transform("torso")[:3, 2]
    de = shoulder_frame(rs, ls, up, d.link_transform("r_forearm")[:3, 3])
    dw = shoulder_frame(rs, ls, up, d.palm_transform("r")[:3, 3])
    base = sim.link_pose("arm_base")[:3, 3]
    re = sim.link_pose("arm_4")[:3, 3] - base
    rw = sim.link_pose("palm")[:3, 3] - base
    return dict(vpt_e=arm[1], vpt_w=arm[2], demo_e=de, demo_w=dw, rob_e=re, rob_w=rw, q=st.command)


def imitate(sim, actor: Imitator, gesture: str, azimuth: float, tick: int) -> list[dict]:
    """Play the gesture, the imitator imitating it; a sample per frame the imitator VPT'd an arm on."""
    sim.gesture(gesture, azimuth, 1.6)
    actor.on_cue(GestureCue(sequence=1, event=GestureEvent.START))
    rows = []
    while sim.demo_playing:
        out = actor.on_clock(tick, frame(sim, tick))
        st = next((msg for _, msg in out if isinstance(msg, ImitationState)), None)
        if st is not None and st.points_robot is not None:
            rows.append(sample(sim, st))
        tick = step(sim, out, tick)
    return rows


def rms(a: np.ndarray) -> float:
    """The RMS of the rows' norms [cm]."""
    return 100 * float(np.sqrt(np.mean(np.sum(np.square(a), axis=1))))


def report(rows: list[dict], gesture: str, azimuth: float) -> None:
    A = {k: np.array([r[k] for r in rows]) for k in COLUMNS}
    print(gesture, azimuth, "frames with an arm", len(rows))
    print(f"VPT (points on the robot's marker lengths) vs demo*ratio: elbow {rms(A['vpt_e'] - A['demo_e'] * RATIO):.1f}"
          f" cm, wrist {rms(A['vpt_w'] - A['demo_w'] * RATIO):.1f} cm")
    print(f"robot (truth) vs VPT target: elbow {rms(A['rob_e'] - A['vpt_e']):.1f} cm, wrist-vs-hand-marker target "
          f"{rms(A['rob_w'] - A['vpt_w']):.1f} cm")
    print(f"robot vs demo*ratio: elbow {rms(A['rob_e'] - A['demo_e'] * RATIO):.1f}, wrist "
          f"{rms(A['rob_w'] - A['demo_w'] * RATIO):.1f} cm")
    i = len(rows) // 2
    print("mid-gesture: demo wrist*ratio", np.round(A["demo_w"][i] * RATIO, 3), "vpt wrist", np.round(A["vpt_w"][i], 3),
          "robot wrist", np.round(A["rob_w"][i], 3), "q", rows[i]["q"])


def own_arm_check(sim, m: dict, cfg: ImitatorConfig) -> None:
    """The SMM on the robot's own markers against its true joints, and the fitted shoulder against arm_base."""
    from skills.arm_smm import SequentialSMM

    smm = SequentialSMM.from_dict(m["params"]["smm"])
    em = (sim.link_pose("arm_4") @ np.array([0, 0, -0.044, 1.0]))[:3]
    hm = sim.link_pose("hand_marker")[:3, 3]
    base = sim.link_pose("arm_base")[:3, 3]
    f = np.concatenate([em - base, hm - base])
    qq = sim.qpos()
    print("own arm: features", np.round(f, 3), "SMM", np.round(smm.predict(f[None])[0], 3), "true",
          np.round([qq[j] for j in cfg.arm_joints], 3))
    print("shoulder fitted (head frame)", m["params"]["shoulder_head_m"], "arm_base in head frame",
          np.round(base - np.array([0, 0, 1.32]), 3))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run", help="the --out of `baltazar experiment fig-4.9`")
    p.add_argument("gesture", nargs="?", default="point", help="the gesture script")
    p.add_argument("azimuth", nargs="?", type=float, default=180.0, help="the demonstrator's azimuth [deg]")
    a = p.parse_args()

    from sim.body_sim import BodySim, BodySimConfig

    m = load_full_arm_map(a.run)
    sim = BodySim(BodySimConfig(scene="gestures", width=320, height=240))
    sim.demonstrator.set_azimuth(180.0, distance=1.6)
    actor, cfg = make_imitator(m)
    ((_, head),) = actor.on_start()
    sim.apply_command("position", head.names, head.values)
    tick = learn_background(sim, actor, 0)
    rows = imitate(sim, actor, a.gesture, a.azimuth, tick)
    report(rows, a.gesture, a.azimuth)
    own_arm_check(sim, m, cfg)


if __name__ == "__main__":
    main()
