"""Foot planting: remove foot sliding from a motion by moving the legs only.

An auto-regressive network's feet drift while they should stand. This clean-up (our addition
to GOAL's pipeline) finds, per foot, the runs of frames where the foot is low and slow (a
contact), pins the foot's sole vertices during each run where they were at the run's middle
frame, flattened onto the ground, and solves the leg joints (hips to ankles, in anatomical
angles, inside the joint limits) for it over all frames at once, with a smoothness term and a
pull towards the original angles. The root and the upper body are not touched, so the hand's
path and the grasp stay exactly as they were; the first and the last frame are kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from goalgrasp.body.base import BodyModel
from goalgrasp.body.limits import joint_limits

__all__ = ["FootPlantConfig", "foot_contacts_of", "plant_feet"]


@dataclass
class FootPlantConfig:
    """Contact detection and solve settings."""

    height: float = 0.05       #: a foot whose lowest sole vertex is below this (m) ...
    speed: float = 1.0         #: ... and whose sole centre moves slower than this (m/s) stands
    min_frames: int = 4        #: shorter contact runs are ignored
    iterations: int = 150
    lr: float = 0.02
    feet: float = 2e4          #: per m^2 of pinned sole vertex error
    ground: float = 2e4        #: per m^2 of sole vertex below the ground
    prior: float = 1.0         #: per rad^2 away from the original leg angles
    smooth: float = 100.0      #: per rad^2 of leg angle acceleration (per frame^2)
    limits: float = 1e3        #: per rad^2 beyond the joint limits


def _leg_joints(body: BodyModel) -> torch.Tensor:
    names = [n.lower() for n in body.joint_names]
    keys = ("upperleg", "lowerleg", "foot", "hip", "knee", "ankle")
    return torch.tensor([i for i, n in enumerate(names) if any(k in n for k in keys)
                         and "pelvis" not in n])


def foot_contacts_of(soles: torch.Tensor, fps: float, config: FootPlantConfig | None = None
                     ) -> torch.Tensor:
    """(T,) bool: the foot stands, from its sole vertices (T, n, 3)."""
    cfg = config or FootPlantConfig()
    low = soles[..., 2].min(dim=1).values < cfg.height
    centre = soles[..., :2].mean(1)
    speed = torch.zeros(len(soles), dtype=soles.dtype)
    speed[1:-1] = (centre[2:] - centre[:-2]).norm(dim=-1) * fps / 2
    if len(soles) > 1:
        speed[0], speed[-1] = speed[1], speed[-2]
    contact = low & (speed < cfg.speed)
    # Drop runs shorter than min_frames.
    out = contact.clone()
    t = 0
    while t < len(contact):
        if contact[t]:
            end = t
            while end < len(contact) and contact[end]:
                end += 1
            if end - t < cfg.min_frames:
                out[t:end] = False
            t = end
        else:
            t += 1
    return out


def plant_feet(
    body: BodyModel,
    rotations: torch.Tensor,
    translation: torch.Tensor,
    shape: torch.Tensor,
    fps: float = 30.0,
    config: FootPlantConfig | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Rotations (T, J, 3, 3) with planted feet; translation (T, 3) is returned unchanged.

    Args:
        rotations, translation: one motion's parameters (root joint world positions, m).
        shape: (1, S) its body shape.
    """
    cfg = config or FootPlantConfig()
    frames = rotations.shape[0]
    if frames < 3:
        return rotations, translation
    dtype = rotations.dtype
    limits = joint_limits(body)
    legs = _leg_joints(body)
    regions = body.regions
    soles = [regions.left_sole[::3], regions.right_sole[::3]]
    ids = torch.cat(soles).unique()
    pos = [torch.searchsorted(ids, s.contiguous()) for s in soles]
    rest = body.rest(shape, vertex_ids=ids)
    with torch.no_grad():
        v0 = body.pose(rest, rotations, translation).vertices
        angles0 = limits.angles(rotations)
    targets, weights = [], []
    for f in (0, 1):
        s = v0[:, pos[f]]
        contact = foot_contacts_of(s, fps, cfg)
        target = s.clone()
        t = 0
        while t < frames:
            if contact[t]:
                end = t
                while end < frames and contact[end]:
                    end += 1
                ref = s[(t + end) // 2].clone()
                ref[:, 2] -= ref[:, 2].min()          # its lowest vertex on the ground
                target[t:end] = ref
                t = end
            else:
                t += 1
        targets.append(target)
        weights.append(contact.to(dtype))
    if not any(bool(w.any()) for w in weights):
        return rotations, translation
    free = torch.zeros(frames, body.num_joints, 1, dtype=dtype)
    free[1:-1, legs] = 1.0
    delta = torch.zeros(frames, body.num_joints, 3, dtype=dtype, requires_grad=True)
    optim = torch.optim.Adam([delta], lr=cfg.lr)
    lower, upper = limits.lower.to(dtype), limits.upper.to(dtype)

    def evaluate():
        angles = angles0 + delta * free
        rot = limits.from_angles(angles)
        rot = torch.cat([rotations[:, :1], rot[:, 1:]], dim=1)
        v = body.pose(rest, rot, translation).vertices
        loss = 0.0
        for f in (0, 1):
            err = (v[:, pos[f]] - targets[f]).square().sum(-1).mean(-1)
            loss = loss + cfg.feet * (weights[f] * err).sum()
            loss = loss + cfg.ground * v[:, pos[f], 2].clamp(max=0).square().sum()
        loss = loss + cfg.prior * (delta * free).square().sum()
        acc = angles[2:] - 2 * angles[1:-1] + angles[:-2]
        loss = loss + cfg.smooth * (acc * free[1:-1]).square().sum()
        over = torch.relu(lower - angles) + torch.relu(angles - upper)
        loss = loss + cfg.limits * (over.square() * free).sum()
        return loss, rot

    for _ in range(cfg.iterations):
        optim.zero_grad(set_to_none=True)
        loss, _ = evaluate()
        loss.backward()
        optim.step()
    with torch.no_grad():
        _, rot = evaluate()
    out = rotations.clone()
    out[1:-1, legs] = rot[1:-1, legs].detach()
    return out, translation
