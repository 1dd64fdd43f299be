"""The Anny data goalgrasp poses with, saved once in the project's own cache (the "pack"), so a
process that generates motions reads about 50 MB of tensors and never imports ``anny``.

Why: importing anny imports roma, which imports ``torch._dynamo`` (about 1.3 s), two thirds of
the 2 s start-up budget of the command line (issue 16). The pack is built from anny itself the
first time (``goalgrasp setup`` does it, or the first :class:`~goalgrasp.body.AnnyBody`), under
:func:`~goalgrasp.body.regions.cache_dir` ``/anny``, keyed by anny's installed version, the rig
and :data:`PACK_VERSION`; a missing or damaged pack is rebuilt.

It holds, in float64: the template and blend shapes of the vertices, the bone heads and the
bone orientations, the skinning weights and indices, the reference orientations, the faces,
the rig's bone names and parents, and anny's phenotype model: per phenotype variation group,
the anchors its value is interpolated between, the mask saying which variations each phenotype
blend shape is a product of, and the projection onto the compact basis.
:func:`phenotype_coefficients` evaluates that model (``tests/body/test_anny_pack.py`` checks it
against anny's own on random phenotypes).
"""

from __future__ import annotations

import importlib.metadata
import json
import logging
import threading
from dataclasses import dataclass
from pathlib import Path

import torch

from goalgrasp._atomic import atomic_path
from goalgrasp.body.regions import cache_dir

__all__ = ["PACK_VERSION", "AnnyPack", "load_pack", "pack_path", "phenotype_coefficients"]

logger = logging.getLogger(__name__)

#: Bumped when the pack's content or format changes (older packs are then rebuilt).
PACK_VERSION = 1

_TENSORS = ("template_vertices", "blendshapes", "template_joints", "joint_blendshapes",
            "skin_weights", "skin_indices", "reference_orientations", "orientation_template",
            "orientation_blendshapes", "faces", "variation_mask", "projection")

_lock = threading.Lock()
_loaded: dict[str, AnnyPack] = {}


@dataclass
class AnnyPack:
    """One rig's data (module docstring). Tensors are float64 on the CPU (indices int64).

    Attributes:
        template_vertices: (V, 3) meters; blendshapes: (K, V, 3).
        template_joints: (J, 3) bone heads; joint_blendshapes: (K, J, 3).
        skin_weights: (V, I) (rows not yet normalised); skin_indices: (V, I) bone ids.
        reference_orientations, orientation_template: (J, 3, 3);
        orientation_blendshapes: (K, J, 3, 3).
        faces: (F, 3) triangles.
        variation_mask: (P, N) 1 where phenotype blend shape p is a product of variation n.
        projection: (P, K) onto the compact blend-shape basis.
        joint_names, parents: the rig (parents[0] is the root's, as anny gives it).
        phenotype_labels: the phenotypes the model exposes, in the order of a shape vector.
        groups: (label, number of variations, anchors or None) per variation group, in the
            mask's column order; None marks the normalised (not interpolated) race group.
    """

    template_vertices: torch.Tensor
    blendshapes: torch.Tensor
    template_joints: torch.Tensor
    joint_blendshapes: torch.Tensor
    skin_weights: torch.Tensor
    skin_indices: torch.Tensor
    reference_orientations: torch.Tensor
    orientation_template: torch.Tensor
    orientation_blendshapes: torch.Tensor
    faces: torch.Tensor
    variation_mask: torch.Tensor
    projection: torch.Tensor
    joint_names: list[str]
    parents: list[int]
    phenotype_labels: list[str]
    groups: list[tuple[str, int, list[float] | None]]


def _anny_version() -> str:
    try:
        return importlib.metadata.version("anny")
    except importlib.metadata.PackageNotFoundError as err:
        raise RuntimeError("the Anny body needs the anny package: pip install anny==0.6.2") from err


def pack_path(rig: str) -> Path:
    """Where the pack of ``rig`` lives for the installed anny version."""
    return cache_dir() / "anny" / f"pack-v{PACK_VERSION}-anny{_anny_version()}-{rig}.pt"


