"""A progress bar on the terminal for work that takes more than a second.

Silent when standard error is not a terminal, or when the caller turns it off (`--json`).
"""

from __future__ import annotations

import sys
import time


class Progress:
    """`with Progress(total, "checking") as bar: ... bar.advance(n)`."""

    def __init__(self, total: int, label: str, *, enabled: bool = True, stream=None) -> None:
        self.stream = stream or sys.stderr
        self.enabled = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.total, self.label, self.done = max(total, 1), label, 0
        self.start = time.monotonic()
        self._shown = False

    def advance(self, n: int = 1) -> None:
        self.done += n
        if not self.enabled or time.monotonic() - self.start < 1.0:
            return  # nothing shown for work that ends within a second
        frac = min(self.done / self.total, 1.0)
        bar = "#" * int(30 * frac)
        self.stream.write(f"\r{self.label} [{bar:<30}] {self.done}/{self.total} {time.monotonic() - self.start:.0f} s")
        self.stream.flush()
        self._shown = True

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()
