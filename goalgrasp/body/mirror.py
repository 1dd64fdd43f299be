"""Left-right mirroring of a body: reflections, the vertex mirror map, mirrored poses.

A left-hand motion is the right-hand motion of the mirrored scene, mirrored back (issue 17,
``docs/hands.md``). This module holds the body's part of that:

- :class:`Reflection`: a reflection of the world across a vertical plane (``x -> W x``), e.g.
  :meth:`Reflection.sagittal`, the plane through a standing body's feet along its heading.
- :func:`vertex_mirror_map`: (V,) the mirror twin of every vertex. Every backend's rest frame
  has +x the body's left (``base.py``), so the twin of vertex ``i`` is the vertex nearest to
  its rest position reflected by :data:`REST_MIRROR` (x -> -x). It is computed once per body
  model from its template (the default shape's rest vertices) with a KD-tree, checked (within
  :data:`MIRROR_TOLERANCE_M`, one to one, an involution) and cached on the model. Coincident
  vertices (meshes made of overlapping parts) are told apart by their skinning weights.
- :func:`mirror_pose`: the pose whose skinned vertices are the mirror of a pose's vertices,
  ``v'[map[i]] = W v[i]``: joint ``j`` takes the rotation of its twin ``m(j)`` (``body.roles
  .mirror``) conjugated by ``M = diag(-1, 1, 1)``, ``R'_j = M R_m(j) M`` (the standard
  conjugation for a reflection: axes are mirrored, angles change sign), the root
  ``R'_0 = W R_0 M``, the root position ``t' = W t`` (plus a correction for a root joint off
  the rest frame's centre line, 0 for Anny). Mirroring twice gives the pose back.

Anny's mesh is mirror-symmetric to 1e-7 m for every shape; its rig is too, except the neck
joints, up to 1 mm off the centre line, so mirrored poses skin to the mirrored vertices within
about a millimetre (a quarter of that on average) for strongly bent necks, less for natural
ones. SMPL-X files are checked when the map is first asked for (a one-line ValueError naming the
problem when a model is not symmetric).

Conventions: world frame, meters, +z up; rotations as in ``base.py``.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
import torch

if TYPE_CHECKING:
    from goalgrasp.body.base import BodyModel

__all__ = ["HANDS", "MIRROR_TOLERANCE_M", "REST_MIRROR", "Hand", "Reflection",
           "check_mirror_shape", "hand_regions", "mirror_pose", "mirror_rotations",
           "vertex_mirror_map"]

Hand = Literal["right", "left"]
#: The two grasping hands.
HANDS: tuple[Hand, Hand] = ("right", "left")
#: Largest distance between a reflected rest vertex and its twin, meters.
MIRROR_TOLERANCE_M = 1e-3
#: The rest frame's left-right reflection (x is the body's left).
REST_MIRROR = np.diag([-1.0, 1.0, 1.0])
_NEIGHBOURS = 8
_MAPS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


@dataclass(frozen=True)
class Reflection:
    """The reflection across a vertical plane: ``x -> x - 2 n (n . (x - p))``.

    Attributes:
        normal: (3,) unit horizontal normal of the plane.
        point: (3,) a point of the plane, meters.
    """

    normal: tuple[float, float, float]
    point: tuple[float, float, float]

    def __post_init__(self) -> None:
        n = np.asarray(self.normal, np.float64).reshape(3)
        if abs(n[2]) > 1e-9 or not math.isclose(float(np.linalg.norm(n)), 1.0, abs_tol=1e-9):
            raise ValueError(f"a reflection needs a unit horizontal normal, got {n.tolist()}.")
        object.__setattr__(self, "normal", tuple(float(x) for x in n))
        object.__setattr__(self, "point", tuple(float(x) for x in np.reshape(self.point, 3)))

    @classmethod
    def sagittal(cls, position: Sequence[float], heading: float) -> Reflection:
        """The sagittal plane of a body standing at ``position`` ((x, y) or (x, y, z), meters)
        facing ``heading`` (radians from +x, counter-clockwise): the vertical plane through
        it along its heading; its normal is the body's left."""
        p = np.zeros(3)
        p[:2] = np.asarray(position, np.float64).reshape(-1)[:2]
        return cls((-math.sin(heading), math.cos(heading), 0.0), tuple(p))

    @property
    def linear(self) -> np.ndarray:
        """(3, 3) float64 linear part ``W = I - 2 n n^T`` (a reflection: det -1, W W = I)."""
        n = np.asarray(self.normal)
        return np.eye(3) - 2.0 * np.outer(n, n)

    @property
    def matrix(self) -> np.ndarray:
        """(4, 4) float64 affine matrix of the reflection."""
        out = np.eye(4)
        out[:3, :3] = self.linear
        out[:3, 3] = 2.0 * float(np.dot(self.normal, self.point)) * np.asarray(self.normal)
        return out

    def points(self, x: np.ndarray) -> np.ndarray:
        """Reflected points (..., 3) (numpy; float64 math, the input's float dtype back)."""
        arr = np.asarray(x)
        n, p = np.asarray(self.normal), np.asarray(self.point)
        out = arr - 2.0 * ((arr.astype(np.float64) - p) @ n)[..., None] * n
        return out.astype(arr.dtype if arr.dtype.kind == "f" else np.float64)

    def heading(self, heading: float) -> float:
        """The reflected direction of a heading (radians from +x)."""
        d = self.linear @ np.array([math.cos(heading), math.sin(heading), 0.0])
        return math.atan2(d[1], d[0])

    def yaw(self, yaw: float) -> float:
        """The yaw of a mirrored object: ``W Rz(yaw) M = Rz(yaw')`` (the object's canonical
        mesh mirrored by ``M`` = x -> -x, :func:`goalgrasp.objects.mirror.mirror_object`)."""
        phi = math.atan2(self.normal[1], self.normal[0])
        return math.remainder(2.0 * phi - yaw, 2.0 * math.pi)


