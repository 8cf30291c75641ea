"""The README's examples run as written: every ```python block, and the cheap, local commands of
its ```sh blocks, each in a fresh process outside the checkout, against the installed package."""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from beatguard import load_cell

pytestmark = pytest.mark.integration  # runs the README's commands

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
TIMEOUT = 300  # s: a cold numba cache compiles the kernels first


def blocks(language: str) -> list[str]:
    return re.findall(rf"^```{language}\n(.*?)^```$", README, flags=re.M | re.S)


def commands(block: str) -> list[list[str]]:
    """The block's command lines (backslash continuations joined), split as the shell does, comments dropped."""
    return [shlex.split(line, comments=True) for line in block.replace("\\\n", " ").splitlines() if line.strip()]


PYTHON = blocks("python")
SHELL = [argv for block in blocks("sh") for argv in commands(block)]
BEATGUARD = [argv for argv in SHELL if argv[0] == "beatguard"]

# The `beatguard` commands of the README that run here, in README order (plan writes the plan.json
# that approve reads), and their exit status. The others need a service (serve, --remote), take
# long (bench), serve until Ctrl-C (view: each is run until its page is served, then
# interrupted) or are elided (`...`); a new command must be added to one of the two lists.
VIEW = ("view dual-ur5", "view dual-ur5 --plan plan.json")  # after the RUN commands (plan.json)
RUN = {
    "robots": 0,
    "info dual-ur5 --json": 0,
    "matrix dual-ur5": 0,
    "check dual-ur5 --pose home": 0,
    "check dual-ur5 --deg --q '90,25.2,97.2,87.5,0,14.4, -57.4,151,28,0,-64.8,25' --explain": 1,  # the paper's Table 3 angles
    "check sr10c --q-file states.txt --json": 1,  # states.txt below: home and a colliding pose
    'check sr5a --pose home --loads \'[{"name":"load","shape":"box","size":[1.2,0.6,0.1],"xyz":[0,0,0.07]}]\'': 0,
    "plan dual-ur5 --deg --start '0,0,0,0,0,0, 0,0,0,0,0,0' --goal '60,-20,40,0,30,0, -60,20,-40,0,-30,0' "
    "--seed 1 --out plan.json": 0,
    "approve dual-ur5 plan.json": 0,
    "approve dual-ur5 ros.json --interpolation cubic": 0,  # ros.json: docs/PROTOCOL.md's JointTrajectory example
    "render dual-ur5 --pose paper-table3 -o pose.png": 1,
    "schema": 0,
}
NOT_RUN = {
    "plan dual-ur5 ... --report out/",
    "bench detector",
    "bench detector --unions",
    "bench plan",
    "bench loads",
    "bench startup",
    "bench bound",
    "serve --cell dual-ur5 --listen tcp/127.0.0.1:7447",
    "check dual-ur5 --pose home --remote",
    "serve --cell my-cell.toml",
    *VIEW,
}
# "Your own robot": its block runs as a whole through bash (it sets shell variables), but its
# `serve` (test_own_robot_block_runs_verbatim).
OWN_ROBOT = {
    "import urdf '$UR/urdf/ur5_robot.urdf' --srdf '$UR/srdf/ur5.srdf' --package-dir '$ERD' -o my-ur5.toml": 0,
    "check my-cell.toml --deg --q 0,-90,0,-90,0,0": 0,
    "plan my-cell.toml --deg --start 0,-90,90,0,90,0 --goal 90,-90,90,-90,-90,0 --seed 1": 0,
}


def key(argv: list[str]) -> str:
    return shlex.join(argv[1:])


def run(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT)


# What each block prints first on its status lines: meanings, not codes (str of the status enums).
PRINTED_STATUS = [["valid", "collision"], ["valid", "collision"], ["approved", "approved", "approved", "approved"]]
STATUS_WORDS = {"valid", "collision", "joint_limit", "approved", "rejected", "no_path"}


@pytest.mark.parametrize("k", range(len(PYTHON)), ids=[f"python-{k}" for k in range(len(PYTHON))])
def test_python_block_runs(tmp_path, k):
    proc = run([sys.executable, "-c", PYTHON[k]], tmp_path)
    assert proc.returncode == 0, f"{proc.stderr[-3000:]}\n--- the block:\n{PYTHON[k]}"
    assert "Traceback" not in proc.stderr
    words = [line.split()[0] for line in proc.stdout.splitlines() if line.split()]
    assert [w for w in words if w in STATUS_WORDS] == PRINTED_STATUS[k], proc.stdout


def test_python_blocks_are_all_checked():
    assert len(PYTHON) == len(PRINTED_STATUS) == 3


NAMES_EXIST = """
import beatguard, importlib.util, sys
missing = [n for n in sys.argv[1:] if not hasattr(beatguard, n) and not importlib.util.find_spec("beatguard." + n)]
assert not missing, missing
"""


def test_api_names_exist(tmp_path):
    # Every `from beatguard... import name` of the README, and the API names of its prose
    # (attributes of the core, or its subpackages).
    imports = [f"from {m} import {names}" for m, names in re.findall(r"^from (beatguard[\w.]*) import (.+)$", README, flags=re.M)]
    prose = set(re.findall(r"`beatguard\.(\w+)`", README)) | set(re.findall(r"`(\w+)\(", README))
    assert len(imports) >= 3 and {"BadInput", "state_status", "Workspace", "service"} <= prose, (imports, prose)
    proc = run([sys.executable, "-c", "\n".join(imports) + NAMES_EXIST, *sorted(prose)], tmp_path)
    assert proc.returncode == 0, proc.stderr


