"""Compilation of a cell specification into the compiled `Cell`: the shapes of every robot,
load, obstacle and the platform with global frames, the collision-matrix policy (which pairs
are checked, static pairs left out), and the flat tables the kernels read (`CellArrays`; the
row layouts are `layout.py`'s), with the compiled group spheres and boxes.

The motion bounds (`reach`, `pair_sweep`) are `bounds.py`'s; loads and obstacles attached to a
compiled cell per request are `attachment.py`'s.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ._core import layout
from ._core.layout import Convention, ShapeKind
from .bounds import hull_sphere, pair_sweep_table, reach_table
from .errors import ModelError
from .model import Cell, CellArrays, CellSpec, Joint, Load, Role, ShapeSpec


def _robot_shape_specs(cell: CellSpec) -> tuple[list[tuple[str, ShapeSpec, Role, str | None, int]], list[int]]:
    """Every shape of the cell as (name, spec with global frames, role, owner, link index), and
    each robot's first global frame index."""
    out = []
    offsets = []
    offset = 1  # frame 0 is the world
    for inst in cell.robots:
        offsets.append(offset)
        ordinal = {name: k for k, name in enumerate(inst.robot.link_names)}
        for link in inst.robot.links:
            spec = replace(link, frame=link.frame + offset, frame_b=link.frame_b + offset)
            out.append((f"{inst.name}/{link.name}", spec, Role.LINK, inst.name, ordinal[link.name]))
        offset += inst.robot.n_frames
    by_name = {r.name: (r, off) for r, off in zip(cell.robots, offsets)}
    for load in cell.loads:
        out.append(load_spec(cell, by_name, load))
    for obstacle in cell.obstacles:
        out.append((f"obstacle/{obstacle.name}", obstacle, Role.OBSTACLE, None, -1))
    if cell.platform is not None:
        out.append(("platform", cell.platform, Role.PLATFORM, None, -1))
    return out, offsets


def load_spec(
    cell: CellSpec | Cell, by_name: dict, load: Load, flange: np.ndarray | None = None
) -> tuple[str, ShapeSpec, Role, str, int]:
    """A load as a shape of the cell, fixed in its robot's flange frame (`by_name`: robot
    instance name -> (instance, first global frame index); `flange`: the robot's flange pose
    matrix when the caller has it)."""
    if load.robot not in by_name:
        raise ModelError(f"load {load.name!r} names unknown robot {load.robot!r}", file=cell.file, field="loads.robot")
    inst, off = by_name[load.robot]
    flange_T_load = (inst.robot.flange.matrix() if flange is None else flange) @ load.offset.matrix()
    xyz = tuple(flange_T_load[:3, 3].tolist())
    xyz_b = xyz
    if load.kind == ShapeKind.CYLINDER:  # the cap centres, half the length along the load's z either side
        half = 0.5 * load.length * flange_T_load[:3, 2]
        xyz, xyz_b = tuple((flange_T_load[:3, 3] - half).tolist()), tuple((flange_T_load[:3, 3] + half).tolist())
    spec = ShapeSpec(
        name=load.name,
        kind=load.kind,
        frame=inst.robot.flange_frame + off,
        xyz=xyz,
        frame_b=inst.robot.flange_frame + off,
        xyz_b=xyz_b,
        rotation=tuple(flange_T_load[:3, :3].ravel().tolist()),
        radius=load.radius,
        half_extents=load.half_extents,
    )
    return (f"{load.robot}/{load.name}", spec, Role.LOAD, load.robot, -1)


def _default_pair(cell: CellSpec, a: tuple, b: tuple) -> bool:
    """The collision-matrix rule for two shapes (before the cell's own overrides)."""
    name_a, _, role_a, owner_a, link_a = a
    name_b, _, role_b, owner_b, link_b = b
    roles = {role_a, role_b}
    robots = {r.name: r.robot for r in cell.robots}
    if Role.PLATFORM in roles:
        other = name_b if role_a == Role.PLATFORM else name_a
        return roles != {Role.PLATFORM, Role.OBSTACLE} and other not in cell.platform_ignore
    if roles == {Role.OBSTACLE}:
        return False  # fixed obstacles never move relative to each other
    if Role.OBSTACLE in roles:
        return True
    if owner_a != owner_b:
        return True
    robot = robots[owner_a]
    if roles == {Role.LINK}:
        if link_a == link_b:
            return False  # two shapes of one link
        key = frozenset((name_a.split("/", 1)[1], name_b.split("/", 1)[1]))
        if abs(link_a - link_b) <= 1 if robot.adjacent is None else key in robot.adjacent:
            return False  # adjacent links share a joint
        return key not in robot.allow
    if roles == {Role.LOAD}:
        return False  # two loads on one flange are one tool
    link_name = (name_a if role_a == Role.LINK else name_b).split("/", 1)[1]
    return link_name not in robot.flange_links


