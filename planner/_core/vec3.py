"""3-vectors as tuples of floats (numba keeps them in registers: no allocation), and shape rows
read as tuples: the leaf helpers shared by the distance kernels (`geometry.py`, `convex.py`)."""

from numba import njit


@njit(cache=True, nogil=True)
def _load(row):
    """The first 15 entries of a row as a tuple. The kernels below take rows as tuples: an array
    passed to a function that is not inlined costs reference counting (~35 ns a call here)."""
    return (
        row[0],
        row[1],
        row[2],
        row[3],
        row[4],
        row[5],
        row[6],
        row[7],
        row[8],
        row[9],
        row[10],
        row[11],
        row[12],
        row[13],
        row[14],
    )


@njit(cache=True, nogil=True)
def _vec(row, i):
    return (row[i], row[i + 1], row[i + 2])


@njit(cache=True, nogil=True)
def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit(cache=True, nogil=True)
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit(cache=True, nogil=True)
def _scale(a, s):
    return (a[0] * s, a[1] * s, a[2] * s)


@njit(cache=True, nogil=True)
def _axpy(s, a, b):
    """b + s * a"""
    return (b[0] + s * a[0], b[1] + s * a[1], b[2] + s * a[2])


@njit(cache=True, nogil=True)
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, nogil=True)
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True, nogil=True)
def _max_abs(a):
    return max(abs(a[0]), abs(a[1]), abs(a[2]))


@njit(cache=True, nogil=True)
def _put(out, i, x):
    out[i] = x[0]
    out[i + 1] = x[1]
    out[i + 2] = x[2]
