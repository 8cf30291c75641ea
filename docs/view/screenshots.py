"""The pictures of `beatguard view` in docs/view/, taken from a real page in headless chromium
(tests/cdp.py): dual-ur5 at home (valid), at the paper's colliding pose, and the README's plan
mid-way and at its closest instant.

    python docs/view/screenshots.py [OUT_DIR]      # needs chromium and the test extras

Each picture is the page's viewport, as chromium draws it (about 200 KB).
"""

from __future__ import annotations

import io
import socket
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1] / "tests"))

from beatguard import load_cell  # noqa: E402
from beatguard.service.handlers import approval_of  # noqa: E402
from beatguard.service.sentcell import digest_of  # noqa: E402
from beatguard.viz import view as V  # noqa: E402
from cdp import Chromium  # noqa: E402

WIDTH, HEIGHT = 1280, 760
PLAN = {"units": "deg", "start": [0.0] * 12, "goal": [60, -20, 40, 0, 30, 0, -60, 20, -40, 0, -30, 0]}  # the README's
SETTLE = 3.0  # s: after the text, for the software renderer to draw the new state


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _plan(cell):
    from beatguard.service.handlers import handle

    reply, _ = handle(cell, "plan", {**PLAN, "seed": 1})
    assert reply["status"] == "approved", reply["reason"]
    body = {k: v for k, v in reply.items() if k != "cell_digest"}  # as `view --plan plan.json` reads its --out file
    _, _, approval, _ = approval_of(cell, body)
    return approval


def _shoot(page, path: Path, needles) -> None:
    from PIL import Image

    page.wait_for_text(needles, 180.0)
    time.sleep(SETTLE)
    # the renderer's "software WebGL" notice is about this headless browser, not the page
    page.call(
        "Runtime.evaluate", {"expression": "document.querySelectorAll('.mantine-Notification-root').forEach(e => e.remove())"}
    )
    time.sleep(0.5)
    png = page.screenshot_png()
    Image.open(io.BytesIO(png)).convert("RGB").save(path, optimize=True)
    print(f"{path}: {path.stat().st_size // 1024} KB")


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    cell = load_cell("dual-ur5")
    geometry = ", ".join(f"{r.name}: {r.robot.geometry.value}" for r in cell.robots)
    with tempfile.TemporaryDirectory() as tmp:
        server, view = V.serve(cell, port=_free_port(), digest=digest_of(cell), geometry=geometry)
        try:
            with Chromium(Path(tmp) / "a", WIDTH, HEIGHT) as browser:
                page = browser.open(f"http://127.0.0.1:{server.get_port()}/")
                page.set_viewport(WIDTH, HEIGHT)
                _shoot(page, out / "valid.png", ["VALID", "left (UR5)"])
                view.set_pose("paper-table3")
                _shoot(page, out / "collision.png", ["COLLISION"])
        finally:
            server.stop()
        approval = _plan(cell)
        server, view = V.serve(cell, approval=approval, port=_free_port(), digest=digest_of(cell), geometry=geometry)
        try:
            with Chromium(Path(tmp) / "b", WIDTH, HEIGHT) as browser:
                page = browser.open(f"http://127.0.0.1:{server.get_port()}/")
                page.set_viewport(WIDTH, HEIGHT)
                page.wait_for_text(["APPROVED", "clearance over time"], 180.0)
                view.set_time(0.5 * approval.duration)
                _shoot(page, out / "plan-midway.png", ["VALID"])
                view.show_worst()  # its button
                _shoot(page, out / "plan-closest.png", ["VALID"])
        finally:
            server.stop()


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE)
