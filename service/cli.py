"""The `beatguard` command line.

Exit status (the same list is in `beatguard --help` and README.md):

- 0: valid: every state checked is valid, the plan or trajectory is approved;
- 1: invalid: a collision or joint-limit violation, a rejection, or no path found;
- 2: bad input (arguments, files, cell ids): the message names the file and the field;
- 3: internal error, or a beatguard service that answered with an error (`busy`, `timeout`,
  `unavailable`, `internal`): never a verdict;
- 4: no beatguard service answered at the `--remote` endpoint (nothing accepts connections
  there, or nothing there serves the cell): never a verdict;
- 5: the service serves another cell under that id (`cell_mismatch`: a cell file's digest is
  not the service's; `--send-cell` has the file's own cell checked): never a verdict;
- 130: interrupted;
- 141: the output was cut off (a pipe its reader closed early, as `| head` does) and every
  state computed so far was valid; with an invalid one the status is 1. Never 0: the run stops at once.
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
from .jsontext import parse_json
from .statetext import decimal, fields, float_arg, int_arg, parse_state_text

Q_FILE_CHUNK = 5000  # states per request when checking a file (one request each, in order)

EXIT_VALID, EXIT_INVALID, EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_NO_SERVICE, EXIT_CELL_MISMATCH = 0, 1, 2, 3, 4, 5
EXIT_INTERRUPTED = 130
EXIT_STATUS_HELP = """exit status:
  0  valid: every state checked is valid, the plan or trajectory is approved
  1  invalid: a collision or joint-limit violation, a rejection, or no path found
  2  bad input: the message names the file and the field
  3  internal error, or a beatguard service that answered with an error (never a verdict)
  4  no beatguard service answered at the --remote endpoint, or it does not serve the cell (never a verdict)
  5  the service serves another cell under that id: the digests differ (never a verdict; --send-cell sends yours)
  130 interrupted
  141 output cut off (a pipe closed early) with every state computed so far valid (1 if one was not)"""
EXPLAIN_CLOSEST = 10  # clear pairs listed by --explain after the collisions (--all-pairs: every pair)


class ServiceFailure(Exception):
    """A remote request that got an error for an answer (exit status 3: never a verdict)."""


class NoService(Exception):
    """No beatguard service answered at the --remote endpoint (exit status 4: never a verdict)."""


class CellMismatch(Exception):
    """The service's cell of that id is not the caller's (exit status 5: never a verdict)."""


class Backend:
    """Where requests go: the in-process handlers, or a beatguard service over zenoh.
    Both take the same request objects and give the same reply objects."""

    def __init__(self, args) -> None:
        from beatguard.loading import is_path

        self.remote = getattr(args, "remote", None) if args.func in REMOTE_COMMANDS else None
        self.client = None
        self.send_cell = getattr(args, "send_cell", False)
        self._caller: dict[str, dict] = {}  # CELL -> what its requests carry of the caller's cell
        if getattr(args, "zenoh_config", None) is not None and not self.remote:
            raise BadInput("--zenoh-config: only with --remote (without it, nothing goes over zenoh)", field="zenoh-config")
        if self.send_cell and not (self.remote and is_path(args.cell)):
            raise BadInput("--send-cell: only with --remote and a cell file (it sends that file's cell to be checked)",
                           field="send-cell")  # fmt: skip
        if self.remote:
            from .client import Client, RemoteError

            self._remote_error = RemoteError
            config_file = getattr(args, "zenoh_config", None)
            if config_file is not None:
                _read_text(config_file, f"--zenoh-config: {config_file}", "zenoh-config")
            try:
                self.client = Client(self.remote, zenoh_config_file=config_file)
            except RemoteError as exc:
                if exc.code == "bad_config":
                    flag = "--zenoh-config" if exc.field == "zenoh_config" else "--remote"
                    raise BadInput(f"{flag}: {exc.message}", field=flag.lstrip("-")) from None
                if exc.code == "unreachable":
                    raise NoService(exc.message) from None
                raise ServiceFailure(str(exc)) from None

    def cell_id(self, cell_arg: str) -> str:
        """The id CELL stands for: the `[cell] name` of a file (docs/ROBOT_FORMAT.md), a built-in
        cell's id; with --remote, a name that is not a path is the service's id as given."""
        from beatguard.loading import CELL_ID, RESERVED_CELL_IDS, is_path

        if self.client is None or is_path(cell_arg):
            return load_cell(cell_arg).id
        if not CELL_ID.fullmatch(cell_arg) or cell_arg in RESERVED_CELL_IDS:
            raise BadInput(f"cell: {cell_arg!r} is not a valid cell id (docs/ROBOT_FORMAT.md)", field="cell")
        return cell_arg

    def request(self, cell_arg: str, op: str, body: dict) -> dict:
        reply = self._request(cell_arg, op, body)
        outcome.note_reply(op, reply)  # before anything is printed: the exit status of a cut-off output
        return reply

    def caller_cell(self, cell_arg: str) -> dict:
        """What a remote request about CELL carries of the caller's cell: for a cell file, its
        digest (always: the service must hold that cell, or answer cell_mismatch), and with
        --send-cell the cell itself (sentcell.definition_of); nothing for a service's cell id."""
        from beatguard.loading import is_path

        from .sentcell import definition_of, digest_of

        if cell_arg not in self._caller:
            extra = {}
            if is_path(cell_arg):
                extra["cell_digest"] = digest_of(load_cell(cell_arg))
                if self.send_cell:
                    extra["cell_definition"] = definition_of(cell_arg)
            self._caller[cell_arg] = extra
        return self._caller[cell_arg]

    def _request(self, cell_arg: str, op: str, body: dict) -> dict:
        if self.client is None:
            from .handlers import handle

            cell = load_cell(cell_arg)
            if op != "info":
                tell_notices(cell)
            return handle(cell, op, body)[0]
        cell_id = self.cell_id(cell_arg)
        try:
            return self.client.request(cell_id, op, {**body, **self.caller_cell(cell_arg)})
        except self._remote_error as exc:
            if exc.code in ("bad_request", "too_large"):
                raise BadInput(exc.message, field=exc.field) from None
            if exc.code == "unknown_cell":
                raise NoService(f"the beatguard service at {self.remote} does not serve the cell {cell_id!r}: "
                                f"{exc.message}") from None  # fmt: skip
            if exc.code == "cell_mismatch":
                raise CellMismatch(f"the beatguard service at {self.remote} serves another cell {cell_id!r} than "
                                   f"{cell_arg}: its digest is {exc.digests.get('cell_digest')}, the file's "
                                   f"{exc.digests.get('caller_cell_digest')}; nothing was checked (--send-cell has "
                                   "the file's cell checked)") from None  # fmt: skip
            if exc.code == "no_reply":
                raise NoService(f"no beatguard service answered at {self.remote} for {cell_id}/{op}: nothing there "
                                f"serves the cell {cell_id!r}, access was denied, or the service stopped") from None  # fmt: skip
            raise ServiceFailure(str(exc)) from None

    def close(self) -> None:
        if self.client is not None:
            self.client.close()


_told: set[str] = set()


def tell_notices(cell) -> None:
    """The cell's notices (`model.cell_notices`: paper geometry, overlapping static pairs) on
    stderr, once per cell file and process."""
    from beatguard.model import cell_notices

    if cell.file in _told:
        return
    _told.add(cell.file)
    for line in cell_notices(cell):
        print(f"beatguard: note: cell {cell.id!r}: {line}", file=sys.stderr)