def _dense_weights(body: BodyModel) -> np.ndarray:
    weights = body.skin_weights.detach().double().cpu().numpy()
    indices = body.skin_indices.detach().cpu().numpy()
    dense = np.zeros((weights.shape[0], body.num_joints))
    np.add.at(dense, (np.arange(len(weights))[:, None], indices), weights)
    return dense


def _label(body: BodyModel) -> str:
    path = getattr(body, "model_path", None)
    if body.name == "smplx":
        return f"SMPL-X model {getattr(path, 'name', path)}"
    return f"body model {body.name!r}" + (f" ({path})" if path is not None else "")


def vertex_mirror_map(body: BodyModel, tolerance: float = MIRROR_TOLERANCE_M) -> np.ndarray:
    """(V,) int64: each vertex's mirror twin (module docstring), cached per body model.

    Raises:
        ValueError: the template is not mirror-symmetric (one line: how many vertices have no
            twin within ``tolerance``).
    """
    cached = _MAPS.get(body)
    if cached is not None and cached[0] == tolerance:
        return cached[1]
    from scipy.spatial import cKDTree

    with torch.no_grad():
        rest = body.rest(body.default_shape())
    v = rest.vertices[0].detach().double().cpu().numpy()
    count = len(v)
    dist, near = cKDTree(v).query(v @ REST_MIRROR, k=min(_NEIGHBOURS, count),
                                  distance_upper_bound=tolerance)
    dist, near = dist.reshape(count, -1), near.reshape(count, -1)
    ok = np.isfinite(dist)
    lonely = int((~ok.any(1)).sum())
    if lonely:
        raise ValueError(f"{_label(body)} is not mirror-symmetric: {lonely} vertices have no "
                         f"mirror within {tolerance * 1000:g} mm; left-hand grasps need a "
                         "symmetric model")
    rows, cols = np.nonzero(ok)
    cand = near[rows, cols]
    dense = _dense_weights(body)
    twin_weights = dense[:, body.roles.mirror.numpy()]
    cost = dist[rows, cols] / tolerance + np.abs(twin_weights[rows] - dense[cand]).sum(1)
    mirror = np.full(count, -1, np.int64)
    # Greedy symmetric matching, cheapest pairs first (deterministic: ties by index).
    for k in np.lexsort((cand, rows, np.round(cost, 9))):
        i, j = int(rows[k]), int(cand[k])
        if mirror[i] < 0 and mirror[j] < 0:
            mirror[i], mirror[j] = j, i
    unmatched = int((mirror < 0).sum())
    if unmatched:
        raise ValueError(f"{_label(body)} is not mirror-symmetric: {unmatched} vertices have "
                         f"no one-to-one mirror within {tolerance * 1000:g} mm; left-hand "
                         "grasps need a symmetric model")
    _MAPS[body] = (tolerance, mirror)
    return mirror


