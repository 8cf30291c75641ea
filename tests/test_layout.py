"""The compiled layout is defined once: the Python view (ShapeKind, named columns, compile_cell)
and the kernels' view (dispatch constants, world rows) agree."""

import math

import numpy as np
import pytest
from beatguard import load_cell
from beatguard._core import certificate, detection, geometry, layout
from beatguard._core.layout import Certification, CertifyStatus, Convention, JointType, ShapeKind, certification
from beatguard.compilation import compile_cell
from beatguard.detector import CheckMode, CheckStatus, world_shapes
from beatguard.margins import margin_table
from beatguard.model import (
    Cell,
    CellSpec,
    Joint,
    Pose,
    Robot,
    RobotInstance,
    ShapeSpec,
)


def test_kinds_and_codes_are_the_kernels_constants():
    assert [int(k) for k in ShapeKind] == [
        layout.KIND_CAPSULE,
        layout.KIND_SPHERE,
        layout.KIND_BOX,
        layout.KIND_HALFSPACE,
        layout.KIND_CYLINDER,
        layout.KIND_HULL,
    ]
    # the distance kernels dispatch on the same objects, not on copies
    assert geometry.KIND_CAPSULE is layout.KIND_CAPSULE and geometry.KIND_BOX is layout.KIND_BOX
    assert geometry.KIND_SPHERE is layout.KIND_SPHERE and geometry.KIND_HALFSPACE is layout.KIND_HALFSPACE
    assert geometry.ROW_LENGTH is layout.ROW_LENGTH
    assert [int(j) for j in JointType] == [layout.JOINT_REVOLUTE, layout.JOINT_PRISMATIC]
    assert [int(c) for c in Convention] == [layout.DH_STANDARD, layout.DH_MODIFIED, layout.FORM_URDF]
    assert [int(s) for s in CheckStatus] == [layout.CHECK_VALID, layout.CHECK_COLLISION, layout.CHECK_JOINT_LIMIT]
    assert [int(m) for m in CheckMode] == [layout.MODE_VERDICT, layout.MODE_MINIMUM, layout.MODE_ALL]
    assert [int(s) for s in CertifyStatus] == [
        layout.CERTIFIED,
        layout.CERTIFY_COLLISION,
        layout.CERTIFY_BUDGET,
        layout.CERTIFY_UNPROVEN,
    ]


def test_row_offsets_fit_the_row_and_do_not_overlap():
    fields = {
        "round": [(layout.ROUND_A, 3), (layout.ROUND_B, 3), (layout.ROUND_RADIUS, 1)],
        "box": [
            (layout.BOX_CENTER, 3),
            (layout.BOX_AXIS_X, 3),
            (layout.BOX_AXIS_Y, 3),
            (layout.BOX_AXIS_Z, 3),
            (layout.BOX_HALF_EXTENTS, 3),
        ],
        "plane": [(layout.PLANE_POINT, 3), (layout.PLANE_NORMAL, 3)],
        "hull": [
            (layout.HULL_COUNT, 1),
            (layout.HULL_CENTER, 3),
            (layout.HULL_RADIUS, 1),
            (layout.HULL_VERTICES, 3 * layout.HULL_MAX_VERTICES),
        ],
    }
    for name, spans in fields.items():
        used = [i for start, width in spans for i in range(start, start + width)]
        assert len(used) == len(set(used)), name
        width = layout.hull_row_length(layout.HULL_MAX_VERTICES) if name == "hull" else layout.ROW_LENGTH
        assert max(used) < width - layout.GROUP_LOCAL, name  # the group's sphere and box end every row
    group = [
        (layout.GROUP_BOX_CENTER, 3),
        (layout.GROUP_BOX_HALF, 3),
        (layout.GROUP_SPHERE_CENTER, 3),
        (layout.GROUP_SPHERE_RADIUS, 1),
    ]
    assert sorted(i for start, width in group for i in range(start, start + width)) == list(range(-layout.GROUP_LOCAL, 0))
    assert layout.hull_row_length(3) == layout.ROW_LENGTH
    assert layout.hull_row_length(4) == layout.HULL_VERTICES + 12 + layout.GROUP_LOCAL
    pairs = [layout.PAIR_A, layout.PAIR_B, layout.PAIR_RUN_END, layout.PAIR_GROUP_A, layout.PAIR_GROUP_B]
    assert sorted(pairs) == list(range(layout.PAIRS_WIDTH))
    assert layout.GROUP_SPHERE + 4 == layout.AXIS_BOX and layout.AXIS_BOX + 3 == layout.GROUP_PLACED
    assert layout.GROUP_PLACED + 1 == layout.SPHERE_WIDTH
    joint_i = [layout.JOINT_CHILD, layout.JOINT_TYPE, layout.JOINT_CONVENTION, layout.JOINT_PARENT, layout.JOINT_SOURCE]
    spans = [
        (layout.JOINT_A, 1),
        (layout.JOINT_COS_ALPHA, 1),
        (layout.JOINT_SIN_ALPHA, 1),
        (layout.JOINT_D, 1),
        (layout.JOINT_THETA, 1),
        (layout.JOINT_LOWER, 1),
        (layout.JOINT_UPPER, 1),
        (layout.JOINT_ROT_COS, 9),
        (layout.JOINT_ROT_SIN, 9),
        (layout.JOINT_ROT_VERS, 9),
        (layout.JOINT_ORIGIN_XYZ, 3),
        (layout.JOINT_AXIS, 3),
        (layout.JOINT_MIMIC_MULTIPLIER, 1),
        (layout.JOINT_MIMIC_OFFSET, 1),
    ]
    joint_f = [i for start, width in spans for i in range(start, start + width)]
    shape_i = [layout.SHAPE_KIND, layout.SHAPE_FRAME, layout.SHAPE_FRAME_B, layout.SHAPE_GROUP]
    for columns, width in ((joint_i, layout.JOINT_I_WIDTH), (joint_f, layout.JOINT_F_WIDTH), (shape_i, layout.SHAPE_I_WIDTH)):
        assert sorted(columns) == list(range(width))


