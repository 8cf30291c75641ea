import site
from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"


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
