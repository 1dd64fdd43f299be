"""``goalgrasp evaluate``: generate motions for scripted scenarios, measure them and reference
data with the same code, and write the results table (docs/evaluate.md).

    goalgrasp evaluate --objects builtin --out eval/ --samples 2
    goalgrasp evaluate --objects ../shared/data/objects/gso --max-objects 20 --out eval/ \\
        --reference corpus/motions/motions/validation --cmu ../shared/data/mocap/cmu \\
        --cmu ../shared/data/mocap/cmu_bvh
    goalgrasp evaluate --reference corpus/motions/motions/validation --out eval_ref/

Work is split into jobs: one per scenario (all its samples in one batched ``generate``), one
per reference sequence, one per mocap clip. Each finished job's rows are appended to
``OUT/rows.jsonl`` (one JSON line per job, flushed), so a rerun with the same configuration
skips the jobs already done; a rerun with another seed, sample count, scenario settings or
weights refuses the folder unless ``restart`` is set. Then ``results.json``, ``results.md``,
the SVG plots and ``grasps.png`` are (re)written from all rows.

Conventions: world frame, meters, +z up; the CLI's angles are degrees, as everywhere.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from goalgrasp._device import add_device_argument, resolve_device
from goalgrasp.evaluate.references import measure_reference, reference_jobs
from goalgrasp.evaluate.report import (
    GENERATED,
    build_summaries,
    is_clip_source,
    results_markdown,
    write_grasp_grid,
    write_json,
    write_plots,
    write_text,
)
from goalgrasp.evaluate.scenarios import (
    EvalObject,
    Scenario,
    ScenarioConfig,
    Split,
    Units,
    list_objects,
    make_scenarios,
)
from goalgrasp.parallel import check_backend, run_tasks

__all__ = ["EvaluateConfig", "add_evaluate_parser", "run_evaluate", "run_evaluation"]

logger = logging.getLogger(__name__)

#: Version of ``results.json`` and ``rows.jsonl``.
SCHEMA_VERSION = 1
ROWS_FILE = "rows.jsonl"


@dataclass
class EvaluateConfig:
    """One evaluation (every field has a CLI flag of the same name)."""

    out: Path
    """Output folder (created; holds the resumable ``rows.jsonl``)."""
    objects: str | None = None
    """``builtin``, built-in names (comma-separated), a mesh folder, a GSO folder or a grasp
    corpus (``goalgrasp.evaluate.scenarios``); None: reference data only."""
    samples: int = 1
    """Motions per scenario (different GNet goal grasps, one batched ``generate``)."""
    seed: int = 0
    """Seed of the scenarios and of their GNet draws."""
    max_objects: int | None = None
    """Evaluate the first this-many readable objects (None: all)."""
    distances: tuple[float, ...] = (0.5, 1.5, 3.0)
    """Start-distance band edges, meters: (0.5, 1.5, 3) gives 0.5-1.5 and 1.5-3 m."""
    heights: tuple[float, ...] = (0.6, 0.8, 1.0)
    """Table heights the object stands on, meters (not used for grasp-corpus objects)."""
    split: Split = "auto"
    """Which objects of a GSO/built-in pool: auto (GSO: validation), validation, train, all."""
    object_units: Units = "auto"
    """Length unit of the files of a mesh folder: auto (meters, refusing cm/mm-sized), m, cm,
    mm."""
    references: tuple[str, ...] = ()
    """Reference sequence folders, ``DIR`` or ``LABEL=DIR`` (the label names the table row)."""
    max_reference: int | None = None
    """Measure the first this-many sequences of each reference folder (None: all)."""
    cmu: str | tuple[str, ...] | None = None
    """Folder(s) of CMU clips for the mocap reference rows: ``shared/data/mocap/cmu`` (the
    ASF/AMC walks) and/or ``shared/data/mocap/cmu_bvh`` (the BVH walks, by subject group)."""
    gnet: str | None = None
    """GNet checkpoint (None: the shipped weights)."""
    mnet: str | None = None
    """MNet checkpoint (None: the shipped weights)."""
    refine: bool = True
    """Run the GNet and MNet refinements."""
    gnet_solver: str = "lm"
    """The GNet refinement's solver, ``GNetRefineConfig.solver``: adam or lm."""
    support: str = "table"
    """What the objects rest on, as ``generate --support`` takes it (default: a corpus-sized
    table under each object, its top the object's bottom)."""
    hand: str = "right"
    """The grasping hand, as ``generate --hand``: right, left or auto (``docs/hands.md``)."""
    gso_dir: str | None = None
    """GSO folder for the ``gso:`` objects of a grasp corpus or of reference sequences."""
    smplx_model: str | None = None
    """SMPL-X model file or folder, for SMPL-X (GRAB) reference sequences."""
    grid_max: int = 48
    """Most final grasps tiled into ``grasps.png`` (the first in row order); 0: no pictures."""
    save_motions: bool = False
    """Also write each generated motion as ``motions/<scenario>_<sample>.npz``."""
    restart: bool = False
    """Discard the rows of an earlier run in ``out`` instead of resuming."""
    progress: bool = True
    """Show progress bars (tqdm, on stderr)."""
    wide_every: int = field(default=3)
    """Every this-many-th scenario of an object starts with a wide (10-30 deg) heading."""
    workers: int = 1
    """Local processes running the scenarios (1: this process; each worker one torch thread)."""
    ray: str | None = None
    """A Ray cluster running the scenarios instead (``auto``, ``local`` or an address;
    :func:`goalgrasp.parallel.run_tasks`); ``out`` must be on a file system its nodes share."""
    device: str = "cpu"
    """Where generation runs: ``cpu``, ``cuda`` or ``auto`` (the metrics run on the CPU)."""

    def scenario_config(self) -> ScenarioConfig:
        return ScenarioConfig.from_edges(self.distances, heights=tuple(self.heights),
                                         wide_every=self.wide_every)


