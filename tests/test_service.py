"""The zenoh service end to end: real sessions on loopback, real servers (in-process and as
`python -m beatguard.service.cli serve` subprocesses, started outside the checkout).

Ports from the operating system (`harness.free_port`, loopback only), multicast scouting off. Every server started here is
stopped in a `finally` (subprocesses: SIGTERM, then SIGKILL); every wait has a deadline.
"""

from __future__ import annotations

import json
import math
import random
import signal
import threading
import time
import uuid
from importlib import resources

import numpy as np
import pytest
import zenoh
from beatguard import load_cell
from beatguard.service.cli import main as cli_main
from beatguard.service.client import Client, RemoteError
from beatguard.service.contract import schemas
from beatguard.service.handlers import handle
from beatguard.service.harness import ServerProcess, answers_info, free_ports, loopback, running, wait_until
from beatguard.service.server import MAX_PAYLOAD, Server, ServiceConfig, zenoh_config
from conftest import without
from jsonschema import Draft202012Validator

pytestmark = pytest.mark.integration  # real zenoh services, in-process and as subprocesses

CELL = "dual-ur5"
VOLATILE = {"elapsed_us", "timing_ms", "request_id"}

PROBLEMS = json.loads((resources.files("beatguard.bench") / "problems.json").read_text())["cells"][CELL]
EASY = PROBLEMS[1]  # solved in ~10 ms
DETOUR = next(p for p in PROBLEMS if p["detour"])  # its straight line is rejected
HOME = [0.0] * 12
# A colliding state (the paper's Table 3 angles; in dual-ur5 the right forearm meets its box).
TABLE2 = np.radians([90.0, 25.2, 97.2, 87.5, 0.0, 14.4, -57.4, 151.0, 28.0, 0.0, -64.8, 25.0]).tolist()


def strip(x):
    """The reply without timing fields and request_id, at every depth."""
    return without(x, VOLATILE)


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def cell():
    return load_cell(CELL)


@pytest.fixture(scope="module")
def main_endpoint() -> str:
    """The endpoint of the module's in-process server."""
    return loopback()


@pytest.fixture(scope="module")
def server(main_endpoint):
    with running(ServiceConfig(cells=[CELL], listen=[main_endpoint], instance_id="main")) as srv:
        yield srv


@pytest.fixture(scope="module")
def client(server, main_endpoint):
    with Client(main_endpoint, timeout=10.0) as c:
        wait_until(lambda: _answers(c), 10.0, "the in-process server")
        yield c


def _answers(c: Client) -> bool:
    return answers_info(c, CELL)


def local(cell, op: str, body: dict) -> dict:
    reply, _ = handle(cell, op, json.loads(json.dumps(body)))
    return json.loads(json.dumps(reply))


@pytest.fixture
def spawn(tmp_path):
    """Start server subprocesses; all of them are stopped (kill -9 as the fallback) at teardown."""
    started: list[ServerProcess] = []

    def start(**kwargs) -> ServerProcess:
        proc = ServerProcess(log_dir=tmp_path, cell=CELL, **kwargs)
        started.append(proc)
        proc.wait_ready()
        return proc

    try:
        yield start
    finally:
        for proc in started:
            proc.stop()


_VALIDATORS = {(op, part): Draft202012Validator(schema) for op, parts in schemas().items() for part, schema in parts.items()}


def conforms(key: str, body: dict, part: str) -> dict:
    """`body`, a reply of the service on `key`, after checking it against `beatguard schema`'s
    `part` ("reply" or "error") of the key's operation (a key of no operation: as it is)."""
    op = key.rsplit("/", 1)[-1]
    if (op, part) in _VALIDATORS:
        _VALIDATORS[op, part].validate(body)
    return body


def raw_get(c: Client, key: str, payload: bytes | str, timeout: float = 10.0) -> list:
    return list(c.session.get(key, payload=payload, encoding="application/json", timeout=timeout))


def one_reply(c: Client, key: str, payload: bytes | str, timeout: float = 10.0) -> tuple[dict | None, dict | None]:
    """(ok, err) of the single reply a query must get."""
    replies = raw_get(c, key, payload, timeout)
    assert len(replies) == 1, f"{len(replies)} replies for {key} {payload[:80]!r}"
    reply = replies[0]
    if reply.ok is not None:
        return conforms(key, json.loads(reply.ok.payload.to_bytes()), "reply"), None
    text = reply.err.payload.to_bytes()
    try:
        return None, conforms(key, json.loads(text), "error")
    except json.JSONDecodeError:
        raise AssertionError(f"transport-level error for {key}: {text[:200]!r}") from None


# --------------------------------------------------------------------------- 1. round trips


STATES = [HOME, TABLE2, EASY["start"], EASY["goal"], DETOUR["start"]]


@pytest.mark.parametrize(
    "body",
    [
        {"q": HOME},
        {"q": TABLE2},
        {"q": EASY["goal"]},
        {"q": [10.0] + HOME[1:]},  # valid, collision, valid, joint limit
        {"states": STATES},
        {"pose": "home"},
        {"pose": "paper-table2"},
        {"pose": "paper-table3"},
        {"q": TABLE2, "explain": True},
        {"states": STATES[:2], "explain": True},
        {"q": np.degrees(TABLE2).tolist(), "units": "deg"},
        {"q": HOME, "loads": []},
    ],
    ids=lambda b: "-".join(f"{k}" for k in b),
)
def test_check_round_trip_matches_local(client, cell, body):
    remote = conforms("check", client.request(CELL, "check", body), "reply")
    assert isinstance(remote.pop("request_id"), str)
    assert strip(remote) == strip(local(cell, "check", body))


