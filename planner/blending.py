"""Blended timing: a waypoint path timed *through* its interior waypoints, and its approval.

`timing.time_parametrize` stops at every waypoint: each segment is a rest-to-rest motion on
the straight line between two waypoints. A controller blends instead. Here each segment is a
multi-DoF ruckig motion (time-synchronized) from one waypoint to the next with a velocity at
each interior waypoint (`waypoint_velocities`, each waypoint's scaled for the fastest blend:
`fastest_velocities`), at rest at both ends of the path. Such a
segment leaves the straight line, so its approval certifies the curve itself
(`curves.Curve`, `certificate.certify_curve`): within a phase of constant jerk each joint is a
cubic, so the segment is exactly a sequence of cubic pieces between the joints' phase ends.

`approve_blended` falls back where a blend cannot be certified: a violation in a segment
makes the motion stop at that segment's two waypoints (their velocities 0; a segment at rest
at both ends is the straight-line segment of `time_parametrize`), and it is timed and approved
again, until it is approved; a path whose every waypoint is a stop is today's timing and
today's approval (`approval.approve_timed_path`) exactly. So a plan is never rejected only
because blending was tried.

Units: rad or m, seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ruckig import InputParameter, Result, Ruckig, RuckigError, Synchronization, Trajectory

from . import detector
from ._core.layout import certification
from .approval import Approval, approve_motion, approve_timed_path, beat_times
from .curves import WIDTH, Curve, hermite
from .model import Cell
from .options import QueryOptions
from .timing import _A, _J, _P, _PHASES, _START, _V, TimedPath, profiles_readable, time_parametrize

STOP_RESOLUTION = 1e-12  # rad/s, m/s: a waypoint velocity below this is a stop
# The blend is timed within this fraction of the velocity, acceleration and jerk limits: the
# motion approved is the quintic through its beat samples (`approve_blended`), which between
# samples differs from ruckig's by ~2e-8 rad and overshoots its acceleration by up to ~0.15 %
# (measured on the dual-UR5 detours): the headroom keeps that quintic within the limits.
HEADROOM = 0.99


@dataclass(frozen=True, slots=True)
class BlendedPath:
    """A waypoint path timed through its waypoints: `waypoints` (K, n), `velocities` (K, n)
    at each waypoint (rad/s, m/s; zero rows are stops, always the first and the last),
    `starts` (K,) the time each waypoint is reached (s), and the motion as `curve` (cubic
    pieces, `curves.Curve`, model 'ruckig')."""

    waypoints: np.ndarray
    velocities: np.ndarray
    starts: np.ndarray
    curve: Curve

    @property
    def duration(self) -> float:
        return float(self.starts[-1])

    def sample(self, times) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities, accelerations (len(times), n) at `times` (s)."""
        return self.curve.sample(times)


def waypoint_velocities(cell: Cell, path: np.ndarray, timed: TimedPath, stops: np.ndarray) -> np.ndarray:
    """A velocity per waypoint (K, n), rad/s or m/s: zero at the `stops` (K,) bool (the first
    and last always); elsewhere, per joint, zero where the joint reverses, else the smaller of
    the two adjacent rest-to-rest segments' mean speeds of that joint, signed along the motion
    (within the joint's velocity limit: a mean speed never exceeds it)."""
    durations = np.diff(timed.starts)
    v = np.zeros_like(path)
    for i in range(1, len(path) - 1):
        if stops[i] or durations[i - 1] <= 0.0 or durations[i] <= 0.0:
            continue
        d_in, d_out = path[i] - path[i - 1], path[i + 1] - path[i]
        speed = np.minimum(np.abs(d_in) / durations[i - 1], np.abs(d_out) / durations[i])
        v[i] = np.where(np.sign(d_in) == np.sign(d_out), np.sign(d_out) * speed, 0.0)
    return v


# Scales of a waypoint's heuristic velocity (`waypoint_velocities`) tried by `fastest_velocities`.
VELOCITY_SCALES = (0.5, 1.0, 1.5, 2.0, 3.0, 4.0)


def _segment_time(otg: Ruckig, inp: InputParameter, traj: Trajectory, a, b, va, vb) -> float:
    """Duration (s) of the time-synchronized ruckig motion a -> b (lists) with boundary
    velocities va, vb (lists) and zero accelerations, the limits already in `inp`; inf when
    ruckig cannot time it."""
    inp.current_position, inp.target_position = a, b
    inp.current_velocity, inp.target_velocity = va, vb
    try:
        if otg.calculate(inp, traj) not in (Result.Working, Result.Finished):
            return float("inf")
    except RuckigError:
        return float("inf")
    return float(traj.duration)


