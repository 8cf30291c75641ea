"""Robot files in the URDF joint form: named frames, an explicit parent per joint (trees),
revolute/continuous/prismatic/fixed joints with origins and axes, and mimic joints. Forward
kinematics against a direct evaluation of the file; loads; the collision matrix of a tree;
bad files name the file and the field."""

import math
import shutil
import tomllib

import numpy as np
import pytest
from beatguard import ModelError, frame_poses, load_cell, load_robot, parse_loads
from beatguard._core.layout import JOINT_PARENT, Convention
from conftest import DATA
from scipy.spatial.transform import Rotation

TREE = DATA / "tree_robot.toml"
TREE_CELL = DATA / "tree_cell.toml"


def _direct_frames(q: dict[str, float]) -> dict[str, np.ndarray]:
    """Every frame of tree_robot.toml (4x4, in its base) by URDF's rules, from the file itself:
    child = parent * Origin(xyz, rpy) * Rot(axis, value) or Trans(axis * value)."""
    data = tomllib.loads(TREE.read_text())
    deg = math.pi / 180.0
    out = {data["robot"]["root"]: np.eye(4)}
    values = {}
    for j in data["joints"]:
        origin = np.eye(4)
        origin[:3, :3] = Rotation.from_euler("xyz", np.array(j.get("rpy", [0, 0, 0])) * deg).as_matrix()
        origin[:3, 3] = j.get("xyz", [0, 0, 0])
        motion = np.eye(4)
        if j["type"] != "fixed":
            axis = np.array(j.get("axis", [1, 0, 0]), dtype=float)
            axis /= np.linalg.norm(axis)
            if "mimic" in j:
                m = j["mimic"]
                unit = 1.0 if j["type"] == "prismatic" else deg
                v = m.get("multiplier", 1.0) * values[m["joint"]] + m.get("offset", 0.0) * unit
            else:
                v = q[j["name"]]
            values[j["name"]] = v
            if j["type"] == "prismatic":
                motion[:3, 3] = axis * v
            else:
                motion[:3, :3] = Rotation.from_rotvec(axis * v).as_matrix()
        out[j["child"]] = out[j["parent"]] @ origin @ motion
    return out


def test_forward_kinematics_of_every_named_frame_matches_the_file():
    cell = load_cell(TREE_CELL)
    robot = cell.robots[0].robot
    assert robot.convention == Convention.URDF and robot.n_joints == 7 and len(robot.mimics) == 2
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(200):
        q = rng.uniform(cell.lower, cell.upper)
        frames = frame_poses(cell, q)
        for inst, off in zip(cell.robots, cell.frame_offsets):
            mine = {j.name: v for j, v in zip(robot.joints, q[cell.joint_names.index(f"{inst.name}/torso") :])}
            want = _direct_frames(mine)
            for name, frame, pose in robot.named_frames:
                got = frames[off + frame] @ pose.matrix()
                expect = inst.base.matrix() @ want[name]
                worst = max(worst, np.abs(got - expect).max())
    assert worst < 1e-12


def test_a_tree_has_explicit_parents_fixed_joints_are_folded_and_mimics_follow():
    cell = load_cell(TREE_CELL)
    a = cell.arrays
    assert a.joint_i.shape[0] == 2 * 9  # 7 state joints + 2 mimic rows per robot; fixed joints folded
    parents = a.joint_i[:7, JOINT_PARENT] - cell.frame_offsets[0]
    assert list(parents) == [0, 1, 1, 2, 3, 5, 6]  # both shoulders on the (folded) chest of the torso frame
    robot = cell.robots[0].robot
    q = cell.home.copy()
    k = cell.joint_names.index("a/finger_a")
    q[k] = 0.03
    frames = frame_poses(cell, q)
    off = cell.frame_offsets[0]
    fa, pa = robot.frame("finger_a_link")
    fb, pb = robot.frame("finger_b_link")
    tool, pt = robot.frame("right_tool")
    in_tool = np.linalg.inv(frames[off + tool] @ pt.matrix())
    a_pos = (in_tool @ frames[off + fa] @ pa.matrix())[:3, 3]
    b_pos = (in_tool @ frames[off + fb] @ pb.matrix())[:3, 3]
    assert a_pos == pytest.approx([0.0, 0.05, 0.04]) and b_pos == pytest.approx([0.0, -0.05, 0.04])  # mirrored
    assert cell.n_joints == 14 and len(cell.lower) == 14 and len(cell.revolute_mask) == 14


def test_a_continuous_joint_without_a_range_gets_a_turn_each_way():
    robot = load_robot(TREE)
    wrist = next(j for j in robot.joints if j.name == "right_wrist")
    assert (wrist.lower, wrist.upper) == (-2 * math.pi, 2 * math.pi)


def test_the_tree_collision_matrix_skips_links_joined_by_a_joint():
    cell = load_cell(TREE_CELL)
    pairs = {frozenset(p) for p in cell.pair_names}
    for x, y in [
        ("torso", "left_upper"),
        ("torso", "right_upper"),
        ("left_upper", "left_fore"),
        ("right_upper", "right_fore"),
        ("right_hand", "finger_a"),
        ("finger_a", "right_fore"),
    ]:
        if (x, y) == ("finger_a", "right_fore"):
            assert frozenset((f"a/{x}", f"a/{y}")) in pairs  # two joints apart: checked
        else:
            assert frozenset((f"a/{x}", f"a/{y}")) not in pairs, (x, y)
    assert frozenset(("a/left_fore", "a/right_fore")) in pairs  # the two arms of one robot
    assert frozenset(("a/part", "a/finger_a")) not in pairs  # the flange links carry the load
    assert frozenset(("a/part", "a/left_fore")) in pairs


