"""`beatguard import urdf` on robots nobody here wrote (example-robot-data, rtb-data): forward
kinematics of every link frame against pinocchio's on 1,000 random states; the imported UR5
against the built-in DH UR5; the SRDF and the collision matrix; motion bounds on a real tree
with a mimic joint; bad URDFs exit 2 naming the element."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from beatguard import check, frame_poses, load_cell, load_robot, world_shapes
from beatguard._core.layout import MODE_ALL
from beatguard.margins import margin_table
from beatguard.service.cli import main
from conftest import robot_data_share

pytestmark = pytest.mark.integration  # imports URDF robots

pin = pytest.importorskip("pinocchio", reason="the test extra's pin (pinocchio) is the oracle")
pytest.importorskip("yourdfpy", reason="import urdf needs the import extra (yourdfpy, trimesh)")
trimesh = pytest.importorskip("trimesh", reason="import urdf needs the import extra (yourdfpy, trimesh)")
rtbdata = pytest.importorskip("rtbdata", reason="the test extra's rtb-data holds the ABB and KUKA URDFs")


SHARE = robot_data_share()
ERD = SHARE / "example-robot-data" / "robots"
RTB = Path(rtbdata.__file__).parent / "xacro"
ROBOTS = {  # name: (URDF, import options)
    "ur5": (
        ERD / "ur_description/urdf/ur5_robot.urdf",
        ["--srdf", str(ERD / "ur_description/srdf/ur5.srdf"), "--package-dir", str(SHARE), "--flange", "tool0"],
    ),
    "panda": (
        ERD / "panda_description/urdf/panda.urdf",
        ["--srdf", str(ERD / "panda_description/srdf/panda.srdf"), "--package-dir", str(SHARE), "--flange", "panda_hand_tcp"],
    ),
    "irb140": (
        RTB / "abb_irb140_description/urdf/irb140.urdf",
        ["--package", f"abb_irb140_support={RTB / 'abb_irb140_description'}"],
    ),
    "kr16": (
        RTB / "kuka_description/kuka_kr16/urdf/kr16_2.urdf",
        ["--package", f"kuka_kr16_support={RTB / 'kuka_description/kuka_kr16'}"],
    ),
    "baxter": (ERD / "baxter_description/urdf/baxter.urdf", ["--package-dir", str(SHARE), "--flange", "right_gripper_base_link"]),
}
STATES = 1000


@pytest.fixture(scope="module")
def imported(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("imported")
    files = {}
    for name, (urdf, options) in ROBOTS.items():
        path = out / f"{name}.toml"
        assert main(["import", "urdf", str(urdf), *options, "-o", str(path)]) == 0, name
        files[name] = path
    return files


def _cell(tmp_path: Path, robots: dict[str, Path], load: str = "") -> Path:
    text = '[cell]\nname = "imported"\n[platform]\nenabled = false\n'
    for i, (name, path) in enumerate(robots.items()):
        text += f'[[robots]]\nname = "{name}"\nmodel = "{path}"\nxyz = [{1.5 * i}, 0.0, 0.0]\n'
    path = tmp_path / "cell.toml"
    path.write_text(text + load)
    return path


def _pin_q(model, robot, q: np.ndarray) -> np.ndarray:
    """pinocchio's configuration for our state q (mimic joints are joints of their own there)."""
    values = {j.name: v for j, v in zip(robot.joints, q)}
    for j in robot.mimics:
        values[j.name] = j.multiplier * q[j.mimic] + j.offset
    out = pin.neutral(model)
    for k in range(1, model.njoints):
        joint, v = model.joints[k], values[model.names[k]]
        if joint.nq == 2:  # continuous: cos, sin
            out[joint.idx_q : joint.idx_q + 2] = (math.cos(v), math.sin(v))
        else:
            out[joint.idx_q] = v
    return out


