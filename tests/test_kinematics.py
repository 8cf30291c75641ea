"""Kinematics of the shipped robot and cell files against independent data.

Independent data: the key points printed in the paper's Tables 2 and 3 (4 decimals, so a
tolerance of ~1e-4 m), Universal Robots' published UR5 DH table and the libjaka Zu 3 DH
table (evaluated here with a separate, plain implementation of the DH products, not the
loader's), and geometric facts of the cell layouts. Where a printed key point does not
reproduce, the test is an xfail(strict=True) with the reason; docs/ROBOTS.md has the details.
Groups 3 and 4 of the tables are checked in the paper-reproduction cells (`dual-ur5-paper`,
`zu3-g10-paper`); the built-in UR5 and Zu3 files keep the manufacturers' DH (checked here too).
"""

from __future__ import annotations

import beatguard
import numpy as np
import pytest

TOL = 1.2e-4  # the tables print 4 decimals


# --------------------------------------------------------------------------- helpers


def state(cell, values_deg_or_m) -> np.ndarray:
    """Paper units (deg for revolute joints, m for prismatic) -> state vector (rad / m)."""
    v = np.asarray(values_deg_or_m, dtype=float)
    return np.where(cell.revolute_mask, np.radians(v), v)


def shapes(cell, q) -> dict:
    return {s.name: s for s in beatguard.world_shapes(cell, q)}


def origin(cell, q, robot, frame) -> np.ndarray:
    return beatguard.frame_poses(cell, q)[cell.frame_index(robot, frame)][:3, 3]


def box_vertex(box, signs) -> np.ndarray:
    """World position of the box corner at `signs` (+-1 per box axis)."""
    axes = np.asarray(box.axes)  # rows = box x, y, z unit vectors
    return np.asarray(box.center) + (np.asarray(signs) * np.asarray(box.half_extents)) @ axes


def solo_cell(tmp_path, model: str):
    """A cell with one robot at the world origin and no platform."""
    path = tmp_path / f"solo_{model}.toml"
    path.write_text(f'[cell]\nname = "solo"\n[platform]\nenabled = false\n[[robots]]\nname = "arm"\nmodel = "{model}"\n')
    return beatguard.load_cell(path)


