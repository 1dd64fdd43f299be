"""The paper's MNet ablation on the number of output frames (1, 5, 10), at small scale.

Trains three small MNets that differ only in ``future_frames`` briefly on the same windows,
then, on the validation windows, predicts the same 10-frame horizon with each (the 1- and
5-frame networks auto-regressively, 10 and 2 steps, with ``goalgrasp.rollout.predict_frames``)
and prints, against the true future (current body frame): V2V of the body sample, the right
hand and the feet (cm), the mean joint rotation error (degrees) and the root translation
error (cm), per horizon frame averaged. Two baselines: ``still`` (the body keeps the current
pose) and ``constant velocity`` (vertices and root keep their current velocity; no pose).

    python benchmarks/ablation_mnet_frames.py --data CORPUS/motions --out /tmp/ablation \\
        [--epochs 4] [--max-steps 40] [--width 128] [--threads 1]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from goalgrasp.body import create_body
from goalgrasp.data.mnet_set import MNetWindowDataset, build_mnet_features
from goalgrasp.features import GoalContext, MNetFeatureConfig, region_positions
from goalgrasp.metrics import rotation_error
from goalgrasp.models.mnet import MNetConfig
from goalgrasp.rollout import MotionModel, predict_frames
from goalgrasp.rotations import rot6d_to_rotmat
from goalgrasp.train.loop import TrainConfig
from goalgrasp.train.mnet import MNetTrainConfig, train_mnet

HORIZON = 10


def window_history(batch: dict[str, torch.Tensor], hand: torch.Tensor):
    """A window's history and goal in its own body frame (the frame is the 'world' here)."""
    past_r = rot6d_to_rotmat(batch["past_pose"])
    past_t = batch["past_translation"]
    cur = batch["vertices"]
    prev = cur - batch["velocities"] / 30.0
    goal_rot = past_r[:, -1].clone()
    goal_rot[:, 0] = rot6d_to_rotmat(batch["goal_root"][:, :6])
    eye = torch.eye(3).expand(len(cur), 3, 3)
    goal = GoalContext(rotations=goal_rot, translation=batch["goal_root"][:, 6:],
                       vertices=cur + batch["goal_offsets"],
                       hand=cur[:, hand] + batch["hand_to_goal"], bps=batch["goal_bps"],
                       frame=eye, object_centre=torch.zeros(len(cur), 3))
    return past_r, past_t, prev, cur, goal


def errors(pred_v, pred_r, pred_t, batch, hand, feet) -> dict[str, float]:
    gt_v = batch["target_vertices"][:, :HORIZON]
    gt_r = batch["current_rotations"][:, None] @ batch["target_rotations"][:, :HORIZON]
    gt_t = batch["past_translation"][:, -1:] + batch["target_translation"][:, :HORIZON]
    err = (pred_v - gt_v).norm(dim=-1)
    out = {"v2v_body_cm": float(err.mean()) * 100, "v2v_hand_cm": float(err[..., hand].mean())
           * 100, "v2v_feet_cm": float(err[..., feet].mean()) * 100,
           "translation_cm": float((pred_t - gt_t).norm(dim=-1).mean()) * 100}
    out["pose_deg"] = rotation_error(pred_r, gt_r) if pred_r is not None else float("nan")
    return out


def evaluate(model: MotionModel | None, windows: MNetWindowDataset, indices: list[int], body,
             mode: str = "net") -> dict[str, float]:
    hand = region_positions(body, body.regions.right_hand_sample)
    feet = region_positions(body, torch.cat([body.regions.right_foot, body.regions.left_foot]))
    sums: dict[str, float] = {}
    count = 0
    for s in range(0, len(indices), 128):
        batch = windows.__getitems__(indices[s:s + 128])
        n = len(batch["shape"])
        if mode == "net":
            past_r, past_t, prev, cur, goal = window_history(batch, hand)
            r, t, v = predict_frames(model, past_r, past_t, prev, cur, batch["shape"], goal,
                                     HORIZON)
        elif mode == "still":
            r = batch["current_rotations"][:, None].expand(-1, HORIZON, -1, -1, -1)
            t = batch["past_translation"][:, -1:].expand(-1, HORIZON, -1)
            v = batch["vertices"][:, None].expand(-1, HORIZON, -1, -1)
        else:  # constant velocity
            k = torch.arange(1, HORIZON + 1, dtype=torch.float32)
            v = batch["vertices"][:, None] + k[:, None, None] * batch["velocities"][:, None] / 30
            dt = batch["past_translation"][:, -1] - batch["past_translation"][:, -2]
            t = batch["past_translation"][:, -1:] + k[:, None] * dt[:, None]
            r = None
        for key, value in errors(v, r, t, batch, hand, feet).items():
            sums[key] = sums.get(key, 0.0) + value * n
        count += n
    return {k: v / count for k, v in sums.items()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, required=True, help="folder of motion sequences")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--epochs", type=int, default=4)
    p.add_argument("--max-steps", type=int, default=40, help="steps per epoch")
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--width", type=int, default=128)
    p.add_argument("--frame-width", type=int, default=64)
    p.add_argument("--max-windows", type=int, default=1024, help="validation windows")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    body = create_body("anny")
    feats = MNetFeatureConfig()
    build_mnet_features(args.data, args.out / "features", body, feats, progress=False)
    val = MNetWindowDataset(args.out / "features", "validation", feats, body)
    count = min(len(val), args.max_windows)
    indices = torch.linspace(0, len(val) - 1, count).round().long().unique().tolist()
    rows = {"still": evaluate(None, val, indices, body, "still"),
            "constant velocity": evaluate(None, val, indices, body, "velocity")}
    for frames in (1, 5, 10):
        config = MNetTrainConfig(
            model=MNetConfig(width=args.width, blocks=2, frame_width=args.frame_width,
                             future_frames=frames, dropout=0.0),
            train=TrainConfig(epochs=args.epochs, batch_size=args.batch_size,
                              max_steps_per_epoch=args.max_steps, progress=False,
                              tensorboard=False, seed=args.seed, early_stop_patience=1000),
            features=feats)
        clock = time.perf_counter()
        train_mnet(args.data, args.out / f"frames{frames}", config,
                   features_dir=args.out / "features", resume=False, body=body)
        seconds = time.perf_counter() - clock
        model = MotionModel.load(args.out / f"frames{frames}" / "checkpoints" / "best.pt",
                                 body=body)
        rows[f"MNet, {frames} frame(s)/step"] = {**evaluate(model, val, indices, body),
                                                 "train_s": seconds}
    keys = ["v2v_body_cm", "v2v_hand_cm", "v2v_feet_cm", "pose_deg", "translation_cm"]
    print(f"validation windows: {len(indices)} of {len(val)}; horizon {HORIZON} frames; "
          f"{args.epochs} epochs x {args.max_steps} steps of {args.batch_size}, width "
          f"{args.width}")
    print(f"{'':28s}" + "".join(f"{k:>16s}" for k in keys))
    for name, row in rows.items():
        print(f"{name:28s}" + "".join(f"{row[k]:16.2f}" for k in keys))
    (args.out / "ablation.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
