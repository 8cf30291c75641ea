"""Validation of JSON requests (decoded to Python objects), shared by the CLI and the service.

Every error is a BadInput naming the field. Units: `"units": "rad"` (default) or `"deg"`
applies to revolute joint values and load `rpy`; prismatic joints are always metres.
"""

from __future__ import annotations

import hashlib
import json
import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from beatguard import BadInput, Cell, QueryOptions, parse_loads
from beatguard.margins import PairMargin, margin_table
from beatguard.validation import validate_beat

from . import contract
from .contract import MAX_STATES


def units_scale(data: dict) -> str:
    units = data.get("units", "rad")
    if units not in ("rad", "deg"):
        raise BadInput(f'units: expected "rad" or "deg", got {units!r}', field="units")
    return units


def _number_list(value, field: str) -> list[float]:
    if not isinstance(value, (list, tuple)):
        raise BadInput(f"{field}: expected a list of numbers, got {type(value).__name__}", field=field)
    out = []
    for k, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise BadInput(f"{field}[{k}]: expected a number, got {v!r}", field=field)
        if not math.isfinite(v):
            raise BadInput(f"{field}[{k}]: expected a finite number, got {v!r}", field=field)
        out.append(float(v))
    return out


_FLOAT = {float}


def joint_vector(cell: Cell, value, field: str, units: str) -> np.ndarray:
    """One state (rad / m) from a JSON list in `units`."""
    if value.__class__ is list and len(value) == cell.n_joints and set(map(type, value)) == _FLOAT:
        total = sum(value)  # finite only when every value is (an overflow to inf takes the long way)
        if total - total == 0.0:
            q = np.array(value)
            return np.where(cell.revolute_mask, np.radians(q), q) if units == "deg" else q
    if not isinstance(value, (list, tuple)):
        raise BadInput(f"{field}: expected a list of {cell.n_joints} numbers, got {type(value).__name__}", field=field)
    if len(value) != cell.n_joints:
        raise BadInput(
            f"{field}: expected {cell.n_joints} joint values for cell {cell.id!r} "
            f"({', '.join(cell.joint_names)}), got {len(value)}",
            field=field,
        )
    bad = [cell.joint_names[k] for k, v in enumerate(value) if isinstance(v, float) and not math.isfinite(v)]
    if bad:
        raise BadInput(f"{field}: non-finite value for joint(s) {', '.join(bad)}", field=field)
    q = np.asarray(_number_list(value, field))
    if units == "deg":
        q = np.where(cell.revolute_mask, np.radians(q), q)
    return q


def state_or_pose(cell: Cell, value, field: str, units: str) -> np.ndarray:
    """One state (rad / m): a JSON list in `units`, or the name of one of the cell's poses
    (`"home"`, a `[poses]` name of the cell file; its values are the cell's, whatever `units`)."""
    if not isinstance(value, str):
        return joint_vector(cell, value, field, units)
    try:
        return cell.pose(value)
    except BadInput as exc:
        raise BadInput(f"{field}: {exc} (or give joint values: a list of {cell.n_joints} numbers)", field=field) from None


def joint_matrix(cell: Cell, value, field: str, units: str, *, min_rows: int = 1) -> np.ndarray:
    """Many states (K, n) from a JSON list of lists; a bad row is a BadInput with `index` = its position."""
    if not isinstance(value, (list, tuple)):
        raise BadInput(f"{field}: expected a list of states, got {type(value).__name__}", field=field)
    if not min_rows <= len(value) <= MAX_STATES:
        raise BadInput(f"{field}: expected {min_rows} to {MAX_STATES} states, got {len(value)}", field=field)
    rows = []
    for k, row in enumerate(value):
        where = f"{field}[{k}]"
        try:
            rows.append(joint_vector(cell, row, where, units))
        except BadInput as exc:
            detail = str(exc).removeprefix(where).removeprefix(": ")
            raise BadInput(str(exc), field=exc.field, index=k, detail=detail) from None
    return np.array(rows)


