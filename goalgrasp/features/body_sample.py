"""What the networks see of a body: positions within its body sample, and the rest state of a
batch of shapes repeated for posing many frames at once.

The *body sample* (``body.regions.body_sample``, N = 400 vertices for Anny) is the subset of
vertices the networks read and write; other regions (the right-hand sample, the feet) are
addressed by their positions within it.
"""

from __future__ import annotations

import torch

from goalgrasp.body import BodyModel, RestState

__all__ = ["region_positions", "repeat_rest"]


def region_positions(body: BodyModel, ids: torch.Tensor) -> torch.Tensor:
    """Positions within ``body.regions.body_sample`` of the sample vertices that belong to
    ``ids`` (e.g. ``right_hand_sample``: all of it; ``right_foot``: the feet's share).

    Args:
        body: the body backend.
        ids: (K,) vertex ids of the region.
    Returns:
        (M,) LongTensor (CPU) of positions into the body sample, ascending.
    """
    sample = body.regions.body_sample
    return torch.nonzero(torch.isin(sample, ids.to(sample.device))).reshape(-1).cpu()


def repeat_rest(rest: RestState, times: int, rows: torch.Tensor | None = None) -> RestState:
    """The rest state of B shapes (or of their ``rows``), each repeated ``times`` in a row,
    to pose B * ``times`` frames at once.

    Args:
        rest: the rest state of B shapes (``body.rest``).
        times: repeats of each shape.
        rows: (B',) LongTensor of the shapes to keep, or None for all.
    Returns:
        the rest state of (B' or B) * ``times`` bodies.
    """
    def rep(x):
        if x is None:
            return None
        return (x if rows is None else x[rows]).repeat_interleave(times, dim=0)
    return RestState(vertices=rep(rest.vertices), joints=rep(rest.joints),
                     vertex_ids=rest.vertex_ids, orientations=rep(rest.orientations))
