"""Exact signed distances between the solids of a robot cell.

Every shape is one row of a float64 world-shape array (a 1-D view of length `ROW_LENGTH`)
plus an int kind: capsules, spheres, boxes, half-spaces, cylinders and convex hulls, their rows
named in `layout.py` and specified in docs/LAYOUT.md ("Shape rows"). All lengths are metres,
all coordinates world coordinates.

Pairs with a cylinder or a hull are computed in `convex.py`: closed forms for cylinder-half-space,
hull-half-space and sphere-cylinder, else GJK (apart) and EPA (overlapping), exact for
polytopes (boxes, hulls, capsule and sphere cores) and iterated to 1e-12 m (GJK) and 1e-12 m
plus rounding (EPA) for cylinders; the value returned is always a lower bound of the true
signed distance (see its docstring). Capsule, sphere, box and half-space pairs among
themselves use the closed forms and exact searches below.

Sign convention: the signed distance of two solids is their surface distance when they are
apart, zero when they touch, and minus the penetration depth (the length of the shortest
translation that separates them) when they overlap. Two half-spaces have distance +inf.

The distance functions are numba kernels (scalar code, no allocation) meant to be called from
other njit code; `Relation` is the Python side of `relation`'s codes.
"""

import math
from enum import IntEnum

from numba import njit

from .convex import (
    box_pair_bound,
    box_pair_points,
    cylinder_pair_distance,
    cylinder_pair_points,
    hull_pair_distance,
    hull_pair_points,
)
from .layout import (  # the one definition
    KIND_BOX,
    KIND_CAPSULE,
    KIND_CYLINDER,
    KIND_HALFSPACE,
    KIND_HULL,
    KIND_SPHERE,
    ROW_LENGTH,
)
from .vec3 import _add, _axpy, _cross, _dot, _load, _max_abs, _put, _scale, _sub, _vec

# relation() codes; `Relation` below is the same table for Python code.
_NON_COPLANAR = 0
_INTERSECTING = 1
_PERPENDICULAR = 2
_PARALLEL = 3
_COLLINEAR = 4
_POINT = 5
_BOX = 6
_PLANE = 7
_CYLINDER = 8
_HULL = 9

ANGLE_TOLERANCE = 1e-9  # |sin| below: parallel; |cos| below: perpendicular
LENGTH_TOLERANCE = 1e-9  # m: zero-length axis, coplanar, collinear


class Relation(IntEnum):
    """How the axes of two shapes lie relative to each other (codes returned by `relation`)."""

    NON_COPLANAR = _NON_COPLANAR
    INTERSECTING = _INTERSECTING
    PERPENDICULAR = _PERPENDICULAR
    PARALLEL = _PARALLEL
    COLLINEAR = _COLLINEAR
    POINT = _POINT
    BOX = _BOX
    PLANE = _PLANE
    CYLINDER = _CYLINDER
    HULL = _HULL

    @property
    def label(self) -> str:
        """Lower-case name for JSON, e.g. "non_coplanar"."""
        return self.name.lower()

    def __str__(self) -> str:
        return self.label


# ---------------------------------------------------------------------------------------------
# 3-vectors are tuples of floats: numba keeps them in registers (no allocation).


@njit(cache=True, nogil=True)
def _to_frame(x, c, u, v, w):
    """Coordinates of world point x in the frame (c; u, v, w)."""
    r = _sub(x, c)
    return (_dot(r, u), _dot(r, v), _dot(r, w))


@njit(cache=True, nogil=True)
def _from_frame(x, c, u, v, w):
    """World point of frame coordinates x in the frame (c; u, v, w)."""
    return (
        c[0] + x[0] * u[0] + x[1] * v[0] + x[2] * w[0],
        c[1] + x[0] * u[1] + x[1] * v[1] + x[2] * w[1],
        c[2] + x[0] * u[2] + x[1] * v[2] + x[2] * w[2],
    )


@njit(cache=True, nogil=True)
def _unit(x):
    """(x / |x|, |x| > 0), scaled first so that tiny or huge vectors neither under- nor overflow."""
    m = max(abs(x[0]), abs(x[1]), abs(x[2]))
    if not m > 0.0:
        return (0.0, 0.0, 0.0), False
    y = (x[0] / m, x[1] / m, x[2] / m)
    n = math.sqrt(_dot(y, y))
    return (y[0] / n, y[1] / n, y[2] / n), True


@njit(cache=True, nogil=True)
def _any_perpendicular(a):
    """A unit vector perpendicular to a (any unit vector when a is zero)."""
    if abs(a[0]) <= abs(a[1]) and abs(a[0]) <= abs(a[2]):
        p = (0.0, -a[2], a[1])
    elif abs(a[1]) <= abs(a[2]):
        p = (a[2], 0.0, -a[0])
    else:
        p = (-a[1], a[0], 0.0)
    n, ok = _unit(p)
    if not ok:
        return (0.0, 0.0, 1.0)
    return n


@njit(cache=True, nogil=True)
def _clamp(x, lo, hi):
    if x < lo:
        return lo
    if x > hi:
        return hi
    return x


