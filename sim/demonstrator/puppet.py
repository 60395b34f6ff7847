"""The puppet in SAPIEN: the articulation built from the body data (visual shapes only, gravity off, fixed
root), written with ``set_qpos`` when its joints change; placement around the table, queries, truth poses."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from schemas.truth import BodyGeometry, Shape
from sim.demonstrator.grasp import DemoEvent, GraspMixin, Held
from sim.demonstrator.joints import BODY_JOINTS, JOINT_INDEX, JOINT_NAMES, LINK_PREFIX, SIDES, joint_limits
from sim.demonstrator.kinematics import Kinematics, demonstrator_root
from sim.demonstrator.player import Playback, PlayerMixin
from sim.demonstrator.reach import ReachMixin
from sim.scene_config import DemonstratorConfig, SceneConfig
from skills.rotations import matrix_to_quat, pose, rotation_from_x_to

if TYPE_CHECKING:
    import sapien

    from sim.world import World


class Demonstrator(PlayerMixin, ReachMixin, GraspMixin):
    """The puppet in a SAPIEN scene. ``world`` (optional) gives it objects to reach for and grasp.

    ``step(t)`` (t: simulation seconds) advances the playing script and writes the joint positions; call it
    before stepping physics. Held objects are driven as kinematic bodies to follow the palm.
    """

    def __init__(
        self,
        scene: sapien.Scene,
        world: World | None = None,
        config: DemonstratorConfig | None = None,
        scene_config: SceneConfig | None = None,
    ) -> None:
        import sapien

        self.scene = scene
        self.world = world
        self.scene_config = scene_config or (world.config if world is not None else SceneConfig())
        self.config = config or self.scene_config.demonstrator
        self.kin = Kinematics(self.config.body)
        self.root = demonstrator_root(self.scene_config, self.config)
        self.q = np.zeros(len(JOINT_NAMES))
        self._apply_named(self.q, self.config.rest_pose, SIDES, "relaxed")
        self._pinch = {side: self.kin.pinch_point(side) for side in SIDES}
        self.held: dict[str, Held] = {}
        self.events: list[DemoEvent] = []
        self.playback: Playback | None = None
        self.t = 0.0

        ab = scene.create_articulation_builder()
        builders: list[Any] = []
        for lk in self.kin.links:
            lb = ab.create_link_builder(None if lk.parent is None else builders[lk.parent])
            lb.set_name(lk.name)
            if lk.joint is not None:
                rj = rotation_from_x_to(lk.joint.axis)
                lb.set_joint_name(LINK_PREFIX + lk.joint.name)
                lb.set_joint_properties(
                    "revolute",
                    [[lk.joint.lower, lk.joint.upper]],
                    sapien.Pose(lk.joint.origin @ pose(rotation=rj)),
                    sapien.Pose(pose(rotation=rj)),
                )
            for s in lk.shapes:
                _add_visual(lb, s)
            lb.set_mass_and_inertia(0.2, sapien.Pose(), [1e-3, 1e-3, 1e-3])
            builders.append(lb)
        ab.set_initial_pose(sapien.Pose(self.root))
        self.articulation = ab.build(fix_root_link=True)
        self.articulation.set_name("demonstrator")
        for link in self.articulation.links:
            link.disable_gravity = True
        names = [j.name.removeprefix(LINK_PREFIX) for j in self.articulation.active_joints]
        self._to_sapien = np.array([JOINT_INDEX[n] for n in names])  # sapien qpos[i] = q[_to_sapien[i]]
        by_name = {lk.name: lk for lk in self.articulation.links}
        self._truth_links = [by_name[g.name] for g in self.kin.geometry()]
        self._zero_qvel = np.zeros(self.articulation.dof, dtype=np.float32)
        self._written: np.ndarray | None = None
        self._write()
        if self.config.script:
            self.play(self.config.script, start_time=self.config.start_s, loop=self.config.loop)

    # ---- placement ----
    def set_azimuth(self, azimuth_deg: float, distance: float | None = None) -> None:
        """Move the demonstrator around the table (``distance`` None: at the table edge plus clearance)."""
        import sapien

        self.config = self.config.model_copy(update={"azimuth_deg": float(azimuth_deg), "distance": distance})
        self.root = demonstrator_root(self.scene_config, self.config)
        self.articulation.set_root_pose(sapien.Pose(self.root))
        self._write(force=True)

    @property
    def azimuth_deg(self) -> float:
        return self.config.azimuth_deg

    @property
    def joint_names(self) -> list[str]:
        return list(JOINT_NAMES)

    @property
    def link_names(self) -> list[str]:
        return [g.name for g in self.kin.geometry()]

    # ---- queries (from the numpy kinematics; they match SAPIEN's link poses) ----
    def link_transform(self, link: str) -> np.ndarray:
        name = link if link.startswith(LINK_PREFIX) else LINK_PREFIX + link
        return self.kin.fk(self.root, self.q)[self.kin.link_index[name]]

    def palm_transform(self, side: str = "r") -> np.ndarray:
        return self.kin.palm(self.root, self.q, side[0])

    def grasp_point(self, side: str = "r") -> np.ndarray:
        """World position of the palm-surface point that reaches for objects."""
        T = self.palm_transform(side)
        return T[:3, :3] @ self.kin.hand.grasp_point + T[:3, 3]

    def wrist_position(self, side: str = "r") -> np.ndarray:
        return self.link_transform(f"{side[0]}_palm")[:3, 3].copy()

    def joint_positions(self) -> dict[str, float]:
        return {n: float(v) for n, v in zip(JOINT_NAMES, self.q, strict=True)}

    def set_joint_positions(self, values: dict[str, float]) -> None:
        """Set joints directly (outside any script; the next ``step`` of a playing script overrides them)."""
        for n, v in values.items():
            lo, hi = joint_limits(n)
            self.q[JOINT_INDEX[n]] = min(max(float(v), lo), hi)
        self._write()


    def reset(self) -> None:
        """Stop, let go of held objects (they drop), back to the rest posture, forget the events."""
        self.playback = None
        for side in list(self.held):
            self._release(side, self.kin.palm(self.root, self.q, side))
        self._apply_named(self.q, self.config.rest_pose, SIDES, "relaxed")
        self.q[[JOINT_INDEX[n] for n in BODY_JOINTS]] = 0.0
        self.events.clear()
        self._write()

    # ---- writing to SAPIEN ----
    def _write(self, force: bool = False) -> None:
        """Write the joints to SAPIEN and drive held objects; nothing to do when nothing moved (the puppet
        has no gravity and no contacts, and a kinematic body stays where it was driven)."""
        if not force and self._written is not None and np.array_equal(self._written, self.q):
            return
        if self.held and self.world is not None:  # e.g. world.reset() made an object dynamic again
            self.held = {side: h for side, h in self.held.items() if self.world.is_held(h.name)}
        art = self.articulation
        art.set_qpos(self.q[self._to_sapien].astype(np.float32))
        art.set_qvel(self._zero_qvel)
        self._written = self.q.copy()
        if self.held and self.world is not None:
            for side, h in self.held.items():
                P = self.kin.palm(self.root, self.q, side) @ h.rel
                self.world.move_held(h.name, P[:3, 3], matrix_to_quat(P[:3, :3]))

    # ---- truth ----
    def geometry(self) -> list[BodyGeometry]:
        return self.kin.geometry()

    def poses(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Names, world positions (N x 3) and quaternions (N x 4, w x y z) of the links with shapes."""
        names = [lk.name for lk in self._truth_links]
        pos = np.empty((len(names), 3))
        quat = np.empty((len(names), 4))
        for i, lk in enumerate(self._truth_links):
            p = lk.entity_pose
            pos[i] = p.p
            quat[i] = p.q
        return names, pos, quat


