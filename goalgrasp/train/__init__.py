"""Training: checkpoints, the generic trainer, distributed launch, GNet training.

Conventions (DESIGN §2): meters, +z up, 30 fps. Only :mod:`goalgrasp.train.gnet` imports the
body model; the rest is network-agnostic.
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
