"""The detector: is a state of a cell collision-free, and how close is it?

Free functions over a compiled `Cell` and a reusable `Workspace` made from it (one per
thread, `cell.workspace()`, as pinocchio's `model.createData()`), with the query's options
(`QueryOptions`: a padded margin, the mode) apart from both:

    cell = load_cell("dual-ur5")
    ws = cell.workspace()
    verdict = check(cell, q, workspace=ws)    # one state, full report
    status = state_status(cell, q, ws)        # one state, fastest path (planner callbacks)
    batch = check_batch(cell, states)         # many states, parallel (per-thread scratch of its own)

Without a workspace, a call takes this thread's (`workspace_for(cell)`), a convenience for
callers outside the hot paths.

States are joint vectors in the cell's state-vector order: radians for revolute joints,
metres for prismatic ones. Distances are signed surface distances in metres (negative =
penetration depth); a pair collides when its distance is below its margin: `cell.margin`, or
the pair's own (`[[collision.margin]]`, padding, a query's `margins`: `beatguard.margins`). A
report's `min_distance` and `margin` are then the deciding pair's: the pair least clear of its
own margin (without margins of their own, the closest pair and the cell's margin).
"""

from __future__ import annotations

import math
import threading
import time
import weakref
from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple

import numpy as np

from ._core import certificate, detection, kernel_cache, packed, warmup
from ._core.geometry import Relation, closest_points, relation
from ._core.layout import (
    BOX_AXIS_X,
    BOX_AXIS_Y,
    BOX_AXIS_Z,
    BOX_CENTER,
    BOX_HALF_EXTENTS,
    CHECK_COLLISION,
    CHECK_JOINT_LIMIT,
    CHECK_VALID,
    HULL_COUNT,
    HULL_VERTICES,
    JOINT_LOWER,
    JOINT_UPPER,
    MODE_ALL,
    MODE_MINIMUM,
    PLANE_NORMAL,
    PLANE_POINT,
    ROUND_A,
    ROUND_B,
    ROUND_RADIUS,
    SHAPE_KIND,
    SPHERE_WIDTH,
    ShapeKind,
)
from .errors import BadInput
from .margins import is_plain, margin_table
from .model import Cell
from .options import CheckMode, QueryOptions
from .validation import validate_state, validate_states


class CheckStatus(IntEnum):
    """Verdict of one state (codes shared with the batch kernel)."""

    VALID = CHECK_VALID
    COLLISION = CHECK_COLLISION
    JOINT_LIMIT = CHECK_JOINT_LIMIT

    @property
    def label(self) -> str:
        return self.name.lower()

    def __str__(self) -> str:
        return self.label


class PairResult(NamedTuple):
    """One checked pair: shape names, signed surface distance (m), the axes' relation class
    (the paper's classes for two capsules; other pairs name a kind), and for a link with
    several shapes the index of the shape that gave the distance (`a_shape`, `b_shape`; -1
    for a link, load or obstacle of one shape). `margin` (m): the pair's own margin where it
    has one (`[[collision.margin]]`, padding, a query's `margins`: `beatguard.margins`), NaN
    where it is the query's margin."""

    a: str
    b: str
    distance: float
    relation: Relation
    a_shape: int = -1
    b_shape: int = -1
    margin: float = math.nan

    def as_dict(self) -> dict:
        out = {"a": self.a, "b": self.b, "distance": self.distance, "relation": self.relation.label}
        if self.a_shape >= 0:
            out["a_shape"] = self.a_shape
        if self.b_shape >= 0:
            out["b_shape"] = self.b_shape
        if self.margin == self.margin:
            out["margin"] = self.margin
        return out


_RELATIONS = tuple(Relation(code) for code in range(len(Relation)))
_F64 = np.dtype(np.float64)
_new = tuple.__new__


@dataclass(frozen=True, slots=True)
class JointLimitViolation:
    """A joint outside its range (rad or m by joint type)."""

    joint: str
    value: float
    lower: float
    upper: float

    def as_dict(self) -> dict:
        return {"joint": self.joint, "value": self.value, "range": [self.lower, self.upper]}


