"""Docs and behaviour agree: the exit statuses listed in README.md, docs/OUTPUT.md and `--help`,
each status the docs add a test for, the reply fields of docs/OUTPUT.md's examples, and what
docs/OUTPUT.md says of `--q-file` (`elapsed_us` the batch mean; each text verdict after its line)."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from beatguard.service import cli
from beatguard.service.cli import main

ROOT = Path(__file__).resolve().parents[1]
OUTPUT = (ROOT / "docs" / "OUTPUT.md").read_text()
README = (ROOT / "README.md").read_text()
STATUSES = {0, 1, 2, 3, 4, 5, 130, 141}


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_every_list_of_exit_statuses_is_the_same():
    readme = re.search(r"Exit status: (.*?)\. The JSON", README, flags=re.S).group(1)
    readme_codes = {int(c) for c in re.findall(r"(?:^|,\s)(\d+) ", readme)}
    output = OUTPUT.split("Exit status (every command", 1)[1].split("\n\n", 2)[1]
    output_codes = {int(c) for c in re.findall(r"^- (\d+):", output, flags=re.M)}
    help_codes = {int(c) for c in re.findall(r"^\s+(\d+)\s", cli.EXIT_STATUS_HELP, flags=re.M)}
    doc_codes = {int(c) for c in re.findall(r"^- (\d+):", cli.__doc__, flags=re.M)}
    assert readme_codes == output_codes == help_codes == doc_codes == STATUSES
    assert {
        cli.EXIT_VALID,
        cli.EXIT_INVALID,
        cli.EXIT_BAD_INPUT,
        cli.EXIT_INTERNAL,
        cli.EXIT_NO_SERVICE,
        cli.EXIT_CELL_MISMATCH,
        cli.EXIT_INTERRUPTED,
    } == STATUSES - {141}


@pytest.mark.integration
def test_interrupted_is_130(tmp_path):
    """Ctrl-C during a command: 130 (the README's table), never a verdict."""
    reader, writer = os.pipe()
    # Ctrl-C's default action in the command, even when this test runs with SIGINT ignored (a
    # background job of a non-interactive shell, `nohup ... &`): Python keeps an ignored SIGINT.
    proc = subprocess.Popen(
        [sys.executable, "-m", "beatguard.service.cli", "check", "sr10c", "--q-file", "/dev/stdin"],
        stdin=reader,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        cwd=tmp_path,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    os.close(reader)
    try:
        # Wait (bounded) until the process has opened the pipe as the --q-file (an fd beyond 0-2
        # on the same pipe): it is then blocked reading it, with Python's SIGINT handler in place.
        pipe = os.readlink(f"/proc/{proc.pid}/fd/0")
        end = time.monotonic() + 600.0  # a loaded 2-core machine may take minutes to load the kernels first
        while not any(fd not in ("0", "1", "2") and _link(proc.pid, fd) == pipe for fd in _fds(proc.pid)):
            assert proc.poll() is None and time.monotonic() < end, proc.communicate()
            time.sleep(0.02)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=600.0)  # loading (or compiling) kernels on a loaded 2-core machine defers the signal
        assert proc.returncode == 130 and out == b""
    finally:
        os.close(writer)
        if proc.poll() is None:
            proc.kill()
            proc.wait(10.0)


def _fds(pid: int) -> list[str]:
    try:
        return os.listdir(f"/proc/{pid}/fd")
    except FileNotFoundError:
        return []


def _link(pid: int, fd: str) -> str | None:
    try:
        return os.readlink(f"/proc/{pid}/fd/{fd}")
    except OSError:
        return None


def _documented_keys(heading: str) -> set[str]:
    """The top-level keys of the first ```json block after `heading` in docs/OUTPUT.md."""
    block = OUTPUT.split(heading, 1)[1].split("```json\n", 1)[1].split("```", 1)[0]
    keys, depth, text = set(), 0, re.sub(r'"(?:[^"\\]|\\.)*"\s*:', lambda m: "\0" + m.group(0), block)
    for k, ch in enumerate(text):
        if ch in "{[":
            depth += 1
        elif ch in "}]":
            depth -= 1
        elif ch == "\0" and depth == 1:
            keys.add(re.match(r'"([^"]*)"', text[k + 1 :]).group(1))
    return keys


def test_check_fields_are_the_documented_ones(capsys):
    code, out, _ = run(capsys, "check", "dual-ur5", "--pose", "paper-table3", "--json")
    assert code == 1 and set(json.loads(out)) == _documented_keys("## `beatguard check CELL")
    code, out, _ = run(capsys, "check", "dual-ur5", "--pose", "paper-table3", "--json", "--explain")
    assert set(json.loads(out)) == _documented_keys("## `beatguard check CELL") | {"shapes", "pairs"}


def test_info_fields_are_the_documented_ones(capsys):
    code, out, _ = run(capsys, "info", "dual-ur5", "--json")
    data = json.loads(out)
    assert code == 0 and set(data) == _documented_keys("## `beatguard info CELL --json`")
    assert data["digest"] == data["cell_digest"]  # without --loads
    loads = '[{"name":"ball","robot":"left","shape":"sphere","radius":0.04,"xyz":[0,0,0.07]}]'
    loaded = json.loads(run(capsys, "info", "dual-ur5", "--json", "--loads", loads)[1])
    assert loaded["cell_digest"] == data["cell_digest"] != loaded["digest"]


def test_plan_and_approve_fields_are_the_documented_ones(capsys, tmp_path):
    documented = _documented_keys("## `beatguard plan CELL")
    out = tmp_path / "plan.json"
    code, text, _ = run(
        capsys, "plan", "sr10c", "--start=0,0,0,0,0,0", "--goal=0.1,0,0,0,0,0", "--seed", "3", "--json", "--out", out
    )
    assert code == 0 and set(json.loads(text)) == documented
    code, text, _ = run(capsys, "approve", "sr10c", out, "--json")
    assert code == 0 and set(json.loads(text)) == documented - {"checks"}  # approve: no planner, no `checks`
    # rejected: `violation` too (documented "rejected only")
    code, text, _ = run(capsys, "plan", "sr10c", "--deg", "--start=10.2,-134,30,10.2,96,-21.8", "--goal=0,0,0,0,0,0", "--json")
    data = json.loads(text)
    assert code == 1 and data["status"] == "rejected" and set(data) - documented == {"violation"}


def test_q_file_text_names_each_line_and_elapsed_is_the_batch_mean(capsys, tmp_path):
    path = tmp_path / "states.txt"
    path.write_text("# two states\n0,0,0,0,0,0\n\n10.2,-134,30,10.2,96,-21.8  # the carton hits the arm\n")
    code, out, _ = run(capsys, "check", "sr10c", "--deg", "--q-file", path)
    heads = [line for line in out.splitlines() if not line.startswith(" ")]
    assert code == 1 and [h.split(": ")[0] for h in heads] == [f"{path}:2", f"{path}:4"]
    assert heads[0].split(": ", 1)[1].startswith("sr10c: VALID") and "COLLISION" in heads[1]
    code, out, _ = run(capsys, "check", "sr10c", "--deg", "--q-file", path, "--json")
    lines = [json.loads(line) for line in out.splitlines()]
    assert code == 1 and len(lines) == 2 and [d["valid"] for d in lines] == [True, False]
    assert lines[0]["elapsed_us"] == lines[1]["elapsed_us"] > 0  # one batch: its mean, for each state
    assert "**batch mean**" in OUTPUT


def test_protocol_worked_spline_example_is_answered_as_documented(capsys, tmp_path):
    """docs/PROTOCOL.md's ROS JointTrajectory example, sent as it is written: approved, certified
    as the cubic spline, beat samples in the cell's joint order with the right arm fixed, and
    the documented trajectory fields."""
    protocol = (ROOT / "docs" / "PROTOCOL.md").read_text()
    example = next(block for block in re.findall(r"```json\n(.*?)```", protocol, flags=re.S) if "joint_names" in block)
    path = tmp_path / "spline.json"
    path.write_text(example)
    code, text, _ = run(capsys, "approve", "dual-ur5", path, "--json")
    data = json.loads(text)
    assert code == 0 and data["status"] == "approved", data["reason"]
    assert data["trajectory"]["interpolation"] == "cubic"
    q = data["trajectory"]["q"]
    assert [round(v, 12) for v in q[-1][:6]] == [0.4, -0.2, 0.2, 0, 0, 0] and all(row[6:] == [0.0] * 6 for row in q)
    assert set(data["trajectory"]) == {"beat", "duration", "t", "q", "qd", "qdd", "interpolation"}


def test_the_protocol_s_error_codes_are_the_service_s():
    """docs/PROTOCOL.md's "Error codes" are exactly the codes the service sends (`ErrorCode`),
    and every code the server, client and command line name is a member of that one enum."""
    from beatguard.service.codes import SERVICE_CODES, ErrorCode

    protocol = (ROOT / "docs" / "PROTOCOL.md").read_text()
    paragraph = protocol[protocol.index("Error codes:") : protocol.index("None of them is ever a verdict")]
    assert set(re.findall(r"`([a-z_]+)`", paragraph)) - {"field", "cell_digest", "caller_cell_digest", "retry_after_s"} == set(
        SERVICE_CODES
    )
    service = ROOT / "service"
    files = [service / f for f in ("server.py", "client.py", "sentcell.py")] + sorted((service / "cli").glob("*.py"))
    files += sorted((ROOT / "bench").glob("*.py"))
    sources = "".join(f.read_text() for f in files)
    named = set(re.findall(r"ErrorCode\.([A-Z_]+)", sources))
    assert named <= set(ErrorCode.__members__) and len(named) >= 12
    literal = re.findall(r'(?:_Refusal|CellRefused|RemoteError|_reply_error\(query,)\(?\s*"([a-z_]+)"', sources)
    literal += re.findall(r'\b(?:code|status)\s*[!=]=\s*"(' + "|".join(SERVICE_CODES) + ')"', sources)
    assert literal == [], literal  # no code as a bare string