# ---------------------------------------------------------------------------------------------
# Segment to segment (capsules and spheres)


@njit(cache=True, nogil=True)
def _point_segment(p, a, d, dd):
    """Squared distance of point p to segment a + t d, t in [0, 1] (dd = d.d), and that t."""
    r = _sub(p, a)
    t = 0.0
    if dd > 0.0:
        t = _clamp(_dot(r, d) / dd, 0.0, 1.0)
    e = _axpy(-t, d, r)
    return _dot(e, e), t


@njit(cache=True, nogil=True)
def _segment_segment(a, b, c, d):
    """Squared distance of segments ab and cd and the parameters (s on ab, t on cd).

    The squared distance is a convex quadratic on [0,1]^2: its minimum is the interior
    stationary point or lies on an edge of the square (a point-to-segment distance). Every
    candidate is evaluated as a true distance, so an ill-conditioned stationary point (nearly
    parallel axes) can only cost rounding, never a wrong minimum.
    """
    d1 = _sub(b, a)
    d2 = _sub(d, c)
    aa = _dot(d1, d1)
    ee = _dot(d2, d2)
    best, t = _point_segment(a, c, d2, ee)
    s = 0.0
    q, tq = _point_segment(b, c, d2, ee)
    if q < best:
        best, s, t = q, 1.0, tq
    q, sq = _point_segment(c, a, d1, aa)
    if q < best:
        best, s, t = q, sq, 0.0
    q, sq = _point_segment(d, a, d1, aa)
    if q < best:
        best, s, t = q, sq, 1.0
    n = _cross(d1, d2)
    nn = _dot(n, n)
    if nn > 0.0 and best > 0.0:
        # Stationary point from the cross-product form: no a*e - b^2 cancellation.
        w = _sub(c, a)
        si = _dot(_cross(w, d2), n) / nn
        ti = _dot(_cross(w, d1), n) / nn
        if 0.0 <= si <= 1.0 and 0.0 <= ti <= 1.0:
            e = _sub(_axpy(si, d1, a), _axpy(ti, d2, c))
            q = _dot(e, e)
            if q < best:
                best, s, t = q, si, ti
    return best, s, t


@njit(cache=True, nogil=True)
def _capsule_capsule(ra, rb):
    q, s, t = _segment_segment(_vec(ra, 0), _vec(ra, 3), _vec(rb, 0), _vec(rb, 3))
    return math.sqrt(q) - ra[6] - rb[6]


# ---------------------------------------------------------------------------------------------
# Segment to axis-aligned box [-h, h] (box frame): capsule-box and box-box


@njit(cache=True, nogil=True)
def _excess(x, h):
    """Signed amount by which coordinate x lies outside the slab [-h, h]."""
    if x > h:
        return x - h
    if x < -h:
        return x + h
    return 0.0


@njit(cache=True, nogil=True)
def _box_dist2(x, h):
    ex = _excess(x[0], h[0])
    ey = _excess(x[1], h[1])
    ez = _excess(x[2], h[2])
    return ex * ex + ey * ey + ez * ez


@njit(cache=True, nogil=True)
def _slope(p, d, h, t):
    """Half the derivative in t of the squared distance of p + t d to the box."""
    return _excess(p[0] + t * d[0], h[0]) * d[0] + _excess(p[1] + t * d[1], h[1]) * d[1] + _excess(p[2] + t * d[2], h[2]) * d[2]


@njit(cache=True, nogil=True)
def _bracket(tb, lo, glo, hi, ghi, p, d, h):
    """Narrow [lo, hi] (slope <= 0 at lo, > 0 at hi) with the breakpoint tb."""
    if lo < tb < hi:
        g = _slope(p, d, h, tb)
        if g <= 0.0:
            return tb, g, hi, ghi
        return lo, glo, tb, g
    return lo, glo, hi, ghi


@njit(cache=True, nogil=True)
def _segment_box(p, d, h):
    """Squared distance of the segment p + t d (t in [0, 1]) to the box [-h, h], and its t.

    The squared distance f(t) is convex and C1, and piecewise quadratic with breakpoints where
    a coordinate crosses +-h, so f' is continuous, nondecreasing and piecewise linear. The
    breakpoints (no sorting needed) bracket the zero of f' in one linear piece, where linear
    interpolation of f' finds it exactly.
    """
    g0 = _slope(p, d, h, 0.0)
    if g0 >= 0.0:
        return _box_dist2(p, h), 0.0
    g1 = _slope(p, d, h, 1.0)
    if g1 <= 0.0:
        return _box_dist2(_add(p, d), h), 1.0
    lo, glo, hi, ghi = 0.0, g0, 1.0, g1
    if d[0] != 0.0:
        lo, glo, hi, ghi = _bracket((-h[0] - p[0]) / d[0], lo, glo, hi, ghi, p, d, h)
        lo, glo, hi, ghi = _bracket((h[0] - p[0]) / d[0], lo, glo, hi, ghi, p, d, h)
    if d[1] != 0.0:
        lo, glo, hi, ghi = _bracket((-h[1] - p[1]) / d[1], lo, glo, hi, ghi, p, d, h)
        lo, glo, hi, ghi = _bracket((h[1] - p[1]) / d[1], lo, glo, hi, ghi, p, d, h)
    if d[2] != 0.0:
        lo, glo, hi, ghi = _bracket((-h[2] - p[2]) / d[2], lo, glo, hi, ghi, p, d, h)
        lo, glo, hi, ghi = _bracket((h[2] - p[2]) / d[2], lo, glo, hi, ghi, p, d, h)
    t = _clamp(lo - glo * (hi - lo) / (ghi - glo), lo, hi)
    return _box_dist2(_axpy(t, d, p), h), t


