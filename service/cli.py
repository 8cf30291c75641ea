"""The `beatguard` command line.

Exit status: 0 valid, 1 collision or joint-limit violation, 2 bad input, 3 internal error.
Output cut off (standard output a pipe closed early by its reader): the run stops at once and
exits 1 if any state computed so far was invalid, else 141 (128 + SIGPIPE); never 0.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
from pathlib import Path

import numpy as np
from beatguard import BadInput, load_cell, load_robot, parse_loads
from beatguard.progress import Progress
from beatguard.service.schema import matrix_json

from . import outcome
from .defaults import DEFAULT_LISTEN
from .handlers import MAX_EXPLAIN_STATES
from .statetext import parse_state_text

Q_FILE_CHUNK = 5000  # states per request when checking a file (one request each, in order)

EXIT_VALID, EXIT_INVALID, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3


class ServiceFailure(Exception):
    """A remote request that got no usable answer (exit status 3: never a verdict)."""


class Backend:
    """Where requests go: the in-process handlers, or a beatguard service over zenoh.
    Both take the same request objects and give the same reply objects."""

    def __init__(self, args) -> None:
        self.remote = getattr(args, "remote", None) if args.func in REMOTE_COMMANDS else None
        self.client = None
        if self.remote:
            from .client import Client, RemoteError

            self._remote_error = RemoteError
            try:
                self.client = Client(self.remote, zenoh_config_file=getattr(args, "zenoh_config", None))
            except RemoteError as exc:
                raise ServiceFailure(str(exc)) from None

    def request(self, cell_arg: str, op: str, body: dict) -> dict:
        reply = self._request(cell_arg, op, body)
        outcome.note_reply(op, reply)  # before anything is printed: the exit status of a cut-off output
        return reply

    def _request(self, cell_arg: str, op: str, body: dict) -> dict:
        if self.client is None:
            from .handlers import handle

            return handle(load_cell(cell_arg), op, body)[0]
        try:
            return self.client.request(cell_arg, op, body)
        except self._remote_error as exc:
            if exc.code in ("bad_request", "unknown_cell", "too_large"):
                raise BadInput(exc.message, field=exc.field) from None
            raise ServiceFailure(str(exc)) from None

    def close(self) -> None:
        if self.client is not None:
            self.client.close()


def _loads_arg(args):
    """--loads: a JSON list, or a file holding one; None when not given."""
    text = getattr(args, "loads", None)
    if text is None:
        return None
    path = Path(text)
    if not text.lstrip().startswith("[") and path.is_file():
        text = path.read_text()
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise BadInput(f"--loads: not valid JSON ({exc.msg} at position {exc.pos})", field="loads") from None


def _base_request(args) -> dict:
    body = {"units": "deg" if getattr(args, "deg", False) else "rad"}
    loads = _loads_arg(args)
    if loads is not None:
        body["loads"] = loads
    return body


def _fmt_m(x: float | None) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.4f} m"


def _print_verdict(data: dict, explain: bool) -> None:
    head = data["status"].upper().replace("_", " ")
    closest = data["closest"]
    where = f" ({closest['a']} - {closest['b']}, {closest['relation']})" if closest else ""
    print(f"{data['cell']}: {head}  min distance {_fmt_m(data['min_distance'])}{where}  "
          f"margin {data['margin']} m, {data['pairs_checked']} pairs, {data['elapsed_us']:.0f} us")  # fmt: skip
    for c in data["collisions"]:
        print(f"  collision: {c['a']} and {c['b']}: {c['relation']}, distance {c['distance']:.4f} m")
    for v in data["joint_limit_violations"]:
        lo, hi = v["range"]
        print(f"  joint limit: {v['joint']} = {v['value']:.6g} outside [{lo:.6g}, {hi:.6g}]")
    if explain:
        for p in data.get("pairs", []):
            warn = 1 if p["distance"] is not None and p["distance"] < data["margin"] else 0
            print(f"  {p['a']} and {p['b']}: {p['relation']}, distance {_fmt_m(p['distance'])}, WARN {warn}")


def _read_q_file(args, backend: Backend):
    """The --q-file, every line validated (`qfile.StateFile`), and the cell when checked here
    (None when --remote: the service's `info` gives the joints for the validation)."""
    from .qfile import StateFile
    from .requests import cell_for_request

    cell = None
    if backend.client is None:
        cell = cell_for_request(load_cell(args.cell), _base_request(args), "deg" if args.deg else "rad")
        cell_id, joint_names = cell.id, cell.joint_names
    else:
        info = backend.request(args.cell, "info", {})
        cell_id, joint_names = info["cell"], [j["name"] for j in info["joints"]]
    states = StateFile(args.q_file, cell_id, joint_names)
    try:
        states.validate()
    except BaseException:
        states.close()
        raise
    return states, cell


def _check_q_file(args, backend: Backend, body: dict) -> int:
    """Every line is validated before any state is checked (a bad line: no verdict printed,
    exit 2); then the file is checked block by block, each block's verdicts printed as it is
    done. Locally without --explain in batches (`qfile.BatchReporter`); otherwise in requests
    of Q_FILE_CHUNK states (MAX_EXPLAIN_STATES with --explain), one state at a time."""
    states, cell = _read_q_file(args, backend)
    valid = True
    with states, Progress(states.count, "checking", enabled=not args.json) as bar:
        if cell is not None and not args.explain:
            from .qfile import BatchReporter

            reporter = BatchReporter(cell)
            for _, q in states.blocks():
                if args.deg:
                    q = np.where(cell.revolute_mask, np.radians(q), q)
                for report in reporter.reports(q):
                    outcome.note(report.all_valid)  # before printing: the status of a cut-off output
                    valid = valid and report.all_valid
                    if args.json:
                        sys.stdout.flush()
                        sys.stdout.buffer.write(reporter.json_bytes(report))
                    else:
                        for data in reporter.dicts(report):
                            _print_verdict(data, False)
                    bar.advance(len(report.states))
            return EXIT_VALID if valid else EXIT_INVALID
        size = MAX_EXPLAIN_STATES if args.explain else Q_FILE_CHUNK
        for lines, q in states.blocks():
            for first in range(0, len(q), size):
                chunk = q[first : first + size]
                try:
                    results = backend.request(args.cell, "check", {**body, "states": chunk.tolist()})["results"]
                except BadInput as exc:
                    if exc.index is None:
                        raise BadInput(f"{args.q_file}: lines {lines[first]}-{lines[first + len(chunk) - 1]}: {exc}",
                                       field="q-file") from None  # fmt: skip
                    raise BadInput(f"{args.q_file}:{lines[first + exc.index]}: {exc.detail}", field="q-file") from None
                for data in results:
                    valid = valid and data["valid"]
                    if args.json:
                        print(json.dumps(data))
                    else:
                        _print_verdict(data, args.explain)
                bar.advance(len(chunk))
    return EXIT_VALID if valid else EXIT_INVALID


def cmd_check(args, backend: Backend) -> int:
    if sum(x is not None for x in (args.q, args.q_file, args.pose)) != 1:
        raise BadInput("give exactly one of --q, --q-file or --pose", field="q")
    body = {**_base_request(args), "explain": args.explain}
    if args.q is not None:
        body["q"] = parse_state_text(args.q, "--q")
        results = [backend.request(args.cell, "check", body)]
    elif args.pose is not None:
        body["pose"] = args.pose
        results = [backend.request(args.cell, "check", body)]
    else:
        return _check_q_file(args, backend, body)
    for data in results:
        if args.json:
            print(json.dumps(data))
        else:
            _print_verdict(data, args.explain)
    return EXIT_VALID if all(d["valid"] for d in results) else EXIT_INVALID


def cmd_demo(args, backend: Backend) -> int:
    """Every built-in cell at `home` and at each named pose (the paper's colliding poses)."""
    from beatguard import robots as robot_files

    for cell_id in robot_files.cell_ids():
        cell = load_cell(cell_id)
        for name in ["home"] + [n for n, _ in cell.poses]:
            data = backend.request(cell_id, "check", {"pose": name})
            if args.json:
                print(json.dumps({"pose": name, **data}))
                continue
            closest = data["closest"]
            pair = f"{closest['a']} - {closest['b']} ({closest['relation']})" if closest else "no pairs"
            print(f"{cell_id:<10} {name:<14} {data['status'].upper():<12} "
                  f"min {_fmt_m(data['min_distance']):>10}  {pair}, {len(data['collisions'])} pair(s) below "
                  f"{data['margin']} m, {data['elapsed_us']:.0f} us")  # fmt: skip
    return EXIT_VALID


def _print_plan_human(data: dict, cell_id: str) -> None:
    head = data["status"].upper().replace("_", " ")
    who = f" {data['planner']} seed {data['seed']}" if data.get("planner") else ""
    print(f"{cell_id}: {head}{who}: {data['reason']}")
    traj = data.get("trajectory")
    if traj:
        at = data.get("min_distance_at") or {}
        where = f" at t = {at['t']:.3f} s ({at['a']} - {at['b']})" if at else ""
        waypoints = f"{len(data['path'])} waypoints, " if data.get("path") else ""
        print(f"  {waypoints}{traj['duration']:.3f} s, {len(traj['t'])} samples at {traj['beat']} s; "
              f"min distance {_fmt_m(data['min_distance'])}{where}; certified: {data['certified']}")  # fmt: skip
    if data.get("approval_id"):
        print(f"  approval_id {data['approval_id']}")
    if data.get("violation"):
        print(f"  violation: {json.dumps(data['violation'])}")
    timing = ", ".join(f"{k} {v:.1f} ms" for k, v in data["timing_ms"].items())
    print(f"  {timing}")


def _emit(args, data: dict) -> int:
    data = {k: v for k, v in data.items() if k != "request_id"}  # the same output locally and remotely
    _report(args, data)
    if getattr(args, "out", None):
        try:
            Path(args.out).write_text(json.dumps(data) + "\n")
        except OSError as exc:
            raise BadInput(f"--out: cannot write {args.out}: {exc.strerror}", field="out") from None
    if args.json:
        print(json.dumps(data))
    else:
        _print_plan_human(data, args.cell)
    return EXIT_VALID if data["status"] == "approved" else EXIT_INVALID


def cmd_plan(args, backend: Backend) -> int:
    body = {**_base_request(args), "start": parse_state_text(args.start, "--start"),
            "goal": parse_state_text(args.goal, "--goal"), "planner": args.planner, "time_limit": args.time_limit,
            "beat": args.beat, "speed_scale": args.speed_scale, "seed": args.seed}  # fmt: skip
    return _emit(args, backend.request(args.cell, "plan", body))


def _approve_body(args, path: str) -> dict:
    try:
        data = json.loads(Path(path).read_text())
    except OSError as exc:
        raise BadInput(f"{path}: cannot read: {exc.strerror}", field="file") from None
    except json.JSONDecodeError as exc:
        raise BadInput(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})", field="file") from None
    if not isinstance(data, dict):
        raise BadInput(f'{path}: expected a JSON object with "path" or "trajectory"', field="file")
    body = dict(data)
    for key, value in (("beat", args.beat), ("speed_scale", args.speed_scale), ("loads", _loads_arg(args))):
        if value is not None:
            body[key] = value
    if args.deg:
        body["units"] = "deg"
    return body


