"""A file of states (`beatguard check --q-file`): read in blocks, checked in batches.

`StateFile` reads the file twice, block by block, so that memory stays bounded whatever the
file's size: `validate()` parses every line first (a bad line is BadInput naming the line and
the column, before any state is checked or printed), then `blocks()` parses it again for
checking. A file that cannot be read twice (a pipe) is copied to a temporary file by the
first pass. Lines end at '\\n'; '#' starts a comment; blank lines are skipped; each state
line follows `statetext` (exactly one finite number per joint). A UTF-8 byte-order mark at
the start of the file is skipped. A line longer than `MAX_LINE_BYTES` is refused, naming
it, as soon as that many bytes without a '\\n' have been read: memory stays bounded by the
block size whatever the file holds (one line of a gigabyte included).

`BatchReporter` checks the states of a block with `batch_kernels.report_batch_kernel` and
writes each state's JSON as `schema.verdict_json` (the one definition) + `json.dumps` do, its
lines compiled (`qfile_kernels.report_json_kernel`, tested against it), except `elapsed_us`:
there it is the kernel's wall time for the batch divided by its number of states.
"""

from __future__ import annotations

import json
import os
import stat
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from beatguard import BadInput, Cell, CheckStatus, JointLimitViolation, PairResult, Relation, Verdict
from beatguard._core.batch_kernels import report_batch_kernel
from beatguard.margins import margin_table

from . import qfile_kernels as bk
from .qfile_kernels import LINE_BLANK, LINE_OK, LINE_OTHER, parse_state_lines
from .schema import verdict_json
from .sentcell import digest_of
from .statetext import parse_state_line

BLOCK_BYTES = 1 << 20  # bytes of the file parsed at once
MAX_LINE_BYTES = 1 << 16  # bytes of one line, its '\n' and comment included (a state of 1,000 joints takes ~25 KB)
_BOM = b"\xef\xbb\xbf"
HIT_ENTRIES = 1_000_000  # states x pairs of one batch's hit arrays (the batch size follows; 24 MB)


