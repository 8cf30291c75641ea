"""The motion certificate's bound is sound: along a straight joint-space motion the distance of
every pair changes by no more than `CellArrays.pair_sweep` allows (dense sampling, random
motions, every built-in cell: revolute and prismatic joints, standard and modified DH)."""

from __future__ import annotations

import numpy as np
import pytest
from beatguard import kernels, load_cell
from beatguard import robots as robot_files
from beatguard.layout import MODE_ALL, SHAPE_FRAME, SHAPE_FRAME_B
from conftest import DATA
from hypothesis import given, settings
from hypothesis import strategies as st

SAMPLES = 401  # configurations per motion, both ends included
CELLS = [*robot_files.cell_ids(), "planar"]


def _cell(cell_id: str):
    return load_cell(DATA / "planar_cell.toml") if cell_id == "planar" else load_cell(cell_id)


def pair_distances(cell, states: np.ndarray) -> np.ndarray:
    """Exact signed distance of every pair at every state (N, P), from the batch kernel in ALL mode."""
    a = cell.arrays
    n = len(states)
    out = np.empty((n, a.pairs.shape[0]))
    kernels.check_batch_kernel(np.ascontiguousarray(states), a.joint_i, a.joint_f, a.fixed_frames, a.shape_i, a.shape_f,
                               a.pairs, MODE_ALL, cell.margin, np.empty(n, np.int8), np.empty(n), np.empty(n, np.int64),
                               out)  # fmt: skip
    return out


def test_the_cells_cover_both_conventions_and_joint_types():
    kinds = {(r.robot.convention.label, j.type.label) for c in CELLS for r in _cell(c).robots for j in r.robot.joints}
    assert {("standard", "revolute"), ("modified", "revolute")} <= kinds
    assert any(t == "prismatic" for _, t in kinds)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(cell_id=st.sampled_from(CELLS), seed=st.integers(0, 2**32 - 1), scale=st.sampled_from([1e-3, 0.05, 0.3, 1.0]))
def test_the_distance_of_every_pair_changes_no_more_than_its_sweep_bound(cell_id, seed, scale):
    cell = _cell(cell_id)
    rng = np.random.default_rng(seed)
    lower, upper = cell.lower, cell.upper
    span = np.where(cell.revolute_mask, 1.0, 0.25 * (upper - lower))  # prismatic: a quarter stroke per "radian"
    qa = rng.uniform(lower, upper)
    dq = rng.uniform(-1.0, 1.0, cell.n_joints) * span * scale
    u = np.linspace(0.0, 1.0, SAMPLES)
    states = qa + u[:, None] * dq
    d = pair_distances(cell, states)
    bound = cell.arrays.pair_sweep @ np.abs(dq)  # per pair, over the whole motion
    assert np.isfinite(d).all()
    # From the start to every sample, and between neighbouring samples.
    assert (np.abs(d - d[0]) <= u[:, None] * bound + 1e-12).all()
    step = np.abs(np.diff(d, axis=0))
    assert (step <= (u[1] - u[0]) * bound + 1e-12).all()


@pytest.mark.parametrize("cell_id", CELLS)
def test_same_robot_pairs_drop_the_joints_upstream_of_both(cell_id):
    """The bound of a same-robot pair never counts a joint that moves both shapes rigidly, and
    is never larger than the sum of the two shapes' own sweeps (the bound it replaces)."""
    cell = _cell(cell_id)
    a = cell.arrays
    full = a.reach[a.pairs[:, 0]] + a.reach[a.pairs[:, 1]]
    assert (a.pair_sweep <= full).all() and (a.pair_sweep >= 0).all()
    dropped = 0
    for p, (na, nb) in enumerate(cell.pair_names):
        ra, rb = na.split("/")[0], nb.split("/")[0]
        if ra != rb or ra in ("obstacle", "platform"):
            assert np.array_equal(a.pair_sweep[p], full[p]), (na, nb)  # two robots, or a fixed shape
            continue
        ia, ib = a.pairs[p]
        low = min(
            a.shape_i[ia, SHAPE_FRAME], a.shape_i[ia, SHAPE_FRAME_B], a.shape_i[ib, SHAPE_FRAME], a.shape_i[ib, SHAPE_FRAME_B]
        )  # fmt: skip  (the lowest global frame of the two shapes)
        first_frame = cell.frame_index(ra, 0)
        first_joint = sum(r.robot.n_joints for r in cell.robots[: [r.name for r in cell.robots].index(ra)])
        upstream = low - first_frame
        assert (a.pair_sweep[p, first_joint : first_joint + upstream] == 0).all(), (na, nb)
        assert np.array_equal(a.pair_sweep[p, first_joint + upstream :], full[p, first_joint + upstream :]), (na, nb)
        dropped += upstream > 0 and full[p, first_joint : first_joint + upstream].any()
    if cell_id in ("dual-ur5", "sr10c", "sr5a"):
        assert dropped > 0  # the wrist-and-load pairs of these arms lose their upstream joints
