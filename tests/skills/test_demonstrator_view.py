"""Seeing the demonstrator (skills/demonstrator_view.py, thesis section 4.3.1): on a drawn person, and on the
rendered gestures scene against the simulator's truth (evaluation only)."""

from __future__ import annotations

import math

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from skills import skin_net  # noqa: E402
from skills.demonstrator_view import DemonstratorPoints, Missing, ViewConfig, observe  # noqa: E402

SKIN = (222, 168, 135)  # the simulator's skin albedo (0.87, 0.66, 0.53) at full light
SHIRT = (71, 76, 102)
CYAN = (0, 255, 255)
S = 100.0  # px/m


def _person(elbow: bool = True, hand: bool = True) -> tuple[np.ndarray, np.ndarray, dict[str, tuple[float, float]]]:
    """A seated demonstrator facing the camera at 100 px/m, drawn as the view's template expects: a 0.51 m wide
    shirt from the shoulder tops to the seat, a head with its neck, the right upper arm down to a cyan elbow and
    the forearm out to a skin hand. Returns RGB, the foreground map and the drawn points."""
    rgb = np.full((240, 320, 3), 90, np.uint8)
    fg = np.zeros((240, 320), np.float32)
    cx, top = 160.0, 70.0  # torso centre column, shoulder top row
    x0, x1 = cx - 0.255 * S, cx + 0.255 * S
    y0, y1 = top, top + 0.70 * S
    cv2.rectangle(rgb, (int(x0), int(y0)), (int(x1), int(y1)), SHIRT, -1)
    cv2.rectangle(fg, (int(x0), int(y0)), (int(x1), int(y1)), 1.0, -1)
    head = (int(cx - 0.11 * S), int(top - 0.30 * S), int(cx + 0.11 * S), int(top))
    cv2.rectangle(rgb, head[:2], head[2:], SKIN, -1)
    cv2.rectangle(fg, head[:2], head[2:], 1.0, -1)
    rs = (cx - 0.20 * S, top + 0.055 * S)  # the right shoulder joint: image left
    el = (rs[0] - 0.10 * S, rs[1] + 0.29 * S)
    hd = (el[0] - 0.05 * S, el[1] + 0.32 * S)
    for a, b in ((rs, el), (el, hd)):
        cv2.line(rgb, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), SHIRT, 6)
        cv2.line(fg, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), 1.0, 6)
    if elbow:
        cv2.circle(rgb, (int(el[0]), int(el[1])), 5, CYAN, -1)
    if hand:
        cv2.circle(rgb, (int(hd[0]), int(hd[1])), 5, SKIN, -1)
        cv2.circle(fg, (int(hd[0]), int(hd[1])), 5, 1.0, -1)
    points = {"rs": rs, "ls": (cx + 0.20 * S, rs[1]), "hip": (cx, top + 0.70 * S), "elbow": el, "hand": hd}
    return rgb, fg, points


@pytest.fixture(scope="module")
def net() -> skin_net.SkinNet:
    rgb, _, pts = _person()
    hand = np.zeros(rgb.shape[:2], bool)
    hand[np.all(rgb == SKIN, axis=2)] = True  # the sample image's skin, selected by hand (section 4.3.1)
    return skin_net.train_skin_net(rgb, hand, seed=0)


def test_the_drawn_demonstrators_points_and_scale(net) -> None:
    rgb, fg, pts = _person()
    obs = observe(rgb, fg, net)
    assert isinstance(obs, DemonstratorPoints), obs
    assert obs.s == pytest.approx(S, rel=0.1)
    got = {"rs": obs.shoulder_right, "ls": obs.shoulder_left, "hip": obs.hip, "elbow": obs.elbow, "hand": obs.hand}
    for name, uv in pts.items():
        assert math.dist(got[name], uv) < 4.0, (name, got[name], uv)
    # the right shoulder is on the image left (the demonstrator faces the camera)
    assert obs.shoulder_right[0] < obs.shoulder_left[0]
    assert obs.arm().shape == (3, 2) and np.allclose(obs.arm()[1], obs.elbow)


