"""The wire contract, defined once: every operation's request and reply as typed structures.

docs/PROTOCOL.md describes them in prose; these `msgspec.Struct`s are the definition the
code uses. The handlers take each request's fields (`fields_of`), defaults and bounds from
here, the server and the client a plan's time limit (`plan_time_limit`), and `beatguard
schema` prints the JSON Schema (draft 2020-12) of all of them (`schemas`) for callers in other
languages. A request is still read by the strict JSON reader (`jsontext`) and checked by
`requests` (the messages name the field as they always did); the structures say what those
checks accept, and tests/test_contract.py holds the two together on real requests and replies.

Units: revolute joint values and load `rpy` in `units` (rad by default), lengths m, times s.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import msgspec
from beatguard.validation import MAX_TIME_LIMIT
from msgspec import Meta, Struct

from .codes import SERVICE_CODES

MAX_STATES = 100_000  # states (or samples, or waypoints) in one request
MAX_EXPLAIN_STATES = 1000  # states of one check request with explain (each adds every shape and pair)
MAX_REQUEST_ID = 200  # characters of a request_id
DEFAULT_TIME_LIMIT = 1.0  # s: a plan's time limit when the request gives none
DEFAULT_SPEED_SCALE = 1.0
# the bounds of `beatguard.validation` (its messages say them; tests/test_contract.py holds them equal)
MAX_BEAT = 1.0  # s
MAX_SPEED_SCALE = 1.0
SEED_END = 2**31  # seeds are in [1, SEED_END)

Number = float  # a JSON number (an integer is accepted where a number is)
State = Annotated[list[Number], Meta(description="one state in state-vector order (info -> joints), in `units`")]
States = Annotated[list[State], Meta(max_length=MAX_STATES)]
Units = Literal["rad", "deg"]
Interpolation = Literal["linear", "cubic", "quintic"]
RequestId = Annotated[str, Meta(max_length=MAX_REQUEST_ID, description="echoed by the reply")]
Digest = Annotated[str, Meta(pattern="^[0-9a-f]{64}$", description="SHA-256 of a cell (info -> digest)")]
Beat = Annotated[float, Meta(gt=0.0, le=MAX_BEAT, description="s")]
SpeedScale = Annotated[float, Meta(gt=0.0, le=MAX_SPEED_SCALE)]


class CellDefinition(Struct, forbid_unknown_fields=True, kw_only=True):
    """A cell sent with the request: its cell file's text (`cell_file`) or the file's data
    (`cell`: the object `beatguard.cell_from_dict` takes, the tables and keys of a cell file),
    exactly one of them, and the text of every robot file it names, keyed by the `[[robots]]
    model` as written there (docs/PROTOCOL.md "The caller's cell")."""

    cell_file: str | msgspec.UnsetType = msgspec.UNSET
    cell: dict[str, Any] | msgspec.UnsetType = msgspec.UNSET
    robot_files: dict[str, str]


# What a structure's JSON Schema says beyond its fields (msgspec writes no such rule of a Struct).
_SCHEMA_RULES = {"CellDefinition": {"oneOf": [{"required": ["cell_file"]}, {"required": ["cell"]}]}}


class Load(Struct, forbid_unknown_fields=True):
    """A load in the cell-file schema (docs/ROBOT_FORMAT.md): a box (`size`), sphere (`radius`) or
    cylinder (`radius`, `length`) on a robot's flange, placed by `xyz` (m) and `rpy` (`units`)."""

    name: str
    shape: Literal["box", "sphere", "cylinder"]
    robot: str | None = None
    radius: Number | None = None
    size: list[Number] | None = None
    length: Number | None = None
    xyz: list[Number] | None = None
    rpy: list[Number] | None = None


Loads = Annotated[list[Load], Meta(description="replaces the cell's loads for this request ([] removes them)")]

MAX_MARGINS = 64  # entries of a request's `margins`


