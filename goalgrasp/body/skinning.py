"""Forward kinematics and linear blend skinning shared by every body backend.

Conventions (all backends): the model's rest frame is z-up, meters, the body faces -y and +x
is its left. ``rotations[:, j]`` rotates joint ``j`` (and its subtree) about the joint,
relative to its parent, in axes aligned with the rest frame; ``rotations[:, 0]`` is the root's
world orientation and ``translation`` the root joint's world position.

A backend may pose its identity rotations in a *reference* pose that differs from the rest
pose by per-joint rotations ``A_j`` (anny does: its identity pose keeps bone orientations the
same for every body shape). With ``F_j = F_parent(j) @ R_j`` the chained rotations,

    p_j = p_parent + F_parent A_parent (h_j - h_parent)     (joint positions)
    v   = sum_j w_j [F_j A_j (v_rest - h_j) + p_j]          (skinning)

where ``h`` are the rest joints. SMPL-X has ``A = I`` and this is ordinary LBS.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

__all__ = [
    "kinematic_levels",
    "reference_offsets",
    "forward_kinematics",
    "skinning_rotations",
    "linear_blend_skinning",
]


def kinematic_levels(parents: Sequence[int]) -> list[torch.Tensor]:
    """Joints grouped by depth (root first) so FK runs one batched product per level.

    Args:
        parents: (J,) parent index of each joint, -1 for the root (which must be joint 0);
            every parent must come before its children.
    Returns:
        list of LongTensors of joint indices, one per depth level after the root.
    """
    parents = [int(p) for p in parents]
    if not parents or parents[0] != -1 or any(p < 0 for p in parents[1:]):
        raise ValueError("parents must have the root at index 0 (parent -1) and one root only.")
    depth = [0] * len(parents)
    for j in range(1, len(parents)):
        if parents[j] >= j:
            raise ValueError(
                f"parents must list each parent before its children; joint {j} has parent "
                f"{parents[j]}."
            )
        depth[j] = depth[parents[j]] + 1
    return [
        torch.tensor([j for j in range(len(parents)) if depth[j] == d])
        for d in range(1, max(depth) + 1)
    ]


def reference_offsets(
    rest_joints: torch.Tensor, parents: torch.Tensor, orientations: torch.Tensor | None
) -> torch.Tensor:
    """(B, J, 3) each joint's offset from its parent in the reference pose (root: 0).

    Args:
        rest_joints: (B, J, 3) rest joint positions h.
        parents: (J,) parent indices (root -1).
        orientations: (B, J, 3, 3) rest-to-reference rotations A, or None for identity.
    """
    offsets = rest_joints - rest_joints[:, parents.clamp(min=0)]
    if orientations is not None:
        offsets = (orientations[:, parents.clamp(min=0)] @ offsets[..., None])[..., 0]
    return offsets


def forward_kinematics(
    rotations: torch.Tensor,
    translation: torch.Tensor,
    offsets: torch.Tensor,
    parents: torch.Tensor,
    levels: list[torch.Tensor],
) -> tuple[torch.Tensor, torch.Tensor]:
    """Chained rotations and world positions of all joints.

    Args:
        rotations: (B, J, 3, 3) local joint rotations (see module docstring).
        translation: (B, 3) world position of the root joint, meters.
        offsets: (B, J, 3) or (1, J, 3) from :func:`reference_offsets`.
        parents: (J,) LongTensor of parent indices (root: -1).
        levels: output of :func:`kinematic_levels`.
    Returns:
        chained rotations F (B, J, 3, 3) and joint positions (B, J, 3), world frame.
    """
    batch = rotations.shape[0]
    offsets = offsets.expand(batch, -1, -1)
    glob_r = rotations.new_empty(rotations.shape)
    glob_p = offsets.new_empty(offsets.shape)
    glob_r[:, 0] = rotations[:, 0]
    glob_p[:, 0] = translation
    for idx in levels:
        par = parents[idx]
        parent_r = glob_r[:, par]
        glob_r[:, idx] = parent_r @ rotations[:, idx]
        glob_p[:, idx] = glob_p[:, par] + (parent_r @ offsets[:, idx, :, None])[..., 0]
    return glob_r, glob_p


def skinning_rotations(chained: torch.Tensor, orientations: torch.Tensor | None) -> torch.Tensor:
    """(B, J, 3, 3) rotation each joint applies to its rest vertices, ``F_j A_j``."""
    return chained if orientations is None else chained @ orientations


def linear_blend_skinning(
    rest_vertices: torch.Tensor,
    weights: torch.Tensor,
    indices: torch.Tensor,
    rotations: torch.Tensor,
    joints: torch.Tensor,
    rest_joints: torch.Tensor,
) -> torch.Tensor:
    """Skin vertices with sparse per-vertex weights.

    Args:
        rest_vertices: (B, V, 3) vertices in the rest pose (shape and pose correctives applied).
        weights: (V, K) skinning weights of the K joints influencing each vertex (rows sum to 1).
        indices: (V, K) LongTensor of those joints.
        rotations: (B, J, 3, 3) from :func:`skinning_rotations`.
        joints: (B, J, 3) world joint positions.
        rest_joints: (B, J, 3) or (1, J, 3) rest joint positions.
    Returns:
        (B, V, 3) posed vertices in the world frame, meters.
    """
    batch, num_joints = rotations.shape[:2]
    rest_joints = rest_joints.expand(batch, -1, -1)
    # Per-joint rigid transform x -> G (x - h) + p as 12 numbers [G | p - G h].
    t = joints - (rotations @ rest_joints[..., None])[..., 0]
    transforms = torch.cat([rotations.flatten(-2), t], dim=-1)  # (B, J, 12)
    # Dense (V, J) weights: one matmul blends all transforms, far faster than gathers.
    dense = weights.new_zeros(weights.shape[0], num_joints).scatter_add_(1, indices, weights)
    blended = (dense @ transforms).unflatten(-1, (4, 3))  # (B, V, 4, 3): rows 0-2 = G, row 3 = t
    g = blended[..., :3, :]
    return (g * rest_vertices[..., None, :]).sum(-1) + blended[..., 3, :]
