"""Training MNet: losses (DESIGN §7), the task for the generic trainer, ``train_mnet`` and its
command line.

Losses on a batch of windows (current body frame, meters; weights in :class:`MNetLossConfig`),
over the F frames the network predicts: L1 on the body-sample vertices of the predicted poses
(composed with the current pose, skinned with the true shape, only those vertices), L1 on the
right-hand-sample ones, MSE on the rotation matrices of the pose change, L1 on the root
translation change, L1 on the predicted vertex offsets, L1 on the predicted hand-to-goal
change weighted by ``exp(-5 |d_gt|)`` (the future hand-to-goal distance), and the foot-ground
term: on the foot vertices of the body sample that are near the ground in the truth (below
``foot_near``), the L1 of their height weighted by ``exp(-foot_attention * z_gt)`` (the closer
to the ground, the more), plus the depth of any predicted foot vertex below the ground.

The output layer starts at the training targets' mean and scale (``MNet.init_output``).

Validation (F predicted frames, mean over frames and windows): ``vertex_error`` (body-sample
V2V, cm; the early-stopping metric), ``hand_vertex_error`` and ``feet_vertex_error`` (cm),
``translation_error`` (root, cm), ``rotation_error`` (mean joint geodesic angle, degrees),
``hand_offset_error`` (cm, attention-weighted L1 like the loss) and ``loss``.

Command line (also what ``torchrun`` launches)::

    python -m goalgrasp.train.mnet --data DIR --out DIR [--epochs N] [--batch-size B] ...
    torchrun --nproc_per_node 2 -m goalgrasp.train.mnet --data DIR --out DIR
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import roma
import torch

from goalgrasp.body import BodyModel, create_body
from goalgrasp.data.mnet_set import MNetWindowDataset, build_mnet_features, collate_windows
from goalgrasp.features import (
    MNetFeatureConfig,
    WindowInputs,
    interaction_attention,
    region_positions,
    repeat_rest,
)
from goalgrasp.models.mnet import MNet, MNetConfig
from goalgrasp.rotations import rotmat_to_6d
from goalgrasp.train.command import (
    add_data_arguments,
    add_run_arguments,
    run_training,
    train_config_from_args,
)
from goalgrasp.train.distributed import (
    DistributedContext,
    barrier,
    setup_distributed,
)
from goalgrasp.train.loop import TrainConfig, Trainer, TrainResult

__all__ = ["MNetLossConfig", "MNetTask", "MNetTrainConfig", "add_mnet_arguments",
           "build_parser", "build_mnet", "config_from_args", "main", "output_statistics",
           "run_from_args", "train_mnet"]


@dataclass
class MNetLossConfig:
    """Loss weights."""

    vertices: float = 5.0
    """L1 on the body-sample vertices of the predicted poses."""
    hand_vertices: float = 5.0
    """L1 on the right-hand-sample vertices."""
    rotations: float = 10.0
    """MSE on the rotation matrices of the pose change."""
    translation: float = 5.0
    """L1 on the root translation change."""
    vertex_offsets: float = 5.0
    """L1 on the predicted vertex offsets."""
    hand_offsets: float = 5.0
    """Attention-weighted L1 on the predicted hand-to-goal change."""
    feet: float = 5.0
    """Foot-ground term."""
    attention: float = 5.0
    """w of the hand attention exp(-w |d|), per meter."""
    foot_near: float = 0.05
    """Foot vertices below this true height (meters) enter the foot-ground term."""
    foot_attention: float = 50.0
    """Their weight exp(-foot_attention * z_gt), per meter."""


@dataclass
class MNetTrainConfig:
    """Everything ``train_mnet`` needs; saved with each checkpoint."""

    model: MNetConfig = field(default_factory=MNetConfig)
    loss: MNetLossConfig = field(default_factory=MNetLossConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    features: MNetFeatureConfig = field(default_factory=MNetFeatureConfig)
    body_model: str = "anny"
    """Body backend the data was made for."""
    device: str | None = None
    """"cpu", "cuda" or None (CUDA when available)."""
    output_stat_windows: int = 8192
    """Training windows the output mean and scale are measured on."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class MNetTask:
    """MNet's losses and validation metrics (module docstring) for :class:`Trainer`.

    Args:
        body: the body backend (its ``regions`` name the vertices); moved to ``device``.
        loss: loss weights.
        device: where batches live.
    """

    def __init__(self, body: BodyModel, loss: MNetLossConfig, device: torch.device) -> None:
        self.body = body.to(device)
        self.cfg = loss
        self.ids = body.regions.body_sample.to(device)
        self.hand = region_positions(body, body.regions.right_hand_sample).to(device)
        feet = torch.cat([body.regions.right_foot, body.regions.left_foot])
        self.feet = region_positions(body, feet).to(device)
        if len(self.feet) == 0:
            raise ValueError("the body sample holds no foot vertex; the foot-ground term needs "
                             "some (regions.py BODY_SAMPLE_COUNTS).")

    def predict(self, model, batch: dict[str, torch.Tensor]):
        """The network's output, the predicted future rotations (B, F, J, 3, 3) and root
        positions (B, F, 3) in the current frame, and their skinned vertices (B, F, N, 3)."""
        out = model(WindowInputs.from_dict(batch))
        batch_size, frames = out.translation.shape[:2]
        rot = batch["current_rotations"][:, None] @ out.rotations
        trans = batch["past_translation"][:, -1:] + out.translation
        with torch.no_grad():
            rest = repeat_rest(self.body.rest(batch["shape"], self.ids), frames)
        verts = self.body.pose(rest, rot.flatten(0, 1), trans.flatten(0, 1)).vertices
        return out, rot, trans, verts.reshape(batch_size, frames, -1, 3)

    def _terms(self, model, batch) -> dict[str, torch.Tensor]:
        c = self.cfg
        out, rot, trans, verts = self.predict(model, batch)
        frames = out.translation.shape[1]
        gt_v = batch["target_vertices"][:, :frames]
        gt_rot = batch["target_rotations"][:, :frames]
        gt_dt = batch["target_translation"][:, :frames]
        gt_hand_goal = batch["target_hand_goal"][:, :frames]
        gt_change = gt_hand_goal - batch["hand_to_goal"][:, None]
        gt_off = gt_v - batch["vertices"][:, None]
        weight = interaction_attention(gt_hand_goal.norm(dim=-1, keepdim=True), c.attention)
        z_gt, z = gt_v[..., self.feet, 2], verts[..., self.feet, 2]
        near = interaction_attention(z_gt.clamp_min(0.0), c.foot_attention) * (z_gt < c.foot_near)
        feet = ((near * (z - z_gt).abs()).sum() / near.sum().clamp_min(1.0)
                + torch.relu(-z).mean())
        err = (verts - gt_v).norm(dim=-1)
        return {
            "vertices": (verts - gt_v).abs().mean(),
            "hand_vertices": (verts[..., self.hand, :] - gt_v[..., self.hand, :]).abs().mean(),
            "rotations": ((out.rotations - gt_rot) ** 2).mean(),
            "translation": (out.translation - gt_dt).abs().mean(),
            "vertex_offsets": (out.vertex_offsets - gt_off).abs().mean(),
            "hand_offsets": (weight * (out.hand_offsets - gt_change).abs()).mean(),
            "feet": feet,
            "_v2v": err.mean(dim=(1, 2)),
            "_hand_v2v": err[..., self.hand].mean(dim=(1, 2)),
            "_feet_v2v": err[..., self.feet].mean(dim=(1, 2)),
            "_t": (out.translation - gt_dt).norm(dim=-1).mean(1),
            "_rot": torch.rad2deg(roma.rotmat_geodesic_distance(out.rotations, gt_rot))
            .mean(dim=(1, 2)),
        }

    def _total(self, terms: dict[str, torch.Tensor]) -> torch.Tensor:
        c = self.cfg
        return (c.vertices * terms["vertices"] + c.hand_vertices * terms["hand_vertices"]
                + c.rotations * terms["rotations"] + c.translation * terms["translation"]
                + c.vertex_offsets * terms["vertex_offsets"]
                + c.hand_offsets * terms["hand_offsets"] + c.feet * terms["feet"])

    def loss(self, model, batch, epoch):
        terms = self._terms(model, batch)
        return self._total(terms), {k: float(v.detach()) for k, v in terms.items()
                                    if not k.startswith("_")}

    def validate(self, model, loader) -> dict[str, float]:
        sums: dict[str, float] = {}
        count = 0
        for batch in loader:
            batch = {k: v.to(self.ids.device) for k, v in batch.items()}
            terms = self._terms(model, batch)
            n = batch["shape"].shape[0]
            values = {
                "vertex_error": float(terms["_v2v"].sum()) * 100.0,
                "hand_vertex_error": float(terms["_hand_v2v"].sum()) * 100.0,
                "feet_vertex_error": float(terms["_feet_v2v"].sum()) * 100.0,
                "translation_error": float(terms["_t"].sum()) * 100.0,
                "rotation_error": float(terms["_rot"].sum()),
                "hand_offset_error": float(terms["hand_offsets"]) * 100.0 * n,
                "loss": float(self._total(terms)) * n,
            }
            for k, v in values.items():
                sums[k] = sums.get(k, 0.0) + v
            count += n
        return {k: v / max(1, count) for k, v in sums.items()}


