// The page `serve` answers at GET /: plain HTML, CSS and JavaScript in this file, compiled into
// the binary, nothing fetched from anywhere but the service itself (POST /plan, GET /history,
// and three.js from Debian's libjs-three at /three/ for the 3D view).
#include "service/page.hpp"

namespace shelfpick::service {

const char* page_html() {
  return R"PAGE(<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>shelfpick: what the planner saw</title>
<style>
body { font: 14px/1.4 system-ui, sans-serif; margin: 1em 2em; color: #222; }
h1 { font-size: 1.3em; margin: 0 0 .5em; }
form { display: grid; grid-template-columns: max-content 1fr; gap: .4em 1em; max-width: 56em;
       padding: .8em; background: #f4f4f4; border-radius: 6px; }
form label { font-weight: 600; }
textarea { font: 12px monospace; width: 100%; height: 4.5em; }
#error { color: #b00; font-weight: 600; margin: .6em 0; white-space: pre-wrap; }
#summary { margin: .6em 0; font-size: 1.05em; }
#command { font: 12px monospace; background: #f4f4f4; padding: .4em; overflow-x: auto; }
#pictures { display: flex; flex-wrap: wrap; gap: 1em; }
#pictures figure { margin: 0; }
#pictures img { max-width: 480px; border: 1px solid #ccc; image-rendering: pixelated; }
#pictures img.click { cursor: crosshair; }
table { border-collapse: collapse; margin: .6em 0; }
th, td { border: 1px solid #ccc; padding: .15em .5em; text-align: right; }
th { background: #eee; cursor: pointer; user-select: none; }
tr.chosen td { background: #dfd; font-weight: 600; }
#candidates tbody tr { cursor: pointer; }
#candidates tr.selected td { outline: 2px solid #c80; }
#candidate-view canvas { max-width: 640px; border: 1px solid #ccc; image-rendering: pixelated; }
#candidate-grid { display: flex; flex-wrap: wrap; gap: .4em; max-width: 72em; }
#candidate-grid figure { margin: 0; cursor: pointer; border: 3px solid transparent; font-size: 12px; }
#candidate-grid figure.chosen { border-color: #0a0; }
#candidate-grid figure.selected { border-color: #c80; }
#candidate-grid canvas { display: block; }
.hidden { display: none; }
#view3d { width: 720px; height: 480px; border: 1px solid #ccc; background: #f8f8f8; }
#view3d-bar { display: flex; flex-wrap: wrap; gap: .4em 1em; align-items: center; margin: .4em 0; }
#view3d-caption, #view3d-pick, #view3d-legend { margin: .3em 0; max-width: 720px; }
#view3d-pick { font-weight: 600; }
</style>
</head>
<body>
<h1>shelfpick: what the planner saw</h1>
<form id="plan-form">
  <label for="depth">depth image</label>
  <input id="depth" name="depth" type="file" accept=".png,.jpg,.jpeg,.tif,.tiff" required>
  <label for="camera-file">camera JSON</label>
  <span><input id="camera-file" type="file" accept=".json"> or paste it:
    <textarea id="camera" placeholder='{"width": 256, "height": 256, "fx": 380, ...}'></textarea></span>
  <label for="depth-range">depth range (8-bit)</label>
  <input id="depth-range" placeholder="NEAR,FAR in mm, e.g. 600,800">
  <label for="mode">mode</label>
  <select id="mode"><option>safest</option><option>target</option></select>
  <label for="target-pixel">target pixel</label>
  <input id="target-pixel" placeholder="U,V (click the segmentation picture)">
  <label for="settings">planner settings</label>
  <textarea id="settings" placeholder='optional JSON, as plan --config'></textarea>
  <label for="replay">replay</label>
  <span><input id="replay" type="checkbox" checked> send each verified candidate's simulation
    (30 Hz) for the 3D view</span>
  <span></span><button id="submit" type="submit">Plan</button>
</form>
<div id="error" role="alert"></div>
<div id="result" class="hidden">
  <div id="summary"></div>
  <div id="command"></div>
  <div id="pictures"></div>
  <h2>Candidates</h2>
  <div id="candidate-grid"></div>
  <figure id="candidate-view"><canvas id="candidate-canvas"></canvas>
    <figcaption id="candidate-caption"></figcaption></figure>
  <table id="candidates"><thead></thead><tbody></tbody></table>
  <h2>The estimated pile</h2>
  <div id="picture-summary"></div>
  <table id="picture"><thead><tr><th>box</th><th>segment</th><th>size (mm)</th>
  <th>residual (mm)</th><th>sigma x, y (mm)</th><th>sigma yaw (deg)</th></tr></thead>
  <tbody></tbody></table>
  <h2>The estimated pile in 3D</h2>
  <div id="view3d-bar">
    <label>boxes <select id="view3d-boxes"></select></label>
    <label>replay <select id="view3d-replay"></select></label>
    <button id="view3d-play" type="button">Play</button>
    <input id="view3d-time" type="range" min="0" max="0" value="0">
    <span id="view3d-clock"></span>
  </div>
  <div id="view3d"></div>
  <div id="view3d-caption"></div>
  <div id="view3d-legend">Points: the photo in the shelf frame, coloured by segment. Boxes: the estimate or a
    hypothesis, hidden ones orange; in a replay the extracted box green (the cup goes with it), the held one
    blue, the collapsed red, the others grey. The cup is green, the rod blue.</div>
  <div id="view3d-pick"></div>
  <h2>Timing</h2>
  <table id="timing"><tbody></tbody></table>
</div>
<h2>History</h2>
<div id="history-note"></div>
<table id="history"><thead><tr><th>plan</th><th>time (UTC)</th><th>result</th><th>files</th>
<th>command line</th></tr></thead><tbody></tbody></table>
<script src="/three/three.min.js"></script>
<script src="/three/OrbitControls.js"></script>
<script>
"use strict";
const $ = (id) => document.getElementById(id);
let plan = null, sortKey = "rank", sortUp = true, selected = null, greyData = null;

function fmt(v) {
  if (v === null || v === undefined) return "";
  if (typeof v === "number") return Number.isInteger(v) ? String(v) : v.toFixed(3);
  return String(v);
}

function columns(cands) {
  const cols = [["rank", c => c.rank], ["extract", c => c.extract],
                ["support", c => c.support === null ? "none" : c.support],
                ["feasible", c => c.feasible ? "yes" : "no"], ["r_c", c => c.risk],
                ["outcome risk", c => c.outcome_risk], ["mean p_C", c => c.mean_p_collapse]];
  if (cands.some(c => c.sim_risk !== undefined))
    cols.push(["simulated risk", c => c.sim_risk]);
  cols.push(["why not", c => c.infeasible_reason]);
  return cols;
}

function showCandidates() {
  const cands = plan.candidates || [];
  const cols = columns(cands);
  const head = $("candidates").tHead, body = $("candidates").tBodies[0];
  head.innerHTML = "";
  body.innerHTML = "";
  const tr = head.insertRow();
  for (const [name] of cols) {
    const th = document.createElement("th");
    th.textContent = name + (name === sortKey ? (sortUp ? " \u25b2" : " \u25bc") : "");
    th.onclick = () => { sortUp = name === sortKey ? !sortUp : true; sortKey = name; showCandidates(); };
    tr.appendChild(th);
  }
  const get = (cols.find(c => c[0] === sortKey) || cols[0])[1];
  const rows = cands.slice().sort((a, b) => {
    const x = get(a), y = get(b);
    const r = (x === undefined || x === null) ? 1 : (y === undefined || y === null) ? -1
            : (x < y ? -1 : x > y ? 1 : 0);
    return sortUp ? r : -r;
  });
  const act = plan.action;
  for (const c of rows) {
    const row = body.insertRow();
    row.dataset.rank = c.rank;
    if (act && c.extract === act.extract && c.support === act.support) row.classList.add("chosen");
    if (c.rank === selected) row.classList.add("selected");
    row.title = "click: show this candidate's predicted collapse region";
    row.onclick = () => select(c.rank);
    for (const [, f] of cols) row.insertCell().textContent = fmt(f(c));
  }
}

// Run lengths (row-major, outside first) -> calls f(pixel index) for every pixel inside.
function eachInside(runs, f) {
  let at = 0;
  for (let k = 0; k < runs.length; ++k) {
    if (k % 2 === 1) for (let i = at; i < at + runs[k]; ++i) f(i);
    at += runs[k];
  }
}

// A candidate painted from plan.regions as the service paints its pictures: depth grey,
// predicted C red, S blue, E green (each 65 % colour over 35 % grey). Returns a canvas at the
// image's size and the number of C pixels painted.
function paint(c) {
  const r = plan.regions, w = r.width, h = r.height;
  const out = document.createElement("canvas");
  out.width = w; out.height = h;
  const ctx = out.getContext("2d");
  const img = ctx.createImageData(w, h), px = img.data;
  px.set(greyData);
  const label = new Uint8Array(w * h);
  const rc = r.candidates.find(x => x.rank === c.rank);
  if (rc && rc.collapse_runs) eachInside(rc.collapse_runs, i => { label[i] = 3; });
  const seg = (id) => r.segments.find(s => s.id === id);
  if (c.support !== null && seg(c.support)) eachInside(seg(c.support).runs, i => { label[i] = 2; });
  if (seg(c.extract)) eachInside(seg(c.extract).runs, i => { label[i] = 1; });
  const colour = [null, [0, 200, 0], [0, 80, 230], [230, 0, 0]];
  let red = 0;
  for (let i = 0; i < w * h; ++i) {
    const k = label[i];
    if (!k) continue;
    if (k === 3) ++red;
    for (let ch = 0; ch < 3; ++ch) px[4 * i + ch] = Math.round(0.35 * px[4 * i + ch] + 0.65 * colour[k][ch]);
  }
  ctx.putImageData(img, 0, 0);
  return {canvas: out, red: red, tools: rc};
}

// The tools on a canvas drawn `scale` times the image's size: suction o, support x.
function markTools(ctx, tools, scale, m) {
  ctx.lineWidth = Math.max(1, m / 3);
  ctx.strokeStyle = "#fff";
  if (tools && tools.suction_px) {
    ctx.beginPath();
    ctx.arc(tools.suction_px[0] * scale, tools.suction_px[1] * scale, m, 0, 2 * Math.PI);
    ctx.stroke();
  }
  if (tools && tools.support_px) {
    const [x, y] = [tools.support_px[0] * scale, tools.support_px[1] * scale];
    ctx.beginPath();
    ctx.moveTo(x - m, y - m); ctx.lineTo(x + m, y + m); ctx.moveTo(x + m, y - m); ctx.lineTo(x - m, y + m);
    ctx.stroke();
  }
}

function pairText(c) {
  return "E" + c.extract + (c.support === null ? " -" : " S" + c.support);
}

// Every candidate as a small picture in rank order (the chosen framed, infeasible crossed out);
// a click shows it large.
function drawGrid() {
  const box = $("candidate-grid");
  box.innerHTML = "";
  if (!plan.regions || !greyData) return;
  const r = plan.regions, act = plan.action, tw = 160, th = Math.round(160 * r.height / r.width);
  for (const c of plan.candidates || []) {
    const p = paint(c);
    const fig = document.createElement("figure");
    const cv = document.createElement("canvas");
    cv.width = tw; cv.height = th;
    const ctx = cv.getContext("2d");
    ctx.drawImage(p.canvas, 0, 0, tw, th);
    markTools(ctx, p.tools, tw / r.width, 4);
    if (!c.feasible) {
      ctx.strokeStyle = "#e00"; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.moveTo(0, 0); ctx.lineTo(tw, th); ctx.moveTo(tw, 0); ctx.lineTo(0, th); ctx.stroke();
    }
    cv.dataset.rank = c.rank;
    if (act && c.extract === act.extract && c.support === act.support) fig.classList.add("chosen");
    if (c.rank === selected) fig.classList.add("selected");
    fig.onclick = () => select(c.rank);
    fig.title = "click: show this candidate large";
    const cap = document.createElement("figcaption");
    cap.textContent = "#" + c.rank + " " + pairText(c) + (c.risk !== null ? " " + fmt(c.risk) : "");
    fig.append(cv, cap);
    box.appendChild(fig);
  }
}

// The selected candidate, large.
function drawCandidate() {
  const c = (plan.candidates || []).find(x => x.rank === selected);
  const canvas = $("candidate-canvas");
  if (!plan.regions || !c || !greyData) { $("candidate-view").classList.add("hidden"); return; }
  $("candidate-view").classList.remove("hidden");
  const r = plan.regions, scale = 2, p = paint(c);
  canvas.width = r.width * scale; canvas.height = r.height * scale;
  const ctx = canvas.getContext("2d");
  ctx.imageSmoothingEnabled = false;
  ctx.drawImage(p.canvas, 0, 0, canvas.width, canvas.height);
  markTools(ctx, p.tools, scale, Math.max(6, canvas.width / 80));
  canvas.dataset.rank = selected;
  $("candidate-caption").textContent = "candidate #" + c.rank + ": extract " + c.extract
      + (c.support === null ? ", no support" : ", hold " + c.support)
      + (c.risk !== null ? ", r_c " + fmt(c.risk) : ", not scored") + (c.feasible ? "" : ", infeasible")
      + ", predicted C " + p.red + " px (red; p_C > " + r.threshold + ")"
      + " \u2014 click a row of the table or a small picture for another";
}

function select(rank) {
  selected = rank;
  showCandidates();
  drawCandidate();
  for (const f of $("candidate-grid").children)
    f.classList.toggle("selected", Number(f.firstChild.dataset.rank) === rank);
}

function showPictures(pictures) {
  const box = $("pictures");
  box.innerHTML = "";
  const first = ["segmentation.png", "chosen.png", "candidates.png", "estimate.png"];
  const rank = (n) => first.includes(n) ? first.indexOf(n) : first.length;
  const entries = Object.entries(pictures || {}).sort((a, b) => rank(a[0]) - rank(b[0]));
  for (const [name, data] of entries) {
    const fig = document.createElement("figure");
    const img = document.createElement("img");
    img.src = "data:image/png;base64," + data;
    img.alt = name;
    if (name === "segmentation.png") {
      img.className = "click";
      img.title = "click: plan with this pixel as the target";
      img.onclick = (e) => {
        const u = Math.round(e.offsetX * img.naturalWidth / img.clientWidth);
        const v = Math.round(e.offsetY * img.naturalHeight / img.clientHeight);
        $("target-pixel").value = u + "," + v;
        $("mode").value = "target";
        $("plan-form").requestSubmit();
      };
    }
    const cap = document.createElement("figcaption");
    cap.textContent = name;
    fig.append(img, cap);
    box.appendChild(fig);
  }
}

function command() {
  const f = $("depth").files[0];
  let c = "shelfpick plan --depth " + (f ? f.name : "DEPTH") + " --camera camera.json";
  if ($("depth-range").value.trim()) c += " --depth-range " + $("depth-range").value.trim();
  if ($("mode").value === "target") c += " --mode target";
  if ($("target-pixel").value.trim()) c += " --target-pixel " + $("target-pixel").value.trim();
  if ($("settings").value.trim()) c += " --config settings.json";
  return c;
}

function show(j, t0) {
  plan = j;
  $("result").classList.remove("hidden");
  const a = j.action;
  $("summary").textContent = a
      ? "Extract segment " + a.extract + (a.support === null ? ", no support" : ", hold segment " + a.support)
        + " (r_c " + fmt(a.risk) + (a.outcome_risk !== undefined ? ", outcome risk " + fmt(a.outcome_risk) : "")
        + (a.sim_risk !== undefined ? ", simulated risk " + fmt(a.sim_risk) : "")
        + "), " + (j.segments || []).length + " segments, " + (j.candidates || []).length + " candidates"
      : "No safe action: " + (j.no_action_reason || j.status);
  $("command").textContent = command();
  showPictures(j.pictures);
  const act = j.action, first = (j.candidates || [])[0];
  const chosen = act && (j.candidates || []).find(c => c.extract === act.extract && c.support === act.support);
  selected = chosen ? chosen.rank : (first ? first.rank : null);
  showCandidates();
  greyData = null;
  drawCandidate();
  drawGrid();
  if (j.regions && j.regions.depth_grey_png) {
    const g = new Image();
    g.onload = () => {
      if (plan !== j) return;  // a newer plan came first
      const k = document.createElement("canvas");
      k.width = j.regions.width; k.height = j.regions.height;
      const ctx = k.getContext("2d");
      ctx.drawImage(g, 0, 0);
      greyData = ctx.getImageData(0, 0, k.width, k.height).data;
      drawCandidate();
      drawGrid();
    };
    g.src = "data:image/png;base64," + j.regions.depth_grey_png;
  }
  const pb = $("picture").tBodies[0];
  pb.innerHTML = "";
  const pic = j.picture;
  $("picture-summary").textContent = !pic ? "No estimate (verification off)." :
      "Render residual " + fmt(pic.residual_mm) + " mm over the objects' pixels (" +
      fmt(pic.residual_before_fit_mm) + " mm before the fit); " + pic.boxes.length + " boxes, " +
      pic.boxes.filter((b) => b.hidden).length + " hidden; " + pic.completions.length +
      " completions; " + fmt(pic.ms.total) + " ms.";
  if (pic) pic.boxes.forEach((b, i) => {
    const r = pb.insertRow();
    r.insertCell().textContent = i;
    r.insertCell().textContent = b.hidden ? "hidden" : b.segment;
    r.insertCell().textContent = b.size_m.map((v) => Math.round(v * 1000)).join(" x ");
    r.insertCell().textContent = b.residual_mm < 0 ? "-" : fmt(b.residual_mm);
    r.insertCell().textContent = fmt(b.sigma_position_m[0] * 1000) + ", " +
        fmt(b.sigma_position_m[1] * 1000);
    r.insertCell().textContent = fmt(b.sigma_rotation_deg[2]);
  });
  view3d.show(j, t0);
  const t = $("timing").tBodies[0];
  t.innerHTML = "";
  for (const [k, v] of Object.entries(j.timing_ms || {})) {
    const r = t.insertRow();
    r.insertCell().textContent = k;
    r.insertCell().textContent = fmt(v) + " ms";
  }
}

// The estimated pile in 3D (three.js from Debian's libjs-three, served by the service itself):
// the photo's points in the shelf frame, the shelf, the boxes of the estimate or of one
// hypothesis (hidden ones orange), the chosen action's cup (green) and rod (blue); drag to
// rotate, wheel to zoom, click a box to see its segment. A verified candidate's simulation on a
// hypothesis plays from the plan's replay frames; the boxes that collapsed are red.
// window.view3d is what a test reads.
const view3d = (() => {
  const v = {ready: false, shownMs: null, error: "", plan: null, boxes: [], frames: null,
             frame: 0, replay: null, picked: null};
  let gl = null, timer = null;
  const hue = (id) => new THREE.Color().setHSL(((id * 0.618034) % 1 + 1) % 1, 0.55, 0.55);

  function init() {
    if (gl) return gl;
    if (typeof THREE === "undefined" || !THREE.OrbitControls) {
      v.error = "3D view: three.js is not served here (install libjs-three on the service's machine)";
      return null;
    }
    const el = $("view3d");
    const renderer = new THREE.WebGLRenderer({antialias: true, preserveDrawingBuffer: true});
    renderer.setPixelRatio(1);
    renderer.setSize(el.clientWidth, el.clientHeight);
    el.appendChild(renderer.domElement);
    const scene = new THREE.Scene();
    scene.background = new THREE.Color(0xf8f8f8);
    const camera = new THREE.PerspectiveCamera(45, el.clientWidth / el.clientHeight, 0.01, 20);
    camera.up.set(0, 0, 1);  // the shelf frame: x across, y into the shelf, z up
    const controls = new THREE.OrbitControls(camera, renderer.domElement);
    scene.add(new THREE.AmbientLight(0xffffff, 0.65));
    const sun = new THREE.DirectionalLight(0xffffff, 0.5);
    sun.position.set(0.4, -1, 1.2);
    scene.add(sun);
    gl = {renderer, scene, camera, controls, cloud: null, shelf: new THREE.Group(),
          boxes: new THREE.Group(), tools: new THREE.Group()};
    scene.add(gl.shelf, gl.boxes, gl.tools);
    controls.addEventListener("change", draw);
    // A click (not a drag) on a box picks it.
    let down = null;
    renderer.domElement.addEventListener("pointerdown", (e) => { down = [e.clientX, e.clientY]; });
    renderer.domElement.addEventListener("pointerup", (e) => {
      if (!down || Math.hypot(e.clientX - down[0], e.clientY - down[1]) > 4) return;
      const r = renderer.domElement.getBoundingClientRect();
      const at = new THREE.Vector2(((e.clientX - r.left) / r.width) * 2 - 1,
                                   -((e.clientY - r.top) / r.height) * 2 + 1);
      const ray = new THREE.Raycaster();
      ray.setFromCamera(at, camera);
      const hit = ray.intersectObjects(gl.boxes.children.filter((m) => m.isMesh))[0];
      pick(hit ? hit.object.userData.index : null);
    });
    return gl;
  }

  function draw() { if (gl) gl.renderer.render(gl.scene, gl.camera); }

  function clear(group) {
    while (group.children.length) {
      const o = group.children.pop();
      o.traverse((x) => { if (x.geometry) x.geometry.dispose(); if (x.material) x.material.dispose(); });
    }
  }

  function setPose(o, p) {
    o.position.set(p[0], p[1], p[2]);
    o.quaternion.set(p[4], p[5], p[6], p[3]);  // three.js: x, y, z, w
  }

  // The cloud: every point coloured by its segment, the picked box's segment yellow.
  function paintCloud() {
    if (!gl.cloud) return;
    const seg = v.plan.cloud.segment, c = gl.cloud.geometry.attributes.color;
    const want = v.picked === null ? null : v.boxes[v.picked].segment;
    for (let i = 0; i < seg.length; ++i) {
      const k = seg[i];
      const col = k === want && k >= 0 ? new THREE.Color(0xffd000)
                : k >= 0 ? hue(k).lerp(new THREE.Color(0x555555), 0.4) : new THREE.Color(0x999999);
      c.setXYZ(i, col.r, col.g, col.b);
    }
    c.needsUpdate = true;
  }

  function showCloud(j) {
    if (gl.cloud) { gl.scene.remove(gl.cloud); gl.cloud.geometry.dispose(); gl.cloud.material.dispose(); gl.cloud = null; }
    if (!j.cloud) return;
    const mm = j.cloud.points_mm, n = mm.length / 3;
    const pos = new Float32Array(mm.length);
    for (let i = 0; i < mm.length; ++i) pos[i] = mm[i] / 1000;
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(pos, 3));
    g.setAttribute("color", new THREE.BufferAttribute(new Float32Array(3 * n), 3));
    gl.cloud = new THREE.Points(g, new THREE.PointsMaterial({size: 0.004, vertexColors: THREE.VertexColors}));
    gl.scene.add(gl.cloud);
  }

  // The shelf's floor, back and side walls (scene/shelf.hpp's panels), translucent.
  function showShelf(s) {
    clear(gl.shelf);
    if (!s) return;
    const hw = s.width / 2 + s.wall, hd = (s.depth + s.wall) / 2, hh = s.height / 2;
    const panels = [[[0, hd, -s.wall / 2], [hw, hd, s.wall / 2]],
                    [[0, s.depth + s.wall / 2, hh], [hw, s.wall / 2, hh]],
                    [[-(s.width + s.wall) / 2, hd, hh], [s.wall / 2, hd, hh]],
                    [[(s.width + s.wall) / 2, hd, hh], [s.wall / 2, hd, hh]]];
    for (const [c, h] of panels) {
      const geo = new THREE.BoxGeometry(2 * h[0], 2 * h[1], 2 * h[2]);
      const m = new THREE.Mesh(geo, new THREE.MeshLambertMaterial({color: 0xc8b89a, transparent: true, opacity: 0.18, depthWrite: false}));
      m.position.set(c[0], c[1], c[2]);
      m.add(new THREE.LineSegments(new THREE.EdgesGeometry(geo), new THREE.LineBasicMaterial({color: 0x9a8a6a})));
      gl.shelf.add(m);
    }
  }

  // Boxes [{size, pose, segment, hidden}]; extract/support segments tinted, `collapsed` (box
  // indices) red.
  function showBoxes(boxes, cand, collapsed) {
    clear(gl.boxes);
    v.boxes = boxes;
    boxes.forEach((b, i) => {
      const geo = new THREE.BoxGeometry(b.size[0], b.size[1], b.size[2]);
      const red = collapsed && collapsed.includes(i);
      const colour = red ? 0xe00000 : cand && b.segment === cand.extract ? 0x00b000
                   : cand && cand.support !== null && b.segment === cand.support ? 0x0050e0
                   : b.hidden ? 0xff8c00 : cand ? 0xb4b4b4 : hue(b.segment).getHex();
      const m = new THREE.Mesh(geo, new THREE.MeshLambertMaterial({color: colour, transparent: true,
                                                                   opacity: b.hidden ? 0.35 : 0.6}));
      m.add(new THREE.LineSegments(new THREE.EdgesGeometry(geo),
                                   new THREE.LineBasicMaterial({color: red ? 0x800000 : 0x333333})));
      m.userData = {index: i, segment: b.segment, hidden: b.hidden, collapsed: red};
      setPose(m, b.pose);
      gl.boxes.add(m);
    });
  }

  // The cup (green, outward along the pull) and the rod (blue, behind its press direction).
  function showTools(c) {
    clear(gl.tools);
    if (!c) return;
    const tool = (t, length, radius, colour, outward) => {
      if (!t || !t.point_shelf_m) return;
      const d = new THREE.Vector3(...t.direction_shelf).normalize();
      const p = new THREE.Vector3(...t.point_shelf_m);
      const m = new THREE.Mesh(new THREE.CylinderGeometry(radius, radius, length, 16),
                               new THREE.MeshLambertMaterial({color: colour}));
      m.position.copy(p.clone().addScaledVector(d, (outward ? 1 : -1) * length / 2));
      m.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), d);
      m.userData.tool = outward ? "cup" : "rod";
      gl.tools.add(m);
    };
    tool(c.suction, 0.06, 0.0075, 0x008800, true);
    tool(c.support_tool, 0.12, 0.004, 0x0033aa, false);
  }

  const estimateBoxes = (pic) => pic.boxes.map((b) => ({size: b.size_m, segment: b.segment, hidden: b.hidden,
      pose: [...b.centre_shelf_m, ...b.quat_wxyz]}));
  const hypothesisBoxes = (pic, k) => pic.hypotheses[k].objects.map((o) => ({size: o.size_m,
      segment: o.segment, hidden: o.segment < 0, pose: o.pose}));
  const chosen = (j) => (j.candidates || []).find((c) => j.action && c.extract === j.action.extract &&
                                                       c.support === j.action.support) || null;

  function caption(text) { $("view3d-caption").textContent = text; }

  // Shows the estimate ("estimate") or hypothesis k, with the chosen action's tools.
  function showStill(which) {
    stop();
    v.replay = null; v.frames = null; v.picked = null; v.cup = null;
    const j = v.plan, pic = j.picture;
    $("view3d-replay").value = "";
    $("view3d-time").max = 0; $("view3d-time").value = 0; $("view3d-clock").textContent = "";
    if (!pic) { showBoxes([], null, null); caption("No estimate of the pile (verification off): the points only."); }
    else if (which === "estimate") {
      showBoxes(estimateBoxes(pic), null, null);
      caption("The estimate: " + pic.boxes.length + " boxes (" + pic.boxes.filter((b) => b.hidden).length +
              " hidden, orange), render residual " + fmt(pic.residual_mm) + " mm. Drag to turn, wheel to zoom, click a box.");
    } else {
      const k = Number(which), h = pic.hypotheses[k];
      showBoxes(hypothesisBoxes(pic, k), null, null);
      caption("Hypothesis " + k + ": " + h.objects.length + " boxes at rest" + (h.usable ? "" : " (not usable: it did not come to rest)") +
              ", weight " + fmt(h.weight) + ".");
    }
    showTools(chosen(j) || j.action);
    $("view3d-pick").textContent = "";
    paintCloud();
    draw();
  }

  // Replay `value` ("RANK:INDEX"): its hypothesis's boxes moved frame by frame.
  function showReplay(value) {
    if (!value) { showStill($("view3d-boxes").value || "estimate"); return; }
    stop();
    const [rank, idx] = value.split(":").map(Number);
    const c = v.plan.candidates.find((x) => x.rank === rank), r = c.replay[idx];
    const pic = v.plan.picture;
    v.replay = {rank, index: idx, hypothesis: r.hypothesis, verdict: r.verdict, collapsed: r.collapsed, hz: r.hz};
    v.frames = r.frames; v.picked = null;
    $("view3d-replay").value = value;
    $("view3d-boxes").value = String(r.hypothesis);
    const boxes = hypothesisBoxes(pic, r.hypothesis);
    showBoxes(boxes, c, r.collapsed);
    showTools(c);
    // The cup goes with the extracted box: held where it sits on that box at the start.
    v.cup = null;
    const e = gl.boxes.children.find((m) => m.userData.segment === c.extract);
    const cup = gl.tools.children.find((m) => m.userData.tool === "cup");
    if (e && cup) {
      setPose(e, r.frames[0][e.userData.index]);
      e.updateMatrixWorld();
      cup.updateMatrixWorld();
      v.cup = {on: e, mesh: cup, rel: new THREE.Matrix4().getInverse(e.matrixWorld).multiply(cup.matrixWorld)};
    }
    $("view3d-time").max = r.frames.length - 1;
    caption("Candidate #" + rank + " (" + pairText(c) + ") simulated on hypothesis " + r.hypothesis + ": " + r.verdict +
            (r.collapsed.length ? "; red: the boxes that moved more than the collapse threshold (" +
             r.collapsed.join(", ") + ")" : "; nothing else moved beyond the collapse threshold") +
            ". " + r.frames.length + " frames at " + r.hz + " Hz.");
    $("view3d-pick").textContent = "";
    paintCloud();
    setFrame(0);
  }

  function setFrame(k) {
    if (!v.frames) return;
    k = Math.max(0, Math.min(v.frames.length - 1, k));
    v.frame = k;
    const f = v.frames[k];
    gl.boxes.children.forEach((m, i) => setPose(m, f[i]));
    if (v.cup) {
      v.cup.on.updateMatrixWorld();
      v.cup.on.matrixWorld.clone().multiply(v.cup.rel).decompose(v.cup.mesh.position, v.cup.mesh.quaternion, v.cup.mesh.scale);
    }
    $("view3d-time").value = k;
    $("view3d-clock").textContent = (k / v.replay.hz).toFixed(2) + " s of " +
        ((v.frames.length - 1) / v.replay.hz).toFixed(2) + " s";
    draw();
  }

  function stop() { if (timer) { clearInterval(timer); timer = null; } $("view3d-play").textContent = "Play"; }

  function play() {
    if (!v.frames) return;
    if (timer) { stop(); return; }
    if (v.frame >= v.frames.length - 1) setFrame(0);
    const start = performance.now() - v.frame * 1000 / v.replay.hz;
    $("view3d-play").textContent = "Pause";
    timer = setInterval(() => {
      const k = Math.floor((performance.now() - start) * v.replay.hz / 1000);
      setFrame(k);
      if (k >= v.frames.length - 1) stop();
    }, 1000 / v.replay.hz);
  }

  function pick(i) {
    v.picked = i;
    if (i === null) { $("view3d-pick").textContent = ""; }
    else {
      const b = v.boxes[i];
      $("view3d-pick").textContent = "Box " + i + ": " + (b.hidden ? "hidden (no segment: proposed under the seen boxes)"
          : "segment " + b.segment + " (its points yellow)") + ", " +
          b.size.map((x) => Math.round(x * 1000)).join(" x ") + " mm";
    }
    paintCloud();
    draw();
  }

  // The view from `from` (shelf frame, m) at what the plan's camera looked at.
  function lookFrom(from) {
    gl.camera.position.set(from[0], from[1], from[2]);
    gl.controls.update();
    draw();
  }

  // Where box i's centre is drawn, in the page's coordinates (what a test clicks).
  function screenOf(i) {
    const m = gl.boxes.children[i], p = m.getWorldPosition(new THREE.Vector3()).project(gl.camera);
    const r = gl.renderer.domElement.getBoundingClientRect();
    return [r.left + (p.x + 1) / 2 * r.width, r.top + (1 - p.y) / 2 * r.height];
  }

  function show(j, t0) {
    v.plan = j; v.ready = false; v.shownMs = null;
    if (!init()) { caption(v.error); return; }
    showCloud(j);
    showShelf(j.picture ? j.picture.shelf_m : null);
    const sel = $("view3d-boxes");
    sel.innerHTML = "";
    const opt = (s, value, text) => { const o = document.createElement("option"); o.value = value; o.textContent = text; s.appendChild(o); };
    if (j.picture) {
      opt(sel, "estimate", "the estimate (" + j.picture.boxes.length + ")");
      j.picture.hypotheses.forEach((h, k) => opt(sel, String(k), "hypothesis " + k + (h.usable ? "" : " (not at rest)")));
    }
    const rs = $("view3d-replay");
    rs.innerHTML = "";
    opt(rs, "", "none");
    for (const c of j.candidates || [])
      (c.replay || []).forEach((r, i) => opt(rs, c.rank + ":" + i, "#" + c.rank + " " + pairText(c) + " on hypothesis " + r.hypothesis + ": " + r.verdict));
    // Looking from the plan's camera at what it looked at.
    const at = j.pose.look_at_m, from = j.pose.position_m;
    gl.camera.position.set(from[0], from[1], from[2]);
    gl.controls.target.set(at[0], at[1], at[2]);
    gl.controls.update();
    showStill("estimate");
    v.ready = true;
    v.shownMs = performance.now() - t0;
  }

  if (typeof document !== "undefined") {
    $("view3d-boxes").onchange = () => showStill($("view3d-boxes").value);
    $("view3d-replay").onchange = () => showReplay($("view3d-replay").value);
    $("view3d-play").onclick = play;
    $("view3d-time").oninput = () => { stop(); setFrame(Number($("view3d-time").value)); };
  }
  return Object.assign(v, {show, showStill, showReplay, setFrame, play, pick, screenOf, lookFrom,
    drawn: () => gl ? gl.boxes.children.filter((m) => m.isMesh).length : 0,
    poses: () => gl ? gl.boxes.children.map((m) => [m.position.x, m.position.y, m.position.z,
                                                    m.quaternion.w, m.quaternion.x, m.quaternion.y, m.quaternion.z]) : [],
    red: () => gl ? gl.boxes.children.filter((m) => m.userData.collapsed).map((m) => m.userData.index) : [],
    yellow: () => {  // cloud points painted as the picked segment's
      if (!gl || !gl.cloud) return 0;
      const c = gl.cloud.geometry.attributes.color;
      let n = 0;
      for (let i = 0; i < c.count; ++i) if (c.getX(i) > 0.99 && c.getY(i) > 0.8 && c.getZ(i) < 0.01) ++n;
      return n;
    }});
})();
window.view3d = view3d;

async function showHistory(current) {
  let h = null;
  try { h = await (await fetch("/history")).json(); } catch (_) { return; }
  const body = $("history").tBodies[0];
  body.innerHTML = "";
  $("history-note").textContent = h.kept > 0 ? "The service keeps its last " + h.kept + " plans."
                                             : "The service keeps no plans (serve --history 0).";
  for (const p of h.plans || []) {
    const row = body.insertRow();
    if (p.id === current) row.className = "chosen";
    row.insertCell().textContent = p.id;
    row.insertCell().textContent = p.time;
    row.insertCell().textContent = p.summary;
    const a = document.createElement("a");
    a.href = p.zip;
    a.textContent = "plan-" + p.id + ".zip";
    row.insertCell().appendChild(a);
    const cmd = row.insertCell();
    cmd.textContent = p.command;
    cmd.style.textAlign = "left";
    cmd.style.fontFamily = "monospace";
    if (p.id === current) $("command").textContent = p.command;
  }
}
showHistory(null);

$("camera-file").onchange = async () => {
  const f = $("camera-file").files[0];
  if (f) $("camera").value = await f.text();
};

$("plan-form").onsubmit = async (e) => {
  e.preventDefault();
  $("error").textContent = "";
  const fd = new FormData();
  const depth = $("depth").files[0];
  if (!depth) { $("error").textContent = "depth: choose a depth image"; return; }
  fd.append("depth", depth, depth.name);
  fd.append("camera", $("camera").value.trim() || "{}");
  for (const [id, key] of [["depth-range", "depth_range"], ["target-pixel", "target_pixel"],
                           ["settings", "settings"]])
    if ($(id).value.trim()) fd.append(key, $(id).value.trim());
  fd.append("mode", $("mode").value);
  $("submit").disabled = true;
  try {
    const res = await fetch("/plan?pictures=page" + ($("replay").checked ? "&replay=1" : ""),
                            { method: "POST", body: fd });
    let j = null;
    try { j = await res.json(); } catch (_) { j = null; }
    const t0 = performance.now();  // the reply is in: the 3D view's time counts from here
    if (!res.ok || !j) {
      $("error").textContent = (j && j.error) ? j.error : ("the service answered " + res.status);
      return;
    }
    show(j, t0);
    const kept = res.headers.get("X-Shelfpick-History");
    await showHistory(kept ? Number(kept) : null);
  } catch (err) {
    $("error").textContent = "no answer from the service: " + err;
  } finally {
    $("submit").disabled = false;
  }
};
</script>
</body>
</html>
)PAGE";
}

}  // namespace shelfpick::service
