"""The wire contract (service/contract.py): one definition of every request and reply, its JSON
Schema (`beatguard schema`) accepting what the running code sends and answers, and the handlers
reading their fields from it."""

from __future__ import annotations

import json
import re
import tomllib
from importlib import resources
from pathlib import Path

import msgspec
import pytest
from beatguard import BadInput, cell_digest, load_cell
from beatguard.robots import cell_file
from beatguard.service import contract
from beatguard.service.cli import main as cli_main
from beatguard.service.codes import SERVICE_CODES, ErrorCode
from beatguard.service.handlers import OPS, handle
from beatguard.service.sentcell import CellRefused, SentCells, cell_for, compare_digest, definition_of
from beatguard.service.server import error_body
from jsonschema import Draft202012Validator

CELL = "dual-ur5"
HOME = [0.0] * 12
TABLE2 = [1.5708, 0.4398, 1.6965, 1.5272, 0.0, 0.2513, -1.0018, 2.6354, 0.4887, 0.0, -1.1310, 0.4363]
PROBLEMS = json.loads((resources.files("beatguard.bench") / "problems.json").read_text())["cells"][CELL]
PROTOCOL = Path(__file__).resolve().parents[1] / "docs" / "PROTOCOL.md"


@pytest.fixture(scope="module")
def cell():
    return load_cell(CELL)


@pytest.fixture(scope="module")
def schemas():
    return contract.schemas()


def validator(schemas, op: str, part: str) -> Draft202012Validator:
    return Draft202012Validator(schemas[op][part])


def reply(cell, op: str, body: dict) -> dict:
    """The reply the service sends: the handler's, with the request id, through JSON."""
    out, _ = handle(cell, op, json.loads(json.dumps(body)))
    return json.loads(json.dumps({**out, "request_id": "r-1"}))


def test_schema_has_every_operation_and_is_draft_2020_12(schemas):
    assert list(schemas) == ["check", "plan", "approve", "info"] == list(OPS)
    for parts in schemas.values():
        assert set(parts) == {"request", "reply", "error"}
        for schema in parts.values():
            assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
            Draft202012Validator.check_schema(schema)
            json.dumps(schema, allow_nan=False)


