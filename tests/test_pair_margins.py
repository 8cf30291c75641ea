"""Margins per pair and padding per shape (`[[collision.margin]]`, `[collision.padding]`,
`QueryOptions.margins`, a request's `margins`): a grasp whose fingers stop 3 mm from the target
is valid at a finger-target margin of 2 mm and a collision at the cell's 1 cm; every other pair
keeps the cell's margin; the certificate, batch checks, q-files and the service use the pair's
own margin; a request lowers a margin only as far as the cell lets it."""

import json
import math

import numpy as np
import pytest
from beatguard import (
    BadInput,
    CheckMode,
    CheckStatus,
    ModelError,
    PairMargin,
    QueryOptions,
    cell_digest,
    cell_from_dict,
    check,
    check_batch,
    frame_poses,
    state_status,
)
from beatguard._core.layout import CertifyStatus, certification
from beatguard.detector import segment_certificate
from beatguard.margins import margin_table
from beatguard.service.handlers import handle

GAP = 0.003  # m: each finger's inner face to the target at the grasp
Q = [0.3, -1.2, 1.6, -1.9, -1.57, 0.0]  # the grasp: flange pointing down over the table


def _grasp_data(rules=None, padding=None, target_xyz=None):
    """A UR5 with two finger boxes on its flange (loads) and a target box between them,
    `GAP` from each finger's inner face (placed from the flange pose at `Q`)."""
    data = {
        "cell": {"name": "grasp", "margin": 0.01},
        "robots": [{"name": "arm", "model": "ur5", "xyz": [0.0, 0.0, 0.0]}],
        "loads": [
            {"name": "finger_l", "robot": "arm", "shape": "box", "size": [0.02, 0.01, 0.06], "xyz": [0.0, 0.035, 0.16]},
            {"name": "finger_r", "robot": "arm", "shape": "box", "size": [0.02, 0.01, 0.06], "xyz": [0.0, -0.035, 0.16]},
        ],
        "collision": {},
    }
    if target_xyz is not None:
        # the target's inner width: the fingers' inner faces are 0.06 m apart (0.035 - 0.005 each side)
        data["obstacles"] = [
            {"name": "target", "shape": "box", "size": [0.02, 0.06 - 2 * GAP, 0.04], **target_xyz},
        ]
    if rules is not None:
        data["collision"]["margin"] = rules
    if padding is not None:
        data["collision"]["padding"] = padding
    return data


def _target_pose():
    """xyz and quat of a target between the fingers at `Q` (in the flange's orientation)."""
    bare = cell_from_dict(_grasp_data())
    poses = frame_poses(bare, Q)
    flange = poses[bare.frame_index("arm", bare.robots[0].robot.flange_frame)] @ bare.robots[0].robot.flange.matrix()
    centre = flange[:3, :3] @ np.array([0.0, 0.0, 0.16]) + flange[:3, 3]
    from beatguard.transforms import rotation_to_quaternion

    return {"xyz": [float(v) for v in centre], "quat": [float(v) for v in rotation_to_quaternion(flange[:3, :3])]}


@pytest.fixture(scope="module")
def target():
    return _target_pose()


FINGERS = {"pair": ["arm/finger_*", "obstacle/target"], "margin": 0.002}


@pytest.fixture(scope="module")
def default_cell(target):
    return cell_from_dict(_grasp_data(target_xyz=target))


@pytest.fixture(scope="module")
def grasp_cell(target):
    return cell_from_dict(_grasp_data([FINGERS], target_xyz=target))


def test_the_fingers_are_where_the_test_puts_them(default_cell):
    """The construction: each finger is GAP from the target, and no other pair is below the margin."""
    v = check(default_cell, Q)
    fingers = {frozenset((c.a, c.b)) for c in v.collisions}
    assert fingers == {frozenset(("arm/finger_l", "obstacle/target")), frozenset(("arm/finger_r", "obstacle/target"))}
    assert all(abs(c.distance - GAP) < 1e-9 for c in v.collisions)
    others = [p for p in check(default_cell, Q, explain=True).pairs if "obstacle/target" not in (p.a, p.b)]
    assert min(p.distance for p in others) > 0.011  # every other pair clear of the cell's margin


