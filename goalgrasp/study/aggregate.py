"""Aggregate a perceptual study: rater CSVs plus the site's ``key.json`` -> the paper's table.

Procedure (as in GOAL's perceptual study):

1. Read every CSV the study page wrote (columns :data:`~goalgrasp.study.design.CSV_COLUMNS`;
   one file may hold several raters). A repeated (rater, clip) pair keeps its first rating.
2. Drop raters who fail a catch trial: a rating of a catch clip breaking the key's catch rule
   (overall realism above 2), or a catch clip the rater did not rate. ``max_catch_failures``
   allows some.
3. Over the ratings of the kept raters: mean and sample standard deviation (ddof = 1) of each
   feature, for generated and for reference clips; ratings per item (min, median, max).
4. Warnings (in the result, never printed) for items with fewer than ``min_raters`` ratings
   (the paper has at least 10 raters per item), raters dropped, repeats ignored.
"""

from __future__ import annotations

import csv
import json
import os
import statistics
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from goalgrasp.export.files import write_bytes_atomic
from goalgrasp.study.design import CATCH_RULE, FEATURES, QUESTIONS, catch_passed

__all__ = ["aggregate", "results_table", "write_results"]

KINDS = ("generated", "reference")
_LABELS = {"overall": "Overall motion", "foot_contact": "Foot-ground contact",
           "grasp": "Final hand-object grasp", "head": "Head orientation"}


def _load_key(key_path: Path) -> dict[str, Any]:
    if not key_path.is_file():
        raise FileNotFoundError(f"study key {str(key_path)!r} does not exist; give the site's "
                                "key.json")
    try:
        key = json.loads(key_path.read_text(encoding="utf-8"))
        clips = key["clips"]
        if not isinstance(clips, dict) or not all(
                isinstance(v, dict) and v.get("kind") in (*KINDS, "catch")
                for v in clips.values()):
            raise ValueError("clips must map ids to {kind: generated|reference|catch}")
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{key_path}: not a study key.json ({type(exc).__name__}: {exc})"
                         ) from None
    return key


def _read_csv(path: Path, key: dict[str, Any]) -> list[dict[str, Any]]:
    """The rows of one rater CSV, checked against the key (one-line errors)."""
    if not path.is_file():
        raise FileNotFoundError(f"ratings file {str(path)!r} does not exist; check the path.")
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            reader = csv.DictReader(fh)
            header = reader.fieldnames or []
            missing = [c for c in ("rater", "clip", *FEATURES) if c not in header]
            if missing:
                raise ValueError(f"{path}: missing column {missing[0]!r}; a ratings CSV has "
                                 f"rater, clip, {', '.join(FEATURES)} (got {header})")
            raw = list(reader)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ValueError(f"{path}: not a readable CSV ({type(exc).__name__}: {exc})") from None
    rows = []
    for line, r in enumerate(raw, start=2):
        where = f"{path} line {line}"
        study = (r.get("study") or "").strip()
        if study and study != key.get("study"):
            raise ValueError(f"{where}: study {study!r}, but the key is for study "
                             f"{key.get('study')!r}; give the key of the study these ratings "
                             "are from")
        clip = (r.get("clip") or "").strip()
        if clip not in key["clips"]:
            raise ValueError(f"{where}: clip {clip!r} is not in the study key (a CSV from "
                             "another study?)")
        rater = (r.get("rater") or "").strip()
        if not rater:
            raise ValueError(f"{where}: empty rater id")
        ratings = {}
        for feature in FEATURES:
            value = (r.get(feature) or "").strip()
            if value not in ("1", "2", "3", "4", "5"):
                raise ValueError(f"{where}: {feature} must be an integer 1-5, got {value!r}")
            ratings[feature] = int(value)
        rows.append({"rater": rater, "clip": clip, "ratings": ratings})
    return rows


def _stats(values: list[int]) -> dict[str, Any]:
    return {"n": len(values),
            "mean": statistics.fmean(values) if values else None,
            "std": statistics.stdev(values) if len(values) > 1 else None}


