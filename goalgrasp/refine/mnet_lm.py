"""Levenberg-Marquardt for the MNet refinement: the same loss as Adam's, in a few steps.

:func:`goalgrasp.refine.mnet_refine.refine_motions` with ``MNetRefineConfig.solver = "lm"``
minimises :func:`~goalgrasp.refine.mnet_problem.mnet_loss` over the refined frames' poses and
roots, evaluated on the rotations themselves (a 6D pose is its rotation's first two columns,
not a free 6-vector as Adam's).

Two kinds of joints.

* The *passive* joints move none of the vertices a term reads (the left arm, the neck and head,
  ...). Their terms, the pull to the targets and the second differences in 6D, are quadratic
  and separate per joint and entry: one exact linear solve per joint, (K x K) over the frames,
  before the iterations. Their 6-vectors stay free, as Adam's (the loss is the same).
* The *active* joints (root, spine, legs, right arm and hand, and what the support candidates
  hang on) and the root position are the variables of the iterations: per frame, a world-frame
  rotation increment per active joint (about the joint) and a root translation increment, as
  in :mod:`goalgrasp.refine.gnet_lm` (its vertex Jacobians from the skinning levers).

Residuals, per frame. The squared terms as they are (the pose pull ``sqrt(w) (6D(R) -
target)``, whose Jacobian per joint is the 6x3 block ``U`` of the columns' rates, and the root
pull). The L1 terms reweighted into majorisers with the term's gradient at the current point
(``r = sqrt(c / (2 max(|e|, eps))) e``): the hand vertices' distances to their path points,
the lowest sole's height (its Jacobian blended over the lowest sole vertices, softmin, as in
the GNet refinement) and the depth past the support's margin (a hinge for the points outside,
with one active-set round as in :mod:`goalgrasp.refine.foot_lm`).

Smoothness. The second differences of each active joint's 6D and of the root couple a frame to
two frames either side: the Gauss-Newton matrix is block banded, its blocks ``c U_q^T U_q'``
per joint, and :func:`goalgrasp.refine.banded.band_solve` solves it per motion. A step is kept
where the true loss fell and refused otherwise (lambda by Nielsen's rule): the loss never rises.
Conventions: world frame, meters, radians, the body's dtype and device.
"""

from __future__ import annotations

import torch

from goalgrasp.refine.banded import band_matvec, band_solve
from goalgrasp.refine.gnet_lm import (
    GROUND_SOFT,
    IRLS_EPS,
    _rows,
    _skew,
    active_joints,
    lever_jacobian,
    nielsen_damping,
    skinning_influence,
    skinning_levers,
)
from goalgrasp.refine.mnet_problem import MNetProblem, mnet_loss, mnet_terms
from goalgrasp.refine.support_term import SUPPORT_MARGIN_M
from goalgrasp.rotation_maps import rotvec_to_rotmat
from goalgrasp.rotations import rot6d_to_rotmat, rotmat_to_6d

__all__ = ["mnet_levenberg_marquardt"]

#: Support candidates this far outside the support's margin, meters, join the step's hinges
#: (a step may bring them in); those further out are left to the acceptance test.
HINGE_REACH_M = 0.03
#: The lowest sole vertices per frame whose softmin blend is the ground term's Jacobian (the
#: others weigh under e^-10 at GROUND_SOFT when 1 cm higher).
SOLE_ROWS = 32


def _smooth_band(free: torch.Tensor, smooth: float) -> tuple[torch.Tensor, ...]:
    """Coefficients of the second differences' Gauss-Newton matrix over the K refined frames:
    ``c0`` (B, K) on the diagonal, ``c1`` (B, K-1) at (q+1, q), ``c2`` (B, K-2) at (q+2, q),
    for rows ``z_q-1 - 2 z_q + z_q+1`` at the optimised frames (``free`` (B, K), 0 or 1)."""
    pad = torch.nn.functional.pad(free, (1, 1))                # m_-1 = m_K = 0
    c0 = smooth * (pad[:, 2:] + 4 * free + pad[:, :-2])
    c1 = -2 * smooth * (free[:, :-1] + free[:, 1:])
    c2 = smooth * free[:, 1:-1]
    return c0, c1, c2


