"""Block-moving task demonstrations (thesis section 4.3.3, program-level imitation): random tasks and their scripts
as data (no SAPIEN), and, in SAPIEN, the demonstrator carrying the blocks to where the task says, replayed bit for
bit by a restore from mid-task."""

from __future__ import annotations

import json
import math
from collections import Counter

import numpy as np
import pytest

from sim.demonstrator.script import DemoScriptError
from sim.demonstrator.task_demos import (
    FREE_RADIUS,
    MIN_SHIFT,
    MOVE_S,
    SPOTS,
    TIMING,
    BlockTask,
    block_names,
    destinations,
    random_task,
    task_arm,
    task_script,
)
from sim.world import load_scene, place_objects

SCENE = load_scene("blocks")
SEEDS = range(60)


def _initial(seed: int) -> dict[str, tuple[float, float]]:
    """Table-frame xy of the blocks at the scene's placement of ``seed`` (what BodySim.demonstrate_task uses)."""
    return {n: tuple(SCENE.table.to_local(p.position)[:2]) for n, p in place_objects(SCENE, seed).items()}


def _task(seed: int, n_moves: int | None = None) -> BlockTask:
    return random_task(seed, _initial(seed), SCENE, n_moves)


# ---------------------------------------------------------------------------------------------------------
# pure


def test_random_tasks_are_deterministic_per_seed_with_two_to_four_moves() -> None:
    tasks = [_task(s) for s in SEEDS]
    assert [_task(s) for s in SEEDS] == tasks
    assert len({tuple((m.block, m.dest) for m in t.moves) for t in tasks}) > 40  # seeds differ
    assert set(Counter(len(t.moves) for t in tasks)) == {2, 3, 4}
    assert all(t.seed == s and t.initial == _initial(s) for s, t in zip(SEEDS, tasks, strict=True))
    assert [len(_task(3, n).moves) for n in (1, 2, 5)] == [1, 2, 5]
    kinds = Counter(m.dest.split("_")[0] for t in tasks for m in t.moves)
    assert kinds["target"] > kinds["spot"] > 0  # both kinds, targets preferred
    assert any(len({m.block for m in t.moves}) < len(t.moves) for t in tasks)  # a block moved twice


def test_each_move_goes_to_a_free_destination_and_the_final_positions_follow() -> None:
    dests = destinations(SCENE)
    assert set(dests) == {"target_0", "target_1", "target_2", *SPOTS}
    region = SCENE.regions[0]
    for xy in SPOTS.values():  # in the blocks region, clear of the targets
        assert all(abs(xy[i] - region.center[i]) <= region.size[i] / 2 for i in (0, 1))
        assert all(math.dist(xy, t.position) >= FREE_RADIUS for t in SCENE.targets)
    for seed in SEEDS:
        task = _task(seed)
        pos = dict(task.initial)
        assert set(pos) == set(block_names(SCENE)) == set(task.final)
        for k, m in enumerate(task.moves):
            assert dests[m.dest] == m.dest_xy
            assert math.dist(pos[m.block], m.dest_xy) >= MIN_SHIFT  # no no-op
            if k:
                assert m.block != task.moves[k - 1].block  # two moves in a row of one block would be one
            for other, xy in pos.items():
                if other != m.block:
                    assert math.dist(xy, m.dest_xy) >= FREE_RADIUS, (seed, k, other)
            pos[m.block] = m.dest_xy
        assert pos == task.final
        final = list(task.final.values())
        assert min(math.dist(a, b) for i, a in enumerate(final) for b in final[i + 1:]) >= FREE_RADIUS


def test_bad_input_raises_value_error() -> None:
    init = _initial(0)
    for seed in (-1, 2**31, 1.5, True, "3"):
        with pytest.raises(ValueError, match="seed"):
            random_task(seed, init, SCENE)  # type: ignore[arg-type]
    for n in (0, 9, 2.0):
        with pytest.raises(ValueError, match="n_moves"):
            random_task(0, init, SCENE, n)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="no blocks"):
        random_task(0, init, load_scene("grasp"))
    with pytest.raises(ValueError, match="block_blue"):
        random_task(0, {k: v for k, v in init.items() if k != "block_blue"}, SCENE)
    with pytest.raises(ValueError, match="azimuth"):
        task_script(_task(0), SCENE, azimuth_deg=math.nan)


