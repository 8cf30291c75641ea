"""The public JSON of the detector (documented in docs/OUTPUT.md); shared by the CLI and the service.

Non-finite numbers become null so the output is always valid JSON.
"""

from __future__ import annotations

import math

import numpy as np
from beatguard import (
    Cell,
    CheckStatus,
    JointLimitViolation,
    JointType,
    PairResult,
    Relation,
    ShapeKind,
    Verdict,
    WorldShape,
    cell_digest,
)
from beatguard._core.layout import BOX_HALF_EXTENTS, HULL_COUNT, ROUND_RADIUS
from beatguard.margins import margin_table, pair_margins


def _num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _pair(p) -> dict:
    d = p.as_dict()
    d["distance"] = _num(d["distance"])
    return d


def verdict_json(cell: Cell, verdict: Verdict, shapes: list[WorldShape] | None = None) -> dict:
    """The `beatguard check --json` object of one state."""
    out = {
        "cell": cell.id,
        "valid": verdict.valid,
        "status": verdict.status.label,
        "min_distance": _num(verdict.min_distance),
        "margin": verdict.margin,
        "closest": _pair(verdict.closest) if verdict.closest else None,
        "collisions": [_pair(p) for p in verdict.collisions],
        "joint_limit_violations": [v.as_dict() for v in verdict.joint_limit_violations],
        "pairs_checked": verdict.pairs_checked,
        "elapsed_us": round(verdict.elapsed_us, 3),
    }
    if shapes is not None:
        out["shapes"] = [s.as_dict() for s in shapes]
    if verdict.pairs is not None:
        out["pairs"] = [_pair(p) for p in verdict.pairs]
    return out


def _pair_of(d: dict) -> PairResult:
    distance = math.nan if d["distance"] is None else float(d["distance"])
    return PairResult(
        d["a"],
        d["b"],
        distance,
        Relation[d["relation"].upper()],
        d.get("a_shape", -1),
        d.get("b_shape", -1),
        float(d.get("margin", math.nan)),
    )


def verdict_from_json(data: dict) -> Verdict:
    """The `Verdict` a `verdict_json` object (a check reply's, one state) stands for: its
    status, pairs and violations (a null distance reads as NaN; `pairs` when it has them)."""
    minimum = math.nan if data["min_distance"] is None else float(data["min_distance"])
    violations = tuple(
        JointLimitViolation(v["joint"], float(v["value"]), float(v["range"][0]), float(v["range"][1]))
        for v in data["joint_limit_violations"]
    )
    return Verdict(
        status=CheckStatus[data["status"].upper()],
        min_distance=minimum,
        margin=float(data["margin"]),
        closest=_pair_of(data["closest"]) if data["closest"] else None,
        collisions=tuple(_pair_of(p) for p in data["collisions"]),
        joint_limit_violations=violations,
        pairs_checked=int(data["pairs_checked"]),
        elapsed_us=float(data["elapsed_us"]),
        pairs=tuple(_pair_of(p) for p in data["pairs"]) if "pairs" in data else None,
    )


def shape_description(cell: Cell) -> list[dict]:
    """Static description of every shape (what it is and where it is attached)."""
    out = []
    arrays = cell.arrays
    for s, (name, kind, role, part) in enumerate(zip(cell.shape_names, cell.shape_kinds, cell.shape_roles, cell.shape_parts)):
        row = arrays.shape_f[s]
        item = {"name": name, "kind": kind.label, "role": role.name.lower()}
        if part >= 0:
            item["part"] = part
        if kind in (ShapeKind.CAPSULE, ShapeKind.SPHERE, ShapeKind.CYLINDER):
            item["radius"] = float(row[ROUND_RADIUS])
        elif kind == ShapeKind.BOX:
            item["half_extents"] = [float(v) for v in row[BOX_HALF_EXTENTS : BOX_HALF_EXTENTS + 3]]
        elif kind == ShapeKind.HULL:
            item["vertices"] = int(row[HULL_COUNT])
        out.append(item)
    return out


def link_pairs(cell: Cell) -> list[list[str]]:
    """The collision matrix by name: each checked pair of links, loads, obstacles or the
    platform once (a link of several shapes is checked shape by shape)."""
    return [list(p) for p in dict.fromkeys(cell.pair_names)]


def pair_margins_json(cell: Cell) -> list[dict]:
    """The link pairs with a margin of their own (`[[collision.margin]]`, padding): `a`, `b`,
    `margin` (m, with padding), and `lowest` (m) where a request may lower it that far."""
    pm = pair_margins(cell)
    if not pm.ruled and not (~np.isnan(pm.lowest)).any():
        return []
    table = margin_table(cell)
    out = {}
    for p, (a, b) in enumerate(cell.pair_names):
        own, lowest = float(table[0] + table[1 + p]), pm.lowest[p]
        if (a, b) in out or (own == cell.margin and np.isnan(lowest)):
            continue
        entry = {"a": a, "b": b, "margin": own}
        if not np.isnan(lowest):
            entry["lowest"] = float(lowest + pm.pad[p])
        out[(a, b)] = entry
    return list(out.values())


def static_pairs_json(cell: Cell) -> list[dict]:
    """The pairs left out of the matrix because nothing moves them relative to each other."""
    return [{"a": a, "b": b, "distance": _num(d)} for a, b, d in cell.static_pairs]


