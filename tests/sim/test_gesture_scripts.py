"""The gesture scripts (``sim/demos/*.toml``): each says by its ``intent`` which metric its imitation is judged by
(issue 12 section 5, choosing what to imitate), and, played by the demonstrator in SAPIEN (physics only), each moves
its arm as its intent says: ``full_arm`` lifts the upper arm away from hanging, ``free_elbow`` keeps it low."""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest

from sim.demonstrator.script import demo_names, load_demo
from sim.world import load_scene

NOT_GESTURES = {"grasp_carry_release"}  # a manipulation demonstration (thesis section 3.2.4), no intent
GESTURES_SCENE = ("wave", "point", "arm_trajectory", "circle", "reach_up")  # played at distance 1.6
BLOCKS_SCENE = ("hover_left", "lift_left")  # the left hand over the blocks scene's table, the scene's distance
NEW = ("circle", "reach_up", "hover_left", "lift_left")
INTENT = {
    "wave": "full_arm", "arm_trajectory": "full_arm", "reach_up": "full_arm", "lift_left": "full_arm",
    "point": "free_elbow", "circle": "free_elbow", "hover_left": "free_elbow",
}
FULL_ARM_MIN_DEG = 50.0  # 90th percentile of the upper arm's elevation from hanging over the gesture
FREE_ELBOW_MAX_DEG = 40.0
BLOCKS = ("block_red", "block_yellow", "block_blue")


def _scene_of(name: str) -> str:
    return "blocks" if name in BLOCKS_SCENE else "gestures"


# ---------------------------------------------------------------------------------------------------------
# scripts (no SAPIEN)


def test_every_shipped_gesture_has_its_intent_and_the_others_none() -> None:
    names = set(demo_names())
    assert set(GESTURES_SCENE) | set(BLOCKS_SCENE) == names - NOT_GESTURES  # a new gesture must be listed here
    for name in sorted(names):
        assert load_demo(name).intent == INTENT.get(name), name
    assert all(load_demo(n).intent is None for n in NOT_GESTURES)


@pytest.mark.parametrize("name", NEW)
def test_new_gestures_load_in_their_scene_and_rest_at_both_ends(name: str) -> None:
    script = load_demo(name, load_scene(_scene_of(name)))
    assert script.name == name and 4.0 <= script.length <= 7.0
    first, last = script.keyframes[0], script.keyframes[-1]
    assert first.t == 0.0 and last.t == script.length
    for kf in (first, last):
        assert kf.arm == "both" and kf.pose == "rest" and kf.hand == "relaxed"
    assert script.arm == ("left" if name in BLOCKS_SCENE else "right")


def test_hover_left_names_the_blocks_targets_only() -> None:
    assert load_demo("hover_left").names_used() == {"target_0", "target_1", "target_2"}
    with pytest.raises(ValueError, match="no object 'target_0' in scene 'gestures'"):
        load_demo("hover_left", load_scene("gestures"))


# ---------------------------------------------------------------------------------------------------------
# played (SAPIEN, physics only)


def _elevation_deg(pos: np.ndarray, names: list[str], side: str) -> float:
    """The upper arm's angle from hanging: between elbow - shoulder and -z."""
    u = pos[names.index(f"demo_{side}_forearm")] - pos[names.index(f"demo_{side}_shoulder_a")]
    return math.degrees(math.acos(float(np.clip(-u[2] / np.linalg.norm(u), -1.0, 1.0))))


@cache
def _sim(scene: str):
    from sim.body_sim import BodySim, BodySimConfig

    sim = BodySim(BodySimConfig(scene=scene, render=False))
    for _ in range(3):  # the blocks settle (placed 1 mm above the table)
        sim.step_control()
    return sim


@cache
def _played(name: str) -> dict:
    """Play ``name`` once from rest; per active arm (the sides its keyframes move) the 90th percentile of the
    upper arm's elevation over the gesture [deg], that of the more raised active arm at each tick, and the
    largest displacement of any block [m]."""
    scene = _scene_of(name)
    sim = _sim(scene)
    script = sim.gesture(name, 180.0, 1.6 if scene == "gestures" else None)
    assert script is not None
    sides = sorted({kf.side for kf in script.keyframes if kf.arm != "both"})
    names, pos, _ = sim.truth_poses()
    blocks = [names.index(b) for b in BLOCKS if b in names]
    start = pos[blocks].copy()
    elev, moved = [], 0.0
    for _ in range(int(round(script.length / sim.config.control_dt))):
        sim.step_control()
        names, pos, _ = sim.truth_poses()
        elev.append([_elevation_deg(pos, names, s) for s in sides])
        if blocks:
            moved = max(moved, float(np.linalg.norm(pos[blocks] - start, axis=1).max()))
    e = np.asarray(elev)
    return {
        "sides": {s: float(np.percentile(e[:, i], 90)) for i, s in enumerate(sides)},
        "p90": float(np.percentile(e.max(axis=1), 90)),
        "max": float(e.max()),
        "block_move": moved,
    }


@pytest.mark.sim
@pytest.mark.parametrize("name", GESTURES_SCENE + BLOCKS_SCENE)
def test_a_played_gesture_lifts_the_elbow_as_its_intent_says(name: str) -> None:
    m = _played(name)
    print(f"{name} ({INTENT[name]}): upper-arm elevation p90 {m['p90']:.1f} deg (per arm "
          f"{', '.join(f'{s} {v:.1f}' for s, v in m['sides'].items())}), max {m['max']:.1f} deg")
    if INTENT[name] == "full_arm":
        assert m["p90"] > FULL_ARM_MIN_DEG, m
    else:
        assert m["p90"] < FREE_ELBOW_MAX_DEG, m


@pytest.mark.sim
def test_hover_left_moves_no_block() -> None:
    assert _played("hover_left")["block_move"] < 0.005