def test_loads_on_a_folded_flange_frame_ride_with_it():
    cell = load_cell(TREE_CELL)
    robot = cell.robots[0].robot
    q = np.random.default_rng(3).uniform(cell.lower, cell.upper)
    tool, pose = robot.frame("right_tool")
    placed = frame_poses(cell, q)[cell.frame_offsets[0] + tool] @ pose.matrix()
    from beatguard.detector import world_shapes

    part = next(s for s in world_shapes(cell, q) if s.name == "a/part")
    assert part.center == pytest.approx((placed @ [0.0, 0.0, 0.08, 1.0])[:3], abs=1e-12)
    other = cell.with_loads(parse_loads([{"name": "ball", "robot": "a", "shape": "sphere", "radius": 0.03}], cell))
    ball = next(s for s in world_shapes(other, q) if s.name == "a/ball")
    assert ball.center == pytest.approx(placed[:3, 3], abs=1e-12)


def _variant(tmp_path, old, new):
    shutil.copy(TREE_CELL, tmp_path / TREE_CELL.name)
    text = TREE.read_text()
    assert old in text, old
    (tmp_path / TREE.name).write_text(text.replace(old, new, 1))
    return tmp_path / TREE_CELL.name


@pytest.mark.parametrize(
    "old, new, field, words",
    [
        (
            'parent = "chest"\nchild = "left_upper"',
            'parent = "nowhere"\nchild = "left_upper"',
            "joints[2].parent",
            "unknown frame 'nowhere'",
        ),
        ('child = "right_upper"', 'child = "left_upper"', "joints[3].child", "already the child"),
        ('child = "torso_link"', 'child = "base"', "joints[0].child", "the root"),
        ('type = "continuous"', 'type = "ball"', "joints[7].type", "expected one of"),
        ("xyz = [0.0, 0.0, 0.3]", "xyz = [0.0, nan, 0.3]", "joints[0].xyz", "finite"),
        ("rpy = [0.0, 0.0, 10.0]", "rpy = [0.0, 0.0, inf]", "joints[0].rpy", "finite"),
        ("axis = [0.0, 0.6, 0.8]", "axis = [0.0, 0.0, 0.0]", "joints[2].axis", "zero"),
        ("rpy = [5.0, 0.0, 0.0]", "rpy = [5.0, 0.0, 0.0]\nrange = [0.0, 1.0]", "joints[1]", "unknown field"),
        ('joint = "finger_a", multiplier = -1.0', 'joint = "finger_z"', "joints[10].mimic.joint", "unknown joint"),
        ('joint = "finger_a", multiplier = -1.0', 'joint = "finger_b"', "joints[10].mimic.joint", "loop"),
        ('joint = "finger_a", multiplier = -1.0', 'joint = "chest_mount"', "joints[10].mimic.joint", "fixed"),
        ("axis = [0.0, 0.0, 1.0]\nmimic", "range = [0.0, 1.0]\naxis = [0.0, 0.0, 1.0]\nmimic", "joints[5]", "unknown field"),
        (
            'parent = "right_tool"\nchild = "finger_a_link"',
            'parent = "left_fore_tip"\nchild = "finger_a_link"',
            "joints[9].parent",
            "mimic joint 'left_elbow_follower'",
        ),
        ('frame = "right_upper"', 'frame = "right_upperarm"', "links[3].frame", "unknown frame"),
        ('[flange]\nframe = "right_tool"', "[flange]\nframe = 3", "flange.frame", "expected a string"),
        ('root = "base"', "", "robot.root", "required"),
    ],
)
def test_bad_urdf_form_files_name_file_and_field(tmp_path, old, new, field, words):
    with pytest.raises(ModelError) as info:
        load_cell(_variant(tmp_path, old, new))
    message = str(info.value)
    assert f"{TREE.name}: {field}:" in message and words in message, message


def test_loads_below_a_mimic_joint_attach_as_a_full_compile(tmp_path):
    """A flange below a joint and its mimic (both driven by one coordinate): the load's reach
    sums both (the incremental attach and the full compile agree)."""
    from dataclasses import replace

    from beatguard.compilation import compile_cell
    from test_loads import assert_same_cell

    cell = load_cell(_variant(tmp_path, '[flange]\nframe = "right_tool"', '[flange]\nframe = "left_fore_tip"'))
    loads = parse_loads([{"name": "ball", "robot": "a", "shape": "sphere", "radius": 0.05, "xyz": [0.1, 0, 0]}], cell)
    attached = cell.with_loads(loads)
    assert_same_cell(attached, compile_cell(replace(cell.spec, loads=loads)))
    ball = attached.shape_names.index("a/ball")
    elbow = cell.joint_names.index("a/left_elbow")
    assert attached.arrays.reach[ball, elbow] == pytest.approx((0.15 + 0.1 + 0.05) + 0.5 * (0.1 + 0.05))  # joint + mimic
