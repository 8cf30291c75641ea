"""Reading robot and cell files (TOML, docs/ROBOT_FORMAT.md) into frozen models.

Every value is checked here, once, with errors naming the file and the field
(`robots/ur5.toml: joints[2].range: ...`); the kernels trust what comes out.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from dataclasses import replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from beatguard import robots as robot_files

from ._core.layout import HULL_MAX_VERTICES
from .compilation import compile_cell
from .errors import BadInput, ModelError, UnknownName
from .margins import check_rule_names
from .model import (
    IDENTITY3,
    Cell,
    CellSpec,
    Convention,
    Cover,
    Geometry,
    Joint,
    JointType,
    Load,
    MarginRule,
    Padding,
    Pose,
    Robot,
    RobotInstance,
    ShapeKind,
    ShapeSpec,
)
from .transforms import quaternion_to_rotation, rpy_to_rotation

_MISSING = object()

# One rule for every name (docs/ROBOT_FORMAT.md, "Names"): cell ids, robot instances, joints,
# links, loads, obstacles and poses. A name is part of longer names ("left/L3", "obstacle/post")
# and of zenoh keys (`beatguard/<cell>/<op>`), so it is one key chunk of plain ASCII: nothing
# empty, no '/', no space, no look-alike letter from another script.
NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}")
NAME_RULE = "1 to 64 ASCII letters, digits, '_', '-' and '.', not starting with '-' or '.'"
CELL_ID = NAME  # a cell id is a name; `instance` is taken by the per-instance keys `beatguard/instance/<id>/...`
RESERVED_CELL_IDS = ("instance",)
RESERVED_ROBOT_NAMES = ("obstacle", "platform")  # the prefixes of obstacles' shape names, and the platform's


def name_problem(name: Any) -> str | None:
    """Why `name` is not a valid name (`NAME`), or None when it is."""
    if not isinstance(name, str):
        return f"expected a name, got {name!r}"
    if not name:
        return f"a name may not be empty ({NAME_RULE})"
    if not NAME.fullmatch(name):
        return f"{name!r} is not a valid name ({NAME_RULE})"
    return None


class _Table:
    """A TOML table with a path for error messages; rejects unknown keys."""

    def __init__(self, data: Any, path: str, file: str, allowed: tuple[str, ...]) -> None:
        if not isinstance(data, dict):
            raise ModelError(f"expected a table, got {type(data).__name__}", file=file, field=path or None)
        unknown = sorted(set(data) - set(allowed))
        if unknown:
            raise ModelError(
                f"unknown field(s) {', '.join(unknown)}; allowed: {', '.join(allowed)}", file=file, field=path or None
            )
        self.data, self.path, self.file = data, path, file

    def where(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str, message: str) -> ModelError:
        return ModelError(message, file=self.file, field=self.where(key))

    def get(self, key: str, default: Any = _MISSING) -> Any:
        if key not in self.data:
            if default is _MISSING:
                raise self.error(key, "required field is missing")
            return default
        return self.data[key]

    def number(self, key: str, default: Any = _MISSING, *, positive: bool = False, nonnegative: bool = False) -> float:
        value = self.get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, f"expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(key, f"expected a finite number, got {value!r}")
        if positive and value <= 0:
            raise self.error(key, f"must be > 0, got {value!r}")
        if nonnegative and value < 0:
            raise self.error(key, f"must be >= 0, got {value!r}")
        return value

    def integer(self, key: str, default: Any = _MISSING) -> int:
        value = self.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"expected an integer, got {value!r}")
        return value

    def string(self, key: str, default: Any = _MISSING, choices: tuple[str, ...] | None = None) -> str:
        value = self.get(key, default)
        if not isinstance(value, str):
            raise self.error(key, f"expected a string, got {value!r}")
        if choices is not None and value not in choices:
            raise self.error(key, f"expected one of {', '.join(choices)}, got {value!r}")
        return value

    def name(self, key: str, default: Any = _MISSING) -> str:
        """A name (`NAME`: the one rule of every name)."""
        value = self.get(key, default)
        problem = name_problem(value)
        if problem:
            raise self.error(key, problem)
        return value

    def boolean(self, key: str, default: Any = _MISSING) -> bool:
        value = self.get(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"expected true or false, got {value!r}")
        return value

    def vector(self, key: str, n: int, default: Any = _MISSING, *, positive: bool = False) -> tuple[float, ...]:
        value = self.get(key, default)
        ok = isinstance(value, (list, tuple)) and len(value) == n
        for v in value if ok else ():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                ok = False
                break
        if not ok:
            raise self.error(key, f"expected {n} finite numbers, got {value!r}")
        if positive and min(value) <= 0:
            raise self.error(key, f"every entry must be > 0, got {value!r}")
        return tuple(map(float, value))

    def strings(self, key: str, default: Any = _MISSING) -> tuple[str, ...]:
        value = self.get(key, default)
        if not isinstance(value, (list, tuple)) or any(not isinstance(v, str) for v in value):
            raise self.error(key, f"expected a list of strings, got {value!r}")
        return tuple(value)

    def name_pairs(self, key: str) -> frozenset[frozenset[str]]:
        value = self.get(key, [])
        if not isinstance(value, list) or any(
            not isinstance(p, list) or len(p) != 2 or not all(isinstance(n, str) for n in p) or p[0] == p[1] for p in value
        ):
            raise self.error(key, f"expected a list of [name, name] pairs of two different names, got {value!r}")
        return frozenset(frozenset(p) for p in value)

    def tables(self, key: str, allowed: tuple[str, ...], default: Any = _MISSING) -> list[_Table]:
        value = self.get(key, default)
        if not isinstance(value, list):
            raise self.error(key, f"expected a list of tables, got {value!r}")
        return [_Table(item, f"{self.where(key)}[{i}]", self.file, allowed) for i, item in enumerate(value)]

    def table(self, key: str, allowed: tuple[str, ...], default: Any = _MISSING) -> _Table:
        return _Table(self.get(key, default), self.where(key), self.file, allowed)


def _read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.loads(fh.read().decode("utf-8").removeprefix("\ufeff"))  # a byte-order mark is skipped
    except FileNotFoundError:
        raise ModelError("file not found", file=str(path)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"not valid TOML: {exc}", file=str(path)) from None
    except UnicodeDecodeError as exc:
        line = exc.object[: exc.start].count(b"\n") + 1
        raise ModelError(
            f"not UTF-8 text (byte 0x{exc.object[exc.start]:02x} on line {line}); save the file as UTF-8", file=str(path)
        ) from None
    except OSError as exc:
        raise ModelError(f"cannot read: {exc.strerror}", file=str(path)) from None


def _angle_scale(top: _Table) -> float:
    unit = top.string("angle_unit", "deg", choices=("deg", "rad"))
    return math.pi / 180.0 if unit == "deg" else 1.0


def _pose(table: _Table, scale: float) -> Pose:
    """`xyz` (m) with either `rpy` (fixed-axis roll, pitch, yaw in the angle unit: `scale` to
    rad) or `quat` ([x, y, z, w], normalised; a zero or non-finite quaternion refused)."""
    xyz = table.vector("xyz", 3, (0.0, 0.0, 0.0))
    if "quat" in table.data:
        if "rpy" in table.data:
            raise table.error("quat", "give the rotation as `rpy` or as `quat`, not both")
        quat = table.vector("quat", 4)
        try:
            rotation = quaternion_to_rotation(quat)
        except ValueError:
            raise table.error(
                "quat", f"a zero quaternion is no rotation: expected [x, y, z, w] of length > 0, got {table.get('quat')!r}"
            ) from None
        return Pose(xyz=xyz, rotation=tuple(rotation.ravel()))
    rpy = [v * scale for v in table.vector("rpy", 3, (0.0, 0.0, 0.0))]
    return Pose(xyz=xyz, rotation=tuple(rpy_to_rotation(rpy).ravel()))


_JOINT_KEYS = ("name", "type", "a", "alpha", "d", "theta", "range", "max_velocity", "max_acceleration", "max_jerk", "home")
_SHAPE_KEYS = ("shape", "radius", "from", "to", "frame", "xyz", "rpy", "quat", "size", "points")
_LINK_KEYS = ("name", *_SHAPE_KEYS, "shapes", "covers")
_LINK_SHAPE_KEYS = {
    "capsule": ("radius", "from", "to"),
    "cylinder": ("radius", "from", "to"),
    "sphere": ("frame", "xyz", "radius"),
    "box": ("frame", "xyz", "rpy", "quat", "size"),
    "hull": ("frame", "xyz", "rpy", "quat", "points"),
}
_COVER_KEYS = ("mesh", "scale", "box", "cylinder", "sphere", "frame", "xyz", "rpy", "quat", "sha256")
_COVER_KINDS = ("mesh", "box", "cylinder", "sphere")


def _limits(t: _Table, unit: float, span: tuple[float, float] | None = None) -> dict:
    """A joint's range (from `range`, or `span` when it has none), home and velocity,
    acceleration and jerk limits, in rad or m (`unit`: the file's angle unit for a revolute
    joint, 1 for a prismatic one), as `Joint` fields."""
    lo, hi = t.vector("range", 2) if span is None or "range" in t.data else span
    if lo >= hi:
        raise t.error("range", f"lower limit {lo} must be below upper limit {hi}")
    home = t.number("home", 0.0)
    if not lo <= home <= hi:
        raise t.error("home", f"home {home} lies outside the range [{lo}, {hi}]")
    return {
        "lower": lo * unit,
        "upper": hi * unit,
        "home": home * unit,
        "max_velocity": t.number("max_velocity", positive=True) * unit,
        "max_acceleration": t.number("max_acceleration", positive=True) * unit,
        "max_jerk": t.number("max_jerk", positive=True) * unit,
    }


def _joint(t: _Table, scale: float) -> Joint:
    kind = JointType[t.string("type", choices=("revolute", "prismatic")).upper()]
    unit = scale if kind == JointType.REVOLUTE else 1.0  # prismatic values are metres
    return Joint(
        name=t.name("name"),
        type=kind,
        a=t.number("a"),
        alpha=t.number("alpha") * scale,
        d=t.number("d"),
        theta=t.number("theta", 0.0) * scale,
        **_limits(t, unit),
    )


_URDF_JOINT_KEYS = (
    "name",
    "type",
    "parent",
    "child",
    "xyz",
    "rpy",
    "quat",
    "axis",
    "range",
    "max_velocity",
    "max_acceleration",
    "max_jerk",
    "home",
    "mimic",
)
_FIXED_JOINT_KEYS = ("name", "type", "parent", "child", "xyz", "rpy", "quat")
_MIMIC_JOINT_KEYS = ("name", "type", "parent", "child", "xyz", "rpy", "quat", "axis", "mimic")
_FULL_TURNS = 2.0 * math.pi  # a continuous joint without a range: one turn each way


class _Frames:
    """How a robot file names frames: DH robots by index (0..n), URDF-form robots by name.

    `resolve` gives (robot-local frame index, 4x4 pose of the named frame in that frame):
    frames behind fixed joints are folded into the moving frame they are fixed to."""

    def __init__(self, n_frames: int, named: dict[str, tuple[int, np.ndarray]] | None = None) -> None:
        self.n_frames, self.named = n_frames, named

    def resolve(self, t: _Table, key: str) -> tuple[int, np.ndarray | None]:
        if self.named is None:
            frame = t.integer(key)
            if not 0 <= frame <= self.n_frames:
                raise t.error(key, f"frame {frame} does not exist (frames are 0..{self.n_frames})")
            return frame, None
        name = t.string(key)
        if name not in self.named:
            raise t.error(key, f"unknown frame {name!r}; frames: {', '.join(self.named)}")
        frame, pose = self.named[name]
        return frame, pose


def _moved(pose: np.ndarray | None, xyz: tuple[float, float, float]) -> tuple[float, float, float]:
    """A point given in a named frame, in the moving frame that frame is folded into."""
    if pose is None:
        return xyz
    return tuple((pose[:3, :3] @ np.asarray(xyz) + pose[:3, 3]).tolist())


def _link(t: _Table, scale: float, frames: _Frames) -> tuple[ShapeSpec, ...]:
    """A link's shapes (one: the entry's own `shape`; several: its `[[links.shapes]]`), their
    geometry in the moving frames their named frames are folded into."""
    name = t.name("name")
    if "shapes" not in t.data:
        return (_link_shape(t, name, 0, scale, frames),)
    given = [k for k in _SHAPE_KEYS if k in t.data]
    if given:
        raise t.error(given[0], "a link with `shapes` gives each shape's keys in its `shapes` entries, not on the link")
    tables = t.tables("shapes", _SHAPE_KEYS)
    if not tables:
        raise t.error("shapes", "expected at least one shape")
    return tuple(_link_shape(u, name, k, scale, frames) for k, u in enumerate(tables))


def _link_shape(t: _Table, name: str, part: int, scale: float, frames: _Frames) -> ShapeSpec:
    """One shape of link `name` (its `part`-th): capsule or cylinder (`from`, `to`, `radius`),
    sphere (`frame`, `xyz`, `radius`), box (`frame`, `xyz`, `rpy`, `size`) or convex hull
    (`frame`, its vertices `points`, placed by `xyz`, `rpy` in that frame)."""
    shape = t.string("shape", choices=tuple(_LINK_SHAPE_KEYS))
    for key in _SHAPE_KEYS[1:]:
        if key in t.data and key not in _LINK_SHAPE_KEYS[shape]:
            raise t.error(key, f"a {shape} takes {', '.join(_LINK_SHAPE_KEYS[shape])}, not `{key}`")
    kind = ShapeKind[shape.upper()]
    if kind in (ShapeKind.CAPSULE, ShapeKind.CYLINDER):
        ends = []
        for key in ("from", "to"):
            end = t.table(key, ("frame", "xyz"))
            frame, pose = frames.resolve(end, "frame")
            ends.append((frame, _moved(pose, end.vector("xyz", 3, (0.0, 0.0, 0.0)))))
        if kind == ShapeKind.CYLINDER and ends[0] == ends[1]:
            raise t.error("to", "a cylinder's two ends must differ (its axis has no direction)")
        return ShapeSpec(
            name=name,
            kind=kind,
            frame=ends[0][0],
            xyz=ends[0][1],
            frame_b=ends[1][0],
            xyz_b=ends[1][1],
            radius=t.number("radius", positive=True),
            part=part,
        )
    frame, fold = frames.resolve(t, "frame")
    if kind == ShapeKind.SPHERE:
        return ShapeSpec(
            name=name,
            kind=kind,
            frame=frame,
            xyz=_moved(fold, t.vector("xyz", 3, (0.0, 0.0, 0.0))),
            frame_b=frame,
            radius=t.number("radius", positive=True),
            part=part,
        )
    pose = _pose(t, scale)
    if kind == ShapeKind.HULL:
        points = np.asarray(_hull_points(t, pose))
        if fold is not None:
            points = points @ fold[:3, :3].T + fold[:3, 3]
        return ShapeSpec(name=name, kind=kind, frame=frame, frame_b=frame, points=tuple(map(tuple, points.tolist())), part=part)
    rotation = pose.rotation
    if fold is not None:
        rotation = tuple((fold[:3, :3] @ np.asarray(pose.rotation).reshape(3, 3)).ravel().tolist())
    half = tuple(0.5 * v for v in t.vector("size", 3, positive=True))
    return ShapeSpec(
        name=name,
        kind=kind,
        frame=frame,
        xyz=_moved(fold, pose.xyz),
        frame_b=frame,
        rotation=rotation,
        half_extents=half,
        part=part,
    )


def _covers(t: _Table, scale: float, frames: _Frames, file: str) -> tuple[Cover, ...]:
    """A link's `covers`: the meshes and primitives its shape was fitted to (metadata, never
    compiled; mesh files are not opened here), each placed by `xyz`/`rpy` in its `frame`
    (default: the shape's, `from.frame` for a capsule), folded into that frame's moving frame."""
    if "covers" not in t.data:
        return ()
    first = t.tables("shapes", _SHAPE_KEYS)[0] if "shapes" in t.data else t
    shape_frame = first.table("from", ("frame", "xyz")) if "from" in first.data else first
    out = []
    for c in t.tables("covers", _COVER_KEYS):
        kinds = [k for k in _COVER_KINDS if k in c.data]
        if len(kinds) != 1:
            raise ModelError(
                f"expected exactly one of {', '.join(_COVER_KINDS)}, got {', '.join(kinds) or 'none'}", file=c.file, field=c.path
            )
        kind = kinds[0]
        frame, fold = frames.resolve(c if "frame" in c.data else shape_frame, "frame")
        m = _pose(c, scale).matrix()
        if fold is not None:
            m = fold @ m
        origin = Pose(xyz=tuple(m[:3, 3].tolist()), rotation=tuple(m[:3, :3].ravel().tolist()))
        for key in ("scale", "sha256"):
            if kind != "mesh" and key in c.data:
                raise c.error(key, f"only a mesh has a {key} (this cover is a {kind})")
        if kind == "mesh":
            name = c.string("mesh")
            if not name:
                raise c.error("mesh", "expected a mesh file name, got an empty string")
            factors = c.vector("scale", 3, (1.0, 1.0, 1.0))
            if 0.0 in factors:
                raise c.error("scale", f"every entry must be non-zero, got {list(factors)}")
            path = Path(name) if Path(name).is_absolute() else Path(file).absolute().parent / name
            digest = c.string("sha256", "")
            if digest and not re.fullmatch(r"[0-9a-f]{64}", digest):
                raise c.error("sha256", f"expected 64 lower-case hex digits, got {digest!r}")
            out.append(Cover(kind, frame, origin, mesh=str(path), scale=factors, sha256=digest))
        elif kind == "box":
            out.append(Cover(kind, frame, origin, size=c.vector("box", 3, positive=True)))  # full edge lengths
        elif kind == "cylinder":
            out.append(Cover(kind, frame, origin, size=c.vector("cylinder", 2, positive=True)))  # radius, length
        else:
            out.append(Cover(kind, frame, origin, size=(c.number("sphere", positive=True),)))  # radius
    return tuple(out)


def _urdf_joints(top: _Table, head: _Table, scale: float) -> tuple[tuple[Joint, ...], tuple[Joint, ...], _Frames]:
    """The joints of a URDF-form robot file: (state joints, mimic joints, its frames)

    Frames are the file's link names; each joint's `parent` is the root or the child of an
    earlier joint (so the file is a tree in topological order), `child` a new frame. Fixed
    joints are folded: their child frame becomes a pose in the moving frame above it. The
    state vector is the non-fixed, non-mimic joints in file order; mimic joints follow."""
    root = head.string("root")
    tables = top.tables("joints", _URDF_JOINT_KEYS)
    kinds = []
    for t in tables:
        kind = t.string("type", choices=("revolute", "continuous", "prismatic", "fixed"))
        if kind == "fixed":
            _Table(t.data, t.path, t.file, _FIXED_JOINT_KEYS)  # rejects limits and axes on a fixed joint
        elif "mimic" in t.data:
            _Table(t.data, t.path, t.file, _MIMIC_JOINT_KEYS)  # a mimic joint has no limits of its own
        kinds.append(kind)
    names = [t.string("name") if kinds[i] == "fixed" else t.name("name") for i, t in enumerate(tables)]
    _unique(names, top, "joints")
    state = [i for i, t in enumerate(tables) if kinds[i] != "fixed" and "mimic" not in t.data]
    mimic = [i for i, t in enumerate(tables) if kinds[i] != "fixed" and "mimic" in t.data]
    index = {i: k + 1 for k, i in enumerate(state)} | {i: len(state) + 1 + k for k, i in enumerate(mimic)}
    named: dict[str, tuple[int, np.ndarray]] = {root: (0, np.eye(4))}
    behind_mimic = {root: ""}  # frame -> the mimic joint that moves it ("" none)
    origins: dict[int, tuple[int, Pose]] = {}
    for i, t in enumerate(tables):
        parent, child = t.string("parent"), t.string("child")
        if parent not in named:
            raise t.error(
                "parent",
                f"unknown frame {parent!r}: a joint's parent must be {root!r} (the root) or the child of an earlier joint",
            )
        if child in named:
            why = "the root" if child == root else "already the child of another joint (a frame has one parent)"
            raise t.error("child", f"frame {child!r} is {why}")
        if i in state and behind_mimic[parent]:
            raise t.error(
                "parent",
                f"frame {parent!r} is moved by mimic joint {behind_mimic[parent]!r}: an independent "
                "joint below a mimic joint is not supported",
            )
        frame, fold = named[parent]
        origin = fold @ _pose(t, scale).matrix()
        if kinds[i] == "fixed":
            named[child] = (frame, origin)
            behind_mimic[child] = behind_mimic[parent]
        else:
            named[child] = (index[i], np.eye(4))
            behind_mimic[child] = names[i] if i in mimic else behind_mimic[parent]
            origins[i] = (frame, Pose(xyz=tuple(origin[:3, 3].tolist()), rotation=tuple(origin[:3, :3].ravel().tolist())))
    joints = {}
    for i in state:
        joints[i] = _urdf_joint(tables[i], kinds[i], scale, origins[i])
    mimics = [_urdf_mimic(tables, names, kinds, i, scale, origins[i], state, joints) for i in mimic]
    frames = _Frames(len(state) + len(mimic), named)
    return tuple(joints[i] for i in state), tuple(mimics), frames


def _axis(t: _Table) -> tuple[float, float, float]:
    axis = np.asarray(t.vector("axis", 3, (1.0, 0.0, 0.0)))  # URDF's default axis
    norm = float(np.linalg.norm(axis))
    if norm < 1e-9:
        raise t.error("axis", "the axis must not be zero")
    return tuple((axis / norm).tolist())


def _urdf_joint(t: _Table, kind: str, scale: float, origin: tuple[int, Pose]) -> Joint:
    jtype = JointType.PRISMATIC if kind == "prismatic" else JointType.REVOLUTE
    unit = scale if jtype == JointType.REVOLUTE else 1.0
    span = (-_FULL_TURNS / unit, _FULL_TURNS / unit) if kind == "continuous" else None  # a continuous joint's default
    return Joint(
        name=t.string("name"),
        type=jtype,
        a=0.0,
        alpha=0.0,
        d=0.0,
        theta=0.0,
        parent=origin[0],
        origin=origin[1],
        axis=_axis(t),
        **_limits(t, unit, span),
    )


def _urdf_mimic(
    tables: list[_Table],
    names: list[str],
    kinds: list[str],
    i: int,
    scale: float,
    origin: tuple[int, Pose],
    state: list[int],
    joints: dict[int, Joint],
) -> Joint:
    """A mimic joint, following its source through any chain of mimic joints to a state joint:
    value = multiplier * q + offset, in rad or m (the file's angle unit converted)."""
    t = tables[i]
    jtype = JointType.PRISMATIC if kinds[i] == "prismatic" else JointType.REVOLUTE
    multiplier, offset, seen, k = 1.0, 0.0, [names[i]], i
    while True:
        m = tables[k].table("mimic", ("joint", "multiplier", "offset"))
        source = m.string("joint")
        if source not in names:
            raise m.error("joint", f"unknown joint {source!r}")
        if source in seen:
            raise m.error("joint", f"mimic joints follow each other in a loop: {' -> '.join(seen + [source])}")
        s = names.index(source)
        if kinds[s] == "fixed":
            raise m.error("joint", f"joint {source!r} is fixed: nothing to follow")
        unit_k = scale if kinds[k] != "prismatic" else 1.0
        unit_s = scale if kinds[s] != "prismatic" else 1.0
        mult = m.number("multiplier", 1.0) * unit_k / unit_s  # value_k = mult * value_s + off, in rad / m
        off = m.number("offset", 0.0) * unit_k
        multiplier, offset = multiplier * mult, multiplier * off + offset
        seen.append(source)
        if s in state:
            break
        k = s
    if multiplier == 0.0:
        raise t.error("mimic", "the multiplier must not be zero (a joint that never moves is a fixed joint)")
    return Joint(
        name=names[i],
        type=jtype,
        a=0.0,
        alpha=0.0,
        d=0.0,
        theta=0.0,
        lower=-math.inf,
        upper=math.inf,
        max_velocity=math.inf,
        max_acceleration=math.inf,
        max_jerk=math.inf,
        parent=origin[0],
        origin=origin[1],
        axis=_axis(t),
        mimic=state.index(s),
        multiplier=multiplier,
        offset=offset,
    )


def _urdf_adjacent(links: tuple[ShapeSpec, ...], joints: tuple[Joint, ...], mimics: tuple[Joint, ...]) -> frozenset:
    """Pairs of link shapes of a URDF-form robot that are never checked: fixed in one moving frame
    (one rigid body: the same link, or links joined by fixed joints) or in two moving frames
    joined by one joint (adjacent bodies)."""
    parent = {k + 1: j.parent for k, j in enumerate(joints + mimics)}  # moving frame -> its parent frame
    out = set()
    for i, a in enumerate(links):
        for b in links[i + 1 :]:
            fa, fb = {a.frame, a.frame_b}, {b.frame, b.frame_b}
            if any(x == y or parent.get(x) == y or parent.get(y) == x for x in fa for y in fb):
                out.add(frozenset((a.name, b.name)))
    return frozenset(out)


def is_path(name_or_path: str | Path) -> bool:
    """Whether a robot or cell argument names a file (`x.toml`, `dir/x`) rather than a built-in id."""
    text = str(name_or_path)
    return isinstance(name_or_path, Path) or text.endswith(".toml") or "/" in text or "\\" in text


def _resolve(name_or_path: str | Path, kind: str, lookup, base_dir: Path | None = None) -> tuple[str, Path]:
    text = str(name_or_path)
    if is_path(name_or_path):
        path = Path(text)
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        return path.stem, path
    path = lookup(text)
    if path is None:
        known = robot_files.robot_ids() if kind == "robot" else robot_files.cell_ids()
        raise UnknownName(f"unknown {kind} {text!r}; known: {', '.join(known)}", field=kind)
    return text.lower(), path


def load_robot(name_or_path: str | Path) -> Robot:
    """Load a robot by built-in id (`"ur5"`) or from a `.toml` path."""
    robot_id, path = _resolve(name_or_path, "robot", robot_files.robot_file)
    return _load_robot_file(robot_id, str(path))


@lru_cache(maxsize=64)
def _load_robot_file(robot_id: str, path: str) -> Robot:
    return _robot_from_toml(robot_id, _read_toml(Path(path)), path)


def _robot_from_toml(robot_id: str, data: dict, path: str) -> Robot:
    """A robot from the parsed TOML `data` of a robot file; errors name `path` and the field."""
    top = _Table(data, "", path, ("angle_unit", "robot", "joints", "flange", "links", "collision"))
    scale = _angle_scale(top)
    head = top.table("robot", ("name", "maker", "convention", "source", "notes", "root", "geometry"))
    geometry = Geometry(head.string("geometry", Geometry.UNVERIFIED.value, choices=tuple(g.value for g in Geometry)))
    convention = Convention[head.string("convention", choices=("standard", "modified", "urdf")).upper()]
    mimics = ()
    if convention == Convention.URDF:
        joints, mimics, frames = _urdf_joints(top, head, scale)
    else:
        if "root" in head.data:
            raise head.error("root", 'only URDF-form robots (convention = "urdf") name their frames')
        joints = tuple(_joint(t, scale) for t in top.tables("joints", _JOINT_KEYS))
        _unique([j.name for j in joints], top, "joints")
        frames = _Frames(len(joints))
    if not joints:
        raise top.error("joints", "a robot needs at least one joint that moves")
    link_tables = top.tables("links", _LINK_KEYS)
    per_link = [_link(t, scale, frames) for t in link_tables]
    links = tuple(shape for shapes in per_link for shape in shapes)
    if not links:
        raise top.error("links", "a robot needs at least one link shape")
    link_names = [shapes[0].name for shapes in per_link]
    _unique(link_names, top, "links")
    flange = top.table("flange", ("frame", "xyz", "rpy", "quat", "links"))
    flange_links = flange.strings("links", ())
    collision = top.table("collision", ("allow",), {})
    allow = collision.name_pairs("allow")
    for name in flange_links + tuple(n for p in allow for n in p):
        if name not in link_names:
            raise ModelError(
                f"unknown link {name!r}; links: {', '.join(link_names)}",
                file=path,
                field="flange.links" if name in flange_links else "collision.allow",
            )
    flange_frame, fold = frames.resolve(flange, "frame")
    flange_pose = _pose(flange, scale)
    if fold is not None:
        m = fold @ flange_pose.matrix()
        flange_pose = Pose(xyz=tuple(m[:3, 3].tolist()), rotation=tuple(m[:3, :3].ravel().tolist()))
    named = ()
    if frames.named is not None:
        named = tuple(
            (n, f, Pose(xyz=tuple(m[:3, 3].tolist()), rotation=tuple(m[:3, :3].ravel().tolist())))
            for n, (f, m) in frames.named.items()
        )
    return Robot(
        id=robot_id,
        name=head.string("name"),
        maker=head.string("maker", ""),
        convention=convention,
        source=head.string("source", ""),
        joints=joints,
        links=links,
        flange_frame=flange_frame,
        flange=flange_pose,
        flange_links=flange_links,
        allow=allow,
        file=path,
        mimics=mimics,
        named_frames=named,
        adjacent=_urdf_adjacent(links, joints, mimics) if convention == Convention.URDF else None,
        covers=tuple((n, c) for n, t in zip(link_names, link_tables) if (c := _covers(t, scale, frames, path))),
        geometry=geometry,
    )


def _unique(names: list[str], top: _Table, key: str) -> None:
    seen = set()
    for i, n in enumerate(names):
        if n in seen:
            raise ModelError(f"duplicate name {n!r}", file=top.file, field=f"{key}[{i}].name")
        seen.add(n)


_LOAD_KEYS = ("name", "robot", "shape", "radius", "size", "length", "xyz", "rpy", "quat")
_LOAD_SHAPE_KEYS = {"box": ("size",), "sphere": ("radius",), "cylinder": ("radius", "length")}


def _load(t: _Table, scale: float, robot_names: tuple[str, ...]) -> Load:
    name = t.name("name", "load")
    robot = t.string("robot", robot_names[0] if len(robot_names) == 1 else _MISSING)
    if robot not in robot_names:
        raise t.error("robot", f"unknown robot {robot!r}; robots: {', '.join(robot_names)}")
    shape = t.string("shape", choices=tuple(_LOAD_SHAPE_KEYS))
    for key in ("radius", "size", "length"):
        if key in t.data and key not in _LOAD_SHAPE_KEYS[shape]:
            raise t.error(key, f"a {shape} load takes {', '.join(f'`{k}`' for k in _LOAD_SHAPE_KEYS[shape])}, not `{key}`")
    kind = ShapeKind[shape.upper()]
    pose = _pose(t, scale)
    if kind == ShapeKind.SPHERE:
        return Load(name=name, robot=robot, kind=kind, offset=pose, radius=t.number("radius", positive=True))
    if kind == ShapeKind.CYLINDER:  # axis along the load's own z, centred at xyz
        return Load(
            name=name,
            robot=robot,
            kind=kind,
            offset=pose,
            radius=t.number("radius", positive=True),
            length=t.number("length", positive=True),
        )
    half = tuple(0.5 * v for v in t.vector("size", 3, positive=True))
    return Load(name=name, robot=robot, kind=kind, offset=pose, half_extents=half)


def parse_loads(loads: Any, cell: Cell, *, angle_unit: str = "deg", field: str = "loads") -> tuple[Load, ...]:
    """Loads given in a request (list of dicts in the cell-file schema) for `cell`.

    Lengths in m; `rpy` in `angle_unit` ("deg" or "rad"). Raises BadInput naming the field.
    """
    if not isinstance(loads, list):
        raise ModelError(f"expected a list of loads, got {type(loads).__name__}", field=field)
    scale = math.pi / 180.0 if angle_unit == "deg" else 1.0
    names = tuple(r.name for r in cell.robots)
    out = tuple(_load(_Table(item, f"{field}[{i}]", "", _LOAD_KEYS), scale, names) for i, item in enumerate(loads))
    _check_load_names(out, field, "")
    return out


def _check_load_names(loads: tuple[Load, ...], field: str, file: str) -> None:
    seen = set()
    for i, load in enumerate(loads):
        key = (load.robot, load.name)
        if key in seen:
            raise ModelError(f"duplicate load {load.robot}/{load.name}", file=file, field=f"{field}[{i}].name")
        seen.add(key)


_OBSTACLE_KEYS = ("name", "shape", "xyz", "rpy", "quat", "size", "radius", "from", "to", "points")
_OBSTACLE_SHAPE_KEYS = {
    "box": ("xyz", "rpy", "quat", "size"),
    "sphere": ("xyz", "rpy", "quat", "radius"),
    "capsule": ("from", "to", "radius"),
    "cylinder": ("from", "to", "radius"),
    "hull": ("xyz", "rpy", "quat", "points"),
}


def _obstacle(t: _Table, scale: float) -> ShapeSpec:
    """A fixed shape in the world frame: a box (`xyz`, `rpy`, `size`), a sphere (`xyz`, `radius`),
    a capsule (axis ends `from`, `to`, `radius`), a cylinder (cap centres `from`, `to`,
    `radius`) or a convex hull (`points`, its vertices, placed by `xyz`, `rpy`), lengths in m."""
    name = t.name("name")
    shape = t.string("shape", choices=tuple(_OBSTACLE_SHAPE_KEYS))
    for key in _OBSTACLE_KEYS[2:]:
        if key in t.data and key not in _OBSTACLE_SHAPE_KEYS[shape]:
            raise t.error(key, f"a {shape} obstacle takes {', '.join(_OBSTACLE_SHAPE_KEYS[shape])}, not `{key}`")
    kind = ShapeKind[shape.upper()]
    if kind in (ShapeKind.CAPSULE, ShapeKind.CYLINDER):
        ends = t.vector("from", 3), t.vector("to", 3)
        if kind == ShapeKind.CYLINDER and ends[0] == ends[1]:
            raise t.error("to", "a cylinder's two ends must differ (its axis has no direction)")
        return ShapeSpec(name=name, kind=kind, xyz=ends[0], xyz_b=ends[1], radius=t.number("radius", positive=True))
    pose = _pose(t, scale)
    if kind == ShapeKind.HULL:
        return ShapeSpec(name=name, kind=kind, points=_hull_points(t, pose))
    if kind == ShapeKind.BOX:
        return ShapeSpec(
            name=name,
            kind=kind,
            xyz=pose.xyz,
            rotation=pose.rotation,
            half_extents=tuple(0.5 * v for v in t.vector("size", 3, positive=True)),
        )
    return ShapeSpec(name=name, kind=kind, xyz=pose.xyz, radius=t.number("radius", positive=True))


_OBSTACLE_KINDS = tuple(ShapeKind[shape.upper()] for shape in _OBSTACLE_SHAPE_KEYS)


def parse_obstacles(obstacles: Any, *, angle_unit: str = "deg", field: str = "obstacles") -> tuple[ShapeSpec, ...]:
    """Obstacles given in code: a list whose items are each an obstacle of a cell (`cell.obstacles`'
    type, a `ShapeSpec` in the world frame) or a dict in the cell-file schema of one
    `[[obstacles]]` entry (docs/ROBOT_FORMAT.md), read by the file loader's own code (`quat` or
    `rpy` in `angle_unit`, "deg" or "rad"; a hull's `points` placed by its pose). Names unique.
    Raises BadInput naming the field (`obstacles[0].radius`)."""
    if isinstance(obstacles, (str, bytes, dict)) or not isinstance(obstacles, (list, tuple)):
        raise ModelError(f"expected a list of obstacles, got {type(obstacles).__name__}", field=field)
    if angle_unit not in ("deg", "rad"):
        raise ModelError(f"expected deg or rad, got {angle_unit!r}", field="angle_unit")
    scale = math.pi / 180.0 if angle_unit == "deg" else 1.0
    out = []
    for i, item in enumerate(obstacles):
        where = f"{field}[{i}]"
        if isinstance(item, ShapeSpec):
            out.append(_checked_obstacle(item, where))
        elif isinstance(item, dict):
            out.append(_obstacle(_Table(item, where, "", _OBSTACLE_KEYS), scale))
        else:
            raise ModelError(
                f"expected an obstacle (a dict of an [[obstacles]] entry, or a cell's obstacle), got {type(item).__name__}",
                field=where,
            )
    _unique([o.name for o in out], _Table({}, "", "", ()), field)
    return tuple(out)


def _checked_obstacle(spec: ShapeSpec, where: str) -> ShapeSpec:
    """An obstacle given as a `ShapeSpec`: what an `[[obstacles]]` entry can be (a fixed shape
    of the world frame, finite and of positive size), else ModelError naming the field."""
    problem = name_problem(spec.name)
    if problem:
        raise ModelError(problem, field=f"{where}.name")
    if not isinstance(spec.kind, ShapeKind) or spec.kind not in _OBSTACLE_KINDS:
        raise ModelError(f"expected one of {', '.join(_OBSTACLE_SHAPE_KEYS)}, got {spec.kind!r}", field=f"{where}.shape")
    if spec.frame != 0 or spec.frame_b != 0 or isinstance(spec.part, bool) or not isinstance(spec.part, int):
        raise ModelError(
            f"an obstacle is one shape fixed in the world (frame 0), got frames {spec.frame}, {spec.frame_b}, part {spec.part!r}",
            field=where,
        )
    try:
        sizes = (len(spec.xyz), len(spec.xyz_b), len(spec.rotation), len(spec.half_extents), *map(len, spec.points))
        values = np.array([*spec.xyz, *spec.xyz_b, *spec.rotation, spec.radius, *spec.half_extents, *np.ravel(spec.points)])
        ok = sizes[:4] == (3, 3, 9, 3) and all(n == 3 for n in sizes[4:]) and values.dtype.kind in "if"
    except (TypeError, ValueError):
        ok = False
    if not ok or not np.isfinite(values).all():
        raise ModelError("expected finite numbers (xyz, xyz_b and half_extents 3 each, rotation 9, points 3 each)", field=where)
    if spec.kind in (ShapeKind.SPHERE, ShapeKind.CAPSULE, ShapeKind.CYLINDER) and not spec.radius > 0:
        raise ModelError(f"must be > 0, got {spec.radius!r}", field=f"{where}.radius")
    if spec.kind == ShapeKind.BOX and not min(spec.half_extents) > 0:
        raise ModelError(f"every entry must be > 0, got {[2.0 * h for h in spec.half_extents]!r}", field=f"{where}.size")
    if spec.kind == ShapeKind.BOX:
        rot = np.asarray(spec.rotation, dtype=np.float64).reshape(3, 3)
        if not (np.allclose(rot.T @ rot, np.eye(3), atol=1e-6) and np.linalg.det(rot) > 0):
            raise ModelError("a box's rotation must be a rotation (orthonormal, right-handed)", field=f"{where}.rotation")
    if spec.kind == ShapeKind.CYLINDER and spec.xyz == spec.xyz_b:
        raise ModelError("a cylinder's two ends must differ (its axis has no direction)", field=f"{where}.to")
    if spec.kind == ShapeKind.HULL and not 4 <= len(spec.points) <= HULL_MAX_VERTICES:
        raise ModelError(f"expected 4..{HULL_MAX_VERTICES} points [x, y, z], got {len(spec.points)}", field=f"{where}.points")
    return spec


def _hull_points(t: _Table, pose: Pose) -> tuple[tuple[float, float, float], ...]:
    """A hull's vertices in the frame its pose is given in (the world for an obstacle, the
    link's frame for a link shape): `points` ([x, y, z] each, m) placed by the pose."""
    raw = t.get("points")
    if not isinstance(raw, list) or not 4 <= len(raw) <= HULL_MAX_VERTICES:
        raise t.error(
            "points", f"expected 4..{HULL_MAX_VERTICES} points [x, y, z], got {len(raw) if isinstance(raw, list) else repr(raw)}"
        )
    rows = _Table({f"points[{i}]": p for i, p in enumerate(raw)}, t.path, t.file, tuple(f"points[{i}]" for i in range(len(raw))))
    local = np.array([rows.vector(f"points[{i}]", 3) for i in range(len(raw))])
    centred = local - local.mean(axis=0)
    if np.linalg.matrix_rank(centred, tol=1e-9 * max(1.0, float(np.abs(centred).max()))) < 3:
        raise t.error("points", "the points lie on one plane (or line): a hull needs volume")
    m = pose.matrix()
    world = local @ m[:3, :3].T + m[:3, 3]
    return tuple(tuple(p) for p in world.tolist())


def load_cell(name_or_path: str | Path) -> Cell:
    """Load and compile a cell by built-in id (`"dual-ur5"`) or from a `.toml` path. The cell's
    id is its `[cell] name` (default: the file name without `.toml`), a valid `CELL_ID`."""
    _, path = _resolve(name_or_path, "cell", robot_files.cell_file)
    path = path.resolve() if path.exists() else path
    mtime = path.stat().st_mtime_ns if path.exists() else 0
    return _load_cell_file(str(path), mtime)


def cell_file_data(name_or_path: str | Path) -> tuple[dict, Path]:
    """The data of a cell file (built-in id or path) as `tomllib` reads it, and the folder its
    relative file names are taken from."""
    _, path = _resolve(name_or_path, "cell", robot_files.cell_file)
    return _read_toml(path), path.absolute().parent


def _cell_id(head: _Table, path: str) -> str:
    stem = Path(path).stem
    cell_id = head.string("name", stem)
    if CELL_ID.fullmatch(cell_id) and cell_id not in RESERVED_CELL_IDS:
        return cell_id
    given = "" if "name" in head.data else f" (no name given: the file name {stem!r})"
    rule = NAME_RULE
    if cell_id in RESERVED_CELL_IDS:
        rule = f"{cell_id!r} is reserved"
    raise head.error(
        "name",
        f"{cell_id!r}{given} is not a valid cell id ({rule}); the id names the cell in every "
        "command and service key (beatguard/<cell>/<op>)",
    )


@lru_cache(maxsize=64)
def _load_cell_file(path: str, _mtime: int) -> Cell:
    return _cell_from_toml(_read_toml(Path(path)), path)


def cell_from_text(text: str, robot_files: dict[str, str], file: str) -> Cell:
    """Compile a cell from the text of its file and the texts of the robot files it names
    (`robot_files`: keyed by each `[[robots]] model` exactly as written; a URDF model's text is
    the robot file its import made), opening no file: a cell a caller sent. `file` labels the
    cell in messages and gives the default id (its stem). Errors as for files (ModelError)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"not valid TOML: {exc}", file=file) from None
    return _cell_from_toml(data, file, robot_files)


def cell_from_data(data: Any, robot_files: dict[str, str], file: str) -> Cell:
    """Compile a cell from a cell file's data (the mapping `cell_from_dict` takes) and the texts of
    the robot files it names, opening no file: a cell a caller sent as data (as `cell_from_text`
    with the file's text; the same cell as that text's). `file` labels the cell in messages and
    gives the default id (its stem). The data is copied. Errors as for files (ModelError)."""
    if not isinstance(data, dict):
        raise ModelError(f"expected a mapping of a cell file's tables, got {type(data).__name__}", file=file)
    return _cell_from_toml(copy.deepcopy(data), file, robot_files)


def cell_from_dict(data: Any, *, base_dir: str | Path | None = None) -> Cell:
    """Compile a cell from plain data: the mapping a cell file's TOML reads as (the same tables
    and keys, docs/ROBOT_FORMAT.md: `cell`, `robots`, `loads`, `obstacles`, `platform`,
    `collision`, `poses`, `angle_unit`), validated as a file is (ModelError naming the field,
    e.g. `obstacles[0].radius`). Its id is `data["cell"]["name"]`, which it needs (no file name
    to default to). Relative robot file names are taken from `base_dir` (default: the working
    directory). The data is copied: changing it afterwards changes no cell. A cell built from
    the data of a file equals the file's cell (same tables, same `cell_digest`)."""
    if not isinstance(data, dict):
        raise ModelError(f"expected a mapping of a cell file's tables, got {type(data).__name__}", field="cell")
    head = data.get("cell")
    if not isinstance(head, dict) or "name" not in head:
        raise ModelError("a cell built from data needs its id as cell.name", field="cell.name")
    folder = Path.cwd() if base_dir is None else Path(base_dir)
    return _cell_from_toml(copy.deepcopy(data), str(folder / "<cell data>"))


def _sent_robot(t: _Table, model: str, robot_files: dict[str, str], file: str) -> Robot:
    """A `[[robots]]` entry of a sent cell: its model's text from `robot_files`, never a file
    (a URDF entry's import options were applied where the robot file was made)."""
    if model not in robot_files:
        raise t.error("model", f"{model!r} is not among the robot files sent ({', '.join(map(repr, robot_files)) or 'none'})")
    robot_id = Path(model).name.split(".")[0] if is_urdf(model) else Path(model).stem if is_path(model) else model.lower()
    label = f"{file}: robot file {model!r}"
    try:
        data = tomllib.loads(robot_files[model])
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"not valid TOML: {exc}", file=label) from None
    return _robot_from_toml(robot_id or "robot", data, label)


