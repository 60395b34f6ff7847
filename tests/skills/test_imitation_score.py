"""The imitation score on synthetic gestures: the body frame, the scale normalisation, the lag and the metrics."""

from __future__ import annotations

import numpy as np
import pytest

from skills.imitation_score import GestureFit, body_frame_points, normalise, score_gesture

DT = 1.0 / 30.0
T = np.arange(120) * DT  # a 4 s gesture at the body's 30 Hz


def wave(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A waving right arm in B [m]: the hand circles in front of the shoulder, the elbow swings less."""
    w = 2 * np.pi * 0.5 * t
    hand = np.column_stack([0.25 + 0.05 * np.sin(w), -0.15 + 0.12 * np.cos(w), 0.10 + 0.15 * np.sin(2 * w)])
    elbow = np.column_stack([0.10 + 0.02 * np.sin(w), -0.20 + 0.04 * np.cos(w), -0.15 + 0.03 * np.sin(w)])
    return hand, elbow


def test_identical_arms_score_zero_at_lag_zero():
    hand, elbow = wave(T)
    fit = score_gesture(T, hand, elbow, hand, elbow)
    assert isinstance(fit, GestureFit)
    assert fit.lag_s == 0.0 and fit.samples == T.size and fit.duration_s == pytest.approx(T[-1])
    for v in (fit.hand_rms, fit.elbow_rms, fit.hand_rms_2d, fit.elbow_rms_2d, fit.im_3d, fit.im_2d):
        assert v == pytest.approx(0.0, abs=1e-12)


def test_a_delayed_copy_is_found_at_its_lag_with_no_error():
    demo_hand, demo_elbow = wave(T)
    late = np.maximum(T - 0.3, 0.0)  # the robot starts 0.3 s later, at rest until then
    robot_hand, robot_elbow = wave(late)
    fit = score_gesture(T, robot_hand, robot_elbow, demo_hand, demo_elbow)
    assert abs(fit.lag_s - 0.3) <= DT
    assert fit.hand_rms < 1e-3 and fit.elbow_rms < 1e-3 and fit.hand_rms_2d < 1e-3
    assert fit.samples == T.size - 9  # the last 0.3 s of the demonstration have no robot sample to match
    # Without a lag the same trajectories are centimetres apart.
    unlagged = score_gesture(T, robot_hand, robot_elbow, demo_hand, demo_elbow, max_lag_s=0.0)
    assert unlagged.lag_s == 0.0 and unlagged.hand_rms > 0.05


def test_a_lag_between_samples_is_found_to_a_quarter_sample():
    demo_hand, demo_elbow = wave(T)
    robot_hand, robot_elbow = wave(np.maximum(T - 0.25 * DT - 0.2, 0.0))
    fit = score_gesture(T, robot_hand, robot_elbow, demo_hand, demo_elbow)
    assert fit.lag_s == pytest.approx(0.2 + 0.25 * DT, abs=1e-9)


def test_the_lag_is_bounded_by_max_lag_and_by_half_the_gesture():
    demo_hand, demo_elbow = wave(T)
    robot_hand, robot_elbow = wave(np.maximum(T - 1.5, 0.0))
    assert score_gesture(T, robot_hand, robot_elbow, demo_hand, demo_elbow).lag_s <= 1.0
    short = T[:30]  # a 1 s gesture: at most 0.5 s of lag
    fit = score_gesture(short, robot_hand[:30], robot_elbow[:30], demo_hand[:30], demo_elbow[:30], max_lag_s=5.0)
    assert fit.lag_s <= 0.5 * short[-1] + 1e-12


def test_a_constant_offset_gives_its_rms_and_im_its_integral():
    hand, elbow = wave(T)
    off_h, off_e = np.array([0.0, 0.02, 0.0]), np.array([0.0, 0.0, -0.01])  # 2 cm and 1 cm, in the frontal plane
    fit = score_gesture(T, hand + off_h, elbow + off_e, hand, elbow)
    assert fit.lag_s == 0.0
    assert fit.hand_rms == pytest.approx(0.02) and fit.elbow_rms == pytest.approx(0.01)
    assert fit.hand_rms_2d == pytest.approx(0.02) and fit.elbow_rms_2d == pytest.approx(0.01)
    # im = int (|d_hand| + |d_elbow|) dt = (0.02 + 0.01) m * 119/30 s
    assert fit.im_3d == pytest.approx(0.03 * T[-1]) and fit.im_2d == pytest.approx(0.03 * T[-1])


def test_2d_ignores_an_offset_in_depth():
    hand, elbow = wave(T)
    depth = np.array([0.05, 0.0, 0.0])  # 5 cm forward: out of the frontal plane
    fit = score_gesture(T, hand + depth, elbow + depth, hand, elbow)
    assert fit.hand_rms == pytest.approx(0.05) and fit.elbow_rms == pytest.approx(0.05)
    assert fit.hand_rms_2d == pytest.approx(0.0, abs=1e-12) and fit.elbow_rms_2d == pytest.approx(0.0, abs=1e-12)
    assert fit.im_3d == pytest.approx(0.1 * T[-1]) and fit.im_2d == pytest.approx(0.0, abs=1e-12)


def test_uneven_sampling_integrates_over_the_true_times():
    t = np.concatenate([T[:40], T[42:]])  # two ticks without poses
    hand, elbow = wave(t)
    fit = score_gesture(t, hand + [0.0, 0.0, 0.02], elbow, hand, elbow)
    assert fit.im_3d == pytest.approx(0.02 * t[-1])


def test_bad_inputs_are_refused():
    hand, elbow = wave(T)
    with pytest.raises(ValueError):
        score_gesture(T[:1], hand[:1], elbow[:1], hand[:1], elbow[:1])
    with pytest.raises(ValueError):
        score_gesture(T[::-1], hand, elbow, hand, elbow)
    with pytest.raises(ValueError):
        score_gesture(T, hand[:-1], elbow, hand, elbow)


def _turned(yaw_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(forward, left, up) of a person turned by ``yaw_deg`` about the world's z."""
    a = np.radians(yaw_deg)
    return np.array([np.cos(a), np.sin(a), 0.0]), np.array([-np.sin(a), np.cos(a), 0.0]), np.array([0.0, 0, 1])


def test_body_frame_of_a_person_turned_by_30_deg():
    fwd, left, up = _turned(30.0)
    chest = np.array([1.2, 0.4, 1.1])  # between the shoulders
    rs, ls = chest - 0.2 * left, chest + 0.2 * left
    points = np.array([chest + 0.3 * fwd, rs, ls, rs - 0.3 * up, chest + 0.3 * fwd + 0.1 * left - 0.05 * up])
    B = body_frame_points(rs, ls, 2.0 * up, points)  # up need not be a unit vector
    np.testing.assert_allclose(B, [[0.3, 0.2, 0.0], [0, 0, 0], [0, 0.4, 0], [0, 0, -0.3], [0.3, 0.3, -0.05]],
                               atol=1e-12)
    np.testing.assert_allclose(body_frame_points(rs, ls, up, chest + 0.3 * fwd), [[0.3, 0.2, 0.0]], atol=1e-12)


def test_body_frame_keeps_the_torsos_up_and_straightens_the_shoulder_line():
    fwd, left, up = _turned(-60.0)
    lean = np.radians(20.0)
    up_t = np.cos(lean) * up + np.sin(lean) * fwd  # leaning forward by 20 deg
    fwd_t = np.cross(left, up_t)
    rs = np.array([0.0, 0.0, 1.0])
    ls = rs + 0.4 * left + 0.03 * up_t  # a shoulder line not quite orthogonal to the torso's up
    B = body_frame_points(rs, ls, up_t, [rs + 0.3 * fwd_t, rs + 0.2 * up_t])
    np.testing.assert_allclose(B, [[0.3, 0.0, 0.0], [0.0, 0.0, 0.2]], atol=1e-12)
    with pytest.raises(ValueError):
        body_frame_points(rs, rs + 0.4 * up, up, [rs])


def test_normalise_scales_to_the_robots_arm():
    P = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -0.31], [0.0, 0.0, -0.59]])  # a hanging arm, 0.59 m
    np.testing.assert_allclose(normalise(P, 0.59, 0.5423), P * 0.5423 / 0.59)
    assert normalise(P, 0.59, 0.5423)[2, 2] == pytest.approx(-0.5423)
    with pytest.raises(ValueError):
        normalise(P, 0.0, 0.5)
