"""Loads and obstacles that change per request, attached to a compiled cell.

The paper's motivating case: a line controller sends the load it is carrying with every call.
Attaching the loads to a compiled copy of the cell without loads (its skeleton, cached per
cell under a lock) costs a small part of compiling the whole cell (docs/BENCHMARKS.md, "Costs
quoted by the code") and gives exactly the tables `compile_cell` would (tests compare them).
Obstacles that change (a fixture moved, a pallet in another place: `Cell.with_obstacles`) are
attached the same way, to a skeleton of the cell without obstacles (`attach_obstacles`).
"""

from __future__ import annotations

import math
import struct
import threading
import weakref
from collections import OrderedDict
from dataclasses import dataclass, field, replace

import numpy as np

from ._core import layout
from ._core.layout import ShapeKind
from .bounds import kinematic_tree, norm3, sweep_mask
from .compilation import compile_cell, frozen, group_firsts, load_spec, matrix_order, put_group_spheres, shape_rows
from .errors import ModelError
from .model import Cell, CellArrays, Load, Role, ShapeSpec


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
    return _cached_skeleton(_skeletons, cell, Role.LOAD, _build_load_skeleton)


def _cached_skeleton(cache: weakref.WeakKeyDictionary, cell: Cell, role: Role, build):
    """`build(cell)`, the cell compiled without its shapes of `role`, kept in `cache` by the
    cell's arrays; None (kept too) when the cell's collision overrides name such a shape."""
    with _skeleton_lock:
        if cell.arrays in cache:
            return cache[cell.arrays]
    kept = {n for n, r in zip(cell.shape_names, cell.shape_roles) if r != role}
    named = {n for pair in cell.allow | cell.check for n in pair} | set(cell.platform_ignore)
    skeleton = build(cell) if named <= kept else None
    with _skeleton_lock:
        cache[cell.arrays] = skeleton
    return skeleton