def test_small_and_large_checks_take_both_server_paths_alike(client, cell):
    """A check of at most INLINE_PAYLOAD bytes is answered on zenoh's callback thread, a larger
    one by a worker: the same verdicts either way."""
    from beatguard.service.server import INLINE_PAYLOAD

    many = STATES * 8
    assert len(json.dumps({"q": HOME})) < INLINE_PAYLOAD < len(json.dumps({"states": many}))
    reply = client.request(CELL, "check", {"states": many})
    batch = [{**r, "cell_digest": reply["cell_digest"]} for r in reply["results"]]  # named once, beside results
    singles = [client.request(CELL, "check", {"q": q}) for q in many]
    assert [strip(r) for r in batch] == [strip(r) for r in singles]


def test_info_round_trip_matches_local(client, cell):
    assert strip(conforms("info", client.info(CELL), "reply")) == strip(local(cell, "info", {}))


@pytest.mark.parametrize("problem", [EASY, DETOUR], ids=["direct", "detour"])
def test_plan_and_approve_round_trip_match_local(client, cell, problem):
    body = {"start": problem["start"], "goal": problem["goal"], "seed": 11, "time_limit": 5.0}
    remote = conforms("plan", client.plan(CELL, **body), "reply")
    mine = local(cell, "plan", body)
    assert remote["status"] == mine["status"] == "approved"
    assert remote["approval_id"] == mine["approval_id"] and remote["path"] == mine["path"]
    assert strip(remote) == strip(mine)
    # The path back through approve (timed again), and the plan's reply as it is (its trajectory).
    for approve_body in ({"path": remote["path"]}, remote, {"trajectory": remote["trajectory"]}):
        got = conforms("approve", client.approve(CELL, approve_body), "reply")
        assert strip(got) == strip(local(cell, "approve", approve_body))
        assert got["status"] == "approved"
    assert client.approve(CELL, remote)["approval_id"] == remote["approval_id"]


def test_rejected_approve_round_trip(client, cell):
    body = {"path": [DETOUR["start"], DETOUR["goal"]]}
    remote = conforms("approve", client.approve(CELL, body), "reply")
    assert remote["status"] == "rejected" and remote["approval_id"] is None
    assert strip(remote) == strip(local(cell, "approve", body))


def _cli(capsys, argv: list[str]) -> tuple[int, list, str]:
    code = cli_main(argv)
    out, err = capsys.readouterr()
    lines = [strip(json.loads(line)) for line in out.splitlines() if line.strip()]
    return code, lines, err


@pytest.mark.parametrize(
    "args",
    [
        ["check", CELL, "--q", ",".join(map(str, HOME))],
        ["check", CELL, "--q", ",".join(map(str, TABLE2)), "--explain"],
        ["check", CELL, "--pose", "paper-table3"],
        ["check", CELL, "--q", "54 25.2 -79.2 -46.8 0.2 3.7 54 -28.2 90 5 0 26.2", "--deg"],
        ["check", CELL, "--q", "0,0,0"],  # bad input: exit 2, the same message
        ["check", CELL, "--pose", "nowhere"],
        ["check", CELL, "--q", ",".join(map(str, HOME)), "--loads", "[]"],
        ["info", CELL],
        [
            "plan",
            CELL,
            "--start=" + ",".join(map(str, EASY["start"])),
            "--goal=" + ",".join(map(str, EASY["goal"])),
            "--seed",
            "5",
        ],
    ],
    ids=["valid", "collision-explain", "pose", "deg", "bad-count", "bad-pose", "loads", "info", "plan"],
)
def test_cli_remote_matches_local(main_endpoint, server, capsys, args):
    local_code, local_out, local_err = _cli(capsys, [*args, "--json"])
    remote_code, remote_out, remote_err = _cli(capsys, [*args, "--json", "--remote", main_endpoint])
    assert remote_code == local_code
    assert remote_out == local_out
    assert remote_err == local_err
    if local_code == 2:
        assert remote_err.startswith("beatguard: error:")


def test_cli_remote_q_file(main_endpoint, server, capsys, tmp_path):
    qfile = tmp_path / "states.txt"
    qfile.write_text("# three states\n" + "\n".join(",".join(map(str, s)) for s in STATES[:3]) + "\n")
    local_result = _cli(capsys, ["check", CELL, "--q-file", str(qfile), "--json"])
    remote_result = _cli(capsys, ["check", CELL, "--q-file", str(qfile), "--json", "--remote", main_endpoint])
    assert remote_result == local_result
    assert local_result[0] == 1 and len(local_result[1]) == 3  # the second state collides
    qfile.write_text("0,0,0,0,0,0,0,0,0,0,0,0\n0,0\n")
    local_result = _cli(capsys, ["check", CELL, "--q-file", str(qfile), "--json"])
    remote_result = _cli(capsys, ["check", CELL, "--q-file", str(qfile), "--json", "--remote", main_endpoint])
    assert remote_result == local_result and local_result[0] == 2 and f"{qfile}:2" in local_result[2]


def test_cli_remote_without_server_is_exit_4(capsys):
    nowhere = loopback()  # nothing listens there
    code = cli_main(["check", CELL, "--q", ",".join(map(str, HOME)), "--json", "--remote", nowhere])
    out, err = capsys.readouterr()
    assert code == 4 and out == "" and f"no beatguard service answered at {nowhere}" in err


