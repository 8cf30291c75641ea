"""Obstacles that change (`Cell.with_obstacles`): attaching them to a skeleton of the cell without
obstacles gives exactly the cell a full compile gives (every table, the names, the matrix, the
static pairs, the digest), with loads, hulls and a platform; dicts are read as a cell file's
`[[obstacles]]` entries are, errors naming the field."""

from __future__ import annotations

import math
import shutil
from dataclasses import replace

import numpy as np
import pytest
from beatguard import BadInput, ModelError, cell_digest, cell_from_dict, check, load_cell, parse_loads
from beatguard import robots as robot_files
from beatguard.compilation import compile_cell
from beatguard.loading import parse_obstacles
from beatguard.model import ShapeKind, ShapeSpec
from conftest import DATA
from test_loads import assert_same_cell, random_loads

FILES = {"planar": "planar_cell.toml", "tree": "tree_cell.toml", "shapes": "shapes_cell.toml", "urdf": "dual_ur5_urdf.toml"}
CELLS = [*robot_files.cell_ids(), *FILES]


def _cell(cell_id: str):
    return load_cell(DATA / FILES[cell_id]) if cell_id in FILES else load_cell(cell_id)


def _pose(rng: np.random.Generator, centre) -> dict:
    out = {"xyz": (np.asarray(centre) + rng.uniform(-0.6, 0.6, 3)).tolist()}
    if rng.random() < 0.5:
        out["quat"] = rng.normal(size=4).tolist()  # normalised by the reader
    else:
        out["rpy"] = rng.uniform(-180.0, 180.0, 3).tolist()
    return out


def random_obstacle(rng: np.random.Generator, name: str, centre) -> dict:
    """An `[[obstacles]]` entry of a random kind, size and pose near `centre` (deg)."""
    kind = ["box", "sphere", "capsule", "cylinder", "hull"][int(rng.integers(5))]
    if kind in ("capsule", "cylinder"):
        a = np.asarray(centre) + rng.uniform(-0.6, 0.6, 3)
        return {"name": name, "shape": kind, "from": a.tolist(), "to": (a + rng.uniform(-0.4, 0.4, 3)).tolist(), "radius": 0.05}
    out = {"name": name, "shape": kind, **_pose(rng, centre)}
    if kind == "box":
        out["size"] = rng.uniform(0.02, 0.6, 3).tolist()
    elif kind == "sphere":
        out["radius"] = float(rng.uniform(0.01, 0.3))
    else:  # from 4 to 64 vertices: hulls narrower and wider than the cell's own rows
        out["points"] = (rng.normal(size=(int(rng.integers(4, 65)), 3)) * 0.15).tolist()
    return out


def random_obstacles(rng: np.random.Generator, cell, extra: int) -> list:
    """The cell's own obstacles (their names kept: a cell's overrides may name them) each of a new
    kind and pose, as dicts or as the model's obstacles, and `extra` new ones, in random order."""
    centres = [r.base.xyz for r in cell.robots]
    names = [o.name for o in cell.obstacles] + [f"extra{m}" for m in range(extra)]
    out = []
    for name in names:
        entry = random_obstacle(rng, name, centres[int(rng.integers(len(centres)))])
        out.append(entry if rng.random() < 0.5 else parse_obstacles([entry])[0])
    keep = len(cell.obstacles)
    return out[:keep] + [out[keep + i] for i in rng.permutation(extra)]


def full_compile(cell, obstacles, loads=None):
    spec = replace(cell.spec, obstacles=parse_obstacles(obstacles))
    return compile_cell(spec if loads is None else replace(spec, loads=loads))


def assert_identical(attached, full) -> None:
    assert_same_cell(attached, full)
    assert attached == full  # the spec, every name, part and pair, the static pairs and their distances
    assert attached.obstacles == full.obstacles and attached.static_pairs == full.static_pairs
    assert cell_digest(attached) == cell_digest(full)


