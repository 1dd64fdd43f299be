"""Offscreen CPU renderer for previews and report pictures (vectorised numpy, no GPU, no OpenGL).

Conventions: right-handed world, **+z up**, meters; the ground plane is z = 0 unless told;
colours are RGB in [0, 1]; images are (H, W, 3) uint8 with row 0 at the top. Camera axes and
the azimuth / elevation convention are in :mod:`goalgrasp.export.camera`.

How it works: faces are moved to camera space, optionally back-face culled, clipped against the
near plane, projected and grouped by bounding-box size; each group tests all pixel centres of its
boxes at once with barycentric edge functions. The z-buffer holds one int64 key per pixel,
``(depth bits << 32) | face``, reduced with a scatter-min, so the nearest face wins whatever the
list order. Shading is deferred: each covered pixel gets perspective-correct barycentrics on its
face from its ray (Moller-Trumbore written as three linear forms), interpolated normals and
colours, then Lambert + ambient light (two-sided, no shadows). The ground is not a mesh: it is
ray-cast per pixel (checkerboard fading with distance) and drawn where it is nearer.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np

from goalgrasp.export.camera import Camera, _array, _unit, _vec3

__all__ = ["MeshItem", "Light", "Ground", "render", "box_item"]

_EMPTY = np.iinfo(np.int64).max
_EPS = 1e-5          # edge tolerance in barycentric units: shared edges never leave holes
_CHUNK = 1 << 22     # box pixels scanned at once (bounds the memory of one pass)


def _rgb(name: str, x: Any) -> tuple[float, float, float]:
    c = _vec3(name, x)
    if min(c) < 0.0 or max(c) > 1.0:
        raise ValueError(f"{name} must be RGB in [0, 1], got {c}; divide 0-255 values by 255.")
    return c


@dataclass(frozen=True, eq=False)
class MeshItem:
    """One triangle mesh to draw (validated and converted on construction).

    Attributes:
        vertices: (N, 3) world positions, meters (numpy or torch; stored as float64 numpy).
        faces: (M, 3) vertex indices in [0, N), counter-clockwise seen from outside.
        color: (3,) RGB in [0, 1] for the whole mesh, or (N, 3) per vertex.
        smooth: interpolate area-weighted vertex normals (True) or shade each face flat (False).
        cull_back: skip faces seen from behind; only for closed meshes with outward winding.
    """

    vertices: Any
    faces: Any
    color: Any = (0.7, 0.7, 0.7)
    smooth: bool = True
    cull_back: bool = False

    def __post_init__(self) -> None:
        v = _array("vertices", self.vertices, np.float64)
        if v.ndim != 2 or v.shape[1] != 3 or not np.isfinite(v).all():
            raise ValueError(f"vertices must be a finite (N, 3) array, got shape {v.shape}.")
        f = _array("faces", self.faces, None)
        if f.size == 0:
            f = f.reshape(0, 3).astype(np.int64)
        if f.dtype.kind not in "iuf":
            raise ValueError(f"faces must be an integer (M, 3) array, got dtype {f.dtype}.")
        if f.dtype.kind == "f":
            if (f != np.round(f)).any():
                raise ValueError("faces must hold integer vertex indices; got fractional values.")
        if f.ndim != 2 or f.shape[1] != 3:
            raise ValueError(f"faces must be an integer (M, 3) array, got shape {f.shape}.")
        f = f.astype(np.int64)
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            raise ValueError(f"faces index vertices {f.min()}..{f.max()} but there are {len(v)}; "
                             "indices must be in [0, N).")
        c = _array("color", self.color, np.float64)
        if c.shape not in ((3,), (len(v), 3)) or not ((c >= 0) & (c <= 1)).all():
            raise ValueError(f"color must be (3,) or (N={len(v)}, 3) RGB in [0, 1], got shape "
                             f"{c.shape}; divide 0-255 values by 255.")
        for name, value in (("vertices", v), ("faces", f), ("color", c.astype(np.float32))):
            object.__setattr__(self, name, value)


@dataclass(frozen=True)
class Light:
    """One directional light plus ambient, no shadows.

    Attributes:
        direction: (3,) direction *toward* the light. In ``frame="camera"`` it is (right, up,
            toward the viewer) of the image, so the light follows the camera; in ``"world"`` it
            is world x, y, z.
        frame: "camera" or "world".
        ambient: light every surface gets; faces turned up get up to 15 % more (sky term).
        diffuse: Lambert strength.
    """

    direction: tuple[float, float, float] = (-0.35, 0.6, 0.75)
    frame: Literal["camera", "world"] = "camera"
    ambient: float = 0.35
    diffuse: float = 0.7

    def __post_init__(self) -> None:
        d = _vec3("light.direction", self.direction)
        if np.linalg.norm(d) < 1e-12:
            raise ValueError("light.direction must be a non-zero 3-vector toward the light.")
        object.__setattr__(self, "direction", d)
        if self.frame not in ("camera", "world"):
            raise ValueError(f"light frame must be 'camera' or 'world', got {self.frame!r}.")
        if not (self.ambient >= 0 and self.diffuse >= 0):
            raise ValueError(f"ambient and diffuse must be >= 0, got {self.ambient}, "
                             f"{self.diffuse}.")

    def camera_direction(self, camera: Camera) -> np.ndarray:
        """(3,) unit direction toward the light in ``camera`` axes (x right, y down, z forward)."""
        d = _unit(np.asarray(self.direction))
        return camera.rotation() @ d if self.frame == "world" else np.array([d[0], -d[1], -d[2]])


@dataclass(frozen=True)
class Ground:
    """The ground plane z = ``height``: a checkerboard fading into the background.

    Attributes:
        height: plane height, meters.
        tile: checker square side, meters.
        colors: the two checker RGB colours in [0, 1].
        radius: meters from ``center`` at which the plane has faded fully (starts at half of it).
        center: (x, y) of the fade centre in meters; None uses the camera target.
    """

    height: float = 0.0
    tile: float = 0.5
    colors: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (0.9, 0.9, 0.88), (0.78, 0.78, 0.76))
    radius: float = 8.0
    center: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.height) and self.tile > 0 and self.radius > 0):
            raise ValueError(f"ground needs a finite height and tile, radius > 0 meters, got "
                             f"{self.height}, {self.tile}, {self.radius}.")
        if len(self.colors) != 2:
            raise ValueError(f"ground colors must be two RGB colours, got {len(self.colors)}.")
        object.__setattr__(self, "colors", tuple(_rgb("ground color", c) for c in self.colors))
        if self.center is not None and np.shape(self.center) != (2,):
            raise ValueError(f"ground center must be (x, y) meters or None, got {self.center}.")


def box_item(center: Any, extents: Any, color: Any = (0.62, 0.5, 0.4)) -> MeshItem:
    """A flat-shaded closed box (e.g. a table) with ``center`` (3,) and side ``extents`` (3,), m."""
    c, e = np.asarray(_vec3("center", center)), np.asarray(_vec3("extents", extents))
    if (e <= 0).any():
        raise ValueError(f"extents must be > 0 meters, got {tuple(e)}.")
    corners = c + 0.5 * e * (np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij"))
                             .reshape(3, 8).T)
    faces = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
             [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
    return MeshItem(corners, np.array(faces), _rgb("color", color), smooth=False, cull_back=True)


def _clip_near(tri: np.ndarray, parent: np.ndarray, near: float) -> tuple[np.ndarray, np.ndarray]:
    """Clip (T, 3, 3) camera-space triangles against z = near; pieces keep their parent face."""
    behind = tri[:, :, 2] < near
    count = behind.sum(1)
    tris, parents = [tri[count == 0]], [parent[count == 0]]
    for n in (1, 2):
        sel = count == n
        if not sel.any():
            continue
        odd = np.argmax(behind[sel] if n == 1 else ~behind[sel], axis=1)  # the lone vertex first
        order = (odd[:, None] + np.arange(3)) % 3
        a, b, c = np.moveaxis(np.take_along_axis(tri[sel], order[:, :, None], axis=1), 1, 0)
        ab = a + (b - a) * ((near - a[:, 2]) / (b[:, 2] - a[:, 2]))[:, None]
        ac = a + (c - a) * ((near - a[:, 2]) / (c[:, 2] - a[:, 2]))[:, None]
        if n == 1:  # a behind: the quad ab, b, c, ac stays
            tris += [np.stack([ab, b, c], 1), np.stack([ab, c, ac], 1)]
            parents += [parent[sel], parent[sel]]
        else:  # only a in front
            tris.append(np.stack([a, ab, ac], 1))
            parents.append(parent[sel])
    return np.concatenate(tris), np.concatenate(parents)


def _rasterize(tri: np.ndarray, parent: np.ndarray, width: int, height: int,
               focal: float) -> np.ndarray:
    """Z-buffer of (T, 3, 3) camera-space triangles (z >= near) with (T,) face ids -> (H*W,)
    int64 keys ``(2^31 - 1 - bits(float32 1/z)) << 32 | face``, ``_EMPTY`` where uncovered.

    Scan conversion without a per-triangle loop: every (triangle, pixel row) pair of each box
    gets its span of covered pixel centres from the three barycentric edge functions at once,
    and the spans are expanded to pixels with ``np.repeat``."""
    zbuf = np.full(width * height, _EMPTY, dtype=np.int64)
    tri = tri.astype(np.float64)
    inv_z = [1.0 / tri[:, i, 2] for i in range(3)]
    x = [focal * tri[:, i, 0] * inv_z[i] + width / 2.0 for i in range(3)]
    y = [focal * tri[:, i, 1] * inv_z[i] + height / 2.0 for i in range(3)]
    # Pixel boxes (reductions over a list of columns: far faster than .min(axis=1) on (T, 3)).
    x0 = np.clip(np.ceil(np.minimum.reduce(x) - 0.5), 0, width)
    x1 = np.clip(np.floor(np.maximum.reduce(x) - 0.5), -1, width - 1)
    y0 = np.clip(np.ceil(np.minimum.reduce(y) - 0.5), 0, height).astype(np.int64)
    y1 = np.clip(np.floor(np.maximum.reduce(y) - 0.5), -1, height - 1).astype(np.int64)
    area = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0])  # twice signed area
    ok = np.flatnonzero((np.abs(area) > 1e-12) & (x1 >= x0) & (y1 >= y0))
    x, y, inv_z = [v[ok] for v in x], [v[ok] for v in y], [v[ok] for v in inv_z]
    x0, x1, y0, area, parent = x0[ok], x1[ok], y0[ok], area[ok], parent[ok]
    rows = y1[ok] - y0 + 1
    # Barycentric i at pixel centre (u, v) = a_i u + b_i v + c_i; 1/z is the same combination of
    # the vertices' 1/z (perspective-correct depth).
    ea, eb, ec = [], [], []
    for j, k in ((1, 2), (2, 0), (0, 1)):
        ea.append((y[j] - y[k]) / area)
        eb.append((x[k] - x[j]) / area)
        ec.append(-(ea[-1] * x[j] + eb[-1] * y[j]))
    da, db, dc = (sum(e[i] * inv_z[i] for i in range(3)) for e in (ea, eb, ec))
    ec = [c + _EPS for c in ec]  # tolerance for coverage only, after the depth plane
    # Chunks of faces whose boxes hold at most _CHUNK pixels bound the memory.
    box = np.cumsum((x1 - x0 + 1) * rows)
    if len(box) == 0:
        return zbuf
    ends = np.searchsorted(box, _CHUNK * np.arange(1, int(box[-1]) // _CHUNK + 1))
    start = 0
    for end in np.unique(np.append(ends, len(ok))):
        if end <= start:
            continue
        faces = np.arange(start, end)
        start = faces[-1] + 1
        t = np.repeat(faces, rows[faces])  # one entry per (face, pixel row)
        first = np.cumsum(rows[faces]) - rows[faces]
        row = y0[t] + np.arange(len(t)) - np.repeat(first, rows[faces])
        v = row + 0.5
        lo, hi = x0[t], x1[t]
        for i in range(3):  # a u + r >= 0 bounds u from below (a > 0) or above (a < 0)
            a, r = ea[i][t], eb[i][t] * v + ec[i][t]
            with np.errstate(divide="ignore", invalid="ignore"):
                bound = -r / a
            lo = np.where(a > 0, np.maximum(lo, np.ceil(bound - 0.5)), lo)
            hi = np.where(a < 0, np.minimum(hi, np.floor(bound - 0.5)), hi)
            hi = np.where((a == 0) & (r < 0), -1.0, hi)
        span = np.maximum(hi - lo + 1, 0).astype(np.int64)
        keep = np.flatnonzero(span)  # rows with pixels; per-row bases, then one add per pixel
        if len(keep) == 0:
            continue
        span, t, lo = span[keep], t[keep], lo[keep]
        pix0 = row[keep] * width + lo.astype(np.int64)
        iz0 = (da[t] * (lo + 0.5) + db[t] * v[keep] + dc[t]).astype(np.float32)
        step = da[t].astype(np.float32)
        pair = np.repeat(np.arange(len(t)), span)
        k = np.arange(len(pair)) - np.repeat(np.cumsum(span) - span, span)
        iz = iz0[pair] + step[pair] * k.astype(np.float32)
        bits = np.maximum(iz, np.float32(1e-30)).view(np.int32).astype(np.int64)
        key = (0x7FFFFFFF - bits) << 32
        key |= parent[t][pair]
        np.minimum.at(zbuf, pix0[pair] + k, key)
    return zbuf


def _ground(ground: Ground, cam: Camera, sx: np.ndarray, sy: np.ndarray, light: Light,
            light_cam: np.ndarray, bg: np.ndarray, image: np.ndarray) -> np.ndarray:
    """Ray-cast the ground into planar ``image`` (3, H*W) for ray slopes sx (W,), sy (H,) (camera
    rays (sx, sy, 1)); returns the (H*W,) camera depth of the ground, inf where it is missed."""
    rot = cam.rotation().astype(np.float32)
    pos = np.asarray(cam.position, dtype=np.float32)
    rx, ry, rz = ((rot[0, i] * sx[None, :] + rot[1, i] * sy[:, None] + rot[2, i]).ravel()
                  for i in range(3))
    drop = np.float32(ground.height) - pos[2]
    centre = np.asarray(cam.target[:2] if ground.center is None else ground.center, np.float32)
    # Beyond t_far every hit lies past the fade radius: capping t there keeps hx, hy bounded.
    t_far = 2.0 * (ground.radius + float(np.hypot(*(pos[:2] - centre)))) + abs(float(drop))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = drop / rz
    miss = ~(t > cam.near)
    t[miss] = 0.0
    np.minimum(t, np.float32(t_far), out=t)
    hx, hy = pos[0] + t * rx, pos[1] + t * ry
    # Checker parity: floor through a positive offset and a truncating cast.
    inv, off = np.float32(1.0 / ground.tile), np.float32(2 * int(t_far / ground.tile) + 2)
    parity = (hx * inv + off).astype(np.int32)
    parity += (hy * inv + off).astype(np.int32)
    parity = (parity & 1).astype(np.float32) - np.float32(0.5)
    # Contrast fades where a pixel's footprint (t^2 |ray|^2 / (f |drop|)) nears half a tile.
    ray2 = (sx[None, :] ** 2 + sy[:, None] ** 2 + 1.0).ravel()
    k = np.float32(2.0 / (cam.focal * max(abs(float(drop)), 1e-6) * ground.tile))
    contrast = np.clip(1.0 - t * t * ray2 * k, 0.0, 1.0)
    hx, hy = hx - centre[0], hy - centre[1]
    fade = np.clip(np.sqrt(hx * hx + hy * hy) * np.float32(2.0 / ground.radius) - 1.0, 0.0, 1.0)
    fade[miss] = 1.0
    nz = 1.0 if cam.position[2] >= ground.height else -1.0
    l_world_z = float(rot[:, 2] @ light_cam)
    shade = min(1.0, light.ambient * (1.0 + 0.15 * nz) + light.diffuse * max(0.0, nz * l_world_z))
    c0, c1 = (np.asarray(c, dtype=np.float32) * shade for c in ground.colors)
    # colour = mid + (parity - .5) * contrast * (c1 - c0), faded toward the background
    keep = parity * contrast * (1.0 - fade)
    mid = 0.5 * (c0 + c1)
    for ch in range(3):
        np.multiply(fade, bg[ch] - mid[ch], out=image[ch])
        image[ch] += mid[ch]
        image[ch] += keep * (c1[ch] - c0[ch])
    t[miss] = np.inf
    return t


def _cross(a: list[np.ndarray], b: list[np.ndarray]) -> list[np.ndarray]:
    """Cross product of vectors stored as [x, y, z] component arrays."""
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _face_table(meshes: list[MeshItem], cam: Camera) -> tuple[np.ndarray, ...]:
    """Concatenate ``meshes`` in camera space -> (T, 3, 3) float32 triangles, (T,) front-facing,
    (T,) cull flags and a (28, T) float32 shading table: rows 0-8 the barycentric linear forms
    A, B, C of each face, 9-17 its corner unit normals, 18-26 its corner colours, 27 +1 for
    front faces and -1 for back faces (normals are flipped to face the viewer). Work is done on
    component arrays: far faster in numpy than (T, 3) rows."""
    rot, pos = cam.rotation(), np.asarray(cam.position)
    count = sum(len(m.faces) for m in meshes)
    tri = np.empty((count, 3, 3), dtype=np.float32)
    table = np.empty((28, count), dtype=np.float32)
    front, cull = np.empty(count, dtype=bool), np.empty(count, dtype=bool)
    o = 0
    for m in meshes:
        sl, n_v = slice(o, o + len(m.faces)), len(m.vertices)
        o += len(m.faces)
        verts = ((m.vertices - pos) @ rot.T).astype(np.float32).T.copy()  # (3, N)
        fc = m.faces.T.copy()  # (3, M): corner c of every face
        p = [[np.take(verts[k], fc[c]) for k in range(3)] for c in range(3)]  # p[corner][axis]
        for c in range(3):
            for k in range(3):
                tri[sl, c, k] = p[c][k]
        e1 = [p[1][k] - p[0][k] for k in range(3)]
        e2 = [p[2][k] - p[0][k] for k in range(3)]
        area_n = _cross(e1, e2)  # outward for counter-clockwise faces, length 2 * area
        front[sl] = area_n[0] * p[0][0] + area_n[1] * p[0][1] + area_n[2] * p[0][2] < 0
        cull[sl] = m.cull_back
        to_v0 = [-v for v in p[0]]
        table[0:3, sl], table[3:6, sl] = _cross(e2, to_v0), _cross(to_v0, e1)
        table[6:9, sl] = [-v for v in area_n]
        if m.smooth:  # area-weighted vertex normals
            normal = [sum(np.bincount(fc[c], area_n[k], n_v) for c in range(3)) for k in range(3)]
        else:
            normal = area_n
        inv = 1.0 / np.maximum(np.sqrt(sum(v * v for v in normal)), 1e-20)
        normal = [(v * inv).astype(np.float32) for v in normal]
        for c in range(3):
            table[9 + 3 * c:12 + 3 * c, sl] = ([np.take(v, fc[c]) for v in normal] if m.smooth
                                               else normal)
            if m.color.ndim == 1:
                table[18 + 3 * c:21 + 3 * c, sl] = m.color[:, None]
            else:
                table[18 + 3 * c:21 + 3 * c, sl] = np.take(m.color, fc[c], axis=0).T
        table[27, sl] = np.where(front[sl], 1.0, -1.0)
    return tri, front, cull, table


def _shade(rows: np.ndarray, sx: np.ndarray, sy: np.ndarray, light: Light, light_cam: np.ndarray,
           up_cam: np.ndarray) -> np.ndarray:
    """(28, P) gathered table rows and (P,) ray slopes (rays (sx, sy, 1)) -> (3, P) colours."""
    def lin(o: int) -> np.ndarray:
        return rows[o] * sx + rows[o + 1] * sy + rows[o + 2]
    det = lin(6)
    det[np.abs(det) < 1e-30] = 1e-30
    b1, b2 = np.clip(lin(0) / det, 0, 1), np.clip(lin(3) / det, 0, 1)
    b0 = np.clip(1.0 - b1 - b2, 0, 1)
    s = np.maximum(b0 + b1 + b2, 1e-12)
    b0, b1, b2 = b0 / s, b1 / s, b2 / s
    n = [b0 * rows[9 + i] + b1 * rows[12 + i] + b2 * rows[15 + i] for i in range(3)]
    inv = rows[27] / np.maximum(np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]), 1e-12)
    n_light = sum(n[i] * float(light_cam[i]) for i in range(3)) * inv
    n_up = sum(n[i] * float(up_cam[i]) for i in range(3)) * inv
    shade = light.ambient * (1.0 + 0.15 * n_up) + light.diffuse * np.maximum(n_light, 0.0)
    return np.stack([(b0 * rows[18 + i] + b1 * rows[21 + i] + b2 * rows[24 + i]) * shade
                     for i in range(3)])


def render(meshes: Sequence[MeshItem], camera: Camera, *, light: Light | None = None,
           background: Any = (1.0, 1.0, 1.0), ground: Ground | None = None,
           supersample: int = 1) -> np.ndarray:
    """Render ``meshes`` seen from ``camera`` -> (H, W, 3) uint8 RGB image.

    Args:
        meshes: MeshItem list (world meters, z-up); order does not matter (z-buffered).
        camera: the view; H, W = camera.height, camera.width.
        light: directional + ambient light; default ``Light()`` (follows the camera).
        background: RGB in [0, 1] where nothing is drawn.
        ground: draw this ground plane (checkerboard); None draws none.
        supersample: render at this factor (1-4) and box-filter down (anti-aliasing).
    """
    if not all(isinstance(m, MeshItem) for m in meshes):
        raise ValueError("meshes must be a list of MeshItem; wrap arrays as MeshItem(vertices, "
                         "faces, color).")
    if supersample not in (1, 2, 3, 4):
        raise ValueError(f"supersample must be 1, 2, 3 or 4, got {supersample}.")
    light = Light() if light is None else light
    bg = np.asarray(_rgb("background", background), dtype=np.float32)
    cam = replace(camera, width=camera.width * supersample, height=camera.height * supersample)
    width, height, focal = cam.width, cam.height, cam.focal
    light_cam = light.camera_direction(cam)
    sx = ((np.arange(width) + 0.5 - width / 2) / focal).astype(np.float32)
    sy = ((np.arange(height) + 0.5 - height / 2) / focal).astype(np.float32)
    meshes = [m for m in meshes if len(m.faces)]
    zbuf = np.full(width * height, _EMPTY, dtype=np.int64)
    if meshes:
        tri, front, cull, table = _face_table(meshes, cam)
        keep = np.flatnonzero(front | ~cull)
        zbuf = _rasterize(*_clip_near(tri[keep], keep, cam.near), width, height, focal)
    covered = np.flatnonzero(zbuf != _EMPTY)
    image = np.empty((3, width * height), dtype=np.float32)
    image[:] = bg[:, None]
    if ground is not None:
        g_depth = _ground(ground, cam, sx, sy, light, light_cam, bg, image)
        if len(covered):
            iz = (0x7FFFFFFF - (zbuf[covered] >> 32)).astype(np.int32).view(np.float32)
            covered = covered[iz * g_depth[covered] > 1.0]  # the mesh is nearer
    if len(covered):
        rows, cols = np.divmod(covered, width)
        face_rows = np.take(table, zbuf[covered] & 0xFFFFFFFF, axis=1)
        image[:, covered] = _shade(face_rows, sx[cols], sy[rows], light, light_cam,
                                   cam.rotation()[:, 2])
    image = image.reshape(3, height, width)
    if supersample > 1:
        s = supersample
        image = image.reshape(3, camera.height, s, camera.width, s).mean((2, 4))
    np.clip(image, 0.0, 1.0, out=image)
    image *= 255.0
    image += 0.5
    return np.ascontiguousarray(image.astype(np.uint8).transpose(1, 2, 0))
