"""Loads that change per request, attached to a compiled cell.

The paper's motivating case: a line controller sends the load it is carrying with every call.
Attaching the loads to a compiled copy of the cell without loads (its skeleton, cached per
cell under a lock) costs a small part of compiling the whole cell (docs/BENCHMARKS.md, "Costs
quoted by the code") and gives exactly the tables `compile_cell` would (tests compare them).
"""

from __future__ import annotations

import threading
import weakref
from dataclasses import dataclass, field, replace

import numpy as np

from ._core import layout
from ._core.layout import ShapeKind
from .bounds import kinematic_tree, norm3, sweep_mask
from .compilation import compile_cell, frozen, group_firsts, load_spec, matrix_order, put_group_spheres, shape_rows
from .errors import ModelError
from .model import Cell, CellArrays, Load, Role


@dataclass(frozen=True, slots=True, eq=False)
class _Skeleton:
    """A compiled cell without loads, and where loads go into it. Holds no reference to the
    cell it was made from (it is cached weakly by that cell's arrays)."""

    bare: Cell  # the cell compiled with loads=()
    n_links: int  # loads are inserted after the robots' links, before obstacles and platform
    by_name: dict  # robot instance name -> (RobotInstance, first global frame index)
    flange: dict  # robot instance name -> (base_T_flange 4x4, flange reach terms: see `_flange_reach`)
    partners: dict  # robot instance name -> link shapes a load on its flange is checked against
    obstacles: np.ndarray  # bare indices of the obstacles (every load is checked against them)
    platform: int  # bare index of the platform, -1 without one
    matrices: dict = field(default_factory=dict)  # load pattern -> _LoadMatrix (bounded)


_skeletons: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # CellArrays -> _Skeleton | None
_skeleton_lock = threading.Lock()


def _skeleton(cell: Cell) -> _Skeleton | None:
    """The cell's skeleton, or None when loads cannot be attached incrementally (the cell's
    collision overrides name a load, so the whole matrix must be rebuilt)."""
    with _skeleton_lock:
        if cell.arrays in _skeletons:
            return _skeletons[cell.arrays]
    bare_names = {n for n, role in zip(cell.shape_names, cell.shape_roles) if role != Role.LOAD}
    named = {n for pair in cell.allow | cell.check for n in pair} | set(cell.platform_ignore)
    skeleton = None
    if named <= bare_names:
        bare = compile_cell(replace(cell.spec, loads=()))
        roles = bare.shape_roles
        n_links = sum(1 for role in roles if role == Role.LINK)
        links = [n.split("/", 1) for n in bare.shape_names[:n_links]]
        skeleton = _Skeleton(
            bare=bare,
            n_links=n_links,
            by_name={r.name: (r, off) for r, off in zip(cell.robots, cell.frame_offsets)},
            flange={r.name: (r.robot.flange.matrix(), _flange_reach(cell, r.name)) for r in cell.robots},
            partners={
                r.name: np.array(
                    [s for s, (owner, link) in enumerate(links) if owner != r.name or link not in r.robot.flange_links],
                    dtype=np.int64,
                )
                for r in cell.robots
            },
            obstacles=np.array([s for s, role in enumerate(roles) if role == Role.OBSTACLE], dtype=np.int64),
            platform=roles.index(Role.PLATFORM) if Role.PLATFORM in roles else -1,
        )
    with _skeleton_lock:
        _skeletons[cell.arrays] = skeleton
    return skeleton


