"""GNet's training set: per-grasp features precomputed once into shards, streamed back.

Source: sequence files (``DIR/**/*.npz``, :mod:`goalgrasp.data.sequence`): the T = 1 grasps
of ``goalgrasp corpus grasps`` or any sequence, of which the ``grasp_frame`` is used. The split
is the sequence's ``split`` field (train / validation / test, by object).

Each grasp is expressed in its *approach frame*
(:func:`goalgrasp.features.approach_frame`: the object centre at x = y = 0, the direction from
the body's root at the grasp frame towards the object along +x).

Per grasp (all in the approach frame, meters, float32): ``rotations`` (J, 3, 3),
``translation`` (3,), ``shape`` (S,), ``object_translation`` (3,) the object centre,
``object_pose`` (4, 4) object-to-frame, ``bps`` (K,) BPS distances of the object
(:class:`~goalgrasp.objects.BPSBasis` at the centre, on surface samples), ``body_vertices``
(400, 3) body-sample vertices, ``body_offsets`` (400, 3) and ``hand_offsets`` (99, 3) from the
body-sample / right-hand-sample vertices to the nearest point of the object surface (exact,
:class:`~goalgrasp.objects.ObjectSurface`: the quantity refinement measures),
``head_direction`` (3,), ``approach_yaw`` () and ``origin`` (3,) (the frame in the world).
Only the needed vertices are skinned (``body.rest(shape, vertex_ids)``).

Layout of a features folder: ``index.json`` (settings, sources with size and mtime, shards),
``bps.pt`` (the basis), ``SPLIT_NNNNN.pt`` shards of up to ``shard_size`` grasps. A rebuild is
incremental: new sequence files go into new shards; changed settings, a different body model,
or a changed or removed source rebuild everything.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from goalgrasp.body import BodyModel
from goalgrasp.data.sequence import Sequence, load_sequence, resolve_object
from goalgrasp.data.shards import (
    ShardedSplit,
    atomic_write,
    open_feature_folder,
    read_index,
    write_index,
)
from goalgrasp.features import (
    approach_frame,
    head_direction,
    object_centre_local,
    points_to_frame,
    pose_to_frame,
)
from goalgrasp.objects import BPSBasis, ObjectMesh, ObjectSurface, PosedSurfaces, sample_surface
from goalgrasp.objects.catalogue import find_gso_dir

__all__ = [
    "FEATURES_VERSION",
    "GNetFeatureConfig",
    "GNetShardDataset",
    "GraspObject",
    "ShardSampler",
    "build_gnet_features",
    "grasp_features",
    "hand_sample_positions",
    "regions_digest",
]


FEATURES_VERSION = 1
_TENSOR_KEYS = ("rotations", "translation", "shape", "object_translation", "object_pose", "bps",
                "body_vertices", "body_offsets", "hand_offsets", "head_direction",
                "approach_yaw", "origin")


@dataclass
class GNetFeatureConfig:
    """Settings of the precomputed features (a change rebuilds the shards)."""

    bps_points: int = 1024
    """Basis points of the object BPS."""
    bps_radius: float = 0.15
    """Radius of the BPS ball, meters."""
    bps_seed: int = 0
    """Seed of the basis draw."""
    bps_surface_samples: int = 4096
    """Object surface samples the BPS distances are measured to."""
    shard_size: int = 256
    """Grasps per shard file."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def regions_digest(body: BodyModel) -> str:
    """Short hash of the body's vertex regions (stored with features and checkpoints)."""
    text = json.dumps(body.regions.to_dict(), sort_keys=True).encode()
    return hashlib.sha256(text).hexdigest()[:16]


# --- features of a batch of grasps ------------------------------------------------------------
class GraspObject:
    """What the features need of one object, computed once (canonical frame).

    Attributes: ``mesh``, ``surface`` (its :class:`ObjectSurface`), ``samples`` (N, 3) surface
    samples for the BPS (seed 0), ``centre`` (3,) bounding-box centre, meters.

    Args:
        obj: the object.
        n_samples: BPS surface samples (``GNetFeatureConfig.bps_surface_samples``).
    """

    def __init__(self, obj: ObjectMesh, n_samples: int = 4096) -> None:
        self.mesh = obj
        self.surface = ObjectSurface.from_object(obj)
        self.samples = torch.as_tensor(sample_surface(obj, n_samples, seed=0)[0])
        self.centre = torch.as_tensor(object_centre_local(obj), dtype=torch.float32)


