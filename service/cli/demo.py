"""`beatguard demo`: every built-in cell at each of its named poses, the paper's pair beside the verdict."""

from __future__ import annotations

import json

from beatguard import load_cell

from .. import outcome
from .common import EXIT_INVALID, EXIT_VALID, Backend, fmt_m

# The pair each of the paper's Tables 2 and 3 reports as colliding, in each built-in cell's shape
# names (docs/ROBOTS.md). Table 2 is self-collision: the paper checks it without the loads.
PAPER_PAIRS = {
    "paper-table2": {
        "sr5a": ("arm/L3", "arm/L7"),
        "sr10c": ("arm/L1", "arm/L6"),
        "dual-ur5": ("left/wrist_3_link", "right/wrist_3_link"),  # the paper's L6 (the flange link)
        "dual-ur5-paper": ("left/L6", "right/L6"),
        "zu3-g10": ("zu3/L6", "g10/L4"),
        "zu3-g10-paper": ("zu3/L7", "g10/L4"),  # the paper's Zu3 "L6" (P6-P7) is L7 there
    },
    "paper-table3": {
        "sr5a": ("arm/L5", "arm/load"),
        "sr10c": ("arm/L2", "arm/load"),  # the paper's "L1" (P1-P2)
        "dual-ur5": ("right/forearm_link", "left/ball"),  # the paper's L3
        "dual-ur5-paper": ("right/L3", "left/ball"),
        "zu3-g10": ("zu3/load", "g10/ball"),
        "zu3-g10-paper": ("zu3/ball", "g10/load"),
    },
}


WITHOUT_LOADS = ("paper-table2",)


def cmd_demo(args, backend: Backend) -> int:
    """Every built-in cell at `home` and at each named pose (the paper's colliding poses), with
    the pair the paper reports beside the verdict."""
    from beatguard import robots as robot_files

    for cell_id in robot_files.cell_ids():
        cell = load_cell(cell_id)
        for name in ["home"] + [n for n, _ in cell.poses]:
            body = {"pose": name, **({"loads": []} if name in WITHOUT_LOADS else {})}
            data = backend.request(cell_id, "check", {**body, "explain": True})
            paper = PAPER_PAIRS.get(name, {}).get(cell_id)
            found = paper is not None and any({c["a"], c["b"]} == set(paper) for c in data["collisions"])
            if args.json:
                extra = {"loads": "none" if "loads" in body else "cell"}
                if paper is not None:
                    extra |= {"paper_pair": list(paper), "paper_pair_found": found}
                print(json.dumps({"pose": name, **extra, **data}))
                continue
            closest = data["closest"]
            pair = f"{closest['a']} - {closest['b']} ({closest['relation']})" if closest else "no pairs"
            loads = " (no loads)" if "loads" in body else ""
            print(
                f"{cell_id:<14} {name + loads:<24} {data['status'].upper():<12} "
                f"min {fmt_m(data['min_distance']):>10}  {pair}, {len(data['collisions'])} pair(s) below "
                f"{data['margin']} m, {data['elapsed_us']:.0f} us"
            )
            if paper is not None:
                verdict = "among the pairs found" if found else "NOT among the pairs found"
                print(f"{'':<14} {'':<24} paper: {paper[0]} - {paper[1]}: {verdict}")
    return EXIT_INVALID if outcome.any_invalid() else EXIT_VALID  # the paper's poses collide: 1
