"""A local check loads only what it needs; a cut-off output never exits 0 unless all was valid."""

import json
import subprocess
import sys

import pytest
from beatguard import load_cell

pytestmark = pytest.mark.integration  # starts fresh interpreters


def test_local_check_imports_no_service_or_planning_libraries():
    script = (
        "import json, sys\n"
        "from beatguard.service.cli import main\n"
        "code = main(['check', 'dual-ur5', '--pose', 'home', '--json'])\n"
        "print(json.dumps([code, sorted(sys.modules)]))\n"
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    code, modules = json.loads(proc.stdout.splitlines()[-1])
    assert code == 0
    for name in ("zenoh", "ruckig", "ompl", "beatguard.service.server", "beatguard.planning"):
        assert name not in modules, f"{name} imported by a local check"


def _cut_off(argv: list[str]) -> tuple[int, str]:
    """Run the CLI with its output read through a pipe that the reader closes after 100 bytes."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "beatguard.service.cli", *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    head = proc.stdout.read(100)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    code = proc.wait(timeout=300)
    assert len(head) == 100
    return code, err


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    import numpy as np

    cell = load_cell("dual-ur5")
    rng = np.random.default_rng(11)
    lo = np.array([j.lower for j in cell.joints])
    hi = np.array([j.upper for j in cell.joints])
    root = tmp_path_factory.mktemp("cut")
    colliding = root / "many.txt"
    colliding.write_text("".join(",".join(map(repr, row)) + "\n" for row in rng.uniform(lo, hi, (20_000, 12)).tolist()))
    valid = root / "valid.txt"
    valid.write_text((",".join(map(repr, cell.home.tolist())) + "\n") * 20_000)
    return colliding, valid


@pytest.mark.parametrize("json_out", [True, False], ids=["json", "text"])
def test_cut_off_output_with_collisions_exits_1(files, json_out):
    code, err = _cut_off(["check", "dual-ur5", "--q-file", str(files[0])] + (["--json"] if json_out else []))
    assert code == 1
    assert "Traceback" not in err and "Exception ignored" not in err and err == ""


def test_cut_off_output_of_valid_states_exits_141(files):
    code, err = _cut_off(["check", "dual-ur5", "--q-file", str(files[1]), "--json"])
    assert code == 141
    assert err == ""


def test_cut_off_explained_states_exits_141(files):
    code, err = _cut_off(["check", "dual-ur5", "--q-file", str(files[1]), "--json", "--explain"])
    assert code == 141 and err == ""


def test_cut_off_approvals_exit_141(tmp_path):
    """Several approved files whose output (~200 KB each) is cut off after the first 100 bytes."""
    from conftest import DATA

    path = tmp_path / "path.json"
    path.write_text(
        json.dumps({"units": "deg", "path": [[90, 0, 0, -90, 0, 0], [60, 10, 0, -60, -10, 0]] * 2 + [[90, 0, 0, -90, 0, 0]]})
    )
    code, err = _cut_off(["approve", str(DATA / "planar_cell.toml"), str(path), str(path), str(path), "--json"])
    assert code == 141 and err == ""
