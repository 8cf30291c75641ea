"""bench/scenes.py: the truth oracle on constructed cases, and soundness of beatguard's robot model
against it on a small run (one scene per family), including that the check fails for a robot whose
shapes no longer cover its meshes."""

import numpy as np
import pytest

pytest.importorskip("coal")
pytest.importorskip("pinocchio")
pytest.importorskip("trimesh")

from beatguard import load_robot
from beatguard.bench import scenes

pytestmark = pytest.mark.integration  # imports URDF robots


@pytest.fixture(scope="module")
def panda():
    share = scenes.robot_data_share()
    spec = scenes.ROBOTS["panda"]
    urdf, srdf = scenes.robot_paths(spec, share)
    robot_file = scenes.imported_robot(spec, share)
    robot = load_robot(robot_file)
    truth = scenes.Truth(urdf, share, srdf, robot, (0.0, 0.0, 0.751), 0.3, 0.75, [])
    return robot_file, robot, truth


def _state(robot):
    lo = np.array([j.lower for j in robot.joints])
    hi = np.array([j.upper for j in robot.joints])
    return 0.5 * (lo + hi)


def test_truth_constructed_cases(panda):
    _, robot, truth = panda
    q = _state(robot)
    # nothing in the scene, table far below: clear (>= cap), and no self-contact at mid-range
    truth.set_scene((0.0, 0.0, 0.751), 0.3, -5.0, [])
    out = truth.clearances(q)
    assert out["obstacle"][0] == scenes.CAP and out["table"][0] == scenes.CAP
    # a small box through link 4 (at its geometry's centre): in collision in truth
    poses = truth.placements(q)
    g = truth.links.index("panda_link4")
    centre = poses[g][:3, :3] @ truth.sphere_c[g] + poses[g][:3, 3]
    through = scenes.Obstacle("through", "box", center=tuple(centre), size=(0.05, 0.05, 0.05))
    truth.set_scene((0.0, 0.0, 0.751), 0.3, -5.0, [through])
    out = truth.clearances(q)
    assert out["obstacle"][0] < 0 and out["clearance"][0] < 0 and "through" in out["pair"][0]
    # a 1 cm cube entirely inside link 4's mesh (touching none of its triangles): in collision all the same
    import trimesh

    mesh = truth.solids[g]
    rng = np.random.default_rng(0)
    pts = rng.uniform(mesh.bounds[0], mesh.bounds[1], size=(2000, 3))
    deep = pts[trimesh.proximity.signed_distance(mesh, pts) > 0.015][0]  # trimesh: positive inside
    inside = scenes.Obstacle("inside", "box", center=tuple(poses[g][:3, :3] @ deep + poses[g][:3, 3]), size=(0.01, 0.01, 0.01))
    truth.set_scene((0.0, 0.0, 0.751), 0.3, -5.0, [inside])
    assert truth.clearances(q)["obstacle"][0] < 0
    # the same box 5 m away: clear
    far = scenes.Obstacle("far", "box", center=tuple(centre + [5.0, 0.0, 0.0]), size=(0.05, 0.05, 0.05))
    truth.set_scene((0.0, 0.0, 0.751), 0.3, -5.0, [far])
    assert truth.clearances(q)["clearance"][0] == scenes.CAP
    # a wall 2 cm beyond the robot's farthest vertex in +x: exactly 2 cm (a polytope's distance to a face is at a vertex)
    x = max(v[:, 0].max() for v in truth.world_vertices(poses))
    wall = scenes.Obstacle("wall", "box", center=(x + 0.02 + 0.5, 0.0, 1.0), size=(1.0, 6.0, 6.0))
    truth.set_scene((0.0, 0.0, 0.751), 0.3, -5.0, [wall])
    assert truth.clearances(q)["obstacle"][0] == pytest.approx(0.02, abs=1e-6)
    # a vertical cylinder 3 cm from the lowest vertex's height is not what matters: the table 3 cm below it is
    z = min(v[:, 2].min() for k, v in enumerate(truth.world_vertices(poses)) if truth.on_table[k])
    truth.set_scene((0.0, 0.0, 0.751), 0.3, z - 0.03, [])
    assert truth.clearances(q)["table"][0] == pytest.approx(0.03, abs=1e-9)
    truth.set_scene((0.0, 0.0, 0.751), 0.3, z + 0.01, [])
    assert truth.clearances(q)["table"][0] == pytest.approx(-0.01, abs=1e-9)
    # a can standing through the hand: in collision
    h = truth.links.index("panda_hand")
    c = poses[h][:3, :3] @ truth.sphere_c[h] + poses[h][:3, 3]
    can = scenes.Obstacle("can", "cylinder", a=tuple(c - [0, 0, 0.1]), b=tuple(c + [0, 0, 0.1]), radius=0.02)
    truth.set_scene((0.0, 0.0, 0.751), 0.3, -5.0, [can])
    assert truth.clearances(q)["obstacle"][0] < 0