def _cell_from_toml(data: dict, path: str, sent_robots: dict[str, str] | None = None) -> Cell:
    """The cell of a cell file's parsed TOML; `sent_robots` (a sent cell): the robot files' texts
    by model name, looked up there only."""
    top = _Table(data, "", path, ("angle_unit", "cell", "platform", "robots", "loads", "obstacles", "collision", "poses"))
    scale = _angle_scale(top)
    head = top.table("cell", ("name", "description", "margin", "beat"))
    cell_id = _cell_id(head, path)
    instances = []
    for t in top.tables("robots", ("name", "model", "xyz", "rpy", "quat", *_URDF_OPTIONS)):
        name = t.name("name")
        if name in RESERVED_ROBOT_NAMES:
            raise t.error("name", f"{name!r} is reserved (obstacles' shapes are 'obstacle/<name>', the platform's 'platform')")
        model = t.string("model")
        if sent_robots is not None:
            robot = _sent_robot(t, model, sent_robots, path)
        elif is_urdf(model):
            robot = _urdf_robot(t, model, Path(path).parent)
        else:
            for key in _URDF_OPTIONS:
                if key in t.data:
                    raise t.error(key, f"only a URDF or xacro model ({', '.join(URDF_SUFFIXES)}) takes import options")
            try:
                robot = load_robot_for_cell(model, Path(path).parent)
            except UnknownName as exc:
                raise t.error("model", str(exc)) from None
        instances.append(RobotInstance(name=name, robot=robot, base=_pose(t, scale)))
    if not instances:
        raise top.error("robots", "a cell needs at least one robot")
    _unique([r.name for r in instances], top, "robots")
    names = tuple(r.name for r in instances)
    loads = tuple(_load(t, scale, names) for t in top.tables("loads", _LOAD_KEYS, []))
    _check_load_names(loads, "loads", path)

    obstacles = [_obstacle(t, scale) for t in top.tables("obstacles", _OBSTACLE_KEYS, [])]
    _unique([o.name for o in obstacles], top, "obstacles")

    plat = top.table("platform", ("enabled", "point", "normal", "ignore"), {})
    platform = None
    if plat.boolean("enabled", True):
        normal = np.asarray(plat.vector("normal", 3, (0.0, 0.0, 1.0)))
        if np.linalg.norm(normal) < 1e-9:
            raise plat.error("normal", "the normal must not be zero")
        platform = ShapeSpec(
            name="platform",
            kind=ShapeKind.PLANE,
            xyz=plat.vector("point", 3, (0.0, 0.0, 0.0)),
            normal=tuple(normal / np.linalg.norm(normal)),
            rotation=IDENTITY3,
        )
    collision = top.table("collision", ("allow", "check", "margin", "padding"), {})
    margin = head.number("margin", 0.01, nonnegative=True)
    margin_rules = _margin_rules(collision)
    padding = _padding(collision)
    beat = head.number("beat", 0.004, positive=True)
    spec = CellSpec(
        id=cell_id,
        name=cell_id,
        description=head.string("description", ""),
        file=path,
        margin=margin,
        beat=beat,
        robots=tuple(instances),
        loads=loads,
        obstacles=tuple(obstacles),
        platform=platform,
        platform_ignore=frozenset(plat.strings("ignore", ())),
        allow=collision.name_pairs("allow"),
        check=collision.name_pairs("check"),
        margins=margin_rules,
        padding=padding,
    )
    cell = compile_cell(replace(spec, poses=_poses(top, spec, scale)))
    check_rule_names(cell.shape_names, margin_rules, padding, path)
    return cell