def test_a_grasp_is_valid_with_its_own_margin_and_a_collision_without(default_cell, grasp_cell):
    assert check(default_cell, Q).status == CheckStatus.COLLISION
    assert state_status(default_cell, np.array(Q)) == CheckStatus.COLLISION
    v = check(grasp_cell, Q)
    assert v.status == CheckStatus.VALID and state_status(grasp_cell, np.array(Q)) == CheckStatus.VALID
    # the deciding pair is a finger against the target: its distance and its own margin
    assert {v.closest.a, v.closest.b} <= {"arm/finger_l", "arm/finger_r", "obstacle/target"}
    assert abs(v.min_distance - GAP) < 1e-9 and v.margin == pytest.approx(0.002) and v.closest.margin == pytest.approx(0.002)
    assert v.closest.as_dict()["margin"] == pytest.approx(0.002)
    # below its own margin it collides, and reports that margin
    tight = cell_from_dict(_grasp_data([{**FINGERS, "margin": 0.004}], target_xyz=_target_pose()))
    t = check(tight, Q)
    assert t.status == CheckStatus.COLLISION and [c.margin for c in t.collisions] == [pytest.approx(0.004)] * 2
    assert all(abs(c.distance - GAP) < 1e-9 for c in t.collisions)


def test_every_other_pair_keeps_the_cells_margin(grasp_cell, target):
    """The finger rule does not loosen the target against the arm's links: a state where the
    wrist comes 5 mm from the target still collides."""
    mine = margin_table(grasp_cell)
    names = grasp_cell.pair_names
    for p, (a, b) in enumerate(names):
        finger = "obstacle/target" in (a, b) and ("finger" in a or "finger" in b)
        assert mine[0] + mine[1 + p] == pytest.approx(0.002 if finger else 0.01)
    # padding: the wrist's pairs need 5 mm more
    padded = cell_from_dict(_grasp_data([FINGERS], {"arm/wrist_*": 0.005}, target_xyz=target))
    table = margin_table(padded)
    for p, (a, b) in enumerate(padded.pair_names):
        n = (a.startswith("arm/wrist_")) + (b.startswith("arm/wrist_"))
        finger = "obstacle/target" in (a, b) and ("finger" in a or "finger" in b)
        assert table[0] + table[1 + p] == pytest.approx((0.002 if finger else 0.01) + 0.005 * n)


def test_verdicts_agree_with_the_exact_distances_under_own_margins(target):
    """Random states: every path (check, state_status, check_batch in both modes) says
    collision exactly when some pair's exact distance is below its own margin."""
    cell = cell_from_dict(
        _grasp_data([FINGERS, {"pair": ["arm/*", "platform"], "margin": 0.012}], {"arm/forearm_link": 0.02}, target)
    )
    rng = np.random.default_rng(3)
    spread = np.geomspace(0.003, 1.0, 300)[:, None]  # from a few mm off the grasp to far from it
    states = np.array(Q) + spread * rng.normal(size=(300, 6))
    table = margin_table(cell)
    limits = table[0] + table[1:]
    batch_v = check_batch(cell, states)
    batch_m = check_batch(cell, states, mode=CheckMode.MINIMUM)
    both = 0
    for k, q in enumerate(states):
        pairs = check(cell, q, explain=True).pairs
        exact = np.array([p.distance for p in pairs])
        collides = bool((exact < limits).any())
        v = check(cell, q)
        assert (v.status == CheckStatus.COLLISION) == collides, k
        assert (state_status(cell, q) == CheckStatus.COLLISION) == collides
        assert (batch_v.status[k] == CheckStatus.COLLISION) == collides
        assert (batch_m.status[k] == CheckStatus.COLLISION) == collides
        slack = exact - limits
        p = int(np.argmin(slack))
        assert v.min_distance - v.margin == pytest.approx(slack[p], abs=1e-9)
        assert batch_m.distance[k] == pytest.approx(exact[p], abs=1e-9)
        both += collides
    assert 0 < both < len(states)  # both verdicts occur


