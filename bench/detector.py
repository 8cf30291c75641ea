"""`beatguard bench detector`: speed of the detector, and of coal (the peer) on the same states.

Figures (JSON keys):
- `single_state_us`: median wall time of one `beatguard.check(cell, q)` call from Python
  (full verdict: exact minimum distance, closest pair, collisions), random states.
- `single_state_valid_us`: the same on valid states only (every pair cleared, no collision list).
- `single_status_us`: median of `beatguard.state_status` (verdict only, the planner's path).
- `batch_verdicts_per_s`: `check_batch` in VERDICT mode on random states (all cores);
  `batch_verdicts_valid_per_s` the same on valid states only (every pair must be cleared).
- `batch_full_per_s`: `check_batch` in MINIMUM mode (exact minimum distance per state).
- `coal_states_per_s`: the exact minimum distance per state with coal, every matrix pair
  called from Python (`coal.distance`), shapes placed by beatguard's kinematics (not timed
  for coal's benefit: its transforms are set per state inside the timed loop, as a user would).
- `ratio_vs_coal`: `batch_full_per_s / coal_states_per_s`; `ratio_single_vs_coal`: the
  single-thread, one-call-per-state ratio (`1e6 / single_state_us / coal_states_per_s`).
- `peer`: "coal"; `peer_skipped`: null, or why the peer was not measured (coal is the `bench`
  extra; without it the coal figures are null and beatguard's own figures are reported).
"""

from __future__ import annotations

import json
import os
import platform
import time

import numpy as np
from beatguard import BadInput, CheckMode, check, check_batch, load_cell, state_status, workspace_for, world_shapes
from beatguard.progress import Progress


def random_states(cell, n: int, seed: int = 7) -> np.ndarray:
    """Uniform random states inside the joint ranges (rad / m)."""
    rng = np.random.default_rng(seed)
    return rng.uniform(cell.lower, cell.upper, size=(n, cell.n_joints))


def _rate(fn, n_items: int, seconds: float) -> float:
    """Items per second of `fn()` (which handles n_items), best of repeated runs within `seconds`."""
    fn()  # warm up (compilation, caches)
    best = 0.0
    deadline = time.perf_counter() + seconds
    while True:
        t0 = time.perf_counter()
        fn()
        dt = time.perf_counter() - t0
        best = max(best, n_items / dt)
        if time.perf_counter() > deadline:
            return best


def _median_call_us(fn, states: np.ndarray, seconds: float) -> float:
    """Median wall time (us) of `fn(state)` over the states, for about `seconds`.

    The timings go into a preallocated array: a growing Python list of them would be walked by
    every full garbage collection and bill the function for the benchmark's own bookkeeping."""
    for q in states[:200]:
        fn(q)
    samples = np.empty(len(states), dtype=np.int64)
    deadline = time.perf_counter() + seconds
    k = 0
    while k < len(states) and (time.perf_counter() < deadline or k < 1000):
        q = states[k]
        t0 = time.perf_counter_ns()
        fn(q)
        samples[k] = time.perf_counter_ns() - t0
        k += 1
    return float(np.median(samples[:k])) / 1e3


def _coal_min_distance(cell, states: np.ndarray, seconds: float) -> tuple[float, float]:
    """States/s of an exact per-state minimum with coal, pair by pair; also the largest
    disagreement with beatguard's minimum on those states (m)."""
    import coal

    pairs = cell.arrays.pairs

    def geometry(shape):
        if shape.kind == "capsule":
            length = float(np.linalg.norm(np.subtract(shape.b, shape.a)))
            if length < 1e-12:
                return coal.Sphere(shape.radius)
            return coal.Capsule(shape.radius, length)
        if shape.kind == "sphere":
            return coal.Sphere(shape.radius)
        if shape.kind == "box":
            return coal.Box(*(2.0 * np.asarray(shape.half_extents)))
        return coal.Halfspace(np.asarray(shape.normal), float(np.dot(shape.normal, shape.point)))

    def transform(shape):
        if shape.kind == "capsule":
            a, b = np.asarray(shape.a), np.asarray(shape.b)
            axis = b - a
            length = np.linalg.norm(axis)
            rot = np.eye(3)
            if length > 1e-12:
                z = axis / length
                x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
                x /= np.linalg.norm(x)
                rot = np.column_stack([x, np.cross(z, x), z])
            return coal.Transform3s(rot, 0.5 * (a + b))
        if shape.kind == "sphere":
            return coal.Transform3s(np.eye(3), np.asarray(shape.center))
        if shape.kind == "box":
            return coal.Transform3s(np.asarray(shape.axes).T, np.asarray(shape.center))
        return coal.Transform3s()

    placed = [world_shapes(cell, q) for q in states]
    geoms = [[geometry(s) for s in shapes] for shapes in placed]
    request = coal.DistanceRequest()
    ours = check_batch(cell, states, mode=CheckMode.MINIMUM).distance

    def run() -> float:
        worst = 0.0
        for k, shapes in enumerate(placed):
            tfs = [transform(s) for s in shapes]
            best = np.inf
            for i, j in pairs:
                result = coal.DistanceResult()
                d = coal.distance(geoms[k][i], tfs[i], geoms[k][j], tfs[j], request, result)
                best = min(best, d)
            worst = max(worst, abs(best - ours[k]) if best > 0 else 0.0)
        return worst

    t0 = time.perf_counter()
    worst = run()
    rounds = 1
    while time.perf_counter() - t0 < seconds:
        run()
        rounds += 1
    dt = (time.perf_counter() - t0) / rounds
    return len(states) / dt, worst


