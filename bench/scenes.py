"""`beatguard bench scenes`: soundness and tightness of beatguard's robot model against the true geometry.

Real robots (example-robot-data's UR5 with its fork gripper, `ur_description/urdf/ur5_gripper.urdf` +
`srdf/ur5_gripper.srdf`, and the Panda with its hand, `panda_description/urdf/panda.urdf` +
`srdf/panda.srdf`) are imported as `beatguard import urdf` imports them (the importer's Python
function, cached under `<beatguard cache>/scenes/`), mounted on a table (the cell's `[platform]` at the
table top `TABLE_TOP` m, the robot's root frame `mount` m above it, turned `BASE_YAW_DEG` about z),
and put into seeded cluttered scenes of four families:

- `shelf`: a bookshelf (sides, back, boards as boxes) with cans (vertical cylinders) and cubes on the boards;
- `table`: boxes and cans standing on the table around the robot;
- `bin`: an open box (thin box walls) with cans inside;
- `cage`: posts (vertical cylinders) around the robot joined by bars (cylinders) at two heights.

Obstacles are written as `shape = "box"` and `shape = "cylinder"` entries. If the loader refuses
cylinders, each is written as the capsule with the same `from`, `to` and `radius` (which covers the
cylinder, so soundness is unaffected; tightness pays for the caps) and the output says so
(`obstacle_cylinders`): once cylinders load, nothing here changes.

**The truth** (`Truth`) is pinocchio + coal on the URDF's own collision geometry
(`pin.buildModelsFromUrdf(urdf, package_dirs=[share])`: the meshes as coal BVH models, the URDF's
boxes as coal boxes), placed by pinocchio's kinematics and the same base pose, and the scene's boxes
and cylinders as coal `Box` and `Cylinder`. The true clearance of a state is the smallest of:

- self: every pair of links with collision geometry that are neither one rigid body nor joined by one
  joint (adjacent) nor disabled in the SRDF (computed here from the URDF and SRDF, independently of
  beatguard; any difference with beatguard's own collision matrix is reported as `self_pairs_diff`);
- scene: every link against every obstacle;
- table: every link but the root's rigid body (the base standing on the table) against the table-top
  plane: exactly the lowest vertex's height (a polytope's distance to a plane is at a vertex).

Pairs are first bounded from below with bounding spheres (exact point-box / point-cylinder
distances); a pair is computed with coal only when that bound is below `cap` (`CAP`, m): a clearance
reported as `cap` means ">= cap". A pair in contact (`coal.collide`) gets a negative clearance (coal's
signed distance for primitives, `-CONTACT` for a mesh, whose penetration depth coal does not give
reliably); apart, `coal.distance` (exact for meshes). coal sees a mesh as its triangles, so a solid
lying entirely inside a link's (closed) mesh touches none of them: when a pair is apart but the
bounding spheres overlap, the obstacle's centre (or the other geometry's first vertex) is tested
against the mesh's volume (trimesh, `contains`) and counts as contact when inside.

**Placement agreement** (`agreement`): at random states, every true collision vertex (mesh vertices,
box corners), placed by pinocchio, must lie inside the union of beatguard's shapes of its link placed
by `beatguard.world_shapes` (the imported shapes are covering fits); the largest excess (m) and the
number of vertices outside are reported. This checks that both placements are the same (and that the
covers cover); the named frames are compared as well (`frame_error_m`).

**States** per scene: `states` uniform random states in the joint ranges, plus up to `states` states
near the scene (from a pool of random states, those whose true clearance is in [0, NEAR) m; then, for
the rest, bisection between a clear and a colliding state to a clearance drawn in [2 mm, NEAR)).

**Metrics** per robot, at the cell margin (`--margin`, default 0.01 m) and at margin 0 (the same
cell, checked with `QueryOptions(margin=0.0)`):

- `soundness_violations`: states beatguard calls VALID whose true clearance is < the margin (must be 0);
- `tightness`: among states whose true clearance is >= margin + TIGHT_SLACK, the fraction beatguard
  calls VALID; `lost_to`: of the others, by beatguard's closest pair (self, obstacle, platform);
- plans (at the cell margin): pairs (start, goal) of states with true clearance >= margin + TIGHT_SLACK
  *that beatguard calls valid* (a pair beatguard refuses at an end is not planned: that loss is the
  tightness above; `plannable_pair_fraction` = (fraction of truly clear states beatguard accepts)²,
  about the fraction of truly clear pairs it accepts at both ends), the goal every other plan a near
  state, start and goal from one scene (plans go round the scenes). `beatguard.planning.plan(cell, start, goal,
  time_limit=..., seed=...)`; every approved trajectory is sampled every DENSE_DT s (finer than the
  4 ms beat) and checked in truth: `plans_touching` counts approved motions that come closer than the
  margin in truth (must be 0), `plans_touching_margin0` those in contact.

Timing: wall times of the truth per state, of beatguard's batch check per state, of planning.
`main(argv)` exits 0, or 1 when a soundness count (states or plans) is not zero. Deterministic for a
given seed (timings aside). Units: m, rad, s.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform as _platform
import re
import shutil
import site
import sys
import sysconfig
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

MARGIN = 0.01  # m: the cell margin
TIGHT_SLACK = 0.005  # m: tightness is measured on states this far beyond the margin
NEAR = 0.05  # m: a "near" state has true clearance in [0, NEAR)
CAP = 0.06  # m: clearances are computed exactly below this; a reported `cap` means ">= cap"
CONTACT = 1e-6  # m: the clearance given to a mesh pair in contact (its depth is not computed)
DENSE_DT = 0.001  # s: approved trajectories are checked in truth at this step
TABLE_TOP = 0.75  # m: table top (the cell's platform) height in the world
MOUNT = 0.0  # m: the robot's root frame above the table top (see `--mount`): bolted to it
BASE_YAW_DEG = 30.0  # the robot's base turned about z (a non-trivial placement for the agreement check)
FAMILIES = ("shelf", "table", "bin", "cage")
ROBOT_INSTANCE = "arm"
AGREEMENT_TOLERANCE = 1e-6  # m: a true vertex this far outside beatguard's shapes still counts as inside


@dataclass(frozen=True)
class RobotSpec:
    name: str
    urdf: str  # relative to example-robot-data/robots
    srdf: str
    note: str


ROBOTS = {
    "ur5": RobotSpec(
        "ur5",
        "ur_description/urdf/ur5_gripper.urdf",
        "ur_description/srdf/ur5_gripper.srdf",
        "UR5 with a rigid fork gripper (three boxes on tool0, no moving joint); SRDF ur5_gripper.srdf",
    ),
    "panda": RobotSpec(
        "panda",
        "panda_description/urdf/panda.urdf",
        "panda_description/srdf/panda.srdf",
        "Panda with its hand (two prismatic fingers, the second a mimic); SRDF panda.srdf",
    ),
}


def robot_data_share() -> Path:
    """example-robot-data's `share` folder (its meshes are `package://example-robot-data/...`)."""
    roots = list(site.getsitepackages()) + [sysconfig.get_paths()["purelib"]]
    for root in roots:
        share = Path(root) / "cmeel.prefix" / "share"
        if (share / "example-robot-data").is_dir():
            return share
    raise RuntimeError("example-robot-data is not installed (pip install example-robot-data): no cmeel.prefix/share")


def robot_paths(spec: RobotSpec, share: Path) -> tuple[Path, Path]:
    base = share / "example-robot-data" / "robots"
    return base / spec.urdf, base / spec.srdf


