"""Forward kinematics of the demonstrator (numpy) and where it sits: the world pose of its frame D."""

from __future__ import annotations

import math

import numpy as np

from schemas.truth import BodyGeometry
from sim.demonstrator.body import build_links
from sim.demonstrator.hand import hand_dims
from sim.demonstrator.joints import JOINT_INDEX, JOINT_NAMES, LINK_PREFIX
from sim.demonstrator.script import pose_library
from sim.scene_config import DemonstratorBody, DemonstratorConfig, SceneConfig
from skills.rotations import axis_angle, pose


class Kinematics:
    """Forward kinematics of the demonstrator's tree for a root pose and a full joint vector (qpos order
    of :data:`JOINT_NAMES`)."""

    def __init__(self, body: DemonstratorBody | None = None) -> None:
        self.body = body or DemonstratorBody()
        self.links = build_links(self.body)
        self.link_names = [lk.name for lk in self.links]
        self.link_index = {n: i for i, n in enumerate(self.link_names)}
        self.hand = hand_dims(self.body.hand_scale)
        self._qidx = [JOINT_INDEX[lk.joint.name] if lk.joint else -1 for lk in self.links]
        self._chains: list[list[int]] = []
        for lk in self.links:
            chain = [] if lk.parent is None else list(self._chains[lk.parent])
            self._chains.append(chain + [len(self._chains)])

    def fk(self, root: np.ndarray, q: np.ndarray) -> np.ndarray:
        """World 4x4 transforms of every link (N x 4 x 4)."""
        out = np.empty((len(self.links), 4, 4))
        for i, lk in enumerate(self.links):
            if lk.joint is None:
                out[i] = root
                continue
            T = out[lk.parent] @ lk.joint.origin
            T[:3, :3] = T[:3, :3] @ axis_angle(lk.joint.axis, float(q[self._qidx[i]]))
            out[i] = T
        return out

    def joint_frames(
        self, root: np.ndarray, q: np.ndarray
    ) -> tuple[np.ndarray, dict[str, tuple[np.ndarray, np.ndarray]]]:
        """Link transforms and, per joint name, its world axis and origin."""
        T = self.fk(root, q)
        axes = {}
        for i, lk in enumerate(self.links):
            if lk.joint is not None:
                axes[lk.joint.name] = (T[i, :3, :3] @ lk.joint.axis, T[i, :3, 3].copy())
        return T, axes

    def pinch_point(self, side: str) -> np.ndarray:
        """Palm-frame point midway between the thumb and index fingertips of the ``precision`` hand pose."""
        q = np.zeros(len(JOINT_NAMES))
        for jn, v in pose_library().hand["precision"].items():
            q[JOINT_INDEX[f"{side}_{jn}"]] = v
        T = self.fk(np.eye(4), q)
        inv = np.linalg.inv(T[self.link_index[f"{LINK_PREFIX}{side}_palm"]])
        tips = []
        for link, length in (
            (f"{side}_thumb_2", self.hand.fingers["thumb"][2]),
            (f"{side}_index_3", self.hand.fingers["index"][2]),
        ):
            tips.append(
                (inv @ T[self.link_index[LINK_PREFIX + link]] @ np.array([length, 0.0, 0.0, 1.0]))[:3]
            )
        return 0.5 * (tips[0] + tips[1])

    def link(self, root: np.ndarray, q: np.ndarray, index: int) -> np.ndarray:
        """World 4x4 of one link (only its chain from the root is computed)."""
        chain = self._chains[index]
        T = root.copy()
        for i in chain[1:]:
            lk = self.links[i]
            assert lk.joint is not None
            T = T @ lk.joint.origin
            T[:3, :3] = T[:3, :3] @ axis_angle(lk.joint.axis, float(q[self._qidx[i]]))
        return T

    def palm(self, root: np.ndarray, q: np.ndarray, side: str) -> np.ndarray:
        return self.link(root, q, self.link_index[f"{LINK_PREFIX}{side}_palm"])

    def geometry(self) -> list[BodyGeometry]:
        return [
            BodyGeometry(name=lk.name, group="demonstrator", shapes=list(lk.shapes))
            for lk in self.links
            if lk.shapes
        ]


def demonstrator_geometry(body: DemonstratorBody | None = None) -> list[BodyGeometry]:
    """Truth geometry: one body per demonstrator link that has shapes (the same order as
    :meth:`Demonstrator.poses`)."""
    return Kinematics(body).geometry()


def demonstrator_root(scene_cfg: SceneConfig, cfg: DemonstratorConfig) -> np.ndarray:
    """World 4x4 of the demonstrator frame for an azimuth about the table centre (0 deg: the robot's side,
    180 deg: across the table, counter-clockwise seen from above), facing the table centre."""
    a = math.radians(cfg.azimuth_deg)
    out = np.array([-math.cos(a), -math.sin(a), 0.0])  # from the table centre toward the demonstrator
    if cfg.distance is not None:
        d = cfg.distance
    else:
        d = scene_cfg.table.edge_distance(out) + cfg.clearance + cfg.body.torso_depth / 2
    c = scene_cfg.table.center
    return pose((c[0] + d * out[0], c[1] + d * out[1], 0.0), axis_angle((0, 0, 1), a))

