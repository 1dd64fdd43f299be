"""Exports: offscreen CPU rendering for previews and reports, PNG writing.

World conventions: right-handed, +z up, meters (see :mod:`goalgrasp.export.camera`).
"""

from goalgrasp.export.camera import Camera, frame_points, look_at_camera
from goalgrasp.export.png import encode_png, image_grid, save_png
from goalgrasp.export.render import Ground, Light, MeshItem, box_item, render

__all__ = [
    "Camera",
    "Ground",
    "Light",
    "MeshItem",
    "box_item",
    "encode_png",
    "frame_points",
    "image_grid",
    "look_at_camera",
    "render",
    "save_png",
]
