"""Every kinematic and physical parameter of the simulated Baltazar, in SI units (metres, radians, kg).

This module is the ONE place where the robot's numbers live. :mod:`sim.urdf_gen` writes the URDF from
them, :mod:`sim.kinematics` computes forward kinematics from them, :mod:`sim.robot` sets drives from them.

Sources (thesis: Lopes 2006, "A developmental roadmap for learning by imitation in robots", App. A):

* Head: Table A.1 (modified Denavit-Hartenberg, MDH, of the Medusa head) and the head-arm transform
  ``A_T_1`` of App. A.2 (given in cm, converted to m here).
* Arm: Table A.2 (MDH of the arm, joint limits in degrees, converted to radians here).
* Not in the thesis, chosen here (see :class:`ArmParams` and sim/README.md): the arm lengths ``l1``,
  ``a1``, ``a2``, ``l2``, the eye baseline ``b``, the hand dimensions, masses, drive gains, the robot's
  placement in the world and the head/finger joint limits.

Frames (see sim/README.md for a drawing in words):

* World ``W``: z up, the robot faces +x, +y is the robot's left. The floor is z = 0.
* Robot base (root link ``torso``): on the floor under the head's pan axis, axes parallel to the world's
  when ``base_yaw`` is 0 (:class:`Placement`).
* Arm base ``{0}`` of Table A.2 (the shoulder, a right arm): x0 down, y0 backward, z0 to the robot's
  left (towards the head). This is the only orientation in which ``A_T_1`` puts the head above the
  shoulder, looking forward with its pan axis vertical (App. A.2; argument in sim/README.md).
* Head base ``{0_h}`` of Table A.1 = ``A_T_1`` in arm coordinates: x forward (gaze at pan = tilt = 0),
  y to the robot's right, z down (the pan axis).

MDH convention (Craig 1989, the thesis' "modified Denavit-Hartenberg"): frame i is reached from frame
i-1 by ``Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)``; the joint variable ``q_i`` is the table's
``theta_i`` and the table's "+90" is a constant :attr:`MDHJoint.offset` (``theta_i = q_i + offset``).
Joint limits apply to ``q_i``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

DEG = math.pi / 180.0
"""One degree in radians."""

Vec3 = tuple[float, float, float]
RGBA = tuple[float, float, float, float]


@dataclass(frozen=True)
class MDHJoint:
    """One row of an MDH table: frame i from frame i-1 is ``Rx(alpha) Tx(a) Rz(q + offset) Tz(d)``.

    ``a`` = a_{i-1} [m], ``alpha`` = alpha_{i-1} [rad], ``d`` = d_i [m], ``offset`` [rad] is the constant
    added to the joint variable (Table A.2's "theta_i + 90"), ``lower``/``upper`` [rad] limit ``q``.
    """

    name: str
    a: float
    alpha: float
    d: float
    offset: float
    lower: float
    upper: float


# ----------------------------------------------------------------------------------------------- head


@dataclass(frozen=True)
class HeadParams:
    """The Medusa head (App. A.2, Table A.1): pan, tilt and an independent vergence per eye.

    Table A.1 (left eye), lengths in cm in the thesis::

        i  a_{i-1}  alpha_{i-1}  d_i    theta_i
        1  0        0            0      pan
        2  15       -90          0      tilt
        3  0        90           b/2    0          (right eye: d_3 = -b/2)
        4  0        90           0      v

    Rows 1 and 2 are used as printed (``tilt_offset`` = a_1 = 15 cm). Rows 3 and 4 as printed would put
    the baseline along the (vertical) pan direction and the vergence axis horizontal, which contradicts
    the text ("independent eye vergence", a horizontal inter-ocular distance). We therefore use
    row 3: ``alpha_2 = 0, d_3 = -b/2`` (left eye; +b/2 right eye, since z_2 points to the robot's right),
    row 4: ``alpha_3 = +90 deg`` (left) / ``-90 deg`` (right), so that each eye's vergence axis is parallel
    to the pan axis at tilt 0 and positive vergence turns that eye INWARD (towards the nose) for both
    eyes. The thesis' symmetric-vergence note (``v_r = v_l = -|v|``) is the same statement with the
    opposite sign convention. Optical centres are on the vergence and tilt axes (the thesis says the head
    is adjusted so), i.e. at the origins of the eye frames.
    """

    tilt_offset: float = 0.15
    """a_1 of Table A.1: the tilt axis is 15 cm from the pan axis along the head's x (forward) [m]."""

    baseline: float = 0.07
    """b of Table A.1, the inter-ocular distance [m]. The Medusa head's is adjustable by hand (App. A.2)
    and the thesis gives no value; 7 cm is slightly more than a human's (~6.3 cm). Configurable:
    ``python -m sim.urdf_gen --baseline B``."""

    pan_limits: tuple[float, float] = (-60 * DEG, 60 * DEG)
    """Pan (neck rotation) limits [rad]; not in the thesis. Positive pan turns the gaze to the robot's
    right (the pan axis z of the head base points down)."""

    tilt_limits: tuple[float, float] = (-75 * DEG, 45 * DEG)
    """Tilt (head elevation) limits [rad]; not in the thesis. Positive tilt looks UP. Down to -75 deg:
    the eyes are 0.57 m above the table top and the reachable part of the table is 0.2 to 0.35 m in
    front of them, so fixating objects on it takes 47 to 70 deg of tilt down (:class:`Workspace`)."""

    vergence_limits: tuple[float, float] = (0.0, 40 * DEG)
    """Per-eye vergence limits [rad]: 0 = parallel to the head's gaze, positive = inward."""

    head_arm_cm: tuple[tuple[float, float, float, float], ...] = (
        (0.0, 0.0, 1.0, -27.0),
        (-1.0, 0.0, 0.0, 0.0),
        (0.0, -1.0, 0.0, 29.6),
        (0.0, 0.0, 0.0, 1.0),
    )
    """``A_T_1`` of App. A.2 exactly as printed (translation in cm): the head base frame {0_h} in the arm
    base frame {0}: ``A_P = A_T_1 0T1 1T2 2P``. :attr:`head_arm` is the same in metres."""

    @property
    def head_arm(self) -> tuple[tuple[float, float, float, float], ...]:
        """``A_T_1`` with its translation in metres (4 x 4, row major)."""
        return tuple(tuple(v / 100.0 if j == 3 and i < 3 else v for j, v in enumerate(row))
                     for i, row in enumerate(self.head_arm_cm))

    def joints(self) -> tuple[MDHJoint, MDHJoint]:
        """Rows 1 (``head_pan``) and 2 (``head_tilt``) of Table A.1, in SI units."""
        return (
            MDHJoint("head_pan", 0.0, 0.0, 0.0, 0.0, *self.pan_limits),
            MDHJoint("head_tilt", self.tilt_offset, -90 * DEG, 0.0, 0.0, *self.tilt_limits),
        )

    def eye_rows(self, eye: str) -> tuple[MDHJoint, MDHJoint]:
        """Rows 3 (fixed: baseline offset) and 4 (vergence joint ``eye_<eye>_verge``) for ``eye`` in
        ``("left", "right")``, as corrected in the class docstring."""
        if eye not in ("left", "right"):
            raise ValueError(f"eye must be 'left' or 'right', not {eye!r}")
        sign = -1.0 if eye == "left" else 1.0
        lo, hi = self.vergence_limits
        return (
            MDHJoint(f"eye_{eye}_base", 0.0, 0.0, sign * self.baseline / 2.0, 0.0, 0.0, 0.0),
            MDHJoint(f"eye_{eye}_verge", 0.0, -sign * 90 * DEG, 0.0, 0.0, lo, hi),
        )


# ------------------------------------------------------------------------------------------------ arm


ARM_LIMITS_DEG: tuple[tuple[float, float], ...] = (
    (-45, 135), (-110, 10), (-90, 0), (-90, 0), (-90, 90), (-45, 45),
)
"""Table A.2, column "limits (deg)", joints 1..6, exactly as printed."""


@dataclass(frozen=True)
class ArmParams:
    """The arm of Table A.2 (MDH, a right arm; lengths in the table are symbols)::

        joint  a_{i-1}  alpha_{i-1}  d_i  theta_i      limits (deg)
        1      0        0            0    q1           [-45 135]
        2      0        90           0    q2 + 90      [-110 10]
        3      0        90           l1   q3 + 90      [-90 0]
        4      a1       90           0    q4           [-90 0]
        5      -a2      -90          l2   q5 + 90      [-90 90]
        6      0        90           0    q6           [-45 45]

    ``l1``, ``a1``, ``a2``, ``l2`` are not given in the thesis. Chosen human-like (THE place they are
    chosen; sim/README.md repeats the reasoning): ``l1`` (shoulder to elbow along the upper arm, d_3) =
    0.28 m, about an adult's upper arm (acromion to elbow ~0.30 m, centre of the shoulder joint to the
    elbow axis ~0.28 m); ``l2`` (elbow to wrist along the forearm, d_5) = 0.26 m, an adult's forearm; ``a1``
    and ``a2`` = 0.025 m, small offsets of the elbow axis from the upper-arm and forearm axes, as an
    elbow motor housing beside the bone would impose. With ``a1 = a2`` the stretched arm (q4 = 0) is
    straight. The thesis' IK constraint ``rho^2 = a2^2 + l2^2 + l1^2 + a1^2 + a cos(q4) + b sin(q4)`` (App.
    A.3, B.2) holds for these frames (tested).

    What the joints do with our frames (arm hanging, q = 0): q1 swings the arm forward (negative) or
    backward (positive) about the shoulder's lateral axis; q2 abducts (negative lifts the arm sideways,
    to the right); q3 rotates about the upper arm; q4 flexes the elbow (negative); q5 pronates/supinates
    about the forearm; q6 flexes the wrist. (The thesis names joint 1 "abduction" and joint 2 "flexion";
    with the frames forced by ``A_T_1`` it is the other way round; the limits are used as printed.)
    """

    l1: float = 0.28
    """Upper arm: shoulder centre to the elbow, d_3 of Table A.2 [m]. Chosen (human-like)."""
    a1: float = 0.025
    """Elbow offset from the upper-arm axis, a_3 of Table A.2 [m]. Chosen (small)."""
    a2: float = 0.025
    """Elbow offset from the forearm axis, -a_4 of Table A.2 [m]. Chosen (small)."""
    l2: float = 0.26
    """Forearm: elbow to the wrist centre, d_5 of Table A.2 [m]. Chosen (human-like)."""
    limits_deg: tuple[tuple[float, float], ...] = ARM_LIMITS_DEG
    """Joint limits of Table A.2 [deg]; :meth:`joints` converts them to radians."""
    elbow_marker_position: Vec3 = (0.0, 0.0, -0.044)
    """Centre of the cyan elbow marker sphere in the ``arm_4`` frame (MDH frame 4: origin on the elbow
    axis, z4 = the elbow axis = -y3) [m]. Not in the thesis (it needs the elbow's image position, section
    2.1.1; chosen here). On the elbow axis, so it does not move with q4 and stays at a fixed distance
    (about l1) from the shoulder; standing out of the elbow housing's outer (lateral) end cap (the housing
    is a cylinder of half length 0.036 m along the axis), where the eyes see it when the arm is in front of
    the body. Off the upper-arm axis, so q3 moves it."""
    elbow_marker_radius: float = 0.014
    """Radius of the elbow marker sphere [m] (visual only: no collision, no mass)."""

    def joints(self) -> tuple[MDHJoint, ...]:
        """Table A.2 in SI units, joints ``arm_1`` .. ``arm_6``."""
        rows = (
            (0.0, 0.0, 0.0, 0.0),
            (0.0, 90.0, 0.0, 90.0),
            (0.0, 90.0, self.l1, 90.0),
            (self.a1, 90.0, 0.0, 0.0),
            (-self.a2, -90.0, self.l2, 90.0),
            (0.0, 90.0, 0.0, 0.0),
        )
        return tuple(
            MDHJoint(f"arm_{i + 1}", a, alpha * DEG, d, off * DEG, lo * DEG, hi * DEG)
            for i, ((a, alpha, d, off), (lo, hi)) in enumerate(zip(rows, self.limits_deg, strict=True))
        )


# ----------------------------------------------------------------------------------------------- hand


@dataclass(frozen=True)
class FingerParams:
    """One finger (not the thumb) in the palm frame: joints ``<name>_1`` .. ``<name>_n`` flex it.

    ``base`` is the first (MCP) joint's position in the palm frame [m]; ``lengths`` [m] are the segments
    from each joint to the next (the last to the fingertip's centre); ``radius`` [m] of the segments.
    """

    name: str
    base: Vec3
    lengths: tuple[float, ...]
    radius: float


@dataclass(frozen=True)
class ThumbParams:
    """The thumb: ``thumb_rot`` (rotation about an axis along the palm, App. A.4 "plus one rotation")
    then two flexion joints ``thumb_1``, ``thumb_2``.

    ``base`` is the rotation joint's position in the palm frame [m]; ``metacarpal`` [m] the distance from
    the rotation axis to ``thumb_1``; ``lengths`` [m] the two phalanges; ``radius`` [m].
    """

    base: Vec3 = (-0.005, 0.02, 0.032)
    metacarpal: float = 0.02
    lengths: tuple[float, float] = (0.038, 0.032)
    radius: float = 0.0095


@dataclass(frozen=True)
class HandParams:
    """A right hand, human-sized (the thesis gives no dimensions; App. A.4 gives the joints).

    Palm frame = frame {6} of Table A.2 (link ``palm``): origin at the wrist axis; +y along the hand
    (towards the fingers), -x the palm side (App. A.3: "the x-axis of frame {6} is perpendicular to the
    hand palm"; we put the palm on -x so that positive q6 flexes the wrist towards the palm), +z the
    thumb (radial) side. Every finger link's frame: x along the segment towards the tip, y towards the
    pulp (the flexion direction), z the flexion axis; positive flexion closes. Joints: index 3, thumb
    rotation + 2, middle / ring / little 2 each: 12 joints on 4 motors (sim/README.md: vs the thesis'
    "eleven").
    """

    palm_length: float = 0.09
    """Wrist axis to the finger (MCP) joints along +y [m]."""
    palm_start: float = 0.012
    """Wrist axis to the palm box's proximal face [m] (the wrist housing fills the gap)."""
    palm_width: float = 0.078
    """Along z [m]."""
    palm_thickness: float = 0.026
    """Along x [m]."""
    fingers: tuple[FingerParams, ...] = (
        FingerParams("index", (0.0, 0.09, 0.0285), (0.042, 0.025, 0.021), 0.0085),
        FingerParams("middle", (0.0, 0.092, 0.0095), (0.046, 0.044), 0.0085),
        FingerParams("ring", (0.0, 0.09, -0.0095), (0.043, 0.040), 0.0082),
        FingerParams("little", (0.0, 0.085, -0.0285), (0.035, 0.032), 0.0075),
    )
    thumb: ThumbParams = field(default_factory=ThumbParams)
    finger_limits: tuple[float, float] = (0.0, 90 * DEG)
    """Every flexion joint and ``thumb_rot`` [rad]: 0 = straight (thumb: in the palm plane, pointing
    sideways), 90 deg = fully flexed (thumb: rotated to the palm side, opposing the fingers)."""
    marker_position: Vec3 = (0.0185, 0.05, 0.0)
    """Centre of ``hand_marker`` in the palm frame [m]: on the back of the hand (+x), mid-palm, standing
    out of the back so that it is seen whenever the back of the hand faces the eyes (palm down over the
    table, or palm turned away from the head)."""
    marker_radius: float = 0.012
    """Radius of the green marker sphere [m]."""
    pulp_depth: float = 0.003
    """Thickness of the pulp pads (finger distal links' palm side, palm's palm side) [m]."""

    def finger(self, name: str) -> FingerParams:
        for f in self.fingers:
            if f.name == name:
                return f
        raise KeyError(name)


# -------------------------------------------------------------------------------------- placement


@dataclass(frozen=True)
class Placement:
    """Where the robot stands in the world.

    The root link ``torso`` has its frame on the floor under the head's pan axis, rotated by
    ``base_yaw`` about z from the world's axes (0: facing +x). The arm base {0} is at height
    ``shoulder_height`` above it; the head base follows from ``A_T_1`` (27 cm higher, 29.6 cm to the
    shoulder's left, i.e. on the robot's midline). The numbers put the shoulder 0.30 m above a table top
    at 0.75 m (a seated adult's), so the hand reaches the table top at x = 0.30 .. 0.50 m, y = -0.55 ..
    0.0 m, and the eyes (0.27 m above the shoulder) look down on it (:class:`Workspace`).
    """

    base_position: Vec3 = (0.0, 0.0, 0.0)
    """World position of the ``torso`` frame [m]."""
    base_yaw: float = 0.0
    """Rotation of the robot about the world z axis [rad]."""
    shoulder_height: float = 1.05
    """Height of the arm base {0} (centre of the shoulder) above the ``torso`` frame [m]."""


@dataclass(frozen=True)
class Workspace:
    """Suggested table for the world helper (not used by the robot model itself), world frame [m].

    Chosen with :mod:`sim.kinematics` so that the palm reaches the whole table top area in front of the
    right shoulder with palm down, and the eyes see it with tilt within limits.
    """

    table_height: float = 0.75
    """Height of the table top [m]."""
    table_near_edge_x: float = 0.20
    """x of the table's edge nearest the robot [m] (the torso's front is at x = 0.05, the pedestal's at
    x = 0.07)."""
    objects_x: tuple[float, float] = (0.33, 0.50)
    """x range [m] where objects on the table can be grasped with palm down (or from the side). The arm
    flexes forward at most 45 deg (q1 >= -45 deg) and the elbow 90 deg, so the hand does not reach much
    beyond x = 0.5 at table height."""
    objects_y: tuple[float, float] = (-0.45, 0.0)
    """y range [m] of that region: the right shoulder is at y = -0.296 and adducts at most 10 deg
    (q2 <= 10 deg), so the hand hardly crosses the midline (y > 0.05 is out of reach at table height)."""
    reach_center: Vec3 = (0.42, -0.22, 0.80)
    """A point above the table that the palm centre reaches comfortably with palm down [m]."""


# ------------------------------------------------------------------------------------------- physics


@dataclass(frozen=True)
class DriveGains:
    """PD joint drive (PhysX implicit, force mode): torque = stiffness (q* - q) + damping (dq* - dq),
    clipped to ``force_limit`` [N m]; ``armature`` [kg m^2] is added rotor inertia (stabilises the light
    finger links); ``friction`` [N m] joint friction."""

    stiffness: float
    damping: float
    force_limit: float
    armature: float = 0.0
    friction: float = 0.0


@dataclass(frozen=True)
class Physics:
    """Masses [kg] and drive gains. Masses are plausible for an aluminium arm of this size (the thesis
    asks for a payload of 500 g); inertias are computed from the link's primitives by
    :mod:`sim.urdf_gen`. Gains were tuned at 240 Hz with gravity on: the robot holds ``HOME`` within
    0.4 deg without drift, and a 0.5 rad step reaches 90 % in about 0.17 s (shoulder, elbow), 0.11 s
    (wrist), 0.15 s (pan, tilt), 0.07 s (eyes, fingers) with under 1.5 % overshoot."""

    masses: tuple[tuple[str, float], ...] = (
        ("torso", 20.0),
        ("neck", 0.4),
        ("head", 1.2),
        ("eye_left", 0.08),
        ("eye_right", 0.08),
        ("arm_1", 0.6),
        ("arm_2", 0.5),
        ("arm_3", 1.4),
        ("arm_4", 0.3),
        ("arm_5", 0.9),
        ("palm", 0.35),
        ("thumb_rot", 0.02),
    )
    """Per link [kg]; finger segments not listed get ``finger_density`` times their volume."""
    finger_density: float = 1200.0
    """[kg/m^3] for finger segments (plastic and tendons)."""
    small_mass: float = 0.005
    """Mass of the fixed helper links (``arm_base``, ``head_base``, cameras, marker) [kg]."""
    arm: DriveGains = DriveGains(stiffness=2000.0, damping=150.0, force_limit=60.0, armature=0.02)
    wrist: DriveGains = DriveGains(stiffness=300.0, damping=15.0, force_limit=10.0, armature=0.005)
    head: DriveGains = DriveGains(stiffness=300.0, damping=20.0, force_limit=20.0, armature=0.01)
    eye: DriveGains = DriveGains(stiffness=20.0, damping=0.6, force_limit=2.0, armature=0.001)
    finger: DriveGains = DriveGains(stiffness=3.0, damping=0.1, force_limit=0.6, armature=0.0005)
    max_velocity: float = 3.0
    """Joint velocity limit written in the URDF [rad/s] (informative)."""
    hand_friction: float = 1.5
    """Static and dynamic friction coefficient of the palm and finger shapes (rubber-skinned pads; PhysX
    averages it with the other body's). With SAPIEN's default 0.3 the 11 cm sphere slides out of a power
    grasp as the hand lifts; with 1.5 it is held (the grasp experiments of thesis section 3.1.3)."""

    def mass(self, link: str) -> float | None:
        for name, m in self.masses:
            if name == link:
                return m
        return None


# ------------------------------------------------------------------------------------------- colours


@dataclass(frozen=True)
class Colours:
    """RGBA in 0..1; the arm and the hand differ so vision can segment them, the hand marker is pure green,
    the elbow marker pure cyan."""

    arm: RGBA = (0.35, 0.45, 0.60, 1.0)
    """Blue-grey: every arm link."""
    hand: RGBA = (0.90, 0.90, 0.86, 1.0)
    """Light grey-white: palm and fingers."""
    marker: RGBA = (0.0, 1.0, 0.0, 1.0)
    """Pure green: ``hand_marker``."""
    elbow_marker: RGBA = (0.0, 1.0, 1.0, 1.0)
    """Pure cyan: the elbow marker on ``arm_4`` (a hue no scene object uses: red, yellow, blue and magenta
    are scene colours; segmented with :data:`skills.arm_features.CYAN`)."""
    head: RGBA = (0.12, 0.12, 0.14, 1.0)
    """Dark: neck, head, eyes."""
    torso: RGBA = (0.25, 0.25, 0.27, 1.0)
    """Dark grey: torso and pedestal."""
    lens: RGBA = (0.02, 0.02, 0.02, 1.0)


# -------------------------------------------------------------------------------------------- robot


@dataclass(frozen=True)
class RobotParams:
    """Everything :mod:`sim.urdf_gen`, :mod:`sim.kinematics` and :mod:`sim.robot` need."""

    head: HeadParams = field(default_factory=HeadParams)
    arm: ArmParams = field(default_factory=ArmParams)
    hand: HandParams = field(default_factory=HandParams)
    placement: Placement = field(default_factory=Placement)
    workspace: Workspace = field(default_factory=Workspace)
    physics: Physics = field(default_factory=Physics)
    colours: Colours = field(default_factory=Colours)

    def drive_gains(self, joint: str) -> DriveGains:
        """The PD gains of a joint: shoulder and elbow (``arm_1`` .. ``arm_4``) :attr:`Physics.arm`,
        ``arm_5`` / ``arm_6`` :attr:`Physics.wrist`, pan / tilt :attr:`Physics.head`, vergence
        :attr:`Physics.eye`, every hand joint :attr:`Physics.finger`."""
        ph = self.physics
        if joint in ("arm_1", "arm_2", "arm_3", "arm_4"):
            return ph.arm
        if joint in ("arm_5", "arm_6"):
            return ph.wrist
        if joint in ("head_pan", "head_tilt"):
            return ph.head
        if joint in ("eye_left_verge", "eye_right_verge"):
            return ph.eye
        if joint in HAND_JOINTS:
            return ph.finger
        raise KeyError(f"no joint {joint!r}")


DEFAULT = RobotParams()
"""The parameters of the committed sim/assets/baltazar.urdf."""


def with_baseline(baseline: float, params: RobotParams = DEFAULT) -> RobotParams:
    """``params`` with another eye baseline b [m] (0 < b < 0.3)."""
    from dataclasses import replace

    if not 0.0 < baseline < 0.3:
        raise ValueError(f"baseline must be in (0, 0.3) m, not {baseline}")
    return replace(params, head=replace(params.head, baseline=baseline))


HEAD_JOINTS: tuple[str, ...] = ("head_pan", "head_tilt", "eye_left_verge", "eye_right_verge")
"""The head's joints (and motors), the order of ``q4`` in :func:`sim.kinematics.head_fk`."""
ARM_JOINTS: tuple[str, ...] = tuple(f"arm_{i}" for i in range(1, 7))
"""The arm's joints (and motors), Table A.2 order, the order of ``q6`` in :func:`sim.kinematics.arm_fk`."""
HAND_JOINTS: tuple[str, ...] = (
    "thumb_rot", "thumb_1", "thumb_2", "index_1", "index_2", "index_3",
    "middle_1", "middle_2", "ring_1", "ring_2", "little_1", "little_2",
)
"""The hand's 12 joints (driven by 4 motors through tendons, see :data:`sim.robot.TENDONS`)."""
ALL_JOINTS: tuple[str, ...] = HEAD_JOINTS + ARM_JOINTS + HAND_JOINTS
