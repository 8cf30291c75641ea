"""planner.convex (through planner.geometry): cylinders and convex hulls.

Oracles: coal 3 (independent GJK/EPA with exact cylinder and convex supports) with tight solver
settings; closed forms (point to cylinder, half-spaces, coaxial and axis-aligned cylinders);
dense sampling of the surfaces where coal and a closed form disagree.
"""

import math
import time

import coal
import numpy as np
import pytest
from beatguard._core.geometry import Relation, closest_points, pair_distance, relation
from beatguard._core.layout import (
    KIND_BOX,
    KIND_CAPSULE,
    KIND_CYLINDER,
    KIND_HALFSPACE,
    KIND_HULL,
    KIND_SPHERE,
    ROW_LENGTH,
    hull_row_length,
)
from numba import njit

CAP, SPH, BOX, HALF, CYL, HULL = KIND_CAPSULE, KIND_SPHERE, KIND_BOX, KIND_HALFSPACE, KIND_CYLINDER, KIND_HULL
TOL = 1e-9  # m: agreement with coal
EXACT_TOL = 1e-12  # m: agreement with closed forms (unit-size scenes)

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


cylinder = capsule  # the same row: cap centres A, B and the radius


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
    row[0:3] = p
    row[3:6] = np.asarray(n, float) / np.linalg.norm(n)
    return row


def hull(points, length=None):
    points = np.asarray(points, float)
    count = len(points)
    row = np.zeros(length or hull_row_length(count))
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = (lo + hi) / 2
    row[0] = count
    row[1:4] = centre
    row[4] = np.linalg.norm(points - centre, axis=1).max()
    row[5 : 5 + 3 * count] = points.ravel()
    return row


def hull_points(row):
    return row[5 : 5 + 3 * int(row[0])].reshape(-1, 3)


def random_rot(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def rot_z_to(z):
    z = np.asarray(z, float) / np.linalg.norm(z)
    t = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(t, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


# ---------------------------------------------------------------------------------------------
# coal

COAL_REQUEST = coal.DistanceRequest()
COAL_REQUEST.gjk_tolerance = 1e-14
COAL_REQUEST.gjk_max_iterations = 2000
COAL_REQUEST.epa_tolerance = 1e-14
COAL_REQUEST.epa_max_iterations = 2000


def coal_geometry(kind, row):
    if kind in (CAP, SPH, CYL):
        a, b, r = row[0:3], row[3:6], row[6]
        length = float(np.linalg.norm(b - a))
        if length == 0.0:
            return coal.Sphere(r), coal.Transform3s(np.eye(3), a.copy())
        shape = coal.Cylinder(r, length) if kind == CYL else coal.Capsule(r, length)
        return shape, coal.Transform3s(rot_z_to(b - a), (a + b) / 2)
    if kind == BOX:
        rot = np.column_stack([row[3:6], row[6:9], row[9:12]])
        return coal.Box(*(2 * row[12:15])), coal.Transform3s(rot, row[0:3].copy())
    if kind == HULL:
        v = coal.StdVec_Vec3s()
        for p in hull_points(row):
            v.append(p.copy())
        return coal.Convex.convexHull(v, False, ""), coal.Transform3s()
    n = row[3:6].copy()
    return coal.Halfspace(n, float(n @ row[0:3])), coal.Transform3s()  # solid: n.x <= d


def coal_distance(ka, ra, kb, rb):
    g1, t1 = coal_geometry(ka, ra)
    g2, t2 = coal_geometry(kb, rb)
    return coal.distance(g1, t1, g2, t2, COAL_REQUEST, coal.DistanceResult())


def _coal_box_warm_up():
    """coal 3.0.3's box support function fixes a static inflation factor at its first call
    (1 + 1e-10 if that direction has a zero component, see tests/test_geometry.py); a first
    call with a generic direction keeps boxes exact."""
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
    return abs(touching) / 0.5


COAL_BOX_INFLATION = _coal_box_warm_up()


def coal_tolerance(ka, ra, kb, rb):
    extent = sum(float(np.sum(r[12:15])) for k, r in ((ka, ra), (kb, rb)) if k == BOX)
    return TOL + 1.5 * COAL_BOX_INFLATION * extent


# ---------------------------------------------------------------------------------------------
# Random shapes


def random_shape(rng, kind):
    if kind in (CAP, SPH, CYL):
        a = rng.uniform(-0.6, 0.6, 3)
        b = a if kind == SPH else a + rng.uniform(-1, 1, 3)
        return kind, capsule(a, b, rng.uniform(0.01, 0.3) if kind != CYL else rng.uniform(0.02, 0.5))
    if kind == BOX:
        return BOX, box(rng.uniform(-1, 1, 3), random_rot(rng), rng.uniform(0.05, 0.6, 3))
    if kind == HALF:
        return HALF, halfspace(rng.uniform(-0.5, 0.5, 3), rng.normal(size=3))
    count = int(rng.integers(4, 40))
    pts = rng.normal(size=(count, 3)) * rng.uniform(0.05, 0.5, 3)
    return HULL, hull(rng.uniform(-0.8, 0.8, 3) + pts @ random_rot(rng).T)


# ---------------------------------------------------------------------------------------------
# An independent oracle: the separating-axis form of the signed distance,
#   sd = max over unit u of L(u),  L(u) = -(h_a(-u) + h_b(u))   (h: support functions),
# every L(u) a lower bound. Searched on a Fibonacci sphere, then refined (Nelder-Mead) from the
# best directions. Used where coal disagrees: coal 3.0.3's EPA is unreliable on cylinders at tight
# tolerances (answers too deep by up to ~1 m, or -DBL_MAX), and its sphere-cylinder penetration
# takes the radial depth even where the cap is nearer (see test_coal_sphere_cylinder_is_wrong).


def _fibonacci(n):
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    th = np.pi * (1 + 5**0.5) * i
    return np.column_stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)])


