"""The arm-map learner: stage 1's sensory-motor maps, learned online from babbling (thesis 2.3, 3.1.2).

Each lockstep tick ``k`` its tick frame holds tick ``k``'s sample: the measured arm joints
(:class:`~schemas.body.JointState`) and what the eyes made of the hand marker
(:class:`~schemas.vision.StereoFeatures`: ``target_gaze = (pan*, tilt*, vergence*)``, the gaze that fixates
the hand, whose first two entries are the hand direction ``I = (az, el)``). Ticks where the eyes lost the hand
give no sample. From those samples, by locally weighted regression (:mod:`skills.lwr`, eqs. 2.9-2.13):

* ``min_order_smm`` -- the Minimum Order SMM ``n = g(I, r)`` (eq. 2.4): inputs ``[az, el, r...]``, outputs the
  non-redundant joints ``n``. The partition (``non_redundant``/``redundant``, section 2.3.3: shoulder
  ``arm_1, arm_2`` versus ``arm_3, arm_4``) is configurable.
* ``arm_head`` -- the arm-head map (sections 1.3.1, 3.1.2): inputs the fixating gaze and the free redundant
  joint (``[pan*, tilt*, vergence*, arm_3]``), outputs the other arm joints; the open-loop reach uses it.
* ``head_arm`` -- the way back: arm joints to the gaze that looks at the hand.

Honest held-out accuracy: the tick stream is cut into blocks of ``block_ticks`` (about one babbling move) and
every ``holdout_every``-th block is kept out of training; the newest ``holdout_max`` of those samples form the
held-out set. Every ``metric_every`` training samples the learner publishes, on ``metrics/learner/*``:
``samples``, ``kernels``, ``smm_within_0_05`` (the smallest, over the non-redundant joints, fraction of
held-out predictions within 0.05 rad: the thesis' figure 2.7 criterion), ``smm_median_error`` [rad] and
``armhead_within_0_05``; and it keeps the online learning curve (the ``learning-curve`` report replays the
training samples against the final held-out set, :meth:`ArmLearner.replay_curve`).

**When it has learned** (``stop``): with ``budget`` (the thesis' experiments, ``--samples N``) it learns exactly
``budget`` samples; with ``learned`` (the developmental run, performance-driven as the thesis' chapter 5 asks) it
learns until every map meets its own criterion for ``window`` consecutive metric evaluations, between
``min_samples`` and ``max_samples``: the minimum-order SMM and the arm-head map their held-out fractions within
0.05 rad (``smm_within``, the stage gate's 0.9, and ``armhead_within``), the batch-fitted full-arm, free-elbow
and hand maps enough data (``min_arm_samples`` triangulated samples, ``min_hand_images`` hand images).

Every ``publish_every`` samples, and when it is done, it publishes each map as a versioned
:class:`~schemas.learning.ModelMessage`, re-sent on start and whenever the supervisor announces the stage (when
any actor comes alive): that is how a late or replacement actor fetches them. Each training sample first gives a
:class:`~schemas.learning.HandPrediction`: where the arm-to-gaze map expected the hand, against where the eyes
saw it. Being done turns ``phase`` to ``ready`` (the babbler stops, the reacher starts) and publishes
the ``fig-2.7`` and ``learning-curve`` reports. While babbling it also gathers the data of the full-arm,
free-elbow and hand maps (:mod:`actors.body_maps`) and fits them then: the ``table-2.1`` and
``hand-map`` reports and their model messages.

Everything it learned is its :class:`LearnerState`, which the host checkpoints after every tick
(``checkpoint_on = "clock"``): killed and restarted, it resumes with every sample it had learned from and re-runs
the interrupted tick.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Sequence
from dataclasses import fields
from enum import StrEnum
from typing import Annotated, Any

import numpy as np
from pydantic import BeforeValidator, Field, PlainSerializer, model_validator

from actors.body_maps import BodyMaps, BodyMapsState
from runtime.actor import Actor, ActorConfig, Outputs
from runtime.lockstep import TickFrame, port
from runtime.registry import register
from runtime.state import ActorState, Array
from schemas.base import Frozen, Message
from schemas.body import EYE_KEYS, JOINTS_KEY, MOTORS_KEY, EyeImage, JointState, MotorState
from schemas.learning import (
    MODEL_KEY,
    PREDICTION_KEY,
    PROGRESS_KEY,
    REPORT_KEY,
    ExperimentReport,
    HandPrediction,
    LearnerProgress,
    ModelMessage,
    model_key,
    report_key,
)
from schemas.metrics import METRIC_KEY, Metric, metric_key
from schemas.supervisor import CURRENT_KEY, StageInfo
from schemas.vision import BLOBS_KEY, FEATURES_KEY, GAZE_KEY, BlobFeatures, GazeState, StereoFeatures
from skills import lwr

log = logging.getLogger(__name__)

WITHIN_RAD = 0.05  # section 2.3.3: "less than 10% of the points have an error bigger than 0.05 rad"


class LwrParams(Frozen):
    """Hyper-parameters of one LWR map (see :func:`skills.lwr.init`); widths in the units of each input."""

    width: list[float] = Field(min_length=1)
    threshold: float = Field(gt=0)
    forgetting: float = Field(1.0, gt=0, le=1)
    ridge: float = Field(1e-6, ge=0)
    max_kernels: int = Field(400, ge=1)


class StopRule(StrEnum):
    BUDGET = "budget"
    LEARNED = "learned"


class Phase(StrEnum):
    BABBLING = "babbling"
    READY = "ready"


class LearnerConfig(ActorConfig):
    non_redundant: list[str] = Field(default_factory=lambda: ["arm_1", "arm_2"], min_length=1)
    redundant: list[str] = Field(default_factory=lambda: ["arm_3", "arm_4"])
    arm_head_free: list[str] = Field(default_factory=lambda: ["arm_3"],
                                     description="redundant joint(s) left free by the arm-head map")
    arm_joints: list[str] = Field(default_factory=lambda: ["arm_1", "arm_2", "arm_3", "arm_4"])
    # Widths and thresholds chosen offline on simulated babbling (RESULTS.md, "How the defaults were chosen").
    min_order: LwrParams = LwrParams(width=[0.12, 0.12, 0.15, 0.15], threshold=1.0)
    arm_head: LwrParams = LwrParams(width=[0.1, 0.1, 0.012, 0.15], threshold=1.0)
    head_arm: LwrParams = LwrParams(width=[0.15], threshold=1.0)
    stop: StopRule = Field(StopRule.BUDGET, description="budget: exactly `budget` samples (the thesis' "
                           "experiments); learned: until the held-out criteria hold for `window` evaluations")
    budget: int = Field(2000, ge=1, description="stop=budget: training samples before the maps are ready")
    min_samples: int = Field(200, ge=1, description="stop=learned: never ready before this many samples")
    max_samples: int = Field(2000, ge=1, description="stop=learned: ready at this many samples whatever the metrics")
    window: int = Field(3, ge=1, description="stop=learned: consecutive metric evaluations the criteria must hold")
    smm_within: float = Field(0.9, ge=0, le=1, description="criterion: fraction of held-out SMM predictions "
                              "within 0.05 rad (the stage gate's threshold, section 2.3.3)")
    armhead_within: float = Field(0.8, ge=0, le=1, description="criterion: the same for the arm-head map (reaches)")
    min_heldout: int = Field(50, ge=10, description="criterion: held-out samples before metrics count")
    min_arm_samples: int = Field(400, ge=50, description="criterion of the full-arm and free-elbow SMMs: "
                                 "triangulated elbow-and-hand samples gathered")
    min_hand_images: int = Field(400, ge=30, description="criterion of the hand map: hand images gathered")
    block_ticks: int = Field(24, ge=1)
    holdout_every: int = Field(5, ge=2, description="every n-th block of ticks is held out")
    holdout_max: int = Field(500, ge=10)
    metric_every: int = Field(50, ge=1)
    publish_every: int = Field(250, ge=1)
    learn_after_ready: bool = False
    body_maps: bool = Field(True, description="also gather and fit the full-arm, free-elbow and hand maps")
    hand_motors: list[str] = Field(default_factory=lambda: ["m_index", "m_thumb_rot", "m_thumb_close", "m_fingers"])
    hand_every: int = Field(2, ge=1, description="ticks between two hand images kept for the hand map")
    baseline_m: float = Field(0.07, gt=0, description="innate head geometry: the eyes' baseline b [m]")
    eye_offset_m: float = Field(0.15, ge=0, description="innate head geometry: tilt axis ahead of pan [m]")
    hand_target: str = Field("green", description="the hand marker: only the eyes' features of this target, "
                             "while they track it, are hand samples")
    seed: int = 0

    @model_validator(mode="after")
    def _partition(self) -> LearnerConfig:
        joints = self.non_redundant + self.redundant
        if len(set(joints)) != len(joints) or set(joints) != set(self.arm_joints):
            raise ValueError("non_redundant and redundant must split arm_joints without overlap")
        if not set(self.arm_head_free) <= set(self.redundant):
            raise ValueError("arm_head_free must be redundant joints")
        for name, p, n_in in (("min_order", self.min_order, 2 + len(self.redundant)),
                              ("arm_head", self.arm_head, 3 + len(self.arm_head_free)),
                              ("head_arm", self.head_arm, len(self.arm_joints))):
            if len(p.width) not in (1, n_in):
                raise ValueError(f"{name}.width needs 1 or {n_in} entries")
        return self


def _lwr_in(v: Any) -> lwr.LwrState:
    if isinstance(v, lwr.LwrState):
        return v
    return lwr.LwrState(**{k: (np.asarray(x, dtype=float) if k in ("centres", "R", "Q", "B", "W") else x)
                           for k, x in v.items()})


def _lwr_out(s: lwr.LwrState) -> dict[str, Any]:
    return {f.name: getattr(s, f.name) for f in fields(s)}


LwrModel = Annotated[lwr.LwrState, BeforeValidator(_lwr_in), PlainSerializer(_lwr_out)]


class MapSpec(ActorState):
    """One learned map: which sample columns go in and out, its LWR state, and its publication version."""

    name: str
    inputs: list[str]
    outputs: list[str]
    lwr: LwrModel
    version: int = 0


class LearnerState(ActorState):
    maps: dict[str, MapSpec]
    body: BodyMapsState
    samples: int = 0
    seen: int = 0
    """Valid samples, training and held out."""
    lost: int = 0
    not_tracking: int = 0
    """Ticks whose hand direction was not learned: the eyes on something else, or held (see ``_sample``)."""
    heldout_keys: list[str] = []
    heldout: Array = np.zeros((0, 0))
    """Held-out samples, one row each, columns ``heldout_keys``."""
    curve: list[dict[str, Any]] = []
    train: Array = np.zeros((0, 0))
    """The min-order SMM's training samples, one row each (inputs then outputs), in order (for the replay)."""
    phase: Phase = Phase.BABBLING
    streak: int = 0
    """stop=learned: consecutive metric evaluations meeting the criteria."""


