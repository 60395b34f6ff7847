"""Does the robot's hand visuo-motor map read the demonstrator's hand? An offline probe (issue 11, section 2.2).

Not part of the product: it drives :class:`sim.body_sim.BodySim` directly and points the eyes with the simulator's
kinematics, and it scores with ground truth (:func:`sim.demonstrator.grasp_demos.robot_hand_motors`), both for
evaluation only. What it measures is what the running system's recogniser depends on:

1. **Self-observation**: the robot's arm moves through the babbling box (``--wrist``: the wrist joints arm_5 and
   arm_6 too, over most of their range) with random hand motor targets (``--shapes``: drawn in the power and
   precision shapes of the ``recognition`` config's babbler, else uniform in [0, 1.57]); the eyes look at the
   hand marker; the left
   image's hand is segmented around its marker (:func:`skills.hand_segment.segment_hand`), as the learner does.
2. **Demonstrations**: every (object, grasp) pair at every azimuth, ``--per`` each; the eyes look at the object;
   the hand is found by skin colour near the object's blob (:func:`skills.skin.find_hand`), as the recogniser does.
3. **The map** (:class:`skills.hand_map.HandMap`, 15 PCA components, 5 hidden units) fitted on 80 % of the
   self-observation: its held-out RMSE per motor on the robot's own hand, its RMSE on the demonstrator's hand
   while it holds the grasp (against the demonstrator's joints expressed as the robot's motors), and Exp. IV on
   the box (:func:`skills.grasp_protocols.run_protocol`: trained on the 162 deg view, tested on 126-234 deg).

With ``--mirror N`` the map is instead learned in the caregiver's mirror game (the recogniser's ``hand_map``
mirror): N reaches per (object, grasp) pair at each of the six places, the demonstrator's hand copying a random hand
shape of the robot's (the grasp shapes, the open hand or anything, a new one every 8 ticks), each crop of the
other's hand labelled with that shape; the RMSE is then on held-out mirror crops.

Usage: ``.venv/bin/python scripts/vmm_transfer_probe.py [--targets 500] [--per 2] [--wrist] [--shapes]
[--mirror N]`` (about 4 min).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

MOTORS = ("m_index", "m_thumb_rot", "m_thumb_close", "m_fingers")
PAIRS = (("small_sphere", "precision"), ("large_sphere", "power"), ("box", "precision"), ("box", "power"))
COLOUR = {"small_sphere": "red", "large_sphere": "yellow", "box": "blue"}
VIEWS = {126.0: 1, 162.0: 2, 198.0: 3, 234.0: 4}


def _look(sim, target: np.ndarray) -> None:
    from sim import kinematics

    pan, tilt = kinematics.gaze_angles(target)
    sim.apply_command("position", ["head_pan", "head_tilt", "eye_left_verge", "eye_right_verge"],
                      [pan, tilt, *kinematics.vergence_angles(target, (pan, tilt))])


SHAPES = ((np.array([0.8, 1.2, 0.4, 0.9]), np.array([1.57, 1.57, 1.57, 1.57])),  # power
          (np.array([0.4, 1.2, 0.2, 0.0]), np.array([1.1, 1.57, 1.0, 0.35])))  # precision


def self_observation(sim, targets: int, wrist: bool, shapes: bool, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(N, 256) hand vectors and (N, 4) hand motor positions [rad] of the robot watching its own hand."""
    from sim.robot import MOTORS as ALL
    from skills.blobs import find_blobs
    from skills.hand_segment import hand_vector

    arm = ["arm_1", "arm_2", "arm_3", "arm_4", "arm_5", "arm_6"]
    lo = np.array([-0.785, -0.74, -0.535, -1.57, -1.57 if wrist else -0.813, -0.785 if wrist else 0.067])
    hi = np.array([-0.495, -0.19, 0.0, -1.22, 0.6 if wrist else -0.813, 0.785 if wrist else 0.067])
    rng = np.random.default_rng(seed)
    q, h = np.array([sim.qpos()[j] for j in arm]), np.zeros(4)
    vectors, motors = [], []
    for _ in range(targets):
        q1 = rng.uniform(lo, hi)
        h1 = rng.uniform(*SHAPES[int(rng.integers(2))]) if shapes else rng.uniform(0.0, 1.57, 4)
        for s in range(1, 9):  # 8 ticks to the next target, an image every 4
            a = s / 8
            sim.apply_command("position", arm + list(MOTORS), [*(q + a * (q1 - q)), *(h + a * (h1 - h))])
            _look(sim, sim.link_pose("hand_marker")[:3, 3])
            sim.step_control()
            if s % 4:
                continue
            rgb = sim.render_eyes()[0][..., :3]
            green = find_blobs(rgb).get("green")
            v = None if green is None else hand_vector(rgb, (green.u, green.v), green.area, size=(16, 16))
            if v is not None:
                pos = sim.read_motors()[0]
                vectors.append(v)
                motors.append([pos[ALL.index(m)] for m in MOTORS])
        q, h = q1, h1
    return np.array(vectors, np.float64), np.array(motors, np.float64)


