"""Scene and demonstrator configs: what ``sim/scenes/<name>.toml`` holds, as frozen pydantic models (no SAPIEN).

The shared data of :mod:`sim.world` (which loads scenes, places objects and builds them in SAPIEN) and
:mod:`sim.demonstrator` (which reads the demonstrator's placement and body and checks its scripts against
the scene's objects): both import this module, neither imports the other at module level. Frames, units
and object kinds are described in :mod:`sim.world`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, model_validator

from skills import rotations

SCENES_DIR = Path(__file__).resolve().parent / "scenes"

ObjectKind = Literal["small_sphere", "large_sphere", "box", "block"]

#: default size per kind: a radius for the spheres, full extents (x, y, z) for box and block
DEFAULT_RADIUS: dict[str, float] = {"small_sphere": 0.018, "large_sphere": 0.055}
DEFAULT_EXTENTS: dict[str, tuple[float, float, float]] = {
    "box": (0.05, 0.05, 0.08),
    "block": (0.045, 0.045, 0.045),
}
DEFAULT_MASS: dict[str, float] = {"small_sphere": 0.03, "large_sphere": 0.15, "box": 0.10, "block": 0.06}
RADIUS_RANGE: dict[str, tuple[float, float]] = {
    "small_sphere": (0.010, 0.025),
    "large_sphere": (0.040, 0.075),
}

class SceneConfigError(ValueError):
    """A scene file that cannot be read or is invalid; the message is one line."""


def _check_rgb(v: tuple[float, ...]) -> tuple[float, ...]:
    if len(v) not in (3, 4) or any(not (0.0 <= c <= 1.0) for c in v):
        raise ValueError("a colour is 3 or 4 numbers in [0, 1]")
    return v


Color = Annotated[tuple[float, ...], AfterValidator(_check_rgb)]
Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]
PosFloat = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNeg = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class TableConfig(_Model):
    """The table: ``center`` is the world (x, y) of the top's centre, ``height`` the top above the floor,
    ``size`` (depth along the table x, width along y)."""

    center: Vec2 = (0.45, 0.0)
    height: PosFloat = 0.75
    size: tuple[PosFloat, PosFloat] = (0.50, 0.80)
    thickness: PosFloat = 0.04
    yaw_deg: float = Field(0.0, allow_inf_nan=False)
    leg_size: PosFloat = 0.04
    color: Color = (0.82, 0.82, 0.80)
    leg_color: Color = (0.45, 0.45, 0.47)
    friction: NonNeg = 0.8

    @model_validator(mode="after")
    def _legs_fit(self) -> TableConfig:
        if self.thickness >= self.height:
            raise ValueError("table thickness must be less than its height")
        if 2 * self.leg_size >= min(self.size):
            raise ValueError("table legs are wider than the table")
        return self

    # ---- frames (pure numpy) ----
    @property
    def yaw(self) -> float:
        return math.radians(self.yaw_deg)

    def rotation(self) -> np.ndarray:
        """3 x 3: table frame to world (a yaw about world z)."""
        return rotations.rot_z(self.yaw)

    def origin(self) -> np.ndarray:
        """World position of the table frame's origin (centre of the top surface)."""
        return np.array([self.center[0], self.center[1], self.height])

    def to_world(self, local: np.ndarray | tuple[float, ...]) -> np.ndarray:
        """A table-frame point (x, y) or (x, y, z) to world coordinates."""
        p = np.zeros(3)
        loc = np.asarray(local, dtype=float)
        p[: loc.shape[0]] = loc
        return self.origin() + self.rotation() @ p

    def to_local(self, world: np.ndarray | tuple[float, ...]) -> np.ndarray:
        return self.rotation().T @ (np.asarray(world, dtype=float) - self.origin())

    def contains(self, local_xy: tuple[float, float] | np.ndarray, inset: float = 0.0) -> bool:
        hx, hy = self.size[0] / 2 - inset, self.size[1] / 2 - inset
        return abs(local_xy[0]) <= hx + 1e-12 and abs(local_xy[1]) <= hy + 1e-12

    def edge_distance(self, direction_world: np.ndarray) -> float:
        """Distance from the table centre to the edge of the top along a horizontal world direction."""
        d = self.rotation().T @ np.array([direction_world[0], direction_world[1], 0.0])
        d = d[:2] / max(float(np.linalg.norm(d[:2])), 1e-12)
        hx, hy = self.size[0] / 2, self.size[1] / 2
        tx = hx / abs(d[0]) if abs(d[0]) > 1e-12 else math.inf
        ty = hy / abs(d[1]) if abs(d[1]) > 1e-12 else math.inf
        return float(min(tx, ty))


class FloorConfig(_Model):
    enabled: bool = True
    color: Color = (0.35, 0.35, 0.37)
    friction: NonNeg = 0.8
    half_size: PosFloat = 5.0


