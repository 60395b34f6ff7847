"""The servo target (sim/hand_plate.py): rendered where the palm is, seen by the right eye as four points."""

from __future__ import annotations

import numpy as np
import pytest

from actors.servo import GOAL, HEAD, START
from sim import kinematics as kin
from sim.body_sim import BodySim, BodySimConfig
from sim.hand_plate import points_world
from sim.robot import HOME
from skills import moments

pytestmark = pytest.mark.sim


def _sim(pose: dict[str, float], plate: bool = True) -> BodySim:
    return BodySim(BodySimConfig(scene="servo", hand_plate=plate, demonstrator=False, fovy_deg=40.0,
                                 initial={**HOME, **HEAD, **pose}))


def _expected(sim: BodySim) -> np.ndarray:
    """Where the discs' centres project in the right eye, from the simulator's own link poses."""
    T_cam = sim.link_pose("eye_right_cam")
    world = points_world(sim.link_pose("palm"))
    p = (np.linalg.inv(T_cam)[:3, :3] @ world.T).T + np.linalg.inv(T_cam)[:3, 3]
    fx, fy, cx, cy = sim.intrinsics
    return np.column_stack([cx - fx * p[:, 1] / p[:, 0], cy - fy * p[:, 2] / p[:, 0]])


@pytest.mark.parametrize("pose", [GOAL, START], ids=["goal", "start"])
def test_the_four_points_are_seen_where_the_palm_puts_them(pose: dict[str, float]) -> None:
    sim = _sim(pose)
    sim.step_control()
    _, right = sim.render_eyes()
    target = moments.detect_points(right)
    assert target is not None, moments.why_lost(right)
    expected = _expected(sim)
    for p in target.points:  # pixel centres: the renderer's pixel (i, j) covers [j, j + 1)
        assert np.min(np.linalg.norm(expected - (p + 0.5), axis=1)) < 1.0
    assert 30 < moments.zoom(target.points)[0] < 80  # the plate is 55 cm away through the 40 deg lens


def test_the_plate_follows_the_hand_and_exists_only_when_asked() -> None:
    sim = _sim(GOAL)
    _, before = sim.render_eyes()
    sim.apply_command("position", ["arm_1"], [GOAL["arm_1"] + 0.1])
    for _ in range(15):
        sim.step_control()
    _, after = sim.render_eyes()
    a, b = moments.detect_points(before), moments.detect_points(after)
    assert a is not None and b is not None
    assert np.linalg.norm(moments.centering(a.points) - moments.centering(b.points)) > 3.0
    _, plain = _sim(GOAL, plate=False).render_eyes()
    assert moments.detect_points(plain) is None
    assert kin.link_poses({**HOME, **HEAD, **GOAL})["palm"].shape == (4, 4)
