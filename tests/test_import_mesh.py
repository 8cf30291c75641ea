"""`beatguard import mesh`: a covering obstacle entry for a cell file, loadable as printed, every
vertex inside the obstacle the cell loader builds; bad input is exit 2 naming the problem."""

from __future__ import annotations

import hashlib
import math
import tomllib

import numpy as np
import pytest
from beatguard import load_cell, world_shapes
from beatguard.service.cli import main
from conftest import DATA

pytestmark = pytest.mark.integration  # imports meshes

trimesh = pytest.importorskip("trimesh", reason="import mesh needs the import extra: pip install 'beatguard[import]'")


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def fixture_mesh(tmp_path_factory):
    """A tilted, shifted box plus a cylinder, in mm, as a binary STL; its vertices in m."""
    folder = tmp_path_factory.mktemp("mesh")
    pose = trimesh.transformations.euler_matrix(0.3, -0.4, 1.2, "sxyz")
    pose[:3, 3] = (600.0, -150.0, 250.0)
    box = trimesh.creation.box(extents=(300.0, 120.0, 80.0), transform=pose)
    post = trimesh.creation.cylinder(radius=40.0, height=400.0, sections=24)
    post.apply_translation((600.0, 100.0, 200.0))
    mesh = trimesh.util.concatenate([box, post])
    path = folder / "fixture.stl"
    mesh.export(path)
    loaded = trimesh.load(path, force="mesh", process=False)
    return path, np.asarray(loaded.vertices, dtype=np.float64) * 0.001


def cell_with(tmp_path, entry: str, angle_unit: str = "deg"):
    text = (
        f'angle_unit = "{angle_unit}"\n[cell]\nname = "fixture-cell"\n[[robots]]\nname = "a"\n'
        f'model = "{DATA / "planar.toml"}"\n\n{entry}'
    )
    path = tmp_path / "cell.toml"
    path.write_text(text)
    return load_cell(path)


@pytest.mark.parametrize("shape", ["box", "sphere"])
@pytest.mark.parametrize("angle_unit", ["deg", "rad"])
def test_the_entry_loads_and_the_loaded_obstacle_holds_every_vertex(capsys, tmp_path, fixture_mesh, shape, angle_unit):
    path, vertices = fixture_mesh
    code, out, err = run(capsys, "import", "mesh", str(path), "--as", shape, "--scale", "0.001", "--angle-unit", angle_unit)
    assert (code, err) == (0, "")
    (obstacle,) = cell_with(tmp_path, out, angle_unit).obstacles
    assert obstacle.name == "fixture" and obstacle.kind.label == shape
    centre = np.asarray(obstacle.xyz)
    if shape == "sphere":
        gap = np.linalg.norm(vertices - centre, axis=1) - obstacle.radius
    else:
        local = (vertices - centre) @ np.asarray(obstacle.rotation).reshape(3, 3)
        gap = np.max(np.abs(local) - np.asarray(obstacle.half_extents), axis=1)
    assert gap.max() <= 0.0
    assert gap.max() > -1e-3  # tight: some vertex on the boundary (within a mm), not a loose shape


@pytest.mark.parametrize("angle_unit", ["deg", "rad"])
def test_a_capsule_entry_loads_and_the_loaded_obstacle_holds_every_vertex(capsys, tmp_path, fixture_mesh, angle_unit):
    path, vertices = fixture_mesh
    code, out, _ = run(capsys, "import", "mesh", str(path), "--as", "capsule", "--scale", "0.001", "--name", "post-1")
    assert code == 0
    (entry,) = tomllib.loads(out)["obstacles"]
    assert (entry["name"], entry["shape"]) == ("post-1", "capsule")
    (obstacle,) = cell_with(tmp_path, out, angle_unit).obstacles  # capsule ends are points in m: no angle
    assert obstacle.name == "post-1" and obstacle.kind.label == "capsule"
    a, b, radius = np.asarray(obstacle.xyz), np.asarray(obstacle.xyz_b), obstacle.radius
    assert (a.tolist(), b.tolist(), radius) == (entry["from"], entry["to"], entry["radius"])
    t = np.clip((vertices - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    gap = np.linalg.norm(vertices - (a + t[:, None] * (b - a)), axis=1) - radius
    assert gap.max() <= 0.0 and gap.max() > -1e-3


def test_a_capsule_obstacle_is_checked_where_it_lies(tmp_path):
    """A capsule obstacle across the planar robot's reach collides with its links at home and is
    clear of them once it is moved away: the loaded shape is the one the detector checks."""
    from beatguard import check

    def status(z: float) -> bool:
        entry = f'[[obstacles]]\nname = "bar"\nshape = "capsule"\nfrom = [0.3, -1.0, {z}]\nto = [0.3, 1.0, {z}]\nradius = 0.05\n'
        cell = cell_with(tmp_path, "[platform]\nenabled = false\n" + entry)
        return check(cell, cell.pose("home")).valid

    assert not status(0.0) and status(5.0)


CAPSULE = {"name": "bar", "shape": "capsule", "from": [0.0, 0.0, 0.0], "to": [1.0, 0.0, 0.0], "radius": 0.1}


def _toml_value(v) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, list):
        return "[" + ", ".join(map(_toml_value, v)) + "]"
    return "nan" if isinstance(v, float) and math.isnan(v) else repr(v)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"from": None}, "obstacles[0].from: required field is missing"),
        ({"to": None}, "obstacles[0].to: required field is missing"),
        ({"radius": None}, "obstacles[0].radius: required field is missing"),
        ({"radius": 0.0}, "obstacles[0].radius: must be > 0"),
        ({"radius": -0.1}, "obstacles[0].radius: must be > 0"),
        ({"radius": math.nan}, "obstacles[0].radius: expected a finite number"),
        ({"from": [0.0, math.nan, 0.0]}, "obstacles[0].from: expected 3 finite numbers"),
        ({"to": [1.0, 0.0]}, "obstacles[0].to: expected 3 finite numbers"),
        ({"xyz": [0.0, 0.0, 0.0]}, "obstacles[0].xyz: a capsule obstacle takes from, to, radius, not `xyz`"),
        ({"size": [1.0, 1.0, 1.0]}, "obstacles[0].size: a capsule obstacle takes from, to, radius, not `size`"),
        ({"shape": "box", "size": [1.0, 1.0, 1.0], "radius": None}, "obstacles[0].from: a box obstacle takes"),
        ({"shape": "cone"}, "obstacles[0].shape: expected one of box, sphere, capsule"),
    ],
)
def test_bad_capsule_obstacles_are_errors_naming_the_field(tmp_path, change, message):
    from beatguard.errors import ModelError

    entry = {k: v for k, v in (CAPSULE | change).items() if v is not None}
    text = "[[obstacles]]\n" + "".join(f"{k} = {_toml_value(v)}\n" for k, v in entry.items())
    with pytest.raises(ModelError) as exc:
        cell_with(tmp_path, text)
    assert message in str(exc.value)


