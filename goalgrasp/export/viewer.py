"""A self-contained HTML viewer of a motion: one file, plain JavaScript and WebGL, no network.

Open the file in a browser (Chrome, Edge, Firefox, Safari of 2023 or later: it needs WebGL and,
for the compressed data, ``DecompressionStream``). Controls: drag to orbit, shift-drag or
right-drag to pan, wheel to zoom, play/pause button or space, frame slider or the arrow keys,
a speed menu, R to reset the view. The scene is the project's z-up world in meters, with a
ground grid (0.5 m squares) on z = 0 and short x (red) and y (green) axes at the origin.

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
- ``fps``, ``frames``, ``grasp_frame``, ``title`` and the initial ``view`` (target, distance,
  azimuth and elevation in degrees, as :mod:`goalgrasp.export.camera`).

The page exposes ``window.goalgraspViewer`` (``ready``, ``frame``, ``frames``, ``error``,
``setFrame(i)`` and ``vertex(i)``, the shown position of body vertex ``i``) for scripted
checks.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import zlib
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
            math.sin(math.radians(fov) / 2.0), "azimuth_deg": heading - 45.0,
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
        "view": _view(motion),
    }


def viewer_html(motion: Motion, *, title: str | None = None, compress: bool = True) -> str:
    """The viewer page for ``motion`` as one HTML string (module docstring)."""
    data = viewer_data(motion, title=title, compress=compress)
    # "<" escaped so that nothing in the JSON can close the script element.
    payload = json.dumps(data, separators=(",", ":")).replace("<", "\\u003c")
    return (_PAGE.replace("@TITLE@", html.escape(data["title"]))
            .replace("@DATA@", payload).replace("@SCRIPT@", _SCRIPT))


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
<script>
@SCRIPT@
</script>
</body>
</html>
"""

