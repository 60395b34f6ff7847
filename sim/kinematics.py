"""Forward kinematics of the simulated Baltazar in pure numpy, from :mod:`sim.params` (App. A of the thesis).

FOR TESTS AND EVALUATION ONLY. No learning or control actor may import this module: the robot has to
learn its own body (its kinematics is exactly what the developmental stages learn). It imports nothing
but numpy and :mod:`sim.params`.

Conventions:

* Every transform is a 4 x 4 homogeneous matrix (float64) ``T_a_b`` = frame b expressed in frame a
  (``p_a = T_a_b @ p_b``); results are in the WORLD frame (z up, robot facing +x at yaw 0) unless a name
  says otherwise. Lengths in metres, angles in radians.
* MDH (Craig 1989; Tables A.1, A.2): ``T_{i-1}_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)``
  (:func:`mdh`), ``theta_i = q_i + offset``.
* The arm base {0} of Table A.2 sits in the robot base (link ``torso``) at :func:`base_T_arm0`; the head
  base (Table A.1's frame 0) is at ``A_T_1`` (App. A.2) in arm-base coordinates (:func:`arm0_T_head0`).
* Link frames = the URDF's (sim/assets/baltazar.urdf): link ``arm_i`` is MDH frame i of Table A.2
  (``palm`` is frame 6), ``neck`` / ``head`` are Table A.1's frames 1 / 2, ``eye_<e>`` its frame 4 of that
  eye; ``eye_<e>_cam`` is the camera mount in SAPIEN's camera convention (looks along +x, +y left in the
  image, +z up in the image). :func:`robot_chain` lists every joint with its fixed origin;
  :mod:`sim.urdf_gen` writes exactly these origins.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from sim.params import ARM_JOINTS, DEFAULT, HEAD_JOINTS, MDHJoint, RobotParams
from skills import rotations

Mat4 = np.ndarray


# ------------------------------------------------------------------------------------------ basics


def rot_x(angle: float) -> Mat4:
    """Rotation about x by ``angle`` [rad], 4 x 4."""
    return rotations.pose(rotation=rotations.rot_x(angle))


def rot_y(angle: float) -> Mat4:
    """Rotation about y by ``angle`` [rad], 4 x 4."""
    return rotations.pose(rotation=rotations.rot_y(angle))


def rot_z(angle: float) -> Mat4:
    """Rotation about z by ``angle`` [rad], 4 x 4."""
    return rotations.pose(rotation=rotations.rot_z(angle))


def trans(x: float, y: float, z: float) -> Mat4:
    """Translation by (x, y, z) [m], 4 x 4."""
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def from_rotation(columns: Sequence[Sequence[float]], position: Sequence[float] = (0.0, 0.0, 0.0)) -> Mat4:
    """4 x 4 from the three axis vectors (the COLUMNS of the rotation) and a position."""
    t = np.eye(4)
    t[:3, :3] = np.asarray(columns, dtype=np.float64).T
    t[:3, 3] = position
    return t


def mdh(a: float, alpha: float, d: float, theta: float) -> Mat4:
    """Modified Denavit-Hartenberg link transform ``T_{i-1}_i = Rx(alpha) Tx(a) Rz(theta) Tz(d)``.

    ``a`` = a_{i-1} [m], ``alpha`` = alpha_{i-1} [rad], ``d`` = d_i [m], ``theta`` = theta_i [rad]
    (Craig 1989, eq. 3.6; the convention of Tables A.1 and A.2). Returns 4 x 4.
    """
    ca, sa = np.cos(alpha), np.sin(alpha)
    ct, st = np.cos(theta), np.sin(theta)
    return np.array(
        [
            [ct, -st, 0.0, a],
            [st * ca, ct * ca, -sa, -sa * d],
            [st * sa, ct * sa, ca, ca * d],
            [0.0, 0.0, 0.0, 1.0],
        ],
        dtype=np.float64,
    )


def joint_transform(row: MDHJoint, q: float) -> Mat4:
    """``mdh`` of one table row at joint value ``q`` [rad] (``theta = q + row.offset``)."""
    return mdh(row.a, row.alpha, row.d, q + row.offset)


def quat_wxyz(t: Mat4) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of the rotation part of ``t`` (4 x 4 or 3 x 3), w >= 0."""
    return rotations.matrix_to_quat(t)


def quat_to_matrix(q: Sequence[float]) -> Mat4:
    """4 x 4 rotation from a quaternion (w, x, y, z) (normalised here)."""
    return rotations.pose(rotation=rotations.quat_to_matrix(q))


