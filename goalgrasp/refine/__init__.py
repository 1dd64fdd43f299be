"""Optimisation stages that use the networks' own Euclidean predictions (DESIGN §1, §7).

Conventions (DESIGN §2): world frame, meters, +z up.
"""

from goalgrasp.refine.gnet_refine import (
    GNetRefineConfig,
    GNetRefineResult,
    refine_grasps,
)
from goalgrasp.refine.mnet_refine import MNetRefineConfig, MNetRefineResult, refine_motions

__all__ = ["GNetRefineConfig", "GNetRefineResult", "MNetRefineConfig", "MNetRefineResult",
           "refine_grasps", "refine_motions"]
