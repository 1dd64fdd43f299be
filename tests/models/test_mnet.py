"""MNet: windows, model, training task and checkpoints, roll-out, refinement, generate(),
motion evaluation.

Test data: a handful of sequences written here (a standing body gliding towards an object
with its joints swaying, the object at its right hand in the last frame; not real walks),
tiny networks, a few steps.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import roma
import torch

from goalgrasp.body import standing_pose
from goalgrasp.data import Sequence, save_sequence
from goalgrasp.data.mnet_set import MNetWindowDataset, build_mnet_features, collate_windows
from goalgrasp.evaluate.motion_eval import evaluate_motions, evaluate_rollouts, motion_metrics
from goalgrasp.features import (
    MNetFeatureConfig,
    WindowInputs,
    goal_context,
    object_centre_local,
    region_positions,
)
from goalgrasp.goal_grasp import GoalGraspModel
from goalgrasp.models import load_checkpoint
from goalgrasp.models.gnet import GNet, GNetConfig
from goalgrasp.models.mnet import MNet, MNetConfig, MNetOutput
from goalgrasp.objects import BPSBasis, ObjectSurface, builtin_object, place_object
from goalgrasp.pipeline import generate, resolve_start
from goalgrasp.refine.foot_contact import leg_joint_ids
from goalgrasp.refine.gnet_refine import GNetRefineConfig
from goalgrasp.refine.mnet_refine import MNetRefineConfig, refine_motions
from goalgrasp.rollout import MotionModel, RolloutConfig, rollout
from goalgrasp.train import save_checkpoint
from goalgrasp.train.mnet import MNetLossConfig, MNetTask, build_mnet, main, output_statistics
from tests.conftest import arm_lift_motion, assert_close

FEATS = MNetFeatureConfig(bps_points=64)
TINY = MNetConfig(width=32, blocks=1, frame_width=16, dropout=0.0)


pytestmark = pytest.mark.usefixtures("one_thread")


def make_motion(body, seed: int, frames: int = 24, yaw: float = 0.0,
                shift: tuple[float, float] = (0.0, 0.0)) -> tuple[Sequence, object]:
    """A body gliding 0.5 m forward while its joints sway; a sphere at its right hand in the
    last frame. ``yaw`` and ``shift`` turn and move the whole scene about the world origin."""
    gen = torch.Generator().manual_seed(seed)
    shape = body.default_shape() + 0.1 * (torch.rand(1, 6, generator=gen) - 0.5)
    heading = float(torch.rand(1, generator=gen)) * 2 * math.pi
    rot, trans = standing_pose(body, shape, torch.zeros(1, 2), torch.tensor([heading]))
    rot, trans = rot.repeat(frames, 1, 1, 1), trans.repeat(frames, 1)
    axes = torch.randn(body.num_joints - 1, 3, generator=gen)
    phase = torch.rand(body.num_joints - 1, 1, generator=gen) * 6.0
    t = torch.arange(frames, dtype=torch.float32)
    for i in range(frames):
        sway = roma.rotvec_to_rotmat(0.05 * torch.sin(0.3 * t[i] + phase) * axes)
        rot[i, 1:] = rot[i, 1:] @ sway
    forward = torch.tensor([math.cos(heading), math.sin(heading), 0.0])
    trans = trans + (t / frames * 0.5)[:, None] * forward
    turn = roma.rotvec_to_rotmat(torch.tensor([0.0, 0.0, yaw]))
    rot[:, 0] = turn @ rot[:, 0]
    trans = trans @ turn.T + torch.tensor([shift[0], shift[1], 0.0])
    hand = body(rot[-1:], trans[-1:], shape, body.regions.right_hand_sample).vertices[0]
    obj = builtin_object("sphere")
    radius = float(obj.extents[2]) / 2
    centre = hand.mean(0) + radius * torch.cat([forward[:2] @ turn[:2, :2].T, torch.zeros(1)])
    placed = place_object(obj, [float(centre[0]), float(centre[1]),
                                max(0.0, float(centre[2]) - radius)], 0.3 + yaw)
    split = "validation" if seed % 4 == 3 else "train"
    seq = Sequence(fps=30, body_model="anny", shape=shape[0], rotations=rot, translation=trans,
                   object_source=obj.source, object_name=obj.name,
                   object_pose=np.repeat(placed.pose[None], frames, 0), grasp_frame=frames - 1,
                   split=split)
    return seq, obj


@pytest.fixture(scope="module")
def data(tmp_path_factory, anny_body):
    root = tmp_path_factory.mktemp("mnet")
    for i in range(8):
        seq, _ = make_motion(anny_body, i)
        (root / "motions" / seq.split).mkdir(parents=True, exist_ok=True)
        save_sequence(root / "motions" / seq.split / f"m{i:02d}.npz", seq)
    build_mnet_features(root / "motions", root / "features", anny_body, FEATS, progress=False)
    return root


@pytest.fixture(scope="module")
def train_set(data, anny_body):
    return MNetWindowDataset(data / "features", "train", FEATS, anny_body)


def tiny_net(body, **kw) -> MNet:
    torch.manual_seed(0)
    return build_mnet(body, FEATS.bps_points, MNetConfig(**{**TINY.to_dict(), **kw}), FEATS)


def still_model(body) -> MotionModel:
    """An MNet that predicts no change at all (its output is the mean: identity, zeros)."""
    net = tiny_net(body)
    with torch.no_grad():
        net.head.weight.zero_()
        net.head.bias.zero_()
    return MotionModel(net, body, BPSBasis.create(FEATS.bps_points), FEATS)


# --- model ------------------------------------------------------------------------------------
def test_default_mnet_fits_the_weights_budget_and_frames_are_configurable():
    net = MNet()
    assert net.num_parameters() * 4 <= 30e6
    for frames in (1, 5, 10):
        small = MNet(MNetConfig(width=16, frame_width=8, future_frames=frames, n_bps=8)).eval()
        inputs = {k: torch.zeros(2, *s) for k, s in small.config.input_shapes().items()}
        out = small(WindowInputs.from_dict(inputs))
        assert out.rotations.shape == (2, frames, 76, 3, 3)
        assert out.vertex_offsets.shape == (2, frames, 400, 3)
        assert out.hand_offsets.shape == (2, frames, 99, 3)
    with pytest.raises(ValueError, match="goal_bps must have shape"):
        small(WindowInputs.from_dict({**inputs, "goal_bps": torch.zeros(2, 7, 3)}))
    with pytest.raises(TypeError, match="must be a WindowInputs"):
        small(inputs)
    with pytest.raises(ValueError, match=r"window inputs lack \['goal_bps'\]"):
        WindowInputs.from_dict({k: v for k, v in inputs.items() if k != "goal_bps"})
    goal_free = WindowInputs.from_dict({k: v for k, v in inputs.items() if k != "goal_root"})
    with pytest.raises(ValueError, match=r"MNet inputs lack \['goal_root'\]"):
        small(goal_free)


# --- windows ----------------------------------------------------------------------------------
def test_window_features_do_not_depend_on_where_the_motion_stands(tmp_path, anny_body):
    for name, yaw, shift in (("a", 0.0, (0.0, 0.0)), ("b", 2.1, (1.5, -0.7))):
        seq, _ = make_motion(anny_body, 1, yaw=yaw, shift=shift)
        (tmp_path / name / "m").mkdir(parents=True)
        save_sequence(tmp_path / name / "m" / "s.npz", seq)
        build_mnet_features(tmp_path / name / "m", tmp_path / name / "f", anny_body, FEATS,
                            progress=False)
    a = MNetWindowDataset(tmp_path / "a" / "f", "train", FEATS, anny_body)
    b = MNetWindowDataset(tmp_path / "b" / "f", "train", FEATS, anny_body)
    assert len(a) == len(b) == 23
    wa, wb = a.__getitems__(list(range(len(a)))), b.__getitems__(list(range(len(b))))
    for key in wa:
        assert_close(wb[key], wa[key], 2e-4, key)
    assert float(wa["past_translation"][:, -1, :2].abs().max()) < 1e-5  # origin under the root


def test_windows_pad_the_past_with_the_start_and_the_future_with_the_goal(train_set):
    first = train_set[0]
    assert_close(first["past_pose"], first["past_pose"][-1:].expand_as(first["past_pose"]),
                 1e-6, "past pose at frame 0")
    assert float(first["velocities"].abs().max()) == 0.0
    last = train_set[train_set.shard_sizes[0] - 1]  # current frame g - 1 of a sequence
    fut = last["target_vertices"]
    assert_close(fut[1:], fut[:1].expand_as(fut[1:]), 1e-6, "future after the goal")
    assert_close(last["target_hand_goal"][0], torch.zeros_like(last["target_hand_goal"][0]),
                 1e-5, "hand at the goal")


def test_composed_targets_reproduce_the_future_vertices(train_set, anny_body):
    """Ground-truth pose changes composed with the current pose and skinned give the target
    vertices: the frame conventions of the windows and of the task agree."""
    batch = train_set.__getitems__(list(range(0, 40, 5)))
    task = MNetTask(anny_body, MNetLossConfig(), torch.device("cpu"))

    def truth(inputs):
        assert isinstance(inputs, WindowInputs)
        b = batch
        return MNetOutput(rotations=b["target_rotations"], pose6d=None,
                          translation=b["target_translation"],
                          vertex_offsets=b["target_vertices"] - b["vertices"][:, None],
                          hand_offsets=b["target_hand_goal"] - b["hand_to_goal"][:, None])

    _, _, _, verts = task.predict(truth, batch)
    assert_close(verts, batch["target_vertices"], 2e-4, "skinned future vertices")


def test_tiny_model_loss_falls(train_set, anny_body):
    net = tiny_net(anny_body)
    net.init_output(*output_statistics(train_set, 10, 64))
    task = MNetTask(anny_body, MNetLossConfig(), torch.device("cpu"))
    batch = collate_windows(train_set.__getitems__(list(range(0, 64, 4))))
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    losses = []
    for _ in range(30):
        loss, terms = task.loss(net, batch, 0)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert set(terms) >= {"vertices", "feet", "hand_offsets", "rotations"}
    assert losses[-1] < 0.5 * losses[0]


# --- training, checkpoints --------------------------------------------------------------------
@pytest.fixture(scope="module")
def run(data):
    out = data / "run"
    code = main(["--data", str(data / "motions"), "--out", str(out), "--epochs", "2",
                 "--max-steps", "3", "--batch-size",
                 "16", "--width", "32", "--blocks", "1", "--frame-width", "16", "--dropout",
                 "0", "--threads", "1", "--quiet"])
    assert code == 0
    return out


def test_train_cli_writes_checkpoints_and_the_round_trip_is_exact(tmp_path, run, anny_body):
    assert (run / "checkpoints" / "best.pt").is_file() and (run / "history.json").is_file()
    model = MotionModel.load(run / "checkpoints" / "latest.pt", body=anny_body)
    windows = MNetWindowDataset(run / "features", "validation", model.features, anny_body)
    assert model.net.config.contacts and model.features.contacts  # new runs: contacts on
    assert model.start_legs == "relaxed"  # new runs learn the corpus's relaxed starts
    batch = windows.__getitems__([0, 3, 7])
    out1 = model.net(WindowInputs.from_dict(batch))
    ckpt = load_checkpoint(run / "checkpoints" / "latest.pt", kind="mnet")
    assert ckpt.extra["features"]["bps_points"] == 1024 and ckpt.epoch == 1
    assert ckpt.extra["noise"]["enabled"] and ckpt.extra["features"]["contacts"]
    save_checkpoint(tmp_path / "copy.pt", ckpt)
    out2 = MotionModel.load(tmp_path / "copy.pt", body=anny_body).net(WindowInputs.from_dict(batch))
    assert torch.equal(out1.translation, out2.translation)
    assert torch.equal(out1.vertex_offsets, out2.vertex_offsets)
    assert torch.equal(out1.contact_logits, out2.contact_logits)
    with pytest.raises(ValueError, match="holds a 'mnet' network, not 'gnet'"):
        GoalGraspModel.load(tmp_path / "copy.pt")
    with pytest.raises(FileNotFoundError, match="goalgrasp train mnet"):
        MotionModel.load(tmp_path / "missing.pt")


# --- roll-out ---------------------------------------------------------------------------------
def test_rollout_stops_on_reaching_and_at_the_cap(anny_body):
    model = still_model(anny_body)
    seq, obj = make_motion(anny_body, 5)
    g = seq.grasp_frame
    goal_r = torch.as_tensor(seq.rotations[g])[None].repeat(2, 1, 1, 1)
    goal_t = torch.as_tensor(seq.translation[g])[None].repeat(2, 1)
    shape = torch.as_tensor(seq.shape)[None].repeat(2, 1)
    pose = torch.as_tensor(seq.object_pose[g])
    centre = pose[:3, :3] @ torch.as_tensor(object_centre_local(obj)).float() + pose[:3, 3]
    goal = goal_context(anny_body, goal_r, goal_t, shape, centre.expand(2, 3), model.bps)
    # Motion 0 starts at its goal (and touches the sphere); motion 1 starts 2 m away.
    start_r = goal_r.clone()
    start_t = goal_t + torch.tensor([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    surface = ObjectSurface.from_object(obj)
    res = rollout(model, start_r, start_t, shape, goal, [surface, surface],
                  pose.expand(2, 4, 4), RolloutConfig(max_seconds=1.0))
    assert res.reached.tolist() == [True, False]
    assert res.lengths.tolist() == [2, 31] and res.steps.tolist() == [1, 3]
    assert res.rotations.shape[:2] == (2, 31)
    assert float(res.object_distance[0, 1]) <= 0.005 and float(res.goal_distance[0, 1]) < 0.02
    assert res.stop_reason == ["reached", "cap"]
    assert_close(res.translation[1], start_t[1].expand(31, 3), 1e-5, "a still body")
    # A body that comes no closer gives up after stall_seconds.
    res = rollout(model, start_r[1:], start_t[1:], shape[1:], goal.index(torch.tensor([1])),
                  [surface], pose[None], RolloutConfig(max_seconds=1.0, stall_seconds=0.5))
    assert res.stop_reason == ["gave_up"] and res.lengths.tolist() == [17]


# --- refinement -------------------------------------------------------------------------------
def test_refinement_ends_at_the_goal_on_a_straight_hand_path(anny_body):
    body = anny_body
    frames = 30
    # A curved hand path, back at the end; the goal's arm turned further.
    shape, motion_r, motion_t, goal_r, goal_t = arm_lift_motion(body, frames)
    cfg = MNetRefineConfig(radius=0.3, iterations=80)
    res = refine_motions(body, motion_r[None], motion_t[None], torch.tensor([frames]), shape,
                         goal_r, goal_t, cfg)
    n, t0 = int(res.lengths[0]), int(res.start[0])
    assert n == t0 + 1 + int(res.path_frames[0]) and 0 < t0 < frames - 1
    assert torch.equal(res.rotations[0, n - 1], goal_r[0])
    assert torch.equal(res.translation[0, n - 1], goal_t[0])
    assert torch.equal(res.rotations[0, : t0 + 1], motion_r[: t0 + 1])
    before, after = float(res.path_error_before[0]), float(res.path_error_after[0])
    assert after < 0.5 * before and after < 0.01, (before, after)
    # The hand moves along the line from where it was at t0 to its goal position.
    hand = body(res.rotations[0, t0:n], res.translation[0, t0:n], shape,
                body.regions.right_hand_sample).vertices.mean(1)
    line = hand[-1] - hand[0]
    off = hand - hand[0] - ((hand - hand[0]) @ line / line.dot(line))[:, None] * line
    assert float(off.norm(dim=-1).max()) < 0.015


def test_refinement_gives_a_far_root_the_frames_to_reach_the_goal(anny_body):
    """A hand near its goal but a root 0.3 m from the goal root: the path is stretched to the
    root's speed cap, so the root walks in instead of jumping in the last frame."""
    body = anny_body
    shape = body.default_shape()
    rot, trans = standing_pose(body, shape)
    frames = 10
    motion_r, motion_t = rot.repeat(frames, 1, 1, 1), trans.repeat(frames, 1)
    goal_r, goal_t = rot.clone(), trans + torch.tensor([0.3, 0.0, 0.0])
    fast_hand = dict(radius=0.5, min_speed=3.0, max_speed=3.0, iterations=5)  # 0.1 m/frame

    def refine(max_root_speed):
        cfg = MNetRefineConfig(max_root_speed=max_root_speed, **fast_hand)
        return refine_motions(body, motion_r[None], motion_t[None], torch.tensor([frames]),
                              shape, goal_r, goal_t, cfg)

    assert int(refine(100.0).path_frames[0]) == 3  # the hand path alone: 0.3 m / 0.1 m
    res = refine(1.0)
    assert int(res.path_frames[0]) == 9  # 0.3 m at 1 m/s, 30 fps
    n = int(res.lengths[0])
    steps = (res.translation[0, 1:n] - res.translation[0, : n - 1]).norm(dim=-1)
    # Without the stretch: 0.1 m per frame. The converged loss (either solver) ends at ~0.02.
    assert float(steps.max()) < 0.06 and float(steps[-1]) < 0.03, steps


