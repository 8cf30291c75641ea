"""The hot paths' direct calls (`beatguard._core.packed`), the OMPL state reader and the motion sweep
give what the checked paths give, and refuse what those refuse."""

import threading

import numpy as np
import pytest
from beatguard import BadInput, CheckMode, CheckStatus, check, check_batch, load_cell, state_status
from beatguard._core import batch_kernels, detection
from beatguard._core.layout import MODE_ALL, certification
from beatguard.detector import segment_certificate, workspace_for
from beatguard.margins import margin_table
from beatguard.planning import StateReader, _state_array, setup_ompl


@pytest.fixture(scope="module")
def cell():
    return load_cell("dual-ur5")


@pytest.fixture(scope="module")
def states(cell):
    rng = np.random.default_rng(3)
    return rng.uniform(cell.lower, cell.upper, size=(400, cell.n_joints))


def test_state_status_and_check_agree_with_the_batch_kernel(cell, states):
    batch = check_batch(cell, states, mode=CheckMode.MINIMUM)
    for k, q in enumerate(states):
        assert state_status(cell, q) == CheckStatus(batch.status[k])
        v = check(cell, q)
        assert v.status == CheckStatus(batch.status[k]) and v.min_distance == batch.distance[k]


def test_state_status_of_a_non_finite_state_is_invalid(cell):
    for bad in (np.nan, np.inf, -np.inf):
        q = cell.home.copy()
        q[4] = bad
        assert state_status(cell, q) == CheckStatus.JOINT_LIMIT  # never VALID


def test_state_status_takes_any_float64_vector_and_refuses_the_rest(cell, states):
    strided = np.repeat(states[:50], 2, axis=1)[:, ::2]  # views with a stride of 2 elements
    for q, view in zip(states[:50], strided):
        assert not view.flags.c_contiguous
        assert state_status(cell, view) == state_status(cell, q)
    assert state_status(cell, cell.home.tolist()) == state_status(cell, cell.home)  # converted, checked
    for bad in (cell.home[:-1], np.append(cell.home, 0.0), cell.home[None, :], "abc"):
        with pytest.raises(BadInput):
            state_status(cell, bad)
    as_single = cell.home.astype(np.float32)  # converted to float64, not read as float64 bytes
    assert state_status(cell, as_single) == state_status(cell, as_single.astype(np.float64))


def test_segment_certificate_refuses_another_cells_workspace_and_bad_vectors(cell):
    other = load_cell("sr5a")
    with pytest.raises(BadInput, match="workspace"):
        segment_certificate(cell, cell.home, cell.home, 16, workspace_for(other))
    with pytest.raises(BadInput):
        segment_certificate(cell, cell.home[:-1], cell.home, 16)
    found = certification(segment_certificate(cell, cell.home.tolist(), cell.home, 16))
    assert found.certified == (state_status(cell, cell.home) == CheckStatus.VALID)


def test_a_motion_with_a_non_finite_end_is_never_certified(cell):
    from beatguard._core.layout import CertifyStatus

    for bad in (np.nan, np.inf, -np.inf):
        for end in (0, 1):
            ends = [cell.home.copy(), cell.home.copy()]
            ends[end][2] = bad
            found = certification(segment_certificate(cell, ends[0], ends[1], 512))
            assert found.status == CertifyStatus.COLLISION and not found.certified
            assert (found.u, found.pair) == (float(end), -1) and np.isnan(found.distance)


