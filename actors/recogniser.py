"""The recogniser: Bayesian grasp recognition, canonical and mirror neurons (thesis sections 3.2.3-3.2.4, issue 11).

The robot watches the demonstrator grasp (the teacher's demonstrations, ``teacher/cue``) with its own eyes:

1. **The object** it watches is the largest object-coloured blob of the left eye (one object is on the table
   during a demonstration); the recogniser has the eyes fixate it (``eyes/attend``). Its id (the colour) is ``O``.
2. **The hand** (:func:`skills.skin.find_hand`): skin by colour clustering in Y-Cr-Cb (the skin model is fitted,
   once, on the first image of a demonstration, :func:`skills.skin.fit_skin_model`), the component nearest the
   object, its bounding box from the projections, the scale-normalised crop (``crop_size`` pixels). Only a hand at
   the object counts (its nearest pixel within the object's blob radius plus ``near_px``): the grasp, not the reach.
   No hand, no posterior (no guessing).
   With ``frames`` = ``held``, a frame counts only while the hand holds the object, which is section 4.2's two
   signs of a grasp: the object is lifted, ``lift_m`` above where it lay (its height from both eyes' blobs,
   :func:`skills.task_view.object_positions`), or the hand at it hides it (its blob gone from the left eye); and in
   either case the visuo-motor map reads that hand as closed (``closed_min_rad``: the open hand hides a small object
   too, coming down to it, letting go of it and withdrawing, and the object put down under it still counts as
   lifted until it is seen again). So the frames are of the grasp and not of the reach, the put-down or the open
   hand letting go.
3. **Features**: ``visual`` (PCA of the crops, ``components``) or ``motor``: the hand motors that the visuo-motor map
   reads off the crop (mirror neurons). The map (``hand_map``) is the learner's, learned by self-observation of the
   robot's own hand (``learner/model/hand_map``, section 2.2), or (``mirror``) the one this actor learns in the
   caregiver's mirror game (the teacher's ``mirror`` demonstrations): the demonstrator reaches for the object with
   its hand copying the robot's, the robot's hand takes a new shape (``mirror_shapes``) every
   ``mirror_hold_ticks``, its arm held out of view (``mirror_rest``), and every crop of the other's hand is
   labelled with the robot's own hand motors (proprioception, ``body/motors``); the map is fitted when the first
   labelled or test demonstration starts, on all but a held-out ``mirror_heldout`` fraction, whose RMSE per motor
   is the map's report.
4. **Decision** (:class:`skills.grasp_bayes.GraspRecogniser`): the prior ``p(G | O)`` is the robot's own
   affordance table (``grasp/affordances``, canonical neurons; an object it never tried gets the uniform prior),
   the likelihood ``p(F | G, O)`` an adaptive Gaussian mixture per grasp and object, fitted on the labelled
   (``train``) demonstrations when the first ``test`` one starts; each frame of a test demonstration gives
   ``recogniser/posterior`` (eq. 3.1, the last ``window`` frames fused), its end ``recogniser/recognised`` (the MAP
   over its frames).

With ``table`` set (the ``table-3.2`` experiment) every demonstration is kept (its crops, label, object and view)
and, after the teacher's last one, :mod:`skills.grasp_protocols` runs Table 3.2's four protocols and the full-set
comparison on them; the report goes on ``experiment/report/table-3.2``.

State (checkpointed): the skin model, the prior, the visuo-motor map, the kept crops (float16) and their
sequences, the fitted recogniser and the current demonstration's fusion.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Iterator
from enum import StrEnum
from typing import Any

import numpy as np
from pydantic import Field

from actors.babbler import HAND, HandShapeBox
from runtime.actor import Actor, ActorConfig, Outputs
from runtime.lockstep import TickFrame, port
from runtime.registry import register
from runtime.state import ActorState, Array
from schemas.base import Frozen, Message, NDArray
from schemas.body import EYE_KEYS, JOINTS_KEY, MOTORS_KEY, EyeImage, JointState, MotorCommand, MotorState, command_key
from schemas.grasp import AFFORDANCES_KEY, Affordances, GraspType
from schemas.learning import GAZE_GOAL_KEY, MODEL_KEY, REPORT_KEY, ExperimentReport, GazeGoal, ModelMessage, report_key
from schemas.metrics import METRIC_KEY, Metric, metric_key
from schemas.recognition import (
    CUE_KEY,
    LIKELIHOOD_KEY,
    POSTERIOR_KEY,
    RECOGNISED_KEY,
    CueEvent,
    DemonstrationCue,
    DemoPhase,
    GraspLikelihoodModel,
    GraspPosterior,
    GraspRecognised,
    MixtureKernel,
)
from schemas.vision import BLOBS_KEY, BlobFeatures
from schemas.world import ATTEND_KEY, AttendGoal
from skills import grasp_bayes, grasp_protocols, skin, task_view
from skills.hand_map import HandMap, HandPCA

log = logging.getLogger(__name__)


class FeatureSpace(StrEnum):
    VISUAL = "visual"
    MOTOR = "motor"


class HandMapSource(StrEnum):
    """Where the motor features' visuo-motor map comes from."""

    SELF = "self"  #: the learner's, from the robot's own hand (section 2.2's self-observation)
    MIRROR = "mirror"  #: this actor's, from the mirror game: the other's hand labelled with the robot's own motors


