"""The compiled layout's names: every column, row offset, kind code and result code of the
flat tables the kernels read and write.

`compilation.compile_cell` writes these tables (`CellArrays`), the kernels (`detection.py`,
`certificate.py`, `geometry.py`, `convex.py`) read them, and Python code that looks into them
(`detector.py`) names their columns from here. The kernels use the module-level integer
constants as compile-time constants (numba freezes module globals), so a named column costs
nothing at run time. What each table, column and row holds is specified once, in
docs/LAYOUT.md (with the checklists for adding a joint or shape kind); the comments below
only name each constant's place.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

# --- joint kinds and DH conventions -------------------------------------------------------

JOINT_REVOLUTE = 0  # DH: q adds to theta; URDF: a rotation by q about the axis (rad)
JOINT_PRISMATIC = 1  # DH: q adds to d; URDF: a translation by q along the axis (m)

DH_STANDARD = 0  # T = RotZ(theta) TransZ(d) TransX(a) RotX(alpha)  (the paper's eq. 1)
DH_MODIFIED = 1  # Craig: T = RotX(alpha) TransX(a) RotZ(theta) TransZ(d)
FORM_URDF = 2  # T = Origin(xyz, rpy) Rot(axis, q) (revolute) or Origin Trans(axis * q) (prismatic)


class JointType(IntEnum):
    REVOLUTE = JOINT_REVOLUTE
    PRISMATIC = JOINT_PRISMATIC

    @property
    def label(self) -> str:
        return self.name.lower()


class Convention(IntEnum):
    """The form of a robot's joints: Denavit–Hartenberg (standard, modified) or URDF-style."""

    STANDARD = DH_STANDARD
    MODIFIED = DH_MODIFIED
    URDF = FORM_URDF

    @property
    def label(self) -> str:
        return self.name.lower()


# --- shape kinds ---------------------------------------------------------------------------

KIND_CAPSULE = 0
KIND_SPHERE = 1
KIND_BOX = 2
KIND_HALFSPACE = 3  # ShapeKind.PLANE: the solid behind a plane
KIND_CYLINDER = 4  # a solid right circular cylinder between two cap centres (the capsule row)
KIND_HULL = 5  # a convex polytope given by its vertices (obstacles only)


class ShapeKind(IntEnum):
    """Shape codes of `shape_i[:, SHAPE_KIND]`, as the kernels dispatch on them."""

    CAPSULE = KIND_CAPSULE
    SPHERE = KIND_SPHERE
    BOX = KIND_BOX
    PLANE = KIND_HALFSPACE
    CYLINDER = KIND_CYLINDER
    HULL = KIND_HULL

    @property
    def label(self) -> str:
        return self.name.lower()


# --- joint tables ----------------------------------------------------------------------------

JOINT_CHILD = 0
JOINT_TYPE = 1
JOINT_CONVENTION = 2
JOINT_PARENT = 3
JOINT_SOURCE = 4
JOINT_I_WIDTH = 5

JOINT_A = 0
JOINT_COS_ALPHA = 1
JOINT_SIN_ALPHA = 2
JOINT_D = 3
JOINT_THETA = 4
JOINT_LOWER = 5
JOINT_UPPER = 6
JOINT_ROT_COS = 7  # URDF rows: 3x3 row-major each
JOINT_ROT_SIN = 16
JOINT_ROT_VERS = 25
JOINT_ORIGIN_XYZ = 34
JOINT_AXIS = 37
JOINT_MIMIC_MULTIPLIER = 40
JOINT_MIMIC_OFFSET = 41
JOINT_F_WIDTH = 42

# --- shape tables ----------------------------------------------------------------------------

SHAPE_KIND = 0
SHAPE_FRAME = 1
SHAPE_FRAME_B = 2
SHAPE_GROUP = 3  # the first shape of the shape's link, load or obstacle (the shapes of one are consecutive)
SHAPE_I_WIDTH = 4

PAIR_A = 0  # pairs (P, PAIRS_WIDTH) int64: the two shape indices of a pair
PAIR_B = 1
PAIR_RUN_END = 2  # one past the last pair of the run of pairs between the same two links (groups)
PAIR_GROUP_A = 3  # the groups (SHAPE_GROUP) of PAIR_A and PAIR_B: a run's group spheres in one row
PAIR_GROUP_B = 4
PAIRS_WIDTH = 5

