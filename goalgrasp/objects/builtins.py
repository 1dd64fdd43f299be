"""Built-in procedural objects, so that the default command needs no mesh file.

Every object is built from revolved profiles or lofted cross-sections, in meters with real-world
sizes, is watertight with outward winding, deterministic (no randomness), and goes through the
same checks and normalisation as a loaded file (:func:`~goalgrasp.objects.mesh.make_object`):
z-up, bottom centre at the origin. A built object is saved in the project's cache
(:func:`~goalgrasp.body.regions.cache_dir` ``/objects``, keyed by a hash of this module's and
``mesh.py``'s source), so later processes read it back without trimesh (0.5 s of start-up).

| name | shape | size (longest side) |
| --- | --- | --- |
| mug | cylindrical cup, 8 cm wide, 9.5 cm tall, 4 mm walls, a handle (genus 1) | 11.5 cm |
| cup | tapered cup without handle, 8 cm wide, 9 cm tall | 9 cm |
| bottle | revolved bottle with shoulder, neck and cap | 25 cm |
| bowl | revolved shell, 6.5 cm tall, 4 mm walls | 14.6 cm |
| box | cereal box 19 x 7 x 27 cm | 27 cm |
| sphere | ball, 7 cm diameter | 7 cm |
| cylinder | can, 6.6 cm wide, 12 cm tall | 12 cm |
| handle | hammer-like tool lying flat: 26 cm handle, 10 cm head | 30 cm |
| wineglass | foot, stem, open bowl | 19 cm |
| banana | curved tapered tube lying flat | 21 cm |
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from functools import cache
from pathlib import Path

import numpy as np

from goalgrasp._atomic import atomic_path
from goalgrasp.body.regions import cache_dir
from goalgrasp.objects import mesh as _mesh_module
from goalgrasp.objects.mesh import ObjectMesh, make_object

__all__ = ["BUILTIN_OBJECTS", "builtin_object", "is_builtin"]

_N_AROUND = 64  # vertices around each revolved ring


def _arc(centre: tuple[float, float], radius: float, a0: float, a1: float, n: int) -> np.ndarray:
    """(n, 2) points (r, z) on a circular arc from angle a0 to a1 (radians), both included."""
    t = np.linspace(a0, a1, n)
    return np.stack([centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)], axis=1)


def _rings_mesh(
    rings: np.ndarray, start: np.ndarray | None, end: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Connect (S, K, 3) closed rings into a tube, closed by optional pole points.

    Returns vertices (V, 3), faces (F, 3) and ``grid`` (S, K) vertex index of ring points;
    a cell (i, k) between rings i, i+1 and ring points k, k+1 gives faces 2*(i*K + k) + {0, 1}
    after the start-pole fan (K faces when ``start`` is given).
    """
    s, k = rings.shape[:2]
    off = 0 if start is None else 1
    grid = off + np.arange(s * k).reshape(s, k)
    nxt = np.roll(grid, -1, axis=1)
    faces = []
    if start is not None:
        faces.append(np.stack([np.zeros(k, np.int64), nxt[0], grid[0]], axis=1))
    a, b, c, d = grid[:-1], nxt[:-1], nxt[1:], grid[1:]
    quads = np.stack([np.stack([a, b, c], -1), np.stack([a, c, d], -1)], axis=2)
    faces.append(quads.reshape(-1, 3))
    verts = [rings.reshape(-1, 3)]
    if start is not None:
        verts.insert(0, np.asarray(start, float)[None])
    if end is not None:
        pole = off + s * k
        faces.append(np.stack([grid[-1], nxt[-1], np.full(k, pole)], axis=1))
        verts.append(np.asarray(end, float)[None])
    return np.concatenate(verts), np.concatenate(faces).astype(np.int64), grid


def _revolve(profile: np.ndarray, n: int = _N_AROUND):
    """Revolve an (r, z) profile running from the axis (r = 0) back to the axis about +z."""
    profile = np.asarray(profile, float)
    if profile[0, 0] != 0.0 or profile[-1, 0] != 0.0:
        raise ValueError("a revolved profile must start and end on the axis (r = 0).")
    t = 2.0 * np.pi * np.arange(n) / n
    inner = profile[1:-1]
    rings = np.stack(
        [inner[:, :1] * np.cos(t), inner[:, :1] * np.sin(t), np.repeat(inner[:, 1:], n, 1)], -1
    )
    start, end = (0.0, 0.0, profile[0, 1]), (0.0, 0.0, profile[-1, 1])
    return _rings_mesh(rings, np.array(start), np.array(end))


