"""The paper's colliding poses (Tables 2 and 3) against the shipped cells, and the cells' home poses.

Table 2 is self-collision without a load (the cells' loads are removed for it); Table 3 is
with the load of the cell. Groups 3 and 4 are checked in the paper-reproduction cells
(`dual-ur5-paper`, `zu3-g10-paper`: the paper's reading of its Table 1, docs/ROBOTS.md); the
built-in `dual-ur5` and `zu3-g10` use the manufacturers' joint conventions, in which the
printed angles are other poses (only checked to be invalid there). Where a row does not
reproduce, the pair the paper names is an xfail(strict=True) naming the typo.
"""

from __future__ import annotations

import beatguard
import numpy as np
import pytest

CELLS = ["sr5a", "sr10c", "dual-ur5", "zu3-g10", "dual-ur5-paper", "zu3-g10-paper"]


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


@pytest.mark.parametrize(
    "cell_id, at_least",
    [("sr5a", 0.12), ("sr10c", 0.15), ("dual-ur5", 0.06), ("zu3-g10", 0.2), ("dual-ur5-paper", 0.3), ("zu3-g10-paper", 0.17)],
)
def test_random_states_leave_room(cell_id, at_least):
    # Uniform samples over the full joint ranges (+-360 deg for UR5 joints): measured
    # 0.18 / 0.25 / 0.10 / 0.28 / 0.42 / 0.24 valid; the bounds leave slack for sampling noise.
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


def test_dual_ur5_table2_wrists_collide():
    # Paper: R-L6 against L-L6, d = 7.1 mm; here the two wrist capsules overlap by 2.5 mm (the
    # L5/L6 pairs of both arms: the four capsules meet at the printed P5s, 0.12 m apart).
    cell = beatguard.load_cell("dual-ur5-paper").with_loads(())
    verdict = beatguard.check(cell, cell.pose("paper-table2"))
    assert not verdict.valid and not verdict.joint_limit_violations
    assert pair("left/L6", "right/L6") in colliding_pairs(verdict)
    assert {n.split("/")[0] for p in colliding_pairs(verdict) for n in p} == {"left", "right"}
    assert all(p & {"left/L5", "left/L6"} and p & {"right/L5", "right/L6"} for p in colliding_pairs(verdict))


def test_dual_ur5_table3_right_forearm_hits_ball():
    # The ball's radius (0.24) is not printed: it is the one that gives the printed gap (5.78 mm)
    # at this pose, so the pair is what the cell was built for; what is reproduced is that the
    # printed ball centre and right forearm lie where the paper has them (test_kinematics.py).
    cell = beatguard.load_cell("dual-ur5-paper")
    verdict = beatguard.check(cell, cell.pose("paper-table3"))
    assert not verdict.valid and not verdict.joint_limit_violations
    hit = {pair(c.a, c.b): c.distance for c in verdict.collisions}
    assert min(hit, key=hit.get) == pair("right/L3", "left/ball")
    assert hit[pair("right/L3", "left/ball")] == pytest.approx(0.00578, abs=5e-4)
    assert all("left/ball" in p for p in hit)  # nothing but the ball: no self-collision at this pose
    # Without the ball the pose is clear: the collision is the load's.
    assert beatguard.check(cell.with_loads(()), cell.pose("paper-table3")).valid


def test_dual_ur5_table3_printed_left_theta3_is_elsewhere():
    # The printed left theta3 (+97.2) puts the left wrist 0.5 m from the right forearm: the
    # cell's pose carries -97.2 (sign typo, docs/ROBOTS.md).
    cell = beatguard.load_cell("dual-ur5-paper")
    printed = cell.pose("paper-table3").copy()
    printed[2] = np.radians(97.2)
    verdict = beatguard.check(cell, printed)
    assert pair("right/L3", "left/ball") not in colliding_pairs(verdict)


# --------------------------------------------------------------------------- group 4: Zu3 + G10


