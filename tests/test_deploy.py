"""The deployment files (deploy/, docs/DEPLOY.md), run for real on loopback.

Real zenoh sessions and real `beatguard` processes started from the commands written in the
systemd units and the compose file (their paths and ports mapped to a temp dir and to ports
the operating system hands out), multicast scouting off, every wait bounded by a deadline, every process
stopped in a finally. The secured example generates its certificates at test time.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh
from beatguard.service.cli import build_parser
from beatguard.service.cli.serve import cmd_router, cmd_serve
from beatguard.service.client import Client, RemoteError
from beatguard.service.harness import ChildProcess, free_port

pytestmark = pytest.mark.integration  # beatguard processes and zenoh sessions as deployed

ROOT = Path(__file__).resolve().parents[1]
DEPLOY = ROOT / "deploy"
SECURE = DEPLOY / "secure"
SECURE_PORT = 7543  # deploy/secure/*.json5 as committed (run here on a port from the operating system)
START_DEADLINE = 180.0  # s: a first start compiles the kernels (about 15 s; more on a loaded machine)
HOME12 = [0.0] * 12  # dual-ur5 home: valid
GOAL12 = [0.3] + [0.0] * 11  # a short free motion from home (plans in well under a second)


# -- processes --------------------------------------------------------------------------------


@pytest.fixture
def procs():
    started: list[ChildProcess] = []
    try:
        yield started
    finally:
        for p in reversed(started):
            p.stop(20.0)  # SIGTERM (as systemd and compose stop it), then SIGKILL


def start(started: list[ChildProcess], name: str, args: list[str], cwd: Path) -> ChildProcess:
    """A `beatguard` subprocess (python -m beatguard.service.cli ARGS), its output in NAME.log."""
    proc = ChildProcess(
        [sys.executable, "-m", "beatguard.service.cli", *args], name, log=cwd / f"{name}.log", cwd=cwd, new_session=True
    )
    started.append(proc)
    return proc


def wait_for(what: str, predicate, started: list[ChildProcess], deadline: float = START_DEADLINE):
    """Poll `predicate` until it returns a true value; fail at once if a process died."""
    end = time.monotonic() + deadline
    last = None
    while True:
        for p in started:
            if not p.alive() and p.proc.returncode not in (0, -signal.SIGTERM):
                pytest.fail(f"{p.name} exited with {p.proc.returncode} while waiting for {what}:\n{p.output(None)}")
        try:
            value = predicate()
            if value:
                return value
        except (RemoteError, zenoh.ZError) as exc:
            last = exc
        if time.monotonic() > end:
            logs = "\n".join(f"--- {p.name}:\n{p.output(None)}" for p in started)
            pytest.fail(f"no {what} within {deadline:.0f} s (last error: {last})\n{logs}")
        time.sleep(0.05)


def opens_session(endpoint: str) -> bool:
    """True once a client session opens at the endpoint (the client raises RemoteError until then)."""
    with Client(endpoint, timeout=5.0):
        return True


def instances(endpoint: str, config: str | None = None) -> list[str]:
    with Client(endpoint, timeout=5.0, zenoh_config_file=config) as c:
        return c.instances()


# -- reading the deploy files -----------------------------------------------------------------


def exec_start(unit: Path) -> list[str]:
    """The beatguard arguments of a unit's ExecStart (the executable dropped)."""
    lines = [ln for ln in unit.read_text().splitlines() if ln.startswith("ExecStart=")]
    assert len(lines) == 1, f"{unit.name}: expected one ExecStart line"
    argv = shlex.split(lines[0].removeprefix("ExecStart="))
    assert Path(argv[0]).name == "beatguard", f"{unit.name}: ExecStart runs {argv[0]}, not beatguard"
    return argv[1:]


def compose_lists(text: str, key: str) -> list[list[str]]:
    """Every `key: [...]` flow list of the compose file. The file writes its commands as
    JSON-compatible flow lists, so they parse without a YAML library."""
    return [json.loads(m) for m in re.findall(rf"^\s*{key}:\s*(\[[^\]]*\])", text, flags=re.M | re.S)]


