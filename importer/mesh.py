"""Meshes for the importers: loading (trimesh), a link's collision geometry as one vertex set,
its covering fit, the fit table, and the `[[obstacles]]` entry of `beatguard import mesh`.

A link's collision geometry (URDF `<collision>` elements, each with an origin in the link frame)
becomes one vertex set whose convex hull covers every element:
- a mesh: its vertices, scaled (URDF `<mesh scale>`) and placed by the origin;
- a box: its 8 corners;
- a cylinder: a regular prism CIRCUMSCRIBED about it (points sampled on the circle would cut
  its rim off): `CYLINDER_SIDES` sides whose corners lie at radius / cos(pi / sides), so the
  polygon holds the circle; corners at both end faces;
- a sphere: the vertices of a polyhedron circumscribed about it (an icosahedron subdivided
  twice, scaled by 1 / its inradius, so every face plane lies outside the sphere).
`fit_vertices` (beatguard.importer.fit) then covers that set, so it covers every element. A link
whose only geometry is one box or one sphere keeps that shape exactly (unless another kind is
asked for).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from beatguard._core.layout import HULL_MAX_VERTICES
from beatguard.errors import BadInput

from .fit import KINDS, Fit, fit_vertices, rpy_from_rotation

__all__ = [
    "CYLINDER_SIDES",
    "Element",
    "element_vertices",
    "elements_of_urdf_link",
    "exact_fit",
    "fit_link",
    "fit_table",
    "link_entry",
    "link_vertices",
    "load_vertices",
    "obstacle_entry",
    "sha256_of",
]

CYLINDER_SIDES = 32  # sides of the prism circumscribed about a cylinder (radius x 1.0048)
ELEMENT_KINDS = ("mesh", "box", "cylinder", "sphere")


@dataclass(frozen=True)
class Element:
    """One collision element of a link: `kind` "mesh" (`path`, `scale` (3,)), "box" (`size` (3,)
    full edge lengths), "cylinder" (`radius`, `length`, along its own z) or "sphere" (`radius`);
    `origin` (4, 4) places it in the link frame (URDF `<origin>`). Lengths in m. `label` names it
    in error messages."""

    kind: str
    origin: np.ndarray = field(default_factory=lambda: np.eye(4))
    path: str | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    size: tuple[float, float, float] | None = None
    radius: float | None = None
    length: float | None = None
    label: str = ""


def sha256_of(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def load_vertices(path: str | Path, scale=1.0, *, label: str | None = None) -> np.ndarray:
    """The vertices (N, 3) of a mesh file (STL, OBJ, PLY, ...; DAE with pycollada), times `scale`
    (a number or one per axis). BadInput naming the file: missing, not a mesh, no vertices, a
    non-finite vertex."""
    return load_mesh(path, scale, label=label)[0]


def load_mesh(path: str | Path, scale=1.0, *, label: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The vertices (N, 3), times `scale`, and triangles (M, 3) of a mesh file; see load_vertices."""
    label = label or str(path)
    target = Path(path)
    if not target.exists():
        raise BadInput(f"{label}: no such file", field="mesh")
    if target.is_dir():
        raise BadInput(f"{label}: is a directory, not a mesh file", field="mesh")
    try:
        import trimesh
    except ImportError as exc:
        raise BadInput(f"meshes need the import extra: pip install 'beatguard[import]' ({exc})", field="mesh") from None
    try:
        loaded = trimesh.load(str(target), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many kinds for files it cannot read
        raise BadInput(f"{label}: not a mesh trimesh can read ({type(exc).__name__}: {exc})", field="mesh") from None
    vertices = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))), dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(getattr(loaded, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
    if len(vertices) == 0:
        raise BadInput(f"{label}: the mesh has no vertices", field="mesh")
    finite = np.all(np.isfinite(vertices), axis=1)
    if not finite.all():
        k = int(np.flatnonzero(~finite)[0])
        raise BadInput(f"{label}: vertex {k} is not finite: {vertices[k].tolist()}", field="mesh")
    factor = np.broadcast_to(np.asarray(scale, dtype=np.float64), (3,))
    if not (np.all(np.isfinite(factor)) and np.all(factor != 0.0)):
        raise BadInput(f"{label}: scale must be finite and non-zero, got {np.asarray(scale).tolist()}", field="scale")
    return vertices * factor, faces


def _unit_icosphere_circumscribed() -> np.ndarray:
    """Vertices of a polyhedron that holds the unit ball: an icosahedron subdivided twice
    (vertices on the unit sphere), scaled by 1 / its inradius."""
    from scipy.spatial import ConvexHull

    t = (1.0 + math.sqrt(5.0)) / 2.0
    verts = [
        (-1, t, 0),
        (1, t, 0),
        (-1, -t, 0),
        (1, -t, 0),
        (0, -1, t),
        (0, 1, t),
        (0, -1, -t),
        (0, 1, -t),
        (t, 0, -1),
        (t, 0, 1),
        (-t, 0, -1),
        (-t, 0, 1),
    ]
    points = np.array(verts, dtype=np.float64)
    points /= np.linalg.norm(points, axis=1, keepdims=True)
    for _ in range(2):
        faces = ConvexHull(points).simplices
        mids = np.array([points[i] + points[j] for f in faces for i, j in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))])
        points = np.unique(np.vstack([points, mids / np.linalg.norm(mids, axis=1, keepdims=True)]), axis=0)
    inradius = float(np.min(-ConvexHull(points).equations[:, 3]))
    return points / inradius * (1.0 + 1e-12)