def test_every_command_is_run_or_listed():
    assert [key(a) for a in BEATGUARD if key(a) in RUN] == list(RUN)  # all of them, in README order
    assert {key(a) for a in BEATGUARD} == set(RUN) | NOT_RUN | set(OWN_ROBOT)
    assert [key(a) for a in BEATGUARD if key(a) in VIEW] == list(VIEW)


def test_own_robot_block_runs_verbatim(tmp_path):
    """The "Your own robot" block, line by line in one bash, with this interpreter's `python`
    and `beatguard` first on PATH (the block's `pip install` is the test extra's), but `serve`."""
    [block] = [b for b in blocks("sh") if "beatguard import urdf" in b]
    [install] = [b for b in blocks("sh") if "example-robot-data" in b and b.startswith("pip install")]
    assert (
        "'.[import]'" in install
        and "import" in tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    )
    lines = [line for line in block.splitlines() if line.strip() and not line.startswith("beatguard serve")]
    script = "set -e\n" + "\n".join(lines) + "\n"
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    proc = subprocess.run(["bash", "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=TIMEOUT, env=env)
    assert proc.returncode == 0, f"{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    assert "Traceback" not in proc.stderr and "collides with itself" not in proc.stderr  # the SRDF is given
    assert [key(shlex.split(line)) for line in lines if line.startswith("beatguard")] == list(OWN_ROBOT)
    assert "my-ur5: VALID" in proc.stdout and "my-ur5: APPROVED" in proc.stdout, proc.stdout
    assert load_cell(str(tmp_path / "my-cell.toml")).n_joints == 6


def test_commands_run_with_their_exit_status(tmp_path):
    beatguard = shutil.which("beatguard", path=str(Path(sys.executable).parent))
    assert beatguard, "the beatguard console script is not installed beside this interpreter"
    sr10c = load_cell("sr10c")
    states = [sr10c.home, sr10c.pose("paper-table3")]  # valid, colliding (rad)
    (tmp_path / "states.txt").write_text("".join(",".join(map(repr, q.tolist())) + "\n" for q in states))
    protocol = (ROOT / "docs" / "PROTOCOL.md").read_text()
    (tmp_path / "ros.json").write_text(
        next(b for b in re.findall(r"```json\n(.*?)```", protocol, flags=re.S) if "joint_names" in b)
    )
    for argv in (a for a in BEATGUARD if key(a) in RUN):
        proc = run([beatguard, *argv[1:]], tmp_path)
        assert proc.returncode == RUN[key(argv)], f"{key(argv)}: exit {proc.returncode}\n{proc.stderr[-2000:]}"
        assert "Traceback" not in proc.stderr, key(argv)
        if "--json" in argv:
            [json.loads(line) for line in proc.stdout.splitlines()]
    for argv in (a for a in BEATGUARD if key(a) in VIEW):
        _serves_until_interrupted([beatguard, *argv[1:]], tmp_path)
    info = json.loads(run([beatguard, "info", "dual-ur5", "--json"], tmp_path).stdout)
    assert info["cell"] == "dual-ur5" and len(info["joints"]) == 12
    assert json.loads((tmp_path / "plan.json").read_text())["status"] == "approved"
    assert (tmp_path / "pose.png").read_bytes()[:4] == b"\x89PNG"


def _serves_until_interrupted(argv: list[str], cwd: Path) -> None:
    """A `view` command as written: it prints its page's URL, serves the page, and exits 130 on
    Ctrl-C (SIGINT). Its browser is `true` (BROWSER), so that nothing is opened."""
    import signal
    import time
    import urllib.request

    out_path, err_path = cwd / "view.out", cwd / "view.err"
    env = {**os.environ, "BROWSER": "true"}
    with out_path.open("w") as out, err_path.open("w") as err:
        proc = subprocess.Popen(
            argv, cwd=cwd, stdout=out, stderr=err, env=env, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL)
        )
    try:
        end = time.monotonic() + TIMEOUT
        while not (url := re.search(r"http://127\.0\.0\.1:\d+/", out_path.read_text())):
            assert proc.poll() is None and time.monotonic() < end, f"{key(argv)}: {err_path.read_text()[-2000:]}"
            time.sleep(0.1)
        with urllib.request.urlopen(url.group(0), timeout=30) as reply:
            assert reply.status == 200 and b"<html" in reply.read().lower()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 130, err_path.read_text()[-2000:]
        assert "Traceback" not in err_path.read_text(), key(argv)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)


def test_ci_runs_the_readme_test_command():
    # The set-up commands: install + serve, then install + tests; CI makes its own venv, installs
    # the same way, lints, then runs exactly the README's test command.
    setups = [line for block in blocks("sh") for line in block.splitlines() if line.startswith("python3 -m venv")]
    assert len(setups) == 2 and setups[0].endswith("pip install . && beatguard serve"), setups
    install, test = setups[1].rsplit(" && ", 1)
    assert install == "python3 -m venv .venv && . .venv/bin/activate && pip install -e '.[test]'", install
    assert test == "python -m pytest -q", test
    ci = [line for line in (ROOT / ".ci" / "run").read_text().splitlines() if line and not line.startswith("#")]
    assert ci[-4:] == [install.replace("pip install", "pip install -q"), "ruff check .", "ruff format --check .", test], ci
