"""Hand segmentation (skills/hand_segment.py) on the simulator's eye images, and the hand map end to end.

The robot at :data:`sim.robot.HOME` (open hand palm down over the table, both eyes on the marker) with its 4 hand
motors at different positions; the left eye image; the marker from :func:`skills.blobs.find_blobs`; the hand
mask against the renderer's own segmentation (camera picture "Segmentation", channel 1 = entity id; a test-only
truth). Then a small data set of random hand postures (and small random wrist/head changes for viewpoint
variety) for :class:`skills.hand_map.HandMap` (section 2.2), checked on held-out images against predicting the
mean. Renders are about 15 ms each on lavapipe; the module takes a few seconds.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from sim import robot as rb
from sim.body_sim import BodySim, BodySimConfig
from skills.blobs import GREEN, find_blobs
from skills.hand_map import HandMap
from skills.hand_segment import hand_vector, segment_hand

pytestmark = pytest.mark.sim

HAND_LINKS = ("palm", "hand_marker", *rb.HAND_JOINTS)  # hand joints and their child links share names


@pytest.fixture
def sim():
    """A fresh sim per test: the end-to-end numbers must not depend on what another test did to the objects
    on the table (they settle and get pushed when the first test steps the physics)."""
    s = BodySim(BodySimConfig(scene="default", demonstrator=False))  # 320 x 240 eyes, lambert shader
    yield s
    s.close()


def hand_truth(sim: BodySim) -> np.ndarray:
    """Boolean (H, W): left-eye pixels of the hand links, from the renderer's segmentation picture."""
    links = {ln.name: ln for ln in sim.robot.get_links()}
    ids = [links[n].entity.per_scene_id for n in HAND_LINKS]
    return np.isin(sim.cameras[0].get_picture("Segmentation")[..., 1], ids)


def left_eye_at(sim: BodySim, q: dict[str, float]) -> np.ndarray:
    """Teleport the robot to ``q`` (joint positions; the rest stays) and render the left eye."""
    rb.set_qpos(sim.robot, q)
    return sim.render_eyes()[0]


def test_hand_mask_for_open_half_and_closed_hand(sim: BodySim) -> None:
    areas = []
    rb.set_qpos(sim.robot, rb.HOME)
    for closing in (0.0, np.pi / 4, np.pi / 2):
        # the motors' own path: position commands, 1 s of control ticks
        sim.apply_command("position", list(rb.HAND_MOTORS), [closing] * len(rb.HAND_MOTORS))
        for _ in range(30):
            sim.step_control()
        rgb = sim.render_eyes()[0]
        blob = find_blobs(rgb, [GREEN])["green"]
        assert blob is not None and not blob.at_border
        mask = segment_hand(rgb, blob.centroid, blob.area)
        assert mask is not None, f"no hand at closing {closing:.2f}"
        m = mask > 0
        assert m.sum() > 10 * blob.area
        assert m[int(blob.v), int(blob.u)], "the marker centroid is not in the hand mask"
        truth = hand_truth(sim)
        r, b = rgb[..., 0].astype(int), rgb[..., 2].astype(int)
        light = truth & (b <= r)  # the hand's light surfaces: the palm link also has a blue (arm) wrist drum
        assert (m & ~truth).sum() <= 3, "table/background/arm pixels in the hand mask"
        assert (m & light).sum() >= 0.97 * light.sum(), "hand pixels missed"
        areas.append(int(m.sum()))
    assert areas[2] < 0.8 * areas[0], f"hand mask areas open/half/closed {areas}"


def test_hand_map_end_to_end_beats_the_mean(sim: BodySim) -> None:
    rng = np.random.default_rng(0)
    vectors, motors, seg_s = [], [], []
    n = 60
    for _ in range(n):
        m = rng.uniform(0.0, np.pi / 2, len(rb.HAND_MOTORS))
        q = dict(rb.HOME)
        for j in ("arm_5", "arm_6", "head_pan", "head_tilt"):
            q[j] += float(rng.uniform(-0.08, 0.08))
        q.update(rb.motor_joint_targets(dict(zip(rb.HAND_MOTORS, m, strict=True))))
        rgb = left_eye_at(sim, q)
        t0 = time.perf_counter()
        blob = find_blobs(rgb, [GREEN])["green"]
        v = None if blob is None else hand_vector(rgb, blob.centroid, blob.area)
        seg_s.append(time.perf_counter() - t0)
        if v is not None:
            vectors.append(v)
            motors.append(m)
    assert len(vectors) >= 0.9 * n, f"only {len(vectors)} of {n} frames segmented"
    x, y = np.array(vectors), np.array(motors)
    k = 2 * len(x) // 3
    hm = HandMap().fit(x[:k], y[:k])
    pred = hm.predict(x[k:])
    rmse = np.sqrt(np.mean((pred - y[k:]) ** 2, axis=0))
    base = np.sqrt(np.mean((y[:k].mean(axis=0) - y[k:]) ** 2, axis=0))
    per_motor = ", ".join(f"{m} {e:.3f} (mean {b:.3f})" for m, e, b in zip(rb.HAND_MOTORS, rmse, base, strict=True))
    print(f"\nhand map held-out RMSE [rad]: {per_motor}; overall "
          f"{np.sqrt(np.mean(rmse ** 2)):.3f} vs {np.sqrt(np.mean(base ** 2)):.3f}; "
          f"blob + segmentation + vector {1e3 * np.mean(seg_s):.1f} ms/frame")
    # Seeds 0-5 of this set-up gave overall RMSE 0.61-0.78 of the mean predictor's; m_thumb_close 0.37-0.56,
    # m_index 0.46-0.80, m_fingers 0.44-0.90. The thumb rotation (towards the palm side, under the hand) is not
    # visible from above and is not asserted.
    assert np.sqrt(np.mean(rmse**2)) < 0.85 * np.sqrt(np.mean(base**2))
    i = {m: rb.HAND_MOTORS.index(m) for m in rb.HAND_MOTORS}
    assert rmse[i["m_thumb_close"]] < 0.8 * base[i["m_thumb_close"]]
    for motor in ("m_index", "m_fingers"):
        assert rmse[i[motor]] < base[i[motor]], f"{motor}: held-out RMSE {rmse[i[motor]]:.3f} vs mean"
