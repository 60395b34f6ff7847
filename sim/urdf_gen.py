"""Write Baltazar's URDF from :mod:`sim.params`: ``python -m sim.urdf_gen [--out PATH] [--baseline B]``.

The committed sim/assets/baltazar.urdf is this script's output with the defaults; a test regenerates it
and compares byte for byte, so edit the parameters, never the URDF.

Joints: every revolute joint has axis z and origin = the MDH transform at q = 0,
``Rx(alpha_{i-1}) Tx(a_{i-1}) Tz(d_i) Rz(offset)`` (:func:`sim.kinematics.robot_chain`), so the child link
frame IS the MDH frame of Tables A.1 / A.2. Geometry: primitives only (box, sphere, capsule, cylinder),
coloured per :class:`sim.params.Colours`; inertials from the primitives and the masses of
:class:`sim.params.Physics`. SAPIEN reads ``<capsule radius length>`` (a SAPIEN extension of URDF);
``length`` is the cylindrical part, the caps add ``radius`` at each end.

The geometry (:func:`link_shapes`) is also what :func:`sim.robot.robot_geometry` publishes as ground
truth, so the recorder draws what SAPIEN simulates.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from sim import kinematics as kin
from sim.params import DEFAULT, HAND_JOINTS, RobotParams, with_baseline

DEFAULT_URDF = Path(__file__).resolve().parent / "assets" / "baltazar.urdf"

ShapeKind = Literal["box", "sphere", "capsule", "cylinder"]


@dataclass(frozen=True)
class Prim:
    """One primitive of a link, in the link frame.

    ``size``: box half-sizes (3), sphere (radius,), capsule / cylinder (radius, half_length) along the
    primitive's x axis (SAPIEN's and :class:`schemas.truth.Shape`'s convention). ``pose``: 4 x 4 in the
    link frame. ``role``: "" or a tag other modules look for ("pulp", "palm_pad", "marker").
    """

    kind: ShapeKind
    size: tuple[float, ...]
    pose: np.ndarray
    rgba: tuple[float, float, float, float]
    visual: bool = True
    collision: bool = True
    role: str = ""

    def volume(self) -> float:
        if self.kind == "box":
            return 8.0 * float(np.prod(self.size))
        if self.kind == "sphere":
            return 4.0 / 3.0 * math.pi * self.size[0] ** 3
        r, h = self.size
        cyl = math.pi * r * r * 2.0 * h
        return cyl + (4.0 / 3.0 * math.pi * r**3 if self.kind == "capsule" else 0.0)

    def inertia_unit_mass(self) -> np.ndarray:
        """3 x 3 inertia about its own centre, in its own axes, for a mass of 1 kg."""
        if self.kind == "box":
            a, b, c = (2.0 * s for s in self.size)
            return np.diag([b * b + c * c, a * a + c * c, a * a + b * b]) / 12.0
        if self.kind == "sphere":
            return np.eye(3) * 0.4 * self.size[0] ** 2
        r, h = self.size
        length = 2.0 * h + (4.0 / 3.0 * r if self.kind == "capsule" else 0.0)  # caps: ~2/3 r each
        side = (3 * r * r + length * length) / 12.0
        return np.diag([0.5 * r * r, side, side])


def _along_x(axis: str) -> np.ndarray:
    """Rotation taking a primitive's x axis onto the link's ``axis`` ('x', 'y' or 'z')."""
    return {"x": np.eye(4), "y": kin.rot_z(math.pi / 2), "z": kin.rot_y(-math.pi / 2)}[axis]


def _capsule_between(p0, p1, radius, rgba, **kw) -> Prim:
    """A capsule whose axis runs from point p0 to p1 (link frame), along a coordinate axis."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    axis = "xyz"[int(np.argmax(np.abs(d)))]
    half = float(np.linalg.norm(d)) / 2.0
    pose = kin.trans(*((p0 + p1) / 2.0)) @ _along_x(axis)
    return Prim("capsule", (radius, half), pose, rgba, **kw)


