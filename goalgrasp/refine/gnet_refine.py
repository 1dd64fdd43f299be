"""GNet refinement (DESIGN §7): optimise pose and translation so that the body agrees with
GNet's own Euclidean predictions.

Variables: the 6D form of every joint rotation and the root translation, started at the
network's output (so a refined grasp is still a valid rotation set). Terms per grasp (all
summed over the batch, so each grasp's optimisation is independent of the batch size):

- **offsets**: the true offsets from the right-hand-sample vertices to the nearest object
  surface point (:class:`~goalgrasp.objects.ObjectSurface`, exact and differentiable, or an
  :class:`~goalgrasp.objects.SDFGrid`, about 4x faster,
  :func:`~goalgrasp.objects.sdf_grid.grid_offsets`; both posed by
  :class:`~goalgrasp.objects.PosedSurfaces`) against
  the predicted ones, L1 weighted by ``exp(-w |d_pred|)`` (the interaction attention, w = 5);
- **head**: L1 between the unit head direction and the predicted one;
- **pose**: squared 6D distance to the prediction summed over the body joints, and over the
  right-hand joints with a smaller weight (the hand is coupled more loosely);
- **translation**: squared distance of the root to the prediction;
- **ground**: |height| of the lowest sole vertex (the soles touch z = 0);
- **penetration** (our addition; weight 0 turns it off): the summed depth of the
  right-hand-sample vertices inside the object;
- **support** (our addition, with a support): the summed depth of the body vertices near the
  support past a 3 mm margin (:mod:`goalgrasp.refine.support_term`): the vertices near it in
  the network's pose, and always the right-hand sample (the offsets term may pull the hand
  there from farther away: the README's mug grasp came down 11 cm into the table); never the
  feet, which foot planting moves out from under a table (here, the ground term and the support
  term together sank a body 10 cm into the floor to get a foot out through the table's bottom).

Adam, lr 5e-3, 200 iterations by default (fewer with ``tolerance``: it stops once the loss
stops falling, :mod:`goalgrasp.refine.convergence`; every weight in :class:`GNetRefineConfig`).
``solver="lm"``: Levenberg-Marquardt on the same loss (:mod:`goalgrasp.refine.gnet_lm`,
40 steps by default, about 3x less CPU time than Adam's 200).
Only the needed vertices are skinned (right-hand sample, head pair, soles). Objects may differ per
grasp: pass one surface per grasp (each in its canonical frame) and the object poses.
Conventions: world frame (or any frame shared by the poses and objects), meters, +z up.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from goalgrasp._checks import check_shape, check_solver_settings
from goalgrasp.body import BodyModel
from goalgrasp.features import head_direction, interaction_attention
from goalgrasp.objects import ObjectSurface, PosedSurfaces, SDFGrid
from goalgrasp.refine.convergence import Convergence
from goalgrasp.refine.gnet_lm import GNetProblem, levenberg_marquardt
from goalgrasp.refine.support_term import SupportDistance, support_candidates, support_penalty
from goalgrasp.rotations import rot6d_to_rotmat, rotmat_to_6d

__all__ = ["GNetRefineConfig", "GNetRefineResult", "refine_grasps"]


@dataclass
class GNetRefineConfig:
    """Weights and schedule of the GNet refinement."""

    solver: str = "lm"
    """``"lm"`` (Levenberg-Marquardt, :mod:`goalgrasp.refine.gnet_lm`: ``lm_iterations``
    damped Gauss-Newton steps; the default: with the shipped GNet its goals hold far more often
    than Adam's, for about 3x less CPU, docs/gnet.md) or ``"adam"`` (the paper's: ``iterations``
    steps of Adam at ``lr`` on the same loss)."""
    iterations: int = 200
    """Adam steps (at most)."""
    lm_iterations: int = 40
    """Levenberg-Marquardt steps (``solver="lm"``; 20 left the README's mug grasp, from 2 m,
    17 mm inside the table: the support term converges last)."""
    lm_damping: float = 1e-2
    """First Levenberg-Marquardt lambda (relative to the diagonal of J^T J)."""
    tolerance: float = 0.0
    """Stop early once the mean loss of a window of ``window`` steps falls by less than this
    share of the previous window's (:class:`~goalgrasp.refine.convergence.Convergence`; 0, the
    default: run every step; 0.01 halved the GNet refinement's time but raised the median foot
    sliding of ``benchmarks/refine_quality.py``'s scenes from 4 % to 11 %)."""
    window: int = 10
    """Steps per convergence window (the loss is read on the host once per window)."""
    lr: float = 5e-3
    """Adam learning rate (6D entries and meters)."""
    offsets: float = 1.0
    """Weight of the attention-weighted L1 hand-offset term."""
    head: float = 0.5
    """Weight of the L1 head-direction term."""
    pose: float = 0.05
    """Weight of the squared 6D distance of the body joints to the prediction."""
    hand_pose: float = 0.005
    """Weight of the same for the right-hand joints (looser)."""
    translation: float = 0.5
    """Weight of the squared root distance to the prediction, per m^2."""
    ground: float = 1.0
    """Weight of |lowest sole height|, per meter."""
    penetration: float = 0.05
    """Weight of the summed depth of right-hand-sample vertices inside the object, per meter
    (not in the paper; 0 turns it off, see docs/gnet.md for the measured trade-off)."""
    attention: float = 5.0
    """w of exp(-w |d_pred|), per meter."""
    support: float = 20.0
    """Weight of the summed depth of body vertices inside the support, per meter (0: off)."""

    def __post_init__(self) -> None:
        check_solver_settings(self, ("adam", "lm"), "1e-2")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class GNetRefineResult:
    """Refined grasps and the terms before and after (each (B,) per grasp).

    Attributes:
        rotations: (B, J, 3, 3) refined joint rotations.
        translation: (B, 3) refined root positions, meters.
        before, after: term name -> (B,) values (``offsets`` in meters, ``head``, ``pose``
            (already weighted by ``pose`` / ``hand_pose``), ``translation`` in m^2, ``ground``
            and ``penetration`` in meters).
    """

    rotations: torch.Tensor
    translation: torch.Tensor
    before: dict[str, torch.Tensor]
    after: dict[str, torch.Tensor]