def compile_cell(spec: CellSpec) -> Cell:
    """Build the flat tables and the collision matrix of `spec`: the compiled spec."""
    if not isinstance(spec, CellSpec):
        raise TypeError(f"compile_cell takes a CellSpec, got {type(spec).__name__} (a compiled cell's is `cell.spec`)")
    specs, offsets = _robot_shape_specs(spec)
    names = [s[0] for s in specs]
    keys = [(s[0], s[1].part) for s in specs]
    if len(set(keys)) != len(keys):
        dup = sorted({n for n, k in zip(names, keys) if keys.count(k) > 1})
        raise ModelError(f"duplicate shape names {dup}", file=spec.file, field="loads.name")
    index = {n: i for i, n in enumerate(names)}
    for field_name, overrides in (("collision.allow", spec.allow), ("collision.check", spec.check)):
        for pair in overrides:
            for n in pair:
                if n not in index:
                    raise ModelError(f"unknown shape {n!r} (shapes: {', '.join(names)})", file=spec.file, field=field_name)
    for n in spec.platform_ignore:
        if n not in index:
            raise ModelError(f"unknown shape {n!r}", file=spec.file, field="platform.ignore")

    pairs = []
    for i in range(len(specs)):
        for j in range(i + 1, len(specs)):
            key = frozenset((names[i], names[j]))
            if specs[i][2] == Role.PLATFORM and specs[j][2] == Role.PLATFORM:
                continue
            wanted = _default_pair(spec, specs[i], specs[j])
            if key in spec.allow:
                wanted = False
            if key in spec.check:
                wanted = True
            if wanted:
                pairs.append((i, j))

    n_frames = 1 + sum(r.robot.n_frames for r in spec.robots)
    fixed = np.zeros((n_frames, 3, 4))
    fixed[:, :3, :3] = np.eye(3)
    n_state = sum(r.robot.n_joints for r in spec.robots)
    rows = []  # (joint, convention, child, parent, source): state rows of every robot, then mimic rows
    mimic_rows = []
    k = 0
    for inst, off in zip(spec.robots, offsets):
        fixed[off] = inst.base.matrix()[:3, :]
        for m, j in enumerate(inst.robot.joints):
            rows.append((j, inst.robot.convention, off + m + 1, off + (m if j.parent < 0 else j.parent), k + m))
        for m, j in enumerate(inst.robot.mimics):
            mimic_rows.append((j, inst.robot.convention, off + inst.robot.n_joints + 1 + m, off + j.parent, k + j.mimic))
        k += inst.robot.n_joints
    rows += mimic_rows
    joint_i = np.zeros((len(rows), layout.JOINT_I_WIDTH), dtype=np.int64)
    joint_f = np.zeros((len(rows), layout.JOINT_F_WIDTH))
    for r, (j, convention, child, parent, source) in enumerate(rows):
        _put_joint_row(joint_i[r], joint_f[r], j, convention, child, parent, source)

    shape_i, shape_f = shape_rows([spec for _, spec, _, _, _ in specs])
    reach = reach_table(spec, specs, offsets)
    pair_array = np.array(pairs, dtype=np.int64).reshape(-1, 2)
    sweep = pair_sweep_table(spec, offsets, shape_i, pair_array, reach)
    # Static pairs: no coordinate changes their distance (a zero sweep bound is exact: the
    # shapes ride on no joint that moves one relative to the other), so they are left out
    # of the matrix; their distance is a fact of the model, computed once here.
    moving = np.any(sweep > 0.0, axis=1) if len(pair_array) else np.zeros(0, dtype=bool)
    static = pair_array[~moving]
    groups = group_firsts(names)
    shape_i[:, layout.SHAPE_GROUP] = groups
    put_group_spheres(shape_i, shape_f)
    pair_array = matrix_order(pair_array[moving], groups)
    sweep = pair_sweep_table(spec, offsets, shape_i, pair_array, reach)
    counts = {}
    for name in names:
        counts[name] = counts.get(name, 0) + 1
    parts = tuple(s[1].part if counts[s[0]] > 1 else -1 for s in specs)

    arrays = CellArrays(
        joint_i=frozen(joint_i, np.int64),
        joint_f=frozen(joint_f, np.float64),
        fixed_frames=frozen(fixed, np.float64),
        shape_i=frozen(shape_i, np.int64),
        shape_f=frozen(shape_f, np.float64),
        pairs=frozen(pair_array, np.int64),
        reach=frozen(reach, np.float64),
        pair_sweep=frozen(sweep, np.float64),
    )
    static_d = _static_distances(arrays, static, spec.home)
    return Cell(
        spec=spec,
        margin=spec.margin,
        beat=spec.beat,
        n_joints=n_state,
        shape_names=tuple(names),
        shape_kinds=tuple(s[1].kind for s in specs),
        shape_roles=tuple(s[2] for s in specs),
        pair_names=tuple((names[i], names[j]) for i, j, *_ in pair_array.tolist()),
        shape_parts=parts,
        pair_parts=tuple((parts[i], parts[j]) for i, j, *_ in pair_array.tolist()),
        static_pairs=_by_name(names, static, static_d),
        frame_offsets=tuple(offsets),
        arrays=arrays,
    )


