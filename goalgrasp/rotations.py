"""Rotations: the 6D form, the rotation between two vectors, rotations about +z, the heading
of a body.

Conventions (DESIGN §2): world right-handed, +z up, radians; a rotation matrix R (3, 3) acts on
column vectors (``v' = R v``) and its columns are the rotated frame's axes. Every function takes
any number of leading batch dimensions (``...``) and keeps the input's dtype and device.

**6D form** (Zhou et al., CVPR 2019): a rotation matrix written as its first two columns,
flattened row by row: ``R[..., :2].reshape(..., 6)`` = ``(R00, R01, R10, R11, R20, R21)``.
Back to a matrix by Gram-Schmidt on those two columns
(:func:`~goalgrasp.rotation_maps.special_gramschmidt`), so any 6 numbers (not two parallel
vectors) give a rotation.

**Rotation about +z.** ``rotz(a)`` = ``[[cos a, -sin a, 0], [sin a, cos a, 0], [0, 0, 1]]``,
counter-clockwise seen from above (0 maps +x to +x, pi/2 maps +x to +y).

**Heading of a body.** Every body backend's rest frame faces -y
(:data:`goalgrasp.body.base.FORWARD`), so a body's forward direction is ``R_root @ (0, -1, 0)``.
Its *heading* is that direction projected on the ground and normalised;
``heading_angle`` is its angle from world +x, counter-clockwise seen from above (0 = facing +x,
pi/2 = facing +y), the CLI's convention. ``heading_rotation(theta)`` is the root rotation (about
+z) that turns the rest body (heading -pi/2) to face ``theta``: ``rotz(theta + pi/2)``.

**Degenerate heading.** When the forward direction is (nearly) vertical, i.e. its ground
projection is shorter than :data:`HEADING_EPS` (the body lies on its back or front), the heading
falls back on the body's up direction ``R_root @ (0, 0, 1)`` projected on the ground, negated
when the forward direction points up: ``-sign(f_z) * up_xy``. This is the limit of the heading
as the body tips over backwards or forwards, so the heading stays continuous there.
"""

from __future__ import annotations

import math

import torch

from goalgrasp._checks import check_shape
from goalgrasp.rotation_maps import rotvec_to_rotmat, special_gramschmidt

__all__ = [
    "HEADING_EPS",
    "heading_angle",
    "heading_direction",
    "heading_rotation",
    "rot6d_to_rotmat",
    "rotation_between",
    "rotmat_to_6d",
    "rotz",
]

#: Ground-projection length of the forward direction below which the heading falls back on the
#: body's up direction (module docstring).
HEADING_EPS = 1e-4


def _check_rotations(name: str, rotation: torch.Tensor) -> None:
    if not isinstance(rotation, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(rotation).__name__}.")
    if rotation.dim() < 2:
        raise ValueError(f"{name} must have shape (..., 3, 3), got {tuple(rotation.shape)}.")
    check_shape(name, rotation, [None] * (rotation.dim() - 2) + [3, 3])


# --- the 6D form ------------------------------------------------------------------------------
def rotmat_to_6d(rotations: torch.Tensor) -> torch.Tensor:
    """Rotation matrices to the 6D form (module docstring).

    Args:
        rotations: (..., 3, 3) rotation matrices.
    Returns:
        (..., 6) their first two columns, row by row.
    """
    _check_rotations("rotations", rotations)
    return rotations[..., :2].reshape(*rotations.shape[:-2], 6)


def rot6d_to_rotmat(rot6d: torch.Tensor) -> torch.Tensor:
    """6D rotations (module docstring) to rotation matrices, by Gram-Schmidt.

    Args:
        rot6d: (..., 6) any numbers whose two 3-vectors (``rot6d.reshape(..., 3, 2)``'s
            columns) are not parallel.
    Returns:
        (..., 3, 3) rotation matrices (differentiable).
    """
    if not isinstance(rot6d, torch.Tensor):
        raise TypeError(f"rot6d must be a torch.Tensor, got {type(rot6d).__name__}.")
    if rot6d.dim() < 1 or rot6d.shape[-1] != 6:
        raise ValueError(f"rot6d must have shape (..., 6), got {tuple(rot6d.shape)}.")
    return special_gramschmidt(rot6d.reshape(*rot6d.shape[:-1], 3, 2), epsilon=1e-8)


