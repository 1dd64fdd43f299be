"""MNet roll-out training (scheduled sampling, issue 15): the K-step windows, the loss, the
fed-back inputs against the inference code, the validation roll-out, the command line.

Test data: the gliding sequences of ``tests.models.test_mnet.make_motion`` (40 frames, not
real walks), tiny networks, a few steps.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from goalgrasp.data import save_sequence
from goalgrasp.data.mnet_set import (
    MNetInputNoise,
    MNetWindowDataset,
    build_mnet_features,
    rollout_goal,
    window_targets,
)
from goalgrasp.features import WindowInputs, body_frame, repeat_rest
from goalgrasp.metrics import foot_sliding
from goalgrasp.models import load_checkpoint
from goalgrasp.rollout import MotionModel, predict_frames
from goalgrasp.train import save_checkpoint
from goalgrasp.train.mnet import (
    MNET_COMMAND,
    MNetLossConfig,
    MNetTask,
    MNetTrainConfig,
    build_mnet,
    main,
    output_statistics,
)
from goalgrasp.train.mnet_rollout import MNetRolloutTraining, RolloutState, RolloutValidation
from tests.conftest import assert_close
from tests.models.test_mnet import FEATS, TINY, make_motion

CFEATS = dataclasses.replace(FEATS, contacts=True)
FRAMES = 40  # per sequence: the grasp at frame 39, windows at 0..38
STEP = 5  # a 5-frame network: steps 5 frames apart
ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.fixture(scope="module")
def data(tmp_path_factory, anny_body):
    root = tmp_path_factory.mktemp("rollout")
    for i in (0, 1, 2, 3):  # 3: validation
        seq, _ = make_motion(anny_body, i, frames=FRAMES)
        (root / "motions" / seq.split).mkdir(parents=True, exist_ok=True)
        save_sequence(root / "motions" / seq.split / f"m{i:02d}.npz", seq)
    build_mnet_features(root / "motions", root / "features", anny_body, FEATS, progress=False)
    return root


def windows(data, body, steps=3, noise=None, split="train"):
    return MNetWindowDataset(data / "features", split, CFEATS, body, noise=noise,
                             rollout_steps=steps, step_frames=STEP)


def tiny(body, frames=STEP):
    torch.manual_seed(0)
    return build_mnet(body, CFEATS.bps_points, dataclasses.replace(TINY, future_frames=frames),
                      CFEATS)


# --- the K-step windows -----------------------------------------------------------------------
def test_k_step_windows_hold_the_truth_of_the_later_windows(data, anny_body):
    ds, plain = windows(data, anny_body), windows(data, anny_body, steps=1)
    indices = [0, 3, 24, 30, 36, 38, 39, 41]  # 0..38 the first sequence, 39.. the second
    batch, old = ds.__getitems__(indices), plain.__getitems__(indices)
    assert set(batch) - set(old) >= {"rollout_rotations", "rollout_valid", "rollout_contacts"}
    for key in old:  # the windows themselves are those of K = 1
        assert torch.equal(batch[key], old[key]), key
    for row, i in enumerate(indices):
        name, cur = ds.window(i)
        assert batch["rollout_current"][row].tolist() == [cur, cur + STEP, cur + 2 * STEP]
        for k in (1, 2):
            later = cur + k * STEP
            assert bool(batch["rollout_valid"][row, k - 1]) == (later < FRAMES - 1)
            if later >= FRAMES - 1:
                continue
            assert ds.window(i + k * STEP) == (name, later)
            truth = plain.__getitems__([i + k * STEP])  # the window at c + k s
            shard, j = ds.locate(i)
            t = ds.shard(shard)["tensors"]
            s = int(t["starts"][ds._windows[shard][0][j]])  # the sequence's first row
            R, origin = body_frame(t["rotations"][s + later, 0][None],
                                   t["translation"][s + later][None])
            goal = rollout_goal({k2: v[row:row + 1] for k2, v in batch.items()}, ds.hand)
            want = window_targets(
                t["rotations"][s + later][None], batch["rollout_rotations"][row:row + 1, k - 1],
                t["translation"][s + later][None],
                batch["rollout_translation"][row:row + 1, k - 1],
                batch["rollout_vertices"][row:row + 1, k - 1], goal, ds.hand, R, origin)
            for key, value in want.items():
                assert_close(value, truth[key], 1e-5, f"{key} of step {k} of window {i}")
            assert torch.equal(batch["rollout_contacts"][row, k - 1], truth["target_contacts"][0])


def test_k_step_windows_keep_the_noisy_history_and_reject_bad_settings(data, anny_body):
    noise = MNetInputNoise(rotation=0.03, translation=0.01)
    torch.manual_seed(5)
    noisy = windows(data, anny_body, noise=noise).__getitems__([4, 20])
    torch.manual_seed(5)
    old = windows(data, anny_body, steps=1, noise=noise).__getitems__([4, 20])
    for key in old:  # the same draws: roll-out truth draws nothing
        assert torch.equal(noisy[key], old[key]), key
    hist = noisy["rollout_history_translation"]
    R, origin = body_frame(noisy["rollout_history_rotations"][:, -1, 0], hist[:, -1])
    local = torch.einsum("bij,bti->btj", R, hist[:, 1:] - origin[:, None])
    assert_close(local, noisy["past_translation"], 1e-5, "history = the inputs' past frames")
    with pytest.raises(ValueError, match="rollout_steps must be >= 1"):
        windows(data, anny_body, steps=0)
    with pytest.raises(ValueError, match="step_frames must be in 1..10"):
        MNetWindowDataset(data / "features", "train", CFEATS, anny_body, rollout_steps=2,
                          step_frames=11)


# --- the loss ---------------------------------------------------------------------------------
def test_with_one_step_or_a_teacher_forced_batch_the_loss_is_the_old_one(data, anny_body):
    net = tiny(anny_body)
    ds = windows(data, anny_body)
    net.init_output(*output_statistics(ds, STEP, 64))
    batch = ds.__getitems__(list(range(0, 30, 2)))
    cpu = torch.device("cpu")
    old = MNetTask(anny_body, MNetLossConfig(), cpu)
    one = MNetTask(anny_body, MNetLossConfig(), cpu, rollout=MNetRolloutTraining(steps=1),
                   features=CFEATS)
    later = MNetTask(anny_body, MNetLossConfig(), cpu, features=CFEATS,
                     rollout=MNetRolloutTraining(steps=3, share=1.0, start_epoch=2))
    rolled = MNetTask(anny_body, MNetLossConfig(), cpu, features=CFEATS,
                      rollout=MNetRolloutTraining(steps=3, share=1.0, start_epoch=0,
                                                  ramp_epochs=0))
    want, want_terms = old.loss(net, batch, 0)
    plain = windows(data, anny_body, steps=1).__getitems__(list(range(0, 30, 2)))
    assert torch.equal(old.loss(net, plain, 0)[0], want)  # the extra keys change nothing
    state = torch.random.get_rng_state()
    assert torch.equal(one.loss(net, batch, 0)[0], want)
    got, terms = later.loss(net, batch, 1)  # before start_epoch: teacher forced, no draw
    assert torch.equal(got, want) and terms["rollout_batches"] == 0.0
    assert torch.equal(torch.random.get_rng_state(), state)
    got, terms = rolled.loss(net, batch, 0)
    assert terms["rollout_batches"] == 1.0 and terms["rollout_steps"] == 3.0
    assert {k: terms[k] for k in want_terms} == want_terms  # step 0's terms
    assert_close(got, (want + 2 * terms["rollout_loss"]) / 3, 1e-5, "mean of the steps")
    got.backward()  # gradients reach the network through every step's loss
    assert all(p.grad is not None for p in net.parameters() if p.requires_grad)
    assert [MNetRolloutTraining(share=0.6, start_epoch=2, ramp_epochs=3).share_at(e)
            for e in range(6)] == pytest.approx([0, 0, 0.2, 0.4, 0.6, 0.6])


def test_fed_back_inputs_equal_what_inference_builds_from_the_same_frames(data, anny_body):
    """Two roll-out steps of training against ``predict_frames`` (the inference code) from the
    same windows: the network sees identical inputs at every step."""
    net = tiny(anny_body).eval()
    ds = windows(data, anny_body)
    batch = ds.__getitems__([0, 6, 11, 45])
    model = MotionModel(net, anny_body, ds.bps(), CFEATS)
    seen: list[WindowInputs] = []
    hook = net.register_forward_pre_hook(lambda m, args: seen.append(args[0]))
    hist = {k: batch[f"rollout_history_{k}"] for k in ("rotations", "translation", "vertices")}
    goal = rollout_goal(batch, ds.hand)
    frames = predict_frames(model, hist["rotations"][:, 1:], hist["translation"][:, 1:],
                            hist["vertices"][:, -2], hist["vertices"][:, -1], batch["shape"],
                            goal, 3 * STEP, past_vertices=hist["vertices"])
    hook.remove()
    assert len(seen) == 3
    rest = anny_body.rest(batch["shape"], anny_body.regions.body_sample)
    state = RolloutState.start(batch)
    with torch.no_grad():
        out = net(WindowInputs.from_dict(batch))
        for key, value in WindowInputs.from_dict(batch).to_dict().items():
            assert torch.equal(value, getattr(seen[0], key)), f"step 0 {key}"
        for k in (1, 2):
            state = state.advance(anny_body, rest, out)
            step = state.step_batch(batch, k, ds.hand, ds.feet, CFEATS)
            for key, value in seen[k].to_dict().items():
                assert torch.equal(step[key], value), f"step {k} {key}"
            out = net(WindowInputs.from_dict(step))
    assert torch.equal(state.advance(anny_body, rest, out).rotations[:, -1], frames[0][:, -1])
    # ... and the targets are the true frames seen from the predicted current frame
    body_v = state.vertices[:, -1]
    assert float((step["vertices"] - body_v).abs().max()) > 0  # in the body frame, not world
    R, origin = state.frame, body_v.new_zeros(len(body_v), 3)
    origin[:, :2] = state.translation[:, -1, :2]
    world = torch.einsum("bij,bfnj->bfni", R, step["target_vertices"]) + origin[:, None, None]
    assert_close(world, batch["rollout_vertices"][:, 1], 1e-5, "step 2 targets")


# --- the validation roll-out ------------------------------------------------------------------
def test_validation_rollout_of_a_still_body_measures_the_motion_it_misses(data, anny_body):
    net = tiny(anny_body)
    with torch.no_grad():  # predicts no change at all (its output is the mean: identity, 0)
        net.head.weight.zero_()
        net.head.bias.zero_()
        net.contact_head.weight.zero_()
    net.eval()
    val = windows(data, anny_body, steps=1, split="validation")
    metric = RolloutValidation(val, val.bps(), CFEATS, sequences=3, seconds=0.9)
    got = metric(net, anny_body)
    assert len(metric.files) == 1 and int(metric.lengths[0]) == 28  # 0.9 s: 28 frames
    seq, _ = val.sequence(0, 0)
    true_v = seq["vertices"][:28]
    err = (true_v[1:] - true_v[:1]).norm(dim=-1).mean(-1) * 100
    assert got["rollout_vertex_error"] == pytest.approx(float(err.mean()), rel=1e-4)
    assert got["rollout_vertex_error_end"] == pytest.approx(float(err[-1]), rel=1e-4)
    assert "rollout_vertex_error_1s" not in got  # no sequence compared for 1 s
    assert got["rollout_foot_sliding"] == 0.0
    assert got["rollout_foot_sliding_truth"] == pytest.approx(foot_sliding(true_v), abs=1e-9)
    assert got["rollout_seconds"] == pytest.approx(27 / 30)
    root = seq["translation"][27, 2] - seq["translation"][0, 2]
    assert got["rollout_height_error"] == pytest.approx(abs(float(root)) * 100, abs=1e-4)
    assert 0.0 <= got["rollout_tilt_error"] < 10.0 and 0.0 <= got["rollout_heading_error"]
    rest = anny_body.rest(seq["shape"][None], anny_body.regions.body_sample)
    start = anny_body.pose(repeat_rest(rest, 1), seq["rotations"][:1], seq["translation"][:1])
    assert_close(start.vertices[0], true_v[0], 1e-4, "the stored frames are the body sample")


# --- the command line -------------------------------------------------------------------------
def cli(data, out, *extra):
    return main(["--data", str(data / "motions"), "--out", str(out), "--features",
                 str(data / "cli_features"), "--max-steps", "2", "--batch-size", "8",
                 "--width", "32", "--blocks", "1", "--frame-width", "16", "--dropout", "0",
                 "--future-frames", "5", "--rollout-steps", "3", "--rollout-start", "0",
                 "--rollout-share", "0.7", "--rollout-ramp", "2", "--rollout-val-sequences", "2",
                 "--rollout-val-seconds", "1", "--select", "rollout_vertex_error", "--threads",
                 "1", "--quiet", *extra])


def test_a_three_step_run_logs_the_rollout_metric_selects_by_it_and_resumes(data, tmp_path,
                                                                           anny_body):
    assert cli(data, tmp_path / "whole", "--epochs", "3") == 0
    assert cli(data, tmp_path / "part", "--epochs", "2") == 0
    assert cli(data, tmp_path / "part", "--epochs", "3") == 0  # resumes at epoch 2
    whole = json.loads((tmp_path / "whole" / "history.json").read_text())
    part = json.loads((tmp_path / "part" / "history.json").read_text())
    assert [r["epoch"] for r in part] == [0, 1, 2]
    assert part == whole  # the resumed run retraces the uninterrupted one
    for key in ("val_rollout_vertex_error", "val_rollout_tilt_error", "val_rollout_foot_sliding",
                "val_vertex_error", "train_rollout_batches"):
        assert all(key in r for r in whole), key
    assert any("train_rollout_loss" in r for r in whole)
    ckpt = load_checkpoint(tmp_path / "whole" / "checkpoints" / "best.pt", kind="mnet")
    assert ckpt.train_config["monitor"] == "rollout_vertex_error"
    assert ckpt.best_metric == min(r["val_rollout_vertex_error"] for r in whole)
    assert ckpt.extra["rollout"]["steps"] == 3 and ckpt.extra["rollout"]["share"] == 0.7
    # a checkpoint without the new key (as older ones) loads and runs the same
    model = MotionModel.load(tmp_path / "whole" / "checkpoints" / "best.pt", body=anny_body)
    del ckpt.extra["rollout"]
    save_checkpoint(tmp_path / "old.pt", ckpt)
    older = MotionModel.load(tmp_path / "old.pt", body=anny_body)
    batch = MNetWindowDataset(data / "cli_features", "validation", model.features,
                              anny_body).__getitems__([0, 5])
    a = model.net(WindowInputs.from_dict(batch))
    b = older.net(WindowInputs.from_dict(batch))
    assert torch.equal(a.translation, b.translation) and torch.equal(a.rotations, b.rotations)


def test_two_processes_roll_out_different_batches_without_hanging(data, tmp_path):
    """DDP (gloo): each process draws its own rolled-out batches (share 0.5) and may stop a
    roll-out early; the later steps bypass the wrapper, so no collective is left waiting."""
    out = tmp_path / "ddp"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    args = ["--data", str(data / "motions"), "--out", str(out), "--features",
            str(data / "ddp_features"), "--epochs", "2", "--max-steps", "3", "--batch-size", "4",
            "--width", "32", "--blocks", "1", "--frame-width", "16", "--future-frames", "5",
            "--rollout-steps", "3", "--rollout-start", "0", "--rollout-ramp", "0",
            "--rollout-share", "0.5", "--rollout-val-sequences", "1", "--device", "cpu",
            "--quiet"]
    res = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone",
                          "--nproc_per_node", "2", "-m", "goalgrasp.train.mnet", *args],
                         cwd=ROOT, capture_output=True, env=env, timeout=240)
    assert res.returncode == 0, res.stderr.decode()[-3000:]
    history = json.loads((out / "history.json").read_text())
    assert [r["world_size"] for r in history] == [2, 2]
    assert all("val_rollout_vertex_error" in r for r in history)


@pytest.mark.parametrize("flags, message", [
    (["--rollout-steps", "-1"], "--rollout-steps must be >= 0, got -1."),
    (["--rollout-share", "1.5"], "--rollout-share must be in [0, 1], got 1.5."),
    (["--rollout-ramp", "-2"], "--rollout-ramp must be >= 0, got -2."),
    (["--rollout-val-seconds", "0"], "--rollout-val-seconds must be > 0, got 0.0."),
    (["--select", "loss"], "--select must be one of vertex_error, rollout_vertex_error, got "
                           "'loss'."),
    (["--select", "rollout_vertex_error", "--monitor", "loss"],
     "--select rollout_vertex_error and --monitor loss disagree; pass one of them."),
    (["--select", "rollout_vertex_error", "--rollout-val-sequences", "0"],
     "selecting rollout_vertex_error needs the validation roll-out; set "
     "--rollout-val-sequences above 0."),
])
def test_bad_rollout_flags_give_one_line_errors(tmp_path, capsys, flags, message):
    code = main(["--data", str(tmp_path / "none"), "--out", str(tmp_path / "o"), "--quiet",
                 *flags])
    err = capsys.readouterr().err
    assert code == 2 and err == f"goalgrasp train mnet: {message}\n"
    assert not (tmp_path / "o").exists()


def test_new_runs_roll_out_three_steps_and_zero_turns_it_off():
    config = MNetTrainConfig()
    assert config.rollout.steps == 3 and config.rollout.active and config.select == "vertex_error"
    parser = MNET_COMMAND.build_parser()
    base = ["--data", "d", "--out", "o"]
    off = MNET_COMMAND.config_from_args(parser.parse_args(base + ["--rollout-steps", "0"]))
    assert not off.rollout.active and off.rollout.share_at(10) == 0.0
    picked = MNET_COMMAND.config_from_args(parser.parse_args(
        base + ["--select", "rollout_vertex_error"])).resolved()
    assert picked.train.monitor == "rollout_vertex_error"