LOADED_CELLS = 32  # cells with request loads kept, by a digest of the loads (a plant cycles through a few)
_loaded: OrderedDict = OrderedDict()  # (base cell id, units, loads digest) -> (base cell, cell with those loads)
_loaded_lock = threading.Lock()


def cell_for_request(cell: Cell, data: dict, units: str) -> Cell:
    """The cell with the request's `loads` (when given) in place of its own.

    The latest `LOADED_CELLS` results are kept by a SHA-256 digest of the loads as given
    (canonical JSON) and the units: loads that come again cost a lookup; new loads compile
    only their own rows (`Cell.with_loads`)."""
    loads = data.get("loads")
    if loads is None:
        return cell
    try:
        text = json.dumps(loads, sort_keys=True, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError):
        text = None  # not plain JSON (NaN, objects from Python callers): parse_loads names the field
    key = None
    if text is not None:
        key = (id(cell), units, hashlib.sha256(text.encode()).digest())
        with _loaded_lock:
            found = _loaded.get(key)
            if found is not None and found[0] is cell:  # `is`: an id is only unique while its cell lives
                _loaded.move_to_end(key)
                return found[1]
    loaded = cell.with_loads(parse_loads(loads, cell, angle_unit=units))
    if key is not None:
        with _loaded_lock:
            _loaded[key] = (cell, loaded)
            while len(_loaded) > LOADED_CELLS:
                _loaded.popitem(last=False)
    return loaded


def optional_number(data: dict, key: str, default):
    value = data.get(key, default)
    if value is None:
        return default
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise BadInput(f"{key}: expected a finite number, got {value!r}", field=key)
    return value


def flag(data: dict, key: str) -> bool:
    value = data.get(key, False)
    if not isinstance(value, bool):
        raise BadInput(f"{key}: expected true or false, got {value!r}", field=key)
    return value


def require_object(data, what: str = "request") -> dict:
    if not isinstance(data, dict):
        raise BadInput(f"{what}: expected a JSON object, got {type(data).__name__}", field=what)
    return data


def reject_unknown(data: dict, allowed: tuple[str, ...]) -> None:
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise BadInput(f"unknown field(s) {', '.join(unknown)}; allowed: {', '.join(allowed)}", field=unknown[0])


INTERPOLATIONS = ("linear", "cubic", "quintic")  # a trajectory's motion between its samples, as the controller runs it


@dataclass(frozen=True, slots=True)
class ApproveRequest:
    """A path (K, n) to time and approve, or a timed trajectory (`t` (K,) s, `q` (K, n)) with its
    `interpolation` between samples: `linear`, `cubic` (Hermite, velocities `qd` (K, n)) or
    `quintic` (also accelerations `qdd`); rad, m, s."""

    path: np.ndarray | None
    t: np.ndarray | None
    q: np.ndarray | None
    qd: np.ndarray | None = None
    qdd: np.ndarray | None = None
    interpolation: str = "linear"


