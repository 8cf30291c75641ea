"""MoveIt planning scenes into cell obstacles: `beatguard import scene`.

Reads the world collision objects of a `moveit_msgs/PlanningScene` (or of a bare
`moveit_msgs/PlanningSceneWorld`, or a list of `moveit_msgs/CollisionObject`) written as YAML
or JSON, the way `rostopic echo`, `ros2 topic echo`, MoveIt's scene tools and planning benchmarks
store them, and gives each solid as an `[[obstacles]]` entry of a cell (docs/ROBOT_FORMAT.md):

- each object's pose (`CollisionObject.pose`, identity when absent) is composed with each
  primitive's pose (`primitive_poses[i]`) and each mesh's pose (`mesh_poses[i]`), and placed in
  the world through `header.frame_id`: the scene's world frame itself (`world_frame`, "world"
  by default; an empty frame id is the world too) or a frame `fixed_frame_transforms` places,
  transform by transform, in the world;
- BOX (`dimensions` [x, y, z], full edge lengths) -> box; SPHERE ([radius]) -> sphere; CYLINDER
  ([height, radius], axis along its own z, centred) -> cylinder; CONE ([height, radius], apex
  up +z, centred on its bounding box) -> the hull of its apex and a polygon circumscribed about
  its base circle (`CONE_SIDES` sides, so the polytope covers the cone); PRISM ([height] and a
  polygon in its xy plane, centred in z) -> the hull of its two end polygons; a mesh (inline
  `vertices`, or a mesh file named by `resource` with an optional `scale`) -> the hull of its
  vertices, simplified outward to at most `max_vertices` vertices as `beatguard import mesh --as
  hull` does (every vertex inside). Lengths in m, quaternions [x, y, z, w].
- Names are the objects' ids; an object of several solids gives `<id>.<i>` (i from 0, in the
  order primitives, then meshes). An id that is not a beatguard name (docs/ROBOT_FORMAT.md
  "Names") has its other characters replaced by '_' and is reported.

What a cell cannot take is reported, never dropped silently (`SceneImport.skipped`): planes
(half-spaces of infinite extent: give the cell's `[platform]` instead), octomaps, objects
attached to the robot (give them as loads), objects REMOVEd by the scene, meshes whose vertices
span no volume, frames the scene does not place in the world. Malformed input (a missing or
non-finite number, a size not > 0, an unknown primitive type) is refused
with BadInput naming the field, e.g. `world.collision_objects[2].primitives[0].dimensions[1]`; an
all-zero orientation is the identity, as in MoveIt (noted).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from beatguard.errors import BadInput
from beatguard.loading import NAME, name_problem
from beatguard.transforms import quaternion_to_rotation, rotation_to_quaternion

__all__ = ["CONE_SIDES", "SceneImport", "import_scene", "read_scene", "scene_obstacles"]

CONE_SIDES = 16  # sides of the polygon circumscribed about a cone's base circle (radius x 1.0196)

# shape_msgs/SolidPrimitive type codes
_PRIMITIVES = {1: "box", 2: "sphere", 3: "cylinder", 4: "cone", 5: "prism"}
_DIMENSIONS = {"box": 3, "sphere": 1, "cylinder": 2, "cone": 2, "prism": 1}
# moveit_msgs/CollisionObject operations
_OPERATIONS = {0: "add", 1: "remove", 2: "append", 3: "move"}


@dataclass
class SceneImport:
    """The obstacles of a scene (cell-file form: dicts of `name`, `shape` and its keys, lengths
    in m, quaternions [x, y, z, w]), what was not taken (`skipped`, one line each: what and
    why) and the renames (`notes`)."""

    obstacles: list[dict] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def read_scene(path: str | Path) -> Any:
    """The data of a scene file: JSON (a file whose first non-blank character is `{` or `[`) or
    YAML (PyYAML, `import` extra). Raises BadInput (field "scene") on a file that cannot be read
    or parsed."""
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise BadInput(f"scene: cannot read {path}: {exc.strerror}", field="scene") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise BadInput(f"scene: {path} is not UTF-8 text (byte {exc.start})", field="scene") from None
    if text.lstrip()[:1] in ("{", "["):
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            raise BadInput(f"scene: {path}: not JSON: {exc.msg} at line {exc.lineno} column {exc.colno}", field="scene") from None
    try:
        import yaml
    except ImportError:
        raise BadInput(
            "scene: a YAML scene needs PyYAML (install the import extra: pip install 'beatguard[import]')", field="scene"
        ) from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        at = f" at line {where.line + 1} column {where.column + 1}" if where is not None else ""
        raise BadInput(f"scene: {path}: not YAML{at}: {getattr(exc, 'problem', None) or exc}", field="scene") from None


def import_scene(
    path: str | Path, *, world_frame: str = "world", max_vertices: int = 32, packages: dict[str, str] | None = None
) -> SceneImport:
    """`scene_obstacles` of a scene file; mesh files named by `resource` are looked for relative
    to the scene file's folder (`package://NAME/...` in `packages[NAME]`)."""
    return scene_obstacles(
        read_scene(path), world_frame=world_frame, max_vertices=max_vertices, folder=Path(path).parent, packages=packages
    )


