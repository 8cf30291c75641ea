"""Signed distances of cylinders and convex hulls: closed forms, GJK and EPA.

The shapes (rows of `layout.py`, world coordinates, metres):

    CYLINDER  the capsule row: ROUND_A:+3, ROUND_B:+3 the centres of the two end caps,
              ROUND_RADIUS the radius; a solid right circular cylinder. A == B has no axis:
              it is taken as the sphere of that centre and radius, which holds every disc of
              that centre and radius (a distance never larger than any such disc's).
    HULL      HULL_COUNT the number of vertices (a float), HULL_CENTER:+3, HULL_RADIUS a
              sphere holding them, HULL_VERTICES:+3*count the vertices; the solid is their
              convex hull. Rows are longer than the 15 entries `geometry._load` reads, so
              hull code takes the row array itself.

Sign convention as in `geometry.py`: the gap when apart, 0 touching, minus the penetration
depth when overlapping.

Method. Every shape is a core (a point, a segment, a box, a cylinder, a polytope) inflated by a
radius (capsules and spheres; 0 for the others). The signed distance of two cores is

    sd = max over unit u of  L(u),   L(u) = min over x in M of u.x,   M = core_a - core_b

(the separating-axis form; it holds apart and overlapping), and the inflated shapes' signed
distance is sd - r_a - r_b, exactly, in both cases. Every support evaluation gives one L(u), a
valid lower bound, so the value returned is always the best lower bound found: never larger
than the truth (up to rounding of the support computations, ~1e-16 of the coordinates).

- Apart: GJK. Its iterate v (a point of M) is an upper bound |v|; L(v/|v|) from the support in
  -v a lower bound. It stops when they agree to 1e-12 m or 1e-13 relative (GJK_ABS, GJK_REL),
  or when no vertex improves v (polytopes: v is then exactly the closest point, the bounds
  agree to rounding), or after GJK_MAX_ITERATIONS (the lower bound is returned). A positive
  lower bound proves the cores apart, so a tetrahedron "holding the origin" after one is a
  sliver's rounding and ends the search instead. Cylinders take 5-20 iterations (at most ~55
  on random pairs); on ~3% of them rounding stalls the search before 1e-12 m, with the bounds
  then within 5e-11 m (measured).
- Overlapping cores (or GJK inconclusive: lower bound <= 0): EPA on M, from GJK's simplex
  (blown up to a tetrahedron) grown by the supports along the axes and diagonals. Every
  support value h(n) bounds the depth from above (L(-n) = -h(n) from below); the nearest
  face's distance bounds it from below; it stops when they agree to EPA_ABS (+ EPA_REL of the
  scene), when no vertex is left (EPA_MAX_VERTICES), or when rounding breaks the polytope
  (its nearest face comes nearer): the smallest h, the upper bound, is the depth reported.
  Polytopes (boxes, hulls, segments, points) end on a face of M: exact to rounding. Cylinders
  are iterated to the tolerance (measured: bounds within 1e-11 m on random pairs). Each face
  knows its three neighbours, so adding a vertex costs the faces it removes, not a search of
  the polytope (a third of EPA's time on the covers' cylinders). A verdict needs no depth:
  `depth=False` returns at GJK's proof of overlap with an upper bound (`geometry.pair_distance_below`).
- Two boxes: GJK first (its distance when it proves them apart: faster than the closed
  form's separated branch, docs/BENCHMARKS.md); touching or overlapping boxes keep the closed form (SAT).
- Witness points: GJK's (or EPA's nearest face's) barycentric combination of the support
  points, moved by the radii. For cylinders the distance converges quadratically in the
  direction, so to GJK's 1e-13 the points are good to ~1e-7 m tangentially (their distance
  is |distance| to ~1e-12, and each lies on its surface); polytopes: exact.
- Closed forms: cylinder-half-space, hull-half-space (min over the vertices), sphere-cylinder
  (point to cylinder, signed).

Pair kernels take the pair in `geometry`'s canonical order (b the cylinder or the hull); the
hull kernels take the rows as arrays and put the pair in order themselves.
"""

import math

import numpy as np
from numba import njit, types
from numba.extending import overload

from .layout import (
    HULL_CENTER,
    HULL_COUNT,
    HULL_VERTICES,
    KIND_BOX,
    KIND_CAPSULE,
    KIND_CYLINDER,
    KIND_HALFSPACE,
    KIND_HULL,
    KIND_SPHERE,
)
from .vec3 import _add, _axpy, _cross, _dot, _load, _max_abs, _put, _scale, _sub, _vec

GJK_ABS = 1e-12  # m: GJK stops when its upper and lower bounds agree to this ...
GJK_REL = 1e-13  # ... or to this fraction of the distance
GJK_MAX_ITERATIONS = 200
EPA_ABS = 1e-12  # m: EPA stops when its bounds of the depth agree to this ...
EPA_REL = 4e-16  # ... plus this fraction of the scene's size (rounding of the vertices)
EPA_MAX_VERTICES = 256

_GJK_SEPARATED = 0  # bounds agree
_GJK_STALLED = 1  # no vertex improves v (polytopes: exact), or the iteration cap
_GJK_OVERLAP = 2  # the origin is in the simplex

# ---------------------------------------------------------------------------------------------
# 3-vectors as tuples (own copies: geometry.py imports this module)


@njit(cache=True, nogil=True)
def _norm(x):
    m = _max_abs(x)
    if not m > 0.0:
        return 0.0
    y = (x[0] / m, x[1] / m, x[2] / m)
    return m * math.sqrt(_dot(y, y))


@njit(cache=True, nogil=True)
def _unit(x):
    """(x / |x|, |x| > 0), scaled first so that tiny or huge vectors neither under- nor overflow."""
    m = _max_abs(x)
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
def _same(a, b):
    return a[0] == b[0] and a[1] == b[1] and a[2] == b[2]


