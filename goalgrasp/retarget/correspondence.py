"""Surface correspondence between the SMPL-X and Anny topologies, fixed once per pair of
templates and cached on disk.

Procedure (deterministic): Anny's average-build body fitted to the SMPL-X template's
proportions (:func:`~goalgrasp.retarget.proportions.fit_anny_shape`, neutral gender) in its
identity pose, the SMPL-X template (zero betas) in the alignment pose
(:func:`~goalgrasp.retarget.calibrate.align_smplx`); every vertex gets the segment label of
its largest skinning weight's joint (:func:`~goalgrasp.retarget.joint_map.joint_labels`);
SMPL-X points are drawn by farthest-point sampling, :data:`BODY_POINTS` over the whole body
and :data:`HAND_POINTS` more on each palm and finger, and each is paired with the nearest Anny
vertex of the same label.

Cache: ``<cache>/retarget/anny-smplx-<hash>.npz`` (``<cache>`` =
:func:`goalgrasp.body.regions.cache_dir`), the hash over both templates, faces and skinning
weights and :data:`CORRESPONDENCE_VERSION`; a damaged entry is recomputed.
"""

from __future__ import annotations

import hashlib
import io
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree

from goalgrasp._atomic import atomic_path
from goalgrasp.body.anny_body import AnnyBody
from goalgrasp.body.base import BodyModel
from goalgrasp.body.regions import cache_dir, farthest_point_sampling
from goalgrasp.retarget.calibrate import align_smplx, anny_frames
from goalgrasp.retarget.joint_map import JointMap, joint_labels
from goalgrasp.retarget.proportions import fit_anny_shape

__all__ = ["BODY_POINTS", "HAND_POINTS", "CORRESPONDENCE_VERSION", "compute_correspondence",
           "correspondence_path", "load_or_compute_correspondence"]

#: Points drawn over the whole body, and on each palm and each finger.
BODY_POINTS, HAND_POINTS = 400, 8
#: Bumped whenever the procedure changes (old cache entries are then not used).
CORRESPONDENCE_VERSION = 1


def _vertex_labels(body: BodyModel) -> np.ndarray:
    best = body.skin_weights.argmax(1)
    joint = body.skin_indices.gather(1, best[:, None])[:, 0].cpu().numpy()
    return joint_labels(body)[joint]


def _digest(smplx: BodyModel, anny: BodyModel) -> str:
    h = hashlib.sha256(f"v{CORRESPONDENCE_VERSION}/{BODY_POINTS}/{HAND_POINTS}".encode())
    for body in (smplx, anny):
        template = body.v_template if hasattr(body, "v_template") else body.template_vertices
        for arr in (template, body.faces, body.skin_weights, body.skin_indices):
            h.update(np.ascontiguousarray(arr.detach().cpu().float().numpy()).tobytes())
    return h.hexdigest()[:16]


def correspondence_path(smplx: BodyModel, anny: BodyModel) -> Path:
    """Where the correspondence of this pair of templates is cached."""
    return cache_dir() / "retarget" / f"anny-smplx-{_digest(smplx, anny)}.npz"


def compute_correspondence(smplx: BodyModel, anny: AnnyBody, jmap: JointMap
                           ) -> tuple[np.ndarray, np.ndarray]:
    """(K,) SMPL-X vertex ids and (K,) Anny vertex ids paired with them (module docstring)."""
    with torch.no_grad():
        betas = smplx.default_shape()
    shape = fit_anny_shape(anny, smplx, betas[0])
    with torch.no_grad():
        every = torch.arange(anny.num_vertices)
        a = anny_frames(anny, shape, anny.identity_pose(), torch.zeros(1, 3), every)
        soles_z = float(a.vertices[0, anny.regions.soles, 2].min())
    rot, trans = align_smplx(smplx, betas, a, soles_z, jmap)
    with torch.no_grad():
        sx = smplx(rot[None], trans[None], betas).vertices[0].double().numpy()
    av = a.vertices[0].double().numpy()
    s_lab, a_lab = _vertex_labels(smplx), _vertex_labels(anny)
    chosen = [farthest_point_sampling(sx, min(BODY_POINTS, len(sx)), int(np.argmax(sx[:, 2])))]
    hand_labels = set(joint_labels(smplx)[smplx.roles.ids("hand").numpy()].tolist())
    for label in sorted(hand_labels):
        ids = np.flatnonzero(s_lab == label)
        if len(ids):
            pick = farthest_point_sampling(sx[ids], min(HAND_POINTS, len(ids)), 0)
            chosen.append(ids[pick])
    s_ids = np.unique(np.concatenate(chosen))
    a_ids = np.empty_like(s_ids)
    for label in np.unique(s_lab[s_ids]):
        rows = np.flatnonzero(s_lab[s_ids] == label)
        pool = np.flatnonzero(a_lab == label)
        if len(pool) == 0:
            pool = np.arange(len(av))
        _, nearest = cKDTree(av[pool]).query(sx[s_ids[rows]])
        a_ids[rows] = pool[nearest]
    return s_ids.astype(np.int64), a_ids.astype(np.int64)


def load_or_compute_correspondence(smplx: BodyModel, anny: AnnyBody, jmap: JointMap
                                   ) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`compute_correspondence`, read from or written to the cache (module docstring)."""
    path = correspondence_path(smplx, anny)
    if path.is_file():
        try:
            with np.load(path, allow_pickle=False) as data:
                s_ids, a_ids = data["smplx_ids"], data["anny_ids"]
            if (s_ids.shape == a_ids.shape and s_ids.ndim == 1 and len(s_ids)
                    and s_ids.max() < smplx.num_vertices and a_ids.max() < anny.num_vertices):
                return torch.as_tensor(s_ids), torch.as_tensor(a_ids)
        except (OSError, ValueError, KeyError):
            pass  # a damaged entry is recomputed
    s_ids, a_ids = compute_correspondence(smplx, anny, jmap)
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    np.savez(buffer, smplx_ids=s_ids, anny_ids=a_ids)
    with atomic_path(path) as tmp:
        tmp.write_bytes(buffer.getvalue())
    return torch.as_tensor(s_ids), torch.as_tensor(a_ids)

