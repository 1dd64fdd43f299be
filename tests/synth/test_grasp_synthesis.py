"""Grasp synthesis: the hand closes onto simple objects, the whole-body solver meets its
constraints, the gate rejects what it must, and bad scenes are reported, not kept."""

import numpy as np
import pytest
import torch

from goalgrasp.objects import (
    ObjectSurface,
    PosedSurfaces,
    SDFGrid,
    builtin_object,
    make_object,
    place_object,
)
from goalgrasp.objects.sdf_grid import box_signed_distance
from goalgrasp.synth.gate import OPPOSITION_COS
from goalgrasp.synth.grasp_search import GraspSearchConfig, GraspSearchError, search_hand_grasps
from goalgrasp.synth.grasps import GraspSynthConfig, ObjectCache, synthesize_scene
from goalgrasp.synth.hand import RightHand
from goalgrasp.synth.scenes import Scene
from goalgrasp.synth.wholebody import WholeBodyConfig

APPROACH = np.array([1.0, 0.0, 0.0])
SUPPORT_C, SUPPORT_S = np.array([0.3, 0.0, 0.4]), np.array([0.6, 1.2, 0.8])
FAST = GraspSearchConfig(sites=8, rolls=3, keep=3)


@pytest.fixture(scope="module")
def hand(anny_body):
    torch.set_num_threads(1)
    return RightHand(anny_body, anny_body.default_shape())


def _placed(name, x=0.12):
    placed = place_object(builtin_object(name), (x, 0.0, 0.8), 0.0)
    return placed, PosedSurfaces(SDFGrid.from_object(placed.object), placed.pose)


@pytest.mark.parametrize("name", ["cylinder", "box"])
def test_hand_closes_onto_simple_objects(hand, name):
    placed, sdf = _placed(name)
    grasps = search_hand_grasps(hand, placed, sdf, APPROACH, SUPPORT_C, SUPPORT_S, config=FAST)
    assert grasps, f"no grasp found on the {name}"
    best = grasps[0]
    exact = ObjectSurface.from_object(placed).signed_distance(best.hand_vertices)
    assert float(-exact.min()) < 0.003                       # at most 3 mm inside
    assert "thumb" in best.fingers_in_contact and len(best.fingers_in_contact) >= 3
    near = exact < 0.005
    for finger in ("thumb",):
        ids = torch.isin(hand.vertex_ids, hand.body.regions.right_fingers[finger])
        assert bool(near[ids].any())                          # the thumb really touches
    # The hand stays above the table top.
    assert float(box_signed_distance(best.hand_vertices, torch.tensor(SUPPORT_C).float(),
                                     torch.tensor(SUPPORT_S).float()).min()) > 0.0


def test_fingers_flex_towards_the_palm(hand):
    flex = torch.zeros(2, 5, 3)
    flex[1] = 0.5
    rot = hand.finger_rotations(flex, torch.zeros(2))
    v = hand.hand_vertices(rot, torch.zeros(2, 3))
    palm_normal = hand.frame[:, 1]
    for finger in ("index", "middle", "ring", "pinky"):
        tip = hand.tip_ids[finger]
        assert float((v[1, tip] - v[0, tip]).mean(0) @ palm_normal) > 0.01
    assert bool(hand.limits.within(rot).all())


def test_object_too_large_for_one_hand(hand):
    import trimesh

    big = trimesh.creation.box(extents=(0.4, 0.4, 0.4))
    big.apply_translation((0, 0, 0.2))
    obj = make_object(big.vertices, big.faces, name="crate")
    placed = place_object(obj, (0.25, 0.0, 0.8), 0.0)
    sdf = PosedSurfaces(SDFGrid.from_object(obj), placed.pose)
    with pytest.raises(GraspSearchError, match="too large to grasp with one hand"):
        search_hand_grasps(hand, placed, sdf, APPROACH, SUPPORT_C, SUPPORT_S, config=FAST)


def test_object_under_the_floor_is_an_error():
    with pytest.raises(ValueError, match="under the floor"):
        place_object(builtin_object("mug"), (0.0, 0.0, -0.2), 0.0)


def _scene(name, position, support_c=SUPPORT_C, support_s=SUPPORT_S, shape=None):
    return Scene(object_source=f"builtin:{name}", object_name=name,
                 object_position=np.asarray(position, np.float32), object_yaw=0.0,
                 support_centre=np.asarray(support_c, np.float32),
                 support_size=np.asarray(support_s, np.float32),
                 approach_direction=APPROACH.astype(np.float32),
                 shape=np.asarray(shape, np.float32), seed=0, split="train", index=0)


def test_whole_body_solve_meets_the_gate_on_a_small_batch(anny_body):
    # Scene 10 of the seed-0 built-in stream: a bottle on a 0.9 m table; the fast search's two
    # wraps oppose the thumb and stand upright. (A hand-placed scene with the bottle 12 cm from
    # the table edge is refused: it is reached only by bending the trunk sideways.)
    from goalgrasp.objects.catalogue import builtin_pool
    from goalgrasp.synth.scenes import scene_stream

    scene = list(scene_stream(builtin_pool(), 11, 0, anny_body))[10]
    assert scene.object_name == "bottle"
    cfg = GraspSynthConfig(search=FAST, wholebody=WholeBodyConfig(), per_scene=3)
    result = synthesize_scene(scene, anny_body, ObjectCache(), cfg)
    assert result.candidates >= 2
    assert len(result.sequences) >= 1, dict(result.rejected)
    for seq, figure in zip(result.sequences, result.metrics, strict=True):
        assert figure["holds"] and figure["hand_penetration_mm"] <= 3.0
        assert figure["sole_height_m"] <= 0.01 and figure["head_error_deg"] <= 15.0
        assert figure["hand_error_mm"] <= 5.0
        assert figure["opposition_cos"] <= OPPOSITION_COS
        assert figure["object_width_m"] <= figure["hand_span_m"]
        assert figure["trunk_lateral_lean_deg"] <= 12.0 and figure["head_roll_deg"] <= 12.0
        assert figure["stance_width_m"] <= 0.35
        seq.validate()
        assert seq.num_frames == 1 and seq.grasp_frame == 0
        # The saved pose reproduces the figures: soles on the ground.
        out = anny_body(torch.as_tensor(seq.rotations), torch.as_tensor(seq.translation),
                        torch.as_tensor(seq.shape)[None])
        assert abs(float(out.vertices[0, anny_body.regions.soles, 2].min())) < 0.01


def test_unreachable_object_is_rejected_not_kept(anny_body):
    # A bottle on a 2.3 m high shelf, 30 cm in from the edge: no one stands there and grasps it.
    scene = _scene("bottle", (0.3, 0.0, 2.3), support_c=(0.5, 0.0, 1.15),
                   support_s=(1.0, 1.2, 2.3), shape=anny_body.default_shape()[0].numpy())
    cfg = GraspSynthConfig(search=FAST, wholebody=WholeBodyConfig(iterations=150))
    result = synthesize_scene(scene, anny_body, ObjectCache(), cfg)
    assert result.sequences == []
    assert sum(result.rejected.values()) > 0