# ---------------------------------------------------------------------------------------------
# Shapes as GJK sees them: (kind, s), s a 15-tuple (capsule, sphere, box, cylinder) or a hull's
# row array. `_prepare` gives a cylinder its unit axis (s[7:10]); a cylinder with A == B
# becomes a sphere (see the module docstring).


@njit(cache=True, nogil=True)
def _prepare(k, t):
    if k != KIND_CYLINDER:
        return k, t
    w, ok = _unit(_sub(_vec(t, 3), _vec(t, 0)))
    if not ok:
        return KIND_SPHERE, t
    return k, (t[0], t[1], t[2], t[3], t[4], t[5], t[6], w[0], w[1], w[2], 0.0, 0.0, 0.0, 0.0, 0.0)


def _hull_support(s, d):  # numba overload below: a hull row array, or a tuple (never a hull)
    raise NotImplementedError


@overload(_hull_support)
def _hull_support_impl(s, d):
    if isinstance(s, types.Array):

        def impl(s, d):
            best = -math.inf
            j = HULL_VERTICES
            for i in range(int(s[HULL_COUNT])):
                k = HULL_VERTICES + 3 * i
                x = s[k] * d[0] + s[k + 1] * d[1] + s[k + 2] * d[2]
                if x > best:
                    best = x
                    j = k
            return (s[j], s[j + 1], s[j + 2])

        return impl

    def impl_tuple(s, d):
        return (0.0, 0.0, 0.0)

    return impl_tuple


@njit(cache=True, nogil=True)
def _support(k, s, d):
    """A point of core k (row s) furthest along d."""
    if k == KIND_HULL:
        return _hull_support(s, d)
    if k == KIND_BOX:
        x = (s[0], s[1], s[2])
        u = (s[3], s[4], s[5])
        v = (s[6], s[7], s[8])
        w = (s[9], s[10], s[11])
        x = _axpy(s[12] if _dot(d, u) >= 0.0 else -s[12], u, x)
        x = _axpy(s[13] if _dot(d, v) >= 0.0 else -s[13], v, x)
        return _axpy(s[14] if _dot(d, w) >= 0.0 else -s[14], w, x)
    a = (s[0], s[1], s[2])
    b = (s[3], s[4], s[5])
    if k == KIND_CYLINDER:
        w = (s[7], s[8], s[9])
        dw = _dot(d, w)
        base = b if dw >= 0.0 else a
        p = _axpy(-dw, w, d)
        p = _axpy(-_dot(p, w), w, p)  # twice: exactly radial even when d is nearly axial
        pp = _dot(p, p)
        if pp > 1e-280:
            return _axpy(s[6] / math.sqrt(pp), p, base)
        if pp > 0.0:
            p, ok = _unit(p)
            return _axpy(s[6], p, base)
        return base
    return b if _dot(d, _sub(b, a)) > 0.0 else a


@njit(cache=True, nogil=True)
def _center(k, s):
    if k == KIND_HULL:
        return (s[HULL_CENTER], s[HULL_CENTER + 1], s[HULL_CENTER + 2])
    if k == KIND_BOX:
        return (s[0], s[1], s[2])
    return (0.5 * (s[0] + s[3]), 0.5 * (s[1] + s[4]), 0.5 * (s[2] + s[5]))


@njit(cache=True, nogil=True)
def _radius(k, s):
    if k == KIND_CAPSULE or k == KIND_SPHERE:
        return s[6]
    return 0.0


@njit(cache=True, nogil=True)
def _size(k, s):
    """A length of the size of the core's coordinates (for rounding tolerances)."""
    c = _center(k, s)
    if k == KIND_HULL:
        return _max_abs(c) + s[HULL_CENTER + 3]
    if k == KIND_BOX:
        return _max_abs(c) + s[12] + s[13] + s[14]
    return max(_max_abs((s[0], s[1], s[2])), _max_abs((s[3], s[4], s[5]))) + s[6]


# ---------------------------------------------------------------------------------------------
# Closest point of a simplex to the origin. Each returns (v, m, (i0, i1, i2), (l0, l1, l2)):
# the point, the number m of vertices it needs, their indices and barycentric weights.


@njit(cache=True, nogil=True)
def _closest_segment(a, b, ia, ib):
    ab = _sub(b, a)
    num = -_dot(a, ab)
    if num <= 0.0:
        return a, 1, (ia, 0, 0), (1.0, 0.0, 0.0)
    den = _dot(ab, ab)
    if num >= den:
        return b, 1, (ib, 0, 0), (1.0, 0.0, 0.0)
    t = num / den
    return _axpy(t, ab, a), 2, (ia, ib, 0), (1.0 - t, t, 0.0)


