"""Planning with OMPL: the detector as OMPL's state validity checker and motion validator.

    result = plan(cell, start, goal, planner="RRTConnect", time_limit=1.0, seed=7)

The state space is the whole cell's joint vector (both arms of a dual-arm cell together,
revolute and prismatic joints alike), bounded by the joint ranges. The safety plugin for
other OMPL users is `DetectorValidityChecker` (is a state valid, and its clearance) and
`CertifiedMotionValidator` (is the straight motion between two states provably clear: the
same proof the approval uses, see `approval.py`); `setup_ompl` wires both into a
`SimpleSetup`.

Only an exact OMPL solution goes on to time parametrization and approval; an approximate
one is `no_path`. Units: rad / m, seconds.

A `Deadline` bounds a plan in wall time (the service's: counted from the request's arrival):
OMPL's search stops at `solve_by` through its termination condition, the checker and the
motion validator refuse everything once `answer_by` has passed (so the path simplifier gives
up at once), and `plan` raises `PlanStopped` instead of returning a result when the deadline
passed or the plan was cancelled before its answer was complete. The approval itself is not
interrupted: it is bounded by its work budget (`approval.APPROVAL_BUDGET`).
"""

from __future__ import annotations

import ctypes
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from . import detector
from ._core.layout import Certification, CertifyStatus, certification
from ._core.warmup import warm_up as core_warm_up
from .approval import Approval, approve_timed_path
from .blending import shortcut_for_time
from .curves import hermite
from .detector import CheckStatus, Workspace, check, state_status, workspace_for
from .errors import BadInput
from .model import Cell
from .options import QueryOptions
from .timing import TimedPath, time_parametrize
from .validation import validate_beat, validate_seed, validate_speed_scale, validate_state, validate_time_limit

ou.setLogLevel(ou.LOG_WARN)  # OMPL's Info lines would land in the CLI's JSON on stdout

# Planners by lower-case name; aliases in the notation users type.
_PLANNER_NAMES = (
    "RRTConnect",
    "RRT",
    "RRTstar",
    "InformedRRTstar",
    "SORRTstar",
    "BITstar",
    "AORRTC",
    "PRM",
    "PRMstar",
    "FMT",
    "BFMT",
    "KPIECE1",
    "BKPIECE1",
    "LBKPIECE1",
)
PLANNERS = {name.lower(): getattr(og, name) for name in _PLANNER_NAMES if hasattr(og, name)}
_ALIASES = {
    "rrt*": "rrtstar",
    "bit*": "bitstar",
    "prm*": "prmstar",
    "informedrrt*": "informedrrtstar",
    "sorrt*": "sorrtstar",
    "fmt*": "fmt",
    "bfmt*": "bfmt",
    "kpiece": "kpiece1",
}
DEFAULT_PLANNER = "RRTConnect"
MOTION_BUDGET = 512  # subdivisions per motion check before the planner treats the motion as blocked
PLANNING_PADDING = 0.005  # m: the planner keeps this much more than the margin, so approval has room to prove
PLANNER_RANGE = 0.5  # joint-space step (rad / m, Euclidean) of tree-growing planners
_seed_lock = threading.Lock()  # OMPL's seed is process-global: seeding and setup happen under this lock


def planner_class(name: str):
    """The OMPL planner class for a (case-insensitive) name or alias; BadInput names the field."""
    if not isinstance(name, str):
        raise BadInput(f"planner: expected a planner name, got {name!r}", field="planner")
    key = _ALIASES.get(name.lower(), name.lower())
    if key not in PLANNERS:
        known = ", ".join(cls.__name__ for cls in PLANNERS.values())
        raise BadInput(f"planner: unknown planner {name!r}; available: {known}", field="planner")
    return PLANNERS[key]


def _state_array(state, n: int) -> np.ndarray:
    return np.array([state[i] for i in range(n)], dtype=np.float64)


_capsule = ctypes.pythonapi.PyCapsule_New
_capsule.restype = ctypes.py_object
_capsule.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_void_p]


