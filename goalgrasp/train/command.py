"""What the GNet and MNet training commands share: their common options, the
:class:`~goalgrasp.train.loop.TrainConfig` they give, and running a training from them (threads,
torchrun/DDP set-up, one-line errors, the closing summary)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

import torch

from goalgrasp.train.distributed import DistributedContext, cleanup_distributed, setup_distributed
from goalgrasp.train.loop import TrainConfig, TrainResult

__all__ = ["add_data_arguments", "add_run_arguments", "run_training", "train_config_from_args"]


def add_data_arguments(p: argparse.ArgumentParser, data_help: str) -> None:
    """``--data --out --features --gso-dir`` and the optimiser's ``--epochs --batch-size
    --lr``."""
    t = TrainConfig()
    p.add_argument("--data", type=Path, required=True, help=data_help)
    p.add_argument("--out", type=Path, required=True, help="output folder (resumes if present)")
    p.add_argument("--features", type=Path, default=None, help="feature folder (default "
                   "OUT/features)")
    p.add_argument("--gso-dir", type=Path, default=None, help="GSO object folder")
    p.add_argument("--epochs", type=int, default=t.epochs)
    p.add_argument("--batch-size", type=int, default=t.batch_size)
    p.add_argument("--lr", type=float, default=t.lr)


def add_run_arguments(p: argparse.ArgumentParser) -> None:
    """``--patience --max-steps --seed --threads --device --no-resume --quiet``."""
    t = TrainConfig()
    p.add_argument("--patience", type=int, default=t.early_stop_patience,
                   help="early-stopping patience, epochs")
    p.add_argument("--max-steps", type=int, default=None, help="cap on steps per epoch")
    p.add_argument("--seed", type=int, default=t.seed)
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    p.add_argument("--device", choices=["cpu", "cuda"], default=None)
    p.add_argument("--no-resume", action="store_true", help="start over, ignoring latest.pt")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def train_config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The :class:`TrainConfig` of the common options."""
    return TrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
                       early_stop_patience=args.patience, max_steps_per_epoch=args.max_steps,
                       seed=args.seed, progress=not args.quiet)


def run_training(args: argparse.Namespace, name: str, label: str,
                 train: Callable[[DistributedContext], TrainResult]) -> int:
    """Run ``train(ctx)`` as the ``goalgrasp train NAME`` command (``label``: the network's
    name in the summary): set the threads and the distributed context, turn usage and data
    errors into one line on stderr (exit code 2), and print a one-line summary on the main
    process. Returns the exit code."""
    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        ctx = setup_distributed(args.device)
    except ValueError as exc:
        sys.stderr.write(f"goalgrasp train {name}: {exc}\n")
        return 2
    try:
        result = train(ctx)
    except (ValueError, FileNotFoundError) as exc:
        sys.stderr.write(f"goalgrasp train {name}: {exc}\n")
        return 2
    finally:
        cleanup_distributed(ctx)
    if ctx.is_main and not args.quiet:
        last = result.history[-1] if result.history else {}
        sys.stderr.write(f"{label}: {len(result.history)} epochs, best vertex error "
                         f"{result.best_metric} cm (epoch {result.best_epoch}), last "
                         f"{last.get('val_vertex_error')}; checkpoints in {result.best.parent}\n")
    return 0