@njit(cache=True, nogil=True)
def _closest_triangle(a, b, c, ia, ib, ic):
    """Ericson's Voronoi-region walk (Real-Time Collision Detection, 5.1.5), for the origin."""
    ab = _sub(b, a)
    ac = _sub(c, a)
    d1 = -_dot(ab, a)
    d2 = -_dot(ac, a)
    if d1 <= 0.0 and d2 <= 0.0:
        return a, 1, (ia, 0, 0), (1.0, 0.0, 0.0)
    d3 = -_dot(ab, b)
    d4 = -_dot(ac, b)
    if d3 >= 0.0 and d4 <= d3:
        return b, 1, (ib, 0, 0), (1.0, 0.0, 0.0)
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        t = d1 / (d1 - d3)
        return _axpy(t, ab, a), 2, (ia, ib, 0), (1.0 - t, t, 0.0)
    d5 = -_dot(ab, c)
    d6 = -_dot(ac, c)
    if d6 >= 0.0 and d5 <= d6:
        return c, 1, (ic, 0, 0), (1.0, 0.0, 0.0)
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        t = d2 / (d2 - d6)
        return _axpy(t, ac, a), 2, (ia, ic, 0), (1.0 - t, t, 0.0)
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and d4 - d3 >= 0.0 and d5 - d6 >= 0.0:
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return _axpy(t, _sub(c, b), b), 2, (ib, ic, 0), (1.0 - t, t, 0.0)
    den = va + vb + vc
    if not den > 0.0:  # degenerate triangle: its best edge
        p, m, idx, lam = _closest_segment(a, b, ia, ib)
        q, m2, idx2, lam2 = _closest_segment(a, c, ia, ic)
        if _dot(q, q) < _dot(p, p):
            p, m, idx, lam = q, m2, idx2, lam2
        q, m2, idx2, lam2 = _closest_segment(b, c, ib, ic)
        if _dot(q, q) < _dot(p, p):
            p, m, idx, lam = q, m2, idx2, lam2
        return p, m, idx, lam
    n = _cross(ab, ac)
    nn = _dot(n, n)
    # The foot from the normal: accurate even when the origin is close compared with the
    # vertices; its weights from the areas it cuts (better than vb, vc on slivers).
    p = _scale(n, _dot(n, a) / nn)
    la = _dot(n, _cross(_sub(b, p), _sub(c, p))) / nn
    lb = _dot(n, _cross(_sub(c, p), _sub(a, p))) / nn
    return p, 3, (ia, ib, ic), (la, lb, 1.0 - la - lb)


@njit(cache=True, nogil=True)
def _outside(x, y, z, o):
    """Is the origin strictly on the other side of plane xyz than o (or the tetrahedron flat)?"""
    n = _cross(_sub(y, x), _sub(z, x))
    so = _dot(n, _sub(o, x))
    sp = -_dot(n, x)
    return so == 0.0 or sp * so < 0.0


@njit(cache=True, nogil=True)
def _closest_tetrahedron(a, b, c, d):
    best = math.inf
    p = (0.0, 0.0, 0.0)
    m = 4
    idx = (0, 1, 2)
    lam = (0.0, 0.0, 0.0)
    if _outside(a, b, c, d):
        q, m2, i2, l2 = _closest_triangle(a, b, c, 0, 1, 2)
        if _dot(q, q) < best:
            best, p, m, idx, lam = _dot(q, q), q, m2, i2, l2
    if _outside(a, c, d, b):
        q, m2, i2, l2 = _closest_triangle(a, c, d, 0, 2, 3)
        if _dot(q, q) < best:
            best, p, m, idx, lam = _dot(q, q), q, m2, i2, l2
    if _outside(a, d, b, c):
        q, m2, i2, l2 = _closest_triangle(a, d, b, 0, 3, 1)
        if _dot(q, q) < best:
            best, p, m, idx, lam = _dot(q, q), q, m2, i2, l2
    if _outside(b, d, c, a):
        q, m2, i2, l2 = _closest_triangle(b, d, c, 1, 3, 2)
        if _dot(q, q) < best:
            best, p, m, idx, lam = _dot(q, q), q, m2, i2, l2
    return p, m, idx, lam


@njit(cache=True, nogil=True)
def _pick(i, x0, x1, x2, x3):
    if i == 0:
        return x0
    if i == 1:
        return x1
    if i == 2:
        return x2
    return x3


@njit(cache=True, nogil=True)
def _closest_simplex(n, w0, w1, w2, w3):
    if n == 1:
        return w0, 1, (0, 0, 0), (1.0, 0.0, 0.0)
    if n == 2:
        return _closest_segment(w0, w1, 0, 1)
    if n == 3:
        return _closest_triangle(w0, w1, w2, 0, 1, 2)
    return _closest_tetrahedron(w0, w1, w2, w3)


# ---------------------------------------------------------------------------------------------
# GJK


@njit(cache=True, nogil=True)
def _gjk(ka, sa, kb, sb, stop):
    """GJK on M = core_a - core_b, until its lower bound reaches `stop` (m; inf: to the
    tolerance): then the cores are proven at least `stop` apart and the bound is returned.

    Returns (status, lb, n, W, A, B, lam, iterations): the best lower bound lb of the signed
    distance of the cores (valid whatever the status), the final simplex (n vertices W[i] =
    A[i] - B[i], A on a, B on b) and the barycentric weights lam of its closest point (status
    `_GJK_SEPARATED` or `_GJK_STALLED`; with `_GJK_OVERLAP` the simplex holds the origin).
    """
    z = (0.0, 0.0, 0.0)
    v = _sub(_center(ka, sa), _center(kb, sb))
    if not _dot(v, v) > 0.0:
        v = (1.0, 0.0, 0.0)
    n = 0
    w0 = w1 = w2 = w3 = z
    a0 = a1 = a2 = a3 = z
    b0 = b1 = b2 = b3 = z
    lam = (1.0, 0.0, 0.0)
    lb = -math.inf
    status = _GJK_STALLED
    it = 0
    while it < GJK_MAX_ITERATIONS:
        it += 1
        vv = _dot(v, v)
        nv = math.sqrt(vv)
        pa = _support(ka, sa, (-v[0], -v[1], -v[2]))
        pb = _support(kb, sb, v)
        w = _sub(pa, pb)
        bound = _dot(v, w) / nv
        if bound > lb:
            lb = bound
            if lb >= stop:  # proven at least `stop` apart: the caller needs no more
                status = _GJK_SEPARATED
                break
        if n > 0:
            if nv - lb <= max(GJK_ABS, GJK_REL * nv):
                status = _GJK_SEPARATED
                break
            if _same(w, w0) or (n > 1 and _same(w, w1)) or (n > 2 and _same(w, w2)):
                break
        if n == 0:
            w0, a0, b0 = w, pa, pb
        elif n == 1:
            w1, a1, b1 = w, pa, pb
        elif n == 2:
            w2, a2, b2 = w, pa, pb
        else:
            w3, a3, b3 = w, pa, pb
        n1 = n + 1
        p, m, idx, lam1 = _closest_simplex(n1, w0, w1, w2, w3)
        if m == 4:
            if lb > 0.0:  # a plane separates: a sliver's rounding, not the origin enclosed
                break
            n = 4
            status = _GJK_OVERLAP
            break
        pp = _dot(p, p)
        if n > 0 and not pp < vv:  # no progress: keep the previous simplex
            break
        i0, i1, i2 = idx
        w0, w1, w2 = _pick(i0, w0, w1, w2, w3), _pick(i1, w0, w1, w2, w3), _pick(i2, w0, w1, w2, w3)
        a0, a1, a2 = _pick(i0, a0, a1, a2, a3), _pick(i1, a0, a1, a2, a3), _pick(i2, a0, a1, a2, a3)
        b0, b1, b2 = _pick(i0, b0, b1, b2, b3), _pick(i1, b0, b1, b2, b3), _pick(i2, b0, b1, b2, b3)
        n = m
        lam = lam1
        v = p
        if pp == 0.0:
            status = _GJK_OVERLAP
            break
    return status, lb, n, (w0, w1, w2, w3), (a0, a1, a2, a3), (b0, b1, b2, b3), lam, it


