"""The hot calls with one argument per cell and one per workspace.

A numba dispatcher call from Python types and unboxes every argument: for the 16 arrays of
one state check that costs about as much as the check itself in compiled code
(docs/BENCHMARKS.md, "Costs quoted by the code"; `beatguard bench detector` measures the
calls). The hot paths
(`detector.state_status`, `detector.check`, OMPL's motion validator) instead pass

- `PackedModel`: the compiled cell's read-only tables (`CellArrays`), one per workspace;
- `PackedScratch`: the workspace's scratch arrays, one per workspace;
- `PackedPools`: the certification scratch (`certificate.certify_scratch`), made on first use;

numba structrefs holding references to the very same arrays (no copies), to entry kernels that
unpack them in compiled code. And they call each entry kernel's compiled entry point for its one
signature (`Direct`), which skips the dispatcher's type resolution.

An entry point does not check its arguments' types, so every caller passes exactly the types
it was compiled for: `Direct` is made from example arguments of those types, and `q` must be a
float64 vector of the cell's length (`detector` checks that before every direct call, and
converts anything else first or refuses it with BadInput). Units: m, rad.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, typeof, types
from numba.experimental import structref

from .certificate import certify_curve, certify_polyline, segment_clear
from .detection import check_batch_kernel, check_kernel, report_kernel
from .layout import MODE_VERDICT

_RO_F2 = types.Array(types.float64, 2, "C", readonly=True)
_RO_F3 = types.Array(types.float64, 3, "C", readonly=True)
_RO_I2 = types.Array(types.int64, 2, "C", readonly=True)
_F1 = types.Array(types.float64, 1, "C")
_F2 = types.Array(types.float64, 2, "C")
_F3 = types.Array(types.float64, 3, "C")
_I1 = types.Array(types.int64, 1, "C")
_I2 = types.Array(types.int64, 2, "C")


class _Packed(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


@structref.register
class _ModelType(_Packed):
    pass


@structref.register
class _ScratchType(_Packed):
    pass


@structref.register
class _PoolsType(_Packed):
    pass


class PackedModel(structref.StructRefProxy):
    """A cell's compiled tables as one kernel argument (read-only arrays, shared with `CellArrays`)."""


class PackedScratch(structref.StructRefProxy):
    """A workspace's scratch arrays as one kernel argument (the workspace's own arrays)."""


class PackedPools(structref.StructRefProxy):
    """The certification scratch of a workspace as one kernel argument (`certificate.certify_scratch`)."""


_MODEL_FIELDS = (
    ("joint_i", _RO_I2),
    ("joint_f", _RO_F2),
    ("shape_i", _RO_I2),
    ("shape_f", _RO_F2),
    ("pairs", _RO_I2),
    ("pair_sweep", _RO_F2),
    ("fixed_frames", _RO_F3),
)
_SCRATCH_FIELDS = (
    ("frames", _F3),
    ("world", _F2),
    ("spheres", _F2),
    ("pair_d", _F1),
    ("hits", _I1),
    ("hit_relation", _I1),
    ("hit_distance", _F1),
)
_POOL_FIELDS = (("pool_q", _F2), ("pool_d", _F2), ("pool_u", _F1), ("stack", _I2), ("budget", _I1))
_MODEL = _ModelType(list(_MODEL_FIELDS))
_SCRATCH = _ScratchType(list(_SCRATCH_FIELDS))
_POOLS = _PoolsType(list(_POOL_FIELDS))
structref.define_boxing(_ModelType, PackedModel)
structref.define_boxing(_ScratchType, PackedScratch)
structref.define_boxing(_PoolsType, PackedPools)


@njit(cache=True, nogil=True)
def _new_model(joint_i, joint_f, shape_i, shape_f, pairs, pair_sweep, fixed_frames):
    m = structref.new(_MODEL)
    m.joint_i = joint_i
    m.joint_f = joint_f
    m.shape_i = shape_i
    m.shape_f = shape_f
    m.pairs = pairs
    m.pair_sweep = pair_sweep
    m.fixed_frames = fixed_frames
    return m


@njit(cache=True, nogil=True)
def _new_scratch(frames, world, spheres, pair_d, hits, hit_relation, hit_distance):
    s = structref.new(_SCRATCH)
    s.frames = frames
    s.world = world
    s.spheres = spheres
    s.pair_d = pair_d
    s.hits = hits
    s.hit_relation = hit_relation
    s.hit_distance = hit_distance
    return s


@njit(cache=True, nogil=True)
def _new_pools(pool_q, pool_d, pool_u, stack, budget):
    p = structref.new(_POOLS)
    p.pool_q = pool_q
    p.pool_d = pool_d
    p.pool_u = pool_u
    p.stack = stack
    p.budget = budget
    return p


def _read_only(a: np.ndarray) -> np.ndarray:
    """`a` as the read-only C-contiguous array type the packed model holds (a view, no copy)."""
    if not a.flags.c_contiguous:
        raise ValueError("compiled tables are C-contiguous")  # frozen() makes them so
    if a.flags.writeable:
        a = a.view()
        a.setflags(write=False)
    return a


def pack_model(arrays) -> PackedModel:
    """The packed tables of a compiled cell (`model.CellArrays`)."""
    return _new_model(
        _read_only(arrays.joint_i),
        _read_only(arrays.joint_f),
        _read_only(arrays.shape_i),
        _read_only(arrays.shape_f),
        _read_only(arrays.pairs),
        _read_only(arrays.pair_sweep),
        _read_only(arrays.fixed_frames),
    )


def pack_scratch(frames, world, spheres, pair_d, hits, hit_relation, hit_distance) -> PackedScratch:
    """The packed scratch of a workspace (its own arrays: writes through the pack are seen in them)."""
    return _new_scratch(frames, world, spheres, pair_d, hits, hit_relation, hit_distance)


