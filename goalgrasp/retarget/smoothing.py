"""Temporal smoothing of a fitted motion: a Gaussian filter over frames on the joint
rotations (unit quaternions, signs made consistent frame to frame, averaged and normalised)
and on the translation. The ends are padded by repeating the first and last frames, so a
still start or end stays still.
"""

from __future__ import annotations

import math

import torch

from goalgrasp.rotation_maps import rotmat_to_unitquat, unitquat_to_rotmat

__all__ = ["gaussian_kernel", "smooth_rotations", "smooth_translation"]


def gaussian_kernel(sigma: float, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """(2r+1,) normalised Gaussian weights, r = ceil(2.5 sigma) frames (sigma in frames)."""
    if not sigma > 0:
        return torch.ones(1, dtype=dtype)
    r = max(1, math.ceil(2.5 * sigma))
    x = torch.arange(-r, r + 1, dtype=dtype)
    k = torch.exp(-0.5 * (x / sigma) ** 2)
    return k / k.sum()


def _filter(x: torch.Tensor, kernel: torch.Tensor) -> torch.Tensor:
    """Filter (T, ...) along time with edge padding."""
    r = (len(kernel) - 1) // 2
    if r == 0 or x.shape[0] < 2:
        return x
    padded = torch.cat([x[:1].expand(r, *x.shape[1:]), x, x[-1:].expand(r, *x.shape[1:])])
    k = kernel.to(x.dtype).reshape(-1, *([1] * (x.dim() - 1)))
    return sum(k[i] * padded[i:i + x.shape[0]] for i in range(len(kernel)))


def smooth_rotations(rotations: torch.Tensor, sigma: float = 1.0) -> torch.Tensor:
    """(T, J, 3, 3) rotations filtered over time (module docstring); sigma in frames."""
    q = rotmat_to_unitquat(rotations)
    # Consistent signs: flip each frame's quaternion towards the previous one.
    sign = torch.ones(q.shape[:-1], dtype=q.dtype)
    dots = (q[1:] * q[:-1]).sum(-1)
    sign[1:] = torch.cumprod(torch.where(dots < 0, -1.0, 1.0).to(q.dtype), dim=0)
    q = _filter(q * sign[..., None], gaussian_kernel(sigma, q.dtype))
    return unitquat_to_rotmat(q / q.norm(dim=-1, keepdim=True))


def smooth_translation(translation: torch.Tensor, sigma: float = 1.0) -> torch.Tensor:
    """(T, 3) positions filtered over time (module docstring); sigma in frames."""
    return _filter(translation, gaussian_kernel(sigma, translation.dtype))
