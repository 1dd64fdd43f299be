"""``goalgrasp corpus motions`` / ``corpus make``: approach-and-grasp sequences, resumable.

Layout of ``--out``:

    config.json                            the run's settings (a resumed run must match them)
    motions/{train,validation}/seq_IIIIII.npz   accepted sequences (goalgrasp.data.Sequence)
    records/seq_IIIIII.json                one record per finished sequence (written last: its
                                           "done" marker; a resumed run skips it)
    report/report.json, report.md, *.png   the summary, the realism figures, pictures

Sequence ``i`` takes a goal grasp of the grasp corpus chosen from ``(seed, i)`` alone
(:func:`goal_order`: with a validation share ``s``, every ``1/s``-th sequence takes the next
validation grasp, the others the next training grasp, each split cycled in a seeded order;
without one, grasp ``order[i % G]`` of all G grasps in a seeded order) and a start drawn from
``(seed, i)``, so the output does not depend on ``--workers`` nor on interruptions.
``corpus make`` first makes the grasp corpus in ``OUT/grasps`` (``corpus grasps``), then the
sequences from it.
"""

from __future__ import annotations

import json
import os
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from goalgrasp.parallel import check_backend, run_tasks
from goalgrasp.synth.corpus_grasps import _atomic_json, _summary

__all__ = ["run_motion_corpus", "grasp_files", "goal_order", "write_motion_report", "realism_table",
           "spread", "contact_sheet_picks"]


def grasp_files(grasps: str | os.PathLike) -> list[Path]:
    """The grasp corpus's accepted grasps (sorted), or a one-line error."""
    root = Path(grasps)
    files = sorted((root / "grasps").glob("*/*.npz")) if (root / "grasps").is_dir() else []
    if not files:
        raise ValueError(f"no grasps under {root}/grasps; make them with `goalgrasp corpus "
                         "grasps --out DIR` and pass that DIR as --grasps")
    return files


def goal_order(splits: list[str], n: int, seed: int = 0,
               validation_share: float | None = 0.1) -> list[int]:
    """The goal grasp (an index into ``splits``) of each of the sequences ``0 .. n-1``.

    Args:
        splits: the split ("train" or "validation") of each goal grasp file, in file order.
        validation_share: share of the sequences made from validation grasps (the grasp
            corpus's validation split is small: its share of grasps would give too few
            validation sequences); ``None``: every grasp equally often, whatever its split.
    """
    order = np.random.default_rng(seed).permutation(len(splits)).tolist()
    if validation_share is None:
        return [order[i % len(order)] for i in range(n)]
    if not 0.0 <= validation_share < 1.0:
        raise ValueError(f"--validation-share must be in [0, 1), got {validation_share}")
    val = [g for g in order if splits[g] == "validation"]
    train = [g for g in order if splits[g] != "validation"]
    if not val or not train:
        return [order[i % len(order)] for i in range(n)]
    goals = []
    for i in range(n):
        before, upto = int(i * validation_share), int((i + 1) * validation_share)
        goals.append(val[before % len(val)] if upto > before else train[(i - upto) % len(train)])
    return goals


_state: dict[str, Any] = {}


def _init_worker(files: list[str], order: list[int], seed: int, out: str, config,
                 gso_dir: str | None, device: str = "cpu") -> None:
    import torch

    from goalgrasp._device import resolve_device
    from goalgrasp.body import create_body

    torch.set_num_threads(1)  # one core per worker
    _state.update(files=files, order=order, seed=seed, out=Path(out), config=config,
                  body=create_body("anny").to(resolve_device(device)), objects={},
                  gso_dir=gso_dir)


def _run_one(index: int) -> dict:
    from goalgrasp.data.sequence import load_sequence, resolve_object, save_sequence
    from goalgrasp.synth.motions import sample_start, synthesize_motion

    start_t = time.perf_counter()
    files, order = _state["files"], _state["order"]
    goal_file = files[order[index % len(order)]]
    goal = load_sequence(goal_file)
    objects = _state["objects"]
    if goal.object_source not in objects:
        objects[goal.object_source] = resolve_object(goal, gso_dir=_state["gso_dir"])
    rng = np.random.default_rng([_state["seed"], index])
    cfg = _state["config"]
    start = sample_start(goal, rng, cfg)
    result = synthesize_motion(_state["body"], goal, start, objects[goal.object_source], rng,
                               cfg)
    out = _state["out"]
    path = None
    if result.passed:
        seq = result.sequence
        seq.meta["goal_file"] = Path(goal_file).name
        path = out / "motions" / seq.split / f"seq_{index:06d}.npz"
        save_sequence(path, seq)
    record = {"index": index, "goal": Path(goal_file).name, "object": goal.object_name,
              "split": goal.split, "passed": result.passed, "reasons": result.reasons,
              "metrics": result.metrics, "file": str(path.relative_to(out)) if path else None,
              "seconds": time.perf_counter() - start_t}
    _atomic_json(out / "records" / f"seq_{index:06d}.json", record)
    return record


