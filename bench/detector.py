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
- `pinocchio_coal_us`: median wall time of one `pin.computeDistances(model, data, geom_model,
  geom_data, q)` call from Python (C++: pinocchio's kinematics, then coal on every pair) on the
  cell rebuilt in pinocchio (`bench/pinocchio_peer.py`), on the same random states as
  `single_state_us`, in the same run. `ratio_check_vs_pinocchio` = `pinocchio_coal_us /
  single_state_us`, `ratio_status_vs_pinocchio` = `pinocchio_coal_us / single_status_us` (above
  1: beatguard is faster). `pinocchio_max_abs_diff_m`: the largest |beatguard pair distance -
  pinocchio/coal pair distance| over every pair of valid states where both report separation
  (coal's GJK tolerance set to `pinocchio_peer.GJK_TOLERANCE`, so its box distances are exact too).
  `pinocchio_skipped`: null, or why not measured (pinocchio, `pin`, is in the `bench` extra; the
  rebuild takes DH robots only: a cell with URDF-form robots is measured without it).
- `scaling_pairs`: per-state `check()` time against the number of pairs, one row per cell
  (one arm, two arms, four arms with loads: `bench/quad-ur5.toml`): `check_us` median on
  random states, `check_valid_us` on valid ones (every pair computed), `us_per_pair`
  (`check_valid_us / pairs`), and `pinocchio_coal_us` on the same random states (null without
  pinocchio).
- `scaling_samples`: approval time against trajectory length: one straight, slow dual-ur5 motion
  between two valid near-home states (`SCALING_MOTION`), stretched to each of
  `SCALING_DURATIONS` s and approved at the cell's beat with `approve_trajectory`; per row the
  beat `samples` (duration / beat + 1), `approve_ms` (median wall time of the call), and
  `us_per_sample`; `approved` must be true (a rejection would stop early and time nothing).
"""

from __future__ import annotations

import json
import os
import platform
import time
from importlib.resources import files

import numpy as np
from beatguard import BadInput, CheckMode, check, check_batch, load_cell, state_status, workspace_for, world_shapes
from beatguard.approval import approve_trajectory
from beatguard.model import Convention
from beatguard.progress import Progress

SCALING_CELLS = ("sr5a", "dual-ur5", "quad-ur5.toml")  # built-in ids, or a file of this package
SCALING_DURATIONS = (1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 60.0)  # s
# The approval benchmark's motion on dual-ur5, rad: from home (both arms down) to a state the
# straight joint-space line to which stays valid (left arm's six joints, then the right's).
SCALING_MOTION = ("dual-ur5", (0.0,) * 12, (0.5, -0.3, 0.4, 0.3, 0.5, 0.5) * 2)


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

    from .pinocchio_peer import _geometry, _shape_pose  # one coal description of every shape kind

    pairs = cell.arrays.pairs[:, :2]

    def geometry(shape):
        return _geometry(shape, _shape_pose(shape)[1])

    def transform(shape):
        pose = _shape_pose(shape)[0]  # a plane: z along its normal, coal's half-space below its own xy plane
        return coal.Transform3s(pose[:3, :3], pose[:3, 3])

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


PINOCCHIO_MISSING = "pinocchio is not installed (pin, the bench extra: pip install -e '.[bench]' from a checkout)"
PINOCCHIO_DH_ONLY = "the pinocchio rebuild (bench/pinocchio_peer.py) takes DH joints only: this cell has URDF-form robots"


def peer_missing() -> str | None:
    """Why the coal peer cannot be measured here, or None when coal imports."""
    try:
        import coal  # noqa: F401
    except ImportError:
        return PEER_MISSING
    return None


def pinocchio_missing() -> str | None:
    """Why the pinocchio peer cannot be measured here, or None when pinocchio and coal import."""
    try:
        import coal  # noqa: F401
        import pinocchio  # noqa: F401
    except ImportError:
        return PINOCCHIO_MISSING
    return None


def _scaling_cell(cell_id: str):
    """A built-in cell by id, or a cell file shipped with this package."""
    if cell_id.endswith(".toml"):
        return load_cell(str(files("beatguard.bench").joinpath(cell_id)))
    return load_cell(cell_id)


def _pinocchio_us(peer, states: np.ndarray, seconds: float) -> float:
    """Median wall time (us) of one `pin.computeDistances` call from Python on the states."""
    import pinocchio as pin

    model, data, geom_model, geom_data = peer.model, peer.data, peer.geom_model, peer.geom_data
    return _median_call_us(lambda q: pin.computeDistances(model, data, geom_model, geom_data, q), states, seconds)


def _pinocchio_agreement(cell, peer, states: np.ndarray) -> float:
    """The largest |beatguard - pinocchio/coal| pair distance (m) on the valid ones of `states`,
    over the pairs both report separated."""
    worst = 0.0
    ws = workspace_for(cell)
    for q in states:
        verdict = check(cell, q, workspace=ws, explain=True)
        if not verdict.valid:
            continue
        ours = np.array([p.distance for p in verdict.pairs])
        theirs = peer.distances(q)
        both = (ours > 0) & (theirs > 0)
        if both.any():
            worst = max(worst, float(np.max(np.abs(ours - theirs)[both])))
    return worst


def _valid_random_states(cell, n: int = 200_000) -> tuple[np.ndarray, np.ndarray, float]:
    """`n` random states, the valid ones among them, and their fraction."""
    states = random_states(cell, n)
    valid = check_batch(cell, states).valid
    return states, states[valid], float(valid.mean())


def scaling_pairs(seconds: float, pinocchio: bool) -> list[dict]:
    """Per-state `check()` time of each of `SCALING_CELLS` against its number of pairs."""
    rows = []
    for cell_id in SCALING_CELLS:
        cell = _scaling_cell(cell_id)
        states, valid_states, fraction = _valid_random_states(cell)
        if len(valid_states) == 0:
            raise BadInput(f"cell {cell.id!r}: no valid random state to benchmark", field="cell")
        ws = workspace_for(cell)
        check_us = _median_call_us(lambda q, cell=cell, ws=ws: check(cell, q, workspace=ws), states, seconds)
        valid_us = _median_call_us(lambda q, cell=cell, ws=ws: check(cell, q, workspace=ws), valid_states, seconds)
        peer_us = None
        if pinocchio:
            from beatguard.bench.pinocchio_peer import build

            peer_us = round(_pinocchio_us(build(cell), states, seconds), 3)
        rows.append(
            {
                "cell": cell.id,
                "robots": len(cell.robots),
                "joints": cell.n_joints,
                "loads": len(cell.loads),
                "pairs": int(len(cell.arrays.pairs)),
                "valid_fraction": round(fraction, 4),
                "check_us": round(check_us, 3),
                "check_valid_us": round(valid_us, 3),
                "us_per_pair": round(valid_us / len(cell.arrays.pairs), 4),
                "pinocchio_coal_us": peer_us,
            }
        )
    return rows


def scaling_samples(seconds: float) -> list[dict]:
    """Approval time of `SCALING_MOTION` stretched to each of `SCALING_DURATIONS`."""
    cell_id, start, goal = SCALING_MOTION
    cell = load_cell(cell_id)
    q = np.array([start, goal], dtype=np.float64)
    rows = []
    for duration in SCALING_DURATIONS:
        t = np.array([0.0, duration])
        approval = approve_trajectory(cell, t, q)  # warm up
        times = []
        deadline = time.perf_counter() + seconds
        while len(times) < 3 or time.perf_counter() < deadline:
            t0 = time.perf_counter()
            approval = approve_trajectory(cell, t, q)
            times.append(time.perf_counter() - t0)
        ms = float(np.median(times)) * 1e3
        rows.append(
            {
                "cell": cell.id,
                "duration_s": duration,
                "beat_s": cell.beat,
                "samples": len(approval.t),
                "approved": approval.approved,
                "approve_ms": round(ms, 3),
                "us_per_sample": round(ms * 1e3 / len(approval.t), 3),
            }
        )
    return rows


UNION_ROBOTS = ("ur5", "panda")  # `beatguard.bench.scenes.ROBOTS`: example-robot-data's UR5 with gripper, Panda with hand


def shape_unions(seconds: float, robots=UNION_ROBOTS, progress=None) -> list[dict]:
    """One robot imported twice by `beatguard import urdf` (`bench.scenes.imported_robot`, cached):
    one covering shape per link (`--max-shapes 1`) and the default union of several; each in the
    same cell (the `table` scene of `beatguard bench scenes`, seed 1: platform, boxes, cylinders),
    `check()` and `state_status` timed on the same uniform random states, the two models
    alternated twice and the smaller median of each kept. Per robot: pairs, the most shapes of
    a link, the four medians (us) and the ratios union / single."""
    import tempfile
    from pathlib import Path

    from beatguard.bench import scenes as S

    share = S.robot_data_share()
    rows = []
    folder = Path(tempfile.mkdtemp(prefix="beatguard-bench-unions-"))
    for name in robots:
        spec = S.ROBOTS[name]
        files_ = {"single": S.imported_robot(spec, share, max_shapes=1), "union": S.imported_robot(spec, share)}
        scene = S.make_scene("table", [1, S.zlib_id(name), 1])
        cells = {
            k: S.load_scene_cell(scene, f, folder, margin=S.MARGIN, base_link_names=(), name=f"{name}-{k}")[0]
            for k, f in files_.items()
        }
        states = random_states(cells["single"], 20_000, seed=11)
        timed = {k: {"check": [], "status": []} for k in cells}
        for _ in range(2):
            for k, cell in cells.items():
                ws = workspace_for(cell)
                timed[k]["check"].append(_median_call_us(lambda q, c=cell, w=ws: check(c, q, workspace=w), states, seconds))
                timed[k]["status"].append(_median_call_us(lambda q, c=cell, w=ws: state_status(c, q, w), states, seconds))
        row = {"robot": name}
        for k, cell in cells.items():
            row[f"pairs_{k}"] = int(len(cell.arrays.pairs))
            row[f"check_us_{k}"] = round(min(timed[k]["check"]), 3)
            row[f"status_us_{k}"] = round(min(timed[k]["status"]), 3)
        row["max_shapes_per_link"] = max(len(link_shapes) for link_shapes in _shapes_by_link(cells["union"]).values())
        row["ratio_check"] = round(row["check_us_union"] / row["check_us_single"], 2)
        row["ratio_status"] = round(row["status_us_union"] / row["status_us_single"], 2)
        rows.append(row)
        if progress:
            progress(name)
    return rows


def _shapes_by_link(cell) -> dict:
    out: dict = {}
    for r in cell.robots:
        for spec in r.robot.links:
            out.setdefault((r.name, spec.name), []).append(spec)
    return out


def measure(
    cell_id: str = "dual-ur5", seconds: float = 1.0, show_progress: bool = False, peer: bool = True, pinocchio: bool = True
) -> dict:
    """All detector figures for one cell and the scaling tables; coal's pair by pair unless
    `peer` is False, pinocchio + coal's unless `pinocchio` is False."""
    cell = load_cell(cell_id)
    states, valid_states, valid_fraction = _valid_random_states(cell)
    if len(valid_states) < 1000:
        raise BadInput(f"cell {cell_id!r}: too few valid random states to benchmark", field="cell")
    ws = workspace_for(cell)
    pinocchio_skipped = None if pinocchio else PINOCCHIO_MISSING
    if pinocchio and any(r.robot.convention == Convention.URDF for r in cell.robots):
        pinocchio, pinocchio_skipped = False, PINOCCHIO_DH_ONLY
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
    if pinocchio:
        from beatguard.bench.pinocchio_peer import build

        rebuilt = build(cell)
        phases["pinocchio"] = lambda: _pinocchio_us(rebuilt, states, seconds)
        phases["pinocchio_diff"] = lambda: _pinocchio_agreement(cell, rebuilt, valid_states[:300])
    phases["scaling_pairs"] = lambda: scaling_pairs(seconds, pinocchio)
    phases["scaling_samples"] = lambda: scaling_samples(seconds)
    with Progress(len(phases), "bench detector", enabled=show_progress) as bar:
        for name, run in phases.items():
            figures[name] = run()
            bar.advance()
    single, single_valid, status = figures["single"], figures["single_valid"], figures["status"]
    verdicts, verdicts_valid, full = figures["verdicts"], figures["verdicts_valid"], figures["full"]
    coal_rate, coal_diff = figures.get("coal", (None, None))
    pin_us = figures.get("pinocchio")
    return {
        "cell": cell_id,
        "pairs": int(len(cell.arrays.pairs)),
        "loads": [f"{ld.robot}/{ld.name}" for ld in cell.loads],
        "valid_fraction": valid_fraction,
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
        "pinocchio_coal_us": None if pin_us is None else round(pin_us, 3),
        "ratio_check_vs_pinocchio": None if pin_us is None else round(pin_us / single, 2),
        "ratio_status_vs_pinocchio": None if pin_us is None else round(pin_us / status, 2),
        "pinocchio_max_abs_diff_m": figures.get("pinocchio_diff"),
        "pinocchio_skipped": pinocchio_skipped,
        "scaling_pairs": figures["scaling_pairs"],
        "scaling_samples": figures["scaling_samples"],
        "cores": os.cpu_count(),
        "python": platform.python_version(),
    }


def main(json_out: bool = False, cell_id: str = "dual-ur5", seconds: float = 1.0, unions: bool = False) -> int:
    if unions:
        return _unions_main(json_out, seconds)
    skipped, pin_skipped = peer_missing(), pinocchio_missing()
    figures = measure(cell_id, seconds, show_progress=not json_out, peer=skipped is None, pinocchio=pin_skipped is None)
    if json_out:
        print(json.dumps(figures))
        return _status(figures)
    print(
        f"detector benchmark, cell {figures['cell']} ({figures['pairs']} pairs, loads {', '.join(figures['loads'])}),"
        f" {figures['cores']} cores; random states, {figures['valid_fraction']:.0%} valid"
    )
    print(f"  one state, check():          {figures['single_state_us']:>12.2f} us median")
    print(f"  one valid state, check():    {figures['single_state_valid_us']:>12.2f} us median")
    print(f"  one state, state_status():   {figures['single_status_us']:>12.2f} us median")
    print(f"  batch verdicts:              {figures['batch_verdicts_per_s']:>12,} states/s")
    print(f"  batch verdicts, valid only:  {figures['batch_verdicts_valid_per_s']:>12,} states/s")
    print(f"  batch exact minimum:         {figures['batch_full_per_s']:>12,} states/s")
    if skipped:
        print(f"  coal, pair by pair:          skipped: {skipped}")
    else:
        print(f"  coal, pair by pair:          {figures['coal_states_per_s']:>12,.0f} states/s")
        print(
            f"  ratio vs coal:               {figures['ratio_vs_coal']:>12.1f} x (batch), "
            f"{figures['ratio_single_vs_coal']:.1f} x (one call per state)"
        )
    if figures["pinocchio_skipped"]:
        print(f"  pinocchio + coal:            skipped: {figures['pinocchio_skipped']}")
    else:
        print(f"  pinocchio + coal, one state: {figures['pinocchio_coal_us']:>12.2f} us median (computeDistances)")
        print(
            f"  ratio vs pinocchio + coal:   {figures['ratio_check_vs_pinocchio']:>12.2f} x (check), "
            f"{figures['ratio_status_vs_pinocchio']:.2f} x (state_status); pair distances agree to "
            f"{figures['pinocchio_max_abs_diff_m']:.1e} m on valid states"
        )
    print("check() per state against pairs (random states; valid: every pair computed):")
    print(
        f"  {'cell':<10} {'robots':>6} {'loads':>5} {'pairs':>5} {'check us':>9} {'valid us':>9} {'us/pair':>8}"
        f" {'pin+coal us':>11}"
    )
    for row in figures["scaling_pairs"]:
        peer_us = "-" if row["pinocchio_coal_us"] is None else f"{row['pinocchio_coal_us']:.2f}"
        print(
            f"  {row['cell']:<10} {row['robots']:>6} {row['loads']:>5} {row['pairs']:>5} {row['check_us']:>9.2f}"
            f" {row['check_valid_us']:>9.2f} {row['us_per_pair']:>8.3f} {peer_us:>11}"
        )
    print(f"approval against trajectory length ({figures['scaling_samples'][0]['cell']}, one straight slow motion):")
    print(f"  {'duration s':>10} {'samples':>8} {'approve ms':>11} {'us/sample':>10}  verdict")
    for row in figures["scaling_samples"]:
        verdict = "approved" if row["approved"] else "REJECTED"
        print(
            f"  {row['duration_s']:>10g} {row['samples']:>8} {row['approve_ms']:>11.2f} {row['us_per_sample']:>10.2f}  {verdict}"
        )
    return _status(figures)


def _unions_main(json_out: bool, seconds: float) -> int:
    """`beatguard bench detector --unions`: `shape_unions`, as JSON or a table."""
    rows = shape_unions(seconds)
    if json_out:
        print(json.dumps({"shape_unions": rows, "cores": os.cpu_count(), "python": platform.python_version()}))
        return 0
    print("one covering shape per link against the default union (example-robot-data, imported by beatguard import urdf;")
    print("the `table` scene of bench scenes, seed 1; the same uniform random states; medians, us):")
    print(
        f"  {'robot':<6} {'shapes':>6} {'pairs 1/K':>10} {'check 1':>8} {'check K':>8} {'ratio':>6} {'status 1':>9}"
        f" {'status K':>9} {'ratio':>6}"
    )
    for r in rows:
        print(
            f"  {r['robot']:<6} {r['max_shapes_per_link']:>6} {r['pairs_single']:>4}/{r['pairs_union']:<5} "
            f"{r['check_us_single']:>8.2f} {r['check_us_union']:>8.2f} {r['ratio_check']:>6.2f} "
            f"{r['status_us_single']:>9.2f} {r['status_us_union']:>9.2f} {r['ratio_status']:>6.2f}"
        )
    return 0


def _status(figures: dict) -> int:
    """0, or 1 when an approval benchmark motion was rejected (its time measures a rejection)."""
    return 0 if all(row["approved"] for row in figures["scaling_samples"]) else 1
