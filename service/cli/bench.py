"""`beatguard bench`: the benchmarks (bench extra for the peers)."""

from __future__ import annotations

import math

from beatguard import BadInput

from .common import Backend


def cmd_bench(args, backend: Backend) -> int:
    for flag, value in (("--seconds", args.seconds), ("--time-limit", args.time_limit)):
        if not (math.isfinite(value) and value > 0):
            raise BadInput(f"{flag}: expected a positive number of seconds, got {value}", field=flag.lstrip("-"))
    if args.what == "detector":
        from beatguard.bench.detector import main as bench_main

        return bench_main(json_out=args.json, cell_id=args.cell or "dual-ur5", seconds=args.seconds, unions=args.unions)
    if args.what == "plan":
        from beatguard.bench.plan import main as bench_main

        return bench_main(
            json_out=args.json,
            time_limit=args.time_limit,
            regenerate=args.regenerate,
            cell_id=args.cell,
            untuned=args.untuned,
            untuned_seed=args.untuned_seed,
            untuned_spread=args.untuned_spread,
            ompl_log=args.ompl_log,
            retry_time_limit=args.retry_time_limit,
            detours=args.detours,
        )
    if args.what == "bound":
        from beatguard.bench.bound import main as bench_main

        return bench_main(json_out=args.json, time_limit=args.time_limit)
    if args.what == "startup":
        from beatguard.bench.startup import main as bench_main

        if args.rounds < 1:
            raise BadInput(f"--rounds: expected at least 1, got {args.rounds}", field="rounds")
        return bench_main(json_out=args.json, rounds=args.rounds)
    if args.what == "loads":
        from beatguard.bench.loads import main as bench_main

        if args.requests < 1:
            raise BadInput(f"--requests: expected at least 1, got {args.requests}", field="requests")
        if args.served and args.port is not None and not 1024 <= args.port <= 65535:
            raise BadInput(f"--port: expected a port in [1024, 65535], got {args.port}", field="port")
        return bench_main(json_out=args.json, requests=args.requests, served=args.served, port=args.port)
    if args.what == "scenes":
        from beatguard.bench.scenes import main as bench_main

        argv = [
            "--robots",
            args.robots,
            "--scenes",
            str(args.scenes),
            "--states",
            str(args.states),
            "--plans",
            str(args.plans),
            "--seed",
            str(args.seed),
            "--margin",
            str(args.margin),
            "--time-limit",
            str(args.time_limit),
            "--mount",
            str(args.mount),
            "--table-top",
            str(args.table_top),
        ]
        return bench_main(argv + (["--json"] if args.json else []))
    if args.what == "service":
        from beatguard.bench.service import main as bench_main

        if args.port is not None and not 1024 <= args.port <= 65533:
            raise BadInput(f"--port: expected a port in [1024, 65533], got {args.port}", field="port")
        return bench_main(json_out=args.json, port=args.port, plan_load_only=args.plan_load)
    raise BadInput(f"unknown benchmark {args.what!r}", field="bench")
