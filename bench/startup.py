"""`beatguard bench startup`: wall time of a warm command-line check against two peers, same run.

Each round runs, one after the other (so that they share the machine's noise):
- `numba`: `python -c "import numba"`, the bare import;
- `numba_kernel`: a minimal numba program that imports numpy and numba and calls one cached
  `@njit(cache=True)` kernel (the least any program pays that runs a cached numba kernel:
  numba builds its target context and loads the compiled code on the first call);
- `check`: `python -m beatguard.service.cli check dual-ur5 --pose home` (kernels cached).

Figures (JSON keys): the median seconds of each, and `ratio_vs_numba`,
`ratio_vs_numba_kernel` (check / peer).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from beatguard.progress import Progress

KERNEL_PROGRAM = """
import numpy as np
from numba import njit


@njit(cache=True)
def total(x):
    return x.sum()


total(np.zeros(3))
"""


def _seconds(argv: list[str], cwd: str) -> float:
    start = time.perf_counter()
    subprocess.run(argv, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
    return time.perf_counter() - start


def measure(rounds: int = 10, show_progress: bool = False) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        program = Path(tmp) / "kernel.py"
        program.write_text(KERNEL_PROGRAM)
        commands = {
            "numba": [sys.executable, "-c", "import numba"],
            "numba_kernel": [sys.executable, str(program)],
            "check": [sys.executable, "-m", "beatguard.service.cli", "check", "dual-ur5", "--pose", "home"],
        }
        for argv in commands.values():
            _seconds(argv, tmp)  # warm: compile and cache the kernels, fill the page cache
        times = {name: [] for name in commands}
        with Progress(rounds, "rounds", enabled=show_progress) as bar:
            for _ in range(rounds):
                for name, argv in commands.items():
                    times[name].append(_seconds(argv, tmp))
                bar.advance()
    medians = {name: float(np.median(t)) for name, t in times.items()}
    return {
        "rounds": rounds,
        **{f"{name}_s": round(value, 3) for name, value in medians.items()},
        "ratio_vs_numba": round(medians["check"] / medians["numba"], 2),
        "ratio_vs_numba_kernel": round(medians["check"] / medians["numba_kernel"], 2),
    }


def main(json_out: bool = False, rounds: int = 10) -> int:
    figures = measure(rounds, show_progress=not json_out)
    if json_out:
        print(json.dumps(figures))
        return 0
    print(f"start-up, medians of {rounds} rounds (each round runs all three, one after the other):")
    print(f"  python -c 'import numba':                 {figures['numba_s']:.3f} s")
    print(f"  numba program with one cached kernel:     {figures['numba_kernel_s']:.3f} s")
    print(
        f"  beatguard check dual-ur5 --pose home:     {figures['check_s']:.3f} s "
        f"({figures['ratio_vs_numba']:.2f} x the import, "
        f"{figures['ratio_vs_numba_kernel']:.2f} x the one-kernel program)"
    )
    return 0
