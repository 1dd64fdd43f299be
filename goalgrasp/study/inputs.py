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

from goalgrasp.data.reference import SequenceBodies, sequence_to_motion
from goalgrasp.motion import Motion, load_motion

if TYPE_CHECKING:
    pass

__all__ = ["file_format", "find_inputs", "load_input"]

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


def load_input(path: Path, fmt: FileFormat, bodies: SequenceBodies,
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
        motion = sequence_to_motion(seq, bodies(seq, str(path)), gso_dir, label=str(path))
    if motion.num_frames < MIN_FRAMES:
        raise ValueError(f"{path}: {motion.num_frames} frame; a study clip needs a motion of at "
                         f"least {MIN_FRAMES} frames (a goal grasp alone is not a motion)")
    return motion
