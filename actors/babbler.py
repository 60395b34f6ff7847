"""Motor babbling: exploratory arm and hand motions that produce <perception, action> pairs (thesis 2.3.3, 3.1).

Strategy. The babbler knows nothing of its kinematics; it knows its joint limits and a comfortable posture to
start from (the body's initial one). It explores a joint-space *box* around that posture (per-joint
``box_lower..box_upper``; the thesis moves each joint over about 0.55 rad): it draws a random target posture
uniformly in the box and moves to it along a minimum-jerk path of ``move_ticks`` ticks (smooth, so the eyes'
pursuit keeps the hand in view and every tick is a usable sample, as in the thesis' Fig. 2.6), then draws the
next one. The hand motors babble along (a new random closure with each target) so the hand map sees many
hand shapes from many viewpoints. The eyes keep foveating the hand (their innate reflex).

What it senses steers it: when the eyes report the hand lost for ``lost_ticks`` consecutive ticks, the current
target is abandoned and the arm *retreats* halfway back to the last posture where the hand was seen; postures
it had to retreat from are remembered (up to ``max_avoid``) and later targets within ``avoid_radius`` of them
are redrawn. So exploration covers the part of the box the eyes can see without ever consulting the simulator's poses.

Babbling stops when the learner says it is ``ready`` (its sample budget is reached); the babbler then stops
commanding the arm. Lockstep: decisions at tick ``k`` use only messages of ticks before ``k`` (they have all
arrived), so the same seed gives the same motions.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
from pydantic import Field, model_validator

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.registry import register
from schemas.body import JOINTS_KEY, JointState, MotorCommand, command_key
from schemas.learning import BABBLING_KEY, PROGRESS_KEY, BabblingState, LearnerProgress
from schemas.vision import FEATURES_KEY, StereoFeatures

log = logging.getLogger(__name__)

COMMAND_KEY = command_key("babbler")
ARM = ("arm_1", "arm_2", "arm_3", "arm_4")
HAND = ("m_index", "m_thumb_rot", "m_thumb_close", "m_fingers")


class BabblerConfig(ActorConfig):
    joints: list[str] = Field(default_factory=lambda: list(ARM), min_length=1)
    box_lower: list[float] = Field(default_factory=lambda: [-0.785, -0.74, -0.535, -1.57])
    box_upper: list[float] = Field(default_factory=lambda: [-0.495, -0.19, 0.0, -1.22])
    hand_motors: list[str] = Field(default_factory=lambda: list(HAND))
    hand_range: tuple[float, float] = (0.0, 1.2)
    move_ticks: int = Field(24, ge=2, description="ticks per move between two targets")
    lost_ticks: int = Field(6, ge=1, description="hand lost this long: abandon the target and retreat")
    avoid_radius: float = Field(0.15, ge=0, description="joint-space radius around postures retreated from [rad]")
    max_avoid: int = Field(64, ge=0)
    seed: int = 0
    stop_when_ready: bool = True

    @model_validator(mode="after")
    def _box(self) -> BabblerConfig:
        if not len(self.box_lower) == len(self.box_upper) == len(self.joints):
            raise ValueError("joints, box_lower and box_upper must have the same length")
        if any(lo >= hi for lo, hi in zip(self.box_lower, self.box_upper, strict=True)):
            raise ValueError("every box_lower must be below its box_upper")
        return self


def min_jerk(s: float) -> float:
    """Minimum-jerk time scaling ``10 s^3 - 15 s^4 + 6 s^5`` of ``s`` in [0, 1]."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


