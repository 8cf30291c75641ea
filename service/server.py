"""`beatguard serve`: the detector, planner and approver for one or more cells, over zenoh.

Transport only: decode the request, call `handlers.handle`, encode the reply or the error.
Every query is answered exactly once, with a reply or a structured error, and nothing is
approved without a complete check (the handlers fail closed; here any failure becomes an
error reply, never an approval).

Threads: zenoh's callback answers a small `check` or `info` itself (a payload of at most
INLINE_PAYLOAD bytes: a few states, tens of microseconds of work), as a raw zenoh queryable
would, and puts every other query but a plan into a bounded queue (a full queue answers `busy`
at once); `workers` threads take queries from it. The hop to a worker thread costs more than
such a check itself (measured with `beatguard bench service`).

Plans never occupy those workers: at most `plan_workers` (P, by default half the cores this
process may run on, at least 1: `plan_capacity()`) run at once, each on its own planning
thread from its arrival to its reply. A plan that arrives while P run is answered `busy` at
once on zenoh's thread, with `retry_after_s`: the time until the earliest running plan's
deadline, by which a slot is free at the latest. A plan's deadline counts from its arrival:
OMPL's search stops at arrival + `time_limit` (its termination condition), and the whole plan
(simplification, ruckig timing, approval) must be done by `plan_grace` s later
(PLAN_GRACE), or the reply is `timeout`. The planning thread itself checks the deadline and
sends that reply, so nothing of the plan runs after it (`planning.Deadline`); `stop()` cancels
running plans the same way (`unavailable`). Nothing unfinished is ever an approval.

Keys (docs/PROTOCOL.md): `beatguard/<cell>/<op>` (shared, declared `complete` so that zenoh
routes each query to one instance, failing over when it dies) and
`beatguard/instance/<id>/<cell>/<op>` (this instance only: clients spread load over the
instances they discover through the liveliness tokens `beatguard/instance/<id>`).
Rejections and collision verdicts are published on `beatguard/<cell>/alarm`.
"""

from __future__ import annotations

import json
import logging
import os
import queue
import signal
import threading
import time
import uuid
from contextlib import contextmanager
from dataclasses import dataclass, field

import zenoh
from beatguard import BadInput, Cell, load_cell
from beatguard._core.kernel_cache import announce_compile

from .codes import ErrorCode
from .contract import DEFAULT_TIME_LIMIT, MAX_REQUEST_ID, MAX_TIME_LIMIT, plan_time_limit
from .defaults import DEFAULT_LISTEN
from .handlers import OPS, handle
from .jsontext import parse_json
from .sentcell import CellRefused, cell_for

log = logging.getLogger("beatguard.service")

JSON = "application/json"
MAX_PAYLOAD = 4 * 1024 * 1024  # bytes of one request; larger ones get `too_large`
PLAN_GRACE = 1.0  # s after a plan's time limit (from its arrival) for simplification, timing, approval
RETRY_MIN_S = 0.05  # s: the least `retry_after_s` a `busy` plan reply suggests
INLINE_PAYLOAD = 2048  # bytes: a `check` or `info` this small is answered on zenoh's callback thread
_INLINE_OPS = ("/check", "/info")


