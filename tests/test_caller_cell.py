"""What was checked is what was sent: the caller's cell digest, the cell sent with a request,
and the digest every reply names (docs/PROTOCOL.md, "The caller's cell").

A service serves `a.toml`; the caller's `b.toml` has the same `[cell] name` and a wall through
the arm. Real zenoh sessions on loopback ports from the operating system, multicast scouting off; every server
is stopped in a `finally`, every wait has a deadline.
"""

from __future__ import annotations

import hashlib
import json
import threading
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
import zenoh
from beatguard import load_cell
from beatguard.service import sentcell
from beatguard.service.cli import main as cli_main
from beatguard.service.client import Client, RemoteError
from beatguard.service.handlers import handle
from beatguard.service.harness import loopback, running
from beatguard.service.sentcell import SentCells, definition_of, digest_of
from beatguard.service.server import ServiceConfig, zenoh_config
from conftest import DATA, without

pytestmark = pytest.mark.integration  # a real zenoh service on loopback

ROBOTS = Path(__file__).resolve().parents[1] / "robots"
CELL_ID = "shop"
VOLATILE = {"elapsed_us", "timing_ms", "request_id", "seed"}
WALL = """
[[obstacles]]   # a wall through the arm at home
name = "wall"
shape = "box"
xyz = [0.0, 0.0, -0.4]
size = [2.0, 2.0, 0.05]
"""
START, GOAL = [0.0] * 6, [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]


def strip(x):
    return without(x, VOLATILE)


@pytest.fixture(scope="module")
def cells(tmp_path_factory) -> dict[str, Path]:
    """a.toml (the service's), b.toml (the caller's: the same id, a wall through the arm), and
    other.toml (an id the service does not serve)."""
    folder = tmp_path_factory.mktemp("cells")
    text = (ROBOTS / "cells" / "sr10c.toml").read_text().replace('name = "sr10c"', f'name = "{CELL_ID}"')
    assert f'name = "{CELL_ID}"' in text
    (folder / "a.toml").write_text(text)
    (folder / "b.toml").write_text(text + WALL)
    (folder / "other.toml").write_text(text.replace(f'name = "{CELL_ID}"', 'name = "other"') + WALL)
    return {name: folder / f"{name}.toml" for name in ("a", "b", "other")}


@pytest.fixture(scope="module")
def endpoint() -> str:
    """The loopback endpoint of the module's service."""
    return loopback()


@pytest.fixture(scope="module")
def server(endpoint, cells):
    with running(ServiceConfig(cells=[str(cells["a"])], listen=[endpoint], instance_id="caller-cell", plan_workers=2)) as srv:
        yield srv


@pytest.fixture(scope="module")
def client(endpoint, server):
    with Client(endpoint, timeout=20.0) as c:
        end = time.monotonic() + 10.0
        while True:
            try:
                c.info(CELL_ID)
                break
            except RemoteError:
                if time.monotonic() > end:
                    raise
                time.sleep(0.02)
        yield c


def cli(capsys, *argv) -> tuple[int, str, str]:
    code = cli_main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def error_of(c: Client, op: str, body: dict, cell: str = CELL_ID) -> RemoteError:
    with pytest.raises(RemoteError) as info:
        c.request(cell, op, body)
    return info.value


# --------------------------------------------------------------------------- the scenario


def test_the_two_files_differ_locally(capsys, cells):
    assert cli(capsys, "check", cells["a"], "--pose", "home")[0] == 0
    code, out, _ = cli(capsys, "check", cells["b"], "--pose", "home")
    assert code == 1 and "COLLISION" in out and "obstacle/wall" in out
    assert digest_of(load_cell(cells["a"])) != digest_of(load_cell(cells["b"]))


