"""The grasp gate's opposition and hand-size checks: a thumb not opposing a finger and an object
wider than the hand are refused, each with its reason."""

import math

import numpy as np
import pytest
import torch
import trimesh

from goalgrasp.body.standing import standing_pose
from goalgrasp.objects import ObjectSurface
from goalgrasp.synth.gate import (
    HAND_LENGTH_M,
    HAND_SPAN_M,
    OPPOSITION_COS,
    REASONS,
    grasp_gate,
    hand_span,
    min_width,
)


def _frame(axis: np.ndarray) -> np.ndarray:
    """(3, 3) a rotation whose first column is the unit ``axis``."""
    a = axis / np.linalg.norm(axis)
    b = np.cross(a, [0.0, 0.0, 1.0] if abs(a[2]) < 0.9 else [1.0, 0.0, 0.0])
    b /= np.linalg.norm(b)
    return np.stack([a, b, np.cross(a, b)], axis=1)


def _box(centre, extents, axis=(1.0, 0.0, 0.0)) -> trimesh.Trimesh:
    transform = np.eye(4)
    transform[:3, :3], transform[:3, 3] = _frame(np.asarray(axis, float)), centre
    return trimesh.creation.box(extents=extents, transform=transform)


@pytest.fixture(scope="module")
def stood(anny_body):
    shape = anny_body.default_shape()
    rot, trans = standing_pose(anny_body, shape)
    with torch.no_grad():
        out = anny_body(rot, trans, shape)
    wrist = out.joints[0, anny_body.roles.index("wrist", "right")]
    tips = {}
    for finger in ("thumb", "index", "middle"):
        v = out.vertices[0, anny_body.regions.right_fingers[finger]]
        tips[finger] = v[(v - wrist).norm(dim=-1).argmax()].double().numpy()
    tips["hand"] = out.vertices[0, anny_body.regions.right_hand].mean(0).double().numpy()
    return rot, trans, shape, tips


def _gate(body, stood, mesh):
    rot, trans, shape, _ = stood
    surface = ObjectSurface(mesh.vertices, mesh.faces, n_samples=2048)
    far = torch.tensor([5.0, 5.0, -1.0])  # the support: a box under the floor, far away
    centre = torch.tensor(np.array(mesh.centroid), dtype=torch.float32)
    return grasp_gate(body, rot, trans, shape, surface, far, torch.full((3,), 0.1), centre)


def test_min_width_is_the_narrowest_caliper():
    box = _box((0.3, -0.2, 0.9), (0.19, 0.07, 0.27), axis=(1.0, 1.0, 0.4))  # turned and tilted
    assert min_width(box.vertices) == pytest.approx(0.07, abs=1e-4)       # a face's normal
    cylinder = trimesh.creation.cylinder(radius=0.033, height=0.12, sections=48)
    assert min_width(cylinder.vertices) == pytest.approx(0.066, abs=1e-3)
    tetra = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)  # edge-on: sampled
    assert min_width(tetra) == pytest.approx(1 / math.sqrt(3), abs=0.01)
    with pytest.raises(ValueError, match="points must be an"):
        min_width(np.zeros((3, 3)))


def test_hand_span_scales_with_the_hand(anny_body):
    shapes = anny_body.default_shape(2)
    shapes[1, 4] = 0.24  # a 1.55 m adult
    span = hand_span(anny_body, shapes)
    assert 0.10 <= float(span[0]) <= 0.13                  # the 1.83 m default adult
    assert float(span[1]) < float(span[0])
    rest = anny_body.rest(shapes[:1], vertex_ids=anny_body.regions.right_fingers["middle"])
    wrist = rest.joints[0, anny_body.roles.index("wrist", "right")]
    length = float((rest.vertices[0] - wrist).norm(dim=-1).max())
    assert float(span[0]) == pytest.approx(HAND_SPAN_M * length / HAND_LENGTH_M, rel=1e-5)


def test_thumb_not_opposing_is_refused(anny_body, stood):
    tips = stood[3]
    thumb, index, middle = tips["thumb"], tips["index"], tips["middle"]
    normal = np.cross(index - thumb, middle - thumb)
    normal /= np.linalg.norm(normal)
    centroid = (thumb + index + middle) / 3
    if normal @ (tips["hand"] - centroid) < 0:  # the board lies on the side away from the hand
        normal = -normal
    # A 2 cm board whose top face passes through the three tips: they rest on one face.
    board = _box(centroid - 0.01 * normal, (0.02, 0.3, 0.3), axis=normal)
    result = _gate(anny_body, stood, board)
    assert result.metrics["opposition_cos"][0] > 0.9
    assert "thumb not opposing" in result.reasons[0] and not result.passed[0]
    assert "object wider than the hand" not in result.reasons[0]
    # A 1 cm bar between the thumb and index tips: they press on opposite faces.
    axis = index - thumb
    bar = _box((thumb + index) / 2, (np.linalg.norm(axis), 0.01, 0.01), axis=axis)
    result = _gate(anny_body, stood, bar)
    assert result.metrics["opposition_cos"][0] < OPPOSITION_COS
    assert "thumb not opposing" not in result.reasons[0]