def plan_capacity() -> int:
    """P, the plans one instance runs at once by default: half the cores this process may run
    on, at least 1 (2 cores: 1), so that planning leaves the other half to the checks."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    return max(1, cores // 2)


@dataclass
class ServiceConfig:
    """How a server instance runs. `zenoh_config`: a zenoh JSON5 config file used as the base
    (TLS, access control, ...); `listen`/`connect` endpoints are added to it. `workers`: the
    threads for checks, approvals and infos; `plan_workers`: P, the plans that run at once, each
    on its own thread (one more is `busy`); `plan_grace`: s after a plan's time limit by which
    its answer must be complete (`timeout` otherwise)."""

    cells: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=lambda: [DEFAULT_LISTEN])
    connect: list[str] = field(default_factory=list)
    zenoh_config: str | None = None
    mode: str = "peer"
    workers: int = 8
    plan_workers: int = field(default_factory=plan_capacity)
    plan_grace: float = PLAN_GRACE
    queue_size: int = 256
    instance_id: str = field(default_factory=lambda: uuid.uuid4().hex[:12])


def zenoh_config(mode: str, listen: list[str], connect: list[str], base_file: str | None = None) -> zenoh.Config:
    """A zenoh config: `base_file` (JSON5) or the defaults, multicast scouting off, and the
    given endpoints (in place of the file's, when given)."""
    config = zenoh.Config.from_file(base_file) if base_file else zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    # Peers are found through the configured endpoints only: never by multicast on the plant network.
    config.insert_json5("scouting/multicast/enabled", "false")
    if listen:
        config.insert_json5("listen/endpoints", json.dumps(listen))
    if connect:
        config.insert_json5("connect/endpoints", json.dumps(connect))
    return config


class Server:
    """One service instance. `start()` opens the session and declares everything; `stop()`
    undeclares and closes it (always call it: an open session keeps the process alive)."""

    def __init__(self, config: ServiceConfig) -> None:
        if not config.cells:
            from beatguard import robots

            config.cells = robots.cell_ids()
        self.config = config
        self.cells: dict[str, Cell] = {}
        for cell_id in config.cells:
            cell = load_cell(cell_id)
            if cell.id in self.cells and self.cells[cell.id].file != cell.file:
                raise BadInput(f"two cells with the id {cell.id!r}: {self.cells[cell.id].file} and {cell.file}", field="cell")
            self.cells[cell.id] = cell
        self.session: zenoh.Session | None = None
        self._queue: queue.Queue = queue.Queue(config.queue_size)
        self._threads: list[threading.Thread] = []
        self._plan_threads: list[threading.Thread] = []
        # Admitted plans (at most plan_workers): ticket -> the deadline by which it is answered at
        # the latest (time.monotonic() s). A ticket is taken on zenoh's thread, when the plan is
        # admitted, and given back before its reply goes out.
        self._plan_queue: queue.SimpleQueue = queue.SimpleQueue()
        self._plan_ends: dict[_PlanTicket, float] = {}
        self._plan_lock = threading.Lock()
        self._plans_active = 0  # planning threads working on a plan (from taking it to its reply)
        self._cancel = None  # planning.Cancel of the running plans (made by start(): OMPL loads there)
        self._entities: list = []
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._stopping = threading.Event()
        self.served = 0
        self._served_lock = threading.Lock()  # workers and zenoh's callback thread both count

    @property
    def instance_key(self) -> str:
        return f"beatguard/instance/{self.config.instance_id}"

    @property
    def plans_admitted(self) -> int:
        """Plans admitted and not yet answered (at most `plan_workers`)."""
        with self._plan_lock:
            return len(self._plan_ends)

    @property
    def plans_active(self) -> int:
        """Planning threads working on a plan now (0 once every admitted plan has its reply)."""
        with self._plan_lock:
            return self._plans_active

    def start(self) -> None:
        from beatguard.planning import Cancel, warm_up  # here, not at import: a client does not load OMPL and ruckig

        self._cancel = Cancel()
        c = self.config
        for cell in self.cells.values():
            warm_up(cell)  # compile/load the kernels before the first request can arrive
        self.zenoh_config = zenoh_config(c.mode, c.listen, c.connect, c.zenoh_config)
        self.session = zenoh.open(self.zenoh_config)
        s = self.session
        for cell_id in self.cells:
            self._publishers[cell_id] = s.declare_publisher(f"beatguard/{cell_id}/alarm", encoding=JSON)
        for _ in range(c.workers):
            t = threading.Thread(target=self._work, name="beatguard-worker", daemon=True)
            t.start()
            self._threads.append(t)
        for k in range(max(1, c.plan_workers)):
            t = threading.Thread(target=self._plan_work, name=f"beatguard-plan-{k}", daemon=True)
            t.start()
            self._plan_threads.append(t)
        self._entities.append(s.declare_queryable("beatguard/*/*", self._enqueue, complete=True))
        self._entities.append(s.declare_queryable(f"{self.instance_key}/*/*", self._enqueue, complete=True))
        self._entities.append(s.liveliness().declare_token(self.instance_key))
        log.info("beatguard %s serving %s on %s", c.instance_id, ", ".join(self.cells), ", ".join(c.listen))

    def _enqueue(self, query: zenoh.Query) -> None:
        # zenoh's thread: never block, never raise (an exception here would be swallowed
        # and the client would get nothing).
        try:
            key = str(query.key_expr)
            if key.endswith("/plan"):
                self._admit_plan(query)
                return
            payload = query.payload
            if key.endswith(_INLINE_OPS) and (payload is None or len(payload) <= INLINE_PAYLOAD):
                self._serve(query)
                return
            self._queue.put_nowait(query)
        except queue.Full:
            _reply_error(query, ErrorCode.BUSY, "the service is at capacity; retry later")
        except Exception as exc:
            _reply_error(query, ErrorCode.INTERNAL, f"{type(exc).__name__}: {exc}")

    def _admit_plan(self, query: zenoh.Query) -> None:
        """On zenoh's thread: a planning slot for the plan, or `busy` at once (never a wait)."""
        arrival = time.monotonic()
        limit = _declared_time_limit(query.payload)
        with self._plan_lock:
            stopping = self._stopping.is_set()
            full = len(self._plan_ends) >= self.config.plan_workers
            if not (stopping or full):
                ticket = _PlanTicket(arrival)
                self._plan_ends[ticket] = arrival + limit + self.config.plan_grace
            elif full:
                retry = max(RETRY_MIN_S, min(self._plan_ends.values()) - arrival)
        if stopping:
            _reply_error(query, ErrorCode.UNAVAILABLE, "the service is shutting down")
        elif full:
            _reply_error(
                query,
                ErrorCode.BUSY,
                f"{self.config.plan_workers} plans are running, as many as this instance runs at once; retry in {retry:.2f} s",
                retry_after_s=round(retry, 3),
            )
        else:
            self._plan_queue.put((query, ticket))
            return
        query.drop()

    def _release(self, ticket: _PlanTicket | None) -> None:
        if ticket is not None:
            with self._plan_lock:
                self._plan_ends.pop(ticket, None)

    def _work(self) -> None:
        while not self._stopping.is_set():
            try:
                query = self._queue.get(timeout=0.2)
            except queue.Empty:
                continue
            self._serve(query)

    def _plan_work(self) -> None:
        while not self._stopping.is_set():
            try:
                query, ticket = self._plan_queue.get(timeout=0.2)
            except queue.Empty:
                continue
            with self._plan_lock:
                self._plans_active += 1
            try:
                self._serve(query, ticket)
            finally:
                with self._plan_lock:
                    self._plans_active -= 1

    def _serve(self, query: zenoh.Query, ticket: _PlanTicket | None = None) -> None:
        """Answer one query exactly once: its reply, or an `internal` error. A plan's `ticket`
        (its planning slot) is given back before the reply goes out."""
        try:
            self._answer(query, ticket)
        except Exception as exc:
            self._release(ticket)  # before the reply, as for every reply
            log.exception("internal error")
            _reply_error(query, ErrorCode.INTERNAL, f"{type(exc).__name__}: {exc}")
        finally:
            self._release(ticket)
            query.drop()
            with self._served_lock:
                self.served += 1

    def _answer(self, query: zenoh.Query, ticket: _PlanTicket | None = None) -> None:
        try:
            cell_id, request_id, reply, alarms = self._outcome(query, ticket)
        except _Refusal as refusal:
            self._release(ticket)
            return _reply_error(query, refusal.code, refusal.message, refusal.field, **refusal.extra)
        self._release(ticket)  # before the reply: the client's next plan must find the slot free
        query.reply(query.key_expr, _ENCODER.encode(reply), encoding=JSON)
        for alarm in alarms:
            self._alarm(cell_id, request_id, alarm)

    def _outcome(self, query: zenoh.Query, ticket: _PlanTicket | None) -> tuple[str, str, dict, list[dict]]:
        """(cell id, request id, reply, alarms) for one query, or `_Refusal` (an error reply)."""
        key = str(query.key_expr)
        parts = key.split("/")
        if parts[1] == "instance":
            parts = [parts[0]] + parts[3:]
        if len(parts) != 3:
            raise _Refusal(ErrorCode.BAD_REQUEST, f"key {key!r}: expected beatguard/<cell>/<op>", "key")
        _, cell_id, op = parts
        if op == "alarm":
            raise _Refusal(ErrorCode.BAD_REQUEST, f"{key}: alarms are publications; subscribe to them", "key")
        if op not in OPS:
            raise _Refusal(ErrorCode.BAD_REQUEST, f"unknown operation {op!r}; operations: {', '.join(OPS)}", "key")
        payload = query.payload
        raw = payload.to_bytes() if payload is not None else b""
        if len(raw) > MAX_PAYLOAD:
            raise _Refusal(ErrorCode.TOO_LARGE, f"request of {len(raw)} bytes; the limit is {MAX_PAYLOAD}", "payload")
        try:  # the CLI's strict reader (jsontext): duplicate keys, NaN, nesting too deep refused naming the field
            request = parse_json(raw, "payload") if raw.strip() else {}
        except BadInput as exc:
            raise _Refusal(ErrorCode.BAD_REQUEST, str(exc)[:500], exc.field) from None
        request_id = request.get("request_id") if isinstance(request, dict) else None
        if request_id is not None and (not isinstance(request_id, str) or len(request_id) > MAX_REQUEST_ID):
            raise _Refusal(
                ErrorCode.BAD_REQUEST, f"request_id: expected a string of at most {MAX_REQUEST_ID} characters", "request_id"
            )
        request_id = request_id or os.urandom(16).hex()
        try:
            # the served cell, or the one the request sent (sentcell); unknown_cell without either
            cell, request = cell_for(cell_id, self.cells.get(cell_id), request, tuple(self.cells))
            reply, alarms = self._plan(cell, request, ticket) if op == "plan" else handle(cell, op, request)
        except BadInput as exc:
            raise _Refusal(ErrorCode.BAD_REQUEST, str(exc), exc.field) from None
        except CellRefused as exc:  # unknown_cell, cell_mismatch (naming both digests)
            raise _Refusal(exc.code, str(exc), exc.field, **exc.extra) from None
        if cell is not self.cells.get(cell_id):
            alarms = []  # a sent cell that is not the served one: its verdicts are no alarm of the plant's cell
        return cell.id, request_id, {**reply, "request_id": request_id}, alarms

    def _plan(self, cell: Cell, request, ticket: _PlanTicket | None) -> tuple[dict, list[dict]]:
        """Run the plan on this (planning) thread with its deadline counted from `ticket.arrival`."""
        from beatguard.planning import Deadline, PlanStopped  # here: a client does not load OMPL

        limit = plan_time_limit(request)
        grace = self.config.plan_grace
        deadline = Deadline.after(ticket.arrival if ticket else time.monotonic(), limit, grace, self._cancel)
        if ticket is not None:
            with self._plan_lock:
                if ticket in self._plan_ends:
                    self._plan_ends[ticket] = deadline.answer_by
        try:
            return handle(cell, "plan", request, deadline=deadline)
        except PlanStopped as exc:
            if exc.cancelled:
                raise _Refusal(ErrorCode.UNAVAILABLE, "the service is shutting down: the plan was stopped") from None
            raise _Refusal(
                ErrorCode.TIMEOUT,
                f"the plan did not finish within its time limit of {limit:g} s + {grace:g} s "
                f"from its arrival, and was stopped ({exc})",
            ) from None

    def _alarm(self, cell_id: str, request_id: str, alarm: dict) -> None:
        message = {
            "warn": 1,
            "cell": cell_id,
            "request_id": request_id,
            "instance": self.config.instance_id,
            "time": time.time(),
            **alarm,
        }
        try:
            self._publishers[cell_id].put(json.dumps(message, allow_nan=False))
        except Exception:
            log.exception("alarm publication failed")

    def stop(self) -> None:
        self._stopping.set()
        if self._cancel is not None:
            self._cancel.set()  # every running plan stops now (its OMPL search too) and answers `unavailable`
        for entity in self._entities:
            try:
                entity.undeclare()
            except Exception:
                pass
        self._entities.clear()
        end = time.monotonic() + 3.0
        for t in self._threads + self._plan_threads:
            t.join(timeout=max(0.1, end - time.monotonic()))
        # Whatever is still queued gets an answer before the session goes.
        for waiting in (self._queue, self._plan_queue):
            while True:
                try:
                    item = waiting.get_nowait()
                except queue.Empty:
                    break
                query = item[0] if isinstance(item, tuple) else item
                if isinstance(item, tuple):
                    self._release(item[1])
                _reply_error(query, ErrorCode.UNAVAILABLE, "the service is shutting down")
                query.drop()
        for pub in self._publishers.values():
            try:
                pub.undeclare()
            except Exception:
                pass
        if self.session is not None:
            self.session.close()
            self.session = None


def endpoints(config: zenoh.Config) -> str:
    """The endpoints a configuration listens on and connects to."""
    listen = json.loads(config.get_json("listen/endpoints") or "[]")
    connect = json.loads(config.get_json("connect/endpoints") or "[]")
    parts = []
    for name, value in (("listening on", listen), ("connecting to", connect)):
        if isinstance(value, dict):  # per-mode lists
            value = [e for v in value.values() for e in v]
        if value:
            parts.append(f"{name} {', '.join(value)}")
    return "; ".join(parts) or "no endpoints"


_PEEK_PAYLOAD = 16 * 1024  # bytes: a plan this small has its time limit read on zenoh's thread (~10 us)


def _declared_time_limit(payload) -> float:
    """The time limit of a plan request as it arrives, for the `busy` hint of the plans after it;
    the longest a plan may ask for when the payload is large or no JSON object."""
    if payload is None:
        return DEFAULT_TIME_LIMIT
    if len(payload) > _PEEK_PAYLOAD:
        return MAX_TIME_LIMIT
    try:
        return plan_time_limit(parse_json(payload.to_bytes(), "payload"))
    except Exception:  # BadInput (its thread will answer it) or anything else: only a hint
        return MAX_TIME_LIMIT


@dataclass(eq=False, slots=True)
class _PlanTicket:
    """One admitted plan's planning slot (compared by identity)."""

    arrival: float  # time.monotonic() s, when zenoh handed the query over


class _Refusal(Exception):
    """An error reply: `code` (docs/PROTOCOL.md), the message, the field it names."""

    def __init__(self, code: str, message: str, field: str | None = None, **extra) -> None:
        super().__init__(message)
        self.code, self.message, self.field, self.extra = code, message, field, extra


# made once (json.dumps with options builds a new encoder per call)
_ENCODER = json.JSONEncoder(allow_nan=False)


def error_body(code: str, message: str, field: str | None = None, **extra) -> dict:
    """An `err` reply's object (`contract.ErrorReply`)."""
    body = {"error": code, "message": message}
    if field:
        body["field"] = field
    body.update(extra)
    return body


def _reply_error(query: zenoh.Query, code: str, message: str, field: str | None = None, **extra) -> None:
    try:
        query.reply_err(json.dumps(error_body(code, message, field, **extra)), encoding=JSON)
    except Exception:
        log.debug("could not send error reply", exc_info=True)


def serve(config: ServiceConfig, ready: threading.Event | None = None) -> int:
    """Run until SIGTERM or SIGINT; returns the exit status (`stop_status`: 0 after SIGTERM,
    130 after SIGINT). Prints one line when ready."""
    server = Server(config)
    with stop_on_signals() as stop:
        try:
            announce_compile()  # on stderr, only when the kernels are not cached yet
            server.start()
            print(
                f"beatguard serving {', '.join(server.cells)} as instance {config.instance_id}; {endpoints(server.zenoh_config)}",
                flush=True,
            )
            if ready is not None:
                ready.set()
            while not stop.wait(0.5):
                pass
            return stop_status(stop)
        finally:
            server.stop()


class _Stop(threading.Event):
    """Set by a signal; `signal` is the one received."""

    signal: int | None = None


def stop_status(stop: _Stop) -> int:
    """The exit status of a run that `stop` ended: 130 (128 + SIGINT) when interrupted, as every
    other command exits on Ctrl-C; 0 after SIGTERM, the orderly stop of a supervisor."""
    return 128 + signal.SIGINT if stop.signal == signal.SIGINT else 0


@contextmanager
def stop_on_signals():
    """An Event set by SIGTERM or SIGINT while the block runs (its `signal`: the one received);
    the previous handlers come back after."""
    stop = _Stop()

    def on_signal(sig: int, _frame) -> None:
        stop.signal = sig
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


__all__ = ["DEFAULT_LISTEN", "MAX_PAYLOAD", "PLAN_GRACE", "Server", "ServiceConfig", "plan_capacity", "serve", "zenoh_config"]