@pytest.mark.parametrize("command", ["check", "plan", "approve"])
def test_remote_with_another_cell_file_is_cell_mismatch_exit_5(endpoint, capsys, server, client, cells, tmp_path, command):
    """The b.toml scenario: never a verdict, never exit 0; both digests named."""
    a, b = digest_of(load_cell(cells["a"])), digest_of(load_cell(cells["b"]))
    args = {
        "check": ["--pose", "home"],
        "plan": ["--start=" + ",".join(map(str, START)), "--goal=" + ",".join(map(str, GOAL)), "--seed", "3"],
        "approve": [tmp_path / "path.json"],
    }[command]
    (tmp_path / "path.json").write_text(json.dumps({"path": [START, GOAL]}))
    for flags in ([], ["--json"]):
        code, out, err = cli(capsys, command, cells["b"], *args, *flags, "--remote", endpoint)
        assert code == 5 and out == "", (out, err)
        assert "cell mismatch" in err and a in err and b in err and "--send-cell" in err
    # the service's own file goes through, and the reply names its digest
    code, out, _ = cli(capsys, command, cells["a"], *args, "--json", "--remote", endpoint)
    assert code == 0 and json.loads(out)["cell_digest"] == a


@pytest.mark.parametrize("command", ["check", "plan", "approve"])
def test_send_cell_gives_the_local_verdict(endpoint, capsys, server, client, cells, tmp_path, command):
    b = digest_of(load_cell(cells["b"]))
    args = {
        "check": ["--pose", "home"],
        "plan": ["--start=" + ",".join(map(str, START)), "--goal=" + ",".join(map(str, GOAL)), "--seed", "3"],
        "approve": [tmp_path / "path.json"],
    }[command]
    (tmp_path / "path.json").write_text(json.dumps({"path": [START, GOAL]}))
    local = cli(capsys, command, cells["b"], *args, "--json")
    remote = cli(capsys, command, cells["b"], *args, "--json", "--remote", endpoint, "--send-cell")
    assert remote[0] == local[0] == 1  # the wall: a collision, a rejected start, a rejected path
    assert strip(json.loads(remote[1])) == strip(json.loads(local[1]))
    assert json.loads(remote[1])["cell_digest"] == json.loads(local[1])["cell_digest"] == b
    # the text output too
    assert cli(capsys, command, cells["b"], *args, "--remote", endpoint, "--send-cell")[0] == 1


def test_send_cell_of_the_served_cell_and_of_a_cell_not_served(endpoint, capsys, server, client, cells):
    code, out, _ = cli(capsys, "check", cells["a"], "--pose", "home", "--json", "--remote", endpoint, "--send-cell")
    assert code == 0 and json.loads(out)["cell_digest"] == digest_of(load_cell(cells["a"]))
    # an id the service does not serve: exit 4 without the cell (Part 5: not 2), its verdict with it
    code, out, err = cli(capsys, "check", cells["other"], "--pose", "home", "--remote", endpoint)
    assert code == 4 and out == "" and "does not serve the cell 'other'" in err
    code, out, err = cli(capsys, "check", "other", "--pose", "home", "--remote", endpoint)
    assert code == 4 and out == "" and "unknown cell 'other'" in err
    code, out, _ = cli(capsys, "check", cells["other"], "--pose", "home", "--json", "--remote", endpoint, "--send-cell")
    assert code == 1 and json.loads(out)["cell"] == "other"


def test_send_cell_needs_remote_and_a_file(endpoint, capsys, cells):
    code, _, err = cli(capsys, "check", cells["b"], "--pose", "home", "--send-cell")
    assert code == 2 and "--send-cell: only with --remote and a cell file" in err
    code, _, err = cli(capsys, "check", "sr10c", "--pose", "home", "--send-cell", "--remote", endpoint)
    assert code == 2 and "--send-cell" in err


# --------------------------------------------------------------------------- hand-made requests


@pytest.mark.parametrize(
    "op, body",
    [
        ("check", {"pose": "home"}),  # small: answered on zenoh's callback thread
        ("check", {"states": [START] * 200}),  # large: a worker
        ("plan", {"start": START, "goal": GOAL, "seed": 3}),
        ("approve", {"path": [START, GOAL]}),
        ("info", {}),
    ],
    ids=["check-inline", "check-queued", "plan", "approve", "info"],
)
def test_a_wrong_digest_is_cell_mismatch_naming_both(client, cells, op, body):
    served = digest_of(load_cell(cells["a"]))
    wrong = hashlib.sha256(b"not the cell").hexdigest()
    exc = error_of(client, op, {**body, "cell_digest": wrong})
    assert exc.code == "cell_mismatch" and exc.field == "cell_digest"
    assert exc.digests == {"cell_digest": served, "caller_cell_digest": wrong}
    assert served in exc.message and wrong in exc.message
    reply = client.request(CELL_ID, op, {**body, "cell_digest": served})
    assert reply["cell_digest"] == served


