"""GNet: model, training set, trainer (checkpoints, resume, DDP), refinement, API, evaluation.

Test data: a handful of sequence files written here (standing bodies near built-in objects with
small random joint perturbations; not real grasps), a tiny network, a few epochs.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import roma
import torch

from goalgrasp.body import standing_pose
from goalgrasp.data import Sequence, load_sequence, save_sequence
from goalgrasp.data.gnet_set import (
    GNetFeatureConfig,
    GNetShardDataset,
    GraspObject,
    ShardSampler,
    build_gnet_features,
    grasp_features,
)
from goalgrasp.goal_grasp import GoalGraspModel
from goalgrasp.models import GNet, GNetConfig, ResBlock, load_checkpoint
from goalgrasp.objects import BPSBasis, ObjectSurface, builtin_object, place_object
from goalgrasp.objects.sdf_grid import SDFGrid, grid_offsets
from goalgrasp.refine import GNetRefineConfig, refine_grasps
from goalgrasp.train import TrainConfig, export_weights, save_checkpoint
from goalgrasp.train.gnet import GNetLossConfig, GNetTask, GNetTrainConfig, train_gnet
from tests.conftest import assert_close, tiny_refine_scene

ROOT = Path(__file__).resolve().parents[2]
TINY = ["--epochs", "{epochs}", "--batch-size", "4", "--width", "32", "--blocks", "1",
        "--dropout", "0", "--threads", "1", "--quiet", "--patience", "1000"]


def write_grasps(folder: Path, body, n: int = 16, seed: int = 0) -> None:
    """n standing bodies facing a built-in object at table height; every 4th is validation."""
    gen = torch.Generator().manual_seed(seed)
    names = ["mug", "bottle", "box"]
    for i in range(n):
        split = "validation" if i % 4 == 3 else "train"
        obj = builtin_object(names[i % 3] if split == "train" else "cylinder")
        ang = float(torch.rand(1, generator=gen)) * 2 * math.pi
        shape = body.default_shape() + 0.1 * (torch.rand(1, 6, generator=gen) - 0.5)
        rot, trans = standing_pose(body, shape, torch.zeros(1, 2), torch.tensor([ang]))
        noise = roma.rotvec_to_rotmat(0.05 * torch.randn(body.num_joints - 1, 3, generator=gen))
        rot[0, 1:] = rot[0, 1:] @ noise
        placed = place_object(obj, [0.55 * math.cos(ang), 0.55 * math.sin(ang), 0.8],
                              float(torch.rand(1, generator=gen)) * 6.0)
        (folder / split).mkdir(parents=True, exist_ok=True)
        save_sequence(folder / split / f"g{i:03d}.npz", Sequence(
            fps=30, body_model="anny", shape=shape[0], rotations=rot, translation=trans,
            object_source=obj.source, object_name=obj.name, object_pose=placed.pose[None],
            split=split))


def tiny_config(epochs: int = 2, **train) -> GNetTrainConfig:
    return GNetTrainConfig(
        model=GNetConfig(width=32, enc_blocks=1, dec_blocks=1, dropout=0.0),
        loss=GNetLossConfig(kl_warmup_epochs=0),
        train=TrainConfig(epochs=epochs, batch_size=4, progress=False, early_stop_patience=1000,
                          **train))


pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.fixture(scope="module")
def data(tmp_path_factory, anny_body):
    root = tmp_path_factory.mktemp("gnet")
    write_grasps(root / "grasps", anny_body)
    build_gnet_features(root / "grasps", root / "features", anny_body, progress=False)
    return root


@pytest.fixture(scope="module")
def run(data, anny_body):
    torch.manual_seed(0)
    result = train_gnet(data / "grasps", data / "run", tiny_config(2),
                        features_dir=data / "features", body=anny_body)
    return data / "run", result


def _batch(dataset, n=8):
    items = [dataset[i] for i in range(n)]
    return {k: torch.stack([it[k] for it in items]) for k in items[0]}


# --- model ------------------------------------------------------------------------------------
def test_resblock_checks():
    block = ResBlock(8, 4, extra_features=3)
    assert block(torch.randn(5, 8), torch.randn(5, 3)).shape == (5, 4)
    with pytest.raises(ValueError, match="extra features"):
        block(torch.randn(5, 8))
    with pytest.raises(ValueError, match=r"\(B, 8\)"):
        block(torch.randn(5, 7), torch.randn(5, 3))


def test_default_gnet_fits_the_weights_budget():
    net = GNet(GNetConfig())
    assert net.num_parameters() * 4 <= 20e6  # float32 weights file <= 20 MB


# --- training set -----------------------------------------------------------------------------
def test_features_are_in_the_approach_frame(data):
    ds = GNetShardDataset(data / "features", "train")
    assert len(ds) == 12 and len(GNetShardDataset(data / "features", "validation")) == 4
    for i in range(len(ds)):
        item = ds[i]
        assert item["object_translation"][:2].abs().max() < 1e-5  # object centred in x/y
        assert item["object_translation"][2] > 0.8  # height kept
        assert abs(float(item["translation"][1])) < 1e-4 and item["translation"][0] < -0.3
        assert item["head_direction"][0] > 0.8  # the body faces the object (+x)
        assert item["bps"].shape == (1024,) and item["body_vertices"].shape == (400, 3)


def test_features_do_not_depend_on_where_the_scene_stands(data, anny_body):
    seq = load_sequence(sorted((data / "grasps" / "train").glob("*.npz"))[0])
    obj = GraspObject(builtin_object(seq.object_source.removeprefix("builtin:")))
    turn = np.eye(4, dtype=np.float32)
    c, s = math.cos(1.1), math.sin(1.1)
    turn[:2, :2] = [[c, -s], [s, c]]
    turn[:3, 3] = [0.7, -0.4, 0.0]
    moved = Sequence(fps=30, body_model="anny", shape=seq.shape,
                     rotations=seq.rotations.copy(), translation=seq.translation @ turn[:3, :3].T
                     + turn[:3, 3], object_source=seq.object_source,
                     object_name=seq.object_name, object_pose=turn @ seq.object_pose)
    moved.rotations[:, 0] = turn[:3, :3] @ seq.rotations[:, 0]
    bps = BPSBasis.create()
    a, b = (grasp_features(anny_body, [q], [obj], bps) for q in (seq, moved))
    for key in ("translation", "object_translation", "bps", "body_vertices", "body_offsets",
                "hand_offsets", "head_direction"):
        assert_close(a[key], b[key], 2e-4, key)


def test_features_are_incremental(tmp_path, data, anny_body):
    src = tmp_path / "grasps"
    write_grasps(src, anny_body, n=4)
    index = build_gnet_features(src, tmp_path / "f", anny_body, GNetFeatureConfig(shard_size=2),
                                progress=False)
    first = {s["file"]: (tmp_path / "f" / s["file"]).stat().st_mtime_ns for s in index["shards"]}
    write_grasps(tmp_path / "more", anny_body, n=2, seed=5)
    for p in (tmp_path / "more").rglob("*.npz"):
        p.rename(src / p.parent.name / f"new_{p.name}")
    index = build_gnet_features(src, tmp_path / "f", anny_body, GNetFeatureConfig(shard_size=2),
                                progress=False)
    assert len(index["sources"]) == 6
    for name, mtime in first.items():  # old shards untouched
        assert (tmp_path / "f" / name).stat().st_mtime_ns == mtime
    index = build_gnet_features(src, tmp_path / "f", anny_body, GNetFeatureConfig(shard_size=4),
                                progress=False)  # other settings: a full rebuild
    assert sorted(s["count"] for s in index["shards"]) == [1, 1, 4]
    with pytest.raises(ValueError, match="no sequence files"):
        build_gnet_features(tmp_path / "empty", tmp_path / "g", anny_body, progress=False)


def test_shard_sampler_is_seeded_and_splits_ranks():
    sizes = [5, 3, 4]
    s = ShardSampler(sizes, seed=1, window=2)
    s.set_epoch(0)
    e0 = list(s)
    s.set_epoch(1)
    assert sorted(e0) == list(range(12)) and list(s) != e0
    s.set_epoch(0)
    assert list(s) == e0
    ranks = [ShardSampler(sizes, seed=1, rank=r, world_size=2) for r in range(2)]
    a, b = (list(r) for r in ranks)
    assert len(a) == len(b) == 6 and sorted(a + b) == list(range(12))


# --- training ---------------------------------------------------------------------------------
def test_tiny_model_loss_falls(data, anny_body):
    torch.manual_seed(0)
    net = GNet(GNetConfig(width=32, enc_blocks=1, dec_blocks=1, dropout=0.0))
    task = GNetTask(anny_body, GNetLossConfig(kl_warmup_epochs=0), torch.device("cpu"))
    batch = _batch(GNetShardDataset(data / "features", "train"))
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    losses = []
    for _ in range(40):
        loss, _ = task.loss(net, batch, 0)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.5 * losses[0], losses[::8]


def test_train_gnet_writes_checkpoints_logs_and_history(run):
    out, result = run
    assert [r["epoch"] for r in result.history] == [0, 1]
    assert (out / "checkpoints" / "latest.pt").is_file() and result.best.is_file()
    assert any((out / "logs").glob("events.out.tfevents.*"))
    history = json.loads((out / "history.json").read_text())
    assert history[-1]["val_vertex_error"] == result.history[-1]["val_vertex_error"]
    ckpt = load_checkpoint(out / "checkpoints" / "latest.pt", body="anny", kind="gnet")
    assert ckpt.epoch == 1 and ckpt.optimizer_state is not None and ckpt.bps_points.shape == (
        1024, 3)


def test_resume_with_another_model_config_is_refused(data, run, anny_body):
    cfg = tiny_config(3)
    cfg.model.width = 16
    with pytest.raises(ValueError, match="another model config"):
        train_gnet(data / "grasps", run[0], cfg, features_dir=data / "features", body=anny_body)


def test_checkpoint_round_trip_gives_identical_outputs(tmp_path, run, anny_body):
    out, _ = run
    ckpt = load_checkpoint(out / "checkpoints" / "best.pt", body=anny_body)
    net = GNet(GNetConfig.from_dict(ckpt.model_config))
    net.load_state_dict(ckpt.model_state)
    save_checkpoint(tmp_path / "copy.pt", ckpt)
    again = load_checkpoint(tmp_path / "copy.pt", body=anny_body)
    net2 = GNet(GNetConfig.from_dict(again.model_config))
    net2.load_state_dict(again.model_state)
    net.eval(), net2.eval()
    cond = (torch.rand(3, 6), torch.rand(3, 3), torch.rand(3, 1024) * 0.1)
    z = torch.randn(3, net.config.latent_dim)
    a, b = net.decode(z, *cond), net2.decode(z, *cond)
    assert torch.equal(a.rotations, b.rotations) and torch.equal(a.hand_offsets, b.hand_offsets)
    small = export_weights(out / "checkpoints" / "best.pt", tmp_path / "weights.pt")
    assert small.stat().st_size < 0.5 * (out / "checkpoints" / "best.pt").stat().st_size
    shipped = GoalGraspModel.load(small, body=anny_body).net
    assert torch.equal(shipped.decode(z, *cond).translation, a.translation)
    # float16 storage: smaller again, loads into the float32 network, nearly the same output.
    half = export_weights(out / "checkpoints" / "best.pt", tmp_path / "half.pt", half=True)
    assert half.stat().st_size < 0.6 * small.stat().st_size
    halved = GoalGraspModel.load(half, body=anny_body).net
    assert next(halved.parameters()).dtype == torch.float32
    with torch.no_grad():
        assert_close(halved.decode(z, *cond).translation, a.translation.detach(), 5e-3,
                     "float16 weights")


def test_wrong_backend_and_corrupt_checkpoint_errors(tmp_path, run, anny_body):
    out, _ = run
    ckpt = load_checkpoint(out / "checkpoints" / "best.pt")
    ckpt.body_model = "smplx"
    save_checkpoint(tmp_path / "smplx.pt", ckpt)
    with pytest.raises(ValueError, match="trained for body model 'smplx', not 'anny'"):
        load_checkpoint(tmp_path / "smplx.pt", body=anny_body)
    with pytest.raises(ValueError, match="trained for body model 'smplx'"):
        GoalGraspModel.load(tmp_path / "smplx.pt", body=anny_body)
    raw = (out / "checkpoints" / "best.pt").read_bytes()
    (tmp_path / "cut.pt").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ValueError, match="corrupt or truncated"):
        load_checkpoint(tmp_path / "cut.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="corrupt or truncated"):
        load_checkpoint(tmp_path / "junk.pt")
    with pytest.raises(ValueError, match="holds a 'gnet' network, not 'mnet'"):
        load_checkpoint(out / "checkpoints" / "best.pt", kind="mnet")


def _cli(data: Path, out: Path, epochs: int) -> list[str]:
    return ["-m", "goalgrasp.train.gnet", "--data", str(data / "grasps"), "--features",
            str(data / "features"), "--out", str(out)] + [a.format(epochs=epochs) for a in TINY]


def test_resume_after_kill_loses_no_epoch(tmp_path, data):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, *_cli(data, out, 500)], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    history, deadline = [], time.time() + 60
    try:
        while len(history) < 2 and time.time() < deadline and proc.poll() is None:
            time.sleep(0.02)
            try:
                history = json.loads((out / "history.json").read_text())
            except (FileNotFoundError, json.JSONDecodeError):
                pass
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    assert len(history) >= 2, proc.stderr.read().decode()[-2000:]
    killed = load_checkpoint(out / "checkpoints" / "latest.pt")
    done = killed.epoch
    assert done >= 1
    subprocess.run([sys.executable, *_cli(data, out, done + 3)], cwd=ROOT, check=True,
                   capture_output=True)
    resumed = load_checkpoint(out / "checkpoints" / "latest.pt")
    assert [r["epoch"] for r in resumed.history] == list(range(done + 3))
    assert resumed.history[: done + 1] == killed.history  # the epochs before the kill are kept


def test_ddp_two_process_gloo(tmp_path, data):
    out = tmp_path / "ddp"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    res = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone",
                          "--nproc_per_node", "2", *_cli(data, out, 2), "--device", "cpu"],
                         cwd=ROOT, capture_output=True, env=env, timeout=120)
    assert res.returncode == 0, res.stderr.decode()[-3000:]
    history = load_checkpoint(out / "checkpoints" / "latest.pt").history
    assert [r["world_size"] for r in history] == [2, 2]
    assert history[0]["steps"] == 1  # 12 grasps / 2 ranks / batch 4, last partial batch dropped


# --- refinement -------------------------------------------------------------------------------
def test_refinement_improves_the_offsets_term(anny_body):
    body, r = anny_body, anny_body.regions
    args, hand = tiny_refine_scene(body)
    bad, trans, shape, target, head, surface, pose = args
    res = refine_grasps(body, *args, GNetRefineConfig(solver="adam", iterations=60))
    assert float(res.after["offsets"]) < 0.5 * float(res.before["offsets"])
    v_bad = body(bad, trans, shape, r.right_hand_sample).vertices[0]
    v_ref = body(res.rotations, res.translation, shape, r.right_hand_sample).vertices[0]
    assert (v_ref - hand).norm(dim=-1).mean() < 0.5 * (v_bad - hand).norm(dim=-1).mean()
    with pytest.raises(ValueError, match="one surface or one per pose"):
        refine_grasps(body, bad, trans, shape, target, head, [surface] * 2, pose)


def test_grid_offsets_match_the_exact_surface():
    obj = builtin_object("sphere")
    surface = ObjectSurface.from_object(obj)
    grid = SDFGrid(obj.vertices, obj.faces, max_cells=32, surface=surface)
    p = torch.randn(200, 3, generator=torch.Generator().manual_seed(0))
    p = p / p.norm(dim=1, keepdim=True) * 0.045 + torch.tensor([0.0, 0.0, 0.035])  # 1 cm out
    exact = surface.nearest(p).points - p
    assert_close(grid_offsets(grid, p), exact, 1e-3, "grid offsets")


# --- API and evaluation -----------------------------------------------------------------------
def test_goal_grasp_model_load_and_sample(tmp_path, run, anny_body):
    with pytest.raises(FileNotFoundError, match="goalgrasp train gnet"):
        GoalGraspModel.load(tmp_path / "none.pt")
    model = GoalGraspModel.load(run[0] / "checkpoints" / "best.pt", body=anny_body)
    mug = builtin_object("mug")
    kw = dict(n=3, refine=False)
    a = model.sample(mug, (0.6, 0.1, 0.8), 0.3, start_position=(-0.4, 0.2), seed=3, **kw)
    assert a.rotations.shape == (3, 76, 3, 3) and a.hand_offsets.shape == (3, 99, 3)
    b = model.sample(mug, (0.6, 0.1, 0.8), 0.3, start_position=(-0.4, 0.2), seed=3, **kw)
    c = model.sample(mug, (0.6, 0.1, 0.8), 0.3, start_position=(-0.4, 0.2), seed=4, **kw)
    assert torch.equal(a.rotations, b.rotations) and not torch.equal(a.rotations, c.rotations)
    # Turning the whole scene about z turns the grasps with it (the approach frame).
    turn = roma.rotvec_to_rotmat(torch.tensor([0.0, 0.0, 0.9]))
    p = turn @ torch.tensor([0.6, 0.1, 0.8])
    s = turn[:2, :2] @ torch.tensor([-0.4, 0.2])
    d = model.sample(mug, p.tolist(), 1.2, start_position=s.tolist(), seed=3, **kw)
    assert_close(d.translation, a.translation @ turn.T, 1e-4, "translation")
    assert_close(d.rotations[:, 0], turn @ a.rotations[:, 0], 1e-4, "root rotation")
    assert_close(d.rotations[:, 1:], a.rotations[:, 1:], 1e-4, "joint rotations")
    refined = model.sample(mug, (0.6, 0.1, 0.8), start_position=(-0.4, 0.2), n=2, seed=3,
                           refine_config=GNetRefineConfig(solver="adam", iterations=5))
    assert refined.refined and set(refined.refine_terms) >= {"offsets", "ground"}
    assert not torch.equal(refined.rotations, refined.network_rotations)


def test_evaluate_gnet_reports_a_table(data, run, anny_body):
    from goalgrasp.evaluate.gnet_eval import evaluate_gnet, gnet_table

    model = GoalGraspModel.load(run[0] / "checkpoints" / "best.pt", body=anny_body)
    result = evaluate_gnet(model, data / "grasps", n_samples=2, max_grasps=2,
                           refine_config=GNetRefineConfig(solver="adam", iterations=3))
    assert result["grasps"] == 2 and result["samples"] == 2
    for key in ("holds", "penetration_mm", "head_error_deg", "sole_height_cm"):
        assert key in result["corpus"] and key in result["refined"]
    assert result["network"]["diversity_cm"] > 0
    table = gnet_table(result)
    assert table.count("\n| ") == 5 and "GNet + refinement" in table
