"""The whole-body solve's posture terms: side lean beyond 2° and head roll beyond 4° cost, as the
naturalness figures measure them; crossed or touching feet cost."""

import math

import pytest
import torch

from goalgrasp.synth.wholebody import _crossing_penalty, _upright_penalty

IDS = torch.arange(5)  # left hip, right hip, neck base, left eye, right eye


def _joints(lean_deg: float = 0.0, roll_deg: float = 0.0) -> torch.Tensor:
    """(1, 5, 3) a person facing +x (left = +y): hips 0.2 m apart at 1 m, the neck 0.5 m above
    the hips' midpoint leaning ``lean_deg`` to the left, eyes 6 cm apart rolled ``roll_deg``."""
    lean, roll = math.radians(lean_deg), math.radians(roll_deg)
    neck = [0.0, 0.5 * math.sin(lean), 1.0 + 0.5 * math.cos(lean)]
    eye = [0.0, 0.03 * math.cos(roll), 0.03 * math.sin(roll)]
    return torch.tensor([[[0.0, 0.1, 1.0], [0.0, -0.1, 1.0], neck,
                          [0.1, eye[1], 1.6 + eye[2]], [0.1, -eye[1], 1.6 - eye[2]]]],
                        dtype=torch.float64)


def test_upright_penalty_is_free_near_upright_and_grows_with_lean_and_roll():
    assert float(_upright_penalty(_joints(1.5, 3.5), IDS)) == 0.0
    lean = float(_upright_penalty(_joints(10.0), IDS))
    assert lean == pytest.approx((math.sin(math.radians(10)) - math.sin(math.radians(2))) ** 2)
    assert float(_upright_penalty(_joints(-10.0), IDS)) == pytest.approx(lean)  # either side
    roll = float(_upright_penalty(_joints(0.0, 12.0), IDS))
    assert roll == pytest.approx((math.sin(math.radians(12)) - math.sin(math.radians(4))) ** 2)


def test_crossing_penalty_costs_feet_closer_than_12_cm_across_the_hips():
    joints = _joints()

    def soles(left_y: float, right_y: float) -> torch.Tensor:
        return torch.tensor([[[0.0, right_y, 0.0], [0.1, right_y, 0.0],
                              [0.0, left_y, 0.0], [0.1, left_y, 0.0]]], dtype=torch.float64)

    assert float(_crossing_penalty(joints, IDS, soles(0.1, -0.1), 2)) == 0.0
    assert float(_crossing_penalty(joints, IDS, soles(0.03, -0.03), 2)) == pytest.approx(0.06 ** 2)
    crossed = float(_crossing_penalty(joints, IDS, soles(-0.1, 0.1), 2))
    assert crossed == pytest.approx(0.32 ** 2)
