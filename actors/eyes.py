"""The eyes: blob features from both eye images and the innate gaze reflexes (thesis 2.4.4, 3.1.1, 3.1.3).

On each complete image pair of one tick: the colour blobs of both eyes (:func:`skills.blobs.find_blobs`), the
target's stereo features ``y = [(u_l+u_r)/2, (v_l+v_r)/2, u_l-u_r]`` (:func:`skills.stereo.stereo_features`),
and the reflexes that keep the target fixated:

* **saccade**: the target is more than ``saccade_threshold_px`` from the image centre: pan and tilt jump by
  ``saccade_gain * atan(du/fx)`` and ``-saccade_gain * atan(dv/fy)``;
* **pursuit**: nearer than that: the same angles times ``pursuit_gain``;
* **vergence** (symmetric): both ``eye_left_verge`` and ``eye_right_verge`` change by
  ``vergence_gain * atan((u_l - u_r) / (2 fx))``, driving the disparity to zero.

Conventions (sim/README.md "Frames"): image ``u`` to the right, ``v`` down; positive pan looks to the robot's
right, positive tilt looks up, positive vergence turns each eye inward. So a target right of the centre
(``du > 0``) gives positive pan, one below it (``dv > 0``) negative tilt, and a crossed disparity
(``u_l > u_r``: the target is nearer than the fixation point) more vergence.

An :class:`~schemas.world.AttendGoal` on ``eyes/attend`` changes the colour they fixate (the near-space map's
search, section 3.1.1; None: back to the configured ``target``).

A :class:`~schemas.learning.GazeGoal` on ``eyes/goal`` with ``hold`` makes the eyes hold that gaze (mode
``holding``: no reflex) until a goal without ``hold`` releases them: the open-loop reach test looks where the
target was while the hand arrives (section 3.1.3).

Every ``metric_every`` pairs it publishes ``metrics/eyes/target_lost_fraction`` and ``fixating_fraction``
(cumulative).

A target missing from either eye is reported lost (``StereoFeatures.lost``, gaze mode ``searching``) and no
command is sent. Commands are absolute position targets (measured angle + correction) on
``body/command/eyes``. Gaze and fixation need a :class:`~schemas.body.JointState` with the four head joints;
before the first one only the blob and stereo features are published.
"""

from __future__ import annotations

import logging
import math

import numpy as np
from pydantic import Field, field_validator

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.inbox import KeepLatest
from runtime.lockstep import TickFrame, port
from runtime.registry import register
from runtime.state import ActorState
from schemas.base import Frozen, Message
from schemas.body import EYE_KEYS, JOINTS_KEY, EyeImage, JointState, MotorCommand, command_key
from schemas.learning import GAZE_GOAL_KEY, GazeGoal
from schemas.metrics import METRIC_KEY, Metric, metric_key
from schemas.vision import (
    BLOBS_KEY,
    FEATURES_KEY,
    FIXATION_KEY,
    GAZE_KEY,
    BlobFeatures,
    BlobObservation,
    FixationPoint,
    GazeMode,
    GazeState,
    StereoFeatures,
)
from schemas.world import ATTEND_KEY, AttendGoal
from skills.blobs import DEFAULT_RANGES, Blob, find_blobs
from skills.stereo import hand_direction, psi_from_vergence, stereo_features, triangulate_gaze, vergence_distance

log = logging.getLogger(__name__)

HEAD_JOINTS = ("head_pan", "head_tilt", "eye_left_verge", "eye_right_verge")
COMMAND_KEY = command_key("eyes")
_MIN_VERGENCE = 1e-6
"""Below this mean vergence [rad] the optical axes are taken as parallel: no fixation point."""


class Gains(Frozen):
    """Reflex gains. Pixel thresholds are distances of the mean target position from the image centre."""

    saccade_threshold_px: float = Field(40.0, gt=0, description="farther than this from the centre: a saccade")
    saccade_gain: float = Field(1.0, gt=0, le=1.5, description="fraction of the angular offset jumped")
    pursuit_gain: float = Field(0.3, gt=0, le=1.0, description="fraction of the angular offset per tick")
    vergence_gain: float = Field(0.5, gt=0, le=1.0, description="fraction of the half-disparity angle per tick")
    fixation_tolerance_px: float = Field(2.0, ge=0, description="offset and |disparity| under this: fixating")


class EyesConfig(ActorConfig):
    target: str = Field("green", description="colour to fixate (green: the hand marker)")
    baseline_m: float = Field(0.07, gt=0, description="interocular distance b [m]")
    gains: Gains = Gains()
    min_area: int = Field(20, ge=1, description="smallest blob [px] after the clean-up")
    metric_every: int = Field(30, ge=1, description="image pairs between two metric messages")

    @field_validator("target")
    @classmethod
    def _known_colour(cls, v: str) -> str:
        names = {r.name for r in DEFAULT_RANGES}
        if v not in names:
            raise ValueError(f"unknown colour {v!r}; known: {sorted(names)}")
        return v


