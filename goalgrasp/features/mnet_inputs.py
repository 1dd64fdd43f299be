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
- ``current_rotations`` (J, 3, 3): the current frame's rotations (root in the frame), for
  composing the predictions (not a network input).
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
    "goal_bps",
    "goal_context",
    "window_inputs",
]

#: The network inputs of a window (``goal_offsets`` and ``goal_root`` only with ``goal_body``).
INPUT_KEYS = ("past_pose", "past_translation", "shape", "vertices", "velocities",
              "hand_to_goal", "hand_attention", "goal_bps", "goal_offsets", "goal_root")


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
    return WindowInputs(**{k: v.float() for k, v in inputs.items()}), R, origin
