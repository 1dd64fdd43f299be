"""MNet's auto-regressive roll-out: many motions from their start poses to their goal grasps.

    model = MotionModel.load()                       # goalgrasp/weights/mnet_anny.pt
    goal = goal_context(model.body, goal_rot, goal_trans, shape, object_centre, model.bps)
    result = rollout(model, start_rot, start_trans, shape, goal, surfaces, object_poses)

Each step (DESIGN §7): the window of every unfinished motion is expressed in its current
frame's body frame (:func:`goalgrasp.features.window_inputs`; before the first frame the
start pose is repeated, so the start has zero velocity), MNet predicts F frames, they are
composed with the current pose (``R_f = R_c ΔR``, ``t_f = t_c + R Δt``), mapped back to the
world and appended, and the last one becomes the current frame. A motion stops at the first
new frame where its hand *reaches* the goal grasp: the closest right-hand-sample vertex is
within ``reach_distance`` of the object (5 mm) and the mean distance of the hand vertices to
their goal positions is below ``goal_distance`` (2 cm); or when it is ``max_seconds`` long
(12 s); or, our addition, when it gives up: its hand is ``retreat_distance`` (15 cm) farther
from the goal than it has been, or has not come closer for ``stall_seconds`` (2 s) (an
imperfect network that passes the goal would otherwise wander until the cap; the refinement
starts from the closest frame anyway). Finished motions leave the batch; the others go on.

Conventions (DESIGN §2): world frame, right-handed, +z up, ground z = 0, meters, 30 fps.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch
from tqdm import tqdm

from goalgrasp._checks import check_shape
from goalgrasp.body import BodyModel, RestState
from goalgrasp.features import (
    GoalContext,
    MNetFeatureConfig,
    foot_positions,
    region_positions,
    repeat_rest,
    window_inputs,
)
from goalgrasp.models.loading import load_trained
from goalgrasp.models.mnet import MNet, MNetConfig, MNetOutput
from goalgrasp.objects import BPSBasis, ObjectSurface, PosedSurfaces

__all__ = ["DEFAULT_MNET_WEIGHTS", "STOP_REASONS", "MotionModel", "RolloutConfig", "RolloutResult",
           "compose_frames", "predict_frames", "rollout"]

#: Why a roll-out stopped (:attr:`RolloutResult.stop_reason`).
STOP_REASONS = ("reached", "cap", "gave_up")
#: The shipped default MNet for the Anny body.
DEFAULT_MNET_WEIGHTS = Path(__file__).resolve().parent / "weights" / "mnet_anny.pt"


class MotionModel:
    """A trained MNet with its body model, BPS basis and window settings.

    Args:
        net: the network (put in eval mode here).
        body: the body backend it was trained for.
        bps: the goal-hand BPS basis it was trained with.
        features: the window settings it was trained with.
        start_legs: the legs of the start poses it learned from (``standing_pose``'s
            ``legs``): ``"relaxed"`` for networks trained on the CMU-walk corpus, ``"apose"``
            for older ones (their checkpoints do not say); ``generate`` starts from it.
    """

    def __init__(self, net: MNet, body: BodyModel, bps: BPSBasis,
                 features: MNetFeatureConfig, start_legs: str = "apose") -> None:
        if start_legs not in ("relaxed", "apose"):
            raise ValueError(f"start_legs must be 'relaxed' or 'apose', got {start_legs!r}.")
        if net.config.past_frames != features.past_frames or (
                net.config.goal_body != features.goal_body) or (
                net.config.contacts != features.contacts):
            raise ValueError("the network's past_frames/goal_body/contacts differ from the "
                             "window settings; pass the features it was trained with.")
        self.net = net.eval()
        self.body = body
        self.bps = bps
        self.features = features
        self.start_legs = start_legs
        self.hand = region_positions(body, body.regions.right_hand_sample)
        self.feet = foot_positions(body)

    @classmethod
    def load(cls, path: str | Path | None = None, body: BodyModel | None = None,
             device: str | torch.device = "cpu") -> MotionModel:
        """Load an MNet checkpoint (None: the shipped :data:`DEFAULT_MNET_WEIGHTS`).

        Args:
            path: a checkpoint from ``goalgrasp train mnet`` (``checkpoints/best.pt``) or an
                exported weights file.
            body: the body model to use (default: the checkpoint's backend, float32).
            device: where the network and the body run.
        Raises:
            FileNotFoundError: no file at ``path`` (the message says how to train one).
            ValueError: corrupt checkpoint, not an MNet, or another body backend.
        """
        ckpt, body, bps = load_trained(path, DEFAULT_MNET_WEIGHTS, "mnet", "CORPUS/motions", body)
        net = MNet(MNetConfig.from_dict(ckpt.model_config))
        net.load_state_dict(ckpt.model_state)
        features = MNetFeatureConfig.from_dict(ckpt.extra.get("features", {}))
        return cls(net.to(device), body.to(device), bps.to(device), features,
                   start_legs=ckpt.extra.get("start_legs", "apose"))

    @property
    def device(self) -> torch.device:
        return next(self.net.parameters()).device

    @property
    def fps(self) -> float:
        return float(self.features.fps)


@dataclass
class RolloutConfig:
    """When a roll-out stops."""

    max_seconds: float = 12.0
    """Cap on a motion's duration (the start frame included), seconds."""
    reach_distance: float = 0.005
    """The closest hand vertex must be this near the object surface (meters)."""
    goal_distance: float = 0.02
    """... and the hand vertices this near their goal positions on average (meters)."""
    retreat_distance: float | None = 0.15
    """Give up when the hand is this much farther from its goal than it has been (meters;
    None: never). The refinement then starts from the closest frame, so nothing is lost."""
    stall_seconds: float | None = 2.0
    """Give up when the hand has come no closer to its goal (by ``stall_margin``) for this
    long, seconds (None: never)."""
    stall_margin: float = 0.01
    """What counts as coming closer, meters."""


@dataclass
class RolloutResult:
    """B rolled-out motions, world frame, padded to the longest (padding repeats the last
    frame).

    Attributes:
        rotations: (B, T, J, 3, 3) joint rotations per frame.
        translation: (B, T, 3) root positions, meters.
        lengths: (B,) frames of each motion (the start frame included).
        reached: (B,) whether the motion reached its goal grasp (else it hit the cap).
        steps: (B,) network steps taken.
        goal_distance: (B, T) mean distance of the hand vertices to their goal positions, m.
        stop_reason: per motion ``"reached"``, ``"cap"`` or ``"gave_up"`` (retreat or
            stall, see :class:`RolloutConfig`).
        object_distance: (B, T) smallest signed distance of a hand vertex to the object, m,
            measured only where the goal distance is below ``goal_distance`` (the query is
            costly; NaN elsewhere and without surfaces).
    """

    rotations: torch.Tensor
    translation: torch.Tensor
    lengths: torch.Tensor
    reached: torch.Tensor
    steps: torch.Tensor
    goal_distance: torch.Tensor
    object_distance: torch.Tensor
    stop_reason: list[str]


@torch.no_grad()
def rollout(
    model: MotionModel,
    start_rotations: torch.Tensor,
    start_translation: torch.Tensor,
    shape: torch.Tensor,
    goal: GoalContext,
    surfaces: Sequence[ObjectSurface] | None = None,
    object_poses: torch.Tensor | None = None,
    config: RolloutConfig | None = None,
    progress: bool = False,
) -> RolloutResult:
    """Roll MNet out for B motions at once (module docstring).

    Args:
        model: the MNet and its body model.
        start_rotations: (B, J, 3, 3) start poses; start_translation: (B, 3) meters.
        shape: (B, S) body shapes.
        goal: the B goal grasps (:func:`goalgrasp.features.goal_context`).
        surfaces: one canonical object surface per motion (the same object may repeat), or
            None: then reaching needs only the goal distance.
        object_poses: (B, 4, 4) object-to-world transforms (with ``surfaces``).
        config: stopping settings.
        progress: show a tqdm bar of the steps.
    Returns:
        :class:`RolloutResult`.
    """
    cfg = config or RolloutConfig()
    body, net, feats = model.body, model.net, model.features
    dev = model.device
    batch = start_rotations.shape[0]
    check_shape("start_rotations", start_rotations, (batch, body.num_joints, 3, 3))
    check_shape("start_translation", start_translation, (batch, 3))
    check_shape("shape", shape, (batch, body.shape_dim))
    if surfaces is not None:
        if len(surfaces) != batch or object_poses is None:
            raise ValueError(f"pass one surface per motion ({batch}) and their object_poses "
                             f"(B, 4, 4); got {len(surfaces)} surfaces.")
        check_shape("object_poses", object_poses, (batch, 4, 4))
    posed = None if surfaces is None else PosedSurfaces(surfaces, object_poses)
    cap = max(2, int(round(cfg.max_seconds * feats.fps)) + 1)
    frames = net.config.future_frames
    size = cap + frames
    ids = body.regions.body_sample.to(dev)
    rest = body.rest(shape.to(device=dev, dtype=body.dtype), ids)
    rot = start_rotations.to(dev, torch.float32)[:, None].repeat(1, size, 1, 1, 1)
    trans = start_translation.to(dev, torch.float32)[:, None].repeat(1, size, 1)
    start_v = body.pose(rest, rot[:, 0].to(body.dtype), trans[:, 0].to(body.dtype)).vertices
    verts = start_v.float()[:, None].repeat(1, size, 1, 1)
    shape = shape.to(dev, torch.float32)
    hand = model.hand.to(dev)
    goal_d = torch.zeros(batch, size, device=dev)
    obj_d = torch.full((batch, size), math.nan, device=dev)
    goal_d[:, :1], obj_d[:, :1] = _distances(verts[:, :1, hand], goal.hand, posed,
                                             cfg.goal_distance)
    lengths = torch.ones(batch, dtype=torch.long, device=dev)
    reached = torch.zeros(batch, dtype=torch.bool, device=dev)
    steps = torch.zeros(batch, dtype=torch.long, device=dev)
    active = torch.ones(batch, dtype=torch.bool, device=dev)
    reason = torch.ones(batch, dtype=torch.long, device=dev)
    best, closest = goal_d[:, 0].clone(), goal_d[:, 0].clone()
    best_at = torch.zeros(batch, dtype=torch.long, device=dev)
    back = torch.arange(-feats.past_frames, 1, device=dev)  # the frame before the past too
    ahead = torch.arange(1, frames + 1, device=dev)
    bar = tqdm(total=math.ceil((cap - 1) / frames), desc="MNet roll-out", unit="step",
               disable=not progress, leave=False)
    feet = tuple(f.to(dev) for f in model.feet)
    # The stop test: one host read of ``active`` a step (and the active rows' indices).
    while bool(active.any()):
        idx = torch.nonzero(active).reshape(-1)
        now = lengths[idx] - 1
        rows = idx[:, None]
        hist = (now[:, None] + back).clamp_min(0)
        past = hist[:, 1:]
        inputs, R, _ = window_inputs(rot[rows, past], trans[rows, past],
                                     verts[idx, (now - 1).clamp_min(0)], verts[idx, now],
                                     shape[idx], goal.index(idx), hand, feats,
                                     past_vertices=verts[rows, hist], feet=feet)
        out = net(inputs)
        new_rot, new_trans, new_v = compose_frames(body, rest, idx, rot[idx, now],
                                                   trans[idx, now], R, out)
        gd, od = _distances(new_v[:, :, hand], goal.hand[idx],
                            None if posed is None else posed[idx], cfg.goal_distance)
        at = now[:, None] + ahead
        rot[rows, at], trans[rows, at], verts[rows, at] = new_rot, new_trans, new_v
        goal_d[rows, at], obj_d[rows, at] = gd, od
        hit = gd < cfg.goal_distance
        if surfaces is not None:
            hit &= od <= cfg.reach_distance  # NaN (not measured) compares False
        give_up = _give_up(gd, at, idx, best, closest, best_at, cfg, feats.fps)
        stop = hit | give_up
        first = torch.where(stop.any(1), stop.float().argmax(1), torch.full_like(now, frames))
        length = torch.minimum(now + 1 + torch.where(first < frames, first + 1, first),
                               torch.full_like(now, cap))
        pick = first.clamp(max=frames - 1)[:, None]
        lengths[idx] = length
        steps[idx] += 1
        done = (first < frames) | (length >= cap)
        ok = (first < frames) & (now + first + 2 <= cap)
        reached[idx] = ok & hit.gather(1, pick)[:, 0]
        reason[idx] = torch.where(ok, torch.where(reached[idx], 0, 2), 1)
        active[idx] = ~done
        bar.update(1)
    bar.close()
    longest = int(lengths.max())
    last = lengths - 1
    t = torch.arange(longest, device=dev)
    clamp = torch.minimum(t[None], last[:, None])
    rows = torch.arange(batch, device=dev)[:, None]
    return RolloutResult(rotations=rot[rows, clamp], translation=trans[rows, clamp],
                         lengths=lengths, reached=reached, steps=steps,
                         goal_distance=goal_d[rows, clamp], object_distance=obj_d[rows, clamp],
                         stop_reason=[STOP_REASONS[int(r)] for r in reason])


def _give_up(gd: torch.Tensor, at: torch.Tensor, idx: torch.Tensor, best: torch.Tensor,
             closest: torch.Tensor, best_at: torch.Tensor, cfg: RolloutConfig, fps: float
             ) -> torch.Tensor:
    """(B', F) where the motions ``idx`` give up (retreat or stall) over their new frames
    ``at`` (B', F) with goal distances ``gd``; updates, in place, their closest distance
    ``closest``, the last distance that improved on the one before by ``stall_margin``
    (``best``) and its frame ``best_at`` (only the frames up to a stop matter)."""
    out = torch.zeros_like(gd, dtype=torch.bool)
    b, c, b_at = best[idx], closest[idx], best_at[idx]
    for j in range(gd.shape[1]):
        d = gd[:, j]
        better = d < b - cfg.stall_margin
        b, b_at = torch.where(better, d, b), torch.where(better, at[:, j], b_at)
        c = torch.minimum(c, d)
        if cfg.retreat_distance is not None:
            out[:, j] |= d > c + cfg.retreat_distance
        if cfg.stall_seconds is not None:
            out[:, j] |= (at[:, j] - b_at) > cfg.stall_seconds * fps
    best[idx], closest[idx], best_at[idx] = b, c, b_at
    return out


@torch.no_grad()
def predict_frames(
    model: MotionModel,
    past_rotations: torch.Tensor,
    past_translation: torch.Tensor,
    previous_vertices: torch.Tensor,
    vertices: torch.Tensor,
    shape: torch.Tensor,
    goal: GoalContext,
    frames: int,
    past_vertices: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The next ``frames`` frames of B motions from any history, auto-regressively (the
    roll-out's step without stopping; e.g. to compare networks predicting 1, 5 or 10 frames
    per step over one horizon).

    Args:
        model: the MNet and its body model.
        past_rotations: (B, P, J, 3, 3) rotations of the last P frames (current last).
        past_translation: (B, P, 3) their root positions, meters.
        previous_vertices, vertices: (B, N, 3) body-sample vertices of the frame before the
            current one and of the current one.
        shape: (B, S) body shapes.
        goal: the B goal grasps (in the same frame as the history).
        frames: how many frames to predict.
        past_vertices: (B, P + 1, N, 3) body-sample vertices of the P past frames and the one
            before them (needed by a model with foot contacts; their last two are
            ``previous_vertices`` and ``vertices``).
    Returns:
        rotations (B, frames, J, 3, 3), translation (B, frames, 3), body-sample vertices
        (B, frames, N, 3), in the history's frame.
    """
    body, net, feats = model.body, model.net, model.features
    hist_r, hist_t = past_rotations.float(), past_translation.float()
    prev, cur = previous_vertices.float(), vertices.float()
    hist_v = None if past_vertices is None else past_vertices.float()
    if feats.contacts and hist_v is None:
        raise ValueError("this MNet reads foot contacts: pass past_vertices (B, P + 1, N, 3), "
                         "the body-sample vertices of the past frames and the one before.")
    feet = tuple(f.to(cur.device) for f in model.feet)
    rest = body.rest(shape.to(body.dtype), body.regions.body_sample.to(body.device))
    rows = torch.arange(shape.shape[0], device=shape.device)
    out_r, out_t, out_v = [], [], []
    made = 0
    while made < frames:
        inputs, R, _ = window_inputs(hist_r[:, -feats.past_frames:], hist_t[:, -feats.past_frames:],
                                     prev, cur, shape.float(), goal, model.hand, feats,
                                     past_vertices=None if hist_v is None
                                     else hist_v[:, -feats.past_frames - 1:], feet=feet)
        out = net(inputs)
        new_r, new_t, new_v = compose_frames(body, rest, rows, hist_r[:, -1], hist_t[:, -1], R,
                                             out)
        step = out.translation.shape[1]
        out_r.append(new_r)
        out_t.append(new_t)
        out_v.append(new_v)
        hist_r, hist_t = torch.cat([hist_r, new_r], 1), torch.cat([hist_t, new_t], 1)
        prev, cur = (cur if step == 1 else new_v[:, -2]), new_v[:, -1]
        if hist_v is not None:
            hist_v = torch.cat([hist_v, new_v], 1)
        made += step
    return (torch.cat(out_r, 1)[:, :frames], torch.cat(out_t, 1)[:, :frames],
            torch.cat(out_v, 1)[:, :frames])


def compose_frames(
    body: BodyModel,
    rest: RestState,
    rows: torch.Tensor,
    rotations: torch.Tensor,
    translation: torch.Tensor,
    R: torch.Tensor,
    out: MNetOutput,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The F frames of one MNet step in the world: its output composed with the current pose
    (``R_f = R_c ΔR`` per joint, ``t_f = t_c + R Δt``) and skinned (the body-sample vertices).
    The one composition of :func:`rollout`, :func:`predict_frames` and roll-out training
    (:mod:`goalgrasp.train.mnet_rollout`).

    Args:
        body: the body backend.
        rest: the rest state of the motions' body samples (``body.rest(shape, body_sample)``).
        rows: (B,) LongTensor: the rows of ``rest`` of the B windows.
        rotations: (B, J, 3, 3) current world rotations; translation: (B, 3) current root
            position, meters.
        R: (B, 3, 3) the current body frame (:func:`~goalgrasp.features.window_inputs`).
        out: the network's output for the B windows (F frames).
    Returns:
        rotations (B, F, J, 3, 3), root positions (B, F, 3) and body-sample vertices
        (B, F, N, 3), world frame, float32.
    """
    frames = out.translation.shape[1]
    new_rot = rotations[:, None] @ out.rotations
    new_trans = translation[:, None] + out.translation @ R.transpose(1, 2)
    new_v = body.pose(repeat_rest(rest, frames, rows), new_rot.flatten(0, 1).to(body.dtype),
                      new_trans.flatten(0, 1).to(body.dtype)).vertices.float()
    return new_rot, new_trans, new_v.reshape(len(rows), frames, -1, 3)


def _distances(hand: torch.Tensor, goal_hand: torch.Tensor, posed: PosedSurfaces | None,
               within: float) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, F) mean hand-to-goal distance of hand vertices (B, F, H, 3), and their smallest
    signed distance to the object, measured (it is the costly query) only for the frames whose
    goal distance is below ``within`` (NaN elsewhere, and without ``posed``, the B objects)."""
    gd = (hand - goal_hand[:, None]).norm(dim=-1).mean(-1)
    od = torch.full_like(gd, math.nan)
    near = gd < within
    if posed is None or not bool(near.any()):
        return gd, od
    for b in torch.nonzero(near.any(1)).reshape(-1).tolist():
        cols = torch.nonzero(near[b]).reshape(-1)
        pts = hand[b, cols].reshape(1, -1, 3)
        sd = posed[b].signed_distance(pts)
        od[b, cols] = sd.reshape(len(cols), -1).min(-1).values
    return gd, od
