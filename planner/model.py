"""Frozen robot and cell models, and their compiled flat arrays.

A `Robot` is what one manipulator *is* (DH rows, limits, link shapes); a `Cell` composes robot
instances with base poses, loads, obstacles, the working platform and the collision matrix.
`compile_cell` turns a cell into `CellArrays`, the flat tables the kernels read. Nothing here
holds per-query results: those live in a `Workspace` (see `detector.py`).

Units: metres, radians, seconds everywhere in memory (files may use degrees; `loading.py`
converts once at the door).
"""

from __future__ import annotations

import hashlib
import math
import threading
import weakref
from dataclasses import dataclass, field, replace
from enum import IntEnum, StrEnum

import numpy as np

from ._core import layout
from ._core.layout import Convention, JointType, ShapeKind
from .errors import ModelError, UnknownName


class Geometry(StrEnum):
    """Where a robot's link shapes come from (the robot file's `[robot] geometry`).

    COVERING: fitted to the collision meshes the file names (with their SHA-256), every
    point of them inside the shapes. PAPER: the capsules of the paper's model, not verified
    against the real robot (a reproduction model). UNVERIFIED: shapes written by hand or by
    a tool that made neither claim."""

    COVERING = "covering"
    PAPER = "paper"
    UNVERIFIED = "unverified"

    @property
    def label(self) -> str:
        return self.value

    def __str__(self) -> str:
        return self.value


class Role(IntEnum):
    """What a shape of a cell is, for building the collision matrix."""

    LINK = 0
    LOAD = 1
    OBSTACLE = 2
    PLATFORM = 3


IDENTITY3 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True, slots=True)
class Pose:
    """A rigid placement: translation `xyz` (m) and row-major rotation (3x3)."""

    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple[float, ...] = IDENTITY3

    def matrix(self) -> np.ndarray:
        m = np.eye(4)
        m[:3, :3] = np.asarray(self.rotation, dtype=np.float64).reshape(3, 3)
        m[:3, 3] = self.xyz
        return m


@dataclass(frozen=True, slots=True)
class Joint:
    """One joint and its limits. Angles in rad, lengths in m, limits per s, s², s³.

    DH robots: the row `a`, `alpha`, `d`, `theta`, fixed in the previous joint's frame. URDF-form
    robots: fixed in robot-local frame `parent` at `origin`, turning about (revolute) or
    sliding along (prismatic) the unit `axis` of its own frame. A mimic joint (`mimic` >= 0, the
    robot-local index of the state coordinate it follows) takes `multiplier * q + offset` and
    has no limits of its own.
    """

    name: str
    type: JointType
    a: float
    alpha: float
    d: float
    theta: float
    lower: float
    upper: float
    max_velocity: float
    max_acceleration: float
    max_jerk: float
    home: float = 0.0
    parent: int = -1  # robot-local frame the joint is fixed in; -1: the previous joint's frame (a chain)
    origin: Pose = Pose()
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    mimic: int = -1
    multiplier: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True, slots=True)
class ShapeSpec:
    """A shape fixed in one or two frames of its owner.

    capsule: axis end A = `xyz` in `frame`, end B = `xyz_b` in `frame_b`, `radius`.
    cylinder: the centres of its end caps A = `xyz` in `frame` and B = `xyz_b` in `frame_b`, `radius`.
    sphere: centre `xyz` in `frame`, `radius`.
    box: centre `xyz` and orientation `rotation` (row-major 3x3 whose columns are the box's
    x, y, z axes in the frame) in `frame`, `half_extents`.
    plane: point `xyz` and unit `normal` in `frame`; the solid lies opposite the normal.
    hull: the convex hull of `points` ((x, y, z) each) in `frame`.
    Frames are the owner's local indices (robot: 0 = base, i = after joint i, then the frames
    of its mimic joints; cell: 0 = world). A link may have several shapes: they share its
    `name` and are numbered by `part` (0, 1, ...); the link is one entry of the collision
    matrix, checked shape by shape.
    """

    name: str
    kind: ShapeKind
    frame: int = 0
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frame_b: int = 0
    xyz_b: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple[float, ...] = IDENTITY3
    radius: float = 0.0
    half_extents: tuple[float, float, float] = (0.0, 0.0, 0.0)
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    points: tuple[tuple[float, float, float], ...] = ()
    part: int = 0