def load_yaml(path: Path):
    """The file parsed by PyYAML: in this interpreter, or in the system python3 (Debian's
    python3-yaml); None when neither has it."""
    try:
        import yaml

        return yaml.safe_load(path.read_text())
    except ImportError:
        pass
    for python in ("/usr/bin/python3", shutil.which("python3")):
        if not python or not os.access(python, os.X_OK):
            continue
        code = "import json, sys, yaml; print(json.dumps(yaml.safe_load(open(sys.argv[1]))))"
        run = subprocess.run([python, "-c", code, str(path)], capture_output=True, text=True, timeout=60)
        if run.returncode == 0:
            return json.loads(run.stdout)
    return None


def mapped(argv: list[str], mapping: dict[str, str]) -> list[str]:
    """Arguments with the deployment's paths and endpoints replaced by the test's."""
    out = []
    for arg in argv:
        for old, new in mapping.items():
            arg = arg.replace(old, new)
        out.append(arg)
    return out


def copy_with(src: Path, dst: Path, old: str, new: str) -> Path:
    text = src.read_text()
    assert text.count(old) == 1, f"{src.name}: expected {old!r} exactly once"
    dst.write_text(text.replace(old, new))
    return dst


# -- the plain deployment: router + instances -------------------------------------------------


def test_router_and_two_instances_as_deployed(tmp_path, procs):
    """The router started as its systemd unit does, one instance as the systemd unit does
    (joining through the connect endpoint of deploy/service.json5) and one as compose's
    worker-2 does (--connect tcp/router:7447 --instance worker-2); a client connected to the
    ROUTER (the instances listen nowhere) gets info for every cell and check verdicts; the
    compose health checks pass on the host; when worker-2 stops, its own health check fails
    while the shared keys keep being answered by the other instance (fail-over)."""
    router_port = free_port()  # the router of the plain example, here (deploy/router.json5 says 7447)
    router_ep = f"tcp/127.0.0.1:{router_port}"
    etc = {
        "/etc/beatguard/router.json5": str(
            copy_with(DEPLOY / "router.json5", tmp_path / "router.json5", "tcp/0.0.0.0:7447", router_ep)
        ),
        "/etc/beatguard/service.json5": str(
            copy_with(DEPLOY / "service.json5", tmp_path / "service.json5", "tcp/127.0.0.1:7447", router_ep)
        ),
        "/etc/beatguard/healthcheck.py": str(DEPLOY / "healthcheck.py"),
        "tcp/router:7447": f"tcp/localhost:{router_port}",  # a host name, as in compose
        "tcp/127.0.0.1:7447": router_ep,
    }
    compose = (DEPLOY / "compose.yaml").read_text()
    commands = compose_lists(compose, "command")
    health = [t[1:] for t in compose_lists(compose, "test")]  # drop "CMD"
    worker2 = next(c for c in commands if "worker-2" in c)

    router = start(procs, "router", mapped(exec_start(DEPLOY / "beatguard-router.service"), etc), tmp_path)
    wait_for("router session", lambda: opens_session(router_ep), procs)
    unit = start(procs, "unit-instance", mapped(exec_start(DEPLOY / "beatguard.service"), etc), tmp_path)
    w2 = start(procs, "worker-2", mapped(worker2, etc), tmp_path)
    live = wait_for("two instances at the router", lambda: len(ids := instances(router_ep)) == 2 and ids, procs)
    assert "worker-2" in live and router.alive()

    from beatguard import robots

    with Client(router_ep, timeout=10.0) as client:
        for cell_id in robots.cell_ids():  # every built-in cell is served
            assert client.info(cell_id)["cell"] == cell_id
        verdict = client.check("dual-ur5", q=HOME12)
        assert verdict["valid"] is True and verdict["status"] == "valid"
        collision = client.request("dual-ur5", "check", {"pose": "paper-table3"})
        assert collision["valid"] is False

    def healthcheck(argv: list[str]) -> subprocess.CompletedProcess:
        argv = mapped(argv, etc)
        assert argv[0] == "python"
        return subprocess.run([sys.executable, *argv[1:]], capture_output=True, text=True, timeout=60, cwd=tmp_path)

    for argv in health:  # worker-1 does not run here: its check must fail, the others pass
        run = healthcheck(argv)
        assert run.returncode == (1 if "worker-1" in argv else 0), f"{argv}: {run.stderr}"

    # Fail-over: worker-2 goes; the other instance answers the shared keys alone.
    assert w2.stop(20.0) == 0, w2.output(None)
    wait_for("worker-2's token to go", lambda: "worker-2" not in instances(router_ep), procs)
    run = healthcheck(next(a for a in health if "worker-2" in a))
    assert run.returncode == 1 and "no reply" in run.stderr
    with Client(router_ep, timeout=10.0) as client:
        for _ in range(3):
            assert client.check("dual-ur5", q=HOME12)["valid"] is True
    assert unit.alive()


