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
  cheapest capsule, box, sphere, cylinder or convex hull of at most 24 vertices; URDF primitives
  kept exactly) and verified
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
  comment. An SRDF none of whose links is the URDF's (another robot's) is refused naming them;
  one naming some links or joints the URDF lacks is taken with a warning naming them.
- Flange (`choose_flange`): `--flange`; else the SRDF's one `<end_effector parent_link>`; else
  the end of the arm: the link the gripper's fingers hang from, or without fingers the child of
  the arm's last moving joint. A link a finger joint moves (prismatic jaws, mimic joints, joints
  named finger/gripper/jaw/knuckle) is never a default; several ends (two arms, legs, several
  SRDF end-effectors) are a BadInput naming `--flange`.
- Order: `validate_urdf` checks everything that needs no mesh (XML, tree, joints, limits,
  origins, axes, collision elements' numbers and files, SRDF, flange, that the file loads) before
  `fit_checked` reads and fits any mesh.
- `package://NAME/rest`: `packages[NAME]/rest` when NAME is mapped (packages whose names do not
  match their folders), else `DIR/NAME/rest` for the first `package_dirs` DIR that has it;
  other relative names are relative to the URDF's folder.
- `.xacro` files are expanded by the `xacro` package first (`urdf_source`), when it is installed.
Bad input (unreadable XML, an unsupported joint type, a loop, a link without a parent, a
non-finite number, a missing mesh, an SRDF of another robot, no one flange) is a BadInput naming
the element.
"""

from __future__ import annotations

import hashlib
import os
import re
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
    flange_reason: str = ""
    warnings: tuple[str, ...] = ()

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
            raise _error(
                f"mesh {filename!r}: package {name!r} not found (looked in: {where}; map a package to its "
                "folder with --package NAME=DIR)",
                field="package",
            )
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


def _xml(path: Path, source: bytes):
    """The URDF's XML root, checked at the door (`_check_xml`): no yourdfpy, trimesh or scipy
    import needed to refuse what the XML already shows is wrong."""
    try:
        root = ET.fromstring(source)  # a clear message for XML that is not well formed
    except ET.ParseError as exc:
        raise _error(f"{path}: not valid XML: {exc}") from None
    _check_xml(root)
    return root


def _parse(path: Path, source: bytes):
    import io

    import yourdfpy

    try:
        return yourdfpy.URDF.load(
            io.BytesIO(source),
            build_scene_graph=False,
            build_collision_scene_graph=False,
            load_meshes=False,
            load_collision_meshes=False,
        )
    except Exception as exc:  # yourdfpy reports malformed elements with assorted exceptions
        raise _error(f"{path}: not a URDF yourdfpy can read: {type(exc).__name__}: {exc}") from None


# The numeric attributes of a URDF, checked in the XML as written: (path below <joint> or a
# link's <collision>, attribute, how many numbers or None for any).
JOINT_NUMBERS = (
    ("origin", "xyz", 3),
    ("origin", "rpy", 3),
    ("axis", "xyz", 3),
    ("limit", "lower", 1),
    ("limit", "upper", 1),
    ("limit", "velocity", 1),
    ("mimic", "multiplier", 1),
    ("mimic", "offset", 1),
)
COLLISION_NUMBERS = (
    ("origin", "xyz", 3),
    ("origin", "rpy", 3),
    ("geometry/box", "size", 3),
    ("geometry/cylinder", "radius", 1),
    ("geometry/cylinder", "length", 1),
    ("geometry/sphere", "radius", 1),
    ("geometry/mesh", "scale", None),
)
DECIMAL = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")  # ASCII decimal: no nan, inf, 1_0


def _check_xml(root) -> None:
    """Every number a URDF's joints and collision elements hold is a finite ASCII decimal, as
    many as the attribute takes (Python's float would take `nan`, `inf`, `1_0`, non-ASCII
    digits); every joint's type is supported; every moving joint that is not a mimic has a
    `<limit velocity>`. BadInput naming the joint or link, the element and the text."""

    def check(element, table, owner: str) -> None:
        for where, attribute, count in table:
            for child in element.findall(where):
                text = child.get(attribute)
                if text is None:
                    continue
                words = text.split()
                good = all(DECIMAL.fullmatch(w) and np.isfinite(float(w)) for w in words) and words
                if not good or (count is not None and len(words) != count):
                    many = f"{count} finite number{'s' if count > 1 else ''}" if count else "finite numbers"
                    raise _error(
                        f'{owner}: <{where.rsplit("/", 1)[-1]} {attribute}="{text}">: expected {many}',
                        field="joint" if owner.startswith("joint") else "collision",
                    )

    for joint in root.findall("joint"):  # the robot's joints (not a transmission's)
        name, kind = joint.get("name"), joint.get("type")
        check(joint, JOINT_NUMBERS, f"joint {name!r}")
        if kind not in JOINT_TYPES:
            raise _error(f"joint {name!r}: type {kind!r} is not supported (supported: {', '.join(JOINT_TYPES)})", field="joint")
        limit = joint.find("limit")
        if kind != "fixed" and joint.find("mimic") is None and (limit is None or limit.get("velocity") is None):
            raise _error(f"joint {name!r}: needs <limit velocity> > 0 (got None)", field="joint")
    for link in root.findall("link"):
        for k, collision in enumerate(link.findall("collision")):
            check(collision, COLLISION_NUMBERS, f"link {link.get('name')!r} collision {k}")


def _tree_order(robot) -> tuple[str, list]:
    """The root link and the joints, parents first (URDF order kept where it already is)."""
    links = [link.name for link in robot.links]
    known = set(links)
    parent_joint: dict[str, str] = {}
    for j in robot.joints:
        if j.type not in JOINT_TYPES:
            raise _error(
                f"joint {j.name!r}: type {j.type!r} is not supported (supported: {', '.join(JOINT_TYPES)})", field="joint"
            )
        for role, link in (("parent", j.parent), ("child", j.child)):
            if link not in known:
                raise _error(f"joint {j.name!r}: {role} link {link!r} is not a link of the URDF", field="joint")
        if j.child in parent_joint:
            raise _error(
                f"link {j.child!r} is the child of joints {parent_joint[j.child]!r} and {j.name!r}: a kinematic "
                "loop (a URDF is a tree: one parent joint per link)",
                field="link",
            )
        parent_joint[j.child] = j.name
    roots = [name for name in links if name not in parent_joint]
    if len(roots) > 1:
        raise _error(
            f"links {', '.join(map(repr, roots))} have no parent joint: a URDF is one tree with one root "
            f"(link {roots[1]!r} has no parent)",
            field="link",
        )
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
    lines = [
        "[[joints]]",
        f"name = {_string(j.name)}",
        f'type = "{j.type}"',
        f"parent = {_string(j.parent)}",
        f"child = {_string(j.child)}",
        f"xyz = {_vector(origin[:3, 3])}",
        f"rpy = {_vector(rotation_to_rpy(origin[:3, :3]))}",
    ]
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
    lines += [
        f"max_velocity = {velocity!r}",
        f"max_acceleration = {acceleration!r}  # default",
        f"max_jerk = {JERK_PER_ACCELERATION * acceleration!r}  # default",
    ]
    return lines


@dataclass(frozen=True)
class Srdf:
    """What an SRDF says that the import uses or checks: its `<robot name>`, the
    `<disable_collisions>` pairs (link1, link2, reason), every link and joint name it names (in
    order of first mention) and its `<end_effector>` elements (name, parent_link)."""

    path: Path
    robot: str
    digest: str
    pairs: tuple[tuple[str, str, str], ...]
    links: tuple[str, ...]
    joints: tuple[str, ...]
    virtual_joints: tuple[str, ...]
    end_effectors: tuple[tuple[str, str], ...]


# Where an SRDF names links: element tag -> its attributes that hold a link name. Every <joint
# name> (in groups, group states, rotor parameters) and <passive_joint name> names a joint.
SRDF_LINK_ATTRIBUTES = {
    "disable_collisions": ("link1", "link2"),
    "enable_collisions": ("link1", "link2"),
    "link": ("name",),
    "chain": ("base_link", "tip_link"),
    "end_effector": ("parent_link",),
    "virtual_joint": ("child_link",),
    "link_sphere_approximation": ("link",),
}


def read_srdf(path: str | Path) -> Srdf:
    """An SRDF file (module docstring); BadInput naming the file for one that cannot be read, is
    not XML, is not a `<robot>`, or has a `disable_collisions` without both links."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise _error(f"{path}: cannot read: {exc.strerror}", field="srdf") from None
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise _error(f"{path}: not valid XML: {exc}", field="srdf") from None
    if root.tag != "robot":
        raise _error(f"{path}: not an SRDF: its root element is <{root.tag}>, expected <robot>", field="srdf")
    links, joints, pairs, virtual, effectors = {}, {}, [], [], []
    for element in root.iter():
        for attribute in SRDF_LINK_ATTRIBUTES.get(element.tag, ()):
            if element.get(attribute):
                links.setdefault(element.get(attribute), None)
        if element.tag in ("joint", "passive_joint") and element.get("name"):
            joints.setdefault(element.get("name"), None)
    for k, element in enumerate(root.iter("disable_collisions")):
        a, b = element.get("link1"), element.get("link2")
        if not a or not b:
            raise _error(f"{path}: disable_collisions[{k}]: needs link1 and link2", field="srdf")
        pairs.append((a, b, element.get("reason", "")))
    for element in root.iter("virtual_joint"):
        virtual.append(element.get("name", ""))
    for k, element in enumerate(root.iter("end_effector")):
        if element.get("parent_link"):
            effectors.append((element.get("name") or f"end_effector[{k}]", element.get("parent_link")))
    return Srdf(
        path=path,
        robot=root.get("name", ""),
        digest=hashlib.sha256(data).hexdigest(),
        pairs=tuple(pairs),
        links=tuple(links),
        joints=tuple(joints),
        virtual_joints=tuple(virtual),
        end_effectors=tuple(effectors),
    )


def _names(names, limit: int = 12) -> str:
    names = list(names)
    text = ", ".join(repr(n) for n in names[:limit])
    return text + (f" and {len(names) - limit} more" if len(names) > limit else "")


def match_srdf(srdf: Srdf, robot_name: str, links, joints) -> list[str]:
    """Whether `srdf` is about this URDF (its `links` and `joints` names): BadInput naming the
    unmatched links when none of the links it names is one of the URDF's (or, naming no link,
    none of its joints is); else the warnings naming the links and joints it names that the
    URDF lacks (those entries are ignored)."""
    links, joints = set(links), set(joints) | set(srdf.virtual_joints)
    lost_links = [n for n in srdf.links if n not in links]
    lost_joints = [n for n in srdf.joints if n not in joints]
    robots = f"(SRDF robot {srdf.robot!r}, URDF robot {robot_name!r})"
    if srdf.links and len(lost_links) == len(srdf.links):
        raise _error(
            f"{srdf.path}: names none of the URDF's links {robots}: is it another robot's SRDF? "
            f"Links not in the URDF: {_names(lost_links)}",
            field="srdf",
        )
    if not srdf.links and srdf.joints and len(lost_joints) == len(srdf.joints):
        raise _error(
            f"{srdf.path}: names none of the URDF's joints {robots}: is it another robot's SRDF? "
            f"Joints not in the URDF: {_names(lost_joints)}",
            field="srdf",
        )
    warnings = []
    if lost_links:
        warnings.append(
            f"SRDF {srdf.path.name}: {len(lost_links)} of the {len(srdf.links)} links it names are not in "
            f"the URDF {robots}, their entries ignored: {_names(lost_links)}"
        )
    if lost_joints:
        warnings.append(
            f"SRDF {srdf.path.name}: {len(lost_joints)} of the {len(srdf.joints)} joints it names are not in "
            f"the URDF: {_names(lost_joints)}"
        )
    if not srdf.links and not srdf.joints:
        warnings.append(f"SRDF {srdf.path.name}: names no link and no joint: nothing taken from it")
    return warnings


# --- the flange -------------------------------------------------------------------------------

# Words in a moving joint's name that make it finger-like; not its child's name: SO-101's wrist_roll moves gripper_link.
FINGER_WORDS = ("finger", "gripper", "jaw", "knuckle")


@dataclass(frozen=True)
class FlangeChoice:
    """The flange link, why it was chosen (for the file's comments and the summary line), and
    what the user should know about it."""

    link: str
    reason: str
    warnings: tuple[str, ...] = ()


def _finger_joints(joints) -> dict[str, object]:
    """The gripper's moving joints, name -> joint: a moving joint that is finger-like (a mimic
    joint or one another mimics; a joint name with a FINGER_WORDS word in it; a
    prismatic joint beside another prismatic joint on one link: two sliding jaws) and below
    which every moving joint is finger-like as well (so a rail or an arm is never a finger)."""
    children: dict[str, list] = {}
    for j in joints:
        children.setdefault(j.parent, []).append(j)
    mimicked = {j.mimic.joint for j in joints if j.mimic is not None}

    def finger_like(j) -> bool:
        if j.mimic is not None or j.name in mimicked:
            return True
        if any(word in j.name.lower() for word in FINGER_WORDS):
            return True
        return j.type == "prismatic" and sum(k.type == "prismatic" for k in children.get(j.parent, [])) >= 2

    def below(link: str):
        for k in children.get(link, []):
            yield k
            yield from below(k.child)

    return {
        j.name: j
        for j in joints
        if j.type != "fixed" and finger_like(j) and all(finger_like(k) for k in below(j.child) if k.type != "fixed")
    }


def choose_flange(joints, root: str, *, requested: str | None = None, end_effectors=()) -> FlangeChoice:
    """The link loads attach to, from the URDF's `joints` (tree order) rooted at `root`:
    `requested` (--flange) when given; else the one SRDF `end_effectors` (name, parent_link)
    link of the URDF; else the end of the arm. A link a finger joint moves (`_finger_joints`) is
    never a default: the end of the arm is the link the fingers hang from (their common parent
    link; without fingers, the child of the arm's last moving joint). BadInput, naming --flange,
    when that is not one link: several SRDF end-effectors, or an arm with several ends (two arms,
    legs)."""
    by_child = {j.child: j for j in joints}
    links = {root} | set(by_child)
    fingers = _finger_joints(joints)
    top = [j for j in fingers.values() if not _moved_by(j.parent, by_child, fingers)]

    def finger_moving(link: str):
        """The top finger joint that moves `link`, or None."""
        while link in by_child:
            j = by_child[link]
            if j.name in fingers and not _moved_by(j.parent, by_child, fingers):
                return j
            link = j.parent
        return None

    def hand_of(group: set[str]) -> str | None:
        hands = [j.parent for j in top if j.parent in group]
        return _common_ancestor(hands, by_child) if hands else None

    if requested is not None:
        if requested not in links:
            raise _error(f"--flange: {requested!r} is not a link of the URDF", field="flange")
        moved = finger_moving(requested)
        warnings = ()
        if moved is not None:
            warnings = (
                f"--flange {requested!r} is moved by the finger joint {moved.name!r}: a load there rides on "
                f"that finger (the link before the fingers is {moved.parent!r})",
            )
        return FlangeChoice(requested, "--flange", warnings)
    named = list(dict.fromkeys(link for _, link in end_effectors if link in links))
    if len(named) > 1:
        effectors = ", ".join(f"{n!r} at {link!r}" for n, link in end_effectors if link in links)
        raise _error(
            f"cannot choose the flange: the SRDF names {len(named)} end-effector links ({effectors}): give --flange LINK",
            field="flange",
        )
    if named:
        link = named[0]
        name = next(n for n, lk in end_effectors if lk == link)
        moved = finger_moving(link)
        if moved is None:
            return FlangeChoice(link, f"the SRDF's end_effector {name!r}")
        hand = hand_of(_rigid_group(moved.parent, joints)) or moved.parent
        return FlangeChoice(
            hand,
            f"the link before the fingers (the SRDF's end_effector {name!r} names {link!r})",
            (
                f"the SRDF's end_effector {name!r} names {link!r}, which the finger joint {moved.name!r} "
                f"moves: the flange is {hand!r}, the link before the fingers (--flange {link} to take the "
                "SRDF's)",
            ),
        )
    arm = [j for j in joints if j.type != "fixed" and j.mimic is None and j.name not in fingers]
    if not arm and not top:
        raise _error("no joint moves", field="joint")
    ends = []
    for j in arm:
        if not any(k is not j and _moved_by(k.child, by_child, {j.name: j}) for k in arm):
            hand = hand_of(_rigid_group(j.child, joints))
            ends.append((hand or j.child, j, hand is not None))
    if not arm:  # a gripper alone: its fingers hang from one body
        hand = _common_ancestor([j.parent for j in top], by_child)
        ends = [(hand, None, True)]
    if len(ends) > 1:
        where = ", ".join(f"{link!r} (after joint {j.name!r})" for link, j, _ in ends)
        raise _error(
            f"cannot choose the flange: the robot has {len(ends)} ends: {where}: give --flange LINK (one of "
            "them or a link fixed to one)",
            field="flange",
        )
    link, j, before_fingers = ends[0]
    if before_fingers:
        moved = [f.name for f in top if f.parent in _rigid_group(link, joints)]
        return FlangeChoice(link, f"the link before the fingers ({_names(moved)})")
    return FlangeChoice(link, f"the child of the last moving joint {j.name!r}")


def _moved_by(link: str, by_child: dict, joints: dict) -> bool:
    """Whether one of `joints` (name -> joint) lies on the path from the root to `link`."""
    while link in by_child:
        j = by_child[link]
        if j.name in joints:
            return True
        link = j.parent
    return False


def _common_ancestor(links: list[str], by_child: dict) -> str:
    """The deepest link on the root paths of every one of `links` (a tree: one such link)."""

    def path(link: str) -> list[str]:
        out = [link]
        while link in by_child:
            link = by_child[link].parent
            out.append(link)
        return out[::-1]

    paths = [path(link) for link in links]
    common = paths[0][0]
    for step in zip(*paths):
        if len(set(step)) > 1:
            break
        common = step[0]
    return common


# --- validation before any mesh, then the fit ---------------------------------------------------


@dataclass(frozen=True)
class Checked:
    """A URDF (+ SRDF) validated for import (`validate_urdf`): everything the robot file needs
    except the link shapes. `jobs`: (link, collision elements, kinds or None) per link with
    collision geometry, for `union.fit_links`; `joint_entries`: the `[[joints]]` text;
    `allow`: the SRDF pairs of links with shapes (link1, link2, reason)."""

    urdf: Path
    digest: str
    name: str
    root: str
    joint_entries: tuple[str, ...]
    jobs: tuple[tuple[str, tuple, tuple[str, ...] | None], ...]
    flange: FlangeChoice
    flange_links: tuple[str, ...]
    srdf: Srdf | None
    allow: tuple[tuple[str, str, str], ...]
    warnings: tuple[str, ...]
    max_shapes: int


def _check_element(element, label: str) -> None:
    """The numbers of a collision element: finite, sizes > 0, a mesh scale non-zero."""
    _finite(element.origin, f"{label}: origin")
    if element.kind == "mesh":
        scale = _finite(element.scale, f"{label}: mesh scale")
        if not np.all(scale != 0.0):
            raise _error(f"{label}: mesh scale must be non-zero, got {scale.tolist()}", field="collision")
        return
    sizes = {"box": element.size, "cylinder": (element.radius, element.length), "sphere": (element.radius,)}[element.kind]
    values = _finite(sizes, f"{label}: {element.kind} size")
    if not np.all(values > 0.0):
        raise _error(f"{label}: {element.kind} sizes must be > 0, got {values.tolist()}", field="collision")


def validate_urdf(
    urdf: str | Path,
    *,
    srdf: str | Path | None = None,
    package_dirs=(),
    packages: dict | None = None,
    shapes: dict | None = None,
    flange: str | None = None,
    name: str | None = None,
    max_shapes: int = DEFAULT_MAX_SHAPES,
) -> Checked:
    """Every check of the import that needs no mesh, before any mesh is read or fitted (options
    as `import_urdf`): the XML, the tree, every joint (type, origin, axis, limits, mimic), every
    collision element's numbers and that its mesh file exists, the SRDF (readable, about this
    URDF: `match_srdf`), the flange (`choose_flange`), and that the robot file made of these
    (with a placeholder shape per link) loads. BadInput naming the element at the first error."""
    urdf = Path(urdf)
    source = urdf_source(urdf)
    xml = _xml(urdf, source)
    srdf_model, warnings = None, []
    if srdf is not None:  # before yourdfpy (and trimesh, scipy) is imported: another robot's SRDF is refused at once
        srdf_model = read_srdf(srdf)
        warnings += match_srdf(
            srdf_model,
            xml.get("name", ""),
            [e.get("name") for e in xml.findall("link")],
            [e.get("name") for e in xml.findall("joint")],
        )
    model = _parse(urdf, source)
    robot = model.robot
    root, joints = _tree_order(robot)
    joint_entries = tuple("\n".join(_joint_entry(j)) + "\n" for j in joints)
    link_names = [link.name for link in robot.links]
    if not (isinstance(max_shapes, int) and max_shapes >= 1):
        raise _error(f"--max-shapes: expected a whole number >= 1, got {max_shapes!r}", field="max_shapes")
    shapes = dict(shapes or {})
    for link in shapes:
        if link not in link_names:
            raise _error(f"--shape: {link!r} is not a link of the URDF", field="shape")
    resolve = _resolver(urdf, tuple(Path(d) for d in package_dirs), {k: Path(v) for k, v in (packages or {}).items()})
    jobs = []
    for link in robot.links:
        if not link.collisions:
            continue
        for k, collision in enumerate(link.collisions):
            if collision.geometry.mesh is not None:
                resolve(collision.geometry.mesh.filename, f"link {link.name!r} collision {k}")
        elements = elements_of_urdf_link(link, lambda f, n=link.name: resolve(f, f"link {n!r}"))
        for element in elements:
            _check_element(element, element.label)
        jobs.append((link.name, tuple(elements), (shapes[link.name],) if link.name in shapes else None))
    with_shape = [n for n, _, _ in jobs]
    for link in shapes:
        if link not in with_shape:
            raise _error(f"--shape: link {link!r} has no collision geometry to fit", field="shape")
    if not jobs:
        raise _error(f"{urdf}: no link has collision geometry: nothing to check", field="urdf")
    if not any(j.type != "fixed" and j.mimic is None for j in joints):
        raise _error(f"{urdf}: no joint moves", field="joint")
    allow = []
    if srdf_model is not None:
        allow = [(a, b, reason) for a, b, reason in srdf_model.pairs if a in with_shape and b in with_shape and a != b]
    choice = choose_flange(
        joints, root, requested=flange, end_effectors=srdf_model.end_effectors if srdf_model is not None else ()
    )
    warnings += choice.warnings
    rigid = _rigid_group(choice.link, joints)
    checked = Checked(
        urdf=urdf,
        digest=hashlib.sha256(source).hexdigest(),
        name=name or robot.name,
        root=root,
        joint_entries=joint_entries,
        jobs=tuple(jobs),
        flange=choice,
        flange_links=tuple(n for n in with_shape if n in rigid),
        srdf=srdf_model,
        allow=tuple(allow),
        warnings=tuple(warnings),
        max_shapes=max_shapes,
    )
    _load_skeleton(checked)
    return checked


def _load_skeleton(checked: Checked) -> None:
    """Load the robot file `checked` makes, each link a placeholder sphere: whatever the robot
    file loader refuses about names, joints, mimics or the flange comes before the fit."""
    import tempfile

    from beatguard import load_robot

    links = [
        f'[[links]]\nname = {_string(n)}\nshape = "sphere"\nframe = {_string(n)}\nxyz = [0.0, 0.0, 0.0]\nradius = 0.001\n'
        for n, _, _ in checked.jobs
    ]
    text = (
        "\n".join(
            [
                'angle_unit = "rad"',
                *_head(checked),
                *checked.joint_entries,
                *_flange_entry(checked),
                *links,
                *_collision_entry(checked),
            ]
        )
        + "\n"
    )
    with tempfile.TemporaryDirectory(prefix="beatguard-import-") as folder:
        path = Path(folder) / f"{checked.urdf.stem}.toml"
        path.write_text(text)
        try:
            load_robot(path)
        except BadInput as exc:
            message = str(exc).removeprefix(f"{getattr(exc, 'file', None) or path}: ")
            raise _error(
                f"{checked.urdf}: the robot file it makes would not load: {message}", field=exc.field or "urdf"
            ) from None


def _head(checked: Checked) -> list[str]:
    return [
        "[robot]",
        f"name = {_string(checked.name)}",
        'convention = "urdf"',
        f"root = {_string(checked.root)}",
        f"source = {_string(str(checked.urdf))}",
    ]


def _flange_entry(checked: Checked) -> list[str]:
    return [
        "[flange]",
        f"# {checked.flange.reason}",
        f"frame = {_string(checked.flange.link)}",
        f"links = [{', '.join(_string(n) for n in checked.flange_links)}]",
        "",
    ]


def _collision_entry(checked: Checked) -> list[str]:
    allow = [f"  [{_string(a)}, {_string(b)}],  # SRDF: {reason or 'no reason given'}" for a, b, reason in checked.allow]
    return ["[collision]", "# Links joined by a joint are never checked (adjacent)."] + (
        ["allow = ["] + allow + ["]"] if allow else ["allow = []"]
    )


def import_urdf(
    urdf: str | Path,
    *,
    srdf: str | Path | None = None,
    package_dirs=(),
    packages: dict | None = None,
    shapes: dict | None = None,
    flange: str | None = None,
    name: str | None = None,
    output: str | Path | None = None,
    max_shapes: int = DEFAULT_MAX_SHAPES,
    workers: int | None = 1,
    on_warning=None,
) -> Imported:
    """The robot file (text) of a URDF; see the module docstring. `validate_urdf` runs first, so
    every error that needs no mesh comes before any mesh is read; its warnings go to
    `on_warning(message)` as soon as they are known (and into the file's comments and
    `Imported.warnings`). `shapes`: link name -> "capsule", "box", "sphere" or "cylinder": that
    link gets one covering shape of that kind; `max_shapes`: at most this many shapes per link
    (1: one covering shape as before); `workers`: processes that fit links (default 1: this
    process; None: up to 2, see `union.fit_links`); `flange`: the link loads attach to (default:
    `choose_flange`); `output`: where the file will be written (mesh paths under its folder are
    written relative to it; without it, absolute)."""
    checked = validate_urdf(
        urdf,
        srdf=srdf,
        package_dirs=package_dirs,
        packages=packages,
        shapes=shapes,
        flange=flange,
        name=name,
        max_shapes=max_shapes,
    )
    for message in checked.warnings:
        if on_warning is not None:
            on_warning(message)
    return fit_checked(checked, output=output, workers=workers)


def fit_checked(checked: Checked, *, output: str | Path | None = None, workers: int | None = 1) -> Imported:
    """The robot file of a validated URDF (`validate_urdf`): its links' meshes read and fitted
    (`union.fit_links`), the file's text assembled."""
    fits = []
    for link_name, union, failure in fit_links([(n, list(e), k) for n, e, k in checked.jobs], checked.max_shapes, workers):
        if failure is not None:
            raise _error(failure[0], field=failure[1])
        fits.append((link_name, union))
    urdf = checked.urdf
    lines = [
        f"# Imported by `beatguard import urdf` from {urdf.name}",
        f"# URDF SHA-256 {checked.digest}" + (" (as xacro expanded it)" if is_xacro(urdf) else ""),
    ]
    if checked.srdf is not None:
        lines.append(f"# SRDF {checked.srdf.path.name} SHA-256 {checked.srdf.digest}")
    lines += [f"# Warning: {message}" for message in checked.warnings]
    lines += [
        "#",
        "# Joints: origins, axes, ranges and velocities from the URDF (effort ignored). URDF has no",
        f"# acceleration or jerk limits: the values marked `# default` are max_acceleration = "
        f"{ACCELERATION_PER_VELOCITY:g} x max_velocity",
        f"# per s and max_jerk = {JERK_PER_ACCELERATION:g} x max_acceleration per s: replace them with the maker's.",
        *_fit_comment(fits, checked.max_shapes),
        'angle_unit = "rad"',
        "",
        *_head(checked),
        'geometry = "covering"  # the link shapes are fitted to the meshes named in covers, every point inside',
        "",
    ]
    lines += [entry for j in checked.joint_entries for entry in (j.rstrip("\n"), "")]
    lines += _flange_entry(checked)
    base = None if output is None else Path(os.path.abspath(output)).parent
    elements = {n: e for n, e, _ in checked.jobs}
    for link_name, union in fits:
        lines.append(_link_entries(link_name, union, _covers_entry(elements[link_name], base)))
    lines += _collision_entry(checked)
    return Imported(
        text="\n".join(lines) + "\n",
        fits=tuple(fits),
        root=checked.root,
        flange=checked.flange.link,
        max_shapes=checked.max_shapes,
        flange_reason=checked.flange.reason,
        warnings=checked.warnings,
    )


def _fit_comment(fits, max_shapes: int) -> list[str]:
    return [
        f"# Links: up to {max_shapes} covering shape{'s' if max_shapes > 1 else ''} per link with collision geometry (the"
        " link's meshes cut",
        "# into pieces, each held by one capsule, box, sphere, cylinder or convex hull; URDF primitives kept exactly).",
        "# Checked",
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