@pytest.mark.parametrize("name", list(ROBOTS))
def test_every_link_frame_agrees_with_pinocchio(imported, tmp_path, name):
    urdf = ROBOTS[name][0]
    cell = load_cell(_cell(tmp_path, {"r": imported[name]}))
    robot = cell.robots[0].robot
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    assert model.nq == sum(2 if model.joints[k].nq == 2 else 1 for k in range(1, model.njoints))
    assert model.njoints - 1 == robot.n_joints + len(robot.mimics)
    links = [(n, f, pose.matrix()) for n, f, pose in robot.named_frames if model.existFrame(n, pin.BODY)]
    assert len(links) >= len(robot.named_frames) - 1  # every link (pinocchio may fold the root into its universe)
    ids = [model.getFrameId(n, pin.BODY) for n, _, _ in links]
    rng = np.random.default_rng(sum(map(ord, name)))
    worst = 0.0
    for _ in range(STATES):
        q = rng.uniform(cell.lower, cell.upper)
        frames = frame_poses(cell, q)
        pin.forwardKinematics(model, data, _pin_q(model, robot, q))
        pin.updateFramePlacements(model, data)
        for (_, f, pose), fid in zip(links, ids):
            ours = frames[cell.frame_offsets[0] + f] @ pose
            worst = max(worst, float(np.abs(ours - data.oMf[fid].homogeneous).max()))
    print(f"{name}: {len(links)} link frames, {STATES} states, largest difference from pinocchio {worst:.2e}")
    assert worst < 1e-9


def test_the_imported_and_the_dh_ur5_agree_after_fixed_offsets(imported, tmp_path):
    """URDF world/base_link = DH frame 0 turned 180 deg about z; tool0 = DH frame 6 (flange) exactly
    (docs/ROBOT_FORMAT.md); for the same joint values the flange poses then agree."""
    urdf = load_cell(_cell(tmp_path, {"r": imported["ur5"]}))
    dh = load_cell(_cell(tmp_path, {"r": Path(load_robot("ur5").file)}))
    rz180 = np.diag([-1.0, -1.0, 1.0, 1.0])
    tool, pose = urdf.robots[0].robot.frame("tool0")
    base, base_pose = urdf.robots[0].robot.frame("base")  # the URDF's own `base` frame is DH frame 0
    assert base == 0 and np.abs(base_pose.matrix() - rz180).max() < 1e-12
    rng = np.random.default_rng(5)
    worst = 0.0
    for _ in range(STATES):
        q = rng.uniform(dh.lower, dh.upper)
        flange_urdf = frame_poses(urdf, q)[urdf.frame_offsets[0] + tool] @ pose.matrix()
        flange_dh = rz180 @ frame_poses(dh, q)[dh.frame_index("r", 6)]
        worst = max(worst, float(np.abs(flange_urdf - flange_dh).max()))
    assert worst < 1e-9, worst


def test_import_says_when_the_home_pose_collides_with_itself(tmp_path, capsys):
    """Without its SRDF the UR5's one covering capsule per link (--max-shapes 1) of the base and
    the upper arm touch at home: the import says so (and which pairs), and still writes the
    file; with the SRDF it says nothing. With the default unions, whatever the note names is a
    pair the SRDF disables (links that are near by construction)."""
    urdf, options = ROBOTS["ur5"]
    bare = [o for k, o in enumerate(options) if o != "--srdf" and (k == 0 or options[k - 1] != "--srdf")]
    assert main(["import", "urdf", str(urdf), *bare, "--max-shapes", "1", "-o", str(tmp_path / "bare.toml")]) == 0
    err = capsys.readouterr().err
    assert "collides with itself: base_link - upper_arm_link" in err and "--srdf" in err
    assert load_robot(tmp_path / "bare.toml").name
    assert main(["import", "urdf", str(urdf), *options, "--max-shapes", "1", "-o", str(tmp_path / "full.toml")]) == 0
    assert "collides with itself" not in capsys.readouterr().err
    assert main(["import", "urdf", str(urdf), *bare, "-o", str(tmp_path / "union.toml")]) == 0
    err = capsys.readouterr().err
    disabled = _srdf_pairs(options[options.index("--srdf") + 1])
    if "collides with itself: " in err:
        named = err.split("collides with itself: ", 1)[1].split(". ", 1)[0].split("; ")
        pairs = [frozenset(n.split(" (")[0].split(" - ")) for n in named]
        assert pairs and all(pair in disabled for pair in pairs), err


def _srdf_pairs(srdf: str) -> set:
    import xml.etree.ElementTree as ET

    return {frozenset((e.get("link1"), e.get("link2"))) for e in ET.parse(srdf).getroot().iter("disable_collisions")}


