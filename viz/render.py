"""Pictures of a cell at one state: every shape drawn as a solid, the contact highlighted.

    info = render_pose(cell, q, "pose.png")     # returns what was drawn (RenderInfo)

Each robot gets its own colour, loads a lighter shade of it, obstacles grey, the platform a
translucent floor with a grid. The colliding pairs (or, when nothing collides, the closest
pair) are drawn in red with a line between their closest points and a label with the pair
and its distance; the legend names them. Several views (front, side, top, iso) share one
image, all with equal axis scaling, so a contact hidden in one view shows in another.
Meshes (`MeshOverlay`: a link's collision meshes in its frame, a fixture's in the world) can be
drawn faintly under the shapes, so the picture shows how a fitted shape covers its mesh;
`cover_overlays` makes them from the `covers` a robot file records for its links (what each
link shape was fitted to: meshes, read with the import extra, and primitives, tessellated).
Units: metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no screen needed

import matplotlib.pyplot as plt
import numpy as np
from beatguard import BadInput, Cell, check, frame_poses, witness_points, world_shapes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.patches import Patch
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

ROBOT_COLOURS = ("#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#17becf")
LOAD_COLOURS = ("#7fb3e0", "#98df8a", "#c5b0d5", "#c49c94", "#9edae5")
HIT = "#d62728"
OBSTACLE = "#7f7f7f"
VIEWS = {"front": (0, -90), "side": (0, 0), "top": (90, -90), "iso": (25, -55)}
MESH_FACES = 3000  # triangles drawn per mesh at most (evenly thinned beyond): a faint hint, not a rendering
PRIMITIVE_SIDES = 24  # around a cover cylinder or sphere (drawn only: a picture, not a covering set)


@dataclass(frozen=True)
class MeshOverlay:
    """A triangle mesh drawn faintly under the shapes: `vertices` (N, 3), m, in the frame `frame`
    of the robot instance `robot` (a frame of its robot file: 0 = base), or in the world when
    `robot` is None; `faces` (M, 3) vertex indices."""

    robot: str | None
    frame: int
    vertices: np.ndarray
    faces: np.ndarray


@dataclass(frozen=True, slots=True)
class RenderInfo:
    """What a picture shows: the highlighted pairs (a, b, distance m), whether they collide,
    and whether the state is valid (no collision and every joint inside its range)."""

    path: str
    highlighted: tuple[tuple[str, str, float], ...]
    colliding: bool
    legend: tuple[str, ...]
    valid: bool
    meshes: int = 0  # mesh overlays drawn


def _frame(axis) -> np.ndarray:
    """Two unit vectors perpendicular to `axis`."""
    axis = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    return np.stack([u, np.cross(axis, u)])


def _sphere(ax, centre, radius, colour, alpha) -> None:
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 18), np.linspace(0, np.pi, 10))
    ax.plot_surface(centre[0] + radius * np.cos(u) * np.sin(v), centre[1] + radius * np.sin(u) * np.sin(v),
                    centre[2] + radius * np.cos(v), color=colour, alpha=alpha, linewidth=0, shade=True)  # fmt: skip


def _capsule(ax, a, b, radius, colour, alpha) -> None:
    a, b = np.asarray(a), np.asarray(b)
    axis = b - a
    if np.linalg.norm(axis) > 1e-9:
        u, w = _frame(axis)
        theta, s = np.meshgrid(np.linspace(0, 2 * np.pi, 18), np.linspace(0, 1, 2))
        pts = (a[:, None, None] + axis[:, None, None] * s + radius * (u[:, None, None] * np.cos(theta)
               + w[:, None, None] * np.sin(theta)))  # fmt: skip
        ax.plot_surface(pts[0], pts[1], pts[2], color=colour, alpha=alpha, linewidth=0, shade=True)
    _sphere(ax, a, radius, colour, alpha)
    _sphere(ax, b, radius, colour, alpha)


def _cylinder(ax, a, b, radius, colour, alpha) -> None:
    a, b = np.asarray(a), np.asarray(b)
    axis = b - a
    u, w = _frame(axis)
    theta, s = np.meshgrid(np.linspace(0, 2 * np.pi, 18), np.linspace(0, 1, 2))
    pts = (a[:, None, None] + axis[:, None, None] * s + radius * (u[:, None, None] * np.cos(theta)
           + w[:, None, None] * np.sin(theta)))  # fmt: skip
    ax.plot_surface(pts[0], pts[1], pts[2], color=colour, alpha=alpha, linewidth=0, shade=True)
    ring = radius * (np.outer(np.cos(theta[0]), u) + np.outer(np.sin(theta[0]), w))
    ax.add_collection3d(Poly3DCollection([a + ring, b + ring], facecolor=colour, alpha=alpha, edgecolor="none"))


def _hull(ax, points, colour, alpha) -> None:
    from scipy.spatial import ConvexHull  # the viz extra's matplotlib brings no hull; scipy is in the import extra

    points = np.asarray(points)
    try:
        faces = ConvexHull(points).simplices
    except Exception:  # a degenerate set: draw its points only
        ax.scatter(*points.T, color=colour, s=4)
        return
    ax.add_collection3d(Poly3DCollection([points[f] for f in faces], facecolor=colour, alpha=alpha,
                                         edgecolor="k", linewidths=0.2))  # fmt: skip


def _box(ax, centre, axes, half, colour, alpha) -> None:
    centre, axes, half = np.asarray(centre), np.asarray(axes), np.asarray(half)
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
    corners = centre + (signs * half) @ axes
    faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
    ax.add_collection3d(Poly3DCollection([corners[f] for f in faces], facecolor=colour, alpha=alpha,
                                         edgecolor="k", linewidths=0.3))  # fmt: skip


def _placed_meshes(cell: Cell, q, meshes) -> list[tuple[str | None, np.ndarray]]:
    """(robot, triangles (M, 3, 3) in the world) of each overlay, thinned to MESH_FACES."""
    if not meshes:
        return []
    poses = frame_poses(cell, q)
    out = []
    for k, m in enumerate(meshes):
        vertices, faces = np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)
        if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
            raise BadInput(f"meshes[{k}]: expected vertices (N, 3) and faces (M, 3)", field="meshes")
        if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
            raise BadInput(f"meshes[{k}]: a face refers to a vertex that does not exist", field="meshes")
        pose = np.eye(4) if m.robot is None else poses[cell.frame_index(m.robot, m.frame)]
        world = vertices @ pose[:3, :3].T + pose[:3, 3]
        if len(faces) > MESH_FACES:
            faces = faces[np.linspace(0, len(faces) - 1, MESH_FACES).astype(np.int64)]
        out.append((m.robot, world[faces]))
    return out


def _primitive(kind: str, size) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (N, 3) and triangles (M, 3) of a cover primitive centred at its origin: a box
    (full edge lengths), a cylinder (radius, length along z) or a sphere (radius), m."""
    n = PRIMITIVE_SIDES
    if kind == "box":
        vertices = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float) * 0.5 * np.asarray(size)
        quads = np.array([[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]])
    else:
        if kind == "cylinder":
            (radius, length), rows = size, 2
            z, rho = np.array([-0.5, 0.5]) * length, np.full(2, radius)
        else:
            (radius,), rows = size, n // 2 + 1
            polar = np.linspace(0.0, np.pi, rows)
            z, rho = -radius * np.cos(polar), radius * np.sin(polar)
        angles = 2.0 * np.pi * np.arange(n) / n
        ring = np.column_stack([np.cos(angles), np.sin(angles)])
        rings = [np.column_stack([rho[r] * ring, np.full(n, z[r])]) for r in range(rows)]
        vertices = np.vstack(rings + [[0.0, 0.0, z[0]], [0.0, 0.0, z[-1]]])  # the two end centres last
        k = np.arange(n)
        quads = np.vstack([np.column_stack([r * n + k, r * n + (k + 1) % n, (r + 1) * n + (k + 1) % n, (r + 1) * n + k])
                           for r in range(rows - 1)])  # fmt: skip
        bottom, top = rows * n, rows * n + 1
        caps = np.vstack([np.column_stack([np.full(n, bottom), (k + 1) % n, k]),
                          np.column_stack([np.full(n, top), (rows - 1) * n + k, (rows - 1) * n + (k + 1) % n])])  # fmt: skip
        return vertices, np.vstack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]], caps])
    return vertices, np.vstack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])


