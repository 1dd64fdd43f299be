"""The evaluation's outputs: ``results.json``, ``results.md``, SVG plots and the grasp grid.

- :func:`build_summaries`: the summaries (``goalgrasp.evaluate.summary``) of the generated
  motions per start-distance band, table height and heading kind, and of each reference source
  (sequences per band of their own start distance; mocap clips over all);
- :func:`results_markdown`: the results tables (one per band, then all distances, the gait
  table and the naturalness tables (per band, with the CMU rows and the targets) measured by
  the same code on every source);
- :func:`write_plots`: success rate and foot sliding against the start distance, hand
  penetration and head-error histograms (SVG, drawn with matplotlib);
- :func:`grasp_thumbnail` / :func:`write_grasp_grid`: one small render of each final grasp
  (whole body and a hand close-up, framed green when the grasp holds, red when not), tiled.

Units as in the row keys: percent, cm, mm, degrees, m/s, seconds.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from goalgrasp._atomic import atomic_path
from goalgrasp.evaluate.naturalness_table import naturalness_table, targets_note
from goalgrasp.evaluate.naturalness_table import number_cell as _num
from goalgrasp.evaluate.naturalness_table import pair_cell as _pair
from goalgrasp.evaluate.summary import band_of, group_rows, summarise, values
from goalgrasp.evaluate.svg import Series, chart_svg, histogram_svg

__all__ = [
    "CMU_LABEL",
    "GENERATED",
    "is_clip_source",
    "PAPER",
    "build_summaries",
    "grasp_thumbnail",
    "results_markdown",
    "write_grasp_grid",
    "write_json",
    "write_plots",
    "write_text",
]

#: Figures the GOAL paper reports (Taheri et al., CVPR 2022), for context in the report.
PAPER = {"goal_foot_sliding_pct": 13.7, "grab_foot_sliding_pct": 6.7}
GENERATED = "generated"
#: The source label of the ASF/AMC mocap clip rows (no mesh: foot sliding on the foot joints).
CMU_LABEL = "CMU mocap"


def is_clip_source(label: str) -> bool:
    """True for the mocap clip sources: :data:`CMU_LABEL` and the BVH subject groups
    (``goalgrasp.data.mocap.CORPUS_GROUP``, ``HELD_OUT_GROUP``)."""
    from goalgrasp.data.mocap import CORPUS_GROUP, HELD_OUT_GROUP

    return label in (CMU_LABEL, CORPUS_GROUP, HELD_OUT_GROUP)


# --- files --------------------------------------------------------------------------------------
def write_text(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (temporary file, then ``os.replace``)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return path


def write_json(path: Path, data: Any) -> Path:
    """Strict JSON (NaN refused: rows hold None instead), indented, atomically."""
    return write_text(path, json.dumps(data, indent=1, allow_nan=False) + "\n")


# --- summaries ----------------------------------------------------------------------------------
def build_summaries(rows: list[dict[str, Any]], bands: tuple[tuple[float, float], ...]
                    ) -> dict[str, Any]:
    """Summaries of ``rows`` by source.

    Args:
        rows: per-motion rows; ``source`` is ``"generated"`` or a reference label, generated
            rows carry ``band`` (their scenario's), others are banded by ``start_distance_m``.
        bands: the start-distance bands, meters.
    Returns:
        ``{"generated": {"all", "by_band", "by_height", "by_heading"}, "references": {label:
        {"all", "by_band"}}}`` (``by_*`` map a label to a :func:`summarise` dict).
    """
    from goalgrasp.evaluate.scenarios import band_label

    labels = [band_label(b) for b in bands]
    out: dict[str, Any] = {"generated": None, "references": {}}
    for source, part in group_rows(rows, "source").items():
        by_band = {}
        for label in labels:
            if source == GENERATED:
                sel = [r for r in part if r.get("band") == label]
            else:
                sel = [r for r in part if band_of(r.get("start_distance_m"), bands) == label]
            by_band[label] = summarise(sel)
        entry = {"all": summarise(part), "by_band": by_band}
        if source == GENERATED:
            # To 0.1 m: corpus objects keep their corpus table's height, any value.
            heights = group_rows([{**r, "h": None if r.get("table_height_m") is None else
                                   round(float(r["table_height_m"]), 1)} for r in part], "h")
            entry["by_height"] = {f"{float(k):g} m": summarise(v) for k, v in
                                  sorted(heights.items(), key=lambda kv: float(kv[0]))}
            entry["by_heading"] = {k: summarise(v) for k, v in
                                   group_rows(part, "heading_kind").items()}
            out["generated"] = entry
        else:
            out["references"][source] = entry
    return out


# --- Markdown -----------------------------------------------------------------------------------
_HEADER = ("| data | motions | grasp holds (fingers touch) | reached by MNet | "
           "foot sliding, median / mean | ground min, median (worst) | hand penetration, median | "
           "support within 1 cm | head error, median | steps, median | "
           "max vertex speed, median (max) | time / motion |")


def _line(label: str, s: dict[str, Any]) -> str:
    cells = [
        label, str(s["motions"]),
        _num(s["holds_pct"], "{:.0f}", " %") if s.get("fingers_touch_pct") is None
        else _pair(s["holds_pct"], s["fingers_touch_pct"], "{:.0f}", " %"),
        _num(s["reached_pct"], "{:.0f}", " %"),
        "-" if s["foot_sliding_median_pct"] is None else
        f"{_num(s['foot_sliding_median_pct'])} / {_num(s['foot_sliding_mean_pct'])} %",
        _pair(s["ground_min_median_cm"], s["ground_min_worst_cm"], "{:.1f}", " cm"),
        _num(s["penetration_median_mm"], "{:.1f}", " mm"),
        _num(s.get("support_ok_pct"), "{:.0f}", " %"),
        _num(s["head_error_median_deg"], "{:.1f}", " deg"),
        _num(s["steps_median"], "{:.0f}"),
        _pair(s["max_vertex_speed_median_m_s"], s["max_vertex_speed_max_m_s"], "{:.1f}",
              " m/s"),
        _num(s["seconds_per_motion_mean"], "{:.1f}", " s"),
    ]
    return "| " + " | ".join(cells) + " |"


def _table(lines: list[tuple[str, dict[str, Any]]]) -> list[str]:
    return [_HEADER, "|" + " --- |" * 12] + [_line(label, s) for label, s in lines
                                              if s["motions"]]


_GAIT_HEADER = ("| data | motions | walking speed | step length | cadence | steps, median | "
                "foot sliding, foot points | foot sliding, whole mesh |")


def _gait_line(label: str, s: dict[str, Any]) -> str:
    cells = [label, str(s["motions"]), _num(s["walk_speed_median_m_s"], "{:.2f}", " m/s"),
             _num(s["step_length_median_m"], "{:.2f}", " m"),
             _num(s["cadence_median_steps_min"], "{:.0f}", " /min"),
             _num(s["steps_median"], "{:.0f}"),
             _num(s["foot_sliding_joints_median_pct"], "{:.1f}", " %"),
             _num(s["foot_sliding_median_pct"] if not is_clip_source(label) else None, "{:.1f}",
                  " %")]
    return "| " + " | ".join(cells) + " |"


def results_markdown(results: dict[str, Any]) -> str:
    """The Markdown report of a ``results.json`` dict (:func:`goalgrasp.evaluate.run`)."""
    cfg, summ = results["config"], results["summaries"]
    gen, refs = summ.get("generated"), summ.get("references", {})
    lines = ["# goalgrasp evaluation", ""]
    if gen is not None:
        lines += [f"- generated: {gen['all']['motions']} motions from "
                  f"{results['counts']['scenarios']} scenarios on "
                  f"{results['counts']['objects']} objects ({cfg['objects']}), "
                  f"{cfg['samples']} sample(s) each, seed {cfg['seed']}, refinement "
                  f"{'on' if cfg['refine'] else 'off'} (GNet solver "
                  f"{cfg.get('gnet_solver', 'adam')}); GNet {cfg['gnet'] or 'shipped'}, MNet "
                  f"{cfg['mnet'] or 'shipped'}"]
        if results["counts"].get("failed_scenarios"):
            lines.append(f"- failed scenarios: {results['counts']['failed_scenarios']} "
                         "(see `failures` in results.json)")
        if results.get("skipped_objects"):
            lines.append(f"- skipped objects (unreadable): {len(results['skipped_objects'])}")
    for label, ref in refs.items():
        lines.append(f"- reference `{label}`: {ref['all']['motions']} "
                     f"{'clips' if is_clip_source(label) else 'sequences'}")
    lines += [f"- paper (GOAL, CVPR 2022): foot sliding {PAPER['goal_foot_sliding_pct']} % for "
              f"GOAL, {PAPER['grab_foot_sliding_pct']} % for GRAB's ground truth; the rows "
              "here use the same definition (DESIGN §9) on every source.", ""]
    sequence_refs = {k: v for k, v in refs.items() if not is_clip_source(k)}
    clip_refs = [(k, v["all"]) for k, v in refs.items() if is_clip_source(k)]
    for band in cfg["bands"]:
        label = f"{band[0]:g}-{band[1]:g} m"
        rows = []
        if gen is not None:
            rows.append(("GOAL (generated)", gen["by_band"][label]))
        rows += [(k, v["by_band"][label]) for k, v in sequence_refs.items()]
        lines += [f"## Start distance {label}", ""] + _table(rows) + [""]
        lines += [f"### Naturalness, start distance {label}", ""]
        lines += naturalness_table(rows + clip_refs) + [""]
    rows = ([("GOAL (generated)", gen["all"])] if gen is not None else [])
    rows += [(k, v["all"]) for k, v in refs.items()]
    lines += ["## All start distances", ""] + _table(rows) + [""]
    if gen is not None:
        lines += ["## Generated motions by table height and heading", ""]
        lines += _table([(f"table {k}", v) for k, v in gen["by_height"].items()]
                        + [(f"heading {k}", v) for k, v in gen["by_heading"].items()]) + [""]
    lines += ["## Gait (the same code on every source)", "", _GAIT_HEADER, "|" + " --- |" * 8]
    lines += [_gait_line(label, s) for label, s in rows if s["motions"]]
    lines += ["", "## Naturalness, all start distances", ""]
    lines += naturalness_table(rows) + ["", targets_note()]
    lines += ["", "## Notes", "",
              "- grasp holds: at the grasp frame, at least 10 vertices of the grasping hand within "
              "5 mm of the object, their contact normals at least 120 deg apart, none deeper "
              "than 10 mm (issue 15); fingers touch, in brackets: the thumb and two other "
              "fingers within 5 mm; reached by MNet: the roll-out got there before the "
              "refinement; support within 1 cm: motions whose body stays out of the support "
              "but for 1 cm.",
              "- foot sliding: frames whose lowest body vertex moves more than 1 cm between "
              "frames at 30 fps (whole mesh; CMU clips: their foot joints, so compare them in "
              "the gait table's foot-points column, measured alike on every source).",
              "- ground min: lowest vertex height over the motion (CMU: foot joint centres, "
              "which sit a few cm above the skin); hand penetration: deepest grasping-hand vertex "
              "inside the object at the grasp frame; head error: mean angle between the head "
              "direction and the head-to-object direction over the last second.",
              "- max vertex speed: the fastest vertex between two frames (jumps); time / "
              "motion: generate()'s wall time divided by the samples of its scenario.",
              "- naturalness (goalgrasp.metrics.naturalness, the same code on every source): "
              "'walking' figures are medians over the frames whose pelvis moves faster than "
              "0.2 m/s; 'at grasp' at the grasp frame (CMU walks have none: '-'); knee flexion "
              "is 180 deg minus the smallest hip-knee-ankle angle while walking; the CMU rows "
              "(every clip of their group) stand in each band's table.", ""]
    lines += ["## Figures", "", "![grasp success vs start distance](success_vs_distance.svg)",
              "![foot sliding vs start distance](foot_sliding_vs_distance.svg)",
              "![hand penetration](penetration_hist.svg)", "![head error](head_error_hist.svg)"]
    if results.get("grid"):
        lines += ["", f"Final grasps (`grasps.png`, {results['grid']['shown']} of "
                  f"{results['grid']['motions']} motions in row order; left: whole body, right: "
                  "hand close-up; green frame: holds, red: does not):", "",
                  "![final grasps](grasps.png)"]
    return "\n".join(lines) + "\n"


# --- plots --------------------------------------------------------------------------------------
def _binned(rows: list[dict[str, Any]], key: str, x_key: str, edges: np.ndarray, stat: str
            ) -> tuple[np.ndarray, np.ndarray]:
    xs, ys = [], []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        last = hi == edges[-1]
        sel = [r for r in rows if r.get(x_key) is not None
               and (lo <= r[x_key] < hi or (last and r[x_key] == hi))]
        v = values(sel, key)
        xs.append((lo + hi) / 2)
        ys.append(np.nan if not len(v) else
                  100.0 * v.mean() if stat == "share" else float(np.median(v)))
    return np.asarray(xs), np.asarray(ys)


def write_plots(out: Path, rows: list[dict[str, Any]],
                bands: tuple[tuple[float, float], ...], bin_m: float = 0.5) -> list[str]:
    """Write the four SVG plots into ``out``; returns their file names.

    Generated rows are binned by their scenario's start distance (``bin_m`` wide), reference
    sequences by their own; the medians of each reference source and the paper's figures are
    drawn as reference lines.
    """
    lo, hi = min(b[0] for b in bands), max(b[1] for b in bands)
    edges = np.arange(lo, hi + 1e-9, bin_m)
    if edges[-1] < hi - 1e-9 or len(edges) < 2:
        edges = np.append(edges, hi)
    gen = [r for r in rows if r.get("source") == GENERATED]
    sources = group_rows(rows, "source")
    refs = {k: v for k, v in sources.items() if k != GENERATED}
    files = []
    series = []
    for key, name in (("holds", "grasp holds"), ("reached", "reached by MNet alone")):
        x, y = _binned(gen, key, "scenario_distance_m", edges, "share")
        series.append(Series(name, x, y))
    for k, v in refs.items():
        if not is_clip_source(k):
            x, y = _binned(v, "holds", "start_distance_m", edges, "share")
            series.append(Series(f"{k}: holds", x, y))
    (out / "success_vs_distance.svg").write_text(chart_svg(
        series, "Grasp success vs start distance", "start distance (m)", "motions (%)",
        xlim=(lo, hi), ylim=(0.0, 105.0)))
    files.append("success_vs_distance.svg")
    pairs = [(r["scenario_distance_m"], r["foot_sliding_pct"]) for r in gen
             if r.get("scenario_distance_m") is not None and r.get("foot_sliding_pct") is not None]
    series = [Series("generated, each motion", [a for a, _ in pairs], [b for _, b in pairs],
                     "points", opacity=0.5)]
    x, y = _binned(gen, "foot_sliding_pct", "scenario_distance_m", edges, "median")
    series.append(Series("generated, median", x, y))
    hlines = []
    for k, v in refs.items():
        med = values(v, "foot_sliding_pct")
        if len(med):
            hlines.append((float(np.median(med)), f"{k}, median"))
    hlines += [(PAPER["goal_foot_sliding_pct"], "GOAL paper"),
               (PAPER["grab_foot_sliding_pct"], "GRAB (paper)")]
    (out / "foot_sliding_vs_distance.svg").write_text(chart_svg(
        series, "Foot sliding vs start distance", "start distance (m)",
        "frames sliding (%)", hlines=hlines, xlim=(lo, hi)))
    files.append("foot_sliding_vs_distance.svg")
    for key, name, title, label in (
            ("penetration_mm", "penetration_hist.svg", "Hand penetration at the grasp frame",
             "deepest grasping-hand vertex inside the object (mm)"),
            ("head_error_last_s_deg", "head_error_hist.svg", "Head orientation error",
             "mean angle over the last second (deg)")):
        groups = {"generated": values(gen, key)} if gen else {}
        groups.update({k: values(v, key) for k, v in refs.items()
                       if not is_clip_source(k)})
        every = np.concatenate([v for v in groups.values()] + [np.zeros(1)])
        # From 0 (both metrics are >= 0) to the 98th percentile: outliers go to the last bin.
        top = float(np.percentile(every, 98))
        (out / name).write_text(histogram_svg(groups, title, label,
                                              range_=(0.0, top if top > 0 else 1.0)))
        files.append(name)
    return files


# --- grasp pictures -----------------------------------------------------------------------------
def grasp_thumbnail(motion: Any, size: int = 160, holds: bool | None = None) -> np.ndarray:
    """(size, 2 * size, 3) uint8: the grasp frame seen from the body's front, on the side of
    the grasping hand (45 degrees), whole body (left) and the grasping hand with the object
    (right); a 3-pixel frame green when ``holds``, red when not (none when None)."""
    from goalgrasp.export import Ground, MeshItem, frame_points, render
    from goalgrasp.export.video import OBJECT, SKIN

    g = int(motion.grasp_frame)
    v = motion.vertices[g]
    obj = MeshItem(motion.object_vertices, motion.object_faces, OBJECT, smooth=False)
    body = MeshItem(v, motion.faces, SKIN, cull_back=True)
    az = math.degrees(motion.heading(g)) + (45.0 if motion.hand == "left" else -45.0)
    whole = frame_points(np.concatenate([v, motion.object_vertices]), az, 15.0, width=size,
                         height=size, margin=0.05)
    hand = v[motion.hand_vertex_ids]
    close = frame_points(np.concatenate([hand, motion.object_vertices]), az, 25.0, width=size,
                         height=size, margin=0.12)
    image = np.concatenate([render([body, obj], whole, ground=Ground()),
                            render([body, obj], close)], axis=1)
    if holds is not None:
        color = np.array((40, 170, 60) if holds else (210, 40, 40), dtype=np.uint8)
        image[:3], image[-3:], image[:, :3], image[:, -3:] = color, color, color, color
    return image


def write_grasp_grid(path: Path, thumbnails: list[Path], cols: int = 6) -> int:
    """Tile the thumbnail PNGs (in order) into one PNG at ``path``; returns how many were
    tiled (missing or unreadable files are left out)."""
    from goalgrasp.export import image_grid, read_png, save_png

    images = []
    for p in thumbnails:
        try:
            images.append(read_png(p))
        except (OSError, ValueError):
            continue
    if images:
        save_png(path, image_grid(images, cols, pad=4))
    return len(images)
