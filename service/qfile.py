"""A file of states (`beatguard check --q-file`): read in blocks, checked in batches.

`StateFile` reads the file twice, block by block, so that memory stays bounded whatever the
file's size: `validate()` parses every line first (a bad line is BadInput naming the line and
the column, before any state is checked or printed), then `blocks()` parses it again for
checking. A file that cannot be read twice (a pipe) is copied to a temporary file by the
first pass. Lines end at '\\n'; '#' starts a comment; blank lines are skipped; each state
line follows `statetext` (exactly one finite number per joint).

`BatchReporter` checks the states of a block with `batch_kernels.report_batch_kernel` and
writes each state's JSON exactly as `schema.verdict_json` + `json.dumps` do, except
`elapsed_us`: there it is the kernel's wall time for the batch divided by its number of states.
"""

from __future__ import annotations

import json
import math
import os
import stat
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from beatguard import BadInput, Cell, CheckStatus, Relation
from beatguard.batch_kernels import LINE_BLANK, LINE_OK, LINE_OTHER, parse_state_lines, report_batch_kernel

from .statetext import parse_state_line

BLOCK_BYTES = 1 << 20  # bytes of the file parsed at once
HIT_ENTRIES = 1_000_000  # states x pairs of one batch's hit arrays (the batch size follows; 24 MB)


