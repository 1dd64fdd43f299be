"""MNet's gait options (issue 15): foot-contact inputs and outputs, noise on the training
windows' past frames, and that checkpoints without them (the shipped weights) behave as before.

Test data: the gliding sequences of ``test_mnet.make_motion``, tiny networks, a few steps.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from goalgrasp.body import standing_pose
from goalgrasp.data import save_sequence
from goalgrasp.data.mnet_set import (
    MNetInputNoise,
    MNetWindowDataset,
    build_mnet_features,
    collate_windows,
    window_targets,
)
from goalgrasp.features import (
    GoalContext,
    body_frame,
    foot_contacts,
    foot_positions,
    goal_context,
    repeat_rest,
    window_inputs,
)
from goalgrasp.models import load_checkpoint
from goalgrasp.models.mnet import MNet, MNetConfig
from goalgrasp.objects import BPSBasis
from goalgrasp.rollout import DEFAULT_MNET_WEIGHTS, MotionModel, RolloutConfig, rollout
from goalgrasp.rotations import rot6d_to_rotmat
from goalgrasp.train.checkpoint import save_checkpoint
from goalgrasp.train.mnet import (
    MNET_COMMAND,
    MNetLossConfig,
    MNetTask,
    MNetTrainConfig,
    build_mnet,
    output_statistics,
)
from tests.conftest import SHARED_DATA, assert_close
from tests.models.test_mnet import FEATS, TINY, make_motion, tiny_net

CFEATS = dataclasses.replace(FEATS, contacts=True)
NOISE = MNetInputNoise(rotation=0.03, translation=0.01)

pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.fixture(scope="module")
def features(tmp_path_factory, anny_body):
    root = tmp_path_factory.mktemp("gait")
    for i in (0, 1, 2, 3):
        seq, _ = make_motion(anny_body, i)
        (root / "motions" / seq.split).mkdir(parents=True, exist_ok=True)
        save_sequence(root / "motions" / seq.split / f"m{i:02d}.npz", seq)
    build_mnet_features(root / "motions", root / "features", anny_body, FEATS, progress=False)
    return root / "features"


# --- the contact definition -------------------------------------------------------------------
def test_a_planted_foot_reads_one_and_a_swinging_one_zero(anny_body):
    """A scripted step: the right foot stands still, the left one swings 0.5 m forward in
    12 frames (up to 8 cm high); a foot sliding fast on the ground or held still 10 cm up is
    not in contact either."""
    body = anny_body
    shape = body.default_shape()
    rot, trans = standing_pose(body, shape, torch.zeros(1, 2), torch.tensor([0.0]))
    still = body(rot, trans, shape, body.regions.body_sample).vertices[0]
    left, right = foot_positions(body)
    frames = []
    for k in range(13):
        s = k / 12
        v = still.clone()
        v[left, 0] += 0.25 * (1 - math.cos(math.pi * s))
        v[left, 2] += 0.08 * math.sin(math.pi * s)
        frames.append(v)
    verts = torch.stack(frames)
    prev = torch.cat([verts[:1], verts[:-1]])
    c = foot_contacts(verts, prev, (left, right), 30.0)
    assert c.shape == (13, 2) and float(c.min()) >= 0.0 and float(c.max()) <= 1.0
    assert float(c[:, 1].min()) > 0.99  # the planted right foot
    assert float(c[3:10, 0].max()) < 0.01  # the left one mid-swing
    assert float(c[0, 0]) > 0.99  # before it leaves (speed 0)
    slide = still.clone()
    slide[left, 0] += 0.05  # 1.5 m/s along the ground
    lifted = still.clone()
    lifted[left, 2] += 0.10
    c2 = foot_contacts(torch.stack([slide, lifted]), torch.stack([still, lifted]),
                       (left, right), 30.0)
    assert float(c2[:, 0].max()) < 0.01 and float(c2[:, 1].min()) > 0.99
    with pytest.raises(ValueError, match="must be > 0"):
        foot_contacts(verts, prev, (left, right), 30.0, height=0.0)


def test_contacts_of_a_real_walk_match_its_planted_feet(anny_body):
    """CMU 02_01 retargeted onto Anny: the contacts (above 0.5) agree with the clip's own
    planted frames on at least 90 % of the frames, for each foot, and a foot is down in
    nearly every frame (walking has no flight)."""
    path = SHARED_DATA / "mocap" / "cmu_bvh" / "02_01.bvh"
    if not path.is_file():
        pytest.skip(f"shared data not found at {path} (lay ../shared beside the checkout)")
    from goalgrasp.data.mocap.skeleton import read_cmu_bvh
    from goalgrasp.synth.mocap_retarget import retarget_clip

    res = retarget_clip(read_cmu_bvh(path), anny_body)
    v = anny_body(res.rotations, res.translation, res.shape[None],
                  anny_body.regions.body_sample).vertices
    c = foot_contacts(v, torch.cat([v[:1], v[:-1]]), foot_positions(anny_body), res.fps)
    down = c.numpy() > 0.5
    agree = (down == np.asarray(res.contacts, bool)).mean(0)
    assert agree.min() >= 0.9, agree
    assert down.any(1).mean() >= 0.95 and (down[:, 0] != down[:, 1]).mean() > 0.5


# --- windows and roll-out ---------------------------------------------------------------------
def glide_model(body, speed: float = 0.4) -> MotionModel:
    """A contact MNet whose output is its mean: no pose change, the root gliding forward at
    ``speed`` m/s (so the feet read partial contacts)."""
    torch.manual_seed(0)
    net = build_mnet(body, CFEATS.bps_points, TINY, CFEATS)
    with torch.no_grad():
        net.head.weight.zero_()
        net.head.bias.zero_()
        net.out_mean[:, body.num_joints * 6] = torch.arange(1, 11) * speed / 30.0
    return MotionModel(net, body, BPSBasis.create(CFEATS.bps_points), CFEATS)


def test_windows_and_the_rollout_compute_the_same_contact_inputs(tmp_path, anny_body):
    """Roll a gliding network out, save its frames as a sequence, and read the training
    windows back at the roll-out's steps: the inputs the roll-out gave the network equal
    the windows' (contacts, pose, translation, velocities)."""
    body = anny_body
    model = glide_model(body)
    template, _ = make_motion(body, 0)
    shape = torch.as_tensor(template.shape)[None].float()
    rot0, trans0 = standing_pose(body, shape, torch.zeros(1, 2), torch.tensor([0.0]))
    goal = goal_context(body, rot0, trans0 + torch.tensor([2.0, 0.0, 0.0]), shape,
                        torch.tensor([[2.5, 0.0, 1.0]]), model.bps)
    seen = []
    model.net.register_forward_pre_hook(lambda m, args: seen.append(args[0]))
    res = rollout(model, rot0, trans0, shape, goal, config=RolloutConfig(
        max_seconds=1.0, goal_distance=-1.0, retreat_distance=None, stall_seconds=None))
    assert int(res.lengths[0]) == 31 and len(seen) == 3
    seq = dataclasses.replace(template, rotations=res.rotations[0].numpy(),
                              translation=res.translation[0].numpy(),
                              object_pose=template.object_pose[:1].repeat(31, 0),
                              grasp_frame=30, split="train")
    (tmp_path / "m").mkdir()
    save_sequence(tmp_path / "m" / "s.npz", seq)
    build_mnet_features(tmp_path / "m", tmp_path / "f", body, CFEATS, progress=False)
    windows = MNetWindowDataset(tmp_path / "f", "train", CFEATS, body).__getitems__([0, 10, 20])
    contacts = torch.cat([s.past_contacts for s in seen])
    assert 0.05 < float(contacts[1:].min()) and float(contacts[1:].max()) < 0.95  # partial
    assert float(contacts[0].min()) == 1.0  # the still start
    for key in ("past_contacts", "past_pose", "past_translation", "velocities", "vertices"):
        assert_close(windows[key], torch.cat([getattr(s, key) for s in seen]), 2e-4, key)


