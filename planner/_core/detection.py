"""Compiled detection: forward kinematics, world shapes and the pair sweep (numba, scalar code).

Every function here trusts its inputs (checked once in `detector.py`) and allocates nothing
per state: results go into caller-owned workspace arrays. Units: m, rad.

Tables, rows and codes follow `layout.py` (named columns, compile-time constants). Each shape
also gets a bounding sphere (`spheres[s] = cx, cy, cz, R`) so that far-apart pairs are skipped
with one distance: the sphere gap is a lower bound of the exact distance, so skipping never
changes a verdict or a minimum.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .geometry import pair_distance, pair_distance_below, pair_distance_until, relation
from .layout import (
    AXIS_BOX,
    BOX_AXIS_X,
    BOX_AXIS_Y,
    BOX_AXIS_Z,
    BOX_CENTER,
    BOX_HALF_EXTENTS,
    CHECK_COLLISION,
    CHECK_JOINT_LIMIT,
    CHECK_VALID,
    DH_STANDARD,
    FORM_URDF,
    GROUP_BOX_CENTER,
    GROUP_BOX_HALF,
    GROUP_PLACED,
    GROUP_SPHERE,
    GROUP_SPHERE_CENTER,
    GROUP_SPHERE_RADIUS,
    HULL_CENTER,
    HULL_COUNT,
    HULL_RADIUS,
    HULL_VERTICES,
    JOINT_A,
    JOINT_AXIS,
    JOINT_CHILD,
    JOINT_CONVENTION,
    JOINT_COS_ALPHA,
    JOINT_D,
    JOINT_LOWER,
    JOINT_MIMIC_MULTIPLIER,
    JOINT_MIMIC_OFFSET,
    JOINT_ORIGIN_XYZ,
    JOINT_PARENT,
    JOINT_REVOLUTE,
    JOINT_ROT_COS,
    JOINT_ROT_SIN,
    JOINT_ROT_VERS,
    JOINT_SIN_ALPHA,
    JOINT_SOURCE,
    JOINT_THETA,
    JOINT_TYPE,
    JOINT_UPPER,
    KIND_BOX,
    KIND_CAPSULE,
    KIND_CYLINDER,
    KIND_HALFSPACE,
    KIND_HULL,
    KIND_SPHERE,
    MODE_ALL,
    MODE_MINIMUM,
    MODE_VERDICT,
    PAIR_GROUP_A,
    PAIR_GROUP_B,
    PAIR_RUN_END,
    PLANE_NORMAL,
    PLANE_POINT,
    ROUND_A,
    ROUND_B,
    ROUND_RADIUS,
    SHAPE_FRAME,
    SHAPE_FRAME_B,
    SHAPE_GROUP,
    SHAPE_KIND,
    SPHERE_WIDTH,
)


@njit(cache=True, nogil=True)
def forward_kinematics(q, joint_i, joint_f, frames):
    """Fill `frames[child]` (3x4 world poses) for every joint row; fixed frames are left as they are.

    Rows 0..len(q)-1 are driven by q itself, the rows after them (mimic joints) by
    multiplier * q[source] + offset; each row composes its parent frame with its DH or URDF
    transform (`layout.py`)."""
    n_state = q.shape[0]
    for j in range(joint_i.shape[0]):
        if j < n_state:
            v = q[j]
        else:
            v = joint_f[j, JOINT_MIMIC_MULTIPLIER] * q[joint_i[j, JOINT_SOURCE]] + joint_f[j, JOINT_MIMIC_OFFSET]
        form = joint_i[j, JOINT_CONVENTION]
        if form == FORM_URDF:
            if joint_i[j, JOINT_TYPE] == JOINT_REVOLUTE:  # Origin * Rot(axis, v): Rodrigues, premultiplied
                ct = math.cos(v)
                st = math.sin(v)
                vt = 1.0 - ct
                C, S, V = JOINT_ROT_COS, JOINT_ROT_SIN, JOINT_ROT_VERS
                m00 = ct * joint_f[j, C] + st * joint_f[j, S] + vt * joint_f[j, V]
                m01 = ct * joint_f[j, C + 1] + st * joint_f[j, S + 1] + vt * joint_f[j, V + 1]
                m02 = ct * joint_f[j, C + 2] + st * joint_f[j, S + 2] + vt * joint_f[j, V + 2]
                m10 = ct * joint_f[j, C + 3] + st * joint_f[j, S + 3] + vt * joint_f[j, V + 3]
                m11 = ct * joint_f[j, C + 4] + st * joint_f[j, S + 4] + vt * joint_f[j, V + 4]
                m12 = ct * joint_f[j, C + 5] + st * joint_f[j, S + 5] + vt * joint_f[j, V + 5]
                m20 = ct * joint_f[j, C + 6] + st * joint_f[j, S + 6] + vt * joint_f[j, V + 6]
                m21 = ct * joint_f[j, C + 7] + st * joint_f[j, S + 7] + vt * joint_f[j, V + 7]
                m22 = ct * joint_f[j, C + 8] + st * joint_f[j, S + 8] + vt * joint_f[j, V + 8]
                m03 = joint_f[j, JOINT_ORIGIN_XYZ]
                m13 = joint_f[j, JOINT_ORIGIN_XYZ + 1]
                m23 = joint_f[j, JOINT_ORIGIN_XYZ + 2]
            else:  # Origin * Trans(axis * v)
                C = JOINT_ROT_COS
                m00, m01, m02 = joint_f[j, C], joint_f[j, C + 1], joint_f[j, C + 2]
                m10, m11, m12 = joint_f[j, C + 3], joint_f[j, C + 4], joint_f[j, C + 5]
                m20, m21, m22 = joint_f[j, C + 6], joint_f[j, C + 7], joint_f[j, C + 8]
                m03 = joint_f[j, JOINT_ORIGIN_XYZ] + v * joint_f[j, JOINT_AXIS]
                m13 = joint_f[j, JOINT_ORIGIN_XYZ + 1] + v * joint_f[j, JOINT_AXIS + 1]
                m23 = joint_f[j, JOINT_ORIGIN_XYZ + 2] + v * joint_f[j, JOINT_AXIS + 2]
        else:
            a = joint_f[j, JOINT_A]
            ca = joint_f[j, JOINT_COS_ALPHA]
            sa = joint_f[j, JOINT_SIN_ALPHA]
            d = joint_f[j, JOINT_D]
            th = joint_f[j, JOINT_THETA]
            if joint_i[j, JOINT_TYPE] == JOINT_REVOLUTE:
                th += v
            else:
                d += v
            ct = math.cos(th)
            st = math.sin(th)
            if form == DH_STANDARD:  # standard: RotZ(th) TransZ(d) TransX(a) RotX(alpha)
                m00, m01, m02, m03 = ct, -st * ca, st * sa, a * ct
                m10, m11, m12, m13 = st, ct * ca, -ct * sa, a * st
                m20, m21, m22, m23 = 0.0, sa, ca, d
            else:  # modified (Craig): RotX(alpha) TransX(a) RotZ(th) TransZ(d)
                m00, m01, m02, m03 = ct, -st, 0.0, a
                m10, m11, m12, m13 = st * ca, ct * ca, -sa, -sa * d
                m20, m21, m22, m23 = st * sa, ct * sa, ca, ca * d
        p = frames[joint_i[j, JOINT_PARENT]]
        c = frames[joint_i[j, JOINT_CHILD]]
        for r in range(3):
            p0 = p[r, 0]
            p1 = p[r, 1]
            p2 = p[r, 2]
            c[r, 0] = p0 * m00 + p1 * m10 + p2 * m20
            c[r, 1] = p0 * m01 + p1 * m11 + p2 * m21
            c[r, 2] = p0 * m02 + p1 * m12 + p2 * m22
            c[r, 3] = p0 * m03 + p1 * m13 + p2 * m23 + p[r, 3]


@njit(cache=True, nogil=True, inline="always")
def _point(f, x, y, z, out, k):
    out[k] = f[0, 0] * x + f[0, 1] * y + f[0, 2] * z + f[0, 3]
    out[k + 1] = f[1, 0] * x + f[1, 1] * y + f[1, 2] * z + f[1, 3]
    out[k + 2] = f[2, 0] * x + f[2, 1] * y + f[2, 2] * z + f[2, 3]


@njit(cache=True, nogil=True, inline="always")
def _vector(f, x, y, z, out, k):
    out[k] = f[0, 0] * x + f[0, 1] * y + f[0, 2] * z
    out[k + 1] = f[1, 0] * x + f[1, 1] * y + f[1, 2] * z
    out[k + 2] = f[2, 0] * x + f[2, 1] * y + f[2, 2] * z


@njit(cache=True, nogil=True)
def _place(frames, shape_i, shape_f, world, spheres, s):
    """Place shape s in the world (its row of `world`) and compute its bounding sphere and world-axis box."""
    kind = shape_i[s, SHAPE_KIND]
    loc = shape_f[s]
    w = world[s]
    fa = frames[shape_i[s, SHAPE_FRAME]]
    if kind == KIND_CAPSULE or kind == KIND_SPHERE or kind == KIND_CYLINDER:  # a cylinder lies in its capsule
        A, B, R = ROUND_A, ROUND_B, ROUND_RADIUS
        _point(fa, loc[A], loc[A + 1], loc[A + 2], w, A)
        _point(frames[shape_i[s, SHAPE_FRAME_B]], loc[B], loc[B + 1], loc[B + 2], w, B)
        w[R] = loc[R]
        dx = w[B] - w[A]
        dy = w[B + 1] - w[A + 1]
        dz = w[B + 2] - w[A + 2]
        spheres[s, 0] = 0.5 * (w[A] + w[B])
        spheres[s, 1] = 0.5 * (w[A + 1] + w[B + 1])
        spheres[s, 2] = 0.5 * (w[A + 2] + w[B + 2])
        spheres[s, 3] = 0.5 * math.sqrt(dx * dx + dy * dy + dz * dz) + loc[R]
        spheres[s, AXIS_BOX] = 0.5 * abs(dx) + loc[R]
        spheres[s, AXIS_BOX + 1] = 0.5 * abs(dy) + loc[R]
        spheres[s, AXIS_BOX + 2] = 0.5 * abs(dz) + loc[R]
    elif kind == KIND_BOX:
        C, H = BOX_CENTER, BOX_HALF_EXTENTS
        _point(fa, loc[C], loc[C + 1], loc[C + 2], w, C)
        _vector(fa, loc[BOX_AXIS_X], loc[BOX_AXIS_X + 1], loc[BOX_AXIS_X + 2], w, BOX_AXIS_X)
        _vector(fa, loc[BOX_AXIS_Y], loc[BOX_AXIS_Y + 1], loc[BOX_AXIS_Y + 2], w, BOX_AXIS_Y)
        _vector(fa, loc[BOX_AXIS_Z], loc[BOX_AXIS_Z + 1], loc[BOX_AXIS_Z + 2], w, BOX_AXIS_Z)
        w[H] = loc[H]
        w[H + 1] = loc[H + 1]
        w[H + 2] = loc[H + 2]
        spheres[s, 0] = w[C]
        spheres[s, 1] = w[C + 1]
        spheres[s, 2] = w[C + 2]
        spheres[s, 3] = math.sqrt(loc[H] * loc[H] + loc[H + 1] * loc[H + 1] + loc[H + 2] * loc[H + 2])
        for k in range(3):
            spheres[s, AXIS_BOX + k] = (
                loc[H] * abs(w[BOX_AXIS_X + k]) + loc[H + 1] * abs(w[BOX_AXIS_Y + k]) + loc[H + 2] * abs(w[BOX_AXIS_Z + k])
            )
    elif kind == KIND_HULL:
        n = int(loc[HULL_COUNT])
        w[HULL_COUNT] = loc[HULL_COUNT]
        _point(fa, loc[HULL_CENTER], loc[HULL_CENTER + 1], loc[HULL_CENTER + 2], w, HULL_CENTER)
        w[HULL_RADIUS] = loc[HULL_RADIUS]
        for v in range(n):
            k = HULL_VERTICES + 3 * v
            _point(fa, loc[k], loc[k + 1], loc[k + 2], w, k)
        spheres[s, 0] = w[HULL_CENTER]
        spheres[s, 1] = w[HULL_CENTER + 1]
        spheres[s, 2] = w[HULL_CENTER + 2]
        spheres[s, 3] = loc[HULL_RADIUS]
        for k in range(3):
            spheres[s, AXIS_BOX + k] = loc[HULL_RADIUS]
    else:  # half-space: no finite bound
        P, N = PLANE_POINT, PLANE_NORMAL
        _point(fa, loc[P], loc[P + 1], loc[P + 2], w, P)
        _vector(fa, loc[N], loc[N + 1], loc[N + 2], w, N)
        spheres[s, 0] = w[P]  # a half-space: its point, radius inf, and its normal where a group's sphere goes
        spheres[s, 1] = w[P + 1]
        spheres[s, 2] = w[P + 2]
        spheres[s, 3] = np.inf
        spheres[s, GROUP_SPHERE] = w[N]
        spheres[s, GROUP_SPHERE + 1] = w[N + 1]
        spheres[s, GROUP_SPHERE + 2] = w[N + 2]
        spheres[s, GROUP_SPHERE + 3] = np.inf
        for k in range(3):
            spheres[s, AXIS_BOX + k] = np.inf


@njit(cache=True, nogil=True)
def world_shapes_kernel(frames, shape_i, shape_f, world, spheres):
    """Place every shape in the world (rows of `world`), compute its bounding sphere and its
    group's (`group_spheres`)."""
    for s in range(shape_i.shape[0]):
        _place(frames, shape_i, shape_f, world, spheres, s)
    group_spheres(frames, shape_i, shape_f, spheres)


