"""Compiled hot path: forward kinematics, world shapes and the pair sweep (numba, scalar code).

Every function here trusts its inputs (checked once in `detector.py`) and allocates nothing
per state: results go into caller-owned workspace arrays. Units: m, rad.

World-shape rows follow the layout of `geometry.py`. Each shape also gets a bounding sphere
(`spheres[s] = cx, cy, cz, R`) so that far-apart pairs are skipped with one distance: the
sphere gap is a lower bound of the exact distance, so skipping never changes a verdict or a
minimum.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .geometry import pair_distance, relation

VERDICT = 0  # stop at the first pair below the margin
MINIMUM = 1  # exact minimum distance, exact distance of every pair below the margin
ALL = 2  # exact distance of every pair

STATUS_VALID = 0
STATUS_COLLISION = 1
STATUS_JOINT_LIMIT = 2


@njit(cache=True, nogil=True)
def forward_kinematics(q, joint_i, joint_f, frames):
    """Fill `frames[child]` (3x4 world poses) for every joint; fixed frames are left as they are."""
    for j in range(q.shape[0]):
        child = joint_i[j, 0]
        a = joint_f[j, 0]
        ca = joint_f[j, 1]
        sa = joint_f[j, 2]
        d = joint_f[j, 3]
        th = joint_f[j, 4]
        if joint_i[j, 1] == 0:
            th += q[j]
        else:
            d += q[j]
        ct = math.cos(th)
        st = math.sin(th)
        if joint_i[j, 2] == 0:  # standard: RotZ(th) TransZ(d) TransX(a) RotX(alpha)
            m00, m01, m02, m03 = ct, -st * ca, st * sa, a * ct
            m10, m11, m12, m13 = st, ct * ca, -ct * sa, a * st
            m20, m21, m22, m23 = 0.0, sa, ca, d
        else:  # modified (Craig): RotX(alpha) TransX(a) RotZ(th) TransZ(d)
            m00, m01, m02, m03 = ct, -st, 0.0, a
            m10, m11, m12, m13 = st * ca, ct * ca, -sa, -sa * d
            m20, m21, m22, m23 = st * sa, ct * sa, ca, ca * d
        p = frames[child - 1]
        c = frames[child]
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
def world_shapes_kernel(frames, shape_i, shape_f, world, spheres):
    """Place every shape in the world (rows of `world`) and compute its bounding sphere."""
    for s in range(shape_i.shape[0]):
        kind = shape_i[s, 0]
        loc = shape_f[s]
        w = world[s]
        fa = frames[shape_i[s, 1]]
        if kind <= 1:  # capsule or sphere
            _point(fa, loc[0], loc[1], loc[2], w, 0)
            _point(frames[shape_i[s, 2]], loc[3], loc[4], loc[5], w, 3)
            w[6] = loc[6]
            dx = w[3] - w[0]
            dy = w[4] - w[1]
            dz = w[5] - w[2]
            spheres[s, 0] = 0.5 * (w[0] + w[3])
            spheres[s, 1] = 0.5 * (w[1] + w[4])
            spheres[s, 2] = 0.5 * (w[2] + w[5])
            spheres[s, 3] = 0.5 * math.sqrt(dx * dx + dy * dy + dz * dz) + loc[6]
        elif kind == 2:  # box
            _point(fa, loc[0], loc[1], loc[2], w, 0)
            _vector(fa, loc[3], loc[4], loc[5], w, 3)
            _vector(fa, loc[6], loc[7], loc[8], w, 6)
            _vector(fa, loc[9], loc[10], loc[11], w, 9)
            w[12] = loc[12]
            w[13] = loc[13]
            w[14] = loc[14]
            spheres[s, 0] = w[0]
            spheres[s, 1] = w[1]
            spheres[s, 2] = w[2]
            spheres[s, 3] = math.sqrt(loc[12] * loc[12] + loc[13] * loc[13] + loc[14] * loc[14])
        else:  # half-space: no finite bound
            _point(fa, loc[0], loc[1], loc[2], w, 0)
            _vector(fa, loc[3], loc[4], loc[5], w, 3)
            spheres[s, 0] = w[0]
            spheres[s, 1] = w[1]
            spheres[s, 2] = w[2]
            spheres[s, 3] = np.inf


@njit(cache=True, nogil=True, inline="always")
def _lower_bound(spheres, i, j):
    ri = spheres[i, 3]
    rj = spheres[j, 3]
    if ri == np.inf or rj == np.inf:
        return -np.inf
    dx = spheres[i, 0] - spheres[j, 0]
    dy = spheres[i, 1] - spheres[j, 1]
    dz = spheres[i, 2] - spheres[j, 2]
    return math.sqrt(dx * dx + dy * dy + dz * dz) - ri - rj


@njit(cache=True, nogil=True)
def joint_limit_count(q, joint_f):
    """Number of joints outside [lower, upper]."""
    n = 0
    for j in range(q.shape[0]):
        if q[j] < joint_f[j, 5] or q[j] > joint_f[j, 6]:
            n += 1
    return n


@njit(cache=True, nogil=True)
def sweep_pairs(shape_i, pairs, world, spheres, pair_d, mode, margin):
    """Distances of the collision-matrix pairs for shapes already placed in `world`.

    Returns (distance, pair index): in VERDICT mode the first pair below `margin` (or
    (inf, -1)) and `pair_d` is not written; otherwise the exact minimum. In MINIMUM mode
    `pair_d[p]` is the exact signed distance of every pair that could be below the margin or
    the minimum, and a lower bound (>= both) for the pairs skipped; in ALL mode it is exact.
    """
    n_pairs = pairs.shape[0]
    if mode == VERDICT:
        for p in range(n_pairs):
            i = pairs[p, 0]
            j = pairs[p, 1]
            if _lower_bound(spheres, i, j) >= margin:
                continue
            d = pair_distance(shape_i[i, 0], world[i], shape_i[j, 0], world[j])
            if d < margin:
                return d, p
        return np.inf, -1
    best = np.inf
    arg = -1
    first = -1
    prune = mode == MINIMUM
    if prune:
        # Start from the pair with the smallest lower bound: usually the closest, so the
        # running minimum prunes most of the others.
        lb_min = np.inf
        for p in range(n_pairs):
            lb = _lower_bound(spheres, pairs[p, 0], pairs[p, 1])
            pair_d[p] = lb
            if -np.inf < lb < lb_min:
                lb_min = lb
                first = p
        if first >= 0:
            i = pairs[first, 0]
            j = pairs[first, 1]
            best = pair_distance(shape_i[i, 0], world[i], shape_i[j, 0], world[j])
            pair_d[first] = best
            arg = first
    for p in range(n_pairs):
        if p == first:
            continue
        if prune:
            lb = pair_d[p]
            if lb >= best and lb >= margin:
                continue  # pair_d[p] keeps the lower bound
        i = pairs[p, 0]
        j = pairs[p, 1]
        d = pair_distance(shape_i[i, 0], world[i], shape_i[j, 0], world[j])
        pair_d[p] = d
        if d < best:
            best = d
            arg = p
    return best, arg


@njit(cache=True, nogil=True)
def check_kernel(q, joint_i, joint_f, shape_i, shape_f, pairs, frames, world, spheres, pair_d, mode, margin):
    """One state: kinematics, shapes, pair sweep. Returns (distance, pair index, joint-limit count).

    In VERDICT mode a joint-limit violation ends the check early (distance NaN, pair -1).
    """
    n_limit = joint_limit_count(q, joint_f)
    if mode == VERDICT and n_limit > 0:
        return np.nan, -1, n_limit
    forward_kinematics(q, joint_i, joint_f, frames)
    world_shapes_kernel(frames, shape_i, shape_f, world, spheres)
    d, p = sweep_pairs(shape_i, pairs, world, spheres, pair_d, mode, margin)
    return d, p, n_limit


@njit(cache=True, nogil=True)
def report_kernel(q, joint_i, joint_f, shape_i, shape_f, pairs, frames, world, spheres, pair_d, mode, margin,
                  hits, hit_relation, hit_distance):  # fmt: skip
    """`check_kernel` plus what a report needs, in one call: returns (distance, pair, joint-limit
    count, number of pairs below the margin, relation code of the closest pair); `hits[:n]`
    gets those pairs sorted by distance, `hit_relation[:n]` and `hit_distance[:n]` their
    relation codes and distances. A state with a non-finite value returns joint-limit count -1
    and checks nothing."""
    for j in range(q.shape[0]):
        if not math.isfinite(q[j]):
            return np.nan, -1, -1, 0, -1
    d, p, n_limit = check_kernel(q, joint_i, joint_f, shape_i, shape_f, pairs, frames, world, spheres, pair_d,
                                 mode, margin)  # fmt: skip
    n = 0
    for k in range(pairs.shape[0]):
        if pair_d[k] < margin:
            # insertion sort by distance: hits are few
            m = n
            while m > 0 and pair_d[hits[m - 1]] > pair_d[k]:
                hits[m] = hits[m - 1]
                m -= 1
            hits[m] = k
            n += 1
    for m in range(n):
        k = hits[m]
        i = pairs[k, 0]
        j = pairs[k, 1]
        hit_relation[m] = relation(shape_i[i, 0], world[i], shape_i[j, 0], world[j])
        hit_distance[m] = pair_d[k]
    closest = -1
    if p >= 0:
        closest = relation(shape_i[pairs[p, 0], 0], world[pairs[p, 0]], shape_i[pairs[p, 1], 0], world[pairs[p, 1]])
    return d, p, n_limit, n, closest


@njit(cache=True, nogil=True, parallel=True)
def check_batch_kernel(states, joint_i, joint_f, fixed_frames, shape_i, shape_f, pairs, mode, margin,
                       out_status, out_distance, out_pair, out_pair_d):  # fmt: skip
    """Many states in parallel chunks, one workspace per chunk.

    out_status[k]: STATUS_VALID / STATUS_COLLISION / STATUS_JOINT_LIMIT (a joint-limit
    violation wins). out_distance[k], out_pair[k]: as `sweep_pairs` returns them (in VERDICT
    mode inf/-1 for a valid state; NaN/-1 for a joint-limit violation). `out_pair_d` (N, P)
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
        world = np.zeros((n_shapes, 16))
        spheres = np.zeros((n_shapes, 4))
        scratch = np.empty(pairs.shape[0])
        for k in range(start, stop):
            pair_d = out_pair_d[k] if keep else scratch
            d, p, n_limit = check_kernel(states[k], joint_i, joint_f, shape_i, shape_f, pairs,
                                         frames, world, spheres, pair_d, mode, margin)  # fmt: skip
            out_distance[k] = d
            out_pair[k] = p
            if n_limit > 0:
                out_status[k] = STATUS_JOINT_LIMIT
            elif d < margin:
                out_status[k] = STATUS_COLLISION
            else:
                out_status[k] = STATUS_VALID