def test_no_guessing_without_person_elbow_or_hand(net) -> None:
    rgb, fg, _ = _person()
    assert observe(rgb, np.zeros_like(fg), net) is Missing.NO_PERSON
    rgb, fg, _ = _person(elbow=False)
    assert observe(rgb, fg, net) is Missing.NO_ELBOW
    rgb, fg, _ = _person(hand=False)
    assert observe(rgb, fg, net) is Missing.NO_HAND  # the face is skin too, but it is not near the elbow


def test_the_tracker_bridges_a_frame_without_a_hand(net) -> None:
    tracker = skin_net.HandTracker(skin_net.KalmanConfig(max_missing=2))
    rgb, fg, pts = _person()
    for _ in range(3):
        first = observe(rgb, fg, net, tracker)
        assert isinstance(first, DemonstratorPoints) and not first.hand_predicted
    rgb, fg, _ = _person(hand=False)
    bridged = observe(rgb, fg, net, tracker)
    assert isinstance(bridged, DemonstratorPoints) and bridged.hand_predicted
    assert math.dist(bridged.hand, pts["hand"]) < 4.0
    assert observe(rgb, fg, net, tracker).hand_predicted  # the second miss: still within max_missing
    assert observe(rgb, fg, net, tracker) is Missing.NO_HAND  # the third: the track is lost


