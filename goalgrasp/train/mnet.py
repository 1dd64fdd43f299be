"""Training MNet: losses (DESIGN §7), the task for the generic trainer, ``train_mnet`` and its
command (:data:`MNET_COMMAND`).

Losses on a batch of windows (current body frame, meters; weights in :class:`MNetLossConfig`),
over the F frames the network predicts: L1 on the body-sample vertices of the predicted poses
(composed with the current pose, skinned with the true shape, only those vertices), L1 on the
right-hand-sample ones, MSE on the rotation matrices of the pose change, L1 on the root
translation change, L1 on the predicted vertex offsets, L1 on the predicted hand-to-goal
change weighted by ``exp(-5 |d_gt|)`` (the future hand-to-goal distance), and the foot-ground
term: on the foot vertices of the body sample that are near the ground in the truth (below
``foot_near``), the L1 of their height weighted by ``exp(-foot_attention * z_gt)`` (the closer
to the ground, the more), plus the depth of any predicted foot vertex below the ground; with
``features.contacts``, the binary cross-entropy of the predicted future foot contacts against
the windows' soft ones (``target_contacts``).

New runs (the defaults of :class:`MNetTrainConfig`; issue 15, so that a roll-out keeps its
gait): foot contacts in and out (``features.contacts``, ``--no-contacts`` turns it off) and
noise on the training windows' past frames (``noise``, :class:`MNetInputNoise`;
``--no-input-noise``, ``--noise-rotation``, ``--noise-translation``). A checkpoint stores
both (``model_config``, ``extra["features"]``, ``extra["noise"]``); one without the keys
loads with them off, as it was trained.

Roll-out training (scheduled sampling, issue 15; :mod:`goalgrasp.train.mnet_rollout`,
``MNetTrainConfig.rollout``, ``--rollout-steps K`` (3; 0 turns it off), ``--rollout-share``,
``--rollout-start``, ``--rollout-ramp``): a share of the batches, ramped over the epochs, runs
the network K steps on its own frames, each step's loss against the true frames at that offset;
the validation roll-out (``--rollout-val-sequences``, ``--rollout-val-seconds``) adds the drift
metrics ``rollout_*`` to every epoch's validation, and ``--select
vertex_error|rollout_vertex_error`` picks the metric that chooses ``best.pt`` (it is the
trainer's ``monitor``: also the learning-rate schedule's and early stopping's). Stored as
``extra["rollout"]``; a checkpoint without it was trained without roll-outs and loads as
before.

The output layer starts at the training targets' mean and scale (``MNet.init_output``).

Validation (F predicted frames, mean over frames and windows): ``vertex_error`` (body-sample
V2V, cm; the early-stopping metric), ``hand_vertex_error`` and ``feet_vertex_error`` (cm),
``translation_error`` (root, cm), ``rotation_error`` (mean joint geodesic angle, degrees),
``hand_offset_error`` (cm, attention-weighted L1 like the loss), with contacts
``contact_error`` (mean absolute error of the predicted contacts, in [0, 1]) and ``loss``;
with the validation roll-out the ``rollout_*`` drift metrics (:class:`RolloutValidation`).

Command line (``goalgrasp train mnet``, or what ``torchrun`` launches)::

    python -m goalgrasp.train.mnet --data DIR --out DIR [--epochs N] [--batch-size B] ...
    torchrun --nproc_per_node 2 -m goalgrasp.train.mnet --data DIR --out DIR
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import torch

from goalgrasp.body import BodyModel
from goalgrasp.data.mnet_set import (
    MNetInputNoise,
    MNetWindowDataset,
    build_mnet_features,
    collate_windows,
)
from goalgrasp.features import (
    MNetFeatureConfig,
    WindowInputs,
    foot_positions,
    interaction_attention,
    region_positions,
    repeat_rest,
)
from goalgrasp.models.mnet import MNet, MNetConfig
from goalgrasp.rotation_maps import rotmat_geodesic_distance
from goalgrasp.rotations import rotmat_to_6d
from goalgrasp.train.command import TrainCommand
from goalgrasp.train.distributed import DistributedContext, unwrap
from goalgrasp.train.loop import TrainConfig, Trainer, TrainResult
from goalgrasp.train.mnet_rollout import (
    SELECT_METRICS,
    MNetRolloutTraining,
    RolloutState,
    RolloutValidation,
)
from goalgrasp.train.options import ConfigOption
from goalgrasp.train.prepare import PathLike, checkpoint_meta, prepare_run

__all__ = ["MNET_COMMAND", "MNetLossConfig", "MNetTask", "MNetTrainConfig", "build_mnet", "main",
           "output_statistics", "train_mnet"]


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
    contacts: float = 1.0
    """Binary cross-entropy of the predicted future foot contacts (with contacts)."""


def _new_run_features() -> MNetFeatureConfig:
    return MNetFeatureConfig(contacts=True)


@dataclass
class MNetTrainConfig:
    """Everything ``train_mnet`` needs; saved with each checkpoint."""

    model: MNetConfig = field(default_factory=MNetConfig)
    loss: MNetLossConfig = field(default_factory=MNetLossConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    features: MNetFeatureConfig = field(default_factory=_new_run_features)
    """Window settings; new runs give and predict the foot contacts."""
    noise: MNetInputNoise = field(default_factory=MNetInputNoise)
    """Noise on the training windows' past frames."""
    rollout: MNetRolloutTraining = field(default_factory=MNetRolloutTraining)
    """Roll-out training (scheduled sampling) and the validation roll-out."""
    select: str = "vertex_error"
    """Validation metric that picks best.pt, vertex_error or rollout_vertex_error (it becomes
    train.monitor: also the learning-rate schedule's and early stopping's)."""
    body_model: str = "anny"
    """Body backend the data was made for."""
    start_legs: str = "relaxed"
    """Legs of the corpus's start poses (``standing_pose``'s ``legs``; the corpus makes
    relaxed starts): saved with the weights, ``generate`` starts from it."""
    device: str | None = None
    """"cpu", "cuda" or None (CUDA when available)."""
    output_stat_windows: int = 8192
    """Training windows the output mean and scale are measured on."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def resolved(self) -> MNetTrainConfig:
        """This config checked, with ``train.monitor`` set from ``select``.

        Raises:
            ValueError: a bad roll-out value, an unknown ``select``, ``select`` and
                ``train.monitor`` both set and different, or a roll-out metric selected
                without the validation roll-out.
        """
        self.rollout.check()
        if self.select not in SELECT_METRICS:
            raise ValueError(f"--select must be one of {', '.join(SELECT_METRICS)}, got "
                             f"{self.select!r}.")
        monitor = self.train.monitor
        if self.select != "vertex_error":
            if monitor not in ("vertex_error", self.select):
                raise ValueError(f"--select {self.select} and --monitor {monitor} disagree; "
                                 "pass one of them.")
            monitor = self.select
        if monitor.startswith("rollout_") and self.rollout.val_sequences == 0:
            raise ValueError(f"selecting {monitor} needs the validation roll-out; set "
                             "--rollout-val-sequences above 0.")
        return dataclasses.replace(self, train=dataclasses.replace(self.train, monitor=monitor))


class MNetTask:
    """MNet's losses and validation metrics (module docstring) for :class:`Trainer`.

    Args:
        body: the body backend (its ``regions`` name the vertices); moved to ``device``.
        loss: loss weights.
        device: where batches live.
        rollout: roll-out training (None or inactive: teacher forcing only, the old loss).
            Batches need the roll-out truth of as many steps
            (``MNetWindowDataset(rollout_steps=...)``).
        features: the window settings (with ``rollout``: the fed-back inputs are built with
            them).
        validation: the validation roll-out, or None.
    """

    def __init__(self, body: BodyModel, loss: MNetLossConfig, device: torch.device,
                 rollout: MNetRolloutTraining | None = None,
                 features: MNetFeatureConfig | None = None,
                 validation: RolloutValidation | None = None) -> None:
        if rollout is not None and rollout.active and features is None:
            raise ValueError("roll-out training needs the window settings (features).")
        self.body = body.to(device)
        self.cfg = loss
        self.rollout = rollout if rollout is not None and rollout.active else None
        self.features = features
        self.validation = validation
        self.feet_pairs = tuple(f.to(device) for f in foot_positions(body))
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
        return self._step(model, batch)[0]

    def _step(self, model, batch) -> tuple[dict[str, torch.Tensor], Any]:
        """The loss terms of one step on ``batch`` and the network's output."""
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
        extra = {}
        if out.contact_logits is not None:
            gt_c = batch["target_contacts"][:, :frames]
            extra["contacts"] = torch.nn.functional.binary_cross_entropy_with_logits(
                out.contact_logits, gt_c)
            extra["_contact"] = (torch.sigmoid(out.contact_logits) - gt_c).abs().mean(dim=(1, 2))
        return {
            **extra,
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
            "_rot": torch.rad2deg(rotmat_geodesic_distance(out.rotations, gt_rot))
            .mean(dim=(1, 2)),
        }, out

    def _total(self, terms: dict[str, torch.Tensor]) -> torch.Tensor:
        c = self.cfg
        return (c.vertices * terms["vertices"] + c.hand_vertices * terms["hand_vertices"]
                + c.rotations * terms["rotations"] + c.translation * terms["translation"]
                + c.vertex_offsets * terms["vertex_offsets"]
                + c.hand_offsets * terms["hand_offsets"] + c.feet * terms["feet"]
                + c.contacts * terms.get("contacts", 0.0))

    def loss(self, model, batch, epoch):
        """The batch's loss and its terms (those of step 0); a rolled-out batch (module
        docstring of :mod:`~goalgrasp.train.mnet_rollout`) averages the K steps' losses and
        also logs ``rollout_loss`` and ``rollout_steps``; with roll-out training every batch
        logs ``rollout_batches`` (1 rolled out, 0 not)."""
        terms, out = self._step(model, batch)
        total = self._total(terms)
        logs = {k: float(v.detach()) for k, v in terms.items() if not k.startswith("_")}
        ro = self.rollout
        if ro is None:
            return total, logs
        share = ro.share_at(epoch)
        rolled = share > 0 and float(torch.rand(())) < share
        logs["rollout_batches"] = float(rolled)
        if not rolled:
            return total, logs
        later = self._rollout_losses(model, batch, out, ro.steps)
        if later:
            logs["rollout_loss"] = float(torch.stack(later).mean().detach())
        logs["rollout_steps"] = float(1 + len(later))
        return torch.stack([total, *later]).mean(), logs

    def _rollout_losses(self, model, batch, out, steps: int) -> list[torch.Tensor]:
        """The losses of roll-out steps 1 .. ``steps`` - 1 from step 0's output ``out``."""
        if "rollout_valid" not in batch or batch["rollout_valid"].shape[1] < steps - 1:
            raise ValueError(f"a {steps}-step roll-out needs windows with the truth of {steps} "
                             "steps (MNetWindowDataset(rollout_steps=...)).")
        with torch.no_grad():
            rest = self.body.rest(batch["shape"].to(self.body.dtype), self.ids)
        # The later steps call the module itself, not its DistributedDataParallel wrapper: a
        # DDP forward syncs the BatchNorm buffers across processes (a collective), and the
        # processes roll out different batches and numbers of steps. Their gradients still
        # reach the parameters, whose hooks DDP reduces once in the one backward.
        net = unwrap(model)
        state = RolloutState.start(batch)
        losses = []
        for k in range(1, steps):
            state = state.advance(self.body, rest, out)
            keep = batch["rollout_valid"][state.rows, k - 1]
            if int(keep.sum()) < 2:  # BatchNorm needs two rows
                break
            state = state.select(keep)
            step = state.step_batch(batch, k, self.hand, self.feet_pairs,
                                    self.features)
            terms, out = self._step(net, step)
            losses.append(self._total(terms))
        return losses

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
            if "_contact" in terms:
                values["contact_error"] = float(terms["_contact"].sum())
            for k, v in values.items():
                sums[k] = sums.get(k, 0.0) + v
            count += n
        metrics = {k: v / max(1, count) for k, v in sums.items()}
        if self.validation is not None:
            metrics.update(self.validation(model, self.body))
        return metrics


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
        n_bps=bps_points, past_frames=features.past_frames, goal_body=features.goal_body,
        contacts=features.contacts)
    return MNet(cfg)