# --------------------------------------------------------------------------------------------
# Robot files: imported once, cached
# --------------------------------------------------------------------------------------------


def scenes_folder() -> Path:
    from beatguard.importer.cache import cache_folder

    return cache_folder().parent / "scenes"


def imported_robot(spec: RobotSpec, share: Path, folder: Path | None = None, max_shapes: int | None = None) -> Path:
    """The robot file `beatguard import urdf URDF --srdf SRDF --package-dir SHARE [--max-shapes K]`
    writes, stored as `<folder>/<name>-<key>[-k<K>].toml` (the key is the importer cache's digest
    of every input; `max_shapes` None: the importer's default)."""
    from beatguard.importer.cache import cache_key
    from beatguard.importer.urdf import import_urdf

    urdf, srdf = robot_paths(spec, share)
    key = cache_key(urdf, srdf=srdf, package_dirs=(share,))
    folder = Path(folder) if folder is not None else scenes_folder()
    tail = "" if max_shapes is None else f"-k{max_shapes}"
    path = folder / f"{spec.name}-{key[:20]}{tail}.toml"
    if path.exists():
        return path
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        folder = Path(tempfile.mkdtemp(prefix="beatguard-scenes-"))
        path = folder / f"{spec.name}-{key[:20]}{tail}.toml"
    options = {} if max_shapes is None else {"max_shapes": max_shapes}
    imported = import_urdf(urdf, srdf=srdf, package_dirs=(share,), output=path, **options)
    fd, partial = tempfile.mkstemp(dir=folder, suffix=".partial")
    with os.fdopen(fd, "w") as fh:
        fh.write(imported.text)
    os.replace(partial, path)
    return path


def shrunken_robot(path: Path, factor: float, links: tuple[str, ...] | None = None, out: Path | None = None) -> Path:
    """A copy of a robot file whose link shapes (capsule, cylinder and sphere radii, box sizes,
    hulls about their vertices' centroid; a link's several `[[links.shapes]]` too) are scaled by
    `factor` (every link, or those named): a robot that no longer covers its meshes (for tests)."""
    lines = Path(path).read_text().splitlines()
    in_link, name, result = False, None, []
    hull: list[list[float]] | None = None  # the vertices of a hull's `points` being read
    for line in lines:
        if hull is not None:
            if line.strip() == "]":
                v = np.array(hull)
                c = v.mean(axis=0)
                result += [f"    [{', '.join(repr(float(x)) for x in c + (p - c) * factor)}]," for p in v]
                hull = None
            else:
                hull.append([float(x) for x in line.strip().rstrip(",").strip("[]").split(",")])
                continue
        if in_link and (links is None or name in links) and line.strip() == "points = [":
            hull = []
        if line.startswith("["):
            if line.strip() == "[[links.shapes]]":  # one of several shapes of the link above
                in_link = in_link and name is not None
            else:
                in_link, name = line.strip() == "[[links]]", None
        m = re.match(r'name = "(.*)"', line)
        if in_link and m:
            name = m.group(1)
        if in_link and (links is None or name in links):
            m = re.match(r"radius = (\S+)", line)
            if m:
                line = f"radius = {float(m.group(1)) * factor!r}"
            m = re.match(r"size = \[(.*)\]", line)
            if m:
                line = "size = [" + ", ".join(repr(float(v) * factor) for v in m.group(1).split(",")) + "]"
        result.append(line)
    out = Path(out) if out is not None else Path(path).with_name(Path(path).stem + f"-shrunk{factor:g}.toml")
    out.write_text("\n".join(result) + "\n")
    return out


# --------------------------------------------------------------------------------------------
# Scenes
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Obstacle:
    """A box (`center`, `rpy` rad, `size` full edges) or a cylinder (`a`, `b` the centres of its end
    caps, `radius`), in the world frame, m."""

    name: str
    kind: str
    center: tuple = (0.0, 0.0, 0.0)
    rpy: tuple = (0.0, 0.0, 0.0)
    size: tuple = (0.0, 0.0, 0.0)
    a: tuple = (0.0, 0.0, 0.0)
    b: tuple = (0.0, 0.0, 0.0)
    radius: float = 0.0

    def as_dict(self) -> dict:
        if self.kind == "box":
            return {
                "name": self.name,
                "shape": "box",
                "xyz": list(self.center),
                "rpy_deg": list(np.degrees(self.rpy)),
                "size": list(self.size),
            }
        return {"name": self.name, "shape": "cylinder", "from": list(self.a), "to": list(self.b), "radius": self.radius}


@dataclass
class Scene:
    name: str
    family: str
    obstacles: list[Obstacle]
    table_top: float
    base_xyz: tuple
    base_yaw: float  # rad


def _rot_rpy(rpy) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx  # fixed-axis X, then Y, then Z (URDF's and the cell file's rpy)


class _Builder:
    """Obstacles in a local frame (x toward the scene, z up, origin on the table top below the
    robot's base), mapped into the world by a turn `heading` about z around the base."""

    def __init__(self, origin: np.ndarray, heading: float, prefix: str):
        self.origin, self.heading, self.prefix, self.items = origin, heading, prefix, []
        c, s = math.cos(heading), math.sin(heading)
        self.rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])

    def _world(self, p) -> tuple:
        return tuple(float(v) for v in self.origin + self.rot @ np.asarray(p, dtype=float))

    def box(self, center, size, yaw: float = 0.0) -> None:
        name = f"{self.prefix}{len(self.items)}"
        self.items.append(
            Obstacle(
                name, "box", center=self._world(center), rpy=(0.0, 0.0, self.heading + yaw), size=tuple(float(v) for v in size)
            )
        )

    def cylinder(self, a, b, radius: float) -> None:
        name = f"{self.prefix}{len(self.items)}"
        self.items.append(Obstacle(name, "cylinder", a=self._world(a), b=self._world(b), radius=float(radius)))

    def can(self, x: float, y: float, z: float, radius: float, height: float) -> None:
        self.cylinder((x, y, z), (x, y, z + height), radius)


def _shelf(rng, b: _Builder) -> None:
    dist = rng.uniform(0.45, 0.6)  # front edge of the shelf from the base axis
    width, depth, t = rng.uniform(0.6, 0.9), rng.uniform(0.25, 0.35), 0.02
    height = rng.uniform(0.9, 1.2)
    cx = dist + depth / 2
    b.box((cx, -width / 2 - t / 2, height / 2), (depth, t, height))  # sides
    b.box((cx, width / 2 + t / 2, height / 2), (depth, t, height))
    b.box((dist + depth + t / 2, 0.0, height / 2), (t, width + 2 * t, height))  # back
    boards = [0.0] + [float(z) for z in np.linspace(0.2, height - 0.05, 3)]
    for z in boards[1:]:
        b.box((cx, 0.0, z - t / 2), (depth, width, t))
    b.box((cx, 0.0, height + t / 2), (depth, width + 2 * t, t))  # top
    for z in boards:
        for _ in range(int(rng.integers(1, 4))):
            x = cx + rng.uniform(-depth / 2 + 0.06, depth / 2 - 0.06)
            y = rng.uniform(-width / 2 + 0.06, width / 2 - 0.06)
            if rng.random() < 0.6:
                b.can(x, y, z, rng.uniform(0.025, 0.04), rng.uniform(0.08, 0.13))
            else:
                e = rng.uniform(0.04, 0.07)
                b.box((x, y, z + e / 2), (e, e, e), yaw=rng.uniform(0, math.pi / 2))


