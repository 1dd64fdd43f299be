"""Networks: the residual block, the 6D rotation form, GNet and MNet (DESIGN §7).

Conventions (DESIGN §2): meters, +z up; rotations are 3x3 matrices in code and the 6D form
(first two columns) at the networks' inputs and outputs.
"""

from goalgrasp.models.blocks import ResBlock, rot6d_to_rotmat, rotmat_to_6d
from goalgrasp.models.gnet import GNet, GNetConfig, GNetOutput
from goalgrasp.models.mnet import MNet, MNetConfig, MNetOutput

__all__ = ["GNet", "GNetConfig", "GNetOutput", "MNet", "MNetConfig", "MNetOutput", "ResBlock",
           "rot6d_to_rotmat", "rotmat_to_6d"]
