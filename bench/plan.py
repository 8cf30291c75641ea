"""`beatguard bench plan`: the planning pipeline on two problem suites for every built-in cell
but the paper-reproduction cells (`robots.planning_cell_ids()`).

**The confirmed suite** (`bench/problems.json`) is made once by `beatguard bench plan --regenerate`:
seeded random start/goal pairs near each cell's home pose, valid at both ends, most of them chosen
so that the straight joint-space line between them collides (the planner must detour past
the other arm, the loads or the obstacles), each confirmed solvable once with a long time
limit. Its problems were kept *because* the planner solved them, so its success rate says
little about problems nobody looked at.

**The untuned suite** is drawn at every run by a seeded procedure that never consults the
planner (`untuned_problem`). Problem `index` of cell `cell_id` with suite seed `seed`:

1. `rng = numpy.random.default_rng([seed, zlib.crc32(cell_id.encode()), index])` (PCG64);
2. the box: each revolute joint within `spread` (default `UNTUNED_SPREAD_RAD`, 1 rad) of the
   home pose, each prismatic joint within `UNTUNED_SPREAD_STROKE` (a quarter) of its stroke per
   rad of `spread` (the G10's 0.18 m shaft at 1 rad: +-0.045 m), clipped to the joint range;
3. draw `start = rng.uniform(lo, hi)`, then `goal = rng.uniform(lo, hi)`; keep the pair when
   `beatguard.check` finds both valid, else draw the next pair from the same generator.

Every problem is valid at both ends and nothing else is filtered: the suite keeps whatever the
planner cannot solve. Each problem depends only on (seed, cell id, index, spread), so the first
n problems of a larger suite are the smaller suite. `--untuned N` sets the count per cell,
`--untuned-seed S` the seed, `--untuned-spread RAD` the spread. A failure is reported with its
index, the planner's seed, the status and reason, and its start and goal (JSON), so anyone can
replay it with `beatguard plan CELL --start=... --goal=... --seed SEED --time-limit LIMIT`.
Each failure is planned once more with `--retry-time-limit` (default 10 s, same planner seed):
solved then, it failed for the time limit; not solved is still no proof that the problem is
unsolvable (start and goal may lie in different free-space components; that is not shown here).

Every problem `k` of either suite is planned with the planner seed `k + 1` and the benchmark
time limit. Per cell (JSON `{"cells": {cell: {...}}}`), the confirmed suite's figures, and the
same figures for the untuned suite under `"untuned"` (with `"failures"`):

- `success_rate`: fraction approved within the time limit,
- `plan_ms`, `parametrize_ms`, `approve_ms`, `total_ms`: `{"median", "p95"}` over the approved
  problems (`plan_ms` includes simplification),
- `checks_per_plan`: median configurations checked by the planner (states and motion subdivisions),
- `duration_s`: median approved trajectory duration (timed through the waypoints, `plan`'s
  default), `duration_stop_s` the same paths rest-to-rest at every waypoint
  (`--stop-at-waypoints`), and `blended_vs_stop_ratio` the median of their ratio,
- `detour_vs_lower_bound`: on the detour problems, the medians of the approved and of the
  stopping duration over the physical lower bound (the slowest joint's own jerk-limited
  rest-to-rest time from start to goal: no trajectory on any path is faster),
- `approve_stop_ms`: the approval of the rest-to-rest timing of the same path, and
  `total_vs_stop_ratio` the median of (plan + simplify + parametrize + approve) over the same
  with that approval instead (the time blending costs),
- `strict_correct_rate`: fraction of approved trajectories still collision-free when the
  ruckig trajectory is re-sampled at a 10x finer beat (must be 1.0),
- `detour_fraction`: fraction of problems whose straight line collides.

Also `approve_10s_ms`: approving a planned dual-UR5 trajectory slowed to 10 s (2,500 beat samples).

**`--ompl-log FILE`** writes OMPL's benchmark log format, one experiment per cell and suite
(`FILE` with `.<cell>.<suite>` before its suffix; OMPL's parser reads one experiment per file),
for Planner Arena (`ompl/_benchmark_statistics.py` turns the files into its SQLite database).
Experiment properties: `cell`, `suite`, `suite_seed`, `spread` (rad). One run per problem, in
problem order. OMPL's standard run properties: `time` (the planner's
solve time, s), `solved` and `approximate solution` (OMPL's planner status: exact or
approximate), `status` (OMPL's status enum), `simplified solution length` (joint space, rad / m)
and `simplified solution segments` (beatguard simplifies every solution before it returns it,
so the unsimplified length is not known), `simplification time`, `correct solution` (approved)
and `correct solution strict` (also valid at a 10x finer beat). beatguard's: `problem` (index),
`planner seed`, `detour`, `configurations checked` (by the planner), `parametrize time`,
`approve time`, `total time` (s), `approval configurations checked`, `certified` (every motion
between beat samples proven clear), `budget exhausted` (the certification's subdivision budget
ran out), `approved`, `duration` (s), `motions` (asked of the certified motion validator while
planning) and `motions unproven` (of those, refused with no contact found: the validator's
budget or the resolution was reached; the per-cell JSON sums them, `motions_unproven`). A
value that does not exist for a run (no path, no approval) is `nan`, which the parser stores
as NULL.
"""