def _table(rng, b: _Builder) -> None:
    for _ in range(int(rng.integers(6, 11))):
        r, phi = rng.uniform(0.3, 0.7), rng.uniform(-1.3, 1.3)
        x, y = r * math.cos(phi), r * math.sin(phi)
        if rng.random() < 0.5:
            b.can(x, y, 0.0, rng.uniform(0.03, 0.05), rng.uniform(0.08, 0.25))
        else:
            sx, sy, sz = rng.uniform(0.05, 0.2), rng.uniform(0.05, 0.2), rng.uniform(0.04, 0.3)
            b.box((x, y, sz / 2), (sx, sy, sz), yaw=rng.uniform(0, math.pi))


def _bin(rng, b: _Builder) -> None:
    dist, sx, sy, h, t = rng.uniform(0.4, 0.55), rng.uniform(0.3, 0.45), rng.uniform(0.3, 0.5), rng.uniform(0.12, 0.25), 0.01
    cx = dist + sx / 2
    b.box((cx - sx / 2 + t / 2, 0.0, h / 2), (t, sy, h))
    b.box((cx + sx / 2 - t / 2, 0.0, h / 2), (t, sy, h))
    b.box((cx, -sy / 2 + t / 2, h / 2), (sx - 2 * t, t, h))
    b.box((cx, sy / 2 - t / 2, h / 2), (sx - 2 * t, t, h))
    for _ in range(int(rng.integers(2, 6))):
        rad = rng.uniform(0.025, 0.04)
        x = cx + rng.uniform(-sx / 2 + t + rad, sx / 2 - t - rad)
        y = rng.uniform(-sy / 2 + t + rad, sy / 2 - t - rad)
        b.can(x, y, 0.0, rad, rng.uniform(0.06, h + 0.05))


def _cage(rng, b: _Builder) -> None:
    n = int(rng.integers(4, 7))
    radius, height = rng.uniform(0.6, 0.8), rng.uniform(1.0, 1.3)
    start = rng.uniform(0, 2 * math.pi)
    posts = []
    for k in range(n):
        phi = start + 2 * math.pi * k / n
        posts.append((radius * math.cos(phi), radius * math.sin(phi)))
        b.cylinder((*posts[-1], 0.0), (*posts[-1], height), rng.uniform(0.02, 0.035))
    bars = np.sort(rng.uniform(0.25, height - 0.05, size=2))
    for k in range(n):
        if rng.random() < 0.3:  # an open side
            continue
        p, q = posts[k], posts[(k + 1) % n]
        for z in bars:
            b.cylinder((*p, z), (*q, z), rng.uniform(0.012, 0.02))


_FAMILY = {"shelf": _shelf, "table": _table, "bin": _bin, "cage": _cage}


def make_scene(
    family: str, seed, *, table_top: float = TABLE_TOP, mount: float = MOUNT, base_yaw_deg: float = BASE_YAW_DEG
) -> Scene:
    """A seeded scene of `family`; `seed` is anything `numpy.random.default_rng` takes."""
    rng = np.random.default_rng(seed)
    base = np.array([0.0, 0.0, table_top])
    heading = rng.uniform(-math.pi, math.pi) if family != "cage" else 0.0
    b = _Builder(base, heading, f"{family}")
    _FAMILY[family](rng, b)
    return Scene(f"{family}", family, b.items, table_top, (0.0, 0.0, table_top + mount), math.radians(base_yaw_deg))


def _num(v: float) -> str:
    return repr(float(v))


def _vec(v) -> str:
    return "[" + ", ".join(_num(x) for x in v) + "]"


def cell_text(
    scene: Scene,
    robot_file: Path,
    *,
    margin: float,
    base_link_names: tuple[str, ...],
    cylinders: bool = True,
    name: str = "scene",
) -> str:
    """The cell file of a scene: `cylinders=False` writes every cylinder as the capsule with the same
    from, to and radius."""
    lines = [
        'angle_unit = "deg"',
        "",
        "[cell]",
        f'name = "{name}"',
        f"margin = {_num(margin)}",
        "",
        "[platform]",
        f"point = {_vec((0.0, 0.0, scene.table_top))}",
        "normal = [0.0, 0.0, 1.0]",
        "ignore = [" + ", ".join(f'"{ROBOT_INSTANCE}/{n}"' for n in base_link_names) + "]  # the base stands on the table",
        "",
        "[[robots]]",
        f'name = "{ROBOT_INSTANCE}"',
        f'model = "{robot_file}"',
        f"xyz = {_vec(scene.base_xyz)}",
        f"rpy = {_vec((0.0, 0.0, math.degrees(scene.base_yaw)))}",
    ]
    for o in scene.obstacles:
        lines += ["", "[[obstacles]]", f'name = "{o.name}"']
        if o.kind == "box":
            lines += ['shape = "box"', f"xyz = {_vec(o.center)}", f"rpy = {_vec(np.degrees(o.rpy))}", f"size = {_vec(o.size)}"]
        else:
            lines += [
                f'shape = "{"cylinder" if cylinders else "capsule"}"',
                f"from = {_vec(o.a)}",
                f"to = {_vec(o.b)}",
                f"radius = {_num(o.radius)}",
            ]
    return "\n".join(lines) + "\n"


def load_scene_cell(
    scene: Scene, robot_file: Path, folder: Path, *, margin: float, base_link_names: tuple[str, ...], name: str = "scene"
):
    """(cell, cylinder note): the scene's cell with cylinder obstacles, or with covering capsules
    in their place when the loader refuses cylinders (the note then says why)."""
    from beatguard import BadInput, load_cell

    path = Path(folder) / f"{name}.toml"
    path.write_text(cell_text(scene, robot_file, margin=margin, base_link_names=base_link_names, name=name))
    try:
        return load_cell(path), "cylinder"
    except BadInput as exc:
        if not any(o.kind == "cylinder" for o in scene.obstacles) or "cylinder" not in str(exc):
            raise
        refused = str(exc)
    path.write_text(cell_text(scene, robot_file, margin=margin, base_link_names=base_link_names, cylinders=False, name=name))
    return load_cell(path), f"capsule (the loader refused cylinders: {refused})"


# --------------------------------------------------------------------------------------------
# The truth: pinocchio + coal on the URDF's collision geometry
# --------------------------------------------------------------------------------------------


def srdf_disabled(srdf: Path) -> set[frozenset[str]]:
    root = ET.parse(srdf).getroot()
    return {frozenset((e.get("link1"), e.get("link2"))) for e in root.iter("disable_collisions")}


def _sphere_of(points: np.ndarray) -> tuple[np.ndarray, float]:
    center = 0.5 * (points.min(axis=0) + points.max(axis=0))
    return center, float(np.linalg.norm(points - center, axis=1).max())