def cover_overlays(cell: Cell, *, skip_missing: bool = False) -> tuple[tuple[MeshOverlay, ...], tuple[str, ...]]:
    """Every link's recorded `covers` (docs/ROBOT_FORMAT.md), for every robot instance of `cell`,
    as overlays in their frames: meshes loaded and scaled (the import extra's trimesh),
    primitives tessellated, each placed by its origin. Returns (overlays, notes): a mesh file
    that does not exist is a BadInput naming the instance, the link and the file, or, with
    `skip_missing`, left out and named in a note. Robots without covers add nothing."""
    out, notes, loaded = [], [], {}
    for instance in cell.robots:
        robot = instance.robot
        for link, covers in robot.covers:
            for k, cover in enumerate(covers):
                label = f"{instance.name}/{link} covers[{k}]"
                if cover.kind == "mesh":
                    if not Path(cover.mesh).is_file():
                        if skip_missing:
                            notes.append(f"{label}: mesh file not found, not drawn: {cover.mesh}")
                            continue
                        raise BadInput(f"--meshes: {label}: mesh file not found: {cover.mesh} (recorded in {robot.file}; "
                                       "--available-meshes draws the meshes that are found)", field="meshes")  # fmt: skip
                    key = (cover.mesh, cover.scale)
                    if key not in loaded:
                        from beatguard.importer.mesh import load_mesh  # the import extra (trimesh)

                        loaded[key] = load_mesh(cover.mesh, cover.scale, label=f"{label}: {cover.mesh}")
                    vertices, faces = loaded[key]
                else:
                    vertices, faces = _primitive(cover.kind, cover.size)
                origin = cover.origin.matrix()
                out.append(MeshOverlay(instance.name, cover.frame, vertices @ origin[:3, :3].T + origin[:3, 3], faces))
    return tuple(out), tuple(notes)