class FrameRule(StrEnum):
    """Which frames of a demonstration count."""

    NEAR = "near"  #: the hand at the object
    HELD = "held"  #: the hand at the object and the object lifted: the grasp held


def _mirror_shapes() -> list[HandShapeBox]:
    # the robot's own grasps' closures (the recognition config's babbling shapes), the open hand and anything
    return [HandShapeBox(lower=[0.8, 1.2, 0.4, 0.9], upper=[1.57, 1.57, 1.57, 1.57]),
            HandShapeBox(lower=[0.4, 1.2, 0.2, 0.0], upper=[1.1, 1.57, 1.0, 0.35]),
            HandShapeBox(lower=[0.0, 0.0, 0.0, 0.0], upper=[0.3, 0.5, 0.3, 0.3]),
            HandShapeBox(lower=[0.0, 0.0, 0.0, 0.0], upper=[1.57, 1.57, 1.57, 1.57])]


class RecogniserConfig(ActorConfig):
    features: FeatureSpace = Field(FeatureSpace.MOTOR, description="what the likelihood models (Exp. IV: motor)")
    components: int = Field(5, ge=1, le=64, description="visual features: PCA components (thesis: 5)")
    crop_size: tuple[int, int] = Field((16, 16), description="the scale-normalised hand crop [px] (the "
                                                             "visuo-motor map's input size)")
    window: int = Field(60, ge=1, description="frames fused (the thesis' N + 1; 60: 2 s at 30 Hz)")
    use_prior: bool = Field(True, description="the affordances as the prior (False: uniform)")
    k_max: int = Field(4, ge=1, description="most mixture kernels per grasp and object")
    fit_frames: int = Field(60, ge=2, description="most training frames per grasp and object the mixtures are "
                                                   "fitted on")
    near_px: float = Field(12.0, ge=0, description="a hand counts as at the object when its nearest pixel is within "
                                                   "the object's blob radius plus this [px]")
    min_hand_area: int = Field(30, ge=1, description="smallest skin component taken for a hand [px]")
    keep_every: int = Field(2, ge=1, description="keep every this many hand frames of a demonstration")
    object_colours: list[str] = Field(default_factory=lambda: ["red", "yellow", "blue"])
    look_at: tuple[float, float, float] = Field((0.0, -1.0, 0.055), description="the gaze (pan, tilt, vergence "
                                                "[rad]) held when a demonstration starts, until an object is in "
                                                "view: the table in front of the robot, where the caregiver shows")
    occluded_frames: int = Field(45, ge=0, description="frames the object may stay unseen (the hand covers it) "
                                                       "before its last place stops counting")
    prior_floor: float = Field(0.0, ge=0, description="epsilon of skills.grasp_bayes.prior (0: a grasp the robot "
                                                      "never achieved on an object is not recognised on it)")
    table: bool = Field(False, description="keep every demonstration and report table-3.2 after the last")
    frames: FrameRule = Field(FrameRule.NEAR, description="which frames count: the hand at the object, or also the "
                                                           "object lifted (held)")
    lift_m: float = Field(0.03, gt=0, description="frames 'held': the object this far above where it lay [m]")
    rest_frames: int = Field(5, ge=1, description="frames 'held': stereo sightings of the object at a "
                                                  "demonstration's start whose median height is where it lies")
    closed_min_rad: float = Field(0.8, ge=0, description="frames 'held': a lifted or hidden object counts only under "
                                                         "a hand the map reads as closed, its closing motors (all but "
                                                         "the thumb's rotation) summing to this [rad] (an open hand "
                                                         "reads below 0.25 on each, a precision grip 1.0-1.6 in all): "
                                                         "the open hand hides it too, coming down, letting go of it "
                                                         "and withdrawing, while it has not been seen put down")
    hand_map: HandMapSource = Field(HandMapSource.SELF, description="the motor features' visuo-motor map")
    hand_motors: list[str] = Field(default_factory=lambda: list(HAND), description="the map's outputs")
    mirror_shapes: list[HandShapeBox] = Field(default_factory=_mirror_shapes,
                                              description="the mirror game: boxes of hand motor targets [rad] "
                                                          "the robot's hand takes, one box at random per shape")
    mirror_hold_ticks: int = Field(10, ge=1, description="the mirror game: ticks per hand shape")
    mirror_rest: dict[str, float] = Field(
        default_factory=lambda: {"arm_1": -0.785, "arm_2": -1.3, "arm_3": -0.84, "arm_4": -1.2, "arm_5": -0.813,
                                 "arm_6": 0.067},
        description="the mirror game: the arm out to the side, its hand out of the eyes' view (the grasper's rest)")
    mirror_components: int = Field(30, ge=1, description="the mirror map's PCA components (section 2.2: 15; six "
                                                          "places of the other's hand take more)")
    mirror_hidden: int = Field(20, ge=1, description="the mirror map's hidden units per motor")
    map_noise: bool = Field(True, description="motor features: the likelihood is that of a measurement with the "
                                              "map's held-out error (its RMSE per motor, squared, added to every "
                                              "kernel's covariance: skills.grasp_bayes.with_feature_noise)")
    mirror_decay: float = Field(0.01, ge=0, description="the mirror map's weight decay (skills.mlp.MLP.fit): 20 "
                                                        "hidden units on six places overfit the places seen")
    mirror_heldout: float = Field(0.2, ge=0, lt=1, description="the mirror game's reaches held out for the map's "
                                                                "RMSE (whole reaches: its frames are much alike)")
    mirror_keep_every: int = Field(2, ge=1, description="the mirror game: keep every this many hand frames")
    seed: int = Field(0, ge=0)


