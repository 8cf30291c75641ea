"""Compiled batch paths (numba): full reports of many states, and state text to numbers.

`report_batch_kernel` gives, for each of many states, everything `detector.check` reports
(MINIMUM mode, the same `kernels.report_kernel` per state), in parallel chunks with one
workspace per chunk. `parse_state_lines` turns lines of state text into numbers in parallel;
a line it does not accept outright is left to the caller's exact parser.

numba's cache tracks this file only: after editing `kernels.py` or `geometry.py`, delete
`planner/__pycache__/*.nb*` (as for `kernels.py` itself).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange, types
from numba.core import cgutils
from numba.extending import intrinsic

from . import kernels

LINE_BLANK = 0  # nothing but whitespace and a comment
LINE_OK = 1  # exactly n_joints finite decimal numbers, parsed
LINE_OTHER = 2  # anything else: an error, or a form left to the caller (e.g. "1_000", "nan")


@njit(cache=True, nogil=True, parallel=True)
def report_batch_kernel(states, joint_i, joint_f, fixed_frames, shape_i, shape_f, pairs, margin, out_status,
                        out_distance, out_pair, out_relation, out_n_limit, out_n_hits, out_hits, out_hit_relation,
                        out_hit_distance):  # fmt: skip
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
        world = np.zeros((n_shapes, 16))
        spheres = np.zeros((n_shapes, 4))
        pair_d = np.empty(n_pairs)
        hits = np.zeros(n_pairs, dtype=np.int64)
        hit_relation = np.zeros(n_pairs, dtype=np.int64)
        hit_distance = np.zeros(n_pairs)
        for k in range(start, stop):
            d, p, n_limit, n_hits, closest = kernels.report_kernel(
                states[k], joint_i, joint_f, shape_i, shape_f, pairs, frames, world, spheres, pair_d, kernels.MINIMUM,
                margin, hits, hit_relation, hit_distance)  # fmt: skip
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
                out_status[k] = kernels.STATUS_JOINT_LIMIT
            elif n_hits > 0:
                out_status[k] = kernels.STATUS_COLLISION
            else:
                out_status[k] = kernels.STATUS_VALID


_strtod = types.ExternalFunction("strtod", types.float64(types.voidptr, types.voidptr))


@intrinsic
def _address(typingctx, arr, offset):
    """Address of arr[offset] (a 1-d contiguous array) as a void pointer."""
    sig = types.voidptr(arr, offset)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        return builder.bitcast(builder.gep(ary.data, [args[1]]), cgutils.voidptr_t)

    return sig, codegen


@intrinsic
def _base(typingctx, arr):
    """Address of arr[0] as an integer."""
    sig = types.intp(arr)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        return builder.ptrtoint(ary.data, cgutils.intp_t)

    return sig, codegen


_NL, _CR, _TAB, _SPACE, _COMMA, _HASH = 10, 13, 9, 32, 44, 35
_PLUS, _MINUS, _DOT, _E, _e, _0, _9 = 43, 45, 46, 69, 101, 48, 57


@njit(cache=True, nogil=True, inline="always")
def _ends_token(c):
    return c == _SPACE or c == _TAB or c == _COMMA or c == _HASH or c == _NL or c == _CR


@njit(cache=True, nogil=True, inline="always")
def _digits(buf, pos):
    while _0 <= buf[pos] <= _9:
        pos += 1
    return pos


@njit(cache=True, nogil=True)
def _parse_line(buf, start, stop, row, end_ptr):
    """LINE_BLANK / LINE_OK / LINE_OTHER for buf[start:stop] (a line, its '\\n' included);
    the numbers go to `row`. Accepted: decimal numbers [+-](digits[.digits]|.digits)[(e|E)[+-]digits]
    separated by one comma and/or spaces and tabs, a comment from '#', a '\\r' before the '\\n'."""
    n = row.shape[0]
    count = 0
    comma_open = False  # a comma was read after the last number
    pos = start
    ep = _address(end_ptr, 0)
    while pos < stop:
        c = buf[pos]
        if c == _NL or c == _HASH:
            break
        if c == _SPACE or c == _TAB:
            pos += 1
            continue
        if c == _CR:
            if buf[pos + 1] != _NL:
                return LINE_OTHER  # a lone carriage return
            pos += 1
            continue
        if c == _COMMA:
            if comma_open or count == 0:
                return LINE_OTHER  # an empty field
            comma_open = True
            pos += 1
            continue
        first = pos
        if c == _PLUS or c == _MINUS:
            pos += 1
        mark = pos
        pos = _digits(buf, pos)
        n_digits = pos - mark
        if buf[pos] == _DOT:
            mark = pos + 1
            pos = _digits(buf, mark)
            n_digits += pos - mark
        if n_digits == 0:
            return LINE_OTHER
        if buf[pos] == _E or buf[pos] == _e:
            pos += 1
            if buf[pos] == _PLUS or buf[pos] == _MINUS:
                pos += 1
            mark = pos
            pos = _digits(buf, pos)
            if pos == mark:
                return LINE_OTHER
        if not _ends_token(buf[pos]) or count == n:
            return LINE_OTHER
        value = _strtod(_address(buf, first), ep)
        if end_ptr[0] != _base(buf) + pos or not math.isfinite(value):
            return LINE_OTHER  # strtod read otherwise (a locale's decimal comma), or overflow
        row[count] = value
        count += 1
        comma_open = False
    if comma_open:
        return LINE_OTHER  # a trailing comma
    if count == 0:
        return LINE_BLANK
    return LINE_OK if count == n else LINE_OTHER


@njit(cache=True, nogil=True, parallel=True)
def parse_state_lines(buf, starts, out_values, out_kind):
    """Parse the lines buf[starts[k]:starts[k + 1]] (k < K; `buf` ends with '\\n') in parallel:
    out_kind[k] is LINE_BLANK, LINE_OK (out_values[k] (K, n) holds the numbers) or LINE_OTHER.
    A number is converted by the C library's strtod (correctly rounded, as Python's float)."""
    n_lines = starts.shape[0] - 1
    n_chunks = min(n_lines, 64)
    for c in prange(n_chunks):
        first = c * n_lines // n_chunks
        last = (c + 1) * n_lines // n_chunks
        end_ptr = np.zeros(1, dtype=np.int64)  # strtod's end pointer
        for k in range(first, last):
            out_kind[k] = _parse_line(buf, starts[k], starts[k + 1], out_values[k], end_ptr)