def check_mirror_shape(body: BodyModel, shape: torch.Tensor,
                       tolerance: float = MIRROR_TOLERANCE_M) -> None:
    """Check that the rest mesh of ``shape`` (1, S) is mirror-symmetric under
    :func:`vertex_mirror_map` (shape spaces need not be: a user's blend shapes may not be).

    Raises:
        ValueError: one line with the largest gap.
    """
    mirror = vertex_mirror_map(body, tolerance)
    with torch.no_grad():
        v = body.rest(shape.to(body.device, body.dtype).reshape(1, -1)).vertices[0]
    v = v.detach().double().cpu().numpy()
    gap = float(np.abs(v[mirror] @ REST_MIRROR - v).max())
    if gap > tolerance:
        raise ValueError(f"{_label(body)} is not mirror-symmetric for this body shape: "
                         f"vertices are up to {gap * 1000:.1f} mm from their mirror (at most "
                         f"{tolerance * 1000:g} mm); left-hand grasps need a symmetric shape")


def hand_regions(body: BodyModel, hand: Hand) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The vertices of the grasping hand and of its fingers.

    Returns:
        ids (K,) LongTensor (the right hand's :attr:`regions.right_hand`, or their mirror
        twins for the left) and finger name -> (n,) LongTensor of those vertices.
    """
    regions = body.regions
    if hand == "right":
        return regions.right_hand, dict(regions.right_fingers)
    if hand != "left":
        raise ValueError(f"hand must be 'right' or 'left', got {hand!r}.")
    twin = torch.as_tensor(vertex_mirror_map(body))
    return twin[regions.right_hand], {f: twin[ids] for f, ids in regions.right_fingers.items()}


def mirror_rotations(rotations: torch.Tensor, joint_mirror: torch.Tensor,
                     reflection: Reflection) -> torch.Tensor:
    """(..., J, 3, 3) local rotations of the mirrored pose (module docstring).

    Args:
        rotations: (..., J, 3, 3) local joint rotations.
        joint_mirror: (J,) each joint's twin (``body.roles.mirror``).
        reflection: the world reflection (it turns the root).
    """
    m = torch.as_tensor(REST_MIRROR, dtype=rotations.dtype, device=rotations.device)
    w = torch.as_tensor(reflection.linear, dtype=rotations.dtype, device=rotations.device)
    out = m @ rotations[..., joint_mirror.to(rotations.device), :, :] @ m
    root = w @ rotations[..., 0, :, :] @ m
    return torch.cat([root[..., None, :, :], out[..., 1:, :, :]], dim=-3)


def mirror_pose(body: BodyModel, rotations: torch.Tensor, translation: torch.Tensor,
                reflection: Reflection, shape: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """The mirrored pose (module docstring): its skinned vertices ``v'`` are ``W v[map]``.

    Args:
        body: the body model (its joint twins and rest root joint).
        rotations: (B, J, 3, 3) local rotations; translation: (B, 3) root positions, meters.
        reflection: the world reflection.
        shape: (1, S) the body's shape (for the root joint's rest position; default: the
            backend's average).
    Returns:
        rotations (B, J, 3, 3) and translation (B, 3), the inputs' dtype and device.
    """
    rot = mirror_rotations(rotations, body.roles.mirror, reflection)
    shp = body.default_shape() if shape is None else shape.reshape(1, -1)
    with torch.no_grad():
        root = body.rest(shp.to(body.device, body.dtype)).joints[0, 0].double().cpu().numpy()
    off = torch.as_tensor(root - REST_MIRROR @ root, dtype=rot.dtype, device=rot.device)
    flat = translation.detach().double().cpu().numpy()
    trans = torch.as_tensor(reflection.points(flat), dtype=translation.dtype,
                            device=translation.device)
    return rot, trans + (rot[..., 0, :, :] @ off[:, None])[..., 0]
