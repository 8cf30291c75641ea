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
from beatguard.curves import hermite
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
        # and the motion approved, the quintic through them, is clear and within the limits between them
        assert approval.interpolation == "quintic"
        q, qd, qdd = hermite(approval.t, approval.q, approval.qd, approval.qdd).sample(t)
        assert check_batch(cell, q, mode=CheckMode.MINIMUM).distance.min() >= cell.margin
        assert (np.abs(qd) <= vmax * (1 + 1e-9)).all() and (np.abs(qdd) <= amax * (1 + 1e-9)).all()
    assert faster >= 2  # blending gains time on most detours


def test_the_waypoint_velocities_chosen_are_within_the_limits_and_never_slower(cell, plans, monkeypatch):
    """`fastest_velocities` keeps every joint within its velocity limit, and the blend it times
    is never longer than the heuristic velocities' (its scale 1 is among those tried)."""
    from beatguard import blending

    vmax = np.array([j.max_velocity for j in cell.joints]) * HEADROOM
    for result in plans:
        chosen, stops = time_blended(cell, result.timed)
        assert (np.abs(chosen.velocities) <= vmax * (1 + 1e-12)).all()
        with monkeypatch.context() as m:
            m.setattr(blending, "fastest_velocities", lambda otg, path, v, stops, limits: v)
            heuristic, stops_h = time_blended(cell, result.timed)
        assert (stops == stops_h).all()
        assert chosen.duration <= heuristic.duration + 1e-9
        assert not np.array_equal(chosen.velocities, heuristic.velocities)  # the search moved some waypoint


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


def _detour() -> dict:
    """The bench suite's first problem of the cell whose straight line collides (rad)."""
    problems = json.loads((resources.files("beatguard.bench") / "problems.json").read_text())["cells"][CELL]
    return next(p for p in problems if p["detour"])


def _cli_json(capsys, *argv):
    from beatguard.service.cli import main

    code = main(list(argv))
    return code, json.loads(capsys.readouterr().out)


def test_a_plan_is_blended_by_default_and_its_reply_reapproves_to_the_same_id(tmp_path, capsys):
    """`plan` times through the waypoints (`quintic` in the reply); `approve` of its --out file
    certifies that same spline and gives back the same approval id; read as linear, the same
    samples are another motion with another id; --stop-at-waypoints is today's linear timing."""
    detour = _detour()  # its straight line collides: a blend has waypoints
    start, goal = (",".join(repr(x) for x in detour[k]) for k in ("start", "goal"))
    out = tmp_path / "plan.json"
    code, reply = _cli_json(capsys, "plan", CELL, "--start", start, "--goal", goal, "--seed", "1", "--json", "--out", str(out))
    assert code == 0 and reply["status"] == "approved" and reply["trajectory"]["interpolation"] == "quintic"
    code, again = _cli_json(capsys, "approve", CELL, str(out), "--json")
    assert code == 0 and again["trajectory"]["interpolation"] == "quintic"
    assert again["approval_id"] == reply["approval_id"]
    code, linear = _cli_json(capsys, "approve", CELL, str(out), "--json", "--interpolation", "linear")
    assert linear["trajectory"]["interpolation"] == "linear" and linear["approval_id"] != reply["approval_id"]
    code, stopped = _cli_json(
        capsys, "plan", CELL, "--start", start, "--goal", goal, "--seed", "1", "--json", "--stop-at-waypoints"
    )
    assert code == 0 and stopped["trajectory"]["interpolation"] == "linear"
    # the same search; the blended plan may drop waypoints its margin does not need
    assert all(q in stopped["path"] for q in reply["path"]) and len(reply["path"]) <= len(stopped["path"])
    assert stopped["trajectory"]["duration"] >= reply["trajectory"]["duration"]


