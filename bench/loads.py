"""`beatguard bench loads`: requests that carry loads, the paper's motivating case (a line
controller sends the load it carries with every call), against plain requests, same run.

Figures (JSON keys; times are medians of one request through `handle`, the function behind
both the CLI and the service, in microseconds):
- `plain_check_us`: a check request without loads.
- `new_loads_check_us`: a check request whose loads differ from every earlier request's
  (each compiles its load rows); `new_loads_ratio` = new_loads_check_us / plain_check_us.
- `repeated_loads_check_us`: a check request whose loads came before (the digest cache);
  `repeated_loads_ratio` likewise.
- `with_loads_us`, `with_obstacles_us`: in the Python API, `check(cell.with_loads(parse_loads(L,
  cell)), q)` with the cell's two loads, the box's size new on every call, against
  `check(cell.with_obstacles(O), q)` with the cell's two obstacles (dicts of `[[obstacles]]`
  entries), the column's pose new on every call (each compiles its rows on the cell's cached
  skeleton); `obstacles_vs_loads_ratio` = with_obstacles_us / with_loads_us;
  `with_new_obstacles_us`: the same with both obstacles' poses new on every call (no row
  reused), `new_obstacles_vs_loads_ratio` = with_new_obstacles_us / with_loads_us.
- `memory_growth_mb`: growth of the process's resident set over `requests` check requests,
  every one with new loads, after a warm-up of 2,000 (Linux /proc; null elsewhere).
- with `served` (`--served`), `served_memory_growth_mb`: the same through a `beatguard serve`
  process on loopback (its resident set, after a warm-up of 5,000), from 8 client threads;
  `served_requests_per_s` their rate.
"""

from __future__ import annotations

import gc
import json
import threading
import time
from pathlib import Path

import numpy as np
from beatguard import check, load_cell, parse_loads
from beatguard.progress import Progress
from beatguard.service.handlers import handle

CELL = "dual-ur5"


def loads_request(n_joints: int, k: int) -> dict:
    """A check request at home whose two loads (a box on the right arm, a ball on the left)
    differ from every other k's by tenths of a nanometre."""
    return {
        "q": [0.0] * n_joints,
        "loads": [
            {"name": "box", "robot": "right", "shape": "box", "size": [0.2 + 1e-10 * k, 0.15, 0.1], "xyz": [0, 0, 0.07]},
            {"name": "ball", "robot": "left", "shape": "sphere", "radius": 0.05 + 1e-10 * k, "xyz": [0, 0, 0.06]},
        ],
    }


def obstacles_of(k: int, both: bool = False) -> list[dict]:
    """dual-ur5's two obstacles, the column (with `both`, the base too) moved by k tenths of a
    nanometre along x (a new pose for every k)."""
    return [
        {"name": "base", "shape": "box", "xyz": [1e-10 * k if both else 0.0, 0.0, 0.0], "size": [0.16, 0.34, 0.16]},
        {"name": "column", "shape": "box", "xyz": [-0.15 + 1e-10 * k, 0.0, -0.54], "size": [0.12, 0.14, 0.92]},
    ]


def _api_medians_us(cell, timed: int) -> dict[str, float]:
    """Median time (us) of a check of a cell whose loads, or whose obstacles, are new on every
    call, through the Python API; the two interleaved so that they share the noise."""
    q = cell.home
    loads = [loads_request(cell.n_joints, 3_000_000 + k)["loads"] for k in range(timed + 8)]
    obstacles = [obstacles_of(3_000_000 + k) for k in range(timed + 8)]
    fresh = [obstacles_of(5_000_000 + k, both=True) for k in range(timed + 8)]
    for k in range(8):  # the skeletons and their matrix patterns cached
        check(cell.with_loads(parse_loads(loads[k], cell)), q)
        check(cell.with_obstacles(obstacles[k]), q)
        check(cell.with_obstacles(fresh[k]), q)
    samples = {"loads": np.empty(timed), "obstacles": np.empty(timed), "new_obstacles": np.empty(timed)}
    for k in range(timed):
        t0 = time.perf_counter()
        check(cell.with_loads(parse_loads(loads[8 + k], cell)), q)
        t1 = time.perf_counter()
        check(cell.with_obstacles(obstacles[8 + k]), q)
        t2 = time.perf_counter()
        check(cell.with_obstacles(fresh[8 + k]), q)
        t3 = time.perf_counter()
        samples["loads"][k], samples["obstacles"][k], samples["new_obstacles"][k] = t1 - t0, t2 - t1, t3 - t2
    return {name: float(np.median(s) * 1e6) for name, s in samples.items()}


def _rss_mb() -> float | None:
    return _rss_mb_of("self")


def _medians_us(requests: dict[str, list[dict]], cell) -> dict[str, float]:
    """Median time of each kind of request, the kinds interleaved so that they share the noise."""
    names = list(requests)
    n = min(len(r) for r in requests.values())
    samples = {name: np.empty(n) for name in names}
    for k in range(n):
        for name in names:
            t0 = time.perf_counter()
            handle(cell, "check", requests[name][k])
            samples[name][k] = time.perf_counter() - t0
    return {name: float(np.median(s) * 1e6) for name, s in samples.items()}


