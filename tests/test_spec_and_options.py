"""The cell specification apart from the compiled cell, query options apart from both, and a
workspace made from its cell: compiling a spec gives the cell (same digest); options give the
verdicts the old padded copy of the cell gave; a workspace of another cell is refused."""

from __future__ import annotations

from dataclasses import FrozenInstanceError, replace

import numpy as np
import pytest
from beatguard import (
    BadInput,
    Cell,
    CellSpec,
    CheckMode,
    QueryOptions,
    cell_digest,
    check,
    check_batch,
    compile_cell,
    load_cell,
    state_status,
)
from beatguard import robots as robot_files
from beatguard.detector import segment_certificate


@pytest.fixture(scope="module")
def cell():
    return load_cell("dual-ur5")


@pytest.fixture(scope="module")
def states(cell):
    """States within 1.5 rad of home, in the joint ranges: valid ones and colliding ones."""
    near = np.random.default_rng(19).uniform(-1.5, 1.5, size=(300, cell.n_joints)) + cell.home
    return np.clip(near, cell.lower, cell.upper)


@pytest.mark.parametrize("cell_id", robot_files.cell_ids())
def test_compiling_the_spec_gives_the_cell_and_its_digest(cell_id):
    cell = load_cell(cell_id)
    assert isinstance(cell, Cell) and isinstance(cell.spec, CellSpec)
    again = compile_cell(cell.spec)
    assert again == cell and cell.spec.compile() == cell
    assert cell_digest(again) == cell_digest(cell)
    for name in ("joint_i", "joint_f", "fixed_frames", "shape_i", "shape_f", "pairs", "reach", "pair_sweep"):
        assert np.array_equal(getattr(again.arrays, name), getattr(cell.arrays, name)), name
    # what the file says reads through from the spec
    for name in ("id", "margin", "beat", "robots", "loads", "obstacles", "platform", "allow", "check", "poses"):
        assert getattr(cell, name) == getattr(cell.spec, name), name
    assert cell.n_joints == cell.spec.n_joints and cell.joint_names == cell.spec.joint_names
    assert np.array_equal(cell.home, cell.spec.home)


def test_a_compiled_cell_is_complete_and_frozen(cell):
    assert cell.arrays is not None and cell.n_joints == 12
    assert cell.lower.shape == cell.upper.shape == (12,)
    with pytest.raises(FrozenInstanceError):
        cell.margin = 0.0
    with pytest.raises(FrozenInstanceError):
        cell.spec.margin = 0.0
    with pytest.raises(TypeError, match="CellSpec"):
        compile_cell(cell)  # a compiled cell is not a specification: its spec is


def test_options_check_as_the_padded_copy_of_the_cell_did(cell, states):
    """The planner padded the margin by copying the cell (`replace(cell, margin=cell.margin + padding)`):
    the options give the same verdicts, bit for bit, with the cell itself."""
    for options in (QueryOptions(padding=0.005), QueryOptions(margin=0.0), QueryOptions(margin=0.02, padding=0.01)):
        copy = replace(cell, margin=options.margin_for(cell))  # the old way, for comparison only
        assert copy.margin == (cell.margin if options.margin is None else options.margin) + options.padding
        ws, ws_copy = cell.workspace(), copy.workspace()
        for q in states[:100]:
            assert state_status(cell, q, ws, options) == state_status(copy, q, ws_copy)
            mine, old = check(cell, q, workspace=ws, options=options), check(copy, q, workspace=ws_copy)
            assert mine._replace(elapsed_us=0.0) == old._replace(elapsed_us=0.0)
        for mode in CheckMode:
            mine = check_batch(cell, states, options=replace(options, mode=mode))
            old = check_batch(copy, states, mode=mode)
            for name in ("status", "distance", "pair"):
                assert np.array_equal(getattr(mine, name), getattr(old, name)), (mode, name)
        for qa, qb in zip(states[:20], states[1:21]):
            qb = qa + 0.1 * (qb - qa)
            assert repr(segment_certificate(cell, qa, qb, 64, ws, options)) == repr(
                segment_certificate(copy, qa, qb, 64, ws_copy)
            )


def test_options_without_padding_are_the_cell_itself(cell, states):
    ws = cell.workspace()
    assert QueryOptions().margin_for(cell) == cell.margin
    for q in states[:50]:
        assert state_status(cell, q, ws, QueryOptions()) == state_status(cell, q, ws)
    explained = check(cell, states[0], workspace=ws, options=QueryOptions(explain=True))
    assert explained.pairs == check(cell, states[0], workspace=ws, explain=True).pairs
    batch = check_batch(cell, states, options=QueryOptions(mode=CheckMode.MINIMUM))
    assert np.array_equal(batch.distance, check_batch(cell, states, mode=CheckMode.MINIMUM).distance)


@pytest.mark.parametrize("bad", [{"margin": -0.001}, {"padding": -1e-6}, {"padding": float("nan")}, {"mode": 7}])
def test_bad_options_are_refused(bad):
    with pytest.raises((BadInput, ValueError)):
        QueryOptions(**bad)


def test_the_planners_checker_pads_by_options(cell, states):
    """`setup_ompl` with options: its checker and motion validator answer as the padded copy's did."""
    from beatguard.planning import setup_ompl

    options = QueryOptions(padding=0.005)
    mine, old = setup_ompl(cell, options=options), setup_ompl(replace(cell, margin=cell.margin + 0.005))

    def state(wired, q):
        s = wired.space.allocState()
        for i, v in enumerate(q):
            s[i] = float(v)
        return s

    for q in states[:100]:
        assert mine.checker.isValid(state(mine, q)) == old.checker.isValid(state(old, q))
    for qa, qb in zip(states[:20], states[1:21]):
        qb = qa + 0.1 * (qb - qa)
        assert mine.motion.checkMotion(state(mine, qa), state(mine, qb)) == old.motion.checkMotion(state(old, qa), state(old, qb))


def test_a_workspace_is_made_from_its_cell_and_refused_by_another(cell):
    from beatguard.approval import approve_path, approve_spline, approve_timed_path
    from beatguard.blending import drop_waypoints
    from beatguard.timing import time_parametrize

    other = load_cell("sr5a")
    ws = cell.workspace()
    assert ws.belongs_to(cell) and not ws.belongs_to(other)
    foreign = other.workspace()
    near = cell.home + 1e-3 * (cell.upper - cell.lower)
    timed = time_parametrize(cell, np.array([cell.home, near]))
    assert approve_timed_path(cell, timed, workspace=ws).approved
    assert approve_path(cell, [cell.home, near], workspace=ws).approved
    for call in (
        lambda: approve_timed_path(cell, timed, workspace=foreign),
        lambda: approve_path(cell, [cell.home, near], workspace=foreign),
        lambda: approve_spline(cell, [0.0, 1.0], [cell.home, near], np.zeros((2, cell.n_joints)), workspace=foreign),
        lambda: drop_waypoints(cell, np.array([cell.home, near, cell.home]), workspace=foreign),
        lambda: segment_certificate(cell, cell.home, near, 16, foreign, QueryOptions(padding=0.001)),
        lambda: check(cell, cell.home, workspace=foreign, options=QueryOptions()),
    ):
        with pytest.raises(BadInput) as err:
            call()
        assert err.value.field == "workspace"