@torch.no_grad()
def grasp_features(
    body: BodyModel,
    sequences: list[Sequence],
    objects: list[GraspObject],
    bps: BPSBasis,
) -> dict[str, torch.Tensor]:
    """Features of grasps (module docstring), batched; one body-model call for the batch.

    Args:
        body: the body backend the sequences were made for.
        sequences: B sequences (their ``grasp_frame`` is used).
        objects: B per-object caches (the same object may repeat).
        bps: the BPS basis.
    Returns:
        name -> (B, ...) float32 tensors, keys :data:`_TENSOR_KEYS`.
    """
    g = [s.grasp_frame for s in sequences]
    rot = torch.as_tensor(np.stack([s.rotations[i] for s, i in zip(sequences, g, strict=True)]))
    trans = torch.as_tensor(np.stack([s.translation[i] for s, i in zip(sequences, g,
                                                                         strict=True)]))
    shape = torch.as_tensor(np.stack([s.shape for s in sequences]))
    opose = torch.as_tensor(np.stack([s.object_pose[i] for s, i in zip(sequences, g,
                                                                         strict=True)]))
    centre_local = torch.stack([o.centre for o in objects])
    centre = (opose[:, :3, :3] @ centre_local[..., None])[..., 0] + opose[:, :3, 3]
    R, origin, yaw = approach_frame(centre, (centre - trans)[:, :2])
    root, trans_f = pose_to_frame(rot[:, 0], trans, R, origin)
    rot = rot.clone()
    rot[:, 0] = root
    opose_f = opose.clone()
    opose_f[:, :3, :3] = R.transpose(1, 2) @ opose[:, :3, :3]
    opose_f[:, :3, 3] = points_to_frame(opose[:, :3, 3], R, origin)
    centre_f = points_to_frame(centre, R, origin)

    regions = body.regions
    n_body = len(regions.body_sample)
    ids = torch.cat([regions.body_sample, regions.head_pair])
    rest = body.rest(shape.to(body.dtype), ids)
    verts = body.pose(rest, rot.to(body.dtype), trans_f.to(body.dtype)).vertices.float()
    body_v = verts[:, :n_body]
    head = head_direction(verts[:, n_body:], torch.tensor([0, 1]))
    hand_pos = hand_sample_positions(body)

    body_off = PosedSurfaces([o.surface for o in objects], opose_f).nearest(body_v).offsets
    samples = torch.empty(len(sequences), objects[0].samples.shape[0], 3)
    by_object: dict[int, list[int]] = {}
    for i, o in enumerate(objects):
        by_object.setdefault(id(o), []).append(i)
    for rows in by_object.values():
        data = objects[rows[0]]
        sel = torch.tensor(rows)
        pts = data.samples[None] @ opose_f[sel, :3, :3].transpose(1, 2) + opose_f[sel, None, :3, 3]
        samples[sel] = pts
    return {
        "rotations": rot.float(),
        "translation": trans_f.float(),
        "shape": shape.float(),
        "object_translation": centre_f.float(),
        "object_pose": opose_f.float(),
        "bps": bps.encode_distances(samples, centre_f).float(),
        "body_vertices": body_v,
        "body_offsets": body_off,
        "hand_offsets": body_off[:, hand_pos],
        "head_direction": head,
        "approach_yaw": yaw.float(),
        "origin": origin.float(),
    }


def hand_sample_positions(body: BodyModel) -> torch.Tensor:
    """Positions of ``right_hand_sample`` within ``body_sample`` (the sample contains it)."""
    sample, hand = body.regions.body_sample, body.regions.right_hand_sample
    where = {int(v): i for i, v in enumerate(sample.tolist())}
    missing = [int(v) for v in hand.tolist() if int(v) not in where]
    if missing:
        raise ValueError(f"right_hand_sample has {len(missing)} vertices outside body_sample; "
                         "GNet needs the hand sample inside the body sample (regions.py).")
    return torch.tensor([where[int(v)] for v in hand.tolist()])


