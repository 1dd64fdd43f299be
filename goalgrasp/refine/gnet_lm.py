"""Levenberg-Marquardt for the GNet refinement: the same loss, in a few second-order steps.

:func:`goalgrasp.refine.gnet_refine.refine_grasps` with ``solver="lm"``. The loss is that of
the Adam solver (its module docstring), evaluated on the rotations themselves (the 6D form of
each joint is its rotation's first two columns, not a free 6-vector).

Variables (per grasp, independent across the batch): a world-frame axis-angle increment
``delta_a`` (3) per *active* joint (those that move a vertex some term reads: root, spine,
legs, neck and head, the right arm and hand; found once from the skinning weights) and a root
translation increment ``tau`` (3). A step turns joint a's world frame by ``exp(delta_a)``
about its own position, so its local rotation becomes ``exp([P^T delta_a]) R_a`` (P: the
parent's world rotation) and every joint below follows.

Jacobians. Of the vertices, analytic (linear blend skinning): vertex v moves by
``delta_a x (u_va - s_va p_a)``, where ``s_va`` is the summed skinning weight of v on joints at
or below a, ``u_va`` the same blend of those joints' transforms applied to v, and ``p_a`` the
joint's position (a backend with pose correctives, SMPL-X, leaves them out of the Jacobian;
the steps stay exact through the acceptance test below). Of each term with respect to its
vertices, by autograd: every point's nearest-surface offset, signed distance and support
distance depend on that point alone, so one backward pass per output component gives every
point's 3x3 (or 1x3) block at once; the head direction's two vertices likewise.

Residuals. The squared terms (pose, translation) are residuals as they are; the L1 terms
(offsets, head, ground, penetration, support) are iteratively reweighted: ``r = e sqrt(c /
max(|e|, eps))`` at the current ``e``, so ``r^2 = c |e|`` there (a majoriser of the L1 term).
The ground term's height is the lowest sole vertex's, its Jacobian a softmin blend of the
lowest vertices' (``GROUND_SOFT``), so that a step does not chase one vertex that another
replaces. The one-sided terms (penetration, support, every sole vertex above the ground) are
hinges: a point not violating one now joins as a residual when the first solve of a step
would take it across, and the step is solved again (one active-set round).
Each iteration solves ``(J^T J + lambda diag(J^T J)) step = -J^T r`` per grasp, evaluates the
true loss after the step, keeps the step where the loss fell and refuses it otherwise
(lambda by Nielsen's rule: shrunk by how well the model predicted the decrease, at most 3x;
grown 2x, 4x, 8x ... after refusals in a row): the loss never rises. Fixed iteration count,
no host reads in the loop.
Conventions: meters, radians, the body's dtype and device.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from goalgrasp.body import BodyModel
from goalgrasp.body.base import RestState
from goalgrasp.features import head_direction
from goalgrasp.objects import PosedSurfaces
from goalgrasp.refine.support_term import SUPPORT_MARGIN_M
from goalgrasp.rotation_maps import rotvec_to_rotmat
from goalgrasp.rotations import rotmat_to_6d

__all__ = ["GNetProblem", "active_joints", "lever_jacobian", "levenberg_marquardt",
           "nielsen_damping", "skinning_levers", "skinning_influence", "vertex_jacobian"]

#: Floor of |e| in the reweighting of the L1 terms (m for lengths; unitless for the head).
#: Below it the model is c e^2 / eps: a smaller floor makes the nearly met terms so stiff that
#: the steps stall (1e-4: the loss stayed above Adam's on 3 of 12 scenes; 1e-3 and 3e-3: on 1).
IRLS_EPS = 3e-3
#: Softmin temperature of the ground model's lowest vertices, meters.
GROUND_SOFT = 0.001


@dataclass
class GNetProblem:
    """What the GNet refinement's loss needs, per grasp (built by ``refine_grasps``).

    Attributes:
        body, rest: the body model and its rest state of the vertices the terms read, in order
            right-hand sample (H), head pair (2), soles, then support candidates (may be none).
        n_hand, n_fixed: H and H + 2 + the soles' count.
        posed: the posed object surfaces.
        support: signed distance to the support (points (B, P, 3) -> (B, P)) or None; read at
            the right-hand sample and the support candidates.
        attention: (B, H, 1) exp(-w |d_pred|); target_offsets: (B, H, 3), meters.
        target_head: (B, 3) unit predicted head directions.
        pred6: (B, J, 6) predicted 6D joints; pred_t: (B, 3) predicted root, meters.
        joint_weights: (J,) pose weight per joint (body / right hand).
        weights: term name -> weight (``offsets``, ``head``, ``translation``, ``ground``,
            ``penetration``, ``support``; ``pose`` is in ``joint_weights``).
    """

    body: BodyModel
    rest: RestState
    n_hand: int
    n_fixed: int
    posed: PosedSurfaces
    support: Callable[[torch.Tensor], torch.Tensor] | None
    attention: torch.Tensor
    target_offsets: torch.Tensor
    target_head: torch.Tensor
    pred6: torch.Tensor
    pred_t: torch.Tensor
    joint_weights: torch.Tensor
    weights: dict[str, float]


def _descendants(parents: list[int]) -> torch.Tensor:
    """(J, J) bool: [a, j] when j is a or below it (parents before children)."""
    n = len(parents)
    below = torch.eye(n, dtype=torch.bool, device="cpu")  # host bookkeeping, once
    for j in range(1, n):
        below[:, j] |= below[:, parents[j]]
    return below


def active_joints(body: BodyModel, vertex_ids: torch.Tensor) -> torch.Tensor:
    """(A,) int64 the joints whose rotation moves one of ``vertex_ids`` (V,) (on their device)."""
    below = _descendants(list(body.parents)).to(body.skin_indices.device)
    ids = vertex_ids.to(body.skin_indices.device)
    touched = torch.zeros(body.num_joints, dtype=torch.bool, device=below.device)
    hit = body.skin_indices[ids][body.skin_weights[ids] > 0]
    touched[hit] = True
    moves = (below & touched[None]).any(1)
    return torch.nonzero(moves).reshape(-1).to(vertex_ids.device)


def _skew(r: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) cross-product matrices of (..., 3): skew(r) @ x = r x x."""
    x, y, z = r.unbind(-1)
    o = torch.zeros_like(x)
    return torch.stack([o, -z, y, z, o, -x, -y, x, o], -1).unflatten(-1, (3, 3))