def test_a_plans_motion_is_the_spline_its_approval_certified(cell, plans):
    """`PlanResult.motion` evaluates the approved motion: at the approval's own samples it gives
    their positions, velocities and accelerations; with stop_at_waypoints it is `timed`."""
    for result in plans:
        a = result.approval
        assert a.interpolation == "quintic"
        q, qd, qdd = result.motion.sample(a.t)
        np.testing.assert_allclose(q, a.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(qd, a.qd, rtol=0, atol=1e-9)
        np.testing.assert_allclose(qdd, a.qdd, rtol=0, atol=1e-6)
    p = [p for p in json.loads((resources.files("beatguard.bench") / "problems.json").read_text())["cells"][CELL] if p["detour"]][
        0
    ]
    stopped = plan(cell, np.array(p["start"]), np.array(p["goal"]), seed=1, time_limit=2.0, stop_at_waypoints=True)
    assert stopped.motion is stopped.timed and stopped.approval.interpolation == "linear"


def test_stop_at_waypoints_must_be_a_boolean_in_a_request(cell):
    from beatguard import BadInput
    from beatguard.service.handlers import do_plan

    detour = _detour()
    body = {"start": detour["start"], "goal": detour["goal"], "seed": 1}
    for bad in ("yes", 1, None):
        with pytest.raises(BadInput) as err:
            do_plan(cell, {**body, "stop_at_waypoints": bad})
        assert err.value.field == "stop_at_waypoints"
    reply, _ = do_plan(cell, {**body, "stop_at_waypoints": True})
    assert reply["status"] == "approved" and reply["trajectory"]["interpolation"] == "linear"
    reply, _ = do_plan(cell, {**body, "stop_at_waypoints": False})
    assert reply["status"] == "approved" and reply["trajectory"]["interpolation"] == "quintic"


def test_waypoints_whose_neighbours_see_each_other_are_dropped_and_the_motion_is_faster(cell, plans):
    """`drop_waypoints` keeps a subsequence of the path whose every chord is certified at the
    cell's margin, the ends and the detour kept (each straight start-goal line collides);
    `shortcut_for_time` of a path with a needless corner added is approved without it, and
    faster than the blend through it."""
    from beatguard._core.layout import certification
    from beatguard.blending import CHORD_BUDGET, drop_waypoints, shortcut_for_time
    from beatguard.detector import segment_certificate
    from beatguard.timing import time_parametrize

    def certified(a, b):
        return certification(segment_certificate(cell, a, b, CHORD_BUDGET)).certified

    rng = np.random.default_rng(5)
    for result in plans:
        p = result.path
        corner = 0.5 * (p[0] + p[1]) + rng.choice([-0.03, 0.03], size=cell.n_joints)  # rad off the chord
        assert check_batch(cell, corner[None]).valid.all()
        path = np.vstack([p[:1], corner, p[1:]])
        kept = drop_waypoints(cell, path)
        assert 2 < len(kept) < len(path) and not (np.abs(kept - corner).max(axis=1) == 0).any()
        rows = [int(np.flatnonzero((path == q).all(axis=1))[0]) for q in kept]
        assert rows[0] == 0 and rows[-1] == len(path) - 1 and rows == sorted(set(rows))  # a subsequence, ends kept
        assert all(certified(a, b) for a, b in zip(kept[:-1], kept[1:]))
        assert not certified(path[0], path[-1])
        timed = time_parametrize(cell, path)
        approval, motion, used = shortcut_for_time(cell, timed, cell.beat)
        through, _ = approve_blended(cell, timed, cell.beat)
        assert approval.approved and through.approved
        assert len(used.waypoints) < len(path) and not (np.abs(used.waypoints - corner).max(axis=1) == 0).any()
        assert approval.duration < through.duration - 1e-3


def test_a_shortcut_approved_but_slower_stands_when_the_path_through_its_corners_is_rejected(cell, plans, monkeypatch):
    """`shortcut_for_time` never gives up an approved motion for a rejection: a path through a
    colliding corner, whose shortcut is approved, returns the shortcut's approval even when the
    blend through the corner is (made to look) faster."""
    from types import SimpleNamespace

    from beatguard import blending
    from beatguard.timing import time_parametrize

    p = plans[0].path
    rng = np.random.default_rng(9)
    corner = None
    for _ in range(400):  # bounded: a state off the first segment that collides
        q = 0.5 * (p[0] + p[1]) + rng.uniform(-1.5, 1.5, size=cell.n_joints)
        q = np.clip(q, cell.lower, cell.upper)
        if not check_batch(cell, q[None]).valid[0]:
            corner = q
            break
    assert corner is not None
    timed = time_parametrize(cell, np.vstack([p[:1], corner, p[1:]]))
    assert not approve_blended(cell, timed, cell.beat)[0].approved
    real = blending.time_blended

    def blend_looks_instant(c, t, stops=None):  # the comparison's call (no stops) says 0 s: any shortcut is "slower"
        return (SimpleNamespace(duration=0.0), None) if stops is None and t is timed else real(c, t, stops)

    monkeypatch.setattr(blending, "time_blended", blend_looks_instant)
    approval, _, used = blending.shortcut_for_time(cell, timed, cell.beat)
    assert approval.approved and not (np.abs(used.waypoints - corner).max(axis=1) == 0).any()
