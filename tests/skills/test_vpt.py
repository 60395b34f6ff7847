"""skills.vpt: the View-Point Transformation (thesis 4.1, eqs. 4.1-4.3) and the imitation metrics (4.2).

A synthetic demonstrator (shoulder width 0.40 m, torso 0.55 m, upper arm 0.31 m, forearm 0.28 m) is posed in B,
placed in front of an orthographic camera (s = 300 px/m) facing it or turned by +-30 deg, and projected.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from skills import vpt
from skills.rotations import rot_x, rot_y, rot_z

S = 300.0  # px/m
L3, L4 = 0.40, 0.55
LA = np.array([0.31, 0.28])  # upper arm, forearm
L_ROBOT = np.array([0.22, 0.20])
TORSO_B = np.array([[0.0, 0.0, 0.0], [0.0, L3, 0.0], [0.0, L3 / 2, -L4]])  # rs, ls, hip


def unit(v: tuple[float, ...]) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    return a / np.linalg.norm(a)


def arm(d_upper: tuple[float, ...], d_fore: tuple[float, ...]) -> np.ndarray:
    elbow = LA[0] * unit(d_upper)
    return np.array([np.zeros(3), elbow, elbow + LA[1] * unit(d_fore)])


# right-arm postures in B, the hand in front of the body
POSTURES = {
    "reach": arm((0.7, -0.2, -0.6), (0.8, 0.3, 0.1)),
    "point_up": arm((0.6, -0.3, -0.5), (0.6, 0.4, 0.7)),
    "across": arm((0.5, 0.2, -0.8), (0.6, 0.7, 0.2)),
}
YAWS = (0.0, 30.0, -30.0)


def pose(yaw: float = 0.0, tilt: float = 0.0, roll: float = 0.0, depth: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """R_cam_B = Rz(roll) Ry(yaw) Rx(tilt) R_FACING (camera axes, degrees) and the right shoulder's position."""
    r = rot_z(math.radians(roll)) @ rot_y(math.radians(yaw)) @ rot_x(math.radians(tilt)) @ vpt.R_FACING
    return r, np.array([-0.1, -0.2, depth])


def scene(posture: str, yaw: float = 0.0, tilt: float = 0.0, roll: float = 0.0, depth: float = 0.0) -> dict:
    r, t = pose(yaw, tilt, roll, depth)
    arm_cam = POSTURES[posture] @ r.T + t
    torso_cam = TORSO_B @ r.T + t
    return {"R": r, "t": t, "arm_B": POSTURES[posture], "arm_cam": arm_cam, "torso_cam": torso_cam,
            "m_arm": vpt.project_orthographic(arm_cam, S), "m_torso": vpt.project_orthographic(torso_cam, S)}


def depth_signs(z: np.ndarray) -> tuple[int, ...]:
    return tuple(1 if d > -1e-9 else -1 for d in np.diff(z))


def torso_signs(torso_cam: np.ndarray) -> tuple[int, int]:
    mid = 0.5 * (torso_cam[0, 2] + torso_cam[1, 2])
    a, b = torso_cam[1, 2] - torso_cam[0, 2], torso_cam[2, 2] - mid
    return (1 if a > -1e-9 else -1, 1 if b > -1e-9 else -1)


def run_vpt(sc: dict, **kw: object) -> vpt.Vpt3DResult | None:
    return vpt.vpt_3d(sc["m_arm"], *sc["m_torso"], LA, L3, L4, L_ROBOT, **{"s": S, **kw})


# ----------------------------------------------------------------------------------------------------------------
# eq. 4.1, eq. 4.2
# ----------------------------------------------------------------------------------------------------------------


def test_project_orthographic_is_eq_4_1() -> None:
    assert np.allclose(vpt.project_orthographic(np.array([0.1, -0.2, 5.0]), S), [30.0, -60.0])
    batch = vpt.project_orthographic(np.ones((4, 2, 3)), 2.0)
    assert batch.shape == (4, 2, 2) and np.all(batch == 2.0)
    with pytest.raises(ValueError):
        vpt.project_orthographic(np.ones((3, 2)), S)


