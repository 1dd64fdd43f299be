"""The study's inputs: motion files (``motion.npz``) and sequence files, found and loaded.

A sequence file (:mod:`goalgrasp.data.sequence`: a corpus or GRAB sequence) becomes a
:class:`~goalgrasp.motion.Motion` by skinning its body parameters with the body model it names
and placing its object at its pose at the grasp frame; frames after the grasp frame are left
out, as in the motion benchmark (:func:`goalgrasp.evaluate.motion_eval`), because generated
motions end at the grasp. Conventions: world z-up, meters, 30 fps.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

from goalgrasp.motion import Motion, load_motion

if TYPE_CHECKING:
    from goalgrasp.body.base import BodyModel
    from goalgrasp.data.sequence import Sequence

__all__ = ["BodyCache", "file_format", "find_inputs", "load_input", "sequence_to_motion"]

FileFormat = Literal["motion", "sequence"]
#: Fewest frames a clip may have (a single frame is a picture, not a motion).
MIN_FRAMES = 2


def file_format(path: Path) -> FileFormat | None:
    """``"motion"`` or ``"sequence"`` from the keys of the npz at ``path``; None for another npz.

    Raises:
        ValueError: ``path`` is not a readable npz file.
    """
    try:
        with np.load(path, allow_pickle=False) as npz:
            keys = set(npz.files)
    except Exception as exc:  # zipfile and numpy raise many types for a broken file
        raise ValueError(f"{path}: not a readable .npz file ({type(exc).__name__}: {exc})"
                         ) from None
    if {"vertices", "faces", "joints"} <= keys:
        return "motion"
    if {"object_source", "rotations", "translation"} <= keys:
        return "sequence"
    return None


def find_inputs(paths: Iterable[str | os.PathLike[str]], role: str,
                formats: tuple[FileFormat, ...]) -> tuple[list[tuple[Path, FileFormat]],
                                                          list[Path]]:
    """Expand files and folders into the input files of one role.

    A folder contributes every ``*.npz`` below it (sorted, hidden ones excepted) that is of
    one of ``formats``; other npz files there (e.g. ``*_amass.npz`` exports) are skipped and
    returned. A file named directly must be of one of ``formats``.

    Args:
        paths: files and folders.
        role: ``"generated"`` or ``"reference"`` (for messages).
        formats: accepted formats.
    Returns:
        ``(files, skipped)``: (path, format) pairs in order, and skipped npz files.
    Raises:
        FileNotFoundError: a path does not exist.
        ValueError: a file is unreadable or of another format.
    """
    found: list[tuple[Path, FileFormat]] = []
    skipped: list[Path] = []
    accepted = " or ".join(f"{f} files" for f in formats)
    for given in paths:
        path = Path(given)
        if path.is_dir():
            candidates = sorted(p for p in path.rglob("*.npz") if p.is_file() and not any(
                part.startswith(".") for part in p.relative_to(path).parts))
            for candidate in candidates:
                kind = file_format(candidate)
                if kind in formats:
                    found.append((candidate, kind))
                else:
                    skipped.append(candidate)
        elif path.is_file():
            kind = file_format(path)
            if kind not in formats:
                what = f"a {kind} file" if kind else "neither a motion nor a sequence file"
                raise ValueError(f"{path}: {role} inputs must be {accepted}; this is {what}")
            found.append((path, kind))
        else:
            raise FileNotFoundError(f"{role} input {str(path)!r} does not exist; check the path.")
    return found, skipped


def sequence_to_motion(seq: Sequence, body: BodyModel, gso_dir: str | os.PathLike[str] | None
                       = None, *, label: str = "sequence") -> Motion:
    """A sequence's frames 0..grasp_frame as a :class:`Motion` (module docstring).

    Args:
        seq: the sequence (T frames, grasp frame G >= 1).
        body: its body model (same backend and joint count).
        gso_dir: GSO object folder for ``gso:`` objects (see
            :func:`goalgrasp.data.resolve_object`).
        label: what to call the sequence in messages.
    Returns:
        A motion of G + 1 frames, grasp frame G, object at its pose at frame G.
    Raises:
        ValueError: a static grasp (G = 0) or a body model that does not match.
    """
    from goalgrasp.data.sequence import resolve_object

    g = int(seq.grasp_frame)
    if g < MIN_FRAMES - 1:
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
              "object_source": seq.object_source},
    )


class BodyCache:
    """Body models for sequence files, built once per backend and rig."""

    def __init__(self, body: BodyModel | None, smplx_model: str | os.PathLike[str] | None):
        self.given, self.smplx_model, self.cache = body, smplx_model, {}

    def get(self, seq: Sequence, label: str) -> BodyModel:
        from goalgrasp.body import create_body

        if (self.given is not None and self.given.name == seq.body_model
                and self.given.num_joints == seq.num_joints):
            return self.given
        key = (seq.body_model, seq.num_joints)
        if key not in self.cache:
            if seq.body_model == "smplx":
                if self.smplx_model is None:
                    raise ValueError(f"{label} is an SMPL-X sequence: pass your SMPL-X model "
                                     "file (--smplx-model)")
                self.cache[key] = create_body("smplx", model_path=self.smplx_model)
            else:
                rig = "anny" if seq.num_joints == 104 else "anny-notoes"
                self.cache[key] = create_body("anny", rig=rig)
        return self.cache[key]


def load_input(path: Path, fmt: FileFormat, bodies: BodyCache,
               gso_dir: str | os.PathLike[str] | None = None) -> Motion:
    """Load one input as a validated motion of at least :data:`MIN_FRAMES` frames.

    Raises:
        ValueError: an unreadable or invalid file, or too few frames (one line naming it).
    """
    if fmt == "motion":
        motion = load_motion(path)
    else:
        from goalgrasp.data.sequence import load_sequence

        seq = load_sequence(path)
        motion = sequence_to_motion(seq, bodies.get(seq, str(path)), gso_dir, label=str(path))
    if motion.num_frames < MIN_FRAMES:
        raise ValueError(f"{path}: {motion.num_frames} frame; a study clip needs a motion of at "
                         f"least {MIN_FRAMES} frames (a goal grasp alone is not a motion)")
    return motion
