"""`beatguard robots`, `info` and `matrix`: what the built-in robots and a cell hold."""

from __future__ import annotations

import json
import math

from beatguard import load_cell, load_robot
from beatguard.service.schema import matrix_json

from .common import EXIT_VALID, Backend, base_request, cell_with_loads


def cmd_robots(args, backend: Backend) -> int:
    from beatguard import robots as robot_files

    out = {"robots": [], "cells": []}
    for rid in robot_files.robot_ids():
        r = load_robot(rid)
        out["robots"].append(
            {
                "id": rid,
                "name": r.name,
                "maker": r.maker,
                "joints": r.n_joints,
                "convention": r.convention.label,
                "geometry": r.geometry.value,
            }
        )
    for cid in robot_files.cell_ids():
        c = load_cell(cid)
        out["cells"].append(
            {
                "id": cid,
                "description": c.description,
                "joints": c.n_joints,
                "robots": [f"{r.name}:{r.robot.id}" for r in c.robots],
                "loads": [f"{ld.robot}/{ld.name}" for ld in c.loads],
            }
        )
    if args.json:
        print(json.dumps(out))
        return EXIT_VALID
    print("robots:")
    for r in out["robots"]:
        print(f"  {r['id']:<10} {r['maker']} {r['name']}, {r['joints']} joints, {r['convention']} DH, {r['geometry']} geometry")
    print("cells:")
    for c in out["cells"]:
        loads = ", ".join(c["loads"]) or "no loads"
        print(f"  {c['id']:<15} {c['joints']} joints ({', '.join(c['robots'])}; {loads}): {c['description']}")
    return EXIT_VALID


def cmd_info(args, backend: Backend) -> int:
    info = backend.request(args.cell, "info", base_request(args))
    info.pop("request_id", None)
    if args.json:
        print(json.dumps(info))
        return EXIT_VALID
    print(f"{info['cell']}: {info['description']}")
    print(f"  margin {info['margin']} m, beat {info['beat']} s, {info['pairs']} pairs checked")
    for r in info["robots"]:
        print(f"  robot {r['name']}: {r['model']}, {r['joints']} joints, {r.get('geometry', 'unverified')} geometry")
    for j in info["joints"]:
        lo, hi = j["range"]
        if j["type"] == "revolute":
            lo, hi, unit = math.degrees(lo), math.degrees(hi), "deg"
        else:
            unit = "m"
        print(f"  {j['name']:<10} {j['type']:<9} [{lo:.6g}, {hi:.6g}] {unit}")
    for shape in info["shapes"]:
        if "radius" in shape:
            size = f"radius {shape['radius']:.6g} m"
        elif "vertices" in shape:
            size = f"{shape['vertices']} vertices"
        elif "half_extents" in shape:
            size = "size " + " x ".join(f"{2 * h:.6g}" for h in shape["half_extents"]) + " m"
        else:
            size = ""
        name = shape["name"] + (f" [{shape['part']}]" if "part" in shape else "")
        print(f"  shape {name:<18} {shape['kind']:<8} {shape['role']:<9} {size}".rstrip())
    for pair in info.get("pair_margins", []):
        lowest = f" (a request may lower it to {pair['lowest']:.6g} m)" if "lowest" in pair else ""
        print(f"  margin {pair['a']} - {pair['b']}: {pair['margin']:.6g} m{lowest}")
    for pair in info.get("static_pairs", []):
        d = "null" if pair["distance"] is None else f"{pair['distance']:.6g} m"
        print(f"  static {pair['a']} - {pair['b']}: {d} (not checked: nothing moves them)")
    revolute = [j["type"] == "revolute" for j in info["joints"]]
    units = "deg" if all(revolute) else ("m" if not any(revolute) else "deg for revolute joints, m for prismatic")
    print(f"  poses ({units}):")
    for name, values in info.get("poses", {}).items():  # a service before poses were in info has none
        shown = ", ".join(f"{math.degrees(v) if rev else v:.6g}" for v, rev in zip(values, revolute))
        print(f"    {name:<20} {shown}")
    return EXIT_VALID


def cmd_matrix(args, backend: Backend) -> int:
    cell = cell_with_loads(args)
    data = matrix_json(cell)
    if args.json:
        print(json.dumps(data))
        return EXIT_VALID
    names = data["shapes"]
    checked = {frozenset(p) for p in data["pairs"]}
    own = {frozenset((p["a"], p["b"])): p for p in data["pair_margins"]}
    width = max(len(n) for n in names)
    legend = "'x' = checked" + (", 'm' = checked at a margin of its own (below)" if own else "")
    print(f"{cell.id}: {len(checked)} pairs checked of {len(names) * (len(names) - 1) // 2} ({legend})")
    print(" " * (width + 1) + "".join(f"{k % 100:>3}" for k in range(len(names))))

    def mark(i, k, key):
        if key in own:
            return "  m"
        return "  x" if key in checked else ("  ." if i != k else "  -")

    for i, a in enumerate(names):
        row = "".join(mark(i, k, frozenset((a, b))) for k, b in enumerate(names))
        print(f"{a:<{width}} {row}   {i}")
    if own:
        print(f"margins of their own (the cell's: {cell.margin:g} m):")
        for pair in own.values():
            lowest = f" (a request may lower it to {pair['lowest']:.6g} m)" if "lowest" in pair else ""
            print(f"  {pair['a']} - {pair['b']}: {pair['margin']:.6g} m{lowest}")
    static = data["static_pairs"]
    if static:
        print(f"static pairs, not checked (nothing moves them relative to each other): {len(static)}")
        for pair in static:
            d = "null" if pair["distance"] is None else f"{pair['distance']:.6g} m"
            print(f"  {pair['a']} - {pair['b']}: {d}")
    return EXIT_VALID
