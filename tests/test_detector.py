"""The detector on a small planar cell with known answers, and its modes agreeing with each other."""

import math

import numpy as np
import pytest
from beatguard import (
    BadInput,
    CheckMode,
    CheckStatus,
    Relation,
    check,
    check_batch,
    frame_poses,
    parse_loads,
    state_status,
    world_shapes,
)

UP = np.radians([90.0, 0.0, 0.0, -90.0, 0.0, 0.0])  # both arms point to +y (b is turned 180 deg)


def test_known_answer_valid_state(planar_cell):
    verdict = check(planar_cell, UP)
    assert verdict.status == CheckStatus.VALID and verdict.valid
    # links hang 0.3 m above the platform with radius 0.05; the load box too (half size 0.05)
    assert verdict.min_distance == pytest.approx(0.25, abs=1e-12)
    assert verdict.closest.b == "platform" and verdict.closest.relation == Relation.PLANE
    assert verdict.collisions == () and verdict.joint_limit_violations == ()
    assert verdict.pairs_checked == len(planar_cell.arrays.pairs)


def test_explain_gives_exact_pair_distances(planar_cell):
    verdict = check(planar_cell, UP, explain=True)
    by_pair = {(p.a, p.b): p for p in verdict.pairs}
    # a/L3 runs along x = 0 from y = 1.0 to 1.4; b/L3 along x = 1.5: parallel axes 1.5 m apart
    assert by_pair[("a/L3", "b/L3")].distance == pytest.approx(1.5 - 0.1, abs=1e-12)
    assert by_pair[("a/L3", "b/L3")].relation == Relation.PARALLEL
    # the load (centre (0, 1.47, 0.3), half 0.05) and the post (x 0.7..0.8, y 1.15..1.25)
    assert by_pair[("a/load", "obstacle/post")].distance == pytest.approx(math.hypot(0.65, 0.17), abs=1e-12)
    assert min(p.distance for p in verdict.pairs) == pytest.approx(verdict.min_distance, abs=1e-15)


def test_overlapping_arms_collide(planar_cell):
    verdict = check(planar_cell, np.zeros(6))
    assert verdict.status == CheckStatus.COLLISION
    names = {(c.a, c.b) for c in verdict.collisions}
    assert ("a/L1", "b/L3") in names  # b reaches back along a's first link
    l3 = next(c for c in verdict.collisions if (c.a, c.b) == ("a/L1", "b/L3"))
    assert l3.relation == Relation.COLLINEAR
    assert l3.distance == pytest.approx(-0.1, abs=1e-12)  # axes overlap: penetration = both radii
    assert verdict.min_distance == min(c.distance for c in verdict.collisions)
    assert state_status(planar_cell, np.zeros(6)) == CheckStatus.COLLISION


def test_joint_limits_are_a_verdict_not_an_error(planar_cell):
    q = UP.copy()
    q[4] = math.radians(175.0)
    verdict = check(planar_cell, q)
    assert verdict.status == CheckStatus.JOINT_LIMIT
    assert [v.joint for v in verdict.joint_limit_violations] == ["b/j2"]
    assert state_status(planar_cell, q) == CheckStatus.JOINT_LIMIT


@pytest.mark.parametrize(
    "q, match",
    [
        ([0.0] * 5, "expected 6 joint values"),
        ([0.0] * 7, "expected 6 joint values"),
        ([0.0] * 5 + [float("nan")], "non-finite value for joint.*b/j3"),
        ([0.0] * 5 + [float("inf")], "non-finite"),
        (["x"] * 6, "expected 6 numbers"),
    ],
)
def test_bad_states(planar_cell, q, match):
    with pytest.raises(BadInput, match=match):
        check(planar_cell, q)


def test_bigger_load_makes_the_taught_pose_collide(planar_cell):
    # The paper's motivating failure: the same pose, a larger load, a collision.
    q = UP.copy()
    assert check(planar_cell, q).valid
    # a 3 m long load across the flange reaches b's tip at (1.5, 1.4, 0.3)
    big = parse_loads(
        [{"name": "load", "robot": "a", "shape": "box", "size": [0.1, 3.0, 0.1], "xyz": [0.07, 0.0, 0.0]}], planar_cell
    )
    verdict = check(planar_cell.with_loads(big), q)
    assert not verdict.valid
    assert [(c.a, c.b) for c in verdict.collisions] == [("b/L3", "a/load")]
    assert verdict.collisions[0].distance == pytest.approx(0.02 - 0.05, abs=1e-12)


