"""beatguard: the safety core of a motion-planning safety service for robot cells.

This package (the repository's planner/ folder) is the core: robot and cell models, the
detector, planning with OMPL, timing with ruckig and approval at the working beat. Its front
ends are subpackages that the core never imports: `beatguard.service` (the command line, the
zenoh service, request and reply JSON), `beatguard.bench`, `beatguard.viz`; the built-in
robot and cell files are `beatguard.robots`.

Public API:

    from beatguard import load_cell, check, check_batch, QueryOptions
    cell = load_cell("dual-ur5")               # built-in id or a path to a .toml cell file: a compiled Cell
    ws = cell.workspace()                       # scratch of the queries (one per thread)
    verdict = check(cell, cell.home, workspace=ws)   # Verdict: status, min_distance, closest, ...
    batch = check_batch(cell, states)           # BatchResult for an (N, n_joints) array
    padded = check(cell, q, workspace=ws, options=QueryOptions(padding=0.005))  # the margin + 5 mm
    cell = cell.with_loads(parse_loads([...], cell))   # replace the carried loads

A `Cell` is compiled and complete; what its file says is `cell.spec` (a `CellSpec`), and
`compile_cell(spec)` (or `spec.compile()`) compiles one. Query options (`QueryOptions`: a
margin, a padding, the mode, explain) travel with each query, never in a copy of the cell.

Units: metres, radians (prismatic joints in metres), seconds.
"""

# First: installs the cache locator of the kernels before any kernel module is imported
# (numba picks a function's cache when the function is decorated).
from . import kernel_cache  # noqa: F401  isort: skip
from .compilation import compile_cell
from .detector import (
    BatchResult,
    CheckMode,
    CheckStatus,
    JointLimitViolation,
    PairResult,
    Verdict,
    Workspace,
    WorldShape,
    check,
    check_batch,
    frame_poses,
    state_status,
    witness_points,
    workspace_for,
    world_shapes,
)
from .errors import BadInput, ModelError, UnknownName
from .geometry import Relation
from .loading import load_cell, load_robot, parse_loads
from .model import Cell, CellSpec, JointType, Load, Robot, ShapeKind, cell_digest
from .options import QueryOptions
from .validation import validate_state, validate_states

__all__ = [
    "BadInput",
    "BatchResult",
    "Cell",
    "CellSpec",
    "CheckMode",
    "CheckStatus",
    "JointLimitViolation",
    "JointType",
    "Load",
    "ModelError",
    "PairResult",
    "QueryOptions",
    "Relation",
    "Robot",
    "ShapeKind",
    "UnknownName",
    "Verdict",
    "Workspace",
    "WorldShape",
    "check",
    "cell_digest",
    "check_batch",
    "compile_cell",
    "frame_poses",
    "load_cell",
    "load_robot",
    "parse_loads",
    "state_status",
    "validate_state",
    "validate_states",
    "witness_points",
    "workspace_for",
    "world_shapes",
]