def run_motion_corpus(
    grasps: str | os.PathLike, n: int, out: str | os.PathLike, seed: int = 0,
    workers: int = 1, progress: bool = True, config=None, gso_dir: str | None = None,
    report: bool = True, validation_share: float | None = 0.1, ray: str | None = None,
    device: str = "cpu",
) -> dict:
    """Make (or resume) ``n`` sequences from the grasp corpus ``grasps``; returns the report.

    ``config`` (a :class:`~goalgrasp.synth.motions.MotionConfig`) overrides the defaults;
    ``validation_share``: see :func:`goal_order`; ``ray``: run the sequences as tasks on
    that Ray cluster instead of local processes (:func:`goalgrasp.parallel.run_tasks`; the
    same files); ``device``: where each worker's body model and solves run (``cpu``, ``cuda``,
    ``auto``).
    """
    import dataclasses

    from tqdm import tqdm

    from goalgrasp._device import resolve_device
    from goalgrasp.synth.motions import MOTION_GENERATOR, MotionConfig

    resolve_device(device)  # no GPU for "cuda": the one-line error before any file
    if n < 1:
        raise ValueError(f"--n must be at least 1, got {n}")
    check_backend(workers, ray)
    cfg = config or MotionConfig()
    files = grasp_files(grasps)
    splits = [f.parent.name for f in files]  # grasps/{train,validation}/*.npz
    order = goal_order(splits, n, seed, validation_share)
    out = Path(out)
    settings = {"grasps": str(Path(grasps).resolve()), "grasp_count": len(files), "seed": seed,
                "generator": MOTION_GENERATOR,
                "settings": json.loads(json.dumps(dataclasses.asdict(cfg)))}
    if validation_share is not None:
        settings["validation_share"] = validation_share
    try:
        for sub in ("motions/train", "motions/validation", "records", "report"):
            (out / sub).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OSError(f"cannot write to output folder {out}: {exc.strerror}; choose another --out"
                      ) from None
    config_path = out / "config.json"
    if config_path.exists():
        if json.loads(config_path.read_text()) != settings:
            raise ValueError(f"{out} holds sequences made with other settings or grasps; use "
                             "the same --grasps/--seed to resume it, or another --out")
    else:
        _atomic_json(config_path, settings)
    done = {int(p.stem.split("_")[1]) for p in (out / "records").glob("seq_*.json")}
    todo = [i for i in range(n) if i not in done]
    started = time.perf_counter()
    bar = tqdm(total=n, initial=n - len(todo), desc="sequences", unit="seq",
               disable=not progress)
    accepted = 0
    args = ([str(f) for f in files], order, seed, str(out), cfg, gso_dir, str(device))
    for record in run_tasks(_run_one, todo, setup=_init_worker, setup_args=args,
                            workers=workers, ray=ray):
        accepted += bool(record["passed"])
        bar.set_postfix(accepted=accepted)
        bar.update()
    bar.close()
    elapsed = time.perf_counter() - started
    return write_motion_report(out, n, elapsed, len(todo), workers, gso_dir=gso_dir,
                               pictures=report)


def write_motion_report(out: Path, n: int, elapsed: float = 0.0, new: int = 0,
                        workers: int = 1, gso_dir: str | None = None,
                        pictures: bool = True, measured: int = 200) -> dict:
    """Summarise the records under ``out``: gate pass rates, metrics, realism figures (on
    ``measured`` accepted sequences spread evenly over the run)."""
    out = Path(out)
    records = [json.loads(p.read_text()) for p in sorted((out / "records").glob("seq_*.json"))
               if int(p.stem.split("_")[1]) < n]
    reasons: Counter = Counter()
    figures: dict[str, list[float]] = {}
    splits: Counter = Counter()
    for r in records:
        reasons.update(r["reasons"])
        if r["passed"]:
            splits[r["split"]] += 1
        for k, v in r["metrics"].items():
            if isinstance(v, int | float) and not isinstance(v, bool):
                figures.setdefault(k, []).append(float(v))
    passed = sum(r["passed"] for r in records)
    report = {
        "sequences": len(records), "passed": passed,
        "pass_rate": passed / len(records) if records else 0.0,
        "accepted_per_split": dict(splits), "rejections": dict(reasons),
        "metrics": {k: _summary(v) for k, v in sorted(figures.items())},
        "worker_seconds_per_sequence": (sum(r["seconds"] for r in records) / len(records)
                                        if records else None),
        "this_run": {"new": new, "seconds": elapsed, "workers": workers,
                     "sequences_per_hour": 3600 * new / elapsed if new and elapsed else None},
    }
    realism = _realism(out, records, measured)
    if realism:
        report["realism"] = realism
    _atomic_json(out / "report" / "report.json", report)
    (out / "report" / "report.md").write_text(_markdown(report))
    if pictures:
        shown = contact_sheet_picks([r for r in records if r["passed"]])
        if shown:
            _pictures(out, shown, gso_dir)
    return report