def _margin_rules(collision: _Table) -> tuple[MarginRule, ...]:
    """`[[collision.margin]]`: pairs with a margin of their own (`model.MarginRule`)."""
    rules = []
    for t in collision.tables("margin", ("pair", "margin", "lowest"), []):
        pair = t.get("pair")
        if not isinstance(pair, list) or len(pair) != 2 or not all(isinstance(x, str) and x for x in pair):
            raise t.error("pair", f"expected [name, name]: two shape names or patterns, got {pair!r}")
        value = t.number("margin", nonnegative=True)
        lowest = t.number("lowest", value, nonnegative=True)
        if lowest > value:
            raise t.error("lowest", f"must be <= the pair's margin {value:g} m, got {lowest!r}")
        rules.append(MarginRule(pair[0], pair[1], value, lowest))
    return tuple(rules)


def _padding(collision: _Table) -> tuple[Padding, ...]:
    """`[collision.padding]`: NAME_OR_PATTERN = padding (m) of those shapes (`model.Padding`)."""
    table = collision.get("padding", {})
    if not isinstance(table, dict):
        raise collision.error("padding", f"expected a table of shape names (or patterns) to paddings (m), got {table!r}")
    t = _Table(table, collision.where("padding"), collision.file, tuple(table))
    return tuple(Padding(name, t.number(name, nonnegative=True)) for name in table)