def _extent(shapes) -> tuple[np.ndarray, float]:
    pts = []
    for s in shapes:
        if s.kind in ("capsule", "cylinder"):
            pts += [np.asarray(s.a) - s.radius, np.asarray(s.a) + s.radius, np.asarray(s.b) - s.radius,
                    np.asarray(s.b) + s.radius]  # fmt: skip
        elif s.kind == "hull":
            pts += list(np.asarray(s.points))
        elif s.kind == "sphere":
            pts += [np.asarray(s.center) - s.radius, np.asarray(s.center) + s.radius]
        elif s.kind == "box":
            r = float(np.linalg.norm(s.half_extents))
            pts += [np.asarray(s.center) - r, np.asarray(s.center) + r]
    pts = np.array(pts)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return 0.5 * (lo + hi), 0.55 * float(np.max(hi - lo)) + 0.05


def _floor(ax, shape, centre, half) -> None:
    point, normal = np.asarray(shape.point), np.asarray(shape.normal)
    if abs(normal[2]) < 0.5:
        return  # only horizontal platforms are drawn as a floor
    z = point[2] - (normal[0] * (centre[0] - point[0]) + normal[1] * (centre[1] - point[1])) / normal[2]
    xs = np.linspace(centre[0] - half, centre[0] + half, 9)
    ys = np.linspace(centre[1] - half, centre[1] + half, 9)
    for x in xs:
        ax.plot([x, x], [ys[0], ys[-1]], [z, z], color="0.7", linewidth=0.5)
    for y in ys:
        ax.plot([xs[0], xs[-1]], [y, y], [z, z], color="0.7", linewidth=0.5)
    corners = [[xs[0], ys[0], z], [xs[-1], ys[0], z], [xs[-1], ys[-1], z], [xs[0], ys[-1], z]]
    ax.add_collection3d(Poly3DCollection([corners], facecolor="0.85", alpha=0.25, edgecolor="none"))


