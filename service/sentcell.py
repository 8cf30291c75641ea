"""The caller's cell: the digest a request names, and the cell definition it may carry.

Every `check`, `plan`, `approve` and `info` request may name the caller's cell by its digest
(`cell_digest`: the SHA-256 of `beatguard.cell_digest`, what `info` reports as `digest`
without request loads). A cell that has another digest answers `cell_mismatch`, naming both,
and never a verdict (`handlers.handle` compares). The digest compared is always the base
cell's, before the request's own `loads` replace its loads.

A request may also carry the cell itself, `cell_definition` (docs/PROTOCOL.md):

    {"cell_file": "<the cell file's TOML text>",
     "robot_files": {"<each [[robots]] model, as written>": "<that robot file's TOML text>"}}

or, instead of the file's text, its data: `"cell": {...}`, the object `beatguard.cell_from_dict`
takes (the tables and keys of a cell file, as TOML reads them; exactly one of `cell_file` and
`cell`). A built-in model (`"ur5"`) is sent as its text too, and a URDF model as the robot file
its import made (mesh covers are shapes in it already): the service compiles the definition
with the loader files go through (`beatguard.loading.cell_from_text`, `cell_from_data`), never
opening a file, and checks against it; the data of a file and its text are the same cell.
Compiled definitions are kept by a SHA-256 of the definition (and the cell id of the key; the
data as canonical JSON, keys sorted, the order of its named poses kept: it is the cell's), at
most `SENT_CELLS` of them and `SENT_CELL_BYTES` in all (the definition sent plus the compiled
tables), least recently used first out. No zenoh here.
"""

from __future__ import annotations

import hashlib
import json
import threading
import tomllib
import weakref
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

from beatguard import BadInput, Cell, cell_digest, load_cell

from .codes import ErrorCode

SENT_CELLS = 16  # compiled sent cells kept (an offline tool works on a few at a time)
SENT_CELL_BYTES = 64 * 1024 * 1024  # bytes of the kept ones: definition text + compiled tables
DIGEST_FIELD = "cell_digest"
DEFINITION_FIELD = "cell_definition"
_DEFINITION_KEYS = ("cell_file", "cell", "robot_files")
_FORMS = ("cell_file", "cell")  # exactly one: the cell file's text, or its data
_HEX = frozenset("0123456789abcdef")


class CellRefused(Exception):
    """The request's cell is not one this service checks: `code` is `unknown_cell` or
    `cell_mismatch` (then `cell_digest` is the digest here and `caller_cell_digest` the request's)."""

    def __init__(
        self, code: str, message: str, field: str, cell_digest: str | None = None, caller_cell_digest: str | None = None
    ) -> None:
        super().__init__(message)
        self.code, self.field = code, field
        self.cell_digest, self.caller_cell_digest = cell_digest, caller_cell_digest

    @property
    def extra(self) -> dict:
        """The error reply's fields beyond `error`, `message` and `field`."""
        if self.cell_digest is None:
            return {}
        return {"cell_digest": self.cell_digest, "caller_cell_digest": self.caller_cell_digest}


# Digests by the compiled tables (weakly: a cell's tables live as long as it does). What else
# the digest covers (margin, beat, shape names, poses, the robots' limits) is compared before a
# cached one is used.
_digests: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_digests_lock = threading.Lock()


def digest_of(cell: Cell) -> str:
    """`beatguard.cell_digest(cell)`, computed once per compiled cell (it costs more than a check: docs/BENCHMARKS.md)."""
    with _digests_lock:
        found = _digests.get(cell.arrays)
    rest = (cell.margin, cell.beat, cell.shape_names, cell.poses, cell.robots)
    if found is not None and found[0][:2] == rest[:2] and all(x is y for x, y in zip(found[0][2:], rest[2:])):
        return found[1]
    digest = cell_digest(cell)
    with _digests_lock:
        _digests[cell.arrays] = (rest, digest)
    return digest


def caller_digest(request: dict) -> str | None:
    """The request's `cell_digest` (64 lower-case hex digits), or None when it names none."""
    value = request.get(DIGEST_FIELD)
    if value is None:
        return None
    if not isinstance(value, str) or len(value) != 64 or not set(value) <= _HEX:
        raise BadInput(
            f"{DIGEST_FIELD}: expected the SHA-256 of the cell (64 lower-case hex digits, `beatguard info` "
            f"→ digest), got {value!r}"[:300],
            field=DIGEST_FIELD,
        )
    return value


def compare_digest(cell: Cell, request: dict) -> tuple[str, dict]:
    """(the digest of `cell`, the request without `cell_digest`); CellRefused when the request
    names another digest."""
    digest = digest_of(cell)
    theirs = caller_digest(request)
    if theirs is None:
        return digest, request
    if theirs != digest:
        raise CellRefused(
            ErrorCode.CELL_MISMATCH,
            f"the cell {cell.id!r} here has the digest {digest}; the request's "
            f"cell_digest is {theirs}: a different cell under the same id, so nothing "
            "was checked (send the cell itself as cell_definition, or serve the "
            "caller's cell)",
            DIGEST_FIELD,
            digest,
            theirs,
        )
    return digest, {k: v for k, v in request.items() if k != DIGEST_FIELD}


