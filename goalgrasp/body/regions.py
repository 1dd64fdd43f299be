"""Named vertex regions of a body backend (DESIGN §4), computed by a documented procedure.

The procedure (deterministic; the same for every backend, given its part map):

1. Each vertex belongs to the part of the joint with its largest skinning weight.
2. ``right_hand`` / ``left_hand``: the vertices of the hand parts (wrist, palm, fingers);
   ``right_fingers``: per finger (thumb, index, middle, ring, pinky) the right-hand vertices
   of that finger's joints.
3. ``right_sole`` / ``left_sole``: foot vertices no higher than 2 cm above the foot's lowest
   rest vertex whose normal points down (z < -0.5).
4. ``head_pair``: (back, front) of the head, on the horizontal slice through the middle of the
   head part, both within 1 cm of the body's sagittal plane; front is the most forward (-y).
5. ``right_hand_sample``: 99 right-hand vertices by farthest-point sampling (FPS) seeded at the
   vertex nearest the hand's centroid.
6. ``body_sample``: 400 vertices, FPS within each part with fixed counts weighted towards
   where interaction happens (:data:`BODY_SAMPLE_COUNTS`); the right-hand share is
   ``right_hand_sample`` itself.

Regions are computed on the backend's default shape in the rest pose and cached on disk keyed
by a hash of the inputs (see :func:`load_or_compute_regions`).
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import torch

from goalgrasp._atomic import atomic_path

__all__ = [
    "VertexRegions",
    "BODY_SAMPLE_COUNTS",
    "FINGERS",
    "compute_regions",
    "load_or_compute_regions",
    "farthest_point_sampling",
    "cache_dir",
]

FINGERS = ("thumb", "index", "middle", "ring", "pinky")

#: Vertices per part in the ~400-vertex body sample (sums to 400).
BODY_SAMPLE_COUNTS = {
    "right_hand": 99,
    "left_hand": 50,
    "right_foot": 30,
    "left_foot": 30,
    "head": 30,
    "right_forearm": 25,
    "left_forearm": 25,
    "body": 111,
}

REGIONS_VERSION = 1


def cache_dir() -> Path:
    """Folder for goalgrasp's caches: ``$GOALGRASP_CACHE_DIR`` or ``~/.cache/goalgrasp``."""
    return Path(os.environ.get("GOALGRASP_CACHE_DIR", Path.home() / ".cache" / "goalgrasp"))


@dataclass
class VertexRegions:
    """Vertex index sets of one backend's mesh (LongTensors of vertex ids).

    Attributes:
        body_sample: (400,) interaction-weighted sample over the whole body.
        right_hand_sample: (99,) sample of the right hand (palm and fingers).
        right_hand: all right-hand vertices (palm and fingers).
        left_hand: all left-hand vertices.
        right_sole, left_sole: sole vertices of each foot.
        right_foot, left_foot: all vertices of each foot.
        head_pair: (2,) back and front of the head; head direction = v[front] - v[back].
        right_fingers: per finger of :data:`FINGERS`, its right-hand vertices.
    """

    body_sample: torch.Tensor
    right_hand_sample: torch.Tensor
    right_hand: torch.Tensor
    left_hand: torch.Tensor
    right_sole: torch.Tensor
    left_sole: torch.Tensor
    right_foot: torch.Tensor
    left_foot: torch.Tensor
    head_pair: torch.Tensor
    right_fingers: dict[str, torch.Tensor]

    @property
    def soles(self) -> torch.Tensor:
        """Both soles' vertices, right then left."""
        return torch.cat([self.right_sole, self.left_sole])

    def to_dict(self) -> dict[str, list[int]]:
        """Plain lists, for JSON and checkpoints."""
        out: dict[str, list[int]] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, dict):
                for finger, ids in value.items():
                    out[f"right_fingers.{finger}"] = ids.tolist()
            else:
                out[f.name] = value.tolist()
        return out

    @classmethod
    def from_dict(cls, data: dict[str, list[int]]) -> VertexRegions:
        fingers = {f: torch.tensor(data[f"right_fingers.{f}"], dtype=torch.long) for f in FINGERS}
        kwargs = {
            f.name: torch.tensor(data[f.name], dtype=torch.long)
            for f in fields(cls)
            if f.name != "right_fingers"
        }
        return cls(right_fingers=fingers, **kwargs)

    def same_as(self, other: VertexRegions) -> bool:
        """True when both hold identical index sets (e.g. checkpoint vs. backend)."""
        return self.to_dict() == other.to_dict()


def farthest_point_sampling(points: np.ndarray, count: int, start: int) -> np.ndarray:
    """Indices of ``count`` points chosen greedily farthest from those already chosen.

    Args:
        points: (N, 3) positions.
        count: how many to choose (at most N).
        start: index of the first point.
    Returns:
        (count,) int64 indices into ``points``, ``start`` first.
    """
    n = points.shape[0]
    if count > n:
        raise ValueError(f"cannot sample {count} points from {n}.")
    chosen = np.empty(count, dtype=np.int64)
    chosen[0] = start
    dist = np.linalg.norm(points - points[start], axis=1)
    for i in range(1, count):
        chosen[i] = int(np.argmax(dist))
        dist = np.minimum(dist, np.linalg.norm(points - points[chosen[i]], axis=1))
    return chosen


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    tri = vertices[faces]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_n)
    return normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)