def test_the_certificate_uses_each_pairs_margin(default_cell, target):
    """A straight approach onto the grasp: certified with a finger-target margin of 0 (the
    fingers never touch the target on the way in), a contact at the cell's margin."""
    grasp_cell = cell_from_dict(_grasp_data([{**FINGERS, "margin": 0.0}], target_xyz=target))
    qa = np.array(Q) + np.array([0.0, -0.3, 0.0, 0.0, 0.0, 0.0])
    qb = np.array(Q)
    assert check(grasp_cell, qa).valid and check(default_cell, qa).valid
    mine = certification(segment_certificate(grasp_cell, qa, qb, 4096))
    theirs = certification(segment_certificate(default_cell, qa, qb, 4096))
    assert mine.status == CertifyStatus.CERTIFIED
    assert theirs.status == CertifyStatus.COLLISION


def test_a_query_lowers_a_margin_only_where_the_cell_lets_it(target):
    lowerable = cell_from_dict(_grasp_data([{**FINGERS, "margin": 0.01, "lowest": 0.0}], target_xyz=target))
    assert check(lowerable, Q).status == CheckStatus.COLLISION
    down = QueryOptions(margins=(PairMargin("arm/finger_*", "obstacle/target", 0.001),))
    assert check(lowerable, Q, options=down).status == CheckStatus.VALID
    assert check_batch(lowerable, np.array([Q]), options=down).status[0] == CheckStatus.VALID
    # not below `lowest`, not a pair without a rule, not a name that is no pair
    with pytest.raises(BadInput) as err:
        check(lowerable, Q, options=QueryOptions(margins=(PairMargin("arm/wrist_3_link", "obstacle/target", 0.001),)))
    assert err.value.field == "margins[0].margin"
    floor = cell_from_dict(_grasp_data([{**FINGERS, "margin": 0.01, "lowest": 0.002}], target_xyz=target))
    with pytest.raises(BadInput) as err:
        check(floor, Q, options=QueryOptions(margins=(PairMargin("arm/finger_l", "obstacle/target", 0.001),)))
    assert err.value.field == "margins[0].margin" and "0.002" in str(err.value)
    with pytest.raises(BadInput) as err:
        check(floor, Q, options=QueryOptions(margins=(PairMargin("arm/fingr_l", "obstacle/target", 0.02),)))
    assert err.value.field == "margins[0].pair"
    # raising is always allowed
    up = QueryOptions(margins=(PairMargin("arm/*", "obstacle/target", 0.05),))
    assert check(floor, Q, options=up).status == CheckStatus.COLLISION


@pytest.mark.parametrize(
    "rules, padding, field",
    [
        ([{"pair": ["arm/finger_*", "obstacle/target"], "margin": -0.001}], None, "collision.margin[0].margin"),
        ([{"pair": ["arm/finger_*", "obstacle/target"], "margin": 0.002, "lowest": 0.003}], None, "collision.margin[0].lowest"),
        ([{"pair": ["arm/fingers", "obstacle/target"], "margin": 0.002}], None, "collision.margin[0].pair[0]"),
        ([{"pair": ["arm/finger_l"], "margin": 0.002}], None, "collision.margin[0].pair"),
        ([{"pair": ["arm/finger_l", "obstacle/target"], "margin": float("nan")}], None, "collision.margin[0].margin"),
        ([{"pair": ["arm/finger_l", "obstacle/target"], "margin": 0.002, "extra": 1}], None, "collision.margin[0]"),
        (None, {"arm/wrist_1_link": -0.01}, "collision.padding.arm/wrist_1_link"),
        (None, {"arm/wrist_9_link": 0.01}, "collision.padding.arm/wrist_9_link"),
    ],
)
def test_bad_rules_are_refused_naming_the_field(target, rules, padding, field):
    with pytest.raises(ModelError) as err:
        cell_from_dict(_grasp_data(rules, padding, target))
    assert err.value.field == field


def test_rules_change_the_digest_and_a_cell_without_keeps_it(target):
    plain = cell_from_dict(_grasp_data(target_xyz=target))
    assert cell_digest(cell_from_dict(_grasp_data([], {}, target))) == cell_digest(plain)
    ruled = cell_from_dict(_grasp_data([FINGERS], target_xyz=target))
    other = cell_from_dict(_grasp_data([{**FINGERS, "margin": 0.003}], target_xyz=target))
    assert len({cell_digest(plain), cell_digest(ruled), cell_digest(other)}) == 3


