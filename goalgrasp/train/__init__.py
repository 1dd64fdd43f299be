"""Training: checkpoints, the generic trainer, distributed launch, GNet and MNet training.

Conventions (DESIGN §2): meters, +z up, 30 fps. :mod:`goalgrasp.train.gnet` and
:mod:`goalgrasp.train.mnet` hold the networks' losses and commands; :mod:`~goalgrasp.train.prepare`
what their trainings share (context, body, shards, checkpoint metadata);
:mod:`~goalgrasp.train.command` and :mod:`~goalgrasp.train.options` the command lines, made from
the config dataclasses; the rest is network-agnostic.
"""

from goalgrasp.train.checkpoint import (
    CHECKPOINT_FORMAT,
    CHECKPOINT_VERSION,
    Checkpoint,
    check_body,
    export_weights,
    load_checkpoint,
    save_checkpoint,
)
from goalgrasp.train.distributed import DistributedContext, setup_distributed
from goalgrasp.train.loop import TrainConfig, Trainer, TrainResult, TrainTask

__all__ = [
    "CHECKPOINT_FORMAT",
    "CHECKPOINT_VERSION",
    "Checkpoint",
    "DistributedContext",
    "TrainConfig",
    "TrainResult",
    "TrainTask",
    "Trainer",
    "check_body",
    "export_weights",
    "load_checkpoint",
    "save_checkpoint",
    "setup_distributed",
]