# ---------------------------------------------------------------------------------------------
# EPA (the penetration path: small fixed arrays)


@njit(cache=True, nogil=True)
def _face(vw, fv, fn, fd, f, i, j, k):
    """Store face f = (i, j, k) (counter-clockwise seen from outside) with its unit normal and
    its plane's distance from the origin; a face without a normal gets distance +inf."""
    x = (vw[i, 0], vw[i, 1], vw[i, 2])
    y = (vw[j, 0], vw[j, 1], vw[j, 2])
    zz = (vw[k, 0], vw[k, 1], vw[k, 2])
    nrm, ok = _unit(_cross(_sub(y, x), _sub(zz, x)))
    fv[f, 0] = i
    fv[f, 1] = j
    fv[f, 2] = k
    fn[f, 0] = nrm[0]
    fn[f, 1] = nrm[1]
    fn[f, 2] = nrm[2]
    if ok:
        # the mean of the three vertices' offsets: symmetric in them
        fd[f] = (_dot(nrm, x) + _dot(nrm, y) + _dot(nrm, zz)) / 3.0
    else:
        fd[f] = math.inf


@njit(cache=True, nogil=True)
def _link(adj, f, e, g, eg):
    """Faces f and g meet at edge e of f and edge eg of g."""
    adj[f, e] = g
    adj[f, 3 + e] = eg
    adj[g, eg] = f
    adj[g, 3 + eg] = e


@njit(cache=True, nogil=True)
def _insert(vw, va, vb, fv, fn, fd, adj, alive, visible, mark, edges, first, stamp, nfaces, nverts, seed, w, pa, pb, see):
    """Add vertex w (= pa - pb) to the polytope: remove the faces that see it, connected to face
    seed (which does), and join the horizon to it. Returns (done, faces, vertices).

    `adj[f, e]` is the face across edge e of face f (edge e runs from fv[f, e] to fv[f, e + 1]),
    `adj[f, 3 + e]` that edge's index in it: the walk over the visible faces and the horizon
    costs what they hold, not the polytope's size."""
    # the faces that see w, connected to the nearest one (flood fill), and the edges where
    # they meet faces that do not (the horizon); coplanar faces (within rounding) do not see it
    visible[0] = seed
    mark[seed] = stamp
    nvis = 1
    nedges = 0
    q = 0
    while q < nvis:
        f = visible[q]
        q += 1
        for e in range(3):
            g = adj[f, e]
            if mark[g] == stamp:
                continue
            x = fv[g, 0]
            if fn[g, 0] * (w[0] - vw[x, 0]) + fn[g, 1] * (w[1] - vw[x, 1]) + fn[g, 2] * (w[2] - vw[x, 2]) > see:
                mark[g] = stamp
                visible[nvis] = g
                nvis += 1
                continue
            edges[nedges, 0] = fv[f, e]
            edges[nedges, 1] = fv[f, (e + 1) % 3]
            edges[nedges, 2] = g
            edges[nedges, 3] = adj[f, 3 + e]
            nedges += 1
    if nfaces + nedges - nvis > fv.shape[0]:
        return False, nfaces, nverts
    # The horizon must be one loop round the visible region: every vertex starts one edge and
    # ends one. Rounding near convergence can break that (a visible region with a hole): stop.
    for e in range(nedges):
        if first[edges[e, 0], 1] == stamp:
            return False, nfaces, nverts
        first[edges[e, 0], 1] = stamp
    for e in range(nedges):
        if first[edges[e, 1], 1] != stamp:
            return False, nfaces, nverts
    for c in range(3):
        vw[nverts, c] = w[c]
        va[nverts, c] = pa[c]
        vb[nverts, c] = pb[c]
    for s in range(nvis):
        alive[visible[s]] = False
    for e in range(nedges):
        if e < nvis:
            f = visible[e]
        else:
            f = nfaces
            nfaces += 1
        _face(vw, fv, fn, fd, f, edges[e, 0], edges[e, 1], nverts)
        alive[f] = True
        _link(adj, f, 0, edges[e, 2], edges[e, 3])
        first[edges[e, 0], 0] = f
    for e in range(nedges):  # face (i, j, w) meets the new face that starts at j along (j, w)
        f = first[edges[e, 0], 0]
        _link(adj, f, 1, first[edges[e, 1], 0], 2)
    nverts += 1
    return True, nfaces, nverts


