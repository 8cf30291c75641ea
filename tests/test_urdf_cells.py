"""Cells whose robots are URDFs: a `[[robots]] model = "robot.urdf"` imported on load (as
`beatguard import urdf` imports it) and cached by digest; xacro files; two imported UR5 with
loads that plan and approve, in-process, over zenoh and on the command line.

Ports from the operating system (loopback only), multicast scouting off.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from beatguard import ModelError, cell_digest, check, load_cell
from beatguard.service.cli import main
from conftest import DATA

pytest.importorskip("yourdfpy", reason="URDF models need the import extra (yourdfpy, trimesh)")
from beatguard.importer import cache  # needs the import extra
from test_urdf_import import ERD, SHARE  # (example-robot-data, the test extra; fails when missing)

pytestmark = pytest.mark.integration  # imports URDF robots; a real zenoh service

UR5 = ERD / "ur_description/urdf/ur5_robot.urdf"
UR5_SRDF = ERD / "ur_description/srdf/ur5.srdf"
CLEAR = [0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0]  # upright, clear of everything


@pytest.fixture
def cache_dir(tmp_path, monkeypatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv("BEATGUARD_CACHE_DIR", str(folder))
    return folder / "urdf"


def _urdf_entry(model: str, name: str = "arm", xyz=(0.0, 0.0, 0.0), **options) -> str:
    text = f'[[robots]]\nname = "{name}"\nmodel = "{model}"\nxyz = {list(xyz)}\n'
    for key, value in options.items():
        text += f"{key} = {value}\n"
    return text


def _ur5_options(cell_dir: Path) -> dict:
    """The import options of the UR5, paths relative to the cell file's folder."""
    return {
        "srdf": json.dumps(os.path.relpath(UR5_SRDF, cell_dir)),
        "package_dirs": json.dumps([os.path.relpath(SHARE, cell_dir)]),
        "flange": '"tool0"',
    }


def _write_cell(path: Path, robots: str, extra: str = "") -> Path:
    head = f'[cell]\nname = "{path.stem}"\n[platform]\npoint = [0.0, 0.0, -0.1]  # the arms stand on a plinth\n'
    path.write_text(head + robots + extra)
    return path


LOAD_AND_POST = """
[[loads]]
robot = "arm"
shape = "box"
size = [0.1, 0.08, 0.06]
xyz = [0.0, 0.0, 0.04]

[[obstacles]]
name = "post"
shape = "capsule"
from = [0.5, 0.2, 0.0]
to = [0.5, 0.2, 0.6]
radius = 0.05
"""


@pytest.fixture(scope="module")
def imported_ur5(tmp_path_factory) -> Path:
    """The robot file `beatguard import urdf` writes for the UR5."""
    path = tmp_path_factory.mktemp("ur5") / "ur5.toml"
    options = ["--srdf", str(UR5_SRDF), "--package-dir", str(SHARE), "--flange", "tool0"]
    assert main(["import", "urdf", str(UR5), *options, "-o", str(path)]) == 0
    return path


# --------------------------------------------------------------------------- a URDF as a cell's model


def test_a_urdf_model_checks_as_the_robot_file_import_urdf_writes(tmp_path, cache_dir, imported_ur5, capsys):
    from_file = load_cell(_write_cell(tmp_path / "from-file.toml", _urdf_entry(str(imported_ur5)), LOAD_AND_POST))
    model = os.path.relpath(UR5, tmp_path)  # relative to the cell file
    direct = load_cell(_write_cell(tmp_path / "direct.toml", _urdf_entry(model, **_ur5_options(tmp_path)), LOAD_AND_POST))
    robot = direct.robots[0].robot
    assert robot.id == "ur5_robot" and Path(robot.file).parent == cache_dir
    assert direct.shape_names == from_file.shape_names and len(direct.arrays.pairs) == len(from_file.arrays.pairs)
    assert cell_digest(direct) == cell_digest(from_file)  # kinematics, shapes, collision matrix
    rng = np.random.default_rng(3)
    statuses = set()
    for q in CLEAR + rng.uniform(-1.2, 1.2, size=(300, direct.n_joints)):  # around a clear pose: both outcomes
        a, b = check(direct, q), check(from_file, q)
        assert (a.status, a.min_distance, a.closest) == (b.status, b.min_distance, b.closest)
        statuses.add(a.status)
    assert len(statuses) == 2  # both valid and colliding states were compared