@njit(cache=True, nogil=True)
def _oriented(o, n, along):
    """Overlap o on axis n, with n turned against `along` (the direction the box must move)."""
    if along > 0.0:
        return o, (-n[0], -n[1], -n[2])
    return o, n


@njit(cache=True, nogil=True)
def _segment_box_axis(k, p, d, h):
    """SAT overlap of segment p + t d (t in [0, 1]) and the box [-h, h] (box frame) on axis k,
    and the unit direction in which the box has to move by it to separate. Axes 0-2: the box
    axes; 3-5: box axis k-3 crossed with d (+inf when parallel: the face axes cover it).
    Working in the box frame makes the crossed axes exact component permutations, so nearly
    parallel directions lose nothing to cancellation."""
    e = _scale(d, 0.5)
    m = _add(p, e)
    if k < 3:
        n = (1.0 if k == 0 else 0.0, 1.0 if k == 1 else 0.0, 1.0 if k == 2 else 0.0)
        return _oriented(h[k] + abs(e[k]) - abs(m[k]), n, m[k])
    if k == 3:
        x = (0.0, -d[2], d[1])
    elif k == 4:
        x = (d[2], 0.0, -d[0])
    else:
        x = (-d[1], d[0], 0.0)
    nn = _dot(x, x)
    if nn < 1e-200:  # |sin| |d| < 1e-100
        return math.inf, (1.0, 0.0, 0.0)
    n = _scale(x, 1.0 / math.sqrt(nn))
    o = h[0] * abs(n[0]) + h[1] * abs(n[1]) + h[2] * abs(n[2]) + abs(_dot(n, e)) - abs(_dot(n, m))
    return _oriented(o, n, _dot(n, m))


@njit(cache=True, nogil=True)
def _segment_box_depth(p, d, h):
    """Penetration depth of segment p + t d into the box [-h, h] (box frame), and the unit
    direction in which the box has to move by that depth to separate.

    The Minkowski difference of a segment and a box is a zonotope; its facet normals are the box
    axes and the box axes crossed with the segment direction, so the minimum SAT overlap over
    those six axes is the exact depth.
    """
    best = math.inf
    bn = (1.0, 0.0, 0.0)
    for k in range(6):
        o, n = _segment_box_axis(k, p, d, h)
        if o < best:
            best, bn = o, n
    return best, bn


@njit(cache=True, nogil=True)
def _capsule_in_box_frame(ra, rb):
    """Capsule ra's axis ends in the frame of box rb, and the box frame."""
    c = _vec(rb, 0)
    u = _vec(rb, 3)
    v = _vec(rb, 6)
    w = _vec(rb, 9)
    a = _to_frame(_vec(ra, 0), c, u, v, w)
    b = _to_frame(_vec(ra, 3), c, u, v, w)
    return a, _sub(b, a), c, u, v, w


@njit(cache=True, nogil=True)
def _capsule_box(ra, rb):
    p, d, c, u, v, w = _capsule_in_box_frame(ra, rb)
    h = _vec(rb, 12)
    f, t = _segment_box(p, d, h)
    if f > 0.0:
        return math.sqrt(f) - ra[6]
    depth, n = _segment_box_depth(p, d, h)
    return -depth - ra[6]


# ---------------------------------------------------------------------------------------------
# Box to box. Frame of box b is the reference; box a is given there by its centre c and the
# columns a0, a1, a2 of its rotation (its axes in b's frame).


@njit(cache=True, nogil=True)
def _box_a_in_b(ra, rb):
    cb = _vec(rb, 0)
    u = _vec(rb, 3)
    v = _vec(rb, 6)
    w = _vec(rb, 9)
    c = _to_frame(_vec(ra, 0), cb, u, v, w)
    zero = (0.0, 0.0, 0.0)
    a0 = _to_frame(_vec(ra, 3), zero, u, v, w)
    a1 = _to_frame(_vec(ra, 6), zero, u, v, w)
    a2 = _to_frame(_vec(ra, 9), zero, u, v, w)
    return c, a0, a1, a2


@njit(cache=True, nogil=True)
def _pick(k, a0, a1, a2):
    if k == 0:
        return a0
    if k == 1:
        return a1
    return a2