# --------------------------------------------------------------------------- the wire form


def definition_of(cell_path: str | Path) -> dict:
    """The `cell_definition` of a cell file: its text and the text of every robot file it
    names (read here, by the caller; built-in models and URDF imports included). The dict form,
    `{"cell": DATA, "robot_files": ...}` with DATA what `beatguard.cell_from_dict` takes (a file's
    `tomllib.loads(text)`), is the same cell: build it in code with the same robot files."""
    cell = load_cell(cell_path)
    path = Path(cell.file)
    text = path.read_text(encoding="utf-8-sig")
    models = [entry.get("model") for entry in tomllib.loads(text).get("robots", [])]
    robot_files = {}
    for model, instance in zip(models, cell.robots):
        source = Path(instance.robot.file)
        if source.suffix.lower() != ".toml":
            raise BadInput(
                f"--send-cell: the robot {model!r} of {path} was read from {source}, not a robot file "
                "(import it with `beatguard import urdf` and name the robot file)",
                field="send-cell",
            )
        robot_files[model] = source.read_text(encoding="utf-8-sig")
    return {"cell_file": text, "robot_files": robot_files}


def _definition(value) -> tuple[str, str | dict, dict[str, str]]:
    """The (form, cell file text or data, robot files) of a request's `cell_definition`, form
    "cell_file" or "cell"; BadInput naming the field."""
    where = DEFINITION_FIELD
    if not isinstance(value, dict):
        raise BadInput(
            f'{where}: expected an object {{"cell_file": TEXT, "robot_files": {{MODEL: TEXT}}}} (or "cell": '
            f"{{...}} for the cell file's data), got {type(value).__name__}",
            field=where,
        )
    unknown = sorted(set(value) - set(_DEFINITION_KEYS))
    if unknown:
        raise BadInput(
            f"{where}: unknown field(s) {', '.join(unknown)}; allowed: {', '.join(_DEFINITION_KEYS)}",
            field=f"{where}.{unknown[0]}",
        )
    forms = [key for key in _FORMS if key in value]
    if len(forms) != 1:
        field = f"{where}.{'cell' if forms else 'cell_file'}"
        raise BadInput(
            f"{field}: give exactly one of cell_file (the cell file's text) and cell (its data), got "
            + ("both" if forms else "neither"),
            field=field,
        )
    if "robot_files" not in value:
        raise BadInput(f"{where}.robot_files: required field is missing", field=f"{where}.robot_files")
    form, robots = forms[0], value["robot_files"]
    content = value[form]
    if form == "cell_file" and not isinstance(content, str):
        raise BadInput(
            f"{where}.cell_file: expected the cell file's text, got {type(content).__name__}", field=f"{where}.cell_file"
        )
    if form == "cell" and not isinstance(content, dict):
        raise BadInput(
            f"{where}.cell: expected an object, the cell file's data (its tables), got {type(content).__name__}",
            field=f"{where}.cell",
        )
    if not isinstance(robots, dict):
        raise BadInput(
            f"{where}.robot_files: expected an object of model names to robot file texts, got {type(robots).__name__}",
            field=f"{where}.robot_files",
        )
    for model, robot_text in robots.items():
        if not isinstance(robot_text, str):
            raise BadInput(
                f"{where}.robot_files[{model!r}]: expected the robot file's text, got {type(robot_text).__name__}",
                field=f"{where}.robot_files",
            )
    robots = {m: t.removeprefix("\ufeff") for m, t in robots.items()}
    return form, content.removeprefix("\ufeff") if form == "cell_file" else content, robots


def _canonical(cell_id: str, form: str, content: str | dict, robot_files: dict[str, str]) -> bytes:
    """The definition as canonical JSON, the key of the cache: a text as it is; data with its keys
    sorted, and the order of its named poses (which the cell keeps) beside it. BadInput when the
    data is no JSON."""
    if form == "cell_file":
        return json.dumps([cell_id, content, robot_files], sort_keys=True, ensure_ascii=False).encode()
    field = f"{DEFINITION_FIELD}.cell"
    poses = content.get("poses")
    data = {"cell": content, "pose_order": list(poses) if isinstance(poses, dict) else None}
    try:
        _string_keys(content)
        return json.dumps([cell_id, data, robot_files], sort_keys=True, ensure_ascii=False).encode()
    except RecursionError:
        raise BadInput(f"{field}: nested too deeply", field=field) from None
    except (TypeError, ValueError) as exc:
        raise BadInput(f"{field}: not JSON data ({exc})"[:300], field=field) from None


def _string_keys(value) -> None:
    """TypeError when an object of `value` has a key that is not a string (JSON would make one of
    it, and two definitions one key)."""
    if isinstance(value, dict):
        for key, item in value.items():
            if not isinstance(key, str):
                raise TypeError(f"the key {key!r} is not a string")
            _string_keys(item)
    elif isinstance(value, (list, tuple)):
        for item in value:
            _string_keys(item)