def _read_text(path: str, label: str, field: str) -> str:
    """The UTF-8 text of a file; BadInput starting with `label` when it cannot be read."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise BadInput(f"{label}: no such file", field=field) from None
    except IsADirectoryError:
        raise BadInput(f"{label}: is a directory, not a file", field=field) from None
    except OSError as exc:
        raise BadInput(f"{label}: cannot read: {exc.strerror}", field=field) from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise BadInput(f"{label}: not UTF-8 text (byte 0x{data[exc.start]:02x} on line {line})", field=field) from None


def _loads_arg(args):
    """--loads: a JSON list, or a file holding one; None when not given. Text that starts like
    JSON is JSON; otherwise an existing path is read, and anything else must be JSON. Read by
    the service's strict reader (`jsontext`): errors name `loads[i].key`."""
    text = getattr(args, "loads", None)
    if text is None:
        return None
    looks_json = text.lstrip().removeprefix("\ufeff").startswith(("[", "{"))
    if not looks_json and text and Path(text).exists():
        label = f"--loads: {text}"
        return parse_json(_read_text(text, label, "loads"), "loads", label, root="loads")
    try:
        return parse_json(text, "loads", "--loads", root="loads")
    except BadInput:
        if looks_json:
            raise
        raise BadInput(f"--loads: no such file: {text!r} (and not a JSON list of loads either)", field="loads") from None


def _cell_with_loads(args):
    """The local cell of CELL with --loads (when given) in place of its own loads."""
    cell = load_cell(args.cell)
    loads = _loads_arg(args)
    if loads is not None:
        cell = cell.with_loads(parse_loads(loads, cell, angle_unit="deg" if args.deg else "rad"))
    return cell


def _check_output(path: str | None, flag: str, *, directory: bool = False) -> None:
    """Refuse an output file (or folder, created when missing) that cannot be written, before any work is done."""
    if path is None:
        return
    field = flag.lstrip("-")
    target = Path(path)
    if directory:
        if target.exists() and not target.is_dir():
            raise BadInput(f"{flag}: {path} exists and is not a directory", field=field)
        existing = target
        while not existing.exists() and existing != existing.parent:
            existing = existing.parent
        if not existing.is_dir():
            raise BadInput(f"{flag}: cannot create {path}: {existing} is not a directory", field=field)
    else:
        if target.is_dir():
            raise BadInput(f"{flag}: {path} is a directory; give a file name", field=field)
        existing = target.parent
        if not existing.is_dir():
            raise BadInput(f"{flag}: cannot write {path}: no directory {existing}", field=field)
    if not os.access(existing, os.W_OK):
        raise BadInput(f"{flag}: cannot write {path}: {existing} is not writable", field=field)


def _base_request(args) -> dict:
    body = {"units": "deg" if getattr(args, "deg", False) else "rad"}
    loads = _loads_arg(args)
    if loads is not None:
        body["loads"] = loads
    return body


def _fmt_m(x: float | None) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.4f} m"


def _pair_line(p: dict, margin: float) -> str:
    warn = 0 if p["distance"] is not None and p["distance"] >= margin else 1
    return f"{p['a']} and {p['b']}: {p['relation']}, distance {_fmt_m(p['distance'])}, WARN {warn}"


def _print_pairs(data: dict, all_pairs: bool) -> None:
    """--explain: the pairs below the margin, then the closest clear ones; --all-pairs: every pair in matrix order."""
    pairs, margin = data.get("pairs", []), data["margin"]
    if all_pairs:
        print(f"  every pair, in collision-matrix order ({len(pairs)}):")
        for p in pairs:
            print(f"    {_pair_line(p, margin)}")
        return
    by_distance = sorted(pairs, key=lambda p: -math.inf if p["distance"] is None else p["distance"])
    seen = set()  # a link of several shapes: its closest shape pair stands for the pair of links
    by_distance = [p for p in by_distance if (p["a"], p["b"]) not in seen and not seen.add((p["a"], p["b"]))]
    below = [p for p in by_distance if p["distance"] is None or p["distance"] < margin]
    clear = by_distance[len(below) :]
    print(f"  pairs below the margin {margin} m: {len(below)}")
    for p in below:
        print(f"    {_pair_line(p, margin)}")
    print(f"  closest clear pairs ({min(EXPLAIN_CLOSEST, len(clear))} of {len(clear)}):")
    for p in clear[:EXPLAIN_CLOSEST]:
        print(f"    {_pair_line(p, margin)}")
    if len(clear) > EXPLAIN_CLOSEST:
        print(f"  {len(clear) - EXPLAIN_CLOSEST} more clear pairs: --all-pairs lists all {len(pairs)} in matrix order")


def _print_verdict(data: dict, explain: bool, all_pairs: bool = False, line: str | None = None) -> None:
    """The summary line (after `line`, `FILE:LINE: ` of a --q-file state, when given)."""
    head = data["status"].upper().replace("_", " ")
    closest = data["closest"]
    where = f" ({closest['a']} - {closest['b']}, {closest['relation']})" if closest else ""
    print(f"{line + ': ' if line else ''}{data['cell']}: {head}  min distance {_fmt_m(data['min_distance'])}{where}  "
          f"margin {data['margin']} m, {data['pairs_checked']} pairs, {data['elapsed_us']:.0f} us")  # fmt: skip
    for c in data["collisions"]:
        print(f"  collision: {c['a']} and {c['b']}: {c['relation']}, distance {c['distance']:.4f} m")
    for v in data["joint_limit_violations"]:
        lo, hi = v["range"]
        print(f"  joint limit: {v['joint']} = {v['value']:.6g} outside [{lo:.6g}, {hi:.6g}]")
    if explain:
        _print_pairs(data, all_pairs)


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
            for lines, q in states.blocks():
                if args.deg:
                    q = np.where(cell.revolute_mask, np.radians(q), q)
                done = 0  # states of the block reported so far
                for report in reporter.reports(q):
                    outcome.note(report.all_valid)  # before printing: the status of a cut-off output
                    valid = valid and report.all_valid
                    if args.json:
                        sys.stdout.flush()
                        sys.stdout.buffer.write(reporter.json_bytes(report))
                    else:
                        for k, data in enumerate(reporter.dicts(report)):
                            _show_verdict(args, data, f"{args.q_file}:{lines[done + k]}")
                    done += len(report.states)
                    bar.advance(len(report.states))
            return EXIT_VALID if valid else EXIT_INVALID
        size = MAX_EXPLAIN_STATES if args.explain else Q_FILE_CHUNK
        for lines, q in states.blocks():
            for first in range(0, len(q), size):
                chunk = q[first : first + size]
                try:
                    reply = backend.request(args.cell, "check", {**body, "states": chunk.tolist()})
                except BadInput as exc:
                    if exc.index is None:
                        raise BadInput(f"{args.q_file}: lines {lines[first]}-{lines[first + len(chunk) - 1]}: {exc}",
                                       field="q-file") from None  # fmt: skip
                    raise BadInput(f"{args.q_file}:{lines[first + exc.index]}: {exc.detail}", field="q-file") from None
                for k, data in enumerate(reply["results"]):
                    data = {**data, "cell_digest": reply["cell_digest"]}  # per state, as checked here
                    valid = valid and data["valid"]
                    _show_verdict(args, data, f"{args.q_file}:{lines[first + k]}")
                bar.advance(len(chunk))
    return EXIT_VALID if valid else EXIT_INVALID