@torch.no_grad()
def output_statistics(dataset: MNetWindowDataset, frames: int, windows: int, seed: int = 0,
                      batch: int = 512) -> tuple[torch.Tensor, torch.Tensor]:
    """(F, frame_out) mean and standard deviation of the packed targets
    (:meth:`MNet.pack_targets`) over up to ``windows`` training windows drawn with ``seed``."""
    gen = torch.Generator().manual_seed(seed)
    order = torch.randperm(len(dataset), generator=gen)[:windows].sort().values.tolist()
    total, square, n = 0.0, 0.0, 0
    for s in range(0, len(order), batch):
        b = dataset.__getitems__(order[s:s + batch])
        packed = MNet.pack_targets(
            rotmat_to_6d(b["target_rotations"][:, :frames]), b["target_translation"][:, :frames],
            b["target_vertices"][:, :frames] - b["vertices"][:, None],
            b["target_hand_goal"][:, :frames] - b["hand_to_goal"][:, None]).double()
        total = total + packed.sum(0)
        square = square + (packed ** 2).sum(0)
        n += packed.shape[0]
    mean = total / n
    std = (square / n - mean ** 2).clamp_min(0.0).sqrt()
    return mean.float(), std.float()


def build_mnet(body: BodyModel, bps_points: int, model: MNetConfig,
               features: MNetFeatureConfig) -> MNet:
    """An MNet sized for ``body``, the BPS and the window settings (``model``'s sizes that
    follow from them are replaced)."""
    if not 1 <= model.future_frames <= features.future_frames:
        raise ValueError(f"model.future_frames must be in 1..{features.future_frames} (the "
                         f"windows' future_frames), got {model.future_frames}.")
    regions = body.regions
    cfg = dataclasses.replace(
        model, num_joints=body.num_joints, shape_dim=body.shape_dim,
        n_body_vertices=len(regions.body_sample), n_hand_vertices=len(regions.right_hand_sample),
        n_bps=bps_points, past_frames=features.past_frames, goal_body=features.goal_body)
    return MNet(cfg)