@njit(cache=True, nogil=True)
def _box_box_axis(k, c, a0, a1, a2, ha, hb):
    """SAT overlap of box a (centre c, axes a0..a2, half extents ha, in b's frame) and the box
    [-hb, hb] on axis k, and the unit direction in which b has to move by it. Axes 0-2: b's
    axes; 3-5: a's axes; 6-14: b's axis i crossed with a's axis j, (i, j) = divmod(k - 6, 3),
    +inf when parallel (the face axes cover them); exact permutations in b's frame."""
    if k < 3:
        n = (1.0 if k == 0 else 0.0, 1.0 if k == 1 else 0.0, 1.0 if k == 2 else 0.0)
    elif k < 6:
        n = _pick(k - 3, a0, a1, a2)
    else:
        i, j = divmod(k - 6, 3)
        aj = _pick(j, a0, a1, a2)
        if i == 0:
            x = (0.0, -aj[2], aj[1])
        elif i == 1:
            x = (aj[2], 0.0, -aj[0])
        else:
            x = (-aj[1], aj[0], 0.0)
        nn = _dot(x, x)
        if nn < 1e-200:  # |sin| < 1e-100
            return math.inf, (1.0, 0.0, 0.0)
        n = _scale(x, 1.0 / math.sqrt(nn))
    rb = hb[0] * abs(n[0]) + hb[1] * abs(n[1]) + hb[2] * abs(n[2])
    ra = ha[0] * abs(_dot(n, a0)) + ha[1] * abs(_dot(n, a1)) + ha[2] * abs(_dot(n, a2))
    along = _dot(n, c)
    return _oriented(ra + rb - abs(along), n, along)


@njit(cache=True, nogil=True)
def _box_box_sat(c, a0, a1, a2, ha, hb):
    """Minimum overlap over the 15 SAT axes (exact penetration depth when >= 0, as the facet
    normals of the Minkowski difference of two boxes are among them; minus a lower bound of the
    distance when < 0) and the direction in which box b has to move."""
    best = math.inf
    bn = (1.0, 0.0, 0.0)
    for k in range(15):
        o, n = _box_box_axis(k, c, a0, a1, a2, ha, hb)
        if o < best:
            best, bn = o, n
    return best, bn


@njit(cache=True, nogil=True)
def _edge_group(c, ai, aj, ak, hi, hj, hk, hb, m, floor0, sep, slack, front_pass, best, limit, bp, bd, bt):
    """The four edges along ai of a box (centre c, axes ai, aj, ak) against the box [-hb, hb].

    Keeps the closest edge as (squared distance best, start bp, direction bd, parameter bt);
    limit is the smallest distance found so far by anyone. The front pass takes only the edge
    whose reach along m is greatest; the other pass takes the rest, skipping an edge when its
    reach along m falls below floor0 - (limit - sep) (see `_box_box_separated`).
    """
    reach = hi * abs(_dot(m, ai))
    fj = 1.0 if _dot(m, aj) >= 0.0 else -1.0
    fk = 1.0 if _dot(m, ak) >= 0.0 else -1.0
    for sj in (-1.0, 1.0):
        for sk in (-1.0, 1.0):
            is_front = sj == fj and sk == fk
            if is_front != front_pass or limit <= sep + slack:  # nothing can beat the SAT bound
                continue
            mid = _axpy(sk * hk, ak, _axpy(sj * hj, aj, c))
            if not front_pass and _dot(m, mid) + reach < floor0 - (limit - sep):
                continue
            p = _axpy(-hi, ai, mid)
            d = _scale(ai, 2.0 * hi)
            f, t = _segment_box(p, d, hb)
            if f < best:
                best, bp, bd, bt = f, p, d, t
                limit = min(limit, math.sqrt(f))
    return best, limit, bp, bd, bt


@njit(cache=True, nogil=True)
def _edges_to_box(c, a0, a1, a2, ha, hb, m, sep, slack, front_pass, best, limit, bp, bd, bt):
    """One pass over the 12 edges of box (c; a0, a1, a2; ha) against the box [-hb, hb]; m is
    the unit direction from the first box towards the second. Returns the updated record
    (squared distance, edge start, edge direction, parameter) and limit."""
    floor0 = _dot(m, c) + ha[0] * abs(_dot(m, a0)) + ha[1] * abs(_dot(m, a1)) + ha[2] * abs(_dot(m, a2)) - slack
    best, limit, bp, bd, bt = _edge_group(
        c, a0, a1, a2, ha[0], ha[1], ha[2], hb, m, floor0, sep, slack, front_pass, best, limit, bp, bd, bt
    )
    best, limit, bp, bd, bt = _edge_group(
        c, a1, a2, a0, ha[1], ha[2], ha[0], hb, m, floor0, sep, slack, front_pass, best, limit, bp, bd, bt
    )
    best, limit, bp, bd, bt = _edge_group(
        c, a2, a0, a1, ha[2], ha[0], ha[1], hb, m, floor0, sep, slack, front_pass, best, limit, bp, bd, bt
    )
    return best, limit, bp, bd, bt


