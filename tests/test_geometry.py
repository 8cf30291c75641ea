"""planner.geometry: exact signed distances, witness points and axis relations.

Oracles: coal 3 (an independent GJK/EPA and closed-form implementation) with tight solver
settings, exact rational arithmetic (fractions.Fraction) for segment-segment and
segment-box distances, and a brute-force convex-hull oracle for box pairs.
"""

import itertools
import math
from fractions import Fraction

import coal
import numpy as np
import pytest
from beatguard._core.geometry import (
    KIND_BOX,
    KIND_CAPSULE,
    KIND_HALFSPACE,
    KIND_SPHERE,
    ROW_LENGTH,
    Relation,
    closest_points,
    pair_distance,
    relation,
)
from hypothesis import given, settings
from hypothesis import strategies as st

CAP, SPH, BOX, HALF = KIND_CAPSULE, KIND_SPHERE, KIND_BOX, KIND_HALFSPACE
TOL = 1e-9  # m: agreement with coal
EXACT_TOL = 1e-12  # m: agreement with the exact oracles (unit-size scenes)

# ---------------------------------------------------------------------------------------------
# Rows


def capsule(a, b, r):
    row = np.zeros(ROW_LENGTH)
    row[0:3] = a
    row[3:6] = b
    row[6] = r
    return row


def sphere(c, r):
    return capsule(c, c, r)


def box(c, rot, h):
    row = np.zeros(ROW_LENGTH)
    row[0:3] = c
    row[3:6] = rot[:, 0]
    row[6:9] = rot[:, 1]
    row[9:12] = rot[:, 2]
    row[12:15] = h
    return row


def halfspace(p, n):
    row = np.zeros(ROW_LENGTH)
    n = np.asarray(n, dtype=float)
    row[0:3] = p
    row[3:6] = n / np.linalg.norm(n)
    return row


def quat_rot(q):
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def random_rot(rng):
    return quat_rot(rng.normal(size=4))


def rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def transformed(kind, row, rot, shift):
    """Row of the same shape moved by x -> rot x + shift."""
    out = row.copy()
    if kind in (CAP, SPH):
        out[0:3] = rot @ row[0:3] + shift
        out[3:6] = rot @ row[3:6] + shift
    elif kind == BOX:
        out[0:3] = rot @ row[0:3] + shift
        for k in range(3):
            out[3 + 3 * k : 6 + 3 * k] = rot @ row[3 + 3 * k : 6 + 3 * k]
    else:
        out[0:3] = rot @ row[0:3] + shift
        out[3:6] = rot @ row[3:6]
    return out


def translated(kind, row, shift):
    return transformed(kind, row, np.eye(3), np.asarray(shift))


def half_extent_sum(kind, row):
    return float(np.sum(row[12:15])) if kind == BOX else 0.0


# ---------------------------------------------------------------------------------------------
# coal
#
# Capsules are along their local z, centred; a zero-length capsule is given to coal as a sphere.
# Measured (coal 3.0.3, boxes exact after the warm-up below; errors against our values, which
# the exact oracles further down confirm):
# - default request (gjk_tolerance 1e-6, epa_tolerance 1e-6): random separated box-box pairs
#   off by up to 1.5e-6 m; capsule/box pairs with nearly parallel edges (1e-3 .. 1e-9 rad) by
#   up to 1.2e-6 m apart and 5e-7 m overlapping;
# - gjk_tolerance 1e-9: 1.4e-9 m; 1e-12: 2.8e-10 m (the Nesterov variant or the duality-gap
#   criterion do no better);
# - the request below: 2e-15 m on random pairs; on the nearly parallel sets at most 2.8e-10 m
#   apart and 2e-10 m overlapping (EPA; 5e-7 m with its default tolerance).
COAL_REQUEST = coal.DistanceRequest()
COAL_REQUEST.gjk_tolerance = 1e-14
COAL_REQUEST.gjk_max_iterations = 1000
COAL_REQUEST.epa_tolerance = 1e-14
COAL_REQUEST.epa_max_iterations = 1000


