"""Unions of covering shapes per link (beatguard.importer.union, `import urdf --max-shapes`):
the UR5 and the Panda of example-robot-data at the default K meet the volume targets (per link,
the shapes' total volume over the link's convex hull: median <= 1.35, worst <= 2.5), and every
mesh vertex, dense surface samples and every edge midpoint lie inside a shape, checked here
from the written file's numbers with this file's own point-in-shape code. A mesh whose triangle
a vertex-only cover would miss is covered by the cut method; K = 1 is today's one-shape fit."""

from __future__ import annotations

import hashlib
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from beatguard.service.cli import main
from conftest import robot_data_share

pytestmark = pytest.mark.integration  # fits covers to URDF robots' meshes

trimesh = pytest.importorskip("trimesh", reason="the union fits need the import extra (trimesh)")
pytest.importorskip("yourdfpy", reason="import urdf needs the import extra (yourdfpy, trimesh)")
from beatguard.importer import union  # noqa: E402
from beatguard.importer.fit import TOLERANCE, fit_vertices  # noqa: E402
from beatguard.importer.mesh import Element, fit_link  # noqa: E402
from beatguard.importer.urdf import import_urdf  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

SHARE = robot_data_share()
ERD = SHARE / "example-robot-data" / "robots"
ROBOTS = {
    "ur5": (ERD / "ur_description/urdf/ur5_robot.urdf", {"srdf": ERD / "ur_description/srdf/ur5.srdf", "flange": "tool0"}),
    "panda": (
        ERD / "panda_description/urdf/panda.urdf",
        {"srdf": ERD / "panda_description/srdf/panda.srdf", "flange": "panda_hand_tcp"},
    ),
}
MEDIAN, WORST = 1.35, 2.5


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    """name -> (the Imported of the default K, the robot file written)."""
    out = tmp_path_factory.mktemp("union")
    files = {}
    for name, (urdf, options) in ROBOTS.items():
        path = out / f"{name}.toml"
        result = import_urdf(urdf, package_dirs=[SHARE], output=path, workers=2, **options)
        path.write_text(result.text)
        files[name] = (result, path)
    return files


# --------------------------------------------------------------------------- independent checks


def rotation(rpy) -> np.ndarray:
    return Rotation.from_euler("xyz", np.asarray(rpy, dtype=np.float64)).as_matrix()  # URDF's fixed-axis X-Y-Z


def outside(shape: dict, points: np.ndarray) -> np.ndarray:
    """How far each point lies outside a shape given as a robot file's table (> 0: outside)."""
    kind = shape["shape"]
    if kind == "hull":  # the largest height over the facet planes of the points' hull: <= 0 inside
        from scipy.spatial import ConvexHull

        planes = ConvexHull(np.asarray(shape["points"], dtype=np.float64)).equations
        return np.max(points @ planes[:, :3].T + planes[:, 3], axis=1)
    if kind == "sphere":
        return np.linalg.norm(points - shape["xyz"], axis=1) - shape["radius"]
    if kind == "box":
        local = (points - shape["xyz"]) @ rotation(shape["rpy"])
        return np.max(np.abs(local) - 0.5 * np.asarray(shape["size"]), axis=1)
    a, b = np.asarray(shape["from"]["xyz"]), np.asarray(shape["to"]["xyz"])
    ab = b - a
    t = (points - a) @ ab / (ab @ ab)
    if kind == "capsule":
        t = np.clip(t, 0.0, 1.0)
        return np.linalg.norm(points - (a + t[:, None] * ab), axis=1) - shape["radius"]
    assert kind == "cylinder", kind
    radial = np.linalg.norm(points - (a + t[:, None] * ab), axis=1) - shape["radius"]
    return np.maximum(radial, (np.abs(t - 0.5) - 0.5) * np.linalg.norm(ab))