class SequenceInfo(Frozen):
    sequence: int
    phase: DemoPhase
    view: int
    grasp: GraspType | None
    object: str | None = None


class RecogniserState(ActorState):
    skin: dict[str, Any] | None = None
    prior: dict[str, dict[str, float]] | None = None
    vmm: dict[str, Any] | None = None
    vmm_motors: list[str] = []
    """The map's outputs (the hand motors), which name the motor features."""
    vmm_rmse_rad: dict[str, float] = {}
    crops: Array = np.zeros((0, 256), dtype=np.float16)
    crop_seq: Array = np.zeros(0, dtype=np.int32)
    sequences: list[SequenceInfo] = []
    current: SequenceInfo | None = None
    seen: int = 0
    """Hand frames of the current demonstration (kept or not)."""
    last_object: tuple[float, float, float] | None = None
    """(u, v, radius) [px] of the watched object when last seen in the left eye."""
    unseen: int = 0
    """Frames since then."""
    start_tick: int = -1
    """The tick of the current demonstration's start cue: the body applies the demonstration in the next tick's
    step, so frames up to this one still show the world before it (the previous object)."""
    model: dict[str, Any] | None = None
    """The fitted recogniser (:meth:`GraspRecogniser.to_dict`), None until a test demonstration needs it."""
    pca: dict[str, Any] | None = None
    fitted_on: int = 0
    """Training sequences the model was fitted on (refit when more have come)."""
    reported: bool = False
    mirror_crops: Array = np.zeros((0, 256), dtype=np.float16)
    """The mirror game's crops of the other's hand ..."""
    mirror_motors: Array = np.zeros((0, 4), dtype=np.float32)
    """... and the robot's own hand motors [rad] at each (the labels) ..."""
    mirror_seq: Array = np.zeros(0, dtype=np.int32)
    """... and the reach (demonstration sequence) of each."""
    mirror_fitted_on: int = 0
    """Mirror crops the map in ``vmm`` was fitted on (0: none)."""
    mirror_fit_pending: int = 0
    """Mirror crops a fit under way is on (0: none; it goes a part per tick)."""
    rest_z: list[float] = []
    """Frames 'held': the object's heights [m, head-base frame] seen at the demonstration's start."""
    lifted: bool = False
    """Frames 'held': the object was lifted at its last stereo sighting."""


class RecogniserFrame(TickFrame):
    left: EyeImage | None = port(EYE_KEYS["left"])
    blobs: BlobFeatures | None = port(BLOBS_KEY)
    joints: JointState | None = port(JOINTS_KEY)
    motors: MotorState | None = port(MOTORS_KEY)


