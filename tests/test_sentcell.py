"""The caller's cell as data (`cell_definition.cell`, docs/PROTOCOL.md "The caller's cell"): the
same cell as the file's text, digest included, validated as a file with errors naming the
field, its robot models looked up among the texts sent only, cached by canonical JSON. No zenoh
here (tests/test_caller_cell.py sends both forms to a real service)."""

from __future__ import annotations

import copy
import json
import tomllib

import pytest
from beatguard import BadInput, cell_digest, cell_from_dict, load_cell
from beatguard import robots as robot_files
from beatguard.service.handlers import handle
from beatguard.service.sentcell import SentCells, cell_for, definition_of, digest_of
from conftest import DATA

FILES = [robot_files.cell_file(c) for c in robot_files.cell_ids()] + [DATA / "planar_cell.toml", DATA / "tree_cell.toml"]


def as_data(definition: dict) -> dict:
    """The dict form of a text definition: the file's data instead of its text, through JSON."""
    data = {"cell": tomllib.loads(definition["cell_file"]), "robot_files": definition["robot_files"]}
    return json.loads(json.dumps(data))


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_the_data_of_a_file_is_the_cell_of_its_text(path):
    text = definition_of(path)
    cell = load_cell(path)
    sent = SentCells()
    by_text, by_data = sent.get(cell.id, text), sent.get(cell.id, as_data(text))
    assert by_text[1] == by_data[1] == digest_of(cell) == cell_digest(by_data[0])
    assert by_data[0].id == cell.id and by_data[0].shape_names == cell.shape_names and by_data[0].poses == cell.poses
    assert sent.compiled == 2 and len(sent) == 2  # two definitions, one cell


def test_a_sent_data_cell_is_checked_as_its_file():
    path = robot_files.cell_file("dual-ur5")
    definition = as_data(definition_of(path))
    definition["cell"]["obstacles"].append({"name": "crate", "shape": "box", "xyz": [0.0, 0.3, -0.8], "size": [0.3] * 3})
    sent = SentCells()
    cell, rest = cell_for("dual-ur5", load_cell(path), {"pose": "home", "cell_definition": definition}, sent=sent)
    assert "cell_definition" not in rest and "obstacle/crate" in cell.shape_names
    reply, _ = handle(cell, "check", rest)
    assert reply["status"] == "collision" and any("obstacle/crate" in (p["a"], p["b"]) for p in reply["collisions"])
    local = cell_from_dict(definition["cell"], base_dir=path.parent)
    assert reply["cell_digest"] == cell_digest(local)
    served, _ = handle(load_cell(path), "check", {"pose": "home"})
    assert served["status"] == "valid" and served["cell_digest"] != reply["cell_digest"]


def test_the_cache_key_is_canonical_but_keeps_the_order_of_poses():
    definition = as_data(definition_of(robot_files.cell_file("dual-ur5")))
    sent = SentCells()
    first = sent.get("dual-ur5", definition)[1]
    shuffled = {"robot_files": definition["robot_files"], "cell": dict(reversed(list(definition["cell"].items())))}
    shuffled["cell"]["cell"] = dict(reversed(list(shuffled["cell"]["cell"].items())))
    assert sent.get("dual-ur5", shuffled)[1] == first and sent.compiled == 1  # the same key: a hit
    poses = definition["cell"]["poses"]
    assert len(poses) >= 2
    reordered = copy.deepcopy(definition)
    reordered["cell"]["poses"] = dict(reversed(list(poses.items())))  # a cell's poses keep their order
    cell, digest = sent.get("dual-ur5", reordered)
    assert sent.compiled == 2 and digest != first
    assert [n for n, _ in cell.poses] == list(reversed(list(poses)))
    assert digest == cell_digest(cell_from_dict(reordered["cell"], base_dir=robot_files.cell_file("dual-ur5").parent))


def test_a_data_cell_without_a_name_takes_the_keys_id():
    definition = as_data(definition_of(DATA / "planar_cell.toml"))
    del definition["cell"]["cell"]["name"]
    cell, digest = SentCells().get("bench-7", definition)
    assert cell.id == "bench-7" and digest == digest_of(load_cell(DATA / "planar_cell.toml"))


def _sr10c() -> dict:
    return as_data(definition_of(robot_files.cell_file("sr10c")))


def _changed(change) -> dict:
    definition = _sr10c()
    change(definition)
    return definition


class _Opaque:
    pass


def _deep() -> dict:
    value = []
    for _ in range(100_000):
        value = [value]
    return _changed(lambda d: d["cell"]["cell"].update(description=value))


@pytest.mark.parametrize(
    "make, field, words",
    [
        (lambda: {**_sr10c(), "cell_file": "[cell]\n"}, "cell_definition.cell", "exactly one of cell_file"),
        (lambda: {"robot_files": _sr10c()["robot_files"]}, "cell_definition.cell_file", "exactly one of cell_file"),
        (lambda: {**_sr10c(), "cell": "[cell]\nname = 'sr10c'\n"}, "cell_definition.cell", "expected an object"),
        (lambda: {**_sr10c(), "cell": [1]}, "cell_definition.cell", "expected an object"),
        (lambda: {"cell": _sr10c()["cell"]}, "cell_definition.robot_files", "required field is missing"),
        (
            lambda: _changed(lambda d: d["cell"]["obstacles"][0].update(size=[1.0, -1.0, 1.0])),
            "cell_definition.cell",
            "obstacles[0].size",
        ),
        (lambda: _changed(lambda d: d["cell"]["robots"][0].update(xyz=[0.0])), "cell_definition.cell", "robots[0].xyz"),
        (lambda: _changed(lambda d: d["cell"].update(colour="red")), "cell_definition.cell", "unknown field(s) colour"),
        (lambda: _changed(lambda d: d["cell"]["cell"].update(name="elsewhere")), "cell_definition.cell", "the request is for"),
        (lambda: _changed(lambda d: d.update(robot_files={})), "cell_definition.cell", "is not among the robot files sent"),
        (
            lambda: _changed(lambda d: d["cell"]["robots"][0].update(model=str(robot_files.robot_file("sr10c")))),
            "cell_definition.cell",
            "is not among the robot files sent",  # a file of the service's machine: never opened
        ),
        (
            lambda: _changed(lambda d: d["robot_files"].update(sr10c="[robot]\nname = 1\n")),
            "cell_definition.robot_files",
            "robot file 'sr10c'",
        ),
        (
            lambda: _changed(lambda d: d["robot_files"].update(ur5="x")),
            "cell_definition.robot_files",
            "'ur5' is not a model of the cell file",
        ),
        (lambda: _changed(lambda d: d["cell"]["poses"].update({1: [0.0] * 4})), "cell_definition.cell", "not a string"),
        (lambda: _changed(lambda d: d["cell"]["cell"].update(description=_Opaque())), "cell_definition.cell", "not JSON data"),
        (_deep, "cell_definition.cell", "nested too deeply"),
    ],
    ids=[
        "both",
        "neither",
        "text-as-cell",
        "list",
        "no-robot-files",
        "obstacle-field",
        "robot-field",
        "unknown-table",
        "other-id",
        "model-missing",
        "server-path",
        "robot-text",
        "unused-robot",
        "key-not-string",
        "not-json",
        "deep",
    ],
)
def test_malformed_data_cells_name_the_field(make, field, words):
    with pytest.raises(BadInput) as err:
        SentCells().get("sr10c", make())
    assert err.value.field == field, str(err.value)
    assert words in str(err.value) and "Traceback" not in str(err.value)
    assert str(err.value).startswith(field)
