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

_PHASES = 7  # a ruckig profile: seven phases of constant jerk


@dataclass(frozen=True, slots=True)
class TimedPath:
    """A waypoint path with one timed rest-to-rest segment per waypoint pair.

    `waypoints` (K, n); `starts` (K,) the time each waypoint is reached (s); `segments` the
    ruckig 1-DoF trajectories of the path parameter (None for a zero-length segment);
    `profiles` their phase tables (`_profile_table`), from which `sample` evaluates them.
    """

    waypoints: np.ndarray
    starts: np.ndarray
    segments: tuple
    speed_scale: float
    profiles: np.ndarray = None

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
        zero-length segment stays at its waypoint (s = 0). Then every joint at once."""
        times = np.clip(np.asarray(times, dtype=np.float64), 0.0, self.duration)
        seg = np.clip(np.searchsorted(self.starts, times, side="right") - 1, 0, len(self.segments) - 1)
        local = times - self.starts[seg]
        table = self.profiles if self.profiles is not None else _profile_table(self.segments)
        rows = table[seg]
        t_sum = rows[:, _T_SUM : _T_SUM + _PHASES]
        phase = (t_sum <= local[:, None]).sum(axis=1)  # ruckig: upper_bound over t_sum
        # ruckig: at or after the duration (or past the last phase), the final state, jerk 0,
        # from the end of the last phase
        done = (phase >= _PHASES) | (local >= rows[:, _DURATION])
        k = np.minimum(phase, _PHASES - 1)
        pick = np.arange(len(times))
        start = np.where(phase > 0, t_sum[pick, np.maximum(phase - 1, 0)], 0.0)
        dt = np.where(done, local - t_sum[:, _PHASES - 1], local - start)
        p0 = np.where(done, rows[:, _P_END], rows[pick, _P + k])
        v0 = np.where(done, rows[:, _V_END], rows[pick, _V + k])
        a0 = np.where(done, rows[:, _A_END], rows[pick, _A + k])
        j = np.where(done, 0.0, rows[pick, _J + k])
        s = p0 + dt * (v0 + dt * (a0 / 2 + dt * j / 6))
        sd = v0 + dt * (a0 + dt * j / 2)
        sdd = a0 + dt * j
        a = self.waypoints[seg]
        delta = self.waypoints[seg + 1] - a
        q = a + s[:, None] * delta
        qd = sd[:, None] * delta
        qdd = sdd[:, None] * delta
        return q, qd, qdd


# Columns of a profile table row: t_sum (7 phase end times, s), p, v, a, j (7 each: the state at
# each phase's start and its jerk), p_end, v_end, a_end (the state at the last phase's end,
# ruckig's p[7], v[7], a[7], which it continues from after the duration), duration (s).
_T_SUM, _P, _V, _A, _J = 0, 7, 14, 21, 28
_P_END, _V_END, _A_END, _DURATION = 35, 36, 37, 38
_TABLE_WIDTH = 39


def _profile_table(segments: tuple) -> np.ndarray:
    """One row per segment (`_T_SUM`... columns); a zero-length segment (None) is s = 0 throughout."""
    table = np.zeros((len(segments), _TABLE_WIDTH))
    table[:, _DURATION] = np.inf
    for i, traj in enumerate(segments):
        if traj is None:
            table[i, _T_SUM : _T_SUM + _PHASES] = np.inf
            continue
        profile = traj.profiles[0][0]
        if profile.brake.duration != 0.0 or profile.accel.duration != 0.0:
            raise ValueError("a rest-to-rest segment has no brake or acceleration pre-phase")
        table[i, _T_SUM : _T_SUM + _PHASES] = np.cumsum(profile.t)  # ruckig's t_sum: a partial sum in order
        table[i, _P : _P + _PHASES] = profile.p[:_PHASES]
        table[i, _V : _V + _PHASES] = profile.v[:_PHASES]
        table[i, _A : _A + _PHASES] = profile.a[:_PHASES]
        table[i, _J : _J + _PHASES] = profile.j
        table[i, _P_END], table[i, _V_END], table[i, _A_END] = profile.p[_PHASES], profile.v[_PHASES], profile.a[_PHASES]
        table[i, _DURATION] = traj.duration
    return table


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
    return TimedPath(waypoints=path, starts=np.array(starts), segments=segments, speed_scale=speed_scale,
                     profiles=_profile_table(segments))  # fmt: skip