def test_task_round_trips_through_json() -> None:
    task = _task(7)
    assert BlockTask.from_dict(json.loads(json.dumps(task.to_dict()))) == task


def test_script_grasps_and_releases_at_the_moves_times() -> None:
    for seed in range(10):
        task = _task(seed)
        script = task_script(task, SCENE)
        assert script == task_script(task, SCENE)  # deterministic
        script.check_scene(SCENE)
        assert script.arm == task_arm(task, SCENE) == "left"  # the blocks lie on the demonstrator's left
        events = [(k.t, k.event_kind) for k in script.keyframes if k.event]
        want = []
        for m in task.moves:
            want += [(m.t_grasp, ("grasp", m.block)), (m.t_release, ("release", None))]
        assert events == want
        assert script.length == task.duration == pytest.approx(len(task.moves) * MOVE_S + TIMING.rest)
        assert script.keyframes[0].t == 0.0 and script.keyframes[0].pose == script.keyframes[-1].pose == "rest"
        for m in task.moves:  # the carry and put-down go to the destination (by name for a target)
            reach = {k.reach if isinstance(k.reach, str) else tuple(k.reach) for k in script.keyframes
                     if m.t_grasp < k.t <= m.t_release and k.reach is not None}
            assert reach == {m.block, m.dest if m.dest.startswith("target") else m.dest_xy}
    assert task_script(_task(0), SCENE, azimuth_deg=0.0).arm == "right"  # from the robot's side: its right hand
    with pytest.raises(DemoScriptError, match="block_"):
        task_script(_task(0), load_scene("gestures"))


# ---------------------------------------------------------------------------------------------------------
# SAPIEN


@pytest.mark.sim
def test_the_demonstrator_carries_the_blocks_there_and_a_restore_mid_task_is_bit_identical() -> None:
    from sim import robot as rb
    from sim.body_sim import BodySim, BodySimConfig
    from sim.command_log import MODES

    # the robot's arm hangs: at HOME its hand is 10 cm above target_1, in the carried blocks' way
    hanging = {**rb.HOME, "arm_1": 0.0, "arm_2": 0.0, "arm_3": 0.0, "arm_4": 0.0}
    config = BodySimConfig(scene="blocks", render=False, initial=hanging)
    sim = BodySim(config)
    sim.step_control()
    for bad in ({"seed": -1}, {"seed": 1, "azimuth_deg": math.inf}, {"seed": 1, "n_moves": 0}):
        with pytest.raises(ValueError):
            sim.demonstrate_task(**bad)
    with pytest.raises(ValueError, match="no blocks"):
        BodySim(BodySimConfig(scene="grasp", render=False)).demonstrate_task(1)
    with pytest.raises(ValueError, match="no demonstrator"):
        BodySim(BodySimConfig(scene="blocks", render=False, demonstrator=False)).demonstrate_task(1)
    assert len(sim.snapshot()["cmd_mode"]) == 0 and sim.last_task is None and "task_play" not in sim.state_arrays()

    task = sim.demonstrate_task(1, n_moves=2)
    assert task == random_task(1, _initial(1), SCENE, 2) and len(task.moves) == 2
    assert sim.last_task == task and sim.task_start == sim.sim_time and sim.demo_playing
    assert list(sim.snapshot()["cmd_mode"]) == [MODES.index("task")]
    table = SCENE.table
    first = task.moves[0]
    ticks = math.ceil(task.duration / config.control_dt) + 10
    snap, lifted = None, 0.0
    for _ in range(ticks):
        sim.step_control()
        t = sim.task_time()
        if first.t_grasp < t < first.t_release:
            lifted = max(lifted, table.to_local(sim.world.object_position(first.block))[2])
        if snap is None and t > (first.t_grasp + first.t_release) / 2:
            snap, rest = sim.snapshot(), ticks - sim.tick + 1  # mid-carry, the block in the hand
    assert not sim.demo_playing and lifted > 0.12  # carried clear of the others
    assert [(e.kind, e.ok) for e in sim.demonstrator.events] == [("grasp", True), ("release", True)] * 2
    half = SCENE.object(first.block).half_height
    for name, xy in task.final.items():
        p = table.to_local(sim.world.object_position(name))
        assert math.dist(p[:2], xy) < 0.02, name
        assert abs(p[2] - half) < 0.003 and np.linalg.norm(sim.world.bodies[name].get_linear_velocity()) < 0.01, name

    again = BodySim.from_snapshot(snap)
    assert again.last_task == task and again.demo_playing and again.demonstrator.held
    for _ in range(rest):
        again.step_control()
    assert again.tick == sim.tick
    for k, v in sim.state_arrays().items():
        assert np.array_equal(again.state_arrays()[k], v, equal_nan=True), k


