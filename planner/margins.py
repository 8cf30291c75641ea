"""Margins per pair and padding per shape: the cell's own (`[[collision.margin]]`,
`[collision.padding]`, docs/ROBOT_FORMAT.md) and a query's bounded overrides.

A pair p of the collision matrix collides when its distance is below its *threshold*

    T_p = (its rule's margin, or the cell's margin) + padding(a) + padding(b) + query padding

(m). The kernels take one table per query (`margin_table`): `table[0]` the margin M of the
query (the cell's, or `QueryOptions.margin`, plus `QueryOptions.padding`) and `table[1 + p]`
the pair's offset T_p - M; they compare each pair's distance less its offset (its *clearance
distance*) with M, so one number decides every pair and a cell without rules computes exactly
what it did before (every offset 0). Reports add the offset back (`detector`).

A query may change a pair's margin (`QueryOptions.margins`, the requests' `margins`): up,
always; down only for a pair a rule of the cell lets go lower (its `lowest`), and never below
that: a safety integrator sets what a caller may loosen. Units: m.
"""

from __future__ import annotations

import threading
import weakref
from dataclasses import dataclass
from fnmatch import fnmatchcase

import numpy as np

from .errors import BadInput, ModelError
from .model import Cell, MarginRule, Padding


@dataclass(frozen=True, slots=True)
class PairMargin:
    """A query's margin (m, >= 0) for the pairs of shapes `a` and `b` (names or patterns, as
    `MarginRule`): `QueryOptions.margins`, a request's `margins`."""

    a: str
    b: str
    margin: float

    def __post_init__(self) -> None:
        for key in ("a", "b"):
            if not isinstance(getattr(self, key), str) or not getattr(self, key):
                raise BadInput(f"margins: pair names must be non-empty strings, got {getattr(self, key)!r}", field="margins")
        if not isinstance(self.margin, (int, float)) or isinstance(self.margin, bool) or not 0.0 <= self.margin < np.inf:
            raise BadInput(f"margins: expected a margin >= 0 (m), got {self.margin!r}", field="margins")


@dataclass(frozen=True, slots=True, eq=False)
class PairMargins:
    """A compiled cell's margin rules resolved per collision-matrix pair (P pairs): `own` (P,)
    the rule's margin or NaN (the cell's), `lowest` (P,) what a query may lower it to (NaN:
    not lowered), `pad` (P,) the two shapes' padding; `table` (3, P) the three stacked (what
    `cell_digest` covers); `ruled`: whether any rule or padding applies to a pair."""

    own: np.ndarray
    lowest: np.ndarray
    pad: np.ndarray
    ruled: bool
    tables: dict  # (base margin, query padding, query margins) -> margin table (bounded)

    @property
    def table(self) -> np.ndarray:
        return np.stack([self.own, self.lowest, self.pad])


_TABLES_PER_CELL = 32  # query margin tables kept per compiled cell
_cache: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # CellArrays -> PairMargins
_lock = threading.Lock()


def _matches(pattern: str, name: str) -> bool:
    return pattern == name or fnmatchcase(name, pattern)


def _pair_mask(pair_names, a: str, b: str) -> np.ndarray:
    return np.array(
        [(_matches(a, x) and _matches(b, y)) or (_matches(a, y) and _matches(b, x)) for x, y in pair_names], dtype=bool
    )


def check_rule_names(names: tuple[str, ...], margins: tuple[MarginRule, ...], padding: tuple[Padding, ...], file: str) -> None:
    """ModelError naming the field when a rule's name or pattern matches no shape of the cell
    (a typo would silently leave the margin as it was)."""
    known = set(names)
    for i, rule in enumerate(margins):
        for k, pattern in enumerate((rule.a, rule.b)):
            if not any(_matches(pattern, n) for n in known):
                raise ModelError(
                    f"{pattern!r} names no shape of the cell (shapes: {', '.join(sorted(known)[:12])}"
                    f"{', ...' if len(known) > 12 else ''})",
                    file=file,
                    field=f"collision.margin[{i}].pair[{k}]",
                )
    for entry in padding:
        if not any(_matches(entry.link, n) for n in known):
            raise ModelError(f"{entry.link!r} names no shape of the cell", file=file, field=f"collision.padding.{entry.link}")