def cmd_check(args, backend: Backend) -> int:
    args.explain = args.explain or args.all_pairs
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
        _show_verdict(args, data)
    return EXIT_VALID if all(d["valid"] for d in results) else EXIT_INVALID


def _show_verdict(args, data: dict, line: str | None = None) -> None:
    """One state's verdict on stdout: its JSON line (--json), or the text summary (after
    `line`, the `FILE:LINE` of a --q-file state)."""
    if args.json:
        print(json.dumps(data))
    else:
        _print_verdict(data, args.explain, args.all_pairs, line)


# The pair each of the paper's Tables 2 and 3 reports as colliding, in each built-in cell's shape
# names (docs/ROBOTS.md). Table 2 is self-collision: the paper checks it without the loads.
PAPER_PAIRS = {
    "paper-table2": {
        "sr5a": ("arm/L3", "arm/L7"),
        "sr10c": ("arm/L1", "arm/L6"),
        "dual-ur5": ("left/wrist_3_link", "right/wrist_3_link"),  # the paper's L6 (the flange link)
        "dual-ur5-paper": ("left/L6", "right/L6"),
        "zu3-g10": ("zu3/L6", "g10/L4"),
        "zu3-g10-paper": ("zu3/L7", "g10/L4"),  # the paper's Zu3 "L6" (P6-P7) is L7 there
    },
    "paper-table3": {
        "sr5a": ("arm/L5", "arm/load"),
        "sr10c": ("arm/L2", "arm/load"),  # the paper's "L1" (P1-P2)
        "dual-ur5": ("right/forearm_link", "left/ball"),  # the paper's L3
        "dual-ur5-paper": ("right/L3", "left/ball"),
        "zu3-g10": ("zu3/load", "g10/ball"),
        "zu3-g10-paper": ("zu3/ball", "g10/load"),
    },
}
WITHOUT_LOADS = ("paper-table2",)


def cmd_demo(args, backend: Backend) -> int:
    """Every built-in cell at `home` and at each named pose (the paper's colliding poses), with
    the pair the paper reports beside the verdict."""
    from beatguard import robots as robot_files

    for cell_id in robot_files.cell_ids():
        cell = load_cell(cell_id)
        for name in ["home"] + [n for n, _ in cell.poses]:
            body = {"pose": name, **({"loads": []} if name in WITHOUT_LOADS else {})}
            data = backend.request(cell_id, "check", {**body, "explain": True})
            paper = PAPER_PAIRS.get(name, {}).get(cell_id)
            found = paper is not None and any({c["a"], c["b"]} == set(paper) for c in data["collisions"])
            if args.json:
                extra = {"loads": "none" if "loads" in body else "cell"}
                if paper is not None:
                    extra |= {"paper_pair": list(paper), "paper_pair_found": found}
                print(json.dumps({"pose": name, **extra, **data}))
                continue
            closest = data["closest"]
            pair = f"{closest['a']} - {closest['b']} ({closest['relation']})" if closest else "no pairs"
            loads = " (no loads)" if "loads" in body else ""
            print(f"{cell_id:<14} {name + loads:<24} {data['status'].upper():<12} "
                  f"min {_fmt_m(data['min_distance']):>10}  {pair}, {len(data['collisions'])} pair(s) below "
                  f"{data['margin']} m, {data['elapsed_us']:.0f} us")  # fmt: skip
            if paper is not None:
                verdict = "among the pairs found" if found else "NOT among the pairs found"
                print(f"{'':<14} {'':<24} paper: {paper[0]} - {paper[1]}: {verdict}")
    return EXIT_INVALID if outcome.any_invalid() else EXIT_VALID  # the paper's poses collide: 1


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
        print(f"  {waypoints}{traj['duration']:.3f} s, {len(traj['t'])} samples at {traj['beat']} s; "
              f"min distance {_fmt_m(data['min_distance'])}{where}; certified: {data['certified']}"
              f"{_MOTION.get(traj.get('interpolation'), '')}")  # fmt: skip
    if data.get("approval_id"):
        print(f"  approval_id {data['approval_id']}")
    if data.get("violation"):
        from .schema import violation_text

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
    _check_output(args.out, "--out")
    _check_output(args.report, "--report", directory=True)
    if args.report:
        _viz()


def _state_or_pose(text: str, flag: str) -> list[float] | str:
    """--start / --goal: joint values, or the name of a pose of the cell (`home`, a `[poses]`
    name), which the request carries as its name (the service resolves it, as `check --pose`):
    one field that is a name and not a number."""
    from beatguard.loading import NAME

    parts = fields(text)
    if len(parts) == 1 and decimal(parts[0][1]) is None and NAME.fullmatch(parts[0][1]):
        return parts[0][1]
    return parse_state_text(text, flag)


def cmd_plan(args, backend: Backend) -> int:
    _check_plan_outputs(args)
    body = {**_base_request(args), "start": _state_or_pose(args.start, "--start"),
            "goal": _state_or_pose(args.goal, "--goal"), "planner": args.planner, "time_limit": args.time_limit,
            "beat": args.beat, "speed_scale": args.speed_scale, "seed": args.seed}  # fmt: skip
    if args.stop_at_waypoints:
        body["stop_at_waypoints"] = True
    return _emit(args, backend.request(args.cell, "plan", body), backend.cell_id(args.cell))


def _approve_body(args, path: str) -> dict:
    data = parse_json(_read_text(path, path, "file"), "file", path)
    if not isinstance(data, dict):
        raise BadInput(f'{path}: expected a JSON object with "path" or "trajectory"', field="file")
    body = dict(data)
    body.pop("cell_digest", None)  # a plan's output names the cell it was made on: CELL decides here
    for key, value in (("beat", args.beat), ("speed_scale", args.speed_scale), ("loads", _loads_arg(args)),
                       ("interpolation", args.interpolation)):  # fmt: skip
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
    bodies = [_approve_body(args, path) for path in args.file]  # every file is read before any is approved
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


def cmd_robots(args, backend: Backend) -> int:
    from beatguard import robots as robot_files

    out = {"robots": [], "cells": []}
    for rid in robot_files.robot_ids():
        r = load_robot(rid)
        out["robots"].append({"id": rid, "name": r.name, "maker": r.maker, "joints": r.n_joints,
                              "convention": r.convention.label, "geometry": r.geometry.value})  # fmt: skip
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
        print(f"  {r['id']:<10} {r['maker']} {r['name']}, {r['joints']} joints, {r['convention']} DH, {r['geometry']} geometry")
    print("cells:")
    for c in out["cells"]:
        loads = ", ".join(c["loads"]) or "no loads"
        print(f"  {c['id']:<15} {c['joints']} joints ({', '.join(c['robots'])}; {loads}): {c['description']}")
    return EXIT_VALID


