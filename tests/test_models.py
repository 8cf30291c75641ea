"""Loading robot and cell files: good files compile, bad ones name the file and the field."""

import math
import shutil

import numpy as np
import pytest
from beatguard import BadInput, ModelError, load_cell, load_robot, parse_loads
from conftest import DATA


def test_planar_robot_loads_in_si_units():
    robot = load_robot(DATA / "planar.toml")
    assert robot.n_joints == 3
    assert robot.joints[0].upper == pytest.approx(math.radians(170))
    assert robot.joints[0].max_velocity == pytest.approx(math.radians(90))
    assert [link.name for link in robot.links] == ["L1", "L2", "L3"]


def test_cell_names_and_state_order(planar_cell):
    assert planar_cell.joint_names == ("a/j1", "a/j2", "a/j3", "b/j1", "b/j2", "b/j3")
    assert planar_cell.shape_names == ("a/L1", "a/L2", "a/L3", "b/L1", "b/L2", "b/L3", "a/load", "obstacle/post", "platform")
    assert planar_cell.margin == 0.01 and planar_cell.beat == 0.004


def test_collision_matrix_rules(planar_cell):
    pairs = {frozenset(p) for p in planar_cell.pair_names}
    assert frozenset(("a/L1", "a/L3")) in pairs  # non-adjacent
    assert frozenset(("a/L1", "a/L2")) not in pairs  # adjacent
    assert frozenset(("a/L1", "b/L1")) in pairs  # cross-arm
    assert frozenset(("a/load", "a/L3")) not in pairs  # the load is mounted on L3
    assert frozenset(("a/load", "a/L1")) in pairs
    assert frozenset(("a/load", "b/L3")) in pairs
    assert frozenset(("a/load", "platform")) in pairs
    assert frozenset(("obstacle/post", "platform")) not in pairs
    assert frozenset(("obstacle/post", "b/L2")) in pairs


def _write_variant(tmp_path, name, old, new):
    for f in ("planar.toml", "planar_cell.toml"):
        shutil.copy(DATA / f, tmp_path / f)
    path = tmp_path / name
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))
    return tmp_path / "planar_cell.toml"


@pytest.mark.parametrize(
    "file, old, new, field",
    [
        ("planar.toml", 'convention = "standard"', 'convention = "weird"', "robot.convention"),
        ("planar.toml", 'convention = "standard"', "", "robot.convention"),
        ("planar.toml", "a = 0.5\n", 'a = "x"\n', "joints[0].a"),
        ("planar.toml", "range = [-170.0, 170.0]", "range = [170.0, -170.0]", "joints[0].range"),
        ("planar.toml", "range = [-170.0, 170.0]", "range = [-170.0]", "joints[0].range"),
        ("planar.toml", "max_velocity = 90.0", "max_velocity = -1.0", "joints[0].max_velocity"),
        ("planar.toml", "max_jerk = 900.0", "max_jerk = 900.0\nspeed = 3", "joints[0]"),
        ("planar.toml", "radius = 0.05", "radius = 0.0", "links[0].radius"),
        ("planar.toml", "to = { frame = 1 }", "to = { frame = 9 }", "links[0].to.frame"),
        ("planar.toml", 'links = ["L3"]', 'links = ["L9"]', "flange.links"),
        ("planar_cell.toml", 'model = "planar.toml"', 'model = "nosuchrobot"', "robots[0].model"),
        ("planar_cell.toml", 'shape = "box"', 'shape = "cone"', "loads[0].shape"),
        ("planar_cell.toml", 'robot = "a"', 'robot = "z"', "loads[0].robot"),
        ("planar_cell.toml", "size = [0.1, 0.1, 0.1]", "size = [0.1, 0.1]", "loads[0].size"),
        ("planar_cell.toml", 'name = "b"', 'name = "a"', "robots[1].name"),
        ("planar_cell.toml", "[platform]", '[platform]\nignore = ["a/L7"]', "platform.ignore"),
        ("planar_cell.toml", 'description = "test fixture"', "margin = nan", "cell.margin"),
    ],
)
def test_bad_files_name_file_and_field(tmp_path, file, old, new, field):
    cell_path = _write_variant(tmp_path, file, old, new)
    with pytest.raises(ModelError) as info:
        load_cell(cell_path)
    message = str(info.value)
    assert field in message
    assert file in message


def test_not_toml(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[cell\nname = 1")
    with pytest.raises(ModelError, match="broken.toml: not valid TOML"):
        load_cell(path)


def test_unknown_cell_lists_known():
    with pytest.raises(BadInput, match="unknown cell 'nosuch'"):
        load_cell("nosuch")


def test_collision_overrides(tmp_path):
    overrides = '[collision]\nallow = [["a/L1", "b/L1"]]\ncheck = [["a/L1", "a/L2"]]\n\n[[robots]]'
    cell_path = _write_variant(tmp_path, "planar_cell.toml", "[[robots]]", overrides)
    pairs = {frozenset(p) for p in load_cell(cell_path).pair_names}
    assert frozenset(("a/L1", "b/L1")) not in pairs
    assert frozenset(("a/L1", "a/L2")) in pairs


def test_replacing_loads(planar_cell):
    loads = parse_loads([{"name": "ball", "robot": "b", "shape": "sphere", "radius": 0.2}], planar_cell)
    cell = planar_cell.with_loads(loads)
    assert "b/ball" in cell.shape_names and "a/load" not in cell.shape_names
    assert "a/load" in planar_cell.shape_names  # the original is untouched
    assert np.array_equal(cell.home, planar_cell.home)


@pytest.mark.parametrize(
    "loads, field",
    [
        ({"shape": "box"}, "loads"),
        ([{"robot": "a", "shape": "box"}], "loads[0].size"),
        ([{"robot": "a", "shape": "sphere", "radius": -1}], "loads[0].radius"),
        ([{"robot": "q", "shape": "sphere", "radius": 0.1}], "loads[0].robot"),
        ([{"robot": "a", "shape": "sphere", "radius": 0.1, "colour": "red"}], "loads[0]"),
        ([{"robot": "a", "shape": "sphere", "radius": 0.1}, {"robot": "a", "shape": "sphere", "radius": 0.2}], "loads[1].name"),
    ],
)
def test_bad_request_loads(planar_cell, loads, field):
    with pytest.raises(BadInput) as info:
        parse_loads(loads, planar_cell)
    assert field in str(info.value)
