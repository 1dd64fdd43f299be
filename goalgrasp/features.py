"""Interaction features (DESIGN §6) and the body-relative frame MNet works in (DESIGN §7).

Conventions (DESIGN §2): world right-handed, +z up, ground z = 0, meters, radians. Every body
backend's rest frame faces -y (:data:`goalgrasp.body.base.FORWARD`), so a body's forward
direction is ``R_root @ (0, -1, 0)``.

**Body frame.** The frame of a body with root rotation ``R_root`` and root position ``p``:

* axes: **x = forward** (the body's heading: its forward direction projected on the ground and
  normalised), **y = left** (``z × x``), **z = up** (world +z); a right-handed rotation about +z;
* origin: the root position projected on the ground, ``(p_x, p_y, 0)``.

``R`` (B, 3, 3) holds the frame's axes as columns in world coordinates, so
``world = R @ local + origin`` and ``local = R^T @ (world - origin)``.

**Heading angle.** ``heading_angle`` is the angle of the heading from world +x, counter-clockwise
seen from above (radians; 0 = facing +x, pi/2 = facing +y), the CLI's convention.
``heading_rotation(theta)`` is the root rotation (about +z) that turns the rest body (facing -y,
i.e. heading -pi/2) to face ``theta``: a turn of ``theta + pi/2``. ``body_frame`` of a body
rotated by ``heading_rotation(theta)`` is ``Rz(theta)``.

**Degenerate heading.** When the forward direction is (nearly) vertical, i.e. its ground
projection is shorter than :data:`HEADING_EPS` (the body lies on its back or front), the heading
falls back on the body's up direction ``R_root @ (0, 0, 1)`` projected on the ground, negated
when the forward direction points up: ``-sign(f_z) * up_xy``. This is the limit of the heading
as the body tips over backwards or forwards, so the frame stays continuous there.
"""

from __future__ import annotations

import torch

from goalgrasp._checks import check_shape
from goalgrasp.body.standing import heading_rotation

__all__ = [
    "HEADING_EPS",
    "nearest_indices",
    "nearest_offsets",
    "interaction_attention",
    "head_direction",
    "heading_direction",
    "heading_angle",
    "heading_rotation",
    "body_frame",
    "points_to_frame",
    "points_from_frame",
    "directions_to_frame",
    "directions_from_frame",
    "pose_to_frame",
    "pose_from_frame",
]

#: Ground-projection length of the forward direction below which the heading falls back on the
#: body's up direction (module docstring).
HEADING_EPS = 1e-4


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


# --- heading ----------------------------------------------------------------------------------
def _check_rotations(name: str, rotation: torch.Tensor) -> None:
    if rotation.dim() < 2:
        raise ValueError(f"{name} must have shape (..., 3, 3), got {tuple(rotation.shape)}.")
    check_shape(name, rotation, [None] * (rotation.dim() - 2) + [3, 3])


def heading_direction(root_rotation: torch.Tensor) -> torch.Tensor:
    """Unit heading on the ground plane (module docstring, with its vertical fallback).

    Args:
        root_rotation: (..., 3, 3) root world orientations.
    Returns:
        (..., 3) unit vectors with z = 0.
    """
    _check_rotations("root_rotation", root_rotation)
    forward = -root_rotation[..., :, 1]  # R @ (0, -1, 0)
    up = root_rotation[..., :, 2]
    f_xy = forward[..., :2]
    norm = f_xy.norm(dim=-1, keepdim=True)
    sign = torch.where(forward[..., 2:] > 0, -1.0, 1.0).to(forward.dtype)
    fallback = sign * up[..., :2]
    degenerate = norm < HEADING_EPS
    h = torch.where(degenerate, fallback, f_xy)
    h = h / h.norm(dim=-1, keepdim=True).clamp_min(torch.finfo(h.dtype).tiny)
    return torch.cat([h, torch.zeros_like(h[..., :1])], dim=-1)


def heading_angle(root_rotation: torch.Tensor) -> torch.Tensor:
    """Heading angle of bodies: radians from world +x, counter-clockwise (0 = facing +x).

    Args:
        root_rotation: (..., 3, 3) root world orientations.
    Returns:
        (...) angles in (-pi, pi].
    """
    h = heading_direction(root_rotation)
    return torch.atan2(h[..., 1], h[..., 0])


