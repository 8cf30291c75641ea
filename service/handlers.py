"""Requests to replies: the operations behind both the CLI and the zenoh keys.

`handle(cell, op, request)` takes a decoded JSON request for one cell and returns the reply
object (the same JSON the CLI prints) and, for a rejection or a collision verdict, the alarm
to publish. Bad requests raise `beatguard.BadInput` naming the field. No zenoh here.
"""

from __future__ import annotations

from beatguard import BadInput, Cell, check, world_shapes
from beatguard.service import contract
from beatguard.service.contract import MAX_EXPLAIN_STATES, MAX_STATES
from beatguard.service.requests import (
    cell_for_request,
    flag,
    joint_matrix,
    joint_vector,
    optional_number,
    parse_approve,
    query_options,
    reject_unknown,
    require_object,
    state_or_pose,
    units_scale,
)
from beatguard.service.schema import approval_json, cell_info_json, plan_json, verdict_json
from beatguard.service.sentcell import compare_digest

OPS = tuple(contract.OPERATIONS)
_CHECK_FIELDS = contract.fields_of(contract.CheckRequest)
_PLAN_FIELDS = contract.fields_of(contract.PlanRequest)
_INFO_FIELDS = contract.fields_of(contract.InfoRequest)


def do_check(cell: Cell, data: dict) -> tuple[dict, list[dict]]:
    reject_unknown(data, _CHECK_FIELDS)
    units = units_scale(data)
    explain = flag(data, "explain")
    cell = cell_for_request(cell, data, units)
    options = query_options(cell, data)
    if sum(key in data for key in ("q", "states", "pose")) != 1:
        raise BadInput('q: give exactly one of "q" (one state), "states" (a list of states) or "pose" (a name)', field="q")
    if "pose" in data:
        if not isinstance(data["pose"], str):
            raise BadInput(f"pose: expected a pose name, got {data['pose']!r}", field="pose")
        states = [cell.pose(data["pose"])]
    elif "q" in data:
        states = [joint_vector(cell, data["q"], "q", units)]
    else:
        states = joint_matrix(cell, data["states"], "states", units)
    if explain and len(states) > MAX_EXPLAIN_STATES:  # ~13 KB of reply per explained state
        raise BadInput(
            f"explain: at most {MAX_EXPLAIN_STATES} states per request with explain, got {len(states)}", field="explain"
        )
    results, alarms = [], []
    for k, q in enumerate(states):
        verdict = check(cell, q, explain=explain, options=options)
        result = verdict_json(cell, verdict, world_shapes(cell, q) if explain else None)
        results.append(result)
        if not verdict.valid:
            alarms.append(
                {
                    "op": "check",
                    "state": k,
                    "status": result["status"],
                    "closest": result["closest"],
                    "collisions": result["collisions"][:8],
                    "joint_limit_violations": result["joint_limit_violations"][:8],
                }
            )
    reply = {"cell": cell.id, "results": results} if "states" in data else results[0]
    return reply, alarms


def do_plan(cell: Cell, data: dict, deadline=None) -> tuple[dict, list[dict]]:
    """`deadline`: a `beatguard.planning.Deadline` (the service's), or None."""
    from beatguard.planning import DEFAULT_PLANNER, plan

    reject_unknown(data, _PLAN_FIELDS)
    stop = flag(data, "stop_at_waypoints")
    units = units_scale(data)
    cell = cell_for_request(cell, data, units)
    options = query_options(cell, data)
    for key in ("start", "goal"):
        if key not in data:
            raise BadInput(f"{key}: required field is missing", field=key)
    seed = data.get("seed")
    result = plan(
        cell,
        state_or_pose(cell, data["start"], "start", units),
        state_or_pose(cell, data["goal"], "goal", units),
        planner=data.get("planner") or DEFAULT_PLANNER,
        time_limit=optional_number(data, "time_limit", contract.DEFAULT_TIME_LIMIT),
        seed=seed,
        beat=data.get("beat"),
        speed_scale=optional_number(data, "speed_scale", contract.DEFAULT_SPEED_SCALE),
        deadline=deadline,
        stop_at_waypoints=stop,
        options=options,
    )
    reply = plan_json(result)
    return reply, _approval_alarms("plan", reply)


def approval_of(cell: Cell, data: dict):
    """An approve request's cell (with its loads), parsed request, `Approval` and timings (ms)."""
    from beatguard.approval import approve_request

    data = require_object(data)
    units = units_scale(data)
    cell = cell_for_request(cell, data, units)
    request = parse_approve(cell, data, extra_keys=("request_id",))
    options = query_options(cell, data)
    speed_scale = optional_number(data, "speed_scale", contract.DEFAULT_SPEED_SCALE)
    approval, timing = approve_request(cell, request, beat=data.get("beat"), speed_scale=speed_scale, options=options)
    return cell, request, approval, timing


def do_approve(cell: Cell, data: dict) -> tuple[dict, list[dict]]:
    _, request, approval, timing = approval_of(cell, data)
    reply = approval_json(approval, timing_ms=timing, path=request.path)
    return reply, _approval_alarms("approve", reply)


def do_info(cell: Cell, data: dict) -> tuple[dict, list[dict]]:
    reject_unknown(data, _INFO_FIELDS)
    return cell_info_json(cell_for_request(cell, data, units_scale(data))), []


def _approval_alarms(op: str, reply: dict) -> list[dict]:
    if reply["status"] != "rejected":
        return []
    return [{"op": op, "status": reply["status"], "reason": reply["reason"], "violation": reply.get("violation")}]


_HANDLERS = {"check": do_check, "plan": do_plan, "approve": do_approve, "info": do_info}


def handle(cell: Cell, op: str, request, *, deadline=None) -> tuple[dict, list[dict]]:
    """Reply and alarms for `op` on `cell`, the reply naming the cell's digest (`cell_digest`);
    BadInput for a bad request, `sentcell.CellRefused` when it names another cell's digest
    (the base cell's, before the request's loads). `deadline` (plan only):
    a `beatguard.planning.Deadline`; past it the plan raises `planning.PlanStopped`."""
    if op not in _HANDLERS:
        raise BadInput(f"unknown operation {op!r}; operations: {', '.join(OPS)}", field="key")
    # The caller's cell digest first: a request for another cell gets no verdict (CellRefused).
    digest, request = compare_digest(cell, require_object(request))
    if op == "plan":
        reply, alarms = do_plan(cell, request, deadline)
    else:
        reply, alarms = _HANDLERS[op](cell, request)
    return {**reply, "cell_digest": digest}, alarms


__all__ = ["MAX_EXPLAIN_STATES", "MAX_STATES", "OPS", "handle"]