def test_ompl_state_reader_reads_every_value_in_every_thread(cell):
    setup = setup_ompl(cell)
    reader = StateReader(setup.space, cell.n_joints)
    assert reader._serialize is not None  # the fast path is the one exercised here
    rng = np.random.default_rng(5)
    failures = []

    def work(seed):
        local = np.random.default_rng(seed)
        a, b = setup.space.allocState(), setup.space.allocState()
        for _ in range(300):
            qa, qb = local.uniform(-6, 6, cell.n_joints), local.uniform(-6, 6, cell.n_joints)
            for i in range(cell.n_joints):
                a[i], b[i] = qa[i], qb[i]
            ra, rb = reader.read(a, 0), reader.read(b, 1)
            if not (np.array_equal(ra, qa) and np.array_equal(rb, qb) and np.array_equal(ra, _state_array(a, cell.n_joints))):
                failures.append(seed)

    threads = [threading.Thread(target=work, args=(int(s),)) for s in rng.integers(0, 1 << 30, 4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert not failures and not any(t.is_alive() for t in threads)


def test_motion_sweep_is_the_minimum_sweep_with_sound_bounds(cell):
    """Consecutive states of a motion: exact minimum, pair and verdict as the MINIMUM batch, every
    pair below the margin exact, every other a lower bound >= the margin and the minimum."""
    a = cell.arrays
    rng = np.random.default_rng(11)
    start, goal = cell.home + rng.uniform(-1, 1, cell.n_joints), cell.home + rng.uniform(-1, 1, cell.n_joints)
    u = np.linspace(0.0, 1.0, 1500)[:, None]
    states = np.ascontiguousarray(start + u * (goal - start))
    n, p = states.shape[0], a.pairs.shape[0]
    exact = np.empty((n, p))
    st, d, pr = np.empty(n, np.int8), np.empty(n), np.empty(n, np.int64)
    detection.check_batch_kernel(
        states,
        a.joint_i,
        a.joint_f,
        a.fixed_frames,
        a.shape_i,
        a.shape_f,
        a.pairs,
        MODE_ALL,
        margin_table(cell),
        st,
        d,
        pr,
        exact,
    )
    minimum = check_batch(cell, states, mode=CheckMode.MINIMUM)
    for chunks in (1, 3, 8):
        out = (np.empty(n, np.int8), np.empty(n), np.empty(n, np.int64), np.empty((n, p)))
        batch_kernels.sweep_motion_kernel(
            states,
            a.joint_i,
            a.joint_f,
            a.fixed_frames,
            a.shape_i,
            a.shape_f,
            a.pairs,
            np.ascontiguousarray(a.pair_sweep.max(axis=1)),
            margin_table(cell),
            chunks,
            *out,
        )
        status, distance, pair, pair_d = out
        assert np.array_equal(status, minimum.status) and np.array_equal(distance, minimum.distance)
        assert np.array_equal(exact[np.arange(n), pair], distance)  # the pair named has that distance
        assert (pair_d <= exact).all()
        below = exact < cell.margin
        assert np.array_equal(pair_d[below], exact[below])
        bound = pair_d != exact
        assert (pair_d[bound] >= cell.margin).all() and (pair_d[bound] >= distance[:, None].repeat(p, 1)[bound]).all()


def test_batch_and_certificate_entries_are_their_kernels_alike(cell, states):
    """The entry kernels of `check_batch` and of the approval's certificate (one packed model,
    one packed scratch) give what their inner kernels give on the unpacked arrays, bit for bit."""
    from beatguard._core import certificate, packed
    from beatguard.curves import curvature_bounds, hermite

    a = cell.arrays
    ws = workspace_for(cell)
    knots = np.ascontiguousarray(states[:12])
    n, n_pairs = knots.shape[0], a.pairs.shape[0]
    raw = (np.empty(n, np.int8), np.empty(n), np.empty(n, np.int64), np.empty((n, n_pairs)))
    detection.check_batch_kernel(
        knots, a.joint_i, a.joint_f, a.fixed_frames, a.shape_i, a.shape_f, a.pairs, MODE_ALL, margin_table(cell), *raw
    )
    entry = (np.empty(n, np.int8), np.empty(n), np.empty(n, np.int64), np.empty((n, n_pairs)))
    packed.batch_entry(knots, ws.packed_model, MODE_ALL, margin_table(cell), *entry)
    assert all(np.array_equal(x, y, equal_nan=True) for x, y in zip(raw, entry))
    knot_d = raw[3]
    curve = hermite(np.arange(float(n)), knots)
    curved = (curve.coeffs, curvature_bounds(curve.coeffs), np.arange(n - 1, dtype=np.int64), np.zeros(n - 1), np.ones(n - 1))
    for kernel, entry_kernel, extra in (
        (certificate.certify_polyline, packed.polyline_entry, ()),
        (certificate.certify_curve, packed.curve_entry, curved),
    ):
        scratch = certificate.certify_scratch(cell.n_joints, n_pairs, 2000)
        frames, world, spheres = a.fixed_frames.copy(), np.zeros_like(ws.world), np.zeros_like(ws.spheres)
        expected = kernel(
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
            *extra,
        )
        pools = packed.pack_pools(*certificate.certify_scratch(cell.n_joints, n_pairs, 2000))
        got = entry_kernel(knots, knot_d, ws.packed_model, ws.packed_scratch, pools, margin_table(cell), *extra)
        assert packed._same(got, expected), kernel


# --------------------------------------------------------------------------- fallbacks of private APIs
# Each private use of a dependency is checked once against a probe; these run the fallback paths
# (the probe made to fail) and compare them with the fast paths.


def test_ompl_state_reader_without_serialize_reads_value_by_value_alike(cell, monkeypatch):
    setup = setup_ompl(cell)
    fast = StateReader(setup.space, cell.n_joints)
    monkeypatch.setattr(StateReader, "_serialize_copies", lambda self, space: False)
    slow = StateReader(setup.space, cell.n_joints)
    assert fast._serialize is not None and slow._serialize is None
    state = setup.space.allocState()
    rng = np.random.default_rng(8)
    for q in rng.uniform(-6, 6, (200, cell.n_joints)):
        for i in range(cell.n_joints):
            state[i] = q[i]
        assert np.array_equal(slow.read(state, 1), q) and np.array_equal(slow.read(state, 0), fast.read(state, 0))


def _strided(q: np.ndarray) -> np.ndarray:
    """`q` in the layout the direct calls were made for (a strided float64 vector)."""
    return np.repeat(q, 2)[::2]


def test_direct_calls_without_an_entry_point_are_the_dispatchers_alike(cell, states, monkeypatch):
    from beatguard._core import packed
    from beatguard._core.layout import MODE_MINIMUM

    ws = workspace_for(cell)
    m, s, p, margin = ws.packed_model, ws.packed_scratch, ws.packed_pools, margin_table(cell)
    home = _strided(cell.home)
    examples = {
        packed.status_entry: (home, m, s, margin),
        packed.report_entry: (home, m, s, MODE_MINIMUM, margin),
        packed.segment_entry: (home, home, m, s, p, 1, margin),
    }
    fast = {kernel: packed.Direct(kernel, *example) for kernel, example in examples.items()}
    assert all(d.direct for d in fast.values())  # the fast path is the one in use here
    monkeypatch.setattr(packed, "entry_point", lambda kernel, example: None)  # numba without entry points
    slow = {kernel: packed.Direct(kernel, *example) for kernel, example in examples.items()}
    assert all(not d.direct and d.call is kernel for kernel, d in slow.items())
    # an entry point that answers otherwise than the dispatcher on the probe is refused
    monkeypatch.setattr(packed, "entry_point", lambda kernel, example: lambda *args: (0.0, 0))
    assert not packed.Direct(packed.status_entry, *examples[packed.status_entry]).direct
    for qa, qb in zip(states[:150], states[150:300]):
        qa, qb = _strided(qa), _strided(qb)
        for kernel, args in (
            (packed.status_entry, (qa, m, s, margin)),
            (packed.report_entry, (qa, m, s, MODE_MINIMUM, margin)),
            (packed.segment_entry, (qa, qb, m, s, p, 64, margin)),
        ):
            assert packed._same(fast[kernel].call(*args), slow[kernel].call(*args)), kernel
