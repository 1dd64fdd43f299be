"""MNet's training set: motion windows in the current frame's body coordinates (DESIGN §7).

Source: sequence files (``DIR/**/*.npz``, :mod:`goalgrasp.data.sequence`) of approach-and-grasp
motions, e.g. ``goalgrasp corpus motions`` (30 fps, the grasp at ``grasp_frame``; frames after
it are ignored). The split is the sequence's ``split`` field.

**Window** around a *current* frame ``c`` of a sequence whose grasp frame is ``g``: the
``past_frames`` frames ending at ``c`` (earlier than frame 0: frame 0 repeated, as a roll-out
starts from a padded start pose), the ``future_frames`` frames after ``c`` (later than ``g``:
the goal frame repeated, the motion ends there) and the goal frame ``g`` itself. Windows are
taken at ``c = 0, stride, 2 stride, ... < g`` (the paper: stride 1).

**Inputs**: those of :func:`goalgrasp.features.window_inputs` (a
:class:`~goalgrasp.features.WindowInputs`, in the current frame's body frame), against the
goal of :func:`goalgrasp.features.goal_context`, with the settings of
:class:`~goalgrasp.features.MNetFeatureConfig`.

**Targets** (F = ``future_frames``; in the current body frame, like the inputs):
``target_rotations`` (F, J, 3, 3) pose change ``R_c^T R_f`` of every joint (for the root: of
its world orientation, which equals that of its frame orientation); ``target_translation``
(F, 3) root translation change ``R^T (t_f - t_c)``; ``target_vertices`` (F, N, 3) the future
body-sample vertices (vertex offsets = these minus ``vertices``); ``target_hand_goal``
(F, H, 3) the future hand-to-goal vectors (their change = these minus ``hand_to_goal``).

With ``MNetFeatureConfig.contacts``: the input ``past_contacts`` (P, 2) and the target
``target_contacts`` (F, 2), the foot contacts (:func:`goalgrasp.features.foot_contacts`) of
the past and the future frames, each measured against the frame before it.

**Input noise** (:class:`~goalgrasp.data.mnet_noise.MNetInputNoise`, training split only;
issue 15): the frames before the current one perturbed (:mod:`goalgrasp.data.mnet_noise`).

**Roll-out truth** (``rollout_steps`` K > 1, training split; issue 15): the truth of K - 1
further steps for roll-out training (:mod:`goalgrasp.data.mnet_steps`); the other keys are
exactly those of K = 1.

**Storage.** Windows overlap 21-fold, so the shards hold per-frame quantities (rotations,
translations, skinned body-sample vertices in the world) and per-sequence ones (shape, goal
BPS, object centre), and :class:`MNetWindowDataset` assembles a batch of windows from them
(vectorised, :meth:`MNetWindowDataset.__getitems__`): about 8 KB per frame instead of
~130 KB per window. Layout: ``index.json``, ``bps.pt``, ``SPLIT_NNNNN.pt`` (up to
``shard_size`` sequences each); rebuilt incrementally like :mod:`goalgrasp.data.gnet_set`.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence as SequenceABC
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from goalgrasp.body import BodyModel
from goalgrasp.data.gnet_set import regions_digest
from goalgrasp.data.mnet_noise import MNetInputNoise, perturb_history
from goalgrasp.data.mnet_steps import rollout_goal, rollout_truth
from goalgrasp.data.sequence import Sequence, load_sequence, resolve_object
from goalgrasp.data.shards import (
    ShardedSplit,
    atomic_write,
    open_feature_folder,
    read_index,
    write_index,
)
from goalgrasp.features import (
    GoalContext,
    MNetFeatureConfig,
    body_frame,
    directions_to_frame,
    foot_contacts,
    foot_positions,
    goal_bps,
    object_centre_local,
    points_to_frame,
    region_positions,
    window_inputs,
)
from goalgrasp.objects import BPSBasis
from goalgrasp.objects.catalogue import find_gso_dir

__all__ = [
    "MNET_FEATURES_VERSION",
    "MNetInputNoise",
    "MNetWindowDataset",
    "build_mnet_features",
    "collate_windows",
    "rollout_goal",
    "sequence_frames",
    "window_targets",
]


MNET_FEATURES_VERSION = 1
_FRAME_KEYS = ("rotations", "translation", "vertices")
_SEQ_KEYS = ("shape", "goal_bps", "object_centre", "starts", "lengths")


# --- windows ---------------------------------------------------------------------------------
def window_targets(
    rotations: torch.Tensor,
    future_rotations: torch.Tensor,
    translation: torch.Tensor,
    future_translation: torch.Tensor,
    future_vertices: torch.Tensor,
    goal: GoalContext,
    hand_positions: torch.Tensor,
    R: torch.Tensor,
    origin: torch.Tensor,
) -> dict[str, torch.Tensor]:
    """The targets of B windows (module docstring) from world-frame quantities.

    Args:
        rotations: (B, J, 3, 3) current rotations; translation: (B, 3) current root position.
        future_rotations: (B, F, J, 3, 3); future_translation: (B, F, 3);
        future_vertices: (B, F, N, 3) body-sample vertices of the F future frames.
        goal: the B goals; hand_positions: (H,) as
            :func:`~goalgrasp.features.window_inputs`.
        R, origin: the current body frame (from :func:`~goalgrasp.features.window_inputs`).
    """
    fut_v = points_to_frame(future_vertices, R, origin)
    goal_hand = points_to_frame(goal.hand, R, origin)
    return {
        "target_rotations": (rotations.transpose(-1, -2)[:, None] @ future_rotations).float(),
        "target_translation": directions_to_frame(future_translation - translation[:, None],
                                                  R).float(),
        "target_vertices": fut_v.float(),
        "target_hand_goal": (goal_hand[:, None] - fut_v[:, :, hand_positions]).float(),
    }


def _stored_goal(t: dict[str, torch.Tensor], seq: torch.Tensor, last: torch.Tensor,
                 hand: torch.Tensor) -> GoalContext:
    """The goals of the sequences ``seq`` (B,) of a shard's tensors ``t``, whose goal (grasp)
    frames are the rows ``last`` (B,) of its per-frame tensors; ``hand``: the right-hand
    positions within the body sample."""
    rot, trans, verts = t["rotations"], t["translation"], t["vertices"]
    return GoalContext(rotations=rot[last], translation=trans[last], vertices=verts[last],
                       hand=verts[last][:, hand], bps=t["goal_bps"][seq],
                       frame=body_frame(rot[last, 0], trans[last])[0],
                       object_centre=t["object_centre"][seq])


# --- building the shards ---------------------------------------------------------------------
@torch.no_grad()
def sequence_frames(body: BodyModel, seq: Sequence, centre_local: np.ndarray, bps: BPSBasis
                    ) -> dict[str, torch.Tensor]:
    """Per-frame and per-sequence quantities of one sequence up to its grasp frame (what a
    shard stores): ``rotations`` (T, J, 3, 3), ``translation`` (T, 3), ``vertices`` (T, N, 3)
    world body-sample vertices, ``shape`` (S,), ``goal_bps`` (K, 3), ``object_centre`` (3,);
    T = grasp_frame + 1.

    Args:
        body: the backend the sequence was made for.
        seq: the sequence.
        centre_local: (3,) the object's bounding-box centre in its canonical frame.
        bps: the basis.
    """
    g = int(seq.grasp_frame)
    rot = torch.as_tensor(seq.rotations[: g + 1], dtype=body.dtype, device=body.device)
    trans = torch.as_tensor(seq.translation[: g + 1], dtype=body.dtype, device=body.device)
    shape = torch.as_tensor(seq.shape, dtype=body.dtype, device=body.device)[None]
    rest = body.rest(shape, body.regions.body_sample.to(body.device))
    verts = torch.cat([body.pose(rest, rot[s:s + 256], trans[s:s + 256]).vertices
                       for s in range(0, len(rot), 256)]).float().cpu()
    pose = seq.object_pose[g].astype(np.float64)
    centre = torch.as_tensor(pose[:3, :3] @ centre_local + pose[:3, 3], dtype=torch.float32)
    hand = verts[g][region_positions(body, body.regions.right_hand_sample)]
    frame, origin = body_frame(rot[g:g + 1, 0].float().cpu(), trans[g:g + 1].float().cpu())
    return {"rotations": rot.float().cpu(), "translation": trans.float().cpu(),
            "vertices": verts, "shape": shape[0].float().cpu(),
            "goal_bps": goal_bps(bps, hand[None], frame, origin, centre[None])[0],
            "object_centre": centre}


def build_mnet_features(
    data_dir: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    body: BodyModel,
    config: MNetFeatureConfig | None = None,
    gso_dir: str | os.PathLike[str] | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Build (or bring up to date) the shards of every motion sequence under ``data_dir``.

    Args:
        data_dir: folder searched recursively for ``*.npz`` sequence files.
        out_dir: the features folder (created; reused incrementally).
        body: the backend the sequences were made for (float32 recommended).
        config: feature settings (only :meth:`MNetFeatureConfig.stored` affects the shards).
        gso_dir: GSO object folder for ``gso:`` objects (see ``objects.catalogue.find_gso_dir``).
        progress: show a tqdm bar.
    Returns:
        The index (also ``out_dir/index.json``): ``shards`` (file, split, sequences,
        frames, per-sequence lengths), ``sources``, ``skipped`` (file -> reason), ``settings``.
    Raises:
        ValueError: no sequence file under ``data_dir``, or none usable (e.g. only static
            grasps: a motion needs a grasp frame > 0).
    """
    data_dir, out = Path(data_dir), Path(out_dir)
    config = config or MNetFeatureConfig()
    files = sorted(p for p in data_dir.rglob("*.npz") if not p.name.startswith("."))
    if not files:
        raise ValueError(f"no sequence files (*.npz) under {str(data_dir)!r}; make motions with "
                         "`goalgrasp corpus motions --grasps G --n N --out DIR` and pass "
                         "DIR/motions.")
    settings = {"version": MNET_FEATURES_VERSION, "kind": "mnet", "body_model": body.name,
                "num_joints": body.num_joints, "regions": regions_digest(body),
                "config": config.stored()}
    folder = open_feature_folder(out, data_dir, files, settings, config.bps_points,
                                 config.bps_radius, config.bps_seed, "MNet")
    index, stat, bps, pending = folder.index, folder.stat, folder.bps, folder.pending
    gso = find_gso_dir(data_dir, gso_dir)
    centres: dict[str, np.ndarray | str] = {}
    pieces: dict[str, list[tuple[str, Sequence, dict[str, torch.Tensor]]]] = {}
    bar = tqdm(total=len(pending), desc="MNet features", disable=not progress, unit="seq")
    for path in pending:
        rel = str(path.relative_to(data_dir))
        try:
            seq = load_sequence(path)
            problem = _sequence_problem(seq, body, config)
            if problem:
                raise ValueError(problem)
            if seq.object_source not in centres:
                try:
                    centres[seq.object_source] = object_centre_local(resolve_object(seq, gso))
                except (ValueError, FileNotFoundError) as exc:
                    centres[seq.object_source] = f"object: {exc}"
            centre = centres[seq.object_source]
            if isinstance(centre, str):
                raise ValueError(centre)
            item = sequence_frames(body, seq, centre, bps)
        except (ValueError, FileNotFoundError) as exc:
            index["skipped"][rel] = str(exc)
            warnings.warn(f"skipping {rel}: {exc}", UserWarning, stacklevel=2)
        else:
            split = pieces.setdefault(seq.split, [])
            split.append((rel, seq, item))
            if len(split) >= config.shard_size:
                _write_shard(out, seq.split, split, stat, index)
                split.clear()
                write_index(out, index)
        bar.update(1)
    for split, items in pieces.items():
        if items:
            _write_shard(out, split, items, stat, index)
    bar.close()
    write_index(out, index)
    if not index["shards"]:
        first = next(iter(index["skipped"].items()), ("?", "?"))
        raise ValueError(f"no usable motion under {str(data_dir)!r} ({len(index['skipped'])} "
                         f"skipped; first: {first[0]}: {first[1]}).")
    return index


