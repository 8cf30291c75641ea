"""What several commands share: exit statuses, where requests go (`Backend`: here, or a
service over zenoh), reading files and --loads, output checks, number formatting."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

from beatguard import BadInput, load_cell, parse_loads

from .. import outcome
from ..codes import ErrorCode
from ..jsontext import parse_json
from ..statetext import decimal, fields, parse_state_text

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

        self.remote = getattr(args, "remote", None)  # only the commands that take --remote have it
        self.client = None
        self.send_cell = getattr(args, "send_cell", False)
        self._caller: dict[str, dict] = {}  # CELL -> what its requests carry of the caller's cell
        if getattr(args, "zenoh_config", None) is not None and not self.remote:
            raise BadInput("--zenoh-config: only with --remote (without it, nothing goes over zenoh)", field="zenoh-config")
        if self.send_cell and not (self.remote and is_path(args.cell)):
            raise BadInput(
                "--send-cell: only with --remote and a cell file (it sends that file's cell to be checked)", field="send-cell"
            )
        if self.remote:
            from ..client import Client, RemoteError

            self._remote_error = RemoteError
            config_file = getattr(args, "zenoh_config", None)
            if config_file is not None:
                read_text(config_file, f"--zenoh-config: {config_file}", "zenoh-config")
            try:
                self.client = Client(self.remote, zenoh_config_file=config_file)
            except RemoteError as exc:
                if exc.code == ErrorCode.BAD_CONFIG:
                    flag = "--zenoh-config" if exc.field == "zenoh_config" else "--remote"
                    raise BadInput(f"{flag}: {exc.message}", field=flag.lstrip("-")) from None
                if exc.code == ErrorCode.UNREACHABLE:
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

        from ..sentcell import definition_of, digest_of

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
            from ..handlers import handle

            cell = load_cell(cell_arg)
            if op != "info":
                tell_notices(cell)
            return handle(cell, op, body)[0]
        cell_id = self.cell_id(cell_arg)
        try:
            return self.client.request(cell_id, op, {**body, **self.caller_cell(cell_arg)})
        except self._remote_error as exc:
            if exc.code in (ErrorCode.BAD_REQUEST, ErrorCode.TOO_LARGE):
                raise BadInput(exc.message, field=exc.field) from None
            if exc.code == ErrorCode.UNKNOWN_CELL:
                raise NoService(
                    f"the beatguard service at {self.remote} does not serve the cell {cell_id!r}: {exc.message}"
                ) from None
            if exc.code == ErrorCode.CELL_MISMATCH:
                raise CellMismatch(
                    f"the beatguard service at {self.remote} serves another cell {cell_id!r} than "
                    f"{cell_arg}: its digest is {exc.digests.get('cell_digest')}, the file's "
                    f"{exc.digests.get('caller_cell_digest')}; nothing was checked (--send-cell has "
                    "the file's cell checked)"
                ) from None
            if exc.code == ErrorCode.NO_REPLY:
                raise NoService(
                    f"no beatguard service answered at {self.remote} for {cell_id}/{op}: nothing there "
                    f"serves the cell {cell_id!r}, access was denied, or the service stopped"
                ) from None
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


def read_text(path: str, label: str, field: str) -> str:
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


def loads_arg(args):
    """--loads: a JSON list, or a file holding one; None when not given. Text that starts like
    JSON is JSON; otherwise an existing path is read, and anything else must be JSON. Read by
    the service's strict reader (`jsontext`): errors name `loads[i].key`."""
    return _json_arg(args, "loads")


def margins_arg(args):
    """--margins: as --loads, a JSON list (`[{"pair": [a, b], "margin": m}]`) or a file holding one."""
    return _json_arg(args, "margins")


def _json_arg(args, key: str):
    text = getattr(args, key, None)
    if text is None:
        return None
    looks_json = text.lstrip().removeprefix("\ufeff").startswith(("[", "{"))
    if not looks_json and text and Path(text).exists():
        label = f"--{key}: {text}"
        return parse_json(read_text(text, label, key), key, label, root=key)
    try:
        return parse_json(text, key, f"--{key}", root=key)
    except BadInput:
        if looks_json:
            raise
        raise BadInput(f"--{key}: no such file: {text!r} (and not a JSON list of {key} either)", field=key) from None


def cell_with_loads(args):
    """The local cell of CELL with --loads (when given) in place of its own loads."""
    cell = load_cell(args.cell)
    loads = loads_arg(args)
    if loads is not None:
        cell = cell.with_loads(parse_loads(loads, cell, angle_unit="deg" if args.deg else "rad"))
    return cell


def check_output(path: str | None, flag: str, *, directory: bool = False) -> None:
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


def base_request(args) -> dict:
    body = {"units": "deg" if getattr(args, "deg", False) else "rad"}
    loads = loads_arg(args)
    if loads is not None:
        body["loads"] = loads
    margins = margins_arg(args)
    if margins is not None:
        body["margins"] = margins
    return body


def fmt_m(x: float | None) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.4f} m"


def state_or_pose(text: str, flag: str) -> list[float] | str:
    """--start / --goal: joint values, or the name of a pose of the cell (`home`, a `[poses]`
    name), which the request carries as its name (the service resolves it, as `check --pose`):
    one field that is a name and not a number."""
    from beatguard.loading import NAME

    parts = fields(text)
    if len(parts) == 1 and decimal(parts[0][1]) is None and NAME.fullmatch(parts[0][1]):
        return parts[0][1]
    return parse_state_text(text, flag)


def viz_module():
    try:
        from beatguard import viz
        from beatguard.viz import render, report  # noqa: F401  (matplotlib: the viz extra)
    except ImportError as exc:
        raise BadInput(f"pictures need the viz extra: pip install 'beatguard[viz]' ({exc})", field="viz") from None
    return viz


def importer_module(module: str):
    """beatguard.importer.<module>; BadInput when the import extra (trimesh, yourdfpy) is missing."""
    import importlib

    try:
        return importlib.import_module(f"beatguard.importer.{module}")
    except ImportError as exc:
        raise BadInput(f"importing needs the import extra: pip install 'beatguard[import]' ({exc})", field="import") from None
