"""`beatguard view` (viz/view.py): a real viser server on 127.0.0.1, driven from Python; what
the page shows is what `check` and `world_shapes` give for the state."""

from __future__ import annotations

import socket
import subprocess
import urllib.request

import numpy as np
import pytest
from beatguard import CheckStatus, check, load_cell, world_shapes

viser = pytest.importorskip("viser", reason="the view extra (viser) is part of the test extras: install '.[test]'")

from beatguard.viz import view as V  # noqa: E402


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module", params=["dual-ur5", "sr5a"])
def page(request):
    cell = load_cell(request.param)
    server, view = V.serve(cell, port=_free_port())
    yield cell, server, view
    server.stop()


def _matrix(wxyz) -> np.ndarray:
    w, x, y, z = wxyz
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])  # fmt: skip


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
        # a colliding pair's shapes are red, the closest pair of a valid state orange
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


COLLISION_WORD = {CheckStatus.VALID: "**VALID**", CheckStatus.COLLISION: "**COLLISION**",
                  CheckStatus.JOINT_LIMIT: "**JOINT_LIMIT**"}  # fmt: skip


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
# In a real browser: Debian's chromium, headless, WebGL in software (swiftshader)

CHROMIUM_FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader", "--enable-unsafe-swiftshader",
                  "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--window-size=1000,700", "--virtual-time-budget=12000")  # fmt: skip


def _chromium() -> str:
    import shutil

    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found is None:
        pytest.fail("no chromium on PATH: the page is tested in a real browser (Debian: apt-get install chromium; "
                    ".ci/run installs it)")  # fmt: skip
    return found


def _browse(tmp_path, url: str, name: str) -> tuple[np.ndarray, str]:
    """The page at `url` as headless chromium shows it: its screenshot (an RGB(A) array) and
    its DOM (the GUI's text)."""
    import matplotlib.image

    profile, shot = tmp_path / f"profile-{name}", tmp_path / f"{name}.png"
    dom, log = tmp_path / f"{name}.html", tmp_path / f"{name}.log"
    # into files, not pipes: chromium's helper processes may hold a pipe open after it exits
    with dom.open("w") as out, log.open("w") as err:
        subprocess.run([_chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={profile}", f"--screenshot={shot}", "--dump-dom",
                        url], stdout=out, stderr=err, timeout=300)  # fmt: skip
    assert shot.exists(), log.read_text(errors="replace")[-2000:]
    return matplotlib.image.imread(shot), dom.read_text(errors="replace")


def _pixels_near(image: np.ndarray, colour, tolerance: float = 0.12) -> int:
    """Pixels whose colour is within `tolerance` of `colour`'s hue and saturation (shading
    scales a lit colour; its channels keep their ratios)."""
    rgb = image[..., :3].reshape(-1, 3).astype(float)
    target = np.array(colour, float) / 255.0
    norm = np.linalg.norm(rgb, axis=1)
    lit = norm > 0.15
    cos = (rgb[lit] @ target) / (norm[lit] * np.linalg.norm(target))
    return int((cos > 1.0 - tolerance * tolerance).sum())


def test_a_browser_shows_the_scene_and_the_verdict(tmp_path):
    cell = load_cell("dual-ur5")
    server, view = V.serve(cell, port=_free_port())
    try:
        url = f"http://127.0.0.1:{server.get_port()}/"
        image, dom = _browse(tmp_path, url, "valid")
        for colour in V.ROBOT_COLOURS[:2]:  # both arms are drawn in their colours
            assert _pixels_near(image, colour) > 2000, colour
        assert _pixels_near(image, V.COLLISION_COLOUR, 0.1) < 600  # nothing red in a valid state (the axes icon: ~90)
        assert "<strong>dual-ur5</strong>" in dom and "<strong>VALID</strong>" in dom and "minimum distance" in dom
        view.set_pose("paper-table3")  # the paper's colliding pose: the pair in red
        assert view.shown.verdict.status == CheckStatus.COLLISION
        image, dom = _browse(tmp_path, url, "collision")
        assert _pixels_near(image, V.COLLISION_COLOUR, 0.1) > 2000  # the pair in red: ~6500
        assert "<strong>COLLISION</strong>" in dom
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
    server, view = V.serve(cell, approval=straight, port=_free_port())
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
    finally:
        server.stop()


def test_play_runs_the_motion_to_its_end_and_pause_stops_it():
    import time

    from beatguard.approval import approve_path

    cell = load_cell("sr5a")
    motion = approve_path(cell, [cell.home, cell.home + 0.2])
    server, view = V.serve(cell, approval=motion, port=_free_port())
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
