"""A small Python client for `beatguard serve` (the same requests a C++ or C# tool sends).

    with Client("tcp/127.0.0.1:7447") as bg:
        verdict = bg.check("dual-ur5", q=[0.0] * 12)
        result = bg.plan("dual-ur5", start=..., goal=..., seed=7)

Replies are the JSON objects of docs/PROTOCOL.md. Failures raise `RemoteError` with the
service's error code (`bad_request`, `unknown_cell`, `cell_mismatch`, `timeout`, `busy`,
`internal`, ...),
`unreachable` when nothing accepts connections at the endpoint, or `no_reply` when nothing
answered: no server for that key, an access-control denial (zenoh answers those with
silence), or a server that died. Nothing unanswered is ever taken as an
approval.

The caller's own cell: `cell_digest=` (check, plan, approve, info) has the service compare
it with its cell's (`cell_mismatch` when they differ, never a verdict), and `cell_definition=`
(`sentcell.definition_of(path)`) sends the cell itself to be checked against; every reply
names the digest it was computed on (`cell_digest`).
"""

from __future__ import annotations

import json
import math
import re
import threading
import time

import zenoh

from .codes import ErrorCode, error_code
from .contract import plan_time_limit
from .server import DEFAULT_LISTEN, zenoh_config

JSON = "application/json"
REDISCOVER_S = 1.0  # s: the balancing client refreshes its list of live instances at least this often


class RemoteError(Exception):
    """The service answered with an error, or nobody answered. `code` is an `ErrorCode`
    (`beatguard.service.codes`; the text itself for a code this client does not know): the
    service's, or the client's own: `UNREACHABLE` (nothing accepts connections at the endpoint),
    `NO_REPLY` (nothing there answers the key), `BAD_CONFIG` (an endpoint or zenoh config file
    that cannot be used), `CONFLICTING_REPLIES`, `TRANSPORT`."""

    def __init__(self, code: str, message: str, field: str | None = None, retry_after_s: float | None = None) -> None:
        super().__init__(f"{code}: {message}")
        self.code, self.message, self.field = code, message, field
        self.retry_after_s = retry_after_s  # `busy` plan replies: when a planning slot is free at the latest (s)
        self.digests: dict = {}  # cell_mismatch: {"cell_digest": the service's, "caller_cell_digest": the request's}


def zenoh_message(exc: Exception) -> str:
    """A zenoh error message without the library's source locations (` at /.../x.rs:447.`)."""
    return re.sub(r"\s+at \S+\.rs:\d+\.?", "", str(exc)).strip()


def endpoint_problem(endpoint: str) -> str | None:
    """Why `endpoint` is not a usable zenoh endpoint, or None."""
    try:
        zenoh_config("peer", [endpoint], [])
    except zenoh.ZError:
        return f"{endpoint!r} is not a zenoh endpoint (expected <protocol>/<address>, e.g. tcp/127.0.0.1:7447)"
    port = re.fullmatch(r"(?:tcp|udp|tls|quic|ws)/.+:([^:/?#\]]*)(?:[?#].*)?", endpoint)
    if port and not (port.group(1).isdigit() and int(port.group(1)) <= 65535):
        return f"{endpoint!r}: the port must be a number in [0, 65535]"
    return None


_VERDICT_KEYS = ("valid", "status", "approval_id", "results", "cell_digest")


def _agree(replies, cell: str, op: str) -> None:
    """Several replies to one query (instances joined peer to peer, or an impostor answering on
    the same key): accept them only when every one is a reply that gives the same verdict."""
    verdicts = []
    for r in replies:
        if r.ok is None:
            raise RemoteError(ErrorCode.CONFLICTING_REPLIES, f"{cell}/{op}: {len(replies)} replies, one of them an error")
        data = json.loads(r.ok.payload.to_bytes())
        verdicts.append(
            json.dumps([data.get(k) if k != "results" else [x.get("valid") for x in data.get(k) or []] for k in _VERDICT_KEYS])
        )
    if len(set(verdicts)) > 1:
        raise RemoteError(
            ErrorCode.CONFLICTING_REPLIES,
            f"{cell}/{op}: {len(replies)} replies that disagree; nothing is "
            "taken as a verdict (is something else answering on this key?)",
        )


