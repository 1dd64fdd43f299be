"""Grounding the roll-out (our addition to the paper): a walking body stands on the floor.

MNet's roll-out can drift in height: in 8 of the 156 evaluation motions the body rose until its
lowest vertex was 10-47 cm above the floor, and foot planting, which moves the legs only, then
stretched the legs to reach the floor (feet sliding on 30-80 % of frames, a leg thrown at
40 m/s). Walking and reaching have no flight phase: at every frame one sole at least is on the
floor. So before the MNet refinement each frame's root is moved vertically by the height of
its lowest vertex, a sole's when it walks (down when the body floats, up when it is under
the floor),
smoothed over time (a Gaussian of ``smooth_frames``). The first frame (the start pose) is
kept, and the shift rises from none there over ``onset_frames``. Only the root height changes:
the pose and the horizontal path are MNet's.
Conventions (DESIGN §2): world frame, meters, +z up.
"""

from __future__ import annotations

import torch

from goalgrasp._checks import check_shape
from goalgrasp.body import BodyModel
from goalgrasp.features import repeat_rest
from goalgrasp.refine.smoothing import gaussian_smooth

__all__ = ["BODY_STRIDE", "ground_motions"]

#: Every this many vertices of the body are read for its lowest point (with all sole ones).
BODY_STRIDE = 8


def ground_motions(body: BodyModel, rotations: torch.Tensor, translation: torch.Tensor,
                   shape: torch.Tensor, lengths: torch.Tensor, smooth_frames: float = 3.0,
                   onset_frames: int = 5) -> torch.Tensor:
    """Root positions (B, T, 3) of B padded motions with their lowest vertex on the floor.

    Args:
        body: the body model (``regions.left_sole`` and ``right_sole`` and every
            :data:`BODY_STRIDE`-th vertex are read).
        rotations: (B, T, J, 3, 3) local rotations; translation: (B, T, 3) root, meters.
        shape: (B, S) body shapes.
        lengths: (B,) valid frames (the padding repeats the last frame's shift).
        smooth_frames: standard deviation of the temporal smoothing of the shift, frames.
        onset_frames: frames over which the shift rises from 0 at the first frame.
    Returns:
        (B, T, 3) translation (dtype and device as given); only the z column differs.
    """
    batch, frames = rotations.shape[:2]
    check_shape("rotations", rotations, (batch, frames, body.num_joints, 3, 3))
    check_shape("translation", translation, (batch, frames, 3))
    check_shape("shape", shape, (batch, body.shape_dim))
    check_shape("lengths", lengths, (batch,))
    if frames < 2:
        return translation
    dev, dtype = body.device, body.dtype
    given = translation
    rotations, translation = rotations.to(dev, dtype), translation.to(dev, dtype)
    regions = body.regions
    # The soles and a sample of the whole body: a body that MNet folds up (knees or seat
    # lower than the soles) stands on its lowest point, not through the floor.
    ids = torch.cat([regions.left_sole, regions.right_sole,
                     torch.arange(0, body.num_vertices, BODY_STRIDE)]).unique().to(dev)
    with torch.no_grad():
        rest = repeat_rest(body.rest(shape.to(dev, dtype), ids), frames)
        v = body.pose(rest, rotations.flatten(0, 1), translation.flatten(0, 1)).vertices
    height = v[..., 2].min(-1).values.reshape(batch, frames)                # (B, T)
    t = torch.arange(frames, device=dev)
    last = (lengths.to(dev) - 1).clamp(min=0)
    height = torch.gather(height, 1, torch.minimum(t[None], last[:, None]))  # padding: last
    height = gaussian_smooth(height, smooth_frames)
    ramp = (t.to(dtype) / max(onset_frames, 1)).clamp(max=1.0)
    out = translation.clone()
    out[..., 2] = translation[..., 2] - ramp * height
    return out.to(given)
