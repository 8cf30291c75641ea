"""Loads that change per request: attaching them compiles only their rows, gives exactly the
tables of a full compile, and keeps memory flat over many requests (in process and served)."""

from __future__ import annotations

import gc
import math
import shutil
import tracemalloc
from dataclasses import replace

import numpy as np
import pytest
from beatguard import ModelError, check, load_cell, parse_loads
from beatguard import robots as robot_files
from beatguard.compilation import compile_cell
from beatguard.service.client import Client
from beatguard.service.handlers import handle
from beatguard.service.harness import ServerProcess
from beatguard.service.requests import LOADED_CELLS, cell_for_request
from conftest import DATA


def random_loads(rng: np.random.Generator, cell, k: int) -> list[dict]:
    """k loads on random robots of the cell: boxes and spheres of random size, offset and rpy."""
    out = []
    for m in range(k):
        robot = cell.robots[int(rng.integers(len(cell.robots)))].name
        load = {
            "name": f"load{m}",
            "robot": robot,
            "xyz": rng.uniform(-0.1, 0.2, 3).tolist(),
            "rpy": rng.uniform(-math.pi, math.pi, 3).tolist(),
        }
        if rng.random() < 0.5:
            load |= {"shape": "sphere", "radius": float(rng.uniform(0.01, 0.2))}
        else:
            load |= {"shape": "box", "size": rng.uniform(0.02, 0.5, 3).tolist()}
        out.append(load)
    return out


def assert_same_cell(attached, full) -> None:
    for name in ("joint_i", "joint_f", "fixed_frames", "shape_i", "shape_f", "pairs", "reach", "pair_sweep"):
        a, b = getattr(attached.arrays, name), getattr(full.arrays, name)
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b), name
        assert not a.flags.writeable, name
    for name in ("shape_names", "shape_kinds", "shape_roles", "pair_names", "loads", "frame_offsets", "n_joints"):
        assert getattr(attached, name) == getattr(full, name), name


@pytest.mark.parametrize("cell_id", [*robot_files.cell_ids(), "planar", "tree"])
def test_attached_loads_equal_a_full_compile(cell_id):
    files = {"planar": "planar_cell.toml", "tree": "tree_cell.toml"}  # tree: URDF-form robots with mimic joints
    cell = load_cell(DATA / files[cell_id]) if cell_id in files else load_cell(cell_id)
    rng = np.random.default_rng(sum(map(ord, cell_id)))
    for trial in range(40):
        loads = parse_loads(random_loads(rng, cell, trial % 4), cell, angle_unit="rad")
        assert_same_cell(cell.with_loads(loads), compile_cell(replace(cell.spec, loads=loads)))
    # Loads attached to a cell that already carries request loads: the same again.
    twice = cell.with_loads(parse_loads(random_loads(rng, cell, 2), cell, angle_unit="rad"))
    loads = parse_loads(random_loads(rng, cell, 3), cell, angle_unit="rad")
    assert_same_cell(twice.with_loads(loads), compile_cell(replace(cell.spec, loads=loads)))


def test_attached_loads_give_the_verdicts_of_a_full_compile():
    cell = load_cell("dual-ur5")
    rng = np.random.default_rng(3)
    states = rng.uniform(cell.lower, cell.upper, size=(200, cell.n_joints))
    for _ in range(5):
        loads = parse_loads(random_loads(rng, cell, 2), cell, angle_unit="rad")
        attached, full = cell.with_loads(loads), compile_cell(replace(cell.spec, loads=loads))
        for q in states:
            a, b = check(attached, q), check(full, q)
            assert (a.status, a.min_distance, a.collisions) == (b.status, b.min_distance, b.collisions)


def test_cell_whose_overrides_name_a_load_is_recompiled_whole(tmp_path):
    for f in ("planar.toml", "planar_cell.toml"):
        shutil.copy(DATA / f, tmp_path / f)
    path = tmp_path / "planar_cell.toml"
    path.write_text(path.read_text() + '\n[collision]\nallow = [["a/load", "b/L3"]]\n')
    cell = load_cell(path)
    assert ("a/load", "b/L3") not in cell.pair_names and ("b/L3", "a/load") not in cell.pair_names
    same = parse_loads([{"name": "load", "robot": "a", "shape": "sphere", "radius": 0.05}], cell)
    assert_same_cell(cell.with_loads(same), compile_cell(replace(cell.spec, loads=same)))
    assert frozenset(("a/load", "b/L3")) not in {frozenset(p) for p in cell.with_loads(same).pair_names}
    other = parse_loads([{"name": "ball", "robot": "b", "shape": "sphere", "radius": 0.05}], cell)
    with pytest.raises(ModelError) as info:  # the override names a shape the new loads do not have
        cell.with_loads(other)
    assert "a/load" in str(info.value) and "collision.allow" in str(info.value)