def cover_mesh(cover: dict, base: Path):
    """A cover of a robot file as a trimesh in its link's frame (loaded here, not by the importer)."""
    if "mesh" in cover:
        path = Path(cover["mesh"]) if Path(cover["mesh"]).is_absolute() else base / cover["mesh"]
        mesh = trimesh.load(path, force="mesh")
        mesh = trimesh.Trimesh(np.asarray(mesh.vertices) * cover.get("scale", [1.0, 1.0, 1.0]), mesh.faces, process=False)
    elif "box" in cover:
        mesh = trimesh.creation.box(extents=cover["box"])
    elif "cylinder" in cover:
        mesh = trimesh.creation.cylinder(radius=cover["cylinder"][0], height=cover["cylinder"][1], sections=64)
    else:
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=cover["sphere"])
    place = np.eye(4)
    place[:3, :3], place[:3, 3] = rotation(cover.get("rpy", [0.0, 0.0, 0.0])), cover.get("xyz", [0.0, 0.0, 0.0])
    return mesh.apply_transform(place)


def link_shapes(entry: dict) -> list[dict]:
    return entry["shapes"] if "shapes" in entry else [entry]


# --------------------------------------------------------------------------- UR5 and Panda, default K


@pytest.mark.parametrize("name", list(ROBOTS))
def test_the_default_k_meets_the_volume_targets(imported, name):
    result, _ = imported[name]
    print(f"\n{name}, K = {result.max_shapes}\n{result.table()}")
    # the union's volume over the hull's: the Monte-Carlo estimate + 3 standard errors, at most
    # the shapes' total (which counts overlaps twice)
    ratios = [
        min(u.volume, u.estimate[0] + 3.0 * u.estimate[1] if u.estimate else u.volume) / u.hull_volume
        for _, u in result.fits
        if not u.exact
    ]
    assert all(len(u.shapes) <= union.DEFAULT_MAX_SHAPES for _, u in result.fits)
    assert float(np.median(ratios)) <= MEDIAN and max(ratios) <= WORST, (name, ratios)
    for link, u in result.fits:  # the sum of volumes bounds the union's: the estimate is not above it (5 sigma)
        if u.estimate is not None and len(u.shapes) > 1:
            assert u.estimate[0] <= u.volume + 5.0 * u.estimate[1], link


@pytest.mark.parametrize("name", list(ROBOTS))
def test_every_point_of_every_mesh_lies_in_a_shape_of_the_written_file(imported, name):
    _, path = imported[name]
    data = tomllib.loads(path.read_text())
    checked = 0
    for entry in data["links"]:
        shapes = link_shapes(entry)
        assert all(s.get("frame", s.get("from", {}).get("frame")) == entry["name"] for s in shapes)
        for k, cover in enumerate(entry["covers"]):
            mesh = cover_mesh(cover, path.parent)
            samples, _ = trimesh.sample.sample_surface(mesh, 20_000, seed=1234 + k)  # not the importer's seed
            midpoints = mesh.vertices[mesh.edges_unique].mean(axis=1)
            points = np.vstack([mesh.vertices, samples, midpoints])
            gap = np.min([outside(s, points) for s in shapes], axis=0)
            assert gap.max() <= 0.0, f"{name} {entry['name']}: {int((gap > 0).sum())} points outside, up to {gap.max():.3g} m"
            checked += len(points)
    assert checked > 100_000


@pytest.mark.parametrize("name", list(ROBOTS))
def test_the_file_has_the_multi_shape_form_and_loads(imported, name):
    from beatguard import load_robot

    result, path = imported[name]
    data = tomllib.loads(path.read_text())
    assert data["robot"]["geometry"] == "covering"
    fits = dict(result.fits)
    for entry in data["links"]:
        u = fits[entry["name"]]
        if len(u.shapes) == 1:
            assert "shapes" not in entry and entry["shape"] == u.shapes[0].kind
        else:
            assert "shape" not in entry and set(entry) == {"name", "covers", "shapes"}
            assert [s["shape"] for s in entry["shapes"]] == [s.kind for s in u.shapes]
        for s, fit in zip(link_shapes(entry), u.shapes, strict=True):
            keys = {
                "capsule": {"radius", "from", "to"},
                "cylinder": {"radius", "from", "to"},
                "sphere": {"frame", "xyz", "radius"},
                "box": {"frame", "xyz", "rpy", "size"},
                "hull": {"frame", "points"},
            }[fit.kind]
            assert set(s) - {"name", "covers", "shape"} == keys
        for cover in entry["covers"]:
            if "mesh" in cover:
                assert cover["sha256"] == hashlib.sha256(Path(cover["mesh"]).read_bytes()).hexdigest()
    robot = load_robot(path)
    assert len(robot.links) == result.n_shapes