@njit(cache=True, nogil=True)
def _box_box_separated(c, a0, a1, a2, ha, hb, sep, m):
    """Distance of two disjoint boxes (a in b's frame) with closest points in b's frame.

    For disjoint convex polytopes some closest pair has a point on an edge of one of them
    (face-face contact regions have their corners on edges), so the minimum over the 12 edges
    of each box against the other solid box is exact.

    Pruning: m is a unit axis from a towards b along which the boxes are sep apart (the SAT
    axis). A closest pair (x, y) at distance dist has m.y - m.x <= dist while
    min_b m.y - max_a m.x = sep, so max_a m.x - m.x <= dist - sep: the closest point of a lies
    within dist - sep of a's front along m (the same holds for b along -m). The front edges
    (at the vertex furthest along m) go first to make dist small; the others are skipped
    when they do not reach that far.
    """
    slack = 1e-12 * (_max_abs(c) + ha[0] + ha[1] + ha[2] + hb[0] + hb[1] + hb[2])
    # b in a's frame: centre -R^T c, axes = rows of R = [a0 a1 a2]; direction b -> a is -m.
    cb = (-_dot(a0, c), -_dot(a1, c), -_dot(a2, c))
    b0 = (a0[0], a1[0], a2[0])
    b1 = (a0[1], a1[1], a2[1])
    b2 = (a0[2], a1[2], a2[2])
    mb = (-_dot(m, a0), -_dot(m, a1), -_dot(m, a2))
    zero = (0.0, 0.0, 0.0)
    f, pa_, da, ta = math.inf, c, zero, 0.0
    g, pb_, db, tb = math.inf, cb, zero, 0.0
    limit = math.inf
    for front_pass in (True, False):
        f, limit, pa_, da, ta = _edges_to_box(c, a0, a1, a2, ha, hb, m, sep, slack, front_pass, f, limit, pa_, da, ta)
        g, limit, pb_, db, tb = _edges_to_box(cb, b0, b1, b2, hb, ha, mb, sep, slack, front_pass, g, limit, pb_, db, tb)
    if f <= g:
        x = _axpy(ta, da, pa_)  # on a's edge, b's frame
        return math.sqrt(f), x, (_clamp(x[0], -hb[0], hb[0]), _clamp(x[1], -hb[1], hb[1]), _clamp(x[2], -hb[2], hb[2]))
    y = _axpy(tb, db, pb_)  # on b's edge, a's frame
    z = (_clamp(y[0], -ha[0], ha[0]), _clamp(y[1], -ha[1], ha[1]), _clamp(y[2], -ha[2], ha[2]))
    # back to b's frame: x_b = c + R x_a
    pa = _axpy(z[2], a2, _axpy(z[1], a1, _axpy(z[0], a0, c)))
    pb = _axpy(y[2], a2, _axpy(y[1], a1, _axpy(y[0], a0, c)))
    return math.sqrt(g), pa, pb


@njit(cache=True, nogil=True)
def _box_box(ra, rb):
    c, a0, a1, a2 = _box_a_in_b(ra, rb)
    ha = _vec(ra, 12)
    hb = _vec(rb, 12)
    overlap, n = _box_box_sat(c, a0, a1, a2, ha, hb)
    if overlap >= 0.0:
        return -overlap
    dist, pa, pb = _box_box_separated(c, a0, a1, a2, ha, hb, -overlap, n)
    return dist


# ---------------------------------------------------------------------------------------------
# Half-space pairs


@njit(cache=True, nogil=True)
def _halfspace_capsule(rh, rc):
    p = _vec(rh, 0)
    n = _vec(rh, 3)
    return min(_dot(_sub(_vec(rc, 0), p), n), _dot(_sub(_vec(rc, 3), p), n)) - rc[6]


@njit(cache=True, nogil=True)
def _halfspace_box(rh, rb):
    p = _vec(rh, 0)
    n = _vec(rh, 3)
    reach = rb[12] * abs(_dot(_vec(rb, 3), n)) + rb[13] * abs(_dot(_vec(rb, 6), n)) + rb[14] * abs(_dot(_vec(rb, 9), n))
    return _dot(_sub(_vec(rb, 0), p), n) - reach


# ---------------------------------------------------------------------------------------------
# Dispatch


@njit(cache=True, nogil=True)
def _family(kind):
    """0 round (capsule, sphere), 2 box, 3 half-space, 4 cylinder, 5 hull (the canonical order)."""
    if kind == KIND_SPHERE:
        return 0
    return kind


@njit(cache=True, nogil=True)
def _swap(ka, ra, kb, rb):
    """True when (b, a) is the canonical order of the pair.

    Each pair is computed in one order only, so the result is bit-for-bit symmetric.
    """
    fa = _family(ka)
    fb = _family(kb)
    if fa != fb:
        return fa > fb
    n = 7 if fa == 0 or fa == KIND_CYLINDER else (6 if fa == KIND_HALFSPACE else 15)
    for i in range(n):
        if ra[i] != rb[i]:
            return rb[i] < ra[i]
    return False


