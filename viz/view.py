"""`beatguard view`: the cell in 3D in a browser, the verdict redrawn as the joints move.

A viser server (the optional `view` extra: pip install 'beatguard[view]'; viser ships its web
client, so the page works offline) shows every shape beatguard checks, placed at the current
state, coloured by robot (obstacles grey, loads amber), with the pairs below the margin in red,
the closest pair of a valid state in magenta, and the closest pair's witness points joined by a
line. One slider per joint (degrees for a revolute joint, metres for a prismatic one, named as
`info` names them, within the cell's range) and the cell's named poses set the state; every
change recomputes the verdict with `check` and redraws it.

`CellView` is the page's logic, drivable from Python (`set_state`, `set_joint`, `set_pose`):
what it shows is what `check` and `world_shapes` give for that state. `serve` wraps it for the
CLI. The server binds to 127.0.0.1 unless told otherwise.

Units: m, rad (the sliders show degrees for revolute joints).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

import numpy as np
from beatguard import Cell, CheckStatus, Verdict, check, world_shapes
from beatguard._core.layout import SHAPE_FRAME, SHAPE_FRAME_B
from beatguard.detector import frame_poses, witness_points
from beatguard.model import JointType, Role

# Colours (RGB 0-255): robots in turn, then the fixed kinds of shape.
ROBOT_COLOURS = ((70, 130, 200), (90, 170, 90), (150, 100, 190), (60, 160, 170))
OBSTACLE_COLOUR = (150, 150, 150)
PLATFORM_COLOUR = (205, 200, 190)
LOAD_COLOUR = (220, 160, 40)
COLLISION_COLOUR = (220, 30, 30)
CLOSEST_COLOUR = (200, 40, 180)  # magenta: apart from the loads' amber and the collisions' red
COVER_COLOUR = (235, 235, 225)  # the recorded meshes, inside their (then translucent) shapes
COVERED_OPACITY = 0.35  # the shapes' opacity while the recorded meshes are shown
PLATFORM_SIZE = 4.0  # m: the side of the square drawn for a half-space platform
# The panel's order, top to bottom: a motion's controls right under the verdict, above the rest.
ORDER_TITLE, ORDER_VERDICT, ORDER_MOTION, ORDER_LEGEND, ORDER_POSE, ORDER_JOINTS = range(6)


@dataclass(frozen=True, slots=True)
class Shown:
    """What the page shows for one state: the state `q` (rad / m), its `verdict` (`check`),
    the witness points of its closest pair (world, m; None without a pair) and how long the
    update took (`update_ms`: verdict, placement and the scene messages). `verdict` is None,
    and `error` says why, when the verdict's source (a service) gave none."""

    q: np.ndarray
    verdict: Verdict | None
    witness: tuple[np.ndarray, np.ndarray] | None
    update_ms: float
    error: str | None = None