def test_requests_carry_bounded_margins(target):
    cell = cell_from_dict(_grasp_data([{**FINGERS, "margin": 0.01, "lowest": 0.0}], target_xyz=target))
    reply, _ = handle(cell, "check", {"q": Q})
    assert reply["status"] == "collision" and all("margin" not in c for c in reply["collisions"])
    reply, _ = handle(cell, "check", {"q": Q, "margins": [{"pair": ["arm/finger_*", "obstacle/target"], "margin": 0.002}]})
    assert reply["status"] == "valid" and reply["closest"]["margin"] == pytest.approx(0.002)
    for bad, field in [
        ([{"pair": ["arm/finger_*", "obstacle/target"], "margin": -1}], "margins[0].margin"),
        ([{"pair": ["arm/finger_*"], "margin": 0.0}], "margins[0].pair"),
        ([{"pair": ["arm/finger_*", "obstacle/target"], "margin": 0.0, "x": 1}], "margins[0].x"),
        ([{"pair": ["arm/upper_arm_link", "obstacle/target"], "margin": 0.0}], "margins[0].margin"),
        ({"pair": []}, "margins"),
    ]:
        with pytest.raises(BadInput) as err:
            handle(cell, "check", {"q": Q, "margins": bad})
        assert err.value.field == field, bad
    json.dumps(reply)  # plain JSON


def test_approval_and_its_id_follow_the_requests_margins(target):
    """An approach onto the grasp: rejected at the cell's margin, approved with the request
    lowering the finger-target margin; the approval id covers the margins."""
    cell = cell_from_dict(_grasp_data([{**FINGERS, "margin": 0.01, "lowest": 0.0}], target_xyz=target))
    qa = (np.array(Q) + np.array([0.0, -0.3, 0.0, 0.0, 0.0, 0.0])).tolist()
    path = {"path": [qa, Q]}
    rejected, _ = handle(cell, "approve", path)
    assert rejected["status"] == "rejected" and rejected["violation"]["kind"] == "collision"
    lowered = {"pair": ["arm/finger_*", "obstacle/target"], "margin": 0.0}
    approved, _ = handle(cell, "approve", {**path, "margins": [lowered]})
    assert approved["status"] == "approved"
    # the finger's edge grazes the target's on the way in: any margin above 0 stops it there
    grazed, _ = handle(cell, "approve", {**path, "margins": [{**lowered, "margin": 0.0005}]})
    assert grazed["status"] == "rejected" and grazed["violation"]["distance"] < 0.0005
    assert {grazed["violation"]["a"], grazed["violation"]["b"]} <= {"arm/finger_l", "arm/finger_r", "obstacle/target"}
    each = [{"pair": [f"arm/finger_{s}", "obstacle/target"], "margin": 0.0} for s in "lr"]
    again, _ = handle(cell, "approve", {**path, "margins": each})
    assert again["status"] == "approved" and again["approval_id"] != approved["approval_id"]
    assert again["trajectory"]["q"] == approved["trajectory"]["q"]
    assert math.isfinite(approved["min_distance"])


