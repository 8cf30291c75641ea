"""`beatguard import mesh` and `beatguard import urdf` (import extra)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from beatguard import BadInput, load_cell, load_robot

from .common import EXIT_VALID, Backend, check_output, importer_module


def cmd_import_mesh(args, backend: Backend) -> int:
    mesh = importer_module("mesh")
    check_output(args.output, "--output")
    if not (math.isfinite(args.scale) and args.scale > 0.0):
        raise BadInput(f"--scale: expected a positive number, got {args.scale}", field="scale")
    from beatguard.loading import NAME_RULE, name_problem

    name = args.name if args.name is not None else Path(args.mesh).stem
    if name_problem(name):
        given = "" if args.name is not None else " (no --name given: the file name)"
        raise BadInput(f"--name: {name!r}{given} is not an obstacle name ({NAME_RULE})", field="name")
    if args.shape != "hull" and args.max_vertices is not None:
        raise BadInput("--max-vertices: only with --as hull", field="max-vertices")
    limit = 32 if args.max_vertices is None else args.max_vertices
    if args.shape == "hull" and not 4 <= limit <= 64:
        raise BadInput(f"--max-vertices: expected 4..64, got {limit}", field="max-vertices")
    vertices = mesh.load_vertices(args.mesh, args.scale)
    digest = mesh.sha256_of(args.mesh)
    if args.shape == "hull":
        text = mesh.hull_entry(vertices, limit, name=name, source=Path(args.mesh).name, digest=digest, scale=args.scale)
        summary = f"hull {name!r}"
    else:
        fit = mesh.fit_vertices(vertices, args.shape)
        text = mesh.obstacle_entry(fit, name=name, source=Path(args.mesh).name, digest=digest, scale=args.scale,
                                   angle_unit=args.angle_unit)  # fmt: skip
        summary = f"{fit.kind} {name!r}, volume {fit.volume_ratio:.3f} x the convex hull's"
    if args.output is None:
        print(text, end="")
        return EXIT_VALID
    try:
        Path(args.output).write_text(text)
    except OSError as exc:
        raise BadInput(f"--output: cannot write {args.output}: {exc.strerror}", field="output") from None
    print(f"{args.output}: {summary}", file=sys.stderr)
    return EXIT_VALID


def cmd_import_urdf(args, backend: Backend) -> int:
    urdf = importer_module("urdf")
    check_output(args.output, "--output")
    packages = {}
    for spec in args.package:
        name, sep, folder = spec.partition("=")
        if not sep or not name or not folder:
            raise BadInput(f"--package: {spec!r}: expected NAME=DIR", field="package")
        packages[name] = folder
    shapes = {}
    for spec in args.shape:
        link, sep, kind = spec.partition("=")
        if not sep or kind not in ("capsule", "box", "sphere", "cylinder"):
            raise BadInput(f"--shape: {spec!r}: expected LINK=capsule|box|sphere|cylinder", field="shape")
        shapes[link] = kind
    text = args.max_shapes.strip()
    if not (text.isascii() and text.isdigit() and int(text) >= 1):
        raise BadInput(f"--max-shapes: expected a whole number >= 1, got {args.max_shapes!r}", field="max_shapes")
    imported = urdf.import_urdf(args.urdf, srdf=args.srdf, package_dirs=args.package_dir, packages=packages, shapes=shapes,
                                flange=args.flange, name=args.name, output=args.output, max_shapes=int(text), workers=None,
                                on_warning=lambda m: print(f"{args.urdf}: warning: {m}", file=sys.stderr))  # fmt: skip
    output = Path(args.output)
    partial = output.with_name(output.name + ".partial")
    try:
        partial.write_text(imported.text)
        try:
            load_robot(partial)  # the file loads, or nothing is written
        except BadInput as exc:
            raise BadInput(f"the robot file made from {args.urdf} does not load: {exc}", field="urdf") from None
        partial.replace(output)
    except OSError as exc:
        raise BadInput(f"--output: cannot write {args.output}: {exc.strerror}", field="output") from None
    finally:
        partial.unlink(missing_ok=True)
    print(imported.table())
    print(f"{args.output}: {imported.n_shapes} shapes on {len(imported.fits)} links (at most {imported.max_shapes} per link), "
          f"root {imported.root!r}, flange {imported.flange!r} ({imported.flange_reason})", file=sys.stderr)  # fmt: skip
    touching = _self_collisions_at_home(output)
    if touching:
        print(f"{args.output}: note: at its home pose the robot collides with itself: {'; '.join(touching)}. Links that "
              "touch by construction are left out by the robot's MoveIt SRDF (--srdf, its disable_collisions) or by "
              "[collision] allow in the robot file", file=sys.stderr)  # fmt: skip
    return EXIT_VALID


def _self_collisions_at_home(robot_file: Path) -> list[str]:
    """The pairs of a robot file's links closer than the margin at its home pose, the robot alone
    (no platform, no loads), as "a - b (distance m)"."""
    import tempfile

    from beatguard import check

    with tempfile.TemporaryDirectory() as folder:
        cell_file = Path(folder) / "alone.toml"
        cell_file.write_text('[cell]\nname = "alone"\n[platform]\nenabled = false\n[[robots]]\nname = "robot"\n'
                             f"model = {json.dumps(str(robot_file.resolve()))}\n")  # fmt: skip
        cell = load_cell(cell_file)
        verdict = check(cell, cell.home)
    return [f"{p.a.split('/', 1)[1]} - {p.b.split('/', 1)[1]} ({p.distance:.4f} m)" for p in verdict.collisions]