# --- generate() and evaluation ----------------------------------------------------------------
@pytest.fixture(scope="module")
def generated(anny_body):
    torch.manual_seed(0)
    gnet = GoalGraspModel(GNet(GNetConfig(width=32, enc_blocks=1, dec_blocks=1, n_bps=64)),
                          anny_body, BPSBasis.create(64))
    mnet = still_model(anny_body)
    with torch.no_grad():  # a body that glides forward 2 cm per frame
        mnet.net.out_mean[:, 456] = 0.02 * torch.arange(1, 11)
    kwargs = dict(samples=2, seed=3, gnet=gnet, mnet=mnet, progress=False,
                  rollout_config=RolloutConfig(max_seconds=1.0),
                  refine_config=MNetRefineConfig(iterations=10),
                  gnet_refine_config=GNetRefineConfig(solver="adam", iterations=5))
    motions = generate("mug", (1.0, 0.5, 0.75), 0.4, **kwargs)
    return motions, gnet, kwargs


def test_generate_end_to_end(generated, anny_body):
    motions, gnet, kwargs = generated
    assert len(motions) == 2
    placed = place_object(builtin_object("mug"), (1.0, 0.5, 0.75), 0.4)
    start_r, start_t = resolve_start(anny_body, anny_body.default_shape(),
                                     np.asarray(placed.centre))
    from goalgrasp.objects.support import make_support

    table = make_support("table", placed, start_t[:2].numpy())  # generate()'s default support
    goals = gnet.sample(builtin_object("mug"), (1.0, 0.5, 0.75), 0.4, n=2, seed=3,
                        start_position=start_t[:2].numpy(),
                        refine_config=kwargs["gnet_refine_config"],
                        support=table.signed_distance)
    for i, m in enumerate(motions):
        m.validate()
        assert m.fps == 30.0 and m.grasp_frame == m.num_frames - 1 and m.num_frames > 2
        assert_close(torch.as_tensor(m.rotations[0]), start_r, 1e-6, "first frame = start")
        assert_close(torch.as_tensor(m.translation[0]), start_t, 1e-6, "start position")
        assert abs(float(np.linalg.norm(m.translation[0, :2] - placed.centre[:2])) - 1.0) < 1e-4
        # The last frame is the goal grasp; foot planting may move its legs only, the head
        # look-at its neck and head.
        upper = torch.ones(anny_body.num_joints, dtype=torch.bool)
        upper[leg_joint_ids(anny_body)] = False
        upper[anny_body.roles.ids("neck")] = upper[anny_body.roles.ids("head")] = False
        assert_close(torch.as_tensor(m.rotations[-1])[upper], goals.rotations[i][upper], 1e-5,
                     "goal grasp")
        assert m.meta["sample"] == i and m.meta["mnet_steps"] >= 1
    with pytest.raises(FileNotFoundError, match="train mnet"):
        generate("mug", (1.0, 0.5, 0.75), gnet=gnet, mnet=Path("/nonexistent/mnet.pt"))


