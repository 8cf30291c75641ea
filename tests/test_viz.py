"""Pictures of verdicts: valid PNGs for every built-in cell, the highlighted pair is the detector's."""

import json
import re
import struct

import matplotlib  # a test extra: a missing one fails here, it does not skip the file
import matplotlib.colors
import numpy as np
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


# Pictures a cell engineer can read (issue 16, part 7): properties of the drawn figure, measured
# with the Agg renderer after drawing, not pixels.

LONG_LOADS = json.dumps(
    [
        {
            "name": "a-very-long-load-name-for-the-legend-that-goes-on-and-on-and-on",
            "shape": "box",
            "size": [1.2, 0.6, 0.1],
            "xyz": [0, 0, 0.07],
        },
        {"name": "second-load-with-quite-a-long-name-too", "shape": "sphere", "radius": 0.1, "xyz": [0, 0, 0.3]},
    ]
)
VIEW_SETS = [("iso",), ("front", "iso"), ("front", "side", "top", "iso")]


@pytest.fixture
def figures(monkeypatch):
    """The figures the renderer and the report draw, kept open (they close them after saving) and
    drawn again here, so their artists' extents can be measured."""
    import matplotlib.pyplot as plt

    kept = []
    monkeypatch.setattr(plt, "close", kept.append)
    yield kept
    monkeypatch.undo()
    for fig in kept:
        plt.close(fig)


def drawn(fig):
    fig.canvas.draw()
    return fig.canvas.get_renderer()


def render_kept(figures, cell, q, path, **kw):
    info = render_pose(cell, q, path, **kw)
    fig = figures[-1]
    return info, fig, drawn(fig)


def inside(inner, outer, tol=1.0):
    return inner.x0 >= outer.x0 - tol and inner.x1 <= outer.x1 + tol and inner.y0 >= outer.y0 - tol and inner.y1 <= outer.y1 + tol


def visible_tick_labels(axis):
    lo, hi = sorted(axis.get_view_interval())
    eps = 1e-9 * max(1.0, hi - lo)
    return [
        t.label1
        for t in axis.get_major_ticks()
        if lo - eps <= t.get_loc() <= hi + eps and t.label1.get_visible() and t.label1.get_text()
    ]


@pytest.mark.parametrize("cell_id", ["dual-ur5", "sr10c"])
def test_tick_labels_of_each_axis_do_not_overlap(tmp_path, figures, cell_id):
    """The axis an orthographic view looks along has all its ticks on one point: its labels were
    an unreadable cluster. No two labels of one axis overlap, in any view."""
    cell = load_cell(cell_id)
    _, fig, renderer = render_kept(figures, cell, cell.pose("paper-table3"), tmp_path / "p.png")
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            boxes = [label.get_window_extent(renderer) for label in visible_tick_labels(axis)]
            for i in range(len(boxes)):
                for k in range(i + 1, len(boxes)):
                    assert not boxes[i].overlaps(boxes[k]), (ax.get_title(), axis.axis_name, i, k)
    hidden = {"front": "y", "side": "x", "top": "z"}
    for ax in fig.axes:
        if ax.get_title() in hidden:
            axis = getattr(ax, hidden[ax.get_title()] + "axis")
            assert visible_tick_labels(axis) == [] and axis.get_label_text() == ""


@pytest.mark.parametrize("views", VIEW_SETS)
def test_pair_label_inside_its_view_and_above_the_shapes(tmp_path, figures, views):
    """The worst pair's label was a 3-D text: clipped at the picture's edge and drawn under the
    shapes (mplot3d numbers the collections' z-order above a text's)."""
    cell = load_cell("dual-ur5")
    q = cell.pose("paper-table3")
    worst = check(cell, q).collisions[0]
    a, b = worst.a, worst.b
    _, fig, renderer = render_kept(figures, cell, q, tmp_path / "p.png", views=views)
    iso = next(ax for ax in fig.axes if ax.get_title() == "iso")
    labels = [t for t in iso.texts if a in t.get_text() and b in t.get_text()]
    assert len(labels) == 1
    label = labels[0]
    assert inside(label.get_window_extent(renderer), iso.bbox) and inside(label.get_window_extent(renderer), fig.bbox)
    assert label.get_zorder() > max(c.get_zorder() for c in iso.collections)


