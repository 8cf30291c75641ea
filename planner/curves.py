"""Motions between samples as the controller executes them: piecewise polynomials per joint.

A motion is M pieces between M + 1 knot times t_0 < t_1 < ... < t_M (s). On piece k each
joint is a polynomial of degree <= 5 in the piece's own parameter u = (t - t_k) / h_k in
[0, 1], h_k = t_{k+1} - t_k:

    q_j(u) = c0 + c1 u + c2 u^2 + c3 u^3 + c4 u^4 + c5 u^5,   `Curve.coeffs[k, j]` = (c0..c5)

(rad or m). Linear interpolation is c2..c5 = 0; a cubic Hermite piece (positions and
velocities at both knots) has c4 = c5 = 0; a quintic one matches accelerations too; a ruckig
segment (seven phases of constant jerk) is cut at its phase ends into cubics.

The chord bound. On a sub-interval [u0, u1] of a piece (length h = u1 - u0), let e(u) be the
joint's distance from the chord through q(u0) and q(u1). Then e(u0) = e(u1) = 0 and e'' = q'',
so if |q''| <= A on the piece (A in rad per unit u squared), |e(u)| <= A h^2 / 8 on [u0, u1].
Derivation: at an interior extremum u* of e, e'(u*) = 0; Taylor from u* to the nearer end
(distance r <= h / 2) gives 0 = e(u*) + e''(xi) r^2 / 2, so |e(u*)| <= A r^2 / 2 <= A h^2 / 8.
`curvature_bounds` gives A per piece and joint: the exact maximum of |q''| (q'' is a
polynomial of degree <= 3: its ends and the roots of q''' = 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._core.curvature import curvature_bounds, evaluate
from .errors import BadInput

DEGREE = 5
WIDTH = DEGREE + 1  # coefficients per joint and piece


@dataclass(frozen=True, slots=True)
class Curve:
    """A motion as piecewise polynomials: `times` (M + 1,) s, strictly increasing; `coeffs`
    (M, n, 6) per piece and joint in the piece's parameter u in [0, 1] (module docstring);
    `model` the interpolation it came from ('linear', 'cubic', 'quintic' or 'ruckig')."""

    times: np.ndarray
    coeffs: np.ndarray
    model: str

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0])

    @property
    def knots(self) -> np.ndarray:
        """Positions at the M + 1 knot times (M + 1, n)."""
        first = self.coeffs[:, :, 0]
        last = self.coeffs.sum(axis=2)[-1:]
        return np.concatenate([first, last])

    def sample(self, times) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities, accelerations (len(times), n) at `times` (s), clipped to the
        motion's span."""
        t = np.clip(np.asarray(times, dtype=np.float64), self.times[0], self.times[-1])
        k = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2)
        h = self.times[k + 1] - self.times[k]
        u = (t - self.times[k]) / h
        c = self.coeffs[k]  # (N, n, 6)
        x = u[:, None]
        # Horner, in the order of `evaluate` (the certificate's): the same positions, bit for bit
        q = c[..., 0] + x * (c[..., 1] + x * (c[..., 2] + x * (c[..., 3] + x * (c[..., 4] + x * c[..., 5]))))
        qd = c[..., 1] + x * (2 * c[..., 2] + x * (3 * c[..., 3] + x * (4 * c[..., 4] + x * 5 * c[..., 5])))
        qdd = 2 * c[..., 2] + x * (6 * c[..., 3] + x * (12 * c[..., 4] + x * 20 * c[..., 5]))
        return q, qd / h[:, None], qdd / (h * h)[:, None]


def _times(t, field: str) -> np.ndarray:
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1 or t.shape[0] < 2:
        raise BadInput(f"{field}: expected at least 2 times, got shape {t.shape}", field=field)
    if not np.isfinite(t).all():
        raise BadInput(f"{field}: non-finite time at index {int(np.flatnonzero(~np.isfinite(t))[0])}", field=field)
    bad = np.flatnonzero(np.diff(t) <= 0.0)
    if bad.size:
        i = int(bad[0]) + 1
        raise BadInput(f"{field}: times must increase strictly; index {i} ({t[i]!r} s) is not after {t[i - 1]!r} s", field=field)
    return t


