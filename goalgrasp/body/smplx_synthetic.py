"""Synthetic SMPL-X model files for tests and benchmarks (no licensed data involved).

:func:`write_synthetic_smplx` writes a small ``.npz`` in exactly the layout of the official
SMPL-X files (:mod:`goalgrasp.body.smplx_file`), built from a procedural stick-figure body of
about 1.74 m in SMPL-X's own frame (y-up, facing +z, +x the body's left, meters, T-pose, feet on
y = -1.22, pelvis at (0, -0.35, 0)): elliptical tubes for the trunk and limbs, a lat-long head
sphere with two eyes and a jaw, subdivided boxes for the feet (flat soles), a palm and three
segments per finger. Each primitive is skinned one-hot to its bone and blended linearly towards
the parent (near the bone's start) and the child joint (near its end) over a few centimetres.
Joint regressor rows average vertex rings centred exactly on the joints. Shape blend shapes are
random smooth fields decaying with the component index; pose correctives are random smooth
fields localised to the vertices a joint (or its parent) moves; the hand PCA bases are random
orthonormal matrices. The mesh is not watertight (primitives overlap), which nothing here needs.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from goalgrasp.body.smplx_file import SMPLX_JOINT_NAMES, SMPLX_PARENTS, SMPLX_ROLES

__all__ = ["write_synthetic_smplx", "synthetic_smplx_arrays", "SYNTHETIC_JOINTS"]

_FLOOR = -1.22
_FINGERS = ("index", "middle", "pinky", "ring", "thumb")


def _left_joints() -> dict[str, tuple[float, float, float]]:
    """Joint positions of the centre line and the left side (x > 0), SMPL-X frame, meters."""
    j = {
        "pelvis": (0.0, -0.35, 0.0), "spine1": (0.0, -0.23, 0.0), "spine2": (0.0, -0.08, 0.0),
        "spine3": (0.0, 0.06, 0.0), "neck": (0.0, 0.22, -0.01), "head": (0.0, 0.33, 0.0),
        "jaw": (0.0, 0.345, 0.03),
        "left_eye_smplhf": (0.032, 0.43, 0.08),
        "left_hip": (0.085, -0.43, 0.0), "left_knee": (0.10, -0.79, 0.01),
        "left_ankle": (0.10, -1.14, -0.03), "left_foot": (0.11, -1.19, 0.10),
        "left_collar": (0.07, 0.13, -0.01), "left_shoulder": (0.18, 0.14, -0.02),
        "left_elbow": (0.44, 0.14, -0.035), "left_wrist": (0.69, 0.14, -0.03),
    }
    knuckles = {"index": (0.785, -0.005, (0.035, 0.025, 0.02)),
                "middle": (0.79, -0.025, (0.04, 0.028, 0.022)),
                "ring": (0.785, -0.045, (0.037, 0.026, 0.02)),
                "pinky": (0.775, -0.063, (0.028, 0.02, 0.018))}
    for finger, (x, z, lengths) in knuckles.items():
        for i in range(3):
            j[f"left_{finger}{i + 1}"] = (x + sum(lengths[:i]), 0.135, z)
    d = np.array([1.0, -0.3, 1.2]) / np.linalg.norm([1.0, -0.3, 1.2])
    start = np.array([0.715, 0.125, 0.0])
    for i, offset in enumerate((0.0, 0.035, 0.065)):
        j[f"left_thumb{i + 1}"] = tuple(start + offset * d)
    return j


def _joint_table() -> np.ndarray:
    left = _left_joints()
    out = np.zeros((len(SMPLX_JOINT_NAMES), 3))
    for k, name in enumerate(SMPLX_JOINT_NAMES):
        if SMPLX_ROLES.side_of(k) == "right":  # the left twin mirrored (+x is the left)
            out[k] = np.array(left[SMPLX_ROLES.mirror_name(k)]) * (-1.0, 1.0, 1.0)
        else:
            out[k] = left[name]
    return out


#: (55, 3) designed joint positions (SMPL-X frame, meters); the regressor reproduces them.
SYNTHETIC_JOINTS = _joint_table()


@dataclass
class _Part:
    owner: int
    vertices: np.ndarray  # (n, 3)
    faces: np.ndarray  # (m, 3)
    start: np.ndarray  # bone axis start (the owner joint) and end, for blending
    end: np.ndarray
    child: int | None  # joint blended in near ``end``
    blend_parent: bool
    regress: dict[int, np.ndarray]  # joint -> local vertex ids whose mean is that joint
    euclidean: bool = False  # blend by distance to the ends, not along the axis
    end_ring: np.ndarray | None = None  # local ids of the ring centred on ``end``


def _revolve(origin, axis, ref, heights, ru, rw, sections, caps):
    """Lat-long surface about ``axis``: rings at ``heights`` with elliptical radii, two caps.

    Returns vertices (n*S+2, 3), outward faces, and the ring vertex ids (n, S).
    """
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    u = np.asarray(ref, float) - np.dot(ref, axis) * axis
    u /= np.linalg.norm(u)
    w = np.cross(axis, u)
    phi = 2 * np.pi * np.arange(sections) / sections
    heights, ru, rw = (np.broadcast_to(np.asarray(a, float), (len(heights),))
                       for a in (heights, ru, rw))
    rings = (np.asarray(origin, float) + heights[:, None, None] * axis
             + (ru[:, None] * np.cos(phi))[..., None] * u
             + (rw[:, None] * np.sin(phi))[..., None] * w)
    n, s = len(heights), sections
    verts = np.concatenate([rings.reshape(-1, 3),
                            [origin + caps[0] * axis, origin + caps[1] * axis]])
    ids = np.arange(n * s).reshape(n, s)
    nxt = np.roll(ids, -1, axis=1)
    a, b, c, d = ids[:-1], nxt[:-1], nxt[1:], ids[1:]
    faces = [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)]
    bottom, top = n * s, n * s + 1
    faces.append(np.stack([np.full(s, bottom), nxt[0], ids[0]], -1))
    faces.append(np.stack([np.full(s, top), ids[-1], nxt[-1]], -1))
    return verts, np.concatenate(faces), ids


def _tube(owner, start, end, r0, r1, sections, rings, ref, child=None, rw=None,
          blend_parent=True) -> _Part:
    start, end = np.asarray(start, float), np.asarray(end, float)
    length = float(np.linalg.norm(end - start))
    heights = np.linspace(0.0, length, rings)
    ru = np.linspace(r0, r1, rings)
    verts, faces, ids = _revolve(start, end - start, ref, heights, ru,
                                 ru if rw is None else rw, sections, (0.0, length))
    regress = {owner: np.append(ids[0], len(verts) - 2)}
    return _Part(owner, verts, faces, start, end, child, blend_parent, regress,
                 end_ring=np.append(ids[-1], len(verts) - 1))


def _sphere(owner, centre, radius, sections, rings, blend_from=None) -> _Part:
    theta = np.pi * np.arange(1, rings + 1) / (rings + 1)
    verts, faces, _ = _revolve(centre, (0, 1, 0), (1, 0, 0), -radius * np.cos(theta),
                               radius * np.sin(theta), radius * np.sin(theta), sections,
                               (-radius, radius))
    if blend_from is None:  # the sphere's centre is its joint
        start, regress = np.asarray(centre, float), {owner: np.arange(len(verts))}
    else:  # blended towards the parent from ``blend_from`` (its joint) upwards
        start, regress = np.asarray(blend_from, float), {}
    return _Part(owner, verts, faces, start, start + (0, 2 * radius, 0), None,
                 blend_from is not None, regress)


def _box(owner, lo, hi, subdivisions, end, child=None) -> _Part:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    mesh = trimesh.creation.box(extents=hi - lo,
                                transform=trimesh.transformations.translation_matrix(
                                    (lo + hi) / 2))
    for _ in range(subdivisions):
        mesh = mesh.subdivide()
    return _Part(owner, np.asarray(mesh.vertices), np.asarray(mesh.faces),
                 SYNTHETIC_JOINTS[owner], np.asarray(end, float), child, True, {},
                 euclidean=True)


def _body_parts(detail: int) -> list[_Part]:
    jt, idx = SYNTHETIC_JOINTS, SMPLX_JOINT_NAMES.index
    x_axis, z_axis = (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)
    parts = []

    def tube(name, end, r0, r1, sections, rings, ref=x_axis, child=None, **kw):
        end_pos = jt[idx(end)] if isinstance(end, str) else end
        c = idx(child or end) if (child or isinstance(end, str)) else None
        part = _tube(idx(name), jt[idx(name)], end_pos, r0, r1, sections * detail,
                     rings * detail, ref, child=c, **kw)
        parts.append(part)
        return part

    pelvis = _tube(idx("pelvis"), (0.0, -0.47, 0.0), jt[idx("spine1")], 0.15, 0.15,
                   24 * detail, 5, x_axis, child=idx("spine1"), rw=0.10, blend_parent=False)
    ring = np.argmin(np.abs(pelvis.vertices[:-2:24 * detail, 1] - jt[0, 1]))
    pelvis.regress = {0: np.arange(ring * 24 * detail, (ring + 1) * 24 * detail)}
    parts.append(pelvis)
    tube("spine1", "spine2", 0.15, 0.16, 24, 4, rw=0.10)
    tube("spine2", "spine3", 0.16, 0.17, 24, 4, rw=0.10)
    tube("spine3", "neck", 0.17, 0.16, 24, 4, rw=0.10)
    neck = tube("neck", "head", 0.05, 0.05, 16, 3)
    neck.regress[idx("head")] = neck.end_ring
    parts.append(_sphere(idx("head"), (0.0, 0.42, 0.0), 0.095, 24 * detail, 23 * detail,
                         blend_from=jt[idx("head")]))
    tube("jaw", (0.0, 0.335, 0.085), 0.025, 0.022, 12, 3, blend_parent=False)
    for side, sign in (("left", 1.0), ("right", -1.0)):
        def s(name: str, side: str = side) -> str:
            return f"{side}_{name}"

        parts.append(_sphere(idx(s("eye_smplhf")), jt[idx(s("eye_smplhf"))], 0.012, 8, 5))
        tube(s("collar"), s("shoulder"), 0.05, 0.05, 12, 3, ref=z_axis)
        tube(s("shoulder"), s("elbow"), 0.05, 0.042, 12, 6, ref=z_axis)
        tube(s("elbow"), s("wrist"), 0.04, 0.03, 12, 6, ref=z_axis)
        tube(s("wrist"), (sign * 0.78, 0.135, -0.035), 0.045, 0.045, 12, 4, ref=z_axis,
             rw=0.014)
        for finger in _FINGERS:
            names = [s(f"{finger}{i}") for i in (1, 2, 3)]
            p3, p2 = jt[idx(names[2])], jt[idx(names[1])]
            tip = p3 + (p3 - p2) / np.linalg.norm(p3 - p2) * 0.018
            r = 0.011 if finger == "thumb" else 0.009
            tube(names[0], names[1], r, r * 0.95, 8, 3, ref=(0.0, 1.0, 0.0))
            tube(names[1], names[2], r * 0.95, r * 0.9, 8, 3, ref=(0.0, 1.0, 0.0))
            tube(names[2], tip, r * 0.9, r * 0.8, 8, 3, ref=(0.0, 1.0, 0.0))
        tube(s("hip"), s("knee"), 0.07, 0.05, 16, 8)
        shin = tube(s("knee"), s("ankle"), 0.05, 0.035, 16, 8)
        shin.regress[idx(s("ankle"))] = shin.end_ring
        xa = jt[idx(s("ankle")), 0]
        foot_joint = jt[idx(s("foot"))]
        parts.append(_box(idx(s("ankle")), (xa - 0.045, _FLOOR, -0.09),
                          (xa + 0.045, -1.10, 0.10), 1 + detail, foot_joint,
                          child=idx(s("foot"))))
        toe = _box(idx(s("foot")), (xa - 0.045, _FLOOR, 0.10), (xa + 0.045, -1.17, 0.17),
                   1 + detail, (foot_joint[0], -1.195, 0.17))
        parts.append(toe)
        ball = trimesh.creation.icosahedron()  # hidden in the foot; its centre is the joint
        parts.append(_Part(idx(s("foot")), ball.vertices * 0.015 + foot_joint, ball.faces,
                           toe.start, toe.end, None, True, {idx(s("foot")): np.arange(12)},
                           euclidean=True))
    return parts


def _blend(part: _Part, blend: float = 0.45) -> np.ndarray:
    """(n, 55) skinning weights of one part: one-hot, blended near the bone's two ends."""
    w = np.zeros((len(part.vertices), len(SMPLX_JOINT_NAMES)))
    w[:, part.owner] = 1.0
    axis = part.end - part.start
    length = float(np.linalg.norm(axis))
    if length > 0:
        if part.euclidean:
            from_start = np.linalg.norm(part.vertices - part.start, axis=1)
            from_end = np.linalg.norm(part.vertices - part.end, axis=1)
        else:
            from_start = np.maximum((part.vertices - part.start) @ (axis / length), 0.0)
            from_end = np.maximum(length - from_start, 0.0)
        reach = min(0.04, 0.6 * length)
        parent = SMPLX_PARENTS[part.owner]
        if part.blend_parent and parent >= 0:
            w[:, parent] += blend * np.clip(1.0 - from_start / reach, 0.0, 1.0)
        if part.child is not None:
            w[:, part.child] += blend * np.clip(1.0 - from_end / reach, 0.0, 1.0)
    return w / w.sum(axis=1, keepdims=True)


