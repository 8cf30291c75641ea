"""`beatguard bench plan`: the planning pipeline on a fixed suite of problems for every built-in cell.

The suite (`bench/problems.json`) is made once by `beatguard bench plan --regenerate`: seeded
random start/goal pairs near each cell's home pose, valid at both ends, most of them chosen
so that the straight joint-space line between them collides (the planner must detour past
the other arm, the loads or the obstacles), each confirmed solvable once with a long time
limit. The benchmark then plans every problem with the benchmark time limit and reports per
cell (JSON `{"cells": {cell: {...}}}`):

- `success_rate`: fraction approved within the time limit,
- `plan_ms`, `parametrize_ms`, `approve_ms`, `total_ms`: `{"median", "p95"}` over the problems
  (`plan_ms` includes simplification),
- `checks_per_plan`: median configurations checked by the planner (states and motion subdivisions),
- `duration_s`: median trajectory duration (rest-to-rest at every waypoint, what is approved),
- `duration_blended_s`, `blended_vs_stop_ratio`: the same paths timed through the waypoints
  with non-zero velocity (leaves the checked lines; not approved), for comparison,
- `strict_correct_rate`: fraction of approved trajectories still collision-free when the
  ruckig trajectory is re-sampled at a 10x finer beat (must be 1.0),
- `detour_fraction`: fraction of problems whose straight line collides.

Also `approve_10s_ms`: approving a planned dual-UR5 trajectory slowed to 10 s (2,500 beat samples).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from beatguard import check_batch, load_cell
from beatguard import robots as robot_files
from beatguard.approval import approve_path, approve_timed_path, beat_times
from beatguard.planning import PlanStatus, plan
from beatguard.progress import Progress
from beatguard.timing import time_parametrize

SUITE = Path(__file__).with_name("problems.json")
PER_CELL = 30
CONFIRM_TIME_LIMIT = 10.0  # s, once, when the suite is made
SPREAD = 1.5  # rad (or m, within the ranges) around home


def _candidates(cell, rng, n: int) -> np.ndarray:
    lo = np.maximum(cell.lower, cell.home - SPREAD)
    hi = np.minimum(cell.upper, cell.home + SPREAD)
    states = rng.uniform(lo, hi, size=(n, cell.n_joints))
    return states[check_batch(cell, states).valid]


def generate(per_cell: int = PER_CELL, seed: int = 2024, progress=print) -> dict:
    """A new suite: per cell, `per_cell` confirmed problems, two thirds of them detours."""
    suite = {"seed": seed, "confirm_time_limit_s": CONFIRM_TIME_LIMIT, "cells": {}}
    for cell_id in robot_files.cell_ids():
        cell = load_cell(cell_id)
        rng = np.random.default_rng([seed, len(cell_id)])
        problems, detours = [], 0
        while len(problems) < per_cell:
            states = _candidates(cell, rng, 400)
            for a, b in zip(states[0::2], states[1::2]):
                if len(problems) >= per_cell:
                    break
                detour = not approve_path(cell, [a, b]).approved
                if not detour and 3 * (len(problems) - detours) >= per_cell:
                    continue  # enough direct problems: keep looking for detours
                result = plan(cell, a, b, time_limit=CONFIRM_TIME_LIMIT, seed=1)
                if result.status == PlanStatus.APPROVED:
                    problems.append({"start": a.tolist(), "goal": b.tolist(), "detour": detour})
                    detours += detour
        suite["cells"][cell_id] = problems
        progress(f"{cell_id}: {len(problems)} problems, {detours} detours")
    return suite


def blended_duration(cell, path: np.ndarray, timed) -> float:
    """Duration (s) of the same waypoints timed *through* the interior waypoints with non-zero
    velocity (multi-DoF ruckig per segment, time-synchronized): the faster variant that leaves
    the straight lines the planner checked. For comparison only; beatguard does not approve it.

    Waypoint velocity, per joint: zero where the joint reverses, else the smaller of the
    adjacent rest-to-rest segments' mean joint speeds, signed along the motion."""
    from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory

    n = cell.n_joints
    durations = np.diff(timed.starts)
    v = np.zeros_like(path)
    for i in range(1, len(path) - 1):
        d_in, d_out = path[i] - path[i - 1], path[i + 1] - path[i]
        if durations[i - 1] <= 0 or durations[i] <= 0:
            continue
        speed = np.minimum(np.abs(d_in) / durations[i - 1], np.abs(d_out) / durations[i])
        v[i] = np.where(np.sign(d_in) == np.sign(d_out), np.sign(d_out) * speed, 0.0)
    otg = Ruckig(n)
    total = 0.0
    for i in range(len(path) - 1):
        inp = InputParameter(n)
        inp.current_position, inp.target_position = path[i].tolist(), path[i + 1].tolist()
        inp.current_velocity, inp.target_velocity = v[i].tolist(), v[i + 1].tolist()
        inp.current_acceleration = inp.target_acceleration = [0.0] * n
        inp.max_velocity = [j.max_velocity for j in cell.joints]
        inp.max_acceleration = [j.max_acceleration for j in cell.joints]
        inp.max_jerk = [j.max_jerk for j in cell.joints]
        inp.synchronization = Synchronization.Time
        traj = Trajectory(n)
        if otg.calculate(inp, traj) not in (Result.Working, Result.Finished):
            return float("nan")
        total += traj.duration
    return total


