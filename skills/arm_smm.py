"""Arm (kinematic) sensory-motor maps of Lopes 2006, section 2.1 (full-arm SMM 2.1.1, free-elbow SMM 2.1.2).

The SMM maps image features of the arm to the joint angles that give the same arm appearance. The thesis learns
it "sequentially: estimating the first angle, which is then used in the computation of the following angle and
so forth", with one feed-forward MLP per joint, one hidden layer of five neurons (section 2.1.1), and reports
the per-joint mean squared error in deg^2 (Table 2.1: 3.6e-2 for theta_1, theta_2 and 3.6 for theta_3,
theta_4, 3.6 being the training threshold).

Scheme implemented here (``SequentialSMM``):

* Joints are estimated in a fixed ``order`` (default ``0, 1, ..., n_joints - 1``). The MLP of the ``k``-th joint in
  that order (``k = 0, 1, ...``) takes ``inputs_k = transform(features, prev)`` where ``prev`` (shape ``(N, k)``,
  radians) holds the joints already estimated, in order. The default transform is the concatenation
  ``[features, prev]``, so model ``k`` has ``n_features + k`` inputs (``n_features + k - 1`` for the 1-based joint
  ``k`` of the brief). This is the generic form of the thesis' chain, where ``theta_1, theta_2`` are used to undo the
  shoulder rotation (eq. 2.1) before ``theta_3, theta_4`` are estimated; ``shoulder_compensated_transform`` is
  that explicit eq.-2.1 stage for 3-D features, selectable by the caller.
* Training uses the true previous joints (self-observation gives the motor commands, section 2.1.1) by default
  (``chain="true"``); ``chain="predicted"`` trains each stage on the previous stages' own estimates instead, so
  it learns to absorb their errors. ``predict`` always chains the estimates.
* Each MLP: inputs standardised per column (zero mean, unit std), one hidden layer of ``hidden`` units with the
  symmetric sigmoid ``tanh``, linear output on the target scaled to zero mean / unit std, full-batch iRPROP-
  (RPROP without weight back-tracking, OpenCV's defaults: step0 0.1, eta+ 1.2, eta- 0.5, step in [1e-6, 50]).

Free-elbow SMM (section 2.1.2, ``FreeElbowSMM``): the inputs are the hand (wrist) features only, the elbow is left
free. The redundant joint (the thesis' theta_3, the rotation about the upper arm) is *chosen* by the caller, e.g.
a comfortable value far from the joint limits (``choose_free_angle``), and the other joints are estimated
sequentially from ``[hand features, chosen angle]`` in the thesis' order: theta_4 (from the shoulder-hand
distance), then theta_1, then theta_2 (order ``3, 0, 1`` for four joints, 0-based).

Gotcha: the brief asked for ``cv2.ml.ANN_MLP``; the installed OpenCV (5.x) ships without the ``ml`` module (moved
out of the main build), so the same network and training rule are implemented in numpy (``MLP``). Serialisation
is therefore a plain dict of lists (``to_dict``/``from_dict``), JSON-compatible.

Units: joint angles in radians everywhere in the API except ``mse_per_joint`` (deg^2, Table 2.1's unit); features
in the caller's units (image pixels, metres for stereo 3-D positions).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from skills.mlp import MLP
from skills.rotations import rot_y, rot_z

Transform = Callable[[np.ndarray, np.ndarray], np.ndarray]


def concat_transform(features: np.ndarray, prev: np.ndarray) -> np.ndarray:
    """Default chain input: ``[features, prev]``, shape ``(N, n_features + k)`` (section 2.1.1, sequential)."""
    return np.concatenate([features, prev], axis=1)


def shoulder_compensate(elbow: np.ndarray, wrist: np.ndarray, theta1: np.ndarray, theta2: np.ndarray) -> np.ndarray:
    """Eq. 2.1 in 3-D: the forearm vector ``wrist - elbow`` expressed in the upper-arm frame, i.e. with the shoulder
    rotation ``R_zy(theta1, theta2) = Rz(theta1) Ry(theta2)`` undone: ``R_zy^T (wrist - elbow)``.

    ``elbow``, ``wrist``: ``(N, 3)`` shoulder-centred positions (caller's units); ``theta1``, ``theta2``: ``(N,)``
    rad. Returns ``(N, 3)``. With stereo 3-D features the thesis' depth term ``sqrt(s^2 L1^2 - l1^2)`` is measured
    directly, so no scale factor is needed.
    """
    r = rot_z(theta1) @ rot_y(theta2)
    return np.einsum("nji,nj->ni", r, wrist - elbow)


def shoulder_compensated_transform(features: np.ndarray, prev: np.ndarray) -> np.ndarray:
    """Chain input following the thesis literally for features ``[elbow(3), wrist(3)]`` (shoulder-centred):
    stages 0, 1 (theta_1, theta_2) see the raw features; later stages see the eq.-2.1 compensated forearm
    ``(N, 3)`` plus the joints after theta_2 already estimated. Returns ``(N, 6)`` or ``(N, 3 + k - 2)``."""
    if prev.shape[1] < 2:
        return np.concatenate([features, prev], axis=1)
    fore = shoulder_compensate(features[:, 0:3], features[:, 3:6], prev[:, 0], prev[:, 1])
    return np.concatenate([fore, prev[:, 2:]], axis=1)


def arm_features(shoulder: np.ndarray, elbow: np.ndarray, wrist: np.ndarray) -> np.ndarray:
    """Full-arm SMM features: shoulder-centred elbow and wrist positions ``[elbow - shoulder, wrist - shoulder]``.

    Inputs ``(N, d)`` with ``d = 2`` (image pixels) or ``3`` (stereo, metres); returns ``(N, 2 d)``."""
    shoulder = np.atleast_2d(np.asarray(shoulder, float))
    return np.concatenate([np.atleast_2d(elbow) - shoulder, np.atleast_2d(wrist) - shoulder], axis=1)


def hand_features(shoulder: np.ndarray, wrist: np.ndarray) -> np.ndarray:
    """Free-elbow SMM features (section 2.1.2): shoulder-centred hand position ``(N, d)``; with ``d = 3`` the last
    column is the shoulder-hand depth ``dZ_w`` of the thesis."""
    return np.atleast_2d(np.asarray(wrist, float)) - np.atleast_2d(np.asarray(shoulder, float))


class SequentialSMM:
    """Sequential per-joint SMM (section 2.1.1): one ``MLP(hidden)`` per joint, joint ``order[k]`` estimated from
    ``transform(features, joints_so_far)``.

    ``features``: ``(N, n_features)``; ``joints``: ``(N, n_joints)`` rad, columns in the caller's joint numbering
    (``order`` only sets the estimation sequence). ``transform`` is not serialised: pass it again to ``from_dict``.
    """

    def __init__(
        self,
        n_joints: int,
        hidden: int = 5,
        *,
        order: Sequence[int] | None = None,
        transform: Transform | None = None,
        chain: str = "true",
        max_iter: int = 3000,
        seed: int = 0,
    ) -> None:
        self.n_joints, self.hidden = int(n_joints), int(hidden)
        self.order = list(range(self.n_joints)) if order is None else [int(i) for i in order]
        if sorted(self.order) != list(range(self.n_joints)):
            raise ValueError(f"order {self.order} is not a permutation of range({self.n_joints})")
        if chain not in ("true", "predicted"):
            raise ValueError("chain must be 'true' or 'predicted'")
        self.transform = transform or concat_transform
        self.chain, self.max_iter, self.seed = chain, int(max_iter), int(seed)
        self.models: list[MLP] = []

    def fit(self, features: np.ndarray, joints: np.ndarray) -> SequentialSMM:
        """Train the ``n_joints`` MLPs in ``order``; model ``k`` gets seed ``seed + k``."""
        f = np.atleast_2d(np.asarray(features, float))
        q = np.atleast_2d(np.asarray(joints, float))
        if q.shape != (len(f), self.n_joints):
            raise ValueError(f"joints shape {q.shape}, expected {(len(f), self.n_joints)}")
        self.models = []
        prev = np.zeros((len(f), 0))
        for k, j in enumerate(self.order):
            x = self.transform(f, prev)
            m = MLP(x.shape[1], self.hidden).fit(x, q[:, j], max_iter=self.max_iter, seed=self.seed + k)
            self.models.append(m)
            nxt = q[:, j] if self.chain == "true" else m.predict(x)[:, 0]
            prev = np.concatenate([prev, nxt[:, None]], axis=1)
        return self

    def predict(self, features: np.ndarray) -> np.ndarray:
        """``features (N, n_features)`` -> joints ``(N, n_joints)`` rad, chaining each stage's estimate."""
        if not self.models:
            raise RuntimeError("SequentialSMM is not fitted")
        f = np.atleast_2d(np.asarray(features, float))
        out = np.zeros((len(f), self.n_joints))
        prev = np.zeros((len(f), 0))
        for m, j in zip(self.models, self.order, strict=True):
            est = m.predict(self.transform(f, prev))[:, 0]
            out[:, j] = est
            prev = np.concatenate([prev, est[:, None]], axis=1)
        return out

    def mse_per_joint(self, features: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """Per-joint mean squared error of ``predict(features)`` against ``joints`` (rad), in deg^2 (Table 2.1);
        shape ``(n_joints,)`` in the caller's joint numbering."""
        err = np.degrees(self.predict(features) - np.atleast_2d(np.asarray(joints, float)))
        return np.mean(err**2, axis=0)

    def input_sizes(self) -> list[int]:
        """Number of inputs of each stage's MLP, in estimation order."""
        return [m.n_in for m in self.models]

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible dict (all but ``transform``)."""
        return {
            "n_joints": self.n_joints,
            "hidden": self.hidden,
            "order": list(self.order),
            "chain": self.chain,
            "max_iter": self.max_iter,
            "seed": self.seed,
            "models": [m.to_dict() for m in self.models],
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any], transform: Transform | None = None) -> SequentialSMM:
        s = cls(
            d["n_joints"],
            d["hidden"],
            order=d["order"],
            transform=transform,
            chain=d["chain"],
            max_iter=d["max_iter"],
            seed=d["seed"],
        )
        s.models = [MLP.from_dict(m) for m in d["models"]]
        return s


class FreeElbowSMM:
    """Free-elbow SMM (section 2.1.2): hand features + a chosen redundant angle -> the remaining joints.

    ``free_joint`` (default 2, the thesis' theta_3) is an input, not an output. ``order`` is the estimation sequence
    of the other joints (default for four joints: ``3, 0, 1``, i.e. theta_4, theta_1, theta_2 as in the thesis).
    ``predict(hand, free_angle)`` returns all ``n_joints`` joints ``(N, n_joints)`` rad, the free one copied from
    the input.
    """

    def __init__(
        self,
        n_joints: int = 4,
        hidden: int = 5,
        *,
        free_joint: int = 2,
        order: Sequence[int] | None = None,
        chain: str = "true",
        max_iter: int = 3000,
        seed: int = 0,
    ) -> None:
        self.n_joints, self.free_joint = int(n_joints), int(free_joint)
        others = [j for j in range(self.n_joints) if j != self.free_joint]
        if order is None:
            order = [3, 0, 1] if (self.n_joints, self.free_joint) == (4, 2) else others
        if sorted(order) != others:
            raise ValueError(f"order {list(order)} must list the joints {others}")
        self.others = others
        self.order = [int(j) for j in order]
        # Joint indices within the inner SMM, whose outputs are the joints `others` in that order.
        inner_order = [others.index(j) for j in self.order]
        self.smm = SequentialSMM(len(others), hidden, order=inner_order, chain=chain, max_iter=max_iter, seed=seed)

    def _inputs(self, hand: np.ndarray, free_angle: np.ndarray | float) -> np.ndarray:
        h = np.atleast_2d(np.asarray(hand, float))
        a = np.broadcast_to(np.asarray(free_angle, float), (len(h),))
        return np.concatenate([h, a[:, None]], axis=1)

    def fit(self, hand: np.ndarray, joints: np.ndarray) -> FreeElbowSMM:
        """``hand (N, d)``, ``joints (N, n_joints)`` rad (the free joint's column is used as input)."""
        q = np.atleast_2d(np.asarray(joints, float))
        self.smm.fit(self._inputs(hand, q[:, self.free_joint]), q[:, self.others])
        return self

    def predict(self, hand: np.ndarray, free_angle: np.ndarray | float) -> np.ndarray:
        """``hand (N, d)``, ``free_angle`` scalar or ``(N,)`` rad -> joints ``(N, n_joints)`` rad."""
        x = self._inputs(hand, free_angle)
        out = np.zeros((len(x), self.n_joints))
        out[:, self.others] = self.smm.predict(x)
        out[:, self.free_joint] = x[:, -1]
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "n_joints": self.n_joints,
            "free_joint": self.free_joint,
            "order": self.order,
            "smm": self.smm.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FreeElbowSMM:
        inner = d["smm"]
        s = cls(d["n_joints"], inner["hidden"], free_joint=d["free_joint"], order=d["order"], chain=inner["chain"])
        s.smm = SequentialSMM.from_dict(inner)
        return s


def limit_clearance_score(joints: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Section 2.1.2's comfort criterion, read as: sum over joints of the signed squared clearance to the nearest
    limit, ``sum_i sign(c_i) c_i^2`` with ``c_i = min(theta_i - lo_i, hi_i - theta_i)`` (rad); joints beyond a
    limit count negatively. ``joints (N, n)`` -> ``(N,)``; larger is more comfortable."""
    c = np.minimum(joints - np.asarray(lower, float), np.asarray(upper, float) - joints)
    return np.sum(np.sign(c) * c**2, axis=-1)


def choose_free_angle(
    smm: FreeElbowSMM, hand: np.ndarray, candidates: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Pick, per hand position, the candidate free angle maximising ``limit_clearance_score`` (section 2.1.2's
    ``argmax_theta3 sum_i (theta_i - theta_i^limits)^2``, searched over ``candidates (M,)`` rad instead of the
    thesis' iterative process). ``hand (N, d)``; returns ``(angles (N,), joints (N, n_joints))`` rad."""
    h = np.atleast_2d(np.asarray(hand, float))
    cand = np.asarray(candidates, float).ravel()
    all_q = np.stack([smm.predict(h, a) for a in cand], axis=1)  # (N, M, n)
    best = np.argmax(limit_clearance_score(all_q, lower, upper), axis=1)
    idx = np.arange(len(h))
    return cand[best], all_q[idx, best]
