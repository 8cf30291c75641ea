"""Joint states written as text: `--q`, `--start`, `--goal` and each line of a `--q-file`.

A state is numbers separated by commas and/or whitespace, exactly one number per joint. A
comma with nothing but whitespace (or the start or end of the text) on one side of it is an
empty field, and an empty field is an error, never skipped. Positions are 1-based: fields
are counted from the left; a column names the character, and for an empty field it is the
comma that ends it (at the end of the text, the comma that begins it).

A number is ASCII decimal, nothing else (`DECIMAL`): an optional sign, digits with an
optional point (`5`, `5.`, `.5`, `-0.25`), an optional exponent (`1e-3`, `2E+2`). Python's
`float` takes more, and each of these is refused naming its field: `1_0` (a digit
separator: is it 10?), `0x10`, full-width or Arabic-Indic digits (`１`, `١`), and the words
`inf`, `nan`, `infinity` (never a joint value). A decimal too large for a double (`1e999`)
is a number, refused as non-finite naming the joint. The number options of the command line
(`--time-limit`, `--beat`, `--seed`, ...) follow the same grammar (`float_arg`, `int_arg`).
"""

from __future__ import annotations

import argparse
import math
import re

from beatguard import BadInput

DECIMAL = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")  # what the compiled parser accepts
INTEGER = re.compile(r"[+-]?[0-9]+")


def decimal(text: str) -> float | None:
    """The value of `text` when it is an ASCII decimal number (`DECIMAL`, nothing around it), else None."""
    return float(text) if DECIMAL.fullmatch(text) else None


def _not_a_number(part: str) -> str:
    """Why `part` is not a number, for the message."""
    if not part.isascii():
        return "is not a number (ASCII digits 0-9 only)"
    if part.strip("+-").lower() in ("inf", "infinity", "nan"):
        return "is not a number (numbers are finite decimals)"
    return "is not a number (ASCII decimal: [+-]digits[.digits][e[+-]digits])"


def fields(text: str) -> list[tuple[int, str]]:
    """(column, text) of every field of `text`; an empty field has text ''."""
    out: list[tuple[int, str]] = []
    n = len(text)
    i = 0
    comma = -1  # index of the comma that opened the current field, -1 when none is open
    while True:
        while i < n and text[i].isspace():
            i += 1
        if i == n:
            if comma >= 0:  # a trailing comma
                out.append((comma + 1, ""))
            return out
        if text[i] == ",":
            if comma >= 0 or not out:  # two commas in a row, or a leading comma
                out.append((i + 1, ""))
            comma = i
            i += 1
            continue
        j = i
        while j < n and text[j] != "," and not text[j].isspace():
            j += 1
        out.append((i + 1, text[i:j]))
        comma = -1
        i = j


def _excerpt(text: str, column: int) -> str:
    """The text up to two characters past `column`, quoted; '...' when there is more."""
    shown = text[: column + 2]
    return '"' + shown + ('..."' if len(text) > len(shown) else '"')


def parse_state_text(text: str, where: str) -> list[float]:
    """The numbers of one state given as an argument (`where` = "--q", ...); BadInput naming
    `where` and the field. The count is checked against the cell by the request's validation."""
    values = []
    parts = fields(text)
    if not parts:
        raise BadInput(f"{where}: no joint values given", field=where)
    for k, (column, part) in enumerate(parts, start=1):
        if not part:
            raise BadInput(f"{where}: field {k} is empty ({_excerpt(text, column)})", field=where)
        value = decimal(part)
        if value is None:
            raise BadInput(f"{where}: value {k} {part!r} {_not_a_number(part)}", field=where)
        values.append(value)
    return values


def parse_state_line(text: str, where: str, cell_id: str, joint_names: tuple[str, ...] | list[str]) -> list[float]:
    """One line of a state file (comment already removed), `where` = "file:line": exactly one
    finite number per joint of the cell, or BadInput naming the line and the column."""
    parts = fields(text)
    values = []
    for k, (column, part) in enumerate(parts, start=1):
        if not part:
            raise BadInput(f"{where}:{column}: field {k} is empty", field="q-file")
        value = decimal(part)
        if value is None:
            raise BadInput(f"{where}:{column}: value {k} {part!r} {_not_a_number(part)}", field="q-file")
        values.append(value)
    if len(values) != len(joint_names):
        raise BadInput(
            f"{where}: expected {len(joint_names)} joint values for cell {cell_id!r}, got {len(values)}", field="q-file"
        )
    bad = [name for name, v in zip(joint_names, values) if not math.isfinite(v)]
    if bad:
        raise BadInput(f"{where}: non-finite value for joint(s) {', '.join(bad)}", field="q-file")
    return values


def float_arg(text: str) -> float:
    """argparse type of a number option: an ASCII decimal (`DECIMAL`), else argparse's error (exit 2)."""
    value = decimal(text.strip())
    if value is None:
        raise argparse.ArgumentTypeError(f"{text!r} {_not_a_number(text.strip())}")
    return value


def int_arg(text: str) -> int:
    """argparse type of a whole-number option: ASCII digits with an optional sign, else argparse's error (exit 2)."""
    if not INTEGER.fullmatch(text.strip()):
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number (ASCII digits 0-9, optional sign)")
    return int(text)


__all__ = ["DECIMAL", "decimal", "fields", "float_arg", "int_arg", "parse_state_line", "parse_state_text"]