from __future__ import annotations

import json
import math
import platform
import time
import zlib
from datetime import UTC, datetime
from importlib.metadata import version
from pathlib import Path

import numpy as np
from beatguard import BadInput, JointType, check, check_batch, load_cell
from beatguard import robots as robot_files
from beatguard.approval import ViolationKind, approve_path, approve_timed_path, beat_times
from beatguard.curves import hermite
from beatguard.planning import PLANNER_RANGE, PlanStatus, plan
from beatguard.progress import Progress
from beatguard.timing import time_parametrize

SUITE = Path(__file__).with_name("problems.json")
PER_CELL = 30
CONFIRM_TIME_LIMIT = 10.0  # s, once, when the suite is made
SPREAD = 1.5  # rad (or m, within the ranges) around home
UNTUNED_PER_CELL = 100
UNTUNED_SEED = 1
UNTUNED_SPREAD_RAD = 1.0  # revolute joints: +- this around home, rad
UNTUNED_SPREAD_STROKE = 0.25  # prismatic joints: +- this fraction of the stroke around home, per rad of spread
RETRY_TIME_LIMIT = 10.0  # s: an untuned failure is planned once more with this limit
UNTUNED_MAX_DRAWS = 100_000  # pairs drawn for one problem before the box is declared empty


def _candidates(cell, rng, n: int) -> np.ndarray:
    lo = np.maximum(cell.lower, cell.home - SPREAD)
    hi = np.minimum(cell.upper, cell.home + SPREAD)
    states = rng.uniform(lo, hi, size=(n, cell.n_joints))
    return states[check_batch(cell, states).valid]


def generate(per_cell: int = PER_CELL, seed: int = 2024, progress=print) -> dict:
    """A new suite: per cell, `per_cell` confirmed problems, two thirds of them detours."""
    suite = {"seed": seed, "confirm_time_limit_s": CONFIRM_TIME_LIMIT, "cells": {}}
    for cell_id in robot_files.planning_cell_ids():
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


def untuned_box(cell, spread: float = UNTUNED_SPREAD_RAD) -> tuple[np.ndarray, np.ndarray]:
    """The box the untuned suite draws from (rad / m): home +- `spread` rad per revolute joint,
    +- `spread` quarters of the stroke per prismatic joint, clipped to the joint ranges."""
    half = np.array(
        [spread * UNTUNED_SPREAD_STROKE * (j.upper - j.lower) if j.type == JointType.PRISMATIC else spread for j in cell.joints]
    )
    return np.maximum(cell.lower, cell.home - half), np.minimum(cell.upper, cell.home + half)