class Verdict(NamedTuple):
    """Everything `check` found about one state (immutable)."""

    status: CheckStatus
    min_distance: float
    margin: float
    closest: PairResult | None
    collisions: tuple[PairResult, ...]
    joint_limit_violations: tuple[JointLimitViolation, ...]
    pairs_checked: int
    elapsed_us: float
    pairs: tuple[PairResult, ...] | None = None

    @property
    def valid(self) -> bool:
        return self.status == CheckStatus.VALID


@dataclass(frozen=True, slots=True)
class BatchResult:
    """Verdicts of many states: `status` (N,) CheckStatus codes; `distance` (N,) m; `pair` (N,).

    In VERDICT mode `distance`/`pair` are the first colliding pair (inf/-1 for valid states;
    `distance` an upper bound <= 0 where the solids of a pair with a cylinder or a hull overlap:
    a verdict computes no penetration depth);
    in MINIMUM mode the exact minimum distance and its pair. NaN/-1 where a joint limit was
    violated in VERDICT mode.
    """

    status: np.ndarray
    distance: np.ndarray
    pair: np.ndarray
    mode: CheckMode

    @property
    def valid(self) -> np.ndarray:
        return self.status == CheckStatus.VALID


class Workspace:
    """Scratch arrays for checking states of one cell; not thread-safe, make one per worker.

    A workspace belongs to the cell it was made for (to its compiled arrays, as pinocchio's
    `Data` to its `Model`): every function taking one refuses another cell's with BadInput.
    It keeps only a weak reference to the arrays, so it keeps no cell alive.
    """

    __slots__ = (
        "_arrays",
        "frames",
        "world",
        "spheres",
        "pair_d",
        "hits",
        "hit_relation",
        "hit_distance",
        "q_shape",
        "packed_model",
        "packed_scratch",
        "_packed_pools",
        "margins",
        "limit",
        "plain",
        "cell_margin",
        "_last_options",
        "_last_margin",
        "_last",
    )

    def __init__(self, cell: Cell) -> None:
        arrays = cell.arrays
        self._arrays = weakref.ref(arrays)
        self.frames = arrays.fixed_frames.copy()
        n_shapes = arrays.shape_i.shape[0]
        n_pairs = arrays.pairs.shape[0]
        self.world = np.zeros((n_shapes, arrays.shape_f.shape[1]))
        self.spheres = np.zeros((n_shapes, SPHERE_WIDTH))
        self.pair_d = np.zeros(n_pairs)
        self.hits = np.zeros(n_pairs, dtype=np.int64)
        self.hit_relation = np.zeros(n_pairs, dtype=np.int64)
        self.hit_distance = np.zeros(n_pairs)
        self.q_shape = (arrays.reach.shape[1],)  # the state coordinates (joint rows may add mimic joints)
        # The same arrays as one argument each, for the direct calls (`packed`).
        self.packed_model = packed.pack_model(arrays)
        self.packed_scratch = packed.pack_scratch(
            self.frames, self.world, self.spheres, self.pair_d, self.hits, self.hit_relation, self.hit_distance
        )
        self._packed_pools = None
        # The cell's margin table (`beatguard.margins`), its margin as a float and whether it has
        # no offsets (reports then add none); a query's: `_margins`.
        self.margins = margin_table(cell)
        self.limit, self.plain, self.cell_margin = float(self.margins[0]), is_plain(self.margins), cell.margin
        self._last_options = self._last_margin = self._last = None
        _compile_all(cell, self)  # the process's first workspace loads (or compiles) the kernels

    def belongs_to(self, cell: Cell) -> bool:
        """True when this workspace was made for `cell`'s compiled arrays."""
        return self._arrays() is cell.arrays

    @property
    def packed_pools(self) -> packed.PackedPools:
        """The certification scratch (`certificate.certify_scratch`) packed for `packed.segment_entry`,
        made on first use (its size does not depend on the budget, which each call passes)."""
        if self._packed_pools is None:
            arrays = self._arrays()
            self._packed_pools = packed.pack_pools(*certificate.certify_scratch(arrays.reach.shape[1], arrays.pairs.shape[0], 1))
        return self._packed_pools


def _foreign(cell: Cell) -> BadInput:
    return BadInput(
        f"workspace: made for another cell, not for cell {cell.id!r} (make one with cell.workspace() or use workspace_for(cell))",
        field="workspace",
    )