def _stats(values) -> dict:
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0:
        return {"median": None, "p95": None}
    return {"median": round(float(np.median(values)), 3), "p95": round(float(np.percentile(values, 95)), 3)}


def _strict_ok(cell, result) -> bool:
    fine = beat_times(0.0, result.timed.duration, result.approval.beat / 10.0)
    return bool(check_batch(cell, result.timed.sample(fine)[0]).valid.all())


def run_cell(cell_id: str, problems: list[dict], time_limit: float, show_progress: bool = False) -> dict:
    cell = load_cell(cell_id)
    plan(cell, problems[0]["start"], problems[0]["goal"], time_limit=time_limit, seed=1)  # warm up the kernels
    rows = {"plan": [], "parametrize": [], "approve": [], "total": [], "checks": [], "duration": [], "blended": []}
    approved = strict = 0
    with Progress(len(problems), f"{cell_id:<9}", enabled=show_progress) as bar:
        for k, problem in enumerate(problems):
            result = plan(cell, problem["start"], problem["goal"], time_limit=time_limit, seed=k + 1)
            bar.advance()
            if result.status != PlanStatus.APPROVED:
                continue
            approved += 1
            strict += _strict_ok(cell, result)
            timing = result.timing_ms
            rows["plan"].append(timing["plan"] + timing["simplify"])
            rows["parametrize"].append(timing["parametrize"])
            rows["approve"].append(timing["approve"])
            rows["total"].append(timing["total"])
            rows["checks"].append(result.checks)
            rows["duration"].append(result.approval.duration)
            rows["blended"].append(blended_duration(cell, result.path, result.timed))
    return {
        "problems": len(problems),
        "detour_fraction": round(sum(p["detour"] for p in problems) / len(problems), 3),
        "success_rate": round(approved / len(problems), 3),
        "plan_ms": _stats(rows["plan"]),
        "parametrize_ms": _stats(rows["parametrize"]),
        "approve_ms": _stats(rows["approve"]),
        "total_ms": _stats(rows["total"]),
        "checks_per_plan": int(np.median(rows["checks"])) if rows["checks"] else None,
        "duration_s": round(float(np.median(rows["duration"])), 3) if rows["duration"] else None,
        "duration_blended_s": round(float(np.nanmedian(rows["blended"])), 3) if rows["blended"] else None,
        "blended_vs_stop_ratio": round(float(np.nanmedian(np.array(rows["blended"]) / np.array(rows["duration"]))), 3)
        if rows["duration"]
        else None,
        "strict_correct_rate": round(strict / approved, 3) if approved else None,
    }


def approve_10s(suite: dict) -> dict:
    """Approval time of a 10 s dual-UR5 trajectory at the cell's 0.004 s beat (median of 7)."""
    cell = load_cell("dual-ur5")
    problem = next(p for p in suite["cells"]["dual-ur5"] if p["detour"])
    result = plan(cell, problem["start"], problem["goal"], time_limit=CONFIRM_TIME_LIMIT, seed=1)
    # The same path, uniformly slowed down to last 10 s.
    timed = time_parametrize(cell, result.path, speed_scale=result.timed.duration / 10.0)
    times = []
    for _ in range(7):
        t0 = time.perf_counter()
        approval = approve_timed_path(cell, timed)
        times.append((time.perf_counter() - t0) * 1e3)
    return {"approve_10s_ms": round(float(np.median(times)), 3), "approve_10s_samples": len(approval.t),
            "approve_10s_approved": approval.approved}  # fmt: skip


def main(json_out: bool = False, time_limit: float = 2.0, regenerate: bool = False) -> int:
    if regenerate or not SUITE.exists():
        suite = generate(progress=(lambda *_: None) if json_out else print)
        SUITE.write_text(json.dumps(suite, indent=1) + "\n")
    suite = json.loads(SUITE.read_text())
    report = {"time_limit_s": time_limit, "cells": {}}
    for cell_id, problems in suite["cells"].items():
        report["cells"][cell_id] = run_cell(cell_id, problems, time_limit, show_progress=not json_out)
        if not json_out:
            c = report["cells"][cell_id]
            print(f"{cell_id:<9} success {c['success_rate']:.0%} of {c['problems']} ({c['detour_fraction']:.0%} detours);"
                  f" total median {c['total_ms']['median']} ms, p95 {c['total_ms']['p95']} ms; plan+simplify "
                  f"{c['plan_ms']['median']} ms, parametrize {c['parametrize_ms']['median']} ms, approve "
                  f"{c['approve_ms']['median']} ms; {c['checks_per_plan']} checks; {c['duration_s']} s "
                  f"(blended {c['duration_blended_s']} s); "
                  f"strict {c['strict_correct_rate']}")  # fmt: skip
    report.update(approve_10s(suite))
    if json_out:
        print(json.dumps(report))
    else:
        print(f"approval of a 10 s trajectory ({report['approve_10s_samples']} samples at 0.004 s): "
              f"{report['approve_10s_ms']} ms median")  # fmt: skip
    return 0