def cmd_info(args, backend: Backend) -> int:
    info = backend.request(args.cell, "info", _base_request(args))
    info.pop("request_id", None)
    if args.json:
        print(json.dumps(info))
        return EXIT_VALID
    print(f"{info['cell']}: {info['description']}")
    print(f"  margin {info['margin']} m, beat {info['beat']} s, {info['pairs']} pairs checked")
    for r in info["robots"]:
        print(f"  robot {r['name']}: {r['model']}, {r['joints']} joints, {r.get('geometry', 'unverified')} geometry")
    for j in info["joints"]:
        lo, hi = j["range"]
        if j["type"] == "revolute":
            lo, hi, unit = math.degrees(lo), math.degrees(hi), "deg"
        else:
            unit = "m"
        print(f"  {j['name']:<10} {j['type']:<9} [{lo:.6g}, {hi:.6g}] {unit}")
    for shape in info["shapes"]:
        if "radius" in shape:
            size = f"radius {shape['radius']:.6g} m"
        elif "vertices" in shape:
            size = f"{shape['vertices']} vertices"
        elif "half_extents" in shape:
            size = "size " + " x ".join(f"{2 * h:.6g}" for h in shape["half_extents"]) + " m"
        else:
            size = ""
        name = shape["name"] + (f" [{shape['part']}]" if "part" in shape else "")
        print(f"  shape {name:<18} {shape['kind']:<8} {shape['role']:<9} {size}".rstrip())
    for pair in info.get("static_pairs", []):
        d = "null" if pair["distance"] is None else f"{pair['distance']:.6g} m"
        print(f"  static {pair['a']} - {pair['b']}: {d} (not checked: nothing moves them)")
    revolute = [j["type"] == "revolute" for j in info["joints"]]
    units = "deg" if all(revolute) else ("m" if not any(revolute) else "deg for revolute joints, m for prismatic")
    print(f"  poses ({units}):")
    for name, values in info.get("poses", {}).items():  # a service before poses were in info has none
        shown = ", ".join(f"{math.degrees(v) if rev else v:.6g}" for v, rev in zip(values, revolute))
        print(f"    {name:<20} {shown}")
    return EXIT_VALID


def cmd_matrix(args, backend: Backend) -> int:
    cell = _cell_with_loads(args)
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
    static = data["static_pairs"]
    if static:
        print(f"static pairs, not checked (nothing moves them relative to each other): {len(static)}")
        for pair in static:
            d = "null" if pair["distance"] is None else f"{pair['distance']:.6g} m"
            print(f"  {pair['a']} - {pair['b']}: {d}")
    return EXIT_VALID


def _viz():
    try:
        from beatguard import viz
        from beatguard.viz import render, report  # noqa: F401  (matplotlib: the viz extra)
    except ImportError as exc:
        raise BadInput(f"pictures need the viz extra: pip install 'beatguard[viz]' ({exc})", field="viz") from None
    return viz


def _mesh_overlays(args, cell, viz) -> tuple:
    """--mesh [ROBOT/FRAME=]FILE (repeatable): meshes drawn faintly under the shapes, in that
    frame of a robot instance (a frame of its robot file: an index, or a name of a URDF-form
    robot) or in the world, times --mesh-scale."""
    if not args.mesh:
        return ()
    if not (math.isfinite(args.mesh_scale) and args.mesh_scale > 0.0):
        raise BadInput(f"--mesh-scale: expected a positive number, got {args.mesh_scale}", field="mesh-scale")
    mesh = _importer("mesh")
    out = []
    for spec in args.mesh:
        where, _, file = spec.rpartition("=")
        robot, frame, fold = None, 0, None
        if where:
            robot, slash, frame_text = where.partition("/")
            if not slash or not robot or not frame_text:
                raise BadInput(f"--mesh: {spec!r}: expected FILE or ROBOT/FRAME=FILE", field="mesh")
            try:
                cell.frame_index(robot, 0)  # the instance exists
                if frame_text.isdigit():
                    frame = int(frame_text)
                    cell.frame_index(robot, frame)
                else:  # a named frame: its moving frame, and its pose there
                    frame, fold = next(r.robot for r in cell.robots if r.name == robot).frame(frame_text)
            except BadInput as exc:
                raise BadInput(f"--mesh: {spec!r}: {exc}", field="mesh") from None
        vertices, faces = mesh.load_mesh(file, args.mesh_scale, label=f"--mesh: {file}")
        if fold is not None:
            m = fold.matrix()
            vertices = vertices @ m[:3, :3].T + m[:3, 3]
        out.append(viz.MeshOverlay(robot, frame, vertices, faces))
    return tuple(out)


def _cover_overlays(args, cell, viz) -> tuple:
    """--meshes / --available-meshes: every link's recorded covers (what its shape was fitted to)
    drawn faintly under it; a missing mesh file is an error, or with --available-meshes a note."""
    if not (args.meshes or args.available_meshes):
        return ()
    overlays, notes = viz.cover_overlays(cell, skip_missing=args.available_meshes)
    for note in notes:
        print(f"beatguard: {note}", file=sys.stderr)
    if not overlays and not notes:
        print(f"beatguard: no link of cell {cell.id!r} records covers (robot files written by `beatguard import urdf` "
              "do): no meshes drawn", file=sys.stderr)  # fmt: skip
    return overlays


def cmd_render(args, backend: Backend) -> int:
    viz = _viz()
    cell = _cell_with_loads(args)
    _check_output(args.output, "--output")
    if (args.q is None) == (args.pose is None):
        raise BadInput("give exactly one of --q or --pose", field="q")
    if args.pose is not None:
        q = cell.pose(args.pose)
    else:
        from beatguard.service.requests import joint_vector

        q = joint_vector(cell, parse_state_text(args.q, "--q"), "--q", "deg" if args.deg else "rad")
    views = tuple(v.strip() for v in args.views.split(",") if v.strip())
    meshes = _mesh_overlays(args, cell, viz) + _cover_overlays(args, cell, viz)
    try:
        info = viz.render_pose(cell, q, args.output, views=views, meshes=meshes)
    except OSError as exc:
        raise BadInput(f"--output: cannot write {args.output}: {exc.strerror}", field="output") from None
    outcome.note(info.valid)
    print(f"{info.path}: " + ("; ".join(f"{a} - {b} {d * 1000:.1f} mm" for a, b, d in info.highlighted) or "no pairs"))
    return EXIT_VALID if info.valid else EXIT_INVALID  # a joint outside its range is invalid too


def _remote_verdicts(args, backend: Backend, cell):
    """--remote: the view's verdict source, `check` requests to the service (`Backend.request`:
    its errors are the CLI's), each carrying the digest of the cell drawn here (the service
    answers cell_mismatch for another cell: exit 5), and a dict holding the service's digest."""
    from .schema import verdict_from_json
    from .sentcell import digest_of

    base = {**_base_request(args), "cell_digest": digest_of(load_cell(args.cell))}  # the base cell's, as sent by check
    degrees = base["units"] == "deg"
    seen = {}

    def verdict_of(q):
        q = np.where(cell.revolute_mask, np.degrees(q), q) if degrees else np.asarray(q)
        reply = backend.request(args.cell, "check", {**base, "q": q.tolist()})
        seen["cell_digest"] = reply["cell_digest"]
        return verdict_from_json(reply)

    return verdict_of, seen