def test_the_ur5_file_carries_the_digest_defaults_and_srdf_pairs(imported):
    text = imported["ur5"].read_text()
    import hashlib

    assert f"# URDF SHA-256 {hashlib.sha256(ROBOTS['ur5'][0].read_bytes()).hexdigest()}" in text
    assert "max_acceleration = 12.6  # default" in text and "max_velocity = 3.15\n" in text
    robot = load_robot(imported["ur5"])
    assert frozenset(("wrist_1_link", "wrist_3_link")) in robot.allow  # from the SRDF
    assert robot.flange_links == ("wrist_3_link", "ee_link")
    assert frozenset(("upper_arm_link", "forearm_link")) in robot.adjacent  # joined by elbow_joint
    assert frozenset(("shoulder_link", "forearm_link")) not in robot.adjacent


def test_a_cell_of_two_imported_ur5_with_a_load_checks(imported, tmp_path):
    load = '[[loads]]\nname = "box"\nrobot = "a"\nshape = "box"\nsize = [0.1, 0.1, 0.1]\nxyz = [0.0, 0.0, 0.08]\n'
    cell = load_cell(_cell(tmp_path, {"a": imported["ur5"], "b": imported["ur5"]}, load))
    assert cell.n_joints == 12 and check(cell, cell.home).valid
    q = cell.home.copy()
    q[cell.joint_names.index("a/shoulder_pan_joint")] = 0.0
    q[cell.joint_names.index("a/shoulder_lift_joint")] = -math.pi / 2  # arm a straight up
    assert check(cell, q).valid


def _gap(shape, points: np.ndarray) -> np.ndarray:
    """How far each point lies outside a placed shape (> 0: outside)."""
    if shape.kind in ("capsule", "cylinder"):
        a, b = np.asarray(shape.a), np.asarray(shape.b)
        u = (points - a) @ (b - a) / max((b - a) @ (b - a), 1e-300)
        if shape.kind == "capsule":
            u = np.clip(u, 0.0, 1.0)
            return np.linalg.norm(points - (a + u[:, None] * (b - a)), axis=1) - shape.radius
        radial = np.linalg.norm(points - (a + u[:, None] * (b - a)), axis=1) - shape.radius
        return np.maximum(radial, (np.abs(u - 0.5) - 0.5) * np.linalg.norm(b - a))
    if shape.kind == "sphere":
        return np.linalg.norm(points - np.asarray(shape.center), axis=1) - shape.radius
    if shape.kind == "hull":  # the largest height over the facet planes of the placed vertices' hull
        from scipy.spatial import ConvexHull

        planes = ConvexHull(np.asarray(shape.points)).equations
        return np.max(points @ planes[:, :3].T + planes[:, 3], axis=1)
    inside = (points - np.asarray(shape.center)) @ np.asarray(shape.axes).T  # box: the excess over the half extents
    return (np.abs(inside) - np.asarray(shape.half_extents)).max(axis=1)


@pytest.mark.parametrize("name", list(ROBOTS))
def test_after_import_every_mesh_vertex_lies_inside_its_link_s_shapes(imported, tmp_path, name):
    """Coverage as the cell uses it: each link's shapes of the written robot file, placed at
    random states, hold every vertex of the meshes it records in `covers` (read again with
    trimesh): each vertex inside at least one of them."""
    cell = load_cell(_cell(tmp_path, {"r": imported[name]}))
    robot = cell.robots[0].robot
    meshes = [(link, c) for link, covers in robot.covers for c in covers if c.kind == "mesh"]
    assert meshes, name
    rng = np.random.default_rng(4)
    for q in rng.uniform(cell.lower, cell.upper, size=(3, cell.n_joints)):
        poses = frame_poses(cell, q)
        shapes: dict[str, list] = {}
        for s in world_shapes(cell, q):
            shapes.setdefault(s.name, []).append(s)
        for link, cover in meshes:
            local = np.asarray(trimesh.load(cover.mesh, force="mesh").vertices) * np.asarray(cover.scale)
            origin = poses[cell.frame_index("r", cover.frame)] @ cover.origin.matrix()
            points = local @ origin[:3, :3].T + origin[:3, 3]
            gap = np.min([_gap(shape, points) for shape in shapes[f"r/{link}"]], axis=0)
            assert gap.max() <= 1e-9, f"{name} {link}: {int((gap > 1e-9).sum())} vertices outside, up to {gap.max():.3g} m"


