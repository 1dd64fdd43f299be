"""The hand search's wraps hold the object between the thumb and the fingers: the thumb's
contact normal opposes a finger's (as the corpus gate measures it, on the exact surface)."""

import numpy as np
import pytest
import torch

from goalgrasp.objects import ObjectSurface, PosedSurfaces, SDFGrid, builtin_object, place_object
from goalgrasp.synth.gate import OPPOSITION_COS
from goalgrasp.synth.grasp_search import GraspSearchConfig, search_hand_grasps
from goalgrasp.synth.hand import RightHand

APPROACH = np.array([1.0, 0.0, 0.0])
SUPPORT_C, SUPPORT_S = np.array([0.3, 0.0, 0.4]), np.array([0.6, 1.2, 0.8])
FAST = GraspSearchConfig(sites=8, rolls=3, keep=4)


@pytest.fixture(scope="module")
def hand(anny_body):
    torch.set_num_threads(1)
    return RightHand(anny_body, anny_body.default_shape())


def _thumb_cosines(hand: RightHand, vertices: torch.Tensor, surface: ObjectSurface) -> list:
    """Per touching finger (within 5 mm), the cosine between its contact normal and the
    thumb's, each at the finger's vertex nearest the object; [] when the thumb is off."""
    query = surface.nearest(vertices)
    fingers = hand.body.regions.right_fingers
    contact = {}
    for name, ids in fingers.items():
        cols = torch.nonzero(torch.isin(hand.vertex_ids, ids))[:, 0]
        best = cols[query.distances[cols].argmin()]
        if float(query.distances[best]) <= 0.005:
            contact[name] = query.normals[best]
    if "thumb" not in contact:
        return []
    return [float(contact["thumb"] @ n) for name, n in contact.items() if name != "thumb"]


def test_bottle_wraps_have_the_thumb_opposite_the_fingers(hand):
    # The former search laid the thumb along the bottle beside the index finger: its four
    # best wraps had cosines from 0.2 to 0.8, every one refused by the gate.
    placed = place_object(builtin_object("bottle"), (0.12, 0.0, 0.8), 0.0)
    sdf = PosedSurfaces(SDFGrid.from_object(placed.object), placed.pose)
    grasps = search_hand_grasps(hand, placed, sdf, APPROACH, SUPPORT_C, SUPPORT_S, config=FAST)
    wraps = [g for g in grasps if g.kind == "wrap"]
    assert len(wraps) >= 2, [g.kind for g in grasps]
    surface = ObjectSurface.from_object(placed)
    for g in wraps:
        cosines = _thumb_cosines(hand, g.hand_vertices, surface)
        assert cosines and min(cosines) <= OPPOSITION_COS, cosines
