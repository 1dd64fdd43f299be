"""The project's rotation maps agree with roma's (which anny depends on, so it is installed)
on random rotations, near the identity and near half turns, and have finite gradients."""

import math

import pytest
import roma
import torch

from goalgrasp.rotation_maps import (
    rotmat_geodesic_distance,
    rotmat_to_rotvec,
    rotmat_to_unitquat,
    rotvec_to_rotmat,
    so3_left_jacobian,
    special_gramschmidt,
    special_procrustes,
    unitquat_to_rotmat,
)


def _rotvecs(dtype=torch.float64) -> torch.Tensor:
    """(N, 3) rotation vectors: random ones, tiny ones, zero and nearly half turns."""
    g = torch.Generator().manual_seed(0)
    axes = torch.nn.functional.normalize(torch.randn(40, 3, generator=g, dtype=dtype), dim=-1)
    angles = torch.cat([
        torch.rand(20, generator=g, dtype=dtype) * math.pi,
        torch.tensor([0.0, 1e-9, 1e-6, 1e-4, 1e-3], dtype=dtype),
        math.pi - torch.tensor([0.0, 1e-7, 1e-4, 1e-2, 0.1], dtype=dtype),
        torch.rand(10, generator=g, dtype=dtype) * 0.01,
    ])
    return axes * angles[:, None]


@pytest.mark.parametrize("dtype,tol", [(torch.float64, 1e-12), (torch.float32, 2e-6)])
def test_rotvec_to_rotmat_matches_roma(dtype, tol):
    v = _rotvecs(dtype)
    ours = rotvec_to_rotmat(v)
    assert ours.dtype == dtype
    assert torch.allclose(ours, roma.rotvec_to_rotmat(v), atol=tol, rtol=0)
    eye = torch.eye(3, dtype=dtype).expand_as(ours)
    assert torch.allclose(ours @ ours.transpose(-1, -2), eye, atol=10 * tol)


def test_quaternions_match_roma_up_to_sign_and_round_trip():
    r = roma.rotvec_to_rotmat(_rotvecs())
    q = rotmat_to_unitquat(r)
    ref = roma.rotmat_to_unitquat(r)
    same = torch.minimum((q - ref).abs().amax(-1), (q + ref).abs().amax(-1))
    assert float(same.max()) < 1e-12
    assert torch.allclose(unitquat_to_rotmat(q), r, atol=1e-12)
    assert torch.allclose(unitquat_to_rotmat(ref), roma.unitquat_to_rotmat(ref), atol=1e-12)


def test_rotmat_to_rotvec_inverts_rotvec_to_rotmat():
    v = _rotvecs()
    back = rotmat_to_rotvec(rotvec_to_rotmat(v))
    ok = v.norm(dim=-1) < math.pi - 1e-6  # at a half turn +axis and -axis are the same rotation
    assert torch.allclose(back[ok], v[ok], atol=1e-9)
    assert torch.allclose(rotvec_to_rotmat(back), rotvec_to_rotmat(v), atol=1e-9)
    r = rotvec_to_rotmat(v)
    assert torch.allclose(back, roma.rotmat_to_rotvec(r), atol=1e-7) or torch.allclose(
        rotvec_to_rotmat(roma.rotmat_to_rotvec(r)), r, atol=1e-9)


def test_geodesic_distance_is_the_angle_between():
    a = rotvec_to_rotmat(_rotvecs())
    v = _rotvecs().flip(0) * 0.7
    b = a @ rotvec_to_rotmat(v)
    angle = rotmat_geodesic_distance(a, b)
    assert torch.allclose(angle, v.norm(dim=-1), atol=1e-7)
    assert torch.allclose(angle, roma.rotmat_geodesic_distance(a, b), atol=1e-12)


def test_procrustes_and_gramschmidt_match_roma():
    g = torch.Generator().manual_seed(1)
    m = torch.randn(50, 3, 3, generator=g, dtype=torch.float64)
    r = special_procrustes(m)
    assert torch.allclose(r, roma.special_procrustes(m), atol=1e-9)
    assert torch.allclose(torch.det(r), torch.ones(50, dtype=torch.float64), atol=1e-12)
    noisy = rotvec_to_rotmat(_rotvecs()) + 1e-3 * torch.randn(40, 3, 3, generator=g,
                                                               dtype=torch.float64)
    assert torch.allclose(special_procrustes(noisy), roma.special_procrustes(noisy), atol=1e-9)
    cols = torch.randn(50, 3, 2, generator=g, dtype=torch.float64)
    assert torch.allclose(special_gramschmidt(cols), roma.special_gramschmidt(cols), atol=1e-12)


def test_gradients_are_finite_at_the_identity():
    v = torch.zeros(2, 3, dtype=torch.float64, requires_grad=True)
    rotvec_to_rotmat(v).sum().backward()
    assert torch.isfinite(v.grad).all()
    # d R / d v at 0 is the skew matrix: R[2, 1] grows with v_x.
    w = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    rotvec_to_rotmat(w)[2, 1].backward()
    assert float(w.grad[0]) == pytest.approx(1.0)
    r = torch.eye(3, dtype=torch.float64).requires_grad_(True)
    rotmat_to_rotvec(r).sum().backward()
    assert torch.isfinite(r.grad).all()


def test_procrustes_gradient_is_right_and_finite_on_rotations():
    g = torch.Generator().manual_seed(2)
    m = torch.randn(3, 3, 3, generator=g, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(special_procrustes, (m,))
    # A rotation has three equal singular values: torch's SVD backward gives NaN there.
    r = rotvec_to_rotmat(_rotvecs()[:4]).clone().requires_grad_(True)
    assert torch.autograd.gradcheck(special_procrustes, (r,))
    rotz_half = torch.diag(torch.tensor([-1.0, -1.0, 1.0], dtype=torch.float64))
    flipped = (rotz_half @ torch.diag(torch.tensor([1.0, 1.0, -1.0], dtype=torch.float64)))
    out = special_procrustes(flipped.requires_grad_(True))  # det -1: the sign fix applies
    assert float(torch.det(out.detach())) == pytest.approx(1.0)


def test_no_goalgrasp_module_imports_roma():
    """goalgrasp's own maps replace roma everywhere (its import costs 1.3 s), so a module
    merged with ``import roma`` is caught here, not by a slower start."""
    import ast
    from pathlib import Path

    package = Path(__file__).resolve().parents[1] / "goalgrasp"
    offenders = []
    for path in package.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if any(n == "roma" or n.startswith("roma.") for n in names):
                offenders.append(f"{path.relative_to(package)}:{node.lineno}")
    assert not offenders, f"import roma in {offenders}; use goalgrasp.rotation_maps"


@pytest.mark.parametrize("angle", [0.0, 1e-5, 0.7, 3.0])
def test_left_jacobian_turns_a_small_change_of_the_rotation_vector_into_a_world_turn(angle):
    torch.manual_seed(0)
    axis = torch.nn.functional.normalize(torch.randn(3, dtype=torch.float64), dim=0)
    v = angle * axis
    dv = 1e-7 * torch.randn(3, dtype=torch.float64)
    turn = rotvec_to_rotmat(v + dv) @ rotvec_to_rotmat(v).T  # exp(J dv) to first order
    assert torch.allclose(rotmat_to_rotvec(turn), so3_left_jacobian(v) @ dv, atol=1e-12)
