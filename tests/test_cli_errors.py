"""The command line as a stranger uses it: negative values in every option, user errors as exit 2
naming the file and field (never `internal error`), exit 4 when no service answers, and one cell
id in every command, reply and service key."""

import json
import re
import socket
import subprocess
import sys
import threading

import pytest
import zenoh
from beatguard import BadInput, load_cell, robots
from beatguard.service.cli import main
from beatguard.service.server import Server, ServiceConfig, zenoh_config
from conftest import DATA, loopback

CELL = str(DATA / "planar_cell.toml")
NEG = "-90,0,0,90,0,0"  # deg; first value negative


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def verdict(out: str) -> dict:
    data = json.loads(out)
    data.pop("elapsed_us")
    return data


# --------------------------------------------------------------------------- negative values


@pytest.mark.parametrize(
    "form",
    [["--q", NEG], [f"--q={NEG}"], ["--q", NEG.replace(",", " ")], ["--q", " -90, 0, 0, 90, 0, 0"], ["--q", "-9e1,0,0,9e1,0,0"]],
)
def test_negative_first_value_in_q(capsys, form):
    code, out, err = run(capsys, "check", CELL, "--deg", "--json", *form)
    ref_code, ref_out, _ = run(capsys, "check", CELL, "--deg", "--json", f"--q={NEG}")  # argparse took this form before
    assert err == "" and (code, verdict(out)) == (ref_code, verdict(ref_out))