def scene_obstacles(
    scene: Any,
    *,
    world_frame: str = "world",
    max_vertices: int = 32,
    folder: Path | None = None,
    packages: dict[str, str] | None = None,
) -> SceneImport:
    """The obstacles of a planning scene's world (see the module docstring). `scene` is a
    PlanningScene (a mapping with `world`), a PlanningSceneWorld (with `collision_objects`) or a
    list of CollisionObjects."""
    from .mesh import HULL_MAX_VERTICES

    if not 4 <= max_vertices <= HULL_MAX_VERTICES:
        raise BadInput(f"--max-vertices: expected 4..{HULL_MAX_VERTICES}, got {max_vertices}", field="max-vertices")
    out = SceneImport()
    world, where = _world_of(scene)
    frames = _Frames(scene if isinstance(scene, dict) else {}, _frame_name(world_frame))
    out.notes += frames.notes
    objects = _field(world, "collision_objects", where, list, [])
    for i, obj in enumerate(objects):
        _object(out, obj, f"{where}collision_objects[{i}]", frames, max_vertices, folder, packages or {})
    _report_the_rest(out, scene, world, where)
    _unique_names(out)
    return out


# ----------------------------------------------------------------------------------------------


def _world_of(scene: Any) -> tuple[dict, str]:
    if isinstance(scene, list):
        return {"collision_objects": scene}, ""
    if not isinstance(scene, dict):
        raise BadInput(
            f"scene: expected a PlanningScene, a PlanningSceneWorld or a list of CollisionObjects, got {type(scene).__name__}",
            field="scene",
        )
    if "world" in scene:
        world = scene["world"]
        if world is None:
            return {}, "world."
        if not isinstance(world, dict):
            raise BadInput(f"world: expected a mapping, got {type(world).__name__}", field="world")
        return world, "world."
    if "collision_objects" in scene or "octomap" in scene:
        return scene, ""
    raise BadInput(
        "scene: no `world` (PlanningScene) and no `collision_objects` (PlanningSceneWorld): nothing to import", field="scene"
    )


def _field(table: dict, key: str, where: str, kind: type, default: Any = None) -> Any:
    value = table.get(key, default)
    if value is None:
        value = default
    if not isinstance(value, kind):
        raise BadInput(
            f"{where}{key}: expected a {_KIND_NAMES.get(kind, kind.__name__)}, got {type(value).__name__}", field=f"{where}{key}"
        )
    return value


