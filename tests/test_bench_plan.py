"""`beatguard bench plan`: the untuned problem suite (seeded, never filtered by the planner) and
the OMPL benchmark log, read back with OMPL's own parser into Planner Arena's SQLite schema."""

import contextlib
import io
import json
import sqlite3
import zlib

import numpy as np
import pytest
from beatguard import JointType, check, load_cell
from beatguard.bench import plan as bench_plan
from beatguard.service.cli import build_parser, main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_untuned_problems_follow_the_documented_procedure():
    """Regenerated from the seed alone: the same problems, each the first valid pair drawn from
    default_rng([seed, crc32(cell id), index]) in the box around home, whatever the planner does."""
    cell = load_cell("zu3-g10")
    suite = bench_plan.untuned_suite(cell, "zu3-g10", 6, seed=3)
    assert suite == bench_plan.untuned_suite(load_cell("zu3-g10"), "zu3-g10", 6, seed=3)
    lo, hi = bench_plan.untuned_box(cell)
    prismatic = [k for k, j in enumerate(cell.joints) if j.type == JointType.PRISMATIC]
    assert prismatic, "zu3-g10 has the G10's prismatic shaft"
    for k in prismatic:  # a quarter of the stroke, not 1 m
        j = cell.joints[k]
        assert hi[k] - lo[k] <= 0.5 * (j.upper - j.lower) + 1e-12
    for k, problem in enumerate(suite):
        assert problem["index"] == k
        # The procedure by hand: draw pairs until both ends are valid; count the draws.
        rng = np.random.default_rng([3, zlib.crc32(b"zu3-g10"), k])
        for _ in range(problem["draws"]):
            start, goal = rng.uniform(lo, hi), rng.uniform(lo, hi)
        assert problem["start"] == start.tolist() and problem["goal"] == goal.tolist()
        assert check(cell, start).valid and check(cell, goal).valid
        assert np.all((lo <= start) & (start <= hi)) and np.all((lo <= goal) & (goal <= hi))
    # Problem k depends only on (seed, cell, k): a larger suite starts with the smaller one.
    assert bench_plan.untuned_suite(cell, "zu3-g10", 8, seed=3)[:6] == suite
    assert bench_plan.untuned_suite(cell, "zu3-g10", 6, seed=4) != suite


def test_untuned_problems_are_drawn_without_the_planner(monkeypatch):
    """The suite never asks the planner: generation works with planning made impossible."""

    def no_planning(*args, **kwargs):
        raise AssertionError("the untuned suite consulted the planner")

    monkeypatch.setattr(bench_plan, "plan", no_planning)
    cell = load_cell("dual-ur5")
    assert len(bench_plan.untuned_suite(cell, "dual-ur5", 4, seed=1)) == 4


def test_failures_name_what_replays_them():
    """A run that was not approved is listed with its index, planner seed, status and ends."""
    cell = load_cell("dual-ur5")
    problems = bench_plan.untuned_suite(cell, "dual-ur5", 12, seed=1)
    detour = next(k for k, p in enumerate(problems) if p["detour"])  # its straight line collides: no plan in 1 us
    runs = [bench_plan.plan_run(cell, p, k, time_limit=1e-6) for k, p in enumerate(problems)]
    listed = bench_plan.failures(problems, runs)
    assert detour in [f["index"] for f in listed]
    assert [f["index"] for f in listed] == [r["problem"] for r in runs if not r["approved"]]
    for f in listed:
        run_ = runs[f["index"]]
        assert f["planner_seed"] == f["index"] + 1 and f["status"] == run_["status"] != "approved"
        assert f["start"] == problems[f["index"]]["start"] and f["goal"] == problems[f["index"]]["goal"]
        assert f["ompl_status"] in bench_plan._ompl_statuses()