class PairMarginEntry(Struct, forbid_unknown_fields=True):
    """A margin of this request's own (m) for the pairs of two shapes, each a shape name or a
    pattern (`*`, `?`, `[...]`): up always, down only as far as the cell's `[[collision.margin]]`
    `lowest` lets that pair go (docs/PROTOCOL.md "Margins per pair")."""

    pair: Annotated[list[str], Meta(min_length=2, max_length=2)]
    margin: Annotated[float, Meta(ge=0.0, description="m")]


Margins = Annotated[
    list[PairMarginEntry],
    Meta(max_length=MAX_MARGINS, description="margins of named pairs for this request, bounded by the cell"),
]


# --------------------------------------------------------------------------- requests
# Field order is the order the messages list them in ("allowed: ..."); the caller's cell
# (`cell_digest`, `cell_definition`) is read before the operation's fields (sentcell).

CALLER_CELL_FIELDS = ("cell_digest", "cell_definition")


class CheckRequest(Struct, forbid_unknown_fields=True):
    """`beatguard/<cell>/check`: exactly one of `q`, `states`, `pose`."""

    q: State | msgspec.UnsetType = msgspec.UNSET
    states: States | msgspec.UnsetType = msgspec.UNSET
    pose: str | msgspec.UnsetType = msgspec.UNSET
    units: Units = "rad"
    loads: Loads | None = None
    margins: Margins | None = None
    explain: bool = False
    request_id: RequestId | None = None
    cell_digest: Digest | None = None
    cell_definition: CellDefinition | None = None


class PlanRequest(Struct, forbid_unknown_fields=True):
    """`beatguard/<cell>/plan`: `start` and `goal` each a state or a pose name."""

    start: State | str
    goal: State | str
    units: Units = "rad"
    planner: str | None = None
    time_limit: Annotated[float, Meta(gt=0.0, le=MAX_TIME_LIMIT, description="s")] | None = DEFAULT_TIME_LIMIT
    beat: Beat | None = None
    speed_scale: SpeedScale | None = DEFAULT_SPEED_SCALE
    seed: Annotated[int, Meta(ge=1, lt=SEED_END)] | None = None
    loads: Loads | None = None
    margins: Margins | None = None
    stop_at_waypoints: bool = False
    request_id: RequestId | None = None
    cell_digest: Digest | None = None
    cell_definition: CellDefinition | None = None


class Trajectory(Struct):
    """Beat samples `t` (s) and `q` (K, n), with `qd` and `qdd` for cubic and quintic motion (a
    plan's reply trajectory is accepted as it is: its other keys are ignored)."""

    t: list[Number]
    q: States
    qd: States | None = None
    qdd: States | None = None
    interpolation: Interpolation | None = None
    beat: Number | None = None


class SecNanosec(Struct):
    sec: int
    nanosec: int


class JointTrajectoryPoint(Struct):
    positions: list[Number]
    time_from_start: Number | SecNanosec
    velocities: list[Number] | None = None
    accelerations: list[Number] | None = None


class JointTrajectory(Struct, forbid_unknown_fields=True):
    """ROS `trajectory_msgs/JointTrajectory` as JSON (rad, m, s)."""

    joint_names: list[str]
    points: list[JointTrajectoryPoint]
    header: Any = None
    interpolation: Interpolation | None = None


# Two untagged structures cannot be one msgspec union: the field is an object, its schema either.
TrajectoryOrMessage = Annotated[
    dict[str, Any],
    Meta(extra_json_schema={"anyOf": [{"$ref": "#/$defs/Trajectory"}, {"$ref": "#/$defs/JointTrajectory"}]}),
]


PLAN_OUTPUT_FIELDS = (
    "status",
    "reason",
    "planner",
    "seed",
    "timing_ms",
    "min_distance",
    "min_distance_at",
    "certified",
    "approval_id",
    "violation",
    "checks",
    "configurations_checked",
)

