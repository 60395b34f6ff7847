"""The arm-map learner's batch-trained maps (thesis sections 2.1 and 2.2): what it gathers while babbling, and
the fit when the sample budget is reached. Not an actor: :class:`~actors.arm_learner.ArmLearner` owns one.

* **Full-arm SMM** (2.1.1, Table 2.1) and **free-elbow SMM** (2.1.2): per sample, the elbow marker (cyan) and
  the hand marker (green) are triangulated from both eyes (:func:`skills.arm_features.triangulate`, with the
  innate head geometry: baseline and tilt-axis offset); the shoulder is where the elbow never leaves the sphere
  of (:func:`skills.arm_features.fit_sphere_centre`), so no shoulder marker is needed. Features
  ``[elbow - shoulder, wrist - shoulder]`` -> ``arm_1..arm_4`` by one 5-hidden-unit MLP per joint, learned
  joint by joint (:class:`skills.arm_smm.SequentialSMM`); the free-elbow SMM takes the hand only and the
  chosen upper-arm rotation (:class:`skills.arm_smm.FreeElbowSMM`).
* **Hand map** (2.2): every ``hand_every`` ticks (default 2, at most 1200 images) the left image's hand,
  segmented around its marker and scale-normalised (:func:`skills.hand_segment.hand_vector`), with the four
  hand motor positions; PCA to 15 components and one MLP per motor (:class:`skills.hand_map.HandMap`). The
  robot's hand has four tendon motors (sim/README.md), so the map outputs motor angles, each the common angle
  of the finger joints its tendon drives.

Samples carry the learner's held-out flag; the fits train on the others and report held-out errors.
Arrays are kept compact (float32, hand vectors float16) so the per-tick checkpoint stays small.
Its data lives in a :class:`BodyMapsState` inside the learner's state (checkpointed by the host).
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from runtime.state import ActorState, Array
from skills.arm_features import fit_sphere_centre, full_arm_features, triangulate
from skills.arm_smm import FreeElbowSMM, SequentialSMM
from skills.hand_map import HandMap
from skills.hand_segment import hand_vector

log = logging.getLogger(__name__)

HAND_SIZE = (16, 16)


class BodyMapsState(ActorState):
    """What the body maps gathered, and their fits: part of the learner's state."""

    arm: Array
    """(N, 6 + n_joints + 1) float32: elbow and wrist [m, head frame], joints [rad], held-out flag."""
    hand: Array
    """(N, 256) float16: the scale-normalised 16x16 hand images."""
    hand_q: Array
    """(N, n_motors + 1) float32: hand motor positions [rad], held-out flag."""
    results: dict[str, Any] = {}
    models: dict[str, dict[str, Any]] = {}

    @classmethod
    def empty(cls, n_joints: int, n_motors: int) -> BodyMapsState:
        return cls(arm=np.zeros((0, 6 + n_joints + 1), dtype=np.float32),
                   hand=np.zeros((0, HAND_SIZE[0] * HAND_SIZE[1]), dtype=np.float16),
                   hand_q=np.zeros((0, n_motors + 1), dtype=np.float32))