@njit(cache=True, nogil=True)
def _pair_distance(ka, ra, kb, rb, until, depth):
    if _swap(ka, ra, kb, rb):
        ka, ra, kb, rb = kb, rb, ka, ra
    fa = _family(ka)
    fb = _family(kb)
    if fb == KIND_CYLINDER:
        return cylinder_pair_distance(ka, ra, rb, until, depth)
    if fb == 0:
        return _capsule_capsule(ra, rb)
    if fb == KIND_BOX:
        if fa == 0:
            return _capsule_box(ra, rb)
        d, apart = box_pair_bound(ra, rb, until)
        return d if apart else _box_box(ra, rb)
    if fa == 0:
        return _halfspace_capsule(rb, ra)
    if fa == KIND_BOX:
        return _halfspace_box(rb, ra)
    return math.inf


# Inlined into the caller (numba IR): the row loads happen there, so a row view like world[i]
# needs no reference counting, and the distance code gets plain tuples.
@njit(cache=True, nogil=True, inline="always")
def pair_distance(ka: int, ra, kb: int, rb) -> float:
    """Exact signed surface distance (m) between shape a (kind ka, row ra) and shape b.

    Rows follow the module's layout. Positive: gap; zero: touching; negative: minus the
    penetration depth. Symmetric in (a, b), bit for bit. Two half-spaces: +inf. A pair with a
    hull passes the rows themselves (longer than `_load` reads) to `convex.py`.
    """
    if ka == KIND_HULL or kb == KIND_HULL:
        return hull_pair_distance(ka, ra, kb, rb, math.inf, True)
    return _pair_distance(ka, _load(ra), kb, _load(rb), math.inf, True)


@njit(cache=True, nogil=True, inline="always")
def pair_distance_until(ka: int, ra, kb: int, rb, until: float) -> float:
    """`pair_distance`, exact when it is below `until` (m); otherwise a lower bound of it that
    is at least `until`. The iterative pairs (with a cylinder or a hull, and two boxes, which
    try GJK first) stop as soon as their lower bound reaches `until`: a check that only asks
    "below the margin?" needs no more; the other closed forms are exact either way."""
    if ka == KIND_HULL or kb == KIND_HULL:
        return hull_pair_distance(ka, ra, kb, rb, until, True)
    return _pair_distance(ka, _load(ra), kb, _load(rb), until, True)


@njit(cache=True, nogil=True, inline="always")
def pair_distance_below(ka: int, ra, kb: int, rb, margin: float) -> float:
    """A value below `margin` (m) exactly when the pair's distance is: `pair_distance_until`
    of the margin, except that two solids of an iterative pair (a cylinder or a hull) whose
    cores GJK finds overlapping give an upper bound <= 0 (minus their radii, when that is below
    the margin) instead of minus their penetration depth: a verdict needs no depth, and EPA
    costs ten GJKs."""
    if ka == KIND_HULL or kb == KIND_HULL:
        return hull_pair_distance(ka, ra, kb, rb, margin, False)
    return _pair_distance(ka, _load(ra), kb, _load(rb), margin, False)


# ---------------------------------------------------------------------------------------------
# Witness points


# Gaps below this fraction of the coordinates' size are rounding noise: their direction is not
# used (it would be arbitrary); the pair is treated as touching instead.
_NOISE = 1e-13


@njit(cache=True, nogil=True)
def _capsule_capsule_points(ra, rb, out):
    a = _vec(ra, 0)
    b = _vec(ra, 3)
    c = _vec(rb, 0)
    d = _vec(rb, 3)
    q, s, t = _segment_segment(a, b, c, d)
    d1 = _sub(b, a)
    d2 = _sub(d, c)
    p = _axpy(s, d1, a)
    r = _axpy(t, d2, c)
    gap = _sub(r, p)
    n, ok = _unit(gap)
    scale = max(max(_max_abs(a), _max_abs(b)), max(_max_abs(c), _max_abs(d)))
    if not ok or _max_abs(gap) <= _NOISE * scale:
        # The axes meet: separating across both of them is a shortest way out. Take their
        # common normal, made exactly perpendicular to the longer axis (the cross product of
        # nearly parallel axes is inaccurate; its error then only tilts n against the other).
        n, ok = _unit(_cross(d1, d2))
        long_axis = d1 if _dot(d1, d1) >= _dot(d2, d2) else d2
        if not ok:
            n = _any_perpendicular(long_axis)
        along, ok = _unit(long_axis)
        if ok:
            n, ok = _unit(_axpy(-_dot(n, along), along, n))
    _put(out, 0, _axpy(ra[6], n, p))
    _put(out, 3, _axpy(-rb[6], n, r))
    return math.sqrt(q) - ra[6] - rb[6]


# Overlapping pairs: the witnesses come from moving b along a SAT axis n past the contact (by
# the axis overlap plus the scene size, so that the gap is large and its direction accurate),
# taking the closest points there and moving b's point back. When n is the axis of the exact
# depth, the gap there is (move - depth) n, so the witnesses differ by exactly depth * n. Axes
# whose overlaps tie with the minimum to rounding can have facets that miss the foot point, so
# every axis within _TIE of the minimum is tried and the shortest way out is kept.
_TIE = 1e-6


