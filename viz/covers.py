"""The geometry a robot file's links were fitted to (their `covers`, docs/ROBOT_FORMAT.md), as
triangle meshes placed in their frames: `MeshOverlay`s, drawn under the shapes by the pictures
(render.py) and the 3D view (view.py). Meshes are read with the import extra (trimesh);
primitives are tessellated. Needs neither matplotlib nor viser. Units: metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from beatguard import BadInput, Cell

PRIMITIVE_SIDES = 24  # around a cover cylinder or sphere (drawn only: a picture, not a covering set)


@dataclass(frozen=True)
class MeshOverlay:
    """A triangle mesh drawn faintly under the shapes: `vertices` (N, 3), m, in the frame `frame`
    of the robot instance `robot` (a frame of its robot file: 0 = base), or in the world when
    `robot` is None; `faces` (M, 3) vertex indices."""

    robot: str | None
    frame: int
    vertices: np.ndarray
    faces: np.ndarray


def primitive_mesh(kind: str, size) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (N, 3) and triangles (M, 3) of a cover primitive centred at its origin: a box
    (full edge lengths), a cylinder (radius, length along z) or a sphere (radius), m."""
    n = PRIMITIVE_SIDES
    if kind == "box":
        vertices = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float) * 0.5 * np.asarray(size)
        quads = np.array([[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]])
    else:
        if kind == "cylinder":
            (radius, length), rows = size, 2
            z, rho = np.array([-0.5, 0.5]) * length, np.full(2, radius)
        else:
            (radius,), rows = size, n // 2 + 1
            polar = np.linspace(0.0, np.pi, rows)
            z, rho = -radius * np.cos(polar), radius * np.sin(polar)
        angles = 2.0 * np.pi * np.arange(n) / n
        ring = np.column_stack([np.cos(angles), np.sin(angles)])
        rings = [np.column_stack([rho[r] * ring, np.full(n, z[r])]) for r in range(rows)]
        vertices = np.vstack(rings + [[0.0, 0.0, z[0]], [0.0, 0.0, z[-1]]])  # the two end centres last
        k = np.arange(n)
        quads = np.vstack(
            [
                np.column_stack([r * n + k, r * n + (k + 1) % n, (r + 1) * n + (k + 1) % n, (r + 1) * n + k])
                for r in range(rows - 1)
            ]
        )
        bottom, top = rows * n, rows * n + 1
        caps = np.vstack(
            [
                np.column_stack([np.full(n, bottom), (k + 1) % n, k]),
                np.column_stack([np.full(n, top), (rows - 1) * n + k, (rows - 1) * n + (k + 1) % n]),
            ]
        )
        return vertices, np.vstack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]], caps])
    return vertices, np.vstack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])


def cover_overlays(
    cell: Cell, *, skip_missing: bool = False, skip_unreadable: bool = False
) -> tuple[tuple[MeshOverlay, ...], tuple[str, ...]]:
    """Every link's recorded `covers` (docs/ROBOT_FORMAT.md), for every robot instance of `cell`,
    as overlays in their frames: meshes loaded and scaled (the import extra's trimesh),
    primitives tessellated, each placed by its origin. Returns (overlays, notes): a mesh file
    that does not exist is a BadInput naming the instance, the link and the file, or, with
    `skip_missing`, left out and named in a note; with `skip_unreadable` too, so is a file that
    cannot be read as a mesh (or a missing import extra). Robots without covers add nothing."""
    out, notes, loaded = [], [], {}
    for instance in cell.robots:
        robot = instance.robot
        for link, covers in robot.covers:
            for k, cover in enumerate(covers):
                label = f"{instance.name}/{link} covers[{k}]"
                if cover.kind == "mesh":
                    if not Path(cover.mesh).is_file():
                        if skip_missing:
                            notes.append(f"{label}: mesh file not found, not drawn: {cover.mesh}")
                            continue
                        raise BadInput(
                            f"--meshes: {label}: mesh file not found: {cover.mesh} (recorded in {robot.file}; "
                            "--available-meshes draws the meshes that are found)",
                            field="meshes",
                        )
                    key = (cover.mesh, cover.scale)
                    if key not in loaded:
                        from beatguard.importer.mesh import load_mesh  # the import extra (trimesh)

                        try:
                            loaded[key] = load_mesh(cover.mesh, cover.scale, label=cover.mesh)
                        except BadInput as exc:
                            if not skip_unreadable:
                                raise BadInput(f"{label}: {exc}", field=exc.field) from None
                            loaded[key] = exc
                    if isinstance(loaded[key], BadInput):
                        notes.append(f"{label}: not drawn: {loaded[key]}")
                        continue
                    vertices, faces = loaded[key]
                else:
                    vertices, faces = primitive_mesh(cover.kind, cover.size)
                origin = cover.origin.matrix()
                out.append(MeshOverlay(instance.name, cover.frame, vertices @ origin[:3, :3].T + origin[:3, 3], faces))
    return tuple(out), tuple(notes)


__all__ = ["MeshOverlay", "cover_overlays", "primitive_mesh"]