def untuned_problem(cell, cell_id: str, seed: int, index: int, spread: float = UNTUNED_SPREAD_RAD) -> dict:
    """Problem `index` of the untuned suite (the procedure in the module docstring): the first
    pair drawn from `default_rng([seed, crc32(cell_id), index])` whose start and goal are
    both valid. `draws`: pairs drawn; `detour`: the straight line between them collides."""
    rng = np.random.default_rng([seed, zlib.crc32(cell_id.encode()), index])
    lo, hi = untuned_box(cell, spread)
    for draws in range(1, UNTUNED_MAX_DRAWS + 1):
        start = rng.uniform(lo, hi)
        goal = rng.uniform(lo, hi)
        if check(cell, start).valid and check(cell, goal).valid:
            detour = not approve_path(cell, [start, goal]).approved
            return {"index": index, "start": start.tolist(), "goal": goal.tolist(), "draws": draws, "detour": detour}
    raise RuntimeError(f"{cell_id}: no valid start/goal pair in {UNTUNED_MAX_DRAWS} draws around the home pose")


def untuned_suite(
    cell, cell_id: str, per_cell: int = UNTUNED_PER_CELL, seed: int = UNTUNED_SEED, spread: float = UNTUNED_SPREAD_RAD
) -> list[dict]:
    """The first `per_cell` problems of the untuned suite of one cell."""
    return [untuned_problem(cell, cell_id, seed, k, spread) for k in range(per_cell)]


DETOUR_CELLS = ("dual-ur5", "zu3-g10", "sr10c")  # `--detours`: the cells of the blending figures


def lower_bound_s(cell, start, goal) -> float:
    """The physical lower bound of a motion from `start` to `goal` at rest (s): the largest over
    the joints of the joint's own time-optimal jerk-limited rest-to-rest motion (1-DoF ruckig)."""
    from ruckig import InputParameter, Result, Ruckig, Trajectory

    otg = Ruckig(1)
    worst = 0.0
    for j, (a, b) in enumerate(zip(np.asarray(start, dtype=float), np.asarray(goal, dtype=float))):
        joint = cell.joints[j]
        inp = InputParameter(1)
        inp.current_position, inp.target_position = [float(a)], [float(b)]
        inp.max_velocity, inp.max_acceleration = [joint.max_velocity], [joint.max_acceleration]
        inp.max_jerk = [joint.max_jerk]
        traj = Trajectory(1)
        if otg.calculate(inp, traj) not in (Result.Working, Result.Finished):
            return float("nan")
        worst = max(worst, float(traj.duration))
    return worst


def detour_table(cell_ids, detours: int, seed: int, spread: float, time_limit: float, progress=None) -> dict:
    """Per cell, the untuned suite (`untuned_problem`, this seed and spread) in index order until
    `detours` problems whose straight line collides, every one of them planned with the planner
    seed index + 1 (no problem left out for how it plans): the medians over the approved ones of
    the approved duration (timed through the waypoints) and of the rest-to-rest duration of the
    same path (`approve_timed_path`, what --stop-at-waypoints approves) over the lower bound
    (`lower_bound_s`), and of plan + approval time over the same with the rest-to-rest approval."""
    out = {}
    for cid in cell_ids:
        cell = load_cell(cid)
        rows, k = [], 0
        while len(rows) < detours and k < UNTUNED_MAX_DRAWS:
            problem = untuned_problem(cell, cid, seed, k, spread)
            k += 1
            if not problem["detour"]:
                continue
            result = plan(cell, problem["start"], problem["goal"], time_limit=time_limit, seed=problem["index"] + 1)
            row = {"index": problem["index"], "status": str(result.status)}
            if result.status == PlanStatus.APPROVED:
                t0 = time.perf_counter()
                stopped = approve_timed_path(cell, result.timed, result.approval.beat)
                approve_stop_ms = (time.perf_counter() - t0) * 1e3
                tm = result.timing_ms
                row.update(
                    duration_s=result.approval.duration,
                    stop_s=stopped.duration if stopped.approved else None,
                    lower_bound_s=lower_bound_s(cell, problem["start"], problem["goal"]),
                    interpolation=result.approval.interpolation,
                    time_ratio=tm["total"] / (tm["total"] - tm["approve"] + approve_stop_ms),
                )
            rows.append(row)
        ok = [r for r in rows if "duration_s" in r]
        med = lambda xs: round(float(np.median(xs)), 3) if xs else None  # noqa: E731
        out[cid] = {
            "problems_drawn": k,
            "detours": len(rows),
            "approved": len(ok),
            "blended": sum(r["interpolation"] == "quintic" for r in ok),
            "approved_vs_lower_bound": med([r["duration_s"] / r["lower_bound_s"] for r in ok]),
            "stop_vs_lower_bound": med([r["stop_s"] / r["lower_bound_s"] for r in ok if r["stop_s"]]),
            "time_vs_stop": med([r["time_ratio"] for r in ok]),
            "runs": rows,
        }
        if progress:
            progress(cid, out[cid])
    return out


