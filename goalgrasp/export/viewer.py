"""A self-contained HTML viewer of a motion: one file, three.js inlined, no network.

The page is drawn with three.js (r187 from the npm registry, MIT; its licence is
``assets/vendor/THREE_LICENSE``), built by ``tools/build_three_bundle.sh`` into one minified
bundle, ``assets/vendor/three.bundle.min.js``, which :func:`viewer_html` inlines with the page
script (``assets/viewer.js``): the file makes no request but itself, and opens from disk offline.

Open the file in a browser (Chrome, Edge, Firefox, Safari of 2023 or later: it needs WebGL 2
and, for the compressed data, ``DecompressionStream``). Controls: drag to orbit, shift-drag or
right-drag to pan, wheel to zoom (three's ``OrbitControls``), play/pause button or space, frame
slider or the arrow keys, a speed menu, R to reset the view. The scene is the project's z-up
world in meters (``camera.up = (0, 0, 1)``), with a ground grid (0.5 m squares) on z = 0, short
x (red) and y (green) axes at the origin, hemisphere and sun lights, and the body's and the
object's shadows on the ground.

Embedded data (a JSON object in ``<script type="application/json" id="goalgrasp-motion">``;
binary arrays little-endian, base64, each deflated with zlib when ``"encoding"`` is
``"deflate"``, raw when ``"raw"``):

- ``body.faces``: uint32 (F, 3);
- ``body.positions``: the (T, V, 3) vertices quantised per axis to uint16 over their bounding
  box (``value = origin + step * q``, error at most ``step / 2``: 0.02 mm for a 3 m box),
  laid out (T, 3, V), delta-coded along time modulo 2^16 (frame 0 as is), then split into a
  plane of low bytes and a plane of high bytes (small deltas make long runs that deflate
  well);
- ``object.vertices`` float32 (N, 3) world frame and ``object.faces`` uint32 (M, 3);
- ``fps``, ``frames``, ``grasp_frame``, ``hand`` (the grasping hand), ``title`` and the
  initial ``view`` (target, distance, azimuth and elevation in degrees, as
  :mod:`goalgrasp.export.camera`: from the front, 45 degrees towards the grasping hand).

The body is a three.js ``BufferGeometry`` whose positions (and normals) are rewritten for each
shown frame; the object's is fixed. The page exposes ``window.goalgraspViewer`` (``ready``,
``frame``, ``frames``, ``error``, ``setFrame(i)`` and ``vertex(i)``, the shown position of body
vertex ``i``) for scripted checks, and three.js as ``window.THREE`` (``THREE.REVISION``).
"""

from __future__ import annotations

import base64
import functools
import html
import json
import math
import os
import re
import zlib
from importlib import resources
from pathlib import Path

import numpy as np

from goalgrasp.export.files import output_path, write_bytes_atomic
from goalgrasp.motion import Motion

__all__ = ["write_viewer", "viewer_html", "viewer_data", "QUANT_LEVELS"]

#: Quantisation levels per axis of the embedded body vertices.
QUANT_LEVELS = 65535


def _b64(data: bytes, compress: bool) -> str:
    return base64.b64encode(zlib.compress(data, 9) if compress else data).decode("ascii")


def _pack_positions(vertices: np.ndarray) -> tuple[bytes, list[float], list[float]]:
    """(T, V, 3) float vertices -> (packed bytes, origin (3,), step (3,)) (module docstring)."""
    v = vertices.astype(np.float64)
    lo, hi = v.reshape(-1, 3).min(0), v.reshape(-1, 3).max(0)
    step = np.maximum(hi - lo, 1e-6) / QUANT_LEVELS
    q = np.rint((v - lo) / step).clip(0, QUANT_LEVELS).astype(np.uint16)  # (T, V, 3)
    q = np.ascontiguousarray(q.transpose(0, 2, 1))  # (T, 3, V)
    delta = q.copy()
    delta[1:] = q[1:] - q[:-1]  # uint16 arithmetic wraps modulo 2^16
    raw = delta.reshape(-1).astype("<u2").view(np.uint8).reshape(-1, 2)  # (low, high) bytes
    planes = np.concatenate([raw[:, 0], raw[:, 1]])
    return planes.tobytes(), lo.tolist(), step.tolist()