@pytest.mark.parametrize(
    "argv, message",
    [
        (["plan", CELL, "--start", "-1,0,0,0,0", "--goal", "0,0,0,0,0,0"], "start: expected 6 joint values"),
        (["plan", CELL, "--start", "0,0,0,0,0,0", "--goal", "-1,0,0,0,0"], "goal: expected 6 joint values"),
        (["plan", CELL, "--start=-1,0,0,0,0", "--goal", "0,0,0,0,0,0"], "start: expected 6 joint values"),
        (["render", CELL, "--q", "-1,2", "-o", "x.png"], "--q: expected 6 joint values"),
        (["check", CELL, "--q", "-1e999,0,0,0,0,0"], "non-finite value for joint(s) a/j1"),
        (["check", CELL, "--q", "-inf,0,0,0,0,0"], "--q: value 1 '-inf' is not a number"),
        (["plan", CELL, "--start", NEG, "--goal", NEG, "--deg", "--beat", "-1"], "beat: expected a number of seconds"),
        (["plan", CELL, "--start", NEG, "--goal", NEG, "--deg", "--beat", "-1e-3"], "beat: expected a number of seconds"),
        (["plan", CELL, "--start", NEG, "--goal", NEG, "--deg", "--time-limit", "-.5"], "time_limit: expected seconds"),
        (["plan", CELL, "--start", NEG, "--goal", NEG, "--deg", "--speed-scale", "-5e-1"], "speed_scale: expected a number"),
        (["plan", CELL, "--start", NEG, "--goal", NEG, "--deg", "--seed", "-3"], "seed: expected an integer"),
        (["bench", "detector", "--seconds", "-1e-3"], "--seconds: expected a positive number"),
        (["serve", "--workers", "-2"], "--workers: expected at least 1"),
    ],
)
def test_negative_values_reach_the_validator(capsys, tmp_path, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == "" and message in err, err
    assert "expected one argument" not in err


@pytest.mark.integration
def test_negative_values_from_the_shell():
    proc = subprocess.run(
        [sys.executable, "-m", "beatguard.service.cli", "check", CELL, "--deg", "--q", NEG, "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode in (0, 1) and json.loads(proc.stdout)["cell"] == "planar-pair", proc.stderr


# --------------------------------------------------------------------------- user errors are exit 2


LATIN1_COMMENT = "# 90\xb0 about z\n".encode("latin-1")


def test_latin1_in_a_cell_file(capsys, tmp_path):
    (tmp_path / "planar.toml").write_bytes((DATA / "planar.toml").read_bytes())
    path = tmp_path / "cell.toml"
    path.write_bytes(LATIN1_COMMENT + (DATA / "planar_cell.toml").read_bytes())
    code, out, err = run(capsys, "check", str(path), "--pose", "home")
    assert code == 2 and out == ""
    assert f"{path}: not UTF-8 text (byte 0xb0 on line 1)" in err


def test_latin1_in_a_robot_file(capsys, tmp_path):
    (tmp_path / "planar.toml").write_bytes((DATA / "planar.toml").read_bytes() + LATIN1_COMMENT)
    (tmp_path / "cell.toml").write_bytes((DATA / "planar_cell.toml").read_bytes())
    lines = (DATA / "planar.toml").read_bytes().count(b"\n") + 1
    code, out, err = run(capsys, "check", str(tmp_path / "cell.toml"), "--pose", "home")
    assert code == 2 and out == ""
    assert f"{tmp_path / 'planar.toml'}: not UTF-8 text (byte 0xb0 on line {lines})" in err


@pytest.fixture
def files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "binary.json").write_bytes(b'{"path": "\xff\xfe"}')
    (tmp_path / "afile").write_text("not a directory\n")
    (tmp_path / "adir").mkdir()
    (tmp_path / "path.json").write_text(json.dumps({"path": [[90, 0, 0, -90, 0, 0], [90, 0, 0, -100, 0, 0]], "units": "deg"}))
    return tmp_path


PLAN = ["plan", CELL, "--start", "90,0,0,-90,0,0", "--goal", "90,0,0,-100,0,0", "--deg", "--seed", "1"]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["approve", CELL, "binary.json"], "binary.json: not UTF-8 text (byte 0xff on line 1)"),
        (["approve", CELL, "adir"], "adir: is a directory"),
        (["check", CELL, "--pose", "home", "--loads", "binary.json"], "--loads: binary.json: not UTF-8 text"),
        (["check", CELL, "--pose", "home", "--loads", "nothere.json"], "--loads: no such file: 'nothere.json'"),
        (["check", CELL, "--pose", "home", "--loads", "adir"], "--loads: adir: is a directory"),
        (["check", CELL, "--pose", "home", "--loads", "afile"], "--loads: afile: not valid JSON"),
        (["check", CELL, "--pose", "home", "--loads", "[1,"], "--loads: not valid JSON"),
        (["render", CELL, "--pose", "home", "--views", "iso,bogus", "-o", "x.png"], "views: unknown view 'bogus'"),
        (["render", CELL, "--pose", "home", "--views", ",", "-o", "x.png"], "views: no view given"),
        (["render", CELL, "--pose", "home", "-o", "missing/dir/x.png"], "--output: cannot write missing/dir/x.png"),
        (["render", CELL, "--pose", "home", "-o", "adir"], "--output: adir is a directory"),
        (["render", CELL, "--pose", "home", "-o", "x.bogus"], "unknown picture format 'bogus'"),
        ([*PLAN, "--report", "afile"], "--report: afile exists and is not a directory"),
        ([*PLAN, "--report", "afile/sub"], "--report: cannot create afile/sub: afile is not a directory"),
        ([*PLAN, "--out", "adir"], "--out: adir is a directory"),
        ([*PLAN, "--out", "missing/plan.json"], "--out: cannot write missing/plan.json"),
        (["approve", CELL, "path.json", "--report", "afile"], "--report: afile exists and is not a directory"),
        (["approve", CELL, "path.json", "--out", "adir"], "--out: adir is a directory"),
        (["check", CELL, "--pose", "home", "--remote", "--zenoh-config", "missing.json5"], "--zenoh-config: missing.json5"),
        (["check", CELL, "--pose", "home", "--remote", "bogus"], "--remote: 'bogus' is not a zenoh endpoint"),
        (["check", CELL, "--pose", "home", "--zenoh-config", "binary.json"], "--zenoh-config: only with --remote"),
        (["check", CELL, "--pose", "home", "--remote", "tcp/127.0.0.1:99999"], "the port must be a number in [0, 65535]"),
        (["serve", "--listen", "bogus"], "--listen: 'bogus' is not a zenoh endpoint"),
        (["serve", "--listen", "tcp/127.0.0.1:99999"], "--listen: 'tcp/127.0.0.1:99999': the port must be a number"),
        (["serve", "--connect", "tcp"], "--connect: 'tcp' is not a zenoh endpoint"),
        (["serve", "--config", "missing.json5"], "--config: missing.json5: no such file"),
        (["router", "--config", "binary.json"], "--config: binary.json: not UTF-8 text"),
    ],
)
def test_user_errors_are_bad_input(capsys, files, argv, message):
    code, out, err = run(capsys, *argv)
    assert code == 2, err
    assert message in err and "internal error" not in err and "Traceback" not in err
    assert out == ""  # refused before anything was checked or planned


