"""The building block shared by GNet and MNet: the residual block. (The networks' 6D rotation
form is :func:`goalgrasp.rotations.rotmat_to_6d` / :func:`~goalgrasp.rotations.rot6d_to_rotmat`.)

**Residual block** (DESIGN §7): ``Linear -> BatchNorm -> LeakyReLU(0.2) -> Linear ->
BatchNorm``, plus a skip (identity when the sizes match, else a Linear projection), then
LeakyReLU(0.2) and dropout. A block may also read *extra* features (the network's input
concatenated to the previous block's output, as in GOAL's second block): they enter the first
Linear only; the skip stays the block's main input, so the concatenation costs one matrix.
"""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["ResBlock"]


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
