from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def planar_cell():
    from beatguard import load_cell

    return load_cell(DATA / "planar_cell.toml")