def test_modes_and_batch_agree(planar_cell):
    rng = np.random.default_rng(3)
    states = rng.uniform(planar_cell.lower, planar_cell.upper, size=(400, 6))
    full = check_batch(planar_cell, states, mode=CheckMode.MINIMUM)
    exact = check_batch(planar_cell, states, mode=CheckMode.ALL)
    verdicts = check_batch(planar_cell, states)
    assert np.array_equal(full.distance, exact.distance)
    assert np.array_equal(full.status, exact.status)
    assert np.array_equal(verdicts.status, full.status)
    for q, d, s in zip(states[:50], full.distance, full.status):
        single = check(planar_cell, q)
        assert single.min_distance == d
        assert int(single.status) == s
    assert 0 < verdicts.valid.sum() < len(states)  # the sample holds both kinds


def test_batch_rejects_bad_shapes(planar_cell):
    with pytest.raises(BadInput, match=r"expected shape \(N, 6\)"):
        check_batch(planar_cell, np.zeros((3, 5)))
    with pytest.raises(BadInput, match=r"states\[0\]: non-finite value for joint\(s\) .*\(non-finite values in 2 states\)"):
        check_batch(planar_cell, np.full((2, 6), np.nan))
    states = np.zeros((4, 6))
    states[2, 1] = np.inf
    with pytest.raises(BadInput) as info:
        check_batch(planar_cell, states)
    assert info.value.index == 2 and info.value.detail == f"non-finite value for joint(s) {planar_cell.joint_names[1]}"


def test_world_shapes_and_frames(planar_cell):
    shapes = {s.name: s for s in world_shapes(planar_cell, UP)}
    assert shapes["a/L3"].a == pytest.approx((0.0, 1.0, 0.3))
    assert shapes["a/L3"].b == pytest.approx((0.0, 1.4, 0.3))
    assert shapes["b/L1"].b == pytest.approx((1.5, 0.5, 0.3))
    assert shapes["a/load"].center == pytest.approx((0.0, 1.47, 0.3))
    assert shapes["platform"].normal == pytest.approx((0.0, 0.0, 1.0))
    frames = frame_poses(planar_cell, UP)
    assert frames[planar_cell.frame_index("a", 3)][:3, 3] == pytest.approx([0.0, 1.4, 0.3])


def test_pruned_sweep_lists_the_same_collisions_as_the_full_one(planar_cell):
    # The bounding-sphere pruning must never hide a pair below the margin, nor misreport one.
    big = parse_loads(
        [{"name": "load", "robot": "a", "shape": "box", "size": [0.1, 3.0, 0.1], "xyz": [0.07, 0.0, 0.0]}], planar_cell
    )
    for cell in (planar_cell, planar_cell.with_loads(big)):
        rng = np.random.default_rng(11)
        colliding = 0
        for q in rng.uniform(cell.lower, cell.upper, size=(300, 6)):
            fast = check(cell, q)
            full = check(cell, q, explain=True)
            below = sorted(((p.a, p.b, p.distance) for p in full.pairs if p.distance < cell.margin), key=lambda t: t[2])
            assert [(c.a, c.b, c.distance) for c in fast.collisions] == below
            assert fast.min_distance == full.min_distance
            colliding += bool(below)
        assert 30 < colliding < 270, colliding  # both kinds of state were compared


def test_status_enums_print_their_label():
    from beatguard.approval import ApprovalStatus
    from beatguard.planning import PlanStatus

    assert [(str(s), f"{s}", int(s), s.label) for s in CheckStatus] == [
        ("valid", "valid", 0, "valid"),
        ("collision", "collision", 1, "collision"),
        ("joint_limit", "joint_limit", 2, "joint_limit"),
    ]
    assert CheckStatus.COLLISION == 1 and str(CheckStatus(2)) == "joint_limit"
    assert [str(s) for s in ApprovalStatus] == [s.value for s in ApprovalStatus] == ["approved", "rejected"]
    assert [str(s) for s in PlanStatus] == [s.value for s in PlanStatus] == ["approved", "rejected", "no_path"]
    from beatguard import Relation
    from beatguard.approval import ViolationKind

    assert [str(r) for r in Relation] == [r.label for r in Relation] and str(Relation(0)) == "non_coplanar"
    assert str(ViolationKind.UNCERTIFIED) == "uncertified"