def _poses(top: _Table, cell: CellSpec, scale: float) -> tuple[tuple[str, tuple[float, ...]], ...]:
    table = top.get("poses", {})
    if not isinstance(table, dict):
        raise top.error("poses", "expected a table of named states")
    revolute = [j.type == JointType.REVOLUTE for j in cell.joints]
    out = []
    for name in table:
        if name == "home":
            raise top.error("poses.home", "`home` comes from the robot files and cannot be redefined")
        problem = name_problem(name)
        if problem:
            raise top.error(f"poses.{name}", problem)
        t = _Table(table, "poses", top.file, tuple(table))
        vec = t.vector(name, cell.n_joints)
        out.append((name, tuple(v * scale if rev else v for v, rev in zip(vec, revolute))))
    return tuple(out)


def load_robot_for_cell(model: str, cell_dir: Path) -> Robot:
    """A cell's `model` is a built-in robot id or a path relative to the cell file."""
    robot_id, path = _resolve(model, "robot", robot_files.robot_file, base_dir=cell_dir)
    return _load_robot_file(robot_id, str(path))


URDF_SUFFIXES = (".urdf", ".xacro")
_URDF_OPTIONS = ("srdf", "package_dirs", "packages", "shapes", "flange")
_SHAPE_KINDS = ("capsule", "box", "sphere")


