"""`beatguard check`: states from --q, --pose or a --q-file, their verdicts as text or JSON lines."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
from beatguard import BadInput, load_cell
from beatguard.progress import Progress

from .. import outcome
from ..handlers import MAX_EXPLAIN_STATES
from ..statetext import parse_state_text
from .common import EXIT_INVALID, EXIT_VALID, EXPLAIN_CLOSEST, Backend, base_request, fmt_m

Q_FILE_CHUNK = 5000  # states per request when checking a file (one request each, in order)


def _pair_line(p: dict, margin: float) -> str:
    warn = 0 if p["distance"] is not None and p["distance"] >= margin else 1
    return f"{p['a']} and {p['b']}: {p['relation']}, distance {fmt_m(p['distance'])}, WARN {warn}"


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
    print(
        f"{line + ': ' if line else ''}{data['cell']}: {head}  min distance {fmt_m(data['min_distance'])}{where}  "
        f"margin {data['margin']} m, {data['pairs_checked']} pairs, {data['elapsed_us']:.0f} us"
    )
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
    from ..qfile import StateFile
    from ..requests import cell_for_request

    cell = None
    if backend.client is None:
        cell = cell_for_request(load_cell(args.cell), base_request(args), "deg" if args.deg else "rad")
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
    options = None
    if cell is not None:
        from ..requests import query_options

        options = query_options(cell, body)  # --margins: refused before any state is checked
    valid = True
    with states, Progress(states.count, "checking", enabled=not args.json) as bar:
        if cell is not None and not args.explain:
            from ..qfile import BatchReporter

            reporter = BatchReporter(cell, options)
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
                        raise BadInput(
                            f"{args.q_file}: lines {lines[first]}-{lines[first + len(chunk) - 1]}: {exc}", field="q-file"
                        ) from None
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
    body = {**base_request(args), "explain": args.explain}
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