@pytest.mark.parametrize("cell_id", CELLS)
def test_attached_obstacles_equal_a_full_compile(cell_id):
    cell = _cell(cell_id)
    rng = np.random.default_rng(sum(map(ord, cell_id)))
    for trial in range(25):
        obstacles = random_obstacles(rng, cell, trial % 4)
        assert_identical(cell.with_obstacles(obstacles), full_compile(cell, obstacles))
    # Obstacles replaced on a cell whose obstacles were replaced already: the same again.
    twice = cell.with_obstacles(random_obstacles(rng, cell, 2))
    obstacles = random_obstacles(rng, cell, 3)
    assert_identical(twice.with_obstacles(obstacles), full_compile(cell, obstacles))
    assert_identical(cell.with_obstacles(cell.obstacles), cell)  # its own obstacles: the cell itself


def test_obstacles_removed_or_none_and_signed_zeros():
    cell = load_cell("dual-ur5")
    assert_identical(cell.with_obstacles([]), full_compile(cell, []))
    assert not any(n.startswith("obstacle/") for n in cell.with_obstacles(()).shape_names)
    box = {"name": "b", "shape": "box", "xyz": [0.0, 0.3, -0.5], "size": [0.1, 0.1, 0.1]}
    for xyz in ([0.0, 0.3, -0.5], [-0.0, 0.3, -0.5], [0.0, 0.3, -0.5]):  # -0.0 is other bytes in the tables
        obstacles = [box | {"xyz": xyz}]
        assert_identical(cell.with_obstacles(obstacles), full_compile(cell, obstacles))


@pytest.mark.parametrize("cell_id", ["dual-ur5", "shapes", "tree"])
def test_loads_then_obstacles_and_obstacles_then_loads(cell_id):
    cell = _cell(cell_id)
    rng = np.random.default_rng(11)
    for trial in range(8):
        loads = parse_loads(random_loads(rng, cell, trial % 3), cell, angle_unit="rad")
        obstacles = random_obstacles(rng, cell, 1 + trial % 3)
        full = full_compile(cell, obstacles, loads)
        assert_identical(cell.with_loads(loads).with_obstacles(obstacles), full)
        assert_identical(cell.with_obstacles(obstacles).with_loads(loads), full)


def test_attached_obstacles_give_the_verdicts_of_a_full_compile():
    cell = load_cell("dual-ur5")
    rng = np.random.default_rng(4)
    states = rng.uniform(cell.lower, cell.upper, size=(150, cell.n_joints))
    for _ in range(4):
        obstacles = random_obstacles(rng, cell, 2)
        attached, full = cell.with_obstacles(obstacles), full_compile(cell, obstacles)
        for q in states:
            a, b = check(attached, q), check(full, q)
            assert (a.status, a.min_distance, a.collisions) == (b.status, b.min_distance, b.collisions)


def test_an_obstacle_moved_into_the_arm_is_a_collision():
    cell = load_cell("dual-ur5")
    assert check(cell, cell.home).status.label == "valid"
    hand = cell.with_obstacles([*cell.obstacles, {"name": "crate", "shape": "box", "xyz": [0.0, 0.3, -0.8], "size": [0.3] * 3}])
    verdict = check(hand, cell.home)
    assert verdict.status.label == "collision"
    assert {"obstacle/crate"} <= {n for p in verdict.collisions for n in (p.a, p.b)}
    moved = hand.with_obstacles([*cell.obstacles, {"name": "crate", "shape": "box", "xyz": [2.0, 2.0, 0.0], "size": [0.3] * 3}])
    assert check(moved, cell.home).status.label == "valid"
    assert check(cell, cell.home).status.label == "valid"  # the cell itself is unchanged