def _sequence_problem(seq: Sequence, body: BodyModel, config: MNetFeatureConfig) -> str | None:
    if seq.body_model != body.name or seq.num_joints != body.num_joints:
        return (f"made for {seq.body_model} with {seq.num_joints} joints, not {body.name} with "
                f"{body.num_joints}")
    if abs(seq.fps - config.fps) > 1e-6:
        return f"at {seq.fps} fps, not {config.fps}; resample it to {config.fps} fps"
    if not 0 < int(seq.grasp_frame) < seq.num_frames:
        return (f"grasp_frame {seq.grasp_frame} of {seq.num_frames} frames: a motion needs "
                "frames before its grasp (a static grasp has none)")
    return None


def _write_shard(out: Path, split: str, items, stat, index) -> None:
    number = sum(1 for sh in index["shards"] if sh["split"] == split)
    name = f"{split}_{number:05d}.pt"
    lengths = torch.tensor([len(it[2]["rotations"]) for it in items])
    tensors = {k: torch.cat([it[2][k] for it in items]).contiguous() for k in _FRAME_KEYS}
    tensors.update({k: torch.stack([it[2][k] for it in items]).contiguous()
                    for k in ("shape", "goal_bps", "object_centre")})
    tensors["lengths"] = lengths
    tensors["starts"] = torch.cumsum(lengths, 0) - lengths
    shard = {"tensors": tensors, "files": [it[0] for it in items],
             "object_sources": [it[1].object_source for it in items]}
    atomic_write(out / name, lambda p: torch.save(shard, p))
    index["shards"].append({"file": name, "split": split, "sequences": len(items),
                            "frames": int(lengths.sum()), "lengths": lengths.tolist()})
    for rel, _, _ in items:
        index["sources"][rel] = {"stat": stat[rel], "shard": name, "split": split}


