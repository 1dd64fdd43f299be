"""``goalgrasp corpus grasps``: many whole-body static grasps, resumable, parallel, reported.

Layout of ``--out``:

    config.json                          the run's settings (a resumed run must match them)
    grasps/{train,validation}/scene_IIIIII_K.npz   accepted grasps (goalgrasp.data.Sequence)
    scenes/scene_IIIIII.json             one record per finished scene (written last: the
                                         scene's "done" marker; a resumed run skips it)
    report/report.json, report.md, grasps.png     the summary and pictures

Scene ``i`` depends only on (seed, i) and every computation is single-threaded and seeded, so
the output does not depend on ``--workers`` nor on interruptions.
"""

from __future__ import annotations

import json
import os
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from goalgrasp._atomic import atomic_path
from goalgrasp.objects.catalogue import ObjectEntry, builtin_pool, list_folder
from goalgrasp.parallel import check_backend, run_tasks
from goalgrasp.synth.scenes import scene_at

__all__ = ["object_pool", "run_grasp_corpus", "write_report"]


def object_pool(objects: str) -> list[ObjectEntry]:
    """Objects to draw from: ``"builtin"``, a GSO-style folder (``index.json``), or a folder of
    mesh files (each file one object, its split from its name); see
    :mod:`goalgrasp.objects.catalogue`."""
    if objects == "builtin":
        return builtin_pool()
    if not Path(objects).is_dir():
        raise ValueError(f"--objects {objects!r} is neither 'builtin' nor a folder of meshes; "
                         "pass 'builtin', a GSO folder or a folder of mesh files")
    return list_folder(objects, hint="pass a folder of mesh files, a GSO folder (with "
                                     "index.json) or 'builtin'")


def _atomic_json(path: Path, data: Any) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1, sort_keys=True))


# --- worker --------------------------------------------------------------------------------
_state: dict[str, Any] = {}


def _init_worker(pool: list[ObjectEntry], seed: int, out: str, config,
                 device: str = "cpu") -> None:
    import torch

    from goalgrasp._device import resolve_device
    from goalgrasp.body import create_body
    from goalgrasp.synth.grasps import ObjectCache

    torch.set_num_threads(1)  # one core per worker; threads would only contend
    body = create_body("anny").to(resolve_device(device))
    _state.update(pool=pool, seed=seed, out=Path(out), body=body,
                  cache=ObjectCache(pool), config=config)


def _run_chunk(indices: list[int]) -> list[dict]:
    """Synthesise scenes ``indices`` (one batched solve) and write their files and records."""
    from goalgrasp.data.sequence import save_sequence
    from goalgrasp.synth.grasps import synthesize_scenes

    start = time.perf_counter()
    body, out = _state["body"], _state["out"]
    scenes = [scene_at(_state["pool"], _state["seed"], i, body) for i in indices]
    results = synthesize_scenes(scenes, body, _state["cache"], _state["config"])
    seconds = (time.perf_counter() - start) / len(indices)  # the batch's time, shared out
    records = []
    for index, scene, result in zip(indices, scenes, results, strict=True):
        files = []
        for k, seq in enumerate(result.sequences):
            path = out / "grasps" / scene.split / f"scene_{index:06d}_{k}.npz"
            save_sequence(path, seq)
            files.append(str(path.relative_to(out)))
        record = {
            "index": index, "object": scene.object_name, "source": scene.object_source,
            "split": scene.split, "support_top": scene.support_top, "stature": scene.stature,
            "candidates": result.candidates,
            "passed": result.candidates - result.rejected.get("rejected grasps", 0),
            "accepted": files, "kinds": result.kinds, "metrics": result.metrics,
            "rejected": dict(result.rejected), "seconds": seconds,
        }
        _atomic_json(out / "scenes" / f"scene_{index:06d}.json", record)
        records.append(record)
    return records


