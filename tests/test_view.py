"""`beatguard view` (viz/view.py): a real viser server on 127.0.0.1, driven from Python; what
the page shows is what `check` and `world_shapes` give for the state."""

from __future__ import annotations

import json
import urllib.request

import numpy as np
import pytest
from beatguard import CheckStatus, check, frame_poses, load_cell, world_shapes
from beatguard.model import Role
from conftest import DATA, free_port, loopback, wait_until

pytestmark = pytest.mark.integration  # a real viser server and headless chromium

viser = pytest.importorskip("viser", reason="the view extra (viser) is part of the test extras: install '.[test]'")

from beatguard.viz import view as V  # noqa: E402
from cdp import Chromium  # noqa: E402


@pytest.fixture(scope="module", params=["dual-ur5", "sr5a"])
def page(request):
    cell = load_cell(request.param)
    server, view = V.serve(cell, port=free_port())
    yield cell, server, view
    server.stop()


def _matrix(wxyz) -> np.ndarray:
    w, x, y, z = wxyz
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _node_world(view, s: int) -> tuple[np.ndarray, np.ndarray]:
    """World position and rotation of shape s's node: its frame's pose times its own."""
    handle, _, _, name = view._nodes[s]
    r, t = _matrix(handle.wxyz), np.array(handle.position)
    if name.startswith("/frames/"):
        frame = view._frame_nodes[int(name.split("/")[2])]
        rf = _matrix(frame.wxyz)
        return rf @ t + np.array(frame.position), rf @ r
    return t, r


def test_every_shape_is_drawn_where_beatguard_checks_it_and_the_verdict_is_checks(page):
    cell, _, view = page
    rng = np.random.default_rng(3)
    statuses = set()
    for q in [cell.home, *rng.uniform(cell.lower, cell.upper, size=(12, cell.n_joints))]:
        shown = view.set_state(q)
        truth = check(cell, q)
        assert shown.verdict.status == truth.status and shown.verdict.min_distance == truth.min_distance
        assert (shown.verdict.closest.a, shown.verdict.closest.b) == (truth.closest.a, truth.closest.b)
        statuses.add(truth.status)
        for s, shape in enumerate(world_shapes(cell, q)):
            if shape.kind == "hull":
                continue  # obstacles: their vertices are the mesh, placed once
            position, rotation = V._world_pose(shape)
            got_t, got_r = _node_world(view, s)
            assert np.abs(got_t - position).max() < 1e-6, (cell.shape_names[s], got_t, position)  # float32 on the wire
            if shape.kind in ("capsule", "cylinder"):  # round about their axis: the axis is what is placed
                assert np.abs(got_r[:, 2] - rotation[:, 2]).max() < 1e-5, cell.shape_names[s]
            elif shape.kind != "sphere":
                assert np.abs(got_r - rotation).max() < 1e-5, cell.shape_names[s]
        # a colliding pair's shapes are red, the closest pair of a valid state magenta
        colours = [tuple(int(c) for c in node[0].color) for node in view._nodes]
        if truth.status == CheckStatus.COLLISION:
            for c in truth.collisions:
                assert colours[view._index(c.a, c.a_shape)] == V.COLLISION_COLOUR
                assert colours[view._index(c.b, c.b_shape)] == V.COLLISION_COLOUR
        elif truth.status == CheckStatus.VALID:
            assert colours[view._index(truth.closest.a, truth.closest.a_shape)] == V.CLOSEST_COLOUR
        assert COLLISION_WORD[truth.status] in view.verdict_text.content
        a, b = shown.witness
        assert abs(np.linalg.norm(a - b) - abs(truth.closest.distance)) < 1e-9
    assert CheckStatus.COLLISION in statuses and CheckStatus.VALID in statuses


COLLISION_WORD = {
    CheckStatus.VALID: "**VALID**",
    CheckStatus.COLLISION: "**COLLISION**",
    CheckStatus.JOINT_LIMIT: "**JOINT_LIMIT**",
}