def test_in_the_blocks_reach_scene_every_move_takes_a_block_onto_the_free_place_within_the_robots_grasp() -> None:
    """The replay's scene: four places in a row within the robot's grasp, no free spots; three blocks on places 0-2,
    so each move goes to the one free place."""
    scene = load_scene("blocks_reach")
    dests = destinations(scene)
    assert set(dests) == {"target_0", "target_1", "target_2", "target_3"}  # no spots: no `blocks` region
    xs = {round(xy[0], 3) for xy in dests.values()}
    ys = sorted(xy[1] for xy in dests.values())
    assert xs == {0.02} and all(b - a >= 0.08 for a, b in zip(ys, ys[1:], strict=False))  # free: 8 cm apart
    world = [scene.table.to_world((x, y, 0.0)) for x, y in dests.values()]
    # within the robot's grasp strip (sim/scenes/grasp.toml: world x 0.45-0.50, y -0.19 to -0.46)
    assert all(0.45 <= p[0] <= 0.50 and -0.46 <= p[1] <= -0.185 for p in world)
    for seed in range(100, 120):
        initial = {n: tuple(scene.table.to_local(p.position)[:2]) for n, p in place_objects(scene, seed).items()}
        task = random_task(seed, initial, scene)
        occupied = {n: min(dests, key=lambda d: np.hypot(*np.subtract(dests[d], xy))) for n, xy in initial.items()}
        for m in task.moves:
            free = set(dests) - set(occupied.values())
            assert [m.dest] == sorted(free)  # the one free place
            occupied[m.block] = m.dest


@pytest.mark.sim
def test_in_the_blocks_reach_scene_the_demonstrator_reaches_every_place_and_the_blocks_end_there(caplog) -> None:
    from sim import robot as rb
    from sim.body_sim import BodySim, BodySimConfig

    scene = load_scene("blocks_reach")
    hanging = {**rb.HOME, "arm_1": 0.0, "arm_2": 0.0, "arm_3": 0.0, "arm_4": 0.0}  # the robot's arm out of the way
    config = BodySimConfig(scene="blocks_reach", render=False, initial=hanging)
    sim = BodySim(config)
    sim.step_control()
    caplog.set_level("WARNING")
    task = sim.demonstrate_task(100)  # four moves: every place is a destination
    assert {m.dest for m in task.moves} == {"target_0", "target_1", "target_2", "target_3"}
    for _ in range(math.ceil(task.duration / config.control_dt) + 10):
        sim.step_control()
    assert not sim.demo_playing
    assert not [r.message for r in caplog.records if "cannot" in r.message]  # no reach fell short
    for name, xy in task.final.items():
        p = scene.table.to_local(sim.world.object_position(name))
        assert math.dist(p[:2], xy) < 0.02, name
    # Done, its arms hang beside the body, off the table the robot replays on (resting, its fingertips lay
    # against place 0's block); the robot's reach keeps clear of them.
    names, positions, _ = sim.truth_poses()
    palms = {n: p for n, p in zip(names, positions, strict=True) if n in ("demo_l_palm", "demo_r_palm")}
    assert len(palms) == 2 and all(p[2] < scene.table.height - 0.1 for p in palms.values()), palms


def test_the_demonstrators_pose_between_tasks_is_the_scenes_rest_pose() -> None:
    """A block task starts and ends in the scene's ``rest_pose``: ``hang`` in the replay's scene, ``rest``
    (forearms on the table) in the watch-only ``blocks`` scene."""
    for name, pose in (("blocks_reach", "hang"), ("blocks", "rest")):
        scene = load_scene(name)
        initial = {n: tuple(scene.table.to_local(p.position)[:2]) for n, p in place_objects(scene, 100).items()}
        script = task_script(random_task(100, initial, scene), scene)
        first, last = script.keyframes[0], script.keyframes[-1]
        assert scene.demonstrator.rest_pose == pose
        assert (first.pose, last.pose) == (pose, pose) and first.t == 0.0 and last.t == script.duration
