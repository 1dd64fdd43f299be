"""MNet's input contract: the window inputs, the goal they are measured against, their settings
(DESIGN §7).

A *window* around a current frame holds the ``past_frames`` frames ending at it (the current
one last) and the goal grasp the motion must end in; training windows also hold future frames
as targets (:mod:`goalgrasp.data.mnet_set`), a roll-out builds the same inputs from the frames
it has made (:mod:`goalgrasp.rollout`).

**Frame.** Everything is expressed in the current frame's body frame
(:func:`goalgrasp.features.body_frame`: x forward on the ground, y left, z up, origin under the
root; ``local = R^T (world - origin)``), so a motion turned about +z or moved on the ground
gives the same window. The root rotation becomes ``R^T R_root``; the other joints are local.

**Inputs** (:class:`WindowInputs`, float32, meters; N = 400 body-sample, H = 99
right-hand-sample vertices, K basis points, P = ``past_frames``; per window, a batch adds a
leading B):

- ``past_pose`` (P, J, 6): 6D rotations (:func:`goalgrasp.rotations.rotmat_to_6d`) of the
  last P frames (the current one last);
- ``past_translation`` (P, 3): their root positions;
- ``shape`` (S,);
- ``vertices`` (N, 3): the current body-sample vertices; ``velocities`` (N, 3): their
  velocity, m/s (current minus previous frame, times fps; zero at frame 0);
- ``hand_to_goal`` (H, 3): vectors from the current right-hand vertices to the goal's, and
  ``hand_attention`` (H,): ``exp(-w |hand_to_goal|)``
  (:func:`~goalgrasp.features.interaction_attention`, w = ``attention``, 5 per meter);
- ``goal_bps`` (K, 3): for each basis point around the object centre, the vector to the
  nearest goal-pose hand vertex. The basis is oriented in the *goal* frame's body frame (so it
  is computed once per motion) and the vectors are then rotated into the current frame;
- with ``goal_body`` (our addition, default on): ``goal_offsets`` (N, 3), vectors from the
  current body-sample vertices to the goal's, and ``goal_root`` (9,), the goal root's 6D
  rotation and position. The hand inputs alone do not say where the feet and the rest of the
  body must end, yet the roll-out must end at the GNet goal pose;
- with ``contacts`` (our addition, issue 15; off in checkpoints that predate it):
  ``past_contacts`` (P, 2), the soft foot contact (:func:`foot_contacts`, left foot then
  right, like ``RetargetResult.contacts``) of each past frame, and MNet also predicts the
  future frames' contacts. A network that rolls a walk out for metres must know which foot
  stands;
- ``current_rotations`` (J, 3, 3): the current frame's rotations (root in the frame), for
  composing the predictions (not a network input).

**Foot contact** (:func:`foot_contacts`, one definition for the training windows, their
targets and the roll-out): for each body-sample vertex of a foot (30 per foot on Anny, about
12 of them on the sole), ``low = 1 - smoothstep(z; 0.5 h, 1.5 h)`` of its height above the
ground z (m, h = ``contact_height``, 4 cm: 1 below 2 cm, 0 above 6 cm) times
``slow = 1 - smoothstep(v; 0.5 s, 1.5 s)`` of its horizontal speed v (m/s, from the frame
before; s = ``contact_speed``, 0.5 m/s: 1 below 0.25, 0 above 0.75); the foot's contact is
the largest over its vertices, in [0, 1] (a heel or a toe that is planted is enough). The
first frame of a motion has no frame before it: speed 0, as for ``velocities``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch

from goalgrasp._checks import check_shape
from goalgrasp._config import DictConfig
from goalgrasp.body import BodyModel
from goalgrasp.features.body_sample import region_positions
from goalgrasp.features.frames import body_frame, directions_to_frame, points_to_frame
from goalgrasp.features.interaction import interaction_attention
from goalgrasp.objects import BPSBasis
from goalgrasp.rotations import rotmat_to_6d

__all__ = [
    "INPUT_KEYS",
    "GoalContext",
    "MNetFeatureConfig",
    "WindowInputs",
    "foot_contacts",
    "foot_positions",
    "goal_bps",
    "goal_context",
    "window_inputs",
]

#: The network inputs of a window (``goal_offsets`` and ``goal_root`` only with ``goal_body``,
#: ``past_contacts`` only with ``contacts``).
INPUT_KEYS = ("past_pose", "past_translation", "shape", "vertices", "velocities",
              "hand_to_goal", "hand_attention", "goal_bps", "goal_offsets", "goal_root",
              "past_contacts")


@dataclass
class MNetFeatureConfig(DictConfig):
    """Settings of the windows (a change of the stored part rebuilds the shards)."""

    past_frames: int = 5
    """P: frames of pose and translation the network sees (the current one included)."""
    future_frames: int = 10
    """F: future frames of the targets (a network may predict fewer: 1, 5 or 10)."""
    stride: int = 1
    """Frames between consecutive windows' current frames (the paper: 1)."""
    bps_points: int = 1024
    """Basis points of the goal-hand BPS."""
    bps_radius: float = 0.15
    """Radius of the BPS ball around the object centre, meters."""
    bps_seed: int = 0
    """Seed of the basis draw."""
    attention: float = 5.0
    """w of ``hand_attention = exp(-w |hand_to_goal|)``, per meter."""
    goal_body: bool = True
    """Also give the goal body (``goal_offsets``, ``goal_root``; module docstring)."""
    contacts: bool = False
    """Give the past frames' foot contacts and predict the future ones (module docstring).
    False here, so that a checkpoint without the key keeps its old inputs; new training runs
    turn it on (``MNetTrainConfig``)."""
    contact_height: float = 0.04
    """h of :func:`foot_contacts`: a vertex is low below 0.5 h, not above 1.5 h (meters)."""
    contact_speed: float = 0.5
    """s of :func:`foot_contacts`: a vertex is still below 0.5 s, not above 1.5 s (m/s)."""
    fps: float = 30.0
    """Frame rate the sequences must have (velocities are per second)."""
    shard_size: int = 32
    """Sequences per shard file."""

    def stored(self) -> dict[str, Any]:
        """The settings the shards depend on (windows are assembled on the fly)."""
        return {k: getattr(self, k) for k in ("bps_points", "bps_radius", "bps_seed", "fps",
                                              "shard_size")}


