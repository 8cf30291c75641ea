"""Callers' spline trajectories through every way in: `interpolation` (linear, cubic, quintic) with
`qd` / `qdd`, and ROS `trajectory_msgs/JointTrajectory` JSON, over a real zenoh session on
loopback, the CLI and the request parser; bad requests refused naming the field."""

from __future__ import annotations

import json

import numpy as np
import pytest
from beatguard import load_cell
from beatguard.service.cli import main as cli_main
from beatguard.service.client import Client, RemoteError
from beatguard.service.handlers import handle
from beatguard.service.harness import answers_info, loopback, running, wait_until
from beatguard.service.server import ServiceConfig
from conftest import bowed_spline

pytestmark = pytest.mark.integration  # a real zenoh service on loopback

CELL = "dual-ur5"
DURATION = 4.0


@pytest.fixture(scope="module")
def cell():
    return load_cell(CELL)


@pytest.fixture(scope="module")
def bowed(cell):
    """Two samples 4 s apart whose straight line is approved, with velocities (within the
    limits) that bow the cubic spline between them into the cell (`conftest.bowed_spline`)."""
    found = bowed_spline(cell, DURATION)
    assert found is not None, "no bowed spline found from this seed"
    t, q, v, _ = found
    return {"t": t.tolist(), "q": q.tolist(), "qd": v.tolist()}


@pytest.fixture(scope="module")
def client():
    endpoint = loopback()
    with running(ServiceConfig(cells=[CELL], listen=[endpoint], instance_id="splines")), Client(endpoint, timeout=30.0) as c:
        wait_until(lambda: answers_info(c, CELL), 10.0, "the in-process server")
        yield c


def _ros(cell, trajectory: dict, order=None) -> dict:
    """The same trajectory as a JointTrajectory message, joints in `order` (indices)."""
    order = list(range(cell.n_joints)) if order is None else order
    points = []
    for k, t in enumerate(trajectory["t"]):
        sec = int(t)
        point = {
            "positions": [trajectory["q"][k][j] for j in order],
            "time_from_start": {"sec": sec, "nanosec": round((t - sec) * 1e9)},
        }
        if "qd" in trajectory:
            point["velocities"] = [trajectory["qd"][k][j] for j in order]
        points.append(point)
    return {"joint_names": [cell.joint_names[j] for j in order], "points": points}


def test_a_bowed_spline_is_a_collision_over_zenoh_and_its_linear_reading_is_approved(client, bowed):
    cubic = client.approve(CELL, {"trajectory": bowed, "interpolation": "cubic"})
    assert cubic["status"] == "rejected" and cubic["violation"]["kind"] == "collision", cubic["reason"]
    assert cubic["trajectory"]["interpolation"] == "cubic"
    assert 0.0 < cubic["violation"]["t"] < DURATION
    assert cubic["approval_id"] is None
    linear = client.approve(CELL, {"trajectory": bowed})  # default: linear, qd not the model
    assert linear["status"] == "approved" and linear["trajectory"]["interpolation"] == "linear"
    assert client.approve(CELL, {"trajectory": bowed, "interpolation": "linear"})["approval_id"] == linear["approval_id"]


def test_a_ros_joint_trajectory_in_any_joint_order_is_the_same_request(client, cell, bowed):
    plain = client.approve(CELL, {"trajectory": bowed, "interpolation": "cubic"})
    order = list(range(cell.n_joints))[::-1]
    ros = client.approve(CELL, {"trajectory": _ros(cell, bowed, order), "interpolation": "cubic"})
    assert ros["status"] == plain["status"] == "rejected"
    assert ros["violation"] == plain["violation"]
    assert ros["trajectory"]["q"] == plain["trajectory"]["q"]


