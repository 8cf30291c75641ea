"""Links of several shapes, static pairs, geometry provenance, cylinder and hull entries.

A link with `[[links.shapes]]` is one link of the collision matrix, checked shape by shape; a
pair that no coordinate moves is left out of the matrix and reported once; every robot file
says where its shapes come from.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from beatguard import CheckStatus, ModelError, check, check_batch, load_cell, load_robot, parse_loads, world_shapes
from beatguard.margins import margin_table
from beatguard.model import Geometry, cell_notices
from beatguard.service.cli import main
from conftest import DATA

PLANAR = (DATA / "planar.toml").read_text()

# The planar arm's L2 as two shapes: a capsule on the first half, a cylinder on the second.
TWO_SHAPE_L2 = """
[[links]]
name = "L2"
[[links.shapes]]
shape = "capsule"
radius = 0.05
from = { frame = 1 }
to = { frame = 1, xyz = [0.25, 0.0, 0.0] }
[[links.shapes]]
shape = "cylinder"
radius = 0.05
from = { frame = 1, xyz = [0.25, 0.0, 0.0] }
to = { frame = 2 }
"""


def _planar_with(l2: str) -> str:
    start = PLANAR.index('[[links]]\nname = "L2"')
    end = PLANAR.index('[[links]]\nname = "L3"')
    return PLANAR[:start] + l2.lstrip() + "\n" + PLANAR[end:]


def _cell(tmp_path, robot_text: str, extra: str = "", platform: str = "point = [0.0, 0.0, 0.0]", xyz=(0.0, 0.0, 0.3)):
    (tmp_path / "arm.toml").write_text(robot_text)
    cell = tmp_path / "cell.toml"
    cell.write_text(
        f'[cell]\nname = "t"\n[platform]\n{platform}\n[[robots]]\nname = "a"\nmodel = "arm.toml"\nxyz = {list(xyz)}\n{extra}'
    )
    return cell


def test_a_link_of_several_shapes_is_one_link_checked_shape_by_shape(tmp_path):
    robot = load_robot(_cell(tmp_path, _planar_with(TWO_SHAPE_L2)).parent / "arm.toml")
    assert robot.link_names == ("L1", "L2", "L3")
    assert [(s.name, s.kind.label, s.part) for s in robot.links] == [
        ("L1", "capsule", 0),
        ("L2", "capsule", 0),
        ("L2", "cylinder", 1),
        ("L3", "capsule", 0),
    ]
    # stretched out along x: L2's capsule runs x = 0.5..0.75 (r 0.05), its cylinder x = 0.75..1.0;
    # a wall at x = 0.9..1.1 cuts the cylinder 0.1 deep and lies 0.1 beyond the capsule's cap
    wall = '[[obstacles]]\nname = "wall"\nshape = "box"\nxyz = [1.0, 0.0, 0.3]\nsize = [0.2, 1.0, 1.0]\n'
    cell = load_cell(_cell(tmp_path, _planar_with(TWO_SHAPE_L2), wall))
    assert ("a/L2", "a/L2") not in cell.pair_names  # the two shapes of L2 are never paired with each other
    assert cell.shape_parts == (-1, 0, 1, -1, -1, -1)
    assert cell.pair_names.count(("a/L2", "obstacle/wall")) == 2  # checked shape by shape
    verdict = check(cell, np.zeros(3))
    assert verdict.status == CheckStatus.COLLISION
    hits = [(p.a, p.b, p.a_shape, p.b_shape) for p in verdict.collisions]
    assert hits.count(("a/L2", "obstacle/wall", 1, -1)) == 1  # the link once, by its colliding shape
    assert len({h[:2] for h in hits}) == len(hits)
    wall_pair = next(p for p in verdict.collisions if p.a == "a/L2")
    assert wall_pair.distance == pytest.approx(-0.1, abs=1e-9) and wall_pair.as_dict()["a_shape"] == 1
    assert "b_shape" not in wall_pair.as_dict()
    every = {(p.a, p.a_shape): p.distance for p in check(cell, np.zeros(3), explain=True).pairs if p.b == "obstacle/wall"}
    assert every[("a/L2", 0)] == pytest.approx(0.1, abs=1e-12)


def test_a_cylinder_link_ends_flat(tmp_path):
    """A cylinder ends flat where a capsule of the same radius would reach `radius` further."""
    post = '[[obstacles]]\nname = "post"\nshape = "box"\nxyz = [1.04, 0.0, 0.3]\nsize = [0.02, 0.02, 0.2]\n'
    cell = load_cell(_cell(tmp_path, _planar_with(TWO_SHAPE_L2), post))
    pairs = {(p.a, p.a_shape): p for p in check(cell, np.zeros(3), explain=True).pairs if p.b == "obstacle/post"}
    assert pairs[("a/L2", 1)].distance == pytest.approx(0.03, abs=1e-12)  # flat end x = 1.0, post face x = 1.03
    assert pairs[("a/L2", 1)].relation.label == "box"
    shapes = {(s.name, s.part): s for s in world_shapes(cell, np.zeros(3))}
    assert shapes[("a/L2", 1)].kind == "cylinder"
    np.testing.assert_allclose(shapes[("a/L2", 1)].b, (1.0, 0.0, 0.3), atol=1e-12)


def test_shapes_entries_name_their_field(tmp_path):
    bad = _planar_with(TWO_SHAPE_L2.replace('shape = "cylinder"', 'shape = "cone"'))
    with pytest.raises(ModelError, match=r"links\[1\]\.shapes\[1\]\.shape"):
        load_robot(_cell(tmp_path, bad).parent / "arm.toml")
    mixed = _planar_with(TWO_SHAPE_L2.replace('name = "L2"\n', 'name = "L2"\nradius = 0.1\n', 1))
    with pytest.raises(ModelError, match=r"links\[1\]\.radius.*shapes"):
        load_robot(_cell(tmp_path, mixed).parent / "arm.toml")
    sphere_with_ends = _planar_with(TWO_SHAPE_L2.replace('shape = "capsule"', 'shape = "sphere"'))
    with pytest.raises(ModelError, match=r"shapes\[0\]\.(from|to).*sphere takes"):
        load_robot(_cell(tmp_path, sphere_with_ends).parent / "arm.toml")
    flat = _planar_with(TWO_SHAPE_L2.replace("to = { frame = 2 }", "to = { frame = 1, xyz = [0.25, 0.0, 0.0] }"))
    with pytest.raises(ModelError, match=r"shapes\[1\]\.to.*two ends must differ"):
        load_robot(_cell(tmp_path, flat).parent / "arm.toml")
    with pytest.raises(ModelError, match=r"links\[1\]\.shapes.*at least one"):
        load_robot(_cell(tmp_path, _planar_with('[[links]]\nname = "L2"\nshapes = []\n')).parent / "arm.toml")


BOX_L2 = """
[[links]]
name = "L2"
shape = "box"
frame = 1
xyz = [0.25, 0.0, 0.0]
rpy = [0.0, 0.0, 10.0]
size = [0.5, 0.1, 0.08]
"""


def _hull_of_box_l2() -> str:
    """L2 as the hull of BOX_L2's eight corners (the same solid), points given in frame 1 about xyz."""
    corners = [[sx * 0.25, sy * 0.05, sz * 0.04] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    return (
        '\n[[links]]\nname = "L2"\nshape = "hull"\nframe = 1\nxyz = [0.25, 0.0, 0.0]\nrpy = [0.0, 0.0, 10.0]\n'
        f"points = {corners}\n"
    )


def test_a_hull_link_shape_rides_on_its_frame_and_measures_as_the_box_it_spans(tmp_path):
    """A link shape may be a convex hull (points in its frame, placed by xyz/rpy): the hull of a
    box's corners is that box, so at random states every pair's distance is the box's."""
    wall = '[[obstacles]]\nname = "wall"\nshape = "box"\nxyz = [1.1, 0.0, 0.3]\nsize = [0.1, 1.0, 1.0]\n'
    post = '[[obstacles]]\nname = "post"\nshape = "cylinder"\nfrom = [0.3, 0.6, 0.0]\nto = [0.3, 0.6, 0.6]\nradius = 0.05\n'
    (tmp_path / "box").mkdir()
    boxed = load_cell(_cell(tmp_path / "box", _planar_with(BOX_L2), wall + post))
    hulled = load_cell(_cell(tmp_path, _planar_with(_hull_of_box_l2()), wall + post))
    assert dict(zip(hulled.shape_names, hulled.shape_kinds))["a/L2"].label == "hull"
    rng = np.random.default_rng(7)
    states = np.vstack([np.zeros(3), rng.uniform(-2.5, 2.5, size=(200, 3))])
    for q in states:
        a = {(p.a, p.b): p.distance for p in check(boxed, q, explain=True).pairs}
        b = {(p.a, p.b): p.distance for p in check(hulled, q, explain=True).pairs}
        assert a.keys() == b.keys()
        for key in a:
            assert b[key] == pytest.approx(a[key], abs=1e-9), (q, key)
    hull = next(s for s in world_shapes(hulled, np.radians([90.0, 0.0, 0.0])) if s.name == "a/L2")
    # joint 1 at 90 deg: frame 1 at (0, 0.5, 0.3), turned 90 deg about z; the hull's xyz (0.25, 0, 0)
    # in it, and its corner (+0.25, +0.05, +0.04) turned 10 deg more
    c, s_ = np.cos(np.radians(100.0)), np.sin(np.radians(100.0))
    expect = np.array([0.0, 0.5, 0.3]) + np.array([0.0, 0.25, 0.0]) + [0.25 * c - 0.05 * s_, 0.25 * s_ + 0.05 * c, 0.04]
    assert min(np.linalg.norm(np.array(hull.points) - expect, axis=1)) < 1e-12
    wall_at_home = next(p for p in check(hulled, np.zeros(3), explain=True).pairs if (p.a, p.b) == ("a/L2", "obstacle/wall"))
    assert wall_at_home.relation.label == "hull" and wall_at_home.distance > 0.0


def test_a_flat_hull_link_shape_names_its_field(tmp_path):
    flat = _hull_of_box_l2().replace("points = [", "points = [[0.0, 0.0, 0.5], ").split("points =")[0]
    flat += "points = [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0]]\n"
    with pytest.raises(ModelError) as info:
        load_robot(_cell(tmp_path, _planar_with(flat)).parent / "arm.toml")
    assert info.value.field == "links[1].points" and "one plane" in str(info.value)
    with pytest.raises(ModelError, match=r"links\[1\]\.size.*hull takes"):
        load_robot(_cell(tmp_path, _planar_with(_hull_of_box_l2() + "size = [1, 1, 1]\n")).parent / "arm.toml")


# --- static pairs ---------------------------------------------------------------------------

BOLTED = DATA / "ur5_urdf.toml"  # the UR5 of example-robot-data as `beatguard import urdf` wrote it
UPRIGHT = np.radians([0.0, -90.0, 0.0, -90.0, 0.0, 0.0])


def _bolted(tmp_path, extra: str = "") -> object:
    (tmp_path / "ur5.toml").write_text(BOLTED.read_text())
    cell = tmp_path / "bolted.toml"
    cell.write_text('[cell]\nname = "bolted"\n[[robots]]\nname = "arm"\nmodel = "ur5.toml"\n' + extra)
    return load_cell(cell)


def test_a_robot_bolted_to_its_table_is_not_in_collision_with_it(tmp_path):
    cell = _bolted(tmp_path)
    # the base's covering shape reaches below the mounting plane: a fact of the model, no motion
    static = {(a, b): d for a, b, d in cell.static_pairs}
    assert static[("arm/base_link", "platform")] < -0.05
    assert ("arm/base_link", "platform") not in cell.pair_names
    note = [n for n in cell_notices(cell) if "arm/base_link - platform" in n]
    assert len(note) == 1 and re.search(r"overlap \d+\.\d mm", note[0]) and "not checked" in note[0]
    # a static pair is never named in a verdict; moving links are still checked against the platform
    assert ("arm/shoulder_link", "platform") in cell.pair_names
    rng = np.random.default_rng(3)
    states = rng.uniform(cell.lower, cell.upper, size=(300, cell.n_joints))
    for q in states[:60]:
        v = check(cell, q)
        assert all("base_link" not in (p.a, p.b) or "platform" not in (p.a, p.b) for p in v.collisions)
    # the wrist folded down into the table still collides with it
    down = np.radians([0.0, 10.0, 0.0, -90.0, 0.0, 0.0])
    verdict = check(cell, down)
    assert verdict.status == CheckStatus.COLLISION and any(p.b == "platform" for p in verdict.collisions)
    batch = check_batch(cell, states)
    assert (batch.status == CheckStatus.COLLISION).any()  # the matrix still has the moving pairs


def test_static_pairs_are_listed_by_matrix_and_info(tmp_path, capsys):
    cell = _bolted(tmp_path, '[[obstacles]]\nname = "post"\nshape = "box"\nxyz = [0.5, 0.5, 0.5]\nsize = [0.1, 0.1, 1.0]\n')
    names = {(a, b) for a, b, _ in cell.static_pairs}
    assert {("arm/base_link", "platform"), ("arm/base_link", "obstacle/post")} <= names
    assert main(["matrix", cell.file, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    static = {(p["a"], p["b"]): p["distance"] for p in data["static_pairs"]}
    assert static[("arm/base_link", "platform")] < 0 and static[("arm/base_link", "obstacle/post")] > 0
    assert ["arm/base_link", "platform"] not in data["pairs"]
    assert main(["matrix", cell.file]) == 0
    assert "static pairs, not checked" in capsys.readouterr().out
    # the check says it once on stderr, and answers for the moving pairs
    assert main(["check", cell.file, "--q", ",".join(map(str, UPRIGHT))]) in (0, 1)
    err = capsys.readouterr().err
    assert err.count("static pair arm/base_link - platform") == 1


def test_static_pairs_of_two_robots_and_moving_pairs_stay():
    cell = load_cell(DATA / "dual_ur5_urdf.toml")
    static = {(a, b) for a, b, _ in cell.static_pairs}
    assert ("left/base_link", "right/base_link") in static  # two fixed bases
    assert not any("shoulder" in a or "shoulder" in b for a, b in static)
    # with the static pairs gone, nothing in the matrix has a zero sweep
    assert (cell.arrays.pair_sweep.max(axis=1) > 0).all()


# --- provenance ------------------------------------------------------------------------------


def test_every_built_in_robot_states_its_geometry(capsys):
    from beatguard import robots as robot_files

    for rid in robot_files.robot_ids():
        text = robot_files.robot_file(rid).read_text()
        assert re.search(r'^geometry = "(covering|paper)"', text, re.M), rid
    assert load_robot("ur5-paper").geometry == Geometry.PAPER
    assert main(["robots", "--json"]) == 0
    listed = {r["id"]: r["geometry"] for r in json.loads(capsys.readouterr().out)["robots"]}
    assert listed["sr10c"] == "paper" and set(listed.values()) <= {"covering", "paper"}
    assert main(["info", "sr10c", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["robots"][0]["geometry"] == "paper"
    assert listed["ur5"] == "covering" and load_robot("ur5").geometry == Geometry.COVERING
    from beatguard.service.cli import common as cli_common

    cli_common._told.discard(load_cell("sr10c").file)  # told once per process: other tests may have run it
    assert main(["check", "sr10c", "--pose", "home"]) in (0, 1)
    assert main(["check", "sr10c", "--pose", "home"]) in (0, 1)
    err = capsys.readouterr().err
    assert err.count("paper geometry") == 1  # twice checked, told once
    cli_common._told.discard(load_cell("dual-ur5").file)
    assert main(["check", "dual-ur5", "--pose", "home"]) == 0
    assert "paper geometry" not in capsys.readouterr().err  # the built-in UR5 covers the real arm


def test_a_robot_file_without_geometry_is_unverified(tmp_path):
    assert load_robot(_cell(tmp_path, PLANAR).parent / "arm.toml").geometry == Geometry.UNVERIFIED
    bad = tmp_path / "bad.toml"  # (a robot file once loaded is not read again in a process)
    bad.write_text(PLANAR.replace('source = "test fixture"', 'source = "test fixture"\ngeometry = "exact"'))
    with pytest.raises(ModelError, match=r"robot\.geometry.*covering, paper, unverified"):
        load_robot(bad)


# --- cylinders and hulls in cell files and loads --------------------------------------------------

CAN = '[[obstacles]]\nname = "can"\nshape = "cylinder"\nfrom = [1.2, 0.0, 0.0]\nto = [1.2, 0.0, 0.3]\nradius = 0.04\n'
HULL = """[[obstacles]]
name = "wedge"
shape = "hull"
xyz = [0.6, 0.6, 0.0]
rpy = [0.0, 0.0, 90.0]
points = [[0, 0, 0], [0.2, 0, 0], [0, 0.2, 0], [0, 0, 0.2], [0.1, 0.05, 0.05]]
"""


def test_cylinder_and_hull_obstacles_load_in_the_world(tmp_path):
    cell = load_cell(_cell(tmp_path, PLANAR, CAN + HULL))
    kinds = dict(zip(cell.shape_names, cell.shape_kinds))
    assert kinds["obstacle/can"].label == "cylinder" and kinds["obstacle/wedge"].label == "hull"
    shapes = {s.name: s for s in world_shapes(cell, cell.home)}
    np.testing.assert_allclose(shapes["obstacle/can"].a, (1.2, 0.0, 0.0))
    wedge = np.array(shapes["obstacle/wedge"].points)
    np.testing.assert_allclose(wedge[1], (0.6, 0.8, 0.0), atol=1e-12)  # (0.2, 0, 0) turned 90 deg about z
    assert cell.arrays.shape_f.shape[1] >= 5 + 3 * 5


@pytest.mark.parametrize(
    "entry, field, message",
    [
        (CAN.replace("to = [1.2, 0.0, 0.3]", "to = [1.2, 0.0, 0.0]"), "obstacles[0].to", "two ends must differ"),
        (CAN.replace("radius = 0.04", "radius = -0.04"), "obstacles[0].radius", ""),
        (CAN + "size = [1, 1, 1]\n", "obstacles[0].size", "cylinder obstacle takes"),
        (
            HULL.replace(
                "points = [[0, 0, 0], [0.2, 0, 0], [0, 0.2, 0], [0, 0, 0.2], [0.1, 0.05, 0.05]]",
                "points = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]",
            ),
            "obstacles[0].points",
            "one plane",
        ),
        (HULL.replace("[0.1, 0.05, 0.05]", '[0.1, "x", 0.05]'), "obstacles[0].points[4]", ""),
        (
            HULL.replace(
                "points = [[0, 0, 0], [0.2, 0, 0], [0, 0.2, 0], [0, 0, 0.2], [0.1, 0.05, 0.05]]", "points = [[0, 0, 0]]"
            ),
            "obstacles[0].points",
            "4..64",
        ),
        ('[[obstacles]]\nname = ""\nshape = "box"\nsize = [1, 1, 1]\n', "obstacles[0].name", "empty"),
    ],
)
def test_bad_cylinder_and_hull_entries_name_the_field(tmp_path, entry, field, message):
    with pytest.raises(ModelError) as info:
        load_cell(_cell(tmp_path, PLANAR, entry))
    assert info.value.field == field and message in str(info.value)


def test_a_cylinder_load_rides_on_the_flange(tmp_path):
    cell = load_cell(_cell(tmp_path, PLANAR))
    loads = parse_loads(
        [
            {
                "name": "can",
                "robot": "a",
                "shape": "cylinder",
                "radius": 0.03,
                "length": 0.2,
                "xyz": [0.05, 0, 0],
                "rpy": [0, 90, 0],
            }
        ],
        cell,
    )
    carried = cell.with_loads(loads)
    shapes = {s.name: s for s in world_shapes(carried, np.zeros(3))}
    can = shapes["a/can"]
    # the flange (frame 3) at x = 1.4, z = 0.3 stretched out; the can's axis along the flange x (rpy y 90)
    np.testing.assert_allclose(sorted([can.a[0], can.b[0]]), [1.35, 1.55], atol=1e-12)
    # the incremental attachment gives the tables a full compile gives
    from beatguard.compilation import compile_cell

    full = compile_cell(__import__("dataclasses").replace(cell.spec, loads=loads))
    for name in ("shape_i", "shape_f", "pairs", "reach", "pair_sweep"):
        np.testing.assert_array_equal(getattr(carried.arrays, name), getattr(full.arrays, name), err_msg=name)
    with pytest.raises(ModelError, match="length"):
        parse_loads([{"name": "can", "robot": "a", "shape": "cylinder", "radius": 0.03}], cell)
    with pytest.raises(ModelError, match="cylinder load takes"):
        parse_loads([{"name": "can", "robot": "a", "shape": "cylinder", "radius": 0.03, "length": 0.1, "size": [1, 1, 1]}], cell)


def test_group_spheres_prune_without_changing_a_verdict_or_a_minimum():
    """Pairs between two links of several shapes are skipped by their groups' spheres first: the
    verdicts and minima are those of computing every pair exactly."""
    from beatguard import CheckMode
    from beatguard._core import detection
    from beatguard._core.layout import (
        GROUP_BOX_CENTER,
        GROUP_BOX_HALF,
        GROUP_SPHERE,
        GROUP_SPHERE_RADIUS,
        PAIR_RUN_END,
        SHAPE_GROUP,
        SPHERE_WIDTH,
    )

    cell = load_cell(DATA / "shapes_cell.toml")
    a = cell.arrays
    runs = a.pairs[:, PAIR_RUN_END] - np.arange(len(a.pairs))
    assert runs.max() >= 4  # L2 (3 shapes) against L2 of the other arm: 9 pairs in one run
    rng = np.random.default_rng(5)
    states = rng.uniform(cell.lower, cell.upper, size=(400, cell.n_joints))
    exact = np.array([min(p.distance for p in check(cell, q, explain=True).pairs) for q in states])
    verdict = check_batch(cell, states)
    minimum = check_batch(cell, states, mode=CheckMode.MINIMUM)
    np.testing.assert_array_equal(verdict.status == CheckStatus.VALID, exact >= cell.margin)
    np.testing.assert_array_equal(minimum.distance, exact)
    assert 0.1 < (exact >= cell.margin).mean() < 0.95  # both verdicts occur
    # every group sphere holds its shapes (the balls whose hull holds each: capsule ends, box
    # corners), compiled or computed per state, and so does every compiled group box
    from beatguard.compilation import _shape_points

    frames = a.fixed_frames.copy()
    world = np.zeros(a.shape_f.shape)
    spheres = np.zeros((len(a.shape_i), SPHERE_WIDTH))
    compiled = 0
    for q in states[:50]:
        detection.forward_kinematics(q, a.joint_i, a.joint_f, frames)
        detection.world_shapes_kernel(frames, a.shape_i, a.shape_f, world, spheres)
        for s, g in enumerate(a.shape_i[:, SHAPE_GROUP]):
            if np.isinf(spheres[g, GROUP_SPHERE + 3]):
                continue
            points, radii = _shape_points(a.shape_i[s : s + 1, 0], world[s : s + 1])
            reach = np.linalg.norm(points - spheres[g, GROUP_SPHERE : GROUP_SPHERE + 3], axis=1) + radii
            assert reach.max() <= spheres[g, GROUP_SPHERE + 3] + 1e-12
            if a.shape_f[g, GROUP_SPHERE_RADIUS] >= 0:  # and its compiled box, square to its frame
                compiled += 1
                f = frames[a.shape_i[g, 1]]
                box_c = f[:, :3] @ a.shape_f[g, GROUP_BOX_CENTER:][:3] + f[:, 3]
                local = np.abs((points - box_c) @ f[:, :3]) + radii[:, None]
                assert (local <= a.shape_f[g, GROUP_BOX_HALF:][:3] + 1e-12).all()
    assert compiled > 0


def test_the_minimum_sweep_leaves_every_pair_a_lower_bound_and_every_run_that_matters_exact():
    """MODE_MINIMUM, run by run: every pair's distance left in `pair_d` is a lower bound of its
    exact one (the motion certificate builds on them; to the iterative distances' 1e-11 m); a
    run (link pair) whose exact smallest is below the margin or is the state's minimum keeps
    that smallest exactly; a pair not computed keeps a bound that could not change the verdict:
    >= the margin and the minimum, or >= its run's smallest."""
    from beatguard._core import detection
    from beatguard._core.layout import MODE_ALL, MODE_MINIMUM, PAIR_RUN_END

    cell = load_cell(DATA / "shapes_cell.toml")
    a = cell.arrays
    rng = np.random.default_rng(17)
    states = rng.uniform(cell.lower, cell.upper, size=(600, cell.n_joints))
    n, p = states.shape[0], a.pairs.shape[0]
    out = {}
    for mode in (MODE_ALL, MODE_MINIMUM):
        st, d, pr, pair_d = np.empty(n, np.int8), np.empty(n), np.empty(n, np.int64), np.empty((n, p))
        detection.check_batch_kernel(
            states,
            a.joint_i,
            a.joint_f,
            a.fixed_frames,
            a.shape_i,
            a.shape_f,
            a.pairs,
            mode,
            margin_table(cell),
            st,
            d,
            pr,
            pair_d,
        )
        out[mode] = d, pair_d
    (d_all, exact), (d_min, pruned) = out[MODE_ALL], out[MODE_MINIMUM]
    np.testing.assert_array_equal(d_min, d_all)
    wrong = np.argwhere(~(pruned <= exact + 1e-11))  # cylinders' iterative distances agree to GJK's tolerance
    kinds = a.shape_i[:, 0]
    assert len(wrong) == 0, [
        (
            int(s),
            int(k),
            float(pruned[s, k]),
            float(exact[s, k]),
            a.pairs[k].tolist(),
            int(kinds[a.pairs[k, 0]]),
            int(kinds[a.pairs[k, 1]]),
        )
        for s, k in wrong[:8]
    ]
    starts = np.flatnonzero(np.r_[True, a.pairs[1:, PAIR_RUN_END] != a.pairs[:-1, PAIR_RUN_END]])
    skipped_whole = 0
    for s in starts:
        e = a.pairs[s, PAIR_RUN_END]
        run_exact, run_pruned = exact[:, s:e].min(axis=1), pruned[:, s:e].min(axis=1)
        matters = (run_exact < cell.margin) | (run_exact == d_all)
        np.testing.assert_array_equal(run_pruned[matters], run_exact[matters])
        bound = pruned[:, s:e] != exact[:, s:e]
        fine = ((pruned[:, s:e] >= cell.margin) & (pruned[:, s:e] >= d_all[:, None])) | (pruned[:, s:e] >= run_exact[:, None])
        assert fine[bound].all()
        if e > s + 1:
            skipped_whole += int(((pruned[:, s:e] == pruned[:, s : s + 1]).all(axis=1) & ~matters).sum())
    assert skipped_whole > 0  # runs of several pairs were skipped on their groups' bound alone


def test_a_link_pair_reports_its_closest_shapes_exactly_although_other_shape_pairs_are_skipped():
    """In a run of shape pairs (two links of several shapes), a shape pair that cannot come below
    the run's closest so far is skipped: every colliding link pair is still reported once, at
    the exact smallest distance of its shapes (as computing every pair gives), by its closest
    shapes, and the verdict's minimum and closest pair are exact."""
    cell = load_cell(DATA / "shapes_cell.toml")
    rng = np.random.default_rng(9)
    states = rng.uniform(cell.lower, cell.upper, size=(900, cell.n_joints))
    several = 0
    for q in states:
        every = check(cell, q, explain=True)
        fast = check(cell, q)
        links: dict = {}
        for p in every.pairs:
            key = (p.a, p.b)
            if key not in links or p.distance < links[key].distance:
                links[key] = p
        want = {k: p for k, p in links.items() if p.distance < cell.margin}
        got = {(p.a, p.b): p for p in fast.collisions}
        assert set(got) == set(want)
        for k, p in got.items():
            assert p.distance == want[k].distance
            assert (p.a_shape, p.b_shape) == (want[k].a_shape, want[k].b_shape)
        assert fast.min_distance == every.min_distance
        assert fast.status == every.status
        several += sum(1 for p in fast.collisions if p.a_shape >= 0 and p.b_shape >= 0)
    assert several >= 20  # link pairs of several shapes on both sides collide, many times