@njit(cache=True, nogil=True)
def _capsule_box_points(ra, rb, out):
    p, d, c, u, v, w = _capsule_in_box_frame(ra, rb)
    h = _vec(rb, 12)
    r = ra[6]
    f, t = _segment_box(p, d, h)
    scale = max(max(_max_abs(p), _max_abs(_add(p, d))), _max_abs(h))
    if f > (_NOISE * scale) ** 2:
        x = _axpy(t, d, p)
        y = (_clamp(x[0], -h[0], h[0]), _clamp(x[1], -h[1], h[1]), _clamp(x[2], -h[2], h[2]))
        n, ok = _unit(_sub(y, x))
        wa = _axpy(r, n, x)
        wb = y
        dist = math.sqrt(f) - r
    else:  # the axis touches or enters the box
        depth, n = _segment_box_depth(p, d, h)
        dist = math.sqrt(f) - r if f > 0.0 else -depth - r
        wa = wb = (0.0, 0.0, 0.0)
        best = math.inf
        for k in range(6):
            o, n = _segment_box_axis(k, p, d, h)
            if not o <= depth + _TIE * scale:
                continue
            shift = _scale(n, max(o, 0.0) + scale)
            q = _sub(p, shift)  # moving the axis back is moving the box forward
            f2, t2 = _segment_box(q, d, h)
            x = _axpy(t2, d, q)
            y = (_clamp(x[0], -h[0], h[0]), _clamp(x[1], -h[1], h[1]), _clamp(x[2], -h[2], h[2]))
            g, ok = _unit(_sub(y, x))
            xa = _axpy(r, g, _add(x, shift))
            way = _sub(xa, y)
            if _dot(way, way) < best:
                best = _dot(way, way)
                wa = xa
                wb = y
    _put(out, 0, _from_frame(wa, c, u, v, w))
    _put(out, 3, _from_frame(wb, c, u, v, w))
    return dist


@njit(cache=True, nogil=True)
def _box_box_points(ra, rb, out):
    c, a0, a1, a2 = _box_a_in_b(ra, rb)
    ha = _vec(ra, 12)
    hb = _vec(rb, 12)
    overlap, n = _box_box_sat(c, a0, a1, a2, ha, hb)
    if overlap >= 0.0:
        dist = -overlap
        scale = _max_abs(c) + ha[0] + ha[1] + ha[2] + hb[0] + hb[1] + hb[2]
        pa = pb = (0.0, 0.0, 0.0)
        best = math.inf
        for k in range(15):
            o, n = _box_box_axis(k, c, a0, a1, a2, ha, hb)
            if not o <= overlap + _TIE * scale:
                continue
            move = o + scale
            shift = _scale(n, move)
            gap, xa, xb = _box_box_separated(_sub(c, shift), a0, a1, a2, ha, hb, move - o, n)
            xa = _add(xa, shift)  # moving a back is moving b forward
            way = _sub(xa, xb)
            if _dot(way, way) < best:
                best = _dot(way, way)
                pa = xa
                pb = xb
    else:
        dist, pa, pb = _box_box_separated(c, a0, a1, a2, ha, hb, -overlap, n)
    cb = _vec(rb, 0)
    u = _vec(rb, 3)
    v = _vec(rb, 6)
    w = _vec(rb, 9)
    _put(out, 0, _from_frame(pa, cb, u, v, w))
    _put(out, 3, _from_frame(pb, cb, u, v, w))
    return dist


@njit(cache=True, nogil=True)
def _signum(x):
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


@njit(cache=True, nogil=True)
def _shape_halfspace_points(ka, ra, rh, out):
    """Witnesses of a capsule/sphere/box against a half-space: the shape's deepest point (the
    centre of the deepest edge or face when several tie) and its foot on the plane."""
    p = _vec(rh, 0)
    n = _vec(rh, 3)
    if _family(ka) == 0:
        a = _vec(ra, 0)
        b = _vec(ra, 3)
        da = _dot(_sub(a, p), n)
        db = _dot(_sub(b, p), n)
        if da < db:
            x = a
        elif db < da:
            x = b
        else:
            x = _scale(_add(a, b), 0.5)
        x = _axpy(-ra[6], n, x)
        dist = _halfspace_capsule(rh, ra)
    else:
        x = _vec(ra, 0)
        for k in range(3):
            axis = _vec(ra, 3 + 3 * k)
            x = _axpy(-ra[12 + k] * _signum(_dot(axis, n)), axis, x)
        dist = _halfspace_box(rh, ra)
    _put(out, 0, x)
    _put(out, 3, _axpy(-_dot(_sub(x, p), n), n, x))
    return dist


