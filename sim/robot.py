"""Baltazar in a SAPIEN 3 scene: load the URDF, set the PD drives, name tables, motors and tendons.

The body (sim/body_sim.py) builds on this::

    scene = sapien.Scene()                      # gravity on, set the timestep (1/240 s) yourself
    robot = load_robot(scene)                   # fixed root, drives set, at HOME, self-collision off
    set_drive_targets(robot, motor_joint_targets({"m_index": 1.2}))
    scene.step()

Motors (what commands name, :data:`MOTORS`): the 4 head joints and 6 arm joints by joint name, and the
hand's tendon motors :data:`HAND_MOTORS`. A hand motor's position is a closing angle [rad] in
:data:`MOTOR_LIMITS`; each of its joints follows it times its gear ratio (:data:`TENDONS`,
:data:`GEAR_RATIOS`). The tendon coupling (a finger that touches stops, the others keep closing) is the
body's controller, not the URDF's; :func:`motor_joint_targets` is the contact-free mapping.

Touch (:data:`TOUCH_SENSORS`): each finger's distal segment (its pulp, a thin box on the palm side, role "pulp"
in :func:`sim.urdf_gen.link_shapes`, and the segment itself) and the palm pad; :func:`touch_shapes` finds those
collision shapes.

Self-collision is off (every robot shape shares an ignore bit, :data:`ROBOT_IGNORE_GROUP_BIT`, and an id
:data:`ROBOT_COLLISION_ID`): robot links pass through one another but collide with the world.
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from schemas.truth import BodyGeometry, Shape
from sim import kinematics as kin
from sim.params import ALL_JOINTS, ARM_JOINTS, DEFAULT, HAND_JOINTS, HEAD_JOINTS, RobotParams
from sim.urdf_gen import DEFAULT_URDF, link_shapes, to_urdf

if TYPE_CHECKING:  # sapien is imported lazily: this module's tables are usable without it
    import sapien
    import sapien.physx

__all__ = [
    "ALL_JOINTS", "ARM_JOINTS", "DEFAULT_URDF", "GEAR_RATIOS", "HAND_JOINTS", "HAND_MOTORS", "HEAD_JOINTS",
    "HOME", "JOINT_LIMITS", "LINKS", "MOTORS", "MOTOR_JOINTS", "MOTOR_LIMITS", "ROBOT_COLLISION_ID",
    "ROBOT_IGNORE_GROUP_BIT", "TENDONS", "TOUCH_SENSORS", "joint_by_name", "joint_names", "link_by_name",
    "link_names", "link_pose_matrices", "load_robot", "motor_joint_targets", "qpos_dict", "robot_geometry",
    "set_drive_targets", "set_qpos", "touch_shapes", "urdf_for",
]

HAND_MOTORS: tuple[str, ...] = ("m_index", "m_thumb_rot", "m_thumb_close", "m_fingers")
"""The hand's 4 motors (App. A.4): index tendon, thumb rotation, thumb closing tendon, and one tendon
closing middle, ring and little together (ring and little mechanically coupled)."""

MOTORS: tuple[str, ...] = HEAD_JOINTS + ARM_JOINTS + HAND_MOTORS
"""All 14 motors: 4 head + 6 arm (named like their joints) + 4 hand."""

TENDONS: dict[str, list[str]] = {
    "m_index": ["index_1", "index_2", "index_3"],
    "m_thumb_close": ["thumb_1", "thumb_2"],
    "m_fingers": ["middle_1", "middle_2", "ring_1", "ring_2", "little_1", "little_2"],
    "m_thumb_rot": ["thumb_rot"],
}
"""Hand motor -> the joints its tendon (or, for ``m_thumb_rot``, its shaft) moves."""

GEAR_RATIOS: dict[str, dict[str, float]] = {m: {j: 1.0 for j in joints} for m, joints in TENDONS.items()}
"""Hand motor -> joint -> ratio (joint angle per motor angle, free flexion). All 1: the thesis gives none;
with 0..90 deg on both sides every joint reaches its full flexion with the motor."""

MOTOR_JOINTS: dict[str, list[str]] = {**{j: [j] for j in HEAD_JOINTS + ARM_JOINTS}, **TENDONS}
"""Every motor -> the joints it drives."""

_PARAMS_CHAIN = {j.name: j for j in kin.robot_chain(DEFAULT) if j.revolute}

JOINT_LIMITS: dict[str, tuple[float, float]] = {
    n: (_PARAMS_CHAIN[n].lower, _PARAMS_CHAIN[n].upper) for n in ALL_JOINTS
}
"""Joint -> (lower, upper) [rad]: Table A.2 for the arm, :class:`sim.params.HeadParams` /
:class:`sim.params.HandParams` for the rest."""

MOTOR_LIMITS: dict[str, tuple[float, float]] = {
    **{j: JOINT_LIMITS[j] for j in HEAD_JOINTS + ARM_JOINTS},
    **{m: (0.0, math.pi / 2) for m in HAND_MOTORS},
}
"""Motor -> (lower, upper) [rad] of its position / target: the joint's limits for head and arm motors,
0 (open) .. pi/2 (closed; thumb: rotated into opposition) for the hand motors."""

TOUCH_SENSORS: dict[str, str] = {
    "thumb": "thumb_2", "index": "index_3", "middle": "middle_2", "ring": "ring_2", "little": "little_2",
    "palm": "palm",
}
"""Touch sensor -> the link carrying its pad (App. A.4: "pressure sensors in the fingers pulp and palm")."""

LINKS: tuple[str, ...] = ("torso",) + tuple(j.child for j in kin.robot_chain(DEFAULT))
"""Every link of the URDF, parents first."""

HOME: dict[str, float] = {
    "head_pan": 0.502, "head_tilt": -0.953, "eye_left_verge": 0.063, "eye_right_verge": 0.063,
    "arm_1": -0.617, "arm_2": -0.488, "arm_3": -0.84, "arm_4": -1.523, "arm_5": -0.813, "arm_6": 0.067,
    **{j: 0.0 for j in HAND_JOINTS},
}
"""Start pose [rad]: the open hand 8 cm above the table, palm down, at about (0.37, -0.26, 0.85) m (palm
centre), the head looking at ``hand_marker`` with both eyes verged on it (found with
:mod:`sim.kinematics`; tests check the marker is in both eye images)."""

ROBOT_IGNORE_GROUP_BIT = 1 << 30
"""Bit of collision group 2 (SAPIEN's "ignore group") set on every robot shape."""
ROBOT_COLLISION_ID = 0xBA17
"""Collision group 3 (SAPIEN's "id group", low 16 bits) of every robot shape: with the ignore bit, robot
shapes never collide with each other (SAPIEN: ignore iff g2 & g2' and g3 == g3')."""


# ------------------------------------------------------------------------------------------ loading


def urdf_for(params: RobotParams = DEFAULT) -> Path:
    """The URDF of ``params``: the committed one for :data:`sim.params.DEFAULT`, else one generated into the
    temporary folder (named by a hash of its text, so it is written once)."""
    if params == DEFAULT:
        return DEFAULT_URDF
    text = to_urdf(params)
    path = Path(tempfile.gettempdir()) / f"baltazar-{hashlib.sha1(text.encode()).hexdigest()[:12]}.urdf"
    if not path.is_file() or path.read_text() != text:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        tmp.replace(path)
    return path


def load_robot(
    scene: sapien.Scene,
    urdf_path: Path | str | None = None,
    params: RobotParams = DEFAULT,
    *,
    initial: Mapping[str, float] | None = None,
    self_collision: bool = False,
) -> sapien.physx.PhysxArticulation:
    """Load the URDF into ``scene`` (fixed root at the :class:`sim.params.Placement` pose), set the PD drive
    of every active joint from :meth:`RobotParams.drive_gains`, put it at ``initial`` (default
    :data:`HOME`; missing joints 0) with zero velocity and drive targets equal to that pose.

    ``urdf_path`` None: the URDF of ``params`` (:func:`urdf_for`; the committed file for the defaults). A
    given ``urdf_path`` must have been generated from ``params`` (placement and gains are read from them).
    """
    loader = scene.create_urdf_loader()
    loader.fix_root_link = True
    robot = loader.load(str(urdf_for(params) if urdf_path is None else urdf_path))
    robot.set_name("baltazar")
    robot.set_root_pose(_pose(kin.world_T_base(params)))
    # Never sleep: a sleeping PhysX articulation freezes (and keeps reporting its last qvel) until woken.
    robot.set_sleep_threshold(0.0)
    for joint in robot.get_active_joints():
        g = params.drive_gains(joint.name)
        joint.set_drive_property(g.stiffness, g.damping, g.force_limit, "force")
        joint.set_armature(np.array([g.armature], dtype=np.float32))
        joint.set_friction(g.friction)
    skin = _material(params.physics.hand_friction)
    hand_links = {"palm", *HAND_JOINTS}
    for link in robot.get_links():
        if link.name in hand_links:
            for shape in link.get_collision_shapes():
                shape.set_physical_material(skin)
    if not self_collision:
        for link in robot.get_links():
            for shape in link.get_collision_shapes():
                g0, g1, g2, _ = shape.get_collision_groups()
                shape.set_collision_groups([g0, g1, g2 | ROBOT_IGNORE_GROUP_BIT, ROBOT_COLLISION_ID])
    q0 = dict(HOME if initial is None else initial)
    set_qpos(robot, q0)
    robot.set_qvel(np.zeros(robot.dof, dtype=np.float32))
    set_drive_targets(robot, {n: q0.get(n, 0.0) for n in joint_names(robot)})
    return robot


def _material(friction: float) -> sapien.physx.PhysxMaterial:
    import sapien

    return sapien.physx.PhysxMaterial(friction, friction, 0.0)


def _pose(t: np.ndarray) -> sapien.Pose:
    import sapien

    return sapien.Pose(p=np.asarray(t[:3, 3], dtype=np.float32),
                       q=np.asarray(kin.quat_wxyz(t), dtype=np.float32))


# ------------------------------------------------------------------------------------ name helpers


def joint_names(articulation: sapien.physx.PhysxArticulation) -> list[str]:
    """Names of the active (revolute) joints in SAPIEN's qpos order."""
    return [j.name for j in articulation.get_active_joints()]


def joint_by_name(articulation: sapien.physx.PhysxArticulation,
                  name: str) -> sapien.physx.PhysxArticulationJoint:
    for j in articulation.get_joints():
        if j.name == name:
            return j
    raise KeyError(f"no joint {name!r}")


def link_by_name(articulation: sapien.physx.PhysxArticulation,
                 name: str) -> sapien.physx.PhysxArticulationLinkComponent:
    for link in articulation.get_links():
        if link.name == name:
            return link
    raise KeyError(f"no link {name!r}")


def link_names(articulation: sapien.physx.PhysxArticulation) -> list[str]:
    return [link.name for link in articulation.get_links()]


def qpos_dict(articulation: sapien.physx.PhysxArticulation) -> dict[str, float]:
    """Joint positions [rad] by joint name."""
    return dict(zip(joint_names(articulation), (float(v) for v in articulation.get_qpos()), strict=True))


def set_qpos(articulation: sapien.physx.PhysxArticulation, q: Mapping[str, float]) -> None:
    """Teleport: set the named joints (others keep their position). Link poses update at once."""
    names = joint_names(articulation)
    unknown = set(q) - set(names)
    if unknown:
        raise KeyError(f"unknown joints: {sorted(unknown)}")
    qpos = articulation.get_qpos().astype(np.float32)
    for i, n in enumerate(names):
        if n in q:
            qpos[i] = q[n]
    articulation.set_qpos(qpos)


def set_drive_targets(articulation: sapien.physx.PhysxArticulation, targets: Mapping[str, float],
                      velocities: Mapping[str, float] | None = None) -> None:
    """Set position drive targets [rad] (and optionally velocity targets [rad/s]) by joint name."""
    by_name = {j.name: j for j in articulation.get_active_joints()}
    for n, v in targets.items():
        by_name[n].set_drive_target(float(v))
    for n, v in (velocities or {}).items():
        by_name[n].set_drive_velocity_target(float(v))


def motor_joint_targets(motor_targets: Mapping[str, float]) -> dict[str, float]:
    """Joint targets [rad] for motor targets [rad], without contact logic: head/arm motors are their
    joint; a hand motor's value is clamped to :data:`MOTOR_LIMITS`, times each joint's gear ratio, clamped
    to the joint's limits."""
    out: dict[str, float] = {}
    for m, v in motor_targets.items():
        if m not in MOTOR_JOINTS:
            raise KeyError(f"unknown motor {m!r}")
        lo, hi = MOTOR_LIMITS[m]
        v = min(max(float(v), lo), hi)
        for j in MOTOR_JOINTS[m]:
            jl, jh = JOINT_LIMITS[j]
            out[j] = min(max(v * GEAR_RATIOS.get(m, {}).get(j, 1.0), jl), jh)
    return out


def link_pose_matrices(articulation: sapien.physx.PhysxArticulation) -> dict[str, np.ndarray]:
    """World pose (4 x 4) of every link by name (``link.entity_pose``)."""
    return {link.name: link.entity_pose.to_transformation_matrix() for link in articulation.get_links()}


def touch_shapes(articulation: sapien.physx.PhysxArticulation,
                 params: RobotParams = DEFAULT) -> dict[str, list[sapien.physx.PhysxCollisionShape]]:
    """Touch sensor -> its collision shapes (every shape of a finger's distal link, pulp box included; the palm
    pad), matched by position in the link's collision list (SAPIEN keeps the URDF's order)."""
    shapes = link_shapes(params)
    out: dict[str, list] = {}
    for sensor, link_name in TOUCH_SENSORS.items():
        colliders = [p for p in shapes[link_name] if p.collision]
        physx = link_by_name(articulation, link_name).get_collision_shapes()
        if len(physx) != len(colliders):
            raise RuntimeError(f"link {link_name}: {len(physx)} collision shapes, expected {len(colliders)}")
        # a fingertip senses over its whole distal segment (the fingers touch at the segment's base and beyond
        # the pulp's end as often as on it); the palm on its pad
        out[sensor] = [s for s, p in zip(physx, colliders, strict=True)
                       if link_name != "palm" or p.role == "palm_pad"]
    return out


# ------------------------------------------------------------------------------------ ground truth


def robot_geometry(params: RobotParams = DEFAULT) -> list[BodyGeometry]:
    """One :class:`~schemas.truth.BodyGeometry` per link (group "robot", named like the link), its visual
    primitives in the link frame (capsule / cylinder ``size = (radius, half_length)`` along x). Links
    without geometry (``head_base``, camera mounts) have no shapes. Draw each at the link's world pose."""
    out = []
    shapes = link_shapes(params)
    for name in ("torso",) + tuple(j.child for j in kin.robot_chain(params)):
        prims = [p for p in shapes.get(name, []) if p.visual]
        out.append(BodyGeometry(name=name, group="robot", shapes=[
            Shape(kind=p.kind, size=tuple(float(s) for s in p.size),
                  position=tuple(float(v) for v in p.pose[:3, 3]),
                  quaternion=tuple(float(v) for v in kin.quat_wxyz(p.pose)),
                  rgba=tuple(float(v) for v in p.rgba))
            for p in prims
        ]))
    return out
