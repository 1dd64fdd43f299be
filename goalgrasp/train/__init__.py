"""Training: writing checkpoints, the generic trainer, distributed launch, GNet and MNet training.

Reading checkpoints (:class:`~goalgrasp.models.Checkpoint`,
:func:`~goalgrasp.models.load_checkpoint`) is :mod:`goalgrasp.models.loading`'s.

Conventions (DESIGN §2): meters, +z up, 30 fps. :mod:`goalgrasp.train.gnet` and
:mod:`goalgrasp.train.mnet` hold the networks' losses and commands; :mod:`~goalgrasp.train.prepare`
what their trainings share (context, body, shards, checkpoint metadata);
:mod:`~goalgrasp.train.command` and :mod:`~goalgrasp.train.options` the command lines, made from
the config dataclasses; the rest is network-agnostic.
"""

from goalgrasp.train.checkpoint import export_weights, save_checkpoint
from goalgrasp.train.distributed import DistributedContext, setup_distributed
from goalgrasp.train.loop import TrainConfig, Trainer, TrainResult, TrainTask

__all__ = [
    "DistributedContext",
    "TrainConfig",
    "TrainResult",
    "TrainTask",
    "Trainer",
    "export_weights",
    "save_checkpoint",
    "setup_distributed",
]
