"""Link covers (what each link shape was fitted to): `beatguard import urdf` records them, the
robot loader keeps them as metadata (bad entries name the field), and `render --meshes` draws
them under the shapes, each exactly where `frame_poses` places its frame."""

from __future__ import annotations

import argparse
import math
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from beatguard import BadInput, frame_poses, load_cell, load_robot
from beatguard.service.cli import main
from beatguard.transforms import rpy_to_rotation
from conftest import DATA, robot_data_share

pytestmark = pytest.mark.integration  # imports URDF robots' meshes

trimesh = pytest.importorskip("trimesh", reason="covers are written by import urdf: the import extra (yourdfpy, trimesh)")
pytest.importorskip("yourdfpy", reason="import urdf needs the import extra (yourdfpy, trimesh)")
pytest.importorskip("matplotlib", reason="pictures need the viz extra")
from beatguard.viz import cover_overlays  # noqa: E402
from beatguard.viz.render import _placed_meshes  # noqa: E402
from matplotlib.image import imread  # noqa: E402

SHARE = robot_data_share()
UR5 = SHARE / "example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _urdf_collisions(urdf: Path) -> dict[str, list[tuple[str, object, np.ndarray]]]:
    """link -> [(kind, mesh path or size, origin 4x4)] read straight from the URDF (ElementTree)."""
    out = {}
    for link in ET.parse(urdf).getroot().iter("link"):
        items = []
        for c in link.iter("collision"):
            o = c.find("origin")
            m = np.eye(4)
            if o is not None:
                m[:3, :3] = rpy_to_rotation([float(v) for v in o.get("rpy", "0 0 0").split()])
                m[:3, 3] = [float(v) for v in o.get("xyz", "0 0 0").split()]
            g = c.find("geometry")[0]
            if g.tag == "mesh":
                name = g.get("filename")
                path = SHARE / name[len("package://") :] if name.startswith("package://") else urdf.parent / name
                items.append(("mesh", str(path), m))
            else:
                items.append((g.tag, g.attrib, m))
        if items:
            out[link.get("name")] = items
    return out