# --- reading the shards ----------------------------------------------------------------------
class MNetWindowDataset(ShardedSplit):
    """The windows of one split (module docstring), assembled from shards loaded on demand.

    An item is a dict of float32 tensors: the inputs (those of
    :class:`~goalgrasp.features.WindowInputs` present for the config, and
    ``current_rotations``) and the targets. :meth:`__getitems__` assembles a
    whole batch at once (``torch.utils.data.DataLoader`` calls it; pass
    :func:`collate_windows`). ``shard_sizes`` (windows per shard) lets the trainer use the
    shard-aware sampler.

    Args:
        features_dir: a folder written by :func:`build_mnet_features`.
        split: "train", "validation" or "test".
        config: window settings (past/future frames, stride, goal_body); its stored part
            must match the folder's.
        body: the backend (gives the hand positions); its regions must match the folder's.
        max_cached_shards: shards kept in memory.
        noise: perturb the past frames (:class:`MNetInputNoise`; None or inactive: no noise,
            the windows are exactly those of the shards).
        rollout_steps: K; above 1 the windows also hold the truth of K - 1 further roll-out
            steps (module docstring, "Roll-out truth").
        step_frames: frames between the roll-out steps' current frames (the network's
            ``future_frames``; default the windows' ``future_frames``).
    Raises:
        ValueError: a folder of another kind or settings, no motion of ``split``, or
            ``rollout_steps`` < 1 or ``step_frames`` outside 1..``future_frames``.
    """

    item_name = "window"

    def __init__(self, features_dir: str | os.PathLike[str], split: str,
                 config: MNetFeatureConfig, body: BodyModel, max_cached_shards: int = 8,
                 noise: MNetInputNoise | None = None, rollout_steps: int = 1,
                 step_frames: int | None = None) -> None:
        step_frames = config.future_frames if step_frames is None else int(step_frames)
        if int(rollout_steps) < 1:
            raise ValueError(f"rollout_steps must be >= 1 (1: no roll-out), got {rollout_steps}.")
        if not 1 <= step_frames <= config.future_frames:
            raise ValueError(f"step_frames must be in 1..{config.future_frames} (the windows' "
                             f"future_frames), got {step_frames}.")
        self.rollout_steps, self.step_frames = int(rollout_steps), step_frames
        root = Path(features_dir)
        index = read_index(root)
        if index is None or index.get("settings", {}).get("kind") != "mnet":
            raise ValueError(f"{str(root)!r} holds no MNet features; build them with "
                             "build_mnet_features(data_dir, features_dir, body).")
        if index["settings"]["config"] != config.stored():
            raise ValueError(f"{str(root)!r} was built with other settings "
                             f"({index['settings']['config']}); rebuild it with "
                             "build_mnet_features or pass the same config.")
        if index["settings"]["regions"] != regions_digest(body):
            raise ValueError(f"{str(root)!r} was built with other {body.name} vertex "
                             "regions; rebuild it.")
        self.config, self.split = config, split
        shards = [s for s in index["shards"] if s["split"] == split]
        if not shards:
            splits = sorted({s["split"] for s in index["shards"]})
            raise ValueError(f"no {split!r} motions in {str(root)!r}; splits there: "
                             f"{splits}.")
        self.hand = region_positions(body, body.regions.right_hand_sample)
        self.feet = foot_positions(body)
        self.noise = noise if noise is not None and noise.active else None
        self.body = body
        self._windows: list[tuple[torch.Tensor, torch.Tensor]] = []
        self._open(root, shards, max_cached_shards)
        sizes = []
        for k, entry in enumerate(shards):
            lengths = entry.get("lengths") or self.shard(k)["tensors"]["lengths"].tolist()
            seq = torch.cat([torch.full((len(range(0, int(n) - 1, config.stride)),), i)
                             for i, n in enumerate(lengths)])
            cur = torch.cat([torch.arange(0, int(n) - 1, config.stride) for n in lengths])
            self._windows.append((seq, cur))
            sizes.append(len(seq))
        self._set_sizes(sizes)

    def window(self, i: int) -> tuple[str, int]:
        """(sequence file relative to the data folder, current frame) of item ``i``."""
        k, j = self.locate(int(i))
        seq, cur = self._windows[k]
        return self.shard(k)["files"][int(seq[j])], int(cur[j])

    def sequence_ids(self) -> list[tuple[int, int]]:
        """(shard, sequence within it) of every sequence of the split, in storage order."""
        return [(k, i) for k, entry in enumerate(self.shards)
                for i in range(int(entry["sequences"]))]

    def sequence(self, shard: int, number: int) -> tuple[dict[str, torch.Tensor], GoalContext]:
        """One stored sequence up to its grasp frame (T frames, world): ``rotations``
        (T, J, 3, 3), ``translation`` (T, 3), ``vertices`` (T, N, 3) body-sample vertices,
        ``shape`` (S,), and its goal (a batch of one, as the windows' goal)."""
        t = self.shard(shard)["tensors"]
        first, count = int(t["starts"][number]), int(t["lengths"][number])
        frames = slice(first, first + count)
        seq = torch.tensor([number])
        goal = _stored_goal(t, seq, torch.tensor([first + count - 1]), self.hand)
        return ({"rotations": t["rotations"][frames], "translation": t["translation"][frames],
                 "vertices": t["vertices"][frames], "shape": t["shape"][number]}, goal)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        return {k: v[0] for k, v in self.__getitems__([int(i)]).items()}

    def __getitems__(self, indices: SequenceABC[int]) -> dict[str, torch.Tensor]:
        """A batch of windows as one dict of (B, ...) tensors, in the order of ``indices``."""
        located = [self.locate(int(i)) for i in indices]
        groups: dict[int, list[int]] = {}
        for row, (k, _) in enumerate(located):
            groups.setdefault(k, []).append(row)
        out: dict[str, torch.Tensor] = {}
        for k, rows in groups.items():
            seq, cur = self._windows[k]
            j = torch.tensor([located[r][1] for r in rows])
            part = self._assemble(self.shard(k)["tensors"], seq[j], cur[j])
            if len(groups) == 1:
                out = part
                break
            sel = torch.tensor(rows)
            for key, value in part.items():
                if key not in out:
                    out[key] = value.new_empty((len(located), *value.shape[1:]))
                out[key][sel] = value
        out["item"] = torch.as_tensor([int(i) for i in indices])
        return out

    def _assemble(self, t: dict[str, torch.Tensor], seq: torch.Tensor, cur: torch.Tensor
                  ) -> dict[str, torch.Tensor]:
        cfg = self.config
        start, last = t["starts"][seq], t["starts"][seq] + t["lengths"][seq] - 1
        # the P past frames and the one before them (the current frame last)
        hist = start[:, None] + (cur[:, None] + torch.arange(-cfg.past_frames, 1)).clamp_min(0)
        now = start + cur
        future = torch.minimum(now[:, None] + torch.arange(1, cfg.future_frames + 1),
                               last[:, None])
        rot, trans, verts = t["rotations"], t["translation"], t["vertices"]
        goal = _stored_goal(t, seq, last, self.hand)
        h_rot, h_trans, h_verts = rot[hist], trans[hist], verts[hist]
        if self.noise is not None:
            h_rot, h_trans, h_verts = perturb_history(
                self.noise, self.body, cfg.contacts, self.feet, hist, seq, h_rot, h_trans,
                h_verts, t["shape"][seq])
        inputs, R, origin = window_inputs(h_rot[:, 1:], h_trans[:, 1:], h_verts[:, -2],
                                          h_verts[:, -1], t["shape"][seq], goal, self.hand, cfg,
                                          past_vertices=h_verts, feet=self.feet)
        targets = window_targets(rot[now], rot[future], trans[now], trans[future],
                                 verts[future], goal, self.hand, R, origin)
        if cfg.contacts:
            before = torch.cat([now[:, None], future[:, :-1]], dim=1)
            targets["target_contacts"] = foot_contacts(
                verts[future], verts[before], self.feet, cfg.fps, cfg.contact_height,
                cfg.contact_speed).float()
        out = {**inputs.to_dict(), **targets}
        if self.rollout_steps > 1:
            out.update(rollout_truth(t, start, last, cur, (h_rot, h_trans, h_verts), goal,
                                     self.rollout_steps, self.step_frames, cfg, self.feet))
        return out


def collate_windows(items: dict[str, torch.Tensor] | list[dict[str, torch.Tensor]]
                    ) -> dict[str, torch.Tensor]:
    """DataLoader ``collate_fn``: a batch dict from :meth:`MNetWindowDataset.__getitems__`
    passes through; a list of item dicts is stacked."""
    if isinstance(items, dict):
        return items
    return {k: torch.stack([it[k] for it in items]) for k in items[0]}
