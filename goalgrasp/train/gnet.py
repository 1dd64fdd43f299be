"""Training GNet: losses (DESIGN §7), the task for the generic trainer, ``train_gnet`` and its
command (:data:`GNET_COMMAND`).

Losses on a batch (approach frame, meters; weights in :class:`GNetLossConfig`): L1 on the
body-sample vertices of the decoded pose (skinned with the true shape, only those vertices),
L1 on the right-hand-sample vertices, MSE on the rotation matrices, L1 on the root
translation, L1 on the unit head direction, L1 on the right-hand offsets weighted by
``exp(-5 |d_gt|)``, and the KL divergence of the posterior from N(0, I) (summed over the
latent, averaged over the batch), its weight ramped linearly from 0 over
``kl_warmup_epochs``.

The decoder's output layer starts at the training set's mean grasp (``GNet.init_output``).

Validation (posterior mean decoded): ``vertex_error`` (body-sample V2V, cm; the early-stopping
metric), ``hand_vertex_error`` (cm), ``translation_error`` (cm), ``head_error`` (degrees),
``hand_offset_error`` (cm, attention-weighted L1 like the loss), ``kl`` and ``loss``; and
``sample_vertex_error`` (cm): the V2V of a decoded prior sample z ~ N(0, I) (seeded), a
watch on the gap between posterior and prior.

Command line (``goalgrasp train gnet``, or what ``torchrun`` launches)::

    python -m goalgrasp.train.gnet --data DIR --out DIR [--epochs N] [--batch-size B] ...
    torchrun --nproc_per_node 2 -m goalgrasp.train.gnet --data DIR --out DIR
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from typing import Any

import torch

from goalgrasp.body import BodyModel
from goalgrasp.data.gnet_set import (
    GNetFeatureConfig,
    GNetShardDataset,
    build_gnet_features,
    hand_sample_positions,
)
from goalgrasp.features import interaction_attention
from goalgrasp.models.gnet import GNet, GNetConfig
from goalgrasp.rotations import rotmat_to_6d
from goalgrasp.train.command import TrainCommand
from goalgrasp.train.distributed import DistributedContext
from goalgrasp.train.loop import TrainConfig, Trainer, TrainResult
from goalgrasp.train.options import ConfigOption
from goalgrasp.train.prepare import PathLike, checkpoint_meta, prepare_run

__all__ = ["GNET_COMMAND", "GNetLossConfig", "GNetTask", "GNetTrainConfig", "main",
           "train_gnet"]

logger = logging.getLogger(__name__)


@dataclass
class GNetLossConfig:
    """Loss weights and the KL schedule."""

    vertices: float = 5.0
    """L1 on the body-sample vertices."""
    hand_vertices: float = 5.0
    """L1 on the right-hand-sample vertices."""
    rotations: float = 10.0
    """MSE on the joint rotation matrices."""
    translation: float = 1.0
    """L1 on the root translation."""
    head_direction: float = 1.0
    """L1 on the unit head direction."""
    hand_offsets: float = 5.0
    """Attention-weighted L1 on the right-hand offsets."""
    kl: float = 5e-4
    """KL weight after the warm-up."""
    kl_warmup_epochs: int = 5
    """Epochs of the linear KL ramp from 0 (0: full weight from the start)."""
    attention: float = 5.0
    """w of the offset attention exp(-w |d|), per meter."""


@dataclass
class GNetTrainConfig:
    """Everything ``train_gnet`` needs; saved with each checkpoint."""

    model: GNetConfig = field(default_factory=GNetConfig)
    loss: GNetLossConfig = field(default_factory=GNetLossConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    features: GNetFeatureConfig = field(default_factory=GNetFeatureConfig)
    body_model: str = "anny"
    """Body backend the data was made for."""
    device: str | None = None
    """"cpu", "cuda" or None (CUDA when available)."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class GNetTask:
    """GNet's losses and validation metrics (module docstring) for :class:`Trainer`.

    Args:
        body: the body backend (its ``regions`` name the vertices); moved to ``device``.
        loss: loss weights.
    """

    def __init__(self, body: BodyModel, loss: GNetLossConfig, device: torch.device) -> None:
        self.body = body.to(device)
        self.cfg = loss
        self.ids = body.regions.body_sample.to(device)
        self.hand = hand_sample_positions(body).to(device)

    def _kl_weight(self, epoch: int) -> float:
        ramp = self.cfg.kl_warmup_epochs
        return self.cfg.kl * (1.0 if ramp <= 0 else min(1.0, (epoch + 1) / ramp))

    def _terms(self, model, batch, use_mean: bool) -> dict[str, torch.Tensor]:
        out = model(batch["rotations"], batch["translation"], batch["shape"],
                    batch["object_translation"], batch["body_offsets"], batch["body_vertices"],
                    batch["bps"], use_mean=use_mean)
        with torch.no_grad():
            rest = self.body.rest(batch["shape"], self.ids)
        verts = self.body.pose(rest, out.rotations, out.translation).vertices
        gt_v = batch["body_vertices"]
        gt_off = batch["hand_offsets"]
        weight = interaction_attention(gt_off.norm(dim=-1, keepdim=True), self.cfg.attention)
        std = out.std
        kl = 0.5 * (out.mean**2 + std**2 - 1.0 - 2.0 * torch.log(std)).sum(1).mean()
        return {
            "vertices": (verts - gt_v).abs().mean(),
            "hand_vertices": (verts[:, self.hand] - gt_v[:, self.hand]).abs().mean(),
            "rotations": ((out.rotations - batch["rotations"]) ** 2).mean(),
            "translation": (out.translation - batch["translation"]).abs().mean(),
            "head_direction": (out.head_direction - batch["head_direction"]).abs().mean(),
            "hand_offsets": (weight * (out.hand_offsets - gt_off).abs()).mean(),
            "kl": kl,
            "_v2v": (verts - gt_v).norm(dim=-1).mean(1),
            "_hand_v2v": (verts[:, self.hand] - gt_v[:, self.hand]).norm(dim=-1).mean(1),
            "_t": (out.translation - batch["translation"]).norm(dim=-1),
            "_head": torch.rad2deg(torch.acos(
                (out.head_direction * batch["head_direction"]).sum(-1).clamp(-1, 1))),
        }

    def _total(self, terms: dict[str, torch.Tensor], epoch: int) -> torch.Tensor:
        c = self.cfg
        return (c.vertices * terms["vertices"] + c.hand_vertices * terms["hand_vertices"]
                + c.rotations * terms["rotations"] + c.translation * terms["translation"]
                + c.head_direction * terms["head_direction"]
                + c.hand_offsets * terms["hand_offsets"] + self._kl_weight(epoch) * terms["kl"])

    def loss(self, model, batch, epoch):
        terms = self._terms(model, batch, use_mean=False)
        total = self._total(terms, epoch)
        return total, {k: float(v.detach()) for k, v in terms.items() if not k.startswith("_")}

    def validate(self, model, loader) -> dict[str, float]:
        sums: dict[str, float] = {}
        count = 0
        for batch in loader:
            batch = {k: v.to(self.ids.device) for k, v in batch.items()}
            terms = self._terms(model, batch, use_mean=True)
            n = batch["shape"].shape[0]
            gen = torch.Generator().manual_seed(count)
            z = torch.randn(n, model.config.latent_dim, generator=gen).to(self.ids.device)
            prior = model.decode(z, batch["shape"], batch["object_translation"], batch["bps"])
            prior_v = self.body.pose(self.body.rest(batch["shape"], self.ids), prior.rotations,
                                     prior.translation).vertices
            values = {
                "sample_vertex_error": float((prior_v - batch["body_vertices"]).norm(dim=-1)
                                             .mean(1).sum()) * 100.0,
                "vertex_error": float(terms["_v2v"].sum()) * 100.0,
                "hand_vertex_error": float(terms["_hand_v2v"].sum()) * 100.0,
                "translation_error": float(terms["_t"].sum()) * 100.0,
                "head_error": float(terms["_head"].sum()),
                "hand_offset_error": float(terms["hand_offsets"]) * 100.0 * n,
                "kl": float(terms["kl"]) * n,
                "loss": float(self._total(terms, 10**9)) * n,
            }
            for k, v in values.items():
                sums[k] = sums.get(k, 0.0) + v
            count += n
        return {k: v / max(1, count) for k, v in sums.items()}