def _rz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _rx(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _tz(d):
    m = np.eye(4)
    m[2, 3] = d
    return m


def _tx(a):
    m = np.eye(4)
    m[0, 3] = a
    return m


def standard_dh_chain(dh, q) -> list[np.ndarray]:
    """Frames 0..n of a standard-DH chain, dh rows (a, alpha, d) in m / rad, theta = q."""
    out = [np.eye(4)]
    for (a, alpha, d), qi in zip(dh, q):
        out.append(out[-1] @ _rz(qi) @ _tz(d) @ _tx(a) @ _rx(alpha))
    return out


# Universal Robots FAQ 45257, UR5 (CB3 / series 3): (a, alpha, d).
UR5_DH = [
    (0.0, np.pi / 2, 0.089159),
    (-0.425, 0.0, 0.0),
    (-0.39225, 0.0, 0.0),
    (0.0, np.pi / 2, 0.10915),
    (0.0, -np.pi / 2, 0.09465),
    (0.0, 0.0, 0.0823),
]

# libjaka 0.1.14 src/jaka/jaka_zu.rs, JAKA Zu 3: (a, alpha, d).
ZU3_DH = [
    (0.0, np.pi / 2, 0.15055),
    (0.246, 0.0, 0.0),
    (0.228, 0.0, 0.0),
    (0.0, np.pi / 2, 0.113),
    (0.0, np.pi / 2, 0.1175),
    (0.0, 0.0, 0.105),
]


# --------------------------------------------------------------------------- SR10C (standard DH)

SR10C_T2 = [20.4, -154, 77, -31.5, 135, 0]
SR10C_T3 = [10.2, -134, 30, 10.2, 96, -21.8]


@pytest.mark.parametrize(
    "angles, frame, expected",
    [
        (SR10C_T2, 0, (0.0, 0.0, 0.0)),
        (SR10C_T2, 1, (0.0, 0.0, 0.16)),
        (SR10C_T2, 5, (0.1435, 0.1408, 0.1699)),
        (SR10C_T2, 6, (0.0730, 0.0714, 0.1230)),
        (SR10C_T3, 1, (0.0, 0.0, 0.16)),
        (SR10C_T3, 2, (-0.3931, -0.0707, 0.5736)),
    ],
    ids=["T2-P0", "T2-P1", "T2-P5", "T2-P6", "T3-P1", "T3-P2"],
)
def test_sr10c_key_points_are_dh_frame_origins(angles, frame, expected):
    cell = beatguard.load_cell("sr10c")
    q = state(cell, angles)
    np.testing.assert_allclose(origin(cell, q, "arm", frame), expected, atol=TOL)


def test_sr10c_links_join_consecutive_key_points():
    cell = beatguard.load_cell("sr10c")
    q = state(cell, SR10C_T2)
    s = shapes(cell, q)
    np.testing.assert_allclose(s["arm/L1"].a, (0, 0, 0), atol=TOL)  # Table 2: L1 = P0-P1
    np.testing.assert_allclose(s["arm/L1"].b, (0, 0, 0.16), atol=TOL)
    np.testing.assert_allclose(s["arm/L6"].a, (0.1435, 0.1408, 0.1699), atol=TOL)  # L6 = P5-P6
    np.testing.assert_allclose(s["arm/L6"].b, (0.0730, 0.0714, 0.1230), atol=TOL)
    assert s["arm/L1"].radius == pytest.approx(0.2) and s["arm/L6"].radius == pytest.approx(0.04)


def test_sr10c_carton_edge_gh():
    # Table 3: G and H are the carton's outer edge; the two printed ends disagree by 0.005 m
    # (in the flange frame y6 = 0.1224 vs 0.1174), so the tolerance here is 5e-3 m.
    cell = beatguard.load_cell("sr10c")
    box = shapes(cell, state(cell, SR10C_T3))["arm/load"]
    np.testing.assert_allclose(box_vertex(box, (-1, 1, -1)), (-0.1392, -0.2678, 0.3681), atol=5e-3)
    np.testing.assert_allclose(box_vertex(box, (-1, 1, 1)), (0.0516, 0.8882, 0.6272), atol=5e-3)
    assert np.linalg.norm(box_vertex(box, (-1, 1, 1)) - box_vertex(box, (-1, 1, -1))) == pytest.approx(1.2)


# --------------------------------------------------------------------------- SR5A (modified DH)

SR5A_T2 = [-90, -124, 64, 0, 104, 0]
SR5A_T3 = [-35, -87, -147, 123, -116, 92]


def test_sr5a_table2_l3_and_p6():
    cell = beatguard.load_cell("sr5a")
    s = shapes(cell, state(cell, SR5A_T2))
    np.testing.assert_allclose(s["arm/L3"].a, (0.1300, 0.0000, 0.2365), atol=TOL)  # P2
    np.testing.assert_allclose(s["arm/L7"].a, (0.1300, -0.1090, 0.3963), atol=TOL)  # P6
    np.testing.assert_allclose(s["arm/L6"].b, (0.1300, -0.1090, 0.3963), atol=TOL)
    p3 = np.asarray(s["arm/L3"].b)
    assert p3[0] == pytest.approx(0.1300, abs=TOL) and p3[2] == pytest.approx(0.6013, abs=TOL)  # P3 x, z


@pytest.mark.xfail(
    strict=True,
    reason="Table 2 prints P3 y = 0.0000; the chain gives 0.2460: the printed P3 "
    "would shorten the 0.44 m upper arm to 0.3648 m (see docs/ROBOTS.md)",
)
def test_sr5a_table2_p3_y():
    cell = beatguard.load_cell("sr5a")
    p3 = shapes(cell, state(cell, SR5A_T2))["arm/L3"].b
    assert p3[1] == pytest.approx(0.0, abs=TOL)


@pytest.mark.xfail(
    strict=True,
    reason="Table 2's P7 lies 0.0961 m straight below P6, which is no fixed point "
    "of the wrist (the flange is 0.15 m from the wrist): no reading reproduces it",
)
def test_sr5a_table2_p7():
    cell = beatguard.load_cell("sr5a")
    p7 = shapes(cell, state(cell, SR5A_T2))["arm/L7"].b
    np.testing.assert_allclose(p7, (0.1300, -0.1090, 0.3002), atol=TOL)


def test_sr5a_table3_forearm_and_load_edge():
    cell = beatguard.load_cell("sr5a")
    q = state(cell, SR5A_T3)
    s = shapes(cell, q)
    np.testing.assert_allclose(s["arm/L5"].a, (0.0189, -0.0132, 0.6759), atol=TOL)  # P4 = frame 3
    np.testing.assert_allclose(s["arm/L5"].b, (-0.2528, 0.1770, 0.9169), atol=TOL)  # P5 = frame 4
    np.testing.assert_allclose(origin(cell, q, "arm", 3), (0.0189, -0.0132, 0.6759), atol=TOL)
    np.testing.assert_allclose(box_vertex(s["arm/load"], (-1, -1, 1)), (-0.4713, -0.1495, 0.4262), atol=TOL)  # C
    np.testing.assert_allclose(box_vertex(s["arm/load"], (1, -1, 1)), (0.1097, -0.0112, 1.0169), atol=TOL)  # D


def test_sr5a_home_is_straight_up():
    cell = beatguard.load_cell("sr5a")
    np.testing.assert_allclose(np.degrees(cell.home), [-90, -90, -90, 0, 0, 0])
    s = shapes(cell, cell.home)
    # upper arm and forearm vertical
    for name in ("arm/L3", "arm/L5"):
        a, b = np.asarray(s[name].a), np.asarray(s[name].b)
        np.testing.assert_allclose((b - a)[:2], 0.0, atol=1e-9)
        assert b[2] > a[2]
    np.testing.assert_allclose(origin(cell, cell.home, "arm", 6), (0.15, 0.0, 0.2365 + 0.44 + 0.41 + 0.15), atol=1e-9)


# --------------------------------------------------------------------------- UR5 (published DH)


def test_ur5_matches_published_dh(tmp_path):
    cell = solo_cell(tmp_path, "ur5")
    rng = np.random.default_rng(5)
    for q in [np.zeros(6), *rng.uniform(-np.pi, np.pi, (6, 6))]:
        ref = standard_dh_chain(UR5_DH, q)
        got = beatguard.frame_poses(cell, q)
        for k in range(7):
            np.testing.assert_allclose(got[cell.frame_index("arm", k)], ref[k], atol=1e-9)


def test_ur5_zero_pose_flange(tmp_path):
    # Well-known closed form at q = 0: flange at (a2 + a3, -(d4 + d6), d1 - d5), tool z along -y.
    cell = solo_cell(tmp_path, "ur5")
    flange = beatguard.frame_poses(cell, np.zeros(6))[cell.frame_index("arm", 6)]
    np.testing.assert_allclose(flange[:3, 3], (-0.81725, -0.19145, -0.005491), atol=1e-6)
    np.testing.assert_allclose(flange[:3, 2], (0, -1, 0), atol=1e-12)


def test_zu3_matches_libjaka_dh(tmp_path):
    cell = solo_cell(tmp_path, "zu3")
    rng = np.random.default_rng(6)
    for q in [np.zeros(6), *rng.uniform(-np.pi, np.pi, (6, 6))]:
        ref = standard_dh_chain(ZU3_DH, q)
        got = beatguard.frame_poses(cell, q)
        for k in range(7):
            np.testing.assert_allclose(got[cell.frame_index("arm", k)], ref[k], atol=1e-9)


# --------------------------------------------------------------------------- dual UR5

DUAL_T2_RIGHT = [54, -28.2, 90, 5, 0, 26.2]
DUAL_T2_LEFT = [54, 25.2, -79.2, -46.8, 0.2, 3.7]
DUAL_T3_RIGHT = [-57.4, 151, 28, 0, -64.8, 25]
DUAL_T3_LEFT = [90, 25.2, 97.2, 87.5, 0, 14.4]


def test_dual_ur5_bases():
    cell = beatguard.load_cell("dual-ur5")
    assert cell.joint_names[0].startswith("left/") and cell.joint_names[6].startswith("right/")
    frames = beatguard.frame_poses(cell, cell.home)
    for robot, side in (("left", 1.0), ("right", -1.0)):
        base = frames[cell.frame_index(robot, 0)]
        np.testing.assert_allclose(base[:3, 3], (0.0, 0.2 * side, 0.0), atol=1e-12)
        np.testing.assert_allclose(base[:3, 2], (0.0, side, 0.0), atol=1e-12)  # base z outward
        np.testing.assert_allclose(base[:3, 0], (0.0, 0.0, 1.0), atol=1e-12)  # base x up
        # the paper's +-(0.0891 + 0.2): the shoulder frame
        np.testing.assert_allclose(origin(cell, cell.home, robot, 1), (0.0, side * (0.2 + 0.089159), 0.0), atol=1e-12)
        # at home the arm hangs straight down: elbow-to-wrist end at z = a2 + a3
        assert origin(cell, cell.home, robot, 3)[2] == pytest.approx(-0.81725, abs=1e-9)


def test_dual_ur5_table3_right_p2_p3():
    # The built-in cell's right arm is mounted as the paper's and joints 1-3 mean the same in both
    # conventions, so R-P2 and R-P3 x, z reproduce with UR's own DH too.
    # Key point Pk is the DH frame k origin (the built-in UR5's shapes cover the real arm, not
    # the paper's axis segments).
    cell = beatguard.load_cell("dual-ur5")
    q = state(cell, DUAL_T3_LEFT + DUAL_T3_RIGHT)
    np.testing.assert_allclose(origin(cell, q, "right", 2), (0.3132, -0.0831, 0.2003), atol=TOL)  # R-P2
    p3 = origin(cell, q, "right", 3)
    # x, z of R-P3 reproduce to 2e-4 (the paper used a3 = 0.392, UR publishes 0.39225)
    assert p3[0] == pytest.approx(0.6434, abs=3e-4) and p3[2] == pytest.approx(0.4115, abs=3e-4)


# The paper's reading (robots/ur5-paper.toml, robots/cells/dual-ur5-paper.toml); the tolerances
# are the measured errors rounded up (docs/ROBOTS.md has the table).
DUAL_PAPER_T2 = [
    ("right", 5, (0.5472, -0.0575, -0.2627), 5e-5),  # R-P5
    ("right", 6, (0.5955, -0.0575, -0.1961), 5e-5),  # R-P6
    ("left", 5, (0.5473, 0.0600, -0.2628), 5e-5),  # L-P5
    ("left", 6, (0.5957, 0.0600, -0.1962), 2.6e-4),  # L-P6: 2.5e-4, 2e-5 with the left theta5 = 0
]


@pytest.mark.parametrize("robot, frame, expected, tol", DUAL_PAPER_T2, ids=["R-P5", "R-P6", "L-P5", "L-P6"])
def test_dual_ur5_paper_table2_l6_ends(robot, frame, expected, tol):
    cell = beatguard.load_cell("dual-ur5-paper")
    q = state(cell, DUAL_T2_LEFT + DUAL_T2_RIGHT)
    np.testing.assert_allclose(origin(cell, q, robot, frame), expected, atol=tol)
    name = f"{robot}/L6"  # Table 2's R-L6 / L-L6 = P5-P6
    end = shapes(cell, q)[name].a if frame == 5 else shapes(cell, q)[name].b
    np.testing.assert_allclose(end, expected, atol=tol)


def test_dual_ur5_paper_table2_left_p6_with_theta5_zero():
    # The left arm's theta5 = 0.2 is the one printed angle the key points do not need: read as 0,
    # L-P6 comes to 2.3e-5 (from 2.5e-4).
    cell = beatguard.load_cell("dual-ur5-paper")
    left = list(DUAL_T2_LEFT)
    left[4] = 0.0
    np.testing.assert_allclose(origin(cell, state(cell, left + DUAL_T2_RIGHT), "left", 6), (0.5957, 0.0600, -0.1962), atol=3e-5)


def test_ur5_paper_is_the_stated_reading(tmp_path):
    # robots/ur5-paper.toml against a plain standard-DH product of the reading its header states:
    # Table 1's lengths (a3 = -0.392), UR's alphas, theta = q + (0, 0, 0, -90, 0, 0).
    rows = [
        (0.0, np.pi / 2, 0.0891),
        (-0.425, 0.0, 0.0),
        (-0.392, 0.0, 0.0),
        (0.0, np.pi / 2, 0.1091),
        (0.0, -np.pi / 2, 0.0946),
        (0.0, 0.0, 0.0823),
    ]
    offsets = np.radians([0, 0, 0, -90, 0, 0])
    cell = solo_cell(tmp_path, "ur5-paper")
    rng = np.random.default_rng(8)
    for q in [np.zeros(6), *rng.uniform(-np.pi, np.pi, (6, 6))]:
        ref = standard_dh_chain(rows, q + offsets)
        got = beatguard.frame_poses(cell, q)
        for k in range(7):
            np.testing.assert_allclose(got[cell.frame_index("arm", k)], ref[k], atol=1e-12)


def test_dual_ur5_paper_table3_right_p2_and_p3_xz():
    cell = beatguard.load_cell("dual-ur5-paper")
    s = shapes(cell, cell.pose("paper-table3"))
    np.testing.assert_allclose(s["right/L3"].a, (0.3132, -0.0831, 0.2003), atol=5e-5)  # R-P2
    p3 = np.asarray(s["right/L3"].b)
    assert p3[0] == pytest.approx(0.6434, abs=7e-5) and p3[2] == pytest.approx(0.4115, abs=7e-5)  # R-P3 x, z


def test_dual_ur5_paper_table3_right_p3_with_theta3_29_6():
    # R-P3 is 0.011 m off in y at the printed theta3 = 28; with 29.6 all of it reproduces (or the
    # printed y -0.0871 is a typo for -0.0762, the chain's value): one of the two is a typo.
    cell = beatguard.load_cell("dual-ur5-paper")
    q = state(cell, DUAL_T3_LEFT + DUAL_T3_RIGHT)
    q[2] = -q[2]  # the left arm's theta3 sign (irrelevant to the right arm)
    q[8] = np.radians(29.6)
    np.testing.assert_allclose(origin(cell, q, "right", 3), (0.6434, -0.0871, 0.4115), atol=6.5e-5)
    np.testing.assert_allclose(origin(cell, q, "right", 2), (0.3132, -0.0831, 0.2003), atol=5e-5)  # unchanged


@pytest.mark.xfail(
    strict=True,
    reason="Table 3 R-P3 y = -0.0871 at theta3 = 28; the chain gives -0.0762 (x, z match): a typo in "
    "the y (-0.0762) or in theta3 (29.6)",
)
def test_dual_ur5_paper_table3_right_p3_y():
    cell = beatguard.load_cell("dual-ur5-paper")
    p3 = shapes(cell, cell.pose("paper-table3"))["right/L3"].b
    assert p3[1] == pytest.approx(-0.0871, abs=TOL)


def test_dual_ur5_paper_table3_ball_centre_is_left_p5():
    # Table 3's "L-P6'" is the left frame-5 origin (so the label is P5) with the left theta3 =
    # -97.2; the cell's ball is centred there.
    cell = beatguard.load_cell("dual-ur5-paper")
    q = cell.pose("paper-table3")
    np.testing.assert_allclose(origin(cell, q, "left", 5), (0.5968, 0.1225, 0.1091), atol=5e-5)
    np.testing.assert_allclose(shapes(cell, q)["left/ball"].center, (0.5968, 0.1225, 0.1091), atol=5e-5)


def test_dual_ur5_paper_table3_printed_left_theta3_reproduces_nothing():
    # With the printed +97.2, no left-arm frame origin comes within 0.35 m of L-P6'.
    cell = beatguard.load_cell("dual-ur5-paper")
    q = state(cell, DUAL_T3_LEFT + DUAL_T3_RIGHT)
    nearest = min(np.linalg.norm(origin(cell, q, "left", k) - (0.5968, 0.1225, 0.1091)) for k in range(7))
    assert nearest > 0.35


@pytest.mark.xfail(
    strict=True,
    reason="Table 3's second Ball row (0.0215, 0.0370, 0.3787) is no frame point of either arm "
    "(nearest frame origin 0.36 m away): a typo or a point the paper does not define",
)
def test_dual_ur5_paper_table3_second_ball_row():
    cell = beatguard.load_cell("dual-ur5-paper")
    q = cell.pose("paper-table3")
    points = [origin(cell, q, robot, k) for robot in ("left", "right") for k in range(7)]
    points.append(np.asarray(shapes(cell, q)["left/ball"].center))
    assert min(np.linalg.norm(p - (0.0215, 0.0370, 0.3787)) for p in points) < 1e-3


def test_dual_ur5_paper_left_arm_is_a_translated_copy():
    # The paper's model: both arms on one base frame, the left a copy of the right moved by
    # 2 x 0.2891 along world y (a real dual-arm base, robots/cells/dual-ur5.toml, is mirrored).
    cell = beatguard.load_cell("dual-ur5-paper")
    rng = np.random.default_rng(9)
    for q6 in rng.uniform(-np.pi, np.pi, (5, 6)):
        q = np.concatenate([q6, q6])
        frames = beatguard.frame_poses(cell, q)
        for k in range(1, 7):
            left, right = frames[cell.frame_index("left", k)], frames[cell.frame_index("right", k)]
            np.testing.assert_allclose(left[:3, :3], right[:3, :3], atol=1e-12)
            np.testing.assert_allclose(left[:3, 3] - right[:3, 3], (0.0, 2 * 0.2891, 0.0), atol=1e-12)


# --------------------------------------------------------------------------- Zu3 + G10

ZU3G10_T2 = [12, -11.1, -59.9, 62, 53, 0, 9.04, -68, 0.008, 1.8]
ZU3G10_T3 = [-18, -18.5, 21, 66, 10.8, 70, 36.7, -78, 0.018, 0]


def test_zu3_g10_bases():
    cell = beatguard.load_cell("zu3-g10")
    frames = beatguard.frame_poses(cell, cell.home)
    zu3 = frames[cell.frame_index("zu3", 0)]
    np.testing.assert_allclose(zu3, np.array([[1, 0, 0, -0.4], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]]), atol=1e-12)
    g10 = frames[cell.frame_index("g10", 0)]
    np.testing.assert_allclose(g10[:3, 3], (0.5, 0.0, 0.0), atol=1e-12)
    np.testing.assert_allclose(g10[:3, 2], (0.0, 0.0, -1.0), atol=1e-12)  # turned over: z down
    # joint 1 axis at (0.5, 0); the arm 0.5 m above the platform; arm 1 is 0.4 long
    for q in (cell.home, state(cell, ZU3G10_T2)):
        elbow = origin(cell, q, "g10", 1)
        assert elbow[2] == pytest.approx(0.5)
        assert np.hypot(elbow[0] - 0.5, elbow[1]) == pytest.approx(0.4)