@njit(cache=True, nogil=True)
def _epa(ka, sa, kb, sb, n, W, A, B):
    """Penetration depth of the cores (M = core_a - core_b holding the origin), from GJK's
    simplex. Returns (hi, lo, normal, pa, pb): hi, the smallest support value h(normal) met (an
    upper bound of the depth, so -hi is a lower bound of the signed distance, whatever happens
    here), lo the nearest face's distance (a lower bound when the origin is inside), and points
    pa on core a, pb on core b with pa - pb ~ lo * normal (the deepest points)."""
    nv_cap = EPA_MAX_VERTICES
    nf_cap = 2 * EPA_MAX_VERTICES + 8
    vw = np.empty((nv_cap, 3))
    va = np.empty((nv_cap, 3))
    vb = np.empty((nv_cap, 3))
    fv = np.empty((nf_cap, 3), np.int64)
    fn = np.empty((nf_cap, 3))
    fd = np.empty(nf_cap)
    alive = np.zeros(nf_cap, np.bool_)
    visible = np.empty(nf_cap, np.int64)
    mark = np.zeros(nf_cap, np.int64)
    stamp = 0
    edges = np.empty((3 * nf_cap, 4), np.int64)
    adj = np.full((nf_cap, 6), -1, np.int64)
    first = np.zeros((nv_cap + 1, 2), np.int64)  # per vertex: the new face it starts, its stamp
    scale = _size(ka, sa) + _size(kb, sb)
    tol = EPA_ABS + EPA_REL * scale
    see = 1e-15 * scale  # a vertex this close to a face's plane does not see it
    for i in range(n):
        w = W[i]
        a = A[i]
        b = B[i]
        for c in range(3):
            vw[i, c] = w[c]
            va[i, c] = a[c]
            vb[i, c] = b[c]
    hi = math.inf
    hn = (1.0, 0.0, 0.0)
    ha = A[0]
    hb = B[0]
    # --- blow the simplex up to a tetrahedron
    count = n
    tiny = 1e-14 * scale
    axis = (1.0, 0.0, 0.0)
    while count < 4:
        w0 = (vw[0, 0], vw[0, 1], vw[0, 2])
        found = False
        for trial in range(6):
            if count == 1:
                e = trial // 2
                d = (1.0 if e == 0 else 0.0, 1.0 if e == 1 else 0.0, 1.0 if e == 2 else 0.0)
            elif count == 2:
                axis, _ = _unit(_sub((vw[1, 0], vw[1, 1], vw[1, 2]), w0))
                p = _any_perpendicular(axis)
                q = _cross(axis, p)
                c60 = 0.5
                s60 = 0.8660254037844386
                e = trial // 2
                if e == 0:
                    d = p
                elif e == 1:
                    d = _axpy(s60, q, _scale(p, -c60))
                else:
                    d = _axpy(-s60, q, _scale(p, -c60))
            else:
                d, _ = _unit(_cross(_sub((vw[1, 0], vw[1, 1], vw[1, 2]), w0), _sub((vw[2, 0], vw[2, 1], vw[2, 2]), w0)))
                if trial >= 2:
                    break
            if trial % 2 == 1:
                d = (-d[0], -d[1], -d[2])
            pa = _support(ka, sa, d)
            pb = _support(kb, sb, (-d[0], -d[1], -d[2]))
            w = _sub(pa, pb)
            h = _dot(d, w)
            if h < hi:
                hi, hn, ha, hb = h, d, pa, pb
            # distance of w from the affine hull of the simplex
            r = _sub(w, w0)
            if count == 2:
                r = _axpy(-_dot(r, axis), axis, r)
            elif count == 3:
                r = _scale(d, _dot(r, d))
            if _max_abs(r) > tiny:
                for c in range(3):
                    vw[count, c] = w[c]
                    va[count, c] = pa[c]
                    vb[count, c] = pb[c]
                count += 1
                found = True
                break
        if not found:  # M is flat (or a segment, a point) around the origin: depth ~ 0
            return hi, hi, hn, ha, hb
    # --- the tetrahedron's faces, counter-clockwise from outside
    g = (
        0.25 * (vw[0, 0] + vw[1, 0] + vw[2, 0] + vw[3, 0]),
        0.25 * (vw[0, 1] + vw[1, 1] + vw[2, 1] + vw[3, 1]),
        0.25 * (vw[0, 2] + vw[1, 2] + vw[2, 2] + vw[3, 2]),
    )
    nfaces = 0
    for f in range(4):
        i, j, k = (0, 1, 2) if f == 0 else ((0, 3, 1) if f == 1 else ((0, 2, 3) if f == 2 else (1, 3, 2)))
        x = (vw[i, 0], vw[i, 1], vw[i, 2])
        nrm = _cross(_sub((vw[j, 0], vw[j, 1], vw[j, 2]), x), _sub((vw[k, 0], vw[k, 1], vw[k, 2]), x))
        if _dot(nrm, _sub(x, g)) < 0.0:
            j, k = k, j
        _face(vw, fv, fn, fd, f, i, j, k)
        alive[f] = True
        nfaces += 1
    for f in range(4):  # each face of a tetrahedron meets each other one at one edge
        for e in range(3):
            for g in range(4):
                for eg in range(3):
                    if g != f and fv[g, eg] == fv[f, (e + 1) % 3] and fv[g, (eg + 1) % 3] == fv[f, e]:
                        adj[f, e] = g
                        adj[f, 3 + e] = eg
            if adj[f, e] < 0:  # not a closed tetrahedron (rounding of a flat one): its bounds so far
                return hi, hi, hn, ha, hb
    nverts = 4
    # GJK's last tetrahedron can be a sliver: grow it first by the supports along the axes and
    # the diagonals, so that the polytope EPA refines is well shaped
    for t in range(14):
        if t < 6:
            e = t // 2
            d = (1.0 if e == 0 else 0.0, 1.0 if e == 1 else 0.0, 1.0 if e == 2 else 0.0)
        else:
            u = 0.5773502691896258
            d = (u if (t - 6) & 1 else -u, u if (t - 6) & 2 else -u, u if (t - 6) & 4 else -u)
        if t < 6 and t % 2 == 1:
            d = (-d[0], -d[1], -d[2])
        pa = _support(ka, sa, d)
        pb = _support(kb, sb, (-d[0], -d[1], -d[2]))
        w = _sub(pa, pb)
        h = _dot(d, w)
        if h < hi:
            hi, hn, ha, hb = h, d, pa, pb
        seed = -1
        far = see
        for f in range(nfaces):
            if alive[f]:
                x = fv[f, 0]
                above = fn[f, 0] * (w[0] - vw[x, 0]) + fn[f, 1] * (w[1] - vw[x, 1]) + fn[f, 2] * (w[2] - vw[x, 2])
                if above > far:
                    far = above
                    seed = f
        if seed >= 0:
            stamp += 1
            ok, nfaces, nverts = _insert(
                vw, va, vb, fv, fn, fd, adj, alive, visible, mark, edges, first, stamp, nfaces, nverts, seed, w, pa, pb, see
            )
            if not ok:
                break
    best = 0
    lo = -math.inf
    lo_best = -math.inf
    while True:
        best = -1
        lo = math.inf
        for f in range(nfaces):
            if alive[f] and fd[f] < lo:
                lo = fd[f]
                best = f
        if best < 0:
            break
        # The nearest face's distance never falls as the polytope grows; when it does, rounding
        # has broken the polytope (slivers near convergence): stop with the bounds so far.
        if lo < lo_best - tol:
            lo = lo_best
            break
        lo_best = max(lo_best, lo)
        d = (fn[best, 0], fn[best, 1], fn[best, 2])
        pa = _support(ka, sa, d)
        pb = _support(kb, sb, (-d[0], -d[1], -d[2]))
        w = _sub(pa, pb)
        h = _dot(d, w)
        if h < hi:
            hi, hn, ha, hb = h, d, pa, pb
        if hi - lo <= tol or nverts >= nv_cap:
            break
        stamp += 1
        ok, nfaces, nverts = _insert(
            vw, va, vb, fv, fn, fd, adj, alive, visible, mark, edges, first, stamp, nfaces, nverts, best, w, pa, pb, see
        )
        if not ok:
            break
    # witnesses: the foot of the origin on the nearest face, in its barycentric coordinates;
    # faces coplanar with it (within the tolerance) compete, the one holding the foot wins
    if best < 0 or not lo < math.inf:
        return hi, hi, hn, ha, hb
    residual = math.inf
    pa = ha
    pb = hb
    for f in range(nfaces):
        if not (alive[f] and fd[f] <= lo + tol):
            continue
        i = fv[f, 0]
        j = fv[f, 1]
        k = fv[f, 2]
        s0 = fd[f] * fn[f, 0]
        s1 = fd[f] * fn[f, 1]
        s2 = fd[f] * fn[f, 2]
        x = (vw[i, 0] - s0, vw[i, 1] - s1, vw[i, 2] - s2)
        y = (vw[j, 0] - s0, vw[j, 1] - s1, vw[j, 2] - s2)
        zz = (vw[k, 0] - s0, vw[k, 1] - s1, vw[k, 2] - s2)
        p, m, idx, lam = _closest_triangle(x, y, zz, i, j, k)
        if _dot(p, p) < residual:
            residual = _dot(p, p)
            best = f
            qa = (0.0, 0.0, 0.0)
            qb = (0.0, 0.0, 0.0)
            for t in range(m):
                q = idx[t]
                qa = _axpy(lam[t], (va[q, 0], va[q, 1], va[q, 2]), qa)
                qb = _axpy(lam[t], (vb[q, 0], vb[q, 1], vb[q, 2]), qb)
            pa = qa
            pb = qb
    return hi, lo, (fn[best, 0], fn[best, 1], fn[best, 2]), pa, pb