def _build(rig: str) -> AnnyPack:
    """The pack of ``rig``, read from anny (imports it; builds anny's own cache if needed)."""
    from anny.models.model_data import PHENOTYPE_VARIATIONS

    from goalgrasp.body.anny_body import load_anny_model

    model = load_anny_model(rig)
    if model.phenotype_blendshape_projection is None:
        raise RuntimeError(f"anny {rig!r} has no compact phenotype basis; goalgrasp needs "
                           "anny==0.6.2 (pip install anny==0.6.2).")
    if model.extrapolate_phenotypes or model.local_change_labels or model.facial_action_labels:
        raise RuntimeError(f"anny {rig!r} has phenotype options goalgrasp does not model; "
                           "it needs anny==0.6.2 (pip install anny==0.6.2).")
    f64 = torch.float64
    faces = model.faces.long()
    if faces.shape[1] != 3:
        faces = model.get_triangular_faces().long()
    groups: list[tuple[str, int, list[float] | None]] = []
    for label, variations in PHENOTYPE_VARIATIONS.items():
        anchors = None if label == "race" else model.anchors[label].to(f64).tolist()
        if anchors is not None and len(anchors) != len(variations):
            raise RuntimeError(f"anny's {label!r} anchors do not match its variations; "
                               "goalgrasp needs anny==0.6.2 (pip install anny==0.6.2).")
        groups.append((label, len(variations), anchors))
    mask = model.stacked_phenotype_blend_shapes_mask.to(f64)
    if mask.shape[1] != sum(len(v) for v in PHENOTYPE_VARIATIONS.values()):
        raise RuntimeError("anny's phenotype mask does not match its variations; goalgrasp "
                           "needs anny==0.6.2 (pip install anny==0.6.2).")
    return AnnyPack(
        template_vertices=model.template_vertices.to(f64).clone(),
        blendshapes=model.blendshapes.to(f64).clone(),
        template_joints=model.template_bone_heads.to(f64).clone(),
        joint_blendshapes=model.bone_heads_blendshapes.to(f64).clone(),
        skin_weights=model.vertex_bone_weights.to(f64).clone(),
        skin_indices=model.vertex_bone_indices.long().clone(),
        reference_orientations=model.reference_bone_orientations.to(f64).clone(),
        orientation_template=model.bone_template_orientation_matrices.to(f64).clone(),
        orientation_blendshapes=model.bone_orientation_blendshapes.to(f64).clone(),
        faces=faces.clone(),
        variation_mask=mask.clone(),
        projection=model.phenotype_blendshape_projection.to(f64).clone(),
        joint_names=list(model.bone_labels),
        parents=[int(p) for p in model.bone_parents],
        phenotype_labels=list(model.phenotype_labels),
        groups=groups,
    )


def _save(pack: AnnyPack, path: Path) -> None:
    meta = {"joint_names": pack.joint_names, "parents": pack.parents,
            "phenotype_labels": pack.phenotype_labels, "groups": pack.groups}
    data = {name: getattr(pack, name).contiguous() for name in _TENSORS}
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        torch.save({"meta": json.dumps(meta), "tensors": data}, tmp)


def _read(path: Path) -> AnnyPack:
    saved = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
    meta = json.loads(saved["meta"])
    groups = [(label, int(n), anchors) for label, n, anchors in meta["groups"]]
    return AnnyPack(**saved["tensors"], joint_names=meta["joint_names"],
                    parents=meta["parents"], phenotype_labels=meta["phenotype_labels"],
                    groups=groups)


def load_pack(rig: str) -> AnnyPack:
    """The pack of ``rig``: read from the cache, or built from anny and saved (once per
    process; a damaged file is rebuilt)."""
    with _lock:
        if rig in _loaded:
            return _loaded[rig]
        path = pack_path(rig)
        pack = None
        if path.exists():
            try:
                pack = _read(path)
            except (RuntimeError, KeyError, ValueError, TypeError, EOFError, OSError):
                logger.warning("The Anny pack %s is damaged; rebuilding it.", path)
        if pack is None:
            pack = _build(rig)
            try:
                _save(pack, path)
            except OSError as err:  # still usable; the next process builds it again
                logger.warning("Could not save the Anny pack to %s (%s); set "
                               "GOALGRASP_CACHE_DIR to a writable folder.", path, err)
        _loaded[rig] = pack
        return pack


def _interpolation_weights(value: torch.Tensor, anchors: torch.Tensor) -> torch.Tensor:
    """(B,) values -> (B, n) weights of the piecewise-linear interpolation between the
    increasing ``anchors`` (n,); values outside the anchors are clamped to the end ones."""
    value = torch.where(value < anchors[0], anchors[0], value)
    value = torch.where(value > anchors[-1], anchors[-1], value)
    upper = torch.searchsorted(anchors, value.contiguous(), side="left").clamp(1, len(anchors) - 1)
    lo, hi = anchors[upper - 1], anchors[upper]
    alpha = (value - lo) / (hi - lo)
    weights = value.new_zeros(value.shape[0], len(anchors))
    rows = torch.arange(value.shape[0], device=value.device)
    weights[rows, upper - 1] = 1.0 - alpha
    weights[rows, upper] = alpha
    return weights


def phenotype_coefficients(pack: AnnyPack, phenotypes: torch.Tensor) -> torch.Tensor:
    """Blend-shape coefficients (B, K) of phenotype vectors (B, len(pack.phenotype_labels)).

    Each interpolated group's value (0.5 when the model does not expose it) gives its
    variations' weights by linear interpolation between the group's anchors; the race group's
    three values (0.5 each here) are normalised to sum to 1. A phenotype blend shape's weight
    is the product of the weights of the variations in its mask row; the projection maps those
    onto the compact basis. Runs in the inputs' dtype and device.
    """
    dtype, device = phenotypes.dtype, phenotypes.device
    batch = phenotypes.shape[0]
    half = phenotypes.new_full((batch,), 0.5)
    columns = []
    for label, count, anchors in pack.groups:
        if anchors is None:  # the race values, all 0.5 here, normalised
            columns.append(phenotypes.new_full((batch, count), 1.0 / count))
            continue
        value = (phenotypes[:, pack.phenotype_labels.index(label)]
                 if label in pack.phenotype_labels else half)
        columns.append(_interpolation_weights(
            value, torch.tensor(anchors, dtype=dtype, device=device)))
    weights = torch.cat(columns, dim=1)
    mask = pack.variation_mask.to(dtype=dtype, device=device)
    products = torch.prod(weights[:, None, :] * mask + (1.0 - mask), dim=-1)
    return products @ pack.projection.to(dtype=dtype, device=device)