# --------------------------------------------------------------------------- 2. bad input

_Q = ",".join(["0"] * 12)
_PLAN = {"start": EASY["start"], "goal": EASY["goal"]}
BAD = [
    # (op, payload (dict, or raw bytes/str), code, field)
    ("check", b'{"q": [0, 0,', "bad_request", "payload"),
    ("check", b"\xff\xfe\x00garbage", "bad_request", "payload"),
    ("check", "{'q': [0]}", "bad_request", "payload"),
    ("check", "[" * 100_000, "bad_request", "payload"),
    ("check", b"[1, 2, 3]", "bad_request", "request"),
    ("check", b'"q"', "bad_request", "request"),
    ("check", {}, "bad_request", "q"),
    ("check", {"q": HOME, "pose": "home"}, "bad_request", "q"),
    ("check", {"q": "zero"}, "bad_request", "q"),
    ("check", {"q": [0.0] * 11}, "bad_request", "q"),
    ("check", {"q": [0.0] * 13}, "bad_request", "q"),
    ("check", {"q": [0.0] * 11 + ["1"]}, "bad_request", "q"),
    ("check", {"q": [0.0] * 11 + [True]}, "bad_request", "q"),
    ("check", {"q": [0.0] * 11 + [None]}, "bad_request", "q"),
    ("check", f'{{"q": [NaN,{_Q[2:]}]}}', "bad_request", "q"),
    ("check", f'{{"q": [Infinity,{_Q[2:]}]}}', "bad_request", "q"),
    ("check", f'{{"q": [-Infinity,{_Q[2:]}]}}', "bad_request", "q"),
    ("check", f'{{"q": [1e999,{_Q[2:]}]}}', "bad_request", "q"),
    ("check", f'{{"q": [{"9" * 400},{_Q[2:]}]}}', "bad_request", "q"),
    ("check", f'{{"q": [{"9" * 5000},{_Q[2:]}]}}', "bad_request", "q"),
    ("check", {"states": [HOME, [0.0] * 11]}, "bad_request", "states[1]"),
    ("check", {"states": []}, "bad_request", "states"),
    ("check", {"states": HOME}, "bad_request", "states[0]"),
    ("check", {"pose": "nowhere"}, "bad_request", "pose"),
    ("check", {"pose": 3}, "bad_request", "pose"),
    ("check", {"q": HOME, "explain": "yes"}, "bad_request", "explain"),
    ("check", {"q": HOME, "units": "grad"}, "bad_request", "units"),
    ("check", {"q": HOME, "bogus": 1}, "bad_request", "bogus"),
    ("check", {"q": HOME, "request_id": 7}, "bad_request", "request_id"),
    ("check", {"q": HOME, "request_id": "x" * 201}, "bad_request", "request_id"),
    ("check", {"q": HOME, "loads": "heavy"}, "bad_request", "loads"),
    ("check", {"states": [HOME] * 1001, "explain": True}, "bad_request", "explain"),  # a reply of ~13 MB
    ("plan", {"start": HOME}, "bad_request", "goal"),
    ("plan", {"goal": HOME}, "bad_request", "start"),
    ("plan", {**_PLAN, "start": HOME[:6]}, "bad_request", "start"),
    ("plan", {**_PLAN, "planner": "Dijkstra"}, "bad_request", "planner"),
    ("plan", {**_PLAN, "planner": 5}, "bad_request", "planner"),
    ("plan", {**_PLAN, "time_limit": 1e9}, "bad_request", "time_limit"),
    ("plan", {**_PLAN, "time_limit": -1}, "bad_request", "time_limit"),
    ("plan", {**_PLAN, "time_limit": 0}, "bad_request", "time_limit"),
    ("plan", {**_PLAN, "time_limit": 61}, "bad_request", "time_limit"),
    ("plan", {**_PLAN, "time_limit": "1"}, "bad_request", "time_limit"),
    ("plan", {**_PLAN, "time_limit": True}, "bad_request", "time_limit"),
    ("plan", json.dumps(_PLAN)[:-1] + ', "time_limit": NaN}', "bad_request", "time_limit"),
    ("plan", json.dumps(_PLAN)[:-1] + f', "time_limit": {"1" * 400}}}', "bad_request", "time_limit"),
    ("plan", {**_PLAN, "beat": -0.004}, "bad_request", "beat"),
    ("plan", {**_PLAN, "beat": 0}, "bad_request", "beat"),
    ("plan", {**_PLAN, "beat": 5}, "bad_request", "beat"),
    ("plan", {**_PLAN, "beat": 10**300}, "bad_request", "beat"),
    ("plan", {**_PLAN, "beat": 1e-300}, "bad_request", "beat"),  # 10^300 samples
    ("plan", {**_PLAN, "beat": 1e-7}, "bad_request", "beat"),  # 10^7 samples: memory
    ("plan", {**_PLAN, "speed_scale": 1e-300}, "bad_request", "speed_scale"),  # limits underflow in ruckig
    ("plan", {**_PLAN, "speed_scale": 1e-5}, "bad_request", "beat"),  # a 33 h trajectory
    ("plan", {**_PLAN, "time_limit": 10**300}, "bad_request", "time_limit"),
    ("plan", {**_PLAN, "speed_scale": 0}, "bad_request", "speed_scale"),
    ("plan", {**_PLAN, "speed_scale": 2}, "bad_request", "speed_scale"),
    ("plan", {**_PLAN, "seed": -1}, "bad_request", "seed"),
    ("plan", {**_PLAN, "seed": 1.5}, "bad_request", "seed"),
    ("plan", {**_PLAN, "seed": 2**40}, "bad_request", "seed"),
    ("plan", {**_PLAN, "goals": HOME}, "bad_request", "goals"),
    ("approve", {}, "bad_request", "path"),
    ("approve", {"path": [HOME]}, "bad_request", "path"),
    ("approve", {"path": [HOME, HOME[:3]]}, "bad_request", "path[1]"),
    ("approve", {"trajectory": {"q": [HOME, HOME]}}, "bad_request", "trajectory.t"),
    ("approve", {"trajectory": {"t": [0.0, 0.0], "q": [HOME, HOME]}}, "bad_request", "trajectory.t"),
    ("approve", {"trajectory": {"t": [0.0, 1.0, 2.0], "q": [HOME, HOME]}}, "bad_request", "trajectory.t"),
    ("approve", {"trajectory": [1, 2]}, "bad_request", "trajectory"),
    ("approve", {"path": [HOME, HOME], "beat": -1}, "bad_request", "beat"),
    ("approve", {"path": [EASY["start"], EASY["goal"]], "beat": 1e-300}, "bad_request", "beat"),
    ("approve", {"trajectory": {"t": [0.0, 1e6], "q": [HOME, HOME]}}, "bad_request", "beat"),
    ("approve", {"path": [HOME, HOME], "extra": 1}, "bad_request", "extra"),
    ("info", {"bogus": 1}, "bad_request", "bogus"),
    ("info", {"units": "turns"}, "bad_request", "units"),
]