def _stats(values) -> dict:
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0:
        return {"median": None, "p95": None}
    return {"median": round(float(np.median(values)), 3), "p95": round(float(np.percentile(values, 95)), 3)}


def _strict_ok(cell, result) -> bool:
    """The approved motion (the quintic through the beat samples for a blended plan, the
    rest-to-rest timing otherwise) re-sampled at a tenth of the beat: every state valid."""
    approval = result.approval
    fine = beat_times(0.0, approval.duration, approval.beat / 10.0)
    if approval.interpolation == "quintic":
        q = hermite(approval.t, approval.q, approval.qd, approval.qdd).sample(fine)[0]
    else:
        q = result.timed.sample(fine)[0]
    return bool(check_batch(cell, q).valid.all())


def _ompl_status(result) -> str:
    """OMPL's planner status of a plan, as `PlannerStatus.asString()` spells it: an approved or
    rejected path was an exact solution; `no_path` carries OMPL's status in its reason
    ("<planner>: <status> within <limit> s"); an invalid end was refused before planning."""
    if result.path is not None:
        return "Exact solution"
    if result.status == PlanStatus.NO_PATH:
        status = result.reason.split(": ", 1)[-1].rsplit(" within ", 1)[0]
        return status if status in _ompl_statuses() else "Unknown status"
    return "Invalid goal" if (result.violation or {}).get("at") == "goal" else "Invalid start"


def plan_run(cell, problem: dict, index: int, time_limit: float) -> dict:
    """Plan one problem with the planner seed `index + 1`: what happened, per run (s, m, rad)."""
    seed = index + 1
    result = plan(cell, problem["start"], problem["goal"], time_limit=time_limit, seed=seed)
    timing, approval = result.timing_ms, result.approval
    status = _ompl_status(result)
    run = {
        "problem": index,
        "planner_seed": seed,
        "detour": bool(problem["detour"]),
        "status": str(result.status),
        "reason": result.reason,
        "ompl_status": status,
        "solved": status in ("Exact solution", "Approximate solution"),
        "approximate": status == "Approximate solution",
        "approved": result.status == PlanStatus.APPROVED,
        "checks": result.checks,
        "motions": result.motions,
        "motions_unproven": result.motions_unproven,
        "plan_s": timing["plan"] / 1e3 if "plan" in timing else None,
        "total_s": timing["total"] / 1e3,
        "simplify_s": None,
        "parametrize_s": None,
        "approve_s": None,
        "length": None,
        "segments": None,
        "approval_checks": None,
        "certified": None,
        "budget_exhausted": None,
        "strict": None,
        "duration_s": None,
        "stop_s": None,
        "lower_bound_s": None,
        "approve_stop_s": None,
    }
    if result.path is not None:
        run.update(
            simplify_s=timing["simplify"] / 1e3,
            parametrize_s=timing["parametrize"] / 1e3,
            approve_s=timing["approve"] / 1e3,
            segments=len(result.path) - 1,
            length=float(np.linalg.norm(np.diff(result.path, axis=0), axis=1).sum()),
            approval_checks=approval.configurations_checked,
            certified=approval.certified,
            budget_exhausted=approval.violation is not None and approval.violation.kind == ViolationKind.UNCERTIFIED,
            duration_s=approval.duration,
            strict=False,
        )
    if run["approved"]:
        t0 = time.perf_counter()
        stopped = approve_timed_path(cell, result.timed, approval.beat)  # what --stop-at-waypoints approves
        run.update(
            strict=_strict_ok(cell, result),
            stop_s=stopped.duration if stopped.approved else None,
            approve_stop_s=time.perf_counter() - t0,
            lower_bound_s=lower_bound_s(cell, problem["start"], problem["goal"]),
        )
    return run


