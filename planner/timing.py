"""Time parametrization of joint-space waypoint paths with ruckig.

Each segment between two waypoints is a rest-to-rest, jerk-limited motion along the straight
joint-space line between them (the line the planner checked): ruckig times a single path
parameter s in [0, 1] with the tightest per-joint limits scaled by the segment's joint deltas,
which is exactly phase synchronization and cannot leave the line. (The community edition of
ruckig needs a cloud service for intermediate waypoints, so segments are timed one by one.)

A speed scale f in (0, 1] multiplies velocity, acceleration and jerk limits by f, f^2, f^3:
the same path, uniformly slower (duration / f).

Units: rad or m, seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory

from .errors import BadInput
from .model import Cell
from .validation import validate_speed_scale


@dataclass(frozen=True, slots=True)
class TimedPath:
    """A waypoint path with one timed rest-to-rest segment per waypoint pair.

    `waypoints` (K, n); `starts` (K,) the time each waypoint is reached (s); `segments` the
    ruckig 1-DoF trajectories of the path parameter (None for a zero-length segment).
    """

    waypoints: np.ndarray
    starts: np.ndarray
    segments: tuple
    speed_scale: float

    @property
    def duration(self) -> float:
        return float(self.starts[-1])

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities, accelerations (len(times), n) at `times` (s), clipped to [0, duration]."""
        times = np.clip(np.asarray(times, dtype=np.float64), 0.0, self.duration)
        seg = np.clip(np.searchsorted(self.starts, times, side="right") - 1, 0, len(self.segments) - 1)
        local = (times - self.starts[seg]).tolist()
        # The path parameter s(t) and its derivatives, one ruckig call per sample (a zero-length
        # segment stays at its waypoint: s = 0); then every joint at once.
        s, sd, sdd = np.zeros(len(times)), np.zeros(len(times)), np.zeros(len(times))
        segments = self.segments
        for k, i in enumerate(seg.tolist()):
            traj = segments[i]
            if traj is not None:
                (s[k],), (sd[k],), (sdd[k],) = traj.at_time(local[k])
        a = self.waypoints[seg]
        delta = self.waypoints[seg + 1] - a
        q = a + s[:, None] * delta
        qd = sd[:, None] * delta
        qdd = sdd[:, None] * delta
        return q, qd, qdd


def time_parametrize(cell: Cell, path: np.ndarray, speed_scale: float = 1.0) -> TimedPath:
    """Time a waypoint path (K, n) of `cell` with its joints' velocity/acceleration/jerk limits."""
    speed_scale = validate_speed_scale(speed_scale)
    path = np.asarray(path, dtype=np.float64)
    joints = cell.joints
    vmax = np.array([j.max_velocity for j in joints]) * speed_scale
    amax = np.array([j.max_acceleration for j in joints]) * speed_scale**2
    jmax = np.array([j.max_jerk for j in joints]) * speed_scale**3
    otg = Ruckig(1)
    segments = []
    starts = [0.0]
    for a, b in zip(path[:-1], path[1:]):
        delta = np.abs(b - a)
        moving = delta > 1e-15
        if not moving.any():
            segments.append(None)
            starts.append(starts[-1])
            continue
        inp = InputParameter(1)
        inp.current_position = [0.0]
        inp.target_position = [1.0]
        inp.max_velocity = [float(np.min(vmax[moving] / delta[moving]))]
        inp.max_acceleration = [float(np.min(amax[moving] / delta[moving]))]
        inp.max_jerk = [float(np.min(jmax[moving] / delta[moving]))]
        traj = Trajectory(1)
        try:
            result = otg.calculate(inp, traj)
        except RuckigError as exc:  # limits that underflow (a speed_scale of 1e-300): bad input, not a crash
            raise BadInput(
                f"speed_scale: ruckig cannot time segment {len(segments)} with limits scaled by "
                f"{speed_scale!r}: {str(exc).strip().splitlines()[0]}",
                field="speed_scale",
            ) from None
        if result not in (Result.Working, Result.Finished):
            raise BadInput(f"path: ruckig could not time segment {len(segments)} ({result})", field="path")
        segments.append(traj)
        starts.append(starts[-1] + traj.duration)
    return TimedPath(waypoints=path, starts=np.array(starts), segments=tuple(segments), speed_scale=speed_scale)
