"""The support term of the refinements: keep body vertices out of what the object rests on.

A support's signed distance (:meth:`goalgrasp.objects.support.Support.signed_distance`, or any
callable with its contract: points (B, ..., P, 3) -> (B, ..., P) meters, negative inside,
batch first) is read at the body vertices that come near it; the penalty is their depth past
a small margin. Only vertices within ``radius`` of the support in the initial poses are
skinned inside the optimisation loops (:func:`support_candidates`), so the term costs little
when the body stays clear. Conventions: meters, +z up.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from goalgrasp.body.base import BodyModel
from goalgrasp.features import repeat_rest

__all__ = ["SUPPORT_MARGIN_M", "SupportDistance", "first_entry", "support_candidates",
           "support_penalty"]

#: Signed distance a vertex should keep from the support, meters (the penalty starts there).
SUPPORT_MARGIN_M = 0.003

SupportDistance = Callable[[torch.Tensor], torch.Tensor]


def support_candidates(
    body: BodyModel,
    shape: torch.Tensor,
    rotations: torch.Tensor,
    translation: torch.Tensor,
    distance: SupportDistance,
    radius: float = 0.08,
    cap: int = 1500,
    stride: int = 2,
    chunk: int = 32,
) -> torch.Tensor:
    """Vertex ids (K,) (K <= ``cap``, possibly 0) that come within ``radius`` of the support in
    any of the poses, closest first, from every ``stride``-th vertex.

    Args:
        shape: (B, S); rotations: (B, N, J, 3, 3); translation: (B, N, 3) meters (N poses of
            each of B bodies, in the frame ``distance`` reads).
    """
    ids = torch.arange(0, body.num_vertices, stride, device=rotations.device)
    best = torch.full((len(ids),), float("inf"), dtype=rotations.dtype, device=rotations.device)
    for _, sd in _chunk_distances(body, shape, rotations, translation, ids, distance, chunk):
        best = torch.minimum(best, sd.reshape(-1, len(ids)).amin(0).to(best.dtype))
    near = torch.nonzero(best < radius).flatten()
    near = near[torch.argsort(best[near])][:cap]
    return ids[near.sort().values]


def first_entry(
    body: BodyModel,
    shape: torch.Tensor,
    rotations: torch.Tensor,
    translation: torch.Tensor,
    lengths: torch.Tensor,
    distance: SupportDistance,
    margin: float = SUPPORT_MARGIN_M,
    stride: int = 4,
    chunk: int = 32,
) -> torch.Tensor:
    """(B,) first frame where a body vertex (every ``stride``-th) is more than ``margin``
    inside the support, or T where none is, over ``lengths`` (B,) valid frames.

    Args:
        shape: (B, S); rotations: (B, T, J, 3, 3); translation: (B, T, 3) meters.
    """
    batch, frames = rotations.shape[:2]
    dev = rotations.device
    ids = torch.arange(0, body.num_vertices, stride, device=dev)
    deep = torch.zeros(batch, frames, dtype=torch.bool, device=dev)
    for start, sd in _chunk_distances(body, shape, rotations, translation, ids, distance, chunk):
        deep[:, start:start + sd.shape[1]] = sd.amin(-1) < -margin
    deep &= torch.arange(frames, device=dev)[None] < lengths.to(dev)[:, None]
    return torch.where(deep.any(1), deep.float().argmax(1).long(),
                       torch.full((batch,), frames, dtype=torch.long, device=dev))


def support_penalty(sd: torch.Tensor, margin: float = SUPPORT_MARGIN_M) -> torch.Tensor:
    """(...) summed depth past ``margin`` of signed distances ``sd`` (..., P), meters."""
    return torch.relu(margin - sd).sum(-1)


def _chunk_distances(body: BodyModel, shape: torch.Tensor, rotations: torch.Tensor,
                     translation: torch.Tensor, ids: torch.Tensor, distance: SupportDistance,
                     chunk: int):
    """Yield ``(start, sd)`` over chunks of the N poses of rotations (B, N, J, 3, 3) and
    translation (B, N, 3): ``sd`` (B, n, K) the support distances of vertices ``ids`` posed
    in poses ``start .. start + n`` (no gradients)."""
    batch, poses = rotations.shape[:2]
    with torch.no_grad():
        rest = body.rest(shape.to(rotations.dtype), ids)
        for start in range(0, poses, chunk):
            n = min(chunk, poses - start)
            v = body.pose(repeat_rest(rest, n), rotations[:, start:start + n].flatten(0, 1),
                          translation[:, start:start + n].flatten(0, 1)).vertices
            yield start, distance(v.reshape(batch, n, -1, 3))
