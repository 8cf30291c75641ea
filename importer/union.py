"""A link's collision geometry covered by a union of at most K convex shapes (capsule, box, sphere,
cylinder, or a convex hull of at most `fit.HULL_VERTICES` vertices), chosen to keep the union's
volume and its reach beyond the link small ("Choosing the cuts"), with every point of the
geometry inside.

`fit_union(elements, max_shapes)` takes a link's collision elements (`beatguard.importer.mesh`'s
`Element`: meshes and primitives, placed in the link frame) and returns a `UnionFit`;
`verify(elements, union)` checks it independently, in float64.

Why the union holds the whole mesh, not only its vertices
--------------------------------------------------------
A union of convex shapes that holds every vertex can still miss part of a triangle whose
corners fall in different shapes. So the mesh is cut into pieces, and each piece is covered by
one convex shape that holds every vertex of the piece:

- A cut by a plane clips every triangle (Sutherland-Hodgman, our own float64 code below): a
  triangle on one side goes to that side; a triangle that crosses the plane becomes a triangle
  on one side and a quadrilateral (two triangles) on the other, their new corners the points
  where the triangle's edges cross the plane, computed once and given to BOTH sides. The
  pieces' triangles therefore together cover every original triangle exactly, and every point
  of the surface lies in a triangle of some piece.
- A convex shape that holds every vertex of a piece holds the convex hull of those vertices,
  hence every triangle of the piece (a triangle is the hull of its corners). So the union
  holds the whole surface. This holds for any triangle soup, watertight or not.
- The solid of a watertight element too: let the piece be the solid S cut to the cell C (the
  intersection of the half-spaces of the cuts that made it). S n C is compact, so it is the
  hull of its extreme points. An extreme point on the surface lies in a clipped triangle, so in
  the hull of the piece's vertices. An extreme point x inside S is, near x, a point of C alone,
  so it is an extreme point of C: a corner of the cell where three cut planes meet. Such a
  corner is added to the piece's vertices when it lies inside the solid (winding number of
  the element's closed mesh, with a generous threshold: adding a point never breaks coverage).
  A piece made by at most two cuts has no corner. So every point of the solid lies in the hull
  of a piece's vertices. (A mesh that is not watertight has no solid: its surface is covered.)
- Rounding: a crossing point is computed to within ~1e-16 m of the true one; every fitted
  shape holds its vertices with `TOLERANCE` = 1e-9 m to spare (`beatguard.importer.fit`), which
  absorbs it.

A URDF box, sphere or cylinder element is kept as itself (an exact shape, grown by TOLERANCE
like every fit so that its own surface points, placed with float64 rounding, lie inside it)
when the budget allows; otherwise it joins the meshes as its circumscribed polyhedron
(`mesh.element_vertices`).

Choosing the cuts
-----------------
What a cover costs. A shape's distance to anything outside the link errs by at most how far
the shape reaches beyond the link (its one-sided Hausdorff distance to the mesh), so a cover
should be small in volume AND reach little beyond the link, in every direction: a box round a
joint housing (a cylinder) has corners that stick out by 0.41 r, and as the joint turns they
sweep down to the table. `excess` measures a shape's reach beyond the link's convex hull (at
the shape's extreme points, where the convex distance function is largest; bounded below by
the farthest hull facet plane). A piece's cost (`_estimate`) is
`weight x excess x the piece's hull area + volume` (m^3: a shell as thick as the reach, over the
piece, plus the shape), and a link's (`link_cost`) is `largest excess x the link's hull area +
total volume`. The union is fitted once per weight in `EXCESS_WEIGHTS` (0: volume only; 1) and
the one of the smaller link cost kept.

Recursive binary splits, greedy: for every piece, candidate planes normal to the link frame's
axes and to the piece's principal axes, at `POSITIONS` (11) across its extent; each side of a candidate is estimated by a
quick covering fit (`_quick`: each kind along a few candidate axes, with its volume and
excess) of its vertices (the piece's vertices on that side plus the crossing points of its
edges; for a large piece, one per cell of a `SEARCH_CELLS` grid: estimates only); the split
that most reduces the total estimated cost is made, until K pieces or no split gains `MIN_GAIN`
of the link's hull volume. Greedy runs start from each of the `FIRST_CUTS` best first cuts (one
per normal); the run with the smallest estimated total is kept. Each final piece is then fitted
by `fit_vertices` with the kinds whose quick cost is within `NEAR_BEST` of the best, and the one
of the smallest cost kept (excess measured on `fit_points`).
A hull follows a rounded housing that a box or cylinder would stick out of, but its pair
distances cost 5-15 times a primitive's (GJK/EPA against closed forms), so a hull's cost is
counted `HULL_COST` (1.5) times: a piece gets a hull only where every primitive costs half as
much again.
With K = 1 the link gets exactly today's one-shape fit (`mesh.fit_link`). The cuts are our own
code rather than trimesh's `slice_plane`, whose side test has a 1e-8 m dead band and whose
caps are triangulated polygons: here the side of every vertex is exact in float64, and the
cell corners take the place of the caps in the argument above.

Volume
------
`UnionFit.volume` is the sum of the shapes' volumes: an upper bound of the union's volume
(overlaps are counted twice), never an undercount. `union_volume_estimate` adds a Monte-Carlo
estimate (fixed seed) for information.

Verification
------------
`verify` loads each mesh again with trimesh and checks, with its own point-in-shape code (not
the fit code): every vertex, `SURFACE_SAMPLES` points sampled on the surface
(`trimesh.sample.sample_surface`, fixed seed), and every triangle edge's midpoint, each inside at
least one shape (signed distance <= 0 in float64, computed from the numbers as written).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .fit import HULL_GROWTH_LIMIT, KINDS, TOLERANCE, Fit, _thinned, fit_vertices, hull_growth, rotation_from_rpy

__all__ = [
    "DEFAULT_MAX_SHAPES",
    "MIN_GAIN",
    "SURFACE_SAMPLES",
    "UnionFit",
    "Verification",
    "fit_and_verify",
    "fit_links",
    "fit_union",
    "signed_distance",
    "union_table",
    "union_volume_estimate",
    "verify",
]

DEFAULT_MAX_SHAPES = 4
MIN_GAIN = 0.01  # a split must cut the estimated total cost by 1 % of the link's hull volume
SURFACE_SAMPLES = 20_000
SAMPLE_SEED = 0
MC_SAMPLES = 100_000  # Monte-Carlo samples of the union's volume (reported, not used for choices)
POSITIONS = np.linspace(0.08, 0.92, 11)  # candidate cut positions, fractions of a piece's extent
NEAR_BEST = 1.15  # kinds whose quick cost is within 15 % of the best are fitted in full
SEARCH_CELLS = 48  # a large piece's shapes are searched on one hull vertex per grid cell, then cover all
CIRCLE_STEPS = 10  # farthest-point steps of the quick circle estimate
FIRST_CUTS = 3
EXCESS_WEIGHTS = (0.0, 1.0)  # the fits tried per link (`_Target.weight`); the one of the smaller link cost is kept
UNION_KINDS = (*KINDS, "hull")  # the kinds a union may use (`fit_union`'s default)
HULL_COST = 1.5  # a hull's cost counts this much more than a primitive's: its distances cost 5-15x a primitive's


@dataclass(frozen=True)
class Verification:
    """Points checked against a union, each inside some shape when `worst` <= 0 (m, the largest
    over points of the smallest signed distance to a shape)."""

    vertices: int
    surface_samples: int
    edge_midpoints: int
    worst: float
    outside: int

    @property
    def ok(self) -> bool:
        return self.outside == 0 and self.worst <= 0.0

    @property
    def points(self) -> int:
        return self.vertices + self.surface_samples + self.edge_midpoints


@dataclass(frozen=True)
class UnionFit:
    """The shapes covering one link (each a `Fit` in the link frame), the link's hull volume (of
    all its elements together, m^3), and whether the solid (not only the surface) is covered."""

    shapes: tuple[Fit, ...]
    hull_volume: float
    solid: bool
    cuts: int = 0
    kept: tuple[int, ...] = ()  # the elements kept as exact shapes (their own shape)
    verification: Verification | None = field(default=None, compare=False)
    estimate: tuple[float, float] | None = field(default=None, compare=False)  # Monte-Carlo volume, m^3, and its error

    @property
    def volume(self) -> float:
        """The sum of the shapes' volumes: an upper bound of the union's volume, m^3."""
        return float(sum(s.volume for s in self.shapes))

    @property
    def volume_ratio(self) -> float:
        return self.volume / self.hull_volume if self.hull_volume > 0.0 else math.inf

    @property
    def exact(self) -> bool:
        return all(s.exact for s in self.shapes)


# --- pieces ------------------------------------------------------------------------------------


@dataclass
class _Part:
    """Triangles (M, 3, 3) of one element cut to a cell; `solid`: the element's closed mesh
    (M0, 3, 3) when it is watertight (for the winding number), else None."""

    triangles: np.ndarray
    solid: np.ndarray | None


@dataclass
class _Piece:
    parts: list[_Part]
    planes: list[tuple[np.ndarray, float]]  # half-spaces n.x <= c that made it
    corners: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    vertices: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        tris = [p.triangles.reshape(-1, 3) for p in self.parts]
        self.vertices = _unique_rows(np.vstack([*tris, self.corners])) if tris else self.corners

    @property
    def triangles(self) -> np.ndarray:
        return np.concatenate([p.triangles for p in self.parts]) if self.parts else np.zeros((0, 3, 3))


def _unique_rows(points: np.ndarray) -> np.ndarray:
    """The distinct rows (bit-identical ones merged, nothing else), sorted."""
    if len(points) < 2:
        return points
    ordered = points[np.lexsort(points.T[::-1])]
    keep = np.ones(len(ordered), dtype=bool)
    keep[1:] = np.any(ordered[1:] != ordered[:-1], axis=1)
    return ordered[keep]


def _clip(triangles: np.ndarray, normal: np.ndarray, offset: float) -> tuple[np.ndarray, np.ndarray]:
    """Triangles (M, 3, 3) split by the plane n.x = offset: (the side n.x <= offset, the side >=).
    A crossing triangle's new corners (its edges' crossing points) are computed once, for both."""
    d = triangles @ normal - offset
    positive = d > 0.0
    count = positive.sum(axis=1)
    left, right = [triangles[count == 0]], [triangles[count == 3]]
    for n_positive in (1, 2):
        chosen = count == n_positive
        if not chosen.any():
            continue
        tris, dist = triangles[chosen], d[chosen]
        lone = positive[chosen] if n_positive == 1 else ~positive[chosen]
        order = (np.argmax(lone, axis=1)[:, None] + np.arange(3)) % 3  # the lone corner first, orientation kept
        tris = np.take_along_axis(tris, order[:, :, None], axis=1)
        dist = np.take_along_axis(dist, order, axis=1)
        a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
        ab = a + (dist[:, 0] / (dist[:, 0] - dist[:, 1]))[:, None] * (b - a)
        ac = a + (dist[:, 0] / (dist[:, 0] - dist[:, 2]))[:, None] * (c - a)
        tip = np.stack([a, ab, ac], axis=1)
        rest = np.concatenate([np.stack([ab, b, c], axis=1), np.stack([ab, c, ac], axis=1)])
        (right if n_positive == 1 else left).append(tip)
        (left if n_positive == 1 else right).append(rest)
    return np.concatenate(left), np.concatenate(right)


def _winding(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Generalised winding number of each point (K, 3) about a closed triangle mesh (M, 3, 3)
    (Van Oosterom-Strackee solid angles): about +-1 inside, 0 outside."""
    out = np.zeros(len(points))
    for k, x in enumerate(points):
        a, b, c = triangles[:, 0] - x, triangles[:, 1] - x, triangles[:, 2] - x
        la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
        num = np.einsum("ij,ij->i", a, np.cross(b, c))
        den = la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", b, c) * la
        den += np.einsum("ij,ij->i", c, a) * lb
        out[k] = float(np.sum(2.0 * np.arctan2(num, den))) / (4.0 * math.pi)
    return out