def fastest_velocities(otg: Ruckig, path: np.ndarray, v: np.ndarray, stops: np.ndarray, limits) -> np.ndarray:
    """The waypoint velocities (K, n) that make the blend fastest among the heuristic ones
    (`v`, from `waypoint_velocities`) scaled by VELOCITY_SCALES per waypoint, each joint within
    its velocity limit (`limits[0]`): coordinate descent, each interior waypoint that is not a
    stop taking the scale that minimizes the duration of its two segments with its neighbours'
    velocities fixed, two passes (one when nothing changed). Durations only; the motion is
    certified afterwards."""
    n = path.shape[1]
    cap = np.asarray(limits[0], dtype=np.float64)
    inp = InputParameter(n)
    inp.current_acceleration = inp.target_acceleration = [0.0] * n
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = limits
    inp.synchronization = Synchronization.Time
    traj = Trajectory(n)
    points = [row.tolist() for row in path]
    best_v = [row.tolist() for row in v]
    for _ in range(2):
        changed = False
        for i in range(1, len(path) - 1):
            if stops[i] or not v[i].any():
                continue
            best_t, best = float("inf"), best_v[i]
            for scale in VELOCITY_SCALES:
                cand = np.clip(v[i] * scale, -cap, cap).tolist()
                t = _segment_time(otg, inp, traj, points[i - 1], points[i], best_v[i - 1], cand) + _segment_time(
                    otg, inp, traj, points[i], points[i + 1], cand, best_v[i + 1]
                )
                if t < best_t:
                    best_t, best = t, cand
            changed |= best != best_v[i]
            best_v[i] = best
        if not changed:
            break
    return np.array(best_v, dtype=np.float64).reshape(v.shape)


def _line_pieces(timed: TimedPath, seg: int, t0: float) -> tuple[list, list]:
    """Segment `seg` of a rest-to-rest timing as cubic pieces (ends, rows): the straight line."""
    table = timed.profiles
    a = timed.waypoints[seg]
    delta = timed.waypoints[seg + 1] - a
    ends, rows = [], []
    for ph in range(_PHASES):
        start, end = table[seg, _START + ph], table[seg, ph]
        h = end - start
        if not h > 0.0:
            continue
        p, v, ac, j = table[seg, _P + ph], table[seg, _V + ph], table[seg, _A + ph], table[seg, _J + ph]
        s = np.array([p, v * h, ac * h * h / 2, j * h**3 / 6, 0.0, 0.0])
        row = s[None, :] * delta[:, None]
        row[:, 0] += a
        rows.append(row)
        ends.append(t0 + end)
    return ends, rows


def _ruckig_pieces(traj: Trajectory, n: int, t0: float) -> tuple[list, list] | None:
    """A multi-DoF ruckig segment as cubic pieces between every joint's phase ends (exact:
    each joint's jerk is constant between them); None when a joint's profile has a brake or
    acceleration pre-phase (not expected from states within the limits), and when ruckig's
    profiles are not readable (`timing.profiles_readable`)."""
    if not profiles_readable():
        return None
    profiles = traj.profiles[0]
    cuts = {0.0, float(traj.duration)}
    sums = []
    for j in range(n):
        pr = profiles[j]
        if pr.brake.duration != 0.0 or pr.accel.duration != 0.0:
            return None
        t_sum = np.cumsum(pr.t)
        sums.append(t_sum)
        cuts.update(float(x) for x in t_sum if 0.0 < x < traj.duration)
    cuts = np.array(sorted(cuts))
    lo, hi = cuts[:-1], cuts[1:]
    keep = hi - lo > 0.0
    lo, hi = lo[keep], hi[keep]
    h = hi - lo
    mid = 0.5 * (lo + hi)
    rows = np.zeros((len(lo), n, WIDTH))
    for j in range(n):  # every piece of joint j at once: its phase, and its state at the piece's start
        pr = profiles[j]
        ph = np.minimum(np.searchsorted(sums[j], mid, side="right"), _PHASES - 1)
        dt = lo - np.concatenate([[0.0], sums[j]])[ph]
        p0, v0, a0, jk = np.asarray(pr.p)[ph], np.asarray(pr.v)[ph], np.asarray(pr.a)[ph], np.asarray(pr.j)[ph]
        p = p0 + dt * (v0 + dt * (a0 / 2 + dt * jk / 6))
        v = v0 + dt * (a0 + dt * jk / 2)
        a = a0 + dt * jk
        rows[:, j, 0] = p
        rows[:, j, 1] = v * h
        rows[:, j, 2] = a * h * h / 2
        rows[:, j, 3] = jk * h**3 / 6
    return list(t0 + hi), list(rows)


