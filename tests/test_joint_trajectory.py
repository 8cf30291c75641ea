"""ROS JointTrajectory messages (JSON) read into the cell's state vector."""

import numpy as np
import pytest
from beatguard import load_cell
from beatguard.errors import BadInput
from beatguard.jointtrajectory import read_joint_trajectory


@pytest.fixture(scope="module")
def cell():
    return load_cell("dual-ur5")


def _message(cell, order, points=3, velocities=True, accelerations=False):
    rng = np.random.default_rng(5)
    names = [cell.joint_names[i] for i in order]
    pts = []
    for p in range(points):
        point = {"positions": list(rng.uniform(-1, 1, len(names))), "time_from_start": {"sec": p, "nanosec": 250_000_000}}
        if velocities:
            point["velocities"] = list(rng.uniform(-0.1, 0.1, len(names)))
        if accelerations:
            point["accelerations"] = list(rng.uniform(-0.1, 0.1, len(names)))
        pts.append(point)
    return {"joint_names": names, "points": pts}


def test_names_in_any_order_map_to_the_state_vector(cell):
    order = list(range(cell.n_joints))[::-1]
    msg = _message(cell, order, accelerations=True)
    tr = read_joint_trajectory(cell, msg)
    assert np.allclose(tr.t, [0.25, 1.25, 2.25])
    for col, i in enumerate(order):
        assert tr.q[1, i] == msg["points"][1]["positions"][col]
        assert tr.qd[2, i] == msg["points"][2]["velocities"][col]
        assert tr.qdd[0, i] == msg["points"][0]["accelerations"][col]


def test_seconds_as_a_number_and_no_velocities(cell):
    msg = _message(cell, range(cell.n_joints), velocities=False)
    for p, point in enumerate(msg["points"]):
        point["time_from_start"] = 0.5 * p
    tr = read_joint_trajectory(cell, msg)
    assert tr.qd is None and tr.qdd is None and np.allclose(tr.t, [0.0, 0.5, 1.0])


def test_a_subset_needs_the_other_joints_fixed(cell):
    half = range(cell.n_joints // 2)
    msg = _message(cell, half)
    with pytest.raises(BadInput) as err:
        read_joint_trajectory(cell, msg)
    assert err.value.field == "joint_names" and cell.joint_names[-1] in str(err.value)
    fixed = {cell.joint_names[i]: 0.25 for i in range(cell.n_joints // 2, cell.n_joints)}
    tr = read_joint_trajectory(cell, msg, fixed)
    assert (tr.q[:, -1] == 0.25).all() and (tr.qd[:, -1] == 0.0).all()


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (lambda m: m["joint_names"].__setitem__(1, "nope"), "joint_names[1]"),
        (lambda m: m["joint_names"].__setitem__(1, m["joint_names"][0]), "joint_names[1]"),
        (lambda m: m["points"][1]["positions"].pop(), "points[1].positions"),
        (lambda m: m["points"][2]["positions"].__setitem__(0, "1.0"), "points[2].positions[0]"),
        (lambda m: m["points"][2]["positions"].__setitem__(0, float("nan")), "points[2].positions[0]"),
        (lambda m: m["points"][1].pop("velocities"), "points[1].velocities"),
        (lambda m: m["points"][2].__setitem__("time_from_start", {"sec": 0, "nanosec": 0}), "points[2].time_from_start"),
        (
            lambda m: m["points"][1].__setitem__("time_from_start", {"sec": 1, "nanosec": 10**9}),
            "points[1].time_from_start.nanosec",
        ),
        (lambda m: m["points"][1].__setitem__("time_from_start", {"sec": 1.5}), "points[1].time_from_start.sec"),
        (lambda m: m["points"][0].__setitem__("velocity", []), "points[0].velocity"),
        (lambda m: m.__setitem__("points", m["points"][:1]), "points"),
    ],
)
def test_bad_messages_are_refused_naming_the_field(cell, change, field):
    msg = _message(cell, range(cell.n_joints))
    change(msg)
    with pytest.raises(BadInput) as err:
        read_joint_trajectory(cell, msg)
    assert err.value.field == field, str(err.value)