def support_values(kind, row, d):
    """h(d) for unit directions d (m, 3), radius included."""
    if kind in (CAP, SPH, CYL):
        a, b, r = row[0:3], row[3:6], row[6]
        top = np.maximum(d @ a, d @ b)
        if kind != CYL:
            return top + r
        if np.all(a == b):
            return top + r
        w = (b - a) / np.linalg.norm(b - a)
        return top + r * np.linalg.norm(np.cross(d, w), axis=1)
    if kind == BOX:
        axes = np.stack([row[3:6], row[6:9], row[9:12]])
        return d @ row[0:3] + np.abs(d @ axes.T) @ row[12:15]
    return (d @ hull_points(row).T).max(axis=1)


def oracle_distance(ka, ra, kb, rb, n=20000, starts=6):
    from scipy.optimize import minimize

    def lower(d):
        return -(support_values(ka, ra, -d) + support_values(kb, rb, d))

    dirs = _fibonacci(n)
    values = lower(dirs)
    best = values.max()
    for i in np.argsort(-values)[:starts]:
        u0 = dirs[i]
        e1 = np.cross(u0, [1.0, 0.0, 0.0] if abs(u0[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(u0, e1)

        def f(x, u0=u0, e1=e1, e2=e2):
            u = u0 + x[0] * e1 + x[1] * e2
            return -lower((u / np.linalg.norm(u))[None])[0]

        simplex = np.array([[0.0, 0.0], [0.03, 0.0], [0.0, 0.03]])
        res = minimize(
            f, np.zeros(2), method="Nelder-Mead", options=dict(initial_simplex=simplex, xatol=1e-12, fatol=1e-15, maxiter=3000)
        )
        best = max(best, -res.fun)
    return best


def point_distance(kind, row, p):
    """Signed distance of point p to a shape (through the kernels, as a zero-radius sphere)."""
    return pair_distance(SPH, sphere(p, 0.0), kind, row)


# ---------------------------------------------------------------------------------------------
# Random pairs: coal, and the oracle where coal disagrees

KIND_PAIRS = [(CYL, CAP), (CYL, SPH), (CYL, BOX), (CYL, CYL), (CYL, HALF), (CYL, HULL)]
KIND_PAIRS += [(HULL, CAP), (HULL, SPH), (HULL, BOX), (HULL, HALF), (HULL, HULL)]
COAL_DISAGREES = {}  # (k1, k2) -> [(case, ours, coal, oracle)], reported by the benchmark printout


@pytest.mark.parametrize(("k1", "k2"), KIND_PAIRS)
def test_random_pairs_agree_with_coal(k1, k2):
    rng = np.random.default_rng(7000 + 10 * k1 + k2)
    apart = overlapping = 0
    disagreements = COAL_DISAGREES.setdefault((k1, k2), [])
    disagreements.clear()
    for case in range(300):
        ka, ra = random_shape(rng, k1)
        kb, rb = random_shape(rng, k2)
        ours = pair_distance(ka, ra, kb, rb)
        assert ours == pair_distance(kb, rb, ka, ra)  # bit for bit
        apart += ours > 0
        overlapping += ours < 0
        theirs = coal_distance(ka, ra, kb, rb)
        if abs(ours - theirs) <= coal_tolerance(ka, ra, kb, rb):
            continue
        oracle = oracle_distance(ka, ra, kb, rb)
        disagreements.append((case, ours, theirs, oracle))
        assert ours == pytest.approx(oracle, abs=TOL), (case, ours, theirs, oracle)
    assert apart > 20 and overlapping > 20
    if HULL in (k1, k2) and CYL not in (k1, k2):
        assert not disagreements  # coal is reliable on polytopes
    else:
        assert len(disagreements) <= 30  # coal's EPA on cylinders (see above); the oracle decided each


def test_coal_sphere_cylinder_is_wrong():
    # A point inside a cylinder, 0.05 below cap B and 0.2 inside the side: the shortest way out
    # is through the cap, 0.05 (a translation along the axis by 0.05 + r makes them touch).
    cyl = cylinder([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.3)
    ball = sphere([0.1, 0.0, 0.95], 0.25)
    assert pair_distance(SPH, ball, CYL, cyl) == pytest.approx(-0.05 - 0.25, abs=1e-15)
    moved = sphere([0.1, 0.0, 0.95 + 0.05 + 0.25], 0.25)
    assert pair_distance(SPH, moved, CYL, cyl) == pytest.approx(0.0, abs=1e-15)
    assert oracle_distance(SPH, ball, CYL, cyl) == pytest.approx(-0.30, abs=1e-9)
    assert coal_distance(SPH, ball, CYL, cyl) == pytest.approx(-(0.3 - 0.1) - 0.25, abs=1e-9)  # coal: the radial depth


# ---------------------------------------------------------------------------------------------
# Exact cases


def box_corners(row):
    c, axes, h = row[0:3], np.stack([row[3:6], row[6:9], row[9:12]]), row[12:15]
    return np.array([c + ((2 * np.array(s) - 1) * h) @ axes for s in np.ndindex(2, 2, 2)])


@pytest.mark.parametrize("other", [CAP, SPH, BOX, HALF])
def test_hull_of_a_box_is_the_box(other):
    # geometry's exact box kernels are the oracle for a hull made of a box's corners
    rng = np.random.default_rng(50 + other)
    for _ in range(200):
        _, rbox = random_shape(rng, BOX)
        rhull = hull(box_corners(rbox), length=hull_row_length(8) + 3)  # a longer row than needed
        ko, ro = random_shape(rng, other)
        assert pair_distance(HULL, rhull, ko, ro) == pytest.approx(pair_distance(BOX, rbox, ko, ro), abs=EXACT_TOL)


def test_point_cylinder_closed_form():
    cyl = cylinder([0.0, 0.0, -0.5], [0.0, 0.0, 0.5], 0.2)
    cases = [
        ([0.5, 0.0, 0.0], 0.3),  # side
        ([0.0, 0.0, 0.9], 0.4),  # cap
        ([0.5, 0.0, 0.9], math.hypot(0.3, 0.4)),  # rim
        ([0.0, 0.0, 0.0], -0.2),  # centre: the side is nearer
        ([0.0, 0.0, 0.45], -0.05),  # near the cap inside
        ([0.2, 0.0, 0.1], 0.0),  # on the side
        ([0.2, 0.0, 0.5], 0.0),  # exactly on the rim
        ([0.1, 0.0, 0.5], 0.0),  # on the cap
    ]
    for p, expected in cases:
        for r in (0.0, 0.1):
            assert pair_distance(SPH, sphere(p, r), CYL, cyl) == pytest.approx(expected - r, abs=1e-15)
            assert pair_distance(CAP, sphere(p, r), CYL, cyl) == pytest.approx(expected - r, abs=1e-15)


def test_halfspace_closed_forms():
    plane = halfspace([0.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    # a cylinder tilted by t about y: its lowest point is the lowest cap centre minus r sin t
    for t in (0.0, 0.3, math.pi / 2, 2.0):
        w = np.array([math.sin(t), 0.0, math.cos(t)])
        a = np.array([0.1, 0.2, 0.7])
        cyl = cylinder(a, a + 0.4 * w, 0.25)
        expected = min(a[2], a[2] + 0.4 * w[2]) - 0.25 * abs(math.sin(t))
        assert pair_distance(HALF, plane, CYL, cyl) == pytest.approx(expected, abs=1e-15)
        assert pair_distance(CYL, cyl, HALF, plane) == pair_distance(HALF, plane, CYL, cyl)
    pts = np.array([[0.0, 0.0, 0.3], [1.0, 0.0, -0.2], [0.0, 1.0, 0.5], [0.3, 0.3, 1.0]])
    assert pair_distance(HULL, hull(pts), HALF, plane) == -0.2


def test_parallel_and_coaxial_cylinders():
    z = np.array([0.0, 0.0, 1.0])
    a = cylinder([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.3)
    # side by side, parallel: the axes 0.75 apart, overlapping lengths
    for gap, dz in ((0.15, 0.2), (1e-6, 0.5), (0.0, 0.3), (-0.01, 0.1), (-0.3, 0.0)):
        b = cylinder([0.55 + gap, 0.0, dz], [0.55 + gap, 0.0, dz + 1.0], 0.25)
        assert pair_distance(CYL, a, CYL, b) == pytest.approx(gap, abs=1e-10)
    # coaxial, one above the other
    for gap in (0.2, 1e-7, 0.0, -0.01, -0.3):
        b = cylinder(z * (1.0 + gap), z * (2.0 + gap), 0.1)
        assert pair_distance(CYL, a, CYL, b) == pytest.approx(gap, abs=1e-10)
    # coaxial, one inside the other: out sideways (r1 + r2) or along the axis
    b = cylinder([0.0, 0.0, 0.1], [0.0, 0.0, 0.9], 0.05)
    assert pair_distance(CYL, a, CYL, b) == pytest.approx(-0.35, abs=1e-10)
    b = cylinder([0.0, 0.0, 0.8], [0.0, 0.0, 1.2], 0.5)
    assert pair_distance(CYL, a, CYL, b) == pytest.approx(-0.2, abs=1e-10)
    # parallel axes at right angles to the line joining them, caps touching edge to edge
    b = cylinder([0.6, 0.0, 1.0], [0.6, 0.0, 2.0], 0.3)
    assert pair_distance(CYL, a, CYL, b) == pytest.approx(0.0, abs=1e-10)


def test_cylinder_cap_on_a_box_face():
    top = box(np.array([0.2, -0.1, -0.5]), np.eye(3), np.array([1.0, 1.0, 0.5]))
    for gap in (0.1, 1e-9, 0.0, -1e-9, -0.02, -0.3):
        cyl = cylinder([0.0, 0.0, gap], [0.0, 0.0, gap + 0.6], 0.2)
        assert pair_distance(CYL, cyl, BOX, top) == pytest.approx(gap, abs=1e-10)
        hulled = hull(box_corners(top))
        assert pair_distance(CYL, cyl, HULL, hulled) == pytest.approx(gap, abs=1e-10)
    # a cylinder lying on its side on the face
    for gap in (0.1, 0.0, -0.05):
        cyl = cylinder([-0.3, 0.0, 0.2 + gap], [0.3, 0.0, 0.2 + gap], 0.2)
        assert pair_distance(CYL, cyl, BOX, top) == pytest.approx(gap, abs=1e-10)
    # deep: a thin disc in the middle of a big box leaves through its rim or a face
    disc = cylinder([0.2, -0.1, -0.52], [0.2, -0.1, -0.48], 0.3)
    assert pair_distance(CYL, disc, BOX, top) == pytest.approx(-(0.5 + 0.02), abs=1e-10)


def test_capsule_along_a_cylinder_and_edges():
    cyl = cylinder([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.3)
    for gap in (0.2, 1e-8, 0.0, -0.05):
        cap = capsule([0.4 + gap, 0.0, 0.2], [0.4 + gap, 0.0, 0.8], 0.1)  # parallel to the side
        assert pair_distance(CAP, cap, CYL, cyl) == pytest.approx(gap, abs=1e-10)
        cross = capsule([0.0, -1.0, 1.1 + gap], [0.0, 1.0, 1.1 + gap], 0.1)  # across the cap
        assert pair_distance(CAP, cross, CYL, cyl) == pytest.approx(gap, abs=1e-10)
    # a point exactly on a hull edge and on the cylinder's rim
    tet = hull([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    assert pair_distance(SPH, sphere([0.5, 0.0, 0.0], 0.0), HULL, tet) == 0.0
    assert pair_distance(SPH, sphere([0.5, 0.0, 0.0], 0.1), HULL, tet) == pytest.approx(-0.1, abs=1e-15)
    assert pair_distance(SPH, sphere([0.5, -0.1, 0.0], 0.0), HULL, tet) == pytest.approx(0.1, abs=1e-15)
    assert pair_distance(SPH, sphere([0.3, 0.0, 1.0], 0.05), CYL, cyl) == pytest.approx(-0.05, abs=1e-15)
    # a capsule through the middle of a hull: out sideways by the inradius of the cross-section
    cube = hull(box_corners(box(np.zeros(3), np.eye(3), np.array([0.5, 0.5, 0.5]))))
    through = capsule([0.0, 0.0, -2.0], [0.0, 0.0, 2.0], 0.1)
    assert pair_distance(CAP, through, HULL, cube) == pytest.approx(-0.6, abs=1e-12)


def test_degenerate_cylinder_is_a_sphere():
    rng = np.random.default_rng(3)
    for _ in range(50):
        c = rng.uniform(-0.5, 0.5, 3)
        r = rng.uniform(0.05, 0.3)
        for other in (CAP, SPH, BOX, HALF, CYL, HULL):
            ko, ro = random_shape(rng, other)
            assert pair_distance(CYL, cylinder(c, c, r), ko, ro) == pytest.approx(
                pair_distance(SPH, sphere(c, r), ko, ro), abs=1e-12
            )


# ---------------------------------------------------------------------------------------------
# Symmetry, witnesses, relation


ALL_PAIRS = KIND_PAIRS + [(CAP, CAP), (BOX, BOX), (CAP, BOX), (SPH, HALF)]


@pytest.mark.parametrize(("k1", "k2"), ALL_PAIRS)
def test_symmetry_and_witnesses(k1, k2):
    rng = np.random.default_rng(900 + 10 * k1 + k2)
    out = np.zeros(6)
    back = np.zeros(6)
    for case in range(150):
        ka, ra = random_shape(rng, k1)
        kb, rb = random_shape(rng, k2)
        d = pair_distance(ka, ra, kb, rb)
        assert d == pair_distance(kb, rb, ka, ra)
        assert closest_points(ka, ra, kb, rb, out) == d
        assert closest_points(kb, rb, ka, ra, back) == d
        assert np.array_equal(out[:3], back[3:]) and np.array_equal(out[3:], back[:3])
        pa, pb = out[:3], out[3:]
        assert np.linalg.norm(pa - pb) == pytest.approx(abs(d), abs=1e-9), case
        if ka != HALF:
            assert point_distance(ka, ra, pa) == pytest.approx(0.0, abs=1e-9), case
        if kb != HALF:
            assert point_distance(kb, rb, pb) == pytest.approx(0.0, abs=1e-9), case
        # moving b by pa - pb makes the shapes touch
        moved = rb.copy()
        shift = pa - pb
        if kb == HULL:
            moved[1:4] += shift
            moved[5 : 5 + 3 * int(rb[0])] += np.tile(shift, int(rb[0]))
        else:
            moved[0:3] += shift
            if kb in (CAP, SPH, CYL):
                moved[3:6] += shift
        # (cylinders: GJK's distance converges quadratically in its direction, so to 1e-13 the
        # points themselves are good to ~1e-7 m, tangentially; polytopes: exact)
        assert pair_distance(ka, ra, kb, moved) == pytest.approx(0.0, abs=1e-7 if CYL in (ka, kb) else 1e-9), case


def test_relation_codes():
    assert (Relation.CYLINDER, Relation.HULL) == (8, 9)
    assert Relation.PLANE == 7 and Relation.BOX == 6
    rng = np.random.default_rng(1)
    rows = {k: random_shape(rng, k)[1] for k in (CAP, SPH, BOX, HALF, CYL, HULL)}
    assert relation(CYL, rows[CYL], CAP, rows[CAP]) == Relation.CYLINDER
    assert relation(SPH, rows[SPH], CYL, rows[CYL]) == Relation.CYLINDER
    assert relation(CYL, rows[CYL], BOX, rows[BOX]) == Relation.BOX
    assert relation(HULL, rows[HULL], BOX, rows[BOX]) == Relation.HULL
    assert relation(CYL, rows[CYL], HULL, rows[HULL]) == Relation.HULL
    assert relation(HULL, rows[HULL], HALF, rows[HALF]) == Relation.PLANE
    assert relation(CAP, rows[CAP], SPH, rows[SPH]) == Relation.POINT


# ---------------------------------------------------------------------------------------------
# Micro-benchmark (a printout, not an assertion): ns per call, separated pairs


@njit(cache=True, nogil=True)
def _bench(ka, a, kb, b, repeat):
    total = 0.0
    for _ in range(repeat):
        for i in range(a.shape[0]):
            total += pair_distance(ka, a[i], kb, b[i])
    return total


def test_benchmark_printout(capsys):
    rng = np.random.default_rng(11)
    n = 200
    rows = {}
    for k1, k2 in ((CAP, CAP), (CYL, CAP), (HULL, CAP), (BOX, CAP), (CYL, BOX), (CYL, CYL)):
        a, b = [], []
        while len(a) < n:
            ka, ra = random_shape(rng, k1)
            kb, rb = random_shape(rng, k2)
            rb[0:3] += 2.0  # apart
            if k2 in (CAP, SPH, CYL):
                rb[3:6] += 2.0
            if pair_distance(ka, ra, kb, rb) > 0.0:
                a.append(ra)
                b.append(rb)
        width = max(len(r) for r in a)
        a = np.array([np.pad(r, (0, width - len(r))) for r in a])
        rows[(k1, k2)] = (a, np.array(b))
    names = {CAP: "capsule", CYL: "cylinder", HULL: "hull", BOX: "box"}
    lines = []
    for (k1, k2), (a, b) in rows.items():
        _bench(k1, a, k2, b, 1)
        repeat = 10
        ns = math.inf
        for _ in range(15):  # the best of 15: other work on the machine only slows a run down
            t = time.perf_counter()
            _bench(k1, a, k2, b, repeat)
            ns = min(ns, (time.perf_counter() - t) / (repeat * n) * 1e9)
        lines.append(f"{names[k1]}-{names[k2]} separated: {ns:.0f} ns per call")
    with capsys.disabled():
        print("\n" + "\n".join(lines))
        for pair, found in COAL_DISAGREES.items():
            if found:
                print(f"coal disagreed (oracle decided, ours agreed) on {len(found)} of 300 for kinds {pair}")


# ---------------------------------------------------------------------------------------------
# Convergence of the iterative parts (cylinders), through the module's own bounds


@pytest.mark.parametrize("other", [CAP, BOX, CYL, HULL])
def test_cylinder_iterations_reach_their_tolerance(other):
    from beatguard._core import convex

    rng = np.random.default_rng(40 + other)
    iterations = []
    for _ in range(200):
        _, rc = random_shape(rng, CYL)
        ko, ro = random_shape(rng, other)
        kc, sc = convex._prepare(CYL, tuple(rc[:15]))
        so = ro if other == HULL else tuple(ro[:15])
        status, lb, n, W, A, B, lam, it = convex._gjk(kc, sc, other, so, math.inf)
        if lb > 0.0 and status != convex._GJK_OVERLAP:
            v = sum(lam[i] * np.array(W[i]) for i in range(n))
            # apart: GJK's upper bound |v| and lower bound (what is returned) agree: to 1e-12 m
            # mostly; ~3% stall on rounding first, measured within 5e-11 m
            assert -1e-15 <= np.linalg.norm(v) - lb <= 1e-10  # (rounding: the bounds meet)
            iterations.append(it)
        else:
            hi, lo, nrm, pa, pb = convex._epa(kc, sc, other, so, n, W, A, B)
            assert -1e-15 <= hi - lo <= 1e-10  # the depth (hi, reported) is within this of the truth
    assert max(iterations) <= 100  # of GJK_MAX_ITERATIONS = 200


# ---------------------------------------------------------------------------------------------
# The fast paths: box pairs through GJK, verdicts without EPA


def test_apart_boxes_by_gjk_agree_with_the_closed_form():
    # Two boxes proven apart by GJK take its distance (and witnesses); the closed form (SAT and
    # edge groups) stays for touching and overlapping boxes. Both must agree wherever GJK is used.
    from beatguard._core import convex, geometry

    rng = np.random.default_rng(515)
    apart = overlapping = 0
    out = np.zeros(6)
    for _ in range(600):
        _, ra = random_shape(rng, BOX)
        _, rb = random_shape(rng, BOX)
        d, proven = convex.box_pair_bound(tuple(ra[:15]), tuple(rb[:15]), math.inf)
        closed = geometry._box_box(tuple(ra[:15]), tuple(rb[:15]))
        if proven:
            apart += 1
            assert d == pytest.approx(closed, abs=EXACT_TOL)
            assert pair_distance(BOX, ra, BOX, rb) == pytest.approx(closed, abs=EXACT_TOL)
            assert closest_points(BOX, ra, BOX, rb, out) == pair_distance(BOX, ra, BOX, rb)
            assert np.linalg.norm(out[:3] - out[3:]) == pytest.approx(closed, abs=1e-9)
            assert abs(point_distance(BOX, ra, out[:3])) <= 1e-9 and abs(point_distance(BOX, rb, out[3:])) <= 1e-9
        else:
            overlapping += 1
            assert closed <= 1e-12  # GJK proves every apart pair apart
            assert pair_distance(BOX, ra, BOX, rb) == pytest.approx(closed, abs=EXACT_TOL)  # (the pair in its order)
    assert apart > 100 and overlapping > 100


def _random_pairs(seed, k1, k2, count):
    """`count` random pairs of kinds k1, k2: (ka, ra, kb, rb, their exact distance)."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        ka, ra = random_shape(rng, k1)
        kb, rb = random_shape(rng, k2)
        yield ka, ra, kb, rb, pair_distance(ka, ra, kb, rb)


@pytest.mark.parametrize(("k1", "k2"), [(k1, k2) for k1, k2 in KIND_PAIRS if CYL in (k1, k2) or HULL in (k1, k2)])
def test_a_verdict_needs_no_depth_but_keeps_its_answer(k1, k2):
    # pair_distance_below(margin) is below the margin exactly when the distance is, for every
    # margin (0 and negative included); it equals the distance unless the cores overlap, where
    # it is an upper bound (no EPA).
    from beatguard._core.geometry import pair_distance_below

    shortcut = 0
    for ka, ra, kb, rb, d in _random_pairs(900 + 10 * k1 + k2, k1, k2, 200):
        for margin in (0.01, 0.0, -0.02, 0.3):
            below = pair_distance_below(ka, ra, kb, rb, margin)
            assert (below < margin) == (d < margin), (d, below, margin)
            if below < margin:
                assert below >= d - 1e-12  # an upper bound (or the distance itself)
                shortcut += below > d + 1e-9
    closed_form = (k1, k2) in {(CYL, SPH), (CYL, HALF), (HULL, HALF)}
    assert shortcut > 0 or closed_form  # the shortcut is taken (closed forms are exact anyway)


@pytest.mark.parametrize(("k1", "k2"), [(k1, k2) for k1, k2 in KIND_PAIRS if CYL in (k1, k2) or HULL in (k1, k2)])
def test_a_distance_until_is_exact_below_it_and_a_lower_bound_above_it(k1, k2):
    # pair_distance_until(until): the distance when it is below `until`, else a lower bound of
    # it that is at least `until`, for every `until`, negative ones included (a pruned sweep of
    # a colliding state asks below its negative minimum: GJK's early stop there must not hand a
    # partial simplex to EPA, which then claimed a depth of 0)
    from beatguard._core.geometry import pair_distance_until

    stopped_below_zero = 0
    for ka, ra, kb, rb, d in _random_pairs(1300 + 10 * k1 + k2, k1, k2, 200):
        for until in (d - 0.05, d - 0.005, d + 1e-3, d + 0.05, 0.0, -0.02, 0.3, math.inf):
            got = pair_distance_until(ka, ra, kb, rb, until)
            if d < until:
                assert got == pytest.approx(d, abs=1e-11), (d, got, until)
            else:
                assert until <= got <= d + 1e-11, (d, got, until)
                stopped_below_zero += d < 0 and got < d - 1e-9
    closed_form = (k1, k2) in {(CYL, SPH), (CYL, HALF), (HULL, HALF)}
    assert stopped_below_zero > 0 or closed_form  # penetrations stopped early do occur