# --- building the shards ----------------------------------------------------------------------
def build_gnet_features(
    data_dir: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    body: BodyModel,
    config: GNetFeatureConfig | None = None,
    gso_dir: str | os.PathLike[str] | None = None,
    progress: bool = True,
    chunk: int = 2048,
) -> dict[str, Any]:
    """Build (or bring up to date) the feature shards of every sequence under ``data_dir``.

    Args:
        data_dir: folder searched recursively for ``*.npz`` sequence files.
        out_dir: the features folder (created); may be reused across calls (incremental).
        body: the body backend the sequences were made for (float32 recommended).
        config: feature settings.
        gso_dir: GSO object folder for ``gso:`` objects (default: ``$GOALGRASP_GSO_DIR`` or the
            corpus' ``config.json``).
        progress: show a tqdm bar.
        chunk: sequences held in memory at once (grouped by object inside a chunk).
    Returns:
        The index (also written to ``out_dir/index.json``): ``shards`` (file, split, count),
        ``sources``, ``skipped`` (file -> reason) and the settings.
    Raises:
        ValueError: no sequence file under ``data_dir``, or none usable.
    """
    data_dir, out = Path(data_dir), Path(out_dir)
    config = config or GNetFeatureConfig()
    files = sorted(p for p in data_dir.rglob("*.npz") if not p.name.startswith("."))
    if not files:
        raise ValueError(f"no sequence files (*.npz) under {str(data_dir)!r}; make a corpus "
                         "with `goalgrasp corpus grasps --out DIR` and pass DIR/grasps.")
    settings = {"version": FEATURES_VERSION, "body_model": body.name,
                "num_joints": body.num_joints, "regions": regions_digest(body),
                "config": config.to_dict()}
    folder = open_feature_folder(out, data_dir, files, settings, config.bps_points,
                                 config.bps_radius, config.bps_seed, "GNet")
    index, stat, bps, pending = folder.index, folder.stat, folder.bps, folder.pending
    gso = find_gso_dir(data_dir, gso_dir)
    bar = tqdm(total=len(pending), desc="GNet features", disable=not progress, unit="grasp")
    for start in range(0, len(pending), chunk):
        _build_chunk(pending[start:start + chunk], data_dir, out, body, bps, config, gso, index,
                     stat, bar)
        write_index(out, index)
    bar.close()
    write_index(out, index)
    if not index["shards"]:
        first = next(iter(index["skipped"].items()), ("?", "?"))
        raise ValueError(f"no usable grasp under {str(data_dir)!r} ({len(index['skipped'])} "
                         f"skipped; first: {first[0]}: {first[1]}).")
    return index


def _build_chunk(files, data_dir, out, body, bps, config, gso, index, stat, bar) -> None:
    loaded: list[tuple[str, Sequence, GraspObject]] = []
    objects: dict[str, GraspObject | str] = {}
    for path in files:
        rel = str(path.relative_to(data_dir))
        try:
            seq = load_sequence(path)
            if seq.body_model != body.name or seq.num_joints != body.num_joints:
                raise ValueError(f"made for {seq.body_model} with {seq.num_joints} joints, not "
                                 f"{body.name} with {body.num_joints}")
            key = seq.object_source
            if key not in objects:
                try:
                    objects[key] = GraspObject(resolve_object(seq, gso), config.bps_surface_samples)
                except (ValueError, FileNotFoundError) as exc:
                    objects[key] = f"object: {exc}"
            if isinstance(objects[key], str):
                raise ValueError(objects[key])
            loaded.append((rel, seq, objects[key]))
        except (ValueError, FileNotFoundError) as exc:
            index["skipped"][rel] = str(exc)
            warnings.warn(f"skipping {rel}: {exc}", UserWarning, stacklevel=3)
            bar.update(1)
    feats: dict[str, dict[str, torch.Tensor]] = {}
    order = sorted(range(len(loaded)), key=lambda i: loaded[i][1].object_source)
    for s in range(0, len(order), 256):
        rows = [loaded[i] for i in order[s:s + 256]]
        batch = grasp_features(body, [r[1] for r in rows], [r[2] for r in rows], bps)
        for j, r in enumerate(rows):
            feats[r[0]] = {k: v[j] for k, v in batch.items()}
        bar.update(len(rows))
    by_split: dict[str, list[tuple[str, Sequence]]] = {}
    for rel, seq, _ in loaded:  # file order, so a shard mixes objects
        by_split.setdefault(seq.split, []).append((rel, seq))
    for split, items in by_split.items():
        for s in range(0, len(items), config.shard_size):
            part = items[s:s + config.shard_size]
            number = sum(1 for sh in index["shards"] if sh["split"] == split)
            name = f"{split}_{number:05d}.pt"
            shard = {
                "tensors": {k: torch.stack([feats[rel][k] for rel, _ in part]).contiguous()
                            for k in _TENSOR_KEYS},
                "files": [rel for rel, _ in part],
                "object_sources": [seq.object_source for _, seq in part],
            }
            atomic_write(out / name, lambda p, shard=shard: torch.save(shard, p))
            index["shards"].append({"file": name, "split": split, "count": len(part)})
            for rel, _ in part:
                index["sources"][rel] = {"stat": stat[rel], "shard": name, "split": split}


