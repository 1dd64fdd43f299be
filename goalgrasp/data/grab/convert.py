"""Converting GRAB sequences into goalgrasp sequence files (DESIGN §8).

GRAB is licensed (non-commercial, no redistribution): the files written here are derived from
it and are the user's own; never ship them. Each selected frame (GNet) or segment (MNet,
:mod:`goalgrasp.data.grab.select`) becomes one :class:`~goalgrasp.data.sequence.Sequence`
(SMPL-X, world z-up, meters), written under its object's split (:data:`GRAB_SPLITS`)::

    convert_grab("GRAB", "models/smplx", "out/gnet", kind="gnet")
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

from goalgrasp.body.smplx import SMPLXBody
from goalgrasp.body.smplx_file import find_smplx_model
from goalgrasp.data.grab.read import (
    LAYOUT_HINT,
    GrabSequence,
    check_root,
    grab_subject_body,
    list_grab_sequences,
    read_grab_sequence,
    read_npz,
    sequence_meshes,
)
from goalgrasp.data.grab.select import motion_segment, static_grasp_frames
from goalgrasp.data.sequence import Sequence, save_sequence

__all__ = ["grab_to_sequences", "convert_grab"]


def _sequence(seq: GrabSequence, frames: np.ndarray, fps: float, kind: str, contact_ids,
              extra: dict[str, Any]) -> Sequence:
    meta = {"source": "grab", "kind": kind, "subject": seq.subject, "gender": seq.gender,
            "intent": seq.intent, "sequence": seq.name, "source_fps": seq.fps,
            "source_frames": frames.tolist(), "subject_mesh": str(seq.subject_mesh),
            "smplx_model": seq.body.model_path.name, "flat_hand_mean": seq.flat_hand_mean,
            "licence": "derived from GRAB (non-commercial): do not redistribute", **extra}
    return Sequence(
        fps=fps, body_model="smplx", shape=seq.shape, rotations=seq.rotations[frames],
        translation=seq.translation[frames], object_source=str(seq.object_mesh),
        object_name=seq.object_name, object_pose=seq.object_pose[frames],
        grasp_frame=len(frames) - 1, contact=seq.contact_body[frames][:, contact_ids] > 0,
        support=seq.support, split=seq.split, meta=meta)


def grab_to_sequences(
    seq: GrabSequence, kind: Literal["gnet", "mnet"] = "gnet", body: SMPLXBody | None = None,
    *, stride: int = 1, fps: float = 30.0,
) -> list[Sequence]:
    """Goalgrasp :class:`~goalgrasp.data.sequence.Sequence` objects from a GRAB sequence.

    Args:
        seq: the sequence (:func:`read_grab_sequence`).
        kind: ``"gnet"``: one T = 1 sequence per :func:`static_grasp_frames` frame (every
            ``stride``-th); ``"mnet"``: the :func:`motion_segment` at ``fps`` (at most one).
        body: the body whose ``regions.right_hand`` orders ``contact`` (default ``seq.body``).
        stride: keep every ``stride``-th selected GNet frame.
        fps: MNet output rate; the source rate must be a multiple of it.
    Returns:
        The sequences (empty when nothing is selected); ``meta["source_frames"]`` holds the
        source frame indices.
    """
    if kind not in ("gnet", "mnet"):
        raise ValueError(f"kind must be 'gnet' or 'mnet', got {kind!r}.")
    if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
        raise ValueError(f"stride must be a positive int, got {stride!r}.")
    contact_ids = (body or seq.body).regions.right_hand.cpu().numpy()
    if kind == "gnet":
        return [_sequence(seq, np.array([t]), fps, kind, contact_ids, {})
                for t in static_grasp_frames(seq)[::stride]]
    step = seq.fps / fps
    if not (fps > 0 and step >= 1 and math.isclose(step, round(step), abs_tol=1e-6)):
        raise ValueError(f"cannot downsample {seq.fps:g} fps to {fps:g} fps: the source rate "
                         "must be a whole multiple of fps (GRAB: 120 -> 30).")
    segment = motion_segment(seq)
    if segment is None:
        return []
    start, end = segment
    frames = np.arange(end, start - 1, -round(step))[::-1]
    return [_sequence(seq, frames, fps, kind, contact_ids, {"segment": [start, end]})]


def convert_grab(
    grab_root: str | os.PathLike,
    model_path: str | os.PathLike | None,
    out_dir: str | os.PathLike,
    kind: Literal["gnet", "mnet"] = "gnet",
    stride: int = 1,
    progress: bool = True,
    dtype: torch.dtype = torch.float32,
) -> dict[str, Any]:
    """Convert every GRAB sequence to ``out_dir/{split}/{subject}_{name}_{k}.npz`` files.

    ``k`` is the source (120 fps) frame of a GNet grasp, or the first source frame kept in an
    MNet segment. Every file is first checked for keys, meshes and a SMPL-X model (nothing is
    written if one fails); then each GRAB sequence's files are written all or none (every file
    atomically; on an error the files of the sequence being written are removed, those of
    finished sequences stay whole).

    Args:
        grab_root: the GRAB folder; model_path: SMPL-X model file or folder (per gender).
        out_dir: output folder (created); kind, stride: as :func:`grab_to_sequences`.
        progress: show a tqdm bar; dtype: body dtype.
    Returns:
        Summary counts: ``sequences`` read, ``converted`` (with output), ``skipped`` (none
        selected), ``files`` per split, ``frames`` written, and the settings.
    """
    from tqdm import tqdm

    if kind not in ("gnet", "mnet"):
        raise ValueError(f"kind must be 'gnet' or 'mnet', got {kind!r}.")
    if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
        raise ValueError(f"stride must be a positive int, got {stride!r}.")
    root = check_root(grab_root)
    paths = list_grab_sequences(root)
    if not paths:
        raise FileNotFoundError(f"no sequences under {root / 'grab'} (expected grab/s1/*.npz); "
                                f"{LAYOUT_HINT}.")
    subjects = {}
    for path in paths:  # fail before writing anything (the contact arrays are not loaded)
        data = read_npz(path, skip=("contact", "table", "lhand", "rhand"))
        subject_mesh, _ = sequence_meshes(root, path, data)
        find_smplx_model(model_path, str(data["gender"]))
        subjects[path] = (subject_mesh, str(data["gender"]))
    out = Path(out_dir)
    files = {"train": 0, "validation": 0, "test": 0}
    summary: dict[str, Any] = {"sequences": len(paths), "converted": 0, "skipped": 0,
                               "files": files, "frames": 0, "kind": kind, "stride": stride,
                               "out": str(out)}
    bodies: dict[tuple[Path, str], SMPLXBody] = {}
    with tqdm(paths, desc=f"GRAB -> {kind}", unit="seq", disable=not progress) as bar:
        for path in bar:
            key = subjects[path]
            if key not in bodies:
                bodies[key] = grab_subject_body(model_path, *key, dtype=dtype)
            seq = read_grab_sequence(path, root, model_path, body=bodies[key])
            sequences = grab_to_sequences(seq, kind, stride=stride)
            if not sequences:
                summary["skipped"] += 1
                continue
            folder = out / seq.split
            folder.mkdir(parents=True, exist_ok=True)
            written: list[Path] = []
            try:
                for item in sequences:
                    name = f"{seq.subject}_{seq.name}_{item.meta['source_frames'][0]}.npz"
                    written.append(save_sequence(folder / name, item))
            except BaseException:
                for done in written:
                    done.unlink(missing_ok=True)
                raise
            summary["converted"] += 1
            files[seq.split] += len(written)
            summary["frames"] += sum(item.num_frames for item in sequences)
            bar.set_postfix(files=sum(files.values()))
    return summary