def _rows(fn: Callable[[torch.Tensor], torch.Tensor], points: torch.Tensor
          ) -> tuple[torch.Tensor, torch.Tensor]:
    """Values (B, N, C) of a pointwise map of points (B, N, 3) and its (B, N, C, 3) Jacobian
    blocks (each output depends on its own point only: one backward pass per component)."""
    leaf = points.detach().requires_grad_(True)
    with torch.enable_grad():
        out = fn(leaf)
        grads = [torch.autograd.grad(out[..., c].sum(), leaf, retain_graph=c + 1 < out.shape[-1])[0]
                 for c in range(out.shape[-1])]
    return out.detach(), torch.stack(grads, -2)


def skinning_influence(body: BodyModel, vertex_ids: torch.Tensor, active: torch.Tensor
                       ) -> tuple[torch.Tensor, torch.Tensor]:
    """For the vertices ``vertex_ids`` (V,) and joints ``active`` (A,): (V, A, K) each vertex's
    skinning weight on its k-th influence (``body.skin_indices``) where that joint is at or
    below the active joint (else 0), and (V, A) their sums."""
    weights = body.skin_weights[vertex_ids]                                   # (V, K)
    below = _descendants(list(body.parents)).to(weights.device)[active]       # (A, J)
    influence = below[:, body.skin_indices[vertex_ids]].permute(1, 0, 2) * weights[:, None]
    return influence, influence.sum(-1)