def summarize(problems: list[dict], runs: list[dict]) -> dict:
    """The per-cell figures of one suite from its runs (module docstring)."""
    ok = [r for r in runs if r["approved"]]

    def ms(key):
        return _stats([1e3 * (r[key] if key != "plan_s" else r["plan_s"] + r["simplify_s"]) for r in ok])

    duration = np.array([r["duration_s"] for r in ok])
    stop = np.array([np.nan if r["stop_s"] is None else r["stop_s"] for r in ok])
    detours = [r for r in ok if r["detour"]]
    lower = np.array([r["lower_bound_s"] for r in detours])

    def median(x):
        x = np.asarray(x, dtype=np.float64)
        return round(float(np.nanmedian(x)), 3) if x.size and not np.isnan(x).all() else None

    detour_approved = np.array([r["duration_s"] for r in detours])
    detour_stop = np.array([np.nan if r["stop_s"] is None else r["stop_s"] for r in detours])
    stop_totals = [r["total_s"] - r["approve_s"] + r["approve_stop_s"] for r in ok]
    return {
        "problems": len(problems),
        "detour_fraction": round(sum(p["detour"] for p in problems) / len(problems), 3) if problems else None,
        "success_rate": round(len(ok) / len(runs), 3) if runs else None,
        "plan_ms": ms("plan_s"),
        "parametrize_ms": ms("parametrize_s"),
        "approve_ms": ms("approve_s"),
        "total_ms": ms("total_s"),
        "checks_per_plan": int(np.median([r["checks"] for r in ok])) if ok else None,
        "motions_per_plan": int(np.median([r["motions"] for r in runs])) if runs else None,
        "motions_unproven": sum(r["motions_unproven"] for r in runs),  # refused with no contact found, all plans
        "duration_s": round(float(np.median(duration)), 3) if ok else None,
        "duration_stop_s": median(stop),
        "blended_vs_stop_ratio": median(duration / stop) if ok else None,
        "detour_vs_lower_bound": {
            "detours": len(detours),
            "approved": median(detour_approved / lower) if detours else None,
            "stop": median(detour_stop / lower) if detours else None,
        },
        "approve_stop_ms": ms("approve_stop_s"),
        "total_vs_stop_ratio": median(np.array([r["total_s"] for r in ok]) / np.array(stop_totals)) if ok else None,
        "strict_correct_rate": round(sum(r["strict"] for r in ok) / len(ok), 3) if ok else None,
    }


def failures(problems: list[dict], runs: list[dict], cell=None, retry_time_limit: float = 0.0) -> list[dict]:
    """The runs that were not approved, with what it takes to replay them. With a positive
    `retry_time_limit` (s), each is planned once more with that limit and the same planner seed:
    `retry` says whether it is solvable with more time (not approved again is no proof of
    unsolvability)."""
    out = []
    for p, r in zip(problems, runs):
        if r["approved"]:
            continue
        f = {
            "index": r["problem"],
            "planner_seed": r["planner_seed"],
            "status": r["status"],
            "ompl_status": r["ompl_status"],
            "reason": r["reason"],
            "detour": r["detour"],
            "start": p["start"],
            "goal": p["goal"],
        }
        if retry_time_limit > 0 and r["ompl_status"] not in ("Invalid start", "Invalid goal"):
            again = plan(cell, p["start"], p["goal"], time_limit=retry_time_limit, seed=r["planner_seed"])
            f["retry"] = {"time_limit_s": retry_time_limit, "status": str(again.status), "reason": again.reason}
        out.append(f)
    return out