def test_g10_table2_edge_cd_is_arm2_box_edge():
    cell = beatguard.load_cell("zu3-g10")
    box = shapes(cell, state(cell, ZU3G10_T2))["g10/L4"]
    np.testing.assert_allclose(box_vertex(box, (-1, -1, 1)), (-0.0582, -0.1307, 0.4900), atol=TOL)  # C
    np.testing.assert_allclose(box_vertex(box, (1, -1, 1)), (0.0707, 0.0835, 0.4900), atol=TOL)  # D


def test_g10_table3_point_g_is_on_the_shaft_axis():
    cell = beatguard.load_cell("zu3-g10")
    q = state(cell, ZU3G10_T3)
    shaft = shapes(cell, q)["g10/L3"]
    for end in (shaft.a, shaft.b):
        np.testing.assert_allclose(np.asarray(end)[:2], (-0.0085, 0.0740), atol=TOL)


def test_g10_prismatic_joint_moves_shaft_down_only():
    cell = beatguard.load_cell("zu3-g10")
    j3 = cell.joint_names.index("g10/j3")
    assert not cell.revolute_mask[j3]
    assert (cell.lower[j3], cell.upper[j3]) == (pytest.approx(0.0), pytest.approx(0.18))
    q0 = state(cell, ZU3G10_T2)
    q1 = q0.copy()
    q1[j3] += 0.1
    s0, s1 = shapes(cell, q0), shapes(cell, q1)
    down = np.array([0.0, 0.0, -0.1])
    for end in ("a", "b"):
        np.testing.assert_allclose(np.asarray(getattr(s1["g10/L3"], end)) - getattr(s0["g10/L3"], end), down, atol=1e-12)
    np.testing.assert_allclose(np.asarray(s1["g10/ball"].center) - s0["g10/ball"].center, down, atol=1e-12)
    for k in (3, 4):
        np.testing.assert_allclose(origin(cell, q1, "g10", k) - origin(cell, q0, "g10", k), down, atol=1e-12)
    for name in ("g10/L1", "g10/L2", "g10/L4"):  # column and both arms stay put
        a, b = s0[name], s1[name]
        if a.kind == "box":
            np.testing.assert_allclose(b.center, a.center, atol=1e-12)
        else:
            np.testing.assert_allclose(b.a, a.a, atol=1e-12)
            np.testing.assert_allclose(b.b, a.b, atol=1e-12)