def _observation(blob: Blob) -> BlobObservation:
    return BlobObservation(name=blob.name, u=blob.u, v=blob.v, area=blob.area, theta=blob.theta,
                           at_border=blob.at_border)


def _valid_rgb(msg: EyeImage) -> np.ndarray | None:
    rgb = msg.rgb.to_numpy()
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8 or rgb.shape[0] == 0 or rgb.shape[1] == 0:
        return None
    return rgb


class EyesState(ActorState):
    hold: GazeGoal | None = None
    """The gaze to hold (the open-loop reach test), None: the reflexes run."""
    attend: str | None = None
    """The colour to fixate instead of the configured target (``eyes/attend``: the near-space map's search)."""
    pairs_handled: int = 0
    pairs_dropped: int = 0
    target_lost: int = 0
    """Pairs where the target was missing from an eye."""
    fixating: int = 0


class EyesFrame(TickFrame):
    left: EyeImage | None = port(EYE_KEYS["left"])
    right: EyeImage | None = port(EYE_KEYS["right"])
    joints: JointState | None = port(JOINTS_KEY)


@register
class Eyes(Actor):
    """Blob and stereo features of both eyes, and the saccade / pursuit / vergence reflexes."""

    name = "eyes"
    inputs = {GAZE_GOAL_KEY: "on_goal", ATTEND_KEY: "on_attend"}
    Frame = EyesFrame
    State = EyesState
    state: EyesState
    # Out of lockstep, a slow eye keeps only the newest images (in lockstep at most one per eye waits).
    queue = {EYE_KEYS["left"]: KeepLatest(4), EYE_KEYS["right"]: KeepLatest(4)}
    outputs = (BLOBS_KEY, FEATURES_KEY, GAZE_KEY, FIXATION_KEY, COMMAND_KEY, METRIC_KEY)
    Config = EyesConfig

    def __init__(self, config: EyesConfig | None = None) -> None:
        super().__init__(config)
        self.config: EyesConfig
        self._joints: dict[str, float] | None = None

    # ------------------------------------------------------------------------------------------ inputs

    def _read_joints(self, msg: JointState) -> dict[str, float] | None:
        q = msg.q.to_numpy()
        if q.ndim != 1 or len(q) != len(msg.names):
            log.warning("eyes: joint state with %d names and q of shape %s ignored", len(msg.names), q.shape)
            return None
        by_name = dict(zip(msg.names, (float(x) for x in q), strict=True))
        missing = [j for j in HEAD_JOINTS if j not in by_name]
        if missing or not all(math.isfinite(by_name[j]) for j in HEAD_JOINTS):
            log.warning("eyes: joint state without finite %s ignored", missing or HEAD_JOINTS)
            return None
        return {j: by_name[j] for j in HEAD_JOINTS}

    def on_goal(self, msg: GazeGoal) -> Outputs:
        self.state.hold = msg if msg.hold else None
        log.debug("eyes: gaze goal from %s: %s", msg.header.source if msg.header else "?",
                  "hold" if msg.hold else "released")
        return None

    def on_attend(self, msg: AttendGoal) -> Outputs:
        if msg.colour is not None and msg.colour not in {r.name for r in DEFAULT_RANGES}:
            log.warning("eyes: attend to unknown colour %r ignored", msg.colour)
            return None
        self.state.attend = msg.colour
        return None

    @property
    def target(self) -> str:
        """The colour being fixated: the one attended to, else the configured target."""
        return self.state.attend or self.config.target

    def on_clock(self, tick: int, frame: TickFrame) -> Outputs:
        """Tick k's images and joints: features, gaze and the reflex command; an incomplete pair gives none."""
        assert isinstance(frame, EyesFrame)
        self._joints = self._read_joints(frame.joints) if frame.joints is not None else None
        left, right = frame.left, frame.right
        if left is None or right is None or left.eye != "left" or right.eye != "right":
            self.state.pairs_dropped += 1
            log.warning("eyes: tick %d has no complete image pair (%s); no features for it", tick,
                        ", ".join(frame.missing) or "an image of the wrong eye")
            return None
        return self.process(left, right)

    # ------------------------------------------------------------------------------------------ the work

    def process(self, left: EyeImage, right: EyeImage) -> list[tuple[str, Message]]:
        """Features, gaze state and (if the target is seen by both eyes) the reflex command for one pair."""
        tick = left.tick
        rgb_l, rgb_r = _valid_rgb(left), _valid_rgb(right)
        if rgb_l is None or rgb_r is None:
            log.warning("eyes: tick %d has an image that is not H x W x 3 uint8; no features", tick)
            self.state.pairs_dropped += 1
            return []
        self.state.pairs_handled += 1
        blobs_l = find_blobs(rgb_l, DEFAULT_RANGES, min_area=self.config.min_area)
        blobs_r = find_blobs(rgb_r, DEFAULT_RANGES, min_area=self.config.min_area)
        names = list(dict.fromkeys([*blobs_l, *blobs_r]))
        out: list[tuple[str, Message]] = [(BLOBS_KEY, BlobFeatures(
            tick=tick,
            left=[_observation(b) for b in blobs_l.values() if b is not None],
            right=[_observation(b) for b in blobs_r.values() if b is not None],
            lost=[n for n in names if blobs_l.get(n) is None and blobs_r.get(n) is None],
            camera=(left.fx, left.fy, left.cx, left.cy),
        ))]
        target = self.target
        bl, br = blobs_l.get(target), blobs_r.get(target)
        features = stereo_features(bl, br)
        y = None if features is None else (float(features[0]), float(features[1]), float(features[2]))
        target_gaze = None if y is None or self._joints is None else self._target_gaze(left, right, y)
        out.append((FEATURES_KEY, StereoFeatures(tick=tick, target=target, y=y, lost=y is None,
                                                 target_gaze=target_gaze)))
        if self._joints is None:
            return out
        mode: GazeMode = "searching"
        command = None
        if self.state.hold is not None:
            h = self.state.hold
            mode = "holding"
            command = MotorCommand(mode="position", names=list(HEAD_JOINTS),
                                   values=[h.pan, h.tilt, h.vergence, h.vergence])
        elif bl is not None and br is not None:
            mode, command = self._reflex(left, right, bl, br)
        j = self._joints
        vergence = 0.5 * (j["eye_left_verge"] + j["eye_right_verge"])
        out.append((GAZE_KEY, GazeState(tick=tick, pan=j["head_pan"], tilt=j["head_tilt"], vergence=vergence,
                                        mode=mode)))
        out.append((FIXATION_KEY, self._fixation(tick)))
        if command is not None:
            out.append((COMMAND_KEY, command))
        self.state.target_lost += y is None
        self.state.fixating += mode == "fixating"
        if self.state.pairs_handled % self.config.metric_every == 0:
            n = self.state.pairs_handled
            out += [(metric_key(self.name, "target_lost_fraction"),
                     Metric(name="target_lost_fraction", value=self.state.target_lost / n)),
                    (metric_key(self.name, "fixating_fraction"),
                     Metric(name="fixating_fraction", value=self.state.fixating / n))]
        return out

    def _target_gaze(self, left: EyeImage, right: EyeImage, y: tuple[float, float, float]) -> tuple[float, ...]:
        j = self._joints
        assert j is not None
        fx, fy = 0.5 * (left.fx + right.fx), 0.5 * (left.fy + right.fy)
        cx, cy = 0.5 * (left.cx + right.cx), 0.5 * (left.cy + right.cy)
        az, el = hand_direction(j["head_pan"], j["head_tilt"], y[0], y[1], fx, fy, cx, cy)
        vergence = 0.5 * (j["eye_left_verge"] + j["eye_right_verge"]) + math.atan2(0.5 * y[2], fx)
        return (az, el, vergence)

    def _reflex(self, left: EyeImage, right: EyeImage, bl: Blob, br: Blob) -> tuple[GazeMode, MotorCommand]:
        g = self.config.gains
        du = 0.5 * ((bl.u - left.cx) + (br.u - right.cx))
        dv = 0.5 * ((bl.v - left.cy) + (br.v - right.cy))
        disparity = bl.u - br.u
        fx, fy = 0.5 * (left.fx + right.fx), 0.5 * (left.fy + right.fy)
        pan_err, tilt_err = math.atan2(du, fx), -math.atan2(dv, fy)  # +pan looks right (+u), +tilt up (-v)
        offset = math.hypot(du, dv)
        if offset > g.saccade_threshold_px:
            mode: GazeMode = "saccade"
            gain = g.saccade_gain
        else:
            tol = g.fixation_tolerance_px
            mode = "pursuit" if offset > tol else ("verging" if abs(disparity) > tol else "fixating")
            gain = g.pursuit_gain
        d_verge = g.vergence_gain * math.atan2(0.5 * disparity, fx)  # u_l > u_r: nearer, turn both eyes inward
        j = self._joints
        assert j is not None
        values = [j["head_pan"] + gain * pan_err, j["head_tilt"] + gain * tilt_err,
                  j["eye_left_verge"] + d_verge, j["eye_right_verge"] + d_verge]
        return mode, MotorCommand(mode="position", names=list(HEAD_JOINTS), values=values)

    def _fixation(self, tick: int) -> FixationPoint:
        j = self._joints
        assert j is not None
        v_l, v_r = j["eye_left_verge"], j["eye_right_verge"]
        vergence = 0.5 * (v_l + v_r)
        if not _MIN_VERGENCE < vergence < math.pi / 2.0:
            return FixationPoint(tick=tick, valid=False)
        b = self.config.baseline_m
        try:
            # Each eye's pan from straight ahead, positive to the left: the left eye turns inward = right.
            x, y, z = triangulate_gaze(b, -v_l, v_r)
        except ValueError:
            return FixationPoint(tick=tick, valid=False)
        d = vergence_distance(b, psi_from_vergence(vergence))
        return FixationPoint(tick=tick, x=x, y=y, z=z, distance=d, valid=True)
