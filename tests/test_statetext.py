"""State text (--q, --start, --goal, render's --q, --q-file lines): one number per joint, no
empty field, positions named."""

import json

import numpy as np
import pytest
from beatguard import BadInput, load_cell
from beatguard.service.cli import main
from beatguard.service.qfile_kernels import LINE_BLANK, LINE_OK, LINE_OTHER, parse_state_lines
from beatguard.service.requests import joint_matrix
from beatguard.service.statetext import decimal, fields, float_arg, int_arg, parse_state_line, parse_state_text


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize(
    "text, message",
    [
        ("0,,0,0,0,0,0", '--q: field 2 is empty ("0,,0,...")'),
        (",0,0,0,0,0,0", "--q: field 1 is empty"),
        ("0,0,0,0,0,0,", "--q: field 7 is empty"),
        ("0, ,0,0,0,0", "--q: field 2 is empty"),
        ("0 0 0 0 0,", "--q: field 6 is empty"),
        ("0,0,0,0,0,0,0", "expected 6 joint values for cell 'sr10c'"),
    ],
)
def test_empty_or_extra_field_in_q_is_exit_2(capsys, text, message):
    code, out, err = run(capsys, "check", "sr10c", "--q", text, "--json")
    assert code == 2 and out == ""
    assert message in err and "Traceback" not in err


@pytest.mark.parametrize("option", ["--start", "--goal"])
def test_empty_field_in_plan_states_is_exit_2(capsys, option):
    states = {"--start": "0,0,0,0,0,0", "--goal": "0,0,0,0,0,0"}
    states[option] = "0,0,,0,0,0,0"
    code, out, err = run(capsys, "plan", "sr10c", "--start", states["--start"], "--goal", states["--goal"])
    assert code == 2 and out == ""
    assert f"{option}: field 3 is empty" in err


def test_empty_field_in_render_q_is_exit_2(capsys, tmp_path):
    code, _, err = run(capsys, "render", "sr10c", "--q", "0,0,0,0,0,0,", "-o", str(tmp_path / "x.png"))
    assert code == 2 and "--q: field 7 is empty" in err
    assert not (tmp_path / "x.png").exists()


def test_separators_commas_and_whitespace():
    assert parse_state_text(" 1, 2 ,3\t4  5,6 ", "--q") == [1, 2, 3, 4, 5, 6]
    assert fields("0, ,0") == [(1, "0"), (4, ""), (5, "0")]
    assert fields(",,") == [(1, ""), (2, ""), (2, "")]


def test_file_line_messages_name_line_and_column():
    names = ("j1", "j2", "j3")
    with pytest.raises(BadInput, match=r"^s\.txt:3:5: field 2 is empty$"):
        parse_state_line("0.1,,0", "s.txt:3", "c", names)
    with pytest.raises(BadInput, match=r"^s\.txt:7: expected 3 joint values for cell 'c', got 4$"):
        parse_state_line("1 2 3 4", "s.txt:7", "c", names)
    with pytest.raises(BadInput, match=r"^s\.txt:2:3: value 2 'x' is not a number \(ASCII decimal"):
        parse_state_line("1 x 3", "s.txt:2", "c", names)
    with pytest.raises(BadInput, match=r"^s\.txt:2: non-finite value for joint\(s\) j2$"):
        parse_state_line("1 1e999 3", "s.txt:2", "c", names)


def test_q_file_empty_and_extra_fields(capsys, tmp_path):
    path = tmp_path / "states.txt"
    path.write_text("0,0,0,0,0,0\n# a comment\n0.1,,0,0,0,0,0\n")
    code, out, err = run(capsys, "check", "sr10c", "--q-file", str(path), "--json")
    assert code == 2 and out == ""
    assert f"{path}:3:5: field 2 is empty" in err
    path.write_text("0,0,0,0,0,0\n" * 6 + "0,0,0,0,0,0,0\n")
    code, out, err = run(capsys, "check", "sr10c", "--q-file", str(path), "--json")
    assert code == 2 and out == ""
    assert f"{path}:7: expected 6 joint values for cell 'sr10c', got 7" in err


def test_joint_matrix_error_carries_the_index():
    cell = load_cell("sr10c")
    with pytest.raises(BadInput) as info:
        joint_matrix(cell, [[0.0] * 6, [0.0] * 6, [0.0] * 7], "states", "rad")
    assert info.value.index == 2
    assert str(info.value).startswith("states[2]: expected 6 joint values")
    assert info.value.detail.startswith("expected 6 joint values")


