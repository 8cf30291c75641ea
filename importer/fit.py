"""Covering fits of a vertex set: one capsule, box, sphere, cylinder or convex hull that holds every vertex.

`fit_vertices(vertices, kind)` takes an (N, 3) float64 array in metres (a link's collision
meshes in the link frame, a fixture in the world frame) and returns a `Fit` in the same frame.

Method
------
Every shape here is convex, so a shape holds the vertices exactly when it holds their convex
hull: the search runs on the hull's vertices (scipy's Qhull; all vertices when the hull is
degenerate: fewer than four points, or all on a plane or a line), and the final coverage step
runs on every vertex.

- **capsule** (axis segment A-B, radius r). For an axis line (direction u through point c) and
  a radius r at least the largest distance of a vertex from the line, the shortest covering
  segment is closed form: a vertex at axial position t_i and distance rho_i from the line needs
  t_i - sqrt(r^2 - rho_i^2) <= t_B and t_i + sqrt(r^2 - rho_i^2) >= t_A, so
  t_B = max_i(t_i - s_i), t_A = min_i(t_i + s_i) (one point when t_B < t_A). The volume
  pi r^2 |AB| + 4/3 pi r^3 is then a function of (u, c, r). Candidate axes: the three principal
  axes of the hull, a long chord (the vertex farthest from the one farthest from the centroid),
  the axes of the minimal box below, and 30 directions spread over a hemisphere; for each,
  c = the centre of the smallest circle holding the vertices projected along u, and the best r
  from a scan then a golden-section search. The three best candidates are refined by
  Nelder-Mead over direction, line point and radius; every point it tries is a covering capsule
  by construction, so the search only trades volume.
- **box** (centre, orientation, full edge lengths). For each hull face normal and each
  principal axis n: the hull projected on the plane normal to n, and its minimum-area enclosing
  rectangle there (an edge of the 2D hull is flush with it: rotating calipers over the 2D hull
  edges); the extent along n is the third edge. The smallest-volume box is kept, its axes
  relabelled to the rotation closest to the identity. A box's own corners give back that box.
- **sphere**: the minimal enclosing ball (Welzl's move-to-front algorithm on the hull vertices).
- **cylinder** (axis segment A-B between the cap centres, radius r): for an axis direction u, the
  smallest covering cylinder along u has the smallest circle of the vertices projected along u
  as its cross-section and their extent along u as its length, so its volume pi r^2 |AB| is a
  function of u. Candidate directions: the principal axes, the long chord, the minimal box's
  axes and 30 directions over a hemisphere; the best is refined by Nelder-Mead over u.
- **hull** (at most `HULL_VERTICES` vertices): the convex hull itself when it has so few;
  otherwise `outer_hull` cuts a box of support planes corner by corner with the hull's own
  facet planes (each plane holds every vertex, so their intersection does). Then it is grown
  about its vertices' centroid (a homothety, the vertex count kept) until every vertex lies
  `TOLERANCE` inside each facet plane.

Guarantee
---------
Whatever the search found, the final step recomputes the shape's size from ALL the vertices in
float64: the capsule radius is the largest distance of a vertex from the final segment, the
sphere radius the largest distance from the final centre, the cylinder radius the largest
distance of a vertex from the final axis line and its caps the vertices' extent along it, the
box edges the extent of the vertices along the final axes (the axes recomputed from the rpy that is reported, so the
numbers written to a file are the ones that cover). Then the size is inflated by
`TOLERANCE` = 1e-9 m (radius + 1e-9, each half edge + 1e-9, each cylinder cap 1e-9 further out). So every vertex lies inside the
shape with 1e-9 m to spare, which absorbs the rounding of recomputing a distance
(about 1e-16 relative) and of a file's decimal numbers read back: the check "distance <= radius"
(capsule, sphere), "|local coordinate| <= half edge" (box) or "distance from the axis line <=
radius and axial position within [0, |AB|]" (cylinder) holds for every vertex in float64.
`Fit.largest_vertex_distance` reports the largest vertex distance (capsule, sphere), or the
largest "inflation needed" of a vertex (box: max_k(|x_k| - h_k); cylinder: the largest of the
radial excess rho - r and the axial excesses beyond either cap; <= -TOLERANCE: inside).

numpy and scipy only (no mesh library): meshes are loaded elsewhere (`beatguard.importer.mesh`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "KINDS",
    "TOLERANCE",
    "Fit",
    "capsule_volume",
    "cylinder_volume",
    "fit_vertices",
    "rotation_from_rpy",
    "rpy_from_rotation",
]

TOLERANCE = 1e-9  # m: outward inflation of every fitted shape (see the module docstring)
SEARCH_LIMIT = 300  # hull vertices above which `search_cells` thins the search set
KINDS = ("capsule", "box", "sphere", "cylinder")
HULL_VERTICES = 24  # the most vertices of a fitted hull (`outer_hull`)
HULL_GROWTH_LIMIT = 1e-6  # m: a hull that must grow more than this to hold its points is refused (a sliver)


@dataclass(frozen=True)
class Fit:
    """A shape that holds every vertex of the set it was fitted to, in that set's frame.

    capsule: axis end points `a`, `b` (3,), `radius`; cylinder: the same, `a`, `b` its cap
    centres. sphere: `center` (3,), `radius`.
    hull: `points` (V, 3), the vertices of a convex polytope.
    box: `center` (3,), `rpy` (rad, fixed-axis X-Y-Z: R = Rz(yaw) Ry(pitch) Rx(roll), whose
    columns are the box's axes), `size` (3,) full edge lengths. Lengths in m, volumes in m^3.
    `largest_vertex_distance`: capsule/sphere, the largest distance of a vertex from the axis
    segment / centre (<= radius - TOLERANCE); box, the largest max_k(|x_k| - size_k / 2) of a
    vertex in box coordinates, cylinder, the largest radial or axial excess of a vertex
    (<= -TOLERANCE: inside), hull, the largest facet-plane height of a vertex (<= -TOLERANCE:
    inside); for an `exact` primitive, 0 (box, cylinder: its corners lie on it)
    or the radius (sphere).
    """

    kind: str
    a: np.ndarray | None
    b: np.ndarray | None
    radius: float | None
    center: np.ndarray | None
    rpy: np.ndarray | None
    size: np.ndarray | None
    volume: float
    hull_volume: float
    largest_vertex_distance: float
    n_vertices: int
    exact: bool = False  # a primitive kept as itself (beatguard.importer.mesh.exact_fit), not a covering fit
    points: np.ndarray | None = None  # hull: its vertices (V, 3)

    @property
    def volume_ratio(self) -> float:
        """Shape volume over hull volume (inf when the hull is flat)."""
        return self.volume / self.hull_volume if self.hull_volume > 0.0 else math.inf

    @property
    def length(self) -> float:
        """Capsule, cylinder: |AB|, m; 0 for the other kinds."""
        return float(np.linalg.norm(self.b - self.a)) if self.kind in ("capsule", "cylinder") else 0.0

    @property
    def rotation(self) -> np.ndarray | None:
        """Box: the 3x3 rotation whose columns are the box axes; None for the other kinds."""
        return rotation_from_rpy(self.rpy) if self.kind == "box" else None


def capsule_volume(radius: float, length: float) -> float:
    return math.pi * radius * radius * length + 4.0 / 3.0 * math.pi * radius**3


def fit_vertices(vertices: np.ndarray, kind: str = "capsule", *, search_cells: int | None = None) -> Fit:
    """The covering `kind` ("capsule", "box", "sphere", "cylinder" or "hull", a convex polytope
    of at most `HULL_VERTICES` vertices: `outer_hull`) of `vertices` (N, 3), m.

    `search_cells`: when the hull has more vertices than `SEARCH_LIMIT`, search the shape's
    placement on one hull vertex per cell of a grid of this many cells along the longest extent
    (fast for large smooth meshes); the final size still covers every vertex (module docstring).
    Raises ValueError for an unknown kind, an empty set, a wrong shape or a non-finite vertex.
    """
    if kind not in KINDS and kind != "hull":
        raise ValueError(f"unknown shape kind {kind!r}; expected one of {', '.join(KINDS)}, hull")
    points = np.asarray(vertices, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"expected vertices of shape (N, 3), got {points.shape}")
    if len(points) == 0:
        raise ValueError("no vertices")
    if not np.all(np.isfinite(points)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(points), axis=1))[0])
        raise ValueError(f"vertex {bad} is not finite: {points[bad].tolist()}")
    hull, hull_volume = _hull(points)
    if kind == "hull":
        return _hull_fit(points, hull, hull_volume)
    if search_cells is not None and len(hull) > SEARCH_LIMIT:
        hull = _thinned(hull, search_cells)
    if kind == "sphere":
        center, _ = _min_ball(hull)
        return _sphere_fit(points, center, hull_volume)
    if kind == "box":
        rotation = _min_box_rotation(hull)
        return _box_fit(points, rotation, hull_volume)
    if kind == "cylinder":
        return _cylinder_fit(points, hull, hull_volume)
    return _capsule_fit(points, hull, hull_volume)


def _thinned(points: np.ndarray, cells: int) -> np.ndarray:
    """One point per occupied cell of a grid with `cells` cells along the longest extent."""
    low = points.min(axis=0)
    size = float(np.max(np.ptp(points, axis=0))) / cells
    if size <= 0.0:
        return points
    index = np.minimum(np.floor((points - low) / size).astype(np.int64), cells)  # 0..cells per axis
    _, first = np.unique(index @ np.array([1, cells + 1, (cells + 1) ** 2]), return_index=True)
    return points[np.sort(first)]


# --- hull --------------------------------------------------------------------------------------


def _hull(points: np.ndarray) -> tuple[np.ndarray, float]:
    """The hull's vertices (all unique points when the hull is degenerate) and its volume (m^3)."""
    unique = np.unique(points, axis=0)
    if len(unique) < 4:
        return unique, 0.0
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(unique)
    except QhullError:  # flat or collinear: no 3D hull, no volume
        return unique, 0.0
    return unique[hull.vertices], float(hull.volume)


def outer_hull(points: np.ndarray, max_vertices: int) -> np.ndarray:
    """The vertices (K, 3), K <= `max_vertices`, of a convex polytope that holds every point of
    `points` (N, 3, a full-dimensional set), m: the convex hull itself when it has few enough
    vertices; otherwise the intersection of support planes of the hull, each holding every
    point: the six axis-aligned ones, then, one at a time, the hull facet plane that the
    polytope's farthest-out corner (the largest facet-plane height over the hull's facets)
    violates most, cutting that corner off, while the corner count stays within the limit.
    ValueError for a flat or degenerate set."""
    from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

    try:
        hull = ConvexHull(points)
    except (QhullError, ValueError) as exc:
        raise ValueError("the points span no volume (flat, on a line or too few)") from exc
    vertices = points[hull.vertices]
    if len(vertices) <= max_vertices:
        return vertices
    facets = hull.equations  # n.x + d <= 0 inside, unit n
    inside = vertices.mean(axis=0)
    normals = [np.array(v, dtype=np.float64) for v in np.vstack([np.eye(3), -np.eye(3)])]

    def corners(ns):
        n = np.array(ns)
        offsets = (vertices @ n.T).max(axis=0)  # support planes: every point on their inner side
        c = HalfspaceIntersection(np.column_stack([n, -offsets]), inside).intersections
        return c[ConvexHull(c).vertices]

    best = corners(normals)
    for _ in range(4 * max_vertices):
        height = best @ facets[:, :3].T + facets[:, 3]  # (corners, facets)
        worst = int(np.argmax(height.max(axis=1)))
        if height[worst].max() <= 1e-12:
            break
        cut = facets[int(np.argmax(height[worst])), :3]
        trial = corners([*normals, cut])
        if len(trial) > max_vertices:
            break
        normals.append(cut)
        best = trial
    return best


def hull_growth(vertices: np.ndarray, planes: np.ndarray, offset: float) -> float:
    """The factor g of the homothety about the vertices' centroid that moves every facet plane
    of their hull (`planes`: n.x + d <= 0 inside, unit n) out by at least `offset` m: facet f
    moves by g x the centroid's depth below it, so g = offset / the smallest depth (inf when
    the centroid is on a facet: no volume)."""
    centre = vertices.mean(axis=0)
    depth = float(np.min(-(planes[:, :3] @ centre + planes[:, 3])))
    return offset / depth if depth > 0.0 else math.inf


def _hull_fit(points: np.ndarray, hull: np.ndarray, hull_volume: float) -> Fit:
    """A convex polytope of at most HULL_VERTICES vertices holding every point (`outer_hull`),
    grown about its vertices' centroid until every point lies TOLERANCE inside each facet."""
    from scipy.spatial import ConvexHull

    if hull_volume <= 0.0:
        raise ValueError("the points span no volume: a hull needs a solid")
    corners = outer_hull(hull, HULL_VERTICES)
    centre = corners.mean(axis=0)
    planes = ConvexHull(corners).equations
    height = float((points @ planes[:, :3].T + planes[:, 3]).max())
    grow = hull_growth(corners, planes, max(height, 0.0) + 2.0 * TOLERANCE)
    if grow * float(np.linalg.norm(corners - centre, axis=1).max()) > HULL_GROWTH_LIMIT:
        raise ValueError(
            f"the points are too thin for a hull (growing it to hold them would move a vertex more than {HULL_GROWTH_LIMIT:g} m)"
        )
    corners = centre + (corners - centre) * (1.0 + grow)
    outer = ConvexHull(corners)
    worst = float((points @ outer.equations[:, :3].T + outer.equations[:, 3]).max())
    if worst > -TOLERANCE:
        raise ValueError(f"the fitted hull misses a vertex by {worst:.3g} m")
    return Fit(
        kind="hull",
        a=None,
        b=None,
        radius=None,
        center=None,
        rpy=None,
        size=None,
        volume=float(outer.volume),
        hull_volume=hull_volume,
        largest_vertex_distance=worst,
        n_vertices=len(points),
        points=corners,
    )


def _hull_normals(hull_points: np.ndarray) -> np.ndarray:
    """Unit normals of the hull's facets (deduplicated up to sign); none for a degenerate hull."""
    if len(hull_points) < 4:
        return np.zeros((0, 3))
    from scipy.spatial import ConvexHull, QhullError

    try:
        normals = ConvexHull(hull_points).equations[:, :3]
    except QhullError:
        return np.zeros((0, 3))
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    flip = (normals[:, 0] < -1e-12) | ((np.abs(normals[:, 0]) <= 1e-12) & (normals[:, 1] < 0))
    normals[flip] *= -1.0
    return np.unique(np.round(normals, 9), axis=0)


def _principal_axes(points: np.ndarray) -> np.ndarray:
    """3x3, columns = principal axes of the points (a right-handed frame)."""
    centred = points - points.mean(axis=0)
    _, vectors = np.linalg.eigh(centred.T @ centred)
    if np.linalg.det(vectors) < 0:
        vectors[:, 0] *= -1.0
    return vectors


def _frame_with_z(n: np.ndarray) -> np.ndarray:
    """A right-handed 3x3 rotation whose third column is the unit vector n."""
    n = n / np.linalg.norm(n)
    x = np.array([0.0, -n[2], n[1]]) if abs(n[0]) < 0.9 else np.array([n[2], 0.0, -n[0]])  # helper e_x or e_y, x n
    x /= np.linalg.norm(x)
    y = np.array([n[1] * x[2] - n[2] * x[1], n[2] * x[0] - n[0] * x[2], n[0] * x[1] - n[1] * x[0]])  # n x x
    return np.column_stack([x, y, n])


# --- sphere ------------------------------------------------------------------------------------


def _ball_through(support: list[np.ndarray]) -> tuple[np.ndarray, float]:
    """The smallest ball with every support point on its boundary (centre in their affine span)."""
    p0 = support[0]
    if len(support) == 1:
        return p0.copy(), 0.0
    v = np.array([p - p0 for p in support[1:]])
    gram = v @ v.T
    lam = np.linalg.lstsq(2.0 * gram, np.diag(gram), rcond=None)[0]
    center = p0 + lam @ v
    return center, float(max(np.linalg.norm(p - center) for p in support))


def _min_ball(points: np.ndarray, seed: int = 0) -> tuple[np.ndarray, float]:
    """The minimal enclosing ball of points (N, d), d = 2 or 3: Welzl's algorithm in its
    move-to-front loop form on a shuffled copy (expected linear time). Numerically near
    minimal; the callers make coverage exact afterwards."""
    pts = points[np.random.default_rng(seed).permutation(len(points))]
    dim = pts.shape[1]

    def ball(limit: int, support: list[np.ndarray]) -> tuple[np.ndarray, float]:
        center, radius = _ball_through(support) if support else (pts[0].copy(), 0.0)
        start = 0 if support else 1
        if len(support) == dim + 1:
            return center, radius
        i = start
        while i < limit:
            dist = np.linalg.norm(pts[i:limit] - center, axis=1)
            outside = np.flatnonzero(dist > radius * (1.0 + 1e-12) + 1e-15)
            if len(outside) == 0:
                break
            i += int(outside[0])
            center, radius = ball(i, [*support, pts[i]])
            i += 1
        return center, radius

    return ball(len(pts), [])


def _sphere_fit(points: np.ndarray, center: np.ndarray, hull_volume: float) -> Fit:
    largest = float(np.max(np.linalg.norm(points - center, axis=1)))
    radius = largest + TOLERANCE
    return Fit(
        kind="sphere",
        a=None,
        b=None,
        radius=radius,
        center=center,
        rpy=None,
        size=None,
        volume=4.0 / 3.0 * math.pi * radius**3,
        hull_volume=hull_volume,
        largest_vertex_distance=largest,
        n_vertices=len(points),
    )


# --- box ---------------------------------------------------------------------------------------


def _min_rectangle(xy: np.ndarray) -> tuple[float, np.ndarray]:
    """Minimum-area rectangle holding 2D points: (area, 2x2 rotation whose columns are its axes).
    One side is flush with an edge of the points' 2D hull (Freeman & Shapira)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        ring = xy[ConvexHull(xy).vertices]
    except (QhullError, ValueError):  # collinear or too few points
        ring = xy
    edges = np.roll(ring, -1, axis=0) - ring
    lengths = np.linalg.norm(edges, axis=1)
    edges = edges[lengths > 1e-15] / lengths[lengths > 1e-15, None]
    if len(edges) == 0:
        return 0.0, np.eye(2)
    normals = np.column_stack([-edges[:, 1], edges[:, 0]])
    u = ring @ edges.T  # (points, edges)
    v = ring @ normals.T
    areas = np.ptp(u, axis=0) * np.ptp(v, axis=0)
    best = int(np.argmin(areas))
    return float(areas[best]), np.column_stack([edges[best], normals[best]])


def _min_box_rotation(hull: np.ndarray) -> np.ndarray:
    """The rotation (columns = box axes) of the smallest box found over the candidate normals."""
    candidates = [*_hull_normals(hull), *_principal_axes(hull).T]
    best_volume, best = math.inf, np.eye(3)
    for n in candidates:
        frame = _frame_with_z(n)
        local = hull @ frame
        area, rect = _min_rectangle(local[:, :2])
        volume = area * np.ptp(local[:, 2])
        if volume < best_volume * (1.0 - 1e-12):
            xy = frame[:, :2] @ rect
            rotation = np.column_stack([xy, np.cross(xy[:, 0], xy[:, 1])])
            best_volume, best = volume, rotation
    if not np.isfinite(best_volume) or best_volume <= 0.0:  # flat or tiny: the principal frame
        best = _principal_axes(hull)
    return best


def rpy_from_rotation(rotation: np.ndarray) -> np.ndarray:
    """Fixed-axis X-Y-Z angles (rad) of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r = np.asarray(rotation, dtype=np.float64)
    pitch = math.atan2(-r[2, 0], math.hypot(r[0, 0], r[1, 0]))
    if math.hypot(r[0, 0], r[1, 0]) < 1e-12:  # gimbal lock: yaw folded into roll
        return np.array([math.atan2(-r[1, 2], r[1, 1]), pitch, 0.0])
    return np.array([math.atan2(r[2, 1], r[2, 2]), pitch, math.atan2(r[1, 0], r[0, 0])])


def rotation_from_rpy(rpy) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) for rpy = (roll, pitch, yaw), rad."""
    roll, pitch, yaw = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _nearest_to_identity(rotation: np.ndarray) -> np.ndarray:
    """The same box axes relabelled (permuted, signs flipped; still right-handed) to be the
    rotation closest to the identity (largest trace): small rpy for a box that is nearly aligned."""
    best, best_trace = rotation, -math.inf
    for perm in ((0, 1, 2), (1, 2, 0), (2, 0, 1), (0, 2, 1), (2, 1, 0), (1, 0, 2)):
        for signs in np.array(np.meshgrid([1.0, -1.0], [1.0, -1.0], [1.0, -1.0])).T.reshape(-1, 3):
            candidate = rotation[:, perm] * signs
            if np.linalg.det(candidate) > 0.0 and np.trace(candidate) > best_trace + 1e-12:
                best, best_trace = candidate, float(np.trace(candidate))
    return best


def _box_fit(points: np.ndarray, rotation: np.ndarray, hull_volume: float) -> Fit:
    rpy = rpy_from_rotation(_nearest_to_identity(rotation))
    rotation = rotation_from_rpy(rpy)  # the axes the reported rpy gives, not the search's
    local = points @ rotation
    low, high = local.min(axis=0), local.max(axis=0)
    center = rotation @ (0.5 * (low + high))
    half = np.max(np.abs((points - center) @ rotation), axis=0) + TOLERANCE
    needed = float(np.max(np.abs((points - center) @ rotation) - half))
    size = 2.0 * half
    return Fit(
        kind="box",
        a=None,
        b=None,
        radius=None,
        center=center,
        rpy=rpy,
        size=size,
        volume=float(np.prod(size)),
        hull_volume=hull_volume,
        largest_vertex_distance=needed,
        n_vertices=len(points),
    )


# --- capsule -----------------------------------------------------------------------------------


def _segment_distances(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    denom = float(ab @ ab)
    t = np.zeros(len(points)) if denom == 0.0 else np.clip((points - a) @ ab / denom, 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def _trimmed(t: np.ndarray, rho2: np.ndarray, radius: float) -> tuple[float, float]:
    """Axial end positions (t_a, t_b) of the shortest covering segment at `radius`."""
    s = np.sqrt(np.maximum(radius * radius - rho2, 0.0))
    t_a, t_b = float(np.min(t + s)), float(np.max(t - s))
    if t_b < t_a:  # a ball of this radius covers: one point
        mid = 0.5 * (t_a + t_b)
        return mid, mid
    return t_a, t_b


def _axis_coords(points: np.ndarray, direction: np.ndarray, offset: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Axial t and squared distance from the line; frame = _frame_with_z(direction), offset in its xy."""
    frame = _frame_with_z(direction)
    local = points @ frame
    dx, dy = local[:, 0] - offset[0], local[:, 1] - offset[1]
    return local[:, 2], dx * dx + dy * dy, frame


