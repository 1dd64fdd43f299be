"""Tests for goalgrasp.evaluate.metrics on constructed cases with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
import roma
import torch

from goalgrasp.evaluate import (
    GroundContact,
    contact_mask,
    diversity,
    finger_contacts,
    foot_sliding,
    foot_sliding_flags,
    grasp_holds,
    ground_contact,
    hand_penetration,
    head_orientation_error,
    max_vertex_speed,
    resample_to_30fps,
    rotation_error,
    translation_error,
    v2v_error,
)


class Sphere:
    """Analytic sphere surface (torch), negative inside."""

    def __init__(self, center: tuple[float, float, float], radius: float) -> None:
        self.center = torch.tensor(center)
        self.radius = radius

    def signed_distance(self, points: torch.Tensor) -> torch.Tensor:
        return (points - self.center.to(points.dtype)).norm(dim=-1) - self.radius


class Box:
    """Axis-aligned box surface centred at the origin, negative inside (numpy out on purpose)."""

    def __init__(self, half: float) -> None:
        self.half = half

    def signed_distance(self, points: torch.Tensor) -> np.ndarray:
        q = points.abs() - self.half
        outside = q.clamp_min(0.0).norm(dim=-1)
        inside = q.max(dim=-1).values.clamp_max(0.0)
        return (outside + inside).numpy()


def _sliding_motion(fps: float) -> np.ndarray:
    """Body of 3 vertices; the lowest (id 0) slides 2 cm per 30-fps frame for 10 of 20 frames."""
    t30 = np.arange(21)
    x30 = np.minimum(t30, 10) * 0.02  # moves during transitions 0..9, still after
    t = np.arange(int(20 * fps / 30) + 1) * 30.0 / fps
    x = np.interp(t, t30, x30)
    v = np.zeros((len(t), 3, 3))
    v[:, :, 0] = x[:, None]
    v[:, 1, 2] = 0.5
    v[:, 2, 2] = 1.2
    return v


# --- foot sliding -----------------------------------------------------------------------------
def test_foot_sliding_half_the_frames() -> None:
    assert foot_sliding(_sliding_motion(30.0)) == pytest.approx(50.0)
    flags = foot_sliding_flags(_sliding_motion(30.0))
    assert flags.shape == (20,) and flags[:10].all() and not flags[10:].any()


def test_foot_sliding_standing_still_and_torch_input() -> None:
    still = torch.zeros(15, 4, 3)
    still[:, 1:, 2] = 1.0
    assert foot_sliding(still) == 0.0
    assert foot_sliding(torch.as_tensor(_sliding_motion(30.0)).float()) == pytest.approx(50.0)


@pytest.mark.parametrize("fps", [60.0, 120.0, 45.0])
def test_foot_sliding_same_at_other_frame_rates(fps: float) -> None:
    assert foot_sliding(_sliding_motion(fps), fps=fps) == pytest.approx(50.0)
    assert resample_to_30fps(_sliding_motion(fps), fps).shape == (21, 3, 3)


def test_foot_sliding_follows_the_lowest_vertex_of_frame_t() -> None:
    # vertex 0 is lowest and still; vertex 1 (higher) jumps: no sliding
    v = np.zeros((3, 2, 3))
    v[:, 1, 2] = 0.3
    v[1:, 1, 0] = 1.0
    assert foot_sliding(v) == 0.0


def test_foot_sliding_bad_inputs() -> None:
    with pytest.raises(ValueError, match=r"vertices must have shape \(T, V, 3\), got \(4, 3\)"):
        foot_sliding(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="at least 2 frames"):
        foot_sliding(np.zeros((1, 3, 3)))
    with pytest.raises(ValueError, match="fps must be > 0"):
        foot_sliding(np.zeros((4, 3, 3)), fps=0.0)
    with pytest.raises(TypeError, match="torch.Tensor or numpy.ndarray, got list"):
        foot_sliding([[[0.0, 0.0, 0.0]]])


# --- ground, speed ----------------------------------------------------------------------------
def test_ground_contact() -> None:
    heights = np.array([0.0, -0.02, 0.05, 0.005])
    v = np.zeros((4, 2, 3))
    v[:, 0, 2] = heights
    v[:, 1, 2] = 1.0
    out = ground_contact(v)
    assert isinstance(out, GroundContact)
    np.testing.assert_allclose(out.heights, heights)
    assert out.penetration_share == pytest.approx(0.25)
    assert out.floating_share == pytest.approx(0.25)
    assert out.min_height == pytest.approx(-0.02)
    standing = torch.tensor([True, True, False, True])
    assert ground_contact(v, standing).floating_share == 0.0
    assert ground_contact(v, np.zeros(4, dtype=bool)).floating_share == 0.0
    with pytest.raises(ValueError, match=r"standing must have shape \(4\)"):
        ground_contact(v, np.ones(3, dtype=bool))


def test_max_vertex_speed() -> None:
    v = np.zeros((3, 2, 3))
    v[2, 1, 1] = 0.1  # 10 cm in one frame at 30 fps
    assert max_vertex_speed(v) == pytest.approx(3.0)
    assert max_vertex_speed(v, fps=60.0) == pytest.approx(6.0)
    with pytest.raises(ValueError, match="T >= 2"):
        max_vertex_speed(np.zeros((1, 2, 3)))


# --- hand and object --------------------------------------------------------------------------
def test_hand_penetration_sphere_and_box() -> None:
    sphere = Sphere((0.0, 0.0, 1.0), 0.05)
    hand = torch.tensor([[0.0, 0.0, 1.047], [0.0, 0.0, 1.06], [0.0, 0.0, 1.2], [0.1, 0.0, 1.0]])
    out = hand_penetration(hand, sphere)
    assert out.depth_mm == pytest.approx(3.0, abs=1e-4)
    assert out.inside_share == pytest.approx(0.25)
    assert hand_penetration(hand[1:], sphere).depth_mm == 0.0
    box = Box(0.1)
    pts = np.array([[[0.0, 0.0, 0.09], [0.0, 0.0, 0.5]], [[0.2, 0.0, 0.0], [0.0, 0.08, 0.0]]])
    out = hand_penetration(pts, box)
    assert out.depth_mm == pytest.approx(20.0)
    assert out.inside_share == pytest.approx(0.5)
    msg = r"vertices must have shape \(\.\.\., K, 3\), got \(4, 2\)"
    with pytest.raises(ValueError, match=msg):
        hand_penetration(np.zeros((4, 2)), box)


def _hand(inside_fingers: set[str]) -> tuple[np.ndarray, dict[str, torch.Tensor]]:
    """10 body vertices: 0-1 body, then 2 per finger; touching fingers sit on a unit sphere."""
    fingers = {f: torch.tensor([2 + 2 * i, 3 + 2 * i])
               for i, f in enumerate(("thumb", "index", "middle", "ring", "pinky"))}
    v = np.full((12, 3), 5.0)
    for f, ids in fingers.items():
        if f in inside_fingers:
            v[int(ids[1])] = (0.0, 0.0, 1.003)  # 3 mm outside: in contact
    return v, fingers


def test_contact_mask_and_grasp_holds() -> None:
    sphere = Sphere((0.0, 0.0, 0.0), 1.0)
    v, fingers = _hand({"thumb", "index", "middle"})
    mask = contact_mask(v, sphere)
    assert mask.shape == (12,) and mask.dtype == bool and mask.sum() == 3
    touched = finger_contacts(mask, fingers)
    assert touched == {"thumb": True, "index": True, "middle": True, "ring": False,
                       "pinky": False}
    assert grasp_holds(touched) is True
    assert contact_mask(v, sphere, threshold=0.002).sum() == 0
    for fs in ({"index", "middle", "ring"}, {"thumb", "pinky"}):
        v, _ = _hand(fs)
        assert grasp_holds(finger_contacts(contact_mask(v, sphere), fingers)) is False


def test_finger_contacts_batched_and_subset() -> None:
    sphere = Sphere((0.0, 0.0, 0.0), 1.0)
    a, fingers = _hand({"thumb", "ring", "pinky"})
    b, _ = _hand({"thumb", "ring"})
    batch = torch.as_tensor(np.stack([a, b]))
    touched = finger_contacts(contact_mask(batch, sphere), fingers)
    np.testing.assert_array_equal(touched["pinky"], [True, False])
    np.testing.assert_array_equal(grasp_holds(touched), [True, False])
    # hand vertices only (ids 2..11), with their body ids
    ids = torch.arange(2, 12)
    sub = finger_contacts(contact_mask(batch[:, 2:], sphere), fingers, vertex_ids=ids)
    np.testing.assert_array_equal(grasp_holds(sub), [True, False])
    with pytest.raises(ValueError, match="pass vertex_ids"):
        finger_contacts(contact_mask(batch[:, 2:], sphere), fingers)
    with pytest.raises(ValueError, match="finger 'thumb' has no vertex among the 2"):
        finger_contacts(np.ones(2, dtype=bool), fingers, vertex_ids=[10, 11])
    with pytest.raises(ValueError, match=r"right_fingers lacks \['pinky'\]"):
        finger_contacts(np.ones(12, dtype=bool), {k: fingers[k] for k in list(fingers)[:4]})


# --- head -------------------------------------------------------------------------------------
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


# --- references and diversity -----------------------------------------------------------------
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