def test_a_clear_spline_is_approved_with_an_id_of_its_own(client, cell):
    q = [cell.home.tolist(), (cell.home + 0.05).tolist()]
    body = {"trajectory": {"t": [0.0, 2.0], "q": q, "qd": [[0.0] * cell.n_joints, [0.01] * cell.n_joints]}}
    cubic = client.approve(CELL, {**body, "interpolation": "cubic"})
    linear = client.approve(CELL, body)
    assert cubic["status"] == linear["status"] == "approved"
    assert cubic["approval_id"] != linear["approval_id"]  # the id covers the motion: a spline is not the polyline
    assert len(cubic["trajectory"]["qdd"]) == len(cubic["trajectory"]["t"])
    quintic = client.approve(
        CELL, {"trajectory": {**body["trajectory"], "qdd": [[0.0] * cell.n_joints] * 2}, "interpolation": "quintic"}
    )
    assert quintic["status"] == "approved" and quintic["trajectory"]["interpolation"] == "quintic"
    assert quintic["approval_id"] not in (cubic["approval_id"], linear["approval_id"])


def test_a_subset_of_joints_with_the_rest_fixed(client, cell):
    named = list(range(6))  # the left arm moves, the right arm stays at home
    traj = {"t": [0.0, 2.0], "q": [cell.home.tolist(), (cell.home + 0.05).tolist()]}
    message = _ros(cell, traj, named)
    fixed = {cell.joint_names[j]: float(cell.home[j]) for j in range(6, cell.n_joints)}
    reply = client.approve(CELL, {"trajectory": message, "fixed": fixed})
    assert reply["status"] == "approved"
    assert np.allclose(np.array(reply["trajectory"]["q"])[:, 6:], cell.home[6:])
    with pytest.raises(RemoteError) as err:
        client.approve(CELL, {"trajectory": message})
    assert err.value.field == "trajectory.joint_names"


def _zero(cell):
    return [0.0] * cell.n_joints


@pytest.mark.parametrize(
    "change, field",
    [
        (lambda b, c: b.update(interpolation="spline"), "interpolation"),
        (lambda b, c: b.update(interpolation="cubic"), "trajectory.qd"),
        (lambda b, c: b.update(interpolation="quintic", trajectory={**b["trajectory"], "qd": [_zero(c)] * 2}), "trajectory.qdd"),
        (lambda b, c: b["trajectory"].update(qd=[_zero(c)] * 3), "trajectory.qd"),
        (lambda b, c: b["trajectory"].update(qd=[[0.0, 1.0]] * 2), "trajectory.qd[0]"),
        (lambda b, c: b.update(fixed={}), "fixed"),
        (lambda b, c: b.update(path=b.pop("trajectory")["q"], interpolation="cubic"), "interpolation"),
        (lambda b, c: b.update(trajectory=_ros(c, b["trajectory"]), units="deg"), "units"),
        (lambda b, c: b.update(trajectory={**_ros(c, b["trajectory"]), "frame": 1}), "trajectory.frame"),
        (lambda b, c: b.update(trajectory=_ros(c, b["trajectory"]), fixed={"nope": 1.0}), "fixed.nope"),
    ],
)
def test_bad_spline_requests_are_refused_naming_the_field(cell, change, field):
    body = {"trajectory": {"t": [0.0, 2.0], "q": [cell.home.tolist(), cell.home.tolist()]}}
    change(body, cell)
    with pytest.raises(Exception) as err:
        handle(cell, "approve", json.loads(json.dumps(body)))
    assert getattr(err.value, "field", None) == field, err.value


def test_the_cli_certifies_what_it_is_told_and_says_so(tmp_path, capsys, bowed):
    path = tmp_path / "spline.json"
    path.write_text(json.dumps({"trajectory": bowed}))
    assert cli_main(["approve", CELL, str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["trajectory"]["interpolation"] == "linear"
    assert cli_main(["approve", CELL, str(path), "--interpolation", "cubic"]) == 1
    out = capsys.readouterr().out
    assert "REJECTED" in out and "as the cubic spline through the samples" in out
    path.write_text(json.dumps({"trajectory": {"t": bowed["t"], "q": bowed["q"]}}))
    assert cli_main(["approve", CELL, str(path), "--interpolation", "cubic"]) == 2
    assert "trajectory.qd" in capsys.readouterr().err
