"""The right hand as a grasping tool: its palm frame, finger flexion and placement.

While searching for a hand grasp, the body "floats": every joint keeps its identity rotation
except the fingers, and the *root* rotation and translation put the hand where it is wanted
(only the hand's vertices are skinned). The whole-body solve then brings the real body to the
same hand pose.

Palm frame (measured on the backend's reference pose, for the given shape):
``d`` wrist -> mean of the index and pinky knuckles (the fingers' direction), ``l`` pinky ->
index knuckle made orthogonal to d (towards the thumb), ``p = l x d`` the palm normal (out of
the palm), and the palm centre the mean of the palmar palm vertices. The frame matrix is
``H = [d, p, l]`` (right-handed). Fingers move in the anatomical angles of
:mod:`goalgrasp.body.limits` (flexion curls towards the palm; the thumb's carpometacarpal
flexion and palmar abduction oppose it), so closing a hand never leaves the joint limits.
"""

from __future__ import annotations

import torch

from goalgrasp.body.base import BodyModel
from goalgrasp.body.limits import joint_limits
from goalgrasp.body.regions import FINGERS

__all__ = ["RightHand"]


def _unit(v: torch.Tensor) -> torch.Tensor:
    return v / v.norm(dim=-1, keepdim=True).clamp(min=1e-12)


class RightHand:
    """The right hand of one body shape, for grasp search.

    Args:
        body: a body model (its joints from ``body.roles``).
        shape: (1, S) body shape.
    """

    def __init__(self, body: BodyModel, shape: torch.Tensor) -> None:
        roles = body.roles
        self.body = body
        self.vertex_ids = body.regions.right_hand.to(body.device)
        self.rest = body.rest(shape, vertex_ids=self.vertex_ids)
        dtype, device = body.dtype, body.device
        eye = body.identity_pose(1)
        with torch.no_grad():
            ref = body.pose(self.rest, eye, torch.zeros(1, 3, dtype=dtype, device=device))
        joints, verts = ref.joints[0], ref.vertices[0]
        wrist = joints[roles.index("wrist", "right")]
        k_index, k_pinky = (joints[int(roles.ids(f, "right")[0])] for f in ("index", "pinky"))
        d = _unit((k_index + k_pinky) / 2 - wrist)
        lat = k_index - k_pinky
        lat = _unit(lat - (lat @ d) * d)
        p = torch.linalg.cross(lat, d)
        self.frame = torch.stack([d, p, lat], dim=-1)  # columns d, p, l

        # Vertex groups within the right-hand vertex list.
        dominant = body.skin_indices[self.vertex_ids, body.skin_weights[self.vertex_ids].argmax(1)]
        self.segments: dict[str, list[torch.Tensor]] = {}
        finger_joint_ids = []
        for name in FINGERS:
            ids = roles.ids(name, "right").tolist()
            finger_joint_ids += ids
            self.segments[name] = [torch.nonzero(dominant == i)[:, 0] for i in ids]
        self.finger_joint_ids = torch.tensor(finger_joint_ids, device=device)
        palm = torch.nonzero(~torch.isin(dominant, self.finger_joint_ids))[:, 0]
        height = (verts[palm] - verts[palm].mean(0)) @ p
        self.palm_ids = palm
        self.palmar_ids = palm[height > 0.5 * height.max()]
        self.palm_centre = verts[self.palmar_ids].mean(0)
        self.tip_ids = {name: segs[2] for name, segs in self.segments.items()}
        #: (5,) knuckle-to-fingertip length of each finger, meters.
        self.finger_lengths = torch.stack([
            (verts[self.tip_ids[n]] - joints[int(roles.ids(n, "right")[0])]).norm(dim=-1).max()
            for n in FINGERS])

        # Finger motion in anatomical angles (goalgrasp.body.limits): flexion added to the
        # reference pose's, so zero flexion is the reference hand and the limits hold.
        self.limits = joint_limits(body)
        with torch.no_grad():
            self.base_angles = self.limits.angles(eye)[0]  # (J, 3)
        grid = self.finger_joint_ids.view(5, 3)
        #: (5, 3) largest added flexion of each finger joint before its limit, radians.
        self.flex_max = (self.limits.upper[grid, 0] - self.base_angles[grid, 0]).clamp(min=0)

    def finger_rotations(self, flex: torch.Tensor, opposition: torch.Tensor,
                         abduction: torch.Tensor | None = None) -> torch.Tensor:
        """(C, J, 3, 3) identity rotations except the fingers.

        Args:
            flex: (C, 5, 3) flexion (radians) added to each finger joint's reference flexion,
                proximal first; clamped to the joint limits.
            opposition: (C,) thumb opposition, radians: carpometacarpal flexion (across the
                palm), with half as much palmar abduction unless ``abduction`` is given.
            abduction: (C,) thumb palmar abduction (out of the palm, towards what it holds)
                added to the reference pose's, radians; None: ``0.5 * opposition``.
        """
        batch = flex.shape[0]
        grid = self.finger_joint_ids.view(5, 3)
        angles = self.base_angles.to(flex.dtype).expand(batch, -1, -1).clone()
        angles[:, grid, 0] = angles[:, grid, 0] + flex
        thumb = grid[0, 0]
        angles[:, thumb, 0] = angles[:, thumb, 0] + opposition
        angles[:, thumb, 1] = angles[:, thumb, 1] + (
            0.5 * opposition if abduction is None else abduction)
        lower, upper = self.limits.lower.to(flex.dtype), self.limits.upper.to(flex.dtype)
        angles = torch.maximum(torch.minimum(angles, upper), lower)
        local = self.limits.from_angles(angles)
        rot = self.body.identity_pose(batch).to(flex.dtype)
        rot[:, self.finger_joint_ids] = local[:, self.finger_joint_ids]
        return rot

    def placement(
        self, palm_frame: torch.Tensor, palm_centre: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Root rotation (C, 3, 3) and translation (C, 3) putting the reference palm frame at
        ``palm_frame`` (C, 3, 3) (columns d, p, l) and its centre at ``palm_centre`` (C, 3)."""
        root = palm_frame @ self.frame.to(palm_frame.dtype).T
        translation = palm_centre - (root @ self.palm_centre.to(palm_frame.dtype)[:, None])[..., 0]
        return root, translation

    def hand_vertices(self, rotations: torch.Tensor, translation: torch.Tensor) -> torch.Tensor:
        """(C, K, 3) right-hand vertices (all of ``regions.right_hand``), world frame."""
        return self.body.pose(self.rest, rotations, translation).vertices