# --------------------------------------------------------------------------- the cut method


def box_mesh(extents, center=(0.0, 0.0, 0.0)):
    """A box as 12 triangles: each face two long triangles whose corners are the box corners."""
    mesh = trimesh.creation.box(extents=extents)
    mesh.apply_translation(center)
    return mesh


def test_a_triangle_whose_corners_fall_in_different_shapes_is_covered_by_the_cut(tmp_path):
    """A long thin bar: every triangle spans its whole length. Two boxes fitted to the vertices
    of each end hold every vertex but not the triangles' middles; the cut method adds the points
    where the cut crosses the triangles' edges, so its two shapes hold the whole bar."""
    bar = box_mesh((1.0, 0.05, 0.05))
    path = tmp_path / "bar.stl"
    bar.export(path)
    samples, _ = trimesh.sample.sample_surface(bar, 20_000, seed=3)
    ends = [bar.vertices[bar.vertices[:, 0] < 0], bar.vertices[bar.vertices[:, 0] > 0]]
    naive = [fit_vertices(v, "box") for v in ends]  # a vertex-only cover: every vertex inside ...
    assert all(np.all(union.signed_distance(f, v) <= 0.0) for f, v in zip(naive, ends))
    gap = np.min([union.signed_distance(f, samples) for f in naive], axis=0)
    assert (gap > 1e-3).sum() > 10_000  # ... and most of the surface outside

    element = Element("mesh", np.eye(4), path=str(path), label="bar")
    fit = union.fit_union([element], 2)
    pieces = [union._Piece([union._element_part(element)], [])]
    assert len(fit.shapes) >= 1
    check = union.verify([element], fit)
    assert check.ok and check.surface_samples == union.SURFACE_SAMPLES
    gap = np.min([union.signed_distance(s, samples) for s in fit.shapes], axis=0)
    assert gap.max() <= 0.0
    # forced: one cut across the middle, each side's triangles with the crossing points
    left, right = union._split(pieces[0], np.array([1.0, 0.0, 0.0]), 0.0, [])
    assert np.isclose(left.vertices[:, 0].max(), 0.0) and np.isclose(right.vertices[:, 0].min(), 0.0)
    halves = [fit_vertices(p.vertices, "box") for p in (left, right)]
    gap = np.min([union.signed_distance(f, samples) for f in halves], axis=0)
    assert gap.max() <= 0.0 and abs(sum(f.volume for f in halves) - 1.0 * 0.05 * 0.05) < 1e-6


def test_an_open_l_shaped_surface_is_covered(tmp_path):
    """A non-watertight L of two long triangles per arm (no solid): its surface is covered."""
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 0.1, 0], [0, 0.1, 0], [0, 1, 0], [0.1, 1, 0], [0.1, 0.1, 0.0]], dtype=float)
    v[:, 2] = 0.02 * v[:, 0]  # not flat
    faces = np.array([[0, 1, 2], [0, 2, 3], [0, 6, 5], [0, 5, 4]])
    mesh = trimesh.Trimesh(v, faces, process=False)
    path = tmp_path / "l.ply"
    mesh.export(path)
    element = Element("mesh", np.eye(4), path=str(path), label="L")
    fit = union.fit_union([element], 4)
    assert not fit.solid and 2 <= len(fit.shapes) <= 4
    assert fit.volume < 0.5 * fit_vertices(v, "box").volume  # the L, not its hull
    check = union.verify([element], fit)
    assert check.ok, check
    dense, _ = trimesh.sample.sample_surface(mesh, 50_000, seed=8)
    assert np.min([union.signed_distance(s, dense) for s in fit.shapes], axis=0).max() <= 0.0