@njit(cache=True, nogil=True)
def place_groups(frames, shape_i, shape_f, world, spheres):
    """What a pruned sweep needs of a state before any pair: every group's sphere (GROUP_SPHERE).
    A group with a compiled sphere (GROUP_LOCAL) gets it placed by its frame and its shapes are
    left unplaced (GROUP_PLACED 0: `_ensure_placed` places them when a pair of theirs is looked
    at); the shapes of the others are placed now, as by `world_shapes_kernel`."""
    n = shape_i.shape[0]
    radius = shape_f.shape[1] + GROUP_SPHERE_RADIUS
    s = 0
    while s < n:
        e = s + 1
        while e < n and shape_i[e, SHAPE_GROUP] == s:
            e += 1
        compiled = shape_f[s, radius] >= 0.0
        if not compiled:
            for t in range(s, e):
                _place(frames, shape_i, shape_f, world, spheres, t)
        _group_sphere(shape_i, shape_f, frames, spheres, s, e)
        if compiled:
            spheres[s, GROUP_PLACED] = 0.0
        s = e


@njit(cache=True, nogil=True)
def _ensure_placed(frames, shape_i, shape_f, world, spheres, g):
    """Place the shapes of group g (its first shape) if `place_groups` left them unplaced."""
    if spheres[g, GROUP_PLACED] == 0.0:
        n = shape_i.shape[0]
        t = g
        while t < n and shape_i[t, SHAPE_GROUP] == g:
            _place(frames, shape_i, shape_f, world, spheres, t)
            t += 1
        spheres[g, GROUP_PLACED] = 1.0