PEER_MISSING = "coal is not installed (the bench extra: pip install -e '.[bench]' from a checkout)"


def peer_missing() -> str | None:
    """Why the peer cannot be measured here, or None when coal imports."""
    try:
        import coal  # noqa: F401
    except ImportError:
        return PEER_MISSING
    return None


def measure(cell_id: str = "dual-ur5", seconds: float = 1.0, show_progress: bool = False, peer: bool = True) -> dict:
    """All detector figures for one cell; coal's too unless `peer` is False."""
    cell = load_cell(cell_id)
    states = random_states(cell, 200_000)
    batch = check_batch(cell, states)
    valid_states = states[batch.valid]
    if len(valid_states) < 1000:
        raise BadInput(f"cell {cell_id!r}: too few valid random states to benchmark", field="cell")
    ws = workspace_for(cell)
    figures = {}
    phases = {
        "single": lambda: _median_call_us(lambda q: check(cell, q, workspace=ws), states, seconds),
        "single_valid": lambda: _median_call_us(lambda q: check(cell, q, workspace=ws), valid_states, seconds),
        "status": lambda: _median_call_us(lambda q: state_status(cell, q, ws), states, seconds),
        "verdicts": lambda: _rate(lambda: check_batch(cell, states), len(states), seconds),
        "verdicts_valid": lambda: _rate(lambda: check_batch(cell, valid_states), len(valid_states), seconds),
        "full": lambda: _rate(lambda: check_batch(cell, states, mode=CheckMode.MINIMUM), len(states), seconds),
    }
    if peer:
        phases["coal"] = lambda: _coal_min_distance(cell, states[:300], seconds)
    with Progress(len(phases), "bench detector", enabled=show_progress) as bar:
        for name, run in phases.items():
            figures[name] = run()
            bar.advance()
    single, single_valid, status = figures["single"], figures["single_valid"], figures["status"]
    verdicts, verdicts_valid, full = figures["verdicts"], figures["verdicts_valid"], figures["full"]
    coal_rate, coal_diff = figures.get("coal", (None, None))
    return {
        "cell": cell_id,
        "pairs": int(len(cell.arrays.pairs)),
        "loads": [f"{ld.robot}/{ld.name}" for ld in cell.loads],
        "valid_fraction": float(batch.valid.mean()),
        "single_state_us": round(single, 3),
        "single_state_valid_us": round(single_valid, 3),
        "single_status_us": round(status, 3),
        "batch_verdicts_per_s": round(verdicts),
        "batch_verdicts_valid_per_s": round(verdicts_valid),
        "batch_full_per_s": round(full),
        "coal_states_per_s": None if coal_rate is None else round(coal_rate, 1),
        "ratio_vs_coal": None if coal_rate is None else round(full / coal_rate, 1),
        "ratio_single_vs_coal": None if coal_rate is None else round(1e6 / single / coal_rate, 1),
        "coal_max_abs_diff_m": coal_diff,
        "peer": "coal",
        "peer_skipped": None if peer else PEER_MISSING,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
    }


def main(json_out: bool = False, cell_id: str = "dual-ur5", seconds: float = 1.0) -> int:
    skipped = peer_missing()
    figures = measure(cell_id, seconds, show_progress=not json_out, peer=skipped is None)
    if json_out:
        print(json.dumps(figures))
        return 0
    print(f"detector benchmark, cell {figures['cell']} ({figures['pairs']} pairs, loads {', '.join(figures['loads'])}),"
          f" {figures['cores']} cores; random states, {figures['valid_fraction']:.0%} valid")  # fmt: skip
    print(f"  one state, check():          {figures['single_state_us']:>12.2f} us median")
    print(f"  one valid state, check():    {figures['single_state_valid_us']:>12.2f} us median")
    print(f"  one state, state_status():   {figures['single_status_us']:>12.2f} us median")
    print(f"  batch verdicts:              {figures['batch_verdicts_per_s']:>12,} states/s")
    print(f"  batch verdicts, valid only:  {figures['batch_verdicts_valid_per_s']:>12,} states/s")
    print(f"  batch exact minimum:         {figures['batch_full_per_s']:>12,} states/s")
    if skipped:
        print(f"  coal, pair by pair:          skipped: {skipped}")
        return 0
    print(f"  coal, pair by pair:          {figures['coal_states_per_s']:>12,.0f} states/s")
    print(f"  ratio vs coal:               {figures['ratio_vs_coal']:>12.1f} x (batch), "
          f"{figures['ratio_single_vs_coal']:.1f} x (one call per state)")  # fmt: skip
    return 0
