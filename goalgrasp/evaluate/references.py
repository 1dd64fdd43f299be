"""Reference data for ``goalgrasp evaluate``: sequence folders and mocap clips, as jobs, and
their rows measured by the same code as the generated motions (``goalgrasp.evaluate.rows``).

A reference folder holds sequence files (``goalgrasp.data.sequence``): the synthetic corpus's
motions (``CORPUS/motions/motions/validation``), GRAB converted by ``goalgrasp data grab``, or
any other source written in that format. Each is cut at its grasp frame and measured; static
grasps (grasp frame 0) give no row. Mocap clips (CMU) are measured by
:func:`goalgrasp.evaluate.rows.clip_row`: the ASF/AMC walks of ``shared/data/mocap/cmu``
(:data:`goalgrasp.data.mocap.CMU_WALKS`) under the label :data:`CMU_LABEL`, the BVH walks of
``shared/data/mocap/cmu_bvh`` (its ``index.json``) under
:data:`goalgrasp.data.mocap.CORPUS_GROUP` or, for the held-out subjects
(:data:`goalgrasp.data.mocap.HELD_OUT_SUBJECTS`), :data:`goalgrasp.data.mocap.HELD_OUT_GROUP`.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Any

from goalgrasp.data.mocap import (
    CMU_WALKS,
    CORPUS_GROUP,
    HELD_OUT_GROUP,
    HELD_OUT_SUBJECTS,
    cmu_bvh_walks,
)
from goalgrasp.data.reference import SequenceBodies, sequence_to_motion
from goalgrasp.data.sequence import load_sequence
from goalgrasp.evaluate.report import CMU_LABEL, is_clip_source
from goalgrasp.evaluate.rows import clip_row, motion_row
from goalgrasp.objects.catalogue import find_gso_dir

__all__ = ["CMU_LABEL", "cmu_jobs", "measure_reference", "reference_jobs", "reference_label"]

logger = logging.getLogger(__name__)


def reference_label(folder: Path, first: Path, given: str | None) -> str:
    """``given``, else ``"GRAB"`` / ``"synthetic corpus"`` from the first file's ``meta``, else
    the folder's name."""
    if given:
        return given
    try:
        meta = load_sequence(first).meta
    except ValueError:
        return folder.name
    if meta.get("source") == "grab":
        return "GRAB"
    if str(meta.get("generator", "")).startswith("goalgrasp.synth"):
        return "synthetic corpus"
    return folder.name


def cmu_jobs(folder: str | Path) -> list[tuple[str, str, Path]]:
    """(job id, label, file) of the CMU walks in ``folder``: the ASF/AMC walks
    (:data:`~goalgrasp.data.mocap.CMU_WALKS`) or, in a folder with an ``index.json``, the BVH
    walks by subject group.

    Raises:
        FileNotFoundError: no such folder, or no walk found in it.
    """
    root = Path(folder)
    found = [root / n for n in CMU_WALKS if (root / n).is_file()]
    if found:
        return [(f"cmu:{p.stem}", CMU_LABEL, p) for p in found]
    if (root / "index.json").is_file():
        walks = cmu_bvh_walks(root)
        if walks:
            return [(f"cmu_bvh:{c}", HELD_OUT_GROUP if s in HELD_OUT_SUBJECTS else CORPUS_GROUP,
                     root / f"{c}.bvh") for c, s in walks]
    raise FileNotFoundError(f"--cmu {str(folder)!r}: none of the CMU walks "
                            f"({', '.join(CMU_WALKS)}, or BVH walks listed in an index.json) "
                            "found there; pass shared/data/mocap/cmu or .../cmu_bvh")


def reference_jobs(references: tuple[str, ...] | list[str],
                   cmu: str | tuple[str, ...] | list[str] | None = None,
                   max_reference: int | None = None) -> list[tuple[str, str, Path]]:
    """(job id, label, file) of every reference sequence and mocap clip.

    Args:
        references: folders of sequence files, ``DIR`` or ``LABEL=DIR`` (every ``*.npz``
            below, sorted; the first ``max_reference`` of each).
        cmu: folder(s) of CMU clips (:func:`cmu_jobs`: ASF/AMC or BVH walks).
    Raises:
        FileNotFoundError: a missing folder or no CMU walk; ValueError: no sequence file.
    """
    jobs = []
    for spec in references:
        label, sep, folder = spec.partition("=")
        if not sep or os.sep in label:  # a plain folder (which may hold "=" in its path)
            label, folder = "", spec
        root = Path(folder)
        if not root.is_dir():
            raise FileNotFoundError(f"--reference {spec!r}: no folder {root}; pass a folder of "
                                    "sequence files (e.g. CORPUS/motions/motions/validation)")
        files = sorted(p for p in root.rglob("*.npz") if not p.name.startswith("."))
        if not files:
            raise ValueError(f"--reference {spec!r}: no .npz sequence files in {root}")
        files = files[:max_reference]
        label = reference_label(root, files[0], label or None)
        jobs += [(f"ref:{label}:{p.relative_to(root)}", label, p) for p in files]
    for folder in ([cmu] if isinstance(cmu, str | Path) else list(cmu or [])):
        jobs += cmu_jobs(folder)
    return jobs


def _find_gso(folder: Path, given: str | None) -> str | None:
    """The GSO folder of a corpus at ``folder``: ``given``, else what
    ``goalgrasp.objects.catalogue.find_gso_dir`` finds, else (a motion corpus, whose
    ``config.json`` names its grasp corpus) the grasp corpus's objects folder."""
    found = find_gso_dir(folder, given)
    if found is not None:
        return found
    for f in [folder, *folder.parents][:3]:
        config = f / "config.json"
        if config.is_file():
            try:
                grasps = json.loads(config.read_text()).get("grasps")
            except (json.JSONDecodeError, AttributeError, OSError):
                continue
            if isinstance(grasps, str) and Path(grasps).is_dir():
                return find_gso_dir(Path(grasps))
    return None


def measure_reference(label: str, path: Path, bodies: SequenceBodies,
                      gso_dir: str | None = None) -> list[dict[str, Any]]:
    """The rows of one reference file: a mocap clip (``label`` :data:`CMU_LABEL`) or a motion
    sequence (none for a static grasp), with ``source`` = ``label`` and the file name.

    Raises:
        ValueError / FileNotFoundError: an unreadable file, a missing object or model file.
    """
    if is_clip_source(label):
        row = clip_row(path)
        row.update(source=label, file=path.name, clip=path.stem)
        return [row]
    seq = load_sequence(path)
    if seq.grasp_frame < 1:
        logger.info("skipping %s: a static grasp (grasp_frame 0), not a motion", path)
        return []
    body = bodies(seq, str(path))
    motion = sequence_to_motion(seq, body, _find_gso(path.parent, gso_dir), str(path))
    row = motion_row(motion, body)
    row.update(source=label, file=path.name, object=seq.object_name)
    return [row]
