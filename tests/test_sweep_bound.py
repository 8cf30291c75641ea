"""The motion certificate's bound is sound: along a straight joint-space motion the distance of
every pair changes by no more than `CellArrays.pair_sweep` allows (dense sampling, random
motions, every built-in cell: revolute and prismatic joints, standard and modified DH; a
cell of two tree-shaped robots in the URDF joint form with fixed, continuous and mimic joints;
and a cell of links of several shapes with cylinders, a cylinder load, cylinder and hull
obstacles)."""

from __future__ import annotations

import numpy as np
import pytest
from beatguard import load_cell
from beatguard import robots as robot_files
from beatguard._core import detection
from beatguard._core.layout import JOINT_CHILD, JOINT_PARENT, JOINT_SOURCE, MODE_ALL, SHAPE_FRAME, SHAPE_FRAME_B
from beatguard.margins import margin_table
from conftest import DATA
from hypothesis import given, settings
from hypothesis import strategies as st

SAMPLES = 401  # configurations per motion, both ends included
CELLS = [*robot_files.cell_ids(), "planar", "tree", "shapes"]
FILES = {"planar": "planar_cell.toml", "tree": "tree_cell.toml", "shapes": "shapes_cell.toml"}


def _cell(cell_id: str):
    return load_cell(DATA / FILES[cell_id]) if cell_id in FILES else load_cell(cell_id)


def pair_distances(cell, states: np.ndarray) -> np.ndarray:
    """Exact signed distance of every pair at every state (N, P), from the batch kernel in ALL mode."""
    a = cell.arrays
    n = len(states)
    out = np.empty((n, a.pairs.shape[0]))
    detection.check_batch_kernel(
        np.ascontiguousarray(states),
        a.joint_i,
        a.joint_f,
        a.fixed_frames,
        a.shape_i,
        a.shape_f,
        a.pairs,
        MODE_ALL,
        margin_table(cell),
        np.empty(n, np.int8),
        np.empty(n),
        np.empty(n, np.int64),
        out,
    )
    return out


def test_the_cells_cover_both_conventions_and_joint_types():
    kinds = {(r.robot.convention.label, j.type.label) for c in CELLS for r in _cell(c).robots for j in r.robot.joints}
    assert {("standard", "revolute"), ("modified", "revolute"), ("urdf", "revolute"), ("urdf", "prismatic")} <= kinds
    assert any(t == "prismatic" for c, t in kinds if c != "urdf")
    mimics = [j for r in _cell("tree").robots for j in r.robot.mimics]
    assert {j.type.label for j in mimics} == {"revolute", "prismatic"} and any(j.multiplier < 0 for j in mimics)


@pytest.mark.parametrize("cell_id", CELLS)
@settings(max_examples=25, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), scale=st.sampled_from([1e-3, 0.05, 0.3, 1.0]))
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


def _moves(joint_i: np.ndarray) -> dict[int, set[int]]:
    """Per joint row, the global frames it moves: its child and every frame below it (from the
    compiled PARENT and CHILD columns)."""
    parent_of = {int(c): int(p) for c, p in joint_i[:, [JOINT_CHILD, JOINT_PARENT]]}
    row_of = {int(c): r for r, c in enumerate(joint_i[:, JOINT_CHILD])}
    out = {r: set() for r in range(len(joint_i))}
    for frame in parent_of:
        f = frame
        while f in row_of:  # up to a fixed frame (a robot's base)
            out[row_of[f]].add(frame)
            f = parent_of[f]
    return out


@pytest.mark.parametrize("cell_id", CELLS)
def test_same_robot_pairs_drop_the_joints_upstream_of_both(cell_id):
    """The bound of a same-robot pair never counts a coordinate whose joints move both shapes
    rigidly (every joint it drives that moves either shape is an ancestor of all of their
    frames), counts every other coordinate in full, and is never larger than the sum of the two
    shapes' own sweeps (the bound it replaces)."""
    cell = _cell(cell_id)
    a = cell.arrays
    full = a.reach[a.pairs[:, 0]] + a.reach[a.pairs[:, 1]]
    assert (a.pair_sweep <= full).all() and (a.pair_sweep >= 0).all()
    moves = _moves(a.joint_i)
    dropped = 0
    for p, (na, nb) in enumerate(cell.pair_names):
        ra, rb = na.split("/")[0], nb.split("/")[0]
        if ra != rb or ra in ("obstacle", "platform"):
            assert np.array_equal(a.pair_sweep[p], full[p]), (na, nb)  # two robots, or a fixed shape
            continue
        ia, ib = a.pairs[p, :2]
        frames = {int(a.shape_i[s, c]) for s in (ia, ib) for c in (SHAPE_FRAME, SHAPE_FRAME_B)}
        for j in range(cell.n_joints):
            rows = [r for r in moves if a.joint_i[r, JOINT_SOURCE] == j and moves[r] & frames]
            if rows and all(frames <= moves[r] for r in rows):
                assert a.pair_sweep[p, j] == 0.0, (na, nb, j)
                dropped += full[p, j] > 0
            else:
                assert a.pair_sweep[p, j] == full[p, j], (na, nb, j)
    if cell_id in ("dual-ur5", "sr10c", "sr5a", "tree"):
        assert dropped > 0  # the wrist-and-load pairs of these arms lose their upstream joints