# --- input noise ------------------------------------------------------------------------------
def reference_batch(ds: MNetWindowDataset, indices: list[int]) -> dict[str, torch.Tensor]:
    """The windows as the code before the gait options assembled them (past frames and the
    frame before the current one indexed separately, no noise)."""
    out = []
    for i in indices:
        k, j = ds.locate(i)
        t = ds.shard(k)["tensors"]
        seq, cur = (x[j:j + 1] for x in ds._windows[k])
        cfg = ds.config
        start, last = t["starts"][seq], t["starts"][seq] + t["lengths"][seq] - 1
        past = start[:, None] + (cur[:, None] + torch.arange(-cfg.past_frames + 1, 1)
                                 ).clamp_min(0)
        now, prev = start + cur, start + (cur - 1).clamp_min(0)
        future = torch.minimum(now[:, None] + torch.arange(1, cfg.future_frames + 1),
                               last[:, None])
        rot, trans, verts = t["rotations"], t["translation"], t["vertices"]
        goal = GoalContext(rotations=rot[last], translation=trans[last], vertices=verts[last],
                           hand=verts[last][:, ds.hand], bps=t["goal_bps"][seq],
                           frame=body_frame(rot[last, 0], trans[last])[0],
                           object_centre=t["object_centre"][seq])
        inputs, R, origin = window_inputs(rot[past], trans[past], verts[prev], verts[now],
                                          t["shape"][seq], goal, ds.hand, cfg)
        out.append({**inputs.to_dict(), **window_targets(
            rot[now], rot[future], trans[now], trans[future], verts[future], goal, ds.hand,
            R, origin)})
    return {key: torch.cat([o[key] for o in out]) for key in out[0]}


