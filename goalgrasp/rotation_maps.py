"""Maps between rotation representations: rotation vectors, matrices and unit quaternions,
plus the nearest rotation to a matrix, Gram-Schmidt and the geodesic angle.

The project's own versions of what roma offers, because importing roma imports
``torch._dynamo`` (about 1.3 s, two thirds of the command-line start-up budget of issue 16).
The formulas are the textbook ones; ``tests/test_rotation_maps.py`` checks each against roma.

Conventions (DESIGN §2): a rotation matrix acts on column vectors; a rotation vector is
``angle * axis`` in radians; quaternions are **XYZW** (as in glTF, roma and scipy). Every
function takes any number of leading batch dimensions and keeps the input's dtype and device,
and all are differentiable (no NaN gradient at the identity).
"""

from __future__ import annotations

import math

import torch

__all__ = [
    "rotmat_geodesic_distance",
    "rotmat_to_rotvec",
    "rotmat_to_unitquat",
    "rotvec_to_rotmat",
    "so3_left_jacobian",
    "special_gramschmidt",
    "special_procrustes",
    "unitquat_to_rotmat",
]

#: Below this squared angle (rad^2; for quaternions squared |xyz|) the maps use small-angle series.
_SMALL_ANGLE2 = 1e-8


def _skew(v: torch.Tensor) -> torch.Tensor:
    """(..., 3) -> (..., 3, 3) cross-product matrices ``[v]_x``."""
    x, y, z = v.unbind(-1)
    zero = torch.zeros_like(x)
    return torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).reshape(*v.shape, 3)


def rotvec_to_rotmat(rotvec: torch.Tensor) -> torch.Tensor:
    """Rotation vectors (..., 3) to rotation matrices (..., 3, 3), by Rodrigues' formula.

    ``R = I + sin(t) [k]_x + (1 - cos(t)) [k]_x^2`` about the unit axis ``k`` (so a rotation
    about a world axis keeps that axis's row and column exact); below ``t^2 = 1e-8`` the
    second-order ``I + [v]_x + [v]_x^2 / 2``, whose gradient is finite at zero.
    """
    theta2 = (rotvec * rotvec).sum(-1, keepdim=True)[..., None]
    small = theta2 < _SMALL_ANGLE2
    theta = torch.where(small, torch.ones_like(theta2), theta2).sqrt()
    axis = rotvec / theta[..., 0]
    eye = torch.eye(3, dtype=rotvec.dtype, device=rotvec.device)
    unit = _skew(axis)
    large = eye + torch.sin(theta) * unit + (1.0 - torch.cos(theta)) * (unit @ unit)
    k = _skew(rotvec)
    series = eye + k + 0.5 * (k @ k)
    return torch.where(small, series, large)


def unitquat_to_rotmat(quat: torch.Tensor) -> torch.Tensor:
    """Unit quaternions (..., 4), XYZW, to rotation matrices (..., 3, 3)."""
    x, y, z, w = quat.unbind(-1)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    rows = [1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)]
    return torch.stack(rows, dim=-1).reshape(*quat.shape[:-1], 3, 3)


