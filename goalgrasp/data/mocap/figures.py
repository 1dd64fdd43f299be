"""Gait figures of motion-capture clips and of the CMU reference walks.

The clip's arrays go to the shared definitions (:func:`goalgrasp.metrics.gait.gait_figures`):
pelvis = the root joint, each foot = the mean of its ankle and toe (ball) joints, lowest points
= the foot joints (ankles, toes, toe tips). Conventions: meters, +z up, seconds; the clips are
resampled to the project's 30 fps first.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from goalgrasp.data.mocap.clip import MocapClip
from goalgrasp.data.mocap.load import load_mocap
from goalgrasp.metrics.gait import gait_figures

__all__ = ["CMU_WALKS", "CMU_UNEVEN", "clip_gait_figures", "cmu_reference"]

CMU_WALKS = ("02_01.amc", "02_02.amc", "03_01.amc", "03_02.amc", "131_01.bvh", "131_02.bvh")
"""The CMU clips of walking in ``shared/data/mocap/cmu`` (``02_06`` bends and lifts: no walk)."""
CMU_UNEVEN = ("03_01", "03_02")
"""CMU walks on uneven terrain (subject 3's feet stand on levels up to 0.4 m apart): their pelvis
vertical range measures the terrain, not the gait, so ``median_level`` leaves them out."""


def clip_gait_figures(clip: MocapClip, fps: float = 30.0) -> dict[str, float]:
    """:func:`~goalgrasp.metrics.gait.gait_figures` of a :class:`MocapClip` resampled to
    ``fps``: pelvis = root, feet = ankle/toe means, lowest points = the foot joints."""
    c = clip.resample(fps)
    left, right = c.feet()
    return gait_figures(c.joint("pelvis"), left, right, c.fps, lowest=c.foot_points())


def cmu_reference(cmu_dir: str | Path, fps: float = 30.0,
                  clips: tuple[str, ...] = CMU_WALKS) -> dict[str, dict[str, float]]:
    """Gait figures of the CMU walking clips and their median, at ``fps``.

    Args:
        cmu_dir: folder of the CMU files (``shared/data/mocap/cmu``).
        fps: frame rate the clips are resampled to (30, the project's).
        clips: file names (:data:`CMU_WALKS`; ``02_06`` is a bend-and-lift, not a walk).
    Returns:
        ``{clip stem: figures, ..., "median": figures, "median_level": figures}``: the median
        over all clips and over those on level ground (not :data:`CMU_UNEVEN`); NaN figures
        are left out of the median of their key.
    """
    folder = Path(cmu_dir)
    if not folder.is_dir():
        raise FileNotFoundError(f"CMU folder not found: {folder}; pass shared/data/mocap/cmu.")
    table = {Path(name).stem: clip_gait_figures(load_mocap(folder / name), fps) for name in clips}
    level = [row for stem, row in table.items() if stem not in CMU_UNEVEN]
    table["median"] = _median(list(table.values()))
    table["median_level"] = _median(level)
    return table


def _median(rows: list[dict[str, float]]) -> dict[str, float]:
    out = {}
    for key in (rows[0] if rows else {}):
        values = np.array([row[key] for row in rows], dtype=np.float64)
        values = values[np.isfinite(values)]
        out[key] = float(np.median(values)) if len(values) else float("nan")
    return out