@njit(cache=True, nogil=True)
def group_spheres(frames, shape_i, shape_f, spheres):
    """Every group's sphere (`_group_sphere`), its shapes all placed (GROUP_PLACED 1)."""
    n = shape_i.shape[0]
    s = 0
    while s < n:
        e = s + 1
        while e < n and shape_i[e, SHAPE_GROUP] == s:
            e += 1
        _group_sphere(shape_i, shape_f, frames, spheres, s, e)
        s = e


@njit(cache=True, nogil=True, inline="always")
def _group_sphere(shape_i, shape_f, frames, spheres, s, e):
    """For the group of shapes s..e-1 (the consecutive shapes of one link, load or obstacle:
    SHAPE_GROUP), placed, a sphere holding its shapes, on its first shape's row (GROUP_SPHERE
    columns): the compiled one (GROUP_LOCAL, in the first shape's frame) placed by that frame
    where there is one; else, for several shapes, centre the mean of their spheres', radius the
    largest distance to it plus their radius; a group of one shape gets that shape's sphere, but
    a half-space (always a group of its own, radius inf) keeps its normal there (`_place`)."""
    G = GROUP_SPHERE
    w = shape_f.shape[1]
    spheres[s, GROUP_PLACED] = 1.0
    loc = shape_f[s]
    if loc[w + GROUP_SPHERE_RADIUS] >= 0.0:
        c = w + GROUP_SPHERE_CENTER
        _point(frames[shape_i[s, SHAPE_FRAME]], loc[c], loc[c + 1], loc[c + 2], spheres[s], G)
        spheres[s, G + 3] = loc[w + GROUP_SPHERE_RADIUS]
    elif e == s + 1:
        if spheres[s, 3] != np.inf:
            for k in range(4):
                spheres[s, G + k] = spheres[s, k]
    else:
        cx = 0.0
        cy = 0.0
        cz = 0.0
        for t in range(s, e):
            cx += spheres[t, 0]
            cy += spheres[t, 1]
            cz += spheres[t, 2]
        m = 1.0 / (e - s)
        cx *= m
        cy *= m
        cz *= m
        r = 0.0
        for t in range(s, e):
            dx = spheres[t, 0] - cx
            dy = spheres[t, 1] - cy
            dz = spheres[t, 2] - cz
            r = max(r, math.sqrt(dx * dx + dy * dy + dz * dz) + spheres[t, 3])
        spheres[s, G] = cx
        spheres[s, G + 1] = cy
        spheres[s, G + 2] = cz
        spheres[s, G + 3] = r


