"""goalgrasp.metrics.head and goalgrasp.metrics.errors on cases with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
import roma
import torch

from goalgrasp.metrics import (
    diversity,
    head_orientation_error,
    rotation_error,
    translation_error,
    v2v_error,
)


def test_head_orientation_error_30_degrees() -> None:
    head = np.array([[0.0, 0.1, 1.6], [0.0, -0.1, 1.6]])  # looks along -y from (0, 0, 1.6)
    a = math.radians(30.0)
    target = np.array([math.sin(a), -math.cos(a), 0.0]) * 0.7 + [0.0, 0.0, 1.6]
    assert head_orientation_error(head, target) == pytest.approx(30.0)
    body = np.concatenate([np.zeros((3, 3)), head])
    assert head_orientation_error(torch.as_tensor(body), target,
                                  head_pair=torch.tensor([3, 4])) == pytest.approx(30.0)
    batch = np.stack([head, head])
    out = head_orientation_error(batch, np.array([target, [0.0, 1.0, 1.6]]))
    np.testing.assert_allclose(out, [30.0, 180.0])
    msg = r"vertices must have shape \(\.\.\., 2, 3\), got \(3, 3\)"
    with pytest.raises(ValueError, match=msg):
        head_orientation_error(np.zeros((3, 3)), target)


def test_v2v_translation_rotation_errors() -> None:
    g = torch.Generator().manual_seed(0)
    pred = torch.randn(2, 7, 10, 3, generator=g)
    shift = torch.tensor([0.006, 0.0, 0.008])  # 1 cm
    assert v2v_error(pred + shift, pred) == pytest.approx(1.0, abs=1e-4)
    assert v2v_error(pred.numpy(), pred.numpy()) == 0.0
    moved = pred.clone()
    moved[..., 3, :] += torch.tensor([0.0, 0.05, 0.0])
    assert v2v_error(moved, pred, ids=[3]) == pytest.approx(5.0, abs=1e-4)
    assert v2v_error(moved, pred, ids=torch.tensor([0, 3])) == pytest.approx(2.5, abs=1e-4)
    assert translation_error(shift[None], torch.zeros(1, 3)) == pytest.approx(1.0)
    rots = roma.random_rotmat(6, dtype=torch.float64).reshape(2, 3, 3, 3)
    turn = roma.rotvec_to_rotmat(torch.tensor([0.0, 0.0, math.radians(10.0)],
                                              dtype=torch.float64))
    assert rotation_error(turn @ rots, rots) == pytest.approx(10.0)
    assert rotation_error(rots.numpy(), rots.numpy()) == pytest.approx(0.0, abs=1e-5)
    msg = r"ref must have shape \(2, 7, 10, 3\), got \(2, 7, 9, 3\)"
    with pytest.raises(ValueError, match=msg):
        v2v_error(pred, pred[:, :, :9])
    with pytest.raises(ValueError, match=r"pred must have shape \(\.\.\., 3, 3\), got \(4, 3\)"):
        rotation_error(torch.zeros(4, 3), torch.zeros(4, 3))


def test_diversity() -> None:
    s = np.random.default_rng(0).normal(size=(1, 20, 3))
    assert diversity(np.repeat(s, 4, axis=0)) == 0.0
    pair = np.concatenate([s, s + [0.0, 0.02, 0.0]])  # 2 cm apart
    assert diversity(pair) == pytest.approx(2.0)
    three = np.concatenate([s, s + [0.01, 0, 0], s + [0.03, 0, 0]])  # pairs 1, 3, 2 cm
    assert diversity(torch.as_tensor(three)) == pytest.approx(2.0)
    with pytest.raises(ValueError, match="N >= 2"):
        diversity(s)
    with pytest.raises(ValueError, match=r"samples must have shape \(N, V, 3\)"):
        diversity(np.zeros((2, 3)))
