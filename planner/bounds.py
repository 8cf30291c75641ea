"""Motion bounds of a compiled cell: configuration-independent bounds on how far a shape can
move, and how fast a pair's distance can change, per unit motion of each state coordinate
(`CellArrays.reach` and `CellArrays.pair_sweep`), from each robot's kinematic tree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._core import layout
from ._core.layout import Convention, JointType, ShapeKind
from .model import Cell, CellSpec, Robot


def hull_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """A sphere holding every point of `points` (V, 3): centre the middle of their bounding
    box, radius the largest distance from it (m)."""
    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    return centre, float(np.sqrt(((points - centre) ** 2).sum(axis=1)).max())


def pair_sweep_table(cell: CellSpec | Cell, offsets, shape_i: np.ndarray, pairs: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """`CellArrays.pair_sweep`: per pair and state coordinate, a bound on the change of the
    pair's distance per unit motion of the coordinate (m/rad, or m/m for prismatic joints).

    Every pair: `reach[a, j] + reach[b, j]` — each shape's points move at most their reach per
    unit of coordinate j, so their distance changes at most by the sum (the signed distance of
    two solids changes no more than the largest displacement of their points, penetrations
    included). A pair of two shapes of one robot: in addition 0 for every coordinate whose
    joints move both shapes rigidly together (`sweep_mask`). Pairs with an obstacle or the
    platform have a zero reach on that side (the moving shape's sweep alone); pairs of two
    robots keep both full sweeps.
    """
    return (reach[pairs[:, 0]] + reach[pairs[:, 1]]) * sweep_mask(cell, offsets, shape_i, pairs)


def sweep_mask(cell: CellSpec | Cell, offsets, shape_i: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """(P, n) of 1.0, and 0.0 where coordinate j moves both shapes of pair p rigidly together.

    A joint moves a shape only if its child frame is (an ancestor of) a frame the shape is
    fixed in. A joint whose child frame is an ancestor of (or is) every frame of both shapes of
    a same-robot pair moves them rigidly together: every such frame's pose is that child
    frame's pose times a relative pose that depends only on the joints below it, so seen from
    the child frame the joint does nothing (and the distance of the two shapes does not depend
    on the frame it is seen from). A coordinate is dropped when every joint it drives (itself
    and its mimic joints) that moves either shape is such a common ancestor; the others move
    each point by at most its reach (a chain: the joints 1..f0 of the lowest frame f0 of the
    two shapes). Only shape_i's frame columns are read.
    """
    mask = np.ones((len(pairs), cell.n_joints))
    if len(pairs) == 0:
        return mask
    owner = np.full(len(shape_i), -1, dtype=np.int64)  # each shape's robot instance (-1: the world)
    for r, (inst, off) in enumerate(zip(cell.robots, offsets)):
        mine = (shape_i[:, layout.SHAPE_FRAME] >= off) & (shape_i[:, layout.SHAPE_FRAME] < off + inst.robot.n_frames)
        owner[mine] = r
    a, b = pairs[:, 0], pairs[:, 1]
    first = 0
    for r, (inst, off) in enumerate(zip(cell.robots, offsets)):
        n = inst.robot.n_joints
        same = np.flatnonzero((owner[a] == r) & (owner[b] == r))
        if len(same):
            tree = kinematic_tree(inst.robot)
            cols = [
                shape_i[a[same], layout.SHAPE_FRAME],
                shape_i[a[same], layout.SHAPE_FRAME_B],
                shape_i[b[same], layout.SHAPE_FRAME],
                shape_i[b[same], layout.SHAPE_FRAME_B],
            ]
            moved = [tree.moves[:, c - off] for c in cols]  # (rows, pairs) each
            common = moved[0] & moved[1] & moved[2] & moved[3]
            rigid = ~(moved[0] | moved[1] | moved[2] | moved[3]) | common  # the row changes nothing
            keep = np.zeros((n, len(same)), dtype=bool)
            np.logical_or.at(keep, tree.source, ~rigid)
            mask[same[:, None], first + np.arange(n)[None, :]] = keep.T.astype(np.float64)
        first += n
    return mask


def norm3(v) -> float:
    """Euclidean norm of a 3-vector, the one way every reach bound computes it."""
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


@dataclass(frozen=True, slots=True, eq=False)
class KinematicTree:
    """A robot's kinematic tree for the motion bounds, robot-local (R joint rows: the state
    joints, then the mimics; F = n_frames frames, row r drives frame r + 1)."""

    source: np.ndarray  # (R,) the state coordinate driving row r
    weight: np.ndarray  # (R,) |multiplier|: the row moves by weight per unit of its coordinate
    prismatic: np.ndarray  # (R,) bool
    moves: np.ndarray  # (R, F) bool: row r moves frame f (its child is f or an ancestor of f)
    length: np.ndarray  # (R, F) for revolute rows: a bound on the distance of frame f's origin
    #                     from the row's axis, over every configuration (where moves)


def kinematic_tree(robot: Robot) -> KinematicTree:
    """The kinematic tree of `robot` and its step bounds.

    The origins of a frame and of its parent are at most `step` apart: sqrt(a^2 + d^2) for a DH
    row, |xyz| for a URDF revolute row (the rotation turns about the child's own origin), and
    for a prismatic row the larger of the two distances at the ends of its range (the distance
    is convex along the stroke; a mimic row's stroke is its source's range mapped by multiplier
    and offset). The axis of a revolute joint passes through the origin of its parent frame
    (standard DH) or of its child frame (modified DH, URDF). A frame f the joint moves is then
    at most the sum of the steps on the path down to f from the axis's frame (triangle
    inequality): for DH rows the sum counts from the parent frame (for modified rows one step
    more than needed), for URDF rows from the child frame.
    """
    rows = list(robot.joints) + list(robot.mimics)
    n_rows, n_frames = len(rows), robot.n_frames
    urdf = robot.convention == Convention.URDF
    parent = np.zeros(n_frames, dtype=np.int64)  # parent frame of each frame (the root: -1)
    parent[0] = -1
    step = np.zeros(n_frames)
    source = np.zeros(n_rows, dtype=np.int64)
    weight = np.zeros(n_rows)
    prismatic = np.zeros(n_rows, dtype=bool)
    for r, j in enumerate(rows):
        parent[r + 1] = (r if j.parent < 0 else j.parent) if r < robot.n_joints else j.parent
        src = r if j.mimic < 0 else j.mimic
        source[r], weight[r] = src, abs(j.multiplier)
        prismatic[r] = j.type == JointType.PRISMATIC
        lo, hi = robot.joints[src].lower, robot.joints[src].upper
        ends = (j.multiplier * lo + j.offset, j.multiplier * hi + j.offset)
        if urdf:
            xyz = np.asarray(j.origin.xyz)
            if prismatic[r]:
                axis = np.asarray(j.origin.rotation).reshape(3, 3) @ np.asarray(j.axis)
                step[r + 1] = max(norm3(xyz + ends[0] * axis), norm3(xyz + ends[1] * axis))
            else:
                step[r + 1] = norm3(xyz)
        else:
            d = max(abs(j.d + ends[0]), abs(j.d + ends[1])) if prismatic[r] else abs(j.d)
            step[r + 1] = float(np.hypot(j.a, d))
    moves = np.zeros((n_rows, n_frames), dtype=bool)
    length = np.zeros((n_rows, n_frames))
    for f in range(1, n_frames):
        path = []  # frames from f up to the root, f first
        g = f
        while g > 0:
            path.append(g)
            g = parent[g]
        path.reverse()  # top-down: path[k] is driven by row path[k] - 1
        for k, g in enumerate(path):
            r = g - 1
            moves[r, f] = True
            below = path[k + 1 :] if urdf else path[k:]  # the axis passes through the child's (URDF) or parent's origin
            length[r, f] = sum(step[h] for h in below)
    return KinematicTree(source=source, weight=weight, prismatic=prismatic, moves=moves, length=length)


def reach_table(cell: CellSpec | Cell, specs: list, offsets: list[int]) -> np.ndarray:
    """`CellArrays.reach`: configuration-independent motion bounds (see there).

    A point p fixed in frame f is at most `KinematicTree.length` + |p| from the axis of a revolute
    joint that moves f (triangle inequality: |p| is its distance from f's origin), so it moves
    at most that far per radian; the whole shape at most that plus its own extent around p
    (capsule or sphere radius, box half-diagonal; a hull: p the centre of a sphere holding its
    vertices, the extent its radius); a capsule's other points lie between its two
    ends, and distance to an axis is convex, so the larger of the two ends' bounds covers them.
    A prismatic joint moves every point it rides on by exactly 1 per metre. A coordinate drives
    its joint and its mimic joints: the shape moves by at most the sum of their bounds, each
    times |multiplier|.
    """
    reach = np.zeros((len(specs), cell.n_joints))
    starts = {}  # robot instance -> (first global joint index, frame offset, robot, tree)
    k = 0
    for inst, off in zip(cell.robots, offsets):
        starts[inst.name] = (k, off, inst.robot, kinematic_tree(inst.robot))
        k += inst.robot.n_joints
    for s, (_, spec, _, owner, _) in enumerate(specs):
        if owner is None:
            continue  # obstacles and the platform never move
        first, off, robot, tree = starts[owner]
        if spec.kind == ShapeKind.HULL:  # every vertex, so the hull, within `radius` of the centre
            centre, extent = hull_sphere(np.asarray(spec.points, dtype=np.float64).reshape(-1, 3))
            points = [(spec.frame - off, tuple(centre.tolist()))]
        elif spec.kind in (ShapeKind.CAPSULE, ShapeKind.SPHERE, ShapeKind.CYLINDER):
            # every point of a cylinder, as of a capsule, lies within `radius` of its axis segment
            extent = spec.radius
            points = [(spec.frame - off, spec.xyz), (spec.frame_b - off, spec.xyz_b)]
        else:
            extent = norm3(spec.half_extents)
            points = [(spec.frame - off, spec.xyz)]
        for r in range(len(tree.source)):
            bound = 0.0
            for frame, xyz in points:
                if not tree.moves[r, frame]:
                    continue
                if tree.prismatic[r]:
                    bound = 1.0
                else:
                    bound = max(bound, tree.length[r, frame] + norm3(xyz) + extent)
            if bound > 0.0:
                reach[s, first + tree.source[r]] += tree.weight[r] * bound
    return reach
