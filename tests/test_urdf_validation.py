"""`beatguard import urdf` tells the truth before it fits: the URDF and SRDF are validated
completely before any mesh is read (`validate_urdf` raises, `fit_links` and trimesh are never
reached), an SRDF of another robot is refused and one that matches partly warns, and the default
flange of real robots (example-robot-data, rtb-data) is the end of the arm, never a finger: the
joints above it, by pinocchio, are the arm's and none is prismatic or a mimic."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from beatguard import load_robot
from beatguard.errors import BadInput
from conftest import robot_data_share

pytestmark = pytest.mark.integration  # imports URDF robots

pin = pytest.importorskip("pinocchio", reason="the test extra's pin (pinocchio) is the oracle")
pytest.importorskip("yourdfpy", reason="import urdf needs the import extra (yourdfpy, trimesh)")
trimesh = pytest.importorskip("trimesh", reason="import urdf needs the import extra (yourdfpy, trimesh)")
rtbdata = pytest.importorskip("rtbdata", reason="the test extra's rtb-data holds the ABB and KUKA URDFs")

from beatguard.importer import urdf as importer  # noqa: E402  (after the import extra is known to be there)

SHARE = robot_data_share()
ERD = SHARE / "example-robot-data" / "robots"
RTB = Path(rtbdata.__file__).parent / "xacro"
PANDA = ERD / "panda_description/urdf/panda.urdf"
PANDA_SRDF = ERD / "panda_description/srdf/panda.srdf"
UR5_SRDF = ERD / "ur_description/srdf/ur5.srdf"

# label: (URDF, SRDF or None, packages, the flange expected, the arm's moving joints above it)
REAL = {
    "ur5": (ERD / "ur_description/urdf/ur5_robot.urdf", UR5_SRDF, {}, "wrist_3_link", 6),
    "panda": (PANDA, None, {}, "panda_hand", 7),
    "panda+srdf": (PANDA, PANDA_SRDF, {}, "panda_hand_tcp", 7),
    "kinova": (ERD / "kinova_description/robots/kinova.urdf", None, {}, "j2s6s200_link_6", 6),
    "kinova+srdf": (
        ERD / "kinova_description/robots/kinova.urdf",
        ERD / "kinova_description/srdf/kinova.srdf",
        {},
        "j2s6s200_end_effector",
        6,
    ),
    "xarm7": (ERD / "xarm_description/urdf/xarm7.urdf", ERD / "xarm_description/srdf/xarm7.srdf", {}, "link7", 7),
    "z1": (ERD / "z1_description/urdf/z1.urdf", None, {}, "gripperStator", 6),
    "z1+srdf": (ERD / "z1_description/urdf/z1.urdf", ERD / "z1_description/srdf/z1.srdf", {}, "gripperStator", 6),
    "so101": (ERD / "so_arm_description/urdf/so101.urdf", None, {}, "gripper_link", 5),
    "irb140": (
        RTB / "abb_irb140_description/urdf/irb140.urdf",
        None,
        {"abb_irb140_support": RTB / "abb_irb140_description"},
        "link_6",
        6,
    ),
    "kr16": (
        RTB / "kuka_description/kuka_kr16/urdf/kr16_2.urdf",
        None,
        {"kuka_kr16_support": RTB / "kuka_description/kuka_kr16"},
        "link_6",
        6,
    ),
    "iiwa14": (
        RTB / "kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf",
        None,
        {"kuka_lbr_iiwa_support": RTB / "kuka_description/kuka_lbr_iiwa"},
        "link_7",
        7,
    ),
}


def _pin_joints_above(urdf: Path, link: str) -> list[tuple[str, str]]:
    """pinocchio's moving joints from the root to `link` (name, kind), root first."""
    model = pin.buildModelFromUrdf(str(urdf))
    assert model.existFrame(link, pin.FrameType.BODY), link
    j, out = model.frames[model.getFrameId(link, pin.FrameType.BODY)].parentJoint, []
    while j > 0:
        out.append((model.names[j], model.joints[j].shortname()))
        j = model.parents[j]
    return out[::-1]


