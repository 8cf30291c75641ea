"""The argument parser of every command, and the joining of negative option values."""

from __future__ import annotations

import argparse

from ..defaults import DEFAULT_LISTEN
from ..statetext import float_arg, int_arg
from .bench import cmd_bench
from .check import cmd_check
from .common import EXIT_STATUS_HELP, EXPLAIN_CLOSEST
from .demo import cmd_demo
from .importing import cmd_import_mesh, cmd_import_scene, cmd_import_urdf
from .info import cmd_info, cmd_matrix, cmd_robots
from .plan import cmd_approve, cmd_plan
from .render import cmd_render
from .schema import cmd_schema
from .serve import cmd_router, cmd_serve
from .view import cmd_view


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser that records, as its arguments are added (its own, its groups' and its
    subparsers' own), the option strings that take exactly one value: `value_options`, for
    `join_negative_values`. Only public argparse API: `add_argument` returns the Action."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.value_options: set[str] = set()

    def add_argument(self, *args, **kwargs):
        return self._record(super().add_argument(*args, **kwargs))

    def _record(self, action):
        if action.option_strings and action.nargs is None:
            self.value_options.update(action.option_strings)
        return action

    def add_argument_group(self, *args, **kwargs):
        return self._recording(super().add_argument_group(*args, **kwargs))

    def add_mutually_exclusive_group(self, **kwargs):
        return self._recording(super().add_mutually_exclusive_group(**kwargs))

    def _recording(self, group):
        add = group.add_argument
        group.add_argument = lambda *a, **k: self._record(add(*a, **k))
        return group


MARGINS_HELP = (
    'margins of named pairs for this request: JSON list [{"pair": [A, B], "margin": M}] (m; names '
    "or patterns), or a file holding it; lowered only as far as the cell's [[collision.margin]] lowest lets them"
)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="beatguard",
        description="Collision checks for robot cells.",
        epilog=EXIT_STATUS_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True)

    def cell_command(name: str, help_text: str, remote: bool = True) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text, epilog=EXIT_STATUS_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
        p.add_argument(
            "cell",
            help="built-in cell id (see `beatguard robots`) or path to a cell .toml (its id is its "
            "[cell] name); with --remote, the id of a cell the service serves",
        )
        p.add_argument("--json", action="store_true", help="machine-readable output")
        p.add_argument("--loads", help="replace the cell's loads: JSON list (or a file holding it)")
        p.add_argument("--deg", action="store_true", help="angles in degrees (revolute joints, load rpy)")
        if remote:
            p.add_argument(
                "--remote",
                nargs="?",
                const=DEFAULT_LISTEN,
                metavar="ENDPOINT",
                help=f"ask a beatguard service over zenoh instead (default {DEFAULT_LISTEN})",
            )
            p.add_argument("--zenoh-config", help="zenoh JSON5 config for --remote (TLS, credentials)")
            p.add_argument(
                "--send-cell",
                action="store_true",
                help="with --remote and a cell file: send the cell itself (the file and its robot files) "
                "to be checked against; without it the service's own cell is checked, and only if its "
                "digest is the file's (exit 5 otherwise)",
            )
        return p

    p = cell_command("check", "check states for collisions and joint limits")
    p.add_argument("--margins", help=MARGINS_HELP)
    p.add_argument("--q", help='joint values "v1,v2,..." (rad, or deg with --deg; prismatic in m)')
    p.add_argument("--q-file", help="file with one state per line (comma- or space-separated)")
    p.add_argument("--pose", help="a named pose of the cell file (`home` always exists)")
    p.add_argument(
        "--explain",
        action="store_true",
        help=f"pair distances: the pairs below the margin, then the {EXPLAIN_CLOSEST} closest clear ones "
        "(--json: every pair and every shape)",
    )
    p.add_argument("--all-pairs", action="store_true", help="with --explain (implied): every pair, in collision-matrix order")
    p.set_defaults(func=cmd_check, kernels=True)  # runs the kernels here

    p = cell_command("plan", "plan a collision-free path with OMPL, time it with ruckig, approve it at the beat")
    p.add_argument("--margins", help=MARGINS_HELP)
    p.add_argument(
        "--start", required=True, help="start state (rad, or deg with --deg; prismatic in m), or a pose name (home, ...)"
    )
    p.add_argument("--goal", required=True, help="goal state, or a pose name")
    p.add_argument("--planner", default="RRTConnect", help="OMPL planner (RRTConnect, RRTstar, PRM, BITstar, KPIECE1, ...)")
    p.add_argument("--time-limit", type=float_arg, default=1.0, help="planning time limit, s (default 1)")
    p.add_argument("--beat", type=float_arg, help="working-beat interval, s (default: the cell's)")
    p.add_argument("--speed-scale", type=float_arg, default=1.0, help="scale of the velocity limits, (0, 1]")
    p.add_argument(
        "--stop-at-waypoints",
        action="store_true",
        help="rest at every waypoint on straight lines (default: timed through them, certified as timed)",
    )
    p.add_argument("--seed", type=int_arg, help="random seed (reported; same seed, same path)")
    p.add_argument("--out", help="also write the JSON result to this file (approve accepts it back)")
    p.add_argument("--report", metavar="DIR", help="write clearance.png, joints.png, worst.png, report.html (viz extra)")
    p.set_defaults(func=cmd_plan, kernels=True)  # runs the kernels here

    p = cell_command("approve", "approve a waypoint path or a timed trajectory from a JSON file")
    p.add_argument("--margins", help=MARGINS_HELP)
    p.add_argument(
        "file",
        nargs="+",
        help='JSON {"path": [[...], ...]} or {"trajectory": {"t": [...], "q": [[...], ...]}}; '
        "several files: one result each, in order",
    )
    p.add_argument("--beat", type=float_arg, help="working-beat interval, s (default: the cell's)")
    p.add_argument("--speed-scale", type=float_arg, default=1.0, help="for a path: scale of the velocity limits, (0, 1]")
    p.add_argument(
        "--interpolation",
        choices=("linear", "cubic", "quintic"),
        help="for a trajectory: the motion between its samples as the controller runs it (default: the "
        'file\'s "interpolation", else linear; cubic needs qd / velocities, quintic qdd / accelerations)',
    )
    p.add_argument("--out", help="also write the JSON result to this file")
    p.add_argument("--report", metavar="DIR", help="write clearance.png, joints.png, worst.png, report.html (viz extra)")
    p.set_defaults(func=cmd_approve, kernels=True)  # runs the kernels here

    p = cell_command("render", "draw the cell at a state, the contact highlighted (viz extra)", remote=False)
    p.add_argument("--q", help="joint values (rad, or deg with --deg)")
    p.add_argument("--pose", help="a named pose of the cell file")
    p.add_argument("-o", "--output", required=True, help="picture file to write (PNG; .svg and .pdf too)")
    p.add_argument("--views", default="front,side,top,iso", help="comma-separated: front, side, top, iso")
    p.add_argument(
        "--mesh",
        action="append",
        default=[],
        metavar="[ROBOT/FRAME=]FILE",
        help="a mesh drawn faintly under the shapes, in a robot's frame or the world (repeatable)",
    )
    p.add_argument("--mesh-scale", type=float_arg, default=1.0, help="mesh units to m for --mesh (default 1)")
    covers = p.add_mutually_exclusive_group()
    covers.add_argument(
        "--meshes",
        action="store_true",
        help="draw every link's recorded covers (the meshes and primitives its shape was fitted to) faintly "
        "under it; a mesh file not found is an error (exit 2)",
    )
    covers.add_argument(
        "--available-meshes",
        action="store_true",
        help="as --meshes, but mesh files not found are left out (each named on stderr)",
    )
    p.set_defaults(func=cmd_render, kernels=True)  # runs the kernels here

    p = cell_command(
        "view",
        "the cell in 3D in a browser: joint sliders, poses, the verdict redrawn live (view extra); "
        "with --remote, the verdicts a service answers",
    )
    p.add_argument("--q", help="the state shown first: joint values (rad, or deg with --deg)")
    p.add_argument("--pose", help="the state shown first: a named pose of the cell file (default home)")
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int_arg, default=8080, help="port (default 8080; the next free one if taken)")
    p.add_argument("--plan", metavar="FILE", help="a plan's --out file: its motion played back, approved here")
    p.add_argument("--approve", metavar="FILE", help="a path or trajectory file (as `approve` takes): approved and played back")
    p.add_argument("--no-browser", action="store_true", help="do not open a browser")
    p.add_argument("--seconds", type=float_arg, help="serve this long, then exit 0 (default: until Ctrl-C)")
    p.set_defaults(func=cmd_view, kernels=True)  # runs the kernels here

    p = sub.add_parser("import", help="make robot files from URDFs and cell-file entries from meshes (import extra)")
    imports = p.add_subparsers(dest="what", required=True)
    p = imports.add_parser(
        "mesh",
        help="a covering box, capsule or sphere of a mesh, as an [[obstacles]] entry of a cell file",
        epilog=EXIT_STATUS_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("mesh", help="mesh file (STL, OBJ, PLY, ...), its vertices in the cell's world frame (times --scale)")
    p.add_argument(
        "--as",
        dest="shape",
        required=True,
        choices=["box", "capsule", "sphere", "cylinder", "hull"],
        help="the covering shape (hull: the convex hull, simplified outward to --max-vertices)",
    )
    p.add_argument(
        "--max-vertices", type=int_arg, default=None, help="with --as hull: at most this many vertices, 4..64 (default 32)"
    )
    p.add_argument("--name", help="obstacle name (default: the file name without its suffix)")
    p.add_argument("--scale", type=float_arg, default=1.0, help="mesh units to m (0.001 for a mesh in mm; default 1)")
    p.add_argument("--angle-unit", choices=["deg", "rad"], default="deg", help="the cell file's angle unit for rpy (default deg)")
    p.add_argument("-o", "--output", help="write the entry to this file (default: stdout)")
    p.set_defaults(func=cmd_import_mesh)
    p = imports.add_parser(
        "urdf",
        help="a robot file from a URDF (+ SRDF): joints, covering link shapes, collision matrix",
        epilog=EXIT_STATUS_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("urdf", help="the URDF file")
    p.add_argument("--srdf", help="an SRDF: its disable_collisions become [collision] allow")
    p.add_argument(
        "--package-dir", action="append", default=[], metavar="DIR", help="package://NAME/... is DIR/NAME/... (repeatable)"
    )
    p.add_argument(
        "--package",
        action="append",
        default=[],
        metavar="NAME=DIR",
        help="package://NAME/... is DIR/... (repeatable; for packages whose folder has another name)",
    )
    p.add_argument(
        "--shape",
        action="append",
        default=[],
        metavar="LINK=KIND",
        help="fit this link with one box, capsule, sphere or cylinder (default: up to --max-shapes of the smallest kinds)",
    )
    from beatguard.importer.union import DEFAULT_MAX_SHAPES  # numpy only: cheap, no import extra needed

    p.add_argument(
        "--max-shapes",
        default=str(DEFAULT_MAX_SHAPES),
        metavar="K",
        help=f"at most K covering shapes per link (default {DEFAULT_MAX_SHAPES}; 1: one capsule per link, a lone "
        "box or sphere kept)",
    )
    p.add_argument(
        "--flange",
        metavar="LINK",
        help="the link loads attach to (default: the SRDF's end_effector, else the link "
        "before the gripper's fingers, else the last moving joint's child)",
    )
    p.add_argument("--name", help="the robot's display name (default: the URDF's robot name)")
    p.add_argument("-o", "--output", required=True, help="the robot file to write (.toml)")
    p.set_defaults(func=cmd_import_urdf)
    p = imports.add_parser(
        "scene",
        help="a cell file of a base cell and a MoveIt planning scene's world objects as obstacles",
        epilog=EXIT_STATUS_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scene", help="moveit_msgs/PlanningScene (or PlanningSceneWorld, or a list of CollisionObjects), YAML or JSON")
    p.add_argument("--cell", required=True, help="the base cell: a built-in id or a cell file (robots, platform, margin, ...)")
    p.add_argument("-o", "--output", required=True, help="the cell file to write (.toml): the base cell, the scene's obstacles")
    p.add_argument("--name", help="the new cell's id (default: the output file's name without .toml)")
    p.add_argument(
        "--world-frame", default="world", metavar="FRAME", help="the scene frame that is the cell's world frame (default world)"
    )
    p.add_argument(
        "--max-vertices",
        type=int_arg,
        default=32,
        help="meshes and prisms: hulls of at most this many vertices, 4..64 (default 32)",
    )
    p.add_argument(
        "--package",
        action="append",
        default=[],
        metavar="NAME=DIR",
        help="a mesh `resource` package://NAME/... is DIR/... (repeatable)",
    )
    p.set_defaults(func=cmd_import_scene)

    p = sub.add_parser("serve", help="serve checks, plans and approvals over zenoh")
    p.add_argument(
        "--cell", action="append", dest="cells", metavar="NAME", help="a cell to serve (repeatable; default: every built-in cell)"
    )
    p.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"zenoh endpoint to listen on (repeatable; default {DEFAULT_LISTEN})",
    )
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT", help="zenoh router or peer to join (repeatable)")
    p.add_argument("--config", help="zenoh JSON5 config file used as the base (TLS, access control)")
    p.add_argument("--workers", type=int_arg, default=8, help="request worker threads (default 8)")
    p.add_argument("--instance", help="instance id (default: random)")
    p.set_defaults(func=cmd_serve)

    p = sub.add_parser("router", help="run a zenoh router (for joining services on several machines)")
    p.add_argument("--listen", action="append", metavar="ENDPOINT", help="default tcp/127.0.0.1:7448")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT")
    p.add_argument("--config", help="zenoh JSON5 config file used as the base")
    p.set_defaults(func=cmd_router)

    p = sub.add_parser("demo", help="check every built-in cell at each of its named poses")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_demo, kernels=True)  # runs the kernels here

    cell_command("info", "joints, limits, shapes, loads and settings of a cell").set_defaults(func=cmd_info)
    cell_command("matrix", "print the collision matrix of a cell", remote=False).set_defaults(func=cmd_matrix)

    p = sub.add_parser("robots", help="list built-in robots and cells")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_robots)

    p = sub.add_parser("schema", help="the JSON Schema of every operation's request and reply (docs/PROTOCOL.md)")
    p.add_argument("--compact", action="store_true", help="on one line")
    p.set_defaults(func=cmd_schema)

    p = sub.add_parser("bench", help="benchmarks")
    p.add_argument("what", choices=["detector", "plan", "loads", "service", "startup", "bound", "scenes"])
    p.add_argument("--json", action="store_true")
    p.add_argument("--cell", help="detector: the cell to measure (default dual-ur5); plan: only this cell (default all)")
    p.add_argument("--seconds", type=float_arg, default=1.0, help="detector: time budget per measured figure")
    p.add_argument(
        "--unions",
        action="store_true",
        help="detector: only one shape per link against the default union, imported UR5 and Panda",
    )
    p.add_argument("--time-limit", type=float_arg, default=2.0, help="plan, bound: planning time limit per problem, s")
    p.add_argument("--regenerate", action="store_true", help="plan: make a new problem suite first")
    p.add_argument("--untuned", type=int_arg, default=100, help="plan: problems per cell of the untuned suite (default 100)")
    p.add_argument("--untuned-seed", type=int_arg, default=1, help="plan: seed of the untuned suite (default 1)")
    p.add_argument(
        "--untuned-spread", type=float_arg, default=1.0, help="plan: untuned suite within this of home, rad (default 1)"
    )
    p.add_argument(
        "--retry-time-limit",
        type=float_arg,
        default=10.0,
        help="plan: each untuned failure is planned again with this limit, s (0: not; default 10)",
    )
    p.add_argument("--ompl-log", metavar="FILE", help="plan: also write OMPL benchmark logs, FILE.<cell>.<suite>")
    p.add_argument(
        "--detours",
        type=int_arg,
        default=0,
        help="plan: only the blending table: the untuned problems until N detours per cell (0: off)",
    )
    p.add_argument("--rounds", type=int_arg, default=10, help="startup: rounds of the three commands")
    p.add_argument("--served", action="store_true", help="loads: also through a `beatguard serve` on loopback (--port)")
    p.add_argument("--requests", type=int_arg, default=100_000, help="loads: requests with new loads for the memory figure")
    p.add_argument(
        "--port",
        type=int_arg,
        default=None,
        help="service: first of 3 loopback ports; loads --served: its server's (default: free ports "
        "the operating system hands out)",
    )
    p.add_argument(
        "--plan-load",
        action="store_true",
        help="service: only the plan load (20 RRTstar plans at once beside 50-state checks every 50 ms)",
    )
    scenes = p.add_argument_group("scenes: beatguard's robot model against the real meshes (docs/BENCHMARKS.md)")
    scenes.add_argument("--robots", default="ur5,panda", help="scenes: the robots, comma-separated (ur5, panda)")
    scenes.add_argument("--scenes", type=int_arg, default=4, help="scenes: scenes per robot (the families in turn)")
    scenes.add_argument("--states", type=int_arg, default=40, help="scenes: random states per scene (and as many near it)")
    scenes.add_argument("--plans", type=int_arg, default=4, help="scenes: plans per robot")
    scenes.add_argument("--seed", type=int_arg, default=1, help="scenes: the seed of scenes, states and plans")
    scenes.add_argument("--margin", type=float_arg, default=0.01, help="scenes: the cells' margin, m (also measured at 0)")
    scenes.add_argument("--mount", type=float_arg, default=0.0, help="scenes: robot base above the table top, m")
    scenes.add_argument("--table-top", type=float_arg, default=0.75, help="scenes: table top height, m")
    p.set_defaults(func=cmd_bench, kernels=True)  # runs the kernels here
    parser.value_options = {name: frozenset(p.value_options) for name, p in sub.choices.items()}
    return parser


def join_negative_values(argv: list[str], value_options: dict[str, frozenset[str]]) -> list[str]:
    """`--q -90,-60,...` as `--q=-90,-60,...`: argparse takes a value that starts with `-` and
    is not a plain negative number (`-90,-60`, `-1e-3`, `-inf`) for an option and stops with
    "expected one argument". Joined only after an option of the subcommand that takes one value,
    and only when the value looks numeric."""
    import re

    numeric = re.compile(r"-\s*(\d|\.\d|inf|nan)", re.IGNORECASE)
    out, command, k = [], None, 0
    while k < len(argv):
        token = argv[k]
        if token == "--":
            return out + argv[k:]
        if command is None and token in value_options:
            command = token
        elif command and token in value_options[command] and k + 1 < len(argv) and numeric.match(argv[k + 1]):
            out.append(f"{token}={argv[k + 1]}")
            k += 2
            continue
        out.append(token)
        k += 1
    return out