_KIND_NAMES = {list: "list", dict: "mapping", str: "string"}


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise BadInput(f"{where}: expected a number, got {value!r}", field=where)
    x = float(value)
    if not math.isfinite(x):
        raise BadInput(f"{where}: expected a finite number, got {value!r}", field=where)
    return x


def _xyz(table: Any, where: str, keys=("x", "y", "z"), default: float | None = 0.0) -> np.ndarray:
    if table is None and default is not None:
        return np.full(len(keys), default)
    if not isinstance(table, dict):
        raise BadInput(f"{where}: expected a mapping of {', '.join(keys)}, got {type(table).__name__}", field=where)
    out = []
    for k in keys:
        if k not in table or table[k] is None:
            if default is None:
                raise BadInput(f"{where}.{k}: missing", field=f"{where}.{k}")
            out.append(default)
        else:
            out.append(_number(table[k], f"{where}.{k}"))
    return np.array(out)


def _pose(
    table: Any, where: str, notes: list[str], *, translation: str = "position", rotation: str = "orientation"
) -> np.ndarray:
    """The (4, 4) transform of a geometry_msgs Pose (or Transform, with other keys)."""
    out = np.eye(4)
    if table is None:
        return out
    if not isinstance(table, dict):
        raise BadInput(f"{where}: expected a pose ({translation}, {rotation}), got {type(table).__name__}", field=where)
    out[:3, 3] = _xyz(table.get(translation), f"{where}.{translation}")
    if table.get(rotation) is not None:
        q = _xyz(table[rotation], f"{where}.{rotation}", ("x", "y", "z", "w"), default=0.0)
        n = float(np.linalg.norm(q))
        if n == 0.0:  # MoveIt takes an all-zero quaternion as the identity, with a warning
            notes.append(f"{where}.{rotation}: all zero, taken as the identity (as MoveIt does)")
        else:
            out[:3, :3] = quaternion_to_rotation(q)
    return out


def _frame_name(name: Any) -> str:
    return name.strip().lstrip("/") if isinstance(name, str) else ""


class _Frames:
    """Frame ids to world transforms: the world frame, and the frames `fixed_frame_transforms`
    place (each a parent `header.frame_id`, a `child_frame_id` and a `transform`)."""

    def __init__(self, scene: dict, world: str) -> None:
        self.world = world
        self.notes: list[str] = []
        self.parent: dict[str, tuple[str, np.ndarray]] = {}
        for i, t in enumerate(_field(scene, "fixed_frame_transforms", "", list, [])):
            where = f"fixed_frame_transforms[{i}]"
            if not isinstance(t, dict):
                raise BadInput(f"{where}: expected a TransformStamped mapping", field=where)
            child = _frame_name(t.get("child_frame_id"))
            parent = _frame_name((t.get("header") or {}).get("frame_id") if isinstance(t.get("header"), dict) else None)
            transform = _pose(
                t.get("transform"), f"{where}.transform", self.notes, translation="translation", rotation="rotation"
            )
            if child and child != world:
                self.parent[child] = (parent or world, transform)

    def to_world(self, frame: str) -> np.ndarray | None:
        """The transform of `frame` in the world, or None when the scene does not place it."""
        out, seen = np.eye(4), set()
        while frame and frame != self.world:
            if frame in seen or frame not in self.parent:
                return None
            seen.add(frame)
            frame, t = self.parent[frame]
            out = t @ out
        return out


