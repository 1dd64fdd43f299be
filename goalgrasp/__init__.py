"""goalgrasp: whole-body grasping motion synthesis (GOAL, CVPR 2022) on free body models.

Conventions: right-handed world, +z up, ground z = 0, meters, seconds, radians, 30 fps.

    from goalgrasp import create_body, standing_pose

The public names load on first use (PEP 562), so ``import goalgrasp`` itself imports neither
torch nor the models; ``goalgrasp.generate`` imports what generation needs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from goalgrasp._lazy import lazy_names
from goalgrasp._version import __version__

if TYPE_CHECKING:
    from goalgrasp.batch import generate_batch
    from goalgrasp.body import create_body, standing_pose
    from goalgrasp.motion import Motion, load_motion, save_motion
    from goalgrasp.pipeline import generate, grasp

_PUBLIC = {"create_body": "goalgrasp.body", "standing_pose": "goalgrasp.body",
           "Motion": "goalgrasp.motion", "load_motion": "goalgrasp.motion",
           "save_motion": "goalgrasp.motion", "generate": "goalgrasp.pipeline",
           "grasp": "goalgrasp.pipeline", "generate_batch": "goalgrasp.batch"}

__all__ = ["__version__", "Motion", "create_body", "generate", "generate_batch", "grasp",
           "load_motion", "save_motion", "standing_pose"]


__getattr__, __dir__ = lazy_names(__name__, _PUBLIC)