def cell_info_json(cell: Cell) -> dict:
    """The `beatguard info --json` object: joints in state-vector order, shapes, loads, settings."""
    joints = []
    for name, j in zip(cell.joint_names, cell.joints):
        joints.append(
            {
                "name": name,
                "type": j.type.label,
                "range": [j.lower, j.upper],
                "max_velocity": j.max_velocity,
                "max_acceleration": j.max_acceleration,
                "max_jerk": j.max_jerk,
                "home": j.home,
                "unit": "rad" if j.type == JointType.REVOLUTE else "m",
            }
        )
    return {
        "cell": cell.id,
        "name": cell.name,
        "description": cell.description,
        "robots": [
            {"name": r.name, "model": r.robot.id, "joints": r.robot.n_joints, "geometry": r.robot.geometry.value}
            for r in cell.robots
        ],
        "n_joints": cell.n_joints,
        "joints": joints,
        "shapes": shape_description(cell),
        "loads": [load.as_dict("rad") for load in cell.loads],
        "platform": None if cell.platform is None else {"point": list(cell.platform.xyz), "normal": list(cell.platform.normal)},
        "margin": cell.margin,
        "beat": cell.beat,
        "pairs": len(cell.arrays.pairs),
        "checked_pairs": link_pairs(cell),
        "pair_margins": pair_margins_json(cell),
        "static_pairs": static_pairs_json(cell),
        "poses": {"home": [float(v) for v in cell.home], **{name: [float(v) for v in q] for name, q in cell.poses}},
        "digest": cell_digest(cell),
    }


def matrix_json(cell: Cell) -> dict:
    """The collision matrix: shape names, the checked pairs and the static pairs left out."""
    return {
        "cell": cell.id,
        "shapes": list(dict.fromkeys(cell.shape_names)),
        "pairs": link_pairs(cell),
        "pair_margins": pair_margins_json(cell),
        "static_pairs": static_pairs_json(cell),
    }


def _floats(a) -> list:
    return [[float(v) for v in row] for row in a] if getattr(a, "ndim", 1) == 2 else [float(v) for v in a]


def approval_json(
    approval,
    *,
    planner: str | None = None,
    seed: int | None = None,
    timing_ms: dict | None = None,
    path=None,
    status: str | None = None,
    reason: str | None = None,
    violation: dict | None = None,
    checks: int | None = None,
) -> dict:
    """The `beatguard plan --json` / `beatguard approve --json` object (docs/OUTPUT.md)."""
    out = {
        "status": status or approval.status.value,
        "reason": reason if reason is not None else approval.reason,
        "planner": planner,
        "seed": seed,
        "timing_ms": {k: round(v, 3) for k, v in (timing_ms or {}).items()},
        "path": None if path is None else _floats(path),
        "trajectory": None,
        "min_distance": None,
        "min_distance_at": None,
        "certified": False,
        "approval_id": None,
    }
    if approval is not None:
        out["trajectory"] = {
            "beat": approval.beat,
            "duration": approval.duration,
            "t": _floats(approval.t),
            "q": _floats(approval.q),
            "qd": _floats(approval.qd),
            "qdd": None if approval.qdd is None else _floats(approval.qdd),
            "interpolation": approval.interpolation,
        }
        out["min_distance"] = _num(approval.min_distance)
        out["min_distance_at"] = approval.min_distance_at
        out["certified"] = approval.certified
        out["approval_id"] = approval.approval_id
        out["configurations_checked"] = approval.configurations_checked
        if violation is None and approval.violation is not None:
            violation = approval.violation.as_dict()
    if checks is not None:
        out["checks"] = checks
    if violation is not None:
        out["violation"] = violation
    return out


def _number(x, spec: str = ".4g") -> str:
    return "n/a" if not isinstance(x, (int, float)) or not math.isfinite(x) else format(x, spec)


def violation_text(v: dict) -> str:
    """One line for the `violation` object of a plan or approve reply, e.g.
    `collision at t = 0.2506 s (sample 62): right/L3 - right/box, distance -0.0123 m`."""
    kind = str(v.get("kind", "violation")).replace("_", " ")
    if v.get("at") is not None:
        when = f" at the {v['at']} state"
    elif isinstance(v.get("t"), (int, float)):
        sample = f"sample {v['sample']}" if v.get("sample") is not None else "between samples"
        when = f" at t = {v['t']:.4f} s ({sample})"
    else:
        when = ""
    if v.get("a") is not None:
        what = f"{v['a']} - {v.get('b')}"
        if v.get("distance") is not None:
            what += f", distance {_number(v['distance'], '.4f')} m"
    elif v.get("joint") is not None:
        limit = v.get("limit")
        if isinstance(limit, (list, tuple)) and len(limit) == 2:
            bound = f"outside [{_number(limit[0])}, {_number(limit[1])}]"
        elif v.get("kind") == "joint_limit":
            bound = f"beyond its limit {_number(limit)}"
        else:
            bound = f"exceeds the limit {_number(limit)}"
        unit = {"velocity_limit": "/s", "acceleration_limit": "/s²"}.get(v.get("kind"), "")
        what = f"{v['joint']} = {_number(v.get('value'))} {bound} (rad{unit} or m{unit})"
    else:
        what = ""
    return f"{kind}{when}" + (f": {what}" if what else "")


def plan_json(result) -> dict:
    """JSON of a `planning.PlanResult`."""
    return approval_json(
        result.approval,
        planner=result.planner,
        seed=result.seed,
        timing_ms=result.timing_ms,
        path=result.path,
        status=result.status.value,
        reason=result.reason,
        violation=result.violation,
        checks=result.checks,
    )