def run_suite(cell, label: str, problems: list[dict], time_limit: float, show_progress: bool = False) -> list[dict]:
    """Every problem of a suite, in order (`plan_run`)."""
    with Progress(len(problems), label, enabled=show_progress) as bar:
        runs = []
        for k, problem in enumerate(problems):
            runs.append(plan_run(cell, problem, k, time_limit))
            bar.advance()
    return runs


# --- OMPL's benchmark log (Planner Arena) ----------------------------------------------------

# (the property as OMPL's parser reads it: its name's words, then its SQL type; the key in `plan_run`'s record)
_LOG_PROPERTIES = (
    ("time REAL", "plan_s"),
    ("solved BOOLEAN", "solved"),
    ("approximate solution BOOLEAN", "approximate"),
    ("status ENUM", "ompl_status"),
    ("simplification time REAL", "simplify_s"),
    ("simplified solution length REAL", "length"),
    ("simplified solution segments INTEGER", "segments"),
    ("correct solution BOOLEAN", "approved"),
    ("correct solution strict BOOLEAN", "strict"),
    ("problem INTEGER", "problem"),
    ("planner seed INTEGER", "planner_seed"),
    ("detour BOOLEAN", "detour"),
    ("configurations checked INTEGER", "checks"),
    ("parametrize time REAL", "parametrize_s"),
    ("approve time REAL", "approve_s"),
    ("total time REAL", "total_s"),
    ("approval configurations checked INTEGER", "approval_checks"),
    ("certified BOOLEAN", "certified"),
    ("budget exhausted BOOLEAN", "budget_exhausted"),
    ("approved BOOLEAN", "approved"),
    ("duration REAL", "duration_s"),
    ("motions INTEGER", "motions"),
    ("motions unproven INTEGER", "motions_unproven"),
)


def _ompl_statuses() -> list[str]:
    """OMPL's planner status enum, in its order (the `status` enum of OMPL's own logs)."""
    from ompl import base as ob

    kind = type(ob.PlannerStatus.TYPE_COUNT)
    return [ob.PlannerStatus(kind(i)).asString() for i in range(ob.PlannerStatus.TYPE_COUNT.value)]


def _log_value(value, statuses: list[str]) -> str:
    if value is None:
        return "nan"
    if isinstance(value, str):
        return str(statuses.index(value))
    if isinstance(value, bool | np.bool_):
        return str(int(value))
    return repr(float(value)) if isinstance(value, float) else str(value)


def ompl_log_path(base: Path, cell_id: str, suite: str) -> Path:
    """The log of one cell and suite: `base` with `.<cell>.<suite>` before its suffix."""
    return base.with_name(f"{base.stem}.{cell_id}.{suite}{base.suffix}")