def train_mnet(
    data_dir: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    config: MNetTrainConfig | None = None,
    *,
    features_dir: str | os.PathLike[str] | None = None,
    gso_dir: str | os.PathLike[str] | None = None,
    resume: bool = True,
    body: BodyModel | None = None,
    ctx: DistributedContext | None = None,
) -> TrainResult:
    """Build or reuse the window shards of ``data_dir``, then train MNet into ``out_dir``.

    Args:
        data_dir: folder of motion sequence files (searched recursively), e.g.
            ``CORPUS/motions``.
        out_dir: output: ``checkpoints/{latest,best}.pt``, ``logs/``, ``history.json`` and,
            unless ``features_dir`` is given, ``features/``.
        config: model, loss, training and window settings.
        features_dir: where the shards live (reused and brought up to date).
        gso_dir: GSO object folder for ``gso:`` objects.
        resume: continue from ``checkpoints/latest.pt`` when it exists.
        body: the body model (default: ``create_body(config.body_model)``).
        ctx: distributed context (default: :func:`setup_distributed` from the environment).
    Returns:
        The trainer's :class:`~goalgrasp.train.loop.TrainResult`.
    Raises:
        ValueError: no usable motion, or no validation split (the corpus must hold both).
    """
    config = config or MNetTrainConfig()
    ctx = ctx or setup_distributed(config.device)
    out = Path(out_dir)
    body = body or create_body(config.body_model)
    if body.name != config.body_model:
        raise ValueError(f"body is {body.name!r} but config.body_model is "
                         f"{config.body_model!r}; make them agree.")
    feats = Path(features_dir) if features_dir is not None else out / "features"
    if ctx.is_main:
        build_mnet_features(data_dir, feats, body, config.features, gso_dir=gso_dir,
                            progress=config.train.progress)
    barrier(ctx)
    train_set = MNetWindowDataset(feats, "train", config.features, body)
    val_set = MNetWindowDataset(feats, "validation", config.features, body)
    bps = train_set.bps()
    torch.manual_seed(config.train.seed)
    model = build_mnet(body, bps.n_points, config.model, config.features)
    model.init_output(*output_statistics(train_set, model.config.future_frames,
                                         config.output_stat_windows, config.train.seed))
    meta = {"kind": "mnet", "model_config": model.config.to_dict(), "body_model": body.name,
            "regions": body.regions.to_dict(), "bps_points": bps.to_tensor(),
            "bps_radius": float(bps.radius),
            "extra": {"features": config.features.to_dict(),
                      "loss": dataclasses.asdict(config.loss),
                      "frame": "body", "rig": getattr(body, "rig", None)}}
    task = MNetTask(body, config.loss, ctx.device)
    trainer = Trainer(model=model, task=task, train_set=train_set, val_set=val_set,
                      out_dir=out, config=config.train, checkpoint_meta=meta, ctx=ctx,
                      collate=collate_windows)
    return trainer.fit(resume=resume)