_all_compiled = False


class _Direct:
    """The process's direct calls (`packed.Direct`), made at the first workspace."""

    status = None
    report = None
    segment = None


def _compile_all(cell: Cell, ws: Workspace) -> None:
    """Once per process, at its first workspace: make the direct calls, which loads the kernels of
    a check, so that no check pays for it; and when the kernels are not cached for the current
    sources (a first run after install or update), compile every kernel now (`warmup.warm_up`),
    so that the cache is complete after one run."""
    global _all_compiled
    if _all_compiled:
        return
    a = cell.arrays
    _Direct.status, _Direct.report, _Direct.segment = warmup.direct_calls(
        cell.home, ws.packed_model, ws.packed_scratch, ws.packed_pools, ws.margins
    )
    relation(a.shape_i[0, SHAPE_KIND], ws.world[0], a.shape_i[0, SHAPE_KIND], ws.world[0])  # a verdict's relations
    if not kernel_cache.kernels_cached():
        warmup.warm_up(a, cell.home, ws.margins, ws.packed_model)
    _all_compiled = True


_local = threading.local()


def workspace_for(cell: Cell) -> Workspace:
    """This thread's workspace for `cell` (created on first use)."""
    cache = getattr(_local, "cache", None)
    if cache is None:
        cache = _local.cache = weakref.WeakKeyDictionary()
    ws = cache.get(cell.arrays)
    if ws is None:
        ws = cache[cell.arrays] = Workspace(cell)
    return ws


def checked_workspace(cell: Cell, workspace: Workspace | None = None) -> Workspace:
    """`workspace`, or this thread's for `cell` without one; BadInput when it was made for another cell."""
    ws = workspace if workspace is not None else workspace_for(cell)
    if not ws.belongs_to(cell):
        raise _foreign(cell)
    return ws


def state_status(
    cell: Cell, q: np.ndarray, workspace: Workspace | None = None, options: QueryOptions | None = None
) -> CheckStatus:
    """Fast verdict of one state (a float64 vector of the cell's length, rad / m): stops at the
    first pair below the margin (`options.margin_for(cell)`, the cell's without options). A
    state with a non-finite value is JOINT_LIMIT (outside every range); a vector of another
    length or type raises BadInput."""
    ws = workspace if workspace is not None else workspace_for(cell)
    if ws._arrays() is not cell.arrays:
        raise _foreign(cell)
    if q.__class__ is not np.ndarray or q.dtype is not _F64 or q.shape != ws.q_shape:
        q = _as_vector(cell, q)
    if options is None and ws.cell_margin == cell.margin:
        margins, limit = ws.margins, ws.limit
    else:
        margins, limit, _ = _margins(cell, ws, options)
    d, n_limit = _Direct.status(q, ws.packed_model, ws.packed_scratch, margins)
    if n_limit:
        return CheckStatus.JOINT_LIMIT
    return CheckStatus.COLLISION if d < limit else CheckStatus.VALID


def segment_certificate(
    cell: Cell,
    qa: np.ndarray,
    qb: np.ndarray,
    budget: int,
    workspace: Workspace | None = None,
    options: QueryOptions | None = None,
):
    """`certificate.segment_clear`'s result for the straight motion qa -> qb (rad / m, float64 vectors
    of the cell's length; BadInput otherwise) with at most `budget` new configurations, at the
    margin `options.margin_for(cell)` (the cell's without options), on `workspace` (this
    thread's without one); `layout.certification` makes it a `Certification`."""
    ws = workspace if workspace is not None else workspace_for(cell)
    if ws._arrays() is not cell.arrays:
        raise _foreign(cell)
    if qa.__class__ is not np.ndarray or qa.dtype is not _F64 or qa.shape != ws.q_shape:
        qa = validate_state(cell, qa, "qa")
    if qb.__class__ is not np.ndarray or qb.dtype is not _F64 or qb.shape != ws.q_shape:
        qb = validate_state(cell, qb, "qb")
    margins = ws.margins if options is None and ws.cell_margin == cell.margin else _margins(cell, ws, options)[0]
    out = _Direct.segment(qa, qb, ws.packed_model, ws.packed_scratch, ws.packed_pools, budget, margins)
    if out[3] >= 0 and margins[1 + out[3]] != 0.0:  # the pair's distance, not its clearance distance
        out = (*out[:4], out[4] + float(margins[1 + out[3]]), *out[5:])
    return out


