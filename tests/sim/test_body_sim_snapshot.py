"""BodySim.snapshot / restore: a run restored in another process continues bit for bit like the original.

The grasp scene with the demonstrator playing ``grasp_carry_release`` (it takes the small sphere at t = 2.5 s,
tick 75, and carries it), the robot's arm, head and hand commanded in position and velocity mode; the
snapshot at tick 60 goes through the checkpoint writer (``runtime.checkpoint.pack``/``unpack``) and a
spawned process restores it and replays ticks 60 to 110. Images are 64 x 48.
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from runtime import checkpoint
from sim.body_sim import SNAPSHOT_FORMAT, BodySim, BodySimConfig, SnapshotMismatch
from sim.command_log import CommandLog

pytestmark = pytest.mark.sim

CONFIG = BodySimConfig(scene="grasp", demo_script="grasp_carry_release", width=64, height=48)
SNAP_AT, END = 60, 110


def command(sim: BodySim, k: int) -> None:
    """The commands before tick ``k``: position steps every 10 ticks, velocities in between, none else; at tick 40
    the objects are placed anew (the caregiver's act, logged with the commands)."""
    if k == 40:
        sim.place_objects(7)
    if k == 50:
        sim.place_objects(7, only=["small_sphere"])  # the one the demonstrator takes, alone
    if k % 10 == 0:
        sim.apply_command("position", ["arm_1", "arm_4", "m_index", "m_fingers"],
                          [-0.3 + 0.03 * (k % 7), -0.9, 0.2 + 0.05 * (k % 5), 0.4])
    elif k % 10 == 5:
        sim.apply_command("velocity", ["head_pan", "arm_2", "head_tilt"], [0.3, -0.2, -0.1])


def record(sim: BodySim) -> list[np.ndarray]:
    _, q, dq = sim.read_joints()
    _, pos, quat = sim.truth_poses()
    left, right = sim.render_eyes()
    return [q, dq, pos, quat, sim.read_touch(), sim.read_motors()[2], left, right]


def continue_run(sim: BodySim, start: int, end: int) -> list[list[np.ndarray]]:
    out = []
    for k in range(start, end):
        command(sim, k)
        sim.step_control()
        out.append(record(sim))
    return out


def restore_and_continue(packed: bytes) -> list[list[np.ndarray]]:
    """In a new process: a BodySim from the snapshot, then the same commands to the end."""
    sim = BodySim.from_snapshot(checkpoint.unpack(packed))
    assert sim.tick == SNAP_AT
    return continue_run(sim, SNAP_AT, END)


def test_restore_in_a_new_process_is_bit_identical() -> None:
    sim = BodySim(CONFIG)
    continue_run(sim, 0, SNAP_AT)
    snap = sim.snapshot()
    assert snap["format"] == SNAPSHOT_FORMAT and snap["tick"] == SNAP_AT and snap["cmd_values"].shape[1] == 14
    packed = checkpoint.pack(snap)
    reference = continue_run(sim, SNAP_AT, END)
    events = [(e.kind, e.obj, e.ok) for e in sim.demonstrator.events]
    assert ("grasp", "small_sphere", True) in events  # the demonstrator took the object after the snapshot
    i_sphere = sim.truth_poses()[0].index("small_sphere")
    assert reference[-1][2][i_sphere, 2] > reference[0][2][i_sphere, 2] + 0.05  # and lifted it
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        replayed = pool.submit(restore_and_continue, packed).result(timeout=120)
    assert len(replayed) == len(reference)
    for k, (got, want) in enumerate(zip(replayed, reference, strict=True), start=SNAP_AT + 1):
        for name, g, w in zip(("qpos", "qvel", "positions", "quaternions", "touch", "effort", "left", "right"),
                              got, want, strict=True):
            assert np.array_equal(g, w), f"tick {k}: {name} differs"


def test_restore_checks_the_config_and_a_fresh_sim() -> None:
    physics = CONFIG.model_copy(update={"render": False})
    sim = BodySim(physics)
    command(sim, 0)
    sim.step_control()
    snap = sim.snapshot()
    with pytest.raises(ValueError, match="freshly built"):
        sim.restore(snap)
    with pytest.raises(SnapshotMismatch, match="config"):
        BodySim(physics.model_copy(update={"seed": 1})).restore(snap)
    tampered = {**snap, "state": {**snap["state"], "qpos": snap["state"]["qpos"] + 1e-6}}
    with pytest.raises(SnapshotMismatch, match="qpos"):
        BodySim(physics).restore(tampered)
    fresh = BodySim(physics)
    fresh.restore(snap)
    assert fresh.tick == 1 and np.array_equal(fresh.read_joints()[1], sim.read_joints()[1])


def test_command_log_round_trip() -> None:
    log = CommandLog(4)
    log.append(0, "position", [2, 0], np.array([0.5, -1.0]))
    log.append(3, "velocity", [1], np.array([0.25]))
    again = CommandLog.from_arrays(**log.arrays())
    got = [(t, m, list(i), list(v)) for t, m, i, v in again.by_tick()]
    assert got == [(0, "position", [0, 2], [-1.0, 0.5]), (3, "velocity", [1], [0.25])]
    with pytest.raises(ValueError, match="decrease"):
        CommandLog.from_arrays(np.array([3, 0]), np.array([0, 0]), np.zeros((2, 4)))


def test_placing_the_objects_anew_puts_them_at_that_seeds_placement_and_is_no_motor_command() -> None:
    from sim.robot import HOME
    from sim.world import place_objects

    hanging = {**HOME, "arm_1": 0.0, "arm_2": 0.0, "arm_3": 0.0, "arm_4": 0.0}  # the hand out of the objects' way
    sim = BodySim(BodySimConfig(scene="grasp", demonstrator=False, render=False, initial=hanging))
    want = place_objects(sim.scene_config, 5)
    sim.place_objects(5)
    for _ in range(10):
        sim.step_control()
    names, pos, _ = sim.truth_poses()
    for name, pose in want.items():
        got = pos[names.index(name)]
        assert np.linalg.norm(got[:2] - np.asarray(pose.position)[:2]) < 0.01, name  # at rest where placed
    assert int(sim.snapshot()["cmd_mode"][-1]) == 2
    with pytest.raises(ValueError):
        sim.apply_command("place", ["arm_1"], [5.0])  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        sim.place_objects(-1)
    sim.place_objects(6, only=["box"])
    for _ in range(5):
        sim.step_control()
    names, pos, _ = sim.truth_poses()
    at = place_objects(sim.scene_config, 6, ["box"])["box"].position
    assert np.linalg.norm(pos[names.index("box")][:2] - at[:2]) < 0.01
    assert pos[names.index("small_sphere")][0] < -1.0 and pos[names.index("large_sphere")][0] < -1.0  # put away
    with pytest.raises(KeyError):
        sim.place_objects(6, only=["teapot"])


def test_a_clock_that_starts_later_steps_the_same_world_and_restores() -> None:
    physics = CONFIG.model_copy(update={"render": False, "demo_script": None})
    late = BodySim(physics.model_copy(update={"start_tick": 500}))
    assert late.tick == 500 and late.sim_time == pytest.approx(500 * physics.control_dt)
    early = BodySim(physics)
    for k in range(20):  # the same commands, 500 ticks apart: the same motion (nothing in the world reads the clock)
        for sim, at in ((early, k), (late, 500 + k)):
            assert sim.tick == at
            command(sim, k)
            sim.step_control()
    assert late.tick == 520 and np.array_equal(late.read_joints()[1], early.read_joints()[1])
    snap = late.snapshot()
    assert snap["config"]["start_tick"] == 500 and int(snap["cmd_tick"].min()) >= 500
    again = BodySim(physics.model_copy(update={"start_tick": 500}))
    again.restore(snap)  # replays from its start tick
    assert again.tick == 520 and np.array_equal(again.read_joints()[1], late.read_joints()[1])
    with pytest.raises(SnapshotMismatch, match="config"):
        BodySim(physics).restore(snap)  # another clock is another config