@dataclass
class WindowInputs:
    """The inputs of B windows (module docstring), in the current body frame, float32.

    Attributes:
        past_pose: (B, P, J, 6) 6D rotations of the last P frames (current last).
        past_translation: (B, P, 3) their root positions, meters.
        shape: (B, S) body shapes.
        vertices: (B, N, 3) current body-sample vertices, meters.
        velocities: (B, N, 3) their velocities, m/s.
        hand_to_goal: (B, H, 3) current right-hand vertices to the goal's, meters.
        hand_attention: (B, H) ``exp(-w |hand_to_goal|)``.
        goal_bps: (B, K, 3) goal-hand BPS vectors, meters.
        goal_offsets: (B, N, 3) body-sample vertices to the goal's, meters (``goal_body``).
        goal_root: (B, 9) goal root 6D rotation and position (``goal_body``).
        past_contacts: (B, P, 2) foot contacts of the past frames, left then right, in
            [0, 1] (``contacts``; :func:`foot_contacts`).
        current_rotations: (B, J, 3, 3) current rotations, root in the frame (not a network
            input; for composing the predictions).
    """

    past_pose: torch.Tensor
    past_translation: torch.Tensor
    shape: torch.Tensor
    vertices: torch.Tensor
    velocities: torch.Tensor
    hand_to_goal: torch.Tensor
    hand_attention: torch.Tensor
    goal_bps: torch.Tensor
    goal_offsets: torch.Tensor | None = None
    goal_root: torch.Tensor | None = None
    past_contacts: torch.Tensor | None = None
    current_rotations: torch.Tensor | None = None

    def to_dict(self) -> dict[str, torch.Tensor]:
        """name -> tensor of the inputs that are present (not None)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if getattr(self, f.name) is not None}

    @classmethod
    def from_dict(cls, items: Mapping[str, torch.Tensor]) -> WindowInputs:
        """The inputs held in ``items`` (e.g. a training batch; other keys are ignored).

        Raises:
            ValueError: a required input (one without a default) is missing.
        """
        fields = dataclasses.fields(cls)
        missing = [f.name for f in fields
                   if f.default is dataclasses.MISSING and f.name not in items]
        if missing:
            raise ValueError(f"window inputs lack {missing}; build them with "
                             "goalgrasp.features.window_inputs.")
        return cls(**{f.name: items[f.name] for f in fields if f.name in items})


# --- the goal --------------------------------------------------------------------------------
@dataclass
class GoalContext:
    """What every window of a motion needs of its goal grasp (world frame, meters).

    Attributes:
        rotations: (B, J, 3, 3) goal joint rotations.
        translation: (B, 3) goal root position.
        vertices: (B, N, 3) goal body-sample vertices.
        hand: (B, H, 3) goal right-hand-sample vertices.
        bps: (B, K, 3) vectors from the basis points to the nearest goal-hand vertex, in the
            goal's body frame (axes ``frame``).
        frame: (B, 3, 3) the goal's body-frame axes (columns, world coordinates).
        object_centre: (B, 3) object bounding-box centre.
    """

    rotations: torch.Tensor
    translation: torch.Tensor
    vertices: torch.Tensor
    hand: torch.Tensor
    bps: torch.Tensor
    frame: torch.Tensor
    object_centre: torch.Tensor

    def index(self, rows: torch.Tensor) -> GoalContext:
        """The goals of ``rows`` (a LongTensor or bool mask)."""
        return GoalContext(**{f.name: getattr(self, f.name)[rows]
                              for f in dataclasses.fields(self)})


def goal_bps(bps: BPSBasis, hand: torch.Tensor, frame: torch.Tensor, origin: torch.Tensor,
             object_centre: torch.Tensor) -> torch.Tensor:
    """(B, K, 3) goal-hand BPS in the frame ``(frame, origin)``: vectors from the basis points
    (centred at ``object_centre`` (B, 3), world) to the nearest of ``hand`` (B, H, 3) world."""
    local = points_to_frame(hand, frame, origin)
    centre = points_to_frame(object_centre[:, None], frame, origin)[:, 0]
    return bps.encode_offsets(local, centre)


@torch.no_grad()
def goal_context(
    body: BodyModel,
    rotations: torch.Tensor,
    translation: torch.Tensor,
    shape: torch.Tensor,
    object_centre: torch.Tensor,
    bps: BPSBasis,
) -> GoalContext:
    """The :class:`GoalContext` of B goal grasps (world frame).

    Args:
        body: the body backend.
        rotations: (B, J, 3, 3) goal rotations; translation: (B, 3) root positions, meters.
        shape: (B, S) body shapes.
        object_centre: (B, 3) object bounding-box centres, meters.
        bps: the basis (``MNetFeatureConfig.bps_points`` points).
    """
    batch = rotations.shape[0]
    check_shape("rotations", rotations, (batch, body.num_joints, 3, 3))
    check_shape("translation", translation, (batch, 3))
    check_shape("object_centre", object_centre, (batch, 3))
    ids = body.regions.body_sample.to(body.device)
    rest = body.rest(shape.to(body.dtype), ids)
    verts = body.pose(rest, rotations.to(body.dtype), translation.to(body.dtype)).vertices.float()
    hand = verts[:, region_positions(body, body.regions.right_hand_sample)]
    frame, origin = body_frame(rotations[:, 0].float(), translation.float())
    return GoalContext(rotations=rotations.float(), translation=translation.float(),
                       vertices=verts, hand=hand,
                       bps=goal_bps(bps, hand, frame, origin, object_centre.float()),
                       frame=frame, object_centre=object_centre.float())


# --- foot contact ----------------------------------------------------------------------------
def _falling_ramp(x: torch.Tensor, middle: float) -> torch.Tensor:
    """1 below ``0.5 middle``, 0 above ``1.5 middle``, smoothstep between."""
    u = ((x - 0.5 * middle) / middle).clamp(0.0, 1.0)
    return 1.0 - u * u * (3.0 - 2.0 * u)


def foot_positions(body: BodyModel) -> tuple[torch.Tensor, torch.Tensor]:
    """Positions of the left and the right foot's vertices within the body sample (the
    ``feet`` of :func:`foot_contacts`)."""
    return (region_positions(body, body.regions.left_foot),
            region_positions(body, body.regions.right_foot))


def foot_contacts(
    vertices: torch.Tensor,
    previous: torch.Tensor,
    feet: tuple[torch.Tensor, torch.Tensor],
    fps: float,
    height: float = 0.04,
    speed: float = 0.5,
) -> torch.Tensor:
    """(..., 2) soft contact of the left and the right foot (module docstring), in [0, 1].

    Args:
        vertices: (..., N, 3) body-sample vertices of the frames, in a frame whose z is the
            height above the ground (the world, or a body frame), meters.
        previous: (..., N, 3) those of the frame before each (the frame itself where there is
            none: speed 0).
        feet: positions of each foot's vertices within the body sample
            (:func:`foot_positions`: left, right).
        fps: frames per second.
        height, speed: ``contact_height`` (m) and ``contact_speed`` (m/s).
    """
    if height <= 0 or speed <= 0:
        raise ValueError(f"contact height and speed must be > 0, got {height} m and {speed} "
                         "m/s; see MNetFeatureConfig.contact_height and contact_speed.")
    check_shape("previous", previous, tuple(vertices.shape))
    out = []
    for ids in feet:
        v, p = vertices[..., ids, :], previous[..., ids, :]
        slow = _falling_ramp((v[..., :2] - p[..., :2]).norm(dim=-1) * fps, speed)
        out.append((_falling_ramp(v[..., 2], height) * slow).amax(dim=-1))
    return torch.stack(out, dim=-1)


# --- windows ---------------------------------------------------------------------------------
def window_inputs(
    past_rotations: torch.Tensor,
    past_translation: torch.Tensor,
    previous_vertices: torch.Tensor,
    vertices: torch.Tensor,
    shape: torch.Tensor,
    goal: GoalContext,
    hand_positions: torch.Tensor,
    config: MNetFeatureConfig,
    past_vertices: torch.Tensor | None = None,
    feet: tuple[torch.Tensor, torch.Tensor] | None = None,
) -> tuple[WindowInputs, torch.Tensor, torch.Tensor]:
    """The network inputs of B windows (module docstring), from world-frame quantities.

    Args:
        past_rotations: (B, P, J, 3, 3) rotations of the last P frames (current last).
        past_translation: (B, P, 3) their root positions, meters.
        previous_vertices: (B, N, 3) body-sample vertices of the frame before the current.
        vertices: (B, N, 3) those of the current frame.
        shape: (B, S) body shapes.
        goal: the B goals.
        hand_positions: (H,) positions of the right-hand sample within the body sample.
        config: feature settings.
        past_vertices: (B, P + 1, N, 3) world body-sample vertices of the P past frames and of
            the frame before them (for their speeds), needed with ``config.contacts``.
        feet: :func:`foot_positions` (with ``contacts``).
    Returns:
        ``(inputs, R, origin)``: the :class:`WindowInputs` (``goal_offsets`` and ``goal_root``
        only with ``config.goal_body``) and the current body frame (B, 3, 3), (B, 3).
    """
    batch, past = past_rotations.shape[:2]
    check_shape("past_translation", past_translation, (batch, past, 3))
    check_shape("vertices", vertices, (batch, None, 3))
    check_shape("previous_vertices", previous_vertices, tuple(vertices.shape))
    R, origin = body_frame(past_rotations[:, -1, 0], past_translation[:, -1])
    rot = past_rotations.clone()
    rot[:, :, 0] = R.transpose(1, 2)[:, None] @ past_rotations[:, :, 0]
    cur_v = points_to_frame(vertices, R, origin)
    hand = cur_v[:, hand_positions]
    to_goal = points_to_frame(goal.hand, R, origin) - hand
    bps_world = goal.bps @ goal.frame.transpose(1, 2)
    inputs = {
        "past_pose": rotmat_to_6d(rot),
        "past_translation": points_to_frame(past_translation, R, origin),
        "shape": shape.float(),
        "vertices": cur_v,
        "velocities": directions_to_frame(vertices - previous_vertices, R) * config.fps,
        "hand_to_goal": to_goal,
        "hand_attention": interaction_attention(to_goal.norm(dim=-1), config.attention),
        "goal_bps": directions_to_frame(bps_world, R),
        "current_rotations": rot[:, -1],
    }
    if config.goal_body:
        goal_rot = R.transpose(1, 2) @ goal.rotations[:, 0]
        inputs["goal_offsets"] = points_to_frame(goal.vertices, R, origin) - cur_v
        inputs["goal_root"] = torch.cat([rotmat_to_6d(goal_rot), points_to_frame(
            goal.translation[:, None], R, origin)[:, 0]], dim=1)
    if config.contacts:
        if past_vertices is None or feet is None:
            raise ValueError("contacts=True needs past_vertices (B, P + 1, N, 3) and the feet "
                             "positions; pass them or build the features with contacts=False.")
        check_shape("past_vertices", past_vertices, (batch, past + 1, vertices.shape[1], 3))
        inputs["past_contacts"] = foot_contacts(
            past_vertices[:, 1:], past_vertices[:, :-1], feet, config.fps,
            config.contact_height, config.contact_speed)
    return WindowInputs(**{k: v.float() for k, v in inputs.items()}), R, origin
