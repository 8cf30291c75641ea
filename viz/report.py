"""A verdict report for a timed trajectory: clearance.png, joints.png, worst.png, report.html.

- clearance.png: the minimum clearance (m) at every beat sample over time, the margin line,
  the samples, the worst moment marked (and the violation, for a rejection).
- joints.png: joint positions and velocities over time, each axis scaled to the motion's own
  range, with the limits that are near it.
- worst.png: the cell at the worst moment (the violation, or the smallest clearance).
- report.html: the three pictures and the verdict summary, in one page.
"""

from __future__ import annotations

import html
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from beatguard import Cell, CheckMode, check_batch
from beatguard.service.schema import violation_text

from .render import HIT, render_pose


def _state_at(t: np.ndarray, q: np.ndarray, tt: float) -> np.ndarray:
    return np.array([np.interp(tt, t, q[:, j]) for j in range(q.shape[1])])


def write_report(cell: Cell, data: dict, out_dir: str | Path) -> dict:
    """Write the report of one plan/approve JSON result (`beatguard.service.schema` objects) into
    `out_dir`; returns {name: path}. Results without a trajectory get report.html only (and
    worst.png of the offending start/goal state when that is known)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    traj = data.get("trajectory")
    violation = data.get("violation") or {}
    if traj:
        t = np.asarray(traj["t"])
        q = np.asarray(traj["q"])
        qd = np.asarray(traj["qd"])
        clearance = check_batch(cell, q, mode=CheckMode.MINIMUM).distance
        k_worst = int(np.argmin(clearance))
        t_worst = float(t[k_worst])
        if violation.get("t") is not None:
            t_worst = float(violation["t"])
        files["clearance"] = _clearance_png(cell, t, clearance, k_worst, violation, out / "clearance.png")
        files["joints"] = _joints_png(cell, t, q, qd, violation, out / "joints.png")
        q_worst = _state_at(t, q, t_worst)
        files["worst"] = str(render_pose(cell, q_worst, out / "worst.png", title=f"{cell.id} at t = {t_worst:.3f} s").path)
    files["report"] = _html(cell, data, files, out / "report.html")
    return files


def _clearance_png(cell, t, clearance, k_worst, violation, path) -> str:
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(t, clearance * 1000, color="#1f77b4", linewidth=1.2, label="minimum clearance")
    ax.plot(t, clearance * 1000, ".", color="#1f77b4", markersize=2, label=f"beat samples ({len(t)})")
    ax.axhline(cell.margin * 1000, color=HIT, linestyle="--", linewidth=1, label=f"margin {cell.margin * 1000:.0f} mm")
    ax.plot(
        [t[k_worst]],
        [clearance[k_worst] * 1000],
        "v",
        color="black",
        markersize=9,
        label=f"worst: {clearance[k_worst] * 1000:.1f} mm at {t[k_worst]:.3f} s",
    )
    if violation.get("t") is not None:
        ax.axvline(violation["t"], color=HIT, linewidth=2, label=f"{violation['kind']} at {violation['t']:.3f} s")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("clearance (mm)")
    ax.set_title(f"{cell.id}: minimum clearance along the trajectory")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


NEAR = 0.15  # a limit within this fraction of the motion's span beyond it is drawn (and the axis reaches it)
PAD = 0.05  # the axis beyond the motion (and the limits drawn), as a fraction of its span


def _motion_axis(ax, values: np.ndarray, limits, colours, minimum_span: float) -> None:
    """Scale `ax`'s y axis to the motion's own range (`values` (N, J)) with a small pad, and draw the
    limits (`limits`: per joint (lower, upper)) only where they are near that range: limits
    far off (a UR5's +-2 pi beside a motion of 1 rad) would flatten the motion to a line."""
    lo, hi = float(values.min()), float(values.max())
    span = max(hi - lo, minimum_span)
    shown = [lo, hi]
    for j, pair in enumerate(limits):
        for limit in pair:
            if lo - NEAR * span <= limit <= hi + NEAR * span:
                ax.axhline(limit, color=colours[j], linestyle=":", linewidth=0.9)
                shown.append(limit)
    lo, hi = min(shown), max(shown)
    pad = PAD * max(hi - lo, minimum_span)
    ax.set_ylim(lo - pad, hi + pad)


def _joints_png(cell, t, q, qd, violation, path) -> str:
    joints = cell.joints
    fig, (ax_q, ax_v) = plt.subplots(2, 1, figsize=(11, 7), sharex=True)
    colours = plt.cm.tab20(np.linspace(0, 1, max(len(joints), 2)))
    for j, name in enumerate(cell.joint_names):
        ax_q.plot(t, q[:, j], color=colours[j], linewidth=1, label=name)
        ax_v.plot(t, qd[:, j], color=colours[j], linewidth=1)
    moved = q.max(axis=0) - q.min(axis=0) > 1e-9  # range lines only for the joints that move
    _motion_axis(ax_q, q, [(jt.lower, jt.upper) if m else () for jt, m in zip(joints, moved)], colours, 0.05)
    _motion_axis(ax_v, qd, [(-jt.max_velocity, jt.max_velocity) for jt in joints], colours, 0.05)
    if violation.get("t") is not None:
        for ax in (ax_q, ax_v):
            ax.axvline(violation["t"], color=HIT, linewidth=2)
    ax_q.set_ylabel("position (rad or m)")
    ax_v.set_ylabel("velocity (rad/s or m/s)")
    ax_v.set_xlabel("t (s)")
    ax_q.set_title(f"{cell.id}: joints (dotted: limits, drawn where near the motion)")
    ax_q.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)  # beside, not over, the curves
    for ax in (ax_q, ax_v):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


def _html(cell: Cell, data: dict, files: dict, path: Path) -> str:
    status = data.get("status", "?")
    colour = {"approved": "#2ca02c"}.get(status, HIT)
    traj = data.get("trajectory") or {}
    at = data.get("min_distance_at")
    violation = data.get("violation")
    rows = [
        ("status", status),
        ("reason", data.get("reason")),
        ("planner", data.get("planner")),
        ("seed", data.get("seed")),
        ("min distance", _metres(data.get("min_distance"))),
        ("at", f"t = {at['t']:.4f} s: {at['a']} - {at['b']}" if at else None),
        ("certified", data.get("certified")),
        ("approval_id", data.get("approval_id")),
        ("violation", violation_text(violation) if violation else None),
        ("duration", f"{traj['duration']:.3f} s" if traj.get("duration") is not None else None),
        ("samples", f"{len(traj['t'])} at a beat of {traj['beat']} s" if traj.get("t") else None),
        ("timing", ", ".join(f"{k} {v:.1f} ms" for k, v in (data.get("timing_ms") or {}).items()) or None),
    ]
    table = "\n".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in rows if v is not None)
    images = "\n".join(f'<h2>{name}</h2><img src="{Path(p).name}" alt="{name}">' for name, p in files.items())
    path.write_text(f"""<!doctype html>
<html><head><meta charset="utf-8"><title>beatguard: {html.escape(cell.id)} {html.escape(status)}</title>
<style>body{{font-family:sans-serif;max-width:1200px;margin:2em auto}} img{{max-width:100%}}
th{{text-align:left;padding-right:1em}} .status{{color:{colour}}}</style></head>
<body><h1>{html.escape(cell.id)}: <span class="status">{html.escape(status.upper())}</span></h1>
<table>{table}</table>
{images}
</body></html>
""")
    return str(path)


def _metres(x) -> str | None:
    return None if x is None else f"{x:.4f} m"
