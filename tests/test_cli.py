"""The command line: output contract, exit codes, and a clear error (never a traceback) for bad input."""

import json
import subprocess
import sys

import pytest
from beatguard.service.cli import main
from conftest import DATA

CELL = str(DATA / "planar_cell.toml")
UP_DEG = "90,0,0,-90,0,0"


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_check_json_contract(capsys):
    code, out, err = run(capsys, "check", CELL, "--q", UP_DEG, "--deg", "--json")
    assert code == 0 and err == ""
    data = json.loads(out)
    for key in (
        "valid",
        "min_distance",
        "margin",
        "closest",
        "collisions",
        "joint_limit_violations",
        "pairs_checked",
        "elapsed_us",
    ):
        assert key in data
    assert data["valid"] is True and data["collisions"] == []
    assert set(data["closest"]) == {"a", "b", "distance", "relation"}
    assert data["min_distance"] == pytest.approx(0.25)


def test_check_collision_exit_1_and_explain(capsys):
    code, out, _ = run(capsys, "check", CELL, "--q", "0 0 0 0 0 0", "--json", "--explain")
    assert code == 1
    data = json.loads(out)
    assert data["valid"] is False and data["collisions"]
    kinds = {s["kind"] for s in data["shapes"]}
    assert kinds == {"capsule", "box", "plane"}
    capsule = next(s for s in data["shapes"] if s["kind"] == "capsule")
    assert {"name", "a", "b", "radius"} <= set(capsule)
    box = next(s for s in data["shapes"] if s["kind"] == "box")
    assert {"center", "axes", "half_extents"} <= set(box)
    assert len(data["pairs"]) == data["pairs_checked"]


def test_human_explain_lines(capsys):
    code, out, _ = run(capsys, "check", CELL, "--q", UP_DEG, "--deg", "--explain", "--all-pairs")
    assert code == 0
    assert "VALID" in out.splitlines()[0]
    assert "a/L3 and b/L3: parallel, distance 1.4000 m, WARN 0" in out


def test_joint_limit_exit_1(capsys):
    code, out, _ = run(capsys, "check", CELL, "--q", "90,0,0,90,175,0", "--deg", "--json")
    assert code == 1
    assert json.loads(out)["joint_limit_violations"][0]["joint"] == "b/j2"


def test_q_file_one_object_per_line_in_order(capsys, tmp_path):
    path = tmp_path / "states.txt"
    path.write_text("# comment\n90,0,0,-90,0,0\n\n0 0 0 0 0 0\n90 0 0 -90 0 0\n")
    code, out, _ = run(capsys, "check", CELL, "--q-file", str(path), "--deg", "--json")
    assert code == 1
    lines = [json.loads(line) for line in out.splitlines()]
    assert [d["valid"] for d in lines] == [True, False, True]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["check", CELL, "--q", "1,2,3"], "expected 6 joint values"),
        (["check", CELL, "--q", "1,2,3,4,5,1e999"], "non-finite value for joint(s) b/j3"),
        (["check", CELL, "--q", "1,2,3,4,5,nan"], "--q: value 6 'nan' is not a number"),
        (["check", CELL, "--q", "1,2,3,4,5,inf"], "--q: value 6 'inf' is not a number"),
        (["check", CELL, "--q", "1,2,x,4,5,6"], "--q: value 3 'x' is not a number"),
        (["check", CELL], "give exactly one of --q, --q-file or --pose"),
        (["check", "no-such-cell", "--q", "1"], "unknown cell 'no-such-cell'"),
        (["check", CELL, "--q", "0,0,0,0,0,0", "--loads", '[{"robot": "a", "shape": "cube"}]'], "loads[0].shape"),
        (["check", CELL, "--q", "0,0,0,0,0,0", "--loads", "[{"], "--loads: not valid JSON"),
        (["check", CELL, "--q-file", "/nonexistent/states.txt"], "--q-file: cannot read"),
    ],
)
def test_bad_input_exit_2(capsys, argv, message):
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert message in err
    assert "Traceback" not in err and out == ""


def test_bad_line_in_q_file_names_line_and_prints_nothing(capsys, tmp_path):
    path = tmp_path / "states.txt"
    path.write_text("0,0,0,0,0,0\n0,0,0,0,0\n")
    code, out, err = run(capsys, "check", CELL, "--q-file", str(path))
    assert code == 2 and out == ""
    assert f"{path}:2: expected 6 joint values" in err


