"""Link shapes of an imported robot expressed in a DH robot's frames (how robots/ur5.toml's
covering shapes were made).

A maker's URDF and the maker's DH table describe one arm with different frames: the URDF link
driven by joint k is rigidly fixed to DH frame k, and the URDF root to DH frame 0, each by a
constant transform. `dh_link_entries` finds those transforms (the root's among the 24
axis-aligned rotations; every link's checked to be constant over random states, or it
refuses), moves every link shape of the URDF-form robot file (as `beatguard import urdf`
writes it: covering shapes) into the DH frames, and returns the `[[links]]` entries and the
`[collision] allow` pairs for the DH robot file; `mesh_lines` names the meshes they cover
(with their SHA-256) for the file's comments.

    python -m beatguard.robots.covers URDF_FORM_ROBOT.toml DH_ROBOT.toml > links.toml

Lengths in m, angles in the DH file's `angle_unit`.
"""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import numpy as np
from beatguard.loading import load_robot
from beatguard.model import Robot, ShapeKind
from beatguard.transforms import rotation_to_rpy

__all__ = ["dh_link_entries", "frame_relation", "mesh_lines"]


def _poses(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Robot-local poses (n_frames, 4, 4) of `robot`'s frames at state `q`, base at the identity."""
    from beatguard.compilation import compile_cell
    from beatguard.model import CellSpec, RobotInstance
    from beatguard.model import Pose as _Pose

    cell = compile_cell(
        CellSpec(
            id="frames",
            name="frames",
            description="",
            file="",
            margin=0.0,
            beat=1.0,
            robots=(RobotInstance("r", robot, _Pose()),),
            loads=(),
            obstacles=(),
            platform=None,
            platform_ignore=frozenset(),
            allow=frozenset(),
            check=frozenset(),
        )
    )
    from beatguard.detector import frame_poses

    return frame_poses(cell, q)[1:]


def _axis_rotations() -> list[np.ndarray]:
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            for row, (col, sign) in enumerate(zip(perm, signs)):
                m[row, col] = sign
            if np.linalg.det(m) > 0:
                out.append(m)
    return out


def frame_relation(urdf: Robot, dh: Robot, *, states: int = 20, seed: int = 0, tolerance: float = 1e-9) -> np.ndarray:
    """(n_frames, 4, 4): for each frame k, the constant pose of the URDF-form robot's frame k in
    DH frame k (frame 0: the root in the DH base). Raises ValueError when no axis-aligned root
    rotation makes every frame's relation constant to `tolerance` (m, and per rotation entry)."""
    if urdf.n_joints != dh.n_joints:
        raise ValueError(f"{urdf.id} has {urdf.n_joints} joints, {dh.id} {dh.n_joints}")
    rng = np.random.default_rng(seed)
    qs = [np.zeros(dh.n_joints)] + [rng.uniform(-np.pi, np.pi, dh.n_joints) for _ in range(states)]
    pairs = [(_poses(urdf, q), _poses(dh, q)) for q in qs]
    n = 1 + dh.n_joints
    for rot in _axis_rotations():
        root = np.eye(4)
        root[:3, :3] = rot
        rel = [np.linalg.inv(d[:n]) @ root @ u[:n] for u, d in pairs]
        if max(np.abs(r - rel[0]).max() for r in rel) < tolerance:
            return rel[0]
    raise ValueError(f"no rigid relation between the frames of {urdf.id} and {dh.id}: their joints differ")


def _vec(values) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


def _moved(rel: np.ndarray, frame: int, xyz) -> np.ndarray:
    return rel[frame][:3, :3] @ np.asarray(xyz) + rel[frame][:3, 3]


def dh_link_entries(urdf_file: str | Path, dh_file: str | Path) -> str:
    """The `[[links]]` entries (shapes and covers) and `[collision]` table of the URDF-form robot
    file `urdf_file`, expressed in the frames of the DH robot file `dh_file` (angles in degrees)."""
    urdf, dh = load_robot(urdf_file), load_robot(dh_file)
    rel = frame_relation(urdf, dh)
    lines = []
    for name in urdf.link_names:
        shapes = [s for s in urdf.links if s.name == name]
        lines += ["[[links]]", f'name = "{name}"']
        for s in shapes:
            lines.append("[[links.shapes]]")
            lines.append(f'shape = "{s.kind.label}"')
            if s.kind in (ShapeKind.CAPSULE, ShapeKind.CYLINDER):
                lines += [
                    f"radius = {s.radius!r}",
                    f"from = {{ frame = {s.frame}, xyz = {_vec(_moved(rel, s.frame, s.xyz))} }}",
                    f"to = {{ frame = {s.frame_b}, xyz = {_vec(_moved(rel, s.frame_b, s.xyz_b))} }}",
                ]
            elif s.kind == ShapeKind.SPHERE:
                lines += [f"frame = {s.frame}", f"xyz = {_vec(_moved(rel, s.frame, s.xyz))}", f"radius = {s.radius!r}"]
            elif s.kind == ShapeKind.BOX:
                rot = rel[s.frame][:3, :3] @ np.asarray(s.rotation).reshape(3, 3)
                lines += [
                    f"frame = {s.frame}",
                    f"xyz = {_vec(_moved(rel, s.frame, s.xyz))}",
                    f"rpy = {_vec(np.degrees(rotation_to_rpy(rot)))}",
                    f"size = {_vec(2.0 * np.asarray(s.half_extents))}",
                ]
            else:
                raise ValueError(f"link {name!r}: no DH form for a {s.kind.label}")
        lines.append("")
    pairs = sorted(sorted(p) for p in urdf.allow)
    lines += ["[collision]", "allow = ["] + [f'    ["{a}", "{b}"],' for a, b in pairs] + ["]"]
    return "\n".join(lines) + "\n"


def mesh_lines(urdf_file: str | Path) -> list[str]:
    """Comment lines naming every mesh the URDF-form robot file's covers record, with its SHA-256."""
    robot = load_robot(urdf_file)
    out = []
    for name, covers in robot.covers:
        for c in covers:
            if c.kind == "mesh":
                out.append(f"#   {name:<16} {Path(c.mesh).name:<20} sha256 {c.sha256 or '(not recorded)'}")
    return out


if __name__ == "__main__":  # pragma: no cover - a maintenance command
    sys.stdout.write("\n".join(mesh_lines(sys.argv[1])) + "\n\n" + dh_link_entries(sys.argv[1], sys.argv[2]))