def _output_means(dataset: GNetShardDataset) -> list[torch.Tensor]:
    """(1, ...) means of the decoder's targets over a split, shard by shard."""
    keys = ("rotations", "translation", "head_direction", "hand_offsets")
    sums: dict[str, torch.Tensor] = {}
    for k in range(len(dataset.shards)):
        tensors = dataset.shard(k)["tensors"]
        for key in keys:
            value = rotmat_to_6d(tensors[key]) if key == "rotations" else tensors[key]
            sums[key] = sums.get(key, 0) + value.double().sum(0)
    return [(sums[key] / len(dataset)).float()[None] for key in keys]


def _collate(items: list[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    return {k: torch.stack([it[k] for it in items]) for k in items[0]}


def train_gnet(data_dir: PathLike, out_dir: PathLike, config: GNetTrainConfig | None = None,
               *, features_dir: PathLike | None = None, gso_dir: PathLike | None = None,
               resume: bool = True, body: BodyModel | None = None,
               ctx: DistributedContext | None = None) -> TrainResult:
    """Build or reuse the feature shards of ``data_dir`` (``build_gnet_features``), then train
    GNet into ``out_dir``.

    Args:
        data_dir: folder of grasp sequence files (searched recursively), e.g.
            ``CORPUS/grasps``.
        config: model, loss, training and feature settings.
        resume: continue from ``checkpoints/latest.pt`` when it exists.
        out_dir, features_dir, gso_dir, body, ctx: see :func:`~goalgrasp.train.prepare.prepare_run`.
    Returns:
        The trainer's :class:`~goalgrasp.train.loop.TrainResult`.
    Raises:
        ValueError: no usable grasps, or no validation split (the corpus must hold both).
    """
    config = config or GNetTrainConfig()
    run = prepare_run(config, data_dir, out_dir, build_gnet_features, features_dir=features_dir,
                      gso_dir=gso_dir, body=body, ctx=ctx)
    body, ctx = run.body, run.ctx
    train_set = GNetShardDataset(run.features, "train")
    val_set = GNetShardDataset(run.features, "validation")
    bps = train_set.bps()
    regions = body.regions
    mcfg = dataclasses.replace(
        config.model, num_joints=body.num_joints, shape_dim=body.shape_dim,
        n_body_vertices=len(regions.body_sample), n_hand_vertices=len(regions.right_hand_sample),
        n_bps=bps.n_points)
    torch.manual_seed(config.train.seed)
    model = GNet(mcfg)
    model.init_output(*_output_means(train_set))
    meta = checkpoint_meta("gnet", mcfg.to_dict(), body, bps, config, frame="approach")
    task = GNetTask(body, config.loss, ctx.device)
    trainer = Trainer(model=model, task=task, train_set=train_set, val_set=val_set,
                      out_dir=run.out, config=config.train, checkpoint_meta=meta, ctx=ctx,
                      collate=_collate)
    return trainer.fit(resume=resume)


#: ``goalgrasp train gnet`` (:class:`~goalgrasp.train.command.TrainCommand`).
GNET_COMMAND = TrainCommand(
    name="gnet", label="GNet", description="Train GNet on a folder of grasp sequences.",
    data_help="folder of grasp .npz files", config_type=GNetTrainConfig,
    options=(ConfigOption("model.width"),
             ConfigOption("model.enc_blocks", flag="--blocks", also=("model.dec_blocks",),
                          help="blocks per encoder/decoder"),
             ConfigOption("model.dropout"), ConfigOption("loss.kl")),
    train=train_gnet)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m goalgrasp.train.gnet``; returns the exit code."""
    return GNET_COMMAND.main(argv)


if __name__ == "__main__":
    raise SystemExit(main())