class Client:
    """A zenoh client session to beatguard. `balance=True` spreads requests round-robin over
    the live instances (discovered through their liveliness tokens) instead of the shared keys."""

    def __init__(
        self,
        connect: str | list[str] = DEFAULT_LISTEN,
        *,
        timeout: float = 30.0,
        zenoh_config_file: str | None = None,
        mode: str = "client",
        balance: bool = False,
    ) -> None:
        endpoints = [connect] if isinstance(connect, str) else list(connect)
        where = ", ".join(endpoints) or "the configured endpoints"
        try:
            config = zenoh_config(mode, [], [], zenoh_config_file)
        except zenoh.ZError as exc:
            problem = f"{zenoh_config_file}: not a usable zenoh configuration ({zenoh_message(exc)})"
            raise RemoteError(ErrorCode.BAD_CONFIG, problem, "zenoh_config") from None
        for endpoint in endpoints:
            problem = endpoint_problem(endpoint)
            if problem:
                raise RemoteError(ErrorCode.BAD_CONFIG, problem, "endpoint")
        if endpoints:
            config.insert_json5("connect/endpoints", json.dumps(endpoints))
        try:
            self.session = zenoh.open(config)
        except zenoh.ZError:
            refused = f", or it refused the TLS or credentials of {zenoh_config_file}" if zenoh_config_file else ""
            raise RemoteError(
                ErrorCode.UNREACHABLE,
                f"no beatguard service answered at {where}: nothing accepts connections "
                f"there{refused} (is `beatguard serve` running and listening there?)",
            ) from None
        self.timeout = timeout
        self.balance = balance
        self._instances: list[str] = []
        self._next = 0
        self._discovered = -math.inf  # when self._instances was last refreshed (time.monotonic)
        self._lock = threading.Lock()

    def close(self) -> None:
        if self.session is not None:
            self.session.close()
            self.session = None

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def instances(self) -> list[str]:
        """Ids of the live service instances."""
        replies = self.session.liveliness().get("beatguard/instance/*", timeout=min(self.timeout, 5.0))
        return sorted(str(r.ok.key_expr).rsplit("/", 1)[1] for r in replies if r.ok is not None)

    def _key(self, cell: str, op: str) -> str:
        if not isinstance(cell, str) or any(c in cell for c in "*$?#") or "" in cell.split("/"):
            # A wildcard would make the key address other cells too.
            raise RemoteError(ErrorCode.BAD_REQUEST, f"cell: {cell!r} is not a valid cell id (docs/ROBOT_FORMAT.md)", "cell")
        if not self.balance:
            return f"beatguard/{cell}/{op}"
        with self._lock:
            # Instances come and go: refresh the list now and then (and after a request that got
            # no reply), so a dead instance is not asked forever and a new one gets its share.
            if not self._instances or time.monotonic() - self._discovered > REDISCOVER_S:
                self._instances = self.instances()
                self._discovered = time.monotonic()
                if not self._instances:
                    raise RemoteError(ErrorCode.NO_REPLY, "no live beatguard instance found")
            self._next = (self._next + 1) % len(self._instances)
            return f"beatguard/instance/{self._instances[self._next]}/{cell}/{op}"

    def request(self, cell: str, op: str, body: dict | None = None, *, timeout: float | None = None) -> dict:
        """Send one request; the reply object, or RemoteError."""
        timeout = self.timeout if timeout is None else timeout
        payload = json.dumps(body or {}, allow_nan=True)
        # Consolidation off: every reply arrives, so that disagreeing ones are seen (`_agree`).
        replies = list(
            self.session.get(
                self._key(cell, op), payload=payload, encoding=JSON, timeout=timeout, consolidation=zenoh.ConsolidationMode.NONE
            )
        )
        if not replies:
            self._discovered = -math.inf  # balancing: look for the live instances again
            raise RemoteError(
                ErrorCode.NO_REPLY, f"no reply for {cell}/{op}: no beatguard serves it, access was denied, or the server stopped"
            )
        reply = replies[0]
        if len(replies) > 1:
            _agree(replies, cell, op)
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_bytes())
        raw = reply.err.payload.to_bytes()
        try:
            err = json.loads(raw)
            error = RemoteError(
                error_code(err.get("error", ErrorCode.INTERNAL)),
                err.get("message", ""),
                err.get("field"),
                err.get("retry_after_s"),
            )
            error.digests = {k: err[k] for k in ("cell_digest", "caller_cell_digest") if k in err}
            raise error
        except (json.JSONDecodeError, AttributeError):
            text = raw.decode(errors="replace")
            code = ErrorCode.TIMEOUT if "timeout" in text.lower() else ErrorCode.TRANSPORT
            raise RemoteError(code, text) from None

    def check(
        self,
        cell: str,
        q=None,
        *,
        states=None,
        units: str = "rad",
        loads=None,
        explain: bool = False,
        cell_digest: str | None = None,
        cell_definition: dict | None = None,
    ) -> dict:
        body = _caller_cell({"units": units, "explain": explain}, cell_digest, cell_definition)
        if q is not None:
            body["q"] = list(map(float, q))
        if states is not None:
            body["states"] = [list(map(float, s)) for s in states]
        if loads is not None:
            body["loads"] = loads
        return self.request(cell, "check", body)

    def plan(self, cell: str, start, goal, **options) -> dict:
        body = {"start": list(map(float, start)), "goal": list(map(float, goal)), **options}
        limit = plan_time_limit(options)  # the server's deadline; the server checks the value
        return self.request(cell, "plan", body, timeout=max(self.timeout, limit + 30.0))

    def approve(self, cell: str, body: dict, *, cell_digest: str | None = None, cell_definition: dict | None = None) -> dict:
        return self.request(cell, "approve", _caller_cell(dict(body), cell_digest, cell_definition))

    def info(self, cell: str, *, cell_digest: str | None = None, cell_definition: dict | None = None) -> dict:
        return self.request(cell, "info", _caller_cell({}, cell_digest, cell_definition))


def _caller_cell(body: dict, cell_digest: str | None, cell_definition: dict | None) -> dict:
    if cell_digest is not None:
        body["cell_digest"] = cell_digest
    if cell_definition is not None:
        body["cell_definition"] = cell_definition
    return body