@register
class Recogniser(Actor):
    name = "recogniser"
    inputs = {CUE_KEY: "on_cue", AFFORDANCES_KEY: "on_affordances", MODEL_KEY: "on_model",
              report_key("hand-map"): "on_hand_map_report"}
    Frame = RecogniserFrame
    State = RecogniserState
    state: RecogniserState
    outputs = (ATTEND_KEY, GAZE_GOAL_KEY, POSTERIOR_KEY, RECOGNISED_KEY, LIKELIHOOD_KEY, METRIC_KEY, REPORT_KEY,
               command_key("recogniser"))
    Config = RecogniserConfig
    checkpoint_on = "clock"

    def __init__(self, config: RecogniserConfig | None = None) -> None:
        super().__init__(config)
        self.config: RecogniserConfig
        c = self.config
        self.state.crops = np.zeros((0, c.crop_size[0] * c.crop_size[1]), dtype=np.float16)
        self.state.mirror_crops = np.zeros((0, c.crop_size[0] * c.crop_size[1]), dtype=np.float16)
        self.state.mirror_motors = np.zeros((0, len(c.hand_motors)), dtype=np.float32)
        if any(len(b.lower) != len(c.hand_motors) or len(b.upper) != len(c.hand_motors) for b in c.mirror_shapes):
            raise ValueError(f"recogniser: every mirror shape needs {len(c.hand_motors)} lower and upper values "
                             f"({', '.join(c.hand_motors)})")
        self._rec: grasp_bayes.GraspRecogniser | None = None
        self._vmm: HandMap | None = None
        self._mirror_fit: tuple[HandMap, Iterator[int], np.ndarray, np.ndarray, int, int] | None = None

    # ------------------------------------------------------------------------------------------ events

    def on_affordances(self, msg: Affordances) -> Outputs:
        """The canonical neurons: the robot's own p(G | O), by its object ids."""
        self.state.prior = grasp_bayes.affordance_table(msg)
        self._rec = None  # rebuilt with the new prior
        return None

    def on_model(self, msg: ModelMessage) -> Outputs:
        if self.config.hand_map == HandMapSource.MIRROR:
            return None  # its own map, from the mirror game
        if msg.map == "hand_map" and msg.kind == "hand_map":
            self.state.vmm = json.loads(msg.params_json)
            self.state.vmm_motors = list(msg.outputs)
            self._vmm = None
        return None

    def on_hand_map_report(self, msg: ExperimentReport) -> Outputs:
        """The learner's held-out RMSE of the visuo-motor map, per motor [rad], for the table's report."""
        if self.config.hand_map == HandMapSource.MIRROR:
            return None
        self.state.vmm_rmse_rad = {str(k): float(v) for k, v in json.loads(msg.data_json).get("rmse_rad", {}).items()}
        return None

    def on_cue(self, msg: DemonstrationCue) -> Outputs:
        st = self.state
        if msg.event == CueEvent.START:
            st.current = SequenceInfo(sequence=msg.sequence, phase=msg.phase, view=msg.view, grasp=msg.grasp)
            st.seen, st.last_object, st.unseen, st.rest_z, st.lifted = 0, None, 0, [], False
            st.start_tick = msg.header.tick if msg.header is not None and msg.header.tick is not None else -1
            if msg.phase != DemoPhase.MIRROR:
                self._fit_mirror_map()
            if self._recogniser_ready(msg.phase):
                assert self._rec is not None
                self._rec.reset()
            pan, tilt, verge = self.config.look_at  # look at the table until the object is in view
            return [(GAZE_GOAL_KEY, GazeGoal(hold=True, pan=pan, tilt=tilt, vergence=verge))]
        cur = st.current
        if cur is None or cur.sequence != msg.sequence:
            return None
        st.current = None
        st.sequences = [*st.sequences, cur]
        out: list[tuple[str, Message]] = [(metric_key(self.name, "demonstrations"),
                                           Metric(name="demonstrations", value=len(st.sequences)))]
        if cur.phase == DemoPhase.TEST and not self.config.table:
            out.append((RECOGNISED_KEY, self._recognised(cur)))
        if cur.phase == DemoPhase.TRAIN and not self.config.table and self._fit():
            # now, between demonstrations, not when the next one starts
            out.append((LIKELIHOOD_KEY, self._likelihood_message()))
        if msg.last and self.config.table and not st.reported:
            st.reported = True
            fits: dict[str, tuple[grasp_bayes.GraspRecogniser, FeatureSpace, int]] = {}
            report = self.table_report(fits)
            out += [(LIKELIHOOD_KEY, self._likelihood_message(rec, space, n, name))
                    for name, (rec, space, n) in fits.items()]
            out.append((report_key("table-3.2"), ExperimentReport(name="table-3.2", data_json=json.dumps(report))))
        return out

    # ------------------------------------------------------------------------------------------ frames

    def on_clock(self, tick: int, frame: TickFrame) -> Outputs:
        assert isinstance(frame, RecogniserFrame)
        self._mirror_fit_step()
        st, c = self.state, self.config
        cur = st.current
        if cur is None or frame.left is None or tick <= st.start_tick:
            return None
        out: list[tuple[str, Message]] = []
        k = tick - st.start_tick - 1  # ticks since the demonstration began
        # from a tick, not from the cue's handler: a tick's commands reach the body in the next tick, every run
        if cur.phase == DemoPhase.MIRROR and k >= 0 and k % c.mirror_hold_ticks == 0:
            out.append(self._mirror_shape(cur.sequence, k // c.mirror_hold_ticks))
        obj = self._object_blob(frame.blobs)
        if cur.object is None and obj is not None:  # found it: fixate it
            st.current = cur = cur.model_copy(update={"object": obj[0]})
            out += [(GAZE_GOAL_KEY, GazeGoal(hold=False)), (ATTEND_KEY, AttendGoal(colour=obj[0]))]
        if obj is not None and obj[0] == cur.object:
            st.last_object, st.unseen = (obj[1][0], obj[1][1], obj[2]), 0
        elif st.last_object is not None and st.unseen < c.occluded_frames:
            st.unseen += 1  # hidden by the hand that grasps it: where it was
            obj = (cur.object or "", (st.last_object[0], st.last_object[1]), st.last_object[2])
        else:
            return out
        if (c.frames == FrameRule.HELD and cur.phase != DemoPhase.MIRROR
                and not (st.unseen > 0 or self._held(frame, cur.object))):  # hidden by the hand at it: held
            return out
        rgb = frame.left.rgb.to_numpy()
        if st.skin is None:
            model = skin.fit_skin_model(rgb, seed=c.seed)
            if model is None:
                return out
            st.skin = model.to_dict()
        det = skin.find_hand(rgb, skin.SkinModel.from_dict(st.skin), near_uv=obj[1], size=c.crop_size,
                             min_area=c.min_hand_area, max_distance=obj[2] + c.near_px)
        if det is None:
            return out
        if cur.phase == DemoPhase.MIRROR:
            motors = self._hand_motors(frame.motors)
            st.seen += 1
            if motors is not None and (st.seen - 1) % c.mirror_keep_every == 0:  # the other's hand, the robot's motors
                st.mirror_crops = np.concatenate([st.mirror_crops, det.vector[None].astype(np.float16)])
                st.mirror_motors = np.concatenate([st.mirror_motors, motors[None].astype(np.float32)])
                st.mirror_seq = np.concatenate([st.mirror_seq, np.array([cur.sequence], dtype=np.int32)])
            return out
        if c.frames == FrameRule.HELD and not self._reads_closed(det.vector):
            return out  # an open hand does not hold it: coming down to it, letting go of it, withdrawing
        st.seen += 1
        if (st.seen - 1) % c.keep_every == 0:
            st.crops = np.concatenate([st.crops, det.vector[None].astype(np.float16)])
            st.crop_seq = np.concatenate([st.crop_seq, np.array([cur.sequence], dtype=np.int32)])
        if cur.phase == DemoPhase.TEST and not c.table and self._recogniser_ready(cur.phase):
            assert self._rec is not None
            f = self._features(det.vector[None])[0]
            post = self._rec.observe(f, cur.object)
            v = det.vector.reshape(c.crop_size[1], c.crop_size[0])
            crop = np.round(255 * (v - v.min()) / max(float(np.ptp(v)), 1e-9)).astype(np.uint8)
            out.append((POSTERIOR_KEY, GraspPosterior(sequence=cur.sequence, tick=tick, object=cur.object,
                                                      features=c.features.value, posterior=post,
                                                      frames_fused=self._rec.fusion.n_frames,
                                                      feature=NDArray.from_numpy(np.asarray(f, np.float64)),
                                                      crop=NDArray.from_numpy(crop))))
        return out

    def _held(self, frame: RecogniserFrame, colour: str | None) -> bool:
        """Frames 'held': is the object lifted ``lift_m`` above where it lay at the demonstration's start? Its
        height from both eyes' blobs; while the right eye does not see it, the last answer."""
        st, c = self.state, self.config
        if frame.joints is None or frame.blobs is None or frame.left is None or colour is None:
            return st.lifted
        angles = task_view.head_angles(dict(zip(frame.joints.names, frame.joints.q.to_numpy().tolist(),
                                                strict=True)))
        if angles is None:
            return st.lifted
        camera = (frame.left.fx, frame.left.fy, frame.left.cx, frame.left.cy)
        view = task_view.TaskViewConfig(objects={colour: colour}, min_area=15.0)
        p = task_view.object_positions(frame.blobs.left, frame.blobs.right, angles, camera, view).get(colour)
        if p is None:
            return st.lifted
        if len(st.rest_z) < c.rest_frames:
            st.rest_z = [*st.rest_z, p[2]]
            return False
        st.lifted = p[2] - float(np.median(st.rest_z)) >= c.lift_m
        return st.lifted

    def _reads_closed(self, vector: np.ndarray) -> bool:
        """Frames 'held': does the visuo-motor map read the hand as closed (its closing motors, all but the thumb's
        rotation, summing to ``closed_min_rad`` or more)? True without a map (nothing to tell by)."""
        vmm = self._vmm_map()
        motors = self.state.vmm_motors or self.config.hand_motors
        if vmm is None or len(vmm.mlps) != len(motors):
            return True
        reading = np.atleast_2d(vmm.predict(vector[None].astype(np.float64)))[0]
        closing = [i for i, m in enumerate(motors) if m != "m_thumb_rot"]
        return float(reading[closing].sum()) >= self.config.closed_min_rad

    def _hand_motors(self, motors: MotorState | None) -> np.ndarray | None:
        """The robot's own hand motor positions [rad] (``hand_motors`` order), None if one is missing."""
        if motors is None:
            return None
        pos = dict(zip(motors.names, motors.position.to_numpy().tolist(), strict=True))
        if any(m not in pos for m in self.config.hand_motors):
            return None
        return np.array([pos[m] for m in self.config.hand_motors], dtype=np.float64)

    def _mirror_shape(self, sequence: int, k: int) -> tuple[str, Message]:
        """The mirror game's ``k``-th hand shape of demonstration ``sequence`` (seeded by both: a replayed tick
        commands the same), with the arm held at ``mirror_rest``."""
        c = self.config
        rng = np.random.default_rng([c.seed, sequence, k])
        box = c.mirror_shapes[int(rng.integers(len(c.mirror_shapes)))]
        lo, hi = np.asarray(box.lower), np.asarray(box.upper)
        hand = lo + rng.random(len(lo)) * (hi - lo)
        names = list(c.mirror_rest) + list(c.hand_motors)
        return command_key(self.name), MotorCommand(mode="position", names=names,
                                                    values=[*c.mirror_rest.values(), *map(float, hand)])

    def _fit_mirror_map(self) -> None:
        """Start fitting the mirror game's map (``hand_map`` mirror) on the crops gathered so far, once more came
        since the last fit. The fit goes a part per tick (:meth:`_mirror_fit_step`: the PCA, then one MLP per
        motor), so that no tick takes long enough to stall the lockstep (the whole fit: 7-9 s here, and several
        times that under load)."""
        st, c = self.state, self.config
        n = len(st.mirror_crops)
        if c.hand_map != HandMapSource.MIRROR or n < 10 or n in (st.mirror_fitted_on, st.mirror_fit_pending):
            return
        st.mirror_fit_pending, self._mirror_fit = n, None
        self._mirror_fit_step()

    def _mirror_fit_step(self) -> None:
        """One part of the pending mirror-map fit; the last one installs the map. It is fitted on all but a
        held-out fraction of the reaches (every reach's frames are much alike, so a held-out frame would be a near
        copy of a training one), whose RMSE per motor is the map's report. After a restart the fit starts over
        (the same map: it is seeded)."""
        st, c = self.state, self.config
        n = st.mirror_fit_pending
        if not n:
            return
        if self._mirror_fit is None:
            X, Y = st.mirror_crops[:n].astype(np.float64), st.mirror_motors[:n].astype(np.float64)
            seq = st.mirror_seq[:n]
            reaches = np.unique(seq)
            held = np.random.default_rng(c.seed).permutation(reaches)[: int(round(c.mirror_heldout * len(reaches)))]
            is_test = np.isin(seq, held)
            if is_test.all():
                is_test[:] = False
            train = np.flatnonzero(~is_test)
            vmm = HandMap(size=c.crop_size, n_components=min(c.mirror_components, len(train) - 1),
                          n_hidden=c.mirror_hidden, seed=c.seed, decay=c.mirror_decay)
            self._mirror_fit = (vmm, vmm.fit_steps(X[train], Y[train]), X[is_test], Y[is_test], len(held),
                                len(reaches))
        vmm, steps, X_test, Y_test, n_held, n_reaches = self._mirror_fit
        if next(steps) > 0:
            return
        if len(X_test):
            rmse = np.sqrt(((vmm.predict(X_test) - Y_test) ** 2).mean(axis=0))
            st.vmm_rmse_rad = {m: float(r) for m, r in zip(c.hand_motors, rmse, strict=True)}
        st.vmm, st.vmm_motors, st.mirror_fitted_on, self._vmm = vmm.to_dict(), list(c.hand_motors), n, vmm
        st.mirror_fit_pending, self._mirror_fit = 0, None
        self._rec, st.model, st.fitted_on = None, None, 0  # a new map: the likelihood is refitted in its features
        log.info("recogniser: hand map fitted on %d mirror-game crops (held-out RMSE on %d of %d reaches: %s)",
                 n - len(X_test), n_held, n_reaches, {m: round(v, 3) for m, v in st.vmm_rmse_rad.items()})

    def _finish_mirror_fit(self) -> None:
        """The pending mirror-map fit, all of it now (when the map is needed before the ticks have fitted it)."""
        while self.state.mirror_fit_pending:
            self._mirror_fit_step()

    def _object_blob(self, blobs: BlobFeatures | None) -> tuple[str, tuple[float, float], float] | None:
        """(colour, (u, v), radius [px]) of the largest object-coloured blob of the left eye, or None."""
        if blobs is None:
            return None
        seen = [b for b in blobs.left if b.name in self.config.object_colours]
        if self.state.current is not None and self.state.current.object is not None:
            seen = [b for b in seen if b.name == self.state.current.object]
        if not seen:
            return None
        b = max(seen, key=lambda b: b.area)
        return b.name, (b.u, b.v), math.sqrt(b.area / math.pi)

    # ------------------------------------------------------------------------------------------ models

    def _vmm_map(self) -> HandMap | None:
        if self._vmm is None and self.state.vmm is not None:
            self._vmm = HandMap.from_dict(self.state.vmm)
        return self._vmm

    def _features(self, crops: np.ndarray) -> np.ndarray:
        if self.config.features == FeatureSpace.MOTOR:
            vmm = self._vmm_map()
            if vmm is None:
                raise RuntimeError("motor features need the visuo-motor map (learner/model/hand_map)")
            return np.atleast_2d(vmm.predict(crops.astype(np.float64)))
        assert self.state.pca is not None
        return HandPCA.from_dict(self.state.pca).project(crops.astype(np.float64))

    def _training(self) -> list[SequenceInfo]:
        return [s for s in self.state.sequences if s.phase == DemoPhase.TRAIN and s.grasp is not None and s.object]

    def _recogniser_ready(self, phase: DemoPhase) -> bool:
        """A recogniser fitted on every training demonstration so far, for a test demonstration (fitted now if the
        last refit did not happen, e.g. the visuo-motor map came late)."""
        st, c = self.state, self.config
        if phase != DemoPhase.TEST or c.table:
            return False
        n = len(self._training())
        if n and self._rec is not None and st.fitted_on == n:
            return True
        if n and st.model is not None and st.fitted_on == n:
            self._rec = grasp_bayes.GraspRecogniser.from_dict(st.model)
            return True
        return self._fit()

    def _fit(self) -> bool:
        """Fit p(F | G, O) on the training demonstrations' frames, at most ``fit_frames`` per grasp and object
        (evenly spread: the frames of one demonstration are much alike, and the adaptive EM's cost grows with
        them; a fit happens after every training demonstration, within one lockstep tick)."""
        st, c = self.state, self.config
        self._finish_mirror_fit()
        train = self._training()
        if not train or (c.features == FeatureSpace.MOTOR and self._vmm_map() is None):
            return False
        seqs = {s.sequence: s for s in train}
        rows = np.flatnonzero(np.isin(st.crop_seq, list(seqs)))
        of = [seqs[int(k)] for k in st.crop_seq[rows]]
        keep = rows[grasp_protocols.spread_per_pair([s.grasp or "" for s in of], [s.object or "" for s in of],
                                                    c.fit_frames)]
        if len(keep) < 2:
            return False
        crops = st.crops[keep].astype(np.float64)
        if c.features == FeatureSpace.VISUAL:
            st.pca = HandPCA.fit(crops, c.components).to_dict()
        labels = [seqs[int(k)] for k in st.crop_seq[keep]]
        noise = map_noise(c, st.vmm_rmse_rad) if c.features == FeatureSpace.MOTOR else None
        rec = grasp_bayes.GraspRecogniser(table=st.prior, use_prior=c.use_prior, window=c.window,
                                          prior_per_frame=False, seed=c.seed, epsilon=c.prior_floor,
                                          gmm_params={"k_max": c.k_max}, feature_noise=noise)
        rec.fit(self._features(crops), [s.grasp or "" for s in labels], [s.object or "" for s in labels])
        if st.prior is not None:
            rec.table = grasp_bayes.affordance_table(st.prior)
        self._rec, st.model, st.fitted_on = rec, rec.to_dict(), len(train)
        log.info("recogniser: fitted on %d demonstrations (%d frames), modes %s", len(train), len(crops),
                 {g: rec.modes(None, g) for g in grasp_bayes.GRASPS})
        return True

    def _likelihood_message(self, rec: grasp_bayes.GraspRecogniser | None = None,
                            features: FeatureSpace | None = None, trained_on: int | None = None, label: str = ""
                            ) -> GraspLikelihoodModel:
        """The fitted mixtures' kernels (per grasp and object, and per grasp pooled: object None): the live
        recogniser's, or (``rec``) one of an experiment's fits."""
        rec = rec or self._rec
        assert rec is not None and rec.likelihood is not None
        lik, space = rec.likelihood, features or self.config.features
        kernels = []
        models = [((g, o), m) for (g, o), m in lik.pairs.items()] + [((g, None), m) for g, m in lik.pooled.items()]
        for (grasp, obj), m in models:
            for w, mu, cov in zip(m.weights, m.means, m.covariances, strict=True):
                kernels.append(MixtureKernel(object=obj, grasp=grasp, weight=float(min(max(w, 1e-12), 1.0)),
                                             mean=NDArray.from_numpy(np.asarray(mu, np.float64)),
                                             covariance=NDArray.from_numpy(np.asarray(cov, np.float64))))
        if space == FeatureSpace.MOTOR and len(self.state.vmm_motors) == lik.dim:
            names = list(self.state.vmm_motors)
        else:
            names = [f"pc{i + 1}" if space == FeatureSpace.VISUAL else f"motor{i + 1}" for i in range(lik.dim)]
        return GraspLikelihoodModel(features=space.value, feature_names=names, label=label, kernels=kernels,
                                    trained_on=self.state.fitted_on if trained_on is None else trained_on)

    def _recognised(self, cur: SequenceInfo) -> GraspRecognised:
        rec = self._rec
        frames = int(np.sum(self.state.crop_seq == cur.sequence))
        if rec is None or rec.fusion.n_frames == 0:
            return GraspRecognised(sequence=cur.sequence, object=cur.object, grasp=None, posterior={}, frames=frames)
        post = grasp_bayes.fused_posterior(rec.fusion, rec.prior(cur.object), rec.prior_per_frame)
        return GraspRecognised(sequence=cur.sequence, object=cur.object, grasp=grasp_bayes.map_grasp(post),
                               posterior=post, frames=frames)

    # ------------------------------------------------------------------------------------------ table 3.2

    def kept_sequences(self) -> list[grasp_protocols.DemoSequence]:
        st = self.state
        out = []
        for s in st.sequences:
            if s.grasp is None or s.object is None:
                continue
            out.append(grasp_protocols.DemoSequence(crops=st.crops[st.crop_seq == s.sequence].astype(np.float64),
                                                    grasp=s.grasp, object=s.object, view=s.view))
        return out

    def table_report(self, fits: dict[str, Any] | None = None) -> dict[str, Any]:
        """Table 3.2's four columns on the box (the ambiguous object) and the full set with the prior on and off;
        ``fits`` (optional) gets each column's fitted recogniser."""
        self._finish_mirror_fit()
        return table_3_2(self.kept_sequences(), self._vmm_map(), self.state.prior, self.config,
                         self.state.vmm_rmse_rad, fits)


def map_noise(c: RecogniserConfig, vmm_rmse_rad: dict[str, float]) -> list[float] | None:
    """The motor features' error variances [rad^2], in the map's output order: its held-out RMSE per motor
    squared; None when ``map_noise`` is off or the map's report lacks a motor."""
    if not c.map_noise or any(m not in vmm_rmse_rad for m in c.hand_motors):
        return None
    return [float(vmm_rmse_rad[m]) ** 2 for m in c.hand_motors]


TRAIN_VIEW = 2  #: the one view of Exp. I, II and IV (162 deg)
FOUR_VIEWS = (1, 2, 3, 4)  #: the four views of Exp. II-IV (126-234 deg)


def table_3_2(seqs: list[grasp_protocols.DemoSequence], vmm: HandMap | None,
              prior: dict[str, dict[str, float]] | None, c: RecogniserConfig,
              vmm_rmse_rad: dict[str, float], fits: dict[str, Any] | None = None) -> dict[str, Any]:
    """The report of ``table-3.2`` (keys of :class:`experiments.table_3_2.Table32Report`). ``fits``, when given,
    gets ``column -> (fitted recogniser, feature space, training sequences)``."""
    objects = sorted({s.object for s in seqs})
    box = [s for s in seqs if s.object == _ambiguous(seqs)]
    one = [s for s in box if s.view == TRAIN_VIEW]
    n_one = max(2, (2 * len(one)) // 3)  # the thesis: 16 of 24 for training
    train_one, test_one = grasp_protocols.split_by_view(box, [TRAIN_VIEW], n_one, c.seed)
    four = [s for s in box if s.view in FOUR_VIEWS]
    train_four, test_four = grasp_protocols.split_by_view(box, FOUR_VIEWS, (2 * len(four)) // 3, c.seed)
    test_four_one = [s for s in four if s not in train_one]
    vis = grasp_protocols.visual_features(c.components)
    kw = {"prior": prior, "use_prior": c.use_prior, "window": c.window, "k_max": c.k_max, "seed": c.seed,
          "epsilon": c.prior_floor}
    columns: dict[str, tuple[list, list, Any, str, int]] = {
        "I": (train_one, test_one, vis, "visual", c.components),
        "II": (train_one, test_four_one, vis, "visual", c.components),
        "III": (train_four, test_four, vis, "visual", c.components),
    }
    if vmm is not None:
        columns["IV"] = (train_one, test_four_one, grasp_protocols.motor_features(vmm), "motor", len(vmm.mlps))
    noise = map_noise(c, vmm_rmse_rad)
    experiments = {}
    for name, (train, test, feats, kind, dim) in columns.items():
        r = grasp_protocols.run_protocol(train, test, feats, **kw, feature_noise=noise if kind == "motor" else None)
        if fits is not None and r.recogniser is not None:
            fits[name] = (r.recogniser, FeatureSpace(kind), r.train_sequences)
        experiments[name] = {"train_rate": r.train_rate, "test_rate": r.test_rate, "features": kind,
                             "feature_dim": dim, "modes": r.modes, "train_sequences": r.train_sequences,
                             "test_sequences": r.test_sequences, "train_views": sorted({s.view for s in train}),
                             "test_views": sorted({s.view for s in test})}
    full: dict[str, Any] = {}
    feats_full = grasp_protocols.motor_features(vmm) if vmm is not None else vis
    train_all, test_all = [], []
    for o in objects:
        tr, te = grasp_protocols.split_by_view([s for s in seqs if s.object == o], [TRAIN_VIEW], 10**6, c.seed)
        train_all += tr
        test_all += [s for s in seqs if s.object == o and s.view != TRAIN_VIEW]
    if train_all and test_all:
        for label, on in (("prior_on", True), ("prior_off", False)):
            r = grasp_protocols.run_protocol(train_all, test_all, feats_full, **{**kw, "use_prior": on},
                                             feature_noise=noise if vmm is not None else None)
            full[label] = {"test_rate": r.test_rate, "test_sequences": r.test_sequences}
        full["features"] = "motor" if vmm is not None else "visual"
    frames = [len(s.crops) for s in seqs]
    return {"sequences": len(seqs), "frames": int(sum(frames)), "objects": objects, "ambiguous_object":
            _ambiguous(seqs), "experiments": experiments, "full_set": full, "vmm_rmse_rad": vmm_rmse_rad,
            "empty_sequences": int(sum(1 for f in frames if f == 0))}


def _ambiguous(seqs: list[grasp_protocols.DemoSequence]) -> str:
    """The object demonstrated with both grasps (the box), else the most demonstrated one."""
    both = sorted({s.object for s in seqs if s.grasp == "precision"} & {s.object for s in seqs if s.grasp == "power"})
    if both:
        return both[0]
    return max({s.object for s in seqs}, key=lambda o: sum(s.object == o for s in seqs)) if seqs else ""
