"""`beatguard import mesh`, `beatguard import urdf` and `beatguard import scene` (import extra)."""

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
        text = mesh.obstacle_entry(
            fit, name=name, source=Path(args.mesh).name, digest=digest, scale=args.scale, angle_unit=args.angle_unit
        )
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
    packages = _packages(args.package)
    shapes = {}
    for spec in args.shape:
        link, sep, kind = spec.partition("=")
        if not sep or kind not in ("capsule", "box", "sphere", "cylinder"):
            raise BadInput(f"--shape: {spec!r}: expected LINK=capsule|box|sphere|cylinder", field="shape")
        shapes[link] = kind
    text = args.max_shapes.strip()
    if not (text.isascii() and text.isdigit() and int(text) >= 1):
        raise BadInput(f"--max-shapes: expected a whole number >= 1, got {args.max_shapes!r}", field="max_shapes")
    imported = urdf.import_urdf(
        args.urdf,
        srdf=args.srdf,
        package_dirs=args.package_dir,
        packages=packages,
        shapes=shapes,
        flange=args.flange,
        name=args.name,
        output=args.output,
        max_shapes=int(text),
        workers=None,
        on_warning=lambda m: print(f"{args.urdf}: warning: {m}", file=sys.stderr),
    )
    output = Path(args.output)
    _write_if_it_loads(output, imported.text, load_robot, f"the robot file made from {args.urdf}", "urdf")
    print(imported.table())
    print(
        f"{args.output}: {imported.n_shapes} shapes on {len(imported.fits)} links (at most {imported.max_shapes} per link), "
        f"root {imported.root!r}, flange {imported.flange!r} ({imported.flange_reason})",
        file=sys.stderr,
    )
    touching = _self_collisions_at_home(output)
    if touching:
        print(
            f"{args.output}: note: at its home pose the robot collides with itself: {'; '.join(touching)}. Links that "
            "touch by construction are left out by the robot's MoveIt SRDF (--srdf, its disable_collisions) or by "
            "[collision] allow in the robot file",
            file=sys.stderr,
        )
    return EXIT_VALID


def _write_if_it_loads(output: Path, text: str, load, what: str, field: str) -> None:
    """Write `text` to `output` only when `load` (load_robot, load_cell) takes it: it is written
    beside as OUTPUT.partial, loaded, then moved over `output`; nothing is left otherwise."""
    partial = output.with_name(output.name + ".partial")
    try:
        partial.write_text(text)
        try:
            load(partial)
        except BadInput as exc:
            raise BadInput(f"{what} does not load: {exc}", field=field) from None
        partial.replace(output)
    except OSError as exc:
        raise BadInput(f"--output: cannot write {output}: {exc.strerror}", field="output") from None
    finally:
        partial.unlink(missing_ok=True)


def _packages(specs: list[str]) -> dict[str, str]:
    """--package NAME=DIR options as {NAME: DIR}."""
    packages = {}
    for spec in specs:
        name, sep, folder = spec.partition("=")
        if not sep or not name or not folder:
            raise BadInput(f"--package: {spec!r}: expected NAME=DIR", field="package")
        packages[name] = folder
    return packages


def cmd_import_scene(args, backend: Backend) -> int:
    """A cell file: the base cell's tables with the scene's world objects added as obstacles;
    what the scene holds that a cell cannot take is named on stderr and in the file's header."""
    scene = importer_module("scene")
    from beatguard.importer.tomltext import dumps
    from beatguard.loading import CELL_ID, NAME_RULE, RESERVED_CELL_IDS, cell_file_data

    check_output(args.output, "--output")
    output = Path(args.output)
    name = args.name if args.name is not None else output.name.removesuffix(".toml")
    if not CELL_ID.fullmatch(name) or name in RESERVED_CELL_IDS:
        given = "" if args.name is not None else " (no --name given: the output file's name)"
        raise BadInput(f"--name: {name!r}{given} is not a cell id ({NAME_RULE})", field="name")
    load_cell(args.cell)  # the base cell loads, or nothing is done
    data, folder = cell_file_data(args.cell)
    imported = scene.import_scene(
        args.scene, world_frame=args.world_frame, max_vertices=args.max_vertices, packages=_packages(args.package)
    )
    obstacles = list(data.get("obstacles", []))
    taken = {o.get("name") for o in obstacles}
    for o in imported.obstacles:
        if o["name"] in taken:
            raise BadInput(f"scene: object {o['name']!r}: the base cell {args.cell} has an obstacle of that name", field="scene")
    data["obstacles"] = obstacles + imported.obstacles
    data.setdefault("cell", {})["name"] = name
    _rebase_paths(data, folder, output.absolute().parent)
    header = [
        f"beatguard import scene {Path(args.scene).name} --cell {args.cell}: {len(imported.obstacles)} obstacles "
        f"from the scene after the base cell's {len(obstacles)}"
    ]
    header += [f"not taken: {line}" for line in imported.skipped] + [f"note: {line}" for line in imported.notes]
    text = dumps(data, header="\n".join(header))
    _write_if_it_loads(output, text, load_cell, f"the cell made from {args.scene}", "scene")
    for line in imported.skipped:
        print(f"{args.scene}: not taken: {line}", file=sys.stderr)
    for line in imported.notes:
        print(f"{args.scene}: note: {line}", file=sys.stderr)
    print(
        f"{args.output}: cell {name!r}: {len(imported.obstacles)} obstacles from the scene, {len(imported.skipped)} "
        "things not taken",
        file=sys.stderr,
    )
    return EXIT_VALID


def _rebase_paths(data: dict, folder: Path, target: Path) -> None:
    """Relative file names of the base cell's robots (model, srdf, package_dirs, packages) made
    relative to the folder the new cell is written to."""
    import os

    from beatguard.loading import is_path

    def moved(value):
        if isinstance(value, str) and not Path(value).is_absolute():
            return os.path.relpath(folder / value, target)
        return value

    for robot in data.get("robots", []):
        if not isinstance(robot, dict):
            continue
        if isinstance(robot.get("model"), str) and is_path(robot["model"]):
            robot["model"] = moved(robot["model"])
        if "srdf" in robot:
            robot["srdf"] = moved(robot["srdf"])
        if isinstance(robot.get("package_dirs"), list):
            robot["package_dirs"] = [moved(v) for v in robot["package_dirs"]]
        if isinstance(robot.get("packages"), dict):
            robot["packages"] = {k: moved(v) for k, v in robot["packages"].items()}


def _self_collisions_at_home(robot_file: Path) -> list[str]:
    """The pairs of a robot file's links closer than the margin at its home pose, the robot alone
    (no platform, no loads), as "a - b (distance m)"."""
    import tempfile

    from beatguard import check

    with tempfile.TemporaryDirectory() as folder:
        cell_file = Path(folder) / "alone.toml"
        cell_file.write_text(
            '[cell]\nname = "alone"\n[platform]\nenabled = false\n[[robots]]\nname = "robot"\n'
            f"model = {json.dumps(str(robot_file.resolve()))}\n"
        )
        cell = load_cell(cell_file)
        verdict = check(cell, cell.home)
    return [f"{p.a.split('/', 1)[1]} - {p.b.split('/', 1)[1]} ({p.distance:.4f} m)" for p in verdict.collisions]