def cmd_approve(args, backend: Backend) -> int:
    if len(args.file) > 1 and (args.out or args.report):
        raise BadInput("--out and --report take one FILE", field="file")
    bodies = [_approve_body(args, path) for path in args.file]  # every file is read before any is approved
    worst = EXIT_VALID
    with Progress(len(bodies), "approving", enabled=not args.json) as bar:
        for path, body in zip(args.file, bodies):
            try:
                code = _emit(args, backend.request(args.cell, "approve", body))
            except BadInput as exc:
                raise BadInput(f"{path}: {exc}", field=exc.field) from None
            worst = max(worst, code)
            bar.advance()
    return worst


def cmd_robots(args, backend: Backend) -> int:
    from beatguard import robots as robot_files

    out = {"robots": [], "cells": []}
    for rid in robot_files.robot_ids():
        r = load_robot(rid)
        out["robots"].append({"id": rid, "name": r.name, "maker": r.maker, "joints": r.n_joints,
                              "convention": r.convention.label})  # fmt: skip
    for cid in robot_files.cell_ids():
        c = load_cell(cid)
        out["cells"].append({"id": cid, "description": c.description, "joints": c.n_joints,
                             "robots": [f"{r.name}:{r.robot.id}" for r in c.robots],
                             "loads": [f"{ld.robot}/{ld.name}" for ld in c.loads]})  # fmt: skip
    if args.json:
        print(json.dumps(out))
        return EXIT_VALID
    print("robots:")
    for r in out["robots"]:
        print(f"  {r['id']:<8} {r['maker']} {r['name']}, {r['joints']} joints, {r['convention']} DH")
    print("cells:")
    for c in out["cells"]:
        loads = ", ".join(c["loads"]) or "no loads"
        print(f"  {c['id']:<10} {c['joints']} joints ({', '.join(c['robots'])}; {loads}): {c['description']}")
    return EXIT_VALID