@register
class Babbler(Actor):
    """Random minimum-jerk moves in a joint box, retreating from where the eyes lose the hand."""

    name = "babbler"
    inputs = {JOINTS_KEY: "on_joints", FEATURES_KEY: "on_features", PROGRESS_KEY: "on_progress"}
    outputs = (COMMAND_KEY, BABBLING_KEY)
    Config = BabblerConfig

    def __init__(self, config: BabblerConfig | None = None) -> None:
        super().__init__(config)
        self.config: BabblerConfig
        c = self.config
        self.lower, self.upper = np.array(c.box_lower), np.array(c.box_upper)
        self.rng = np.random.default_rng(c.seed)
        self.q_measured: dict[int, np.ndarray] = {}
        self.lost_at: dict[int, bool] = {}
        self.ready = False
        self.start: np.ndarray | None = None  # the move's start and target postures
        self.target: np.ndarray | None = None
        self.hand_target: list[float] = [0.0] * len(c.hand_motors)
        self.step = 0
        self.lost_run = 0
        self.last_seen: np.ndarray | None = None
        self.avoid: list[list[float]] = []
        self.retreats = 0
        self.moves = 0

    # ------------------------------------------------------------------------------------------ inputs

    def on_joints(self, msg: JointState) -> Outputs:
        q = dict(zip(msg.names, msg.q.to_numpy().tolist(), strict=False))
        if all(j in q for j in self.config.joints):
            self.q_measured[msg.tick] = np.array([q[j] for j in self.config.joints])
        return None

    def on_features(self, msg: StereoFeatures) -> Outputs:
        self.lost_at[msg.tick] = msg.lost
        return None

    def on_progress(self, msg: LearnerProgress) -> Outputs:
        self.ready = self.ready or msg.phase == "ready"
        return None

    # ------------------------------------------------------------------------------------------ the work

    def _draw(self) -> np.ndarray:
        for _ in range(50):
            q = self.lower + self.rng.random(len(self.lower)) * (self.upper - self.lower)
            if all(np.linalg.norm(q - np.asarray(a)) > self.config.avoid_radius for a in self.avoid):
                return q
        return q

    def _new_move(self, tick: int, start: np.ndarray, target: np.ndarray, exploring: bool) -> Outputs:
        self.start, self.target, self.step = start, target, 0
        self.moves += 1
        lo, hi = self.config.hand_range
        self.hand_target = [float(x) for x in lo + self.rng.random(len(self.config.hand_motors)) * (hi - lo)]
        return [(BABBLING_KEY, BabblingState(tick=tick, target=[float(x) for x in target],
                                             joints=list(self.config.joints), exploring=exploring,
                                             retreats=self.retreats))]

    def on_clock(self, tick: int) -> Outputs:
        prev = tick - 1
        # Only ticks before this one: all their messages are in (lockstep), whatever the wall clock did.
        for d in (self.q_measured, self.lost_at):
            for t in [t for t in d if t < prev - 2]:
                del d[t]
        if self.ready and self.config.stop_when_ready:
            return None
        q_prev = self.q_measured.get(prev)
        if q_prev is None:
            return None
        out: list[Any] = []
        lost = self.lost_at.get(prev, True)
        self.lost_run = self.lost_run + 1 if lost else 0
        if not lost:
            self.last_seen = q_prev
        if self.target is None:
            out += self._new_move(tick, q_prev, self._draw(), True)
        elif self.lost_run >= self.config.lost_ticks and self.last_seen is not None and self.step > 0:
            # The eyes lost the hand: remember where, and go back towards where it was seen.
            self.retreats += 1
            self.avoid = (self.avoid + [[float(x) for x in self.target]])[-self.config.max_avoid:] \
                if self.config.max_avoid else []
            out += self._new_move(tick, q_prev, 0.5 * (self.last_seen + q_prev), False)
            self.lost_run = 0
        elif self.step >= self.config.move_ticks:
            out += self._new_move(tick, self.target, self._draw(), True)
        self.step += 1
        assert self.start is not None and self.target is not None
        s = min_jerk(self.step / self.config.move_ticks)
        # Targets lie in the box; the path is not clipped, so the first move from a start posture outside
        # the box (HOME) enters it smoothly instead of jumping to its edge.
        q = self.start + s * (self.target - self.start)
        names = list(self.config.joints) + list(self.config.hand_motors)
        values = [float(x) for x in q] + self.hand_target
        out.append((COMMAND_KEY, MotorCommand(mode="position", names=names, values=values)))
        return out

    # ------------------------------------------------------------------------------------------ state

    def state_dict(self) -> dict[str, Any]:
        return {
            "rng": self.rng.bit_generator.state, "ready": self.ready,
            "start": None if self.start is None else self.start.tolist(),
            "target": None if self.target is None else self.target.tolist(),
            "hand_target": self.hand_target, "step": self.step, "lost_run": self.lost_run,
            "last_seen": None if self.last_seen is None else self.last_seen.tolist(),
            "avoid": self.avoid, "retreats": self.retreats, "moves": self.moves,
            # The inputs of ticks not acted on yet: a restart between two ticks continues identically.
            "q_measured": {str(t): q.tolist() for t, q in self.q_measured.items()},
            "lost_at": {str(t): v for t, v in self.lost_at.items()},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state["rng"]
        self.ready = bool(state["ready"])
        def arr(v: Any) -> np.ndarray | None:
            return None if v is None else np.asarray(v, dtype=float)

        self.start, self.target, self.last_seen = arr(state["start"]), arr(state["target"]), arr(state["last_seen"])
        self.hand_target = list(state["hand_target"])
        self.step, self.lost_run = int(state["step"]), int(state["lost_run"])
        self.avoid, self.retreats, self.moves = list(state["avoid"]), int(state["retreats"]), int(state["moves"])
        self.q_measured = {int(t): np.asarray(q, dtype=float) for t, q in state.get("q_measured", {}).items()}
        self.lost_at = {int(t): bool(v) for t, v in state.get("lost_at", {}).items()}