@pytest.fixture(scope="module")
def tiny_benchmark(tmp_path_factory):
    """One cell, three untuned problems, a small time limit, with --ompl-log; JSON and the log."""
    tmp = tmp_path_factory.mktemp("bench-plan")
    log = tmp / "arena.log"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(
            [
                "bench",
                "plan",
                "--json",
                "--cell",
                "sr10c",
                "--untuned",
                "3",
                "--untuned-seed",
                "5",
                "--untuned-spread",
                "0.7",
                "--time-limit",
                "0.5",
                "--retry-time-limit",
                "0",
                "--ompl-log",
                str(log),
            ]
        )
    assert code == 0
    return json.loads(out.getvalue()), tmp


def test_ompl_log_parses_into_planner_arena_schema(tiny_benchmark):
    from ompl._benchmark_statistics import readBenchmarkLog

    report, tmp = tiny_benchmark
    untuned_log, confirmed_log = tmp / "arena.sr10c.untuned.log", tmp / "arena.sr10c.confirmed.log"
    assert sorted(report["ompl_logs"]) == sorted([str(confirmed_log), str(untuned_log)])
    db = tmp / "arena.db"
    readBenchmarkLog(str(db), [str(confirmed_log), str(untuned_log)], False)
    con = sqlite3.connect(db)
    experiments = con.execute("SELECT id, name, cell, suite, suite_seed, spread, timelimit, runcount FROM experiments").fetchall()
    assert [e[1:] for e in experiments] == [
        ("beatguard-sr10c-confirmed", "sr10c", "confirmed", 2024, 1.5, 0.5, 30),
        ("beatguard-sr10c-untuned", "sr10c", "untuned", 5, 0.7, 0.5, 3),
    ]
    assert con.execute("SELECT name FROM plannerConfigs").fetchall() == [("geometric_RRTConnect",)]
    untuned_id = experiments[1][0]
    rows = con.execute(
        "SELECT problem, planner_seed, solved, approved, correct_solution, certified, budget_exhausted, "
        "configurations_checked, approve_time, time, status FROM runs WHERE experimentid = ? ORDER BY problem",
        (untuned_id,),
    ).fetchall()
    assert [r[:2] for r in rows] == [(0, 1), (1, 2), (2, 3)]
    # The same run's JSON: approved problems are exactly those not listed as failures.
    failed = {f["index"]: f for f in report["cells"]["sr10c"]["untuned"]["failures"]}
    statuses = dict(con.execute("SELECT value, description FROM enums WHERE name = 'status'").fetchall())
    for problem, _, solved, approved, correct, certified, exhausted, checks, approve_s, plan_s, status in rows:
        assert approved == (problem not in failed) and correct == approved
        assert checks > 0 and plan_s >= 0
        if approved:
            assert solved == 1 and certified == 1 and exhausted == 0 and approve_s > 0
            assert statuses[status] == "Exact solution"
        else:
            assert statuses[status] == failed[problem]["ompl_status"]
    success = report["cells"]["sr10c"]["untuned"]["success_rate"]
    assert success == round(sum(r[3] for r in rows) / 3, 3)
    # The confirmed suite's runs agree with its figures too.
    confirmed = con.execute("SELECT approved FROM runs WHERE experimentid = ?", (experiments[0][0],)).fetchall()
    assert len(confirmed) == 30 and report["cells"]["sr10c"]["success_rate"] == round(sum(a for (a,) in confirmed) / 30, 3)


