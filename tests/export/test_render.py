"""Offscreen renderer: coverage, depth order, clipping, shading, framing, PNG output."""

from __future__ import annotations

import dataclasses
import importlib
import io
import math
import struct

import numpy as np
import pytest
import torch
import trimesh
from PIL import Image

from goalgrasp.export import (
    Camera,
    Ground,
    Light,
    MeshItem,
    box_item,
    encode_png,
    frame_points,
    image_grid,
    look_at_camera,
    read_png,
    render,
    save_png,
)

W, H = 160, 120
WHITE = np.array([255, 255, 255])
RED, BLUE = (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)
FLAT = Light(ambient=1.0, diffuse=0.0)  # unshaded: every visible pixel shows its raw colour


def front_camera(distance: float = 5.0, width: int = W, height: int = H) -> Camera:
    """On -y looking toward +y at the origin: world x is image right, world z image up."""
    return Camera((0.0, -distance, 0.0), (0.0, 0.0, 0.0), fov_deg=40.0, width=width,
                  height=height)


def triangle(y: float, color, size: float = 1.0) -> MeshItem:
    """A triangle in the plane at depth ``y`` facing -y, centred on the view axis."""
    v = np.array([[-size, y, -size], [size, y, -size], [0.0, y, size]])
    return MeshItem(v, [[0, 1, 2]], color)


def covered(image: np.ndarray) -> np.ndarray:
    return (image != 255).any(axis=2)