def cmd_info(args, backend: Backend) -> int:
    info = backend.request(args.cell, "info", _base_request(args))
    info.pop("request_id", None)
    if args.json:
        print(json.dumps(info))
        return EXIT_VALID
    print(f"{info['cell']}: {info['description']}")
    print(f"  margin {info['margin']} m, beat {info['beat']} s, {info['pairs']} pairs checked")
    for j in info["joints"]:
        lo, hi = j["range"]
        if j["type"] == "revolute":
            lo, hi, unit = math.degrees(lo), math.degrees(hi), "deg"
        else:
            unit = "m"
        print(f"  {j['name']:<10} {j['type']:<9} [{lo:.6g}, {hi:.6g}] {unit}")
    for shape in info["shapes"]:
        size = shape.get("radius", shape.get("half_extents", ""))
        print(f"  shape {shape['name']:<18} {shape['kind']:<8} {shape['role']:<9} {size}")
    return EXIT_VALID


def cmd_matrix(args, backend: Backend) -> int:
    cell = load_cell(args.cell)
    loads = _loads_arg(args)
    if loads is not None:
        cell = cell.with_loads(parse_loads(loads, cell, angle_unit="deg" if args.deg else "rad"))
    data = matrix_json(cell)
    if args.json:
        print(json.dumps(data))
        return EXIT_VALID
    names = data["shapes"]
    checked = {frozenset(p) for p in data["pairs"]}
    width = max(len(n) for n in names)
    print(f"{cell.id}: {len(checked)} pairs checked of {len(names) * (len(names) - 1) // 2} ('x' = checked)")
    print(" " * (width + 1) + "".join(f"{k % 100:>3}" for k in range(len(names))))
    for i, a in enumerate(names):
        row = "".join("  x" if frozenset((a, b)) in checked else ("  ." if i != k else "  -")
                      for k, b in enumerate(names))  # fmt: skip
        print(f"{a:<{width}} {row}   {i}")
    return EXIT_VALID