def test_zu3_g10_table2_zu3_wrist_hits_g10_arm():
    # The paper's Zu3 "L6" is the segment P6-P7, L7 of robots/zu3-paper.toml; CD is the G10's
    # arm-2 box (g10/L4). Paper: d = 6.3 mm; here the capsule touches the box (-0.9 mm).
    cell = beatguard.load_cell("zu3-g10-paper").with_loads(())
    verdict = beatguard.check(cell, cell.pose("paper-table2"))
    assert not verdict.valid and not verdict.joint_limit_violations
    hit = {pair(c.a, c.b): c.distance for c in verdict.collisions}
    assert min(hit, key=hit.get) == pair("zu3/L7", "g10/L4")
    assert set(hit) <= {pair("zu3/L7", "g10/L4"), pair("zu3/L8", "g10/L4")}  # the wrist and flange, nothing else


@pytest.mark.xfail(
    strict=True,
    reason="Table 3 group 4 does not reproduce: its Ball rows (P5') are SR5A's Table 3 P4/P5 copied "
    "verbatim (a typo), and at the printed angles the Zu3's flange is 0.41-0.47 m from F and G",
)
def test_zu3_g10_table3_loads_collide():
    cell = beatguard.load_cell("zu3-g10-paper")
    verdict = beatguard.check(cell, cell.pose("paper-table3"))
    assert pair("zu3/ball", "g10/load") in colliding_pairs(verdict)


def test_every_paper_pose_is_reported_invalid():
    # Whatever the pair, none of the paper's colliding poses may pass as valid in our cells,
    # except Table 3 group 4 in the reproduction cell, which does not reproduce (see above), and
    # Table 2 group 3 in `dual-ur5`: there the printed angles are read in UR's convention (another
    # pose), and with the real UR5's shapes (robots/ur5.toml) the wrists are 2 cm apart.
    for cell_id in CELLS:
        cell = beatguard.load_cell(cell_id)
        for name in ("paper-table2", "paper-table3"):
            expected = (cell_id, name) in (("zu3-g10-paper", "paper-table3"), ("dual-ur5", "paper-table2"))
            assert beatguard.check(cell, cell.pose(name)).valid is expected, (cell_id, name)


def test_paper_poses_are_the_printed_angles():
    # The named poses of the cell files are the tables' joint angles (deg; the G10's J3 in m).
    cell = beatguard.load_cell("zu3-g10")
    expected = state(cell, [12, -11.1, -59.9, 62, 53, 0, 9.04, -68, 0.008, 1.8])
    assert np.allclose(cell.pose("paper-table2"), expected)
    cell = beatguard.load_cell("sr10c")
    assert np.allclose(cell.pose("paper-table3"), state(cell, [10.2, -134, 30, 10.2, 96, -21.8]))
    for cell_id in ("zu3-g10", "zu3-g10-paper"):
        cell = beatguard.load_cell(cell_id)
        assert np.allclose(cell.pose("paper-table3"), state(cell, [-18, -18.5, 21, 66, 10.8, 70, 36.7, -78, 0.018, 0]))
    # The dual-UR5 poses: left arm first; the reproduction cell's Table 3 left theta3 is -97.2
    # (printed 97.2), everything else as printed.
    right2, left2 = [54, -28.2, 90, 5, 0, 26.2], [54, 25.2, -79.2, -46.8, 0.2, 3.7]
    right3, left3 = [-57.4, 151, 28, 0, -64.8, 25], [90, 25.2, 97.2, 87.5, 0, 14.4]
    for cell_id in ("dual-ur5", "dual-ur5-paper"):
        cell = beatguard.load_cell(cell_id)
        assert np.allclose(cell.pose("paper-table2"), np.radians(left2 + right2))
    assert np.allclose(beatguard.load_cell("dual-ur5").pose("paper-table3"), np.radians(left3 + right3))
    left3[2] = -97.2
    assert np.allclose(beatguard.load_cell("dual-ur5-paper").pose("paper-table3"), np.radians(left3 + right3))
