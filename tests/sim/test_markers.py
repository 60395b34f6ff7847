"""The eyes see the cyan elbow marker (link ``arm_4``) where sim.kinematics projects it, at HOME (320 x 240)."""

from __future__ import annotations

import numpy as np
import pytest

from sim import kinematics as kin
from sim import robot as rb
from sim.body_sim import BodySim, BodySimConfig
from sim.params import DEFAULT
from sim.urdf_gen import link_shapes
from skills.arm_features import CYAN
from skills.blobs import DEFAULT_RANGES, find_blobs
from tests.sim.test_body_sim import _project

pytestmark = pytest.mark.sim


def test_elbow_marker_is_a_visual_only_cyan_sphere_on_the_elbow_axis() -> None:
    (marker,) = [p for p in link_shapes()["arm_4"] if p.role == "marker"]
    assert marker.kind == "sphere" and not marker.collision and marker.rgba == DEFAULT.colours.elbow_marker
    assert 0.012 <= marker.size[0] <= 0.015
    np.testing.assert_allclose(marker.pose[:3, 3], DEFAULT.arm.elbow_marker_position)
    assert marker.pose[0, 3] == marker.pose[1, 3] == 0.0  # on z4, the elbow axis: q4 does not move it


def test_eyes_see_the_elbow_marker_where_the_kinematics_projects_it() -> None:
    sim = BodySim(BodySimConfig(scene="default", initial=rb.HOME))
    try:
        for _ in range(5):
            sim.step_control()
        q = sim.qpos()
        elbow = (kin.link_poses(q)["arm_4"] @ kin.trans(*DEFAULT.arm.elbow_marker_position))[:3, 3]
        sim_elbow = (sim.link_pose("arm_4") @ kin.trans(*DEFAULT.arm.elbow_marker_position))[:3, 3]
        np.testing.assert_allclose(elbow, sim_elbow, atol=2e-3)
        left, right = sim.render_eyes()
        seen = 0
        for eye, img in (("left", left), ("right", right)):
            blobs = find_blobs(img, (CYAN, *DEFAULT_RANGES))
            cyan = blobs["cyan"]
            if cyan is None:
                continue
            seen += 1
            assert not cyan.at_border, eye
            expected = _project(sim, eye, elbow)
            assert np.linalg.norm(cyan.centroid - expected) < 3.0, (eye, cyan.centroid, expected)
            hand = blobs["green"]  # the hand marker is not confused with the elbow marker
            assert hand is not None and np.linalg.norm(hand.centroid - cyan.centroid) > 20, eye
        assert seen >= 1, "no eye sees the cyan elbow marker at HOME"
    finally:
        sim.close()
