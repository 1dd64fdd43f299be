"""Where generation runs: ``"cpu"``, ``"cuda"`` or ``"auto"`` (CUDA when there is a GPU).

    dev = resolve_device("auto")     # torch.device("cuda") with a GPU, else torch.device("cpu")
    generate("mug", (0.6, 0.0, 0.8), device="cuda")   # every stage on the GPU

The ``--device`` flag of ``generate``, ``grasp``, ``evaluate`` and the corpus commands and the
``device=`` argument of the API take these names (or a ``torch.device`` / ``"cuda:1"``).
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch

__all__ = ["DEFAULT_DEVICE", "DEVICE_CHOICES", "add_device_argument", "resolve_device"]

#: The names ``--device`` takes.
DEVICE_CHOICES = ("cpu", "cuda", "auto")
#: The commands' default: the CPU (the same numbers on every machine; pass auto for the GPU).
DEFAULT_DEVICE = "cpu"


def resolve_device(device: str | torch.device | None = None) -> torch.device:
    """The ``torch.device`` that ``device`` names.

    Args:
        device: ``"cpu"``, ``"cuda"`` (or ``"cuda:N"``), ``"auto"`` (CUDA when
            ``torch.cuda.is_available()``, else the CPU), a ``torch.device``, or None
            (:data:`DEFAULT_DEVICE`).
    Returns:
        ``cpu`` or ``cuda:N`` (a bare ``cuda`` names the current GPU).
    Raises:
        ValueError: an unknown name, or CUDA asked for where there is no GPU (one line).
    """
    import torch

    if device is None:
        device = DEFAULT_DEVICE
    if isinstance(device, str) and device.strip().lower() == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    try:
        dev = torch.device(device.strip().lower() if isinstance(device, str) else device)
    except (RuntimeError, TypeError):
        raise ValueError(f"device must be one of {', '.join(DEVICE_CHOICES)} (or cuda:N), got "
                         f"{device!r}") from None
    if dev.type not in ("cpu", "cuda"):
        raise ValueError(f"device must be one of {', '.join(DEVICE_CHOICES)} (or cuda:N), got "
                         f"{device!r}")
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"device {device!s} asked for, but this machine has no CUDA GPU "
                             "(or this torch build has no CUDA); pass --device cpu (device="
                             "'cpu') or --device auto")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise ValueError(f"device {device!s} asked for, but this machine has "
                             f"{torch.cuda.device_count()} CUDA GPU(s); pass cuda:0 .. "
                             f"cuda:{torch.cuda.device_count() - 1}, or --device auto")
        if dev.index is None:  # one name per GPU (the model cache keys on it)
            dev = torch.device("cuda", torch.cuda.current_device())
    return dev


def add_device_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--device cpu|cuda|auto`` (default :data:`DEFAULT_DEVICE`) to a command."""
    parser.add_argument("--device", default=DEFAULT_DEVICE, choices=DEVICE_CHOICES,
                        help="where the networks and the optimisations run (default: "
                        f"{DEFAULT_DEVICE}; auto: cuda when a GPU is present)")