def test_without_noise_the_batches_are_the_old_ones_bit_for_bit(features, anny_body):
    indices = [0, 1, 2, 7, 22, 23, 30]
    want = reference_batch(MNetWindowDataset(features, "train", FEATS, anny_body), indices)
    for noise in (None, MNetInputNoise(enabled=False), MNetInputNoise(0.0, 0.0)):
        got = MNetWindowDataset(features, "train", FEATS, anny_body, noise=noise
                                ).__getitems__(indices)
        assert set(got) - {"item"} == set(want)
        for key in want:
            assert torch.equal(got[key], want[key]), key


def test_noise_moves_only_the_past_frames_deterministically(features, anny_body):
    indices = [0, 1, 5, 12, 22, 30]  # 0: a padded start (every past frame is the current)
    clean = MNetWindowDataset(features, "train", CFEATS, anny_body).__getitems__(indices)
    noisy = MNetWindowDataset(features, "train", CFEATS, anny_body, noise=NOISE)
    torch.manual_seed(3)
    a = noisy.__getitems__(indices)
    torch.manual_seed(3)
    b = noisy.__getitems__(indices)
    torch.manual_seed(4)
    c = noisy.__getitems__(indices)
    for key in a:
        assert torch.equal(a[key], b[key]), key
    assert not torch.equal(a["past_pose"], c["past_pose"])
    past = ("past_pose", "past_translation", "velocities", "past_contacts")
    for key in set(clean) - set(past):
        assert torch.equal(a[key], clean[key]), key
    for key in ("past_pose", "past_translation"):
        assert torch.equal(a[key][:, -1], clean[key][:, -1]), key  # the current frame
        assert torch.equal(a[key][0], clean[key][0]), key  # the padded start: no noise
        assert float((a[key][1:, :-1] - clean[key][1:, :-1]).abs().amin(dim=-1).max()) > 0
    assert torch.equal(a["velocities"][0], clean["velocities"][0])
    # consistent: the previous frame skinned from the noisy past pose gives the velocities
    ids = anny_body.regions.body_sample
    rest = anny_body.rest(a["shape"], ids)
    prev_pose = rot6d_to_rotmat(a["past_pose"][:, -2])
    prev = anny_body.pose(repeat_rest(rest, 1), prev_pose, a["past_translation"][:, -2]).vertices
    assert_close(a["vertices"] - a["velocities"] / CFEATS.fps, prev, 1e-4, "previous vertices")


