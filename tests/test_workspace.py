"""A workspace belongs to its cell: another cell's workspace is refused, and a workspace keeps no cell alive."""

import gc
import weakref

import numpy as np
import pytest
from beatguard import BadInput, Workspace, check, load_cell, state_status, workspace_for, world_shapes


@pytest.fixture(scope="module")
def cells():
    return load_cell("dual-ur5"), load_cell("sr5a")


def test_workspace_of_another_cell_is_bad_input(cells):
    dual, sr5a = cells
    foreign = Workspace(sr5a)  # fewer shapes and pairs than dual-ur5 needs: writing past them corrupts memory
    assert foreign.belongs_to(sr5a) and not foreign.belongs_to(dual)
    q = dual.home
    for call in (
        lambda: check(dual, q, workspace=foreign),
        lambda: check(dual, q, workspace=foreign, explain=True),
        lambda: state_status(dual, q, foreign),
        lambda: world_shapes(dual, q, foreign),
    ):
        with pytest.raises(BadInput) as err:
            call()
        assert err.value.field == "workspace"
    # the refused calls touched nothing: both workspaces still give their cells' answers
    assert check(dual, q).valid and check(sr5a, sr5a.home, workspace=foreign).valid


def test_workspace_of_a_recompiled_cell_is_refused(cells):
    """The binding is to the compiled arrays: an equal-looking copy with new arrays is another cell."""
    dual, _ = cells
    ws = Workspace(dual)
    copy = dual.with_loads(dual.loads)
    with pytest.raises(BadInput):
        state_status(copy, copy.home, ws)
    assert state_status(dual, dual.home, ws) == state_status(copy, copy.home)


def test_workspace_keeps_no_cell_alive(cells):
    dual, _ = cells
    copy = dual.with_loads(dual.loads)
    arrays = weakref.ref(copy.arrays)
    ws = workspace_for(copy)  # cached per thread, keyed weakly by the arrays
    assert check(copy, copy.home, workspace=ws).valid
    del copy
    gc.collect()
    assert arrays() is None  # neither the workspace nor the thread's cache holds the arrays
    with pytest.raises(BadInput):  # a workspace whose cell is gone belongs to no cell
        state_status(dual, dual.home, ws)


def test_many_recompiled_cells_leave_nothing_behind(cells):
    """A cell per request (`with_loads`), checked with this thread's workspace: a workspace
    holding its cell's arrays kept about 18 KiB per cell (7 MiB here); the bound is 1 MiB."""
    import tracemalloc

    import beatguard.detector as detector

    dual, _ = cells
    check(dual, dual.home)
    cached = len(detector._local.cache)
    gc.collect()
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for _ in range(400):
            copy = dual.with_loads(dual.loads)
            assert check(copy, copy.home).valid
        del copy
        gc.collect()
        grown = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert grown < 1024 * 1024, f"{grown / 400:.0f} bytes per cell"
    assert len(detector._local.cache) <= cached + 1


def _nrt_allocations(call, repeat: int = 20) -> float:
    """Allocations by numba's runtime per call (an array passed in from Python counts one: its adapter)."""
    from numba.core.runtime import _nrt_python, rtsys

    was = _nrt_python.memsys_stats_enabled()
    _nrt_python.memsys_enable_stats()
    try:
        before = rtsys.get_allocation_stats().alloc
        for _ in range(repeat):
            call()
        return (rtsys.get_allocation_stats().alloc - before) / repeat
    finally:
        if not was:
            _nrt_python.memsys_disable_stats()


def test_motion_checks_allocate_no_scratch():
    """A motion that needs subdivision allocates no more than one that stops at its first end:
    the certification scratch comes from the workspace, not from each call."""
    from beatguard.planning import setup_ompl

    cell = load_cell("dual-ur5")
    wired = setup_ompl(cell)
    validator = wired.motion
    rng = np.random.default_rng(5)
    subdivided = colliding = None
    while subdivided is None or colliding is None:
        qa = rng.uniform(np.maximum(cell.lower, cell.home - 1.0), np.minimum(cell.upper, cell.home + 1.0))
        qb = qa + rng.uniform(-0.3, 0.3, cell.n_joints)
        if not check(cell, qa).valid:
            colliding = (qa, qb)
        elif check(cell, qb).valid and subdivided is None:
            before = validator.configurations
            validator.checkMotion(_state(wired.space, qa), _state(wired.space, qb))
            if validator.configurations - before > 2:
                subdivided = (qa, qb)
    calls = {}
    for name, (qa, qb) in (("subdivided", subdivided), ("colliding", colliding)):
        s1, s2 = _state(wired.space, qa), _state(wired.space, qb)
        validator.checkMotion(s1, s2)
        calls[name] = _nrt_allocations(lambda s1=s1, s2=s2: validator.checkMotion(s1, s2))
    assert calls["subdivided"] == calls["colliding"], calls


def _state(space, q):
    state = space.allocState()
    for i, v in enumerate(q):
        state[i] = float(v)
    return state
