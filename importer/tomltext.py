"""TOML text of plain data (what `tomllib.loads` gives back): the cell files the importers write.

Only what cell and robot files hold: strings, booleans, whole and finite or non-finite floats,
lists (inline arrays; lists of mappings as `[[tables]]` at the top level and under tables),
mappings (`[tables]`). `tomllib.loads(dumps(data)) == data` for such data (tested)."""

from __future__ import annotations

import json
import math
from typing import Any

__all__ = ["dumps"]


def dumps(data: dict, header: str = "") -> str:
    """The TOML text of `data` (a mapping), after `header` (comment lines, each "# ...")."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    _table(lines, data, ())
    return "\n".join(lines).lstrip("\n") + "\n"


def _is_tables(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _table(lines: list[str], table: dict, path: tuple[str, ...]) -> None:
    for key, value in table.items():
        if not isinstance(value, dict) and not _is_tables(value):
            lines.append(f"{_key(key)} = {_value(value)}")
    for key, value in table.items():
        if isinstance(value, dict):
            lines += ["", f"[{'.'.join(_key(k) for k in (*path, key))}]"]
            _table(lines, value, (*path, key))
        elif _is_tables(value):
            for item in value:
                lines += ["", f"[[{'.'.join(_key(k) for k in (*path, key))}]]"]
                _table(lines, item, (*path, key))


def _key(key: str) -> str:
    if key and all(c.isascii() and (c.isalnum() or c in "_-") for c in key):
        return key
    return json.dumps(key)


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(value, (list, tuple)):
        items = [_value(v) for v in value]
        if any(isinstance(v, (list, tuple, dict)) for v in value) and sum(len(t) + 2 for t in items) > 100:
            return "[\n" + "".join(f"    {t},\n" for t in items) + "]"  # one row per line: points, pairs
        return "[" + ", ".join(items) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"no TOML form for {type(value).__name__}")
