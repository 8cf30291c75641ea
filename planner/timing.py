"""Time parametrization of joint-space waypoint paths with ruckig.

Each segment between two waypoints is a rest-to-rest, jerk-limited motion along the straight
joint-space line between them (the line the planner checked): ruckig times a single path
parameter s in [0, 1] with the tightest per-joint limits scaled by the segment's joint deltas,
which is exactly phase synchronization and cannot leave the line. (The community edition of
ruckig needs a cloud service for intermediate waypoints, so segments are timed one by one.)

A speed scale f in (0, 1] multiplies velocity, acceleration and jerk limits by f, f^2, f^3:
the same path, uniformly slower (duration / f).

The vectorized sampling reads ruckig's profiles (`Trajectory.profiles`), which are not ruckig's
public API: `profiles_readable()` checks them once, at first use, against the public
`Trajectory.at_time` on a probe segment; where they do not agree, a timed path keeps no phase
table (`profiles` None), `sample` asks `at_time` sample by sample (the same numbers, slower), and
motions are not blended through waypoints (`blending`: rest-to-rest at every waypoint, as
`--stop-at-waypoints`).

Units: rad or m, seconds.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory

from .errors import BadInput
from .model import Cell
from .validation import validate_speed_scale

_PHASES = 7  # a ruckig profile: seven phases of constant jerk


@dataclass(frozen=True, slots=True)
class TimedPath:
    """A waypoint path with one timed rest-to-rest segment per waypoint pair.

    `waypoints` (K, n); `starts` (K,) the time each waypoint is reached (s); `segments` the
    ruckig 1-DoF trajectories of the path parameter (None for a zero-length segment);
    `profiles` their phase tables (`_profile_table`), from which `sample` evaluates them (None
    where ruckig's profiles are not readable: `profiles_readable`).
    """

    waypoints: np.ndarray
    starts: np.ndarray
    segments: tuple
    speed_scale: float
    profiles: np.ndarray | None

    @property
    def duration(self) -> float:
        return float(self.starts[-1])

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities, accelerations (len(times), n) at `times` (s), clipped to [0, duration].

        The path parameter s(t) and its derivatives are ruckig's own evaluation of each
        segment's profile (`Trajectory.at_time`: the phase whose end is the first after t, then
        p + dt (v + dt (a / 2 + dt j / 6)), v + dt (a + dt j / 2), a + dt j in that order; from
        the segment's duration on, the state at the last phase's end with jerk 0), done for all
        samples at once: the same numbers, bit for bit (tests/test_timing.py compares them). A
        zero-length segment stays at its waypoint (s = 0). Then every joint at once. Without a
        phase table, `at_time` of each sample (`_sample_by_ruckig`)."""
        times = np.clip(np.asarray(times, dtype=np.float64), 0.0, self.duration)
        seg = np.clip(np.searchsorted(self.starts, times, side="right") - 1, 0, len(self.segments) - 1)
        if self.profiles is None:
            return self._sample_by_ruckig(times, seg)
        local = times - self.starts[seg]
        table = self.profiles
        # ruckig: the phase is upper_bound over t_sum; at or after the duration (the end of the
        # last phase) the state at that end with jerk 0, from there: "phase" 7 of the table
        phase = (table[seg, :_PHASES] <= local[:, None]).sum(axis=1)
        at = seg * _TABLE_WIDTH + phase
        flat = table.ravel()
        dt = local - flat[at + _START]
        p0, v0, a0, j = flat[at + _P], flat[at + _V], flat[at + _A], flat[at + _J]
        s = p0 + dt * (v0 + dt * (a0 / 2 + dt * j / 6))
        sd = v0 + dt * (a0 + dt * j / 2)
        sdd = a0 + dt * j
        a = self.waypoints[seg]
        delta = self.waypoints[seg + 1] - a
        q = a + s[:, None] * delta
        qd = sd[:, None] * delta
        qdd = sdd[:, None] * delta
        return q, qd, qdd

    def _sample_by_ruckig(self, times: np.ndarray, seg: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`sample` through ruckig's public `Trajectory.at_time`, one sample at a time."""
        s, sd, sdd = np.zeros(len(times)), np.zeros(len(times)), np.zeros(len(times))
        for k, (i, t) in enumerate(zip(seg, times)):
            traj = self.segments[i]
            if traj is not None:
                (s[k],), (sd[k],), (sdd[k],) = traj.at_time(t - self.starts[i])
        a = self.waypoints[seg]
        delta = self.waypoints[seg + 1] - a
        return a + s[:, None] * delta, sd[:, None] * delta, sdd[:, None] * delta


# Columns of a profile table row, by phase k = 0..7: t_sum (7 phase end times, s), then for
# the 8 "phases" (the 7 of the profile and, as k = 7, the time from the last one's end on) the
# start time (s), the state at the start p, v, a and the jerk j. Phase 7 starts at t_sum[6] in
# ruckig's p[7], v[7], a[7] (it continues from there after the duration) with jerk 0.
_START = _PHASES
_P, _V, _A, _J = _START + 8, _START + 16, _START + 24, _START + 32
_TABLE_WIDTH = _START + 40


def _profile_table(segments: tuple) -> np.ndarray:
    """One row per segment (columns above); a zero-length segment (None) is s = 0 throughout."""
    table = np.zeros((len(segments), _TABLE_WIDTH))
    for i, traj in enumerate(segments):
        if traj is None:
            table[i, :_PHASES] = np.inf  # phase 0 forever, all zero
            continue
        profile = traj.profiles[0][0]
        t_sum = np.cumsum(profile.t)  # ruckig's t_sum: a partial sum in order
        if profile.brake.duration != 0.0 or profile.accel.duration != 0.0 or traj.duration != t_sum[-1]:
            raise ValueError("a rest-to-rest segment is its seven phases, without pre-phases")
        table[i, :_PHASES] = t_sum
        table[i, _START + 1 : _START + 8] = t_sum
        table[i, _P : _P + 8] = profile.p
        table[i, _V : _V + 8] = profile.v
        table[i, _A : _A + 8] = profile.a
        table[i, _J : _J + _PHASES] = profile.j
    return table


@lru_cache(maxsize=1)
def profiles_readable() -> bool:
    """Whether ruckig's profiles (phase durations `t`, phase start states `p`, `v`, `a`, jerks `j`,
    the `brake` and `accel` pre-phases) read as this module reads them: checked once, on a probe
    rest-to-rest segment, by sampling its phase table as `TimedPath.sample` does and comparing
    with the public `Trajectory.at_time`, bit for bit, at random times and every phase end."""
    try:
        inp = InputParameter(1)
        inp.current_position, inp.target_position = [0.0], [1.0]
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = [0.9], [1.7], [6.1]
        traj = Trajectory(1)
        if Ruckig(1).calculate(inp, traj) not in (Result.Working, Result.Finished):
            return False
        table = _profile_table((traj,))
    except (AttributeError, IndexError, TypeError, ValueError):
        return False
    probe = TimedPath(
        waypoints=np.array([[0.0], [1.0]]),
        starts=np.array([0.0, traj.duration]),
        segments=(traj,),
        speed_scale=1.0,
        profiles=table,
    )
    times = np.concatenate([np.linspace(-0.1, traj.duration + 0.1, 101), table[0, :_PHASES]])
    seg = np.zeros(len(times), dtype=np.int64)
    fast = probe.sample(times)
    public = probe._sample_by_ruckig(np.clip(times, 0.0, probe.duration), seg)
    return all(np.array_equal(f, p) for f, p in zip(fast, public))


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
    segments = tuple(segments)
    return TimedPath(
        waypoints=path,
        starts=np.array(starts),
        segments=segments,
        speed_scale=speed_scale,
        profiles=_profile_table(segments) if profiles_readable() else None,
    )