def test_explain_q_file_goes_through_per_state_requests(capsys, tmp_path):
    path = tmp_path / "states.txt"
    path.write_text("0,0,0,0,0,0\n\n0,0,0,0,0,0\n")
    code, out, _ = run(capsys, "check", "sr10c", "--q-file", str(path), "--explain", "--json")
    assert code in (0, 1) and len(out.splitlines()) == 2
    assert all("pairs" in json.loads(line) for line in out.splitlines())


def _kernel_parse(text: str, n: int, convert: bool = True):
    data = text.encode()
    buf = np.frombuffer(data, dtype=np.uint8)
    starts = np.concatenate(([0], np.flatnonzero(buf == 10) + 1)).astype(np.int64)
    values = np.zeros((len(starts) - 1, n))
    kind = np.zeros(len(starts) - 1, dtype=np.int8)
    parse_state_lines(buf, starts, values, kind, convert)
    return kind, values


def test_parse_kernel_accepts_only_plain_numbers_and_matches_float():
    rng = np.random.default_rng(7)
    x = np.concatenate([rng.uniform(-7, 7, 3000), rng.normal(0, 1e-9, 300), 10.0 ** rng.uniform(-320, 290, 300)])
    tokens = [repr(v) for v in x.tolist()] + [
        "1e-320",
        "2.4703282292062328e-324",
        "1.7976931348623157e299",
        "+1.5",
        ".5",
        "5.",
        "-0.0",
        "1E5",
        "0.1000000000000000055511151231257827",
    ]
    tokens += ["9" * 40, "0." + "3" * 60, "1e+0007"]
    rows = [tokens[k : k + 3] for k in range(0, len(tokens) - 2, 3)]
    text = "".join(" , ".join(r) + "\n" for r in rows)
    kind, values = _kernel_parse(text, 3)
    assert (kind == LINE_OK).all()
    expected = np.array([[float(t) for t in r] for r in rows])
    assert np.array_equal(values.view(np.int64), expected.view(np.int64))  # bit for bit as Python's float
    odd = [
        "1,,2,3",
        ",1,2,3",
        "1,2,3,",
        "1 2",
        "1 2 3 4",
        "1_0 2 3",
        "nan 1 2",
        "1e999 1 2",
        "0x1p3 1 2",
        "1e 2 3",
        "1\r2 3",
        "1\x0b2 3",
        "١ 2 3",
        "1.7976931348623157e308 0 0",
    ]  # fmt: skip (the last: perhaps too large)
    kind, _ = _kernel_parse("".join(line + "\n" for line in odd), 3)
    assert (kind == LINE_OTHER).all()
    kind, _ = _kernel_parse("".join(line + "\n" for line in odd + ["1 2 3", "1e299 0 0", "0.001e301 0 0"]), 3, convert=False)
    assert kind.tolist() == [LINE_OTHER] * len(odd) + [LINE_OK, LINE_OK, LINE_OTHER]  # classified alike without converting
    kind, values = _kernel_parse("\n  \t\n# only a comment\n1 2 3 # and a comment\r\n1,2\t,3#x\n", 3)
    assert kind.tolist() == [LINE_BLANK, LINE_BLANK, LINE_BLANK, LINE_OK, LINE_OK]
    assert values[3:].tolist() == [[1, 2, 3], [1, 2, 3]]