def refine_grasps(
    body: BodyModel,
    rotations: torch.Tensor,
    translation: torch.Tensor,
    shape: torch.Tensor,
    hand_offsets: torch.Tensor,
    head_dir: torch.Tensor,
    surfaces: ObjectSurface | SDFGrid | Sequence[ObjectSurface | SDFGrid],
    object_poses: torch.Tensor | None = None,
    config: GNetRefineConfig | None = None,
    support: SupportDistance | None = None,
) -> GNetRefineResult:
    """Refine a batch of GNet grasps (module docstring).

    Args:
        body: the body model (float32 or float64; the inputs must share its dtype/device).
        rotations: (B, J, 3, 3) predicted joint rotations.
        translation: (B, 3) predicted root positions, meters.
        shape: (B, S) body shapes.
        hand_offsets: (B, H, 3) predicted offsets of the right-hand-sample vertices, meters.
        head_dir: (B, 3) predicted head directions (normalised here).
        surfaces: one :class:`ObjectSurface` (exact nearest points) or
            :class:`~goalgrasp.objects.SDFGrid` (faster,
            :func:`~goalgrasp.objects.sdf_grid.grid_offsets`) for all
            grasps, or one per grasp, each in the object's canonical frame (or already in the
            world frame with identity poses).
        object_poses: (B, 4, 4) object-to-world transforms (None: identity).
        config: weights and schedule.
        support: signed distance to the support in the grasps' frame (points (B, ..., P, 3)
            -> (B, ..., P), negative inside), or None (no support term).
    Returns:
        :class:`GNetRefineResult`.
    """
    cfg = config or GNetRefineConfig()
    regions = body.regions
    batch = rotations.shape[0]
    check_shape("rotations", rotations, (batch, body.num_joints, 3, 3))
    check_shape("translation", translation, (batch, 3))
    check_shape("shape", shape, (batch, body.shape_dim))
    n_hand = len(regions.right_hand_sample)
    check_shape("hand_offsets", hand_offsets, (batch, n_hand, 3))
    check_shape("head_dir", head_dir, (batch, 3))
    dtype, device = rotations.dtype, rotations.device
    if object_poses is None:
        object_poses = torch.eye(4, dtype=dtype, device=device).expand(batch, 4, 4)
    check_shape("object_poses", object_poses, (batch, 4, 4))
    posed = PosedSurfaces(surfaces, object_poses.to(dtype=dtype, device=device))

    ids = torch.cat([regions.right_hand_sample, regions.head_pair, regions.soles]).to(device)
    n_fixed = len(ids)
    if support is not None and cfg.support > 0:
        near = support_candidates(body, shape.to(dtype), rotations[:, None].detach(),
                                  translation[:, None].detach(), support).to(device)
        feet = torch.cat([regions.left_foot, regions.right_foot]).to(device)
        near = near[~torch.isin(near, torch.cat([ids[:n_hand], feet]))]  # the hand always is
        ids = torch.cat([ids, near])
    with torch.no_grad():
        rest = body.rest(shape.to(dtype), ids)
    hand_w = torch.ones(body.num_joints, dtype=dtype, device=device) * cfg.pose
    hand_w[body.roles.ids("hand", "right").to(device)] = cfg.hand_pose
    pred6 = rotmat_to_6d(rotations).detach()
    pred_t = translation.detach()
    target_off = hand_offsets.detach().to(dtype)
    att = interaction_attention(target_off.norm(dim=-1, keepdim=True), cfg.attention)
    target_head = head_dir.detach().to(dtype)
    target_head = target_head / target_head.norm(dim=-1, keepdim=True).clamp_min(1e-8)

    pair = torch.tensor([0, 1], device=device)  # the head pair's two vertices

    def terms(x6: torch.Tensor, xt: torch.Tensor) -> dict[str, torch.Tensor]:
        rot = rot6d_to_rotmat(x6)
        verts = body.pose(rest, rot, xt).vertices
        near = posed.nearest(verts[:, :n_hand])
        off, sd = near.offsets, near.signed_distances
        head = head_direction(verts[:, n_hand:n_hand + 2], pair)
        out = {
            "offsets": (att * (off - target_off).abs()).mean(dim=(1, 2)),
            "head": (head - target_head).abs().mean(-1),
            "pose": (((x6 - pred6) ** 2).sum(-1) * hand_w).sum(-1),
            "translation": ((xt - pred_t) ** 2).sum(-1),
            "ground": verts[:, n_hand + 2:n_fixed, 2].min(dim=1).values.abs(),
            "penetration": torch.relu(-sd).sum(-1),
        }
        if support is not None and cfg.support > 0:
            out["support"] = support_penalty(support(verts[:, :n_hand]))
            if len(ids) > n_fixed:
                out["support"] = out["support"] + support_penalty(support(verts[:, n_fixed:]))
        return out

    weights = {"offsets": cfg.offsets, "head": cfg.head, "pose": 1.0,
               "translation": cfg.translation, "ground": cfg.ground,
               "penetration": cfg.penetration, "support": cfg.support}
    with torch.no_grad():
        before = {k: v.detach() for k, v in terms(pred6, pred_t).items()}
    if cfg.solver == "lm":
        problem = GNetProblem(
            body=body, rest=rest, n_hand=n_hand, n_fixed=n_fixed, posed=posed,
            support=support if support is not None and cfg.support > 0 else None, attention=att,
            target_offsets=target_off, target_head=target_head, pred6=pred6, pred_t=pred_t,
            joint_weights=hand_w, weights=weights)
        rot, trans = levenberg_marquardt(problem, rot6d_to_rotmat(pred6), pred_t,
                                         cfg.lm_iterations, cfg.lm_damping)
        with torch.no_grad():
            after = {k: v.detach() for k, v in terms(rotmat_to_6d(rot), trans).items()}
        return GNetRefineResult(rotations=rot, translation=trans, before=before, after=after)
    x6 = pred6.clone().requires_grad_(True)
    xt = pred_t.clone().requires_grad_(True)
    opt = torch.optim.Adam([x6, xt], lr=cfg.lr)
    stop = Convergence(cfg.window, cfg.tolerance, min_iterations=2 * cfg.window)
    for _ in range(cfg.iterations):
        t = terms(x6, xt)
        loss = sum(weights[k] * v.sum() for k, v in t.items())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if stop.update(loss):
            break
    with torch.no_grad():
        after = {k: v.detach() for k, v in terms(x6, xt).items()}
        return GNetRefineResult(rotations=rot6d_to_rotmat(x6).detach(),
                                translation=xt.detach().clone(), before=before, after=after)
