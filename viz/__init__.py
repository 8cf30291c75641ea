"""Pictures of beatguard verdicts (optional extra: pip install 'beatguard[viz]') and the 3D view
in a browser (`beatguard.viz.view`, the view extra: pip install 'beatguard[view]'). The core and
the service never import this package. Its names are loaded on first use, so that the view
needs no matplotlib and the pictures no viser."""

from __future__ import annotations

_RENDER = ("RenderInfo", "render_pose")
_COVERS = ("MeshOverlay", "cover_overlays")
__all__ = ["MeshOverlay", "RenderInfo", "cover_overlays", "render_pose", "write_report"]


def __getattr__(name: str):
    if name in _COVERS:
        from . import covers

        return getattr(covers, name)
    if name in _RENDER:
        from . import render

        return getattr(render, name)
    if name == "write_report":
        from .report import write_report

        return write_report
    raise AttributeError(f"module 'beatguard.viz' has no attribute {name!r}")