def element_vertices(element: Element) -> np.ndarray:
    """The vertex set (N, 3) in the link frame whose convex hull holds the element (module docstring)."""
    label = element.label or element.kind
    if element.kind == "mesh":
        local = load_vertices(element.path, element.scale, label=f"{label}: {element.path}")
    elif element.kind == "box":
        half = 0.5 * np.asarray(element.size, dtype=np.float64)
        local = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64) * half
    elif element.kind == "cylinder":
        angles = 2.0 * math.pi * np.arange(CYLINDER_SIDES) / CYLINDER_SIDES
        rim = element.radius / math.cos(math.pi / CYLINDER_SIDES) * (1.0 + 1e-12)
        ring = np.column_stack([rim * np.cos(angles), rim * np.sin(angles)])
        h = 0.5 * element.length
        local = np.vstack([np.column_stack([ring, np.full(len(ring), -h)]), np.column_stack([ring, np.full(len(ring), h)])])
    elif element.kind == "sphere":
        local = _unit_icosphere_circumscribed() * element.radius
    else:
        raise BadInput(
            f"{label}: unknown collision element kind {element.kind!r}; expected {', '.join(ELEMENT_KINDS)}", field="collision"
        )
    origin = np.asarray(element.origin, dtype=np.float64)
    return local @ origin[:3, :3].T + origin[:3, 3]


def elements_of_urdf_link(link, resolve) -> list[Element]:
    """The collision elements of a yourdfpy `Link`; `resolve(filename)` gives a mesh's local path
    (`package://` names resolved by the caller)."""
    elements = []
    for k, collision in enumerate(link.collisions):
        origin = np.eye(4) if collision.origin is None else np.asarray(collision.origin, dtype=np.float64)
        geometry, label = collision.geometry, f"link {link.name!r} collision {k}"
        if geometry.mesh is not None:
            scale = geometry.mesh.scale
            scale = (1.0, 1.0, 1.0) if scale is None else tuple(np.broadcast_to(np.asarray(scale, dtype=np.float64), (3,)))
            elements.append(Element("mesh", origin, path=resolve(geometry.mesh.filename), scale=scale, label=label))
        elif geometry.box is not None:
            elements.append(Element("box", origin, size=tuple(float(v) for v in geometry.box.size), label=label))
        elif geometry.cylinder is not None:
            elements.append(
                Element(
                    "cylinder",
                    origin,
                    radius=float(geometry.cylinder.radius),
                    length=float(geometry.cylinder.length),
                    label=label,
                )
            )
        elif geometry.sphere is not None:
            elements.append(Element("sphere", origin, radius=float(geometry.sphere.radius), label=label))
        else:
            raise BadInput(f"{label}: no geometry (expected mesh, box, cylinder or sphere)", field="collision")
    return elements


def link_vertices(elements: list[Element]) -> np.ndarray:
    """The union of the elements' vertex sets, in the link frame (N, 3), m."""
    return np.vstack([element_vertices(e) for e in elements])


