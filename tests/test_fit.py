"""Covering fits (beatguard.importer.fit, .mesh): every vertex inside the fitted shape, on random
point clouds and on the collision meshes of robots nobody here wrote (example-robot-data's UR5
and Panda, rtb-data's ABB IRB140 and KUKA KR16), with the fit's volume bounded per link.

The real-robot packages are in the test extra; without one, its tests fail saying which."""

from __future__ import annotations

import math
import site
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytestmark = pytest.mark.integration  # fits covers to URDF robots' meshes

DATA_PLANAR = Path(__file__).parent / "data" / "planar.toml"

pytest.importorskip("scipy", reason="the fits need the import extra (scipy)")
trimesh = pytest.importorskip("trimesh", reason="mesh tests need the import extra: pip install 'beatguard[import]'")
yourdfpy = pytest.importorskip("yourdfpy", reason="URDF tests need the import extra: pip install 'beatguard[import]'")

from beatguard.importer.fit import TOLERANCE, fit_vertices, rotation_from_rpy, rpy_from_rotation  # noqa: E402
from beatguard.importer.mesh import (  # noqa: E402
    CYLINDER_SIDES,
    Element,
    element_vertices,
    elements_of_urdf_link,
    fit_link,
    fit_table,
    link_vertices,
)

# --------------------------------------------------------------------------- the coverage check


def outside(fit, points: np.ndarray) -> np.ndarray:
    """How far each point lies outside the shape (<= 0: inside), computed independently of the fit."""
    points = np.asarray(points, dtype=np.float64)
    if fit.kind == "sphere":
        return np.linalg.norm(points - fit.center, axis=1) - fit.radius
    if fit.kind == "box":
        local = (points - fit.center) @ rotation_from_rpy(fit.rpy)
        return np.max(np.abs(local) - 0.5 * fit.size, axis=1)
    ab = fit.b - fit.a
    denom = float(ab @ ab)
    t = np.zeros(len(points)) if denom == 0.0 else np.clip((points - fit.a) @ ab / denom, 0.0, 1.0)
    return np.linalg.norm(points - (fit.a + t[:, None] * ab), axis=1) - fit.radius


def assert_covers(fit, points: np.ndarray) -> None:
    gap = outside(fit, points)
    assert gap.max() <= 0.0, f"{fit.kind}: {int((gap > 0).sum())} of {len(points)} points outside, up to {gap.max():.3g} m"
    if fit.kind == "box":
        assert fit.largest_vertex_distance <= -0.5 * TOLERANCE
    else:
        assert fit.largest_vertex_distance <= fit.radius - 0.5 * TOLERANCE


# --------------------------------------------------------------------------- random point clouds

