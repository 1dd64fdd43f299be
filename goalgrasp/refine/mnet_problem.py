"""The MNet refinement's loss, shared by its two solvers (Adam in
:mod:`goalgrasp.refine.mnet_refine`, Levenberg-Marquardt in :mod:`goalgrasp.refine.mnet_lm`).

The terms are those of :mod:`goalgrasp.refine.mnet_refine`'s docstring, per refined frame.
Conventions: world frame, meters, +z up, 30 fps.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from goalgrasp.body import BodyModel
from goalgrasp.body.base import RestState
from goalgrasp.refine.support_term import SupportDistance, support_penalty
from goalgrasp.rotations import rot6d_to_rotmat, rotmat_to_6d

__all__ = ["MNetProblem", "mnet_loss", "mnet_terms"]


@dataclass
class MNetProblem:
    """What the MNet refinement's loss needs (built by :func:`refine_motions`), for B motions
    of K = max n refined frames (index k - 1 holds refined frame k).

    Attributes:
        body: the body model; rest: the rest state of the vertices the terms read, B * K
            bodies (each motion's shape K times), vertices in order right-hand sample (H),
            soles, then support candidates (may be none).
        n_hand, n_fixed: H and H + the soles' count.
        support: world-frame signed distance to the support (points (..., P, 3) -> (..., P)),
            or None (no support term or no candidates).
        active: (B, K) bool, the optimised frames 1..n-1 (the others hold the goal grasp).
        path: (B, K, H, 3) the hand path points, meters.
        target6: (B, K, J, 6) the body targets in 6D; target_t: (B, K, 3) meters.
        target_sole: (B, K) the targets' lowest sole heights, meters.
        first6, first_t: (B, J, 6), (B, 3) frame ``t0`` (fixed); goal_r: (B, J, 3, 3),
            goal_t: (B, 3) the goal grasp (the frame after the last refined one).
        joint_weights: (J,) pose weight per joint (body / right hand).
        factors: term name -> weight of its (B, K) values in the loss.
    """

    body: BodyModel
    rest: RestState
    n_hand: int
    n_fixed: int
    support: SupportDistance | None
    active: torch.Tensor
    path: torch.Tensor
    target6: torch.Tensor
    target_t: torch.Tensor
    target_sole: torch.Tensor
    first6: torch.Tensor
    first_t: torch.Tensor
    goal_r: torch.Tensor
    goal_t: torch.Tensor
    joint_weights: torch.Tensor
    factors: dict[str, float]


def mnet_terms(pb: MNetProblem, x6: torch.Tensor, xt: torch.Tensor,
               rotations: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """The refinement's terms, name -> (B, K) per frame, at the 6D poses x6 (B, K, J, 6) and
    roots xt (B, K, 3) of the refined frames (the inactive ones read as the goal);
    ``rotations`` (B, K, J, 3, 3): x6's rotations, when they are at hand (else from x6)."""
    batch, frames = pb.active.shape
    goal6 = rotmat_to_6d(pb.goal_r)
    live = pb.active[..., None, None]
    m6 = torch.where(live, x6, goal6[:, None].expand_as(x6))
    mt = torch.where(pb.active[..., None], xt, pb.goal_t[:, None].expand_as(xt))
    rot = rot6d_to_rotmat(m6) if rotations is None else torch.where(
        live[..., None], rotations, pb.goal_r[:, None].expand_as(rotations))
    verts = pb.body.pose(pb.rest, rot.flatten(0, 1), mt.flatten(0, 1)
                         ).vertices.reshape(batch, frames, -1, 3)
    seq6 = torch.cat([pb.first6[:, None], m6, goal6[:, None]], 1)
    seqt = torch.cat([pb.first_t[:, None], mt, pb.goal_t[:, None]], 1)
    acc6 = (seq6[:, 2:] - 2 * seq6[:, 1:-1] + seq6[:, :-2]).pow(2).sum((-1, -2))
    acct = (seqt[:, 2:] - 2 * seqt[:, 1:-1] + seqt[:, :-2]).pow(2).sum(-1)
    n_hand, n_fixed = pb.n_hand, pb.n_fixed
    out = {
        "path": (verts[:, :, :n_hand] - pb.path).norm(dim=-1).mean(-1),
        "pose": (((m6 - pb.target6) ** 2).sum(-1) * pb.joint_weights).sum(-1),
        "translation": ((mt - pb.target_t) ** 2).sum(-1),
        "ground": (verts[:, :, n_hand:n_fixed, 2].min(-1).values - pb.target_sole).abs(),
        "smooth": acc6 + acct,
    }
    if pb.support is not None:
        out["support"] = support_penalty(pb.support(verts[:, :, n_fixed:]))
    return out


def mnet_loss(pb: MNetProblem, terms: dict[str, torch.Tensor]) -> torch.Tensor:
    """(B,) the weighted sum of :func:`mnet_terms` over each motion's optimised frames."""
    keep = pb.active.to(pb.target_t.dtype)
    return sum(pb.factors[name] * (value * keep).sum(1) for name, value in terms.items())