@njit(cache=True, nogil=True, inline="always")
def _above_plane(spheres, col, i, h):
    """Lower bound of the distance of the sphere in columns col.. of row i to the half-space h
    (its point in columns 0..2, its normal in GROUP_SPHERE..): the centre's height minus the radius."""
    G = GROUP_SPHERE
    return (
        (spheres[i, col] - spheres[h, 0]) * spheres[h, G]
        + (spheres[i, col + 1] - spheres[h, 1]) * spheres[h, G + 1]
        + (spheres[i, col + 2] - spheres[h, 2]) * spheres[h, G + 2]
        - spheres[i, col + 3]
    )


@njit(cache=True, nogil=True, inline="always")
def _group_lower_bound(spheres, i, j):
    """The lower bound of every pair of the groups whose first shapes are i and j."""
    G = GROUP_SPHERE
    ri = spheres[i, G + 3]
    rj = spheres[j, G + 3]
    if ri == np.inf or rj == np.inf:
        if ri == np.inf and rj == np.inf:
            return -np.inf
        return _above_plane(spheres, G, j, i) if ri == np.inf else _above_plane(spheres, G, i, j)
    dx = spheres[i, G] - spheres[j, G]
    dy = spheres[i, G + 1] - spheres[j, G + 1]
    dz = spheres[i, G + 2] - spheres[j, G + 2]
    return math.sqrt(dx * dx + dy * dy + dz * dz) - ri - rj


@njit(cache=True, nogil=True, inline="always")
def _box_centre(f, loc, w):
    """World centre of the compiled group box of row `loc` (in frame f; m)."""
    c = w + GROUP_BOX_CENTER
    return (
        f[0, 0] * loc[c] + f[0, 1] * loc[c + 1] + f[0, 2] * loc[c + 2] + f[0, 3],
        f[1, 0] * loc[c] + f[1, 1] * loc[c + 1] + f[1, 2] * loc[c + 2] + f[1, 3],
        f[2, 0] * loc[c] + f[2, 1] * loc[c + 1] + f[2, 2] * loc[c + 2] + f[2, 3],
    )


@njit(cache=True, nogil=True, inline="always")
def _box_half(f, loc, w, ux, uy, uz):
    """Half width of the compiled group box of row `loc` (axes frame f's) projected on the unit axis u (m)."""
    h = w + GROUP_BOX_HALF
    return (
        loc[h] * abs(f[0, 0] * ux + f[1, 0] * uy + f[2, 0] * uz)
        + loc[h + 1] * abs(f[0, 1] * ux + f[1, 1] * uy + f[2, 1] * uz)
        + loc[h + 2] * abs(f[0, 2] * ux + f[1, 2] * uy + f[2, 2] * uz)
    )


@njit(cache=True, nogil=True)
def _group_box_gap(frames, shape_i, shape_f, world, ga, gb):
    """A lower bound of every distance between groups ga and gb (first shapes; m), from their
    compiled boxes (GROUP_LOCAL): the largest gap of their projections on the six face axes of
    the two boxes (a separating axis), or against a half-space the box's height above it; -inf
    when a group has no box (or two half-spaces). Trusted ENCLOSING_SLACK lower."""
    w = shape_f.shape[1]
    ra = shape_f[ga, w + GROUP_SPHERE_RADIUS]
    rb = shape_f[gb, w + GROUP_SPHERE_RADIUS]
    if ra < 0.0 or rb < 0.0:
        if ra < 0.0 and rb < 0.0:
            return -np.inf
        h, g = (ga, gb) if ra < 0.0 else (gb, ga)
        if shape_i[h, SHAPE_KIND] != KIND_HALFSPACE:
            return -np.inf
        P, N = PLANE_POINT, PLANE_NORMAL
        nx, ny, nz = world[h, N], world[h, N + 1], world[h, N + 2]
        f = frames[shape_i[g, SHAPE_FRAME]]
        cx, cy, cz = _box_centre(f, shape_f[g], w)
        height = (cx - world[h, P]) * nx + (cy - world[h, P + 1]) * ny + (cz - world[h, P + 2]) * nz
        return height - _box_half(f, shape_f[g], w, nx, ny, nz) - ENCLOSING_SLACK
    fa = frames[shape_i[ga, SHAPE_FRAME]]
    fb = frames[shape_i[gb, SHAPE_FRAME]]
    la = shape_f[ga]
    lb = shape_f[gb]
    ax, ay, az = _box_centre(fa, la, w)
    bx, by, bz = _box_centre(fb, lb, w)
    dx, dy, dz = ax - bx, ay - by, az - bz
    best = -np.inf
    for k in range(6):
        f = fa if k < 3 else fb
        m = k % 3
        ux, uy, uz = f[0, m], f[1, m], f[2, m]
        gap = abs(dx * ux + dy * uy + dz * uz) - _box_half(fa, la, w, ux, uy, uz) - _box_half(fb, lb, w, ux, uy, uz)
        best = max(best, gap)
    return best - ENCLOSING_SLACK


