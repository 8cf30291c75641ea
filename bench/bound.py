"""`beatguard bench bound`: the motion certificate's chain-aware bound against the plain one, on
the confirmed `bench plan` suites, same run, the two interleaved problem by problem.

The plain bound of a pair is the sum of both shapes' sweeps (`reach[a] + reach[b]`); the
chain-aware one (`CellArrays.pair_sweep`) leaves out the joints upstream of both shapes of a
same-robot pair. Per cell and bound (JSON keys): `approved` of `problems`, the median and p95
of the total plan time (plan + simplify + time + approve, ms) over the approved ones,
`checks_median` (configurations checked per plan) and `motions_unproven` (motions the
planner's validator refused with no contact found, summed over the suite).
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
from beatguard import load_cell
from beatguard.bench.plan import SUITE
from beatguard.compilation import frozen
from beatguard.planning import plan
from beatguard.progress import Progress

CELLS = ("dual-ur5", "sr5a")


def plain_bound(cell):
    """The cell with every pair's sweep the sum of both shapes' sweeps (the plain bound)."""
    a = cell.arrays
    return replace(cell, arrays=replace(a, pair_sweep=frozen(a.reach[a.pairs[:, 0]] + a.reach[a.pairs[:, 1]], np.float64)))


def measure(cells=CELLS, time_limit: float = 2.0, show_progress: bool = False) -> list[dict]:
    suite = json.loads(SUITE.read_text())["cells"]
    rows = []
    for cell_id in cells:
        cell = load_cell(cell_id)
        bounds = {"plain": plain_bound(cell), "chain-aware": cell}
        runs = {label: [] for label in bounds}
        with Progress(len(suite[cell_id]), f"{cell_id} problems", enabled=show_progress) as bar:
            for k, problem in enumerate(suite[cell_id]):
                for label, c in bounds.items():
                    runs[label].append(plan(c, problem["start"], problem["goal"], seed=k + 1, time_limit=time_limit))
                bar.advance()
        for label, results in runs.items():
            ok = [r for r in results if r.status.value == "approved"]
            total = np.array([r.timing_ms["total"] for r in ok])
            rows.append(
                {
                    "cell": cell_id,
                    "bound": label,
                    "problems": len(results),
                    "approved": len(ok),
                    "total_ms_median": round(float(np.median(total)), 2) if ok else None,
                    "total_ms_p95": round(float(np.percentile(total, 95)), 2) if ok else None,
                    "checks_median": int(np.median([r.checks for r in ok])) if ok else None,
                    "motions_unproven": sum(r.motions_unproven for r in results),
                }
            )
    return rows


def main(json_out: bool = False, time_limit: float = 2.0) -> int:
    rows = measure(time_limit=time_limit, show_progress=not json_out)
    if json_out:
        print(json.dumps({"time_limit_s": time_limit, "rows": rows}))
        return 0
    print("certificate bound, confirmed plan suites (same run, interleaved):")
    for r in rows:
        print(
            f"  {r['cell']:<9} {r['bound']:<12} approved {r['approved']}/{r['problems']}, total median "
            f"{r['total_ms_median']} ms, p95 {r['total_ms_p95']} ms, {r['checks_median']} checks per plan, "
            f"{r['motions_unproven']} motions unproven"
        )
    return 0
