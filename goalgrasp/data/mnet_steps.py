"""The roll-out truth of MNet's training windows (issue 15), for roll-out training
(:mod:`goalgrasp.train.mnet_rollout`): :class:`~goalgrasp.data.mnet_set.MNetWindowDataset`
with ``rollout_steps`` K > 1 (training split) adds these keys to each window.

The network is run K times from a window, each step ``step_frames`` s frames (the network's
``future_frames``) after the one before, as a roll-out steps, so a window also holds the
truth of the steps k = 1 .. K-1: the window at the current frame ``c + k s`` of the same
sequence. Its targets cannot be expressed in its body frame beforehand (in training the
current frame of step k is the network's own), so they are the world-frame future frames:
``rollout_rotations`` (K-1, F, J, 3, 3), ``rollout_translation`` (K-1, F, 3),
``rollout_vertices`` (K-1, F, N, 3), with contacts ``rollout_contacts`` (K-1, F, 2) (of the
true frames, each against the true frame before it); the future frames ``c + k s + 1 ..``
repeat the goal frame after ``g`` as any window's. ``rollout_current`` (K,) holds the steps'
current frames ``c + k s`` (sequence frame numbers) and ``rollout_valid`` (K-1,) whether step
k is a window of its own, ``c + k s < g`` (the windows' own range): near the sequence end the
roll-out is shorter, the later steps are masked out (a window is never dropped, so the
windows and their order are those of K = 1). What step 1 builds its inputs from:
``rollout_history_rotations`` (P + 1, J, 3, 3), ``rollout_history_translation`` (P + 1, 3),
``rollout_history_vertices`` (P + 1, N, 3), the window's frames from the one before the past
ones to the current one, in the world and as the inputs saw them (with the input noise), and
the goal (``rollout_goal_rotations`` (J, 3, 3), ``rollout_goal_translation`` (3,),
``rollout_goal_vertices`` (N, 3), ``rollout_goal_bps`` (K, 3) in the goal's body frame,
``rollout_goal_frame`` (3, 3), ``rollout_object_centre`` (3,); :func:`rollout_goal` makes the
:class:`~goalgrasp.features.GoalContext` back). The other keys are exactly those of K = 1."""

from __future__ import annotations

import torch

from goalgrasp.features import GoalContext, MNetFeatureConfig, foot_contacts

__all__ = ["ROLLOUT_GOAL_KEYS", "rollout_goal", "rollout_truth"]

#: Batch key -> :class:`~goalgrasp.features.GoalContext` field of the windows' goals.
ROLLOUT_GOAL_KEYS = {"rollout_goal_rotations": "rotations",
                     "rollout_goal_translation": "translation",
                     "rollout_goal_vertices": "vertices", "rollout_goal_bps": "bps",
                     "rollout_goal_frame": "frame", "rollout_object_centre": "object_centre"}


def rollout_goal(batch: dict[str, torch.Tensor], hand_positions: torch.Tensor) -> GoalContext:
    """The :class:`~goalgrasp.features.GoalContext` of a batch of roll-out windows (module
    docstring: the ``rollout_goal_*`` keys; ``hand_positions`` (H,): the right-hand sample
    within the body sample)."""
    parts = {field: batch[key] for key, field in ROLLOUT_GOAL_KEYS.items()}
    return GoalContext(hand=parts["vertices"][:, hand_positions], **parts)


def rollout_truth(t: dict[str, torch.Tensor], start: torch.Tensor, last: torch.Tensor,
                  cur: torch.Tensor, history: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
                  goal: GoalContext, steps: int, step_frames: int, cfg: MNetFeatureConfig,
                  feet: tuple[torch.Tensor, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The roll-out keys (module docstring) of B windows.

    Args:
        t: a shard's tensors (per-frame ``rotations``, ``translation``, ``vertices``).
        start: (B,) the rows of the sequences' first frames; last: (B,) those of their goal
            (grasp) frames; cur: (B,) the windows' current frames (sequence frame numbers).
        history: the windows' frames as the inputs saw them (noise included): rotations
            (B, P + 1, J, 3, 3), root positions (B, P + 1, 3), body-sample vertices
            (B, P + 1, N, 3), world.
        goal: the windows' goals.
        steps: K; step_frames: s.
        cfg: the window settings; feet: :func:`~goalgrasp.features.foot_positions`.
    """
    h_rot, h_trans, h_verts = history
    current = cur[:, None] + step_frames * torch.arange(steps)  # (B, K) frame numbers
    grasp = (last - start)[:, None]
    later = start[:, None] + current[:, 1:]
    future = torch.minimum(later[..., None] + torch.arange(1, cfg.future_frames + 1),
                           last[:, None, None])
    rot, trans, verts = t["rotations"], t["translation"], t["vertices"]
    out = {"rollout_rotations": rot[future], "rollout_translation": trans[future],
           "rollout_vertices": verts[future], "rollout_current": current,
           "rollout_valid": current[:, 1:] < grasp,
           "rollout_history_rotations": h_rot, "rollout_history_translation": h_trans,
           "rollout_history_vertices": h_verts}
    out.update({key: getattr(goal, field) for key, field in ROLLOUT_GOAL_KEYS.items()})
    if cfg.contacts:
        before = torch.cat([torch.minimum(later, last[:, None])[..., None],
                            future[..., :-1]], dim=-1)
        out["rollout_contacts"] = foot_contacts(
            verts[future], verts[before], feet, cfg.fps, cfg.contact_height,
            cfg.contact_speed).float()
    return out