def parse_approve(cell: Cell, data, extra_keys: tuple[str, ...] = ()) -> ApproveRequest:
    """`{"path": [[...], ...]}` or `{"trajectory": {"t": [...], "q": [[...], ...]}}` (optionally
    `"qd"`, `"qdd"` in the request's units per second, per second squared) or a trajectory in
    the shape of ROS `trajectory_msgs/JointTrajectory` (`{"joint_names", "points"}`, rad, m, s;
    joints it does not name given in `"fixed"`), with `"interpolation"` `linear` (default),
    `cubic` (needs velocities) or `quintic` (needs accelerations too). A path and a trajectory
    both at once only as a plan's output gives them: the trajectory is what is checked, and the
    path must be its path (`_same_path`), else BadInput naming `path`."""
    data = require_object(data)
    reject_unknown(data, contract.fields_of(contract.ApproveRequest, request_id=False) + extra_keys)
    units = units_scale(data)
    interpolation = data.get("interpolation")
    given = data.get("trajectory").get("interpolation") if isinstance(data.get("trajectory"), dict) else None
    if interpolation is not None and given is not None and interpolation != given:
        raise BadInput(
            f"interpolation: {interpolation!r}, but the trajectory says {given!r} (a plan's reply names the "
            "motion it approved): give one",
            field="interpolation",
        )
    interpolation = interpolation or given or "linear"
    if interpolation not in INTERPOLATIONS:
        raise BadInput(
            f"interpolation: expected one of {', '.join(INTERPOLATIONS)}, got {interpolation!r}", field="interpolation"
        )
    trajectory = data.get("trajectory")
    if trajectory is None:
        if data.get("path") is None:
            raise BadInput('path: give "path" (waypoints) or "trajectory" ({"t", "q"})', field="path")
        if interpolation != "linear" or "fixed" in data:
            key = "interpolation" if interpolation != "linear" else "fixed"
            raise BadInput(f"{key}: applies to a trajectory; a path is timed by ruckig", field=key)
        return ApproveRequest(joint_matrix(cell, data["path"], "path", units, min_rows=2), None, None)
    trajectory = require_object(trajectory, "trajectory")
    if "joint_names" in trajectory or "points" in trajectory:
        message = {k: v for k, v in trajectory.items() if k != "interpolation"}  # ours, not the message's
        t, q, qd, qdd = _ros_trajectory(cell, message, data, units)
    else:
        if "fixed" in data:
            raise BadInput("fixed: applies to a trajectory with joint_names (ROS JointTrajectory)", field="fixed")
        for key in ("t", "q"):
            if key not in trajectory:
                raise BadInput(f"trajectory.{key}: required field is missing", field=f"trajectory.{key}")
        t = np.array(_number_list(trajectory["t"], "trajectory.t"))
        q = joint_matrix(cell, trajectory["q"], "trajectory.q", units, min_rows=2)
        qd, qdd = (_rates(cell, trajectory, key, units, len(q)) for key in ("qd", "qdd"))
    need = {"linear": (), "cubic": ("qd",), "quintic": ("qd", "qdd")}[interpolation]
    for key, rows in (("qd", qd), ("qdd", qdd)):
        if key in need and rows is None:
            what = "velocities" if key == "qd" else "accelerations"
            raise BadInput(
                f"trajectory.{key}: interpolation {interpolation!r} needs the samples' {what}", field=f"trajectory.{key}"
            )
    if data.get("path") is not None:
        _same_path(cell, joint_matrix(cell, data["path"], "path", units, min_rows=2), q, trajectory.get("beat"))
    if interpolation == "linear":
        qd = qdd = None  # a linear motion is its samples (a plan's output carries qd: it is not the model)
    return ApproveRequest(None, t, q, qd, qdd if interpolation == "quintic" else None, interpolation)


def _rates(cell: Cell, trajectory: dict, key: str, units: str, rows: int) -> np.ndarray | None:
    """`trajectory.qd` or `.qdd` (K, n) in the request's units per s (per s^2), or None."""
    if trajectory.get(key) is None:
        return None
    out = joint_matrix(cell, trajectory[key], f"trajectory.{key}", units, min_rows=2)
    if len(out) != rows:
        raise BadInput(
            f"trajectory.{key}: expected {rows} rows (one per sample of trajectory.q), got {len(out)}", field=f"trajectory.{key}"
        )
    return out


