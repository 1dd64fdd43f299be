"""Input checks shared by the whole package.

Every public function validates its tensors with :func:`check_shape` so that a wrong input
fails with one line that names the argument, the shape given and the shape expected.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch

__all__ = ["check_finite", "check_shape", "check_solver_settings"]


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


def check_solver_settings(config: Any, solvers: tuple[str, str], damping_hint: str,
                          owner: str = "",
                          counts: Sequence[str] = ("iterations", "lm_iterations", "window")
                          ) -> None:
    """Raise ``ValueError`` (one line) unless an optimisation's settings are usable: its
    ``solver`` one of ``solvers``, each attribute in ``counts`` a positive int (not a bool), its
    ``lm_damping`` above 0 (the message suggests ``damping_hint``). ``owner`` prefixes the
    attribute names in the messages (``"FingerSettleConfig"`` -> ``FingerSettleConfig.solver
    must be ...``)."""
    prefix = f"{owner}." if owner else ""
    if config.solver not in solvers:
        raise ValueError(f"{prefix}solver must be {solvers[0]!r} or {solvers[1]!r}, got "
                         f"{config.solver!r}.")
    for name in counts:
        value = getattr(config, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{prefix}{name} must be a positive int, got {value!r}.")
    if not config.lm_damping > 0:
        raise ValueError(f"{prefix}lm_damping must be > 0, got {config.lm_damping!r}; pass "
                         f"{damping_hint}, say.")