def test_scale_lower_bound_is_below_the_true_scale_and_tight_for_a_fronto_parallel_link() -> None:
    def bound(sc: dict) -> float:
        m, mt = sc["m_arm"], sc["m_torso"]
        l_img = [*np.linalg.norm(np.diff(m, axis=0), axis=1), np.linalg.norm(mt[1] - mt[0]),
                 np.linalg.norm(mt[2] - 0.5 * (mt[0] + mt[1]))]
        return vpt.scale_lower_bound(np.array(l_img), np.array([*LA, L3, L4]))

    # facing and upright: the shoulder line is fronto-parallel, so the bound is the true scale
    assert bound(scene("reach")) == pytest.approx(S, rel=1e-12)
    # turned and leaning: no link is fronto-parallel, the bound is strictly below
    turned = bound(scene("reach", yaw=30.0, tilt=20.0))
    assert turned < S - 1.0
    # ... and tight again as soon as one link is: an upper arm in the image plane
    elbow = LA[0] * np.array([math.cos(0.4), math.sin(0.4), 0.0])
    m = vpt.project_orthographic(np.array([np.zeros(3), elbow, elbow + LA[1] * unit((0.3, 0.2, -0.9))]), S)
    l_img = np.linalg.norm(np.diff(m, axis=0), axis=1)
    assert l_img[1] < S * LA[1] - 1.0  # the forearm is foreshortened
    assert vpt.scale_lower_bound(l_img, LA) == pytest.approx(S, rel=1e-12)
    with pytest.raises(ValueError):
        vpt.scale_lower_bound(np.array([1.0, 2.0]), np.array([1.0, 0.0]))
    with pytest.raises(ValueError):
        vpt.scale_lower_bound(np.array([1.0]), np.array([1.0, 2.0]))


def test_link_depth_is_eq_4_1_with_clipping_and_residual() -> None:
    a = math.radians(40.0)
    dz, res = vpt.link_depth(S * 0.31 * math.cos(a), 0.31, S)
    assert float(dz) == pytest.approx(0.31 * math.sin(a), rel=1e-12) and float(res) == 0.0
    dz, res = vpt.link_depth(S * 0.31 + 3.0, 0.31, S)  # seen 3 px too long
    assert float(dz) == 0.0 and float(res) == pytest.approx(3.0 / S)
    dz, res = vpt.link_depth(np.array([0.0, S * 0.2, S * 0.3]), 0.3, S)
    assert dz.shape == (3,) and np.allclose(dz, [0.3, math.sqrt(0.3**2 - 0.2**2), 0.0]) and np.all(res == 0.0)
    # the fronto-parallel ill-conditioning stated in the module docstring: 1 px short gives sqrt(2 L / s) of depth
    dz, _ = vpt.link_depth(S * 0.3 - 1.0, 0.3, S)
    assert float(dz) == pytest.approx(math.sqrt(2 * 0.3 / S), rel=0.01) and float(dz) > 0.04
    with pytest.raises(ValueError):
        vpt.link_depth(1.0, 1.0, 0.0)


# ----------------------------------------------------------------------------------------------------------------
# Reconstruction
# ----------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("posture", sorted(POSTURES))
@pytest.mark.parametrize("yaw", YAWS)
def test_reconstruct_chain_with_the_true_signs_recovers_the_arm_up_to_depth(posture: str, yaw: float) -> None:
    sc = scene(posture, yaw=yaw, tilt=10.0, depth=2.0)
    signs = depth_signs(sc["arm_cam"][:, 2])
    rec = vpt.reconstruct_chain(sc["m_arm"], LA, S, signs)
    assert rec[0, 2] == 0.0
    assert np.allclose(rec - rec[0], sc["arm_cam"] - sc["arm_cam"][0], atol=1e-12)
    assert np.allclose(vpt.reconstruct_chain(sc["m_arm"], LA, S, signs, z0=2.0), sc["arm_cam"], atol=1e-12)
    flipped = vpt.reconstruct_chain(sc["m_arm"], LA, S, tuple(-x for x in signs))
    assert not np.allclose(flipped, rec, atol=1e-3)
    assert np.allclose(vpt.project_orthographic(flipped, S), sc["m_arm"])  # the ambiguity: the same image


def test_reconstruct_chain_handles_longer_chains_and_rejects_bad_signs() -> None:
    rng = np.random.default_rng(3)
    chain = np.cumsum(rng.normal(size=(5, 3)), axis=0)
    L = np.linalg.norm(np.diff(chain, axis=0), axis=1)
    rec = vpt.reconstruct_chain(vpt.project_orthographic(chain, S), L, S, depth_signs(chain[:, 2]))
    assert np.allclose(rec - rec[0], chain - chain[0], atol=1e-9)
    m = vpt.project_orthographic(chain, S)
    for bad in [(1, 1, 0, 1), (1, 1, 1), (1, 1, 1, 2)]:
        with pytest.raises(ValueError):
            vpt.reconstruct_chain(m, L, S, bad)
    with pytest.raises(ValueError):
        vpt.reconstruct_chain(m, L[:-1], S, (1, 1, 1))


