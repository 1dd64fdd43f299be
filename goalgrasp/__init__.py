"""goalgrasp: whole-body grasping motion synthesis (GOAL, CVPR 2022) on free body models.

Conventions: right-handed world, +z up, ground z = 0, meters, seconds, radians, 30 fps.

    from goalgrasp import create_body, standing_pose
"""

from goalgrasp._version import __version__
from goalgrasp.body import create_body, standing_pose
from goalgrasp.motion import Motion, load_motion, save_motion
from goalgrasp.pipeline import generate, grasp

__all__ = ["__version__", "Motion", "create_body", "generate", "grasp", "load_motion",
           "save_motion", "standing_pose"]
