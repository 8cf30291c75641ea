"""Pictures of beatguard verdicts (optional extra: pip install 'beatguard[viz]'). The core and the
service never import this package."""

from .render import MeshOverlay, RenderInfo, cover_overlays, render_pose
from .report import write_report

__all__ = ["MeshOverlay", "RenderInfo", "cover_overlays", "render_pose", "write_report"]