# ---------------------------------------------------------------------------------------------
# Any two cores


@njit(cache=True, nogil=True, inline="always")
def _apart(status, lb):
    """Has GJK proven the cores apart (a positive lower bound, the origin not enclosed)?"""
    return lb > 0.0 and status != _GJK_OVERLAP


@njit(cache=True, nogil=True, inline="always")
def _witnesses(n, A, B, lam):
    """The closest points of the cores, on a and on b: GJK's barycentric combination of its
    simplex's support points."""
    pa = (0.0, 0.0, 0.0)
    pb = (0.0, 0.0, 0.0)
    for t in range(n):
        pa = _axpy(lam[t], A[t], pa)
        pb = _axpy(lam[t], B[t], pb)
    return pa, pb


@njit(cache=True, nogil=True)
def _convex_distance(ka, sa, kb, sb, until, depth):
    """Signed distance of two prepared shapes (GJK, then EPA when the cores overlap); when it
    is at least `until` (m), a lower bound of it that is at least `until` (inf: exact). Without
    `depth`, cores that GJK finds overlapping give -r (minus the radii's sum), an upper bound of
    the distance, at once when it is below `until`: the pair is proven below it, without EPA."""
    r = _radius(ka, sa) + _radius(kb, sb)
    status, lb, n, W, A, B, lam, it = _gjk(ka, sa, kb, sb, until + r)
    if _apart(status, lb) or lb >= until + r:
        # GJK's bound is a lower bound of the cores' signed distance, overlapping or not; it
        # stopped at `until` + r, possibly <= 0, before any simplex enclosing the origin: EPA
        # would start from a partial simplex. lb - r is then the lower bound asked for.
        return lb - r
    if not depth and status == _GJK_OVERLAP and -r < until:
        return -r
    hi, lo, nrm, pa, pb = _epa(ka, sa, kb, sb, n, W, A, B)
    return max(lb, -hi) - r