def test_malformed_cell_file_exit_2(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[cell]\nname = "x"\n\n[[robots]]\nname = "r"\n')
    code, _, err = run(capsys, "check", str(bad), "--q", "0")
    assert code == 2
    assert "bad.toml: robots[0].model: required field is missing" in err


def test_info_and_matrix_json(capsys):
    code, out, _ = run(capsys, "info", CELL, "--json")
    info = json.loads(out)
    assert code == 0
    assert [j["name"] for j in info["joints"]] == ["a/j1", "a/j2", "a/j3", "b/j1", "b/j2", "b/j3"]
    assert set(info["joints"][0]) >= {"name", "type", "range", "max_velocity", "max_acceleration", "max_jerk"}
    assert info["joints"][0]["type"] == "revolute"
    assert info["margin"] == 0.01 and info["beat"] == 0.004
    assert info["loads"][0]["shape"] == "box"
    code, out, _ = run(capsys, "matrix", CELL, "--json")
    matrix = json.loads(out)
    assert code == 0
    assert ["a/L1", "a/L3"] in matrix["pairs"] and ["a/L1", "a/L2"] not in matrix["pairs"]
    code, out, _ = run(capsys, "matrix", CELL)
    assert code == 0 and "pairs checked" in out


@pytest.mark.integration
def test_console_script_no_traceback():
    proc = subprocess.run(
        [sys.executable, "-m", "beatguard.service.cli", "check", CELL, "--q", "1,2"], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and "expected 6 joint values" in proc.stderr


BENCH = "from beatguard.service.cli import main; sys.exit(main(['bench', 'detector', '--json', '--seconds', '0.05']))"


@pytest.mark.integration
@pytest.mark.parametrize("coal_missing", [True, False], ids=["without-coal", "with-coal"])
def test_bench_detector_without_coal_reports_its_own_figures(tmp_path, coal_missing):
    hide = "sys.modules['coal'] = None; " if coal_missing else ""  # importing coal then fails
    proc = subprocess.run(
        [sys.executable, "-c", f"import sys; {hide}{BENCH}"], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    figures = json.loads(proc.stdout)
    assert figures["single_state_us"] > 0 and figures["batch_full_per_s"] > 0 and figures["peer"] == "coal"
    if coal_missing:
        assert "coal is not installed" in figures["peer_skipped"] and "pip install -e '.[bench]'" in figures["peer_skipped"]
        assert figures["coal_states_per_s"] is None and figures["ratio_vs_coal"] is None
    else:
        assert figures["peer_skipped"] is None and figures["coal_states_per_s"] > 0 and figures["ratio_vs_coal"] > 0


def test_explain_lists_collisions_first_then_the_closest_pairs(capsys):
    code, out, _ = run(capsys, "check", "dual-ur5", "--pose", "paper-table3", "--explain", "--json")
    data = json.loads(out)
    pairs = data["pairs"]
    n = data["pairs_checked"]
    assert code == 1 and len(pairs) == n > 113  # JSON: every shape pair, in matrix order
    code, out, _ = run(capsys, "check", "dual-ur5", "--pose", "paper-table3", "--explain")
    lines = [line.strip() for line in out.splitlines()]
    listed = [line for line in lines if " WARN " in line]
    closest = {}  # a pair of links of several shapes is listed once, by its closest shapes
    for p in sorted(pairs, key=lambda p: p["distance"]):
        closest.setdefault((p["a"], p["b"]), p)
    below = [p for p in closest.values() if p["distance"] < data["margin"]]
    clear = [p for p in closest.values() if p["distance"] >= data["margin"]]
    assert below and len(listed) == len(below) + 10
    assert [line.split(":")[0] for line in listed] == [f"{p['a']} and {p['b']}" for p in below + clear[:10]]
    assert all(line.endswith("WARN 1") for line in listed[: len(below)])
    assert all(line.endswith("WARN 0") for line in listed[len(below) :])
    assert lines.index(f"pairs below the margin {data['margin']} m: {len(below)}") < lines.index(listed[0])
    assert f"{len(clear) - 10} more clear pairs: --all-pairs lists all {n} in matrix order" in lines
    code, out, _ = run(capsys, "check", "dual-ur5", "--pose", "paper-table3", "--all-pairs")
    listed = [line.strip() for line in out.splitlines() if " WARN " in line]
    assert [line.split(":")[0] for line in listed] == [f"{p['a']} and {p['b']}" for p in pairs]


def test_info_text_labels_sizes_and_lists_poses(capsys):
    code, out, _ = run(capsys, "info", "sr10c")
    words = [line.split() for line in out.splitlines()]
    assert code == 0
    assert ["shape", "arm/load", "box", "load", "size", "0.8", "x", "0.1", "x", "1.2", "m"] in words
    assert ["shape", "arm/L1", "capsule", "link", "radius", "0.2", "m"] in words
    assert "poses (deg):" in out
    assert ["paper-table2", "20.4,", "-154,", "77,", "-31.5,", "135,", "0"] in words
    assert "[0.4, 0.05, 0.6]" not in out  # no unlabelled half-extents


def test_info_json_names_poses_and_checked_pairs(capsys):
    from beatguard import load_cell

    cell = load_cell("dual-ur5")
    code, out, _ = run(capsys, "info", "dual-ur5", "--json")
    info = json.loads(out)
    assert code == 0 and info["pairs"] == len(cell.arrays.pairs)  # shape pairs
    assert info["checked_pairs"] == [list(p) for p in dict.fromkeys(cell.pair_names)]  # each pair of links once
    code, out, _ = run(capsys, "matrix", "dual-ur5", "--json")
    assert info["checked_pairs"] == json.loads(out)["pairs"]
    assert list(info["poses"]) == ["home", "paper-table2", "paper-table3"]
    for name, values in info["poses"].items():
        assert values == pytest.approx(list(cell.pose(name)), abs=1e-15)  # rad


def test_plan_text_shows_a_readable_violation(capsys, tmp_path):
    path = tmp_path / "path.json"
    path.write_text(json.dumps({"path": [[90, 0, 0, -90, 0, 0], [-90, 0, 0, -90, 0, 0]], "units": "deg"}))
    code, out, _ = run(capsys, "approve", CELL, str(path), "--json")
    violation = json.loads(out)["violation"]
    assert code == 1 and violation["kind"] == "collision"
    code, out, _ = run(capsys, "approve", CELL, str(path))
    line = next(line.strip() for line in out.splitlines() if line.strip().startswith("violation:"))
    sample = f"sample {violation['sample']}" if violation["sample"] is not None else "between samples"
    assert line == (
        f"violation: collision at t = {violation['t']:.4f} s ({sample}): {violation['a']} - {violation['b']}, "
        f"distance {violation['distance']:.4f} m"
    )
    assert out.startswith("planar-pair: REJECTED")


@pytest.mark.integration  # bench startup starts fresh interpreters
def test_bench_loads_and_startup_report_their_figures(capsys):
    code, out, _ = run(capsys, "bench", "loads", "--json", "--requests", "200")
    figures = json.loads(out)
    assert code == 0 and figures["requests"] == 200 and figures["last_reply_valid"] is True
    assert figures["new_loads_check_us"] > 0 and figures["new_loads_ratio"] > 0 and figures["repeated_loads_ratio"] > 0
    assert figures["with_loads_us"] > 0 and figures["with_obstacles_us"] > 0
    assert figures["obstacles_vs_loads_ratio"] == pytest.approx(figures["with_obstacles_us"] / figures["with_loads_us"], abs=0.01)
    assert figures["new_obstacles_vs_loads_ratio"] == pytest.approx(
        figures["with_new_obstacles_us"] / figures["with_loads_us"], abs=0.01
    )
    code, out, _ = run(capsys, "bench", "startup", "--json", "--rounds", "1")
    figures = json.loads(out)
    assert code == 0 and figures["rounds"] == 1 and figures["check_s"] > 0 and figures["ratio_vs_numba_kernel"] > 0
    for what, flag in (("loads", "--requests"), ("startup", "--rounds")):
        assert run(capsys, "bench", what, flag, "0")[0] == 2
    assert run(capsys, "bench", "loads", "--served", "--port", "80")[0] == 2


def test_bench_bound_compares_the_two_bounds_on_the_same_problems():
    from beatguard import load_cell
    from beatguard.bench.bound import measure, plain_bound

    cell = load_cell("sr10c")
    assert (cell.arrays.pair_sweep <= plain_bound(cell).arrays.pair_sweep).all()
    rows = measure(cells=("sr10c",))
    assert [(r["cell"], r["bound"]) for r in rows] == [("sr10c", "plain"), ("sr10c", "chain-aware")]
    assert all(r["problems"] == 30 and r["approved"] > 0 and r["checks_median"] > 0 for r in rows)


def test_q_file_with_all_pairs_lists_every_pair(capsys, tmp_path):
    from beatguard import check, load_cell

    cell = load_cell("sr10c")
    states = tmp_path / "one.txt"
    states.write_text("0,0,0,0,0,0\n")
    code, out, _ = run(capsys, "check", "sr10c", "--q-file", str(states), "--all-pairs")
    listed = [line for line in out.splitlines() if " WARN " in line]
    assert code == (0 if check(cell, [0.0] * 6).valid else 1) and len(listed) == len(cell.pair_names)


def test_demo_shows_every_paper_pose_beside_the_papers_pair(capsys):
    from beatguard import robots

    code, out, _ = run(capsys, "demo", "--json")
    assert code == 1  # the paper's poses collide
    rows = [json.loads(line) for line in out.splitlines()]
    assert {r["cell"] for r in rows} == set(robots.cell_ids())
    by = {(r["cell"], r["pose"]): r for r in rows}
    for cell_id in robots.cell_ids():
        assert by[(cell_id, "home")]["valid"] and "paper_pair" not in by[(cell_id, "home")]
        for pose in ("paper-table2", "paper-table3"):
            assert by[(cell_id, pose)]["paper_pair"], (cell_id, pose)
    # Table 2 (self-collision) is checked without loads, as the paper does; Table 3 with the cell's.
    assert all(r["loads"] == ("none" if r["pose"] == "paper-table2" else "cell") for r in rows)
    found = {key for key, r in by.items() if r.get("paper_pair_found")}
    reproduced = {(c, p) for c in ("sr5a", "sr10c", "dual-ur5-paper") for p in ("paper-table2", "paper-table3")}
    assert found == reproduced | {("zu3-g10-paper", "paper-table2")}
    assert by[("zu3-g10-paper", "paper-table3")]["valid"]  # Table 3 group 4 does not reproduce

    code, text, _ = run(capsys, "demo")
    assert code == 1
    assert "paper: right/L3 - left/ball: among the pairs found" in text
    assert "paper: zu3/ball - g10/load: NOT among the pairs found" in text


def test_plan_takes_pose_names_for_start_and_goal(capsys, tmp_path):
    """`plan --start home --goal ready` is the plan between those poses' values (as `check --pose`)."""
    cell = tmp_path / "cell.toml"
    cell.write_text(
        'angle_unit = "deg"\n[cell]\nname = "posed"\n[platform]\nenabled = false\n[[robots]]\nname = "arm"\n'
        'model = "ur5"\n[poses]\nready = [30.0, -20.0, 20.0, 0.0, 30.0, 0.0]\n'
    )
    code, out, _ = run(capsys, "info", str(cell), "--json")
    poses = json.loads(out)["poses"]
    code, by_name, err = run(capsys, "plan", str(cell), "--start", "home", "--goal", "ready", "--seed", "5", "--json")
    assert code == 0, err
    values = [",".join(map(repr, poses[name])) for name in ("home", "ready")]
    code, by_value, _ = run(capsys, "plan", str(cell), "--start", values[0], "--goal", values[1], "--seed", "5", "--json")
    assert code == 0
    same = [{k: v for k, v in json.loads(text).items() if k not in ("timing_ms",)} for text in (by_name, by_value)]
    assert same[0] == same[1] and same[0]["path"][0] == poses["home"] and same[0]["path"][-1] == poses["ready"]
    code, out, err = run(capsys, "plan", str(cell), "--start", "home", "--goal", "nowhere")
    assert code == 2 and out == "" and "goal: cell 'posed' has no pose 'nowhere'; poses: home, ready" in err


def test_the_parser_records_every_option_that_takes_one_value():
    """`build_parser().value_options` (what `join_negative_values` joins a negative value to) is
    recorded as the arguments are added, groups included: the same sets as argparse's own
    list of each subcommand's actions (read here only as the oracle), and a negative value
    after each such option is taken as its value."""
    from beatguard.service.cli import build_parser, join_negative_values

    parser = build_parser()
    commands = next(a for a in parser._actions if a.choices and "check" in a.choices).choices
    for name, sub in commands.items():
        expect = {s for a in sub._actions if a.option_strings and a.nargs is None for s in a.option_strings}
        assert parser.value_options[name] == expect, name
    assert {"--q", "--q-file", "--pose", "--loads", "--zenoh-config"} <= parser.value_options["check"]
    assert not {"--json", "--deg", "--remote", "--explain"} & parser.value_options["check"]
    assert {"--views", "--mesh", "--mesh-scale"} <= parser.value_options["render"]
    argv = join_negative_values(["check", "dual-ur5", "--q", "-0.5,-1,0,0,0,0,0,0,0,0,0,0"], parser.value_options)
    assert argv == ["check", "dual-ur5", "--q=-0.5,-1,0,0,0,0,0,0,0,0,0,0"]
    assert parser.parse_args(argv).q == "-0.5,-1,0,0,0,0,0,0,0,0,0,0"
