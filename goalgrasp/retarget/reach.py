"""The reach: the grasping hand brought to where Anny's hand grasped.

The fit carries every SMPL-X joint along with Anny's bones by its rest offset, which keeps
the pose faithful but leaves SMPL-X's wrist a few centimetres from Anny's wherever the two
arms differ. Over the :data:`~goalgrasp.retarget.hand.FADE` frames before the grasp (and
after it) this step re-fits the grasping arm and hand only (clavicle to fingertips) so that
the wrist and fingers meet targets anchored at Anny's wrist
(:attr:`~goalgrasp.retarget.calibrate.Calibration.hand_offsets`), their weight rising
smoothly from 0 to full at the grasp, every other joint held where the fit put it (the root
and translation do not move).
"""

from __future__ import annotations

import torch

from goalgrasp.body.base import BodyModel
from goalgrasp.retarget.fit import FitConfig, fit_frames

__all__ = ["reach_weights", "reach"]


def reach_weights(frames: int, grasp_frame: int, fade: int, dtype=torch.float32) -> torch.Tensor:
    """(T,) 0 before ``grasp_frame - fade``, rising as a smoothstep to 1 at the grasp, 1 after."""
    t = torch.arange(frames, dtype=dtype)
    x = ((t - (grasp_frame - fade)) / max(fade, 1)).clamp(0.0, 1.0)
    return x * x * (3 - 2 * x)


def reach(body: BodyModel, shape: torch.Tensor, rotations: torch.Tensor,
          translation: torch.Tensor, hand_targets: torch.Tensor, grasp_frame: int, hand: str,
          fade: int, weight: float = 4.0, iterations: int = 30) -> torch.Tensor:
    """(T, J, 3, 3) rotations with the grasping arm re-fitted (module docstring).

    Args:
        shape: (1, S); rotations (T, J, 3, 3); translation (T, 3), meters.
        hand_targets: (T, J, 3) targets of the hand joints anchored at Anny's wrist, meters.
        grasp_frame, hand: the grasp's frame and hand; fade: frames of the rise.
        weight: the hand joints' weight at the grasp (held joints: 1).
    """
    first = max(0, int(grasp_frame) - int(fade))
    rot, trans = rotations[first:], translation[first:]
    with torch.no_grad():
        now = body(rot, trans, shape).joints
    hand_ids = body.roles.ids("hand", hand)
    free = body.roles.mask("arm", "hand", side=hand)
    ramp = reach_weights(rotations.shape[0], grasp_frame, fade, rotations.dtype)[first:]
    targets = now.clone()
    targets[:, hand_ids] = hand_targets[first:, hand_ids]
    weights = torch.ones(rot.shape[0], body.num_joints, dtype=rotations.dtype)
    weights[:, hand_ids] = weight * ramp[:, None]
    weights[:, hand_ids] += 1.0 - ramp[:, None]   # before the rise: held where they are
    targets[:, hand_ids] = (ramp[:, None, None] * targets[:, hand_ids]
                            + (1 - ramp[:, None, None]) * now[:, hand_ids])
    cfg = FitConfig(iterations=iterations, lr_translation=0.0, surface=0.0)
    empty = torch.zeros(0, dtype=torch.long)
    fitted = fit_frames(body, shape, rot, trans, targets, weights, empty,
                        torch.zeros(rot.shape[0], 0, 3, dtype=rotations.dtype), free, cfg)
    out = rotations.clone()
    out[first:] = fitted.rotations
    return out