def skinning_levers(glob: torch.Tensor, joints: torch.Tensor, rest_joints: torch.Tensor,
                    rest_vertices: torch.Tensor, indices: torch.Tensor, influence: torch.Tensor,
                    share: torch.Tensor, active: torch.Tensor) -> torch.Tensor:
    """(N, V, A, 3) levers ``u_va - s_va p_a`` of posed vertices (module docstring): turning
    joint a's world frame by a small ``delta_a`` about the joint moves vertex v by
    ``delta_a x lever_va``.

    Args:
        glob: (N, J, 3, 3) the skinning (global) rotations and joints: (N, J, 3) the joint
            positions of N poses, meters.
        rest_joints: (N or 1, J, 3) and rest_vertices: (N or 1, V, 3) their rest state.
        indices: (V, K) the vertices' skinning joints; influence, share: (V, A, K), (V, A)
            from :func:`skinning_influence`; each may instead be given per pose, with a
            leading N (other vertices in each pose); active: (A,) the joints.
    """
    n = glob.shape[0]
    rest_j = rest_joints.expand(n, -1, -1)
    if indices.dim() == 3:  # per pose
        pose = torch.arange(n, device=glob.device)[:, None, None]
        g, r, p = glob[pose, indices], rest_j[pose, indices], joints[pose, indices]
    else:
        g, r, p = glob[:, indices], rest_j[:, indices], joints[:, indices]   # (N, V, K, ...)
    x = rest_vertices.expand(n, -1, -1)[:, :, None]              # (N, V, 1, 3)
    # Each influence's transform applied to its vertex: G_j (x - r_j) + p_j.
    moved = (g @ (x - r)[..., None])[..., 0] + p                 # (N, V, K, 3)
    rule = "vak,nvkc->nvac" if influence.dim() == 3 else "nvak,nvkc->nvac"
    u = torch.einsum(rule, influence, moved)
    share = share if share.dim() == 3 else share[None]
    return u - share[..., None] * joints[:, None, active]


def vertex_jacobian(body: BodyModel, rest: RestState, rotations: torch.Tensor,
                    translation: torch.Tensor, active: torch.Tensor, influence: torch.Tensor,
                    share: torch.Tensor):
    """The posed vertices of ``rest`` (:class:`~goalgrasp.body.base.BodyOutput`, no gradient)
    and their Jacobian (B, V, 3, 3 A + 3) with respect to the world-frame rotation increments
    of the joints ``active`` (A,) (about each joint, module docstring) and the root
    translation; ``influence``, ``share`` from :func:`skinning_influence`."""
    with torch.no_grad():
        out = body.pose(rest, rotations, translation)
    ids = rest.vertex_ids
    indices = body.skin_indices if ids is None else body.skin_indices[ids]
    lever = skinning_levers(out.global_rotations, out.joints, rest.joints, rest.vertices,
                            indices, influence, share, active)
    return out, lever_jacobian(lever)


def lever_jacobian(lever: torch.Tensor) -> torch.Tensor:
    """(..., V, 3, 3 A + 3) Jacobian of the vertices with levers (..., V, A, 3)
    (:func:`skinning_levers`) with respect to the A world-frame increments and the root
    translation (the last 3 columns)."""
    *lead, n_verts, n_act, _ = lever.shape
    jv = (-_skew(lever)).transpose(-2, -3).reshape(*lead, n_verts, 3, 3 * n_act)
    eye = torch.eye(3, dtype=lever.dtype, device=lever.device).expand(*lead, n_verts, 3, 3)
    return torch.cat([jv, eye], -1)


