"""Make a perceptual-study site: clips of generated and reference motions, blind, as a static
folder that any web server (or a zip sent to raters) serves.

Layout of ``out_dir``::

    index.html      the study page (self-contained: inline CSS and JavaScript, no network)
    clips/ID.mp4    one H.264 clip per motion, ID 8 random hex digits (no hint of its source)
    manifest.json   clip list, questions, catch rule, seed, rater-order rule (public)
    key.json        which clip is generated, reference or catch, and its source file
                    (private: the page never loads it; keep it off the public copy)

Clips are rendered with :func:`goalgrasp.export.video.write_video` and its default camera
(fixed per clip, framing the whole motion from the front-right of the final heading), the
same for every kind, at the motion's frame rate (30 fps). Everything is deterministic in
``seed``. The folder is written into a temporary folder beside ``out_dir`` and renamed at the
end, so a failure leaves nothing behind. Conventions: world z-up, meters, seconds.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import random
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tqdm import tqdm

from goalgrasp.data.reference import SequenceBodies
from goalgrasp.study.design import (
    CATCH_RULE,
    CSV_COLUMNS,
    LIKERT,
    QUESTIONS,
    RATER_PATTERN,
    catch_motion,
    clip_ids,
    rater_order,
)
from goalgrasp.study.inputs import find_inputs, load_input
from goalgrasp.study.page import study_page

if TYPE_CHECKING:
    from goalgrasp.body.base import BodyModel

__all__ = ["SCHEMA_VERSION", "Study", "make_study", "study_order"]

#: Version of the manifest and key layouts.
SCHEMA_VERSION = 1
_ANSWER_SECONDS = 20.0  # rough time a rater needs for the four questions (for the estimate)
_ORDER_RULE = ("rater order: FNV-1a 32-bit hash of 'SEED:RATER' seeds mulberry32; Fisher-Yates "
               "shuffle picks per_rater of 'clips' (all when null), then the picked clips and "
               "'always' (the catch clips) are shuffled together")


@dataclass
class Study:
    """What :func:`make_study` wrote.

    Attributes:
        out: the site folder.
        study: the study id (in the page, the manifest, the key and every CSV row).
        generated, reference, catch: clip counts per kind.
        skipped: npz files found in the input folders that are neither motions nor sequences.
    """

    out: Path
    study: str
    generated: int
    reference: int
    catch: int
    skipped: list[Path] = field(default_factory=list)


@dataclass
class _Item:
    kind: str  # "generated", "reference" or "catch"
    path: Path
    fmt: str
    frames: int
    seconds: float
    base_kind: str | None = None  # for a catch clip: the kind of the motion it breaks


def _check_arguments(seed: int, catch_trials: int, clips_per_rater: int | None,
                     size: tuple[int, int]) -> None:
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ValueError(f"seed must be an integer, got {seed!r}")
    if isinstance(catch_trials, bool) or not isinstance(catch_trials, int) or catch_trials < 0:
        raise ValueError(f"catch_trials must be an integer >= 0, got {catch_trials!r}")
    if clips_per_rater is not None and (not isinstance(clips_per_rater, int)
                                        or clips_per_rater < 1):
        raise ValueError(f"clips_per_rater must be None or an integer >= 1, got "
                         f"{clips_per_rater!r}")
    if len(size) != 2 or min(int(s) for s in size) < 16:
        raise ValueError(f"size must be (width, height) of at least 16 pixels, got {size}")


def _inputs(generated, reference, bodies: SequenceBodies, gso_dir
            ) -> tuple[list[_Item], list[Path]]:
    """Find and check every input (loading each once) before anything is written."""
    gen, skipped_g = find_inputs(generated, "generated", ("motion",))
    ref, skipped_r = find_inputs(reference, "reference", ("motion", "sequence"))
    for role, files, given in (("generated", gen, generated), ("reference", ref, reference)):
        if not files:
            shown = ", ".join(str(p) for p in given) or "(nothing given)"
            raise ValueError(f"no {role} motions found in {shown}; give motion.npz files"
                             + (" or sequence files" if role == "reference" else "")
                             + " or folders holding them")
    seen: dict[Path, str] = {}
    items = []
    for kind, files in (("generated", gen), ("reference", ref)):
        for path, fmt in files:
            real = path.resolve()
            if real in seen:
                raise ValueError(f"{path} is given twice (as {seen[real]} and as {kind}); give "
                                 "each motion once")
            seen[real] = kind
            motion = load_input(path, fmt, bodies, gso_dir)
            items.append(_Item(kind, path, fmt, motion.num_frames, motion.duration))
    return items, skipped_g + skipped_r


def _plan(items: list[_Item], catch_trials: int, seed: int) -> list[_Item]:
    """Append the catch clips: bases drawn alternately from generated and reference motions."""
    rng = random.Random(f"goalgrasp-study-catch:{seed}")
    groups = {k: [i for i in items if i.kind == k] for k in ("generated", "reference")}
    for k in groups:
        rng.shuffle(groups[k])
    catch = []
    for i in range(catch_trials):
        kind = ("generated", "reference")[i % 2]
        base = groups[kind][(i // 2) % len(groups[kind])]
        catch.append(dataclasses.replace(base, kind="catch", base_kind=kind))
    return items + catch


def _study_id(seed: int, clips: dict[str, _Item], per_rater: int | None) -> str:
    content = json.dumps([seed, per_rater, sorted((cid, i.kind, str(i.path), i.frames)
                                                   for cid, i in clips.items())])
    return hashlib.sha256(content.encode()).hexdigest()[:10]


def _staging_dir(out: Path) -> Path:
    """A fresh temporary folder beside ``out``, after checking that ``out`` may be made."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"output {out} is a file; give a folder for the study site")
    if out.is_dir() and any(out.iterdir()):
        raise ValueError(f"output folder {out} is not empty; choose a new folder (an existing "
                         "study and its key.json are never overwritten)")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=f".{out.name}-", dir=out.parent))
    except OSError as exc:
        raise OSError(f"cannot write the study site to {out}: {exc.strerror or exc}; choose "
                      "another output folder") from None