def _margins(cell: Cell, ws: Workspace, options: QueryOptions | None) -> tuple[np.ndarray, float, bool]:
    """(the margin table of `options` on `cell` (`margins.margin_table`), its margin as a float,
    whether it has no offsets), the last one kept by the workspace (a planner passes the same
    options on every call). Without options: the cell's (a copy of a cell with another
    `margin`, `dataclasses.replace`, shares its workspace)."""
    if options is ws._last_options and cell.margin == ws._last_margin:
        return ws._last
    table = margin_table(cell, options)
    ws._last_options, ws._last_margin, ws._last = options, cell.margin, (table, float(table[0]), is_plain(table))
    return ws._last


def _own(margins: np.ndarray, p: int) -> float:
    """Pair p's own margin for `PairResult.margin`: NaN where it is the query's."""
    return math.nan if p < 0 or margins[1 + p] == 0.0 else float(margins[0] + margins[1 + p])


def _pair_result(cell: Cell, ws: Workspace, p: int, clearance: float, margins: np.ndarray) -> PairResult:
    i, j = cell.arrays.pairs[p, :2]
    rel = relation(cell.arrays.shape_i[i, SHAPE_KIND], ws.world[i], cell.arrays.shape_i[j, SHAPE_KIND], ws.world[j])
    return PairResult(
        cell.shape_names[i],
        cell.shape_names[j],
        float(clearance + margins[1 + p]),
        _RELATIONS[rel],
        *cell.pair_parts[p],
        _own(margins, p),
    )


def _as_vector(cell: Cell, q, field: str = "q") -> np.ndarray:
    """`q` as a float64 vector of the right length (finiteness is checked by the kernel)."""
    if q.__class__ is np.ndarray and q.dtype is _F64 and q.shape == (cell.n_joints,):
        return q
    try:
        arr = np.asarray(q, dtype=np.float64)
    except (TypeError, ValueError):
        raise BadInput(f"{field}: expected {cell.n_joints} numbers, got {q!r}", field=field) from None
    if arr.shape != (cell.n_joints,):
        return validate_state(cell, arr, field)  # raises with the full message
    return arr


def _collisions(names, parts, hits: list, distances: list, relations: list, margins) -> tuple[PairResult, ...]:
    """The pairs below their margin, least clearance first, each pair of names once: for links of
    several shapes, the closest of their shape pairs (hits come sorted by clearance distance).
    `margins`: the query's table with offsets, None without (the distances are the pairs')."""
    out, seen = [], set()
    for k, dist, r in zip(hits, distances, relations):
        key = names[k]
        if key in seen:
            continue
        seen.add(key)
        if margins is None:
            out.append(_new(PairResult, (*key, dist, _RELATIONS[r], *parts[k], math.nan)))
        else:
            off = float(margins[1 + k])
            out.append(_new(PairResult, (*key, dist + off, _RELATIONS[r], *parts[k], _own(margins, k))))
    return tuple(out)