def write_ompl_log(
    path: Path,
    cell,
    cell_id: str,
    suite: str,
    problems: list[dict],
    runs: list[dict],
    time_limit: float,
    seed: int,
    spread: float,
    elapsed_s: float,
    started: datetime,
) -> None:
    """One experiment in OMPL's benchmark log format (grammar: OMPL's benchmark documentation;
    parser: `ompl/_benchmark_statistics.py`): the cell and suite, one planner, one run per problem."""
    statuses = _ompl_statuses()
    setup = [
        f"beatguard bench plan: cell {cell_id}, {suite} suite, {len(problems)} problems, one run each",
        f"state space: {cell.n_joints} joints (rad / m), bounded by the joint ranges",
        "validity: beatguard detector (margin plus planning padding); motions: certified (CertifiedMotionValidator)",
        "after planning: simplified, timed with ruckig (rest to rest), approved at the cell's beat",
    ]
    lines = [
        f"beatguard version {version('beatguard')}",
        f"Experiment beatguard-{cell_id}-{suite}",
        "4 experiment properties",
        f"cell VARCHAR(64) = {cell_id}",
        f"suite VARCHAR(16) = {suite}",
        f"suite_seed INTEGER = {seed}",
        f"spread REAL = {spread!r}",
        f"Running on {platform.node() or 'localhost'}",
        f"Starting at {started.strftime('%Y-%m-%d %H:%M:%S')}",
        "<<<|",
        *setup,
        "|>>>",
        "<<<|",
        f"{platform.machine()} {platform.processor()}".strip(),
        "|>>>",
        "1 is the random seed",
        f"{time_limit!r} seconds per run",
        "0 MB per run",
        f"{len(runs)} runs per planner",
        f"{elapsed_s!r} seconds spent to collect the data",
        "1 enum types",
        "|".join(["status", *statuses]),
        "1 planners",
        "geometric_RRTConnect",
        "1 common properties",
        f"range = {PLANNER_RANGE!r}",
        f"{len(_LOG_PROPERTIES)} properties for each run",
        *(name for name, _ in _LOG_PROPERTIES),
        f"{len(runs)} runs",
    ]
    lines += ["".join(_log_value(run[key], statuses) + "; " for _, key in _LOG_PROPERTIES) for run in runs]
    lines.append(".")
    path.write_text("\n".join(lines) + "\n")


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
    return {
        "approve_10s_ms": round(float(np.median(times)), 3),
        "approve_10s_samples": len(approval.t),
        "approve_10s_approved": approval.approved,
    }


def _human_line(label: str, c: dict) -> str:
    return (
        f"{label:<19} success {c['success_rate']:.0%} of {c['problems']} ({c['detour_fraction']:.0%} detours);"
        f" total median {c['total_ms']['median']} ms, p95 {c['total_ms']['p95']} ms; plan+simplify "
        f"{c['plan_ms']['median']} ms, parametrize {c['parametrize_ms']['median']} ms, approve "
        f"{c['approve_ms']['median']} ms; {c['checks_per_plan']} checks; {c['duration_s']} s "
        f"(stopping {c['duration_stop_s']} s; detours over the lower bound {c['detour_vs_lower_bound']['approved']}, "
        f"stopping {c['detour_vs_lower_bound']['stop']}); strict {c['strict_correct_rate']}"
    )