@pytest.mark.integration  # a real zenoh service on loopback
def test_the_service_answers_with_each_pairs_margin(tmp_path, target):
    """The grasp cell served over zenoh: the verdicts and replies of the in-process handler,
    replies that conform to `beatguard schema`, `info` listing the pair margins, and a request
    lowering a margin the cell does not let go lower refused naming the field."""
    from beatguard.importer.tomltext import dumps
    from beatguard.service.client import Client, RemoteError
    from beatguard.service.contract import schemas
    from beatguard.service.harness import answers_info, loopback, running, wait_until
    from beatguard.service.server import ServiceConfig
    from jsonschema import Draft202012Validator

    path = tmp_path / "grasp.toml"
    path.write_text(dumps(_grasp_data([{**FINGERS, "margin": 0.01, "lowest": 0.0}], target_xyz=target)))
    validators = {(op, part): Draft202012Validator(s) for op, parts in schemas().items() for part, s in parts.items()}
    endpoint = loopback()
    lowered = [{"pair": ["arm/finger_*", "obstacle/target"], "margin": 0.002}]
    with running(ServiceConfig(cells=[str(path)], listen=[endpoint], instance_id="margins")):
        with Client(endpoint, timeout=10.0) as c:
            wait_until(lambda: answers_info(c, "grasp"), 10.0, "the in-process server")
            plain = c.request("grasp", "check", {"q": Q})
            mine = c.request("grasp", "check", {"q": Q, "margins": lowered})
            info = c.request("grasp", "info", {})
            for op, reply in (("check", plain), ("check", mine), ("info", info)):
                validators[op, "reply"].validate(reply)
            assert plain["status"] == "collision" and mine["status"] == "valid"
            assert mine["margin"] == pytest.approx(0.002) and mine["closest"]["margin"] == pytest.approx(0.002)
            assert {(p["a"], p["b"]): p.get("lowest") for p in info["pair_margins"]} == {
                ("arm/finger_l", "obstacle/target"): 0.0,
                ("arm/finger_r", "obstacle/target"): 0.0,
            }
            with pytest.raises(RemoteError) as err:
                c.request("grasp", "check", {"q": Q, "margins": [{"pair": ["arm/upper_arm_link", "platform"], "margin": 0.0}]})
            assert err.value.code == "bad_request" and err.value.field == "margins[0].margin"
    cell = cell_from_dict(_grasp_data([{**FINGERS, "margin": 0.01, "lowest": 0.0}], target_xyz=target))
    local, _ = handle(cell, "check", {"q": Q, "margins": lowered})
    assert local["status"] == mine["status"] and local["min_distance"] == mine["min_distance"]


def test_info_and_matrix_show_each_pairs_margin(tmp_path, target, capsys):
    from beatguard.importer.tomltext import dumps
    from beatguard.service.cli import main as cli_main

    path = tmp_path / "grasp.toml"
    path.write_text(dumps(_grasp_data([{**FINGERS, "lowest": 0.001}], {"arm/wrist_3_link": 0.004}, target)))
    assert cli_main(["matrix", str(path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    own = {(p["a"], p["b"]): p for p in data["pair_margins"]}
    assert own["arm/finger_l", "obstacle/target"] == {
        "a": "arm/finger_l",
        "b": "obstacle/target",
        "margin": 0.002,
        "lowest": 0.001,
    }
    assert (
        own["arm/wrist_3_link", "obstacle/target"]["margin"] == pytest.approx(0.014)
        and "lowest" not in own["arm/wrist_3_link", "obstacle/target"]
    )
    assert all(p["margin"] != 0.01 or "lowest" in p for p in own.values())
    assert cli_main(["matrix", str(path)]) == 0
    text = capsys.readouterr().out
    assert (
        "'m' = checked at a margin of its own" in text
        and "arm/finger_l - obstacle/target: 0.002 m (a request may lower it to 0.001 m)" in text
    )
    assert cli_main(["info", str(path)]) == 0
    assert "margin arm/wrist_3_link - obstacle/target: 0.014 m" in capsys.readouterr().out
    # a cell without rules lists none
    assert cli_main(["matrix", "dual-ur5", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["pair_margins"] == []


def test_a_plan_to_the_grasp_needs_the_fingers_margin(target):
    """The grasp as a plan's goal: an invalid goal at the cell's margin (no search), planned,
    timed and approved with the request's finger-target margin, whose approval id covers it."""
    cell = cell_from_dict(_grasp_data([{**FINGERS, "margin": 0.01, "lowest": 0.0}], target_xyz=target))
    start = (np.array(Q) + np.array([0.4, -0.4, 0.3, 0.0, 0.0, 0.0])).tolist()
    refused, _ = handle(cell, "plan", {"start": start, "goal": Q, "seed": 5})
    assert refused["status"] == "rejected" and refused["reason"].startswith("goal state is invalid: collision")
    body = {"start": start, "goal": Q, "seed": 5, "margins": [{"pair": ["arm/finger_*", "obstacle/target"], "margin": 0.0}]}
    planned, _ = handle(cell, "plan", body)
    assert planned["status"] == "approved", planned["reason"]
    again, _ = handle(cell, "approve", {**planned, "margins": body["margins"]})
    assert again["status"] == "approved" and again["approval_id"] == planned["approval_id"]
    without, _ = handle(cell, "approve", planned)
    assert without["status"] == "rejected"  # the goal itself is below the cell's margin