def test_only_the_obstacle_rows_are_compiled():
    cell = load_cell("dual-ur5")
    first = cell.with_obstacles([{"name": "a", "shape": "sphere", "xyz": [1, 1, 1], "radius": 0.1}])
    second = cell.with_obstacles([{"name": "b", "shape": "box", "xyz": [1, 1, 0], "size": [0.1, 0.2, 0.3]}])
    third = second.with_obstacles(cell.obstacles)  # the skeleton of `second` is the cell's
    for name in ("joint_i", "joint_f", "fixed_frames"):  # shared, not compiled again
        assert getattr(first.arrays, name) is getattr(second.arrays, name) is getattr(third.arrays, name)
    assert first.arrays.shape_i is not second.arrays.shape_i


def test_the_dict_form_is_the_cell_files_form():
    """Obstacles given as dicts are the same obstacles as those of a file (quaternions, hulls
    placed by their pose, the angle unit), so the same cell and digest."""
    obstacles = [
        {"name": "post", "shape": "capsule", "from": [0.5, 0.3, 0], "to": [0.5, 0.3, 0.6], "radius": 0.04},
        {"name": "tray", "shape": "box", "xyz": [0.45, -0.3, 0.05], "quat": [0, 0, 0.38268, 0.92388], "size": [0.3, 0.2, 0.1]},
        {"name": "can", "shape": "cylinder", "from": [-0.4, 0.2, 0], "to": [-0.4, 0.2, 0.3], "radius": 0.05},
        {"name": "ball", "shape": "sphere", "xyz": [-0.5, -0.5, 0.4], "radius": 0.1},
        {
            "name": "wedge",
            "shape": "hull",
            "xyz": [0.0, 0.6, 0.2],
            "rpy": [10.0, 0.0, 30.0],
            "points": [[-0.1, -0.1, -0.1], [0.1, -0.1, -0.1], [-0.1, 0.1, -0.1], [0.1, 0.1, -0.1], [0.0, 0.0, 0.15]],
        },
    ]
    data = {"angle_unit": "deg", "cell": {"name": "coded"}, "robots": [{"name": "arm", "model": "ur5"}]}
    bare, built = cell_from_dict(data), cell_from_dict(data | {"obstacles": obstacles})
    assert_identical(bare.with_obstacles(obstacles), built)
    assert cell_digest(bare.with_obstacles(built.obstacles)) == cell_digest(built)  # the model's obstacles
    in_rad = [o | {"rpy": np.radians(o["rpy"]).tolist()} if "rpy" in o else o for o in obstacles]
    assert cell_digest(bare.with_obstacles(in_rad, angle_unit="rad")) == cell_digest(built)
    assert cell_digest(bare.with_obstacles(in_rad)) != cell_digest(built)  # rpy read in degrees by default