def _fps_in(vertices: np.ndarray, ids: np.ndarray, count: int) -> np.ndarray:
    pts = vertices[ids]
    start = int(np.argmin(np.linalg.norm(pts - pts.mean(0), axis=1)))
    return ids[farthest_point_sampling(pts, count, start)]


def compute_regions(
    rest_vertices: np.ndarray,
    faces: np.ndarray,
    skin_weights: np.ndarray,
    skin_indices: np.ndarray,
    joint_names: list[str],
    part_joints: dict[str, list[str]],
) -> VertexRegions:
    """Regions by the procedure in the module docstring.

    Args:
        rest_vertices: (V, 3) rest-pose vertices in the canonical frame (z-up, facing -y).
        faces: (F, 3) triangles.
        skin_weights, skin_indices: (V, K) sparse skinning weights and their joints.
        joint_names: (J,) names.
        part_joints: joint names per part. Required parts: ``right_hand``, ``left_hand``,
            ``right_foot``, ``left_foot``, ``head``, ``right_forearm``, ``left_forearm`` and
            ``right_<finger>`` for each finger of :data:`FINGERS`. Other joints are "body".
    """
    required = [p for p in BODY_SAMPLE_COUNTS if p != "body"] + [f"right_{f}" for f in FINGERS]
    missing = [p for p in required if p not in part_joints]
    if missing:
        raise ValueError(f"part_joints lacks the parts {missing}; required: {required}")
    dominant = skin_indices[np.arange(len(skin_indices)), np.argmax(skin_weights, axis=1)]

    def part_ids(part: str) -> np.ndarray:
        unknown = [j for j in part_joints[part] if j not in joint_names]
        if unknown:
            raise ValueError(f"part {part!r} names unknown joints {unknown}")
        joints = [joint_names.index(j) for j in part_joints[part]]
        return np.flatnonzero(np.isin(dominant, joints))

    parts = {p: part_ids(p) for p in BODY_SAMPLE_COUNTS if p != "body"}
    for p, ids in parts.items():
        if len(ids) < BODY_SAMPLE_COUNTS[p]:
            raise ValueError(f"part {p!r} has {len(ids)} vertices, fewer than "
                             f"{BODY_SAMPLE_COUNTS[p]} needed")
    claimed = np.concatenate(list(parts.values()))
    parts["body"] = np.setdiff1d(np.arange(len(rest_vertices)), claimed)

    normals = _vertex_normals(rest_vertices, faces)

    def sole(foot: np.ndarray) -> np.ndarray:
        z = rest_vertices[foot, 2]
        return foot[(z <= z.min() + 0.02) & (normals[foot, 2] < -0.5)]

    head = parts["head"]
    hz = rest_vertices[head, 2]
    z_mid = 0.5 * (hz.min() + hz.max())
    band = head[(np.abs(rest_vertices[head, 2] - z_mid) < 0.01)
                & (np.abs(rest_vertices[head, 0]) < 0.01)]
    if len(band) < 2:
        raise ValueError("cannot find the head's front and back vertices on the mid-plane")
    front = band[np.argmin(rest_vertices[band, 1])]
    back = band[np.argmax(rest_vertices[band, 1])]

    rh_sample = _fps_in(rest_vertices, parts["right_hand"], BODY_SAMPLE_COUNTS["right_hand"])
    samples = [rh_sample] + [
        _fps_in(rest_vertices, parts[p], n) for p, n in BODY_SAMPLE_COUNTS.items()
        if p != "right_hand"
    ]
    rh = parts["right_hand"]
    fingers = {f: np.intersect1d(part_ids(f"right_{f}"), rh) for f in FINGERS}
    t = lambda a: torch.as_tensor(np.asarray(a, dtype=np.int64))  # noqa: E731
    return VertexRegions(
        body_sample=t(np.concatenate(samples)),
        right_hand_sample=t(rh_sample),
        right_hand=t(rh),
        left_hand=t(parts["left_hand"]),
        right_sole=t(sole(parts["right_foot"])),
        left_sole=t(sole(parts["left_foot"])),
        right_foot=t(parts["right_foot"]),
        left_foot=t(parts["left_foot"]),
        head_pair=t([back, front]),
        right_fingers={f: t(ids) for f, ids in fingers.items()},
    )


def load_or_compute_regions(
    backend: str,
    rest_vertices: np.ndarray,
    faces: np.ndarray,
    skin_weights: np.ndarray,
    skin_indices: np.ndarray,
    joint_names: list[str],
    part_joints: dict[str, list[str]],
) -> VertexRegions:
    """:func:`compute_regions`, cached under :func:`cache_dir` keyed by a hash of the inputs."""
    digest = hashlib.sha256()
    for arr in (rest_vertices.astype(np.float32), faces.astype(np.int64),
                skin_weights.astype(np.float32), skin_indices.astype(np.int64)):
        digest.update(np.ascontiguousarray(arr).tobytes())
    digest.update(json.dumps([joint_names, part_joints, REGIONS_VERSION, BODY_SAMPLE_COUNTS],
                             sort_keys=True).encode())
    path = cache_dir() / "regions" / f"{backend}-{digest.hexdigest()[:16]}.json"
    if path.exists():
        try:
            return VertexRegions.from_dict(json.loads(path.read_text()))
        except (ValueError, KeyError, json.JSONDecodeError):
            pass  # a damaged cache entry is recomputed below
    regions = compute_regions(rest_vertices, faces, skin_weights, skin_indices, joint_names,
                              part_joints)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(regions.to_dict()))
    return regions