@pytest.mark.parametrize("yaw", YAWS)
@pytest.mark.parametrize("tilt", [0.0, 20.0, -15.0])
def test_reconstruct_torso_with_the_true_signs_recovers_the_torso(yaw: float, tilt: float) -> None:
    sc = scene("reach", yaw=yaw, tilt=tilt, roll=5.0)
    rec = vpt.reconstruct_torso(*sc["m_torso"], L3, L4, S, torso_signs(sc["torso_cam"]))
    assert np.allclose(rec, sc["torso_cam"], atol=1e-12)


# ----------------------------------------------------------------------------------------------------------------
# T: the body frame, the thesis' angles
# ----------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("yaw", YAWS)
@pytest.mark.parametrize("tilt", [0.0, 20.0])
def test_body_frame_of_the_true_torso_is_the_true_pose_and_postures_round_trip(yaw: float, tilt: float) -> None:
    sc = scene("across", yaw=yaw, tilt=tilt, roll=-8.0, depth=1.5)
    r, t = vpt.body_frame(*sc["torso_cam"])
    assert np.allclose(r, sc["R"], atol=1e-12) and np.allclose(t, sc["t"], atol=1e-12)
    assert np.allclose(r.T @ r, np.eye(3), atol=1e-12) and np.linalg.det(r) == pytest.approx(1.0)
    assert np.allclose(vpt.to_body(sc["arm_cam"], r, t), sc["arm_B"], atol=1e-12)
    assert np.allclose(vpt.to_body(sc["torso_cam"], r, t), TORSO_B, atol=1e-12)
    # the body's own torso gives the identity
    r0, t0 = vpt.body_frame(*TORSO_B)
    assert np.allclose(r0, np.eye(3)) and np.allclose(t0, 0.0)


def test_body_frame_of_a_facing_person_is_r_facing_and_degenerate_torsos_raise() -> None:
    r, _ = vpt.body_frame(*scene("reach")["torso_cam"])
    assert np.allclose(r, vpt.R_FACING)
    assert r[2, 0] == pytest.approx(-1.0)  # body x points at the camera
    with pytest.raises(ValueError):
        vpt.body_frame(np.zeros(3), np.zeros(3), np.array([0.0, 1.0, 0.0]))
    with pytest.raises(ValueError):
        vpt.body_frame(np.zeros(3), np.array([1.0, 0.0, 0.0]), np.array([3.0, 0.0, 0.0]))


@pytest.mark.parametrize(("roll", "yaw", "tilt"), [(0.0, 0.0, 0.0), (0.0, 30.0, 0.0), (0.0, -30.0, 0.0),
                                                   (0.0, 0.0, 20.0), (10.0, 30.0, 20.0), (-7.0, -30.0, -25.0),
                                                   (25.0, 50.0, 35.0)])
def test_thesis_angles_agree_with_the_body_frame(roll: float, yaw: float, tilt: float) -> None:
    sc = scene("reach", yaw=yaw, tilt=tilt, roll=roll)
    phi, theta, psi = vpt.thesis_angles(*sc["m_torso"], L3, L4, S)
    # against the generating rotation: phi exact, theta = |yaw|, sin psi = |sin tilt cos yaw| (not an Euler triple)
    assert phi == pytest.approx(math.radians(roll), abs=1e-12)
    assert theta == pytest.approx(abs(math.radians(yaw)), abs=1e-9)
    assert math.sin(psi) == pytest.approx(abs(math.sin(math.radians(tilt)) * math.cos(math.radians(yaw))), abs=1e-9)
    # against body_frame's rotation of the torso reconstructed with the true signs
    r, _ = vpt.body_frame(*vpt.reconstruct_torso(*sc["m_torso"], L3, L4, S, torso_signs(sc["torso_cam"])))
    assert phi == pytest.approx(math.atan2(r[1, 1], r[0, 1]), abs=1e-12)
    assert theta == pytest.approx(math.asin(abs(r[2, 1])), abs=1e-7)
    assert psi == pytest.approx(math.asin(abs(r[2, 2])), abs=1e-7)


def test_thesis_angles_cannot_see_the_sign_of_the_turn_and_clip_noise() -> None:
    plus = vpt.thesis_angles(*scene("reach", yaw=30.0, tilt=20.0)["m_torso"], L3, L4, S)
    minus = vpt.thesis_angles(*scene("reach", yaw=-30.0, tilt=-20.0)["m_torso"], L3, L4, S)
    assert plus[1] > 0.5 and np.allclose(plus, minus, atol=1e-12)
    # shoulders seen longer than s L3 (noise): theta clipped to 0, not a NaN
    mt = scene("reach")["m_torso"]
    assert vpt.thesis_angles(mt[0], mt[1] + [2.0, 0.0], mt[2], L3, L4, S)[1] == 0.0


