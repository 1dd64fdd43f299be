"""GNet evaluation on held-out grasps (like the paper's Table 1), before and after refinement.

For each validation grasp (a sequence file: its object, object pose, body shape, and the
approach direction from its root to the object), ``n_samples`` grasps are drawn and measured
with the shared metrics (:mod:`goalgrasp.metrics`, DESIGN §9), for GNet's raw output,
for the refined output, and for the corpus grasp itself as a reference:

- ``holds``: percent of grasps whose thumb and two other fingers touch (5 mm);
- ``penetration_mm``: deepest vertex of the grasping hand (GNet's: the right) inside the
  object, mm (mean over grasps; ``penetration_median_mm`` the median), and
  ``inside_share``: percent of hand vertices inside;
- ``head_error_deg``: angle between the head direction and the head-to-object-centre direction;
- ``sole_height_cm``: |height of the lowest sole vertex| (0 = standing on the ground;
  ``soles_within_1cm``: percent of grasps with it at most 1 cm);
- ``diversity_cm``: mean pairwise body-sample vertex distance between the samples of one input.

Conventions: world frame, meters in; units as named.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from goalgrasp.body.mirror import hand_regions
from goalgrasp.data.sequence import load_sequence, resolve_object
from goalgrasp.features import object_centre_local
from goalgrasp.goal_grasp import GoalGraspModel
from goalgrasp.metrics import (
    contact_mask,
    diversity,
    finger_contacts,
    grasp_holds,
    hand_penetration,
    head_orientation_error,
)
from goalgrasp.objects import PosedSurfaces
from goalgrasp.objects.catalogue import find_gso_dir
from goalgrasp.refine.gnet_refine import GNetRefineConfig

__all__ = ["evaluate_gnet", "gnet_table", "grasp_metrics"]

_ROWS = (("corpus", "corpus grasps (reference)"), ("network", "GNet"),
         ("refined", "GNet + refinement"))
_COLUMNS = (("holds", "holds (%) ↑"), ("penetration_median_mm", "penetration, median (mm) ↓"),
            ("penetration_mm", "penetration, mean (mm) ↓"),
            ("head_error_median_deg", "head error, median (°) ↓"),
            ("soles_within_1cm", "soles within 1 cm (%) ↑"),
            ("inside_share", "hand inside (%) ↓"), ("head_error_deg", "head error, mean (°) ↓"),
            ("sole_height_cm", "sole height, abs. (cm) ↓"), ("diversity_cm", "diversity (cm) ↑"))


def grasp_metrics(
    model: GoalGraspModel,
    rotations: torch.Tensor,
    translation: torch.Tensor,
    shape: torch.Tensor,
    surfaces: PosedSurfaces,
    centres: torch.Tensor,
    hand: str = "right",
) -> dict[str, np.ndarray]:
    """Per-grasp metrics (module docstring) of B grasps, each with its own posed object.

    Args:
        model: gives the body model and its regions.
        rotations, translation, shape: (B, J, 3, 3), (B, 3), (B, S) world-frame grasps.
        surfaces: the B grasps' posed objects.
        centres: (B, 3) object centres (what the head should look at), meters.
        hand: the grasping hand whose vertices are measured (GNet's grasps are right-hand).
    Returns:
        name -> (B,) arrays: holds (bool), penetration_mm, inside_share, head_error_deg,
        sole_height_cm.
    """
    body, r = model.body, model.body.regions
    hand_ids, fingers = hand_regions(body, hand)
    ids = torch.cat([hand_ids, r.head_pair, r.soles]).to(rotations.device)
    n_hand = len(hand_ids)
    with torch.no_grad():
        verts = body(rotations, translation, shape, ids).vertices.cpu()
    hand = verts[:, :n_hand]
    out: dict[str, list] = {k: [] for k in ("holds", "penetration_mm", "inside_share")}
    for i in range(len(surfaces)):
        surf = surfaces[i]
        mask = contact_mask(hand[i], surf)
        out["holds"].append(grasp_holds(finger_contacts(mask, fingers, hand_ids)))
        pen = hand_penetration(hand[i], surf)
        out["penetration_mm"].append(pen.depth_mm)
        out["inside_share"].append(pen.inside_share * 100.0)
    result = {k: np.asarray(v) for k, v in out.items()}
    result["head_error_deg"] = np.asarray(head_orientation_error(
        verts[:, n_hand:n_hand + 2], centres.cpu()))
    result["sole_height_cm"] = verts[:, n_hand + 2:, 2].min(dim=1).values.abs().numpy() * 100.0
    return result


def _items(data_dir: Path, split: str, max_grasps: int | None, gso_dir) -> list[tuple]:
    items = []
    for path in sorted(data_dir.rglob("*.npz")):
        try:
            seq = load_sequence(path)
        except ValueError:
            continue
        if seq.split != split:
            continue
        items.append((path, seq, resolve_object(seq, gso_dir)))
        if max_grasps is not None and len(items) >= max_grasps:
            break
    if not items:
        raise ValueError(f"no {split!r} grasps under {str(data_dir)!r}; pass the corpus' grasps "
                         "folder (its validation split is held-out objects).")
    return items


def evaluate_gnet(
    model: GoalGraspModel,
    data_dir: str | os.PathLike[str],
    split: str = "validation",
    n_samples: int = 5,
    max_grasps: int | None = 64,
    seed: int = 0,
    refine_config: GNetRefineConfig | None = None,
    gso_dir: str | os.PathLike[str] | None = None,
    batch_items: int = 8,
) -> dict[str, Any]:
    """Sample and measure grasps for the ``split`` grasps under ``data_dir``.

    Args:
        model: the GNet to evaluate.
        data_dir: folder of grasp sequence files (searched recursively).
        split: which split's grasps are the inputs.
        n_samples: grasps drawn per input (>= 2 for diversity).
        max_grasps: cap on inputs (in file order), or None.
        seed: seed of the draws.
        refine_config: refinement settings (default: the model's).
        gso_dir: GSO object folder for ``gso:`` objects (default: as
            :func:`~goalgrasp.objects.catalogue.find_gso_dir`).
        batch_items: inputs per batched sampling call.
    Returns:
        ``{"grasps": N, "samples": n, "seconds_per_refined_grasp": t, "corpus": {...},
        "network": {...}, "refined": {...}}``, each block a dict of the mean metrics of the
        module docstring (``diversity_cm`` absent for the corpus).
    """
    if n_samples < 2:
        raise ValueError(f"n_samples must be >= 2 to measure diversity, got {n_samples}.")
    items = _items(Path(data_dir), split, max_grasps, find_gso_dir(data_dir, gso_dir))
    dev = model.device
    per: dict[str, dict[str, list]] = {k: {} for k, _ in _ROWS}
    refine_seconds = 0.0
    for start in range(0, len(items), batch_items):
        chunk = items[start:start + batch_items]
        g = [s.grasp_frame for _, s, _ in chunk]
        poses = torch.as_tensor(np.stack([s.object_pose[i] for (_, s, _), i in zip(chunk, g,
                                                                                   strict=True)]))
        shapes = torch.as_tensor(np.stack([s.shape for _, s, _ in chunk]))
        roots = torch.as_tensor(np.stack([s.translation[i] for (_, s, _), i in zip(chunk, g,
                                                                                   strict=True)]))
        local = torch.as_tensor(np.stack([object_centre_local(o) for _, _, o in chunk]),
                                dtype=torch.float32)
        centres = (poses[:, :3, :3] @ local[..., None])[..., 0] + poses[:, :3, 3]
        surfaces = PosedSurfaces([model.object_data(o)[0] for _, _, o in chunk], poses)
        gt_rot = torch.as_tensor(np.stack([s.rotations[i] for (_, s, _), i in zip(chunk, g,
                                                                                  strict=True)]))
        _extend(per["corpus"], grasp_metrics(model, gt_rot.to(dev), roots.to(dev),
                                             shapes.to(dev), surfaces, centres))
        rep = lambda x: x.repeat_interleave(n_samples, 0)  # noqa: E731
        objects = [o for _, _, o in chunk for _ in range(n_samples)]
        t0 = time.perf_counter()
        grasps = model.sample_batch(objects, rep(poses), rep(shapes),
                                    rep(centres[:, :2] - roots[:, :2]), seed=seed + start,
                                    refine=True, refine_config=refine_config)
        refine_seconds += time.perf_counter() - t0
        surf_rep = surfaces[torch.arange(len(chunk)).repeat_interleave(n_samples)]
        for key, rot, trans in (("network", grasps.network_rotations, grasps.network_translation),
                                ("refined", grasps.rotations, grasps.translation)):
            metrics = grasp_metrics(model, rot, trans, grasps.shape, surf_rep, rep(centres))
            with torch.no_grad():
                verts = model.body(rot, trans, grasps.shape,
                                   model.body.regions.body_sample.to(dev)).vertices.cpu()
            metrics["diversity_cm"] = np.asarray([
                diversity(verts[i * n_samples:(i + 1) * n_samples]) for i in range(len(chunk))])
            _extend(per[key], metrics)
    result: dict[str, Any] = {"grasps": len(items), "samples": n_samples,
                              "seconds_per_refined_grasp": refine_seconds
                              / (len(items) * n_samples)}
    for key, _ in _ROWS:
        values = {k: np.asarray(v, dtype=np.float64) for k, v in per[key].items()}
        result[key] = {k: float(v.mean()) * (100.0 if k == "holds" else 1.0)
                       for k, v in values.items()}
        # The targets are medians (penetration, head) and a share (soles).
        result[key]["penetration_median_mm"] = float(np.median(values["penetration_mm"]))
        result[key]["head_error_median_deg"] = float(np.median(values["head_error_deg"]))
        result[key]["soles_within_1cm"] = float(100.0 * (values["sole_height_cm"] <= 1.0).mean())
    return result


def _extend(acc: dict[str, list], metrics: dict[str, np.ndarray]) -> None:
    for k, v in metrics.items():
        acc.setdefault(k, []).extend(np.asarray(v).reshape(-1).tolist())


def gnet_table(result: dict[str, Any]) -> str:
    """A Markdown table of :func:`evaluate_gnet`'s result (rows: corpus, GNet, refined)."""
    head = "| | " + " | ".join(title for _, title in _COLUMNS) + " |"
    lines = [f"GNet on {result['grasps']} held-out grasps x {result['samples']} samples "
             f"({result['seconds_per_refined_grasp']:.2f} s per refined grasp)", "", head,
             "|" + " --- |" * (len(_COLUMNS) + 1)]
    for key, title in _ROWS:
        row = result[key]
        cells = [f"{row[k]:.1f}" if k in row else "–" for k, _ in _COLUMNS]
        lines.append(f"| {title} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
