"""Pictures of verdicts: valid PNGs for every built-in cell, the highlighted pair is the detector's."""

import json
import re
import struct

import matplotlib  # noqa: F401  (a test extra: a missing one fails here, it does not skip the file)
import pytest
from beatguard import check, load_cell
from beatguard.service.cli import main
from beatguard.viz import render_pose, write_report
from conftest import DATA

CELLS = ["sr5a", "sr10c", "dual-ur5", "zu3-g10"]


def png_size(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    width, height = struct.unpack(">II", data[16:24])
    return len(data), width, height


@pytest.mark.parametrize("cell_id", CELLS)
@pytest.mark.parametrize("pose", ["home", "paper-table3"])
def test_render_every_cell(tmp_path, cell_id, pose):
    cell = load_cell(cell_id)
    q = cell.pose(pose)
    out = tmp_path / f"{cell_id}-{pose}.png"
    info = render_pose(cell, q, out)
    size, width, height = png_size(out)
    assert size > 20_000 and 800 <= width <= 3000 and 800 <= height <= 3000
    verdict = check(cell, q)
    if verdict.collisions:
        assert info.colliding
        assert [(a, b) for a, b, _ in info.highlighted] == [(c.a, c.b) for c in verdict.collisions]
        label = f"collision: {verdict.collisions[0].a} - {verdict.collisions[0].b}"
    else:
        assert not info.colliding
        assert info.highlighted[0][:2] == (verdict.closest.a, verdict.closest.b)
        label = f"closest: {verdict.closest.a} - {verdict.closest.b}"
    assert any(text.startswith(label) for text in info.legend)
    assert any(text.startswith(cell.robots[0].name) for text in info.legend)


def test_render_cli_exit_codes(tmp_path, capsys):
    assert main(["render", "dual-ur5", "--pose", "home", "-o", str(tmp_path / "a.png")]) == 0
    assert main(["render", "dual-ur5", "--pose", "paper-table3", "-o", str(tmp_path / "b.png")]) == 1
    assert main(["render", "dual-ur5", "--q", "1,2", "-o", str(tmp_path / "c.png")]) == 2
    assert "expected 12 joint values" in capsys.readouterr().err


def test_reports_for_an_approval_and_a_rejection(tmp_path, capsys):
    cell = str(DATA / "planar_cell.toml")
    ok_dir, bad_dir = tmp_path / "ok", tmp_path / "bad"
    code = main(
        ["plan", cell, "--start", "90,0,0,-90,0,0", "--goal", "90,0,0,-120,0,0", "--deg", "--seed", "2", "--report", str(ok_dir)]
    )
    assert code == 0
    path = tmp_path / "path.json"
    path.write_text(json.dumps({"path": [[90, 0, 0, -90, 0, 0], [-90, 0, 0, -90, 0, 0]], "units": "deg"}))
    assert main(["approve", cell, str(path), "--report", str(bad_dir)]) == 1
    for folder in (ok_dir, bad_dir):
        for name in ("clearance.png", "joints.png", "worst.png"):
            size, width, height = png_size(folder / name)
            assert size > 10_000 and width >= 600 and height >= 300
        page = (folder / "report.html").read_text()
        assert all(name in page for name in ("clearance.png", "joints.png", "worst.png"))
    assert "REJECTED" in (bad_dir / "report.html").read_text() and "collision" in (bad_dir / "report.html").read_text()
    assert "APPROVED" in (ok_dir / "report.html").read_text()


def test_report_without_trajectory(tmp_path):
    cell = load_cell("dual-ur5")
    files = write_report(cell, {"status": "no_path", "reason": "RRTConnect: Timeout"}, tmp_path)
    assert set(files) == {"report"} and "NO_PATH" in (tmp_path / "report.html").read_text()


def test_report_page_is_rounded_and_labelled(tmp_path, capsys):
    cell = str(DATA / "planar_cell.toml")
    path = tmp_path / "path.json"
    path.write_text(json.dumps({"path": [[90, 0, 0, -90, 0, 0], [-90, 0, 0, -90, 0, 0]], "units": "deg"}))
    assert main(["approve", cell, str(path), "--json", "--report", str(tmp_path / "r")]) == 1
    data = json.loads(capsys.readouterr().out)
    page = (tmp_path / "r" / "report.html").read_text()
    table = page[page.index("<table>") : page.index("</table>")]
    v, at = data["violation"], data["min_distance_at"]
    assert f"<th>violation</th><td>collision at t = {v['t']:.4f} s" in table and f"distance {v['distance']:.4f} m" in table
    assert f"<th>min distance</th><td>{data['min_distance']:.4f} m</td>" in table
    assert f"<th>at</th><td>t = {at['t']:.4f} s: {at['a']} - {at['b']}</td>" in table
    assert "{" not in table and "&quot;" not in table  # no JSON dicts
    assert not re.search(r"\d\.\d{6,}", table), table  # no 17-digit floats


def test_render_refuses_unknown_views_and_formats(tmp_path):
    from beatguard import BadInput

    cell = load_cell("sr10c")
    with pytest.raises(BadInput, match="views: unknown view 'bogus'"):
        render_pose(cell, cell.home, tmp_path / "x.png", views=("iso", "bogus"))
    with pytest.raises(BadInput, match="unknown picture format 'txt'"):
        render_pose(cell, cell.home, tmp_path / "x.txt")
    assert list(tmp_path.iterdir()) == []


def test_render_of_a_joint_outside_its_range_is_invalid(tmp_path, capsys):
    """No pair collides at this state, but joint 1 is past its limit: the picture's verdict is
    invalid and the command exits 1, never 0."""
    cell = load_cell("sr10c")
    q = cell.home.copy()
    q[0] = 3.0  # rad; the range is +-2.967
    verdict = check(cell, q)
    assert verdict.joint_limit_violations and not verdict.collisions
    info = render_pose(cell, q, tmp_path / "limit.png")
    assert not info.colliding and not info.valid
    assert main(["render", "sr10c", "--q", ",".join(map(str, q)), "-o", str(tmp_path / "cli.png")]) == 1
    assert main(["render", "sr10c", "--pose", "home", "-o", str(tmp_path / "home.png")]) == 0