# ----------------------------------------------------------------------------------------------------------------
# Resolving the signs: the working volume
# ----------------------------------------------------------------------------------------------------------------


def test_working_volume_is_an_inclusive_frozen_box() -> None:
    assert vpt.IN_FRONT(np.array([[0.0, 0.0, 0.0], [0.3, -0.2, -0.5]]))
    assert not vpt.IN_FRONT(np.array([[0.0, 0.0, 0.0], [-0.1, 0.0, 0.0]]))
    box = vpt.WorkingVolume(lo=(0.0, -1.0, -1.0), hi=(1.0, 1.0, 1.0))
    assert box(np.array([1.0, 1.0, -1.0])) and not box(np.array([1.0, 1.0, 1.01]))
    with pytest.raises(dataclasses.FrozenInstanceError):
        box.lo = (0.0, 0.0, 0.0)  # type: ignore[misc]
    with pytest.raises(ValueError):
        vpt.WorkingVolume(lo=(1.0, 0.0, 0.0), hi=(0.0, 1.0, 1.0))


@pytest.mark.parametrize("posture", sorted(POSTURES))
@pytest.mark.parametrize("yaw", YAWS)
@pytest.mark.parametrize("tilt", [0.0, 20.0])
def test_choose_signs_recovers_the_true_posture_noise_free(posture: str, yaw: float, tilt: float) -> None:
    sc = scene(posture, yaw=yaw, tilt=tilt)
    got = vpt.choose_signs(sc["m_arm"], LA, S, sc["R"], sc["t"], vpt.IN_FRONT)
    assert got is not None
    signs, m_b = got
    assert signs == depth_signs(sc["arm_cam"][:, 2])
    assert np.max(np.linalg.norm(m_b - sc["arm_B"], axis=1)) < 1e-9


@pytest.mark.parametrize("posture", ["reach", "point_up"])
@pytest.mark.parametrize("yaw", YAWS)
def test_choose_signs_with_one_pixel_of_noise_stays_within_two_centimetres(posture: str, yaw: float) -> None:
    sc = scene(posture, yaw=yaw)
    rng = np.random.default_rng(11)
    errors = []
    for _ in range(40):
        m = sc["m_arm"] + rng.normal(0.0, 1.0, size=sc["m_arm"].shape)
        t = sc["t"] + np.append(m[0] - sc["m_arm"][0], 0.0) / S  # B's origin at the shoulder as seen
        got = vpt.choose_signs(m, LA, S, sc["R"], t)
        assert got is not None
        errors.append(np.max(np.linalg.norm(got[1] - sc["arm_B"], axis=1)))
    assert np.mean(errors) < 0.02, f"mean worst-joint error {np.mean(errors):.4f} m"
    assert np.median(errors) < 0.015


def _admissible(sc: dict) -> list[tuple[tuple[int, ...], np.ndarray]]:
    out = []
    for signs in itertools.product((1, -1), repeat=2):
        m_b = vpt.to_body(vpt.reconstruct_chain(sc["m_arm"], LA, S, signs), sc["R"], sc["t"])
        if vpt.IN_FRONT(m_b):
            out.append((signs, m_b))
    return out


def test_choose_signs_prefers_the_previous_posture_then_the_cost() -> None:
    sc = scene("reach", tilt=20.0)
    cands = _admissible(sc)
    truth = depth_signs(sc["arm_cam"][:, 2])
    others = [c for c in cands if c[0] != truth]
    assert len(cands) >= 2 and others  # the volume alone leaves a choice here
    alt_signs, alt_b = others[0]
    assert vpt.choose_signs(sc["m_arm"], LA, S, sc["R"], sc["t"], previous=alt_b + 0.01)[0] == alt_signs
    assert vpt.choose_signs(sc["m_arm"], LA, S, sc["R"], sc["t"], previous=sc["arm_B"] - 0.01)[0] == truth
    # without a previous posture: the smallest cost, by default the arm farthest in front (here, the truth)
    assert vpt.choose_signs(sc["m_arm"], LA, S, sc["R"], sc["t"])[0] == truth
    backward = vpt.choose_signs(sc["m_arm"], LA, S, sc["R"], sc["t"], cost=lambda p: -vpt.front_cost(p))
    assert backward[0] == min(cands, key=lambda c: -vpt.front_cost(c[1]))[0] != truth


