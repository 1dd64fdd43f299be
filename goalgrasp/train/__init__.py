"""Training: writing checkpoints, the generic trainer, distributed launch, GNet training.

Reading checkpoints (:class:`~goalgrasp.models.Checkpoint`,
:func:`~goalgrasp.models.load_checkpoint`) is :mod:`goalgrasp.models.loading`'s.

Conventions (DESIGN §2): meters, +z up, 30 fps. Only :mod:`goalgrasp.train.gnet` imports the
body model; the rest is network-agnostic.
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
