"""`beatguard bench detector`: the pinocchio + coal peer and the scaling tables (figures, not speed)."""

import importlib.util
import json
import subprocess
import sys

import numpy as np
import pytest
from beatguard import check, load_cell

pytestmark = pytest.mark.integration  # runs `beatguard bench detector` in subprocesses

HAVE_PIN = importlib.util.find_spec("pinocchio") is not None and importlib.util.find_spec("coal") is not None
BENCH = "from beatguard.service.cli import main; sys.exit(main(['bench', 'detector', '--json', '--seconds', '0.01']))"


def bench_json(tmp_path, hide: str = "") -> dict:
    proc = subprocess.run(
        [sys.executable, "-c", f"import sys; {hide}{BENCH}"], capture_output=True, text=True, timeout=600, cwd=tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def check_scaling_tables(figures: dict, with_pin: bool) -> None:
    rows = figures["scaling_pairs"]
    assert [row["cell"] for row in rows] == ["sr5a", "dual-ur5", "quad-ur5"]
    assert [row["robots"] for row in rows] == [1, 2, 4] and rows[-1]["loads"] == 4
    pairs = [row["pairs"] for row in rows]
    assert pairs == sorted(set(pairs)) and pairs[1] == len(load_cell("dual-ur5").arrays.pairs)
    for row in rows:
        assert row["check_us"] > 0 and row["check_valid_us"] > 0 and row["us_per_pair"] > 0
        assert (row["pinocchio_coal_us"] > 0) if with_pin else row["pinocchio_coal_us"] is None
    samples = figures["scaling_samples"]
    durations = [row["duration_s"] for row in samples]
    assert durations[0] == 1.0 and durations[-1] == 60.0 and durations == sorted(set(durations))
    for row in samples:
        assert row["approved"], row
        assert row["samples"] == round(row["duration_s"] / row["beat_s"]) + 1
        assert row["approve_ms"] > 0 and row["us_per_sample"] > 0


@pytest.mark.skipif(not HAVE_PIN, reason="pinocchio (pin) is not installed")
def test_bench_detector_measures_pinocchio_on_the_same_run(tmp_path):
    figures = bench_json(tmp_path)
    assert figures["pinocchio_skipped"] is None and figures["peer_skipped"] is None
    assert figures["pinocchio_coal_us"] > 0
    peer_us = figures["pinocchio_coal_us"]
    assert figures["ratio_check_vs_pinocchio"] == pytest.approx(peer_us / figures["single_state_us"], rel=1e-2)
    assert figures["ratio_status_vs_pinocchio"] == pytest.approx(peer_us / figures["single_status_us"], rel=1e-2)
    # The built-in UR5's cylinders: coal's GJK (the peer) converges on them to ~1e-8 m only
    # (beatguard's to 1e-12, tests/test_convex.py); closed-form pairs agree to 1e-15.
    assert 0 <= figures["pinocchio_max_abs_diff_m"] < 1e-7
    check_scaling_tables(figures, with_pin=True)


def test_bench_detector_without_pinocchio_names_the_extra(tmp_path):
    figures = bench_json(tmp_path, hide="sys.modules['pinocchio'] = None; ")  # importing pinocchio then fails
    assert "pinocchio is not installed" in figures["pinocchio_skipped"] and ".[bench]" in figures["pinocchio_skipped"]
    for key in ("pinocchio_coal_us", "ratio_check_vs_pinocchio", "ratio_status_vs_pinocchio", "pinocchio_max_abs_diff_m"):
        assert figures[key] is None
    assert figures["single_state_us"] > 0 and figures["single_status_us"] > 0
    check_scaling_tables(figures, with_pin=False)


@pytest.mark.skipif(not HAVE_PIN, reason="pinocchio (pin) is not installed")
@pytest.mark.parametrize("cell_id", ["sr5a", "sr10c", "dual-ur5", "zu3-g10", "quad-ur5.toml"])
def test_pinocchio_rebuild_reproduces_the_cell(cell_id):
    """Every pair's distance of the rebuilt cell equals beatguard's on valid states."""
    from beatguard.bench.detector import _scaling_cell
    from beatguard.bench.pinocchio_peer import build

    cell = _scaling_cell(cell_id)
    peer = build(cell)
    assert peer.model.nq == cell.n_joints and len(peer.geom_model.collisionPairs) == len(cell.arrays.pairs)
    rng = np.random.default_rng(5)
    compared = 0
    for q in rng.uniform(cell.lower, cell.upper, size=(400, cell.n_joints)):
        verdict = check(cell, q, explain=True)
        theirs = peer.distances(q)
        ours = np.array([p.distance for p in verdict.pairs])
        # Where beatguard sees a collision, coal sees one too (their penetration depths may differ).
        assert (theirs[ours <= 0] < 1e-9).all()
        if verdict.valid:
            assert np.max(np.abs(ours - theirs)) < 1e-9
            compared += 1
    assert compared >= (2 if cell.id == "quad-ur5" else 10)
