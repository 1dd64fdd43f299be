"""Building blocks shared by GNet and MNet: the residual block and the 6D rotation form.

**6D rotation form** (Zhou et al., CVPR 2019; DESIGN §2): a rotation matrix R (3, 3) is
written as its first two columns, flattened row by row: ``R[:, :2].reshape(6)`` =
``(R00, R01, R10, R11, R20, R21)``. Back to a matrix by Gram-Schmidt on those two columns
(``roma.special_gramschmidt``), so any 6 numbers (not two parallel vectors) give a rotation.

**Residual block** (DESIGN §7): ``Linear -> BatchNorm -> LeakyReLU(0.2) -> Linear ->
BatchNorm``, plus a skip (identity when the sizes match, else a Linear projection), then
LeakyReLU(0.2) and dropout. A block may also read *extra* features (the network's input
concatenated to the previous block's output, as in GOAL's second block): they enter the first
Linear only; the skip stays the block's main input, so the concatenation costs one matrix.
"""

from __future__ import annotations

import roma
import torch
from torch import nn

__all__ = ["ResBlock", "rotmat_to_6d", "rot6d_to_rotmat"]


def rotmat_to_6d(rotations: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotation matrices -> (..., 6) first two columns, row by row."""
    if rotations.dim() < 2 or tuple(rotations.shape[-2:]) != (3, 3):
        raise ValueError(f"rotations must have shape (..., 3, 3), got {tuple(rotations.shape)}.")
    return rotations[..., :2].reshape(*rotations.shape[:-2], 6)


def rot6d_to_rotmat(rot6d: torch.Tensor) -> torch.Tensor:
    """(..., 6) 6D rotations (see the module docstring) -> (..., 3, 3) rotation matrices."""
    if rot6d.dim() < 1 or rot6d.shape[-1] != 6:
        raise ValueError(f"rot6d must have shape (..., 6), got {tuple(rot6d.shape)}.")
    return roma.special_gramschmidt(rot6d.reshape(*rot6d.shape[:-1], 3, 2), epsilon=1e-8)


class ResBlock(nn.Module):
    """Residual MLP block (module docstring).

    Args:
        in_features: size of the main input (and of the skip).
        out_features: output size.
        extra_features: size of extra inputs concatenated before the first Linear (0: none).
        hidden: size between the two Linears (default ``out_features``).
        dropout: dropout probability after the block (0 disables it).
    """

    def __init__(
        self,
        in_features: int,
        out_features: int,
        extra_features: int = 0,
        hidden: int | None = None,
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        for name, value in (("in_features", in_features), ("out_features", out_features)):
            if value < 1:
                raise ValueError(f"{name} must be >= 1, got {value}.")
        if extra_features < 0 or not 0.0 <= dropout < 1.0:
            raise ValueError(
                f"extra_features must be >= 0 and dropout in [0, 1), got {extra_features} and "
                f"{dropout}."
            )
        hidden = out_features if hidden is None else hidden
        self.in_features, self.extra_features = in_features, extra_features
        self.fc1 = nn.Linear(in_features + extra_features, hidden)
        self.bn1 = nn.BatchNorm1d(hidden)
        self.fc2 = nn.Linear(hidden, out_features)
        self.bn2 = nn.BatchNorm1d(out_features)
        self.skip = (nn.Identity() if in_features == out_features
                     else nn.Linear(in_features, out_features))
        self.act = nn.LeakyReLU(0.2)
        self.drop = nn.Dropout(dropout) if dropout > 0 else nn.Identity()

    def forward(self, x: torch.Tensor, extra: torch.Tensor | None = None) -> torch.Tensor:
        """(B, in_features) [+ (B, extra_features)] -> (B, out_features)."""
        if x.dim() != 2 or x.shape[1] != self.in_features:
            raise ValueError(
                f"ResBlock input must have shape (B, {self.in_features}), got {tuple(x.shape)}."
            )
        if (extra is None) != (self.extra_features == 0):
            raise ValueError(
                f"ResBlock was built with extra_features={self.extra_features}; pass extra "
                "features exactly when that is > 0."
            )
        h = x if extra is None else torch.cat([x, extra], dim=1)
        h = self.act(self.bn1(self.fc1(h)))
        h = self.bn2(self.fc2(h))
        return self.drop(self.act(h + self.skip(x)))