class StateReader:
    """Reads OMPL states of a real-vector space into float64 vectors: OMPL's own `serialize`
    copies a state's n doubles into a reused buffer (about 0.07 us, against 1.2 us for reading
    12 values one by one through the bindings). Each thread has its own two buffers; a vector
    returned is overwritten by that thread's next read into the same slot (0 or 1).

    The copy is used only when the space serializes a state as exactly its n values, checked
    once here on a probe state; otherwise states are read value by value."""

    def __init__(self, space, n: int) -> None:
        self.n = n
        self._local = threading.local()
        self._serialize = space.serialize if self._serialize_copies(space) else None

    def _serialize_copies(self, space) -> bool:
        """The probe: whether `space.serialize` into a capsule copies a probe state's n values."""
        if space.getSerializationLength() != 8 * self.n:
            return False
        probe = space.allocState()  # owned by the bindings (freed with the Python object)
        try:
            for i in range(self.n):
                probe[i] = 0.5 + i
            out, capsule = self._buffer()
            space.serialize(capsule, probe)
            return bool(np.array_equal(out, 0.5 + np.arange(self.n)))
        except TypeError:  # bindings that take no capsule for `void *`: read value by value
            return False

    def _buffer(self) -> tuple[np.ndarray, object]:
        out = np.zeros(self.n)
        # nanobind takes a `void *` as a capsule named "nb_handle"; `out` outlives it (kept beside it)
        return out, _capsule(out.ctypes.data, b"nb_handle", None)

    def read(self, state, slot: int = 0) -> np.ndarray:
        """The state's values (rad / m) in this thread's buffer `slot` (0 or 1)."""
        if self._serialize is None:
            return _state_array(state, self.n)
        buffers = getattr(self._local, "buffers", None)
        if buffers is None:
            buffers = self._local.buffers = (self._buffer(), self._buffer())
        out, capsule = buffers[slot]
        self._serialize(capsule, state)
        return out


class PlanStopped(Exception):
    """A plan ended before its answer was complete: its deadline passed (`cancelled` False) or
    it was cancelled (True, e.g. the service is stopping). There is no result: never an approval."""

    def __init__(self, message: str, *, cancelled: bool = False) -> None:
        super().__init__(message)
        self.cancelled = cancelled


