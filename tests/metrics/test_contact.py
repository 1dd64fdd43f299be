"""goalgrasp.metrics.contact on analytic surfaces: penetration, contact masks, fingers, holds."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from goalgrasp.metrics import contact_mask, finger_contacts, grasp_holds, hand_penetration
from tests.metrics.surfaces import Box, Sphere


def test_hand_penetration_sphere_and_box() -> None:
    sphere = Sphere((0.0, 0.0, 1.0), 0.05)
    hand = torch.tensor([[0.0, 0.0, 1.047], [0.0, 0.0, 1.06], [0.0, 0.0, 1.2], [0.1, 0.0, 1.0]])
    out = hand_penetration(hand, sphere)
    assert out.depth_mm == pytest.approx(3.0, abs=1e-4)
    assert out.inside_share == pytest.approx(0.25) and out.gap_mm == 0.0
    short = hand_penetration(hand[1:], sphere)  # the nearest vertex 1 cm off the sphere
    assert short.depth_mm == 0.0 and short.gap_mm == pytest.approx(10.0, abs=1e-4)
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


def _box_surface(size: float = 0.06):
    import trimesh

    from goalgrasp.objects import ObjectSurface
    mesh = trimesh.creation.box(extents=(size, size, size))
    return ObjectSurface(np.asarray(mesh.vertices), np.asarray(mesh.faces))


def test_firm_hold_needs_opposite_faces_enough_contacts_and_shallow_depth() -> None:
    from goalgrasp.metrics import firm_hold
    surface = _box_surface()  # faces at x, y, z = +-0.03 m
    yz = np.stack(np.meshgrid(np.linspace(-0.01, 0.01, 3), np.linspace(-0.01, 0.01, 3)),
                  -1).reshape(-1, 2)  # 9 points on a face
    left = np.column_stack([np.full(9, -0.032), yz])
    right = np.column_stack([np.full(9, 0.032), yz])
    pinch = firm_hold(np.concatenate([left, right]), surface)
    assert pinch.holds and pinch.contacts == 18 and pinch.spread_deg == pytest.approx(180.0)
    # One face only (a hand resting on a side): enough contacts, no opposition.
    one_face = firm_hold(np.concatenate([right, right + [0.002, 0.0, 0.0]]), surface)
    assert not one_face.holds and one_face.contacts == 18 and one_face.spread_deg < 1.0
    # An edge: two faces at 90 degrees is not a grip.
    top = np.column_stack([yz[:, 0], yz[:, 1], np.full(9, 0.032)])
    edge = firm_hold(np.concatenate([right, top]), surface)
    assert not edge.holds and edge.spread_deg == pytest.approx(90.0, abs=1.0)
    # Too few touching vertices, or the hand 15 mm inside.
    assert not firm_hold(np.concatenate([left[:4], right[:4]]), surface).holds
    deep = firm_hold(np.concatenate([left, right, [[0.0, 0.0, 0.015]]]), surface)
    assert not deep.holds and deep.depth_mm == pytest.approx(15.0, abs=0.1)
    with pytest.raises(ValueError, match=r"\(K, 3\)"):
        firm_hold(np.zeros((0, 3)), surface)
