"""Headless chromium driven over the DevTools protocol (CDP), every wait bounded in real time.

    with Chromium(tmp_path) as browser:
        page = browser.open("http://127.0.0.1:8080/")
        text = page.wait_for_text(["VALID"], timeout=120.0)
        image = page.wait_for_screenshot(lambda image: enough_blue(image), timeout=120.0)

Debian's `chromium`, WebGL in software (swiftshader). Its output goes to files, not pipes (its
helper processes can hold a pipe open after it exits); the browser runs in its own process
group, killed whole on `close()`. A test helper, not part of the package: a missing browser
fails the test, naming why (`pytest.fail`), never skips it.
"""

from __future__ import annotations

import base64
import io
import json
import os
import re
import shutil
import signal
import subprocess
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--use-gl=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--remote-debugging-port=0",
)
START_TIMEOUT = 60.0  # s: until chromium prints its DevTools address (a loaded 2-core machine)
CALL_TIMEOUT = 60.0  # s: one CDP call's answer
LISTENING = re.compile(r"DevTools listening on (ws://\S+)")


def chromium_path() -> str:
    """Debian's chromium; the test fails, saying how to get it, when there is none."""
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found is None:
        pytest.fail(
            "no chromium on PATH: the page is tested in a real browser (Debian: apt-get install chromium; .ci/run installs it)"
        )
    return found


def png_rgb(png: bytes) -> np.ndarray:
    """A PNG's pixels as RGB (H, W, 3), values in [0, 1]."""
    from PIL import Image  # matplotlib's dependency (the test extras)

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.float64) / 255.0


class CdpError(AssertionError):
    """A CDP call that failed or was not answered in time."""


class Page:
    """One page target's CDP connection (websockets' sync client)."""

    def __init__(self, browser: Chromium, ws_url: str) -> None:
        from websockets.sync.client import connect

        self.browser = browser
        self.ws = connect(ws_url, max_size=None, open_timeout=CALL_TIMEOUT, close_timeout=5.0)
        self._id = 0

    def call(self, method: str, params: dict | None = None, timeout: float = CALL_TIMEOUT) -> dict:
        """Send one CDP command and return its result (events received meanwhile are dropped)."""
        self._id += 1
        ident = self._id
        self.ws.send(json.dumps({"id": ident, "method": method, "params": params or {}}))
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if left <= 0:
                raise CdpError(f"{method}: no answer from chromium in {timeout:g} s{self.browser.log_tail()}")
            try:
                message = json.loads(self.ws.recv(timeout=left))
            except TimeoutError:
                continue
            if message.get("id") != ident:
                continue
            if "error" in message:
                raise CdpError(f"{method}: {message['error']}{self.browser.log_tail()}")
            return message.get("result", {})

    def navigate(self, url: str) -> None:
        self.call("Page.navigate", {"url": url})

    def set_viewport(self, width: int, height: int) -> None:
        """The page's viewport size in CSS pixels (a screenshot's size)."""
        self.call(
            "Emulation.setDeviceMetricsOverride", {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False}
        )

    def text(self) -> str:
        """document.body.innerText ('' before the body exists)."""
        result = self.call(
            "Runtime.evaluate", {"expression": "document.body ? document.body.innerText : ''", "returnByValue": True}
        )
        return str(result.get("result", {}).get("value", ""))

    def wait_for_text(self, needles, timeout: float) -> str:
        """Poll the page's text until it holds every one of `needles`, at most `timeout` s (real
        time); returns the text, or fails showing what the page said."""
        end = time.monotonic() + timeout
        text = ""
        while True:
            text = self.text()
            if all(n in text for n in needles):
                return text
            if time.monotonic() > end:
                raise CdpError(
                    f"after {timeout:g} s the page's text lacks {[n for n in needles if n not in text]}: "
                    f"{text[:1500]!r}{self.browser.log_tail()}"
                )
            time.sleep(0.25)

    def screenshot_png(self) -> bytes:
        """The viewport as PNG bytes."""
        return base64.b64decode(self.call("Page.captureScreenshot", {"format": "png"})["data"])

    def screenshot(self) -> np.ndarray:
        """The viewport as an RGB array (H, W, 3), values in [0, 1]."""
        return png_rgb(self.screenshot_png())

    def wait_for_screenshot(self, predicate, timeout: float, interval: float = 0.5) -> np.ndarray:
        """Screenshots until `predicate(image)` holds, at most `timeout` s (real time); returns
        the last one either way (the caller's assertions say what is missing)."""
        end = time.monotonic() + timeout
        while True:
            image = self.screenshot()
            if predicate(image) or time.monotonic() > end:
                return image
            time.sleep(interval)

    def close(self) -> None:
        try:
            self.ws.close()
        except Exception:  # the browser may be gone already
            pass


class Chromium:
    """A headless chromium with a fresh profile under `directory`, killed (its whole process
    group) on `close()`."""

    def __init__(self, directory: Path, width: int = 1000, height: int = 700) -> None:
        executable = chromium_path()  # fails the test, saying why, before anything is started
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        self.out_path, self.err_path = directory / "chromium.out", directory / "chromium.err"
        self._out, self._err = self.out_path.open("wb"), self.err_path.open("wb")
        self.pages: list[Page] = []
        argv = [executable, *FLAGS, f"--window-size={width},{height}", f"--user-data-dir={directory / 'profile'}", "about:blank"]
        self.proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=self._out, stderr=self._err, start_new_session=True)
        try:
            self.ws_url = self._wait_listening()
            self.http = "http://" + self.ws_url.split("/")[2]
        except BaseException:
            self.close()
            raise

    def _wait_listening(self) -> str:
        end = time.monotonic() + START_TIMEOUT
        while True:
            found = LISTENING.search(self.err_path.read_text(errors="replace"))
            if found:
                return found.group(1)
            if self.proc.poll() is not None:
                raise CdpError(f"chromium exited with status {self.proc.returncode} before it listened{self.log_tail()}")
            if time.monotonic() > end:
                raise CdpError(f"chromium printed no DevTools address in {START_TIMEOUT:g} s{self.log_tail()}")
            time.sleep(0.1)

    def log_tail(self, chars: int = 1500) -> str:
        try:
            text = self.err_path.read_text(errors="replace")[-chars:]
        except OSError:
            return ""
        return f"\nchromium's stderr ({self.err_path}):\n{text}" if text else ""

    def open(self, url: str) -> Page:
        """The page target chromium started with (about:blank), navigated to `url`."""
        end = time.monotonic() + START_TIMEOUT
        while True:
            with urllib.request.urlopen(f"{self.http}/json/list", timeout=CALL_TIMEOUT) as reply:
                targets = [t for t in json.load(reply) if t.get("type") == "page" and "webSocketDebuggerUrl" in t]
            if targets:
                break
            if time.monotonic() > end:
                raise CdpError(f"chromium lists no page target after {START_TIMEOUT:g} s{self.log_tail()}")
            time.sleep(0.2)
        page = Page(self, targets[0]["webSocketDebuggerUrl"])
        self.pages.append(page)
        page.navigate(url)
        return page

    def close(self) -> None:
        for page in self.pages:
            page.close()
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        try:
            self.proc.wait(timeout=30.0)
        except subprocess.TimeoutExpired:
            pass
        # helpers left in the group (a zygote) go with it
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        self._out.close()
        self._err.close()

    def __enter__(self) -> Chromium:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
