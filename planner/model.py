"""Frozen robot and cell models: what the files say (`CellSpec`) and the compiled cell (`Cell`).

A `Robot` is what one manipulator *is* (DH rows, limits, link shapes); a `CellSpec` composes
robot instances with base poses, loads, obstacles, the working platform and the collision
overrides, as the cell file states them. `compile_cell(spec)` (`compilation.py`; also
`spec.compile()`) gives the `Cell`: the spec (`cell.spec`) with the collision matrix and
`CellArrays`, the flat tables the kernels read, always complete. Nothing here holds per-query
results: those live in a `Workspace` made from the cell (`cell.workspace()`, see
`detector.py`), and query options (a padded margin, the check mode) in `QueryOptions`
(`options.py`), never in a copy of the cell.

Units: metres, radians, seconds everywhere in memory (files may use degrees; `loading.py`
converts once at the door).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from enum import IntEnum, StrEnum
from operator import attrgetter
from typing import TYPE_CHECKING

import numpy as np

from ._core import layout
from ._core.layout import Convention, JointType, ShapeKind
from .errors import ModelError, UnknownName

if TYPE_CHECKING:
    from beatguard.detector import Workspace

# _KERNEL_KEY: this module is a kernel source (the kernels' modules import it, for type hints),
# and `kernel_cache.kernel_sources` follows its relative imports. The modules it calls at run
# time (compilation, load attachment, the detector's workspace) change no compiled code, so they
# are imported absolutely, and a change to them does not recompile the kernels.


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
    """The flat tables the kernels read, frozen; built once per cell by `compile_cell`:
    `joint_i`, `joint_f` (the joint rows), `fixed_frames`, `shape_i`, `shape_f` (the shape
    rows), `pairs` (the collision matrix), `reach` and `pair_sweep` (the motion bounds).
    Their columns are named in `beatguard._core.layout` and specified in docs/LAYOUT.md."""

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


def _state_joints(robots: tuple[RobotInstance, ...]) -> tuple[Joint, ...]:
    return tuple(j for r in robots for j in r.robot.joints)


@dataclass(frozen=True, slots=True)
class MarginRule:
    """A margin of its own for the pairs of `a` and `b` (`[[collision.margin]]`, docs/ROBOT_FORMAT.md).

    `a`, `b`: shape names (`"right/finger_left"`, `"obstacle/target"`, `"platform"`) or
    patterns over them (`fnmatch`: `*`, `?`, `[...]`); `margin` (m, >= 0) replaces the cell's
    margin for every collision-matrix pair of a shape matching `a` with one matching `b`;
    `lowest` (m, 0 <= lowest <= margin): what a query may lower it to (`QueryOptions.margins`;
    the margin itself: not lowered). A later rule wins over an earlier one on a pair both name."""

    a: str
    b: str
    margin: float
    lowest: float


@dataclass(frozen=True, slots=True)
class Padding:
    """Padding (m, >= 0) of the shapes named by `link` (a shape name or a pattern, as
    `MarginRule`): every pair of such a shape needs `padding` more clearance, as if the shape
    grew by it (MoveIt's link padding). Two padded shapes add up; a later entry wins."""

    link: str
    padding: float


@dataclass(frozen=True, slots=True)
class CellSpec:
    """A robot cell as its file states it: robots with base poses, loads, obstacles, platform,
    collision overrides and settings. Frozen; `compile()` gives the `Cell`.

    `margin` (m): a pair whose surface distance is below it collides, unless `margins` gives
    the pair one of its own; `padding` adds to a padded shape's pairs (`beatguard.margins`).
    `beat` (s): the working-beat interval at which trajectories are checked.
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
    margins: tuple[MarginRule, ...] = ()  # pairs with a margin of their own
    padding: tuple[Padding, ...] = ()  # shapes padded

    @property
    def joints(self) -> tuple[Joint, ...]:
        return _state_joints(self.robots)

    @property
    def n_joints(self) -> int:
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

    def compile(self) -> Cell:
        """The compiled cell (`compilation.compile_cell`)."""
        from beatguard.compilation import compile_cell  # absolute: see `_KERNEL_KEY`

        return compile_cell(self)


@dataclass(frozen=True, slots=True)
class Cell:
    """A compiled robot cell: its `spec` (what the file says), the collision matrix by name and
    the flat tables the kernels read (`arrays`). Always complete: made by `compile_cell` (or
    `attach_loads`, `attach_obstacles`), never by hand.

    The spec's fields read through (`cell.robots`, `cell.loads`, ...); `margin` and `beat` are
    kept here as well, read on every check. Shape and pair tuples follow `arrays`' rows.
    """

    spec: CellSpec
    margin: float  # m: the spec's margin
    beat: float  # s: the spec's beat
    n_joints: int  # the state-vector length
    shape_names: tuple[str, ...]
    shape_kinds: tuple[ShapeKind, ...]
    shape_roles: tuple[Role, ...]
    pair_names: tuple[tuple[str, str], ...]  # the collision matrix, by shape name
    shape_parts: tuple[int, ...]  # each shape's index among its link's shapes (-1: its link's only shape)
    pair_parts: tuple[tuple[int, int], ...]  # the shape indices of each pair (as shape_parts)
    static_pairs: tuple[tuple[str, str, float], ...]  # pairs no coordinate moves: names, distance (m)
    frame_offsets: tuple[int, ...]  # each robot instance's first global frame index
    arrays: CellArrays = field(repr=False, compare=False)

    @property
    def joints(self) -> tuple[Joint, ...]:
        return _state_joints(self.spec.robots)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.spec.joint_names

    @property
    def home(self) -> np.ndarray:
        return self.spec.home

    def pose(self, name: str) -> np.ndarray:
        """A named state of the cell file (rad / m); `home` is always defined."""
        return self.spec.pose(name)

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
        from beatguard.attachment import attach_loads  # absolute: see `_KERNEL_KEY`

        return attach_loads(self, tuple(loads))

    def with_obstacles(self, obstacles, *, angle_unit: str = "deg") -> Cell:
        """A copy of this cell with `obstacles` instead of its own (the collision matrix is rebuilt):
        each an obstacle of a cell (`cell.obstacles`' items, `ShapeSpec`s in the world frame) or a
        dict of one `[[obstacles]]` entry of a cell file, validated as the file loader validates it
        (`rpy` in `angle_unit`; BadInput naming the field, e.g. `obstacles[0].radius`). The same
        cell as `compile_cell(replace(cell.spec, obstacles=...))`, digest included.

        Only the obstacles' rows are compiled: the rest of the tables is shared (see `attach_obstacles`)."""
        from beatguard.attachment import attach_obstacles  # absolute: see `_KERNEL_KEY`
        from beatguard.loading import parse_obstacles

        return attach_obstacles(self, parse_obstacles(obstacles, angle_unit=angle_unit))

    def workspace(self) -> Workspace:
        """A new workspace for checking states of this cell (pinocchio's `createData`): the
        scratch of every query, made once per worker and passed to each call."""
        from beatguard.detector import Workspace  # absolute: see `_KERNEL_KEY`

        return Workspace(self)


# What the file says reads through from the spec: `cell.robots` is `cell.spec.robots`.
SPEC_FIELDS = (
    "id",
    "name",
    "description",
    "file",
    "robots",
    "loads",
    "obstacles",
    "platform",
    "platform_ignore",
    "allow",
    "check",
    "poses",
)
for _name in SPEC_FIELDS:
    setattr(Cell, _name, property(attrgetter("spec." + _name), doc=f"The spec's `{_name}`."))
del _name


def cell_notices(cell: Cell) -> tuple[str, ...]:
    """What a user of `cell` should be told once, on loading it: robots whose geometry is the
    paper's (not verified against the real robot), and static pairs that overlap or lie
    closer than the margin (a modelling fact no motion changes: they are not checked)."""
    out = []
    for model in dict.fromkeys(r.robot for r in cell.robots if r.robot.geometry == Geometry.PAPER):
        users = ", ".join(r.name for r in cell.robots if r.robot is model)
        out.append(
            f"{users} ({model.id}): paper geometry, the paper's capsules, not verified against the real "
            "robot's meshes (docs/ROBOTS.md)"
        )
    for a, b, d in cell.static_pairs:
        if not d >= cell.margin:
            depth = f"overlap {-d * 1000:.1f} mm" if d < 0 else f"{d * 1000:.1f} mm apart, below the margin"
            out.append(
                f"static pair {a} - {b}: {depth}; nothing moves them relative to each other, so the pair "
                "is not checked (a modelling fact, not a motion hazard)"
            )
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
    if cell.spec.margins or cell.spec.padding:  # (a cell without either keeps its digest)
        from beatguard.margins import pair_margins  # absolute: see `_KERNEL_KEY`

        h.update(b"\nmargins " + pair_margins(cell).table.astype("<f8").tobytes())
    return h.hexdigest()