def test_the_comments_carry_the_digest_and_the_fit_report(capsys, tmp_path, fixture_mesh):
    path, vertices = fixture_mesh
    out_file = tmp_path / "entry.toml"
    code, out, err = run(capsys, "import", "mesh", str(path), "--as", "box", "--scale", "0.001", "-o", str(out_file))
    assert code == 0 and out == "" and str(out_file) in err
    text = out_file.read_text()
    assert f"SHA-256 {hashlib.sha256(path.read_bytes()).hexdigest()}" in text
    assert f"{len(vertices)} vertices" in text and "x the convex hull's" in text and "every vertex inside" in text
    hull = trimesh.convex.convex_hull(vertices).volume
    (entry,) = tomllib.loads(text)["obstacles"]
    ratio = math.prod(entry["size"]) / hull
    assert f"= {ratio:.3f} x the convex hull's" in text


def write(tmp_path, name: str, data: bytes | str) -> str:
    path = tmp_path / name
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    return str(path)


def stl(third: str) -> str:
    facet = f"facet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 {third}\nvertex 0 1 0\nendloop\nendfacet\n"
    return f"solid x\n{facet}endsolid x\n"


NAN_STL, GOOD_STL = stl("nan"), stl("0.5")


@pytest.mark.parametrize(
    "make, extra, message",
    [
        (lambda d: str(d / "missing.stl"), [], "missing.stl: no such file"),
        (lambda d: str(d), [], "is a directory, not a mesh file"),
        (lambda d: write(d, "empty.stl", ""), [], "empty.stl: the mesh has no vertices"),
        (lambda d: write(d, "text.stl", "hello\n"), [], "text.stl: the mesh has no vertices"),
        (lambda d: write(d, "nan.stl", NAN_STL), [], "nan.stl: vertex 1 is not finite"),
        (lambda d: write(d, "notes.docx", "words"), [], "notes.docx: not a mesh trimesh can read"),
        (lambda d: write(d, "ok.stl", GOOD_STL), ["--scale", "0"], "--scale: expected a positive number"),
        (lambda d: write(d, "ok.stl", GOOD_STL), ["--scale", "1e999"], "--scale: expected a positive number"),
        (lambda d: write(d, "ok.stl", GOOD_STL), ["--name", "a/b"], "--name: 'a/b' is not an obstacle name"),
        (lambda d: write(d, "ok.stl", GOOD_STL), ["-o", "/nonexistent-folder/x.toml"], "--output: cannot write"),
    ],
)
def test_bad_input_is_exit_2_naming_the_problem(capsys, tmp_path, make, extra, message):
    code, out, err = run(capsys, "import", "mesh", make(tmp_path), "--as", "box", *extra)
    assert code == 2 and out == ""
    assert message in err and "Traceback" not in err and "internal error" not in err


def test_a_flat_mesh_gets_a_box_all_the_same(capsys, tmp_path):
    code, out, _ = run(capsys, "import", "mesh", write(tmp_path, "ok.stl", GOOD_STL), "--as", "box")
    (entry,) = tomllib.loads(out)["obstacles"]
    assert code == 0 and min(entry["size"]) > 0.0  # the loader needs positive edges: 2e-9 m of tolerance


