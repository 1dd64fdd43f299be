"""The study page: one self-contained ``index.html`` (inline CSS and JavaScript, no network).

The page reads its data from an embedded JSON block (``<script type="application/json"
id="study-data">``): the study id and seed, the rated clip ids and the catch clip ids (every
rater sees the latter; the page does not know which clips are generated and which reference),
the questions and the CSV columns. It asks a rater id, computes that rater's order exactly as
:func:`goalgrasp.study.design.rater_order` does, plays ``clips/ID.mp4`` one at a time (muted,
looping; the rater must watch each clip to its end once), asks the four Likert questions (all
required), keeps the answers in ``localStorage`` so a reload resumes, and at the end offers a
CSV download (a Blob behind an ``<a download>`` link, and the text to copy).
``window.goalgraspStudy`` exposes ``orderFor(rater)``, ``state``, ``clip``, ``finished`` and
``csv`` for automated checks.
"""

from __future__ import annotations

import html
import json
from typing import Any

__all__ = ["study_page"]

_CSS = """
body { font: 16px/1.45 system-ui, sans-serif; margin: 0; background: #f4f4f2; color: #222; }
main { max-width: 760px; margin: 0 auto; padding: 1.2em; }
h1 { font-size: 1.4em; }
.card { background: #fff; border-radius: 8px; padding: 1em 1.2em; margin: 0.8em 0;
        box-shadow: 0 1px 3px rgba(0,0,0,.12); }
video { width: 100%; max-width: 720px; background: #000; border-radius: 4px; display: block; }
progress { width: 100%; height: 0.8em; }
fieldset { border: 0; border-top: 1px solid #ddd; padding: 0.6em 0; margin: 0; }
legend { font-weight: 600; padding: 0.4em 0; }
.scale { display: flex; gap: 0.4em; flex-wrap: wrap; }
.scale label { flex: 1 1 0; min-width: 6em; text-align: center; border: 1px solid #ccc;
               border-radius: 6px; padding: 0.3em; cursor: pointer; font-size: 0.9em; }
.scale input { display: block; margin: 0 auto 0.2em; }
.scale label:has(input:checked) { background: #dbe8ff; border-color: #4a78d0; }
button, a.button { font: inherit; padding: 0.5em 1.4em; border-radius: 6px; border: 0;
                   background: #2f62c8; color: #fff; cursor: pointer; text-decoration: none;
                   display: inline-block; }
button:disabled { background: #9aa8c4; cursor: default; }
.hint, .error { font-size: 0.9em; margin: 0.4em 0; }
.error { color: #b00020; }
.hint { color: #666; }
textarea { width: 100%; height: 8em; font: 12px monospace; }
"""