def _smooth_residuals(first: torch.Tensor, seq: torch.Tensor, goal: torch.Tensor,
                      free: torch.Tensor, smooth: float) -> tuple[torch.Tensor, torch.Tensor]:
    """The second differences' residuals rho (B, K, ...) of the sequence ``first, seq (B, K,
    ...), goal`` and their gradient factor (B, K, ...): ``rho_q+1 - 2 rho_q + rho_q-1`` times
    sqrt(smooth), which U_q^T turns into frame q's gradient."""
    ext = torch.cat([first[:, None], seq, goal[:, None]], 1)
    m = free.reshape(*free.shape, *[1] * (seq.dim() - 2))
    rho = smooth ** 0.5 * m * (ext[:, 2:] - 2 * ext[:, 1:-1] + ext[:, :-2])
    pad = torch.nn.functional.pad(rho, (0, 0) * (seq.dim() - 2) + (1, 1))
    return rho, smooth ** 0.5 * (pad[:, 2:] - 2 * pad[:, 1:-1] + pad[:, :-2])


def _passive_solve(pb: MNetProblem, passive: torch.Tensor) -> torch.Tensor:
    """(B, K, Jp, 6) the exact minimiser of the passive joints' quadratic terms (their pull to
    the targets and their second differences, free 6-vectors), the held frames at the goal."""
    free = pb.active.to(pb.target6.dtype)
    smooth = pb.factors["smooth"]
    goal6 = rotmat_to_6d(pb.goal_r[:, passive])
    z0 = torch.where(pb.active[..., None, None], pb.target6[:, :, passive],
                     goal6[:, None].expand_as(pb.target6[:, :, passive]))
    _, acc = _smooth_residuals(pb.first6[:, passive], z0, goal6, free, smooth)
    grad = acc * free[..., None, None]                           # the pull is 0 at the target
    c0, c1, c2 = _smooth_band(free, smooth)
    w = pb.joint_weights[passive]                                # (Jp,)
    mat = torch.diag_embed(c0) + torch.diag_embed(c1, -1) + torch.diag_embed(c1, 1)
    mat = mat + torch.diag_embed(c2, -2) + torch.diag_embed(c2, 2)
    keep = free[:, :, None] * free[:, None, :]
    mat = mat * keep                                             # held frames: no coupling
    mat = mat[:, None] + torch.diag_embed(w[None, :, None] * free[:, None] + (1 - free)[:, None])
    step = torch.linalg.solve(mat, -grad.permute(0, 2, 1, 3))    # (B, Jp, K, 6)
    return z0 + step.permute(0, 2, 1, 3)


class _Static:
    """What stays fixed over the iterations: the active joints and their skinning blends."""

    def __init__(self, pb: MNetProblem) -> None:
        body = pb.body
        ids = pb.rest.vertex_ids
        dev = ids.device
        self.active = active_joints(body, ids)
        n_act = len(self.active)
        rows = torch.cat([torch.arange(pb.n_hand, device=dev),
                          torch.arange(pb.n_fixed, len(ids), device=dev)])
        self.rows = rows                                         # hand sample, support
        self.indices = body.skin_indices[ids[rows]]
        self.influence, self.share = skinning_influence(body, ids[rows], self.active)
        soles = ids[pb.n_hand:pb.n_fixed]
        sole_joints = active_joints(body, soles)
        self.sole_cols = torch.nonzero(torch.isin(self.active, sole_joints)).reshape(-1)
        self.sole_indices = body.skin_indices[soles]
        self.sole_influence, self.sole_share = skinning_influence(
            body, soles, self.active[self.sole_cols])
        parents = body.parents_tensor.to(dev)[self.active]
        self.parents, self.is_root = parents.clamp_min(0), parents < 0
        self.p_dim = 3 * n_act + 3