# --- reading the shards -----------------------------------------------------------------------
class GNetShardDataset(ShardedSplit):
    """The grasps of one split, loaded shard by shard on demand (an LRU of shards in memory).

    Items are dicts of float32 tensors (keys of the module docstring) plus ``"item"`` (its
    index). Use :class:`ShardSampler` so that an epoch reads each shard about once.

    Args:
        features_dir: a folder written by :func:`build_gnet_features`.
        split: "train", "validation" or "test".
        max_cached_shards: shards kept in memory.
    """

    def __init__(self, features_dir: str | os.PathLike[str], split: str = "train",
                 max_cached_shards: int = 16) -> None:
        root = Path(features_dir)
        index = read_index(root)
        if index is None:
            raise ValueError(f"{str(root)!r} holds no GNet features; build them with "
                             "build_gnet_features(data_dir, features_dir, body).")
        self.settings = index["settings"]
        shards = [s for s in index["shards"] if s["split"] == split]
        if not shards:
            splits = sorted({s["split"] for s in index["shards"]})
            raise ValueError(f"no {split!r} grasps in {str(root)!r}; splits there: {splits}.")
        self.split = split
        self._open(root, shards, max_cached_shards)
        self._set_sizes([int(s["count"]) for s in shards])

    def source(self, i: int) -> tuple[str, str]:
        """(sequence file relative to the data folder, object source) of item ``i``."""
        k, j = self.locate(i)
        data = self.shard(k)
        return data["files"][j], data["object_sources"][j]

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        k, j = self.locate(int(i))
        item = {name: t[j] for name, t in self.shard(k)["tensors"].items()}
        item["item"] = torch.tensor(int(i))
        return item


class ShardSampler(torch.utils.data.Sampler[int]):
    """Shard-aware shuffling, optionally split across distributed ranks.

    Each epoch the shards are shuffled, taken ``window`` at a time, and the items of a window
    shuffled together (so a batch mixes objects and a window's shards stay cached). Items are
    dealt round-robin to ``world_size`` ranks, padded to equal length like
    ``torch.utils.data.DistributedSampler``. Deterministic per ``(seed, epoch)``: call
    :meth:`set_epoch` each epoch.

    Args:
        shard_sizes: items per shard (``GNetShardDataset.shard_sizes``).
        shuffle: False gives the items in order (validation).
        seed: base seed.
        window: shards shuffled together.
        rank, world_size: this process and the number of processes.
    """

    def __init__(self, shard_sizes: list[int], shuffle: bool = True, seed: int = 0,
                 window: int = 8, rank: int = 0, world_size: int = 1) -> None:
        if not 0 <= rank < world_size:
            raise ValueError(f"rank must be in [0, world_size), got {rank} and {world_size}.")
        self.shard_sizes, self.shuffle, self.seed = list(shard_sizes), shuffle, int(seed)
        self.window, self.rank, self.world_size = max(1, int(window)), rank, world_size
        self.epoch = 0
        self.total = sum(self.shard_sizes)
        self.per_rank = math.ceil(self.total / world_size)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def _order(self) -> list[int]:
        starts = np.cumsum([0] + self.shard_sizes)
        if not self.shuffle:
            return list(range(self.total))
        gen = torch.Generator().manual_seed(self.seed * 100003 + self.epoch)
        shards = torch.randperm(len(self.shard_sizes), generator=gen).tolist()
        order: list[int] = []
        for w in range(0, len(shards), self.window):
            items = torch.cat([torch.arange(starts[k], starts[k + 1])
                               for k in shards[w:w + self.window]])
            order += items[torch.randperm(len(items), generator=gen)].tolist()
        return order

    def __iter__(self) -> Iterator[int]:
        order = self._order()
        need = self.per_rank * self.world_size
        padded = (order * math.ceil(need / max(1, len(order))))[:need]
        return iter(padded[self.rank::self.world_size])

    def __len__(self) -> int:
        return self.per_rank
