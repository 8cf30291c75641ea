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
    cell = cell.with_obstacles([{"name": "post", ...}])   # replace the obstacles ([[obstacles]] entries)
    result = plan(cell, start, goal)            # PlanResult: OMPL, ruckig timing, approval at the beat
    approval = approve_path(cell, [start, goal])   # Approval of a joint-space path at the beat

A `Cell` is compiled and complete; what its file says is `cell.spec` (a `CellSpec`), and
`compile_cell(spec)` (or `spec.compile()`) compiles one. Query options (`QueryOptions`: a
margin, a padding, the mode, explain) travel with each query, never in a copy of the cell.

Units: metres, radians (prismatic joints in metres), seconds.

The names of planning and approval (`plan`, `approve_path`, ...) are imported on first use
(PEP 562 module `__getattr__`), so that `import beatguard` loads neither OMPL nor ruckig. The
compiled core, `beatguard._core` (kernels, packed arguments, table layout, the kernels' cache
and their warm-up), is private.
"""

from importlib import import_module

# First: the compiled core's package installs the kernels' cache locator before any kernel
# module is imported (numba picks a function's cache when the function is decorated).
from . import _core  # noqa: F401  isort: skip
from ._core.geometry import Relation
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
from .loading import cell_from_dict, load_cell, load_robot, parse_loads, parse_obstacles
from .margins import PairMargin
from .model import Cell, CellSpec, JointType, Load, MarginRule, Padding, Robot, ShapeKind, cell_digest
from .options import QueryOptions
from .validation import validate_state, validate_states

# Imported on first use (`__getattr__`), name -> module: planning imports OMPL, approval ruckig.
_LAZY = {
    "Approval": "approval",
    "ApprovalStatus": "approval",
    "Violation": "approval",
    "ViolationKind": "approval",
    "approve_path": "approval",
    "approve_spline": "approval",
    "approve_timed_path": "approval",
    "approve_trajectory": "approval",
    "PlanResult": "planning",
    "PlanStatus": "planning",
    "plan": "planning",
}


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(f".{module}", __name__), name)
    globals()[name] = value  # the next look-up finds it without `__getattr__`
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


__all__ = [
    "Approval",
    "ApprovalStatus",
    "BadInput",
    "BatchResult",
    "Cell",
    "CellSpec",
    "CheckMode",
    "CheckStatus",
    "JointLimitViolation",
    "JointType",
    "Load",
    "MarginRule",
    "ModelError",
    "Padding",
    "PairMargin",
    "PairResult",
    "PlanResult",
    "PlanStatus",
    "QueryOptions",
    "Relation",
    "Robot",
    "ShapeKind",
    "UnknownName",
    "Verdict",
    "Violation",
    "ViolationKind",
    "Workspace",
    "WorldShape",
    "approve_path",
    "approve_spline",
    "approve_timed_path",
    "approve_trajectory",
    "cell_digest",
    "cell_from_dict",
    "check",
    "check_batch",
    "compile_cell",
    "frame_poses",
    "load_cell",
    "load_robot",
    "parse_loads",
    "parse_obstacles",
    "plan",
    "state_status",
    "validate_state",
    "validate_states",
    "witness_points",
    "workspace_for",
    "world_shapes",
]