def _demo_hand(sim, obj: str, model):
    """The demonstrator's hand at ``obj`` in the left eye, as the recogniser finds it (skin near the object's blob),
    and the skin model (fitted on the first image): ``(detection or None, model)``."""
    from skills import skin
    from skills.blobs import find_blobs

    rgb = sim.render_eyes()[0][..., :3]
    model = model or skin.fit_skin_model(rgb, seed=0)
    blob = find_blobs(rgb).get(COLOUR[obj])
    if model is None or blob is None:
        return None, model
    return skin.find_hand(rgb, model, near_uv=(blob.u, blob.v), size=(16, 16), min_area=30,
                          max_distance=math.sqrt(blob.area / math.pi) + 12), model


MIRROR_SHAPES = (*SHAPES, (np.zeros(4), np.full(4, 1.57)), (np.zeros(4), np.array([0.3, 0.5, 0.3, 0.3])))


def mirror_game(sim, per: int, seed: int, hold: int = 8, every: int = 3
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 256) crops of the demonstrator's hand, (N, 4) the robot hand shapes it copied [rad] and (N,) the reach
    of each; a new shape every ``hold`` ticks, a crop every ``every``."""
    from sim import robot as rb
    from sim.demonstrator.grasp_demos import AZIMUTHS, GraspDemoSpec, demo_arm

    rng = np.random.default_rng(seed)
    model, vectors, motors, reach, k = None, [], [], [], 0

    def draw() -> np.ndarray:
        return rng.uniform(*MIRROR_SHAPES[int(rng.integers(len(MIRROR_SHAPES)))])

    for az in AZIMUTHS:
        side = demo_arm(az)[0]
        for obj, grasp in PAIRS:
            for _ in range(per):
                k += 1
                sim.demonstrate(GraspDemoSpec(object=obj, grasp=grasp, azimuth_deg=az, place_seed=900 + 13 * k,
                                              variation_seed=700 + 29 * k))
                n, h0, h1 = 0, draw(), draw()
                while sim.demo_playing:
                    t = sim.demo_time()
                    _look(sim, sim.world.object_position(obj))
                    if n % hold == 0:
                        h0, h1 = h1, draw()
                    h = h0 + (n % hold) / hold * (h1 - h0)
                    sim.step_control()
                    n += 1
                    sim.demonstrator.set_joint_positions({f"{side}_{j}": x * rb.GEAR_RATIOS[m][j]
                                                          for m, x in zip(MOTORS, h, strict=True)
                                                          for j in rb.TENDONS[m]})
                    if t < 0.8 or n % every:
                        continue
                    det, model = _demo_hand(sim, obj, model)
                    if det is not None:
                        vectors.append(det.vector.astype(np.float64))
                        motors.append(h.copy())
                        reach.append(k)
    return np.array(vectors, np.float64), np.array(motors, np.float64), np.array(reach)


def demonstrations(sim, per: int) -> list[dict]:
    """Every hand frame (every 3rd tick) of ``per`` demonstrations per pair and azimuth, with its ground truth."""
    from sim.demonstrator.grasp_demos import AZIMUTHS, TIMING, GraspDemoSpec, robot_hand_motors

    model, rows, k = None, [], 0
    for az in AZIMUTHS:
        for obj, grasp in PAIRS:
            for rep in range(per):
                k += 1
                sim.demonstrate(GraspDemoSpec(object=obj, grasp=grasp, azimuth_deg=az, place_seed=100 + 17 * k,
                                              variation_seed=200 + 31 * k))
                n = 0
                while sim.demo_playing:
                    t = sim.demo_time()
                    _look(sim, sim.world.object_position(obj))
                    sim.step_control()
                    n += 1
                    if t < 0.8 or n % 3:
                        continue
                    det, model = _demo_hand(sim, obj, model)
                    if det is None:
                        continue
                    truth = robot_hand_motors(sim.demo_hand_joints())
                    rows.append(dict(vector=det.vector.astype(np.float64), motors=[truth[m] for m in MOTORS],
                                     az=float(az), obj=obj, grasp=grasp, rep=rep,
                                     closed=TIMING.t_start_closed + 0.1 < t < TIMING.t_end_closed))
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--targets", type=int, default=500, help="self-observation: random arm and hand targets")
    p.add_argument("--per", type=int, default=2, help="demonstrations per pair and azimuth")
    p.add_argument("--wrist", action="store_true", help="the wrist joints babble too")
    p.add_argument("--shapes", action="store_true", help="the hand babbles in the grasp shapes")
    p.add_argument("--mirror", type=int, default=0, help="learn the map in the mirror game instead: reaches per "
                                                         "(object, grasp) pair and place")
    p.add_argument("--hold", type=int, default=8, help="the mirror game: ticks per hand shape")
    p.add_argument("--every", type=int, default=3, help="the mirror game: a crop every this many ticks")
    p.add_argument("--save", default="", help="write the crops, labels and demonstration frames to this .npz")
    a = p.parse_args()

    from sim.body_sim import BodySim, BodySimConfig
    from skills.grasp_protocols import DemoSequence, motor_features, run_protocol, visual_features
    from skills.hand_map import HandMap

    sim = BodySim(BodySimConfig(scene="grasp", width=320, height=240))
    if a.mirror:
        X, Y, reach = mirror_game(sim, a.mirror, seed=5, hold=a.hold, every=a.every)
    else:
        X, Y = self_observation(sim, a.targets, a.wrist, a.shapes, seed=1)
        reach = np.arange(len(X))
    rows = demonstrations(sim, a.per)
    if a.save:
        np.savez(a.save, X=X, Y=Y, reach=reach, V=np.array([r["vector"] for r in rows]),
                 M=np.array([r["motors"] for r in rows]), az=np.array([r["az"] for r in rows]),
                 obj=np.array([r["obj"] for r in rows]), grasp=np.array([r["grasp"] for r in rows]),
                 rep=np.array([r["rep"] for r in rows]), closed=np.array([r["closed"] for r in rows]))
    # Whole reaches held out (a reach's frames are much alike).
    units = np.random.default_rng(0).permutation(np.unique(reach))[: max(1, len(np.unique(reach)) // 5)]
    test, train = np.flatnonzero(np.isin(reach, units)), np.flatnonzero(~np.isin(reach, units))
    vmm = HandMap(size=(16, 16), seed=0).fit(X[train], Y[train])
    if a.mirror:
        print(f"mirror game: {len(X)} crops of the demonstrator's hand copying the robot's")
    else:
        print(f"self-observation: {len(X)} hand images (wrist {'babbling' if a.wrist else 'fixed'}, hand "
              f"{'in the grasp shapes' if a.shapes else 'uniform'})")
    rmse = np.sqrt(((vmm.predict(X[test]) - Y[test]) ** 2).mean(axis=0))
    print("  held-out RMSE [rad]     ", dict(zip(MOTORS, np.round(rmse, 3).tolist(), strict=True)))
    print("  mean predictor [rad]    ", dict(zip(MOTORS, np.round(Y[test].std(axis=0), 3).tolist(), strict=True)))
    held = [r for r in rows if r["closed"]]
    err = vmm.predict(np.array([r["vector"] for r in held])) - np.array([r["motors"] for r in held])
    print(f"demonstrator's hand, grasp held: {len(held)} frames")
    print("  RMSE [rad]              ", dict(zip(MOTORS, np.round(np.sqrt((err**2).mean(axis=0)), 3).tolist(),
                                                  strict=True)))
    for frames in ("all", "held"):  # held: the grasp's closed phase, as the recogniser's frames "held"
        seqs: dict[tuple, list] = {}
        for r in rows:
            if r["obj"] == "box" and r["az"] in VIEWS and (frames == "all" or r["closed"]):
                seqs.setdefault((r["az"], r["grasp"], r["rep"]), []).append(r["vector"])
        demos = [DemoSequence(np.array(v), k[1], "blue", VIEWS[k[0]]) for k, v in sorted(seqs.items())]
        train_seqs = [s for s in demos if s.view == 2]
        for name, feats in (("IV (motor)", motor_features(vmm)), ("II (visual, 5)", visual_features(5))):
            res = run_protocol(train_seqs, demos, feats, use_prior=False, k_max=4)
            print(f"Exp. {name}, {frames} frames: train {res.train_rate:.2f}, test {res.test_rate:.2f} on "
                  f"{len(demos)} box sequences, modes {res.modes}")

if __name__ == "__main__":
    main()
