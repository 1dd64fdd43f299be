"""The support term: body vertices pushed into a support come out of it in the refinements."""

import torch

from goalgrasp.body import standing_pose
from goalgrasp.features import head_direction
from goalgrasp.objects import ObjectSurface, builtin_object, place_object
from goalgrasp.objects.support import box_support, support_depth
from goalgrasp.refine.foot_contact import FootPlantConfig, plant_feet
from goalgrasp.refine.gnet_refine import GNetRefineConfig, refine_grasps
from tests.conftest import standing_frames


def _hand_in_a_box(body):
    """The standing body and a box whose top is 3 cm above the right hand's lowest vertex."""
    torch.set_num_threads(1)
    shape = body.default_shape()
    rot, trans = standing_pose(body, shape, torch.zeros(1, 2), torch.zeros(1))
    with torch.no_grad():
        v = body(rot, trans, shape).vertices[0]
    hand = v[body.regions.right_hand]
    low = hand[hand[:, 2].argmin()]
    top = float(low[2]) + 0.03
    box = box_support((float(low[0]), float(low[1]), top / 2), (0.3, 0.3, top))
    return shape, rot, trans, box


def test_the_gnet_refinement_lifts_a_hand_out_of_the_support(anny_body):
    body = anny_body
    shape, rot, trans, box = _hand_in_a_box(body)
    sphere = place_object(builtin_object("sphere"), (0.0, 0.6, 1.0))
    surface = ObjectSurface.from_object(sphere)
    n_hand = len(body.regions.right_hand_sample)
    with torch.no_grad():
        out = body(rot, trans, shape, vertex_ids=torch.cat([body.regions.right_hand_sample,
                                                            body.regions.head_pair]))
        offsets = surface.nearest(out.vertices[:, :n_hand]).points - out.vertices[:, :n_hand]
        head = head_direction(out.vertices[:, n_hand:], torch.tensor([0, 1]))
    depths = {}
    for weight in (0.0, 20.0):
        cfg = GNetRefineConfig(solver="adam", iterations=60, support=weight)
        res = refine_grasps(body, rot, trans, shape, offsets, head, surface, config=cfg,
                            support=box.signed_distance)
        with torch.no_grad():
            verts = body(res.rotations, res.translation, shape).vertices
        depths[weight] = float(support_depth(box, verts)[0])
    assert depths[0.0] > 0.02                     # without the term the hand stays in
    assert depths[20.0] < 0.01 < depths[0.0]      # with it, under a centimetre


def test_foot_planting_keeps_a_leg_out_of_the_support(anny_body):
    body = anny_body
    frames = 16
    shape, rot, trans = standing_frames(body, frames)
    trans[:, 0] += torch.linspace(0.0, 0.04, frames)  # gliding feet: planting runs
    with torch.no_grad():
        v = body(rot[:1], trans[:1], shape).vertices[0]
    foot_y = float(v[body.regions.left_foot, 1].mean())
    shin = v[((v[:, 2] > 0.2) & (v[:, 2] < 0.35) & ((v[:, 1] - foot_y).abs() < 0.06))]
    front = float(shin[:, 0].max())
    # A box 2 cm into the front of the left shin, 20-35 cm high.
    box = box_support((front - 0.02 + 0.15, foot_y, 0.275), (0.3, 0.12, 0.15))
    depths = {}
    for weight in (0.0, 20.0):
        planted, _ = plant_feet(body, rot, trans, shape, config=FootPlantConfig(
            iterations=60, support=weight), support=box.signed_distance)
        with torch.no_grad():
            verts = body(planted, trans, shape).vertices
        depths[weight] = float(support_depth(box, verts)[1:].max())
    assert depths[20.0] < depths[0.0]


def test_foot_planting_stands_a_foot_beside_the_table_not_under_it(anny_body):
    body = anny_body
    frames = 16
    shape, rot, trans = standing_frames(body, frames)
    # The body glides up (1.25 m/s, too fast for a contact), then stands for 10 frames.
    trans[:, 0] += torch.tensor(torch.linspace(-0.25, 0.0, 6).tolist() + [0.0] * (frames - 6))
    with torch.no_grad():
        v = body(rot[-1:], trans[-1:], shape).vertices[0]
    toes = float(v[body.regions.right_foot, 0].max())
    # A table whose front is 3 cm behind the right foot's toes: the foot ends under it.
    table = box_support((toes - 0.03 + 0.4, 0.0, 0.25), (0.8, 1.2, 0.5))  # under the hands
    assert float(support_depth(table, v[None])[0]) > 0.02
    planted, _ = plant_feet(body, rot, trans, shape, config=FootPlantConfig(iterations=60),
                            support=table.signed_distance)
    with torch.no_grad():
        verts = body(planted, trans, shape).vertices
    assert float(support_depth(table, verts)[6:].max()) < 0.01  # it stands beside the table


def test_first_entry_finds_the_frame_a_body_enters_the_support(anny_body):
    from goalgrasp.refine.support_term import first_entry

    body = anny_body
    shape = body.default_shape()
    frames = 10
    rot, trans = standing_pose(body, shape, torch.zeros(1, 2), torch.zeros(1))
    rot = rot.expand(frames, -1, -1, -1)[None].clone()
    trans = trans.expand(frames, -1)[None].clone()
    trans[0, :, 0] += torch.linspace(0.0, 0.45, frames)       # walks 5 cm a frame along +x
    with torch.no_grad():
        front = float(body(rot[0, :1], trans[0, :1], shape).vertices[0, :, 0].max())
    # A wall whose face is 0.22 m ahead: about 2.2 cm inside by frame 5 (4 mm at frame 4).
    wall = box_support((front + 0.22 + 0.5, 0.0, 1.0), (1.0, 2.0, 2.0))
    first = first_entry(body, shape, rot, trans, torch.tensor([frames]), wall.signed_distance)
    assert int(first[0]) in (4, 5)
    short = first_entry(body, shape, rot, trans, torch.tensor([4]), wall.signed_distance)
    assert int(short[0]) == frames                              # past its length: never


def test_the_readme_mug_grasp_keeps_the_hand_out_of_the_table(anny_body):
    """The first command's scene: GNet's raw hand is 9 cm above the table (out of the support
    candidates' reach) and its offsets pull it down to the mug; the hand-sample vertices are
    always in the support term, so the fingers stop on the table instead of 2 cm inside it."""
    from goalgrasp.objects.support import mesh_support
    from goalgrasp.pipeline import grasp

    torch.set_num_threads(1)
    motion = grasp("mug", (0.6, 0.0, 0.8))[0]
    table = mesh_support(motion.support_vertices, motion.support_faces)
    assert float(support_depth(table, motion.vertices).max()) < 0.01