# One grammar: `statetext` defines it; the compiled parser is a fast subset of it that leaves
# every other line to statetext. On one corpus of edge cases, and on random lines from their
# pieces: a line the kernel takes (LINE_OK) statetext takes with the same values, bit for bit; a
# line the kernel calls blank statetext finds blank; the kernel takes nothing statetext refuses.
GRAMMAR_CORPUS = [
    b"1 2 3",
    b"-1 -2.5 -0.0",
    b"+1,+2,+3",
    b"1e5 1E-5 2e+2",
    b".5 5. 0.0",
    b"007 -007 1e0007",
    b"1 , 2 , 3",
    b"1,2\t,3",
    b"\t1\t2\t3\t",
    b"1 2 3 # a comment",
    b"1,2,3#x",
    b"1 2 3\r",
    b"",
    b"   ",
    b"\t",
    b"# only a comment",
    b"  # indented comment",
    b"\r",
    b"nan 1 2",
    b"inf 1 2",
    b"-inf 1 2",
    b"Infinity 1 2",
    b"NaN 1 2",
    b"1e999 1 2",
    b"-1e999 1 2",
    b"1,,2,3",
    b",1,2,3",
    b"1,2,3,",
    b"1 2",
    b"1 2 3 4",
    b"1_0 2 3",
    b"0x10 2 3",
    b"1e 2 3",
    b". 2 3",
    b"+ 2 3",
    b"--1 2 3",
    b"1.2.3 2 3",
    b"e5 2 3",
    b"1\r2 3",
    b"1\x0b2 3",
    b"1\x0c2 3",
    b"\xef\xbc\x91 2 3",
    b"\xd9\xa1 2 3",
    b"1 2 \xff",
    b"\xff\xfe 1 2 3",
    b"1 2 3 \x80",
    b"0.001e301 0 0",
    b"1e299 0 0",
    b"1.7976931348623157e308 0 0",
    b"2.4703282292062328e-324 0 0",
    b"9" * 40 + b" 0 0",
    b"0." + b"3" * 60 + b" 0 0",
]
_PIECES = [
    b"1",
    b"-2.5",
    b"+.5",
    b"5.",
    b"1e3",
    b"-0",
    b"1e-320",
    b"nan",
    b"1_0",
    b"e",
    b".",
    b"\xff",
    b"#",
    b",",
    b" ",
    b"\t",
    b"\r",
    b"1e400",
    b"0.001e305",
]


def _statetext_outcome(line: bytes):
    """ "blank", the values, or "refused": `statetext` alone on one state-file line (as qfile
    reads it: UTF-8 with replacement, the comment cut)."""
    text = line.decode("utf-8", errors="replace").split("#", 1)[0]
    if not text.strip():
        return "blank"
    try:
        return parse_state_line(text, "f:1", "c", ("a", "b", "c"))
    except BadInput:
        return "refused"


def _grammar_lines() -> list[bytes]:
    rng = np.random.default_rng(19)
    random_lines = [b"".join(_PIECES[k] for k in rng.integers(0, len(_PIECES), rng.integers(0, 9))) for _ in range(4000)]
    return [line.replace(b"\n", b"") for line in GRAMMAR_CORPUS + random_lines]


def test_the_compiled_parser_is_a_subset_of_statetexts_grammar():
    lines = _grammar_lines()
    data = b"".join(line + b"\n" for line in lines)
    buf = np.frombuffer(data, dtype=np.uint8)
    starts = np.concatenate(([0], np.flatnonzero(buf == 10) + 1)).astype(np.int64)
    values = np.zeros((len(lines), 3))
    kind = np.zeros(len(lines), dtype=np.int8)
    parse_state_lines(buf, starts, values, kind, True)
    seen = set()
    for line, k, row in zip(lines, kind.tolist(), values):
        expected = _statetext_outcome(line)
        if k == LINE_OK:
            assert isinstance(expected, list), (line, expected)
            assert np.array_equal(row.view(np.int64), np.array(expected).view(np.int64)), line
        elif k == LINE_BLANK:
            assert expected == "blank", (line, expected)
        seen.add((k, expected if isinstance(expected, str) else "values"))
    # every outcome is in the corpus: lines each takes, blank lines, lines only statetext takes
    assert seen >= {(LINE_OK, "values"), (LINE_BLANK, "blank"), (LINE_OTHER, "refused"), (LINE_OTHER, "values")}
    assert _statetext_outcome(b"0.001e301 0 0") == [1e298, 0.0, 0.0]  # left to statetext (it may overflow)


# --------------------------------------------------------------------------- numbers are ASCII decimal


NOT_DECIMAL = ["1_0", "4_5", "0x10", "\uff11", "\u0661", "1\u0660", "inf", "-inf", "nan", "Infinity", "1e", ".", "+"]


@pytest.mark.parametrize("token", NOT_DECIMAL)
def test_q_numbers_are_ascii_decimal(capsys, token):
    """`1_0` is not 10, `4_5` not 45 degrees, a full-width or Arabic-Indic digit not 1: exit 2
    naming the value's index, never a verdict."""
    for deg in ([], ["--deg"]):
        code, out, err = run(capsys, "check", "sr10c", *deg, "--q", f"0,{token},0,0,0,0", "--json")
        assert code == 2 and out == "", err
        assert f"--q: value 2 {token!r} is not a number" in err


