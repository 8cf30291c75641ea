"""The built-in UR5 covers the real arm: example-robot-data's UR5 collision meshes, placed by
pinocchio from the URDF at the same joint values, lie inside its shapes (every vertex and
dense samples of every triangle), at random states. The frame relation is the one
docs/ROBOT_FORMAT.md states: URDF `base_link` = DH frame 0 turned 180 degrees about z.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import numpy as np
import pytest
from beatguard import CheckStatus, check, load_cell, load_robot, world_shapes
from beatguard.model import Geometry

pytestmark = pytest.mark.integration  # reads the UR5's URDF meshes

pin = pytest.importorskip("pinocchio")
trimesh = pytest.importorskip("trimesh")
from test_urdf_import import ERD, SHARE  # noqa: E402  (example-robot-data, the test extra)

UR5 = ERD / "ur_description/urdf/ur5_robot.urdf"
TURN = np.diag([-1.0, -1.0, 1.0])  # DH base <- URDF base_link: 180 degrees about z
ONE_ARM = '[cell]\nname = "one-ur5"\n[platform]\nenabled = false\n[[robots]]\nname = "arm"\nmodel = "ur5"\n'


def _inside(points: np.ndarray, shape) -> np.ndarray:
    """Signed distance of each point to a placed shape (<= 0: inside), an independent numpy check."""
    if shape.kind in ("capsule", "cylinder"):
        a, b, r = np.asarray(shape.a), np.asarray(shape.b), shape.radius
        d = b - a
        t = (points - a) @ d / (d @ d)
        if shape.kind == "capsule":
            return np.linalg.norm(points - (a + np.clip(t, 0, 1)[:, None] * d), axis=1) - r
        radial = np.linalg.norm(points - (a + t[:, None] * d), axis=1) - r
        axial = (np.abs(t - 0.5) - 0.5) * np.linalg.norm(d)
        return np.maximum(radial, axial)
    if shape.kind == "sphere":
        return np.linalg.norm(points - np.asarray(shape.center), axis=1) - shape.radius
    if shape.kind == "box":
        local = (points - np.asarray(shape.center)) @ np.asarray(shape.axes).T
        return (np.abs(local) - np.asarray(shape.half_extents)).max(axis=1)
    raise AssertionError(shape.kind)


@pytest.fixture(scope="module")
def placed(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ur5")
    (folder / "one.toml").write_text(ONE_ARM)
    cell = load_cell(folder / "one.toml")
    model, collision, _ = pin.buildModelsFromUrdf(str(UR5), package_dirs=[str(SHARE)])
    meshes = {}
    for g in collision.geometryObjects:
        if g.meshPath.endswith((".stl", ".STL", ".dae", ".obj")):
            mesh = trimesh.load(g.meshPath, force="mesh")
            mesh.apply_scale(np.asarray(g.meshScale))
            samples, _ = trimesh.sample.sample_surface(mesh, 4000, seed=7)
            edges = mesh.vertices[mesh.edges_unique].mean(axis=1)
            meshes[g.name] = (np.vstack([mesh.vertices, samples, edges]), g)
    return cell, model, collision, meshes


def test_the_built_in_ur5_states_covering_geometry():
    robot = load_robot("ur5")
    assert robot.geometry == Geometry.COVERING
    text = Path(robot.file).read_text()
    recorded = dict(re.findall(r"#\s+\S+\s+(\S+\.stl)\s+sha256 ([0-9a-f]{64})", text))
    assert len(recorded) >= 7
    folder = ERD / "ur_description/meshes/ur5/collision"
    for name, digest in recorded.items():
        assert hashlib.sha256((folder / name).read_bytes()).hexdigest() == digest, name


def test_every_mesh_point_lies_inside_the_built_in_shapes(placed):
    cell, model, collision, meshes = placed
    data, cdata = model.createData(), collision.createData()
    rng = np.random.default_rng(11)
    worst = -np.inf
    for _ in range(12):
        q = rng.uniform(-np.pi, np.pi, 6)
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, collision, cdata)
        shapes = world_shapes(cell, q)
        for k, g in enumerate(collision.geometryObjects):
            if g.name not in meshes:
                continue
            points, _ = meshes[g.name]
            pose = cdata.oMg[k]
            world = (points @ pose.rotation.T + pose.translation) @ TURN.T
            link = "arm/" + g.name.rsplit("_", 1)[0]  # base_link_0 -> arm/base_link
            mine = [s for s in shapes if s.name == link]
            assert mine, f"no shape for {link}"
            d = np.min([_inside(world, s) for s in mine], axis=0)
            worst = max(worst, float(d.max()))
            assert d.max() <= 1e-9, f"{link}: {int((d > 1e-9).sum())} points outside, up to {d.max() * 1000:.2f} mm"
    assert worst <= 1e-9


def test_the_upper_arm_beside_the_dh_line_is_seen(tmp_path):
    """The case that was a wrong VALID: the shoulder offset puts the real upper arm beside the DH line."""
    (tmp_path / "c.toml").write_text(
        ONE_ARM + '[[obstacles]]\nname = "ball"\nshape = "sphere"\nxyz = [0.0, -0.19, 0.30]\nradius = 0.03\n'
    )
    cell = load_cell(tmp_path / "c.toml")
    verdict = check(cell, np.radians([0.0, -90.0, 0.0, -90.0, 0.0, 0.0]))
    assert verdict.status == CheckStatus.COLLISION
    assert verdict.closest.b == "obstacle/ball" and verdict.closest.distance < 0


def test_the_dual_ur5_cell_uses_the_covering_model():
    cell = load_cell("dual-ur5")
    assert all(r.robot.geometry == Geometry.COVERING for r in cell.robots)
    assert check(cell, cell.home).status == CheckStatus.VALID
    paper = load_cell("dual-ur5-paper")
    assert all(r.robot.geometry == Geometry.PAPER for r in paper.robots)