_JS = r"""
(function () {
  "use strict";
  const data = JSON.parse(document.getElementById("study-data").textContent);
  const $ = (id) => document.getElementById(id);
  // Same maths as goalgrasp/study/design.py: FNV-1a 32-bit, mulberry32, Fisher-Yates.
  function fnv1a(text) {
    const bytes = new TextEncoder().encode(text);
    let h = 0x811c9dc5;
    for (const b of bytes) { h = Math.imul(h ^ b, 0x01000193) >>> 0; }
    return h >>> 0;
  }
  function mulberry32(a) {
    return function () {
      a = (a + 0x6D2B79F5) >>> 0;
      let t = Math.imul(a ^ (a >>> 15), a | 1);
      t ^= t + Math.imul(t ^ (t >>> 7), t | 61);
      return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
    };
  }
  function shuffle(items, rng) {
    const a = items.slice();
    for (let i = a.length - 1; i > 0; i--) {
      const j = Math.floor(rng() * (i + 1));
      const t = a[i]; a[i] = a[j]; a[j] = t;
    }
    return a;
  }
  function orderFor(rater) {
    const rng = mulberry32(fnv1a(String(data.seed) + ":" + rater.trim()));
    let chosen = data.clips.slice();
    if (data.per_rater !== null && data.per_rater < chosen.length) {
      chosen = shuffle(chosen, rng).slice(0, data.per_rater);
    }
    return shuffle(chosen.concat(data.always), rng);
  }
  const api = { data: data, orderFor: orderFor, state: null, clip: null, finished: false,
                csv: null };
  window.goalgraspStudy = api;
  let state = null;
  const key = (rater) => "goalgrasp-study:" + data.study + ":" + rater;
  function save() {
    try { localStorage.setItem(key(state.rater), JSON.stringify(state.rows)); } catch (e) { }
  }
  function restore(rater) {
    try { return JSON.parse(localStorage.getItem(key(rater)) || "[]"); } catch (e) { return []; }
  }
  function show(section) {
    for (const s of ["intro", "trial", "done"]) { $(s).hidden = s !== section; }
  }
  function answers() {
    const a = {};
    for (const q of data.questions) {
      const c = document.querySelector('input[name="' + q.id + '"]:checked');
      a[q.id] = c ? Number(c.value) : null;
    }
    return a;
  }
  function update() {
    const a = answers();
    const missing = data.questions.filter((q) => a[q.id] === null).length;
    const ready = missing === 0 && state.watched;
    $("next").disabled = !ready;
    $("hint").textContent = ready ? "" : !state.watched
      ? "Watch the clip to its end (it then plays again), and answer all four questions."
      : "Answer all four questions to go on (" + missing + " left).";
  }
  function trial() {
    const k = state.index, clip = state.order[k];
    $("counter").textContent = "Clip " + (k + 1) + " of " + state.order.length;
    $("progress").max = state.order.length;
    $("progress").value = k;
    for (const input of document.querySelectorAll("#questions input")) { input.checked = false; }
    state.watched = !data.require_full_view;
    $("video-error").textContent = "";
    const v = $("video");
    v.src = data.clip_dir + "/" + clip + ".mp4";
    v.play().catch(() => { });  // may be refused before a click: the controls play it then
    state.shownAt = performance.now();
    api.clip = clip;
    update();
    window.scrollTo(0, 0);
  }
  function csvText() {
    const lines = [data.columns.join(",")];
    for (const r of state.rows) {
      lines.push(data.columns.map((c) => c === "rater" ? state.rater
        : c === "study" ? data.study : r[c]).join(","));
    }
    return lines.join("\n") + "\n";
  }
  function finish() {
    const v = $("video");
    v.pause(); v.removeAttribute("src"); v.load();
    $("progress").value = state.order.length;
    show("done");
    const text = csvText();
    const link = $("download");
    link.href = URL.createObjectURL(new Blob([text], { type: "text/csv" }));
    link.download = "ratings_" + data.study + "_" + state.rater + ".csv";
    $("csv-text").value = text;
    api.csv = text;
    api.finished = true;
  }
  function start(event) {
    event.preventDefault();
    const rater = $("rater").value.trim();
    if (!new RegExp("^" + data.rater_pattern + "$").test(rater)) {
      $("rater-error").textContent = "Use 1 to 64 letters, digits or _ . @ - (no spaces).";
      return;
    }
    const order = orderFor(rater);
    let rows = restore(rater);
    if (!Array.isArray(rows) || rows.length > order.length ||
        rows.some((r, i) => !r || r.clip !== order[i])) { rows = []; }
    state = { rater: rater, order: order, rows: rows, index: rows.length, watched: false };
    api.state = state;
    $("resumed").textContent = rows.length ? "Resuming at clip " + (rows.length + 1) + "." : "";
    if (state.index >= order.length) { finish(); } else { show("trial"); trial(); }
  }
  function next() {
    const a = answers();
    if (!state.watched || data.questions.some((q) => a[q.id] === null)) { return; }
    const row = { clip: state.order[state.index], trial_index: state.index + 1 };
    for (const q of data.questions) { row[q.id] = a[q.id]; }
    row.seconds = Math.round((performance.now() - state.shownAt) / 100) / 10;
    state.rows.push(row);
    save();
    state.index += 1;
    if (state.index >= state.order.length) { finish(); } else { trial(); }
  }
  const v = $("video");
  v.addEventListener("ended", () => {
    state.watched = true;
    update();
    v.currentTime = 0;
    v.play().catch(() => { });
  });
  v.addEventListener("error", () => {
    if (!v.getAttribute("src")) { return; }
    $("video-error").textContent = "This clip could not be played (media error " +
      (v.error ? v.error.code : "?") + "). Please try another browser (Chrome, Firefox, " +
      "Safari or Edge) or tell the study organiser.";
  });
  $("questions").addEventListener("change", update);
  $("intro-form").addEventListener("submit", start);
  $("next").addEventListener("click", next);
  const total = (data.per_rater === null ? data.clips.length
    : Math.min(data.per_rater, data.clips.length)) + data.always.length;
  $("total").textContent = String(total);
})();
"""


