// goalgrasp HTML viewer: the page script that goalgrasp.export.viewer inlines after the three.js
// bundle (window.THREE, window.OrbitControls; tools/three_entry.js lists the names it exports,
// keep the two in step). Data format and controls: the goalgrasp.export.viewer docstring.
// World: z-up, meters.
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

async function main() {
  var THREE = window.THREE, OrbitControls = window.OrbitControls;
  if (!THREE || !OrbitControls) {
    throw new Error("the page lacks its three.js bundle: write it again with goalgrasp's " +
      "write_viewer");
  }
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
  var renderer;
  try {
    renderer = new THREE.WebGLRenderer({ canvas: canvas, antialias: true });
  } catch (err) {
    throw new Error("WebGL 2 is not available in this browser (" + (err && err.message) + ")");
  }
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setClearColor(0xf4f4f2, 1);
  renderer.shadowMap.enabled = true;
  renderer.shadowMap.type = THREE.PCFShadowMap;
  var scene = new THREE.Scene();
  var view0 = data.view, centre = view0.target;
  // camera.up before OrbitControls: the controls fix their orbit axis from it when built.
  var camera = new THREE.PerspectiveCamera(view0.fov_deg, 1, 0.01, 100);
  camera.up.set(0, 0, 1);
  var controls = new OrbitControls(camera, canvas);
  controls.enableDamping = false;

  // Body: positions and normals rewritten per frame, indices fixed. The body walks, so its
  // bounding sphere goes stale: no frustum culling instead of recomputing it every frame.
  var pos = new Float32Array(m);
  var bodyGeometry = new THREE.BufferGeometry();
  var bodyPos = new THREE.BufferAttribute(pos, 3);
  bodyPos.setUsage(THREE.DynamicDrawUsage);
  bodyGeometry.setAttribute("position", bodyPos);
  bodyGeometry.setIndex(new THREE.BufferAttribute(faces, 1));
  var body = new THREE.Mesh(bodyGeometry, new THREE.MeshStandardMaterial(
    { color: 0xd9a88c, roughness: 0.8, metalness: 0 }));
  body.frustumCulled = false;
  body.castShadow = true;
  scene.add(body);
  // Object: fixed in the world, flat shaded (normals from screen-space derivatives).
  var objGeometry = new THREE.BufferGeometry();
  objGeometry.setAttribute("position", new THREE.BufferAttribute(objV, 3));
  objGeometry.setIndex(new THREE.BufferAttribute(objF, 1));
  objGeometry.computeVertexNormals();
  var object = new THREE.Mesh(objGeometry, new THREE.MeshStandardMaterial(
    { color: 0x4073cc, roughness: 0.6, metalness: 0, flatShading: true,
      side: THREE.DoubleSide }));
  object.castShadow = true;
  scene.add(object);
  // Support (a table) under the object, when the motion has one; older pages have none.
  if (data.support) {
    var supV = new Float32Array(aligned(await unpack(data.support.vertices, data.encoding)));
    var supF = new Uint32Array(aligned(await unpack(data.support.faces, data.encoding)));
    if (supF.length > 0) {
      var supGeometry = new THREE.BufferGeometry();
      supGeometry.setAttribute("position", new THREE.BufferAttribute(supV, 3));
      supGeometry.setIndex(new THREE.BufferAttribute(supF, 1));
      supGeometry.computeVertexNormals();
      var support = new THREE.Mesh(supGeometry, new THREE.MeshStandardMaterial(
        { color: 0x9e8066, roughness: 0.8, metalness: 0, flatShading: true,
          side: THREE.DoubleSide }));
      support.castShadow = true;
      support.receiveShadow = true;
      scene.add(support);
    }
  }

  // Ground grid on z = 0 around the scene, 0.5 m squares, the x (red) and y (green) axes, and
  // a shadow catcher just below the grid so that the lines stay visible.
  var half = Math.max(2, Math.ceil(view0.distance * 0.8 / 0.5) * 0.5);
  var cx = Math.round(centre[0] / 0.5) * 0.5, cy = Math.round(centre[1] / 0.5) * 0.5;
  var grid = [];
  for (var g = -half; g <= half + 1e-6; g += 0.5) {
    grid.push(cx + g, cy - half, 0, cx + g, cy + half, 0);
    grid.push(cx - half, cy + g, 0, cx + half, cy + g, 0);
  }
  function lines(points, color) {
    var geometry = new THREE.BufferGeometry();
    geometry.setAttribute("position", new THREE.Float32BufferAttribute(points, 3));
    return new THREE.LineSegments(geometry, new THREE.LineBasicMaterial({ color: color }));
  }
  scene.add(lines(grid, 0xc7c7c2));
  scene.add(lines([0, 0, 0.001, 0.5, 0, 0.001], 0xd93333));
  scene.add(lines([0, 0, 0.001, 0, 0.5, 0.001], 0x33a640));
  var catcher = new THREE.Mesh(new THREE.PlaneGeometry(2 * half, 2 * half),  // in the xy plane
    new THREE.ShadowMaterial({ opacity: 0.18 }));
  catcher.position.set(cx, cy, -0.002);
  catcher.receiveShadow = true;
  scene.add(catcher);

  // Lights: sky / ground fill (HemisphereLight reads "up" from its position) and a sun high
  // above the scene centre whose shadow camera covers the grid.
  var sky = new THREE.HemisphereLight(0xffffff, 0x8c8a80, 1.6);
  sky.position.set(0, 0, 1);
  scene.add(sky);
  var sun = new THREE.DirectionalLight(0xffffff, 1.8);
  sun.position.set(cx + 0.4 * half, cy - 0.3 * half, 2 * half + 2);
  sun.target.position.set(cx, cy, 0);
  sun.castShadow = true;
  sun.shadow.mapSize.set(2048, 2048);
  var box = sun.shadow.camera;
  box.left = box.bottom = -1.2 * half;
  box.right = box.top = 1.2 * half;
  box.near = 0.1;
  box.far = 6 * half + 6;
  scene.add(sun, sun.target);

  function setFrame(t) {
    t = Math.max(0, Math.min(T - 1, Math.floor(t)));
    var base = t * m, o = data.body.origin, s = data.body.step;
    for (var a = 0; a < 3; a++) {
      var off = base + a * V, oa = o[a], sa = s[a];
      for (var i = 0; i < V; i++) pos[3 * i + a] = oa + sa * q[off + i];
    }
    bodyPos.needsUpdate = true;
    bodyGeometry.computeVertexNormals();  // reuses (and flags) the normal attribute
    state.frame = t;
    slider.value = String(t);
    label.textContent = "frame " + t + " / " + (T - 1) + "  \u00b7  " + (t / fps).toFixed(2) +
      " s  \u00b7  " + (t === data.grasp_frame ? "grasp" : "grasp at " + data.grasp_frame);
    dirty = true;
  }
  state.setFrame = function (t) { playing = false; playButton.textContent = "Play"; setFrame(t); };
  state.vertex = function (i) { return [pos[3 * i], pos[3 * i + 1], pos[3 * i + 2]]; };

  function resetView() {
    var az = view0.azimuth_deg * Math.PI / 180, el = view0.elevation_deg * Math.PI / 180;
    var d = view0.distance, ce = Math.cos(el);
    controls.target.set(centre[0], centre[1], centre[2]);
    camera.position.set(centre[0] + d * ce * Math.cos(az), centre[1] + d * ce * Math.sin(az),
      centre[2] + d * Math.sin(el));
    controls.update();
    dirty = true;
  }
  function draw() {
    var w = Math.max(1, canvas.clientWidth), h = Math.max(1, canvas.clientHeight);
    var size = renderer.getSize(new THREE.Vector2());
    if (size.x !== w || size.y !== h) renderer.setSize(w, h, false);
    var d = camera.position.distanceTo(controls.target);
    camera.aspect = w / h;
    camera.near = Math.max(0.01, d * 0.01);
    camera.far = d * 20 + 50;
    camera.updateProjectionMatrix();
    renderer.render(scene, camera);
    dirty = false;
    state.ready = true;
  }

  // Controls: OrbitControls (drag: orbit, right- or shift-drag: pan, wheel: zoom) and the bar.
  var slider = $("frame"), label = $("label"), playButton = $("play"), speedMenu = $("speed");
  slider.max = String(T - 1);
  var playing = T > 1, speed = 1, clock = 0, last = null, dirty = true;
  playButton.textContent = playing ? "Pause" : "Play";
  function toggle() {
    playing = !playing && T > 1;
    playButton.textContent = playing ? "Pause" : "Play";
    clock = state.frame / fps;
  }
  controls.addEventListener("change", function () { dirty = true; });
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