def exact_fit(element: Element) -> Fit:
    """A box, sphere or cylinder element as its own shape (no inflation: the primitive is the
    geometry; a cylinder's `a`, `b` are its cap centres)."""
    origin = np.asarray(element.origin, dtype=np.float64)
    center = origin[:3, 3].copy()
    if element.kind == "sphere":
        r = float(element.radius)
        volume = 4.0 / 3.0 * math.pi * r**3
        return Fit(
            kind="sphere",
            a=None,
            b=None,
            radius=r,
            center=center,
            rpy=None,
            size=None,
            volume=volume,
            hull_volume=volume,
            largest_vertex_distance=r,
            n_vertices=0,
            exact=True,
        )
    if element.kind == "cylinder":
        r, h = float(element.radius), 0.5 * float(element.length)
        a, b = origin[:3, :3] @ np.array([0.0, 0.0, -h]) + center, origin[:3, :3] @ np.array([0.0, 0.0, h]) + center
        volume = math.pi * r * r * 2.0 * h
        return Fit(
            kind="cylinder",
            a=a,
            b=b,
            radius=r,
            center=None,
            rpy=None,
            size=None,
            volume=volume,
            hull_volume=volume,
            largest_vertex_distance=0.0,
            n_vertices=0,
            exact=True,
        )
    if element.kind != "box":
        raise ValueError(f"only a box, a sphere or a cylinder is kept exactly, not a {element.kind}")
    size = np.asarray(element.size, dtype=np.float64)
    volume = float(np.prod(size))
    return Fit(
        kind="box",
        a=None,
        b=None,
        radius=None,
        center=center,
        rpy=rpy_from_rotation(origin[:3, :3]),
        size=size,
        volume=volume,
        hull_volume=volume,
        largest_vertex_distance=0.0,
        n_vertices=8,
        exact=True,
    )


def fit_link(elements: list[Element], kind: str | None = None) -> Fit:
    """The link's shape: with `kind` None, the one box or sphere kept exactly when it is the
    link's only element, else a covering capsule; with `kind` ("capsule", "box", "sphere") that
    covering fit of the union. Lengths in the link frame, m."""
    if not elements:
        raise ValueError("a link without collision elements has no shape")
    if kind is not None and kind not in KINDS:
        raise BadInput(f"unknown shape {kind!r}; expected one of {', '.join(KINDS)}", field="shape")
    if len(elements) == 1 and elements[0].kind in ("box", "sphere") and kind in (None, elements[0].kind):
        return exact_fit(elements[0])
    return fit_vertices(link_vertices(elements), kind or "capsule")


