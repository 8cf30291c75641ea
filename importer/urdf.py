"""`beatguard import urdf`: a URDF (+ SRDF) as a robot file in the URDF joint form
(docs/ROBOT_FORMAT.md), auditable and editable.

- Frames are the URDF's link names; joints keep their names, types, origins, axes and mimic
  relations, written parents first (a tree in topological order).
- Limits: the URDF's `<limit lower upper velocity>`; effort is ignored. URDF has no
  acceleration or jerk limits: they are written as documented defaults, flagged `# default`:
  max_acceleration = `ACCELERATION_PER_VELOCITY` x max_velocity (per s), max_jerk =
  `JERK_PER_ACCELERATION` x max_acceleration (per s) (as the built-in robots' defaults). A
  continuous joint gets no range (the robot file's default: one turn each way).
- Shapes: up to `max_shapes` per link with collision geometry, fitted by
  `beatguard.importer.union.fit_union` (the link's meshes cut into pieces, each covered by the
  smallest capsule, box, sphere or cylinder; URDF primitives kept exactly) and verified
  independently (every vertex, dense surface samples and edge midpoints inside a shape; a
  failure is a BadInput naming the link). `max_shapes` = 1 is the one-shape fit of
  `beatguard.importer.mesh.fit_link` (a covering capsule; a lone box or sphere kept exactly).
  `shapes[link]` gives a link one shape of that kind instead (`fit_link`, as before). The fit
  table goes into the file's comments.
  A link with one shape is written flat (`shape = ...` on its `[[links]]` entry), one with
  several as `[[links.shapes]]` tables. The `[robot]` table says `geometry = "covering"`.
  Each link entry records in `covers` the meshes and primitives its shape was fitted to (in the
  link frame; a mesh path relative to the robot file when it lies under the file's folder;
  with the mesh file's SHA-256).
- Collision matrix: links joined by a joint are never checked (the robot file's rule); the
  SRDF's `<disable_collisions link1 link2 reason>` become `[collision] allow`, the reason in a
  comment.
- `package://NAME/rest`: `packages[NAME]/rest` when NAME is mapped (packages whose names do not
  match their folders), else `DIR/NAME/rest` for the first `package_dirs` DIR that has it;
  other relative names are relative to the URDF's folder.
- `.xacro` files are expanded by the `xacro` package first (`urdf_source`), when it is installed.
Bad input (unreadable XML, an unsupported joint type, a loop, a link without a parent, a
non-finite number, a missing mesh) is a BadInput naming the element.
"""

from __future__ import annotations

import hashlib
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from beatguard.errors import BadInput
from beatguard.transforms import rotation_to_rpy

from .mesh import elements_of_urdf_link, link_entry, sha256_of
from .union import DEFAULT_MAX_SHAPES, UnionFit, fit_links, union_table

ACCELERATION_PER_VELOCITY = 4.0  # default max_acceleration = 4 x max_velocity per s
JERK_PER_ACCELERATION = 10.0  # default max_jerk = 10 x max_acceleration per s
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")


@dataclass(frozen=True)
class Imported:
    """What `import_urdf` made: the robot file's text, and the union fit of each link with shapes."""

    text: str
    fits: tuple[tuple[str, UnionFit], ...]
    root: str
    flange: str
    max_shapes: int = DEFAULT_MAX_SHAPES

    @property
    def n_shapes(self) -> int:
        return sum(len(u.shapes) for _, u in self.fits)

    def table(self) -> str:
        return union_table(list(self.fits))


def _error(message: str, field: str = "urdf") -> BadInput:
    return BadInput(message, field=field)


def _finite(values, what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64)
    if not np.isfinite(arr).all():
        raise _error(f"{what}: expected finite numbers, got {arr.tolist()}")
    return arr


