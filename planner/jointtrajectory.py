"""Trajectories in the shape of ROS `trajectory_msgs/JointTrajectory` (as JSON), read into the
cell's state vector.

    {"joint_names": ["left/shoulder_pan_joint", ...],
     "points": [{"positions": [...], "velocities": [...], "accelerations": [...],
                 "time_from_start": 0.5 | {"sec": 0, "nanosec": 500000000}}, ...]}

Every name must be one of the cell's joints, each at most once. A joint of the cell that the
message does not name must be given in `fixed` (name -> value, rad or m): it then stays there,
with velocity and acceleration 0; otherwise the message is refused. `velocities` and
`accelerations` are all-or-nothing over the points (ROS allows them empty). Units: rad or m,
seconds; `nanosec` in [0, 1e9).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import BadInput
from .model import Cell


@dataclass(frozen=True, slots=True)
class JointTrajectory:
    """A trajectory in the cell's state vector: `t` (K,) s, `q` (K, n); `qd`, `qdd` (K, n) or
    None when the message had none."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray | None
    qdd: np.ndarray | None


def _number(value, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise BadInput(f"{field}: expected a number, got {value!r}", field=field)
    x = float(value)
    if not math.isfinite(x):
        raise BadInput(f"{field}: expected a finite number, got {value!r}", field=field)
    return x


def _time(value, field: str) -> float:
    if isinstance(value, dict):
        unknown = sorted(set(value) - {"sec", "nanosec"})
        if unknown:
            raise BadInput(f"{field}: unknown key {unknown[0]!r} (expected sec, nanosec)", field=f"{field}.{unknown[0]}")
        sec, nsec = value.get("sec", 0), value.get("nanosec", 0)
        for key, x in (("sec", sec), ("nanosec", nsec)):
            if isinstance(x, bool) or not isinstance(x, int):
                raise BadInput(f"{field}.{key}: expected an integer, got {x!r}", field=f"{field}.{key}")
        if not 0 <= nsec < 1_000_000_000:
            raise BadInput(f"{field}.nanosec: expected 0 <= nanosec < 1e9, got {nsec}", field=f"{field}.nanosec")
        return sec + nsec * 1e-9
    return _number(value, field)


def _row(values, n: int, field: str) -> np.ndarray:
    if not isinstance(values, list):
        raise BadInput(f"{field}: expected a list of {n} numbers, got {type(values).__name__}", field=field)
    if len(values) != n:
        raise BadInput(f"{field}: expected {n} values (one per joint name), got {len(values)}", field=field)
    return np.array([_number(x, f"{field}[{i}]") for i, x in enumerate(values)])


def read_joint_trajectory(cell: Cell, message, fixed: dict | None = None) -> JointTrajectory:
    """The message (a dict, as JSON gives it) in the cell's state vector, or BadInput naming
    the field (`joint_names[2]`, `points[4].velocities[1]`, ...)."""
    if not isinstance(message, dict):
        raise BadInput("trajectory: expected an object with joint_names and points", field="trajectory")
    unknown = sorted(set(message) - {"joint_names", "points", "header"})
    if unknown:
        raise BadInput(f"{unknown[0]}: unknown key (a JointTrajectory has joint_names, points, header)", field=unknown[0])
    names = message.get("joint_names")
    if not isinstance(names, list) or not names:
        raise BadInput("joint_names: expected a non-empty list of joint names", field="joint_names")
    index = {name: i for i, name in enumerate(cell.joint_names)}
    seen = {}
    for i, name in enumerate(names):
        if not isinstance(name, str) or name not in index:
            raise BadInput(
                f"joint_names[{i}]: {name!r} is not a joint of cell {cell.id!r} ({', '.join(cell.joint_names)})",
                field=f"joint_names[{i}]",
            )
        if name in seen:
            raise BadInput(f"joint_names[{i}]: {name!r} is named twice (also at {seen[name]})", field=f"joint_names[{i}]")
        seen[name] = i
    fixed = dict(fixed or {})
    for name in fixed:
        if name not in index:
            raise BadInput(f"fixed: {name!r} is not a joint of cell {cell.id!r}", field=f"fixed.{name}")
        if name in seen:
            raise BadInput(f"fixed: {name!r} is also in joint_names", field=f"fixed.{name}")
    missing = [name for name in cell.joint_names if name not in seen and name not in fixed]
    if missing:
        raise BadInput(
            f"joint_names: joint(s) {', '.join(missing)} of cell {cell.id!r} are neither named nor given as fixed values",
            field="joint_names",
        )
    points = message.get("points")
    if not isinstance(points, list) or len(points) < 2:
        raise BadInput("points: expected at least 2 points", field="points")
    k, n, m = len(points), cell.n_joints, len(names)
    t = np.empty(k)
    q = np.zeros((k, n))
    qd = np.zeros((k, n))
    qdd = np.zeros((k, n))
    for name, value in fixed.items():
        q[:, index[name]] = _number(value, f"fixed.{name}")
    cols = [index[name] for name in names]
    has = {}
    for p, point in enumerate(points):
        field = f"points[{p}]"
        if not isinstance(point, dict):
            raise BadInput(f"{field}: expected an object", field=field)
        unknown = sorted(set(point) - {"positions", "velocities", "accelerations", "effort", "time_from_start"})
        if unknown:
            raise BadInput(f"{field}: unknown key {unknown[0]!r}", field=f"{field}.{unknown[0]}")
        if "time_from_start" not in point:
            raise BadInput(f"{field}.time_from_start: missing", field=f"{field}.time_from_start")
        t[p] = _time(point["time_from_start"], f"{field}.time_from_start")
        q[p, cols] = _row(point.get("positions"), m, f"{field}.positions")
        for key, out in (("velocities", qd), ("accelerations", qdd)):
            values = point.get(key, [])
            given = values != []
            if has.setdefault(key, given) != given:
                raise BadInput(f"{field}.{key}: given for some points and not others", field=f"{field}.{key}")
            if given:
                out[p, cols] = _row(values, m, f"{field}.{key}")
    bad = np.flatnonzero(np.diff(t) <= 0.0)
    if bad.size:
        p = int(bad[0]) + 1
        raise BadInput(
            f"points[{p}].time_from_start: {t[p]!r} s is not after the point before ({t[p - 1]!r} s)",
            field=f"points[{p}].time_from_start",
        )
    if has.get("accelerations") and not has.get("velocities"):
        raise BadInput("points[0].accelerations: accelerations need velocities too", field="points[0].accelerations")
    return JointTrajectory(t=t, q=q, qd=qd if has.get("velocities") else None, qdd=qdd if has.get("accelerations") else None)


__all__ = ["JointTrajectory", "read_joint_trajectory"]
