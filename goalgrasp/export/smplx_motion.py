"""``motion.npz`` of an SMPL-X motion with its SMPL-X parameters beside the vertices.

The file is the motion format (:mod:`goalgrasp.motion`; :func:`~goalgrasp.motion.load_motion`
reads it and ignores the extra keys) plus the AMASS-style keys of
:mod:`goalgrasp.export.amass` (``poses`` (T, 165), ``trans``, ``betas``, ``gender``,
``mocap_framerate``, ``root_orient``, ``pose_body``, ``pose_hand``, ...), so AMASS-style tools
read the parameters from the same file. Written atomically, deterministic bytes.
"""

from __future__ import annotations

import os
from pathlib import Path

from goalgrasp._npz import write_npz_atomic
from goalgrasp.body.base import BodyModel
from goalgrasp.export.amass import amass_arrays
from goalgrasp.export.files import output_path
from goalgrasp.motion import Motion, _arrays

__all__ = ["save_smplx_motion"]


def save_smplx_motion(path: str | os.PathLike[str], motion: Motion, body: BodyModel, *,
                      gender: str | None = None, compress: bool = True) -> Path:
    """Write an SMPL-X motion with its parameters (module docstring).

    Args:
        path: destination ``.npz``; its folder must exist.
        motion: a motion of the SMPL-X backend; body: that backend.
        gender: the gender written (default: ``motion.meta["smplx_gender"]``, else from the
            model file's name).
        compress: deflate the members.
    Raises:
        ValueError: not an SMPL-X motion, or a mismatched model (one line).
    """
    path = output_path(path)
    motion.validate(label=f"motion for {str(path)!r}")
    gender = gender or motion.meta.get("smplx_gender")
    extra = amass_arrays(motion, body, gender=gender)
    write_npz_atomic(path, {**_arrays(motion), **extra}, compress)
    return path