def time_blended(cell: Cell, timed: TimedPath, stops: np.ndarray | None = None) -> tuple[BlendedPath, np.ndarray]:
    """The path of `timed` (its rest-to-rest timing, `timing.time_parametrize`, same speed
    scale) timed through its waypoints, stopping at `stops` (K,) bool (default: the ends only).
    Returns the blended path and the stops actually made (a segment ruckig cannot time with
    its boundary velocities stops at both its ends)."""
    path = timed.waypoints
    k, n = path.shape
    stops = np.zeros(k, dtype=bool) if stops is None else np.array(stops, dtype=bool)
    stops[0] = stops[-1] = True
    f = timed.speed_scale
    limits = [
        [j.max_velocity * f * HEADROOM for j in cell.joints],
        [j.max_acceleration * f * f * HEADROOM for j in cell.joints],
        [j.max_jerk * f**3 * HEADROOM for j in cell.joints],
    ]
    otg = Ruckig(n)
    while True:
        v = waypoint_velocities(cell, path, timed, stops)
        stops = stops | (np.abs(v) < STOP_RESOLUTION).all(axis=1)
        v = fastest_velocities(otg, path, v, stops, limits)
        times, rows, starts = [0.0], [], [0.0]
        retry = False
        for seg in range(k - 1):
            t0 = starts[-1]
            if stops[seg] and stops[seg + 1]:
                if timed.segments[seg] is None:
                    starts.append(t0)
                    continue
                ends, pieces = _line_pieces(timed, seg, t0)
                starts.append(t0 + float(timed.starts[seg + 1] - timed.starts[seg]))
            else:
                inp = InputParameter(n)
                inp.current_position, inp.target_position = path[seg].tolist(), path[seg + 1].tolist()
                inp.current_velocity, inp.target_velocity = v[seg].tolist(), v[seg + 1].tolist()
                inp.current_acceleration = inp.target_acceleration = [0.0] * n
                inp.max_velocity, inp.max_acceleration, inp.max_jerk = limits
                inp.synchronization = Synchronization.Time
                traj = Trajectory(n)
                try:
                    ok = otg.calculate(inp, traj) in (Result.Working, Result.Finished)
                except RuckigError:
                    ok = False
                got = _ruckig_pieces(traj, n, t0) if ok else None
                if got is None:
                    stops[seg] = stops[seg + 1] = True
                    retry = True
                    break
                ends, pieces = got
                starts.append(t0 + float(traj.duration))
            for end, piece in zip(ends, pieces):
                if end > times[-1]:  # a phase shorter than the rounding of its start time adds nothing
                    times.append(end)
                    rows.append(piece)
        if not retry:
            break
    if not rows:
        c = np.zeros((1, n, WIDTH))
        c[0, :, 0] = path[0]
        curve = Curve(times=np.array([0.0, 1e-9]), coeffs=c, model="ruckig")
    else:
        curve = Curve(times=np.array(times), coeffs=np.array(rows), model="ruckig")
    return BlendedPath(waypoints=path, velocities=v, starts=np.array(starts), curve=curve), stops