@njit(cache=True, nogil=True, inline="always")
def _lower_bound(spheres, i, j):
    ri = spheres[i, 3]
    rj = spheres[j, 3]
    if ri == np.inf or rj == np.inf:
        if ri == np.inf and rj == np.inf:
            return -np.inf
        return _above_plane(spheres, 0, j, i) if ri == np.inf else _above_plane(spheres, 0, i, j)
    dx = spheres[i, 0] - spheres[j, 0]
    dy = spheres[i, 1] - spheres[j, 1]
    dz = spheres[i, 2] - spheres[j, 2]
    return math.sqrt(dx * dx + dy * dy + dz * dz) - ri - rj


@njit(cache=True, nogil=True, inline="always")
def _axis_box_gap(spheres, i, j):
    """The largest gap of shapes i and j's world-axis boxes along x, y, z (AXIS_BOX columns,
    about the bounding spheres' centres): a lower bound of their distance (a separating axis)
    for nine additions, far tighter than the spheres for the long, thin shapes of a link's
    cover; -inf with a half-space. It equals the distance of two boxes square to the axes, so
    rounding may put it a few 1e-17 m above the exact value: callers take it ENCLOSING_SLACK
    lower."""
    g = -np.inf
    for k in range(3):
        g = max(g, abs(spheres[i, k] - spheres[j, k]) - spheres[i, AXIS_BOX + k] - spheres[j, AXIS_BOX + k])
    return g


@njit(cache=True, nogil=True)
def joint_limit_count(q, joint_f):
    """Number of joints outside [lower, upper]."""
    n = 0
    for j in range(q.shape[0]):
        if q[j] < joint_f[j, JOINT_LOWER] or q[j] > joint_f[j, JOINT_UPPER]:
            n += 1
    return n


@njit(cache=True, nogil=True)
def sweep_pairs(frames, shape_i, shape_f, pairs, world, spheres, pair_d, mode, margins):
    """Distances of the collision-matrix pairs, the group spheres computed (`place_groups` or
    `world_shapes_kernel`; in MODE_ALL every shape placed): the shapes of a group left unplaced
    are placed (`_ensure_placed`) the first time a pair of theirs gets past its run's bound.

    `margins` (P + 1,) m (`layout` MARGIN_*): margins[0] the margin, margins[1 + p] pair p's
    offset: pair p collides when its distance is below margins[0] + margins[1 + p] (its own
    margin and its links' padding; constant over a run). Every distance here and in `pair_d`
    is a pair's *clearance distance*, its distance less its offset, so that one margin
    decides for every pair (without offsets: the distance itself).

    Returns (clearance distance, pair index): in MODE_VERDICT the first pair below the margin
    (or (inf, -1)) with its `pair_distance_below`, and `pair_d` is not written; otherwise the
    exact minimum. In MODE_MINIMUM
    `pair_d[p]` is the exact clearance distance of every link pair that could be below the margin
    or the minimum (of a run of shape pairs, its smallest: `_minimum_by_runs`), and a lower
    bound for the pairs skipped; in MODE_ALL it is exact.
    """
    n_pairs = pairs.shape[0]
    if mode == MODE_VERDICT:
        margin = margins[0]
        p = 0
        while p < n_pairs:
            end = pairs[p, PAIR_RUN_END]
            ga = pairs[p, PAIR_GROUP_A]
            gb = pairs[p, PAIR_GROUP_B]
            off = margins[1 + p]  # the run's offset
            limit = margin + off  # its pairs' own margin, on their distances
            if _group_lower_bound(spheres, ga, gb) >= limit:  # the run's groups' spheres first,
                p = end
                continue
            if _group_box_gap(frames, shape_i, shape_f, world, ga, gb) >= limit:  # then their boxes
                p = end
                continue
            _ensure_placed(frames, shape_i, shape_f, world, spheres, ga)
            _ensure_placed(frames, shape_i, shape_f, world, spheres, gb)
            for k in range(p, end):
                i = pairs[k, 0]
                j = pairs[k, 1]
                if _lower_bound(spheres, i, j) >= limit:
                    continue
                ki = shape_i[i, SHAPE_KIND]
                kj = shape_i[j, SHAPE_KIND]
                if _cheap_bound(ki, kj, i, j, world, spheres, limit) >= limit:
                    continue
                d = pair_distance_below(ki, world[i], kj, world[j], limit)
                if d < limit:
                    return d - off, k
            p = end
        return np.inf, -1
    if mode == MODE_MINIMUM:
        return _minimum_by_runs(frames, shape_i, shape_f, pairs, world, spheres, pair_d, margins)
    return minimum_from_bounds(shape_i, pairs, world, spheres, pair_d, -1, False, margins)