def rotmat_to_unitquat(rotation: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (..., 3, 3) to unit quaternions (..., 4), XYZW.

    Shepperd's method: of the four algebraically equal forms, the one built on the largest of
    ``trace`` and the three diagonal entries, so no division by a small number. The sign is the
    one that form gives (``q`` and ``-q`` are the same rotation).
    """
    m = rotation
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    trace = m00 + m11 + m22
    # One candidate (unnormalised) quaternion per form, rows: x, y, z, w largest.
    candidates = torch.stack([
        torch.stack([1 + 2 * m00 - trace, m[..., 0, 1] + m[..., 1, 0],
                     m[..., 0, 2] + m[..., 2, 0], m[..., 2, 1] - m[..., 1, 2]], -1),
        torch.stack([m[..., 0, 1] + m[..., 1, 0], 1 + 2 * m11 - trace,
                     m[..., 1, 2] + m[..., 2, 1], m[..., 0, 2] - m[..., 2, 0]], -1),
        torch.stack([m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1],
                     1 + 2 * m22 - trace, m[..., 1, 0] - m[..., 0, 1]], -1),
        torch.stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0],
                     m[..., 1, 0] - m[..., 0, 1], 1 + trace], -1),
    ], dim=-2)
    choice = torch.stack([m00, m11, m22, trace], -1).argmax(-1)
    index = choice[..., None, None].expand(*choice.shape, 1, 4)
    q = candidates.gather(-2, index).squeeze(-2)
    return q / q.norm(dim=-1, keepdim=True)


def rotmat_to_rotvec(rotation: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (..., 3, 3) to rotation vectors (..., 3), angles in [0, pi].

    Through the unit quaternion (``w >= 0``): ``angle = 2 atan2(|xyz|, w)`` about ``xyz``;
    near the identity the first-order ``2 xyz / w``.
    """
    q = rotmat_to_unitquat(rotation)
    q = torch.where(q[..., 3:] < 0, -q, q)
    xyz, w = q[..., :3], q[..., 3:]
    n2 = (xyz * xyz).sum(-1, keepdim=True)
    small = n2 < _SMALL_ANGLE2
    n = torch.where(small, torch.ones_like(n2), n2).sqrt()
    scale = torch.where(small, 2.0 / w, 2.0 * torch.atan2(n, w) / n)
    return scale * xyz


def rotmat_geodesic_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Angles (...) in radians of the rotations taking ``a`` (..., 3, 3) to ``b``.

    From ``|b - a|_F = 2 sqrt(2) sin(angle / 2)``, well conditioned near zero.
    """
    chord = torch.linalg.matrix_norm(b - a) / (2.0 * math.sqrt(2.0))
    return 2.0 * torch.asin(chord.clamp(max=1.0))


class _Procrustes(torch.autograd.Function):
    """``U' V^T`` from the SVD ``M = U S V^T``, ``U'`` = ``U`` with its last column negated
    where ``det(U V^T) < 0``, with a backward that stays finite when singular values repeat.

    With ``s'`` the singular values signed like ``U'``'s columns, ``dR = U' X V^T`` where
    ``X_ij = (A_ij - A_ji) / (s'_i + s'_j)`` and ``A = U'^T dM V``; so the gradient of ``M``
    is ``U' Y V^T`` with ``Y_ij = (B_ij - B_ji) / (s'_i + s'_j)``, ``B = U'^T G V``. The
    division by ``t = s'_i + s'_j`` is damped as ``t / (t^2 + 1e-10)``: it only matters where
    the nearest rotation is ambiguous (``t`` near 0). torch's own SVD backward divides by
    ``s_i^2 - s_j^2``, which is 0 for a matrix that is already (nearly) a rotation.
    """

    @staticmethod
    def forward(matrix: torch.Tensor) -> tuple[torch.Tensor, ...]:
        u, s, vh = torch.linalg.svd(matrix)
        sign = torch.where(torch.det(u @ vh) < 0, -1.0, 1.0).to(u.dtype)
        flip = torch.cat([torch.ones_like(s[..., :2]), sign[..., None]], -1)
        u = u * flip[..., None, :]
        return u @ vh, u, s * flip, vh

    @staticmethod
    def setup_context(ctx, inputs, output) -> None:
        _, u, s, vh = output
        ctx.save_for_backward(u, s, vh)
        ctx.mark_non_differentiable(u, s, vh)

    @staticmethod
    def backward(ctx, grad: torch.Tensor, *_) -> torch.Tensor:
        u, s, vh = ctx.saved_tensors
        v = vh.transpose(-1, -2)
        b = u.transpose(-1, -2) @ grad @ v
        t = s[..., :, None] + s[..., None, :]
        y = (b - b.transpose(-1, -2)) * (t / (t * t + 1e-10))
        return u @ y @ vh


def special_procrustes(matrix: torch.Tensor) -> torch.Tensor:
    """The rotation nearest (Frobenius) to each matrix (..., 3, 3): ``U diag(1, 1, d) V^T``
    from the SVD ``M = U S V^T``, with ``d = det(U V^T)`` so the result is a rotation.
    Differentiable, with a gradient that stays finite for matrices that are already rotations
    (:class:`_Procrustes`)."""
    return _Procrustes.apply(matrix)[0]


def special_gramschmidt(columns: torch.Tensor, epsilon: float = 1e-8) -> torch.Tensor:
    """Rotations (..., 3, 3) from two 3-vectors (..., 3, 2) by Gram-Schmidt: the first column
    normalised, the second made orthogonal to it and normalised, the third their cross product.
    ``epsilon`` bounds the norms divided by (vectors must not be zero or parallel)."""
    a, b = columns[..., 0], columns[..., 1]
    x = a / a.norm(dim=-1, keepdim=True).clamp_min(epsilon)
    y = b - (x * b).sum(-1, keepdim=True) * x
    y = y / y.norm(dim=-1, keepdim=True).clamp_min(epsilon)
    z = torch.linalg.cross(x, y)
    return torch.stack([x, y, z], dim=-1)


def so3_left_jacobian(rotvec: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) left Jacobian of SO(3) at (..., 3) rotation vectors:
    ``exp(v + dv) = exp(J dv) exp(v)`` to first order."""
    theta2 = (rotvec * rotvec).sum(-1)[..., None, None]
    small = theta2 < 1e-8
    theta2_safe = torch.where(small, torch.ones_like(theta2), theta2)
    theta = theta2_safe.sqrt()
    a = torch.where(small, 0.5 - theta2 / 24.0, (1.0 - torch.cos(theta)) / theta2_safe)
    b = torch.where(small, 1.0 / 6.0 - theta2 / 120.0,
                    (theta - torch.sin(theta)) / (theta2_safe * theta))
    k = _skew(rotvec)
    eye = torch.eye(3, dtype=rotvec.dtype, device=rotvec.device)
    return eye + a * k + b * (k @ k)
