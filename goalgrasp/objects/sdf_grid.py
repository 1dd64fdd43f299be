"""A sampled signed-distance field for fast queries inside optimisation loops.

:class:`~goalgrasp.objects.surface.ObjectSurface` is exact but costs about 10 µs a point; the
grasp and whole-body solvers query hundreds of thousands of points per step. ``SDFGrid`` samples
the signed distance once on a regular grid around the object and interpolates trilinearly
(``torch.nn.functional.grid_sample``), differentiable w.r.t. the query points.

Grid values: exact (``ObjectSurface.signed_distance``) within ``band`` of the surface; farther
away, the distance to the nearest of dense surface samples, signed by that sample's normal (the
error there is below the sample spacing, where only the sign and rough size matter). Outside
the grid the distance to the grid box is added, so far points read as far and outside.
Conventions: meters, world or object frame as the mesh given, negative inside. To query a
canonical-frame grid with world points through an object's pose, use
:class:`~goalgrasp.objects.posed.PosedSurfaces`.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from scipy.spatial import cKDTree

from goalgrasp.objects.mesh import ObjectMesh, PlacedObject, surface_samples
from goalgrasp.objects.surface import ObjectSurface

__all__ = ["SDFGrid", "box_signed_distance", "grid_offsets"]


class SDFGrid(torch.nn.Module):
    """Trilinear signed-distance grid (buffers move with ``.to()``).

    Args:
        vertices: (V, 3) mesh vertices, meters.
        faces: (F, 3) triangles.
        margin: space around the mesh's bounding box covered by the grid, meters.
        voxel: target voxel size, meters (enlarged so no axis exceeds ``max_cells``).
        max_cells: cap on grid points per axis.
        band: distance from the surface within which grid values are exact, meters.
        surface: an existing :class:`ObjectSurface` of the same mesh to reuse.
    """

    def __init__(
        self,
        vertices: np.ndarray,
        faces: np.ndarray,
        margin: float = 0.05,
        voxel: float = 0.002,
        max_cells: int = 96,
        band: float = 0.012,
        surface: ObjectSurface | None = None,
    ) -> None:
        super().__init__()
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces, dtype=np.int64)
        lo, hi = v.min(0) - margin, v.max(0) + margin
        voxel = max(voxel, float((hi - lo).max()) / (max_cells - 1))
        counts = np.maximum(np.ceil((hi - lo) / voxel).astype(int) + 1, 2)
        hi = lo + (counts - 1) * voxel
        axes = [np.linspace(lo[i], hi[i], counts[i]) for i in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)

        samples, normals, _ = surface_samples(v, f, 40000, seed=0)
        dist, idx = cKDTree(samples).query(grid, workers=-1)
        sign = np.sign(np.einsum("nd,nd->n", grid - samples[idx], normals[idx]))
        values = np.where(sign == 0, 1.0, sign) * dist
        near = dist < band
        surface = surface or ObjectSurface(v, f)
        with torch.no_grad():
            exact = surface.signed_distance(torch.as_tensor(grid[near], dtype=torch.float32))
        values[near] = exact.double().numpy()
        # grid_sample reads volumes as (N, C, D, H, W) with coordinates ordered (x=W, y=H, z=D).
        volume = values.reshape(*counts).transpose(2, 1, 0)[None, None]
        self.register_buffer("volume", torch.as_tensor(np.ascontiguousarray(volume),
                                                       dtype=torch.float32))
        self.register_buffer("lower", torch.as_tensor(lo, dtype=torch.float32))
        self.register_buffer("upper", torch.as_tensor(hi, dtype=torch.float32))
        self.voxel = float(voxel)

    @classmethod
    def from_object(cls, obj: ObjectMesh | PlacedObject, **kwargs) -> SDFGrid:
        """Grid of a canonical :class:`ObjectMesh` or a world-frame :class:`PlacedObject`."""
        return cls(obj.vertices, obj.faces, **kwargs)

    @property
    def device(self) -> torch.device:
        return self.volume.device

    @property
    def dtype(self) -> torch.dtype:
        return self.volume.dtype

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        """Signed distance (..., P) meters at ``points`` (..., P, 3); negative inside."""
        if points.shape[-1] != 3:
            raise ValueError(f"points must have shape (..., 3), got {tuple(points.shape)}.")
        flat = points.reshape(1, -1, 1, 1, 3).to(self.volume.dtype)
        unit = 2.0 * (flat - self.lower) / (self.upper - self.lower) - 1.0
        value = F.grid_sample(self.volume, unit, mode="bilinear", padding_mode="border",
                              align_corners=True).reshape(points.shape[:-1])
        # Beyond the box: add the distance to it, so far points stay far and positive.
        outside = (torch.relu(self.lower - points) + torch.relu(points - self.upper)).norm(dim=-1)
        return value + outside

    signed_distance = forward


def grid_offsets(grid: SDFGrid, points: torch.Tensor) -> torch.Tensor:
    """(..., P, 3) approximate vectors from ``points`` (..., P, 3) to the nearest surface point
    of an :class:`SDFGrid`: ``-sd(p) n(p)``, with ``n`` the unit SDF gradient by central
    differences (held constant) and ``sd`` differentiable in ``points``. Exact for a plane;
    meters, the grid's frame."""
    h = 0.5 * grid.voxel
    with torch.no_grad():
        steps = torch.eye(3, dtype=points.dtype, device=points.device) * h
        probe = points.detach()[..., None, :] + torch.cat([steps, -steps])  # (..., P, 6, 3)
        values = grid(probe.reshape(*points.shape[:-2], -1, 3)).reshape(*points.shape[:-1], 6)
        normal = values[..., :3] - values[..., 3:]
        normal = normal / normal.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    return -grid(points)[..., None].to(points.dtype) * normal


def box_signed_distance(
    points: torch.Tensor, centre: torch.Tensor, size: torch.Tensor
) -> torch.Tensor:
    """Signed distance (..., P) to an axis-aligned box, meters, negative inside.

    Args:
        points: (..., P, 3) query points.
        centre, size: (..., 3) or (3,) the box's centre and side lengths (e.g. a table).
    """
    q = (points - centre).abs() - size / 2
    outside = q.clamp(min=0).norm(dim=-1)
    inside = q.max(dim=-1).values.clamp(max=0)
    return outside + inside
