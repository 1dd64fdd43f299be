"""GNet timings on the CPU: time per refined grasp at batch 1 and 32, per stage.

    python benchmarks/bench_gnet.py [--weights PATH] [--threads 1] [--solver lm|adam]
        [--iterations 200]

Stages: ``decode`` (BPS of the placed object + GNet's decoder), ``refine`` (the GNet
refinement, its default 200 Adam steps) and their sum, per call and per grasp. Batch 32 is one
object sampled 32 times (the API's usual call); ``mixed 32`` is 32 grasps of 8 different
objects (the evaluation's batches). Without ``--weights`` a default-size GNet with random
weights is timed: the cost does not depend on the weights, only the refinement's early
behaviour may.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import torch
from _timing import median_seconds

from goalgrasp.body import create_body
from goalgrasp.goal_grasp import GoalGraspModel
from goalgrasp.models import Checkpoint, GNet, GNetConfig
from goalgrasp.objects import BPSBasis, builtin_object, place_object
from goalgrasp.refine import GNetRefineConfig
from goalgrasp.train.checkpoint import save_checkpoint


def _random_model(body) -> GoalGraspModel:
    torch.manual_seed(0)
    net = GNet(GNetConfig(num_joints=body.num_joints, shape_dim=body.shape_dim))
    bps = BPSBasis.create()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "gnet.pt"
        save_checkpoint(path, Checkpoint(kind="gnet", model_config=net.config.to_dict(),
                                         model_state=net.state_dict(), body_model=body.name,
                                         regions=body.regions.to_dict(),
                                         bps_points=bps.to_tensor()))
        return GoalGraspModel.load(path, body=body)


def _time(fn, repeats: int) -> float:
    return median_seconds(fn, repeats, warmup=False)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--weights", type=Path, default=None)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--iterations", type=int, default=200, help="Adam steps (--solver adam)")
    p.add_argument("--solver", choices=["lm", "adam"], default="lm")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--nearest", choices=["exact", "grid"], default="exact",
                   help="refinement's nearest points: exact surface or SDF grid")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    body = create_body("anny")
    model = (GoalGraspModel.load(args.weights, body=body) if args.weights
             else _random_model(body))
    model.nearest = args.nearest
    cfg = GNetRefineConfig(solver=args.solver, iterations=args.iterations)
    names = ["mug", "bottle", "bowl", "box", "sphere", "cylinder", "wineglass", "banana"]
    objects = [builtin_object(n) for n in names]
    for obj in objects:
        model.refine_surface(obj)  # build the surfaces once, as a long-lived model does
    pose = torch.as_tensor(place_object(objects[0], (0.6, 0.0, 0.8), 0.3).pose)
    print(f"GNet {sum(q.numel() for q in model.net.parameters()) / 1e6:.2f} M parameters, "
          f"{args.threads} thread(s), {args.solver} refinement"
          f"{f' ({args.iterations} iterations)' if args.solver == 'adam' else ''}, "
          f"{args.nearest} nearest points")
    print(f"{'batch':>9s} {'decode ms':>10s} {'refine ms':>10s} {'total ms':>10s} "
          f"{'per grasp ms':>13s}")
    for label, batch, mixed in (("1", 1, False), ("32", 32, False), ("mixed 32", 32, True)):
        objs = [objects[i % len(objects)] if mixed else objects[0] for i in range(batch)]
        args_ = (objs, pose.expand(batch, 4, 4), body.default_shape(batch),
                 torch.tensor([[1.0, 0.0]]).expand(batch, 2))
        decode = _time(lambda a=args_: model.sample_batch(*a, refine=False), args.repeats)
        total = _time(lambda a=args_: model.sample_batch(*a, refine=True, refine_config=cfg),
                      max(1, args.repeats - 2))
        print(f"{label:>9s} {decode * 1e3:10.1f} {(total - decode) * 1e3:10.1f} "
              f"{total * 1e3:10.1f} {total * 1e3 / batch:13.1f}")


if __name__ == "__main__":
    main()
