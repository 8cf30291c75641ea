"""`beatguard router`: a zenoh router as a Python session in router mode (no zenohd needed).

Services on several machines join through routers (`beatguard serve --connect ...`); the
router forwards queries, replies, publications and liveliness tokens between them.
"""

from __future__ import annotations

import zenoh

from .server import endpoints, stop_on_signals, stop_status, zenoh_config


def run_router(listen: list[str], connect: list[str], config_file: str | None = None) -> int:
    config = zenoh_config("router", listen, connect, config_file)
    with stop_on_signals() as stop:
        session = zenoh.open(config)
        try:
            print(f"beatguard router; {endpoints(config)}", flush=True)
            while not stop.wait(0.5):
                pass
            return stop_status(stop)  # 130 after SIGINT, 0 after SIGTERM
        finally:
            session.close()