def _resolver(urdf: Path, package_dirs: tuple[Path, ...], packages: dict[str, Path]):
    def resolve(filename: str) -> str:
        if filename.startswith("package://"):
            name, _, rest = filename[len("package://") :].partition("/")
            if name in packages:
                return str(Path(packages[name]) / rest)
            for d in package_dirs:
                candidate = Path(d) / name / rest
                if candidate.exists():
                    return str(candidate)
            where = ", ".join(str(d) for d in package_dirs) or "no --package-dir given"
            raise _error(f"mesh {filename!r}: package {name!r} not found (looked in: {where}; map a package to its "
                         "folder with --package NAME=DIR)", field="package")  # fmt: skip
        if filename.startswith("file://"):
            return filename[len("file://") :]
        path = Path(filename)
        return str(path if path.is_absolute() else urdf.parent / path)

    def checked(filename: str, label: str) -> str:
        path = resolve(filename)
        if not Path(path).is_file():
            raise _error(f"{label}: mesh file not found: {path} (from {filename!r})", field="mesh")
        return path

    return checked


def is_xacro(path: str | Path) -> bool:
    """Whether a robot description is a xacro file (`.xacro`, `.urdf.xacro`)."""
    return Path(path).suffix.lower() == ".xacro"


def urdf_source(path: str | Path) -> bytes:
    """The URDF XML of `path`: the file itself, or a `.xacro` file expanded by the `xacro`
    package (its macros, properties and includes; relative names stay relative to its folder).
    BadInput naming the file: unreadable, or xacro missing or failing."""
    path = Path(path)
    if not is_xacro(path):
        try:
            return path.read_bytes()
        except OSError as exc:
            raise _error(f"{path}: cannot read: {exc.strerror}") from None
    try:
        import xacro
    except ImportError:
        raise _error(f"{path}: a .xacro file needs the xacro package: pip install xacro", field="xacro") from None
    if not path.is_file():
        raise _error(f"{path}: cannot read: no such file")
    try:
        return xacro.process_file(str(path)).toprettyxml(indent="  ", encoding="utf-8")
    except Exception as exc:  # xacro reports its errors with assorted exceptions
        raise _error(f"{path}: xacro failed: {type(exc).__name__}: {exc}", field="xacro") from None


def collision_mesh_files(urdf: str | Path, source: bytes, *, package_dirs=(), packages: dict | None = None) -> list[str]:
    """The local paths of the collision meshes the URDF XML `source` (of the file `urdf`) names,
    resolved as `import_urdf` resolves them; BadInput for one that is missing."""
    try:
        root = ET.fromstring(source)
    except ET.ParseError as exc:
        raise _error(f"{urdf}: not valid XML: {exc}") from None
    resolve = _resolver(Path(urdf), tuple(Path(d) for d in package_dirs), {k: Path(v) for k, v in (packages or {}).items()})
    out = []
    for link in root.iter("link"):
        for k, collision in enumerate(link.findall("collision")):
            for mesh in collision.iter("mesh"):
                out.append(resolve(mesh.get("filename", ""), f"link {link.get('name')!r} collision {k}"))
    return out


def _parse(path: Path, source: bytes):
    import io

    import yourdfpy

    try:
        ET.fromstring(source)  # a clear message for XML that is not well formed
    except ET.ParseError as exc:
        raise _error(f"{path}: not valid XML: {exc}") from None
    try:
        return yourdfpy.URDF.load(io.BytesIO(source), build_scene_graph=False, build_collision_scene_graph=False,
                                  load_meshes=False, load_collision_meshes=False)  # fmt: skip
    except Exception as exc:  # yourdfpy reports malformed elements with assorted exceptions
        raise _error(f"{path}: not a URDF yourdfpy can read: {type(exc).__name__}: {exc}") from None


