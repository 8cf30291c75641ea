"""Planning (real OMPL), timing (real ruckig) and approval at the working beat."""

import json
import math

import numpy as np
import pytest
from beatguard import BadInput, CheckMode, check, check_batch, load_cell
from beatguard.approval import ViolationKind, approve_path, approve_trajectory, beat_times
from beatguard.planning import PlanStatus, plan, setup_ompl
from beatguard.service.cli import main
from beatguard.timing import time_parametrize
from conftest import DATA

UP = np.radians([90.0, 0.0, 0.0, -90.0, 0.0, 0.0])  # planar cell: both arms point to +y


def valid_pair(cell, seed, spread=1.2):
    """A reproducible valid start/goal pair of `cell`: random states within `spread` (rad / m
    where the range allows) of the home pose, in the same free region as home."""
    rng = np.random.default_rng(seed)
    lo = np.maximum(cell.lower, cell.home - spread)
    hi = np.minimum(cell.upper, cell.home + spread)
    while True:
        states = rng.uniform(lo, hi, size=(200, cell.n_joints))
        ok = states[check_batch(cell, states).valid]
        if len(ok) >= 2:
            return ok[0], ok[1]


def detour_pair(cell, seed):
    """A valid start/goal pair whose straight joint-space line collides: the planner must detour."""
    rng = np.random.default_rng(seed)
    lo = np.maximum(cell.lower, cell.home - 1.2)
    hi = np.minimum(cell.upper, cell.home + 1.2)
    states = rng.uniform(lo, hi, size=(400, cell.n_joints))
    ok = states[check_batch(cell, states).valid]
    for a, b in zip(ok[0::2], ok[1::2]):
        if not approve_path(cell, [a, b]).approved:
            return a, b
    raise AssertionError("no detour pair found")


def recheck_finer(cell, approval, factor=10):
    """The approved motion re-checked at a beat `factor` times finer (linear between samples)."""
    t = approval.t
    fine = beat_times(t[0], t[-1], approval.beat / factor)
    q = np.column_stack([np.interp(fine, t, approval.q[:, j]) for j in range(cell.n_joints)])
    return check_batch(cell, q)


@pytest.mark.parametrize("cell_id", ["sr5a", "sr10c", "dual-ur5", "zu3-g10"])
def test_planned_trajectories_are_approved_and_clear_at_a_finer_beat(cell_id):
    cell = load_cell(cell_id)
    start, goal = valid_pair(cell, seed=4)
    result = plan(cell, start, goal, seed=11, time_limit=5.0)
    assert result.status == PlanStatus.APPROVED, result.reason
    approval = result.approval
    assert approval.certified and approval.approval_id and len(approval.approval_id) == 64
    assert np.allclose(approval.q[0], start) and np.allclose(approval.q[-1], goal)
    assert np.all(np.diff(approval.t) <= cell.beat + 1e-12)
    finer = recheck_finer(cell, approval)
    assert finer.valid.all()
    assert approval.min_distance >= cell.margin
    vmax = np.array([j.max_velocity for j in cell.joints])
    assert np.all(np.abs(approval.qd) <= vmax * (1 + 1e-6))


def test_same_seed_same_path_and_different_seed_differs():
    cell = load_cell("dual-ur5")
    start, goal = detour_pair(cell, seed=8)
    a = plan(cell, start, goal, seed=5, time_limit=5.0)
    b = plan(cell, start, goal, seed=5, time_limit=5.0)
    c = plan(cell, start, goal, seed=6, time_limit=5.0)
    assert a.status == b.status == PlanStatus.APPROVED
    assert np.array_equal(a.path, b.path)
    assert a.approval.approval_id == b.approval.approval_id
    assert len(a.path) > 2
    assert c.path is None or c.path.shape != a.path.shape or not np.allclose(a.path, c.path)


def first_contact(cell, timed, n=20001):
    """Ground truth by brute force: the first of n evenly spaced instants whose state collides."""
    times = np.linspace(0.0, timed.duration, n)
    batch = check_batch(cell, timed.sample(times)[0], mode=CheckMode.MINIMUM)
    k = int(np.argmax(~batch.valid))
    assert not batch.valid[k]
    return times[k], set(cell.pair_names[batch.pair[k]])