@dataclass(frozen=True, slots=True)
class Cover:
    """One piece of the geometry a link shape was fitted to (a link's `covers`, docs/ROBOT_FORMAT.md):
    metadata for pictures and audits, never compiled into the kernels' tables and never read here.

    `kind` "mesh" (`mesh`: the file's path, resolved against the robot file's folder; `scale`
    per axis), "box" (`size`: full edge lengths), "cylinder" (`size`: radius, length along its
    own z) or "sphere" (`size`: radius); placed at `origin` in robot-local frame `frame` (a
    named frame's fold included). Lengths in m."""

    kind: str
    frame: int
    origin: Pose = Pose()
    mesh: str = ""
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    size: tuple[float, ...] = ()
    sha256: str = ""


@dataclass(frozen=True, slots=True)
class Robot:
    """A manipulator model as loaded from `robots/<id>.toml`.

    Local frames: 0 the base (the root), i the frame joint i drives (1..n, the state joints in
    order), then n+1.. the frames of the `mimics`. URDF-form robots also name their frames:
    `named_frames` holds every frame of the file as (name, local frame, pose in that frame):
    frames behind fixed joints are folded into the moving frame they are rigidly fixed to.
    `adjacent`: pairs of link shapes that are never checked (joined by a joint or rigidly
    fixed together); None: consecutive links of the `links` list (DH robots).
    `covers`: (link name, its `Cover`s) for the links whose file records them (metadata only).
    `geometry`: where the link shapes come from (`Geometry`): fitted to the maker's meshes
    and covering them, the paper's capsules, or stated by the file without either claim.
    """

    id: str
    name: str
    maker: str
    convention: Convention
    source: str
    joints: tuple[Joint, ...]
    links: tuple[ShapeSpec, ...]
    flange_frame: int
    flange: Pose
    flange_links: tuple[str, ...]
    allow: frozenset[frozenset[str]]
    file: str
    mimics: tuple[Joint, ...] = ()
    named_frames: tuple[tuple[str, int, Pose], ...] = ()
    adjacent: frozenset[frozenset[str]] | None = None
    covers: tuple[tuple[str, tuple[Cover, ...]], ...] = ()
    geometry: Geometry = Geometry.UNVERIFIED

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def link_names(self) -> tuple[str, ...]:
        """The links in file order, each once (a link may have several shapes)."""
        return tuple(dict.fromkeys(link.name for link in self.links))

    @property
    def n_frames(self) -> int:
        return 1 + len(self.joints) + len(self.mimics)

    def frame(self, name: str) -> tuple[int, Pose]:
        """A named frame (URDF-form robots): its local frame index and its pose in that frame."""
        for frame_name, index, pose in self.named_frames:
            if frame_name == name:
                return index, pose
        raise UnknownName(f"robot {self.id!r} has no frame {name!r}", field="frame")


@dataclass(frozen=True, slots=True)
class RobotInstance:
    """A robot placed in a cell: its instance name prefixes its shapes ("left/L3")."""

    name: str
    robot: Robot
    base: Pose


