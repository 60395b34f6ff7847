"""Which levers move the mirror map's held-out error? An offline probe (issue 11, section 2.2's map).

Not part of the product: it drives :class:`sim.body_sim.BodySim` directly, points the eyes with the simulator's
kinematics and scores the demonstrations with ground truth, for evaluation only. It plays the recogniser's mirror
game (:func:`scripts.vmm_transfer_probe`'s shapes: a new robot hand shape every 10 ticks, the demonstrator's hand
copying it, a crop every 2nd tick from 0.8 s into the reach) with ``--per`` reaches per (object, grasp) pair at
each of the six places, and keeps every crop in several forms: grey at 16, 24 and 32 px, the silhouette at 16 px,
and the right eye's grey 16 px crop beside the left's. Then one demonstration per pair and place, scored while the
grasp is held against the demonstrator's joints in the robot's motor terms.

It fits :class:`skills.hand_map.HandMap` (the mirror map's settings: PCA 30, 20 hidden units, decay 0.01) on the
reaches of a training pool and prints its RMSE per motor on 19 held-out reaches, one row per lever: the crop's
size, its form, the PCA's size, both eyes, the image gradients, the view as an input, and twice the reaches.

Usage: ``.venv/bin/python scripts/hand_map_levers.py [--per 4] [--save F.npz | --load F.npz]`` (8 min, then 2).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import vmm_transfer_probe as probe  # noqa: E402

SIZES = (16, 24, 32)


def _crops(rgb: np.ndarray, obj: str, model) -> dict | None:
    from skills import skin
    from skills.blobs import find_blobs

    blob = find_blobs(rgb).get(probe.COLOUR[obj])
    if blob is None:
        return None
    hand = skin.select_hand(skin.skin_mask(rgb, model, 2), (blob.u, blob.v), 30, math.sqrt(blob.area / math.pi) + 12)
    if hand is None:
        return None
    bbox = skin.projection_bbox(hand, 0.05)
    out = {f"c{s}": skin.hand_crop(rgb, hand, bbox, (s, s)) for s in SIZES}
    out["s16"] = skin.hand_crop(rgb, hand, bbox, (16, 16), silhouette=True)
    out["side_px"] = max(bbox[2], bbox[3])
    return out


def _both_eyes(sim, obj: str, model):
    from skills import skin

    left, right = (im[..., :3] for im in sim.render_eyes()[:2])
    model = model or skin.fit_skin_model(left, seed=0)
    if model is None:
        return None, model
    a, b = _crops(left, obj, model), _crops(right, obj, model)
    if a is None or b is None:
        return None, model
    a["r16"] = b["c16"]
    return a, model


def collect(per: int, seed: int = 5) -> dict[str, np.ndarray]:
    from sim import robot as rb
    from sim.body_sim import BodySim, BodySimConfig
    from sim.demonstrator.grasp_demos import AZIMUTHS, TIMING, GraspDemoSpec, demo_arm, robot_hand_motors

    sim = BodySim(BodySimConfig(scene="grasp", width=320, height=240))
    rng = np.random.default_rng(seed)
    rows, model, k = [], None, 0

    def draw() -> np.ndarray:
        return rng.uniform(*probe.MIRROR_SHAPES[int(rng.integers(len(probe.MIRROR_SHAPES)))])

    def play(spec, obj, mirror: bool) -> None:
        nonlocal model
        side = demo_arm(spec.azimuth_deg)[0]
        sim.demonstrate(spec)
        n, h0, h1 = 0, draw(), draw()
        while sim.demo_playing:
            t = sim.demo_time()
            probe._look(sim, sim.world.object_position(obj))
            if mirror and n % 10 == 0:
                h0, h1 = h1, draw()
            h = h0 + (n % 10) / 10 * (h1 - h0)
            sim.step_control()
            n += 1
            if mirror:
                sim.demonstrator.set_joint_positions({f"{side}_{j}": x * rb.GEAR_RATIOS[m][j]
                                                      for m, x in zip(probe.MOTORS, h, strict=True)
                                                      for j in rb.TENDONS[m]})
            if t < 0.8 or n % 2:
                continue
            det, model = _both_eyes(sim, obj, model)
            if det is None:
                continue
            if not mirror:
                truth = robot_hand_motors(sim.demo_hand_joints())
                h = np.array([truth[m] for m in probe.MOTORS])
            rows.append(dict(det, y=np.array(h, np.float64), reach=k, az=spec.azimuth_deg, demo=not mirror,
                             held=not mirror and TIMING.t_start_closed + 0.1 < t < TIMING.t_end_closed))

    t0 = time.time()
    for mirror, reps in ((True, per), (False, 1)):
        for az in AZIMUTHS:
            for obj, grasp in probe.PAIRS:
                for _ in range(reps):
                    k += 1
                    play(GraspDemoSpec(object=obj, grasp=grasp, azimuth_deg=az,
                                       place_seed=(900 + 13 * k) if mirror else (100 + 17 * k),
                                       variation_seed=(700 + 29 * k) if mirror else (200 + 31 * k)), obj, mirror)
            print(f"  {'mirror' if mirror else 'demonstrations'} at {az:.0f} deg: {len(rows)} crops, "
                  f"{time.time() - t0:.0f} s", flush=True)
    keys = ["c16", "c24", "c32", "s16", "r16", "side_px", "y", "reach", "az", "demo", "held"]
    return {kk: np.array([r[kk] for r in rows]) for kk in keys}


def _gradients(c32: np.ndarray) -> np.ndarray:
    import cv2

    out = []
    for v in c32:
        im = v.reshape(32, 32).astype(np.float32)
        gx, gy = (np.abs(cv2.Sobel(im, cv2.CV_32F, dx, 1 - dx)) for dx in (1, 0))
        f = np.concatenate([cv2.resize(g, (16, 16), interpolation=cv2.INTER_AREA).ravel() for g in (gx, gy)])
        out.append(f / max(float(np.linalg.norm(f)), 1e-9))
    return np.array(out, np.float64)


def levers(d: dict[str, np.ndarray]) -> None:
    from skills.hand_map import HandMap

    m = ~d["demo"].astype(bool)
    held = d["held"].astype(bool)
    reach, y = d["reach"][m], d["y"][m]
    perm = np.random.default_rng(0).permutation(np.unique(reach))
    test, pool = perm[:19], perm[19:]
    te = np.isin(reach, test)
    half = np.isin(reach, pool[: len(pool) // 2])
    full = np.isin(reach, pool)
    view = np.deg2rad(d["az"])[:, None]
    # (each lever's input for every crop, the mirror game's and the demonstrations')
    rows = [("grey 16 px (the product's), half the reaches", d["c16"], half, 30),
            ("grey 16 px, all the reaches", d["c16"], full, 30),
            ("grey 24 px", d["c24"], full, 30),
            ("grey 32 px", d["c32"], full, 30),
            ("silhouette 16 px", d["s16"], full, 30),
            ("grey 16 px, PCA 60", d["c16"], full, 60),
            ("both eyes, 16 px each", np.hstack([d["c16"], d["r16"]]), full, 30),
            ("grey 16 px and its gradients", np.hstack([d["c16"], _gradients(d["c32"])]), full, 30),
            ("grey 16 px and the view (cos, sin of the azimuth)",
             np.hstack([d["c16"], 0.1 * np.cos(view), 0.1 * np.sin(view)]), full, 30)]
    print(f"{int(m.sum())} mirror crops of {len(np.unique(reach))} reaches (19 held out); the hand's box "
          f"{np.median(d['side_px'][m]):.0f} px (median side); the labels' spread {np.round(y.std(axis=0), 2)}")
    print("RMSE [rad] per motor (index, thumb rotation, thumb closing, fingers) and their mean: on the held-out "
          "reaches, on the training crops (the fit), and on the demonstrator's held grasps against its joints")
    print(f"{'lever':52s} {'reaches':>7s}  {'held-out reaches':34s} {'training crops':28s} demonstrations, held")

    def rmse(hm: HandMap, x: np.ndarray, truth: np.ndarray) -> np.ndarray:
        return np.sqrt(((hm.predict(x.astype(np.float64)) - truth) ** 2).mean(axis=0))

    for name, x_all, tr, comps in rows:
        x = x_all[m]
        hm = HandMap(size=(1, x.shape[1]), n_components=comps, n_hidden=20, seed=0, decay=0.01)
        hm.fit(x[tr].astype(np.float64), y[tr])
        r, fit, demo = rmse(hm, x[te], y[te]), rmse(hm, x[tr], y[tr]), rmse(hm, x_all[held], d["y"][held])
        print(f"{name:52s} {len(np.unique(reach[tr])):7d}  {np.round(r, 2)} {r.mean():.3f}  {np.round(fit, 2)} "
              f"{fit.mean():.2f}  {np.round(demo, 2)} {demo.mean():.2f}", flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--per", type=int, default=4, help="mirror reaches per (object, grasp) pair and place")
    p.add_argument("--save", default="", help="write the crops to this .npz")
    p.add_argument("--load", default="", help="read the crops from this .npz instead of playing")
    a = p.parse_args()
    if a.load:
        d = dict(np.load(a.load))
    else:
        d = collect(a.per)
        if a.save:
            np.savez(a.save, **d)
    levers(d)


if __name__ == "__main__":
    main()
