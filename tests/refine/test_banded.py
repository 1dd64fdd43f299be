"""The block-banded solver gives what a dense solve gives."""

import pytest
import torch

from goalgrasp.refine.banded import band_matvec, band_solve


@pytest.mark.parametrize("frames", [1, 2, 9])
def test_the_banded_solve_matches_a_dense_one(frames):
    torch.manual_seed(0)
    batch, p = 2, 4
    dense = torch.zeros(batch, frames * p, frames * p, dtype=torch.float64)
    blocks = {}
    for t in range(frames):
        for k in (0, 1, 2):
            if t + k < frames:  # block (t + k, t) and its transpose
                b = 0.5 * torch.randn(batch, p, p, dtype=torch.float64)
                if k == 0:
                    b = b @ b.transpose(-1, -2) + 4 * torch.eye(p, dtype=torch.float64)
                blocks[t, k] = b
                dense[:, (t + k) * p:(t + k + 1) * p, t * p:(t + 1) * p] = b
                dense[:, t * p:(t + 1) * p, (t + k) * p:(t + k + 1) * p] = b.transpose(-1, -2)

    def stacked(k):
        if frames - k <= 0:
            return torch.zeros(batch, 0, p, p, dtype=torch.float64)
        return torch.stack([blocks[t, k] for t in range(frames - k)], 1)

    diag, low1, low2 = stacked(0), stacked(1), stacked(2)
    rhs = torch.randn(batch, frames, p, dtype=torch.float64)
    expected = torch.linalg.solve(dense, rhs.reshape(batch, -1, 1)).reshape(rhs.shape)
    assert torch.allclose(band_solve(diag, low1, low2, rhs), expected, atol=1e-10)
    product = band_matvec(diag, low1, low2, rhs)
    assert torch.allclose(product.reshape(batch, -1),
                          (dense @ rhs.reshape(batch, -1, 1))[..., 0], atol=1e-10)