@dataclass(frozen=True, slots=True)
class Load:
    """A cuboid, sphere or cylinder carried at a robot's flange, at offset `offset` from the
    flange frame (the centre; a cylinder's axis along the offset frame's z, `length` long)."""

    name: str
    robot: str
    kind: ShapeKind
    offset: Pose
    radius: float = 0.0
    half_extents: tuple[float, float, float] = (0.0, 0.0, 0.0)
    length: float = 0.0

    def as_dict(self, angle_unit: str = "rad") -> dict:
        """The load in the cell-file/request schema (lengths m, `rpy` in `angle_unit`)."""
        from .transforms import rotation_to_rpy

        rpy = rotation_to_rpy(np.asarray(self.offset.rotation).reshape(3, 3))
        if angle_unit == "deg":
            rpy = np.degrees(rpy)
        out = {"name": self.name, "robot": self.robot, "shape": self.kind.label}
        if self.kind == ShapeKind.SPHERE:
            out["radius"] = self.radius
        elif self.kind == ShapeKind.CYLINDER:
            out["radius"] = self.radius
            out["length"] = self.length
        else:
            out["size"] = [2.0 * h for h in self.half_extents]
        out["xyz"] = list(self.offset.xyz)
        out["rpy"] = [float(v) for v in rpy]
        return out


@dataclass(frozen=True, slots=True, eq=False, weakref_slot=True)
class CellArrays:
    """The flat tables the kernels read; built once per cell by `compile_cell`.

    Columns and row layouts are named in `layout.py` (and docs/LAYOUT.md):
    joint_i (J, JOINT_I_WIDTH) int64: child frame, JointType, Convention (the row's form),
        parent frame, driving state coordinate. Rows 0..n-1: the state joints; then mimic joints.
    joint_f (J, JOINT_F_WIDTH) float64: a DH row or a URDF origin and axis, the range, the
        mimic multiplier and offset (`layout.py`).
    fixed_frames (F, 3, 4) float64: world poses of frames that never move (world, bases);
        frames driven by joints are overwritten per query.
    shape_i (S, SHAPE_I_WIDTH) int64: ShapeKind, frame of A end / centre, frame of B end.
    shape_f (S, ROW_LENGTH) float64: local geometry, one shape row each.
    pairs (P, 2) int64: shape index pairs of the collision matrix.
    reach (S, n) float64: how far any point of shape s can move per unit motion of state
        coordinate j (summed over the joints j drives, itself and its mimics, each weighted by
        |multiplier|: m/rad for revolute joints, a bound on the point's distance to the joint
        axis over every configuration; 1 for prismatic joints it rides on; 0 for joints it does
        not ride on).
        A motion along a straight joint-space segment dq moves every point of shape s by at
        most `sum_j reach[s, j] * |dq_j|`.
    pair_sweep (P, n) float64: how far the distance of pair p can change per unit motion of
        joint j, so that along a straight segment dq it changes by at most
        `sum_j pair_sweep[p, j] * |dq_j|` (see `pair_sweep_table`).
    """

    joint_i: np.ndarray
    joint_f: np.ndarray
    fixed_frames: np.ndarray
    shape_i: np.ndarray
    shape_f: np.ndarray
    pairs: np.ndarray
    reach: np.ndarray
    pair_sweep: np.ndarray

    @property
    def n_frames(self) -> int:
        return self.fixed_frames.shape[0]


