"""Arm SMMs of Lopes 2006 section 2.1 on a synthetic 4-joint 3-D arm with known forward kinematics.

Arm (shoulder at the origin, metres): ``R_s = Rz(q1) Ry(q2)``, elbow ``= R_s [L2, 0, 0]``, wrist ``= elbow +
R_s Rx(q3) Ry(q4) [L1, 0, 0]`` (q1 pan, q2 elevation, q3 upper-arm rotation, q4 elbow flexion; the thesis'
theta_1..4). Features are the stereo 3-D positions of shoulder, elbow and wrist.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from skills.arm_smm import (
    FreeElbowSMM,
    SequentialSMM,
    arm_features,
    choose_free_angle,
    hand_features,
    shoulder_compensated_transform,
)
from skills.rotations import rot_x, rot_y, rot_z

L2, L1 = 0.30, 0.25  # upper arm, forearm (m)
LO = np.radians([-60.0, -60.0, -45.0, 20.0])
HI = np.radians([60.0, 60.0, 45.0, 100.0])


def fk(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joints ``(N, 4)`` rad -> shoulder, elbow, wrist ``(N, 3)`` each (m)."""
    rs = rot_z(q[:, 0]) @ rot_y(q[:, 1])
    elbow = rs @ np.array([L2, 0.0, 0.0])
    wrist = elbow + (rs @ rot_x(q[:, 2]) @ rot_y(q[:, 3])) @ np.array([L1, 0.0, 0.0])
    return np.zeros_like(elbow), elbow, wrist


def sample(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(LO, HI, (n, 4))


@pytest.fixture(scope="module")
def data() -> dict[str, np.ndarray]:
    q_tr, q_te = sample(2000, 1), sample(500, 2)
    return {"q_tr": q_tr, "q_te": q_te, "f_tr": arm_features(*fk(q_tr)), "f_te": arm_features(*fk(q_te))}


@pytest.fixture(scope="module")
def full(data: dict[str, np.ndarray]) -> SequentialSMM:
    return SequentialSMM(4, hidden=5, seed=0).fit(data["f_tr"], data["q_tr"])


def test_full_arm_heldout_mse(full: SequentialSMM, data: dict[str, np.ndarray]) -> None:
    mse = full.mse_per_joint(data["f_te"], data["q_te"])
    print("full-arm held-out MSE (deg^2):", np.round(mse, 3))
    assert mse.shape == (4,)
    # Table 2.1: 3.6e-2, 3.6e-2, 3.6, 3.6; same order of magnitude here, elbow joints ~100x the shoulder ones.
    assert np.all(mse < [0.5, 0.5, 30.0, 15.0]), mse


def test_sequential_inputs_use_previous_joints(full: SequentialSMM, data: dict[str, np.ndarray]) -> None:
    n_feat = data["f_tr"].shape[1]
    assert full.input_sizes() == [n_feat + k for k in range(4)]  # joint k (1-based) sees n_features + k - 1
    # Changing an earlier estimate changes a later stage's output: the chain really feeds forward.
    m = full.models[3]
    x = np.concatenate([data["f_te"][:5], data["q_te"][:5, :3]], axis=1)
    x2 = x.copy()
    x2[:, n_feat + 2] += 0.3
    assert not np.allclose(m.predict(x), m.predict(x2))


def test_thesis_eq21_transform(data: dict[str, np.ndarray]) -> None:
    smm = SequentialSMM(4, transform=shoulder_compensated_transform, seed=0).fit(data["f_tr"], data["q_tr"])
    assert smm.input_sizes() == [6, 7, 3, 4]
    mse = smm.mse_per_joint(data["f_te"], data["q_te"])
    print("full-arm eq.2.1 held-out MSE (deg^2):", np.round(mse, 3))
    assert np.all(mse < [0.5, 0.5, 3.0, 1.0]), mse  # at or below Table 2.1's 3.6 for theta_3, theta_4


def test_round_trip(full: SequentialSMM, data: dict[str, np.ndarray]) -> None:
    d = json.loads(json.dumps(full.to_dict()))
    again = SequentialSMM.from_dict(d)
    np.testing.assert_array_equal(again.predict(data["f_te"]), full.predict(data["f_te"]))


def test_determinism(data: dict[str, np.ndarray]) -> None:
    a = SequentialSMM(4, seed=3, max_iter=300).fit(data["f_tr"][:300], data["q_tr"][:300])
    b = SequentialSMM(4, seed=3, max_iter=300).fit(data["f_tr"][:300], data["q_tr"][:300])
    c = SequentialSMM(4, seed=4, max_iter=300).fit(data["f_tr"][:300], data["q_tr"][:300])
    np.testing.assert_array_equal(a.predict(data["f_te"]), b.predict(data["f_te"]))
    assert not np.array_equal(a.predict(data["f_te"]), c.predict(data["f_te"]))


def test_bad_order() -> None:
    with pytest.raises(ValueError):
        SequentialSMM(3, order=[0, 0, 1])


@pytest.fixture(scope="module")
def free(data: dict[str, np.ndarray]) -> FreeElbowSMM:
    _, _, w = fk(data["q_tr"])
    return FreeElbowSMM(4, seed=0).fit(hand_features(np.zeros(3), w), data["q_tr"])


def test_free_elbow_reaches_hand_for_several_elbow_choices(free: FreeElbowSMM, data: dict[str, np.ndarray]) -> None:
    assert free.order == [3, 0, 1]
    q_te = data["q_te"]
    hand = hand_features(np.zeros(3), fk(q_te)[2])
    rng = np.random.default_rng(5)
    for a in np.radians([-30.0, 0.0, 30.0]):
        # Hand targets reachable with this elbow choice: the same hands, regenerated with q3 = a.
        q = q_te.copy()
        q[:, 2] = a
        target = fk(q)[2]
        pred = free.predict(target, a)
        assert np.allclose(pred[:, 2], a)
        err = np.linalg.norm(fk(pred)[2] - target, axis=1)
        print(
            f"free-elbow q3={np.degrees(a):+.0f} deg: hand error mean {1e3 * err.mean():.1f} mm, "
            f"p95 {1e3 * np.percentile(err, 95):.1f} mm"
        )
        # Reach 0.55 m; a 5-hidden-unit net per joint gives ~25 mm mean (theta_1 is the hardest, ~60 deg^2).
        assert err.mean() < 0.035 and np.percentile(err, 95) < 0.08
    # Different elbow choices give different postures for the same hand.
    h = hand[rng.choice(len(hand), 20)]
    assert not np.allclose(free.predict(h, -0.3), free.predict(h, 0.3))


def test_free_elbow_comfortable_choice(free: FreeElbowSMM, data: dict[str, np.ndarray]) -> None:
    q = data["q_te"][:50].copy()
    q[:, 2] = 0.0
    target = fk(q)[2]
    angles, joints = choose_free_angle(free, target, np.radians([-30.0, -15.0, 0.0, 15.0, 30.0]), LO, HI)
    assert angles.shape == (50,) and joints.shape == (50, 4)
    np.testing.assert_array_equal(joints[:, 2], angles)
    err = np.linalg.norm(fk(joints)[2] - target, axis=1)
    assert err.mean() < 0.04


def test_free_elbow_round_trip(free: FreeElbowSMM, data: dict[str, np.ndarray]) -> None:
    hand = fk(data["q_te"])[2]
    again = FreeElbowSMM.from_dict(json.loads(json.dumps(free.to_dict())))
    np.testing.assert_array_equal(again.predict(hand, 0.2), free.predict(hand, 0.2))