def _cell_corners(planes: list[tuple[np.ndarray, float]], solids: list[np.ndarray]) -> np.ndarray:
    """The corners of the cell (where three cut planes meet, inside every half-space) that lie
    inside the solid of one of the link's watertight elements (|winding| > 0.25: generous;
    every element, also one whose surface has no triangle left in the cell: the cell may lie
    inside its solid)."""
    if len(planes) < 3 or not solids:
        return np.zeros((0, 3))
    normals = np.array([n for n, _ in planes])
    offsets = np.array([c for _, c in planes])
    corners = []
    for i in range(len(planes)):
        for j in range(i + 1, len(planes)):
            for k in range(j + 1, len(planes)):
                m = normals[[i, j, k]]
                if abs(np.linalg.det(m)) < 1e-9:
                    continue
                x = np.linalg.solve(m, offsets[[i, j, k]])
                if np.all(normals @ x <= offsets + 1e-9):
                    corners.append(x)
    if not corners:
        return np.zeros((0, 3))
    corners = np.array(corners)
    inside = np.zeros(len(corners), dtype=bool)
    for solid in solids:
        inside |= np.abs(_winding(corners, solid)) > 0.25
    return corners[inside]


def _split(piece: _Piece, normal: np.ndarray, offset: float, solids: list[np.ndarray]) -> tuple[_Piece, _Piece]:
    sides = ([], [])
    for part in piece.parts:
        left, right = _clip(part.triangles, normal, offset)
        for side, tris in zip(sides, (left, right)):
            if len(tris):
                side.append(_Part(tris, part.solid))
    out = []
    for side, plane in zip(sides, ((normal, offset), (-normal, -offset))):
        planes = [*piece.planes, plane]
        out.append(_Piece(side, planes, _cell_corners(planes, solids)))
    return out[0], out[1]


