"""The paper's colliding poses (Tables 2 and 3) against the shipped cells, and the cells' home poses.

Table 2 is self-collision without a load (the cells' loads are removed for it); Table 3 is
with the load of the cell. Where the paper's geometry does not reproduce (dual UR5, Zu3: see
docs/ROBOTS.md and tests/test_kinematics.py) the pair the paper names is an
xfail(strict=True): our model of that pose is not the paper's, whatever it reports.
"""

from __future__ import annotations

import beatguard
import numpy as np
import pytest

CELLS = ["sr5a", "sr10c", "dual-ur5", "zu3-g10"]


def state(cell, values) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    return np.where(cell.revolute_mask, np.radians(v), v)


def colliding_pairs(verdict) -> set[frozenset[str]]:
    return {frozenset((c.a, c.b)) for c in verdict.collisions}


def pair(a: str, b: str) -> frozenset[str]:
    return frozenset((a, b))


# --------------------------------------------------------------------------- home poses


@pytest.mark.parametrize("cell_id", CELLS)
def test_home_is_valid_with_margin(cell_id):
    cell = beatguard.load_cell(cell_id)
    assert cell.margin == pytest.approx(0.01)
    verdict = beatguard.check(cell, cell.home)
    assert verdict.valid, verdict.collisions
    assert verdict.min_distance >= cell.margin


@pytest.mark.parametrize("cell_id", CELLS)
def test_home_is_valid_without_loads(cell_id):
    cell = beatguard.load_cell(cell_id).with_loads(())
    assert beatguard.check(cell, cell.home).valid


@pytest.mark.parametrize("cell_id, at_least", [("sr5a", 0.12), ("sr10c", 0.15), ("dual-ur5", 0.06), ("zu3-g10", 0.2)])
def test_random_states_leave_room(cell_id, at_least):
    # Uniform samples over the full joint ranges (+-360 deg for UR5 joints): measured
    # 0.18 / 0.25 / 0.10 / 0.28 valid; the bounds leave slack for sampling noise.
    cell = beatguard.load_cell(cell_id)
    rng = np.random.default_rng(11)
    states = cell.lower + (cell.upper - cell.lower) * rng.random((2000, cell.n_joints))
    assert beatguard.check_batch(cell, states).valid.mean() >= at_least


# --------------------------------------------------------------------------- group 1: SR5A


def test_sr5a_table2_upper_arm_hits_flange_link():
    cell = beatguard.load_cell("sr5a").with_loads(())
    verdict = beatguard.check(cell, cell.pose("paper-table2"))
    assert not verdict.valid
    assert not verdict.joint_limit_violations
    assert pair("arm/L3", "arm/L7") in colliding_pairs(verdict)
    hit = next(c for c in verdict.collisions if pair(c.a, c.b) == pair("arm/L3", "arm/L7"))
    # the paper reports a coplanar (intersecting-axes) alarm for this group
    assert hit.relation == beatguard.Relation.INTERSECTING


def test_sr5a_table3_forearm_hits_load():
    cell = beatguard.load_cell("sr5a")
    verdict = beatguard.check(cell, cell.pose("paper-table3"))
    assert not verdict.valid
    assert colliding_pairs(verdict) == {pair("arm/L5", "arm/load")}
    # paper: d = 5.12 mm; here the surface gap is ~6 mm, inside the 10 mm margin
    assert 0.0 < verdict.min_distance < cell.margin


# --------------------------------------------------------------------------- group 2: SR10C


def test_sr10c_table2_flange_hits_base_column():
    cell = beatguard.load_cell("sr10c").with_loads(())
    verdict = beatguard.check(cell, cell.pose("paper-table2"))
    assert not verdict.valid
    assert pair("arm/L1", "arm/L6") in colliding_pairs(verdict)
    # Table 2's joint 2 (-154 deg) lies outside Table 1's own range (-150..90): reported too.
    assert [v.joint for v in verdict.joint_limit_violations] == ["arm/j2"]


def test_sr10c_table3_upper_arm_hits_carton():
    # The paper calls the segment P1-P2 "L1"; it is our L2 (radius 0.10, Table 1 row 2).
    cell = beatguard.load_cell("sr10c")
    verdict = beatguard.check(cell, cell.pose("paper-table3"))
    assert verdict.valid is False
    assert colliding_pairs(verdict) == {pair("arm/L2", "arm/load")}
    # paper: d = 3.6 mm; here ~4.6 mm, inside the margin
    assert 0.0 < verdict.min_distance < cell.margin


# --------------------------------------------------------------------------- group 3: dual UR5


@pytest.mark.xfail(
    strict=True,
    reason="dual-UR5 Table 2 geometry does not reproduce: in our cell this pose "
    "is a collision of right/L2 with the base block, not of the two L6 links",
)
def test_dual_ur5_table2_wrists_collide():
    cell = beatguard.load_cell("dual-ur5").with_loads(())
    verdict = beatguard.check(cell, cell.pose("paper-table2"))
    assert pair("left/L6", "right/L6") in colliding_pairs(verdict)


@pytest.mark.xfail(
    strict=True,
    reason="only the right arm of dual-UR5 Table 3 reproduces; the left arm (and "
    "so the ball) is elsewhere, and no ball radius is printed",
)
def test_dual_ur5_table3_right_forearm_hits_ball():
    cell = beatguard.load_cell("dual-ur5")
    verdict = beatguard.check(cell, cell.pose("paper-table3"))
    assert pair("right/L3", "left/ball") in colliding_pairs(verdict)


# --------------------------------------------------------------------------- group 4: Zu3 + G10


@pytest.mark.xfail(
    strict=True,
    reason="the Zu3's key points do not reproduce (the G10's edge CD does): at "
    "these angles our Zu3 is in the platform, far from the G10's arm",
)
def test_zu3_g10_table2_zu3_flange_hits_g10_arm():
    cell = beatguard.load_cell("zu3-g10").with_loads(())
    verdict = beatguard.check(cell, cell.pose("paper-table2"))
    assert pair("zu3/L6", "g10/L4") in colliding_pairs(verdict)


@pytest.mark.xfail(
    strict=True,
    reason="the Zu3's key points do not reproduce and Table 3's ball row repeats "
    "the SR5A key points (a copy error), so the two loads are not where the paper has them",
)
def test_zu3_g10_table3_loads_collide():
    cell = beatguard.load_cell("zu3-g10")
    verdict = beatguard.check(cell, cell.pose("paper-table3"))
    assert pair("zu3/load", "g10/ball") in colliding_pairs(verdict)


def test_every_paper_pose_is_reported_invalid():
    # Whatever the pair, none of the paper's colliding poses may pass as valid in our cells.
    for cell_id in CELLS:
        cell = beatguard.load_cell(cell_id)
        for name in ("paper-table2", "paper-table3"):
            assert not beatguard.check(cell, cell.pose(name)).valid, (cell_id, name)


def test_paper_poses_are_the_printed_angles():
    # The named poses of the cell files are the tables' joint angles (deg; the G10's J3 in m).
    cell = beatguard.load_cell("zu3-g10")
    expected = state(cell, [12, -11.1, -59.9, 62, 53, 0, 9.04, -68, 0.008, 1.8])
    assert np.allclose(cell.pose("paper-table2"), expected)
    cell = beatguard.load_cell("sr10c")
    assert np.allclose(cell.pose("paper-table3"), state(cell, [10.2, -134, 30, 10.2, 96, -21.8]))