def train_mnet(data_dir: PathLike, out_dir: PathLike, config: MNetTrainConfig | None = None,
               *, features_dir: PathLike | None = None, gso_dir: PathLike | None = None,
               resume: bool = True, body: BodyModel | None = None,
               ctx: DistributedContext | None = None) -> TrainResult:
    """Build or reuse the window shards of ``data_dir`` (``build_mnet_features``), then train
    MNet into ``out_dir``.

    Args:
        data_dir: folder of motion sequence files (searched recursively), e.g.
            ``CORPUS/motions``.
        config: model, loss, training and window settings.
        resume: continue from ``checkpoints/latest.pt`` when it exists.
        out_dir, features_dir, gso_dir, body, ctx: see :func:`~goalgrasp.train.prepare.prepare_run`.
    Returns:
        The trainer's :class:`~goalgrasp.train.loop.TrainResult`.
    Raises:
        ValueError: no usable motion, or no validation split (the corpus must hold both).
    """
    config = (config or MNetTrainConfig()).resolved()
    run = prepare_run(config, data_dir, out_dir, build_mnet_features, features_dir=features_dir,
                      gso_dir=gso_dir, body=body, ctx=ctx)
    body, ctx = run.body, run.ctx
    ro = config.rollout
    train_set = MNetWindowDataset(run.features, "train", config.features, body,
                                  noise=config.noise,
                                  rollout_steps=ro.steps if ro.active else 1,
                                  step_frames=config.model.future_frames)
    val_set = MNetWindowDataset(run.features, "validation", config.features, body)
    bps = train_set.bps()
    torch.manual_seed(config.train.seed)
    model = build_mnet(body, bps.n_points, config.model, config.features)
    model.init_output(*output_statistics(train_set, model.config.future_frames,
                                         config.output_stat_windows, config.train.seed))
    meta = checkpoint_meta("mnet", model.config.to_dict(), body, bps, config, frame="body")
    meta["extra"]["noise"] = config.noise.to_dict()
    meta["extra"]["rollout"] = ro.to_dict()
    meta["extra"]["start_legs"] = config.start_legs
    validation = None if ro.val_sequences == 0 else RolloutValidation(
        val_set, bps, config.features, ro.val_sequences, ro.val_seconds, ctx.device)
    task = MNetTask(body, config.loss, ctx.device, rollout=ro, features=config.features,
                    validation=validation)
    trainer = Trainer(model=model, task=task, train_set=train_set, val_set=val_set,
                      out_dir=run.out, config=config.train, checkpoint_meta=meta, ctx=ctx,
                      collate=collate_windows)
    return trainer.fit(resume=resume)


