"""OMPL calls validators from several threads (PRM plans with threads): the answers and the
counts must be those of a serial run. The kernels release the GIL, so the threads really
run at once."""

import threading

import numpy as np
from beatguard import load_cell
from beatguard.planning import setup_ompl

THREADS = 8
MOTIONS = 200


def _motions(cell, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random motions near home: a mix of clear, colliding and subdivided ones."""
    rng = np.random.default_rng(seed)
    lo = np.maximum(cell.lower, cell.home - 1.5)
    hi = np.minimum(cell.upper, cell.home + 1.5)
    out = []
    for _ in range(MOTIONS):
        a = rng.uniform(lo, hi)
        b = np.clip(a + rng.uniform(-0.6, 0.6, cell.n_joints), lo, hi)
        out.append((a, b))
    return out


def _states(space, motions):
    pairs = []
    for a, b in motions:
        s1, s2 = space.allocState(), space.allocState()
        for i in range(len(a)):
            s1[i] = float(a[i])
            s2[i] = float(b[i])
        pairs.append((s1, s2))
    return pairs


def _run_threads(target, n: int) -> None:
    start = threading.Barrier(n)
    errors = []

    def run(k):
        try:
            start.wait()
            target(k)
        except BaseException as e:  # reported below: an exception in a thread must fail the test
            errors.append(e)

    threads = [threading.Thread(target=run, args=(k,)) for k in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors


def test_motion_validator_from_many_threads_gives_the_serial_answers():
    cell = load_cell("dual-ur5")
    work = [_motions(cell, seed) for seed in range(THREADS)]

    serial = setup_ompl(cell)
    serial.motion.motions = serial.motion.configurations = 0
    expected = [[serial.motion.checkMotion(s1, s2) for s1, s2 in _states(serial.space, motions)] for motions in work]
    assert {v for answers in expected for v in answers} == {True, False}  # the motions exercise both answers

    wired = setup_ompl(cell)
    validator = wired.motion
    states = [_states(wired.space, motions) for motions in work]
    validator.motions = validator.configurations = 0
    got = [None] * THREADS

    def work_of(k):
        got[k] = [validator.checkMotion(s1, s2) for s1, s2 in states[k]]

    _run_threads(work_of, THREADS)
    assert got == expected
    assert validator.motions == THREADS * MOTIONS
    assert validator.configurations == serial.motion.configurations


def test_validity_checker_counts_every_check_from_many_threads():
    cell = load_cell("dual-ur5")
    wired = setup_ompl(cell)
    rng = np.random.default_rng(3)
    states = _states(wired.space, [(q, q) for q in rng.uniform(cell.lower, cell.upper, size=(MOTIONS, cell.n_joints))])
    expected = [wired.checker.isValid(s) for s, _ in states]
    wired.checker.checks = 0
    got = [None] * THREADS

    def work_of(k):
        got[k] = [wired.checker.isValid(s) for s, _ in states]

    _run_threads(work_of, THREADS)
    assert all(answers == expected for answers in got)
    assert wired.checker.checks == THREADS * MOTIONS