def test_object_wider_than_the_hand_is_refused(anny_body, stood):
    tips = stood[3]
    crate = _box(tips["index"] + np.array([0.0, -0.12, 0.0]), (0.2, 0.2, 0.2))
    result = _gate(anny_body, stood, crate)
    assert result.metrics["object_width_m"][0] == pytest.approx(0.2, abs=1e-4)
    assert result.metrics["hand_span_m"][0] < 0.2
    assert "object wider than the hand" in result.reasons[0] and not result.passed[0]


def test_reasons_are_listed(anny_body, stood):
    result = _gate(anny_body, stood, _box(stood[3]["index"], (0.2, 0.2, 0.2)))
    assert result.reasons[0] and all(r in REASONS for r in result.reasons[0])
    assert result.reasons[0] == sorted(result.reasons[0], key=REASONS.index)  # in check order


def _bend(body, rot, trans, shape, turns: dict[int, float]) -> torch.Tensor:
    """``rot`` with each joint ``j`` of ``turns`` turned by ``turns[j]`` degrees about the
    world's +x axis, the facing direction of a standing pose at heading 0 (a sideways bend;
    positive: its children swing to the body's left, +y)."""
    import roma

    with torch.no_grad():
        glob = body(rot, trans, shape).global_rotations
    out = rot.clone()
    for j, degrees in turns.items():
        turn = roma.rotvec_to_rotmat(torch.tensor([math.radians(degrees), 0.0, 0.0]))
        parent = glob[:, int(body.parents[j])]
        out[:, j] = parent.transpose(-1, -2) @ turn.to(rot.dtype) @ parent @ rot[:, j]
    return out


def test_posture_checks_refuse_side_lean_head_roll_and_wide_feet(anny_body, stood):
    """The A-pose legs (ankles 0.39 m apart) are too wide; relaxed legs are not; a spine bent
    sideways, a head rolled sideways and crossed legs are refused with their reasons."""
    shape = stood[2]
    mesh = _box(stood[3]["index"] + np.array([0.0, -0.3, 0.0]), (0.05, 0.05, 0.05))
    surface = ObjectSurface(mesh.vertices, mesh.faces, n_samples=512)
    far, size = torch.tensor([5.0, 5.0, -1.0]), torch.full((3,), 0.1)
    centre = torch.tensor(np.array(mesh.centroid), dtype=torch.float32)

    def gate(rot, trans):
        return grasp_gate(anny_body, rot, trans, shape, surface, far, size, centre)

    apose = gate(*standing_pose(anny_body, shape))
    assert apose.metrics["stance_width_m"][0] > 0.35 and "feet too wide" in apose.reasons[0]
    rot, trans = standing_pose(anny_body, shape, legs="relaxed")
    relaxed = gate(rot, trans)
    assert relaxed.metrics["stance_width_m"][0] < 0.3
    assert relaxed.metrics["trunk_lateral_lean_deg"][0] < 2.0
    assert relaxed.metrics["head_roll_deg"][0] < 2.0
    assert not {"feet too wide", "trunk leans sideways", "head tilted sideways"} & set(
        relaxed.reasons[0])
    roles = anny_body.roles
    spine = roles.ids("spine").tolist()
    bent = gate(_bend(anny_body, rot, trans, shape, {j: 25.0 / len(spine) for j in spine}),
                trans)
    assert bent.metrics["trunk_lateral_lean_deg"][0] > 12.0
    assert "trunk leans sideways" in bent.reasons[0]
    rolled = gate(_bend(anny_body, rot, trans, shape, {roles.index("head"): 20.0}), trans)
    assert rolled.metrics["head_roll_deg"][0] > 12.0
    assert "head tilted sideways" in rolled.reasons[0]
    assert "trunk leans sideways" not in rolled.reasons[0]
    crossed = gate(_bend(anny_body, rot, trans, shape, {roles.index("hip", "left"): -16.0,
                                                        roles.index("hip", "right"): 16.0}),
                   trans)
    assert "legs crossed" in crossed.reasons[0]
    assert "legs crossed" not in relaxed.reasons[0]