def test_choose_signs_returns_none_when_nothing_fits_the_volume() -> None:
    sc = scene("reach", yaw=30.0)
    slab = vpt.WorkingVolume(lo=(-0.05, -math.inf, -math.inf), hi=(0.05, math.inf, math.inf))
    assert vpt.choose_signs(sc["m_arm"], LA, S, sc["R"], sc["t"], slab) is None
    assert vpt.choose_signs(sc["m_arm"], LA, S, sc["R"], sc["t"], lambda p: False) is None
    assert run_vpt(sc, in_volume=slab) is None


# ----------------------------------------------------------------------------------------------------------------
# Bodies of different sizes
# ----------------------------------------------------------------------------------------------------------------


def test_retarget_keeps_directions_and_sets_the_robots_lengths() -> None:
    rng = np.random.default_rng(5)
    m_b = np.vstack([np.zeros(3), np.cumsum(rng.normal(size=(3, 3)), axis=0)]) + 0.3  # root off the origin
    L = np.array([0.2, 0.15, 0.1])
    out = vpt.retarget(m_b, L)
    assert np.allclose(out[0], 0.0)
    d_in, d_out = np.diff(m_b, axis=0), np.diff(out, axis=0)
    assert np.allclose(np.linalg.norm(d_out, axis=1), L)
    assert np.allclose(d_out / L[:, None], d_in / np.linalg.norm(d_in, axis=1)[:, None])
    # one ratio for every link: the posture is scaled about the shoulder
    ratios = vpt.link_ratios(LA, 0.7 * LA)
    assert np.allclose(ratios, 0.7)
    assert np.allclose(vpt.retarget(POSTURES["reach"], LA * ratios), 0.7 * POSTURES["reach"])
    with pytest.raises(ValueError):
        vpt.retarget(np.zeros((3, 3)), LA)
    with pytest.raises(ValueError):
        vpt.link_ratios(LA, np.array([0.1]))


# ----------------------------------------------------------------------------------------------------------------
# The 3D VPT
# ----------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("posture", sorted(POSTURES))
@pytest.mark.parametrize("yaw", YAWS)
@pytest.mark.parametrize("tilt", [0.0, 20.0])
def test_vpt_3d_with_the_torso_signs_recovers_and_retargets_the_posture(posture: str, yaw: float,
                                                                         tilt: float) -> None:
    sc = scene(posture, yaw=yaw, tilt=tilt, roll=4.0)
    res = run_vpt(sc, torso_signs=torso_signs(sc["torso_cam"]))
    assert res is not None
    assert res.s == S and res.residual == pytest.approx(0.0, abs=1e-9)
    assert res.signs == depth_signs(sc["arm_cam"][:, 2])
    assert np.allclose(res.R_cam_B, sc["R"], atol=1e-9)
    assert np.max(np.linalg.norm(res.points_B - sc["arm_B"], axis=1)) < 1e-9
    assert np.allclose(np.linalg.norm(np.diff(res.points_robot, axis=0), axis=1), L_ROBOT)
    assert np.allclose(vpt.retarget(sc["arm_B"], L_ROBOT), res.points_robot, atol=1e-9)


@pytest.mark.parametrize("posture", sorted(POSTURES))
@pytest.mark.parametrize("tilt", [0.0, 20.0])
def test_vpt_3d_by_default_recovers_a_demonstrator_facing_the_camera(posture: str, tilt: float) -> None:
    sc = scene(posture, tilt=tilt)
    res = run_vpt(sc)
    assert res is not None
    assert np.max(np.linalg.norm(res.points_B - sc["arm_B"], axis=1)) < 1e-9
    assert res.torso_signs == torso_signs(sc["torso_cam"])


def test_vpt_3d_cannot_see_the_turns_sign_and_previous_resolves_it() -> None:
    sc = scene("across", yaw=30.0)
    truth = run_vpt(sc, torso_signs=torso_signs(sc["torso_cam"]))
    mirror = run_vpt(sc, torso_signs=(-truth.torso_signs[0], truth.torso_signs[1]))
    assert truth is not None and mirror is not None
    # both explain the image exactly ...
    for r in (truth, mirror):
        assert np.allclose(vpt.project_orthographic(r.points_cam, S), sc["m_arm"])
        assert np.allclose(vpt.project_orthographic(r.torso_cam, S), sc["m_torso"])
    # ... with torsos turned the other way (a 60 deg turn apart about the vertical)
    rel = truth.R_cam_B.T @ mirror.R_cam_B
    assert math.degrees(math.acos((np.trace(rel) - 1) / 2)) == pytest.approx(60.0, abs=1e-6)
    default = run_vpt(sc)
    assert default.n_candidates >= 2
    # the documented preference (arm farthest in front) picks the mirror turn here; continuity picks the truth
    assert default.torso_signs == mirror.torso_signs
    again = run_vpt(sc, previous=truth)
    assert again.torso_signs == truth.torso_signs
    assert np.max(np.linalg.norm(again.points_B - sc["arm_B"], axis=1)) < 1e-9


