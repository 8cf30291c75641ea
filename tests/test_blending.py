"""Blended plans (planner/blending.py): timed through the waypoints, certified as the motion
produced, audited densely; stopping everywhere is today's timing exactly."""

from __future__ import annotations

import json
from importlib import resources

import numpy as np
import pytest
from beatguard import check_batch, load_cell
from beatguard.approval import approve_timed_path
from beatguard.blending import HEADROOM, approve_blended, time_blended
from beatguard.detector import CheckMode
from beatguard.planning import plan

CELL = "dual-ur5"
AUDIT = 0.0005  # s


@pytest.fixture(scope="module")
def cell():
    return load_cell(CELL)


@pytest.fixture(scope="module")
def plans(cell):
    problems = json.loads((resources.files("beatguard.bench") / "problems.json").read_text())["cells"][CELL]
    out = []
    for p in [p for p in problems if p["detour"]][:3]:
        result = plan(cell, np.array(p["start"]), np.array(p["goal"]), seed=1, time_limit=2.0)
        assert result.approval is not None and result.approval.approved, result.reason
        out.append(result)
    return out


def test_blended_plans_are_approved_and_clear_at_every_audit_sample(cell, plans):
    vmax = np.array([j.max_velocity for j in cell.joints])
    amax = np.array([j.max_acceleration for j in cell.joints])
    faster = 0
    for result in plans:
        approval, motion = approve_blended(cell, result.timed, cell.beat)
        assert approval.approved, approval.reason
        assert motion.duration <= result.timed.duration + 1e-9
        faster += motion.duration < result.timed.duration - 1e-3
        t = np.append(np.arange(0.0, motion.duration, AUDIT), motion.duration)
        q, qd, qdd = motion.sample(t)
        assert check_batch(cell, q, mode=CheckMode.MINIMUM).distance.min() >= cell.margin
        assert (np.abs(qd) <= vmax * (1 + 1e-9)).all() and (np.abs(qdd) <= amax * (1 + 1e-9)).all()
        assert np.abs(qd[[0, -1]]).max() < 1e-9 and np.abs(qdd[[0, -1]]).max() < 1e-9  # at rest at both ends
        if hasattr(motion, "waypoints"):
            at = motion.sample(motion.starts)[0]
            assert np.abs(at - motion.waypoints).max() < 1e-9  # it passes through every waypoint
        # the approval's own samples are the motion's, at the beat
        assert np.array_equal(approval.q, motion.sample(approval.t)[0])
    assert faster >= 2  # blending gains time on most detours


def test_stopping_at_every_waypoint_is_todays_timing(cell, plans):
    for result in plans:
        timed = result.timed
        blended, stops = time_blended(cell, timed, np.ones(len(timed.waypoints), dtype=bool))
        assert stops.all()
        assert blended.duration == pytest.approx(timed.duration, abs=1e-12)
        t = np.linspace(0.0, timed.duration, 997)
        assert np.abs(blended.sample(t)[0] - timed.sample(t)[0]).max() < 1e-12
    today = approve_timed_path(cell, plans[0].timed, cell.beat)
    assert today.approved and today.interpolation == "linear"


def test_a_blended_segment_is_ruckigs_motion(cell, plans):
    # the cubic pieces reproduce ruckig's own evaluation of each segment
    from ruckig import InputParameter, Ruckig, Synchronization, Trajectory

    timed = max(plans, key=lambda r: len(r.path)).timed
    blended, stops = time_blended(cell, timed)
    n = cell.n_joints
    for seg in range(len(timed.waypoints) - 1):
        if stops[seg] and stops[seg + 1]:
            continue
        inp = InputParameter(n)
        inp.current_position, inp.target_position = timed.waypoints[seg].tolist(), timed.waypoints[seg + 1].tolist()
        inp.current_velocity = blended.velocities[seg].tolist()
        inp.target_velocity = blended.velocities[seg + 1].tolist()
        inp.max_velocity = [j.max_velocity * HEADROOM for j in cell.joints]
        inp.max_acceleration = [j.max_acceleration * HEADROOM for j in cell.joints]
        inp.max_jerk = [j.max_jerk * HEADROOM for j in cell.joints]
        inp.synchronization = Synchronization.Time
        traj = Trajectory(n)
        Ruckig(n).calculate(inp, traj)
        t0 = blended.starts[seg]
        assert blended.starts[seg + 1] - t0 == pytest.approx(traj.duration, abs=1e-12)
        for local in np.linspace(0.0, traj.duration, 41):
            p, v, a = traj.at_time(local)
            q, qd, qdd = (x[0] for x in blended.sample([t0 + local]))
            assert np.abs(q - p).max() < 1e-9 and np.abs(qd - v).max() < 1e-8 and np.abs(qdd - a).max() < 1e-6
