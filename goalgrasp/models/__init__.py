"""Networks: the residual block, GNet and MNet, and loading trained weights (DESIGN §7).

Conventions (DESIGN §2): meters, +z up; rotations are 3x3 matrices in code and the 6D form
(first two columns, :mod:`goalgrasp.rotations`) at the networks' inputs and outputs.
"""

from goalgrasp.models.blocks import ResBlock
from goalgrasp.models.gnet import GNet, GNetConfig, GNetOutput
from goalgrasp.models.loading import (
    CHECKPOINT_FORMAT,
    CHECKPOINT_VERSION,
    Checkpoint,
    check_body,
    load_checkpoint,
    load_trained,
)
from goalgrasp.models.mnet import MNet, MNetConfig, MNetOutput

__all__ = ["CHECKPOINT_FORMAT", "CHECKPOINT_VERSION", "Checkpoint", "GNet", "GNetConfig",
           "GNetOutput", "MNet", "MNetConfig", "MNetOutput", "ResBlock", "check_body",
           "load_checkpoint", "load_trained"]