def _smooth_fields(rng, points, count, amplitude, freq=2.0) -> np.ndarray:
    """(V, 3, count) random smooth vector fields over ``points`` (V, 3)."""
    lin = rng.normal(size=(count, 3, 3)) / np.sqrt(3.0)
    amp = rng.normal(size=(count, 3, 3)) / np.sqrt(3.0)
    freqs = rng.normal(size=(count, 3, 3)) * freq
    phase = rng.uniform(0, 2 * np.pi, size=(count, 3))
    centred = points - points.mean(axis=0)
    waves = np.sin(np.einsum("kab,vb->vka", freqs, centred) + phase)
    fields = np.einsum("kab,vb->vak", lin, centred) + np.einsum("kab,vkb->vak", amp, waves)
    return fields * np.asarray(amplitude)[None, None, :]


def _orthonormal(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(45, 45)))
    return q * np.sign(np.diag(r))[None, :]


def synthetic_smplx_arrays(seed: int = 0, *, detail: int = 1, shape_scale: float = 0.02,
                           pose_scale: float = 1.0) -> dict[str, np.ndarray]:
    """The arrays :func:`write_synthetic_smplx` writes (module docstring), keyed as the file.

    Args:
        seed: seeds the blend shapes, correctives, PCA bases and mean hand poses.
        detail: mesh resolution multiplier (1: 3,330 vertices; 2: 12,438).
        shape_scale: size of the first shape component (meters per unit beta).
        pose_scale: scale of the pose correctives (0: none, pure LBS).
    """
    if isinstance(detail, bool) or not isinstance(detail, int) or detail < 1:
        raise ValueError(f"detail must be a positive int, got {detail!r}.")
    rng = np.random.default_rng(seed)
    parts = _body_parts(detail)
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts])
    verts = np.concatenate([p.vertices for p in parts])
    faces = np.concatenate([p.faces + o for p, o in zip(parts, offsets[:-1], strict=True)])
    weights = np.concatenate([_blend(p) for p in parts])
    num_j = len(SMPLX_JOINT_NAMES)
    regressor = np.zeros((num_j, len(verts)))
    for part, offset in zip(parts, offsets[:-1], strict=True):
        for joint, ids in part.regress.items():
            regressor[joint, ids + offset] = 1.0 / len(ids)
    missing = np.flatnonzero(regressor.sum(axis=1) == 0)
    if missing.size:  # a design error, not a user error
        raise RuntimeError(f"no regressor ring for joints {missing.tolist()}")
    shape_amp = shape_scale / np.sqrt(1.0 + np.arange(300))
    shapedirs = _smooth_fields(rng, verts, 300, shape_amp)
    head = np.isin(np.argmax(weights, axis=1), [15, 22, 23, 24])
    expression = _smooth_fields(rng, verts, 100, 0.003 * np.ones(100), freq=20.0)
    expression *= head[:, None, None]
    local = _smooth_fields(rng, verts, 9 * (num_j - 1), 0.004 * pose_scale * np.ones(486), 8.0)
    moved = weights[:, 1:] + weights[:, [max(p, 0) for p in SMPLX_PARENTS[1:]]]
    posedirs = local * np.repeat(moved, 9, axis=1)[:, None, :]
    kintree = np.stack([np.array(SMPLX_PARENTS, np.int64), np.arange(num_j, dtype=np.int64)])
    kintree[0, 0] = 2**32 - 1  # how the official files store the root's missing parent
    return {
        "v_template": verts,
        "f": faces.astype(np.uint32),
        "J_regressor": regressor,
        "weights": weights,
        "kintree_table": kintree,
        "shapedirs": np.concatenate([shapedirs, expression], axis=2),
        "posedirs": posedirs,
        "hands_componentsl": _orthonormal(rng),
        "hands_componentsr": _orthonormal(rng),
        "hands_meanl": rng.normal(scale=0.2, size=45),
        "hands_meanr": rng.normal(scale=0.2, size=45),
    }


def write_synthetic_smplx(path: str | os.PathLike, seed: int = 0, *, detail: int = 1,
                          shape_scale: float = 0.02, pose_scale: float = 1.0) -> Path:
    """Write a synthetic SMPL-X model file (module docstring) and return its path.

    Same keys, shapes and dtypes as the official ``SMPLX_*.npz`` (float64 arrays, uint32
    faces, int64 kinematic tree with the root's parent stored as 2**32 - 1). Arguments as
    :func:`synthetic_smplx_arrays`; a folder ``path`` gets ``SMPLX_NEUTRAL.npz`` inside it.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "SMPLX_NEUTRAL.npz"
    arrays = synthetic_smplx_arrays(seed, detail=detail, shape_scale=shape_scale,
                                    pose_scale=pose_scale)
    with open(path, "wb") as fh:  # an open file keeps numpy from appending ".npz"
        np.savez(fh, **arrays)
    return path