@pytest.mark.integration
def test_listening_on_an_address_in_use_is_bad_input():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        endpoint = f"tcp/127.0.0.1:{taken.getsockname()[1]}"
        proc = subprocess.run(
            [sys.executable, "-m", "beatguard.service.cli", "router", "--listen", endpoint],
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert proc.returncode == 2 and "--listen: cannot open the zenoh session" in proc.stderr
    assert "Address already in use" in proc.stderr and ".rs" not in proc.stderr


def test_render_writes_the_path_given(capsys, files):
    code, out, _ = run(capsys, "render", CELL, "--pose", "home", "-o", "picture")
    assert code == 1 and out.startswith("picture: ")  # home: the arms overlap
    assert (files / "picture").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and not (files / "picture.png").exists()


# --------------------------------------------------------------------------- no service answered


NO_INTERNALS = (".rs", "orchestrator", "Unable to connect", "ZError", "Traceback")


@pytest.mark.integration
def test_remote_with_nothing_listening_is_exit_4(capsys):
    endpoint = loopback()
    code, out, err = run(capsys, "check", CELL, "--pose", "home", "--remote", endpoint)
    assert code == 4 and out == ""
    assert f"no beatguard service answered at {endpoint}: nothing accepts connections there" in err
    assert not any(word in err for word in NO_INTERNALS), err


@pytest.mark.integration
def test_remote_with_nothing_listening_from_the_shell():
    endpoint = loopback()
    proc = subprocess.run(
        [sys.executable, "-m", "beatguard.service.cli", "info", "sr10c", "--remote", endpoint],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 4 and proc.stdout == ""
    assert f"no beatguard service answered at {endpoint}" in proc.stderr and "orchestrator" not in proc.stderr


@pytest.fixture
def bare_peer():
    """A zenoh peer on a free loopback port, with no beatguard on it."""
    endpoint = loopback()
    with zenoh.open(zenoh_config("peer", [endpoint], [])) as session:
        yield endpoint, session


@pytest.mark.integration
def test_remote_with_no_beatguard_behind_the_endpoint_is_exit_4(capsys, bare_peer):
    endpoint, _ = bare_peer
    code, out, err = run(capsys, "check", "sr10c", "--pose", "home", "--remote", endpoint)
    assert code == 4 and out == ""
    assert f"no beatguard service answered at {endpoint} for sr10c/check" in err


@pytest.mark.integration
@pytest.mark.parametrize("cell", ["*", "**", "a b", "instance", "$*"])
def test_remote_cell_must_be_a_cell_id(capsys, bare_peer, cell):
    endpoint, _ = bare_peer
    code, out, err = run(capsys, "check", cell, "--pose", "home", "--remote", endpoint)
    assert code == 2 and out == "" and f"cell: {cell!r} is not a valid cell id" in err


@pytest.mark.integration
@pytest.mark.parametrize("cell", ["*", "**", "sr10c/*", "$*", ""])
def test_client_refuses_wildcard_cells(bare_peer, cell):
    from beatguard.service.client import Client, RemoteError

    endpoint, session = bare_peer
    asked = threading.Event()
    queryable = session.declare_queryable("beatguard/**", lambda query: asked.set(), complete=True)
    try:
        with Client(endpoint, timeout=2.0) as client, pytest.raises(RemoteError) as refused:
            client.request(cell, "check", {"pose": "home"})
    finally:
        queryable.undeclare()
    assert refused.value.code == "bad_request" and refused.value.field == "cell" and not asked.is_set()


@pytest.mark.integration
def test_remote_service_answering_with_an_error_is_exit_3(capsys, bare_peer):
    endpoint, session = bare_peer
    asked = threading.Event()

    def broken(query):
        asked.set()
        query.reply_err(json.dumps({"error": "internal", "message": "RuntimeError: broken"}), encoding="application/json")

    queryable = session.declare_queryable("beatguard/*/*", broken, complete=True)
    try:
        code, out, err = run(capsys, "check", "sr10c", "--pose", "home", "--remote", endpoint)
    finally:
        queryable.undeclare()
    assert asked.is_set()
    assert code == 3 and out == "" and "service error: internal: RuntimeError: broken" in err


def test_exit_statuses_are_documented(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for line in ("0  valid", "1  invalid", "2  bad input", "3  internal error", "4  no beatguard service answered"):
        assert line in out
    with pytest.raises(SystemExit):
        main(["check", "--help"])
    assert "4  no beatguard service answered" in capsys.readouterr().out


# --------------------------------------------------------------------------- one cell id


MY_UR5 = """angle_unit = "deg"

[cell]
name = "my-ur5"

[platform]
enabled = false

[[robots]]
name = "arm"
model = "ur5"
"""


@pytest.fixture
def my_ur5(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "myur5.toml"
    path.write_text(MY_UR5)
    return path


def test_one_cell_id_in_every_command(capsys, my_ur5):
    cell, outs = str(my_ur5), []

    def out_of(*argv, code=0):
        result = run(capsys, *argv)
        assert result[0] == code, result
        outs.append(result[1])
        return result[1]

    assert out_of("check", cell, "--pose", "home").startswith("my-ur5: VALID")
    assert json.loads(out_of("check", cell, "--pose", "home", "--json"))["cell"] == "my-ur5"
    plan = ["plan", cell, "--start", "0,0,0,0,0,0", "--goal", "10,0,0,0,0,0", "--deg", "--seed", "1"]
    assert out_of(*plan, "--out", "plan.json").startswith("my-ur5: APPROVED")
    assert out_of("approve", cell, "plan.json").startswith("my-ur5: APPROVED")
    assert out_of("info", cell).startswith("my-ur5: ")
    info = json.loads(out_of("info", cell, "--json"))
    assert info["cell"] == info["name"] == "my-ur5"
    assert out_of("matrix", cell).startswith("my-ur5: ")
    assert json.loads(out_of("matrix", cell, "--json"))["cell"] == "my-ur5"
    assert not any("myur5" in out for out in outs)


@pytest.mark.integration
def test_the_cell_id_is_served_and_reachable_remotely(capsys, my_ur5):
    endpoint = loopback()
    server = Server(ServiceConfig(cells=[str(my_ur5)], listen=[endpoint], instance_id="cell-id"))
    try:
        server.start()
        assert list(server.cells) == ["my-ur5"]
        for name in ("my-ur5", str(my_ur5), "myur5.toml"):  # the id, or the file (its id is looked up locally)
            code, out, err = run(capsys, "check", name, "--pose", "home", "--json", "--remote", endpoint)
            assert code == 0 and json.loads(out)["cell"] == "my-ur5", err
        code, out, _ = run(capsys, "info", "my-ur5", "--remote", endpoint)
        assert out.startswith("my-ur5: ")
        code, out, _ = run(
            capsys,
            "plan",
            "my-ur5",
            "--start",
            "0,0,0,0,0,0",
            "--goal",
            "-10,0,0,0,0,0",
            "--deg",
            "--seed",
            "1",
            "--remote",
            endpoint,
        )
        assert code == 0 and out.startswith("my-ur5: APPROVED")
        code, out, err = run(capsys, "check", "myur5", "--pose", "home", "--remote", endpoint)
        assert code == 4 and "unknown cell 'myur5'; cells: my-ur5" in err
    finally:
        server.stop()


@pytest.mark.parametrize(
    "file, head, message",
    [
        ("cell.toml", 'name = "my ur5"', "cell.name: 'my ur5' is not a valid cell id"),
        ("cell.toml", 'name = "a/b"', "cell.name: 'a/b' is not a valid cell id"),
        ("cell.toml", 'name = "dual*"', "cell.name: 'dual*' is not a valid cell id"),
        ("cell.toml", 'name = "instance"', "'instance' is reserved"),
        ("my cell.toml", 'description = "no name"', "cell.name: 'my cell' (no name given: the file name 'my cell')"),
    ],
)
def test_invalid_cell_ids_are_refused(capsys, tmp_path, file, head, message):
    path = tmp_path / file
    path.write_text(MY_UR5.replace('name = "my-ur5"', head))
    code, out, err = run(capsys, "check", str(path), "--pose", "home")
    assert code == 2 and out == "" and message in err and str(path) in err


def test_a_cell_without_a_name_is_its_file_name(capsys, tmp_path):
    path = tmp_path / "bench-7.toml"
    path.write_text(MY_UR5.replace('name = "my-ur5"\n', ""))
    code, out, _ = run(capsys, "check", str(path), "--pose", "home")
    assert code == 0 and out.startswith("bench-7: VALID")


def test_built_in_ids_are_their_file_names():
    assert [load_cell(c).id for c in robots.cell_ids()] == robots.cell_ids()


@pytest.mark.integration
def test_serving_two_cells_with_one_id_is_refused(my_ur5):
    other = my_ur5.parent / "other.toml"
    other.write_text(MY_UR5)
    argv = ["serve", "--cell", str(my_ur5), "--cell", str(other), "--listen", loopback()]
    # A subprocess with a deadline: a server that accepted both would serve until stopped.
    proc = subprocess.run([sys.executable, "-m", "beatguard.service.cli", *argv], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "two cells with the id 'my-ur5'" in proc.stderr
    with pytest.raises(BadInput, match="two cells with the id 'my-ur5'"):
        Server(ServiceConfig(cells=[str(my_ur5), str(other)], listen=[]))


# --------------------------------------------------------------------------- input taken exactly: JSON, names, BOM

SPHERE = '{"name": "ball", "shape": "sphere", "radius": 0.05}'


@pytest.mark.parametrize(
    "loads, message",
    [
        ("[" * 5000 + "]" * 5000, "--loads: nested deeper than 32 arrays and objects"),
        ("[" * 40 + "]" * 40, "--loads: loads[0][0]"),
        (
            '[{"name": "ball", "shape": "sphere", "radius": 0.05, "radius": 5}]',
            "--loads: loads[0].radius: key 'radius' given twice",
        ),
        ('[{"name": "ball", "shape": "sphere", "radius": NaN}]', "--loads: loads[0].radius: NaN is not JSON"),
        (
            '[{"name": "ball", "shape": "sphere", "radius": 0.05, "xyz": [0, Infinity, 0]}]',
            "loads[0].xyz[1]: Infinity is not JSON",
        ),
        ('[{"name": "ball", "shape": "sphere", "radius": 0x10}]', "--loads: not valid JSON"),
        ('[{"name": "ball", "shape": "sphere", "radius": 1_0}]', "--loads: not valid JSON"),
        ('[{"name": "ball", "shape": "sphere", "radius": \u0661}]', "--loads: not valid JSON"),
        ('[{"name": "", "shape": "sphere", "radius": 0.05}]', "loads[0].name: a name may not be empty"),
        ('[{"name": "a/b", "shape": "sphere", "radius": 0.05}]', "loads[0].name: 'a/b' is not a valid name"),
        ('[{"name": "ball", "robot": "", "shape": "sphere", "radius": 0.05}]', "loads[0].robot: unknown robot ''"),
    ],
)
def test_loads_json_is_read_strictly(capsys, loads, message):
    code, out, err = run(capsys, "check", "sr10c", "--pose", "home", "--loads", loads)
    assert code == 2 and out == "" and message in err, err
    assert "internal error" not in err and "Recursion" not in err


def test_json_files_may_start_with_a_byte_order_mark(capsys, tmp_path):
    loads = tmp_path / "loads.json"
    loads.write_bytes(b"\xef\xbb\xbf[" + SPHERE.encode() + b"]")
    code, out, err = run(capsys, "check", "sr10c", "--pose", "home", "--loads", str(loads), "--json")
    assert code in (0, 1) and "error" not in err and json.loads(out)["cell"] == "sr10c"
    path = tmp_path / "path.json"
    path.write_bytes(b"\xef\xbb\xbf" + json.dumps({"path": [[0.0] * 6, [0.1] + [0.0] * 5]}).encode())
    code, out, err = run(capsys, "approve", "sr10c", str(path), "--json")
    assert code in (0, 1) and "error" not in err and json.loads(out)["status"] in ("approved", "rejected")


@pytest.mark.parametrize(
    "text, message",
    [
        ('{"path": ' + "[" * 40 + "]" * 40 + "}", "path.json: path[0]"),
        ('{"path": ' + "[" * 5000 + "]" * 5000 + "}", "path.json: nested deeper than 32"),
        (
            '{"path": [[0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0]], "path": [[1, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0]]}',
            "path.json: path: key 'path' given twice",
        ),
        ('{"path": [[0, 0, 0, 0, 0, 0], [0, 0, NaN, 0, 0, 0]]}', "path.json: path[1][2]: NaN is not JSON"),
        ('{"path": [[0, 0, 0, 0, 0, 0], [0, 0, 0x1, 0, 0, 0]]}', "path.json: not valid JSON"),
        (
            '{"path": [[0.0, 0, 0, 0, 0, 0], [0.5, 0, 0, 0, 0, 0]], "trajectory": {"t": [0, 1], "q": [[0, 0, 0, 0, 0, 0], '
            "[0.2, 0, 0, 0, 0, 0]]}}",
            "path: its last waypoint is not the trajectory's last state",
        ),
        (
            '{"path": [[0.0, 0, 0, 0, 0, 0], [0.5, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0]], "trajectory": {"t": [0, 1], '
            '"q": [[0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0]]}}',
            "path[1]: the trajectory does not pass this waypoint",
        ),
    ],
)
def test_approve_file_is_read_strictly(capsys, tmp_path, text, message):
    path = tmp_path / "path.json"
    path.write_text(text)
    code, out, err = run(capsys, "approve", "sr10c", str(path))
    assert code == 2 and out == "" and message in err, err
    assert "internal error" not in err


def test_a_plans_output_is_approved_back_with_its_path(capsys, tmp_path):
    """A plan's output gives both `path` and `trajectory` (the path timed): accepted as it is;
    once its path is edited it is refused, naming `path`, not ignored."""
    from importlib import resources

    problems = json.loads((resources.files("beatguard.bench") / "problems.json").read_text())["cells"]["dual-ur5"]
    easy = problems[1]
    out_file = tmp_path / "plan.json"
    code, out, _ = run(
        capsys,
        "plan",
        "dual-ur5",
        "--start",
        ",".join(map(repr, easy["start"])),
        "--goal",
        ",".join(map(repr, easy["goal"])),
        "--seed",
        "2",
        "--json",
        "--out",
        str(out_file),
    )
    plan = json.loads(out)
    assert plan["path"] and plan["trajectory"], plan["reason"]
    again, out, err = run(capsys, "approve", "dual-ur5", str(out_file), "--json")
    assert again == code and json.loads(out)["approval_id"] == plan["approval_id"], err
    edited = json.loads(out_file.read_text())
    edited["path"][-1][0] += 0.5
    out_file.write_text(json.dumps(edited))
    code, out, err = run(capsys, "approve", "dual-ur5", str(out_file), "--json")
    assert code == 2 and out == "" and "path: its last waypoint is not the trajectory's last state" in err


CELL_HEAD = '[cell]\nname = "names"\n[[robots]]\nname = "arm"\nmodel = "sr10c"\n'


@pytest.mark.parametrize(
    "extra, message",
    [
        (
            '[[obstacles]]\nname = ""\nshape = "sphere"\nxyz = [2, 2, 2]\nradius = 0.1\n',
            "obstacles[0].name: a name may not be empty",
        ),
        (
            '[[obstacles]]\nname = "a/b"\nshape = "sphere"\nxyz = [2, 2, 2]\nradius = 0.1\n',
            "obstacles[0].name: 'a/b' is not a valid name",
        ),
        ('[[obstacles]]\nname = "wall one"\nshape = "sphere"\nxyz = [2, 2, 2]\nradius = 0.1\n', "obstacles[0].name: 'wall one'"),
        ('[[loads]]\nname = ""\nshape = "sphere"\nradius = 0.1\n', "loads[0].name: a name may not be empty"),
        ('[[robots]]\nname = ""\nmodel = "sr10c"\n', "robots[1].name: a name may not be empty"),
        ('[[robots]]\nname = "platform"\nmodel = "sr10c"\n', "robots[1].name: 'platform' is reserved"),
        ('[poses]\n"r\u00e9ady" = [0, 0, 0, 0, 0, 0]\n', "poses.r\u00e9ady: 'r\u00e9ady' is not a valid name"),
    ],
)
def test_one_name_rule_for_every_name(capsys, tmp_path, extra, message):
    cell = tmp_path / "cell.toml"
    cell.write_text(CELL_HEAD + extra, encoding="utf-8")
    code, out, err = run(capsys, "check", str(cell), "--pose", "home")
    assert code == 2 and out == "" and message in err, err


def test_robot_file_link_and_joint_names_follow_the_rule(tmp_path):
    from beatguard import load_robot, robots

    text = robots.robot_file("sr10c").read_text()
    for old, new, field in (('name = "L1"', 'name = ""', "links[0].name"), ('name = "j1"', 'name = "j 1"', "joints[0].name")):
        assert old in text
        path = tmp_path / "robot.toml"
        path.write_text(text.replace(old, new, 1))
        with pytest.raises(BadInput, match=rf"{re.escape(field)}: .*(empty|not a valid name)"):
            load_robot(path)


def test_toml_files_may_start_with_a_byte_order_mark(capsys, tmp_path):
    from beatguard import robots

    robot = tmp_path / "arm.toml"
    robot.write_bytes(b"\xef\xbb\xbf" + robots.robot_file("sr10c").read_bytes())
    cell = tmp_path / "cell.toml"
    cell.write_bytes(b"\xef\xbb\xbf" + CELL_HEAD.replace('"sr10c"', '"arm.toml"').encode())
    code, out, err = run(capsys, "check", str(cell), "--pose", "home", "--json")
    cell.write_text(CELL_HEAD)  # the built-in robot file, no mark
    reference = run(capsys, "check", str(cell), "--pose", "home", "--json")
    assert code == reference[0] and "error" not in err
    assert verdict(out)["min_distance"] == verdict(reference[1])["min_distance"]


@pytest.mark.integration
def test_service_reads_json_as_strictly_as_the_cli():
    """The same inputs through a real service: bad_request naming the field, never internal."""
    endpoint = loopback()
    server = Server(ServiceConfig(cells=["sr10c"], listen=[endpoint], instance_id="strict"))
    server.start()
    q = "[0, 0, 0, 0, 0, 0]"
    cases = [
        ('{"q": ' + q + ', "q": ' + q + "}", "q", "given twice"),
        (
            '{"q": ' + q + ', "loads": [{"name": "b", "shape": "sphere", "radius": 0.05, "radius": 5}]}',
            "loads[0].radius",
            "given twice",
        ),
        ('{"q": [0, 0, NaN, 0, 0, 0]}', "q", "q[2]: NaN is not JSON"),
        ('{"q": ' + q + ', "loads": ' + "[" * 40 + "]" * 40 + "}", "loads[0][0][0]", "nested deeper than 32"),
        ('{"q": ' + q + ', "loads": ' + "[" * 100000 + "]" * 100000 + "}", "payload", "nested deeper than 32"),
        ('{"q": ' + q + ', "loads": [{"name": "", "shape": "sphere", "radius": 0.05}]}', "loads[0].name", "empty"),
        (
            '{"path": [' + q + ", " + q + '], "trajectory": {"t": [0, 1], "q": [' + q + ", [1, 0, 0, 0, 0, 0]]}}",
            "path",
            "last waypoint",
        ),
        ('\ufeff{"q": ' + q + "}", None, None),
        ('{"start": "home", "goal": "nowhere"}', "goal", "has no pose 'nowhere'"),
    ]
    try:
        session = zenoh.open(zenoh_config("peer", [], [endpoint], None))
        try:
            for payload, field, message in cases:
                op = "approve" if '"path"' in payload else "plan" if '"start"' in payload else "check"
                deadline = threading.Event()
                for _ in range(100):
                    replies = list(session.get(f"beatguard/sr10c/{op}", payload=payload.encode(), timeout=10.0))
                    if replies:
                        break
                    deadline.wait(0.1)
                (reply,) = replies
                if field is None:
                    assert reply.ok is not None and json.loads(reply.ok.payload.to_bytes())["cell"] == "sr10c"
                    continue
                err = json.loads(reply.err.payload.to_bytes())
                assert err["error"] == "bad_request" and err["field"].startswith(field) and message in err["message"], err
        finally:
            session.close()
    finally:
        server.stop()