def test_an_unknown_shape_is_exit_2(capsys, fixture_mesh):
    with pytest.raises(SystemExit) as exc:
        main(["import", "mesh", str(fixture_mesh[0]), "--as", "cone"])
    _, err = capsys.readouterr()
    assert exc.value.code == 2 and "--as: invalid choice: 'cone'" in err


# --------------------------------------------------------------------------- meshes in pictures


def test_render_draws_meshes_under_the_shapes_in_their_frames(capsys, tmp_path, fixture_mesh):
    pytest.importorskip("matplotlib", reason="pictures need the viz extra")
    from beatguard import frame_poses
    from beatguard.viz.render import _placed_meshes
    from matplotlib.image import imread

    path, _ = fixture_mesh
    cell = str(DATA / "planar_cell.toml")
    plain, with_mesh = tmp_path / "plain.png", tmp_path / "mesh.png"
    plain_code = main(["render", cell, "--pose", "home", "-o", str(plain), "--views", "top"])  # home collides: 1
    code = main(
        [
            "render",
            cell,
            "--pose",
            "home",
            "-o",
            str(with_mesh),
            "--views",
            "top",
            "--mesh",
            str(path),
            "--mesh",
            f"a/1={path}",
            "--mesh-scale",
            "0.001",
        ]
    )
    assert code == plain_code == 1
    capsys.readouterr()
    a, b = imread(plain), imread(with_mesh)
    assert a.shape == b.shape and np.abs(a - b).max() > 0.1  # the overlays show

    from beatguard import load_cell
    from beatguard.importer.mesh import load_mesh
    from beatguard.viz import MeshOverlay

    loaded = load_cell(cell)
    vertices, faces = load_mesh(path, 0.001)
    q = loaded.pose("home") + 0.3
    ((robot, triangles),) = _placed_meshes(loaded, q, [MeshOverlay("a", 1, vertices, faces)])
    pose = frame_poses(loaded, q)[loaded.frame_index("a", 1)]
    expected = (vertices @ pose[:3, :3].T + pose[:3, 3])[faces]
    assert robot == "a" and np.allclose(triangles, expected, atol=1e-12)


@pytest.mark.parametrize(
    "spec, message",
    [
        ("nobody/1={mesh}", "no robot instance 'nobody'"),
        ("a/9={mesh}", "robot 'a' has frames 0..3"),
        ("a={mesh}", "expected FILE or ROBOT/FRAME=FILE"),
        ("{missing}", "--mesh: {missing}: no such file"),
    ],
)
def test_render_mesh_errors_are_exit_2(capsys, tmp_path, fixture_mesh, spec, message):
    pytest.importorskip("matplotlib", reason="pictures need the viz extra")
    values = {"mesh": fixture_mesh[0], "missing": tmp_path / "none.stl"}
    code = main(
        [
            "render",
            str(DATA / "planar_cell.toml"),
            "--pose",
            "home",
            "-o",
            str(tmp_path / "x.png"),
            "--mesh",
            spec.format(**values),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and message.format(**values) in err and "Traceback" not in err


def test_hull_and_cylinder_entries_cover_the_mesh(tmp_path, capsys):
    """`--as hull` writes at most --max-vertices points whose hull holds every mesh vertex (checked
    here with scipy on the written numbers); the entry loads as a hull obstacle; `--as cylinder`
    gives a cylinder obstacle."""
    from beatguard.importer.mesh import load_vertices
    from scipy.spatial import ConvexHull
    from test_urdf_import import ERD

    mesh = ERD / "ur_description/meshes/ur5/collision/forearm.stl"
    vertices = load_vertices(mesh)
    for limit in (8, 24):
        out = tmp_path / f"hull{limit}.toml"
        assert main(["import", "mesh", str(mesh), "--as", "hull", "--max-vertices", str(limit), "-o", str(out)]) == 0
        entry = tomllib.loads(out.read_text())["obstacles"][0]
        points = np.array(entry["points"])
        assert entry["shape"] == "hull" and 4 <= len(points) <= limit
        eq = ConvexHull(points).equations
        assert (vertices @ eq[:, :3].T + eq[:, 3]).max() <= 1e-9
        cell = tmp_path / f"cell{limit}.toml"
        cell.write_text('[cell]\nname = "h"\n[[robots]]\nname = "arm"\nmodel = "ur5"\nxyz = [2.0, 0.0, 0.0]\n' + out.read_text())
        shapes = {s.name: s for s in world_shapes(load_cell(cell), np.zeros(6))}
        np.testing.assert_allclose(np.array(shapes["obstacle/forearm"].points), points, atol=1e-15)
    assert main(["import", "mesh", str(mesh), "--as", "cylinder"]) == 0
    assert 'shape = "cylinder"' in capsys.readouterr().out
    for bad in (
        ["--as", "hull", "--max-vertices", "3"],
        ["--as", "hull", "--max-vertices", "65"],
        ["--as", "box", "--max-vertices", "8"],
    ):
        assert main(["import", "mesh", str(mesh), *bad]) == 2
        assert "--max-vertices" in capsys.readouterr().err
