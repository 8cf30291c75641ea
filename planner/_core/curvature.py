"""Compiled curve kernels: the curvature bound of polynomial pieces and their evaluation.

The coefficients and the chord bound are those of `beatguard.curves` (see its docstring):
`Curve.coeffs[k, j]` = (c0..c5) of joint j on piece k, in the piece's parameter u in [0, 1].
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _abs_second_max(c):
    """max over u in [0, 1] of |q''(u)| for one joint's coefficients c (6,)."""
    # q''(u) = 2 c2 + 6 c3 u + 12 c4 u^2 + 20 c5 u^3; q'''(u) = 6 c3 + 24 c4 u + 60 c5 u^2
    b0, b1, b2, b3 = 2.0 * c[2], 6.0 * c[3], 12.0 * c[4], 20.0 * c[5]
    best = max(abs(b0), abs(b0 + b1 + b2 + b3))
    qa, qb, qc = 3.0 * b3, 2.0 * b2, b1  # roots of q''' in (0, 1)
    if qa != 0.0:
        disc = qb * qb - 4.0 * qa * qc
        if disc >= 0.0:
            r = np.sqrt(disc)
            for u in ((-qb - r) / (2.0 * qa), (-qb + r) / (2.0 * qa)):
                if 0.0 < u < 1.0:
                    best = max(best, abs(b0 + u * (b1 + u * (b2 + u * b3))))
    elif qb != 0.0:
        u = -qc / qb
        if 0.0 < u < 1.0:
            best = max(best, abs(b0 + u * (b1 + u * (b2 + u * b3))))
    return best


@njit(cache=True, nogil=True)
def curvature_bounds(coeffs):
    """A (M, n): the largest |d^2 q_j / du^2| on each piece (rad or m per unit u squared),
    slightly enlarged against rounding (the bound is used as a certificate)."""
    m, n = coeffs.shape[0], coeffs.shape[1]
    out = np.empty((m, n))
    for k in range(m):
        for j in range(n):
            a = _abs_second_max(coeffs[k, j])
            s = abs(coeffs[k, j, 2]) + abs(coeffs[k, j, 3]) + abs(coeffs[k, j, 4]) + abs(coeffs[k, j, 5])
            out[k, j] = a + 64.0 * 2.220446049250313e-16 * 20.0 * s
    return out


@njit(cache=True, nogil=True, inline="always")
def evaluate(coeffs, k, u, out):
    """Positions of piece k at parameter u into out (n,) (Horner)."""
    for j in range(coeffs.shape[1]):
        c = coeffs[k, j]
        out[j] = c[0] + u * (c[1] + u * (c[2] + u * (c[3] + u * (c[4] + u * c[5]))))
