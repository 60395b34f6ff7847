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

Babbling stops when the learner says it is ``ready`` (it has learned); the babbler then stops commanding the
arm. Lockstep: the decision of tick ``k`` uses its tick frame (joints and eye features of tick ``k``, the
learner's progress of ``k - 1``), so the same seed gives the same motions.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.lockstep import TickFrame, port
from runtime.registry import register
from runtime.state import ActorState, RngScope, new_rng_state
from schemas.body import JOINTS_KEY, JointState, MotorCommand, command_key
from schemas.learning import BABBLING_KEY, PROGRESS_KEY, BabblingState, LearnerProgress
from schemas.vision import FEATURES_KEY, StereoFeatures

log = logging.getLogger(__name__)

COMMAND_KEY = command_key("babbler")
ARM = ("arm_1", "arm_2", "arm_3", "arm_4")
HAND = ("m_index", "m_thumb_rot", "m_thumb_close", "m_fingers")


class HandShapeBox(BaseModel):
    """One hand shape of the babbling repertoire: a box of hand motor targets [rad], ``lower``/``upper`` in the
    order of ``hand_motors``."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    lower: list[float] = Field(min_length=1)
    upper: list[float] = Field(min_length=1)

    @model_validator(mode="after")
    def _order(self) -> HandShapeBox:
        if len(self.lower) != len(self.upper) or any(lo > hi for lo, hi in zip(self.lower, self.upper, strict=True)):
            raise ValueError("a hand shape needs lower <= upper, one value per hand motor")
        return self


class BabblerConfig(ActorConfig):
    joints: list[str] = Field(default_factory=lambda: list(ARM), min_length=1)
    box_lower: list[float] = Field(default_factory=lambda: [-0.785, -0.74, -0.535, -1.57])
    box_upper: list[float] = Field(default_factory=lambda: [-0.495, -0.19, 0.0, -1.22])
    hand_motors: list[str] = Field(default_factory=lambda: list(HAND))
    hand_range: tuple[float, float] = (0.0, 1.2)
    hand_shapes: list[HandShapeBox] = Field(default_factory=list, description="hand targets drawn in these "
                                            "boxes (one picked at random per move) instead of hand_range: the "
                                            "shapes of the robot's grasp repertoire, for the hand map (section 2.2)")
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
        if any(len(h.lower) != len(self.hand_motors) for h in self.hand_shapes):
            raise ValueError("every hand shape needs one value per hand motor")
        return self


def min_jerk(s: float) -> float:
    """Minimum-jerk time scaling ``10 s^3 - 15 s^4 + 6 s^5`` of ``s`` in [0, 1]."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


class BabblerState(ActorState):
    rng: dict[str, Any]
    ready: bool = False
    start: list[float] | None = None
    """The current move's start and target postures [rad], in ``joints`` order."""
    target: list[float] | None = None
    hand_target: list[float] = []
    step: int = 0
    lost_run: int = 0
    last_seen: list[float] | None = None
    avoid: list[list[float]] = []
    retreats: int = 0
    moves: int = 0


class BabblerFrame(TickFrame):
    joints: JointState | None = port(JOINTS_KEY)
    features: StereoFeatures | None = port(FEATURES_KEY)
    progress: LearnerProgress | None = port(PROGRESS_KEY, lag=1)


@register
class Babbler(Actor):
    """Random minimum-jerk moves in a joint box, retreating from where the eyes lose the hand."""

    name = "babbler"
    Frame = BabblerFrame
    State = BabblerState
    state: BabblerState
    outputs = (COMMAND_KEY, BABBLING_KEY)
    Config = BabblerConfig

    def __init__(self, config: BabblerConfig | None = None) -> None:
        super().__init__(config)
        self.config: BabblerConfig
        c = self.config
        self.lower, self.upper = np.array(c.box_lower), np.array(c.box_upper)
        self.state = BabblerState(rng=new_rng_state(c.seed), hand_target=[0.0] * len(c.hand_motors))

    # ------------------------------------------------------------------------------------------ the work

    def _draw(self, rng: np.random.Generator) -> np.ndarray:
        for _ in range(50):
            q = self.lower + rng.random(len(self.lower)) * (self.upper - self.lower)
            if all(np.linalg.norm(q - np.asarray(a)) > self.config.avoid_radius for a in self.state.avoid):
                return q
        return q

    def _new_move(self, tick: int, rng: np.random.Generator, start: np.ndarray, target: np.ndarray,
                  exploring: bool) -> Outputs:
        st = self.state
        st.start, st.target, st.step = [float(x) for x in start], [float(x) for x in target], 0
        st.moves += 1
        shapes = self.config.hand_shapes
        if shapes:
            box = shapes[int(rng.integers(len(shapes)))]
            lo, hi = np.asarray(box.lower), np.asarray(box.upper)
        else:
            lo, hi = self.config.hand_range
        st.hand_target = [float(x) for x in lo + rng.random(len(self.config.hand_motors)) * (hi - lo)]
        return [(BABBLING_KEY, BabblingState(tick=tick, target=st.target, joints=list(self.config.joints),
                                             exploring=exploring, retreats=st.retreats))]

    def on_clock(self, tick: int, frame: TickFrame) -> Outputs:
        """Tick k: what the joints and the eyes said of tick k (and the learner of k - 1) -> the command."""
        assert isinstance(frame, BabblerFrame)
        st = self.state
        if frame.progress is not None and frame.progress.phase == "ready":
            st.ready = True
        if st.ready and self.config.stop_when_ready:
            return None
        if frame.joints is None:
            return None
        q = dict(zip(frame.joints.names, frame.joints.q.to_numpy().tolist(), strict=False))
        if not all(j in q for j in self.config.joints):
            return None
        q_now = np.array([q[j] for j in self.config.joints])
        out: list[Any] = []
        lost = frame.features is None or frame.features.lost
        st.lost_run = st.lost_run + 1 if lost else 0
        if not lost:
            st.last_seen = [float(x) for x in q_now]
        with RngScope(st) as rng:
            if st.target is None:
                out += self._new_move(tick, rng, q_now, self._draw(rng), True)
            elif st.lost_run >= self.config.lost_ticks and st.last_seen is not None and st.step > 0:
                # The eyes lost the hand: remember where, and go back towards where it was seen.
                st.retreats += 1
                st.avoid = (st.avoid + [list(st.target)])[-self.config.max_avoid:] if self.config.max_avoid else []
                out += self._new_move(tick, rng, q_now, 0.5 * (np.asarray(st.last_seen) + q_now), False)
                st.lost_run = 0
            elif st.step >= self.config.move_ticks:
                out += self._new_move(tick, rng, np.asarray(st.target), self._draw(rng), True)
        st.step += 1
        assert st.start is not None and st.target is not None
        s = min_jerk(st.step / self.config.move_ticks)
        # Targets lie in the box; the path is not clipped, so the first move from a start posture outside
        # the box (HOME) enters it smoothly instead of jumping to its edge.
        start = np.asarray(st.start)
        cmd = start + s * (np.asarray(st.target) - start)
        names = list(self.config.joints) + list(self.config.hand_motors)
        values = [float(x) for x in cmd] + st.hand_target
        out.append((COMMAND_KEY, MotorCommand(mode="position", names=names, values=values)))
        return out