def cmd_view(args, backend: Backend) -> int:
    """Serve the cell's 3D page (viz/view.py) until interrupted, or for --seconds; with
    --remote, the verdicts are the service's (the cell is drawn from CELL here)."""
    import time

    try:
        from beatguard.viz import view
    except ImportError as exc:
        raise BadInput(f"the 3D view needs the view extra: pip install 'beatguard[view]' ({exc})", field="view") from None
    if not 1 <= args.port <= 65535:
        raise BadInput(f"--port: expected 1..65535, got {args.port}", field="port")
    if args.seconds is not None and not args.seconds > 0:
        raise BadInput(f"--seconds: expected > 0, got {args.seconds:g}", field="seconds")
    if args.plan is not None and args.approve is not None:
        raise BadInput("give at most one of --plan or --approve", field="plan")
    if args.q is not None and args.pose is not None:
        raise BadInput("give at most one of --q or --pose", field="q")
    remote = backend.client is not None
    if remote and (args.plan is not None or args.approve is not None):
        raise BadInput("--plan/--approve: not with --remote (a motion is approved and played back here)", field="remote")
    try:
        cell = _cell_with_loads(args)
    except BadInput as exc:
        if not remote:
            raise
        raise BadInput(f"{exc} (with --remote the cell is drawn here: give a built-in cell id or the cell's file)",
                       field=exc.field) from None  # fmt: skip
    if args.pose is not None:
        q = cell.pose(args.pose)
    elif args.q is not None:
        from beatguard.service.requests import joint_vector

        q = joint_vector(cell, parse_state_text(args.q, "--q"), "--q", "deg" if args.deg else "rad")
    else:
        q = cell.home
    approval = None
    motion = args.plan if args.plan is not None else args.approve
    if motion is not None:
        from .handlers import approval_of

        args.beat = args.speed_scale = args.interpolation = None
        body = _approve_body(args, motion)
        try:
            cell, _, approval, _ = approval_of(cell, body)
        except BadInput as exc:
            raise BadInput(f"{motion}: {exc}", field=exc.field) from None
        q = approval.q[0]
    from .sentcell import digest_of

    verdict_of, source, digest = None, None, digest_of(cell)
    if remote:
        verdict_of, seen = _remote_verdicts(args, backend, cell)
        first = verdict_of(np.asarray(q, dtype=np.float64))  # no page before the service has answered (exit 3, 4 or 5)
        digest, source = seen["cell_digest"], f"the beatguard service at {backend.remote}"
    geometry = ", ".join(f"{r.name}: {r.robot.geometry.value}" for r in cell.robots)
    try:
        with contextlib.redirect_stdout(sys.stderr):  # viser's banner: stdout is this command's one line
            server, page = view.serve(cell, q, approval=approval, host=args.host, port=args.port, digest=digest,
                                      geometry=geometry, verdict_of=verdict_of, source=source)  # fmt: skip
    except OSError as exc:
        raise BadInput(f"--host/--port: cannot serve on {args.host}:{args.port}: {exc.strerror or exc}", field="port") from None
    try:
        url = f"http://{server.get_host()}:{server.get_port()}/"
        if server.get_port() != args.port:
            print(f"beatguard view: port {args.port} is taken, serving on {server.get_port()}", file=sys.stderr)
        if args.host not in ("127.0.0.1", "localhost", "::1"):
            print(f"beatguard view: serving on {args.host}: the page is reachable from other machines", file=sys.stderr)
        shown = page.shown.verdict if not remote else first
        what = (f"{shown.status.name.lower()}, minimum {shown.min_distance * 1e3:.1f} mm" if approval is None else
                f"motion {approval.status.value}, {approval.duration:.3f} s")  # fmt: skip
        if remote:
            what += f"; verdicts from {source}, cell digest {digest}"
        if args.json:  # one object: where the page is and what it shows first
            line = {"cell": cell.id, "url": url, "cell_digest": digest, "remote": backend.remote, "status": shown.status.label,
                    "min_distance": shown.min_distance if math.isfinite(shown.min_distance) else None,
                    "motion": None if approval is None else approval.status.value}  # fmt: skip
            print(json.dumps(line), flush=True)
        else:
            print(f"{cell.id}: {url} ({what}); Ctrl-C stops", flush=True)
        if not args.no_browser:
            import webbrowser

            with contextlib.suppress(Exception):
                webbrowser.open(url)
        end = None if args.seconds is None else time.monotonic() + args.seconds
        while end is None or time.monotonic() < end:
            time.sleep(0.2 if end is None else max(0.0, min(0.2, end - time.monotonic())))
    finally:
        with contextlib.redirect_stdout(sys.stderr):
            server.stop()
    return EXIT_VALID


def _importer(module: str):
    """beatguard.importer.<module>; BadInput when the import extra (trimesh, yourdfpy) is missing."""
    import importlib

    try:
        return importlib.import_module(f"beatguard.importer.{module}")
    except ImportError as exc:
        raise BadInput(f"importing needs the import extra: pip install 'beatguard[import]' ({exc})", field="import") from None


def cmd_import_mesh(args, backend: Backend) -> int:
    mesh = _importer("mesh")
    _check_output(args.output, "--output")
    if not (math.isfinite(args.scale) and args.scale > 0.0):
        raise BadInput(f"--scale: expected a positive number, got {args.scale}", field="scale")
    from beatguard.loading import NAME_RULE, name_problem

    name = args.name if args.name is not None else Path(args.mesh).stem
    if name_problem(name):
        given = "" if args.name is not None else " (no --name given: the file name)"
        raise BadInput(f"--name: {name!r}{given} is not an obstacle name ({NAME_RULE})", field="name")
    if args.shape != "hull" and args.max_vertices is not None:
        raise BadInput("--max-vertices: only with --as hull", field="max-vertices")
    limit = 32 if args.max_vertices is None else args.max_vertices
    if args.shape == "hull" and not 4 <= limit <= 64:
        raise BadInput(f"--max-vertices: expected 4..64, got {limit}", field="max-vertices")
    vertices = mesh.load_vertices(args.mesh, args.scale)
    digest = mesh.sha256_of(args.mesh)
    if args.shape == "hull":
        text = mesh.hull_entry(vertices, limit, name=name, source=Path(args.mesh).name, digest=digest, scale=args.scale)
        summary = f"hull {name!r}"
    else:
        fit = mesh.fit_vertices(vertices, args.shape)
        text = mesh.obstacle_entry(fit, name=name, source=Path(args.mesh).name, digest=digest, scale=args.scale,
                                   angle_unit=args.angle_unit)  # fmt: skip
        summary = f"{fit.kind} {name!r}, volume {fit.volume_ratio:.3f} x the convex hull's"
    if args.output is None:
        print(text, end="")
        return EXIT_VALID
    try:
        Path(args.output).write_text(text)
    except OSError as exc:
        raise BadInput(f"--output: cannot write {args.output}: {exc.strerror}", field="output") from None
    print(f"{args.output}: {summary}", file=sys.stderr)
    return EXIT_VALID