def _best_radius(t: np.ndarray, rho2: np.ndarray) -> tuple[float, float]:
    """(volume, radius) of the best capsule on a fixed line: a scan, then a golden-section search."""
    r_min = math.sqrt(float(rho2.max()))
    span = float(np.ptp(t))
    r_max = max(r_min, math.sqrt(r_min * r_min + 0.25 * span * span)) + 1e-12

    def volume(r: float) -> float:
        t_a, t_b = _trimmed(t, rho2, r)
        return capsule_volume(r, t_b - t_a)

    grid = np.linspace(r_min, r_max, 33)
    values = [volume(r) for r in grid]
    k = int(np.argmin(values))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    golden = (math.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = hi - golden * (hi - lo), lo + golden * (hi - lo)
    f1, f2 = volume(x1), volume(x2)
    for _ in range(40):
        if f1 < f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - golden * (hi - lo)
            f1 = volume(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + golden * (hi - lo)
            f2 = volume(x2)
    best = min([(values[k], float(grid[k])), (f1, x1), (f2, x2)])
    return best


def _capsule_on_axis(hull: np.ndarray, direction: np.ndarray) -> tuple[float, np.ndarray]:
    """(volume, parameters) of the best capsule along `direction` through the centre of the
    smallest circle of the projected hull; parameters = (theta, phi, px, py, pz, r)."""
    direction = direction / np.linalg.norm(direction)
    frame = _frame_with_z(direction)
    local = hull @ frame
    circle_center, _ = _min_ball(local[:, :2])
    t, rho2, _ = _axis_coords(hull, direction, circle_center)
    volume, radius = _best_radius(t, rho2)
    theta, phi = math.acos(max(-1.0, min(1.0, direction[2]))), math.atan2(direction[1], direction[0])
    # the line point as a world point, so that it stays meaningful when the direction changes
    point = frame[:, :2] @ circle_center
    return volume, np.array([theta, phi, *point, radius])


def _capsule_from_params(hull: np.ndarray, params: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(volume, a, b) of the covering capsule whose axis has the direction of (theta, phi) and
    passes through the world point (px, py, pz) moved along that direction, radius at least r."""
    theta, phi, px, py, pz, r = params
    direction = np.array([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)])
    frame = _frame_with_z(direction)
    offset = np.array([px, py, pz]) @ frame[:, :2]
    t, rho2, frame = _axis_coords(hull, direction, offset)
    radius = max(abs(r), math.sqrt(float(rho2.max())))
    t_a, t_b = _trimmed(t, rho2, radius)
    base = frame[:, 0] * offset[0] + frame[:, 1] * offset[1]
    return capsule_volume(radius, t_b - t_a), base + t_a * direction, base + t_b * direction


def _nelder_mead(f, x0: np.ndarray, step: np.ndarray, iterations: int = 300) -> tuple[np.ndarray, float]:
    n = len(x0)
    simplex = [x0] + [x0 + np.eye(n)[i] * step[i] for i in range(n)]
    values = [f(x) for x in simplex]
    for _ in range(iterations):
        order = np.argsort(values)
        simplex, values = [simplex[i] for i in order], [values[i] for i in order]
        centroid = np.mean(simplex[:-1], axis=0)
        reflected = centroid + (centroid - simplex[-1])
        fr = f(reflected)
        if fr < values[0]:
            expanded = centroid + 2.0 * (centroid - simplex[-1])
            fe = f(expanded)
            simplex[-1], values[-1] = (expanded, fe) if fe < fr else (reflected, fr)
        elif fr < values[-2]:
            simplex[-1], values[-1] = reflected, fr
        else:
            contracted = centroid + 0.5 * (simplex[-1] - centroid)
            fc = f(contracted)
            if fc < values[-1]:
                simplex[-1], values[-1] = contracted, fc
            else:
                simplex = [simplex[0]] + [simplex[0] + 0.5 * (x - simplex[0]) for x in simplex[1:]]
                values = [values[0]] + [f(x) for x in simplex[1:]]
    k = int(np.argmin(values))
    return simplex[k], values[k]


def _hemisphere(n: int) -> np.ndarray:
    """n unit directions spread evenly over the upper hemisphere (a Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = k / n
    phi = math.pi * (1.0 + math.sqrt(5.0)) * k
    ring = np.sqrt(1.0 - z * z)
    return np.column_stack([ring * np.cos(phi), ring * np.sin(phi), z])


def _capsule_fit(points: np.ndarray, hull: np.ndarray, hull_volume: float) -> Fit:
    if len(hull) == 1:
        return _capsule_result(points, hull[0], hull[0], hull_volume)
    axes = list(_principal_axes(hull).T)
    far = hull[int(np.argmax(np.linalg.norm(hull - hull.mean(axis=0), axis=1)))]  # a long chord: two farthest-point
    other = hull[int(np.argmax(np.linalg.norm(hull - far, axis=1)))]  # sweeps approximate the diameter
    axes.append(other - far)
    axes += list(_min_box_rotation(hull).T)
    axes += list(_hemisphere(30))  # a coarse global sample: the candidates above can all miss the best basin
    candidates = []
    for u in axes:
        if np.linalg.norm(u) > 0.0:
            volume, p = _capsule_on_axis(hull, u)
            candidates.append((volume, p))
    candidates.sort(key=lambda c: c[0])
    scale = float(np.max(np.ptp(hull, axis=0)))
    best_volume, best = math.inf, None
    for _, p in candidates[:3]:
        x0 = p.copy()
        step = np.array([0.05, 0.05, 0.02 * scale, 0.02 * scale, 0.02 * scale, 0.02 * scale])
        x, value = _nelder_mead(lambda x: _capsule_from_params(hull, x)[0], x0, step)
        if value < best_volume:
            best_volume, best = value, x
    _, a, b = _capsule_from_params(hull, best)
    return _capsule_result(points, a, b, hull_volume)


def _capsule_result(points: np.ndarray, a: np.ndarray, b: np.ndarray, hull_volume: float) -> Fit:
    largest = float(np.max(_segment_distances(points, a, b)))
    radius = largest + TOLERANCE
    return Fit(
        kind="capsule",
        a=a,
        b=b,
        radius=radius,
        center=None,
        rpy=None,
        size=None,
        volume=capsule_volume(radius, float(np.linalg.norm(b - a))),
        hull_volume=hull_volume,
        largest_vertex_distance=largest,
        n_vertices=len(points),
    )


# --- cylinder ----------------------------------------------------------------------------------


def cylinder_volume(radius: float, length: float) -> float:
    return math.pi * radius * radius * length


def _direction(theta: float, phi: float) -> np.ndarray:
    return np.array([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)])


def _min_circle(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """The smallest circle holding 2D points: the randomised incremental algorithm (Welzl's, as
    three nested loops) on the points' 2D hull, in plain floats. Numerically near minimal; the
    caller makes coverage exact afterwards."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        ring = xy[ConvexHull(xy).vertices]
    except (QhullError, ValueError):  # collinear or too few points
        ring = np.unique(xy, axis=0)
    pts = [(float(x), float(y)) for x, y in ring[np.random.default_rng(0).permutation(len(ring))]]

    def outside(p, c) -> bool:
        return (p[0] - c[0]) ** 2 + (p[1] - c[1]) ** 2 > c[2] * (1.0 + 1e-12) + 1e-30

    def two(p, q):
        cx, cy = 0.5 * (p[0] + q[0]), 0.5 * (p[1] + q[1])
        return cx, cy, (p[0] - cx) ** 2 + (p[1] - cy) ** 2

    def three(p, q, r):
        ax, ay, bx, by = q[0] - p[0], q[1] - p[1], r[0] - p[0], r[1] - p[1]
        d = 2.0 * (ax * by - ay * bx)
        if abs(d) < 1e-300:  # collinear: the circle on the farthest pair
            return max((two(p, q), two(p, r), two(q, r)), key=lambda c: c[2])
        a2, b2 = ax * ax + ay * ay, bx * bx + by * by
        ux, uy = (by * a2 - ay * b2) / d, (ax * b2 - bx * a2) / d
        return p[0] + ux, p[1] + uy, ux * ux + uy * uy

    c = (pts[0][0], pts[0][1], 0.0)  # centre x, y and squared radius
    for i in range(1, len(pts)):
        if outside(pts[i], c):
            c = (pts[i][0], pts[i][1], 0.0)
            for j in range(i):
                if outside(pts[j], c):
                    c = two(pts[i], pts[j])
                    for k in range(j):
                        if outside(pts[k], c):
                            c = three(pts[i], pts[j], pts[k])
    return np.array([c[0], c[1]]), math.sqrt(c[2])


def _cylinder_on_axis(hull: np.ndarray, direction: np.ndarray) -> tuple[float, np.ndarray]:
    """(volume, the axis line's point as a world point) of the smallest cylinder along `direction`."""
    direction = direction / np.linalg.norm(direction)
    frame = _frame_with_z(direction)
    local = hull @ frame
    center, radius = _min_circle(local[:, :2])
    return cylinder_volume(radius, float(np.ptp(local[:, 2]))), frame[:, :2] @ center


def _cylinder_fit(points: np.ndarray, hull: np.ndarray, hull_volume: float) -> Fit:
    if len(hull) == 1:
        return _cylinder_result(points, np.array([0.0, 0.0, 1.0]), hull[0], hull_volume)
    axes = list(_principal_axes(hull).T)
    far = hull[int(np.argmax(np.linalg.norm(hull - hull.mean(axis=0), axis=1)))]
    other = hull[int(np.argmax(np.linalg.norm(hull - far, axis=1)))]
    axes.append(other - far)
    axes += list(_min_box_rotation(hull).T)
    axes += list(_hemisphere(30))
    candidates = sorted((_cylinder_on_axis(hull, u)[0], i) for i, u in enumerate(axes) if np.linalg.norm(u) > 0.0)
    best_volume, best = math.inf, None
    for _, i in candidates[:2]:
        u = axes[i] / np.linalg.norm(axes[i])
        x0 = np.array([math.acos(max(-1.0, min(1.0, u[2]))), math.atan2(u[1], u[0])])
        x, value = _nelder_mead(lambda x: _cylinder_on_axis(hull, _direction(*x))[0], x0, np.array([0.05, 0.05]), 60)
        if value < best_volume:
            best_volume, best = value, x
    direction = _direction(*best)
    _, point = _cylinder_on_axis(hull, direction)
    return _cylinder_result(points, direction, point, hull_volume)


def _cylinder_result(points: np.ndarray, direction: np.ndarray, point: np.ndarray, hull_volume: float) -> Fit:
    """The covering cylinder along `direction` through `point`: caps at the vertices' extent along
    it moved out by `pad` (TOLERANCE at first), radius the largest distance of a vertex from the
    final axis line + TOLERANCE. The axis as the final A, B give it is what counts (for a very
    short cylinder B - A carries the rounding of A and B): while some vertex is not inside the
    caps by TOLERANCE along that axis, the pad is doubled."""
    direction = direction / np.linalg.norm(direction)
    t = (points - point) @ direction
    pad = TOLERANCE
    for _ in range(80):
        a = point + (float(t.min()) - pad) * direction
        b = point + (float(t.max()) + pad) * direction
        axial, radial = _cylinder_coordinates(points, a, b)
        length = float(np.linalg.norm(b - a))
        if float(np.max(np.maximum(-axial, axial - length))) <= -TOLERANCE:
            break
        pad *= 2.0
    radius = float(radial.max()) + TOLERANCE
    needed = float(max(np.max(radial - radius), np.max(np.maximum(-axial, axial - length))))
    return Fit(
        kind="cylinder",
        a=a,
        b=b,
        radius=radius,
        center=None,
        rpy=None,
        size=None,
        volume=cylinder_volume(radius, length),
        hull_volume=hull_volume,
        largest_vertex_distance=needed,
        n_vertices=len(points),
    )


def _cylinder_coordinates(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each point's axial position from `a` towards `b` (m) and its distance from the line AB."""
    ab = b - a
    length = float(np.linalg.norm(ab))
    u = ab / length if length > 0.0 else np.array([0.0, 0.0, 1.0])
    rel = points - a
    axial = rel @ u
    return axial, np.linalg.norm(rel - axial[:, None] * u, axis=1)
