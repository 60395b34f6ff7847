"""The arm-map learner: stage 1's sensory-motor maps, learned online from babbling (thesis 2.3, 3.1.2).

Each lockstep tick ``k`` it takes the sample of tick ``k - 1`` (all its messages are in): the measured arm
joints (:class:`~schemas.body.JointState`) and what the eyes made of the hand marker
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

Every ``publish_every`` samples, and when the ``budget`` is reached, it publishes each map as a versioned
:class:`~schemas.learning.ModelMessage`, re-sent on start and whenever the supervisor announces the stage (when
any actor comes alive): that is how a late or replacement actor fetches them. Each training sample first gives a
:class:`~schemas.learning.HandPrediction`: where the arm-to-gaze map expected the hand, against where the eyes
saw it. Reaching the budget turns ``phase`` to ``ready`` (the babbler stops, the reacher starts) and publishes
the ``fig-2.7`` and ``learning-curve`` reports. While babbling it also gathers the data of the full-arm,
free-elbow and hand maps (:mod:`actors.body_maps`) and fits them at the budget: the ``table-2.1`` and
``hand-map`` reports and their model messages.

The learner checkpoints once per tick (``checkpoint_on = "clock"``): killed and restarted, it resumes with
every sample it had learned from.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from pydantic import Field, model_validator

from actors.body_maps import BodyMaps
from runtime.actor import Actor, ActorConfig, Outputs
from runtime.registry import register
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
from schemas.vision import BLOBS_KEY, FEATURES_KEY, BlobFeatures, StereoFeatures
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
    budget: int = Field(2000, ge=1, description="training samples before the maps are declared ready")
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


@dataclass
class MapSpec:
    """One learned map: which sample columns go in and out, its LWR state, and its publication version."""

    name: str
    inputs: list[str]
    outputs: list[str]
    state: lwr.LwrState
    version: int = 0


def _lwr_init(p: LwrParams, n_in: int, n_out: int) -> lwr.LwrState:
    width = np.broadcast_to(np.asarray(p.width, dtype=float), (n_in,))
    return lwr.init(n_in, n_out, width=width, threshold=p.threshold, forgetting=p.forgetting, ridge=p.ridge,
                    max_kernels=p.max_kernels)


def _state_arrays(s: lwr.LwrState) -> dict[str, Any]:
    return {f.name: getattr(s, f.name) for f in fields(s)}


def _state_from_arrays(d: dict[str, Any]) -> lwr.LwrState:
    return lwr.LwrState(**{k: (np.asarray(v, dtype=float) if k in ("centres", "R", "Q", "B", "W") else v)
                           for k, v in d.items()})


def fractions_within(errors: np.ndarray, bound: float = WITHIN_RAD) -> np.ndarray:
    """errors (N, n_joints) [rad] -> fraction of |error| <= bound per joint, (n_joints,)."""
    return np.mean(np.abs(errors) <= bound, axis=0) if len(errors) else np.zeros(errors.shape[1])


@register
class ArmLearner(Actor):
    """Online LWR maps of the arm from babbling; held-out metrics; versioned model messages."""

    name = "learner"
    impl = "lwr"
    inputs = {JOINTS_KEY: "on_joints", FEATURES_KEY: "on_features", BLOBS_KEY: "on_blobs",
              MOTORS_KEY: "on_motors", EYE_KEYS["left"]: "on_left", CURRENT_KEY: "on_stage"}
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
        self.maps: dict[str, MapSpec] = {
            "min_order_smm": MapSpec("min_order_smm", ["az", "el", *r], list(c.non_redundant),
                                     _lwr_init(c.min_order, 2 + len(r), len(c.non_redundant))),
            "arm_head": MapSpec("arm_head", [*gaze, *free], others,
                                _lwr_init(c.arm_head, 3 + len(free), len(others))),
            "head_arm": MapSpec("head_arm", list(c.arm_joints), gaze,
                                _lwr_init(c.head_arm, len(c.arm_joints), 3)),
        }
        self.joints_at: dict[int, dict[str, float]] = {}
        self.features_at: dict[int, StereoFeatures] = {}
        self.blobs_at: dict[int, BlobFeatures] = {}
        self.motors_at: dict[int, dict[str, float]] = {}
        self.left_at: dict[int, EyeImage] = {}
        self.body = BodyMaps(list(c.arm_joints), list(c.hand_motors), baseline=c.baseline_m,
                             eye_offset=c.eye_offset_m, seed=c.seed)
        self.samples = 0
        self.seen = 0  # valid samples, training and held out
        self.lost = 0
        self.heldout: list[dict[str, float]] = []
        self.curve: list[dict[str, Any]] = []
        self.train: list[list[float]] = []  # the min-order SMM's training samples, in order (for the replay)
        self.phase = "babbling"
        self.last_tick = -1

    # ------------------------------------------------------------------------------------------ inputs

    def on_joints(self, msg: JointState) -> Outputs:
        q = msg.q.to_numpy()
        if q.ndim != 1 or len(q) != len(msg.names):
            log.warning("learner: joint state with %d names and q of shape %s ignored", len(msg.names), q.shape)
            return None
        self.joints_at[msg.tick] = dict(zip(msg.names, (float(x) for x in q), strict=True))
        return None

    def on_features(self, msg: StereoFeatures) -> Outputs:
        self.features_at[msg.tick] = msg
        return None

    def on_blobs(self, msg: BlobFeatures) -> Outputs:
        self.blobs_at[msg.tick] = msg
        return None

    def on_motors(self, msg: MotorState) -> Outputs:
        self.motors_at[msg.tick] = dict(zip(msg.names, msg.position.to_numpy().tolist(), strict=False))
        return None

    def on_left(self, msg: EyeImage) -> Outputs:
        if self.config.body_maps and self.phase == "babbling" and msg.tick % self.config.hand_every == 0:
            self.left_at[msg.tick] = msg
        return None

    def on_stage(self, msg: StageInfo) -> Outputs:
        # The supervisor announces the stage whenever an actor comes alive: the newcomer gets the maps.
        return self.on_start()

    def on_start(self) -> Outputs:
        # A late subscriber (or a replacement actor) gets the latest published maps.
        out = [(model_key(m.name), self._model_message(m)) for m in self.maps.values() if m.version > 0]
        return out + [(model_key(n), self._body_model_message(n, m)) for n, m in self.body.models.items()]

    # ------------------------------------------------------------------------------------------ samples

    def _sample(self, tick: int) -> dict[str, float] | None:
        q, f = self.joints_at.get(tick), self.features_at.get(tick)
        if q is None or f is None:
            return None
        if f.lost or f.target_gaze is None:
            self.lost += 1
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
        return y, (lwr.predict(m.state, x) if len(x) else np.zeros_like(y))

    def on_clock(self, tick: int) -> Outputs:
        out: list[tuple[str, Message]] = []
        prev = tick - 1
        learning = self.phase == "babbling" or self.config.learn_after_ready
        if prev > self.last_tick and learning:
            self.last_tick = prev
            s = self._sample(prev)
            if s is not None:
                self.seen += 1
                out += self._learn(prev, s)
        for d in (self.joints_at, self.features_at, self.blobs_at, self.motors_at, self.left_at):
            for t in [t for t in d if t <= prev]:
                del d[t]
        out.append((PROGRESS_KEY, LearnerProgress(tick=tick, samples=self.samples, held_out=len(self.heldout),
                                                  budget=self.config.budget, phase=self.phase)))  # type: ignore[arg-type]
        return out

    def _gather_body(self, tick: int, held_out: bool) -> None:
        """The full-arm and hand maps' data of this tick (section 2.1: both markers in both eyes; 2.2: the hand)."""
        b, q = self.blobs_at.get(tick), self.joints_at.get(tick)
        if b is None or q is None or b.camera is None:
            return
        left = {o.name: (o.u, o.v) for o in b.left if not o.at_border}
        right = {o.name: (o.u, o.v) for o in b.right if not o.at_border}
        self.body.add_arm(q, left, right, b.camera, held_out)
        img, motors = self.left_at.get(tick), self.motors_at.get(tick)
        green = next((o for o in b.left if o.name == "green"), None)
        if img is not None and motors is not None and green is not None:
            self.body.add_hand(img.rgb.to_numpy(), (green.u, green.v), green.area, motors, held_out)

    def _learn(self, tick: int, s: dict[str, float]) -> list[tuple[str, Message]]:
        c = self.config
        held_out = (tick // c.block_ticks) % c.holdout_every == c.holdout_every - 1
        if c.body_maps:
            self._gather_body(tick, held_out)
        if held_out:
            self.heldout = (self.heldout + [s])[-c.holdout_max:]
            return []
        out: list[tuple[str, Message]] = [(PREDICTION_KEY, self._prediction(tick, s))]
        m0 = self.maps["min_order_smm"]
        self.train.append([s[k] for k in (*m0.inputs, *m0.outputs)])
        for m in self.maps.values():
            x, y = self._xy(m, [s])
            m.state = lwr.update(m.state, x[0], y[0])
        self.samples += 1
        if self.samples % c.metric_every == 0:
            out += self._metrics()
        if self.samples % c.publish_every == 0 or self.samples == c.budget:
            out += self._publish_models()
        if self.samples >= c.budget and self.phase == "babbling":
            self.phase = "ready"
            if self.samples % c.metric_every:
                out += self._metrics()
            out += self._reports()
            if c.body_maps:
                out += self._fit_body()
            log.info("learner: budget of %d samples reached; maps ready", c.budget)
        return out

    def _prediction(self, tick: int, s: dict[str, float]) -> HandPrediction:
        m = self.maps["head_arm"]
        x, y = self._xy(m, [s])
        p = lwr.predict(m.state, x[0])
        err = float(np.hypot(*(p[:2] - y[0, :2])))
        return HandPrediction(tick=tick, az=y[0, 0], el=y[0, 1], vergence=y[0, 2], az_pred=p[0], el_pred=p[1],
                              vergence_pred=p[2], error_rad=err)

    # ------------------------------------------------------------------------------------------ outputs

    def _metric(self, name: str, value: float, unit: str = "") -> tuple[str, Message]:
        return (metric_key(self.name, name), Metric(name=name, value=float(value), unit=unit))

    def _metrics(self) -> list[tuple[str, Message]]:
        m = self.maps["min_order_smm"]
        out = [self._metric("samples", self.samples), self._metric("kernels", m.state.n_kernels),
               self._metric("lost_fraction", self.lost / max(1, self.lost + self.seen))]
        if len(self.heldout) < 10:
            return out
        y, yhat = self.heldout_errors("min_order_smm")
        err = yhat - y
        frac = fractions_within(err)
        med = np.median(np.abs(err), axis=0)
        ya, yahat = self.heldout_errors("arm_head")
        frac_ah = fractions_within(yahat - ya)
        self.curve.append({"samples": self.samples,
                           "fraction": dict(zip(m.outputs, frac.tolist(), strict=True)),
                           "median": dict(zip(m.outputs, med.tolist(), strict=True))})
        out += [self._metric("smm_within_0_05", float(frac.min())),
                self._metric("smm_median_error", float(med.max()), "rad"),
                self._metric("armhead_within_0_05", float(frac_ah.min()))]
        return out

    def _model_message(self, m: MapSpec) -> ModelMessage:
        return ModelMessage(map=m.name, version=m.version, kind="lwr", samples=self.samples, inputs=m.inputs,
                            outputs=m.outputs, params_json=json.dumps(lwr.to_dict(m.state)))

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
                    "kernels": m.state.n_kernels}
        if name == "learning-curve":
            return {**self.replay_curve(),
                    "online": {"samples": [p["samples"] for p in self.curve],
                               "fraction_within_0_05_rad": {j: [p["fraction"][j] for p in self.curve]
                                                            for j in m.outputs},
                               "median_error_rad": {j: [p["median"][j] for p in self.curve] for j in m.outputs}}}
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
        for i, row in enumerate(self.train, 1):
            state = lwr.update(state, np.asarray(row[:n_in]), np.asarray(row[n_in:]))
            if i % self.config.metric_every == 0 or i == len(self.train):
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
        for name, m in self.body.models.items():
            out.append((model_key(name), self._body_model_message(name, m)))
        return out

    def _body_model_message(self, name: str, m: dict[str, Any]) -> ModelMessage:
        outputs = self.config.hand_motors if name == "hand_map" else self.config.arm_joints
        return ModelMessage(map=name, version=1, kind=m["kind"], samples=self.samples, inputs=m["inputs"],
                            outputs=list(outputs), params_json=json.dumps(m["params"]))

    # ------------------------------------------------------------------------------------------ state

    def state_dict(self) -> dict[str, Any]:
        keys = sorted({k for s in self.heldout for k in s})
        return {
            "maps": {n: {"version": m.version, "state": _state_arrays(m.state)} for n, m in self.maps.items()},
            "samples": self.samples, "seen": self.seen, "lost": self.lost, "phase": self.phase,
            "last_tick": self.last_tick, "curve": self.curve, "train": np.array(self.train, dtype=float),
            "heldout_keys": keys,
            "heldout": np.array([[s[k] for k in keys] for s in self.heldout], dtype=float),
            "body": self.body.state_dict(),
            # Inputs of ticks not learned from yet (not the images: a hand image is only a candidate sample).
            "pending": {"joints": {str(t): q for t, q in self.joints_at.items()},
                        "features": {str(t): f.model_dump_json() for t, f in self.features_at.items()},
                        "blobs": {str(t): b.model_dump_json() for t, b in self.blobs_at.items()},
                        "motors": {str(t): m for t, m in self.motors_at.items()}},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        keys = state["heldout_keys"]
        rows = np.asarray(state["heldout"])
        heldout = [dict(zip(keys, (float(v) for v in row), strict=True))
                   for row in rows.reshape(-1, len(keys))] if keys else []
        for n, d in state["maps"].items():
            self.maps[n] = replace(self.maps[n], version=int(d["version"]), state=_state_from_arrays(d["state"]))
        self.samples, self.seen, self.lost = int(state["samples"]), int(state["seen"]), int(state["lost"])
        self.phase, self.last_tick, self.curve = state["phase"], int(state["last_tick"]), list(state["curve"])
        self.train = np.asarray(state.get("train", np.zeros((0, 0)))).tolist()
        self.body.load_state_dict(state["body"])
        self.heldout = heldout
        p = state.get("pending", {})
        self.joints_at = {int(t): dict(q) for t, q in p.get("joints", {}).items()}
        self.features_at = {int(t): StereoFeatures.model_validate_json(f) for t, f in p.get("features", {}).items()}
        self.blobs_at = {int(t): BlobFeatures.model_validate_json(b) for t, b in p.get("blobs", {}).items()}
        self.motors_at = {int(t): dict(m) for t, m in p.get("motors", {}).items()}