def _compile(cell_id: str, form: str, content: str | dict, robot_files: dict[str, str]) -> Cell:
    from beatguard.loading import cell_from_data, cell_from_text

    where = DEFINITION_FIELD
    source = f"{where}.{form}"
    label = f"{cell_id}.toml"  # the name a file of this id would have: the id when the definition names none
    try:
        if form == "cell_file":
            cell = cell_from_text(content, robot_files, label)
        else:
            cell = cell_from_data(content, robot_files, label)
    except BadInput as exc:
        robot = str(getattr(exc, "file", "") or "").startswith(f"{label}: robot file ")
        field = f"{where}.robot_files" if robot else source
        raise BadInput(f"{field}: {exc}", field=field) from None
    except RecursionError:
        raise BadInput(f"{source}: nested too deeply", field=source) from None
    if cell.id != cell_id:
        id_field = "[cell] name" if form == "cell_file" else "cell.name"
        raise BadInput(
            f"{source}: the cell is {cell.id!r} ({id_field}), the request is for {cell_id!r} (the key beatguard/{cell_id}/...)",
            field=source,
        )
    entries = (tomllib.loads(content) if form == "cell_file" else content).get("robots", [])
    named = {entry.get("model") for entry in entries}
    unused = sorted(set(robot_files) - named)
    if unused:
        raise BadInput(
            f"{where}.robot_files: {unused[0]!r} is not a model of the cell file (its models: "
            f"{', '.join(map(repr, sorted(named)))})",
            field=f"{where}.robot_files",
        )
    return cell


def _table_bytes(cell: Cell) -> int:
    a = cell.arrays
    return sum(x.nbytes for x in (a.joint_i, a.joint_f, a.fixed_frames, a.shape_i, a.shape_f, a.pairs, a.reach, a.pair_sweep))


@dataclass(frozen=True, slots=True)
class _Entry:
    cell: Cell
    digest: str
    size: int  # bytes counted against the budget


class SentCells:
    """Compiled sent cells by a SHA-256 of (cell id, definition), least recently used out first
    beyond `max_cells` entries or `max_bytes` bytes (a definition larger than the budget is
    compiled and used, not kept). Thread-safe."""

    def __init__(self, max_cells: int = SENT_CELLS, max_bytes: int = SENT_CELL_BYTES) -> None:
        self.max_cells, self.max_bytes = max_cells, max_bytes
        self._entries: OrderedDict[bytes, _Entry] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()
        self.compiled = 0  # definitions compiled (the others came from the cache)

    def __len__(self) -> int:
        return len(self._entries)

    @property
    def bytes(self) -> int:
        return self._bytes

    def digests(self) -> list[str]:
        """The digests of the kept cells, least recently used first."""
        with self._lock:
            return [e.digest for e in self._entries.values()]

    def get(self, cell_id: str, value) -> tuple[Cell, str]:
        """The compiled cell of a request's `cell_definition` for `cell_id`, and its digest."""
        form, content, robot_files = _definition(value)
        canonical = _canonical(cell_id, form, content, robot_files)
        key = hashlib.sha256(canonical).digest()
        with self._lock:
            entry = self._entries.get(key)
            if entry is not None:
                self._entries.move_to_end(key)
                return entry.cell, entry.digest
        cell = _compile(cell_id, form, content, robot_files)
        entry = _Entry(cell, digest_of(cell), len(canonical) + _table_bytes(cell))
        with self._lock:
            self.compiled += 1
            if entry.size <= self.max_bytes and key not in self._entries:
                self._entries[key] = entry
                self._bytes += entry.size
                while len(self._entries) > self.max_cells or self._bytes > self.max_bytes:
                    _, old = self._entries.popitem(last=False)
                    self._bytes -= old.size
        return entry.cell, entry.digest


SENT = SentCells()  # the process's cache (every Server of the process shares it)


def cell_for(
    cell_id: str, served: Cell | None, request, known: tuple[str, ...] = (), sent: SentCells = SENT
) -> tuple[Cell, object]:
    """The cell a request to `beatguard/<cell_id>/<op>` is checked against, and the request
    without `cell_definition`: the sent definition's cell when there is one (the served cell
    itself when their digests agree), else the served cell; CellRefused (`unknown_cell`) when
    neither. The request's `cell_digest` is compared later, by `handlers.handle`."""
    if not isinstance(request, dict) or DEFINITION_FIELD not in request:
        if served is None:
            raise CellRefused(
                ErrorCode.UNKNOWN_CELL,
                f"unknown cell {cell_id!r}; cells: {', '.join(known)} (or send the cell itself as cell_definition)",
                "cell",
            )
        return served, request
    cell, digest = sent.get(cell_id, request[DEFINITION_FIELD])
    rest = {k: v for k, v in request.items() if k != DEFINITION_FIELD}
    if served is not None and digest_of(served) == digest:
        return served, rest
    return cell, rest


__all__ = [
    "SENT",
    "SENT_CELLS",
    "SENT_CELL_BYTES",
    "CellRefused",
    "SentCells",
    "cell_for",
    "compare_digest",
    "definition_of",
    "digest_of",
]