def _rotation_to_wxyz(r: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    t = r[0, 0] + r[1, 1] + r[2, 2]
    if t > 0.0:
        s = math.sqrt(t + 1.0) * 2.0
        q = (0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s)
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2.0
        q = ((r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s)
    elif r[1, 1] > r[2, 2]:
        s = math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2.0
        q = ((r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s)
    else:
        s = math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2.0
        q = ((r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s)
    return tuple(float(v) for v in q)


def _z_to(direction: np.ndarray) -> np.ndarray:
    """A rotation taking +z to the unit vector `direction`."""
    z = direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _world_pose(shape) -> tuple[np.ndarray | None, np.ndarray | None]:
    """World position and rotation (3x3) of a shape's canonical mesh: a capsule's or
    cylinder's along +z about its middle, a box's axes, a plane's normal as +z; (None, None)
    for a hull (its vertices are its mesh)."""
    if shape.kind in ("capsule", "cylinder"):
        a, b = np.array(shape.a), np.array(shape.b)
        d = b - a
        return 0.5 * (a + b), (_z_to(d) if np.linalg.norm(d) > 0.0 else np.eye(3))
    if shape.kind == "sphere":
        return np.array(shape.center), np.eye(3)
    if shape.kind == "box":
        return np.array(shape.center), np.array(shape.axes).T
    if shape.kind == "hull":
        return None, None
    return np.array(shape.point), _z_to(np.array(shape.normal))


def capsule_mesh(length: float, radius: float, segments: int = 24, rings: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of a capsule along z, centred at the origin: a cylinder of `length`
    with two hemispherical caps of `radius` (m)."""
    profile = []  # (r, z) from the bottom pole to the top pole
    for k in range(rings + 1):
        a = -0.5 * math.pi + 0.5 * math.pi * k / rings
        profile.append((radius * math.cos(a), -0.5 * length + radius * math.sin(a)))
    for k in range(rings + 1):
        a = 0.5 * math.pi * k / rings
        profile.append((radius * math.cos(a), 0.5 * length + radius * math.sin(a)))
    angles = np.linspace(0.0, 2.0 * math.pi, segments, endpoint=False)
    vertices = np.array([(r * math.cos(t), r * math.sin(t), z) for r, z in profile for t in angles])
    faces = []
    for i in range(len(profile) - 1):
        for j in range(segments):
            a, b = i * segments + j, i * segments + (j + 1) % segments
            c, d = a + segments, b + segments
            faces += [(a, b, d), (a, d, c)]
    return vertices, np.array(faces, dtype=np.uint32)


def hull_faces(points: np.ndarray) -> np.ndarray:
    """Outward triangles of the convex hull of `points` (V, 3)."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(points)
    faces = hull.simplices.copy()
    centre = points.mean(axis=0)
    for f in faces:
        n = np.cross(points[f[1]] - points[f[0]], points[f[2]] - points[f[0]])
        if np.dot(n, points[f[0]] - centre) < 0.0:
            f[1], f[2] = f[2], f[1]
    return faces.astype(np.uint32)


def _base_colour(cell: Cell, s: int) -> tuple[int, int, int]:
    role = cell.shape_roles[s]
    if role == Role.OBSTACLE:
        return OBSTACLE_COLOUR
    if role == Role.PLATFORM:
        return PLATFORM_COLOUR
    if role == Role.LOAD:
        return LOAD_COLOUR
    robot = cell.shape_names[s].split("/", 1)[0]
    names = [r.name for r in cell.robots]
    return ROBOT_COLOURS[names.index(robot) % len(ROBOT_COLOURS)] if robot in names else OBSTACLE_COLOUR


def joint_display(cell: Cell, j: int) -> tuple[str, float, float, float, float]:
    """Slider of joint j: (label, lower, upper, step, scale from its value to rad / m):
    degrees for a revolute joint, metres for a prismatic one."""
    joint = cell.joints[j]
    scale = math.pi / 180.0 if joint.type == JointType.REVOLUTE else 1.0
    unit = "deg" if joint.type == JointType.REVOLUTE else "m"
    return f"{cell.joint_names[j]} ({unit})", cell.lower[j] / scale, cell.upper[j] / scale, 0.1 if unit == "deg" else 1e-3, scale


def _mm(x: float) -> str:
    return f"{x * 1e3:.1f} mm" if math.isfinite(x) else "n/a"


def verdict_markdown(cell: Cell, shown: Shown) -> str:
    """The verdict as the page prints it."""
    v = shown.verdict
    if v is None:
        return f"**NO VERDICT**: {shown.error}"
    lines = [f"**{v.status.name}**: minimum distance {_mm(v.min_distance)} (margin {v.margin * 1e3:g} mm)"]
    if v.closest is not None:
        lines.append(f"closest pair: `{v.closest.a}` - `{v.closest.b}`, {_mm(v.closest.distance)}")
    for c in v.collisions[:8]:
        lines.append(f"- collision `{c.a}` - `{c.b}`: {_mm(c.distance)}")
    if len(v.collisions) > 8:
        lines.append(f"- and {len(v.collisions) - 8} more")
    for j in v.joint_limit_violations:
        lines.append(f"- joint limit: `{j.joint}`")
    return "\n\n".join(lines)


def legend_entries(cell: Cell) -> list[tuple[str, tuple[int, int, int]]]:
    """The legend: (label, colour) for each robot instance (its name and model), the loads, the
    obstacles and the platform when the cell has them, then the highlights."""
    roles = set(cell.shape_roles)
    out = []
    for k, instance in enumerate(cell.robots):
        out.append((f"{instance.name} ({instance.robot.name})", ROBOT_COLOURS[k % len(ROBOT_COLOURS)]))
    names = cell.shape_names
    if Role.LOAD in roles:
        loads = sorted({names[s] for s, r in enumerate(cell.shape_roles) if r == Role.LOAD})
        out.append((f"loads: {', '.join(loads)}", LOAD_COLOUR))
    if Role.OBSTACLE in roles:
        obstacles = sorted({names[s] for s, r in enumerate(cell.shape_roles) if r == Role.OBSTACLE})
        out.append((f"obstacles: {', '.join(obstacles)}", OBSTACLE_COLOUR))
    if Role.PLATFORM in roles:
        out.append(("platform", PLATFORM_COLOUR))
    out.append((f"below the margin ({cell.margin * 1e3:g} mm): collision", COLLISION_COLOUR))
    out.append(("closest pair of a valid state", CLOSEST_COLOUR))
    return out


def legend_html(entries) -> str:
    """The legend as the page's HTML: a colour swatch before each label."""
    from html import escape

    rows = "".join(
        f'<div style="display:flex;align-items:center;gap:6px;margin:2px 0;font-size:0.85em">'
        f'<span style="flex:none;width:12px;height:12px;border-radius:2px;background:rgb{colour}"></span>'
        f'<span style="overflow-wrap:anywhere">{escape(label)}</span></div>'
        for label, colour in entries
    )
    return f'<div style="padding:0 8px">{rows}</div>'


class CellView:
    """The page of one cell on a viser server: its scene, its legend, its joint sliders, named
    poses and verdict; `set_state(q)` (or a slider, a pose) redraws it for state q and returns
    what is shown (`Shown`). `verdict_of(q)` gives the verdicts (default: `check` here; the CLI's
    --remote asks a service), and `source` says on the page where they come from. Thread-safe:
    updates are serialized."""

    def __init__(
        self,
        server,
        cell: Cell,
        q=None,
        *,
        digest: str | None = None,
        geometry: str | None = None,
        verdict_of=None,
        source: str | None = None,
    ) -> None:
        self.server = server
        self.cell = cell
        self._verdict_of = verdict_of if verdict_of is not None else (lambda state: check(cell, state))
        self._lock = threading.RLock()
        self._updating = False  # sliders moved by set_state do not update again
        self.shown: Shown | None = None
        q0 = np.array(cell.home if q is None else q, dtype=np.float64)
        self._nodes = []  # (handle, kind, geometry key) per shape
        self._base = [_base_colour(cell, s) for s in range(len(cell.shape_names))]
        self._opacity = None  # of the shapes (the platform's is its own): COVERED_OPACITY with the covers shown
        self._cover_nodes = []
        self._covers = None  # (overlays, notes), loaded when first shown
        server.scene.set_up_direction("+z")
        # lights, no environment map: an HDRI stalls software WebGL (headless chromium, for minutes)
        server.scene.configure_environment_map(None)
        server.scene.add_light_hemisphere("/lights/sky", sky_color=(255, 255, 255), ground_color=(120, 120, 120), intensity=2.0)
        server.scene.add_light_directional("/lights/sun", intensity=1.5, position=(2.0, -3.0, 5.0))
        self._build_scene(q0)
        self._aim_camera([q0, *(pose for _, pose in cell.poses)])
        self._free = [s for s, node in enumerate(self._nodes) if node[3].startswith("/shapes/")]
        self._colours = list(self._base)
        gui = server.gui
        # a panel beside the scene, wide enough for the joints' names; no share button (it
        # would reach viser's share server: the page needs no network beyond this host)
        gui.configure_theme(control_width="large", show_share_button=False)
        gui.main_panel.dock_right()
        title = f"**{cell.id}**" + (f" · digest `{digest[:16]}`" if digest else "")
        if geometry:
            title += f" · geometry: {geometry}"
        if source:
            title += f"\n\nverdicts: {source}"
        self.title = gui.add_markdown(title, order=ORDER_TITLE)
        self.verdict_text = gui.add_markdown("", order=ORDER_VERDICT)
        self.legend = legend_entries(cell)
        with gui.add_folder("Legend", order=ORDER_LEGEND):
            self.legend_html = gui.add_html(legend_html(self.legend))
            has_covers = any(instance.robot.covers for instance in cell.robots)
            self.covers_box = gui.add_checkbox(
                "Recorded meshes (covers)",
                False,
                disabled=not has_covers,
                hint="the meshes the robot files' link shapes were fitted to, inside the shapes made translucent"
                if has_covers
                else "no link of this cell's robot files records covers",
            )
            self.covers_box.on_update(lambda _event: self.show_covers(self.covers_box.value))
            self.covers_text = gui.add_markdown("", visible=False)
        self.sliders = []
        with gui.add_folder("Joints", order=ORDER_JOINTS):
            for j in range(cell.n_joints):
                label, lo, hi, step, scale = joint_display(cell, j)
                slider = gui.add_slider(label, min=float(lo), max=float(hi), step=step, initial_value=float(q0[j] / scale))
                slider.on_update(lambda _event: self._from_sliders())
                self.sliders.append((slider, scale))
        names = [name for name, _ in cell.poses]
        if names:
            self.pose_menu = gui.add_dropdown("Pose", options=["(current)", *names], initial_value="(current)", order=ORDER_POSE)

            @self.pose_menu.on_update
            def _(_event) -> None:
                if self.pose_menu.value != "(current)":
                    self.set_pose(self.pose_menu.value)

        self.set_state(q0)

    # -- the recorded meshes -----------------------------------------------------------------
    def show_covers(self, on: bool) -> tuple[str, ...]:
        """Show (or hide) the recorded meshes (the robot files' `covers`) inside the shapes, the
        shapes translucent meanwhile. A mesh file that cannot be read is left out and named on the
        page. Returns the notes (the files left out)."""
        from .covers import cover_overlays

        with self._lock, self.server.atomic():
            if on and not self._cover_nodes:
                if self._covers is None:
                    self._covers = cover_overlays(self.cell, skip_missing=True, skip_unreadable=True)
                overlays, notes = self._covers
                scene = self.server.scene
                q = self.shown.q if self.shown is not None else self.cell.home
                frames = frame_poses(self.cell, q)
                for k, overlay in enumerate(overlays):
                    f = self.cell.frame_index(overlay.robot, overlay.frame)
                    if f not in self._frame_nodes:  # a frame without shapes of its own
                        self._frame_nodes[f] = scene.add_frame(f"/frames/{f}", show_axes=False)
                        self._place_frames(frames)
                    vertices = np.asarray(overlay.vertices, dtype=np.float32)
                    faces = np.asarray(overlay.faces, dtype=np.uint32)
                    self._cover_nodes.append(
                        scene.add_mesh_simple(f"/frames/{f}/cover{k}", vertices, faces, color=COVER_COLOUR, side="double")
                    )
                self.covers_text.content = "\n\n".join(f"- {note}" for note in notes)
                self.covers_text.visible = bool(notes)
            elif not on:
                for handle in self._cover_nodes:
                    handle.remove()
                self._cover_nodes = []
                self.covers_text.visible = False
            self._opacity = COVERED_OPACITY if on else None
            for s, node in enumerate(self._nodes):
                if self.cell.shape_roles[s] != Role.PLATFORM:
                    node[0].opacity = self._opacity
            if self.covers_box.value != on:
                self.covers_box.value = on
        return self._covers[1] if self._covers is not None else ()

    # -- the scene -------------------------------------------------------------------------
    # Each shape riding on one frame is a child of that frame's node, posed in it once: an update
    # moves the frames only. A capsule or cylinder between two frames is posed in the world at
    # every update (rebuilt when its length changes).
    def _build_scene(self, q: np.ndarray) -> None:
        scene = self.server.scene
        frames = frame_poses(self.cell, q)
        kinds = self.cell.arrays.shape_i
        self._frames = sorted({int(f) for f in kinds[:, SHAPE_FRAME]} | {int(f) for f in kinds[:, SHAPE_FRAME_B]})
        self._frame_nodes = {f: scene.add_frame(f"/frames/{f}", show_axes=False) for f in self._frames}
        self._place_frames(frames)
        for s, shape in enumerate(world_shapes(self.cell, q)):
            fa, fb = int(kinds[s, SHAPE_FRAME]), int(kinds[s, SHAPE_FRAME_B])
            if shape.kind in ("capsule", "cylinder") and fa != fb:
                node = self._add_shape(scene, f"/shapes/{s}", s, shape, None)
                self._place_free(node, shape)
            else:
                node = self._add_shape(scene, f"/frames/{fa}/shape{s}", s, shape, frames[fa])
            self._nodes.append(node)
        self.witness_line = None

    def _aim_camera(self, states) -> None:
        """Point the first camera of every client at the shapes (the platform left out) at each
        of `states` (rad / m): the states the page starts at or can jump to stay in view."""
        points = []
        for q in states:
            for shape in world_shapes(self.cell, q):
                for key in ("a", "b", "center"):
                    if getattr(shape, key) is not None:
                        points.append(getattr(shape, key))
                if shape.points is not None:
                    points.extend(shape.points)
        if not points:
            return
        points = np.array(points)
        lo, hi = points.min(axis=0), points.max(axis=0)
        centre, size = 0.5 * (lo + hi), max(float(np.max(hi - lo)), 0.5)
        self.server.initial_camera.look_at = tuple(centre.tolist())
        view = np.array([0.6, -0.75, 0.43])  # from the front right, above: a unit vector
        self.server.initial_camera.position = tuple((centre + 1.15 * size * view / np.linalg.norm(view)).tolist())

    def _place_frames(self, frames: np.ndarray) -> None:
        for f, handle in self._frame_nodes.items():
            handle.position = tuple(frames[f, :3, 3].tolist())
            handle.wxyz = _rotation_to_wxyz(frames[f, :3, :3])

    def _add_shape(self, scene, name: str, s: int, shape, frame: np.ndarray | None) -> list:
        """The node of shape s named `name`, posed in `frame` (4x4 world pose; None: in the
        world, posed by `_place_free`): [handle, kind, geometry key]."""
        position, rotation = _world_pose(shape)
        colour = self._base[s]
        opacity = self._opacity
        if shape.kind in ("capsule", "cylinder"):
            length = float(np.linalg.norm(np.array(shape.b) - np.array(shape.a)))
            if shape.kind == "cylinder":
                handle = scene.add_cylinder(name, radius=shape.radius, height=max(length, 1e-9), color=colour, opacity=opacity)
            else:
                v, f = capsule_mesh(length, shape.radius)
                handle = scene.add_mesh_simple(name, v, f, color=colour, opacity=opacity)
            key = (round(length, 9), shape.radius)
        elif shape.kind == "sphere":
            handle, key = scene.add_icosphere(name, radius=shape.radius, color=colour, opacity=opacity), shape.radius
        elif shape.kind == "box":
            size = tuple(2.0 * h for h in shape.half_extents)
            handle, key = scene.add_box(name, dimensions=size, color=colour, opacity=opacity), size
        elif shape.kind == "hull":
            points = np.array(shape.points)
            if frame is not None:
                points = (points - frame[:3, 3]) @ frame[:3, :3]
            handle, key = scene.add_mesh_simple(name, points, hull_faces(points), color=colour, opacity=opacity), None
            frame = None  # its vertices are already in the frame
        else:  # a half-space: a square of its plane, PLATFORM_SIZE wide
            handle = scene.add_box(name, dimensions=(PLATFORM_SIZE, PLATFORM_SIZE, 1e-3), color=colour, opacity=0.6)
            key = None
        if frame is not None and position is not None:
            r = frame[:3, :3]
            handle.position = tuple((r.T @ (position - frame[:3, 3])).tolist())
            handle.wxyz = _rotation_to_wxyz(r.T @ rotation)
        return [handle, shape.kind, key, name]

    def _place_free(self, node: list, shape) -> list:
        """Pose a capsule or cylinder between two frames in the world (rebuilt when its length
        changed); returns its node."""
        length = float(np.linalg.norm(np.array(shape.b) - np.array(shape.a)))
        if (round(length, 9), shape.radius) != node[2]:
            node[0].remove()
            s = int(node[3].rsplit("/", 1)[1])
            node[:] = self._add_shape(self.server.scene, node[3], s, shape, None)
        position, rotation = _world_pose(shape)
        node[0].position = tuple(position.tolist())
        node[0].wxyz = _rotation_to_wxyz(rotation)
        return node

    # -- the state -------------------------------------------------------------------------
    def set_state(self, q) -> Shown:
        """Show state q (rad / m, the cell's length): the verdict, the shapes placed, the
        sliders moved to it. Returns what is shown. A verdict source that fails (a service
        that does not answer) leaves the shapes uncoloured and the page saying why."""
        t0 = time.perf_counter()
        with self._lock:
            q = np.array(q, dtype=np.float64)
            try:
                verdict, error = self._verdict_of(q), None
            except Exception as exc:  # the page says so; nothing is shown as a verdict
                verdict, error = None, f"{type(exc).__name__}: {exc}" if not str(exc) else str(exc)
            with self.server.atomic():
                self._place_frames(frame_poses(self.cell, q))
                if self._free:
                    shapes = world_shapes(self.cell, q)
                    for s in self._free:
                        self._place_free(self._nodes[s], shapes[s])
                red, closest, witness = set(), set(), None
                if verdict is not None:
                    red = {self._index(x.a, x.a_shape) for x in verdict.collisions}
                    red |= {self._index(x.b, x.b_shape) for x in verdict.collisions}
                    if verdict.closest is not None:
                        c = verdict.closest
                        closest = {self._index(c.a, c.a_shape), self._index(c.b, c.b_shape)}
                        _, pa, pb = witness_points(self.cell, q, c.a, c.b)
                        witness = (pa, pb)
                for s, node in enumerate(self._nodes):
                    colour = COLLISION_COLOUR if s in red else CLOSEST_COLOUR if s in closest else self._base[s]
                    if self._colours[s] != colour:
                        node[0].color = colour
                        self._colours[s] = colour
                if self.witness_line is not None:
                    self.witness_line.remove()
                    self.witness_line = None
                if witness is not None:
                    colour = COLLISION_COLOUR if verdict.status == CheckStatus.COLLISION else CLOSEST_COLOUR
                    self.witness_line = self.server.scene.add_line_segments(
                        "/witness", np.array([[witness[0], witness[1]]]), colors=colour, thickness=3.0, thickness_units="screen"
                    )
                self._updating = True
                try:
                    for (slider, scale), value in zip(self.sliders, q):
                        slider.value = float(value / scale)
                finally:
                    self._updating = False
            self.shown = Shown(q, verdict, witness, (time.perf_counter() - t0) * 1e3, error)
            self.verdict_text.content = verdict_markdown(self.cell, self.shown)
            return self.shown

    def _index(self, name: str, part: int) -> int:
        """The shape row of a pair's side: its link's first shape plus the shape index."""
        return self.cell.shape_index(name) + max(part, 0)

    def _from_sliders(self) -> None:
        if self._updating:
            return
        self.set_state([slider.value * scale for slider, scale in self.sliders])

    def set_joint(self, j: int, value: float) -> Shown:
        """Move joint j's slider to `value` (its display unit: deg or m), as a user would."""
        slider, _ = self.sliders[j]
        slider.value = float(value)
        return self.shown

    def set_pose(self, name: str) -> Shown:
        """Show the cell's named pose."""
        return self.set_state(self.cell.pose(name))

    # -- a motion --------------------------------------------------------------------------
    def show_motion(self, approval) -> None:
        """Add the controls of an approved or rejected motion (`approval.Approval`): a time
        slider over its beat samples (each step one sample: the state shown at t is the one
        `approve` sampled at t), play/pause at real speed, the clearance of every sample over
        time with the margin, and a button to the first violation (or the closest instant)."""
        from beatguard import CheckMode, check_batch

        self.approval = approval
        t, q = np.asarray(approval.t), np.asarray(approval.q)
        self.clearance = check_batch(self.cell, q, mode=CheckMode.MINIMUM).distance
        v = approval.violation
        self.worst_t = float(v.t) if v is not None and v.t is not None else float(t[int(np.argmin(self.clearance))])
        self._aim_camera([*q[:: max(1, len(q) // 20)], q[-1]])  # the whole motion in view
        gui = self.server.gui
        with gui.add_folder("Motion", order=ORDER_MOTION):
            word = "APPROVED" if approval.approved else "REJECTED"
            gui.add_markdown(
                f"**{word}**: {approval.reason}; {approval.duration:.3f} s, {len(t)} samples at "
                f"{approval.beat * 1e3:g} ms, interpolation {approval.interpolation}"
            )
            step = float(np.min(np.diff(t))) if len(t) > 1 else 1.0
            self.time_slider = gui.add_slider(
                "t (s)",
                min=float(t[0]),
                max=float(t[-1]) if len(t) > 1 else float(t[0]) + 1.0,
                step=step,
                initial_value=float(t[0]),
            )
            self.time_slider.on_update(lambda _event: self._from_time())
            self.play_button = gui.add_button("Play / pause")
            self.play_button.on_click(lambda _event: self.toggle_play())
            label = "Go to the violation" if v is not None else "Go to the closest instant"
            gui.add_button(label).on_click(lambda _event: self.show_worst())
            margin = np.full(len(t), self.cell.margin * 1e3)
            # the violation (or the closest instant) as one point on the curve, at the sample shown there
            mark = np.full(len(t), np.nan)
            k = self.sample_at(self.worst_t)
            mark[k] = self.clearance[k] * 1e3
            what = "first violation" if v is not None else "closest instant"
            marker = "rgb({},{},{})".format(*(COLLISION_COLOUR if v is not None else CLOSEST_COLOUR))
            self.plot = gui.add_uplot(
                (t, self.clearance * 1e3, margin, mark),
                (
                    {"label": "t (s)"},
                    {"label": "clearance (mm)", "stroke": "rgb(70,130,200)", "width": 2},
                    {"label": "margin (mm)", "stroke": "rgb(220,30,30)", "dash": [6, 4]},
                    {"label": what, "stroke": marker, "width": 0, "points": {"show": True, "size": 9, "fill": marker}},
                ),
                # a fixed y range: uPlot's own would be NaN, from the marker's NaN (not drawn) samples
                scales={"x": {"time": False}, "y": {"auto": False, "range": self._clearance_range()}},
                title=f"clearance over time; {what} at t = {self.worst_t:.3f} s",
                aspect=1.6,
            )
        self._playing = threading.Event()
        self._player = None
        self.set_time(float(t[0]))

    def _clearance_range(self) -> tuple[float, float]:
        """The plot's y range (mm): the clearance's finite values and the margin, padded."""
        values = np.concatenate([self.clearance[np.isfinite(self.clearance)], [self.cell.margin]]) * 1e3
        lo, hi = float(min(values.min(), 0.0)), float(values.max())
        pad = 0.08 * max(hi - lo, 1.0)
        return lo - (pad if lo < 0.0 else 0.0), hi + pad

    def sample_at(self, time_s: float) -> int:
        """Index of the beat sample shown at time `time_s` (s): the last at or before it."""
        t = self.approval.t
        return int(np.clip(np.searchsorted(t, time_s + 1e-9 * max(1.0, abs(time_s)), side="right") - 1, 0, len(t) - 1))

    def set_time(self, time_s: float) -> Shown:
        """Show the motion's sample at `time_s` (s), the time slider moved to it."""
        k = self.sample_at(time_s)
        with self._lock:
            self._updating = True
            try:
                self.time_slider.value = float(self.approval.t[k])
            finally:
                self._updating = False
            return self.set_state(self.approval.q[k])

    def state_at(self, time_s: float) -> np.ndarray:
        """The motion's state at `time_s` (s): a beat sample at its time; between two samples,
        the motion there as approve modelled it: the straight line for linear interpolation,
        else the Hermite spline through the two samples' positions and velocities (and
        accelerations, for a quintic or ruckig motion)."""
        from beatguard.curves import hermite

        a = self.approval
        k = self.sample_at(time_s)
        if k + 1 >= len(a.t) or time_s <= a.t[k]:
            return np.array(a.q[k])
        two = slice(k, k + 2)
        if a.interpolation == "linear":
            curve = hermite(a.t[two], a.q[two])
        elif a.interpolation in ("quintic", "ruckig") and a.qdd is not None:
            curve = hermite(a.t[two], a.q[two], a.qd[two], a.qdd[two])
        else:
            curve = hermite(a.t[two], a.q[two], a.qd[two])
        return curve.sample([float(time_s)])[0][0]

    def show_worst(self) -> Shown:
        """Show the motion at its first violation's instant (between samples too), or at its
        closest sample; the time slider at the sample at or before it."""
        with self._lock:
            shown = self.set_time(self.worst_t)
            if self.approval.violation is not None:
                shown = self.set_state(self.state_at(self.worst_t))
            return shown

    def _from_time(self) -> None:
        if not self._updating:
            self.set_time(self.time_slider.value)

    def toggle_play(self) -> None:
        """Start playing the motion at real speed from the slider's time (from the start at
        its end), or pause it."""
        if self._playing.is_set():
            self._playing.clear()
            return
        self._playing.set()
        self._player = threading.Thread(target=self._play, daemon=True, name="beatguard-view-play")
        self._player.start()

    def _play(self) -> None:
        t = self.approval.t
        start = float(self.time_slider.value)
        if start >= t[-1]:
            start = float(t[0])
        clock = time.monotonic() - (start - float(t[0]))
        while self._playing.is_set():
            now = float(t[0]) + time.monotonic() - clock
            self.set_time(min(now, float(t[-1])))
            if now >= t[-1]:
                break
            time.sleep(max(0.0, min(self.approval.beat, 0.03)))
        self._playing.clear()

    def stop(self) -> None:
        """Stop playing (the server is the caller's to stop)."""
        if hasattr(self, "_playing"):
            self._playing.clear()


def serve(
    cell: Cell,
    q=None,
    *,
    approval=None,
    host: str = "127.0.0.1",
    port: int = 8080,
    digest: str | None = None,
    geometry: str | None = None,
    verdict_of=None,
    source: str | None = None,
    verbose: bool = False,
):
    """Start a viser server on host:port with the cell's page (and the controls of a motion,
    an `Approval`; `verdict_of` and `source` as `CellView` takes them); returns (server, view).
    The caller stops it with `server.stop()`."""
    import viser

    server = viser.ViserServer(host=host, port=port, verbose=verbose)
    try:
        view = CellView(server, cell, q, digest=digest, geometry=geometry, verdict_of=verdict_of, source=source)
    except BaseException:
        server.stop()
        raise
    if approval is not None:
        view.show_motion(approval)
    return server, view


__all__ = [
    "CellView",
    "Shown",
    "capsule_mesh",
    "hull_faces",
    "joint_display",
    "legend_entries",
    "legend_html",
    "serve",
    "verdict_markdown",
]
