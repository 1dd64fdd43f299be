"""Reference sequences as motions: the synthetic corpus, GRAB conversions, any sequence file.

Evaluation (``goalgrasp evaluate --reference``) and the perceptual study (``goalgrasp study
make --reference``) show and measure a sequence the way they show and measure a generated
motion: :func:`sequence_to_motion` cuts it at its grasp frame into a
:class:`~goalgrasp.motion.Motion`, and :class:`SequenceBodies` gives each sequence its body
model, built once.
"""

from __future__ import annotations

import os
from pathlib import Path

from goalgrasp.body import BodyModel, create_body
from goalgrasp.data.sequence import Sequence, resolve_object
from goalgrasp.motion import Motion

__all__ = ["SequenceBodies", "sequence_to_motion"]


class SequenceBodies:
    """The body model of each sequence, built once per backend, rig or GRAB subject.

    Anny sequences get the Anny rig their joint count names (``given`` when it fits); SMPL-X
    sequences need the model file (``smplx_model``); GRAB conversions
    (``meta["source"] == "grab"``) get their subject's personal template
    (:func:`goalgrasp.data.grab.grab_subject_body`).
    """

    def __init__(self, smplx_model: str | os.PathLike[str] | None = None,
                 given: BodyModel | None = None) -> None:
        self.smplx_model = smplx_model
        self.given = given
        self._cache: dict[tuple[str, ...], BodyModel] = {}

    def __call__(self, seq: Sequence, label: str = "sequence") -> BodyModel:
        """The body of ``seq``.

        Raises:
            ValueError: an SMPL-X sequence and no ``smplx_model``.
        """
        if (self.given is not None and self.given.name == seq.body_model
                and self.given.num_joints == seq.num_joints):
            return self.given
        if seq.body_model == "smplx" and self.smplx_model is None:
            raise ValueError(f"{label} is an SMPL-X sequence: pass your SMPL-X model file "
                             "(--smplx-model)")
        if seq.body_model == "smplx" and seq.meta.get("source") == "grab":
            key = ("grab", str(seq.meta.get("subject_mesh")), str(seq.meta.get("gender")))
            if key not in self._cache:
                from goalgrasp.data.grab import grab_subject_body

                self._cache[key] = grab_subject_body(self.smplx_model, key[1], key[2])
            return self._cache[key]
        key = (seq.body_model, str(seq.num_joints))
        if key not in self._cache:
            if seq.body_model == "smplx":
                self._cache[key] = create_body("smplx", model_path=self.smplx_model)
            else:
                rig = "anny" if seq.num_joints == 104 else "anny-notoes"
                self._cache[key] = create_body(seq.body_model, rig=rig)
        return self._cache[key]


def sequence_to_motion(seq: Sequence, body: BodyModel,
                       gso_dir: str | os.PathLike[str] | Path | None = None,
                       label: str = "sequence") -> Motion:
    """A sequence's frames 0..grasp_frame as a :class:`~goalgrasp.motion.Motion`, the object
    where it is at the grasp frame (as ``evaluate_rollouts`` measures the corpus).

    Args:
        seq: the sequence (T frames, grasp frame G >= 1).
        body: its body model (same backend and joint count).
        gso_dir: GSO object folder for ``gso:`` objects (:func:`resolve_object`).
        label: what to call the sequence in messages.
    Returns:
        A motion of G + 1 frames, grasp frame G; ``meta`` names the source and the object.
    Raises:
        ValueError: a static grasp (G = 0), a body that does not fit, or an object that
            cannot be found.
    """
    g = int(seq.grasp_frame)
    if g < 1:
        raise ValueError(f"{label}: grasp_frame is {g}: a static grasp, not a motion; give "
                         "motion sequences (grasp_frame >= 1)")
    if seq.body_model != body.name or seq.num_joints != body.num_joints:
        raise ValueError(f"{label}: a {seq.body_model} sequence with {seq.num_joints} joints "
                         f"does not fit the {body.name} body with {body.num_joints} joints")
    obj = resolve_object(seq, gso_dir)
    return Motion.from_parameters(
        body, seq.rotations[:g + 1], seq.translation[:g + 1], seq.shape, obj, grasp_frame=g,
        object_pose=seq.object_pose[g], fps=seq.fps,
        meta={"source": "sequence", "object_name": seq.object_name,
              "object_source": seq.object_source})
