"""Naturalness figures of CMU clips: their points and roles, and the CMU reference rows.

The figures are :func:`goalgrasp.metrics.naturalness.naturalness_figures`, the code that also
measures corpus sequences and generated motions. A clip is first made ready
(:func:`~goalgrasp.data.mocap.skeleton.prepare_clip`: the Daz files' rest-pose lead-in dropped,
30 fps, lowest foot point at z = 0) and its points named by
:func:`~goalgrasp.data.mocap.skeleton.skeleton_roles` (the one alias table
:data:`~goalgrasp.data.mocap.clip.ROLE_ALIASES`, all three CMU skeletons). The BVH walks of
``shared/data/mocap/cmu_bvh`` (``index.json``: those whose description holds "walk") split into
the subjects whose walks make corpus material and the held-out subjects
:data:`HELD_OUT_SUBJECTS`, so the corpus can be compared with people it never saw.

Conventions: meters, +z up, degrees, seconds; clips are resampled to 30 fps.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from goalgrasp.data.mocap.clip import MocapClip
from goalgrasp.data.mocap.figures import CMU_WALKS
from goalgrasp.data.mocap.load import load_mocap
from goalgrasp.data.mocap.skeleton import (
    naturalness_roles,
    prepare_clip,
    read_cmu_bvh,
    skeleton_roles,
)
from goalgrasp.metrics.naturalness import naturalness_figures

__all__ = [
    "HELD_OUT_SUBJECTS",
    "CORPUS_GROUP",
    "HELD_OUT_GROUP",
    "ASF_GROUP",
    "load_cmu_clip",
    "clip_naturalness_points",
    "clip_naturalness",
    "cmu_bvh_walks",
    "cmu_naturalness_reference",
    "NATURALNESS_TARGETS",
]

HELD_OUT_SUBJECTS = (5, 6)
"""CMU subjects whose BVH walks (05_01, 06_01) are kept out of corpus material: the reference
rows of people the corpus never learnt from. Two single-walk subjects, so that subjects 2, 3, 7
and 8 (27 walks, including 7's and 8's long series) stay for the corpus."""
CORPUS_GROUP = "CMU BVH, corpus subjects"
"""Label of the BVH walks of the subjects not in :data:`HELD_OUT_SUBJECTS`."""
HELD_OUT_GROUP = "CMU BVH, held-out subjects"
"""Label of the BVH walks of :data:`HELD_OUT_SUBJECTS`."""
ASF_GROUP = "CMU ASF/AMC"
"""Label of the walks of ``shared/data/mocap/cmu`` (:data:`~goalgrasp.data.mocap.CMU_WALKS`)."""


def load_cmu_clip(path: str | Path) -> MocapClip:
    """A CMU clip by suffix: ``.bvh`` by :func:`~goalgrasp.data.mocap.skeleton.read_cmu_bvh`
    (the Daz files at their own unit), ``.amc`` with its ``.asf`` by ``load_mocap``."""
    p = Path(path)
    return read_cmu_bvh(p) if p.suffix.lower() == ".bvh" else load_mocap(p)


def clip_naturalness_points(clip: MocapClip, fps: float = 30.0
                            ) -> tuple[np.ndarray, dict[str, int], float]:
    """The points and naturalness roles of a clip, made ready.

    Args:
        clip: any CMU clip (ASF/AMC, Daz or 3ds Max BVH).
        fps: frame rate to resample to.
    Returns:
        ``(positions, roles, fps)``: (T, J, 3) joint positions, meters, z up, lowest foot point
        at 0, without a rest-pose lead-in; role -> index for
        :func:`goalgrasp.metrics.naturalness.naturalness_figures`; the frame rate.
    """
    roles = skeleton_roles(clip.joint_names)
    ready = prepare_clip(clip, fps, roles)
    return ready.positions, naturalness_roles(roles), ready.fps


def clip_naturalness(clip: MocapClip | str | Path, fps: float = 30.0) -> dict[str, float]:
    """:func:`~goalgrasp.metrics.naturalness.naturalness_figures` of a clip (or a clip file)."""
    if not isinstance(clip, MocapClip):
        clip = load_cmu_clip(clip)
    positions, roles, rate = clip_naturalness_points(clip, fps)
    return naturalness_figures(positions, roles, rate)


def cmu_bvh_walks(folder: str | Path) -> list[tuple[str, int]]:
    """(clip id, subject) of every walk in a CMU BVH folder's ``index.json`` (description
    holding "walk", file present), in index order.

    Raises:
        FileNotFoundError: no ``index.json`` in ``folder``.
    """
    index = Path(folder) / "index.json"
    if not index.is_file():
        raise FileNotFoundError(f"no index.json in {folder}; pass shared/data/mocap/cmu_bvh.")
    entries = json.loads(index.read_text())
    return [(e["clip"], int(e["subject"])) for e in entries
            if "walk" in str(e.get("description", "")) and
            (Path(folder) / f"{e['clip']}.bvh").is_file()]


def _medians(rows: list[dict[str, float]]) -> dict[str, float]:
    out: dict[str, float] = {}
    for key in (rows[0] if rows else {}):
        v = np.array([r[key] for r in rows], dtype=np.float64)
        v = v[np.isfinite(v)]
        out[key] = float(np.median(v)) if len(v) else float("nan")
    return out


def cmu_naturalness_reference(bvh_dir: str | Path | None = None,
                              cmu_dir: str | Path | None = None, fps: float = 30.0
                              ) -> dict[str, dict]:
    """The CMU naturalness rows: per clip and the median per group.

    Args:
        bvh_dir: the CMU BVH folder (``shared/data/mocap/cmu_bvh``) or None.
        cmu_dir: the ASF/AMC folder (``shared/data/mocap/cmu``) or None.
        fps: frame rate the clips are resampled to.
    Returns:
        ``{"clips": {clip id: figures}, "groups": {label: {"clips": n, **median figures}}}``
        with the labels :data:`CORPUS_GROUP`, :data:`HELD_OUT_GROUP` (from ``bvh_dir``) and
        :data:`ASF_GROUP` (from ``cmu_dir``); NaN figures are left out of a median.
    """
    clips: dict[str, dict[str, float]] = {}
    members: dict[str, list[str]] = {}
    if bvh_dir is not None:
        for clip_id, subject in cmu_bvh_walks(bvh_dir):
            clips[clip_id] = clip_naturalness(Path(bvh_dir) / f"{clip_id}.bvh", fps)
            group = HELD_OUT_GROUP if subject in HELD_OUT_SUBJECTS else CORPUS_GROUP
            members.setdefault(group, []).append(clip_id)
    if cmu_dir is not None:
        for name in CMU_WALKS:
            path = Path(cmu_dir) / name
            if path.is_file():
                key = f"asf:{path.stem}" if path.suffix == ".amc" else f"max:{path.stem}"
                clips[key] = clip_naturalness(path, fps)
                members.setdefault(ASF_GROUP, []).append(key)
    groups = {label: {"clips": float(len(ids)), **_medians([clips[i] for i in ids])}
              for label, ids in members.items()}
    return {"clips": clips, "groups": groups}


NATURALNESS_TARGETS = (
    ("stance_width_walk_m", "stance width, walking (median)", "0.06-0.20 m"),
    ("stance_width_grasp_m", "stance width at the grasp (p95)", "<= 0.35 m"),
    ("peak_knee_flexion_deg", "peak knee flexion in swing (median)",
     "CMU walks' median +-10 deg"),
    ("trunk_lateral_lean_grasp_deg", "trunk lateral lean at the grasp (median, p95)",
     "<= 6 deg, <= 15 deg"),
    ("head_roll_grasp_deg", "head roll at the grasp (median, p95)", "<= 8 deg, <= 15 deg"),
    ("walking_speed_m_s", "walking speed, 2-3 m starts (median)", "0.8-1.4 m/s"),
    ("alternating_pairs", "starts of 1 m or more with 2 alternating steps", "every one"),
)
"""(row key, figure, target) of the corpus naturalness targets (issue 14), shown beside the
figures by the corpus report and ``goalgrasp evaluate``; row keys as in
``goalgrasp.evaluate.rows.NATURALNESS_KEYS``."""