def test_the_cache_is_hit_the_second_time_and_a_tampered_entry_is_not_used(tmp_path, cache_dir):
    def cell(name: str):
        return load_cell(_write_cell(tmp_path / f"{name}.toml", _urdf_entry(str(UR5), **_ur5_options(tmp_path))))

    first = cell("first")
    (entry,) = cache_dir.glob("*.toml")
    before = entry.stat()
    again = cell("second")  # another cell file: not the in-process cache of loaded cells
    after = entry.stat()
    assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)  # read, not imported again
    assert cell_digest(again) == cell_digest(first)
    options = {"srdf": UR5_SRDF, "package_dirs": [SHARE], "flange": "tool0"}
    hit = cache.imported_robot(UR5, **options)
    assert hit.hit and hit.path == entry

    good = entry.read_text()
    radius = f"radius = {first.robots[0].robot.links[2].radius!r}"
    assert radius in good
    entry.write_text(good.replace(radius, "radius = 0.001"))  # a plausible edit, header kept
    tampered = cell("third")
    assert cell_digest(tampered) == cell_digest(first)  # imported again, not the edited entry
    assert entry.read_text() == good  # and the entry replaced

    for broken in (good[: len(good) // 2], "", "x" + good):  # truncated, empty, first line changed
        entry.write_text(broken)
        again = cache.imported_robot(UR5, **options)
        assert not again.hit and again.text == good.partition("\n")[2] and entry.read_text() == good


def test_other_options_or_another_urdf_are_another_entry(tmp_path, cache_dir):
    options = {"srdf": UR5_SRDF, "package_dirs": [SHARE], "flange": "tool0"}
    plain = cache.imported_robot(UR5, **options)
    boxed = cache.imported_robot(UR5, **options, shapes={"forearm_link": "box"})
    assert not plain.hit and not boxed.hit and plain.key != boxed.key
    assert 'name = "forearm_link"\nshape = "box"' in boxed.text and 'name = "forearm_link"\nshape = "box"' not in plain.text
    copy = tmp_path / "ur5_robot.urdf"  # the same text elsewhere: its relative names resolve elsewhere
    copy.write_bytes(UR5.read_bytes())
    assert cache.cache_key(copy, **options) != plain.key
    edited = tmp_path / "edited.urdf"
    edited.write_text(UR5.read_text().replace('velocity="3.15"', 'velocity="2.0"', 1))
    assert cache.cache_key(edited, **options) not in (plain.key, cache.cache_key(copy, **options))
    assert cache.cache_key(UR5, **(options | {"flange": "wrist_3_link"})) != plain.key


def test_the_cache_folder_follows_xdg_without_beatguard_cache_dir(tmp_path, monkeypatch):
    monkeypatch.delenv("BEATGUARD_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_folder() == tmp_path / "xdg" / "beatguard" / "urdf"


def test_an_unwritable_cache_folder_imports_every_time(tmp_path, monkeypatch):
    blocked = tmp_path / "file"
    blocked.write_text("")
    monkeypatch.setenv("BEATGUARD_CACHE_DIR", str(blocked))  # a file: the folder cannot be made
    urdf = tmp_path / "two.urdf"
    urdf.write_text(TWO_LINKS_URDF)
    out = cache.imported_robot(urdf)
    assert out.path is None and not out.hit and "[[links]]" in out.text


TWO_LINKS_URDF = """<robot name="two">
  <link name="a"><collision><geometry><box size="0.1 0.1 0.4"/></geometry></collision></link>
  <link name="b"><collision><geometry><sphere radius="0.05"/></geometry></collision></link>
  <joint name="j" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0 0 0.4"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" velocity="2" effort="1"/></joint>
</robot>
"""


@pytest.mark.parametrize(
    "options, message",
    [
        ({"srdf": '"missing.srdf"'}, "robots[0].model: cannot import"),
        ({"package_dirs": '"share"'}, "robots[0].package_dirs: expected a list of strings"),
        ({"packages": '["a"]'}, "robots[0].packages: expected a table of names to strings"),
        ({"packages": "{ a = 1 }"}, "robots[0].packages.a: expected a string"),
        ({"shapes": '{ b = "cone" }'}, "robots[0].shapes.b: expected one of capsule, box, sphere"),
        ({"shapes": '{ nobody = "box" }'}, "robots[0].model: cannot import"),
        ({"flange": "3"}, "robots[0].flange: expected a string"),
    ],
)
def test_bad_import_options_are_errors_naming_the_field(tmp_path, cache_dir, options, message):
    (tmp_path / "two.urdf").write_text(TWO_LINKS_URDF)
    with pytest.raises(ModelError) as exc:
        load_cell(_write_cell(tmp_path / "bad.toml", _urdf_entry("two.urdf", **options)))
    assert message in str(exc.value)


def test_a_urdf_that_does_not_import_names_the_model_and_the_element(tmp_path, cache_dir):
    (tmp_path / "loop.urdf").write_text(TWO_LINKS_URDF.replace('type="revolute"', 'type="floating"'))
    with pytest.raises(ModelError) as exc:
        load_cell(_write_cell(tmp_path / "bad.toml", _urdf_entry("loop.urdf")))
    assert "robots[0].model: cannot import" in str(exc.value) and "joint 'j': type 'floating' is not supported" in str(exc.value)
    with pytest.raises(ModelError) as exc:
        load_cell(_write_cell(tmp_path / "bad.toml", _urdf_entry("none.urdf")))
    assert "robots[0].model: cannot import" in str(exc.value) and "none.urdf: cannot read" in str(exc.value)


def test_import_options_on_a_robot_file_are_refused(tmp_path):
    with pytest.raises(ModelError) as exc:
        load_cell(_write_cell(tmp_path / "bad.toml", _urdf_entry("ur5", srdf='"ur5.srdf"')))
    assert "robots[0].srdf: only a URDF or xacro model (.urdf, .xacro) takes import options" in str(exc.value)


def test_without_the_import_extra_a_urdf_model_names_the_extra(tmp_path, cache_dir, monkeypatch):
    (tmp_path / "two.urdf").write_text(TWO_LINKS_URDF)
    monkeypatch.setitem(sys.modules, "yourdfpy", None)  # as if not installed: importing it raises ImportError
    with pytest.raises(ModelError) as exc:
        load_cell(_write_cell(tmp_path / "cell.toml", _urdf_entry("two.urdf")))
    message = str(exc.value)
    assert "robots[0].model:" in message and "pip install 'beatguard[import]'" in message


def test_a_cell_of_robot_files_loads_no_importer(tmp_path):
    code = (
        "import sys, beatguard; beatguard.load_cell('dual-ur5'); print(sorted(m for m in sys.modules if "
        "m.startswith(('beatguard.importer', 'trimesh', 'yourdfpy', 'xacro'))))"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "[]"


# --------------------------------------------------------------------------- xacro


XACRO = DATA / "two_links.urdf.xacro"  # one macro makes both links


def test_a_xacro_file_imports_and_loads_in_a_cell(tmp_path, cache_dir, capsys):
    pytest.importorskip("xacro", reason="xacro files need the xacro package: pip install xacro")
    out = tmp_path / "two.toml"
    assert main(["import", "urdf", str(XACRO), "-o", str(out)]) == 0
    assert "(as xacro expanded it)" in out.read_text()
    capsys.readouterr()
    from_file = load_cell(_write_cell(tmp_path / "a.toml", _urdf_entry(str(out))))
    direct = load_cell(_write_cell(tmp_path / "b.toml", _urdf_entry(os.path.relpath(XACRO, tmp_path))))
    assert [link.name for link in direct.robots[0].robot.links] == ["lower", "upper"]
    assert [j.name for j in direct.robots[0].robot.joints] == ["elbow"]
    assert cell_digest(direct) == cell_digest(from_file)
    lower = direct.robots[0].robot.links[0]
    assert lower.radius > 0.05 and abs(lower.xyz_b[2] - lower.xyz[2]) > 0.35  # the macro's 0.4 m cylinder


def test_without_xacro_a_xacro_file_names_the_package(tmp_path, cache_dir, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "xacro", None)
    assert main(["import", "urdf", str(XACRO), "-o", str(tmp_path / "two.toml")]) == 2
    assert "needs the xacro package: pip install xacro" in capsys.readouterr().err
    with pytest.raises(ModelError) as exc:
        load_cell(_write_cell(tmp_path / "b.toml", _urdf_entry(str(XACRO))))
    assert "robots[0].model:" in str(exc.value) and "needs the xacro package: pip install xacro" in str(exc.value)


def test_a_xacro_error_is_exit_2_naming_the_file(tmp_path, capsys):
    pytest.importorskip("xacro", reason="xacro files need the xacro package: pip install xacro")
    bad = tmp_path / "bad.urdf.xacro"
    bad.write_text(XACRO.read_text().replace('<xacro:arm_link name="upper"', '<xacro:no_such_macro name="upper"'))
    assert main(["import", "urdf", str(bad), "-o", str(tmp_path / "x.toml")]) == 2
    err = capsys.readouterr().err
    assert "bad.urdf.xacro: xacro failed" in err and "no_such_macro" in err and "Traceback" not in err


# --------------------------------------------------------------------------- two imported UR5 with loads

DUAL = DATA / "dual_ur5_urdf.toml"  # two UR5 of ur5_urdf.toml (`beatguard import urdf` output), a ball and a box
GOAL_DEG = [70.0, -60.0, 80.0, -110.0, -90.0, 0.0, -70.0, -60.0, 80.0, -110.0, 90.0, 0.0]


def test_two_imported_ur5_with_loads_plan_and_approve():
    from beatguard.approval import ApprovalStatus, approve_path
    from beatguard.planning import PlanStatus, plan
    from beatguard.service.handlers import handle

    cell = load_cell(DUAL)
    assert [r.robot.convention.name for r in cell.robots] == ["URDF", "URDF"] and len(cell.loads) == 2
    start, goal = cell.pose("clear"), np.radians(GOAL_DEG)
    assert check(cell, start).valid and check(cell, goal).valid
    result = plan(cell, start, goal, seed=3, time_limit=5.0)
    assert result.status == PlanStatus.APPROVED and result.approval.status == ApprovalStatus.APPROVED
    assert np.allclose(result.path[0], start) and np.allclose(result.path[-1], goal)
    again = approve_path(cell, result.path)
    assert again.status == ApprovalStatus.APPROVED and again.approval_id == result.approval.approval_id
    reply, _ = handle(cell, "approve", {"path": result.path.tolist()})
    assert reply["status"] == "approved" and reply["approval_id"] == result.approval.approval_id
    behind = np.radians([-180.0, -60.0, 80.0, -110.0, -90.0, 0.0] + GOAL_DEG[6:])  # the straight way sweeps through the post
    straight = approve_path(cell, [start, behind])
    assert straight.status == ApprovalStatus.REJECTED
    assert (straight.violation.a, straight.violation.b) == ("left/forearm_link", "obstacle/post")
    detour = plan(cell, start, behind, seed=3, time_limit=5.0)
    assert detour.status == PlanStatus.APPROVED and len(detour.path) > 2


def test_two_imported_ur5_over_zenoh():
    from beatguard.service.client import Client, RemoteError
    from beatguard.service.harness import loopback
    from beatguard.service.server import Server, ServiceConfig

    endpoint = loopback()
    server = Server(ServiceConfig(cells=[str(DUAL)], listen=[endpoint], instance_id="urdf-cells"))
    try:
        server.start()
        with Client(endpoint, timeout=10.0) as client:
            for _ in range(20):  # bounded: the server answers once its session is up (each try waits up to 10 s)
                try:
                    info = client.info("dual-ur5-urdf")
                    break
                except RemoteError:
                    continue
            else:
                pytest.fail("the in-process server never answered info")
            assert info["cell"] == "dual-ur5-urdf"
            clear = load_cell(DUAL).pose("clear").tolist()
            assert client.check("dual-ur5-urdf", clear)["status"] == "valid"
            reply = client.plan("dual-ur5-urdf", clear, np.radians(GOAL_DEG).tolist(), seed=3, time_limit=5.0)
            assert reply["status"] == "approved" and reply["approval_id"]
    finally:
        server.stop()


def test_check_and_plan_on_the_command_line_exit_0(capsys):
    clear = ",".join(["0", "-90", "0", "-90", "0", "0"] * 2)
    assert main(["check", str(DUAL), "--pose", "clear"]) == 0
    assert main(["check", str(DUAL), "--q", clear, "--deg"]) == 0
    goal = ",".join(str(v) for v in GOAL_DEG)
    assert main(["plan", str(DUAL), "--start", clear, "--goal", goal, "--deg", "--seed", "3", "--time-limit", "5"]) == 0
    assert "approved" in capsys.readouterr().out.lower()