def _view(motion: Motion) -> dict:
    step = max(1, motion.num_frames // 30)
    points = np.concatenate([motion.vertices[::step].reshape(-1, 3), motion.object_vertices])
    lo, hi = points.min(0), points.max(0)
    radius = float(np.linalg.norm(hi - lo)) / 2.0
    heading = math.degrees(motion.heading(motion.grasp_frame))
    fov = 40.0
    return {"target": ((lo + hi) / 2.0).tolist(), "distance": 1.1 * radius /
            math.sin(math.radians(fov) / 2.0),
            "azimuth_deg": heading + (45.0 if motion.hand == "left" else -45.0),
            "elevation_deg": 15.0, "fov_deg": fov}


def viewer_data(motion: Motion, *, title: str | None = None, compress: bool = True) -> dict:
    """The JSON object the viewer embeds (module docstring)."""
    motion.validate()
    positions, origin, step = _pack_positions(motion.vertices)
    le = "<"
    return {
        "format": "goalgrasp-viewer", "version": 1,
        "encoding": "deflate" if compress else "raw",
        "title": title or str(motion.meta.get("object_name", "motion")),
        "fps": motion.fps, "frames": motion.num_frames, "grasp_frame": motion.grasp_frame,
        "hand": motion.hand,
        "body": {
            "vertices": motion.num_vertices,
            "faces": _b64(motion.faces.astype(le + "u4").tobytes(), compress),
            "origin": origin, "step": step,
            "positions": _b64(positions, compress),
        },
        "object": {
            "vertices": _b64(motion.object_vertices.astype(le + "f4").tobytes(), compress),
            "faces": _b64(motion.object_faces.astype(le + "u4").tobytes(), compress),
        },
        "support": {
            "vertices": _b64(motion.support_vertices.astype(le + "f4").tobytes(), compress),
            "faces": _b64(motion.support_faces.astype(le + "u4").tobytes(), compress),
        },
        "view": _view(motion),
    }


@functools.cache
def _assets() -> tuple[str, str]:
    """(three.js bundle, page script), read from the package's ``assets`` folder."""
    folder = resources.files("goalgrasp.export") / "assets"
    texts = []
    for name in ("vendor/three.bundle.min.js", "viewer.js"):
        try:
            text = (folder / name).read_text(encoding="utf-8")
        except FileNotFoundError:
            raise FileNotFoundError(f"the viewer asset {name} is missing from the goalgrasp "
                                    "package: reinstall it, or run tools/build_three_bundle.sh"
                                    ) from None
        # Inside <script>, "</script" would end the element and "<!--" can change how the
        # HTML parser reads the rest; neither occurs in these files, and must not.
        if re.search(r"</script|<!--", text, re.I):
            raise ValueError(f"the viewer asset {name} holds '</script' or '<!--', which cannot "
                             "be inlined in HTML; rebuild it with tools/build_three_bundle.sh")
        texts.append(text)
    return texts[0], texts[1]


def viewer_html(motion: Motion, *, title: str | None = None, compress: bool = True) -> str:
    """The viewer page for ``motion`` as one HTML string (module docstring)."""
    data = viewer_data(motion, title=title, compress=compress)
    # "<" escaped so that nothing in the JSON can close the script element.
    payload = json.dumps(data, separators=(",", ":")).replace("<", "\\u003c")
    three, script = _assets()
    values = {"TITLE": html.escape(data["title"]), "DATA": payload, "THREE": three,
              "SCRIPT": script}
    # One pass: a placeholder-like text inside a value (say a title "@THREE@") stays as it is.
    return re.sub(r"@(TITLE|DATA|THREE|SCRIPT)@", lambda m: values[m.group(1)], _PAGE)


def write_viewer(path: str | os.PathLike[str], motion: Motion, *, title: str | None = None,
                 compress: bool = True) -> Path:
    """Write the self-contained HTML viewer of ``motion`` (atomically).

    Args:
        path: destination ``*.html``; its folder must exist.
        motion: the motion.
        title: page title (default: the object's name).
        compress: deflate the embedded arrays (about 3x smaller for a 90-frame motion; the
            browser inflates them with ``DecompressionStream``), or embed them raw.
    Returns:
        The path written.
    """
    path = output_path(path)
    write_bytes_atomic(path, viewer_html(motion, title=title, compress=compress).encode("utf-8"))
    return path


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>@TITLE@ - goalgrasp motion</title>
<style>
html, body { margin: 0; height: 100%; overflow: hidden; background: #f4f4f2;
  font: 13px system-ui, sans-serif; color: #222; }
#view { position: absolute; inset: 0; width: 100%; height: 100%; display: block;
  touch-action: none; cursor: grab; }
#bar { position: absolute; left: 0; right: 0; bottom: 0; display: flex; gap: 10px;
  align-items: center; padding: 8px 12px; background: rgba(255, 255, 255, 0.85);
  border-top: 1px solid #ddd; }
#frame { flex: 1; }
#label { min-width: 15em; font-variant-numeric: tabular-nums; }
#help { position: absolute; top: 8px; left: 12px; color: #666; }
#error { position: absolute; top: 40%; left: 10%; right: 10%; display: none; padding: 12px;
  background: #fee; border: 1px solid #c66; color: #600; }
button, select { font: inherit; }
</style>
</head>
<body>
<canvas id="view"></canvas>
<div id="help">@TITLE@ &middot; drag: orbit &middot; shift/right-drag: pan &middot;
wheel: zoom &middot; space: play/pause &middot; &larr;/&rarr;: step &middot; R: reset view</div>
<div id="bar">
<button id="play" type="button">Pause</button>
<input id="frame" type="range" min="0" max="0" value="0" step="1" aria-label="frame">
<span id="label"></span>
<label>speed <select id="speed">
<option value="0.25">0.25x</option><option value="0.5">0.5x</option>
<option value="1" selected>1x</option><option value="2">2x</option>
</select></label>
</div>
<div id="error"></div>
<script type="application/json" id="goalgrasp-motion">@DATA@</script>
<script id="three-bundle">
@THREE@
</script>
<script>
@SCRIPT@
</script>
</body>
</html>
"""
