"""Exports: motion files (GLB, BVH, AMASS-style npz), video previews, the HTML viewer,
offscreen CPU rendering for previews and reports, PNG writing and reading.

World conventions: right-handed, +z up, meters (see :mod:`goalgrasp.export.camera`).
"""

from goalgrasp.export.amass import write_amass_npz
from goalgrasp.export.bvh import write_bvh
from goalgrasp.export.camera import Camera, frame_points, look_at_camera
from goalgrasp.export.gltf import write_glb
from goalgrasp.export.png import encode_png, image_grid, read_png, save_png
from goalgrasp.export.render import Ground, Light, MeshItem, box_item, render
from goalgrasp.export.video import write_video
from goalgrasp.export.viewer import write_viewer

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
    "read_png",
    "render",
    "save_png",
    "write_amass_npz",
    "write_bvh",
    "write_glb",
    "write_video",
    "write_viewer",
]
