"""Basis point set (BPS; Prokudin, Lassner and Romero, ICCV 2019), written for this project.

A fixed set of basis points, uniform in a ball of ``radius`` (0.15 m by default) about the
origin, is placed at a centre (for an object: its bounding-box centre in the world,
:attr:`~goalgrasp.objects.mesh.PlacedObject.centre`). The object feature is, for each basis
point, the distance to the nearest object point (points sampled on its surface); the goal-hand
feature MNet uses is, for each basis point, the offset vector to the nearest target point.

Conventions: meters, world frame (+z up), batch first. The basis is drawn once with a fixed
seed and stored with each checkpoint (``state_dict`` or :meth:`BPSBasis.to_tensor`), because a
network is only valid with the basis it was trained on.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch

from goalgrasp._checks import check_finite, check_shape

__all__ = ["BPSBasis"]

_CHUNK = 1 << 24  # distance-matrix elements per chunk


class BPSBasis(torch.nn.Module):
    """A basis point set: buffers ``points`` (K, 3) meters and ``radius`` (scalar) meters.

    Build with :meth:`create` (random, seeded) or :meth:`from_tensor` (from a checkpoint).
    Encoders accept any device and floating dtype and return results in those of the input.
    """

    def __init__(self, points: torch.Tensor, radius: float) -> None:
        super().__init__()
        check_shape("points", points, ("K", 3))
        if not points.is_floating_point() or len(points) == 0:
            raise ValueError(
                f"points must be a non-empty floating (K, 3) tensor, got {points.dtype} "
                f"with {len(points)} rows."
            )
        check_finite("points", points)
        radius = float(radius)
        if not radius > 0.0:
            raise ValueError(f"radius must be positive (meters), got {radius}.")
        self.register_buffer("points", points.detach().clone())
        self.register_buffer("radius", torch.tensor(radius, dtype=points.dtype))

    @classmethod
    def create(
        cls,
        n_points: int = 1024,
        radius: float = 0.15,
        seed: int = 0,
        dtype: torch.dtype = torch.float32,
    ) -> BPSBasis:
        """``n_points`` basis points uniform in the ball of ``radius`` meters, deterministic per
        ``seed`` (a ``torch.Generator`` drives every draw; computed in float64, then cast)."""
        if isinstance(n_points, bool) or not isinstance(n_points, int) or n_points < 1:
            raise ValueError(f"n_points must be a positive int, got {n_points!r}.")
        if not float(radius) > 0.0:
            raise ValueError(f"radius must be positive (meters), got {radius}.")
        gen = torch.Generator().manual_seed(int(seed))
        direction = torch.randn(n_points, 3, generator=gen, dtype=torch.float64)
        direction = direction / direction.norm(dim=1, keepdim=True).clamp_min(1e-12)
        r = float(radius) * torch.rand(n_points, 1, generator=gen, dtype=torch.float64) ** (1 / 3)
        return cls((direction * r).to(dtype), radius)

    @classmethod
    def from_tensor(cls, points: torch.Tensor, radius: float | None = None) -> BPSBasis:
        """Rebuild a basis from :meth:`to_tensor`'s (K, 3) tensor (radius: the ball's radius,
        default the largest point norm); a wrong shape raises ValueError."""
        check_shape("points", points, ("K", 3))
        if not points.is_floating_point():
            raise ValueError(f"points must be a floating tensor, got {points.dtype}.")
        norm = float(points.detach().norm(dim=1).max()) if len(points) else 0.0
        if radius is None:
            radius = norm
        elif norm > float(radius) * (1 + 1e-5):
            raise ValueError(f"points reach {norm:.4g} m, outside the given radius {radius} m.")
        return cls(points, radius)

    @classmethod
    def from_state_dict(cls, state: Mapping[str, torch.Tensor]) -> BPSBasis:
        """Rebuild a basis of the right size from a :meth:`state_dict`."""
        missing = {"points", "radius"} - set(state)
        if missing:
            raise ValueError(f"BPS state dict lacks {sorted(missing)}; got keys {sorted(state)}.")
        return cls.from_tensor(state["points"], float(state["radius"]))

    def to_tensor(self) -> torch.Tensor:
        """(K, 3) copy of the basis points, meters (store it with a checkpoint)."""
        return self.points.detach().clone()

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])

    def _inputs(self, name: str, points: torch.Tensor, centre: torch.Tensor):
        check_shape(name, points, ("B", "N", 3))
        check_shape("centre", centre, ("B", 3))
        if points.shape[0] != centre.shape[0]:
            raise ValueError(
                f"{name} has batch size {points.shape[0]} but centre has {centre.shape[0]}."
            )
        if points.shape[1] == 0:
            raise ValueError(f"{name} must hold at least one point per batch element (N >= 1).")
        if not points.is_floating_point():
            raise TypeError(f"{name} must be a floating tensor, got {points.dtype}.")
        check_finite(name, points.detach())
        check_finite("centre", centre.detach())
        basis = self.points.to(device=points.device, dtype=points.dtype)
        return points - centre.to(points.dtype)[:, None, :], basis

    @staticmethod
    def _nearest(rel: torch.Tensor, basis: torch.Tensor) -> torch.Tensor:
        """(B, K) index of the nearest of ``rel`` (B, N, 3) for each basis point (no grad)."""
        b, n, _ = rel.shape
        k = basis.shape[0]
        step = max(1, _CHUNK // (k * n))
        out = []
        with torch.no_grad():
            basis2 = (basis * basis).sum(-1)[None, :, None]
            for chunk in rel.detach().split(step):
                d2 = torch.baddbmm(
                    basis2 + (chunk * chunk).sum(-1)[:, None, :],
                    basis.expand(len(chunk), k, 3),
                    chunk.transpose(1, 2),
                    alpha=-2.0,
                )
                out.append(d2.argmin(-1))
        return torch.cat(out)

    def encode_offsets(self, target_points: torch.Tensor, centre: torch.Tensor) -> torch.Tensor:
        """(B, K, 3) vector from each basis point (placed at ``centre``) to its nearest target.

        Args:
            target_points: (B, N, 3) points, meters (e.g. the goal-pose right-hand vertices).
            centre: (B, 3) where the basis is centred, meters (e.g. the object centre).

        Differentiable w.r.t. both inputs (the nearest-point choice itself is not).
        """
        return self._offsets("target_points", target_points, centre)

    def _offsets(self, name: str, points: torch.Tensor, centre: torch.Tensor) -> torch.Tensor:
        rel, basis = self._inputs(name, points, centre)
        idx = self._nearest(rel, basis)
        return rel.gather(1, idx[..., None].expand(-1, -1, 3)) - basis

    def encode_distances(self, object_points: torch.Tensor, centre: torch.Tensor) -> torch.Tensor:
        """(B, K) distance from each basis point (placed at ``centre``) to the nearest object
        point, meters.

        Args:
            object_points: (B, N, 3) points on the object surface, meters.
            centre: (B, 3) where the basis is centred, meters (the object centre).
        """
        return self._offsets("object_points", object_points, centre).norm(dim=-1)

    def forward(self, object_points: torch.Tensor, centre: torch.Tensor) -> torch.Tensor:
        """Same as :meth:`encode_distances`."""
        return self.encode_distances(object_points, centre)