def _viz():
    try:
        from beatguard import viz
    except ImportError as exc:
        raise BadInput(f"pictures need the viz extra: pip install 'beatguard[viz]' ({exc})", field="viz") from None
    return viz


def cmd_render(args, backend: Backend) -> int:
    viz = _viz()
    cell = load_cell(args.cell)
    loads = _loads_arg(args)
    if loads is not None:
        cell = cell.with_loads(parse_loads(loads, cell, angle_unit="deg" if args.deg else "rad"))
    if (args.q is None) == (args.pose is None):
        raise BadInput("give exactly one of --q or --pose", field="q")
    if args.pose is not None:
        q = cell.pose(args.pose)
    else:
        from beatguard.service.requests import joint_vector

        q = joint_vector(cell, parse_state_text(args.q, "--q"), "--q", "deg" if args.deg else "rad")
    info = viz.render_pose(cell, q, args.output, views=tuple(args.views.split(",")))
    outcome.note(not info.colliding)
    print(f"{info.path}: " + ("; ".join(f"{a} - {b} {d * 1000:.1f} mm" for a, b, d in info.highlighted) or "no pairs"))
    return EXIT_VALID if not info.colliding else EXIT_INVALID


def _report(args, data: dict) -> None:
    if getattr(args, "report", None):
        viz = _viz()
        cell = load_cell(args.cell)
        loads = _loads_arg(args)
        if loads is not None:
            cell = cell.with_loads(parse_loads(loads, cell, angle_unit="deg" if args.deg else "rad"))
        files = viz.write_report(cell, data, args.report)
        print(f"report: {files['report']}", file=sys.stderr)


