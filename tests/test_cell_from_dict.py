"""Cells built in code (`beatguard.cell_from_dict`): the same cell as from a file, the same
validation and error fields, the caller's data copied."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from beatguard import BadInput, cell_digest, cell_from_dict, check, load_cell
from beatguard.robots import cell_file, cell_ids


@pytest.mark.parametrize("cell_id", cell_ids())
def test_a_cell_built_from_a_files_data_is_the_files_cell(cell_id):
    data = tomllib.loads(cell_file(cell_id).read_text())
    built, loaded = cell_from_dict(data, base_dir=cell_file(cell_id).parent), load_cell(cell_id)
    assert cell_digest(built) == cell_digest(loaded)
    assert built.id == loaded.id and built.shape_names == loaded.shape_names and built.pair_names == loaded.pair_names
    for a, b in zip(
        (built.arrays.joint_i, built.arrays.shape_f, built.arrays.pairs, built.arrays.pair_sweep),
        (loaded.arrays.joint_i, loaded.arrays.shape_f, loaded.arrays.pairs, loaded.arrays.pair_sweep),
        strict=True,
    ):
        assert np.array_equal(a, b)
    rng = np.random.default_rng(5)
    for q in rng.uniform(loaded.lower, loaded.upper, (20, loaded.n_joints)):
        assert check(built, q).min_distance == check(loaded, q).min_distance


def _data():
    return {
        "angle_unit": "deg",
        "cell": {"name": "coded", "margin": 0.01},
        "robots": [{"name": "arm", "model": "ur5", "xyz": [0.0, 0.0, 0.0], "quat": [0.0, 0.0, 0.0, 1.0]}],
        "obstacles": [{"name": "post", "shape": "capsule", "from": [0.5, 0.0, 0.0], "to": [0.5, 0.0, 0.6], "radius": 0.04}],
    }


def test_a_cell_in_code_is_validated_as_a_file_and_errors_name_the_field():
    cell = cell_from_dict(_data())
    assert cell.id == "coded" and "obstacle/post" in cell.shape_names
    bad = _data()
    bad["obstacles"][0]["radius"] = -0.04
    with pytest.raises(BadInput) as err:
        cell_from_dict(bad)
    assert err.value.field == "obstacles[0].radius"
    bad = _data()
    bad["robots"][0]["speed"] = 1
    with pytest.raises(BadInput) as err:
        cell_from_dict(bad)
    assert err.value.field == "robots[0]" and "speed" in str(err.value)
    nameless = _data()
    del nameless["cell"]["name"]
    with pytest.raises(BadInput) as err:
        cell_from_dict(nameless)
    assert err.value.field == "cell.name"
    with pytest.raises(BadInput) as err:
        cell_from_dict([_data()])
    assert err.value.field == "cell"


def test_the_callers_data_is_copied():
    data = _data()
    cell = cell_from_dict(data)
    data["obstacles"][0]["radius"] = 0.5
    data["obstacles"][0]["to"][2] = 2.0
    again = cell_from_dict(_data())
    assert cell_digest(cell) == cell_digest(again)