def link_shapes(params: RobotParams = DEFAULT) -> dict[str, list[Prim]]:
    """Every link's primitives, in link frames (see :mod:`sim.kinematics` for the frames)."""
    c = params.colours
    arm, hand = params.arm, params.hand
    sh = params.placement.shoulder_height
    t = kin.trans
    shapes: dict[str, list[Prim]] = {}

    # torso (frame on the floor under the pan axis, x forward, z up); the shoulder is at y = -0.296.
    torso_bottom = sh - 0.40
    shoulder_y = float(kin.base_T_arm0(params)[1, 3])
    shapes["torso"] = [
        Prim("cylinder", (0.12, torso_bottom / 2.0), t(-0.05, 0, torso_bottom / 2.0) @ _along_x("z"),
             c.torso),
        Prim("box", (0.10, 0.20, 0.23), t(-0.05, -0.02, sh - 0.17), c.torso),
        Prim("box", (0.06, 0.05, 0.05), t(-0.04, shoulder_y + 0.08, sh + 0.01), c.torso),
    ]
    # arm base {0} (x down, y back, z left): the shoulder motor housing on the torso side.
    shapes["arm_base"] = [Prim("cylinder", (0.05, 0.025), t(0, 0, 0.055) @ _along_x("z"), c.torso)]
    # head base / neck (z down = pan axis, x forward): a column down to the torso and a bracket forward.
    neck_len = 0.27 - 0.05
    shapes["head_base"] = []
    shapes["neck"] = [
        Prim("cylinder", (0.035, neck_len / 2.0), t(0, 0, 0.05 + neck_len / 2.0) @ _along_x("z"), c.head,
             collision=False),
        Prim("box", (0.075, 0.03, 0.012), t(0.065, 0, 0.045), c.head, collision=False),
    ]
    # head (frame 2: x gaze, y up at tilt 0, z right): a platform under and behind the eyes.
    b = params.head.baseline
    shapes["head"] = [
        Prim("box", (0.055, 0.012, b / 2.0 + 0.035), t(-0.065, -0.035, 0), c.head, collision=False),
        Prim("box", (0.012, 0.03, b / 2.0 + 0.035), t(-0.11, -0.01, 0), c.head, collision=False),
    ]
    for eye in ("left", "right"):  # eye frame: x optical axis; nothing in front of the optical centre
        shapes[f"eye_{eye}"] = [
            Prim("cylinder", (0.016, 0.022), t(-0.032, 0, 0), c.head, collision=False),
            Prim("cylinder", (0.012, 0.003), t(-0.006, 0, 0), c.lens, collision=False),
        ]
        shapes[f"eye_{eye}_cam"] = []

    # arm links (MDH frames of Table A.2)
    shapes["arm_1"] = [Prim("sphere", (0.052,), np.eye(4), c.arm)]
    shapes["arm_2"] = [Prim("cylinder", (0.042, 0.04), _along_x("z"), c.arm)]
    shapes["arm_3"] = [  # frame 3 at the elbow end of the upper arm, z3 along it (shoulder -> elbow)
        _capsule_between((0, 0, -arm.l1 + 0.06), (0, 0, -0.03), 0.036, c.arm),
        Prim("cylinder", (0.034, 0.036), t(arm.a1, 0, 0) @ _along_x("y"), c.arm),
    ]
    shapes["arm_4"] = [  # frame 4 on the elbow axis; the forearm axis is y4 at x4 = -a2
        _capsule_between((-arm.a2, 0.0, 0), (-arm.a2, 0.05, 0), 0.032, c.arm),
        Prim("sphere", (arm.elbow_marker_radius,), t(*arm.elbow_marker_position), c.elbow_marker,
             collision=False, role="marker"),
    ]
    shapes["arm_5"] = [  # frame 5 at the wrist, z5 along the forearm (elbow -> wrist)
        _capsule_between((0, 0, -arm.l2 + 0.07), (0, 0, -0.035), 0.03, c.arm),
    ]
    # palm (frame 6 at the wrist: y along the hand, -x palm side, +z thumb side)
    th = hand.palm_thickness / 2.0
    y0, y1 = hand.palm_start, hand.palm_length
    hw = hand.palm_width / 2.0
    pd = hand.pulp_depth
    shapes["palm"] = [
        Prim("cylinder", (0.02, 0.028), _along_x("z"), c.arm),
        Prim("box", (th, (y1 - y0) / 2.0, hw), t(0, (y0 + y1) / 2.0, 0), c.hand),
        Prim("box", (pd / 2.0, (y1 - y0) / 2.0 - 0.006, hw - 0.006),
             t(-th - pd / 2.0 + 0.001, (y0 + y1) / 2.0, 0), c.hand, role="palm_pad"),
    ]
    shapes["hand_marker"] = [Prim("sphere", (hand.marker_radius,), np.eye(4), c.marker, collision=False,
                                  role="marker")]
    # digits: link frame x along the segment, y towards the pulp, z the flexion axis
    tb = hand.thumb
    shapes["thumb_rot"] = [_capsule_between((0, 0, 0), (tb.metacarpal, 0, 0), tb.radius + 0.001, c.hand)]
    digits = [("thumb", tb.lengths, tb.radius)] + [(f.name, f.lengths, f.radius) for f in hand.fingers]
    for name, lengths, radius in digits:
        for k, length in enumerate(lengths):
            prims = [_capsule_between((0, 0, 0), (length, 0, 0), radius, c.hand)]
            if k == len(lengths) - 1:  # pulp pad on the flexion side near the tip
                prims.append(Prim("box", (0.35 * length, pd / 2.0, 0.7 * radius),
                                  t(0.55 * length, radius - pd / 2.0 + 0.0008, 0), c.hand, role="pulp"))
            shapes[f"{name}_{k + 1}"] = prims
    return shapes