# --- rotation between two directions ------------------------------------------------------------
def _perpendicular(a: torch.Tensor) -> torch.Tensor:
    """(..., 3) unit vectors perpendicular to the unit vectors ``a`` (..., 3): ``a`` crossed
    with the world axis it is least aligned with."""
    least = a.abs().argmin(dim=-1, keepdim=True)
    axis = torch.zeros_like(a).scatter_(-1, least, 1.0)
    n = torch.linalg.cross(a, axis)
    return n / n.norm(dim=-1, keepdim=True)


def _smallest_rotation(a: torch.Tensor, b: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """Rotation vectors (..., 3) of the smallest rotations taking unit ``a`` to unit ``b``
    (about ``a × b`` by their angle), with ``sin`` and ``cos`` (..., 1) of that angle."""
    axis = torch.linalg.cross(a, b)
    sin = axis.norm(dim=-1, keepdim=True)
    cos = (a * b).sum(-1, keepdim=True)
    rotvec = axis / sin.clamp(min=torch.finfo(a.dtype).tiny) * torch.atan2(sin, cos)
    return rotvec, sin, cos


def rotation_between(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """The smallest rotations taking unit vectors ``a`` to unit vectors ``b``.

    The rotation turns about ``a × b`` by the angle between them. For (nearly) opposite
    directions, where that axis is undefined (``|a × b|`` below the square root of the dtype's
    machine epsilon and ``a · b < 0``), it is a half turn about the axis perpendicular to ``a``
    given by ``a ×`` (the world axis least aligned with ``a``), followed by the small rotation
    from ``-a`` to ``b``: still a rotation taking ``a`` exactly to ``b``, within that epsilon of
    the smallest angle. The same directions give the identity.

    Args:
        a: (..., 3) unit vectors (not normalised here: normalise them first).
        b: (..., 3) unit vectors, broadcast against ``a``.
    Returns:
        (..., 3, 3) rotation matrices R with ``R a = b``.
    """
    for name, v in (("a", a), ("b", b)):
        if not isinstance(v, torch.Tensor):
            raise TypeError(f"{name} must be a torch.Tensor, got {type(v).__name__}.")
        if v.dim() < 1 or v.shape[-1] != 3:
            raise ValueError(f"{name} must have shape (..., 3), got {tuple(v.shape)}.")
    a, b = torch.broadcast_tensors(a, b)
    rotvec, sin, cos = _smallest_rotation(a, b)
    rotation = rotvec_to_rotmat(rotvec)
    opposite = (sin < math.sqrt(torch.finfo(a.dtype).eps)) & (cos < 0)
    if bool(opposite.any()):
        n = _perpendicular(a)
        half_turn = 2.0 * n[..., :, None] * n[..., None, :] - torch.eye(3, dtype=a.dtype,
                                                                       device=a.device)
        rest = rotvec_to_rotmat(_smallest_rotation(-a, b)[0])
        rotation = torch.where(opposite[..., None], rest @ half_turn, rotation)
    return rotation


# --- rotations about +z ----------------------------------------------------------------------
def rotz(angle: torch.Tensor) -> torch.Tensor:
    """Rotations about +z (module docstring), counter-clockwise seen from above.

    Built by :func:`~goalgrasp.rotation_maps.rotvec_to_rotmat` of ``(0, 0, angle)`` (Rodrigues'
    formula, second-order series below 1e-4 rad): the z row and column are exactly (0, 0, 1),
    the xy block is ``cos`` and ``sin`` to within rounding (1e-7 in float32, 1e-13 in float64).

    Args:
        angle: (...) angles, radians.
    Returns:
        (..., 3, 3) rotation matrices.
    """
    if not isinstance(angle, torch.Tensor):
        raise TypeError(f"angle must be a torch.Tensor, got {type(angle).__name__}.")
    zero = torch.zeros_like(angle)
    return rotvec_to_rotmat(torch.stack([zero, zero, angle], dim=-1))


# --- the heading of a body ----------------------------------------------------------------------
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


def heading_rotation(heading: torch.Tensor) -> torch.Tensor:
    """Root rotation about +z that makes a rest-pose body (facing -y) face ``heading``.

    ``rotz(heading + pi/2)``; :func:`heading_angle` inverts it (modulo 2 pi).

    Args:
        heading: (...) angles in radians (0 = facing +x, counter-clockwise).
    Returns:
        (..., 3, 3) rotation matrices.
    """
    if not isinstance(heading, torch.Tensor):
        raise TypeError(f"heading must be a torch.Tensor, got {type(heading).__name__}.")
    return rotz(heading + math.pi / 2)
