"""MoveIt planning scenes into cells (`beatguard import scene`), quaternion poses in cell files,
and the TOML writer the importers use. The scenes are written here by hand in MoveIt's
documented message format (moveit_msgs/PlanningScene, CollisionObject, shape_msgs)."""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest
from beatguard import BadInput, check, load_cell, world_shapes
from beatguard.robots import cell_file, cell_ids
from beatguard.service.cli import main
from beatguard.transforms import quaternion_to_rotation, rotation_to_quaternion, rpy_to_rotation

pytest.importorskip("scipy", reason="hulls of meshes and cones need scipy (import extra, part of the test extras)")
yaml = pytest.importorskip("yaml", reason="YAML scenes need PyYAML (import extra, part of the test extras)")

from beatguard.importer.scene import CONE_SIDES, scene_obstacles  # noqa: E402
from beatguard.importer.tomltext import dumps  # noqa: E402

Q_Z90 = {"x": 0.0, "y": 0.0, "z": math.sqrt(0.5), "w": math.sqrt(0.5)}
IDENTITY = {"x": 0, "y": 0, "z": 0, "w": 1}
Z45 = {"x": 0.0, "y": 0.0, "z": math.sin(math.pi / 8), "w": math.cos(math.pi / 8)}


def pose(x=0.0, y=0.0, z=0.0, q=None):
    return {"position": {"x": x, "y": y, "z": z}, "orientation": q or IDENTITY}


def scene() -> dict:
    """A PlanningScene with every kind of world object beatguard takes, and the ones it cannot."""
    return {
        "name": "shelf",
        "fixed_frame_transforms": [
            {
                "header": {"frame_id": "world"},
                "child_frame_id": "table_frame",
                "transform": {"translation": {"x": 0.5, "y": 0.0, "z": 0.0}, "rotation": Q_Z90},
            },
            {
                "header": {"frame_id": "/table_frame"},
                "child_frame_id": "shelf_frame",
                "transform": {"translation": {"x": 0.0, "y": 0.2, "z": 0.3}, "rotation": IDENTITY},
            },
        ],
        "world": {
            "collision_objects": [
                {
                    "header": {"frame_id": "world"},
                    "id": "table",
                    "pose": pose(0.6, 0.0, -0.1),
                    "primitives": [{"type": 1, "dimensions": [0.8, 1.2, 0.05]}],
                    "primitive_poses": [pose()],
                    "operation": 0,
                },
                {
                    "header": {"frame_id": "/table_frame"},
                    "id": "can",
                    "pose": pose(0.1, 0.0, 0.0, Q_Z90),
                    "primitives": [{"type": "cylinder", "dimensions": [0.12, 0.033]}, {"type": 2, "dimensions": [0.02]}],
                    "primitive_poses": [pose(0.0, 0.0, 0.06), pose(0.0, 0.0, 0.14)],
                },
                {
                    "header": {"frame_id": "shelf_frame"},
                    "id": "board",
                    "primitives": [{"type": 1, "dimensions": [0.3, 0.4, 0.02]}],
                    "primitive_poses": [pose(0.0, 0.0, 0.0, Z45)],
                },
                {
                    "header": {"frame_id": "world"},
                    "id": "funnel",
                    "primitives": [{"type": 4, "dimensions": [0.1, 0.05]}],
                    "primitive_poses": [pose(0.3, 0.4, 0.05, {"x": 0.3826834, "y": 0.0, "z": 0.0, "w": 0.9238795})],
                },
                {
                    "header": {"frame_id": "world"},
                    "id": "wedge",
                    "meshes": [
                        {
                            "vertices": [
                                {"x": 0, "y": 0, "z": 0},
                                {"x": 0.1, "y": 0, "z": 0},
                                {"x": 0, "y": 0.1, "z": 0},
                                {"x": 0, "y": 0, "z": 0.1},
                                {"x": 0.02, "y": 0.02, "z": 0.02},
                            ],
                            "triangles": [{"vertex_indices": [0, 1, 2]}],
                        }
                    ],
                    "mesh_poses": [pose(-0.4, 0.3, 0.0)],
                },
                {"header": {"frame_id": "world"}, "id": "floor", "planes": [{"coef": [0, 0, 1, 0]}], "plane_poses": [pose()]},
                {
                    "header": {"frame_id": "camera_link"},
                    "id": "ghost",
                    "primitives": [{"type": 1, "dimensions": [0.1, 0.1, 0.1]}],
                    "primitive_poses": [pose()],
                },
                {"header": {"frame_id": "world"}, "id": "gone", "operation": 1},
            ],
            "octomap": {"header": {"frame_id": "world"}, "octomap": {"id": "OcTree", "resolution": 0.02, "data": [1, 2, 3]}},
        },
        "robot_state": {"attached_collision_objects": [{"link_name": "panda_hand", "object": {"id": "grasped"}}]},
    }