def add_mnet_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the MNet training options to ``p`` (this module's command line and the
    ``goalgrasp train mnet`` subcommand); returns ``p``."""
    d, f = MNetConfig(), MNetFeatureConfig()
    add_data_arguments(p, "folder of motion .npz files")
    p.add_argument("--width", type=int, default=d.width)
    p.add_argument("--blocks", type=int, default=d.blocks)
    p.add_argument("--frame-width", type=int, default=d.frame_width)
    p.add_argument("--future-frames", type=int, default=d.future_frames, choices=[1, 5, 10],
                   help="frames predicted per step")
    p.add_argument("--dropout", type=float, default=d.dropout)
    p.add_argument("--stride", type=int, default=f.stride, help="frames between windows")
    p.add_argument("--no-goal-body", action="store_true",
                   help="leave the goal body out of the input (the paper's inputs only)")
    add_run_arguments(p)
    return p


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m goalgrasp.train.mnet``."""
    return add_mnet_arguments(argparse.ArgumentParser(
        prog="python -m goalgrasp.train.mnet",
        description="Train MNet on a folder of approach-and-grasp motion sequences."))


def config_from_args(args: argparse.Namespace) -> MNetTrainConfig:
    """An :class:`MNetTrainConfig` from :func:`build_parser`'s arguments."""
    return MNetTrainConfig(
        model=MNetConfig(width=args.width, blocks=args.blocks, frame_width=args.frame_width,
                         future_frames=args.future_frames, dropout=args.dropout),
        train=train_config_from_args(args),
        features=MNetFeatureConfig(stride=args.stride, goal_body=not args.no_goal_body),
        device=args.device,
    )


def run_from_args(args: argparse.Namespace) -> int:
    """Train from parsed :func:`add_mnet_arguments` options; returns the exit code (2 with a
    one-line message on stderr for a usage or data error)."""
    return run_training(args, "mnet", "MNet", lambda ctx: train_mnet(
        args.data, args.out, config_from_args(args), features_dir=args.features,
        gso_dir=args.gso_dir, resume=not args.no_resume, ctx=ctx))


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m goalgrasp.train.mnet``; returns the exit code."""
    return run_from_args(build_parser().parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