def _one_joint_cell(shapes: tuple[ShapeSpec, ...]) -> Cell:
    """A prismatic joint along world z (standard DH, d = 0.5 + q) carrying `shapes` in frame 1."""
    joint = Joint(
        "j",
        JointType.PRISMATIC,
        a=0.0,
        alpha=0.0,
        d=0.5,
        theta=0.0,
        lower=-0.2,
        upper=0.3,
        max_velocity=1.0,
        max_acceleration=1.0,
        max_jerk=1.0,
    )
    robot = Robot(
        id="probe",
        name="probe",
        maker="",
        convention=Convention.STANDARD,
        source="",
        joints=(joint,),
        links=shapes,
        flange_frame=1,
        flange=Pose(),
        flange_links=(),
        allow=frozenset(),
        file="",
    )
    cell = CellSpec(
        id="probe",
        name="probe",
        description="",
        file="",
        margin=0.01,
        beat=0.1,
        robots=(RobotInstance("r", robot, Pose(xyz=(1.0, 0.0, 0.0))),),
        loads=(),
        obstacles=(),
        platform=None,
        platform_ignore=frozenset(),
        allow=frozenset(),
        check=frozenset(),
    )
    return compile_cell(cell)


ROT_Z90 = (0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)  # box x axis along frame y
ONE_OF_EACH_KIND = (
    ShapeSpec("cap", ShapeKind.CAPSULE, frame=0, xyz=(0.0, 0.0, 0.1), frame_b=1, xyz_b=(0.0, 0.0, 0.2), radius=0.05),
    ShapeSpec("ball", ShapeKind.SPHERE, frame=1, xyz=(0.3, 0.0, 0.0), radius=0.07),
    ShapeSpec("box", ShapeKind.BOX, frame=1, xyz=(0.0, 0.4, 0.0), rotation=ROT_Z90, half_extents=(0.1, 0.2, 0.3)),
    ShapeSpec("floor", ShapeKind.PLANE, frame=0, xyz=(0.0, 0.0, -1.0), normal=(0.0, 0.0, 1.0)),
)


def test_compile_cell_writes_the_named_columns():
    cell = _one_joint_cell(ONE_OF_EACH_KIND)
    a = cell.arrays
    assert a.joint_i.shape == (1, layout.JOINT_I_WIDTH) and a.joint_f.shape == (1, layout.JOINT_F_WIDTH)
    assert a.shape_i.shape == (4, layout.SHAPE_I_WIDTH) and a.shape_f.shape == (4, layout.ROW_LENGTH)
    assert a.joint_i[0, layout.JOINT_CHILD] == 2 and a.joint_i[0, layout.JOINT_TYPE] == layout.JOINT_PRISMATIC
    assert a.joint_i[0, layout.JOINT_CONVENTION] == layout.DH_STANDARD
    assert a.joint_f[0, layout.JOINT_D] == 0.5 and a.joint_f[0, layout.JOINT_COS_ALPHA] == 1.0
    assert (a.joint_f[0, layout.JOINT_LOWER], a.joint_f[0, layout.JOINT_UPPER]) == (-0.2, 0.3)
    assert list(a.shape_i[:, layout.SHAPE_KIND]) == [ShapeKind.CAPSULE, ShapeKind.SPHERE, ShapeKind.BOX, ShapeKind.PLANE]
    cap, ball, box, floor = a.shape_f
    assert list(cap[layout.ROUND_B : layout.ROUND_B + 3]) == [0.0, 0.0, 0.2] and cap[layout.ROUND_RADIUS] == 0.05
    assert a.shape_i[0, layout.SHAPE_FRAME] == 1 and a.shape_i[0, layout.SHAPE_FRAME_B] == 2  # robot frames 0, 1
    assert ball[layout.ROUND_RADIUS] == 0.07 and list(ball[layout.ROUND_B : layout.ROUND_B + 3]) == [0.3, 0.0, 0.0]
    assert list(box[layout.BOX_AXIS_X : layout.BOX_AXIS_X + 3]) == [0.0, 1.0, 0.0]
    assert list(box[layout.BOX_HALF_EXTENTS : layout.BOX_HALF_EXTENTS + 3]) == [0.1, 0.2, 0.3]
    assert list(floor[layout.PLANE_NORMAL : layout.PLANE_NORMAL + 3]) == [0.0, 0.0, 1.0]


