"""`beatguard view`: the cell in 3D in a browser (view extra), verdicts here or from a service."""

from __future__ import annotations

import contextlib
import json
import math
import sys

import numpy as np
from beatguard import BadInput, load_cell

from ..statetext import parse_state_text
from .common import EXIT_VALID, Backend, base_request, cell_with_loads
from .plan import approve_body


def _remote_verdicts(args, backend: Backend, cell):
    """--remote: the view's verdict source, `check` requests to the service (`Backend.request`:
    its errors are the CLI's), each carrying the digest of the cell drawn here (the service
    answers cell_mismatch for another cell: exit 5), and a dict holding the service's digest."""
    from ..schema import verdict_from_json
    from ..sentcell import digest_of

    base = {**base_request(args), "cell_digest": digest_of(load_cell(args.cell))}  # the base cell's, as sent by check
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
        cell = cell_with_loads(args)
    except BadInput as exc:
        if not remote:
            raise
        raise BadInput(
            f"{exc} (with --remote the cell is drawn here: give a built-in cell id or the cell's file)", field=exc.field
        ) from None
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
        from ..handlers import approval_of

        args.beat = args.speed_scale = args.interpolation = None
        body = approve_body(args, motion)
        try:
            cell, _, approval, _ = approval_of(cell, body)
        except BadInput as exc:
            raise BadInput(f"{motion}: {exc}", field=exc.field) from None
        q = approval.q[0]
    from ..sentcell import digest_of

    verdict_of, source, digest = None, None, digest_of(cell)
    if remote:
        verdict_of, seen = _remote_verdicts(args, backend, cell)
        first = verdict_of(np.asarray(q, dtype=np.float64))  # no page before the service has answered (exit 3, 4 or 5)
        digest, source = seen["cell_digest"], f"the beatguard service at {backend.remote}"
    geometry = ", ".join(f"{r.name}: {r.robot.geometry.value}" for r in cell.robots)
    try:
        with contextlib.redirect_stdout(sys.stderr):  # viser's banner: stdout is this command's one line
            server, page = view.serve(
                cell,
                q,
                approval=approval,
                host=args.host,
                port=args.port,
                digest=digest,
                geometry=geometry,
                verdict_of=verdict_of,
                source=source,
            )
    except OSError as exc:
        raise BadInput(f"--host/--port: cannot serve on {args.host}:{args.port}: {exc.strerror or exc}", field="port") from None
    try:
        url = f"http://{server.get_host()}:{server.get_port()}/"
        if server.get_port() != args.port:
            print(f"beatguard view: port {args.port} is taken, serving on {server.get_port()}", file=sys.stderr)
        if args.host not in ("127.0.0.1", "localhost", "::1"):
            print(f"beatguard view: serving on {args.host}: the page is reachable from other machines", file=sys.stderr)
        shown = page.shown.verdict if not remote else first
        what = (
            f"{shown.status.name.lower()}, minimum {shown.min_distance * 1e3:.1f} mm"
            if approval is None
            else f"motion {approval.status.value}, {approval.duration:.3f} s"
        )
        if remote:
            what += f"; verdicts from {source}, cell digest {digest}"
        if args.json:  # one object: where the page is and what it shows first
            line = {
                "cell": cell.id,
                "url": url,
                "cell_digest": digest,
                "remote": backend.remote,
                "status": shown.status.label,
                "min_distance": shown.min_distance if math.isfinite(shown.min_distance) else None,
                "motion": None if approval is None else approval.status.value,
            }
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