@pytest.mark.sim
def test_the_rendered_demonstrator_waving_against_the_truth() -> None:
    """The robot's left eye on the gestures scene: the background learned while the demonstrator is away, the skin
    network trained on one image labelled by chapter 3's skin clustering, then the wave (72 frames) and the 3D VPT
    of the arm (skills.vpt). The points are compared with the demonstrator's joints projected into the eye, the VPT
    with its joints in its own body frame (truth, for evaluation only)."""
    from sim import kinematics
    from sim.body_sim import BodySim, BodySimConfig
    from skills import background, skin, vpt
    from skills.arm_features import up_in_eye

    sim = BodySim(BodySimConfig(scene="gestures", width=320, height=240))
    try:
        d = sim.demonstrator
        d.set_azimuth(180.0, distance=1.6)  # the scene keeps it out of view until called
        chest = d.link_transform("torso")[:3, 3] + np.array([0.0, 0.0, 0.45])
        pan, tilt = kinematics.gaze_angles(chest)
        sim.apply_command("position", ["head_pan", "head_tilt", "eye_left_verge", "eye_right_verge"],
                          [pan, tilt, *kinematics.vergence_angles(chest, (pan, tilt))])
        for _ in range(15):
            sim.step_control()
        d.set_azimuth(180.0, distance=40.0)  # away: the background alone
        model = background.BackgroundModel()
        while not model.ready:
            sim.step_control()
            model.learn(sim.render_eyes()[0][..., :3])
        sim.gesture("wave", 180.0, 1.6)  # back, and waving from now
        sim.step_control()
        rgb = sim.render_eyes()[0][..., :3]
        net = skin_net.train_skin_net(rgb, skin.skin_mask(rgb, skin.fit_skin_model(rgb, seed=0)) > 0, seed=0)
        tracker = skin_net.HandTracker()
        h, w = rgb.shape[:2]
        f = (h / 2) / math.tan(math.radians(60.0) / 2)

        def project(p: np.ndarray) -> np.ndarray:
            q = np.linalg.inv(sim.link_pose("eye_left_cam")) @ np.append(p, 1.0)
            return np.array([w / 2 - f * q[1] / q[0], h / 2 - f * q[2] / q[0]]) - 0.5

        cam = vpt.PinholeCamera(f=f, cx=(w - 1) / 2, cy=(h - 1) / 2)
        q = sim.qpos()
        up = up_in_eye(q["head_pan"], q["head_tilt"], q["eye_left_verge"])  # from proprioception
        t_cam = sim.link_pose("eye_left_cam")  # truth, to check it
        up_truth = t_cam[:3, :3].T @ np.array([0.0, 0.0, 1.0])
        assert np.allclose(up, [-up_truth[1], -up_truth[2], up_truth[0]], atol=1e-3)
        rest = np.array([[0.0, 0.0, 0.0], [0.0, -0.03, -0.31], [0.25, 0.0, -0.40]])  # arm hanging, hand on the lap
        previous = rest

        def rest_distance(m_b: np.ndarray) -> float:
            return float(np.linalg.norm(m_b - rest, axis=1).sum())

        errors: dict[str, list[float]] = {k: [] for k in ("rs", "ls", "elbow", "hand", "wrist")}
        errors_3d: dict[str, list[float]] = {"elbow": [], "wrist": []}
        missing, reasons = 0, {}
        for _ in range(72):  # the wave's 4.8 s, every other tick
            for _ in range(2):
                sim.step_control()
            rgb = sim.render_eyes()[0][..., :3]
            obs = observe(rgb, 1.0 - model.probability(rgb), net, tracker)
            if isinstance(obs, Missing):
                missing += 1
                reasons[obs] = reasons.get(obs, 0) + 1
                continue
            palm = d.palm_transform("r")
            truth = {"rs": d.link_transform("r_shoulder_a")[:3, 3], "ls": d.link_transform("l_shoulder_a")[:3, 3],
                     "elbow": d.link_transform("r_forearm")[:3, 3], "hand": palm[:3, 3] + 0.05 * palm[:3, 0]}
            truth["wrist"] = palm[:3, 3]
            got = {"rs": obs.shoulder_right, "ls": obs.shoulder_left, "elbow": obs.elbow, "hand": obs.hand,
                   "wrist": obs.wrist if obs.wrist is not None else obs.hand}
            for k in errors:
                errors[k].append(float(np.linalg.norm(np.asarray(got[k]) - project(truth[k]))))
            if obs.wrist is None:
                continue
            res = vpt.vpt_3d(obs.arm(to_wrist=True), obs.shoulder_right, obs.shoulder_left, obs.hip,
                             np.array([0.31, 0.28]), 0.40, 0.64, np.array([0.31, 0.28]), s=obs.s, up_cam=up,
                             camera=cam, previous=previous, cost=rest_distance, prior_weight=1.0,
                             in_volume=vpt.WorkingVolume(lo=(-0.15, -np.inf, -np.inf)))
            assert res is not None
            previous = res.points_B
            # the truth in the demonstrator's own body frame (origin its right shoulder, x forward, y left, z up)
            y_b = truth["ls"] - truth["rs"]
            y_b /= np.linalg.norm(y_b)
            z_b = d.link_transform("torso")[:3, 2]
            r_b = np.column_stack([np.cross(y_b, z_b), y_b, z_b])
            for i, k in ((1, "elbow"), (2, "wrist")):
                errors_3d[k].append(float(np.linalg.norm(res.points_B[i] - r_b.T @ (truth[k] - truth["rs"]))))
        assert missing <= 4, (missing, reasons)
        med = {k: float(np.median(v)) for k, v in errors.items()}
        # measured over the wave (every other tick of its 4.8 s): the right shoulder 7.5 px (the raised arm pulls the
        # template's corner), the left 1.4 px, the elbow marker 0.1 px, the wrist 1.3 px, the hand's centroid 7.2 px
        assert med["rs"] < 10.0 and med["ls"] < 3.0, med
        assert med["elbow"] < 1.5 and med["hand"] < 10.0 and med["wrist"] < 3.0, med
        # the 3D VPT under the eye's pinhole, the vertical from the head's angles, continuity from the rest posture:
        # measured medians 9.3 cm (elbow) and 9.6 cm (wrist) over the wave, the right shoulder's error the most of it
        med_3d = {k: float(np.median(v)) for k, v in errors_3d.items()}
        assert len(errors_3d["elbow"]) >= 60 and med_3d["elbow"] < 0.13 and med_3d["wrist"] < 0.13, med_3d
    finally:
        sim.close()


def test_view_config_scales_the_search_radii() -> None:
    c = ViewConfig()
    assert c.scale_range[0] < S < c.scale_range[1]
    assert c.template.margin_below == 0.0  # the seated demonstrator's legs are foreground below the hip