# --- quick covering estimates (for choosing cuts) ----------------------------------------------


def _hull_points(points: np.ndarray) -> np.ndarray:
    from scipy.spatial import ConvexHull, QhullError

    if len(points) < 5:
        return points
    try:
        return points[ConvexHull(points).vertices]
    except QhullError:
        return points


def _frames(directions: np.ndarray) -> np.ndarray:
    """(D, 3, 3) right-handed frames whose third columns are the unit directions."""
    from .fit import _frame_with_z

    return np.array([_frame_with_z(n) for n in directions])


_ANGLES = np.linspace(0.0, 0.5 * math.pi, 10, endpoint=False)
_RADIUS_STEPS = np.linspace(0.0, 1.0, 14) ** 2


def _circle(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Near-smallest circles of 2D point sets (D, N, 2): centres (D, 2), radii (D,). The centre
    of the bounding box refined by farthest-point steps, the best radius seen kept; radius =
    the largest distance from the centre, so it holds every point."""
    center = 0.5 * (xy.min(axis=1) + xy.max(axis=1))
    best_c = center.copy()
    best_r = np.sqrt(np.max(np.sum((xy - center[:, None]) ** 2, axis=2), axis=1))
    rows = np.arange(len(xy))
    for i in range(CIRCLE_STEPS):
        d2 = np.sum((xy - center[:, None]) ** 2, axis=2)
        far = np.argmax(d2, axis=1)
        r = np.sqrt(d2[rows, far])
        better = r < best_r
        best_r, best_c = np.where(better, r, best_r), np.where(better[:, None], center, best_c)
        center = center + (xy[rows, far] - center) * (0.6 / (i + 2.0))
    return best_c, best_r


@dataclass(frozen=True)
class _Target:
    """The link's convex hull, what a shape's reach is measured against: its facet planes (F, 4),
    n.x + d <= 0 inside (unit n; None when flat), its vertices and its area (m^2)."""

    planes: np.ndarray | None
    points: np.ndarray
    area: float
    weight: float = 1.0  # how much a shape's reach beyond the hull counts in a piece's cost (`_estimate`)


def _target(points: np.ndarray) -> _Target:
    from scipy.spatial import ConvexHull, QhullError

    hull = _hull_points(points)
    try:
        qhull = ConvexHull(hull)
        return _Target(qhull.equations, hull, max(float(qhull.area), 1e-12))
    except (QhullError, ValueError):
        return _Target(None, hull, max(float(np.sum(np.ptp(points, axis=0) ** 2)), 1e-12))


def excess(extreme: np.ndarray, target: _Target) -> np.ndarray:
    """How far convex shapes reach beyond the link's hull, m, per shape: the largest over a
    shape's extreme points (..., P, 3) of the distance to the hull, bounded below by the
    farthest facet plane. The distance to a convex set is a convex function, so over a convex
    shape its largest value is at an extreme point: a box's corners, a cylinder's rims, points
    of a sphere or of a capsule's end balls. A flat hull (no planes): the distance to the
    nearest hull point (an upper bound). What a shape holds beyond its own piece but inside the
    link's hull costs nothing here: it is the volume's part of the cost (`_estimate`)."""
    if target.planes is None:
        flat = extreme.reshape(-1, 3)
        d2 = np.min(np.sum((flat[:, None, :] - target.points[None, :, :]) ** 2, axis=2), axis=1)
        return np.max(np.sqrt(d2).reshape(extreme.shape[:-1]), axis=-1)
    height = extreme @ target.planes[:, :3].T + target.planes[:, 3]  # (..., P, F)
    return np.maximum(np.max(height, axis=(-2, -1)), 0.0)


def _ball_directions(n: int) -> np.ndarray:
    """n unit vectors spread over the sphere (a Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = math.pi * (1.0 + math.sqrt(5.0)) * k
    rho = np.sqrt(1.0 - z * z)
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


_QUICK_RIM = np.linspace(0.0, 2.0 * math.pi, 16, endpoint=False)
_QUICK_BALL = _ball_directions(32)
_BALL = _ball_directions(400)
_RIM = np.linspace(0.0, 2.0 * math.pi, 180, endpoint=False)


def _quick(points: np.ndarray, directions: np.ndarray, kinds, target: _Target) -> tuple[dict[str, tuple[float, float]], float]:
    """A quick covering fit of `points` per kind, over the candidate directions: (how far it
    reaches beyond the link's hull, m, `excess`; its volume, m^3), the direction with the
    smallest excess kept (the smaller volume on a tie); and the area of the points' hull, m^2.
    A hull is estimated as the points' own convex hull (no excess), its cost times HULL_COST
    (`_estimate`), and only for a set with volume."""
    from scipy.spatial import ConvexHull, QhullError

    hull = _hull_points(points)
    if len(hull) == 0:
        return {k: (0.0, 0.0) for k in kinds}, 0.0
    own_volume = 0.0  # the points' hull's, when a hull fit could hold them (not a sliver: `fit._hull_fit`)
    try:
        if len(hull) >= 4:
            qhull = ConvexHull(hull)
            area = float(qhull.area)
            reach = float(np.linalg.norm(hull - hull.mean(axis=0), axis=1).max())
            if hull_growth(hull, qhull.equations, 2.0 * TOLERANCE) * reach <= HULL_GROWTH_LIMIT:
                own_volume = float(qhull.volume)
        else:
            area = 0.0
    except QhullError:
        area = 0.0
    frames = _frames(directions)
    local = np.einsum("nk,dkj->dnj", hull, frames)  # (D, N, 3)
    t = local[:, :, 2]
    t_lo, t_hi = t.min(axis=1), t.max(axis=1)
    length = t_hi - t_lo
    center, radius = _circle(local[:, :, :2])
    out = {}

    def world(local_points):  # (D, ..., 3) in each direction's frame -> the points' frame
        return np.einsum("dij,d...j->d...i", frames, local_points)

    def best(ex, vol):
        k = int(np.lexsort((vol, ex))[0])
        return float(ex[k]), float(vol[k])

    if "cylinder" in kinds:
        ring = np.stack([np.cos(_QUICK_RIM), np.sin(_QUICK_RIM)], axis=1)  # (R, 2)
        xy = center[:, None, :] + radius[:, None, None] * ring[None]  # (D, R, 2)
        rims = [np.concatenate([xy, np.broadcast_to(z[:, None, None], xy.shape[:2] + (1,))], axis=2) for z in (t_lo, t_hi)]
        out["cylinder"] = best(excess(world(np.concatenate(rims, axis=1)), target), math.pi * radius**2 * length)
    if "capsule" in kinds:
        rho2 = np.sum((local[:, :, :2] - center[:, None]) ** 2, axis=2)  # (D, N)
        r_max = np.sqrt(radius**2 + 0.25 * length**2)
        grid = radius[:, None] + (r_max - radius)[:, None] * _RADIUS_STEPS  # (D, R)
        s = np.sqrt(np.maximum(grid[:, :, None] ** 2 - rho2[:, None, :], 0.0))  # (D, R, N)
        t_b, t_a = np.max(t[:, None, :] - s, axis=2), np.min(t[:, None, :] + s, axis=2)
        volume = math.pi * grid**2 * np.maximum(t_b - t_a, 0.0) + 4.0 / 3.0 * math.pi * grid**3
        k = np.argmin(volume, axis=1)  # the smallest capsule per direction
        rows = np.arange(len(directions))
        r, lo = grid[rows, k], t_a[rows, k]
        hi = np.maximum(t_b[rows, k], lo)
        ends = [np.column_stack([center, z]) for z in (lo, hi)]  # (D, 3) each
        balls = np.concatenate([e[:, None, :] + r[:, None, None] * _QUICK_BALL[None] for e in ends], axis=1)
        out["capsule"] = best(excess(world(balls), target), volume[rows, k])
    if "box" in kinds:
        x, y = local[:, :, 0], local[:, :, 1]
        cos, sin = np.cos(_ANGLES)[None, :, None], np.sin(_ANGLES)[None, :, None]
        u = x[:, None, :] * cos + y[:, None, :] * sin
        v = -x[:, None, :] * sin + y[:, None, :] * cos
        u0, u1, v0, v1 = u.min(axis=2), u.max(axis=2), v.min(axis=2), v.max(axis=2)  # (D, A)
        c, s_ = np.cos(_ANGLES)[None, :], np.sin(_ANGLES)[None, :]
        corners = []
        for uu in (u0, u1):
            for vv in (v0, v1):
                for z in (t_lo, t_hi):
                    zz = np.broadcast_to(z[:, None], uu.shape)
                    corners.append(np.stack([uu * c - vv * s_, uu * s_ + vv * c, zz], axis=-1))
        corners = np.stack(corners, axis=2)  # (D, A, 8, 3)
        ex = excess(world(corners), target).reshape(-1)
        out["box"] = best(ex, ((u1 - u0) * (v1 - v0) * length[:, None]).reshape(-1))
    if "sphere" in kinds:
        c3 = 0.5 * (hull.min(axis=0) + hull.max(axis=0))
        r3, best_c = math.inf, c3
        for i in range(24):
            d = np.linalg.norm(hull - c3, axis=1)
            far = int(np.argmax(d))
            if d[far] < r3:
                r3, best_c = float(d[far]), c3.copy()
            c3 = c3 + (hull[far] - c3) * (0.6 / (i + 2.0))
        out["sphere"] = (float(excess((best_c + r3 * _QUICK_BALL)[None], target)[0]), 4.0 / 3.0 * math.pi * r3**3)
    if "hull" in kinds and own_volume > 0.0:
        out["hull"] = (0.0, own_volume)
    return out, area


def fit_points(fit: Fit) -> np.ndarray:
    """Extreme points of a fitted shape (P, 3), in its frame: a box's corners, a hull's vertices,
    a cylinder's rims (180 points each), 400 points of a sphere or of each of a capsule's end balls."""
    if fit.kind == "hull":
        return np.asarray(fit.points)
    if fit.kind == "box":
        signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
        return fit.center + (signs * (0.5 * np.asarray(fit.size))) @ rotation_from_rpy(fit.rpy).T
    if fit.kind == "sphere":
        return np.asarray(fit.center) + fit.radius * _BALL
    a, b = np.asarray(fit.a), np.asarray(fit.b)
    if fit.kind == "capsule":
        return np.vstack([a + fit.radius * _BALL, b + fit.radius * _BALL])
    from .fit import _frame_with_z

    axis = b - a
    frame = _frame_with_z(axis if np.linalg.norm(axis) > 0.0 else np.array([0.0, 0.0, 1.0]))
    ring = fit.radius * (np.outer(np.cos(_RIM), frame[:, 0]) + np.outer(np.sin(_RIM), frame[:, 1]))
    return np.vstack([a + ring, b + ring])


def _directions(points: np.ndarray) -> np.ndarray:
    """Candidate axes: the link frame's and the points' principal axes (near-duplicates dropped)."""
    axes = [np.eye(3)[k] for k in range(3)]
    if len(points) >= 3:
        centred = points - points.mean(axis=0)
        _, vectors = np.linalg.eigh(centred.T @ centred)
        axes += [vectors[:, k] for k in range(3)]
    out = []
    for a in axes:
        a = a / np.linalg.norm(a)
        if all(abs(float(a @ b)) < 0.995 for b in out):
            out.append(a)
    return np.array(out)


def _side_points(vertices: np.ndarray, edges: np.ndarray, normal: np.ndarray, offset: float) -> tuple[np.ndarray, np.ndarray]:
    """The vertex sets of both sides of a cut: the vertices on each side plus the crossing
    points of the edges (E, 2, 3) that cross the plane."""
    d = vertices @ normal - offset
    de = edges @ normal - offset  # (E, 2)
    cross = (de[:, 0] > 0.0) != (de[:, 1] > 0.0)
    a, b = edges[cross, 0], edges[cross, 1]
    da, db = de[cross, 0], de[cross, 1]
    points = a + (da / (da - db))[:, None] * (b - a)
    return np.vstack([vertices[d <= 0.0], points]), np.vstack([vertices[d > 0.0], points])


@dataclass
class _Node:
    piece: _Piece
    estimate: float  # the best quick covering fit's cost, m^3 (`_estimate`)
    best_split: tuple[float, np.ndarray, float] | None = None  # (estimated gain, normal, offset)


def _estimate(quick: tuple[dict[str, tuple[float, float]], float], target: _Target) -> float:
    """A piece's cost, m^3, of its best quick fit: how far the fit reaches beyond the link's hull
    x the piece's hull area (the volume of a shell that thick over the piece) + its volume; a
    hull's times HULL_COST."""
    fits, area = quick
    return min(_kind_cost(k, target.weight * e * area + v) for k, (e, v) in fits.items())


def _kind_cost(kind: str, cost: float) -> float:
    return HULL_COST * cost if kind == "hull" else cost


def _node(piece: _Piece, kinds, target: _Target) -> _Node:
    directions = _directions(piece.vertices)
    return _Node(piece, _estimate(_quick(piece.vertices, directions, kinds, target), target))


THIN_ABOVE = 2000  # pieces with more vertices are estimated on thinned vertex and edge sets


def _cell(points: np.ndarray) -> float:
    return max(float(np.max(np.ptp(points, axis=0))) / SEARCH_CELLS, 1e-300)


def _top_splits(node: _Node, kinds, count: int, target: _Target) -> list[tuple[float, np.ndarray, float]]:
    """The `count` best cuts of a node's piece (estimated gain: the piece's `_estimate` less its
    two sides', m^3; normal; offset), at most one per normal."""
    piece = node.piece
    vertices = piece.vertices
    if len(vertices) < 4:
        return []
    tris = piece.triangles
    edges = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    directions = _directions(vertices)
    if len(vertices) > THIN_ABOVE:  # estimates only: a grid's worth of the vertices and crossing points
        cell, low = _cell(piece.vertices), piece.vertices.min(axis=0)
        vertices = _thinned(vertices, SEARCH_CELLS)
        index = np.floor((edges - low) / cell).astype(np.int64) @ np.array([1, SEARCH_CELLS + 2, (SEARCH_CELLS + 2) ** 2])
        code = np.minimum(index[:, 0], index[:, 1]) * (SEARCH_CELLS + 2) ** 3 + np.maximum(index[:, 0], index[:, 1])
        edges = edges[np.unique(code, return_index=True)[1]]  # one edge per pair of grid cells
    per_normal = []
    for normal in directions:
        proj = vertices @ normal
        lo, hi = float(proj.min()), float(proj.max())
        if hi - lo <= 1e-9:
            continue
        best = None
        for offset in lo + POSITIONS * (hi - lo):
            left, right = _side_points(vertices, edges, normal, float(offset))
            if len(left) == 0 or len(right) == 0:
                continue
            total = sum(_estimate(_quick(side, directions, kinds, target), target) for side in (left, right))
            gain = node.estimate - total
            if best is None or gain > best[0]:
                best = (gain, normal, float(offset))
        if best is not None:
            per_normal.append(best)
    per_normal.sort(key=lambda b: -b[0])
    return per_normal[:count]


# --- the union fit -----------------------------------------------------------------------------


def _element_part(element) -> _Part:
    """An element as triangles in the link frame: a mesh as loaded; a primitive as its
    circumscribed polyhedron (the convex hull of `mesh.element_vertices`)."""
    from .mesh import element_vertices, load_mesh

    if element.kind == "mesh":
        vertices, faces = load_mesh(element.path, element.scale, label=f"{element.label}: {element.path}")
        origin = np.asarray(element.origin, dtype=np.float64)
        vertices = vertices @ origin[:3, :3].T + origin[:3, 3]
        if len(faces) == 0:  # a point cloud: its vertices as degenerate triangles (their hull is covered)
            return _Part(np.repeat(vertices[:, None, :], 3, axis=1), None)
    else:
        from scipy.spatial import ConvexHull

        vertices = element_vertices(element)
        faces = ConvexHull(vertices).simplices
    triangles = vertices[faces]
    return _Part(triangles, triangles if _watertight(vertices, faces) else None)


def _watertight(vertices: np.ndarray, faces: np.ndarray) -> bool:
    """Every edge shared by exactly two triangles, vertices merged when bit-identical only."""
    if len(faces) < 4:
        return False
    _, index = np.unique(vertices, axis=0, return_inverse=True)
    f = index.reshape(-1)[faces]
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return bool(np.all(counts == 2))


def _link_hull_volume(elements) -> float:
    from .fit import _hull
    from .mesh import link_vertices

    return _hull(link_vertices(elements))[1]


def fit_union(elements, max_shapes: int = DEFAULT_MAX_SHAPES, kinds=None) -> UnionFit:
    """A union of at most `max_shapes` shapes covering the link's `elements` (module docstring).
    `kinds`: the shape kinds allowed (default `UNION_KINDS`: the four primitives and hulls).
    max_shapes = 1: `mesh.fit_link`'s fit (`kinds[0]`, default a capsule)."""
    from .mesh import exact_fit, fit_link

    if max_shapes < 1:
        raise ValueError(f"max_shapes must be at least 1, got {max_shapes}")
    if not elements:
        raise ValueError("a link without collision elements has no shape")
    if kinds is not None:
        kinds = tuple(kinds)
        unknown = [k for k in kinds if k not in UNION_KINDS]
        if unknown:
            raise ValueError(f"unknown shape kind {unknown[0]!r}; expected one of {', '.join(UNION_KINDS)}")
    hull_volume = _link_hull_volume(elements)
    if max_shapes == 1:
        fit = fit_link(elements, None if kinds is None else kinds[0])
        closed = all(e.kind != "mesh" or _element_part(e).solid is not None for e in elements)
        return UnionFit((fit,), fit.hull_volume if fit.exact else hull_volume, solid=closed, kept=(0,) if fit.exact else ())
    allowed = kinds or UNION_KINDS
    primitives = [e for e in elements if e.kind in ("box", "sphere", "cylinder") and e.kind in allowed]
    meshes = [e for e in elements if not any(e is p for p in primitives)]
    exact: list[Fit] = []
    if primitives and len(primitives) + (1 if meshes else 0) <= max_shapes:
        exact = [_inflated(exact_fit(e)) for e in primitives]
    else:
        meshes = list(elements)
    budget = max_shapes - len(exact)
    shapes = list(exact)
    solid = True
    cuts = 0
    if meshes:
        parts = [_element_part(e) for e in meshes]
        solid = all(p.solid is not None for p in parts)
        solids = [p.solid for p in parts if p.solid is not None]
        from .mesh import link_vertices

        target = _target(link_vertices(elements))
        best = None
        for weight in EXCESS_WEIGHTS:
            run = replace(target, weight=weight)
            pieces = _cut(_Piece(parts, []), budget, allowed, hull_volume, solids, run)
            fits = [_fit_piece(p, allowed, run) for p in pieces]
            cost = link_cost(fits, target)
            if best is None or cost < best[0]:
                best = (cost, pieces, fits)
        _, pieces, fits = best
        cuts = len(pieces) - 1
        shapes += fits
    kept = tuple(i for i, e in enumerate(elements) if exact and any(e is p for p in primitives))
    return UnionFit(tuple(shapes), hull_volume, solid=solid, cuts=cuts, kept=kept)


def _inflated(fit: Fit) -> Fit:
    """An exact primitive grown by TOLERANCE (radius, half edges), like every fitted shape: its
    own surface points, placed by float64 rounding, then lie inside it in float64 too."""
    if fit.kind == "box":
        size = fit.size + 2.0 * TOLERANCE
        return replace(fit, size=size, volume=float(np.prod(size)), largest_vertex_distance=-TOLERANCE)
    radius = fit.radius + TOLERANCE
    if fit.kind == "sphere":
        return replace(fit, radius=radius, volume=4.0 / 3.0 * math.pi * radius**3)
    axis = (fit.b - fit.a) / np.linalg.norm(fit.b - fit.a)
    a, b = fit.a - TOLERANCE * axis, fit.b + TOLERANCE * axis
    return replace(
        fit,
        a=a,
        b=b,
        radius=radius,
        volume=math.pi * radius**2 * float(np.linalg.norm(b - a)),
        largest_vertex_distance=-TOLERANCE,
    )


def _cut(whole: _Piece, budget: int, kinds, hull_volume: float, solids: list[np.ndarray], target: _Target) -> list[_Piece]:
    """Greedy splits from each of the `FIRST_CUTS` best first cuts (by estimated gain, distinct
    normals); the run with the smallest estimated total is kept."""
    root = _node(whole, kinds, target)
    if budget < 2:
        return [whole]
    firsts = _top_splits(root, kinds, FIRST_CUTS, target)
    threshold = MIN_GAIN * max(hull_volume, 1e-300)
    best_total, best = root.estimate, [whole]
    for gain, normal, offset in firsts:
        if not gain > threshold:
            continue
        nodes = [_node(side, kinds, target) for side in _split(whole, normal, offset, solids) if len(side.vertices)]
        nodes = _greedy(nodes, budget, kinds, threshold, solids, target)
        total = sum(n.estimate for n in nodes)
        if total < best_total:
            best_total, best = total, [n.piece for n in nodes]
    return best


def _greedy(nodes: list[_Node], budget: int, kinds, threshold: float, solids, target: _Target) -> list[_Node]:
    while len(nodes) < budget:
        for node in nodes:
            if node.best_split is None:
                node.best_split = (_top_splits(node, kinds, 1, target) or [(-math.inf, None, 0.0)])[0]
        k = max(range(len(nodes)), key=lambda i: nodes[i].best_split[0])
        gain, normal, offset = nodes[k].best_split
        if not gain > threshold:
            break
        sides = _split(nodes[k].piece, normal, offset, solids)
        nodes[k : k + 1] = [_node(side, kinds, target) for side in sides if len(side.vertices)]  # an empty side holds nothing
    return nodes


def _fit_piece(piece: _Piece, kinds, target: _Target) -> Fit:
    """The piece's covering shape of the smallest cost: how far it reaches beyond the link's hull
    (`excess`, on `fit_points`) x the piece's hull area + its volume, as `_estimate` weighs the
    quick fits. Kinds are fitted in full when their quick cost is within NEAR_BEST of the best."""
    quick, area = _quick(piece.vertices, _directions(piece.vertices), kinds, target)
    cost = {k: _kind_cost(k, target.weight * e * area + v) for k, (e, v) in quick.items()}
    best = min(cost.values())
    near = [k for k in kinds if k in cost and cost[k] <= NEAR_BEST * best]
    fits = [fit for k in near if (fit := _try_fit(piece.vertices, k)) is not None]
    if not fits:  # only a hull was near the best and it cannot be had (a sliver): the best primitive
        fits = [fit_vertices(piece.vertices, min((k for k in cost if k != "hull"), key=cost.get), search_cells=SEARCH_CELLS)]
    return min(
        fits, key=lambda f: _kind_cost(f.kind, target.weight * float(excess(fit_points(f)[None], target)[0]) * area + f.volume)
    )


def _try_fit(points: np.ndarray, kind: str) -> Fit | None:
    """`fit_vertices` of one kind; None for a hull that cannot be had (too thin: ValueError)."""
    if kind != "hull":
        return fit_vertices(points, kind, search_cells=SEARCH_CELLS)
    try:
        return fit_vertices(points, kind)
    except ValueError:
        return None


def link_cost(fits, target: _Target) -> float:
    """A link's union, m^3: how far its shapes reach beyond the link's hull at most (`excess`)
    x the hull's area (a shell that thick round the whole link) + the shapes' total volume."""
    reach = max(float(excess(fit_points(f)[None], target)[0]) for f in fits)
    return reach * target.area + sum(f.volume for f in fits)


# --- independent checks ------------------------------------------------------------------------


def signed_distance(shape: Fit, points: np.ndarray) -> np.ndarray:
    """Signed distance (m, <= 0 inside) of each point (N, 3) from a shape, from the shape's
    numbers only (as a robot file gives them): written apart from the fit code, for checking it.
    A box's rotation is rebuilt from its rpy by scipy."""
    from scipy.spatial.transform import Rotation

    p = np.asarray(points, dtype=np.float64)
    if shape.kind == "hull":  # the largest facet-plane height: exact inside (<= 0), a lower bound outside
        from scipy.spatial import ConvexHull

        planes = ConvexHull(np.asarray(shape.points, dtype=np.float64)).equations
        return np.max(p @ planes[:, :3].T + planes[:, 3], axis=1)
    if shape.kind == "sphere":
        return np.sqrt(np.sum((p - np.asarray(shape.center)) ** 2, axis=1)) - shape.radius
    if shape.kind == "box":
        axes = Rotation.from_euler("xyz", np.asarray(shape.rpy, dtype=np.float64)).as_matrix()
        q = np.abs((p - np.asarray(shape.center)) @ axes) - 0.5 * np.asarray(shape.size)
        outside = np.sqrt(np.sum(np.maximum(q, 0.0) ** 2, axis=1))
        return outside + np.minimum(np.max(q, axis=1), 0.0)
    a, b = np.asarray(shape.a, dtype=np.float64), np.asarray(shape.b, dtype=np.float64)
    ab = b - a
    length2 = float(ab @ ab)
    s = (p - a) @ ab / length2 if length2 > 0.0 else np.zeros(len(p))
    if shape.kind == "capsule":
        s = np.clip(s, 0.0, 1.0)
        return np.sqrt(np.sum((p - (a + s[:, None] * ab)) ** 2, axis=1)) - shape.radius
    if shape.kind == "cylinder":
        length = math.sqrt(length2)
        radial = np.sqrt(np.sum((p - (a + s[:, None] * ab)) ** 2, axis=1)) - shape.radius
        axial = np.abs(s - 0.5) * length - 0.5 * length
        q = np.stack([radial, axial], axis=1)
        return np.sqrt(np.sum(np.maximum(q, 0.0) ** 2, axis=1)) + np.minimum(np.max(q, axis=1), 0.0)
    raise ValueError(f"unknown shape kind {shape.kind!r}")


def _union_distance(shapes, points: np.ndarray) -> np.ndarray:
    return np.min(np.array([signed_distance(s, points) for s in shapes]), axis=0)


def _element_meshes(elements):
    """Each element as a trimesh in the link frame, loaded again (independently of the fit):
    a mesh file as trimesh reads it; a primitive as trimesh's own (its surface points lie on
    the primitive or inside it)."""
    import trimesh

    out = []
    for e in elements:
        origin = np.asarray(e.origin, dtype=np.float64)
        if e.kind == "mesh":
            mesh = trimesh.load(e.path, force="mesh", process=False)
            mesh = trimesh.Trimesh(np.asarray(mesh.vertices, dtype=np.float64) * np.asarray(e.scale), mesh.faces, process=False)
        elif e.kind == "box":
            mesh = trimesh.creation.box(extents=e.size)
        elif e.kind == "cylinder":
            mesh = trimesh.creation.cylinder(radius=e.radius, height=e.length, sections=64)
        else:
            mesh = trimesh.creation.icosphere(subdivisions=3, radius=e.radius)
        vertices = np.asarray(mesh.vertices, dtype=np.float64) @ origin[:3, :3].T + origin[:3, 3]
        out.append(trimesh.Trimesh(vertices, np.asarray(mesh.faces), process=False))
    return out


def verify(elements, union: UnionFit, samples: int = SURFACE_SAMPLES, seed: int = SAMPLE_SEED) -> Verification:
    """Check every vertex, `samples` surface samples and every edge midpoint of the link's
    geometry against the union, in float64, with `signed_distance`. An element kept as an exact
    shape is that shape (checked to be the same numbers), not sampled."""
    import trimesh

    exact = [s for s in union.shapes if s.exact]
    for i, shape in zip(union.kept, exact, strict=True):
        _same_primitive(elements[i], shape)
    elements = [e for i, e in enumerate(elements) if i not in union.kept]
    if not elements:
        return Verification(0, 0, 0, -math.inf, 0)
    meshes = _element_meshes(elements)
    vertices = np.vstack([m.vertices for m in meshes])
    midpoints = np.vstack([m.vertices[m.edges_unique].mean(axis=1) for m in meshes if len(m.faces)])
    joined = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
    surface = np.zeros((0, 3))
    if len(joined.faces) and joined.area > 0.0:
        surface, _ = trimesh.sample.sample_surface(joined, samples, seed=seed)
    points = np.vstack([vertices, surface, midpoints])
    gap = _union_distance(union.shapes, points)
    return Verification(
        vertices=len(vertices),
        surface_samples=len(surface),
        edge_midpoints=len(midpoints),
        worst=float(gap.max()),
        outside=int(np.sum(gap > 0.0)),
    )


def _same_primitive(element, shape: Fit) -> None:
    """An exact shape is its element: same kind, placement and size (AssertionError otherwise)."""
    origin = np.asarray(element.origin, dtype=np.float64)
    assert shape.kind == element.kind, (shape.kind, element.kind)
    grown = (
        0.0
        if shape.radius is not None
        and shape.radius == element.radius
        or shape.kind == "box"
        and np.array_equal(shape.size, element.size)
        else TOLERANCE
    )  # K = 1 keeps a lone primitive as it is; a union grows it by TOLERANCE
    if shape.kind == "sphere":
        ok = np.array_equal(shape.center, origin[:3, 3]) and shape.radius == element.radius + grown
    elif shape.kind == "box":
        ok = np.array_equal(shape.center, origin[:3, 3]) and np.allclose(
            shape.size, np.asarray(element.size) + 2 * grown, rtol=0.0, atol=1e-15
        )
        ok = ok and np.allclose(rotation_from_rpy(shape.rpy), origin[:3, :3], atol=1e-12)
    else:
        axis = origin[:3, 2] * (0.5 * element.length + grown)
        ok = np.allclose(shape.a, origin[:3, 3] - axis, atol=1e-15) and np.allclose(shape.b, origin[:3, 3] + axis, atol=1e-15)
        ok = ok and shape.radius == element.radius + grown
    if not ok:
        raise AssertionError(f"the exact {shape.kind} is not its element {element.label}")


def union_volume_estimate(union: UnionFit, samples: int = 200_000, seed: int = 0) -> tuple[float, float]:
    """A Monte-Carlo estimate of the union's volume (m^3) and its standard error: uniform points
    (fixed seed) in the shapes' joint bounding box."""
    lows, highs = [], []
    for s in union.shapes:
        if s.kind == "hull":
            lows.append(np.min(s.points, axis=0))
            highs.append(np.max(s.points, axis=0))
        elif s.kind == "box":
            corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * (0.5 * s.size)
            corners = corners @ rotation_from_rpy(s.rpy).T + s.center
            lows.append(corners.min(axis=0))
            highs.append(corners.max(axis=0))
        elif s.kind == "sphere":
            lows.append(s.center - s.radius)
            highs.append(s.center + s.radius)
        else:
            lows.append(np.minimum(s.a, s.b) - s.radius)
            highs.append(np.maximum(s.a, s.b) + s.radius)
    low, high = np.min(lows, axis=0) - TOLERANCE, np.max(highs, axis=0) + TOLERANCE
    box = float(np.prod(high - low))
    points = np.random.default_rng(seed).uniform(low, high, size=(samples, 3))
    fraction = float(np.mean(_union_distance(union.shapes, points) <= 0.0))
    return fraction * box, math.sqrt(fraction * (1.0 - fraction) / samples) * box


# --- a robot's links: fitting (in parallel), verifying, reporting ------------------------------


def fit_and_verify(elements, max_shapes: int = DEFAULT_MAX_SHAPES, kinds=None, label: str = "") -> UnionFit:
    """`fit_union` then `verify`; the returned fit carries its verification and a Monte-Carlo
    volume estimate. AssertionError naming `label` when a point is outside (never expected)."""
    union = fit_union(elements, max_shapes, kinds)
    check = verify(elements, union)
    if not check.ok:
        raise AssertionError(
            f"{label}: {check.outside} of {check.points} checked points lie outside every fitted shape "
            f"(up to {check.worst:.3g} m)"
        )
    estimate = union_volume_estimate(union, samples=MC_SAMPLES) if len(union.shapes) > 1 else (union.volume, 0.0)
    return UnionFit(union.shapes, union.hull_volume, union.solid, union.cuts, union.kept, check, estimate)


def _job(args):
    """One link's fit; errors come back as (message, field) so that they cross a process."""
    from beatguard.errors import BadInput

    name, elements, max_shapes, kinds = args
    try:
        return name, fit_and_verify(elements, max_shapes, kinds, label=f"link {name!r}"), None
    except BadInput as exc:  # a mesh that cannot be read: its message names the file
        return name, None, (str(exc), getattr(exc, "field", None) or "mesh")
    except (AssertionError, ValueError) as exc:
        return name, None, (f"link {name!r}: the covering fit failed: {exc}", "urdf")


def fit_links(jobs, max_shapes: int = DEFAULT_MAX_SHAPES, workers: int | None = None):
    """`fit_and_verify` for each (link name, elements, kinds or None) of `jobs` (a link given
    kinds gets one shape of that kind, as `mesh.fit_link` fits it), in order:
    [(name, UnionFit or None, (error message, field) or None)]. With `workers` > 1 (None: up to
    2, the CPUs), K > 1 and several links, the links are fitted by that many processes, the
    largest first. The processes are spawned, so a calling script needs the usual
    `if __name__ == "__main__":` guard; the library's default (`import_urdf`) is 1."""
    import os

    if workers is None:
        workers = min(2, os.cpu_count() or 1)
    tasks = [(name, elements, 1 if kinds is not None else max_shapes, kinds) for name, elements, kinds in jobs]
    if workers <= 1 or max_shapes == 1 or len(tasks) < 2:
        return [_job(t) for t in tasks]
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    order = sorted(range(len(tasks)), key=lambda i: -_cost(tasks[i][1]))
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        done = dict(zip(order, pool.map(_job, [tasks[i] for i in order])))
    return [done[i] for i in range(len(tasks))]


def _cost(elements) -> int:
    import os

    return sum(os.path.getsize(e.path) if e.kind == "mesh" and os.path.exists(e.path) else 1 for e in elements)


def _shape_text(shape: Fit) -> str:
    exact = " (exact)" if shape.exact else ""
    if shape.kind == "box":
        return f"box {' x '.join(f'{v:.4f}' for v in shape.size)}{exact}"
    if shape.kind == "sphere":
        return f"sphere r {shape.radius:.4f}{exact}"
    if shape.kind == "hull":
        return f"hull {len(shape.points)} vertices"
    return f"{shape.kind} r {shape.radius:.4f} length {shape.length:.4f}{exact}"


def union_table(rows, prefix: str = "") -> str:
    """The fit table of (link, UnionFit) rows: per link its shapes (kind and size, m), the sum of
    their volumes over the link's convex hull volume (an upper bound of the union's), a
    Monte-Carlo estimate of the union's over the hull's, and the verification (points checked,
    all inside, the largest signed distance; solid or surface covered). Median and worst last."""
    header = (
        "link",
        "shapes",
        "sum/hull",
        "union/hull (MC)",
        "checked: vertices + surface samples + edge midpoints",
        "largest signed distance",
        "covers",
    )
    lines, ratios = [header], []
    for name, union in rows:
        check = union.verification
        if union.exact:
            ratio, estimate = "exact", "exact"
        else:
            ratio = f"{union.volume_ratio:.3f}"
            mc = union.estimate[0] / union.hull_volume if union.estimate and union.hull_volume > 0 else math.inf
            estimate = f"{mc:.3f}"
            ratios.append(union.volume_ratio)
        if check is None:
            checked, worst = "-", "-"
        elif check.points == 0:
            checked, worst = "exact primitives only", "-"
        else:
            verdict = "all inside" if check.ok else f"{check.outside} OUTSIDE"
            checked = f"{check.vertices} + {check.surface_samples} + {check.edge_midpoints}: {verdict}"
            worst = f"{check.worst:.2e}"
        lines.append((name, str(len(union.shapes)), ratio, estimate, checked, worst, "solid" if union.solid else "surface"))
    widths = [max(len(row[k]) for row in lines) for k in range(len(header))]
    out = [prefix + "  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in lines]
    for name, union in rows:
        out.append(f"{prefix}{name}: " + "; ".join(_shape_text(s) for s in union.shapes))
    if ratios:
        out.append(f"{prefix}sum/hull over the fitted links: median {float(np.median(ratios)):.3f}, worst {max(ratios):.3f}")
    return "\n".join(out)