def _object(
    out: SceneImport, obj: Any, where: str, frames: _Frames, max_vertices: int, folder: Path | None, packages: dict[str, str]
) -> None:
    if not isinstance(obj, dict):
        raise BadInput(f"{where}: expected a CollisionObject mapping, got {type(obj).__name__}", field=where)
    ident = obj.get("id")
    if not isinstance(ident, str) or not ident.strip():
        raise BadInput(f"{where}.id: expected the object's id (a string)", field=f"{where}.id")
    label = f"object {ident!r} ({where})"
    operation = obj.get("operation", 0)
    op = _OPERATIONS.get(operation, operation.lower() if isinstance(operation, str) else None)
    if op not in ("add", "append", "remove", "move"):
        raise BadInput(
            f"{where}.operation: expected ADD (0), REMOVE (1), APPEND (2) or MOVE (3), got {operation!r}",
            field=f"{where}.operation",
        )
    if op == "remove":
        out.skipped.append(f"{label}: operation REMOVE: nothing to add")
        return
    header = obj.get("header")
    frame = _frame_name(header.get("frame_id")) if isinstance(header, dict) else ""
    placed = frames.to_world(frame)
    if placed is None:
        out.skipped.append(
            f"{label}: frame {frame!r} is neither the world frame {frames.world!r} nor placed in it by "
            "fixed_frame_transforms (name the scene's world frame with --world-frame)"
        )
        return
    base = placed @ _pose(obj.get("pose"), f"{where}.pose", out.notes)
    solids: list[dict] = []
    primitives = _field(obj, "primitives", f"{where}.", list, [])
    poses = _field(obj, "primitive_poses", f"{where}.", list, [])
    if len(poses) != len(primitives):
        raise BadInput(
            f"{where}.primitive_poses: {len(poses)} poses for {len(primitives)} primitives", field=f"{where}.primitive_poses"
        )
    for k, (prim, pose) in enumerate(zip(primitives, poses, strict=True)):
        t = base @ _pose(pose, f"{where}.primitive_poses[{k}]", out.notes)
        solids.append(_primitive(prim, t, f"{where}.primitives[{k}]"))
    meshes = _field(obj, "meshes", f"{where}.", list, [])
    mesh_poses = _field(obj, "mesh_poses", f"{where}.", list, [])
    if len(mesh_poses) != len(meshes):
        raise BadInput(f"{where}.mesh_poses: {len(mesh_poses)} poses for {len(meshes)} meshes", field=f"{where}.mesh_poses")
    for k, (mesh, pose) in enumerate(zip(meshes, mesh_poses, strict=True)):
        t = base @ _pose(pose, f"{where}.mesh_poses[{k}]", out.notes)
        solid = _mesh(mesh, t, f"{where}.meshes[{k}]", max_vertices, folder, packages)
        if isinstance(solid, str):
            out.skipped.append(f"{label}: meshes[{k}]: {solid}")
        else:
            solids.append(solid)
    planes = _field(obj, "planes", f"{where}.", list, [])
    if planes:
        out.skipped.append(
            f"{label}: {len(planes)} plane(s): a plane is a half-space of infinite extent; give it as the "
            "cell's [platform] (point, normal)"
        )
    if not solids:
        if not planes and op != "move":
            out.skipped.append(f"{label}: no primitives and no meshes")
        elif op == "move":
            out.skipped.append(f"{label}: operation MOVE without geometry: moves an object this scene does not hold")
        return
    name = _name(ident, out.notes, where)
    for k, solid in enumerate(solids):
        out.obstacles.append({"name": name if len(solids) == 1 else f"{name}.{k}", **solid})