def approve_blended(
    cell: Cell,
    timed: TimedPath,
    beat: float,
    *,
    workspace: detector.Workspace | None = None,
    options: QueryOptions | None = None,
) -> tuple[Approval, BlendedPath | TimedPath]:
    """Time the path of `timed` through its waypoints and approve the motion produced; where
    the approval finds a violation, stop at the two waypoints of the segment it lies in and try
    again; when every waypoint is a stop, `approve_timed_path(cell, timed, beat)` (today's).

    The motion approved is the one a controller runs from the beat samples: the quintic
    Hermite spline through them (positions, velocities, accelerations; `curves.hermite`),
    certified as that spline (`approve_motion` with the curve), with interpolation 'quintic'
    and an approval id over that spline, so that `approve` of the samples with
    `interpolation` quintic gives back the same id. Returns the approval and the motion timed
    (a `BlendedPath`, or `timed`). `workspace`, `options`: see `approval.approve_motion`."""
    k = len(timed.waypoints)
    stops = np.zeros(k, dtype=bool)
    for _ in range(k if timed.profiles is not None else 0):  # no phase table: `timing.profiles_readable`
        blended, stops = time_blended(cell, timed, stops)
        if stops.all():
            break
        t = beat_times(0.0, blended.duration, beat)
        q, qd, qdd = blended.sample(t)
        qd[[0, -1]] = 0.0  # at rest at both ends (ruckig's ends, to rounding)
        qdd[[0, -1]] = 0.0
        spline = hermite(t, q, qd, qdd)
        approval = approve_motion(
            cell, t, q, qd, qdd, beat, spline.times, spline.knots, curve=spline, workspace=workspace, options=options
        )
        if approval.approved:
            return approval, blended
        at = approval.violation.t if approval.violation is not None and approval.violation.t is not None else None
        if at is None:
            break
        seg = int(np.clip(np.searchsorted(blended.starts, at, side="right") - 1, 0, k - 2))
        if stops[seg] and stops[seg + 1]:  # a straight-line segment: blending is not what failed
            break
        stops[seg] = stops[seg + 1] = True
    return approve_timed_path(cell, timed, beat, workspace=workspace, options=options), timed


# Configurations one chord of `drop_waypoints` may bisect into (the planner's motion budget).
CHORD_BUDGET = 512


def drop_waypoints(
    cell: Cell,
    path: np.ndarray,
    budget: int = CHORD_BUDGET,
    *,
    workspace: detector.Workspace | None = None,
    options: QueryOptions | None = None,
) -> np.ndarray:
    """`path` (K, n) without the interior waypoints it can do without: in order, a waypoint is
    dropped when the straight motion from the last waypoint kept to the next one is certified
    clear at the cell's own margin (`detector.segment_certificate`, at most `budget`
    configurations; unproven keeps the waypoint). The planner's simplifier shortcuts at its
    padded margin, so a plan often keeps waypoints whose neighbours see each other at the
    cell's margin: each corner dropped is a slow-down the blend no longer makes. `workspace`: this
    thread's without one; `options`: the query's margins (the cell's without)."""
    kept = [path[0]]
    for i in range(1, len(path) - 1):
        chord = certification(detector.segment_certificate(cell, kept[-1], path[i + 1], budget, workspace, options))
        if not chord.certified:
            kept.append(path[i])
    kept.append(path[-1])
    return np.array(kept)


def shortcut_for_time(
    cell: Cell,
    timed: TimedPath,
    beat: float,
    *,
    workspace: detector.Workspace | None = None,
    options: QueryOptions | None = None,
) -> tuple[Approval, BlendedPath | TimedPath, TimedPath]:
    """`approve_blended` of the faster of two paths: `timed`'s, and the same path with the
    waypoints `drop_waypoints` finds needless (timed rest-to-rest at the same speed scale).
    The shorter path is taken when its approved motion is no slower than `timed`'s blend
    before approval (which approval can only keep or slow down by stopping); else `timed`'s
    path is approved as without the shortcut, and when that is rejected the shorter path's
    approval stands (an approved motion is never given up for a rejection). Returns (approval,
    motion, the rest-to-rest timing of the path approved). `workspace`, `options`: see
    `approval.approve_motion`."""
    fallback = None
    if len(timed.waypoints) > 2 and timed.profiles is not None:
        reduced = drop_waypoints(cell, timed.waypoints, workspace=workspace, options=options)
        if len(reduced) < len(timed.waypoints):
            shorter = time_parametrize(cell, reduced, timed.speed_scale)
            approval, motion = approve_blended(cell, shorter, beat, workspace=workspace, options=options)
            if approval.approved:
                if approval.duration <= time_blended(cell, timed)[0].duration:
                    return approval, motion, shorter
                fallback = (approval, motion, shorter)
    approval, motion = approve_blended(cell, timed, beat, workspace=workspace, options=options)
    if not approval.approved and fallback is not None:
        return fallback
    return approval, motion, timed


__all__ = [
    "BlendedPath",
    "approve_blended",
    "drop_waypoints",
    "fastest_velocities",
    "shortcut_for_time",
    "time_blended",
    "waypoint_velocities",
]
