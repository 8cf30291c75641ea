import site
import time
from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"


def wait_until(predicate, timeout: float, what: str, interval: float = 0.01):
    """Poll `predicate` until it returns a true value (returned), at most `timeout` s: a bounded
    wait that fails naming `what`."""
    end = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(interval)


def robot_data_share() -> Path:
    """example-robot-data's `share` folder (the test extra: URDFs, SRDFs and meshes of real
    robots); fails, saying so, when it is not installed."""
    for root in site.getsitepackages():
        share = Path(root) / "cmeel.prefix" / "share"
        if (share / "example-robot-data").is_dir():
            return share
    pytest.fail("example-robot-data (the test extra) is not installed: no cmeel.prefix/share/example-robot-data")


@pytest.fixture(scope="session")
def planar_cell():
    from beatguard import load_cell

    return load_cell(DATA / "planar_cell.toml")


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    """Compile (or load) every kernel before the first test: a fresh checkout's first command
    would otherwise print the one-time compile notice into the output a test reads."""
    from beatguard import Workspace, load_cell

    Workspace(load_cell("dual-ur5"))
