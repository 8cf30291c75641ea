"""The vectorized sampling of timed paths is ruckig's own evaluation, bit for bit."""

import numpy as np
import pytest
from beatguard import load_cell
from beatguard.timing import time_parametrize


def _ruckig_samples(timed, times):
    """What ruckig's `Trajectory.at_time` gives, one sample at a time (the reference)."""
    times = np.clip(times, 0.0, timed.duration)
    seg = np.clip(np.searchsorted(timed.starts, times, side="right") - 1, 0, len(timed.segments) - 1)
    n = timed.waypoints.shape[1]
    q, qd, qdd = (np.empty((len(times), n)) for _ in range(3))
    for k, (i, t) in enumerate(zip(seg, times)):
        traj = timed.segments[i]
        s = sd = sdd = 0.0
        if traj is not None:
            (s,), (sd,), (sdd,) = traj.at_time(t - timed.starts[i])
        a, delta = timed.waypoints[i], timed.waypoints[i + 1] - timed.waypoints[i]
        q[k], qd[k], qdd[k] = a + s * delta, sd * delta, sdd * delta
    return q, qd, qdd


@pytest.mark.parametrize("seed", range(5))
def test_sampling_equals_ruckig_at_time_bit_for_bit(seed):
    cell = load_cell("dual-ur5")
    rng = np.random.default_rng(seed)
    path = cell.home + rng.uniform(-1.0, 1.0, size=(6, cell.n_joints))
    path[3] = path[2]  # a zero-length segment stays at its waypoint
    timed = time_parametrize(cell, path, speed_scale=rng.uniform(0.2, 1.0))
    # random times, every segment boundary and phase boundary, before the start and past the end
    phase_ends = (timed.starts[:-1, None] + timed.profiles[:, :7]).ravel()
    times = np.concatenate([rng.uniform(-0.5, timed.duration + 0.5, 3000), timed.starts, phase_ends[np.isfinite(phase_ends)],
                            np.nextafter(timed.starts, -np.inf), np.nextafter(timed.starts, np.inf)])  # fmt: skip
    got = timed.sample(times)
    want = _ruckig_samples(timed, times)
    for g, w in zip(got, want):
        assert np.array_equal(g, w)
    end_q, end_qd, _ = timed.sample(np.array([timed.duration]))
    # at rest on the last waypoint (a + 1.0 * (b - a) rounds: not bit-equal to b)
    assert np.abs(end_q[0] - path[-1]).max() < 1e-15 and np.abs(end_qd).max() < 1e-12
