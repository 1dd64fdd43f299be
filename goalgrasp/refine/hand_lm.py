"""Levenberg-Marquardt for finger settling: the same loss as Adam's, in a few second-order steps.

:func:`goalgrasp.refine.hand_contact.settle_fingers` with ``FingerSettleConfig.solver = "lm"``
minimises :func:`~goalgrasp.refine.hand_contact.settle_loss` over the right hand's anatomical
angle increments ``delta`` (B, L, 3) radians (Anny: L = 20, the wrist, metacarpals and
phalanges; P = 3 L = 60 variables per grasp), read at the C hand vertices that came near the
object.

Jacobians. Of the vertices with respect to the angles, analytic, as in foot planting
(:func:`~goalgrasp.refine.foot_lm.angle_jacobian`: linear blend skinning levers about each
joint, turned by the closed-form rates of
:meth:`~goalgrasp.body.limits.JointLimits.angle_rates`), (B, C, 3, P) meters per radian. Of
the signed distances (to the object, to the support) with respect to their vertices, by
autograd (gnet_lm's ``_rows``): each vertex's distance to its nearest triangle depends on
that vertex alone, so one backward pass gives every vertex's 1x3 block (the outward normal).

Residuals. Every term of the loss but the prior is a weighted squared hinge ``c relu(e)^2`` of
a violation ``e`` (meters or radians; violated where positive): each near vertex's depth
inside the object (``-sd``), each vertex's depth past the support's margin, each touching
finger's gap beyond ``contact`` (its closest vertex's distance minus ``contact``), each hand
angle's excess past its lower or upper limit. Linearised, ``e + de step``, the model of the
loss is a sum of squared hinges of linear functions plus the prior's quadratic: convex, but
not one quadratic. A term violated now that the step would satisfy must not count as a
residual (as a plain residual it would hold an inside vertex exactly on the surface, and the
steps stalled with fingers 2-3 mm deep in thin walls); one satisfied now that the step would
violate must. So each step is solved ``HINGE_ROUNDS`` times, each round's residuals being the
terms that the last round's step leaves violated (the first: those violated now; a
semi-smooth Newton iteration on the model), and the round with the lowest model wins. The
gap's Jacobian is a softmin blend of its finger's vertices' (``CONTACT_SOFT``, as the GNet
solver's ground), so that a step does not pull on one vertex that another replaces as the
closest.

Solve. The grasps are independent and every term is per grasp: ``(H + lambda diag(H)) step =
-g`` is a dense (P x P) system per grasp (``torch.linalg.solve``). A step is kept where the
true loss fell and refused otherwise, with lambda by Nielsen's rule
(:func:`~goalgrasp.refine.gnet_lm.nielsen_damping`): the loss never rises. The object surface
is queried once per step, at the candidate: a full nearest-triangle search (the steps move
fingertips by millimetres to centimetres, farther than a walk on the mesh reaches: with walks
the distances were wrong enough that steps were kept whose searched loss was 10-100x higher),
the distances and their Jacobian in one pass; the first linearisation reuses the search
:func:`settle_fingers` made. Fixed iteration count, no host reads in the loop.
Conventions: meters, radians, the body's dtype and device.
"""

from __future__ import annotations

import torch

from goalgrasp.refine.foot_lm import angle_jacobian
from goalgrasp.refine.gnet_lm import _rows, nielsen_damping, skinning_influence
from goalgrasp.refine.hand_contact import SettleProblem, settle_loss, settle_pose, settle_terms
from goalgrasp.refine.support_term import SUPPORT_MARGIN_M

__all__ = ["CONTACT_SOFT", "settle_levenberg_marquardt"]

#: Softmin temperature of a finger's closest vertices in the contact term's Jacobian, meters.
CONTACT_SOFT = 0.001
#: Solves per step (module docstring), each one (P x P) solve. On 24 GNet grasps of 6 built-in
#: objects (5 steps), 8 rounds reached a lower loss than 5 on 19, a higher one on 2 (median
#: over Adam's loss 0.51 against 0.66).
HINGE_ROUNDS = 8