class Truth:
    """The true collision geometry of one robot in one scene (module docstring).

    `clearances(states, cap)` gives per state the true clearance (m, `cap` meaning ">= cap"), its
    kind ("self", "obstacle", "table") and the pair. `robot` is beatguard's `Robot` (for the state
    vector's joint order and its mimic joints)."""

    def __init__(
        self,
        urdf: Path,
        share: Path,
        srdf: Path | None,
        robot,
        base_xyz=(0.0, 0.0, 0.0),
        base_yaw: float = 0.0,
        table_top: float = 0.0,
        obstacles: list[Obstacle] = (),
    ):
        import coal
        import pinocchio as pin

        self.pin, self.coal = pin, coal
        self.model, self.cmodel, _ = pin.buildModelsFromUrdf(str(urdf), package_dirs=[str(share)])
        self.data = self.model.createData()
        self.cdata = pin.GeometryData(self.cmodel)
        self._state_map(robot)
        self.geoms, self.solids, self.links, self.joint_of, self.vertices, self.spheres = [], [], [], [], [], []
        for go in self.cmodel.geometryObjects:
            g = go.geometry
            if isinstance(g, coal.Box):
                h = np.asarray(g.halfSide)
                v = np.array([[sx * h[0], sy * h[1], sz * h[2]] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
            elif hasattr(g, "vertices"):
                v = np.array(g.vertices(), dtype=float)
            elif isinstance(g, coal.Sphere):
                v = _sphere_points(g.radius)
            elif isinstance(g, coal.Cylinder):
                v = _cylinder_points(g.radius, g.halfLength)
            else:
                raise ValueError(f"{urdf}: collision geometry {go.name!r} of kind {type(g).__name__} is not handled here")
            self.geoms.append(g)
            self.solids.append(_solid(g) if isinstance(g, coal.BVHModelBase) else None)
            self.links.append(self.model.frames[go.parentFrame].name)
            self.joint_of.append(int(go.parentJoint))
            self.vertices.append(v)
            c, r = _sphere_of(v)
            if isinstance(g, coal.Sphere):
                c, r = np.zeros(3), float(g.radius)
            self.spheres.append((c, r))
        self.n_geoms = len(self.geoms)
        self.open_meshes = [
            self.links[k] for k, g in enumerate(self.geoms) if isinstance(g, coal.BVHModelBase) and self.solids[k] is None
        ]
        self.sphere_c = np.array([c for c, _ in self.spheres])
        self.sphere_r = np.array([r for _, r in self.spheres])
        # self pairs, by link: not one rigid body, not joined by one joint, not disabled in the SRDF
        disabled = srdf_disabled(srdf) if srdf is not None else set()
        parents = self.model.parents
        body = {}
        for link, j in zip(self.links, self.joint_of):
            body[link] = j
        names = list(dict.fromkeys(self.links))
        self.link_pairs = []
        for i, la in enumerate(names):
            for lb in names[i + 1 :]:
                ja, jb = body[la], body[lb]
                if ja == jb or parents[ja] == jb or parents[jb] == ja or frozenset((la, lb)) in disabled:
                    continue
                self.link_pairs.append((la, lb))
        by_link = {n: [k for k, link in enumerate(self.links) if link == n] for n in names}
        pairs = [(a, b) for la, lb in self.link_pairs for a in by_link[la] for b in by_link[lb]]
        self.self_pairs = np.array(pairs, dtype=np.int64).reshape(-1, 2)
        self.base_links = tuple(n for n in names if body[n] == 0)
        self.on_table = np.array([j != 0 for j in self.joint_of])
        self.set_scene(base_xyz, base_yaw, table_top, obstacles)
        self.request = coal.DistanceRequest()
        self.crequest = coal.CollisionRequest()

    def _state_map(self, robot) -> None:
        """pinocchio's q from beatguard's state vector: joint by name; a mimic joint as beatguard
        drives it (multiplier * q + offset); continuous joints (nq 2) as cos, sin."""
        model = self.model
        state = {j.name: k for k, j in enumerate(robot.joints)}
        mimic = {m.name: m for m in robot.mimics}
        self.q_rows = []  # (pin idx_q, nq, state index, multiplier, offset)
        for jid in range(1, model.njoints):
            name, joint = model.names[jid], model.joints[jid]
            if name in state:
                self.q_rows.append((joint.idx_q, joint.nq, state[name], 1.0, 0.0))
            elif name in mimic:
                m = mimic[name]
                self.q_rows.append((joint.idx_q, joint.nq, m.mimic, m.multiplier, m.offset))
            else:
                raise ValueError(f"pinocchio joint {name!r} is not a joint of beatguard's robot {robot.id!r}")
        self.n_joints = robot.n_joints

    def q_pin(self, q: np.ndarray) -> np.ndarray:
        out = self.pin.neutral(self.model)
        for idx, nq, k, mult, off in self.q_rows:
            v = mult * q[k] + off
            if nq == 1:
                out[idx] = v
            else:
                out[idx], out[idx + 1] = math.cos(v), math.sin(v)
        return out

    def set_scene(self, base_xyz, base_yaw: float, table_top: float, obstacles: list[Obstacle]) -> None:
        """Place the robot's root frame at `base_xyz` turned `base_yaw` (rad) about z, the table top at
        height `table_top`, and the scene's obstacles."""
        coal = self.coal
        self.base = np.eye(4)
        self.base[:3, :3] = _rot_rpy((0.0, 0.0, base_yaw))
        self.base[:3, 3] = base_xyz
        self.table_top = float(table_top)
        self.obstacles = list(obstacles)
        self.obst_geoms, self.obst_tf, self.obst_R, self.obst_t, self.obst_kind, self.obst_half = [], [], [], [], [], []
        for o in self.obstacles:
            if o.kind == "box":
                rot, center = _rot_rpy(o.rpy), np.asarray(o.center, dtype=float)
                geom, half, kind = coal.Box(*o.size), np.asarray(o.size) / 2, 0
            else:
                a, b = np.asarray(o.a, dtype=float), np.asarray(o.b, dtype=float)
                length = float(np.linalg.norm(b - a))
                rot, center = _frame_along((b - a) / length), 0.5 * (a + b)
                geom, half, kind = coal.Cylinder(o.radius, length), np.array([o.radius, o.radius, length / 2]), 1
            self.obst_geoms.append(geom)
            self.obst_tf.append(coal.Transform3s(rot, center))
            self.obst_R.append(rot)
            self.obst_t.append(center)
            self.obst_kind.append(kind)
            self.obst_half.append(half)
        self.obst_R = np.array(self.obst_R).reshape(-1, 3, 3)
        self.obst_t = np.array(self.obst_t).reshape(-1, 3)
        self.obst_kind = np.array(self.obst_kind, dtype=np.int64)
        self.obst_half = np.array(self.obst_half).reshape(-1, 3)

    def placements(self, q: np.ndarray) -> np.ndarray:
        """World poses (G, 4, 4) of the collision geometries at beatguard state `q`."""
        pin = self.pin
        pin.forwardKinematics(self.model, self.data, self.q_pin(q))
        pin.updateGeometryPlacements(self.model, self.data, self.cmodel, self.cdata)
        return np.array([self.base @ m.homogeneous for m in self.cdata.oMg])

    def frame_pose(self, name: str) -> np.ndarray:
        """World pose of a URDF frame (link) at the last `placements` state."""
        self.pin.updateFramePlacements(self.model, self.data)
        return self.base @ self.data.oMf[self.model.getFrameId(name)].homogeneous

    def world_vertices(self, poses: np.ndarray) -> list[np.ndarray]:
        return [v @ p[:3, :3].T + p[:3, 3] for v, p in zip(self.vertices, poses)]

    def _exact(self, gi: int, ti, gj, tj, probes=()) -> float:
        """Geometry gi (at coal transform ti) against coal geometry gj (at tj). coal tests a mesh as
        its triangles: a solid entirely inside a mesh touches none of them, so when apart, each
        probe (mesh index or None, a world point inside the other solid) is tested against the
        closed mesh's volume."""
        coal = self.coal
        d = coal.distance(self.geoms[gi], ti, gj, tj, self.request, coal.DistanceResult())
        if d < 1e-4:
            if coal.collide(self.geoms[gi], ti, gj, tj, self.crequest, coal.CollisionResult()) > 0:
                signed = not isinstance(self.geoms[gi], coal.BVHModelBase) and not isinstance(gj, coal.BVHModelBase)
                return (
                    min(d, -CONTACT) if signed else -CONTACT
                )  # a primitive pair's distance is signed; a mesh's depth is not given
            d = max(d, 0.0)
        for mesh, rot, trans, point in probes:
            if mesh is not None and mesh.contains(((np.asarray(point) - trans) @ rot)[None, :])[0]:
                return -CONTACT
        return float(d)

    def clearances(self, states: np.ndarray, cap: float = CAP) -> dict:
        """Per state (arrays of len(states)): `clearance` (min of the three kinds), `self`,
        `obstacle`, `table` (m; `cap` means ">= cap"), `pair` (names of the closest pair or "")."""
        coal = self.coal
        states = np.atleast_2d(np.asarray(states, dtype=float))
        n = len(states)
        out = {k: np.full(n, float(cap)) for k in ("clearance", "self", "obstacle", "table")}
        out["pair"] = [""] * n
        for s, q in enumerate(states):
            poses = self.placements(q)
            rot, trans = poses[:, :3, :3], poses[:, :3, 3]
            centers = np.einsum("gij,gj->gi", rot, self.sphere_c) + trans
            best, best_pair = float(cap), ""
            # table: the lowest vertex of every geometry off the base
            tmin = float(cap)
            for g in np.flatnonzero(self.on_table):
                z = self.vertices[g] @ rot[g][2] + trans[g][2]
                h = float(z.min()) - self.table_top
                if h < tmin:
                    tmin = h
                    if h < best:
                        best, best_pair = h, f"{self.links[g]} - table"
            out["table"][s] = min(tmin, cap)
            tfs = [coal.Transform3s(rot[g], trans[g]) for g in range(self.n_geoms)]

            # self
            smin = float(cap)
            if len(self.self_pairs):
                a, b = self.self_pairs[:, 0], self.self_pairs[:, 1]
                lb = np.linalg.norm(centers[a] - centers[b], axis=1) - self.sphere_r[a] - self.sphere_r[b]
                for k in np.flatnonzero(lb < cap):
                    gi, gj = int(a[k]), int(b[k])
                    probes = []
                    if self.solids[gi] is not None and lb[k] < 0:  # gj's first vertex inside gi's mesh?
                        probes.append((self.solids[gi], rot[gi], trans[gi], rot[gj] @ self.vertices[gj][0] + trans[gj]))
                    if self.solids[gj] is not None and lb[k] < 0:
                        probes.append((self.solids[gj], rot[gj], trans[gj], rot[gi] @ self.vertices[gi][0] + trans[gi]))
                    d = self._exact(gi, tfs[gi], self.geoms[gj], tfs[gj], probes)
                    if d < smin:
                        smin = d
                        if d < best:
                            best, best_pair = d, f"{self.links[gi]} - {self.links[gj]}"
            out["self"][s] = min(smin, cap)
            # obstacles
            omin = float(cap)
            if len(self.obstacles):
                local = np.einsum("oji,goj->goi", self.obst_R, centers[:, None, :] - self.obst_t[None, :, :])  # (G, O, 3)
                box = np.linalg.norm(np.maximum(np.abs(local) - self.obst_half[None], 0.0), axis=2)
                radial = np.maximum(np.linalg.norm(local[:, :, :2], axis=2) - self.obst_half[None, :, 0], 0.0)
                axial = np.maximum(np.abs(local[:, :, 2]) - self.obst_half[None, :, 2], 0.0)
                cyl = np.hypot(radial, axial)
                lb = np.where(self.obst_kind[None, :] == 0, box, cyl) - self.sphere_r[:, None]
                for g, o in zip(*np.nonzero(lb < cap)):
                    probes = []
                    if self.solids[g] is not None and lb[g, o] < 0:  # the obstacle's centre inside the mesh?
                        probes.append((self.solids[g], rot[g], trans[g], self.obst_t[o]))
                    d = self._exact(int(g), tfs[int(g)], self.obst_geoms[o], self.obst_tf[o], probes)
                    if d < omin:
                        omin = d
                        if d < best:
                            best, best_pair = d, f"{self.links[g]} - {self.obstacles[o].name}"
            out["obstacle"][s] = min(omin, cap)
            out["clearance"][s] = min(best, cap)
            out["pair"][s] = best_pair
        return out


def _solid(g):
    """A coal BVH mesh as a closed trimesh (for inside tests), or None when it is not closed."""
    import trimesh

    faces = np.array([[g.tri_indices(i)[k] for k in range(3)] for i in range(g.num_tris)], dtype=np.int64)
    mesh = trimesh.Trimesh(np.array(g.vertices(), dtype=float), faces, process=True)
    return mesh if mesh.is_watertight else None


def _frame_along(z: np.ndarray) -> np.ndarray:
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _sphere_points(r: float) -> np.ndarray:
    g = np.random.default_rng(0).normal(size=(200, 3))
    return r * g / np.linalg.norm(g, axis=1, keepdims=True)


def _cylinder_points(r: float, half: float) -> np.ndarray:
    phi = np.linspace(0, 2 * math.pi, 64, endpoint=False)
    ring = np.column_stack([r * np.cos(phi), r * np.sin(phi)])
    return np.vstack([np.column_stack([ring, np.full(64, z)]) for z in (-half, half)])


# --------------------------------------------------------------------------------------------
# Placement agreement: beatguard's shapes must contain the true vertices
# --------------------------------------------------------------------------------------------


def _outside(shape, p: np.ndarray) -> np.ndarray:
    """How far (m) each point lies outside a beatguard `WorldShape` (<= 0 inside); None for an
    unknown kind."""
    kind = shape.kind
    if kind in ("capsule", "cylinder"):
        a, b = np.asarray(shape.a), np.asarray(shape.b)
        ab = b - a
        L2 = float(ab @ ab)
        t = np.clip(((p - a) @ ab) / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(p))
        if kind == "capsule":
            return np.linalg.norm(p - (a + t[:, None] * ab), axis=1) - shape.radius
        s = ((p - a) @ ab) / math.sqrt(L2)
        radial = np.linalg.norm((p - a) - np.outer(s / math.sqrt(L2), ab), axis=1) - shape.radius
        axial = np.maximum(-s, s - math.sqrt(L2))
        return np.maximum(radial, axial)
    if kind == "sphere":
        return np.linalg.norm(p - np.asarray(shape.center), axis=1) - shape.radius
    if kind == "box":
        local = (p - np.asarray(shape.center)) @ np.asarray(shape.axes).T
        return (np.abs(local) - np.asarray(shape.half_extents)).max(axis=1)
    points = getattr(shape, "points", None)
    if kind == "hull" and points is not None:
        from scipy.spatial import ConvexHull

        eq = ConvexHull(np.asarray(points)).equations
        return (p @ eq[:, :3].T + eq[:, 3]).max(axis=1)
    return None


def agreement(cell, truth: Truth, states: np.ndarray) -> dict:
    """At each state: every true vertex inside beatguard's shapes of its link; named frames equal."""
    from beatguard import frame_poses, world_shapes

    robot = cell.robots[0].robot
    offset = 1  # frame 0 is the world; the first robot's frames follow
    worst, outside, checked, unknown, frame_err = -np.inf, 0, 0, set(), 0.0
    worst_at = ""
    for q in states:
        shapes = world_shapes(cell, q)
        by_link: dict[str, list] = {}
        for s in shapes:
            if s.name.startswith(ROBOT_INSTANCE + "/"):
                by_link.setdefault(s.name[len(ROBOT_INSTANCE) + 1 :], []).append(s)
        poses = truth.placements(q)
        for g, v in enumerate(truth.world_vertices(poses)):
            link = truth.links[g]
            mine = by_link.get(link)
            if not mine:
                unknown.add(f"{link}: no beatguard shape")
                continue
            dists = []
            for s in mine:
                d = _outside(s, v)
                if d is None:
                    unknown.add(f"{link}: shape kind {s.kind}")
                else:
                    dists.append(d)
            if not dists:
                continue
            excess = np.min(dists, axis=0)
            checked += len(v)
            outside += int((excess > AGREEMENT_TOLERANCE).sum())
            if excess.max() > worst:
                worst, worst_at = float(excess.max()), link
        fp = frame_poses(cell, q)
        for name, index, pose in robot.named_frames:
            try:
                ours = fp[offset + index] @ pose.matrix()
                frame_err = max(frame_err, float(np.abs(ours - truth.frame_pose(name)).max()))
            except Exception:  # a frame pinocchio does not know
                continue
    return {
        "states": len(states),
        "vertices_checked": checked,
        "vertices_outside": outside,
        "worst_excess_m": worst,
        "worst_link": worst_at,
        "frame_error_m": frame_err,
        "not_checked": sorted(unknown),
    }


# --------------------------------------------------------------------------------------------
# States, verdicts, plans
# --------------------------------------------------------------------------------------------


def near_states(truth: Truth, lower, upper, want: int, rng, pool: int) -> tuple[np.ndarray, np.ndarray, list, float]:
    """Up to `want` states with true clearance in [0, NEAR): from `pool` random states, then by
    bisection between a clear and a colliding pool state to a clearance drawn in [2 mm, NEAR).
    Returns the states, their truth clearances and the truth time per state (s)."""
    t0 = time.perf_counter()
    calls = 0
    qs = rng.uniform(lower, upper, size=(pool, len(lower)))
    out = truth.clearances(qs)
    c = out["clearance"]
    calls += len(qs)
    keep = np.flatnonzero((c >= 0.0) & (c < NEAR))[:want]
    states, clear, pairs = list(qs[keep]), list(c[keep]), [out["pair"][i] for i in keep]
    free, hit = qs[c >= NEAR], qs[c < 0.0]
    tries = 0
    while len(states) < want and len(free) and len(hit) and tries < 4 * want:
        tries += 1
        a, b = free[rng.integers(len(free))], hit[rng.integers(len(hit))]
        target = rng.uniform(0.002, NEAR)
        lo, hi = 0.0, 1.0  # clear at lo, colliding at hi
        for _ in range(14):
            mid = 0.5 * (lo + hi)
            got = truth.clearances(a + mid * (b - a))
            d = float(got["clearance"][0])
            calls += 1
            if d >= target:
                lo = mid
            elif d < 0:
                hi = mid
            else:
                states.append(a + mid * (b - a))
                clear.append(d)
                pairs.append(got["pair"][0])
                break
    dt = (time.perf_counter() - t0) / max(calls, 1)
    return np.array(states).reshape(-1, len(lower)), np.array(clear), pairs, dt


def _pair_kind(cell, p: int) -> str:
    a, b = cell.pair_names[p]
    if "platform" in (a, b):
        return "platform"
    if a.startswith("obstacle/") or b.startswith("obstacle/"):
        return "obstacle"
    return "self"


@dataclass
class RobotRun:
    robot: str
    margin: float
    records: list = field(default_factory=list)  # per state: dict(scene, truth, bg distance/status per margin)
    plans: list = field(default_factory=list)
    agreement: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    cylinder_fallbacks: list = field(default_factory=list)  # per scene whose cylinders were written as capsules: why
    timing: dict = field(default_factory=dict)


def _beatguard(cell, states: np.ndarray, options=None) -> dict:
    from beatguard import CheckMode, CheckStatus, check_batch

    t0 = time.perf_counter()
    batch = check_batch(cell, states, mode=CheckMode.MINIMUM, options=options)
    dt = time.perf_counter() - t0
    valid = batch.status == int(CheckStatus.VALID)
    kinds = [_pair_kind(cell, int(p)) if p >= 0 else "" for p in batch.pair]
    return {"valid": valid, "distance": batch.distance, "kind": kinds, "seconds": dt}


def _dense_truth(truth: Truth, result) -> float:
    """The smallest true clearance along an approved plan's timed trajectory, sampled every DENSE_DT."""
    timed = result.timed
    times = np.append(np.arange(0.0, timed.duration, DENSE_DT), timed.duration)
    q, _, _ = timed.sample(times)
    return float(truth.clearances(q)["clearance"].min())


def run_robot(
    name: str,
    *,
    scenes: int,
    states: int,
    plans: int,
    seed: int,
    margin: float = MARGIN,
    time_limit: float = 2.0,
    mount: float = MOUNT,
    table_top: float = TABLE_TOP,
    robot_file: Path | None = None,
    families: tuple[str, ...] = FAMILIES,
    agreement_states: int = 5,
    progress=None,
) -> RobotRun:
    """Every measurement of one robot (module docstring). `robot_file`: beatguard's robot file to
    measure instead of the imported one (a test's shrunken robot)."""
    from beatguard import QueryOptions, load_robot
    from beatguard.planning import plan

    spec = ROBOTS[name]
    share = robot_data_share()
    urdf, srdf = robot_paths(spec, share)
    t0 = time.perf_counter()
    robot_file = Path(robot_file) if robot_file is not None else imported_robot(spec, share)
    run = RobotRun(name, margin)
    run.timing["import_s"] = time.perf_counter() - t0
    robot = load_robot(robot_file)
    folder = Path(tempfile.mkdtemp(prefix=f"beatguard-scenes-{name}-"))
    truth_time, truth_n, bg_time, bg_n = 0.0, 0, 0.0, 0
    plan_candidates = []  # (scene index, cell, scene, clear states, near flags, truly clear count)
    truth = None
    for k in range(scenes):
        family = families[k % len(families)]
        scene = make_scene(family, [seed, zlib_id(name), k], table_top=table_top, mount=mount)
        if truth is None:
            truth = Truth(urdf, share, srdf, robot)
        truth.set_scene(scene.base_xyz, scene.base_yaw, scene.table_top, scene.obstacles)
        cell, cyl = load_scene_cell(
            scene, robot_file, folder, margin=margin, base_link_names=truth.base_links, name=f"{name}-{family}-{k}"
        )
        if cyl != "cylinder":
            run.cylinder_fallbacks.append(cyl.split(": ", 1)[-1].rstrip(")"))
        if k == 0:
            run.self_pairs_diff = _self_pair_diff(cell, truth)
            run.robot_file = str(robot_file)
            run.shapes_per_link = {
                n: sum(1 for s in robot.links if s.name == n) for n in dict.fromkeys(s.name for s in robot.links)
            }
            if truth.open_meshes:
                run.notes.append(f"meshes not closed (no inside test for solids within them): {', '.join(truth.open_meshes)}")
        rng = np.random.default_rng([seed, zlib_id(name), k, 1])
        lower, upper = cell.lower, cell.upper
        if agreement_states:
            run.agreement.append(agreement(cell, truth, rng.uniform(lower, upper, size=(agreement_states, cell.n_joints))))
        rand = rng.uniform(lower, upper, size=(states, cell.n_joints))
        t1 = time.perf_counter()
        rand_truth = truth.clearances(rand)
        truth_time += time.perf_counter() - t1
        truth_n += len(rand)
        near, near_c, near_pairs, near_dt = near_states(truth, lower, upper, states, rng, pool=4 * states)
        qs = np.vstack([rand, near]) if len(near) else rand
        tc = np.concatenate([rand_truth["clearance"], near_c])
        pairs = rand_truth["pair"] + near_pairs
        is_near = np.r_[np.zeros(len(rand), bool), np.ones(len(near), bool)]
        verdicts = {}
        for m in (margin, 0.0):
            verdicts[m] = _beatguard(cell, qs, None if m == margin else QueryOptions(margin=m))
            bg_time += verdicts[m]["seconds"]
            bg_n += len(qs)
        for i in range(len(qs)):
            bg = {m: (bool(v["valid"][i]), float(v["distance"][i]), v["kind"][i]) for m, v in verdicts.items()}
            run.records.append(
                {
                    "scene": k,
                    "family": family,
                    "near": bool(is_near[i]),
                    "truth": float(tc[i]),
                    "q": qs[i].tolist(),
                    "truth_pair": pairs[i],
                    "bg": bg,
                }
            )
        ok = (tc >= margin + TIGHT_SLACK) & verdicts[margin]["valid"]
        plan_candidates.append((k, cell, scene, qs[ok], is_near[ok], int((tc >= margin + TIGHT_SLACK).sum())))
        if progress:
            progress(f"{name}: scene {k + 1}/{scenes} ({family}, {len(scene.obstacles)} obstacles): {len(qs)} states")
    run.timing["truth_us_per_state"] = 1e6 * truth_time / max(truth_n, 1)
    run.timing["beatguard_us_per_state"] = 1e6 * bg_time / max(bg_n, 1)
    # plans: spread over the scenes, a goal near the scene when possible
    rng = np.random.default_rng([seed, zlib_id(name), 99])
    usable = [c for c in plan_candidates if len(c[3]) >= 2]
    plan_s = []
    for p in range(plans if usable else 0):
        k, cell, scene, qs, near, _ = usable[p % len(usable)]
        truth.set_scene(scene.base_xyz, scene.base_yaw, scene.table_top, scene.obstacles)
        near_idx, far_idx = np.flatnonzero(near), np.flatnonzero(~near)
        gi = int(rng.choice(near_idx)) if len(near_idx) and p % 2 == 0 else int(rng.integers(len(qs)))
        si = int(rng.choice(far_idx)) if len(far_idx) else int(rng.integers(len(qs)))
        if si == gi:
            si = (gi + 1) % len(qs)
        t1 = time.perf_counter()
        result = plan(cell, qs[si], qs[gi], time_limit=time_limit, seed=p + 1)
        plan_s.append(time.perf_counter() - t1)
        rec = {
            "scene": k,
            "status": str(result.status),
            "reason": result.reason,
            "goal_near": bool(near[gi]),
            "plan_ms": result.timing_ms.get("total"),
        }
        if result.approval is not None and result.approval.approved:
            t1 = time.perf_counter()
            rec["truth_min_clearance"] = _dense_truth(truth, result)
            rec["dense_check_s"] = time.perf_counter() - t1
            rec["duration_s"] = result.timed.duration
            rec["beatguard_min_distance"] = result.approval.min_distance
        run.plans.append(rec)
        if progress:
            progress(f"{name}: plan {p + 1}/{plans}: {rec['status']}")
    run.plannable = [(c[5], len(c[3])) for c in plan_candidates]
    shutil.rmtree(folder, ignore_errors=True)  # the scenes' cell files (the cells stay loaded)
    run.timing["plan_s_median"] = float(np.median(plan_s)) if plan_s else None
    return run


def zlib_id(name: str) -> int:
    import zlib

    return zlib.crc32(name.encode())


def _self_pair_diff(cell, truth: Truth) -> dict:
    """Self pairs beatguard checks against those the truth checks (by link name)."""
    prefix = ROBOT_INSTANCE + "/"
    ours = set()
    for a, b in cell.pair_names:
        if a.startswith(prefix) and b.startswith(prefix):
            ours.add(frozenset((a[len(prefix) :], b[len(prefix) :])))
    theirs = {frozenset(p) for p in truth.link_pairs}
    return {"beatguard_only": sorted(sorted(p) for p in ours - theirs), "truth_only": sorted(sorted(p) for p in theirs - ours)}


def summarize(run: RobotRun) -> dict:
    out = {
        "robot": run.robot,
        "note": ROBOTS[run.robot].note,
        "states": len(run.records),
        "near_states": sum(r["near"] for r in run.records),
        "margins": {},
    }
    truth = np.array([r["truth"] for r in run.records])
    out["truth_colliding"] = int((truth < 0).sum())
    for m in (run.margin, 0.0):
        valid = np.array([r["bg"][m][0] for r in run.records], dtype=bool)
        unsound = valid & (truth < m)
        clear = truth >= m + TIGHT_SLACK
        lost: dict[str, int] = {}
        for r, c, v in zip(run.records, clear, valid):
            if c and not v:
                lost[r["bg"][m][2] or "?"] = lost.get(r["bg"][m][2] or "?", 0) + 1
        by_family = {}
        for fam in FAMILIES:
            sel = np.array([r["family"] == fam for r in run.records], dtype=bool) & clear
            if sel.any():
                by_family[fam] = float(valid[sel].mean())
        out["margins"][f"{m:g}"] = {
            "soundness_violations": int(unsound.sum()),
            "unsound_examples": [
                {
                    "truth": run.records[i]["truth"],
                    "beatguard": run.records[i]["bg"][m][1],
                    "pair": run.records[i]["truth_pair"],
                    "scene": run.records[i]["scene"],
                    "q": run.records[i]["q"],
                }
                for i in np.flatnonzero(unsound)[:5]
            ],
            "truly_clear": int(clear.sum()),
            "tightness": float(valid[clear].mean()) if clear.any() else None,
            "tightness_by_family": by_family,
            "lost_to": lost,
            "beatguard_valid": int(valid.sum()),
        }
    approved = [p for p in run.plans if p["status"] == "approved"]
    clear_total = sum(a for a, _ in getattr(run, "plannable", []))
    accepted = sum(b for _, b in getattr(run, "plannable", []))
    out["plans"] = {
        "attempted": len(run.plans),
        "approved": len(approved),
        "approved_fraction": len(approved) / len(run.plans) if run.plans else None,
        "statuses": {s: sum(p["status"] == s for p in run.plans) for s in sorted({p["status"] for p in run.plans})},
        "plans_touching": sum(p["truth_min_clearance"] < run.margin for p in approved),
        "plans_touching_margin0": sum(p["truth_min_clearance"] < 0 for p in approved),
        "min_truth_clearance": min((p["truth_min_clearance"] for p in approved), default=None),
        "plannable_pair_fraction": (accepted / clear_total) ** 2 if clear_total else None,
        "detail": run.plans,
    }
    ag = run.agreement
    out["agreement"] = {
        "states": sum(a["states"] for a in ag),
        "vertices_checked": sum(a["vertices_checked"] for a in ag),
        "vertices_outside": sum(a["vertices_outside"] for a in ag),
        "worst_excess_m": max((a["worst_excess_m"] for a in ag), default=None),
        "worst_link": max(ag, key=lambda a: a["worst_excess_m"])["worst_link"] if ag else "",
        "frame_error_m": max((a["frame_error_m"] for a in ag), default=None),
        "not_checked": sorted({u for a in ag for u in a["not_checked"]}),
    }
    out["self_pairs_diff"] = getattr(run, "self_pairs_diff", None)
    out["robot_file"] = getattr(run, "robot_file", None)
    out["shapes_per_link"] = getattr(run, "shapes_per_link", None)
    out["obstacle_cylinders"] = "cylinder"
    out["notes"] = list(run.notes)
    if run.cylinder_fallbacks:
        out["obstacle_cylinders"] = "capsule"
        why = run.cylinder_fallbacks[0]
        out["notes"].append(
            f"obstacle cylinders written as covering capsules (same from, to, radius) in "
            f"{len(run.cylinder_fallbacks)} scenes: the loader refused cylinders ({why})"
        )
    out["timing"] = run.timing
    return out


def soundness_failures(summary: dict) -> int:
    """States beatguard calls valid that are not, at either margin, plus approved plans touching in truth."""
    return sum(m["soundness_violations"] for m in summary["margins"].values()) + summary["plans"]["plans_touching"]


def _fmt(v, pct=False) -> str:
    if v is None:
        return "-"
    if pct:
        return f"{100 * v:.1f} %"
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def table(report: dict) -> str:
    lines = [
        f"beatguard bench scenes: seed {report['seed']}, {report['scenes']} scenes x {report['states']} random "
        f"(+ up to {report['states']} near) states per robot, {report['plans']} plans, margin {report['margin']} m, "
        f"table top {report['table_top']} m, mount {report['mount']} m",
        "",
    ]
    for s in report["robots"].values():
        lines.append(f"{s['robot']}: {s['note']}")
        lines.append(f"  states {s['states']} ({s['near_states']} near the scene, {s['truth_colliding']} colliding in truth)")
        a = s["agreement"]
        lines.append(
            f"  placement agreement: {a['vertices_outside']} of {a['vertices_checked']} true vertices outside "
            f"beatguard's shapes at {a['states']} states (worst {_fmt(a['worst_excess_m'])} m, {a['worst_link']}); "
            f"frame error {_fmt(a['frame_error_m'])} m"
        )
        if a["not_checked"]:
            lines.append(f"    not checked: {', '.join(a['not_checked'])}")
        diff = s["self_pairs_diff"]
        if diff and (diff["beatguard_only"] or diff["truth_only"]):
            lines.append(f"  self pairs differ: beatguard only {diff['beatguard_only']}, truth only {diff['truth_only']}")
        lines.append(
            f"  {'margin':>8} {'unsound':>8} {'clear':>7} {'tightness':>10}  lost to (beatguard's closest pair)   by family"
        )
        for m, r in s["margins"].items():
            lost = ", ".join(f"{k} {v}" for k, v in sorted(r["lost_to"].items())) or "-"
            fam = ", ".join(f"{k} {_fmt(v, True)}" for k, v in r["tightness_by_family"].items())
            lines.append(
                f"  {m:>8} {r['soundness_violations']:>8} {r['truly_clear']:>7} {_fmt(r['tightness'], True):>10}  "
                f"{lost:<35} {fam}"
            )
        p = s["plans"]
        if not p["attempted"]:
            lines.append("  plans: none (no scene has two truly clear states that beatguard accepts)")
        else:
            lines.append(
                f"  plans: {p['approved']}/{p['attempted']} approved {p['statuses']}; approved touching in truth "
                f"(< margin) {p['plans_touching']}, in contact {p['plans_touching_margin0']}; smallest true clearance "
                f"along approved {_fmt(p['min_truth_clearance'])} m; truly clear pairs beatguard accepts at both ends "
                f"{_fmt(p['plannable_pair_fraction'], True)}"
            )
        t = s["timing"]
        lines.append(
            f"  timing: truth {t['truth_us_per_state']:.0f} us/state, beatguard {t['beatguard_us_per_state']:.1f} "
            f"us/state (batch), plan median {_fmt(t['plan_s_median'])} s, import {t['import_s']:.1f} s"
        )
        for note in s["notes"]:
            lines.append(f"  note: {note}")
        lines.append("")
    lines.append(f"wall time {report['wall_s']:.1f} s")
    return "\n".join(lines)


def measure(
    robots=("ur5", "panda"),
    *,
    scenes: int = 4,
    states: int = 40,
    plans: int = 4,
    seed: int = 1,
    margin: float = MARGIN,
    time_limit: float = 2.0,
    mount: float = MOUNT,
    table_top: float = TABLE_TOP,
    progress=None,
    robot_files: dict | None = None,
    families: tuple[str, ...] = FAMILIES,
    agreement_states: int = 5,
) -> dict:
    t0 = time.perf_counter()
    report = {
        "seed": seed,
        "scenes": scenes,
        "states": states,
        "plans": plans,
        "margin": margin,
        "mount": mount,
        "table_top": table_top,
        "time_limit": time_limit,
        "machine": _platform.machine(),
        "cpus": os.cpu_count(),
        "robots": {},
    }
    for name in robots:
        run = run_robot(
            name,
            scenes=scenes,
            states=states,
            plans=plans,
            seed=seed,
            margin=margin,
            time_limit=time_limit,
            mount=mount,
            table_top=table_top,
            progress=progress,
            families=families,
            robot_file=(robot_files or {}).get(name),
            agreement_states=agreement_states,
        )
        report["robots"][name] = summarize(run)
    report["wall_s"] = time.perf_counter() - t0
    return report


def parse_args(argv):
    p = argparse.ArgumentParser(prog="beatguard bench scenes", description=__doc__.split("\n")[0])
    p.add_argument("--robots", default="ur5,panda", help="comma-separated: " + ", ".join(ROBOTS))
    p.add_argument("--scenes", type=int, default=4, help="scenes per robot (the families in turn)")
    p.add_argument("--states", type=int, default=40, help="random states per scene (and up to as many near the scene)")
    p.add_argument("--plans", type=int, default=4, help="plans per robot")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--margin", type=float, default=MARGIN, help="the cell margin, m (also measured at 0)")
    p.add_argument("--time-limit", type=float, default=2.0, help="planning time limit, s")
    p.add_argument("--mount", type=float, default=MOUNT, help="robot root frame above the table top, m")
    p.add_argument("--table-top", type=float, default=TABLE_TOP, help="table top height, m")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    args.robots = tuple(r.strip() for r in args.robots.split(",") if r.strip())
    for r in args.robots:
        if r not in ROBOTS:
            p.error(f"--robots: unknown robot {r!r} (choose from {', '.join(ROBOTS)})")
    return args


def main(argv=None) -> int:
    """Exit status 0, or 1 when beatguard called a state valid that is not, or approved a motion that touches."""
    args = parse_args(sys.argv[1:] if argv is None else argv)

    def progress(msg):
        print(msg, file=sys.stderr, flush=True)

    report = measure(
        args.robots,
        scenes=args.scenes,
        states=args.states,
        plans=args.plans,
        seed=args.seed,
        margin=args.margin,
        time_limit=args.time_limit,
        mount=args.mount,
        table_top=args.table_top,
        progress=progress,
    )
    if args.json:
        print(json.dumps(report, indent=1, default=float))
    else:
        print(table(report))
    return 1 if any(soundness_failures(s) for s in report["robots"].values()) else 0


if __name__ == "__main__":
    sys.exit(main())