def test_ompl_log_of_runs_that_found_nothing(tmp_path, capsys):
    """Within a microsecond no problem is solved: every run is listed as a failure in the JSON
    (and planned again with a retry limit, which solves these easy ones), and the log says
    timeout, not solved, not approved, with NULL where no path or approval exists."""
    from ompl._benchmark_statistics import readBenchmarkLog

    code, out, _ = run(
        capsys,
        "bench",
        "plan",
        "--json",
        "--cell",
        "dual-ur5",
        "--untuned",
        "2",
        "--time-limit",
        "1e-6",
        "--retry-time-limit",
        "10",
        "--ompl-log",
        str(tmp_path / "none.log"),
    )
    assert code == 0
    report = json.loads(out)
    untuned = report["cells"]["dual-ur5"]["untuned"]
    assert untuned["success_rate"] == 0.0 and untuned["total_ms"] == {"median": None, "p95": None}
    assert [(f["index"], f["planner_seed"], f["status"], f["ompl_status"]) for f in untuned["failures"]] == [
        (0, 1, "no_path", "Timeout"),
        (1, 2, "no_path", "Timeout"),
    ]
    assert [(f["retry"]["time_limit_s"], f["retry"]["status"]) for f in untuned["failures"]] == [(10.0, "approved")] * 2
    db = tmp_path / "none.db"
    readBenchmarkLog(str(db), [str(tmp_path / "none.dual-ur5.untuned.log")], False)
    con = sqlite3.connect(db)
    rows = con.execute(
        "SELECT r.problem, r.solved, r.approximate_solution, r.approved, r.certified, r.approve_time, "
        "r.simplified_solution_length, e.description FROM runs r JOIN enums e "
        "ON e.name = 'status' AND e.value = r.status ORDER BY r.problem"
    ).fetchall()
    assert rows == [(0, 0, 0, 0, None, None, None, "Timeout"), (1, 0, 0, 0, None, None, None, "Timeout")]


def test_bench_plan_refuses_bad_options(capsys, tmp_path):
    for argv, field in (
        (["--untuned", "-1"], "--untuned"),
        (["--untuned-seed", "-2"], "--untuned-seed"),
        (["--untuned-spread", "0"], "--untuned-spread"),
        (["--untuned-spread", "1e999"], "--untuned-spread"),
        (["--retry-time-limit", "-1"], "--retry-time-limit"),
        (["--cell", "nope"], "--cell"),
        (["--ompl-log", str(tmp_path / "missing" / "x.log")], "--ompl-log"),
    ):
        code, _, err = run(capsys, "bench", "plan", *argv)
        assert code == 2 and field in err


def test_a_problem_with_an_invalid_end_is_a_logged_failure(tmp_path):
    """A confirmed problem whose goal no longer passes the detector is refused before planning:
    the benchmark records it (OMPL status "Invalid goal", no plan time) instead of stopping."""
    cell = load_cell("dual-ur5")
    rng = np.random.default_rng(0)
    goal = next(q for q in rng.uniform(-2.0, 2.0, size=(200, cell.n_joints)) if not check(cell, q).valid)
    problem = {"start": cell.home.tolist(), "goal": goal.tolist(), "detour": True}
    run_ = bench_plan.plan_run(cell, problem, 0, time_limit=0.1)
    assert (run_["status"], run_["ompl_status"], run_["solved"], run_["approved"]) == ("rejected", "Invalid goal", False, False)
    assert run_["plan_s"] is None and bench_plan.failures([problem], [run_])[0]["reason"].startswith("goal state is invalid")
    log = tmp_path / "one.log"
    bench_plan.write_ompl_log(
        log, cell, "dual-ur5", "confirmed", [problem], [run_], 0.1, 2024, 1.5, 0.1, bench_plan.datetime.now(bench_plan.UTC)
    )
    from ompl._benchmark_statistics import readBenchmarkLog

    readBenchmarkLog(str(tmp_path / "one.db"), [str(log)], False)
    row = (
        sqlite3.connect(tmp_path / "one.db")
        .execute(
            "SELECT r.time, r.solved, r.approved, e.description FROM runs r "
            "JOIN enums e ON e.name = 'status' AND e.value = r.status"
        )
        .fetchall()
    )
    assert row == [(None, 0, 0, "Invalid goal")]


def test_cli_defaults_are_the_benchmarks():
    """`beatguard bench plan` without options runs the suite the module documents."""
    args = build_parser().parse_args(["bench", "plan"])
    assert (args.cell, args.untuned, args.untuned_seed, args.untuned_spread, args.retry_time_limit, args.ompl_log) == (
        None,
        bench_plan.UNTUNED_PER_CELL,
        bench_plan.UNTUNED_SEED,
        bench_plan.UNTUNED_SPREAD_RAD,
        bench_plan.RETRY_TIME_LIMIT,
        None,
    )