@pytest.mark.parametrize(
    ("obstacles", "field"),
    [
        ([{"name": "p", "shape": "sphere", "xyz": [0, 0, 1], "radius": -0.1}], "obstacles[0].radius"),
        ([{"name": "p", "shape": "sphere", "radius": 0.1, "colour": "red"}], "obstacles[0]"),
        ([{"name": "p", "shape": "cone", "radius": 0.1}], "obstacles[0].shape"),
        ([{"name": "p", "shape": "box", "size": [1, 1, 1]}, {"name": "q", "shape": "box", "size": [1, 1]}], "obstacles[1].size"),
        ([{"name": "p", "shape": "box", "size": [1, 1, 1], "rpy": [0, 0, 0], "quat": [0, 0, 0, 1]}], "obstacles[0].quat"),
        ([{"name": "p", "shape": "box", "size": [1, 1, 1], "quat": [0, 0, 0, 0]}], "obstacles[0].quat"),
        ([{"name": "p", "shape": "sphere", "radius": 0.1, "from": [0, 0, 0]}], "obstacles[0].from"),
        ([{"name": "p", "shape": "hull", "points": [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]}], "obstacles[0].points"),
        ([{"name": "p", "shape": "cylinder", "from": [0, 0, 0], "to": [0, 0, 0], "radius": 0.1}], "obstacles[0].to"),
        ([{"name": "a/b", "shape": "sphere", "radius": 0.1}], "obstacles[0].name"),
        ([{"shape": "sphere", "radius": 0.1}], "obstacles[0].name"),
        ([{"name": "p", "shape": "sphere", "radius": 0.1}, {"name": "p", "shape": "sphere", "radius": 0.2}], "obstacles[1].name"),
        ([{"name": "p", "shape": "sphere", "radius": math.nan}], "obstacles[0].radius"),
        ([{"name": "p", "shape": "sphere", "radius": 0.1}, 3], "obstacles[1]"),
        ({"name": "p", "shape": "sphere", "radius": 0.1}, "obstacles"),
        ("obstacles", "obstacles"),
        ([ShapeSpec(name="p", kind=ShapeKind.SPHERE, frame=3, frame_b=3, radius=0.1)], "obstacles[0]"),
        ([ShapeSpec(name="p", kind=ShapeKind.PLANE)], "obstacles[0].shape"),
        ([ShapeSpec(name="p", kind=2, half_extents=(0.1,) * 3)], "obstacles[0].shape"),  # a code, not a ShapeKind
        ([ShapeSpec(name="p", kind=ShapeKind.SPHERE, radius=0.0)], "obstacles[0].radius"),
        (
            [ShapeSpec(name="p", kind=ShapeKind.BOX, half_extents=(0.1,) * 3, rotation=(2.0,) + (0.0,) * 8)],
            "obstacles[0].rotation",
        ),
        ([ShapeSpec(name="p", kind=ShapeKind.BOX, xyz=(0.0, math.inf, 0.0), half_extents=(0.1,) * 3)], "obstacles[0]"),
        ([ShapeSpec(name="p", kind=ShapeKind.HULL, points=((0.0, 0.0, 0.0),) * 3)], "obstacles[0].points"),
        ([ShapeSpec(name="", kind=ShapeKind.SPHERE, radius=0.1)], "obstacles[0].name"),
    ],
)
def test_bad_obstacles_name_the_field(obstacles, field):
    cell = load_cell("dual-ur5")
    with pytest.raises(BadInput) as err:
        cell.with_obstacles(obstacles)
    assert err.value.field == field, str(err.value)
    assert "Traceback" not in str(err.value)


def test_a_bad_angle_unit_is_refused():
    with pytest.raises(BadInput) as err:
        load_cell("dual-ur5").with_obstacles([], angle_unit="grad")
    assert err.value.field == "angle_unit"


def test_a_cell_whose_overrides_name_an_obstacle_is_recompiled_whole(tmp_path):
    for f in ("planar.toml", "planar_cell.toml"):
        shutil.copy(DATA / f, tmp_path / f)
    path = tmp_path / "planar_cell.toml"
    cell = load_cell(path)
    name = cell.obstacles[0].name
    path.write_text(path.read_text() + f'\n[collision]\nallow = [["obstacle/{name}", "a/L2"]]\n')
    cell = load_cell(path)
    assert frozenset((f"obstacle/{name}", "a/L2")) not in {frozenset(p) for p in cell.pair_names}
    moved = [{"name": name, "shape": "sphere", "xyz": [0.3, 0.2, 0.4], "radius": 0.05}]
    attached = cell.with_obstacles(moved)
    assert_identical(attached, full_compile(cell, moved))
    assert frozenset((f"obstacle/{name}", "a/L2")) not in {frozenset(p) for p in attached.pair_names}
    with pytest.raises(ModelError) as err:  # the override names an obstacle the new ones do not have
        cell.with_obstacles([{"name": "other", "shape": "sphere", "xyz": [0.3, 0.2, 0.4], "radius": 0.05}])
    assert err.value.field == "collision.allow" and f"obstacle/{name}" in str(err.value)
