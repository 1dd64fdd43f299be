"""Smooth ramps and temporal smoothing of per-frame series, shared by the refinements."""

from __future__ import annotations

import math

import torch

__all__ = ["gaussian_smooth", "smoothstep"]


def gaussian_smooth(x: torch.Tensor, sigma: float) -> torch.Tensor:
    """(B, T) series smoothed along T by a Gaussian of ``sigma`` frames (edges repeated);
    unchanged for ``sigma <= 0``."""
    radius = int(math.ceil(3 * sigma))
    if sigma <= 0 or radius == 0 or x.shape[1] < 2:
        return x
    k = torch.arange(-radius, radius + 1, dtype=x.dtype, device=x.device)
    kernel = torch.exp(-0.5 * (k / sigma) ** 2)
    padded = torch.nn.functional.pad(x[:, None], (radius, radius), mode="replicate")
    return torch.nn.functional.conv1d(padded, (kernel / kernel.sum())[None, None])[:, 0]


def smoothstep(x: torch.Tensor) -> torch.Tensor:
    """``3 x^2 - 2 x^3`` of x clamped to [0, 1]: from 0 to 1 with flat ends."""
    x = x.clamp(0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)