class _Linearised:
    """Finger settling's loss at one ``delta`` (B, L, 3) with its linearisation (module
    docstring): loss (B,); the vertex terms' violations ``e`` (B, R) (violated where
    ``e > 0``), their Jacobian ``de`` (B, R, P) and weights ``c`` (B, R); the joint angles'
    distances past their lower and upper limits ``low``, ``high`` (B, P) (Jacobians -1 and
    1); P = 3 L."""

    def __init__(self, pb: SettleProblem, influence: torch.Tensor, share: torch.Tensor,
                 delta: torch.Tensor, faces: torch.Tensor | None = None) -> None:
        cfg = pb.config
        batch, p_dim = delta.shape[0], delta[0].numel()
        rot, angles = settle_pose(pb, delta)
        verts, jv = angle_jacobian(pb.poser, pb.limits, pb.joints, influence, share, rot,
                                   angles)                                  # (B, C, 3, P)
        if faces is None:
            faces = pb.posed.nearest_faces(verts)
        sd, d_sd = _rows(lambda q: pb.posed.signed_distance(q, faces)[..., None], verts)
        sd = sd[..., 0]
        j_sd = (d_sd[:, :, 0, None, :] @ jv)[:, :, 0]                        # (B, C, P)
        terms = [(-sd, -j_sd, cfg.penetration * pb.mask)]                     # depth inside
        support = None
        if pb.support is not None:
            support, d_s = _rows(lambda q: pb.support(q)[..., None], verts)
            support = support[..., 0]
            j_s = (d_s[:, :, 0, None, :] @ jv)[:, :, 0]                      # (B, C, P)
            terms.append((SUPPORT_MARGIN_M - support, -j_s,
                          torch.full_like(support, cfg.support)))
        if pb.fingers.shape[0]:
            per = torch.where(pb.fingers, sd[:, None], torch.inf)             # (B, K, C)
            closest = per.min(-1).values                                      # (B, K)
            blend = torch.softmax(-(per - closest[..., None]) / CONTACT_SOFT, -1)
            terms.append((closest - cfg.contact, blend @ j_sd, cfg.keep * pb.touching))
        self.e, self.de, self.c = (torch.cat(x, 1) for x in zip(*terms, strict=True))
        flat = angles.reshape(batch, p_dim)
        # An unlimited side (+-inf) is never violated; the clamp keeps its products finite.
        self.low = (pb.limits.lower.reshape(-1) - flat).clamp_min(-10.0)
        self.high = (flat - pb.limits.upper.reshape(-1)).clamp_min(-10.0)
        self.prior = pb.prior.expand(-1, 3).reshape(p_dim)                   # (P,)
        self.limits = cfg.limits
        self.delta = delta.reshape(batch, p_dim)
        self.loss = settle_terms(pb, delta, angles, sd, support)

    def model(self, step: torch.Tensor) -> torch.Tensor:
        """(B,) the loss that the linearisation predicts after ``step`` (B, P)."""
        e = self.e + (self.de @ step[..., None])[..., 0]
        over = torch.relu(self.low - step) + torch.relu(self.high + step)
        return ((self.c * torch.relu(e).square()).sum(-1)
                + self.limits * over.square().sum(-1)
                + (self.prior * (self.delta + step).square()).sum(-1))

    def system(self, step: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Gauss-Newton matrix ``J^T J`` (B, P, P) and gradient ``J^T r`` (B, P) (half the
        loss gradient) of the model's residuals at ``delta``, with the terms that ``step``
        (B, P) leaves violated in the linearisation as residuals."""
        e, de = self.e, self.de
        w = self.c * (e + (de @ step[..., None])[..., 0] > 0).to(e.dtype)
        low = (self.low - step > 0).to(e.dtype)
        high = (self.high + step > 0).to(e.dtype)
        hess = de.transpose(1, 2) @ (w[..., None] * de) + torch.diag_embed(
            self.prior + self.limits * (low + high))
        grad = ((de.transpose(1, 2) @ (w * e)[..., None])[..., 0] + self.prior * self.delta
                + self.limits * (high * self.high - low * self.low))
        return hess, grad

    def solve(self, lam: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, P) damped Gauss-Newton step for ``lam`` (B, 1) and (B,) the loss decrease the
        linearisation predicts for it. The model is a sum of squared hinges of linear
        functions (convex): its first solve takes the terms violated now as residuals, each
        further round (``HINGE_ROUNDS`` in all) those that the last round's step leaves
        violated; the step of the round whose model is lowest is returned."""
        zero = torch.zeros_like(self.delta)
        now = self.model(zero)
        step, best, best_model = zero, zero, now
        for _ in range(HINGE_ROUNDS):
            hess, grad = self.system(step)
            d = torch.diagonal(hess, dim1=-2, dim2=-1)
            step = -torch.linalg.solve(hess + torch.diag_embed(lam * d + 1e-9), grad)
            value = self.model(step)
            best = torch.where((value < best_model)[:, None], step, best)
            best_model = torch.minimum(value, best_model)
        return best, now - best_model

    def take(self, other: _Linearised, better: torch.Tensor) -> None:
        """Take ``other``'s state where ``better`` (B,) bool."""

        def pick(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
            return torch.where(better.reshape(-1, *[1] * (a.dim() - 1)), a, b)

        for name in ("loss", "e", "de", "c", "low", "high", "delta"):
            setattr(self, name, pick(getattr(other, name), getattr(self, name)))


def settle_levenberg_marquardt(problem: SettleProblem, faces: torch.Tensor,
                               iterations: int = 5, damping: float = 1e-3) -> torch.Tensor:
    """Hand angle increments (B, L, 3) radians minimising :func:`settle_loss` from zero with
    ``iterations`` damped Gauss-Newton steps (module docstring); ``faces`` (B, C): the near
    hand vertices' nearest triangles in the input pose; ``damping``: the first lambda."""
    pb = problem
    body = pb.poser.body
    influence, share = skinning_influence(body, pb.poser.rest.vertex_ids, pb.joints)
    delta = torch.zeros_like(pb.angles0)
    batch = delta.shape[0]
    with torch.no_grad():
        state = _Linearised(pb, influence, share, delta, faces)
        lam = torch.full((batch, 1), float(damping), dtype=delta.dtype, device=delta.device)
        nu = torch.full_like(lam, 2.0)
        for k in range(iterations):
            step, gain = state.solve(lam)                                     # (B, P)
            cand_delta = delta + step.reshape(delta.shape)
            if k + 1 < iterations:
                cand = _Linearised(pb, influence, share, cand_delta)
                cand_loss = cand.loss
            else:  # the last step's linearisation would not be read: its loss alone
                cand_loss = settle_loss(pb, cand_delta)[0]
            better = cand_loss < state.loss                                   # (B,)
            rho = (state.loss - cand_loss) / gain.clamp_min(1e-12)
            delta = torch.where(better[:, None, None], cand_delta, delta)
            if k + 1 < iterations:
                state.take(cand, better)
            lam, nu = nielsen_damping(lam, nu, better[:, None], rho[:, None])
    return delta
