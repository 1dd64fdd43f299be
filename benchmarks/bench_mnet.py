"""MNet roll-out and refinement time per motion at batch 1 and 16 (DESIGN §10: batch
everything).

Scene: a mug on a 0.75 m table, bodies standing 1.5 m away facing it, each with a goal pose
0.45 m in front of the mug. The roll-out runs to its cap (reaching and giving up switched
off) so every batch does the same number of steps. Per batch size: the roll-out's seconds
per motion and per network step, and the stages of one step (window features, network,
skinning, and the hand-object query for all new frames, which the roll-out itself only makes
near the goal); the MNet refinement's seconds per motion; and the ratio batch-1 / batch-16
time per motion (the batching gain).

    python benchmarks/bench_mnet.py [--checkpoint runs/mnet/checkpoints/best.pt]
        [--seconds 4] [--threads 1]

Without a checkpoint the default-size MNet is timed untrained, its output set to a glide
forward at 1 m/s (the cost of a step does not depend on the weights; the glide brings the
hands past their goals so that the refinement has a realistic approach).
"""

from __future__ import annotations

import argparse
import math
import time

import torch

from goalgrasp.body import create_body, standing_pose
from goalgrasp.features import (
    MNetFeatureConfig,
    goal_context,
    repeat_rest,
    window_inputs,
)
from goalgrasp.models.mnet import MNetConfig
from goalgrasp.objects import (
    BPSBasis,
    ObjectSurface,
    PosedSurfaces,
    builtin_object,
    place_object,
)
from goalgrasp.refine.mnet_refine import refine_motions
from goalgrasp.rollout import MotionModel, RolloutConfig, rollout
from goalgrasp.train.mnet import build_mnet


def scene(model: MotionModel, batch: int):
    body = model.body
    obj = builtin_object("mug")
    placed = place_object(obj, (0.0, 0.0, 0.75), 0.0)
    centre = torch.as_tensor(placed.centre, dtype=torch.float32)
    angle = torch.linspace(0, 2 * math.pi, batch + 1)[:batch]
    direction = torch.stack([torch.cos(angle), torch.sin(angle)], 1)
    shape = body.default_shape(batch)
    start_r, start_t = standing_pose(body, shape, -1.5 * direction, angle)
    goal_r, goal_t = standing_pose(body, shape, -0.45 * direction, angle)
    goal = goal_context(body, goal_r, goal_t, shape, centre.expand(batch, 3).contiguous(),
                        model.bps)
    surface = ObjectSurface.from_object(obj)
    poses = torch.as_tensor(placed.pose).expand(batch, 4, 4)
    return start_r, start_t, shape, goal, [surface] * batch, poses, goal_r, goal_t


def step_stages(model: MotionModel, start_r, start_t, shape, goal, surfaces, poses
                ) -> dict[str, float]:
    """Seconds of one roll-out step's stages for the batch."""
    body, feats = model.body, model.features
    p = feats.past_frames
    rest = body.rest(shape, body.regions.body_sample)
    verts = body.pose(rest, start_r, start_t).vertices
    times = {}
    with torch.no_grad():
        clock = time.perf_counter()
        inputs, R, _ = window_inputs(start_r[:, None].expand(-1, p, -1, -1, -1),
                                     start_t[:, None].expand(-1, p, -1), verts, verts, shape,
                                     goal, model.hand, feats)
        times["features"] = time.perf_counter() - clock
        clock = time.perf_counter()
        out = model.net(inputs)
        times["network"] = time.perf_counter() - clock
        clock = time.perf_counter()
        frames = out.translation.shape[1]
        new_r = start_r[:, None] @ out.rotations
        new_t = start_t[:, None] + out.translation @ R.transpose(1, 2)
        new_v = body.pose(repeat_rest(rest, frames), new_r.flatten(0, 1), new_t.flatten(0, 1)
                          ).vertices
        times["skinning"] = time.perf_counter() - clock
        clock = time.perf_counter()
        hand = new_v.reshape(len(shape), frames, -1, 3)[:, :, model.hand]
        PosedSurfaces(surfaces, poses).signed_distance(hand.flatten(1, 2))
        times["object query (all new frames)"] = time.perf_counter() - clock
    return times


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", default=None, help="an MNet checkpoint (default: untrained)")
    p.add_argument("--seconds", type=float, default=4.0, help="roll-out length (cap)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--repeats", type=int, default=2)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    body = create_body("anny")
    if args.checkpoint:
        model = MotionModel.load(args.checkpoint, body=body)
    else:
        feats = MNetFeatureConfig()
        torch.manual_seed(0)
        net = build_mnet(body, feats.bps_points, MNetConfig(), feats)
        with torch.no_grad():  # untrained: at rest except a 1 m/s glide forward
            net.head.weight.zero_()
            net.out_mean[:, body.num_joints * 6] = torch.arange(1, 11) / 30.0
        model = MotionModel(net, body, BPSBasis.create(feats.bps_points), feats)
    print(f"MNet: {model.net.num_parameters() / 1e6:.2f} M parameters, "
          f"{model.net.config.future_frames} frames per step; threads {args.threads}; "
          f"roll-out cap {args.seconds} s")
    config = RolloutConfig(max_seconds=args.seconds, goal_distance=-1.0, retreat_distance=None,
                           stall_seconds=None)
    per_motion = {}
    for batch in (1, 16):
        start_r, start_t, shape, goal, surfaces, poses, goal_r, goal_t = scene(model, batch)
        stages = step_stages(model, start_r, start_t, shape, goal, surfaces, poses)
        best = math.inf
        for _ in range(args.repeats):
            clock = time.perf_counter()
            res = rollout(model, start_r, start_t, shape, goal, surfaces, poses, config)
            best = min(best, time.perf_counter() - clock)
        steps = int(res.steps.max())
        clock = time.perf_counter()
        ref = refine_motions(body, res.rotations, res.translation, res.lengths, shape, goal_r,
                             goal_t)
        refine_s = time.perf_counter() - clock
        per_motion[batch] = (best / batch, refine_s / batch)
        print(f"batch {batch:2d}: roll-out {best:.3f} s ({steps} steps, "
              f"{int(res.lengths.max())} frames) = {best / batch:.4f} s/motion, "
              f"{best / steps * 1000:.1f} ms/step; one step: "
              + ", ".join(f"{k} {v * 1000:.1f} ms" for k, v in stages.items())
              + f"; refinement {refine_s:.2f} s = {refine_s / batch:.3f} s/motion "
              f"({int(ref.path_frames.max())} path frames)")
    r1, r16 = per_motion[1], per_motion[16]
    print(f"batching gain (time per motion, batch 1 / batch 16): roll-out {r1[0] / r16[0]:.1f}x, "
          f"refinement {r1[1] / r16[1]:.1f}x")


if __name__ == "__main__":
    main()
