"""Validation of the core's arguments, once at the door (the kernels trust what comes out).

Every function returns the value in the form the core uses (float64 arrays, floats, ints) or
raises `BadInput` naming the field, and, for a list of states, the index of the bad one.
Units: states in rad / m (state-vector order), times in s.
"""

from __future__ import annotations

import os

import numpy as np

from .errors import BadInput
from .model import Cell

MAX_TIME_LIMIT = 60.0  # s: the longest planning time limit a request may ask for


def validate_state(cell: Cell, q, field: str = "q") -> np.ndarray:
    """`q` as a float64 vector of the cell's joint count, or BadInput naming `field`."""
    try:
        arr = np.asarray(q, dtype=np.float64)
    except (TypeError, ValueError):
        raise BadInput(f"{field}: expected {cell.n_joints} numbers, got {q!r}", field=field) from None
    if arr.shape != (cell.n_joints,):
        got = f"{arr.shape[0]} values" if arr.ndim == 1 else f"shape {arr.shape}"
        raise BadInput(
            f"{field}: expected {cell.n_joints} joint values for cell {cell.id!r} ({', '.join(cell.joint_names)}), got {got}",
            field=field,
        )
    if not np.isfinite(arr).all():
        bad = [cell.joint_names[i] for i in np.flatnonzero(~np.isfinite(arr))]
        raise BadInput(f"{field}: non-finite value for joint(s) {', '.join(bad)}", field=field)
    return arr


def validate_states(cell: Cell, states, field: str = "states") -> np.ndarray:
    """`states` as a C-contiguous (N, n_joints) float64 array, or BadInput naming `field`."""
    try:
        arr = np.ascontiguousarray(states, dtype=np.float64)
    except (TypeError, ValueError):
        raise BadInput(f"{field}: expected a list of states of {cell.n_joints} numbers", field=field) from None
    if arr.ndim != 2 or arr.shape[1] != cell.n_joints:
        raise BadInput(f"{field}: expected shape (N, {cell.n_joints}), got {arr.shape}", field=field)
    if not np.isfinite(arr).all():
        rows = sorted(set(np.argwhere(~np.isfinite(arr))[:, 0].tolist()))
        k = rows[0]
        bad = [cell.joint_names[j] for j in np.flatnonzero(~np.isfinite(arr[k]))]
        detail = f"non-finite value for joint(s) {', '.join(bad)}"
        more = f" (non-finite values in {len(rows)} states)" if len(rows) > 1 else ""
        raise BadInput(f"{field}[{k}]: {detail}{more}", field=field, index=k, detail=detail)
    return arr


def validate_beat(beat, cell: Cell) -> float:
    """The beat interval (s) of a request: the cell's default, or a positive number up to 1 s."""
    if beat is None:
        return cell.beat
    if isinstance(beat, bool) or not isinstance(beat, (int, float)) or not 0.0 < beat <= 1.0:  # NaN fails too
        raise BadInput(f"beat: expected a number of seconds in (0, 1], got {beat!r}", field="beat")
    return float(beat)


def validate_path(cell: Cell, path, field: str = "path") -> np.ndarray:
    """A waypoint path (K >= 2, n_joints) as a float64 array."""
    path = validate_states(cell, path, field=field)
    if len(path) < 2:
        raise BadInput(f"{field}: expected at least 2 waypoints, got {len(path)}", field=field)
    return path


def validate_time_limit(time_limit) -> float:
    """A planning time limit in s, in (0, MAX_TIME_LIMIT]."""
    if (
        isinstance(time_limit, bool) or not isinstance(time_limit, (int, float)) or not 0.0 < time_limit <= MAX_TIME_LIMIT
    ):  # fmt: skip  (NaN fails the range too)
        raise BadInput(f"time_limit: expected seconds in (0, {MAX_TIME_LIMIT:g}], got {time_limit!r}", field="time_limit")
    return float(time_limit)


def validate_seed(seed) -> int:
    """A random seed in [1, 2^31); None draws one from the operating system."""
    if seed is None:
        return int.from_bytes(os.urandom(4), "little") % (2**31 - 1) + 1
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 < seed < 2**31:
        raise BadInput(f"seed: expected an integer in [1, 2^31), got {seed!r}", field="seed")
    return seed


def validate_speed_scale(speed_scale: float) -> float:
    """The scale of the velocity limits, in (0, 1] (accelerations scale by its square, jerks by its cube)."""
    if not isinstance(speed_scale, (int, float)) or isinstance(speed_scale, bool) or not 0.0 < speed_scale <= 1.0:
        raise BadInput(f"speed_scale: expected a number in (0, 1], got {speed_scale!r}", field="speed_scale")
    return float(speed_scale)
