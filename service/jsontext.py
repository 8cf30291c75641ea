"""JSON as beatguard reads it: one strict reader for the service's requests and the command
line's JSON (approve files, `--loads` text and files).

Python's `json` takes more than JSON, and three of its habits would misread a request; each
is refused here, as BadInput naming the field (`loads[0].radius`, `trajectory.q[3]`):

- a key given twice in one object (`json` keeps the last: `"radius": 0.05, "radius": 5`);
- `NaN`, `Infinity` and `-Infinity`, which are not JSON;
- nesting deeper than `MAX_DEPTH` arrays and objects (`json` recurses until RecursionError;
  no request needs more than 5 levels).

Numbers are JSON's own grammar, which `json` already reads strictly: ASCII decimal
(`-?digits[.digits][e[+-]digits]`, no `+`, no leading zeros, no `0x10`, no `1_0`, no other
digits than 0-9). An integer of more than 300 digits is read as a float (inf beyond the
double range, which every numeric field refuses as non-finite), instead of Python's
4,300-digit ValueError. Text may start with a UTF-8 byte-order mark; bytes may be UTF-8,
-16 or -32 (`json.detect_encoding`). Syntax errors name the line and column.
"""

from __future__ import annotations

import json
from typing import Any

from beatguard import BadInput

MAX_DEPTH = 32  # arrays and objects inside each other, the outermost counted (a request needs <= 5)


class _Duplicate:
    """An object with a key given twice, kept in place of the dict so that the walk names its path."""

    __slots__ = ("key",)

    def __init__(self, key: str) -> None:
        self.key = key


class _Constant:
    """NaN, Infinity or -Infinity in the text, kept in place so that the walk names its path."""

    __slots__ = ("text",)

    def __init__(self, text: str) -> None:
        self.text = text


def _pairs(pairs: list[tuple[str, Any]]) -> dict | _Duplicate:
    out = dict(pairs)
    if len(out) == len(pairs):
        return out
    seen = set()
    for key, _ in pairs:
        if key in seen:
            return _Duplicate(key)
        seen.add(key)
    return out  # not reached


def _parse_int(text: str):
    return int(text) if len(text) <= 300 else float(text)


# made once (json.loads with options builds a decoder per call)
_DECODER = json.JSONDecoder(object_pairs_hook=_pairs, parse_constant=_Constant, parse_int=_parse_int)
_PLAIN = frozenset((str, int, float, bool, type(None)))


def _key(key: str) -> str:
    return key if len(key) <= 40 else key[:37] + "..."


def _join(path: str, key: str) -> str:
    return f"{path}.{_key(key)}" if path else _key(key)


def _walk(value: Any, path: str, depth: int, field: str) -> tuple[str, str, str] | None:
    """(path, field, problem) of the first duplicate key, NaN/Infinity or nesting past MAX_DEPTH,
    or None. The field is the path, but for an item of an array: the array's (a state's
    number names its state, `q` or `states[3]`, as the requests' own checks do)."""
    kind = type(value)
    if kind is list or kind is dict:
        if depth > MAX_DEPTH:
            return path, path, f"nested deeper than {MAX_DEPTH} arrays and objects"
        items = enumerate(value) if kind is list else value.items()
        if kind is list and set(map(type, value)) <= _PLAIN:  # the common case (a state): no Python loop
            return None
        for key, item in items:
            if type(item) not in _PLAIN:
                where = f"{path}[{key}]" if kind is list else _join(path, key)
                found = _walk(item, where, depth + 1, path if kind is list else where)
                if found is not None:
                    return found
        return None
    if kind is _Duplicate:
        where = _join(path, value.key)
        return where, where, f"key {_key(value.key)!r} given twice in one object (a key may appear once)"
    if kind is _Constant:
        return path, field, f"{value.text} is not JSON: a non-finite number (numbers are finite decimals)"
    return None


def parse_json(text: str | bytes, field: str, label: str | None = None, root: str = "") -> Any:
    """The value of JSON `text` (str, or bytes in UTF-8/16/32), or BadInput.

    A syntax error says `<label or field>: not valid JSON (... at line L column C)`, with
    `field`; a duplicate key, NaN or nesting too deep names the path of the value from `root`
    (`loads[0].radius` for `root="loads"`), after `<label>: ` when a label is given; its field is
    that path (for a number in an array: the array's, `q` for `q[2]`)."""
    try:
        if isinstance(text, bytes):
            text = text.decode(json.detect_encoding(text), "surrogatepass")
        value = _DECODER.decode(text.removeprefix("\ufeff"))
    except json.JSONDecodeError as exc:
        raise BadInput(
            f"{label or field}: not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno})", field=field
        ) from None
    except UnicodeDecodeError as exc:
        raise BadInput(f"{label or field}: not valid JSON (not {exc.encoding} text at byte {exc.start})", field=field) from None
    except RecursionError:  # deeper than Python's recursion limit, so deeper than MAX_DEPTH
        raise BadInput(f"{label or field}: nested deeper than {MAX_DEPTH} arrays and objects", field=field) from None
    found = _walk(value, root, 1, root)
    if found is None:
        return value
    path, named, problem = found
    path = path or field
    raise BadInput(f"{label}: {path}: {problem}" if label else f"{path}: {problem}", field=named or field)


__all__ = ["MAX_DEPTH", "parse_json"]