class LightingConfig(_Model):
    """Cheap lighting: ambient plus one directional light without shadows (shadows cost a pass)."""

    ambient: Color = (0.45, 0.45, 0.45)
    direction: Vec3 = (0.4, 0.2, -1.0)
    color: Color = (0.75, 0.75, 0.75)
    shadow: bool = False

    @model_validator(mode="after")
    def _nonzero(self) -> LightingConfig:
        if float(np.linalg.norm(self.direction)) < 1e-9:
            raise ValueError("lighting.direction must not be zero")
        return self


class RegionConfig(_Model):
    """A rectangle on the table top (table frame) where objects are dropped at random."""

    name: str = Field(min_length=1)
    center: Vec2 = (0.0, 0.0)
    size: tuple[PosFloat, PosFloat] = (0.2, 0.3)


class TargetConfig(_Model):
    """A flat coloured square mark on the table (section 4.3.3: the places blocks are moved to)."""

    name: str = Field(min_length=1)
    position: Vec2
    size: PosFloat = 0.07
    color: Color = (0.25, 0.25, 0.25)


class ObjectConfig(_Model):
    """One dynamic object. Spheres take ``radius``; box and block take ``size`` (full extents x, y, z, or one
    number for a block's edge). Omitted sizes and mass take the kind's default. ``position`` (table frame
    x, y) pins the object; otherwise it is dropped at random in ``region``."""

    name: str = Field(min_length=1)
    kind: ObjectKind
    radius: PosFloat | None = None
    size: tuple[PosFloat, ...] | None = None
    color: Color = (0.9, 0.1, 0.1)
    mass: PosFloat | None = None
    friction: NonNeg = 0.8
    dynamic_friction: NonNeg | None = None
    restitution: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0
    linear_damping: NonNeg = 0.1
    angular_damping: NonNeg | None = None
    region: str | None = None
    position: Vec2 | None = None
    yaw_deg: float | None = Field(None, allow_inf_nan=False)
    random_yaw: bool = True

    @model_validator(mode="after")
    def _sizes(self) -> ObjectConfig:
        if self.kind in ("small_sphere", "large_sphere"):
            if self.size is not None:
                raise ValueError(f"a {self.kind} takes 'radius', not 'size'")
            lo, hi = RADIUS_RANGE[self.kind]
            r = self.sphere_radius
            if not lo <= r <= hi:
                raise ValueError(f"a {self.kind} radius must be in [{lo}, {hi}] m (got {r})")
        else:
            if self.radius is not None:
                raise ValueError(f"a {self.kind} takes 'size', not 'radius'")
            if self.size is not None and len(self.size) not in ((1, 3) if self.kind == "block" else (3,)):
                raise ValueError(
                    f"a {self.kind} 'size' is {'[edge] or ' if self.kind == 'block' else ''}[x, y, z]"
                )
        if self.region is None and self.position is None:
            raise ValueError("an object needs a 'region' or a fixed 'position'")
        return self

    @property
    def is_sphere(self) -> bool:
        return self.kind in ("small_sphere", "large_sphere")

    @property
    def sphere_radius(self) -> float:
        return self.radius if self.radius is not None else DEFAULT_RADIUS[self.kind]

    @property
    def extents(self) -> tuple[float, float, float]:
        """Full extents (x, y, z) of the bounding box in the object's frame."""
        if self.is_sphere:
            d = 2 * self.sphere_radius
            return (d, d, d)
        if self.size is None:
            return DEFAULT_EXTENTS[self.kind]
        if len(self.size) == 1:
            return (self.size[0],) * 3
        return (self.size[0], self.size[1], self.size[2])

    @property
    def half_height(self) -> float:
        return self.extents[2] / 2

    @property
    def footprint_radius(self) -> float:
        """Radius of the circle on the table that contains the object at any yaw."""
        if self.is_sphere:
            return self.sphere_radius
        ex, ey, _ = self.extents
        return 0.5 * math.hypot(ex, ey)

    @property
    def mass_kg(self) -> float:
        return self.mass if self.mass is not None else DEFAULT_MASS[self.kind]

    @property
    def angular_damping_value(self) -> float:
        # PhysX has no rolling resistance: damp spheres' spin so that a nudged ball does not roll off.
        if self.angular_damping is not None:
            return self.angular_damping
        return 0.8 if self.is_sphere else 0.1


class DemonstratorBody(_Model):
    """Proportions of the demonstrator (a seated adult, taller and with a longer forearm than the robot).
    Lengths in metres; ``hand_scale`` scales the palm (0.10 m long at 1.0) and the fingers."""

    seat_height: PosFloat = 0.48
    shoulder_above_seat: PosFloat = 0.64
    shoulder_width: PosFloat = 0.40
    torso_depth: PosFloat = 0.22
    upper_arm: PosFloat = 0.31
    forearm: PosFloat = 0.28
    hand_scale: Annotated[float, Field(ge=0.5, le=2.0)] = 1.0
    head_radius: PosFloat = 0.10
    skin: Color = (0.87, 0.66, 0.53)
    shirt: Color = (0.28, 0.30, 0.40)  # a grey-blue denim: not saturated enough for the eyes' blue (the box's)
    trousers: Color = (0.22, 0.22, 0.25)
    hair: Color = (0.15, 0.10, 0.07)
    seat: Color = (0.40, 0.40, 0.42)
    elbow_marker: Color | None = None
    """A sphere round each elbow in this colour (radius ``elbow_marker_radius``), seen from every side; None: no
    marker. The 3D view-point transformation needs the elbow's image position, and the thesis does not say how it
    found it (section 4.3.1): the imitation scenes give the demonstrator a cyan marker like the robot's own."""
    elbow_marker_radius: PosFloat = 0.065