def test_the_command_prints_the_schema(capsys, schemas):
    assert cli_main(["schema"]) == 0
    assert json.loads(capsys.readouterr().out) == schemas
    assert cli_main(["schema", "--compact"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1 and json.loads(out) == schemas


def _protocol_requests() -> list[tuple[str, dict]]:
    """The JSON requests of docs/PROTOCOL.md, by the operation whose section shows them."""
    out, op = [], None
    text = PROTOCOL.read_text()
    for match in re.finditer(r"^### `beatguard/<cell>/(\w+)`|^```json\n(.*?)^```", text, flags=re.M | re.S):
        if match.group(1):
            op = match.group(1)
            continue
        if op not in OPS:
            continue
        try:
            body = json.loads(match.group(2))
        except json.JSONDecodeError:
            continue  # an example with `[...]` placeholders
        if "error" not in body and "cell" not in body:  # a request, not a reply
            out.append((op, body))
    return out


PROTOCOL_REQUESTS = _protocol_requests()


def test_the_protocol_shows_a_request_of_every_operation():
    assert {op for op, _ in PROTOCOL_REQUESTS} >= {"check", "plan", "approve"}


@pytest.mark.parametrize("op,body", PROTOCOL_REQUESTS, ids=[f"{op}-{k}" for k, (op, _) in enumerate(PROTOCOL_REQUESTS)])
def test_the_protocols_requests_validate_and_are_answered(schemas, cell, op, body):
    validator(schemas, op, "request").validate(body)
    msgspec.convert(body, contract.OPERATIONS[op][0], strict=False)
    if op != "plan":
        out = reply(cell, op, body)
        validator(schemas, op, "reply").validate(out)


EASY = PROBLEMS[1]

REQUESTS = [
    ("check", {"q": HOME}),
    ("check", {"q": TABLE2, "request_id": "line-7/42"}),  # a collision
    ("check", {"q": [10.0] + HOME[1:]}),  # a joint limit
    ("check", {"states": [HOME, TABLE2]}),
    ("check", {"pose": "home", "units": "deg"}),
    ("check", {"q": TABLE2, "explain": True}),
    ("check", {"states": [HOME, TABLE2], "explain": True}),
    ("check", {"q": HOME, "loads": []}),
    (
        "check",
        {"q": HOME, "loads": [{"name": "box", "robot": "right", "shape": "box", "size": [0.3, 0.2, 0.1], "xyz": [0, 0, 0.07]}]},
    ),
    ("info", {}),
    ("info", {"loads": [{"name": "ball", "robot": "left", "shape": "sphere", "radius": 0.05}]}),
    ("approve", {"path": [EASY["start"], EASY["goal"]]}),
    ("approve", {"path": [HOME, TABLE2]}),  # rejected
    ("approve", {"trajectory": {"t": [0.0, 1.0, 2.0], "q": [HOME, [0.1] * 12, [0.2] * 12]}}),
    ("approve", {"trajectory": {"t": [0.0, 1.0], "q": [HOME, [0.1] * 12], "qd": [HOME, HOME]}, "interpolation": "cubic"}),
    ("plan", {"start": EASY["start"], "goal": EASY["goal"], "seed": 7, "time_limit": 2.0}),
    ("plan", {"start": "home", "goal": EASY["goal"], "seed": 3, "stop_at_waypoints": True}),
]


@pytest.mark.parametrize("op,body", REQUESTS, ids=[f"{op}-{k}" for k, (op, _) in enumerate(REQUESTS)])
def test_real_requests_and_replies_validate(schemas, cell, op, body):
    validator(schemas, op, "request").validate(body)
    out = reply(cell, op, body)
    validator(schemas, op, "reply").validate(out)
    request_type, reply_types = contract.OPERATIONS[op]
    msgspec.convert(body, request_type, strict=False)
    kind = reply_types[1] if op == "check" and "states" in body else reply_types[0]
    msgspec.convert(out, kind, strict=False)  # every field of the reply is one the contract names
    assert set(out) <= set(kind.__struct_fields__)


def test_a_plans_reply_is_an_approve_request(schemas, cell):
    out = reply(cell, "plan", {"start": EASY["start"], "goal": EASY["goal"], "seed": 7, "time_limit": 2.0})
    body = {k: v for k, v in out.items() if k not in ("cell_digest", "request_id")}
    validator(schemas, "approve", "request").validate(body)
    validator(schemas, "approve", "reply").validate(reply(cell, "approve", body))


@pytest.mark.parametrize("op,body", [("check", {"pose": "home"}), ("info", {})])
def test_a_sent_cell_is_its_files_text_or_its_data(schemas, cell, op, body):
    """`cell_definition` takes exactly one of `cell_file` and `cell`: the schema and the service agree."""
    text = definition_of(cell_file(CELL))
    data = {"cell": tomllib.loads(text["cell_file"]), "robot_files": text["robot_files"]}
    requests = validator(schemas, op, "request")
    digests = set()
    for definition in (text, data):
        request = json.loads(json.dumps({**body, "cell_definition": definition}))
        requests.validate(request)
        msgspec.convert(request, contract.OPERATIONS[op][0], strict=False)
        sent, rest = cell_for(CELL, None, request, sent=SentCells())
        out = json.loads(json.dumps({**handle(sent, op, rest)[0], "request_id": "r-1"}))
        validator(schemas, op, "reply").validate(out)
        digests.add(out["cell_digest"])
    assert digests == {cell_digest(cell)}
    for definition in ({**text, "cell": data["cell"]}, {"robot_files": text["robot_files"]}):
        request = {**body, "cell_definition": definition}
        assert not requests.is_valid(request)
        with pytest.raises(BadInput):
            cell_for(CELL, cell, request, sent=SentCells())


def test_error_replies_validate(schemas, cell):
    errors = validator(schemas, "check", "error")
    with pytest.raises(BadInput) as info:
        handle(cell, "check", {"q": HOME[:3]})
    errors.validate(error_body(ErrorCode.BAD_REQUEST, str(info.value), info.value.field))
    with pytest.raises(CellRefused) as refused:
        compare_digest(cell, {"cell_digest": "0" * 64})
    exc = refused.value
    body = json.loads(json.dumps(error_body(exc.code, str(exc), exc.field, **exc.extra)))
    assert body["error"] == "cell_mismatch" and body["caller_cell_digest"] == "0" * 64
    errors.validate(body)
    busy = json.loads(json.dumps(error_body(ErrorCode.BUSY, "at capacity", retry_after_s=2.71)))
    validator(schemas, "plan", "error").validate(busy)
    for code in SERVICE_CODES:
        errors.validate(json.loads(json.dumps(error_body(code, "message"))))
    assert not errors.is_valid({"error": "no_reply", "message": "a client's code, never sent"})
    assert not errors.is_valid({"error": "bad_request"})


@pytest.mark.parametrize("op", OPS)
def test_the_handlers_take_the_contracts_fields(schemas, cell, op):
    request_type = contract.OPERATIONS[op][0]
    fields = contract.fields_of(request_type)
    assert fields[-1] == "request_id" and not set(fields) & set(contract.CALLER_CELL_FIELDS)
    with pytest.raises(BadInput) as info:
        handle(cell, op, {"bogus": 1})
    assert str(info.value).endswith(f"allowed: {', '.join(fields)}") and info.value.field == "bogus"
    assert not validator(schemas, op, "request").is_valid({"bogus": 1})
    for name in fields:  # each field of the contract is one the handler knows (any error but "unknown field")
        try:
            handle(cell, op, {name: None})
        except BadInput as exc:
            assert "unknown field" not in str(exc), (name, exc)
        except Exception:
            pass


def test_bounds_are_the_checks_bounds(schemas, cell):
    plan = schemas["plan"]["request"]["$defs"]["PlanRequest"]["properties"]
    limit = plan["time_limit"]["anyOf"][0]
    assert (limit["exclusiveMinimum"], limit["maximum"]) == (0.0, contract.MAX_TIME_LIMIT)
    base = {"start": "home", "goal": "home"}
    with pytest.raises(BadInput, match=r"time_limit: expected seconds in \(0, 60\]"):
        handle(cell, "plan", {**base, "time_limit": contract.MAX_TIME_LIMIT + 1})
    assert not validator(schemas, "plan", "request").is_valid({**base, "time_limit": contract.MAX_TIME_LIMIT + 1})
    assert contract.plan_time_limit({"time_limit": 1e9}) == contract.MAX_TIME_LIMIT
    assert contract.plan_time_limit({"time_limit": "2"}) == contract.DEFAULT_TIME_LIMIT
    assert contract.plan_time_limit({}) == contract.DEFAULT_TIME_LIMIT
    check = validator(schemas, "check", "request")
    assert not check.is_valid({"q": HOME, "request_id": "x" * (contract.MAX_REQUEST_ID + 1)})
    assert not check.is_valid({"q": HOME, "explain": "yes"})
    assert not check.is_valid({"q": HOME, "units": "grad"})


def test_the_protocols_limits_are_the_contracts():
    text = " ".join(PROTOCOL.read_text().split())
    assert f"`time_limit` ∈ (0, {contract.MAX_TIME_LIMIT:g}] s" in text
    assert f"`states` ≤ {contract.MAX_STATES:,} (≤ {contract.MAX_EXPLAIN_STATES:,} with `explain`)" in text
    assert f'"request_id": "<string, ≤ {contract.MAX_REQUEST_ID} chars>"' in text
    assert "`seed` ∈ [1, 2³¹)" in text and contract.SEED_END == 2**31
    assert f"`beat` ∈ (0, {contract.MAX_BEAT:g}] s" in text and f"`speed_scale` ∈ (0, {contract.MAX_SPEED_SCALE:g}]" in text
    assert "`beatguard schema`" in text


def test_one_verdict_writer_in_the_contracts_field_order(cell):
    """A state's JSON is `schema.verdict_json`'s, in the order of `contract.Verdict`; the q-file
    path writes the same object (`qfile.BatchReporter.state_dict` calls it, and its compiled
    lines are tested against that in tests/test_qfile.py)."""
    import numpy as np
    from beatguard.service import qfile

    fields = [f for f in contract.Verdict.__struct_fields__ if f not in ("shapes", "pairs")]
    states = np.array([HOME, TABLE2, [10.0] + HOME[1:]])
    reporter = qfile.BatchReporter(cell)
    (report,) = reporter.reports(states)
    for k, q in enumerate(states.tolist()):
        single = reply(cell, "check", {"q": q})
        assert list(single)[: len(fields)] == fields
        batch = reporter.state_dict(report, k)
        assert list(batch) == [*fields, "cell_digest"]
        single.pop("request_id")
        assert {**json.loads(json.dumps(batch)), "elapsed_us": None} == {**single, "elapsed_us": None}


def test_the_contracts_bounds_are_the_validators():
    import math

    from beatguard import validation as v

    cell = load_cell("sr5a")
    assert v.MAX_TIME_LIMIT == contract.MAX_TIME_LIMIT
    for check, bound in (
        (lambda x: v.validate_beat(x, cell), contract.MAX_BEAT),
        (v.validate_speed_scale, contract.MAX_SPEED_SCALE),
        (v.validate_time_limit, contract.MAX_TIME_LIMIT),
    ):
        assert check(bound) == bound
        for beyond in (math.nextafter(bound, math.inf), 0.0):
            with pytest.raises(BadInput):
                check(beyond)
    assert v.validate_seed(contract.SEED_END - 1) == contract.SEED_END - 1 and v.validate_seed(1) == 1
    for beyond in (contract.SEED_END, 0):
        with pytest.raises(BadInput):
            v.validate_seed(beyond)