# -- the secured example ----------------------------------------------------------------------


@pytest.fixture
def certs(tmp_path):
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed: deploy/secure/make-certs.sh needs it")
    run = subprocess.run(
        ["sh", str(SECURE / "make-certs.sh"), "certs"], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert run.returncode == 0, run.stderr
    for name in ("ca", "server", "line-controller", "intruder"):
        assert (tmp_path / "certs" / f"{name}.pem").is_file() and (tmp_path / "certs" / f"{name}.key").is_file()
        assert (tmp_path / "certs" / f"{name}.key").stat().st_mode & 0o077 == 0  # keys are private
    subject = subprocess.run(
        ["openssl", "x509", "-in", "certs/line-controller.pem", "-noout", "-subject"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "line-controller" in subject
    return tmp_path


def test_secure_example_tls_mtls_and_access_control(certs, procs, monkeypatch):
    """deploy/secure/server.json5 and the clients' configs as committed but for the port (one
    from the operating system; their relative cert paths resolved in the working directory
    holding certs/): the listed client may check, plan and approve; the unlisted one
    (a valid certificate of the same CA) may check but gets NO reply for plan and approve, also
    on the per-instance keys and with wildcard queries, and cannot pose as the service; a
    client without a certificate, or over plain tcp, cannot connect at all."""
    port = free_port()
    endpoint = f"tls/127.0.0.1:{port}"
    configs = {}
    for name in ("server.json5", "client-line-controller.json5", "client-intruder.json5"):
        text = (SECURE / name).read_text()
        assert f"tls/127.0.0.1:{SECURE_PORT}" in text, name
        (certs / name).write_text(text.replace(f"127.0.0.1:{SECURE_PORT}", f"127.0.0.1:{port}"))
        configs[name] = str(certs / name)
    listed, unlisted = configs["client-line-controller.json5"], configs["client-intruder.json5"]
    server = start(
        procs,
        "secure-server",
        ["serve", "--config", configs["server.json5"], "--cell", "dual-ur5", "--workers", "4", "--instance", "secure-1"],
        certs,
    )
    monkeypatch.chdir(certs)  # the clients' configs name certs/... too
    wait_for("the secured instance", lambda: "secure-1" in instances(endpoint, listed), procs)

    with Client(endpoint, timeout=10.0, zenoh_config_file=listed) as lc:
        assert lc.check("dual-ur5", q=HOME12)["valid"] is True
        assert lc.info("dual-ur5")["cell"] == "dual-ur5"
        planned = lc.plan("dual-ur5", HOME12, GOAL12, seed=3, time_limit=2.0)
        assert planned["status"] == "approved" and planned["approval_id"]
        approved = lc.approve("dual-ur5", {"path": [HOME12, GOAL12]})
        assert approved["status"] == "approved" and approved["approval_id"]

        with Client(endpoint, timeout=10.0, zenoh_config_file=unlisted) as intruder:
            assert intruder.check("dual-ur5", q=HOME12)["valid"] is True  # check and info stay open
            assert intruder.info("dual-ur5")["cell"] == "dual-ur5"
            for call in (
                lambda: intruder.plan("dual-ur5", HOME12, GOAL12, seed=3, time_limit=2.0),
                lambda: intruder.approve("dual-ur5", {"path": [HOME12, GOAL12]}),
            ):
                with pytest.raises(RemoteError) as denied:
                    call()
                assert denied.value.code == "no_reply"
            # The per-instance keys are no way around it, nor are wildcard queries.
            with Client(endpoint, timeout=10.0, zenoh_config_file=unlisted, balance=True) as balanced:
                assert balanced.check("dual-ur5", q=HOME12)["valid"] is True
                with pytest.raises(RemoteError) as denied:
                    balanced.approve("dual-ur5", {"path": [HOME12, GOAL12]})
                assert denied.value.code == "no_reply"
            body = json.dumps({"path": [HOME12, GOAL12]})
            for key in ("beatguard/**", "beatguard/dual-ur5/*", "beatguard/*/approve"):
                assert list(intruder.session.get(key, payload=body, timeout=5.0)) == [], key

            # No client can pose as the service: its queryable declaration is dropped.
            hits = []

            def fake(query):
                hits.append(query)
                query.reply(query.key_expr, json.dumps({"status": "approved", "approval_id": "forged"}))

            impostor = intruder.session.declare_queryable("beatguard/dual-ur5/approve", fake, complete=True)
            try:
                # A round trip on the same link: the server has taken the declaration before this answer.
                assert intruder.check("dual-ur5", q=HOME12)["valid"] is True
                for _ in range(3):
                    assert lc.approve("dual-ur5", {"path": [HOME12, GOAL12]})["approval_id"] != "forged"
                assert hits == []
            finally:
                impostor.undeclare()

    # Without a client certificate (or without TLS) there is no session at all.
    (certs / "no-cert.json5").write_text(
        '{ mode: "client", scouting: { multicast: { enabled: false } },'
        ' transport: { link: { tls: { root_ca_certificate: "certs/ca.pem",'
        " enable_mtls: true } } } }"
    )
    for config, ep in ((str(certs / "no-cert.json5"), endpoint), (None, f"tcp/127.0.0.1:{port}")):
        with pytest.raises(RemoteError) as refused:
            Client(ep, timeout=5.0, zenoh_config_file=config).close()
        assert refused.value.code == "unreachable"

    # What a user of the command line sees for a denial: no service answered, exit 4, never a verdict.
    cli = [sys.executable, "-m", "beatguard.service.cli"]
    remote = ["--remote", endpoint]
    run = subprocess.run(
        [
            *cli,
            "plan",
            "dual-ur5",
            "--start",
            ",".join(["0"] * 12),
            "--goal",
            "0.3" + ",0" * 11,
            *remote,
            "--zenoh-config",
            unlisted,
        ],
        cwd=certs,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 4 and "no beatguard service answered" in run.stderr and "access was denied" in run.stderr, run.stderr
    run = subprocess.run(
        [*cli, "check", "dual-ur5", "--pose", "home", *remote, "--zenoh-config", listed],
        cwd=certs,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0 and "VALID" in run.stdout, run.stderr
    assert server.alive()


# -- the files themselves ---------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(str(p.relative_to(DEPLOY)) for p in DEPLOY.rglob("*.json5")))
def test_zenoh_configs_parse(name):
    config = zenoh.Config.from_file(str(DEPLOY / name))
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False  # nothing by multicast
    if name == "secure/server.json5":
        acl = json.loads(config.get_json("access_control"))
        assert acl["enabled"] is True and acl["default_permission"] == "deny"
        motion = next(r for r in acl["rules"] if r["id"] == "motion-queries")
        assert set(motion["key_exprs"]) >= {
            "beatguard/*/plan",
            "beatguard/*/approve",
            "beatguard/instance/*/*/plan",
            "beatguard/instance/*/*/approve",
        }
        listed = next(s for s in acl["subjects"] if s["id"] == "motion-clients")
        assert listed["cert_common_names"] == ["line-controller"]
        assert json.loads(config.get_json("listen/endpoints")) == [f"tls/127.0.0.1:{SECURE_PORT}"]


def test_systemd_units_run_beatguard_with_valid_arguments():
    parser = build_parser()
    for unit, func in (("beatguard.service", cmd_serve), ("beatguard-router.service", cmd_router)):
        text = (DEPLOY / unit).read_text()
        args = parser.parse_args(exec_start(DEPLOY / unit))
        assert args.func is func, unit
        assert (DEPLOY / Path(args.config).name).is_file(), f"{unit}: {args.config} is not a deploy/ file"
        settings = dict(ln.split("=", 1) for ln in text.splitlines() if re.match(r"^[A-Za-z]+=", ln))
        assert settings["Type"] == "simple" and settings["Restart"] == "on-failure", unit
        assert settings["KillSignal"] == "SIGTERM" and settings["User"] not in ("", "root"), unit
        assert "NUMBA_CACHE_DIR" in text and "CacheDirectory" in settings, unit  # kernels need a writable cache


def test_compose_file_and_containerfile():
    """compose.yaml: one router and two workers serving every built-in cell, joined to the
    router by name, with health checks; structure checked by PyYAML where some python has it
    (this venv or the system's), the commands always (they are JSON flow lists)."""
    parser = build_parser()
    text = (DEPLOY / "compose.yaml").read_text()
    commands = compose_lists(text, "command")
    routers = [parser.parse_args(c) for c in commands if c[0] == "router"]
    workers = [parser.parse_args(c) for c in commands if c[0] == "serve"]
    assert len(routers) == 1 and len(workers) >= 2
    assert Path(routers[0].config).name == "router.json5" and not routers[0].listen  # the file's endpoint
    for w in workers:
        assert w.func is cmd_serve and w.cells is None  # every built-in cell
        assert w.connect == ["tcp/router:7447"] and Path(w.config).name == "service.json5" and not w.listen
    assert len({w.instance for w in workers}) == len(workers) and None not in {w.instance for w in workers}
    tests = compose_lists(text, "test")
    assert len(tests) == 1 + len(workers) and all(t[:3] == ["CMD", "python", "/etc/beatguard/healthcheck.py"] for t in tests)

    data = load_yaml(DEPLOY / "compose.yaml")
    if data is not None:
        services = data["services"]
        assert set(services) == {"router", *(f"worker-{k}" for k in range(1, len(workers) + 1))}
        assert services["router"]["ports"] == ["7447:7447"]
        for name, svc in services.items():
            assert svc["build"] == {"context": "..", "dockerfile": "deploy/Containerfile"}, name
            assert svc["healthcheck"]["test"] in tests and svc["stop_signal"] == "SIGTERM", name
            if name != "router":
                assert svc["depends_on"]["router"]["condition"] == "service_healthy", name
                assert f"worker-{svc['command'][-1].rsplit('-', 1)[1]}" == name

    containerfile = (DEPLOY / "Containerfile").read_text()
    assert re.search(r"^FROM python:3\.11-slim\b", containerfile, flags=re.M)
    assert re.search(r"^USER beatguard$", containerfile, flags=re.M)
    assert 'ENTRYPOINT ["beatguard"]' in containerfile and re.search(r"^EXPOSE 7447\b", containerfile, flags=re.M)
    copied = re.search(r"^COPY (deploy/\S+ )+/etc/beatguard/$", containerfile, flags=re.M).group(0)
    referenced = {Path(a).name for c in commands + tests for a in c if a.startswith("/etc/beatguard/")}
    assert all(f"deploy/{name}" in copied for name in referenced), (referenced, copied)


def test_deploy_doc_names_every_file_and_the_empty_reply():
    doc = (ROOT / "docs" / "DEPLOY.md").read_text()
    for path in sorted(DEPLOY.rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts:
            assert str(path.relative_to(ROOT)) in doc, f"docs/DEPLOY.md does not mention {path.relative_to(ROOT)}"
    assert "empty reply" in doc.lower() and "access was denied" in doc
    assert "complete" in doc and "balance=True" in doc
