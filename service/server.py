"""`beatguard serve`: the detector, planner and approver for one or more cells, over zenoh.

Transport only: decode the request, call `handlers.handle`, encode the reply or the error.
Every query is answered exactly once, with a reply or a structured error, and nothing is
approved without a complete check (the handlers fail closed; here any failure becomes an
error reply, never an approval).

Threads: zenoh's callback answers a small `check` or `info` itself (a payload of at most
INLINE_PAYLOAD bytes: a few states, tens of microseconds of work), as a raw zenoh queryable
would, and puts every other query into a bounded queue (a full queue answers `busy` at once);
`workers` threads take queries from it. The hop to a worker thread costs more than such a
check itself (measured with `beatguard bench service`). Plans run in a separate pool so that
checks never wait behind them, each with a deadline of its time limit plus a grace period
after which the client gets `timeout` (the late result is dropped).

Keys (docs/PROTOCOL.md): `beatguard/<cell>/<op>` (shared, declared `complete` so that zenoh
routes each query to one instance, failing over when it dies) and
`beatguard/instance/<id>/<cell>/<op>` (this instance only: clients spread load over the
instances they discover through the liveliness tokens `beatguard/instance/<id>`).
Rejections and collision verdicts are published on `beatguard/<cell>/alarm`.
"""

from __future__ import annotations

import json
import logging
import math
import os
import queue
import signal
import threading
import time
import uuid
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from contextlib import contextmanager
from dataclasses import dataclass, field

import zenoh
from beatguard import BadInput, Cell, load_cell
from beatguard.kernel_cache import announce_compile

from .defaults import DEFAULT_LISTEN
from .handlers import OPS, handle

log = logging.getLogger("beatguard.service")

JSON = "application/json"
MAX_PAYLOAD = 4 * 1024 * 1024  # bytes of one request; larger ones get `too_large`
PLAN_GRACE = 5.0  # s beyond a plan's time limit before the client gets `timeout`
INLINE_PAYLOAD = 2048  # bytes: a `check` or `info` this small is answered on zenoh's callback thread
_INLINE_OPS = ("/check", "/info")