class StateFile:
    """The states of a file for a cell with `joint_names` (`cell_id` names it in messages)."""

    def __init__(self, path: str, cell_id: str, joint_names) -> None:
        self.path, self.cell_id, self.joint_names = path, cell_id, tuple(joint_names)
        self.count = 0  # states, known after validate()
        self._spool = None
        try:
            self._file = open(path, "rb")  # closed by close()
            regular = stat.S_ISREG(os.fstat(self._file.fileno()).st_mode)
        except OSError as exc:
            raise BadInput(f"--q-file: cannot read {path}: {exc.strerror}", field="q-file") from None
        if not regular:
            self._spool = tempfile.TemporaryFile()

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
        for _, states in self._parsed(self._file, self._spool, convert=False):
            self.count += len(states)
        if not self.count:
            raise BadInput(f"--q-file: {self.path} holds no states", field="q-file")
        return self.count

    def blocks(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """(line numbers (K,), states (K, n)) per block, in file order (after validate())."""
        source = self._spool if self._spool is not None else self._file
        source.seek(0)
        yield from self._parsed(source, None)

    def _parsed(self, source, copy, convert: bool = True) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        first = 1
        try:
            for block in _line_blocks(source, copy):
                lines, states, n_lines = self._parse(block, first, convert)
                first += n_lines
                yield lines, states
        except _LongLine as exc:
            raise BadInput(
                f"{self.path}:{first + exc.line}: line longer than {MAX_LINE_BYTES} bytes (the limit of one state's line)",
                field="q-file",
            ) from None
        except OSError as exc:
            raise BadInput(f"--q-file: cannot read {self.path}: {exc.strerror}", field="q-file") from None

    def _parse(self, block: bytes, first: int, convert: bool) -> tuple[np.ndarray, np.ndarray, int]:
        """Line numbers, states and the number of lines of a block (without `convert`, the states'
        values are not computed, except for the lines Python reads)."""
        buf = np.frombuffer(block, dtype=np.uint8)
        starts = np.concatenate(([0], np.flatnonzero(buf == 10) + 1)).astype(np.int64)
        n_lines = len(starts) - 1
        long = np.flatnonzero(np.diff(starts) > MAX_LINE_BYTES + 1)  # + 1: the '\n'
        if len(long):
            raise _LongLine(int(long[0]))
        values = np.empty((n_lines, len(self.joint_names)))
        kind = np.empty(n_lines, dtype=np.int8)
        parse_state_lines(buf, starts, values, kind, convert)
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


_RELATIONS = tuple(Relation)  # by the kernels' relation code


class _LongLine(Exception):
    """A line longer than MAX_LINE_BYTES: `line` counts from the first line of the block being read (0)."""

    def __init__(self, line: int) -> None:
        self.line = line


def _line_blocks(source, copy) -> Iterator[bytes]:
    """Blocks of whole lines, each ending with '\\n' (one is added at the end when missing), a
    leading UTF-8 byte-order mark left out; every block read is also written to `copy` when
    given. _LongLine (line 0: the first of the next block) once more than MAX_LINE_BYTES follow
    the last '\\n', before anything more is read: memory stays within a block and a line."""
    rest = b""
    first = True
    while True:
        data = source.read(BLOCK_BYTES)
        if copy is not None and data:
            copy.write(data)
        if first:
            data = data.removeprefix(_BOM)
            first = False
        if not data:
            if rest:
                yield rest + b"\n"
            return
        data = rest + data
        cut = data.rfind(b"\n") + 1
        rest = data[cut:]
        if cut:
            yield data[:cut]
        if len(rest) > MAX_LINE_BYTES:
            raise _LongLine(0)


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

    def __init__(self, cell: Cell, options=None) -> None:
        self.cell = cell
        a = cell.arrays
        self.n_pairs = a.pairs.shape[0]
        self.batch = max(256, HIT_ENTRIES // max(self.n_pairs, 1))
        self._pairs_checked = len(cell.pair_names)
        self._digest = digest_of(cell)  # each state's `cell_digest`, as `handlers.handle` names it
        # Links of several shapes: a pair of links is reported once, by its closest shapes, with
        # their indices; the compiled line writer knows neither, so such cells take Python's.
        # So do cells whose pairs have margins of their own (`beatguard.margins`): each report
        # names its deciding pair's margin.
        self._margins = margin_table(cell, options)  # `options`: a request's margins (`requests.query_options`)
        self._several = any(part >= 0 for part in cell.shape_parts) or bool((self._margins[1:] != 0.0).any())
        self._joint_names = cell.joint_names
        self._out = self._text = None  # arrays reused from batch to batch
        d = json.dumps
        heads = [
            f'{{"cell": {d(cell.id)}, "valid": {d(s == CheckStatus.VALID)}, "status": {d(s.label)}, "min_distance": '
            for s in sorted(CheckStatus)
        ]
        fixed = heads + [  # in F_* order; F_TAIL is set per batch
            f', "margin": {d(cell.margin)}, "closest": ',
            "null",
            ', "collisions": [',
            '], "joint_limit_violations": ',
            "[]",
            "",
            ", ",
        ]
        pair_heads = [f'{{"a": {d(x)}, "b": {d(y)}, "distance": ' for x, y in cell.pair_names]
        relation_tails = [f', "relation": {d(r.label)}}}' for r in Relation]
        self._fragments = [f.encode() for f in fixed + pair_heads + relation_tails]
        longest_pair = max(map(len, pair_heads + [""])) + max(map(len, relation_tails))
        self._line_bound = (
            sum(map(len, self._fragments[: bk.F_PAIR])) + longest_pair + 2 * 25 + 100 + len(self._digest) + 20
        )  # bytes; the tail's `cell_digest` too
        self._hit_bound = longest_pair + 25 + 2

    def reports(self, states: np.ndarray) -> Iterator[BatchReport]:
        """Reports of `states` (K, n), in batches of at most `self.batch` states. Each report's
        arrays are reused by the next one: use a report before asking for the next."""
        for first in range(0, len(states), self.batch):
            yield self._report(np.ascontiguousarray(states[first : first + self.batch]))

    def _arrays(self, n: int) -> dict:
        """The kernel's output arrays for n <= self.batch states (allocated once: no page faults per batch)."""
        if self._out is None:
            b, p = self.batch, self.n_pairs
            self._out = dict(
                status=np.empty(b, dtype=np.int8),
                distance=np.empty(b),
                pair=np.empty(b, dtype=np.int64),
                relation=np.empty(b, dtype=np.int64),
                n_limit=np.empty(b, dtype=np.int64),
                n_hits=np.empty(b, dtype=np.int64),
                hits=np.empty((b, p), dtype=np.int64),
                hit_relation=np.empty((b, p), dtype=np.int64),
                hit_distance=np.empty((b, p)),
            )
        return {key: value[:n] for key, value in self._out.items()}

    def _report(self, q: np.ndarray) -> BatchReport:
        a, n = self.cell.arrays, len(q)
        out = self._arrays(n)
        start = time.perf_counter()
        report_batch_kernel(q, a.joint_i, a.joint_f, a.fixed_frames, a.shape_i, a.shape_f, a.pairs, self._margins, *out.values())
        elapsed = (time.perf_counter() - start) * 1e6 / n
        if (out["n_limit"] < 0).any():  # a non-finite value got past the parser: never a verdict
            raise RuntimeError("non-finite state in a checked batch")
        return BatchReport(states=q, elapsed_us=elapsed, **out)

    def _limits(self, q: np.ndarray) -> list[JointLimitViolation]:
        lower, upper = self.cell.lower, self.cell.upper
        return [
            JointLimitViolation(joint=self._joint_names[k], value=float(q[k]), lower=float(lower[k]), upper=float(upper[k]))
            for k in range(len(q))
            if not lower[k] <= q[k] <= upper[k]
        ]

    def verdict(self, r: BatchReport, k: int) -> Verdict:
        """State k's `Verdict`, as `check` gives it (elapsed_us: the batch's share)."""
        names, parts, margins = self.cell.pair_names, self.cell.pair_parts, self._margins

        def pair(p: int, d: float, rel: int) -> PairResult:  # d: a clearance distance (`beatguard.margins`)
            off = float(margins[1 + p])
            own = float(margins[0]) + off if off != 0.0 else float("nan")
            return PairResult(names[p][0], names[p][1], d + off, _RELATIONS[rel], parts[p][0], parts[p][1], own)

        collisions, seen = [], set()  # hits come closest first: each pair of names once
        n_hits = int(r.n_hits[k])
        for h, dist, rel in zip(
            r.hits[k, :n_hits].tolist(), r.hit_distance[k, :n_hits].tolist(), r.hit_relation[k, :n_hits].tolist()
        ):
            if names[h] not in seen:
                seen.add(names[h])
                collisions.append(pair(h, dist, rel))
        d, p = float(r.distance[k]), int(r.pair[k])
        off = float(margins[1 + p]) if p >= 0 else 0.0  # the deciding pair's own distance and margin
        return Verdict(
            status=CheckStatus(int(r.status[k])),
            min_distance=d + off,
            margin=float(margins[0]) + off,
            closest=pair(p, d, int(r.relation[k])) if p >= 0 else None,
            collisions=tuple(collisions),
            joint_limit_violations=tuple(self._limits(r.states[k])) if r.n_limit[k] else (),
            pairs_checked=self._pairs_checked,
            elapsed_us=r.elapsed_us,
        )

    def state_dict(self, r: BatchReport, k: int) -> dict:
        """State k's object: `schema.verdict_json` of its verdict, the one definition of a
        state's JSON (with the `cell_digest` that `handlers.handle` adds)."""
        return {**verdict_json(self.cell, self.verdict(r, k)), "cell_digest": self._digest}

    def json_bytes(self, r: BatchReport) -> bytes | memoryview:
        """Every state's `json.dumps(state_dict)` line, each ending with '\\n', written by
        `qfile_kernels.report_json_kernel` (a line with a number it leaves to Python's repr: here);
        bytes-like, valid until the next call."""
        n = len(r.states)
        if self._several:
            return b"".join(json.dumps(self.state_dict(r, k)).encode() + b"\n" for k in range(n))
        frags = list(self._fragments)
        frags[bk.F_TAIL] = (
            f', "pairs_checked": {self._pairs_checked}, "elapsed_us": {round(r.elapsed_us, 3)!r}, '
            f'"cell_digest": "{self._digest}"}}\n'
        ).encode()
        frag_at = np.zeros(len(frags) + 1, dtype=np.int64)
        frag_at[1:] = np.cumsum([len(f) for f in frags])
        limited = np.flatnonzero(r.n_limit).tolist()
        limit_len = np.zeros(n, dtype=np.int64)
        limit_text = [json.dumps([v.as_dict() for v in self._limits(r.states[k])]).encode() for k in limited]
        limit_len[limited] = [len(t) for t in limit_text]
        limits_at = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(limit_len, out=limits_at[1:])
        slot_at = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(self._line_bound + self._hit_bound * r.n_hits + limit_len, out=slot_at[1:])
        if self._text is None or len(self._text) < slot_at[-1]:
            self._text = np.empty(max(slot_at[-1], 2 * (self._text.size if self._text is not None else 0)), dtype=np.uint8)
        out = self._text
        line_at = np.empty(n + 1, dtype=np.int64)
        left = bk.report_json_kernel(
            r.status,
            r.distance,
            r.pair,
            r.relation,
            r.n_hits,
            r.hits,
            r.hit_relation,
            r.hit_distance,
            np.frombuffer(b"".join(frags), dtype=np.uint8),
            frag_at,
            self.n_pairs,
            np.frombuffer(b"".join(limit_text) or b" ", dtype=np.uint8),
            limits_at,
            slot_at,
            out,
            line_at,
        )
        if left < 0:
            raise RuntimeError("a JSON line overran its bound")
        if not left:
            return memoryview(out[: line_at[-1]])  # no copy: valid until the next call
        empty = np.flatnonzero(line_at[1:] == line_at[:-1]).tolist()
        parts, at = [], 0
        for k in empty:
            parts += [out[at : line_at[k]].tobytes(), json.dumps(self.state_dict(r, k)).encode(), b"\n"]
            at = line_at[k + 1]
        parts.append(out[at : line_at[-1]].tobytes())
        return b"".join(parts)

    def dicts(self, r: BatchReport) -> list[dict]:
        """Every state's object (for the text output)."""
        return [self.state_dict(r, k) for k in range(len(r.states))]


__all__ = ["BLOCK_BYTES", "MAX_LINE_BYTES", "BatchReport", "BatchReporter", "StateFile"]