# --- driver --------------------------------------------------------------------------------
def run_grasp_corpus(
    objects: str, n: int, out: str | os.PathLike, seed: int = 0, workers: int = 1,
    per_scene: int = 6, progress: bool = True, config=None, scenes_per_batch: int = 8,
    ray: str | None = None, device: str = "cpu",
) -> dict:
    """Make (or resume) a grasp corpus of ``n`` scenes; returns the report (see module doc).

    ``config`` (a :class:`~goalgrasp.synth.grasps.GraspSynthConfig`) overrides the default
    search and solver settings (tests use a fast one); ``per_scene`` is applied to it. Scenes
    are solved ``scenes_per_batch`` at a time in fixed groups (0..k-1, k..2k-1, ...), so the
    output does not depend on ``workers`` or on where a run was interrupted. ``ray``: run the
    groups as tasks on that Ray cluster instead of local processes
    (:func:`goalgrasp.parallel.run_tasks`; the same files). ``device``: where each worker's
    body model and solves run (``cpu``, ``cuda``, ``auto``; resolved by each worker).
    """
    import dataclasses

    from tqdm import tqdm

    from goalgrasp._device import resolve_device
    from goalgrasp.synth.grasps import GraspSynthConfig

    resolve_device(device)  # no GPU for "cuda": the one-line error before any file

    config_obj = dataclasses.replace(config or GraspSynthConfig(), per_scene=per_scene)

    if n < 1:
        raise ValueError(f"--n must be at least 1, got {n}")
    check_backend(workers, ray)
    if scenes_per_batch < 1:
        raise ValueError(f"--scenes-per-batch must be at least 1, got {scenes_per_batch}")
    pool = object_pool(objects)
    out = Path(out)
    config = {"objects": str(objects), "seed": seed, "per_scene": per_scene,
              "scenes_per_batch": scenes_per_batch,
              "generator": "goalgrasp.synth.grasps/1",
              "settings": json.loads(json.dumps(dataclasses.asdict(config_obj)))}
    try:
        for sub in ("grasps/train", "grasps/validation", "scenes", "report"):
            (out / sub).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OSError(f"cannot write to output folder {out}: {exc.strerror}; choose another --out"
                      ) from None
    config_path = out / "config.json"
    if config_path.exists():
        previous = json.loads(config_path.read_text())
        if previous != config:
            raise ValueError(f"{out} holds a corpus made with other settings; use the same "
                             "--objects/--seed/--per-scene to resume it, or another --out")
    else:
        _atomic_json(config_path, config)
    done = {int(p.stem.split("_")[1]) for p in (out / "scenes").glob("scene_*.json")}
    todo = [i for i in range(n) if i not in done]
    # A group is redone whole if any of its scenes is missing (same batch, same results).
    groups = sorted({i // scenes_per_batch for i in todo})
    chunks = [list(range(g * scenes_per_batch, min(n, (g + 1) * scenes_per_batch)))
              for g in groups]
    start = time.perf_counter()
    bar = tqdm(total=n, initial=n - len(todo), desc="grasp scenes", unit="scene",
               disable=not progress)
    accepted = 0
    for records in run_tasks(_run_chunk, chunks, setup=_init_worker,
                             setup_args=(pool, seed, str(out), config_obj, str(device)),
                             workers=workers,
                             ray=ray):
        for record in records:
            if record["index"] in done:
                continue  # redone with its group: counted already
            accepted += len(record["accepted"])
            bar.update()
        bar.set_postfix(accepted=accepted)
    bar.close()
    elapsed = time.perf_counter() - start
    gso_dir = str(objects) if (Path(objects) / "index.json").exists() else None
    return write_report(out, n, elapsed_new=elapsed, new_scenes=len(todo), workers=workers,
                        gso_dir=gso_dir)


def _summary(values: list[float]) -> dict:
    if not values:
        return {}
    a = np.asarray(values, dtype=np.float64)
    return {"median": float(np.median(a)), "p10": float(np.percentile(a, 10)),
            "p90": float(np.percentile(a, 90)), "max": float(a.max()), "min": float(a.min())}


def write_report(out: Path, n: int, elapsed_new: float = 0.0, new_scenes: int = 0,
                 workers: int = 1, pictures: int = 6, gso_dir: str | None = None) -> dict:
    """Summarise the scene records under ``out`` into report.json, report.md and grasps.png."""
    records = [json.loads(p.read_text()) for p in sorted((out / "scenes").glob("scene_*.json"))
               if int(p.stem.split("_")[1]) < n]
    per_object: dict[str, Counter] = {}
    reasons: Counter = Counter()
    kinds: Counter = Counter()
    figures: dict[str, list[float]] = {}
    for r in records:
        c = per_object.setdefault(r["object"], Counter())
        c.update(scenes=1, candidates=r["candidates"], passed=r["passed"],
                 accepted=len(r["accepted"]))
        reasons.update(r["rejected"])
        kinds.update(r["kinds"])
        for m in r["metrics"]:
            for k, v in m.items():
                if isinstance(v, int | float) and not isinstance(v, bool):
                    figures.setdefault(k, []).append(float(v))
    candidates = sum(c["candidates"] for c in per_object.values())
    passed = sum(c["passed"] for c in per_object.values())
    accepted = sum(c["accepted"] for c in per_object.values())
    seconds = sum(r["seconds"] for r in records)
    report = {
        "scenes": len(records), "candidates": candidates, "passed": passed,
        "accepted": accepted, "gate_pass_rate": passed / candidates if candidates else 0.0,
        "scenes_with_a_grasp": sum(1 for r in records if r["accepted"]),
        "rejections": dict(reasons), "kinds": dict(kinds),
        "metrics": {k: _summary(v) for k, v in sorted(figures.items())},
        "per_object": {k: dict(v) for k, v in sorted(per_object.items())},
        "worker_seconds_per_grasp": seconds / accepted if accepted else None,
        "this_run": {"new_scenes": new_scenes, "seconds": elapsed_new, "workers": workers,
                     "grasps_per_second": (sum(len(r["accepted"]) for r in records[-new_scenes:])
                                           / elapsed_new) if new_scenes and elapsed_new else None},
    }
    _atomic_json(out / "report" / "report.json", report)
    (out / "report" / "report.md").write_text(_markdown(report))
    # One grasp each from scenes spread over the run, so the pictures show variety.
    with_grasp = [r for r in records if r["accepted"]]
    picks = np.linspace(0, len(with_grasp) - 1, min(pictures, len(with_grasp))).round()
    shown = [(with_grasp[int(i)], with_grasp[int(i)]["accepted"][0]) for i in picks] if (
        with_grasp) else []
    if shown:
        _pictures(out, shown, gso_dir)
    return report


def _markdown(rep: dict) -> str:
    lines = ["# Grasp corpus report", "",
             f"- scenes: {rep['scenes']} ({rep['scenes_with_a_grasp']} with an accepted grasp)",
             f"- candidate grasps solved: {rep['candidates']}, passed the gate: {rep['passed']} "
             f"({100 * rep['gate_pass_rate']:.1f} %), kept: {rep['accepted']}",
             f"- grasp types kept: {rep['kinds']}", "", "## Rejections (a grasp may fail several "
             "checks)", "", "| reason | count |", "| --- | --- |"]
    lines += [f"| {k} | {v} |" for k, v in sorted(rep["rejections"].items(), key=lambda x: -x[1])]
    lines += ["", "## Metrics of kept grasps", "", "| metric | median | p10 | p90 | max |",
              "| --- | --- | --- | --- | --- |"]
    for k, s in rep["metrics"].items():
        if s:
            lines.append(f"| {k} | {s['median']:.3g} | {s['p10']:.3g} | {s['p90']:.3g} | "
                         f"{s['max']:.3g} |")
    lines += ["", "## Per object", "",
              "| object | scenes | candidates | passed | kept | pass rate |",
              "| --- | --- | --- | --- | --- | --- |"]
    for k, c in rep["per_object"].items():
        rate = 100 * c.get("passed", 0) / c["candidates"] if c.get("candidates") else 0.0
        lines.append(f"| {k} | {c['scenes']} | {c.get('candidates', 0)} | {c.get('passed', 0)} "
                     f"| {c.get('accepted', 0)} | {rate:.0f} % |")
    lines += ["", "![grasps](grasps.png)", ""]
    return "\n".join(lines)


def _pictures(out: Path, shown: list, gso_dir: str | None) -> None:
    """Each kept grasp from two views plus a hand close-up, in one grid."""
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
    for _record, file in shown:
        seq = load_sequence(out / file)
        obj = resolve_object(seq, gso_dir=gso_dir)
        pose = seq.object_pose[0]
        placed = place_at_pose(obj, pose)
        with torch.no_grad():
            v = body(torch.as_tensor(seq.rotations), torch.as_tensor(seq.translation),
                     torch.as_tensor(seq.shape)[None]).vertices[0].numpy()
        items = [MeshItem(v, body.faces.numpy(), (0.78, 0.66, 0.56), cull_back=True),
                 MeshItem(placed.vertices, placed.faces, (0.3, 0.5, 0.9)),
                 box_item(seq.support["centre"], seq.support["size"])]
        scene_points = np.concatenate([v, placed.vertices])
        ahead = seq.meta["scene"]["approach_direction"]
        facing = float(np.degrees(np.arctan2(ahead[1], ahead[0])))
        # Camera azimuths (goalgrasp.export.camera): front-left of the body, then its right.
        for az in (facing + 50, facing - 90):
            images.append(render(items, frame_points(scene_points, az, 15, width=320,
                                                     height=320), ground=Ground()))
        hand = v[body.regions.right_hand.numpy()]
        images.append(render(items, frame_points(np.concatenate([hand, placed.vertices]),
                                                 facing - 40, 35, width=320, height=320,
                                                 margin=0.2)))
    save_png(out / "report" / "grasps.png", image_grid(images, 3))
