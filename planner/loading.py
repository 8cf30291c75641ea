"""Reading robot and cell files (TOML, docs/ROBOT_FORMAT.md) into frozen models.

Every value is checked here, once, with errors naming the file and the field
(`robots/ur5.toml: joints[2].range: ...`); the kernels trust what comes out.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from beatguard import robots as robot_files

from .errors import ModelError, UnknownName
from .model import (
    IDENTITY3,
    Cell,
    Convention,
    Joint,
    JointType,
    Load,
    Pose,
    Robot,
    RobotInstance,
    ShapeKind,
    ShapeSpec,
    compile_cell,
)
from .transforms import rpy_to_rotation

_MISSING = object()

# A cell id is one zenoh key chunk of `beatguard/<cell>/<op>` (docs/ROBOT_FORMAT.md); `instance`
# is taken by the per-instance keys `beatguard/instance/<id>/...`.
CELL_ID = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}")
RESERVED_CELL_IDS = ("instance",)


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
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ModelError("file not found", file=str(path)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"not valid TOML: {exc}", file=str(path)) from None
    except UnicodeDecodeError as exc:
        line = exc.object[: exc.start].count(b"\n") + 1
        raise ModelError(f"not UTF-8 text (byte 0x{exc.object[exc.start]:02x} on line {line}); save the file as UTF-8",
                         file=str(path)) from None  # fmt: skip
    except OSError as exc:
        raise ModelError(f"cannot read: {exc.strerror}", file=str(path)) from None


def _angle_scale(top: _Table) -> float:
    unit = top.string("angle_unit", "deg", choices=("deg", "rad"))
    return math.pi / 180.0 if unit == "deg" else 1.0


def _pose(table: _Table, scale: float) -> Pose:
    rpy = [v * scale for v in table.vector("rpy", 3, (0.0, 0.0, 0.0))]
    return Pose(xyz=table.vector("xyz", 3, (0.0, 0.0, 0.0)), rotation=tuple(rpy_to_rotation(rpy).ravel()))


_JOINT_KEYS = ("name", "type", "a", "alpha", "d", "theta", "range", "max_velocity", "max_acceleration", "max_jerk", "home")
_LINK_KEYS = ("name", "shape", "radius", "from", "to", "frame", "xyz", "rpy", "size")


def _joint(t: _Table, scale: float) -> Joint:
    kind = JointType[t.string("type", choices=("revolute", "prismatic")).upper()]
    unit = scale if kind == JointType.REVOLUTE else 1.0  # prismatic values are metres
    lo, hi = t.vector("range", 2)
    if lo >= hi:
        raise t.error("range", f"lower limit {lo} must be below upper limit {hi}")
    home = t.number("home", 0.0)
    if not lo <= home <= hi:
        raise t.error("home", f"home {home} lies outside the range [{lo}, {hi}]")
    return Joint(
        name=t.string("name"),
        type=kind,
        a=t.number("a"),
        alpha=t.number("alpha") * scale,
        d=t.number("d"),
        theta=t.number("theta", 0.0) * scale,
        lower=lo * unit,
        upper=hi * unit,
        max_velocity=t.number("max_velocity", positive=True) * unit,
        max_acceleration=t.number("max_acceleration", positive=True) * unit,
        max_jerk=t.number("max_jerk", positive=True) * unit,
        home=home * unit,
    )


def _frame(t: _Table, key: str, n_frames: int) -> int:
    frame = t.integer(key)
    if not 0 <= frame <= n_frames:
        raise t.error(key, f"frame {frame} does not exist (frames are 0..{n_frames})")
    return frame


def _link(t: _Table, scale: float, n_joints: int) -> ShapeSpec:
    name = t.string("name")
    if "/" in name:
        raise t.error("name", f"'/' is reserved for instance prefixes, got {name!r}")
    kind = ShapeKind[t.string("shape", choices=("capsule", "box", "sphere")).upper()]
    if kind == ShapeKind.CAPSULE:
        ends = []
        for key in ("from", "to"):
            end = t.table(key, ("frame", "xyz"))
            ends.append((_frame(end, "frame", n_joints), end.vector("xyz", 3, (0.0, 0.0, 0.0))))
        return ShapeSpec(
            name=name, kind=kind, frame=ends[0][0], xyz=ends[0][1], frame_b=ends[1][0], xyz_b=ends[1][1],
            radius=t.number("radius", positive=True),
        )  # fmt: skip
    frame = _frame(t, "frame", n_joints)
    if kind == ShapeKind.SPHERE:
        return ShapeSpec(name=name, kind=kind, frame=frame, xyz=t.vector("xyz", 3, (0.0, 0.0, 0.0)),
                         frame_b=frame, radius=t.number("radius", positive=True))  # fmt: skip
    pose = _pose(t, scale)
    half = tuple(0.5 * v for v in t.vector("size", 3, positive=True))
    return ShapeSpec(name=name, kind=kind, frame=frame, xyz=pose.xyz, frame_b=frame, rotation=pose.rotation,
                     half_extents=half)  # fmt: skip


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
    top = _Table(_read_toml(Path(path)), "", path, ("angle_unit", "robot", "joints", "flange", "links", "collision"))
    scale = _angle_scale(top)
    head = top.table("robot", ("name", "maker", "convention", "source", "notes"))
    convention = Convention[head.string("convention", choices=("standard", "modified")).upper()]
    joints = tuple(_joint(t, scale) for t in top.tables("joints", _JOINT_KEYS))
    if not joints:
        raise top.error("joints", "a robot needs at least one joint")
    _unique([j.name for j in joints], top, "joints")
    links = tuple(_link(t, scale, len(joints)) for t in top.tables("links", _LINK_KEYS))
    if not links:
        raise top.error("links", "a robot needs at least one link shape")
    link_names = [link.name for link in links]
    _unique(link_names, top, "links")
    flange = top.table("flange", ("frame", "xyz", "rpy", "links"))
    flange_links = flange.strings("links", ())
    collision = top.table("collision", ("allow",), {})
    allow = collision.name_pairs("allow")
    for name in flange_links + tuple(n for p in allow for n in p):
        if name not in link_names:
            raise ModelError(f"unknown link {name!r}; links: {', '.join(link_names)}", file=path,
                             field="flange.links" if name in flange_links else "collision.allow")  # fmt: skip
    return Robot(
        id=robot_id,
        name=head.string("name"),
        maker=head.string("maker", ""),
        convention=convention,
        source=head.string("source", ""),
        joints=joints,
        links=links,
        flange_frame=_frame(flange, "frame", len(joints)),
        flange=_pose(flange, scale),
        flange_links=flange_links,
        allow=allow,
        file=path,
    )


def _unique(names: list[str], top: _Table, key: str) -> None:
    seen = set()
    for i, n in enumerate(names):
        if n in seen:
            raise ModelError(f"duplicate name {n!r}", file=top.file, field=f"{key}[{i}].name")
        seen.add(n)


_LOAD_KEYS = ("name", "robot", "shape", "radius", "size", "xyz", "rpy")


def _load(t: _Table, scale: float, robot_names: tuple[str, ...]) -> Load:
    name = t.string("name", "load")
    if "/" in name:
        raise t.error("name", f"'/' is reserved for instance prefixes, got {name!r}")
    robot = t.string("robot", robot_names[0] if len(robot_names) == 1 else _MISSING)
    if robot not in robot_names:
        raise t.error("robot", f"unknown robot {robot!r}; robots: {', '.join(robot_names)}")
    kind = ShapeKind[t.string("shape", choices=("box", "sphere")).upper()]
    pose = _pose(t, scale)
    if kind == ShapeKind.SPHERE:
        if "size" in t.data:
            raise t.error("size", "a sphere load takes `radius`, not `size`")
        return Load(name=name, robot=robot, kind=kind, offset=pose, radius=t.number("radius", positive=True))
    if "radius" in t.data:
        raise t.error("radius", "a box load takes `size`, not `radius`")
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


def load_cell(name_or_path: str | Path) -> Cell:
    """Load and compile a cell by built-in id (`"dual-ur5"`) or from a `.toml` path. The cell's
    id is its `[cell] name` (default: the file name without `.toml`), a valid `CELL_ID`."""
    _, path = _resolve(name_or_path, "cell", robot_files.cell_file)
    path = path.resolve() if path.exists() else path
    mtime = path.stat().st_mtime_ns if path.exists() else 0
    return _load_cell_file(str(path), mtime)


def _cell_id(head: _Table, path: str) -> str:
    stem = Path(path).stem
    cell_id = head.string("name", stem)
    if CELL_ID.fullmatch(cell_id) and cell_id not in RESERVED_CELL_IDS:
        return cell_id
    given = "" if "name" in head.data else f" (no name given: the file name {stem!r})"
    rule = "up to 64 letters, digits, '-', '_' and '.', not starting with '-' or '.'"
    if cell_id in RESERVED_CELL_IDS:
        rule = f"{cell_id!r} is reserved"
    raise head.error("name", f"{cell_id!r}{given} is not a valid cell id ({rule}); the id names the cell in every "
                             "command and service key (beatguard/<cell>/<op>)")  # fmt: skip


@lru_cache(maxsize=64)
def _load_cell_file(path: str, _mtime: int) -> Cell:
    top = _Table(_read_toml(Path(path)), "", path,
                 ("angle_unit", "cell", "platform", "robots", "loads", "obstacles", "collision", "poses"))  # fmt: skip
    scale = _angle_scale(top)
    head = top.table("cell", ("name", "description", "margin", "beat"))
    cell_id = _cell_id(head, path)
    instances = []
    for t in top.tables("robots", ("name", "model", "xyz", "rpy")):
        name = t.string("name")
        if "/" in name or name in ("obstacle", "platform"):
            raise t.error("name", f"reserved or invalid instance name {name!r}")
        try:
            robot = load_robot_for_cell(t.string("model"), Path(path).parent)
        except UnknownName as exc:
            raise t.error("model", str(exc)) from None
        instances.append(RobotInstance(name=name, robot=robot, base=_pose(t, scale)))
    if not instances:
        raise top.error("robots", "a cell needs at least one robot")
    _unique([r.name for r in instances], top, "robots")
    names = tuple(r.name for r in instances)
    loads = tuple(_load(t, scale, names) for t in top.tables("loads", _LOAD_KEYS, []))
    _check_load_names(loads, "loads", path)

    obstacles = []
    for t in top.tables("obstacles", ("name", "shape", "xyz", "rpy", "size", "radius"), []):
        kind = ShapeKind[t.string("shape", choices=("box", "sphere")).upper()]
        pose = _pose(t, scale)
        if kind == ShapeKind.BOX:
            spec = ShapeSpec(name=t.string("name"), kind=kind, xyz=pose.xyz, rotation=pose.rotation,
                             half_extents=tuple(0.5 * v for v in t.vector("size", 3, positive=True)))  # fmt: skip
        else:
            spec = ShapeSpec(name=t.string("name"), kind=kind, xyz=pose.xyz, radius=t.number("radius", positive=True))
        obstacles.append(spec)
    _unique([o.name for o in obstacles], top, "obstacles")

    plat = top.table("platform", ("enabled", "point", "normal", "ignore"), {})
    platform = None
    if plat.boolean("enabled", True):
        normal = np.asarray(plat.vector("normal", 3, (0.0, 0.0, 1.0)))
        if np.linalg.norm(normal) < 1e-9:
            raise plat.error("normal", "the normal must not be zero")
        platform = ShapeSpec(name="platform", kind=ShapeKind.PLANE, xyz=plat.vector("point", 3, (0.0, 0.0, 0.0)),
                             normal=tuple(normal / np.linalg.norm(normal)), rotation=IDENTITY3)  # fmt: skip
    collision = top.table("collision", ("allow", "check"), {})
    margin = head.number("margin", 0.01, nonnegative=True)
    beat = head.number("beat", 0.004, positive=True)
    cell = Cell(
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
    )
    return compile_cell(replace(cell, poses=_poses(top, cell, scale)))


def _poses(top: _Table, cell: Cell, scale: float) -> tuple[tuple[str, tuple[float, ...]], ...]:
    table = top.get("poses", {})
    if not isinstance(table, dict):
        raise top.error("poses", "expected a table of named states")
    revolute = [j.type == JointType.REVOLUTE for j in cell.joints]
    out = []
    for name in table:
        if name == "home":
            raise top.error("poses.home", "`home` comes from the robot files and cannot be redefined")
        t = _Table(table, "poses", top.file, tuple(table))
        vec = t.vector(name, cell.n_joints)
        out.append((name, tuple(v * scale if rev else v for v, rev in zip(vec, revolute))))
    return tuple(out)


def load_robot_for_cell(model: str, cell_dir: Path) -> Robot:
    """A cell's `model` is a built-in robot id or a path relative to the cell file."""
    robot_id, path = _resolve(model, "robot", robot_files.robot_file, base_dir=cell_dir)
    return _load_robot_file(robot_id, str(path))
