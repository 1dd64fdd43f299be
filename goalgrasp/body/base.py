"""The body-model interface every backend implements.

World conventions (DESIGN §2): right-handed, +z up, ground z = 0, meters. Every backend is
expressed in one canonical rest frame: z-up, the body faces -y, +x is the body's left, so that
identity rotations give the same facing for every backend.

    out = body(rotations, translation, shape)   # (B,J,3,3), (B,3), (B,S)
    out.vertices  # (B,V,3) world frame, meters
    out.joints    # (B,J,3)

``rotations[:, j]`` is joint ``j``'s rotation relative to its parent in rest-frame-aligned
axes; ``rotations[:, 0]`` is the root's world orientation; ``translation`` is the world position
of the root joint (the pelvis), not an offset added to it.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from goalgrasp._checks import check_shape
from goalgrasp.body.roles import JointRoles
from goalgrasp.body.skinning import (
    forward_kinematics,
    kinematic_levels,
    linear_blend_skinning,
    reference_offsets,
    skinning_rotations,
)

__all__ = ["BodyOutput", "RestState", "BodyModel", "FORWARD", "UP"]

#: Forward direction of every backend's rest frame (the body faces -y).
FORWARD = (0.0, -1.0, 0.0)
#: Up direction of the world and of every backend's rest frame.
UP = (0.0, 0.0, 1.0)


@dataclass
class BodyOutput:
    """Result of a body-model forward pass, world frame, meters.

    Attributes:
        vertices: (B, V, 3) posed vertices (V = the requested subset size, if any).
        joints: (B, J, 3) joint positions.
        global_rotations: (B, J, 3, 3) rotation each joint applies to its rest-pose vertices
            (world frame), the product of the rotations along its chain.
    """

    vertices: torch.Tensor
    joints: torch.Tensor
    global_rotations: torch.Tensor


@dataclass
class RestState:
    """The rest (unposed) body for a batch of shapes; reuse it while the shape is fixed.

    Attributes:
        vertices: (B, V, 3) rest vertices (only the requested subset, if any).
        joints: (B, J, 3) rest joint positions.
        vertex_ids: (V,) LongTensor of the vertices held, or None for all of them.
        orientations: (B, J, 3, 3) rest-to-reference rotations of the joints, or None when the
            identity rotations give the rest pose (see ``skinning.py``).
    """

    vertices: torch.Tensor
    joints: torch.Tensor
    vertex_ids: torch.Tensor | None = None
    orientations: torch.Tensor | None = None


class BodyModel(torch.nn.Module):
    """Base class of the body backends: buffers only, no optimisable state.

    Subclasses set ``name``, ``joint_names``, ``parents`` (list, root -1 at index 0),
    ``roles`` (a :class:`~goalgrasp.body.roles.JointRoles` of those joints), the buffers
    ``faces`` (F, 3), ``skin_weights`` / ``skin_indices`` (V, K), and implement :meth:`rest`
    and :meth:`default_shape`; they may override :meth:`pose_correctives`.
    """

    name: str
    joint_names: list[str]
    parents: list[int]
    roles: JointRoles
    faces: torch.Tensor
    skin_weights: torch.Tensor
    skin_indices: torch.Tensor

    def _init_kinematics(self) -> None:
        levels = kinematic_levels(self.parents)
        self._level_names = [f"_fk_level_{i}" for i in range(len(levels))]
        for name, level in zip(self._level_names, levels, strict=True):
            self.register_buffer(name, level, persistent=False)  # moves with .to(device)
        self.register_buffer("parents_tensor", torch.tensor(self.parents), persistent=False)

    @property
    def fk_levels(self) -> list[torch.Tensor]:
        """The joints by depth (:func:`~goalgrasp.body.skinning.kinematic_levels`), on the
        body's device."""
        return [getattr(self, name) for name in self._level_names]

    # --- sizes ------------------------------------------------------------------------------
    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def num_vertices(self) -> int:
        return int(self.skin_weights.shape[0])

    @property
    def shape_dim(self) -> int:
        raise NotImplementedError(f"{type(self).__name__} must define shape_dim")

    @property
    def dtype(self) -> torch.dtype:
        return self.skin_weights.dtype

    @property
    def device(self) -> torch.device:
        return self.skin_weights.device

    def joint_index(self, name: str) -> int:
        """Index of the joint called ``name``; ValueError listing the names otherwise."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise ValueError(
                f"Unknown joint {name!r} for body model {self.name!r}; "
                f"available: {self.joint_names}"
            ) from None

    # --- to implement -----------------------------------------------------------------------
    def default_shape(self, batch_size: int = 1) -> torch.Tensor:
        """(B, S) the backend's average adult shape."""
        raise NotImplementedError(f"{type(self).__name__} must implement default_shape")

    def rest(self, shape: torch.Tensor, vertex_ids: torch.Tensor | None = None) -> RestState:
        """Rest vertices and joints for ``shape`` (B, S), optionally only ``vertex_ids``."""
        raise NotImplementedError(f"{type(self).__name__} must implement rest")

    def pose_correctives(
        self, rotations: torch.Tensor, rest: RestState
    ) -> torch.Tensor | None:
        """(B, V, 3) pose-dependent vertex offsets added before skinning, or None."""
        return None

    # --- shared -----------------------------------------------------------------------------
    def pose(
        self, rest: RestState, rotations: torch.Tensor, translation: torch.Tensor
    ) -> BodyOutput:
        """Pose a :class:`RestState` (batch 1 broadcasts over the pose batch).

        Args:
            rest: from :meth:`rest`.
            rotations: (B, J, 3, 3) local joint rotations.
            translation: (B, 3) root joint world position, meters.
        """
        batch = rotations.shape[0]
        check_shape("rotations", rotations, ("B", self.num_joints, 3, 3))
        if rotations.dtype != rest.joints.dtype or translation.dtype != rest.joints.dtype:
            raise TypeError(
                f"rotations ({rotations.dtype}) and translation ({translation.dtype}) must have "
                f"the body model's dtype ({rest.joints.dtype}); convert them or the model."
            )
        check_shape("translation", translation, (batch, 3))
        if rest.joints.shape[0] not in (1, batch):
            raise ValueError(
                f"shape batch ({rest.joints.shape[0]}) must be 1 or match the pose batch ({batch})."
            )
        offsets = reference_offsets(rest.joints, self.parents_tensor, rest.orientations)
        chained, joints = forward_kinematics(
            rotations, translation, offsets, self.parents_tensor, self.fk_levels
        )
        glob_r = skinning_rotations(chained, rest.orientations)
        rest_vertices = rest.vertices.expand(batch, -1, -1)
        correctives = self.pose_correctives(rotations, rest)
        if correctives is not None:
            rest_vertices = rest_vertices + correctives
        ids = rest.vertex_ids
        weights = self.skin_weights if ids is None else self.skin_weights[ids]
        indices = self.skin_indices if ids is None else self.skin_indices[ids]
        vertices = linear_blend_skinning(
            rest_vertices, weights, indices, glob_r, joints, rest.joints
        )
        return BodyOutput(vertices=vertices, joints=joints, global_rotations=glob_r)

    def forward(
        self,
        rotations: torch.Tensor,
        translation: torch.Tensor,
        shape: torch.Tensor,
        vertex_ids: torch.Tensor | None = None,
    ) -> BodyOutput:
        """Posed body in the world frame.

        Args:
            rotations: (B, J, 3, 3) local joint rotations (module docstring).
            translation: (B, 3) world position of the root joint, meters.
            shape: (B, S) or (1, S) shape parameters of the backend.
            vertex_ids: optional (V',) LongTensor: skin only these vertices (DESIGN §10).
        Returns:
            :class:`BodyOutput` with vertices (B, V or V', 3) and joints (B, J, 3).
        """
        check_shape("shape", shape, (None, self.shape_dim))
        return self.pose(self.rest(shape, vertex_ids), rotations, translation)

    def identity_pose(self, batch_size: int = 1) -> torch.Tensor:
        """(B, J, 3, 3) identity rotations (the rest pose)."""
        eye = torch.eye(3, dtype=self.dtype, device=self.device)
        return eye.expand(batch_size, self.num_joints, 3, 3).clone()