@dataclass(frozen=True, slots=True)
class Cell:
    """A robot cell: robots with base poses, loads, obstacles, platform and settings.

    `margin` (m): a pair whose surface distance is below it collides. `beat` (s): the
    working-beat interval at which trajectories are checked.
    """

    id: str
    name: str
    description: str
    file: str
    margin: float
    beat: float
    robots: tuple[RobotInstance, ...]
    loads: tuple[Load, ...]
    obstacles: tuple[ShapeSpec, ...]
    platform: ShapeSpec | None
    platform_ignore: frozenset[str]
    allow: frozenset[frozenset[str]]
    check: frozenset[frozenset[str]]
    poses: tuple[tuple[str, tuple[float, ...]], ...] = ()
    shape_names: tuple[str, ...] = ()
    shape_kinds: tuple[ShapeKind, ...] = ()
    shape_roles: tuple[Role, ...] = ()
    pair_names: tuple[tuple[str, str], ...] = ()  # the collision matrix, by shape name
    shape_parts: tuple[int, ...] = ()  # each shape's index among its link's shapes (-1: its link's only shape)
    pair_parts: tuple[tuple[int, int], ...] = ()  # the shape indices of each pair (as shape_parts)
    static_pairs: tuple[tuple[str, str, float], ...] = ()  # pairs no coordinate moves: names, distance (m)
    arrays: CellArrays | None = field(default=None, repr=False, compare=False)
    frame_offsets: tuple[int, ...] = ()
    dof: int = 0  # the state-vector length, set when compiled

    @property
    def joints(self) -> tuple[Joint, ...]:
        return tuple(j for r in self.robots for j in r.robot.joints)

    @property
    def n_joints(self) -> int:
        if self.dof:
            return self.dof  # compiled: the hot paths ask for it on every check
        return sum(r.robot.n_joints for r in self.robots)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(f"{r.name}/{j.name}" for r in self.robots for j in r.robot.joints)

    @property
    def home(self) -> np.ndarray:
        return np.array([j.home for j in self.joints], dtype=np.float64)

    def pose(self, name: str) -> np.ndarray:
        """A named state of the cell file (rad / m); `home` is always defined."""
        if name == "home":
            return self.home
        for pose_name, values in self.poses:
            if pose_name == name:
                return np.array(values, dtype=np.float64)
        known = ", ".join(["home"] + [n for n, _ in self.poses])
        raise UnknownName(f"cell {self.id!r} has no pose {name!r}; poses: {known}", field="pose")

    @property
    def lower(self) -> np.ndarray:
        return self.arrays.joint_f[: self.n_joints, layout.JOINT_LOWER].copy()

    @property
    def upper(self) -> np.ndarray:
        return self.arrays.joint_f[: self.n_joints, layout.JOINT_UPPER].copy()

    @property
    def revolute_mask(self) -> np.ndarray:
        return self.arrays.joint_i[: self.n_joints, layout.JOINT_TYPE] == JointType.REVOLUTE

    def frame_index(self, robot: str, frame: int) -> int:
        """Global frame index of `robot`'s local frame (0 = base, i = after joint i, then mimic frames)."""
        for r, offset in zip(self.robots, self.frame_offsets):
            if r.name == robot:
                if not 0 <= frame < r.robot.n_frames:
                    raise ModelError(f"robot {robot!r} has frames 0..{r.robot.n_frames - 1}", field="frame")
                return offset + frame
        raise ModelError(f"no robot instance {robot!r} in cell {self.id!r}", field="robot")

    def shape_index(self, name: str) -> int:
        try:
            return self.shape_names.index(name)
        except ValueError:
            raise ModelError(f"no shape {name!r} in cell {self.id!r}", field="shape") from None

    def with_loads(self, loads: tuple[Load, ...]) -> Cell:
        """A copy of this cell carrying `loads` instead of its own (the collision matrix is rebuilt).

        Only the loads' rows are compiled: the rest of the tables is shared (see `attach_loads`)."""
        return attach_loads(self, tuple(loads))


def _robot_shape_specs(cell: Cell) -> tuple[list[tuple[str, ShapeSpec, Role, str | None, int]], list[int]]:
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


def load_spec(cell: Cell, by_name: dict, load: Load, flange: np.ndarray | None = None) -> tuple[str, ShapeSpec, Role, str, int]:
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


def _default_pair(cell: Cell, a: tuple, b: tuple) -> bool:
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