def by_name(imported) -> dict:
    return {o["name"]: o for o in imported.obstacles}


def test_every_solid_of_the_scene_becomes_an_obstacle_with_its_name():
    imported = scene_obstacles(scene())
    assert sorted(by_name(imported)) == ["board", "can.0", "can.1", "funnel", "table", "wedge"]
    shapes = {o["name"]: o["shape"] for o in imported.obstacles}
    assert shapes == {"table": "box", "can.0": "cylinder", "can.1": "sphere", "board": "box", "funnel": "hull", "wedge": "hull"}


def test_object_and_primitive_poses_compose_through_the_fixed_frames():
    o = by_name(scene_obstacles(scene()))
    # can: table_frame (x 0.5, turned 90 deg about z) x object pose (0.1, 0, 0, turned 90) x primitive (0, 0, 0.06)
    assert np.allclose(o["can.0"]["from"], [0.5, 0.1, 0.0], atol=1e-12)
    assert np.allclose(o["can.0"]["to"], [0.5, 0.1, 0.12], atol=1e-12)
    assert o["can.0"]["radius"] == 0.033
    assert np.allclose(o["can.1"]["xyz"], [0.5, 0.1, 0.14], atol=1e-12)
    # board: shelf_frame is table_frame x (0, 0.2, 0.3): the world point (0.5 - 0.2, 0, 0.3); turned 90 + 45 deg about z
    assert np.allclose(o["board"]["xyz"], [0.3, 0.0, 0.3], atol=1e-12)
    r = quaternion_to_rotation(o["board"]["quat"])
    assert np.allclose(r, rpy_to_rotation([0.0, 0.0, math.radians(135.0)]), atol=1e-12)
    assert o["board"]["size"] == [0.3, 0.4, 0.02]


def test_the_cone_and_the_mesh_hulls_cover_their_solids():
    o = by_name(scene_obstacles(scene()))
    funnel = o["funnel"]
    assert len(funnel["points"]) == CONE_SIDES + 1
    local = np.array(funnel["points"])
    from scipy.spatial import ConvexHull

    planes = ConvexHull(local).equations
    rng = np.random.default_rng(3)
    # points of the cone's surface (h 0.1, r 0.05, apex up, centred): every one inside the hull
    t = rng.uniform(0, 1, 20000)
    a = rng.uniform(0, 2 * math.pi, 20000)
    z = -0.05 + 0.1 * t
    rr = 0.05 * (1 - t)
    surface = np.column_stack([rr * np.cos(a), rr * np.sin(a), z])
    assert (surface @ planes[:, :3].T + planes[:, 3]).max() <= 1e-12
    wedge = o["wedge"]
    world = np.array(wedge["points"]) + wedge["xyz"]
    vertices = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1], [0.02, 0.02, 0.02]]) + [-0.4, 0.3, 0.0]
    hull = ConvexHull(world).equations
    assert (vertices @ hull[:, :3].T + hull[:, 3]).max() <= 1e-12
    assert len(wedge["points"]) == 4  # the inner vertex is not a hull vertex


