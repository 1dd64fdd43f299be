"""The body-relative frame MNet works in (DESIGN §7).

Conventions (DESIGN §2): world right-handed, +z up, ground z = 0, meters, radians. Every body
backend's rest frame faces -y (:data:`goalgrasp.body.base.FORWARD`), so a body's forward
direction is ``R_root @ (0, -1, 0)``.

**Body frame.** The frame of a body with root rotation ``R_root`` and root position ``p``:

* axes: **x = forward** (the body's heading, :func:`goalgrasp.rotations.heading_direction`:
  its forward direction projected on the ground and normalised, with the fallback on the up
  direction when the body lies down), **y = left** (``z × x``), **z = up** (world +z); a
  right-handed rotation about +z;
* origin: the root position projected on the ground, ``(p_x, p_y, 0)``.

``R`` (B, 3, 3) holds the frame's axes as columns in world coordinates, so
``world = R @ local + origin`` and ``local = R^T @ (world - origin)``. ``body_frame`` of a body
rotated by ``heading_rotation(theta)`` is ``rotz(theta)`` (:mod:`goalgrasp.rotations`).
"""

from __future__ import annotations

import torch

from goalgrasp._checks import check_shape
from goalgrasp.rotations import heading_direction

__all__ = [
    "body_frame",
    "directions_from_frame",
    "directions_to_frame",
    "points_from_frame",
    "points_to_frame",
    "pose_from_frame",
    "pose_to_frame",
]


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
