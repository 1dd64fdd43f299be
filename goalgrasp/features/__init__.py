"""The networks' input contracts (DESIGN §3, §6, §7): the body frame, the interaction features
(offsets, attention, head direction), GNet's approach frame, MNet's window inputs and goal
context, and the body-sample positions they use.

Conventions (DESIGN §2): world right-handed, +z up, ground z = 0, meters, radians, 30 fps.
Rotations, the 6D form and the heading of a body live in :mod:`goalgrasp.rotations`.
"""

from goalgrasp.features.body_sample import region_positions, repeat_rest
from goalgrasp.features.frames import (
    body_frame,
    directions_from_frame,
    directions_to_frame,
    points_from_frame,
    points_to_frame,
    pose_from_frame,
    pose_to_frame,
)
from goalgrasp.features.gnet_inputs import approach_frame, object_centre_local
from goalgrasp.features.interaction import (
    head_direction,
    interaction_attention,
    nearest_indices,
    nearest_offsets,
)
from goalgrasp.features.mnet_inputs import (
    INPUT_KEYS,
    GoalContext,
    MNetFeatureConfig,
    WindowInputs,
    foot_contacts,
    foot_positions,
    goal_bps,
    goal_context,
    window_inputs,
)

__all__ = [
    "INPUT_KEYS",
    "GoalContext",
    "MNetFeatureConfig",
    "WindowInputs",
    "approach_frame",
    "body_frame",
    "directions_from_frame",
    "directions_to_frame",
    "foot_contacts",
    "foot_positions",
    "goal_bps",
    "goal_context",
    "head_direction",
    "interaction_attention",
    "nearest_indices",
    "nearest_offsets",
    "object_centre_local",
    "points_from_frame",
    "points_to_frame",
    "pose_from_frame",
    "pose_to_frame",
    "region_positions",
    "repeat_rest",
    "window_inputs",
]