def test_duplicate_request_load_names_are_bad_input():
    cell = load_cell("dual-ur5")
    loads = [{"name": "x", "robot": "left", "shape": "sphere", "radius": 0.05}] * 2
    with pytest.raises(ValueError, match=r"loads\[1\]\.name"):
        cell_for_request(cell, {"loads": loads}, "rad")


def test_request_loads_are_cached_by_digest_and_bounded():
    cell = load_cell("dual-ur5")
    rng = np.random.default_rng(11)
    loads = random_loads(rng, cell, 2)
    first = cell_for_request(cell, {"loads": loads}, "rad")
    reordered = [dict(reversed(list(d.items()))) for d in loads]  # the same loads, keys in another order
    assert cell_for_request(cell, {"loads": reordered}, "rad") is first
    assert cell_for_request(cell, {"loads": loads}, "deg") is not first  # rpy means something else in degrees
    for _ in range(LOADED_CELLS):
        cell_for_request(cell, {"loads": random_loads(rng, cell, 2)}, "rad")
    again = cell_for_request(cell, {"loads": loads}, "rad")
    assert again is not first  # evicted: the cache keeps only the latest LOADED_CELLS
    assert_same_cell(again, first)


def _loads_request(cell, k: int) -> dict:
    """A check request whose loads differ from every other k's (sizes in tenths of a micrometre)."""
    return {
        "q": [0.0] * cell.n_joints,
        "loads": [
            {"name": "box", "robot": "right", "shape": "box", "size": [0.2 + 1e-7 * k, 0.15, 0.1], "xyz": [0.0, 0.0, 0.07]},
            {"name": "ball", "robot": "left", "shape": "sphere", "radius": 0.05 + 1e-7 * k, "xyz": [0.0, 0.0, 0.06]},
        ],
    }


@pytest.mark.integration  # slow: 10,000 requests under tracemalloc
def test_memory_is_flat_over_requests_with_new_loads():
    """A retained cell costs ~40 KB: 10,000 requests would keep ~400 MB; the bound is 1 MB (the
    bounded caches are full and traced before the measurement starts)."""
    cell = load_cell("dual-ur5")
    for k in range(2_000):  # fill every cache first
        handle(cell, "check", _loads_request(cell, k))
    gc.collect()
    tracemalloc.start()
    try:
        for k in range(2_000, 4_000):  # every cached cell replaced by one allocated while traced
            handle(cell, "check", _loads_request(cell, k))
        gc.collect()
        before = tracemalloc.get_traced_memory()[0]
        for k in range(4_000, 14_000):
            reply, _ = handle(cell, "check", _loads_request(cell, k))
        gc.collect()
        growth = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert reply["valid"] is True
    assert growth < 1_000_000, f"{growth / 1e6:.2f} MB retained over 10,000 requests with new loads"


@pytest.mark.integration
def test_served_memory_is_flat_over_requests_with_new_loads(tmp_path):
    """The same through `beatguard serve`: RSS after 4,000 more requests within 5 MB."""
    proc = ServerProcess(log_dir=tmp_path, instance="loads")  # a loopback port from the operating system
    try:
        proc.wait_ready()
        cell = load_cell("dual-ur5")
        with Client(proc.endpoint, timeout=20.0) as c:
            for k in range(1_000):
                assert c.request("dual-ur5", "check", _loads_request(cell, k))["valid"] is True
            before = proc.rss_kb()
            for k in range(1_000, 5_000):
                reply = c.request("dual-ur5", "check", _loads_request(cell, k))
            after = proc.rss_kb()
            huge = {"q": [0.0] * 12, "loads": [{"name": "slab", "robot": "right", "shape": "box", "size": [3, 3, 0.1]}]}
            assert c.request("dual-ur5", "check", huge)["valid"] is False  # the request's loads are the ones checked
        assert reply["valid"] is True
        assert (after - before) / 1024 < 5.0, f"RSS grew {(after - before) / 1024:.1f} MB over 4,000 requests"
    finally:
        proc.stop()