ROW_LENGTH = 26  # floats per shape row (local and world) of a cell without hulls; with hulls,
#                  `hull_row_length` of its largest hull (the tables take their width from shape_f)
GROUP_LOCAL = 10  # the last GROUP_LOCAL floats of every local shape row (shape_f[s, -10:]): on a group's
#                   first shape, a sphere and a box holding every shape of its group, in that shape's
#                   frame (compiled once, `compilation.put_group_spheres`); the sphere's radius -1 for a
#                   group of shapes on several frames or a half-space (its sphere is then computed per
#                   state from its shapes' spheres, and it has no box). Offsets from the row's end:
GROUP_BOX_CENTER = -10  # :+3 the box's centre; its axes are the frame's
GROUP_BOX_HALF = -7  # :+3 its half extents
GROUP_SPHERE_CENTER = -4  # :+3 the sphere's centre
GROUP_SPHERE_RADIUS = -1  # its radius (-1: none compiled)

ROUND_A = 0  # capsule and sphere
ROUND_B = 3
ROUND_RADIUS = 6

BOX_CENTER = 0
BOX_AXIS_X = 3
BOX_AXIS_Y = 6
BOX_AXIS_Z = 9
BOX_HALF_EXTENTS = 12

PLANE_POINT = 0
PLANE_NORMAL = 3

# CYLINDER uses the capsule row: ROUND_A, ROUND_B the centres of its two end caps, ROUND_RADIUS.

HULL_COUNT = 0  # number of vertices (stored as a float)
HULL_CENTER = 1  # :+3 centre of a sphere holding every vertex
HULL_RADIUS = 4  # its radius
HULL_VERTICES = 5  # :+3*count the vertices, x y z each
HULL_MAX_VERTICES = 64  # the most vertices a hull row holds


def hull_row_length(count: int) -> int:
    """Floats in the row of a hull of `count` vertices (at least ROW_LENGTH), GROUP_LOCAL included."""
    return max(ROW_LENGTH, HULL_VERTICES + 3 * count + GROUP_LOCAL)


SPHERE_WIDTH = 12  # bounding spheres (S, 12): centre x, y, z, radius (inf: unbounded) of the shape; on the
#                   first shape of a group, columns 4..7 the same of its whole group (GROUP_SPHERE);
#                   columns 8..10 the half extents of the shape's world-axis box about the same centre
#                   (AXIS_BOX; inf for a half-space); on a group's first shape, column 11 1.0 once
#                   its shapes are placed in this state, 0.0 before (GROUP_PLACED: `detection.place_groups`)
GROUP_SPHERE = 4
AXIS_BOX = 8
GROUP_PLACED = 11

# --- check results ---------------------------------------------------------------------------

CHECK_VALID = 0
CHECK_COLLISION = 1
CHECK_JOINT_LIMIT = 2

MODE_VERDICT = 0  # stop at the first pair below the margin
MODE_MINIMUM = 1  # exact minimum distance, exact distance of every pair below the margin
MODE_ALL = 2  # exact distance of every pair

# --- certification results ---------------------------------------------------------------

CERTIFIED = 0
CERTIFY_COLLISION = 1  # a configuration on the path is below the margin
CERTIFY_BUDGET = 2  # the work budget ran out before every piece was proven or a contact found
CERTIFY_UNPROVEN = 3  # no contact found, but a piece stayed unproven down to the resolution


class CertifyStatus(IntEnum):
    """Outcome of certifying a joint-space polyline (codes returned by the kernels)."""

    CERTIFIED = CERTIFIED
    COLLISION = CERTIFY_COLLISION
    BUDGET = CERTIFY_BUDGET
    UNPROVEN = CERTIFY_UNPROVEN

    @property
    def label(self) -> str:
        return self.name.lower()


@dataclass(frozen=True, slots=True)
class Certification:
    """What a certification found.

    `status`; where (-1, 0.0, -1, inf, 0.0 when CERTIFIED): `segment` index along the
    polyline, `u` in [0, 1] along that segment, `pair` index into the collision matrix,
    `distance` (m) of that pair there; `configurations` checked by the subdivision (the knots
    themselves not included); `u_end`: for UNPROVEN the unproven piece is `u`..`u_end`, for
    BUDGET the piece being bisected when the budget ran out, for COLLISION `u_end` = `u`.
    """

    status: CertifyStatus
    segment: int
    u: float
    pair: int
    distance: float
    configurations: int
    u_end: float = 0.0

    @property
    def certified(self) -> bool:
        return self.status == CertifyStatus.CERTIFIED


_STATUSES = tuple(CertifyStatus)


def certification(result: tuple) -> Certification:
    """The `Certification` of a certification kernel's result tuple
    (status, segment, u, pair, distance, configurations, u_end)."""
    code, segment, u, pair, distance, configurations, u_end = result
    return Certification(_STATUSES[code], int(segment), float(u), int(pair), float(distance), int(configurations), float(u_end))