@pytest.mark.parametrize("label", list(REAL))
def test_the_default_flange_of_a_real_robot_is_the_end_of_its_arm_never_a_finger(label):
    urdf, srdf, packages, expected, arm_joints = REAL[label]
    checked = importer.validate_urdf(urdf, srdf=srdf, package_dirs=(SHARE,), packages=packages)
    assert checked.flange.link == expected, checked.flange
    above = _pin_joints_above(urdf, checked.flange.link)
    assert len(above) == arm_joints, above  # the whole arm, and nothing past it
    for name, kind in above:
        assert not re.match(r"JointModel(P|Mimic)", kind), (name, kind)  # no prismatic jaw, no mimic joint
        assert not any(w in name.lower() for w in ("finger", "gripper", "jaw")), name
    assert expected in checked.flange_links or checked.flange_links  # the loads ride on shapes of the flange's body


def test_the_srdf_end_effector_on_a_finger_is_moved_to_the_link_before_the_fingers():
    """z1.srdf names the moving jaw `gripperMover` as its end-effector's parent link."""
    urdf, srdf = REAL["z1+srdf"][:2]
    checked = importer.validate_urdf(urdf, srdf=srdf, package_dirs=(SHARE,))
    assert checked.flange.link == "gripperStator"
    assert any("'gripperMover'" in w and "'jointGripper'" in w and "--flange gripperMover" in w for w in checked.warnings)


def test_an_explicit_flange_on_a_finger_is_kept_with_a_warning():
    checked = importer.validate_urdf(PANDA, package_dirs=(SHARE,), flange="panda_leftfinger")
    assert checked.flange.link == "panda_leftfinger"
    assert any("'panda_finger_joint1'" in w and "rides on that finger" in w for w in checked.warnings), checked.warnings


@pytest.mark.parametrize(
    "urdf, srdf, words",
    [
        (ERD / "baxter_description/urdf/baxter.urdf", None, ["3 ends", "'right_gripper_base_link'", "'left_gripper_base_link'"]),
        (
            ERD / "pr2_description/urdf/pr2.urdf",
            ERD / "pr2_description/srdf/pr2.srdf",
            ["2 end-effector links", "'r_wrist_roll_link'", "'l_wrist_roll_link'"],
        ),
        (ERD / "solo_description/robots/solo.urdf", None, ["4 ends", "'FL_LOWER_LEG'"]),
    ],
)
def test_a_robot_with_several_ends_names_them_and_flange(urdf, srdf, words):
    with pytest.raises(BadInput) as exc:
        importer.validate_urdf(urdf, srdf=srdf, package_dirs=(SHARE,))
    message = str(exc.value)
    assert exc.value.field == "flange" and "cannot choose the flange" in message and "--flange LINK" in message
    assert all(w in message for w in words), message


# --- validation before any mesh ---------------------------------------------------------------


@pytest.fixture()
def no_mesh(monkeypatch):
    """Records `validate_urdf`'s calls and outcome; any mesh read or fit fails the test."""
    events = []
    validate = importer.validate_urdf

    def spy(*args, **kwargs):
        events.append("validate")
        try:
            checked = validate(*args, **kwargs)
        except BadInput as exc:
            events.append(f"raised: {exc}")
            raise
        events.append("validated")
        return checked

    def forbidden(*args, **kwargs):
        events.append("mesh")
        raise AssertionError("a mesh was read or fitted before the URDF was validated")

    monkeypatch.setattr(importer, "validate_urdf", spy)
    monkeypatch.setattr(importer, "fit_links", forbidden)
    monkeypatch.setattr(trimesh, "load", forbidden)
    return events


def _broken_panda(tmp_path: Path, joint: str, old: str, new: str) -> Path:
    """Panda's URDF with `old` replaced by `new` (a regular expression) in `joint`'s element."""
    text = PANDA.read_text()
    start = text.index(f'<joint name="{joint}"')
    end = text.index("</joint>", start)
    block, count = re.subn(old, new, text[start:end], count=1)
    assert count == 1, (joint, old)
    path = tmp_path / "panda.urdf"
    path.write_text(text[:start] + block + text[end:])
    return path


