"""Retargeting Anny motions onto SMPL-X bodies (docs/smplx.md).

The shipped networks are trained on Anny; an SMPL-X user gets SMPL-X motions by generating on
an Anny body of the SMPL-X body's proportions
(:func:`~goalgrasp.retarget.proportions.fit_anny_shape`) and fitting the SMPL-X parameters
to it frame by frame (:func:`~goalgrasp.retarget.transfer.retarget_motion`);
:func:`generate_smplx` does both.
"""

from goalgrasp.retarget.proportions import fit_anny_shape
from goalgrasp.retarget.transfer import RetargetConfig, RetargetResult, retarget_motion

__all__ = ["RetargetConfig", "RetargetResult", "fit_anny_shape", "generate_smplx",
           "retarget_motion"]


def __getattr__(name: str):
    if name == "generate_smplx":  # imports the pipeline: only on use
        from goalgrasp.retarget.generate import generate_smplx

        return generate_smplx
    raise AttributeError(f"module 'goalgrasp.retarget' has no attribute {name!r}")