def measure(requests: int = 100_000, show_progress: bool = False) -> dict:
    cell = load_cell(CELL)
    n = cell.n_joints
    warm = [loads_request(n, k) for k in range(8)]
    for body in warm * 3:
        handle(cell, "check", body)  # kernels loaded, skeleton and digest cache filled
    timed = 5_000
    times = _medians_us(
        {
            "plain": [{"q": [0.0] * n}] * timed,
            "new": [loads_request(n, 10_000 + k) for k in range(timed)],
            "repeated": [warm[k % len(warm)] for k in range(timed)],
        },
        cell,
    )
    api = _api_medians_us(cell, timed)
    for k in range(2_000):
        handle(cell, "check", loads_request(n, 1_000_000 + k))
    gc.collect()
    before = _rss_mb()
    with Progress(requests, "requests with new loads", enabled=show_progress) as bar:
        for k in range(requests):
            reply, _ = handle(cell, "check", loads_request(n, 2_000_000 + k))
            if k % 1000 == 999:
                bar.advance(1000)
    gc.collect()
    after = _rss_mb()
    return {
        "cell": CELL,
        "plain_check_us": round(times["plain"], 2),
        "new_loads_check_us": round(times["new"], 2),
        "repeated_loads_check_us": round(times["repeated"], 2),
        "new_loads_ratio": round(times["new"] / times["plain"], 2),
        "repeated_loads_ratio": round(times["repeated"] / times["plain"], 2),
        "with_loads_us": round(api["loads"], 2),
        "with_obstacles_us": round(api["obstacles"], 2),
        "obstacles_vs_loads_ratio": round(api["obstacles"] / api["loads"], 2),
        "with_new_obstacles_us": round(api["new_obstacles"], 2),
        "new_obstacles_vs_loads_ratio": round(api["new_obstacles"] / api["loads"], 2),
        "requests": requests,
        "memory_growth_mb": None if before is None else round(after - before, 2),
        "last_reply_valid": reply["valid"],
    }


def measure_served(requests: int, port: int | None = None, threads: int = 8) -> dict:
    """`served_*` figures: a `beatguard serve` child on 127.0.0.1:`port` (one from the operating
    system when None), always stopped."""
    from beatguard.bench.service import _info_answers, _serve
    from beatguard.service.client import Client
    from beatguard.service.harness import free_port, loopback

    port = free_port() if port is None else port
    server = _serve(port, "bench-loads")
    try:
        server.wait_ready(loopback(port), _info_answers)
        n = load_cell(CELL).n_joints
        invalid = []

        def run(first: int, stop: int) -> None:
            with Client(loopback(port), timeout=20.0) as c:
                for k in range(first, stop, threads):
                    if c.request(CELL, "check", loads_request(n, k))["valid"] is not True:
                        invalid.append(k)

        def burst(first: int, count: int) -> float:
            workers = [threading.Thread(target=run, args=(first + i, first + count)) for i in range(threads)]
            start = time.perf_counter()
            for w in workers:
                w.start()
            for w in workers:
                w.join()
            return time.perf_counter() - start

        burst(0, 5_000)
        before = _rss_mb_of(server.proc.pid)
        seconds = burst(5_000, requests)
        after = _rss_mb_of(server.proc.pid)
    finally:
        server.stop()
    return {
        "served_requests": requests,
        "served_memory_growth_mb": None if before is None else round(after - before, 2),
        "served_requests_per_s": round(requests / seconds),
        "served_all_valid": not invalid,
    }


def _rss_mb_of(pid: int | str) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


def main(json_out: bool = False, requests: int = 100_000, served: bool = False, port: int | None = None) -> int:
    figures = measure(requests, show_progress=not json_out)
    if served:
        figures.update(measure_served(requests, port))
    if json_out:
        print(json.dumps(figures))
        return 0
    print(f"loads benchmark, cell {figures['cell']}: one check request through the handlers, medians")
    print(f"  plain check:                {figures['plain_check_us']:>9.1f} us")
    print(f"  check with new loads:       {figures['new_loads_check_us']:>9.1f} us ({figures['new_loads_ratio']:.1f} x)")
    print(
        f"  check with repeated loads:  {figures['repeated_loads_check_us']:>9.1f} us ({figures['repeated_loads_ratio']:.1f} x)"
    )
    print("  in the Python API, a check of the cell with, new on every call:")
    print(f"    its loads (with_loads):       {figures['with_loads_us']:>9.1f} us")
    print(
        f"    its obstacles (with_obstacles): {figures['with_obstacles_us']:>7.1f} us "
        f"({figures['obstacles_vs_loads_ratio']:.2f} x the loads)"
    )
    print(
        f"    all its obstacles new:          {figures['with_new_obstacles_us']:>7.1f} us "
        f"({figures['new_obstacles_vs_loads_ratio']:.2f} x the loads)"
    )
    growth = figures["memory_growth_mb"]
    print(f"  memory over {figures['requests']:,} requests with new loads: " + ("n/a" if growth is None else f"{growth:+.1f} MB"))
    if served:
        growth = figures["served_memory_growth_mb"]
        print(
            f"  served, memory over {figures['served_requests']:,} requests with new loads: "
            + ("n/a" if growth is None else f"{growth:+.1f} MB")
            + f" ({figures['served_requests_per_s']:,} requests/s)"
        )
    return 0