def test_kernels_read_the_columns_compile_cell_writes():
    """A known shape of each kind through compile_cell and the kernels' world placement, then a
    distance the kernels compute from those rows."""
    cell = _one_joint_cell(ONE_OF_EACH_KIND)
    q = np.array([0.1])  # frame 1 at (1, 0, 0.6) in the world
    placed = {s.name: s for s in world_shapes(cell, q)}
    assert placed["r/cap"].a == pytest.approx((1.0, 0.0, 0.1)) and placed["r/cap"].b == pytest.approx((1.0, 0.0, 0.8))
    assert placed["r/cap"].radius == 0.05
    assert placed["r/ball"].center == pytest.approx((1.3, 0.0, 0.6)) and placed["r/ball"].radius == 0.07
    assert placed["r/box"].center == pytest.approx((1.0, 0.4, 0.6))
    assert placed["r/box"].axes[0] == pytest.approx((0.0, 1.0, 0.0)) and placed["r/box"].half_extents == (0.1, 0.2, 0.3)
    assert placed["r/floor"].point == pytest.approx((1.0, 0.0, -1.0)) and placed["r/floor"].normal == (0.0, 0.0, 1.0)
    # distances from the kernels' world rows: each shape to the floor at z = -1
    a = cell.arrays
    world = np.zeros((4, layout.ROW_LENGTH))
    frames = a.fixed_frames.copy()
    detection.forward_kinematics(q, a.joint_i, a.joint_f, frames)
    detection.world_shapes_kernel(frames, a.shape_i, a.shape_f, world, np.zeros((4, layout.SPHERE_WIDTH)))
    kinds = a.shape_i[:, layout.SHAPE_KIND]
    floor = 3
    expected = [1.1 - 0.05, 1.6 - 0.07, 1.6 - 0.3]
    for s, d in enumerate(expected):
        assert geometry.pair_distance(kinds[s], world[s], kinds[floor], world[floor]) == pytest.approx(d, abs=1e-12)
    # and the box: its x axis (half extent 0.1) lies along world y, its y axis (0.2) along -x
    gap = geometry.pair_distance(kinds[1], world[1], kinds[2], world[2])
    assert gap == pytest.approx(math.hypot(max(0.0, 0.3 - 0.2), max(0.0, 0.4 - 0.1)) - 0.07, abs=1e-12)


def test_certification_is_a_typed_record():
    cell = load_cell("sr5a")
    a = cell.arrays
    frames = a.fixed_frames.copy()
    world = np.zeros((len(a.shape_i), layout.ROW_LENGTH))
    spheres = np.zeros((len(a.shape_i), layout.SPHERE_WIDTH))
    scratch = certificate.certify_scratch(cell.n_joints, len(a.pairs), 16)
    q = cell.home
    found = certification(
        certificate.segment_clear(
            q,
            q,
            a.joint_i,
            a.joint_f,
            a.shape_i,
            a.shape_f,
            a.pairs,
            a.pair_sweep,
            frames,
            world,
            spheres,
            margin_table(cell),
            *scratch,
        )
    )
    assert found == Certification(CertifyStatus.CERTIFIED, -1, 0.0, -1, math.inf, 0) and found.certified
    bad = q.copy()
    bad[0] = cell.upper[0] + 0.1  # the end is outside the joint range
    found = certification(
        certificate.segment_clear(
            q,
            bad,
            a.joint_i,
            a.joint_f,
            a.shape_i,
            a.shape_f,
            a.pairs,
            a.pair_sweep,
            frames,
            world,
            spheres,
            margin_table(cell),
            *scratch,
        )
    )
    assert found.status == CertifyStatus.COLLISION and (found.segment, found.u) == (0, 1.0) and not found.certified
    assert isinstance(found.pair, int) and isinstance(found.configurations, int)
