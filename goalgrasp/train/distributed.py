"""Distributed data-parallel training: on when launched by ``torchrun``, off by default.

``torchrun --nproc_per_node N -m goalgrasp.train.gnet --data DIR --out DIR`` sets ``RANK``,
``WORLD_SIZE``, ``LOCAL_RANK``, ``MASTER_ADDR`` and ``MASTER_PORT``; :func:`setup_distributed`
reads them and joins the process group (``gloo`` on the CPU, ``nccl`` on GPUs, one GPU per
local rank). Without them it returns a single-process context and nothing is initialised.
Rank 0 is the main process: it alone writes checkpoints and logs.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel

__all__ = [
    "DistributedContext",
    "barrier",
    "broadcast_object",
    "cleanup_distributed",
    "make_sampler",
    "setup_distributed",
    "unwrap",
    "wrap_model",
]


@dataclass
class DistributedContext:
    """Where this process stands: rank, number of processes, its device and the backend."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    device: torch.device = torch.device("cpu")
    backend: str | None = None

    @property
    def distributed(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def setup_distributed(device: str | None = None) -> DistributedContext:
    """Join the process group named by the ``torchrun`` environment, if any.

    Args:
        device: "cpu", "cuda" or None (CUDA when available).
    Returns:
        The context; single-process (rank 0 of 1) when ``WORLD_SIZE`` is unset or 1.
    """
    want = device or ("cuda" if torch.cuda.is_available() else "cpu")
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", str(rank)))
    if want.startswith("cuda"):
        if not torch.cuda.is_available():
            raise ValueError("device 'cuda' was asked for but no GPU is visible; pass "
                             "device='cpu'.")
        dev = torch.device("cuda", local % torch.cuda.device_count())
        torch.cuda.set_device(dev)
    else:
        dev = torch.device("cpu")
    if world <= 1:
        return DistributedContext(device=dev)
    backend = "nccl" if dev.type == "cuda" else "gloo"
    if not dist.is_initialized():
        dist.init_process_group(backend=backend, rank=rank, world_size=world)
    return DistributedContext(rank=rank, world_size=world, local_rank=local, device=dev,
                              backend=backend)


def cleanup_distributed(ctx: DistributedContext) -> None:
    """Leave the process group (no-op for a single process)."""
    if ctx.distributed and dist.is_initialized():
        dist.destroy_process_group()


def wrap_model(model: torch.nn.Module, ctx: DistributedContext) -> torch.nn.Module:
    """``model`` on the context's device, in ``DistributedDataParallel`` when distributed."""
    model = model.to(ctx.device)
    if not ctx.distributed:
        return model
    ids = [ctx.device.index] if ctx.device.type == "cuda" else None
    return DistributedDataParallel(model, device_ids=ids)


def unwrap(model: torch.nn.Module) -> torch.nn.Module:
    """The module inside a ``DistributedDataParallel`` wrapper (or ``model`` itself)."""
    return model.module if isinstance(model, DistributedDataParallel) else model


def make_sampler(
    dataset: torch.utils.data.Dataset, shuffle: bool, seed: int, ctx: DistributedContext
) -> torch.utils.data.Sampler:
    """The training sampler: shard-aware (:class:`goalgrasp.data.gnet_set.ShardSampler`) when
    the dataset has ``shard_sizes``, else ``DistributedSampler`` (which also serves one
    process). Both split the items across ranks and reshuffle on ``set_epoch``."""
    sizes = getattr(dataset, "shard_sizes", None)
    if sizes is not None:
        from goalgrasp.data.gnet_set import ShardSampler

        return ShardSampler(sizes, shuffle=shuffle, seed=seed, rank=ctx.rank,
                            world_size=ctx.world_size)
    return torch.utils.data.DistributedSampler(dataset, num_replicas=ctx.world_size,
                                               rank=ctx.rank, shuffle=shuffle, seed=seed)


def broadcast_object(obj: Any, ctx: DistributedContext) -> Any:
    """Rank 0's ``obj`` on every rank (a picklable object; identity for one process)."""
    if not ctx.distributed:
        return obj
    box = [obj]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def barrier(ctx: DistributedContext) -> None:
    """Wait for every rank (no-op for one process)."""
    if ctx.distributed:
        dist.barrier()