def check(
    cell: Cell, q, *, workspace: Workspace | None = None, explain: bool = False, options: QueryOptions | None = None
) -> Verdict:
    """Check one state: every pair of the collision matrix, joint ranges.

    `q`: joint vector (rad / m) in `cell.joint_names` order. With `explain` (or
    `options.explain`), every pair's exact distance and relation are returned in
    `Verdict.pairs`. The margin is `options.margin_for(cell)` (the cell's without options).
    Raises BadInput for a wrong length or non-finite values; out-of-range joints are a
    verdict, not an error.
    """
    ws = workspace if workspace is not None else workspace_for(cell)
    start = time.perf_counter()
    a = cell.arrays
    if ws._arrays() is not a:
        raise _foreign(cell)
    if options is None and ws.cell_margin == cell.margin:
        margins, margin, plain = ws.margins, ws.limit, ws.plain
    else:
        margins, margin, plain = _margins(cell, ws, options)
    if options is not None:
        explain = explain or options.explain
    if q.__class__ is not np.ndarray or q.dtype is not _F64 or q.shape != ws.q_shape:
        q = _as_vector(cell, q)
    d, p, n_limit, n_hits, closest_rel = _Direct.report(
        q, ws.packed_model, ws.packed_scratch, MODE_ALL if explain else MODE_MINIMUM, margins
    )
    if n_limit < 0:
        validate_state(cell, q)  # raises, naming the non-finite joints
    names, parts = cell.pair_names, cell.pair_parts
    # tuple.__new__ builds the named tuples without their Python-level __new__ (hot path).
    closest = None
    if p >= 0:
        own = math.nan
        if not plain:
            off = float(margins[1 + p])
            if off != 0.0:  # the deciding pair's own distance and margin (`beatguard.margins`)
                d += off
                margin += off
                own = margin
        closest = _new(PairResult, (*names[p], d, _RELATIONS[closest_rel], *parts[p], own))
    collisions = ()
    if n_hits:
        collisions = _collisions(
            names,
            parts,
            ws.hits[:n_hits].tolist(),
            ws.hit_distance[:n_hits].tolist(),
            ws.hit_relation[:n_hits].tolist(),
            None if plain else margins,
        )
    violations = ()
    if n_limit:
        lower, upper = a.joint_f[:, JOINT_LOWER], a.joint_f[:, JOINT_UPPER]
        violations = tuple(
            JointLimitViolation(cell.joint_names[k], float(q[k]), float(lower[k]), float(upper[k]))
            for k in range(cell.n_joints)
            if not lower[k] <= q[k] <= upper[k]
        )
    pairs = None
    if explain:
        pairs = tuple(_pair_result(cell, ws, k, ws.pair_d[k], margins) for k in range(len(ws.pair_d)))
    if violations:
        status = CheckStatus.JOINT_LIMIT
    elif collisions:
        status = CheckStatus.COLLISION
    else:
        status = CheckStatus.VALID
    return _new(
        Verdict, (status, d, margin, closest, collisions, violations, len(names), (time.perf_counter() - start) * 1e6, pairs)
    )


def check_batch(cell: Cell, states, *, mode: CheckMode | None = None, options: QueryOptions | None = None) -> BatchResult:
    """Check many states (N, n_joints) in parallel on all cores, each thread on scratch of its
    own. See `BatchResult`. `mode` (else `options.mode`; VERDICT without either); the margin
    is `options.margin_for(cell)` (the cell's without options)."""
    margins = margin_table(cell, options)
    if mode is None:
        mode = CheckMode.VERDICT if options is None else options.mode
    states = validate_states(cell, states)
    n = states.shape[0]
    status = np.empty(n, dtype=np.int8)
    distance = np.empty(n)
    pair = np.empty(n, dtype=np.int64)
    if n:
        packed.batch_entry(
            states,
            workspace_for(cell).packed_model,
            int(mode),
            margins,
            status,
            distance,
            pair,
            np.empty((0, cell.arrays.pairs.shape[0])),
        )
        hit = pair >= 0
        if hit.any():  # each pair's own distance (the kernels give clearance distances)
            distance[hit] += margins[1 + pair[hit]]
    return BatchResult(status=status, distance=distance, pair=pair, mode=CheckMode(mode))


def frame_poses(cell: Cell, q) -> np.ndarray:
    """World poses (n_frames, 4, 4) of every frame: 0 = world, then each robot's base and joints."""
    q = validate_state(cell, q)
    frames = cell.arrays.fixed_frames.copy()
    detection.forward_kinematics(q, cell.arrays.joint_i, cell.arrays.joint_f, frames)
    out = np.zeros((frames.shape[0], 4, 4))
    out[:, :3, :] = frames
    out[:, 3, 3] = 1.0
    return out