def test_a_joint_slider_moves_that_joint_in_its_display_unit(page):
    cell, _, view = page
    view.set_state(cell.home)
    j = cell.n_joints - 1
    label, lo, hi, _, scale = V.joint_display(cell, j)
    assert cell.joint_names[j] in label and ("(deg)" in label) == bool(cell.revolute_mask[j])
    value = 0.5 * (lo + hi) + 0.25 * (hi - lo)
    shown = view.set_joint(j, value)
    expected = np.array(cell.home, dtype=float)
    expected[j] = value * scale
    assert np.allclose(shown.q, expected, atol=1e-12)
    assert shown.verdict.min_distance == check(cell, expected).min_distance
    # and every other slider shows the state
    for (slider, s), qj in zip(view.sliders, shown.q):
        assert abs(slider.value * s - qj) < 1e-9


def test_a_named_pose_is_shown(page):
    cell, _, view = page
    name, q = cell.poses[0]
    shown = view.set_pose(name)
    assert np.array_equal(shown.q, np.array(q)) and shown.verdict.status == check(cell, q).status


def test_the_page_is_served_on_loopback(page):
    _, server, _ = page
    assert server.get_host() == "127.0.0.1"
    with urllib.request.urlopen(f"http://127.0.0.1:{server.get_port()}/", timeout=10) as reply:
        body = reply.read().decode("utf-8", "replace")
    assert reply.status == 200 and "<html" in body.lower()


# ---------------------------------------------------------------------------------------------
# In a real browser: Debian's chromium, headless, WebGL in software (swiftshader), driven over
# the DevTools protocol (tests/cdp.py); every wait is bounded in real time.

PAGE_TIMEOUT = 180.0  # s: the page's text, then the scene drawn (software WebGL on a loaded 2-core machine)
ENOUGH = 2000  # pixels of a colour: an arm, or the colliding pair, is drawn (an arm covers ~10000 at 1000x700)
RED_NOISE = 600  # red pixels a valid state may show (the axes icon: ~90)


def _pixels_near(image: np.ndarray, colour, tolerance: float = 0.12) -> int:
    """Pixels whose colour is within `tolerance` of `colour`'s hue and saturation (shading
    scales a lit colour; its channels keep their ratios)."""
    rgb = image[..., :3].reshape(-1, 3).astype(float)
    target = np.array(colour, float) / 255.0
    norm = np.linalg.norm(rgb, axis=1)
    lit = norm > 0.15
    cos = (rgb[lit] @ target) / (norm[lit] * np.linalg.norm(target))
    return int((cos > 1.0 - tolerance * tolerance).sum())


def _arms_drawn(image: np.ndarray) -> bool:
    return all(_pixels_near(image, colour) > ENOUGH for colour in V.ROBOT_COLOURS[:2])


def _red(image: np.ndarray) -> int:
    return _pixels_near(image, V.COLLISION_COLOUR, 0.1)


def test_the_pixel_counts_tell_the_colours_apart():
    """The browser test's colour checks can fail: a picture of the arms' colours has no red, a
    red one no arm colour."""
    blue = np.broadcast_to(np.array(V.ROBOT_COLOURS[0], float) / 255.0, (100, 100, 3))
    red = np.broadcast_to(np.array(V.COLLISION_COLOUR, float) / 255.0, (100, 100, 3))
    magenta = np.broadcast_to(np.array(V.CLOSEST_COLOUR, float) / 255.0, (100, 100, 3))
    grey = np.broadcast_to(np.array(V.OBSTACLE_COLOUR, float) / 255.0, (100, 100, 3))
    assert _red(blue) == 0 and _red(magenta) == 0 and _red(grey) == 0 and _red(0.5 * red) == 10000
    assert _pixels_near(red, V.ROBOT_COLOURS[0]) == 0 and _pixels_near(0.6 * blue, V.ROBOT_COLOURS[0]) == 10000
    assert not _arms_drawn(blue) and not _arms_drawn(grey)
    both = np.concatenate([blue, np.broadcast_to(np.array(V.ROBOT_COLOURS[1], float) / 255.0, (100, 100, 3))])
    assert _arms_drawn(both)