def _shell_profile(
    outer: np.ndarray, thickness: float, inner_bottom: float, fillet: float = 0.002
) -> np.ndarray:
    """Profile of an open vessel: ``outer`` (r, z) from the base edge up to the rim, a rounded
    rim of ``thickness``, the inner wall (outer offset inwards), the inner bottom at
    ``inner_bottom``; closed on the axis at both ends."""
    seg = np.diff(outer, axis=0)
    tangent = np.concatenate([seg[:1], seg[:-1] + seg[1:], seg[-1:]])
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    inward = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)  # outer wall normal, to the cavity
    inner = outer + thickness * inward
    keep = inner[:, 1] > inner_bottom + fillet
    inner = inner[keep][::-1]
    top = outer[-1]
    rim_centre = (top[0] + thickness * inward[-1, 0] / 2, top[1] + thickness * inward[-1, 1] / 2)
    rim = _arc(rim_centre, thickness / 2, 0.0, np.pi, 9)[1:-1]
    base = _arc((outer[0, 0] - fillet, fillet), fillet, -np.pi / 2, 0.0, 5)
    r_in = inner[-1, 0]
    return np.concatenate(
        [
            [[0.0, 0.0]],
            base,
            outer,
            rim,
            inner,
            [[r_in - fillet, inner_bottom]],
            [[0.0, inner_bottom]],
        ]
    )


def _superellipse_ring(
    centre: np.ndarray, u: np.ndarray, v: np.ndarray, a: float, b: float, power: float, k: int
) -> np.ndarray:
    """(k, 3) ring: superellipse with half-axes a (along u) and b (along v) about ``centre``."""
    t = 2.0 * np.pi * np.arange(k) / k
    c, s = np.cos(t), np.sin(t)
    cu = np.sign(c) * np.abs(c) ** (2.0 / power)
    sv = np.sign(s) * np.abs(s) ** (2.0 / power)
    return centre + a * cu[:, None] * u + b * sv[:, None] * v