def test_a_cell_corner_inside_the_solid_joins_the_piece():
    """Three cuts through a solid cube meet inside it: the corner of each octant is no point of
    the surface, yet the octant's solid reaches it, so it is one of the piece's vertices."""
    cube = box_mesh((2.0, 2.0, 2.0))
    part = union._Part(cube.vertices[cube.faces], cube.vertices[cube.faces])
    piece = union._Piece([part], [])
    solids = [part.solid]
    for axis in range(3):
        piece, _ = union._split(piece, np.eye(3)[axis], 0.0, solids)
    assert np.any(np.all(piece.vertices == 0.0, axis=1))
    fit = fit_vertices(piece.vertices, "box")
    inside = np.random.default_rng(2).uniform(-1.0, 0.0, size=(5000, 3))  # the octant's solid
    assert union.signed_distance(fit, inside).max() <= 0.0
    empty = union._Piece([union._Part(part.triangles, None)], [])  # no solid: no corner added
    for axis in range(3):
        empty, _ = union._split(empty, np.eye(3)[axis], 0.0, [])
    assert not np.any(np.all(empty.vertices == 0.0, axis=1))


def test_primitives_stay_exact_shapes():
    shift = np.eye(4)
    shift[:3, 3] = (0.0, 0.0, 0.3)
    tilt = np.eye(4)
    tilt[:3, :3] = Rotation.from_euler("xyz", [0.4, -0.2, 0.1]).as_matrix()
    elements = [
        Element("cylinder", tilt, radius=0.06, length=0.25, label="c"),
        Element("box", shift, size=(0.1, 0.1, 0.05), label="b"),
    ]
    fit = union.fit_union(elements, 4)
    assert [s.kind for s in fit.shapes] == ["cylinder", "box"] and all(s.exact for s in fit.shapes)
    assert fit.shapes[0].radius == 0.06 + TOLERANCE  # kept, grown by TOLERANCE as every shape of a union
    assert np.allclose(fit.shapes[0].b - fit.shapes[0].a, (0.25 + 2 * TOLERANCE) * tilt[:3, 2], atol=1e-15)
    assert np.allclose(fit.shapes[1].size, np.array([0.1, 0.1, 0.05]) + 2 * TOLERANCE, rtol=0, atol=1e-15)
    assert union.verify(elements, fit).ok
    few = union.fit_union(elements, 1)  # no room: today's one covering capsule of both
    assert [s.kind for s in few.shapes] == ["capsule"]


# --------------------------------------------------------------------------- the cylinder fit


def test_points_on_a_cylinder_give_back_that_cylinder():
    rng = np.random.default_rng(5)
    for _ in range(5):
        a = rng.uniform(-1, 1, 3)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        length, radius = rng.uniform(0.05, 1.0), rng.uniform(0.01, 0.5)
        frame = np.linalg.qr(np.column_stack([axis, rng.normal(size=(3, 2))]))[0]
        angles = rng.uniform(0, 2 * math.pi, 600)
        ring = radius * (np.cos(angles)[:, None] * frame[:, 1] + np.sin(angles)[:, None] * frame[:, 2])
        points = a + rng.uniform(0, length, 600)[:, None] * axis + ring
        points = np.vstack([points, a + ring[:200], a + length * axis + ring[200:400]])  # the rims
        fit = fit_vertices(points, "cylinder")
        assert fit.kind == "cylinder" and fit.largest_vertex_distance <= -0.5 * TOLERANCE
        assert union.signed_distance(fit, points).max() <= -0.5 * TOLERANCE
        assert fit.volume / (math.pi * radius**2 * length) < 1.01


def test_a_random_cloud_s_cylinder_holds_every_point():
    rng = np.random.default_rng(6)
    for n in (1, 2, 3, 7, 60):
        for scale in (1e-3, 1.0, 50.0):
            cloud = rng.normal(size=(n, 3)) * scale
            fit = fit_vertices(cloud, "cylinder")
            assert union.signed_distance(fit, cloud).max() <= 0.0 and fit.largest_vertex_distance <= -0.5 * TOLERANCE
    flat = np.column_stack([rng.normal(size=(30, 2)), np.zeros(30)])  # a disc: the axis along its normal
    fit = fit_vertices(flat, "cylinder")
    assert union.signed_distance(fit, flat).max() <= 0.0 and fit.length < 1e-8


# --------------------------------------------------------------------------- K = 1 and the flag