CERTIFIED = 0
CERTIFY_COLLISION = 1  # a configuration on the path is below the margin
CERTIFY_BUDGET = 2  # the subdivision budget ran out before every pair was certified
MIN_WIDTH = 1e-7  # fraction of a segment below which a bisection stops


@njit(cache=True, nogil=True, inline="always")
def _motion(reach, s, qa, qb):
    m = 0.0
    for j in range(qa.shape[0]):
        r = reach[s, j]
        if r != 0.0:
            m += r * abs(qb[j] - qa[j])
    return m


@njit(cache=True, nogil=True)
def _uncertified(pairs, reach, qa, qb, da, db, margin):
    """First pair whose clearance along the straight segment qa -> qb is not proven >= margin, or -1.

    Along the segment every point of shape s moves at most m_s from its place at either end
    (m_s = sum_j reach[s, j] |qb_j - qa_j|), so the pair's distance at parameter u is at least
    max(da - (m_a + m_b) u, db - (m_a + m_b)(1 - u)) >= (da + db - m_a - m_b) / 2.
    """
    for p in range(pairs.shape[0]):
        lo = min(da[p], db[p])
        if lo < margin:
            return p
        i = pairs[p, 0]
        j = pairs[p, 1]
        sweep = _motion(reach, i, qa, qb) + _motion(reach, j, qa, qb)
        if 0.5 * (da[p] + db[p] - sweep) < margin:
            return p
    return -1


