"""``generate(body="smplx")`` on the shipped Anny networks: SMPL-X motions by retargeting.

    from goalgrasp.body.smplx import SMPLXBody
    from goalgrasp.pipeline import generate
    body = SMPLXBody("SMPLX_NEUTRAL.npz")           # the user's own model file
    motions = generate("mug", (0.6, 0.0, 0.8), body=body, shape=betas)   # betas (10,)

:func:`goalgrasp.pipeline.generate` comes here when the body is SMPL-X and no networks are
given (the shipped ones are Anny's): Anny's shape is fitted to the SMPL-X body's proportions
(:func:`~goalgrasp.retarget.proportions.fit_anny_shape`), the motions are generated on that
Anny body, then each is retargeted (:func:`~goalgrasp.retarget.transfer.retarget_motion`).
The SMPL-X motions keep the Anny motions' frames, object, support, hand and meta; their
``meta["retarget"]`` holds the Anny shape, the fit's joint errors and the stage times, and
``meta["smplx_gender"]`` the gender (from the model file's name unless given).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import torch

from goalgrasp._device import resolve_device
from goalgrasp.body import BodyModel, create_body
from goalgrasp.body.anny_body import AnnyBody
from goalgrasp.motion import Motion
from goalgrasp.retarget.proportions import GENDER_PHENOTYPE, fit_anny_shape
from goalgrasp.retarget.transfer import RetargetConfig, retarget_motion

__all__ = ["generate_smplx", "gender_of", "check_betas", "uses_retargeting"]


def gender_of(body: BodyModel) -> str:
    """``"female"``, ``"male"`` or ``"neutral"`` from the SMPL-X model file's name."""
    stem = Path(getattr(body, "model_path", "")).stem.lower()
    for gender in ("female", "male"):  # "female" contains "male": test it first
        if gender in stem:
            return gender
    return "neutral"


def check_betas(body: BodyModel, betas) -> torch.Tensor:
    """(S,) betas of the body's dtype (zeros for None).

    Raises:
        ValueError: not ``body.shape_dim`` finite numbers (one line naming the fix).
    """
    if betas is None:
        return body.default_shape()[0]
    b = torch.as_tensor(betas, dtype=body.dtype).reshape(-1)
    if b.shape[0] != body.shape_dim:
        raise ValueError(f"betas has {b.shape[0]} values but the SMPL-X body uses "
                         f"{body.shape_dim}; pass {body.shape_dim} betas (or build the body "
                         f"with num_betas={b.shape[0]}).")
    if not bool(torch.isfinite(b).all()):
        raise ValueError("betas holds NaN or infinite values; pass finite numbers.")
    return b


def uses_retargeting(body, gnet, mnet) -> bool:
    """True when :func:`goalgrasp.pipeline.generate` should come here: an SMPL-X body (name
    or model) and no networks given (the shipped networks are Anny's)."""
    name = body if isinstance(body, str) else getattr(body, "name", None)
    return name == "smplx" and gnet is None and mnet is None


def generate_smplx(
    object,
    object_position,
    object_yaw: float = 0.0,
    shape=None,
    *,
    body: str | BodyModel = "smplx",
    gender: str | None = None,
    start_pose=None,
    retarget_config: RetargetConfig | None = None,
    anny: AnnyBody | None = None,
    **options: Any,
) -> list[Motion]:
    """SMPL-X motions from the shipped Anny networks (module docstring).

    Args:
        object, object_position, object_yaw: as :func:`goalgrasp.pipeline.generate`.
        shape: (S,) SMPL-X betas (default zeros).
        body: ``"smplx"`` (the model file from ``$GOALGRASP_SMPLX_DIR`` or the cache) or an
            :class:`~goalgrasp.body.smplx.SMPLXBody`.
        gender: ``"neutral"``, ``"male"`` or ``"female"`` (default: from the file name); it
            sets Anny's gender phenotype and is written to the AMASS-style file.
        start_pose: not supported here (it would be SMPL-X parameters, the networks pose
            Anny): pass ``start_position`` / ``start_heading``.
        retarget_config: settings of the retargeting.
        anny: the Anny backend (default: built here).
        options: the other arguments of :func:`goalgrasp.pipeline.generate` (start, samples,
            seed, support, hand, configs, progress, ``device`` ...).
    Raises:
        ValueError: bad betas, gender or start_pose (one line).
    """
    from goalgrasp.pipeline import generate

    if start_pose is not None:
        raise ValueError("start_pose is not supported with an SMPL-X body on the shipped Anny "
                         "networks; pass start_position and start_heading instead.")
    smplx = create_body("smplx") if isinstance(body, str) else body
    if smplx.name != "smplx":
        raise ValueError(f"generate_smplx needs an SMPL-X body, got {smplx.name!r}.")
    gender = gender_of(smplx) if gender is None else gender
    if gender not in GENDER_PHENOTYPE:
        raise ValueError(f"gender must be one of {list(GENDER_PHENOTYPE)}, got {gender!r}.")
    betas = check_betas(smplx, shape)
    anny = anny or AnnyBody()
    clock = time.perf_counter()
    anny_shape = fit_anny_shape(anny, smplx, betas, gender)
    fit_s = time.perf_counter() - clock
    device = options.pop("device", None)
    runner = anny  # generation runs on the device; the retargeting reads the CPU motions
    if device is not None and resolve_device(device) != anny.device:
        runner = AnnyBody().to(resolve_device(device))
    motions = generate(object, object_position, object_yaw, shape=anny_shape, body=runner,
                       device=device, **options)
    out = []
    for m in motions:
        result = retarget_motion(m, smplx, betas, anny=anny, config=retarget_config,
                                 meta={"proportions_s": fit_s, "gender": gender,
                                       "smplx_model": Path(smplx.model_path).name})
        result.motion.meta["smplx_gender"] = gender
        out.append(result.motion)
    return out