def _tree_order(robot) -> tuple[str, list]:
    """The root link and the joints, parents first (URDF order kept where it already is)."""
    links = [link.name for link in robot.links]
    known = set(links)
    parent_joint: dict[str, str] = {}
    for j in robot.joints:
        if j.type not in JOINT_TYPES:
            raise _error(f"joint {j.name!r}: type {j.type!r} is not supported (supported: {', '.join(JOINT_TYPES)})",
                         field="joint")  # fmt: skip
        for role, link in (("parent", j.parent), ("child", j.child)):
            if link not in known:
                raise _error(f"joint {j.name!r}: {role} link {link!r} is not a link of the URDF", field="joint")
        if j.child in parent_joint:
            raise _error(f"link {j.child!r} is the child of joints {parent_joint[j.child]!r} and {j.name!r}: a kinematic "
                         "loop (a URDF is a tree: one parent joint per link)", field="link")  # fmt: skip
        parent_joint[j.child] = j.name
    roots = [name for name in links if name not in parent_joint]
    if len(roots) > 1:
        raise _error(f"links {', '.join(map(repr, roots))} have no parent joint: a URDF is one tree with one root "
                     f"(link {roots[1]!r} has no parent)", field="link")  # fmt: skip
    if not roots:
        names = ", ".join(repr(j.name) for j in robot.joints)
        raise _error(f"joints {names} form a kinematic loop (every link has a parent joint: no root)", field="joint")
    placed, ordered, pending = {roots[0]}, [], list(robot.joints)
    while pending:
        ready = [j for j in pending if j.parent in placed]
        if not ready:
            names = ", ".join(repr(j.name) for j in pending)
            raise _error(f"joints {names} form a kinematic loop: they never reach the root {roots[0]!r}", field="joint")
        for j in ready:
            ordered.append(j)
            placed.add(j.child)
        pending = [j for j in pending if j.child not in placed]
    return roots[0], ordered


def _vector(values) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


def _string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _joint_entry(j) -> list[str]:
    origin = np.eye(4) if j.origin is None else _finite(j.origin, f"joint {j.name!r}: origin")
    lines = ["[[joints]]", f"name = {_string(j.name)}", f'type = "{j.type}"', f"parent = {_string(j.parent)}",
             f"child = {_string(j.child)}", f"xyz = {_vector(origin[:3, 3])}",
             f"rpy = {_vector(rotation_to_rpy(origin[:3, :3]))}"]  # fmt: skip
    if j.type == "fixed":
        return lines
    axis = _finite(j.axis if j.axis is not None else (1.0, 0.0, 0.0), f"joint {j.name!r}: axis")
    if np.linalg.norm(axis) < 1e-9:
        raise _error(f"joint {j.name!r}: axis: must not be zero", field="joint")
    lines.append(f"axis = {_vector(axis)}")
    if j.mimic is not None:
        multiplier = 1.0 if j.mimic.multiplier is None else float(j.mimic.multiplier)
        offset = 0.0 if j.mimic.offset is None else float(j.mimic.offset)
        _finite([multiplier, offset], f"joint {j.name!r}: mimic")
        lines.append(f"mimic = {{ joint = {_string(j.mimic.joint)}, multiplier = {multiplier!r}, offset = {offset!r} }}")
        return lines
    limit = j.limit
    velocity = None if limit is None else limit.velocity
    if velocity is None or not velocity > 0.0:
        raise _error(f"joint {j.name!r}: needs <limit velocity> > 0 (got {velocity!r})", field="joint")
    velocity = float(_finite(velocity, f"joint {j.name!r}: limit velocity"))
    home = 0.0
    if j.type == "continuous":
        lines.append("# continuous: no range in the URDF; the robot file's default, one turn each way")
    else:
        if limit.lower is None or limit.upper is None:
            raise _error(f"joint {j.name!r}: a {j.type} joint needs <limit lower upper>", field="joint")
        lo, hi = (float(v) for v in _finite([limit.lower, limit.upper], f"joint {j.name!r}: limit"))
        if not lo < hi:
            raise _error(f"joint {j.name!r}: limit lower {lo} must be below upper {hi}", field="joint")
        lines.append(f"range = {_vector([lo, hi])}")
        if not lo <= 0.0 <= hi:
            home = lo if abs(lo) < abs(hi) else hi
            lines.append(f"home = {home!r}  # 0 lies outside the range: the nearest limit")
    acceleration = ACCELERATION_PER_VELOCITY * velocity
    lines += [f"max_velocity = {velocity!r}", f"max_acceleration = {acceleration!r}  # default",
              f"max_jerk = {JERK_PER_ACCELERATION * acceleration!r}  # default"]  # fmt: skip
    return lines


def _srdf_pairs(path: Path) -> list[tuple[str, str, str]]:
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise _error(f"{path}: not valid XML: {exc}", field="srdf") from None
    except OSError as exc:
        raise _error(f"{path}: cannot read: {exc.strerror}", field="srdf") from None
    out = []
    for k, element in enumerate(root.iter("disable_collisions")):
        a, b = element.get("link1"), element.get("link2")
        if not a or not b:
            raise _error(f"{path}: disable_collisions[{k}]: needs link1 and link2", field="srdf")
        out.append((a, b, element.get("reason", "")))
    return out