def cmd_serve(args, backend: Backend) -> int:
    from .server import ServiceConfig, serve

    for n in args.cells or []:
        load_cell(n)  # a bad cell name is bad input before anything opens
    if args.workers < 1:
        raise BadInput("--workers: expected at least 1", field="workers")
    config = ServiceConfig(cells=args.cells or [], listen=args.listen or ([] if args.config else [DEFAULT_LISTEN]),
                           connect=args.connect, zenoh_config=args.config, workers=args.workers)  # fmt: skip
    if args.instance:
        config.instance_id = args.instance
    return serve(config)


def cmd_router(args, backend: Backend) -> int:
    from .router import run_router

    return run_router(args.listen or ([] if args.config else ["tcp/127.0.0.1:7448"]), args.connect, args.config)


def cmd_bench(args, backend: Backend) -> int:
    if args.what == "detector":
        from beatguard.bench.detector import main as bench_main

        return bench_main(json_out=args.json, cell_id=args.cell, seconds=args.seconds)
    if args.what == "plan":
        from beatguard.bench.plan import main as bench_main

        return bench_main(json_out=args.json, time_limit=args.time_limit, regenerate=args.regenerate)
    if args.what == "service":
        from beatguard.bench.service import main as bench_main

        if not 1024 <= args.port <= 65533:
            raise BadInput(f"--port: expected a port in [1024, 65533], got {args.port}", field="port")
        return bench_main(json_out=args.json, port=args.port)
    raise BadInput(f"unknown benchmark {args.what!r}", field="bench")


REMOTE_COMMANDS = ()  # filled below: the commands that take --remote


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="beatguard", description="Collision checks for robot cells.")
    sub = parser.add_subparsers(dest="command", required=True)

    def cell_command(name: str, help_text: str, remote: bool = True) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text)
        p.add_argument("cell", help="built-in cell id (see `beatguard robots`) or path to a cell .toml")
        p.add_argument("--json", action="store_true", help="machine-readable output")
        p.add_argument("--loads", help="replace the cell's loads: JSON list (or a file holding it)")
        p.add_argument("--deg", action="store_true", help="angles in degrees (revolute joints, load rpy)")
        if remote:
            p.add_argument(
                "--remote",
                nargs="?",
                const=DEFAULT_LISTEN,
                metavar="ENDPOINT",
                help=f"ask a beatguard service over zenoh instead (default {DEFAULT_LISTEN})",
            )
            p.add_argument("--zenoh-config", help="zenoh JSON5 config for --remote (TLS, credentials)")
        return p

    p = cell_command("check", "check states for collisions and joint limits")
    p.add_argument("--q", help='joint values "v1,v2,..." (rad, or deg with --deg; prismatic in m)')
    p.add_argument("--q-file", help="file with one state per line (comma- or space-separated)")
    p.add_argument("--pose", help="a named pose of the cell file (`home` always exists)")
    p.add_argument("--explain", action="store_true", help="every pair's distance and relation, shapes")
    p.set_defaults(func=cmd_check)

    p = cell_command("plan", "plan a collision-free path with OMPL, time it with ruckig, approve it at the beat")
    p.add_argument("--start", required=True, help="start state (rad, or deg with --deg; prismatic in m)")
    p.add_argument("--goal", required=True, help="goal state")
    p.add_argument("--planner", default="RRTConnect", help="OMPL planner (RRTConnect, RRTstar, PRM, BITstar, KPIECE1, ...)")
    p.add_argument("--time-limit", type=float, default=1.0, help="planning time limit, s (default 1)")
    p.add_argument("--beat", type=float, help="working-beat interval, s (default: the cell's)")
    p.add_argument("--speed-scale", type=float, default=1.0, help="scale of the velocity limits, (0, 1]")
    p.add_argument("--seed", type=int, help="random seed (reported; same seed, same path)")
    p.add_argument("--out", help="also write the JSON result to this file (approve accepts it back)")
    p.add_argument("--report", metavar="DIR", help="write clearance.png, joints.png, worst.png, report.html (viz extra)")
    p.set_defaults(func=cmd_plan)

    p = cell_command("approve", "approve a waypoint path or a timed trajectory from a JSON file")
    p.add_argument(
        "file",
        nargs="+",
        help='JSON {"path": [[...], ...]} or {"trajectory": {"t": [...], "q": [[...], ...]}}; '
        "several files: one result each, in order",
    )
    p.add_argument("--beat", type=float, help="working-beat interval, s (default: the cell's)")
    p.add_argument("--speed-scale", type=float, default=1.0, help="for a path: scale of the velocity limits, (0, 1]")
    p.add_argument("--out", help="also write the JSON result to this file")
    p.add_argument("--report", metavar="DIR", help="write clearance.png, joints.png, worst.png, report.html (viz extra)")
    p.set_defaults(func=cmd_approve)

    p = cell_command("render", "draw the cell at a state, the contact highlighted (viz extra)", remote=False)
    p.add_argument("--q", help="joint values (rad, or deg with --deg)")
    p.add_argument("--pose", help="a named pose of the cell file")
    p.add_argument("-o", "--output", required=True, help="PNG file to write")
    p.add_argument("--views", default="front,side,top,iso", help="comma-separated: front, side, top, iso")
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("serve", help="serve checks, plans and approvals over zenoh")
    p.add_argument(
        "--cell", action="append", dest="cells", metavar="NAME", help="a cell to serve (repeatable; default: every built-in cell)"
    )
    p.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"zenoh endpoint to listen on (repeatable; default {DEFAULT_LISTEN})",
    )
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT", help="zenoh router or peer to join (repeatable)")
    p.add_argument("--config", help="zenoh JSON5 config file used as the base (TLS, access control)")
    p.add_argument("--workers", type=int, default=8, help="request worker threads (default 8)")
    p.add_argument("--instance", help="instance id (default: random)")
    p.set_defaults(func=cmd_serve)

    p = sub.add_parser("router", help="run a zenoh router (for joining services on several machines)")
    p.add_argument("--listen", action="append", metavar="ENDPOINT", help="default tcp/127.0.0.1:7448")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT")
    p.add_argument("--config", help="zenoh JSON5 config file used as the base")
    p.set_defaults(func=cmd_router)

    p = sub.add_parser("demo", help="check every built-in cell at each of its named poses")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_demo)

    cell_command("info", "joints, limits, shapes, loads and settings of a cell").set_defaults(func=cmd_info)
    cell_command("matrix", "print the collision matrix of a cell", remote=False).set_defaults(func=cmd_matrix)

    p = sub.add_parser("robots", help="list built-in robots and cells")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_robots)

    p = sub.add_parser("bench", help="benchmarks")
    p.add_argument("what", choices=["detector", "plan", "service"])
    p.add_argument("--json", action="store_true")
    p.add_argument("--cell", default="dual-ur5", help="detector: the cell to measure")
    p.add_argument("--seconds", type=float, default=1.0, help="detector: time budget per measured figure")
    p.add_argument("--time-limit", type=float, default=2.0, help="plan: planning time limit per problem, s")
    p.add_argument("--regenerate", action="store_true", help="plan: make a new problem suite first")
    p.add_argument("--port", type=int, default=7570, help="service: first of 3 loopback ports used (default 7570)")
    p.set_defaults(func=cmd_bench)
    return parser