def cmd_import_urdf(args, backend: Backend) -> int:
    urdf = _importer("urdf")
    _check_output(args.output, "--output")
    packages = {}
    for spec in args.package:
        name, sep, folder = spec.partition("=")
        if not sep or not name or not folder:
            raise BadInput(f"--package: {spec!r}: expected NAME=DIR", field="package")
        packages[name] = folder
    shapes = {}
    for spec in args.shape:
        link, sep, kind = spec.partition("=")
        if not sep or kind not in ("capsule", "box", "sphere", "cylinder"):
            raise BadInput(f"--shape: {spec!r}: expected LINK=capsule|box|sphere|cylinder", field="shape")
        shapes[link] = kind
    text = args.max_shapes.strip()
    if not (text.isascii() and text.isdigit() and int(text) >= 1):
        raise BadInput(f"--max-shapes: expected a whole number >= 1, got {args.max_shapes!r}", field="max_shapes")
    imported = urdf.import_urdf(args.urdf, srdf=args.srdf, package_dirs=args.package_dir, packages=packages, shapes=shapes,
                                flange=args.flange, name=args.name, output=args.output, max_shapes=int(text), workers=None,
                                on_warning=lambda m: print(f"{args.urdf}: warning: {m}", file=sys.stderr))  # fmt: skip
    output = Path(args.output)
    partial = output.with_name(output.name + ".partial")
    try:
        partial.write_text(imported.text)
        try:
            load_robot(partial)  # the file loads, or nothing is written
        except BadInput as exc:
            raise BadInput(f"the robot file made from {args.urdf} does not load: {exc}", field="urdf") from None
        partial.replace(output)
    except OSError as exc:
        raise BadInput(f"--output: cannot write {args.output}: {exc.strerror}", field="output") from None
    finally:
        partial.unlink(missing_ok=True)
    print(imported.table())
    print(f"{args.output}: {imported.n_shapes} shapes on {len(imported.fits)} links (at most {imported.max_shapes} per link), "
          f"root {imported.root!r}, flange {imported.flange!r} ({imported.flange_reason})", file=sys.stderr)  # fmt: skip
    touching = _self_collisions_at_home(output)
    if touching:
        print(f"{args.output}: note: at its home pose the robot collides with itself: {'; '.join(touching)}. Links that "
              "touch by construction are left out by the robot's MoveIt SRDF (--srdf, its disable_collisions) or by "
              "[collision] allow in the robot file", file=sys.stderr)  # fmt: skip
    return EXIT_VALID


def _self_collisions_at_home(robot_file: Path) -> list[str]:
    """The pairs of a robot file's links closer than the margin at its home pose, the robot alone
    (no platform, no loads), as "a - b (distance m)"."""
    import tempfile

    from beatguard import check

    with tempfile.TemporaryDirectory() as folder:
        cell_file = Path(folder) / "alone.toml"
        cell_file.write_text('[cell]\nname = "alone"\n[platform]\nenabled = false\n[[robots]]\nname = "robot"\n'
                             f"model = {json.dumps(str(robot_file.resolve()))}\n")  # fmt: skip
        cell = load_cell(cell_file)
        verdict = check(cell, cell.home)
    return [f"{p.a.split('/', 1)[1]} - {p.b.split('/', 1)[1]} ({p.distance:.4f} m)" for p in verdict.collisions]


def _report(args, data: dict) -> None:
    if getattr(args, "report", None):
        viz = _viz()
        try:
            files = viz.write_report(_cell_with_loads(args), data, args.report)
        except OSError as exc:
            raise BadInput(f"--report: cannot write {args.report}: {exc.strerror}", field="report") from None
        print(f"report: {files['report']}", file=sys.stderr)


def cmd_serve(args, backend: Backend) -> int:
    from .server import ServiceConfig, serve

    seen = {}
    for n in args.cells or []:
        cell = load_cell(n)  # a bad cell is bad input before anything opens
        if seen.setdefault(cell.id, cell.file) != cell.file:
            raise BadInput(f"--cell: two cells with the id {cell.id!r}: {seen[cell.id]} and {cell.file}", field="cell")
        tell_notices(cell)
    if args.workers < 1:
        raise BadInput("--workers: expected at least 1", field="workers")
    config = ServiceConfig(cells=args.cells or [], listen=args.listen or ([] if args.config else [DEFAULT_LISTEN]),
                           connect=args.connect, zenoh_config=args.config, workers=args.workers)  # fmt: skip
    _check_zenoh_args(config.listen, config.connect, args.config)
    if args.instance:
        config.instance_id = args.instance
    return _opening(serve, config)


def _opening(run, *args) -> int:
    """`run(*args)`, with a zenoh session that cannot open (an address in use) as bad input."""
    import zenoh

    from .client import zenoh_message

    try:
        return run(*args)
    except zenoh.ZError as exc:
        raise BadInput(f"--listen: cannot open the zenoh session: {zenoh_message(exc)}", field="listen") from None


def _check_zenoh_args(listen: list[str], connect: list[str], config_file: str | None) -> None:
    """--listen, --connect and --config of serve and router: bad ones are bad input before anything opens."""
    from .client import endpoint_problem, zenoh_message
    from .server import zenoh_config

    if config_file is not None:
        _read_text(config_file, f"--config: {config_file}", "config")
    import zenoh

    try:
        zenoh_config("peer", [], [], config_file)
    except zenoh.ZError as exc:
        raise BadInput(f"--config: {config_file}: not a usable zenoh configuration ({zenoh_message(exc)})",
                       field="config") from None  # fmt: skip
    for flag, endpoints in (("--listen", listen), ("--connect", connect)):
        for endpoint in endpoints:
            problem = endpoint_problem(endpoint)
            if problem:
                raise BadInput(f"{flag}: {problem}", field=flag.lstrip("-"))


def cmd_router(args, backend: Backend) -> int:
    from .router import run_router

    listen = args.listen or ([] if args.config else ["tcp/127.0.0.1:7448"])
    _check_zenoh_args(listen, args.connect, args.config)
    return _opening(run_router, listen, args.connect, args.config)


def cmd_bench(args, backend: Backend) -> int:
    for flag, value in (("--seconds", args.seconds), ("--time-limit", args.time_limit)):
        if not (math.isfinite(value) and value > 0):
            raise BadInput(f"{flag}: expected a positive number of seconds, got {value}", field=flag.lstrip("-"))
    if args.what == "detector":
        from beatguard.bench.detector import main as bench_main

        return bench_main(json_out=args.json, cell_id=args.cell or "dual-ur5", seconds=args.seconds, unions=args.unions)
    if args.what == "plan":
        from beatguard.bench.plan import main as bench_main

        return bench_main(json_out=args.json, time_limit=args.time_limit, regenerate=args.regenerate, cell_id=args.cell,
                          untuned=args.untuned, untuned_seed=args.untuned_seed,
                          untuned_spread=args.untuned_spread, ompl_log=args.ompl_log,
                          retry_time_limit=args.retry_time_limit, detours=args.detours)  # fmt: skip
    if args.what == "bound":
        from beatguard.bench.bound import main as bench_main

        return bench_main(json_out=args.json, time_limit=args.time_limit)
    if args.what == "startup":
        from beatguard.bench.startup import main as bench_main

        if args.rounds < 1:
            raise BadInput(f"--rounds: expected at least 1, got {args.rounds}", field="rounds")
        return bench_main(json_out=args.json, rounds=args.rounds)
    if args.what == "loads":
        from beatguard.bench.loads import main as bench_main

        if args.requests < 1:
            raise BadInput(f"--requests: expected at least 1, got {args.requests}", field="requests")
        if args.served and args.port is not None and not 1024 <= args.port <= 65535:
            raise BadInput(f"--port: expected a port in [1024, 65535], got {args.port}", field="port")
        return bench_main(json_out=args.json, requests=args.requests, served=args.served, port=args.port)
    if args.what == "scenes":
        from beatguard.bench.scenes import main as bench_main

        argv = ["--robots", args.robots, "--scenes", str(args.scenes), "--states", str(args.states), "--plans",
                str(args.plans), "--seed", str(args.seed), "--margin", str(args.margin), "--time-limit",
                str(args.time_limit), "--mount", str(args.mount), "--table-top", str(args.table_top)]  # fmt: skip
        return bench_main(argv + (["--json"] if args.json else []))
    if args.what == "service":
        from beatguard.bench.service import main as bench_main

        if args.port is not None and not 1024 <= args.port <= 65533:
            raise BadInput(f"--port: expected a port in [1024, 65533], got {args.port}", field="port")
        return bench_main(json_out=args.json, port=args.port, plan_load_only=args.plan_load)
    raise BadInput(f"unknown benchmark {args.what!r}", field="bench")