def aggregate(csv_paths: Iterable[str | os.PathLike[str]], key_path: str | os.PathLike[str],
              *, min_raters: int = 10, max_catch_failures: int = 0) -> dict[str, Any]:
    """Aggregate rater CSVs of one study (module docstring).

    Args:
        csv_paths: CSV files written by the study page.
        key_path: the site's ``key.json``.
        min_raters: warn for items with fewer ratings than this (the paper: 10).
        max_catch_failures: catch trials a rater may fail and still be kept.
    Returns:
        A JSON-able dict: ``study``, ``raters`` (answered, kept, dropped with reasons),
        ``features`` (feature -> kind -> ``{"n", "mean", "std"}``, Likert 1-5),
        ``items`` (ratings per item: min, median, max, per clip), ``ratings`` (counts),
        ``warnings`` (list of one-line strings), ``questions``, ``catch_rule``.
    Raises:
        FileNotFoundError, ValueError: a missing or malformed file (one line naming it).
    """
    key_path = Path(key_path)
    key = _load_key(key_path)
    paths = [Path(p) for p in csv_paths]
    if not paths:
        raise ValueError("no ratings CSV given; give the files the raters downloaded")
    rows, repeats, seen = [], 0, set()
    for path in paths:
        for row in _read_csv(path, key):
            pair = (row["rater"], row["clip"])
            if pair in seen:
                repeats += 1
                continue
            seen.add(pair)
            rows.append(row)
    clips = key["clips"]
    rule = key.get("catch_rule", CATCH_RULE)
    catch_ids = sorted(c for c, v in clips.items() if v["kind"] == "catch")
    raters = sorted({r["rater"] for r in rows})
    dropped: dict[str, str] = {}
    for rater in raters:
        mine = {r["clip"]: r["ratings"] for r in rows if r["rater"] == rater}
        failed = [c for c in catch_ids if c in mine and not catch_passed(mine[c], rule)]
        unrated = [c for c in catch_ids if c not in mine]
        if len(failed) > max_catch_failures:
            dropped[rater] = (f"failed {len(failed)} of {len(catch_ids)} catch trials "
                              f"({rule['question']} > {rule['max']})")
        elif unrated:
            dropped[rater] = f"did not rate {len(unrated)} of {len(catch_ids)} catch clips"
    kept = [r for r in rows if r["rater"] not in dropped and clips[r["clip"]]["kind"] != "catch"]

    features = {f: {k: _stats([r["ratings"][f] for r in kept if clips[r["clip"]]["kind"] == k])
                    for k in KINDS} for f in FEATURES}
    rated = sorted(c for c, v in clips.items() if v["kind"] in KINDS)
    per_item = {c: {"kind": clips[c]["kind"], "n": 0,
                    "mean": dict.fromkeys(FEATURES)} for c in rated}
    for c in rated:
        mine = [r["ratings"] for r in kept if r["clip"] == c]
        per_item[c]["n"] = len(mine)
        if mine:
            per_item[c]["mean"] = {f: statistics.fmean(m[f] for m in mine) for f in FEATURES}
    counts = [per_item[c]["n"] for c in rated]
    items = {"count": len(rated), "min": min(counts, default=0),
             "median": statistics.median(counts) if counts else 0,
             "max": max(counts, default=0), "per_item": per_item}

    warnings = []
    if dropped:
        warnings.append(f"{len(dropped)} of {len(raters)} raters dropped for failing catch "
                        f"trials: {', '.join(sorted(dropped))}")
    if not catch_ids:
        warnings.append("the study has no catch trials: no rater could be checked")
    few = [c for c in rated if per_item[c]["n"] < min_raters]
    if few:
        warnings.append(f"{len(few)} of {len(rated)} items have fewer than {min_raters} "
                        f"ratings (min {items['min']}); the paper's protocol has at least "
                        f"{min_raters} raters per item")
    if repeats:
        warnings.append(f"{repeats} repeated (rater, clip) ratings ignored (the first kept)")
    for kind in KINDS:
        if features["overall"][kind]["n"] == 0:
            warnings.append(f"no ratings of {kind} clips from kept raters")
    return {
        "schema_version": 1, "study": key.get("study"), "key": str(key_path),
        "csv_files": [str(p) for p in paths],
        "raters": {"answered": len(raters), "kept": len(raters) - len(dropped),
                   "dropped": len(dropped), "dropped_raters": dropped},
        "ratings": {"total": len(rows), "used": len(kept), "repeats_ignored": repeats},
        "features": features, "items": items, "min_raters": min_raters,
        "catch_rule": rule, "questions": [{"id": q, "text": t} for q, t in QUESTIONS],
        "warnings": warnings,
    }


def _cell(s: dict[str, Any]) -> str:
    if s["mean"] is None:
        return "n/a"
    return f"{s['mean']:.2f} ± {s['std']:.2f}" if s["std"] is not None else f"{s['mean']:.2f}"


def results_table(result: dict[str, Any]) -> str:
    """The result of :func:`aggregate` as Markdown: a summary line, the mean ± std table
    (rows generated and reference, columns the four features), the item counts, warnings."""
    raters, items = result["raters"], result["items"]
    clip_counts = {k: sum(1 for v in items["per_item"].values() if v["kind"] == k)
                   for k in KINDS}
    lines = [
        f"# Perceptual study {result['study']}",
        "",
        f"Raters: {raters['answered']} answered, {raters['dropped']} dropped by the catch "
        f"trials, {raters['kept']} kept. Ratings per item: min {items['min']}, median "
        f"{items['median']:g}, max {items['max']} ({items['count']} items).",
        "",
        "| Motions | " + " | ".join(_LABELS.get(f, f) for f in FEATURES) + " |",
        "| --- |" + " --- |" * len(FEATURES),
    ]
    for kind in KINDS:
        n = result["features"]["overall"][kind]["n"]
        label = f"{kind.capitalize()} ({clip_counts[kind]} clips, {n} ratings)"
        cells = [_cell(result["features"][f][kind]) for f in FEATURES]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += ["", "Likert scale 1 (very unrealistic) to 5 (very realistic); mean ± sample "
              "standard deviation over all ratings of the kept raters. Reference: ground-truth "
              "motions."]
    if result["warnings"]:
        lines += ["", "Warnings:", ""] + [f"- {w}" for w in result["warnings"]]
    return "\n".join(lines) + "\n"


def write_results(result: dict[str, Any], out_dir: str | os.PathLike[str]) -> tuple[Path, Path]:
    """Write ``results.json`` and ``results.md`` into ``out_dir`` (created), atomically each.

    Raises:
        OSError: ``out_dir`` cannot be created or written (one line).
    """
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        json_path, md_path = out / "results.json", out / "results.md"
        write_bytes_atomic(json_path, (json.dumps(result, indent=2, sort_keys=True,
                                                  allow_nan=False) + "\n").encode())
        write_bytes_atomic(md_path, results_table(result).encode())
    except OSError as exc:
        raise OSError(f"cannot write study results to {out}: {exc.strerror or exc}; choose "
                      "another --out") from None
    return json_path, md_path