def test_what_a_cell_cannot_take_is_reported_not_dropped():
    imported = scene_obstacles(scene())
    text = "\n".join(imported.skipped)
    assert len(imported.skipped) == 5
    for what in ("'floor'", "plane", "'ghost'", "camera_link", "'gone'", "REMOVE", "octomap", "'grasped'", "load"):
        assert what in text, what
    with_camera = scene()
    with_camera["fixed_frame_transforms"].append(
        {"header": {"frame_id": "world"}, "child_frame_id": "camera_link", "transform": {"translation": {"x": 1.0}}}
    )
    assert "ghost" in by_name(scene_obstacles(with_camera))


def test_names_that_are_not_beatguard_names_are_renamed_and_noted():
    objects = [
        {"id": "Can 1", "primitives": [{"type": 2, "dimensions": [0.1]}], "primitive_poses": [pose()]},
        {"id": "Can_1", "primitives": [{"type": 2, "dimensions": [0.1]}], "primitive_poses": [pose(1.0)]},
    ]
    imported = scene_obstacles(objects)  # a bare list of CollisionObjects
    assert [o["name"] for o in imported.obstacles] == ["Can_1", "Can_1_2"]
    assert any("'Can 1'" in n for n in imported.notes) and any("Can_1_2" in n for n in imported.notes)


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        (
            lambda s: s["world"]["collision_objects"][0]["primitives"][0].update(dimensions=[0.8, -1.2, 0.05]),
            "world.collision_objects[0].primitives[0].dimensions[1]",
            "> 0",
        ),
        (
            lambda s: s["world"]["collision_objects"][0]["primitives"][0].update(dimensions=[0.8, float("nan"), 0.05]),
            "world.collision_objects[0].primitives[0].dimensions[1]",
            "finite",
        ),
        (
            lambda s: s["world"]["collision_objects"][0]["primitives"][0].update(type=9),
            "world.collision_objects[0].primitives[0].type",
            "BOX (1)",
        ),
        (
            lambda s: s["world"]["collision_objects"][0]["primitives"][0].update(dimensions=[0.8]),
            "world.collision_objects[0].primitives[0].dimensions",
            "3 dimension",
        ),
        (
            lambda s: s["world"]["collision_objects"][1]["primitive_poses"].pop(),
            "world.collision_objects[1].primitive_poses",
            "1 poses for 2 primitives",
        ),
        (
            lambda s: s["world"]["collision_objects"][0]["pose"]["position"].update(x="0.6"),
            "world.collision_objects[0].pose.position.x",
            "number",
        ),
        (lambda s: s["world"]["collision_objects"][0].update(operation=7), "world.collision_objects[0].operation", "ADD (0)"),
        (lambda s: s["world"]["collision_objects"][0].pop("id"), "world.collision_objects[0].id", "id"),
    ],
)
def test_malformed_scenes_are_refused_naming_the_field(change, field, words):
    bad = scene()
    change(bad)
    with pytest.raises(BadInput) as err:
        scene_obstacles(bad)
    assert err.value.field == field
    assert words in str(err.value)


