"""Input checks shared by the whole package.

Every public function validates its tensors with :func:`check_shape` so that a wrong input
fails with one line that names the argument, the shape given and the shape expected.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

__all__ = ["check_shape", "check_finite"]


def check_shape(name: str, tensor: torch.Tensor, expected: Sequence[int | str | None]) -> None:
    """Raise ``ValueError`` unless ``tensor`` matches ``expected``.

    Args:
        name: argument name used in the message.
        tensor: the tensor to check.
        expected: one entry per dimension: an int (that size exactly), or a str / None
            (any size; a str names the dimension in the message, e.g. ``"B"``).
    """
    if not isinstance(tensor, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(tensor).__name__}.")
    shape = tuple(tensor.shape)
    readable = "(" + ", ".join(str(e) if e is not None else "*" for e in expected) + ")"
    if len(shape) != len(expected) or any(
        isinstance(e, int) and s != e for s, e in zip(shape, expected, strict=False)
    ):
        raise ValueError(f"{name} must have shape {readable}, got {shape}.")


def check_finite(name: str, tensor: torch.Tensor) -> None:
    """Raise ``ValueError`` if ``tensor`` holds NaN or infinite values."""
    if not torch.isfinite(tensor).all():
        bad = int((~torch.isfinite(tensor)).sum())
        raise ValueError(f"{name} holds {bad} NaN or infinite values; pass finite numbers.")
