"""The per-frame fit: SMPL-X parameters that put its joints and surface points on targets.

All frames are solved at once (one batch): per frame the global orientation, the pelvis
translation, the 21 body joints and the 30 finger joints (full axis-angle hands, not PCA)
change by a local rotation ``R_j = R0_j exp(w_j)`` from a start pose (the rotations carried
over from Anny, :mod:`goalgrasp.retarget.calibrate`), the jaw and the eyes stay where the
start has them (neutral). Adam minimises, per frame,

    sum_j a_j |x_j - y_j|^2 + s mean_i |v_i - z_i|^2 + p |w|^2 + q |w_t - w_{t-1}|^2

(joints ``x`` against targets ``y`` with per-joint weights ``a``, surface points ``v`` of
the correspondence against ``z``; meters and radians), skinning only the corresponding
vertices, with a cosine-annealed step size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from goalgrasp.body.base import BodyModel
from goalgrasp.rotation_maps import rotvec_to_rotmat

__all__ = ["FitConfig", "FitResult", "fit_frames"]


@dataclass
class FitConfig:
    """Settings of :func:`fit_frames`."""

    iterations: int = 30
    lr: float = 0.005             #: Adam step on the rotation changes, radians
    lr_translation: float = 0.005  #: Adam step on the translation, meters
    surface: float = 0.3          #: weight of the mean squared surface error (joints: a_j)
    prior: float = 2e-4           #: per rad^2 of change from the start rotations
    smooth: float = 2e-3          #: per (rad / frame)^2 of the change's velocity


@dataclass
class FitResult:
    """Fitted parameters and the remaining errors.

    Attributes:
        rotations: (T, J, 3, 3) local rotations; translation: (T, 3) pelvis, meters.
        joint_errors: (T, J) distance of each joint to its target, meters.
        surface_errors: (T, K) distance of each surface point to its target, meters.
    """

    rotations: torch.Tensor
    translation: torch.Tensor
    joint_errors: torch.Tensor
    surface_errors: torch.Tensor


def fit_frames(
    body: BodyModel,
    shape: torch.Tensor,
    rotations: torch.Tensor,
    translation: torch.Tensor,
    joint_targets: torch.Tensor,
    joint_weights: torch.Tensor,
    surface_ids: torch.Tensor,
    surface_targets: torch.Tensor,
    free: torch.Tensor,
    config: FitConfig | None = None,
) -> FitResult:
    """Fit T frames (module docstring).

    Args:
        body: the target backend (SMPL-X).
        shape: (1, S) its shape.
        rotations: (T, J, 3, 3) start rotations; translation: (T, 3) start pelvis positions.
        joint_targets: (T, J, 3) meters; joint_weights: (J,) or (T, J) (0: not fitted).
        surface_ids: (K,) body vertices with targets ``surface_targets`` (T, K, 3), meters.
        free: (J,) bool, the joints whose rotation changes.
        config: settings.
    """
    cfg = config or FitConfig()
    dtype = body.dtype
    frames = rotations.shape[0]
    rest = body.rest(shape.to(dtype), surface_ids)
    weights = joint_weights.to(dtype).expand(frames, -1)[..., None]
    mask = free.to(dtype)[None, :, None]
    delta = torch.zeros(frames, body.num_joints, 3, dtype=dtype, requires_grad=True)
    shift = torch.zeros(frames, 3, dtype=dtype, requires_grad=True)
    opt = torch.optim.Adam([{"params": [delta], "lr": cfg.lr},
                            {"params": [shift], "lr": cfg.lr_translation}])

    def evaluate():
        w = delta * mask
        rot = rotations @ rotvec_to_rotmat(w)
        out = body.pose(rest, rot, translation + shift)
        return w, rot, out

    # Cosine-annealed steps: Adam moves every parameter by about its step size whatever the
    # gradient's size, so the steps must shrink for the fit to settle (a start already on the
    # targets stays on them).
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda i: 0.5 * (1.0 + math.cos(math.pi * i / max(cfg.iterations, 1))))
    for _ in range(cfg.iterations):
        w, _, out = evaluate()
        loss = (weights * (out.joints - joint_targets).square()).sum()
        if surface_ids.numel():
            err = (out.vertices - surface_targets).square().sum(-1)
            loss = loss + cfg.surface * err.mean(-1).sum()
        loss = loss + cfg.prior * w.square().sum()
        if frames > 1:
            loss = loss + cfg.smooth * (w[1:] - w[:-1]).square().sum()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
    with torch.no_grad():
        _, rot, out = evaluate()
        return FitResult(rotations=rot, translation=translation + shift,
                         joint_errors=(out.joints - joint_targets).norm(dim=-1),
                         surface_errors=(out.vertices - surface_targets).norm(dim=-1))