def test_a_browser_shows_the_scene_and_the_verdict(tmp_path):
    cell = load_cell("dual-ur5")
    server, view = V.serve(cell, port=free_port())
    try:
        with Chromium(tmp_path) as browser:
            page = browser.open(f"http://127.0.0.1:{server.get_port()}/")
            legend = [label for label, _ in view.legend]
            page.wait_for_text(["dual-ur5", "VALID", "minimum distance", *legend], PAGE_TIMEOUT)
            image = page.wait_for_screenshot(_arms_drawn, PAGE_TIMEOUT)
            for colour in V.ROBOT_COLOURS[:2]:  # both arms are drawn in their colours
                assert _pixels_near(image, colour) > ENOUGH, colour
            assert _red(image) < RED_NOISE  # nothing red in a valid state
            view.set_pose("paper-table3")  # the paper's colliding pose: the pair in red, on the same page
            assert view.shown.verdict.status == CheckStatus.COLLISION
            pair = view.shown.verdict.collisions[0]
            page.wait_for_text(["COLLISION", pair.a, pair.b], PAGE_TIMEOUT)  # the verdict and its pair, as text
            image = page.wait_for_screenshot(lambda image: _red(image) > ENOUGH, PAGE_TIMEOUT)
            assert _red(image) > ENOUGH  # the pair in red: ~6500
    finally:
        server.stop()