@pytest.mark.parametrize("option", ["--start", "--goal"])
def test_plan_states_are_ascii_decimal(capsys, option):
    states = {"--start": "0,0,0,0,0,0", "--goal": "0,0,0,0,0,0"}
    states[option] = "0,0,1_0,0,0,0"
    code, out, err = run(capsys, "plan", "sr10c", "--start", states["--start"], "--goal", states["--goal"])
    assert code == 2 and out == "" and f"{option}: value 3 '1_0' is not a number" in err


def test_decimal_grammar_is_the_compiled_parsers():
    """What `statetext.decimal` takes is exactly what the compiled parser takes (LINE_OK), and
    both read it as Python's float does."""
    good = ["0", "-0.0", "+1.5", ".5", "5.", "1e5", "1E+05", "-2.5e-3", "007", "0.1000000000000000055511151231257827"]
    for token in good:
        assert decimal(token) == float(token)
        kind, values = _kernel_parse(f"{token} 0 0\n", 3)
        assert kind.tolist() == [LINE_OK] and values[0, 0] == float(token)
    for token in NOT_DECIMAL + ["1 0", " 1", "1.2.3", "--1", "e5"]:
        assert decimal(token) is None, token
    for token in NOT_DECIMAL:
        kind, _ = _kernel_parse(f"{token} 0 0\n", 3)
        assert kind.tolist() == [LINE_OTHER], token  # left to statetext, which refuses it


@pytest.mark.parametrize("token", NOT_DECIMAL)
def test_q_file_numbers_are_ascii_decimal(capsys, tmp_path, token):
    path = tmp_path / "states.txt"
    path.write_text(f"0,0,0,0,0,0\n# comment\n0,0, {token},0,0,0\n", encoding="utf-8")
    code, out, err = run(capsys, "check", "sr10c", "--q-file", str(path), "--json")
    assert code == 2 and out == ""
    assert f"{path}:3:6: value 3 {token!r} is not a number" in err


def test_q_file_may_start_with_a_byte_order_mark(capsys, tmp_path):
    plain, marked = tmp_path / "plain.txt", tmp_path / "marked.txt"
    plain.write_bytes(b"0,0,0,0,0,0\n0.1 0.2 0 0 0 0\n")
    marked.write_bytes(b"\xef\xbb\xbf" + plain.read_bytes())
    code, out, err = run(capsys, "check", "sr10c", "--q-file", str(plain), "--json")
    marked_code, marked_out, marked_err = run(capsys, "check", "sr10c", "--q-file", str(marked), "--json")
    strip = [{k: v for k, v in json.loads(line).items() if k != "elapsed_us"} for line in out.splitlines()]
    assert marked_code == code and len(strip) == 2 and "error" not in marked_err
    assert [{k: v for k, v in json.loads(line).items() if k != "elapsed_us"} for line in marked_out.splitlines()] == strip
    marked.write_bytes(b"0,0,0,0,0,0\n\xef\xbb\xbf0,0,0,0,0,0\n")  # only at the start of the file
    code, out, err = run(capsys, "check", "sr10c", "--q-file", str(marked), "--json")
    assert code == 2 and out == "" and f"{marked}:2:1: value 1 '\\ufeff0' is not a number" in err


@pytest.mark.parametrize(
    "argv, flag, value",
    [
        (["plan", "sr10c", "--start", "home", "--goal", "home", "--time-limit"], "--time-limit", "1_0"),
        (["plan", "sr10c", "--start", "home", "--goal", "home", "--beat"], "--beat", "0x1"),
        (["plan", "sr10c", "--start", "home", "--goal", "home", "--speed-scale"], "--speed-scale", "nan"),
        (["plan", "sr10c", "--start", "home", "--goal", "home", "--seed"], "--seed", "\u0661"),
        (["plan", "sr10c", "--start", "home", "--goal", "home", "--seed"], "--seed", "1_0"),
        (["approve", "sr10c", "x.json", "--beat"], "--beat", "inf"),
        (["serve", "--workers"], "--workers", "\uff18"),
        (["bench", "detector", "--seconds"], "--seconds", "1_0"),
    ],
)
def test_number_options_are_ascii_decimal(capsys, argv, flag, value):
    with pytest.raises(SystemExit) as info:
        main(argv + [value])
    _, err = capsys.readouterr()
    assert info.value.code == 2 and f"argument {flag}: {value!r} is not " in err, err


def test_number_options_take_decimal_forms():
    assert float_arg(" -5e-1") == -0.5 and float_arg("2.") == 2.0 and int_arg("+7") == 7