def decode_png(data: bytes) -> np.ndarray:
    """The pixels of PNG bytes as Pillow reads them: (H, W) grey, (H, W, 3) RGB or (H, W, 4)."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(io.BytesIO(data)) as picture:
        return np.asarray(picture)


# --- coverage and depth -------------------------------------------------------------------------


@pytest.mark.parametrize("cull", [False, True])
def test_unit_cube_covers_the_expected_rectangle(cull):
    cube = trimesh.creation.box((1.0, 1.0, 1.0))
    cam = front_camera()
    image = render([MeshItem(cube.vertices, cube.faces, RED, smooth=False, cull_back=cull)], cam)
    assert image.shape == (H, W, 3) and image.dtype == np.uint8
    half = cam.focal * 0.5 / 4.5  # the front face is 4.5 m away
    cols, rows = np.nonzero(covered(image).T)
    assert abs(cols.min() - (W / 2 - half)) <= 1.5 and abs(cols.max() + 1 - (W / 2 + half)) <= 1.5
    assert abs(rows.min() - (H / 2 - half)) <= 1.5 and abs(rows.max() + 1 - (H / 2 + half)) <= 1.5
    box = covered(image)[rows.min():rows.max() + 1, cols.min():cols.max() + 1]
    assert box.all(), "holes inside the cube"


@pytest.mark.parametrize("order", [0, 1])
def test_near_triangle_occludes_far_one_whatever_the_order(order):
    near, far = triangle(-1.0, RED, size=0.5), triangle(1.0, BLUE, size=1.5)
    image = render([near, far] if order == 0 else [far, near], front_camera(), light=FLAT)
    assert tuple(image[H // 2, W // 2]) == (255, 0, 0)
    assert tuple(image[H // 2 + 25, W // 2]) == (0, 0, 255)  # the far one shows around it


def test_interpenetrating_triangles_split_by_depth():
    a = MeshItem([[-1, -1, -1], [1, 1, -1], [0, 0, 1]], [[0, 1, 2]], RED)  # slanted in depth
    b = MeshItem([[-1, 1, -1], [1, -1, -1], [0, 0, 1]], [[0, 1, 2]], BLUE)
    image = render([a, b], front_camera(), light=FLAT)
    row = image[H // 2 + 10]
    assert tuple(row[W // 2 - 15]) == (255, 0, 0) and tuple(row[W // 2 + 15]) == (0, 0, 255)


def test_rasterizer_matches_brute_force_ray_casting():
    """Nearest face per pixel against a naive reference: every ray against every triangle."""
    raster = importlib.import_module("goalgrasp.export.render")
    rng = np.random.default_rng(3)
    cam = Camera((0, 0, 0), (0, 1, 0), width=64, height=48)
    centres = rng.uniform([-1, 2, -0.8], [1, 4, 0.8], size=(60, 1, 3))
    verts = (centres + rng.normal(scale=0.4, size=(60, 3, 3))).reshape(-1, 3)
    faces = np.arange(len(verts)).reshape(-1, 3)
    tri = cam.to_camera(verts)[faces]
    zbuf = raster._rasterize(tri.astype(np.float32), np.arange(len(faces)), 64, 48, cam.focal)
    got = np.where(zbuf == raster._EMPTY, -1, zbuf & 0xFFFFFFFF)
    sx, sy = np.meshgrid((np.arange(64) + 0.5 - 32) / cam.focal, (np.arange(48) + 0.5 - 24)
                         / cam.focal)
    d = np.stack([sx, sy, np.ones_like(sx)], -1).reshape(-1, 1, 3)  # (P, 1, 3) rays
    v0 = tri[None, :, 0]
    e1, e2 = tri[None, :, 1] - v0, tri[None, :, 2] - v0
    p = np.cross(d, e2)
    det = (e1 * p).sum(-1)
    u = (-v0 * p).sum(-1) / det
    q = np.cross(-v0, e1)
    v = (d * q).sum(-1) / det
    depth = (e2 * q).sum(-1) / det
    margin = np.minimum(np.minimum(u, v), 1 - u - v)  # barycentric distance to the nearest edge
    depth = np.where((margin >= 0) & (depth > 0), depth, np.inf)
    want = np.where(np.isfinite(depth.min(1)), depth.argmin(1), -1)
    ambiguous = (np.abs(margin) < 1e-4).any(1)  # pixel centres on an edge may go either way
    assert (want != -1).sum() > 500
    assert np.array_equal(got[~ambiguous], want[~ambiguous])


def test_dense_sphere_has_no_holes():
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=1.0)
    cam = front_camera(3.0)
    mask = covered(render([MeshItem(sphere.vertices, sphere.faces, RED)], cam))
    radius = cam.focal / math.sqrt(3.0**2 - 1.0)  # the silhouette's projected radius
    r = np.hypot(*np.meshgrid(np.arange(W) + 0.5 - W / 2, np.arange(H) + 0.5 - H / 2))
    assert mask[r < radius - 1.5].all() and not mask[r > radius + 1.5].any()


def test_empty_scene_gives_the_background():
    cam = front_camera()
    assert (render([], cam) == 255).all()
    bg = render([MeshItem(np.zeros((0, 3)), np.zeros((0, 3), int))], cam, background=(0, 0.5, 1))
    assert (bg == np.array([0, 128, 255])).all()


def test_mesh_behind_the_camera_is_not_drawn():
    assert (render([triangle(-6.0, RED)], front_camera()) == 255).all()


def test_triangle_through_the_near_plane_is_clipped_not_dropped():
    cam = front_camera()
    v = np.array([[-0.3, -7.0, -0.3], [0.3, -7.0, -0.3], [0.0, 2.0, 0.3]])  # from behind to ahead
    image = render([MeshItem(v, [[0, 1, 2]], RED)], cam, light=FLAT)
    assert covered(image).sum() > 50
    assert np.isin(image.reshape(-1, 3), [[255, 0, 0], [255, 255, 255]]).all(axis=1).all()


def test_back_face_culling_only_when_asked():
    back = MeshItem([[-1, 0, -1], [0, 0, 1], [1, 0, -1]], [[0, 1, 2]], RED)  # faces +y, away
    cam = front_camera()
    assert covered(render([back], cam)).any()
    assert not covered(render([dataclasses.replace(back, cull_back=True)], cam)).any()


def test_supersampling_keeps_size_and_softens_edges():
    cam = front_camera()
    image = render([triangle(0.0, RED)], cam, light=FLAT, supersample=2)
    assert image.shape == (H, W, 3)
    green = image[..., 1]
    assert ((green > 0) & (green < 255)).any()  # blended edge pixels


# --- shading ------------------------------------------------------------------------------------


def test_smooth_shading_is_smoother_than_flat():
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    cam = front_camera(4.0)

    def roughness(smooth: bool) -> float:
        image = render([MeshItem(sphere.vertices, sphere.faces, (0.8, 0.8, 0.8), smooth)], cam)
        inner = image[H // 2 - 20:H // 2 + 20, W // 2 - 20:W // 2 + 20, 0].astype(float)
        return float(np.abs(np.diff(inner, axis=1)).max())

    assert roughness(True) < 0.5 * roughness(False)
    assert roughness(True) <= 6


def test_lambert_brightest_facing_the_light_and_per_vertex_colors():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    light = Light(direction=(0, 0, 1), frame="camera", ambient=0.2, diffuse=0.8)
    image = render([MeshItem(sphere.vertices, sphere.faces, (1, 1, 1))], front_camera(4.0),
                   light=light).astype(int)
    assert image[H // 2, W // 2, 0] >= 250
    # 30 px right of centre: intersect that pixel's ray with the sphere, Lambert by hand
    cam = front_camera(4.0)
    d = np.array([30.5 / cam.focal, 1.0, 0.0])
    d /= np.linalg.norm(d)
    c = np.array([0.0, -4.0, 0.0])
    t = -c @ d - math.sqrt((c @ d) ** 2 - (c @ c - 1.0))
    normal = c + t * d  # the light points from the surface toward the camera: world -y
    expected = 255 * (0.2 + 0.8 * -normal[1])
    assert abs(image[H // 2, W // 2 + 30, 0] - expected) < 4
    colors = np.where(sphere.vertices[:, :1] < 0, [[1.0, 0, 0]], [[0, 0, 1.0]])
    two = render([MeshItem(sphere.vertices, sphere.faces, colors)], front_camera(4.0), light=FLAT)
    assert tuple(two[H // 2, W // 2 - 20]) == (255, 0, 0)
    assert tuple(two[H // 2, W // 2 + 20]) == (0, 0, 255)


def test_ground_checkerboard_and_occlusion():
    cam = look_at_camera((0, 0, 0), 6.0, -90.0, 30.0, width=W, height=H)
    image = render([], cam, ground=Ground(tile=0.5))
    below = image[H // 2:, :, 0]
    assert len(np.unique(below)) > 2  # the two checker colours (and blends)
    assert (image[0] == 255).all()  # sky above the horizon at the top
    box = box_item((0, 0, 0.25), (0.5, 0.5, 0.5), RED)
    with_box = render([box], cam, ground=Ground(), light=FLAT)
    assert tuple(with_box[H // 2, W // 2]) == (255, 0, 0)
    assert (render([], cam, ground=Ground(height=10.0)) == 255).all()  # plane above: from below
    # and a camera below the plane sees it from underneath
    assert covered(render([], look_at_camera((0, 0, 0), 6, -90, -30, width=W, height=H),
                          ground=Ground(radius=50))).any()


def test_box_item_is_closed_and_outward():
    box = box_item((1, 2, 3), (0.4, 0.6, 0.8))
    mesh = trimesh.Trimesh(box.vertices, box.faces, process=False)
    assert mesh.is_watertight and mesh.volume == pytest.approx(0.4 * 0.6 * 0.8)
    assert np.allclose(mesh.bounds, [[0.8, 1.7, 2.6], [1.2, 2.3, 3.4]])


def test_torch_inputs_are_accepted():
    v = torch.tensor([[-1.0, 0, -1], [1, 0, -1], [0, 0, 1]], requires_grad=True)
    image = render([MeshItem(v, torch.tensor([[0, 1, 2]]), RED)], front_camera())
    assert covered(image).any()


# --- cameras ------------------------------------------------------------------------------------


def test_look_at_camera_convention():
    cam = look_at_camera((1, 2, 3), 2.0, 0.0, 0.0)
    assert np.allclose(cam.position, (3, 2, 3))
    assert np.allclose(look_at_camera((0, 0, 0), 2.0, 90.0, 0.0).position, (0, 2, 0))
    right, down, forward = cam.rotation()
    assert np.allclose(forward, (-1, 0, 0)) and np.allclose(down, (0, 0, -1))
    assert np.allclose(right, (0, 1, 0))
    top = look_at_camera((0, 0, 0), 2.0, 30.0, 90.0)  # straight down still works
    assert np.allclose(top.position, (0, 0, 2))
    xy, depth = top.project([[0, 0, 0]])
    assert np.allclose(xy, [[320, 240]]) and np.allclose(depth, 2.0)


@pytest.mark.parametrize(("az", "el"),
                         [(-90, 15), (0, 0), (135, 40), (-30, -20), (10, 89.9), (10, 90)])
def test_frame_points_keeps_every_point_inside(az, el):
    rng = np.random.default_rng(0)
    points = rng.normal(size=(500, 3)) * [0.3, 0.8, 0.2] + [2.0, -1.0, 0.9]
    cam = frame_points(points, az, el, width=W, height=H, margin=0.1)
    xy, depth = cam.project(points)
    assert (depth > 0).all()
    lo, hi = np.array([0.1 * W / 2, 0.1 * H / 2]), np.array([W, H]) * 0.95
    assert (xy >= lo - 1e-6).all() and (xy <= hi + 1e-6).all()
    # tight: the points reach the margin on at least one side
    gap = np.minimum(xy - lo, np.array([W, H]) - np.array([0.1 * W / 2, 0.1 * H / 2]) - xy)
    assert gap.min() < 1.0


def test_frame_points_renders_whole_object():
    cube = trimesh.creation.box((0.4, 0.4, 1.8))
    cam = frame_points(cube.vertices, -60, 20, width=W, height=H, margin=0.05)
    mask = covered(render([MeshItem(cube.vertices, cube.faces, RED)], cam))
    assert not mask[0].any() and not mask[-1].any() and not mask[:, 0].any()
    assert mask.any(axis=1).sum() > 0.85 * H  # fills the height


# --- input checks -------------------------------------------------------------------------------


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"vertices": np.zeros((3, 2)), "faces": [[0, 1, 2]]}, "vertices must be a finite"),
    ({"vertices": np.zeros((3, 3)), "faces": [[0, 1, 3]]}, "indices must be in"),
    ({"vertices": np.zeros((3, 3)), "faces": [[0, 1]]}, "faces must be an integer"),
    ({"vertices": np.zeros((3, 3)), "faces": [[0.5, 1, 2]]}, "fractional"),
    ({"vertices": np.zeros((3, 3)), "faces": [[0, 1, 2]], "color": (255, 0, 0)}, "divide 0-255"),
    ({"vertices": np.full((3, 3), np.nan), "faces": [[0, 1, 2]]}, "finite"),
])
def test_mesh_item_rejects_bad_inputs(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MeshItem(**kwargs)


def test_camera_and_render_reject_bad_inputs():
    with pytest.raises(ValueError, match="coincide"):
        Camera((0, 0, 0), (0, 0, 0))
    with pytest.raises(ValueError, match="up is parallel"):
        Camera((0, 0, 5), (0, 0, 0))
    with pytest.raises(ValueError, match="fov_deg"):
        Camera((0, -1, 0), (0, 0, 0), fov_deg=180)
    with pytest.raises(ValueError, match="MeshItem"):
        render([np.zeros((3, 3))], front_camera())
    with pytest.raises(ValueError, match="supersample"):
        render([], front_camera(), supersample=8)
    with pytest.raises(ValueError, match="margin"):
        frame_points(np.zeros((2, 3)), margin=1.0)
    with pytest.raises(ValueError, match="non-empty"):
        frame_points(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="non-empty"):
        frame_points(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="tile"):
        Ground(tile=0.0)
    with pytest.raises(ValueError, match="frame"):
        Light(frame="screen")
    with pytest.raises(ValueError, match="divide 0-255"):
        Ground(colors=((200, 200, 200), (1, 1, 1)))


# --- PNG and grids ------------------------------------------------------------------------------


@pytest.mark.parametrize("channels", [0, 3, 4])
def test_png_round_trip(tmp_path, channels):
    rng = np.random.default_rng(1)
    shape = (37, 53) if channels == 0 else (37, 53, channels)
    image = rng.integers(0, 256, size=shape, dtype=np.uint8)
    path = save_png(tmp_path / "x.png", image)
    data = path.read_bytes()
    assert data[12:16] == b"IHDR" and struct.unpack(">II", data[16:24]) == (53, 37)
    assert np.array_equal(decode_png(data), image)


def test_png_rejects_floats_and_missing_folder(tmp_path):
    with pytest.raises(ValueError, match="uint8"):
        encode_png(np.zeros((4, 4, 3)))
    with pytest.raises(ValueError, match="does not exist"):
        save_png(tmp_path / "nope" / "x.png", np.zeros((4, 4, 3), np.uint8))


def test_rendered_png_round_trip(tmp_path):
    image = render([triangle(0.0, RED)], front_camera(), ground=Ground())
    assert np.array_equal(decode_png(save_png(tmp_path / "r.png", image).read_bytes()), image)


def test_png_bytes_are_reproducible_and_read_back_as_rgb(tmp_path):
    rng = np.random.default_rng(2)
    image = rng.integers(0, 256, size=(9, 11, 4), dtype=np.uint8)
    assert encode_png(image) == encode_png(image.copy())  # no time or text chunks
    flat = np.zeros((64, 64, 3), np.uint8)
    assert len(encode_png(flat, compress_level=0)) > len(encode_png(flat, compress_level=9))
    np.testing.assert_array_equal(read_png(save_png(tmp_path / "a.png", image)), image[..., :3])
    grey = image[..., 0]
    np.testing.assert_array_equal(read_png(save_png(tmp_path / "g.png", grey)),
                                  np.repeat(grey[..., None], 3, axis=2))
    rgb = image[..., :3]
    np.testing.assert_array_equal(read_png(save_png(tmp_path / "c.png", rgb)), rgb)
    (tmp_path / "y.png").write_bytes(b"nope")
    with pytest.raises(ValueError, match="not a PNG"):
        read_png(tmp_path / "y.png")
    Image.fromarray(rgb).save(tmp_path / "j.jpg")
    with pytest.raises(ValueError, match=r"not a PNG file \(Pillow reads it as JPEG\)"):
        read_png(tmp_path / "j.jpg")
    with pytest.raises(ValueError, match="compress_level must be in 0..9, got 10"):
        encode_png(rgb, compress_level=10)


def test_image_grid_layout():
    a = np.zeros((10, 20, 3), np.uint8)
    b = np.full((6, 8, 3), 7, np.uint8)
    grid = image_grid([a, b, a], cols=2, pad=2)
    assert grid.shape == (2 * 12 + 2, 2 * 22 + 2, 3)
    assert (grid[2:12, 2:22] == 0).all() and (grid[:2] == 255).all()
    assert (grid[2 + 2:2 + 8, 24 + 6:24 + 14] == 7).all()  # centred in its cell
    with pytest.raises(ValueError, match="empty"):
        image_grid([], cols=2)


def test_camera_focal_matches_fov():
    cam = front_camera()
    assert cam.focal == pytest.approx(H / 2 / math.tan(math.radians(20)))
    xy, _ = cam.project([[0, 0, 0], [1, 0, 0], [0, 0, 1]])
    assert xy[1, 0] > xy[0, 0] and xy[2, 1] < xy[0, 1]  # +x right, +z up in the image