_SCRIPT = r"""
(function () {
"use strict";
var $ = function (id) { return document.getElementById(id); };
var state = { ready: false, frame: 0, frames: 0, error: null, setFrame: null, vertex: null };
window.goalgraspViewer = state;
function fail(message) {
  state.error = String(message);
  var box = $("error");
  box.textContent = "Viewer error: " + message;
  box.style.display = "block";
}
window.addEventListener("error", function (ev) { fail(ev.message); });

function bytesOf(text) {
  var bin = atob(text), out = new Uint8Array(bin.length);
  for (var i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
  return out;
}
async function unpack(text, encoding) {
  var raw = bytesOf(text);
  if (encoding !== "deflate") return raw;
  if (typeof DecompressionStream === "undefined") {
    throw new Error("this browser has no DecompressionStream: open the file in a current " +
      "Chrome, Edge, Firefox or Safari, or write it with compress=False");
  }
  var stream = new Blob([raw]).stream().pipeThrough(new DecompressionStream("deflate"));
  return new Uint8Array(await new Response(stream).arrayBuffer());
}
function aligned(bytes) {  // a copy starting at offset 0, so typed views are aligned
  return bytes.byteOffset === 0 ? bytes.buffer : bytes.slice().buffer;
}

// --- small matrix helpers (column-major 4x4) ---------------------------------------------
function perspective(fovy, aspect, near, far) {
  var f = 1 / Math.tan(fovy / 2), nf = 1 / (near - far);
  return new Float32Array([f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) * nf, -1,
    0, 0, 2 * far * near * nf, 0]);
}
function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
function cross(a, b) {
  return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
}
function unit(a) {
  var n = Math.hypot(a[0], a[1], a[2]) || 1;
  return [a[0] / n, a[1] / n, a[2] / n];
}
function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
function lookAt(eye, target, up) {
  var z = unit(sub(eye, target)), x = unit(cross(up, z)), y = cross(z, x);
  return new Float32Array([x[0], y[0], z[0], 0, x[1], y[1], z[1], 0, x[2], y[2], z[2], 0,
    -dot(x, eye), -dot(y, eye), -dot(z, eye), 1]);
}
function multiply(a, b) {
  var out = new Float32Array(16);
  for (var c = 0; c < 4; c++) for (var r = 0; r < 4; r++) {
    var s = 0;
    for (var k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
    out[c * 4 + r] = s;
  }
  return out;
}

function vertexNormals(p, f, out) {
  out.fill(0);
  for (var k = 0; k < f.length; k += 3) {
    var a = 3 * f[k], b = 3 * f[k + 1], c = 3 * f[k + 2];
    var ux = p[b] - p[a], uy = p[b + 1] - p[a + 1], uz = p[b + 2] - p[a + 2];
    var vx = p[c] - p[a], vy = p[c + 1] - p[a + 1], vz = p[c + 2] - p[a + 2];
    var nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
    out[a] += nx; out[a + 1] += ny; out[a + 2] += nz;
    out[b] += nx; out[b + 1] += ny; out[b + 2] += nz;
    out[c] += nx; out[c + 1] += ny; out[c + 2] += nz;
  }
  for (var i = 0; i < out.length; i += 3) {
    var n = Math.hypot(out[i], out[i + 1], out[i + 2]) || 1;
    out[i] /= n; out[i + 1] /= n; out[i + 2] /= n;
  }
}

var VS = "attribute vec3 a_pos; attribute vec3 a_nrm; uniform mat4 u_mvp;" +
  "varying vec3 v_nrm; varying vec3 v_world;" +
  "void main() { v_nrm = a_nrm; v_world = a_pos; gl_Position = u_mvp * vec4(a_pos, 1.0); }";
var FS = "precision mediump float; uniform vec3 u_color; uniform vec3 u_eye; uniform float u_lit;" +
  "varying vec3 v_nrm; varying vec3 v_world;" +
  "void main() {" +
  "  if (u_lit < 0.5) { gl_FragColor = vec4(u_color, 1.0); return; }" +
  "  vec3 n = normalize(v_nrm); vec3 e = normalize(u_eye - v_world);" +
  "  if (dot(n, e) < 0.0) n = -n;" +
  "  vec3 l = normalize(e + vec3(0.0, 0.0, 0.8));" +
  "  float diffuse = max(dot(n, l), 0.0); float sky = 0.5 + 0.5 * n.z;" +
  "  gl_FragColor = vec4(u_color * (0.28 + 0.14 * sky + 0.62 * diffuse), 1.0);" +
  "}";

async function main() {
  var data = JSON.parse($("goalgrasp-motion").textContent);
  var T = data.frames, V = data.body.vertices, fps = data.fps, m = 3 * V;
  state.frames = T;
  var faces = new Uint32Array(aligned(await unpack(data.body.faces, data.encoding)));
  var packed = await unpack(data.body.positions, data.encoding);
  if (packed.length !== 2 * T * m) throw new Error("body positions hold " + packed.length +
    " bytes, expected " + 2 * T * m);
  var q = new Uint16Array(T * m), lo = packed.subarray(0, T * m), hi = packed.subarray(T * m);
  for (var i = 0; i < m; i++) q[i] = lo[i] | (hi[i] << 8);
  for (var k = m; k < T * m; k++) q[k] = q[k - m] + (lo[k] | (hi[k] << 8));  // wraps mod 2^16
  var objV = new Float32Array(aligned(await unpack(data.object.vertices, data.encoding)));
  var objF = new Uint32Array(aligned(await unpack(data.object.faces, data.encoding)));

  var canvas = $("view");
  var gl = canvas.getContext("webgl2", { antialias: true });
  var bigIndices = true;
  if (!gl) {
    gl = canvas.getContext("webgl", { antialias: true });
    if (!gl) throw new Error("WebGL is not available in this browser");
    bigIndices = !!gl.getExtension("OES_element_index_uint");
  }
  if (!bigIndices && V > 65535) throw new Error("this browser cannot index " + V + " vertices");
  function shader(type, source) {
    var s = gl.createShader(type);
    gl.shaderSource(s, source);
    gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
    return s;
  }
  var prog = gl.createProgram();
  gl.attachShader(prog, shader(gl.VERTEX_SHADER, VS));
  gl.attachShader(prog, shader(gl.FRAGMENT_SHADER, FS));
  gl.linkProgram(prog);
  if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(prog));
  gl.useProgram(prog);
  var aPos = gl.getAttribLocation(prog, "a_pos"), aNrm = gl.getAttribLocation(prog, "a_nrm");
  var uMvp = gl.getUniformLocation(prog, "u_mvp"), uColor = gl.getUniformLocation(prog, "u_color");
  var uEye = gl.getUniformLocation(prog, "u_eye"), uLit = gl.getUniformLocation(prog, "u_lit");
  function buffer(target, array, usage) {
    var b = gl.createBuffer();
    gl.bindBuffer(target, b);
    gl.bufferData(target, array, usage || gl.STATIC_DRAW);
    return b;
  }

  // Body: positions and normals rewritten per frame, indices fixed.
  var pos = new Float32Array(m), nrm = new Float32Array(m);
  var bodyPos = buffer(gl.ARRAY_BUFFER, pos, gl.DYNAMIC_DRAW);
  var bodyNrm = buffer(gl.ARRAY_BUFFER, nrm, gl.DYNAMIC_DRAW);
  var bodyIdx = buffer(gl.ELEMENT_ARRAY_BUFFER, bigIndices ? faces : new Uint16Array(faces));
  // Object: one vertex per face corner with the face normal (flat shading).
  var count = objF.length, op = new Float32Array(3 * count), on = new Float32Array(3 * count);
  for (var f = 0; f < count; f += 3) {
    var a = 3 * objF[f], b = 3 * objF[f + 1], c = 3 * objF[f + 2];
    var pa = [objV[a], objV[a + 1], objV[a + 2]];
    var n = unit(cross(sub([objV[b], objV[b + 1], objV[b + 2]], pa),
      sub([objV[c], objV[c + 1], objV[c + 2]], pa)));
    var corners = [a, b, c];
    for (var j = 0; j < 3; j++) for (var d = 0; d < 3; d++) {
      op[3 * (f + j) + d] = objV[corners[j] + d];
      on[3 * (f + j) + d] = n[d];
    }
  }
  var objPos = buffer(gl.ARRAY_BUFFER, op), objNrm = buffer(gl.ARRAY_BUFFER, on);
  // Ground grid on z = 0 around the scene, 0.5 m squares, and the x / y axes.
  var view0 = data.view, centre = view0.target;
  var half = Math.max(2, Math.ceil(view0.distance * 0.8 / 0.5) * 0.5);
  var cx = Math.round(centre[0] / 0.5) * 0.5, cy = Math.round(centre[1] / 0.5) * 0.5;
  var grid = [];
  for (var g = -half; g <= half + 1e-6; g += 0.5) {
    grid.push(cx + g, cy - half, 0, cx + g, cy + half, 0);
    grid.push(cx - half, cy + g, 0, cx + half, cy + g, 0);
  }
  var gridBuf = buffer(gl.ARRAY_BUFFER, new Float32Array(grid));
  var axesBuf = buffer(gl.ARRAY_BUFFER, new Float32Array([0, 0, 0.001, 0.5, 0, 0.001,
    0, 0, 0.001, 0, 0.5, 0.001]));

  function setFrame(t) {
    t = Math.max(0, Math.min(T - 1, Math.floor(t)));
    var base = t * m, o = data.body.origin, s = data.body.step;
    for (var a = 0; a < 3; a++) {
      var off = base + a * V, oa = o[a], sa = s[a];
      for (var i = 0; i < V; i++) pos[3 * i + a] = oa + sa * q[off + i];
    }
    vertexNormals(pos, faces, nrm);
    gl.bindBuffer(gl.ARRAY_BUFFER, bodyPos);
    gl.bufferSubData(gl.ARRAY_BUFFER, 0, pos);
    gl.bindBuffer(gl.ARRAY_BUFFER, bodyNrm);
    gl.bufferSubData(gl.ARRAY_BUFFER, 0, nrm);
    state.frame = t;
    slider.value = String(t);
    label.textContent = "frame " + t + " / " + (T - 1) + "  \u00b7  " + (t / fps).toFixed(2) +
      " s  \u00b7  " + (t === data.grasp_frame ? "grasp" : "grasp at " + data.grasp_frame);
    dirty = true;
  }
  state.setFrame = function (t) { playing = false; playButton.textContent = "Play"; setFrame(t); };
  state.vertex = function (i) { return [pos[3 * i], pos[3 * i + 1], pos[3 * i + 2]]; };

  // Camera: orbit about a target, z-up.
  var cam = {};
  function resetView() {
    cam.target = view0.target.slice(); cam.distance = view0.distance;
    cam.az = view0.azimuth_deg * Math.PI / 180; cam.el = view0.elevation_deg * Math.PI / 180;
    dirty = true;
  }
  function eye() {
    var ce = Math.cos(cam.el);
    return [cam.target[0] + cam.distance * ce * Math.cos(cam.az),
      cam.target[1] + cam.distance * ce * Math.sin(cam.az),
      cam.target[2] + cam.distance * Math.sin(cam.el)];
  }
  function attrib(location, buf) {
    gl.bindBuffer(gl.ARRAY_BUFFER, buf);
    gl.enableVertexAttribArray(location);
    gl.vertexAttribPointer(location, 3, gl.FLOAT, false, 0, 0);
  }
  function draw() {
    var dpr = window.devicePixelRatio || 1;
    var w = Math.max(1, Math.round(canvas.clientWidth * dpr));
    var h = Math.max(1, Math.round(canvas.clientHeight * dpr));
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    gl.viewport(0, 0, w, h);
    gl.clearColor(0.957, 0.957, 0.949, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.enable(gl.DEPTH_TEST);
    var e = eye();
    var near = Math.max(0.01, cam.distance * 0.01), far = cam.distance * 20 + 50;
    var mvp = multiply(perspective(view0.fov_deg * Math.PI / 180, w / h, near, far),
      lookAt(e, cam.target, [0, 0, 1]));
    gl.uniformMatrix4fv(uMvp, false, mvp);
    gl.uniform3fv(uEye, e);
    gl.uniform1f(uLit, 0);
    gl.disableVertexAttribArray(aNrm);
    gl.vertexAttrib3f(aNrm, 0, 0, 1);
    attrib(aPos, gridBuf);
    gl.uniform3fv(uColor, [0.78, 0.78, 0.76]);
    gl.drawArrays(gl.LINES, 0, grid.length / 3);
    attrib(aPos, axesBuf);
    gl.uniform3fv(uColor, [0.85, 0.2, 0.2]);
    gl.drawArrays(gl.LINES, 0, 2);
    gl.uniform3fv(uColor, [0.2, 0.65, 0.25]);
    gl.drawArrays(gl.LINES, 2, 2);
    gl.uniform1f(uLit, 1);
    attrib(aPos, bodyPos);
    attrib(aNrm, bodyNrm);
    gl.uniform3fv(uColor, [0.85, 0.66, 0.55]);
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, bodyIdx);
    gl.drawElements(gl.TRIANGLES, faces.length, bigIndices ? gl.UNSIGNED_INT : gl.UNSIGNED_SHORT,
      0);
    attrib(aPos, objPos);
    attrib(aNrm, objNrm);
    gl.uniform3fv(uColor, [0.25, 0.45, 0.8]);
    gl.drawArrays(gl.TRIANGLES, 0, count);
    dirty = false;
    state.ready = true;
  }

  // Controls.
  var slider = $("frame"), label = $("label"), playButton = $("play"), speedMenu = $("speed");
  slider.max = String(T - 1);
  var playing = T > 1, speed = 1, clock = 0, last = null, dirty = true;
  playButton.textContent = playing ? "Pause" : "Play";
  function toggle() {
    playing = !playing && T > 1;
    playButton.textContent = playing ? "Pause" : "Play";
    clock = state.frame / fps;
  }
  playButton.addEventListener("click", toggle);
  speedMenu.addEventListener("change", function () { speed = parseFloat(speedMenu.value) || 1; });
  slider.addEventListener("input", function () { state.setFrame(parseInt(slider.value, 10)); });
  window.addEventListener("keydown", function (ev) {
    if (ev.target && ev.target.tagName === "SELECT") return;
    if (ev.key === " ") { toggle(); ev.preventDefault(); }
    else if (ev.key === "ArrowRight") { state.setFrame(state.frame + 1); ev.preventDefault(); }
    else if (ev.key === "ArrowLeft") { state.setFrame(state.frame - 1); ev.preventDefault(); }
    else if (ev.key === "r" || ev.key === "R") resetView();
  });
  var drag = null;
  canvas.addEventListener("pointerdown", function (ev) {
    drag = { x: ev.clientX, y: ev.clientY, pan: ev.button === 2 || ev.shiftKey };
    canvas.setPointerCapture(ev.pointerId);
  });
  canvas.addEventListener("pointermove", function (ev) {
    if (!drag) return;
    var dx = ev.clientX - drag.x, dy = ev.clientY - drag.y;
    drag.x = ev.clientX; drag.y = ev.clientY;
    if (drag.pan) {
      var fwd = unit(sub(cam.target, eye())), right = unit(cross(fwd, [0, 0, 1]));
      var up = cross(right, fwd), k = cam.distance * 0.0015;
      for (var a = 0; a < 3; a++) cam.target[a] += k * (-dx * right[a] + dy * up[a]);
    } else {
      cam.az -= dx * 0.006;
      cam.el = Math.max(-1.5, Math.min(1.5, cam.el + dy * 0.006));
    }
    dirty = true;
  });
  canvas.addEventListener("pointerup", function () { drag = null; });
  canvas.addEventListener("pointercancel", function () { drag = null; });
  canvas.addEventListener("contextmenu", function (ev) { ev.preventDefault(); });
  canvas.addEventListener("wheel", function (ev) {
    ev.preventDefault();
    cam.distance = Math.max(0.05, cam.distance * Math.exp(ev.deltaY * 0.001));
    dirty = true;
  }, { passive: false });
  window.addEventListener("resize", function () { dirty = true; });

  resetView();
  setFrame(0);
  draw();
  function tick(now) {
    if (last === null) last = now;
    var dt = (now - last) / 1000;
    last = now;
    if (playing) {
      clock += dt * speed;
      var t = Math.floor(clock * fps) % T;
      if (t !== state.frame) setFrame(t);
    }
    if (dirty) draw();
    requestAnimationFrame(tick);
  }
  requestAnimationFrame(tick);
}
main().catch(function (err) { fail(err && err.message ? err.message : err); });
})();
"""