class Cancel:
    """A cancellation that plans share: `set()` stops every plan whose `Deadline` carries it,
    its OMPL search included (`PlannerTerminationCondition.terminate`), from any thread."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self._lock = threading.Lock()
        self._searches: set = set()  # the termination conditions of the searches running now

    def is_set(self) -> bool:
        return self._event.is_set()

    def set(self) -> None:
        self._event.set()
        with self._lock:
            for condition in self._searches:
                condition.terminate()

    def _add(self, condition) -> None:
        with self._lock:
            self._searches.add(condition)
        if self._event.is_set():  # set just before the search was registered
            condition.terminate()

    def _remove(self, condition) -> None:
        with self._lock:
            self._searches.discard(condition)


@dataclass(frozen=True, slots=True)
class Deadline:
    """When a plan must end, as `time.monotonic()` instants (s): OMPL's search stops at
    `solve_by` at the latest; past `answer_by` (>= solve_by) the plan stops and raises
    `PlanStopped`; `cancel` (optional) stops it at once when set."""

    solve_by: float
    answer_by: float
    cancel: Cancel | None = None

    @classmethod
    def after(cls, start: float, time_limit: float, grace: float, cancel: Cancel | None = None) -> Deadline:
        """Search until `start` + `time_limit`, answer by `grace` s later (`start`: time.monotonic())."""
        return cls(start + time_limit, start + time_limit + max(0.0, grace), cancel)

    @property
    def cancelled(self) -> bool:
        return self.cancel is not None and self.cancel.is_set()

    def passed(self) -> bool:
        """True once the plan must stop: `answer_by` has passed or the plan was cancelled."""
        return self.cancelled or time.monotonic() >= self.answer_by

    def check(self, what: str) -> None:
        """Raise PlanStopped when the plan must stop (`what`: the step it stops before)."""
        if self.cancelled:
            raise PlanStopped(f"the plan was cancelled before {what}", cancelled=True)
        late = time.monotonic() - self.answer_by
        if late >= 0.0:
            raise PlanStopped(f"the plan's deadline passed {late:.2f} s before {what}")


class _Workspaces:
    """The workspaces of one checker, one per thread (OMPL calls a checker from several threads:
    PRM), each taken once per thread and passed explicitly to every check."""

    __slots__ = ("cell", "_local")

    def __init__(self, cell: Cell) -> None:
        self.cell = cell
        self._local = threading.local()

    def get(self) -> Workspace:
        ws = getattr(self._local, "workspace", None)
        if ws is None:
            ws = self._local.workspace = workspace_for(self.cell)  # the thread's, shared by its checkers
        return ws


class DetectorValidityChecker(ob.StateValidityChecker):
    """beatguard's detector as an OMPL state validity checker (thread-safe: one workspace per thread).

    `isValid`: inside the joint ranges and no pair of the collision matrix below the margin
    (`options.margin_for(cell)`: the planner pads the cell's margin).
    `clearance`: the exact minimum signed distance (m; negative = penetration depth).
    `stop` (optional, a callable): once it returns True, every state is refused unchecked (a
    plan past its deadline: whatever still asks, the simplifier, ends at once).
    """

    def __init__(self, si, cell: Cell, stop: Callable[[], bool] | None = None, options: QueryOptions | None = None) -> None:
        super().__init__(si)
        self.cell = cell
        self.options = options
        self.n = cell.n_joints
        self.checks = 0
        self.stop = stop
        self._lock = threading.Lock()  # OMPL calls from several threads (PRM): counts stay exact
        self._reader = StateReader(si.getStateSpace(), cell.n_joints)
        self._workspaces = _Workspaces(cell)

    def isValid(self, state) -> bool:
        if self.stop is not None and self.stop():
            return False
        with self._lock:
            self.checks += 1
        q = self._reader.read(state)
        return state_status(self.cell, q, self._workspaces.get(), self.options) == CheckStatus.VALID

    def clearance(self, state) -> float:
        ws = self._workspaces.get()
        return check(self.cell, _state_array(state, self.n), workspace=ws, options=self.options).min_distance


class CertifiedMotionValidator(ob.MotionValidator):
    """OMPL motion validator: a straight joint-space motion is valid only when it is proven
    clear (both ends valid, every pair's sweep bound cleared, bisecting where needed).

    Thread-safe, as OMPL requires: each thread certifies with its own workspace and scratch;
    the counts `motions`, `configurations` and `unproven` (motions refused although no
    contact was found: the budget or the resolution was reached) are kept under a lock.
    `stop` (optional, a callable): once it returns True, every motion is refused unchecked.
    """

    def __init__(
        self,
        si,
        cell: Cell,
        budget: int = MOTION_BUDGET,
        stop: Callable[[], bool] | None = None,
        options: QueryOptions | None = None,
    ) -> None:
        super().__init__(si)
        self.cell = cell
        self.options = options
        self._workspaces = _Workspaces(cell)
        self.n = cell.n_joints
        self.budget = budget
        self.stop = stop
        self.motions = 0
        self.configurations = 0
        self.unproven = 0  # motions refused with no contact found (budget or resolution reached)
        self._lock = threading.Lock()
        self._reader = StateReader(si.getStateSpace(), cell.n_joints)
        self.certify(cell.home, cell.home)  # load (or compile) the kernel now, not inside a planning time limit

    def certify(self, qa: np.ndarray, qb: np.ndarray) -> Certification:
        """Certify the straight motion qa -> qb (rad / m, each a float64 vector of the cell's
        length; BadInput otherwise) with this thread's workspace, at the options' margin."""
        ws = self._workspaces.get()
        return certification(detector.segment_certificate(self.cell, qa, qb, self.budget, ws, self.options))

    def checkMotion(self, s1, s2) -> bool:
        if self.stop is not None and self.stop():
            return False
        found = self.certify(self._reader.read(s1, 0), self._reader.read(s2, 1))
        with self._lock:
            self.motions += 1
            self.configurations += 2 + found.configurations
            self.unproven += found.status in (CertifyStatus.BUDGET, CertifyStatus.UNPROVEN)
        return found.certified


def state_space(cell: Cell) -> ob.RealVectorStateSpace:
    """The cell's joint space, bounded by the joint ranges (rad / m)."""
    space = ob.RealVectorStateSpace(cell.n_joints)
    bounds = ob.RealVectorBounds(cell.n_joints)
    for i, (lo, hi) in enumerate(zip(cell.lower, cell.upper)):
        bounds.setLow(i, float(lo))
        bounds.setHigh(i, float(hi))
    space.setBounds(bounds)
    return space


@dataclass
class OmplSetup:
    """A SimpleSetup wired to a cell's detector, with the plugin objects kept alive beside it."""

    setup: og.SimpleSetup
    space: ob.RealVectorStateSpace
    checker: DetectorValidityChecker
    motion: CertifiedMotionValidator


def setup_ompl(cell: Cell, stop: Callable[[], bool] | None = None, options: QueryOptions | None = None) -> OmplSetup:
    """A `SimpleSetup` on the cell's joint space with beatguard's checker and motion validator
    (`stop`: see `DetectorValidityChecker`), both checking at `options.margin_for(cell)` (the
    cell's margin without options)."""
    space = state_space(cell)
    ss = og.SimpleSetup(space)
    si = ss.getSpaceInformation()
    checker = DetectorValidityChecker(si, cell, stop, options)
    ss.setStateValidityChecker(checker)
    motion = CertifiedMotionValidator(si, cell, stop=stop, options=options)
    si.setMotionValidator(motion)
    return OmplSetup(ss, space, checker, motion)


class PlanStatus(Enum):
    APPROVED = "approved"
    REJECTED = "rejected"
    NO_PATH = "no_path"

    def __str__(self) -> str:
        return self.value


@dataclass
class PlanResult:
    """What `plan` did: status, reason, the path and its approval, timings (ms)."""

    status: PlanStatus
    reason: str
    planner: str
    seed: int
    path: np.ndarray | None = None
    approval: Approval | None = None
    timing_ms: dict = field(default_factory=dict)
    checks: int = 0
    violation: dict | None = None
    timed: TimedPath | None = None
    motions: int = 0  # motions the planner asked the certified validator about
    motions_unproven: int = 0  # of those, refused with no contact found (budget or resolution reached)
    # The motion approved, `.sample(times)` -> positions, velocities, accelerations (rad, /s, /s^2):
    # the quintic spline through the approval's beat samples (a `curves.Curve`, what the approval id
    # covers) for a plan timed through its waypoints, `timed` for a rest-to-rest one.
    motion: object = None


def simplify_path(simplifier, path) -> None:
    """Shorten an OMPL path in place with the deterministic parts of OMPL's simplifier: drop
    needless vertices, then pull the path tight (rope shortcutting), then drop vertices again.
    (OMPL's full `simplifySolution` is time-bounded and random: it would make the same seed
    give different paths.)"""
    simplifier.reduceVertices(path)
    simplifier.ropeShortcutPath(path)
    simplifier.reduceVertices(path)


def _endpoint_problem(verdict, which: str) -> dict | None:
    if verdict.valid:
        return None
    if verdict.joint_limit_violations:
        v = verdict.joint_limit_violations[0]
        return {"kind": "joint_limit", "at": which, "joint": v.joint, "value": v.value, "limit": [v.lower, v.upper]}
    c = verdict.collisions[0]
    return {"kind": "collision", "at": which, "a": c.a, "b": c.b, "distance": c.distance}


def plan(
    cell: Cell,
    start,
    goal,
    *,
    planner: str = DEFAULT_PLANNER,
    time_limit: float = 1.0,
    simplify: bool = True,
    seed: int | None = None,
    beat: float | None = None,
    speed_scale: float = 1.0,
    padding: float = PLANNING_PADDING,
    deadline: Deadline | None = None,
    stop_at_waypoints: bool = False,
    options: QueryOptions | None = None,
) -> PlanResult:
    """Plan from `start` to `goal` (rad / m), time the path with ruckig, approve it at the beat.

    The path is timed through its interior waypoints (`blending.approve_blended`: the motion
    approved is the quintic spline through the beat samples, stopping at a waypoint wherever
    a blend cannot be certified), after the waypoints whose neighbours' straight motion is
    certified at the cell's margin are dropped where that makes the approved motion faster
    (`blending.shortcut_for_time`); with `stop_at_waypoints`, rest-to-rest at every waypoint
    of the simplified path on the straight lines between them (`timing.time_parametrize`).
    `PlanResult.path` is the path timed, `.motion` the motion approved (`.sample(times)`: the
    quintic through the beat samples, or `timed`), `.timed` always the rest-to-rest timing of
    that path.

    The planner keeps `padding` (m) beyond the cell's margin; the approval checks the margin.
    `options`: the query's margins (`QueryOptions.margin`, `.margins`; its padding adds to
    `padding` in the search only), for the end checks, the search and the approval alike.
    With a `deadline`, the search gets `time_limit` s or until `deadline.solve_by`, whichever
    comes first, and the plan raises `PlanStopped` when the deadline passes (or it is
    cancelled) before the answer is complete (checked before each step; see the module).

    Raises BadInput for malformed arguments; an invalid start or goal is a REJECTED result
    naming the colliding pair (or the joint) before any planning.
    """
    t_total = time.perf_counter()
    start = validate_state(cell, start, field="start")
    goal = validate_state(cell, goal, field="goal")
    cls = planner_class(planner)
    time_limit = validate_time_limit(time_limit)
    beat = validate_beat(beat, cell)
    speed_scale = validate_speed_scale(speed_scale)
    seed = validate_seed(seed)
    name = cls.__name__
    ws = workspace_for(cell)  # this thread's: the end checks and the approval (the planner's threads take theirs)
    extra_padding = 0.0
    if options is not None and options.padding:  # the query's padding is the search's only
        extra_padding, options = options.padding, replace(options, padding=0.0)
    ends = []
    for q, which in ((start, "start"), (goal, "goal")):
        verdict = check(cell, q, workspace=ws, options=options)
        ends.append(verdict.min_distance - verdict.margin)  # the deciding pair's clearance over its margin
        problem = _endpoint_problem(verdict, which)
        if problem is not None:
            where = f"{problem['a']} - {problem['b']}" if "a" in problem else problem["joint"]
            return PlanResult(
                PlanStatus.REJECTED,
                f"{which} state is invalid: {problem['kind']} ({where})",
                name,
                seed,
                timing_ms={"total": (time.perf_counter() - t_total) * 1e3},
                violation=problem,
            )

    # Both ends must stay valid for the padded planner: pad at most half their spare clearance.
    padding = max(0.0, min(padding, 0.5 * min(ends))) + extra_padding
    search = QueryOptions(padding=padding) if options is None else replace(options, padding=padding)
    with _seed_lock:
        # A seed set before the setup and planner create their random generators gives the same
        # path for the same seed (OMPL logs a spurious error when it is not the process's first).
        ou.setLogLevel(ou.LOG_NONE)
        ou.RNG.setSeed(seed)
        ou.setLogLevel(ou.LOG_WARN)
        stop = None if deadline is None else deadline.passed
        wired = setup_ompl(cell, stop, search)  # the planner's margin: the query's + padding
        wired.motion.configurations = 0
        ss, space = wired.setup, wired.space
        s_start, s_goal = space.allocState(), space.allocState()
        for i in range(cell.n_joints):
            s_start[i] = float(start[i])
            s_goal[i] = float(goal[i])
        ss.setStartAndGoalStates(s_start, s_goal)
        algorithm = cls(ss.getSpaceInformation())
        if hasattr(algorithm, "setRange"):
            algorithm.setRange(PLANNER_RANGE)
        ss.setPlanner(algorithm)
        ss.setup()
    t0 = time.perf_counter()
    if deadline is None:
        status = ss.solve(time_limit)
    else:
        deadline.check("the search")
        # OMPL's own timed condition (evaluated in C++: a Python one deadlocks planners that
        # search on threads of their own, PRM) for the time limit from now and the deadline
        # (which counts from the request's arrival), terminated at once by a cancellation.
        condition = ob.timedPlannerTerminationCondition(max(0.0, min(time_limit, deadline.solve_by - time.monotonic())))
        if deadline.cancel is not None:
            deadline.cancel._add(condition)
        try:
            status = ss.solve(condition)
        finally:
            if deadline.cancel is not None:
                deadline.cancel._remove(condition)
        deadline.check("the simplification")
    t_plan = (time.perf_counter() - t0) * 1e3
    timing = {"plan": t_plan}
    # PlannerStatus is truthy for approximate solutions too: only EXACT_SOLUTION counts.
    if status.getStatus() != ob.PlannerStatus.EXACT_SOLUTION or not ss.haveExactSolutionPath():
        timing["total"] = (time.perf_counter() - t_total) * 1e3
        return PlanResult(
            PlanStatus.NO_PATH,
            f"{name}: {status.asString()} within {time_limit:g} s",
            name,
            seed,
            timing_ms=timing,
            checks=wired.checker.checks + wired.motion.configurations,
            motions=wired.motion.motions,
            motions_unproven=wired.motion.unproven,
        )
    t0 = time.perf_counter()
    solution = ss.getSolutionPath()
    if simplify:
        simplify_path(ss.getPathSimplifier(), solution)
    timing["simplify"] = (time.perf_counter() - t0) * 1e3
    path = np.array([_state_array(solution.getState(k), cell.n_joints) for k in range(solution.getStateCount())])
    if deadline is not None:  # past the deadline the simplifier was refused everything: the plan ends here
        deadline.check("the time parametrization")
    t0 = time.perf_counter()
    timed = time_parametrize(cell, path, speed_scale)
    timing["parametrize"] = (time.perf_counter() - t0) * 1e3
    if deadline is not None:
        deadline.check("the approval")
    t0 = time.perf_counter()
    if stop_at_waypoints:
        approval, motion = approve_timed_path(cell, timed, beat, workspace=ws, options=options), timed
    else:
        approval, motion, timed = shortcut_for_time(cell, timed, beat, workspace=ws, options=options)
        path = timed.waypoints
        if approval.interpolation == "quintic":  # what was certified, and what its id covers
            motion = hermite(approval.t, approval.q, approval.qd, approval.qdd)
    if deadline is not None:  # an answer complete only after the deadline is not given
        deadline.check("the answer")
    timing["approve"] = (time.perf_counter() - t0) * 1e3
    timing["total"] = (time.perf_counter() - t_total) * 1e3
    checks = wired.checker.checks + wired.motion.configurations
    status_ = PlanStatus.APPROVED if approval.approved else PlanStatus.REJECTED
    return PlanResult(
        status_,
        approval.reason,
        name,
        seed,
        path,
        approval,
        timing,
        checks,
        approval.violation.as_dict() if approval.violation else None,
        timed,
        wired.motion.motions,
        wired.motion.unproven,
        motion,
    )


def warm_up(cell: Cell) -> None:
    """Load (or, on a first run, compile) every kernel (`_core.warmup.warm_up`) and set OMPL up
    for `cell`, so that no request pays for it."""
    ws = workspace_for(cell)
    core_warm_up(cell.arrays, cell.home, ws.margins, ws.packed_model)
    check(cell, cell.home)
    setup_ompl(cell)
