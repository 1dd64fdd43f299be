"""Roll-out training for MNet (scheduled sampling; issue 15) and the validation roll-out that
measures drift.

**Why.** Teacher-forced training shows MNet true past frames only; a roll-out feeds it its own.
Small errors then compound over a 2-3 m walk (the body tilts back, twists, and the refinement
has to jump it to the goal). Roll-out training runs the network on its own frames in training
and asks it to get back onto the true motion.

**Training** (:class:`MNetRolloutTraining`, ``MNetTrainConfig.rollout``; ``--rollout-steps``
etc.). A rolled-out batch of windows (:class:`~goalgrasp.data.mnet_set.MNetWindowDataset`
with ``rollout_steps`` K: the truth of K steps, each ``future_frames`` s frames after the one
before) runs the network K times:

* step 0 is the ordinary window (its loss is exactly the teacher-forced one);
* after step k, its F predicted frames are composed with the current pose and skinned exactly as
  inference does (:func:`goalgrasp.rollout.compose_frames`), appended to the window's world
  history, and the next step's inputs are built from the last P + 1 frames of that history by
  the feature code inference uses (:func:`goalgrasp.features.window_inputs`, called as
  :func:`goalgrasp.rollout.predict_frames` calls it: the goal and object inputs are recomputed
  from the predicted body). A test checks that they equal those of ``predict_frames``;
* step k + 1's loss (the same terms and weights, :class:`~goalgrasp.train.mnet.MNetTask`) is
  against the true future frames of the same sequence after frame ``c + (k + 1) s``, expressed
  in the body frame of the *predicted* current frame
  (:func:`~goalgrasp.data.mnet_set.window_targets` with the predicted current pose): from
  where its own frames brought it, the network must reach the true future, i.e. correct its
  drift, not only continue it;
* the batch's loss is the mean of the K steps' losses; a step counts only the windows whose
  current frame ``c + k s`` is still before the grasp frame (shorter roll-outs near the
  sequence end: those rows leave the batch, they are not padded), and the roll-out stops when
  fewer than 2 rows remain (BatchNorm needs 2).

**Gradients: the fed-back inputs are detached.** Each step's loss trains the network on the
inputs it is given, but no gradient flows back through the composition, the skinning and the
features into the earlier steps. Reasons: (1) it is what the roll-out sees at inference: given
drifted inputs, produce the right motion; the loss of step k + 1 measured from a detached
state teaches exactly that correction (as in scheduled sampling and DAgger); (2) through K
steps of skinning and feature building the graph costs K times the memory and the gradients of
the early steps are products of K Jacobians of the body model (badly scaled, the reason
gradient clipping is there at all); (3) the feed-back can then run under ``no_grad`` with the
inference code unchanged (it is ``@torch.no_grad`` there). The cost: the network is not
rewarded for making early frames that are easier to continue from.

**Schedule.** Rolled-out batches are a share of the batches (the rest are teacher-forced, step
0 only): 0 before epoch ``start_epoch``, then ramping linearly over ``ramp_epochs`` epochs up to
``share``. The draw per batch is from torch's global generator, which the trainer reseeds from
(seed, epoch, rank) every epoch, so a run stays deterministic and a resumed one retraces an
uninterrupted one; with ``steps`` 0 or 1 nothing is drawn and training is exactly the old one.
Logged per epoch: ``train_rollout_batches`` (the share rolled out), ``train_rollout_loss``
(mean loss of the steps after the first, over the rolled-out batches) and
``train_rollout_steps`` (steps those batches made, mean).

**Validation roll-out** (:class:`RolloutValidation`): the first ``val_sequences`` validation
sequences (storage order, so always the same ones) are rolled out with the inference code
(:func:`goalgrasp.rollout.rollout`, from their first frame, to their own goal, for
``val_seconds`` s; the give-up rules off, it stops on reaching the goal or at the cap) and
compared with the truth frame by frame (frame t of the roll-out against frame t of the
sequence, up to the shorter of the two):

* ``rollout_vertex_error``: body-sample V2V, cm, mean over the compared frames after the
  first and over the sequences; ``rollout_vertex_error_end`` at each sequence's last compared
  frame, ``rollout_vertex_error_1s`` at frame 30 (1 s; over the sequences that long, absent when
  none is): the error's growth;
* ``rollout_tilt_error``: at the last compared frame, |tilt(roll-out) - tilt(truth)|, degrees,
  where tilt is the angle of the root's up axis (its rest +z) from the world's +z;
  ``rollout_height_error`` the root height difference there (cm), ``rollout_heading_error``
  the angle between the two headings there (degrees);
* ``rollout_foot_sliding``: the paper's foot sliding (:func:`goalgrasp.metrics.foot_sliding`,
  percent) of the roll-out's compared frames, computed on the body-sample vertices (400, 60 on
  the feet; the lowest of them is a sole vertex whenever a foot is down) rather than the whole
  mesh; ``rollout_foot_sliding_truth`` the same of the true frames;
* ``rollout_seconds``: the compared duration, mean.

Each is a mean over the sequences; the cost is one batched roll-out a validation (about 6
network steps for 2 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from goalgrasp._config import DictConfig
from goalgrasp.body import BodyModel, RestState
from goalgrasp.data.mnet_set import MNetWindowDataset, rollout_goal, window_targets
from goalgrasp.features import (
    GoalContext,
    MNetFeatureConfig,
    body_frame,
    repeat_rest,
    window_inputs,
)
from goalgrasp.metrics import foot_sliding
from goalgrasp.models.mnet import MNet, MNetOutput
from goalgrasp.objects import BPSBasis
from goalgrasp.rollout import MotionModel, RolloutConfig, compose_frames, rollout
from goalgrasp.rotations import heading_direction

__all__ = ["SELECT_METRICS", "MNetRolloutTraining", "RolloutState", "RolloutValidation"]

#: Validation metrics ``--select`` may pick for the best checkpoint (and the scheduler and
#: early stopping: the trainer's ``monitor``).
SELECT_METRICS = ("vertex_error", "rollout_vertex_error")


@dataclass
class MNetRolloutTraining(DictConfig):
    """Roll-out training and the validation roll-out (module docstring). Saved with each
    checkpoint as ``extra["rollout"]``; a checkpoint without it was trained without roll-outs
    (and nothing that loads a network reads it)."""

    steps: int = 3
    """K: network steps per rolled-out window (0 or 1: off, teacher forcing only). 3 steps of
    10 frames are 1 s of walking; each costs about one more forward and backward pass."""
    share: float = 0.5
    """Share of the batches that are rolled out once the ramp is over, in [0, 1]."""
    start_epoch: int = 1
    """First epoch with rolled-out batches (before it the network learns one step)."""
    ramp_epochs: int = 4
    """Epochs over which the share rises linearly to ``share`` (0: at once)."""
    val_sequences: int = 16
    """Validation sequences rolled out each epoch for the drift metrics (0: none)."""
    val_seconds: float = 2.0
    """Length of those roll-outs, seconds."""

    @property
    def active(self) -> bool:
        """Whether any batch is rolled out."""
        return self.steps > 1 and self.share > 0

    def share_at(self, epoch: int) -> float:
        """The share of rolled-out batches in ``epoch`` (0-based)."""
        if not self.active or epoch < self.start_epoch:
            return 0.0
        return self.share * min(1.0, (epoch - self.start_epoch + 1) / max(1, self.ramp_epochs))

    def check(self) -> None:
        """Raises ValueError (one line, naming the flag) for a bad value."""
        problems = [(self.steps < 0, f"--rollout-steps must be >= 0, got {self.steps}"),
                    (not 0.0 <= self.share <= 1.0,
                     f"--rollout-share must be in [0, 1], got {self.share}"),
                    (self.start_epoch < 0,
                     f"--rollout-start must be >= 0, got {self.start_epoch}"),
                    (self.ramp_epochs < 0,
                     f"--rollout-ramp must be >= 0, got {self.ramp_epochs}"),
                    (self.val_sequences < 0,
                     f"--rollout-val-sequences must be >= 0, got {self.val_sequences}"),
                    (not (math.isfinite(self.val_seconds) and self.val_seconds > 0),
                     f"--rollout-val-seconds must be > 0, got {self.val_seconds}")]
        for bad, message in problems:
            if bad:
                raise ValueError(message + ".")


# --- training: feeding the network its own frames ------------------------------------------------
@dataclass
class RolloutState:
    """The world history of the windows of a batch still being rolled out.

    Attributes:
        rows: (B',) rows of the batch.
        rotations: (B', P + 1, J, 3, 3), translation: (B', P + 1, 3), vertices:
            (B', P + 1, N, 3): their last P + 1 frames (world; the current one last).
        frame: (B', 3, 3) the current body frame.
    """

    rows: torch.Tensor
    rotations: torch.Tensor
    translation: torch.Tensor
    vertices: torch.Tensor
    frame: torch.Tensor

    @classmethod
    def start(cls, batch: dict[str, torch.Tensor]) -> RolloutState:
        """The state of step 0: the windows' own frames (``rollout_history_*``)."""
        rot, trans = batch["rollout_history_rotations"], batch["rollout_history_translation"]
        frame = body_frame(rot[:, -1, 0], trans[:, -1])[0]
        rows = torch.arange(rot.shape[0], device=rot.device)
        return cls(rows, rot, trans, batch["rollout_history_vertices"], frame)

    def select(self, keep: torch.Tensor) -> RolloutState:
        """The rows where ``keep`` (B',) is True."""
        return RolloutState(self.rows[keep], self.rotations[keep], self.translation[keep],
                            self.vertices[keep], self.frame[keep])

    @torch.no_grad()
    def advance(self, body: BodyModel, rest: RestState, out: MNetOutput) -> RolloutState:
        """The state after appending the frames of ``out`` (the network's output for these
        rows; under ``no_grad``, so detached), composed as inference composes them
        (:func:`compose_frames`; ``rest``: the whole batch's body-sample rest state)."""
        r, t, v = compose_frames(body, rest, self.rows, self.rotations[:, -1],
                                 self.translation[:, -1], self.frame, out)
        keep = self.rotations.shape[1]
        rot = torch.cat([self.rotations, r], 1)[:, -keep:]
        trans = torch.cat([self.translation, t], 1)[:, -keep:]
        verts = torch.cat([self.vertices, v], 1)[:, -keep:]
        return RolloutState(self.rows, rot, trans, verts, self.frame)

    @torch.no_grad()
    def step_batch(self, batch: dict[str, torch.Tensor], step: int, hand: torch.Tensor,
                   feet: tuple[torch.Tensor, torch.Tensor], features: MNetFeatureConfig
                   ) -> dict[str, torch.Tensor]:
        """The inputs and targets of roll-out step ``step`` (>= 1) of these rows, in the body
        frame of their current (predicted) frame; also sets :attr:`frame` to it.

        The inputs are :func:`window_inputs` of the history exactly as
        :func:`~goalgrasp.rollout.predict_frames` builds them; the targets are
        :func:`window_targets` of the true future frames of the step (``rollout_*``) against
        the predicted current pose; ``target_contacts`` the true future contacts.
        """
        past = features.past_frames
        goal = rollout_goal(batch, hand).index(self.rows)
        rot, trans, verts = self.rotations, self.translation, self.vertices
        inputs, R, origin = window_inputs(rot[:, -past:], trans[:, -past:], verts[:, -2],
                                          verts[:, -1], batch["shape"][self.rows].float(), goal,
                                          hand, features, past_vertices=verts[:, -past - 1:],
                                          feet=feet)
        self.frame = R
        k = step - 1
        targets = window_targets(rot[:, -1], batch["rollout_rotations"][self.rows, k],
                                 trans[:, -1], batch["rollout_translation"][self.rows, k],
                                 batch["rollout_vertices"][self.rows, k], goal, hand, R, origin)
        if "rollout_contacts" in batch:
            targets["target_contacts"] = batch["rollout_contacts"][self.rows, k]
        return {**inputs.to_dict(), **targets}


# --- validation: drift of the inference roll-out -------------------------------------------------
def _tilt(root: torch.Tensor) -> torch.Tensor:
    """(...,) angle of the root's up axis (rest +z) from the world's +z, degrees."""
    return torch.rad2deg(torch.acos(root[..., 2, 2].clamp(-1.0, 1.0)))


class RolloutValidation:
    """The validation roll-out's drift metrics (module docstring).

    Args:
        dataset: the validation windows (their sequences are read from it).
        bps: the BPS basis of the features.
        features: the window settings the network is trained with.
        sequences: how many sequences (the first ones in storage order).
        seconds: the roll-outs' length.
        device: where the truth is kept (the network's device).
    Raises:
        ValueError: ``sequences`` < 1 or ``seconds`` <= 0.
    """

    def __init__(self, dataset: MNetWindowDataset, bps: BPSBasis, features: MNetFeatureConfig,
                 sequences: int, seconds: float, device: torch.device | str = "cpu") -> None:
        if sequences < 1 or not seconds > 0:
            raise ValueError(f"the validation roll-out needs >= 1 sequence and > 0 s, got "
                             f"{sequences} and {seconds}.")
        self.features, self.bps = features, bps.to(device)
        self.config = RolloutConfig(max_seconds=seconds, retreat_distance=None,
                                    stall_seconds=None)
        cap = max(2, int(round(seconds * features.fps)) + 1)  # as rollout's cap
        picked = [dataset.sequence(k, i) for k, i in dataset.sequence_ids()[:sequences]]
        self.lengths = torch.tensor([min(cap, len(s["rotations"])) for s, _ in picked])
        longest = int(self.lengths.max())

        def pad(x: torch.Tensor) -> torch.Tensor:
            x = x[:longest]
            return torch.cat([x, x[-1:].expand(longest - len(x), *x.shape[1:])]).to(device)

        self.truth = {key: torch.stack([pad(s[key]) for s, _ in picked])
                      for key in ("rotations", "translation", "vertices")}
        self.shape = torch.stack([s["shape"] for s, _ in picked]).to(device)
        goals = [g for _, g in picked]
        self.goal = GoalContext(**{f: torch.cat([getattr(g, f) for g in goals]).to(device)
                                   for f in vars(goals[0])})
        self.files = [dataset.shard(k)["files"][i] for k, i in dataset.sequence_ids()[:sequences]]

    @torch.no_grad()
    def __call__(self, net: MNet, body: BodyModel) -> dict[str, float]:
        """The metrics of ``net`` (in eval mode) with ``body`` (on the network's device)."""
        model = MotionModel(net, body, self.bps, self.features)
        truth = self.truth
        res = rollout(model, truth["rotations"][:, 0], truth["translation"][:, 0], self.shape,
                      self.goal, config=self.config)
        count = torch.minimum(res.lengths.cpu(), self.lengths)  # compared frames
        frames = int(count.max())
        rest = body.rest(self.shape.to(body.dtype), body.regions.body_sample.to(body.device))
        rot, trans = res.rotations[:, :frames], res.translation[:, :frames]
        verts = body.pose(repeat_rest(rest, frames), rot.flatten(0, 1).to(body.dtype),
                          trans.flatten(0, 1).to(body.dtype)).vertices.float()
        verts = verts.reshape(len(count), frames, -1, 3).cpu()
        true_v = truth["vertices"][:, :frames].cpu()
        err = (verts - true_v).norm(dim=-1).mean(-1) * 100.0  # (B, T) cm
        end = (count - 1).clamp_min(1)
        rows = torch.arange(len(count))
        pred_root, true_root = rot[rows, end, 0].cpu(), truth["rotations"][rows, end, 0].cpu()
        heading = (heading_direction(pred_root) * heading_direction(true_root)).sum(-1)
        out = {
            "rollout_vertex_error": float(torch.stack(
                [err[b, 1:int(n)].mean() for b, n in enumerate(count)]).mean()),
            "rollout_vertex_error_end": float(err[rows, end].mean()),
            "rollout_tilt_error": float((_tilt(pred_root) - _tilt(true_root)).abs().mean()),
            "rollout_height_error": float((trans[rows, end, 2].cpu() - truth["translation"][
                rows, end, 2].cpu()).abs().mean()) * 100.0,
            "rollout_heading_error": float(torch.rad2deg(torch.acos(heading.clamp(-1, 1)))
                                           .mean()),
            "rollout_foot_sliding": sum(foot_sliding(verts[b, :int(n)], self.features.fps)
                                        for b, n in enumerate(count)) / len(count),
            "rollout_foot_sliding_truth": sum(foot_sliding(true_v[b, :int(n)],
                                                           self.features.fps)
                                              for b, n in enumerate(count)) / len(count),
            "rollout_seconds": float((count - 1).float().mean()) / self.features.fps,
        }
        second = int(round(self.features.fps))
        if bool((count > second).any()):
            out["rollout_vertex_error_1s"] = float(err[count > second, second].mean())
        return out