def _primitive(prim: Any, t: np.ndarray, where: str) -> dict:
    if not isinstance(prim, dict):
        raise BadInput(f"{where}: expected a SolidPrimitive mapping, got {type(prim).__name__}", field=where)
    code = prim.get("type")
    kind = _PRIMITIVES.get(code) if isinstance(code, int) and not isinstance(code, bool) else None
    if isinstance(code, str) and code.strip().lower() in _DIMENSIONS:
        kind = code.strip().lower()
    if kind is None:
        raise BadInput(
            f"{where}.type: expected BOX (1), SPHERE (2), CYLINDER (3), CONE (4) or PRISM (5), got {code!r}",
            field=f"{where}.type",
        )
    dims = _field(prim, "dimensions", f"{where}.", list)
    if len(dims) < _DIMENSIONS[kind]:
        raise BadInput(
            f"{where}.dimensions: a {kind} takes {_DIMENSIONS[kind]} dimension(s), got {len(dims)}", field=f"{where}.dimensions"
        )
    d = [_number(v, f"{where}.dimensions[{i}]") for i, v in enumerate(dims[: _DIMENSIONS[kind]])]
    for i, v in enumerate(d):
        if not v > 0.0:
            raise BadInput(f"{where}.dimensions[{i}]: expected a length > 0 m, got {v!r}", field=f"{where}.dimensions[{i}]")
    centre, rotation = t[:3, 3], t[:3, :3]
    if kind == "box":
        return {"shape": "box", "xyz": _vec(centre), "quat": _quat(rotation), "size": d}
    if kind == "sphere":
        return {"shape": "sphere", "xyz": _vec(centre), "radius": d[0]}
    if kind == "cylinder":
        half = rotation[:, 2] * (d[0] / 2.0)
        return {"shape": "cylinder", "from": _vec(centre - half), "to": _vec(centre + half), "radius": d[1]}
    if kind == "cone":
        h, r = d
        rim = r / math.cos(math.pi / CONE_SIDES)
        a = 2.0 * math.pi * np.arange(CONE_SIDES) / CONE_SIDES
        points = np.vstack(
            [np.column_stack([rim * np.cos(a), rim * np.sin(a), np.full(CONE_SIDES, -h / 2)]), [[0.0, 0.0, h / 2]]]
        )
        return _hull(points, t)
    polygon = prim.get("polygon")
    vertices = _field(polygon if isinstance(polygon, dict) else {}, "points", f"{where}.polygon.", list, [])
    if len(vertices) < 3:
        raise BadInput(
            f"{where}.polygon.points: a prism takes 3 or more points, got {len(vertices)}", field=f"{where}.polygon.points"
        )
    xy = np.array([_xyz(p, f"{where}.polygon.points[{i}]", ("x", "y"), default=None) for i, p in enumerate(vertices)])
    h = d[0]
    points = np.vstack([np.column_stack([xy, np.full(len(xy), -h / 2)]), np.column_stack([xy, np.full(len(xy), h / 2)])])
    solid = _hull_of(points, t, 64)
    if isinstance(solid, str):
        raise BadInput(f"{where}.polygon.points: {solid}", field=f"{where}.polygon.points")
    return solid


def _quat(rotation: np.ndarray) -> list[float]:
    return [float(v) for v in rotation_to_quaternion(rotation)]


def _vec(v) -> list[float]:
    return [float(x) for x in v]


def _hull(points: np.ndarray, t: np.ndarray) -> dict:
    """A hull obstacle of `points` (K <= 64, in the solid's frame) placed by `t`."""
    return {"shape": "hull", "xyz": _vec(t[:3, 3]), "quat": _quat(t[:3, :3]), "points": [_vec(p) for p in points]}


def _hull_of(vertices: np.ndarray, t: np.ndarray, max_vertices: int) -> dict | str:
    """A hull obstacle holding every point of `vertices` (in the solid's frame), or why not."""
    from .mesh import hull_points

    try:
        points, _, _ = hull_points(vertices, max_vertices)
    except Exception as exc:  # scipy's QhullError (flat or degenerate input), or a point left out
        return f"its {len(vertices)} vertices span no volume: {str(exc).splitlines()[0]}"
    return _hull(points, t)


