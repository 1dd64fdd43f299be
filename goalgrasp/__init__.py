"""goalgrasp: whole-body grasping motion synthesis (GOAL, CVPR 2022) on free body models.

Conventions: right-handed world, +z up, ground z = 0, meters, seconds, radians, 30 fps.

    from goalgrasp import create_body, standing_pose
"""

__version__ = "0.1.0"

from goalgrasp.body import create_body, standing_pose  # noqa: E402
from goalgrasp.motion import Motion, load_motion, save_motion  # noqa: E402
from goalgrasp.pipeline import generate  # noqa: E402

__all__ = ["__version__", "Motion", "create_body", "generate", "load_motion", "save_motion",
           "standing_pose"]