def contact_sheet_picks(records: list[dict], count: int = 12) -> list[dict]:
    """Up to ``count`` accepted records for the contact sheet, nearest start first: start
    distances spread evenly from the nearest to the farthest (quantiles); around each quantile
    (within half the gap to the next) an object not shown yet is preferred."""
    ranked = sorted((r for r in records if r.get("metrics", {}).get("distance") is not None),
                    key=lambda r: (r["metrics"]["distance"], r["index"]))
    if not ranked:
        return records[:count]
    n = min(count, len(ranked))
    half = max(0.5, len(ranked) / (2 * n))
    taken: set[int] = set()
    objects: set = set()
    for q in np.linspace(0, len(ranked) - 1, n):
        near = [i for i in range(max(0, int(q - half)), min(len(ranked), int(q + half) + 1))
                if i not in taken] or [i for i in range(len(ranked)) if i not in taken]
        best = min(near, key=lambda i: (ranked[i].get("object") in objects, abs(i - q)))
        taken.add(best)
        objects.add(ranked[best].get("object"))
    return [ranked[i] for i in sorted(taken)]


def spread(items: list, limit: int) -> list:
    """Up to ``limit`` of ``items``, evenly spaced from the first to the last, in order."""
    if len(items) <= limit:
        return list(items)
    if limit < 2:
        return list(items[:limit])
    return [items[i] for i in np.linspace(0, len(items) - 1, limit).round().astype(int)]


def _realism(out: Path, records: list[dict], limit: int = 200) -> dict:
    """Gait, reach and naturalness figures of (up to ``limit``) accepted sequences, evenly spaced
    over the run, and of the CMU clips when they are found (ASF/AMC and BVH walks), measured
    with the same code (goalgrasp.metrics; the naturalness part:
    goalgrasp.synth.corpus_naturalness)."""
    from goalgrasp.data.sequence import load_sequence
    from goalgrasp.metrics import sequence_gait

    passed = spread([r for r in records if r["passed"]], limit)
    files = [out / r["file"] for r in passed]
    if not files:
        return {}
    from goalgrasp.body import create_body

    body = create_body("anny")
    rows = [sequence_gait(load_sequence(f), body) for f in files]
    keys = sorted({k for r in rows for k, v in r.items() if isinstance(v, int | float)})
    corpus = {k: _summary([r[k] for r in rows if isinstance(r.get(k), int | float)
                           and np.isfinite(r[k])]) for k in keys}
    result = {"corpus": corpus, "measured_sequences": len(rows)}
    from goalgrasp.data.mocap import cmu_reference

    # The CMU clips: $GOALGRASP_CMU_DIR, or ../shared/data/mocap/cmu beside a checkout.
    default = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "mocap" / "cmu"
    cmu_dir = Path(os.environ.get("GOALGRASP_CMU_DIR", default))
    if cmu_dir.is_dir():
        result["cmu"] = cmu_reference(cmu_dir)
    from goalgrasp.synth.corpus_naturalness import corpus_naturalness

    # The BVH walks: $GOALGRASP_CMU_BVH_DIR, or cmu_bvh beside the ASF/AMC folder.
    bvh_dir = Path(os.environ.get("GOALGRASP_CMU_BVH_DIR", cmu_dir.parent / "cmu_bvh"))
    distances = [r.get("metrics", {}).get("distance") for r in passed]
    result["naturalness"] = corpus_naturalness(files, distances, body, bvh_dir, cmu_dir)
    return result


#: (key, label, unit) of the realism table's rows.
REALISM_ROWS = (
    ("walk_speed_m_s", "walking speed", "m/s"),
    ("step_length_m", "step length", "m"),
    ("cadence_steps_min", "cadence", "steps/min"),
    ("pelvis_vertical_range_m", "pelvis vertical range", "m"),
    ("n_steps", "steps", ""),
    ("foot_sliding_pct", "foot sliding, whole mesh", "%"),
    ("foot_sliding_joints_pct", "foot sliding, foot points", "%"),
    ("reach_peak_time", "reach peak-speed time", "of the reach"),
    ("aperture_peak_time", "peak-aperture time", "of the reach"),
)