def pair_margins(cell: Cell) -> PairMargins:
    """The cell's rules per pair (`PairMargins`), computed once per compiled cell."""
    with _lock:
        found = _cache.get(cell.arrays)
    if found is not None:
        return found
    n = len(cell.pair_names)
    own = np.full(n, np.nan)
    lowest = np.full(n, np.nan)
    pad = np.zeros(n)
    spec = cell.spec
    for rule in spec.margins:
        mask = _pair_mask(cell.pair_names, rule.a, rule.b)
        own[mask] = rule.margin
        lowest[mask] = rule.lowest if rule.lowest < rule.margin else np.nan
    if spec.padding:
        shape_pad = {}
        for name in set(cell.shape_names):
            for entry in spec.padding:
                if _matches(entry.link, name):
                    shape_pad[name] = entry.padding
        pad = np.array([shape_pad.get(x, 0.0) + shape_pad.get(y, 0.0) for x, y in cell.pair_names])
    for array in (own, lowest, pad):
        array.flags.writeable = False
    ruled = bool(np.any(~np.isnan(own)) or np.any(pad != 0.0))
    found = PairMargins(own=own, lowest=lowest, pad=pad, ruled=ruled, tables={})
    with _lock:
        _cache[cell.arrays] = found
    return found


def margin_table(cell: Cell, options=None) -> np.ndarray:
    """The kernels' margin table of a query on `cell` (module docstring): a read-only float64
    vector of 1 + P entries, cached per cell and options. `options`: a `QueryOptions` (None:
    the cell's own). BadInput naming `margins[i]` for a query margin that names no pair of the
    matrix or lowers a pair below what the cell allows."""
    base = cell.margin if options is None or options.margin is None else float(options.margin)
    padding = 0.0 if options is None else float(options.padding)
    query = () if options is None else options.margins
    if not query and not cell.spec.margins and not cell.spec.padding:
        return _plain_table(len(cell.pair_names), base + padding)
    pm = pair_margins(cell)
    key = (base, padding, query)
    with _lock:
        found = pm.tables.get(key)
    if found is not None:
        return found
    table = np.empty(1 + len(cell.pair_names))
    table[0] = base + padding
    margin = np.where(np.isnan(pm.own), base, pm.own)
    for i, override in enumerate(query):
        mask = _pair_mask(cell.pair_names, override.a, override.b)
        if not mask.any():
            raise BadInput(
                f"margins[{i}].pair: no pair of the collision matrix is ({override.a!r}, {override.b!r})",
                field=f"margins[{i}].pair",
            )
        floor = np.where(np.isnan(pm.lowest), margin, np.minimum(margin, pm.lowest))[mask]
        if override.margin < floor.max():
            worst = int(np.flatnonzero(mask)[np.argmax(floor)])
            a, b = cell.pair_names[worst]
            allowed = pm.lowest[worst]
            why = (
                f"the cell lets it go down to {allowed:g} m only"
                if not np.isnan(allowed)
                else "the cell does not let it be lowered ([[collision.margin]] lowest)"
            )
            raise BadInput(
                f"margins[{i}].margin: {override.margin:g} m would lower the margin of {a} - {b} ({margin[worst]:g} m): {why}",
                field=f"margins[{i}].margin",
            )
        margin[mask] = override.margin
    table[1:] = margin - base + pm.pad
    table.flags.writeable = False
    with _lock:
        if len(pm.tables) >= _TABLES_PER_CELL:
            del pm.tables[next(iter(pm.tables))]
        pm.tables[key] = table
    return table


_PLAIN_TABLES = 64  # tables without offsets kept (by pair count and margin): shared by every cell
_plain: dict = {}


def _plain_table(n_pairs: int, margin: float) -> np.ndarray:
    """The margin table of a query without margins per pair: `margin`, then n_pairs zeros (one
    read-only table per pair count and margin, so that a cell with per-request loads makes none)."""
    key = (n_pairs, margin)
    found = _plain.get(key)
    if found is None:
        found = np.zeros(1 + n_pairs)
        found[0] = margin
        found.flags.writeable = False
        with _lock:
            if len(_plain) >= _PLAIN_TABLES:
                _plain_ids.discard(id(_plain.pop(next(iter(_plain)))))
            _plain[key] = found
            _plain_ids.add(id(found))
    return found


_plain_ids: set = set()  # ids of the tables `_plain` holds (alive while it holds them)


def is_plain(table: np.ndarray) -> bool:
    """Whether `table` is a table without offsets (`margin_table` of a query without margins per
    pair): reports then need no offsets added. A table with offsets is never taken for one; a
    plain one made otherwise is merely not recognised."""
    return id(table) in _plain_ids


__all__ = ["PairMargin", "PairMargins", "check_rule_names", "is_plain", "margin_table", "pair_margins"]