class StateFile:
    """The states of a file for a cell with `joint_names` (`cell_id` names it in messages)."""

    def __init__(self, path: str, cell_id: str, joint_names) -> None:
        self.path, self.cell_id, self.joint_names = path, cell_id, tuple(joint_names)
        self.count = 0  # states, known after validate()
        self._spool = None
        try:
            self._file = open(path, "rb")  # noqa: SIM115 (closed by close())
            regular = stat.S_ISREG(os.fstat(self._file.fileno()).st_mode)
        except OSError as exc:
            raise BadInput(f"--q-file: cannot read {path}: {exc.strerror}", field="q-file") from None
        if not regular:
            self._spool = tempfile.TemporaryFile()  # noqa: SIM115

    def __enter__(self) -> StateFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._file.close()
        if self._spool is not None:
            self._spool.close()

    def validate(self) -> int:
        """Parse every line (BadInput for the first bad one); the number of states."""
        self.count = 0
        for _, states in self._parsed(self._file, self._spool):
            self.count += len(states)
        if not self.count:
            raise BadInput(f"--q-file: {self.path} holds no states", field="q-file")
        return self.count

    def blocks(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """(line numbers (K,), states (K, n)) per block, in file order (after validate())."""
        source = self._spool if self._spool is not None else self._file
        source.seek(0)
        yield from self._parsed(source, None)

    def _parsed(self, source, copy) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        first = 1
        try:
            for block in _line_blocks(source, copy):
                lines, states, n_lines = self._parse(block, first)
                first += n_lines
                yield lines, states
        except OSError as exc:
            raise BadInput(f"--q-file: cannot read {self.path}: {exc.strerror}", field="q-file") from None

    def _parse(self, block: bytes, first: int) -> tuple[np.ndarray, np.ndarray, int]:
        buf = np.frombuffer(block, dtype=np.uint8)
        starts = np.concatenate(([0], np.flatnonzero(buf == 10) + 1)).astype(np.int64)
        n_lines = len(starts) - 1
        values = np.empty((n_lines, len(self.joint_names)))
        kind = np.empty(n_lines, dtype=np.int8)
        parse_state_lines(buf, starts, values, kind)
        for k in np.flatnonzero(kind == LINE_OTHER).tolist():  # errors, and forms left to Python's float
            line = block[starts[k] : starts[k + 1] - 1].decode("utf-8", errors="replace")
            text = line.split("#", 1)[0]
            if not text.strip():
                kind[k] = LINE_BLANK
                continue
            values[k] = parse_state_line(text, f"{self.path}:{first + k}", self.cell_id, self.joint_names)
            kind[k] = LINE_OK
        ok = kind == LINE_OK
        return first + np.flatnonzero(ok), values[ok], n_lines


def _line_blocks(source, copy) -> Iterator[bytes]:
    """Blocks of whole lines, each ending with '\\n' (one is added at the end when missing);
    every block read is also written to `copy` when given."""
    rest = b""
    while True:
        data = source.read(BLOCK_BYTES)
        if copy is not None and data:
            copy.write(data)
        if not data:
            if rest:
                yield rest + b"\n"
            return
        data = rest + data
        cut = data.rfind(b"\n") + 1
        if cut == 0:
            rest = data  # one line longer than a block so far
            continue
        rest = data[cut:]
        yield data[:cut]


@dataclass(frozen=True, slots=True)
class BatchReport:
    """What `report_batch_kernel` found for `states` (see its docstring); `elapsed_us` per state."""

    states: np.ndarray
    status: np.ndarray
    distance: np.ndarray
    pair: np.ndarray
    relation: np.ndarray
    n_limit: np.ndarray
    n_hits: np.ndarray
    hits: np.ndarray
    hit_relation: np.ndarray
    hit_distance: np.ndarray
    elapsed_us: float

    @property
    def all_valid(self) -> bool:
        return not self.status.any()


class BatchReporter:
    """Full reports of many states of `cell` (rad / m, finite), and their JSON lines."""

    def __init__(self, cell: Cell) -> None:
        self.cell = cell
        a = cell.arrays
        self.n_pairs = a.pairs.shape[0]
        self.batch = max(256, HIT_ENTRIES // max(self.n_pairs, 1))
        d = json.dumps
        self._head = {int(s): f'{{"cell": {d(cell.id)}, "valid": {d(s == CheckStatus.VALID)}, "status": {d(s.label)}, '
                      f'"min_distance": ' for s in CheckStatus}  # fmt: skip
        self._mid = f', "margin": {d(cell.margin)}, "closest": '
        self._pair_head = [f'{{"a": {d(x)}, "b": {d(y)}, "distance": ' for x, y in cell.pair_names]
        self._relation_tail = [f', "relation": {d(r.label)}}}' for r in Relation]
        self._pairs_checked = len(cell.pair_names)

    def reports(self, states: np.ndarray) -> Iterator[BatchReport]:
        """Reports of `states` (K, n), in batches of at most `self.batch` states."""
        for first in range(0, len(states), self.batch):
            yield self._report(np.ascontiguousarray(states[first : first + self.batch]))

    def _report(self, q: np.ndarray) -> BatchReport:
        a, n, p = self.cell.arrays, len(q), self.n_pairs
        out = dict(status=np.empty(n, dtype=np.int8), distance=np.empty(n), pair=np.empty(n, dtype=np.int64),
                   relation=np.empty(n, dtype=np.int64), n_limit=np.empty(n, dtype=np.int64),
                   n_hits=np.empty(n, dtype=np.int64), hits=np.empty((n, p), dtype=np.int64),
                   hit_relation=np.empty((n, p), dtype=np.int64), hit_distance=np.empty((n, p)))  # fmt: skip
        start = time.perf_counter()
        report_batch_kernel(q, a.joint_i, a.joint_f, a.fixed_frames, a.shape_i, a.shape_f, a.pairs, self.cell.margin,
                            *out.values())  # fmt: skip
        elapsed = (time.perf_counter() - start) * 1e6 / n
        if (out["n_limit"] < 0).any():  # a non-finite value got past the parser: never a verdict
            raise RuntimeError("non-finite state in a checked batch")
        return BatchReport(states=q, elapsed_us=elapsed, **out)

    def _hit_texts(self, r: BatchReport) -> list[str]:
        """Every state's collisions as JSON objects, state after state."""
        mask = np.arange(self.n_pairs) < r.n_hits[:, None]
        heads, tails = self._pair_head, self._relation_tail
        return [heads[k] + repr(d) + tails[rel] for k, d, rel in
                zip(r.hits[mask].tolist(), r.hit_distance[mask].tolist(), r.hit_relation[mask].tolist())]  # fmt: skip

    def _limits_json(self, q: np.ndarray) -> str:
        lower, upper = self.cell.arrays.joint_f[:, 5], self.cell.arrays.joint_f[:, 6]
        items = [{"joint": self.cell.joint_names[k], "value": float(q[k]), "range": [float(lower[k]), float(upper[k])]}
                 for k in range(len(q)) if not lower[k] <= q[k] <= upper[k]]  # fmt: skip
        return json.dumps(items)

    def json_lines(self, r: BatchReport) -> list[str]:
        """One JSON object per state, as `beatguard check --json` prints it."""
        hits = self._hit_texts(r)
        head, mid, pair_head, relation_tail = self._head, self._mid, self._pair_head, self._relation_tail
        tail = f', "pairs_checked": {self._pairs_checked}, "elapsed_us": {round(r.elapsed_us, 3)!r}}}'
        out = []
        at = 0
        for k, (s, d, p, rel, n_limit, n_hits) in enumerate(zip(r.status.tolist(), r.distance.tolist(), r.pair.tolist(),
                                                                r.relation.tolist(), r.n_limit.tolist(),
                                                                r.n_hits.tolist())):  # fmt: skip
            dist = repr(d) if math.isfinite(d) else "null"
            closest = pair_head[p] + dist + relation_tail[rel] if p >= 0 else "null"
            collisions = ", ".join(hits[at : at + n_hits]) if n_hits else ""
            at += n_hits
            limits = self._limits_json(r.states[k]) if n_limit else "[]"
            out.append(f'{head[s]}{dist}{mid}{closest}, "collisions": [{collisions}], "joint_limit_violations": {limits}'
                       f"{tail}")  # fmt: skip
        return out

    def dicts(self, r: BatchReport) -> list[dict]:
        """The same objects decoded (for the text output)."""
        return [json.loads(line) for line in self.json_lines(r)]


__all__ = ["BLOCK_BYTES", "BatchReport", "BatchReporter", "StateFile"]
