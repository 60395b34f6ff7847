"""The world around the robot: floor, table, graspable objects, coloured blocks, target marks, lights.

A scene is data: ``sim/scenes/<name>.toml`` parsed into a frozen :class:`SceneConfig` (the config models
live in :mod:`sim.scene_config` and are re-exported here; :func:`load_scene` also checks the scene's
demonstrator script with :mod:`sim.demonstrator.script`). Placement of the
objects on the table is randomised by a seed (:func:`place_objects`, pure numpy, deterministic per seed)
and :func:`build_world` turns a config into SAPIEN actors.

Frames and units (SI, world z up; the robot stands at the world origin facing +x):

* The **table frame** has its origin at the centre of the table top, x along the table's depth (away from
  the robot when ``yaw_deg = 0``), y to the robot's left, z up. Regions, fixed object positions and target
  marks are given in this frame, so moving or raising the table (``[table] center``/``height``) moves
  everything on it.
* Default table (every shipped scene): top centre at world (0.45, 0, 0.75), 0.50 m deep (x from 0.20 to
  0.70) by 1.00 m wide (y from -0.50 to 0.50), 4 cm thick. 0.75 m is a seated adult's table and what
  sim/params.py's ``Workspace`` suggests: the robot's right shoulder (1.05 m high, y = -0.30) is 0.30 m
  above the top and its palm reaches world x 0.33-0.50, y -0.45 to 0.0 there. The shipped scenes drop their
  objects in that rectangle (table frame regions; the ``grasp`` scene in x 0.405-0.54, y -0.46 to -0.18, where
  the vision-guided grasps reach them: sim/README.md), and leave the strip y in [-0.06, 0.06] free for the
  demonstrator to put things down. The demonstrator sits across the table (torso at world x 0.86 at
  azimuth 180, shoulders 1.12 m high) and reaches the same rectangle with its left hand (its right hand
  is on the world +y side).

Object kinds (thesis section 3.2.4: a small sphere that allows only a precision grip, a large sphere that
allows only a power grasp and an ambiguous box; section 4.3.3: blocks moved between target places):

=============  ========================  ==========================================================
kind           default size              notes
=============  ========================  ==========================================================
small_sphere   radius 0.018 m            radius limited to [0.010, 0.025]: only fingertips hold it
large_sphere   radius 0.055 m            radius limited to [0.040, 0.075]: only a whole-hand wrap
box            0.05 x 0.05 x 0.08 m      full extents (x, y, z), standing on its 5x5 face
block          0.045 m cube              ``size`` is the edge; coloured, named
=============  ========================  ==========================================================

Truth: :func:`world_geometry` gives one :class:`~schemas.truth.BodyGeometry` (group ``world``) per table,
target mark and object, in body-local frames; :func:`world_poses` gives their world poses.
"""

from __future__ import annotations

import logging
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from pydantic import ValidationError

from schemas.truth import BodyGeometry, Shape
from sim.demonstrator.script import DemoScriptError, load_demo
from sim.scene_config import (
    DEFAULT_EXTENTS,
    DEFAULT_MASS,
    DEFAULT_RADIUS,
    RADIUS_RANGE,
    SCENES_DIR,
    DemonstratorBody,
    DemonstratorConfig,
    FloorConfig,
    LightingConfig,
    ObjectConfig,
    ObjectKind,
    PlacementConfig,
    RegionConfig,
    SceneConfig,
    SceneConfigError,
    TableConfig,
    TargetConfig,
    one_line_error,
    scene_names,
)
from skills import rotations

if TYPE_CHECKING:  # sapien is imported lazily so that configs and placement work without it
    import sapien

__all__ = [  # the configs are re-exported: sim.scene_config is where they live
    "DEFAULT_EXTENTS", "DEFAULT_MASS", "DEFAULT_RADIUS", "DROP_GAP", "RADIUS_RANGE", "SCENES_DIR",
    "DemonstratorBody", "DemonstratorConfig", "FloorConfig", "LightingConfig", "ObjectConfig", "ObjectKind",
    "ObjectPose", "PlacementConfig", "PlacementError", "RegionConfig", "SceneConfig", "SceneConfigError",
    "TableConfig", "TargetConfig", "World", "add_lighting", "build_world", "load_scene", "one_line_error",
    "place_objects", "scene_from_dict", "scene_names", "world_geometry", "world_poses", "yaw_quaternion",
]

log = logging.getLogger(__name__)

#: objects start this far above the table top so that they never begin in contact (they drop 1 mm)
DROP_GAP = 0.001