def demonstrator_poses(demo: Demonstrator) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Truth poses of the demonstrator's links (same order as :func:`demonstrator_geometry`)."""
    return demo.poses()


def build_demonstrator(
    scene: sapien.Scene, world: World | None = None, config: DemonstratorConfig | None = None
) -> Demonstrator | None:
    """The demonstrator of ``world``'s scene config (or ``config``), or None when it is disabled."""
    cfg = config or (world.config.demonstrator if world is not None else DemonstratorConfig())
    if not cfg.enabled:
        return None
    return Demonstrator(scene, world, cfg)


def _add_visual(builder: Any, s: Shape) -> None:
    import sapien

    pose = sapien.Pose(np.asarray(s.position, dtype=np.float32), np.asarray(s.quaternion, dtype=np.float32))
    mat = sapien.render.RenderMaterial(base_color=list(s.rgba))
    mat.roughness = 0.7
    if s.kind == "box":
        builder.add_box_visual(pose=pose, half_size=list(s.size), material=mat)
    elif s.kind == "sphere":
        builder.add_sphere_visual(pose=pose, radius=s.size[0], material=mat)
    elif s.kind == "capsule":
        builder.add_capsule_visual(pose=pose, radius=s.size[0], half_length=s.size[1], material=mat)
    else:
        builder.add_cylinder_visual(pose=pose, radius=s.size[0], half_length=s.size[1], material=mat)