def test_the_working_volume_rejects_the_whole_scene_depth_reflection() -> None:
    sc = scene("reach", yaw=-30.0, tilt=20.0)
    ts, signs = torso_signs(sc["torso_cam"]), depth_signs(sc["arm_cam"][:, 2])
    torso = vpt.reconstruct_torso(*sc["m_torso"], L3, L4, S, tuple(-x for x in ts))
    r, t = vpt.body_frame(*torso)
    assert r[2, 0] < 0.0  # the reflected torso faces the camera too: the facing test cannot reject it
    reflected = vpt.to_body(vpt.reconstruct_chain(sc["m_arm"], LA, S, tuple(-x for x in signs)), r, t)
    assert np.allclose(reflected[:, 1:], sc["arm_B"][:, 1:], atol=1e-9)  # same y, z ...
    assert np.allclose(reflected[:, 0], -sc["arm_B"][:, 0], atol=1e-9)  # ... and x mirrored: behind the body
    assert not vpt.IN_FRONT(reflected)


def test_vpt_3d_rejects_a_person_seen_from_behind() -> None:
    sc = scene("reach", yaw=180.0)
    assert sc["m_torso"][1, 0] < sc["m_torso"][0, 0]  # the left shoulder on the image's left
    assert run_vpt(sc, in_volume=lambda p: True) is None


def test_vpt_3d_without_a_scale_uses_the_eq_4_2_bound() -> None:
    sc = scene("point_up")  # facing: the shoulders are fronto-parallel, the bound is exact
    res = run_vpt(sc, s=None)
    assert res.s == pytest.approx(S, rel=1e-12)
    assert np.max(np.linalg.norm(res.points_B - sc["arm_B"], axis=1)) < 1e-9
    sc = scene("point_up", yaw=30.0, tilt=20.0)  # no fronto-parallel link: a smaller s, a stretched posture
    res = run_vpt(sc, s=None, torso_signs=torso_signs(sc["torso_cam"]))
    assert res is not None and res.s < S - 1.0 and res.residual == pytest.approx(0.0, abs=1e-12)
    assert np.max(np.linalg.norm(res.points_B - sc["arm_B"], axis=1)) > 0.01
    # a scale below the bound: a link longer than its length, clipped and reported
    res = run_vpt(scene("point_up"), s=0.9 * S)
    assert res is not None and res.residual > 0.01


def test_vpt_3d_with_one_pixel_of_noise_and_continuity() -> None:
    sc = scene("reach", yaw=30.0, tilt=20.0)
    truth = run_vpt(sc, torso_signs=torso_signs(sc["torso_cam"]))
    rng = np.random.default_rng(2)
    errors = []
    for _ in range(30):
        noisy = {**sc, "m_arm": sc["m_arm"] + rng.normal(0.0, 1.0, (3, 2)),
                 "m_torso": sc["m_torso"] + rng.normal(0.0, 1.0, (3, 2))}
        noisy["m_arm"][0] = noisy["m_torso"][0]
        res = run_vpt(noisy, previous=truth)
        assert res is not None and res.torso_signs == truth.torso_signs
        errors.append(np.max(np.linalg.norm(res.points_B - sc["arm_B"], axis=1)))
    assert np.median(errors) < 0.03, f"median worst-joint error {np.median(errors):.4f} m"


# ----------------------------------------------------------------------------------------------------------------
# The 2D VPT and the metrics
# ----------------------------------------------------------------------------------------------------------------


def test_vpt_2d_is_eq_4_3() -> None:
    ms = np.array([100.0, 50.0])
    m = np.array([[130.0, 20.0], [90.0, 80.0]])
    assert np.allclose(vpt.vpt_2d(m, ms), [[-30.0, -30.0], [10.0, 30.0]])  # u flipped, v kept
    assert np.allclose(vpt.vpt_2d(m, ms, mirror=False), m - ms)
    assert np.allclose(vpt.vpt_2d(m, ms, mirror=False, scale=0.5), 0.5 * (m - ms))
    assert np.allclose(vpt.vpt_2d(ms, ms), 0.0)  # the shoulder goes to the origin
    traj = np.arange(24.0).reshape(4, 3, 2)
    out = vpt.vpt_2d(traj, ms)
    assert out.shape == (4, 3, 2) and np.allclose(out[..., 0], -(traj[..., 0] - ms[0]))
    with pytest.raises(ValueError):
        vpt.vpt_2d(np.ones((3, 3)), ms)


