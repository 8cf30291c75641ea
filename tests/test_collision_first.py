"""A rejection names the first real collision: the certification searches the whole motion in
time order and reports `uncertified` only when no configuration below the margin was found."""

import numpy as np
import pytest
from beatguard import CheckMode, approval, check, check_batch, load_cell
from beatguard._core import certificate, detection
from beatguard._core.layout import MODE_MINIMUM, ROW_LENGTH, SPHERE_WIDTH, CertifyStatus, certification
from beatguard.approval import ViolationKind, approve_path, approve_trajectory
from beatguard.margins import margin_table
from beatguard.timing import time_parametrize
from conftest import DATA

BEAT = 0.05  # s: one beat long enough for the ends of a graze to be valid within the velocity limits
DEPTH = 3e-4  # m: how far inside the margin the constructed grazes reach


@pytest.fixture(scope="module")
def ur5():
    """The dual-UR5 cell with capsule links (the states below were found in it)."""
    return load_cell(DATA / "dual_ur5_capsules.toml")


def pair_distance(cell, q, names):
    """The distance of a pair of names (for links of several shapes: their closest shapes)."""
    verdict = check(cell, q, explain=True)
    return min(p.distance for p in verdict.pairs if (p.a, p.b) == names)


def graze(cell, seed, target):
    """Two valid states (qa, qb) one beat apart within the velocity limits whose midpoint has a pair
    at distance `target` (m), the segment tangent to that pair's level set there (a null
    direction of its distance gradient, by central differences), or None when the seed gives
    none."""
    rng = np.random.default_rng(seed)
    lo = np.maximum(cell.lower, cell.home - 1.2)
    hi = np.minimum(cell.upper, cell.home + 1.2)
    states = rng.uniform(lo, hi, size=(64, cell.n_joints))
    q0 = states[check_batch(cell, states).valid][0]
    direction = rng.normal(size=cell.n_joints)
    s_hi = next((s for s in np.linspace(0.01, 1.5, 150) if check(cell, q0 + s * direction).min_distance < target), None)
    if s_hi is None:
        return None
    s_lo = 0.0
    for _ in range(60):  # the first crossing of `target` along the ray
        s = 0.5 * (s_lo + s_hi)
        s_lo, s_hi = (s, s_hi) if check(cell, q0 + s * direction).min_distance >= target else (s_lo, s)
    qc = q0 + s_hi * direction
    closest = check(cell, qc).closest
    names = (closest.a, closest.b)
    h = 1e-6
    grad = np.array(
        [
            (pair_distance(cell, qc + h * e, names) - pair_distance(cell, qc - h * e, names)) / (2 * h)
            for e in np.eye(cell.n_joints)
        ]
    )
    vmax = np.array([j.max_velocity for j in cell.joints])
    for _ in range(40):
        w = rng.normal(size=cell.n_joints)
        w -= (w @ grad) / (grad @ grad) * grad
        w *= 0.49 * BEAT / np.max(np.abs(w) / vmax)  # each end half a beat away at 98 % of the velocity limit
        qa, qb = qc - w, qc + w
        if check(cell, qa).valid and check(cell, qb).valid:
            return qa, qb, qc, names
    return None


def grazes(cell, target, count, seeds=range(200)):
    found = []
    for seed in seeds:
        g = graze(cell, seed, target)
        if g is not None:
            found.append(g)
            if len(found) == count:
                return found
    raise AssertionError(f"only {len(found)} grazes found")


@pytest.mark.parametrize("cell_id, count", [("capsules", 12), ("dual-ur5", 4)])
def test_grazes_inside_the_margin_are_collisions_not_uncertified(ur5, cell_id, count):
    """Both samples valid, the state between them 0.3 mm inside the margin: a collision, found
    by the search and reported where a configuration really is below the margin (capsule links,
    and the built-in UR5's links of several boxes and cylinders)."""
    ur5 = ur5 if cell_id == "capsules" else load_cell(cell_id)
    for qa, qb, qc, names in grazes(ur5, ur5.margin - DEPTH, count):
        assert check(ur5, qc).min_distance < ur5.margin
        result = approve_trajectory(ur5, [0.0, BEAT], [qa, qb], beat=BEAT)
        v = result.violation
        assert not result.approved and v.kind == ViolationKind.COLLISION, result.reason
        assert v.distance < ur5.margin and 0.0 < v.t < BEAT and v.sample is None and {v.a, v.b} == set(names)
        at = qa + (v.t / BEAT) * (qb - qa)  # the reported configuration collides, with that pair
        assert pair_distance(ur5, at, (v.a, v.b)) == pytest.approx(v.distance, abs=1e-12)
        assert result.reason.startswith("collision at t = ")


