"""Compiled certification of motions: a joint-space polyline, a curve or one straight segment
is proven to keep every pair at or above the margin, or its first contact in time is found
(bisection on the pair-sweep bound, `CellArrays.pair_sweep`). numba, scalar code.

Every function here trusts its inputs and allocates nothing per configuration: the scratch
comes from `certify_scratch`, made once per workspace (or per approval). The configurations
it checks go through `detection` (kinematics, world shapes, the pair sweep). Units: m, rad.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .detection import check_kernel, forward_kinematics, sweep_pairs, world_shapes_kernel
from .layout import CERTIFIED, CERTIFY_BUDGET, CERTIFY_COLLISION, CERTIFY_UNPROVEN, MODE_MINIMUM

RESOLUTION = 1e-6  # rad / m: a piece whose largest joint step is below this is not bisected further
POOL_ROWS = 66  # configurations alive in one depth-first bisection: 64 levels, 2^64 resolutions


@njit(cache=True, nogil=True, inline="always")
def _step(qa, qb):
    """The largest joint step |qb_j - qa_j| of a piece (rad / m)."""
    m = 0.0
    for j in range(qa.shape[0]):
        m = max(m, abs(qb[j] - qa[j]))
    return m


@njit(cache=True, nogil=True)
def _uncertified(pair_sweep, sweep_max, qa, qb, da, db, margin, extra):
    """First pair whose clearance along the piece qa -> qb is not proven >= margin, or -1.

    Along the straight segment the distance of pair p changes by at most s_p u from either end
    at parameter u (s_p = sum_j pair_sweep[p, j] |qb_j - qa_j|, `CellArrays.pair_sweep`), so it
    is at least max(da - s_p u, db - s_p (1 - u)) >= (da + db - s_p) / 2. A curved piece stays
    within delta_j of that chord in each joint (`curves.py`: A_j h^2 / 8), which costs at most
    sum_j pair_sweep[p, j] delta_j more: `extra[j]` = 2 delta_j (0 for a straight piece) is
    added to |qb_j - qa_j|. `sweep_max` is the largest entry of `pair_sweep`:
    s_p <= sweep_max * sum_j (|qb_j - qa_j| + extra_j), which proves most pairs without their
    own sum.
    """
    curved = extra.shape[0] > 0  # empty for a straight piece of a polyline
    n = qa.shape[0]
    step = 0.0
    for j in range(n):
        step += abs(qb[j] - qa[j]) + (extra[j] if curved else 0.0)
    coarse = sweep_max * step
    for p in range(pair_sweep.shape[0]):
        if not min(da[p], db[p]) >= margin:  # `not >=`: a NaN is never proven
            return p
        if 0.5 * (da[p] + db[p] - coarse) >= margin:
            continue  # proven by the coarse bound, so by the pair's own
        sweep = 0.0
        for j in range(n):
            r = pair_sweep[p, j]
            if r != 0.0:
                sweep += r * (abs(qb[j] - qa[j]) + (extra[j] if curved else 0.0))
        if not 0.5 * (da[p] + db[p] - sweep) >= margin:
            return p
    return -1


@njit(cache=True, nogil=True)
def _largest(a):
    m = 0.0
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            m = max(m, a[i, j])
    return m


@njit(cache=True, nogil=True, inline="always")
def _largest_1d(a):
    m = 0.0
    for i in range(a.shape[0]):
        m = max(m, a[i])
    return m


@njit(cache=True, nogil=True, inline="always")
def _no_curve(pool_q, pool_u, stack):
    """`_certify`'s curve arguments for a polyline (coeffs, curvature, piece, u_lo, u_hi), all
    empty: views of the scratch, so that a motion check allocates nothing."""
    return (pool_q[:0].reshape((0, pool_q.shape[1], 6)), pool_q[:0], stack[:0].reshape((0,)), pool_u[:0], pool_u[:0])


@njit(cache=True, nogil=True, inline="always")
def _deviation(curvature, c, h, extra):
    """extra[j] = 2 delta_j, delta_j = A_j h^2 / 8 the deviation of polynomial piece c from its
    chord over a part of length h (units of the piece's parameter); 0 for a straight piece."""
    if c < 0:
        for j in range(extra.shape[0]):
            extra[j] = 0.0
        return
    for j in range(extra.shape[0]):
        extra[j] = curvature[c, j] * (h * h / 4.0)


@njit(cache=True, nogil=True, inline="always")
def _evaluate(coeffs, k, u, out):
    """`curves.evaluate`: the positions of polynomial piece k at parameter u (Horner)."""
    for j in range(coeffs.shape[1]):
        c = coeffs[k, j]
        out[j] = c[0] + u * (c[1] + u * (c[2] + u * (c[3] + u * (c[4] + u * c[5]))))


def certify_scratch(n_joints: int, n_pairs: int, budget: int) -> tuple:
    """Scratch of the certification kernels, with a work budget of `budget` new configurations
    per call: (pool_q (POOL_ROWS, n), pool_d (POOL_ROWS, P), pool_u (POOL_ROWS,),
    stack (POOL_ROWS, 2) int64, budget (1,) int64). Its size does not depend on the budget.
    Made once per workspace (or per approval) and passed to every call."""
    return (
        np.empty((POOL_ROWS, n_joints)),
        np.empty((POOL_ROWS, n_pairs)),
        np.empty(POOL_ROWS),
        np.empty((POOL_ROWS, 2), dtype=np.int64),
        np.array([budget], dtype=np.int64),
    )


@njit(cache=True, nogil=True)
def _certify(
    knots,
    knot_d,
    joint_i,
    joint_f,
    shape_i,
    shape_f,
    pairs,
    pair_sweep,
    frames,
    world,
    spheres,
    margins,
    pool_q,
    pool_d,
    pool_u,
    stack,
    budget,
    stop_unproven,
    coeffs,
    curvature,
    piece,
    u_lo,
    u_hi,
):
    """`certify_polyline`; with `stop_unproven`, the first piece unproven down to RESOLUTION ends
    the search (UNPROVEN) instead of being remembered while the rest is searched.

    Curved motion (`certify_curve`): segment k between knots k and k + 1 is the part
    u_lo[k]..u_hi[k] of polynomial piece `piece[k]` of `coeffs` (`curves.Curve`), whose
    curvature bound is `curvature[piece[k]]`; piece -1 is the straight segment. Bisection then
    evaluates the curve, and every piece's sweep includes its deviation from its chord."""
    n = knots.shape[1]
    n_pairs = pairs.shape[0]
    margin = margins[0]  # on clearance distances (`detection.sweep_pairs`)
    limit = budget[0]
    checked = 0
    sweep_max = _largest(pair_sweep)
    extra = u_lo  # a polyline: empty (no deviation), no allocation on the planner's motion checks
    if coeffs.shape[0] > 0:
        extra = np.zeros(n)
    # the first piece left unproven at the resolution: segment, u0, u1, pair, distance
    un_k = -1
    un_u0 = 0.0
    un_u1 = 0.0
    un_p = -1
    un_d = np.inf
    for k in range(knots.shape[0] - 1):
        c = piece[k] if k < piece.shape[0] else -1
        span = u_hi[k] - u_lo[k] if c >= 0 else 0.0
        _deviation(curvature, c, span, extra)
        p = _uncertified(pair_sweep, sweep_max, knots[k], knots[k + 1], knot_d[k], knot_d[k + 1], margin, extra)
        if p < 0:
            continue
        # Bisect this segment depth-first, left half first. The live configurations form a
        # chain from the segment's end (stack[0, 0]) to the left end of the current piece
        # (stack[top - 1, 0]); stack[:, 1] lists the free pool rows. Element loops: an array
        # assignment would copy to a temporary first, and knots may be pool rows 0 and 1.
        for j in range(n):
            pool_q[0, j] = knots[k, j]
            pool_q[1, j] = knots[k + 1, j]
        for j in range(n_pairs):
            pool_d[0, j] = knot_d[k, j]
            pool_d[1, j] = knot_d[k + 1, j]
        pool_u[0] = 0.0
        pool_u[1] = 1.0
        stack[0, 0] = 1
        stack[1, 0] = 0
        top = 2
        n_free = 0
        for r in range(pool_u.shape[0] - 1, 1, -1):
            stack[n_free, 1] = r
            n_free += 1
        while top >= 2:
            a = stack[top - 1, 0]
            b = stack[top - 2, 0]
            _deviation(curvature, c, span * (pool_u[b] - pool_u[a]), extra)
            p = _uncertified(pair_sweep, sweep_max, pool_q[a], pool_q[b], pool_d[a], pool_d[b], margin, extra)
            if p < 0:  # proven: the next piece starts at b
                stack[n_free, 1] = a
                n_free += 1
                top -= 1
                continue
            # Every configuration left of this piece is proven clear or was checked and found
            # clear, so its left end a is not below the margin (the segment's first knot is
            # checked by the caller): a contact shows at the right end b of a piece at the
            # resolution, the first contact in time.
            if _step(pool_q[a], pool_q[b]) + 0.5 * _largest_1d(extra) < RESOLUTION or n_free == 0:
                e = -1
                for q in range(n_pairs):
                    if pool_d[b, q] < margin:
                        e = q
                        break
                if e >= 0:
                    return CERTIFY_COLLISION, k, pool_u[b], e, pool_d[b, e], checked, pool_u[b]
                if un_k < 0:
                    un_k = k
                    un_u0 = pool_u[a]
                    un_u1 = pool_u[b]
                    un_p = p
                    un_d = min(pool_d[a, p], pool_d[b, p])
                    if stop_unproven:
                        return CERTIFY_UNPROVEN, un_k, un_u0, un_p, un_d, checked, un_u1
                stack[n_free, 1] = a
                n_free += 1
                top -= 1
                continue
            if checked >= limit:
                return CERTIFY_BUDGET, k, pool_u[a], p, min(pool_d[a, p], pool_d[b, p]), checked, pool_u[b]
            n_free -= 1
            m = stack[n_free, 1]
            pool_u[m] = 0.5 * (pool_u[a] + pool_u[b])
            if c >= 0:  # on the curve, not on the chord
                _evaluate(coeffs, c, u_lo[k] + span * pool_u[m], pool_q[m])
            else:
                for j in range(n):
                    pool_q[m, j] = 0.5 * (pool_q[a, j] + pool_q[b, j])
            forward_kinematics(pool_q[m], joint_i, joint_f, frames)
            world_shapes_kernel(frames, shape_i, shape_f, world, spheres)
            sweep_pairs(frames, shape_i, shape_f, pairs, world, spheres, pool_d[m], MODE_MINIMUM, margins)
            checked += 1
            stack[top - 1, 0] = m  # the chain ... b, m, a: the left half (a, m) comes next
            stack[top, 0] = a
            top += 1
    if un_k >= 0:
        return CERTIFY_UNPROVEN, un_k, un_u0, un_p, un_d, checked, un_u1
    return CERTIFIED, -1, 0.0, -1, np.inf, checked, 0.0


@njit(cache=True, nogil=True)
def certify_polyline(
    knots,
    knot_d,
    joint_i,
    joint_f,
    shape_i,
    shape_f,
    pairs,
    pair_sweep,
    frames,
    world,
    spheres,
    margins,
    pool_q,
    pool_d,
    pool_u,
    stack,
    budget,
):
    """Prove that the joint-space polyline through `knots` (M, n) keeps every pair >= margin,
    or find its first contact in time.

    `knot_d` (M, P): each knot's pair distances (MODE_MINIMUM sweep: exact, or a lower bound
    >= margin); the first knot must not be below the margin. Segments are searched in order;
    one whose sweep bound does not clear the margin is bisected depth-first, left half first,
    until every piece is proven, or a piece's largest joint step is below RESOLUTION: then a
    right end below the margin is the first contact (COLLISION, located to RESOLUTION), and
    otherwise the piece stays unproven and the search goes on, for a contact later in the
    polyline wins over an unproven piece before it. At most budget[0] new configurations per
    call (scratch from `certify_scratch`).

    Returns (CertifyStatus code, segment index, parameter u in [0, 1] along it, pair index,
    distance, number of configurations checked by the subdivision, u_end); `layout.certification`
    makes it a `Certification`. COLLISION: where (u_end = u), the pair and its distance there.
    UNPROVEN (no contact anywhere, a piece not proven): the first such piece u..u_end, its
    pair and the smaller of its ends' distances. BUDGET: the piece u..u_end being bisected when
    the budget ran out. CERTIFIED: segment -1, u 0, pair -1, distance inf, u_end 0.
    """
    return _certify(
        knots,
        knot_d,
        joint_i,
        joint_f,
        shape_i,
        shape_f,
        pairs,
        pair_sweep,
        frames,
        world,
        spheres,
        margins,
        pool_q,
        pool_d,
        pool_u,
        stack,
        budget,
        False,
        *_no_curve(pool_q, pool_u, stack),
    )


@njit(cache=True, nogil=True)
def certify_curve(
    knots,
    knot_d,
    joint_i,
    joint_f,
    shape_i,
    shape_f,
    pairs,
    pair_sweep,
    frames,
    world,
    spheres,
    margins,
    pool_q,
    pool_d,
    pool_u,
    stack,
    budget,
    coeffs,
    curvature,
    piece,
    u_lo,
    u_hi,
):
    """`certify_polyline` for a curved motion: segment k from knot k to knot k + 1 is the part
    u_lo[k]..u_hi[k] of polynomial piece piece[k] of `coeffs` (M, n, 6) (`curves.Curve`;
    -1: the straight segment), `curvature` (M, n) its bounds (`curves.curvature_bounds`). The
    knots must lie on the curve (knot k at u_lo[k] of its piece, knot k + 1 at u_hi[k]). A
    piece is proven when both ends clear the margin by more than the sweep of its chord step
    plus that of its deviation from the chord (A h^2 / 8 per joint); bisection evaluates the
    curve. The same returns."""
    return _certify(
        knots,
        knot_d,
        joint_i,
        joint_f,
        shape_i,
        shape_f,
        pairs,
        pair_sweep,
        frames,
        world,
        spheres,
        margins,
        pool_q,
        pool_d,
        pool_u,
        stack,
        budget,
        False,
        coeffs,
        curvature,
        piece,
        u_lo,
        u_hi,
    )


@njit(cache=True, nogil=True)
def segment_clear(
    qa,
    qb,
    joint_i,
    joint_f,
    shape_i,
    shape_f,
    pairs,
    pair_sweep,
    frames,
    world,
    spheres,
    margins,
    pool_q,
    pool_d,
    pool_u,
    stack,
    budget,
):
    """Certify the straight joint-space motion qa -> qb (both ends included): returns what
    `certify_polyline` does, COLLISION also when an end is below the margin or outside the
    joint ranges or not finite (segment 0, u 0 or 1 for the end; pair -1 and distance NaN for
    a non-finite end), but a yes/no is all it is for: the first piece unproven at the
    resolution ends the search (UNPROVEN). Scratch from `certify_scratch`."""
    knots = pool_q[:2]  # the search copies a segment's ends into pool rows 0 and 1 anyway
    ends_d = pool_d[:2]
    for e in range(2):
        q = qa if e == 0 else qb
        for j in range(q.shape[0]):
            if not math.isfinite(q[j]):
                return CERTIFY_COLLISION, 0, float(e), -1, np.nan, 0, float(e)
        d, p, n_limit = check_kernel(
            q, joint_i, joint_f, shape_i, shape_f, pairs, frames, world, spheres, ends_d[e], MODE_MINIMUM, margins
        )
        if n_limit > 0 or not d >= margins[0]:
            return CERTIFY_COLLISION, 0, float(e), p, d, 0, float(e)
        for j in range(q.shape[0]):
            knots[e, j] = q[j]
    return _certify(
        knots,
        ends_d,
        joint_i,
        joint_f,
        shape_i,
        shape_f,
        pairs,
        pair_sweep,
        frames,
        world,
        spheres,
        margins,
        pool_q,
        pool_d,
        pool_u,
        stack,
        budget,
        True,
        *_no_curve(pool_q, pool_u, stack),
    )
