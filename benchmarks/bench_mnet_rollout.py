"""The cost of MNet roll-out training (scheduled sampling, issue 15) on the CPU.

Data: ``--sequences`` synthetic motions of ``--frames`` frames written to a temporary folder
(a standing default-shape body gliding 1 m forward while its joints sway, a sphere at its
right hand in the last frame; one in four is a validation sequence; not real walks: the cost
of a step does not depend on the motion). The network is the default-size MNet (contacts on,
untrained, its output statistics measured on the windows), batch ``--batch``. Measured in one
run, medians over ``--repeats`` after a warm-up:

* assembling a batch of windows (input noise and contacts on, as new runs): K = 1 (teacher
  forcing) and K = ``--steps`` (the roll-out truth added);
* one optimiser step (loss, backward, Adam): a teacher-forced batch and a rolled-out one
  (``--steps`` network steps of 10 frames);
* the validation roll-out of ``--val-sequences`` sequences over 2 s.

    python benchmarks/bench_mnet_rollout.py [--threads 1] [--batch 64] [--steps 3]
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import numpy as np
import roma
import torch
from _timing import median_seconds

from goalgrasp.body import create_body, standing_pose
from goalgrasp.data import Sequence, save_sequence
from goalgrasp.data.mnet_set import MNetInputNoise, MNetWindowDataset, build_mnet_features
from goalgrasp.features import MNetFeatureConfig
from goalgrasp.models.mnet import MNetConfig
from goalgrasp.objects import builtin_object, place_object
from goalgrasp.train.mnet import MNetLossConfig, MNetTask, build_mnet, output_statistics
from goalgrasp.train.mnet_rollout import MNetRolloutTraining, RolloutValidation


def glide(body, seed: int, frames: int) -> Sequence:
    """A default body gliding 1 m forward over ``frames`` frames, its joints swaying."""
    gen = torch.Generator().manual_seed(seed)
    shape = body.default_shape()
    heading = float(torch.rand(1, generator=gen)) * 2 * math.pi
    rot, trans = standing_pose(body, shape, torch.zeros(1, 2), torch.tensor([heading]))
    rot, trans = rot.repeat(frames, 1, 1, 1), trans.repeat(frames, 1)
    axes = torch.randn(body.num_joints - 1, 3, generator=gen)
    t = torch.arange(frames, dtype=torch.float32)[:, None, None]
    rot[:, 1:] = rot[:, 1:] @ roma.rotvec_to_rotmat(0.05 * torch.sin(0.3 * t) * axes)
    forward = torch.tensor([math.cos(heading), math.sin(heading), 0.0])
    trans = trans + (t[:, 0] / frames) * forward
    hand = body(rot[-1:], trans[-1:], shape, body.regions.right_hand_sample).vertices[0]
    obj = builtin_object("sphere")
    centre = hand.mean(0) + 0.05 * forward
    placed = place_object(obj, [float(centre[0]), float(centre[1]), float(centre[2]) - 0.05],
                          0.0)
    return Sequence(fps=30, body_model=body.name, shape=shape[0], rotations=rot,
                    translation=trans, object_source=obj.source, object_name=obj.name,
                    object_pose=np.repeat(placed.pose[None], frames, 0),
                    grasp_frame=frames - 1, split="validation" if seed % 4 == 3 else "train")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--steps", type=int, default=3)
    parser.add_argument("--sequences", type=int, default=24)
    parser.add_argument("--frames", type=int, default=90)
    parser.add_argument("--val-sequences", type=int, default=6)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    body = create_body("anny")
    feats = MNetFeatureConfig(contacts=True)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for i in range(args.sequences):
            seq = glide(body, i, args.frames)
            (root / "m" / seq.split).mkdir(parents=True, exist_ok=True)
            save_sequence(root / "m" / seq.split / f"s{i:03d}.npz", seq)
        build_mnet_features(root / "m", root / "f", body, feats, progress=False)
        noise = MNetInputNoise()
        plain = MNetWindowDataset(root / "f", "train", feats, body, noise=noise)
        rolled = MNetWindowDataset(root / "f", "train", feats, body, noise=noise,
                                   rollout_steps=args.steps)
        val = MNetWindowDataset(root / "f", "validation", feats, body)
        gen = torch.Generator().manual_seed(0)
        order = torch.randperm(len(plain), generator=gen)[:args.batch].tolist()
        torch.manual_seed(0)
        net = build_mnet(body, plain.bps().n_points, MNetConfig(), feats)
        net.init_output(*output_statistics(plain, 10, 512))
        cpu = torch.device("cpu")
        ro = MNetRolloutTraining(steps=args.steps, share=1.0, start_epoch=0, ramp_epochs=0)
        teacher = MNetTask(body, MNetLossConfig(), cpu)
        rolling = MNetTask(body, MNetLossConfig(), cpu, rollout=ro, features=feats)
        opt = torch.optim.Adam(net.parameters(), lr=1e-4)
        batch_plain, batch_rolled = plain.__getitems__(order), rolled.__getitems__(order)
        valid = batch_rolled["rollout_valid"].float().mean(0).tolist()

        def step(task, batch):
            loss, _ = task.loss(net, batch, 0)
            opt.zero_grad()
            loss.backward()
            opt.step()

        a1 = median_seconds(lambda: plain.__getitems__(order), args.repeats)
        ak = median_seconds(lambda: rolled.__getitems__(order), args.repeats)
        s1 = median_seconds(lambda: step(teacher, batch_plain), args.repeats)
        sk = median_seconds(lambda: step(rolling, batch_rolled), args.repeats)
        net.eval()
        check = RolloutValidation(val, val.bps(), feats, args.val_sequences, 2.0)
        with torch.no_grad():
            v = median_seconds(lambda: check(net, body), max(1, args.repeats // 2))
    print(f"threads {args.threads}, batch {args.batch}, K = {args.steps}, default MNet "
          f"({net.num_parameters() / 1e6:.1f} M parameters); rows valid per later step: "
          + ", ".join(f"{x:.2f}" for x in valid))
    print(f"assemble a batch:  K=1 {a1 * 1e3:7.0f} ms   K={args.steps} {ak * 1e3:7.0f} ms  "
          f"({ak / a1:.2f}x)")
    print(f"optimiser step:    K=1 {s1 * 1e3:7.0f} ms   K={args.steps} {sk * 1e3:7.0f} ms  "
          f"({sk / s1:.2f}x)")
    print(f"validation roll-out, {len(check.files)} sequences x 2 s: {v * 1e3:.0f} ms")


if __name__ == "__main__":
    main()