def test_self_pairs_follow_srdf(panda):
    _, _, truth = panda
    pairs = {frozenset(p) for p in truth.link_pairs}
    assert frozenset(("panda_link1", "panda_link2")) not in pairs  # adjacent
    assert frozenset(("panda_link0", "panda_link3")) not in pairs  # SRDF: never
    assert frozenset(("panda_leftfinger", "panda_rightfinger")) not in pairs  # SRDF: default
    assert frozenset(("panda_link1", "panda_hand")) in pairs
    assert truth.base_links == ("panda_link0",)


def _small(robot_files=None, plans=1):
    return scenes.measure(
        ("panda",), scenes=4, states=10, plans=plans, seed=3, time_limit=1.0, robot_files=robot_files, agreement_states=2
    )


def test_soundness_small_run():
    report = _small(plans=2)
    s = report["robots"]["panda"]
    assert s["agreement"]["vertices_checked"] > 0
    assert s["agreement"]["vertices_outside"] == 0, s["agreement"]
    assert s["agreement"]["frame_error_m"] < 1e-9
    for m, r in s["margins"].items():
        assert r["soundness_violations"] == 0, (m, r["unsound_examples"])
    assert s["plans"]["plans_touching"] == 0 and s["plans"]["plans_touching_margin0"] == 0, s["plans"]["detail"]
    assert scenes.soundness_failures(s) == 0
    assert s["near_states"] > 0 and s["truth_colliding"] > 0  # the run exercised states near and in contact


def test_soundness_check_catches_shrunken_shapes(panda, tmp_path):
    robot_file, _, _ = panda
    shrunk = scenes.shrunken_robot(robot_file, 0.5, out=tmp_path / "panda-shrunk.toml")
    s = _small({"panda": shrunk}, plans=0)["robots"]["panda"]
    assert s["agreement"]["vertices_outside"] > 0
    assert s["margins"]["0.01"]["soundness_violations"] > 0
    assert scenes.soundness_failures(s) > 0


def test_main_json(capsys):
    import json

    code = scenes.main(["--robots", "panda", "--scenes", "1", "--states", "4", "--plans", "0", "--seed", "5", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert set(out["robots"]) == {"panda"} and out["robots"]["panda"]["states"] >= 4


def test_ur5_placement_agreement(tmp_path):
    """The UR5 with its gripper (root `world`, fixed joints folded): pinocchio's true vertices lie inside
    beatguard's shapes, and the named frames agree, with the base turned and lifted."""
    share = scenes.robot_data_share()
    spec = scenes.ROBOTS["ur5"]
    urdf, srdf = scenes.robot_paths(spec, share)
    robot_file = scenes.imported_robot(spec, share)
    robot = load_robot(robot_file)
    scene = scenes.make_scene("table", 11, mount=0.02)
    truth = scenes.Truth(urdf, share, srdf, robot, scene.base_xyz, scene.base_yaw, scene.table_top, scene.obstacles)
    cell, _ = scenes.load_scene_cell(scene, robot_file, tmp_path, margin=0.01, base_link_names=truth.base_links)
    states = np.random.default_rng(4).uniform(cell.lower, cell.upper, size=(3, cell.n_joints))
    result = scenes.agreement(cell, truth, states)
    assert result["vertices_checked"] > 1000 and result["vertices_outside"] == 0, result
    assert result["frame_error_m"] < 1e-9
    assert truth.base_links == ("base_link",)


def test_the_imported_ur5_is_tight_against_the_table():
    """Covers that hold the mesh can still be too fat to use: boxes round the UR5's round joint
    housings have corners that stick out, and as the joints turn they sweep within the 1 cm
    margin of the table while the real arm stays 2.4 cm above it (the volume-only fit refused
    40 % of the truly clear states, most to the platform). With the shapes' reach beyond the
    link weighed, nine in ten truly clear states are valid, and none that is not."""
    report = scenes.measure(("ur5",), scenes=2, states=40, plans=0, seed=3, families=("table", "shelf"), agreement_states=0)
    m = report["robots"]["ur5"]["margins"]["0.01"]
    assert m["soundness_violations"] == 0, m["unsound_examples"]
    assert m["truly_clear"] >= 30 and m["tightness"] >= 0.9, m


def test_the_imported_panda_is_tight_against_itself_and_the_scene():
    """The Panda's rounded housings (link5 most) under boxes lost one truly clear state in
    thirteen on this run (92.6 %), most to its own links and the cans; convex hulls where they
    are much tighter than any primitive (`importer.union.HULL_COST`) keep 95.7 %, and no state
    called valid is in contact in truth."""
    report = scenes.measure(("panda",), scenes=2, states=40, plans=0, seed=3, families=("table", "shelf"), agreement_states=0)
    m = report["robots"]["panda"]["margins"]["0.01"]
    assert m["soundness_violations"] == 0, m["unsound_examples"]
    assert m["truly_clear"] >= 60 and m["tightness"] >= 0.945, m
