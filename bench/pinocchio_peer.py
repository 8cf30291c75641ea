"""A beatguard cell rebuilt in pinocchio + coal: the detector benchmark's second peer.

`build(cell)` makes a pinocchio model with one joint per cell joint (same order, so a state
`q` is the same vector for both) and a pinocchio geometry model with the cell's shapes as coal
objects (capsules, boxes, spheres, the platform as a half-space), each fixed in the frame of
its joint and placed where beatguard's own kinematics puts it (`frame_poses`, `world_shapes`),
and the cell's collision matrix as its collision pairs. `pin.computeDistances` on it then
computes every pair's distance in C++.

Each joint's DH transform is split around its motion: standard
RotZ(theta) TransZ(d) TransX(a) RotX(alpha) is the pinocchio joint placement RotZ(theta0)
(after the parent frame), a revolute joint about z (q), then TransZ(d) TransX(a) RotX(alpha)
to the beatguard frame; modified (Craig) RotX(alpha) TransX(a) RotZ(theta) TransZ(d) likewise;
a prismatic joint moves along z (d + q). Units: metres, radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from beatguard import ModelError, frame_poses, world_shapes
from beatguard._core.layout import (
    DH_STANDARD,
    JOINT_A,
    JOINT_CHILD,
    JOINT_CONVENTION,
    JOINT_COS_ALPHA,
    JOINT_D,
    JOINT_REVOLUTE,
    JOINT_SIN_ALPHA,
    JOINT_THETA,
    JOINT_TYPE,
    SHAPE_FRAME,
    SHAPE_FRAME_B,
)
from beatguard.model import Cell

RIGID_TOLERANCE = 1e-9  # m: how far a shape may drift in its joint's frame over test states
# coal's GJK (boxes against capsules) stops at 1e-6 by default: its distances are then up to
# 1e-6 m off. At 1e-12 they agree with beatguard's exact ones to about 3e-14 m on dual-ur5, and
# computeDistances costs the same (19.2 us against 20.0 us per state, measured in one run).
GJK_TOLERANCE = 1e-12


def _rot_x(c: float, s: float) -> np.ndarray:
    m = np.eye(4)
    m[1:3, 1:3] = [[c, -s], [s, c]]
    return m


def _rot_z(theta: float) -> np.ndarray:
    m = np.eye(4)
    c, s = np.cos(theta), np.sin(theta)
    m[:2, :2] = [[c, -s], [s, c]]
    return m


def _trans(x: float, y: float, z: float) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def _split(joint_i: np.ndarray, joint_f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(before, after): the joint's DH transform at q = 0 is before @ after, its motion acts
    between them about (revolute) or along (prismatic) the z axis of `before`."""
    a, d, theta = joint_f[JOINT_A], joint_f[JOINT_D], joint_f[JOINT_THETA]
    rx = _rot_x(joint_f[JOINT_COS_ALPHA], joint_f[JOINT_SIN_ALPHA])
    revolute = joint_i[JOINT_TYPE] == JOINT_REVOLUTE
    if joint_i[JOINT_CONVENTION] == DH_STANDARD:
        if revolute:
            return _rot_z(theta), _trans(0, 0, d) @ _trans(a, 0, 0) @ rx
        return _rot_z(theta) @ _trans(0, 0, d), _trans(a, 0, 0) @ rx
    if revolute:
        return rx @ _trans(a, 0, 0) @ _rot_z(theta), _trans(0, 0, d)
    return rx @ _trans(a, 0, 0) @ _rot_z(theta) @ _trans(0, 0, d), np.eye(4)


def _frame_along(z: np.ndarray) -> np.ndarray:
    """A rotation (in a 4x4 pose) whose z axis is the unit vector `z`."""
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    return pose


def _shape_pose(shape) -> tuple[np.ndarray, float | None]:
    """World pose (4x4) of a placed shape's coal object, and a capsule's length (None else)."""
    pose = np.eye(4)
    if shape.kind in ("capsule", "cylinder"):
        a, b = np.asarray(shape.a), np.asarray(shape.b)
        length = float(np.linalg.norm(b - a))
        if length > 1e-12:
            pose = _frame_along((b - a) / length)
        pose[:3, 3] = 0.5 * (a + b)
        return pose, length
    if shape.kind == "sphere":
        pose[:3, 3] = shape.center
    elif shape.kind == "box":
        pose[:3, :3] = np.asarray(shape.axes).T
        pose[:3, 3] = shape.center
    elif shape.kind == "hull":
        pass  # its vertices are given in the world
    else:  # a plane: its point, z along its normal
        pose = _frame_along(np.asarray(shape.normal))
        pose[:3, 3] = shape.point
    return pose, None


def _geometry(shape, length: float | None):
    import coal

    if shape.kind == "capsule":
        return coal.Sphere(shape.radius) if length < 1e-12 else coal.Capsule(shape.radius, length)
    if shape.kind == "sphere":
        return coal.Sphere(shape.radius)
    if shape.kind == "box":
        return coal.Box(*(2.0 * np.asarray(shape.half_extents)))
    if shape.kind == "cylinder":
        return coal.Cylinder(shape.radius, length)
    if shape.kind == "hull":
        points = coal.StdVec_Vec3s()
        for p in shape.points:
            points.append(np.asarray(p, dtype=np.float64))
        return coal.Convex.convexHull(points, False, "")
    return coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0)  # the solid below its own xy plane