def _bad_id(case) -> str:
    op, payload, _, field = case
    return f"{op}-{field}-{abs(hash(payload if isinstance(payload, (str, bytes)) else json.dumps(payload))) % 10**6}"


@pytest.mark.parametrize("case", BAD, ids=[_bad_id(c) for c in BAD])
def test_bad_input_names_the_field(client, case):
    op, payload, code, field = case
    if isinstance(payload, dict):
        payload = json.dumps(payload)
    ok, err = one_reply(client, f"beatguard/{CELL}/{op}", payload)
    assert ok is None, f"expected an error, got {ok}"
    assert err["error"] == code and err.get("field") == field, err
    assert field.split("[")[0].split(".")[0] in err["message"], err
    assert client.check(CELL, HOME)["valid"] is True  # still serving


def test_bad_input_through_client_raises_remote_error(client):
    with pytest.raises(RemoteError) as info:
        client.check(CELL, [float("nan")] * 12)
    assert info.value.code == "bad_request" and info.value.field == "q" and "non-finite" in info.value.message
    with pytest.raises(RemoteError) as info:
        client.plan(CELL, HOME, HOME, planner="Dijkstra")
    assert info.value.code == "bad_request" and info.value.field == "planner"


@pytest.mark.parametrize(
    "key, code, field",
    [
        ("beatguard/nocell/check", "unknown_cell", "cell"),
        ("beatguard/nocell/nope", "bad_request", "key"),
        (f"beatguard/{CELL}/nope", "bad_request", "key"),
        (f"beatguard/{CELL}/alarm", "bad_request", "key"),
        ("beatguard/instance/main/nocell/info", "unknown_cell", "cell"),
        ("beatguard/instance/main", "bad_request", "key"),
    ],
)
def test_bad_keys(client, key, code, field):
    ok, err = one_reply(client, key, json.dumps({"q": HOME}))
    assert ok is None and err["error"] == code and err["field"] == field, err
    with pytest.raises(RemoteError) as info:
        client.request(*key.split("/")[-2:], {})  # the same through the client (shared keys)
    assert info.value.code in (code, "no_reply")
    assert client.check(CELL, HOME)["valid"] is True


