"""Curved motions between samples: the splines, ruckig's segments as cubic pieces, and the
chord bound A h^2 / 8 the curved-motion certificate rests on (planner/curves.py)."""

import numpy as np
import pytest
from beatguard import load_cell
from beatguard.curves import curvature_bounds, deviation, evaluate, from_timed_path, hermite
from beatguard.errors import BadInput
from beatguard.margins import margin_table
from beatguard.timing import time_parametrize
from hypothesis import given, settings
from hypothesis import strategies as st
from ruckig import InputParameter, Ruckig, Trajectory

DENSE = np.linspace(0.0, 1.0, 401)


def _dense_deviation(coeffs, k, u0, u1):
    """max over dense u in [u0, u1] of |q(u) - chord(u)| per joint."""
    n = coeffs.shape[1]
    qa, qb, out = np.empty(n), np.empty(n), np.empty(n)
    evaluate(coeffs, k, u0, qa)
    evaluate(coeffs, k, u1, qb)
    worst = np.zeros(n)
    for s in DENSE:
        evaluate(coeffs, k, u0 + s * (u1 - u0), out)
        worst = np.maximum(worst, np.abs(out - (qa + s * (qb - qa))))
    return worst


def _check_bound(curve):
    a = curvature_bounds(curve.coeffs)
    for k in range(curve.coeffs.shape[0]):
        for u0, u1 in ((0.0, 1.0), (0.0, 0.5), (0.25, 0.375), (0.6, 0.9)):
            worst = _dense_deviation(curve.coeffs, k, u0, u1)
            bound = deviation(a[k], u1 - u0)
            assert (worst <= bound + 1e-12).all(), (k, u0, u1, worst, bound)
    return a


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["cubic", "quintic"]))
def test_random_hermite_pieces_never_leave_the_chord_bound(seed, kind):
    rng = np.random.default_rng(seed)
    n, count = 3, int(rng.integers(2, 6))
    t = np.cumsum(rng.uniform(0.01, 2.0, count))
    q = rng.uniform(-3, 3, (count, n))
    qd = rng.uniform(-4, 4, (count, n))
    qdd = rng.uniform(-20, 20, (count, n)) if kind == "quintic" else None
    curve = hermite(t, q, qd, qdd)
    assert curve.model == kind
    # the spline interpolates what it was given
    pos, vel, acc = curve.sample(t)
    assert np.allclose(pos, q, atol=1e-9) and np.allclose(vel, qd, atol=1e-8)
    if qdd is not None:
        assert np.allclose(acc, qdd, atol=1e-6)
    a = _check_bound(curve)
    # the bound is tight where it matters: for a cubic, the exact |q''| max is at a knot
    pos2 = curve.sample(np.linspace(t[0], t[-1], 2001))[2]
    h = np.diff(t)
    assert np.max(np.abs(pos2)) <= np.max(a / (h[:, None] ** 2)) * (1 + 1e-9) + 1e-9


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_ruckig_segments_with_moving_boundaries_never_leave_the_chord_bound(seed):
    # A segment with non-zero velocities at its ends (a blended waypoint), timed by ruckig,
    # sampled by ruckig itself at dense times: between any two of those, every joint stays
    # within max|acceleration| h^2 / 8 of the chord (the A the certificate takes for it).
    rng = np.random.default_rng(seed)
    n = 3
    otg = Ruckig(n)
    inp = InputParameter(n)
    inp.current_position = list(rng.uniform(-2, 2, n))
    inp.target_position = list(rng.uniform(-2, 2, n))
    inp.current_velocity = list(rng.uniform(-0.5, 0.5, n))
    inp.target_velocity = list(rng.uniform(-0.5, 0.5, n))
    inp.max_velocity = [2.0] * n
    inp.max_acceleration = [4.0] * n
    inp.max_jerk = [40.0] * n
    traj = Trajectory(n)
    otg.calculate(inp, traj)
    times = np.linspace(0.0, traj.duration, 200)
    q = np.array([traj.at_time(float(tt))[0] for tt in times])
    for i in range(0, len(times) - 20, 7):
        for span in (2, 9, 20):
            t0, t1 = times[i], times[i + span]
            h = t1 - t0
            fine = np.linspace(t0, t1, 60)
            qf = np.array([traj.at_time(float(tt))[0] for tt in fine])
            chord = q[i] + (fine[:, None] - t0) / h * (q[i + span] - q[i])
            assert (np.abs(qf - chord).max(axis=0) <= 4.0 * h * h / 8 + 1e-12).all()


def test_a_timed_path_as_cubic_pieces_is_ruckig_bit_for_bit_close():
    cell = load_cell("dual-ur5")
    rng = np.random.default_rng(3)
    path = cell.home + rng.uniform(-0.8, 0.8, (4, cell.n_joints))
    timed = time_parametrize(cell, path)
    curve = from_timed_path(timed)
    assert curve.model == "ruckig" and curve.duration == pytest.approx(timed.duration)
    times = np.linspace(0, timed.duration, 3001)
    q0, qd0, qdd0 = timed.sample(times)
    q1, qd1, qdd1 = curve.sample(times)
    assert np.abs(q1 - q0).max() <= 1e-9 and np.abs(qd1 - qd0).max() <= 1e-8 and np.abs(qdd1 - qdd0).max() <= 1e-6
    a = _check_bound(curve)
    # each piece's A is its own acceleration bound: never above the joints' limit, in u units
    h = np.diff(curve.times)[:, None]
    amax = np.array([j.max_acceleration for j in cell.joints])
    assert (a / h**2 <= amax * (1 + 1e-6) + 1e-9).all()