def is_urdf(model: str) -> bool:
    """Whether a cell's `model` names a URDF or xacro file (imported on load) rather than a robot file."""
    return Path(model).suffix.lower() in URDF_SUFFIXES


def _string_table(t: _Table, key: str, choices: tuple[str, ...] | None = None) -> dict[str, str]:
    value = t.get(key, {})
    if not isinstance(value, dict):
        raise t.error(key, f"expected a table of names to strings, got {value!r}")
    for name, v in value.items():
        if not isinstance(v, str) or (choices is not None and v not in choices):
            expected = f"one of {', '.join(choices)}" if choices else "a string"
            raise t.error(f"{key}.{name}", f"expected {expected}, got {v!r}")
    return dict(value)


def _urdf_robot(t: _Table, model: str, cell_dir: Path) -> Robot:
    """A `[[robots]]` entry whose model is a URDF or xacro file: imported as `beatguard import
    urdf` imports it (with the entry's srdf, package_dirs, packages, shapes and flange; paths
    relative to the cell file), through the digest-keyed cache of `beatguard.importer.cache`.
    Needs the `import` extra; errors name `robots[i].<key>`."""

    def local(text: str) -> Path:
        path = Path(text)
        return path if path.is_absolute() else cell_dir / path

    srdf = local(t.string("srdf")) if "srdf" in t.data else None
    package_dirs = tuple(local(d) for d in t.strings("package_dirs", ()))
    packages = {name: local(folder) for name, folder in _string_table(t, "packages").items()}
    shapes = _string_table(t, "shapes", _SHAPE_KINDS)
    flange = t.string("flange") if "flange" in t.data else None
    urdf = local(model)
    try:
        from beatguard.importer.cache import imported_robot  # the import extra, only for URDF models
    except ImportError as exc:
        raise t.error("model", f"a URDF model needs the import extra: pip install 'beatguard[import]' ({exc})") from None
    try:
        cached = imported_robot(urdf, srdf=srdf, package_dirs=package_dirs, packages=packages, shapes=shapes, flange=flange)
    except BadInput as exc:
        raise t.error("model", f"cannot import {urdf}: {exc}") from None
    robot_id = Path(model).name.split(".")[0] or "urdf"
    try:
        return _robot_from_toml(robot_id, tomllib.loads(cached.text), str(cached.path or urdf))
    except (BadInput, tomllib.TOMLDecodeError) as exc:
        raise t.error("model", f"the robot file imported from {urdf} does not load: {exc}") from None