def render_pose(cell: Cell, q, path: str, *, title: str | None = None, views=("front", "side", "top", "iso"),
                dpi: int = 110, meshes=()) -> RenderInfo:  # fmt: skip
    """Draw `cell` at state `q` (rad / m) into the picture file `path` (PNG, or the format its
    suffix names: svg, pdf, ...), with the `meshes` (MeshOverlay) faintly under the shapes; see
    the module docstring. BadInput for unknown views or formats, or a malformed mesh."""
    unknown = [v for v in views if v not in VIEWS]
    if unknown or not views:
        given = f"unknown view {unknown[0]!r}" if unknown else "no view given"
        raise BadInput(f"views: {given}; views: {', '.join(VIEWS)}", field="views")
    fmt = Path(path).suffix.lstrip(".").lower() or "png"
    formats = FigureCanvasAgg.get_supported_filetypes()
    if fmt not in formats:
        raise BadInput(f"output: {path}: unknown picture format {fmt!r}; formats: {', '.join(sorted(formats))}",
                       field="output")  # fmt: skip
    verdict = check(cell, q)
    shapes = world_shapes(cell, q)
    pairs = list(verdict.collisions) or ([verdict.closest] if verdict.closest else [])
    hit_names = {n for p in pairs for n in (p.a, p.b)}
    robot_index = {r.name: k for k, r in enumerate(cell.robots)}
    centre, half = _extent(shapes)
    placed = _placed_meshes(cell, q, meshes)

    n = len(views)
    cols = 2 if n > 1 else 1
    rows = (n + cols - 1) // cols
    fig = plt.figure(figsize=(6.0 * cols, 5.4 * rows + 0.8))
    witnesses = [(p, *witness_points(cell, q, p.a, p.b)[1:]) for p in pairs[:6]]
    for k, view in enumerate(views):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        for robot, triangles in placed:
            colour = OBSTACLE if robot is None else ROBOT_COLOURS[robot_index[robot] % len(ROBOT_COLOURS)]
            ax.add_collection3d(Poly3DCollection(triangles, facecolor=matplotlib.colors.to_rgba(colour, 0.12),
                                                 edgecolor=(0.1, 0.1, 0.1, 0.3), linewidths=0.2))  # fmt: skip
        for s in shapes:
            owner = s.name.split("/", 1)[0]
            role = cell.shape_roles[cell.shape_names.index(s.name)].name  # every shape of a link has its role
            if s.name in hit_names:
                colour, alpha = HIT, 0.85
            elif role == "OBSTACLE":
                colour, alpha = OBSTACLE, 0.35
            elif role == "LOAD":
                colour, alpha = LOAD_COLOURS[robot_index[owner] % len(LOAD_COLOURS)], 0.8
            else:
                colour, alpha = ROBOT_COLOURS[robot_index.get(owner, 0) % len(ROBOT_COLOURS)], 0.3 if placed else 0.55
            if s.kind == "capsule":
                _capsule(ax, s.a, s.b, s.radius, colour, alpha)
            elif s.kind == "sphere":
                _sphere(ax, np.asarray(s.center), s.radius, colour, alpha)
            elif s.kind == "box":
                _box(ax, s.center, s.axes, s.half_extents, colour, alpha)
            elif s.kind == "cylinder":
                _cylinder(ax, s.a, s.b, s.radius, colour, alpha)
            elif s.kind == "hull":
                _hull(ax, s.points, colour, alpha)
            else:
                _floor(ax, s, centre, half)
        for m, (p, wa, wb) in enumerate(witnesses):
            ax.plot(*np.stack([wa, wb]).T, color=HIT, linewidth=2.5, marker="o", markersize=3)
            if m == 0 and k == len(views) - 1:  # the worst pair is labelled in the picture, all in the legend
                ax.text(*(0.5 * (wa + wb)), f"  {p.a} - {p.b}\n  {p.distance * 1000:.1f} mm", color=HIT, fontsize=9,
                        fontweight="bold")  # fmt: skip
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(centre[2] - half, centre[2] + half)
        ax.set_box_aspect((1, 1, 1), zoom=1.2)
        ax.view_init(*VIEWS[view])
        ax.set_title(view, fontsize=10)
        ax.set_xlabel("x (m)", fontsize=8)
        ax.set_ylabel("y (m)", fontsize=8)
        ax.set_zlabel("z (m)", fontsize=8)
        ax.tick_params(labelsize=7)

    legend = [Patch(color=ROBOT_COLOURS[k % len(ROBOT_COLOURS)], label=f"{r.name} ({r.robot.name})")
              for k, r in enumerate(cell.robots)]  # fmt: skip
    legend += [Patch(color=LOAD_COLOURS[robot_index[ld.robot] % len(LOAD_COLOURS)], label=f"{ld.robot}/{ld.name} (load)")
               for ld in cell.loads]  # fmt: skip
    if cell.obstacles:
        legend.append(Patch(color=OBSTACLE, label="obstacles"))
    word = "collision" if verdict.collisions else "closest"
    highlighted = tuple((p.a, p.b, p.distance) for p in pairs)
    legend += [Patch(color=HIT, label=f"{word}: {a} - {b}, {d * 1000:.1f} mm") for a, b, d in highlighted[:6]]
    fig.legend(handles=legend, loc="lower center", ncol=min(4, len(legend)), fontsize=8, frameon=False)
    status = verdict.status.label.upper().replace("_", " ")
    fig.suptitle(title or f"{cell.id}: {status}, min distance {verdict.min_distance * 1000:.1f} mm "
                          f"(margin {cell.margin * 1000:.0f} mm)", fontsize=12)  # fmt: skip
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.1, top=0.93, wspace=0.0, hspace=0.08)
    try:
        fig.savefig(path, dpi=dpi, format=fmt)  # the file is `path` as given, with or without a suffix
    finally:
        plt.close(fig)
    return RenderInfo(path=str(path), highlighted=highlighted, colliding=bool(verdict.collisions),
                      legend=tuple(h.get_label() for h in legend), valid=verdict.valid, meshes=len(placed))  # fmt: skip