A = [
    1.7274137308613167,
    0.06033600709866516,
    -1.9198818561557107,
    -0.18508294769686673,
    1.04883287896988,
    -1.339083361325028,
    2.9938757562696736,
    0.4380270520493008,
    1.696678127964649,
    2.381882182727476,
    -0.24256021409289508,
    0.549617606346219,
]
B = [
    -0.13544180256567095,
    0.4526691068420283,
    0.746693439459734,
    -2.733587367705864,
    -1.9135345458847406,
    -2.0602723299378747,
    -2.346354123066228,
    -2.842611231222846,
    -0.9455925274459069,
    -0.7464219020145078,
    -1.5364252616430567,
    -2.269988709934382,
]


def first_contact(cell, path, n=200_001):
    """Ground truth by brute force for the timed straight `path`: the first of n evenly spaced
    instants below the margin, its pair, the spacing (s), and the smallest distance before it."""
    timed = time_parametrize(cell, np.array(path))
    times = np.linspace(0.0, timed.duration, n)
    dense = check_batch(cell, timed.sample(times)[0], mode=CheckMode.MINIMUM)
    k = int(np.argmax(~dense.valid))
    assert not dense.valid[k]
    return times[k], set(cell.pair_names[dense.pair[k]]), times[1], dense.distance[:k].min()


def assert_rejected_as_the_first_contact(cell, path):
    result = approve_path(cell, path)
    v = result.violation
    assert not result.approved and v.kind == ViolationKind.COLLISION, result.reason
    assert v.distance < cell.margin and result.reason.startswith("collision at t = ")
    samples = check_batch(cell, result.q, mode=CheckMode.MINIMUM)
    first_bad = int(np.argmax(~samples.valid))
    assert samples.distance.min() < -0.1  # the samples penetrate by more than 10 cm
    assert result.t[first_bad] - cell.beat <= v.t <= result.t[first_bad]
    t_contact, pair, spacing, before = first_contact(cell, path)
    assert abs(v.t - t_contact) <= spacing and {v.a, v.b} == pair
    return v, before


def test_path_through_a_deep_collision_is_rejected_as_that_collision(ur5):
    """Two valid waypoints whose straight line sweeps right/box 14 cm into right/L3: rejected as the
    collision where the motion first goes below the margin, not as the unprovable approach to it."""
    assert check(ur5, A).valid and check(ur5, B).valid
    v, _ = assert_rejected_as_the_first_contact(ur5, [A, B])
    assert {v.a, v.b} == {"right/L3", "right/box"}


START = [
    0.8065933265573324,
    -0.0736109813535182,
    1.0467567384766803,
    -0.6252213040304515,
    0.2575565057375517,
    0.947608977363201,
    0.22968932415592747,
    -1.8504275878039973,
    1.1467032293921866,
    0.20979228837256592,
    -0.9829408324558423,
    0.7755691052875356,
]
GOAL = [
    1.1714992887073161,
    2.743358038659432,
    0.9519851249147226,
    -0.19965002278316357,
    -0.8876203934074587,
    1.9481950174626879,
    -0.19586423119740282,
    -1.549564701905351,
    2.407185125863679,
    0.8850757862391249,
    0.1214703036196344,
    1.7181118493936922,
]


def test_a_graze_before_a_deep_collision_does_not_hide_it(ur5):
    """START -> GOAL first passes tangent to the margin (right/L3 - right/box 0.1 nm outside it,
    unprovable by the sweep bound), then the samples penetrate 14 cm: the collision is reported."""
    assert check(ur5, START).valid and check(ur5, GOAL).valid
    v, before = assert_rejected_as_the_first_contact(ur5, [START, GOAL])
    assert {v.a, v.b} == {"left/L2", "obstacle/base"}
    assert ur5.margin <= before < ur5.margin + 1e-6  # the graze before it


def test_a_clear_motion_is_still_approved_and_certified(ur5):
    """A pass 2 mm outside the margin, tangent to it: the bisection proves it clear."""
    for qa, qb, _, _ in grazes(ur5, ur5.margin + 2e-3, 3):
        line = qa[None, :] + np.linspace(0.0, 1.0, 2001)[:, None] * (qb - qa)
        assert check_batch(ur5, line, mode=CheckMode.MINIMUM).distance.min() > ur5.margin
        result = approve_trajectory(ur5, [0.0, BEAT], [qa, qb], beat=BEAT)
        assert result.approved and result.certified and result.violation is None, result.reason
        assert result.configurations_checked > len(result.t) + 2  # the motion needed bisecting to be proven
    goal = ur5.home.copy()
    goal[[0, 6]] += [0.4, -0.4]  # both arms turn their base joint away from each other's side
    result = approve_path(ur5, [ur5.home, goal])
    assert result.approved and result.certified and result.violation is None, result.reason