def test_the_identity_2d_vpt_matches_the_3d_vpt_for_a_demonstrator_facing_the_camera() -> None:
    # "at the image level both the 2D and 3D VPTs have the same result"
    sc = scene("point_up")
    res = run_vpt(sc)
    seen_from_front = vpt.project_orthographic(res.points_B @ vpt.R_FACING.T, S)
    assert np.allclose(vpt.vpt_2d(sc["m_arm"], sc["m_torso"][0], mirror=False), seen_from_front)


def test_imitation_metric_is_the_integral_of_the_summed_distances() -> None:
    rng = np.random.default_rng(0)
    ego = rng.normal(size=(51, 3, 2))
    dt = 0.02  # 1 s
    assert vpt.imitation_metric(ego, ego, dt) == 0.0
    # a constant 5 px offset on each of K = 3 points for 1 s: 5 * 3 * 1
    assert vpt.imitation_metric(ego + [3.0, 4.0], ego, dt) == pytest.approx(15.0, rel=1e-12)
    # a linearly growing offset (trapezoid exact): 3 points * int_0^1 2t dt = 3
    t = np.arange(51) * dt
    ramp = ego + (2.0 * t)[:, None, None] * np.array([0.0, 1.0])
    assert vpt.imitation_metric(ramp, ego, dt) == pytest.approx(3.0, rel=1e-12)
    # 3D points and (T, D) input
    assert vpt.imitation_metric(np.ones((11, 3)), np.zeros((11, 3)), 0.1) == pytest.approx(math.sqrt(3.0))
    assert vpt.imitation_metric(np.ones((1, 2, 2)), np.zeros((1, 2, 2)), 0.1) == 0.0
    with pytest.raises(ValueError):
        vpt.imitation_metric(ego, ego[:-1], dt)
    with pytest.raises(ValueError):
        vpt.imitation_metric(ego, ego, 0.0)


# ----------------------------------------------------------------------------------------------------------------
# the pinhole form: the robot's own eye, an upright demonstrator
# ----------------------------------------------------------------------------------------------------------------

CAM = vpt.PinholeCamera(f=208.0, cx=159.5, cy=119.5)  # a 320 x 240 eye, 60 deg vertical field of view


def pinhole_scene(posture: str, yaw: float = 0.0, look_down: float = 12.0, distance: float = 1.9) -> dict:
    """The demonstrator upright at ``distance`` in front of an eye that looks down by ``look_down`` degrees (the
    camera's x axis horizontal): the world's vertical in camera coordinates is ``up_cam``."""
    tilt = math.radians(look_down)
    up_cam = np.array([0.0, -math.cos(tilt), -math.sin(tilt)])
    # B's axes in the camera: x_B towards the camera (turned by yaw about the vertical), y_B the shoulder line
    fwd = np.array([0.0, math.sin(tilt), -math.cos(tilt)])  # horizontal (orthogonal to up_cam), towards the eye
    right = np.array([1.0, 0.0, 0.0])
    c, s_ = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    x_b = c * fwd + s_ * right
    y_b = np.cross(up_cam, x_b)
    r = np.column_stack([x_b, y_b, up_cam])
    assert np.allclose(r.T @ r, np.eye(3)) and np.linalg.det(r) > 0
    t = np.array([-0.2, 0.05, distance])
    arm_cam, torso_cam = POSTURES[posture] @ r.T + t, TORSO_B @ r.T + t
    return {"R": r, "t": t, "up": up_cam, "arm_B": POSTURES[posture], "arm_cam": arm_cam, "torso_cam": torso_cam,
            "m_arm": CAM.project(arm_cam), "m_torso": CAM.project(torso_cam)}


def test_pinhole_camera_rays_and_projection_invert() -> None:
    M = np.array([[0.1, -0.2, 2.0], [-0.3, 0.4, 1.5]])
    m = CAM.project(M)
    assert np.allclose(CAM.ray(m) * M[:, 2:3], M)
    assert np.allclose(CAM.project(np.array([0.0, 0.0, 3.0])), [CAM.cx, CAM.cy])


@pytest.mark.parametrize("posture", sorted(POSTURES))
def test_reconstruct_chain_pinhole_with_the_true_signs_is_exact(posture: str) -> None:
    sc = pinhole_scene(posture, yaw=20.0)
    # the signs pick a root on each ray (+1 the farther): exactly one choice is the true arm
    exact = []
    for signs in itertools.product((1, -1), repeat=2):
        rec = vpt.reconstruct_chain_pinhole(sc["m_arm"], LA, sc["arm_cam"][0], signs, CAM)
        if rec is not None and np.allclose(rec[0], sc["arm_cam"], atol=1e-9):
            exact.append((signs, rec))
    assert len(exact) == 1
    signs, (pts, short) = exact[0]
    assert short == pytest.approx(0.0, abs=1e-12)
    # the other root of the last link: the same pixel, the same length, another depth
    flipped = (*signs[:-1], -signs[-1])
    other = vpt.reconstruct_chain_pinhole(sc["m_arm"], LA, sc["arm_cam"][0], flipped, CAM)
    assert other is not None
    assert np.allclose(CAM.project(other[0]), sc["m_arm"])
    assert np.allclose(np.linalg.norm(np.diff(other[0], axis=0), axis=1), LA)
    assert abs(other[0][-1, 2] - pts[-1, 2]) > 0.01


