"""A torch function mode that watches what generation does with devices, usable on a CPU.

:class:`DeviceAudit` records, by the ``goalgrasp`` source line that made the call:

Sites are ``path::function`` (path relative to ``goalgrasp/``), so that an allow-list survives
edits that move lines.

- ``factories``: tensors made by a factory function (``torch.zeros``, ``torch.tensor``,
  ``arange``, ``eye``, ...) with no ``device=``: on a GPU run they land on the default device
  (the CPU), not on the device of the inputs. ``torch.as_tensor`` / ``torch.tensor`` of a
  tensor keep its device and are not counted.
- ``syncs``: calls that bring a tensor's value to the host (``.item()``, ``.tolist()``,
  ``.cpu()``, ``.numpy()``, ``bool`` / ``float`` / ``int`` of a tensor) or whose output size
  depends on the values (``nonzero``, boolean masks, ``repeat_interleave`` by a tensor,
  ``unique``): on a GPU each one waits for the device to finish. Counted per site, so a site
  inside an optimisation loop shows a count that grows with the iterations.
"""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

import torch
from torch.overrides import TorchFunctionMode

PACKAGE = Path(__file__).resolve().parents[1] / "goalgrasp"

FACTORIES = {torch.zeros, torch.ones, torch.full, torch.empty, torch.tensor, torch.as_tensor,
             torch.arange, torch.eye, torch.linspace, torch.logspace, torch.randn, torch.rand,
             torch.randint, torch.randperm, torch.from_numpy, torch.range}
SYNCS = {torch.Tensor.item, torch.Tensor.tolist, torch.Tensor.cpu, torch.Tensor.numpy,
         torch.Tensor.__bool__, torch.Tensor.__float__, torch.Tensor.__int__,
         torch.Tensor.__index__}


def _site() -> str | None:
    """``path::function`` (path relative to goalgrasp/) of the goalgrasp code that called torch
    directly (a lambda or comprehension counts as its enclosing function); None for calls made
    inside torch or another library (an optimiser's own bookkeeping, say)."""
    frame = sys._getframe(2)
    file = Path(frame.f_code.co_filename)
    if not file.is_relative_to(PACKAGE):
        return None
    while frame.f_code.co_name.startswith("<") and frame.f_back is not None and (
            frame.f_back.f_code.co_filename == frame.f_code.co_filename):
        frame = frame.f_back
    return f"{file.relative_to(PACKAGE).as_posix()}::{frame.f_code.co_name}"


def _is_sync(func, args, kwargs) -> bool:
    """Whether the call waits for the device: a value read back, or an output whose size
    depends on the values (nonzero, a boolean mask, repeat_interleave by a tensor, unique)."""
    if func in SYNCS:
        return True
    if func in (torch.nonzero, torch.Tensor.nonzero, torch.unique, torch.Tensor.unique,
                torch.masked_select, torch.Tensor.masked_select, torch.argwhere):
        return True
    if func in (torch.repeat_interleave, torch.Tensor.repeat_interleave):
        repeats = args[1] if len(args) > 1 else kwargs.get("repeats")
        return isinstance(repeats, torch.Tensor) and kwargs.get("output_size") is None
    if func is torch.Tensor.__getitem__ and len(args) > 1:
        index = args[1] if isinstance(args[1], tuple) else (args[1],)
        return any(isinstance(i, torch.Tensor) and i.dtype == torch.bool for i in index)
    return False


class DeviceAudit(TorchFunctionMode):
    """Count device-less factory calls and host round trips per goalgrasp source line."""

    def __init__(self) -> None:
        super().__init__()
        self.factories: Counter[str] = Counter()
        self.syncs: Counter[str] = Counter()

    def __torch_function__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        if func in FACTORIES and kwargs.get("device") is None:
            keeps = func in (torch.as_tensor, torch.tensor) and args and isinstance(
                args[0], torch.Tensor)
            if not keeps:
                site = _site()
                if site is not None:
                    self.factories[site] += 1
        elif _is_sync(func, args, kwargs):
            site = _site()
            if site is not None:
                self.syncs[site] += 1
        return func(*args, **kwargs)


def in_modules(counts: Counter[str], prefixes: tuple[str, ...]) -> Counter[str]:
    """The entries of ``counts`` whose source file starts with one of ``prefixes``."""
    return Counter({k: v for k, v in counts.items() if k.startswith(prefixes)})