class BodyMaps:
    """Gathering and fitting over a :class:`BodyMapsState` (owned by the learner's state)."""

    def __init__(self, arm_joints: list[str], hand_motors: list[str], state: BodyMapsState, *, baseline: float,
                 eye_offset: float, max_arm: int = 3000, max_hand: int = 1200, seed: int = 0) -> None:
        self.arm_joints, self.hand_motors = list(arm_joints), list(hand_motors)
        self.baseline, self.eye_offset = baseline, eye_offset
        self.max_arm, self.max_hand, self.seed = max_arm, max_hand, seed
        self.s = state

    @property
    def arm(self) -> np.ndarray:
        return self.s.arm

    @property
    def hand(self) -> np.ndarray:
        return self.s.hand

    @property
    def models(self) -> dict[str, dict[str, Any]]:
        return self.s.models

    # ------------------------------------------------------------------------------------------ gathering

    def add_arm(self, q: dict[str, float], left: dict[str, Any], right: dict[str, Any],
                camera: tuple[float, float, float, float], held_out: bool) -> bool:
        """``left``/``right``: colour -> (u, v) of the blobs; needs ``green`` and ``cyan`` in both eyes."""
        if len(self.arm) >= self.max_arm or not all(c in e for c in ("green", "cyan") for e in (left, right)):
            return False
        fx, fy, cx, cy = camera
        pts = [triangulate(q["head_pan"], q["head_tilt"], q["eye_left_verge"], q["eye_right_verge"],
                           left[c], right[c], fx, fy, cx, cy, self.baseline, eye_offset=self.eye_offset)
               for c in ("cyan", "green")]
        if not all(np.all(np.isfinite(p)) for p in pts):
            return False
        row = np.concatenate([pts[0], pts[1], [q[j] for j in self.arm_joints], [float(held_out)]])
        self.s.arm = np.vstack([self.s.arm, row.astype(np.float32)[None]])
        return True

    def add_hand(self, rgb: np.ndarray, uv: tuple[float, float], area: float, motors: dict[str, float],
                 held_out: bool) -> bool:
        if len(self.hand) >= self.max_hand or not all(m in motors for m in self.hand_motors):
            return False
        v = hand_vector(rgb, uv, area, size=HAND_SIZE)
        if v is None:
            return False
        self.s.hand = np.vstack([self.s.hand, v.astype(np.float16)[None]])
        row = [motors[m] for m in self.hand_motors] + [float(held_out)]
        self.s.hand_q = np.vstack([self.s.hand_q, np.array(row, dtype=np.float32)[None]])
        return True

    # ------------------------------------------------------------------------------------------ fitting

    def fit(self) -> dict[str, Any]:
        """Fit what has enough data; returns ``{"table-2.1": report, "hand-map": report}`` (those fitted)."""
        out: dict[str, Any] = {}
        if len(self.hand) >= 30:
            out["hand-map"] = self._fit_hand()
        if len(self.arm) >= 50:
            out["table-2.1"] = self._fit_arm()
            if "hand-map" in out:  # the hand map's figures travel with Table 2.1's experiment too
                out["table-2.1"]["hand_map"] = out["hand-map"]
        self.s.results = out
        return out

    def _fit_arm(self) -> dict[str, Any]:
        a = self.arm.astype(float)
        elbow, wrist, q, held = a[:, 0:3], a[:, 3:6], a[:, 6:-1], a[:, -1] > 0.5
        shoulder, radius = fit_sphere_centre(elbow[~held])
        f = full_arm_features(elbow, wrist, shoulder)
        smm = SequentialSMM(len(self.arm_joints), 5, seed=self.seed).fit(f[~held], q[~held])
        free = FreeElbowSMM(len(self.arm_joints), 5, seed=self.seed).fit(f[~held, 3:6], q[~held])
        test = held if held.sum() >= 10 else np.ones_like(held)
        mse = smm.mse_per_joint(f[test], q[test])
        q_free = free.predict(f[test, 3:6], q[test, free.free_joint])
        mse_free = np.mean(np.degrees(q_free - q[test]) ** 2, axis=0)
        self.s.models["full_arm_smm"] = {"kind": "sequential_mlp", "inputs": ["elbow-shoulder", "wrist-shoulder"],
                                       "params": {"smm": smm.to_dict(), "shoulder_head_m": shoulder.tolist()}}
        self.s.models["free_elbow_smm"] = {"kind": "free_elbow_mlp", "inputs": ["wrist-shoulder", self.arm_joints[2]],
                                         "params": {"smm": free.to_dict(), "shoulder_head_m": shoulder.tolist()}}
        return {"samples": int(len(a)), "train": int((~held).sum()), "test": int(test.sum()),
                "joints": self.arm_joints, "mse_deg2": dict(zip(self.arm_joints, mse.tolist(), strict=True)),
                "free_elbow_mse_deg2": dict(zip(self.arm_joints, mse_free.tolist(), strict=True)),
                "shoulder_head_m": shoulder.tolist(), "upper_arm_radius_m": float(radius)}

    def _fit_hand(self) -> dict[str, Any]:
        v, q = self.s.hand.astype(float), self.s.hand_q.astype(float)
        held = q[:, -1] > 0.5
        q = q[:, :-1]
        hm = HandMap(size=HAND_SIZE, seed=self.seed).fit(v[~held], q[~held])
        test = held if held.sum() >= 5 else np.ones_like(held)
        err = hm.predict(v[test]) - q[test]
        rmse = np.sqrt(np.mean(err**2, axis=0))
        base = np.sqrt(np.mean((q[test] - q[~held].mean(axis=0)) ** 2, axis=0))
        self.s.models["hand_map"] = {"kind": "hand_map", "inputs": ["hand_image_16x16"], "params": hm.to_dict()}
        return {"samples": int(len(v)), "train": int((~held).sum()), "test": int(test.sum()),
                "motors": self.hand_motors, "rmse_rad": dict(zip(self.hand_motors, rmse.tolist(), strict=True)),
                "mean_predictor_rmse_rad": dict(zip(self.hand_motors, base.tolist(), strict=True))}
