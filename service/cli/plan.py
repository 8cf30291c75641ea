"""`beatguard plan` and `beatguard approve`: a plan or an approval, its --out file and --report."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from beatguard import BadInput
from beatguard.progress import Progress

from ..jsontext import parse_json
from .common import (
    EXIT_INVALID,
    EXIT_VALID,
    Backend,
    base_request,
    cell_with_loads,
    check_output,
    fmt_m,
    loads_arg,
    read_text,
    state_or_pose,
    viz_module,
)

_MOTION = {"cubic": " (as the cubic spline through the samples)", "quintic": " (as the quintic spline through the samples)"}


def _print_plan_human(data: dict, cell_id: str) -> None:
    head = data["status"].upper().replace("_", " ")
    who = f" {data['planner']} seed {data['seed']}" if data.get("planner") else ""
    print(f"{cell_id}: {head}{who}: {data['reason']}")
    traj = data.get("trajectory")
    if traj:
        at = data.get("min_distance_at") or {}
        where = f" at t = {at['t']:.3f} s ({at['a']} - {at['b']})" if at else ""
        waypoints = f"{len(data['path'])} waypoints, " if data.get("path") else ""
        print(
            f"  {waypoints}{traj['duration']:.3f} s, {len(traj['t'])} samples at {traj['beat']} s; "
            f"min distance {fmt_m(data['min_distance'])}{where}; certified: {data['certified']}"
            f"{_MOTION.get(traj.get('interpolation'), '')}"
        )
    if data.get("approval_id"):
        print(f"  approval_id {data['approval_id']}")
    if data.get("violation"):
        from ..schema import violation_text

        print(f"  violation: {violation_text(data['violation'])}")
    timing = ", ".join(f"{k} {v:.1f} ms" for k, v in data["timing_ms"].items())
    print(f"  {timing}")


def _emit(args, data: dict, cell_id: str) -> int:
    """Write --out, print the result, then write --report (the result is out before the pictures are drawn)."""
    data = {k: v for k, v in data.items() if k != "request_id"}  # the same output locally and remotely
    if getattr(args, "out", None):
        try:
            Path(args.out).write_text(json.dumps(data) + "\n")
        except OSError as exc:
            raise BadInput(f"--out: cannot write {args.out}: {exc.strerror}", field="out") from None
    if args.json:
        print(json.dumps(data))
    else:
        _print_plan_human(data, cell_id)
    sys.stdout.flush()
    _report(args, data)
    return EXIT_VALID if data["status"] == "approved" else EXIT_INVALID


def _check_plan_outputs(args) -> None:
    check_output(args.out, "--out")
    check_output(args.report, "--report", directory=True)
    if args.report:
        viz_module()


def cmd_plan(args, backend: Backend) -> int:
    _check_plan_outputs(args)
    body = {
        **base_request(args),
        "start": state_or_pose(args.start, "--start"),
        "goal": state_or_pose(args.goal, "--goal"),
        "planner": args.planner,
        "time_limit": args.time_limit,
        "beat": args.beat,
        "speed_scale": args.speed_scale,
        "seed": args.seed,
    }
    if args.stop_at_waypoints:
        body["stop_at_waypoints"] = True
    return _emit(args, backend.request(args.cell, "plan", body), backend.cell_id(args.cell))


def approve_body(args, path: str) -> dict:
    data = parse_json(read_text(path, path, "file"), "file", path)
    if not isinstance(data, dict):
        raise BadInput(f'{path}: expected a JSON object with "path" or "trajectory"', field="file")
    body = dict(data)
    body.pop("cell_digest", None)  # a plan's output names the cell it was made on: CELL decides here
    for key, value in (
        ("beat", args.beat),
        ("speed_scale", args.speed_scale),
        ("loads", loads_arg(args)),
        ("interpolation", args.interpolation),
    ):
        if value is not None:
            body[key] = value
    if args.interpolation is not None and isinstance(body.get("trajectory"), dict):
        body["trajectory"] = {**body["trajectory"], "interpolation": args.interpolation}  # the flag wins over the file
    if args.deg:
        body["units"] = "deg"
    return body


def cmd_approve(args, backend: Backend) -> int:
    if len(args.file) > 1 and (args.out or args.report):
        raise BadInput("--out and --report take one FILE", field="file")
    _check_plan_outputs(args)
    cell_id = backend.cell_id(args.cell)
    bodies = [approve_body(args, path) for path in args.file]  # every file is read before any is approved
    worst = EXIT_VALID
    with Progress(len(bodies), "approving", enabled=not args.json) as bar:
        for path, body in zip(args.file, bodies):
            try:
                code = _emit(args, backend.request(args.cell, "approve", body), cell_id)
            except BadInput as exc:
                raise BadInput(f"{path}: {exc}", field=exc.field) from None
            worst = max(worst, code)
            bar.advance()
    return worst


def _report(args, data: dict) -> None:
    if getattr(args, "report", None):
        viz = viz_module()
        try:
            files = viz.write_report(cell_with_loads(args), data, args.report)
        except OSError as exc:
            raise BadInput(f"--report: cannot write {args.report}: {exc.strerror}", field="report") from None
        print(f"report: {files['report']}", file=sys.stderr)