def test_oversize_payload_is_too_large(client):
    big = json.dumps({"q": HOME, "pad": "x" * MAX_PAYLOAD})
    assert len(big) > MAX_PAYLOAD
    ok, err = one_reply(client, f"beatguard/{CELL}/check", big, timeout=30.0)
    assert ok is None and err["error"] == "too_large" and err["field"] == "payload"
    with pytest.raises(RemoteError) as info:
        client.check(CELL, states=[HOME] * (MAX_PAYLOAD // 40))
    assert info.value.code == "too_large"
    assert client.check(CELL, HOME)["valid"] is True


def test_no_queryable_is_no_reply_not_a_verdict(client):
    # An instance key of an instance that does not exist: no queryable matches it.
    assert raw_get(client, f"beatguard/instance/ghost/{CELL}/check", json.dumps({"q": HOME}), timeout=2.0) == []
    with pytest.raises(RemoteError) as info:
        client.request(f"instance/ghost/{CELL}", "check", {"q": HOME}, timeout=2.0)
    assert info.value.code == "no_reply"


# --------------------------------------------------------------------------- 3. fuzz


def _junk(rng: random.Random, depth: int = 0):
    choice = rng.randrange(22)
    if choice == 0:
        return None
    if choice == 1:
        return rng.choice([True, False])
    if choice == 2:
        return rng.choice([0, -1, 1, 7, 2**31, 2**63, -(2**64), 10**300])
    if choice == 3:
        return rng.choice([1e308, -1e308, 5e-324, 1e-300, float("nan"), float("inf"), -float("inf"), -0.0])
    if choice == 4:
        return rng.uniform(-1e6, 1e6)
    if choice == 5:
        return "".join(chr(rng.randrange(1, 0x2FFF)) for _ in range(rng.randrange(0, 40)))
    if choice == 6:
        return rng.choice(["", "NaN", "home", "RRTConnect", "deg", "rad", "x" * 5000, "\u0000", "🤖"])
    if choice == 7:
        return []
    if choice == 8:
        return {}
    if choice == 9:
        return [rng.uniform(-4, 4) for _ in range(rng.choice([0, 1, 6, 11, 12, 13, 24]))]
    if choice == 10:
        return [[rng.uniform(-4, 4) for _ in range(12)] for _ in range(rng.randrange(0, 5))]
    if choice == 11:  # deeply nested junk
        value = rng.choice([0, "x", None])
        for _ in range(rng.randrange(1, 300)):
            value = [value] if rng.random() < 0.5 else {"k": value}
        return value
    if choice == 12:
        return [None] * 12
    if choice == 13:
        return ["1"] * 12
    if choice == 14:
        return {"t": _junk(rng, depth + 1), "q": _junk(rng, depth + 1)} if depth < 3 else {}
    if choice == 15:
        return [
            {
                "name": _junk(rng, depth + 1) if depth < 3 else "b",
                "robot": "left",
                "shape": "sphere",
                "radius": rng.choice([0.05, -1, 1e308, 0]),
                "xyz": [0, 0, 0.1],
            }
        ]
    if choice == 16:
        return [
            {
                "name": "box",
                "robot": rng.choice(["left", "right", "middle"]),
                "shape": "box",
                "size": [rng.uniform(-1, 1) for _ in range(rng.choice([2, 3]))],
                "xyz": [0, 0, 0.07],
            }
        ]
    if choice == 17:
        return rng.uniform(-1, 1) * 10 ** rng.randrange(-5, 300)
    if choice == 18:
        return -rng.randrange(0, 100)
    if choice == 19 and depth < 3:
        return {str(_junk(rng, 3))[:20]: _junk(rng, depth + 1) for _ in range(rng.randrange(1, 4))}
    if choice == 20:
        return rng.choice(["paper-table2", "paper-table3", "RRTstar", "PRM"])
    return rng.randrange(-5, 70)


_FUZZ_BASES = {
    "check": [
        {"q": HOME},
        {"states": [HOME, TABLE2]},
        {"pose": "home"},
        {"q": TABLE2, "explain": True},
        {"q": HOME, "units": "deg", "loads": []},
    ],
    "plan": [
        {"start": EASY["start"], "goal": EASY["goal"], "seed": 3, "time_limit": 1.0},
        {"start": EASY["start"], "goal": EASY["goal"], "planner": "RRTConnect", "beat": 0.004, "speed_scale": 1},
    ],
    "approve": [
        {"path": [EASY["start"], EASY["goal"]]},
        {"trajectory": {"t": [0.0, 1.0, 2.0], "q": [HOME, [0.01] * 12, HOME]}, "beat": 0.01},
    ],
    "info": [{}, {"loads": []}],
}
_FUZZ_KEYS = [
    "beatguard/nocell/check",
    f"beatguard/{CELL}/nope",
    f"beatguard/{CELL}/alarm",
    "beatguard/instance/fuzz/dual-ur5/check",
    "beatguard/instance/fuzz/dual-ur5/plan",
]


def _fuzz_request(rng: random.Random) -> tuple[str, bytes]:
    op = rng.choice(["check", "check", "check", "plan", "approve", "info"])
    key = f"beatguard/{CELL}/{op}" if rng.random() > 0.05 else rng.choice(_FUZZ_KEYS)
    body = json.loads(json.dumps(rng.choice(_FUZZ_BASES[op])))
    kind = rng.randrange(8)
    if kind == 0:  # random bytes
        return key, bytes(rng.randrange(256) for _ in range(rng.randrange(0, 400)))
    if kind == 1:  # truncated JSON
        text = json.dumps(body)
        return key, text[: rng.randrange(0, max(1, len(text)))].encode()
    if kind == 2:  # a junk top-level value
        return key, json.dumps(_junk(rng)).encode()
    if kind in (3, 4) and body:  # one field replaced by junk
        body[rng.choice(list(body))] = _junk(rng)
    elif kind == 5 and body:  # one element of a list field replaced by junk
        lists = [k for k, v in body.items() if isinstance(v, list) and v]
        if lists:
            k = rng.choice(lists)
            body[k][rng.randrange(len(body[k]))] = _junk(rng)
        else:
            body[rng.choice(list(body))] = _junk(rng)
    elif kind == 6:  # an extra field, a known one with junk or an unknown one
        body[rng.choice(["units", "loads", "explain", "request_id", "beat", "seed", "xyz", "q", "states"])] = _junk(rng)
    else:  # a field removed and another junked
        if body:
            body.pop(rng.choice(list(body)))
        body[rng.choice(["q", "start", "goal", "path", "trajectory", "time_limit"])] = _junk(rng)
    text = json.dumps(body, allow_nan=True)
    if rng.random() < 0.05:  # a huge integer literal somewhere
        text = text.replace("0.0", "9" * rng.choice([310, 5000]), 1)
    return key, text.encode()


KNOWN_CODES = {"bad_request", "unknown_cell", "too_large", "timeout", "busy", "unavailable"}


def _fuzz_batch(c: Client, rng: random.Random, n: int) -> dict:
    counts = {"ok": 0}
    for i in range(n):
        key, payload = _fuzz_request(rng)
        replies = raw_get(c, key, payload, timeout=20.0)
        assert len(replies) == 1, f"request {i}: {len(replies)} replies for {key} {payload[:200]!r}"
        reply = replies[0]
        if reply.ok is not None:
            json.loads(reply.ok.payload.to_bytes())
            counts["ok"] += 1
            continue
        raw = reply.err.payload.to_bytes()
        try:
            err = json.loads(raw)
        except json.JSONDecodeError:
            raise AssertionError(f"request {i}: transport error {raw[:100]!r} for {key} {payload[:200]!r}") from None
        assert err["error"] in KNOWN_CODES, f"request {i}: {err} for {key} {payload[:300]!r}"
        counts[err["error"]] = counts.get(err["error"], 0) + 1
    return counts


FUZZ_WARM_UP, FUZZ_MEASURED = 2000, 4000
FUZZ_GROWTH_MB = 16.0  # 4 KB per measured request


def test_fuzz_leaves_it_serving_with_flat_memory(spawn):
    # RSS growth over the 4,000 requests after a 2,000-request warm-up, measured on this machine
    # (2 cores): 1.7-3.7 MB in 4 runs with this seed (5.4 and 16.8 MB with two other seeds: the
    # growth depends on the requests drawn). A leak of 17 KB per request injected into the
    # server's query callback grew it by 67 MB: the bound is four times the one, a quarter of the other.
    proc = spawn(instance="fuzz")
    rng = random.Random(20240607)
    with Client(proc.endpoint, timeout=20.0) as c:
        first = _fuzz_batch(c, rng, FUZZ_WARM_UP)
        assert c.check(CELL, HOME)["valid"] is True
        rss_before = proc.rss_kb()
        second = _fuzz_batch(c, rng, FUZZ_MEASURED)
        rss_after = proc.rss_kb()
        assert c.check(CELL, HOME)["valid"] is True
        assert c.check(CELL, TABLE2)["valid"] is False
    assert first["ok"] > 40 and first.get("bad_request", 0) > 1000, first  # both kinds were exercised
    assert second["ok"] > 80 and second.get("bad_request", 0) > 2000, second
    growth_mb = (rss_after - rss_before) / 1024
    assert growth_mb < FUZZ_GROWTH_MB, f"RSS grew {growth_mb:.1f} MB over {FUZZ_MEASURED:,} fuzzed requests"
    assert proc.proc.poll() is None


# --------------------------------------------------------------------------- 4. killed mid-plan


def test_server_killed_during_plan_gives_no_approval(spawn):
    proc = spawn(instance="victim")
    outcome: dict = {}
    with Client(proc.endpoint, timeout=60.0) as c:
        body = {"start": DETOUR["start"], "goal": DETOUR["goal"], "planner": "RRTstar", "time_limit": 20, "seed": 3}

        def request() -> None:
            try:
                outcome["reply"] = c.request(CELL, "plan", body, timeout=60.0)
            except RemoteError as exc:
                outcome["error"] = exc
            except Exception as exc:
                outcome["crash"] = exc

        cpu0 = proc.cpu_s()
        t = threading.Thread(target=request, daemon=True)
        t.start()
        # The plan is running once the server has burnt CPU time for it (RRTstar uses its whole limit).
        wait_until(lambda: proc.cpu_s() - cpu0 > 0.5, 30.0, "the server to start planning")
        assert t.is_alive()
        proc.proc.kill()
        t0 = time.monotonic()
        t.join(15.0)
        assert not t.is_alive(), "the client kept waiting after the server died"
        waited = time.monotonic() - t0
    assert "reply" not in outcome, f"a killed server produced a reply: {outcome['reply'].get('status')}"
    assert "crash" not in outcome, outcome
    assert outcome["error"].code in ("no_reply", "transport", "timeout", "unavailable")
    assert waited < 10.0
    assert proc.proc.wait(5.0) == -signal.SIGKILL


# --------------------------------------------------------------------------- 5. signals


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_exits_promptly_on_signal(spawn, sig):
    proc = spawn(instance=f"sig-{sig.name}")
    t0 = time.monotonic()
    proc.proc.send_signal(sig)
    code = proc.proc.wait(10.0)
    elapsed = time.monotonic() - t0
    assert code == (130 if sig == signal.SIGINT else 0), proc.output()  # README: 130 interrupted
    assert elapsed < 5.0, f"exit took {elapsed:.2f} s"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_exits_promptly_on_signal_during_a_plan(spawn, sig):
    proc = spawn(instance=f"sigplan-{sig.name}")
    outcome: dict = {}
    with Client(proc.endpoint, timeout=60.0) as c:
        body = {"start": DETOUR["start"], "goal": DETOUR["goal"], "planner": "RRTstar", "time_limit": 20, "seed": 3}

        def request() -> None:
            try:
                outcome["reply"] = c.request(CELL, "plan", body, timeout=60.0)
            except RemoteError as exc:
                outcome["error"] = exc

        cpu0 = proc.cpu_s()
        t = threading.Thread(target=request, daemon=True)
        t.start()
        wait_until(lambda: proc.cpu_s() - cpu0 > 0.3, 30.0, "the server to start planning")
        t0 = time.monotonic()
        proc.proc.send_signal(sig)
        code = proc.proc.wait(10.0)
        elapsed = time.monotonic() - t0
        t.join(10.0)
        assert not t.is_alive()
    assert code == (130 if sig == signal.SIGINT else 0), proc.output()
    assert elapsed < 5.0, f"exit took {elapsed:.2f} s with a plan running"
    assert "reply" not in outcome
    assert outcome["error"].code in ("unavailable", "no_reply"), outcome["error"]


# --------------------------------------------------------------------------- 6. alarms


def test_alarms_for_collision_and_rejection(main_endpoint, server, client, cell):
    alarms: dict[str, dict] = {}
    got = threading.Condition()

    def on_alarm(sample) -> None:
        message = json.loads(sample.payload.to_bytes())
        with got:
            alarms[message.get("request_id")] = message
            got.notify_all()

    with zenoh.open(zenoh_config("client", [], [main_endpoint])) as session:
        session.declare_subscriber(f"beatguard/{CELL}/alarm", on_alarm)
        # The subscription has reached the server when its publisher has a match.
        wait_until(lambda: server._publishers[CELL].matching_status.matching, 5.0, "the alarm subscription")
        tag = uuid.uuid4().hex[:8]
        valid = client.request(CELL, "check", {"q": HOME, "request_id": f"valid-{tag}"})
        colliding = client.request(CELL, "check", {"pose": "paper-table3", "request_id": f"check-{tag}"})
        rejected = client.request(CELL, "approve", {"path": [DETOUR["start"], DETOUR["goal"]], "request_id": f"approve-{tag}"})
        with got:
            assert got.wait_for(lambda: {f"check-{tag}", f"approve-{tag}"} <= set(alarms), timeout=5.0), alarms.keys()
    assert valid["valid"] is True and f"valid-{tag}" not in alarms  # alarms arrive in order: none for it

    a = alarms[f"check-{tag}"]
    assert colliding["valid"] is False
    assert a["warn"] == 1 and a["cell"] == CELL and a["op"] == "check" and a["instance"] == "main"
    assert a["status"] == "collision" and a["state"] == 0
    assert a["closest"] == colliding["closest"]
    names = set(cell.shape_names)
    closest = a["closest"]
    assert closest["a"] in names and closest["b"] in names and closest["a"] != closest["b"], closest
    assert math.isfinite(closest["distance"]) and closest["distance"] < cell.margin, closest
    assert a["collisions"] == colliding["collisions"][:8]

    r = alarms[f"approve-{tag}"]
    assert rejected["status"] == "rejected"
    assert r["warn"] == 1 and r["op"] == "approve" and r["status"] == "rejected" and r["reason"] == rejected["reason"]
    assert r["violation"] == rejected["violation"]
    assert {r["violation"]["a"], r["violation"]["b"]} <= names and math.isfinite(r["violation"]["distance"])


# --------------------------------------------------------------------------- 7. liveliness, balancing


def test_liveliness_and_balance_over_two_instances():
    live_a, live_b = (loopback(port) for port in free_ports(2))
    a = Server(ServiceConfig(cells=[CELL], listen=[live_a], instance_id="live-a"))
    b = Server(ServiceConfig(cells=[CELL], listen=[live_b], connect=[live_a], instance_id="live-b"))
    c = Server(ServiceConfig(cells=[CELL], listen=[], connect=[live_a], instance_id="live-c"))
    events: list[tuple[str, str]] = []
    changed = threading.Condition()

    def on_token(sample) -> None:
        with changed:
            kind = "PUT" if sample.kind == zenoh.SampleKind.PUT else "DELETE"
            events.append((str(sample.key_expr).rsplit("/", 1)[1], kind))
            changed.notify_all()

    def wait_event(event) -> None:
        with changed:
            assert changed.wait_for(lambda: event in events, timeout=5.0), (event, events)

    try:
        a.start()
        with Client(live_a, timeout=10.0) as watcher, Client(live_a, timeout=10.0, balance=True) as balanced:
            watcher.session.liveliness().declare_subscriber("beatguard/instance/*", on_token, history=True)
            wait_event(("live-a", "PUT"))
            b.start()
            wait_event(("live-b", "PUT"))
            # (Listed by another session: in zenoh 1.10 a liveliness get on a session that also holds a
            # liveliness subscriber sometimes misses tokens.)
            assert balanced.instances() == ["live-a", "live-b"]

            served0 = a.served, b.served
            for k in range(40):
                assert balanced.check(CELL, STATES[k % len(STATES)])["cell"] == CELL
            # `served` counts after the reply went out: wait for the last increments.
            wait_until(lambda: a.served + b.served - sum(served0) >= 40, 5.0, "the served counters")
            assert (a.served - served0[0], b.served - served0[1]) == (20, 20)

            b.stop()
            wait_event(("live-b", "DELETE"))
            assert balanced.instances() == ["live-a"]
            assert ("live-a", "DELETE") not in events
            # The balancing client stops asking the dead instance (at most one request finds it gone).
            failures = 0
            for _ in range(10):
                try:
                    balanced.check(CELL, HOME)
                except RemoteError as exc:
                    assert exc.code == "no_reply"
                    failures += 1
            assert failures <= 1
            # ... and a new instance gets its share once the client has refreshed its list (<= 1 s).
            c.start()
            wait_event(("live-c", "PUT"))
            wait_until(lambda: balanced.check(CELL, HOME) and c.served > 0, 10.0, "a request on the new instance", interval=0.02)
    finally:
        c.stop()
        b.stop()
        a.stop()


def test_shared_keys_reach_one_instance_through_a_router():
    """Instances joined through a router: a shared-key query runs on one instance (the
    queryables are `complete`), and on the other once that one is gone."""
    router_endpoint = loopback()
    router = zenoh.open(zenoh_config("router", [router_endpoint], []))
    servers = [Server(ServiceConfig(cells=[CELL], listen=[], connect=[router_endpoint], instance_id=f"r-{k}")) for k in range(2)]
    try:
        for s in servers:
            s.start()
        with Client(router_endpoint, timeout=10.0) as c:
            wait_until(lambda: len(c.instances()) == 2, 5.0, "both instances")
            for _ in range(20):
                assert c.check(CELL, HOME)["valid"] is True
            wait_until(lambda: sum(s.served for s in servers) >= 20, 5.0, "the served counters")
            served = [s.served for s in servers]
            assert sorted(served) == [0, 20], served  # every query executed exactly once
            busy = servers[served.index(20)]
            busy.stop()
            wait_until(lambda: len(c.instances()) == 1, 5.0, "the stopped instance's token to go")
            assert c.check(CELL, TABLE2)["valid"] is False
            other = servers[1 - served.index(20)]
            wait_until(lambda: other.served == 1, 5.0, "the fail-over")
    finally:
        for s in servers:
            s.stop()
        router.close()


# --------------------------------------------------------------------------- 8. concurrency


def test_eight_threads_get_correct_answers(main_endpoint, server, cell):
    rng = np.random.default_rng(8)
    states = rng.uniform(cell.lower * 0.5, cell.upper * 0.5, size=(8, 40, cell.n_joints)).tolist()
    expected = [[strip(local(cell, "check", {"q": q})) for q in thread_states] for thread_states in states]
    assert any(not e["valid"] for row in expected for e in row) and any(e["valid"] for row in expected for e in row)
    failures: list = []
    shared = Client(main_endpoint, timeout=10.0)
    barrier = threading.Barrier(8)

    def worker(k: int) -> None:
        own = Client(main_endpoint, timeout=10.0) if k % 2 else None
        try:
            c = own or shared
            barrier.wait(10.0)
            for q, want in zip(states[k], expected[k]):
                got = strip(c.check(CELL, q))
                if got != want:
                    failures.append((k, q, got, want))
        except Exception as exc:
            failures.append((k, repr(exc)))
        finally:
            if own is not None:
                own.close()

    threads = [threading.Thread(target=worker, args=(k,), daemon=True) for k in range(8)]
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join(60.0)
        assert not any(t.is_alive() for t in threads)
    finally:
        shared.close()
    assert not failures, failures[:3]


def test_checks_answer_while_a_plan_runs(server, client):
    outcome: dict = {}

    def long_plan() -> None:
        try:
            outcome["reply"] = client.plan(CELL, DETOUR["start"], DETOUR["goal"], planner="RRTstar", time_limit=3.0, seed=4)
        except RemoteError as exc:
            outcome["error"] = exc

    planner = threading.Thread(target=long_plan, daemon=True)
    try:
        planner.start()
        wait_until(lambda: server.plans_active == 1, 10.0, "the plan to reach a planning thread")
        latencies = []
        for k in range(30):
            t0 = time.perf_counter()
            reply = client.request(CELL, "check", {"q": STATES[k % len(STATES)]}, timeout=2.0)
            latencies.append(time.perf_counter() - t0)
            assert reply["cell"] == CELL
        assert planner.is_alive(), "the plan finished before the checks: the test proves nothing"
        assert max(latencies) < 1.0, latencies
    finally:
        planner.join(30.0)  # leave no plan running in this process
    assert not planner.is_alive()
    assert outcome["reply"]["status"] in ("approved", "no_path"), outcome


def test_full_queue_answers_busy_at_once():
    busy_endpoint = loopback()
    srv = Server(ServiceConfig(cells=[CELL], listen=[busy_endpoint], workers=1, queue_size=1, instance_id="busy"))
    slow = {"states": [HOME] * 20_000}  # ~0.5 s of work for the single worker
    outcomes: list = []
    lock = threading.Lock()
    try:
        srv.start()
        with Client(busy_endpoint, timeout=30.0) as c:
            wait_until(lambda: _answers(c), 10.0, "the server")

            def send() -> None:
                t0 = time.perf_counter()
                try:
                    result = ("ok", len(c.request(CELL, "check", slow)["results"]))
                except RemoteError as exc:
                    result = (exc.code, None)
                with lock:
                    outcomes.append((*result, time.perf_counter() - t0))

            threads = [threading.Thread(target=send, daemon=True) for _ in range(4)]
            for t in threads:
                t.start()
            for t in threads:
                t.join(60.0)
            assert not any(t.is_alive() for t in threads)
            assert c.check(CELL, HOME)["valid"] is True
    finally:
        srv.stop()
    codes = sorted(code for code, _, _ in outcomes)
    assert len(outcomes) == 4 and set(codes) <= {"ok", "busy"} and "busy" in codes and "ok" in codes, outcomes
    assert all(n == 20_000 for code, n, _ in outcomes if code == "ok")
    fastest_ok = min(dt for code, _, dt in outcomes if code == "ok")
    assert all(dt < fastest_ok for code, _, dt in outcomes if code == "busy")  # refused without waiting