def _flange_reach(cell: Cell, robot: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """For a shape fixed in `robot`'s flange frame, `reach_table`'s row is the sum, over the
    joint rows moving the flange, of `weight * 1` (prismatic) or `weight * (length + |p| +
    extent)` (revolute) into column `cols`: the arrays (cols, weight, length, prismatic) of
    those rows, and whether no two of them share a column."""
    first = 0
    for inst in cell.robots:
        if inst.name == robot:
            tree = kinematic_tree(inst.robot)
            rows = np.flatnonzero(tree.moves[:, inst.robot.flange_frame])
            cols = first + tree.source[rows]
            length = tree.length[rows, inst.robot.flange_frame]
            return cols, tree.weight[rows], length, tree.prismatic[rows], len(set(cols.tolist())) == len(cols)
        first += inst.robot.n_joints
    raise ModelError(f"no robot instance {robot!r} in cell {cell.id!r}", field="robot")


def attach_loads(cell: Cell, loads: tuple[Load, ...]) -> Cell:
    """`cell` carrying `loads` instead of its own: equal to `compile_cell(replace(cell.spec,
    loads=loads))`, computed from the cell's skeleton by compiling only the load rows."""
    skeleton = _skeleton(cell)
    if skeleton is None:
        return compile_cell(replace(cell.spec, loads=loads))
    return _attach(cell, skeleton, loads)


def _attach(cell: Cell, sk: _Skeleton, loads: tuple[Load, ...]) -> Cell:
    bare, n_links, k = sk.bare, sk.n_links, len(loads)
    a = bare.arrays
    specs = [load_spec(cell, sk.by_name, load, sk.flange[load.robot][0]) for load in loads]
    matrix = _load_matrix(sk, tuple((load.robot, load.name, load.kind) for load in loads))
    load_i, load_f = shape_rows([s[1] for s in specs], a.shape_f.shape[1])  # loads are never hulls
    load_reach = np.empty((k, cell.n_joints))
    for m, (_, spec, _, owner, _) in enumerate(specs):
        cols, weight, length, prismatic, distinct = sk.flange[owner][1]
        extent = spec.radius if spec.kind in (ShapeKind.SPHERE, ShapeKind.CYLINDER) else norm3(spec.half_extents)
        far = max(norm3(spec.xyz), norm3(spec.xyz_b)) if spec.kind == ShapeKind.CYLINDER else norm3(spec.xyz)
        values = weight * np.where(prismatic, 1.0, length + far + extent)  # as `reach_table` (its larger end)
        load_reach[m] = 0.0
        if distinct:
            load_reach[m, cols] = values
        else:
            np.add.at(load_reach[m], cols, values)

    def insert(rows: np.ndarray, new: np.ndarray, dtype) -> np.ndarray:
        return frozen(np.concatenate([rows[:n_links], new, rows[n_links:]]), dtype)

    shape_i = np.concatenate([a.shape_i[:n_links], load_i, a.shape_i[n_links:]])
    shape_i[:, layout.SHAPE_GROUP] = matrix.groups
    shape_f = np.concatenate([a.shape_f[:n_links], load_f, a.shape_f[n_links:]])
    put_group_spheres(shape_i, shape_f, range(n_links, n_links + k))  # each load is a group
    shape_i = frozen(shape_i, np.int64)
    reach = insert(a.reach, load_reach, np.float64)
    arrays = CellArrays(
        joint_i=a.joint_i,
        joint_f=a.joint_f,
        fixed_frames=a.fixed_frames,
        shape_i=shape_i,
        shape_f=frozen(shape_f, np.float64),
        pairs=matrix.pairs,
        reach=reach,
        pair_sweep=frozen((reach[matrix.pairs[:, 0]] + reach[matrix.pairs[:, 1]]) * matrix.sweep_mask, np.float64),
    )
    return replace(
        bare,
        spec=replace(bare.spec, loads=loads),
        shape_names=matrix.shape_names,
        shape_kinds=matrix.shape_kinds,
        shape_roles=matrix.shape_roles,
        pair_names=matrix.pair_names,
        shape_parts=matrix.shape_parts,
        pair_parts=matrix.pair_parts,
        arrays=arrays,
    )


@dataclass(frozen=True, slots=True, eq=False)
class _LoadMatrix:
    """The names and the collision matrix of a cell carrying loads: they depend only on which
    robot carries which load of which kind, not on the loads' sizes and offsets."""

    shape_names: tuple[str, ...]
    shape_kinds: tuple[ShapeKind, ...]
    shape_roles: tuple[Role, ...]
    pairs: np.ndarray
    pair_names: tuple[tuple[str, str], ...]
    shape_parts: tuple[int, ...]
    pair_parts: tuple[tuple[int, int], ...]
    sweep_mask: np.ndarray  # `sweep_mask` of these pairs
    groups: np.ndarray  # `shape_i`'s SHAPE_GROUP column


_LOAD_MATRICES_PER_CELL = 64  # load patterns (robot, name, kind per load) kept per cell


def _load_matrix(sk: _Skeleton, pattern: tuple[tuple[str, str, ShapeKind], ...]) -> _LoadMatrix:
    with _skeleton_lock:
        found = sk.matrices.get(pattern)
    if found is not None:
        return found
    bare, n_links, k = sk.bare, sk.n_links, len(pattern)
    names = [f"{robot}/{name}" for robot, name, _ in pattern]
    if len(set(names)) != k:
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ModelError(f"duplicate shape names {dup}", file=bare.file, field="loads.name")
    # The rules of `_default_pair` (no override names a load here): links of other robots and
    # their own robot's links off the flange, loads of other robots, obstacles, and the
    # platform unless the load is on its ignore list.
    pairs = [bare.arrays.pairs[:, : layout.PAIR_B + 1].copy()]
    pairs[0][pairs[0] >= n_links] += k
    for m, (robot, _, _) in enumerate(pattern):
        li = n_links + m
        others = [n_links + m2 for m2 in range(m + 1, k) if pattern[m2][0] != robot]
        fixed = sk.obstacles + k
        if sk.platform >= 0 and names[m] not in bare.platform_ignore:
            fixed = np.append(fixed, sk.platform + k)
        partners = np.concatenate([sk.partners[robot], np.array(others, dtype=np.int64), fixed])
        block = np.empty((len(partners), 2), dtype=np.int64)
        block[:, 0] = np.minimum(partners, li)
        block[:, 1] = np.maximum(partners, li)
        pairs.append(block)
    shape_names = bare.shape_names[:n_links] + tuple(names) + bare.shape_names[n_links:]
    groups = group_firsts(shape_names)
    pairs = frozen(matrix_order(np.concatenate(pairs), groups), np.int64)
    shape_parts = bare.shape_parts[:n_links] + (-1,) * k + bare.shape_parts[n_links:]
    load_frames = np.zeros((k, layout.SHAPE_I_WIDTH), dtype=np.int64)  # only the frame columns matter here
    for m, (robot, _, _) in enumerate(pattern):
        inst, off = sk.by_name[robot]
        load_frames[m, layout.SHAPE_FRAME] = load_frames[m, layout.SHAPE_FRAME_B] = inst.robot.flange_frame + off
    frames = np.concatenate([bare.arrays.shape_i[:n_links], load_frames, bare.arrays.shape_i[n_links:]])
    matrix = _LoadMatrix(
        groups=groups,
        sweep_mask=frozen(sweep_mask(bare, bare.frame_offsets, frames, pairs), np.float64),
        shape_names=shape_names,
        shape_kinds=bare.shape_kinds[:n_links] + tuple(kind for _, _, kind in pattern) + bare.shape_kinds[n_links:],
        shape_roles=bare.shape_roles[:n_links] + (Role.LOAD,) * k + bare.shape_roles[n_links:],
        pairs=pairs,
        pair_names=tuple((shape_names[i], shape_names[j]) for i, j, *_ in pairs.tolist()),
        shape_parts=shape_parts,
        pair_parts=tuple((shape_parts[i], shape_parts[j]) for i, j, *_ in pairs.tolist()),
    )
    with _skeleton_lock:
        if len(sk.matrices) >= _LOAD_MATRICES_PER_CELL:
            del sk.matrices[next(iter(sk.matrices))]  # the oldest (dicts keep insertion order)
        sk.matrices[pattern] = matrix
    return matrix