# --- helpers ------------------------------------------------------------------------------------
def _check_out(out: Path) -> None:
    """Create ``out`` and check it is writable (one-line OSError otherwise)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise OSError(f"cannot write to output folder {out}: {exc.strerror or exc}; choose "
                      "another --out") from None


def _sha1(path: Path) -> str:
    h = hashlib.sha1()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:16]


def _fingerprint(cfg: EvaluateConfig) -> str:
    """What the generated rows depend on: seed, samples, scenario settings, weights' content."""
    from goalgrasp.goal_grasp import DEFAULT_WEIGHTS
    from goalgrasp.rollout import DEFAULT_MNET_WEIGHTS

    weights = []
    for given, default in ((cfg.gnet, DEFAULT_WEIGHTS), (cfg.mnet, DEFAULT_MNET_WEIGHTS)):
        path = Path(given) if given else default
        weights.append(_sha1(path) if path.is_file() else str(path))
    key = {"seed": cfg.seed, "samples": cfg.samples, "scenarios": asdict(cfg.scenario_config()),
           "refine": cfg.refine, "weights": weights, "schema": SCHEMA_VERSION,
           "support": cfg.support}
    if cfg.hand != "right":  # right-hand runs keep the fingerprints they had
        key["hand"] = cfg.hand
    if cfg.gnet_solver != "adam":  # likewise Adam runs (the default before LM)
        key["gnet_solver"] = cfg.gnet_solver
    if resolve_device(cfg.device).type != "cpu":  # GPU arithmetic: other rows; CPU runs as before
        key["device"] = resolve_device(cfg.device).type
    return hashlib.sha1(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def _load_rows(path: Path) -> dict[str, dict[str, Any]]:
    """Jobs finished by an earlier run: job id -> record. A partial last line (a run killed
    while writing) is cut off so appending goes on cleanly."""
    if not path.is_file():
        return {}
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        data = data[:data.rfind(b"\n") + 1]
        with open(path, "r+b") as fh:
            fh.truncate(len(data))
    done = {}
    for line in data.decode("utf-8").splitlines():
        try:
            record = json.loads(line)
            done[record["job"]] = record
        except (json.JSONDecodeError, KeyError, TypeError):
            continue
    return done


def _append(path: Path, record: dict[str, Any]) -> None:
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(json.dumps(record, allow_nan=False) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


# --- jobs ---------------------------------------------------------------------------------------
class _Generator:
    """Runs one scenario: generate, measure, picture (models loaded once)."""

    def __init__(self, cfg: EvaluateConfig, objects: dict[str, EvalObject]) -> None:
        from goalgrasp.goal_grasp import GoalGraspModel
        from goalgrasp.refine.gnet_refine import GNetRefineConfig
        from goalgrasp.rollout import MotionModel

        self.cfg, self.objects = cfg, objects
        dev = resolve_device(cfg.device)
        self.gnet = GoalGraspModel.load(cfg.gnet, device=dev)
        self.gnet.refine_config = GNetRefineConfig(solver=cfg.gnet_solver)
        self.mnet = MotionModel.load(cfg.mnet, body=self.gnet.body, device=dev)
        # The metrics and pictures read the motions' arrays with a CPU body.
        self.body = self.gnet.body if dev.type == "cpu" else GoalGraspModel.load(cfg.gnet).body

    def __call__(self, sc: Scenario) -> list[dict[str, Any]]:
        from goalgrasp.evaluate.report import grasp_thumbnail
        from goalgrasp.evaluate.rows import motion_row
        from goalgrasp.export import save_png
        from goalgrasp.motion import save_motion
        from goalgrasp.pipeline import generate

        cfg, out = self.cfg, self.cfg.out
        clock = time.perf_counter()
        motions = generate(self.objects[sc.object_key].mesh, sc.object_position, sc.object_yaw,
                           shape=sc.shape, start_position=sc.start_position,
                           start_heading=sc.start_heading, samples=cfg.samples, seed=sc.seed,
                           body=self.gnet.body, gnet=self.gnet, mnet=self.mnet,
                           refine=cfg.refine,
                           progress=False, support=cfg.support, hand=cfg.hand)
        per_motion = (time.perf_counter() - clock) / len(motions)
        rows = []
        for m in motions:
            clock = time.perf_counter()
            row = motion_row(m, self.body)
            row["metrics_s"] = time.perf_counter() - clock
            row.update(sc.row())
            i = int(m.meta["sample"])
            row.update(hand=m.hand, hand_reason=m.meta["hand_choice"]["reason"])
            row.update(source=GENERATED, sample=i, stop_reason=m.meta.get("stop_reason"),
                       mnet_steps=m.meta.get("mnet_steps"), seconds_per_motion=per_motion)
            row.update({k: v / cfg.samples for k, v in m.meta["stage_seconds"].items()})
            stem = f"{_safe(sc.id)}_{i:02d}"
            if cfg.grid_max > 0:
                (out / "grasps").mkdir(exist_ok=True)
                save_png(out / "grasps" / f"{stem}.png", grasp_thumbnail(m, holds=row["holds"]))
                row["thumbnail"] = f"grasps/{stem}.png"
            if cfg.save_motions:
                (out / "motions").mkdir(exist_ok=True)
                save_motion(out / "motions" / f"{stem}.npz", m)
                row["motion_file"] = f"motions/{stem}.npz"
            rows.append(row)
        return rows


_worker: dict[str, _Generator] = {}


def _init_generator(cfg: EvaluateConfig, objects: dict[str, EvalObject], one_thread: bool
                    ) -> None:
    """A worker's setup (:func:`goalgrasp.parallel.run_tasks`): the models, loaded once."""
    if one_thread:
        import torch

        torch.set_num_threads(1)  # one core per worker; threads would only contend
    _worker["generator"] = _Generator(cfg, objects)


def _run_scenario(item: tuple[Scenario, str]) -> dict[str, Any]:
    """One scenario's ``rows.jsonl`` record (its rows, or the error of an impossible one)."""
    sc, fingerprint = item
    record: dict[str, Any] = {"job": f"gen:{sc.id}", "fingerprint": fingerprint}
    try:
        record["rows"] = _worker["generator"](sc)
    except ValueError as exc:  # an impossible scenario (out of reach...): keep going
        logger.warning("scenario %s failed: %s", sc.id, exc)
        record.update(rows=[], error=str(exc))
    return record


# --- the evaluation -----------------------------------------------------------------------------
def run_evaluation(cfg: EvaluateConfig) -> dict[str, Any]:
    """Run (or resume) an evaluation and write its outputs into ``cfg.out``.

    Returns:
        the ``results.json`` content: ``config``, ``counts``, ``objects``,
        ``skipped_objects``, ``failures``, ``summaries``
        (:func:`goalgrasp.evaluate.report.build_summaries`), ``rows`` (per motion), ``grid``
        and ``files``.
    Raises:
        ValueError: bad settings, no objects or sequences found, or ``out`` holding another
            configuration's rows (one line each).
        FileNotFoundError / OSError: missing folders or weights; an unwritable ``out``.
    """
    if cfg.objects is None and not cfg.references and not cfg.cmu:
        raise ValueError("nothing to evaluate: pass --objects, or --reference / --cmu for "
                         "reference data only")
    if isinstance(cfg.samples, bool) or cfg.samples < 1:
        raise ValueError(f"--samples must be at least 1, got {cfg.samples}")
    if cfg.gnet_solver not in ("adam", "lm"):
        raise ValueError(f"--gnet-solver must be adam or lm, got {cfg.gnet_solver!r}")
    check_backend(cfg.workers, cfg.ray)
    resolve_device(cfg.device)  # no GPU for "cuda": the one-line error before any file
    if cfg.max_reference is not None and cfg.max_reference < 1:
        raise ValueError(f"--max-reference must be at least 1, got {cfg.max_reference}")
    started = time.perf_counter()
    scenario_cfg = cfg.scenario_config()
    out = Path(cfg.out)
    objects, skipped, scenarios = [], [], []
    if cfg.objects is not None:
        objects, skipped = list_objects(cfg.objects, cfg.max_objects, cfg.split, cfg.gso_dir,
                                        cfg.object_units)
        scenarios = make_scenarios(objects, cfg.seed, scenario_cfg)
    ref_jobs = reference_jobs(cfg.references, cfg.cmu, cfg.max_reference)
    _check_out(out)
    rows_path = out / ROWS_FILE
    if cfg.restart and rows_path.exists():
        rows_path.unlink()
    done = _load_rows(rows_path)
    fingerprint = _fingerprint(cfg) if scenarios else ""
    stale = [j for j, r in done.items() if j.startswith("gen:") and r.get("fingerprint")
             != fingerprint]
    if scenarios and stale:
        raise ValueError(f"{rows_path} holds rows of another configuration (seed, samples, "
                         "scenario settings or weights differ); pass another --out, or "
                         "--restart to discard them")

    todo = [s for s in scenarios if f"gen:{s.id}" not in done]
    if todo:
        bar = tqdm(total=len(todo), desc="evaluate scenarios", unit="scenario",
                   disable=not cfg.progress)
        setup = (cfg, {o.key: o for o in objects}, cfg.workers > 1 or cfg.ray is not None)
        for record in run_tasks(_run_scenario, [(sc, fingerprint) for sc in todo],
                                setup=_init_generator, setup_args=setup, workers=cfg.workers,
                                ray=cfg.ray):
            _append(rows_path, record)  # in completion order; the table is in scenario order
            done[record["job"]] = record
            bar.update()
        bar.close()
    ref_todo = [j for j in ref_jobs if j[0] not in done]
    if ref_todo:
        from goalgrasp.data.reference import SequenceBodies

        bodies = SequenceBodies(cfg.smplx_model)
        for job, label, path in tqdm(ref_todo, desc="evaluate references", unit="file",
                                     disable=not cfg.progress):
            record = {"job": job, "fingerprint": ""}
            try:
                record["rows"] = measure_reference(label, path, bodies, cfg.gso_dir)
                _append(rows_path, record)
            except (ValueError, FileNotFoundError) as exc:
                # Not kept in rows.jsonl: a missing object folder or model file is fixed by
                # the next run's flags, which then measures the file.
                logger.warning("reference %s failed: %s", path, exc)
                record.update(rows=[], error=str(exc))
            done[job] = record

    jobs = [f"gen:{s.id}" for s in scenarios] + [j[0] for j in ref_jobs]
    rows = [r for j in jobs for r in done[j]["rows"]]
    failures = [{"job": j, "error": done[j]["error"]} for j in jobs if done[j].get("error")]
    results: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "config": {**{k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(cfg).items()
                      if k not in ("progress", "restart", "workers", "ray")},
                   "bands": [list(b) for b in scenario_cfg.bands], "fingerprint": fingerprint},
        "counts": {"objects": len(objects), "scenarios": len(scenarios), "rows": len(rows),
                   "failed_scenarios": sum(f["job"].startswith("gen:") for f in failures)},
        "objects": [{"key": o.key, "name": o.name} for o in objects],
        "skipped_objects": skipped,
        "failures": failures,
        "summaries": build_summaries(rows, scenario_cfg.bands),
        "rows": rows,
        "grid": None,
        "files": [],
    }
    files = write_plots(out, rows, scenario_cfg.bands)
    thumbs = [out / r["thumbnail"] for r in rows if r.get("thumbnail")]
    if thumbs and cfg.grid_max > 0:
        shown = write_grasp_grid(out / "grasps.png", thumbs[:cfg.grid_max])
        results["grid"] = {"shown": shown, "motions": len(thumbs)}
        files.append("grasps.png")
    results["files"] = ["results.json", "results.md", *files, ROWS_FILE]
    results["elapsed_s"] = time.perf_counter() - started
    write_json(out / "results.json", results)
    write_text(out / "results.md", results_markdown(results))
    return results


# --- CLI ----------------------------------------------------------------------------------------
def add_evaluate_parser(subparsers: Any, help: str | None = None) -> argparse.ArgumentParser:
    """Add the ``evaluate`` sub-command to ``subparsers`` (``goalgrasp.cli``'s, which gives
    its one-line ``help``); returns it."""
    p = subparsers.add_parser("evaluate", help=help)
    p.add_argument("--objects", default=None,
                   help="'builtin', built-in names (mug,bowl), a folder of meshes, a GSO folder "
                   "(index.json) or a grasp corpus (CORPUS/grasps); omit for reference only")
    p.add_argument("--out", type=Path, required=True, help="output folder (resumes if present)")
    p.add_argument("--samples", type=int, default=1, help="motions per scenario")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-objects", type=int, default=None, help="first K readable objects")
    p.add_argument("--distances", type=float, nargs="+", default=[0.5, 1.5, 3.0], metavar="M",
                   help="start-distance band edges, m (default: 0.5 1.5 3)")
    p.add_argument("--heights", type=float, nargs="+", default=[0.6, 0.8, 1.0], metavar="M",
                   help="table heights the object stands on, m (default: 0.6 0.8 1.0)")
    p.add_argument("--split", choices=["auto", "validation", "train", "all"], default="auto",
                   help="objects of a GSO / built-in pool (auto: GSO validation, else all)")
    p.add_argument("--object-units", default="auto", choices=["auto", "m", "cm", "mm"],
                   help="units of the mesh files (auto: metres, or an error naming mm/cm)")
    p.add_argument("--reference", action="append", default=[], metavar="[LABEL=]DIR",
                   help="a folder of reference sequences (repeatable), e.g. the corpus's "
                   "motions/validation or GRAB converted with `goalgrasp data grab`")
    p.add_argument("--max-reference", type=int, default=None,
                   help="first N sequences of each reference folder")
    p.add_argument("--cmu", action="append", default=None, metavar="DIR",
                   help="folder of CMU clips, repeatable: shared/data/mocap/cmu (ASF/AMC walks) "
                   "or shared/data/mocap/cmu_bvh (BVH walks, corpus and held-out subjects)")
    p.add_argument("--gnet", default=None, help="a GNet checkpoint (default: shipped)")
    p.add_argument("--mnet", default=None, help="an MNet checkpoint (default: shipped)")
    p.add_argument("--no-refine", action="store_true", help="skip the GNet/MNet refinements")
    p.add_argument("--gnet-solver", default="lm", choices=["adam", "lm"],
                   help="the GNet refinement's solver (default lm: Levenberg-Marquardt; adam: "
                   "the paper's; docs/gnet.md)")
    p.add_argument("--support", default="table", metavar="SUPPORT",
                   help="what the objects rest on: table (default), none, box:W,D,H or a mesh "
                   "file, as in generate")
    p.add_argument("--hand", default="right", choices=["right", "left", "auto"],
                   help="the grasping hand, as in generate (auto: chosen per scenario)")
    p.add_argument("--gso-dir", default=None, help="GSO folder for gso: objects")
    p.add_argument("--smplx-model", default=None, help="SMPL-X model, for GRAB references")
    p.add_argument("--grid-max", type=int, default=48,
                   help="final grasps shown in grasps.png (0: no pictures)")
    p.add_argument("--save-motions", action="store_true", help="also write motions/*.npz")
    p.add_argument("--restart", action="store_true",
                   help="discard an earlier run's rows in --out instead of resuming")
    p.add_argument("--workers", type=int, default=1,
                   help="local processes running the scenarios (default: 1, this process)")
    p.add_argument("--ray", default=None, metavar="auto|local|ADDRESS",
                   help="run the scenarios on a Ray cluster instead (docs/cluster.md)")
    p.add_argument("--threads", type=int, default=None,
                   help="torch CPU threads (default: torch's; 1 is fastest on a busy machine)")
    add_device_argument(p)
    p.add_argument("--quiet", action="store_true", help="print errors only")
    p.add_argument("--verbose", action="store_true", help="print progress details")
    return p


def run_evaluate(args: argparse.Namespace) -> int:
    """The ``evaluate`` command: :func:`run_evaluation` from parsed arguments, then one summary
    line on stdout. Errors propagate (``goalgrasp.cli.main`` prints them on one line)."""
    if args.threads is not None:
        if args.threads < 1:
            raise ValueError(f"--threads must be at least 1, got {args.threads}")
        import torch

        # Set here, not in the library: on shared cores extra threads mostly contend.
        torch.set_num_threads(args.threads)
    cfg = EvaluateConfig(
        out=args.out, objects=args.objects, samples=args.samples, seed=args.seed,
        max_objects=args.max_objects, distances=tuple(args.distances),
        heights=tuple(args.heights), split=args.split, object_units=args.object_units,
        references=tuple(args.reference),
        max_reference=args.max_reference,
        cmu=tuple(args.cmu) if isinstance(args.cmu, list) else args.cmu, gnet=args.gnet,
        mnet=args.mnet,
        refine=not args.no_refine, gnet_solver=args.gnet_solver, support=args.support,
        hand=args.hand,
        gso_dir=args.gso_dir, smplx_model=args.smplx_model,
        grid_max=args.grid_max, save_motions=args.save_motions, restart=args.restart,
        progress=not args.quiet, workers=args.workers, ray=args.ray, device=args.device)
    res = run_evaluation(cfg)
    gen = res["summaries"]["generated"]
    parts = []
    if gen is not None:
        holds = gen["all"]["holds_pct"]
        parts.append(f"{gen['all']['motions']} generated motions"
                     + (f" ({holds:.0f} % hold)" if holds is not None else ""))
    parts += [f"{s['all']['motions']} {label} {'clips' if is_clip_source(label) else 'sequences'}"
              for label, s in res["summaries"]["references"].items()]
    sys.stdout.write(f"evaluated {', '.join(parts) or 'nothing'}; table in "
                     f"{Path(args.out) / 'results.md'}\n")
    return 0