@njit(cache=True, nogil=True)
def closest_points(ka: int, ra, kb: int, rb, out) -> float:
    """Witness points of shapes a and b; returns their signed distance (as `pair_distance`).

    Writes out[0:3], a point on the surface of a, and out[3:6], a point on the surface of b
    (out: float64 array of length 6, world coordinates, m). Apart or touching: the closest
    points. Overlapping: the deepest points of the minimum translation, a's point inside b and
    b's point inside a. In both cases translating b by out[0:3] - out[3:6] makes the shapes
    touch, and |out[0:3] - out[3:6]| is |distance|. Two half-spaces: NaN points, +inf.
    """
    if ka == KIND_HULL or kb == KIND_HULL:
        return hull_pair_points(ka, ra, kb, rb, out)
    ra = _load(ra)
    rb = _load(rb)
    swap = _swap(ka, ra, kb, rb)
    if swap:
        ka, ra, kb, rb = kb, rb, ka, ra
    fa = _family(ka)
    fb = _family(kb)
    if fb == KIND_CYLINDER:
        dist = cylinder_pair_points(ka, ra, rb, out)
    elif fb == 0:
        dist = _capsule_capsule_points(ra, rb, out)
    elif fb == KIND_BOX:
        if fa == 0:
            dist = _capsule_box_points(ra, rb, out)
        else:
            dist, apart = box_pair_points(ra, rb, out)
            if not apart:
                dist = _box_box_points(ra, rb, out)
    elif fa != KIND_HALFSPACE:
        dist = _shape_halfspace_points(ka, ra, rb, out)
    else:
        for i in range(6):
            out[i] = math.nan
        return math.inf
    if swap:
        for i in range(3):
            out[i], out[i + 3] = out[i + 3], out[i]
    return dist


# ---------------------------------------------------------------------------------------------
# Relation of two capsule axes


@njit(cache=True, nogil=True)
def _line_distance(x, a, d, length):
    """Distance of point x to the line a + t d (|d| = length > 0)."""
    r = _cross(_sub(x, a), d)
    return math.sqrt(_dot(r, r)) / length


@njit(cache=True, nogil=True)
def relation(ka: int, ra, kb: int, rb) -> int:
    """Class of the axes of shapes a and b (segments AB, CD); codes of `Relation`.

    Precedence PLANE, HULL, BOX, CYLINDER, POINT, COLLINEAR, PARALLEL, PERPENDICULAR,
    INTERSECTING, NON_COPLANAR (the last six for pairs of capsules and spheres). POINT: a
    sphere, or an axis shorter than LENGTH_TOLERANCE. COLLINEAR: C, D within
    LENGTH_TOLERANCE of line AB and A, B within it of line CD. PARALLEL: |sin angle| <
    ANGLE_TOLERANCE. PERPENDICULAR: |cos angle| < ANGLE_TOLERANCE, coplanar or not.
    INTERSECTING: lines closer than LENGTH_TOLERANCE (coplanar), else NON_COPLANAR.
    """
    if ka == KIND_HALFSPACE or kb == KIND_HALFSPACE:
        return _PLANE
    if ka == KIND_HULL or kb == KIND_HULL:
        return _HULL
    if ka == KIND_BOX or kb == KIND_BOX:
        return _BOX
    if ka == KIND_CYLINDER or kb == KIND_CYLINDER:
        return _CYLINDER
    if ka == KIND_SPHERE or kb == KIND_SPHERE:
        return _POINT
    ra = _load(ra)
    rb = _load(rb)
    a = _vec(ra, 0)
    b = _vec(ra, 3)
    c = _vec(rb, 0)
    d = _vec(rb, 3)
    d1 = _sub(b, a)
    d2 = _sub(d, c)
    l1 = math.sqrt(_dot(d1, d1))
    l2 = math.sqrt(_dot(d2, d2))
    if l1 < LENGTH_TOLERANCE or l2 < LENGTH_TOLERANCE:
        return _POINT
    if (
        max(_line_distance(c, a, d1, l1), _line_distance(d, a, d1, l1)) < LENGTH_TOLERANCE
        and max(_line_distance(a, c, d2, l2), _line_distance(b, c, d2, l2)) < LENGTH_TOLERANCE
    ):
        return _COLLINEAR
    n = _cross(d1, d2)
    nl = math.sqrt(_dot(n, n))
    if nl < ANGLE_TOLERANCE * l1 * l2:
        return _PARALLEL
    if abs(_dot(d1, d2)) < ANGLE_TOLERANCE * l1 * l2:
        return _PERPENDICULAR
    if abs(_dot(_sub(c, a), n)) < LENGTH_TOLERANCE * nl:
        return _INTERSECTING
    return _NON_COPLANAR


__all__ = [
    "ANGLE_TOLERANCE",
    "KIND_BOX",
    "KIND_CAPSULE",
    "KIND_CYLINDER",
    "KIND_HALFSPACE",
    "KIND_HULL",
    "KIND_SPHERE",
    "LENGTH_TOLERANCE",
    "ROW_LENGTH",
    "Relation",
    "closest_points",
    "pair_distance",
    "pair_distance_below",
    "pair_distance_until",
    "relation",
]