def test_straight_line_through_a_collision_is_rejected_with_time_and_pair(planar_cell):
    # Both ends valid; turning arm a from +y to -y sweeps its load through the post.
    start, goal = UP.copy(), UP.copy()
    goal[0] = math.radians(-90.0)
    assert check(planar_cell, start).valid and check(planar_cell, goal).valid
    approval = approve_path(planar_cell, [start, goal])
    assert not approval.approved and approval.approval_id is None
    v = approval.violation
    assert v.kind == ViolationKind.COLLISION
    t_contact, pair = first_contact(planar_cell, time_parametrize(planar_cell, np.array([start, goal])))
    assert {v.a, v.b} == pair == {"a/load", "obstacle/post"}
    assert t_contact - planar_cell.beat <= v.t <= t_contact + 1e-3


def test_collision_between_coarse_beats_is_still_caught(planar_cell):
    # At a 0.5 s beat the samples straddle the contact: only the certification can see it.
    start, goal = UP.copy(), UP.copy()
    goal[0] = math.radians(-90.0)
    timed = time_parametrize(planar_cell, np.array([start, goal]))
    t = np.linspace(0.0, timed.duration, 2)  # just the two ends
    q = timed.sample(t)[0]
    approval = approve_trajectory(planar_cell, t, q, beat=1.0)
    assert not approval.approved
    assert approval.violation.kind == ViolationKind.COLLISION
    assert approval.violation.sample is None  # between samples
    t_contact, pair = first_contact(planar_cell, timed)
    assert {approval.violation.a, approval.violation.b} == pair


def test_timed_trajectory_over_the_velocity_limit_is_rejected(planar_cell):
    start, goal = UP.copy(), UP.copy()
    goal[3] = math.radians(-120.0)  # b turns 30 deg away from a and the post: collision-free
    timed = time_parametrize(planar_cell, np.array([start, goal]))
    ok = approve_trajectory(planar_cell, *_samples(timed))
    assert ok.approved
    # b/j1 at a constant 135 deg/s (its limit is 90 deg/s), zero acceleration
    t = np.arange(0.0, 0.224, 0.004)
    q = np.tile(start, (len(t), 1))
    q[:, 3] = start[3] - math.radians(135.0) * t
    fast = approve_trajectory(planar_cell, t, q)
    assert not fast.approved
    assert fast.violation.kind == ViolationKind.VELOCITY_LIMIT
    assert fast.violation.joint == "b/j1" and fast.violation.t == 0.0
    assert fast.violation.value == pytest.approx(-math.radians(135.0))


def _samples(timed, beat=0.004):
    t = beat_times(0.0, timed.duration, beat)
    return t, timed.sample(t)[0]


def test_joint_limit_in_a_trajectory_is_rejected(planar_cell):
    t = np.array([0.0, 4.0, 8.0])
    q = np.array([UP, UP, UP])
    q[1, 0] = math.radians(172.0)  # a/j1 at 20.5 deg/s from 90 up to 172 deg at t = 4 s: its limit is 170 deg
    approval = approve_trajectory(planar_cell, t, q)
    assert approval.violation.kind == ViolationKind.JOINT_LIMIT
    assert approval.violation.joint == "a/j1"
    assert approval.violation.t == pytest.approx(4.0 * 80.0 / 82.0, abs=0.004)


def test_invalid_start_or_goal_rejected_up_front_naming_the_pair(planar_cell):
    result = plan(planar_cell, np.zeros(6), UP, seed=1)
    assert result.status == PlanStatus.REJECTED
    assert result.violation["at"] == "start" and result.violation["kind"] == "collision"
    assert "start state is invalid" in result.reason and result.violation["a"].startswith(("a/", "b/"))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"start": [0.0] * 5}, "start: expected 6 joint values"),
        ({"goal": [0.0, 0.0, 0.0, 0.0, 0.0, float("nan")]}, "goal: non-finite"),
        ({"planner": "RRTsharp"}, "planner: unknown planner 'RRTsharp'"),
        ({"beat": -0.004}, "beat: expected a number of seconds"),
        ({"time_limit": 0}, "time_limit: expected seconds"),
        ({"time_limit": 1e9}, "time_limit: expected seconds"),
        ({"speed_scale": 2.0}, "speed_scale: expected a number in"),
        ({"seed": -3}, "seed: expected an integer"),
    ],
)
def test_bad_plan_arguments(planar_cell, kwargs, match):
    args = {"start": UP, "goal": UP, **kwargs}
    start, goal = args.pop("start"), args.pop("goal")
    with pytest.raises(BadInput, match=match):
        plan(planar_cell, start, goal, **args)


def test_planner_names(planar_cell):
    start, goal = UP.copy(), UP.copy()
    goal[3] = math.radians(-120.0)
    for name in ("RRT*", "KPIECE1", "bitstar", "PRM"):
        result = plan(planar_cell, start, goal, planner=name, time_limit=0.5, seed=3)
        assert result.status == PlanStatus.APPROVED, (name, result.reason)