ZU3_PAPER_T2 = [(4, (-0.0658, -0.0542, 0.4135)), (5, (-0.0838, -0.0580, 0.5295))]  # P6, P7


@pytest.mark.parametrize("frame, expected", ZU3_PAPER_T2, ids=["P6", "P7"])
def test_zu3_paper_table2_l6_ends(frame, expected):
    # robots/zu3-paper.toml: Table 1's rows as modified DH, row 4's alpha 0 (printed -90) with
    # theta4 + 180. Measured 4.9e-4 / 5.1e-4, the error along the joint-2 axis.
    cell = beatguard.load_cell("zu3-g10-paper")
    q = state(cell, ZU3G10_T2)
    np.testing.assert_allclose(origin(cell, q, "zu3", frame), expected, atol=5.2e-4)
    link = shapes(cell, q)["zu3/L7"]  # the paper's Zu3 "L6" = P6-P7
    np.testing.assert_allclose(link.a if frame == 4 else link.b, expected, atol=5.2e-4)


def test_zu3_paper_printed_row4_alpha_reproduces_nothing(tmp_path):
    # With Table 1's printed row-4 alpha (-90, no theta offset) no frame origin comes within 5e-3 m.
    text = (beatguard.robots.robot_file("zu3-paper")).read_text()
    text = text.replace("alpha = 0.0       # Table 1 prints -90", "alpha = -90.0").replace("theta = 180.0", "theta = 0.0")
    (tmp_path / "zu3-printed.toml").write_text(text)
    cell_text = (
        beatguard.robots.cell_file("zu3-g10-paper").read_text().replace('model = "zu3-paper"', 'model = "zu3-printed.toml"')
    )
    (tmp_path / "cell.toml").write_text(cell_text.replace('name = "zu3-g10-paper"', 'name = "printed"'))
    cell = beatguard.load_cell(tmp_path / "cell.toml")
    assert cell.robots[0].robot.joints[3].alpha == pytest.approx(-np.pi / 2)
    q = state(cell, ZU3G10_T2)
    for _, expected in ZU3_PAPER_T2:
        assert min(np.linalg.norm(origin(cell, q, "zu3", k) - expected) for k in range(7)) > 5e-3