@pytest.mark.parametrize("views", VIEW_SETS)
def test_legend_inside_the_picture_and_clear_of_the_views(tmp_path, figures, capsys, views):
    """Long load names ran the one-line legend off both edges of the picture, and over the views."""
    out = tmp_path / "p.png"
    assert main(["render", "sr5a", "--pose", "home", "--loads", LONG_LOADS, "--views", ",".join(views), "-o", str(out)]) == 0
    fig = figures[-1]
    renderer = drawn(fig)
    (legend,) = fig.legends
    box = legend.get_window_extent(renderer)
    assert inside(box, fig.bbox)
    texts = [t.get_text().replace("\n", "") for t in legend.get_texts()]
    assert any("a-very-long-load-name-for-the-legend-that-goes-on-and-on-and-on" in t for t in texts)
    for ax in fig.axes:
        assert not box.overlaps(ax.get_tightbbox(renderer)), ax.get_title()


@pytest.mark.parametrize("views", VIEW_SETS)
def test_title_clear_of_the_view_titles(tmp_path, figures, views):
    """With one or two views (one row) the picture's title sat on the views' titles."""
    cell = load_cell("dual-ur5")
    _, fig, renderer = render_kept(figures, cell, cell.pose("paper-table3"), tmp_path / "p.png", views=views)
    (title,) = fig.texts  # the picture's title
    title = title.get_window_extent(renderer)
    assert inside(title, fig.bbox)
    for ax in fig.axes:
        view_title = ax.title.get_window_extent(renderer)
        assert not title.overlaps(view_title) and view_title.y1 <= title.y0, ax.get_title()
        assert inside(view_title, fig.bbox)


def witness_colours(fig):
    """The colours of the lines between closest points (the only lines with markers)."""
    return {matplotlib.colors.to_hex(line.get_color()) for ax in fig.axes for line in ax.lines if line.get_marker() == "o"}


def test_closest_pair_of_a_valid_state_is_not_drawn_as_a_collision(tmp_path, figures):
    cell = load_cell("dual-ur5")
    info, fig, _ = render_kept(figures, cell, cell.pose("paper-table3"), tmp_path / "hit.png")
    assert info.colliding
    hit = witness_colours(fig)
    info, fig, _ = render_kept(figures, cell, cell.home, tmp_path / "clear.png")
    assert info.valid and not info.colliding
    clear = witness_colours(fig)
    assert len(hit) == 1 and len(clear) == 1 and hit != clear
    (legend,) = fig.legends
    entries = {
        t.get_text(): matplotlib.colors.to_hex(h.get_facecolor()) for t, h in zip(legend.get_texts(), legend.legend_handles)
    }
    closest = [text for text in entries if text.startswith("closest:")]
    assert len(closest) == 1 and "no collision" in closest[0] and {entries[closest[0]]} == clear


PLATFORM_CELL = """
[cell]
name = "platform-{tag}"
[platform]
point = {point}
normal = {normal}
[[robots]]
name = "a"
model = "{model}"
xyz = [0.0, 0.0, 0.3]
"""