def test_safety_plugin_in_a_users_simple_setup(planar_cell):
    from ompl import base as ob
    from ompl import geometric as og

    wired = setup_ompl(planar_cell)
    state = wired.space.allocState()
    for i, v in enumerate(np.zeros(6)):
        state[i] = float(v)
    assert wired.checker.isValid(state) is False
    assert wired.checker.clearance(state) < planar_cell.margin
    for i, v in enumerate(UP):
        state[i] = float(v)
    assert wired.checker.isValid(state) is True
    goal = wired.space.allocState()
    for i, v in enumerate(UP):
        goal[i] = float(v)
    goal[0] = math.radians(-90.0)  # through the other arm
    assert wired.motion.checkMotion(state, goal) is False
    goal[0] = math.radians(100.0)
    assert wired.motion.checkMotion(state, goal) is True
    wired.setup.setStartAndGoalStates(state, goal)
    wired.setup.setPlanner(og.RRTConnect(wired.setup.getSpaceInformation()))
    assert wired.setup.solve(1.0).getStatus() == ob.PlannerStatus.EXACT_SOLUTION


def test_cli_plan_out_and_approve_back(tmp_path, capsys):
    cell = str(DATA / "planar_cell.toml")
    out = tmp_path / "plan.json"
    code = main(
        [
            "plan",
            cell,
            "--start",
            "90,0,0,-90,0,0",
            "--goal",
            "90,0,0,-120,0,0",
            "--deg",
            "--seed",
            "2",
            "--json",
            "--out",
            str(out),
        ]
    )
    printed = json.loads(capsys.readouterr().out)
    assert code == 0 and printed["status"] == "approved"
    for key in (
        "status",
        "reason",
        "planner",
        "seed",
        "timing_ms",
        "path",
        "trajectory",
        "min_distance",
        "min_distance_at",
        "certified",
        "approval_id",
    ):
        assert key in printed
    assert set(printed["timing_ms"]) == {"plan", "simplify", "parametrize", "approve", "total"}
    assert set(printed["trajectory"]) == {"beat", "duration", "t", "q", "qd", "qdd", "interpolation"}
    code = main(["approve", cell, str(out), "--json"])
    again = json.loads(capsys.readouterr().out)
    assert code == 0 and again["approval_id"] == printed["approval_id"]


def test_cli_approve_rejects_and_bad_input(tmp_path, capsys):
    cell = str(DATA / "planar_cell.toml")
    path = tmp_path / "path.json"
    path.write_text(json.dumps({"path": [[90, 0, 0, -90, 0, 0], [-90, 0, 0, -90, 0, 0]], "units": "deg"}))
    code = main(["approve", cell, str(path), "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 1 and data["status"] == "rejected" and data["violation"]["kind"] == "collision"
    for content, message in [
        ("{", "not valid JSON"),
        (json.dumps({"path": [[1, 2, 3]]}), "path: expected 2 to"),
        (json.dumps({"path": [[1, 2, 3], [1, 2, 3]]}), "path[0]: expected 6 joint values"),
        (json.dumps({"trajectory": {"t": [0, 1]}}), "trajectory.q: required field is missing"),
        (json.dumps({"trajectory": {"t": [0, 0], "q": [[0] * 6, [0] * 6]}}), "strictly increasing"),
        (json.dumps({"path": [[0] * 6, [0] * 6], "speed": 3}), "unknown field(s) speed"),
    ]:
        path.write_text(content)
        code = main(["approve", cell, str(path)])
        captured = capsys.readouterr()
        assert code == 2 and message in captured.err, (content, captured.err)


def test_cli_approves_several_files_in_order(tmp_path, capsys):
    cell = str(DATA / "planar_cell.toml")
    good, bad = tmp_path / "good.json", tmp_path / "bad.json"
    good.write_text(json.dumps({"path": [[90, 0, 0, -90, 0, 0], [90, 0, 0, -120, 0, 0]], "units": "deg"}))
    bad.write_text(json.dumps({"path": [[90, 0, 0, -90, 0, 0], [-90, 0, 0, -90, 0, 0]], "units": "deg"}))
    code = main(["approve", cell, str(good), str(bad), str(good), "--json"])
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert code == 1
    assert [d["status"] for d in lines] == ["approved", "rejected", "approved"]
    (tmp_path / "broken.json").write_text("[")
    assert main(["approve", cell, str(good), str(tmp_path / "broken.json")]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "broken.json: not valid JSON" in captured.err
