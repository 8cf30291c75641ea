"""Robot and cell description files shipped with beatguard (data only; no code depends on zenoh here).

`robots/<id>.toml` describes one manipulator, `robots/cells/<id>.toml` one cell. The format is
documented in docs/ROBOT_FORMAT.md.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["REPRODUCTION_SUFFIX", "robot_ids", "cell_ids", "planning_cell_ids", "robot_file", "cell_file"]

# Cells (and their robots) named `<id>-paper` reproduce the paper's printed geometry: their
# joint vectors are the paper's, not a controller's (docs/ROBOTS.md).
REPRODUCTION_SUFFIX = "-paper"


def _folder(*parts: str) -> Path:
    return Path(str(resources.files(__name__).joinpath(*parts)))


def robot_ids() -> list[str]:
    """Ids of the built-in robots (file stems in `robots/`)."""
    return sorted(p.stem for p in _folder().glob("*.toml"))


def cell_ids() -> list[str]:
    """Ids of the built-in cells (file stems in `robots/cells/`)."""
    return sorted(p.stem for p in _folder("cells").glob("*.toml"))


def planning_cell_ids() -> list[str]:
    """Ids of the built-in cells of the planning suites (bench/problems.json): every cell but the
    paper-reproduction cells (`*-paper`), which exist to reproduce the paper's key points and
    colliding poses, not to plan in."""
    return [c for c in cell_ids() if not c.endswith(REPRODUCTION_SUFFIX)]


def robot_file(robot_id: str) -> Path | None:
    """Path of a built-in robot file, or None."""
    path = _folder(f"{robot_id.lower()}.toml")
    return path if path.is_file() else None


def cell_file(cell_id: str) -> Path | None:
    """Path of a built-in cell file, or None."""
    path = _folder("cells", f"{cell_id.lower()}.toml")
    return path if path.is_file() else None
