"""Plans never delay checks: planning slots, `busy` beyond them, deadlines from the arrival.

Real zenoh sessions on loopback (ports from the operating system, multicast scouting off), in-process servers
with real OMPL; every server is stopped in a `finally`, every wait has a deadline. No latency
figures are asserted (the machine is shared): the tests assert orderings (a check answered
while the plans still run, `busy` while they run) and that planning threads end.
"""

from __future__ import annotations

import json
import os
import threading
import time
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from beatguard import load_cell
from beatguard.planning import Cancel, Deadline, PlanStatus, PlanStopped, plan
from beatguard.service.client import Client, RemoteError
from beatguard.service.harness import answers_info, loopback, wait_until
from beatguard.service.server import INLINE_PAYLOAD, PLAN_GRACE, Server, ServiceConfig, plan_capacity

pytestmark = pytest.mark.integration  # real zenoh services on loopback

CELL = "dual-ur5"

PROBLEMS = json.loads((resources.files("beatguard.bench") / "problems.json").read_text())["cells"][CELL]
EASY = PROBLEMS[1]  # solved in ~10 ms
DETOUR = next(p for p in PROBLEMS if p["detour"])
LONG = {"start": DETOUR["start"], "goal": DETOUR["goal"], "planner": "RRTstar"}  # RRTstar uses its whole limit


