"""The vectorized sampling of timed paths is ruckig's own evaluation, bit for bit."""

import numpy as np
import pytest
from beatguard import load_cell, timing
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
    times = np.concatenate(
        [
            rng.uniform(-0.5, timed.duration + 0.5, 3000),
            timed.starts,
            phase_ends[np.isfinite(phase_ends)],
            np.nextafter(timed.starts, -np.inf),
            np.nextafter(timed.starts, np.inf),
        ]
    )
    got = timed.sample(times)
    want = _ruckig_samples(timed, times)
    for g, w in zip(got, want):
        assert np.array_equal(g, w)
    end_q, end_qd, _ = timed.sample(np.array([timed.duration]))
    # at rest on the last waypoint (a + 1.0 * (b - a) rounds: not bit-equal to b)
    assert np.abs(end_q[0] - path[-1]).max() < 1e-15 and np.abs(end_qd).max() < 1e-12


def _path(cell, seed: int = 3) -> np.ndarray:
    path = cell.home + np.random.default_rng(seed).uniform(-1.0, 1.0, size=(6, cell.n_joints))
    path[3] = path[2]  # a zero-length segment
    return path


def test_the_profile_probe_refuses_a_table_that_is_not_ruckigs(monkeypatch):
    assert timing.profiles_readable()
    wrong = timing._profile_table

    def shifted(segments):
        table = wrong(segments)
        table[:, timing._J] += 1e-9  # the first phase's jerk off by a little
        return table

    monkeypatch.setattr(timing, "_profile_table", shifted)
    timing.profiles_readable.cache_clear()
    try:
        assert not timing.profiles_readable()
    finally:
        timing.profiles_readable.cache_clear()
        monkeypatch.undo()
    assert timing.profiles_readable()


def test_without_readable_profiles_sampling_asks_ruckig_and_gives_the_same_numbers(monkeypatch):
    cell = load_cell("dual-ur5")
    path = _path(cell)
    fast = time_parametrize(cell, path, speed_scale=0.7)
    monkeypatch.setattr(timing, "profiles_readable", lambda: False)
    slow = time_parametrize(cell, path, speed_scale=0.7)
    assert fast.profiles is not None and slow.profiles is None
    assert np.array_equal(slow.starts, fast.starts)
    times = np.concatenate(
        [
            np.random.default_rng(4).uniform(-0.5, fast.duration + 0.5, 2000),
            fast.starts,
            (fast.starts[:-1, None] + fast.profiles[:, :7]).ravel(),
        ]
    )
    for f, s in zip(fast.sample(times), slow.sample(times)):
        assert np.array_equal(f, s)


def test_without_readable_profiles_motions_are_approved_rest_to_rest_alike(monkeypatch):
    """No blending through waypoints without the phase tables: the approval of the rest-to-rest
    timing (as `--stop-at-waypoints`), the same as the fast path's."""
    from beatguard.approval import approve_timed_path
    from beatguard.blending import shortcut_for_time

    cell = load_cell("dual-ur5")
    step = np.array([0.3, -0.2, 0.2, 0.1, 0.2, 0.0] * 2)
    path = cell.home + np.array([0.0, 0.4, 0.7, 1.0])[:, None] * step
    path[1, 0] += 0.1  # a corner at an interior waypoint
    beat = 0.01
    expected = approve_timed_path(cell, time_parametrize(cell, path), beat)
    monkeypatch.setattr(timing, "profiles_readable", lambda: False)
    timed = time_parametrize(cell, path)
    approval, motion, used = shortcut_for_time(cell, timed, beat)
    assert motion is timed and used is timed
    assert (approval.status, approval.duration, approval.approval_id) == (
        expected.status,
        expected.duration,
        expected.approval_id,
    )
    assert np.array_equal(approval.q, expected.q) and np.array_equal(approval.t, expected.t)
