"""--q-file: streamed in blocks through the batch kernel, its JSON lines those of the per-state check."""

import json
import os
import subprocess
import sys
import threading

import numpy as np
import pytest
from beatguard import load_cell
from beatguard.service import qfile
from beatguard.service.cli import main
from conftest import DATA

CELLS = ["dual-ur5", "sr10c", "zu3-g10", str(DATA / "planar_cell.toml")]


def _mixed_states(cell, n: int, rng) -> np.ndarray:
    """Random states within the ranges (many colliding), some outside them, and the named poses."""
    lo = np.array([j.lower for j in cell.joints])
    hi = np.array([j.upper for j in cell.joints])
    q = rng.uniform(lo, hi, (n, cell.n_joints))
    q[::7] = cell.home
    outside = rng.integers(0, cell.n_joints, n // 10)
    q[1::10, :][np.arange(len(outside)), outside] = hi[outside] + 0.3
    poses = np.array([cell.pose(name) for name, _ in cell.poses] or [cell.home])
    return np.vstack([q, poses])


def _strip(line: str) -> dict:
    data = json.loads(line)
    data.pop("elapsed_us")
    return data


@pytest.mark.integration  # slow: 1,500 command runs per cell
@pytest.mark.parametrize("cell_arg", CELLS)
def test_streamed_lines_are_the_per_state_json(capsys, tmp_path, monkeypatch, cell_arg):
    cell = load_cell(cell_arg)
    states = _mixed_states(cell, 1500, np.random.default_rng(3))
    path = tmp_path / "states.txt"
    path.write_text("# mixed\n" + "".join(", ".join(map(repr, row)) + "\n" for row in states.tolist()))
    monkeypatch.setattr(qfile, "BLOCK_BYTES", 4096)  # many blocks, lines cut across reads
    monkeypatch.setattr(qfile, "HIT_ENTRIES", 100 * len(cell.pair_names))  # many batches
    code, out, err = main(["check", cell_arg, "--q-file", str(path), "--json"]), *capsys.readouterr()
    streamed = out.splitlines()
    expected = []
    for row in states.tolist():
        assert main(["check", cell_arg, "--q=" + ",".join(map(repr, row)), "--json"]) in (0, 1)
        expected.append(capsys.readouterr()[0].strip())
    assert len(streamed) == len(expected) == len(states)
    statuses = {json.loads(line)["status"] for line in expected}
    assert statuses == {"valid", "collision", "joint_limit"}
    for got, want in zip(streamed, expected):
        assert _strip(got) == _strip(want)
        # the same text, not only the same values (key order, float repr)
        assert got.split(', "elapsed_us": ')[0] == want.split(', "elapsed_us": ')[0]
    assert code == 1 and err == ""


def test_degrees_and_text_output_match_per_state(capsys, tmp_path):
    path = tmp_path / "states.txt"
    rows = ["54 25.2 -79.2 -46.8 0.2 3.7 54 -28.2 90 5 0 26.2", "0 0 0 0 0 0 0 0 0 0 0 0", "0 -90 0 -90 0 0 0 -90 0 -90 0 0"]
    path.write_text("\r\n".join(rows) + "\r\n")
    code = main(["check", "dual-ur5", "--q-file", str(path), "--deg", "--json"])
    streamed = [_strip(line) for line in capsys.readouterr()[0].splitlines()]
    expected = []
    for row in rows:
        main(["check", "dual-ur5", "--q", row, "--deg", "--json"])
        expected.append(_strip(capsys.readouterr()[0]))
    assert streamed == expected and code == (0 if all(e["valid"] for e in expected) else 1)
    main(["check", "dual-ur5", "--q-file", str(path), "--deg"])
    text = capsys.readouterr()[0].splitlines()
    heads = [line for line in text if line.startswith(f"{path}:")]  # each verdict after its FILE:LINE
    assert [h.split()[2] for h in heads] == [e["status"].upper().replace("_", " ").split()[0] for e in expected]


def test_bad_last_line_prints_nothing(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(qfile, "BLOCK_BYTES", 256)
    path = tmp_path / "states.txt"
    path.write_text("0,0,0,0,0,0\n" * 500 + "0,0,0,0,0,0\n0,0,0,x,0,0\n")
    code, out, err = main(["check", "sr10c", "--q-file", str(path), "--json"]), *capsys.readouterr()
    assert code == 2 and out == ""
    assert f"{path}:502:7: value 4 'x' is not a number" in err


def test_unusual_numbers_and_no_final_newline(capsys, tmp_path):
    path = tmp_path / "states.txt"
    path.write_text("0,0,0,0,0,+10.e-1\n  0 ,\t0, 0,0 ,0,0  # comment\n0,0,0,0,0,0")  # 1_0e-1: refused (test_statetext)
    assert main(["check", "sr10c", "--q-file", str(path), "--json"]) in (0, 1)
    lines = capsys.readouterr()[0].splitlines()
    assert len(lines) == 3
    main(["check", "sr10c", "--q", "0,0,0,0,0,1.0", "--json"])
    assert _strip(lines[0]) == _strip(capsys.readouterr()[0])


@pytest.mark.integration
def test_q_file_from_a_pipe(tmp_path):
    """A file that cannot be read twice is copied by the validating pass."""
    fifo = tmp_path / "states.fifo"
    os.mkfifo(fifo)
    text = "0,0,0,0,0,0\n" * 3000
    writer = threading.Thread(target=lambda: fifo.write_text(text))
    writer.start()
    proc = subprocess.run(
        [sys.executable, "-m", "beatguard.service.cli", "check", "sr10c", "--q-file", str(fifo), "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    writer.join(timeout=60)
    assert proc.stderr == ""
    assert len(proc.stdout.splitlines()) == 3000


@pytest.mark.integration
def test_memory_stays_bounded(tmp_path):
    """200,000 states: the whole file is never held (the per-state path needed ~600 MB for this)."""
    rng = np.random.default_rng(5)
    cell = load_cell("dual-ur5")
    lo = np.array([j.lower for j in cell.joints])
    hi = np.array([j.upper for j in cell.joints])
    path = tmp_path / "many.txt"
    with open(path, "w") as f:
        for _ in range(20):
            q = rng.uniform(lo, hi, (10_000, cell.n_joints))
            f.write("".join(",".join(f"{v:.3f}" for v in row) + "\n" for row in q.tolist()))
    script = (
        "import resource, subprocess, sys\n"
        f"proc = subprocess.run([sys.executable, '-m', 'beatguard.service.cli', 'check', 'dual-ur5', '--q-file', {str(path)!r},"
        " '--json'], stdout=subprocess.DEVNULL)\n"
        "print(proc.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    code, peak_kb = map(int, proc.stdout.split())
    assert code == 1
    assert peak_kb < 300_000, f"peak RSS {peak_kb} KB"


def test_kernel_json_is_json_dumps_of_the_state_objects():
    """The compiled lines equal the Python objects' json.dumps (the path of a line with a number
    that the compiled repr leaves to Python), and their floats are Python's repr."""
    cell = load_cell("dual-ur5")
    reporter = qfile.BatchReporter(cell)
    states = _mixed_states(cell, 3000, np.random.default_rng(9))
    for report in reporter.reports(states):
        lines = bytes(reporter.json_bytes(report)).decode().splitlines()
        assert lines == [json.dumps(reporter.state_dict(report, k)) for k in range(len(report.states))]


def test_compiled_repr_is_python_repr():
    from beatguard.service.qfile_kernels import write_repr
    from numba import njit

    @njit
    def write_all(xs, out, at):
        pos = 0
        for k in range(xs.shape[0]):
            end = write_repr(xs[k], out, pos)
            at[k + 1] = pos if end < 0 else end
            pos = max(pos, end)

    rng = np.random.default_rng(2)
    wide = 10 ** rng.uniform(-8, 17, 100_000) * rng.choice([-1, 1], 100_000)
    short = [round(v, 3) for v in rng.uniform(-5, 5, 10_000).tolist()]
    xs = np.concatenate([rng.uniform(-0.05, 0.05, 100_000), wide, short, [0.0, -0.0, 1e-4, 1e-5, 0.1, 1e15, 0.5, 5e-7]])
    out = np.empty(len(xs) * 25, dtype=np.uint8)
    at = np.zeros(len(xs) + 1, dtype=np.int64)
    write_all(xs, out, at)
    text = out.tobytes()
    written = 0
    for k, x in enumerate(xs.tolist()):
        if at[k + 1] > at[k]:
            assert text[at[k] : at[k + 1]].decode() == repr(x)
            written += 1
    assert written > 0.9 * len(xs)  # left to Python: |x| outside [1e-6, 2**52), powers of two, ties


# --------------------------------------------------------------------------- long lines, bounded memory


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_a_line_longer_than_the_limit_is_refused_naming_it(capsys, tmp_path):
    limit = qfile.MAX_LINE_BYTES
    path = tmp_path / "long.txt"
    ok = "0,0,0,0,0,0  # " + "x" * (limit - 15) + "\n"  # exactly the limit, its '\n' aside
    assert len(ok) == limit + 1
    path.write_text("0,0,0,0,0,0\n" + ok + "0," * (limit // 2 + 1) + "\n")  # inside one block
    code, out, err = run(capsys, "check", "sr10c", "--q-file", str(path), "--json")
    assert code == 2 and out == "" and f"{path}:3: line longer than {limit} bytes" in err
    path.write_text("0,0,0,0,0,0\n" * 3 + "1" * (3 * qfile.BLOCK_BYTES))  # across blocks, no '\n' at the end
    code, out, err = run(capsys, "check", "sr10c", "--q-file", str(path), "--json")
    assert code == 2 and out == "" and f"{path}:4: line longer than {limit} bytes" in err


_PEAK = """
import resource, subprocess, sys
size = int(sys.argv[1])
cmd = [sys.executable, "-m", "beatguard.service.cli", "check", "sr10c", "--q-file", "/dev/stdin", "--json"]
proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
chunk = b"1" * (1 << 20)
try:  # one line of `size` bytes, written as the reader takes it: it never exists whole
    proc.stdin.write(b"0,0,0,0,0,0\\n")
    for _ in range(size >> 20):
        proc.stdin.write(chunk)
    proc.stdin.write(b"\\n")
    proc.stdin.close()
except BrokenPipeError:
    pass
out, err = proc.communicate(timeout=300)
print(proc.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, err.decode().strip().splitlines()[-1])
"""


@pytest.mark.integration
@pytest.mark.parametrize("size", [20 << 20, 1 << 30])
def test_one_huge_line_is_refused_in_bounded_memory(size):
    """The defect: a 20 MB line took 1.6 GB before it was refused (a 1 GB line ended the
    process). Now it is refused once MAX_LINE_BYTES are read: peak RSS that of any check
    (~170 MB with numba loaded), within 300 MB, for a 20 MB and a 1 GB line from a pipe."""
    proc = subprocess.run(
        [sys.executable, "-c", _PEAK, str(size)], capture_output=True, text=True, timeout=600, cwd=os.path.dirname(__file__)
    )
    code, peak_kb, message = proc.stdout.split(" ", 2)
    assert int(code) == 2 and f"/dev/stdin:2: line longer than {qfile.MAX_LINE_BYTES} bytes" in message, proc.stdout
    assert int(peak_kb) < 300 * 1024, f"peak RSS {int(peak_kb) / 1024:.0f} MB"
