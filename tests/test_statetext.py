"""State text (--q, --start, --goal, render's --q, --q-file lines): one number per joint, no
empty field, positions named."""

import json

import numpy as np
import pytest
from beatguard import BadInput, load_cell
from beatguard.batch_kernels import LINE_BLANK, LINE_OK, LINE_OTHER, parse_state_lines
from beatguard.service.cli import main
from beatguard.service.requests import joint_matrix
from beatguard.service.statetext import fields, parse_state_line, parse_state_text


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
    with pytest.raises(BadInput, match=r"^s\.txt:2:3: value 2 'x' is not a number$"):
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
    tokens = [repr(v) for v in x.tolist()] + ["1e-320", "2.4703282292062328e-324", "1.7976931348623157e299", "+1.5",
                                               ".5", "5.", "-0.0", "1E5", "0.1000000000000000055511151231257827"]  # fmt: skip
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
