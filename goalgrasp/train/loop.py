"""A generic trainer (GNet's, and MNet's to come): epochs, validation, checkpoints, resume.

One epoch: reseed from ``(seed, epoch, rank)``, train over the shuffled training set (tqdm bar,
TensorBoard scalars every ``log_every`` steps), validate on the main process (metrics shared
with every rank), step ``ReduceLROnPlateau`` on the monitored validation metric (lower is
better), update early stopping, then write ``checkpoints/latest.pt`` and, on a new best,
``checkpoints/best.pt`` (atomic writes). A run killed at any time resumes from ``latest.pt``
at the next epoch with no epoch lost, and because every epoch starts from its own seed and the
shuffling depends only on ``(seed, epoch)``, a resumed run retraces an uninterrupted one.

What a network brings is a :class:`TrainTask`: its loss on a batch and its validation metrics.

Output folder: ``checkpoints/{latest,best}.pt``, ``logs/`` (TensorBoard events),
``history.json`` (one record per epoch).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
from tqdm import tqdm

from goalgrasp._atomic import atomic_path
from goalgrasp.models.loading import Checkpoint, load_checkpoint
from goalgrasp.train.checkpoint import (
    capture_rng_state,
    restore_rng_state,
    save_checkpoint,
)
from goalgrasp.train.distributed import (
    DistributedContext,
    broadcast_object,
    make_sampler,
    unwrap,
    wrap_model,
)

__all__ = ["TrainConfig", "TrainTask", "TrainResult", "Trainer", "seed_everything"]


@dataclass
class TrainConfig:
    """Optimisation settings shared by every network's training."""

    epochs: int = 200
    """Maximum number of epochs."""
    batch_size: int = 128
    """Items per optimiser step (per process when distributed)."""
    lr: float = 1e-3
    """Adam learning rate."""
    weight_decay: float = 0.0
    """Adam weight decay."""
    lr_factor: float = 0.5
    """ReduceLROnPlateau factor."""
    lr_patience: int = 4
    """Epochs without improvement before the learning rate drops."""
    min_lr: float = 1e-6
    """Floor of the learning rate."""
    early_stop_patience: int = 12
    """Epochs without improvement of ``monitor`` before training stops."""
    monitor: str = "vertex_error"
    """Validation metric driving the scheduler, early stopping and best.pt (lower is better)."""
    grad_clip: float | None = 10.0
    """Gradient-norm clip, or None."""
    seed: int = 0
    """Seed of shuffling, initialisation and every random draw."""
    max_steps_per_epoch: int | None = None
    """Cap on steps per epoch (smoke tests), or None."""
    log_every: int = 10
    """Steps between TensorBoard scalars."""
    progress: bool = True
    """Show tqdm bars on the main process."""
    tensorboard: bool = True
    """Write TensorBoard logs."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class TrainTask(Protocol):
    """What a network brings to the :class:`Trainer`."""

    def loss(self, model: torch.nn.Module, batch: dict[str, torch.Tensor], epoch: int
             ) -> tuple[torch.Tensor, dict[str, float]]:
        """Scalar loss to minimise and named terms to log (``model`` may be DDP-wrapped)."""
        ...

    def validate(self, model: torch.nn.Module, loader: torch.utils.data.DataLoader
                 ) -> dict[str, float]:
        """Validation metrics (called in eval mode under no_grad, main process only)."""
        ...


@dataclass
class TrainResult:
    """Outcome of :meth:`Trainer.fit`: the history of every epoch so far (resumed ones too)."""

    history: list[dict[str, float]]
    best_metric: float | None
    best_epoch: int | None
    stopped_early: bool
    latest: Path
    best: Path
    monitor: str = "vertex_error"
    """The validation metric ``best_metric`` is of (``TrainConfig.monitor``)."""


def seed_everything(seed: int) -> None:
    """Seed Python, numpy and torch."""
    import random

    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)


def _epoch_seed(seed: int, epoch: int, rank: int) -> int:
    return (seed * 1_000_003 + epoch * 1009 + rank) % (2**63)


@dataclass
class Trainer:
    """Trains ``model`` on ``train_set`` with ``task``'s loss (module docstring).

    Args:
        model: the network (moved to ``ctx.device``; wrapped in DDP when distributed).
        task: loss and validation metrics.
        train_set, val_set: datasets of dicts of tensors.
        out_dir: output folder.
        config: optimisation settings.
        checkpoint_meta: keyword arguments of :class:`Checkpoint` fixed by the network
            (kind, model_config, body_model, regions, bps_points, bps_radius, extra).
        ctx: distributed context (default: one process on the CPU).
        collate: DataLoader ``collate_fn`` (default: torch's).
    """

    model: torch.nn.Module
    task: TrainTask
    train_set: torch.utils.data.Dataset
    val_set: torch.utils.data.Dataset
    out_dir: Path
    config: TrainConfig
    checkpoint_meta: dict[str, Any]
    ctx: DistributedContext = field(default_factory=DistributedContext)
    collate: Callable | None = None

    def __post_init__(self) -> None:
        self.out_dir = Path(self.out_dir)
        self.latest = self.out_dir / "checkpoints" / "latest.pt"
        self.best = self.out_dir / "checkpoints" / "best.pt"

    def _loaders(self):
        cfg = self.config
        sampler = make_sampler(self.train_set, True, cfg.seed, self.ctx)
        train = torch.utils.data.DataLoader(self.train_set, batch_size=cfg.batch_size,
                                            sampler=sampler, drop_last=len(sampler) >
                                            cfg.batch_size, collate_fn=self.collate)
        val = torch.utils.data.DataLoader(self.val_set, batch_size=cfg.batch_size,
                                          shuffle=False, collate_fn=self.collate)
        return sampler, train, val

    def _checkpoint(self, model, optimizer, scheduler, epoch, best, history, extra
                    ) -> Checkpoint:
        meta = dict(self.checkpoint_meta)
        meta["extra"] = {**meta.get("extra", {}), **extra}
        return Checkpoint(model_state=unwrap(model).state_dict(), epoch=epoch,
                          optimizer_state=optimizer.state_dict(),
                          scheduler_state=scheduler.state_dict(), rng_state=capture_rng_state(),
                          best_metric=best, history=history,
                          train_config=self.config.to_dict(), **meta)

    def fit(self, resume: bool = True) -> TrainResult:
        """Train until ``epochs``, early stopping or a kill; resume from ``latest.pt`` if asked
        and present. Returns the :class:`TrainResult`."""
        cfg, ctx = self.config, self.ctx
        seed_everything(cfg.seed)
        model = wrap_model(self.model, ctx)
        optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(
            optimizer, mode="min", factor=cfg.lr_factor, patience=cfg.lr_patience,
            min_lr=cfg.min_lr)
        history: list[dict[str, float]] = []
        best, best_epoch, bad, stopped, start = None, None, 0, False, 0
        if resume and self.latest.is_file():
            ckpt = load_checkpoint(self.latest, body=self.checkpoint_meta.get("body_model"),
                                   kind=self.checkpoint_meta.get("kind"))
            if ckpt.model_config != self.checkpoint_meta.get("model_config", ckpt.model_config):
                raise ValueError(
                    f"{str(self.latest)!r} was written for another model config; resume with "
                    "the same settings, or start over (--no-resume / resume=False) or use "
                    "another output folder.")
            unwrap(model).load_state_dict(ckpt.model_state)
            optimizer.load_state_dict(ckpt.optimizer_state)
            scheduler.load_state_dict(ckpt.scheduler_state)
            if ckpt.rng_state is not None:
                restore_rng_state(ckpt.rng_state)
            history, best = list(ckpt.history), ckpt.best_metric
            early = ckpt.extra.get("early_stopping", {})
            bad, stopped = int(early.get("bad_epochs", 0)), bool(early.get("stopped", False))
            best_epoch = early.get("best_epoch")
            start = ckpt.epoch + 1
        sampler, train_loader, val_loader = self._loaders()
        writer = None
        if ctx.is_main and cfg.tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            per_epoch = max(1, len(train_loader))
            if cfg.max_steps_per_epoch:
                per_epoch = min(per_epoch, cfg.max_steps_per_epoch)
            writer = SummaryWriter(str(self.out_dir / "logs"), purge_step=start * per_epoch)
        try:
            for epoch in range(start, cfg.epochs):
                if stopped:
                    break
                torch.manual_seed(_epoch_seed(cfg.seed, epoch, ctx.rank))
                np.random.seed(_epoch_seed(cfg.seed, epoch, ctx.rank) % (2**32))
                sampler.set_epoch(epoch)
                train_terms, steps = self._train_epoch(model, optimizer, train_loader, epoch,
                                                       writer)
                metrics = None
                if ctx.is_main:
                    model.eval()
                    with torch.no_grad():
                        metrics = self.task.validate(unwrap(model), val_loader)
                    model.train()
                metrics = broadcast_object(metrics, ctx)
                if cfg.monitor not in metrics:
                    raise ValueError(f"validation metrics lack the monitored {cfg.monitor!r}; "
                                     f"they are {sorted(metrics)}.")
                value = float(metrics[cfg.monitor])
                scheduler.step(value)
                improved = best is None or value < best
                if improved:
                    best, best_epoch, bad = value, epoch, 0
                else:
                    bad += 1
                stopped = bad >= cfg.early_stop_patience
                record = {"epoch": epoch, "lr": optimizer.param_groups[0]["lr"],
                          "steps": steps, "world_size": ctx.world_size,
                          **{f"train_{k}": v for k, v in train_terms.items()},
                          **{f"val_{k}": float(v) for k, v in metrics.items()}}
                history.append(record)
                if ctx.is_main:
                    self._write(model, optimizer, scheduler, epoch, best, history, improved,
                                {"bad_epochs": bad, "stopped": stopped, "best_epoch": best_epoch})
                    if writer is not None:
                        for k, v in record.items():
                            if k != "epoch" and isinstance(v, float) and math.isfinite(v):
                                writer.add_scalar(f"epoch/{k}", v, epoch)
                        writer.flush()
        finally:
            if writer is not None:
                writer.close()
        return TrainResult(history=history, best_metric=best, best_epoch=best_epoch,
                           stopped_early=stopped, latest=self.latest, best=self.best,
                           monitor=self.config.monitor)

    def _train_epoch(self, model, optimizer, loader, epoch, writer
                     ) -> tuple[dict[str, float], int]:
        cfg = self.config
        model.train()
        sums: dict[str, float] = {}
        counts: dict[str, int] = {}
        count = 0
        total = len(loader) if cfg.max_steps_per_epoch is None else min(
            len(loader), cfg.max_steps_per_epoch)
        bar = tqdm(loader, total=total, desc=f"epoch {epoch}", leave=False,
                   disable=not (cfg.progress and self.ctx.is_main))
        for step, batch in enumerate(bar):
            if step >= total:
                break
            batch = {k: v.to(self.ctx.device) for k, v in batch.items()}
            loss, terms = self.task.loss(model, batch, epoch)
            if not torch.isfinite(loss):
                raise ValueError(f"the training loss became {float(loss)} at epoch {epoch} step "
                                 f"{step}; lower the learning rate (TrainConfig.lr).")
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.grad_clip:
                torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            optimizer.step()
            terms = {"loss": float(loss.detach()), **terms}
            for k, v in terms.items():
                sums[k] = sums.get(k, 0.0) + v
                counts[k] = counts.get(k, 0) + 1
            count += 1
            bar.set_postfix(loss=f"{terms['loss']:.4f}")
            if writer is not None and step % cfg.log_every == 0:
                for k, v in terms.items():
                    writer.add_scalar(f"train/{k}", v, epoch * total + step)
        # a term some batches lack (e.g. MNet's roll-out loss): the mean over those with it
        return {k: v / counts[k] for k, v in sums.items()}, count

    def _write(self, model, optimizer, scheduler, epoch, best, history, improved, early):
        ckpt = self._checkpoint(model, optimizer, scheduler, epoch, best, history,
                                {"early_stopping": early})
        # best first: a kill between the two writes then loses nothing on resume.
        if improved:
            save_checkpoint(self.best, ckpt)
        save_checkpoint(self.latest, ckpt)
        with atomic_path(self.out_dir / "history.json") as tmp:
            tmp.write_text(json.dumps(history, indent=1))
