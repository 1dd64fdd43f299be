"""Anny's shape fitted to an SMPL-X body's proportions, so that the shipped (Anny) networks
generate on a body of the same build as the user's.

Measured on both rest bodies (pose-independent lengths, meters): the stature (top of the head
to the soles), the leg (hip -> knee -> ankle), the arm (shoulder -> elbow -> wrist) and the
hand (wrist to the middle finger's last joint), each the mean of both sides. Anny's gender
phenotype follows the SMPL-X gender (male 0, female 1, neutral 0.5) and its age, muscle and
weight stay the average adult's; ``height`` and ``proportions`` are fitted by a coarse grid
then Adam on the squared relative length errors (the stature weighs most).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from goalgrasp.body.anny_body import DEFAULT_PHENOTYPE, PHENOTYPES, AnnyBody
from goalgrasp.body.base import BodyModel

__all__ = ["BodyLengths", "body_lengths", "fit_anny_shape", "GENDER_PHENOTYPE"]

#: Anny's gender phenotype for each SMPL-X gender.
GENDER_PHENOTYPE = {"male": 0.0, "female": 1.0, "neutral": 0.5}
_WEIGHTS = {"stature": 4.0, "leg": 1.0, "arm": 1.0, "hand": 0.5}
_FITTED = (PHENOTYPES.index("height"), PHENOTYPES.index("proportions"))


@dataclass
class BodyLengths:
    """Rest lengths of a body, meters (module docstring); tensors of shape (B,)."""

    stature: torch.Tensor
    leg: torch.Tensor
    arm: torch.Tensor
    hand: torch.Tensor

    def as_dict(self) -> dict[str, float]:
        """name -> length of the first body, meters."""
        return {k: float(getattr(self, k)[0]) for k in _WEIGHTS}


def _extreme_vertices(body: BodyModel, shape: torch.Tensor, count: int = 40) -> torch.Tensor:
    z = body.rest(shape[:1]).vertices[0, :, 2]
    return torch.cat([z.topk(count).indices, (-z).topk(count).indices])


def body_lengths(body: BodyModel, shape: torch.Tensor,
                 vertex_ids: torch.Tensor | None = None) -> BodyLengths:
    """The rest lengths (module docstring) of ``body`` for shapes (B, S).

    Args:
        vertex_ids: the vertices the stature is measured on (default: the 40 highest and 40
            lowest of the first shape's rest body).
    """
    ids = _extreme_vertices(body, shape) if vertex_ids is None else vertex_ids
    rest = body.rest(shape, ids)
    z = rest.vertices[..., 2]
    j = rest.joints
    r = body.roles

    def path(*roles: str) -> torch.Tensor:
        total = 0.0
        for side in ("left", "right"):
            ids_ = [r.index(role, side) if role != "middle" else r.ids("middle", side)[-1]
                    for role in roles]
            for a, b in zip(ids_[:-1], ids_[1:], strict=True):
                total = total + (j[:, a] - j[:, b]).norm(dim=-1)
        return total / 2

    return BodyLengths(stature=z.max(1).values - z.min(1).values, leg=path("hip", "knee", "ankle"),
                       arm=path("shoulder", "elbow", "wrist"), hand=path("wrist", "middle"))


def _loss(got: BodyLengths, want: dict[str, float]) -> torch.Tensor:
    return sum(w * ((getattr(got, k) - want[k]) / want[k]).square() for k, w in _WEIGHTS.items())


def fit_anny_shape(anny: AnnyBody, smplx: BodyModel, betas: torch.Tensor,
                   gender: str = "neutral", iterations: int = 60) -> torch.Tensor:
    """(6,) Anny phenotypes whose rest lengths match the SMPL-X body's (module docstring).

    Args:
        anny: the Anny backend; smplx: the SMPL-X backend.
        betas: (S,) or (1, S) SMPL-X shape.
        gender: ``"neutral"``, ``"male"`` or ``"female"``.
        iterations: Adam steps after the grid.
    Returns:
        (6,) float32 phenotypes in [0, 1], in :data:`~goalgrasp.body.anny_body.PHENOTYPES`
        order.
    """
    if gender not in GENDER_PHENOTYPE:
        raise ValueError(f"gender must be one of {list(GENDER_PHENOTYPE)}, got {gender!r}.")
    with torch.no_grad():
        want = body_lengths(smplx, betas.reshape(1, -1).to(smplx.dtype)).as_dict()
    base = torch.tensor(DEFAULT_PHENOTYPE, dtype=anny.dtype)
    base[PHENOTYPES.index("gender")] = GENDER_PHENOTYPE[gender]
    ids = _extreme_vertices(anny, base[None])
    grid = torch.linspace(0.0, 1.0, 6, dtype=anny.dtype)
    cand = base.repeat(36, 1)
    cand[:, _FITTED[0]] = grid.repeat_interleave(6)
    cand[:, _FITTED[1]] = grid.repeat(6)
    with torch.no_grad():
        losses = _loss(body_lengths(anny, cand, ids), want)
    start = cand[int(losses.argmin()), list(_FITTED)].clamp(0.02, 0.98)
    logit = torch.logit(start).clone().requires_grad_(True)
    opt = torch.optim.Adam([logit], lr=0.1)

    def shape_of(x: torch.Tensor) -> torch.Tensor:
        shape = base.clone()
        return shape.index_put((torch.tensor(_FITTED),), torch.sigmoid(x))[None]

    for _ in range(iterations):
        loss = _loss(body_lengths(anny, shape_of(logit), ids), want).sum()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return shape_of(logit.detach())[0].float()