def _build_load_skeleton(cell: Cell) -> _Skeleton:
    """A `_Skeleton` of `cell`: compiled without loads, and where loads go into it."""
    bare = compile_cell(replace(cell.spec, loads=()))
    roles = bare.shape_roles
    n_links = sum(1 for role in roles if role == Role.LINK)
    links = [n.split("/", 1) for n in bare.shape_names[:n_links]]
    return _Skeleton(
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


# --------------------------------------------------------------------------- obstacles


@dataclass(frozen=True, slots=True, eq=False)
class _ObstacleSkeleton:
    """A compiled cell without obstacles, and where obstacles go into it. Holds no reference to
    the cell it was made from (it is cached weakly by that cell's arrays, and by those of the
    cells made from it).

    An obstacle never moves, and its pairs are never two shapes of one robot, so a pair of an
    obstacle and a link or load is static (`compile_cell` leaves it out of the matrix and
    computes its distance once) exactly when that shape's reach is zero (`static_partners`)."""

    bare: Cell  # the cell compiled with obstacles=() (its loads kept)
    front: int  # obstacles are inserted after the links and loads, before the platform
    static: tuple  # the bare cell's static pairs, every shape pair of each: (i, j, distance), bare indices
    static_partners: np.ndarray  # the links and loads (bare indices) no coordinate moves
    frames: np.ndarray  # the frames at the home state (`compile_cell` computes static distances there)
    partner_world: np.ndarray  # the static partners' rows placed in the world at home
    partner_kinds: np.ndarray  # their ShapeKind codes
    matrices: dict = field(default_factory=dict)  # obstacle pattern -> _ObstacleMatrix (bounded)
    rows: OrderedDict = field(default_factory=OrderedDict)  # obstacle key -> _ObstacleRows (bounded)


_obstacle_skeletons: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # CellArrays -> _ObstacleSkeleton | None


def _obstacle_skeleton(cell: Cell) -> _ObstacleSkeleton | None:
    """The cell's skeleton without obstacles, or None when obstacles cannot be attached
    incrementally (the cell's collision overrides name an obstacle)."""
    return _cached_skeleton(_obstacle_skeletons, cell, Role.OBSTACLE, _build_obstacle_skeleton)


def _build_obstacle_skeleton(cell: Cell) -> _ObstacleSkeleton:
    """An `_ObstacleSkeleton` of `cell`: compiled without obstacles, and where obstacles go into it."""
    bare = compile_cell(replace(cell.spec, obstacles=()))
    a = bare.arrays
    front = sum(1 for role in bare.shape_roles if role in (Role.LINK, Role.LOAD))
    shapes = {}  # name -> its shape indices
    for s, name in enumerate(bare.shape_names):
        shapes.setdefault(name, []).append(s)
    checked = {(i, j) for i, j, *_ in a.pairs.tolist()}
    # The collision-matrix rule is one of names (`_default_pair`, the overrides), so every shape
    # pair of a static pair's two names passed it: those not in the matrix are the static ones.
    static = tuple(
        (i, j, d) for n, m, d in bare.static_pairs for i in shapes[n] for j in shapes[m] if (min(i, j), max(i, j)) not in checked
    )
    partners = np.flatnonzero(~np.any(a.reach[:front] > 0.0, axis=1)).astype(np.int64)
    frames = a.fixed_frames.copy()
    world = np.zeros((len(partners), a.shape_f.shape[1]))
    if len(partners):  # placed as `compilation._static_distances` places them
        from ._core.detection import forward_kinematics, world_shapes_kernel

        forward_kinematics(np.ascontiguousarray(bare.home, dtype=np.float64), a.joint_i, a.joint_f, frames)
        placed = np.zeros(a.shape_f.shape)
        world_shapes_kernel(frames, a.shape_i, a.shape_f, placed, np.zeros((len(placed), layout.SPHERE_WIDTH)))
        world = placed[partners]
    return _ObstacleSkeleton(
        bare=bare,
        front=front,
        static=static,
        static_partners=partners,
        frames=frames,
        partner_world=world,
        partner_kinds=a.shape_i[partners, layout.SHAPE_KIND].copy(),
    )


def attach_obstacles(cell: Cell, obstacles: tuple[ShapeSpec, ...]) -> Cell:
    """`cell` with `obstacles` (world-frame shapes, as `cell.obstacles`) instead of its own: equal
    to `compile_cell(replace(cell.spec, obstacles=obstacles))`, computed from the cell's skeleton
    without obstacles by compiling only the obstacle rows (an obstacle given again, unchanged,
    reuses its rows: a request that moves one fixture compiles one)."""
    skeleton = _obstacle_skeleton(cell)
    if skeleton is None:
        return compile_cell(replace(cell.spec, obstacles=obstacles))
    out = _attach_obstacles(skeleton, obstacles)
    with _skeleton_lock:
        _obstacle_skeletons[out.arrays] = skeleton  # its obstacles replaced again: the same skeleton
    return out


@dataclass(frozen=True, slots=True, eq=False)
class _ObstacleRows:
    """One obstacle compiled: its `shape_i` row (without its group), its `shape_f` row at its own
    width with its group sphere and box, and its distances to the skeleton's static partners."""

    row_i: np.ndarray
    row_f: np.ndarray
    static_distances: tuple[float, ...]


_OBSTACLE_ROWS_PER_CELL = 256  # compiled obstacles kept per skeleton


def _obstacle_key(spec: ShapeSpec) -> tuple:
    """What an obstacle's rows depend on, bit for bit (a -0.0 is not a 0.0 in the tables)."""
    values = (*spec.xyz, *spec.xyz_b, *spec.rotation, spec.radius, *spec.half_extents, *spec.normal)
    values += tuple(v for p in spec.points for v in p)
    return spec.name, int(spec.kind), spec.part, len(spec.points), struct.pack(f"<{len(values)}d", *values)


def _obstacle_rows(sk: _ObstacleSkeleton, spec: ShapeSpec) -> _ObstacleRows:
    key = _obstacle_key(spec)
    with _skeleton_lock:
        found = sk.rows.get(key)
        if found is not None:
            sk.rows.move_to_end(key)
            return found
    row_i, row_f = shape_rows([spec])
    row_i[:, layout.SHAPE_GROUP] = 0
    put_group_spheres(row_i, row_f)  # the group of one shape: its sphere and box from its row alone
    distances = ()
    if len(sk.static_partners):  # as `compilation._static_distances` computes them
        from ._core.detection import world_shapes_kernel
        from ._core.geometry import closest_points

        world = np.zeros(row_f.shape)
        world_shapes_kernel(sk.frames, row_i, row_f, world, np.zeros((1, layout.SPHERE_WIDTH)))
        kind, out = row_i[:, layout.SHAPE_KIND][0], np.zeros(6)
        distances = tuple(
            float(closest_points(sk.partner_kinds[t], sk.partner_world[t], kind, world[0], out))
            for t in range(len(sk.static_partners))
        )
    rows = _ObstacleRows(row_i=frozen(row_i, np.int64), row_f=frozen(row_f, np.float64), static_distances=distances)
    with _skeleton_lock:
        sk.rows[key] = rows
        while len(sk.rows) > _OBSTACLE_ROWS_PER_CELL:
            sk.rows.popitem(last=False)
    return rows


def _widened(rows: np.ndarray, width: int) -> np.ndarray:
    """Shape rows `width` floats wide: the geometry at the front, the last GROUP_LOCAL floats at
    the end (as `shape_rows` lays out a row of a cell with a wider hull)."""
    if rows.shape[1] == width:
        return rows
    out = np.zeros((len(rows), width))
    head = rows.shape[1] - layout.GROUP_LOCAL
    out[:, :head] = rows[:, :head]
    out[:, width - layout.GROUP_LOCAL :] = rows[:, head:]
    return out


def _attach_obstacles(sk: _ObstacleSkeleton, obstacles: tuple[ShapeSpec, ...]) -> Cell:
    bare, front = sk.bare, sk.front
    a = bare.arrays
    matrix = _obstacle_matrix(sk, tuple((o.name, o.kind, o.part) for o in obstacles))
    rows = [_obstacle_rows(sk, o) for o in obstacles]
    width = max([a.shape_f.shape[1]] + [r.row_f.shape[1] for r in rows])
    new_i = np.concatenate([a.shape_i[:0]] + [r.row_i for r in rows])
    new_f = np.concatenate([np.zeros((0, width))] + [_widened(r.row_f, width) for r in rows])

    def insert(rows: np.ndarray, new: np.ndarray) -> np.ndarray:
        return np.concatenate([rows[:front], new, rows[front:]])

    shape_i = insert(a.shape_i, new_i)
    shape_i[:, layout.SHAPE_GROUP] = matrix.groups
    arrays = CellArrays(
        joint_i=a.joint_i,
        joint_f=a.joint_f,
        fixed_frames=a.fixed_frames,
        shape_i=frozen(shape_i, np.int64),
        shape_f=frozen(insert(_widened(a.shape_f, width), new_f), np.float64),
        pairs=matrix.pairs,
        reach=matrix.reach,
        pair_sweep=matrix.pair_sweep,
    )
    static = {}  # as `compilation._by_name`: each pair of names once, the smallest of its distances
    for key, d, (m, t) in zip(matrix.static_keys, matrix.static_distances, matrix.static_sources):
        if m >= 0:
            d = rows[m].static_distances[t]
        static[key] = min(d, static.get(key, math.inf))
    return replace(
        bare,
        spec=replace(bare.spec, obstacles=obstacles),
        shape_names=matrix.shape_names,
        shape_kinds=matrix.shape_kinds,
        shape_roles=matrix.shape_roles,
        pair_names=matrix.pair_names,
        shape_parts=matrix.shape_parts,
        pair_parts=matrix.pair_parts,
        static_pairs=tuple((n, m, d) for (n, m), d in static.items()),
        arrays=arrays,
    )


@dataclass(frozen=True, slots=True, eq=False)
class _ObstacleMatrix:
    """The names, the collision matrix and the static pairs of a cell with obstacles: they depend
    only on the obstacles' names, kinds and parts, not on their sizes and poses."""

    shape_names: tuple[str, ...]
    shape_kinds: tuple[ShapeKind, ...]
    shape_roles: tuple[Role, ...]
    pairs: np.ndarray
    pair_names: tuple[tuple[str, str], ...]
    shape_parts: tuple[int, ...]
    pair_parts: tuple[tuple[int, int], ...]
    sweep_mask: np.ndarray  # `sweep_mask` of these pairs
    groups: np.ndarray  # `shape_i`'s SHAPE_GROUP column
    reach: np.ndarray  # `CellArrays.reach`: an obstacle's rows are zero, so it depends on no obstacle's pose
    pair_sweep: np.ndarray  # `CellArrays.pair_sweep`, likewise
    # every static shape pair, in `compile_cell`'s order (by the first shape, then the second):
    static_keys: tuple[tuple[str, str], ...]  # its two names
    static_distances: tuple[float, ...]  # the bare cell's distance (m), or 0.0 for an obstacle's:
    static_sources: tuple[tuple[int, int], ...]  # (obstacle m, partner t) of an obstacle's pair, else (-1, -1)


def _obstacle_matrix(sk: _ObstacleSkeleton, pattern: tuple[tuple[str, ShapeKind, int], ...]) -> _ObstacleMatrix:
    with _skeleton_lock:
        found = sk.matrices.get(pattern)
    if found is not None:
        return found
    bare, front, k = sk.bare, sk.front, len(pattern)
    names = [f"obstacle/{name}" for name, _, _ in pattern]
    keys = [(n, part) for n, (_, _, part) in zip(names, pattern)]
    if len(set(keys)) != k:
        dup = sorted({n for n, key in zip(names, keys) if keys.count(key) > 1})
        raise ModelError(f"duplicate shape names {dup}", file=bare.file, field="obstacles.name")
    shape_names = bare.shape_names[:front] + tuple(names) + bare.shape_names[front:]
    groups = group_firsts(shape_names)
    frames = np.concatenate(  # only the frame columns matter here: an obstacle's are the world's, 0
        [bare.arrays.shape_i[:front], np.zeros((k, layout.SHAPE_I_WIDTH), dtype=np.int64), bare.arrays.shape_i[front:]]
    )
    # The rules of `_default_pair` (no override names an obstacle here): every link and load, no
    # other obstacle and not the platform; static (left out) with a partner no coordinate moves.
    still = {int(s): t for t, s in enumerate(sk.static_partners.tolist())}
    moving = np.array([(s, front + m) for m in range(k) for s in range(front) if s not in still], dtype=np.int64)
    old = bare.arrays.pairs[:, : layout.PAIR_B + 1].copy()
    old[old >= front] += k
    pairs = frozen(matrix_order(np.concatenate([old, moving.reshape(-1, 2)]), groups), np.int64)
    shift = lambda i: i + k if i >= front else i  # noqa: E731  a bare index in the cell with obstacles
    entries = [(shift(i), shift(j), d, (-1, -1)) for i, j, d in sk.static]
    entries += [(s, front + m, 0.0, (m, t)) for m in range(k) for s, t in still.items()]
    entries.sort(key=lambda e: (e[0], e[1]))
    counts = {}
    for name in shape_names:
        counts[name] = counts.get(name, 0) + 1
    given = bare.shape_parts[:front] + tuple(part for _, _, part in pattern) + bare.shape_parts[front:]
    parts = tuple(part if counts[name] > 1 else -1 for name, part in zip(shape_names, given))
    mask = frozen(sweep_mask(bare, bare.frame_offsets, frames, pairs), np.float64)
    reach = frozen(
        np.concatenate([bare.arrays.reach[:front], np.zeros((k, bare.n_joints)), bare.arrays.reach[front:]]), np.float64
    )
    matrix = _ObstacleMatrix(
        shape_names=shape_names,
        shape_kinds=bare.shape_kinds[:front] + tuple(kind for _, kind, _ in pattern) + bare.shape_kinds[front:],
        shape_roles=bare.shape_roles[:front] + (Role.OBSTACLE,) * k + bare.shape_roles[front:],
        pairs=pairs,
        pair_names=tuple((shape_names[i], shape_names[j]) for i, j, *_ in pairs.tolist()),
        shape_parts=parts,
        pair_parts=tuple((parts[i], parts[j]) for i, j, *_ in pairs.tolist()),
        sweep_mask=mask,
        groups=groups,
        reach=reach,
        pair_sweep=frozen((reach[pairs[:, 0]] + reach[pairs[:, 1]]) * mask, np.float64),
        static_keys=tuple((shape_names[i], shape_names[j]) for i, j, _, _ in entries),
        static_distances=tuple(d for _, _, d, _ in entries),
        static_sources=tuple(src for _, _, _, src in entries),
    )
    with _skeleton_lock:
        if len(sk.matrices) >= _LOAD_MATRICES_PER_CELL:
            del sk.matrices[next(iter(sk.matrices))]  # the oldest (dicts keep insertion order)
        sk.matrices[pattern] = matrix
    return matrix
