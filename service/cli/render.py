"""`beatguard render`: a picture of the cell at a state (viz extra)."""

from __future__ import annotations

import math
import sys

from beatguard import BadInput

from .. import outcome
from ..statetext import parse_state_text
from .common import EXIT_INVALID, EXIT_VALID, Backend, cell_with_loads, check_output, importer_module, viz_module


def _mesh_overlays(args, cell, viz) -> tuple:
    """--mesh [ROBOT/FRAME=]FILE (repeatable): meshes drawn faintly under the shapes, in that
    frame of a robot instance (a frame of its robot file: an index, or a name of a URDF-form
    robot) or in the world, times --mesh-scale."""
    if not args.mesh:
        return ()
    if not (math.isfinite(args.mesh_scale) and args.mesh_scale > 0.0):
        raise BadInput(f"--mesh-scale: expected a positive number, got {args.mesh_scale}", field="mesh-scale")
    mesh = importer_module("mesh")
    out = []
    for spec in args.mesh:
        where, _, file = spec.rpartition("=")
        robot, frame, fold = None, 0, None
        if where:
            robot, slash, frame_text = where.partition("/")
            if not slash or not robot or not frame_text:
                raise BadInput(f"--mesh: {spec!r}: expected FILE or ROBOT/FRAME=FILE", field="mesh")
            try:
                cell.frame_index(robot, 0)  # the instance exists
                if frame_text.isdigit():
                    frame = int(frame_text)
                    cell.frame_index(robot, frame)
                else:  # a named frame: its moving frame, and its pose there
                    frame, fold = next(r.robot for r in cell.robots if r.name == robot).frame(frame_text)
            except BadInput as exc:
                raise BadInput(f"--mesh: {spec!r}: {exc}", field="mesh") from None
        vertices, faces = mesh.load_mesh(file, args.mesh_scale, label=f"--mesh: {file}")
        if fold is not None:
            m = fold.matrix()
            vertices = vertices @ m[:3, :3].T + m[:3, 3]
        out.append(viz.MeshOverlay(robot, frame, vertices, faces))
    return tuple(out)


def _cover_overlays(args, cell, viz) -> tuple:
    """--meshes / --available-meshes: every link's recorded covers (what its shape was fitted to)
    drawn faintly under it; a missing mesh file is an error, or with --available-meshes a note."""
    if not (args.meshes or args.available_meshes):
        return ()
    overlays, notes = viz.cover_overlays(cell, skip_missing=args.available_meshes)
    for note in notes:
        print(f"beatguard: {note}", file=sys.stderr)
    if not overlays and not notes:
        print(
            f"beatguard: no link of cell {cell.id!r} records covers (robot files written by `beatguard import urdf` "
            "do): no meshes drawn",
            file=sys.stderr,
        )
    return overlays


def cmd_render(args, backend: Backend) -> int:
    viz = viz_module()
    cell = cell_with_loads(args)
    check_output(args.output, "--output")
    if (args.q is None) == (args.pose is None):
        raise BadInput("give exactly one of --q or --pose", field="q")
    if args.pose is not None:
        q = cell.pose(args.pose)
    else:
        from beatguard.service.requests import joint_vector

        q = joint_vector(cell, parse_state_text(args.q, "--q"), "--q", "deg" if args.deg else "rad")
    views = tuple(v.strip() for v in args.views.split(",") if v.strip())
    meshes = _mesh_overlays(args, cell, viz) + _cover_overlays(args, cell, viz)
    try:
        info = viz.render_pose(cell, q, args.output, views=views, meshes=meshes)
    except OSError as exc:
        raise BadInput(f"--output: cannot write {args.output}: {exc.strerror}", field="output") from None
    outcome.note(info.valid)
    print(f"{info.path}: " + ("; ".join(f"{a} - {b} {d * 1000:.1f} mm" for a, b, d in info.highlighted) or "no pairs"))
    return EXIT_VALID if info.valid else EXIT_INVALID  # a joint outside its range is invalid too