def test_linear_pieces_have_no_curvature():
    curve = hermite([0.0, 1.0, 2.5], [[0.0, 1.0], [1.0, -1.0], [0.5, 0.5]])
    assert curve.model == "linear"
    assert (curvature_bounds(curve.coeffs) <= 1e-15).all()
    assert np.allclose(curve.knots, [[0.0, 1.0], [1.0, -1.0], [0.5, 0.5]])


@pytest.mark.parametrize(
    ("t", "field"),
    [([0.0], "t"), ([0.0, 0.0], "t"), ([0.0, 2.0, 1.0], "t"), ([0.0, float("nan")], "t")],
)
def test_bad_times_are_refused_naming_the_field(t, field):
    with pytest.raises(BadInput) as err:
        hermite(t, np.zeros((len(t), 2)))
    assert err.value.field == field


def test_accelerations_need_velocities():
    with pytest.raises(BadInput) as err:
        hermite([0.0, 1.0], np.zeros((2, 2)), None, np.zeros((2, 2)))
    assert err.value.field == "qdd"


# ---------------------------------------------------------------------------------------------
# The curved-motion certificate (certificate.certify_curve)


def _certify(cell, curve, linear=False):
    from beatguard._core import certificate, detection
    from beatguard._core.layout import SPHERE_WIDTH, certification

    a = cell.arrays
    knots = np.ascontiguousarray(curve.knots)
    m = knots.shape[0] - 1
    pair_d = np.empty((len(knots), a.pairs.shape[0]))
    frames = a.fixed_frames.copy()
    world = np.zeros(a.shape_f.shape)
    spheres = np.zeros((a.shape_i.shape[0], SPHERE_WIDTH))
    for i, q in enumerate(knots):
        detection.check_kernel(
            q, a.joint_i, a.joint_f, a.shape_i, a.shape_f, a.pairs, frames, world, spheres, pair_d[i], 1, margin_table(cell)
        )
    scratch = certificate.certify_scratch(cell.n_joints, a.pairs.shape[0], 200_000)
    common = (
        knots,
        pair_d,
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
    if linear:
        return certification(certificate.certify_polyline(*common))
    piece = np.arange(m, dtype=np.int64)
    return certification(
        certificate.certify_curve(*common, curve.coeffs, curvature_bounds(curve.coeffs), piece, np.zeros(m), np.ones(m))
    )


def _dense_minimum(cell, curve, n=4000):
    from beatguard import check_batch
    from beatguard.detector import CheckMode

    q = curve.sample(np.linspace(curve.times[0], curve.times[-1], n))[0]
    return float(check_batch(cell, q, mode=CheckMode.MINIMUM).distance.min())


def test_a_spline_through_an_obstacle_is_a_collision_its_chord_is_not():
    # Two clear states with a clear straight line between them, and velocities at both ends
    # that bow the cubic between them into the cell: searched from fixed seeds until the dense
    # samples of the spline collide. The curve certificate must find the contact; the same
    # samples read as a polyline are certified clear.
    from beatguard._core.layout import CertifyStatus

    cell = load_cell("dual-ur5")
    rng = np.random.default_rng(17)
    found = 0
    for _ in range(400):
        qa = cell.home + rng.uniform(-0.6, 0.6, cell.n_joints)
        qb = qa + rng.uniform(-0.3, 0.3, cell.n_joints)
        line = hermite([0.0, 1.0], [qa, qb])
        if _certify(cell, line, linear=True).status is not CertifyStatus.CERTIFIED:
            continue
        v = rng.normal(size=(2, cell.n_joints)) * 3.0
        curve = hermite([0.0, 1.0], [qa, qb], v)
        if _dense_minimum(cell, curve) >= cell.margin:
            continue
        proof = _certify(cell, curve)
        assert proof.status is CertifyStatus.COLLISION, proof
        found += 1
        if found == 3:
            break
    assert found == 3


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_a_certified_curve_is_clear_at_every_dense_sample(seed):
    from beatguard._core.layout import CertifyStatus

    cell = load_cell("dual-ur5")
    rng = np.random.default_rng(seed)
    count = int(rng.integers(2, 4))
    q = cell.home + rng.uniform(-0.5, 0.5, (count, cell.n_joints))
    qd = rng.normal(size=(count, cell.n_joints)) * rng.uniform(0.0, 2.0)
    curve = hermite(np.arange(count, dtype=float), q, qd)
    proof = _certify(cell, curve)
    if proof.status is CertifyStatus.CERTIFIED:
        assert _dense_minimum(cell, curve) >= cell.margin
    elif proof.status is CertifyStatus.COLLISION:
        assert _dense_minimum(cell, curve) < cell.margin + 1e-9


def test_approve_spline_rejects_what_the_linear_reading_approves():
    # A slow spline (within the limits) whose samples' polyline is clear but whose curve
    # bows into the cell: approve_spline says collision between samples, approve_trajectory
    # (linear between the same samples) approves.
    from beatguard import check
    from beatguard.approval import approve_spline, approve_trajectory
    from conftest import bowed_spline

    cell = load_cell("dual-ur5")
    found = bowed_spline(cell)
    assert found is not None, "no spline through the cell found from this seed"
    t, q, v, curve = found
    spline = approve_spline(cell, t, q, v)
    assert not spline.approved and spline.violation.kind.value == "collision", spline.reason
    assert spline.interpolation == "cubic"
    assert 0.0 < spline.violation.t < t[-1]
    # the contact found is a real one of the spline: its state there is below the margin
    assert check(cell, curve.sample([spline.violation.t])[0][0]).min_distance < cell.margin + 1e-9
    linear = approve_trajectory(cell, t, q)
    assert linear.approved and linear.interpolation == "linear"