def test_a_motions_time_slider_shows_the_state_approve_sampled_there(tmp_path):
    """--plan / --approve: the time slider at a beat sample's time shows that sample; the
    clearance plotted is the samples' minimum distances; the violation is one click away."""
    from beatguard import check_batch
    from beatguard.approval import approve_path
    from beatguard.detector import CheckMode

    cell = load_cell("dual-ur5")
    straight = approve_path(cell, [cell.home, cell.pose("paper-table3")])  # the paper's colliding pose at its end
    assert not straight.approved and straight.violation is not None
    server, view = V.serve(cell, approval=straight, port=free_port())
    try:
        assert np.array_equal(view.shown.q, straight.q[0])
        for k in (1, len(straight.t) // 2, len(straight.t) - 1):
            view.time_slider.value = float(straight.t[k])
            assert np.array_equal(view.shown.q, straight.q[k])
            assert view.shown.verdict.min_distance == check(cell, straight.q[k]).min_distance
        expected = check_batch(cell, straight.q, mode=CheckMode.MINIMUM).distance
        assert np.array_equal(view.clearance, expected)
        shown = view.set_time(view.worst_t)
        assert view.worst_t == straight.violation.t
        k = view.sample_at(straight.violation.t)
        assert straight.t[k] <= straight.violation.t < (straight.t[k + 1] if k + 1 < len(straight.t) else np.inf)
        assert np.array_equal(shown.q, straight.q[k])
        # the violation lies between two samples: its button shows the straight line there, at the contact
        assert straight.violation.sample is None and straight.interpolation == "linear"
        shown = view.show_worst()
        u = (straight.violation.t - straight.t[k]) / (straight.t[k + 1] - straight.t[k])
        assert np.allclose(shown.q, straight.q[k] + u * (straight.q[k + 1] - straight.q[k]), atol=1e-12, rtol=0.0)
        assert shown.verdict.status == CheckStatus.COLLISION and check(cell, straight.q[k]).status == CheckStatus.VALID
        pair = {(c.a, c.b): c.distance for c in check(cell, shown.q, explain=True).pairs}
        assert abs(pair[(straight.violation.a, straight.violation.b)] - straight.violation.distance) < 1e-9
        assert view.time_slider.value == pytest.approx(straight.t[k])
        # the plot marks it: one point, on the sample shown at the violation's time
        t, clearance, margin, mark = (np.asarray(x) for x in view.plot.data)
        assert np.array_equal(np.flatnonzero(np.isfinite(mark)), [k]) and mark[k] == pytest.approx(clearance[k])
        assert np.allclose(margin, cell.margin * 1e3) and np.allclose(clearance, expected * 1e3)
        assert "first violation at t = " in view.plot.title
    finally:
        server.stop()


def test_play_runs_the_motion_to_its_end_and_pause_stops_it():
    import time

    from beatguard.approval import approve_path

    cell = load_cell("sr5a")
    motion = approve_path(cell, [cell.home, cell.home + 0.2])
    server, view = V.serve(cell, approval=motion, port=free_port())
    try:
        view.toggle_play()
        end = time.monotonic() + 60.0 + 5 * motion.duration  # bounded: real time, a loaded machine
        while view._playing.is_set() and time.monotonic() < end:
            time.sleep(0.05)
        assert not view._playing.is_set() and view.time_slider.value == pytest.approx(motion.t[-1])
        assert np.array_equal(view.shown.q, motion.q[-1])
        view.set_time(0.0)
        view.toggle_play()  # and pause at once: it stops before the end
        view.toggle_play()
        view._player.join(10.0)
        assert not view._player.is_alive() and not view._playing.is_set()
    finally:
        server.stop()


# ---------------------------------------------------------------------------------------------
# The legend


def test_the_legend_names_every_robot_in_its_colour_and_the_loads_obstacles_and_platform(page):
    cell, _, view = page
    labels = [label for label, _ in view.legend]
    for k, instance in enumerate(cell.robots):  # one entry per robot instance, in the colour its shapes are drawn in
        label = f"{instance.name} ({instance.robot.name})"
        assert (label, V.ROBOT_COLOURS[k]) in view.legend
        shape = next(
            s
            for s, name in enumerate(cell.shape_names)
            if name.startswith(f"{instance.name}/") and cell.shape_roles[s] == Role.LINK
        )
        assert view._base[shape] == V.ROBOT_COLOURS[k]
    roles = list(cell.shape_roles)
    for role, word, colour in ((Role.LOAD, "loads: ", V.LOAD_COLOUR), (Role.OBSTACLE, "obstacles: ", V.OBSTACLE_COLOUR)):
        names = {cell.shape_names[s] for s, r in enumerate(roles) if r == role}
        entry = [(label, c) for label, c in view.legend if label.startswith(word)]
        if names:
            ((label, c),) = entry
            assert c == colour and set(label.removeprefix(word).split(", ")) == names
        else:
            assert entry == []
    assert ("platform" in labels) == (Role.PLATFORM in roles)
    assert V.COLLISION_COLOUR in [c for _, c in view.legend] and V.CLOSEST_COLOUR in [c for _, c in view.legend]
    html = view.legend_html.content
    for label, colour in view.legend:  # on the page, each label after its swatch
        assert f"background:rgb{colour}" in html and label in html
    assert html.index(f"rgb{V.ROBOT_COLOURS[0]}") < html.index(labels[0])


# ---------------------------------------------------------------------------------------------
# The recorded meshes (covers)


@pytest.fixture
def covered_cell(tmp_path):
    """tests/data/planar_cell.toml whose arms' link L2 records four covers: a scaled mesh, a box,
    a mesh file that does not exist and one that is not a mesh."""
    trimesh = pytest.importorskip("trimesh", reason="covers' meshes are read with the import extra (trimesh)")
    trimesh.creation.box(extents=(200.0, 60.0, 40.0)).export(tmp_path / "part.stl")
    (tmp_path / "bad.stl").write_text("not a mesh\n")
    marker = 'name = "L2"\nshape = "capsule"\n'
    text = (DATA / "planar.toml").read_text()
    assert marker in text
    covers = (
        '[{ mesh = "part.stl", scale = [0.001, 0.001, 0.001], xyz = [0.25, 0.0, 0.0] }, '
        '{ box = [0.4, 0.08, 0.08], xyz = [0.25, 0.0, 0.0] }, { mesh = "gone.stl" }, { mesh = "bad.stl" }]'
    )
    (tmp_path / "planar.toml").write_text(text.replace(marker, marker + f"covers = {covers}\n"))
    (tmp_path / "cell.toml").write_text((DATA / "planar_cell.toml").read_text())
    return load_cell(tmp_path / "cell.toml")


def test_the_covers_toggle_adds_the_recorded_meshes_on_their_frames_and_removes_them(covered_cell):
    from beatguard.viz.covers import cover_overlays

    cell = covered_cell
    server, view = V.serve(cell, port=free_port())
    try:
        nodes = server.scene._handle_from_node_name
        before = set(nodes)
        assert not view.covers_box.disabled and not view.covers_box.value and view._cover_nodes == []
        q = cell.home + 0.3
        view.set_state(q)
        view.covers_box.value = True  # as a click does
        overlays, _ = cover_overlays(cell, skip_missing=True, skip_unreadable=True)
        assert len(overlays) == 4 and len(view._cover_nodes) == 4  # the mesh and the box of L2, on both arms
        added = set(nodes) - before
        assert len(added) == 4 and all(name.startswith("/frames/") for name in added)
        poses = frame_poses(cell, q)
        for handle, overlay in zip(view._cover_nodes, overlays, strict=True):
            f = cell.frame_index(overlay.robot, overlay.frame)
            assert handle.name.startswith(f"/frames/{f}/")  # rides on its frame
            frame = view._frame_nodes[f]
            assert np.abs(np.array(frame.position) - poses[f, :3, 3]).max() < 1e-6
            assert np.abs(_matrix(frame.wxyz) - poses[f, :3, :3]).max() < 1e-5
            assert np.allclose(handle.vertices, overlay.vertices, atol=1e-7) and np.array_equal(handle.faces, overlay.faces)
        # the files left out are named on the page, each once per arm
        notes = view.covers_text.content
        assert view.covers_text.visible and notes.count("gone.stl") == 2 and notes.count("bad.stl") == 2
        assert "covers[2]: mesh file not found" in notes and "covers[3]: not drawn: " in notes  # bad.stl: no vertices read
        assert all(
            node[0].opacity == V.COVERED_OPACITY for s, node in enumerate(view._nodes) if cell.shape_roles[s] != Role.PLATFORM
        )
        view.set_state(cell.home)  # the meshes move with their frames
        poses = frame_poses(cell, cell.home)
        for overlay in overlays:
            f = cell.frame_index(overlay.robot, overlay.frame)
            assert np.abs(np.array(view._frame_nodes[f].position) - poses[f, :3, 3]).max() < 1e-6
        view.covers_box.value = False
        assert set(nodes) == before and view._cover_nodes == [] and not view.covers_text.visible
        assert all(node[0].opacity is None for s, node in enumerate(view._nodes) if cell.shape_roles[s] != Role.PLATFORM)
        view.covers_box.value = True  # and back, read once
        assert len(set(nodes) - before) == 4
    finally:
        server.stop()


def test_the_covers_toggle_is_off_for_a_cell_without_covers(page):
    cell, _, view = page
    assert not any(instance.robot.covers for instance in cell.robots)
    assert view.covers_box.disabled and "records covers" in view.covers_box.hint


# ---------------------------------------------------------------------------------------------
# --remote: the verdicts a beatguard service answers (a real service on 127.0.0.1)

REMOTE_CELL = "sr5a"


@pytest.fixture(scope="module")
def service():
    from beatguard.service.client import Client, RemoteError
    from beatguard.service.server import Server, ServiceConfig

    endpoint = loopback()  # the module's in-process service
    server = Server(ServiceConfig(cells=[REMOTE_CELL], listen=[endpoint], instance_id="view"))
    try:
        server.start()
        with Client(endpoint, timeout=10.0) as client:

            def answers():
                try:
                    return client.info(REMOTE_CELL)["cell_digest"]
                except RemoteError:
                    return None

            digest = wait_until(answers, 30.0, "the in-process service")
            yield endpoint, client, digest
    finally:
        server.stop()


def _remote_view(endpoint: str, cell_arg: str = REMOTE_CELL):
    """The page `beatguard view CELL --remote ENDPOINT` serves: its verdict source, its digest."""
    from beatguard.service import cli
    from beatguard.service.cli import view as cli_view

    args = cli.build_parser().parse_args(["view", cell_arg, "--remote", endpoint])
    backend = cli.Backend(args)
    cell = load_cell(cell_arg)
    verdict_of, seen = cli_view._remote_verdicts(args, backend, cell)
    verdict_of(cell.home)
    server, view = V.serve(
        cell, port=free_port(), verdict_of=verdict_of, digest=seen["cell_digest"], source=f"the beatguard service at {endpoint}"
    )
    return backend, server, view


def test_verdict_from_json_gives_back_the_verdict():
    from beatguard.service.schema import verdict_from_json, verdict_json

    cell = load_cell("dual-ur5")
    rng = np.random.default_rng(5)
    for q in [cell.home, cell.pose("paper-table3"), cell.upper + 0.1, *rng.uniform(cell.lower, cell.upper, (8, 12))]:
        for explain in (False, True):
            truth = check(cell, q, explain=explain)
            got = verdict_from_json(json.loads(json.dumps(verdict_json(cell, truth))))
            assert repr(got._replace(elapsed_us=0.0)) == repr(truth._replace(elapsed_us=0.0))  # repr: NaN equals NaN


def test_remote_view_shows_the_services_verdicts_and_its_digest(service):
    from beatguard.service.schema import verdict_from_json

    endpoint, client, digest = service
    backend, server, view = _remote_view(endpoint)
    cell = view.cell
    try:
        assert digest[:16] in view.title.content and f"the beatguard service at {endpoint}" in view.title.content
        rng = np.random.default_rng(11)
        statuses = set()
        for q in [cell.home, cell.pose("paper-table3"), *rng.uniform(cell.lower, cell.upper, (10, cell.n_joints))]:
            shown = view.set_state(q)
            answer = verdict_from_json(client.check(REMOTE_CELL, q))
            truth = check(cell, q)
            assert shown.error is None and shown.verdict._replace(elapsed_us=0.0) == answer._replace(elapsed_us=0.0)
            assert shown.verdict.status == truth.status and shown.verdict.min_distance == truth.min_distance
            assert (shown.verdict.closest.a, shown.verdict.closest.b) == (truth.closest.a, truth.closest.b)
            statuses.add(truth.status)
            colours = [tuple(int(c) for c in node[0].color) for node in view._nodes]
            for c in truth.collisions:
                assert colours[view._index(c.a, c.a_shape)] == V.COLLISION_COLOUR
        assert CheckStatus.COLLISION in statuses and CheckStatus.VALID in statuses
        view.set_joint(0, 12.5)  # a slider asks the service too
        assert view.shown.verdict.min_distance == check(cell, view.shown.q).min_distance
    finally:
        server.stop()
        backend.close()


def test_remote_view_says_no_verdict_when_the_service_is_gone():
    from beatguard.service.server import Server, ServiceConfig

    endpoint = loopback()
    service = Server(ServiceConfig(cells=[REMOTE_CELL], listen=[endpoint], instance_id="view-gone"))
    service.start()
    stopped = False
    try:
        backend, server, view = wait_until(lambda: _try_remote_view(endpoint), 30.0, "the in-process service")
        try:
            view.set_state(view.cell.pose("paper-table3"))
            assert view.shown.verdict.status == CheckStatus.COLLISION
            service.stop()
            stopped = True
            shown = view.set_state(view.cell.pose("paper-table3"))
            assert shown.verdict is None and "no beatguard service answered" in shown.error
            assert view.verdict_text.content.startswith("**NO VERDICT**") and view.witness_line is None
            assert V.COLLISION_COLOUR not in [tuple(int(c) for c in node[0].color) for node in view._nodes]
        finally:
            server.stop()
            backend.close()
    finally:
        if not stopped:
            service.stop()


def _try_remote_view(endpoint: str):
    from beatguard.service.cli.common import NoService

    try:
        return _remote_view(endpoint)
    except NoService:
        return None


def _run(capsys, *argv) -> tuple[int, str, str]:
    from beatguard.service.cli import main

    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_remote_view_with_nothing_listening_is_exit_4_at_once(capsys):
    endpoint = loopback()
    code, out, err = _run(capsys, "view", REMOTE_CELL, "--remote", endpoint, "--no-browser", "--seconds", "600")
    assert code == 4 and out == "" and f"no beatguard service answered at {endpoint}" in err and "Traceback" not in err


def test_remote_view_of_a_cell_the_service_does_not_serve_is_exit_4(capsys, service):
    endpoint, _, _ = service
    code, out, err = _run(capsys, "view", "dual-ur5", "--remote", endpoint, "--no-browser", "--seconds", "600")
    assert code == 4 and out == "" and "does not serve the cell 'dual-ur5'" in err


def test_remote_view_takes_no_motion(capsys, service, tmp_path):
    endpoint, _, _ = service
    plan = tmp_path / "path.json"
    plan.write_text(json.dumps({"path": [[0.0] * 6, [0.1] * 6]}))
    code, out, err = _run(capsys, "view", REMOTE_CELL, "--remote", endpoint, "--approve", plan, "--no-browser")
    assert code == 2 and "--plan/--approve: not with --remote" in err


def test_remote_view_from_the_command_line_in_a_browser(service, tmp_path):
    """`beatguard view sr5a --remote ENDPOINT` (a process of its own) serves the page; chromium
    shows the service's digest and its verdict."""
    import os
    import signal
    import subprocess
    import sys

    endpoint, client, digest = service
    port = free_port()
    out_path = tmp_path / "view.out"
    with out_path.open("w") as out, (tmp_path / "view.err").open("w") as err:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "beatguard.service.cli",
                "view",
                REMOTE_CELL,
                "--remote",
                endpoint,
                "--no-browser",
                "--port",
                str(port),
                "--seconds",
                "600",
            ],
            stdout=out,
            stderr=err,
            start_new_session=True,
        )
    try:
        url = f"http://127.0.0.1:{port}/"
        line = wait_until(lambda: url in out_path.read_text() and out_path.read_text(), 180.0, "the view's URL line")
        assert digest in line and f"verdicts from the beatguard service at {endpoint}" in line
        expected = client.check(REMOTE_CELL, load_cell(REMOTE_CELL).home)
        with Chromium(tmp_path / "browser") as browser:
            page = browser.open(url)
            text = page.wait_for_text([digest[:16], f"the beatguard service at {endpoint}"], PAGE_TIMEOUT)
            assert expected["status"].upper() in text
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30.0)


def test_view_json_names_the_page_and_what_it_shows_first(capsys):
    code, out, err = _run(
        capsys, "view", "dual-ur5", "--pose", "paper-table3", "--json", "--no-browser", "--port", free_port(), "--seconds", "0.5"
    )
    line = json.loads(out)  # stdout: that one line (viser's banner goes to stderr)
    truth = check(load_cell("dual-ur5"), load_cell("dual-ur5").pose("paper-table3"))
    assert code == 0 and line["cell"] == "dual-ur5" and line["url"].startswith("http://127.0.0.1:")
    assert line["status"] == "collision" and line["min_distance"] == truth.min_distance and line["remote"] is None
    from beatguard.service.sentcell import digest_of

    assert line["cell_digest"] == digest_of(load_cell("dual-ur5")) and line["motion"] is None
