"""Levenberg-Marquardt for foot planting: the same loss as Adam's, in a few second-order steps.

:func:`goalgrasp.refine.foot_contact.plant_feet` with ``FootPlantConfig.solver = "lm"``
minimises :func:`~goalgrasp.refine.foot_contact.plant_loss` over the leg joints' anatomical
angle increments ``delta`` (B, T, L, 3) (the first frame and the padding held).

Jacobians, per frame. Of the vertices with respect to each leg joint's world-frame rotation
increment ``w_a`` (about the joint), analytic as in :mod:`goalgrasp.refine.gnet_lm`: vertex v
moves by ``w_a x (u_va - s_va p_a)`` (``s_va`` its summed skinning weight on joints at or below
a, ``u_va`` the same blend of their transforms applied to it, ``p_a`` the joint's position).
Of ``w_a`` with respect to the joint's three angles: ``F_p xi_k``, where ``xi_k`` is the
parent-frame rotation rate of ``from_angles`` along angle k
(:meth:`~goalgrasp.body.limits.JointLimits.angle_rates`, closed form) and ``F_p`` the
parent's world rotation.

Residuals. Squared terms as they are: the pinned sole vertices, the leg vertices below the
floor, the pull toward the input angles, the joint-limit excess and the angle accelerations.
The support term (summed depth e past the margin, an L1 term ``c e``) is iteratively
reweighted: ``r = sqrt(c max(e, eps) / 2)`` with ``dr = sqrt(c / (2 max(e, eps))) de``, so that
``r^2`` has the term's gradient at the current depth and a curvature of ``c / max(e, eps)``.

Solve. Every term but the accelerations is per frame, so the Gauss-Newton matrix is block
banded: a (3L x 3L) block per frame plus the second differences, which couple each angle to
its own values two frames either side. ``(H + lambda diag(H)) step = -g`` is solved per motion
by a block-banded Cholesky factorisation, a loop over the frames with (B, 3L, 3L) blocks (no
host reads). A step is kept where the true loss fell and refused otherwise, with lambda by
Nielsen's rule, as in the GNet refinement's solver: the loss never rises.
Conventions: meters, radians, the body's dtype and device.
"""

from __future__ import annotations

import torch

from goalgrasp.body.limits import JointLimits
from goalgrasp.refine.banded import band_matvec, band_solve
from goalgrasp.refine.foot_contact import PlantProblem, plant_loss
from goalgrasp.refine.gnet_lm import (
    IRLS_EPS,
    _rows,
    nielsen_damping,
    skinning_influence,
    skinning_levers,
)
from goalgrasp.refine.partial_pose import PartialPose
from goalgrasp.refine.support_term import SUPPORT_MARGIN_M

__all__ = ["angle_jacobian", "plant_levenberg_marquardt"]