REMOTE_COMMANDS = ()  # filled below: the commands that take --remote


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="beatguard", description="Collision checks for robot cells.",
                                     epilog=EXIT_STATUS_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    sub = parser.add_subparsers(dest="command", required=True)

    def cell_command(name: str, help_text: str, remote: bool = True) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text, epilog=EXIT_STATUS_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
        p.add_argument("cell", help="built-in cell id (see `beatguard robots`) or path to a cell .toml (its id is its "
                                    "[cell] name); with --remote, the id of a cell the service serves")  # fmt: skip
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
            p.add_argument("--send-cell", action="store_true",
                           help="with --remote and a cell file: send the cell itself (the file and its robot files) "
                                "to be checked against; without it the service's own cell is checked, and only if its "
                                "digest is the file's (exit 5 otherwise)")  # fmt: skip
        return p

    p = cell_command("check", "check states for collisions and joint limits")
    p.add_argument("--q", help='joint values "v1,v2,..." (rad, or deg with --deg; prismatic in m)')
    p.add_argument("--q-file", help="file with one state per line (comma- or space-separated)")
    p.add_argument("--pose", help="a named pose of the cell file (`home` always exists)")
    p.add_argument("--explain", action="store_true",
                   help=f"pair distances: the pairs below the margin, then the {EXPLAIN_CLOSEST} closest clear ones "
                        "(--json: every pair and every shape)")  # fmt: skip
    p.add_argument("--all-pairs", action="store_true", help="with --explain (implied): every pair, in collision-matrix order")
    p.set_defaults(func=cmd_check)

    p = cell_command("plan", "plan a collision-free path with OMPL, time it with ruckig, approve it at the beat")
    p.add_argument("--start", required=True,
                   help="start state (rad, or deg with --deg; prismatic in m), or a pose name (home, ...)")  # fmt: skip
    p.add_argument("--goal", required=True, help="goal state, or a pose name")
    p.add_argument("--planner", default="RRTConnect", help="OMPL planner (RRTConnect, RRTstar, PRM, BITstar, KPIECE1, ...)")
    p.add_argument("--time-limit", type=float_arg, default=1.0, help="planning time limit, s (default 1)")
    p.add_argument("--beat", type=float_arg, help="working-beat interval, s (default: the cell's)")
    p.add_argument("--speed-scale", type=float_arg, default=1.0, help="scale of the velocity limits, (0, 1]")
    p.add_argument(
        "--stop-at-waypoints",
        action="store_true",
        help="rest at every waypoint on straight lines (default: timed through them, certified as timed)",
    )
    p.add_argument("--seed", type=int_arg, help="random seed (reported; same seed, same path)")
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
    p.add_argument("--beat", type=float_arg, help="working-beat interval, s (default: the cell's)")
    p.add_argument("--speed-scale", type=float_arg, default=1.0, help="for a path: scale of the velocity limits, (0, 1]")
    p.add_argument(
        "--interpolation",
        choices=("linear", "cubic", "quintic"),
        help="for a trajectory: the motion between its samples as the controller runs it (default: the "
        'file\'s "interpolation", else linear; cubic needs qd / velocities, quintic qdd / accelerations)',
    )
    p.add_argument("--out", help="also write the JSON result to this file")
    p.add_argument("--report", metavar="DIR", help="write clearance.png, joints.png, worst.png, report.html (viz extra)")
    p.set_defaults(func=cmd_approve)

    p = cell_command("render", "draw the cell at a state, the contact highlighted (viz extra)", remote=False)
    p.add_argument("--q", help="joint values (rad, or deg with --deg)")
    p.add_argument("--pose", help="a named pose of the cell file")
    p.add_argument("-o", "--output", required=True, help="picture file to write (PNG; .svg and .pdf too)")
    p.add_argument("--views", default="front,side,top,iso", help="comma-separated: front, side, top, iso")
    p.add_argument("--mesh", action="append", default=[], metavar="[ROBOT/FRAME=]FILE",
                   help="a mesh drawn faintly under the shapes, in a robot's frame or the world (repeatable)")  # fmt: skip
    p.add_argument("--mesh-scale", type=float_arg, default=1.0, help="mesh units to m for --mesh (default 1)")
    covers = p.add_mutually_exclusive_group()
    covers.add_argument("--meshes", action="store_true",
                        help="draw every link's recorded covers (the meshes and primitives its shape was fitted to) faintly "
                        "under it; a mesh file not found is an error (exit 2)")  # fmt: skip
    covers.add_argument("--available-meshes", action="store_true",
                        help="as --meshes, but mesh files not found are left out (each named on stderr)")  # fmt: skip
    p.set_defaults(func=cmd_render)

    p = cell_command("view", "the cell in 3D in a browser: joint sliders, poses, the verdict redrawn live (view extra); "
                             "with --remote, the verdicts a service answers")  # fmt: skip
    p.add_argument("--q", help="the state shown first: joint values (rad, or deg with --deg)")
    p.add_argument("--pose", help="the state shown first: a named pose of the cell file (default home)")
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int_arg, default=8080, help="port (default 8080; the next free one if taken)")
    p.add_argument("--plan", metavar="FILE", help="a plan's --out file: its motion played back, approved here")
    p.add_argument("--approve", metavar="FILE", help="a path or trajectory file (as `approve` takes): approved and played back")
    p.add_argument("--no-browser", action="store_true", help="do not open a browser")
    p.add_argument("--seconds", type=float_arg, help="serve this long, then exit 0 (default: until Ctrl-C)")
    p.set_defaults(func=cmd_view)

    p = sub.add_parser("import", help="make robot files from URDFs and cell-file entries from meshes (import extra)")
    imports = p.add_subparsers(dest="what", required=True)
    p = imports.add_parser("mesh", help="a covering box, capsule or sphere of a mesh, as an [[obstacles]] entry of a cell file",
                           epilog=EXIT_STATUS_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("mesh", help="mesh file (STL, OBJ, PLY, ...), its vertices in the cell's world frame (times --scale)")
    p.add_argument("--as", dest="shape", required=True, choices=["box", "capsule", "sphere", "cylinder", "hull"],
                   help="the covering shape (hull: the convex hull, simplified outward to --max-vertices)")  # fmt: skip
    p.add_argument("--max-vertices", type=int_arg, default=None,
                   help="with --as hull: at most this many vertices, 4..64 (default 32)")  # fmt: skip
    p.add_argument("--name", help="obstacle name (default: the file name without its suffix)")
    p.add_argument("--scale", type=float_arg, default=1.0, help="mesh units to m (0.001 for a mesh in mm; default 1)")
    p.add_argument("--angle-unit", choices=["deg", "rad"], default="deg", help="the cell file's angle unit for rpy (default deg)")
    p.add_argument("-o", "--output", help="write the entry to this file (default: stdout)")
    p.set_defaults(func=cmd_import_mesh)
    p = imports.add_parser("urdf", help="a robot file from a URDF (+ SRDF): joints, covering link shapes, collision matrix",
                           epilog=EXIT_STATUS_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("urdf", help="the URDF file")
    p.add_argument("--srdf", help="an SRDF: its disable_collisions become [collision] allow")
    p.add_argument("--package-dir", action="append", default=[], metavar="DIR",
                   help="package://NAME/... is DIR/NAME/... (repeatable)")  # fmt: skip
    p.add_argument("--package", action="append", default=[], metavar="NAME=DIR",
                   help="package://NAME/... is DIR/... (repeatable; for packages whose folder has another name)")  # fmt: skip
    p.add_argument("--shape", action="append", default=[], metavar="LINK=KIND",
                   help="fit this link with one box, capsule, sphere or cylinder (default: up to --max-shapes of the "
                        "smallest kinds)")  # fmt: skip
    from beatguard.importer.union import DEFAULT_MAX_SHAPES  # numpy only: cheap, no import extra needed

    p.add_argument("--max-shapes", default=str(DEFAULT_MAX_SHAPES), metavar="K",
                   help=f"at most K covering shapes per link (default {DEFAULT_MAX_SHAPES}; 1: one capsule per link, a lone "
                        "box or sphere kept)")  # fmt: skip
    p.add_argument("--flange", metavar="LINK", help="the link loads attach to (default: the SRDF's end_effector, else the link "
                   "before the gripper's fingers, else the last moving joint's child)")  # fmt: skip
    p.add_argument("--name", help="the robot's display name (default: the URDF's robot name)")
    p.add_argument("-o", "--output", required=True, help="the robot file to write (.toml)")
    p.set_defaults(func=cmd_import_urdf)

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
    p.add_argument("--workers", type=int_arg, default=8, help="request worker threads (default 8)")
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
    p.add_argument("what", choices=["detector", "plan", "loads", "service", "startup", "bound", "scenes"])
    p.add_argument("--json", action="store_true")
    p.add_argument("--cell", help="detector: the cell to measure (default dual-ur5); plan: only this cell (default all)")
    p.add_argument("--seconds", type=float_arg, default=1.0, help="detector: time budget per measured figure")
    p.add_argument("--unions", action="store_true",
                   help="detector: only one shape per link against the default union, imported UR5 and Panda")  # fmt: skip
    p.add_argument("--time-limit", type=float_arg, default=2.0, help="plan, bound: planning time limit per problem, s")
    p.add_argument("--regenerate", action="store_true", help="plan: make a new problem suite first")
    p.add_argument("--untuned", type=int_arg, default=100, help="plan: problems per cell of the untuned suite (default 100)")
    p.add_argument("--untuned-seed", type=int_arg, default=1, help="plan: seed of the untuned suite (default 1)")
    p.add_argument("--untuned-spread", type=float_arg, default=1.0,
                   help="plan: untuned suite within this of home, rad (default 1)")  # fmt: skip
    p.add_argument("--retry-time-limit", type=float_arg, default=10.0,
                   help="plan: each untuned failure is planned again with this limit, s (0: not; default 10)")  # fmt: skip
    p.add_argument("--ompl-log", metavar="FILE", help="plan: also write OMPL benchmark logs, FILE.<cell>.<suite>")
    p.add_argument("--detours", type=int_arg, default=0,
                   help="plan: only the blending table: the untuned problems until N detours per cell (0: off)")  # fmt: skip
    p.add_argument("--rounds", type=int_arg, default=10, help="startup: rounds of the three commands")
    p.add_argument("--served", action="store_true", help="loads: also through a `beatguard serve` on loopback (--port)")
    p.add_argument("--requests", type=int_arg, default=100_000, help="loads: requests with new loads for the memory figure")
    p.add_argument("--port", type=int_arg, default=None,
                   help="service: first of 3 loopback ports; loads --served: its server's (default: free ports "
                        "the operating system hands out)")  # fmt: skip
    p.add_argument("--plan-load", action="store_true",
                   help="service: only the plan load (20 RRTstar plans at once beside 50-state checks every 50 ms)")  # fmt: skip
    scenes = p.add_argument_group("scenes: beatguard's robot model against the real meshes (docs/BENCHMARKS.md)")
    scenes.add_argument("--robots", default="ur5,panda", help="scenes: the robots, comma-separated (ur5, panda)")
    scenes.add_argument("--scenes", type=int_arg, default=4, help="scenes: scenes per robot (the families in turn)")
    scenes.add_argument("--states", type=int_arg, default=40, help="scenes: random states per scene (and as many near it)")
    scenes.add_argument("--plans", type=int_arg, default=4, help="scenes: plans per robot")
    scenes.add_argument("--seed", type=int_arg, default=1, help="scenes: the seed of scenes, states and plans")
    scenes.add_argument("--margin", type=float_arg, default=0.01, help="scenes: the cells' margin, m (also measured at 0)")
    scenes.add_argument("--mount", type=float_arg, default=0.0, help="scenes: robot base above the table top, m")
    scenes.add_argument("--table-top", type=float_arg, default=0.75, help="scenes: table top height, m")
    p.set_defaults(func=cmd_bench)
    parser.value_options = {name: _value_options(p) for name, p in sub.choices.items()}
    return parser


def _value_options(parser: argparse.ArgumentParser) -> frozenset[str]:
    """The option strings of `parser` that take exactly one value."""
    return frozenset(s for a in parser._actions if a.option_strings and a.nargs is None for s in a.option_strings)


def join_negative_values(argv: list[str], value_options: dict[str, frozenset[str]]) -> list[str]:
    """`--q -90,-60,...` as `--q=-90,-60,...`: argparse takes a value that starts with `-` and
    is not a plain negative number (`-90,-60`, `-1e-3`, `-inf`) for an option and stops with
    "expected one argument". Joined only after an option of the subcommand that takes one value,
    and only when the value looks numeric."""
    import re

    numeric = re.compile(r"-\s*(\d|\.\d|inf|nan)", re.IGNORECASE)
    out, command, k = [], None, 0
    while k < len(argv):
        token = argv[k]
        if token == "--":
            return out + argv[k:]
        if command is None and token in value_options:
            command = token
        elif command and token in value_options[command] and k + 1 < len(argv) and numeric.match(argv[k + 1]):
            out.append(f"{token}={argv[k + 1]}")
            k += 2
            continue
        out.append(token)
        k += 1
    return out


REMOTE_COMMANDS = (cmd_check, cmd_plan, cmd_approve, cmd_info, cmd_view)
KERNEL_COMMANDS = (cmd_check, cmd_plan, cmd_approve, cmd_demo, cmd_render, cmd_bench, cmd_view)  # local: they run the kernels


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(join_negative_values(argv, parser.value_options))
    backend = None
    outcome.reset()
    try:
        backend = Backend(args)
        if backend.client is None and args.func in KERNEL_COMMANDS:
            from beatguard.kernel_cache import announce_compile

            announce_compile()  # once, on stderr, when the kernels are not cached yet
        code = args.func(args, backend)
        sys.stdout.flush()  # a closed pipe shows here at the latest, not at interpreter exit
        return code
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except BadInput as exc:
        print(f"beatguard: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ServiceFailure as exc:
        print(f"beatguard: service error: {exc}", file=sys.stderr)
        return EXIT_INTERNAL
    except NoService as exc:
        print(f"beatguard: {exc}", file=sys.stderr)
        return EXIT_NO_SERVICE
    except CellMismatch as exc:
        print(f"beatguard: cell mismatch: {exc}", file=sys.stderr)
        return EXIT_CELL_MISMATCH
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
