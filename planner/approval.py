"""Approval of timed trajectories at the working beat.

A trajectory is approved only when
1. every beat sample (t = 0, beat, 2 beat, ..., and the end) is inside the joint ranges and
   inside the velocity and acceleration limits,
2. every sample, and every waypoint, is collision-free with the cell's margin, and
3. the continuous motion between them is *certified*: along each straight joint-space piece
   between consecutive samples/waypoints, the distance of pair p changes by at most
   sum_j pair_sweep[p, j] |dq_j| (`CellArrays.pair_sweep`: each shape's reach, without the
   joints upstream of both shapes of a same-robot pair), so a pair whose distances at both
   ends exceed the margin by more than that sweep is proven clear; pieces that are not proven are
   bisected until they are, or a colliding configuration is found, or their largest joint
   step is below `certificate.RESOLUTION` (then they stay unproven, and the search goes on).

Anything not proven is a rejection (fail closed). Which one is reported: every sample is
checked first, and the first colliding sample bounds where the first contact can be; the
motion up to it is searched in time order, so the first contact found, in time, is the
collision reported (pair, time, distance), even when a piece before it stayed unproven. Only
a motion with no contact found is `uncertified`: at its first piece left unproven (no
configuration below the margin found down to the resolution), or where the work budget of
APPROVAL_BUDGET new configurations ran out (a colliding sample after that point is still
reported as the collision it is). Units: rad / m, seconds, metres.

Motion model between samples: for planned paths the ruckig segments run exactly along the
straight lines between waypoints; for a timed trajectory given by a caller (`t`, `q`), the
controller is assumed to interpolate linearly between the given samples.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass
from enum import Enum

import numba
import numpy as np

from ._core import batch_kernels, certificate, packed
from ._core.layout import CertifyStatus, certification
from .curves import Curve, curvature_bounds, hermite
from .detector import Workspace, checked_workspace
from .errors import BadInput
from .margins import margin_table
from .model import Cell, cell_digest
from .options import QueryOptions
from .timing import TimedPath, time_parametrize
from .validation import validate_beat, validate_path, validate_states

LIMIT_TOLERANCE = 1e-6  # relative slack on velocity/acceleration limits (rounding of ruckig's samples)
APPROVAL_BUDGET = 65_536  # new configurations per approval (~0.4 s on dual-ur5) before the certification gives up
MAX_SAMPLES = 100_000  # beat samples of one trajectory (the request limit on states)


class ApprovalStatus(Enum):
    APPROVED = "approved"
    REJECTED = "rejected"

    def __str__(self) -> str:
        return self.value


class ViolationKind(Enum):
    COLLISION = "collision"
    JOINT_LIMIT = "joint_limit"
    VELOCITY_LIMIT = "velocity_limit"
    ACCELERATION_LIMIT = "acceleration_limit"
    UNCERTIFIED = "uncertified"  # clearance could not be proven between two samples, and no contact was found

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True, slots=True)
class Violation:
    """The first thing wrong with a trajectory: when (`t` s, `sample` index or None when it
    lies between samples) and what (a pair and its distance m, or a joint, value and limit)."""

    kind: ViolationKind
    t: float
    sample: int | None
    a: str | None = None
    b: str | None = None
    distance: float | None = None
    joint: str | None = None
    value: float | None = None
    limit: float | None = None

    def as_dict(self) -> dict:
        out = {"kind": self.kind.value, "t": self.t, "sample": self.sample}
        for key in ("a", "b", "distance", "joint", "value", "limit"):
            value = getattr(self, key)
            if value is not None:
                out[key] = value
        return out


@dataclass(frozen=True, slots=True)
class Approval:
    """The verdict on one trajectory, with its beat samples."""

    status: ApprovalStatus
    reason: str
    beat: float
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    min_distance: float
    min_distance_at: dict | None
    certified: bool
    approval_id: str | None
    violation: Violation | None
    configurations_checked: int
    elapsed_ms: float
    interpolation: str = "linear"  # the motion between samples that was certified: linear, cubic, quintic or ruckig
    qdd: np.ndarray | None = None  # the beat samples' accelerations (rad/s^2, m/s^2), as checked against the limits

    @property
    def approved(self) -> bool:
        return self.status == ApprovalStatus.APPROVED

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0


def approval_id(cell: Cell, t: np.ndarray, q: np.ndarray, curve: Curve | None = None, margins: tuple = ()) -> str:
    """SHA-256 (hex) of the motion approved, so that a controller gateway recomputes it from what
    it is about to execute. Linear between beat samples: over "beatguard-approval-v1", the
    cell digest, the loads (JSON, rad) and the samples as little-endian float64 bytes (t, then
    q row-major). A curve (`curves.Curve`: a spline through a caller's samples, as
    `curves.hermite` builds it from them): over "beatguard-approval-v2", the same digest and
    loads, the curve's model (`cubic`, `quintic`, ...), its knot times and its coefficients
    (M, n, 6) as little-endian float64 bytes. A query's own pair margins (`margins`:
    `QueryOptions.margins`) follow the loads, as JSON `[[a, b, margin], ...]` in their order
    (nothing without them)."""
    h = hashlib.sha256()
    h.update(b"beatguard-approval-v1\n" if curve is None else b"beatguard-approval-v2\n")
    h.update(cell_digest(cell).encode() + b"\n")
    h.update(json.dumps([ld.as_dict("rad") for ld in cell.loads], sort_keys=True).encode() + b"\n")
    if margins:
        h.update(b"margins " + json.dumps([[m.a, m.b, m.margin] for m in margins]).encode() + b"\n")
    if curve is not None:
        h.update(curve.model.encode() + b"\n")
        t, q = curve.times, curve.coeffs
    h.update(np.ascontiguousarray(t, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(q, dtype="<f8").tobytes())
    return h.hexdigest()


def beat_times(t0: float, t1: float, beat: float) -> np.ndarray:
    """0, beat, 2 beat, ... from t0, and t1 itself (s). BadInput beyond MAX_SAMPLES samples."""
    count = (t1 - t0) / beat
    if not count <= MAX_SAMPLES:  # also inf / NaN: a tiny beat or speed_scale must not exhaust memory
        raise BadInput(
            f"beat: a {t1 - t0:.6g} s trajectory at a beat of {beat:.6g} s has more than {MAX_SAMPLES} "
            "samples; raise the beat (or the speed_scale)",
            field="beat",
        )
    n = int(np.floor(count + 1e-9))
    times = t0 + beat * np.arange(n + 1)
    if t1 - times[-1] > 1e-9:
        times = np.append(times, t1)
    return times


def _sweep(cell: Cell, states: np.ndarray, margins: np.ndarray):
    """The MINIMUM sweep of the knots (consecutive states of one motion), each thread taking a
    run of consecutive knots (`batch_kernels.sweep_motion_kernel`), at the margin table
    `margins` (`beatguard.margins`: distances are clearance distances)."""
    a = cell.arrays
    n = states.shape[0]
    status = np.empty(n, dtype=np.int8)
    distance = np.empty(n)
    pair = np.empty(n, dtype=np.int64)
    pair_d = np.empty((n, a.pairs.shape[0]))
    if n:
        # runs of at least _RUN knots, four per thread for balance
        n_chunks = max(1, min(4 * numba.get_num_threads(), n // _RUN))
        batch_kernels.sweep_motion_kernel(
            states,
            a.joint_i,
            a.joint_f,
            a.fixed_frames,
            a.shape_i,
            a.shape_f,
            a.pairs,
            np.ascontiguousarray(a.pair_sweep.max(axis=1)),
            margins,
            n_chunks,
            status,
            distance,
            pair,
            pair_d,
        )
    return status, distance, pair, pair_d


_RUN = 64


def _limit_violation(cell: Cell, t, values, limits, kind: ViolationKind) -> Violation | None:
    over = np.abs(values) > limits * (1.0 + LIMIT_TOLERANCE)
    if not over.any():
        return None
    k, j = np.argwhere(over)[0]
    return Violation(kind, float(t[k]), int(k), joint=cell.joint_names[j], value=float(values[k, j]), limit=float(limits[j]))


def approve_motion(
    cell: Cell,
    t: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    beat: float,
    corners_t: np.ndarray,
    corners_q: np.ndarray,
    violations=(),
    curve: Curve | None = None,
    workspace: Workspace | None = None,
    options: QueryOptions | None = None,
) -> Approval:
    """Approve beat samples (t, q, qd, qdd) whose continuous motion is the polyline through the
    samples and the `corners` (waypoints or given samples, at times `corners_t`), in time order,
    or, with `curve`, that curve (`curves.Curve`; the beat samples on it, its knots as the
    corners). `violations` found by the caller count as well: the earliest of all is reported.
    The certification places the shapes in `workspace` (this thread's without one; another
    cell's is BadInput). `options`: the query's margins (`QueryOptions.margin`, `padding`,
    `margins`; the cell's without)."""
    start = time.perf_counter()
    ws = checked_workspace(cell, workspace)
    margins = margin_table(cell, options)
    knots_t = np.concatenate([t, corners_t])
    order = np.argsort(knots_t, kind="stable")
    knots_t = knots_t[order]
    knots_q = np.ascontiguousarray(np.concatenate([q, corners_q])[order])
    where = _curve_parts(curve, knots_t) if curve is not None else None
    model = curve.model if curve is not None else "linear"
    joints = cell.joints
    found = []
    lower, upper = cell.lower, cell.upper
    out_of_range = (knots_q < lower) | (knots_q > upper)
    if out_of_range.any():
        k, j = np.argwhere(out_of_range)[0]
        sample = _sample_index(t, knots_t[k])
        found.append(
            Violation(
                ViolationKind.JOINT_LIMIT,
                float(knots_t[k]),
                sample,
                joint=cell.joint_names[j],
                value=float(knots_q[k, j]),
                limit=float(upper[j] if knots_q[k, j] > upper[j] else lower[j]),
            )
        )
    for values, limits, kind in (
        (qd, np.array([jt.max_velocity for jt in joints]), ViolationKind.VELOCITY_LIMIT),
        (qdd, np.array([jt.max_acceleration for jt in joints]), ViolationKind.ACCELERATION_LIMIT),
    ):
        v = _limit_violation(cell, t, values, limits, kind)
        if v is not None:
            found.append(v)

    status, distance, pair, pair_d = _sweep(cell, knots_q, margins)
    names = cell.pair_names
    hit = np.flatnonzero(distance < margins[0])
    # Certify the motion up to the first colliding knot (all of it when none collides): a
    # contact between that knot and the one before is located by bisection.
    end = int(hit[0]) + 1 if hit.size else len(knots_q)
    pools = packed.pack_pools(*certificate.certify_scratch(cell.n_joints, cell.arrays.pairs.shape[0], APPROVAL_BUDGET))
    common = (knots_q[:end], pair_d[:end], ws.packed_model, ws.packed_scratch, pools, margins)
    if where is None:
        proof = certification(packed.polyline_entry(*common))
    else:
        piece, u_lo, u_hi = where
        proof = certification(packed.curve_entry(*common, curve.coeffs, curvature_bounds(curve.coeffs), piece, u_lo, u_hi))
    checked = len(knots_q) + proof.configurations
    certified = proof.certified and not hit.size
    if (margins[1:] != 0.0).any():  # each knot's deciding pair's own distance, not its clearance distance
        distance = distance + np.where(pair >= 0, margins[1:][np.maximum(pair, 0)], 0.0)
    mine, why = _motion_violation(cell, proof, hit, knots_t, t, distance, pair, margins)
    if mine is not None:
        found.append(mine)

    k_min = int(np.argmin(distance)) if len(distance) else 0
    min_at = None
    if len(distance) and pair[k_min] >= 0:
        a, b = names[pair[k_min]]
        min_at = {"t": float(knots_t[k_min]), "a": a, "b": b}
    min_distance = float(distance[k_min]) if len(distance) else float("inf")

    found += violations  # the caller's come last: on a tie in time, this function's own win
    if found:
        first = min(found, key=lambda v: v.t)
        where = f"{first.a} - {first.b}" if first.a else first.joint
        reason = f"{first.kind.value} at t = {first.t:.4f} s ({where})"
        if first is mine and why is not None:
            reason = why
        return Approval(
            ApprovalStatus.REJECTED,
            reason,
            beat,
            t,
            q,
            qd,
            min_distance,
            min_at,
            certified,
            None,
            first,
            checked,
            (time.perf_counter() - start) * 1e3,
            model,
            qdd,
        )
    return Approval(
        ApprovalStatus.APPROVED,
        "every beat sample checked and the motion between them certified",
        beat,
        t,
        q,
        qd,
        min_distance,
        min_at,
        True,
        approval_id(cell, t, q, curve, () if options is None else options.margins),
        None,
        checked,
        (time.perf_counter() - start) * 1e3,
        model,
        qdd,
    )


def _curve_parts(curve: Curve, knots_t: np.ndarray):
    """For consecutive knot times: the polynomial piece each interval lies on and the
    interval's ends in that piece's parameter (piece (K - 1,) int64, u_lo, u_hi)."""
    mid = 0.5 * (knots_t[:-1] + knots_t[1:])
    piece = np.clip(np.searchsorted(curve.times, mid, side="right") - 1, 0, len(curve.times) - 2).astype(np.int64)
    t0 = curve.times[piece]
    h = curve.times[piece + 1] - t0
    return piece, np.ascontiguousarray((knots_t[:-1] - t0) / h), np.ascontiguousarray((knots_t[1:] - t0) / h)


def _motion_violation(cell: Cell, proof, hit, knots_t, t, distance, pair, margins) -> tuple[Violation | None, str | None]:
    """The violation of the motion (from the certification of the knots up to the first colliding
    knot `hit[0]`, and the knots' sweep) and, when it needs one, the reason's text that says why."""
    names = cell.pair_names

    def at(k, u):
        return float(knots_t[k] + u * (knots_t[k + 1] - knots_t[k]))

    def knot_collision(k):
        a, b = names[pair[k]]
        return Violation(
            ViolationKind.COLLISION, float(knots_t[k]), _sample_index(t, knots_t[k]), a=a, b=b, distance=float(distance[k])
        )

    if proof.status == CertifyStatus.CERTIFIED or (proof.status == CertifyStatus.UNPROVEN and hit.size):
        # the motion up to the first colliding knot has no contact found: that knot is the first
        return (knot_collision(int(hit[0])), None) if hit.size else (None, None)
    tt = at(proof.segment, proof.u)
    a, b = names[proof.pair]
    d = float(proof.distance + margins[1 + proof.pair])  # the pair's distance, not its clearance distance
    if proof.status == CertifyStatus.COLLISION:
        return Violation(ViolationKind.COLLISION, tt, _sample_index(t, tt), a=a, b=b, distance=d), None
    uncertified = Violation(ViolationKind.UNCERTIFIED, tt, _sample_index(t, tt), a=a, b=b, distance=d)
    if proof.status == CertifyStatus.UNPROVEN:
        return uncertified, (
            f"uncertified: clearance of {a} - {b} not proven between t = {tt:.7f} and "
            f"{at(proof.segment, proof.u_end):.7f} s (no configuration below the margin found down "
            f"to a joint step of {certificate.RESOLUTION:g} rad / m)"
        )
    budget = (
        f"the work budget of {proof.configurations} configurations ran out at t = {tt:.7f} s with the "
        f"clearance of {a} - {b} not proven"
    )
    if hit.size:  # the contact at that knot is a fact; one before it is not excluded
        v = knot_collision(int(hit[0]))
        return v, f"collision at t = {v.t:.4f} s ({v.a} - {v.b}); an earlier one is not excluded: {budget}"
    return uncertified, f"uncertified: {budget}"


def _sample_index(t: np.ndarray, tt: float) -> int | None:
    """Index of the beat sample at time tt, or None when tt lies between samples."""
    k = int(np.searchsorted(t, tt - 1e-12))
    if k < len(t) and abs(t[k] - tt) <= 1e-9:
        return k
    return None


def approve_timed_path(
    cell: Cell,
    timed: TimedPath,
    beat: float | None = None,
    *,
    workspace: Workspace | None = None,
    options: QueryOptions | None = None,
) -> Approval:
    """Sample a ruckig-timed path at the beat and approve it (see the module docstring; `workspace`:
    see `approve_motion`)."""
    beat = validate_beat(beat, cell)
    t = beat_times(0.0, timed.duration, beat)
    q, qd, qdd = timed.sample(t)
    # The motion is the straight line between consecutive waypoints: the waypoints are its corners.
    return approve_motion(cell, t, q, qd, qdd, beat, timed.starts, timed.waypoints, workspace=workspace, options=options)


def approve_path(
    cell: Cell,
    path,
    *,
    beat: float | None = None,
    speed_scale: float = 1.0,
    workspace: Workspace | None = None,
    options: QueryOptions | None = None,
) -> Approval:
    """Time-parametrize a waypoint path (K, n) with ruckig, then approve it at the beat
    (`workspace`: see `approve_motion`)."""
    path = validate_path(cell, path)
    return approve_timed_path(cell, time_parametrize(cell, path, speed_scale), beat, workspace=workspace, options=options)


def approve_request(
    cell: Cell,
    request,
    *,
    beat: float | None = None,
    speed_scale: float = 1.0,
    workspace: Workspace | None = None,
    options: QueryOptions | None = None,
) -> tuple[Approval, dict]:
    """Approve a `requests.ApproveRequest`: time its path with ruckig, or take its trajectory as
    given (`workspace`: see `approve_motion`). Returns the approval and the timings (ms:
    parametrize, approve, total)."""
    start = time.perf_counter()
    if request.path is not None:
        timed = time_parametrize(cell, validate_path(cell, request.path), speed_scale)
        t_param = (time.perf_counter() - start) * 1e3
        approval = approve_timed_path(cell, timed, beat, workspace=workspace, options=options)
    else:
        t_param = 0.0
        if request.interpolation == "linear":
            approval = approve_trajectory(cell, request.t, request.q, beat=beat, workspace=workspace, options=options)
        else:
            approval = approve_spline(
                cell, request.t, request.q, request.qd, request.qdd, beat=beat, workspace=workspace, options=options
            )
    return approval, {"parametrize": t_param, "approve": approval.elapsed_ms, "total": (time.perf_counter() - start) * 1e3}


def approve_spline(
    cell: Cell,
    t,
    q,
    qd,
    qdd=None,
    *,
    beat: float | None = None,
    workspace: Workspace | None = None,
    options: QueryOptions | None = None,
) -> Approval:
    """Approve a trajectory as a controller executes a spline through its samples: `t` (K,) s
    strictly increasing, positions `q` (K, n), velocities `qd` (K, n) (cubic Hermite) and
    optionally accelerations `qdd` (K, n) (quintic). The beat samples are taken on the spline
    (limits checked there), and the certificate is of the spline itself (`curves.py`: its
    deviation from each chord bounded by A h^2 / 8), not of straight lines between samples.
    `workspace`: see `approve_motion`."""
    beat = validate_beat(beat, cell)
    q = validate_states(cell, q, field="trajectory.q")
    qd = validate_states(cell, qd, field="trajectory.qd")
    if qdd is not None:
        qdd = validate_states(cell, qdd, field="trajectory.qdd")
    try:
        curve = hermite(t, q, qd, qdd)
    except BadInput as exc:
        raise BadInput(f"trajectory.{exc}", field=f"trajectory.{exc.field}") from None
    tb = beat_times(float(curve.times[0]), float(curve.times[-1]), beat)
    qb, qdb, qddb = curve.sample(tb)
    return approve_motion(
        cell, tb, qb, qdb, qddb, beat, curve.times, curve.knots, curve=curve, workspace=workspace, options=options
    )


def approve_trajectory(
    cell: Cell,
    t,
    q,
    *,
    beat: float | None = None,
    workspace: Workspace | None = None,
    options: QueryOptions | None = None,
) -> Approval:
    """Approve a timed trajectory given as samples (`t` (K,) s strictly increasing, `q` (K, n)),
    assuming linear interpolation between them; it is resampled at the beat, velocities and
    accelerations are finite differences of the beat samples. `workspace`: see `approve_motion`."""
    beat = validate_beat(beat, cell)
    try:
        t = np.asarray(t, dtype=np.float64)
    except (TypeError, ValueError):
        raise BadInput("trajectory.t: expected a list of times (s)", field="trajectory.t") from None
    q = validate_states(cell, q, field="trajectory.q")
    if t.ndim != 1 or len(t) != len(q):
        raise BadInput(
            f"trajectory.t: expected {len(q)} times (one per sample of trajectory.q), got shape {t.shape}", field="trajectory.t"
        )
    if len(t) < 2:
        raise BadInput("trajectory: expected at least 2 samples", field="trajectory.t")
    if not np.isfinite(t).all() or not (np.diff(t) > 0).all():
        raise BadInput("trajectory.t: times must be finite and strictly increasing", field="trajectory.t")
    tb = beat_times(float(t[0]), float(t[-1]), beat)
    qb = np.column_stack([np.interp(tb, t, q[:, j]) for j in range(q.shape[1])])
    qd = np.gradient(qb, tb, axis=0) if len(tb) > 1 else np.zeros_like(qb)
    qdd = np.gradient(qd, tb, axis=0) if len(tb) > 2 else np.zeros_like(qb)
    # Velocities between the given samples (the linear interpolation's own) are checked as well.
    seg_v = np.diff(q, axis=0) / np.diff(t)[:, None]
    vmax = np.array([jt.max_velocity for jt in cell.joints])
    seg = _limit_violation(cell, t[:-1], seg_v, vmax, ViolationKind.VELOCITY_LIMIT)
    extra = ()
    if seg is not None:  # indexed by the given samples: re-index by the beat samples
        extra = (Violation(seg.kind, seg.t, _sample_index(tb, seg.t), joint=seg.joint, value=seg.value, limit=seg.limit),)
    # The controller interpolates linearly between the given samples: they are the corners.
    return approve_motion(cell, tb, qb, qd, qdd, beat, t, q, extra, workspace=workspace, options=options)