ApproveRequest = msgspec.defstruct(
    "ApproveRequest",
    [
        ("path", States | None, None),
        ("trajectory", TrajectoryOrMessage | None, None),
        ("units", Units, "rad"),
        ("loads", Loads | None, None),
        ("margins", Margins | None, None),
        ("beat", Beat | None, None),
        ("speed_scale", SpeedScale | None, DEFAULT_SPEED_SCALE),
        ("interpolation", Interpolation | None, None),
        ("fixed", dict[str, Number] | None, None),
        *((name, Any, None) for name in PLAN_OUTPUT_FIELDS),  # a plan's output, accepted back as it is: ignored
        ("request_id", RequestId | None, None),
        ("cell_digest", Digest | None, None),
        ("cell_definition", CellDefinition | None, None),
    ],
    module=__name__,
    forbid_unknown_fields=True,
    namespace={
        "__doc__": "`beatguard/<cell>/approve`: a path, a trajectory, or both as a plan's reply has them (its "
        "other keys, `PLAN_OUTPUT_FIELDS`, are accepted and ignored)."
    },
)


class InfoRequest(Struct, forbid_unknown_fields=True):
    """`beatguard/<cell>/info`."""

    loads: Loads | None = None
    units: Units = "rad"
    request_id: RequestId | None = None
    cell_digest: Digest | None = None
    cell_definition: CellDefinition | None = None


def fields_of(request: type[Struct], *, request_id: bool = True) -> tuple[str, ...]:
    """The fields an operation's handler reads, in order (the caller's cell is read before it)."""
    names = tuple(n for n in request.__struct_fields__ if n not in CALLER_CELL_FIELDS)
    return names if request_id else tuple(n for n in names if n != "request_id")


def plan_time_limit(request) -> float:
    """A plan request's time limit (s) for its deadline (the server's) and reply timeout (the
    client's): the request's, clamped to [0, MAX_TIME_LIMIT], or the default when it is absent
    or no number (the handler reports that)."""
    limit = request.get("time_limit", DEFAULT_TIME_LIMIT) if isinstance(request, dict) else DEFAULT_TIME_LIMIT
    if isinstance(limit, bool) or not isinstance(limit, (int, float)) or not math.isfinite(limit):
        limit = DEFAULT_TIME_LIMIT
    return min(max(float(limit), 0.0), MAX_TIME_LIMIT)


# --------------------------------------------------------------------------- replies
# Non-finite numbers are written as null (docs/OUTPUT.md).

Distance = Annotated[float, Meta(description="m; negative: penetration depth")] | None


class Reply(Struct, kw_only=True):
    """Every reply names the digest it was computed on and echoes the request id."""

    cell_digest: Digest
    request_id: RequestId


class Pair(Struct):
    a: str
    b: str
    distance: Distance
    relation: str
    a_shape: int | msgspec.UnsetType = msgspec.UNSET
    b_shape: int | msgspec.UnsetType = msgspec.UNSET
    margin: Annotated[float, Meta(description="m: the pair's own margin, where it has one")] | msgspec.UnsetType = msgspec.UNSET


class JointLimitViolation(Struct):
    joint: str
    value: float
    range: Annotated[list[float], Meta(min_length=2, max_length=2)]


class Verdict(Struct):
    """One state's verdict: the object `beatguard check --json` prints (docs/OUTPUT.md)."""

    cell: str
    valid: bool
    status: Literal["valid", "collision", "joint_limit"]
    min_distance: Distance
    margin: float
    closest: Pair | None
    collisions: list[Pair]
    joint_limit_violations: list[JointLimitViolation]
    pairs_checked: int
    elapsed_us: float
    shapes: list[dict[str, Any]] | msgspec.UnsetType = msgspec.UNSET  # with explain
    pairs: list[Pair] | msgspec.UnsetType = msgspec.UNSET  # with explain


class CheckReply(Verdict, kw_only=True):
    """The reply to a check of `q` or `pose` (the fields of `Reply` too)."""

    cell_digest: Digest
    request_id: RequestId


class CheckStatesReply(Reply):
    """The reply to a check of `states`: one verdict per state, in order."""

    cell: str
    results: list[Verdict]


class TimedTrajectory(Struct):
    beat: float
    duration: float
    t: list[float]
    q: list[list[float]]
    qd: list[list[float]]
    qdd: list[list[float]] | None
    interpolation: Interpolation


class MinimumAt(Struct):
    """Where the smallest clearance was: the time (s) and the pair."""

    t: float
    a: str
    b: str