REMOTE_COMMANDS = (cmd_check, cmd_plan, cmd_approve, cmd_info)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    backend = None
    outcome.reset()
    try:
        backend = Backend(args)
        code = args.func(args, backend)
        sys.stdout.flush()  # a closed pipe shows here at the latest, not at interpreter exit
        return code
    except KeyboardInterrupt:
        return 130
    except BadInput as exc:
        print(f"beatguard: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ServiceFailure as exc:
        print(f"beatguard: service error: {exc}", file=sys.stderr)
        return EXIT_INTERNAL
    except BrokenPipeError:  # output cut off: never 0 (see the module docstring)
        # Python's advice: point stdout at devnull so that the exit's flush cannot fail again.
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_INVALID if outcome.any_invalid() else outcome.EXIT_CUT_OFF
    except Exception as exc:  # fail closed: never exit 0 or 1 on an unexpected failure
        print(f"beatguard: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_INTERNAL
    finally:
        if backend is not None:
            backend.close()


def run() -> None:
    """Console entry point. Once main() has returned (its sessions closed, its files written),
    exit without interpreter finalization: that would only cost time (~60 ms of tearing down
    numba's compiled code) and, after OMPL was used, print its bindings' reference-leak warnings."""
    code = main()
    with contextlib.suppress(OSError, ValueError):
        sys.stdout.flush()
    with contextlib.suppress(OSError, ValueError):
        sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    run()