@pytest.mark.parametrize(
    "tag, point, normal", [("below", [0.0, 0.0, -3.0], [0.0, 0.0, 1.0]), ("tilted", [0.0, 0.0, 0.0], [0.6, 0.0, 1.0])]
)
def test_platform_drawn_only_inside_the_view(tmp_path, figures, tag, point, normal):
    """mplot3d does not clip: a platform below the robots (or tilted) was drawn outside the axes."""
    path = tmp_path / "cell.toml"
    path.write_text(PLATFORM_CELL.format(tag=tag, point=point, normal=normal, model=(DATA / "planar.toml").as_posix()))
    cell = load_cell(path)
    _, fig, _ = render_kept(figures, cell, cell.home, tmp_path / "p.png")
    for ax in fig.axes:
        limits = np.array([ax.get_xlim(), ax.get_ylim(), ax.get_zlim()])
        tol = 1e-9 * np.ptp(limits)
        for line in ax.lines:
            data = np.asarray(line.get_data_3d(), dtype=float)
            assert np.all(data >= limits[:, :1] - tol) and np.all(data <= limits[:, 1:] + tol), ax.get_title()
    if tag == "tilted":  # the part inside the view is drawn
        assert any(line.get_gid() == "platform" for ax in fig.axes for line in ax.lines)


def joints_figure(figures):
    return next(f for f in figures if any(ax.get_ylabel().startswith("position") for ax in f.axes))


def test_joint_axes_scaled_to_the_motion(tmp_path, figures, capsys):
    """On +-2 pi axes a UR5 motion of 1 rad was a flat line near zero; the axes now span the motion,
    with a small pad, and limits far from it are not drawn."""
    # rest-to-rest: its 2.6 rad/s peak lies near the velocity limit (the premise below)
    code = main(
        [
            "plan",
            "dual-ur5",
            "--deg",
            "--start",
            "0,0,0,0,0,0, 0,0,0,0,0,0",
            "--goal",
            "60,-20,40,0,30,0, -60,20,-40,0,-30,0",
            "--seed",
            "1",
            "--stop-at-waypoints",
            "--report",
            str(tmp_path / "r"),
        ]
    )
    assert code == 0
    fig = joints_figure(figures)
    for ax in fig.axes:
        values = np.concatenate([np.asarray(line.get_ydata(), dtype=float) for line in ax.lines if len(line.get_xdata()) > 2])
        limits = [line.get_ydata()[0] for line in ax.lines if len(line.get_xdata()) == 2 and line.get_linestyle() == ":"]
        lo, hi = min([values.min(), *limits]), max([values.max(), *limits])  # the motion, and the limits near it
        pad = 0.1 * (hi - lo)
        bottom, top = ax.get_ylim()
        assert lo - pad <= bottom <= lo and hi <= top <= hi + pad, (ax.get_ylabel(), bottom, top, lo, hi)
        if ax.get_ylabel().startswith("position"):
            assert limits == []  # +-2 pi, far from a motion of +-1 rad: not drawn
        else:
            assert sorted(set(np.round(limits, 6))) == pytest.approx([-np.pi, np.pi])  # 2.6 rad/s of pi: near


def test_joint_limits_drawn_when_the_motion_comes_near(tmp_path, figures):
    cell = load_cell("dual-ur5")
    t = np.linspace(0.0, 1.0, 50)
    q = np.zeros((50, 12))
    q[:, 0] = np.linspace(0.0, cell.joints[0].upper - 0.2, 50)  # up to 0.2 rad short of the limit
    qd = np.gradient(q, t, axis=0)
    trajectory = {"t": t.tolist(), "q": q.tolist(), "qd": qd.tolist(), "beat": float(t[1])}
    write_report(cell, {"status": "approved", "trajectory": trajectory}, tmp_path)
    ax = next(a for a in joints_figure(figures).axes if a.get_ylabel().startswith("position"))
    levels = [line.get_ydata()[0] for line in ax.lines if len(line.get_xdata()) == 2 and line.get_linestyle() == ":"]
    assert levels == pytest.approx([cell.joints[0].upper])  # the near limit, not the far lower one
    bottom, top = ax.get_ylim()
    assert top > cell.joints[0].upper and top - cell.joints[0].upper < 0.1 * cell.joints[0].upper
    assert bottom < 0 and bottom > -0.1 * cell.joints[0].upper