def _mesh(mesh: Any, t: np.ndarray, where: str, max_vertices: int, folder: Path | None, packages: dict[str, str]) -> dict | str:
    if not isinstance(mesh, dict):
        raise BadInput(f"{where}: expected a Mesh mapping, got {type(mesh).__name__}", field=where)
    if mesh.get("resource"):
        from .mesh import load_vertices

        path = _resource(mesh["resource"], f"{where}.resource", folder, packages)
        scale = mesh.get("scale", mesh.get("dimensions"))
        factors = np.ones(3)
        if scale is not None:
            if isinstance(scale, dict):
                factors = _xyz(scale, f"{where}.scale", default=None)
            elif isinstance(scale, list) and len(scale) == 3:
                factors = np.array([_number(v, f"{where}.scale[{i}]") for i, v in enumerate(scale)])
            else:
                raise BadInput(f"{where}.scale: expected [sx, sy, sz] or {{x, y, z}}, got {scale!r}", field=f"{where}.scale")
            if not (factors > 0).all():
                raise BadInput(f"{where}.scale: expected factors > 0, got {list(factors)}", field=f"{where}.scale")
        vertices = load_vertices(path, 1.0, label=where) * factors
    else:
        listed = _field(mesh, "vertices", f"{where}.", list, [])
        if not listed:
            raise BadInput(f"{where}.vertices: a mesh needs vertices (or a `resource` file)", field=f"{where}.vertices")
        vertices = np.array([_xyz(p, f"{where}.vertices[{i}]", default=None) for i, p in enumerate(listed)])
    if len(vertices) < 4:
        return f"{len(vertices)} vertices span no volume"
    return _hull_of(vertices, t, max_vertices)


def _resource(uri: Any, where: str, folder: Path | None, packages: dict[str, str]) -> Path:
    if not isinstance(uri, str):
        raise BadInput(f"{where}: expected a file name or URI, got {uri!r}", field=where)
    if uri.startswith("package://"):
        package, _, rest = uri[len("package://") :].partition("/")
        if package not in packages:
            raise BadInput(f"{where}: {uri}: package {package!r} unknown: give --package {package}=DIR", field=where)
        return Path(packages[package]) / rest
    if uri.startswith("file://"):
        return Path(uri[len("file://") :])
    path = Path(uri)
    return path if path.is_absolute() or folder is None else folder / path


def _name(ident: str, notes: list[str], where: str) -> str:
    name = ident.strip()
    if name_problem(name) is None:
        return name
    fixed = re.sub(r"[^A-Za-z0-9_.\-]", "_", name)[:60].lstrip("-.") or "object"
    if not NAME.fullmatch(fixed):
        fixed = "object_" + fixed
    notes.append(f"{where}.id: {ident!r} is not a beatguard name: called {fixed!r}")
    return fixed


def _unique_names(out: SceneImport) -> None:
    seen: dict[str, int] = {}
    for obstacle in out.obstacles:
        name = obstacle["name"]
        if name in seen:
            seen[name] += 1
            while f"{name}_{seen[name]}" in seen:
                seen[name] += 1
            new = f"{name}_{seen[name]}"
            out.notes.append(f"two objects are called {name!r}: the second is called {new!r}")
            obstacle["name"] = new
        seen.setdefault(obstacle["name"], 1)


def _report_the_rest(out: SceneImport, scene: Any, world: dict, where: str) -> None:
    octomap = world.get("octomap")
    if isinstance(octomap, dict):
        tree = octomap.get("octomap") if isinstance(octomap.get("octomap"), dict) else octomap
        data = tree.get("data") if isinstance(tree, dict) else None
        if data:
            out.skipped.append(
                f"{where}octomap: {len(data)} bytes of octree: beatguard takes solids only (fit a "
                "mesh of the measured points with `beatguard import mesh`)"
            )
    if isinstance(scene, dict):
        state = scene.get("robot_state")
        attached = state.get("attached_collision_objects") if isinstance(state, dict) else None
        for i, a in enumerate(attached or []):
            ident = (a.get("object") or {}).get("id") if isinstance(a, dict) and isinstance(a.get("object"), dict) else None
            link = a.get("link_name") if isinstance(a, dict) else None
            out.skipped.append(
                f"robot_state.attached_collision_objects[{i}] ({ident!r} on link {link!r}): an object "
                "carried by the robot: give it as a load ([[loads]])"
            )