def compile_cell(cell: Cell) -> Cell:
    """Build the flat tables and the collision matrix of `cell`; returns the compiled copy."""
    specs, offsets = _robot_shape_specs(cell)
    names = [s[0] for s in specs]
    keys = [(s[0], s[1].part) for s in specs]
    if len(set(keys)) != len(keys):
        dup = sorted({n for n, k in zip(names, keys) if keys.count(k) > 1})
        raise ModelError(f"duplicate shape names {dup}", file=cell.file, field="loads.name")
    index = {n: i for i, n in enumerate(names)}
    for field_name, overrides in (("collision.allow", cell.allow), ("collision.check", cell.check)):
        for pair in overrides:
            for n in pair:
                if n not in index:
                    raise ModelError(f"unknown shape {n!r} (shapes: {', '.join(names)})", file=cell.file, field=field_name)
    for n in cell.platform_ignore:
        if n not in index:
            raise ModelError(f"unknown shape {n!r}", file=cell.file, field="platform.ignore")

    pairs = []
    for i in range(len(specs)):
        for j in range(i + 1, len(specs)):
            key = frozenset((names[i], names[j]))
            if specs[i][2] == Role.PLATFORM and specs[j][2] == Role.PLATFORM:
                continue
            wanted = _default_pair(cell, specs[i], specs[j])
            if key in cell.allow:
                wanted = False
            if key in cell.check:
                wanted = True
            if wanted:
                pairs.append((i, j))

    n_frames = 1 + sum(r.robot.n_frames for r in cell.robots)
    fixed = np.zeros((n_frames, 3, 4))
    fixed[:, :3, :3] = np.eye(3)
    n_state = sum(r.robot.n_joints for r in cell.robots)
    rows = []  # (joint, convention, child, parent, source): state rows of every robot, then mimic rows
    mimic_rows = []
    k = 0
    for inst, off in zip(cell.robots, offsets):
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
    reach = _reach_table(cell, specs, offsets)
    pair_array = np.array(pairs, dtype=np.int64).reshape(-1, 2)
    sweep = pair_sweep_table(cell, offsets, shape_i, pair_array, reach)
    # Static pairs: no coordinate changes their distance (a zero sweep bound is exact: the
    # shapes ride on no joint that moves one relative to the other), so they are left out
    # of the matrix; their distance is a fact of the model, computed once here.
    moving = np.any(sweep > 0.0, axis=1) if len(pair_array) else np.zeros(0, dtype=bool)
    static = pair_array[~moving]
    groups = group_firsts(names)
    shape_i[:, layout.SHAPE_GROUP] = groups
    put_group_spheres(shape_i, shape_f)
    pair_array = matrix_order(pair_array[moving], groups)
    sweep = pair_sweep_table(cell, offsets, shape_i, pair_array, reach)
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
    static_d = _static_distances(arrays, static, cell.home)
    return replace(
        cell,
        shape_names=tuple(names),
        shape_kinds=tuple(s[1].kind for s in specs),
        shape_roles=tuple(s[2] for s in specs),
        pair_names=tuple((names[i], names[j]) for i, j, *_ in pair_array.tolist()),
        shape_parts=parts,
        pair_parts=tuple((parts[i], parts[j]) for i, j, *_ in pair_array.tolist()),
        static_pairs=_by_name(names, static, static_d),
        arrays=arrays,
        frame_offsets=tuple(offsets),
        dof=n_state,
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


def _put_joint_row(row_i: np.ndarray, row_f: np.ndarray, j: Joint, convention: Convention, child: int, parent: int,
                   source: int) -> None:  # fmt: skip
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
    width = max([layout.hull_row_length(len(spec.points)) for spec in specs if spec.kind == ShapeKind.HULL],
                default=max(width, layout.ROW_LENGTH))  # fmt: skip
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
                centre, radius = enclosing_sphere(points, radii, 64 if e - s > 1 else 0)
                lo, hi = (points - radii[:, None]).min(axis=0), (points + radii[:, None]).max(axis=0)
                w = shape_f.shape[1]
                shape_f[s, w + layout.GROUP_BOX_CENTER : w + layout.GROUP_BOX_CENTER + 3] = 0.5 * (lo + hi)
                shape_f[s, w + layout.GROUP_BOX_HALF : w + layout.GROUP_BOX_HALF + 3] = 0.5 * (hi - lo) + GROUP_SPHERE_SLACK
                shape_f[s, w + layout.GROUP_SPHERE_CENTER : w + layout.GROUP_SPHERE_CENTER + 3] = centre
                shape_f[s, w + layout.GROUP_SPHERE_RADIUS] = radius + GROUP_SPHERE_SLACK
        s = e


def _shape_points(kinds, rows) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Points and radii (m) whose balls' hull holds every shape of `rows` (local rows), or
    (None, None) with a half-space among them."""
    points, radii = [], []
    for kind, row in zip(kinds.tolist(), rows):
        if kind in (ShapeKind.CAPSULE, ShapeKind.SPHERE, ShapeKind.CYLINDER):
            points += [row[layout.ROUND_A : layout.ROUND_A + 3], row[layout.ROUND_B : layout.ROUND_B + 3]]
            radii += [row[layout.ROUND_RADIUS]] * 2
        elif kind == ShapeKind.BOX:
            c = row[layout.BOX_CENTER : layout.BOX_CENTER + 3]
            axes = (
                row[layout.BOX_AXIS_X : layout.BOX_AXIS_X + 9].reshape(3, 3)
                * row[layout.BOX_HALF_EXTENTS : layout.BOX_HALF_EXTENTS + 3, None]
            )
            for sx in (-1.0, 1.0):
                for sy in (-1.0, 1.0):
                    for sz in (-1.0, 1.0):
                        points.append(c + sx * axes[0] + sy * axes[1] + sz * axes[2])
                        radii.append(0.0)
        elif kind == ShapeKind.HULL:
            count = int(row[layout.HULL_COUNT])
            v = row[layout.HULL_VERTICES : layout.HULL_VERTICES + 3 * count].reshape(-1, 3)
            points += list(v)
            radii += [0.0] * count
        else:
            return None, None
    return np.array(points, dtype=np.float64), np.array(radii, dtype=np.float64)


def enclosing_sphere(points: np.ndarray, radii: np.ndarray, iterations: int = 64) -> tuple[np.ndarray, float]:
    """A small sphere holding the balls (points (N, 3), radii (N,), m): (centre, radius), the
    radius max |p - c| + r measured from the centre found (so always sound). The centre starts at
    the middle of the balls' bounding box and moves `iterations` times a shrinking step towards the
    farthest ball (Badoiu-Clarkson); the best centre seen is kept (64 steps come within about
    0.5 mm of the smallest sphere on the link covers measured)."""
    lo, hi = (points - radii[:, None]).min(axis=0), (points + radii[:, None]).max(axis=0)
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


def hull_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """A sphere holding every point of `points` (V, 3): centre the middle of their bounding
    box, radius the largest distance from it (m)."""
    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    return centre, float(np.sqrt(((points - centre) ** 2).sum(axis=1)).max())


def _put_shape_row(row: np.ndarray, spec: ShapeSpec) -> None:
    """Write `spec`'s local geometry into a shape row (`layout.py`: one layout per kind)."""
    if spec.kind in (ShapeKind.CAPSULE, ShapeKind.SPHERE, ShapeKind.CYLINDER):
        row[layout.ROUND_A : layout.ROUND_A + 3] = spec.xyz
        row[layout.ROUND_B : layout.ROUND_B + 3] = spec.xyz if spec.kind == ShapeKind.SPHERE else spec.xyz_b
        row[layout.ROUND_RADIUS] = spec.radius
    elif spec.kind == ShapeKind.HULL:
        points = np.asarray(spec.points, dtype=np.float64).reshape(-1, 3)
        if not 4 <= len(points) <= layout.HULL_MAX_VERTICES:
            raise ModelError(f"shape {spec.name!r}: a hull has 4..{layout.HULL_MAX_VERTICES} vertices, got {len(points)}",
                             field="points")  # fmt: skip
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


def pair_sweep_table(cell: Cell, offsets, shape_i: np.ndarray, pairs: np.ndarray, reach: np.ndarray) -> np.ndarray:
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


def sweep_mask(cell: Cell, offsets, shape_i: np.ndarray, pairs: np.ndarray) -> np.ndarray:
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
            tree = _tree(inst.robot)
            cols = [shape_i[a[same], layout.SHAPE_FRAME], shape_i[a[same], layout.SHAPE_FRAME_B],
                    shape_i[b[same], layout.SHAPE_FRAME], shape_i[b[same], layout.SHAPE_FRAME_B]]  # fmt: skip
            moved = [tree.moves[:, c - off] for c in cols]  # (rows, pairs) each
            common = moved[0] & moved[1] & moved[2] & moved[3]
            rigid = ~(moved[0] | moved[1] | moved[2] | moved[3]) | common  # the row changes nothing
            keep = np.zeros((n, len(same)), dtype=bool)
            np.logical_or.at(keep, tree.source, ~rigid)
            mask[same[:, None], first + np.arange(n)[None, :]] = keep.T.astype(np.float64)
        first += n
    return mask


def _norm3(v) -> float:
    """Euclidean norm of a 3-vector, the one way every reach bound computes it."""
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


@dataclass(frozen=True, slots=True, eq=False)
class _Tree:
    """A robot's kinematic tree for the motion bounds, robot-local (R joint rows: the state
    joints, then the mimics; F = n_frames frames, row r drives frame r + 1)."""

    source: np.ndarray  # (R,) the state coordinate driving row r
    weight: np.ndarray  # (R,) |multiplier|: the row moves by weight per unit of its coordinate
    prismatic: np.ndarray  # (R,) bool
    moves: np.ndarray  # (R, F) bool: row r moves frame f (its child is f or an ancestor of f)
    length: np.ndarray  # (R, F) for revolute rows: a bound on the distance of frame f's origin
    #                     from the row's axis, over every configuration (where moves)


def _tree(robot: Robot) -> _Tree:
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
                step[r + 1] = max(_norm3(xyz + ends[0] * axis), _norm3(xyz + ends[1] * axis))
            else:
                step[r + 1] = _norm3(xyz)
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
    return _Tree(source=source, weight=weight, prismatic=prismatic, moves=moves, length=length)


def _reach_table(cell: Cell, specs: list, offsets: list[int]) -> np.ndarray:
    """`CellArrays.reach`: configuration-independent motion bounds (see there).

    A point p fixed in frame f is at most `_Tree.length` + |p| from the axis of a revolute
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
        starts[inst.name] = (k, off, inst.robot, _tree(inst.robot))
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
            extent = _norm3(spec.half_extents)
            points = [(spec.frame - off, spec.xyz)]
        for r in range(len(tree.source)):
            bound = 0.0
            for frame, xyz in points:
                if not tree.moves[r, frame]:
                    continue
                if tree.prismatic[r]:
                    bound = 1.0
                else:
                    bound = max(bound, tree.length[r, frame] + _norm3(xyz) + extent)
            if bound > 0.0:
                reach[s, first + tree.source[r]] += tree.weight[r] * bound
    return reach


def cell_notices(cell: Cell) -> tuple[str, ...]:
    """What a user of `cell` should be told once, on loading it: robots whose geometry is the
    paper's (not verified against the real robot), and static pairs that overlap or lie
    closer than the margin (a modelling fact no motion changes: they are not checked)."""
    out = []
    for model in dict.fromkeys(r.robot for r in cell.robots if r.robot.geometry == Geometry.PAPER):
        users = ", ".join(r.name for r in cell.robots if r.robot is model)
        out.append(f"{users} ({model.id}): paper geometry, the paper's capsules, not verified against the real "
                   "robot's meshes (docs/ROBOTS.md)")  # fmt: skip
    for a, b, d in cell.static_pairs:
        if not d >= cell.margin:
            depth = f"overlap {-d * 1000:.1f} mm" if d < 0 else f"{d * 1000:.1f} mm apart, below the margin"
            out.append(f"static pair {a} - {b}: {depth}; nothing moves them relative to each other, so the pair "
                       "is not checked (a modelling fact, not a motion hazard)")  # fmt: skip
    return tuple(out)


def cell_digest(cell: Cell) -> str:
    """SHA-256 (hex) of the cell's compiled definition: kinematics, shapes (loads included),
    collision matrix and margin, and what timing and approval read besides (each joint's
    velocity, acceleration and jerk limits and home, the beat) and the named poses. Equal
    digests check, plan and approve alike."""
    h = hashlib.sha256()
    a = cell.arrays
    for array in (a.joint_i, a.joint_f, a.fixed_frames, a.shape_i, a.shape_f, a.pairs):
        h.update(np.ascontiguousarray(array).astype(array.dtype.newbyteorder("<")).tobytes())
    h.update(np.float64(cell.margin).astype("<f8").tobytes())
    h.update("\n".join(cell.shape_names).encode())
    limits = [(j.max_velocity, j.max_acceleration, j.max_jerk, j.home) for j in cell.joints]
    h.update(np.array(limits + [(cell.beat, 0.0, 0.0, 0.0)], dtype="<f8").tobytes())
    for name, q in cell.poses:
        h.update(b"\npose " + name.encode() + b" " + np.array(q, dtype="<f8").tobytes())
    return h.hexdigest()


# -------------------------------------------------------------------------------------------
# Loads that change per request (the paper's motivating case: a line controller sends the
# load it is carrying with every call). Compiling the whole cell costs ~0.6 ms; attaching the
# loads to a compiled copy of the cell without loads costs a few tens of microseconds and
# gives exactly the tables `compile_cell` would (tests compare them).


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
        bare = compile_cell(replace(cell, loads=()))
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
            },  # fmt: skip
            obstacles=np.array([s for s, role in enumerate(roles) if role == Role.OBSTACLE], dtype=np.int64),
            platform=roles.index(Role.PLATFORM) if Role.PLATFORM in roles else -1,
        )
    with _skeleton_lock:
        _skeletons[cell.arrays] = skeleton
    return skeleton


def _flange_reach(cell: Cell, robot: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """For a shape fixed in `robot`'s flange frame, `_reach_table`'s row is the sum, over the
    joint rows moving the flange, of `weight * 1` (prismatic) or `weight * (length + |p| +
    extent)` (revolute) into column `cols`: the arrays (cols, weight, length, prismatic) of
    those rows, and whether no two of them share a column."""
    first = 0
    for inst in cell.robots:
        if inst.name == robot:
            tree = _tree(inst.robot)
            rows = np.flatnonzero(tree.moves[:, inst.robot.flange_frame])
            cols = first + tree.source[rows]
            length = tree.length[rows, inst.robot.flange_frame]
            return cols, tree.weight[rows], length, tree.prismatic[rows], len(set(cols.tolist())) == len(cols)
        first += inst.robot.n_joints
    raise ModelError(f"no robot instance {robot!r} in cell {cell.id!r}", field="robot")


def attach_loads(cell: Cell, loads: tuple[Load, ...]) -> Cell:
    """`cell` carrying `loads` instead of its own: equal to `compile_cell(replace(cell,
    loads=loads))`, computed from the cell's skeleton by compiling only the load rows."""
    skeleton = _skeleton(cell)
    if skeleton is None:
        return compile_cell(replace(cell, loads=loads))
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
        extent = spec.radius if spec.kind in (ShapeKind.SPHERE, ShapeKind.CYLINDER) else _norm3(spec.half_extents)
        far = max(_norm3(spec.xyz), _norm3(spec.xyz_b)) if spec.kind == ShapeKind.CYLINDER else _norm3(spec.xyz)
        values = weight * np.where(prismatic, 1.0, length + far + extent)  # as `_reach_table` (its larger end)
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
    return replace(bare, loads=loads, shape_names=matrix.shape_names, shape_kinds=matrix.shape_kinds,
                   shape_roles=matrix.shape_roles, pair_names=matrix.pair_names, shape_parts=matrix.shape_parts,
                   pair_parts=matrix.pair_parts, arrays=arrays)  # fmt: skip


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
