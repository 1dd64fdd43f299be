"""A motion as a standard skeleton animation over its rest skeleton (shared by GLB and BVH).

Our body models pose with per-joint reference orientations (``goalgrasp.body.skinning``):
``G_j = F_j A_j`` is the rotation joint ``j`` applies to its rest vertices, ``F`` the chained
local rotations and ``A`` the rest-to-reference rotations (identity for SMPL-X). Rewritten over
the *rest* skeleton (the body's A-pose for its shape, joints ``h``) this is textbook forward
kinematics and linear blend skinning:

    local_j = G_parent^T G_j      (root: G_0)      offset_j = h_j - h_parent   (root: h_0)
    p_j = p_parent + G_parent offset_j             (root: p_0 = the motion's translation)
    v = sum_j w_j [G_j (v_rest - h_j) + p_j]       (inverse bind matrix of joint j: x - h_j)

so identity local rotations give the rest pose the mesh is bound in. Coordinates stay in the
project's world frame (z-up, meters); :data:`Z_UP_TO_Y_UP` converts for y-up formats.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from goalgrasp.body.base import BodyModel
from goalgrasp.motion import Motion

__all__ = ["SkeletonAnimation", "skeleton_animation", "forward_kinematics", "Z_UP_TO_Y_UP",
           "dominant_weights"]

#: (3, 3) change of axes from the project's z-up world to a y-up one: (x, y, z) -> (x, z, -y).
#: The body's forward (-y) becomes +z, glTF's "front", and up (+z) becomes +y.
Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

_FK_TOLERANCE = 1e-3  # meters: the body's FK must reproduce the motion's joints


@dataclass
class SkeletonAnimation:
    """A motion over its rest skeleton (float64, world frame, z-up, meters).

    Attributes:
        names: J joint names.
        parents: (J,) parent indices (root -1, parents before children).
        rest_joints: (J, 3) rest joint positions h of the motion's shape.
        offsets: (J, 3) ``h_j - h_parent``; the root's is ``h_0``.
        local_rotations: (T, J, 3, 3) rotations relative to the parent over the rest skeleton.
        root_positions: (T, 3) root joint world positions.
        rest_vertices: (V, 3) rest mesh of the motion's shape (the bind pose).
        fk_error: largest distance (m) between this animation's joints and the motion's.
    """

    names: list[str]
    parents: np.ndarray
    rest_joints: np.ndarray
    offsets: np.ndarray
    local_rotations: np.ndarray
    root_positions: np.ndarray
    rest_vertices: np.ndarray
    fk_error: float


def _check_body(motion: Motion, body: BodyModel) -> None:
    if motion.body_model != body.name:
        raise ValueError(f"the motion was made with body model {motion.body_model!r} but a "
                         f"{body.name!r} model was given; pass create_body("
                         f"{motion.body_model!r}).")
    if list(motion.joint_names) != list(body.joint_names):
        raise ValueError(f"the motion has {motion.num_joints} joints, the body model "
                         f"{body.num_joints} with other names; pass the model (rig) the motion "
                         "was made with.")
    if motion.num_vertices != body.num_vertices or motion.shape.shape[0] != body.shape_dim:
        raise ValueError(f"the motion has {motion.num_vertices} vertices and {len(motion.shape)} "
                         f"shape values, the body model {body.num_vertices} and "
                         f"{body.shape_dim}; pass the model the motion was made with.")


def forward_kinematics(parents: np.ndarray, offsets: np.ndarray, local_rotations: np.ndarray,
                       root_positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Global rotations (T, J, 3, 3) and joint positions (T, J, 3) of a skeleton animation.

    Args:
        parents: (J,) parent indices, root -1 first, parents before children.
        offsets: (J, 3) joint offsets from the parent (the root's is ignored).
        local_rotations: (T, J, 3, 3) rotations relative to the parent.
        root_positions: (T, 3) root positions.
    """
    glob = np.empty_like(local_rotations)
    pos = np.empty(local_rotations.shape[:2] + (3,))
    glob[:, 0], pos[:, 0] = local_rotations[:, 0], root_positions
    for j in range(1, len(parents)):
        p = int(parents[j])
        glob[:, j] = glob[:, p] @ local_rotations[:, j]
        pos[:, j] = pos[:, p] + glob[:, p] @ offsets[j]
    return glob, pos


def skeleton_animation(motion: Motion, body: BodyModel) -> SkeletonAnimation:
    """Re-express ``motion`` over the rest skeleton of ``body`` for the motion's shape.

    Raises:
        ValueError: ``body`` is not the model the motion was made with (name, joints, vertex
            count, or joints that its forward kinematics does not reproduce within 1 mm).
    """
    _check_body(motion, body)
    with torch.no_grad():
        shape = torch.as_tensor(motion.shape[None], dtype=body.dtype, device=body.device)
        rest = body.rest(shape)
    h = rest.joints[0].double().cpu().numpy()
    parents = np.asarray(motion.parents, dtype=np.int64)
    rot = motion.rotations.astype(np.float64)
    # Chained rotations F, then G = F A (A: rest-to-reference orientations).
    chained = np.empty_like(rot)
    chained[:, 0] = rot[:, 0]
    for j in range(1, len(parents)):
        chained[:, j] = chained[:, parents[j]] @ rot[:, j]
    if rest.orientations is not None:
        glob = chained @ rest.orientations[0].double().cpu().numpy()
    else:
        glob = chained
    local = glob.copy()
    local[:, 1:] = np.swapaxes(glob[:, parents[1:]], -1, -2) @ glob[:, 1:]
    offsets = h - h[np.maximum(parents, 0)]
    offsets[0] = h[0]
    root = motion.translation.astype(np.float64)
    _, joints = forward_kinematics(parents, offsets, local, root)
    error = float(np.linalg.norm(joints - motion.joints, axis=-1).max())
    if error > _FK_TOLERANCE:
        raise ValueError(f"the body model's forward kinematics misses the motion's joints by "
                         f"{error * 1000:.1f} mm; pass the body model (rig, SMPL-X file) the "
                         "motion was made with.")
    return SkeletonAnimation(
        names=list(motion.joint_names), parents=parents, rest_joints=h, offsets=offsets,
        local_rotations=local, root_positions=root,
        rest_vertices=rest.vertices[0].double().cpu().numpy(), fk_error=error,
    )


def dominant_weights(body: BodyModel, count: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``count`` strongest skinning influences per vertex, renormalised.

    Returns:
        joints (V, count) int64 (strongest first; unused slots 0) and weights (V, count)
        float64 summing to 1 per vertex (unused slots 0).
    """
    weights = body.skin_weights.double().cpu()
    indices = body.skin_indices.cpu()
    dense = torch.zeros(weights.shape[0], body.num_joints, dtype=torch.float64)
    dense.scatter_add_(1, indices, weights)  # merges repeated joints of one vertex
    count = min(count, body.num_joints)
    top_w, top_j = dense.topk(count, dim=1)
    top_w = top_w.clamp(min=0.0)
    top_w = top_w / top_w.sum(1, keepdim=True).clamp(min=1e-12)
    top_j = torch.where(top_w > 0, top_j, torch.zeros_like(top_j))
    return top_j.numpy(), top_w.numpy()