@njit(cache=True, nogil=True, inline="always")
def minimum_from_bounds(shape_i, pairs, world, spheres, pair_d, first, prune, margins):
    """The exact minimum clearance distance (`sweep_pairs`) and its pair (inf, -1 without pairs),
    from `pair_d` holding a lower bound of every pair's clearance distance (with `prune`; without, every pair is computed):
    `first` (or -1) is computed first, then every pair whose bound is below the margin or the
    running minimum. `pair_d[p]` becomes exact for those and keeps its bound (>= both) for
    the others.

    The shape pairs of two links of several shapes are one run (`PAIR_RUN_END`) whose smallest
    distance is the link pair's; with `prune`, a shape pair whose bound is not below the run's
    smallest exact distance so far is skipped as well (it cannot change the link pair's
    distance): so in a run, only the run's minimum is sure to be exact, and a skipped shape
    pair keeps a bound >= it. In a state clear of the margin that bound is >= the margin and
    the minimum, as above. Before any exact distance, the pair's world-axis boxes (`spheres`,
    AXIS_BOX) and, with a box, the box's face axes, or with a cylinder, its capsule, may
    already put it above what is needed."""
    best = np.inf
    arg = -1
    if first >= 0:
        best = _exact(shape_i, pairs, world, pair_d, first, margins)
        arg = first
    run_end = 0
    run_best = np.inf
    for p in range(pairs.shape[0]):
        if p >= run_end:  # a new run: its best so far is `first` when it holds it
            run_end = pairs[p, PAIR_RUN_END]
            run_best = pair_d[first] if p <= first < run_end else np.inf
        if p == first:
            continue
        if prune:
            run_best, best, arg = _settle(shape_i, pairs, world, spheres, pair_d, p, pair_d[p], run_best, best, arg, margins)
            continue
        run_best, best, arg = _record(pair_d, p, _exact(shape_i, pairs, world, pair_d, p, margins), run_best, best, arg)
    return best, arg


@njit(cache=True, nogil=True, inline="always")
def _exact(shape_i, pairs, world, pair_d, p, margins):
    """Pair p's exact signed clearance distance (m: its distance less its offset `margins[1 + p]`),
    also into `pair_d[p]`."""
    i = pairs[p, 0]
    j = pairs[p, 1]
    d = pair_distance(shape_i[i, SHAPE_KIND], world[i], shape_i[j, SHAPE_KIND], world[j]) - margins[1 + p]
    pair_d[p] = d
    return d


@njit(cache=True, nogil=True, inline="always")
def _record(pair_d, p, d, run_best, best, arg):
    """Pair p's distance `d` (m) into `pair_d`, its run's smallest and the minimum: the new
    (run_best, best, arg)."""
    pair_d[p] = d
    if d < best:
        return min(run_best, d), d, p
    return min(run_best, d), best, arg


@njit(cache=True, nogil=True, inline="always")
def _settle(shape_i, pairs, world, spheres, pair_d, p, lb, run_best, best, arg, margins):
    """One pair of a pruned sweep, `lb` (m) a lower bound of its clearance distance: nothing when
    `lb` cannot lower its run's smallest `run_best` nor the minimum `best` below the margin;
    else a cheap bound (`_cheap_bound`) or the exact clearance distance below what is needed,
    into `pair_d[p]`. Returns the new (run_best, best, arg)."""
    margin = margins[0]
    if lb >= run_best or (lb >= best and lb >= margin):
        return run_best, best, arg  # pair_d[p] keeps a lower bound
    i = pairs[p, 0]
    j = pairs[p, 1]
    ki = shape_i[i, SHAPE_KIND]
    kj = shape_i[j, SHAPE_KIND]
    off = margins[1 + p]
    need = min(max(best, margin), run_best)  # exact below this; above it, a bound will do
    cheap = _cheap_bound(ki, kj, i, j, world, spheres, need + off) - off
    if cheap >= need:
        pair_d[p] = max(cheap, lb)
        return run_best, best, arg
    d = pair_distance_until(ki, world[i], kj, world[j], need + off) - off  # exact below `need`, else a bound above it
    return _record(pair_d, p, d, run_best, best, arg)


@njit(cache=True, nogil=True, inline="always")
def _minimum_by_runs(frames, shape_i, shape_f, pairs, world, spheres, pair_d, margins):
    """MODE_MINIMUM's sweep, run by run (`PAIR_RUN_END`): the same results and `pair_d` contract
    as `minimum_from_bounds` with `prune` (the same exact minimum), at one bound per
    run for the runs that cannot matter.

    First every run's bound (its groups' spheres, kept in `pair_d` at the run's first pair; a
    group of one shape has that shape's sphere); in the run of the smallest, the pair of the
    smallest shape-sphere bound is computed exactly: usually the closest, so the running minimum
    prunes most of the others. Then run by run: a run whose bound is >= the margin and the
    minimum so far is skipped whole (each of its pairs keeps the run's bound, its shapes need not
    be placed), and so is one whose groups' boxes (`_group_box_gap`) raise its bound that far;
    in the others each pair gets the larger of the run's and its own spheres' bound and is
    settled (`_settle`). Every bound and distance is a clearance distance (`sweep_pairs`): the
    run's offset `margins[1 + p]` is taken off each."""
    margin = margins[0]
    n_pairs = pairs.shape[0]
    first = -1
    lb_min = np.inf
    p = 0
    while p < n_pairs:
        end = pairs[p, PAIR_RUN_END]
        lb = _group_lower_bound(spheres, pairs[p, PAIR_GROUP_A], pairs[p, PAIR_GROUP_B]) - margins[1 + p]
        pair_d[p] = lb
        if -np.inf < lb < lb_min:
            lb_min = lb
            first = p
        p = end
    best = np.inf
    arg = -1
    first_end = -1
    if first >= 0:
        first_end = pairs[first, PAIR_RUN_END]
        _ensure_placed(frames, shape_i, shape_f, world, spheres, pairs[first, PAIR_GROUP_A])
        _ensure_placed(frames, shape_i, shape_f, world, spheres, pairs[first, PAIR_GROUP_B])
        if first_end > first + 1:
            run_lb = pair_d[first]
            low = np.inf
            arg = first  # the run's first pair unless another's bound is lower
            for k in range(first, first_end):
                lb = max(run_lb, _lower_bound(spheres, pairs[k, 0], pairs[k, 1]) - margins[1 + k])
                pair_d[k] = lb
                if lb < low:
                    low = lb
                    arg = k
            first = arg
        best = _exact(shape_i, pairs, world, pair_d, first, margins)
        arg = first
    p = 0
    while p < n_pairs:
        end = pairs[p, PAIR_RUN_END]
        run_lb = pair_d[p]
        own = False  # whether each pair still needs its own spheres' bound
        if end == first_end:
            run_best = pair_d[first]  # refined above
        else:
            run_best = np.inf
            ga = pairs[p, PAIR_GROUP_A]
            gb = pairs[p, PAIR_GROUP_B]
            if not (run_lb >= best and run_lb >= margin):  # the groups' boxes before their shapes
                box = _group_box_gap(frames, shape_i, shape_f, world, ga, gb) - margins[1 + p]
                if box > run_lb:
                    run_lb = box
                    pair_d[p] = box
            if run_lb >= best and run_lb >= margin:
                for k in range(p + 1, end):
                    pair_d[k] = run_lb
                p = end
                continue
            own = end > p + 1
            _ensure_placed(frames, shape_i, shape_f, world, spheres, ga)
            _ensure_placed(frames, shape_i, shape_f, world, spheres, gb)
        for k in range(p, end):
            if k == first:
                continue
            lb = pair_d[k]
            if own:
                lb = max(run_lb, _lower_bound(spheres, pairs[k, 0], pairs[k, 1]) - margins[1 + k])
                pair_d[k] = lb
            run_best, best, arg = _settle(shape_i, pairs, world, spheres, pair_d, k, lb, run_best, best, arg, margins)
        p = end
    return best, arg