def _lwr_init(p: LwrParams, n_in: int, n_out: int) -> lwr.LwrState:
    width = np.broadcast_to(np.asarray(p.width, dtype=float), (n_in,))
    return lwr.init(n_in, n_out, width=width, threshold=p.threshold, forgetting=p.forgetting, ridge=p.ridge,
                    max_kernels=p.max_kernels)


def fractions_within(errors: np.ndarray, bound: float = WITHIN_RAD) -> np.ndarray:
    """errors (N, n_joints) [rad] -> fraction of |error| <= bound per joint, (n_joints,)."""
    return np.mean(np.abs(errors) <= bound, axis=0) if len(errors) else np.zeros(errors.shape[1])


class LearnerFrame(TickFrame):
    joints: JointState | None = port(JOINTS_KEY)
    features: StereoFeatures | None = port(FEATURES_KEY)
    gaze: GazeState | None = port(GAZE_KEY)
    blobs: BlobFeatures | None = port(BLOBS_KEY)
    motors: MotorState | None = port(MOTORS_KEY)
    left: EyeImage | None = port(EYE_KEYS["left"])


@register
class ArmLearner(Actor):
    """Online LWR maps of the arm from babbling; held-out metrics; versioned model messages."""

    name = "learner"
    impl = "lwr"
    inputs = {CURRENT_KEY: "on_stage"}
    Frame = LearnerFrame
    State = LearnerState
    state: LearnerState
    outputs = (PROGRESS_KEY, MODEL_KEY, METRIC_KEY, REPORT_KEY, PREDICTION_KEY)
    Config = LearnerConfig
    checkpoint_on = "clock"

    def __init__(self, config: LearnerConfig | None = None) -> None:
        super().__init__(config)
        self.config: LearnerConfig
        c = self.config
        r, free = c.redundant, c.arm_head_free
        gaze = ["pan*", "tilt*", "vergence*"]
        others = [j for j in c.arm_joints if j not in free]
        maps = {
            "min_order_smm": MapSpec(name="min_order_smm", inputs=["az", "el", *r], outputs=list(c.non_redundant),
                                     lwr=_lwr_init(c.min_order, 2 + len(r), len(c.non_redundant))),
            "arm_head": MapSpec(name="arm_head", inputs=[*gaze, *free], outputs=others,
                                lwr=_lwr_init(c.arm_head, 3 + len(free), len(others))),
            "head_arm": MapSpec(name="head_arm", inputs=list(c.arm_joints), outputs=gaze,
                                lwr=_lwr_init(c.head_arm, len(c.arm_joints), 3)),
        }
        self.state = LearnerState(maps=maps, body=BodyMapsState.empty(len(c.arm_joints), len(c.hand_motors)))

    @property
    def maps(self) -> dict[str, MapSpec]:
        return self.state.maps

    @property
    def body(self) -> BodyMaps:
        c = self.config
        return BodyMaps(list(c.arm_joints), list(c.hand_motors), self.state.body, baseline=c.baseline_m,
                        eye_offset=c.eye_offset_m, seed=c.seed)

    @property
    def samples(self) -> int:
        return self.state.samples

    @property
    def phase(self) -> Phase:
        return self.state.phase

    @property
    def heldout(self) -> list[dict[str, float]]:
        keys, rows = self.state.heldout_keys, self.state.heldout
        return [dict(zip(keys, (float(v) for v in row), strict=True)) for row in rows] if keys else []

    @property
    def budget(self) -> int:
        c = self.config
        return c.budget if c.stop == StopRule.BUDGET else c.max_samples

    # ------------------------------------------------------------------------------------------ inputs

    def on_stage(self, msg: StageInfo) -> Outputs:
        # The supervisor announces the stage whenever an actor comes alive: the newcomer gets the maps.
        return self.on_start()

    def on_start(self) -> Outputs:
        # A late subscriber (or a replacement actor) gets the latest published maps.
        out = [(model_key(m.name), self._model_message(m)) for m in self.maps.values() if m.version > 0]
        out += [(model_key(n), self._body_model_message(n, m)) for n, m in self.state.body.models.items()]
        hand = self.state.body.results.get("hand-map")
        if hand is not None:  # the map's held-out figures travel with it (the recogniser's table-3.2 reports them)
            out.append((report_key("hand-map"), ExperimentReport(name="hand-map", data_json=json.dumps(hand))))
        return out

    # ------------------------------------------------------------------------------------------ samples

    @staticmethod
    def _joints(msg: JointState | None) -> dict[str, float] | None:
        if msg is None:
            return None
        q = msg.q.to_numpy()
        if q.ndim != 1 or len(q) != len(msg.names):
            log.warning("learner: joint state with %d names and q of shape %s ignored", len(msg.names), q.shape)
            return None
        return dict(zip(msg.names, (float(x) for x in q), strict=True))

    def _sample(self, q: dict[str, float] | None, f: StereoFeatures | None,
                gaze: GazeState | None = None) -> dict[str, float] | None:
        if q is None or f is None:
            return None
        # A sample is the gaze that fixates the hand. The eyes' target_gaze linearises the hand's image offset,
        # exact only near the fovea, so it is a sample only while the eyes' reflexes track the hand: not while
        # another actor holds the gaze (the hand off-centre, at another depth), nor while the eyes attend to
        # another target (a block's gaze is no hand's). Learned on after the babbling, those made the arm-head
        # map's reaches 70-120 px off (RESULTS.md, program level).
        if f.target != self.config.hand_target or (gaze is not None and gaze.mode == "holding"):
            self.state.not_tracking += 1
            return None
        if f.lost or f.target_gaze is None:
            self.state.lost += 1
            return None
        if not all(j in q for j in self.config.arm_joints):
            return None
        pan, tilt, verg = f.target_gaze
        s = {j: q[j] for j in self.config.arm_joints}
        s.update({"az": pan, "el": tilt, "pan*": pan, "tilt*": tilt, "vergence*": verg})
        return s

    @staticmethod
    def _xy(m: MapSpec, samples: Sequence[dict[str, float]]) -> tuple[np.ndarray, np.ndarray]:
        x = np.array([[s[k] for k in m.inputs] for s in samples], dtype=float).reshape(-1, len(m.inputs))
        y = np.array([[s[k] for k in m.outputs] for s in samples], dtype=float).reshape(-1, len(m.outputs))
        return x, y

    def heldout_errors(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(true, predicted), each (N, n_out) [rad], of map ``name`` on the held-out samples."""
        m = self.maps[name]
        x, y = self._xy(m, self.heldout)
        return y, (lwr.predict(m.lwr, x) if len(x) else np.zeros_like(y))

    def on_clock(self, tick: int, frame: TickFrame) -> Outputs:
        """Tick k's sample: joints and what the eyes made of the hand in tick k (and the images for the hand map)."""
        assert isinstance(frame, LearnerFrame)
        st = self.state
        out: list[tuple[str, Message]] = []
        if st.phase == Phase.BABBLING or self.config.learn_after_ready:
            q = self._joints(frame.joints)
            s = self._sample(q, frame.features, frame.gaze)
            if s is not None:
                st.seen += 1
                out += self._learn(tick, s, q or {}, frame)
        out.append((PROGRESS_KEY, LearnerProgress(tick=tick, samples=st.samples, held_out=len(st.heldout),
                                                  budget=self.budget, phase=st.phase.value)))
        return out

    def _gather_body(self, q: dict[str, float], frame: LearnerFrame, held_out: bool) -> None:
        """The full-arm and hand maps' data of this tick (section 2.1: both markers in both eyes; 2.2: the hand)."""
        b = frame.blobs
        if b is None or b.camera is None:
            return
        body = self.body
        left = {o.name: (o.u, o.v) for o in b.left if not o.at_border}
        right = {o.name: (o.u, o.v) for o in b.right if not o.at_border}
        body.add_arm(q, left, right, b.camera, held_out)
        img = frame.left if frame.tick % self.config.hand_every == 0 else None
        motors = None if frame.motors is None else \
            dict(zip(frame.motors.names, frame.motors.position.to_numpy().tolist(), strict=False))
        green = next((o for o in b.left if o.name == "green"), None)
        if img is not None and motors is not None and green is not None:
            body.add_hand(img.rgb.to_numpy(), (green.u, green.v), green.area, motors, held_out)

    def _add_heldout(self, s: dict[str, float]) -> None:
        st = self.state
        if not st.heldout_keys:
            st.heldout_keys = sorted(s)
            st.heldout = np.zeros((0, len(st.heldout_keys)))
        row = np.array([[s[k] for k in st.heldout_keys]], dtype=float)
        st.heldout = np.vstack([st.heldout, row])[-self.config.holdout_max:]

    def _learn(self, tick: int, s: dict[str, float], q: dict[str, float],
               frame: LearnerFrame) -> list[tuple[str, Message]]:
        c, st = self.config, self.state
        held_out = (tick // c.block_ticks) % c.holdout_every == c.holdout_every - 1
        if c.body_maps:
            self._gather_body(q, frame, held_out)
        if held_out:
            self._add_heldout(s)
            return []
        out: list[tuple[str, Message]] = [(PREDICTION_KEY, self._prediction(tick, s))]
        m0 = self.maps["min_order_smm"]
        row = np.array([[s[k] for k in (*m0.inputs, *m0.outputs)]], dtype=float)
        st.train = np.vstack([st.train, row]) if st.train.size else row
        for m in self.maps.values():
            x, y = self._xy(m, [s])
            m.lwr = lwr.update(m.lwr, x[0], y[0])
        st.samples += 1
        evaluated = st.samples % c.metric_every == 0
        if evaluated:
            out += self._metrics()
        done = self._done(evaluated)
        if st.samples % c.publish_every == 0 or done:
            out += self._publish_models()
        if done and st.phase == Phase.BABBLING:
            st.phase = Phase.READY
            if not evaluated:
                out += self._metrics()
            out += self._reports()
            if c.body_maps:
                out += self._fit_body()
            log.info("learner: maps ready after %d samples (%s)", st.samples, c.stop.value)
        return out

    def _done(self, evaluated: bool) -> bool:
        """stop=budget: at the budget. stop=learned: the held-out criteria of every map held for ``window``
        evaluations (after ``min_samples``), or ``max_samples``."""
        c, st = self.config, self.state
        if c.stop == StopRule.BUDGET:
            return st.samples >= c.budget
        if st.samples >= c.max_samples:
            return True
        if evaluated:
            st.streak = st.streak + 1 if self._accurate() else 0
        return st.samples >= c.min_samples and st.streak >= c.window and self._enough_body_data()

    def _accurate(self) -> bool:
        """The online maps' criteria: their held-out fractions within 0.05 rad at the last evaluation."""
        c, st = self.config, self.state
        if len(st.heldout) < c.min_heldout or not st.curve:
            return False
        last = st.curve[-1]
        return min(last["fraction"].values()) >= c.smm_within and last.get("armhead", 0.0) >= c.armhead_within

    def _enough_body_data(self) -> bool:
        """The batch-fitted maps' criteria (data only grows: no window needed)."""
        c = self.config
        if not c.body_maps:
            return True
        body = self.body
        return (len(body.arm) >= min(c.min_arm_samples, body.max_arm)
                and len(body.hand) >= min(c.min_hand_images, body.max_hand))

    def _prediction(self, tick: int, s: dict[str, float]) -> HandPrediction:
        m = self.maps["head_arm"]
        x, y = self._xy(m, [s])
        p = lwr.predict(m.lwr, x[0])
        err = float(np.hypot(*(p[:2] - y[0, :2])))
        return HandPrediction(tick=tick, az=y[0, 0], el=y[0, 1], vergence=y[0, 2], az_pred=p[0], el_pred=p[1],
                              vergence_pred=p[2], error_rad=err)

    # ------------------------------------------------------------------------------------------ outputs

    def _metric(self, name: str, value: float, unit: str = "") -> tuple[str, Message]:
        return (metric_key(self.name, name), Metric(name=name, value=float(value), unit=unit))

    def _metrics(self) -> list[tuple[str, Message]]:
        m = self.maps["min_order_smm"]
        st = self.state
        out = [self._metric("samples", st.samples), self._metric("kernels", m.lwr.n_kernels),
               self._metric("lost_fraction", st.lost / max(1, st.lost + st.seen))]
        if len(self.heldout) < 10:
            return out
        y, yhat = self.heldout_errors("min_order_smm")
        err = yhat - y
        frac = fractions_within(err)
        med = np.median(np.abs(err), axis=0)
        ya, yahat = self.heldout_errors("arm_head")
        frac_ah = fractions_within(yahat - ya)
        st.curve.append({"samples": st.samples, "armhead": float(frac_ah.min()),
                         "fraction": dict(zip(m.outputs, frac.tolist(), strict=True)),
                         "median": dict(zip(m.outputs, med.tolist(), strict=True))})
        out += [self._metric("smm_within_0_05", float(frac.min())),
                self._metric("smm_median_error", float(med.max()), "rad"),
                self._metric("armhead_within_0_05", float(frac_ah.min()))]
        return out

    def _model_message(self, m: MapSpec) -> ModelMessage:
        return ModelMessage(map=m.name, version=m.version, kind="lwr", samples=self.samples, inputs=m.inputs,
                            outputs=m.outputs, params_json=json.dumps(lwr.to_dict(m.lwr)))

    def _publish_models(self) -> list[tuple[str, Message]]:
        out: list[tuple[str, Message]] = []
        for m in self.maps.values():
            m.version += 1
            out.append((model_key(m.name), self._model_message(m)))
        return out

    def report(self, name: str) -> dict[str, Any]:
        """The ``fig-2.7`` or ``learning-curve`` report (formats of :mod:`supervisor.experiment_report`)."""
        m = self.maps["min_order_smm"]
        if name == "fig-2.7":
            y, yhat = self.heldout_errors("min_order_smm")
            frac = fractions_within(yhat - y)
            return {"samples": self.samples, "held_out": len(y), "joints": m.outputs,
                    "true_rad": {j: y[:, i].tolist() for i, j in enumerate(m.outputs)},
                    "predicted_rad": {j: yhat[:, i].tolist() for i, j in enumerate(m.outputs)},
                    "fraction_within_0_05_rad": dict(zip(m.outputs, frac.tolist(), strict=True)),
                    "kernels": m.lwr.n_kernels}
        if name == "learning-curve":
            return {**self.replay_curve(),
                    "online": {"samples": [p["samples"] for p in self.state.curve],
                               "fraction_within_0_05_rad": {j: [p["fraction"][j] for p in self.state.curve]
                                                            for j in m.outputs},
                               "median_error_rad": {j: [p["median"][j] for p in self.state.curve]
                                                    for j in m.outputs}}}
        raise KeyError(name)

    def replay_curve(self) -> dict[str, Any]:
        """Accuracy against the number of samples, every ``metric_every``: the training samples replayed in
        their order into a fresh model with the same hyper-parameters, each stage scored on the *final* held-out
        set (the whole explored box). The online curve, scored on the held-out samples seen so far, flatters
        the first hundred samples (few held-out samples, all near the start)."""
        m = self.maps["min_order_smm"]
        n_in = len(m.inputs)
        x_test, y_test = self._xy(m, self.heldout)
        state = _lwr_init(self.config.min_order, n_in, len(m.outputs))
        samples, frac, med = [], [], []
        for i, row in enumerate(self.state.train, 1):
            state = lwr.update(state, np.asarray(row[:n_in]), np.asarray(row[n_in:]))
            if i % self.config.metric_every == 0 or i == len(self.state.train):
                err = lwr.predict(state, x_test) - y_test if len(x_test) else np.zeros((0, len(m.outputs)))
                samples.append(i)
                frac.append(fractions_within(err).tolist())
                med.append(np.median(np.abs(err), axis=0).tolist() if len(err) else [math.nan] * len(m.outputs))
        return {"samples": samples, "held_out": len(x_test),
                "fraction_within_0_05_rad": {j: [f[k] for f in frac] for k, j in enumerate(m.outputs)},
                "median_error_rad": {j: [v[k] for v in med] for k, j in enumerate(m.outputs)}}

    def _reports(self) -> list[tuple[str, Message]]:
        return [(report_key(n), ExperimentReport(name=n, data_json=json.dumps(self.report(n))))
                for n in ("fig-2.7", "learning-curve")]

    def _fit_body(self) -> list[tuple[str, Message]]:
        results = self.body.fit()
        out: list[tuple[str, Message]] = [(report_key(n), ExperimentReport(name=n, data_json=json.dumps(r)))
                                          for n, r in results.items()]
        if "table-2.1" in results:
            for j, v in results["table-2.1"]["mse_deg2"].items():
                out.append(self._metric(f"full_arm_mse_{j}", v, "deg^2"))
        if "hand-map" in results:
            r = results["hand-map"]
            out.append(self._metric("hand_map_rmse", float(np.mean(list(r["rmse_rad"].values()))), "rad"))
        for name, m in self.state.body.models.items():
            out.append((model_key(name), self._body_model_message(name, m)))
        return out

    def _body_model_message(self, name: str, m: dict[str, Any]) -> ModelMessage:
        outputs = self.config.hand_motors if name == "hand_map" else self.config.arm_joints
        return ModelMessage(map=name, version=1, kind=m["kind"], samples=self.samples, inputs=m["inputs"],
                            outputs=list(outputs), params_json=json.dumps(m["params"]))