@njit(cache=True, nogil=True)
def box_pair_bound(ra, rb, until):
    """GJK on two boxes (rows as tuples): (d, proven). proven: the boxes are apart and d is
    their distance (m; exact to GJK's tolerance, 1e-12 m: polytopes end on the closest point)
    or, when at least `until`, a lower bound of it that is at least `until`. Otherwise they
    may touch or overlap and d means nothing: the caller takes the closed form (SAT), which is
    exact for penetrations. GJK is faster than the closed form's separated branch on the box
    pairs of real robots (docs/BENCHMARKS.md; and stops at `until` after one or two supports
    when far)."""
    status, lb, n, W, A, B, lam, it = _gjk(KIND_BOX, ra, KIND_BOX, rb, until)
    return lb, _apart(status, lb)


@njit(cache=True, nogil=True)
def box_pair_points(ra, rb, out):
    """`box_pair_bound` (to the tolerance) with witness points (out[0:3] on a, out[3:6] on b)
    when proven apart: the same distance, bit for bit."""
    status, lb, n, W, A, B, lam, it = _gjk(KIND_BOX, ra, KIND_BOX, rb, math.inf)
    if not _apart(status, lb):
        return lb, False
    pa, pb = _witnesses(n, A, B, lam)
    _put(out, 0, pa)
    _put(out, 3, pb)
    return lb, True


@njit(cache=True, nogil=True)
def _convex_points(ka, sa, kb, sb, out):
    """`_convex_distance` with witness points (out[0:3] on a, out[3:6] on b)."""
    ra = _radius(ka, sa)
    rb = _radius(kb, sb)
    status, lb, n, W, A, B, lam, it = _gjk(ka, sa, kb, sb, math.inf)
    if _apart(status, lb):
        pa, pb = _witnesses(n, A, B, lam)
        u, ok = _unit(_sub(pa, pb))
        _put(out, 0, _axpy(-ra, u, pa))
        _put(out, 3, _axpy(rb, u, pb))
        return lb - ra - rb
    hi, lo, nrm, pa, pb = _epa(ka, sa, kb, sb, n, W, A, B)
    _put(out, 0, _axpy(ra, nrm, pa))
    _put(out, 3, _axpy(-rb, nrm, pb))
    return max(lb, -hi) - ra - rb


# ---------------------------------------------------------------------------------------------
# Closed forms


@njit(cache=True, nogil=True)
def _cylinder_frame(t):
    """Centre, unit axis, half length of cylinder row t (ok False: A == B, no axis)."""
    a = _vec(t, 0)
    b = _vec(t, 3)
    e = _sub(b, a)
    w, ok = _unit(e)
    return _scale(_add(a, b), 0.5), w, 0.5 * _norm(e), ok


@njit(cache=True, nogil=True)
def _point_cylinder(p, t):
    """Signed distance of point p to cylinder t, its closest boundary point q and the outward
    normal there (q = p - d * normal)."""
    c, w, hl, ok = _cylinder_frame(t)
    r = t[6]
    x = _sub(p, c)
    if not ok:  # a sphere
        nrm, ok2 = _unit(x)
        if not ok2:
            nrm = (0.0, 0.0, 1.0)
        return _norm(x) - r, _axpy(r, nrm, c), nrm
    z = _dot(x, w)
    rho = _norm(_cross(x, w))
    e, ok2 = _unit(_axpy(-z, w, x))
    if not ok2:
        e = _any_perpendicular(w)
    sz = 1.0 if z >= 0.0 else -1.0
    dz = abs(z) - hl
    dr = rho - r
    axial = _scale(w, sz)
    if dz > 0.0 and dr > 0.0:
        q = _axpy(r, e, _axpy(sz * hl, w, c))
        d = math.sqrt(dz * dz + dr * dr)
        nrm, ok3 = _unit(_sub(p, q))
        if not ok3:
            nrm = e
        return d, q, nrm
    if dz > dr:  # the cap plane is nearer (or the point is beyond it)
        return dz, _axpy(sz * hl - z, w, p), axial
    return dr, _axpy(r, e, _axpy(z, w, c)), e


@njit(cache=True, nogil=True)
def _sphere_cylinder(ts, tc):
    d, q, nrm = _point_cylinder(_vec(ts, 0), tc)
    return d - ts[6]


@njit(cache=True, nogil=True)
def _halfspace_cylinder(th, tc):
    p = _vec(th, 0)
    n = _vec(th, 3)
    c, w, hl, ok = _cylinder_frame(tc)
    if not ok:
        return _dot(_sub(c, p), n) - tc[6]
    return min(_dot(_sub(_vec(tc, 0), p), n), _dot(_sub(_vec(tc, 3), p), n)) - tc[6] * _norm(_cross(n, w))


@njit(cache=True, nogil=True)
def _halfspace_cylinder_points(th, tc, out):
    p = _vec(th, 0)
    n = _vec(th, 3)
    c, w, hl, ok = _cylinder_frame(tc)
    if not ok:
        x = _axpy(-tc[6], n, c)
    else:
        a = _vec(tc, 0)
        b = _vec(tc, 3)
        da = _dot(_sub(a, p), n)
        db = _dot(_sub(b, p), n)
        x = a if da < db else (b if db < da else c)
        radial, ok2 = _unit(_axpy(-_dot(n, w), w, n))
        if ok2:  # the lowest point of the rim (a cap flat on the plane: its centre)
            x = _axpy(-tc[6], radial, x)
    _put(out, 3, x)
    _put(out, 0, _axpy(-_dot(_sub(x, p), n), n, x))
    return _halfspace_cylinder(th, tc)


@njit(cache=True, nogil=True)
def _sphere_cylinder_points(ts, tc, out):
    p = _vec(ts, 0)
    d, q, nrm = _point_cylinder(p, tc)
    _put(out, 0, _axpy(-ts[6], nrm, p))
    _put(out, 3, q)
    return d - ts[6]


@njit(cache=True, nogil=True)
def _halfspace_hull(rh, rv):
    p = _vec(rh, 0)
    n = _vec(rh, 3)
    best = math.inf
    for i in range(int(rv[HULL_COUNT])):
        best = min(best, _dot(_sub(_vec(rv, HULL_VERTICES + 3 * i), p), n))
    return best