@njit(cache=True, nogil=True)
def certify_polyline(knots, knot_d, joint_i, joint_f, shape_i, shape_f, pairs, reach, frames, world, spheres,
                     margin, budget, out):  # fmt: skip
    """Prove that the joint-space polyline through `knots` (M, n) keeps every pair >= margin.

    `knot_d` (M, P): each knot's pair distances (MINIMUM-mode sweep: exact, or a lower bound
    >= margin). Segments whose bound does not clear the margin are bisected, at most `budget`
    new configurations per segment. Returns CERTIFIED, CERTIFY_COLLISION or CERTIFY_BUDGET;
    `out` gets (segment index, parameter u in [0, 1] along it, pair index, distance, number
    of configurations checked by the subdivision).
    """
    n = knots.shape[1]
    n_pairs = pairs.shape[0]
    pool_q = np.empty((budget + 2, n))
    pool_d = np.empty((budget + 2, n_pairs))
    pool_u = np.empty(budget + 2)
    stack = np.empty((2 * budget + 4, 2), dtype=np.int64)
    checked = 0
    for k in range(knots.shape[0] - 1):
        p = _uncertified(pairs, reach, knots[k], knots[k + 1], knot_d[k], knot_d[k + 1], margin)
        if p < 0:
            continue
        # Subdivide this segment depth-first; pool rows 0 and 1 are its ends.
        pool_q[0] = knots[k]
        pool_q[1] = knots[k + 1]
        pool_d[0] = knot_d[k]
        pool_d[1] = knot_d[k + 1]
        pool_u[0] = 0.0
        pool_u[1] = 1.0
        used = 2
        top = 0
        stack[0, 0] = 0
        stack[0, 1] = 1
        top = 1
        while top > 0:
            top -= 1
            a = stack[top, 0]
            b = stack[top, 1]
            p = _uncertified(pairs, reach, pool_q[a], pool_q[b], pool_d[a], pool_d[b], margin)
            if p < 0:
                continue
            # Left halves are searched first and a right half is only reached once its left
            # neighbour is proven clear, so the left end of every interval here is clear
            # (the segment's first knot is checked by the caller). A contact at the right end
            # is located by bisecting down to MIN_WIDTH.
            if pool_u[b] - pool_u[a] < MIN_WIDTH or used == budget + 2:
                e = -1
                for q in range(n_pairs):
                    if pool_d[b, q] < margin:
                        e = q
                        break
                out[0] = k
                out[1] = pool_u[b] if e >= 0 else 0.5 * (pool_u[a] + pool_u[b])
                out[2] = e if e >= 0 else p
                out[3] = pool_d[b, e] if e >= 0 else min(pool_d[a, p], pool_d[b, p])
                out[4] = checked
                return CERTIFY_COLLISION if e >= 0 else CERTIFY_BUDGET
            m = used
            used += 1
            for j in range(n):
                pool_q[m, j] = 0.5 * (pool_q[a, j] + pool_q[b, j])
            pool_u[m] = 0.5 * (pool_u[a] + pool_u[b])
            forward_kinematics(pool_q[m], joint_i, joint_f, frames)
            world_shapes_kernel(frames, shape_i, shape_f, world, spheres)
            sweep_pairs(shape_i, pairs, world, spheres, pool_d[m], MINIMUM, margin)
            checked += 1
            stack[top, 0] = m
            stack[top, 1] = b
            stack[top + 1, 0] = a
            stack[top + 1, 1] = m
            top += 2
    out[4] = checked
    return CERTIFIED


@njit(cache=True, nogil=True)
def segment_clear(qa, qb, joint_i, joint_f, shape_i, shape_f, pairs, reach, frames, world, spheres, ends_d,
                  margin, budget, out):  # fmt: skip
    """Certify the straight joint-space motion qa -> qb (both ends included): CERTIFIED,
    CERTIFY_COLLISION (an end or a configuration between them is below the margin or outside
    the joint ranges) or CERTIFY_BUDGET. `ends_d` (2, P) is scratch for the ends' distances."""
    for e in range(2):
        q = qa if e == 0 else qb
        d, p, n_limit = check_kernel(q, joint_i, joint_f, shape_i, shape_f, pairs, frames, world, spheres,
                                     ends_d[e], MINIMUM, margin)  # fmt: skip
        if n_limit > 0 or d < margin:
            out[0] = 0
            out[1] = float(e)
            out[2] = p
            out[3] = d
            out[4] = 0
            return CERTIFY_COLLISION
    knots = np.empty((2, qa.shape[0]))
    knots[0] = qa
    knots[1] = qb
    return certify_polyline(knots, ends_d, joint_i, joint_f, shape_i, shape_f, pairs, reach, frames, world, spheres,
                            margin, budget, out)  # fmt: skip