def _write_scene(tmp_path, data, form):
    path = tmp_path / f"scene.{form}"
    path.write_text(json.dumps(data) if form == "json" else yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("form", ["yaml", "json"])
def test_the_command_writes_a_cell_that_loads_with_every_object(tmp_path, capsys, form):
    path = _write_scene(tmp_path, scene(), form)
    out = tmp_path / "sub" / "shelf-cell.toml"
    out.parent.mkdir()
    assert main(["import", "scene", str(path), "--cell", "sr5a", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert err.count("not taken:") == 5 and "'floor'" in err
    cell = load_cell(out)
    assert cell.name == "shelf-cell"
    base = load_cell("sr5a")
    assert cell.margin == base.margin
    assert [n for n in cell.shape_names if not n.startswith("obstacle/")] == list(base.shape_names)
    names = [n for n in cell.shape_names if n.startswith("obstacle/")]
    assert names == [f"obstacle/{n}" for n in ("table", "can.0", "can.1", "board", "funnel", "wedge")]
    shapes = {s.name: s for s in world_shapes(cell, cell.home)}
    board = shapes["obstacle/board"]
    assert np.allclose(board.center, [0.3, 0.0, 0.3], atol=1e-12)
    assert np.allclose(np.array(board.axes).T, rpy_to_rotation([0, 0, math.radians(135.0)]), atol=1e-12)
    assert np.allclose(shapes["obstacle/can.0"].a, [0.5, 0.1, 0.0], atol=1e-12)
    assert check(cell, cell.home).status.name in ("VALID", "COLLISION")  # it checks
    text = out.read_text()
    assert text.startswith("# beatguard import scene") and "# not taken:" in text


def test_a_cell_file_with_relative_robot_files_is_rebased_to_the_new_folder(tmp_path):
    robots = tmp_path / "robots"
    robots.mkdir()
    (robots / "arm.toml").write_text((cell_file("sr5a").parent.parent / "sr5a.toml").read_text())
    base = tmp_path / "cells" / "base.toml"
    base.parent.mkdir()
    base.write_text('[cell]\nname = "base"\n[[robots]]\nname = "arm"\nmodel = "../robots/arm.toml"\n')
    path = _write_scene(
        tmp_path,
        {
            "collision_objects": [
                {
                    "id": "box",
                    "primitives": [{"type": 1, "dimensions": [0.1, 0.1, 0.1]}],
                    "primitive_poses": [pose(1.0, 1.0, 0.5)],
                }
            ]
        },
        "yaml",
    )
    out = tmp_path / "elsewhere" / "deep" / "new.toml"
    out.parent.mkdir(parents=True)
    assert main(["import", "scene", str(path), "--cell", str(base), "-o", str(out)]) == 0
    cell = load_cell(out)
    assert "obstacle/box" in cell.shape_names and cell.robots[0].robot.n_joints == 6


def test_the_command_refuses_a_name_clash_and_a_bad_scene_file_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "new.toml"
    clash = _write_scene(
        tmp_path, [{"id": "fixture", "primitives": [{"type": 2, "dimensions": [0.1]}], "primitive_poses": [pose(2.0)]}], "json"
    )
    base = tmp_path / "base.toml"
    base.write_text(
        '[cell]\nname = "base"\n[[robots]]\nname = "arm"\nmodel = "sr5a"\n[[obstacles]]\nname = "fixture"\n'
        'shape = "sphere"\nxyz = [3.0, 0.0, 0.0]\nradius = 0.1\n'
    )
    assert main(["import", "scene", str(clash), "--cell", str(base), "-o", str(out)]) == 2
    assert "'fixture'" in capsys.readouterr().err and not out.exists()
    broken = tmp_path / "broken.yaml"
    broken.write_bytes(b"world: {collision_objects: [\xff]}\n")
    assert main(["import", "scene", str(broken), "--cell", "sr5a", "-o", str(out)]) == 2
    assert "not UTF-8" in capsys.readouterr().err and not out.exists()
    broken.write_text("world: {collision_objects: [\n")
    assert main(["import", "scene", str(broken), "--cell", "sr5a", "-o", str(out)]) == 2
    assert "not YAML" in capsys.readouterr().err and not out.exists()


# ---------------------------------------------------------------------------------------------
# Quaternion poses in cell files


def _cell_text(rotation: str, load_rotation: str, base_rotation: str) -> str:
    return f"""angle_unit = "deg"
[cell]
name = "q"
[[robots]]
name = "arm"
model = "ur5"
xyz = [0.1, 0.2, 0.0]
{base_rotation}
[[loads]]
name = "tool"
robot = "arm"
shape = "box"
size = [0.1, 0.05, 0.2]
xyz = [0.0, 0.0, 0.1]
{load_rotation}
[[obstacles]]
name = "block"
shape = "box"
xyz = [0.5, 0.3, 0.2]
size = [0.2, 0.1, 0.3]
{rotation}
[[obstacles]]
name = "bracket"
shape = "hull"
xyz = [-0.4, 0.2, 0.1]
points = [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]]
{rotation}
"""


def _quat_line(rpy_deg) -> str:
    q = rotation_to_quaternion(rpy_to_rotation(np.radians(rpy_deg)))
    return f"quat = [{', '.join(repr(float(v)) for v in q)}]"


def test_quaternion_and_rpy_poses_agree_to_1e_12(tmp_path):
    obstacle, load, base = [20.0, -35.0, 110.0], [90.0, 0.0, -45.0], [0.0, 0.0, 30.0]
    rpy_file, quat_file = tmp_path / "rpy.toml", tmp_path / "quat.toml"
    line = "rpy = [{}]".format
    rpy_file.write_text(
        _cell_text(line(", ".join(map(str, obstacle))), line(", ".join(map(str, load))), line(", ".join(map(str, base))))
    )
    quat_file.write_text(_cell_text(_quat_line(obstacle), _quat_line(load), _quat_line(base)))
    a, b = load_cell(rpy_file), load_cell(quat_file)
    rng = np.random.default_rng(7)
    for q in [a.home, *rng.uniform(a.lower, a.upper, (20, a.n_joints))]:
        for sa, sb in zip(world_shapes(a, q), world_shapes(b, q), strict=True):
            for key, va in sa.as_dict().items():
                vb = sb.as_dict()[key]
                if isinstance(va, str):
                    assert va == vb
                else:
                    assert np.allclose(va, vb, rtol=0, atol=1e-12), (sa.name, key)


def test_a_quaternion_is_normalised_and_a_zero_or_doubled_rotation_is_refused(tmp_path):
    path = tmp_path / "q.toml"
    scaled = rotation_to_quaternion(rpy_to_rotation(np.radians([20.0, -35.0, 110.0]))) * 3.0
    path.write_text(_cell_text(f"quat = [{', '.join(map(repr, map(float, scaled)))}]", "", ""))
    unit = tmp_path / "unit.toml"
    unit.write_text(_cell_text(_quat_line([20.0, -35.0, 110.0]), "", ""))
    sa = {s.name: s for s in world_shapes(load_cell(path), load_cell(path).home)}["obstacle/block"]
    sb = {s.name: s for s in world_shapes(load_cell(unit), load_cell(unit).home)}["obstacle/block"]
    assert np.allclose(sa.axes, sb.axes, atol=1e-12)
    for rotation, words in [
        ("quat = [0.0, 0.0, 0.0, 0.0]", "zero quaternion"),
        ("quat = [0.0, 0.0, 1.0]", "4 finite"),
        ("quat = [0.0, 0.0, nan, 1.0]", "4 finite"),
        ("quat = [0.0, 0.0, 0.0, 1.0]\nrpy = [0.0, 0.0, 0.0]", "not both"),
    ]:
        path.write_text(_cell_text(rotation, "", ""))
        with pytest.raises(BadInput) as err:
            load_cell(path)
        assert err.value.field == "obstacles[0].quat" and words in str(err.value), (rotation, str(err.value))


def test_quaternions_convert_both_ways():
    rng = np.random.default_rng(11)
    for rpy in rng.uniform(-math.pi, math.pi, (500, 3)):
        r = rpy_to_rotation(rpy)
        q = rotation_to_quaternion(r)
        assert abs(np.linalg.norm(q) - 1.0) < 1e-15 and q[3] >= 0.0
        assert np.allclose(quaternion_to_rotation(q), r, rtol=0, atol=1e-14)
    for bad in ([0, 0, 0, 0], [float("inf"), 0, 0, 1], [float("nan"), 0, 0, 1]):
        with pytest.raises(ValueError):
            quaternion_to_rotation(bad)


# ---------------------------------------------------------------------------------------------
# The TOML writer


@pytest.mark.parametrize("cell_id", cell_ids())
def test_the_toml_writer_round_trips_every_built_in_cell_file(cell_id):
    data = tomllib.loads(cell_file(cell_id).read_text())
    assert tomllib.loads(dumps(data, header="made\nby a test")) == data


def test_the_toml_writer_round_trips_awkward_values():
    data = {
        "a": 'quote " backslash \\ tab \t newline \n unicode é ✓',
        "n": [float("inf"), -float("inf"), 1e-300, -0.0, 3],
        "odd key": True,
        "t": {"inner": {"x": [[1, 2], [3, 4]]}, "rows": [{"k": 1}, {"k": 2, "sub": {"v": "w"}}]},
        "mixed": [{"a": 1}, 2],
    }
    back = tomllib.loads(dumps(data))
    assert back == data