@njit(cache=True, nogil=True)
def _halfspace_hull_points(rh, rv, out):
    """Witnesses: the mean of the deepest vertices (a face or edge flat on the plane: a point of
    it) and its foot on the plane."""
    p = _vec(rh, 0)
    n = _vec(rh, 3)
    best = _halfspace_hull(rh, rv)
    x = (0.0, 0.0, 0.0)
    k = 0
    for i in range(int(rv[HULL_COUNT])):
        y = _vec(rv, HULL_VERTICES + 3 * i)
        if _dot(_sub(y, p), n) == best:
            x = _add(x, y)
            k += 1
    x = _scale(x, 1.0 / max(k, 1))
    _put(out, 3, x)
    _put(out, 0, _axpy(-_dot(_sub(x, p), n), n, x))
    return best


# ---------------------------------------------------------------------------------------------
# Pair kernels (canonical order: see geometry._swap)


@njit(cache=True, nogil=True)
def _is_point(k, t):
    return (k == KIND_SPHERE or k == KIND_CAPSULE) and t[0] == t[3] and t[1] == t[4] and t[2] == t[5]


@njit(cache=True, nogil=True)
def cylinder_pair_distance(ka, ta, tb, until, depth):
    """Signed distance of shape a (capsule, sphere, box, half-space or cylinder; row tuple ta)
    to cylinder tb (row tuple); when it is at least `until` (m), possibly only a lower bound of
    it that is at least `until` (inf: always exact); without `depth`, overlapping solids may
    give an upper bound <= 0 instead of minus the depth (`_convex_distance`)."""
    kb, sb = _prepare(KIND_CYLINDER, tb)
    if ka == KIND_HALFSPACE:
        return _halfspace_cylinder(ta, tb)
    ka, sa = _prepare(ka, ta)
    if _is_point(ka, sa):
        return _sphere_cylinder(sa, tb)
    if kb == KIND_SPHERE and ka == KIND_CYLINDER:  # b degenerate: a sphere against cylinder a
        return _sphere_cylinder(tb, sa)
    return _convex_distance(ka, sa, kb, sb, until, depth)


@njit(cache=True, nogil=True)
def cylinder_pair_points(ka, ta, tb, out):
    """`cylinder_pair_distance` with witness points (out[0:3] on a, out[3:6] on b)."""
    kb, sb = _prepare(KIND_CYLINDER, tb)
    if ka == KIND_HALFSPACE:
        return _halfspace_cylinder_points(ta, tb, out)
    ka, sa = _prepare(ka, ta)
    if _is_point(ka, sa):
        return _sphere_cylinder_points(sa, tb, out)
    if kb == KIND_SPHERE and ka == KIND_CYLINDER:
        d = _sphere_cylinder_points(tb, sa, out)
        for i in range(3):
            out[i], out[i + 3] = out[i + 3], out[i]
        return d
    return _convex_points(ka, sa, kb, sb, out)


@njit(cache=True, nogil=True)
def hull_swap(ka, ra, kb, rb):
    """True when (b, a) is the canonical order of a pair with a hull: the hull second; two
    hulls by their rows (every entry)."""
    if ka != KIND_HULL:
        return False
    if kb != KIND_HULL:
        return True
    n = min(ra.shape[0], rb.shape[0])
    for i in range(n):
        if ra[i] != rb[i]:
            return rb[i] < ra[i]
    return False


@njit(cache=True, nogil=True)
def _hull_pair(ka, ra, rb, until, depth):
    """Signed distance of shape a (row array) to hull rb (a is not a hull unless ka says so)."""
    if ka == KIND_HULL:
        return _convex_distance(KIND_HULL, ra, KIND_HULL, rb, until, depth)
    if ka == KIND_HALFSPACE:
        return _halfspace_hull(ra, rb)
    k, t = _prepare(ka, _load(ra))
    return _convex_distance(k, t, KIND_HULL, rb, until, depth)


@njit(cache=True, nogil=True)
def hull_pair_distance(ka, ra, kb, rb, until, depth):
    """Signed distance of two shapes, one of them a hull (rows as arrays, any order); when it
    is at least `until` (m), possibly only a lower bound of it that is at least `until`;
    `depth` as in `cylinder_pair_distance`."""
    if hull_swap(ka, ra, kb, rb):
        return _hull_pair(kb, rb, ra, until, depth)
    return _hull_pair(ka, ra, rb, until, depth)


@njit(cache=True, nogil=True)
def _hull_pair_points(ka, ra, rb, out):
    if ka == KIND_HULL:
        return _convex_points(KIND_HULL, ra, KIND_HULL, rb, out)
    if ka == KIND_HALFSPACE:
        return _halfspace_hull_points(ra, rb, out)
    k, t = _prepare(ka, _load(ra))
    return _convex_points(k, t, KIND_HULL, rb, out)


@njit(cache=True, nogil=True)
def hull_pair_points(ka, ra, kb, rb, out):
    """`hull_pair_distance` with witness points (out[0:3] on a, out[3:6] on b)."""
    if hull_swap(ka, ra, kb, rb):
        d = _hull_pair_points(kb, rb, ra, out)
        for i in range(3):
            out[i], out[i + 3] = out[i + 3], out[i]
        return d
    return _hull_pair_points(ka, ra, rb, out)


__all__ = [
    "EPA_ABS",
    "EPA_MAX_VERTICES",
    "EPA_REL",
    "GJK_ABS",
    "GJK_MAX_ITERATIONS",
    "GJK_REL",
    "box_pair_bound",
    "box_pair_points",
    "cylinder_pair_distance",
    "cylinder_pair_points",
    "hull_pair_distance",
    "hull_pair_points",
    "hull_swap",
]