def angle_jacobian(poser: PartialPose, limits: JointLimits, moving: torch.Tensor,
                   influence: torch.Tensor, share: torch.Tensor, rotations: torch.Tensor,
                   angles: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Posed vertices (N, V, 3) of ``poser`` (meters, no gradient) for rotations (N, J, 3, 3)
    whose joints ``moving`` (A,) have the anatomical angles ``angles`` (N, A, 3) of ``limits``
    (theirs), and the vertices' Jacobian (N, V, 3, 3 A) with respect to those angles, meters
    per radian (module docstring; also the finger settling's, :mod:`.hand_lm`).

    ``influence`` (V, A, K) and ``share`` (V, A):
    :func:`~goalgrasp.refine.gnet_lm.skinning_influence` of the poser's vertices and
    ``moving``. Every moving joint has a parent (the root's frame is not an anatomical
    angle)."""
    with torch.no_grad():
        verts, glob, joints = poser.pose(rotations)                          # (N, V, 3) ...
    rest = poser.rest
    n = verts.shape[0]
    chained = glob if rest.orientations is None else glob @ rest.orientations.transpose(-1, -2)
    # Vertex levers of the world-frame increments of the moving joints (N, V, A, 3).
    lever = skinning_levers(glob, joints, rest.joints, rest.vertices,
                            poser.body.skin_indices[rest.vertex_ids], influence, share, moving)
    # Angle rates (parent frame, from_angles' own) turned into the world frame.
    rates = limits.angle_rates(angles)                                      # (N, A, 3, 3k)
    parents = poser.body.parents_tensor.to(verts.device)[moving]
    axes = chained[:, parents] @ rates                                       # (N, A, 3, 3k)
    # dv / d angle (a, k) = axis_ak x lever_va -> (N, V, 3, A, 3) -> (N, V, 3, 3 A).
    jv = torch.linalg.cross(axes.transpose(-1, -2)[:, None],                 # (N, 1, A, k, 3)
                            lever[:, :, :, None, :].expand(-1, -1, -1, 3, -1), dim=-1)
    return verts, jv.permute(0, 1, 4, 2, 3).reshape(n, -1, 3, 3 * len(moving))


class _Linearised:
    """Gradient (B, T, P) and the block-banded Gauss-Newton matrix of :func:`plant_loss` at
    one ``delta`` (:mod:`goalgrasp.refine.banded`): ``diag`` (B, T, P, P) blocks and below them
    the accelerations' couplings ``low1`` (B, T-1, P, P) and ``low2`` (B, T-2, P, P), scalars
    times the identity; P = 3 L."""

    def __init__(self, pb: PlantProblem, influence: torch.Tensor, share: torch.Tensor,
                 delta: torch.Tensor) -> None:
        cfg = pb.config
        batch, frames, n_legs = delta.shape[:3]
        n = batch * frames
        p_dim = 3 * n_legs
        free = pb.free                                                       # (B, T)
        angles = pb.angles0 + delta * free[..., None, None]
        rot = pb.rotations.index_copy(2, pb.legs, pb.limits.from_angles(angles))
        verts, jv = angle_jacobian(pb.poser, pb.limits, pb.legs, influence, share,
                                   rot.flatten(0, 1), angles.flatten(0, 1))
        jv = jv * free.reshape(n, 1, 1, 1)                                   # held frames: 0
        blocks = verts.new_zeros(n, p_dim, p_dim)
        grad = verts.new_zeros(n, p_dim)

        def add(r: torch.Tensor, j: torch.Tensor) -> None:
            """Residuals (N, R) with their Jacobian (N, R, P)."""
            nonlocal blocks, grad
            blocks = blocks + j.transpose(1, 2) @ j
            grad = grad + (j.transpose(1, 2) @ r[..., None])[..., 0]

        valid = pb.valid.reshape(n)
        hinges = []  # one-sided terms not violated now: (value q, dq (N, R, P), weight c)
        for f in (0, 1):
            rows = pb.soles[f]
            scale = (cfg.feet * pb.weights[f].reshape(n) / len(rows)).sqrt()[:, None, None]
            e = verts[:, rows] - pb.targets[f].flatten(0, 1)
            add((scale * e).flatten(1), (scale[..., None] * jv[:, rows]).flatten(1, 2))
        z = verts[:, pb.grounded, 2]
        below = (z < 0).to(z.dtype) * (cfg.ground * valid).sqrt()[:, None]
        add(below * z, below[..., None] * jv[:, pb.grounded, 2])
        hinges.append((z, jv[:, pb.grounded, 2],
                       cfg.ground * valid[:, None] * (z >= 0).to(z.dtype)))
        if pb.support is not None:
            sd, d_sd = _rows(lambda q: pb.support(q)[..., None], verts)        # (N, V, 1, 3)
            excess = torch.relu(SUPPORT_MARGIN_M - sd[..., 0])
            c = cfg.support * free.reshape(n)[:, None] * (excess > 0).to(excess.dtype)
            floor = excess.clamp_min(IRLS_EPS)
            d_ex = -(d_sd[:, :, 0, None, :] @ jv)[:, :, 0]                   # (N, V, P)
            # r^2 has the term's gradient c de here and the curvature c / max(e, eps).
            add((c * floor / 2).sqrt(), (c / (2 * floor)).sqrt()[..., None] * d_ex)
            # As a hinge: past the margin is below 0; linearised as a squared term at IRLS_EPS.
            outside = cfg.support * free.reshape(n)[:, None] * (excess <= 0).to(excess.dtype)
            hinges.append((sd[..., 0] - SUPPORT_MARGIN_M, -d_ex, outside / (2 * IRLS_EPS)))
        eye = torch.eye(p_dim, dtype=verts.dtype, device=verts.device)
        f_n = free.reshape(n, 1)
        prior = cfg.prior ** 0.5 * f_n
        add(prior * delta.reshape(n, p_dim), prior[..., None] * eye)
        a = angles.reshape(n, p_dim)
        lower, upper = pb.limits.lower.reshape(-1), pb.limits.upper.reshape(-1)
        over = torch.relu(lower - a) + torch.relu(a - upper)
        sign = (a > upper).to(a.dtype) - (a < lower).to(a.dtype)
        lim = (cfg.limits * f_n) ** 0.5
        add(lim * over, torch.diag_embed(lim * sign))
        # Accelerations: r_t = sqrt(s) m_t (a_t - 2 a_t+1 + a_t+2), m_t = free_t+1 valid_t+2.
        acc = (angles[:, 2:] - 2 * angles[:, 1:-1] + angles[:, :-2]).flatten(2)  # (B, T-2, P)
        m = free[:, 1:-1] * pb.valid[:, 2:] * cfg.smooth ** 0.5                  # (B, T-2)
        r_acc = m[..., None] * acc
        coef = (1.0, -2.0, 1.0)
        grad = grad.reshape(batch, frames, p_dim)
        c0 = free.new_zeros(batch, frames)
        c1 = free.new_zeros(batch, frames - 1)
        c2 = free.new_zeros(batch, frames - 2)
        span = frames - 2
        for i in range(3):
            fi = free[:, i:i + span]
            grad[:, i:i + span] += (m * coef[i] * fi)[..., None] * r_acc
            c0[:, i:i + span] += (m * coef[i] * fi) ** 2
        f0, f1, f2 = free[:, :span], free[:, 1:1 + span], free[:, 2:]
        c1[:, :span] += m ** 2 * coef[0] * coef[1] * f0 * f1
        c1[:, 1:] += m ** 2 * coef[1] * coef[2] * f1 * f2
        c2 += m ** 2 * coef[0] * coef[2] * f0 * f2
        blocks = blocks.reshape(batch, frames, p_dim, p_dim) + c0[..., None, None] * eye
        # Held frames: an identity block and no gradient, so their step is 0.
        held = (free == 0)[..., None, None]
        self.diag = torch.where(held, eye, blocks)
        self.grad = torch.where(held[..., 0], torch.zeros_like(grad), grad)
        self.low1, self.low2 = c1[..., None, None] * eye, c2[..., None, None] * eye
        q, dq, c = (torch.cat(x, 1) for x in zip(*hinges, strict=True))
        self.hinge = (q, dq * free.reshape(n, 1, 1), c)

    def solve(self, lam: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, T, P) damped Gauss-Newton step and (B,) the loss decrease its model predicts;
        the hinges this step would violate join as residuals and the step is solved again
        (one active-set round)."""
        p_dim = self.grad.shape[-1]

        def damped(diag: torch.Tensor, grad: torch.Tensor) -> torch.Tensor:
            d = torch.diagonal(diag, dim1=-2, dim2=-1)
            return -band_solve(diag + torch.diag_embed(lam * d + 1e-9), self.low1, self.low2,
                               grad)

        step = damped(self.diag, self.grad)
        q, dq, c = self.hinge
        predicted = q + (dq @ step.reshape(-1, p_dim, 1))[..., 0]              # (N, R)
        w = c * (predicted < 0).to(q.dtype)
        diag = self.diag + (dq.transpose(1, 2) @ (w[..., None] * dq)).reshape(self.diag.shape)
        grad = self.grad + (dq.transpose(1, 2) @ (w * q)[..., None]).reshape(self.grad.shape)
        step = damped(diag, grad)
        model = band_matvec(diag, self.low1, self.low2, step)
        # The model of the loss (a sum of squared residuals): |r + J step|^2.
        gain = -(2 * (grad * step).sum((1, 2)) + (step * model).sum((1, 2)))
        return step, gain


def plant_levenberg_marquardt(problem: PlantProblem, iterations: int = 10,
                              damping: float = 1e-3) -> torch.Tensor:
    """Leg angle increments (B, T, L, 3) minimising :func:`plant_loss` from zero with
    ``iterations`` damped Gauss-Newton steps (module docstring); ``damping``: the first
    lambda."""
    pb = problem
    body = pb.body
    ids = pb.rest.vertex_ids
    influence, share = skinning_influence(body, ids, pb.legs)
    delta = torch.zeros_like(pb.angles0)
    batch = delta.shape[0]
    with torch.no_grad():
        loss = plant_loss(pb, delta)[0]
        state = _Linearised(pb, influence, share, delta)
        lam = torch.full((batch, 1, 1), float(damping), dtype=delta.dtype, device=delta.device)
        nu = torch.full_like(lam, 2.0)
        for k in range(iterations):
            step, gain = state.solve(lam)                                      # (B, T, P)
            cand_delta = delta + step.reshape(delta.shape)
            cand_loss = plant_loss(pb, cand_delta)[0]
            better = cand_loss < loss                                          # (B,)
            rho = (loss - cand_loss) / gain.clamp_min(1e-12)
            delta = torch.where(better[:, None, None, None], cand_delta, delta)
            loss = torch.where(better, cand_loss, loss)
            if k + 1 < iterations:  # the last step's state would not be read
                state = _Linearised(pb, influence, share, delta)
            lam, nu = nielsen_damping(lam, nu, better[:, None, None], rho[:, None, None])
    return delta
