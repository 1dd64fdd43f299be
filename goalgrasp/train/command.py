"""The training commands, ``goalgrasp train gnet|mnet`` and ``python -m goalgrasp.train.gnet|mnet``
(also what ``torchrun`` launches): one :class:`TrainCommand` per network.

A command's options are made from its training config's fields (:mod:`goalgrasp.train.options`):
every :class:`~goalgrasp.train.loop.TrainConfig` field (``--epochs``, ``--batch-size``, ...;
the older ``--patience``, ``--max-steps`` and ``--quiet`` for ``early_stop_patience``,
``max_steps_per_epoch`` and ``progress``), the network's own (its :attr:`TrainCommand.options`)
and ``--device``; besides them the run's ``--data --out --features --gso-dir --threads
--no-resume``. Running one sets the threads and the distributed context, turns usage and data
errors into one line on stderr (exit code 2) and prints a one-line summary on the main process.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch

from goalgrasp.train.distributed import cleanup_distributed, setup_distributed
from goalgrasp.train.loop import TrainResult
from goalgrasp.train.options import (
    ConfigOption,
    add_config_options,
    config_from_args,
    section_options,
)

__all__ = ["TrainCommand"]

#: TrainConfig fields that keep their older flags (and help).
_TRAIN_FLAGS = {"early_stop_patience": {"flag": "--patience"},
                "max_steps_per_epoch": {"flag": "--max-steps"},
                "progress": {"flag": "--quiet", "help": "no progress bars"}}
_DEVICE = ConfigOption("device", choices=("cpu", "cuda"))


@dataclass(frozen=True)
class TrainCommand:
    """One network's training command (module docstring).

    Attributes:
        name: the subcommand (``"gnet"``).
        label: the network's name in the summary (``"GNet"``).
        description: the command's one-line description.
        data_help: help of ``--data``.
        config_type: the training config dataclass; it has the fields ``train``
            (:class:`~goalgrasp.train.loop.TrainConfig`) and ``device``.
        options: the network's own options (fields of ``config_type``).
        train: ``train(data_dir, out_dir, config, *, features_dir, gso_dir, resume, ctx)``.
    """

    name: str
    label: str
    description: str
    data_help: str
    config_type: type
    options: tuple[ConfigOption, ...]
    train: Callable[..., TrainResult]

    @property
    def train_options(self) -> tuple[ConfigOption, ...]:
        """The options of the ``train`` section (every TrainConfig field)."""
        return section_options(self.config_type, "train", _TRAIN_FLAGS)

    def add_arguments(self, parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
        """Add the command's options to ``parser``; returns it."""
        data = parser.add_argument_group("data")
        data.add_argument("--data", type=Path, required=True, help=self.data_help)
        data.add_argument("--out", type=Path, required=True,
                          help="output folder (resumes if present)")
        data.add_argument("--features", type=Path, default=None,
                          help="feature folder (default OUT/features)")
        data.add_argument("--gso-dir", type=Path, default=None, help="GSO object folder")
        add_config_options(parser.add_argument_group("training"), self.config_type,
                           self.train_options)
        add_config_options(parser.add_argument_group(self.label), self.config_type,
                           self.options)
        run = parser.add_argument_group("run")
        run.add_argument("--threads", type=int, default=None, help="torch CPU threads")
        add_config_options(run, self.config_type, (_DEVICE,))
        run.add_argument("--no-resume", action="store_true",
                         help="start over, ignoring latest.pt")
        return parser

    def build_parser(self) -> argparse.ArgumentParser:
        """The command line of ``python -m goalgrasp.train.NAME``."""
        return self.add_arguments(argparse.ArgumentParser(
            prog=f"python -m goalgrasp.train.{self.name}", description=self.description))

    def config_from_args(self, args: argparse.Namespace):
        """The training config of parsed :meth:`add_arguments` options."""
        return config_from_args(self.config_type,
                                (*self.train_options, *self.options, _DEVICE), args)

    def run(self, args: argparse.Namespace) -> int:
        """Train from parsed :meth:`add_arguments` options; returns the exit code (2 with a
        one-line message on stderr for a usage or data error)."""
        config = self.config_from_args(args)
        if args.threads:
            torch.set_num_threads(args.threads)
        try:
            ctx = setup_distributed(config.device)
        except ValueError as exc:
            sys.stderr.write(f"goalgrasp train {self.name}: {exc}\n")
            return 2
        try:
            result = self.train(args.data, args.out, config, features_dir=args.features,
                                gso_dir=args.gso_dir, resume=not args.no_resume, ctx=ctx)
        except (ValueError, FileNotFoundError) as exc:
            sys.stderr.write(f"goalgrasp train {self.name}: {exc}\n")
            return 2
        finally:
            cleanup_distributed(ctx)
        if ctx.is_main and config.train.progress:
            last = result.history[-1] if result.history else {}
            monitor = result.monitor
            sys.stderr.write(f"{self.label}: {len(result.history)} epochs, best "
                             f"{monitor.replace('_', ' ')} {result.best_metric} (epoch "
                             f"{result.best_epoch}), last {last.get('val_' + monitor)}; "
                             "checkpoints in "
                             f"{result.best.parent}\n")
        return 0

    def main(self, argv: list[str] | None = None) -> int:
        """Parse ``argv`` (default: ``sys.argv``) and :meth:`run`; returns the exit code."""
        return self.run(self.build_parser().parse_args(argv))