class _Linearised:
    """Gradient (B, K, P) and the block-banded Gauss-Newton matrix of the active variables
    at one state (``diag`` (B, K, P, P), ``low1``, ``low2`` as :mod:`~goalgrasp.refine.banded`),
    and the support's hinge rows."""

    def __init__(self, pb: MNetProblem, st: _Static, rot: torch.Tensor, trans: torch.Tensor
                 ) -> None:
        batch, frames = pb.active.shape
        n = batch * frames
        p_dim, n_act = st.p_dim, len(st.active)
        dtype = trans.dtype
        free = pb.active.to(dtype)
        f_n = free.reshape(n)
        # The held frames are the goal grasp (as the loss reads them).
        rot = torch.where(pb.active[..., None, None, None], rot, pb.goal_r[:, None])
        trans = torch.where(pb.active[..., None], trans, pb.goal_t[:, None])
        with torch.no_grad():
            out = pb.body.pose(pb.rest, rot.flatten(0, 1), trans.flatten(0, 1))
        verts, glob = out.vertices, out.global_rotations
        rest = pb.rest
        chained = glob if rest.orientations is None else glob @ rest.orientations.transpose(-1, -2)
        self.chained = chained.reshape(batch, frames, *chained.shape[1:])
        n_hand = pb.n_hand
        lever = skinning_levers(glob, out.joints, rest.joints, rest.vertices[:, :n_hand],
                                st.indices[:n_hand], st.influence[:n_hand], st.share[:n_hand],
                                st.active)                                  # (N, H, A, 3)
        jv = lever_jacobian(lever) * f_n[:, None, None, None]           # (N, H, 3, P)
        res, jac = [], []
        # Path: c |e| per hand vertex, c = path / H, as its majoriser at |e|.
        e = verts[:, :n_hand] - pb.path.flatten(0, 1)
        scale = (pb.factors["path"] * f_n[:, None]
                 / (2 * n_hand * e.norm(dim=-1).clamp_min(IRLS_EPS))).sqrt()
        res.append((scale[..., None] * e).flatten(1))
        jac.append((scale[..., None, None] * jv).flatten(1, 2))
        # Ground: |lowest sole height - target|, the Jacobian a softmin blend of the lowest.
        soles = verts[:, n_hand:pb.n_fixed, 2]
        low_z, low_i = soles.topk(min(SOLE_ROWS, soles.shape[1]), dim=1, largest=False)
        low = low_z[:, 0]
        w = torch.softmax(-(low_z - low[:, None]) / GROUND_SOFT, 1)          # (N, k)
        x = rest.vertices[:, n_hand:pb.n_fixed].gather(1, low_i[..., None].expand(-1, -1, 3))
        lev = skinning_levers(glob, out.joints, rest.joints, x, st.sole_indices[low_i],
                              st.sole_influence[low_i], st.sole_share[low_i],
                              st.active[st.sole_cols])                      # (N, k, As, 3)
        lev = (w[..., None, None] * lev).sum(1)                              # (N, As, 3)
        j_low = verts.new_zeros(n, n_act, 3)
        j_low[:, st.sole_cols] = torch.stack([lev[..., 1], -lev[..., 0],
                                              torch.zeros_like(lev[..., 0])], -1)
        up = verts.new_zeros(n, 3)
        up[:, 2] = 1.0                                                       # d z / d root
        j_low = torch.cat([j_low.flatten(1), up], 1)
        e_g = low - pb.target_sole.reshape(n)
        s_g = (pb.factors["ground"] * f_n / (2 * e_g.abs().clamp_min(IRLS_EPS))).sqrt()
        res.append((s_g * e_g)[:, None])
        jac.append((s_g[:, None] * j_low * f_n[:, None])[:, None])
        hinge = None
        if pb.support is not None:
            with torch.no_grad():
                sd = pb.support(verts[:, pb.n_fixed:])                         # (N, S)
            # Only the candidates inside or within reach of the margin enter (most are far
            # from the support at most frames; a batch's would fill the matrices otherwise).
            rows, ok = _gather_rows(sd < SUPPORT_MARGIN_M + HINGE_REACH_M)        # (N, m)
            pts = verts[:, pb.n_fixed:].gather(1, rows[..., None].expand(-1, -1, 3))
            sd, d_sd = _rows(lambda q: pb.support(q)[..., None], pts)
            normal = d_sd[:, :, 0]                                           # (N, m, 3)
            at = rows + n_hand                                               # rows of st's
            x = rest.vertices[:, pb.n_fixed:].gather(1, rows[..., None].expand(-1, -1, 3))
            lev = skinning_levers(glob, out.joints, rest.joints, x, st.indices[at],
                                  st.influence[at], st.share[at], st.active)  # (N, m, A, 3)
            # d sd / d delta_a = lever x normal; d sd / d root = normal.
            d_rot = torch.linalg.cross(lev, normal[:, :, None].expand_as(lev), dim=-1)
            live = f_n[:, None] * ok.to(dtype)
            d_ex = -torch.cat([d_rot.flatten(2), normal], -1) * live[..., None]  # (N, m, P)
            excess = torch.relu(SUPPORT_MARGIN_M - sd[..., 0])
            c = pb.factors["support"] * live * (excess > 0).to(dtype)
            floor = excess.clamp_min(IRLS_EPS)
            res.append((c * floor / 2).sqrt())
            jac.append((c / (2 * floor)).sqrt()[..., None] * d_ex)
            outside = pb.factors["support"] * live * (excess <= 0).to(dtype)
            hinge = (sd[..., 0] - SUPPORT_MARGIN_M, -d_ex, outside / (2 * IRLS_EPS))
        r, j = torch.cat(res, 1), torch.cat(jac, 1)
        diag = j.transpose(1, 2) @ j                                         # (N, P, P)
        grad = (j.transpose(1, 2) @ r[..., None])[..., 0]                    # (N, P)
        # Pose pull and second differences of the active joints' 6D: per-joint 3x3 blocks.
        r_act = rot[:, :, st.active]                                         # (B, K, A, 3, 3)
        parent = self.chained[:, :, st.parents]
        parent = torch.where(st.is_root[:, None, None], torch.eye(3, dtype=dtype,
                                                                   device=rot.device), parent)
        # d 6D(R_a) / d delta_a: column k is 6D(skew(P^T e_k) R_a), P^T e_k = row k of P.
        u = rotmat_to_6d(_skew(parent) @ r_act[..., None, :, :]).transpose(-1, -2)
        u = u * free[..., None, None, None]                                  # (B, K, A, 6, 3)
        x6 = rotmat_to_6d(r_act)
        wa = pb.joint_weights[st.active][:, None, None]
        utu = u.transpose(-1, -2) @ u                                        # (B, K, A, 3, 3)
        smooth = pb.factors["smooth"]
        c0, c1, c2 = _smooth_band(free, smooth)
        goal6 = rotmat_to_6d(pb.goal_r[:, st.active])
        _, acc6 = _smooth_residuals(pb.first6[:, st.active], x6, goal6, free, smooth)
        g6 = wa[..., 0] * (x6 - pb.target6[:, :, st.active]) * free[..., None, None] + acc6
        g_rot = (u.transpose(-1, -2) @ g6[..., None])[..., 0]               # (B, K, A, 3)
        _, acct = _smooth_residuals(pb.first_t, trans, pb.goal_t, free, smooth)
        c_t = pb.factors["translation"]
        g_t = (c_t * (trans - pb.target_t) * free[..., None] + acct) * free[..., None]
        grad = grad.reshape(batch, frames, p_dim) + torch.cat([g_rot.flatten(2), g_t], -1)
        eye3 = torch.eye(3, dtype=dtype, device=rot.device)
        own = (wa * free[..., None, None, None] + c0[..., None, None, None]) * utu
        own_t = (c_t * free + c0)[..., None, None] * free[..., None, None] * eye3
        diag = diag.reshape(batch, frames, p_dim, p_dim) + _block_diagonal(own, own_t)
        low1 = _block_diagonal(c1[..., None, None, None] * (u[:, 1:].transpose(-1, -2) @ u[:, :-1]),
                               (c1 * free[:, 1:] * free[:, :-1])[..., None, None] * eye3)
        low2 = _block_diagonal(c2[..., None, None, None] * (u[:, 2:].transpose(-1, -2) @ u[:, :-2]),
                               (c2 * free[:, 2:] * free[:, :-2])[..., None, None] * eye3)
        held = (pb.active == 0)[..., None, None]
        self.diag = torch.where(held, torch.eye(p_dim, dtype=dtype, device=rot.device), diag)
        self.grad = torch.where(held[..., 0], torch.zeros_like(grad), grad)
        self.low1, self.low2 = low1, low2
        self.hinge = hinge

    def solve(self, lam: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, K, P) damped Gauss-Newton step and (B,) the loss decrease its model predicts;
        the support hinges this step would violate join as residuals and the step is solved
        again (one active-set round)."""
        def damped(diag: torch.Tensor, grad: torch.Tensor) -> torch.Tensor:
            d = torch.diagonal(diag, dim1=-2, dim2=-1)
            return -band_solve(diag + torch.diag_embed(lam * d + 1e-9), self.low1, self.low2,
                               grad)

        diag, grad = self.diag, self.grad
        step = damped(diag, grad)
        if self.hinge is not None:
            q, dq, c = self.hinge
            p_dim = grad.shape[-1]
            predicted = q + (dq @ step.reshape(-1, p_dim, 1))[..., 0]        # (N, R)
            w = c * (predicted < 0).to(q.dtype)
            # Most steps cross no hinge: on the CPU (no device to wait for) skip the re-solve.
            if q.device.type != "cpu" or bool((w > 0).any()):
                diag = diag + (dq.transpose(1, 2) @ (w[..., None] * dq)).reshape(diag.shape)
                grad = grad + (dq.transpose(1, 2) @ (w * q)[..., None]).reshape(grad.shape)
                step = damped(diag, grad)
        model = band_matvec(diag, self.low1, self.low2, step)
        # The model of the loss (a sum of squared residuals): |r + J step|^2.
        gain = -(2 * (grad * step).sum((1, 2)) + (step * model).sum((1, 2)))
        return step, gain


def _gather_rows(mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The columns where ``mask`` (N, S) is true, per row, padded to the largest count:
    (N, m) indices and (N, m) whether each is one (m >= 1). On a GPU every column is kept
    (m = S): its count would be a host read at every step, and there the rows cost little."""
    if mask.device.type != "cpu":
        order = torch.arange(mask.shape[1], device=mask.device).expand_as(mask)
        return order, mask
    count = int(mask.sum(1).max()) if mask.numel() else 0
    order = torch.argsort((~mask).to(torch.int8), dim=1, stable=True)[:, :max(count, 1)]
    return order, mask.gather(1, order)


