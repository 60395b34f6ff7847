"""Servo domain: the eye-to-hand visual servo of thesis section 2.4 (task sequencing with learned Jacobians).

Per control tick the servo publishes a :class:`ServoStatus` on ``servo/status``: its phase, the tasks in the stack,
each task's error norm and the condition number of the stacked Jacobian. At the end of an episode (all tasks
converged, the target out of reach, or the iteration limit) it publishes one :class:`ServoEpisode` on
``servo/episode``: every iteration's task errors and condition numbers, from which the experiments of section
2.4.4 (figures 2.11, 2.13 and 2.14) are computed.

Units of a task's error norm: ``centering`` and ``zoom`` in pixels, ``orientation`` in radians, ``perspective``
dimensionless (normalised third-order moments, :mod:`skills.moments`).
"""

from __future__ import annotations

from enum import StrEnum

from pydantic import Field

from schemas.base import Message, NDArray
from schemas.registry import KEYS


class ServoPhase(StrEnum):
    """Where an episode is: the goal posture is shown and its features recorded (``goal``), small random motions
    teach the estimator (``explore``), the arm goes to the start posture (``start``), the servo runs (``servo``) or
    holds while the target is not seen (``lost``), and the episode is over (``done``)."""

    GOAL = "goal"
    EXPLORE = "explore"
    START = "start"
    SERVO = "servo"
    LOST = "lost"
    DONE = "done"


class ServoLaw(StrEnum):
    """The three control laws of Experiment 3 (Fig. 2.14)."""

    SEQUENCING = "sequencing"  #: a task joins the stack when the tasks in it have converged (eqs. 2.21-2.25)
    ALL_AT_ONCE = "all_at_once"  #: the same stack with every task active from the first iteration
    FULL_TASK = "full_task"  #: one task of all the features: classical visual servoing, no priorities


class Outcome(StrEnum):
    CONVERGED = "converged"
    UNREACHABLE = "unreachable"  #: not converged within ``reach_iterations``
    LOST = "lost"  #: the target left the view and did not come back within ``lost_ticks_max``
    RUNNING = "running"


class ServoStatus(Message):
    """One control tick of the servo."""

    tick: int = Field(ge=0)
    impl: str
    law: ServoLaw
    phase: ServoPhase
    iteration: int = Field(ge=0, description="servo iterations so far (ticks in phase servo)")
    active: list[str] = Field(description="the tasks in the stack, highest priority first")
    errors: list[float] | None = Field(None, description="||e_i|| per configured task; None while lost")
    condition: float | None = Field(None, ge=0, description="condition number of the stacked active Jacobian")
    lost_reason: str | None = None
    jacobian: NDArray | None = Field(None, description="every task's Jacobian stacked (sum m_i x n), as learned")


class ServoEpisode(Message):
    """One whole servo episode (the data of figures 2.11-2.14)."""

    impl: str
    law: ServoLaw
    tasks: list[str]
    outcome: Outcome
    explore_motions: int = Field(ge=0)
    iterations: int = Field(ge=0)
    task_start: list[int] = Field(description="per task, the iteration it joined the stack (-1: never)")
    errors: list[list[float]] = Field(description="per iteration, ||e_i|| per task (all tasks, active or not)")
    centering_px: list[list[float]] = Field(description="per iteration, the centering error (x_g, y_g) [px]")
    condition_active: list[float] = Field(description="per iteration, cond of the stacked active Jacobian")
    condition_all: list[float] = Field(description="per iteration, cond of all tasks' Jacobians stacked")
    condition_all_equilibrated: list[float] = Field(
        default_factory=list, description="the same with every row scaled to unit norm (independent of units)")
    lost_ticks: int = Field(0, ge=0, description="servo ticks spent holding with the target lost")
    swaps: list[int] = Field(default_factory=list, description="iterations where the estimator changed")


STATUS_KEY = KEYS.declare("servo/status", ServoStatus)
EPISODE_KEY = KEYS.declare("servo/episode", ServoEpisode)
