"""Compiled batch paths (numba): full reports of many states, and the sweep of a motion.

`report_batch_kernel` gives, for each of many states, everything `detector.check` reports
(MINIMUM mode, the same `kernels.report_kernel` per state), in parallel chunks with one
workspace per chunk. (The state-text parser and the JSON line writer of `--q-file` are the
front end's: `beatguard.service.qfile_kernels`.)
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from . import detection as kernels
from .layout import CHECK_COLLISION, CHECK_JOINT_LIMIT, CHECK_VALID, MODE_MINIMUM, SPHERE_WIDTH


@njit(cache=True, nogil=True, parallel=True)
def report_batch_kernel(
    states,
    joint_i,
    joint_f,
    fixed_frames,
    shape_i,
    shape_f,
    pairs,
    margins,
    out_status,
    out_distance,
    out_pair,
    out_relation,
    out_n_limit,
    out_n_hits,
    out_hits,
    out_hit_relation,
    out_hit_distance,
):
    """Report of every state of `states` (N, n), valid and finite (checked by the caller).

    Per state k: out_status (CheckStatus code: a joint-limit violation wins over a collision),
    out_distance (exact minimum, m; inf without pairs), out_pair (its pair, -1 without),
    out_relation (the closest pair's relation code, -1 without), out_n_limit (joints outside
    their range), out_n_hits (pairs below the margin); out_hits[k, :n_hits] those pairs sorted
    by distance, out_hit_relation and out_hit_distance their relation codes and distances.
    The out_hits arrays are (N, number of pairs).
    """
    n = states.shape[0]
    n_shapes = shape_i.shape[0]
    n_pairs = pairs.shape[0]
    n_chunks = min(n, 64)
    for c in prange(n_chunks):
        start = c * n // n_chunks
        stop = (c + 1) * n // n_chunks
        frames = fixed_frames.copy()
        world = np.zeros((n_shapes, shape_f.shape[1]))
        spheres = np.zeros((n_shapes, SPHERE_WIDTH))
        pair_d = np.empty(n_pairs)
        hits = np.zeros(n_pairs, dtype=np.int64)
        hit_relation = np.zeros(n_pairs, dtype=np.int64)
        hit_distance = np.zeros(n_pairs)
        for k in range(start, stop):
            d, p, n_limit, n_hits, closest = kernels.report_kernel(
                states[k],
                joint_i,
                joint_f,
                shape_i,
                shape_f,
                pairs,
                frames,
                world,
                spheres,
                pair_d,
                MODE_MINIMUM,
                margins,
                hits,
                hit_relation,
                hit_distance,
            )
            out_distance[k] = d
            out_pair[k] = p
            out_relation[k] = closest
            out_n_limit[k] = n_limit
            out_n_hits[k] = n_hits
            for m in range(n_hits):
                out_hits[k, m] = hits[m]
                out_hit_relation[k, m] = hit_relation[m]
                out_hit_distance[k, m] = hit_distance[m]
            if n_limit > 0:
                out_status[k] = CHECK_JOINT_LIMIT
            elif n_hits > 0:
                out_status[k] = CHECK_COLLISION
            else:
                out_status[k] = CHECK_VALID


@njit(cache=True, nogil=True, parallel=True)
def sweep_motion_kernel(
    states,
    joint_i,
    joint_f,
    fixed_frames,
    shape_i,
    shape_f,
    pairs,
    pair_sweep_max,
    margins,
    n_chunks,
    out_status,
    out_distance,
    out_pair,
    out_pair_d,
):
    """The MODE_MINIMUM sweep (`kernels.sweep_pairs`) of the consecutive states of one motion
    (N, n), valid and finite (checked by the caller), in `n_chunks` parallel runs of
    consecutive states: the same out_status, out_distance (exact minimum, m), out_pair as
    `kernels.check_batch_kernel` in MODE_MINIMUM, and `out_pair_d` (N, P) holding every pair's
    exact distance, or a lower bound >= the margin and >= the state's minimum (in a colliding
    state, a shape pair of a run may keep a bound >= its run's exact smallest instead:
    `kernels.minimum_from_bounds`).

    Consecutive states are close (a beat apart), so besides the bounding spheres each pair has
    the bound of the state before: its distance changes by at most sum_j pair_sweep[p, j]
    |dq_j| <= pair_sweep_max[p] sum_j |dq_j| between them (`CellArrays.pair_sweep`), so
    `out_pair_d[k - 1, p] - pair_sweep_max[p] * sum_j |dq_j|` bounds it from below, much more
    tightly than the spheres; and the search starts from the state before's closest pair. A pair
    is computed exactly whenever its bound is below the margin or the running minimum, so
    the minimum and every distance below the margin are exact, as in `check_batch_kernel`.
    """
    n = states.shape[0]
    n_shapes = shape_i.shape[0]
    n_pairs = pairs.shape[0]
    for c in prange(n_chunks):
        start = c * n // n_chunks
        stop = (c + 1) * n // n_chunks
        frames = fixed_frames.copy()
        world = np.zeros((n_shapes, shape_f.shape[1]))
        spheres = np.zeros((n_shapes, SPHERE_WIDTH))
        arg = -1
        for k in range(start, stop):
            q = states[k]
            n_limit = kernels.joint_limit_count(q, joint_f)
            kernels.forward_kinematics(q, joint_i, joint_f, frames)
            kernels.world_shapes_kernel(frames, shape_i, shape_f, world, spheres)
            pair_d = out_pair_d[k]
            step = 0.0
            if k > start:
                for j in range(q.shape[0]):
                    step += abs(q[j] - states[k - 1, j])
            first = arg
            lb_min = np.inf
            for p in range(n_pairs):
                lb = kernels._lower_bound(spheres, pairs[p, 0], pairs[p, 1]) - margins[1 + p]  # a clearance distance
                if k > start:
                    lb = max(lb, out_pair_d[k - 1, p] - pair_sweep_max[p] * step)
                pair_d[p] = lb
                if arg < 0 and -np.inf < lb < lb_min:
                    lb_min = lb
                    first = p
            best, arg = kernels.minimum_from_bounds(shape_i, pairs, world, spheres, pair_d, first, True, margins)
            out_distance[k] = best
            out_pair[k] = arg
            out_status[k] = kernels.status_code(n_limit, best, margins[0])