@dataclass
class ServiceConfig:
    """How a server instance runs. `zenoh_config`: a zenoh JSON5 config file used as the base
    (TLS, access control, ...); `listen`/`connect` endpoints are added to it."""

    cells: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=lambda: [DEFAULT_LISTEN])
    connect: list[str] = field(default_factory=list)
    zenoh_config: str | None = None
    mode: str = "peer"
    workers: int = 8
    plan_workers: int = 2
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
        self._plans = ThreadPoolExecutor(config.plan_workers, thread_name_prefix="beatguard-plan")
        self._entities: list = []
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._stopping = threading.Event()
        self.served = 0
        self._served_lock = threading.Lock()  # workers and zenoh's callback thread both count

    @property
    def instance_key(self) -> str:
        return f"beatguard/instance/{self.config.instance_id}"

    def start(self) -> None:
        from beatguard.planning import warm_up  # here, not at import: a client does not load OMPL and ruckig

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
        self._entities.append(s.declare_queryable("beatguard/*/*", self._enqueue, complete=True))
        self._entities.append(s.declare_queryable(f"{self.instance_key}/*/*", self._enqueue, complete=True))
        self._entities.append(s.liveliness().declare_token(self.instance_key))
        log.info("beatguard %s serving %s on %s", c.instance_id, ", ".join(self.cells), ", ".join(c.listen))

    def _enqueue(self, query: zenoh.Query) -> None:
        # zenoh's thread: never block, never raise (an exception here would be swallowed
        # and the client would get nothing).
        try:
            payload = query.payload
            if str(query.key_expr).endswith(_INLINE_OPS) and (payload is None or len(payload) <= INLINE_PAYLOAD):
                self._serve(query)
                return
            self._queue.put_nowait(query)
        except queue.Full:
            _reply_error(query, "busy", "the service is at capacity; retry later")
        except Exception as exc:
            _reply_error(query, "internal", f"{type(exc).__name__}: {exc}")

    def _work(self) -> None:
        while not self._stopping.is_set():
            try:
                query = self._queue.get(timeout=0.2)
            except queue.Empty:
                continue
            self._serve(query)

    def _serve(self, query: zenoh.Query) -> None:
        """Answer one query exactly once: its reply, or an `internal` error."""
        try:
            self._answer(query)
        except Exception as exc:
            log.exception("internal error")
            _reply_error(query, "internal", f"{type(exc).__name__}: {exc}")
        finally:
            query.drop()
            with self._served_lock:
                self.served += 1

    def _answer(self, query: zenoh.Query) -> None:
        key = str(query.key_expr)
        parts = key.split("/")
        if parts[1] == "instance":
            parts = [parts[0]] + parts[3:]
        if len(parts) != 3:
            return _reply_error(query, "bad_request", f"key {key!r}: expected beatguard/<cell>/<op>", "key")
        _, cell_id, op = parts
        if op == "alarm":
            return _reply_error(query, "bad_request", f"{key}: alarms are publications; subscribe to them", "key")
        if op not in OPS:
            return _reply_error(query, "bad_request", f"unknown operation {op!r}; operations: {', '.join(OPS)}", "key")
        cell = self.cells.get(cell_id)
        if cell is None:
            return _reply_error(query, "unknown_cell", f"unknown cell {cell_id!r}; cells: {', '.join(self.cells)}",
                                "cell")  # fmt: skip
        payload = query.payload
        raw = payload.to_bytes() if payload is not None else b""
        if len(raw) > MAX_PAYLOAD:
            return _reply_error(query, "too_large", f"request of {len(raw)} bytes; the limit is {MAX_PAYLOAD}",
                                "payload")  # fmt: skip
        try:
            request = _DECODER.decode(raw.decode(json.detect_encoding(raw), "surrogatepass")) if raw.strip() else {}
        except (ValueError, RecursionError) as exc:  # JSONDecodeError, UnicodeDecodeError; nesting too deep
            return _reply_error(query, "bad_request", f"payload: not valid JSON ({type(exc).__name__}: {exc})"[:500],
                                "payload")  # fmt: skip
        request_id = request.get("request_id") if isinstance(request, dict) else None
        if request_id is not None and (not isinstance(request_id, str) or len(request_id) > 200):
            return _reply_error(query, "bad_request", "request_id: expected a string of at most 200 characters",
                                "request_id")  # fmt: skip
        request_id = request_id or os.urandom(16).hex()
        try:
            if op == "plan":
                reply, alarms = self._plan(cell, request)
            else:
                reply, alarms = handle(cell, op, request)
        except BadInput as exc:
            return _reply_error(query, "bad_request", str(exc), exc.field)
        except _Timeout as exc:
            return _reply_error(query, "timeout", str(exc))
        except _Unavailable as exc:
            return _reply_error(query, "unavailable", str(exc))
        reply = {**reply, "request_id": request_id}
        query.reply(query.key_expr, _ENCODER.encode(reply), encoding=JSON)
        for alarm in alarms:
            self._alarm(cell.id, request_id, alarm)

    def _plan(self, cell: Cell, request) -> tuple[dict, list[dict]]:
        limit = request.get("time_limit", 1.0) if isinstance(request, dict) else 1.0
        if isinstance(limit, bool) or not isinstance(limit, (int, float)) or not math.isfinite(limit):
            limit = 1.0  # the handler reports the bad field
        future = self._plans.submit(handle, cell, "plan", request)
        deadline = min(max(float(limit), 0.0), 60.0) + PLAN_GRACE
        end = time.monotonic() + deadline
        # Wait in short slices: a worker must not sit in a plan after stop() (it would answer on
        # a closed session, and stop() would wait for it).
        while True:
            try:
                return future.result(timeout=max(0.0, min(0.2, end - time.monotonic())))
            except FutureTimeout:
                if self._stopping.is_set():
                    future.cancel()
                    raise _Unavailable("the service is shutting down") from None
                if time.monotonic() >= end:
                    future.cancel()
                    raise _Timeout(f"the plan did not finish within {deadline:.1f} s") from None

    def _alarm(self, cell_id: str, request_id: str, alarm: dict) -> None:
        message = {"warn": 1, "cell": cell_id, "request_id": request_id, "instance": self.config.instance_id,
                   "time": time.time(), **alarm}  # fmt: skip
        try:
            self._publishers[cell_id].put(json.dumps(message, allow_nan=False))
        except Exception:
            log.exception("alarm publication failed")

    def stop(self) -> None:
        self._stopping.set()
        for entity in self._entities:
            try:
                entity.undeclare()
            except Exception:
                pass
        self._entities.clear()
        for t in self._threads:
            t.join(timeout=2.0)
        # Whatever is still queued gets an answer before the session goes.
        while True:
            try:
                query = self._queue.get_nowait()
            except queue.Empty:
                break
            _reply_error(query, "unavailable", "the service is shutting down")
            query.drop()
        self._plans.shutdown(wait=False, cancel_futures=True)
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


class _Timeout(Exception):
    pass


class _Unavailable(Exception):
    pass


def _parse_int(text: str):
    """JSON integers of more than 300 digits become floats (inf beyond float range, which the
    field's check rejects) instead of an OverflowError or Python's 4,300-digit ValueError."""
    return int(text) if len(text) <= 300 else float(text)


# made once (json.loads / json.dumps with options build a new one per call): what json.loads
# and json.dumps(allow_nan=False) do, bytes in any of JSON's encodings (UTF-8, -16, -32)
_DECODER = json.JSONDecoder(parse_int=_parse_int)
_ENCODER = json.JSONEncoder(allow_nan=False)


def _reply_error(query: zenoh.Query, code: str, message: str, field: str | None = None) -> None:
    body = {"error": code, "message": message}
    if field:
        body["field"] = field
    try:
        query.reply_err(json.dumps(body), encoding=JSON)
    except Exception:
        log.debug("could not send error reply", exc_info=True)


def serve(config: ServiceConfig, ready: threading.Event | None = None) -> int:
    """Run until SIGTERM or SIGINT; returns the exit status. Prints one line when ready."""
    server = Server(config)
    with stop_on_signals() as stop:
        try:
            announce_compile()  # on stderr, only when the kernels are not cached yet
            server.start()
            print(f"beatguard serving {', '.join(server.cells)} as instance {config.instance_id}; "
                  f"{endpoints(server.zenoh_config)}", flush=True)  # fmt: skip
            if ready is not None:
                ready.set()
            while not stop.wait(0.5):
                pass
            return 0
        finally:
            server.stop()


@contextmanager
def stop_on_signals():
    """An Event set by SIGTERM or SIGINT while the block runs; the previous handlers come back after."""
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


__all__ = ["DEFAULT_LISTEN", "MAX_PAYLOAD", "Server", "ServiceConfig", "serve", "zenoh_config"]