invert = rotations.invert
"""Inverse of a rigid transform (:func:`skills.rotations.invert`)."""


# ------------------------------------------------------------------------------------ fixed frames


def world_T_base(params: RobotParams = DEFAULT) -> Mat4:
    """The robot base (root link ``torso``, on the floor under the pan axis) in the world (Placement)."""
    p = params.placement
    return trans(*p.base_position) @ rot_z(p.base_yaw)


def arm0_T_head0(params: RobotParams = DEFAULT) -> Mat4:
    """``A_T_1`` of App. A.2 in metres: Table A.1's frame 0 (head base) in Table A.2's frame {0}."""
    return np.array(params.head.head_arm, dtype=np.float64)


ARM0_AXES_IN_BASE = ((0.0, 0.0, -1.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
"""x0, y0, z0 of the arm base {0} in the robot base frame: down, backward, left (see sim.params)."""


def base_T_arm0(params: RobotParams = DEFAULT) -> Mat4:
    """The arm base {0} (shoulder centre) in the robot base frame.

    Orientation :data:`ARM0_AXES_IN_BASE`; position: ``shoulder_height`` up, and horizontally such that
    the head base (``A_T_1``) is on the base's z axis (the robot's midline): (0, -0.296, 1.05) m by default.
    """
    rot = from_rotation(ARM0_AXES_IN_BASE)
    head_offset = rot[:3, :3] @ arm0_T_head0(params)[:3, 3]
    pos = np.array([-head_offset[0], -head_offset[1], params.placement.shoulder_height])
    return trans(*pos) @ rot


def world_T_arm0(params: RobotParams = DEFAULT) -> Mat4:
    """The arm base {0} in the world."""
    return world_T_base(params) @ base_T_arm0(params)


def world_T_head0(params: RobotParams = DEFAULT) -> Mat4:
    """The head base (Table A.1 frame 0) in the world: ``W_T_A @ A_T_1``."""
    return world_T_arm0(params) @ arm0_T_head0(params)


def eye_T_cam(eye: str) -> Mat4:
    """The camera mount ``eye_<eye>_cam`` in its eye frame (Table A.1 frame 4 of that eye).

    Both eye frames have x along the optical axis. The left eye's z (its vergence axis, alpha_3 = +90 deg)
    points down at tilt 0, the right eye's (alpha_3 = -90 deg) up; SAPIEN's cameras look along +x with +z
    up in the image, so the left mount is turned by 180 deg about x and the right one is the eye frame.
    """
    if eye == "left":
        return rot_x(np.pi)
    if eye == "right":
        return np.eye(4)
    raise ValueError(f"eye must be 'left' or 'right', not {eye!r}")


def palm_T_marker(params: RobotParams = DEFAULT) -> Mat4:
    """``hand_marker`` (centre of the green sphere) in the palm frame {6}."""
    return trans(*params.hand.marker_position)


# ------------------------------------------------------------------------------------------ arm, head


def arm_fk(q6: Sequence[float], params: RobotParams = DEFAULT) -> list[Mat4]:
    """Forward kinematics of the arm (Table A.2, eq. A.1) in the world frame.

    ``q6``: joint values q1..q6 [rad] of ``arm_1`` .. ``arm_6`` (Table A.2's theta_i without the +90
    offsets). Returns 8 world transforms (4 x 4): ``[T_W_1, ..., T_W_6, T_W_palm, T_W_marker]``, i.e. MDH
    frames 1..6 (= links ``arm_1`` .. ``arm_5``, ``palm``), the palm (= frame 6) and ``hand_marker``.
    The wrist centre is the origin of frame 5 (= of frame 6).
    """
    q = np.asarray(q6, dtype=np.float64).reshape(-1)
    if q.shape != (6,):
        raise ValueError(f"q6 must have 6 values, got shape {q.shape}")
    t = world_T_arm0(params)
    frames = []
    for row, qi in zip(params.arm.joints(), q, strict=True):
        t = t @ joint_transform(row, float(qi))
        frames.append(t)
    palm = frames[-1].copy()
    return frames + [palm, palm @ palm_T_marker(params)]


def arm0_fk(q6: Sequence[float], params: RobotParams = DEFAULT) -> Mat4:
    """``0_T_6``: frame 6 in the arm base {0} (eq. A.1 without the placement)."""
    t = np.eye(4)
    for row, qi in zip(params.arm.joints(), np.asarray(q6, dtype=np.float64), strict=True):
        t = t @ joint_transform(row, float(qi))
    return t


def head_fk(q4: Sequence[float], params: RobotParams = DEFAULT) -> dict[str, Mat4]:
    """Forward kinematics of the head (Table A.1, App. A.2) in the world frame.

    ``q4``: (pan, tilt, left vergence, right vergence) [rad], the order of
    :data:`sim.params.HEAD_JOINTS`. Returns world transforms (4 x 4) keyed by link name: ``head_base``
    (Table A.1 frame 0), ``neck`` (frame 1), ``head`` (frame 2: the cyclopean eye frame of App. A.2,
    gaze along +x), ``eye_left`` / ``eye_right`` (frame 4 of each eye: optical centre, optical axis +x,
    vergence axis z) and ``eye_left_cam`` / ``eye_right_cam`` (camera mounts, SAPIEN convention: +x
    optical axis, +y image left, +z image up).
    """
    q = np.asarray(q4, dtype=np.float64).reshape(-1)
    if q.shape != (4,):
        raise ValueError(f"q4 must have 4 values, got shape {q.shape}")
    pan_row, tilt_row = params.head.joints()
    out = {"head_base": world_T_head0(params)}
    out["neck"] = out["head_base"] @ joint_transform(pan_row, float(q[0]))
    out["head"] = out["neck"] @ joint_transform(tilt_row, float(q[1]))
    for eye, v in (("left", q[2]), ("right", q[3])):
        base_row, verge_row = params.head.eye_rows(eye)
        t = out["head"] @ joint_transform(base_row, 0.0) @ joint_transform(verge_row, float(v))
        out[f"eye_{eye}"] = t
        out[f"eye_{eye}_cam"] = t @ eye_T_cam(eye)
    return out


# -------------------------------------------------------------------------------------- whole robot


@dataclass(frozen=True)
class JointDef:
    """One URDF joint: ``child`` link frame = ``parent`` frame @ ``origin`` @ Rz(q) (axis z) for a revolute
    joint, ``parent @ origin`` for a fixed one. ``lower``/``upper`` [rad]."""

    name: str
    parent: str
    child: str
    origin: np.ndarray
    revolute: bool
    lower: float = 0.0
    upper: float = 0.0


_THUMB_ROT_AXES = ((0.0, 0.0, 1.0), (-1.0, 0.0, 0.0), (0.0, -1.0, 0.0))
"""``thumb_rot``'s joint frame in the palm: x radial (+z palm: the thumb at rest points sideways), y the
palm side (-x palm), z (the rotation axis) towards the wrist (-y palm): positive rotation swings the thumb
from the palm plane to the palm side, opposing the fingers."""


def robot_chain(params: RobotParams = DEFAULT) -> list[JointDef]:
    """Every joint of the robot, parents before children, with its fixed origin (4 x 4).

    Revolute origins are the MDH transforms at q = 0 (``Rx(alpha) Tx(a) Rz(offset) Tz(d)``; Rz and Tz
    commute, so ``origin @ Rz(q)`` is the MDH transform at q). The hand joints follow
    :class:`sim.params.HandParams`.
    """
    chain: list[JointDef] = [
        JointDef("torso_to_arm_base", "torso", "arm_base", base_T_arm0(params), False),
        JointDef("arm_base_to_head_base", "arm_base", "head_base", arm0_T_head0(params), False),
    ]
    pan_row, tilt_row = params.head.joints()
    for row, parent, child in ((pan_row, "head_base", "neck"), (tilt_row, "neck", "head")):
        chain.append(JointDef(row.name, parent, child, joint_transform(row, 0.0), True, row.lower, row.upper))
    for eye in ("left", "right"):
        base_row, verge_row = params.head.eye_rows(eye)
        origin = joint_transform(base_row, 0.0) @ joint_transform(verge_row, 0.0)
        chain.append(JointDef(verge_row.name, "head", f"eye_{eye}", origin, True,
                              verge_row.lower, verge_row.upper))
        chain.append(JointDef(f"eye_{eye}_cam_mount", f"eye_{eye}", f"eye_{eye}_cam", eye_T_cam(eye), False))
    parent = "arm_base"
    for row in params.arm.joints():
        child = "palm" if row.name == "arm_6" else row.name
        chain.append(JointDef(row.name, parent, child, joint_transform(row, 0.0), True, row.lower, row.upper))
        parent = child
    chain.append(JointDef("hand_marker_mount", "palm", "hand_marker", palm_T_marker(params), False))
    hand = params.hand
    lo, hi = hand.finger_limits
    th = hand.thumb
    rot_origin = from_rotation(_THUMB_ROT_AXES, th.base)
    chain.append(JointDef("thumb_rot", "palm", "thumb_rot", rot_origin, True, lo, hi))
    # thumb_1's frame: x along the thumb, z = thumb_rot's y (flexion swings the tip towards the fingers).
    flex_origin = trans(th.metacarpal, 0, 0) @ rot_x(-np.pi / 2)
    chain.append(JointDef("thumb_1", "thumb_rot", "thumb_1", flex_origin, True, lo, hi))
    chain.append(JointDef("thumb_2", "thumb_1", "thumb_2", trans(th.lengths[0], 0, 0), True, lo, hi))
    for finger in hand.fingers:
        parent = "palm"
        for k in range(len(finger.lengths)):
            name = f"{finger.name}_{k + 1}"
            # First joint: x along the palm's +y (the finger), y the palm side (-x palm), z = palm z.
            origin = trans(*finger.base) @ rot_z(np.pi / 2) if k == 0 else trans(finger.lengths[k - 1], 0, 0)
            chain.append(JointDef(name, parent, name, origin, True, lo, hi))
            parent = name
    return chain


def link_poses(q: Mapping[str, float] | None = None, params: RobotParams = DEFAULT) -> dict[str, Mat4]:
    """World pose (4 x 4) of every link, from joint values ``q`` [rad] by joint name (missing: 0).

    Uses :func:`robot_chain`, i.e. exactly the URDF's joint origins (independently of :func:`arm_fk` /
    :func:`head_fk`, which use the MDH tables directly; tests check that all three agree with SAPIEN).
    """
    q = dict(q or {})
    unknown = set(q) - {j.name for j in robot_chain(params) if j.revolute}
    if unknown:
        raise KeyError(f"unknown joints: {sorted(unknown)}")
    poses = {"torso": world_T_base(params)}
    for j in robot_chain(params):
        t = poses[j.parent] @ j.origin
        poses[j.child] = t @ rot_z(float(q.get(j.name, 0.0))) if j.revolute else t
    return poses


def fingertip_positions(q: Mapping[str, float] | None = None,
                        params: RobotParams = DEFAULT) -> dict[str, np.ndarray]:
    """World position (3,) of each digit's tip (end of its last segment's axis): keys thumb, index, ..."""
    poses = link_poses(q, params)
    out = {"thumb": (poses["thumb_2"] @ np.array([params.hand.thumb.lengths[1], 0, 0, 1]))[:3]}
    for f in params.hand.fingers:
        out[f.name] = (poses[f"{f.name}_{len(f.lengths)}"] @ np.array([f.lengths[-1], 0, 0, 1]))[:3]
    return out


def gaze_angles(target_world: Sequence[float], params: RobotParams = DEFAULT) -> tuple[float, float]:
    """Pan and tilt [rad] that point the head's gaze (+x of link ``head``) at a world point (App. A.2:
    ``2P = [ed 0 0 1]``). Closed form: the tilt axis is offset by a_1 from the pan axis along the gaze."""
    p = invert(world_T_head0(params)) @ np.array([*target_world, 1.0])
    x, y, z = p[:3]
    pan = float(np.arctan2(y, x))
    r = float(np.hypot(x, y))
    # After the pan, the tilt axis is at r = a_1 on the gaze line; head z points down, tilt up is positive.
    tilt = float(np.arctan2(-z, r - params.head.tilt_offset))
    return pan, tilt


def vergence_angles(target_world: Sequence[float], q_pan_tilt: Sequence[float],
                    params: RobotParams = DEFAULT) -> tuple[float, float]:
    """Left and right vergence [rad] (positive inward) fixating each eye's optical axis on a world point,
    for given pan and tilt. The point must be in the plane swept by both optical axes (as after
    :func:`gaze_angles`)."""
    out = []
    for eye in ("left", "right"):
        poses = head_fk([q_pan_tilt[0], q_pan_tilt[1], 0.0, 0.0], params)
        p = invert(poses[f"eye_{eye}"]) @ np.array([*target_world, 1.0])
        out.append(float(np.arctan2(p[1], p[0])))
    return out[0], out[1]


__all__ = [
    "ARM_JOINTS",
    "HEAD_JOINTS",
    "JointDef",
    "arm0_T_head0",
    "arm0_fk",
    "arm_fk",
    "base_T_arm0",
    "eye_T_cam",
    "fingertip_positions",
    "from_rotation",
    "gaze_angles",
    "head_fk",
    "invert",
    "joint_transform",
    "link_poses",
    "mdh",
    "palm_T_marker",
    "quat_to_matrix",
    "quat_wxyz",
    "robot_chain",
    "rot_x",
    "rot_y",
    "rot_z",
    "trans",
    "vergence_angles",
    "world_T_arm0",
    "world_T_base",
    "world_T_head0",
]
