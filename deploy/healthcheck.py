"""Health check for a beatguard router or service instance (compose, systemd timers, monitoring).

    python deploy/healthcheck.py tcp/router:7447                      the router accepts a client session
    python deploy/healthcheck.py tcp/router:7447 --cell dual-ur5      some instance answers `info` for the cell
    python deploy/healthcheck.py tcp/router:7447 --cell dual-ur5 --instance worker-1
                                                                      this instance answers, through the router

With --instance the query goes to the instance's own key beatguard/instance/<id>/<cell>/info,
so the check fails when that instance is down even while others serve the shared keys.
Exit status 0 healthy, 1 not (the reason on standard error). --zenoh-config FILE for TLS.
"""

from __future__ import annotations

import argparse
import json
import sys

from beatguard.service.client import Client, RemoteError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="healthcheck.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("endpoint", help="zenoh endpoint of a router (or of a service that listens)")
    parser.add_argument("--cell", help="ask for this cell's info (default: only open a session)")
    parser.add_argument("--instance", help="ask this instance (needs --cell)")
    parser.add_argument("--zenoh-config", help="zenoh JSON5 client config (TLS)")
    parser.add_argument("--timeout", type=float, default=5.0, help="seconds (default 5)")
    args = parser.parse_args(argv)
    if args.instance and not args.cell:
        parser.error("--instance needs --cell")
    try:
        client = Client(args.endpoint, timeout=args.timeout, zenoh_config_file=args.zenoh_config)
    except RemoteError as exc:
        print(f"unhealthy: {exc}", file=sys.stderr)
        return 1
    try:
        if not args.cell:
            return 0
        if not args.instance:
            info = client.info(args.cell)
        else:
            key = f"beatguard/instance/{args.instance}/{args.cell}/info"
            replies = list(client.session.get(key, payload="{}", timeout=args.timeout))
            if not replies or replies[0].ok is None:
                why = "no reply" if not replies else replies[0].err.payload.to_bytes().decode(errors="replace")
                print(f"unhealthy: {key}: {why}", file=sys.stderr)
                return 1
            info = json.loads(replies[0].ok.payload.to_bytes())
        if info.get("cell") != args.cell:
            print(f"unhealthy: info for {args.cell!r} named {info.get('cell')!r}", file=sys.stderr)
            return 1
        return 0
    except RemoteError as exc:
        print(f"unhealthy: {exc}", file=sys.stderr)
        return 1
    finally:
        client.close()


if __name__ == "__main__":
    sys.exit(main())