def test_torso_depth_from_the_torso_height_under_the_pinhole() -> None:
    for yaw, look_down, distance in ((0.0, 12.0, 1.9), (25.0, 5.0, 2.4), (-20.0, 20.0, 1.4)):
        sc = pinhole_scene("reach", yaw, look_down, distance)
        m_rs, m_ls, m_hip = sc["m_torso"]
        z = vpt.torso_depth(m_rs, m_ls, m_hip, L4, sc["up"], CAM)
        mid_depth = 0.5 * (sc["torso_cam"][0, 2] + sc["torso_cam"][1, 2])
        assert z == pytest.approx(mid_depth, rel=0.02)  # exact for a person facing the eye; a turn: the midpoint


@pytest.mark.parametrize("posture", sorted(POSTURES))
def test_the_pinhole_vpt_recovers_the_posture_where_orthography_does_not(posture: str) -> None:
    sc = pinhole_scene(posture)
    m_rs, m_ls, m_hip = sc["m_torso"]
    s_template = CAM.f / sc["t"][2]
    res = vpt.vpt_3d(sc["m_arm"], m_rs, m_ls, m_hip, LA, L3, L4, L_ROBOT, s=s_template, up_cam=sc["up"],
                     camera=CAM, previous=sc["arm_B"])
    assert res is not None
    assert np.abs(res.points_B - sc["arm_B"]).max() < 0.005
    assert np.allclose(np.linalg.norm(np.diff(res.points_robot, axis=0), axis=1), L_ROBOT)
    ortho = vpt.vpt_3d(sc["m_arm"], m_rs, m_ls, m_hip, LA, L3, L4, L_ROBOT, s=s_template, up_cam=sc["up"],
                       previous=sc["arm_B"])
    assert ortho is None or np.abs(ortho.points_B - sc["arm_B"]).max() > 0.03  # perspective read as depth


def test_the_pinhole_vpt_needs_the_vertical() -> None:
    sc = pinhole_scene("reach")
    with pytest.raises(ValueError, match="up_cam"):
        vpt.vpt_3d(sc["m_arm"], *sc["m_torso"], LA, L3, L4, L_ROBOT, s=100.0, camera=CAM)


def test_the_prior_weight_lets_a_prior_posture_outweigh_continuity() -> None:
    sc = pinhole_scene("reach")
    m_rs, m_ls, m_hip = sc["m_torso"]
    kw = dict(s=CAM.f / sc["t"][2], up_cam=sc["up"], camera=CAM,
              in_volume=vpt.WorkingVolume(lo=(-1.0, -np.inf, -np.inf)))
    true = vpt.vpt_3d(sc["m_arm"], m_rs, m_ls, m_hip, LA, L3, L4, L_ROBOT, previous=sc["arm_B"], **kw)
    assert true is not None and true.n_candidates > 1
    # the same image on another depth branch: continuity from it keeps it, a strong prior on the truth does not
    wrong_signs = tuple(-x for x in true.signs)
    wrong = vpt.reconstruct_chain_pinhole(sc["m_arm"], LA, true.points_cam[0], wrong_signs, CAM)
    assert wrong is not None
    wrong_B = vpt.to_body(wrong[0], true.R_cam_B, true.t_cam_B)
    assert np.abs(wrong_B - sc["arm_B"]).max() > 0.05

    def to_truth(M: np.ndarray) -> float:
        return float(np.linalg.norm(M - sc["arm_B"], axis=1).sum())

    kept = vpt.vpt_3d(sc["m_arm"], m_rs, m_ls, m_hip, LA, L3, L4, L_ROBOT, previous=wrong_B, cost=to_truth, **kw)
    assert np.abs(kept.points_B - wrong_B).max() < 0.02
    pulled = vpt.vpt_3d(sc["m_arm"], m_rs, m_ls, m_hip, LA, L3, L4, L_ROBOT, previous=wrong_B, cost=to_truth,
                        prior_weight=10.0, **kw)
    assert np.abs(pulled.points_B - sc["arm_B"]).max() < 0.005