def scene_from_dict(data: Mapping[str, Any], source: str = "<dict>") -> SceneConfig:
    """Validate a scene; its ``[demonstrator] script`` must load and name only this scene's objects."""
    try:
        config = SceneConfig.model_validate(dict(data))
    except ValidationError as e:
        raise SceneConfigError(f"scene {source}: {one_line_error(e)}") from None
    if config.demonstrator.script is not None:
        try:
            load_demo(config.demonstrator.script, scene=config)
        except DemoScriptError as e:
            raise SceneConfigError(f"scene {source}: demonstrator.script: {e}") from None
    return config


def load_scene(name_or_path: str | Path) -> SceneConfig:
    """Load a scene: a bare name picks ``sim/scenes/<name>.toml``, anything else is a path. Errors (missing
    file, TOML syntax, invalid fields) raise :class:`SceneConfigError` with a one-line message."""
    s = str(name_or_path)
    path = (
        Path(s)
        if (s.endswith(".toml") or "/" in s or isinstance(name_or_path, Path))
        else SCENES_DIR / f"{s}.toml"
    )
    if not path.is_file():
        raise SceneConfigError(
            f"scene '{s}': no such file {path} (shipped scenes: {', '.join(scene_names())})"
        )
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise SceneConfigError(f"scene {path.name}: TOML error: {e}".replace("\n", " ")) from None
    data.setdefault("name", path.stem)
    return scene_from_dict(data, source=path.name)


# ---------------------------------------------------------------------------------------------------------
# placement (pure numpy)


class ObjectPose(NamedTuple):
    position: np.ndarray  # (3,) world, metres
    quaternion: np.ndarray  # (4,) world, w x y z


class PlacementError(RuntimeError):
    pass