def _block_diagonal(blocks: torch.Tensor, last: torch.Tensor) -> torch.Tensor:
    """(..., 3 A + 3, 3 A + 3) block-diagonal matrices of (..., A, 3, 3) blocks and one more
    (..., 3, 3) block (the root translation's)."""
    full = torch.cat([blocks, last[..., None, :, :]], -3)                   # (..., A+1, 3, 3)
    n_blocks = full.shape[-3]
    eye = torch.eye(n_blocks, dtype=full.dtype, device=full.device)
    out = eye[:, None, :, None] * full.unsqueeze(-2)                       # (..., A+1, 3, A+1, 3)
    return out.reshape(*full.shape[:-3], 3 * n_blocks, 3 * n_blocks)


def mnet_levenberg_marquardt(problem: MNetProblem, iterations: int = 8,
                             damping: float = 1e-3) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, K, J, 3, 3) rotations and (B, K, 3) roots (meters) minimising
    :func:`~goalgrasp.refine.mnet_problem.mnet_loss` from the targets: the passive joints in
    one solve, the active ones in ``iterations`` damped Gauss-Newton steps (module docstring);
    ``damping``: the first lambda."""
    pb = problem
    st = _Static(pb)
    body = pb.body
    batch = pb.active.shape[0]
    dev = pb.target6.device
    passive = torch.nonzero(~torch.isin(torch.arange(body.num_joints, device=dev), st.active)
                            ).reshape(-1)
    six = pb.target6.clone()
    with torch.no_grad():
        six[:, :, passive] = _passive_solve(pb, passive)
        rot = rot6d_to_rotmat(six)
        live = pb.active[..., None, None, None]
        rot = torch.where(live, rot, pb.goal_r[:, None].expand_as(rot))
        trans = torch.where(pb.active[..., None], pb.target_t,
                            pb.goal_t[:, None].expand_as(pb.target_t))
        loss = mnet_loss(pb, mnet_terms(pb, six, trans, rot))
        lam = torch.full((batch, 1, 1), float(damping), dtype=trans.dtype, device=dev)
        nu = torch.full_like(lam, 2.0)
        n_act = len(st.active)
        for _ in range(iterations):
            state = _Linearised(pb, st, rot, trans)
            step, gain = state.solve(lam)                                    # (B, K, P)
            turn = step[..., :-3].reshape(*step.shape[:2], n_act, 3)
            parent = state.chained[:, :, st.parents]
            local = (parent.transpose(-1, -2) @ turn[..., None])[..., 0]
            local = torch.where(st.is_root[:, None], turn, local)
            cand_rot = rot.clone()
            cand_rot[:, :, st.active] = rotvec_to_rotmat(local) @ rot[:, :, st.active]
            cand_trans = trans + step[..., -3:]
            cand_six = six.clone()
            cand_six[:, :, st.active] = rotmat_to_6d(cand_rot[:, :, st.active])
            cand_loss = mnet_loss(pb, mnet_terms(pb, cand_six, cand_trans, cand_rot))
            better = cand_loss < loss                                        # (B,)
            rho = (loss - cand_loss) / gain.clamp_min(1e-12)
            rot = torch.where(better[:, None, None, None, None], cand_rot, rot)
            trans = torch.where(better[:, None, None], cand_trans, trans)
            six = torch.where(better[:, None, None, None], cand_six, six)
            loss = torch.where(better, cand_loss, loss)
            lam, nu = nielsen_damping(lam, nu, better[:, None, None], rho[:, None, None])
    return rot, trans