def test_k1_gives_today_s_one_shape_fits(tmp_path):
    import yourdfpy
    from beatguard.importer.mesh import elements_of_urdf_link

    urdf, options = ROBOTS["ur5"]
    result = import_urdf(urdf, package_dirs=[SHARE], max_shapes=1, **options)
    model = yourdfpy.URDF.load(str(urdf), build_scene_graph=False, load_meshes=False, load_collision_meshes=False)

    def resolve(name: str) -> str:
        return str(SHARE / name.removeprefix("package://"))

    for link, u in result.fits:
        (shape,) = u.shapes
        today = fit_link(elements_of_urdf_link(model.link_map[link], resolve))
        assert shape.kind == today.kind and shape.volume == today.volume and shape.radius == today.radius, link
        for key in ("a", "b", "center", "rpy", "size"):
            assert (getattr(shape, key) is None) == (getattr(today, key) is None) and (
                getattr(shape, key) is None or np.array_equal(getattr(shape, key), getattr(today, key))
            ), (link, key)
        assert u.verification.ok
    assert "shapes" not in tomllib.loads(result.text)["links"][0]


@pytest.mark.parametrize("value", ["0", "-1", "abc", "2.5"])
def test_a_bad_max_shapes_exits_2_naming_the_flag(tmp_path, capsys, value):
    urdf, options = ROBOTS["ur5"]
    output = tmp_path / "r.toml"
    code = main(["import", "urdf", str(urdf), "--package-dir", str(SHARE), f"--max-shapes={value}", "-o", str(output)])
    err = capsys.readouterr().err
    assert code == 2 and "--max-shapes" in err and "Traceback" not in err, err
    assert not output.exists()


def test_a_failed_verification_fails_the_import_naming_the_link(monkeypatch):
    from beatguard.errors import BadInput

    monkeypatch.setattr(union, "verify", lambda elements, fit: union.Verification(10, 0, 0, 0.5, 1))
    urdf, options = ROBOTS["ur5"]
    with pytest.raises(BadInput, match="link 'base_link'.*1 of 10 checked points lie outside"):
        import_urdf(urdf, package_dirs=[SHARE], max_shapes=2, workers=1, **options)


L_URDF = """<robot name="probe">
  <link name="base"><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <link name="arm"><collision><geometry><mesh filename="arm.stl"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
</robot>"""


def test_an_l_shaped_link_gets_several_shapes_and_shape_pins_one(tmp_path, capsys):
    """An L-shaped mesh: by default several shapes (written as [[links.shapes]]), far smaller than
    one box; `--shape arm=box` gives that link one box, written flat."""
    arm = trimesh.util.concatenate(
        [box_mesh((0.4, 0.05, 0.05), (0.2, 0.0, 0.0)), box_mesh((0.05, 0.05, 0.3), (0.375, 0.0, 0.15))]
    )
    arm.export(tmp_path / "arm.stl")
    (tmp_path / "probe.urdf").write_text(L_URDF)
    out = tmp_path / "probe.toml"
    assert main(["import", "urdf", str(tmp_path / "probe.urdf"), "-o", str(out)]) == 0
    links = {e["name"]: e for e in tomllib.loads(out.read_text())["links"]}
    assert links["base"]["shape"] == "box" and "shapes" not in links["base"]  # a lone box: exact, flat
    shapes = links["arm"]["shapes"]
    assert 2 <= len(shapes) <= union.DEFAULT_MAX_SHAPES
    volume = sum(
        np.prod(s["size"])
        if s["shape"] == "box"
        else math.pi * s["radius"] ** 2 * np.linalg.norm(np.subtract(s["to"]["xyz"], s["from"]["xyz"]))
        for s in shapes
        if s["shape"] in ("box", "cylinder")
    )
    assert len([s for s in shapes if s["shape"] in ("box", "cylinder")]) == len(shapes)
    assert volume < 1.2 * (0.4 * 0.05 * 0.05 + 0.05 * 0.05 * 0.25)  # the L, not its 0.4 x 0.3 hull
    assert "all inside" in capsys.readouterr().out
    assert main(["import", "urdf", str(tmp_path / "probe.urdf"), "--shape", "arm=box", "-o", str(out)]) == 0
    links = {e["name"]: e for e in tomllib.loads(out.read_text())["links"]}
    assert links["arm"]["shape"] == "box" and "shapes" not in links["arm"]