class DemonstratorConfig(_Model):
    """Where the demonstrator sits and what it plays. ``azimuth_deg`` is the angle about the table centre,
    counter-clockwise seen from above, 0 on the robot's side (world -x of the table centre), 180 straight
    across the table (facing the robot). ``distance`` is from the table centre to the demonstrator's torso
    centre; None puts the torso front ``clearance`` metres from the table edge along that direction.
    ``script`` names a ``sim/demos/<name>.toml`` (or a path) played from ``start_s``; ``loop`` overrides
    the script's own ``loop``."""

    enabled: bool = True
    azimuth_deg: float = Field(180.0, allow_inf_nan=False)
    distance: PosFloat | None = None
    clearance: NonNeg = 0.05
    script: str | None = None
    start_s: NonNeg = 0.0
    loop: bool | None = None
    rest_pose: Literal["rest", "hang"] = "rest"
    """The arms' pose between demonstrations (the puppet's rest, a block task's first and last keyframes, of
    ``sim/demos/poses.toml``): ``rest``, seated with the forearms on the table, or ``hang``, beside the body, off
    the table (for a scene whose table the robot works on after the demonstration: the resting hands lie where
    the robot reaches)."""
    body: DemonstratorBody = DemonstratorBody()


class PlacementConfig(_Model):
    """``margin``: least gap between footprints [m]; draws per object before a layout restarts; restarts."""

    margin: NonNeg = 0.02
    max_attempts: Annotated[int, Field(ge=1)] = 200
    max_restarts: Annotated[int, Field(ge=0)] = 50


class SceneConfig(_Model):
    name: str = "scene"
    description: str = ""
    table: TableConfig = TableConfig()
    floor: FloorConfig = FloorConfig()
    lighting: LightingConfig = LightingConfig()
    placement: PlacementConfig = PlacementConfig()
    regions: list[RegionConfig] = []
    objects: list[ObjectConfig] = []
    targets: list[TargetConfig] = []
    demonstrator: DemonstratorConfig = DemonstratorConfig()

    @model_validator(mode="after")
    def _names(self) -> SceneConfig:
        names = [o.name for o in self.objects] + [t.name for t in self.targets]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup or "table" in names:
            raise ValueError(
                f"object and target names must be unique and not 'table' (repeated: {dup or ['table']})"
            )
        regions = {r.name: r for r in self.regions}
        if len(regions) != len(self.regions):
            raise ValueError("region names must be unique")
        for r in self.regions:
            hx, hy = r.size[0] / 2, r.size[1] / 2
            if not all(
                self.table.contains((r.center[0] + sx * hx, r.center[1] + sy * hy))
                for sx in (-1, 1)
                for sy in (-1, 1)
            ):
                raise ValueError(f"region '{r.name}' is not inside the table top")
        for o in self.objects:
            if o.region is not None and o.position is None and o.region not in regions:
                raise ValueError(f"object '{o.name}': unknown region '{o.region}' (known: {sorted(regions)})")
            if o.position is not None and not self.table.contains(o.position, inset=o.footprint_radius):
                raise ValueError(f"object '{o.name}': position {list(o.position)} is not on the table")
        for t in self.targets:
            if not self.table.contains(t.position, inset=t.size / 2):
                raise ValueError(f"target '{t.name}': position {list(t.position)} is not on the table")
        return self

    def object(self, name: str) -> ObjectConfig:
        for o in self.objects:
            if o.name == name:
                return o
        raise KeyError(
            f"no object '{name}' in scene '{self.name}' (objects: {[o.name for o in self.objects]})"
        )

    def target(self, name: str) -> TargetConfig:
        for t in self.targets:
            if t.name == name:
                return t
        raise KeyError(
            f"no target '{name}' in scene '{self.name}' (targets: {[t.name for t in self.targets]})"
        )

    @property
    def object_names(self) -> list[str]:
        return [o.name for o in self.objects]

    @property
    def target_names(self) -> list[str]:
        return [t.name for t in self.targets]

    def target_position(self, name: str) -> np.ndarray:
        """World position of a target mark's centre on the table top."""
        return self.table.to_world(self.target(name).position)


def one_line_error(err: ValidationError) -> str:
    """Every pydantic complaint as ``where: what``, joined on one line (config errors are one line)."""
    parts = []
    for e in err.errors():
        loc = ".".join(str(x) for x in e["loc"])
        msg = e["msg"].removeprefix("Value error, ")
        parts.append(f"{loc}: {msg}" if loc else msg)
    return "; ".join(parts).replace("\n", " ")


def scene_names() -> list[str]:
    """Names of the shipped scenes (``sim/scenes/*.toml``)."""
    return sorted(p.stem for p in SCENES_DIR.glob("*.toml"))