@pytest.fixture(scope="module")
def ur5(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("ur5") / "ur5.toml"
    srdf = UR5.parent.parent / "srdf" / "ur5.srdf"  # its allowed pairs make the home pose valid
    assert (
        main(["import", "urdf", str(UR5), "--srdf", str(srdf), "--package-dir", str(SHARE), "--flange", "tool0", "-o", str(path)])
        == 0
    )
    return path


def _cell(folder: Path, robots: dict[str, Path]) -> Path:
    text = '[cell]\nname = "covers"\n[platform]\nenabled = false\n'
    for i, (name, model) in enumerate(robots.items()):
        text += f'[[robots]]\nname = "{name}"\nmodel = "{model}"\nxyz = [{1.2 * i}, 0.3, 0.0]\nrpy = [0.0, 0.0, {40 * i}]\n'
    path = folder / "cell.toml"
    path.write_text(text)
    return path


# --------------------------------------------------------------------------- writing and loading


def test_import_urdf_writes_the_covers_of_every_link(ur5):
    expected = _urdf_collisions(UR5)
    links = {entry["name"]: entry for entry in tomllib.loads(ur5.read_text())["links"]}
    assert set(links) == set(expected) and len(links) == 8  # every UR5 link with collision geometry
    for name, items in expected.items():
        covers = links[name]["covers"]
        assert len(covers) == len(items), name
        for cover, (kind, what, origin) in zip(covers, items):
            assert np.allclose(cover["xyz"], origin[:3, 3], atol=1e-12)
            assert np.allclose(rpy_to_rotation(cover["rpy"]), origin[:3, :3], atol=1e-12)
            if kind == "mesh":
                assert Path(cover["mesh"]).is_absolute() and Path(cover["mesh"]) == Path(what), name  # not under the output
                assert cover["scale"] == [1.0, 1.0, 1.0]
            else:
                assert kind == "box" and cover["box"] == [float(v) for v in what["size"].split()]


def test_the_loader_keeps_the_covers_on_the_robot(ur5):
    robot = load_robot(ur5)
    expected = _urdf_collisions(UR5)
    assert [name for name, _ in robot.covers] == list(robot.link_names) == list(expected)
    for name, covers in robot.covers:
        frame, fold = robot.frame(name)
        for cover, (kind, what, origin) in zip(covers, expected[name], strict=True):
            assert cover.kind == kind and cover.frame == frame
            assert np.allclose(cover.origin.matrix(), fold.matrix() @ origin, atol=1e-12)  # folded into the moving frame
            if kind == "mesh":
                assert cover.mesh == what and cover.scale == (1.0, 1.0, 1.0)
    ee_frame, ee_fold = robot.frame("ee_link")
    assert ee_frame == robot.frame("wrist_3_link")[0] and not np.allclose(ee_fold.matrix(), np.eye(4))  # behind a fixed joint


def _tiny_urdf(folder: Path) -> Path:
    """Two links: a scaled mesh (a relative file name) with a cylinder, then a box and a sphere, all at turned origins."""
    (folder / "meshes").mkdir(parents=True)
    trimesh.creation.box(extents=(200.0, 100.0, 50.0)).export(folder / "meshes" / "part.stl")
    text = """<robot name="tiny">
  <link name="base"><collision><origin xyz="0.1 0 0.05" rpy="0.3 -0.2 1.1"/>
    <geometry><mesh filename="meshes/part.stl" scale="0.001 0.002 0.001"/></geometry></collision>
    <collision><origin xyz="0 0.2 0" rpy="1.5707963 0 0"/><geometry><cylinder radius="0.04" length="0.3"/></geometry>
    </collision></link>
  <link name="arm"><collision><origin xyz="0.3 0 0" rpy="0 0.4 0"/><geometry><box size="0.5 0.06 0.04"/></geometry>
    </collision>
    <collision><origin xyz="0.55 0 0.01"/><geometry><sphere radius="0.05"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><origin xyz="0 0 0.2" rpy="0 0 0.5"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="2" effort="1"/></joint>
</robot>
"""
    path = folder / "tiny.urdf"
    path.write_text(text)
    return path


def test_mesh_paths_under_the_output_folder_are_relative_and_load_absolute(capsys, tmp_path):
    urdf = _tiny_urdf(tmp_path / "robot")
    inside, outside = tmp_path / "robot" / "tiny.toml", tmp_path / "elsewhere" / "tiny.toml"
    outside.parent.mkdir()
    for output in (inside, outside):
        code, _, err = run(capsys, "import", "urdf", urdf, "-o", output)
        assert code == 0, err
    near = tomllib.loads(inside.read_text())["links"][0]["covers"]
    far = tomllib.loads(outside.read_text())["links"][0]["covers"]
    mesh_file = tmp_path / "robot" / "meshes" / "part.stl"
    assert near[0]["mesh"] == "meshes/part.stl" and Path(far[0]["mesh"]) == mesh_file
    assert near[0]["scale"] == [0.001, 0.002, 0.001] and near[1]["cylinder"] == [0.04, 0.3]
    arm = tomllib.loads(inside.read_text())["links"][1]["covers"]
    assert arm[0]["box"] == [0.5, 0.06, 0.04] and arm[1]["sphere"] == 0.05
    for output in (inside, outside):  # both load to the same file
        assert Path(load_robot(output).covers[0][1][0].mesh) == mesh_file


def test_cover_primitives_are_drawn_on_their_surfaces(capsys, tmp_path):
    urdf = _tiny_urdf(tmp_path / "robot")
    robot_file = tmp_path / "robot" / "tiny.toml"
    assert run(capsys, "import", "urdf", urdf, "-o", robot_file)[0] == 0
    cell = load_cell(_cell(tmp_path, {"t": robot_file}))
    overlays, notes = cover_overlays(cell)
    assert notes == () and len(overlays) == 4
    covers = [c for _, cs in cell.robots[0].robot.covers for c in cs]
    part = trimesh.load(tmp_path / "robot" / "meshes" / "part.stl", force="mesh", process=False)
    for overlay, cover in zip(overlays, covers, strict=True):
        m = cover.origin.matrix()
        local = (overlay.vertices - m[:3, 3]) @ m[:3, :3]  # back in the cover's own frame
        if cover.kind == "mesh":
            assert np.allclose(local, np.asarray(part.vertices) * [0.001, 0.002, 0.001], atol=1e-12)
        elif cover.kind == "cylinder":
            assert np.allclose(np.linalg.norm(local[:, :2], axis=1)[:-2], 0.04) and np.allclose(np.abs(local[:, 2]), 0.15)
        elif cover.kind == "sphere":
            assert np.allclose(np.linalg.norm(local, axis=1), 0.05)
        else:
            assert np.allclose(np.abs(local), [0.25, 0.03, 0.02])
        assert overlay.faces.min() >= 0 and overlay.faces.max() == len(overlay.vertices) - 1


def _planar_with(tmp_path: Path, covers: str) -> Path:
    """tests/data/planar.toml with `covers` added to link L2 (a capsule from frame 1 to frame 2)."""
    text = (DATA / "planar.toml").read_text()
    marker = 'name = "L2"\nshape = "capsule"\n'
    assert marker in text
    path = tmp_path / "planar.toml"
    path.write_text(text.replace(marker, marker + f"covers = {covers}\n"))
    return path


def test_covers_of_a_dh_robot_default_to_the_capsules_first_frame_in_the_files_angle_unit(tmp_path):
    robot = load_robot(
        _planar_with(
            tmp_path, "[{ box = [0.4, 0.1, 0.1], xyz = [0.25, 0.0, 0.0], rpy = [0.0, 0.0, 30.0] }, { sphere = 0.06, frame = 2 }]"
        )
    )
    ((name, (box, sphere)),) = robot.covers
    assert name == "L2" and (box.kind, box.frame, box.size) == ("box", 1, (0.4, 0.1, 0.1))
    assert np.allclose(box.origin.matrix()[:3, :3], rpy_to_rotation([0.0, 0.0, math.radians(30.0)]))
    assert (sphere.kind, sphere.frame, sphere.size) == ("sphere", 2, (0.06,))


@pytest.mark.parametrize(
    "covers, field, message",
    [
        ('"base.stl"', "links[1].covers", "expected a list of tables"),
        ("[{ }]", "links[1].covers[0]", "expected exactly one of mesh, box, cylinder, sphere, got none"),
        ('[{ mesh = "a.stl", box = [1, 1, 1] }]', "links[1].covers[0]", "got mesh, box"),
        ('[{ mesh = "a.stl", colour = "red" }]', "links[1].covers[0]", "unknown field(s) colour"),
        ('[{ mesh = "" }]', "links[1].covers[0].mesh", "expected a mesh file name"),
        ("[{ mesh = 3 }]", "links[1].covers[0].mesh", "expected a string"),
        ('[{ mesh = "a.stl", scale = [1, 0, 1] }]', "links[1].covers[0].scale", "every entry must be non-zero"),
        ('[{ mesh = "a.stl", scale = 0.001 }]', "links[1].covers[0].scale", "expected 3 finite numbers"),
        ("[{ box = [0.1, 0.1] }]", "links[1].covers[0].box", "expected 3 finite numbers"),
        ("[{ box = [0.1, -0.1, 0.1] }]", "links[1].covers[0].box", "every entry must be > 0"),
        ("[{ box = [0.1, 0.1, 0.1], scale = [1, 1, 1] }]", "links[1].covers[0].scale", "only a mesh has a scale"),
        ("[{ cylinder = [0.1] }]", "links[1].covers[0].cylinder", "expected 2 finite numbers"),
        ('[{ sphere = "big" }]', "links[1].covers[0].sphere", "expected a number"),
        ("[{ sphere = 0.1, xyz = [0, nan, 0] }]", "links[1].covers[0].xyz", "expected 3 finite numbers"),
        ("[{ sphere = 0.1, frame = 7 }]", "links[1].covers[0].frame", "frame 7 does not exist"),
    ],
)
def test_bad_covers_are_errors_naming_the_field(capsys, tmp_path, covers, field, message):
    path = _planar_with(tmp_path, covers)
    with pytest.raises(BadInput) as exc:
        load_robot(path)
    assert f"{field}: " in str(exc.value) and message in str(exc.value)
    cell = tmp_path / "cell.toml"
    cell.write_text(f'[cell]\n[[robots]]\nname = "a"\nmodel = "{path}"\n')
    code, out, err = run(capsys, "check", cell, "--pose", "home")  # the CLI: exit 2 naming the field, no traceback
    assert code == 2 and f"{field}: " in err and "Traceback" not in err


# --------------------------------------------------------------------------- pictures


def test_render_meshes_changes_the_picture_and_places_every_cover_where_frame_poses_says(capsys, tmp_path, ur5):
    cell_file = _cell(tmp_path, {"a": ur5, "b": ur5})
    plain, meshed = tmp_path / "plain.png", tmp_path / "meshes.png"
    q = "0.3,-1.1,1.4,-0.6,1.2,0.4,-0.5,-1.6,1.0,0.2,-0.9,1.1"
    code_plain, _, _ = run(capsys, "render", cell_file, "--q", q, "-o", plain, "--views", "iso")
    code, out, err = run(capsys, "render", cell_file, "--q", q, "-o", meshed, "--views", "iso", "--meshes")
    assert code == code_plain and code in (0, 1) and err == "" and str(meshed) in out  # the same verdict
    a, b = imread(plain), imread(meshed)
    assert a.shape == b.shape and np.abs(a - b).max() > 0.1  # the meshes show

    cell = load_cell(cell_file)
    state = np.array([float(v) for v in q.split(",")])
    overlays, notes = cover_overlays(cell)
    assert notes == () and len(overlays) == 16  # 8 links with one cover each, two instances
    placed = _placed_meshes(cell, state, overlays)
    poses = frame_poses(cell, state)
    expected = _urdf_collisions(UR5)
    k = 0
    for instance in cell.robots:
        for link, (_cover,) in instance.robot.covers:  # one cover per UR5 link
            frame, fold = instance.robot.frame(link)
            (kind, what, origin), world = expected[link][0], poses[cell.frame_index(instance.name, frame)]
            if kind == "mesh":
                loaded = trimesh.load(what, force="mesh", process=False)  # straight from the URDF's file
                vertices, faces = np.asarray(loaded.vertices, dtype=np.float64), np.asarray(loaded.faces)
            else:
                corners = np.array([[i, j, s] for i in (-1, 1) for j in (-1, 1) for s in (-1, 1)], dtype=float)
                vertices, faces = corners * 0.5 * np.array([float(v) for v in what["size"].split()]), overlays[k].faces
            m = world @ fold.matrix() @ origin
            robot, triangles = placed[k]
            if len(faces) > 3000:  # the picture thins big meshes evenly; compare the triangles it keeps
                faces = faces[np.linspace(0, len(faces) - 1, 3000).astype(np.int64)]
            assert robot == instance.name
            assert np.allclose(triangles, (vertices @ m[:3, :3].T + m[:3, 3])[faces], atol=1e-12), (instance.name, link)
            k += 1


def test_a_missing_mesh_is_exit_2_naming_the_link_and_the_file_unless_only_available_meshes_are_asked_for(capsys, tmp_path, ur5):
    missing = tmp_path / "gone" / "upperarm.stl"
    text = ur5.read_text()
    upperarm = next(c.mesh for name, (c,) in load_robot(ur5).covers if name == "upper_arm_link")
    assert text.count(f'"{upperarm}"') == 1
    broken = tmp_path / "ur5-broken.toml"
    broken.write_text(text.replace(f'"{upperarm}"', f'"{missing}"'))
    cell_file = _cell(tmp_path, {"a": broken})
    picture = tmp_path / "x.png"
    code, out, err = run(capsys, "render", cell_file, "--pose", "home", "-o", picture, "--meshes")
    assert code == 2 and out == "" and not picture.exists()
    assert "a/upper_arm_link covers[0]: mesh file not found" in err and str(missing) in err and "Traceback" not in err

    code_plain = run(capsys, "render", cell_file, "--pose", "home", "-o", tmp_path / "plain.png")[0]
    code, out, err = run(capsys, "render", cell_file, "--pose", "home", "-o", picture, "--available-meshes")
    assert code == code_plain and code in (0, 1) and picture.exists() and str(picture) in out  # the same verdict
    assert err.count("not drawn") == 1 and "a/upper_arm_link" in err and str(missing) in err
    assert len(cover_overlays(load_cell(cell_file), skip_missing=True)[0]) == 7  # the other links' covers still drawn


def test_robots_without_covers_render_as_before(capsys, tmp_path):
    cell = DATA / "planar_cell.toml"
    plain, asked = tmp_path / "plain.png", tmp_path / "asked.png"
    code_plain, _, err_plain = run(capsys, "render", cell, "--pose", "home", "-o", plain, "--views", "top")
    code, _, err = run(capsys, "render", cell, "--pose", "home", "-o", asked, "--views", "top", "--meshes")
    assert code == code_plain and err_plain == ""
    assert "no link of cell 'planar-pair' records covers" in err
    assert np.array_equal(imread(plain), imread(asked))  # the same picture, pixel for pixel


def test_render_mesh_takes_a_named_frame_behind_a_fixed_joint(capsys, tmp_path, ur5):
    from beatguard import viz
    from beatguard.importer.mesh import load_mesh
    from beatguard.service.cli.render import _mesh_overlays

    cell = load_cell(_cell(tmp_path, {"a": ur5}))
    stl = next(c.mesh for name, (c,) in cell.robots[0].robot.covers if name == "wrist_3_link")
    code, _, err = run(capsys, "render", cell.file, "--pose", "home", "-o", tmp_path / "x.png", "--mesh", f"a/ee_link={stl}")
    assert code == 0 and "Traceback" not in err
    (overlay,) = _mesh_overlays(argparse.Namespace(mesh=[f"a/ee_link={stl}"], mesh_scale=1.0), cell, viz)
    frame, fold = cell.robots[0].robot.frame("ee_link")
    vertices, _ = load_mesh(stl)
    m = fold.matrix()
    assert overlay.frame == frame and np.allclose(overlay.vertices, vertices @ m[:3, :3].T + m[:3, 3], atol=1e-12)
    code, _, err = run(capsys, "render", cell.file, "--pose", "home", "-o", tmp_path / "x.png", "--mesh", f"a/nowhere={stl}")
    assert code == 2 and "robot 'ur5' has no frame 'nowhere'" in err