class ApprovalReply(Reply):
    """The reply to approve (and plan): `beatguard approve --json` / `plan --json`."""

    status: Literal["approved", "rejected", "no_path"]
    reason: str
    planner: str | None
    seed: int | None
    timing_ms: dict[str, float]
    path: list[list[float]] | None
    trajectory: TimedTrajectory | None
    min_distance: Distance
    min_distance_at: MinimumAt | None
    certified: bool
    approval_id: str | None
    configurations_checked: int | msgspec.UnsetType = msgspec.UNSET
    checks: int | msgspec.UnsetType = msgspec.UNSET
    violation: dict[str, Any] | msgspec.UnsetType = msgspec.UNSET


class PlanReply(ApprovalReply):
    """The reply to plan."""


class Joint(Struct):
    name: str
    type: str
    range: list[float]
    max_velocity: float
    max_acceleration: float
    max_jerk: float
    home: float
    unit: Literal["rad", "m"]


class InfoReply(Reply):
    """The reply to info: `beatguard info --json`."""

    cell: str
    name: str
    description: str
    robots: list[dict[str, Any]]
    n_joints: int
    joints: list[Joint]
    shapes: list[dict[str, Any]]
    loads: list[dict[str, Any]]
    platform: dict[str, Any] | None
    margin: float
    beat: float
    pairs: int
    checked_pairs: list[list[str]]
    pair_margins: list[dict[str, Any]]
    static_pairs: list[dict[str, Any]]
    poses: dict[str, list[float]]
    digest: Digest


ServiceCode = Literal[tuple(str(code) for code in SERVICE_CODES)]  # type: ignore[valid-type]


class ErrorReply(Struct, kw_only=True):
    """An `err` reply (docs/PROTOCOL.md "Error codes"): never a verdict or an approval."""

    error: ServiceCode
    message: str
    field: str | msgspec.UnsetType = msgspec.UNSET
    retry_after_s: float | msgspec.UnsetType = msgspec.UNSET  # busy
    cell_digest: Digest | msgspec.UnsetType = msgspec.UNSET  # cell_mismatch: the service's
    caller_cell_digest: str | msgspec.UnsetType = msgspec.UNSET  # cell_mismatch: the request's


OPERATIONS: dict[str, tuple[type[Struct], tuple[type[Struct], ...]]] = {
    "check": (CheckRequest, (CheckReply, CheckStatesReply)),
    "plan": (PlanRequest, (PlanReply,)),
    "approve": (ApproveRequest, (ApprovalReply,)),
    "info": (InfoRequest, (InfoReply,)),
}

DRAFT = "https://json-schema.org/draft/2020-12/schema"


def _schema(types: tuple[type[Struct], ...]) -> dict:
    """One self-contained schema (draft 2020-12) accepting any of `types`."""
    refs, defs = msgspec.json.schema_components(types + (Trajectory, JointTrajectory))
    refs = refs[: len(types)]
    for name, rules in _SCHEMA_RULES.items():
        if name in defs:
            defs[name] = {**defs[name], **rules}
    out = {"$schema": DRAFT}
    out.update({"anyOf": list(refs)} if len(refs) > 1 else refs[0])
    out["$defs"] = defs
    return out


def schemas() -> dict:
    """`{"check": {"request": ..., "reply": ..., "error": ...}, "plan": ..., "approve": ...,
    "info": ...}`: the JSON Schema of every operation's request, its `ok` reply and its `err`
    reply (what `beatguard schema` prints)."""
    return {
        op: {"request": _schema((request,)), "reply": _schema(replies), "error": _schema((ErrorReply,))}
        for op, (request, replies) in OPERATIONS.items()
    }


__all__ = [
    "MAX_EXPLAIN_STATES",
    "MAX_MARGINS",
    "MAX_STATES",
    "OPERATIONS",
    "ApproveRequest",
    "CheckRequest",
    "ErrorReply",
    "InfoRequest",
    "PlanRequest",
    "fields_of",
    "plan_time_limit",
    "schemas",
]