def _write_json(path: Path, data: dict[str, Any]) -> None:
    path.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n", encoding="utf-8")


def make_study(
    generated: Sequence[str | os.PathLike[str]],
    reference: Sequence[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str],
    *,
    seed: int = 0,
    catch_trials: int = 2,
    clips_per_rater: int | None = None,
    size: tuple[int, int] = (640, 480),
    require_full_view: bool = True,
    title: str = "Motion rating study",
    gso_dir: str | os.PathLike[str] | None = None,
    smplx_model: str | os.PathLike[str] | None = None,
    body: BodyModel | None = None,
    progress: bool = True,
) -> Study:
    """Render the clips and write the study site (module docstring) into ``out_dir``.

    Args:
        generated: ``motion.npz`` files, or folders searched for them.
        reference: ground-truth ``motion.npz`` or sequence files (``goalgrasp.data``), or
            folders; a sequence is shown up to its grasp frame.
        out_dir: the site folder to create (must not exist, or be empty).
        seed: fixes clip ids, catch clips and, with the rater id, every rater's order.
        catch_trials: number of catch clips (teleporting bodies, see
            :mod:`goalgrasp.study.design`) every rater sees.
        clips_per_rater: rated clips each rater sees (a random subset per rater id), or None
            for all.
        size: (width, height) of the clips in pixels.
        require_full_view: the page enables "Next" only once the clip has played to its end.
        title: page title.
        gso_dir: GSO object folder for sequences with ``gso:`` objects.
        smplx_model: SMPL-X model file, for SMPL-X sequences.
        body: a body model to reuse for sequences of its backend (else one is built).
        progress: show a tqdm bar on stderr while rendering.
    Returns:
        A :class:`Study` summary.
    Raises:
        ValueError: no motions, an unreadable or invalid input, a non-empty ``out_dir``, bad
            arguments (one line).
        FileNotFoundError: an input does not exist.
        OSError: ``out_dir`` cannot be written, or no ffmpeg is found.
    """
    from goalgrasp.export.video import find_ffmpeg, write_video

    _check_arguments(seed, catch_trials, clips_per_rater, size)
    out = Path(out_dir)
    bodies = SequenceBodies(smplx_model, given=body)
    items, skipped = _inputs(generated, reference, bodies, gso_dir)
    if find_ffmpeg() is None:
        raise OSError("no ffmpeg found to encode the clips: pip install imageio-ffmpeg")
    items = _plan(items, catch_trials, seed)
    clips = dict(zip(clip_ids(len(items), seed), items, strict=True))
    ids = sorted(clips)  # render and list by id: no order or timestamp follows the kinds
    study = _study_id(seed, clips, clips_per_rater)
    rated = [c for c in ids if clips[c].kind != "catch"]
    always = [c for c in ids if clips[c].kind == "catch"]
    per_rater = None if clips_per_rater is None or clips_per_rater >= len(rated) else \
        clips_per_rater
    shown = (len(rated) if per_rater is None else per_rater) + len(always)
    mean_seconds = sum(clips[c].seconds for c in ids) / len(ids)
    minutes = max(1, math.ceil(shown * (mean_seconds + _ANSWER_SECONDS) / 60))

    stage = _staging_dir(out)
    try:
        (stage / "clips").mkdir()
        for cid in tqdm(ids, desc="study clips", unit="clip", disable=not progress):
            item = clips[cid]
            motion = load_input(item.path, item.fmt, bodies, gso_dir)
            if item.kind == "catch":
                motion = catch_motion(motion)
            write_video(stage / "clips" / f"{cid}.mp4", motion, fps=motion.fps,
                        size=(int(size[0]), int(size[1])), progress=False)
        questions = [{"id": q, "text": text} for q, text in QUESTIONS]
        order = {"clips": rated, "always": always, "per_rater": per_rater,
                 "rule": _ORDER_RULE}
        manifest = {
            "schema_version": SCHEMA_VERSION, "study": study, "seed": seed, "title": title,
            "questions": questions, "likert": list(LIKERT), "scale": [1, 5],
            "clips": [{"id": c, "file": f"clips/{c}.mp4", "frames": clips[c].frames,
                       "seconds": round(clips[c].seconds, 3)} for c in ids],
            "catch": {"count": len(always), "rule": CATCH_RULE},
            "order": order, "trials_per_rater": shown, "require_full_view": require_full_view,
            "csv_columns": list(CSV_COLUMNS), "rater_pattern": RATER_PATTERN,
            "video": {"width": int(size[0]), "height": int(size[1]), "format": "mp4 (H.264)"},
            "estimated_minutes": minutes,
        }
        key = {
            "schema_version": SCHEMA_VERSION, "study": study, "seed": seed,
            "catch_rule": CATCH_RULE,
            "clips": {c: {"kind": i.kind, "source": str(i.path), "format": i.fmt,
                          "frames": i.frames, **({"base_kind": i.base_kind} if i.base_kind
                                                 else {})}
                      for c, i in sorted(clips.items())},
            "skipped_inputs": [str(p) for p in skipped],
        }
        page = {"study": study, "seed": seed, "clips": rated, "always": always,
                "per_rater": per_rater, "questions": questions, "likert": list(LIKERT),
                "columns": list(CSV_COLUMNS), "rater_pattern": RATER_PATTERN,
                "clip_dir": "clips", "require_full_view": bool(require_full_view),
                "minutes": minutes}
        _write_json(stage / "manifest.json", manifest)
        _write_json(stage / "key.json", key)
        (stage / "index.html").write_text(study_page(page, title), encoding="utf-8")
        os.chmod(stage, 0o755)  # mkdtemp's 0700 would hide the site from a web server
        if out.is_dir():
            out.rmdir()  # empty (checked above)
        os.rename(stage, out)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    counts = {k: sum(1 for i in items if i.kind == k) for k in ("generated", "reference",
                                                                 "catch")}
    return Study(out=out, study=study, skipped=skipped, **counts)


def study_order(site: str | os.PathLike[str] | dict[str, Any], rater: str) -> list[str]:
    """The clip ids rater ``rater`` sees, in order, for a site folder or its loaded manifest."""
    manifest = site if isinstance(site, dict) else json.loads(
        (Path(site) / "manifest.json").read_text(encoding="utf-8"))
    order = manifest["order"]
    return rater_order(rater, order["clips"], order["always"], manifest["seed"],
                       order["per_rater"])