def test_zu3_g10_paper_g10_is_the_built_in_one():
    # Same G10 and base as zu3-g10: its Table 2 edge CD and Table 3 point G reproduce there too.
    cell = beatguard.load_cell("zu3-g10-paper")
    box = shapes(cell, state(cell, ZU3G10_T2))["g10/L4"]
    np.testing.assert_allclose(box_vertex(box, (-1, -1, 1)), (-0.0582, -0.1307, 0.4900), atol=TOL)  # C
    np.testing.assert_allclose(box_vertex(box, (1, -1, 1)), (0.0707, 0.0835, 0.4900), atol=TOL)  # D
    s = shapes(cell, state(cell, ZU3G10_T3))
    g = (-0.0085, 0.0740, 0.3200)
    np.testing.assert_allclose(np.asarray(s["g10/L3"].a)[:2], g[:2], atol=TOL)
    # the G10's box: top face centred on G (point G is 0.012 m below the flange)
    top = np.asarray(s["g10/load"].center) + np.asarray(s["g10/load"].axes)[2] * -s["g10/load"].half_extents[2]
    np.testing.assert_allclose(top, g, atol=TOL)


@pytest.mark.xfail(
    strict=True,
    reason="Table 3 group 4's Ball rows (P5') are SR5A's Table 3 P4/P5 copied verbatim (a typo): the "
    "Zu3's ball is 0.56 m from the printed P5'",
)
def test_zu3_paper_table3_ball_row():
    cell = beatguard.load_cell("zu3-g10-paper")
    ball = shapes(cell, state(cell, ZU3G10_T3))["zu3/ball"]
    np.testing.assert_allclose(ball.center, (0.0189, -0.0132, 0.6759), atol=1e-3)


# --------------------------------------------------------------------------- single-arm cells


@pytest.mark.parametrize("cell_id", ["sr5a", "sr10c"])
def test_single_arm_base_at_world_origin(cell_id):
    cell = beatguard.load_cell(cell_id)
    assert cell.joint_names == tuple(f"arm/j{k}" for k in range(1, 7))
    np.testing.assert_allclose(beatguard.frame_poses(cell, cell.home)[cell.frame_index("arm", 0)], np.eye(4), atol=1e-12)


def test_sr10c_home_hangs_below_base_but_above_floor():
    cell = beatguard.load_cell("sr10c")
    # Table 1's zero pose: forearm pointing down, P4 at z = 0.16 - 0.645
    assert origin(cell, cell.home, "arm", 4)[2] == pytest.approx(-0.485)
    plane = [s for s in beatguard.world_shapes(cell, cell.home) if s.kind == "plane"][0]
    assert plane.point[2] == pytest.approx(-1.1)
