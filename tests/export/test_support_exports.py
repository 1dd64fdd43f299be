"""The support (a table) in every export: GLB, HTML viewer data, video frames."""

from __future__ import annotations

import base64
import dataclasses
import zlib

import numpy as np
import pytest

from goalgrasp.export.gltf import write_glb
from goalgrasp.export.skeleton import Z_UP_TO_Y_UP
from goalgrasp.export.video import SUPPORT, default_camera, render_frames
from goalgrasp.export.viewer import viewer_data
from goalgrasp.objects.support import box_support
from tests.conftest import scripted_motion
from tests.export.test_formats import read_glb


@pytest.fixture(scope="module")
def tabled(anny_body):
    motion = scripted_motion(anny_body, frames=3)  # object at (0.75, -0.2, 0.8)
    table = box_support((1.05, -0.2, 0.4), (0.8, 1.2, 0.8), 0.0, kind="table")
    return dataclasses.replace(motion, support_vertices=table.vertices,
                               support_faces=table.faces)


def test_glb_holds_the_support_as_a_mesh(tmp_path, anny_body, tabled):
    gltf, accessor = read_glb(write_glb(tmp_path / "m.glb", tabled, anny_body).read_bytes())
    names = [m["name"] for m in gltf["meshes"]]
    assert names == ["body", "object", "support"]
    node = next(i for i, n in enumerate(gltf["nodes"]) if n.get("name") == "support")
    assert node in gltf["scenes"][0]["nodes"]
    prim = gltf["meshes"][2]["primitives"][0]
    assert np.allclose(accessor(prim["attributes"]["POSITION"]),
                       tabled.support_vertices @ Z_UP_TO_Y_UP.T, atol=1e-6)
    assert accessor(prim["indices"]).reshape(-1, 3).tolist() == tabled.support_faces.tolist()
    # Without a support, no support mesh.
    plain = dataclasses.replace(tabled, support_vertices=np.zeros((0, 3)),
                                support_faces=np.zeros((0, 3)))
    gltf, _ = read_glb(write_glb(tmp_path / "p.glb", plain, anny_body).read_bytes())
    assert [m["name"] for m in gltf["meshes"]] == ["body", "object"]


def test_viewer_data_carries_the_support(tabled):
    data = viewer_data(tabled)
    faces = np.frombuffer(zlib.decompress(base64.b64decode(data["support"]["faces"])), "<u4")
    verts = np.frombuffer(zlib.decompress(base64.b64decode(data["support"]["vertices"])), "<f4")
    assert faces.reshape(-1, 3).tolist() == tabled.support_faces.tolist()
    assert np.array_equal(verts.reshape(-1, 3), tabled.support_vertices)


def test_video_frames_draw_the_table(tabled):
    camera = default_camera(tabled, (96, 72))
    with_table = next(render_frames(tabled, camera))
    plain = dataclasses.replace(tabled, support_vertices=np.zeros((0, 3)),
                                support_faces=np.zeros((0, 3)))
    without = next(render_frames(plain, camera))
    changed = np.abs(with_table.astype(int) - without.astype(int)).sum(-1) > 30
    assert changed.mean() > 0.05  # the table covers a good part of the picture
    # Changed pixels are table-coloured (brown: red > green > blue), not the body's or object's.
    rgb = with_table[changed].astype(float).mean(0)
    assert rgb[0] > rgb[1] > rgb[2] and SUPPORT[0] > SUPPORT[2]