#: ``goalgrasp train mnet`` (:class:`~goalgrasp.train.command.TrainCommand`).
MNET_COMMAND = TrainCommand(
    name="mnet", label="MNet",
    description="Train MNet on a folder of approach-and-grasp motion sequences.",
    data_help="folder of motion .npz files", config_type=MNetTrainConfig,
    options=(ConfigOption("model.width"), ConfigOption("model.blocks"),
             ConfigOption("model.frame_width"),
             ConfigOption("model.future_frames", choices=(1, 5, 10)),
             ConfigOption("model.dropout"), ConfigOption("features.stride"),
             ConfigOption("features.goal_body", help="leave the goal body out of the input "
                          "(the paper's inputs only)"),
             ConfigOption("features.contacts", help="leave the foot contacts out of the "
                          "input and the output (as the first shipped weights)"),
             ConfigOption("noise.enabled", flag="--no-input-noise", help="train without "
                          "noise on the windows' past frames"),
             ConfigOption("noise.rotation", flag="--noise-rotation"),
             ConfigOption("noise.translation", flag="--noise-translation"),
             ConfigOption("rollout.steps", flag="--rollout-steps"),
             ConfigOption("rollout.share", flag="--rollout-share"),
             ConfigOption("rollout.start_epoch", flag="--rollout-start"),
             ConfigOption("rollout.ramp_epochs", flag="--rollout-ramp"),
             ConfigOption("rollout.val_sequences", flag="--rollout-val-sequences"),
             ConfigOption("rollout.val_seconds", flag="--rollout-val-seconds"),
             ConfigOption("select")),
    train=train_mnet)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m goalgrasp.train.mnet``; returns the exit code."""
    return MNET_COMMAND.main(argv)


if __name__ == "__main__":
    raise SystemExit(main())