def test_the_motion_bound_holds_on_an_imported_tree_with_a_mimic_joint(imported, tmp_path):
    """Panda: the fingers are two branches of the hand, the second a mimic of the first."""
    from beatguard._core import detection

    cell = load_cell(_cell(tmp_path, {"a": imported["panda"], "b": imported["panda"]}))
    assert [j.name for j in cell.robots[0].robot.mimics] == ["panda_finger_joint2"]
    a = cell.arrays
    rng = np.random.default_rng(11)
    for _ in range(20):
        qa = rng.uniform(cell.lower, cell.upper)
        dq = rng.uniform(-1, 1, cell.n_joints) * np.where(cell.revolute_mask, 0.3, 0.02)
        states = np.ascontiguousarray(qa + np.linspace(0, 1, 201)[:, None] * dq)
        n = len(states)
        d = np.empty((n, a.pairs.shape[0]))
        detection.check_batch_kernel(
            states,
            a.joint_i,
            a.joint_f,
            a.fixed_frames,
            a.shape_i,
            a.shape_f,
            a.pairs,
            MODE_ALL,
            margin_table(cell),
            np.empty(n, np.int8),
            np.empty(n),
            np.empty(n, np.int64),
            d,
        )
        bound = a.pair_sweep @ np.abs(dq)
        assert (np.abs(np.diff(d, axis=0)) <= bound / (n - 1) + 1e-12).all()


# --- bad URDFs: exit 2 naming the element ---------------------------------------------------

GOOD = """<robot name="probe">
  <link name="base"><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <link name="arm"><collision><geometry><mesh filename="arm.stl"/></geometry></collision></link>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
  <joint name="j2" type="fixed"><parent link="arm"/><child link="tip"/><origin xyz="0.3 0 0"/></joint>
</robot>"""


@pytest.fixture()
def probe(tmp_path):
    import trimesh

    trimesh.creation.box(extents=(0.3, 0.05, 0.05)).export(tmp_path / "arm.stl")
    return tmp_path


def test_a_small_good_urdf_imports(probe):
    (probe / "probe.urdf").write_text(GOOD)
    assert main(["import", "urdf", str(probe / "probe.urdf"), "-o", str(probe / "probe.toml")]) == 0
    robot = load_robot(probe / "probe.toml")
    assert [j.name for j in robot.joints] == ["j1"] and robot.frame("tip")[0] == 1


@pytest.mark.parametrize(
    "old, new, words",
    [
        ('filename="arm.stl"', 'filename="gone.stl"', "link 'arm' collision 0: mesh file not found"),
        ('type="revolute"', 'type="floating"', "joint 'j1': type 'floating' is not supported"),
        ('<child link="tip"/>', '<child link="base"/>', "joints 'j1', 'j2' form a kinematic loop"),
        ('<link name="tip"/>', '<link name="tip"/><link name="stray"/>', "link 'stray' has no parent"),
        ('<origin xyz="0 0 0.1"', '<origin xyz="0 nan 0.1"', "joint 'j1': <origin xyz=\"0 nan 0.1\">: expected 3 finite"),
        ('velocity="1"', 'velocity="0"', "joint 'j1': needs <limit velocity>"),
        ('filename="arm.stl"', 'filename="package://nowhere/arm.stl"', "package 'nowhere' not found"),
        ('<link name="tip"/>', "<link", "not valid XML"),
    ],
)
def test_bad_urdfs_exit_2_naming_the_element(probe, capsys, old, new, words):
    assert old in GOOD
    (probe / "probe.urdf").write_text(GOOD.replace(old, new, 1))
    assert main(["import", "urdf", str(probe / "probe.urdf"), "-o", str(probe / "probe.toml")]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err, err
    assert not (probe / "probe.toml").exists()


def test_a_loop_exits_2(probe, capsys):
    loop = GOOD.replace("</robot>", '<joint name="j3" type="fixed"><parent link="tip"/><child link="base"/></joint></robot>')
    (probe / "probe.urdf").write_text(loop)
    assert main(["import", "urdf", str(probe / "probe.urdf"), "-o", str(probe / "probe.toml")]) == 2
    assert "joints 'j1', 'j2', 'j3' form a kinematic loop" in capsys.readouterr().err
