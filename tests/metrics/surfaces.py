"""Analytic surfaces for the metric tests (only ``signed_distance``, as SurfaceLike asks)."""

from __future__ import annotations

import numpy as np
import torch


class Sphere:
    """Analytic sphere surface (torch), negative inside."""

    def __init__(self, center: tuple[float, float, float], radius: float) -> None:
        self.center = torch.tensor(center)
        self.radius = radius

    def signed_distance(self, points: torch.Tensor) -> torch.Tensor:
        return (points - self.center.to(points.dtype)).norm(dim=-1) - self.radius


class Box:
    """Axis-aligned box surface centred at the origin, negative inside (numpy out on purpose)."""

    def __init__(self, half: float) -> None:
        self.half = half

    def signed_distance(self, points: torch.Tensor) -> np.ndarray:
        q = points.abs() - self.half
        outside = q.clamp_min(0.0).norm(dim=-1)
        inside = q.max(dim=-1).values.clamp_max(0.0)
        return (outside + inside).numpy()
