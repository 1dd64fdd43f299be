"""Metrics: the one set of definitions (DESIGN §9) that the corpus gates, the evaluation, the
benchmarks and the tests share, computed from plain arrays (vertices, joint positions, fps).

Conventions: world +z up, ground z = 0, meters in, 30 fps (DESIGN §2). Units out are in each
function's name or docstring: percent for foot sliding, mm for penetration depth, cm for vertex,
translation and diversity errors, degrees for angles, m/s for speeds, "shares" as fractions in
[0, 1].

**Inputs and return types.** Every array argument may be a ``torch.Tensor`` (any device, with or
without grad) or a ``numpy.ndarray``; metrics are computed in float64 on the CPU and are not
differentiable (training losses live with the models). Aggregate metrics return a Python
``float`` (or a dataclass of floats and numpy arrays); per-item metrics return a
``numpy.ndarray`` shaped like the leading (batch) dimensions of the input, or a ``float``
(``bool`` for masks' reductions) when the input has no leading dimensions.

Modules: :mod:`~goalgrasp.metrics.ground` (foot sliding, ground contact, vertex speed),
:mod:`~goalgrasp.metrics.contact` (hand penetration, contact, holds),
:mod:`~goalgrasp.metrics.head` (head orientation), :mod:`~goalgrasp.metrics.errors` (V2V,
rotation, translation, diversity), :mod:`~goalgrasp.metrics.gait` (footfalls, steps, gait
figures), :mod:`~goalgrasp.metrics.reach` (reach and aperture timing) and
:mod:`~goalgrasp.metrics.body_figures` (those figures of a body-model motion) and
:mod:`~goalgrasp.metrics.naturalness` (stance width, knee flexion, trunk lean, head roll, foot
strikes and alternation, arm swing: posture and gait against real mocap).
"""

from goalgrasp.metrics.body_figures import (
    WALKING_REACH_ONSET,
    SequenceLike,
    body_gait,
    foot_points,
    sequence_gait,
)
from goalgrasp.metrics.contact import (
    FirmHold,
    HandPenetration,
    SurfaceLike,
    contact_mask,
    finger_contacts,
    firm_hold,
    grasp_holds,
    hand_penetration,
)
from goalgrasp.metrics.errors import diversity, rotation_error, translation_error, v2v_error
from goalgrasp.metrics.gait import (
    CONTACT_HEIGHT,
    CONTACT_SPEED,
    FLOOR_WINDOW,
    HUMAN_GAIT_REFERENCE,
    MIN_CONTACT,
    MIN_STEP,
    MIN_SWING,
    SPEED_WINDOW,
    WALK_SPEED,
    Footfall,
    Step,
    foot_contacts,
    footfalls,
    gait_figures,
    horizontal_speed,
    steps,
    walking_frames,
)
from goalgrasp.metrics.ground import (
    GroundContact,
    foot_sliding,
    foot_sliding_flags,
    ground_contact,
    max_vertex_speed,
    resample_to_30fps,
)
from goalgrasp.metrics.head import head_orientation_error
from goalgrasp.metrics.naturalness import (
    FootStrike,
    alternation,
    arm_swing,
    foot_strikes,
    head_roll,
    knee_angles,
    naturalness_figures,
    stance_sliding,
    stance_width,
    trunk_lean,
)
from goalgrasp.metrics.reach import (
    HUMAN_REACH_REFERENCE,
    REACH_MAX_DURATION,
    REACH_ONSET,
    SMOOTH_SECONDS,
    Reach,
    aperture_timing,
    reach_timing,
)

__all__ = [
    "CONTACT_HEIGHT",
    "CONTACT_SPEED",
    "FLOOR_WINDOW",
    "HUMAN_GAIT_REFERENCE",
    "HUMAN_REACH_REFERENCE",
    "MIN_CONTACT",
    "MIN_STEP",
    "MIN_SWING",
    "REACH_MAX_DURATION",
    "REACH_ONSET",
    "SMOOTH_SECONDS",
    "SPEED_WINDOW",
    "WALK_SPEED",
    "WALKING_REACH_ONSET",
    "alternation",
    "aperture_timing",
    "arm_swing",
    "body_gait",
    "contact_mask",
    "diversity",
    "finger_contacts",
    "foot_contacts",
    "foot_points",
    "foot_sliding",
    "foot_sliding_flags",
    "foot_strikes",
    "Footfall",
    "footfalls",
    "FootStrike",
    "gait_figures",
    "grasp_holds",
    "firm_hold",
    "FirmHold",
    "ground_contact",
    "GroundContact",
    "hand_penetration",
    "HandPenetration",
    "head_orientation_error",
    "head_roll",
    "horizontal_speed",
    "knee_angles",
    "max_vertex_speed",
    "naturalness_figures",
    "Reach",
    "reach_timing",
    "resample_to_30fps",
    "rotation_error",
    "sequence_gait",
    "SequenceLike",
    "stance_sliding",
    "stance_width",
    "Step",
    "steps",
    "SurfaceLike",
    "translation_error",
    "trunk_lean",
    "v2v_error",
    "walking_frames",
]
