"""Interaction features (DESIGN §6): offsets between body and object vertices, the
interaction-aware attention on them, and the head direction.

Conventions (DESIGN §2): world right-handed, +z up, meters.
"""

from __future__ import annotations

import torch

from goalgrasp._checks import check_shape

__all__ = ["head_direction", "interaction_attention", "nearest_indices", "nearest_offsets"]


# --- offsets and attention --------------------------------------------------------------------
def nearest_indices(
    source: torch.Tensor, target: torch.Tensor, chunk_size: int = 1024
) -> torch.Tensor:
    """Index of the nearest target vertex for every source vertex (not differentiable).

    Args:
        source: (B, N, 3) points, meters.
        target: (B, M, 3) points, meters, M >= 1.
        chunk_size: source points per ``torch.cdist`` call (memory B * chunk_size * M).
    Returns:
        (B, N) LongTensor of indices into ``target``'s second dimension.
    """
    check_shape("source", source, ("B", "N", 3))
    check_shape("target", target, (source.shape[0], "M", 3))
    if target.shape[1] == 0:
        raise ValueError("target must hold at least one point, got M = 0.")
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}.")
    with torch.no_grad():
        src, tgt = source.detach(), target.detach()
        parts = [
            torch.cdist(src[:, i : i + chunk_size], tgt,
                        compute_mode="donot_use_mm_for_euclid_dist").argmin(dim=2)
            for i in range(0, src.shape[1], chunk_size)
        ]
    if not parts:
        return torch.zeros(source.shape[0], 0, dtype=torch.long, device=source.device)
    return torch.cat(parts, dim=1)


def nearest_offsets(
    source: torch.Tensor, target: torch.Tensor, chunk_size: int = 1024
) -> torch.Tensor:
    """Offsets ``d(vs, vt)``: for each source vertex, the vector to its nearest target vertex.

    The pairing is chosen without gradient (exact Euclidean distances, chunked ``cdist``);
    the offsets ``target[nearest] - source`` are differentiable in both inputs.

    Args:
        source: (B, N, 3) e.g. body vertices, meters.
        target: (B, M, 3) e.g. object vertices, meters, M >= 1.
        chunk_size: source points per ``cdist`` call.
    Returns:
        (B, N, 3) offsets, meters, pointing from each source vertex to its nearest target.
    """
    idx = nearest_indices(source, target, chunk_size)
    chosen = torch.gather(target, 1, idx.unsqueeze(-1).expand(-1, -1, 3))
    return chosen - source


def interaction_attention(distances: torch.Tensor, w: float = 5.0) -> torch.Tensor:
    """Interaction-aware attention ``I_w(d) = exp(-w d)`` (DESIGN §6).

    Args:
        distances: (...) non-negative distances, meters (e.g. offset norms).
        w: decay per meter (5 in the paper).
    Returns:
        (...) weights in (0, 1], 1 at contact.
    """
    if not isinstance(distances, torch.Tensor):
        raise TypeError(f"distances must be a torch.Tensor, got {type(distances).__name__}.")
    return torch.exp(-w * distances)


def head_direction(vertices: torch.Tensor, head_pair: torch.Tensor) -> torch.Tensor:
    """Unit head direction: front minus back head vertex (DESIGN §6).

    Args:
        vertices: (..., V, 3) body vertices, meters.
        head_pair: (2,) vertex ids (back, front), e.g. ``VertexRegions.head_pair``.
    Returns:
        (..., 3) unit vectors.
    """
    if vertices.dim() < 2:
        raise ValueError(f"vertices must have shape (..., V, 3), got {tuple(vertices.shape)}.")
    check_shape("vertices", vertices, [None] * (vertices.dim() - 1) + [3])
    check_shape("head_pair", head_pair, (2,))
    pair = head_pair.to(device=vertices.device, dtype=torch.long)
    d = vertices[..., pair[1], :] - vertices[..., pair[0], :]
    return d / d.norm(dim=-1, keepdim=True).clamp_min(torch.finfo(d.dtype).tiny)
