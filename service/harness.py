"""Running real beatguard services on this machine, for the tests and `beatguard bench`.

- `free_port()`, `free_ports(n)`: loopback ports the operating system hands out (bound to
  127.0.0.1:0, read, released), so that runs never collide and can run side by side;
  `loopback(port)` the zenoh endpoint `tcp/127.0.0.1:PORT`.
- `wait_until(predicate, timeout, what)`: a bounded wait that fails naming what it waited for.
- `running(config)`: an in-process `Server`, started, and stopped however the block ends.
- `ChildProcess`: a child process with its output in a file, always stopped by `stop()`
  (SIGTERM, then SIGKILL); `ServerProcess`: `python -m beatguard.service.cli serve` on one
  loopback endpoint, `wait_ready()` until it answers `info` for its cell.

Loopback only: nothing here listens beyond 127.0.0.1.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

LOOPBACK = "tcp/127.0.0.1"
READY_DEADLINE = 120.0  # s: a cold numba cache compiles the kernels at a process's first start


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now, chosen by the operating system."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_ports(n: int) -> list[int]:
    """`n` different free loopback ports (all bound at once before any is released)."""
    sockets = [socket.socket(socket.AF_INET, socket.SOCK_STREAM) for _ in range(n)]
    try:
        for s in sockets:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in sockets]
    finally:
        for s in sockets:
            s.close()


def loopback(port: int | None = None) -> str:
    """The zenoh endpoint `tcp/127.0.0.1:PORT` (a `free_port()` when `port` is None)."""
    return f"{LOOPBACK}:{free_port() if port is None else port}"


def wait_until(predicate: Callable[[], object], timeout: float, what: str, interval: float = 0.01):
    """Poll `predicate` until it returns a true value (returned), at most `timeout` s; then raise
    AssertionError naming `what`."""
    end = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(interval)


def answers_info(client, cell: str) -> bool:
    """True when the service behind `client` answers `info` for `cell` (False while it does not)."""
    from .client import RemoteError

    try:
        return client.info(cell)["cell"] == cell
    except RemoteError:
        return False


@contextmanager
def running(config) -> Iterator:
    """An in-process `server.Server(config)` (a `ServiceConfig`), started, always stopped."""
    from .server import Server

    server = Server(config)
    try:
        server.start()
        yield server
    finally:
        server.stop()


class ChildProcess:
    """A child process (`argv`) with stdout and stderr in `log` (a temporary file when None),
    always stopped by `stop()`: SIGTERM, then SIGKILL."""

    def __init__(
        self, argv: list[str], name: str, log: Path | None = None, cwd: Path | None = None, new_session: bool = False
    ) -> None:
        self.name, self.argv = name, argv
        self.log_path = log
        self._log = open(log, "w+b") if log is not None else tempfile.TemporaryFile("w+b")
        self.proc = subprocess.Popen(argv, cwd=cwd, stdout=self._log, stderr=subprocess.STDOUT, start_new_session=new_session)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def output(self, last: int | None = 3000) -> str:
        """The process's output so far (its last `last` characters; all when None)."""
        if self.log_path is not None:  # readable after `stop()` too
            if not self._log.closed:
                self._log.flush()
            data = self.log_path.read_bytes()
        elif self._log.closed:
            data = b""
        else:
            self._log.flush()
            self._log.seek(0)
            data = self._log.read()
        text = data.decode(errors="replace")
        return text if last is None else text[-last:]

    def wait_ready(self, endpoint: str, probe: Callable[[object], bool], deadline: float = READY_DEADLINE) -> None:
        """Until `probe(client)` is true for a client at `endpoint`; raises AssertionError (with
        the output) when the process exits first or after `deadline` s."""
        from .client import Client, RemoteError

        end = time.monotonic() + deadline
        while time.monotonic() < end:
            if not self.alive():
                raise AssertionError(f"{self.name} exited with {self.proc.returncode}: {self.output()}")
            try:
                with Client(endpoint, timeout=2.0) as c:
                    if probe(c):
                        return
            except RemoteError:
                pass
            time.sleep(0.05)
        raise AssertionError(f"{self.name} not ready on {endpoint} after {deadline} s: {self.output()}")

    def rss_kb(self) -> int:
        """Resident memory of the process (kB, /proc)."""
        for line in Path(f"/proc/{self.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
        raise AssertionError("no VmRSS")

    def cpu_s(self) -> float:
        """CPU time (user + system, s) the process has used so far."""
        fields = Path(f"/proc/{self.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def stop(self, timeout: float = 10.0) -> int:
        """SIGTERM, then SIGKILL after `timeout` s; the exit status."""
        try:
            if self.alive():
                self.proc.send_signal(signal.SIGTERM)
                try:
                    self.proc.wait(timeout)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait(10.0)
        finally:
            self._log.close()
        return self.proc.returncode


class ServerProcess(ChildProcess):
    """`python -m beatguard.service.cli serve --cell CELL --listen ENDPOINT --instance ID` on a
    loopback port (a `free_port()` when `port` is None), its output in `log_dir/serve-PORT.log`
    (a temporary file when `log_dir` is None) and `log_dir` its working directory; `argv`
    replaces the command (the same endpoint is waited on)."""

    def __init__(
        self,
        port: int | None = None,
        log_dir: Path | None = None,
        cell: str = "dual-ur5",
        instance: str | None = None,
        extra: tuple[str, ...] = (),
        argv: list[str] | None = None,
    ) -> None:
        self.port = free_port() if port is None else port
        self.endpoint = loopback(self.port)
        self.cell = cell
        self.instance = instance or f"proc-{self.port}"
        if argv is None:
            argv = [
                sys.executable,
                "-m",
                "beatguard.service.cli",
                "serve",
                "--listen",
                self.endpoint,
                "--cell",
                cell,
                "--instance",
                self.instance,
                *extra,
            ]
        log = Path(log_dir) / f"serve-{self.port}.log" if log_dir is not None else None
        super().__init__(argv, f"server {self.instance}", log=log, cwd=log_dir)

    def wait_ready(self, endpoint: str | None = None, probe=None, deadline: float = READY_DEADLINE) -> None:
        """Until the server answers `info` for its cell (or `probe`) at its endpoint."""
        probe = probe or (lambda c: answers_info(c, self.cell))
        super().wait_ready(endpoint or self.endpoint, probe, deadline)


__all__ = [
    "LOOPBACK",
    "READY_DEADLINE",
    "ChildProcess",
    "ServerProcess",
    "answers_info",
    "free_port",
    "free_ports",
    "loopback",
    "running",
    "wait_until",
]