@pytest.mark.parametrize("value", ["abc", 7, "A" * 64, "g" * 64, ["x"]])
def test_a_malformed_digest_is_bad_request(client, value):
    exc = error_of(client, "check", {"pose": "home", "cell_digest": value})
    assert exc.code == "bad_request" and exc.field == "cell_digest"


def test_the_digest_compared_is_the_base_cells_before_request_loads(client, cells):
    """Loads sent with a request change the cell; the digest compared (and named by the reply)
    is the base cell's, as `info` without loads reports it."""
    base = client.info(CELL_ID)["digest"]
    loads = [{"name": "small", "robot": "arm", "shape": "sphere", "radius": 0.05, "xyz": [0, 0, 0.07]}]
    loaded = client.request(CELL_ID, "info", {"loads": loads})
    assert loaded["cell_digest"] == base != loaded["digest"]  # `digest`: the cell with those loads
    reply = client.request(CELL_ID, "check", {"pose": "home", "loads": loads, "cell_digest": base})
    assert reply["cell_digest"] == base and reply["valid"]
    exc = error_of(client, "check", {"pose": "home", "loads": loads, "cell_digest": loaded["digest"]})
    assert exc.code == "cell_mismatch" and exc.digests["cell_digest"] == base


def _approval_id(digest: str, loads: list, t, q) -> str:
    """docs/OUTPUT.md's approval_id, recomputed."""
    h = hashlib.sha256(b"beatguard-approval-v1\n")
    h.update(digest.encode() + b"\n")
    h.update(json.dumps(loads, sort_keys=True).encode() + b"\n")
    h.update(np.ascontiguousarray(t, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(q, dtype="<f8").tobytes())
    return h.hexdigest()


def test_the_approval_id_covers_the_digest_the_reply_names(client, cells):
    definition = definition_of(cells["a"])
    definition["cell_file"] = definition["cell_file"].replace("margin = 0.01", "margin = 0.011")
    served = client.plan(CELL_ID, START, GOAL, seed=3)
    sent = client.plan(CELL_ID, START, GOAL, seed=3, cell_definition=definition)
    assert served["status"] == sent["status"] == "approved" and served["cell_digest"] != sent["cell_digest"]
    loads = [ld.as_dict("rad") for ld in load_cell(cells["a"]).loads]
    for reply in (served, sent):
        traj = reply["trajectory"]
        assert reply["approval_id"] == _approval_id(reply["cell_digest"], loads, traj["t"], traj["q"])
    # a plan's reply as it is, back to approve: its cell_digest is compared
    assert client.approve(CELL_ID, served)["approval_id"] == served["approval_id"]
    exc = error_of(client, "approve", sent)
    assert exc.code == "cell_mismatch"
    assert client.approve(CELL_ID, sent, cell_definition=definition)["approval_id"] == sent["approval_id"]


def test_no_reply_without_a_digest_changes(client, cells):
    """A request naming no digest is checked against the served cell, as before, and says which."""
    reply = client.check(CELL_ID, START)
    assert reply["cell_digest"] == digest_of(load_cell(cells["a"]))
    results = client.check(CELL_ID, states=[START, START])
    assert results["cell_digest"] == reply["cell_digest"] and len(results["results"]) == 2


def test_sent_cell_alarms_are_not_the_plants(endpoint, server, client, cells):
    """A verdict on a sent cell that is not the served one publishes no alarm."""
    seen: list[str] = []
    got = threading.Condition()

    def on_alarm(sample) -> None:
        with got:
            seen.append(json.loads(sample.payload.to_bytes()).get("request_id"))
            got.notify_all()

    colliding = load_cell(cells["a"]).pose("paper-table3").tolist()
    with zenoh.open(zenoh_config("client", [], [endpoint])) as session:
        subscriber = session.declare_subscriber(f"beatguard/{CELL_ID}/alarm", on_alarm)
        try:
            time.sleep(0.2)  # the subscription reaches the server (zenoh gives no event for it)
            sent = client.request(
                CELL_ID, "check", {"pose": "home", "request_id": "sent-wall", "cell_definition": definition_of(cells["b"])}
            )
            assert sent["valid"] is False
            served = client.request(CELL_ID, "check", {"q": colliding, "request_id": "served"})
            assert served["valid"] is False
            with got:
                assert got.wait_for(lambda: "served" in seen, timeout=5.0), seen
            assert "sent-wall" not in seen
        finally:
            subscriber.undeclare()


# --------------------------------------------------------------------------- the sent cell's form


def test_the_wire_form(cells):
    definition = definition_of(cells["b"])
    assert set(definition) == {"cell_file", "robot_files"}
    assert definition["cell_file"] == cells["b"].read_text()
    assert definition["robot_files"] == {"sr10c": (ROBOTS / "sr10c.toml").read_text()}
    planar = definition_of(DATA / "planar_cell.toml")  # a model by relative path, named twice
    assert planar["robot_files"] == {"planar.toml": (DATA / "planar.toml").read_text()}
    # compiled on the other side (no file opened), it is the same cell
    cell, digest = SentCells().get("planar-pair", json.loads(json.dumps(planar)))
    assert digest == digest_of(load_cell(DATA / "planar_cell.toml")) and cell.id == "planar-pair"


def as_data(definition: dict) -> dict:
    """The dict form of a text definition: the cell file's data (`cell`) instead of its text."""
    return {"cell": tomllib.loads(definition["cell_file"]), "robot_files": definition["robot_files"]}


def test_the_data_form_gives_the_text_forms_answers(client, cells):
    """The caller's cell sent as its file's data: the same cell as its text, the same answers
    and digest; the served cell's data is the served cell; a cell_digest is compared with it."""
    a, b = digest_of(load_cell(cells["a"])), digest_of(load_cell(cells["b"]))
    text = definition_of(cells["b"])
    data = as_data(text)
    by_text = client.request(CELL_ID, "check", {"pose": "home", "cell_definition": text})
    by_data = client.request(CELL_ID, "check", {"pose": "home", "cell_definition": data})
    assert by_text["status"] == "collision" and any("obstacle/wall" in (p["a"], p["b"]) for p in by_text["collisions"])
    assert strip(by_data) == strip(by_text) and by_data["cell_digest"] == by_text["cell_digest"] == b
    assert client.info(CELL_ID, cell_definition=data)["digest"] == b
    plain = client.request(CELL_ID, "check", {"pose": "home", "cell_definition": as_data(definition_of(cells["a"]))})
    assert plain["status"] == "valid" and plain["cell_digest"] == a
    exc = error_of(client, "check", {"pose": "home", "cell_definition": data, "cell_digest": a})
    assert exc.code == "cell_mismatch" and b in exc.message and a in exc.message


def _defn(cells, **changes) -> dict:
    definition = definition_of(cells["b"])
    definition.update(changes)
    return definition


def _data(cells, change) -> dict:
    definition = as_data(definition_of(cells["b"]))
    change(definition["cell"])
    return definition


@pytest.mark.parametrize(
    "make, field, words",
    [
        (lambda c: "text", "cell_definition", "expected an object"),
        (lambda c: {"cell_file": "x"}, "cell_definition.robot_files", "required field is missing"),
        (lambda c: _defn(c, extra=1), "cell_definition.extra", "unknown field(s) extra"),
        (lambda c: _defn(c, cell_file=3), "cell_definition.cell_file", "expected the cell file's text"),
        (lambda c: _defn(c, robot_files=[]), "cell_definition.robot_files", "expected an object"),
        (lambda c: _defn(c, robot_files={"sr10c": 5}), "cell_definition.robot_files", "expected the robot file's text"),
        (lambda c: _defn(c, cell_file="[cell\n"), "cell_definition.cell_file", "not valid TOML"),
        (
            lambda c: _defn(c, cell_file=c["b"].read_text().replace("xyz = [0.0, 0.0, 0.0]\nrpy", "xyz = [0.0]\nrpy")),
            "cell_definition.cell_file",
            "robots[0].xyz",
        ),
        (lambda c: _defn(c, robot_files={}), "cell_definition.cell_file", "'sr10c' is not among the robot files sent"),
        (lambda c: _defn(c, robot_files={"sr10c": "[robot]\nname = 1\n"}), "cell_definition.robot_files", "robot file 'sr10c'"),
        (
            lambda c: _defn(c, robot_files={**definition_of(c["b"])["robot_files"], "ur5": "x"}),
            "cell_definition.robot_files",
            "'ur5' is not a model of the cell file",
        ),
        (
            lambda c: _defn(c, cell_file=c["b"].read_text().replace(f'name = "{CELL_ID}"', 'name = "elsewhere"')),
            "cell_definition.cell_file",
            "the request is for 'shop'",
        ),
        # a model that names a file on the service's machine: looked up among the texts sent only
        (
            lambda c: _defn(c, cell_file=c["b"].read_text().replace('model = "sr10c"', f'model = "{ROBOTS / "sr10c.toml"}"')),
            "cell_definition.cell_file",
            "is not among the robot files sent",
        ),
        (lambda c: {**_defn(c), "cell": {}}, "cell_definition.cell", "exactly one of cell_file"),
        (lambda c: {"robot_files": {}}, "cell_definition.cell_file", "exactly one of cell_file"),
        (lambda c: {**_data(c, lambda d: None), "robot_files": {}}, "cell_definition.cell", "'sr10c' is not among"),
        (lambda c: _data(c, lambda d: d["obstacles"][2].update(size=[2, 0, 1])), "cell_definition.cell", "obstacles[2].size"),
        (lambda c: _data(c, lambda d: d["cell"].update(name="elsewhere")), "cell_definition.cell", "the request is for 'shop'"),
    ],
    ids=[
        "not-object",
        "missing",
        "extra",
        "text-type",
        "robots-type",
        "robot-text-type",
        "toml",
        "cell-field",
        "model-missing",
        "robot-field",
        "unused-robot",
        "other-id",
        "server-path",
        "both-forms",
        "neither-form",
        "data-model-missing",
        "data-field",
        "data-other-id",
    ],
)
def test_malformed_sent_cells_are_bad_request_naming_the_field(client, cells, make, field, words):
    exc = error_of(client, "check", {"pose": "home", "cell_definition": make(cells)})
    assert exc.code == "bad_request" and exc.field == field, exc
    assert words in exc.message, exc.message


def test_the_cache_evicts_by_count_and_by_bytes(cells):
    texts = [definition_of(cells["b"])]
    for k in range(1, 4):  # four cells, each a little different (a wall somewhat higher)
        d = definition_of(cells["b"])
        d["cell_file"] = d["cell_file"].replace("xyz = [0.0, 0.0, -0.4]", f"xyz = [0.0, 0.0, -0.4{k}]")
        texts.append(d)
    by_count = SentCells(max_cells=2, max_bytes=1 << 30)
    digests = [by_count.get(CELL_ID, d)[1] for d in texts]
    assert len(set(digests)) == 4 and by_count.compiled == 4
    assert len(by_count) == 2 and by_count.digests() == digests[2:]
    by_count.get(CELL_ID, texts[2])  # a hit: no compile, and now the most recently used
    assert by_count.compiled == 4 and by_count.digests() == [digests[3], digests[2]]
    by_count.get(CELL_ID, texts[0])  # evicted before: compiled again
    assert by_count.compiled == 5 and by_count.digests() == [digests[2], digests[0]]

    one = SentCells()
    one.get(CELL_ID, texts[0])
    size = one.bytes
    assert size > len(texts[0]["cell_file"])  # the text and the compiled tables
    by_bytes = SentCells(max_cells=100, max_bytes=int(2.5 * size))
    for d in texts:
        by_bytes.get(CELL_ID, d)
    assert len(by_bytes) == 2 and by_bytes.bytes <= by_bytes.max_bytes and by_bytes.digests() == digests[2:]
    too_small = SentCells(max_cells=100, max_bytes=size - 1)  # larger than the budget: used, not kept
    assert too_small.get(CELL_ID, texts[0])[1] == digests[0] and len(too_small) == 0 and too_small.bytes == 0
    assert sentcell.SENT.max_cells == sentcell.SENT_CELLS and sentcell.SENT.max_bytes == sentcell.SENT_CELL_BYTES


def test_handle_compares_the_digest_locally(cells):
    """The same rule without zenoh: `handle` refuses a request naming another cell's digest."""
    a = load_cell(cells["a"])
    with pytest.raises(sentcell.CellRefused) as info:
        handle(a, "check", {"pose": "home", "cell_digest": digest_of(load_cell(cells["b"]))})
    assert info.value.code == "cell_mismatch"
    assert handle(a, "check", {"pose": "home", "cell_digest": digest_of(a)})[0]["valid"]


def test_a_local_approve_of_a_plan_made_on_another_cell_rechecks_it(capsys, cells, tmp_path):
    """A plan's output names its cell's digest; `approve CELL FILE` checks FILE against CELL."""
    out = tmp_path / "plan.json"
    code, _, _ = cli(
        capsys,
        "plan",
        cells["a"],
        "--start=" + ",".join(map(str, START)),
        "--goal=" + ",".join(map(str, GOAL)),
        "--seed",
        "3",
        "--out",
        out,
    )
    assert code == 0 and json.loads(out.read_text())["cell_digest"] == digest_of(load_cell(cells["a"]))
    code, text, _ = cli(capsys, "approve", cells["b"], out, "--json")
    assert code == 1 and json.loads(text)["violation"]["b"] == "obstacle/wall"


def test_remote_q_file_names_each_line_and_each_state_its_digest(endpoint, capsys, client, cells, tmp_path):
    path = tmp_path / "states.txt"
    path.write_text("0,0,0,0,0,0\n# a comment\n0.1,0,0,0,0,0\n")
    local = cli(capsys, "check", cells["a"], "--q-file", path, "--json")
    remote = cli(capsys, "check", cells["a"], "--q-file", path, "--json", "--remote", endpoint)
    assert local[0] == remote[0] == 0
    assert [strip(json.loads(x)) for x in local[1].splitlines()] == [strip(json.loads(x)) for x in remote[1].splitlines()]
    assert {json.loads(x)["cell_digest"] for x in remote[1].splitlines()} == {digest_of(load_cell(cells["a"]))}
    code, out, _ = cli(capsys, "check", cells["a"], "--q-file", path, "--remote", endpoint)
    assert code == 0 and [line.split(": ")[0] for line in out.splitlines()] == [f"{path}:1", f"{path}:3"]
    code, out, err = cli(capsys, "check", cells["b"], "--q-file", path, "--remote", endpoint)
    assert code == 5 and out == ""


def test_the_digest_covers_what_plans_and_named_poses_read(cells, tmp_path):
    """Not the geometry only: a cell whose poses, beat or joint limits differ is another cell."""
    text = cells["a"].read_text()
    base = digest_of(load_cell(cells["a"]))
    for k, (old, new) in enumerate([("paper-table2 = [20.4", "paper-table2 = [20.5"), ("beat = 0.004", "beat = 0.005")]):
        assert old in text
        (tmp_path / f"v{k}.toml").write_text(text.replace(old, new))
        assert digest_of(load_cell(tmp_path / f"v{k}.toml")) != base
    robot = (ROBOTS / "sr10c.toml").read_text()
    assert "max_velocity = 150.0" in robot
    (tmp_path / "slower.toml").write_text(robot.replace("max_velocity = 150.0", "max_velocity = 140.0", 1))
    (tmp_path / "c.toml").write_text(text.replace('model = "sr10c"', 'model = "slower.toml"'))
    assert digest_of(load_cell(tmp_path / "c.toml")) != base
