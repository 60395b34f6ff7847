"""The world: scene configs, seeded placement, truth geometry, and (SAPIEN) objects resting on the table."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from sim.world import (
    SCENES_DIR,
    ObjectConfig,
    PlacementError,
    SceneConfig,
    SceneConfigError,
    load_scene,
    place_objects,
    scene_from_dict,
    scene_names,
    world_geometry,
)

SCENES = ("default", "grasp", "blocks")


def _base() -> dict:
    return {
        "regions": [{"name": "r", "center": [0.0, 0.0], "size": [0.2, 0.3]}],
        "objects": [{"name": "ball", "kind": "small_sphere", "region": "r"}],
    }


# ---------------------------------------------------------------------------------------------------------
# configs


def test_shipped_scenes_load() -> None:
    assert set(SCENES) <= set(scene_names())
    grasp = load_scene("grasp")
    kinds = {o.name: o.kind for o in grasp.objects}
    assert kinds == {"small_sphere": "small_sphere", "large_sphere": "large_sphere", "box": "box"}
    assert (
        grasp.object("small_sphere").sphere_radius
        <= 0.025
        < 0.04
        <= grasp.object("large_sphere").sphere_radius
    )
    assert grasp.object("box").extents == (0.05, 0.05, 0.08)
    blocks = load_scene("blocks")
    assert blocks.target_names == ["target_0", "target_1", "target_2"]
    assert len([o for o in blocks.objects if o.kind == "block"]) == 3
    default = load_scene("default")
    assert {o.kind for o in default.objects} == {"small_sphere", "large_sphere", "box", "block"}
    assert default.demonstrator.azimuth_deg == 180
    # a path works as well as a bare name
    assert load_scene(SCENES_DIR / "grasp.toml") == grasp


def test_table_frame() -> None:
    t = load_scene("grasp").table
    assert np.allclose(t.to_world((0.0, 0.0)), [0.45, 0.0, 0.75])
    assert np.allclose(t.to_local(t.to_world((0.1, -0.2, 0.03))), [0.1, -0.2, 0.03])
    assert t.edge_distance(np.array([1.0, 0.0, 0.0])) == pytest.approx(0.25)
    assert t.edge_distance(np.array([0.0, -1.0, 0.0])) == pytest.approx(0.50)
    turned = t.model_copy(update={"yaw_deg": 90.0})
    assert np.allclose(turned.to_world((0.1, 0.0)), [0.45, 0.1, 0.75])


@pytest.mark.parametrize(
    ("patch", "needle"),
    [
        (lambda d: d.update(colour=[1, 0, 0]), "colour"),
        (lambda d: d["objects"][0].update(kind="torus"), "kind"),
        (lambda d: d["objects"][0].update(radius=0.05), "small_sphere radius must be in"),
        (lambda d: d["objects"][0].update(size=[0.1, 0.1, 0.1]), "takes 'radius'"),
        (lambda d: d["objects"][0].update(region="nowhere"), "unknown region 'nowhere'"),
        (lambda d: d["objects"][0].update(position=[0.9, 0.0]), "not on the table"),
        (lambda d: d["objects"][0].update(color=[2, 0, 0]), "colour"),
        (lambda d: d["objects"][0].update(mass=-1), "mass"),
        (lambda d: d["objects"].append(dict(d["objects"][0])), "unique"),
        (lambda d: d["regions"][0].update(size=[2.0, 0.1]), "not inside the table"),
        (lambda d: d.update(table={"height": 0.02, "thickness": 0.04}), "thickness"),
        (
            lambda d: d["objects"].append({"name": "b", "kind": "box", "region": "r", "size": [0.1]}),
            "[x, y, z]",
        ),
    ],
)
def test_bad_scene_gives_one_line_error(patch, needle: str) -> None:
    data = _base()
    patch(data)
    with pytest.raises(SceneConfigError) as e:
        scene_from_dict(data, source="bad.toml")
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("scene bad.toml: ")
    assert needle in msg


def test_scene_demonstrator_script_is_checked() -> None:
    data = _base()
    data["demonstrator"] = {"script": "wave", "azimuth_deg": 200}
    assert scene_from_dict(data).demonstrator.script == "wave"
    data["demonstrator"] = {"script": "no_such_demo"}
    with pytest.raises(SceneConfigError, match="demonstrator.script: demo 'no_such_demo': no such file") as e:
        scene_from_dict(data, source="s.toml")
    assert "\n" not in str(e.value)
    data["demonstrator"] = {"script": "grasp_carry_release"}  # names the small_sphere, absent here
    with pytest.raises(SceneConfigError, match="no object 'small_sphere'"):
        scene_from_dict(data)


def test_bad_scene_files(tmp_path) -> None:
    bad = tmp_path / "broken.toml"
    bad.write_text("[table\nheight = 1\n")
    with pytest.raises(SceneConfigError, match="TOML error") as e:
        load_scene(bad)
    assert "\n" not in str(e.value)
    with pytest.raises(SceneConfigError, match="no such file") as e:
        load_scene("no_such_scene")
    assert "\n" not in str(e.value) and "grasp" in str(e.value)
    odd = tmp_path / "odd.toml"
    odd.write_text("[tabel]\nheight = 1\n")
    with pytest.raises(SceneConfigError, match="tabel"):
        load_scene(odd)


def test_object_defaults() -> None:
    assert ObjectConfig(name="s", kind="large_sphere", region="r").sphere_radius == pytest.approx(0.055)
    block = ObjectConfig(name="b", kind="block", size=(0.04,), region="r")
    assert block.extents == (0.04, 0.04, 0.04) and block.half_height == pytest.approx(0.02)
    assert ObjectConfig(name="x", kind="box", region="r").footprint_radius == pytest.approx(
        0.5 * math.hypot(0.05, 0.05)
    )
    with pytest.raises(ValueError):
        ObjectConfig(name="x", kind="box")  # neither region nor position


# ---------------------------------------------------------------------------------------------------------
# placement (pure numpy)


@pytest.mark.parametrize("name", SCENES)
def test_placement_is_deterministic_and_differs_across_seeds(name: str) -> None:
    cfg = load_scene(name)
    a, b = place_objects(cfg, 7), place_objects(cfg, 7)
    assert list(a) == cfg.object_names
    for n in a:
        assert np.array_equal(a[n].position, b[n].position) and np.array_equal(
            a[n].quaternion, b[n].quaternion
        )
    c = place_objects(cfg, 8)
    assert any(not np.allclose(a[n].position, c[n].position) for n in a)
    layouts = {
        tuple(np.round(np.concatenate([p.position for p in place_objects(cfg, s).values()]), 6))
        for s in range(20)
    }
    assert len(layouts) == 20


@pytest.mark.parametrize("name", SCENES)
def test_placement_non_overlapping_on_table_in_region(name: str) -> None:
    cfg = load_scene(name)
    t = cfg.table
    regions = {r.name: r for r in cfg.regions}
    for seed in range(100):
        poses = place_objects(cfg, seed)
        for o in cfg.objects:
            p = poses[o.name]
            local = t.to_local(p.position)
            assert local[2] == pytest.approx(o.half_height + 0.001)
            assert t.contains(local[:2], inset=o.footprint_radius)
            reg = regions[o.region]
            for k in range(2):
                assert abs(local[k] - reg.center[k]) <= reg.size[k] / 2 - o.footprint_radius + 1e-9
            assert np.linalg.norm(p.quaternion) == pytest.approx(1.0)
            for tg in cfg.targets:  # keeps off the target marks
                assert np.linalg.norm(local[:2] - np.array(tg.position)) >= o.footprint_radius + tg.size / 2
        for o1, o2 in itertools.combinations(cfg.objects, 2):
            d = np.linalg.norm(poses[o1.name].position[:2] - poses[o2.name].position[:2])
            assert d >= o1.footprint_radius + o2.footprint_radius + cfg.placement.margin - 1e-9


def test_an_object_placed_alone_is_uniform_over_its_region() -> None:
    """``only``: laid out alone, the small sphere covers its region evenly (the spread in y of a uniform draw over
    the region shrunk by its footprint); laid out after the larger objects (which are then put away) it is crowded
    to one side."""
    cfg = load_scene("grasp")
    t = cfg.table
    reg = next(r for r in cfg.regions if r.name == next(o.region for o in cfg.objects if o.name == "small_sphere"))
    alone = np.array([t.to_local(place_objects(cfg, s, ["small_sphere"])["small_sphere"].position)[:2]
                      for s in range(300)])
    crowded = np.array([t.to_local(place_objects(cfg, s)["small_sphere"].position)[:2] for s in range(300)])
    assert list(place_objects(cfg, 3, ["small_sphere"])) == ["small_sphere"]
    assert np.abs(alone.mean(0) - np.asarray(reg.center)).max() < 0.015
    r = next(o.footprint_radius for o in cfg.objects if o.name == "small_sphere")
    uniform_std = (reg.size[1] - 2 * r) / np.sqrt(12)
    assert abs(alone[:, 1].std() / uniform_std - 1) < 0.15
    assert abs(crowded[:, 1].mean() - reg.center[1]) > 0.03


def test_pinned_objects_and_no_room() -> None:
    data = _base()
    data["objects"].append({"name": "cube", "kind": "block", "position": [0.1, -0.2], "yaw_deg": 90.0})
    cfg = scene_from_dict(data)
    for seed in range(5):
        p = place_objects(cfg, seed)["cube"]
        assert np.allclose(p.position, cfg.table.to_world((0.1, -0.2, 0.0225 + 0.001)))
        assert np.allclose(p.quaternion, [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])
    crowded = _base()
    crowded["regions"][0]["size"] = [0.12, 0.12]
    crowded["objects"] = [{"name": f"b{i}", "kind": "large_sphere", "region": "r"} for i in range(3)]
    with pytest.raises(PlacementError, match="no room"):
        place_objects(scene_from_dict(crowded), 0)


def test_world_geometry() -> None:
    cfg = load_scene("blocks")
    bodies = world_geometry(cfg)
    assert [b.name for b in bodies] == ["table", *cfg.target_names, *cfg.object_names]
    assert all(b.group == "world" for b in bodies)
    table = bodies[0]
    top = table.shapes[0]
    assert top.kind == "box" and top.size == pytest.approx((0.25, 0.50, 0.02))
    assert len(table.shapes) == 5  # top + 4 legs
    block = bodies[-1].shapes[0]
    assert block.kind == "box" and block.size == pytest.approx((0.0225,) * 3)
    grasp = {b.name: b for b in world_geometry(load_scene("grasp"))}
    assert grasp["small_sphere"].shapes[0].kind == "sphere"
    assert grasp["small_sphere"].shapes[0].size == (0.018,)
    assert grasp["small_sphere"].shapes[0].rgba[:3] == (0.9, 0.1, 0.1)


# ---------------------------------------------------------------------------------------------------------
# SAPIEN


def _scene():
    import sapien

    scene = sapien.Scene()
    scene.set_timestep(1 / 240)
    return scene


@pytest.mark.sim
@pytest.mark.parametrize("name", SCENES)
def test_objects_rest_on_the_table_after_settling(name: str) -> None:
    from sim.world import build_world, world_poses

    cfg = load_scene(name)
    world = build_world(_scene(), cfg, seed=3)
    start = {n: world.object_position(n) for n in world.objects}
    world.settle(0.6)
    for o in cfg.objects:
        p = world.object_position(o.name)
        assert p[2] == pytest.approx(cfg.table.height + o.half_height, abs=3e-3), o.name
        assert np.linalg.norm(p[:2] - start[o.name][:2]) < 5e-3, o.name
        assert np.linalg.norm(world.bodies[o.name].get_linear_velocity()) < 0.01
    names, pos, quat = world_poses(world)
    assert names == [b.name for b in world_geometry(cfg)]
    assert pos.shape == (len(names), 3) and quat.shape == (len(names), 4)
    assert np.allclose(pos[0], cfg.table.to_world((0.0, 0.0)))
    for tname, tpos in world.targets.items():
        assert np.allclose(pos[names.index(tname)], tpos)


@pytest.mark.sim
def test_reset_hold_and_release() -> None:
    from sim.world import build_world

    cfg = load_scene("grasp")
    world = build_world(_scene(), cfg, seed=0)
    world.settle(0.2)
    new = world.reset(seed=1)
    assert np.allclose(world.object_position("box"), new["box"].position, atol=1e-5)
    world.settle(0.3)
    # a held (kinematic) object follows its targets and ignores gravity; released it drops and rests
    p0 = world.object_position("large_sphere")
    world.hold("large_sphere")
    assert world.is_held("large_sphere")
    goal = p0 + np.array([0.0, 0.0, 0.10])
    for _ in range(30):
        world.move_held("large_sphere", goal, np.array([1.0, 0.0, 0.0, 0.0]))
        world.scene.step()
    assert np.allclose(world.object_position("large_sphere"), goal, atol=1e-4)
    world.release("large_sphere")
    assert not world.is_held("large_sphere")
    world.settle(0.6)
    p = world.object_position("large_sphere")
    assert p[2] == pytest.approx(cfg.table.height + 0.055, abs=3e-3)
    assert np.linalg.norm(p[:2] - p0[:2]) < 0.01
    assert world.distance_to_surface("large_sphere", p + np.array([0.0, 0.0, 0.075])) == pytest.approx(
        0.02, abs=1e-3
    )
    assert world.half_extent("box", np.array([0.0, 0.0, -1.0])) == pytest.approx(0.04, abs=1e-3)


def test_scene_config_is_frozen() -> None:
    cfg = SceneConfig()
    with pytest.raises(ValueError):
        cfg.name = "x"  # type: ignore[misc]