def pack_pools(pool_q, pool_d, pool_u, stack, budget) -> PackedPools:
    """The packed certification scratch (`certificate.certify_scratch`'s arrays)."""
    return _new_pools(pool_q, pool_d, pool_u, stack, budget)


@njit(cache=True, nogil=True)
def status_entry(q, m, s, margins):
    """`detection.check_kernel` in MODE_VERDICT: returns (distance, joint-limit count); a state with
    a non-finite value counts as outside the joint ranges and checks nothing."""
    for j in range(q.shape[0]):
        if not math.isfinite(q[j]):
            return np.nan, 1
    d, _, n_limit = check_kernel(
        q, m.joint_i, m.joint_f, m.shape_i, m.shape_f, m.pairs, s.frames, s.world, s.spheres, s.pair_d, MODE_VERDICT, margins
    )
    return d, n_limit


@njit(cache=True, nogil=True)
def report_entry(q, m, s, mode, margins):
    """`detection.report_kernel`: the same returns, the same scratch outputs (in `s`)."""
    return report_kernel(
        q,
        m.joint_i,
        m.joint_f,
        m.shape_i,
        m.shape_f,
        m.pairs,
        s.frames,
        s.world,
        s.spheres,
        s.pair_d,
        mode,
        margins,
        s.hits,
        s.hit_relation,
        s.hit_distance,
    )


@njit(cache=True, nogil=True)
def segment_entry(qa, qb, m, s, p, budget, margins):
    """`certificate.segment_clear` with a work budget of `budget` configurations: the same returns."""
    p.budget[0] = budget
    return segment_clear(
        qa,
        qb,
        m.joint_i,
        m.joint_f,
        m.shape_i,
        m.shape_f,
        m.pairs,
        m.pair_sweep,
        s.frames,
        s.world,
        s.spheres,
        margins,
        p.pool_q,
        p.pool_d,
        p.pool_u,
        p.stack,
        p.budget,
    )


@njit(cache=True, nogil=True)
def batch_entry(states, m, mode, margins, out_status, out_distance, out_pair, out_pair_d):
    """`detection.check_batch_kernel` of `states` (N, n) in `mode`, into the caller's outputs
    (status (N,) int8, distance (N,), pair (N,) int64, pair_d (N, P) or (0, P)), in parallel."""
    check_batch_kernel(
        states,
        m.joint_i,
        m.joint_f,
        m.fixed_frames,
        m.shape_i,
        m.shape_f,
        m.pairs,
        mode,
        margins,
        out_status,
        out_distance,
        out_pair,
        out_pair_d,
    )


@njit(cache=True, nogil=True)
def polyline_entry(knots, knot_d, m, s, p, margins):
    """`certificate.certify_polyline` of `knots` (M, n) with their pair distances `knot_d` (M, P),
    the budget in `p`: the same returns."""
    return certify_polyline(
        knots,
        knot_d,
        m.joint_i,
        m.joint_f,
        m.shape_i,
        m.shape_f,
        m.pairs,
        m.pair_sweep,
        s.frames,
        s.world,
        s.spheres,
        margins,
        p.pool_q,
        p.pool_d,
        p.pool_u,
        p.stack,
        p.budget,
    )


@njit(cache=True, nogil=True)
def curve_entry(knots, knot_d, m, s, p, margins, coeffs, curvature, piece, u_lo, u_hi):
    """`certificate.certify_curve` (the curve's `coeffs`, its `curvature` bounds, each segment's
    piece and parameter range), the budget in `p`: the same returns."""
    return certify_curve(
        knots,
        knot_d,
        m.joint_i,
        m.joint_f,
        m.shape_i,
        m.shape_f,
        m.pairs,
        m.pair_sweep,
        s.frames,
        s.world,
        s.spheres,
        margins,
        p.pool_q,
        p.pool_d,
        p.pool_u,
        p.stack,
        p.budget,
        coeffs,
        curvature,
        piece,
        u_lo,
        u_hi,
    )


def entry_point(kernel, example: tuple):
    """numba's compiled entry point of `kernel` for the types of `example` (a private attribute of
    the dispatcher's overload: `overloads[signature].entry_point`), or None where numba has none."""
    try:
        return kernel.overloads[tuple(typeof(x) for x in example)].entry_point
    except (AttributeError, KeyError, TypeError):
        return None


def _same(a, b) -> bool:
    """Two kernel returns alike, value for value (NaN equal to NaN)."""
    a, b = (a if isinstance(a, tuple) else (a,)), (b if isinstance(b, tuple) else (b,))
    return len(a) == len(b) and all(np.array_equal(x, y, equal_nan=True) for x, y in zip(a, b))


class Direct:
    """A kernel's compiled entry point for the types of `example` (loaded or compiled now).

    Calling it skips the dispatcher: the caller must pass arguments of exactly those types.
    The entry point is numba's private API, so it is checked once, here, on the example: it is
    `call` only when it gives what the dispatcher (the public call) gives; otherwise `call` is
    the dispatcher itself (the same results, with its type resolution on every call) and
    `direct` is False."""

    __slots__ = ("call", "direct")

    def __init__(self, kernel, *example) -> None:
        expected = kernel(*example)
        entry = entry_point(kernel, example)
        self.direct = entry is not None and _same(entry(*example), expected)
        self.call = entry if self.direct else kernel


__all__ = [
    "Direct",
    "PackedModel",
    "PackedPools",
    "PackedScratch",
    "batch_entry",
    "curve_entry",
    "entry_point",
    "pack_model",
    "pack_pools",
    "pack_scratch",
    "polyline_entry",
    "report_entry",
    "segment_entry",
    "status_entry",
]