def certify(cell, knots, budget):
    a = cell.arrays
    knots = np.ascontiguousarray(knots, dtype=np.float64)
    knot_d = np.empty((len(knots), len(a.pairs)))
    detection.check_batch_kernel(
        knots,
        a.joint_i,
        a.joint_f,
        a.fixed_frames,
        a.shape_i,
        a.shape_f,
        a.pairs,
        MODE_MINIMUM,
        margin_table(cell),
        np.empty(len(knots), np.int8),
        np.empty(len(knots)),
        np.empty(len(knots), np.int64),
        knot_d,
    )
    frames = a.fixed_frames.copy()
    world = np.zeros((len(a.shape_i), ROW_LENGTH))
    spheres = np.zeros((len(a.shape_i), SPHERE_WIDTH))
    scratch = certificate.certify_scratch(cell.n_joints, len(a.pairs), budget)
    return certification(
        certificate.certify_polyline(
            knots,
            knot_d,
            a.joint_i,
            a.joint_f,
            a.shape_i,
            a.shape_f,
            a.pairs,
            a.pair_sweep,
            frames,
            world,
            spheres,
            margin_table(cell),
            *scratch,
        )
    )


def test_a_contact_after_an_unproven_piece_wins(ur5):
    """A polyline whose first segment touches the margin from the clear side (unprovable by the
    sweep bound, no configuration below the margin) and whose second one collides: the search
    goes on past the unproven piece and reports the contact; the segment alone is UNPROVEN,
    and the motion validator's yes/no stops at it."""
    (qa, qb, qc, names), *_ = grazes(ur5, ur5.margin + 1e-10, 1)
    line = qa[None, :] + np.linspace(0.0, 1.0, 20_001)[:, None] * (qb - qa)
    assert check_batch(ur5, line, mode=CheckMode.MINIMUM).valid.all()  # no contact on the first segment
    alone = certify(ur5, [qa, qb], 65_536)
    assert alone.status == CertifyStatus.UNPROVEN and 0.0 < alone.u < alone.u_end < 1.0
    assert alone.distance >= ur5.margin and ur5.pair_names[alone.pair] == names
    both = certify(ur5, [qa, qb, B], 65_536)
    assert both.status == CertifyStatus.COLLISION and both.segment == 1 and both.distance < ur5.margin
    a = ur5.arrays
    ws_scratch = certificate.certify_scratch(ur5.n_joints, len(a.pairs), 65_536)
    frames = a.fixed_frames.copy()
    world = np.zeros((len(a.shape_i), ROW_LENGTH))
    spheres = np.zeros((len(a.shape_i), SPHERE_WIDTH))
    quick = certification(
        certificate.segment_clear(
            qa,
            qb,
            a.joint_i,
            a.joint_f,
            a.shape_i,
            a.shape_f,
            a.pairs,
            a.pair_sweep,
            frames,
            world,
            spheres,
            margin_table(ur5),
            *ws_scratch,
        )
    )
    assert quick.status == CertifyStatus.UNPROVEN and not quick.certified
    assert quick.configurations <= alone.configurations


def test_an_unproven_graze_is_uncertified_naming_the_resolution(ur5):
    (qa, qb, qc, names), *_ = grazes(ur5, ur5.margin + 1e-10, 1)
    result = approve_trajectory(ur5, [0.0, BEAT], [qa, qb], beat=BEAT)
    v = result.violation
    assert not result.approved and v.kind == ViolationKind.UNCERTIFIED and (v.a, v.b) == names
    assert v.distance >= ur5.margin and 0.0 < v.t < BEAT
    assert result.reason.startswith(f"uncertified: clearance of {names[0]} - {names[1]} not proven between t = ")
    assert "no configuration below the margin found down to a joint step of 1e-06 rad / m" in result.reason


def test_the_work_budget_fails_closed_and_says_so(ur5, monkeypatch):
    (qa, qb, qc, names), *_ = grazes(ur5, ur5.margin - DEPTH, 1)
    monkeypatch.setattr(approval, "APPROVAL_BUDGET", 3)
    result = approve_trajectory(ur5, [0.0, BEAT], [qa, qb], beat=BEAT)
    assert not result.approved and result.violation.kind == ViolationKind.UNCERTIFIED
    assert result.reason.startswith("uncertified: the work budget of 3 configurations ran out at t = ")
    assert result.configurations_checked == 3 + len(result.t) + 2  # the knots: beat samples and given samples
    # with a colliding sample later, that collision is reported, and the reason says what is not excluded
    result = approve_path(ur5, [A, B])
    assert not result.approved and result.violation.kind == ViolationKind.COLLISION
    assert result.violation.sample is not None and result.violation.distance < ur5.margin
    assert "an earlier one is not excluded: the work budget of 3 configurations ran out" in result.reason
