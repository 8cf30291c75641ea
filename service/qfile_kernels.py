"""The compiled text paths of `--q-file` (numba): state text to numbers, reports to JSON lines.

`parse_state_lines` turns lines of state text into numbers in parallel; a line it does not
accept outright is left to the exact parser of `statetext` (the grammar: `statetext.DECIMAL`,
tests/test_statetext.py holds the two to one corpus). `report_json_kernel` writes the reports'
JSON lines from text fragments, its floats by `write_repr` (Python's repr; a number it does not
decide is left to the caller); `qfile.BatchReporter` makes the fragments from the one verdict
object (`schema.verdict_json`'s fields), and tests/test_qfile.py holds the lines to
`json.dumps` of it.

Used by `qfile` only. Its numba cache is beatguard's (`kernel_cache`: this file is one of the
kernel sources, and the cache locator serves it); it is compiled on first use.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange, types
from numba.core import cgutils
from numba.extending import intrinsic

LINE_BLANK = 0  # nothing but whitespace and a comment
LINE_OK = 1  # exactly n_joints finite decimal numbers, parsed
LINE_OTHER = 2  # anything else: an error, or a form left to the caller (e.g. "1_000", "nan")


_strtod = types.ExternalFunction("strtod", types.float64(types.voidptr, types.voidptr))
_memmove = types.ExternalFunction("memmove", types.voidptr(types.voidptr, types.voidptr, types.intp))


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
def _parse_line(buf, start, stop, row, end_ptr, parse):
    """LINE_BLANK / LINE_OK / LINE_OTHER for buf[start:stop] (a line, its '\\n' included); the
    numbers go to `row` (checked only, not converted, unless `parse`). Accepted: decimal numbers
    [+-](digits[.digits]|.digits)[(e|E)[+-]digits] separated by one comma and/or spaces and
    tabs, a comment from '#', a '\\r' before the '\\n'."""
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
        integer = pos
        while buf[pos] == _0:  # leading zeros
            pos += 1
        mark = pos
        pos = _digits(buf, pos)
        magnitude = pos - mark  # digits before the point (leading zeros aside), then + the exponent
        n_digits = pos - integer
        if buf[pos] == _DOT:
            mark = pos + 1
            pos = _digits(buf, mark)
            n_digits += pos - mark
        if n_digits == 0:
            return LINE_OTHER
        if buf[pos] == _E or buf[pos] == _e:
            pos += 1
            sign = 1
            if buf[pos] == _PLUS or buf[pos] == _MINUS:
                sign = -1 if buf[pos] == _MINUS else 1
                pos += 1
            mark = pos
            exponent = 0
            while _0 <= buf[pos] <= _9:
                exponent = min(exponent * 10 + (buf[pos] - _0), 100000)
                pos += 1
            if pos == mark:
                return LINE_OTHER
            magnitude += sign * exponent
        if not _ends_token(buf[pos]) or count == n:
            return LINE_OTHER
        if magnitude > 300:
            return LINE_OTHER  # perhaps too large for a double: Python's float decides
        if parse:
            value = _strtod(_address(buf, first), ep)
            if end_ptr[0] != _base(buf) + pos or not math.isfinite(value):
                return LINE_OTHER  # strtod read otherwise (a locale's decimal comma)
            row[count] = value
        count += 1
        comma_open = False
    if comma_open:
        return LINE_OTHER  # a trailing comma
    if count == 0:
        return LINE_BLANK
    return LINE_OK if count == n else LINE_OTHER


@njit(cache=True, nogil=True, parallel=True)
def parse_state_lines(buf, starts, out_values, out_kind, parse=True):
    """Parse the lines buf[starts[k]:starts[k + 1]] (k < K; `buf` ends with '\\n') in parallel:
    out_kind[k] is LINE_BLANK, LINE_OK (out_values[k] (K, n) holds the numbers) or LINE_OTHER.
    A number is converted by the C library's strtod (correctly rounded, as Python's float);
    with `parse` False the lines are only classified (a number with more than 300 digits
    before the point, exponent included, is LINE_OTHER either way: it may overflow)."""
    n_lines = starts.shape[0] - 1
    n_chunks = min(n_lines, 64)
    for c in prange(n_chunks):
        first = c * n_lines // n_chunks
        last = (c + 1) * n_lines // n_chunks
        end_ptr = np.zeros(1, dtype=np.int64)  # strtod's end pointer
        for k in range(first, last):
            out_kind[k] = _parse_line(buf, starts[k], starts[k + 1], out_values[k], end_ptr, parse)


# Shortest round-trip decimal of a double, as Python's repr writes it ------------------------

_U32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)
_U0 = np.uint64(0)
_U1 = np.uint64(1)
_POW10_HI = np.array([(10**s) >> 64 for s in range(23)], dtype=np.uint64)
_POW10_LO = np.array([(10**s) & (2**64 - 1) for s in range(23)], dtype=np.uint64)
_POW10 = np.array([10**s for s in range(18)], dtype=np.uint64)


@njit(cache=True, nogil=True, inline="always")
def _mul64(a, b):
    """a * b (uint64) as (high, low) 64-bit words."""
    a0 = a & _U32
    a1 = a >> _S32
    b0 = b & _U32
    b1 = b >> _S32
    p00 = a0 * b0
    p01 = a0 * b1
    p10 = a1 * b0
    mid = (p00 >> _S32) + (p01 & _U32) + (p10 & _U32)
    return a1 * b1 + (p01 >> _S32) + (p10 >> _S32) + (mid >> _S32), (p00 & _U32) | (mid << _S32)


@njit(cache=True, nogil=True, inline="always")
def _less(ah, al, bh, bl):
    return ah < bh or (ah == bh and al < bl)


@njit(cache=True, nogil=True)
def _round_digits(m, t, s):
    """N = round(m * 10**s / 2**t) for 1 <= t <= 126, s <= 22, and whether N * 10**-s reads back
    as m * 2**-t (a double with m in [2**52, 2**53), not a power of two). Returns (N, code):
    code 1 reads back, 0 does not, -1 undecided (a tie or a boundary: left to the caller)."""
    ph, pl = _mul64(m, _POW10_LO[s])
    ph += m * _POW10_HI[s]
    ut = np.uint64(t)
    if t > 64:
        q = ph >> (ut - np.uint64(64))
        rh = ph & ((_U1 << (ut - np.uint64(64))) - _U1)
        rl = pl
    elif t == 64:
        q = ph
        rh = _U0
        rl = pl
    else:
        q = (ph << (np.uint64(64) - ut)) | (pl >> ut)
        rh = _U0
        rl = pl & ((_U1 << ut) - _U1)
    if t - 1 >= 64:  # half = 2**(t - 1)
        hh = _U1 << (ut - np.uint64(65))
        hl = _U0
    else:
        hh = _U0
        hl = _U1 << (ut - _U1)
    if rh == hh and rl == hl:
        return q, -1
    if _less(hh, hl, rh, rl):  # round up: the distance is 2**t - r
        q += _U1
        if t >= 64:
            th = _U1 << (ut - np.uint64(64))
            tl = _U0
        else:
            th = _U0
            tl = _U1 << ut
        dl = tl - rl
        dh = th - rh - (_U1 if tl < rl else _U0)
    else:
        dh = rh
        dl = rl
    dh = (dh << _U1) | (dl >> np.uint64(63))  # twice the distance, against 10**s
    dl = dl << _U1
    if dh == _POW10_HI[s] and dl == _POW10_LO[s]:
        return q, -1
    return q, 1 if _less(dh, dl, _POW10_HI[s], _POW10_LO[s]) else 0


@njit(cache=True, nogil=True, inline="always")
def _put_digits(v, n, out, pos):
    """The n decimal digits of v (leading zeros included) at out[pos:pos + n]."""
    ten = np.uint64(10)
    for j in range(pos + n - 1, pos - 1, -1):
        out[j] = np.uint8(v % ten) + _0
        v //= ten


@njit(cache=True, nogil=True)
def write_repr(x, out, pos):
    """Write repr(x) (x finite) into out[pos:]; the new position, or -1 where this fast path does
    not decide (|x| outside [1e-6, 2**52), a power of two, a tie): the caller uses Python's repr."""
    if x == 0.0:
        if math.copysign(1.0, x) < 0:
            out[pos] = _MINUS
            pos += 1
        out[pos] = _0
        out[pos + 1] = _DOT
        out[pos + 2] = _0
        return pos + 3
    a = abs(x)
    if not 1e-6 <= a < 4503599627370496.0:
        return -1
    frac, exponent = math.frexp(a)  # a = frac * 2**exponent, frac in [0.5, 1)
    m = np.uint64(frac * 9007199254740992.0)  # exact: 53 bits
    if m == np.uint64(4503599627370496):
        return -1  # a power of two: its lower neighbour is closer
    t = 53 - exponent
    e10 = int(math.floor(math.log10(a)))
    for _ in range(2):  # make sure that 10**e10 <= a < 10**(e10 + 1) (log10 may be off by one)
        if e10 < -6 or e10 > 15:
            return -1
        n17, code = _round_digits(m, t, 16 - e10)
        if n17 < _POW10[16]:
            e10 -= 1
        elif n17 > _POW10[17]:
            e10 += 1
        else:
            break
    else:
        return -1
    if e10 < -6 or e10 > 15:
        return -1
    # The fewest digits that read back (monotone in the number of digits): most doubles need 16 or 17.
    lo = max(1, e10 + 1)
    n_best = n17
    if code != 1:
        return -1
    k = 17
    if lo <= 16:
        n, c = _round_digits(m, t, 15 - e10)
        if c < 0:
            return -1
        if c == 1:
            k = 16
            n_best = n
            hi = 16
            while lo < hi:
                mid = (lo + hi) // 2
                n, c = _round_digits(m, t, mid - 1 - e10)
                if c < 0:
                    return -1
                if c == 1:
                    hi = mid
                    n_best = n
                else:
                    lo = mid + 1
            k = hi
    decpt = e10 + 1
    if n_best == _POW10[k]:  # rounded up to the next power of ten
        n_best = _POW10[k - 1]
        decpt += 1
    n_sig = k
    ten = np.uint64(10)
    while n_best % ten == _U0:  # trailing zeros dropped
        n_best //= ten
        n_sig -= 1
    if x < 0:
        out[pos] = _MINUS
        pos += 1
    if decpt <= -4 or decpt > 16:  # d.ddde-XX
        _put_digits(n_best, n_sig, out, pos + 1)
        out[pos] = out[pos + 1]
        if n_sig > 1:
            out[pos + 1] = _DOT
            pos += n_sig + 1
        else:
            pos += 1
        exp = decpt - 1
        out[pos] = _e
        out[pos + 1] = _MINUS if exp < 0 else _PLUS
        exp = abs(exp)
        out[pos + 2] = _0 + exp // 10
        out[pos + 3] = _0 + exp % 10
        return pos + 4
    if decpt <= 0:  # 0.000ddd
        out[pos] = _0
        out[pos + 1] = _DOT
        pos += 2
        for _ in range(-decpt):
            out[pos] = _0
            pos += 1
        _put_digits(n_best, n_sig, out, pos)
        return pos + n_sig
    if n_sig <= decpt:  # ddd000.0
        _put_digits(n_best, n_sig, out, pos)
        pos += n_sig
        for _ in range(decpt - n_sig):
            out[pos] = _0
            pos += 1
        out[pos] = _DOT
        out[pos + 1] = _0
        return pos + 2
    _put_digits(n_best // _POW10[n_sig - decpt], decpt, out, pos)  # ddd.ddd
    out[pos + decpt] = _DOT
    _put_digits(n_best % _POW10[n_sig - decpt], n_sig - decpt, out, pos + decpt + 1)
    return pos + n_sig + 1


# JSON lines of batch reports ------------------------------------------------------------

F_HEAD = 0  # + status code: '{"cell": ..., "valid": ..., "status": ..., "min_distance": '
F_MID = 3  # ', "margin": ..., "closest": '
F_NULL = 4  # 'null'
F_COLLISIONS = 5  # ', "collisions": ['
F_LIMITS = 6  # '], "joint_limit_violations": '
F_NO_LIMITS = 7  # '[]'
F_TAIL = 8  # ', "pairs_checked": ..., "elapsed_us": ...}\n'
F_SEP = 9  # ', '
F_PAIR = 10  # + pair index: '{"a": ..., "b": ..., "distance": '; then + n_pairs + relation code: ', "relation": ...}'


@njit(cache=True, nogil=True, inline="always")
def _put(frag, frag_at, f, out, pos):
    n = frag_at[f + 1] - frag_at[f]
    _memmove(_address(out, pos), _address(frag, frag_at[f]), n)
    return pos + n


@njit(cache=True, nogil=True)
def _report_line(
    k,
    status,
    distance,
    pair,
    relation,
    n_hits,
    hits,
    hit_relation,
    hit_distance,
    frag,
    frag_at,
    n_pairs,
    limits,
    limits_at,
    out,
    pos,
):
    """Write state k's JSON line at out[pos:]; the end, or -1 where a number needs Python's repr."""
    pos = _put(frag, frag_at, F_HEAD + status[k], out, pos)
    d = distance[k]
    finite = math.isfinite(d)
    if finite:
        pos = write_repr(d, out, pos)
        if pos < 0:
            return -1
    else:
        pos = _put(frag, frag_at, F_NULL, out, pos)
    pos = _put(frag, frag_at, F_MID, out, pos)
    if pair[k] >= 0:
        pos = _put(frag, frag_at, F_PAIR + pair[k], out, pos)
        if finite:
            pos = write_repr(d, out, pos)
        else:
            pos = _put(frag, frag_at, F_NULL, out, pos)
        pos = _put(frag, frag_at, F_PAIR + n_pairs + relation[k], out, pos)
    else:
        pos = _put(frag, frag_at, F_NULL, out, pos)
    pos = _put(frag, frag_at, F_COLLISIONS, out, pos)
    for m in range(n_hits[k]):
        if m:
            pos = _put(frag, frag_at, F_SEP, out, pos)
        pos = _put(frag, frag_at, F_PAIR + hits[k, m], out, pos)
        pos = write_repr(hit_distance[k, m], out, pos)
        if pos < 0:
            return -1
        pos = _put(frag, frag_at, F_PAIR + n_pairs + hit_relation[k, m], out, pos)
    pos = _put(frag, frag_at, F_LIMITS, out, pos)
    if limits_at[k + 1] > limits_at[k]:
        for j in range(limits_at[k], limits_at[k + 1]):
            out[pos] = limits[j]
            pos += 1
    else:
        pos = _put(frag, frag_at, F_NO_LIMITS, out, pos)
    return _put(frag, frag_at, F_TAIL, out, pos)


@njit(cache=True, nogil=True, parallel=True)
def report_json_kernel(
    status,
    distance,
    pair,
    relation,
    n_hits,
    hits,
    hit_relation,
    hit_distance,
    frag,
    frag_at,
    n_pairs,
    limits,
    limits_at,
    slot_at,
    out,
    line_at,
):
    """The JSON lines of a `report_batch_kernel` result, one after the other in `out`.

    `frag`/`frag_at`: the text fragments (F_* indices); `limits[limits_at[k]:limits_at[k + 1]]`
    state k's joint-limit list (empty: '[]'). State k is first written into its slot
    out[slot_at[k]:slot_at[k + 1]] (an upper bound of its length), then the lines are moved
    together: line k is out[line_at[k]:line_at[k + 1]]. A line with a number that `write_repr`
    leaves to Python's repr is left empty (no line is empty otherwise). Returns their number
    (-1 if a line overran its slot).
    """
    n = status.shape[0]
    ends = np.empty(n, dtype=np.int64)
    for k in prange(n):
        ends[k] = _report_line(
            k,
            status,
            distance,
            pair,
            relation,
            n_hits,
            hits,
            hit_relation,
            hit_distance,
            frag,
            frag_at,
            n_pairs,
            limits,
            limits_at,
            out,
            slot_at[k],
        )
    for k in range(n):
        if ends[k] > slot_at[k + 1]:
            return -1  # a slot was too small (never, by its bound): the caller fails
    pos = 0
    left = 0
    line_at[0] = 0
    for k in range(n):
        if ends[k] < 0:
            left += 1
        else:
            size = ends[k] - slot_at[k]
            _memmove(_address(out, pos), _address(out, slot_at[k]), size)
            pos += size
        line_at[k + 1] = pos
    return left


def warm_up(n_joints: int, n_pairs: int) -> None:
    """Compile (or load) this module's kernels for the argument types `qfile` passes, on empty inputs."""
    i8, i64, f64 = np.int8, np.int64, np.float64
    buf = np.frombuffer(b"0\n", dtype=np.uint8)  # read-only, as the file blocks are
    parse_state_lines(buf, np.array([0, 2], dtype=i64), np.empty((1, n_joints)), np.empty(1, i8), True)
    write_repr(1.5, np.empty(32, dtype=np.uint8), 0)
    empty_text = np.frombuffer(b" ", dtype=np.uint8)
    report_json_kernel(
        np.empty(0, i8),
        np.empty(0, f64),
        np.empty(0, i64),
        np.empty(0, i64),
        np.empty(0, i64),
        np.empty((0, n_pairs), i64),
        np.empty((0, n_pairs), i64),
        np.empty((0, n_pairs)),
        empty_text,
        np.zeros(1, i64),
        n_pairs,
        empty_text,
        np.zeros(1, i64),
        np.zeros(1, i64),
        np.empty(1, np.uint8),
        np.zeros(1, i64),
    )