def _frame_z(z):
    z = z / np.linalg.norm(z)
    t = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(t, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def coal_geometry(kind, row):
    if kind in (CAP, SPH):
        a, b, r = row[0:3], row[3:6], row[6]
        length = float(np.linalg.norm(b - a))
        if length == 0.0:
            return coal.Sphere(r), coal.Transform3s(np.eye(3), a.copy())
        return coal.Capsule(r, length), coal.Transform3s(_frame_z(b - a), (a + b) / 2)
    if kind == BOX:
        rot = np.column_stack([row[3:6], row[6:9], row[9:12]])
        return coal.Box(*(2 * row[12:15])), coal.Transform3s(rot, row[0:3].copy())
    n = row[3:6].copy()
    return coal.Halfspace(n, float(n @ row[0:3])), coal.Transform3s()  # solid: n.x <= d


def coal_distance(ka, ra, kb, rb):
    g1, t1 = coal_geometry(ka, ra)
    g2, t2 = coal_geometry(kb, rb)
    return coal.distance(g1, t1, g2, t2, COAL_REQUEST, coal.DistanceResult())


def _coal_box_inflation():
    """coal 3.0.3's box support function scales the negative half of every box by a function-
    static factor fixed by its first call: 1 + 1e-10 if that call's direction has a zero
    component (the default GJK guess (1, 0, 0) does), else 1 (src/narrowphase/
    support_functions.cpp, `static const CoalScalar inflate`). We make the first GJK box call
    with a generic cached guess, then measure the factor on two touching unit boxes."""
    req = coal.DistanceRequest()
    req.gjk_initial_guess = coal.GJKInitialGuess.CachedGuess
    req.cached_gjk_guess = np.array([0.3, 0.5, 0.7])
    unit = coal.Box(1.0, 1.0, 1.0)
    coal.distance(
        unit, coal.Transform3s(np.eye(3), np.array([3.1, 2.3, 1.7])), unit, coal.Transform3s(), req, coal.DistanceResult()
    )
    touching = coal.distance(
        unit,
        coal.Transform3s(np.eye(3), np.array([1.0, 0.0, 0.0])),
        unit,
        coal.Transform3s(),
        COAL_REQUEST,
        coal.DistanceResult(),
    )
    return abs(touching) / 0.5  # relative inflation: 0.0 when the warm-up took, else 1e-10


# Done at import (collection), before any test calls coal. If some other module's import has
# already fixed the factor at 1 + 1e-10, the box tolerance includes it (<= 1e-10 * half extents).
COAL_BOX_INFLATION = _coal_box_inflation()


def coal_tolerance(ka, ra, kb, rb):
    slack = 1.5 * COAL_BOX_INFLATION * (half_extent_sum(ka, ra) + half_extent_sum(kb, rb))
    return TOL + slack


def test_coal_box_inflation_is_as_understood():
    # Guards the slack above: coal's boxes are exact (warm-up took) or inflated by 1e-10.
    assert COAL_BOX_INFLATION < 1e-12 or COAL_BOX_INFLATION == pytest.approx(1e-10, rel=1e-3)


# ---------------------------------------------------------------------------------------------
# Exact oracles


def _fr(v):
    return [Fraction(float(x)) for x in v]


def _fdot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _fclamp01(x):
    return min(max(x, Fraction(0)), Fraction(1))


def exact_segment_segment2(a, b, c, d):
    """Squared distance of segments ab and cd in exact rational arithmetic."""
    a, b, c, d = _fr(a), _fr(b), _fr(c), _fr(d)
    d1 = [y - x for x, y in zip(a, b, strict=True)]
    d2 = [y - x for x, y in zip(c, d, strict=True)]
    r = [x - y for x, y in zip(a, c, strict=True)]

    def f(s, t):
        e = [r[k] + s * d1[k] - t * d2[k] for k in range(3)]
        return _fdot(e, e)

    aa, bb, ee, cc, ff = _fdot(d1, d1), _fdot(d1, d2), _fdot(d2, d2), _fdot(d1, r), _fdot(d2, r)
    cands = []
    for s in (Fraction(0), Fraction(1)):
        t = _fclamp01((ff + s * bb) / ee) if ee else Fraction(0)
        cands.append(f(s, t))
    for t in (Fraction(0), Fraction(1)):
        s = _fclamp01((t * bb - cc) / aa) if aa else Fraction(0)
        cands.append(f(s, t))
    den = aa * ee - bb * bb
    if den:
        s = (bb * ff - cc * ee) / den
        t = (aa * ff - bb * cc) / den
        if 0 <= s <= 1 and 0 <= t <= 1:
            cands.append(f(s, t))
    return min(cands)


def exact_segment_box2(p, d, h):
    """Squared distance of segment p + t d (t in [0, 1]) to the box [-h, h], exactly."""
    p, d, h = _fr(p), _fr(d), _fr(h)

    def f(t):
        total = Fraction(0)
        for k in range(3):
            x = p[k] + t * d[k]
            e = x - h[k] if x > h[k] else (x + h[k] if x < -h[k] else 0)
            total += e * e
        return total

    cuts = {Fraction(0), Fraction(1)}
    for k in range(3):
        if d[k]:
            for bound in (-h[k], h[k]):
                t = (bound - p[k]) / d[k]
                if 0 < t < 1:
                    cuts.add(t)
    cuts = sorted(cuts)
    best = min(f(t) for t in cuts)
    for lo, hi in itertools.pairwise(cuts):
        mid = (lo + hi) / 2
        num = den = Fraction(0)
        for k in range(3):  # the coordinates outside their slab on this piece
            x = p[k] + mid * d[k]
            if x > h[k] or x < -h[k]:
                bound = h[k] if x > h[k] else -h[k]
                num += d[k] * (bound - p[k])
                den += d[k] * d[k]
        if den:
            best = min(best, f(min(max(num / den, lo), hi)))
    return best


def _origin_triangle_distance(a, b, c):
    """Distance from the origin to each triangle (a[i], b[i], c[i]), vectorised."""

    def seg(p, q):
        d = q - p
        dd = np.einsum("ij,ij->i", d, d)
        t = np.where(dd > 0, -np.einsum("ij,ij->i", p, d) / np.where(dd > 0, dd, 1), 0.0)
        t = np.clip(t, 0.0, 1.0)
        e = p + t[:, None] * d
        return np.sqrt(np.einsum("ij,ij->i", e, e))

    best = np.minimum(np.minimum(seg(a, b), seg(b, c)), seg(c, a))
    n = np.cross(b - a, c - a)
    nn = np.einsum("ij,ij->i", n, n)
    ok = nn > 1e-24
    n_safe = np.where(ok[:, None], n, 1.0)
    nn_safe = np.where(ok, nn, 1.0)
    k = np.einsum("ij,ij->i", a, n_safe) / nn_safe
    x = k[:, None] * n_safe  # foot of the origin on the triangle's plane
    inside = ok.copy()
    for p, q in ((a, b), (b, c), (c, a)):
        inside &= np.einsum("ij,ij->i", np.cross(q - p, x - p), n_safe) >= 0
    plane = np.abs(k) * np.sqrt(nn_safe)
    return np.where(inside, np.minimum(best, plane), best)


def hull_signed_distance(points):
    """Signed distance from the origin to the convex hull of points (brute force).

    Outside: the minimum over all vertex triangles (every one lies in the hull and the boundary
    is covered by them). Inside: minus the smallest distance to a supporting plane through
    three points (the facet planes).
    """
    idx = np.array(list(itertools.combinations(range(len(points)), 3)))
    a, b, c = points[idx[:, 0]], points[idx[:, 1]], points[idx[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    keep = norm > 1e-9 * np.max(np.abs(points)) ** 2
    n = n[keep] / norm[keep, None]
    a = a[keep]
    side = np.einsum("fpk,fk->fp", points[None, :, :] - a[:, None, :], n)
    scale = np.max(np.abs(points))
    upper = np.all(side <= 1e-12 * scale, axis=1)
    lower = np.all(side >= -1e-12 * scale, axis=1)
    n = np.where(lower[:, None], -n, n)  # outward
    facet = upper | lower
    offset = np.einsum("fk,fk->f", a[facet], n[facet])  # plane: n.x = offset
    if np.all(offset >= 0):
        return -float(np.min(offset))
    return float(np.min(_origin_triangle_distance(points[idx[:, 0]], points[idx[:, 1]], points[idx[:, 2]])))


def box_vertices(row):
    c, axes, h = row[0:3], (row[3:6], row[6:9], row[9:12]), row[12:15]
    return np.array([c + sum(s[k] * h[k] * axes[k] for k in range(3)) for s in itertools.product((-1, 1), repeat=3)])


def oracle_box_box(ra, rb):
    va, vb = box_vertices(ra), box_vertices(rb)
    return hull_signed_distance((vb[None, :, :] - va[:, None, :]).reshape(-1, 3))


def oracle_capsule_box(rc, rb):
    seg = np.array([rc[0:3], rc[3:6]])
    vb = box_vertices(rb)
    return hull_signed_distance((vb[None, :, :] - seg[:, None, :]).reshape(-1, 3)) - rc[6]


# ---------------------------------------------------------------------------------------------
# Constructed pairs of every kind combination

I3 = np.eye(3)
UNIT = [0.5, 0.5, 0.5]


def C(a, b, r):
    return (CAP, capsule(np.array(a, float), np.array(b, float), r))


def S(c, r):
    return (SPH, sphere(np.array(c, float), r))


def B(c, rot, h):
    return (BOX, box(np.array(c, float), rot, np.array(h, float)))


def H(p, n):
    return (HALF, halfspace(np.array(p, float), n))


X = C([-1, 0, 0], [1, 0, 0], 0.1)
UNIT_BOX = B([0, 0, 0], I3, UNIT)
EDGE_ON = rz(math.pi / 4) @ rx(math.pi / 4)

CASES = {
    # capsule-capsule
    "cc_parallel_offset": (C([0, 0, 0], [1, 0, 0], 0.1), C([0.3, 0.5, 0], [1.5, 0.5, 0], 0.2)),
    "cc_parallel_gap_at_ends": (C([0, 0, 0], [1, 0, 0], 0.1), C([1.5, 0.3, 0], [2.5, 0.3, 0], 0.2)),
    "cc_parallel_overlap": (C([0, 0, 0], [1, 0, 0], 0.1), C([0.2, 0.1, 0], [0.8, 0.1, 0], 0.2)),
    "cc_antiparallel": (C([0, 0, 0], [1, 0, 0], 0.1), C([1.2, 0.5, 0.1], [0.4, 0.5, 0.1], 0.2)),
    "cc_collinear_overlap": (C([0, 0, 0], [1, 0, 0], 0.1), C([0.5, 0, 0], [2, 0, 0], 0.2)),
    "cc_collinear_gap": (C([0, 0, 0], [1, 0, 0], 0.1), C([1.5, 0, 0], [2, 0, 0], 0.2)),
    "cc_collinear_touching": (C([0, 0, 0], [1, 0, 0], 0.1), C([1.3, 0, 0], [2, 0, 0], 0.2)),
    "cc_collinear_nested": (C([0, 0, 0], [1, 0, 0], 0.1), C([0.2, 0, 0], [0.4, 0, 0], 0.05)),
    "cc_crossing": (X, C([0, -1, 0], [0, 1, 0], 0.2)),
    "cc_crossing_oblique": (X, C([-0.3, -1, 0], [0.3, 1, 0], 0.2)),
    "cc_t_junction": (X, C([0, 0, 0], [0, 1, 0], 0.2)),
    "cc_perpendicular_skew": (X, C([0, -1, 0.5], [0, 1, 0.5], 0.2)),
    "cc_perpendicular_skew_overlap": (X, C([0, -1, 0.25], [0, 1, 0.25], 0.2)),
    "cc_perpendicular_coplanar_apart": (X, C([2, -1, 0], [2, 1, 0], 0.2)),
    "cc_skew": (C([-1, 0.2, 0], [1, -0.3, 0.4], 0.1), C([0.1, -1, 0.9], [-0.4, 1, 0.5], 0.2)),
    "cc_identical": (X, X),
    "cc_reversed": (X, C([1, 0, 0], [-1, 0, 0], 0.1)),
    "cc_zero_length_apart": (C([0.5, 0.5, 0.5], [0.5, 0.5, 0.5], 0.1), X),
    "cc_zero_length_on_axis": (C([0.5, 0, 0], [0.5, 0, 0], 0.1), X),
    "cc_zero_length_beyond_end": (C([2, 1, 0], [2, 1, 0], 0.1), X),
    "cc_two_zero_length": (C([0, 0, 0], [0, 0, 0], 0.1), C([0, 0.5, 0], [0, 0.5, 0], 0.2)),
    "cc_huge": (C([0, 0, 0], [1000, 0, 0], 50), C([500, 500, 100], [500, -500, 100], 20)),
    "cc_small": (C([0, 0, 0], [1e-3, 0, 0], 1e-4), C([5e-4, 5e-4, 1e-4], [5e-4, -5e-4, 1e-4], 2e-5)),
    # sphere-round
    "ss_apart": (S([0, 0, 0], 0.1), S([1, 1, 1], 0.3)),
    "ss_overlap": (S([0, 0, 0], 0.4), S([0.3, 0.2, 0.1], 0.3)),
    "ss_concentric": (S([0.1, 0.2, 0.3], 0.4), S([0.1, 0.2, 0.3], 0.3)),
    "sc_apart": (S([0.5, 1, 0], 0.1), C([0, 0, 0], [1, 0, 0], 0.3)),
    "sc_overlap_at_end": (S([1.2, 0, 0], 0.1), C([0, 0, 0], [1, 0, 0], 0.3)),
    "sc_centre_on_axis": (S([0.3, 0, 0], 0.1), C([0, 0, 0], [1, 0, 0], 0.3)),
    # capsule-box
    "cb_parallel_to_face": (C([-0.3, -0.2, 0.8], [0.4, 0.1, 0.8], 0.1), UNIT_BOX),
    "cb_parallel_to_face_long": (C([-3, 0.2, 0.8], [3, 0.2, 0.8], 0.1), UNIT_BOX),
    "cb_parallel_to_edge": (C([-3, 0.8, 0.8], [3, 0.8, 0.8], 0.1), UNIT_BOX),
    "cb_parallel_to_edge_overlap": (C([-3, 0.55, 0.55], [3, 0.55, 0.55], 0.1), UNIT_BOX),
    "cb_corner_region": (C([1, 1, 1], [2, 2, 2], 0.1), UNIT_BOX),
    "cb_across_corner": (C([1, 0, 0.9], [0, 1, 0.9], 0.1), UNIT_BOX),
    "cb_across_edge": (C([0.8, -1, 0], [0.8, 1, 0.3], 0.1), B([0, 0, 0], rz(0.3) @ rx(0.2), [0.5, 0.4, 0.3])),
    "cb_inside": (C([-0.1, 0, 0], [0.2, 0.1, 0], 0.05), UNIT_BOX),
    "cb_inside_off_centre": (C([0.3, 0.35, 0], [0.3, 0.35, 0.2], 0.05), UNIT_BOX),
    "cb_piercing": (C([-2, 0.1, 0.05], [2, 0.1, 0.05], 0.05), B([0, 0, 0], I3, [0.5, 0.3, 0.4])),
    "cb_piercing_diagonal": (C([-2, -2, -2], [2, 2, 2], 0.05), B([0, 0, 0], I3, [0.5, 0.3, 0.4])),
    "cb_piercing_rotated": (C([-2, -1.5, 0.3], [2, 1, -0.2], 0.05), B([0.1, 0, 0.1], rz(0.7) @ ry(0.4), [0.5, 0.3, 0.4])),
    "cb_touching_face": (C([0.6, -0.2, 0], [0.6, 0.2, 0], 0.1), UNIT_BOX),
    "cb_axis_in_face_plane": (C([0.5, -2, 0], [0.5, 2, 0], 0.1), UNIT_BOX),
    "cb_end_through_face": (C([0.3, 0, 0], [1.3, 0, 0], 0.1), UNIT_BOX),
    "cb_perpendicular_to_face": (C([0.8, 0, 0], [1.8, 0, 0], 0.1), UNIT_BOX),
    "cb_nearly_parallel_to_edge": (C([-3, 0.8, 0.8], [3, 0.8 + 1e-8, 0.8], 0.1), UNIT_BOX),
    "cb_zero_length": (C([0.9, 0.2, 0.1], [0.9, 0.2, 0.1], 0.1), B([0, 0, 0], rz(0.2), UNIT)),
    "cb_huge_box": (C([0, 0, 60], [10, 0, 60], 1), B([0, 0, 0], rz(0.2), [50, 50, 50])),
    # sphere-box
    "sb_at_centre": (S([0, 0, 0], 0.1), B([0, 0, 0], I3, [0.5, 0.4, 0.3])),
    "sb_inside": (S([0.1, 0.2, 0.1], 0.1), B([0, 0, 0], I3, [0.5, 0.4, 0.3])),
    "sb_off_corner": (S([1, 1, 1], 0.1), B([0, 0, 0], rz(0.3), [0.5, 0.4, 0.3])),
    "sb_into_face": (S([0.55, 0.1, 0], 0.1), B([0, 0, 0], I3, [0.5, 0.4, 0.3])),
    "sb_into_edge": (S([0.55, 0.45, 0], 0.1), B([0, 0, 0], I3, [0.5, 0.4, 0.3])),
    # box-box
    "bb_face_face_stacked": (B([0, 0, 1.2], I3, UNIT), UNIT_BOX),
    "bb_face_face_offset": (B([0.7, 0.3, 1.2], I3, UNIT), UNIT_BOX),
    "bb_face_face_turned": (B([0.2, 0.3, 1.2], rz(0.6), [0.5, 0.3, 0.2]), UNIT_BOX),
    "bb_edge_edge": (B([0, 0, 1.5], EDGE_ON, UNIT), B([0, 0, 0], ry(math.pi / 4), UNIT)),
    "bb_vertex_face": (B([0, 0, 1.5], rx(math.atan(math.sqrt(0.5))) @ ry(math.pi / 4), [0.4] * 3), UNIT_BOX),
    "bb_vertex_vertex": (B([1.5, 1.5, 1.5], I3, UNIT), UNIT_BOX),
    "bb_parallel_edges": (B([1.5, 1.5, 0.3], I3, UNIT), UNIT_BOX),
    "bb_nested": (B([0.1, 0, 0.05], rz(0.5) @ rx(0.3), [0.1] * 3), UNIT_BOX),
    "bb_nested_concentric": (B([0, 0, 0], rz(0.5), [0.1, 0.2, 0.1]), UNIT_BOX),
    "bb_identical": (B([0, 0, 0], I3, [0.5, 0.4, 0.3]), B([0, 0, 0], I3, [0.5, 0.4, 0.3])),
    "bb_touching": (B([1, 0, 0], I3, UNIT), UNIT_BOX),
    "bb_face_overlap": (B([0.9, 0.1, 0], I3, UNIT), UNIT_BOX),
    "bb_edge_edge_overlap": (B([0, 0, 1.3], EDGE_ON, UNIT), B([0, 0, 0], ry(math.pi / 4), UNIT)),
    "bb_turned_45_apart": (B([1.3, 0, 0], rz(math.pi / 4), UNIT), UNIT_BOX),
    "bb_thin_plate": (B([0, 0, 0.6], rz(0.1), [2, 2, 0.01]), UNIT_BOX),
    "bb_tiny_on_huge": (B([0, 0, 50.01], rz(0.3), [1e-3] * 3), B([0, 0, 0], I3, [50, 50, 50])),
    "bb_nearly_parallel": (B([0, 0, 1.2], rz(1e-9), UNIT), B([0.3, 0, 0], I3, UNIT)),
    # half-space
    "hc_apart": (C([0, 0, 1], [1, 0, 2], 0.1), H([0, 0, 0], [0, 0, 1])),
    "hc_overlap": (C([0, 0, 1], [1, 0, -0.5], 0.1), H([0, 0, 0], [0, 0, 1])),
    "hc_parallel": (C([0, 0, 0.05], [1, 0, 0.05], 0.1), H([0, 0, 0], [0, 0, 1])),
    "hc_tilted": (C([0, 0, 1], [1, 1, 2], 0.1), H([0.1, 0.2, 0.3], [0.2, -0.3, 1])),
    "hs_apart": (S([0, 0, 1], 0.1), H([0, 0, 0], [0, 0, 1])),
    "hs_deep": (S([0, 0, -3], 0.1), H([0, 0, 0], [0, 0, 1])),
    "hb_apart": (B([0, 0, 1], rz(0.3) @ rx(0.4), [0.5, 0.4, 0.3]), H([0, 0, 0], [0, 0, 1])),
    "hb_overlap": (B([0, 0, 0.2], rz(0.3) @ rx(0.4), [0.5, 0.4, 0.3]), H([0, 0, 0], [0, 0, 1])),
    "hb_face_on_plane": (B([0, 0, 0.3], I3, [0.5, 0.4, 0.3]), H([0, 0, 0], [0, 0, 1])),
    "hb_tilted": (B([1, 2, 3], quat_rot([0.3, -0.2, 0.9, 0.1]), [0.5, 0.4, 0.3]), H([0.1, 0.2, 0.3], [0.2, -0.3, 1])),
}

# Expected values worked out by hand for a few of them (independent of both implementations).
KNOWN = {
    "cc_parallel_offset": 0.2,
    "cc_collinear_overlap": -0.3,
    "cc_collinear_touching": 0.0,
    "cc_crossing": -0.3,
    "cc_perpendicular_skew": 0.2,
    "cc_perpendicular_skew_overlap": -0.05,
    "cc_two_zero_length": 0.2,
    "ss_concentric": -0.7,
    "cb_parallel_to_edge": math.sqrt(0.18) - 0.1,
    "cb_corner_region": math.sqrt(0.75) - 0.1,
    "cb_inside": -0.55,  # the axis lies in z = 0: pushed out through a z face by 0.5, plus the radius
    "cb_piercing": -0.25,  # y: 0.3 - 0.1 + 0.05
    "cb_axis_in_face_plane": -0.1,
    "sb_at_centre": -0.4,
    "bb_face_face_stacked": 0.2,
    "bb_vertex_vertex": math.sqrt(0.75),
    "bb_parallel_edges": math.sqrt(0.5),
    "bb_touching": 0.0,
    "bb_face_overlap": -0.1,
    "bb_identical": -0.6,
    "bb_nested_concentric": -0.6,  # z: 0.5 + 0.1
    "bb_edge_edge": 1.5 - 2 * math.sqrt(0.5),
    "hc_overlap": -0.6,
    "hs_deep": -3.1,
    "hb_face_on_plane": 0.0,
}


def _ids(d):
    return list(d)


@pytest.mark.parametrize("name", _ids(CASES))
def test_constructed_pair_agrees_with_coal_both_ways(name):
    (ka, ra), (kb, rb) = CASES[name]
    ours = pair_distance(ka, ra, kb, rb)
    assert pair_distance(kb, rb, ka, ra) == ours
    tol = coal_tolerance(ka, ra, kb, rb)
    assert ours == pytest.approx(coal_distance(ka, ra, kb, rb), abs=tol)
    assert ours == pytest.approx(coal_distance(kb, rb, ka, ra), abs=tol)


@pytest.mark.parametrize("name", _ids(KNOWN))
def test_constructed_pair_known_value(name):
    (ka, ra), (kb, rb) = CASES[name]
    assert pair_distance(ka, ra, kb, rb) == pytest.approx(KNOWN[name], abs=1e-15)


def test_halfspace_pair_is_infinite():
    _, p = H([0, 0, 0], [0, 0, 1])
    _, q = H([0, 0, 1], [0, 1, 0])
    assert pair_distance(HALF, p, HALF, q) == math.inf
    out = np.zeros(6)
    assert closest_points(HALF, p, HALF, q, out) == math.inf
    assert np.all(np.isnan(out))


# ---------------------------------------------------------------------------------------------
# Random pairs against coal


def _random_round(rng, kind):
    a = rng.uniform(-0.6, 0.6, 3)
    b = a if kind == SPH else a + rng.uniform(-1, 1, 3)
    return kind, capsule(a, b, rng.uniform(0.01, 0.3))


def _random_box(rng):
    return BOX, box(rng.uniform(-1, 1, 3), random_rot(rng), rng.uniform(0.05, 0.6, 3))


def _random_half(rng):
    return HALF, halfspace(rng.uniform(-0.5, 0.5, 3), rng.normal(size=3))


def _random_shape(rng, kind):
    if kind in (CAP, SPH):
        return _random_round(rng, kind)
    return _random_box(rng) if kind == BOX else _random_half(rng)


KIND_PAIRS = [(CAP, CAP), (CAP, SPH), (SPH, SPH), (CAP, BOX), (SPH, BOX), (BOX, BOX), (CAP, HALF), (SPH, HALF), (BOX, HALF)]


@pytest.mark.parametrize(("k1", "k2"), KIND_PAIRS)
def test_random_pairs_agree_with_coal(k1, k2):
    rng = np.random.default_rng(1000 + 10 * k1 + k2)
    apart = overlapping = 0
    for _ in range(300):
        ka, ra = _random_shape(rng, k1)
        kb, rb = _random_shape(rng, k2)
        ours = pair_distance(ka, ra, kb, rb)
        assert ours == pytest.approx(coal_distance(ka, ra, kb, rb), abs=coal_tolerance(ka, ra, kb, rb))
        apart += ours > 0
        overlapping += ours < 0
    assert apart > 20 and overlapping > 20  # both regimes exercised


def _nearly_parallel_box_pair(rng, angle, with_box):
    """A box and a capsule or box whose x axis is turned by `angle` from the box's x axis,
    placed along the box's edge: the configurations where GJK struggles."""
    rot = random_rot(rng)
    h = rng.uniform(0.05, 0.6, 3)
    fixed = box(rot @ rng.uniform(-0.2, 0.2, 3), rot, h)
    turned = rot @ rz(angle)
    off = np.array(
        [rng.uniform(-1, 1), h[1] + rng.uniform(-0.1, 0.2), h[2] * rng.choice([rng.uniform(-1, 1), 1.0]) + rng.uniform(0, 0.2)]
    )
    if with_box:
        ha = rng.uniform(0.05, 0.6, 3)
        return (BOX, box(rot @ (off + np.array([0, ha[1], ha[2]])), turned, ha)), (BOX, fixed)
    a = rot @ off
    return (CAP, capsule(a, a + turned[:, 0] * rng.uniform(0.3, 2), rng.uniform(0.0, 0.1))), (BOX, fixed)


@pytest.mark.parametrize("angle", [1e-5, 1e-7, 1e-9, 1e-11, 0.0])
@pytest.mark.parametrize("with_box", [False, True], ids=["capsule", "box"])
def test_nearly_parallel_edges_agree_with_coal(angle, with_box):
    rng = np.random.default_rng(int(-math.log10(angle)) if angle else 99)
    for _ in range(60):
        (ka, ra), (kb, rb) = _nearly_parallel_box_pair(rng, angle, with_box)
        ours = pair_distance(ka, ra, kb, rb)
        assert ours == pytest.approx(coal_distance(ka, ra, kb, rb), abs=coal_tolerance(ka, ra, kb, rb))


def test_nearly_parallel_box_pairs_match_hull_oracle():
    # Independent of coal: the brute-force hull oracle on the same kind of configurations.
    rng = np.random.default_rng(7)
    for angle in (1e-7, 1e-9, 0.0):
        for with_box in (False, True):
            for _ in range(4):
                (ka, ra), (kb, rb) = _nearly_parallel_box_pair(rng, angle, with_box)
                oracle = oracle_box_box(ra, rb) if with_box else oracle_capsule_box(ra, rb)
                assert pair_distance(ka, ra, kb, rb) == pytest.approx(oracle, abs=1e-12)


# ---------------------------------------------------------------------------------------------
# Exact oracles


def test_capsules_match_exact_rational_oracle():
    # coal's capsule-capsule is Ericson's clamped closed form with an absolute cut-off on
    # a*e - b^2; for axes within ~1e-7 rad of parallel that crossed or overlap it is off by up
    # to L * angle (measured: 1e-7 m at 1e-7 rad, 1.7e-9 m at 1e-9 rad). These cases are checked
    # here, against exact rational arithmetic.
    rng = np.random.default_rng(11)
    for angle in (1e-3, 1e-7, 1e-9, 1e-12, 0.0):
        for _ in range(40):
            rot = random_rot(rng)
            length = rng.uniform(0.2, 2)
            start = np.array([rng.uniform(-1, 1), 0, 0]) + rng.uniform(-0.3, 0.3, 3) * [1, 1, 0]
            direction = np.array([math.cos(angle), math.sin(angle), 0.0])
            a, b = rot @ np.zeros(3), rot @ np.array([length, 0, 0])
            c = rot @ start
            d = rot @ (start + rng.uniform(0.2, 2) * direction)
            exact = math.sqrt(exact_segment_segment2(a, b, c, d)) - 0.3
            assert pair_distance(CAP, capsule(a, b, 0.1), CAP, capsule(c, d, 0.2)) == pytest.approx(exact, abs=EXACT_TOL)


def test_crossing_nearly_parallel_capsules_are_exact():
    a, b = np.zeros(3), np.array([1.0, 0, 0])
    c, d = np.array([0.0, -1e-9, 0]), np.array([1.0, 1e-9, 0])  # crosses ab at x = 0.5
    assert pair_distance(CAP, capsule(a, b, 0.1), CAP, capsule(c, d, 0.1)) == pytest.approx(-0.2, abs=1e-15)


def test_segment_box_matches_exact_rational_oracle():
    # The problem is posed in the box frame (where the oracle is exact) and moved to a random
    # world pose: the only error left is that of rotating the inputs (~1e-16 m).
    rng = np.random.default_rng(12)
    h = np.array([0.5, 0.3, 0.2])
    checked = 0
    for i in range(150):
        p = rng.uniform(-1.2, 1.2, 3)
        if i % 3 == 0:  # nearly parallel to a face or an edge
            d = np.zeros(3)
            d[i % 3] = rng.uniform(0.5, 2)
            d[(i + 1) % 3] = rng.choice([0.0, 1e-9, -1e-12])
        else:
            d = rng.uniform(-1.5, 1.5, 3)
        exact = math.sqrt(exact_segment_box2(p, d, h))
        if exact == 0.0:
            continue  # overlapping: checked against the hull oracle below
        rot, centre = random_rot(rng), rng.uniform(-1, 1, 3)
        a, b = rot @ p + centre, rot @ (p + d) + centre
        ours = pair_distance(CAP, capsule(a, b, 0.0), BOX, box(centre, rot, h))
        assert ours == pytest.approx(exact, abs=EXACT_TOL)
        checked += 1
    assert checked > 50, checked  # the separated cases were not all skipped


def test_box_pairs_match_hull_oracle():
    rng = np.random.default_rng(13)
    for _ in range(25):
        (ka, ra), (kb, rb) = _random_box(rng), _random_box(rng)
        assert pair_distance(ka, ra, kb, rb) == pytest.approx(oracle_box_box(ra, rb), abs=1e-12)
        (kc, rc) = _random_round(rng, CAP)
        assert pair_distance(kc, rc, kb, rb) == pytest.approx(oracle_capsule_box(rc, rb), abs=1e-12)


def test_hull_oracle_on_known_values():
    # The oracle itself: unit boxes touching, overlapping by 0.1 on a face, and apart on a diagonal.
    for name in ("bb_touching", "bb_face_overlap", "bb_vertex_vertex", "bb_identical"):
        (_, ra), (_, rb) = CASES[name]
        assert oracle_box_box(ra, rb) == pytest.approx(KNOWN[name], abs=1e-12)


# Degenerate pairs where coal 3.0.3 is wrong (measured with the tight request above), so the
# hull oracle decides:
# - EPA on two unit-size cubes turned 1e-9 rad apart returns a depth of 0.5 m for an exact
#   0.25000000025 m (in a 3000-example sweep of such grids, 8 box pairs were off by 0.05-0.5 m,
#   one reported 0 for a 0.55 m overlap);
# - box first, capsule second with the axis inside a box whose centre is offset by 1e-12 m:
#   coal returns 1e-12 - r instead of -(depth + r) (capsule first is right);
# - grazing a turned face: box first is off by 1.7e-10 m (within TOL, listed for the witnesses).
DEGENERATE = {
    "bb_turned_1e-9_overlap": (B([0, 0.25, 0.25], I3, [0.25] * 3), B([0, 0, 0.25], rz(1e-9), [0.25] * 3)),
    "bc_axis_inside_offset_box": (B([0, 1e-12, 0], I3, [1, 1, 1]), C([0, 0, 0], [0, 0, 1], 0.1)),
    "bc_axis_inside_offset_box_r0": (B([0, 1e-12, 0], I3, [1, 1, 1]), C([0, 0, 0], [0, 0, 1], 0.0)),
    # Grazing a face of a box turned 1e-9 rad: the face axis and a crossed axis tie to rounding.
    "cb_grazing_turned_face": (C([0, 0.5, 0], [0.25, 0.5, 0], 0.0), B([0, 0, 0], rz(1e-9), [0.25, 0.5, 0.25])),
    "cb_grazing_turned_face_r": (C([0, 0.5, 0], [0.25, 0.5, 0], 0.1), B([0, 0, 0], rz(1e-9), [0.25, 0.5, 0.25])),
}


def hull_oracle(ka, ra, kb, rb):
    if ka == BOX and kb == BOX:
        return oracle_box_box(ra, rb)
    return oracle_capsule_box(ra, rb) if kb == BOX else oracle_capsule_box(rb, ra)


@pytest.mark.parametrize("name", _ids(DEGENERATE))
def test_degenerate_pair_matches_hull_oracle(name):
    (ka, ra), (kb, rb) = DEGENERATE[name]
    assert pair_distance(ka, ra, kb, rb) == pytest.approx(hull_oracle(ka, ra, kb, rb), abs=1e-12)
    check_witnesses(ka, ra, kb, rb)


def test_callable_from_njit_code():
    from numba import njit

    @njit
    def smallest(kinds, rows):
        best = np.inf
        for i in range(rows.shape[0]):
            for j in range(i + 1, rows.shape[0]):
                best = min(best, pair_distance(kinds[i], rows[i], kinds[j], rows[j]))
        return best

    names = ["cc_skew", "cb_across_edge", "bb_edge_edge"]
    kinds = np.array([CASES[n][k][0] for n in names for k in (0, 1)], dtype=np.int64)
    rows = np.array([CASES[n][k][1] for n in names for k in (0, 1)])
    expected = min(pair_distance(kinds[i], rows[i], kinds[j], rows[j]) for i, j in itertools.combinations(range(6), 2))
    assert smallest(kinds, rows) == expected


# ---------------------------------------------------------------------------------------------
# Symmetry and invariance

finite = st.floats(min_value=-2.0, max_value=2.0, allow_nan=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)
quaternion = st.tuples(finite, finite, finite, finite).filter(lambda q: sum(x * x for x in q) > 1e-3)
radius = st.floats(min_value=0.0, max_value=0.5)
half_extents = st.tuples(*[st.floats(min_value=0.01, max_value=1.0)] * 3).map(np.array)


@st.composite
def shapes(draw, kinds=(CAP, SPH, BOX, HALF)):
    kind = draw(st.sampled_from(kinds))
    if kind == CAP:
        # Some axes exactly along a world axis or of zero length: the degenerate branches.
        a = draw(vec3)
        b = draw(st.one_of(vec3, st.just(a), vec3.map(lambda v, a=a: a + np.array([v[0], 0.0, 0.0]))))
        return kind, capsule(a, b, draw(radius))
    if kind == SPH:
        return kind, sphere(draw(vec3), draw(radius))
    if kind == BOX:
        rot = draw(st.one_of(quaternion.map(quat_rot), st.just(np.eye(3))))
        return kind, box(draw(vec3), rot, draw(half_extents))
    return kind, halfspace(draw(vec3), draw(quaternion.map(lambda q: quat_rot(q)[:, 2])))


@settings(max_examples=300, deadline=None, derandomize=True)
@given(shapes(), shapes())
def test_swapping_the_shapes_gives_the_same_distance(a, b):
    (ka, ra), (kb, rb) = a, b
    assert pair_distance(ka, ra, kb, rb) == pair_distance(kb, rb, ka, ra)
    assert relation(ka, ra, kb, rb) == relation(kb, rb, ka, ra)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(shapes(), shapes(), quaternion, vec3)
def test_rigid_motion_leaves_the_distance_unchanged(a, b, q, shift):
    (ka, ra), (kb, rb) = a, b
    if ka == HALF and kb == HALF:
        return
    rot = quat_rot(q)
    before = pair_distance(ka, ra, kb, rb)
    after = pair_distance(ka, transformed(ka, ra, rot, shift), kb, transformed(kb, rb, rot, shift))
    assert after == pytest.approx(before, abs=1e-12)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(shapes((CAP, SPH, BOX)), shapes((CAP, SPH, BOX)), st.floats(min_value=1e-3, max_value=1e3))
def test_scaling_the_scene_scales_the_distance(a, b, k):
    (ka, ra), (kb, rb) = a, b
    sa, sb = ra.copy(), rb.copy()
    for kind, row in ((ka, sa), (kb, sb)):
        if kind == BOX:
            row[0:3] *= k
            row[12:15] *= k
        else:
            row[0:7] *= k
    assert pair_distance(ka, sa, kb, sb) == pytest.approx(k * pair_distance(ka, ra, kb, rb), abs=1e-12 * max(k, 1))


# ---------------------------------------------------------------------------------------------
# Witness points


def check_witnesses(ka, ra, kb, rb):
    out = np.full(6, np.nan)
    d = closest_points(ka, ra, kb, rb, out)
    assert d == pair_distance(ka, ra, kb, rb)
    wa, wb = out[:3], out[3:]
    scale = 1.0 + max(np.max(np.abs(ra)), np.max(np.abs(rb)))
    # Each point is on its own shape's surface (a zero-radius sphere there touches it).
    assert pair_distance(SPH, sphere(wa, 0.0), ka, ra) == pytest.approx(0.0, abs=1e-12 * scale)
    assert pair_distance(SPH, sphere(wb, 0.0), kb, rb) == pytest.approx(0.0, abs=1e-12 * scale)
    # Their separation is the distance, and moving b by wa - wb makes the shapes touch.
    assert np.linalg.norm(wa - wb) == pytest.approx(abs(d), abs=1e-12 * scale)
    moved = translated(kb, rb, wa - wb)
    assert pair_distance(ka, ra, kb, moved) == pytest.approx(0.0, abs=1e-12 * scale)
    return d, wa, wb


@pytest.mark.parametrize("name", _ids(CASES))
def test_witness_points_of_constructed_pairs(name):
    (ka, ra), (kb, rb) = CASES[name]
    d, wa, wb = check_witnesses(ka, ra, kb, rb)
    d2, wb2, wa2 = check_witnesses(kb, rb, ka, ra)
    assert d2 == d
    if ka == kb and np.array_equal(ra, rb):
        return  # the same call both ways: the witnesses cannot swap
    np.testing.assert_array_equal(np.concatenate([wa, wb]), np.concatenate([wa2, wb2]))


@settings(max_examples=300, deadline=None, derandomize=True)
@given(shapes(), shapes())
def test_witness_points_of_random_pairs(a, b):
    (ka, ra), (kb, rb) = a, b
    if ka == HALF and kb == HALF:
        return
    check_witnesses(ka, ra, kb, rb)


def test_witness_points_match_coal_when_unique():
    # Separated capsule pairs and sphere-box pairs have a unique closest pair.
    rng = np.random.default_rng(14)
    checked = 0
    for _ in range(200):
        (ka, ra), (kb, rb) = _random_round(rng, CAP), (_random_box(rng) if rng.random() < 0.5 else _random_round(rng, SPH))
        out = np.zeros(6)
        if closest_points(ka, ra, kb, rb, out) <= 1e-3:
            continue
        g1, t1 = coal_geometry(ka, ra)
        g2, t2 = coal_geometry(kb, rb)
        res = coal.DistanceResult()
        coal.distance(g1, t1, g2, t2, COAL_REQUEST, res)
        np.testing.assert_allclose(out[:3], res.getNearestPoint1(), atol=1e-7)
        np.testing.assert_allclose(out[3:], res.getNearestPoint2(), atol=1e-7)
        checked += 1
    assert checked > 100


# ---------------------------------------------------------------------------------------------
# Relations


def rel(a, b):
    (ka, ra), (kb, rb) = a, b
    return Relation(relation(ka, ra, kb, rb))


E = 1e-9
RELATION_CASES = {
    "skew": (X, C([0, -1, 0.5], [0.3, 1, 0.5], 0.1), Relation.NON_COPLANAR),
    "crossing": (X, C([-0.3, -1, 0], [0.3, 1, 0], 0.1), Relation.INTERSECTING),
    "coplanar_lines_meet_outside": (X, C([2, -1, 0], [2.3, 1, 0], 0.1), Relation.INTERSECTING),
    "perpendicular_coplanar": (X, C([0, -1, 0], [0, 1, 0], 0.1), Relation.PERPENDICULAR),
    "perpendicular_skew": (X, C([0, -1, 0.5], [0, 1, 0.5], 0.1), Relation.PERPENDICULAR),
    "parallel": (X, C([0, 1, 0], [2, 1, 0], 0.1), Relation.PARALLEL),
    "antiparallel": (X, C([2, 1, 1], [0, 1, 1], 0.1), Relation.PARALLEL),
    "collinear": (X, C([2, 0, 0], [3, 0, 0], 0.1), Relation.COLLINEAR),
    "collinear_overlapping": (X, C([0.5, 0, 0], [-3, 0, 0], 0.1), Relation.COLLINEAR),
    "sphere": (X, S([0, 0, 0], 0.1), Relation.POINT),
    "zero_length_capsule": (X, C([0.5, 0, 0], [0.5, 0, 0], 0.1), Relation.POINT),
    "two_spheres": (S([0, 0, 0], 0.1), S([1, 0, 0], 0.1), Relation.POINT),
    "box": (X, UNIT_BOX, Relation.BOX),
    "sphere_box": (S([0, 0, 0], 0.1), UNIT_BOX, Relation.BOX),
    "box_box": (UNIT_BOX, UNIT_BOX, Relation.BOX),
    "plane": (X, H([0, 0, 0], [0, 0, 1]), Relation.PLANE),
    "box_plane": (UNIT_BOX, H([0, 0, 0], [0, 0, 1]), Relation.PLANE),
    "sphere_plane": (S([0, 0, 1], 0.1), H([0, 0, 0], [0, 0, 1]), Relation.PLANE),
    # Near the tolerances, on both sides (unit-length axes, so sin/cos and distances are exact
    # to ~1e-16).
    "sin_below_tolerance": (X, C([0, 1, 0], [1, 1 + 0.5 * E, 0], 0.1), Relation.PARALLEL),
    "sin_above_tolerance": (X, C([0, 1, 0], [1, 1 + 2 * E, 0], 0.1), Relation.INTERSECTING),
    "sin_above_tolerance_skew": (X, C([0, 1, 1], [1, 1 + 2 * E, 1], 0.1), Relation.NON_COPLANAR),
    "cos_below_tolerance": (X, C([0, -1, 0.5], [0.5 * E, 0, 0.5], 0.1), Relation.PERPENDICULAR),
    "cos_above_tolerance": (X, C([0, -1, 0.5], [2 * E, 0, 0.5], 0.1), Relation.NON_COPLANAR),
    "line_offset_below_tolerance": (X, C([2, 0.5 * E, 0], [3, 0.5 * E, 0], 0.1), Relation.COLLINEAR),
    "line_offset_above_tolerance": (X, C([2, 2 * E, 0], [3, 2 * E, 0], 0.1), Relation.PARALLEL),
    "plane_offset_below_tolerance": (X, C([0, -1, 0.5 * E], [0.3, 1, 0.5 * E], 0.1), Relation.INTERSECTING),
    "plane_offset_above_tolerance": (X, C([0, -1, 2 * E], [0.3, 1, 2 * E], 0.1), Relation.NON_COPLANAR),
    "length_below_tolerance": (X, C([0, 1, 0], [0, 1, 0.5 * E], 0.1), Relation.POINT),
    "length_above_tolerance": (X, C([0, 1, 0], [0, 1, 2 * E], 0.1), Relation.PERPENDICULAR),
    # Precedence
    "point_before_collinear": (X, C([0.5, 0, 0], [0.5 + 0.5 * E, 0, 0], 0.1), Relation.POINT),
    "collinear_before_parallel": (X, C([5, 0, 0], [6, 0, 0], 0.1), Relation.COLLINEAR),
    "perpendicular_before_intersecting": (X, C([0.2, -1, 0], [0.2, 1, 0], 0.1), Relation.PERPENDICULAR),
    "plane_before_box": (H([0, 0, 0], [0, 0, 1]), UNIT_BOX, Relation.PLANE),
    "box_before_point": (UNIT_BOX, S([0, 0, 0], 0.1), Relation.BOX),
}


@pytest.mark.parametrize("name", _ids(RELATION_CASES))
def test_relation_classes(name):
    a, b, expected = RELATION_CASES[name]
    assert rel(a, b) is expected
    assert rel(b, a) is expected


def test_relation_survives_a_rigid_motion():
    rng = np.random.default_rng(15)
    for name, (a, b, expected) in RELATION_CASES.items():
        if "tolerance" in name:  # these sit within 1e-9 of a boundary: rounding may cross it
            continue
        rot, shift = random_rot(rng), rng.uniform(-1, 1, 3)
        moved = [(k, transformed(k, r, rot, shift)) for k, r in (a, b)]
        assert rel(*moved) is expected, name


def test_relation_codes_and_labels():
    assert [(r.value, r.label) for r in Relation] == [
        (0, "non_coplanar"),
        (1, "intersecting"),
        (2, "perpendicular"),
        (3, "parallel"),
        (4, "collinear"),
        (5, "point"),
        (6, "box"),
        (7, "plane"),
        (8, "cylinder"),
        (9, "hull"),
    ]