class _Linearised:
    """Loss (B,), residuals (B, R) and their Jacobian (B, R, P) at one state."""

    def __init__(self, problem: GNetProblem, active: torch.Tensor, influence: torch.Tensor,
                 share: torch.Tensor, rotations: torch.Tensor, translation: torch.Tensor
                 ) -> None:
        pb = problem
        body, rest = pb.body, pb.rest
        out, jv = vertex_jacobian(body, rest, rotations, translation, active, influence, share)
        verts, glob = out.vertices, out.global_rotations
        batch, n_verts = verts.shape[:2]
        n_act = len(active)
        chained = glob if rest.orientations is None else glob @ rest.orientations.transpose(-1, -2)
        w = pb.weights
        residuals, jacobians, loss = [], [], verts.new_zeros(batch)
        hinges: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = []

        def l1(e: torch.Tensor, c: torch.Tensor | float, de: torch.Tensor) -> torch.Tensor:
            """Reweighted residuals of c |e| (B, n) with de/dtheta (B, n, P); the loss part."""
            scale = (c / e.abs().clamp_min(IRLS_EPS)).sqrt()
            residuals.append((scale * e).flatten(1))
            jacobians.append((scale[..., None] * de).flatten(1, -2))
            return (c * e.abs()).flatten(1).sum(1)

        n_hand = pb.n_hand
        hand_jv = jv[:, :n_hand]

        def offsets_and_depth(p: torch.Tensor) -> torch.Tensor:
            q = pb.posed.nearest(p)
            return torch.cat([q.offsets, q.signed_distances[..., None]], -1)

        near, d_near = _rows(offsets_and_depth, verts[:, :n_hand])             # (B,H,4), (B,H,4,3)
        de = d_near @ hand_jv                                                 # (B, H, 4, P)
        e_off = near[..., :3] - pb.target_offsets
        c_off = w["offsets"] * pb.attention / (3 * n_hand)
        loss = loss + l1(e_off, c_off.expand_as(e_off), de[:, :, :3])
        if w["penetration"] > 0:
            depth = torch.relu(-near[..., 3])
            inside = (depth > 0).to(verts.dtype)
            loss = loss + l1(depth, w["penetration"] * inside, -de[:, :, 3] * inside[..., None])
            hinges.append((near[..., 3], de[:, :, 3], w["penetration"] * (1 - inside)))
        pair = torch.tensor([0, 1], device=verts.device)
        head, d_head = _rows(lambda p: head_direction(p, pair)[:, None],
                             verts[:, n_hand:n_hand + 2])
        # d_head (B, 2, 3, 3): [b, k, c, x] = d head_c / d vertex k's x.
        dh = torch.einsum("bkcx,bkxp->bcp", d_head, jv[:, n_hand:n_hand + 2])
        loss = loss + l1(head[:, 0] - pb.target_head, w["head"] / 3, dh)
        # Ground: the loss is |lowest sole height|. Model: that height times its Jacobian
        # blended over the lowest vertices (softmin weights, GROUND_SOFT): a step then moves the
        # foot's lowest region, not one vertex that another one soon replaces.
        soles = verts[:, n_hand + 2:pb.n_fixed, 2]
        j_soles = jv[:, n_hand + 2:pb.n_fixed, 2]
        low = soles.min(1).values
        blend_w = torch.softmax(-(soles - low[:, None]) / GROUND_SOFT, 1)        # (B, S)
        j_low = (blend_w[..., None] * j_soles).sum(1, keepdim=True)              # (B, 1, P)
        l1(low[:, None], w["ground"], j_low)
        hinges.append((soles, j_soles, w["ground"] * (soles > 0).to(verts.dtype)))
        loss = loss + w["ground"] * low.abs()
        if pb.support is not None:  # the right-hand sample and the support candidates
            dev = verts.device
            rows = torch.cat([torch.arange(n_hand, device=dev),
                              torch.arange(pb.n_fixed, n_verts, device=dev)])
            sd, d_sd = _rows(lambda p: pb.support(p)[..., None], verts[:, rows])
            excess = torch.relu(SUPPORT_MARGIN_M - sd[..., 0])
            past = (excess > 0).to(verts.dtype)
            d_q = (d_sd[:, :, 0, None, :] @ jv[:, rows])[:, :, 0]                  # (B, N, P)
            loss = loss + l1(excess, w["support"] * past, -d_q * past[..., None])
            hinges.append((sd[..., 0] - SUPPORT_MARGIN_M, d_q, w["support"] * (1 - past)))
        # Pose residuals of the active joints: sqrt(weight) (6D(R_a) - pred_a).
        sw = pb.joint_weights[active].sqrt()
        x6 = rotmat_to_6d(rotations[:, active])
        e6 = x6 - pb.pred6[:, active]
        e_all = rotmat_to_6d(rotations) - pb.pred6  # the fixed joints' part is constant
        loss = loss + (pb.joint_weights * (e_all ** 2).sum(-1)).sum(-1)
        parents = body.parents_tensor.to(verts.device)[active]
        parent_r = torch.where((parents >= 0)[None, :, None, None],
                               chained[:, parents.clamp_min(0)],
                               torch.eye(3, dtype=verts.dtype, device=verts.device))
        # d 6D(R_a) / d delta_a: column k is 6D(skew(P^T e_k) R_a), P^T e_k = row k of P.
        cols = rotmat_to_6d(_skew(parent_r) @ rotations[:, active, None])     # (B, A, 3, 6)
        blocks = cols.transpose(-1, -2) * sw[None, :, None, None]            # (B, A, 6, 3)
        jp = verts.new_zeros(batch, n_act, 6, n_act, 3)
        ar = torch.arange(n_act, device=verts.device)
        jp[:, ar, :, ar, :] = blocks.transpose(0, 1)
        jp = torch.cat([jp.reshape(batch, 6 * n_act, 3 * n_act),
                        verts.new_zeros(batch, 6 * n_act, 3)], -1)
        residuals.append((sw[None, :, None] * e6).flatten(1))
        jacobians.append(jp)
        st = w["translation"] ** 0.5
        residuals.append(st * (translation - pb.pred_t))
        jt = verts.new_zeros(batch, 3, jv.shape[-1])
        jt[:, :, -3:] = st * torch.eye(3, dtype=verts.dtype, device=verts.device)
        jacobians.append(jt)
        loss = loss + w["translation"] * ((translation - pb.pred_t) ** 2).sum(-1)
        r = torch.cat(residuals, 1)
        jac = torch.cat(jacobians, 1)
        self.loss = loss
        self.gradient = (jac.transpose(1, 2) @ r[..., None])[..., 0]          # (B, P)
        self.hessian = jac.transpose(1, 2) @ jac                              # (B, P, P)
        self.chained = chained
        #: Hinges not violated now: value q (B, N) (violated below 0), dq/dtheta (B, N, P) and
        #: weight (B, N) (0 where the point is already a residual).
        self.hinge = tuple(torch.cat(x, 1) for x in zip(*hinges, strict=True))

    def solve(self, lam: torch.Tensor, eye: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, P) damped Gauss-Newton step and (B,) the loss decrease its quadratic model
        predicts; the inactive hinges that this step would violate join as residuals
        (reweighted like the others) and the step is solved again."""
        h, g = self.hessian, self.gradient
        damp = torch.diag_embed(lam * torch.diagonal(h, dim1=1, dim2=2)) + 1e-9 * eye
        step = -torch.linalg.solve(h + damp, g)
        q, dq, c = self.hinge
        predicted = q + (dq @ step[..., None])[..., 0]
        s2 = c * (predicted < 0).to(q.dtype) / q.abs().clamp_min(IRLS_EPS)   # (B, N)
        h2 = h + dq.transpose(1, 2) @ (s2[..., None] * dq)
        g2 = g + (dq.transpose(1, 2) @ (s2 * q)[..., None])[..., 0]
        damp = torch.diag_embed(lam * torch.diagonal(h2, dim1=1, dim2=2)) + 1e-9 * eye
        step = -torch.linalg.solve(h2 + damp, g2)
        # Model: 0.5 |r + J step|^2 = 0.5 |r|^2 + g.step + 0.5 step.H.step.
        gain = -((g2 * step).sum(-1) + 0.5 * (step[:, None] @ h2 @ step[..., None])[:, 0, 0])
        return step, gain


def levenberg_marquardt(problem: GNetProblem, rotations: torch.Tensor,
                        translation: torch.Tensor, iterations: int = 20,
                        damping: float = 1e-2) -> tuple[torch.Tensor, torch.Tensor]:
    """Minimise the GNet refinement's loss from (B, J, 3, 3) rotations and (B, 3) root
    positions (meters) with ``iterations`` damped Gauss-Newton steps (module docstring),
    ``damping`` the first lambda. Returns the refined (rotations, translation), detached."""
    body, rest = problem.body, problem.rest
    ids = rest.vertex_ids
    active = active_joints(body, ids)
    influence, share = skinning_influence(body, ids, active)
    rot, trans = rotations.detach().clone(), translation.detach().clone()
    batch, n_act = rot.shape[0], len(active)
    state = _Linearised(problem, active, influence, share, rot, trans)
    lam = torch.full((batch, 1), float(damping), dtype=rot.dtype, device=rot.device)
    nu = torch.full_like(lam, 2.0)
    eye = torch.eye(3 * n_act + 3, dtype=rot.dtype, device=rot.device)
    for _ in range(iterations):
        step, gain = state.solve(lam, eye)
        turn = step[:, :-3].reshape(batch, n_act, 3)
        local = (state.chained[:, body.parents_tensor.to(rot.device)[active].clamp_min(0)]
                 .transpose(-1, -2) @ turn[..., None])[..., 0]
        is_root = (body.parents_tensor.to(rot.device)[active] < 0)[None, :, None]
        local = torch.where(is_root, turn, local)
        cand_rot = rot.clone()
        cand_rot[:, active] = rotvec_to_rotmat(local) @ rot[:, active]
        cand_trans = trans + step[:, -3:]
        cand = _Linearised(problem, active, influence, share, cand_rot, cand_trans)
        better = cand.loss < state.loss                                       # (B,)
        rho = (state.loss - cand.loss) / gain.clamp_min(1e-12)
        keep = better[:, None, None, None]
        rot = torch.where(keep, cand_rot, rot)
        trans = torch.where(better[:, None], cand_trans, trans)
        state.loss = torch.where(better, cand.loss, state.loss)
        state.gradient = torch.where(better[:, None], cand.gradient, state.gradient)
        state.hessian = torch.where(better[:, None, None], cand.hessian, state.hessian)
        state.chained = torch.where(keep, cand.chained, state.chained)
        state.hinge = tuple(torch.where(better.reshape(-1, *[1] * (a.dim() - 1)), a, b)
                            for a, b in zip(cand.hinge, state.hinge, strict=True))
        lam, nu = nielsen_damping(lam, nu, better[:, None], rho[:, None])
    return rot, trans


def nielsen_damping(lam: torch.Tensor, nu: torch.Tensor, better: torch.Tensor,
                    rho: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Nielsen's update of the damping ``lam`` and its growth factor ``nu`` after a step:
    where the step was kept (``better``), ``lam`` shrinks by how well the model predicted the
    decrease (``rho``: actual over predicted, at most 3x); where it was refused, ``lam`` grows
    2x, 4x, 8x ... with each refusal in a row. All four broadcast together."""
    shrink = torch.clamp(1 - (2 * rho - 1) ** 3, min=1 / 3)
    lam = torch.where(better, (lam * shrink).clamp_min(1e-7), lam * nu)
    nu = torch.where(better, torch.full_like(nu, 2.0), nu * 2.0)
    return lam, nu
