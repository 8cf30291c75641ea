"""Pictures of a cell at one state: every shape drawn as a solid, the contact highlighted.

    info = render_pose(cell, q, "pose.png")     # returns what was drawn (RenderInfo)

Each robot gets its own colour, loads a lighter shade of it, obstacles grey, the platform a
translucent floor with a grid, clipped to the view. The colliding pairs are drawn in red (HIT);
when nothing collides, the closest pair is drawn in green (CLOSEST) instead; either way with a
line between their closest points, and the worst pair labelled (above every shape, inside its
view); the legend names them and says which is which. Several views (front, side, top: drawn
orthographic, without the axis they look along; iso) share one image, all with equal axis
scaling, so a contact hidden in one view shows in another. The title, the view titles and the
legend are measured and the figure is laid out around them, so none of them overlap or leave
the picture, whatever the names' lengths and the number of views.
Meshes (`covers.MeshOverlay`: a link's collision meshes in its frame, a fixture's in the world)
can be drawn faintly under the shapes, so the picture shows how a fitted shape covers its mesh;
`covers.cover_overlays` makes them from the `covers` a robot file records for its links (what
each link shape was fitted to: meshes, read with the import extra, and primitives, tessellated).
Units: metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no screen needed

import textwrap

import matplotlib.pyplot as plt
import numpy as np
from beatguard import BadInput, Cell, check, frame_poses, witness_points, world_shapes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.patches import Patch
from matplotlib.ticker import NullFormatter, NullLocator
from mpl_toolkits.mplot3d import proj3d
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

# No green among the robots: green is the closest pair of a valid state.
ROBOT_COLOURS = ("#1f77b4", "#9467bd", "#8c564b", "#17becf", "#bcbd22")
LOAD_COLOURS = ("#7fb3e0", "#c5b0d5", "#c49c94", "#9edae5", "#dbdb8d")
HIT = "#d62728"  # a colliding pair (or one inside the margin)
CLOSEST = "#2ca02c"  # the closest pair when nothing collides
OBSTACLE = "#7f7f7f"
VIEWS = {"front": (0, -90), "side": (0, 0), "top": (90, -90), "iso": (25, -55)}
LOOKS_ALONG = {"front": 1, "side": 0, "top": 2}  # the axis an orthographic view looks along: its ticks coincide
ON_TOP = 1e6  # above the computed z-order of every shape (mplot3d numbers collections from 3 up)
MESH_FACES = 3000  # triangles drawn per mesh at most (evenly thinned beyond): a faint hint, not a rendering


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
    ax.plot_surface(
        centre[0] + radius * np.cos(u) * np.sin(v),
        centre[1] + radius * np.sin(u) * np.sin(v),
        centre[2] + radius * np.cos(v),
        color=colour,
        alpha=alpha,
        linewidth=0,
        shade=True,
    )


def _capsule(ax, a, b, radius, colour, alpha) -> None:
    a, b = np.asarray(a), np.asarray(b)
    axis = b - a
    if np.linalg.norm(axis) > 1e-9:
        u, w = _frame(axis)
        theta, s = np.meshgrid(np.linspace(0, 2 * np.pi, 18), np.linspace(0, 1, 2))
        pts = (
            a[:, None, None]
            + axis[:, None, None] * s
            + radius * (u[:, None, None] * np.cos(theta) + w[:, None, None] * np.sin(theta))
        )
        ax.plot_surface(pts[0], pts[1], pts[2], color=colour, alpha=alpha, linewidth=0, shade=True)
    _sphere(ax, a, radius, colour, alpha)
    _sphere(ax, b, radius, colour, alpha)


def _cylinder(ax, a, b, radius, colour, alpha) -> None:
    a, b = np.asarray(a), np.asarray(b)
    axis = b - a
    u, w = _frame(axis)
    theta, s = np.meshgrid(np.linspace(0, 2 * np.pi, 18), np.linspace(0, 1, 2))
    pts = (
        a[:, None, None]
        + axis[:, None, None] * s
        + radius * (u[:, None, None] * np.cos(theta) + w[:, None, None] * np.sin(theta))
    )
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
    ax.add_collection3d(
        Poly3DCollection([points[f] for f in faces], facecolor=colour, alpha=alpha, edgecolor="k", linewidths=0.2)
    )


def _box(ax, centre, axes, half, colour, alpha) -> None:
    centre, axes, half = np.asarray(centre), np.asarray(axes), np.asarray(half)
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
    corners = centre + (signs * half) @ axes
    faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
    ax.add_collection3d(
        Poly3DCollection([corners[f] for f in faces], facecolor=colour, alpha=alpha, edgecolor="k", linewidths=0.3)
    )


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


def _extent(shapes) -> tuple[np.ndarray, float]:
    pts = []
    for s in shapes:
        if s.kind in ("capsule", "cylinder"):
            pts += [
                np.asarray(s.a) - s.radius,
                np.asarray(s.a) + s.radius,
                np.asarray(s.b) - s.radius,
                np.asarray(s.b) + s.radius,
            ]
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


def _clip_polygon(points: np.ndarray, axis: int, lo: float, hi: float) -> np.ndarray:
    """The convex polygon `points` (N, 3) cut to lo <= p[axis] <= hi (Sutherland-Hodgman)."""
    for sign, bound in ((1.0, lo), (-1.0, hi)):
        kept = []
        for p, q in zip(points, np.roll(points, -1, axis=0)):
            fp, fq = sign * (p[axis] - bound), sign * (q[axis] - bound)
            if fp >= 0:
                kept.append(p)
            if fp * fq < 0:
                kept.append(p + (q - p) * fp / (fp - fq))
        points = np.array(kept)
        if len(points) == 0:
            break
    return points


def _clip_segment(a: np.ndarray, b: np.ndarray, axis: int, lo: float, hi: float) -> np.ndarray | None:
    """The part of the segment a-b with lo <= p[axis] <= hi, as (2, 3), or None."""
    t0, t1, da = 0.0, 1.0, b[axis] - a[axis]
    if abs(da) < 1e-15:
        return np.stack([a, b]) if lo <= a[axis] <= hi else None
    ta, tb = sorted(((lo - a[axis]) / da, (hi - a[axis]) / da))
    t0, t1 = max(t0, ta), min(t1, tb)
    return None if t0 > t1 else np.stack([a + t0 * (b - a), a + t1 * (b - a)])


def _platform(ax, shape, lo: np.ndarray, hi: np.ndarray, colour) -> None:
    """The platform plane inside the view box lo..hi (m): a translucent polygon and a 9 x 9 grid,
    both clipped to the box (mplot3d does not clip), so nothing is drawn outside the view."""
    point, normal = np.asarray(shape.point, dtype=float), np.asarray(shape.normal, dtype=float)
    d = int(np.argmax(np.abs(normal)))  # the plane as a height field over the two other axes
    u, v = (i for i in range(3) if i != d)

    def on_plane(a, b):
        p = np.empty((len(a), 3))
        p[:, u], p[:, v] = a, b
        p[:, d] = point[d] - (normal[u] * (p[:, u] - point[u]) + normal[v] * (p[:, v] - point[v])) / normal[d]
        return p

    square = on_plane(np.array([lo[u], hi[u], hi[u], lo[u]]), np.array([lo[v], lo[v], hi[v], hi[v]]))
    polygon = _clip_polygon(square, d, lo[d], hi[d])
    if len(polygon) < 3:
        return  # the plane misses the view
    lines = [on_plane([x, x], [lo[v], hi[v]]) for x in np.linspace(lo[u], hi[u], 9)]
    lines += [on_plane([lo[u], hi[u]], [y, y]) for y in np.linspace(lo[v], hi[v], 9)]
    for a, b in lines:
        segment = _clip_segment(a, b, d, lo[d], hi[d])
        if segment is not None:
            ax.plot(*segment.T, color="0.7", linewidth=0.5, gid="platform")
    ax.add_collection3d(Poly3DCollection([polygon], facecolor=colour, alpha=0.25, edgecolor="none", gid="platform"))


def _hide_axis(axis) -> None:
    """No ticks, labels or title on an axis seen end-on: they would all fall on one point."""
    axis.set_major_locator(NullLocator())
    axis.set_major_formatter(NullFormatter())
    axis.set_label_text("")


def _pair_label(ax, p, wa, wb, colour) -> None:
    """The pair and its distance in a box in the view's upper left, above every shape, with an arrow
    to the middle of the closest points (projected with the view's final projection)."""
    x, y, _ = proj3d.proj_transform(*(0.5 * (wa + wb)), ax.get_proj())
    text = "\n".join(textwrap.wrap(f"{p.a} -", 40) + textwrap.wrap(p.b, 40) + [f"{p.distance * 1000:.1f} mm"])
    ax.annotate(
        text,
        xy=(x, y),
        xycoords="data",
        xytext=(0.02, 0.98),
        textcoords="axes fraction",
        ha="left",
        va="top",
        color=colour,
        fontsize=9,
        fontweight="bold",
        zorder=ON_TOP,
        annotation_clip=False,
        bbox={"boxstyle": "round,pad=0.3", "facecolor": "white", "edgecolor": colour, "alpha": 0.9},
        arrowprops={"arrowstyle": "->", "color": colour, "linewidth": 1.2},
        gid="pair-label",
    )


def _fitted_legend(fig, handles, renderer):
    """A legend along the bottom with as many columns (at most 4) as fit in the figure's width;
    when even one column does not fit, the labels are wrapped shorter until it does."""
    width = fig.bbox.width - 2 * 0.05 * fig.dpi
    labels = [h.get_label() for h in handles]
    chars = max(len(text) for text in labels)
    while True:
        shown = ["\n".join(textwrap.wrap(text, chars)) for text in labels]
        for ncol in range(min(4, len(handles)), 0, -1):
            legend = fig.legend(
                handles=handles, labels=shown, loc="lower center", bbox_to_anchor=(0.5, 0.0), ncol=ncol, fontsize=8, frameon=False
            )
            extent = legend.get_window_extent(renderer)
            if extent.width <= width or (ncol == 1 and chars <= 12):
                return legend
            legend.remove()
        chars = max(12, int(chars * width / extent.width) - 1)


def _layout(fig, suptitle, axes, legend, renderer, rows: int, axes_height: float) -> None:
    """Size the figure around the views (inches, so one view gets the room four do): the title at the
    top, each view's title below it, the legend at the bottom, measured, none overlapping."""
    inch = fig.dpi
    margin, gap = 0.08, 0.12
    title = suptitle.get_window_extent(renderer).height / inch
    view_title = max(ax.title.get_window_extent(renderer).height for ax in axes) / inch
    view_title += 2 * plt.rcParams["axes.titlepad"] / 72  # the title sits a pad above its view
    header = margin + title + gap + view_title
    footer = margin + legend.get_window_extent(renderer).height / inch + gap
    between = view_title + gap  # the next row's view titles
    height = header + rows * axes_height + (rows - 1) * between + footer
    fig.set_size_inches(fig.get_figwidth(), height)
    suptitle.set_y(1.0 - margin / height)
    fig.subplots_adjust(
        left=0.0, right=1.0, bottom=footer / height, top=1.0 - header / height, wspace=0.0, hspace=between / axes_height
    )


def render_pose(
    cell: Cell, q, path: str, *, title: str | None = None, views=("front", "side", "top", "iso"), dpi: int = 110, meshes=()
) -> RenderInfo:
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
        raise BadInput(f"output: {path}: unknown picture format {fmt!r}; formats: {', '.join(sorted(formats))}", field="output")
    verdict = check(cell, q)
    shapes = world_shapes(cell, q)
    pairs = list(verdict.collisions) or ([verdict.closest] if verdict.closest else [])
    mark = HIT if verdict.collisions else CLOSEST
    hit_names = {n for p in pairs for n in (p.a, p.b)}
    robot_index = {r.name: k for k, r in enumerate(cell.robots)}
    centre, half = _extent(shapes)
    lo, hi = centre - half, centre + half
    placed = _placed_meshes(cell, q, meshes)

    n = len(views)
    cols = 2 if n > 1 else 1
    rows = (n + cols - 1) // cols
    axes_height = 5.4  # inches per row, 6.0 per column
    fig = plt.figure(figsize=(6.0 * cols, axes_height * rows + 1.0), dpi=dpi)
    witnesses = [(p, *witness_points(cell, q, p.a, p.b)[1:]) for p in pairs[:6]]
    labelled = "iso" if "iso" in views else views[-1]
    axes = []
    for k, view in enumerate(views):
        ortho = view in LOOKS_ALONG
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d", proj_type="ortho" if ortho else "persp")
        axes.append(ax)
        for robot, triangles in placed:
            colour = OBSTACLE if robot is None else ROBOT_COLOURS[robot_index[robot] % len(ROBOT_COLOURS)]
            ax.add_collection3d(
                Poly3DCollection(
                    triangles, facecolor=matplotlib.colors.to_rgba(colour, 0.12), edgecolor=(0.1, 0.1, 0.1, 0.3), linewidths=0.2
                )
            )
        for s in shapes:
            owner = s.name.split("/", 1)[0]
            role = cell.shape_roles[cell.shape_names.index(s.name)].name  # every shape of a link has its role
            if s.name in hit_names:
                colour, alpha = mark, 0.85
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
                _platform(ax, s, lo, hi, mark if s.name in hit_names else "0.85")
        for _, wa, wb in witnesses:  # above the shapes: the closest points are inside them when they collide
            ax.plot(*np.stack([wa, wb]).T, color=mark, linewidth=2.5, marker="o", markersize=3, zorder=ON_TOP)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect((1, 1, 1), zoom=1.2 if ortho else 0.95)  # a perspective's ticks reach further out
        ax.view_init(*VIEWS[view])
        ax.set_title(view, fontsize=10)
        ax.set_xlabel("x (m)", fontsize=8)
        ax.set_ylabel("y (m)", fontsize=8)
        ax.set_zlabel("z (m)", fontsize=8)
        ax.tick_params(labelsize=7)
        if ortho:
            _hide_axis((ax.xaxis, ax.yaxis, ax.zaxis)[LOOKS_ALONG[view]])
        if witnesses and view == labelled:  # the worst pair is labelled in the picture, all in the legend
            _pair_label(ax, *witnesses[0], mark)

    legend = [
        Patch(color=ROBOT_COLOURS[k % len(ROBOT_COLOURS)], label=f"{r.name} ({r.robot.name})") for k, r in enumerate(cell.robots)
    ]
    legend += [
        Patch(color=LOAD_COLOURS[robot_index[ld.robot] % len(LOAD_COLOURS)], label=f"{ld.robot}/{ld.name} (load)")
        for ld in cell.loads
    ]
    if cell.obstacles:
        legend.append(Patch(color=OBSTACLE, label="obstacles"))
    highlighted = tuple((p.a, p.b, p.distance) for p in pairs)
    if verdict.collisions:
        legend += [Patch(color=HIT, label=f"collision: {a} - {b}, {d * 1000:.1f} mm") for a, b, d in highlighted[:6]]
    else:
        legend += [
            Patch(color=CLOSEST, label=f"closest: {a} - {b}, {d * 1000:.1f} mm (no collision)") for a, b, d in highlighted[:1]
        ]
    status = verdict.status.label.upper().replace("_", " ")
    suptitle = fig.suptitle(
        title or f"{cell.id}: {status}, min distance {verdict.min_distance * 1000:.1f} mm (margin {verdict.margin * 1000:g} mm)",
        fontsize=12,
        va="top",
    )
    renderer = fig.canvas.get_renderer()
    _layout(fig, suptitle, axes, _fitted_legend(fig, legend, renderer), renderer, rows, axes_height)
    try:
        fig.savefig(path, dpi=dpi, format=fmt)  # the file is `path` as given, with or without a suffix
    finally:
        plt.close(fig)
    return RenderInfo(
        path=str(path),
        highlighted=highlighted,
        colliding=bool(verdict.collisions),
        legend=tuple(h.get_label() for h in legend),
        valid=verdict.valid,
        meshes=len(placed),
    )