def test_generate_starts_from_the_legs_the_mnet_learned(generated, anny_body):
    motions, gnet, kwargs = generated
    placed = place_object(builtin_object("mug"), (1.0, 0.5, 0.75), 0.4)
    centre = np.asarray(placed.centre)
    apose = resolve_start(anny_body, anny_body.default_shape(), centre)
    relaxed = resolve_start(anny_body, anny_body.default_shape(), centre, legs="relaxed")
    assert still_model(anny_body).start_legs == "apose"  # checkpoints that do not say
    assert_close(torch.as_tensor(motions[0].rotations[0]), apose[0], 1e-6, "A-pose start")
    mnet = still_model(anny_body)
    mnet.start_legs = "relaxed"
    kw = {**kwargs, "samples": 1, "mnet": mnet}
    first = generate("mug", (1.0, 0.5, 0.75), 0.4, **kw)[0]
    assert_close(torch.as_tensor(first.rotations[0]), relaxed[0], 1e-6, "relaxed start")
    assert (relaxed[0] - apose[0]).abs().max() > 0.05  # the two starts differ
    with pytest.raises(ValueError, match="start_legs must be 'relaxed' or 'apose'"):
        MotionModel(mnet.net, anny_body, mnet.bps, mnet.features, start_legs="wide")