def link_inertial(name: str, prims: list[Prim],
                  params: RobotParams = DEFAULT) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass [kg], centre of mass (3,) [m], inertia 3 x 3 about it [kg m^2]) of a link, in its frame.

    Mass: :class:`sim.params.Physics` (per link, or finger density x volume, or ``small_mass`` for the
    helper links without geometry); the distribution follows the primitives' volumes (collision ones if
    any, else visual).
    """
    phys = params.physics
    solid = [p for p in prims if p.collision] or [p for p in prims if p.visual]
    mass = phys.mass(name)
    if mass is None:
        mass = phys.small_mass
        if name in HAND_JOINTS:
            mass = phys.finger_density * sum(p.volume() for p in solid)
    if not solid:
        r = 0.01
        return mass, np.zeros(3), np.eye(3) * 0.4 * mass * r * r
    vols = np.array([p.volume() for p in solid])
    ms = mass * vols / vols.sum()
    centres = np.array([p.pose[:3, 3] for p in solid])
    com = (ms[:, None] * centres).sum(axis=0) / mass
    inertia = np.zeros((3, 3))
    for p, m, cen in zip(solid, ms, centres, strict=True):
        rot = p.pose[:3, :3]
        d = cen - com
        inertia += m * (rot @ p.inertia_unit_mass() @ rot.T) + m * (d @ d * np.eye(3) - np.outer(d, d))
    floor = 1e-7  # PhysX dislikes vanishing principal moments
    inertia = (inertia + inertia.T) / 2.0 + np.eye(3) * floor
    return mass, com, inertia


# ------------------------------------------------------------------------------------------ writing


def _num(v: float) -> str:
    v = round(float(v), 10)
    if v == 0.0:
        return "0"
    return format(v, ".10g")


def _sig(v: float) -> str:
    """8 significant digits (inertia: tiny values, relative precision matters)."""
    v = float(v)
    return "0" if abs(v) < 1e-14 else format(v, ".8g")


def _vec(vs) -> str:
    return " ".join(_num(v) for v in vs)


def rpy(t: np.ndarray) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw of a rotation: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r = np.asarray(t)[:3, :3]
    sp = -float(np.clip(r[2, 0], -1.0, 1.0))
    if abs(sp) > 1.0 - 1e-12:
        pitch = math.copysign(math.pi / 2.0, sp)
        return 0.0, pitch, math.atan2(-r[0, 1], r[1, 1])
    pitch = math.asin(sp)
    return math.atan2(r[2, 1], r[2, 2]), pitch, math.atan2(r[1, 0], r[0, 0])


def _origin(t: np.ndarray) -> str:
    return f'<origin xyz="{_vec(t[:3, 3])}" rpy="{_vec(rpy(t))}"/>'


def _geometry(p: Prim) -> tuple[str, np.ndarray]:
    """URDF geometry element and the origin to write (URDF capsules/cylinders lie along z)."""
    if p.kind == "box":
        return f'<box size="{_vec(2.0 * np.asarray(p.size))}"/>', p.pose
    if p.kind == "sphere":
        return f'<sphere radius="{_num(p.size[0])}"/>', p.pose
    r, h = p.size
    return f'<{p.kind} radius="{_num(r)}" length="{_num(2.0 * h)}"/>', p.pose @ kin.rot_y(math.pi / 2)


def _colour_name(rgba, params: RobotParams) -> str:
    for name, value in vars(params.colours).items():
        if tuple(value) == tuple(rgba):
            return name
    return "colour"


def _drive_limits(joint: str, params: RobotParams) -> tuple[float, float]:
    """(effort [N m], velocity [rad/s]) written in the URDF's <limit> (informative: SAPIEN's loader
    ignores them; :func:`sim.robot.load_robot` sets the drives from :meth:`RobotParams.drive_gains`)."""
    return params.drive_gains(joint).force_limit, params.physics.max_velocity


def to_urdf(params: RobotParams = DEFAULT) -> str:
    """The URDF text (deterministic: same parameters, same bytes)."""
    shapes = link_shapes(params)
    chain = kin.robot_chain(params)
    lines = [
        '<?xml version="1.0"?>',
        "<!-- Generated by `python -m sim.urdf_gen` from sim/params.py: do not edit by hand.",
        f"     Eye baseline b = {_num(params.head.baseline)} m. Frames and parameters: sim/README.md. -->",
        '<robot name="baltazar">',
    ]
    links = ["torso"] + [j.child for j in chain]
    for name in links:
        prims = shapes.get(name, [])
        mass, com, inertia = link_inertial(name, prims, params)
        lines.append(f'  <link name="{name}">')
        lines.append("    <inertial>")
        lines.append(f'      <origin xyz="{_vec(com)}" rpy="0 0 0"/>')
        lines.append(f'      <mass value="{_sig(mass)}"/>')
        i = inertia
        lines.append(f'      <inertia ixx="{_sig(i[0, 0])}" ixy="{_sig(i[0, 1])}" ixz="{_sig(i[0, 2])}" '
                     f'iyy="{_sig(i[1, 1])}" iyz="{_sig(i[1, 2])}" izz="{_sig(i[2, 2])}"/>')
        lines.append("    </inertial>")
        for k, p in enumerate(prims):
            geom, pose = _geometry(p)
            tag = f"{name}_{p.role or p.kind}_{k}"
            if p.visual:
                cname = _colour_name(p.rgba, params)
                lines.append(f'    <visual name="{tag}">')
                lines.append(f"      {_origin(pose)}")
                lines.append(f"      <geometry>{geom}</geometry>")
                lines.append(f'      <material name="{cname}"><color rgba="{_vec(p.rgba)}"/></material>')
                lines.append("    </visual>")
            if p.collision:
                lines.append(f'    <collision name="{tag}">')
                lines.append(f"      {_origin(pose)}")
                lines.append(f"      <geometry>{geom}</geometry>")
                lines.append("    </collision>")
        lines.append("  </link>")
    for j in chain:
        kind = "revolute" if j.revolute else "fixed"
        lines.append(f'  <joint name="{j.name}" type="{kind}">')
        lines.append(f'    <parent link="{j.parent}"/>')
        lines.append(f'    <child link="{j.child}"/>')
        lines.append(f"    {_origin(j.origin)}")
        if j.revolute:
            effort, velocity = _drive_limits(j.name, params)
            lines.append('    <axis xyz="0 0 1"/>')
            lines.append(f'    <limit lower="{_num(j.lower)}" upper="{_num(j.upper)}" '
                         f'effort="{_num(effort)}" velocity="{_num(velocity)}"/>')
        lines.append("  </joint>")
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def write_urdf(path: Path | str = DEFAULT_URDF, params: RobotParams = DEFAULT) -> Path:
    """Write :func:`to_urdf` to ``path`` (folders created); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(to_urdf(params), encoding="utf-8")
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sim.urdf_gen", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_URDF,
                        help=f"output file (default {DEFAULT_URDF})")
    parser.add_argument("--baseline", type=float, default=None,
                        help=f"eye baseline b in metres (default {DEFAULT.head.baseline})")
    args = parser.parse_args(argv)
    params = DEFAULT if args.baseline is None else with_baseline(args.baseline)
    out = write_urdf(args.out, params)
    print(f"wrote {out} (baseline {params.head.baseline} m)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