def realism_table(realism: dict) -> list[str]:
    """Markdown rows: corpus median (p10-p90) beside the CMU walks and the literature."""
    from goalgrasp.metrics import HUMAN_GAIT_REFERENCE, HUMAN_REACH_REFERENCE

    literature = dict(HUMAN_GAIT_REFERENCE)
    literature["reach_peak_time"] = HUMAN_REACH_REFERENCE["peak_speed_time"]
    literature["aperture_peak_time"] = HUMAN_REACH_REFERENCE["peak_aperture_time"]
    corpus, cmu = realism.get("corpus", {}), realism.get("cmu", {})
    ordinary = [cmu[k] for k in ("02_01", "02_02") if k in cmu]
    lines = [f"{realism.get('measured_sequences', 0)} corpus sequences measured; CMU: the two "
             "ordinary walks (02_01, 02_02) and the median of the level-ground clips.", "",
             "| figure | corpus median (p10-p90) | CMU 02_01 / 02_02 | CMU level median | "
             "literature |", "| --- | --- | --- | --- | --- |"]
    # A clip is a skeleton: its foot sliding is measured on its foot joints.
    cmu_key = {"foot_sliding_pct": None, "foot_sliding_joints_pct": "foot_sliding_pct"}
    for key, label, unit in REALISM_ROWS:
        c = corpus.get(key) or {}
        here = (f"{c['median']:.3g} ({c['p10']:.3g}-{c['p90']:.3g})" if c else "-")
        ck = cmu_key.get(key, key)
        walks = " / ".join(f"{w[ck]:.3g}" for w in ordinary if ck in w and w[ck] == w[ck])
        level = cmu.get("median_level", {}).get(ck) if ck else None
        lit = literature.get(key)
        lines.append(f"| {label} ({unit}) | {here} | {walks or '-'} | "
                     f"{'-' if level is None or level != level else f'{level:.3g}'} | "
                     f"{'-' if lit is None else f'{lit[0]:g}-{lit[1]:g}'} |")
    return lines


def _markdown(rep: dict) -> str:
    lines = ["# Motion corpus report", "",
             f"- sequences: {rep['sequences']}, passed the gate: {rep['passed']} "
             f"({100 * rep['pass_rate']:.1f} %), per split: {rep['accepted_per_split']}", "",
             "## Rejections (a sequence may fail several checks)", "", "| reason | count |",
             "| --- | --- |"]
    lines += [f"| {k} | {v} |" for k, v in sorted(rep["rejections"].items(), key=lambda x: -x[1])]
    lines += ["", "## Metrics (all sequences)", "", "| metric | median | p10 | p90 | max |",
              "| --- | --- | --- | --- | --- |"]
    for k, s in rep["metrics"].items():
        if s:
            lines.append(f"| {k} | {s['median']:.3g} | {s['p10']:.3g} | {s['p90']:.3g} | "
                         f"{s['max']:.3g} |")
    if "realism" in rep:
        lines += ["", "## Realism: corpus vs real mocap (same code)", ""]
        lines += realism_table(rep["realism"])
        if "naturalness" in rep["realism"]:
            from goalgrasp.synth.corpus_naturalness import naturalness_lines

            lines += ["", "## Naturalness: corpus vs real mocap (same code), and the targets",
                      ""]
            lines += naturalness_lines(rep["realism"]["naturalness"])
    lines += ["", "![sequences](sequences.png)", ""]
    return "\n".join(lines)


def _pictures(out: Path, shown: list[dict], gso_dir: str | None) -> None:
    """Six frames of each shown sequence from the side, one row each, in one grid."""
    import torch

    from goalgrasp.body import create_body
    from goalgrasp.data.sequence import load_sequence, resolve_object
    from goalgrasp.export import (
        Ground,
        MeshItem,
        box_item,
        frame_points,
        image_grid,
        render,
        save_png,
    )
    from goalgrasp.objects import place_at_pose

    body = create_body("anny")
    images = []
    for record in shown:
        seq = load_sequence(out / record["file"])
        obj = resolve_object(seq, gso_dir=gso_dir)
        pose = seq.object_pose[-1]
        placed = place_at_pose(obj, pose)
        with torch.no_grad():
            v = body(torch.as_tensor(seq.rotations), torch.as_tensor(seq.translation),
                     torch.as_tensor(seq.shape)[None]).vertices.numpy()
        travel = seq.translation[-1, :2] - seq.translation[0, :2]
        side = float(np.degrees(np.arctan2(travel[1], travel[0]))) - 90  # the body's right
        camera = frame_points(np.concatenate([v[0], v[-1], placed.vertices]), side, 10,
                              width=320, height=260, margin=0.12)
        for k in np.linspace(0, len(v) - 1, 6).round().astype(int):
            items = [MeshItem(v[k], body.faces.numpy(), (0.78, 0.66, 0.56), cull_back=True),
                     MeshItem(placed.vertices, placed.faces, (0.3, 0.5, 0.9)),
                     box_item(seq.support["centre"], seq.support["size"])]
            images.append(render(items, camera, ground=Ground()))
    save_png(out / "report" / "sequences.png", image_grid(images, 6))