def _ros_trajectory(cell: Cell, trajectory: dict, data: dict, units: str):
    """A ROS JointTrajectory (rad, m, s: `units` must be rad) into (t, q, qd, qdd)."""
    from beatguard.jointtrajectory import read_joint_trajectory

    if units != "rad":
        raise BadInput("units: a ROS JointTrajectory is in rad, m and s; leave units out", field="units")
    fixed = data.get("fixed")
    if fixed is not None and not isinstance(fixed, dict):
        raise BadInput("fixed: expected an object of joint name -> value (rad or m)", field="fixed")
    try:
        jt = read_joint_trajectory(cell, trajectory, fixed)
    except BadInput as exc:
        if (exc.field or "").startswith("fixed"):
            raise
        raise BadInput(f"trajectory.{exc}", field=f"trajectory.{exc.field}") from None
    return jt.t, jt.q, jt.qd, jt.qdd


def _same_path(cell: Cell, path: np.ndarray, q: np.ndarray, beat) -> None:
    """A request with both `path` and `trajectory` (a plan's output): the trajectory must be that
    path timed, or the request gives two motions and only one would be checked. It starts at the
    first waypoint, ends at the last, and passes every waypoint in order, each to within one
    beat's travel at the joints' velocity limits (the motion rests at each waypoint; the beat
    samples need not fall on it). BadInput naming `path`."""
    try:
        step = validate_beat(beat, cell)
    except BadInput:
        step = cell.beat  # the request's beat is reported by its own check
    reach = np.array([j.max_velocity for j in cell.joints]) * step
    for end, k, i in (("first", 0, 0), ("last", -1, -1)):
        if not (np.abs(path[k] - q[i]) <= reach).all():
            raise BadInput(
                f'path: its {end} waypoint is not the trajectory\'s {end} state: give either "path" or '
                '"trajectory", or both as a plan\'s output has them (the trajectory timing the path)',
                field="path",
            )
    at = 0
    for k, waypoint in enumerate(path):
        near = np.flatnonzero((np.abs(q[at:] - waypoint) <= reach).all(axis=1))
        if not len(near):
            raise BadInput(
                f"path[{k}]: the trajectory does not pass this waypoint (after the ones before it): give "
                'either "path" or "trajectory", or both as a plan\'s output has them',
                field="path",
                index=k,
                detail="the trajectory does not pass this waypoint",
            )
        at += int(near[0])


def query_options(cell: Cell, data: dict) -> QueryOptions | None:
    """The request's `margins` (`[{"pair": [a, b], "margin": m}, ...]`, m) as query options,
    checked against what `cell` lets a request lower (`beatguard.margins.margin_table`); None
    without them. BadInput naming `margins[i]` and its field."""
    entries = data.get("margins")
    if entries is None:
        return None
    if not isinstance(entries, list):
        raise BadInput(f'margins: expected a list of {{"pair": [a, b], "margin": m}}, got {entries!r}'[:300], field="margins")
    if len(entries) > contract.MAX_MARGINS:
        raise BadInput(f"margins: at most {contract.MAX_MARGINS} entries, got {len(entries)}", field="margins")
    out = []
    for i, entry in enumerate(entries):
        where = f"margins[{i}]"
        if not isinstance(entry, dict):
            raise BadInput(f'{where}: expected {{"pair": [a, b], "margin": m}}, got {entry!r}'[:300], field=where)
        unknown = sorted(set(entry) - {"pair", "margin"})
        if unknown:
            raise BadInput(
                f"{where}: unknown field(s) {', '.join(unknown)}; allowed: pair, margin", field=f"{where}.{unknown[0]}"
            )
        pair = entry.get("pair")
        if not isinstance(pair, list) or len(pair) != 2 or not all(isinstance(x, str) and x for x in pair):
            raise BadInput(
                f"{where}.pair: expected [name, name] (shape names or patterns), got {pair!r}"[:300], field=f"{where}.pair"
            )
        value = entry.get("margin")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value < math.inf:
            raise BadInput(f"{where}.margin: expected a number >= 0 (m), got {value!r}"[:300], field=f"{where}.margin")
        out.append(PairMargin(pair[0], pair[1], float(value)))
    options = QueryOptions(margins=tuple(out))
    margin_table(cell, options)  # refused here, before anything is checked
    return options
