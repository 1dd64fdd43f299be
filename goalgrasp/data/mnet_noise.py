"""Noise on the past frames of MNet's training windows (our addition, issue 15).

A roll-out feeds the network its own, imperfect frames, so training may perturb the frames of
a window *before* the current one (:class:`MNetInputNoise`, training split only): each joint
rotation (the root's too) by a random rotation (rotation vector ~ N(0, ``rotation``^2) per
axis, radians) and the root position by N(0, ``translation``^2) per axis (meters); their
body-sample vertices are skinned again, so the past pose, translation, the velocities and the
past contacts all follow from the perturbed frames. The current frame, hence the body frame,
the targets and the composition of the predictions, is untouched. A frame repeated in the
window (the start padding) gets one perturbation, and one equal to the current frame none, so
a padded start still has zero velocity. The draw uses torch's global generator, which the
trainer reseeds from ``(seed, epoch, rank)`` every epoch: training stays deterministic with
its seed. Used by :class:`goalgrasp.data.mnet_set.MNetWindowDataset`.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from goalgrasp._config import DictConfig
from goalgrasp.body import BodyModel
from goalgrasp.features import repeat_rest
from goalgrasp.rotation_maps import rotvec_to_rotmat

__all__ = ["MNetInputNoise", "perturb_history"]


@dataclass
class MNetInputNoise(DictConfig):
    """Noise on the frames before the current one in training windows (module docstring).

    The defaults, about 1.5 degrees of rotation per joint and 0.9 cm of root position on
    average, are of the order of the shipped network's one-step errors (1.2 degrees, 1 cm).
    """

    enabled: bool = True
    """Perturb the training windows' past frames (the validation ones never)."""
    rotation: float = 0.015
    """Standard deviation of each rotation-vector component, radians."""
    translation: float = 0.005
    """Standard deviation of each root position component, meters."""

    @property
    def active(self) -> bool:
        return self.enabled and (self.rotation > 0 or self.translation > 0)


@torch.no_grad()
def perturb_history(noise: MNetInputNoise, body: BodyModel, contacts: bool,
                    feet: tuple[torch.Tensor, torch.Tensor], hist: torch.Tensor,
                    seq: torch.Tensor, rot: torch.Tensor, trans: torch.Tensor,
                    verts: torch.Tensor, shapes: torch.Tensor
                    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The window frames ``hist`` (B, P + 1) (rotations (B, P + 1, J, 3, 3), root positions
    (B, P + 1, 3), body-sample vertices (B, P + 1, N, 3), world; of the sequences ``seq``
    (B,) whose shapes are ``shapes`` (B, S)) with the input noise (module docstring) on all
    but the current, last one. The vertices the inputs read are skinned again: all of
    the frame before the current (velocities) and, with contacts, the feet of the earlier
    ones; the others keep their stored positions. ``noise``: the settings; ``body``: the
    backend; ``contacts``: the windows give contacts; ``feet``: the feet's positions within
    the body sample (:func:`~goalgrasp.features.foot_positions`)."""
    batch, slots, joints = rot.shape[:3]
    rv = torch.randn(batch, slots, joints, 3) * noise.rotation
    dt = torch.randn(batch, slots, 3) * noise.translation
    rv[:, -1], dt[:, -1] = 0.0, 0.0
    for k in range(slots - 2, -1, -1):  # a repeated frame: one perturbation
        same = hist[:, k] == hist[:, k + 1]
        rv[same, k], dt[same, k] = rv[same, k + 1], dt[same, k + 1]
    moved = (rv.flatten(2).abs().amax(-1) > 0) | (dt.abs().amax(-1) > 0)
    rot = torch.where(moved[..., None, None, None], rot @ rotvec_to_rotmat(rv), rot)
    trans = trans + dt
    verts = verts.clone()
    dev, dtype = body.device, body.dtype
    unique, rows = torch.unique(seq, return_inverse=True)
    first = torch.zeros(len(unique), dtype=torch.long).scatter_(
        0, rows, torch.arange(batch))
    sample = body.regions.body_sample.to(dev)
    feet_ids = torch.cat(feet)
    parts = [(slots - 2, sample, slice(None))]  # the frame before the current: all
    if contacts and slots > 2:
        parts.append((slice(0, slots - 2), sample[feet_ids.to(dev)], feet_ids))
    for slot, ids, cols in parts:
        r, t = rot[:, slot], trans[:, slot]
        times = 1 if isinstance(slot, int) else r.shape[1]
        rest = repeat_rest(body.rest(shapes[first].to(dev, dtype), ids), times,
                           rows.to(dev))
        posed = body.pose(rest, r.reshape(-1, joints, 3, 3).to(dev, dtype),
                          t.reshape(-1, 3).to(dev, dtype)).vertices.float().cpu()
        posed = posed.reshape(batch, times, -1, 3)
        keep = moved[:, slot].reshape(batch, times)[..., None, None]
        # A copy: written back in place, a view of ``verts`` may overlap its target.
        view = verts[:, slot].reshape(batch, times, verts.shape[2], 3).clone()
        view[:, :, cols] = torch.where(keep, posed, view[:, :, cols])
        verts[:, slot] = view.reshape(verts[:, slot].shape)
    return rot, trans, verts