@dataclass(frozen=True, slots=True)
class WorldShape:
    """A shape placed in the world (m). Fields by kind: capsule a, b, radius; cylinder a, b (the
    centres of its end caps), radius; sphere center, radius; box center, axes (3x3, rows = the
    box's x, y, z unit vectors), half_extents; plane point, normal; hull points (its
    vertices). `part`: the shape's index among its link's shapes (-1: the link's only shape)."""

    name: str
    kind: str
    a: tuple | None = None
    b: tuple | None = None
    radius: float | None = None
    center: tuple | None = None
    axes: tuple | None = None
    half_extents: tuple | None = None
    point: tuple | None = None
    normal: tuple | None = None
    points: tuple | None = None
    part: int = -1

    def as_dict(self) -> dict:
        out = {"name": self.name, "kind": self.kind}
        if self.part >= 0:
            out["part"] = self.part
        for key in ("a", "b", "radius", "center", "axes", "half_extents", "point", "normal", "points"):
            value = getattr(self, key)
            if value is not None:
                out[key] = value
        return out


def _vec3(row: np.ndarray, start: int) -> tuple:
    return tuple(float(v) for v in row[start : start + 3])


def world_shapes(cell: Cell, q, workspace: Workspace | None = None) -> list[WorldShape]:
    """Every shape of the cell placed at state `q`, in `cell.shape_names` order."""
    q = validate_state(cell, q)
    ws = workspace if workspace is not None else workspace_for(cell)
    if not ws.belongs_to(cell):
        raise _foreign(cell)
    a = cell.arrays
    detection.forward_kinematics(q, a.joint_i, a.joint_f, ws.frames)
    detection.world_shapes_kernel(ws.frames, a.shape_i, a.shape_f, ws.world, ws.spheres)
    out = []
    for name, kind, part, w in zip(cell.shape_names, cell.shape_kinds, cell.shape_parts, ws.world):
        if kind in (ShapeKind.CAPSULE, ShapeKind.CYLINDER):
            out.append(
                WorldShape(name, kind.label, a=_vec3(w, ROUND_A), b=_vec3(w, ROUND_B), radius=float(w[ROUND_RADIUS]), part=part)
            )
        elif kind == ShapeKind.SPHERE:
            out.append(WorldShape(name, kind.label, center=_vec3(w, ROUND_A), radius=float(w[ROUND_RADIUS]), part=part))
        elif kind == ShapeKind.BOX:
            axes = (_vec3(w, BOX_AXIS_X), _vec3(w, BOX_AXIS_Y), _vec3(w, BOX_AXIS_Z))
            out.append(
                WorldShape(
                    name, kind.label, center=_vec3(w, BOX_CENTER), axes=axes, half_extents=_vec3(w, BOX_HALF_EXTENTS), part=part
                )
            )
        elif kind == ShapeKind.HULL:
            n = int(w[HULL_COUNT])
            points = tuple(_vec3(w, HULL_VERTICES + 3 * v) for v in range(n))
            out.append(WorldShape(name, kind.label, points=points, part=part))
        else:
            out.append(WorldShape(name, kind.label, point=_vec3(w, PLANE_POINT), normal=_vec3(w, PLANE_NORMAL), part=part))
    return out


def witness_points(cell: Cell, q, a: str, b: str) -> tuple[float, np.ndarray, np.ndarray]:
    """Signed distance (m) of shapes `a` and `b` at state `q` and a witness point on each (for
    a link of several shapes, its shape closest to the other)."""
    q = validate_state(cell, q)
    cell.shape_index(a), cell.shape_index(b)  # raise for unknown names
    ws = workspace_for(cell)
    world_shapes(cell, q, ws)
    out = np.zeros(6)
    best = (np.inf, None)
    kinds = cell.arrays.shape_i[:, SHAPE_KIND]
    for ia in (i for i, n in enumerate(cell.shape_names) if n == a):
        for ib in (i for i, n in enumerate(cell.shape_names) if n == b):
            d = closest_points(kinds[ia], ws.world[ia], kinds[ib], ws.world[ib], out)
            if best[1] is None or d < best[0]:
                best = (float(d), out.copy())
    d, points = best
    return d, points[:3].copy(), points[3:].copy()


__all__ = [
    "BatchResult",
    "CheckMode",
    "CheckStatus",
    "JointLimitViolation",
    "PairResult",
    "QueryOptions",
    "Verdict",
    "Workspace",
    "WorldShape",
    "check",
    "check_batch",
    "checked_workspace",
    "frame_poses",
    "segment_certificate",
    "state_status",
    "witness_points",
    "workspace_for",
    "world_shapes",
]