@njit(cache=True, nogil=True, inline="always")
def _box_interval(w, ax, ay, az):
    """Centre and half width of box row w projected on the unit axis (ax, ay, az)."""
    c = w[BOX_CENTER] * ax + w[BOX_CENTER + 1] * ay + w[BOX_CENTER + 2] * az
    half = 0.0
    for k in range(3):
        u = BOX_AXIS_X + 3 * k
        half += w[BOX_HALF_EXTENTS + k] * abs(w[u] * ax + w[u + 1] * ay + w[u + 2] * az)
    return c, half


@njit(cache=True, nogil=True, inline="always")
def _shape_interval(kind, w, ax, ay, az):
    """Centre and half width of a bounded shape's projection on a unit axis (a hull's: of its sphere)."""
    if kind == KIND_BOX:
        return _box_interval(w, ax, ay, az)
    if kind == KIND_HULL:
        return w[HULL_CENTER] * ax + w[HULL_CENTER + 1] * ay + w[HULL_CENTER + 2] * az, w[HULL_RADIUS]
    pa = w[ROUND_A] * ax + w[ROUND_A + 1] * ay + w[ROUND_A + 2] * az
    pb = w[ROUND_B] * ax + w[ROUND_B + 1] * ay + w[ROUND_B + 2] * az
    return 0.5 * (pa + pb), 0.5 * abs(pa - pb) + w[ROUND_RADIUS]


@njit(cache=True, nogil=True, inline="always")
def _slab_gap(ki, wi, kj, wj, b):
    """Largest gap between the projections of shapes i and j on the three axes of the box that
    is shape b of the two (0: i, 1: j): a lower bound of their distance (a separating axis)."""
    wb = wi if b == 0 else wj
    best = -np.inf
    for k in range(3):
        u = BOX_AXIS_X + 3 * k
        ax, ay, az = wb[u], wb[u + 1], wb[u + 2]
        ci, hi = _shape_interval(ki, wi, ax, ay, az)
        cj, hj = _shape_interval(kj, wj, ax, ay, az)
        best = max(best, abs(ci - cj) - hi - hj)
    return best


@njit(cache=True, nogil=True, inline="always")
def _slab_bound(ki, wi, kj, wj):
    """A cheap lower bound of the distance of a pair with a box and no half-space (-inf for
    others): the largest gap of the two projections on a box's face axes. A box's bounding
    sphere is loose (an upper arm's is 0.28 m for a 0.06 m thick link); this bound is as tight
    as the box's own extent along its faces, at a tenth of an exact box distance's cost."""
    if ki == KIND_HALFSPACE or kj == KIND_HALFSPACE:
        return -np.inf
    if ki == KIND_BOX:
        gap = _slab_gap(ki, wi, kj, wj, 0)
        if kj == KIND_BOX:
            gap = max(gap, _slab_gap(ki, wi, kj, wj, 1))
        return gap
    if kj == KIND_BOX:
        return _slab_gap(ki, wi, kj, wj, 1)
    return -np.inf


# m: the enclosing capsule's distance is a lower bound of the cylinder's in exact arithmetic;
# the two are computed by different formulas, so where they coincide (a cylinder lying flat on
# a plane) rounding may put the capsule's a few 1e-17 m above: it is trusted only this much lower.
ENCLOSING_SLACK = 1e-9


@njit(cache=True, nogil=True, inline="always")
def _enclosing(kind):
    """The kind of a closed-form solid that holds a shape of `kind` with the same row: a
    cylinder lies in the capsule of its axis and radius, so their distance is a lower bound of
    the cylinder's (signed distances only shrink when a solid grows), at a closed form's cost."""
    return KIND_CAPSULE if kind == KIND_CYLINDER else kind


@njit(cache=True, nogil=True, inline="always")
def _cheap_bound(ki, kj, i, j, world, spheres, need):
    """The first of the cheap lower bounds of pair (i, j)'s distance that reaches `need` (m),
    or -inf: the world-axis boxes, then with a box its face axes, then with a cylinder its
    enclosing capsule (each trusted ENCLOSING_SLACK lower). The pair sweep takes it before any
    exact distance, in a verdict (`need` the margin) as in a minimum."""
    lb = _axis_box_gap(spheres, i, j) - ENCLOSING_SLACK
    if lb >= need:
        return lb
    if ki == KIND_BOX or kj == KIND_BOX:
        lb = _slab_bound(ki, world[i], kj, world[j]) - ENCLOSING_SLACK
        if lb >= need:
            return lb  # a face axis of a box separates them
    if ki == KIND_CYLINDER or kj == KIND_CYLINDER:
        lb = pair_distance(_enclosing(ki), world[i], _enclosing(kj), world[j]) - ENCLOSING_SLACK
        if lb >= need:
            return lb  # the enclosing capsule is clear, so is the cylinder
    return -np.inf