# --- training ---------------------------------------------------------------------------------
def test_a_tiny_mnet_with_contacts_and_noise_trains(features, anny_body):
    noisy = MNetWindowDataset(features, "train", CFEATS, anny_body, noise=NOISE)
    torch.manual_seed(0)
    net = build_mnet(anny_body, CFEATS.bps_points, TINY, CFEATS)
    assert net.config.contacts and net.contact_head is not None
    net.init_output(*output_statistics(noisy, 10, 64))
    task = MNetTask(anny_body, MNetLossConfig(), torch.device("cpu"))
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    losses = []
    torch.manual_seed(1)
    for _ in range(25):
        batch = collate_windows(noisy.__getitems__(list(range(0, 64, 4))))
        loss, terms = task.loss(net, batch, 0)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert "contacts" in terms and math.isfinite(losses[-1])
    assert losses[-1] < 0.6 * losses[0]
    net.eval()
    val = MNetWindowDataset(features, "validation", CFEATS, anny_body)
    with torch.no_grad():
        metrics = task.validate(net, torch.utils.data.DataLoader(
            val, batch_size=16, collate_fn=collate_windows))
    assert 0.0 <= metrics["contact_error"] <= 1.0


def test_new_runs_default_to_contacts_and_noise_and_the_flags_turn_them_off():
    config = MNetTrainConfig()
    assert config.features.contacts and config.noise.active
    assert MNetConfig().contacts is False and FEATS.contacts is False  # what old files mean
    parser = MNET_COMMAND.build_parser()
    base = ["--data", "d", "--out", "o"]
    assert MNET_COMMAND.config_from_args(parser.parse_args(base)) == config
    off = MNET_COMMAND.config_from_args(parser.parse_args(
        base + ["--no-contacts", "--no-input-noise", "--noise-rotation", "0.02"]))
    assert not off.features.contacts and not off.noise.active and off.noise.rotation == 0.02


# --- old checkpoints --------------------------------------------------------------------------
def test_a_file_without_the_new_keys_loads_and_rolls_out(tmp_path, anny_body):
    """Files from before the contacts (the first shipped MNet's, 2026-12-14) have no
    ``contacts`` keys and no ``start_legs``: they build the plain network and inputs."""
    shipped = load_checkpoint(DEFAULT_MNET_WEIGHTS, kind="mnet")
    plain_net = tiny_net(anny_body)
    basis = BPSBasis.create(FEATS.bps_points)
    old = dataclasses.replace(
        shipped, model_config={k: v for k, v in plain_net.config.to_dict().items()
                               if k != "contacts"},
        model_state=plain_net.state_dict(), bps_points=basis.points, bps_radius=basis.radius,
        extra={"features": {k: v for k, v in FEATS.to_dict().items() if k != "contacts"}})
    path = save_checkpoint(tmp_path / "old_mnet.pt", old)
    ckpt = load_checkpoint(path, kind="mnet")
    assert "contacts" not in ckpt.model_config
    assert "contacts" not in ckpt.extra.get("features", {})
    model = MotionModel.load(path, body=anny_body)
    assert model.start_legs == "apose"
    assert model.net.config.contacts is False and model.features.contacts is False
    assert model.net.contact_head is None
    plain = MNet(MNetConfig.from_dict(ckpt.model_config))
    assert set(plain.state_dict()) == set(model.net.state_dict())
    body = anny_body
    shape = body.default_shape()
    rot0, trans0 = standing_pose(body, shape, torch.zeros(1, 2), torch.tensor([0.0]))
    goal = goal_context(body, rot0, trans0 + torch.tensor([1.0, 0.0, 0.0]), shape,
                        torch.tensor([[1.4, -0.2, 0.9]]), model.bps)
    seen = []
    model.net.register_forward_pre_hook(lambda m, args: seen.append(args[0]))
    res = rollout(model, rot0, trans0, shape, goal, config=RolloutConfig(max_seconds=0.7))
    assert all(s.past_contacts is None for s in seen)
    assert bool(torch.isfinite(res.translation).all()) and int(res.lengths[0]) > 1