# --- body frame -------------------------------------------------------------------------------
def body_frame(
    root_rotation: torch.Tensor, root_position: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """The body-relative frame (x forward, y left, z up; origin under the root).

    Args:
        root_rotation: (B, 3, 3) root world orientation.
        root_position: (B, 3) root world position, meters.
    Returns:
        ``(R, origin)``: R (B, 3, 3) rotation about +z whose columns are the frame axes in world
        coordinates; origin (B, 3) the root position with z = 0, meters.
    """
    check_shape("root_rotation", root_rotation, ("B", 3, 3))
    check_shape("root_position", root_position, (root_rotation.shape[0], 3))
    x = heading_direction(root_rotation)
    z = torch.zeros_like(x)
    z[..., 2] = 1.0
    y = torch.stack([-x[..., 1], x[..., 0], x[..., 2]], dim=-1)  # z × x
    R = torch.stack([x, y, z], dim=-1)
    origin = torch.cat([root_position[..., :2], torch.zeros_like(root_position[..., :1])], -1)
    return R, origin


def _check_frame(R: torch.Tensor, origin: torch.Tensor | None) -> int:
    check_shape("R", R, ("B", 3, 3))
    if origin is not None:
        check_shape("origin", origin, (R.shape[0], 3))
    return R.shape[0]


def _flat(name: str, x: torch.Tensor, batch: int, tail: tuple[int, ...]) -> torch.Tensor:
    """(B, ..., *tail) -> (B, L, *tail)."""
    n = len(tail)
    if x.dim() < n + 1 or x.shape[0] != batch or tuple(x.shape[-n:]) != tail:
        want = "(" + ", ".join([str(batch), "..."] + [str(t) for t in tail]) + ")"
        raise ValueError(f"{name} must have shape {want}, got {tuple(x.shape)}.")
    return x.reshape(batch, -1, *tail)


def directions_to_frame(directions: torch.Tensor, R: torch.Tensor) -> torch.Tensor:
    """World directions (no translation) into the body frame.

    Args:
        directions: (B, ..., 3) world vectors.
        R: (B, 3, 3) from :func:`body_frame`.
    Returns:
        (B, ..., 3) frame coordinates ``R^T d``.
    """
    batch = _check_frame(R, None)
    flat = _flat("directions", directions, batch, (3,))
    return (flat @ R).reshape(directions.shape)


def directions_from_frame(directions: torch.Tensor, R: torch.Tensor) -> torch.Tensor:
    """Body-frame directions back to the world: ``R d``. Shapes as :func:`directions_to_frame`."""
    batch = _check_frame(R, None)
    flat = _flat("directions", directions, batch, (3,))
    return (flat @ R.transpose(-1, -2)).reshape(directions.shape)


def points_to_frame(points: torch.Tensor, R: torch.Tensor, origin: torch.Tensor) -> torch.Tensor:
    """World points into the body frame: ``R^T (p - origin)``.

    Args:
        points: (B, ..., 3) world points, meters.
        R, origin: (B, 3, 3), (B, 3) from :func:`body_frame`.
    Returns:
        (B, ..., 3) frame coordinates, meters.
    """
    batch = _check_frame(R, origin)
    flat = _flat("points", points, batch, (3,))
    return ((flat - origin[:, None]) @ R).reshape(points.shape)


def points_from_frame(points: torch.Tensor, R: torch.Tensor, origin: torch.Tensor) -> torch.Tensor:
    """Body-frame points back to the world: ``R p + origin``. Shapes as :func:`points_to_frame`."""
    batch = _check_frame(R, origin)
    flat = _flat("points", points, batch, (3,))
    return (flat @ R.transpose(-1, -2) + origin[:, None]).reshape(points.shape)


def pose_to_frame(
    root_rotation: torch.Tensor, translation: torch.Tensor, R: torch.Tensor, origin: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Root rotations and translations (world) into the body frame.

    Args:
        root_rotation: (B, ..., 3, 3) root world orientations (e.g. (B, T, 3, 3) frames).
        translation: (B, ..., 3) root world positions, meters.
        R, origin: (B, 3, 3), (B, 3) from :func:`body_frame`.
    Returns:
        ``(R^T R_root, R^T (t - origin))`` with the input shapes.
    """
    batch = _check_frame(R, origin)
    rot = _flat("root_rotation", root_rotation, batch, (3, 3))
    local_rot = (R.transpose(-1, -2)[:, None] @ rot).reshape(root_rotation.shape)
    return local_rot, points_to_frame(translation, R, origin)


def pose_from_frame(
    root_rotation: torch.Tensor, translation: torch.Tensor, R: torch.Tensor, origin: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Inverse of :func:`pose_to_frame`: ``(R R_local, R t_local + origin)``, same shapes."""
    batch = _check_frame(R, origin)
    rot = _flat("root_rotation", root_rotation, batch, (3, 3))
    world_rot = (R[:, None] @ rot).reshape(root_rotation.shape)
    return world_rot, points_from_frame(translation, R, origin)
