"""Posed, batched object surfaces: B canonical objects, each seen through its own pose.

Every optimisation and measurement that meets an object (GNet refinement, finger settling, the
roll-out's reach test, the GNet features, the grasp synthesis, the GNet evaluation) asks the
same question: how far are these world points from item b's object, and where is its nearest
surface point? :class:`PosedSurfaces` answers it once for all of them. It holds, per batch
item, a canonical-frame surface backend (the exact :class:`~goalgrasp.objects.ObjectSurface`
or the faster :class:`~goalgrasp.objects.sdf_grid.SDFGrid`) and that item's (4, 4)
object-to-world pose. The same backend may repeat across items (several grasps of one object,
n samples of one scene): the items that share a backend are queried together, in one call.

Method, per group of items sharing a backend: the points are brought into the object's frame
with the items' own poses (``local = (p - t) R``, computed in the points' dtype), queried
there (in the backend's dtype, on its device), and the offsets rotated back (``o R^T``).
Results come back in the points' dtype, on their device, differentiable w.r.t. the points.

Shapes: ``points`` (B, ..., 3) give (B, ...) distances. A one-item :class:`PosedSurfaces`
broadcasts: any points (..., P, 3) are all measured against its one object (as numpy
broadcasts a batch dimension of 1).

Conventions (DESIGN §2): meters, +z up; poses are rigid object-to-world transforms
(``world = R @ local + t``); signed distances are **negative inside**.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from goalgrasp.objects.sdf_grid import SDFGrid, grid_offsets
from goalgrasp.objects.surface import ObjectSurface

__all__ = ["PosedQuery", "PosedSurfaces", "SurfaceBackend"]

#: A canonical-frame surface a :class:`PosedSurfaces` item can hold.
SurfaceBackend = ObjectSurface | SDFGrid


@dataclass
class PosedQuery:
    """Nearest-surface result of world points (B, ..., 3).

    Attributes:
        offsets: (B, ..., 3) world-frame vectors from each point to the nearest surface point
            of its item's object, meters (exact for an :class:`ObjectSurface`; ``-sd n`` with
            the grid's normal for an :class:`SDFGrid`, :func:`grid_offsets`).
        signed_distances: (B, ...) signed distances, meters, negative inside.
    """

    offsets: torch.Tensor
    signed_distances: torch.Tensor


class PosedSurfaces:
    """B posed objects: a canonical surface backend and an object-to-world pose per item.

    Args:
        surfaces: one backend (:class:`ObjectSurface` or :class:`SDFGrid`, in the object's
            canonical frame) for every item, or a sequence of B backends (the same backend may
            repeat; items sharing one are queried together).
        poses: (B, 4, 4) object-to-world transforms (rigid), or (4, 4) for a single item;
            a tensor or an array (kept as given, cast to the points' dtype and device at each
            query).

    Attributes:
        surfaces: tuple of the B items' backends.
        poses: (B, 4, 4) tensor of the items' poses.
    """

    def __init__(
        self,
        surfaces: SurfaceBackend | Sequence[SurfaceBackend],
        poses: torch.Tensor | np.ndarray,
    ) -> None:
        poses = poses if isinstance(poses, torch.Tensor) else torch.as_tensor(np.asarray(poses))
        if poses.ndim == 2:
            poses = poses[None]
        if poses.ndim != 3 or tuple(poses.shape[1:]) != (4, 4):
            raise ValueError(f"poses must have shape (B, 4, 4) or (4, 4), got "
                             f"{tuple(poses.shape)}.")
        batch = poses.shape[0]
        if isinstance(surfaces, SurfaceBackend):
            surfaces = [surfaces] * batch
        surfaces = tuple(surfaces)
        if len(surfaces) != batch:
            raise ValueError(f"pass one surface or one per pose: got {len(surfaces)} surfaces "
                             f"for {batch} poses.")
        for s in surfaces:
            if not isinstance(s, SurfaceBackend):
                raise TypeError(f"surfaces must be ObjectSurface or SDFGrid, got "
                                f"{type(s).__name__}.")
        self.surfaces = surfaces
        self.poses = poses
        groups: dict[int, list[int]] = {}
        for i, s in enumerate(surfaces):
            groups.setdefault(id(s), []).append(i)
        # (backend, (n,) item indices) per distinct backend, in order of first appearance.
        self._groups = [(surfaces[rows[0]], torch.tensor(rows, device=poses.device))
                        for rows in groups.values()]

    def __len__(self) -> int:
        return len(self.surfaces)

    def __getitem__(self, index: int | slice | Sequence[int] | torch.Tensor) -> PosedSurfaces:
        """The items ``index`` (an int, a slice, or a sequence or tensor of ints) as a new
        :class:`PosedSurfaces` (an int gives a one-item one, which broadcasts)."""
        if isinstance(index, torch.Tensor):
            index = index.cpu()
        rows = torch.arange(len(self))[index].reshape(-1).tolist()
        return PosedSurfaces([self.surfaces[i] for i in rows],
                             self.poses[torch.tensor(rows, dtype=torch.long,
                                                     device=self.poses.device)])

    def _flat(self, points: torch.Tensor) -> torch.Tensor:
        """(B, N, 3) view of ``points`` (module docstring's shape rule)."""
        if not isinstance(points, torch.Tensor):
            raise TypeError(f"points must be a torch.Tensor, got {type(points).__name__}.")
        if points.ndim < 2 or points.shape[-1] != 3:
            raise ValueError(f"points must have shape (B, ..., 3), got {tuple(points.shape)}.")
        if len(self) == 1:
            return points.reshape(1, -1, 3)
        if points.shape[0] != len(self):
            raise ValueError(f"points must have shape ({len(self)}, ..., 3) for {len(self)} posed "
                             f"objects, got {tuple(points.shape)}.")
        return points.reshape(len(self), math.prod(points.shape[1:-1]), 3)

    def _local(self, flat: torch.Tensor, rows: torch.Tensor):
        """The items ``rows``: their points in the object frame (n, N, 3), their rotations
        (n, 3, 3), and ``rows`` on the points' device."""
        sel = rows.to(flat.device)
        pose = self.poses[rows.to(self.poses.device)].to(flat)
        rot, trans = pose[:, :3, :3], pose[:, :3, 3]
        return (flat[sel] - trans[:, None]) @ rot, rot, sel

    def signed_distance(self, points: torch.Tensor, faces: torch.Tensor | None = None
                        ) -> torch.Tensor:
        """(B, ...) signed distances of world ``points`` (B, ..., 3) to each item's object,
        meters, negative inside; differentiable w.r.t. ``points``. ``faces`` (B, ...): the
        triangles of :meth:`nearest_faces` to measure to (exact surfaces; grids ignore it)."""
        flat = self._flat(points)
        flat_faces = None if faces is None else faces.reshape(flat.shape[:2])
        parts, order = [], []
        for surface, rows in self._groups:
            local, _, sel = self._local(flat, rows)
            if flat_faces is None or isinstance(surface, SDFGrid):
                parts.append(_signed(surface, local))
            else:
                parts.append(surface.signed_distance(
                    local.to(surface.device, surface.dtype), flat_faces[sel]).to(local))
            order.append(sel)
        out = flat.new_empty(flat.shape[:2])
        if parts:
            out = out.index_copy(0, torch.cat(order), torch.cat(parts))
        return out.reshape(points.shape[:-1])

    __call__ = signed_distance

    def nearest_faces(self, points: torch.Tensor, near: torch.Tensor | None = None
                      ) -> torch.Tensor:
        """(B, ...) int64 each point's nearest triangle of its item's object (no gradient;
        zeros for SDF grids, which have none); ``near``: the triangles of an earlier call,
        walked from instead of searching (:meth:`ObjectSurface.nearest_faces`)."""
        flat = self._flat(points)
        flat_near = None if near is None else near.reshape(flat.shape[:2])
        out = torch.zeros(flat.shape[:2], dtype=torch.int64, device=flat.device)
        with torch.no_grad():
            for surface, rows in self._groups:
                if isinstance(surface, SDFGrid):
                    continue
                local, _, sel = self._local(flat.detach(), rows)
                start = None if flat_near is None else flat_near[sel]
                found = surface.nearest_faces(local.to(surface.device, surface.dtype), start)
                out[sel] = found.to(out.device)
        return out.reshape(points.shape[:-1])

    def nearest(self, points: torch.Tensor) -> PosedQuery:
        """Offsets to the nearest surface point and signed distances of world ``points``
        (B, ..., 3), see :class:`PosedQuery`; differentiable w.r.t. ``points``."""
        flat = self._flat(points)
        pieces, signed, order = [], [], []
        for surface, rows in self._groups:
            local, rot, sel = self._local(flat, rows)
            off, sd = _offsets(surface, local)
            pieces.append(off @ rot.transpose(1, 2))
            signed.append(sd)
            order.append(sel)
        offsets, sd = torch.empty_like(flat), flat.new_empty(flat.shape[:2])
        if pieces:
            index = torch.cat(order)
            offsets = offsets.index_copy(0, index, torch.cat(pieces))
            sd = sd.index_copy(0, index, torch.cat(signed))
        return PosedQuery(offsets=offsets.reshape(points.shape),
                          signed_distances=sd.reshape(points.shape[:-1]))


def _signed(surface: SurfaceBackend, local: torch.Tensor) -> torch.Tensor:
    """(n, N) signed distances of object-frame points ``local`` (n, N, 3), in their dtype."""
    if isinstance(surface, SDFGrid):
        return surface(local.to(surface.device)).to(local)
    return surface.signed_distance(local.to(surface.device, surface.dtype)).to(local)


def _offsets(surface: SurfaceBackend, local: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Object-frame offsets (n, N, 3) and signed distances (n, N) of ``local`` (n, N, 3)."""
    if isinstance(surface, SDFGrid):
        near = local.to(surface.device)
        return grid_offsets(surface, near).to(local), surface(near).to(local)
    query = surface.nearest(local.to(surface.device, surface.dtype))
    return query.points.to(local) - local, query.signed_distances.to(local)
