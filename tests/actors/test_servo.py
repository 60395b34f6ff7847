"""The servo actor against the real simulator (in this process, no transport): an episode converges task by task,
lost features hold the arm until they return, an unreachable target is reported, and a successor implementation
adopts the matrices its predecessor learned."""

from __future__ import annotations

import numpy as np
import pytest

from actors.servo import COMMAND_KEY, CorrelationServo, ServoConfig, ServoState
from runtime.registry import lookup
from schemas.servo import Outcome, ServoPhase
from tests.actors.servo_rig import Run, drive, frame_of, servo_sim

pytestmark = pytest.mark.sim

FAST = {"explore_motions": 60, "settle_ticks": 25}


def servo(impl: str, **config):
    cls = lookup("servo", impl)
    return cls(cls.Config(**{**FAST, **config}))


def test_registered_estimators() -> None:
    for impl in ("broyden", "correlation", "direct-inverse", "offline", "analytic"):
        assert lookup("servo", impl).impl == impl


def test_broyden_servo_converges_task_by_task_and_reports_the_episode() -> None:
    actor = servo("broyden")
    run = drive(actor, servo_sim(), 900)
    ep = run.episode
    assert ep is not None and ep.outcome == Outcome.CONVERGED, run.statuses[-1]
    phases = [s.phase for s in run.statuses]
    firsts = [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
    assert firsts == [ServoPhase.GOAL, ServoPhase.START, ServoPhase.EXPLORE, ServoPhase.START, ServoPhase.SERVO,
                      ServoPhase.DONE] or firsts[-1] == ServoPhase.SERVO
    assert ep.explore_motions == 60
    e = np.array(ep.errors)
    assert e[0, 0] > 20 and e[-1, 0] <= 1.0 and e[-1, 1] <= 0.01  # centering [px] and rotation [rad]
    start2 = ep.task_start[1]
    assert 0 < start2 < ep.iterations
    assert np.all(e[start2 - 5:start2, 0] <= 1.0)  # rotation joined once centering had converged
    assert len(ep.condition_all) == ep.iterations and all(c >= 1 for c in ep.condition_all)
    # The recording's curves: one error metric per task and iteration, the episode's numbers.
    np.testing.assert_allclose(run.metrics["metrics/servo/error_centering"], e[:, 0])
    np.testing.assert_allclose(run.metrics["metrics/servo/error_orientation"], e[:, 1])
    assert run.metrics["metrics/servo/converged"] == [1.0]


def test_lost_features_hold_the_arm_and_the_servo_resumes() -> None:
    actor = servo("broyden")
    sim = servo_sim()
    lost_from: list[int] = []

    def cover(tick: int, rgb: np.ndarray) -> np.ndarray:
        st = actor.state
        if st.phase in (ServoPhase.SERVO, ServoPhase.LOST) and 10 <= st.iteration and len(lost_from) < 15:
            lost_from.append(tick)
            rgb[:, :] = 128  # the target is hidden (a grey occluder over the whole view)
        return rgb

    run = drive(actor, sim, 1000, occlude=cover)
    lost = [s for s in run.statuses if s.phase == ServoPhase.LOST]
    assert len(lost) == 15 and all(s.lost_reason == "no plate" for s in lost)
    assert all(s.errors is None for s in lost)
    assert len({s.iteration for s in lost}) == 1  # no servo iteration while lost
    assert run.episode is not None and run.episode.outcome == Outcome.CONVERGED
    assert run.episode.lost_ticks == 15
    assert not [t for t, _ in run.commands if t in lost_from], "a command while the target was lost"


def test_an_unreachable_target_is_reported_after_the_configured_iterations() -> None:
    # Tolerances no servo can meet: the episode ends, reported as out of reach, instead of running forever.
    actor = servo("broyden", reach_iterations=40, tol={"centering": 1e-6, "zoom": 1e-6, "orientation": 1e-9,
                                                       "perspective": 1e-9})
    run = drive(actor, servo_sim(), 600)
    assert run.episode is not None and run.episode.outcome == Outcome.UNREACHABLE
    assert run.episode.iterations == 40


def test_a_successor_adopts_the_learned_matrices_mid_servo() -> None:
    first = servo("broyden")
    sim = servo_sim()
    run = Run()
    tick = 0
    while not (first.state.phase == ServoPhase.SERVO and first.state.iteration >= 20):
        drive(first, sim, 1, run=run, start_tick=tick)
        tick += 1
    learned = [J.copy() for J in first.state.J]
    assert all(np.linalg.norm(J) > 0 for J in learned)
    # What the host does on a swap: the state tree goes to the successor (here: correlation).
    second = CorrelationServo(ServoConfig(**FAST))
    second.state = ServoState.from_tree(first.state.tree())
    before = len(run.statuses)
    drive(second, sim, 1, run=run, start_tick=tick)
    assert second.state.estimator == "correlation" and second.state.swaps == [20]
    after_one = second.state.J
    for J0, J1 in zip(learned, after_one, strict=True):
        assert np.linalg.norm(J1 - J0) <= 0.2 * np.linalg.norm(J0)  # one update away from what Broyden learned
    drive(second, sim, 900, run=run, start_tick=tick + 1)
    ticks = [s.tick for s in run.statuses]
    assert ticks == list(range(ticks[0], ticks[0] + len(ticks))), "a tick without status"
    assert run.statuses[before].impl == "correlation"
    assert run.episode is not None and run.episode.outcome == Outcome.CONVERGED
    assert run.episode.swaps == [20] and run.episode.impl == "correlation"


def test_velocity_commands_only_while_servoing() -> None:
    actor = servo("analytic")
    sim = servo_sim()
    modes: list[tuple[ServoPhase, str]] = []
    for tick in range(200):
        phase = actor.state.phase
        out = actor.on_clock(tick, frame_of(sim, tick)) or []
        if actor.state.phase == ServoPhase.DONE:
            phase = ServoPhase.DONE  # the episode's end: hold the arm where it is (a position command)
        for key, msg in out:
            if key == COMMAND_KEY:
                sim.apply_command(msg.mode, msg.names, msg.values)
                modes.append((phase, msg.mode))
        sim.step_control()
    assert {m for p, m in modes if p == ServoPhase.SERVO} == {"velocity"}
    assert {m for p, m in modes if p in (ServoPhase.GOAL, ServoPhase.START)} == {"position"}
    assert actor.state.explored == 0  # the analytic baseline learns nothing
    if actor.state.phase == ServoPhase.DONE:
        assert modes[-1] == (ServoPhase.DONE, "position")


def test_a_target_that_never_returns_ends_the_episode_as_lost() -> None:
    actor = servo("broyden", lost_ticks_max=20)

    def cover(tick: int, rgb: np.ndarray) -> np.ndarray:
        if actor.state.phase in (ServoPhase.SERVO, ServoPhase.LOST) and actor.state.iteration >= 5:
            rgb[:, :] = 128
        return rgb

    run = drive(actor, servo_sim(), 600, occlude=cover)
    assert run.episode is not None and run.episode.outcome == Outcome.LOST
    assert run.episode.lost_ticks == 20 and run.episode.iterations == 5


def test_a_singular_jacobian_is_truncated_and_its_condition_reported() -> None:
    # Nothing learned (no exploration, Broyden from zero): the pseudo-inverse of a zero matrix is zero, so the
    # servo commands no motion, reports the condition number as the cap, and ends as out of reach.
    actor = servo("broyden", explore_motions=0, reach_iterations=30)
    run = drive(actor, servo_sim(), 400)
    servoing = [s for s in run.statuses if s.phase == ServoPhase.SERVO]
    assert servoing and all(s.condition == 1e12 for s in servoing[1:])
    velocities = [m.values for t, m in run.commands if m.mode == "velocity"]
    assert velocities and all(np.all(np.isfinite(v)) and np.allclose(v, 0.0) for v in velocities)
    assert run.episode is not None and run.episode.outcome == Outcome.UNREACHABLE
