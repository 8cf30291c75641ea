"""Warm-up of the compiled core, in one place: load (or, on a first run, compile) every kernel
Python calls, for the argument types Python passes, so that no check, plan or request pays for
it and one run leaves every kernel cached (`kernel_cache.kernels_cached`). (The front ends'
kernels, `beatguard.service.qfile_kernels`, warm up on their first use.)

`direct_calls` makes the hot paths' direct calls (`packed.Direct`), which loads their kernels;
`warm_up` makes them too and calls every other kernel once, on a cell's home state.
`detector`'s first workspace calls `direct_calls`, and `warm_up` when the kernels are not
cached for the current sources (a first run after install or update); the service calls
`warm_up` at its start (`planning.warm_up`).
"""

from __future__ import annotations

import numpy as np

from .batch_kernels import report_batch_kernel, sweep_motion_kernel
from .certificate import certify_scratch
from .curvature import curvature_bounds
from .detection import forward_kinematics, world_shapes_kernel
from .geometry import closest_points, relation
from .layout import MODE_MINIMUM, MODE_VERDICT, SHAPE_KIND, SPHERE_WIDTH
from .packed import (
    Direct,
    batch_entry,
    curve_entry,
    pack_pools,
    pack_scratch,
    polyline_entry,
    report_entry,
    segment_entry,
    status_entry,
)


def direct_calls(home: np.ndarray, m, s, p, margins: np.ndarray) -> tuple:
    """The direct calls (status, report, segment) of `packed.status_entry`, `report_entry` and
    `segment_entry`, made (so loaded or compiled) from example arguments: the state `home`, a
    workspace's packed model `m`, scratch `s` and pools `p`, the cell's margin table `margins`
    (`beatguard.margins.margin_table`: a read-only float64 vector, the type every caller passes)."""
    # The direct calls take q of any layout (a strided float64 vector too), so the example is one.
    q = np.repeat(np.asarray(home, dtype=np.float64), 2)[::2]
    return (
        Direct(status_entry, q, m, s, margins).call,
        Direct(report_entry, q, m, s, MODE_MINIMUM, margins).call,
        Direct(segment_entry, q, q, m, s, p, 1, margins).call,
    )


def warm_up(arrays, home: np.ndarray, margins: np.ndarray, m) -> None:
    """Call every kernel Python calls once, on the state `home` of the cell whose compiled tables
    are `arrays` (`CellArrays`) and packed model `m`, at its margin table `margins`; scratch of
    its own."""
    q = np.ascontiguousarray(home, dtype=np.float64)
    n_joints = q.shape[0]
    n_shapes, n_pairs = arrays.shape_i.shape[0], arrays.pairs.shape[0]
    frames = arrays.fixed_frames.copy()
    world = np.zeros((n_shapes, arrays.shape_f.shape[1]))
    spheres = np.zeros((n_shapes, SPHERE_WIDTH))
    i8, i64 = np.int8, np.int64
    s = pack_scratch(frames, world, spheres, np.zeros(n_pairs), np.zeros(n_pairs, i64), np.zeros(n_pairs, i64), np.zeros(n_pairs))
    p = pack_pools(*certify_scratch(n_joints, n_pairs, 1))
    direct_calls(q, m, s, p, margins)  # the hot paths' entries
    states = np.ascontiguousarray(q[None, :])
    batch_entry(states, m, MODE_VERDICT, margins, np.empty(1, i8), np.empty(1), np.empty(1, i64), np.empty((0, n_pairs)))
    knots = np.array([q, q])
    knot_d = np.full((2, n_pairs), np.inf)
    polyline_entry(knots, knot_d, m, s, p, margins)
    coeffs = np.zeros((1, n_joints, 6))
    coeffs[0, :, 0] = q  # the constant curve through the knots
    curve_entry(knots, knot_d, m, s, p, margins, coeffs, curvature_bounds(coeffs), np.zeros(1, i64), np.zeros(1), np.ones(1))
    # frame poses, world shapes, witness points
    forward_kinematics(q, arrays.joint_i, arrays.joint_f, frames)
    world_shapes_kernel(frames, arrays.shape_i, arrays.shape_f, world, spheres)
    kind = arrays.shape_i[0, SHAPE_KIND]
    relation(kind, world[0], kind, world[0])
    closest_points(kind, world[0], kind, world[0], np.zeros(6))
    # the batch paths of the command line (`beatguard.service.qfile`) and the approval's sweep
    report_batch_kernel(
        states,
        arrays.joint_i,
        arrays.joint_f,
        arrays.fixed_frames,
        arrays.shape_i,
        arrays.shape_f,
        arrays.pairs,
        margins,
        np.empty(1, i8),
        np.empty(1),
        np.empty(1, i64),
        np.empty(1, i64),
        np.empty(1, i64),
        np.empty(1, i64),
        np.empty((1, n_pairs), i64),
        np.empty((1, n_pairs), i64),
        np.empty((1, n_pairs)),
    )
    sweep_motion_kernel(
        states,
        arrays.joint_i,
        arrays.joint_f,
        arrays.fixed_frames,
        arrays.shape_i,
        arrays.shape_f,
        arrays.pairs,
        np.ascontiguousarray(arrays.pair_sweep.max(axis=1)),
        margins,
        1,
        np.empty(1, i8),
        np.empty(1),
        np.empty(1, i64),
        np.empty((1, n_pairs)),
    )
