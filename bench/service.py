"""`beatguard bench service`: the zenoh service on loopback, against a raw zenoh echo.

Everything runs on this machine: the benchmark spawns `python -m beatguard.service.cli serve` processes
(dual-ur5 only, loopback ports from the operating system, or `--port` and the two after it;
multicast scouting off), talks to
them with `beatguard.service.client.Client` sessions in client mode, and stops them at the end.

Figures (JSON keys):
- `check_p50_ms`, `check_p99_ms`: round trip of one `check` (one state, a mix of valid and
  colliding states), one client, sequential, after a warm-up.
- `checks_per_s_8_clients`: sustained `check` replies per second with 8 threads, each with
  its own client session, requests back to back for a fixed duration.
- `raw_zenoh_p50_ms`, `raw_zenoh_p99_ms`, `raw_zenoh_per_s_8_clients`: the same client
  patterns against a trivial echo queryable in its own process (the transport's floor);
  `check_vs_raw_p50_ratio` = `check_p50_ms / raw_zenoh_p50_ms`.
- `plan_per_s_1_instance`, `plan_per_s_2_instances`: `plan` replies per second with
  4 concurrent clients (`Client(balance=True)`: round-robin over the instances found through
  their liveliness tokens, per-instance keys) on the seeded dual-UR5 problems of
  `bench/problems.json`, with one server process, then two (the second joins the first as a
  peer); `scale_ratio` = 2 instances / 1. With 2 cores, 2 instances can at most double.
- `plan_server_cores_*`: CPU time of the server processes per wall second during those runs.
  An instance runs at most P plans at once (`server.plan_capacity()`, half the cores: 1 on
  2 cores) and answers `busy` beyond; the clients wait as the reply says (at most 50 ms) and
  retry. The `*_1_worker` figures repeat the measurement with P = 1 set explicitly (the
  default on 2 cores; on more cores it shows one planning thread per process).
- `plan_approved_fraction`: approved replies among them (the rest `no_path` / `rejected`).
- `load_average_before`: the 1-minute load average when the run began (other work on the
  machine skews every figure).

The plan load (`plan_load_*`; `beatguard bench service --plan-load` runs only it), against one
`beatguard serve` with its defaults (P = `server.plan_capacity()` plans at once): PLAN_LOAD_PLANS
(20) RRTstar plans (time limit PLAN_LOAD_TIME_LIMIT, 2 s; the suite's problems, seeds 1...) sent
at once, each from its own client session, while one more session sends a `check` of
PLAN_LOAD_STATES (50) states (above the inline size: queued for a worker) every
PLAN_LOAD_PERIOD (50 ms) on a fixed schedule (each from a pool thread, so a slow reply does not
delay the next request), from 0.3 s before the plans until the last plan is answered.
- `plan_load_check_p50_ms`, `_p95_ms`, `_p99_ms`, `_max_ms`, `plan_load_checks`: round trips of
  those checks (every one must be a reply; an error is listed in `errors`).
- `plan_load_answers`: the plans' answers by status (`approved`, `no_path`, `rejected`, or the
  error code: `busy`, `timeout`, ...); `plan_load_busy_retry_after_s`: the least and largest
  retry hint of the `busy` answers.
- `plan_load_worst_answer_over_limit_s`: the latest answer, from its plan's sending, minus the
  time limit (the target: at most 2 s).
- `plan_load_idle_after_s`: from the last plan answer (the checks stop then) to the start of the
  first PLAN_LOAD_IDLE_WINDOW (0.2 s) in which the server process used less than
  PLAN_LOAD_IDLE_CORES (5 %) of a core: nothing planning any more.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
from beatguard.service.codes import ErrorCode
from beatguard.service.harness import ChildProcess, ServerProcess, answers_info, free_ports, loopback

CELL = "dual-ur5"
HOST = "tcp/127.0.0.1"
SUITE = Path(__file__).with_name("problems.json")
READY_DEADLINE = 120.0  # s: the first start of a process may compile the kernels
CHECKS_SEQUENTIAL = 2000
WARMUP = 300
CHECK_SECONDS = 3.0
PLAN_SECONDS = 6.0
PLAN_CLIENTS = 4
PLAN_TIME_LIMIT = 2.0
PLAN_LOAD_PLANS = 20
PLAN_LOAD_PLANNER = "RRTstar"
PLAN_LOAD_TIME_LIMIT = 2.0
PLAN_LOAD_STATES = 50
PLAN_LOAD_PERIOD = 0.05  # s between two checks
PLAN_LOAD_LEAD = 0.3  # s of checks before the plans are sent
PLAN_LOAD_IDLE_WINDOW = 0.2  # s
PLAN_LOAD_IDLE_CORES = 0.05  # share of one core below which the server counts as idle
PLAN_LOAD_IDLE_DEADLINE = 20.0  # s after the last answer: stop looking


def _serve(port: int, instance: str, connect: int | None = None, plan_workers: int | None = None) -> ServerProcess:
    """`beatguard serve` for the cell; with `plan_workers`, the same server with that many
    planning threads (not a `serve` option: started through `python -m beatguard.bench.service serve`)."""
    if plan_workers is None:
        extra = ("--connect", loopback(connect)) if connect is not None else ()
        return ServerProcess(port, cell=CELL, instance=instance, extra=extra)
    argv = [sys.executable, "-m", "beatguard.bench.service", "serve", str(port), instance, str(plan_workers), str(connect or 0)]
    return ServerProcess(port, cell=CELL, instance=instance, argv=argv)


def serve_main(port: int, instance: str, plan_workers: int, connect: int) -> int:
    from beatguard.service.server import ServiceConfig, serve

    config = ServiceConfig(
        cells=[CELL],
        listen=[loopback(port)],
        connect=[loopback(connect)] if connect else [],
        plan_workers=plan_workers,
        instance_id=instance,
    )
    code = serve(config)
    sys.stdout.flush()
    os._exit(code)  # as `beatguard serve` does after OMPL was used (no binding-leak noise at exit)


def _info_answers(c) -> bool:
    return answers_info(c, CELL)


# ------------------------------------------------------------------ the raw zenoh echo peer

ECHO_KEY = "bench/echo"


def echo_main(port: int) -> int:
    """A trivial echo queryable (callback, replies with the payload) until SIGTERM/SIGINT."""
    import zenoh
    from beatguard.service.server import zenoh_config

    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())

    def on_query(query) -> None:
        with query:
            payload = query.payload
            query.reply(query.key_expr, payload.to_bytes() if payload is not None else b"", encoding="application/json")

    with zenoh.open(zenoh_config("peer", [loopback(port)], [])) as session:
        queryable = session.declare_queryable(ECHO_KEY, on_query)
        while not stop.wait(0.5):
            pass
        queryable.undeclare()
    return 0


def _echo_round_trip(c, body: dict) -> dict:
    """The same work a Client.request does (encode, get, decode), on the echo key."""
    replies = list(c.session.get(ECHO_KEY, payload=json.dumps(body), encoding="application/json", timeout=c.timeout))
    if not replies or replies[0].ok is None:
        raise RuntimeError("echo: no reply")
    return json.loads(replies[0].ok.payload.to_bytes())


# ------------------------------------------------------------------ measurements


def _states() -> tuple[list[list[float]], float]:
    """64 states, 3 in 4 valid (the suite's starts and goals), the rest random collisions."""
    from beatguard import check_batch, load_cell

    cell = load_cell(CELL)
    problems = json.loads(SUITE.read_text())["cells"][CELL]
    valid = [p["start"] for p in problems] + [p["goal"] for p in problems]
    rng = np.random.default_rng(11)
    random = rng.uniform(cell.lower * 0.5, cell.upper * 0.5, size=(200, cell.n_joints))
    colliding = random[~check_batch(cell, random).valid][:16].tolist()
    states = valid[:48] + colliding
    order = rng.permutation(len(states))
    states = [states[k] for k in order]
    return states, float(check_batch(cell, np.array(states)).valid.mean())


def _latency(call, states, n: int) -> tuple[float, float]:
    for k in range(WARMUP):
        call(states[k % len(states)])
    samples = np.empty(n)
    for k in range(n):
        q = states[k % len(states)]
        t0 = time.perf_counter()
        call(q)
        samples[k] = time.perf_counter() - t0
    return float(np.percentile(samples, 50) * 1e3), float(np.percentile(samples, 99) * 1e3)


def _throughput(make_client, call, work, clients: int, seconds: float) -> tuple[float, int, list]:
    """Replies per second over `clients` threads, each with its own client from `make_client()`,
    calling `call(client, work[k])` back to back until `seconds` have passed."""
    counts = [0] * clients
    errors: list = []
    finished = [0.0] * clients
    sessions = [make_client() for _ in range(clients)]
    barrier = threading.Barrier(clients + 1)
    start_box: list[float] = []

    def worker(i: int) -> None:
        c = sessions[i]
        k = i
        try:
            call(c, work[k % len(work)])  # warm this session's routes
            barrier.wait(30.0)
            end = start_box[0] + seconds
            while time.perf_counter() < end:
                call(c, work[k % len(work)])
                counts[i] += 1
                k += clients
        except Exception as exc:
            errors.append(repr(exc))
        finally:
            finished[i] = time.perf_counter()

    threads = [threading.Thread(target=worker, args=(i,), daemon=True) for i in range(clients)]
    try:
        for t in threads:
            t.start()
        start_box.append(time.perf_counter() + 0.05)
        barrier.wait(60.0)
        while time.perf_counter() < start_box[0]:
            time.sleep(0.005)
        for t in threads:
            t.join(seconds + 120.0)
    finally:
        for c in sessions:
            c.close()
    elapsed = max(finished) - start_box[0]
    return sum(counts) / elapsed if elapsed > 0 else 0.0, sum(counts), errors


def _plan_work() -> list[dict]:
    problems = json.loads(SUITE.read_text())["cells"][CELL]
    return [
        {"start": p["start"], "goal": p["goal"], "seed": k + 1, "time_limit": PLAN_TIME_LIMIT} for k, p in enumerate(problems)
    ]


def _plan_rate(endpoint: str, instances: int, work: list[dict], servers: list[ChildProcess]) -> tuple[float, float, float, list]:
    from beatguard.service.client import Client, RemoteError

    statuses: list[str] = []
    lock = threading.Lock()

    def make() -> Client:
        c = Client(endpoint, timeout=30.0, balance=True)
        found = c.instances()
        if len(found) != instances:
            c.close()
            raise RuntimeError(f"expected {instances} instances, found {found}")
        return c

    def call(c: Client, body: dict) -> None:
        # An instance runs `plan_workers` plans at once and answers `busy` beyond: wait as it
        # says, at most 50 ms (a fast plan frees its slot well before its deadline), and retry.
        while True:
            try:
                reply = c.request(CELL, "plan", body, timeout=PLAN_TIME_LIMIT + 30.0)
                break
            except RemoteError as exc:
                if exc.code != ErrorCode.BUSY:
                    raise
                time.sleep(min(exc.retry_after_s or 0.05, 0.05))
        with lock:
            statuses.append(reply["status"])

    cpu0, t0 = sum(p.cpu_s() for p in servers), time.perf_counter()
    rate, _, errors = _throughput(make, call, work, PLAN_CLIENTS, PLAN_SECONDS)
    cores = (sum(p.cpu_s() for p in servers) - cpu0) / (time.perf_counter() - t0)
    approved = statuses.count("approved") / len(statuses) if statuses else 0.0
    return rate, approved, cores, errors


def _plan_scaling(
    port: int, port_b: int, plan_workers: int | None, procs: list[ChildProcess], work: list[dict], first=None
) -> dict:
    """Plans per second with one instance, then two (the second joins the first as a peer)."""
    from beatguard.service.client import Client

    a = first
    if a is None:
        a = _serve(port, f"bench-a{plan_workers}", plan_workers=plan_workers)
        procs.append(a)
        a.wait_ready(loopback(port), _info_answers)
    rate1, approved1, cores1, errors = _plan_rate(loopback(port), 1, work, [a])
    b = _serve(port_b, f"bench-b{plan_workers or ''}", connect=port, plan_workers=plan_workers)
    procs.append(b)
    b.wait_ready(loopback(port_b), _info_answers)
    with Client(loopback(port), timeout=10.0) as c:
        end = time.monotonic() + 10.0
        while len(c.instances()) < 2 and time.monotonic() < end:
            time.sleep(0.02)
    rate2, approved2, cores2, errs = _plan_rate(loopback(port), 2, work, [a, b])
    for p in (b, a):
        p.stop()
        if p in procs:
            procs.remove(p)
    return {
        "rate1": rate1,
        "rate2": rate2,
        "cores1": cores1,
        "cores2": cores2,
        "approved": min(approved1, approved2),
        "errors": errors + errs,
    }


def _percentile_ms(samples: list[float], q: float) -> float | None:
    return round(float(np.percentile(samples, q)) * 1e3, 2) if samples else None


def plan_load(endpoint: str, server: ChildProcess, states: list[list[float]]) -> dict:
    """The plan load of the module docstring against the server at `endpoint` (`server`: its
    process, for the CPU figures). Returns the `plan_load_*` figures and `errors`."""
    from concurrent.futures import ThreadPoolExecutor

    from beatguard.service.client import Client, RemoteError

    problems = json.loads(SUITE.read_text())["cells"][CELL]
    bodies = [
        {
            "start": problems[k % len(problems)]["start"],
            "goal": problems[k % len(problems)]["goal"],
            "planner": PLAN_LOAD_PLANNER,
            "time_limit": PLAN_LOAD_TIME_LIMIT,
            "seed": k + 1,
        }
        for k in range(PLAN_LOAD_PLANS)
    ]
    check_body = {"states": [states[k % len(states)] for k in range(PLAN_LOAD_STATES)], "units": "rad"}
    errors: list[str] = []
    lock = threading.Lock()
    latencies: list[float] = []
    answers: list[tuple[str, float, float | None]] = []  # (status or error code, answered - sent, retry hint)
    last_answer = [0.0]
    clients = [Client(endpoint, timeout=PLAN_LOAD_TIME_LIMIT + 30.0) for _ in range(PLAN_LOAD_PLANS)]
    checker = Client(endpoint, timeout=30.0)
    try:
        for c in clients[:1] + [checker]:
            c.request(CELL, "check", check_body)  # warm the routes
        for c in clients:
            c.info(CELL)
        stop_checks = threading.Event()

        def one_check() -> None:
            t0 = time.perf_counter()
            try:
                reply = checker.request(CELL, "check", check_body)
                assert len(reply["results"]) == PLAN_LOAD_STATES
                with lock:
                    latencies.append(time.perf_counter() - t0)
            except Exception as exc:
                with lock:
                    errors.append(f"plan load check: {exc!r}")

        def schedule_checks(pool: ThreadPoolExecutor) -> None:
            start = time.perf_counter()
            k = 0
            while not stop_checks.is_set():
                pool.submit(one_check)
                k += 1
                stop_checks.wait(max(0.0, start + k * PLAN_LOAD_PERIOD - time.perf_counter()))

        barrier = threading.Barrier(PLAN_LOAD_PLANS + 1)

        def one_plan(k: int) -> None:
            barrier.wait(30.0)
            t0 = time.perf_counter()
            try:
                status, hint = clients[k].request(CELL, "plan", bodies[k])["status"], None
            except RemoteError as exc:
                status, hint = exc.code, exc.retry_after_s
            done = time.perf_counter()
            with lock:
                answers.append((status, done - t0, hint))
                last_answer[0] = max(last_answer[0], done)

        with ThreadPoolExecutor(8) as pool:
            scheduler = threading.Thread(target=schedule_checks, args=(pool,), daemon=True)
            planners = [threading.Thread(target=one_plan, args=(k,), daemon=True) for k in range(PLAN_LOAD_PLANS)]
            scheduler.start()
            for t in planners:
                t.start()
            time.sleep(PLAN_LOAD_LEAD)
            barrier.wait(30.0)
            for t in planners:
                t.join(PLAN_LOAD_TIME_LIMIT + 60.0)
            stop_checks.set()
            scheduler.join(10.0)
        # the server's CPU from the last answer on, in windows: the first quiet one is idle
        idle_after = None
        cpu_prev, t_prev = server.cpu_s(), time.perf_counter()
        while time.perf_counter() - last_answer[0] < PLAN_LOAD_IDLE_DEADLINE:
            time.sleep(PLAN_LOAD_IDLE_WINDOW)
            cpu, now = server.cpu_s(), time.perf_counter()
            if (cpu - cpu_prev) / (now - t_prev) < PLAN_LOAD_IDLE_CORES:
                idle_after = max(0.0, t_prev - last_answer[0])
                break
            cpu_prev, t_prev = cpu, now
    finally:
        for c in clients + [checker]:
            c.close()
    by_status: dict[str, int] = {}
    for status, _, _ in answers:
        by_status[status] = by_status.get(status, 0) + 1
    hints = [h for status, _, h in answers if status == ErrorCode.BUSY and h is not None]
    if len(answers) != PLAN_LOAD_PLANS:
        errors.append(f"plan load: {len(answers)} of {PLAN_LOAD_PLANS} plans answered")
    return {
        "plan_load_plans": PLAN_LOAD_PLANS,
        "plan_load_planner": PLAN_LOAD_PLANNER,
        "plan_load_time_limit_s": PLAN_LOAD_TIME_LIMIT,
        "plan_load_checks": len(latencies),
        "plan_load_check_states": PLAN_LOAD_STATES,
        "plan_load_check_period_s": PLAN_LOAD_PERIOD,
        "plan_load_check_p50_ms": _percentile_ms(latencies, 50),
        "plan_load_check_p95_ms": _percentile_ms(latencies, 95),
        "plan_load_check_p99_ms": _percentile_ms(latencies, 99),
        "plan_load_check_max_ms": _percentile_ms(latencies, 100),
        "plan_load_answers": dict(sorted(by_status.items())),
        "plan_load_busy_retry_after_s": [min(hints), max(hints)] if hints else None,
        "plan_load_worst_answer_over_limit_s": round(max(dt for _, dt, _ in answers) - PLAN_LOAD_TIME_LIMIT, 3)
        if answers
        else None,
        "plan_load_idle_after_s": None if idle_after is None else round(idle_after, 2),
        "errors": errors,
    }


def _plan_load_line(r: dict) -> str:
    return (
        f"plan load: {r['plan_load_plans']} {r['plan_load_planner']} plans ({r['plan_load_time_limit_s']:g} s) with "
        f"{r['plan_load_check_states']}-state checks every {r['plan_load_check_period_s'] * 1e3:g} ms: check p50 "
        f"{r['plan_load_check_p50_ms']} ms, p95 {r['plan_load_check_p95_ms']} ms, p99 {r['plan_load_check_p99_ms']} ms "
        f"(max {r['plan_load_check_max_ms']} ms, {r['plan_load_checks']} checks); plans {r['plan_load_answers']}, "
        f"latest answer time limit + {r['plan_load_worst_answer_over_limit_s']} s; idle "
        f"{r['plan_load_idle_after_s']} s after the last answer"
    )


def run_plan_load(port: int | None = None, progress=print, plan_workers: int | None = None) -> dict:
    """Only the plan load, against a `beatguard serve` of its own (with `plan_workers`: that P)."""
    states, _ = _states()
    report: dict = {"cell": CELL, "cpus": os.cpu_count(), "load_average_before": round(os.getloadavg()[0], 2)}
    port = free_ports(1)[0] if port is None else port
    server = _serve(port, "bench-load", plan_workers=plan_workers)
    try:
        server.wait_ready(loopback(port), _info_answers)
        report.update(plan_load(loopback(port), server, states))
    finally:
        server.stop()
    report["plan_workers"] = plan_workers or "default"
    progress(_plan_load_line(report))
    return report


def run(port: int | None = None, progress=print) -> dict:
    from beatguard.service.client import Client

    states, valid_fraction = _states()
    report: dict = {
        "cell": CELL,
        "cpus": os.cpu_count(),
        "load_average_before": round(os.getloadavg()[0], 2),
        "valid_fraction_of_states": round(valid_fraction, 3),
    }
    errors: list = []
    procs: list[ChildProcess] = []
    port, echo_port, port_b = free_ports(3) if port is None else (port, port + 1, port + 2)
    try:
        # --- the raw zenoh floor: an echo peer in its own process
        echo = ChildProcess([sys.executable, "-m", "beatguard.bench.service", "echo", str(echo_port)], "echo")
        procs.append(echo)
        echo.wait_ready(loopback(echo_port), lambda c: _echo_probe(c))
        body_of = lambda q: {"q": q, "units": "rad", "explain": False}  # noqa: E731 - the body Client.check sends
        with Client(loopback(echo_port), timeout=10.0) as c:
            p50, p99 = _latency(lambda q: _echo_round_trip(c, body_of(q)), states, CHECKS_SEQUENTIAL)
        report["raw_zenoh_p50_ms"], report["raw_zenoh_p99_ms"] = round(p50, 3), round(p99, 3)
        rate, _, errs = _throughput(
            lambda: Client(loopback(echo_port), timeout=10.0),
            lambda c, q: _echo_round_trip(c, body_of(q)),
            states,
            8,
            CHECK_SECONDS,
        )
        report["raw_zenoh_per_s_8_clients"] = round(rate)
        errors += errs
        echo.stop()
        progress(
            f"raw zenoh echo: p50 {report['raw_zenoh_p50_ms']} ms, p99 {report['raw_zenoh_p99_ms']} ms, "
            f"{report['raw_zenoh_per_s_8_clients']}/s with 8 clients"
        )

        # --- checks against one server
        a = _serve(port, "bench-a")
        procs.append(a)
        a.wait_ready(loopback(port), _info_answers)
        with Client(loopback(port), timeout=10.0) as c:
            p50, p99 = _latency(lambda q: c.check(CELL, q), states, CHECKS_SEQUENTIAL)
        report["check_p50_ms"], report["check_p99_ms"] = round(p50, 3), round(p99, 3)
        rate, _, errs = _throughput(
            lambda: Client(loopback(port), timeout=10.0), lambda c, q: c.check(CELL, q), states, 8, CHECK_SECONDS
        )
        report["checks_per_s_8_clients"] = round(rate)
        errors += errs
        report["check_vs_raw_p50_ratio"] = round(report["check_p50_ms"] / report["raw_zenoh_p50_ms"], 2)
        progress(
            f"check: p50 {report['check_p50_ms']} ms, p99 {report['check_p99_ms']} ms, "
            f"{report['checks_per_s_8_clients']}/s with 8 clients"
        )

        # --- checks alongside a burst of plans beyond the instance's capacity
        load = plan_load(loopback(port), a, states)
        errors += load.pop("errors")
        report.update(load)
        progress(_plan_load_line(report))

        # --- plans: one instance, then two; with the default P planning threads per instance,
        # then with 1 (which shows the scaling over processes on a 2-core machine)
        work = _plan_work()
        default = _plan_scaling(port, port_b, None, procs, work, first=a)
        single = _plan_scaling(port, port_b, 1, procs, work)
        for key, r in (("", default), ("_1_worker", single)):
            report[f"plan_per_s_1_instance{key}"] = round(r["rate1"], 2)
            report[f"plan_per_s_2_instances{key}"] = round(r["rate2"], 2)
            report[f"scale_ratio{key}"] = round(r["rate2"] / r["rate1"], 2) if r["rate1"] > 0 else None
            report[f"plan_server_cores_1_instance{key}"] = round(r["cores1"], 2)
            report[f"plan_server_cores_2_instances{key}"] = round(r["cores2"], 2)
            errors += r["errors"]
            progress(
                f"plan{key.replace('_', ' ')}: {r['rate1']:.1f}/s with 1 instance ({r['cores1']:.2f} cores), "
                f"{r['rate2']:.1f}/s with 2 ({r['cores2']:.2f} cores): x{report[f'scale_ratio{key}']}"
            )
        report["plan_approved_fraction"] = round(min(default["approved"], single["approved"]), 3)
        report["plan_clients"] = PLAN_CLIENTS
        report["plan_time_limit_s"] = PLAN_TIME_LIMIT
    finally:
        for p in reversed(procs):
            p.stop()
    report["errors"] = errors[:10]
    return report


def _echo_probe(c) -> bool:
    try:
        return _echo_round_trip(c, {"ping": 1}) == {"ping": 1}
    except RuntimeError:
        return False


def main(json_out: bool = False, port: int | None = None, plan_load_only: bool = False) -> int:
    progress = (lambda *_: None) if json_out else print
    if plan_load_only:
        report = run_plan_load(port, progress)
        if json_out:
            print(json.dumps(report))
        elif report["errors"]:
            print("errors:", *report["errors"][:10], sep="\n  ")
        return 0 if not report["errors"] else 3
    report = run(port, progress)
    if json_out:
        print(json.dumps(report))
    else:
        print(
            f"service/raw p50 ratio {report['check_vs_raw_p50_ratio']}; "
            f"plans {report['plan_per_s_1_instance']}/s -> {report['plan_per_s_2_instances']}/s "
            f"(x{report['scale_ratio']}), approved {report['plan_approved_fraction']:.0%}"
        )
        if report["errors"]:
            print("errors:", *report["errors"], sep="\n  ")
    return 0 if not report["errors"] else 3


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "echo":
        sys.exit(echo_main(int(sys.argv[2])))
    if len(sys.argv) == 6 and sys.argv[1] == "serve":
        serve_main(int(sys.argv[2]), sys.argv[3], int(sys.argv[4]), int(sys.argv[5]))
    sys.exit(main(json_out="--json" in sys.argv, plan_load_only="--plan-load" in sys.argv))