def main(
    json_out: bool = False,
    time_limit: float = 2.0,
    regenerate: bool = False,
    cell_id: str | None = None,
    untuned: int = UNTUNED_PER_CELL,
    untuned_seed: int = UNTUNED_SEED,
    untuned_spread: float = UNTUNED_SPREAD_RAD,
    ompl_log: str | None = None,
    retry_time_limit: float = RETRY_TIME_LIMIT,
    detours: int = 0,
) -> int:
    """`cell_id`: only this cell (default every cell of the suite); `untuned`: problems per cell
    of the untuned suite (0: none); `ompl_log`: write OMPL benchmark logs next to this path;
    `detours` > 0: only `detour_table` with that many detours per cell."""
    if detours < 0:
        raise BadInput(f"--detours: expected a count of at least 0, got {detours}", field="detours")
    if untuned < 0:
        raise BadInput(f"--untuned: expected a count of at least 0, got {untuned}", field="untuned")
    if untuned_seed < 0:
        raise BadInput(f"--untuned-seed: expected a seed of at least 0, got {untuned_seed}", field="untuned-seed")
    if not (math.isfinite(untuned_spread) and untuned_spread > 0):
        raise BadInput(f"--untuned-spread: expected a positive number of radians, got {untuned_spread}", field="untuned-spread")
    if not (math.isfinite(retry_time_limit) and retry_time_limit >= 0):
        raise BadInput(f"--retry-time-limit: expected seconds, at least 0, got {retry_time_limit}", field="retry-time-limit")
    if ompl_log is not None and not Path(ompl_log).parent.is_dir():
        raise BadInput(f"--ompl-log: no directory {str(Path(ompl_log).parent)!r} to write into", field="ompl-log")
    if detours:
        cells = [cell_id] if cell_id is not None else DETOUR_CELLS
        show = (
            None
            if json_out
            else (
                lambda cid, c: print(
                    f"{cid}: {c['detours']} detours of {c['problems_drawn']} problems, {c['approved']} approved "
                    f"({c['blended']} blended); duration over the lower bound, median: {c['approved_vs_lower_bound']} "
                    f"(stopping at every waypoint {c['stop_vs_lower_bound']}); plan + approval time over stopping's "
                    f"{c['time_vs_stop']}"
                )
            )
        )
        table = detour_table(cells, detours, untuned_seed, untuned_spread, time_limit, show)
        if json_out:
            print(
                json.dumps(
                    {
                        "detours": detours,
                        "seed": untuned_seed,
                        "spread_rad": untuned_spread,
                        "time_limit_s": time_limit,
                        "cells": table,
                    }
                )
            )
        return 0
    if regenerate or not SUITE.exists():
        suite = generate(progress=(lambda *_: None) if json_out else print)
        SUITE.write_text(json.dumps(suite, indent=1) + "\n")
    suite = json.loads(SUITE.read_text())
    if cell_id is not None and cell_id not in suite["cells"]:
        raise BadInput(f"--cell: no problems for {cell_id!r}; cells: {', '.join(suite['cells'])}", field="cell")
    report = {
        "time_limit_s": time_limit,
        "untuned": {
            "per_cell": untuned,
            "seed": untuned_seed,
            "spread_rad": untuned_spread,
            "spread_stroke": untuned_spread * UNTUNED_SPREAD_STROKE,
            "retry_time_limit_s": retry_time_limit,
        },
        "cells": {},
    }
    logs = []
    for cid, confirmed in suite["cells"].items():
        if cell_id is not None and cid != cell_id:
            continue
        cell = load_cell(cid)
        plan(cell, confirmed[0]["start"], confirmed[0]["goal"], time_limit=time_limit, seed=1)  # warm up the kernels
        fresh = untuned_suite(cell, cid, untuned, untuned_seed, untuned_spread)
        c = {}
        for suite_name, problems, seed, spread in (
            ("confirmed", confirmed, suite["seed"], SPREAD),
            ("untuned", fresh, untuned_seed, untuned_spread),
        ):
            if not problems:
                continue
            started, t0 = datetime.now(UTC), time.perf_counter()
            runs = run_suite(cell, f"{cid} {suite_name}", problems, time_limit, show_progress=not json_out)
            figures = summarize(problems, runs)
            if suite_name == "confirmed":
                c.update(figures)
            else:
                c["untuned"] = {**figures, "failures": failures(problems, runs, cell, retry_time_limit)}
            if ompl_log:
                path = ompl_log_path(Path(ompl_log), cid, suite_name)
                elapsed = time.perf_counter() - t0
                write_ompl_log(path, cell, cid, suite_name, problems, runs, time_limit, seed, spread, elapsed, started)
                logs.append(str(path))
        report["cells"][cid] = c
        if not json_out:
            print(_human_line(f"{cid} confirmed", c))
            if "untuned" in c:
                print(_human_line(f"{cid} untuned", c["untuned"]))
                for f in c["untuned"]["failures"]:
                    retry = f" (retry: {f['retry']['status']} within {f['retry']['time_limit_s']:g} s)" if "retry" in f else ""
                    print(
                        f"  untuned problem {f['index']} (planner seed {f['planner_seed']}, "
                        f"{'detour' if f['detour'] else 'direct'}): {f['status']}: {f['reason']}{retry}"
                    )
    if logs:
        report["ompl_logs"] = logs
    if "dual-ur5" in report["cells"]:
        report.update(approve_10s(suite))
    if json_out:
        print(json.dumps(report))
    else:
        for path in logs:
            print(f"OMPL benchmark log: {path}")
        if "approve_10s_ms" in report:
            print(
                f"approval of a 10 s trajectory ({report['approve_10s_samples']} samples at 0.004 s): "
                f"{report['approve_10s_ms']} ms median"
            )
    return 0