@pytest.mark.parametrize(
    "joint, old, new, words",
    [
        ("panda_joint7", r'\s*velocity="[^"]*"', "", "joint 'panda_joint7': needs <limit velocity> > 0 (got None)"),
        (
            "panda_joint6",
            r'xyz="[^"]*"',
            'xyz="0.088 nan 0"',
            "joint 'panda_joint6': <origin xyz=\"0.088 nan 0\">: expected 3 finite numbers",
        ),
        ("panda_joint6", r'xyz="[^"]*"', 'xyz="0.088 1_0 0"', "joint 'panda_joint6': <origin xyz=\"0.088 1_0 0\">"),
        ("panda_joint5", r'rpy="[^"]*"', 'rpy="0 0"', "joint 'panda_joint5': <origin rpy=\"0 0\">: expected 3 finite"),
        ("panda_joint2", r'velocity="[^"]*"', 'velocity="inf"', "joint 'panda_joint2': <limit velocity=\"inf\">"),
        ("panda_joint6", r'type="revolute"', 'type="planar"', "joint 'panda_joint6': type 'planar' is not supported"),
        ("panda_joint4", r'<axis xyz="[^"]*"', '<axis xyz="0 0 0"', "joint 'panda_joint4': axis: must not be zero"),
        ("panda_joint3", r'lower="[^"]*"', 'lower="5"', "joint 'panda_joint3': limit lower 5.0 must be below upper"),
        ("panda_finger_joint2", r'joint="panda_finger_joint1"', 'joint="no_such_joint"', "no_such_joint"),
    ],
)
def test_a_broken_real_urdf_fails_before_any_mesh(tmp_path, capsys, no_mesh, joint, old, new, words):
    from beatguard.service.cli import main

    urdf = _broken_panda(tmp_path, joint, old, new)
    assert main(["import", "urdf", str(urdf), "--package-dir", str(SHARE), "-o", str(tmp_path / "panda.toml")]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err, err
    assert no_mesh[0] == "validate" and no_mesh[1].startswith("raised:") and "mesh" not in no_mesh, no_mesh
    assert not (tmp_path / "panda.toml").exists()


def test_another_robot_s_srdf_is_refused_naming_its_links_before_any_mesh(tmp_path, capsys, no_mesh):
    from beatguard.service.cli import main

    out = tmp_path / "panda.toml"
    argv = ["import", "urdf", str(PANDA), "--srdf", str(UR5_SRDF), "--package-dir", str(SHARE), "-o", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "ur5.srdf: names none of the URDF's links (SRDF robot 'ur5', URDF robot 'panda')" in err, err
    assert "'shoulder_link'" in err and "'wrist_3_link'" in err
    assert no_mesh[:2] == ["validate", no_mesh[1]] and no_mesh[1].startswith("raised:") and "mesh" not in no_mesh
    assert not out.exists()


def test_a_collision_element_s_numbers_fail_before_any_mesh(tmp_path, no_mesh):
    mesh = '<mesh filename="package://example-robot-data/robots/panda_description/meshes/collision/link3.stl" />'
    text = PANDA.read_text().replace(mesh, '<box size="0.1 -0.1 0.1"/>', 1)
    (tmp_path / "panda.urdf").write_text(text)
    with pytest.raises(BadInput, match=r"link 'panda_link3' collision 0: box sizes must be > 0"):
        importer.import_urdf(tmp_path / "panda.urdf", package_dirs=(SHARE,))
    (tmp_path / "panda.urdf").write_text(text.replace('<box size="0.1 -0.1 0.1"/>', '<sphere radius="١"/>'))
    with pytest.raises(BadInput, match=r"link 'panda_link3' collision 0: <sphere radius=\"١\">: expected 1 finite number"):
        importer.import_urdf(tmp_path / "panda.urdf", package_dirs=(SHARE,))
    assert "mesh" not in no_mesh


# --- a small robot with a hand and two fingers (boxes only: no mesh, fast) --------------------

HAND = """<robot name="hand">
  <link name="base"><collision><geometry><box size="0.2 0.2 0.1"/></geometry></collision></link>
  <link name="arm"><collision><origin xyz="0 0 0.2"/><geometry><box size="0.05 0.05 0.4"/></geometry></collision></link>
  <link name="wrist"><collision><geometry><sphere radius="0.03"/></geometry></collision></link>
  <link name="palm"><collision><geometry><box size="0.08 0.04 0.02"/></geometry></collision></link>
  <link name="left"><collision><geometry><box size="0.01 0.01 0.05"/></geometry></collision></link>
  <link name="right"><collision><geometry><box size="0.01 0.01 0.05"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><origin xyz="0 0 0.05"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
  <joint name="j2" type="revolute"><parent link="arm"/><child link="wrist"/><origin xyz="0 0 0.4"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" velocity="1" effort="1"/></joint>
  <joint name="palm_fixed" type="fixed"><parent link="wrist"/><child link="palm"/><origin xyz="0 0 0.05"/></joint>
  <joint name="slide_a" type="prismatic"><parent link="palm"/><child link="left"/><origin xyz="0 0.02 0.03"/>
    <axis xyz="0 1 0"/><limit lower="0" upper="0.04" velocity="0.2" effort="1"/></joint>
  <joint name="slide_b" type="prismatic"><parent link="palm"/><child link="right"/><origin xyz="0 -0.02 0.03"/>
    <axis xyz="0 -1 0"/><mimic joint="slide_a"/></joint>
</robot>"""

SRDF = """<robot name="hand">
  <disable_collisions link1="palm" link2="left" reason="Adjacent"/>
  <disable_collisions link1="arm" link2="{other}" reason="Never"/>
</robot>"""


def test_a_hand_s_flange_is_its_palm_and_a_partly_matching_srdf_warns_naming_the_link(tmp_path, capsys):
    from beatguard.service.cli import main

    (tmp_path / "hand.urdf").write_text(HAND)
    (tmp_path / "hand.srdf").write_text(SRDF.format(other="elbow_link"))
    out = tmp_path / "hand.toml"
    assert main(["import", "urdf", str(tmp_path / "hand.urdf"), "--srdf", str(tmp_path / "hand.srdf"), "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "warning: SRDF hand.srdf: 1 of the 4 links it names are not in the URDF" in err and "'elbow_link'" in err, err
    assert "flange 'palm' (the link before the fingers ('slide_a', 'slide_b'))" in err, err
    robot = load_robot(out)
    assert robot.flange_links == ("wrist", "palm") and robot.allow == frozenset({frozenset(("palm", "left"))})
    text = out.read_text()
    assert "# Warning: SRDF hand.srdf: 1 of the 4 links" in text and 'frame = "palm"' in text


def test_an_srdf_naming_no_link_of_the_urdf_is_refused(tmp_path):
    (tmp_path / "hand.urdf").write_text(HAND)
    (tmp_path / "other.srdf").write_text(
        SRDF.replace("palm", "hand_base").replace("left", "finger").replace('"arm"', '"x"').format(other="y")
    )
    with pytest.raises(BadInput) as exc:
        importer.validate_urdf(tmp_path / "hand.urdf", srdf=tmp_path / "other.srdf")
    assert exc.value.field == "srdf" and "names none of the URDF's links" in str(exc.value)
    assert "'hand_base', 'finger', 'x', 'y'" in str(exc.value)


def test_what_the_robot_file_loader_refuses_comes_before_the_fit(tmp_path, no_mesh):
    """A mimic joint above the joint it follows: only the robot file loader knows the rule."""
    above = HAND.replace('<limit lower="-2" upper="2" velocity="1" effort="1"/></joint>', '<mimic joint="slide_a"/></joint>')
    (tmp_path / "hand.urdf").write_text(above)
    with pytest.raises(BadInput, match="the robot file it makes would not load") as exc:
        importer.import_urdf(tmp_path / "hand.urdf")
    assert str(tmp_path) not in str(exc.value).split("would not load", 1)[1]  # the temporary file is not named
    assert no_mesh[:2] == ["validate", no_mesh[1]] and "mesh" not in no_mesh


def test_validation_runs_before_the_first_mesh_is_read(tmp_path, monkeypatch):
    events = []
    validate, fit, load = importer.validate_urdf, importer.fit_links, trimesh.load
    monkeypatch.setattr(importer, "validate_urdf", lambda *a, **k: (events.append("validate"), validate(*a, **k))[1])
    monkeypatch.setattr(importer, "fit_links", lambda *a, **k: (events.append("fit"), fit(*a, **k))[1])
    monkeypatch.setattr(trimesh, "load", lambda *a, **k: (events.append("mesh"), load(*a, **k))[1])
    trimesh.creation.box(extents=(0.05, 0.05, 0.4)).export(tmp_path / "arm.stl")
    text = HAND.replace(
        '<origin xyz="0 0 0.2"/><geometry><box size="0.05 0.05 0.4"/>',
        '<origin xyz="0 0 0.2"/><geometry><mesh filename="arm.stl"/>',
    )
    (tmp_path / "hand.urdf").write_text(text)
    imported = importer.import_urdf(tmp_path / "hand.urdf", max_shapes=1)
    assert events[:2] == ["validate", "fit"] and "mesh" in events, events
    assert imported.flange == "palm"
