"""The recogniser: Bayesian grasp recognition, canonical and mirror neurons (thesis sections 3.2.3-3.2.4, issue 11).

The robot watches the demonstrator grasp (the teacher's demonstrations, ``teacher/cue``) with its own eyes:

1. **The object** it watches is the largest object-coloured blob of the left eye (one object is on the table
   during a demonstration); the recogniser has the eyes fixate it (``eyes/attend``). Its id (the colour) is ``O``.
2. **The hand** (:func:`skills.skin.find_hand`): skin by colour clustering in Y-Cr-Cb (the skin model is fitted,
   once, on the first image of a demonstration, :func:`skills.skin.fit_skin_model`), the component nearest the
   object, its bounding box from the projections, the scale-normalised crop (``crop_size`` pixels). Only a hand at
   the object counts (its nearest pixel within the object's blob radius plus ``near_px``): the grasp, not the reach.
   No hand, no posterior (no guessing).
3. **Features**: ``visual`` (PCA of the crops, ``components``) or ``motor``: the hand motors that the visuo-motor map
   learned by self-observation (``learner/model/hand_map``, section 2.2) reads off the crop (mirror neurons).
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
from enum import StrEnum
from typing import Any

import numpy as np
from pydantic import Field

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.lockstep import TickFrame, port
from runtime.registry import register
from runtime.state import ActorState, Array
from schemas.base import Frozen, Message, NDArray
from schemas.body import EYE_KEYS, EyeImage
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
from skills import grasp_bayes, grasp_protocols, skin
from skills.hand_map import HandMap, HandPCA

log = logging.getLogger(__name__)


class FeatureSpace(StrEnum):
    VISUAL = "visual"
    MOTOR = "motor"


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


class RecogniserFrame(TickFrame):
    left: EyeImage | None = port(EYE_KEYS["left"])
    blobs: BlobFeatures | None = port(BLOBS_KEY)


@register
class Recogniser(Actor):
    name = "recogniser"
    inputs = {CUE_KEY: "on_cue", AFFORDANCES_KEY: "on_affordances", MODEL_KEY: "on_model",
              report_key("hand-map"): "on_hand_map_report"}
    Frame = RecogniserFrame
    State = RecogniserState
    state: RecogniserState
    outputs = (ATTEND_KEY, GAZE_GOAL_KEY, POSTERIOR_KEY, RECOGNISED_KEY, LIKELIHOOD_KEY, METRIC_KEY, REPORT_KEY)
    Config = RecogniserConfig
    checkpoint_on = "clock"

    def __init__(self, config: RecogniserConfig | None = None) -> None:
        super().__init__(config)
        self.config: RecogniserConfig
        c = self.config
        self.state.crops = np.zeros((0, c.crop_size[0] * c.crop_size[1]), dtype=np.float16)
        self._rec: grasp_bayes.GraspRecogniser | None = None
        self._vmm: HandMap | None = None

    # ------------------------------------------------------------------------------------------ events

    def on_affordances(self, msg: Affordances) -> Outputs:
        """The canonical neurons: the robot's own p(G | O), by its object ids."""
        self.state.prior = grasp_bayes.affordance_table(msg)
        self._rec = None  # rebuilt with the new prior
        return None

    def on_model(self, msg: ModelMessage) -> Outputs:
        if msg.map == "hand_map" and msg.kind == "hand_map":
            self.state.vmm = json.loads(msg.params_json)
            self.state.vmm_motors = list(msg.outputs)
            self._vmm = None
        return None

    def on_hand_map_report(self, msg: ExperimentReport) -> Outputs:
        """The learner's held-out RMSE of the visuo-motor map, per motor [rad], for the table's report."""
        self.state.vmm_rmse_rad = {str(k): float(v) for k, v in json.loads(msg.data_json).get("rmse_rad", {}).items()}
        return None

    def on_cue(self, msg: DemonstrationCue) -> Outputs:
        st = self.state
        if msg.event == CueEvent.START:
            st.current = SequenceInfo(sequence=msg.sequence, phase=msg.phase, view=msg.view, grasp=msg.grasp)
            st.seen, st.last_object, st.unseen = 0, None, 0
            st.start_tick = msg.header.tick if msg.header is not None and msg.header.tick is not None else -1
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
        st, c = self.state, self.config
        cur = st.current
        if cur is None or frame.left is None or tick <= st.start_tick:
            return None
        out: list[tuple[str, Message]] = []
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
        rec = grasp_bayes.GraspRecogniser(table=st.prior, use_prior=c.use_prior, window=c.window,
                                          prior_per_frame=False, seed=c.seed, epsilon=c.prior_floor,
                                          gmm_params={"k_max": c.k_max})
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
        return table_3_2(self.kept_sequences(), self._vmm_map(), self.state.prior, self.config,
                         self.state.vmm_rmse_rad, fits)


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
    experiments = {}
    for name, (train, test, feats, kind, dim) in columns.items():
        r = grasp_protocols.run_protocol(train, test, feats, **kw)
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
            r = grasp_protocols.run_protocol(train_all, test_all, feats_full, **{**kw, "use_prior": on})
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
