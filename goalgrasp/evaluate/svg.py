"""Small SVG charts drawn with matplotlib: lines, points, bars, histograms.

Every function returns the SVG document as a string; write it with ``Path.write_text``.
Non-finite values are dropped from the data before drawing. The bytes are reproducible: the
SVG's ids come from a fixed ``svg.hashsalt``, no date is written, and text stays text
(``svg.fonttype`` "none"), so the same data give the same file on any machine with the same
matplotlib. matplotlib is imported only when a chart is drawn (``import goalgrasp`` does not
load it); the figure is rendered by matplotlib's SVG canvas, without pyplot's global state.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

__all__ = ["PALETTE", "Series", "chart_svg", "histogram_svg"]

PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#17becf")
_LINE_COLORS = ("#444444", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf")
_STYLE = {"svg.hashsalt": "goalgrasp", "svg.fonttype": "none", "font.family": "sans-serif",
          "font.size": 9.0, "axes.titlesize": 10.0, "axes.titleweight": "bold"}
_DASH = (0, (6, 4))
# Margins around the plot area, pixels: left, right (room for the legend), top, bottom.
_MARGINS = (64, 170, 34, 48)


@dataclass
class Series:
    """One data series: ``x`` and ``y`` of equal length; ``kind`` is how it is drawn
    (``"bars"`` are centred on ``x``, ``width`` data units wide)."""

    name: str
    x: Sequence[float]
    y: Sequence[float]
    kind: Literal["line", "points", "bars"] = "line"
    color: str | None = None
    width: float = 0.0
    opacity: float = field(default=1.0)


def _finite_pairs(s: Series) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(s.x, dtype=np.float64).reshape(-1)
    y = np.asarray(s.y, dtype=np.float64).reshape(-1)
    if x.shape != y.shape:
        raise ValueError(f"series {s.name!r}: x and y must have the same length, got "
                         f"{x.shape[0]} and {y.shape[0]}.")
    keep = np.isfinite(x) & np.isfinite(y)
    return x[keep], y[keep]


def _limits(data: list[tuple[Series, np.ndarray, np.ndarray]], hlines: Sequence[tuple[float, str]],
            xlim: tuple[float, float] | None, ylim: tuple[float, float] | None
            ) -> tuple[tuple[float, float], tuple[float, float]]:
    """Axis ranges: the data's (bars' widths and the reference lines included; y from 0 when
    all data are non-negative, 5 % headroom) unless given."""
    xs = np.concatenate([np.concatenate([x - s.width / 2, x + s.width / 2]) for s, x, _ in data]
                        + [np.zeros(0)])
    ys = np.concatenate([y for _, _, y in data] + [np.array([v for v, _ in hlines], float)])
    if xlim is None:
        xlim = (float(xs.min()), float(xs.max())) if len(xs) else (0.0, 1.0)
    if ylim is None:
        lo = float(ys.min()) if len(ys) else 0.0
        hi = float(ys.max()) if len(ys) else 1.0
        lo = 0.0 if lo >= 0 else lo
        ylim = (lo, hi + 0.05 * (hi - lo) if hi > lo else lo + 1.0)
    if xlim[1] <= xlim[0]:
        xlim = (xlim[0] - 0.5, xlim[0] + 0.5)
    return xlim, ylim


def chart_svg(series: Sequence[Series], title: str, xlabel: str, ylabel: str, *,
              hlines: Sequence[tuple[float, str]] = (), xlim: tuple[float, float] | None = None,
              ylim: tuple[float, float] | None = None, size: tuple[int, int] = (640, 400)
              ) -> str:
    """An x/y chart with axes, ticks, a legend and optional labelled horizontal lines.

    Args:
        series: what to draw (empty series are listed in the legend only).
        title, xlabel, ylabel: text (units in the labels).
        hlines: (y, label) dashed reference lines (e.g. a paper's figure).
        xlim, ylim: axis ranges (default: the data's, bars and lines included; y from 0 when
            all data are non-negative).
        size: (width, height) in pixels.
    """
    import matplotlib
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    w, h = size
    if w <= sum(_MARGINS[:2]) or h <= sum(_MARGINS[2:]):
        raise ValueError(f"size must leave room for the plot beside the margins, at least "
                         f"({sum(_MARGINS[:2]) + 1}, {sum(_MARGINS[2:]) + 1}) pixels, got {size}.")
    data = [(s, *_finite_pairs(s)) for s in series]
    xlim, ylim = _limits(data, hlines, xlim, ylim)
    left, right, top, bottom = _MARGINS
    with matplotlib.rc_context(_STYLE):
        fig = Figure(figsize=(w / 96.0, h / 96.0), dpi=96)  # SVG pt = 0.75 px: w x h pixels
        fig.subplots_adjust(left=left / w, right=1 - right / w, top=1 - top / h,
                            bottom=bottom / h)
        ax = fig.add_subplot()
        handles = []
        for i, (s, x, y) in enumerate(data):
            color = s.color or PALETTE[i % len(PALETTE)]
            if s.kind == "bars":
                if len(x):
                    base = ylim[0] if ylim[0] > 0 else 0.0
                    ax.bar(x, y - base, width=s.width, bottom=base, color=color,
                           alpha=s.opacity, linewidth=0)
                handles.append(Patch(facecolor=color, alpha=s.opacity, label=s.name))
            elif s.kind == "points":
                ax.scatter(x, y, s=20, color=color, alpha=s.opacity, linewidths=0)
                handles.append(Line2D([], [], color=color, marker="o", linestyle="none",
                                      alpha=s.opacity, label=s.name))
            else:
                ax.plot(x, y, color=color, linewidth=2, marker="o", markersize=5)
                handles.append(Line2D([], [], color=color, linewidth=2, marker="o",
                                      label=s.name))
        for j, (v, label) in enumerate(hlines):
            color = _LINE_COLORS[j % len(_LINE_COLORS)]
            ax.axhline(v, color=color, linestyle=_DASH, linewidth=1)
            handles.append(Line2D([], [], color=color, linestyle=_DASH, label=label))
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_title(title)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(True, axis="y", color="#e6e6e6")
        ax.set_axisbelow(True)
        if handles:
            ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                      frameon=False, borderaxespad=0.0, fontsize=8.0, handlelength=1.6)
        out = io.StringIO()
        fig.savefig(out, format="svg", metadata={"Date": None})
    return out.getvalue()


def histogram_svg(groups: dict[str, Sequence[float]], title: str, xlabel: str, *,
                  bins: int = 20, range_: tuple[float, float] | None = None,
                  size: tuple[int, int] = (640, 400)) -> str:
    """Overlaid histograms (share of each group's values per bin, percent) of ``groups``.

    Args:
        groups: name -> values (non-finite ones dropped); groups with no value are listed only.
        title, xlabel: text.
        bins: number of equal bins over ``range_`` (default: all values' range).
        range_: (low, high); values outside go to the end bins.
    """
    clean = {k: np.asarray(v, dtype=np.float64).reshape(-1) for k, v in groups.items()}
    clean = {k: v[np.isfinite(v)] for k, v in clean.items()}
    every = np.concatenate(list(clean.values()) + [np.zeros(0)])
    if range_ is None:
        range_ = (float(every.min()), float(every.max())) if len(every) else (0.0, 1.0)
    lo, hi = range_
    if hi <= lo:
        hi = lo + 1.0
    edges = np.linspace(lo, hi, bins + 1)
    centres, width = (edges[:-1] + edges[1:]) / 2, edges[1] - edges[0]
    series = []
    for name, v in clean.items():
        counts = np.histogram(np.clip(v, lo, hi), edges)[0]
        share = 100.0 * counts / max(1, len(v))
        series.append(Series(f"{name} (n={len(v)})", centres, share, "bars", width=width,
                             opacity=0.5 if len(clean) > 1 else 0.85))
    return chart_svg(series, title, xlabel, "share of motions (%)", xlim=(lo, hi), size=size)
