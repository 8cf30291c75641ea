"""`beatguard serve` and `beatguard router`: the zenoh service and a zenoh router."""

from __future__ import annotations

from beatguard import BadInput, load_cell

from ..defaults import DEFAULT_LISTEN
from .common import Backend, read_text, tell_notices


def cmd_serve(args, backend: Backend) -> int:
    from ..server import ServiceConfig, serve

    seen = {}
    for n in args.cells or []:
        cell = load_cell(n)  # a bad cell is bad input before anything opens
        if seen.setdefault(cell.id, cell.file) != cell.file:
            raise BadInput(f"--cell: two cells with the id {cell.id!r}: {seen[cell.id]} and {cell.file}", field="cell")
        tell_notices(cell)
    if args.workers < 1:
        raise BadInput("--workers: expected at least 1", field="workers")
    config = ServiceConfig(
        cells=args.cells or [],
        listen=args.listen or ([] if args.config else [DEFAULT_LISTEN]),
        connect=args.connect,
        zenoh_config=args.config,
        workers=args.workers,
    )
    _check_zenoh_args(config.listen, config.connect, args.config)
    if args.instance:
        config.instance_id = args.instance
    return _opening(serve, config)


def _opening(run, *args) -> int:
    """`run(*args)`, with a zenoh session that cannot open (an address in use) as bad input."""
    import zenoh

    from ..client import zenoh_message

    try:
        return run(*args)
    except zenoh.ZError as exc:
        raise BadInput(f"--listen: cannot open the zenoh session: {zenoh_message(exc)}", field="listen") from None


def _check_zenoh_args(listen: list[str], connect: list[str], config_file: str | None) -> None:
    """--listen, --connect and --config of serve and router: bad ones are bad input before anything opens."""
    from ..client import endpoint_problem, zenoh_message
    from ..server import zenoh_config

    if config_file is not None:
        read_text(config_file, f"--config: {config_file}", "config")
    import zenoh

    try:
        zenoh_config("peer", [], [], config_file)
    except zenoh.ZError as exc:
        raise BadInput(
            f"--config: {config_file}: not a usable zenoh configuration ({zenoh_message(exc)})", field="config"
        ) from None
    for flag, endpoints in (("--listen", listen), ("--connect", connect)):
        for endpoint in endpoints:
            problem = endpoint_problem(endpoint)
            if problem:
                raise BadInput(f"{flag}: {problem}", field=flag.lstrip("-"))


def cmd_router(args, backend: Backend) -> int:
    from ..router import run_router

    listen = args.listen or ([] if args.config else ["tcp/127.0.0.1:7448"])
    _check_zenoh_args(listen, args.connect, args.config)
    return _opening(run_router, listen, args.connect, args.config)