def hermite(t, q, qd=None, qdd=None) -> Curve:
    """The spline through samples `q` (N, n) at times `t` (N,) s: linear without `qd`, cubic
    Hermite with velocities `qd` (N, n), quintic Hermite with accelerations `qdd` too."""
    t = _times(t, "t")
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[0] != t.shape[0]:
        raise BadInput(f"q: expected {t.shape[0]} rows (one per time), got shape {q.shape}", field="q")
    h = np.diff(t)[:, None]  # (M, 1)
    m, n = q.shape[0] - 1, q.shape[1]
    c = np.zeros((m, n, WIDTH))
    p0, p1 = q[:-1], q[1:]
    if qd is None:
        if qdd is not None:
            raise BadInput("qdd: accelerations need velocities (qd) too", field="qdd")
        c[:, :, 0] = p0
        c[:, :, 1] = p1 - p0
        return Curve(times=t, coeffs=c, model="linear")
    qd = np.asarray(qd, dtype=np.float64)
    if qd.shape != q.shape:
        raise BadInput(f"qd: expected shape {q.shape}, got {qd.shape}", field="qd")
    v0, v1 = qd[:-1] * h, qd[1:] * h  # in units of u
    if qdd is None:
        c[:, :, 0] = p0
        c[:, :, 1] = v0
        c[:, :, 2] = 3 * (p1 - p0) - 2 * v0 - v1
        c[:, :, 3] = 2 * (p0 - p1) + v0 + v1
        return Curve(times=t, coeffs=c, model="cubic")
    qdd = np.asarray(qdd, dtype=np.float64)
    if qdd.shape != q.shape:
        raise BadInput(f"qdd: expected shape {q.shape}, got {qdd.shape}", field="qdd")
    a0, a1 = qdd[:-1] * h * h, qdd[1:] * h * h
    c[:, :, 0] = p0
    c[:, :, 1] = v0
    c[:, :, 2] = a0 / 2
    c[:, :, 3] = 10 * (p1 - p0) - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1
    c[:, :, 4] = -15 * (p1 - p0) + 8 * v0 + 7 * v1 + 1.5 * a0 - a1
    c[:, :, 5] = 6 * (p1 - p0) - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1
    return Curve(times=t, coeffs=c, model="quintic")


def from_timed_path(timed) -> Curve:
    """A `timing.TimedPath` as cubic pieces between its segments' phase ends (exact: each
    phase has constant jerk, so the path parameter is a cubic in time there, and the joints
    are the waypoint line through it)."""
    from .timing import _A, _J, _P, _PHASES, _START, _V

    times, rows = [0.0], []
    table = timed.profiles
    if table is None:  # ruckig's profiles were not readable (`timing.profiles_readable`)
        raise ValueError("from_timed_path: the timed path has no phase table (ruckig's profiles are not readable)")
    for seg in range(len(timed.segments)):
        a = timed.waypoints[seg]
        delta = timed.waypoints[seg + 1] - a
        t0 = float(timed.starts[seg])
        if timed.segments[seg] is None:
            continue
        for ph in range(_PHASES):
            start = table[seg, _START + ph]
            end = table[seg, ph]
            h = end - start
            if not h > 0.0:
                continue
            p, v, ac, j = table[seg, _P + ph], table[seg, _V + ph], table[seg, _A + ph], table[seg, _J + ph]
            # s(u) = p + v h u + a h^2 u^2 / 2 + j h^3 u^3 / 6, then q = a + s delta
            s = np.array([p, v * h, ac * h * h / 2, j * h**3 / 6, 0.0, 0.0])
            row = s[None, :] * delta[:, None]
            row[:, 0] += a
            rows.append(row)
            times.append(t0 + end)
    if not rows:  # a path that never moves: one constant piece
        c = np.zeros((1, timed.waypoints.shape[1], WIDTH))
        c[0, :, 0] = timed.waypoints[0]
        return Curve(times=np.array([0.0, max(timed.duration, 1e-9)]), coeffs=c, model="ruckig")
    return Curve(times=np.array(times), coeffs=np.array(rows), model="ruckig")


def deviation(a, h):
    """The chord bound A h^2 / 8 (see the module docstring) for curvature bounds `a` and a
    sub-interval of length h (units of u)."""
    return np.asarray(a) * (h * h / 8.0)


__all__ = ["Curve", "curvature_bounds", "deviation", "evaluate", "from_timed_path", "hermite"]