def import_urdf(urdf: str | Path, *, srdf: str | Path | None = None, package_dirs=(), packages: dict | None = None,
                shapes: dict | None = None, flange: str | None = None, name: str | None = None,
                output: str | Path | None = None, max_shapes: int = DEFAULT_MAX_SHAPES,
                workers: int | None = 1) -> Imported:  # fmt: skip
    """The robot file (text) of a URDF; see the module docstring. `shapes`: link name -> "capsule",
    "box", "sphere" or "cylinder": that link gets one covering shape of that kind; `max_shapes`: at
    most this many shapes per link (1: one covering shape as before); `workers`: processes that
    fit links (default 1: this process; None: up to 2, see `union.fit_links`); `flange`: the link loads attach to
    (default: the child link of the last moving joint); `output`: where the file will be written
    (mesh paths under its folder are written relative to it; without it, absolute)."""
    urdf = Path(urdf)
    source = urdf_source(urdf)
    digest = hashlib.sha256(source).hexdigest()
    model = _parse(urdf, source)
    robot = model.robot
    root, joints = _tree_order(robot)
    link_names = [link.name for link in robot.links]
    shapes = dict(shapes or {})
    for link in shapes:
        if link not in link_names:
            raise _error(f"--shape: {link!r} is not a link of the URDF", field="shape")
    resolve = _resolver(urdf, tuple(Path(d) for d in package_dirs), {k: Path(v) for k, v in (packages or {}).items()})
    if not (isinstance(max_shapes, int) and max_shapes >= 1):
        raise _error(f"--max-shapes: expected a whole number >= 1, got {max_shapes!r}", field="max_shapes")
    jobs, covered = [], {}
    for link in robot.links:
        if not link.collisions:
            continue
        for k, collision in enumerate(link.collisions):
            label = f"link {link.name!r} collision {k}"
            if collision.origin is not None:
                _finite(collision.origin, f"{label}: origin")
            if collision.geometry.mesh is not None:
                resolve(collision.geometry.mesh.filename, label)
        elements = elements_of_urdf_link(link, lambda f, n=link.name: resolve(f, f"link {n!r}"))
        jobs.append((link.name, elements, (shapes[link.name],) if link.name in shapes else None))
        covered[link.name] = elements
    if not jobs:
        raise _error(f"{urdf}: no link has collision geometry: nothing to check", field="urdf")
    moving = [j for j in joints if j.type != "fixed" and j.mimic is None]
    if not moving:
        raise _error(f"{urdf}: no joint moves", field="joint")
    flange = flange or moving[-1].child
    if flange not in link_names:
        raise _error(f"--flange: {flange!r} is not a link of the URDF", field="flange")
    rigid = _rigid_group(flange, joints)
    fits = []
    for link_name, union, failure in fit_links(jobs, max_shapes, workers):
        if failure is not None:
            raise _error(failure[0], field=failure[1])
        fits.append((link_name, union))
    flange_links = [n for n, _ in fits if n in rigid]

    lines = [f"# Imported by `beatguard import urdf` from {urdf.name}",
             f"# URDF SHA-256 {digest}" + (" (as xacro expanded it)" if is_xacro(urdf) else "")]  # fmt: skip
    srdf_pairs = []
    if srdf is not None:
        srdf_pairs = _srdf_pairs(Path(srdf))
        lines.append(f"# SRDF {Path(srdf).name} SHA-256 {hashlib.sha256(Path(srdf).read_bytes()).hexdigest()}")
    lines += [
        "#",
        "# Joints: origins, axes, ranges and velocities from the URDF (effort ignored). URDF has no",
        f"# acceleration or jerk limits: the values marked `# default` are max_acceleration = "
        f"{ACCELERATION_PER_VELOCITY:g} x max_velocity",
        f"# per s and max_jerk = {JERK_PER_ACCELERATION:g} x max_acceleration per s: replace them with the maker's.",
        *_fit_comment(fits, max_shapes),
        'angle_unit = "rad"',
        "",
        "[robot]",
        f"name = {_string(name or robot.name)}",
        'convention = "urdf"',
        f"root = {_string(root)}",
        f"source = {_string(str(urdf))}",
        'geometry = "covering"  # the link shapes are fitted to the meshes named in covers, every point inside',
        "",
    ]
    for j in joints:
        lines += _joint_entry(j) + [""]
    lines += ["[flange]", f"frame = {_string(flange)}", f"links = [{', '.join(_string(n) for n in flange_links)}]", ""]
    base = None if output is None else Path(os.path.abspath(output)).parent
    for link_name, union in fits:
        lines.append(_link_entries(link_name, union, _covers_entry(covered[link_name], base)))
    lines += ["[collision]", "# Links joined by a joint are never checked (adjacent)."]
    allow = []
    with_shape = {n for n, _ in fits}
    for a, b, reason in srdf_pairs:
        if a in with_shape and b in with_shape and a != b:
            allow.append(f"  [{_string(a)}, {_string(b)}],  # SRDF: {reason or 'no reason given'}")
    lines += ["allow = ["] + allow + ["]"] if allow else ["allow = []"]
    return Imported(text="\n".join(lines) + "\n", fits=tuple(fits), root=root, flange=flange, max_shapes=max_shapes)