@njit(cache=True, nogil=True)
def check_kernel(q, joint_i, joint_f, shape_i, shape_f, pairs, frames, world, spheres, pair_d, mode, margins):
    """One state: kinematics, shapes, pair sweep. Returns (clearance distance (`sweep_pairs`: the
    distance less the pair's offset in `margins`), pair index, joint-limit count).

    In MODE_VERDICT a joint-limit violation ends the check early (distance NaN, pair -1).
    """
    n_limit = joint_limit_count(q, joint_f)
    if mode == MODE_VERDICT and n_limit > 0:
        return np.nan, -1, n_limit
    forward_kinematics(q, joint_i, joint_f, frames)
    if mode == MODE_ALL:
        world_shapes_kernel(frames, shape_i, shape_f, world, spheres)
    else:  # the shapes of the groups no pair gets close to are never placed
        place_groups(frames, shape_i, shape_f, world, spheres)
    d, p = sweep_pairs(frames, shape_i, shape_f, pairs, world, spheres, pair_d, mode, margins)
    return d, p, n_limit


@njit(cache=True, nogil=True)
def report_kernel(
    q, joint_i, joint_f, shape_i, shape_f, pairs, frames, world, spheres, pair_d, mode, margins, hits, hit_relation, hit_distance
):
    """`check_kernel` plus what a report needs, in one call: returns (distance, pair, joint-limit
    count, number of pairs below the margin (of a run, its closest shape pair only: one per
    link pair), relation code of the closest pair); `hits[:n]`
    gets those pairs sorted by distance, `hit_relation[:n]` and `hit_distance[:n]` their
    relation codes and clearance distances (`sweep_pairs`). A state with a non-finite value
    returns joint-limit count -1 and checks nothing."""
    for j in range(q.shape[0]):
        if not math.isfinite(q[j]):
            return np.nan, -1, -1, 0, -1
    d, p, n_limit = check_kernel(q, joint_i, joint_f, shape_i, shape_f, pairs, frames, world, spheres, pair_d, mode, margins)
    margin = margins[0]
    n = 0
    k = 0 if not d >= margin else pairs.shape[0]  # a state clear of the margin has no pair below it
    while k < pairs.shape[0]:
        end = pairs[k, PAIR_RUN_END]
        low = k  # a run's closest shape pair stands for its link pair (the only sure-exact one)
        for r in range(k + 1, end):
            if pair_d[r] < pair_d[low]:
                low = r
        if pair_d[low] < margin:
            # insertion sort by distance: hits are few
            m = n
            while m > 0 and pair_d[hits[m - 1]] > pair_d[low]:
                hits[m] = hits[m - 1]
                m -= 1
            hits[m] = low
            n += 1
        k = end
    for m in range(n):
        k = hits[m]
        i = pairs[k, 0]
        j = pairs[k, 1]
        hit_relation[m] = relation(shape_i[i, SHAPE_KIND], world[i], shape_i[j, SHAPE_KIND], world[j])
        hit_distance[m] = pair_d[k]
    closest = -1
    if p >= 0:
        i = pairs[p, 0]
        j = pairs[p, 1]
        closest = relation(shape_i[i, SHAPE_KIND], world[i], shape_i[j, SHAPE_KIND], world[j])
    return d, p, n_limit, n, closest


@njit(cache=True, nogil=True, parallel=True)
def check_batch_kernel(
    states, joint_i, joint_f, fixed_frames, shape_i, shape_f, pairs, mode, margins, out_status, out_distance, out_pair, out_pair_d
):
    """Many states in parallel chunks, one workspace per chunk.

    out_status[k]: CHECK_VALID / CHECK_COLLISION / CHECK_JOINT_LIMIT (a joint-limit
    violation wins). out_distance[k], out_pair[k]: as `sweep_pairs` returns them (in
    MODE_VERDICT inf/-1 for a valid state; NaN/-1 for a joint-limit violation). `out_pair_d` (N, P)
    keeps every state's pair distances (as `sweep_pairs` leaves them); pass shape (0, P) to
    keep none.
    """
    n = states.shape[0]
    keep = out_pair_d.shape[0] == n
    n_shapes = shape_i.shape[0]
    n_chunks = min(n, 256)
    for c in prange(n_chunks):
        start = c * n // n_chunks
        stop = (c + 1) * n // n_chunks
        frames = fixed_frames.copy()
        world = np.zeros((n_shapes, shape_f.shape[1]))
        spheres = np.zeros((n_shapes, SPHERE_WIDTH))
        scratch = np.empty(pairs.shape[0])
        for k in range(start, stop):
            pair_d = out_pair_d[k] if keep else scratch
            d, p, n_limit = check_kernel(
                states[k], joint_i, joint_f, shape_i, shape_f, pairs, frames, world, spheres, pair_d, mode, margins
            )
            out_distance[k] = d
            out_pair[k] = p
            out_status[k] = status_code(n_limit, d, margins[0])


@njit(cache=True, nogil=True, inline="always")
def status_code(n_limit, d, margin):
    """CheckStatus code of a state with `n_limit` joints outside their range and minimum `d` (m)."""
    if n_limit > 0:
        return CHECK_JOINT_LIMIT
    if d < margin:
        return CHECK_COLLISION
    return CHECK_VALID