def test_motion_metrics(generated, anny_body):
    motions, _, _ = generated
    metrics = motion_metrics(motions[0], anny_body)
    assert set(metrics) >= {"holds", "penetration_mm", "foot_sliding_pct", "ground_min_cm",
                            "head_error_last_s_deg", "max_vertex_speed_m_s", "n_steps",
                            "start_distance_m", "duration_s"}
    assert abs(metrics["start_distance_m"] - 1.0) < 0.05
    assert metrics["duration_s"] == pytest.approx((motions[0].num_frames - 1) / 30)
    summary = evaluate_motions(motions, anny_body)
    assert summary["motions"] == 2 and 0.0 <= summary["holds_pct"] <= 100.0


def test_evaluate_rollouts_measures_generated_and_corpus_motions(data, anny_body):
    result = evaluate_rollouts(still_model(anny_body), data / "motions", "validation",
                               rollout_config=RolloutConfig(max_seconds=0.5),
                               refine_config=MNetRefineConfig(iterations=5))
    gen, ref = result["generated"], result["corpus"]
    assert gen["motions"] == ref["motions"] == 2  # seeds 3 and 7 are validation
    assert ref["duration_s"] == pytest.approx(23 / 30)
    assert gen["reached_pct"] == 0.0 and gen["holds_pct"] == ref["holds_pct"]


def test_region_positions_cover_the_hand(anny_body):
    hand = region_positions(anny_body, anny_body.regions.right_hand_sample)
    assert torch.equal(anny_body.regions.body_sample[hand].sort().values,
                       anny_body.regions.right_hand_sample.sort().values)