def _fit_comment(fits, max_shapes: int) -> list[str]:
    return [
        f"# Links: up to {max_shapes} covering shape{'s' if max_shapes > 1 else ''} per link with collision geometry (the"
        " link's meshes cut",
        "# into pieces, each held by one capsule, box, sphere or cylinder; URDF primitives kept exactly). Checked",
        "# independently in float64: every vertex, surface samples and every edge midpoint inside a shape.",
        "# sum/hull: the shapes' total volume over the link's convex hull (an upper bound of the union's);",
        "# union/hull (MC): a Monte-Carlo estimate (fixed seed). Lengths m:",
        union_table(fits, prefix="#   "),
    ]


def _link_entries(name: str, union: UnionFit, covers: str) -> str:
    """The `[[links]]` entry of a link (docs/ROBOT_FORMAT.md): flat with one shape, else its
    name and covers followed by one `[[links.shapes]]` table per shape."""
    if len(union.shapes) == 1:
        return link_entry(name, union.shapes[0], name, angle_unit="rad") + covers
    out = ["[[links]]", f"name = {_string(name)}", covers.rstrip("\n")]
    for shape in union.shapes:
        entry = link_entry(name, shape, name, angle_unit="rad").splitlines()
        assert entry[0] == "[[links]]" and entry[1].startswith("name = ")
        out += ["[[links.shapes]]", *entry[2:]]
    return "\n".join(out) + "\n"


def _covers_entry(elements, base: Path | None) -> str:
    """The `covers` of a link entry (docs/ROBOT_FORMAT.md): each collision element its shape was
    fitted to, placed in the link frame (rpy in rad); a mesh path relative to `base` (the robot
    file's folder) when it lies under it, else absolute. Lengths in m."""
    items = []
    for e in elements:
        origin = np.asarray(e.origin, dtype=np.float64)
        place = f"xyz = {_vector(origin[:3, 3])}, rpy = {_vector(rotation_to_rpy(origin[:3, :3]))}"
        if e.kind == "mesh":
            path = Path(os.path.abspath(e.path))
            if base is not None and path.is_relative_to(base):
                path = path.relative_to(base)
            geometry = f"mesh = {_string(path.as_posix())}, sha256 = {_string(sha256_of(e.path))}, scale = {_vector(e.scale)}"
        elif e.kind == "box":
            geometry = f"box = {_vector(e.size)}"
        elif e.kind == "cylinder":
            geometry = f"cylinder = {_vector([e.radius, e.length])}"
        else:
            geometry = f"sphere = {float(e.radius)!r}"
        items.append(f"  {{ {geometry}, {place} }},")
    return "\n".join(["covers = [", *items, "]"]) + "\n"


def _rigid_group(link: str, joints) -> set[str]:
    """The links no joint moves relative to `link` (joined to it through fixed joints only)."""
    group, changed = {link}, True
    while changed:
        changed = False
        for j in joints:
            if j.type == "fixed" and (j.parent in group) != (j.child in group):
                group |= {j.parent, j.child}
                changed = True
    return group