coordinate = st.floats(-2.0, 2.0, allow_nan=False, width=64)
clouds = st.one_of(
    st.lists(st.tuples(coordinate, coordinate, coordinate), min_size=1, max_size=60),
    # degenerate: on a line, on a plane, one repeated point
    st.lists(st.floats(-1.0, 1.0), min_size=1, max_size=20).map(lambda ts: [(t, 2.0 * t + 0.1, -t) for t in ts]),
    st.lists(st.tuples(coordinate, coordinate), min_size=1, max_size=30).map(lambda xy: [(x, y, 0.3 * x - y) for x, y in xy]),
    st.tuples(coordinate, coordinate, coordinate, st.integers(1, 5)).map(lambda p: [p[:3]] * p[3]),
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(points=clouds, kind=st.sampled_from(["capsule", "box", "sphere"]), scale=st.sampled_from([1e-3, 1.0, 50.0]))
def test_fit_covers_every_point_of_a_random_cloud(points, kind, scale):
    cloud = np.asarray(points, dtype=np.float64) * scale
    fit = fit_vertices(cloud, kind)
    assert fit.kind == kind and fit.n_vertices == len(cloud)
    assert_covers(fit, cloud)
    assert fit.volume >= fit.hull_volume * (1.0 - 1e-9)  # a shape that holds the hull is at least as large


def test_a_box_s_corners_give_back_that_box():
    rng = np.random.default_rng(3)
    for _ in range(20):
        center, rpy, size = rng.uniform(-1, 1, 3), rng.uniform(-math.pi, math.pi, 3), rng.uniform(0.01, 1.0, 3)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * (0.5 * size)
        corners = corners @ rotation_from_rpy(rpy).T + center
        fit = fit_vertices(corners, "box")
        assert_covers(fit, corners)
        assert np.allclose(np.sort(fit.size), np.sort(size), atol=1e-9)
        assert np.allclose(fit.center, center, atol=1e-9)
        assert abs(fit.volume / np.prod(size) - 1.0) < 1e-7


def test_points_on_a_sphere_give_back_that_sphere():
    rng = np.random.default_rng(4)
    for _ in range(10):
        center, radius = rng.uniform(-1, 1, 3), rng.uniform(0.01, 1.0)
        directions = rng.normal(size=(500, 3))
        points = center + radius * directions / np.linalg.norm(directions, axis=1, keepdims=True)
        fit = fit_vertices(points, "sphere")
        assert_covers(fit, points)
        assert np.linalg.norm(fit.center - center) < 1e-6 * radius
        assert abs(fit.radius - radius) < 1e-6 * radius


def test_a_capsule_s_points_give_back_that_capsule():
    rng = np.random.default_rng(5)
    a, b, radius = np.array([0.1, -0.2, 0.3]), np.array([0.5, 0.4, -0.1]), 0.07
    axis = (b - a) / np.linalg.norm(b - a)
    directions = rng.normal(size=(4000, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    along = rng.uniform(-0.3, 1.3, 4000)  # beyond the ends: points on the caps
    base = a + np.clip(along, 0.0, 1.0)[:, None] * (b - a)
    radial = directions - np.where((along >= 0) & (along <= 1), directions @ axis, 0.0)[:, None] * axis
    points = base + radius * radial / np.linalg.norm(radial, axis=1, keepdims=True)
    fit = fit_vertices(points, "capsule")
    assert_covers(fit, points)
    volume = math.pi * radius**2 * np.linalg.norm(b - a) + 4 / 3 * math.pi * radius**3
    assert fit.volume / volume < 1.01


@pytest.mark.parametrize(
    "points, message",
    [
        (np.zeros((0, 3)), "no vertices"),
        (np.zeros((4, 2)), "shape"),
        (np.array([[0.0, 0.0, 0.0], [1.0, np.nan, 0.0]]), "vertex 1 is not finite"),
        (np.array([[0.0, np.inf, 0.0]]), "vertex 0 is not finite"),
    ],
)
def test_bad_vertex_sets_are_refused_by_name(points, message):
    with pytest.raises(ValueError, match=message):
        fit_vertices(points, "capsule")


def test_an_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="unknown shape kind 'cone'"):
        fit_vertices(np.zeros((4, 3)), "cone")


def test_rpy_round_trip():
    rng = np.random.default_rng(6)
    for rpy in [*rng.uniform(-3, 3, (50, 3)), (0.3, math.pi / 2, 0.2), (0.1, -math.pi / 2, -0.4)]:
        r = rotation_from_rpy(rpy)
        assert np.allclose(rotation_from_rpy(rpy_from_rotation(r)), r, atol=1e-12)


# --------------------------------------------------------------------------- primitives of a link


def hull_gap(vertices: np.ndarray, points: np.ndarray) -> float:
    """The largest distance of a point outside the convex hull of `vertices` (<= 0: inside)."""
    from scipy.spatial import ConvexHull

    equations = ConvexHull(vertices).equations
    return float(np.max(points @ equations[:, :3].T + equations[:, 3]))


def test_a_cylinder_s_prism_holds_its_whole_rim():
    # points sampled on the rim would cut the rim off between them by r (1 - cos(pi / sides))
    origin = np.eye(4)
    origin[:3, :3], origin[:3, 3] = rotation_from_rpy((0.3, -0.7, 1.1)), (0.1, 0.2, -0.3)
    cylinder = Element("cylinder", origin, radius=0.05, length=0.2)
    angles = np.linspace(0.0, 2.0 * math.pi, 20_000)
    rim = np.column_stack([0.05 * np.cos(angles), 0.05 * np.sin(angles), np.full(len(angles), 0.1)])
    rim = np.vstack([rim, rim * (1.0, 1.0, -1.0)]) @ origin[:3, :3].T + origin[:3, 3]
    assert hull_gap(element_vertices(cylinder), rim) <= 1e-12  # rounding of the end faces through the rim
    sampled = element_vertices(cylinder) * 1.0  # the same corners pulled onto the rim: no longer covering
    center = origin[:3, 3]
    axis = origin[:3, 2]
    radial = sampled - center - ((sampled - center) @ axis)[:, None] * axis
    on_rim = sampled - radial * (1.0 - math.cos(math.pi / CYLINDER_SIDES))
    assert hull_gap(on_rim, rim) > 1e-6


def test_a_sphere_s_polyhedron_holds_the_sphere():
    element = Element("sphere", np.eye(4), radius=0.2)
    directions = np.random.default_rng(7).normal(size=(20_000, 3))
    surface = 0.2 * directions / np.linalg.norm(directions, axis=1, keepdims=True)
    assert hull_gap(element_vertices(element), surface) <= 1e-12


def test_a_link_s_only_box_or_sphere_stays_exact():
    origin = np.eye(4)
    origin[:3, :3], origin[:3, 3] = rotation_from_rpy((0.1, 0.2, 0.3)), (0.4, 0.5, 0.6)
    box = fit_link([Element("box", origin, size=(0.1, 0.2, 0.3))])
    assert box.exact and box.kind == "box" and box.size.tolist() == [0.1, 0.2, 0.3] and box.center.tolist() == [0.4, 0.5, 0.6]
    assert np.allclose(rotation_from_rpy(box.rpy), origin[:3, :3], atol=1e-12)
    sphere = fit_link([Element("sphere", origin, radius=0.25)])
    assert sphere.exact and sphere.kind == "sphere" and sphere.radius == 0.25 and sphere.center.tolist() == [0.4, 0.5, 0.6]
    assert fit_link([Element("box", origin, size=(0.1, 0.2, 0.3))], "capsule").kind == "capsule"


def test_a_link_of_mixed_elements_is_covered_whole():
    shift = np.eye(4)
    shift[:3, 3] = (0.0, 0.0, 0.3)
    tilt = np.eye(4)
    tilt[:3, :3] = rotation_from_rpy((math.pi / 2, 0.0, 0.0))
    elements = [
        Element("cylinder", np.eye(4), radius=0.06, length=0.25),
        Element("box", shift, size=(0.1, 0.1, 0.05)),
        Element("sphere", tilt, radius=0.08),
    ]
    fit = fit_link(elements)
    assert_covers(fit, link_vertices(elements))
    angles = np.linspace(0.0, 2.0 * math.pi, 5000)
    rim = np.column_stack([0.06 * np.cos(angles), 0.06 * np.sin(angles), np.full(len(angles), 0.125)])
    assert outside(fit, np.vstack([rim, rim * (1, 1, -1)])).max() <= 0.0


# --------------------------------------------------------------------------- real robots


def site_packages() -> Path:
    for folder in site.getsitepackages():
        if (Path(folder) / "cmeel.prefix").exists() or (Path(folder) / "rtbdata").exists():
            return Path(folder)
    pytest.fail("the real-robot test data is not installed: pip install 'beatguard[test]' (example-robot-data, rtb-data)")


def robot_files(robot: str) -> tuple[Path, dict[str, Path]]:
    """The URDF and its package-name-to-folder map."""
    sp = site_packages()
    share = sp / "cmeel.prefix" / "share"
    rtb = sp / "rtbdata" / "xacro"
    erd = {"example-robot-data": share / "example-robot-data"}
    table = {
        "ur5": (share / "example-robot-data/robots/ur_description/urdf/ur5_robot.urdf", erd),
        "panda": (share / "example-robot-data/robots/panda_description/urdf/panda.urdf", erd),
        "irb140": (rtb / "abb_irb140_description/urdf/irb140.urdf", {"abb_irb140_support": rtb / "abb_irb140_description"}),
        "kr16": (rtb / "kuka_description/kuka_kr16/urdf/kr16_2.urdf", {"kuka_kr16_support": rtb / "kuka_description/kuka_kr16"}),
    }
    urdf, packages = table[robot]
    if not urdf.exists():
        pytest.fail(f"{urdf} is missing: install the test extra (example-robot-data, rtb-data)")
    return urdf, packages


def link_fits(robot: str):
    """(link, elements, fit) for every link with collision geometry."""
    urdf, packages = robot_files(robot)

    def resolve(name: str) -> str:
        package, rest = name.removeprefix("package://").split("/", 1)
        return str(packages[package] / rest)

    model = yourdfpy.URDF.load(str(urdf), build_scene_graph=False, load_meshes=False, load_collision_meshes=False)
    out = []
    for name, link in model.link_map.items():
        if link.collisions:
            elements = elements_of_urdf_link(link, resolve)
            out.append((name, elements, fit_link(elements)))
    return out


# Capsule volume over the convex hull's, per link, as measured (upper bounds a little above).
# For the UR5's long links a principal-axis fit gives 2.6-2.9 and trimesh's minimum cylinder taken
# as a capsule 1.9-2.0 (upper arm 1.86, forearm 2.26 measured here): these bounds catch either.
RATIO_BOUNDS = {
    "ur5": {
        "base_link": 5.8,
        "shoulder_link": 1.65,
        "upper_arm_link": 1.6,
        "forearm_link": 1.65,
        "wrist_1_link": 1.75,
        "wrist_2_link": 1.8,
        "wrist_3_link": 2.0,
        "ee_link": 1.0,
    },
    "panda": {
        "panda_link0": 2.45,
        "panda_link1": 1.6,
        "panda_link2": 1.6,
        "panda_link3": 1.45,
        "panda_link4": 1.45,
        "panda_link5": 1.5,
        "panda_link6": 2.1,
        "panda_link7": 2.15,
        "panda_hand": 2.25,
        "panda_leftfinger": 2.4,
        "panda_rightfinger": 2.4,
    },
    "irb140": {"base_link": 3.2, "link_1": 2.05, "link_2": 2.6, "link_3": 1.75, "link_4": 1.6, "link_5": 2.25, "link_6": 2.05},
    "kr16": {
        "base_link": 2.1,
        "link_1": 2.35,
        "link_2": 1.8,
        "link_3": 2.25,
        "link_4": 1.45,
        "link_5": 2.1,
        "link_6": 5.0,
    },  # link_6: a flange disc, a capsule's worst case (a box fits it better)
}


@pytest.fixture(scope="module", params=["ur5", "panda", "irb140", "kr16"])
def robot(request):
    return request.param, link_fits(request.param)


def test_every_collision_vertex_lies_inside_its_link_s_shape(robot):
    name, fits = robot
    assert fits, f"{name}: no link with collision geometry"
    for link, elements, fit in fits:
        for element in elements:
            if element.kind == "mesh":  # loaded again here, independently of the fit's loader
                mesh = trimesh.load(element.path, force="mesh")
                vertices = np.asarray(mesh.vertices) * np.asarray(element.scale)
                vertices = vertices @ element.origin[:3, :3].T + element.origin[:3, 3]
                gap = outside(fit, vertices)
                assert gap.max() <= 0.0, f"{name} {link}: {int((gap > 0).sum())} vertices outside, up to {gap.max():.3g} m"
        if fit.exact:  # the primitive itself: its corners on its faces
            assert outside(fit, link_vertices(elements)).max() <= 1e-15
        else:
            assert_covers(fit, link_vertices(elements))


def test_fit_volume_per_link_is_bounded(robot):
    name, fits = robot
    print(f"\n{name}\n" + fit_table([(link, fit) for link, _, fit in fits]))
    bounds = RATIO_BOUNDS[name]
    assert sorted(bounds) == sorted(link for link, _, _ in fits)
    for link, _, fit in fits:
        bound = bounds[link]
        assert fit.volume_ratio <= bound, f"{name} {link}: {fit.kind} volume {fit.volume_ratio:.3f} x the hull's > {bound}"


def test_ur5_long_links_beat_the_minimum_cylinder_capsule():
    fits = {link: fit for link, _, fit in link_fits("ur5")}
    urdf, packages = robot_files("ur5")
    for link, stl in (("upper_arm_link", "upperarm.stl"), ("forearm_link", "forearm.stl")):
        mesh = trimesh.load(packages["example-robot-data"] / "robots/ur_description/meshes/ur5/collision" / stl, force="mesh")
        cylinder = trimesh.bounds.minimum_cylinder(mesh.vertices)
        r, h = cylinder["radius"], cylinder["height"]
        peer = (math.pi * r * r * h + 4.0 / 3.0 * math.pi * r**3) / mesh.convex_hull.volume
        assert fits[link].volume_ratio < 0.9 * peer, (link, fits[link].volume_ratio, peer)


def test_the_fit_table_names_every_column():
    fit = fit_vertices(np.random.default_rng(8).normal(size=(50, 3)), "capsule")
    box = fit_vertices(np.random.default_rng(8).normal(size=(50, 3)), "box")
    lines = fit_table([("l1", fit), ("l2", box)], prefix="# ").splitlines()
    header = ["#", "link", "shape", "radius", "length", "volume/hull", "largest", "vertex", "distance", "box", "size"]
    assert lines[0].split() == header
    assert lines[1].split()[1:3] == ["l1", "capsule"] and f"{fit.radius:.6f}" in lines[1] and f"{fit.length:.6f}" in lines[1]
    assert lines[2].split()[1:3] == ["l2", "box"] and f"{box.size[0]:.6f}" in lines[2]


@pytest.mark.parametrize("kind", ["capsule", "box", "sphere"])
@pytest.mark.parametrize("angle_unit", ["deg", "rad"])
def test_a_link_entry_loads_back_as_the_fitted_shape(tmp_path, kind, angle_unit):
    from beatguard import load_robot
    from beatguard.importer.mesh import link_entry

    cloud = np.random.default_rng(9).normal(size=(80, 3)) * (0.2, 0.05, 0.04) + (0.25, 0.0, 0.0)
    fit = fit_vertices(cloud, kind)
    entry = link_entry("L2", fit, 1, angle_unit=angle_unit)
    text = DATA_PLANAR.read_text().replace('angle_unit = "deg"', f'angle_unit = "{angle_unit}"')
    text = text.replace('[[links]]\nname = "L2"', entry + '\n[[links]]\nname = "L2x"')
    path = tmp_path / "robot.toml"
    path.write_text(text)
    shape = next(s for s in load_robot(path).links if s.name == "L2")
    assert shape.kind.label == kind and shape.frame == 1
    if kind == "capsule":
        assert (shape.xyz, shape.xyz_b, shape.frame_b, shape.radius) == (tuple(fit.a), tuple(fit.b), 1, fit.radius)
    elif kind == "sphere":
        assert (shape.xyz, shape.radius) == (tuple(fit.center), fit.radius)
    else:
        rotation = np.asarray(shape.rotation).reshape(3, 3)
        local = (cloud - np.asarray(shape.xyz)) @ rotation
        assert np.max(np.abs(local) - np.asarray(shape.half_extents)) <= 0.0  # the file's numbers cover, as loaded