def yaw_quaternion(yaw: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of a rotation by ``yaw`` [rad] about world z."""
    return rotations.quat_about((0.0, 0.0, 1.0), yaw)


def place_objects(config: SceneConfig, seed: int, only: Sequence[str] | None = None) -> dict[str, ObjectPose]:
    """World poses where the objects start, resting (plus 1 mm) on the table top; ``only``: of just those, laid
    out alone (objects put away do not crowd them: one object presented alone is uniform over its region,
    where laid out after larger ones it was pushed to the region's edge, beyond the precision grip's reach).

    Pinned objects keep their ``position``; the others, largest first, are drawn uniformly in their region
    (shrunk by the object's footprint so that it lies wholly inside) and redrawn until the footprint circle
    is ``placement.margin`` clear of every object placed before and of every target mark; a layout that
    gets stuck (``placement.max_attempts`` draws for one object) is started again, up to
    ``placement.max_restarts`` times. Deterministic for a seed (numpy PCG64); different seeds give
    different layouts. Raises :class:`PlacementError` when no layout is found.
    """
    rng = np.random.default_rng(seed)
    regions = {r.name: r for r in config.regions}
    objects = [o for o in config.objects if only is None or o.name in only]
    for o in objects:
        if o.position is None:
            reg = regions[o.region]  # validated
            if min(reg.size) / 2 < o.footprint_radius:
                raise PlacementError(
                    f"scene '{config.name}': object '{o.name}' (footprint radius {o.footprint_radius:.3f} m) "
                    f"does not fit region '{reg.name}'"
                )
    # pinned objects first so that random ones avoid them, then the largest
    order = sorted(objects, key=lambda o: (o.position is None, -o.footprint_radius))
    stuck = ""
    for _ in range(config.placement.max_restarts + 1):
        out = _try_layout(config, order, regions, rng)
        if isinstance(out, dict):
            return {o.name: out[o.name] for o in objects}
        stuck = out
    raise PlacementError(
        f"scene '{config.name}', seed {seed}: no room for '{stuck}' after "
        f"{config.placement.max_restarts + 1} layouts of {config.placement.max_attempts} draws each"
    )


def _try_layout(
    config: SceneConfig, order: list[ObjectConfig], regions: dict[str, RegionConfig], rng: np.random.Generator
) -> dict[str, ObjectPose] | str:
    """One sequential layout, or the name of the object that found no room."""
    table = config.table
    margin = config.placement.margin
    placed: list[tuple[np.ndarray, float]] = [
        (np.array(t.position, dtype=float), t.size / math.sqrt(2)) for t in config.targets
    ]
    out: dict[str, ObjectPose] = {}
    for o in order:
        r_fp = o.footprint_radius
        if o.position is not None:
            xy = np.array(o.position, dtype=float)
        else:
            reg = regions[o.region]
            hx = reg.size[0] / 2 - r_fp
            hy = reg.size[1] / 2 - r_fp
            for _ in range(config.placement.max_attempts):
                xy = np.array(reg.center) + rng.uniform([-hx, -hy], [hx, hy])
                if all(np.linalg.norm(xy - c) >= r_fp + rc + margin for c, rc in placed):
                    break
            else:
                return o.name
        if o.yaw_deg is not None:
            yaw = math.radians(o.yaw_deg)
        elif o.random_yaw and not o.is_sphere:
            yaw = float(rng.uniform(-math.pi, math.pi))
        else:
            yaw = 0.0
        placed.append((xy, r_fp))
        pos = table.to_world((xy[0], xy[1], o.half_height + DROP_GAP))
        out[o.name] = ObjectPose(pos, yaw_quaternion(table.yaw + yaw))
    return out


# ---------------------------------------------------------------------------------------------------------
# truth geometry (pure)


def _rgba(c: tuple[float, ...]) -> tuple[float, float, float, float]:
    return (c[0], c[1], c[2], c[3] if len(c) > 3 else 1.0)


def _table_shapes(t: TableConfig) -> list[Shape]:
    """Top and four legs in the table frame (origin at the top surface's centre)."""
    hx, hy = t.size[0] / 2, t.size[1] / 2
    shapes = [
        Shape(
            kind="box",
            size=(hx, hy, t.thickness / 2),
            position=(0.0, 0.0, -t.thickness / 2),
            rgba=_rgba(t.color),
        )
    ]
    leg_h = (t.height - t.thickness) / 2
    inset = t.leg_size / 2 + 0.02
    for sx in (-1, 1):
        for sy in (-1, 1):
            shapes.append(
                Shape(
                    kind="box",
                    size=(t.leg_size / 2, t.leg_size / 2, leg_h),
                    position=(sx * (hx - inset), sy * (hy - inset), -t.thickness - leg_h),
                    rgba=_rgba(t.leg_color),
                )
            )
    return shapes


TARGET_THICKNESS = 0.002


def _target_shapes(tc: TargetConfig) -> list[Shape]:
    return [
        Shape(
            kind="box",
            size=(tc.size / 2, tc.size / 2, TARGET_THICKNESS / 2),
            position=(0.0, 0.0, TARGET_THICKNESS / 2),
            rgba=_rgba(tc.color),
        )
    ]


def _object_shapes(o: ObjectConfig) -> list[Shape]:
    if o.is_sphere:
        return [Shape(kind="sphere", size=(o.sphere_radius,), rgba=_rgba(o.color))]
    ex, ey, ez = o.extents
    return [Shape(kind="box", size=(ex / 2, ey / 2, ez / 2), rgba=_rgba(o.color))]


def world_geometry(config: SceneConfig) -> list[BodyGeometry]:
    """Truth geometry (group ``world``): ``table``, each target mark, each object; the same order as
    :func:`world_poses`."""
    bodies = [BodyGeometry(name="table", group="world", shapes=_table_shapes(config.table))]
    bodies += [BodyGeometry(name=t.name, group="world", shapes=_target_shapes(t)) for t in config.targets]
    bodies += [BodyGeometry(name=o.name, group="world", shapes=_object_shapes(o)) for o in config.objects]
    return bodies


# ---------------------------------------------------------------------------------------------------------
# SAPIEN


def _pose(
    p: np.ndarray | tuple[float, ...], q: np.ndarray | tuple[float, ...] = (1.0, 0.0, 0.0, 0.0)
) -> sapien.Pose:
    import sapien

    return sapien.Pose(np.asarray(p, dtype=np.float32), np.asarray(q, dtype=np.float32))


def _shape_pose(s: Shape) -> sapien.Pose:
    return _pose(s.position, s.quaternion)


def _render_material(rgba: tuple[float, ...], roughness: float = 0.8) -> Any:
    import sapien

    mat = sapien.render.RenderMaterial(base_color=list(_rgba(rgba)))
    mat.roughness = roughness
    mat.metallic = 0.0
    return mat


@dataclass
class World:
    """Handles of a built world. ``objects`` maps names to entities; ``bodies`` to their rigid components;
    ``targets`` to world positions of the target marks' centres (on the table top)."""

    scene: Any  # sapien.Scene
    config: SceneConfig
    seed: int
    placement: dict[str, ObjectPose]
    table: Any  # sapien.Entity (static)
    objects: dict[str, Any]
    bodies: dict[str, Any]
    targets: dict[str, np.ndarray]
    target_entities: dict[str, Any]
    ground: Any | None = None
    lights: list[Any] = field(default_factory=list)

    @property
    def object_names(self) -> list[str]:
        return list(self.objects)

    @property
    def table_top_z(self) -> float:
        return self.config.table.height

    def object_pose(self, name: str) -> ObjectPose:
        p = self.objects[name].get_pose()
        return ObjectPose(np.asarray(p.p, dtype=float), np.asarray(p.q, dtype=float))

    def object_position(self, name: str) -> np.ndarray:
        return np.asarray(self.objects[name].get_pose().p, dtype=float)

    def object_config(self, name: str) -> ObjectConfig:
        return self.config.object(name)

    def half_extent(self, name: str, direction: np.ndarray) -> float:
        """Half the object's extent along a world direction (its support distance): the radius for a
        sphere, for a box sum |R^T d|_i * h_i at the current orientation."""
        o = self.config.object(name)
        if o.is_sphere:
            return o.sphere_radius
        d = np.asarray(direction, dtype=float)
        d = d / max(float(np.linalg.norm(d)), 1e-12)
        rot = rotations.quat_to_matrix(self.object_pose(name).quaternion)
        return float(np.abs(rot.T @ d) @ (np.array(o.extents) / 2))

    def distance_to_surface(self, name: str, point: np.ndarray) -> float:
        """Distance from a world point to the object's surface (0 inside)."""
        o = self.config.object(name)
        pose = self.object_pose(name)
        rel = np.asarray(point, dtype=float) - pose.position
        if o.is_sphere:
            return max(0.0, float(np.linalg.norm(rel)) - o.sphere_radius)
        local = rotations.quat_to_matrix(pose.quaternion).T @ rel
        h = np.array(o.extents) / 2
        return float(np.linalg.norm(np.maximum(np.abs(local) - h, 0.0)))

    # ---- kinematic hold (used by the demonstrator's grasp) ----
    def hold(self, name: str) -> None:
        """Make the object kinematic: it follows :meth:`move_held` and ignores gravity and contacts."""
        body = self.bodies[name]
        body.set_linear_velocity([0.0, 0.0, 0.0])
        body.set_angular_velocity([0.0, 0.0, 0.0])
        body.set_kinematic(True)

    def move_held(self, name: str, position: np.ndarray, quaternion: np.ndarray) -> None:
        """Drive a held (kinematic) object to a world pose over the next physics step (it pushes what it
        sweeps through)."""
        self.bodies[name].set_kinematic_target(_pose(position, quaternion))

    def release(
        self, name: str, position: np.ndarray | None = None, quaternion: np.ndarray | None = None
    ) -> None:
        """Make a held object dynamic again, at rest, optionally at a given pose first."""
        body = self.bodies[name]
        if position is not None:
            self.objects[name].set_pose(
                _pose(position, quaternion if quaternion is not None else (1, 0, 0, 0))
            )
        body.set_kinematic(False)
        body.set_linear_velocity([0.0, 0.0, 0.0])
        body.set_angular_velocity([0.0, 0.0, 0.0])
        body.wake_up()

    def is_held(self, name: str) -> bool:
        return bool(self.bodies[name].kinematic)

    # ---- episodes ----
    def reset(self, seed: int | None = None, only: Sequence[str] | None = None) -> dict[str, ObjectPose]:
        """Put every object back on the table at the placement of ``seed`` (default: this world's seed),
        dynamic and at rest. ``only``: just those on the table (laid out alone: :func:`place_objects`), the
        others put away on the floor behind the robot, out of its sight and reach."""
        if seed is not None:
            self.seed = seed
        if only is not None and (unknown := set(only) - set(self.objects)):
            raise KeyError(f"no object(s) {sorted(unknown)} in the scene (objects: {', '.join(self.objects)})")
        self.placement = place_objects(self.config, self.seed, only)
        for i, name in enumerate(self.objects):
            if only is not None and name not in only:
                self.placement[name] = ObjectPose(position=np.array([-1.5 - 0.3 * i, 1.5, 0.1]),
                                                  quaternion=np.array([1.0, 0.0, 0.0, 0.0]))
        for name, pose in self.placement.items():
            body = self.bodies[name]
            if body.kinematic:
                body.set_kinematic(False)
            self.objects[name].set_pose(_pose(pose.position, pose.quaternion))
            body.set_linear_velocity([0.0, 0.0, 0.0])
            body.set_angular_velocity([0.0, 0.0, 0.0])
            body.wake_up()
        return self.placement

    def settle(self, seconds: float = 0.3) -> None:
        """Step physics so that the objects come to rest (they start 1 mm above the table)."""
        n = max(1, int(round(seconds / self.scene.timestep)))
        for _ in range(n):
            self.scene.step()


def add_lighting(scene: sapien.Scene, lighting: LightingConfig) -> list[Any]:
    """Ambient plus one directional light (no shadow map unless ``shadow``)."""
    scene.set_ambient_light(list(lighting.ambient[:3]))
    light = scene.add_directional_light(
        list(lighting.direction), list(lighting.color[:3]), shadow=lighting.shadow
    )
    return [light]


def build_world(
    scene: sapien.Scene,
    config: SceneConfig,
    seed: int = 0,
    *,
    lighting: bool = True,
    floor: bool | None = None,
) -> World:
    """Create the floor (``floor.enabled`` unless ``floor`` overrides), the static table with its legs, the
    target marks (visual only), the dynamic objects at :func:`place_objects` (``config``, ``seed``) and,
    when ``lighting``, the lights. Returns the handles."""
    import sapien

    t = config.table
    ground = None
    if config.floor.enabled if floor is None else floor:
        fm = sapien.physx.PhysxMaterial(config.floor.friction, config.floor.friction, 0.0)
        ground = scene.add_ground(
            0.0,
            material=fm,
            render_material=_render_material(config.floor.color, 0.9),
            render_half_size=[config.floor.half_size, config.floor.half_size],
        )

    table_pose = _pose(t.origin(), yaw_quaternion(t.yaw))
    tm = sapien.physx.PhysxMaterial(t.friction, t.friction, 0.0)
    b = scene.create_actor_builder()
    for s in _table_shapes(t):
        b.add_box_collision(pose=_shape_pose(s), half_size=list(s.size), material=tm)
        b.add_box_visual(pose=_shape_pose(s), half_size=list(s.size), material=_render_material(s.rgba))
    b.set_initial_pose(table_pose)
    table = b.build_static(name="table")

    targets: dict[str, np.ndarray] = {}
    target_entities: dict[str, Any] = {}
    for tc in config.targets:
        tb = scene.create_actor_builder()
        for s in _target_shapes(tc):
            tb.add_box_visual(
                pose=_shape_pose(s), half_size=list(s.size), material=_render_material(s.rgba, 0.95)
            )
        tb.set_name(tc.name)
        ent = sapien.Entity()
        ent.name = tc.name
        ent.add_component(tb.build_render_component())
        pos = t.to_world(tc.position)
        ent.set_pose(_pose(pos, yaw_quaternion(t.yaw)))
        scene.add_entity(ent)
        targets[tc.name] = pos
        target_entities[tc.name] = ent

    placement = place_objects(config, seed)
    objects: dict[str, Any] = {}
    bodies: dict[str, Any] = {}
    for o in config.objects:
        ob = scene.create_actor_builder()
        mat = sapien.physx.PhysxMaterial(
            o.friction,
            o.dynamic_friction if o.dynamic_friction is not None else 0.8 * o.friction,
            o.restitution,
        )
        (shape,) = _object_shapes(o)
        if o.is_sphere:
            ob.add_sphere_collision(radius=o.sphere_radius, material=mat)
            ob.add_sphere_visual(radius=o.sphere_radius, material=_render_material(shape.rgba, 0.6))
        else:
            ob.add_box_collision(half_size=list(shape.size), material=mat)
            ob.add_box_visual(half_size=list(shape.size), material=_render_material(shape.rgba, 0.6))
        pose = placement[o.name]
        ob.set_initial_pose(_pose(pose.position, pose.quaternion))
        ent = ob.build(name=o.name)
        body = ent.find_component_by_type(sapien.physx.PhysxRigidDynamicComponent)
        body.set_mass(o.mass_kg)  # keeps the shape's inertia, rescaled to the mass
        body.set_linear_damping(o.linear_damping)
        body.set_angular_damping(o.angular_damping_value)
        objects[o.name] = ent
        bodies[o.name] = body

    lights = add_lighting(scene, config.lighting) if lighting else []
    return World(
        scene=scene,
        config=config,
        seed=seed,
        placement=placement,
        table=table,
        objects=objects,
        bodies=bodies,
        targets=targets,
        target_entities=target_entities,
        ground=ground,
        lights=lights,
    )


def world_poses(world: World) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Names, world positions (N x 3) and quaternions (N x 4, w x y z) of the bodies of
    :func:`world_geometry`, in the same order."""
    ents = [("table", world.table)] + list(world.target_entities.items()) + list(world.objects.items())
    names = [n for n, _ in ents]
    pos = np.empty((len(ents), 3))
    quat = np.empty((len(ents), 4))
    for i, (_, e) in enumerate(ents):
        p = e.get_pose()
        pos[i] = p.p
        quat[i] = p.q
    return names, pos, quat