def fit_table(rows: list[tuple[str, Fit]], prefix: str = "") -> str:
    """The fit table: link, shape, radius, length, volume ratio (shape / convex hull), largest
    vertex distance (capsule, sphere: <= radius; box: the largest "inflation needed", <= 0), box
    size. Lengths in m; one line per row, each starting with `prefix` (e.g. "# " for TOML)."""
    header = ("link", "shape", "radius", "length", "volume/hull", "largest vertex distance", "box size")
    lines = [header]
    for name, fit in rows:
        ratio = "exact" if fit.exact else f"{fit.volume_ratio:.3f}"
        lines.append(
            (
                name,
                fit.kind,
                f"{fit.radius:.6f}" if fit.radius is not None else "-",
                f"{fit.length:.6f}" if fit.kind == "capsule" else "-",
                ratio,
                f"{fit.largest_vertex_distance:.6f}",
                " x ".join(f"{v:.6f}" for v in fit.size) if fit.kind == "box" else "-",
            )
        )
    widths = [max(len(row[k]) for row in lines) for k in range(len(header))]
    return "\n".join(prefix + "  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in lines)


def _toml_vector(values) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


def link_entry(name: str, fit: Fit, frame: str | int, *, angle_unit: str = "rad") -> str:
    """The `[[links]]` entry of a robot file (docs/ROBOT_FORMAT.md) for a shape fitted in the
    frame `frame` (a URDF link name, or a DH frame index): capsule or cylinder `from`/`to` (a
    cylinder's cap centres) in that frame, hull `frame` + `points`,
    box or sphere `frame` + `xyz` (+ `rpy` in `angle_unit`, `size`). Lengths in m, full precision."""
    frame_text = _toml_string(frame) if isinstance(frame, str) else str(int(frame))
    lines = ["[[links]]", f"name = {_toml_string(name)}", f'shape = "{fit.kind}"']
    if fit.kind == "hull":
        lines += [f"frame = {frame_text}", "points = [", *[f"    {_toml_vector(p)}," for p in fit.points], "]"]
    elif fit.kind in ("capsule", "cylinder"):
        lines += [
            f"radius = {fit.radius!r}",
            f"from = {{ frame = {frame_text}, xyz = {_toml_vector(fit.a)} }}",
            f"to = {{ frame = {frame_text}, xyz = {_toml_vector(fit.b)} }}",
        ]
    else:
        lines += [f"frame = {frame_text}", f"xyz = {_toml_vector(fit.center)}"]
        if fit.kind == "box":
            rpy = np.degrees(fit.rpy) if angle_unit == "deg" else fit.rpy
            lines += [f"rpy = {_toml_vector(rpy)}", f"size = {_toml_vector(fit.size)}"]
        else:
            lines.append(f"radius = {fit.radius!r}")
    return "\n".join(lines) + "\n"


def obstacle_entry(fit: Fit, *, name: str, source: str, digest: str, scale: float, angle_unit: str = "deg") -> str:
    """An `[[obstacles]]` entry of a cell file (docs/ROBOT_FORMAT.md) for `fit`, in the world frame
    of the mesh's vertices (m); the fit report and the mesh's SHA-256 in comments. `angle_unit`
    is the cell file's (box rpy)."""
    lines = [
        f"# beatguard import mesh {source} --as {fit.kind}",
        f"# mesh SHA-256 {digest}, scale {scale!r}, {fit.n_vertices} vertices",
        f"# volume {fit.volume:.6g} m^3 = {fit.volume_ratio:.3f} x the convex hull's ({fit.hull_volume:.6g} m^3)",
    ]
    if fit.kind == "box":
        lines.append(f"# every vertex inside: largest inflation needed {fit.largest_vertex_distance:.3g} m (<= 0: inside)")
    elif fit.kind == "cylinder":
        lines.append(
            f"# every vertex inside: largest signed distance of a vertex {fit.largest_vertex_distance:.3g} m (<= 0: inside)"
        )
    else:
        distance, radius = fit.largest_vertex_distance, fit.radius
        lines.append(f"# every vertex inside: largest vertex distance {distance:.9f} m <= radius {radius:.9f} m")
    lines += ["[[obstacles]]", f"name = {_toml_string(name)}", f'shape = "{fit.kind}"']
    if fit.kind == "box":
        rpy = np.degrees(fit.rpy) if angle_unit == "deg" else fit.rpy
        lines += [
            f"xyz = {_toml_vector(fit.center)}",
            f"rpy = {_toml_vector(rpy)}  # {angle_unit}",
            f"size = {_toml_vector(fit.size)}",
        ]
    elif fit.kind == "sphere":
        lines += [f"xyz = {_toml_vector(fit.center)}", f"radius = {fit.radius!r}"]
    else:
        lines += [f"from = {_toml_vector(fit.a)}", f"to = {_toml_vector(fit.b)}", f"radius = {fit.radius!r}"]
    return "\n".join(lines) + "\n"


def _toml_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def hull_points(vertices: np.ndarray, max_vertices: int) -> tuple[np.ndarray, float, float]:
    """The vertices (K, 3), K <= `max_vertices`, of a convex polytope that holds every point of
    `vertices` (N, 3), and its volume and the convex hull's (m^3).

    The convex hull itself when it has few enough vertices; otherwise simplified outward
    (`fit.outer_hull`): the intersection of support planes of the hull (each `n . x <= max_v n . v`,
    so each holds every vertex, and so does their intersection), the six axis-aligned ones,
    then the hull's own facet planes, each cutting off the corner that sticks out furthest, as
    long as the vertex count keeps within the limit. Every input vertex is then checked inside
    in float64 (ValueError otherwise)."""
    from scipy.spatial import ConvexHull

    from .fit import outer_hull

    if not 4 <= max_vertices <= HULL_MAX_VERTICES:
        raise ValueError(f"--max-vertices: expected 4..{HULL_MAX_VERTICES}, got {max_vertices}")
    hull = ConvexHull(vertices)
    points = outer_hull(vertices, max_vertices)
    outer = ConvexHull(points)
    worst = float((vertices @ outer.equations[:, :3].T + outer.equations[:, 3]).max())
    if worst > 1e-9:
        raise ValueError(f"the simplified hull misses a vertex by {worst:.3g} m")
    return points, float(outer.volume), float(hull.volume)


def hull_entry(vertices: np.ndarray, max_vertices: int, *, name: str, source: str, digest: str, scale: float) -> str:
    """An `[[obstacles]]` hull entry (docs/ROBOT_FORMAT.md) holding every vertex of a fixture's
    mesh (world frame, m), with the fit report and the mesh's SHA-256 in comments."""
    points, volume, hull_volume = hull_points(vertices, max_vertices)
    lines = [
        f"# beatguard import mesh {source} --as hull --max-vertices {max_vertices}",
        f"# mesh SHA-256 {digest}, scale {scale!r}, {len(vertices)} vertices",
        f"# {len(points)} vertices, volume {volume:.6g} m^3 = {volume / hull_volume:.3f} x the convex hull's "
        f"({hull_volume:.6g} m^3); every mesh vertex inside",
        "[[obstacles]]",
        f"name = {_toml_string(name)}",
        'shape = "hull"',
        "points = [",
        *[f"    {_toml_vector(p)}," for p in points],
        "]",
    ]
    return "\n".join(lines) + "\n"
