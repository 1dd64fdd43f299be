"""``goalgrasp generate --batch SCENES.jsonl --out DIR``: one folder of motions per scene.

Each line of the scenes file is one JSON object whose keys are ``generate``'s flag names with
underscores (:data:`SCENE_KEYS`): ``object``, ``object_position`` (m), ``object_yaw``
(degrees), ``object_units``, ``start_position`` (m), ``start_yaw`` (degrees), ``support``,
``hand``, ``samples``, ``seed``, ``formats``; a missing key takes the command line's flag
(or its default). Blank lines are skipped. Layout of ``DIR``:

    scene_LLLLLL/             the motions of line L (motion[_III].npz, .glb, .html, ...) and
                              scene.json (the scene as run); moved into place whole, so a
                              folder that exists is finished
    index.jsonl               one line per scene: line, name, status (ok / error), files,
                              bytes, frames, CPU and wall seconds, stage times or the error

A rerun skips the scenes the index lists (finished or failed: failures are deterministic;
``retry_failed`` runs them again) and redoes the others; a folder a killed worker left
half-written (``.scene_*.tmp``) is removed. A bad line is an ``error`` line of the index
naming its line number; the other scenes go on. Scene ``L`` depends only on its line
(its seed), and each worker runs one torch thread, so the files are the same bytes on one
process, several, or a Ray cluster (:mod:`goalgrasp.parallel`). The motions written here
carry no stage times in their ``meta`` (those differ from run to run; the index holds them).
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from goalgrasp._atomic import atomic_path
from goalgrasp.parallel import check_backend, run_tasks

__all__ = ["DEFAULT_OBJECT_POSITION", "FORMATS", "INDEX_FILE", "SCENE_KEYS", "check_formats",
           "run_batch_command",
           "generate_batch", "read_scenes", "write_motions"]

logger = logging.getLogger(__name__)

#: The formats ``generate`` writes, and their file suffixes.
FORMATS = {"npz": ".npz", "glb": ".glb", "bvh": ".bvh", "mp4": ".mp4", "gif": ".gif",
           "html": ".html", "amass": "_amass.npz"}
#: ``generate``'s default object position (the bottom centre on a table-height spot), m.
DEFAULT_OBJECT_POSITION = (0.6, 0.0, 0.8)
#: Keys of a scene line and the CLI's defaults for them.
SCENE_KEYS: dict[str, Any] = {
    "object": "mug", "object_position": None, "object_yaw": 0.0, "object_units": "auto",
    "start_position": None, "start_yaw": None, "support": "table", "hand": "right",
    "samples": 1, "seed": 0, "formats": "npz,glb,html"}
INDEX_FILE = "index.jsonl"
_UNITS, _HANDS = ("auto", "m", "cm", "mm"), ("right", "left", "auto")


def check_formats(formats: str | Sequence[str], body: str = "anny") -> list[str]:
    """The formats of a comma-separated string or a list, checked (one-line ValueError)."""
    items = formats.split(",") if isinstance(formats, str) else list(formats)
    found = [str(f).strip().lower() for f in items if str(f).strip()]
    unknown = [f for f in found if f not in FORMATS]
    if unknown or not found:
        raise ValueError(f"--formats: unknown {', '.join(unknown) or '(empty)'}; choose from "
                         f"{', '.join(FORMATS)}")
    if "amass" in found and body != "smplx":
        raise ValueError("--formats amass needs --body smplx (AMASS files are SMPL-X motions)")
    return found


def cli_bodies(name: str, smplx_model: str | os.PathLike[str] | None, device: Any
               ) -> tuple[Any, Any]:
    """(the exporters' body on the CPU, the body ``generate`` runs with on ``device``) of
    backend ``name`` (the same object on the CPU; the exporters read its buffers as arrays)."""
    from goalgrasp.body import create_body

    options = {"model_path": smplx_model} if name == "smplx" else {}
    body = create_body(name, **options)
    return body, body if device.type == "cpu" else create_body(name, **options).to(device)


def write_motions(folder: Path, motions: list, formats: Sequence[str], body,
                  progress: bool = False) -> list[str]:
    """Write each motion in each format into ``folder`` (``motion.*`` for one motion,
    ``motion_III.*`` for several); returns the file names in writing order."""
    from goalgrasp.export import write_amass_npz, write_bvh, write_glb, write_video, write_viewer
    from goalgrasp.motion import save_motion

    writers = {
        "npz": lambda path, m: save_motion(path, m),
        "glb": lambda path, m: write_glb(path, m, body),
        "bvh": lambda path, m: write_bvh(path, m, body),
        "mp4": lambda path, m: write_video(path, m, progress=progress),
        "gif": lambda path, m: write_video(path, m, size=(320, 240), progress=progress),
        "html": lambda path, m: write_viewer(path, m),
        "amass": lambda path, m: write_amass_npz(path, m, body),
    }
    names = []
    for i, motion in enumerate(motions):
        stem = "motion" if len(motions) == 1 else f"motion_{i:03d}"
        for fmt in formats:
            writers[fmt](folder / f"{stem}{FORMATS[fmt]}", motion)
            names.append(f"{stem}{FORMATS[fmt]}")
    return names


# --- the scenes file ---------------------------------------------------------------------------
def _numbers(value: Any, count: int | None, key: str) -> Any:
    if value is None:
        return None
    values = value if count is not None else [value]
    if (not isinstance(values, list) or (count is not None and len(values) != count)
            or not all(isinstance(v, int | float) and not isinstance(v, bool)
                       and math.isfinite(v) for v in values)):
        shape = f"a list of {count} numbers" if count else "a number"
        raise ValueError(f"{key} must be {shape}, got {json.dumps(value)}")
    return [float(v) for v in values] if count is not None else float(value)


def _scene(data: Any, defaults: dict[str, Any], body: str) -> dict[str, Any]:
    """One scene line's JSON value, checked and completed (one-line ValueError)."""
    if not isinstance(data, dict):
        raise ValueError(f"a scene line must be a JSON object, got {type(data).__name__}")
    unknown = sorted(set(data) - set(SCENE_KEYS))
    if unknown:
        raise ValueError(f"unknown key(s) {', '.join(unknown)}; the keys are "
                         f"{', '.join(SCENE_KEYS)}")
    s = {**defaults, **data}
    for key in ("object", "support", "object_units", "hand"):
        if not isinstance(s[key], str) or not s[key]:
            raise ValueError(f"{key} must be a non-empty string, got {json.dumps(s[key])}")
    if s["object_units"] not in _UNITS or s["hand"] not in _HANDS:
        bad = "object_units" if s["object_units"] not in _UNITS else "hand"
        raise ValueError(f"{bad} must be one of {', '.join(_UNITS if bad[0] == 'o' else _HANDS)}"
                         f", got {json.dumps(s[bad])}")
    for key in ("samples", "seed"):
        if isinstance(s[key], bool) or not isinstance(s[key], int) or (
                key == "samples" and s[key] < 1):
            raise ValueError(f"{key} must be an integer{' >= 1' if key == 'samples' else ''}, "
                             f"got {json.dumps(s[key])}")
    s["object_position"] = _numbers(s["object_position"], 3, "object_position") or list(
        DEFAULT_OBJECT_POSITION)
    s["start_position"] = _numbers(s["start_position"], 2, "start_position")
    s["object_yaw"] = _numbers(s["object_yaw"], None, "object_yaw")
    s["start_yaw"] = _numbers(s["start_yaw"], None, "start_yaw")
    if not isinstance(s["formats"], str | list):
        raise ValueError(f"formats must be a string such as \"npz,glb\", got "
                         f"{json.dumps(s['formats'])}")
    s["formats"] = check_formats(s["formats"], body)
    return s


def _key(value: Any) -> str:
    return hashlib.sha1(json.dumps(value, sort_keys=True).encode()).hexdigest()[:16]


def read_scenes(scenes: str | os.PathLike[str] | Iterable[dict], defaults: dict | None = None,
                body: str = "anny") -> tuple[list[dict], list[dict]]:
    """The scenes of a JSONL file (or of a list of dicts, line ``i + 1`` each).

    Returns:
        ``(scenes, errors)``: each scene ``{"line", "name", "key", "scene"}`` (``scene`` the
        completed settings, ``key`` their hash), each error ``{"line", "name", "key",
        "error"}`` (the message starts with ``line L:``).
    Raises:
        FileNotFoundError: no scenes file.
    """
    base = {**SCENE_KEYS, **(defaults or {})}
    if isinstance(scenes, str | os.PathLike):
        path = Path(scenes)
        if not path.is_file():
            raise FileNotFoundError(f"no scenes file at {path}; pass a JSONL file, one JSON "
                                    "object a line (docs/cluster.md)")
        rows = [(i + 1, line) for i, line in enumerate(path.read_text("utf-8").splitlines())]
    else:
        rows = [(i + 1, json.dumps(s)) for i, s in enumerate(scenes)]
    good, bad = [], []
    for line, text in rows:
        if not text.strip():
            continue
        name = f"scene_{line:06d}"
        try:
            try:
                data = json.loads(text)
            except json.JSONDecodeError as exc:
                raise ValueError(f"not JSON ({exc.msg} at column {exc.colno})") from None
            scene = _scene(data, base, body)
            good.append({"line": line, "name": name, "key": _key(scene), "scene": scene})
        except ValueError as exc:
            bad.append({"line": line, "name": name, "key": _key(text), "error": f"line {line}: "
                        f"{exc}"})
    return good, bad


# --- the worker --------------------------------------------------------------------------------
_state: dict[str, Any] = {}


def _init_worker(out: str, body: str, smplx_model: str | None, gnet: str | None,
                 mnet: str | None, options: dict, device: str = "cpu") -> None:
    import torch

    from goalgrasp.model_cache import cached_body, cached_models

    torch.set_num_threads(1)  # one core per worker, and the same arithmetic everywhere
    extra = {"model_path": smplx_model} if body == "smplx" else {}
    models = cached_models(body, gnet, mnet, device=device, **extra)
    # The exporters read the body's buffers on the host: they get a CPU twin.
    writer = models[2] if models[2].device.type == "cpu" else cached_body(body, "cpu", **extra)
    _state.update(out=Path(out), models=models, writer=writer, options=options, objects={})


def _run_scene(item: dict) -> dict:
    """Make one scene's folder (staged, then renamed into place); returns its index record."""
    from goalgrasp.objects.catalogue import load_source
    from goalgrasp.pipeline import generate

    wall, cpu = time.perf_counter(), time.process_time()
    out, s = _state["out"], item["scene"]
    record = {"line": item["line"], "name": item["name"], "key": item["key"]}
    stage = Path(tempfile.mkdtemp(prefix=f".{item['name']}.{os.getpid()}.", suffix=".tmp",
                                  dir=out))
    try:
        gnet, mnet, body = _state["models"]
        objects = _state["objects"]
        source = (s["object"], s["object_units"])
        if source not in objects:
            objects[source] = load_source(s["object"], units=s["object_units"])
        position = s["object_position"]
        start = s["start_position"] or [position[0] - 1.0, position[1]]
        heading = None if s["start_yaw"] is None else math.radians(s["start_yaw"])
        motions = generate(objects[source], position, math.radians(s["object_yaw"]),
                           start_position=start, start_heading=heading, samples=s["samples"],
                           seed=s["seed"], body=body, gnet=gnet, mnet=mnet, progress=False,
                           support=s["support"], hand=s["hand"], **_state["options"])
        stages = [m.meta.pop("stage_seconds", {}) for m in motions]
        files = write_motions(stage, motions, s["formats"], _state["writer"])
        with atomic_path(stage / "scene.json") as tmp:
            tmp.write_text(json.dumps({"line": item["line"], "key": item["key"], "scene": s,
                                       "frames": [m.num_frames for m in motions]},
                                      indent=1, sort_keys=True))
        files.append("scene.json")
        size = sum((stage / f).stat().st_size for f in files)
        try:
            os.rename(stage, out / item["name"])
        except OSError:
            if not (out / item["name"] / "scene.json").is_file():
                raise
            shutil.rmtree(stage, ignore_errors=True)  # another attempt finished it first
        record.update(status="ok", files=sorted(files), bytes=size,
                      frames=[m.num_frames for m in motions], stage_seconds=stages[0])
    except (ValueError, FileNotFoundError) as exc:
        shutil.rmtree(stage, ignore_errors=True)
        record.update(status="error", error=f"line {item['line']}: {exc}")
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    record.update(cpu_s=round(time.process_time() - cpu, 3),
                  wall_s=round(time.perf_counter() - wall, 3), pid=os.getpid())
    return record


# --- the driver --------------------------------------------------------------------------------
def _clean_stages(out: Path) -> int:
    """Remove the staging folders killed workers left (run only when no worker writes)."""
    stale = [p for p in out.glob(".scene_*.tmp") if p.is_dir()]
    for p in stale:
        shutil.rmtree(p, ignore_errors=True)
    return len(stale)


def _append(path: Path, record: dict) -> None:
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(json.dumps(record, sort_keys=True, allow_nan=False) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def _reconcile(out: Path, scenes: list[dict], bad: list[dict], retry_failed: bool
               ) -> dict[str, dict]:
    """The index's records still valid for these scenes (the index rewritten if any was
    dropped or recovered): ok lines need their folder, failed ones are dropped with
    ``retry_failed`` or when their line changed; finished folders the index misses (a driver
    killed between a rename and its index line) get their line back."""
    path = out / INDEX_FILE
    records: dict[str, dict] = {}
    raw = path.read_text("utf-8") if path.is_file() else ""
    for text in raw.splitlines():
        try:
            rec = json.loads(text)
            records.setdefault(rec["name"], rec)
        except (json.JSONDecodeError, KeyError, TypeError):
            continue  # a line cut by a killed driver
    wanted = {s["name"]: s for s in scenes} | {b["name"]: b for b in bad}
    keep: dict[str, dict] = {}
    for name, rec in records.items():
        item = wanted.get(name)
        if item is None or (rec.get("status") == "error" and (retry_failed
                                                             or rec.get("key") != item["key"])):
            continue
        if rec.get("status") == "ok" and not (out / name / "scene.json").is_file():
            continue  # its folder was removed: make it again
        keep[name] = rec
    for s in scenes:
        folder = out / s["name"]
        made = folder / "scene.json"
        if made.is_file():
            key = json.loads(made.read_text("utf-8")).get("key")
            if key != s["key"]:
                raise ValueError(f"line {s['line']} of the scenes file differs from the one "
                                 f"{folder} was made from; restore the line, or remove that "
                                 "folder, or use another --out")
            if s["name"] not in keep:
                files = sorted(p.name for p in folder.iterdir())
                keep[s["name"]] = {"line": s["line"], "name": s["name"], "key": s["key"],
                                   "status": "ok", "files": files, "recovered": True,
                                   "bytes": sum((folder / f).stat().st_size for f in files)}
    lines = [json.dumps(keep[n], sort_keys=True) + "\n"
             for n in sorted(keep, key=lambda n: keep[n]["line"])]
    cut = bool(raw) and not raw.endswith("\n")
    if cut or sorted(lines) != sorted(f"{t}\n" for t in raw.splitlines()):
        with atomic_path(path) as tmp:  # lines dropped, recovered, cut or duplicated
            tmp.write_text("".join(lines), encoding="utf-8")
    return keep


def generate_batch(
    scenes: str | os.PathLike[str] | Iterable[dict],
    out: str | os.PathLike[str],
    *,
    defaults: dict[str, Any] | None = None,
    body: str = "anny",
    smplx_model: str | os.PathLike[str] | None = None,
    gnet: str | os.PathLike[str] | None = None,
    mnet: str | os.PathLike[str] | None = None,
    workers: int = 1,
    ray: str | None = None,
    retry_failed: bool = False,
    progress: bool = True,
    options: dict[str, Any] | None = None,
    device: str = "cpu",
) -> dict[str, Any]:
    """Generate (or resume) the motions of every scene into ``out`` (module doc).

    Args:
        scenes: a JSONL scenes file, or a list of scene dicts (line ``i + 1`` each).
        defaults: values for keys a line leaves out (the command line's flags).
        body, smplx_model, gnet, mnet: as ``goalgrasp generate``'s flags.
        workers: local processes (1: this process); ray: a Ray cluster instead
            (:func:`goalgrasp.parallel.run_tasks`).
        retry_failed: run again the scenes the index lists as failed.
        options: more keyword arguments of :func:`goalgrasp.pipeline.generate` (stage
            settings such as ``refine`` or ``rollout_config``), the same for every scene.
        device: where each worker generates: ``"cpu"``, ``"cuda"`` or ``"auto"``
            (:func:`goalgrasp._device.resolve_device`).
    Returns:
        ``{"scenes", "ok", "failed" (line numbers), "skipped", "new", "seconds", "index"}``.
    Raises:
        ValueError: bad backend or a scenes file that changed under finished folders;
        FileNotFoundError: no scenes file; OSError: an unwritable ``out``.
    """
    from tqdm import tqdm

    from goalgrasp._device import resolve_device

    check_backend(workers, ray)
    resolve_device(device)  # no GPU for "cuda": the one-line error before any file
    good, bad = read_scenes(scenes, defaults, body)
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OSError(f"cannot write to output folder {out}: {exc.strerror}; choose another "
                      "--out") from None
    _clean_stages(out)
    index = out / INDEX_FILE
    done = _reconcile(out, good, bad, retry_failed)
    for b in bad:
        if b["name"] not in done:
            logger.warning("%s", b["error"])
            done[b["name"]] = {**b, "status": "error"}
            _append(index, done[b["name"]])
    todo = [s for s in good if s["name"] not in done]
    started = time.perf_counter()
    bar = tqdm(total=len(good) + len(bad), initial=len(good) + len(bad) - len(todo),
               desc="scenes", unit="scene", disable=not progress)
    args = (str(out), body, None if smplx_model is None else str(smplx_model),
            None if gnet is None else str(gnet), None if mnet is None else str(mnet),
            dict(options or {}), str(device))
    import torch

    threads = torch.get_num_threads()
    try:
        for record in run_tasks(_run_scene, todo, setup=_init_worker, setup_args=args,
                                workers=workers, ray=ray):
            if record["name"] in done:
                continue  # a rerun task: its line is written already
            if record["status"] == "error":
                logger.warning("%s", record["error"])
            done[record["name"]] = record
            _append(index, record)
            bar.update()
    finally:
        bar.close()
        torch.set_num_threads(threads)  # workers == 1 ran here with one thread
        _clean_stages(out)
    records = [done[n] for n in sorted(done, key=lambda n: done[n]["line"])]
    return {"scenes": len(records), "ok": sum(r["status"] == "ok" for r in records),
            "failed": [r["line"] for r in records if r["status"] != "ok"],
            "skipped": len(good) + len(bad) - len(todo), "new": len(todo),
            "seconds": time.perf_counter() - started, "index": str(index)}


def run_batch_command(args: Any) -> int:
    """``goalgrasp generate --batch``: run :func:`generate_batch` from the parsed flags, print
    one summary line; exit code 1 if a scene failed."""
    from goalgrasp.pipeline import gnet_solver_options

    report = generate_batch(args.batch, args.out, defaults={k: getattr(args, k)
                                                            for k in SCENE_KEYS},
                            body=args.body, smplx_model=args.smplx_model, gnet=args.gnet,
                            mnet=args.mnet, workers=args.workers, ray=args.ray,
                            retry_failed=args.retry_failed, progress=not args.quiet,
                            device=args.device, options=gnet_solver_options(args.gnet_solver))
    failed = report["failed"]
    sys.stdout.write(f"{report['ok']} of {report['scenes']} scenes written to {args.out} "
                     f"({report['new']} this run"
                     + (f"; failed: line {', '.join(map(str, failed))}" if failed else "")
                     + f"); index in {report['index']}\n")
    return 1 if failed else 0