def _questions_html(questions: list[dict[str, str]], likert: list[str]) -> str:
    parts = []
    for q in questions:
        options = "".join(
            f'<label><input type="radio" name="{q["id"]}" value="{i}" required>'
            f"{i}<br>{html.escape(label)}</label>"
            for i, label in enumerate(likert, start=1))
        parts.append(f'<fieldset><legend>{html.escape(q["text"])}</legend>'
                     f'<div class="scale">{options}</div></fieldset>')
    return "\n".join(parts)


def study_page(data: dict[str, Any], title: str = "Motion rating study") -> str:
    """The ``index.html`` text for the page data ``data`` (module docstring).

    Args:
        data: JSON-able dict with ``study``, ``seed``, ``clips``, ``always``, ``per_rater``,
            ``questions`` (list of ``{"id", "text"}``), ``likert``, ``columns``,
            ``rater_pattern``, ``clip_dir`` and ``require_full_view``.
        title: the page title.
    """
    # "<" escaped so that no string in the data can close the script element.
    blob = json.dumps(data, sort_keys=True, separators=(",", ":")).replace("<", "\\u003c")
    questions = _questions_html(data["questions"], data["likert"])
    minutes = html.escape(str(data.get("minutes", "a few")))
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{html.escape(title)}</title>
<style>{_CSS}</style>
</head>
<body>
<main>
<section id="intro" class="card">
<h1>{html.escape(title)}</h1>
<p>You will watch <b id="total"></b> short videos, one at a time. Each shows a person walking
up to an object and grasping it. After each video, rate four aspects of the motion from
1 (very unrealistic) to 5 (very realistic). Watch each video to its end at least once; it then
plays again, so you can look as long as you like. There are no right or wrong answers except
for a few clips where something is obviously wrong: rate what you see.</p>
<p>The study takes about {minutes} minutes. Your answers stay in this browser until you
download them at the end.</p>
<form id="intro-form">
<label>Your rater id (given by the organiser): <input id="rater" autocomplete="off"
 required></label>
<button type="submit" id="start">Start</button>
<p id="rater-error" class="error"></p>
</form>
</section>
<section id="trial" hidden>
<div class="card">
<p id="counter"></p><progress id="progress" value="0" max="1"></progress>
<p id="resumed" class="hint"></p>
<video id="video" muted playsinline autoplay controls preload="auto"></video>
<p id="video-error" class="error"></p>
</div>
<form id="questions" class="card" onsubmit="return false">
{questions}
</form>
<div class="card"><button type="button" id="next" disabled>Next</button>
<p id="hint" class="hint"></p></div>
</section>
<section id="done" class="card" hidden>
<h1>Thank you!</h1>
<p>Download your answers and send the file to the study organiser.</p>
<p><a id="download" class="button" href="#">Download answers (CSV)</a></p>
<p class="hint">If the download does not work, copy this text into a file instead:</p>
<textarea id="csv-text" readonly></textarea>
</section>
</main>
<script type="application/json" id="study-data">{blob}</script>
<script>{_JS}</script>
</body>
</html>
"""
