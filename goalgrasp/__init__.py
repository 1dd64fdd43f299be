"""goalgrasp: whole-body grasping motion synthesis (GOAL, CVPR 2022) on free body models.

Conventions: right-handed world, +z up, ground z = 0, meters, seconds, radians, 30 fps.
"""

__version__ = "0.1.0"