def thread_cpu_s(thread: threading.Thread) -> float:
    """CPU time (user + system, s) one thread of this process has used."""
    fields = Path(f"/proc/self/task/{thread.native_id}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def started(config: ServiceConfig) -> Server:
    srv = Server(config)
    srv.start()
    return srv


def answers(c: Client) -> bool:
    return answers_info(c, CELL)


class PlanCall:
    """One plan request on its own thread and client session: `outcome` is the reply or the RemoteError."""

    def __init__(self, endpoint: str, body: dict) -> None:
        self.outcome: dict | RemoteError | None = None
        self.client = Client(endpoint, timeout=60.0)
        self.thread = threading.Thread(target=self._run, args=(body,), daemon=True)
        self.thread.start()

    def _run(self, body: dict) -> None:
        try:
            self.outcome = self.client.request(CELL, "plan", body, timeout=60.0)
        except RemoteError as exc:
            self.outcome = exc

    def join(self, timeout: float) -> None:
        self.thread.join(timeout)
        assert not self.thread.is_alive(), "a plan was not answered"
        self.client.close()


def test_default_capacity_is_half_the_cores():
    cores = len(os.sched_getaffinity(0))
    assert plan_capacity() == max(1, cores // 2)
    assert ServiceConfig().plan_workers == plan_capacity()


def test_plans_beyond_capacity_are_busy_at_once_and_checks_answer_while_plans_run(cell):
    capacity = loopback()
    srv = started(ServiceConfig(cells=[CELL], listen=[capacity], workers=2, plan_workers=2, instance_id="capacity"))
    calls: list[PlanCall] = []
    try:
        with Client(capacity, timeout=30.0) as c:
            wait_until(lambda: answers(c), 10.0, "the server")
            calls = [PlanCall(capacity, {**LONG, "time_limit": 4.0, "seed": k + 1}) for k in range(2)]
            wait_until(lambda: srv.plans_active == 2, 20.0, "both plans to run")

            # one plan more: `busy`, with a hint no later than the running plans' deadlines
            with pytest.raises(RemoteError) as refused:
                c.plan(CELL, EASY["start"], EASY["goal"], seed=1, time_limit=1.0)
            assert refused.value.code == "busy", refused.value
            hint = refused.value.retry_after_s
            assert isinstance(hint, float) and 0 < hint <= 4.0 + PLAN_GRACE, hint

            # a check of many states (queued for a worker, not answered inline) while both plans run
            states = np.random.default_rng(3).uniform(cell.lower * 0.5, cell.upper * 0.5, (50, cell.n_joints))
            body = {"states": states.tolist()}
            assert len(json.dumps(body)) > INLINE_PAYLOAD
            reply = c.request(CELL, "check", body)
            assert [r["valid"] for r in reply["results"]] == list(map(bool, _local_valid(cell, states)))
            assert all(call.thread.is_alive() and call.outcome is None for call in calls), (
                "a plan finished before the busy reply and the check: the test proves nothing"
            )
            assert srv.plans_active == 2
        for call in calls:
            call.join(30.0)
        for call in calls:
            assert isinstance(call.outcome, dict), call.outcome
            assert call.outcome["status"] in ("approved", "no_path"), call.outcome["status"]
        wait_until(lambda: srv.plans_active == 0 and srv.plans_admitted == 0, 5.0, "the planning threads to be idle")
        # the slots are free again: a plan is admitted and answered
        with Client(capacity, timeout=30.0) as c:
            assert c.plan(CELL, EASY["start"], EASY["goal"], seed=1, time_limit=1.0)["status"] == "approved"
    finally:
        for call in calls:
            call.thread.join(30.0)
            call.client.close()
        srv.stop()


def _local_valid(cell, states):
    from beatguard import check_batch

    return check_batch(cell, states).valid


def test_plan_past_its_deadline_is_timeout_and_its_thread_stops():
    # No grace: a plan whose search uses its whole time limit (RRTstar) has no time left for
    # its approval, so its deadline passes before the answer is complete.
    deadline_endpoint = loopback()
    srv = started(
        ServiceConfig(cells=[CELL], listen=[deadline_endpoint], workers=1, plan_workers=1, plan_grace=0.0, instance_id="deadline")
    )
    try:
        with Client(deadline_endpoint, timeout=30.0) as c:
            wait_until(lambda: answers(c), 10.0, "the server")
            with pytest.raises(RemoteError) as late:
                c.request(CELL, "plan", {**LONG, "time_limit": 1.0, "seed": 2})
            assert late.value.code == "timeout", late.value  # never a verdict, never an approval
            assert "time limit of 1 s" in late.value.message
            wait_until(lambda: srv.plans_active == 0 and srv.plans_admitted == 0, 5.0, "the plan thread to stop")
            # nothing of the plan goes on: its thread burns no CPU time once it has answered
            (planner,) = srv._plan_threads
            cpu0 = thread_cpu_s(planner)
            time.sleep(0.5)
            assert thread_cpu_s(planner) - cpu0 < 0.1
            # its slot is free: a plan that finishes within its time limit is answered
            reply = c.plan(CELL, EASY["start"], EASY["goal"], seed=1, time_limit=2.0)
            assert reply["status"] == "approved" and reply["approval_id"]
    finally:
        srv.stop()


def test_sequential_plans_never_find_their_own_slot_taken():
    """The slot is given back before the reply goes out: a client that sends its next plan
    when the last is answered is never `busy`, even with one slot."""
    sequential = loopback()
    srv = started(ServiceConfig(cells=[CELL], listen=[sequential], workers=1, plan_workers=1, instance_id="sequential"))
    try:
        with Client(sequential, timeout=30.0) as c:
            wait_until(lambda: answers(c), 10.0, "the server")
            for seed in range(1, 9):
                assert c.plan(CELL, EASY["start"], EASY["goal"], seed=seed)["status"] == "approved"
            # a bad plan request is answered and frees its slot too
            for _ in range(3):
                with pytest.raises(RemoteError) as bad:
                    c.request(CELL, "plan", {"start": EASY["start"]})
                assert bad.value.code == "bad_request" and bad.value.field == "goal"
            assert c.plan(CELL, EASY["start"], EASY["goal"], seed=9)["status"] == "approved"
        assert srv.plans_admitted == 0
    finally:
        srv.stop()


# --------------------------------------------------------------------------- planning.Deadline


@pytest.fixture(scope="module")
def cell():
    return load_cell(CELL)


def test_search_stops_at_a_deadline_counted_from_an_earlier_arrival(cell):
    """A request that arrived 4.5 s ago with 5 s to plan gets what is left, not 5 s more."""
    limit = 5.0
    deadline = Deadline.after(time.monotonic() - 4.5, limit, 2.0)
    t0 = time.monotonic()
    result = plan(cell, DETOUR["start"], DETOUR["goal"], planner="RRTstar", time_limit=limit, seed=3, deadline=deadline)
    elapsed = time.monotonic() - t0
    assert result.status in (PlanStatus.APPROVED, PlanStatus.NO_PATH)
    assert elapsed < 0.5 * limit, f"the search ran {elapsed:.2f} s of a deadline 0.5 s away"


def test_a_deadline_already_passed_or_a_cancellation_is_no_result(cell):
    with pytest.raises(PlanStopped) as passed:
        plan(cell, EASY["start"], EASY["goal"], seed=1, deadline=Deadline.after(time.monotonic() - 3.0, 1.0, 1.0))
    assert not passed.value.cancelled and "deadline passed" in str(passed.value)

    cancel = Cancel()
    timer = threading.Timer(0.3, cancel.set)
    timer.start()
    try:
        with pytest.raises(PlanStopped) as stopped:
            plan(
                cell,
                DETOUR["start"],
                DETOUR["goal"],
                planner="RRTstar",
                time_limit=30.0,
                seed=3,
                deadline=Deadline.after(time.monotonic(), 30.0, 1.0, cancel),
            )
    finally:
        timer.cancel()
    assert stopped.value.cancelled


@pytest.mark.parametrize("planner", ["PRMstar", "RRTstar"])
def test_the_search_of_any_planner_stops_at_the_deadline_or_a_cancellation(cell, planner):
    """PRM and PRM* search on threads of their own: their termination condition must not need
    Python (a Python one deadlocked PRM). Both optimizing planners use their whole time limit."""
    result = plan(
        cell,
        EASY["start"],
        EASY["goal"],
        planner=planner,
        time_limit=0.5,
        seed=1,
        deadline=Deadline.after(time.monotonic(), 0.5, 5.0),
    )
    assert result.status in (PlanStatus.APPROVED, PlanStatus.NO_PATH)
    cancel = Cancel()
    timer = threading.Timer(0.3, cancel.set)
    timer.start()
    try:
        with pytest.raises(PlanStopped) as stopped:
            plan(
                cell,
                DETOUR["start"],
                DETOUR["goal"],
                planner=planner,
                time_limit=30.0,
                seed=3,
                deadline=Deadline.after(time.monotonic(), 30.0, 1.0, cancel),
            )
    finally:
        timer.cancel()
    assert stopped.value.cancelled
