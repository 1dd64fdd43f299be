"""Symmetric block-banded linear systems (bandwidth two blocks), solved frame by frame.

The Gauss-Newton matrices of the refinements that act on whole motions (foot planting, the
MNet refinement) couple each frame to the two frames either side of it only, through the
second differences of their smoothness terms. Such a matrix is given by its blocks on and below
the diagonal, per motion:

* ``diag`` (B, T, P, P): block (t, t);
* ``low1`` (B, T-1, P, P): block (t+1, t); ``low2`` (B, T-2, P, P): block (t+2, t)
  (the blocks above the diagonal are their transposes).

:func:`band_solve` factorises it by block Cholesky, one frame after the other (no host reads),
in O(T P^3) rather than the dense O(T^3 P^3).
"""

from __future__ import annotations

import torch

__all__ = ["band_matvec", "band_solve"]


def band_matvec(diag: torch.Tensor, low1: torch.Tensor, low2: torch.Tensor, x: torch.Tensor
                ) -> torch.Tensor:
    """(B, T, P) product of the symmetric block-banded matrix (module docstring) with x."""
    y = (diag @ x[..., None])[..., 0]
    y[:, 1:] += (low1 @ x[:, :-1, :, None])[..., 0]
    y[:, :-1] += (low1.transpose(-1, -2) @ x[:, 1:, :, None])[..., 0]
    if low2.shape[1]:
        y[:, 2:] += (low2 @ x[:, :-2, :, None])[..., 0]
        y[:, :-2] += (low2.transpose(-1, -2) @ x[:, 2:, :, None])[..., 0]
    return y


def band_solve(diag: torch.Tensor, low1: torch.Tensor, low2: torch.Tensor, rhs: torch.Tensor
               ) -> torch.Tensor:
    """Solve the symmetric positive definite block-banded system (module docstring) for
    (B, T, P) right-hand sides by block Cholesky: ``L_tt`` from the diagonal block less the
    squares of the factor's two blocks left of it, ``L_t+1,t`` and ``L_t+2,t`` from the
    blocks below it; then a forward and a backward substitution."""
    batch, frames, p_dim = rhs.shape
    eye = torch.eye(p_dim, dtype=rhs.dtype, device=rhs.device).expand(batch, -1, -1)
    inv = [None] * frames                     # L_tt^-1
    sub1 = [None] * frames                    # L_t,t-1
    sub2 = [None] * frames                    # L_t,t-2
    for t in range(frames):
        s = diag[:, t]
        if t >= 1:
            s = s - sub1[t] @ sub1[t].transpose(-1, -2)
        if t >= 2:
            s = s - sub2[t] @ sub2[t].transpose(-1, -2)
        inv[t] = torch.linalg.solve_triangular(torch.linalg.cholesky(s), eye, upper=False)
        if t + 1 < frames:
            e1 = low1[:, t]
            if t >= 1:  # L_t+1,t-1 (set at t-1) times L_t,t-1^T
                e1 = e1 - sub2[t + 1] @ sub1[t].transpose(-1, -2)
            sub1[t + 1] = e1 @ inv[t].transpose(-1, -2)
        if t + 2 < frames:
            sub2[t + 2] = low2[:, t] @ inv[t].transpose(-1, -2)
    y = [None] * frames
    for t in range(frames):
        b = rhs[:, t, :, None]
        if t >= 1:
            b = b - sub1[t] @ y[t - 1]
        if t >= 2:
            b = b - sub2[t] @ y[t - 2]
        y[t] = inv[t] @ b
    x = [None] * frames
    for t in reversed(range(frames)):
        b = y[t]
        if t + 1 < frames:
            b = b - sub1[t + 1].transpose(-1, -2) @ x[t + 1]
        if t + 2 < frames:
            b = b - sub2[t + 2].transpose(-1, -2) @ x[t + 2]
        x[t] = inv[t].transpose(-1, -2) @ b
    return torch.stack(x, 1)[..., 0]