@dataclass
class PinocchioCell:
    """A cell in pinocchio: `model`, `data`, `geom_model`, `geom_data`; pair k of the collision
    matrix is collision pair k (`geom_data.distanceResults[k]`)."""

    model: object
    data: object
    geom_model: object
    geom_data: object

    def distances(self, q) -> np.ndarray:
        """Every pair's distance (m; coal's signed distance, negative when penetrating) at `q`."""
        import pinocchio as pin

        pin.computeDistances(self.model, self.data, self.geom_model, self.geom_data, np.asarray(q, dtype=np.float64))
        return np.array([r.min_distance for r in self.geom_data.distanceResults])


def _rigid_frame(cell: Cell, s: int, poses: list[np.ndarray]) -> int:
    """The frame in which shape s does not move: the frame of its end A, or for a capsule whose
    ends lie in two frames, the one of those in which both ends stay put over the test states."""
    a = cell.arrays
    fa, fb = int(a.shape_i[s, SHAPE_FRAME]), int(a.shape_i[s, SHAPE_FRAME_B])
    if fa == fb:
        return fa
    for frame in (fb, fa):
        ends = []
        for world, q_poses in poses:
            inv = np.linalg.inv(q_poses[frame])
            shape = world[s]
            ends.append([(inv @ np.append(p, 1.0))[:3] for p in (shape.a, shape.b)])
        if np.max(np.abs(np.asarray(ends) - ends[0])) < RIGID_TOLERANCE:
            return frame
    raise ModelError(f"shape {cell.shape_names[s]!r}: its ends move relative to each other; it has no rigid frame")


def build(cell: Cell, seed: int = 11, gjk_tolerance: float = GJK_TOLERANCE) -> PinocchioCell:
    """The cell rebuilt in pinocchio + coal (see the module's docstring), every pair's distance
    request at `gjk_tolerance`. Raises ModelError if the rebuilt kinematics do not reproduce
    beatguard's frames at a few random states."""
    import pinocchio as pin

    a = cell.arrays
    model = pin.Model()
    joint_of_frame = {}  # beatguard frame -> (pinocchio joint id, beatguard frame in that joint's frame)
    for j in range(cell.n_joints):
        child = int(a.joint_i[j, JOINT_CHILD])
        parent = child - 1
        before, after = _split(a.joint_i[j], a.joint_f[j])
        if parent in joint_of_frame:
            parent_id, parent_local = joint_of_frame[parent]
        else:  # a fixed frame (the world, a robot's base): its world pose
            parent_id, parent_local = 0, np.vstack([a.fixed_frames[parent], [0.0, 0.0, 0.0, 1.0]])
        placement = parent_local @ before
        joint = pin.JointModelRZ() if a.joint_i[j, JOINT_TYPE] == JOINT_REVOLUTE else pin.JointModelPZ()
        joint_id = model.addJoint(parent_id, joint, pin.SE3(placement[:3, :3], placement[:3, 3]), cell.joint_names[j])
        model.lowerPositionLimit[joint_id - 1] = cell.lower[j]
        model.upperPositionLimit[joint_id - 1] = cell.upper[j]
        joint_of_frame[child] = (joint_id, after)
    data = model.createData()

    rng = np.random.default_rng(seed)
    states = rng.uniform(cell.lower, cell.upper, size=(3, cell.n_joints))
    poses = [(world_shapes(cell, q), frame_poses(cell, q)) for q in states]
    placements = []
    for q, (_, fp) in zip(states, poses):
        pin.forwardKinematics(model, data, q)
        placements.append([data.oMi[i].homogeneous.copy() for i in range(model.njoints)])
        for frame, (joint_id, local) in joint_of_frame.items():
            if np.max(np.abs(placements[-1][joint_id] @ local - fp[frame])) > RIGID_TOLERANCE:
                raise ModelError(f"pinocchio rebuild: frame {frame} does not match beatguard's kinematics")

    geom_model = pin.GeometryModel()
    world0 = poses[0][0]
    for s, name in enumerate(cell.shape_names):
        frame = _rigid_frame(cell, s, poses)
        joint_id, _ = joint_of_frame.get(frame, (0, None))
        pose, length = _shape_pose(world0[s])
        local = np.linalg.inv(placements[0][joint_id]) @ pose
        obj = pin.GeometryObject(name, joint_id, pin.SE3(local[:3, :3], local[:3, 3]), _geometry(world0[s], length))
        geom_model.addGeometryObject(obj)
    for i, j in a.pairs[:, :2]:
        geom_model.addCollisionPair(pin.CollisionPair(int(i), int(j)))
    geom_data = pin.GeometryData(geom_model)
    for request in geom_data.distanceRequests:
        request.gjk_tolerance = gjk_tolerance
    return PinocchioCell(model, data, geom_model, geom_data)
