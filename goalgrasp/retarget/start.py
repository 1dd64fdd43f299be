"""The fit's start pose: SMPL-X rotations carried over from Anny's bones, each bone then
swung (the smallest rotation) so that it points from its joint's target to its only child's
target. Anny's bones give the twist about each bone (which joint positions do not fix), the
targets give its direction (which Anny's twist bones, posed freely by the networks, blur).
Joints with several children (pelvis, upper spine, wrists) or none keep the carried rotation;
the jaw and the eyes are neutral (the identity).
"""

from __future__ import annotations

import torch

from goalgrasp.retarget.joint_map import JointMap
from goalgrasp.rotations import rotation_between

__all__ = ["start_pose", "local_from_global"]


def local_from_global(glob: torch.Tensor, parents: list[int]) -> torch.Tensor:
    """(T, J, 3, 3) local rotations from chained (world) ones ``glob`` (T, J, 3, 3)."""
    out = glob.clone()
    par = torch.tensor(parents[1:])
    out[:, 1:] = glob[:, par].transpose(-1, -2) @ glob[:, 1:]
    return out


def start_pose(carried: torch.Tensor, rest_joints: torch.Tensor, targets: torch.Tensor,
               parents: list[int], jmap: JointMap) -> torch.Tensor:
    """(T, J, 3, 3) local start rotations (module docstring).

    Args:
        carried: (T, J, 3, 3) chained rotations carried over from Anny.
        rest_joints: (J, 3) SMPL-X rest joints of the body's betas, meters.
        targets: (T, J, 3) joint targets, meters.
        parents: SMPL-X parents; jmap: the joint map (its neutral joints).
    """
    glob = carried.clone()
    n = len(parents)
    children = [[c for c in range(n) if parents[c] == j] for j in range(n)]
    neutral = torch.as_tensor(jmap.neutral)
    eye = torch.eye(3, dtype=glob.dtype)
    for j in range(n):
        if bool(neutral[j]):
            glob[:, j] = eye if j == 0 else glob[:, parents[j]]
            continue
        kids = [c for c in children[j] if not bool(neutral[c])]
        if len(kids) != 1:
            continue
        c = kids[0]
        bone = rest_joints[c] - rest_joints[j]                      # (3,)
        now = (glob[:, j] @ bone[:, None])[..., 0]                   # (T, 3)
        want = targets[:, c] - targets[:, j]
        ok = (want.norm(dim=-1) > 1e-6) & (now.norm(dim=-1) > 1e-6)
        swing = rotation_between(now / now.norm(dim=-1, keepdim=True).clamp_min(1e-9),
                                 want / want.norm(dim=-1, keepdim=True).clamp_min(1e-9))
        glob[:, j] = torch.where(ok[:, None, None], swing @ glob[:, j], glob[:, j])
    return local_from_global(glob, parents)
