"""Small SVG charts written as text (no plotting library): lines, points, bars, histograms.

Every function returns the SVG document as a string; write it with ``Path.write_text``.
Non-finite values are dropped from the data before drawing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from html import escape
from typing import Literal

import numpy as np

__all__ = ["PALETTE", "Series", "chart_svg", "histogram_svg", "nice_ticks"]

PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#17becf")
_LINE_COLORS = ("#444444", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf")
_FONT = 'font-family="sans-serif" font-size="12"'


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


def nice_ticks(lo: float, hi: float, count: int = 5) -> list[float]:
    """About ``count`` round tick values covering [lo, hi] (steps of 1, 2 or 5 x 10^k)."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo]
    raw = (hi - lo) / max(1, count)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    return [round(first + i * step, 10) for i in range(int((hi - first) / step + 1e-9) + 1)]


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def _finite_pairs(s: Series) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(s.x, dtype=np.float64).reshape(-1)
    y = np.asarray(s.y, dtype=np.float64).reshape(-1)
    if x.shape != y.shape:
        raise ValueError(f"series {s.name!r}: x and y must have the same length, got "
                         f"{x.shape[0]} and {y.shape[0]}.")
    keep = np.isfinite(x) & np.isfinite(y)
    return x[keep], y[keep]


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
    w, h = size
    left, right, top, bottom = 64, 170, 34, 48
    data = [(s, *_finite_pairs(s)) for s in series]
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
    pw, ph = w - left - right, h - top - bottom

    def px(x: float) -> float:
        return left + (x - xlim[0]) / (xlim[1] - xlim[0]) * pw

    def py(y: float) -> float:
        return top + ph - (y - ylim[0]) / (ylim[1] - ylim[0]) * ph

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" '
           f'viewBox="0 0 {w} {h}">', f'<rect width="{w}" height="{h}" fill="white"/>',
           f'<text x="{w / 2:.1f}" y="20" text-anchor="middle" {_FONT} font-weight="bold">'
           f'{escape(title)}</text>']
    for t in nice_ticks(*ylim):
        out.append(f'<line x1="{left}" x2="{left + pw}" y1="{py(t):.1f}" y2="{py(t):.1f}" '
                   'stroke="#e6e6e6"/>')
        out.append(f'<text x="{left - 6}" y="{py(t) + 4:.1f}" text-anchor="end" {_FONT}>'
                   f'{_fmt(t)}</text>')
    for t in nice_ticks(*xlim):
        out.append(f'<line x1="{px(t):.1f}" x2="{px(t):.1f}" y1="{top + ph}" '
                   f'y2="{top + ph + 4}" stroke="black"/>')
        out.append(f'<text x="{px(t):.1f}" y="{top + ph + 17}" text-anchor="middle" {_FONT}>'
                   f'{_fmt(t)}</text>')
    out.append(f'<rect x="{left}" y="{top}" width="{pw}" height="{ph}" fill="none" '
               'stroke="black"/>')
    out.append(f'<text x="{left + pw / 2:.1f}" y="{h - 10}" text-anchor="middle" {_FONT}>'
               f'{escape(xlabel)}</text>')
    out.append(f'<text x="14" y="{top + ph / 2:.1f}" text-anchor="middle" {_FONT} '
               f'transform="rotate(-90 14 {top + ph / 2:.1f})">{escape(ylabel)}</text>')
    legend = []
    for i, (s, x, y) in enumerate(data):
        color = s.color or PALETTE[i % len(PALETTE)]
        legend.append((s.name, color, s.kind))
        if s.kind == "bars":
            for xi, yi in zip(x, y, strict=True):
                x0, x1 = px(xi - s.width / 2), px(xi + s.width / 2)
                y0, y1 = py(max(yi, ylim[0])), py(ylim[0] if ylim[0] > 0 else 0.0)
                out.append(f'<rect x="{x0:.1f}" y="{min(y0, y1):.1f}" width="{x1 - x0:.1f}" '
                           f'height="{abs(y1 - y0):.1f}" fill="{color}" '
                           f'fill-opacity="{s.opacity:.2f}"/>')
        elif s.kind == "points":
            for xi, yi in zip(x, y, strict=True):
                out.append(f'<circle cx="{px(xi):.1f}" cy="{py(yi):.1f}" r="2.5" '
                           f'fill="{color}" fill-opacity="{s.opacity:.2f}"/>')
        elif len(x):
            pts = " ".join(f"{px(a):.1f},{py(b):.1f}" for a, b in zip(x, y, strict=True))
            out.append(f'<polyline points="{pts}" fill="none" stroke="{color}" '
                       'stroke-width="2"/>')
            out += [f'<circle cx="{px(a):.1f}" cy="{py(b):.1f}" r="3" fill="{color}"/>'
                    for a, b in zip(x, y, strict=True)]
    for j, (v, label) in enumerate(hlines):
        color = _LINE_COLORS[j % len(_LINE_COLORS)]
        out.append(f'<line x1="{left}" x2="{left + pw}" y1="{py(v):.1f}" y2="{py(v):.1f}" '
                   f'stroke="{color}" stroke-dasharray="6,4"/>')
        legend.append((label, color, "dash"))
    for i, (name, color, kind) in enumerate(legend):
        y = top + 8 + 18 * i
        x = left + pw + 12
        if kind == "dash":
            out.append(f'<line x1="{x}" x2="{x + 16}" y1="{y}" y2="{y}" stroke="{color}" '
                       'stroke-dasharray="6,4"/>')
        else:
            out.append(f'<rect x="{x}" y="{y - 5}" width="16" height="10" fill="{color}"/>')
        out.append(f'<text x="{x + 22}" y="{y + 4}" {_FONT}>{escape(name)}</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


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
