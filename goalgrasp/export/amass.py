"""SMPL-X-style ``.npz`` export with AMASS-like keys, for SMPL-X motions only.

Keys written (numpy arrays, no pickles):

=======================  ================  =================================================
key                      dtype, shape      meaning
=======================  ================  =================================================
``poses``                float64 (T, 165)  axis-angle of the 55 joints: global orientation,
                                           21 body joints, jaw, two eyes, 15 + 15 finger
                                           joints (left hand, then right)
``trans``                float64 (T, 3)    SMPL-X ``transl``, meters (not the pelvis: the
                                           standard forward adds the rest pelvis of the betas)
``betas``                float64 (S,)      shape coefficients of the motion
``num_betas``            int64 ()          S
``gender``               str ()            ``"neutral"``, ``"male"`` or ``"female"``
``mocap_framerate``      float64 ()        frames per second (AMASS SMPL+H spelling)
``mocap_frame_rate``     float64 ()        the same (AMASS SMPL-X spelling)
``surface_model_type``   str ()            ``"smplx"``
``root_orient``          float64 (T, 3)    ``poses[:, :3]``
``pose_body``            float64 (T, 63)   ``poses[:, 3:66]``
``pose_jaw``             float64 (T, 3)    ``poses[:, 66:69]``
``pose_eye``             float64 (T, 6)    ``poses[:, 69:75]``
``pose_hand``            float64 (T, 90)   ``poses[:, 75:]``
=======================  ================  =================================================

Frame: the project's world, z-up, meters (AMASS is z-up too); hand poses are absolute
(``flat_hand_mean=True``) unless told otherwise. The standard SMPL-X forward of these
parameters with the same model file reproduces the motion's vertices
(:func:`goalgrasp.body.smplx.smplx_params_to_pose` is the inverse).
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
import torch

from goalgrasp.body.base import BodyModel
from goalgrasp.export.files import output_path, write_bytes_atomic
from goalgrasp.motion import Motion

__all__ = ["write_amass_npz", "amass_arrays", "GENDERS"]

GENDERS = ("neutral", "male", "female")


def _gender_of(body: BodyModel) -> str:
    stem = Path(getattr(body, "model_path", "")).stem.lower()
    for gender in ("female", "male", "neutral"):  # "female" contains "male": test it first
        if gender in stem:
            return gender
    return "neutral"


def amass_arrays(motion: Motion, body: BodyModel, *, gender: str | None = None,
                 flat_hand_mean: bool = True) -> dict[str, np.ndarray]:
    """The arrays :func:`write_amass_npz` writes (module table).

    Raises:
        ValueError: the motion or the body is not SMPL-X, or they do not match.
    """
    from goalgrasp.body.smplx import SMPLXBody, pose_to_smplx_params

    if motion.body_model != "smplx" or not isinstance(body, SMPLXBody):
        raise ValueError(f"the AMASS-style npz holds SMPL-X parameters but this motion's body "
                         f"model is {motion.body_model!r} (given a {body.name!r} model); export "
                         "GLB or BVH for other body models.")
    if motion.num_joints != body.num_joints or len(motion.shape) != body.shape_dim:
        raise ValueError(f"the motion has {motion.num_joints} joints and {len(motion.shape)} "
                         f"betas, the SMPL-X model {body.num_joints} and {body.shape_dim}; pass "
                         "the model (num_betas) the motion was made with.")
    gender = _gender_of(body) if gender is None else gender
    if gender not in GENDERS:
        raise ValueError(f"gender must be one of {list(GENDERS)}, got {gender!r}.")
    with torch.no_grad():
        params = pose_to_smplx_params(
            body, torch.as_tensor(motion.rotations, dtype=body.dtype, device=body.device),
            torch.as_tensor(motion.translation, dtype=body.dtype, device=body.device),
            torch.as_tensor(motion.shape, dtype=body.dtype, device=body.device),
            flat_hand_mean=flat_hand_mean)
    poses = params["poses"].double().cpu().numpy()
    fps = np.array(motion.fps, dtype=np.float64)
    return {
        "poses": poses,
        "trans": params["trans"].double().cpu().numpy(),
        "betas": motion.shape.astype(np.float64),
        "num_betas": np.array(len(motion.shape), dtype=np.int64),
        "gender": np.array(gender),
        "mocap_framerate": fps,
        "mocap_frame_rate": fps,
        "surface_model_type": np.array("smplx"),
        "root_orient": poses[:, :3],
        "pose_body": poses[:, 3:66],
        "pose_jaw": poses[:, 66:69],
        "pose_eye": poses[:, 69:75],
        "pose_hand": poses[:, 75:],
    }


def write_amass_npz(path: str | os.PathLike[str], motion: Motion, body: BodyModel, *,
                    gender: str | None = None, flat_hand_mean: bool = True) -> Path:
    """Write an SMPL-X motion as an AMASS-like ``.npz`` (atomically).

    Args:
        path: destination ``*.npz``; its folder must exist.
        motion: a motion made with the SMPL-X backend.
        body: that :class:`~goalgrasp.body.smplx.SMPLXBody` (same file and ``num_betas``).
        gender: written as is; None takes it from the model file name (``SMPLX_MALE.npz``
            -> ``"male"``), else ``"neutral"``.
        flat_hand_mean: True writes absolute hand poses; False writes them relative to the
            file's mean hand (for readers that add it back).
    Returns:
        The path written.
    Raises:
        ValueError: not an SMPL-X motion (export GLB or BVH instead), or a mismatched model.
    """
    path = output_path(path)
    arrays = amass_arrays(motion, body, gender=gender, flat_hand_mean=flat_hand_mean)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    write_bytes_atomic(path, buffer.getvalue())
    return path