def _mug():
    """A revolved open cup; two 4 x 4-cell holes are cut in its outer wall at theta = 0
    (z = 7.25 and 2.75 cm) and joined by a swept tube (a half-ellipse reaching 3 cm out, its
    cross-section blending from the holes' outline to a 15 x 11 mm ellipse), so that the
    result is one manifold of genus 1 with a finger-wide gap behind the handle."""
    radius, height, wall = 0.04, 0.095, 0.004
    zs = np.arange(0.0025, height - wall / 2 + 1e-9, 0.0025)
    outer = np.stack([np.full_like(zs, radius), zs], axis=1)
    profile = _shell_profile(outer, wall, inner_bottom=0.008)
    verts, faces, grid = _revolve(profile)
    n = _N_AROUND
    first_wall = 5  # profile row of outer[0] is 6 (pole, base[0..4]) -> grid row 5
    w, h = 4, 4
    holes, drop = [], np.zeros(len(faces), bool)
    for zc in (0.0725, 0.0275):
        row0 = first_wall + int(round(zc / 0.0025)) - 1 - h // 2
        cols = [(-w // 2 + j) % n for j in range(w + 1)]
        rows = list(range(row0, row0 + h + 1))
        for i in rows[:-1]:
            for kk in cols[:-1]:
                cell = n + 2 * (i * n + kk)  # the start-pole fan has n faces
                drop[cell : cell + 2] = True
        loop = [grid[rows[0], c] for c in cols] + [grid[r, cols[-1]] for r in rows[1:]]
        loop += [grid[rows[-1], c] for c in cols[-2::-1]] + [
            grid[r, cols[0]] for r in rows[-2:0:-1]
        ]
        holes.append(np.array(loop))  # boundary loop of the removed cells
    faces = faces[~drop]
    top, bottom = holes
    local_top = verts[top] - verts[top].mean(0)
    local_bottom = verts[bottom] - verts[bottom].mean(0)
    local_bottom[:, 2] *= -1.0  # the tube frame's "up" axis is -z at the bottom end
    match = [int(np.argmin(np.linalg.norm(local_bottom[:, 1:] - p[1:], axis=1))) for p in local_top]
    bottom = bottom[match]
    p_top, p_bottom = verts[top].mean(0), verts[bottom].mean(0)
    x0, zc, half, reach = p_top[0], (p_top[2] + p_bottom[2]) / 2, (p_top[2] - p_bottom[2]) / 2, 0.03
    phi = np.arctan2(local_top[:, 2], local_top[:, 1])
    new_rings = []
    alphas = np.linspace(0.0, np.pi, 33)[1:-1]
    for al in alphas:
        centre = np.array([x0 + reach * np.sin(al), 0.0, zc + half * np.cos(al)])
        tan = np.array([reach * np.cos(al), 0.0, -half * np.sin(al)])
        tan /= np.linalg.norm(tan)
        bi = np.array([0.0, 1.0, 0.0])
        up = np.cross(tan, bi)
        beta = np.clip(min(al, np.pi - al) / (0.3 * np.pi), 0.0, 1.0)
        beta = beta * beta * (3.0 - 2.0 * beta)
        rect = local_top[:, :1] * tan + local_top[:, 1:2] * bi + local_top[:, 2:] * up
        ell = 0.0075 * np.cos(phi)[:, None] * bi + 0.0055 * np.sin(phi)[:, None] * up
        new_rings.append(centre + (1.0 - beta) * rect + beta * ell)
    ring_ids = [top]
    base = len(verts)
    verts = np.concatenate([verts, np.concatenate(new_rings)])
    k = len(top)
    ring_ids += [base + i * k + np.arange(k) for i in range(len(new_rings))]
    ring_ids.append(bottom)
    tube = []
    for r0, r1 in zip(ring_ids[:-1], ring_ids[1:], strict=True):
        a, b = r0, np.roll(r0, -1)
        c, d = np.roll(r1, -1), r1
        tube += [np.stack([a, b, c], 1), np.stack([a, c, d], 1)]
    return verts, np.concatenate([faces, *tube])


def _cup():
    zs = np.linspace(0.003, 0.0885, 30)
    outer = np.stack([0.03 + (0.04 - 0.03) * zs / 0.09, zs], axis=1)
    return _revolve(_shell_profile(outer, 0.003, inner_bottom=0.005))[:2]


def _bowl():
    u = np.linspace(0.0, 1.0, 40)[1:]
    outer = np.stack(
        [0.045 + 0.028 * np.sin(u * np.pi / 2), 0.003 + 0.060 * (1 - np.cos(u * np.pi / 2))], 1
    )
    outer = np.concatenate([[[0.043, 0.0]], outer])
    return _revolve(_shell_profile(outer, 0.004, inner_bottom=0.005))[:2]


def _bottle():
    z_body = np.linspace(0.004, 0.165, 20)
    body = np.stack([np.full_like(z_body, 0.034), z_body], 1)
    u = np.linspace(0.0, 1.0, 14)[1:]
    shoulder = np.stack([0.013 + 0.021 * 0.5 * (1 + np.cos(np.pi * u)), 0.165 + 0.045 * u], 1)
    neck = np.array([[0.013, 0.225], [0.013, 0.232], [0.015, 0.233], [0.015, 0.248]])
    cap = _arc((0.013, 0.248), 0.002, 0.0, np.pi / 2, 4)[1:]
    base = _arc((0.030, 0.004), 0.004, -np.pi / 2, 0.0, 6)[:-1]
    profile = np.concatenate([[[0.0, 0.0]], base, body, shoulder, neck, cap, [[0.0, 0.25]]])
    return _revolve(profile)[:2]


def _cylinder():
    r, h, f = 0.033, 0.12, 0.002
    wall = np.stack([np.full(24, r), np.linspace(f, h - f, 24)], 1)
    profile = np.concatenate(
        [
            [[0.0, 0.0]],
            _arc((r - f, f), f, -np.pi / 2, 0.0, 5)[:-1],
            wall,
            _arc((r - f, h - f), f, 0.0, np.pi / 2, 5)[1:],
            [[0.0, h]],
        ]
    )
    return _revolve(profile)[:2]


def _wineglass():
    z_stem = np.linspace(0.012, 0.085, 12)
    stem = np.stack([np.full_like(z_stem, 0.0045), z_stem], 1)
    u = np.linspace(0.0, 1.0, 30)[1:]
    bowl = np.stack(
        [0.0045 + 0.0385 * np.sin(0.55 * np.pi * u) / np.sin(0.55 * np.pi), 0.085 + 0.105 * u], 1
    )
    profile = _shell_profile(np.concatenate([stem, bowl]), 0.002, inner_bottom=0.097)
    foot = np.concatenate(
        [_arc((0.033, 0.002), 0.002, -np.pi / 2, np.pi / 2, 7), [[0.02, 0.005], [0.008, 0.008]]]
    )
    # Replace the generic base fillet by a wide round foot joining the stem.
    body = profile[6:]
    return _revolve(np.concatenate([[[0.0, 0.0]], foot, body]))[:2]


def _handle():
    k = 48
    _, y, z = np.eye(3)
    stations = [  # (x, half-width along y, half-height along z, superellipse power)
        (0.0, 0.010, 0.012, 2.0),
        (0.003, 0.013, 0.015, 2.0),
        (0.06, 0.012, 0.014, 2.0),
        (0.18, 0.010, 0.012, 2.0),
        (0.255, 0.011, 0.013, 2.0),
        (0.26, 0.011, 0.013, 2.0),
        (0.26, 0.05, 0.015, 8.0),
        (0.28, 0.05, 0.015, 8.0),
        (0.30, 0.05, 0.015, 8.0),
    ]
    dense = [stations[0]]
    for s0, s1 in zip(stations[:-1], stations[1:], strict=True):
        steps = max(1, int(np.ceil((s1[0] - s0[0]) / 0.01)))  # rings at most 1 cm apart
        dense += [
            tuple(np.add(s0, np.multiply(np.subtract(s1, s0), i / steps)))
            for i in range(1, steps + 1)
        ]
    rings = np.stack(
        [_superellipse_ring(np.array([x, 0.0, 0.0]), y, z, a, b, p, k) for x, a, b, p in dense]
    )
    return _rings_mesh(rings, np.array([-0.002, 0.0, 0.0]), np.array([0.30, 0.0, 0.0]))[:2]


def _banana():
    k, n, radius, span = 24, 40, 0.14, np.deg2rad(100.0)
    s = np.linspace(0.0, 1.0, n)
    ang = -span / 2 + span * s
    path = np.stack([radius * np.sin(ang), radius * (1 - np.cos(ang)), np.zeros(n)], 1)
    rings = []
    for i in range(1, n - 1):
        tan = np.array([np.cos(ang[i]), np.sin(ang[i]), 0.0])
        side = np.array([-np.sin(ang[i]), np.cos(ang[i]), 0.0])
        rho = 0.018 * np.sin(np.pi * s[i]) ** 0.5
        rings.append(_superellipse_ring(path[i], side, np.cross(tan, side), rho, rho * 0.9, 2.3, k))
    return _rings_mesh(np.stack(rings), path[0], path[-1])[:2]


def _box():
    import trimesh

    mesh = trimesh.creation.box(extents=(0.19, 0.07, 0.27))
    v, f = mesh.vertices, mesh.faces
    for _ in range(4):  # edges at most 1.7 cm
        v, f = trimesh.remesh.subdivide(v, f)
    return v, f


def _sphere():
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.035)
    return mesh.vertices, mesh.faces


_BUILDERS: dict[str, Callable[[], tuple[np.ndarray, np.ndarray]]] = {
    "mug": _mug,
    "cup": _cup,
    "bottle": _bottle,
    "bowl": _bowl,
    "box": _box,
    "sphere": _sphere,
    "cylinder": _cylinder,
    "handle": _handle,
    "wineglass": _wineglass,
    "banana": _banana,
}

#: Names accepted by :func:`builtin_object`.
BUILTIN_OBJECTS: tuple[str, ...] = tuple(_BUILDERS)


def _cache_path(name: str) -> Path:
    digest = hashlib.sha256(Path(__file__).read_bytes())
    digest.update(Path(_mesh_module.__file__).read_bytes())
    return cache_dir() / "objects" / f"builtin-{name}-{digest.hexdigest()[:16]}.npz"


@cache
def _build(name: str) -> ObjectMesh:
    path = _cache_path(name)
    if path.exists():
        try:
            with np.load(path) as saved:
                return ObjectMesh(name, saved["vertices"], saved["faces"], f"builtin:{name}",
                                  bool(saved["watertight"]))
        except (OSError, KeyError, ValueError):
            pass  # a damaged cache entry is rebuilt below
    vertices, faces = _BUILDERS[name]()
    obj = make_object(vertices, faces, name, source=f"builtin:{name}", units="m")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp, open(tmp, "wb") as out:
            np.savez(out, vertices=obj.vertices, faces=obj.faces, watertight=obj.watertight)
    except OSError:
        pass  # a read-only cache only costs the rebuild next time
    return obj


def is_builtin(name: str) -> bool:
    """True when ``name`` is one of :data:`BUILTIN_OBJECTS` (e.g. to tell a name from a path)."""
    return isinstance(name, str) and name in _BUILDERS


def builtin_object(name: str) -> ObjectMesh:
    """A built-in procedural object in its canonical frame (z-up, meters, bottom centre at 0).

    Args:
        name: one of :data:`BUILTIN_OBJECTS`.

    Raises:
        ValueError: unknown name (the message lists the built-ins).
    """
    if name not in _BUILDERS:
        raise ValueError(
            f"unknown built-in object {name!r}; available: {', '.join(BUILTIN_OBJECTS)}."
        )
    obj = _build(name)
    return ObjectMesh(obj.name, obj.vertices.copy(), obj.faces.copy(), obj.source, obj.watertight)