def group_firsts(names) -> np.ndarray:
    """`shape_i`'s SHAPE_GROUP column: for each shape, the index of the first shape of its link,
    load or obstacle (a link's shapes share its name and are consecutive)."""
    out = np.empty(len(names), dtype=np.int64)
    first = 0
    for s, name in enumerate(names):
        if s == 0 or name != names[s - 1]:
            first = s
        out[s] = first
    return out


def matrix_order(pairs: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """`pairs` (P, 2) as the compiled pairs table (P, PAIRS_WIDTH): ordered by the two shapes'
    groups, then the shapes, so that the pairs between two links are one run, each pair with
    the end of its run (PAIR_RUN_END: the kernels test the run's group spheres first)."""
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    ga, gb = groups[pairs[:, 0]], groups[pairs[:, 1]]
    order = np.lexsort((pairs[:, 1], pairs[:, 0], gb, ga))
    pairs, ga, gb = pairs[order], ga[order], gb[order]
    out = np.zeros((len(pairs), layout.PAIRS_WIDTH), dtype=np.int64)
    out[:, layout.PAIR_A] = pairs[:, 0]
    out[:, layout.PAIR_B] = pairs[:, 1]
    out[:, layout.PAIR_GROUP_A] = ga
    out[:, layout.PAIR_GROUP_B] = gb
    p = 0
    while p < len(pairs):
        e = p + 1
        while e < len(pairs) and ga[e] == ga[p] and gb[e] == gb[p]:
            e += 1
        out[p:e, layout.PAIR_RUN_END] = e
        p = e
    return out


def _by_name(names, pairs: np.ndarray, distances: list[float]) -> tuple[tuple[str, str, float], ...]:
    """Pairs of shapes as pairs of names, each once, with the smallest of their distances."""
    out: dict[tuple[str, str], float] = {}
    for (i, j), d in zip(pairs.tolist(), distances):
        key = (names[i], names[j])
        out[key] = min(d, out.get(key, math.inf))
    return tuple((a, b, d) for (a, b), d in out.items())


def _static_distances(arrays: CellArrays, static: np.ndarray, q: np.ndarray) -> list[float]:
    """Signed distances (m) of the static pairs `static` (P, 2), placed at state `q` (any
    state gives the same: nothing moves them relative to each other)."""
    if len(static) == 0:
        return []
    from ._core.detection import forward_kinematics, world_shapes_kernel
    from ._core.geometry import closest_points  # numba kernels: imported when a cell has static pairs

    frames = arrays.fixed_frames.copy()
    world = np.zeros(arrays.shape_f.shape)
    spheres = np.zeros((len(world), layout.SPHERE_WIDTH))
    forward_kinematics(np.ascontiguousarray(q, dtype=np.float64), arrays.joint_i, arrays.joint_f, frames)
    world_shapes_kernel(frames, arrays.shape_i, arrays.shape_f, world, spheres)
    kinds = arrays.shape_i[:, layout.SHAPE_KIND]
    out = np.zeros(6)
    return [float(closest_points(kinds[i], world[i], kinds[j], world[j], out)) for i, j in static.tolist()]


def _put_joint_row(
    row_i: np.ndarray, row_f: np.ndarray, j: Joint, convention: Convention, child: int, parent: int, source: int
) -> None:
    """Write one joint's `joint_i` and `joint_f` rows (global frames and state coordinate)."""
    row_i[layout.JOINT_CHILD] = child
    row_i[layout.JOINT_TYPE] = j.type
    row_i[layout.JOINT_CONVENTION] = convention
    row_i[layout.JOINT_PARENT] = parent
    row_i[layout.JOINT_SOURCE] = source
    row_f[layout.JOINT_LOWER] = j.lower
    row_f[layout.JOINT_UPPER] = j.upper
    row_f[layout.JOINT_MIMIC_MULTIPLIER] = j.multiplier
    row_f[layout.JOINT_MIMIC_OFFSET] = j.offset
    if convention == Convention.URDF:
        rot = np.asarray(j.origin.rotation, dtype=np.float64).reshape(3, 3)
        u = np.asarray(j.axis, dtype=np.float64)
        skew = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
        row_f[layout.JOINT_ROT_COS : layout.JOINT_ROT_COS + 9] = rot.ravel()
        row_f[layout.JOINT_ROT_SIN : layout.JOINT_ROT_SIN + 9] = (rot @ skew).ravel()
        row_f[layout.JOINT_ROT_VERS : layout.JOINT_ROT_VERS + 9] = np.outer(rot @ u, u).ravel()
        row_f[layout.JOINT_ORIGIN_XYZ : layout.JOINT_ORIGIN_XYZ + 3] = j.origin.xyz
        row_f[layout.JOINT_AXIS : layout.JOINT_AXIS + 3] = rot @ u
    else:
        row_f[layout.JOINT_A] = j.a
        row_f[layout.JOINT_COS_ALPHA] = np.cos(j.alpha)
        row_f[layout.JOINT_SIN_ALPHA] = np.sin(j.alpha)
        row_f[layout.JOINT_D] = j.d
        row_f[layout.JOINT_THETA] = j.theta


def frozen(a: np.ndarray, dtype) -> np.ndarray:
    """A read-only C-contiguous copy (or view) of `a`: compiled tables never change."""
    a = np.ascontiguousarray(a, dtype=dtype)
    a.setflags(write=False)
    return a


def shape_rows(specs: list[ShapeSpec], width: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The `CellArrays.shape_i` and `shape_f` rows of shapes (frames already global), at least
    `width` floats wide; no group sphere yet (`put_group_spheres`)."""
    shape_i = np.zeros((len(specs), layout.SHAPE_I_WIDTH), dtype=np.int64)
    width = max(
        [layout.hull_row_length(len(spec.points)) for spec in specs if spec.kind == ShapeKind.HULL],
        default=max(width, layout.ROW_LENGTH),
    )
    shape_f = np.zeros((len(specs), width))
    shape_f[:, layout.GROUP_SPHERE_RADIUS] = -1.0  # GROUP_LOCAL: no compiled group sphere
    for s, spec in enumerate(specs):
        shape_i[s, layout.SHAPE_KIND] = spec.kind
        shape_i[s, layout.SHAPE_FRAME] = spec.frame
        two_ends = spec.kind in (ShapeKind.CAPSULE, ShapeKind.CYLINDER)
        shape_i[s, layout.SHAPE_FRAME_B] = spec.frame_b if two_ends else spec.frame
        _put_shape_row(shape_f[s], spec)
    return shape_i, shape_f


# m: a compiled group sphere's radius and box's half extents are taken this much larger than
# computed, for the rounding of placing them and their shapes by different products of one frame
GROUP_SPHERE_SLACK = 1e-9


def put_group_spheres(shape_i: np.ndarray, shape_f: np.ndarray, rows: range | None = None) -> None:
    """Compile the group spheres and boxes (`layout.GROUP_LOCAL`) into `shape_f`: for each group
    whose shapes ride on one frame (a link's cover, a load, an obstacle), a sphere and a box (square
    to that frame) holding all of them in that frame, written on its first shape's row; radius -1
    (a sphere computed per state, no box) for the others (a half-space, a capsule between two
    frames).

    The sphere holds its shapes exactly: it holds a capsule's or cylinder's two end balls, a
    sphere, a box's eight corners and a hull's vertices, so (being convex) their hulls, which hold
    the shapes. Its centre is the best of the points' bounding-box middle and a Badoiu-Clarkson
    iteration towards the farthest point; its radius is then measured from that centre, so the
    sphere is sound whatever the centre. It is tighter than the per-state sphere, which holds the
    shapes' own (looser) bounding spheres. The box is the balls' bounding box in the frame. With
    `rows`, only the groups that start there."""
    groups = shape_i[:, layout.SHAPE_GROUP]
    n = len(groups)
    s = 0 if rows is None else rows.start
    stop = n if rows is None else rows.stop
    while s < stop:
        e = s + 1
        while e < n and groups[e] == s:
            e += 1
        shape_f[s, layout.GROUP_SPHERE_RADIUS] = -1.0
        frames = set(shape_i[s:e, layout.SHAPE_FRAME].tolist()) | set(shape_i[s:e, layout.SHAPE_FRAME_B].tolist())
        if len(frames) == 1:
            points, radii = _shape_points(shape_i[s:e, layout.SHAPE_KIND], shape_f[s:e])
            if points is not None:
                lo, hi = (points - radii[:, None]).min(axis=0), (points + radii[:, None]).max(axis=0)
                centre, radius = _enclosing(points, radii, 64 if e - s > 1 else 0, lo, hi)
                w = shape_f.shape[1]
                shape_f[s, w + layout.GROUP_BOX_CENTER : w + layout.GROUP_BOX_CENTER + 3] = 0.5 * (lo + hi)
                shape_f[s, w + layout.GROUP_BOX_HALF : w + layout.GROUP_BOX_HALF + 3] = 0.5 * (hi - lo) + GROUP_SPHERE_SLACK
                shape_f[s, w + layout.GROUP_SPHERE_CENTER : w + layout.GROUP_SPHERE_CENTER + 3] = centre
                shape_f[s, w + layout.GROUP_SPHERE_RADIUS] = radius + GROUP_SPHERE_SLACK
        s = e


_CORNER_SIGNS = np.array([(sx, sy, sz) for sx in (-1.0, 1.0) for sy in (-1.0, 1.0) for sz in (-1.0, 1.0)])


def _shape_points(kinds, rows) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Points and radii (m) whose balls' hull holds every shape of `rows` (local rows), or
    (None, None) with a half-space among them."""
    points, radii = [], []
    for kind, row in zip(kinds.tolist(), rows):
        if kind in (ShapeKind.CAPSULE, ShapeKind.SPHERE, ShapeKind.CYLINDER):
            points.append(np.array([row[layout.ROUND_A : layout.ROUND_A + 3], row[layout.ROUND_B : layout.ROUND_B + 3]]))
            radii.append(np.full(2, row[layout.ROUND_RADIUS]))
        elif kind == ShapeKind.BOX:
            c = row[layout.BOX_CENTER : layout.BOX_CENTER + 3]
            axes = (
                row[layout.BOX_AXIS_X : layout.BOX_AXIS_X + 9].reshape(3, 3)
                * row[layout.BOX_HALF_EXTENTS : layout.BOX_HALF_EXTENTS + 3, None]
            )
            # the corners, sx outermost: c + sx * axes[0] + sy * axes[1] + sz * axes[2], as one array
            corners = c + _CORNER_SIGNS[:, :1] * axes[0] + _CORNER_SIGNS[:, 1:2] * axes[1] + _CORNER_SIGNS[:, 2:] * axes[2]
            points.append(corners)
            radii.append(np.zeros(8))
        elif kind == ShapeKind.HULL:
            count = int(row[layout.HULL_COUNT])
            v = row[layout.HULL_VERTICES : layout.HULL_VERTICES + 3 * count].reshape(-1, 3)
            points.append(v)
            radii.append(np.zeros(count))
        else:
            return None, None
    return np.concatenate(points).astype(np.float64, copy=False), np.concatenate(radii).astype(np.float64, copy=False)


def enclosing_sphere(points: np.ndarray, radii: np.ndarray, iterations: int = 64) -> tuple[np.ndarray, float]:
    """A small sphere holding the balls (points (N, 3), radii (N,), m): (centre, radius), the
    radius max |p - c| + r measured from the centre found (so always sound). The centre starts at
    the middle of the balls' bounding box and moves `iterations` times a shrinking step towards the
    farthest ball (Badoiu-Clarkson); the best centre seen is kept (64 steps come within about
    0.5 mm of the smallest sphere on the link covers measured)."""
    lo, hi = (points - radii[:, None]).min(axis=0), (points + radii[:, None]).max(axis=0)
    return _enclosing(points, radii, iterations, lo, hi)


def _enclosing(
    points: np.ndarray, radii: np.ndarray, iterations: int, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, float]:
    """`enclosing_sphere` from the balls' bounding box lo..hi (computed by the caller)."""
    c = 0.5 * (lo + hi)
    best, best_r = c, math.inf
    for k in range(1, iterations + 2):
        to = points - c
        dist = np.sqrt((to * to).sum(axis=1))
        reach = dist + radii
        far = int(np.argmax(reach))
        if reach[far] < best_r:
            best, best_r = c, float(reach[far])
        if k > iterations or dist[far] == 0.0:
            break
        c = c + to[far] * ((1.0 + radii[far] / dist[far]) / (k + 1))  # to the farthest ball's outer point
    return best, best_r


def _put_shape_row(row: np.ndarray, spec: ShapeSpec) -> None:
    """Write `spec`'s local geometry into a shape row (`layout.py`: one layout per kind)."""
    if spec.kind in (ShapeKind.CAPSULE, ShapeKind.SPHERE, ShapeKind.CYLINDER):
        row[layout.ROUND_A : layout.ROUND_A + 3] = spec.xyz
        row[layout.ROUND_B : layout.ROUND_B + 3] = spec.xyz if spec.kind == ShapeKind.SPHERE else spec.xyz_b
        row[layout.ROUND_RADIUS] = spec.radius
    elif spec.kind == ShapeKind.HULL:
        points = np.asarray(spec.points, dtype=np.float64).reshape(-1, 3)
        if not 4 <= len(points) <= layout.HULL_MAX_VERTICES:
            raise ModelError(
                f"shape {spec.name!r}: a hull has 4..{layout.HULL_MAX_VERTICES} vertices, got {len(points)}", field="points"
            )
        centre, radius = hull_sphere(points)
        row[layout.HULL_COUNT] = len(points)
        row[layout.HULL_CENTER : layout.HULL_CENTER + 3] = centre
        row[layout.HULL_RADIUS] = radius
        row[layout.HULL_VERTICES : layout.HULL_VERTICES + 3 * len(points)] = points.ravel()
    elif spec.kind == ShapeKind.BOX:
        rot = np.asarray(spec.rotation).reshape(3, 3)
        row[layout.BOX_CENTER : layout.BOX_CENTER + 3] = spec.xyz
        row[layout.BOX_AXIS_X : layout.BOX_AXIS_X + 3] = rot[:, 0]
        row[layout.BOX_AXIS_Y : layout.BOX_AXIS_Y + 3] = rot[:, 1]
        row[layout.BOX_AXIS_Z : layout.BOX_AXIS_Z + 3] = rot[:, 2]
        row[layout.BOX_HALF_EXTENTS : layout.BOX_HALF_EXTENTS + 3] = spec.half_extents
    elif spec.kind == ShapeKind.PLANE:
        row[layout.PLANE_POINT : layout.PLANE_POINT + 3] = spec.xyz
        row[layout.PLANE_NORMAL : layout.PLANE_NORMAL + 3] = spec.normal
    else:
        raise ModelError(f"shape {spec.name!r}: no row layout for kind {spec.kind!r}", field="kind")
